"""Findings of the suspension study: functions of the sweep's tidy rows that return data.

Each takes the rows of ``sweep.csv`` (:func:`.engine.summary_row`, or :func:`..io.tables.read_csv`
of a written sweep) and answers one question the paper's Results ask (Ren, Jones & Howard 2005,
Figs 5-11; MODEL.md "Experiment and results"): how large the MEE differences over the grid are,
in which direction MEE and the peak pack force move with stiffness and damping, which joints
carry the change, which sets leave their travel. ``commands/report.py`` only formats what these
return (tested in test/test_findings.py).
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from ...core.errors import DataError
from .engine import JOINT_NAMES, LEG_JOINTS


def spread(rows: Sequence[Mapping[str, Any]], col: str = "mee_mean_J") -> tuple[float, float, float]:
    """(min, max, (max - min) / min) of ``col`` over ``rows`` (the paper's 'MEE differences')."""
    v = [float(r[col]) for r in rows]
    if not v:
        raise DataError(f"spread: no rows for {col}")
    lo, hi = min(v), max(v)
    return lo, hi, (hi - lo) / lo


def neighbour_pairs(rows: Sequence[Mapping[str, Any]], along: str, other: str, col: str,
                    lower_at_lower: bool = True) -> tuple[int, int]:
    """Over neighbouring pairs of the grid in ``along`` (``other`` held fixed), how many have
    ``col`` lower at the lower ``along`` value (``lower_at_lower``, e.g. 'MEE falls with lower
    k') or lower at the higher one ('falls with more damping'); returns (count, pairs)."""
    n = hit = 0
    for v in sorted({round(float(r[other]), 9) for r in rows}):
        rs = sorted((r for r in rows if abs(float(r[other]) - v) < 1e-9), key=lambda r: r[along])
        for a, b in zip(rs, rs[1:]):
            n += 1
            hit += int(a[col] < b[col]) if lower_at_lower else int(b[col] < a[col])
    return hit, n


def joint_ranges(rows: Sequence[Mapping[str, Any]],
                 joints: Sequence[str] = JOINT_NAMES) -> dict[str, tuple[float, float, float]]:
    """Per joint, (min, max, max - min) of its MEE (``mee_<joint>_J``) over ``rows``."""
    out = {}
    for j in joints:
        v = [float(r[f"mee_{j}_J"]) for r in rows]
        out[j] = (min(v), max(v), max(v) - min(v))
    return out


def varying_joints(rows: Sequence[Mapping[str, Any]], min_range_J: float = 0.1) -> list[str]:
    """Joints whose MEE changes by more than ``min_range_J`` over ``rows`` (largest first)."""
    r = joint_ranges(rows)
    return sorted((j for j, (_, _, d) in r.items() if d > min_range_J), key=lambda j: -r[j][2])


def flagged_sets(rows: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """Loaded rows whose analysis window has frames beyond the travel or a tensile suspension
    force (``frames_out_of_travel`` / ``frames_tensile`` > 0)."""
    return [r for r in rows if r.get("loaded") and (r["frames_out_of_travel"] > 0
                                                    or r["frames_tensile"] > 0)]


def near_resonance(rows: Sequence[Mapping[str, Any]], f_peak: float,
                   frac: float = 0.15) -> list[Mapping[str, Any]]:
    """Rows whose natural frequency lies within ``frac`` of ``f_peak`` (a resonance found on
    the stiffness scan)."""
    return [r for r in rows if abs(r["f_n_hz"] - f_peak) < frac * f_peak]


def weight_deviation(rows: Sequence[Mapping[str, Any]], weight_N: float) -> float:
    """Largest |mean vertical pack force + weight| / weight over the loaded rows (the mean
    force on the trunk is -weight for a periodic pack cycle)."""
    return max(abs(-float(r["mean_pack_Fy_N"]) - weight_N) / weight_N
               for r in rows if r.get("loaded"))




# ----------------------------------------------------------------------------- report findings
def step_frequency(info: Mapping[str, Any]) -> float:
    """Steps per second of the analysed gait cycle: 2 / period (two steps per cycle), from
    the sweep's ``info["cycle_s"]`` = (t[i0], t[i1])."""
    a, b = info["cycle_s"]
    return 2.0 / (b - a)


def loaded_row(rows: Sequence[Mapping[str, Any]], k: float, zeta: float) -> Mapping[str, Any]:
    """The loaded row of the set (k, zeta); KeyError when the sweep does not hold it."""
    for r in rows:
        if r["loaded"] and abs(r["k"] - k) < 1e-9 and abs(r["zeta"] - zeta) < 1e-9:
            return r
    raise KeyError((k, zeta))


def grid_rows(rows: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """The rows of the k x zeta grid (``role == "grid"``: not the unloaded reference, not the
    added history sets)."""
    return [r for r in rows if r["role"] == "grid"]


def mean_load_increase(loaded: Mapping[str, Any], unloaded: Mapping[str, Any], weight_N: float,
                       joints: Sequence[str] = LEG_JOINTS) -> dict[str, dict[str, float]]:
    """Loaded minus unloaded cycle means of the vertical force, total ground (``ground``) and
    per leg joint (r + l, parent on child, negative = compressive), with the increase as a
    fraction of the pack weight (positive = more load carried: ground up, joints more
    compressive). Same kinematics loaded and unloaded, so by the whole-body balance (eq. 3a)
    the ground and every leg joint carry, over a periodic cycle, the pack's weight: each
    ``per_weight`` is close to 1."""
    out = {}
    d = loaded["mean_ground_Fy_N"] - unloaded["mean_ground_Fy_N"]
    out["ground"] = dict(unloaded=unloaded["mean_ground_Fy_N"], loaded=loaded["mean_ground_Fy_N"],
                         difference=d, per_weight=d / weight_N)
    for j in joints:
        c = f"mean_joint_Fy_{j}_N"
        d = loaded[c] - unloaded[c]
        out[j] = dict(unloaded=unloaded[c], loaded=loaded[c], difference=d,
                      per_weight=-d / weight_N)
    return out


#: The peaks (right side) the report compares loaded vs unloaded: (column, name, vertical?).
PEAK_COLUMNS: tuple[tuple[str, str, bool], ...] = (
    ("peak_ground_Fy_r_N", "ground vertical", True), ("peak_ground_Fx_r_N", "ground horizontal", False),
    ("peak_hip_r_vertical_N", "hip vertical", True), ("peak_knee_r_vertical_N", "knee vertical", True),
    ("peak_ankle_r_vertical_N", "ankle vertical", True), ("peak_hip_r_shear_N", "hip shear (X)", False),
    ("peak_knee_r_shear_N", "knee shear (X)", False), ("peak_ankle_r_shear_N", "ankle shear (X)", False))


def peak_changes(loaded: Mapping[str, Any], unloaded: Mapping[str, Any],
                 weight_N: float) -> list[dict[str, Any]]:
    """Per :data:`PEAK_COLUMNS` entry: {column, name, vertical, unloaded, loaded, change,
    per_weight} (change = loaded - unloaded peak magnitude, N; per_weight = change / weight)."""
    out = []
    for col, name, vertical in PEAK_COLUMNS:
        d = loaded[col] - unloaded[col]
        out.append(dict(column=col, name=name, vertical=vertical, unloaded=unloaded[col],
                        loaded=loaded[col], change=d, per_weight=d / weight_N))
    return out


def pack_force_at_ground_peak(history: Mapping[str, np.ndarray]) -> tuple[float, float]:
    """(cycle %, vertical pack force on the trunk, N) at the frame of the analysis window where
    the right ground vertical force peaks (its largest magnitude), from a set's time history
    (:func:`.engine.history_table`)."""
    m = history["in_cycle"] > 0.5
    i = int(np.argmax(np.abs(history["ground_Fy_r_N"][m])))
    return float(history["cycle_pct"][m][i]), float(history["pack_Fy_N"][m][i])


def trend_lines(rows: Sequence[Mapping[str, Any]], along: str, other: str,
                col: str = "mee_mean_J") -> list[dict[str, Any]]:
    """Per value of ``other`` (ascending), the line of ``rows`` along ``along`` (ascending):
    {other, first, last, steps_up, steps} of ``col`` (steps_up = neighbouring steps where it
    rises with ``along``)."""
    out = []
    for v in sorted({round(float(r[other]), 9) for r in rows}):
        rs = sorted((r for r in rows if abs(float(r[other]) - v) < 1e-9), key=lambda r: r[along])
        x = [r[col] for r in rs]
        out.append(dict(other=v, first=x[0], last=x[-1], steps=len(x) - 1,
                        steps_up=sum(1 for a, b in zip(x, x[1:]) if b > a)))
    return out


def grid_summary(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """What the report says of one k x zeta grid: MEE (min, max, spread), the neighbouring
    pairs where MEE falls with lower k / with more damping and where the peak vertical pack
    force falls with lower k (count, pairs), the pack's mean position and peak vertical force
    ranges and the natural frequencies (min, max)."""
    g = grid_rows(rows)
    lo, hi, spr = spread(g)
    pos = [r["pack_position_m"] for r in g]
    pk = [r["peak_pack_Fy_N"] for r in g]
    fn = [r["f_n_hz"] for r in g]
    return dict(mee=(lo, hi, spr),
                mee_k=neighbour_pairs(g, "k", "zeta", "mee_mean_J", True),
                mee_zeta=neighbour_pairs(g, "zeta", "k", "mee_mean_J", False),
                peak_k=neighbour_pairs(g, "k", "zeta", "peak_pack_Fy_N", True),
                position=(min(pos), max(pos), float(np.mean(pos))), peak=(min(pk), max(pk)),
                fn=(min(fn), max(fn)))


def mean_position(rows: Sequence[Mapping[str, Any]], k: float) -> float:
    """Mean over the damping ratios of the loaded pack's mean position at stiffness k."""
    v = [r["pack_position_m"] for r in rows if abs(r["k"] - k) < 1e-9]
    return sum(v) / len(v)


def pack_peak_steps(rows: Sequence[Mapping[str, Any]], ks: Sequence[float],
                    zetas: Sequence[float]) -> list[tuple[float, list[float]]]:
    """Per zeta, the peak vertical pack force (N) of each k in ``ks`` (the report's table)."""
    return [(z, [loaded_row(rows, k, z)["peak_pack_Fy_N"] for k in ks]) for z in zetas]


def scan_extremes(rows: Sequence[Mapping[str, Any]], zeta: float) -> dict[str, Any]:
    """On a stiffness scan at one damping ratio: the loaded set with the largest peak vertical
    pack force (``resonance``), the softest and the stiffest set, and the MEE (min, max)."""
    rs = sorted((r for r in rows if r["loaded"] and abs(r["zeta"] - zeta) < 1e-9),
                key=lambda r: r["k"])
    if not rs:
        raise DataError(f"scan_extremes: no loaded rows at zeta = {zeta}")
    m = [r["mee_mean_J"] for r in rs]
    return dict(resonance=max(rs, key=lambda r: r["peak_pack_Fy_N"]), softest=rs[0],
                stiffest=rs[-1], mee=(min(m), max(m)))


def narrowest_window(rows: Sequence[Mapping[str, Any]], zeta: float, *, ratio: tuple[float, float]
                     = (4.0, 5.0), min_sets: int = 3):
    """The window of consecutive loaded scan sets at ``zeta`` (ascending k) spanning a stiffness
    ratio between ``ratio`` (the paper's grid k = 20..100 % spans 5) with the smallest MEE
    spread: (spread, first row, last row), or None when no window of ``min_sets`` fits."""
    rs = sorted((r for r in rows if r["loaded"] and abs(r["zeta"] - zeta) < 1e-9),
                key=lambda r: r["k"])
    best = None
    for a in rs:
        w = [r for r in rs if a["k"] <= r["k"] <= ratio[1] * a["k"] + 1e-12]
        if len(w) < min_sets or w[-1]["k"] < ratio[0] * a["k"]:
            continue
        sp = spread(w)[2]
        if best is None or sp < best[0]:
            best = (sp, w[0], w[-1])
    return best


def largest_differences(comparison, names: Sequence[str], n: int = 4,
                        cycle: int = 0) -> list[tuple[str, float]]:
    """The ``n`` joints of ``names`` with the largest |kinematics-only - plate-driven| MEE
    (``mee_plates.MeeComparison``), largest first: [(joint, difference J)]."""
    idx = list(comparison.joint_names)
    d = {j: float(comparison.difference[cycle, idx.index(j)]) for j in names}
    return [(j, d[j]) for j in sorted(names, key=lambda j: -abs(d[j]))[:n]]


def foot_fit(summary: Mapping[str, Any]) -> dict[str, list[float]]:
    """Per-foot fit of a validation summary (``validation.Validation.summary``), right / left:
    vertical and fore-aft force RMSE (% BW) and CoP RMSE (mm, NaN when not computed)."""
    sides = ("right", "left")
    return dict(vertical=[summary[s]["vertical"]["rmse_bw_pct"] for s in sides],
                ap=[summary[s]["ap"]["rmse_bw_pct"] for s in sides],
                cop=[summary[s].get("cop_rmse_mm", math.nan) for s in sides])


def better_rule(fits: Mapping[str, Mapping[str, Sequence[float]]]) -> str | None:
    """The double-support rule (key of ``fits``, :func:`foot_fit` per rule) whose mean vertical
    force RMSE and mean CoP RMSE are both the lowest, or None when no rule wins on both."""
    for name, f in fits.items():
        others = [g for k, g in fits.items() if k != name]
        if all(np.mean(f["vertical"]) < np.mean(g["vertical"]) and np.mean(f["cop"]) < np.mean(g["cop"])
               for g in others):
            return name
    return None


def k0_findings(stats: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Which of several grids (:func:`grid_summary` of each, with its ``K0``) reproduce which of
    the paper's findings: lists of the K0 where the peak vertical pack force falls with lower k
    in every pair (``peak_every_pair``), where the MEE spread is below 1 % (``spread_below_1pct``),
    where the MEE falls with lower k / with more damping in most pairs; and the grid of the
    smallest spread (``smallest``)."""
    def where(pred):
        return [st["K0"] for st in stats if pred(st)]
    return dict(peak_every_pair=where(lambda st: st["peak_k"][0] == st["peak_k"][1]),
                spread_below_1pct=where(lambda st: st["mee"][2] < 0.01),
                mee_k_most=where(lambda st: 2 * st["mee_k"][0] > st["mee_k"][1]),
                mee_zeta_most=where(lambda st: 2 * st["mee_zeta"][0] > st["mee_zeta"][1]),
                smallest=min(stats, key=lambda st: st["mee"][2]))


def one_percent_holds(stats: Sequence[Mapping[str, Any]], scan_rows: Sequence[Mapping[str, Any]],
                      zetas: Sequence[float], step_hz: float) -> dict[str, Any]:
    """How far the paper's 'MEE differences below 1 %' holds: the grids (``stats``, as for
    :func:`k0_findings`) whose spread is below 1 % (``below``) and the smallest (``smallest``);
    per scan damping ratio the narrowest window of a 4-5-fold stiffness range
    (:func:`narrowest_window`) as (zeta, spread, f_n first, f_n last) (``windows``), those of
    them below 1 % (``windows_below``), and the grids whose natural frequencies straddle the
    step frequency (``straddling``)."""
    windows = []
    for z in zetas:
        w = narrowest_window(scan_rows, z)
        if w is not None:
            windows.append((z, w[0], w[1]["f_n_hz"], w[2]["f_n_hz"], w[2]["k"] / w[1]["k"]))
    return dict(below=[st for st in stats if st["mee"][2] < 0.01],
                smallest=min(stats, key=lambda st: st["mee"][2]), windows=windows,
                windows_below=[w for w in windows if w[1] < 0.01],
                straddling=[st for st in stats if st["fn"][0] < step_hz < st["fn"][1]])


__all__ = ["spread", "neighbour_pairs", "joint_ranges", "varying_joints", "flagged_sets",
           "near_resonance", "weight_deviation", "step_frequency", "loaded_row", "grid_rows",
           "mean_load_increase", "PEAK_COLUMNS", "peak_changes", "pack_force_at_ground_peak",
           "trend_lines", "grid_summary", "mean_position", "pack_peak_steps", "scan_extremes",
           "narrowest_window", "largest_differences", "foot_fit", "better_rule", "k0_findings",
           "one_percent_holds"]
