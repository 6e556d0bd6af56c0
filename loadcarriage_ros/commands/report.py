"""`loadcarriage report`: the paper's suspension study on a bag, as Markdown with figures.

One command regenerates ``<output>/report.md``, ``<output>/figures/report_*.png`` and the data
behind them (``<output>/report_data/paper`` = the paper's grid with the Figs 10-11 histories, the
loaded pack's position held fixed; ``paper_unloaded`` = the same grid in the paper's
unloaded-spring convention; ``scan`` = a stiffness scan across natural frequencies; ``K0_*`` =
the grid for other reference stiffnesses, both conventions; ``plates`` = MEE per joint
kinematics-only vs plate-driven and the transfer rules against the plates, when a trial with
force plates is given). Every number in the report is read from those results, and every finding
is computed by a tested function of loadcarriage_ros/studies/sweep/findings.py (spread,
neighbour_pairs, joint_ranges, varying_joints, grid_summary, ...), studies/sweep/mee_plates.py or
studies/validation/; ``render`` is a template over the data those return.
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
    g = p.add_argument_group("plate-driven comparison (optional): the same subject's marker "
                             "trial with force plates")
    g.add_argument("--plate-markers", metavar="TRC|C3D",
                   help="marker trial with force plates (e.g. ../shared/data/gait2354/"
                        "subject01_walk1.trc); enables the MEE kinematics-only vs plate-driven "
                        "section and the transfer-rule check")
    g.add_argument("--plate-static", metavar="TRC", help="static trial for the marker map")
    g.add_argument("--plate-map", metavar="YAML", help="marker map (e.g. config/markers_gait2354.yaml)")
    g.add_argument("--plate-grf", metavar="MOT|C3D", help="force plates (OpenSim .mot or C3D)")


def _ns(args, **kw):
    d = dict(vars(args))
    d.update(kw)
    return argparse.Namespace(**d)


def run(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path
    from ..core.errors import ConfigError
    from ..studies import sweep
    from ..studies.sweep.figures import make_figures, position_figure, scan_figure
    from .sweep import sweep_from_args

    out = Path(args.output)
    data = out / "report_data"
    t0 = time.perf_counter()
    plate_args = [args.plate_markers, args.plate_map]
    if any(plate_args) and not all(plate_args):
        raise ConfigError("report: the plate comparison needs --plate-markers and --plate-map "
                          "(and --plate-grf unless the C3D holds the plates)")
    paper, meta = sweep_from_args(args, list(sweep.PAPER_K), list(sweep.PAPER_ZETA),
                                  list(sweep.PAPER_HISTORY), data / "paper")
    other = "unloaded" if meta["position_convention"] == "loaded" else "loaded"
    paper_u, meta_u = sweep_from_args(_ns(args, position=other), list(sweep.PAPER_K),
                                      list(sweep.PAPER_ZETA), list(sweep.PAPER_HISTORY),
                                      data / f"paper_{other}", unloaded_history=False)
    scan, _ = sweep_from_args(args, list(SCAN_K), list(SCAN_ZETA), [], data / "scan",
                              unloaded_history=False)
    alt = []
    for K0 in K0_ALT:
        for pos in (meta["position_convention"], other):
            r, m = sweep_from_args(_ns(args, K0=K0, position=pos), list(sweep.PAPER_K),
                                   list(sweep.PAPER_ZETA), [], data / f"K0_{K0:g}_{pos}",
                                   unloaded_history=False)
            alt.append((K0, pos, r))
    figs = make_figures(data / "paper", out / "figures", reference=(1.0, 0.05),
                        compare=sweep.PAPER_HISTORY)
    figs.append(scan_figure(scan.rows, paper.info, out / "figures" / "report_fn_scan.png"))
    figs.append(position_figure(paper.rows, paper_u.rows, meta, meta_u,
                                 out / "figures" / "report_position.png"))
    plates = _plate_comparison(args, data / "plates", meta["body_mass_kg"]) \
        if args.plate_markers else None
    total = time.perf_counter() - t0
    text = render(paper, scan, meta, args, total, alt, paper_u=paper_u, meta_u=meta_u,
                  plates=plates)
    (out / "report.md").write_text(text)
    print(f"report: {out / 'report.md'} with {len(figs)} figures in {out / 'figures'}; "
          f"paper grid {paper.wall_s:.2f} s, scan {scan.wall_s:.2f} s, total {total:.1f} s")
    return 0


def _plate_comparison(args, folder, body_mass):
    """The plate trial of ``--plate-*`` read and compared (sweep.plate_comparison), written
    into ``folder`` (sweep.write_plate_comparison: mee.csv, validation.json)."""
    from ..core.pipeline import load_config
    from ..io.plates import measured_plates
    from ..io.trial import load_trial
    from ..studies.sweep import plate_comparison, write_plate_comparison

    trial = load_trial(args.plate_markers, args.plate_map, static=args.plate_static,
                       mass=args.mass if args.mass is not None else body_mass)
    plates = measured_plates(trial, args.plate_grf)
    cfg = load_config(args.config, body_mass=trial.body_mass, pack=None)
    out = plate_comparison(trial.frames, cfg, plates)
    out = {"trial": str(args.plate_markers), "grf": str(args.plate_grf),
           "body_mass_kg": trial.body_mass, **out}
    write_plate_comparison(out, folder)
    return out


# ----------------------------------------------------------------------------- helpers
def _f(x, nd=1):
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{nd}f}"


def _near_resonance(hist, f_peak, K0):
    """Sentences on which of the Figs 10-11 sets sit near the zeta = 5 % resonance."""
    from ..studies.sweep.findings import near_resonance
    near = near_resonance(hist, f_peak, 0.15)
    low = min(hist, key=lambda r: r["peak_pack_Fy_N"])
    out = []
    if near:
        out.append(f"With K0 = {K0:g} N/m the set(s) " + ", ".join(
            f"k = {100 * r['k']:g} % (f_n = {r['f_n_hz']:.2f} Hz, peak {r['peak_pack_Fy_N']:.0f} N)"
            for r in near) + " sit within 15 % of the resonance.")
    out.append(f"Of the three, k = {100 * low['k']:g} % has the lowest peak "
               f"({low['peak_pack_Fy_N']:.0f} N).")
    return out


def _k0_conclusion(stats) -> str:
    """Which K0 reproduces which of the paper's findings (findings.k0_findings)."""
    from ..studies.sweep.findings import k0_findings
    f = k0_findings(stats)

    def names(ks):
        return ", ".join(f"{k:g}" for k in ks) + " N/m" if ks else "none of them"
    best = f["smallest"]
    return ("Of these K0: the peak vertical pack force falls with lower stiffness in every pair "
            f"at {names(f['peak_every_pair'])}; the MEE spread is below 1 % "
            f"at {names(f['spread_below_1pct'])} (smallest {100 * best['mee'][2]:.1f} % "
            f"at K0 = {best['K0']:g} N/m); the MEE falls with lower stiffness in most pairs at "
            f"{names(f['mee_k_most'])} and with more damping in "
            f"most pairs at {names(f['mee_zeta_most'])}. The side of "
            "the step-frequency resonance the grid lies on decides the directions; the paper's "
            "text does not give its test pack's K0, so which side it was on cannot be checked.")


