"""`loadcarriage validate`: kinematics-only ground reactions (and joint moments) against the
measured force plates (and OpenSim's inverse dynamics). Method and masks: loadcarriage_ros/
validation.py; numbers: docs/validation.md.
"""

from __future__ import annotations

import argparse

HELP = ("compare the kinematics-only ground reactions (batch, zero-phase, pack off) with "
        "measured force plates and optionally an OpenSim inverse-dynamics .sto")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--markers", required=True, metavar="F.trc|F.c3d",
                        help="walking trial marker file")
    parser.add_argument("--static", metavar="S.trc", help="static trial (CAST calibration)")
    parser.add_argument("--marker-map", required=True, metavar="M.yaml", help="marker map YAML")
    parser.add_argument("--grf", metavar="G.mot|G.c3d",
                        help="measured ground reactions: OpenSim GRF .mot (one force per foot) "
                             "or a C3D's plates (default: the plates of --markers when it is a "
                             "C3D with plates)")
    parser.add_argument("--external-loads", metavar="GRF.xml",
                        help="OpenSim ExternalLoads XML saying which .mot columns are which "
                             "foot's force, point and torque (default: an ExternalLoads XML "
                             "beside the .mot naming it as its datafile, else a recognised "
                             "column scheme)")
    parser.add_argument("--mass", type=float, metavar="KG",
                        help="body mass, kg (default, in order: the marker map's body_mass, "
                             "the --reference-model's total mass, the C3D's mass parameter, an "
                             "estimate from the plates' impulse)")
    parser.add_argument("--reference-id", metavar="ID.sto",
                        help="OpenSim inverse dynamics (ref_inverse_dynamics.sto) to compare the "
                             "sagittal hip/knee/ankle moments with")
    parser.add_argument("--reference-model", metavar="M.osim",
                        help="the OpenSim model the --reference-id was computed with: its "
                             "coordinates' ranges and joint axes map the moments' signs (and a "
                             "scaled model's total mass is the subject's); without it the "
                             "gait2354/2392 convention is assumed and said")
    parser.add_argument("--config", metavar="pipeline.yaml",
                        help="pipeline YAML (default config/pipeline.yaml)")
    parser.add_argument("--transfer", choices=("linear", "smooth"),
                        help="double-support vertical transfer rule (default: the config's)")
    parser.add_argument("--cop-rule", choices=("cop", "moment"),
                        help="centre-of-pressure transfer reading (default: the config's)")
    parser.add_argument("--r-to", type=float, metavar="R",
                        help="trailing foot's Fx/Fy at toe-off (default: the config's)")
    parser.add_argument("--cutoff", metavar="HZ|residual",
                        help="kinematics low-pass cut-off: a frequency in Hz, or 'residual' = "
                             "chosen on this trial's markers alone by Winter's residual analysis "
                             "(core/residual.py); default the config's (docs/validation.md "
                             "compares them)")
    parser.add_argument("--grf-cutoff", default="match", metavar="HZ|match|none",
                        help="low-pass of the plates before comparing: 'match' (default) = the "
                             "kinematics' cut-off and order, a number in Hz, or 'none' (raw)")
    parser.add_argument("--margin", type=float, default=0.1, metavar="S",
                        help="off-plate stance runs are left out widened by this margin, s "
                             "(default 0.1)")
    parser.add_argument("--hs-offset", type=float, default=0.0, metavar="S",
                        help="shift the kinematic heel strikes by S seconds more than the "
                             "config's gait.hs_offset_s (positive = later; default 0)")
    parser.add_argument("--to-offset", type=float, default=0.0, metavar="S",
                        help="shift the kinematic toe-offs by S seconds more than the "
                             "config's gait.to_offset_s (default 0)")
    parser.add_argument("--fit-transfer", action="store_true",
                        help="also fit the event offsets and r_to on THIS trial (to be used on "
                             "another trial: docs/validation.md)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plot", metavar="PNG",
                        help="write predicted vs measured vertical and fore-aft force per foot")


def _grf_cutoff(text: str):
    from ..core.errors import ConfigError

    t = str(text).strip().lower()
    if t == "match":
        return "match"
    if t in ("none", "raw", "0"):
        return None
    try:
        v = float(t)
    except ValueError:
        raise ConfigError(f"validate --grf-cutoff: {text!r}, expected 'match', 'none' or a "
                          f"frequency in Hz") from None
    if not v > 0:
        raise ConfigError(f"validate --grf-cutoff: {text!r}, expected a positive frequency")
    return v


