"""`loadcarriage validate` and loadcarriage_ros.studies.validation against measured force plates.

Thresholds come from the targets of issue 4, not from this code's output:
* gait2354 (optical markers, treadmill, both feet on plates): the independent quick check
  reached total vertical r 0.996 / 1.1 % BW, fore-aft r 0.986 / 1.7 % BW, per foot ~4.3 % BW;
  the tests ask total vertical r > 0.99 and RMSE < 2.5 % BW, fore-aft r > 0.97 and < 3 % BW,
  per-foot vertical < 6 % BW with the plain pipeline, and per-foot vertical below the 4.3 % BW
  to beat with the parameters fitted on the OTHER trial (walking5);
* walking5 (overground, one step per plate): Karatsidis et al. 2017 (vertical r 0.99 ~5 % BW,
  fore-aft r 0.96 ~9 % BW) loosened as documented in docs/validation.md: vertical r > 0.98 and
  < 7.5 % BW, fore-aft r > 0.9 and < 9 % BW.
The resampling, filter and mask rules are also checked on synthetic signals with known answers.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from loadcarriage_ros.cli import main
from loadcarriage_ros.io.opensim import ForcePlateData

REPO = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
G2354 = DATA / "gait2354"
W5 = DATA / "c3d" / "walking5.c3d"


def g2354_args():
    if not (G2354 / "subject01_walk1.trc").exists():
        pytest.skip(f"../shared/data not found: {G2354}")
    return ["validate", "--markers", str(G2354 / "subject01_walk1.trc"),
            "--static", str(G2354 / "subject01_static.trc"),
            "--marker-map", str(REPO / "config" / "markers_gait2354.yaml"),
            "--grf", str(G2354 / "subject01_walk1_grf.mot"), "--mass", "72.6"]


def w5_args():
    if not W5.exists():
        pytest.skip(f"../shared/data not found: {W5}")
    return ["validate", "--markers", str(W5),
            "--marker-map", str(REPO / "config" / "markers_walking5.yaml")]


def run_json(argv, capsys):
    capsys.readouterr()
    rc = main(argv + ["--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    lines = out.strip().splitlines()
    assert len(lines) == 1
    return json.loads(lines[0])


def check_shape(s, moments: bool):
    assert set(s) == {"total", "right", "left", "moments", "frames", "conventions",
                      "partial_contacts"}
    assert set(s["conventions"]) == {"body_mass_kg", "body_mass_source", "grf_columns",
                                     "moments", "reference_model", "kinematics_cutoff_hz",
                                     "kinematics_cutoff_from"}
    stat = {"r", "rmse_n", "rmse_bw_pct"}
    assert set(s["total"]) == {"vertical", "ap"}
    for k in ("vertical", "ap"):
        assert set(s["total"][k]) == stat
    for side in ("right", "left"):
        assert set(s[side]) == {"vertical", "ap", "cop_rmse_mm"}
        for k in ("vertical", "ap"):
            assert set(s[side][k]) == stat
        assert s["partial_contacts"]["count"] > 0 or np.isfinite(s[side]["cop_rmse_mm"])
    if moments:
        assert set(s["moments"]) == {"hip_r", "knee_r", "ankle_r", "hip_l", "knee_l", "ankle_l"}
        for d in s["moments"].values():
            assert set(d) == {"r", "rmse_nm", "sign"}
    else:
        assert s["moments"] == {}
    assert isinstance(s["frames"], int) and s["frames"] > 0


# ------------------------------------------------------------------ gait2354
def test_gait2354_meets_targets(capsys):
    s = run_json(g2354_args() + ["--reference-id", str(G2354 / "ref_inverse_dynamics.sto")],
                 capsys)
    check_shape(s, moments=True)
    tv, ta = s["total"]["vertical"], s["total"]["ap"]
    assert tv["r"] > 0.99 and tv["rmse_bw_pct"] < 2.5, tv
    assert ta["r"] > 0.97 and ta["rmse_bw_pct"] < 3.0, ta
    for side in ("right", "left"):
        assert s[side]["vertical"]["r"] > 0.97, s[side]
        assert s[side]["vertical"]["rmse_bw_pct"] < 6.0, s[side]
        assert s[side]["ap"]["rmse_bw_pct"] < 5.0, s[side]
    # 151 frames minus the 21 filter-edge frames at each end (60 Hz, 6 Hz, 4th order)
    assert s["frames"] == 151 - 2 * 21
    # sign mapping: ours = +1 x OpenSim's; a wrong sign would make r negative
    for j, d in s["moments"].items():
        assert d["r"] > 0.6, (j, d)
        assert d["rmse_nm"] < 40.0, (j, d)


def test_raw_plates_are_compared_too(capsys):
    """--grf-cutoff none: the unfiltered plates, still within the targets' order."""
    s = run_json(g2354_args() + ["--grf-cutoff", "none"], capsys)
    check_shape(s, moments=False)
    assert s["total"]["vertical"]["r"] > 0.98 and s["total"]["vertical"]["rmse_bw_pct"] < 2.5
    matched = run_json(g2354_args(), capsys)
    # the raw plates hold impact transients the 6 Hz kinematics cannot: error goes up
    assert s["total"]["vertical"]["rmse_n"] > matched["total"]["vertical"]["rmse_n"]