def _conv(meta) -> str:
    return ("loaded pack's position held fixed" if meta["position_convention"] == "loaded"
            else "the paper's unloaded-spring convention")


def _flag_text(rows, travel) -> str:
    """Which loaded sets leave their travel or turn tensile in the analysis window."""
    from ..studies.sweep.findings import flagged_sets
    fl = flagged_sets(rows)
    if not fl:
        return (f"No set leaves the +-{1000 * travel:.0f} mm travel or turns tensile in the "
                "analysed cycle.")
    return ("Flagged (core/pack.py FLAG_OUT_OF_TRAVEL / FLAG_TENSILE, counted in sweep.csv): "
            + "; ".join(f"k = {100 * r['k']:g} %, zeta = {100 * r['zeta']:g} %: "
                        f"{int(r['frames_out_of_travel'])} frame(s) beyond +-{1000 * travel:.0f} mm, "
                        f"{int(r['frames_tensile'])} tensile" for r in fl)
            + ". With the shipped stop_stiffness = 0 (the paper's linear model) these frames are "
              "flagged, not modelled: a real pack would hit its stops or lift off its straps there.")


def render(paper, scan, meta, args, total_s, alt=(), paper_u=None, meta_u=None,
           plates=None) -> str:
    """The Markdown text of the report: a template over the sweeps' rows, the plate comparison
    and the findings computed from them by studies/sweep/findings.py (tested functions that
    return data; test/test_findings.py). No finding is computed here: the common quantities
    below, then one section function per heading, each taking what it states."""
    from ..core.pack import G
    from ..studies.sweep import engine as E
    from ..studies.sweep import findings as F

    rows = paper.rows
    un = next(r for r in rows if not r["loaded"])
    grid = F.grid_rows(rows)
    loaded = [r for r in rows if r["loaded"]]
    mp = float(meta["pack_mass_kg"])
    W = mp * G
    info = paper.info
    a, b = info["cycle_s"]
    T = b - a
    fs = F.step_frequency(info)
    K0 = meta["K0_N_per_m"]
    travel = float(meta["travel_m"])
    fn1 = math.sqrt(K0 / mp) / (2 * math.pi)
    ref = F.loaded_row(rows, 1.0, 0.05)
    gs = F.grid_summary(rows)
    ctx = dict(paper=paper, scan=scan, meta=meta, args=args, total_s=total_s, alt=alt,
               paper_u=paper_u, meta_u=meta_u, plates=plates, rows=rows, un=un, grid=grid,
               loaded=loaded, mp=mp, W=W, info=info, a=a, b=b, T=T, fs=fs, K0=K0, travel=travel,
               fn1=fn1, ref=ref, gs=gs, E=E, F=F)
    L = []
    for section in (_method, _pack_load, _legs, _mee, _positions, _stiffness, _k0, _plates,
                    _differences):
        L += section(**ctx)
    return "\n".join(L) + "\n"


