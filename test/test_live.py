"""Live mode: rigid-body PoseStamped topics -> frames -> the same graph, via the mocap simulator."""

from __future__ import annotations

import os
import random
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from loadcarriage_ros.core.errors import ConfigError
from loadcarriage_ros.io.mocap import (LiveConfig, config_for_bag, endpoints_from_poses,
                                       poses_from_frames, rigid_frames)

REPO = Path(__file__).resolve().parents[1]
BAG = REPO / "bags" / "gait2354_walk1"
T = "/loadcarriage"


@pytest.fixture(scope="module")
def frames():
    from loadcarriage_ros.io.bag import read_segment_bag
    return read_segment_bag(BAG)


@pytest.mark.parametrize("forward,up", [("+x", "+z"), ("-y", "+z"), ("+x", "+y"), ("+z", "-x")])
def test_poses_round_trip_to_rigid_endpoints_in_any_lab_axes(frames, forward, up):
    doc = config_for_bag(frames, rate_hz=60, body_mass=72.6)
    doc["lab"] = {"forward": forward, "up": up}
    cfg = LiveConfig.from_dict(doc)
    rf = rigid_frames(frames)
    for k in (0, 75, 150):
        pos, q = poses_from_frames(rf, k, cfg)
        assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
        p, d = endpoints_from_poses(cfg, pos, q)
        assert np.allclose(p, rf.proximal[k], atol=1e-12)
        assert np.allclose(d, rf.distal[k], atol=1e-12)


def test_live_config_refuses_bad_entries(frames):
    good = config_for_bag(frames, rate_hz=60, body_mass=72.6)
    for mutate, match in [
        (lambda d: d.update(rate_hz=0), "rate_hz"),
        (lambda d: d.update(extra=1), "unknown key"),
        (lambda d: d["lab"].update(up="+x"), "different axes"),
        (lambda d: d["segments"]["trunk"].update(distal=[0, 0, 0]), "length 0"),
        (lambda d: d["segments"]["shank_r"].update(topic=d["segments"]["shank_l"]["topic"]),
         "two segments"),
        (lambda d: d["segments"].update(tail={"topic": "/t", "proximal": [0, 0, 0],
                                              "distal": [1, 0, 0]}), "unknown segment"),
    ]:
        d = yaml.safe_load(yaml.safe_dump(good))
        mutate(d)
        with pytest.raises(ConfigError, match=match):
            LiveConfig.from_dict(d, "live.yaml")


def test_live_graph_through_the_mocap_simulator_equals_batch(tmp_path, frames, ros):
    """A separate simulator process publishes the bag as PoseStamped in real time; the live
    graph assembles frames and gives what the batch pipeline gives on the same (rigid) frames."""
    from loadcarriage_ros.core.pipeline import run_batch
    from loadcarriage_ros.io.recording import read_recording
    from loadcarriage_ros.ros.graph import GraphSpec, pipeline_config, run_in_process
    domain = random.Random(time.time_ns()).randint(100, 149)
    live = tmp_path / "live.yaml"
    doc = config_for_bag(frames, rate_hz=60.0, body_mass=72.6, idle_end_s=1.5)
    live.write_text(yaml.safe_dump(doc))
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    sim = subprocess.Popen([sys.executable, "-m", "loadcarriage_ros.cli", "mocap-sim", "--bag",
                            str(BAG), "--config", str(live), "--speed", "1",
                            "--start-delay", "4"], env=env, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    try:
        spec = GraphSpec(output=str(tmp_path / "out"), live=str(live), pack_mass=10.0,
                         domain_id=domain)
        res = run_in_process(spec, timeout=120)
        out, err = sim.communicate(timeout=60)
    finally:
        if sim.poll() is None:
            sim.kill()
    assert sim.returncode == 0, err
    src = res["nodes"]["source"]
    assert src["frames"] == len(frames), src
    assert src["incomplete_frames"] == 0 and src["late_poses"] == 0
    cfg = pipeline_config(spec)
    cfg_rf = rigid_frames(frames, [doc["segments"][n]["distal"][0] for n in frames.names])
    b = run_batch(cfg_rf, cfg)
    rec = read_recording(tmp_path / "out" / "recording")
    assert rec.count(f"{T}/joint_loads") == len(frames)
    for foot, f in (("right", 0), ("left", 1)):
        fy = rec.scalar(f"{T}/ground/{foot}", "force_y")
        assert np.nanmax(np.abs(fy - b.id.ground_force[:, f, 1])) < 1e-9 * np.nanmax(
            np.abs(b.id.ground_force[:, f, 1]))
    m = rec.vector(f"{T}/joint_loads", "moment")
    assert np.nanmax(np.abs(m - b.id.joint_moment)) < 1e-9 * np.nanmax(np.abs(b.id.joint_moment))
    u = rec.scalar(f"{T}/pack/state", "u")
    assert np.max(np.abs(u - b.pack.u)) < 1e-9 * np.max(np.abs(b.pack.u))
