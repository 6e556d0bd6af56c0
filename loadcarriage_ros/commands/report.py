"""`loadcarriage report`: the paper's suspension study on a bag, as Markdown with figures.

One command regenerates ``<output>/report.md``, ``<output>/figures/report_*.png`` and the data
behind them (``<output>/report_data/paper`` = the paper's grid with the Figs 10-11 histories,
``<output>/report_data/scan`` = a stiffness scan across natural frequencies). Every number in the
report is read from those sweeps (loadcarriage_ros/study.py defines the columns).
"""

from __future__ import annotations

import argparse
import math

HELP = ("run the paper's suspension study on a bag (grid sweep, stiffness scan, figures) and "
        "write report.md comparing each finding with the paper")

#: Stiffness scan of the report: f_n = f_n(k=1) sqrt(k) from about 0.5 to 6 Hz.
SCAN_K = tuple(round(0.0625 * (9.0 / 0.0625) ** (i / 24), 4) for i in range(25))
SCAN_ZETA = (0.05, 0.30)
#: Other reference stiffnesses for the paper's grid (N/m): f_n(k = 1) = 1.0 and 4.0 Hz for 10 kg.
K0_ALT = (400.0, 6400.0)


def add_arguments(p: argparse.ArgumentParser) -> None:
    from .sweep import add_common
    add_common(p)
    p.add_argument("--output", "-o", default="docs",
                   help="folder of report.md (figures/ and report_data/ beside it; default docs)")


def _ns(args, **kw):
    d = dict(vars(args))
    d.update(kw)
    return argparse.Namespace(**d)


def run(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path
    from .. import study
    from ..figures import make_figures
    from .sweep import sweep_from_args

    out = Path(args.output)
    data = out / "report_data"
    t0 = time.perf_counter()
    paper, meta = sweep_from_args(args, list(study.PAPER_K), list(study.PAPER_ZETA),
                                  list(study.PAPER_HISTORY), data / "paper")
    scan, _ = sweep_from_args(args, list(SCAN_K), list(SCAN_ZETA), [], data / "scan",
                              unloaded_history=False)
    alt = []
    for K0 in K0_ALT:
        r, m = sweep_from_args(_ns(args, K0=K0), list(study.PAPER_K), list(study.PAPER_ZETA), [],
                               data / f"K0_{K0:g}", unloaded_history=False)
        alt.append((K0, r))
    figs = make_figures(data / "paper", out / "figures", reference=(1.0, 0.05),
                        compare=study.PAPER_HISTORY)
    figs.append(_scan_figure(scan.rows, paper.info, out / "figures" / "report_fn_scan.png"))
    total = time.perf_counter() - t0
    text = render(paper, scan, meta, args, total, alt)
    (out / "report.md").write_text(text)
    print(f"report: {out / 'report.md'} with {len(figs)} figures in {out / 'figures'}; "
          f"paper grid {paper.wall_s:.2f} s, scan {scan.wall_s:.2f} s, total {total:.1f} s")
    return 0


# ----------------------------------------------------------------------------- helpers
def _f(x, nd=1):
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{nd}f}"


def _by(rows, k, z):
    for r in rows:
        if r["loaded"] and abs(r["k"] - k) < 1e-9 and abs(r["zeta"] - z) < 1e-9:
            return r
    raise KeyError((k, z))


def _near_resonance(hist, f_peak, K0):
    """Sentences on which of the Figs 10-11 sets sit near the zeta = 5 % resonance."""
    near = [r for r in hist if abs(r["f_n_hz"] - f_peak) < 0.15 * f_peak]
    low = min(hist, key=lambda r: r["peak_pack_Fy_N"])
    out = []
    if near:
        out.append(f"With K0 = {K0:g} N/m the set(s) " + ", ".join(
            f"k = {100 * r['k']:g} % (f_n = {r['f_n_hz']:.2f} Hz, peak {r['peak_pack_Fy_N']:.0f} N)"
            for r in near) + " sit within 15 % of the resonance.")
    out.append(f"Of the three, k = {100 * low['k']:g} % has the lowest peak "
               f"({low['peak_pack_Fy_N']:.0f} N).")
    return out