#: the untuned starting point of the fitting procedure (no event offsets, r_to 0.35): the tests
#: of fit_transfer measure offsets from the raw Zeni events, not from the config's (which came
#: out of that procedure, docs/validation.md).
UNTUNED = {"gait": {"hs_offset_s": 0.0, "to_offset_s": 0.0},
           "inverse_dynamics": {"r_to": 0.35}}


def untuned(mass, **idp):
    from loadcarriage_ros.core.pipeline import load_config
    over = {"gait": dict(UNTUNED["gait"]),
            "inverse_dynamics": dict(UNTUNED["inverse_dynamics"], **idp)}
    return load_config(body_mass=mass, pack=None, overrides=over)


@pytest.fixture(scope="module")
def trials():
    if not (G2354 / "subject01_walk1.trc").exists() or not W5.exists():
        pytest.skip(f"../shared/data not found: {DATA}")
    from loadcarriage_ros.io.plates import measured_plates
    from loadcarriage_ros.core.pipeline import load_config
    from loadcarriage_ros.io.opensim import read_sto
    from loadcarriage_ros.io.trial import load_trial
    from loadcarriage_ros.studies.validation import validate_trial
    g = load_trial(G2354 / "subject01_walk1.trc", REPO / "config" / "markers_gait2354.yaml",
                   static=G2354 / "subject01_static.trc", mass=72.6)
    w = load_trial(W5, REPO / "config" / "markers_walking5.yaml")
    out = {}
    for name, tr, grf in (("g", g, G2354 / "subject01_walk1_grf.mot"), ("w", w, None)):
        plates = measured_plates(tr, grf)
        out[name] = (tr, plates, validate_trial(tr.frames, untuned(tr.body_mass), plates))
    out["ref"] = read_sto(G2354 / "ref_inverse_dynamics.sto")
    return out


def test_fitted_on_walking5_judged_on_gait2354(trials):
    """Event offsets and r_to fitted on walking5 only, then used on gait2354: the per-foot
    vertical split beats the 4.3 % BW of the issue's independent check."""
    from loadcarriage_ros.core.pipeline import load_config
    from loadcarriage_ros.studies.validation import fit_transfer, validate_trial
    fit = fit_transfer(trials["w"][2])
    # the Zeni heel strike is early (data README: plate HS of walking5's right foot 2.374 s)
    assert 0.0 < fit["hs_offset_s"] < 0.05 and fit["n_hs"] >= 1
    assert abs(fit["to_offset_s"]) < 0.03
    assert 0.0 < fit["r_to"] < 0.8
    tr, plates, base = trials["g"]
    cfg = untuned(72.6, r_to=fit["r_to"])
    v = validate_trial(tr.frames, cfg, plates, hs_offset_s=fit["hs_offset_s"],
                       to_offset_s=fit["to_offset_s"], reference=trials["ref"])
    for side in ("right", "left"):
        assert v.summary[side]["vertical"]["rmse_bw_pct"] < 4.3, v.summary[side]
        assert v.summary[side]["vertical"]["rmse_bw_pct"] < \
            base.summary[side]["vertical"]["rmse_bw_pct"]
        assert v.summary[side]["ap"]["rmse_bw_pct"] < 3.0
    # the totals do not depend on the split
    assert v.summary["total"] == base.summary["total"]