def _finite_or_null(obj):
    """The summary with NaN/inf replaced by None, so the output is strict JSON (null)."""
    import math

    if isinstance(obj, dict):
        return {k: _finite_or_null(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_or_null(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _fmt(d) -> str:
    return f"r {d['r']:.3f}, RMSE {d['rmse_n']:.1f} N = {d['rmse_bw_pct']:.2f} % BW"


def run(args: argparse.Namespace) -> int:
    import json
    import math
    from pathlib import Path

    from ..core.errors import ConfigError, DataError
    from ..core.pipeline import load_config
    from ..io.opensim import read_sto
    from ..io.trial import load_trial
    from ..io.plates import measured_plates
    from ..studies.validation import fit_transfer, plot_validation, validate_trial

    cutoff = _grf_cutoff(args.grf_cutoff)
    if not (math.isfinite(args.margin) and args.margin >= 0):
        raise ConfigError(f"validate --margin: {args.margin}, expected seconds >= 0")
    for key in ("hs_offset", "to_offset"):
        v = getattr(args, key)
        if not (math.isfinite(v) and abs(v) <= 0.2):
            raise ConfigError(f"validate --{key.replace('_', '-')}: {v}, expected seconds "
                              f"within +/-0.2")
    from ..studies.validation import moment_mapping
    model = None
    if args.reference_model:
        from ..io.osim_model import read_osim
        model = read_osim(args.reference_model)
    trial = load_trial(args.markers, args.marker_map, static=args.static, mass=args.mass,
                       model=model)
    plates = measured_plates(trial, args.grf, args.external_loads)
    over = {}
    for key, val in (("transfer", args.transfer), ("cop_rule", args.cop_rule),
                     ("r_to", args.r_to)):
        if val is not None:
            over[key] = val
    overrides = {"inverse_dynamics": over} if over else {}
    cutoff_note = None
    if args.cutoff is not None:
        if str(args.cutoff).strip().lower() == "residual":
            from ..core.residual import residual_cutoff
            fc, info = residual_cutoff(trial.frames)
            cutoff_note = (f"{fc:.2f} Hz by Winter's residual analysis (median of "
                           f"{info['n']} endpoint coordinates)")
        else:
            try:
                fc = float(args.cutoff)
            except ValueError:
                raise ConfigError(f"validate --cutoff: {args.cutoff!r}, expected a frequency "
                                  f"in Hz or 'residual'") from None
            cutoff_note = f"{fc:g} Hz (--cutoff)"
        overrides["kinematics"] = {"cutoff_hz": fc}
    cfg = load_config(args.config, body_mass=trial.body_mass, pack=None,
                      overrides=overrides or None)
    ref = read_sto(args.reference_id) if args.reference_id else None
    mmap_ = moment_mapping(model) if ref is not None else None
    if ref is not None:
        missing = [c for c, _, _ in mmap_.values() if c not in ref]
        if missing:
            raise DataError(f"{args.reference_id}: no column {missing[0]!r} (expected OpenSim's "
                            f"generalized forces {', '.join(c for c, _, _ in mmap_.values())}); "
                            f"columns: {', '.join(ref.columns)}")
    val = validate_trial(trial.frames, cfg, plates, reference=ref, margin_s=args.margin,
                         grf_cutoff=cutoff, hs_offset_s=args.hs_offset,
                         to_offset_s=args.to_offset, moment_map=mmap_)
    fit = fit_transfer(val) if args.fit_transfer else None
    if args.plot:
        plot_validation(val, args.plot, title=(
            f"{Path(trial.sources['markers']).name}: transfer {cfg.transfer}, r_to {cfg.r_to:g}, "
            f"cop_rule {cfg.cop_rule}, {cfg.cutoff_hz:g} Hz, HS offset "
            f"{1e3 * (args.hs_offset + cfg.gait.get('hs_offset_s', 0.0)):+.1f} ms, TO offset "
            f"{1e3 * (args.to_offset + cfg.gait.get('to_offset_s', 0.0)):+.1f} ms"))
    s = val.summary
    conventions = {
        "body_mass_kg": trial.body_mass, "body_mass_source": trial.mass_source,
        "grf_columns": plates.meta.get("columns_from",
                                       f"plates of {Path(plates.source).name} assigned to the "
                                       f"feet from the foot markers"),
        "moments": None if mmap_ is None else {
            j: {"opensim_column": c, "sign": sg, "why": why} for j, (c, sg, why) in mmap_.items()},
        "reference_model": args.reference_model,
        "kinematics_cutoff_hz": cfg.cutoff_hz,
        "kinematics_cutoff_from": cutoff_note or "config",
    }
    if args.json:
        out = dict(s, conventions=conventions)
        if fit is not None:
            out = dict(out, fit_transfer=fit)
        print(json.dumps(_finite_or_null(out), allow_nan=False))
        return 0
    c = val.masks.counts()
    n = len(val.result.states)
    print(f"validate: {trial.sources['markers']}: {n} frames at {trial.rate:g} Hz, body mass "
          f"{trial.body_mass:g} kg ({trial.mass_source}); {c['edge']} filter-edge frames left "
          f"out; compared: total {c['total']}, right {c['right']}, left {c['left']} frames")
    print(f"  pipeline: zero-phase, pack off, transfer {cfg.transfer}, r_to {cfg.r_to:g}, "
          f"cop_rule {cfg.cop_rule}; extra event shifts (--hs-offset/--to-offset) HS "
          f"{args.hs_offset:+g} s, TO {args.to_offset:+g} s; plates low-pass "
          f"{'as the kinematics' if cutoff == 'match' else cutoff or 'none (raw)'}")
    print(f"  kinematics cut-off {cfg.cutoff_hz:g} Hz ({cutoff_note or 'config'}); event "
          f"offsets in the config HS {1e3 * cfg.gait.get('hs_offset_s', 0.0):+.1f} ms, TO "
          f"{1e3 * cfg.gait.get('to_offset_s', 0.0):+.1f} ms")
    print(f"  body mass {trial.body_mass:g} kg from "
          f"{'--mass (given)' if trial.mass_source == 'given' else trial.mass_source}")
    print(f"  measured ground reactions: {conventions['grf_columns']}")
    if mmap_ is not None:
        print(f"  moment signs (ours = sign x OpenSim's generalized force), "
              f"{'model ' + args.reference_model if model is not None else 'no --reference-model'}:")
        for j, (c, sg, why) in mmap_.items():
            print(f"    {j}: {sg:+.0f} x {c} ({why})")
    for nm, a, b in val.masks.off_plate:
        print(f"  off-plate stance of foot {nm} {a:.3f}-{b:.3f} s left out "
              f"(+/- {args.margin:g} s)")
    print(f"  partial plate contacts left out of the per-foot comparison: "
          f"{len(val.masks.partial)}")
    for nm, a, b, why in val.masks.partial:
        print(f"    foot {nm} stance {a:.3f}-{b:.3f} s (+/- {args.margin:g} s): {why}")
    print(f"  total vertical: {_fmt(s['total']['vertical'])}")
    print(f"  total fore-aft: {_fmt(s['total']['ap'])}")
    for side in ("right", "left"):
        print(f"  {side} vertical: {_fmt(s[side]['vertical'])}; fore-aft: "
              f"{_fmt(s[side]['ap'])}; CoP RMSE {s[side]['cop_rmse_mm']:.0f} mm")
    if ref is not None:
        from ..studies.validation import plate_driven_moments
        mm = plate_driven_moments(val, ref, mmap_)
        for j, d in s["moments"].items():
            m = mm.get(j, {"r": float("nan"), "rmse_nm": float("nan")})
            print(f"  moment {j} vs OpenSim: r {d['r']:.3f}, RMSE {d['rmse_nm']:.1f} N*m "
                  f"(our ID driven by the plates instead: r {m['r']:.3f}, RMSE "
                  f"{m['rmse_nm']:.1f} N*m)")
    if fit is not None:
        print(f"  fitted on this trial (use on another trial): --hs-offset "
              f"{fit['hs_offset_s']:.4f} ({fit['n_hs']} heel strikes) --to-offset "
              f"{fit['to_offset_s']:.4f} ({fit['n_to']} toe-offs) --r-to {fit['r_to']:.3f} "
              f"(per-foot fore-aft RMSE here {fit['ap_rmse_bw_pct']:.2f} % BW)")
    if args.plot:
        print(f"  plot: {args.plot}")
    return 0
