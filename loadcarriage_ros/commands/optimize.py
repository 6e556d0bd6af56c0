"""`loadcarriage optimize`: the suspension that minimises a load or energy objective over a
trial's steady gait cycle, under a designer's constraints (loadcarriage_ros/optimize.py)."""

from __future__ import annotations

import argparse

HELP = ("find the pack suspension (k/K, zeta/b1, nonlinear terms, strap share) minimising a "
        "load or MEE objective under travel / tensile / natural-frequency constraints; write "
        "the optimum's pack.yaml, a report and figures")


def add_arguments(p: argparse.ArgumentParser) -> None:
    from .sweep import add_common
    add_common(p)
    p.add_argument("--objective", default="strap_peak", metavar="NAME|NAME=W,...",
                   help="strap_peak, strap_rms, pack_fy_peak, hip_peak, knee_peak, mee, or a "
                        "weighted sum of them normalised at the reference pack, e.g. "
                        "strap_peak=1,mee=1 (default strap_peak)")
    p.add_argument("--bounds", default="k=0.2:1,zeta=0.15:0.6", metavar="NAME=LO:HI,...",
                   help="design variables and their box: k or K, zeta or b1, a2, a3, b2, b3, "
                        "hip_share (default the paper's grid box k=0.2:1,zeta=0.15:0.6)")
    p.add_argument("--max-travel", type=float, metavar="M",
                   help="constraint: max |u_rel| (slide from the static equilibrium) over the "
                        "steady cycle, metres")
    p.add_argument("--no-tensile", action="store_true",
                   help="constraint: the pack never pulls the trunk up along its axis (F_yp >= 0)")
    p.add_argument("--fn-band", metavar="LO:HI", help="constraint: natural frequency band, Hz")
    p.add_argument("--pareto", metavar="OBJ1,OBJ2",
                   help="also the two-objective Pareto front (e.g. strap_peak,mee)")
    p.add_argument("--pareto-weights", type=int, default=5, metavar="N",
                   help="Chebyshev scalarisations between the two anchors (default 5)")
    p.add_argument("--popsize", type=int, default=15,
                   help="differential evolution: members per variable (default 15)")
    p.add_argument("--maxiter", type=int, default=60, help="max generations (default 60)")
    p.add_argument("--tol", type=float, default=1e-3, help="DE relative tolerance (default 1e-3)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0: reproducible)")
    p.add_argument("--map-points", type=int, default=21,
                   help="objective map of the first two variables, N x N points (0: none)")
    p.add_argument("--output", "-o", required=True, help="output folder")


def _band(text):
    from ..core.errors import ConfigError
    from .sweep import parse_floats
    parts = str(text).split(":")
    if len(parts) != 2:
        raise ConfigError(f"--fn-band {text!r}: expected LO:HI in Hz, e.g. 0.8:2.5")
    a, b = (parse_floats(x, "--fn-band")[0] for x in parts)
    return a, b