def _method(*, paper, scan, meta, total_s, mp, W, info, a, b, T, fs, K0, travel, fn1, E,
            **_) -> list[str]:
    """Title, the command, the method and the run time."""
    L = []
    add = L.append
    add("# The paper's suspension study on the bundled trial\n")
    add("Regenerate everything on this page (numbers, figures, data) with one command from the "
        "repository root:\n")
    add("```\nloadcarriage report --bag bags/gait2354_walk1 --output docs \\\n"
        "    --plate-markers ../shared/data/gait2354/subject01_walk1.trc \\\n"
        "    --plate-static ../shared/data/gait2354/subject01_static.trc \\\n"
        "    --plate-map config/markers_gait2354.yaml \\\n"
        "    --plate-grf ../shared/data/gait2354/subject01_walk1_grf.mot\n```\n")
    add(f"It runs the paper's grid (k = K/K0 = {', '.join(f'{100 * k:g}' for k in E.PAPER_K)} % "
        f"x zeta = {', '.join(f'{100 * z:g}' for z in E.PAPER_ZETA)} %, plus the Figs 10-11 sets "
        "k = 40, 70, 100 % at zeta = 5 % and the unloaded reference) with `loadcarriage sweep` "
        "twice, once with the loaded pack's position held fixed (the default) and once in the "
        "paper's unloaded-spring convention, a "
        f"stiffness scan (k = {SCAN_K[0]:g}..{SCAN_K[-1]:g} at zeta = 5 % and 30 %), the grid for "
        f"other K0 ({', '.join(f'{k:g}' for k in K0_ALT)} N/m, both conventions), "
        "`loadcarriage figures`, and (with the `--plate-*` options) the kinematics-only against "
        "the plate-driven MEE. The data behind the numbers: `docs/report_data/paper/sweep.csv` "
        "(one row per set; columns defined in `loadcarriage_ros/studies/sweep/engine.py`), the time histories "
        "`history_*.csv` beside it, `docs/report_data/paper_unloaded/`, `docs/report_data/scan/`, "
        "`docs/report_data/K0_*/` and `docs/report_data/plates/`. Every finding below is "
        "computed by a tested function (`sweep.spread`, `neighbour_pairs`, `joint_ranges`, "
        "`varying_joints`, `mee_vs_plates`: `test/test_findings.py`, `test/test_mee_plates.py`).\n")
    add("## Method, and what is not the paper's\n")
    add(f"* Trial: `{meta['bag']}` (OpenSim gait2354 subject, {meta['body_mass_kg']:g} kg, "
        f"{info['rate_hz']:.0f} Hz markers, treadmill; the pelvis moves "
        f"{info['pelvis_mean_vx_m_per_s']:+.3f} m/s over the cycle, so the walking speed is the "
        "belt's, about 1.1 m/s). One complete gait cycle (right heel strike to right heel strike) "
        f"lies in the 2.5 s: frames {info['cycle_rows'][0]}..{info['cycle_rows'][1]}, "
        f"{a:.3f}-{b:.3f} s (period {T:.3f} s, step frequency {fs:.2f} Hz). Every number below is "
        "from that one cycle.\n"
        "* The paper's method: zero-phase batch kinematics (4th-order Butterworth, 6 Hz), the pack "
        "ODE (eq. 8) repeated over the gait cycle until steady (the steady cycle then initialises "
        "the pack's integration through the frames outside it), inverse dynamics from kinematics "
        "only, MEE = integral of the summed |joint power| over the cycle. **Every MEE in sections "
        "1-5 is kinematics-only** (ground reactions predicted, the paper's method); section 6 "
        "says how far that is from plate-driven on this subject.\n"
        "* **Loaded and unloaded use the same kinematics**, with the pack on and off: the "
        "kinematics, gait events and contact are computed once and every set only changes the pack "
        "(this is the paper's simulation method, which neglects gait changes caused by the load; "
        "the paper's subject did walk both conditions, at 1.12 and 1.17 m/s, so its loaded-minus-"
        "unloaded differences also contain gait changes, ours do not). Each row of the sweep "
        "equals a direct `run_batch` for the same parameters (`test/test_sweep.py`).\n"
        f"* **Where the pack sits.** In sections 1-5 the loaded pack's position is held fixed: "
        f"every set's loaded pack rests (upright, static) with its COM "
        f"{abs(meta['pack_geometry']['d_x']):.2f} m behind and {meta['pack_geometry']['d_y']:.2f} m "
        "above the trunk COM (`pack.position: loaded`, where a designer measures it), so the grid "
        "changes the suspension, not where the pack hangs. The paper measures the slide u from the "
        "unloaded spring; read that way (`--position unloaded`) the loaded pack settles the static "
        f"sag m_p g / K below d_y, {1000 * W / (min(E.PAPER_K) * K0):.0f} mm at "
        f"k = {100 * min(E.PAPER_K):g} % and {1000 * W / (max(E.PAPER_K) * K0):.0f} mm at "
        f"k = {100 * max(E.PAPER_K):g} %, so softer springs also move the pack down the trunk; "
        "section 3 puts both side by side.\n"
        f"* Pack: {mp:g} kg, I_p = {meta['pack_geometry']['inertia']:g} kg m^2 (assumed: the paper "
        f"gives none). K0 = {K0:g} N/m (the paper does not give its test pack's K0; this default "
        f"puts the 10 kg pack at f_n = {fn1:.2f} Hz for k = 100 %, MODEL.md's 'soft pack near 2 "
        f"Hz'). Strap supports {meta['pack_geometry']['shoulder_y']:+.2f} m (shoulder) and "
        f"{meta['pack_geometry']['hip_y']:+.2f} m (hip belt) along the trunk from its COM, hip "
        f"belt share of the tangential load {meta['pack_geometry']['hip_tangential_share']:g}. "
        f"Travel +-{1000 * travel:.0f} mm about the rest position, end-stop stiffness "
        f"{meta['stop_stiffness_N_per_m3']:g} N/m^3 (0 = the paper's linear suspension, frames "
        "beyond the travel and tensile frames only flagged).\n"
        "* Signs: pack force and moment are the pack's load ON THE TRUNK (eq. 9), global axes "
        "(vertical < 0 = pressing down; moment counter-clockwise about +Z positive, +Z to the "
        "subject's right); joint forces are those of the parent on the child (vertical = global "
        "Y, < 0 = compressive; **shear = global X**, forward positive); ground force on the foot. "
        "Peak = largest magnitude over the cycle, range = max - min.\n")
    add(f"Run time: the paper's grid ({len(paper.sets)} sets x {paper.frames} frames) took "
        f"{paper.wall_s:.2f} s on {paper.workers} process(es) after {paper.prepare_s * 1000:.0f} ms "
        f"of kinematics; the scan ({len(scan.sets)} sets) {scan.wall_s:.2f} s; the whole report "
        f"{total_s:.1f} s (`bench/bench_sweep.py` measures serial vs parallel).\n")
    return L


def _pack_load(*, loaded, W, ref, F, **_) -> list[str]:
    """Section 1: pack motion and pack load over a cycle (paper Fig. 5)."""
    L = []
    add = L.append
    add("## 1. Pack motion and pack load over a cycle (paper Fig. 5)\n")
    add("![Fig. 5](figures/report_fig5_pack.png)\n")
    dev = F.weight_deviation(loaded, W)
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
        f"{_f(1000 * ref['max_u_rel_m'])} mm (range {_f(1000 * ref['range_u_rel_m'])} mm) |")
    add(f"| static sag m_p g / K (u = -sag at rest) | not reported | {_f(1000 * ref['sag_m'])} mm |")
    add(f"| pack COM along the trunk from its COM | not reported | mean "
        f"{_f(1000 * ref['pack_position_m'])} mm, {_f(1000 * ref['min_pack_position_m'])}.."
        f"{_f(1000 * ref['max_pack_position_m'])} mm |\n")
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
    return L