def test_fitted_on_gait2354_judged_on_walking5(trials):
    from loadcarriage_ros.core.pipeline import load_config
    from loadcarriage_ros.studies.validation import fit_transfer, validate_trial
    fit = fit_transfer(trials["g"][2])
    assert fit["n_hs"] >= 3 and 0.0 < fit["hs_offset_s"] < 0.05
    tr, plates, base = trials["w"]
    cfg = untuned(tr.body_mass, r_to=fit["r_to"])
    v = validate_trial(tr.frames, cfg, plates, hs_offset_s=fit["hs_offset_s"],
                       to_offset_s=fit["to_offset_s"])
    # walking5's documented (Karatsidis-derived) threshold; the left foot's only plate contact
    # is partial (heel off plate 1) and is left out, so only the right foot is judged.
    assert [p[0] for p in v.masks.partial] == ["l"]
    for side in ("right",):
        assert v.summary[side]["vertical"]["rmse_bw_pct"] < 7.5, v.summary[side]
        assert v.summary[side]["vertical"]["r"] > 0.98, v.summary[side]


def test_offsets_remove_the_event_bias(trials):
    """After shifting by the fitted offsets, the matched kinematic events of the same trial
    sit on the plate events on average (the fit does what it says)."""
    from loadcarriage_ros.studies.validation import event_errors, fit_transfer, plate_events, \
        shift_events
    tr, plates, v = trials["g"]
    fit = fit_transfer(v)
    ev = shift_events(v.result.events, fit["hs_offset_s"], fit["to_offset_s"])
    errs = event_errors(ev, plate_events(plates), valid_t=v.result.states.t[v.masks.base])
    assert len(errs) == fit["n_hs"] + fit["n_to"]
    for kind in ("HS", "TO"):
        d = [e for _, k, _, e in errs if k == kind]
        assert abs(np.mean(d)) < 1e-9


# ------------------------------------------------------------------ walking5
def test_walking5_overground(capsys):
    s = run_json(w5_args(), capsys)
    check_shape(s, moments=False)
    tv, ta = s["total"]["vertical"], s["total"]["ap"]
    assert tv["r"] > 0.98 and tv["rmse_bw_pct"] < 7.5, tv
    assert ta["r"] > 0.9 and ta["rmse_bw_pct"] < 9.0, ta
    for side in ("right",):
        assert s[side]["vertical"]["r"] > 0.98 and s[side]["vertical"]["rmse_bw_pct"] < 7.5
        assert s[side]["ap"]["r"] > 0.9 and s[side]["ap"]["rmse_bw_pct"] < 9.0
    # the left foot's plate-1 contact is partial: counted, and left out
    pc = s["partial_contacts"]
    assert pc["count"] == 1 and pc["stances"][0]["foot"] == "l"
    assert "outside the plate outline" in pc["stances"][0]["why"]


def test_walking5_left_contact_is_partial_in_the_data(trials):
    """The measurement behind the partial-contact rule: plate 1's first loaded CoP sits at the
    plate's edge while the left heel marker is beyond that edge (the heel landed on the floor),
    so the plate sees the left foot only from its forefoot on. With the rule switched off the
    old comparison comes back (left foot compared over that stance)."""
    from loadcarriage_ros.core.pipeline import load_config
    from loadcarriage_ros.studies.validation import validate_trial
    tr, plates, v = trials["w"]
    fp = tr.plates
    k = fp.names.index("1")
    i0 = int(np.flatnonzero(np.nan_to_num(fp.vertical[:, k]) > 20)[0])
    edge_x = fp.corners[k][:, 0].max()
    assert abs(fp.cop[i0, k, 0] - edge_x) < 0.01           # first load at the plate edge
    heel = tr.markers.marker("LCAL")[:, 0]
    on = (tr.markers.t > fp.t[i0]) & (tr.markers.t < fp.t[i0] + 0.1)
    assert np.nanmin(heel[on]) > edge_x + 0.05              # the heel beyond it
    assert v.masks.partial and v.summary["left"]["vertical"]["r"] != v.summary["left"]["vertical"]["r"]
    off = validate_trial(tr.frames, untuned(tr.body_mass), plates,
                         partial_contacts=False)
    assert off.summary["partial_contacts"]["count"] == 0 and off.masks.foot[:, 1].sum() > \
        v.masks.foot[:, 1].sum()


