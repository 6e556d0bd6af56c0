"""`loadcarriage identify`: fit a pack's suspension to load-carriage test-rig records."""

from __future__ import annotations

import argparse

HELP = "identify a backpack's suspension (a1..c3) from test-rig CSV records; write a pack YAML"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rig", nargs="+", required=True, metavar="FILE",
                   help="rig CSV file(s) (docs/identify.md); several tests per file via a 'test' column")
    p.add_argument("--pack-mass", type=float, required=True, help="loaded pack mass m_p, kg")
    p.add_argument("--terms", default="linear",
                   help="linear (a1,b1,c1; default), stiffness-damping (a1,b1), cubic (all nine) "
                        "or a comma list, e.g. a1,a3,b1,b2")
    p.add_argument("--output", "-o", required=True, help="pack YAML to write")
    p.add_argument("--skip", type=float, default=3.0,
                   help="seconds dropped at the start of every test (transient; default 3)")
    p.add_argument("--harmonics", type=int, default=7, help="harmonics per test (default 7)")
    p.add_argument("--no-disp", action="store_true",
                   help="ignore the disp_rel channel (u from the accelerometers only)")
    p.add_argument("--holdout", nargs="+", default=[], metavar="TEST",
                   help="test ids kept out of the fit and used to check the identified pack "
                        "(sweeps and steps are always hold-out checks)")
    p.add_argument("--base-pack", help="pack YAML giving geometry, K0 and straps (default "
                                       "config/pack.yaml)")
    p.add_argument("--inertia", type=float, help="pack inertia I_p, kg m^2 (overrides --base-pack)")
    p.add_argument("--d-x", type=float, help="pack COM offset normal to the trunk, m (< 0 behind)")
    p.add_argument("--d-y", type=float, help="pack COM offset along the trunk axis, m")
    p.add_argument("--json", metavar="PATH", help="also write the results as JSON")


def run(args: argparse.Namespace) -> int:
    import dataclasses
    import json
    import math
    from pathlib import Path

    from ..core.errors import ConfigError, DataError
    from ..core.pack import PackModel
    from ..io.rig_csv import read_rig_files
    from ..studies.identify import (NotSineTest, analyse_test, build_pack, identified_pack_yaml,
                                    identify, parse_terms, report_text, validate_on)

    terms = parse_terms(args.terms)
    if not (args.pack_mass is not None and math.isfinite(args.pack_mass) and args.pack_mass > 0):
        raise ConfigError(f"--pack-mass {args.pack_mass}: expected a mass > 0 kg")
    if args.harmonics < 1:
        raise ConfigError(f"--harmonics {args.harmonics}: expected >= 1")
    if not (args.skip >= 0 and math.isfinite(args.skip)):
        raise ConfigError(f"--skip {args.skip}: expected >= 0 s")
    tests = read_rig_files(args.rig)
    names = [t.name for t in tests]
    unknown = [h for h in args.holdout if h not in names]
    if unknown:
        raise ConfigError(f"--holdout {unknown}: no such test(s); tests are {names}")
    fit, checks = [], []
    for t in tests:
        if t.name in args.holdout:
            checks.append((t, "hold-out"))
            continue
        try:
            analyse_test(t, args.pack_mass, skip=args.skip, harmonics=args.harmonics,
                         use_disp=not args.no_disp)
        except NotSineTest as e:
            print(f"identify: {e}: not fitted, used as a check of the identified pack")
            checks.append((t, "non-sine"))
            continue
        fit.append(t)
    if not fit:
        raise DataError(f"{', '.join(args.rig)}: no steady sine test left to fit")
    ident = identify(fit, args.pack_mass, terms, skip=args.skip, harmonics=args.harmonics,
                     use_disp=not args.no_disp)
    base = PackModel.from_yaml(args.base_pack) if args.base_pack else PackModel.default()
    over = {k: v for k, v in (("inertia", args.inertia), ("d_x", args.d_x), ("d_y", args.d_y))
            if v is not None}
    if over:
        base = dataclasses.replace(base, **over, source="--inertia/--d-x/--d-y")
    model = build_pack(ident, base, source=str(args.output))
    print(report_text(ident))
    vals = [validate_on(model, t, kind) for t, kind in checks]
    for v in vals:
        print(f"check on test {v.name} ({v.kind}): predicted vs measured force on the pack: RMS "
              f"{v.rms:.3g} N = {v.rms_pct:.2f} % of the dynamic force, R2 {v.r2:.4f} (noise "
              f"floor of the measured force: {ident.force_noise:.3g} N RMS)")
    out = Path(args.output)
    if out.parent and not out.parent.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(identified_pack_yaml(ident, model, args.rig))
    PackModel.from_yaml(out)       # what run / sweep / the pack node will read
    print(f"identify: wrote {out} (mass {model.mass:g} kg; at u = 0: a1 = {model.a1:.5g} N/m, "
          f"zeta = {model.zeta:.4f}, f_n = {model.natural_frequency:.4f} Hz)")
    if args.json:
        doc = {"terms": list(ident.terms), "pack_mass": ident.pack_mass,
               "coefficients": {tm: ident.coef[tm] for tm in ident.terms},
               "sigma": ident.sigma, "chi2_dof": ident.chi2, "dof": ident.dof,
               "condition_number": ident.cond, "harmonics": ident.harmonics,
               "equivalent_linear": ident.linear, "load_cell": ident.load_cell,
               "tests": [dataclasses.asdict(q) for q in ident.tests],
               "checks": [dataclasses.asdict(v) for v in vals], "notes": ident.notes,
               "output": str(out)}
        Path(args.json).write_text(json.dumps(doc, indent=2))
    return 0