def _legs(*, paper, un, W, ref, F, **_) -> list[str]:
    """Section 2: ground reactions and leg joint forces, loaded vs unloaded (Figs 6-8)."""
    L = []
    add = L.append
    add("## 2. Ground reactions and lower-limb joint forces, loaded vs unloaded (paper Figs 6-8)\n")
    add("![Fig. 6](figures/report_fig6_ground.png)\n")
    add("![Fig. 7](figures/report_fig7_joint_vertical.png)\n")
    add("![Fig. 8](figures/report_fig8_joint_shear.png)\n")
    add("Cycle means of the vertical force summed over both legs (N; joint forces parent on "
        "child, negative = compressive) and their increase with the pack:\n")
    add("| quantity | unloaded | loaded (k 100 %, zeta 5 %) | loaded - unloaded | / pack weight |\n"
        "| --- | --- | --- | --- | --- |")
    for j, x in F.mean_load_increase(ref, un, W).items():
        name = "total ground vertical force" if j == "ground" else f"{j} vertical force (r + l)"
        add(f"| {name} | {_f(x['unloaded'])} | {_f(x['loaded'])} | {_f(x['difference'])} | "
            f"{_f(x['per_weight'], 3)} |")
    add("")
    add("Peaks over the cycle, right side (N):\n")
    add("| quantity | unloaded | loaded | change | change / pack weight |\n| --- | --- | --- | --- | --- |")
    peaks = F.peak_changes(ref, un, W)
    for x in peaks:
        add(f"| {x['name']} | {_f(x['unloaded'])} | {_f(x['loaded'])} | {x['change']:+.1f} | "
            f"{_f(x['per_weight'], 2)} |")
    add("")
    vr = [x["per_weight"] for x in peaks if x["vertical"]]
    hr = [x["change"] for x in peaks if not x["vertical"]]
    vmin, vmax, hmin, hmax = min(vr), max(vr), min(hr), max(hr)
    pk_pct, pk_fy = F.pack_force_at_ground_peak(paper.histories[ref["label"]])
    add("Paper: horizontal and vertical ground reactions and lower-limb joint forces increase with "
        "the pack. Here the same, and by construction of the method: with identical kinematics "
        "the whole-body balance (eq. 3a) makes the total ground force grow by exactly the pack's "
        "load on the trunk at every frame, and each leg joint's force (r + l) by the same amount "
        "(tested frame by frame in `test/test_sweep.py`), so on average by the pack weight. "
        f"The vertical peaks grow by {_span(vmin, vmax, 2)} times the pack weight, because at "
        f"the frame of the loaded right ground-force peak ({pk_pct:.0f} % of the cycle) the pack "
        f"presses on the trunk with {-pk_fy:.0f} N, not its mean {W:.0f} N; the horizontal and "
        f"shear peaks grow by {_span(hmin, hmax, 0)} N. The paper's "
        "loaded and unloaded trials differ also in gait (speed 1.12 vs 1.17 m/s), so its "
        "differences are not pure pack load.\n")
    return L


