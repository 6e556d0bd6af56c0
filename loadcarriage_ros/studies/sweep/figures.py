"""Figures of the suspension study in the paper's form (Ren, Jones & Howard 2005, Figs 5-11).

Inputs: a sweep folder written by ``loadcarriage sweep`` (``sweep.csv``, ``history_<label>.csv``;
studies/sweep/engine.py documents every column and sign). Time axes are 0-100 % of the gait
cycle = frames i0..i1 of the steady pack cycle (right heel strike to right heel strike); legs
and ground are the right side (the cycle foot). Forces as the sweep defines them: the pack's
wrench on the trunk (eq. 9; vertical negative = pressing down), joint forces of the parent on
the child (vertical = global Y, negative = compressive; shear = global X), ground force on the
foot. Matplotlib with the Agg backend; every PNG is FIGSIZE at DPI (fixed pixel size).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from ...core.errors import DataError
from ...io.tables import read_csv, read_history
from ..plotting import pyplot, save
from .engine import SuspensionSet
from .files import history_filename

DPI = 100
FIGSIZE = (7.0, 8.0)          #: inches: every figure is 700 x 800 px
FIGSIZE_WIDE = (7.0, 4.5)     #: Fig. 9: 700 x 450 px

#: File names written by :func:`make_figures` (prefix ``report_``).
FIGURES: tuple[str, ...] = (
    "fig5_pack", "fig6_ground", "fig7_joint_vertical", "fig8_joint_shear", "fig9_mee",
    "fig10_pack_stiffness", "fig11_vertical_stiffness")



def _cycle(h: dict[str, np.ndarray]):
    m = h["in_cycle"] > 0.5
    if m.sum() < 4:
        raise DataError("history has fewer than 4 frames in the gait cycle (in_cycle)")
    return m


def _load(sweep_dir: Path, label: str) -> dict[str, np.ndarray]:
    p = sweep_dir / history_filename(label)
    if not p.is_file():
        raise DataError(f"{p}: no time history for set {label!r}; run the sweep with "
                        f"--history including it")
    return read_history(p)


def fig5_pack(h: dict, title: str, path: Path) -> Path:
    """Fig. 5: relative pack displacement u_rel (mm), vertical and horizontal pack force and
    the pack moment on the trunk over one gait cycle."""
    plt = pyplot()
    m = _cycle(h)
    x = h["cycle_pct"][m]
    fig, ax = plt.subplots(4, 1, figsize=FIGSIZE, sharex=True)
    for a, (col, scale, lab) in zip(ax, (("u_rel_m", 1000.0, "(a) pack slide u_rel (mm)"),
                                         ("pack_Fy_N", 1.0, "(b) vertical force (N)"),
                                         ("pack_Fx_N", 1.0, "(c) horizontal force (N)"),
                                         ("pack_M_Nm", 1.0, "(d) moment (N m)"))):
        a.plot(x, h[col][m] * scale, "k-", lw=1.5)
        a.axhline(0.0, color="0.7", lw=0.8)
        a.set_ylabel(lab, fontsize=8)
        a.grid(alpha=0.3)
    ax[-1].set_xlabel("gait cycle (%)")
    ax[-1].set_xlim(0, 100)
    fig.suptitle(f"Pack motion and load on the trunk, {title}", fontsize=10)
    fig.tight_layout()
    return save(fig, path, DPI)


def _compare(hs: Sequence[tuple[str, dict, dict]], panels, title: str, path: Path) -> Path:
    """Panels (column, label) over the cycle for several histories (name, table, style)."""
    plt = pyplot()
    fig, ax = plt.subplots(len(panels), 1, figsize=FIGSIZE, sharex=True)
    for a, (col, lab) in zip(np.atleast_1d(ax), panels):
        for name, h, style in hs:
            m = _cycle(h)
            a.plot(h["cycle_pct"][m], h[col][m], label=name, **style)
        a.axhline(0.0, color="0.7", lw=0.8)
        a.set_ylabel(lab, fontsize=8)
        a.grid(alpha=0.3)
    np.atleast_1d(ax)[0].legend(fontsize=8)
    np.atleast_1d(ax)[-1].set_xlabel("gait cycle (%)")
    np.atleast_1d(ax)[-1].set_xlim(0, 100)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save(fig, path, DPI)


def fig9_mee(rows: list[dict], path: Path) -> Path:
    """Fig. 9: MEE per gait cycle vs relative stiffness k (%) for each damping ratio (grid rows),
    with the unloaded value as a line when present."""
    plt = pyplot()
    grid = [r for r in rows if r.get("role") == "grid"]
    if not grid:
        raise DataError("sweep.csv has no grid rows for Fig. 9")
    fig, a = plt.subplots(figsize=FIGSIZE_WIDE)
    for z in sorted({r["zeta"] for r in grid}):
        rs = sorted((r for r in grid if r["zeta"] == z), key=lambda r: r["k"])
        a.plot([100 * r["k"] for r in rs], [r["mee_mean_J"] for r in rs], "o-",
               label=f"zeta = {100 * z:g} %")
    a.set_xlabel("relative stiffness k = K/K0 (%)")
    a.set_ylabel("MEE per gait cycle (J)")
    K0 = grid[0].get("K0_N_per_m", math.nan)
    un = [r for r in rows if r.get("role") == "unloaded"]
    sub = f"K0 = {K0:g} N/m, pack {grid[0]['pack_mass_kg']:g} kg"
    if un:
        sub += f"; unloaded (same kinematics) {un[0]['mee_mean_J']:.1f} J"
    a.set_title(f"Mechanical energy expenditure vs suspension\n{sub}", fontsize=9)
    a.grid(alpha=0.3)
    a.legend(fontsize=8)
    fig.tight_layout()
    return save(fig, path, DPI)


def scan_figure(rows, info, path):
    """Peak vertical pack force and MEE against the pack's natural frequency (scan sweep)."""
    plt = pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(FIGSIZE_WIDE[0], 6.0), sharex=True)
    for z in sorted({r["zeta"] for r in rows if r["loaded"]}):
        rs = sorted((r for r in rows if r["loaded"] and r["zeta"] == z), key=lambda r: r["k"])
        fn = [r["f_n_hz"] for r in rs]
        ax[0].plot(fn, [r["peak_pack_Fy_N"] for r in rs], "o-", ms=3, label=f"zeta = {100 * z:g} %")
        ax[1].plot(fn, [r["mee_mean_J"] for r in rs], "o-", ms=3, label=f"zeta = {100 * z:g} %")
    from .findings import step_frequency
    fs = step_frequency(info)
    un = [r for r in rows if not r["loaded"]]
    for a in ax:
        for mult, ls in ((1, "--"), (2, ":")):
            a.axvline(mult * fs, color="r", ls=ls, lw=0.8)
        a.grid(alpha=0.3)
    if un:
        ax[1].axhline(un[0]["mee_mean_J"], color="0.5", lw=0.8, label="unloaded")
    ax[0].set_ylabel("peak vertical pack force (N)")
    ax[1].set_ylabel("MEE per cycle (J)")
    ax[1].set_xlabel("pack natural frequency sqrt(K/m_p)/2pi (Hz); red: step frequency and 2x")
    ax[0].legend(fontsize=8)
    ax[1].legend(fontsize=8)
    fig.suptitle("Stiffness scan: the pack's resonance with the step frequency", fontsize=10)
    fig.tight_layout()
    return save(fig, path, DPI)


