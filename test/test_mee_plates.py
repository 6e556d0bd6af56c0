"""MEE per joint, kinematics-only against plate-driven (sweep.compare_mee / mee_vs_plates).
The plate data are the gait2354 force plates in ../shared/data (skipped when absent)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from loadcarriage_ros.studies import sweep
from loadcarriage_ros.core.inverse_dynamics import inverse_dynamics
from loadcarriage_ros.core.pipeline import heel_strikes, load_config

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data" / "gait2354"
UPPER = ("neck", "waist", "shoulder_r", "shoulder_l", "elbow_r", "elbow_l")


@pytest.fixture(scope="module")
def gait2354():
    if not (DATA / "subject01_walk1_grf.mot").exists():
        pytest.skip(f"../shared/data not found: {DATA}")
    from loadcarriage_ros.io.plates import measured_plates
    from loadcarriage_ros.io.trial import load_trial
    tr = load_trial(DATA / "subject01_walk1.trc", REPO / "config" / "markers_gait2354.yaml",
                    static=DATA / "subject01_static.trc", mass=72.6)
    plates = measured_plates(tr, DATA / "subject01_walk1_grf.mot")
    cfg = load_config(body_mass=72.6, pack=None)
    return tr.frames, cfg, plates


def test_compare_mee_is_aleshinsky_per_joint_written_out():
    """MEE_j = trapezoid of |P_j| between the bounds, written here independently."""
    t = np.linspace(0.0, 2.0, 401)
    P1 = np.stack([np.sin(3 * t), 2 * np.cos(5 * t)], -1)
    P2 = np.stack([0.5 * np.sin(3 * t), np.cos(5 * t) + 0.2], -1)
    c = sweep.compare_mee(t, [0.5, 1.5], P1, P2, ("a", "b"))
    m = (t >= 0.5 - 1e-12) & (t <= 1.5 + 1e-12)
    trap = lambda y: float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t[m])))
    for j in range(2):
        assert c.mee_kinematics[0, j] == pytest.approx(trap(np.abs(P1[m, j])), rel=1e-12)
        assert c.mee_plates[0, j] == pytest.approx(trap(np.abs(P2[m, j])), rel=1e-12)
    np.testing.assert_allclose(c.difference, c.mee_kinematics - c.mee_plates)
    rows = c.per_joint(0)
    assert rows[1]["difference_pct"] == pytest.approx(
        100 * (rows[1]["kinematics_J"] - rows[1]["plates_J"]) / rows[1]["plates_J"])


def test_plate_path_fed_the_predicted_ground_reproduces_kinematics_only(gait2354):
    """The plate-driven recursion given the kinematics-only ground reactions as 'plates' must
    return the kinematics-only MEE: the comparison measures only the ground reactions."""
    frames, cfg, plates = gait2354
    from loadcarriage_ros.studies.validation import validate_trial
    val = validate_trial(frames, cfg, plates)
    res, idr = val.result, val.idr
    F = np.nan_to_num(idr.ground_force)
    cop = np.where(np.isfinite(idr.cop), idr.cop, 0.0)
    fed = inverse_dynamics(res.config.body, res.states, res.contact, None, ground=(F, cop))
    strikes = heel_strikes(res.events, "r")
    c = sweep.compare_mee(res.t, strikes, idr.joint_power, fed.joint_power, idr.joint_names)
    ok = ~np.isnan(c.mee_plates).any(axis=1)
    assert ok.sum() >= 1
    np.testing.assert_allclose(c.mee_plates[ok], c.mee_kinematics[ok], rtol=1e-9, atol=1e-9)


def test_kinematics_only_vs_plate_driven_on_gait2354(gait2354):
    """Upper-body joints do not see the ground: equal in both; the legs differ (the paper's
    method over-predicts knee work and under-predicts ankle work on this trial)."""
    frames, cfg, plates = gait2354
    c = sweep.mee_vs_plates(frames, cfg, plates)
    assert c.label == "linear, cop rule cop"
    assert len(c.cycles) >= 1 and np.isfinite(c.mee_plates[0]).all()
    names = list(c.joint_names)
    up = [names.index(n) for n in UPPER]
    np.testing.assert_allclose(c.mee_kinematics[0, up], c.mee_plates[0, up], rtol=1e-9, atol=1e-9)
    legs = [names.index(f"{j}_{s}") for j in ("hip", "knee", "ankle") for s in "rl"]
    assert np.abs(c.difference[0, legs]).max() > 5.0
    assert c.total_kinematics[0] == pytest.approx(c.mee_kinematics[0].sum())
    smooth = sweep.mee_vs_plates(frames, cfg, plates, transfer="smooth")
    assert smooth.label == "smooth"
    np.testing.assert_allclose(smooth.mee_plates, c.mee_plates)      # same plates, same cycles
    assert not np.allclose(smooth.mee_kinematics, c.mee_kinematics)


def test_given_validation_and_rule_equal_a_fresh_run(gait2354):
    frames, cfg, plates = gait2354
    from loadcarriage_ros.studies.validation import validate_trial
    val = validate_trial(frames, cfg, plates)
    a = sweep.mee_vs_plates(frames, cfg, None, validation=val, transfer="smooth")
    b = sweep.mee_vs_plates(frames, cfg, plates, transfer="smooth")
    assert a.label == b.label == "smooth"
    np.testing.assert_allclose(a.mee_kinematics, b.mee_kinematics, rtol=1e-12)
    np.testing.assert_allclose(a.mee_plates, b.mee_plates, rtol=1e-12)
