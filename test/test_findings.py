"""The functions behind the report's findings (studies/sweep/findings.py) on hand-built rows,
and on a small grid of the bundled trial where physics says what they must return."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from loadcarriage_ros.studies import sweep

BAG = Path(__file__).resolve().parents[1] / "bags" / "gait2354_walk1"


def _rows():
    # k x zeta grid; MEE written so that, by hand:
    #   zeta 0.1: k 0.2 -> 0.4 -> 0.6: 200, 205, 203  (lower at lower k: pair 1 yes, pair 2 no)
    #   zeta 0.2: k 0.2 -> 0.4 -> 0.6: 201, 202, 204  (yes, yes)
    # damping at each k (0.1 -> 0.2): 200 -> 201 (rises), 205 -> 202 (falls), 203 -> 204 (rises)
    mee = {(0.2, 0.1): 200.0, (0.4, 0.1): 205.0, (0.6, 0.1): 203.0,
           (0.2, 0.2): 201.0, (0.4, 0.2): 202.0, (0.6, 0.2): 204.0}
    rows = []
    for (k, z), m in mee.items():
        r = {"k": k, "zeta": z, "mee_mean_J": m}
        for j in sweep.JOINT_NAMES:
            r[f"mee_{j}_J"] = 1.0
        r["mee_knee_r_J"] = m / 10.0          # 20.0 .. 20.5
        r["mee_hip_l_J"] = 5.0 + (k == 0.6) * 0.05
        rows.append(r)
    return rows


def test_spread_by_hand():
    assert sweep.spread(_rows()) == (200.0, 205.0, pytest.approx(0.025))


def test_neighbour_pairs_by_hand():
    assert sweep.neighbour_pairs(_rows(), "k", "zeta", "mee_mean_J", True) == (3, 4)
    assert sweep.neighbour_pairs(_rows(), "zeta", "k", "mee_mean_J", False) == (1, 3)


def test_joint_ranges_and_varying_joints_by_hand():
    r = sweep.joint_ranges(_rows())
    assert r["knee_r"] == (20.0, 20.5, pytest.approx(0.5))
    assert r["hip_l"][2] == pytest.approx(0.05)
    assert r["neck"] == (1.0, 1.0, 0.0)
    assert sweep.varying_joints(_rows(), 0.1) == ["knee_r"]
    assert sweep.varying_joints(_rows(), 0.01) == ["knee_r", "hip_l"]


@pytest.mark.parametrize("position", ["loaded", "unloaded"])
def test_only_leg_joints_change_across_the_grid_on_the_bundled_trial(position):
    """A pack on the trunk cannot change the neck, shoulder and elbow loads (their subtrees do
    not contain the trunk), and with the shipped map the waist does not bend (omphalion on the
    hip-centre-to-C7 line), so its MEE is zero: across the grid only hips, knees and ankles
    change, whichever the position convention."""
    if not BAG.is_dir():
        pytest.skip(f"bundled bag not found: {BAG}")
    from dataclasses import replace
    frames, cfg, base, _ = sweep.load_inputs(BAG)
    base = replace(base, position=position)
    prep = sweep.prepare_trial(frames, cfg)
    rows = [sweep.summary_row(prep, sweep.evaluate(prep, s.pack_model(base)), s)
            for s in sweep.parameter_grid((0.2, 0.6, 1.0), (0.15, 0.6), unloaded=False)]
    rng = sweep.joint_ranges(rows)
    for j in ("neck", "shoulder_r", "shoulder_l", "elbow_r", "elbow_l"):
        assert rng[j][2] < 1e-9, (j, rng[j])
    assert rng["waist"][1] < 1e-9
    legs = {f"{j}_{s}" for j in ("hip", "knee", "ankle") for s in "rl"}
    assert set(sweep.varying_joints(rows, 0.1)) <= legs
    assert len(sweep.varying_joints(rows, 0.1)) >= 4
    for r in rows:
        assert sum(r[f"mee_{j}_J"] for j in sweep.JOINT_NAMES) == pytest.approx(r["mee_mean_J"],
                                                                               rel=1e-12)


def test_flags_resonance_and_weight_helpers_by_hand():
    rows = [dict(loaded=1, frames_out_of_travel=0, frames_tensile=0, f_n_hz=1.0, mean_pack_Fy_N=-98.0),
            dict(loaded=1, frames_out_of_travel=3, frames_tensile=0, f_n_hz=1.6, mean_pack_Fy_N=-98.3),
            dict(loaded=1, frames_out_of_travel=0, frames_tensile=2, f_n_hz=1.8, mean_pack_Fy_N=-97.9),
            dict(loaded=0, frames_out_of_travel=9, frames_tensile=9, f_n_hz=float("nan"),
                 mean_pack_Fy_N=float("nan"))]
    assert sweep.flagged_sets(rows) == rows[1:3]
    assert sweep.near_resonance(rows[:3], 1.57, 0.15) == rows[1:3]     # |f - 1.57| < 0.2355
    assert sweep.near_resonance(rows[:3], 1.57, 0.05) == rows[1:2]
    assert sweep.weight_deviation(rows, 98.1) == pytest.approx(0.2 / 98.1)


# ----------------------------------------------------------------------------- report findings
def test_trend_lines_agree_with_neighbour_pairs_by_hand():
    rows = _rows()
    lines = sweep.trend_lines(rows, "k", "zeta")
    assert [(x["other"], x["first"], x["last"], x["steps_up"], x["steps"]) for x in lines] == \
        [(0.1, 200.0, 203.0, 1, 2), (0.2, 201.0, 204.0, 2, 2)]
    # 'MEE lower at the lower k' in a pair is 'MEE rises with k' in that step
    hit, n = sweep.neighbour_pairs(rows, "k", "zeta", "mee_mean_J", True)
    assert (sum(x["steps_up"] for x in lines), sum(x["steps"] for x in lines)) == (hit, n)
    assert sweep.step_frequency({"cycle_s": [0.5, 1.75]}) == pytest.approx(1.6)
    rows = [dict(r, loaded=1) for r in rows]
    assert sweep.loaded_row(rows, 0.4, 0.2)["mee_mean_J"] == 202.0
    with pytest.raises(KeyError):
        sweep.loaded_row(rows, 0.5, 0.2)


def test_narrowest_window_is_centred_on_the_flat_part():
    """MEE = 200 + (ln k)^2 is flattest around k = 1 and symmetric in ln k: the narrowest window
    spanning a 4-5-fold stiffness range straddles k = 1 (first * last = 1 within a scan step)."""
    ks = [1.25 ** i for i in range(-12, 13)]
    rows = [dict(loaded=1, zeta=0.05, k=k, mee_mean_J=200.0 + np.log(k) ** 2) for k in ks]
    sp, a, b = sweep.narrowest_window(rows, 0.05)
    assert 4.0 <= b["k"] / a["k"] <= 5.0 + 1e-9
    assert 1 / 1.25 - 1e-9 <= a["k"] * b["k"] <= 1.25 + 1e-9
    assert sp == pytest.approx(max(np.log(a["k"]) ** 2, np.log(b["k"]) ** 2) / 200.0)
    assert sweep.narrowest_window(rows[:5], 0.05) is None          # 1.25^4 < 4: no window


def test_k0_findings_and_one_percent_by_hand():
    def st(K0, spread, mee_k, mee_z, peak, fn):
        return dict(K0=K0, pos="loaded", mee=(100.0, 100.0 * (1 + spread), spread), mee_k=mee_k,
                    mee_zeta=mee_z, peak_k=peak, fn=fn)
    stats = [st(400.0, 0.005, (10, 16), (2, 15), (16, 16), (0.45, 1.0)),
             st(1600.0, 0.04, (5, 16), (9, 15), (12, 16), (0.9, 2.0)),
             st(6400.0, 0.02, (12, 16), (8, 15), (3, 16), (1.8, 4.0))]
    f = sweep.k0_findings(stats)
    assert f["peak_every_pair"] == [400.0]
    assert f["spread_below_1pct"] == [400.0]
    assert f["mee_k_most"] == [400.0, 6400.0]          # 2 * count > pairs
    assert f["mee_zeta_most"] == [1600.0, 6400.0]
    assert f["smallest"]["K0"] == 400.0
    o = sweep.one_percent_holds(stats, [], (0.05,), step_hz=1.6)
    assert [s["K0"] for s in o["below"]] == [400.0] and o["windows"] == []
    assert [s["K0"] for s in o["straddling"]] == [1600.0]   # 0.9 < 1.6 < 2.0 only


def test_plate_findings_by_hand():
    cmp = sweep.MeeComparison(joint_names=("hip_r", "knee_r", "ankle_r"), cycles=[(0.0, 1.0)],
                              mee_kinematics=np.array([[10.0, 25.0, 12.0]]),
                              mee_plates=np.array([[11.0, 20.0, 14.5]]))
    assert sweep.largest_differences(cmp, ["hip_r", "knee_r", "ankle_r"], 2) == \
        [("knee_r", 5.0), ("ankle_r", -2.5)]

    def summ(v, ap, cop):
        return {s: {"vertical": {"rmse_bw_pct": v}, "ap": {"rmse_bw_pct": ap}, "cop_rmse_mm": cop}
                for s in ("right", "left")}
    a, b = sweep.foot_fit(summ(5.0, 2.0, 30.0)), sweep.foot_fit(summ(7.0, 1.0, 60.0))
    assert a == {"vertical": [5.0, 5.0], "ap": [2.0, 2.0], "cop": [30.0, 30.0]}
    assert sweep.better_rule({"linear": a, "smooth": b}) == "linear"
    assert sweep.better_rule({"linear": b, "smooth": a}) == "smooth"
    c = sweep.foot_fit(summ(4.0, 1.0, 90.0))             # better force, worse CoP: no winner
    assert sweep.better_rule({"linear": a, "smooth": c}) is None


@pytest.fixture(scope="module")
def bundled_grid():
    if not BAG.is_dir():
        pytest.skip(f"bundled bag not found: {BAG}")
    from dataclasses import replace
    frames, cfg, base, _ = sweep.load_inputs(BAG)
    prep = sweep.prepare_trial(frames, cfg)
    out = {}
    for position in ("loaded", "unloaded"):
        b = replace(base, position=position)
        sets = sweep.parameter_grid((0.2, 0.6, 1.0), (0.15, 0.6))
        rows, hist = [], {}
        for s in sets:
            res = sweep.evaluate(prep, s.pack_model(b))
            rows.append(sweep.summary_row(prep, res, s))
            hist[s.label] = sweep.history_table(prep, res)
        out[position] = (rows, hist)
    return base, out


def test_mean_load_increase_is_the_pack_weight(bundled_grid):
    """Same kinematics loaded and unloaded: by the whole-body balance (eq. 3a) the ground and
    each leg joint (r + l) carry the pack's load on the trunk at every frame, and over the steady
    (periodic) pack cycle its mean is the pack's weight."""
    from loadcarriage_ros.core.constants import G
    _, out = bundled_grid
    rows, _ = out["loaded"]
    un = next(r for r in rows if not r["loaded"])
    W = 10.0 * G                                  # parameter_grid's pack mass
    for r in (r for r in rows if r["loaded"]):
        inc = sweep.mean_load_increase(r, un, W)
        assert inc["ground"]["per_weight"] == pytest.approx(1.0, abs=0.02)
        for j in sweep.LEG_JOINTS:
            assert inc[j]["per_weight"] == pytest.approx(inc["ground"]["per_weight"], abs=1e-6)
        ch = {x["column"]: x for x in sweep.peak_changes(r, un, W)}
        assert ch["peak_ground_Fy_r_N"]["change"] > 0          # the pack adds to the peak