def test_cop_leaving_the_foot_leaves_the_stance_out(trials):
    """MOT plates: a stance whose measured CoP is moved 30 cm off the foot is left out of that
    foot's comparison (and of the total), counted; the other foot is untouched."""
    from loadcarriage_ros.core.pipeline import load_config
    from loadcarriage_ros.io.opensim import ForcePlateData
    from loadcarriage_ros.studies.validation import validate_trial
    tr, plates, v = trials["g"]
    assert v.summary["partial_contacts"]["count"] == 0
    cop = plates.cop.copy()
    sel = (plates.t > 0.7) & (plates.t < 1.3)
    cop[sel, 0, 0] += 0.3
    moved = ForcePlateData(t=plates.t, names=plates.names, force=plates.force, cop=cop,
                           moment=plates.moment, up=plates.up, rate=plates.rate,
                           loaded_threshold=plates.loaded_threshold, source="moved",
                           meta=dict(plates.meta))
    w = validate_trial(tr.frames, untuned(72.6), moved)
    pc = w.summary["partial_contacts"]
    assert pc["count"] == 1 and pc["stances"][0]["foot"] == "r"
    assert "CoP off the foot" in pc["stances"][0]["why"]
    t = w.result.states.t
    assert not w.masks.foot[(t > 0.8) & (t < 1.2), 0].any()
    np.testing.assert_array_equal(w.masks.foot[:, 1], v.masks.foot[:, 1])


def test_walking5_masks(trials):
    """Off-plate stance runs (kinematic) are left out of their foot and of the total; edge frames
    are never compared; the total is the intersection of the feet."""
    tr, plates, v = trials["w"]
    m = v.masks
    t = v.result.states.t
    assert not (m.foot & m.edge[:, None]).any() and not (m.total & m.edge).any()
    np.testing.assert_array_equal(m.total, m.foot.all(axis=1))
    assert m.off_plate, "walking5 has steps off the plates"
    stance = v.result.contact.stance
    for foot, a, b in m.off_plate:
        j = "rl".index(foot)
        inside = (t >= a - 0.1) & (t <= b + 0.1)
        assert not m.foot[inside, j].any()
        # and the kinematics really put that foot in stance there, with no plate loaded
        run = (t >= a) & (t <= b)
        assert stance[run, j].all()
        assert v.measured.loaded[run, j].mean() < 0.5
    # each compared stance frame of a foot is on a plate (loaded) or within the event error
    for j in range(2):
        sel = m.foot[:, j] & stance[:, j]
        if sel.any():
            assert v.measured.loaded[sel, j].mean() > 0.9
    # and no frame of a partial stance is compared for that foot
    for foot, a, b, _ in m.partial:
        assert not m.foot[(t >= a) & (t <= b), "rl".index(foot)].any()


# ------------------------------------------------------------------ synthetic checks
def _plates(t, fx, fy, copx):
    n = t.size
    force = np.zeros((n, 2, 3))
    force[:, 0, 0], force[:, 0, 1] = fx, fy
    cop = np.full((n, 2, 3), np.nan)
    cop[:, 0, 0] = copx
    return ForcePlateData(t=t, names=("r", "l"), force=force, cop=cop,
                          moment=np.zeros((n, 2, 3)), up="+Y", rate=600.0)