def _pairs(grid, along, other, falling_when_lower, col="mee_mean_J"):
    """Over neighbouring grid pairs in ``along`` (``other`` fixed): how many have ``col`` lower
    at the lower ``along`` value (falling_when_lower) or at the higher one; (count, pairs)."""
    n = fall = 0
    for v in sorted({round(r[other], 9) for r in grid}):
        rs = sorted((r for r in grid if abs(r[other] - v) < 1e-9), key=lambda r: r[along])
        for a, b in zip(rs, rs[1:]):
            n += 1
            if falling_when_lower and a[col] < b[col]:
                fall += 1
            if not falling_when_lower and b[col] < a[col]:
                fall += 1
    return fall, n


def _k0_conclusion(stats) -> str:
    """Which K0 reproduces which of the paper's findings (from the sensitivity sweeps)."""
    def names(pred):
        ks = [f"{st['K0']:g}" for st in stats if pred(st)]
        return ", ".join(ks) + " N/m" if ks else "none of them"
    best = min(stats, key=lambda st: st["spread"])
    return ("Of these K0: the peak vertical pack force falls with lower stiffness in every pair "
            f"at {names(lambda st: st['peak'][0] == st['peak'][1])}; the MEE spread is below 1 % "
            f"at {names(lambda st: st['spread'] < 0.01)} (smallest {100 * best['spread']:.1f} % "
            f"at K0 = {best['K0']:g} N/m); the MEE falls with lower stiffness in most pairs at "
            f"{names(lambda st: 2 * st['mee_k'][0] > st['mee_k'][1])} and with more damping in "
            f"most pairs at {names(lambda st: 2 * st['mee_z'][0] > st['mee_z'][1])}. The side of "
            "the step-frequency resonance the grid lies on decides the directions; the paper's "
            "text does not give its test pack's K0, so which side it was on cannot be checked.")


def _step_frequency(info) -> float:
    a, b = info["cycle_s"]
    return 2.0 / (b - a)


