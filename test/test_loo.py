"""Defaults chosen across trials (loadcarriage_ros.studies.validation.loo) and Winter's residual analysis."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from loadcarriage_ros.core.residual import residual_cutoff, residual_cutoff_1d
from loadcarriage_ros.core.types import SegmentFrames

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


@pytest.mark.parametrize("f_sig, noise", [(1.0, 0.002), (2.0, 0.002), (3.0, 0.005)])
def test_residual_cutoff_sits_above_the_signal_and_below_the_noise(f_sig, noise):
    """Sum of harmonics up to f_sig Hz plus white noise at 100 Hz: the cut-off lies above the
    signal's band and well below Nyquist; more noise gives a lower cut-off."""
    rng = np.random.default_rng(1)
    t = np.arange(0, 6, 0.01)
    x = sum(0.05 / k * np.sin(2 * np.pi * f_sig / k * t + k) for k in (1, 2, 3))
    fc = residual_cutoff_1d(x + noise * rng.standard_normal(t.size), 100.0)
    assert f_sig < fc < 15.0, fc
    fc_noisy = residual_cutoff_1d(x + 10 * noise * rng.standard_normal(t.size), 100.0)
    assert fc_noisy < fc


def test_residual_cutoff_of_frames_and_refusal():
    rng = np.random.default_rng(2)
    t = np.arange(0, 4, 1 / 60)
    prox = np.stack([np.sin(2 * np.pi * 1.0 * t), np.cos(2 * np.pi * 1.5 * t)], -1)[:, None, :]
    prox = prox + 0.003 * rng.standard_normal(prox.shape)
    fr = SegmentFrames(t=t, names=("trunk",), proximal=prox, distal=prox + 0.5)
    fc, info = residual_cutoff(fr)
    assert info["n"] == 4 and 1.5 < fc < 12
    short = SegmentFrames(t=t[:10], names=("trunk",), proximal=prox[:10], distal=prox[:10])
    from loadcarriage_ros.core.errors import DataError
    with pytest.raises(DataError, match="no endpoint coordinate long enough"):
        residual_cutoff(short)


@pytest.fixture(scope="module")
def shared():
    if not (DATA / "gait2354" / "subject01_walk1.trc").exists() or \
            not (DATA / "c3d" / "walking5.c3d").exists():
        pytest.skip(f"../shared/data not found: {DATA}")
    from loadcarriage_ros.studies.validation.loo import load
    return load(DATA)


def test_loo_never_uses_the_held_out_trial(shared):
    """The parameters of a fold do not move when the held-out trial's plates are falsified
    (doubled): they were chosen on the other trial only. Its own numbers do move."""
    from loadcarriage_ros.io.opensim import ForcePlateData
    from loadcarriage_ros.studies.validation.loo import Loaded, leave_one_out
    res = leave_one_out(list(shared))
    g = next(t for t in shared if t.name == "gait2354")
    w = next(t for t in shared if t.name == "walking5")
    p = g.plates
    fake = ForcePlateData(t=p.t, names=p.names, force=2 * p.force, cop=p.cop, moment=p.moment,
                          up=p.up, rate=p.rate, loaded_threshold=p.loaded_threshold,
                          source="fake", meta=dict(p.meta))
    res2 = leave_one_out([Loaded("gait2354", g.trial, fake), Loaded("walking5", w.trial,
                                                                    w.plates)])
    f1 = {f["held_out"]: f for f in res["folds"]}
    f2 = {f["held_out"]: f for f in res2["folds"]}
    assert f1["gait2354"]["params"] == f2["gait2354"]["params"]
    assert f1["gait2354"]["held_out_chosen"]["score"] != f2["gait2354"]["held_out_chosen"]["score"]
    assert f1["walking5"]["params"] != f2["walking5"]["params"]   # gait2354 trained that fold
    # every fitted parameter is in each fold's choice
    for f in res["folds"]:
        assert set(f["params"]) == {"cutoff_hz", "transfer", "cop_rule", "r_to", "hs_offset_s",
                                    "to_offset_s"}
        assert f["params"]["cutoff_hz"] in res["cutoffs"]


def test_loo_markdown_has_every_table(shared):
    from loadcarriage_ros.studies.validation.loo import leave_one_out, markdown
    md = markdown(leave_one_out(list(shared)))
    assert md.count("| gait2354") >= 3 and md.count("| walking5") >= 3
    assert "Winter cut-off Hz" in md and "Chosen on all trials together" in md


def test_double_supports_table_of_a_known_linear_transfer():
    """Plates whose right foot unloads linearly into the left over 1.0-1.2 s (total 700 N,
    constant): the measured share is 1 - p of the true progress; p from the 20 N plate events
    runs over 20/700..680/700 of it, so the share differs from 1 - p by a line from -a to +a
    (a = 20/700), RMS a / sqrt(3); with a constant
    total the 2008 rule as published gives the trailing share exp(-(2p)^3) itself, so both of its
    columns agree and are far from the data; Fx/Fy = 0.1 + 0.2 p at its first / last loaded sample."""
    from loadcarriage_ros.io.opensim import ForcePlateData
    from loadcarriage_ros.studies.validation.loo import Loaded, double_support_rules
    ts = np.arange(0, 2400) / 1000.0
    p = np.clip((ts - 1.0) / 0.2, 0, 1)
    right = np.where(ts < 1.4, 700 * (1 - p), 0.0)
    n = ts.size
    force = np.zeros((n, 2, 3))
    force[:, 0, 1], force[:, 1, 1] = right, 700 * p
    force[:, 0, 0] = 0.1 * right + 0.2 * right * p
    fp = ForcePlateData(t=ts, names=("r", "l"), force=force, cop=np.full((n, 2, 3), np.nan),
                        moment=np.zeros((n, 2, 3)), up="+Y", rate=1000.0)
    (d,) = double_support_rules([Loaded("synthetic", None, fp)])
    assert d["leading"] == "l" and abs(d["t_ds"] - 0.2 * 660 / 700) <= 2e-3
    assert abs(d["rms_linear"] - (20 / 700) / np.sqrt(3)) < 1e-3
    assert d["rms_exp"] > 0.1 and abs(d["rms_published"] - d["rms_exp"]) < 1e-3
    assert abs(d["ratio_first"] - (0.1 + 0.2 * 20 / 700)) < 0.01
    assert abs(d["ratio_last"] - (0.1 + 0.2 * 650 / 700)) < 0.01