def _mee(*, meta, un, grid, fs, K0, fn1, gs, E, F, **_) -> list[str]:
    """Section 3: MEE against the suspension (paper Fig. 9)."""
    L = []
    add = L.append
    add("## 3. Mechanical energy expenditure vs suspension (paper Fig. 9)\n")
    add("![Fig. 9](figures/report_fig9_mee.png)\n")
    lo, hi, spr = gs["mee"]
    nk_fall, nk = gs["mee_k"]
    nz_fall, nz = gs["mee_zeta"]
    add(f"With the {_conv(meta)} (the table's 'sag' is where the unloaded spring would sit above "
        "the rest position; the mean position is where the loaded pack actually was):\n")
    add("| | paper (75 kg, 1.12 m/s) | here |\n| --- | --- | --- |")
    add(f"| MEE per cycle over the grid | about 233-235 J | {lo:.1f}-{hi:.1f} J |")
    add(f"| spread (max - min) / min | < 1 % ('negligible') | {100 * spr:.1f} % |")
    add(f"| unloaded (same kinematics) | not given | {un['mee_mean_J']:.1f} J |")
    dirs_k = [f"zeta {100 * x['other']:g} %: {x['first']:.1f} -> {x['last']:.1f} J from k 20 to "
              f"100 % ({x['steps_up']} of {x['steps']} steps up)"
              for x in F.trend_lines(grid, "k", "zeta")]
    dirs_z = [f"k {100 * x['other']:g} %: {x['first']:.1f} -> {x['last']:.1f} J"
              for x in F.trend_lines(grid, "zeta", "k")]
    add(f"| with stiffness | falls with lower stiffness | falls with lower k in {nk_fall} of {nk} "
        f"neighbouring pairs; {'; '.join(dirs_k)} |")
    add(f"| with damping (zeta 15 -> 60 %) | falls with more damping | falls with more damping in "
        f"{nz_fall} of {nz} neighbouring pairs; {'; '.join(dirs_z)} |\n")
    grid_sorted = sorted(grid, key=lambda r: (r["zeta"], r["k"]))
    add("| k (%) | zeta (%) | MEE (J) | sag m_p g/K (mm) | mean pack position (mm) | peak vertical "
        "pack force (N) | its range (N) | u_rel range (mm) | peak shoulder normal / tangential (N) "
        "| peak hip belt normal / tangential (N) |")
    add("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in grid_sorted:
        add(f"| {100 * r['k']:g} | {100 * r['zeta']:g} | {r['mee_mean_J']:.1f} | "
            f"{1000 * r['sag_m']:.0f} | {1000 * r['pack_position_m']:.0f} | "
            f"{r['peak_pack_Fy_N']:.1f} | {r['range_pack_Fy_N']:.1f} | {1000 * r['range_u_rel_m']:.1f} | "
            f"{r['peak_shoulder_normal_N']:.1f} / {r['peak_shoulder_tangential_N']:.1f} | "
            f"{r['peak_hip_normal_N']:.1f} / {r['peak_hip_tangential_N']:.1f} |")
    add("")
    fn_lo, fn_hi = fn1 * math.sqrt(min(E.PAPER_K)), fn1 * math.sqrt(max(E.PAPER_K))
    level = ("lower than" if hi < 233 else "higher than" if lo > 235 else "overlapping")
    rng = F.joint_ranges(grid)
    vary = F.varying_joints(grid, 0.1)
    still = [j for j in E.JOINT_NAMES if j not in vary]
    why = (f"the grid's natural frequencies ({fn_lo:.2f}-{fn_hi:.2f} Hz) straddle the step "
           f"frequency ({fs:.2f} Hz), so the pack's dynamic load on the trunk, and with it the "
           "work at the leg joints, changes across the grid (section 4)"
           if fn_lo < fs < fn_hi else
           f"the grid's natural frequencies ({fn_lo:.2f}-{fn_hi:.2f} Hz) lie on one side of the "
           f"step frequency ({fs:.2f} Hz)")
    add(f"The pack adds {lo - un['mee_mean_J']:.0f}-{hi - un['mee_mean_J']:.0f} J per cycle "
        f"({100 * (lo - un['mee_mean_J']) / un['mee_mean_J']:.0f}-"
        f"{100 * (hi - un['mee_mean_J']) / un['mee_mean_J']:.0f} %) to the same gait. The "
        "paper's absolute level (233-235 J) is for another subject at another speed, with its own "
        f"marker set and 120 Hz data; ours is {level} it. "
        + (f"**Our spread across the grid, {100 * spr:.1f} %, is not below 1 %**: with K0 = "
           f"{K0:g} N/m {why}. " if spr >= 0.01 else
           f"Our spread across the grid, {100 * spr:.2f} %, is below 1 % as in the paper "
           f"(K0 = {K0:g} N/m; {why}). ")
        + f"The MEE falls with lower stiffness in {nk_fall} of {nk} neighbouring pairs and with "
        f"more damping in {nz_fall} of {nz} (the paper: both, everywhere); the table lists each "
        "value as found.\n")
    add("Which joints change: across the grid the MEE of "
        + ", ".join(f"{j} ({rng[j][0]:.1f}-{rng[j][1]:.1f} J, range {rng[j][2]:.1f} J)" for j in vary)
        + f" changes by more than 0.1 J; {', '.join(still)} change by at most "
        f"{max(rng[j][2] for j in still):.2g} J (`sweep.varying_joints`). The neck, shoulder and "
        "elbow loads cannot depend on a pack on the trunk (their distal subtrees do not contain "
        "it), and with the shipped marker map the waist does not bend (the omphalion lies on the "
        f"hip-centre-to-C7 line), so its MEE is {rng['waist'][1]:.2g} J: the grid's MEE "
        "differences are work at the hips, knees and ankles.\n")
    return L


def _positions(*, meta, paper_u, meta_u, grid, gs, E, F, **_) -> list[str]:
    """Section 3b: the same grid in the other position convention (if run)."""
    L = []
    add = L.append
    lo, hi, spr = gs["mee"]
    nk_fall, nk = gs["mee_k"]
    nz_fall, nz = gs["mee_zeta"]
    grid_sorted = sorted(grid, key=lambda r: (r["zeta"], r["k"]))
    if paper_u is not None:
        grid_u = F.grid_rows(paper_u.rows)
        gu = F.grid_summary(paper_u.rows)
        lo_u, hi_u, spr_u = gu["mee"]
        nk_u, nz_u = gu["mee_k"][0], gu["mee_zeta"][0]
        (pf_f, pn), pf_u = gs["peak_k"], gu["peak_k"][0]
        pos_f, pos_u = gs["position"], gu["position"]
        add(f"### 3b. The same grid in {_conv(meta_u)}\n")
        add("![position](figures/report_position.png)\n")
        add(f"| | {_conv(meta)} | {_conv(meta_u)} |\n| --- | --- | --- |")
        add(f"| loaded pack's mean position along the trunk over the grid | "
            f"{1000 * pos_f[0]:.0f}..{1000 * pos_f[1]:.0f} mm | "
            f"{1000 * pos_u[0]:.0f}..{1000 * pos_u[1]:.0f} mm |")
        add(f"| MEE over the grid | {lo:.1f}-{hi:.1f} J | {lo_u:.1f}-{hi_u:.1f} J |")
        add(f"| MEE spread | {100 * spr:.1f} % | {100 * spr_u:.1f} % |")
        add(f"| MEE falls with lower k | {nk_fall} of {nk} pairs | {nk_u} of {nk} pairs |")
        add(f"| MEE falls with more damping | {nz_fall} of {nz} pairs | {nz_u} of {nz} pairs |")
        add(f"| peak vertical pack force falls with lower k | {pf_f} of {pn} pairs | "
            f"{pf_u} of {pn} pairs |")
        pk_f, pk_u = gs["peak"], gu["peak"]
        add(f"| peak vertical pack force over the grid | {pk_f[0]:.1f}-{pk_f[1]:.1f} N | "
            f"{pk_u[0]:.1f}-{pk_u[1]:.1f} N |\n")
        add("| k (%) | zeta (%) | MEE, position fixed (J) | MEE, unloaded-spring (J) | position, "
            "fixed (mm) | position, unloaded-spring (mm) |")
        add("| --- | --- | --- | --- | --- | --- |")
        for r in grid_sorted:
            ru = F.loaded_row(paper_u.rows, r["k"], r["zeta"])
            rf, rr = (r, ru) if meta["position_convention"] == "loaded" else (ru, r)
            add(f"| {100 * r['k']:g} | {100 * r['zeta']:g} | {rf['mee_mean_J']:.1f} | "
                f"{rr['mee_mean_J']:.1f} | {1000 * rf['pack_position_m']:.0f} | "
                f"{1000 * rr['pack_position_m']:.0f} |")
        add("")
        if meta["position_convention"] == "loaded":
            more = spr_u > spr and nk_u > nk_fall
            add(f"In the unloaded-spring reading the loaded pack sits from "
                f"{1000 * pos_u[0]:.0f} to {1000 * pos_u[1]:.0f} mm from the trunk COM across "
                f"the grid (k = {100 * min(E.PAPER_K):g} % puts it "
                f"{1000 * (F.mean_position(grid_u, max(E.PAPER_K)) - F.mean_position(grid_u, min(E.PAPER_K))):.0f}"
                f" mm lower than k = {100 * max(E.PAPER_K):g} %), against a fixed "
                f"{1000 * pos_f[2]:.0f} mm here. "
                + (f"Its MEE spread ({100 * spr_u:.1f} % against {100 * spr:.1f} %) and its "
                   f"'MEE falls with lower k' count ({nk_u} against {nk_fall} of {nk}) are both "
                   "larger: that part of the stiffness trend in the unloaded-spring reading is "
                   "where the pack hangs, not its dynamics."
                   if more else
                   f"Its MEE spread is {100 * spr_u:.1f} % (against {100 * spr:.1f} %) and MEE "
                   f"falls with lower k in {nk_u} of {nk} pairs (against {nk_fall}): the numbers "
                   "do not show a placement effect larger than the dynamics.")
                + "\n")
    return L


def _stiffness(*, scan, rows, W, fs, K0, travel, ref, gs, E, F, **_) -> list[str]:
    """Section 4: the Figs 10-11 sets and the stiffness scan."""
    L = []
    add = L.append
    add("## 4. Pack load and joint forces for k = 40, 70, 100 % at zeta = 5 % (paper Figs 10-11)\n")
    add("![Fig. 10](figures/report_fig10_pack_stiffness.png)\n")
    add("![Fig. 11](figures/report_fig11_vertical_stiffness.png)\n")
    add("| k (%) | f_n (Hz) | peak vertical pack force (N) | vs k = 100 % | range (N) | "
        "peak horizontal (N) | peak moment (N m) | peak hip / knee / ankle vertical, right (N) | "
        "peak ground vertical, right (N) | u_rel range (mm) | frames beyond travel / tensile |")
    add("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    hist = [F.loaded_row(rows, k, z) for k, z in E.PAPER_HISTORY]
    for r in hist:
        add(f"| {100 * r['k']:g} | {r['f_n_hz']:.2f} | {r['peak_pack_Fy_N']:.1f} | "
            f"{100 * (r['peak_pack_Fy_N'] / ref['peak_pack_Fy_N'] - 1):+.0f} % | "
            f"{r['range_pack_Fy_N']:.1f} | {r['peak_pack_Fx_N']:.1f} | {r['peak_pack_M_Nm']:.1f} | "
            f"{r['peak_hip_r_vertical_N']:.0f} / {r['peak_knee_r_vertical_N']:.0f} / "
            f"{r['peak_ankle_r_vertical_N']:.0f} | {r['peak_ground_Fy_r_N']:.0f} | "
            f"{1000 * r['range_u_rel_m']:.0f} | {int(r['frames_out_of_travel'])} / "
            f"{int(r['frames_tensile'])} |")
    add("")
    pf, pn = gs["peak_k"]
    add("Peak vertical pack force (N) on the paper's grid; in brackets the change from the "
        f"next lower k. Lower stiffness gives a lower peak in {pf} of {pn} neighbouring pairs:\n")
    add("| zeta (%) | " + " | ".join(f"k {100 * k:g} %" for k in E.PAPER_K) + " |")
    add("| --- | " + " | ".join("---" for _ in E.PAPER_K) + " |")
    for z, v in F.pack_peak_steps(rows, E.PAPER_K, E.PAPER_ZETA):
        cells = [f"{v[0]:.1f}"] + [f"{y:.1f} ({100 * (y / x - 1):+.0f} %)" for x, y in zip(v, v[1:])]
        add(f"| {100 * z:g} | " + " | ".join(cells) + " |")
    add("")
    add("![stiffness scan](figures/report_fn_scan.png)\n")
    peak_at = {}
    for z in SCAN_ZETA:
        x = F.scan_extremes(scan.rows, z)
        best, soft, stiff = x["resonance"], x["softest"], x["stiffest"]
        peak_at[z] = best
        add(f"* zeta = {100 * z:g} %: the peak vertical pack force is largest, "
            f"{best['peak_pack_Fy_N']:.0f} N, at f_n = {best['f_n_hz']:.2f} Hz (k = "
            f"{100 * best['k']:.0f} %); the softest pack (f_n = {soft['f_n_hz']:.2f} Hz) gives "
            f"{soft['peak_pack_Fy_N']:.0f} N, the stiffest (f_n = {stiff['f_n_hz']:.2f} Hz) "
            f"{stiff['peak_pack_Fy_N']:.0f} N (pack weight {W:.0f} N); MEE "
            f"{x['mee'][0]:.1f}-{x['mee'][1]:.1f} J.")
    add("")
    r40 = F.loaded_row(rows, 0.4, 0.05)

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
    add(_flag_text(rows, travel) + "\n")
    return L


def _k0(*, paper, scan, meta, alt, paper_u, meta_u, fs, K0, F, **_) -> list[str]:
    """Section 5: sensitivity to the unknown K0."""
    L = []
    add = L.append
    add("## 5. Sensitivity to the unknown K0\n")
    add("The paper's grid run again with other reference stiffnesses "
        "(`loadcarriage sweep --K0 ... [--position unloaded]`; data in `docs/report_data/K0_*`), "
        "in both position conventions:\n")
    add("| K0 (N/m) | pack position | f_n over the grid (Hz) | MEE (J) | MEE spread | MEE falls "
        "with lower k | MEE falls with more damping | peak vertical pack force k 20 % -> 100 %, "
        "zeta 30 % (N) | peak falls with lower k |")
    add("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    stats = []
    runs = [(K0, meta["position_convention"], paper)] + list(alt)
    if paper_u is not None:
        runs.append((K0, meta_u["position_convention"], paper_u))
    for K0x, pos, res in sorted(runs, key=lambda x: (x[0], x[1] != meta["position_convention"])):
        st = dict(F.grid_summary(res.rows), K0=K0x, pos=pos)
        stats.append(st)
        g = F.grid_rows(res.rows)
        (mlo, mhi, msp), (fk, nk_), (fz, nz_), (pk_fall, pk_n) = (st["mee"], st["mee_k"],
                                                                   st["mee_zeta"], st["peak_k"])
        add(f"| {K0x:g} | {'fixed' if pos == 'loaded' else 'unloaded-spring'} | "
            f"{st['fn'][0]:.2f}-{st['fn'][1]:.2f} | {mlo:.1f}-{mhi:.1f} | {100 * msp:.1f} % | "
            f"{fk} of {nk_} pairs | {fz} of {nz_} pairs | "
            f"{F.loaded_row(g, 0.2, 0.3)['peak_pack_Fy_N']:.1f} -> "
            f"{F.loaded_row(g, 1.0, 0.3)['peak_pack_Fy_N']:.1f} | "
            f"{pk_fall} of {pk_n} pairs |")
    add("")
    add(_k0_conclusion([st for st in stats if st["pos"] == "loaded"]))
    add("")
    add(_one_percent(stats, scan, fs))
    add("")
    return L


def _plates(*, plates, **_) -> list[str]:
    """Section 6: kinematics-only against plate-driven MEE (if run)."""
    L = []
    add = L.append
    add("## 6. Kinematics-only against plate-driven MEE, and the double-support rules\n")
    if plates is None:
        add("Not run: give the same subject's marker trial with force plates (`--plate-markers`, "
            "`--plate-static`, `--plate-map`, `--plate-grf`, as in the command at the top).\n")
    else:
        add(_plates_text(plates))
    return L


def _differences(*, meta, info, K0, **_) -> list[str]:
    """Why the numbers differ from the paper."""
    L = []
    add = L.append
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
        "* **Where the pack sits** is not given either: the paper's u is measured from the "
        "unloaded spring, which, read literally, moves the loaded pack down the trunk as the "
        "spring softens (section 3b); here the loaded position is held fixed unless "
        "`--position unloaded`.\n"
        f"* **Data**: {info['rate_hz']:.0f} Hz markers of the OpenSim marker set (C7 and omphalion "
        "estimated from other markers, knee and ankle centres calibrated from a static trial) vs "
        "the paper's 120 Hz Vicon with 4-marker plates, CAST and functional joint centres; a "
        "single gait cycle here (one MEE value per set).\n"
        "* **Pack geometry and strap model** (COM offset, inertia, strap supports) are assumed; "
        "they change the moment and strap forces, not the vertical force balance.\n"
        "* Double-support transfer rule: Ren et al. 2005's linear ramps (r_to = "
        f"{meta['r_to']:g}, CoP rule '{meta['cop_rule']}', core/inverse_dynamics.py; r_to and "
        "the gait-event offsets of config/pipeline.yaml were chosen by leave-one-trial-out on "
        "the shared trials with force plates, this subject's included: docs/validation.md; the "
        "paper fitted its horizontal ratio to Winter's data). "
        "Section 6 compares it and the 2008 smooth transition with the plates.\n")
    return L


def _one_percent(stats, scan, fs: float) -> str:
    """How far the paper's '< 1 % MEE differences' holds (findings.one_percent_holds)."""
    from ..studies.sweep.findings import one_percent_holds
    f = one_percent_holds(stats, scan.rows, SCAN_ZETA, fs)
    best = f["smallest"]
    name = lambda st: f"K0 = {st['K0']:g} N/m ({'position fixed' if st['pos'] == 'loaded' else 'unloaded-spring'})"
    txt = ("**How far the paper's < 1 % holds.** The paper found the MEE over its grid 'about "
           "233-235 J', differences below 1 %. ")
    if f["below"]:
        txt += ("Here the grid's spread is below 1 % at " + ", ".join(name(st) for st in f["below"])
                + "; ")
    else:
        txt += "Here the grid's spread is below 1 % at none of the K0 run; "
    txt += (f"the smallest is {100 * best['mee'][2]:.1f} % at {name(best)}. ")
    for z, sp_, fa, fb, ratio in f["windows"]:
        txt += (f"Along the stiffness scan at zeta = {100 * z:g} % (position fixed), the "
                f"narrowest MEE spread over a {ratio:.1f}-fold range of stiffness "
                f"(the paper's grid spans 5-fold) is {100 * sp_:.1f} %, for f_n "
                f"{fa:.2f}-{fb:.2f} Hz. ")
    ok, across = f["windows_below"], f["straddling"]
    if ok or across:
        txt += "So on this subject the paper's < 1 % holds "
        txt += (("for stiffness ranges whose natural frequencies stay "
                 + " or ".join(f"{'below' if w[3] < fs else 'above' if w[2] > fs else 'around'} "
                               f"the {fs:.2f} Hz step frequency (zeta {100 * w[0]:g} %: "
                               f"{w[2]:.2f}-{w[3]:.2f} Hz)" for w in ok))
                if ok else "for none of the scanned stiffness ranges")
        if across:
            txt += ("; it fails where the grid's natural frequencies straddle the step frequency ("
                    + ", ".join(f"{name(st)}: {100 * st['mee'][2]:.1f} %" for st in across) + ")")
        txt += (". The paper's claim is therefore a statement about where its (unknown) K0 put "
                "the pack relative to the step frequency, and it is a kinematics-only MEE "
                "(section 6).")
    return txt


def _plates_text(plates) -> str:
    """Section 6: MEE per joint, kinematics-only (both rules) vs plate-driven, and the fit
    (findings.largest_differences, foot_fit, better_rule)."""
    from ..studies.sweep import findings as F
    lin = plates["rules"]["linear"]
    smo = plates["rules"]["smooth"]
    cl, cs = lin["comparison"], smo["comparison"]
    L = []
    a, b = cl.cycles[0]
    L.append(f"The same subject's marker trial with its force plates (`{plates['trial']}`, "
             f"plates `{plates['grf']}`, {plates['body_mass_kg']:g} kg, pack off: the plates "
             "measured unloaded walking), one set of zero-phase kinematics, two inverse dynamics: "
             "kinematics-only (ground reactions predicted, eqs 3a/3b and a double-support rule; "
             "the paper's method and every MEE of sections 1-5) and plate-driven (the same "
             "recursion, eqs 1a/1b, driven by the measured per-foot force and centre of pressure; "
             f"`sweep.mee_vs_plates`). MEE of the gait cycle {a:.3f}-{b:.3f} s (J):\n")
    L.append("| joint | plate-driven | kinematics-only, linear (2005) | difference | "
             "kinematics-only, smooth (2008) | difference |")
    L.append("| --- | --- | --- | --- | --- | --- |")
    for rl, rs in zip(cl.per_joint(0), cs.per_joint(0)):
        def dd(r):
            pct = f" ({r['difference_pct']:+.0f} %)" if math.isfinite(r["difference_pct"]) and \
                r["plates_J"] > 0.5 else ""
            return f"{r['difference_J']:+.1f}{pct}"
        L.append(f"| {rl['joint']} | {rl['plates_J']:.1f} | {rl['kinematics_J']:.1f} | {dd(rl)} | "
                 f"{rs['kinematics_J']:.1f} | {dd(rs)} |")
    tp, tl, ts = cl.total_plates[0], cl.total_kinematics[0], cs.total_kinematics[0]
    L.append(f"| **total** | **{tp:.1f}** | **{tl:.1f}** | **{tl - tp:+.1f} "
             f"({100 * (tl - tp) / tp:+.0f} %)** | **{ts:.1f}** | **{ts - tp:+.1f} "
             f"({100 * (ts - tp) / tp:+.0f} %)** |\n")
    legs = [f"{j}_{s}" for j in ("hip", "knee", "ankle") for s in "rl"]
    big = F.largest_differences(cl, legs, 4)
    L.append(f"With the default linear rule the kinematics-only MEE is {100 * (tl - tp) / tp:+.0f} % "
             f"of the plate-driven one; the largest differences are at "
             + ", ".join(f"{n} ({d:+.1f} J)" for n, d in big)
             + ". The upper-body joints agree (their loads do not involve the ground). The MEE of "
             "sections 1-5 are therefore kinematics-only values: differences between suspensions "
             "are computed on the same predicted ground reactions, but their absolute level, and "
             "how the work divides between knees and ankles, is that of the double-support rule, "
             "not of the plates.\n")

    fits = {"linear": F.foot_fit(lin["validation"]), "smooth": F.foot_fit(smo["validation"])}
    fl, fs_ = ((f["vertical"], f["ap"], f["cop"]) for f in (fits["linear"], fits["smooth"]))
    L.append("The two double-support rules against the same plates (`validation.validate_trial`, "
             "per foot, right / left; the totals are the same for both rules; the linear rule's "
             "r_to and the gait-event offsets both rules use were chosen on trials that include "
             "these plates, so this comparison is in-sample; held out: docs/validation.md):\n")
    L.append("| rule | vertical force RMSE (% BW) | fore-aft force RMSE (% BW) | CoP RMSE (mm) | "
             "MEE vs plate-driven |")
    L.append("| --- | --- | --- | --- | --- |")
    for name, f, tot in (("linear (Ren et al. 2005)", fl, tl), ("smooth (Ren et al. 2008, as "
                                                               "published)", fs_, ts)):
        L.append(f"| {name} | {f[0][0]:.1f} / {f[0][1]:.1f} | {f[1][0]:.1f} / {f[1][1]:.1f} | "
                 f"{f[2][0]:.0f} / {f[2][1]:.0f} | {100 * (tot - tp) / tp:+.0f} % |")
    L.append("")
    better = F.better_rule(fits)
    if better == "linear":
        L.append("On this trial the 2005 linear rule fits the plates better than the 2008 smooth "
                 "transition as published, in the per-foot vertical force and in the centre of "
                 "pressure. The 2008 laws let the trailing foot's fore-aft force (f_AP) outlast "
                 "its vertical force (f): f_AP / f grows from 1 at heel strike to about "
                 f"{float(_ratio_at(0.9)):.0f} at p = 0.9, so late in double support the predicted "
                 "trailing-foot force tilts far from vertical and its centre of pressure, "
                 "M / Fy plus the ankle height times Fx / Fy, runs off the foot.\n")
    elif better == "smooth":
        L.append("On this trial the 2008 smooth transition fits the plates better than the 2005 "
                 "linear rule, in the per-foot vertical force and in the centre of pressure.\n")
    else:
        L.append("Neither rule fits the plates better in both the per-foot vertical force and the "
                 "centre of pressure on this trial.\n")
    return "\n".join(L) + "\n"


def _span(lo: float, hi: float, nd: int) -> str:
    """``lo-hi`` with ``nd`` decimals, or one value when both round the same."""
    a, b = f"{lo:.{nd}f}", f"{hi:.{nd}f}"
    return a if a == b else f"{a}-{b}"


def _ratio_at(p):
    from ..core.inverse_dynamics import sta_anterior, sta_component
    return sta_anterior(p) / sta_component(p)