def test_frame_interval_means_are_exact_for_polynomials():
    """Box-car means over [t_k - dt/2, t_k + dt/2) of a linear force equal its value at t_k
    (10 plate samples per frame, symmetric); a quadratic's mean has the known + h^2/12 term;
    the CoP is the Fy-weighted mean."""
    from loadcarriage_ros.studies.validation import plates_to_frames
    ts = np.arange(0, 1200) / 600.0 + 0.5 / 600.0      # samples at the centres of 1/600 bins
    tf = np.arange(2, 118) / 60.0
    fy = 500.0 + 300.0 * ts
    fx = 40.0 * ts ** 2
    copx = 0.2 + 0.1 * ts
    m = plates_to_frames(_plates(ts, fx, fy, copx), tf)
    np.testing.assert_allclose(m.force[:, 0, 1], 500.0 + 300.0 * tf, rtol=1e-12)
    h = 1 / 60.0
    # discrete mean of 10 symmetric samples of t^2: t^2 + (h^2 - (h/10)^2) / 12
    np.testing.assert_allclose(m.force[:, 0, 0], 40 * (tf ** 2 + (h ** 2 - (h / 10) ** 2) / 12),
                               rtol=1e-10)
    rows = np.arange(2, 118)[:, None] * 10 + np.arange(-5, 5)[None, :]   # samples per frame
    w, c = fy[rows], copx[rows]
    np.testing.assert_allclose(m.cop_x[:, 0], (w * c).sum(1) / w.sum(1), rtol=1e-12)
    assert m.complete.all() and np.isnan(m.cop_x[:, 1]).all()
    # a frame whose interval leaves the record is not compared
    m2 = plates_to_frames(_plates(ts, fx, fy, copx), np.arange(0, 125) / 60.0)
    assert not m2.complete[0] and not m2.complete[-1] and np.isnan(m2.force[-1]).all()


def test_lowpass_keeps_slow_and_removes_fast_force():
    from loadcarriage_ros.studies.validation import lowpass_plates
    ts = np.arange(0, 6000) / 600.0
    slow = 300 * np.sin(2 * np.pi * 1.0 * ts)
    fast = 50 * np.sin(2 * np.pi * 40.0 * ts)
    f = lowpass_plates(_plates(ts, 0 * ts, 700 + slow + fast, 0 * ts), 6.0)
    mid = slice(1200, 4800)
    # 4th-order zero-phase at 6 Hz: |H(1 Hz)|^2 ~ 1, |H(40 Hz)|^2 ~ 2e-7
    np.testing.assert_allclose(f.force[mid, 0, 1], 700 + slow[mid], atol=0.5)


def test_cli_errors_name_the_file(tmp_path, capsys):
    args = g2354_args()
    i = args.index("--grf")
    bad = list(args)
    bad[i + 1] = str(tmp_path / "missing.mot")
    capsys.readouterr()
    assert main(bad) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing.mot" in err[0] and "not found" in err[0]
    nogrf = args[:i] + args[i + 2:]
    assert main(nogrf) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "subject01_walk1.trc" in err[0] and "force plates" in err[0]
    trunc = tmp_path / "grf_truncated.mot"
    trunc.write_text("".join((G2354 / "subject01_walk1_grf.mot").read_text()
                             .splitlines(keepends=True)[:300]))
    bad[i + 1] = str(trunc)
    assert main(bad) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "grf_truncated.mot" in err[0] and "nRows" in err[0]
    assert main(args + ["--grf-cutoff", "fast"]) == 2
    assert "--grf-cutoff" in capsys.readouterr().err


def test_plot_is_written(tmp_path, capsys):
    png = tmp_path / "fig" / "g.png"
    capsys.readouterr()
    assert main(g2354_args() + ["--plot", str(png)]) == 0
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    assert str(png) in capsys.readouterr().out


def test_measured_double_support_of_a_known_linear_transfer():
    """Right foot unloads and left foot loads linearly over 1.0-1.2 s (total 700 N): one episode,
    events at the 20 N crossings, trailing share = 1 - (t - 1.0) / 0.2 and Fx/Fy as built."""
    from loadcarriage_ros.studies.validation import measured_double_supports
    ts = np.arange(0, 2400) / 1000.0
    p = np.clip((ts - 1.0) / 0.2, 0, 1)
    right = np.where(ts < 1.4, 700 * (1 - p), 0.0)
    left = 700 * p
    n = ts.size
    force = np.zeros((n, 2, 3))
    force[:, 0, 1], force[:, 1, 1] = right, left
    force[:, 0, 0] = 0.1 * right + 0.2 * right * p      # Fx/Fy of the trailing foot: 0.1 + 0.2 p
    fp = ForcePlateData(t=ts, names=("r", "l"), force=force, cop=np.full((n, 2, 3), np.nan),
                        moment=np.zeros((n, 2, 3)), up="+Y", rate=1000.0)
    eps = measured_double_supports(fp)
    assert len(eps) == 1
    e = eps[0]
    assert e["leading"] == "l"
    assert abs(e["t_hs"] - (1.0 + 0.2 * 20 / 700)) <= 1e-3
    assert abs(e["t_to"] - (1.0 + 0.2 * 680 / 700)) <= 1e-3
    tt = e["t_hs"] + e["p"] * (e["t_to"] - e["t_hs"])
    np.testing.assert_allclose(e["share"], 1 - (tt - 1.0) / 0.2, atol=1e-12)
    ok = np.isfinite(e["ratio"])
    np.testing.assert_allclose(e["ratio"][ok], 0.1 + 0.2 * (tt[ok] - 1.0) / 0.2, atol=1e-12)