def run(args: argparse.Namespace) -> int:
    import shlex
    import sys
    from pathlib import Path

    import yaml

    from ..studies import optimize as O
    from ..studies import sweep
    from ..core.errors import ConfigError
    from .sweep import parse_nonlinear, workers_arg

    for name in ("popsize", "maxiter"):
        if getattr(args, name) < 1:
            raise ConfigError(f"--{name} {getattr(args, name)}: expected an integer >= 1")
    if args.pareto_weights < 0:
        raise ConfigError(f"--pareto-weights {args.pareto_weights}: expected >= 0")
    if args.mass is not None and not args.mass > 0:
        raise ConfigError(f"--mass {args.mass}: expected > 0 kg")
    if not args.pack_mass > 0:
        raise ConfigError(f"--pack-mass {args.pack_mass}: expected > 0 kg")
    space = O.DesignSpace.parse(args.bounds)
    objective = O.Objective.parse(args.objective)
    cons = O.Constraints(travel_max=args.max_travel, no_tensile=args.no_tensile,
                         fn_band=_band(args.fn_band) if args.fn_band else None)
    pareto = None
    if args.pareto:
        names = [x.strip() for x in args.pareto.split(",")]
        if len(names) != 2:
            raise ConfigError(f"--pareto {args.pareto!r}: expected two objectives OBJ1,OBJ2")
        pareto = (names[0], names[1])
    workers = workers_arg(args.workers)
    workers = 1 if workers is None else workers
    nonlinear = parse_nonlinear(args.nonlinear)
    # pack options that `sweep` may share (position convention, travel, end-stop) reach the
    # base pack the same way when this version of sweep.load_inputs has them
    extra = {k: getattr(args, k) for k in ("position", "travel", "stop_stiffness")
             if getattr(args, k, None) is not None}
    frames, cfg, base, mass = sweep.load_inputs(args.bag, body_mass=args.mass,
                                                pipeline_config=args.config,
                                                pack_config=args.pack_config, K0=args.K0,
                                                **extra)
    if nonlinear:
        from dataclasses import replace
        base = replace(base, **nonlinear)
    prep = sweep.prepare_trial(frames, cfg)
    ev = O.TrialEvaluator(prep, base, args.pack_mass)
    res = O.optimize_design(ev, space, objective, cons, popsize=args.popsize,
                            maxiter=args.maxiter, tol=args.tol, seed=args.seed, workers=workers,
                            pareto=pareto, pareto_weights=args.pareto_weights)
    base_path = Path(args.pack_config) if args.pack_config else None
    from ..core.pack import DEFAULT_CONFIG
    base_path = base_path or (DEFAULT_CONFIG if DEFAULT_CONFIG.exists() else None)
    base_doc = yaml.safe_load(base_path.read_text()) if base_path else None
    if args.K0 is not None and base_doc is not None:
        base_doc.setdefault("suspension", {})["K0"] = float(args.K0)
    cmd = "loadcarriage " + " ".join(shlex.quote(a) for a in sys.argv[1:]) \
        if Path(sys.argv[0]).name == "loadcarriage" else "loadcarriage optimize ..."
    meta = {"command": cmd, "bag": str(args.bag), "body_mass_kg": mass,
            "pack_mass_kg": args.pack_mass, "K0_N_per_m": base.K0, "nonlinear": nonlinear,
            "popsize": args.popsize, "maxiter": args.maxiter, "tol": args.tol, "seed": args.seed,
            "cycle_rows": list(prep.cycle)}
    O.write_design(res, args.output, meta, base_doc=base_doc, map_points=args.map_points)
    r = res.result
    print(f"optimize: {objective.name} over {space.text()}, constraints: {cons.text()}")
    print(f"  {r.n_eval} evaluations ({r.generations} DE generations + polish) in "
          f"{r.wall_s:.1f} s; best after {r.evals_to_best}")
    if r.best is None:
        print("  no feasible design in the box under these constraints")
        return 1
    obj = res.problem.objective
    print(f"  optimum: {', '.join(f'{n} = {v:.4g}' for n, v in zip(space.names, r.best.x))}: "
          f"{obj.name} = {obj(r.best.metrics):.4g} {obj.unit} (f_n {res.pack.natural_frequency:.2f} Hz, "
          f"travel {1000 * r.best.metrics['travel']:.1f} mm)")
    if res.grid_best is not None:
        g = obj(res.grid_best.metrics)
        print(f"  best paper-grid point: {', '.join(f'{n} = {v:.4g}' for n, v in zip(space.names, res.grid_best.x))}: "
              f"{g:.4g} {obj.unit} (optimum {100 * (g - obj(r.best.metrics)) / g:.2f} % lower)")
    elif res.grid:
        print("  no paper-grid point satisfies the constraints")
    if res.pareto is not None:
        print(f"  Pareto front {res.pareto.objectives[0]} vs {res.pareto.objectives[1]}: "
              f"{len(res.pareto.front)} points ({res.pareto.n_eval} evaluations)")
    bad = O.pack_yaml_mismatch(Path(args.output) / "pack.yaml", res.pack)
    if bad:
        print(f"  WARNING: {args.output}/pack.yaml read back differs from the optimum's pack in "
              f"{', '.join(bad)} (an option the base pack file does not carry)")
    print(f"  wrote {args.output}/pack.yaml, optimize.md, optimize.json, optimize.png"
          f"{', pareto.csv, pareto.png' if res.pareto is not None else ''}")
    return 0