def position_figure(rows, rows_u, meta, meta_u, path):
    """MEE (a) and the loaded pack's mean position along the trunk (b) against k, per zeta,
    with the loaded position held fixed (solid) and in the unloaded-spring convention (dashed)."""
    plt = pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(FIGSIZE_WIDE[0], 6.0), sharex=True)
    styles = {meta["position_convention"]: "-", meta_u["position_convention"]: "--"}
    for rs_all, m in ((rows, meta), (rows_u, meta_u)):
        grid = [r for r in rs_all if r["role"] == "grid"]
        for i, z in enumerate(sorted({r["zeta"] for r in grid})):
            rs = sorted((r for r in grid if r["zeta"] == z), key=lambda r: r["k"])
            ks = [100 * r["k"] for r in rs]
            lab = (f"zeta {100 * z:g} %, "
                   f"{'position fixed' if m['position_convention'] == 'loaded' else 'unloaded spring'}")
            c = f"C{i}"
            ax[0].plot(ks, [r["mee_mean_J"] for r in rs], "o" + styles[m["position_convention"]],
                       color=c, ms=3, label=lab)
            ax[1].plot(ks, [1000 * r["pack_position_m"] for r in rs],
                       "o" + styles[m["position_convention"]], color=c, ms=3)
    ax[0].set_ylabel("MEE per cycle (J)")
    ax[1].set_ylabel("loaded pack's mean position\nalong the trunk from its COM (mm)")
    ax[1].set_xlabel("relative stiffness k = K/K0 (%)")
    for a in ax:
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=6, ncol=2)
    fig.suptitle("Where the pack sits: loaded position held fixed (solid) vs the paper's "
                 "unloaded-spring reading (dashed)", fontsize=9)
    fig.tight_layout()
    return save(fig, path, DPI)