def test_plates_show_the_double_supports_of_the_data_readme():
    """gait2354: three double supports (left TO 0.787, right TO 1.408, left TO 2.017 after the
    right/left/right heel strikes 0.617, 1.245, 1.852 of ../shared/data/README.md)."""
    from loadcarriage_ros.io.opensim import read_grf_mot
    from loadcarriage_ros.studies.validation import measured_double_supports
    if not (G2354 / "subject01_walk1_grf.mot").exists():
        pytest.skip(f"../shared/data not found: {G2354}")
    eps = measured_double_supports(read_grf_mot(G2354 / "subject01_walk1_grf.mot"))
    got = [(e["leading"], round(e["t_hs"], 2), round(e["t_to"], 2)) for e in eps]
    assert got == [("r", 0.62, 0.79), ("l", 1.25, 1.41), ("r", 1.85, 2.02)]


def test_moments_driven_by_the_plates_agree_with_opensim(trials):
    """Our ID driven by the measured plates (what OpenSim's ID used) against OpenSim's moments:
    with the same forces two inverse dynamics must agree closely at the ankle and knee (the
    sign mapping +1 included); the kinematics-only moments are further off."""
    from loadcarriage_ros.studies.validation import (measured_ground_id, plate_driven_moments,
                                                     validate_trial)
    tr, plates, _ = trials["g"]
    from loadcarriage_ros.core.pipeline import load_config
    v = validate_trial(tr.frames, load_config(body_mass=72.6, pack=None), plates,
                       reference=trials["ref"])
    idm = measured_ground_id(v)
    assert idm.rejected.sum() <= 2          # only frames whose plate interval is incomplete
    mm = plate_driven_moments(v, trials["ref"])
    for j in ("ankle_r", "ankle_l"):
        assert mm[j]["r"] > 0.98 and mm[j]["rmse_nm"] < 10.0, (j, mm[j])
    for j in ("knee_r", "knee_l"):
        assert mm[j]["r"] > 0.9 and mm[j]["rmse_nm"] < 15.0, (j, mm[j])
    for j in ("hip_r", "hip_l"):
        assert mm[j]["r"] > 0.7, (j, mm[j])
    for j, d in v.summary["moments"].items():
        assert d["rmse_nm"] > mm[j]["rmse_nm"], j


def test_lowpass_refuses_plates_with_a_gap():
    from loadcarriage_ros.core.errors import DataError
    from loadcarriage_ros.studies.validation import lowpass_plates
    ts = np.arange(0, 3000) / 600.0
    ts = np.delete(ts, np.arange(1000, 1010))            # 10 samples missing
    fp = _plates(ts, 0 * ts, 700 + 0 * ts, 0 * ts)
    fp.source = "gappy.mot"
    with pytest.raises(DataError, match="gappy.mot.*not uniformly spaced"):
        lowpass_plates(fp, 6.0)


def test_json_is_strict_when_a_number_is_undefined():
    """A statistic that cannot be computed is null in the JSON, never NaN."""
    from loadcarriage_ros.commands.validate import _finite_or_null
    out = json.dumps(_finite_or_null({"a": {"r": float("nan"), "x": 1.5}, "b": [float("inf")]}),
                     allow_nan=False)
    assert json.loads(out) == {"a": {"r": None, "x": 1.5}, "b": [None]}
