"""The default streaming estimator chosen by leave-one-trial-out
(loadcarriage_ros/studies/validation/estimator_loo.py)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from loadcarriage_ros.studies.validation import estimator_loo as E
from loadcarriage_ros.studies.validation import loo

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def _fake(monkeypatch, table, noise):
    """evaluate() from ``table[(trial, estimator)] = (zero-phase score, plates score)``;
    marker residual per trial from ``noise``; records the parameters each call got."""
    calls = []

    def evaluate(t, name, params, lag_ms=E.DEFAULT_LAG_MS, lag_frames=None):
        calls.append((t.name, name, dict(params)))
        zp, pl = table[(t.name, name)]
        return {"rates": [], "zero_phase_score": zp, "plates_score": pl}
    monkeypatch.setattr(E, "evaluate", evaluate)
    monkeypatch.setattr(E, "marker_residual_m", lambda fr, cfg: noise[fr])
    return calls


def _trials(*names):
    return [SimpleNamespace(name=n, trial=SimpleNamespace(frames=n, body_mass=70.0))
            for n in names]


def test_choice_is_made_on_the_other_trials_and_a_disagreement_keeps_the_butterworth(
        monkeypatch):
    tr = _trials("a", "b")
    table = {("a", "butterworth"): (1.0, 3.0), ("a", "kalman"): (0.5, 2.9),
             ("a", "predictive"): (0.9, 3.1),
             # on b the Kalman is closer to the zero-phase result but worse on the plates
             ("b", "butterworth"): (1.0, 3.0), ("b", "kalman"): (0.6, 3.2),
             ("b", "predictive"): (0.8, 3.3)}
    calls = _fake(monkeypatch, table, {"a": 0.001, "b": 0.002})
    res = E.estimator_folds(tr)
    f_a, f_b = res["folds"]
    assert f_a["held_out"] == "a" and f_a["chosen_on"] == ["b"]
    # held out a: chosen on b, where the criteria disagree
    assert f_a["choice"] == {"zero_phase": "kalman", "plates": "butterworth"}
    assert f_b["choice"] == {"zero_phase": "kalman", "plates": "kalman"}
    assert res["decision"] == "butterworth" and not res["unanimous"]
    # the Kalman's noise prior comes from the training trial only
    assert f_a["params"]["kalman"] == {"kalman_noise_m": 0.002}
    assert f_b["params"]["kalman"] == {"kalman_noise_m": 0.001}
    for trial, name, params in calls:
        if name == "kalman" and trial == "a":
            assert params["kalman_noise_m"] in (0.002, 0.001)
    # the held-out rows: the choices and the Butterworth beside them
    assert set(f_a["held_out_rows"]) == {"kalman", "butterworth"}
    md = E.markdown(res)
    assert "the folds or criteria disagree: the Butterworth stays" in md


def test_unanimous_choice_is_the_decision(monkeypatch):
    tr = _trials("a", "b")
    table = {(t, e): ((0.5, 2.0) if e == "kalman" else (1.0, 3.0))
             for t in "ab" for e in E.CANDIDATES}
    _fake(monkeypatch, table, {"a": 0.001, "b": 0.002})
    res = E.estimator_folds(tr)
    assert res["decision"] == "kalman" and res["unanimous"]


def test_range_errors_and_com_acc_error_measure_what_they_say():
    rng = np.random.default_rng(0)
    ref = {g: rng.normal(size=(100, 3)) for g in E.GROUPS}
    got = {g: v + 0.01 * np.ptp(v, axis=0) for g, v in ref.items()}   # 1 % of range off
    e = E.range_errors(ref, got, np.arange(100))
    assert all(abs(e[g] - 1.0) < 1e-9 for g in E.GROUPS)
    got["pack"][:] = np.nan
    assert np.isnan(E.range_errors(ref, got, np.arange(100))["pack"])
    a = SimpleNamespace(com_acc=rng.normal(size=(50, 4, 2)))
    b = SimpleNamespace(com_acc=a.com_acc + 0.02 * np.ptp(a.com_acc, axis=0))
    assert abs(E.com_acc_error(a, b, np.arange(50)) - 2.0) < 1e-9


def test_punch_holes_makes_exactly_the_holes_unseen():
    from loadcarriage_ros.core.types import SEGMENTS, SegmentFrames
    n = 240
    fr = SegmentFrames(t=np.arange(n) / 120.0, names=tuple(SEGMENTS),
                       proximal=np.zeros((n, len(SEGMENTS), 2)),
                       distal=np.ones((n, len(SEGMENTS), 2)), floor_y=0.0)
    holed, spans = E.punch_holes(fr)
    assert spans == [(60, 70), (114, 144)]
    bad = ~np.isfinite(holed.proximal).all(axis=2)
    assert bad[60:70, [fr.names.index("foot_r"), fr.names.index("shank_r")]].all()
    assert bad[60:70].sum() == 20 and bad[114:144].all()
    assert bad.sum() == 20 + 30 * len(SEGMENTS)


@pytest.mark.skipif(not (DATA / "gait2354" / "subject01_walk1.trc").is_file()
                    or not (DATA / "c3d" / "walking5.c3d").is_file(),
                    reason="../shared/data trials not present")
def test_committed_default_estimator_is_the_leave_one_trial_out_choice():
    """The config's kinematics.estimator is what the leave-one-trial-out protocol chooses at
    the default lag on the shared trials (README "Choosing the lag")."""
    from loadcarriage_ros.core.pipeline import load_config
    trials = loo.load(DATA)
    res = E.estimator_folds(trials)
    assert [f["held_out"] for f in res["folds"]] == ["gait2354", "walking5"]
    assert load_config(body_mass=70.0).estimator == res["decision"]
    for f in res["folds"]:
        rows = f["held_out_rows"]
        # every rate run, lag 200 ms at each
        for r in rows["butterworth"]["rates"]:
            assert r["lag_frames"] == round(0.2 * r["rate_hz"])
        assert all(np.isfinite(v) for r in rows["butterworth"]["rates"]
                   for v in r["vs_zero_phase"].values())
