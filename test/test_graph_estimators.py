"""The node graph with each non-default kinematics estimator (and the Butterworth with its
long end pad, kinematics.end_pad_factor) equals the batch pipeline with the same estimator and
lag (to 1e-9), as test_graph checks for the default Butterworth; also with predicted gait events
(the kinematics node then publishes each frame's contact without the confirmation delay)."""

from __future__ import annotations

import os

import pytest

from test_graph import BAG, _check_against_batch


@pytest.mark.parametrize("estimator,lag,predict,extra", [
    ("kalman", 6, 0, {}), ("predictive", 6, 0, {}), ("predictive", 6, 1, {}),
    ("butterworth", 6, 1, {"end_pad_factor": 2})])
def test_graph_equals_batch_for_each_estimator(tmp_path, ros, estimator, lag, predict, extra):
    from loadcarriage_ros.ros.graph import GraphSpec, run_in_process
    if not BAG.is_dir():
        pytest.fail(f"bundled bag missing: {BAG}")
    spec = GraphSpec(output=str(tmp_path), bag=str(BAG), loop=3, pack_mass=10.0,
                     domain_id=int(os.environ.get("ROS_DOMAIN_ID", "42")),
                     overrides={"kinematics": {"estimator": estimator, "lag_frames": lag,
                                               **extra},
                                "gait": {"predict_frames": predict}},
                     rerun=False)
    res = run_in_process(spec, timeout=300)
    assert not res["info"]["interrupted"]
    rec, b = _check_against_batch(tmp_path, spec)
    assert b.config.estimator == estimator and b.config.lag_frames == lag
    assert all(b.config.estimator_params[k] == v for k, v in extra.items())