def test_pack_force_at_ground_peak_is_in_right_stance(bundled_grid):
    """The right foot's vertical ground force peaks while the right foot is on the ground
    (stance is about the first 60 % of the cycle from right heel strike), when the pack presses
    down on the trunk (negative vertical force on it)."""
    _, out = bundled_grid
    rows, hist = out["loaded"]
    for r in (r for r in rows if r["loaded"]):
        pct, fy = sweep.pack_force_at_ground_peak(hist[r["label"]])
        assert 0.0 <= pct <= 65.0
        assert fy < 0.0


def test_position_conventions_from_the_static_sag(bundled_grid):
    """Unloaded-spring reading: the loaded pack hangs its static sag m_p g / K below d_y, and
    over a periodic cycle the mean spring force is the weight, so the mean position at k = 20 %
    is W / K0 (1/0.2 - 1/1) lower than at k = 100 %; with the loaded position held fixed the
    mean position hardly moves across the grid."""
    from loadcarriage_ros.core.constants import G
    base, out = bundled_grid
    W = 10.0 * G                                  # parameter_grid's pack mass
    expected = W / base.K0 * (1 / 0.2 - 1 / 1.0)
    rows_u, _ = out["unloaded"]
    loaded_u = [r for r in rows_u if r["loaded"]]
    drop = sweep.mean_position(loaded_u, 1.0) - sweep.mean_position(loaded_u, 0.2)
    assert drop == pytest.approx(expected, rel=0.05)
    gf, gu = sweep.grid_summary(out["loaded"][0]), sweep.grid_summary(rows_u)
    assert gf["position"][1] - gf["position"][0] < 0.05 * expected
    assert gu["position"][1] - gu["position"][0] == pytest.approx(expected, rel=0.05)
    assert gf["mee_k"][1] == 4 and gf["mee_zeta"][1] == 3     # 3 k x 2 zeta
