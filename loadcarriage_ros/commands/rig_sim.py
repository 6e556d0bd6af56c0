"""`loadcarriage rig-sim`: simulate load-carriage test-rig records of a pack model."""

from __future__ import annotations

import argparse

HELP = "simulate test-rig records (ram-driven mannequin + pack model, noisy channels) as a rig CSV"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--pack", help="pack YAML to simulate (default config/pack.yaml)")
    p.add_argument("--tests", default="",
                   help='sine tests "f=1,A=0.02;f=2,A=0.02[,T=10];..." (Hz, m displacement '
                        "amplitude of the mannequin, s; default T = 3 s + 12 periods)")
    p.add_argument("--sweep", action="append", default=[], metavar="F0:F1:T",
                   help="add a linear sine sweep F0 -> F1 Hz over T s (repeatable)")
    p.add_argument("--sweep-amplitude", type=float, default=0.01,
                   help="mannequin displacement amplitude of the sweeps, m (default 0.01)")
    p.add_argument("--step", action="append", type=float, default=[], metavar="A",
                   help="add a step test: up by A m and back down (repeatable)")
    p.add_argument("--step-duration", type=float, default=6.0, help="step test length, s (default 6)")
    p.add_argument("--noise", help="noise std devs, e.g. acc=0.05,force=2,disp=0.0005 "
                                   "(m/s^2, N, m; these are the defaults)")
    p.add_argument("--rate", type=float, default=200.0, help="sample rate, Hz (default 200)")
    p.add_argument("--mannequin-mass", type=float, default=40.0,
                   help="mannequin mass, kg (load-cell channel; default 40)")
    p.add_argument("--no-disp", action="store_true", help="do not record the disp_rel channel")
    p.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    p.add_argument("--output", "-o", required=True, help="rig CSV to write")


def run(args: argparse.Namespace) -> int:
    from ..core.errors import ConfigError
    from ..core.pack import PackModel
    from ..io.rig_csv import write_rig_csv
    from ..studies.identify.rig_sim import (RigTestSpec, parse_noise, parse_sweep, parse_tests,
                                            simulate_rig)

    model = PackModel.from_yaml(args.pack) if args.pack else PackModel.default()
    tests = parse_tests(args.tests) if args.tests.strip() else []
    tests += [parse_sweep(s, args.sweep_amplitude) for s in args.sweep]
    for A in args.step:
        if not A > 0:
            raise ConfigError(f"--step {A}: expected a height > 0 m")
        if not args.step_duration >= 3.0:
            raise ConfigError(f"--step-duration {args.step_duration}: expected >= 3 s")
        tests.append(RigTestSpec("step", 1.0, A, args.step_duration))
    if not tests:
        raise ConfigError("rig-sim: no tests: give --tests, --sweep or --step")
    noise = parse_noise(args.noise)
    recs = simulate_rig(model, tests, rate=args.rate, mannequin_mass=args.mannequin_mass,
                        noise=noise, seed=args.seed, displacement=not args.no_disp)
    header = (f"loadcarriage rig-sim: pack {args.pack or 'config/pack.yaml'} (m_p {model.mass:g} kg, "
              f"a1..a3 {model.a1:g} {model.a2:g} {model.a3:g}, b1..b3 {model.b1:g} {model.b2:g} "
              f"{model.b3:g}, c1..c3 {model.c1:g} {model.c2:g} {model.c3:g}); mannequin "
              f"{args.mannequin_mass:g} kg; rate {args.rate:g} Hz; noise "
              + ", ".join(f"{k}={v:g}" for k, v in noise.items()) + f"; seed {args.seed}\n"
              + "\n".join(f"test {r.name}: {r.spec.label()}, {r.spec.T:g} s" for r in recs))
    write_rig_csv(args.output, recs, header=header)
    for r in recs:
        print(f"rig-sim: test {r.name}: {r.spec.label()}, {len(r.t)} samples, pack force "
              f"{r.clean['F_yp'].min():.1f}..{r.clean['F_yp'].max():.1f} N, slide range "
              f"{1e3 * (r.clean['u'].max() - r.clean['u'].min()):.1f} mm")
    print(f"rig-sim: wrote {args.output} ({len(recs)} tests)")
    return 0