def _scan_figure(rows, info, path):
    """Peak vertical pack force and MEE against the pack's natural frequency (scan sweep)."""
    from ..figures import DPI, FIGSIZE_WIDE, _plt
    plt = _plt()
    fig, ax = plt.subplots(2, 1, figsize=(FIGSIZE_WIDE[0], 6.0), sharex=True)
    for z in sorted({r["zeta"] for r in rows if r["loaded"]}):
        rs = sorted((r for r in rows if r["loaded"] and r["zeta"] == z), key=lambda r: r["k"])
        fn = [r["f_n_hz"] for r in rs]
        ax[0].plot(fn, [r["peak_pack_Fy_N"] for r in rs], "o-", ms=3, label=f"zeta = {100 * z:g} %")
        ax[1].plot(fn, [r["mee_mean_J"] for r in rs], "o-", ms=3, label=f"zeta = {100 * z:g} %")
    fs = _step_frequency(info)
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
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def render(paper, scan, meta, args, total_s, alt=()) -> str:
    """The Markdown text of the report from the two sweeps (numbers only from their rows)."""
    import numpy as np
    from .. import study
    from ..core.pack import G

    rows = paper.rows
    un = next(r for r in rows if not r["loaded"])
    grid = [r for r in rows if r["role"] == "grid"]
    loaded = [r for r in rows if r["loaded"]]
    mp = float(meta["pack_mass_kg"])
    W = mp * G
    info = paper.info
    a, b = info["cycle_s"]
    T = b - a
    fs = 2.0 / T
    K0 = meta["K0_N_per_m"]
    fn1 = math.sqrt(K0 / mp) / (2 * math.pi)
    ref = _by(rows, 1.0, 0.05)
    L = []
    add = L.append
    add("# The paper's suspension study on the bundled trial\n")
    add("Regenerate everything on this page (numbers, figures, data) with one command from the "
        "repository root:\n")
    add("```\nloadcarriage report --bag bags/gait2354_walk1 --output docs\n```\n")
    add(f"It runs the paper's grid (k = K/K0 = {', '.join(f'{100 * k:g}' for k in study.PAPER_K)} % "
        f"x zeta = {', '.join(f'{100 * z:g}' for z in study.PAPER_ZETA)} %, plus the Figs 10-11 sets "
        "k = 40, 70, 100 % at zeta = 5 % and the unloaded reference) with `loadcarriage sweep`, a "
        f"stiffness scan (k = {SCAN_K[0]:g}..{SCAN_K[-1]:g} at zeta = 5 % and 30 %), and "
        "`loadcarriage figures`. The data behind the numbers: `docs/report_data/paper/sweep.csv` "
        "(one row per set; columns defined in `loadcarriage_ros/study.py`), the time histories "
        "`history_*.csv` beside it, and `docs/report_data/scan/sweep.csv`.\n")
    add("## Method, and what is not the paper's\n")
    add(f"* Trial: `{meta['bag']}` (OpenSim gait2354 subject, {meta['body_mass_kg']:g} kg, "
        f"{info['rate_hz']:.0f} Hz markers, treadmill; the pelvis moves "
        f"{info['pelvis_mean_vx_m_per_s']:+.3f} m/s over the cycle, so the walking speed is the "
        "belt's, about 1.1 m/s). One complete gait cycle (right heel strike to right heel strike) "
        f"lies in the 2.5 s: frames {info['cycle_rows'][0]}..{info['cycle_rows'][1]}, "
        f"{a:.3f}-{b:.3f} s (period {T:.3f} s, step frequency {fs:.2f} Hz). Every number below is "
        "from that one cycle.\n"
        "* The paper's method: zero-phase batch kinematics (4th-order Butterworth, 6 Hz), the pack "
        "ODE (eq. 8) repeated over the gait cycle until steady, inverse dynamics from kinematics "
        "only, MEE = integral of the summed |joint power| over the cycle.\n"
        "* **Loaded and unloaded use the same kinematics**, with the pack on and off: the "
        "kinematics, gait events and contact are computed once and every set only changes the pack "
        "(this is the paper's simulation method, which neglects gait changes caused by the load; "
        "the paper's subject did walk both conditions, at 1.12 and 1.17 m/s, so its loaded-minus-"
        "unloaded differences also contain gait changes, ours do not). Each row of the sweep "
        "equals a direct `run_batch` for the same parameters (`test/test_sweep.py`).\n"
        f"* Pack: {mp:g} kg, COM {abs(meta['pack_geometry']['d_x']):.2f} m behind and "
        f"{meta['pack_geometry']['d_y']:.2f} m above the trunk COM, I_p = "
        f"{meta['pack_geometry']['inertia']:g} kg m^2 (assumed: the paper gives none). K0 = "
        f"{K0:g} N/m (the paper does not give its test pack's K0; this default puts the 10 kg "
        f"pack at f_n = {fn1:.2f} Hz for k = 100 %, MODEL.md's 'soft pack near 2 Hz'). Strap "
        f"supports {meta['pack_geometry']['shoulder_y']:+.2f} m (shoulder) and "
        f"{meta['pack_geometry']['hip_y']:+.2f} m (hip belt) along the trunk from its COM, hip "
        f"belt share of the tangential load {meta['pack_geometry']['hip_tangential_share']:g}.\n"
        "* Signs: pack force and moment are the pack's load ON THE TRUNK (eq. 9), global axes "
        "(vertical < 0 = pressing down; moment counter-clockwise about +Z positive, +Z to the "
        "subject's right); joint forces are those of the parent on the child (vertical = global "
        "Y, < 0 = compressive; **shear = global X**, forward positive); ground force on the foot. "
        "Peak = largest magnitude over the cycle, range = max - min.\n")
    add(f"Run time: the paper's grid ({len(paper.sets)} sets x {paper.frames} frames) took "
        f"{paper.wall_s:.2f} s on {paper.workers} process(es) after {paper.prepare_s * 1000:.0f} ms "
        f"of kinematics; the scan ({len(scan.sets)} sets) {scan.wall_s:.2f} s; the whole report "
        f"{total_s:.1f} s (`bench/bench_sweep.py` measures serial vs parallel).\n")

    # ---------------------------------------------------------------- finding 1
    add("## 1. Pack motion and pack load over a cycle (paper Fig. 5)\n")
    add("![Fig. 5](figures/report_fig5_pack.png)\n")
    dev = max(abs(-r["mean_pack_Fy_N"] - W) / W for r in loaded)
    add("| quantity | paper (10 kg, 1.12 m/s) | here (k = 100 %, zeta = 5 %) |\n| --- | --- | --- |")
    add(f"| mean vertical pack force | compressive, = pack weight (98 N) | "
        f"{_f(ref['mean_pack_Fy_N'])} N (pack weight {W:.1f} N); over all {len(loaded)} loaded "
        f"sets the mean is within {100 * dev:.2f} % of the weight |")
    add(f"| vertical pack force, min..max | about -200..0 N scale (Fig. 10b) | "
        f"{_f(ref['min_pack_Fy_N'])}..{_f(ref['max_pack_Fy_N'])} N |")
    add(f"| horizontal pack force | about zero mean | mean {_f(ref['mean_pack_Fx_N'])} N, "
        f"{_f(ref['min_pack_Fx_N'])}..{_f(ref['max_pack_Fx_N'])} N |")
    add(f"| pack moment on the trunk | counter-clockwise all cycle (pack behind) | "
        f"{_f(ref['min_pack_M_Nm'])}..{_f(ref['max_pack_M_Nm'])} N m "
        f"({'one sign, counter-clockwise, all cycle' if ref['min_pack_M_Nm'] > 0 else 'changes sign'}) |")
    add(f"| relative pack displacement | 0-40 mm scale | u_rel {_f(1000 * ref['min_u_rel_m'])}.."
        f"{_f(1000 * ref['max_u_rel_m'])} mm (range {_f(1000 * ref['range_u_rel_m'])} mm) |\n")
    add("The mean vertical force equals the weight because the steady pack cycle is periodic: "
        "over a cycle the pack's mean acceleration is the trunk's velocity change over the cycle "
        "divided by the period, which is small for a steady gait (the residual here is the real "
        "trial's not quite periodic trunk motion). This holds for every stiffness and damping "
        "(tested: `test/test_sweep.py`). "
        + (f"The displacement range ({1000 * ref['range_u_rel_m']:.0f} mm) is larger than the "
           "paper's 0-40 mm scale: with zeta = 5 % (our choice for the paper's unstated test-pack "
           "damping, after its Figs 10-11) and f_n near the step frequency the pack swings far "
           "(section 4).\n" if ref["range_u_rel_m"] > 0.040 else
           f"The displacement range ({1000 * ref['range_u_rel_m']:.0f} mm) fits the paper's "
           "0-40 mm scale.\n"))

    # ---------------------------------------------------------------- finding 2
    add("## 2. Ground reactions and lower-limb joint forces, loaded vs unloaded (paper Figs 6-8)\n")
    add("![Fig. 6](figures/report_fig6_ground.png)\n")
    add("![Fig. 7](figures/report_fig7_joint_vertical.png)\n")
    add("![Fig. 8](figures/report_fig8_joint_shear.png)\n")
    add("Cycle means of the vertical force summed over both legs (N; joint forces parent on "
        "child, negative = compressive) and their increase with the pack:\n")
    add("| quantity | unloaded | loaded (k 100 %, zeta 5 %) | loaded - unloaded | / pack weight |\n"
        "| --- | --- | --- | --- | --- |")
    d = ref["mean_ground_Fy_N"] - un["mean_ground_Fy_N"]
    add(f"| total ground vertical force | {_f(un['mean_ground_Fy_N'])} | "
        f"{_f(ref['mean_ground_Fy_N'])} | {_f(d)} | {_f(d / W, 3)} |")
    for j in study.LEG_JOINTS:
        c = f"mean_joint_Fy_{j}_N"
        d = ref[c] - un[c]
        add(f"| {j} vertical force (r + l) | {_f(un[c])} | {_f(ref[c])} | {_f(d)} | "
            f"{_f(-d / W, 3)} |")
    add("")
    add("Peaks over the cycle, right side (N):\n")
    add("| quantity | unloaded | loaded | change | change / pack weight |\n| --- | --- | --- | --- | --- |")
    for col, name in (("peak_ground_Fy_r_N", "ground vertical"), ("peak_ground_Fx_r_N", "ground horizontal"),
                      ("peak_hip_r_vertical_N", "hip vertical"), ("peak_knee_r_vertical_N", "knee vertical"),
                      ("peak_ankle_r_vertical_N", "ankle vertical"), ("peak_hip_r_shear_N", "hip shear (X)"),
                      ("peak_knee_r_shear_N", "knee shear (X)"), ("peak_ankle_r_shear_N", "ankle shear (X)")):
        d = ref[col] - un[col]
        add(f"| {name} | {_f(un[col])} | {_f(ref[col])} | {d:+.1f} | {_f(d / W, 2)} |")
    add("")
    vr = [(ref[c] - un[c]) / W for c in ("peak_ground_Fy_r_N", "peak_hip_r_vertical_N",
                                        "peak_knee_r_vertical_N", "peak_ankle_r_vertical_N")]
    hr = [ref[c] - un[c] for c in ("peak_ground_Fx_r_N", "peak_hip_r_shear_N",
                                   "peak_knee_r_shear_N", "peak_ankle_r_shear_N")]
    vmin, vmax, hmin, hmax = min(vr), max(vr), min(hr), max(hr)
    h = paper.histories[ref["label"]]
    m = h["in_cycle"] > 0.5
    i = int(np.argmax(np.abs(h["ground_Fy_r_N"][m])))
    pk_pct, pk_fy = float(h["cycle_pct"][m][i]), float(h["pack_Fy_N"][m][i])
    add("Paper: horizontal and vertical ground reactions and lower-limb joint forces increase with "
        "the pack. Here the same, and by construction of the method: with identical kinematics "
        "the whole-body balance (eq. 3a) makes the total ground force grow by exactly the pack's "
        "load on the trunk at every frame, and each leg joint's force (r + l) by the same amount "
        "(tested frame by frame in `test/test_sweep.py`), so on average by the pack weight. "
        f"The vertical peaks grow by {vmin:.2f}-{vmax:.2f} times the pack weight, because at "
        f"the frame of the loaded right ground-force peak ({pk_pct:.0f} % of the cycle) the pack "
        f"presses on the trunk with {-pk_fy:.0f} N, not its mean {W:.0f} N; the horizontal and "
        f"shear peaks grow by {hmin:.0f}-{hmax:.0f} N. The paper's "
        "loaded and unloaded trials differ also in gait (speed 1.12 vs 1.17 m/s), so its "
        "differences are not pure pack load.\n")

    # ---------------------------------------------------------------- finding 3
    add("## 3. Mechanical energy expenditure vs suspension (paper Fig. 9)\n")
    add("![Fig. 9](figures/report_fig9_mee.png)\n")
    mee = [r["mee_mean_J"] for r in grid]
    lo, hi = min(mee), max(mee)
    add("| | paper (75 kg, 1.12 m/s) | here |\n| --- | --- | --- |")
    add(f"| MEE per cycle over the grid | about 233-235 J | {lo:.1f}-{hi:.1f} J |")
    add(f"| spread (max - min) / min | < 1 % ('negligible') | {100 * (hi - lo) / lo:.1f} % |")
    add(f"| unloaded (same kinematics) | not given | {un['mee_mean_J']:.1f} J |")
    dirs_k, dirs_z = [], []
    for z in study.PAPER_ZETA:
        rs = sorted((r for r in grid if abs(r["zeta"] - z) < 1e-9), key=lambda r: r["k"])
        v = [r["mee_mean_J"] for r in rs]
        inc = sum(1 for x, y in zip(v, v[1:]) if y > x)
        dirs_k.append(f"zeta {100 * z:g} %: {v[0]:.1f} -> {v[-1]:.1f} J from k 20 to 100 % "
                      f"({inc} of {len(v) - 1} steps up)")
    for k in study.PAPER_K:
        rs = sorted((r for r in grid if abs(r["k"] - k) < 1e-9), key=lambda r: r["zeta"])
        v = [r["mee_mean_J"] for r in rs]
        dirs_z.append(f"k {100 * k:g} %: {v[0]:.1f} -> {v[-1]:.1f} J")
    nk_fall, nk = _pairs(grid, "k", "zeta", falling_when_lower=True)
    nz_fall, nz = _pairs(grid, "zeta", "k", falling_when_lower=False)
    add(f"| with stiffness | falls with lower stiffness | falls with lower k in {nk_fall} of {nk} "
        f"neighbouring pairs; {'; '.join(dirs_k)} |")
    add(f"| with damping (zeta 15 -> 60 %) | falls with more damping | falls with more damping in "
        f"{nz_fall} of {nz} neighbouring pairs; {'; '.join(dirs_z)} |\n")
    grid_sorted = sorted(grid, key=lambda r: (r["zeta"], r["k"]))
    add("| k (%) | zeta (%) | MEE (J) | peak vertical pack force (N) | its range (N) | u_rel range (mm) | "
        "peak shoulder normal / tangential (N) | peak hip belt normal / tangential (N) |")
    add("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in grid_sorted:
        add(f"| {100 * r['k']:g} | {100 * r['zeta']:g} | {r['mee_mean_J']:.1f} | "
            f"{r['peak_pack_Fy_N']:.1f} | {r['range_pack_Fy_N']:.1f} | {1000 * r['range_u_rel_m']:.1f} | "
            f"{r['peak_shoulder_normal_N']:.1f} / {r['peak_shoulder_tangential_N']:.1f} | "
            f"{r['peak_hip_normal_N']:.1f} / {r['peak_hip_tangential_N']:.1f} |")
    add("")
    spread = (hi - lo) / lo
    fn_lo, fn_hi = fn1 * math.sqrt(min(study.PAPER_K)), fn1 * math.sqrt(max(study.PAPER_K))
    level = ("lower than" if hi < 233 else "higher than" if lo > 235 else "overlapping")
    why = (f"the grid's natural frequencies ({fn_lo:.2f}-{fn_hi:.2f} Hz) straddle the step "
           f"frequency ({fs:.2f} Hz), so the pack's dynamic load, and with it the work at the "
           "waist, shoulders and legs, changes a lot across the grid (section 4)"
           if fn_lo < fs < fn_hi else
           f"the grid's natural frequencies ({fn_lo:.2f}-{fn_hi:.2f} Hz) lie on one side of the "
           f"step frequency ({fs:.2f} Hz)")
    add(f"The pack adds {lo - un['mee_mean_J']:.0f}-{hi - un['mee_mean_J']:.0f} J per cycle "
        f"({100 * (lo - un['mee_mean_J']) / un['mee_mean_J']:.0f}-"
        f"{100 * (hi - un['mee_mean_J']) / un['mee_mean_J']:.0f} %) to the same gait. The "
        "paper's absolute level (233-235 J) is for another subject at another speed, with its own "
        f"marker set and 120 Hz data; ours is {level} it. "
        + (f"**Our spread across the grid, {100 * spread:.1f} %, is not below 1 %**: with K0 = "
           f"{K0:g} N/m {why}. " if spread >= 0.01 else
           f"Our spread across the grid, {100 * spread:.2f} %, is below 1 % as in the paper "
           f"(K0 = {K0:g} N/m; {why}). ")
        + f"The MEE falls with lower stiffness in {nk_fall} of {nk} neighbouring pairs and with "
        f"more damping in {nz_fall} of {nz} (the paper: both, everywhere); the table lists each "
        "value as found.\n")

    # ---------------------------------------------------------------- finding 4
    add("## 4. Pack load and joint forces for k = 40, 70, 100 % at zeta = 5 % (paper Figs 10-11)\n")
    add("![Fig. 10](figures/report_fig10_pack_stiffness.png)\n")
    add("![Fig. 11](figures/report_fig11_vertical_stiffness.png)\n")
    add("| k (%) | f_n (Hz) | peak vertical pack force (N) | vs k = 100 % | range (N) | "
        "peak horizontal (N) | peak moment (N m) | peak hip / knee / ankle vertical, right (N) | "
        "peak ground vertical, right (N) |")
    add("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    hist = [_by(rows, k, z) for k, z in study.PAPER_HISTORY]
    for r in hist:
        add(f"| {100 * r['k']:g} | {r['f_n_hz']:.2f} | {r['peak_pack_Fy_N']:.1f} | "
            f"{100 * (r['peak_pack_Fy_N'] / ref['peak_pack_Fy_N'] - 1):+.0f} % | "
            f"{r['range_pack_Fy_N']:.1f} | {r['peak_pack_Fx_N']:.1f} | {r['peak_pack_M_Nm']:.1f} | "
            f"{r['peak_hip_r_vertical_N']:.0f} / {r['peak_knee_r_vertical_N']:.0f} / "
            f"{r['peak_ankle_r_vertical_N']:.0f} | {r['peak_ground_Fy_r_N']:.0f} |")
    add("")
    pf, pn = _pairs(grid, "k", "zeta", True, col="peak_pack_Fy_N")
    add("Peak vertical pack force (N) on the paper's grid; in brackets the change from the "
        f"next lower k. Lower stiffness gives a lower peak in {pf} of {pn} neighbouring pairs:\n")
    add("| zeta (%) | " + " | ".join(f"k {100 * k:g} %" for k in study.PAPER_K) + " |")
    add("| --- | " + " | ".join("---" for _ in study.PAPER_K) + " |")
    for z in study.PAPER_ZETA:
        v = [_by(rows, k, z)["peak_pack_Fy_N"] for k in study.PAPER_K]
        cells = [f"{v[0]:.1f}"] + [f"{y:.1f} ({100 * (y / x - 1):+.0f} %)" for x, y in zip(v, v[1:])]
        add(f"| {100 * z:g} | " + " | ".join(cells) + " |")
    add("")
    srows = [r for r in scan.rows if r["loaded"]]
    add("![stiffness scan](figures/report_fn_scan.png)\n")
    peak_at = {}
    for z in SCAN_ZETA:
        rs = sorted((r for r in srows if abs(r["zeta"] - z) < 1e-9), key=lambda r: r["k"])
        best = max(rs, key=lambda r: r["peak_pack_Fy_N"])
        peak_at[z] = best
        soft = rs[0]
        add(f"* zeta = {100 * z:g} %: the peak vertical pack force is largest, "
            f"{best['peak_pack_Fy_N']:.0f} N, at f_n = {best['f_n_hz']:.2f} Hz (k = "
            f"{100 * best['k']:.0f} %); the softest pack (f_n = {soft['f_n_hz']:.2f} Hz) gives "
            f"{soft['peak_pack_Fy_N']:.0f} N, the stiffest (f_n = {rs[-1]['f_n_hz']:.2f} Hz) "
            f"{rs[-1]['peak_pack_Fy_N']:.0f} N (pack weight {W:.0f} N); MEE "
            f"{min(r['mee_mean_J'] for r in rs):.1f}-{max(r['mee_mean_J'] for r in rs):.1f} J.")
    add("")
    r40 = _by(rows, 0.4, 0.05)

    def d40(col, unit="N"):
        dv = r40[col] - ref[col]
        return f"{dv:+.1f} {unit} ({100 * dv / ref[col]:+.0f} %)"

    add("Paper: lower stiffness clearly lowers the peak vertical pack force; the effect on the "
        "horizontal force and the moment is smaller; lower-limb and ground vertical peaks are "
        "slightly moderated. Here the direction depends on where the pack's natural frequency "
        f"lies relative to the step frequency ({fs:.2f} Hz, the trunk rises and falls once per "
        f"step): at zeta = 5 % the scan's largest peak is at f_n = "
        f"{peak_at[0.05]['f_n_hz']:.2f} Hz ({peak_at[0.05]['f_n_hz'] / fs:.2f} x the step "
        "frequency), a resonance. Lowering the stiffness lowers the peak vertical force on the "
        "soft side of that resonance (f_n below it, vibration isolation) and raises it when it "
        "moves the pack towards the resonance from the stiff side. On the paper's grid "
        f"(zeta >= 15 %) the paper's direction holds in {pf} of {pn} neighbouring pairs. "
        + " ".join(_near_resonance(hist, peak_at[0.05]["f_n_hz"], K0))
        + " Because K0 is unknown, the paper's monotone finding is reproduced for packs whose "
        "natural frequencies all lie below the resonance (the soft end of the scan; section 5). "
        f"From k = 100 % to k = 40 % at zeta = 5 %: vertical pack force peak "
        f"{d40('peak_pack_Fy_N')}, horizontal {d40('peak_pack_Fx_N')}, moment "
        f"{d40('peak_pack_M_Nm', 'N m')}; right hip vertical {d40('peak_hip_r_vertical_N')}, knee "
        f"{d40('peak_knee_r_vertical_N')}, ankle {d40('peak_ankle_r_vertical_N')}, ground "
        f"{d40('peak_ground_Fy_r_N')}.\n")
    lift = [r for r in hist if r["max_pack_Fy_N"] > 0]
    if lift:
        add("At " + ", ".join(f"k = {100 * r['k']:g} %" for r in lift) + " (zeta = 5 %) the "
            "linear model's vertical pack force turns positive during the cycle (up to "
            + ", ".join(f"{r['max_pack_Fy_N']:.0f} N" for r in lift) + "): the pack would pull "
            "the trunk up; a real pack would lift off its straps, which a linear suspension "
            "cannot show.\n")

    # ---------------------------------------------------------------- K0
    add("## 5. Sensitivity to the unknown K0\n")
    add("The paper's grid run again with other reference stiffnesses "
        "(`loadcarriage sweep --K0 ...`; data in `docs/report_data/K0_*`):\n")
    add("| K0 (N/m) | f_n over the grid (Hz) | MEE (J) | MEE spread | MEE falls with lower k | "
        "MEE falls with more damping | peak vertical pack force k 20 % -> 100 %, zeta 30 % (N) | "
        "peak falls with lower k |")
    add("| --- | --- | --- | --- | --- | --- | --- | --- |")
    stats = []
    for K0x, res in sorted([(K0, paper)] + list(alt), key=lambda x: x[0]):
        g = [r for r in res.rows if r["role"] == "grid"]
        mv = [r["mee_mean_J"] for r in g]
        fk, nk_ = _pairs(g, "k", "zeta", True)
        fz, nz_ = _pairs(g, "zeta", "k", False)
        pk_fall, pk_n = _pairs(g, "k", "zeta", True, col="peak_pack_Fy_N")
        stats.append(dict(K0=K0x, spread=(max(mv) - min(mv)) / min(mv), mee_k=(fk, nk_),
                          mee_z=(fz, nz_), peak=(pk_fall, pk_n)))
        fns = [r["f_n_hz"] for r in g]
        add(f"| {K0x:g} | {min(fns):.2f}-{max(fns):.2f} | {min(mv):.1f}-{max(mv):.1f} | "
            f"{100 * (max(mv) - min(mv)) / min(mv):.1f} % | {fk} of {nk_} pairs | {fz} of {nz_} pairs | "
            f"{_by(g, 0.2, 0.3)['peak_pack_Fy_N']:.1f} -> {_by(g, 1.0, 0.3)['peak_pack_Fy_N']:.1f} | "
            f"{pk_fall} of {pk_n} pairs |")
    add("")
    add(_k0_conclusion(stats))
    add("")

    # ---------------------------------------------------------------- differences
    add("## Why the numbers differ from the paper\n")
    add(f"* **Subject and gait**: OpenSim's gait2354 subject ({meta['body_mass_kg']:g} kg, "
        "1.80 m) walking on a treadmill at about 1.1 m/s, vs the paper's 75 kg man walking "
        "overground at 1.12 m/s (loaded) and 1.17 m/s (unloaded). MEE scales with body mass and "
        "depends on speed and individual gait.\n"
        "* **Same kinematics loaded and unloaded** here (the pack's effect alone); the paper "
        "compared two trials of different speed, so its loaded-unloaded differences include gait "
        "changes.\n"
        f"* **K0 (and the test pack's damping) are not given** in the paper. The default "
        f"K0 = {K0:g} N/m is an assumption; which side of the step-frequency resonance the grid "
        "falls on decides the direction of the stiffness effect and the size of the MEE spread "
        "(section 4). `loadcarriage sweep --K0` runs the grid for another K0.\n"
        f"* **Data**: {info['rate_hz']:.0f} Hz markers of the OpenSim marker set (C7 and omphalion "
        "estimated from other markers, knee and ankle centres calibrated from a static trial) vs "
        "the paper's 120 Hz Vicon with 4-marker plates, CAST and functional joint centres; a "
        "single gait cycle here (one MEE value per set).\n"
        "* **Pack geometry and strap model** (COM offset, inertia, strap supports) are assumed; "
        "they change the moment and strap forces, not the vertical force balance.\n"
        "* Double-support transfer rules (linear ramps, r_to = "
        f"{meta['r_to']:g} read off the gait2354 force plates, CoP rule '{meta['cop_rule']}'; "
        "core/inverse_dynamics.py); the paper fitted its horizontal ratio to Winter's data.\n")
    return "\n".join(L) + "\n"