def make_figures(sweep_dir, out_dir, *, reference: tuple[float, float] = (1.0, 0.05),
                 compare: Sequence[tuple[float, float]] = ((0.4, 0.05), (0.7, 0.05), (1.0, 0.05)),
                 prefix: str = "report_") -> list[Path]:
    """Write the seven PNGs (:data:`FIGURES`) from a sweep folder into ``out_dir``.

    ``reference`` (k, zeta): the loaded set of Figs 5-8 (default k = 100 %, zeta = 5 %, the
    paper's test pack as its Figs 10-11 suggest); ``compare``: the sets of Figs 10-11. Their
    histories and the unloaded one must be in the sweep folder (DataError otherwise)."""
    sweep_dir = Path(sweep_dir)
    csv_path = sweep_dir / "sweep.csv"
    if not csv_path.is_file():
        raise DataError(f"{csv_path}: not found; run `loadcarriage sweep --output {sweep_dir}` first")
    rows = read_csv(csv_path)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ref_label = SuspensionSet(*reference).label
    ref = _load(sweep_dir, ref_label)
    un = _load(sweep_dir, "unloaded")
    mass = next((r["pack_mass_kg"] for r in rows if r.get("label") == ref_label), math.nan)
    ref_name = f"{mass:g} kg, k = {100 * reference[0]:g} %, zeta = {100 * reference[1]:g} %"
    paths = [fig5_pack(ref, ref_name, out / f"{prefix}fig5_pack.png")]
    pair = [("unloaded", un, dict(color="0.5", lw=1.0)), (ref_name, ref, dict(color="k", lw=2.0))]
    paths.append(_compare(pair, (("ground_Fx_r_N", "(a) horizontal ground force (N)"),
                                 ("ground_Fy_r_N", "(b) vertical ground force (N)"),
                                 ("ground_M_r_Nm", "(c) ground moment about ankle (N m)")),
                          "Right foot ground reaction, loaded vs unloaded (same kinematics)",
                          out / f"{prefix}fig6_ground.png"))
    paths.append(_compare(pair, tuple((f"{j}_r_vertical_N", f"({c}) {j} vertical force (N)")
                                      for c, j in zip("abc", ("hip", "knee", "ankle"))),
                          "Right leg vertical joint force (parent on child; < 0 = compressive)",
                          out / f"{prefix}fig7_joint_vertical.png"))
    paths.append(_compare(pair, tuple((f"{j}_r_shear_N", f"({c}) {j} shear force, global X (N)")
                                      for c, j in zip("abc", ("hip", "knee", "ankle"))),
                          "Right leg shear joint force (global horizontal, parent on child)",
                          out / f"{prefix}fig8_joint_shear.png"))
    paths.append(fig9_mee(rows, out / f"{prefix}fig9_mee.png"))
    styles = [dict(lw=1.2, ls=ls) for ls in ("--", "-.", "-", ":", (0, (1, 1)))]
    cmp = [(f"k = {100 * k:g} %, zeta = {100 * z:g} %", _load(sweep_dir, SuspensionSet(k, z).label),
            styles[i % len(styles)]) for i, (k, z) in enumerate(compare)]
    paths.append(_compare(cmp, (("pack_Fx_N", "(a) horizontal force (N)"),
                                ("pack_Fy_N", "(b) vertical force (N)"),
                                ("pack_M_Nm", "(c) moment (N m)")),
                          "Pack load on the trunk for several stiffnesses",
                          out / f"{prefix}fig10_pack_stiffness.png"))
    paths.append(_compare(cmp, (("hip_r_vertical_N", "(a) hip vertical (N)"),
                                ("knee_r_vertical_N", "(b) knee vertical (N)"),
                                ("ankle_r_vertical_N", "(c) ankle vertical (N)"),
                                ("ground_Fy_r_N", "(d) ground vertical (N)")),
                          "Right leg vertical joint and ground forces for several stiffnesses",
                          out / f"{prefix}fig11_vertical_stiffness.png"))
    return paths


__all__ = ["make_figures", "scan_figure", "position_figure", "FIGURES", "DPI", "FIGSIZE",
           "FIGSIZE_WIDE", "fig5_pack", "fig9_mee"]
