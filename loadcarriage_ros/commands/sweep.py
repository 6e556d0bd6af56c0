"""`loadcarriage sweep`: the paper's suspension study on one trial (loadcarriage_ros/studies/sweep/).

Also the option parsing the sweep-like commands share (report, figures, optimize): the options of
:func:`add_common`, ``--workers`` and the text forms of lists, K:ZETA pairs and nonlinear terms."""

from __future__ import annotations

import argparse

HELP = ("run the batch pipeline (steady pack cycle, same kinematics) over a grid of pack "
        "suspensions; write sweep.csv and time histories")


def add_common(p: argparse.ArgumentParser) -> None:
    """Options shared by `sweep` and `report`."""
    p.add_argument("--bag", required=True, help="segment bag (from `loadcarriage convert`)")
    p.add_argument("--mass", type=float, metavar="KG", help="body mass, kg (default: from the bag)")
    p.add_argument("--pack-mass", type=float, default=10.0, metavar="KG",
                   help="backpack mass, kg (default 10, the paper's)")
    p.add_argument("--K0", type=float, metavar="N/M",
                   help="reference stiffness K0 of k = K/K0 (default: config/pack.yaml, 1600 N/m)")
    p.add_argument("--nonlinear", metavar="KEY=V,...",
                   help="nonlinear suspension terms of eq. 7 for every set: a2, a3, b2, b3, c1, "
                        "c2, c3 (e.g. a3=2e5,b2=50)")
    p.add_argument("--position", choices=("loaded", "unloaded"),
                   help="where the pack's d_y is measured: loaded = every set's loaded pack rests "
                        "at d_y (default of config/pack.yaml: the grid changes the suspension, "
                        "not where the pack hangs); unloaded = the paper's reading, the pack "
                        "hangs m_p g / K below d_y")
    p.add_argument("--travel", type=float, metavar="M",
                   help="allowed slide either side of the rest position, m (default: "
                        "config/pack.yaml, 0.10); frames beyond it are flagged")
    p.add_argument("--stop-stiffness", type=float, metavar="N/M3",
                   help="end-stop k_s of E = k_s sign(u_rel)(|u_rel| - travel)^3 beyond the "
                        "travel (default: config/pack.yaml, 0 = none)")
    p.add_argument("--config", help="pipeline YAML (default config/pipeline.yaml)")
    p.add_argument("--pack-config", help="pack YAML for geometry and straps (default config/pack.yaml)")
    p.add_argument("--workers", default="auto",
                   help="worker processes: a number, or auto (serial when that is faster; default)")


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_common(p)
    p.add_argument("--k", default="0.2,0.4,0.6,0.8,1.0", metavar="K,...",
                   help="relative stiffnesses K/K0 (default the paper's 0.2,0.4,0.6,0.8,1.0)")
    p.add_argument("--zeta", default="0.15,0.3,0.45,0.6", metavar="Z,...",
                   help="damping ratios c / (2 sqrt(K m_p)) (default the paper's 0.15,0.3,0.45,0.6)")
    p.add_argument("--history", default="0.4:0.05,0.7:0.05,1.0:0.05", metavar="K:ZETA,...",
                   help="sets whose full time histories are written (added to the sweep when not "
                        "on the grid; default the paper's Figs 10-11 sets; 'none' = only the "
                        "unloaded history)")
    p.add_argument("--output", "-o", required=True, help="output folder")


def workers_arg(text: str):
    from ..core.errors import ConfigError
    if str(text).strip().lower() == "auto":
        return None
    try:
        n = int(text)
    except ValueError:
        raise ConfigError(f"--workers {text!r}: expected a number >= 1 or auto") from None
    if n < 1:
        raise ConfigError(f"--workers {text!r}: expected a number >= 1 or auto")
    return n


def parse_floats(text: str, name: str) -> list[float]:
    """``"0.2,0.4"`` -> [0.2, 0.4]; ConfigError naming the option on anything else."""
    import math

    from ..core.errors import ConfigError
    items = [x.strip() for x in str(text).split(",")]
    if not items or any(x == "" for x in items):
        raise ConfigError(f"{name} {text!r}: expected comma-separated numbers, e.g. 0.2,0.4")
    out = []
    for x in items:
        try:
            v = float(x)
        except ValueError:
            raise ConfigError(f"{name} {text!r}: {x!r} is not a number") from None
        if not math.isfinite(v):
            raise ConfigError(f"{name} {text!r}: {x!r} is not a finite number")
        out.append(v)
    return out


def parse_pairs(text: str, name: str) -> list[tuple[float, float]]:
    """``"0.4:0.05,1:0.05"`` -> [(0.4, 0.05), (1.0, 0.05)] (k:zeta pairs); "" or "none" -> []."""
    from ..core.errors import ConfigError
    if str(text).strip().lower() in ("", "none"):
        return []
    out = []
    for item in str(text).split(","):
        parts = item.strip().split(":")
        if len(parts) != 2:
            raise ConfigError(f"{name} {text!r}: {item.strip()!r} is not K:ZETA (e.g. 0.4:0.05)")
        k, z = (parse_floats(p, name)[0] for p in parts)
        out.append((k, z))
    return out


def parse_nonlinear(text: str | None) -> dict[str, float]:
    """``"a2=100,a3=5e3"`` -> {"a2": 100.0, "a3": 5000.0}; unknown keys -> ConfigError
    (studies.sweep.engine.check_nonlinear)."""
    from ..core.errors import ConfigError
    from ..studies.sweep.engine import NONLINEAR_KEYS, check_nonlinear
    if text is None or str(text).strip() == "":
        return {}
    out: dict[str, float] = {}
    for item in str(text).split(","):
        if "=" not in item:
            raise ConfigError(f"--nonlinear {text!r}: {item.strip()!r} is not KEY=VALUE "
                              f"(keys {', '.join(NONLINEAR_KEYS)})")
        key, val = (x.strip() for x in item.split("=", 1))
        out[key] = parse_floats(val, f"--nonlinear {key}")[0]
    check_nonlinear(out)
    return out


def sweep_from_args(args, k_values, zeta_values, history, output, unloaded_history=True):
    """Load the inputs, run the sweep, write it (histories of ``history`` and, if
    ``unloaded_history``, of the unloaded set); returns (SweepResult, meta)."""
    from pathlib import Path
    from ..studies import sweep

    workers = workers_arg(args.workers)
    nonlinear = parse_nonlinear(args.nonlinear)
    frames, cfg, base, mass = sweep.load_inputs(args.bag, body_mass=args.mass,
                                                pipeline_config=args.config,
                                                pack_config=args.pack_config, K0=args.K0,
                                                position=getattr(args, "position", None),
                                                travel=getattr(args, "travel", None),
                                                stop_stiffness=getattr(args, "stop_stiffness", None))
    sets = sweep.parameter_grid(k_values, zeta_values, mass=args.pack_mass, nonlinear=nonlinear,
                                history=history, base=base)
    labels = (["unloaded"] if unloaded_history else []) + [sweep.SuspensionSet(k, z).label
                                                            for k, z in history]
    res = sweep.sweep_trial(frames, cfg, sets, base, history=labels, workers=workers)
    meta = {"bag": str(Path(args.bag)), "body_mass_kg": mass, "pack_mass_kg": args.pack_mass,
            "K0_N_per_m": base.K0, "k": list(k_values), "zeta": list(zeta_values),
            "position_convention": base.position,
            "position_note": ("loaded: every set's loaded pack rests at d_y (its position is held "
                              "fixed across the grid)" if base.position == "loaded" else
                              "unloaded (the paper's): d_y is the unloaded spring's position, "
                              "the loaded pack hangs m_p g / K below it"),
            "travel_m": base.travel, "stop_stiffness_N_per_m3": base.stop_stiffness,
            "history": [list(h) for h in history], "nonlinear": nonlinear,
            "pack_geometry": {"d_x": base.d_x, "d_y": base.d_y, "inertia": base.inertia,
                              "shoulder_y": base.straps.shoulder_y, "hip_y": base.straps.hip_y,
                              "hip_tangential_share": base.straps.hip_tangential_share},
            "substeps": cfg.substeps, "cutoff_hz": cfg.cutoff_hz, "transfer": cfg.transfer,
            "r_to": cfg.r_to, "cop_rule": cfg.cop_rule}
    sweep.write_sweep(res, output, meta)
    return res, meta


def run(args: argparse.Namespace) -> int:
    k_values = parse_floats(args.k, "--k")
    zeta_values = parse_floats(args.zeta, "--zeta")
    history = parse_pairs(args.history, "--history")
    res, meta = sweep_from_args(args, k_values, zeta_values, history, args.output)
    n = len(res.sets)
    print(f"sweep: {n} sets ({len(k_values)} k x {len(zeta_values)} zeta + unloaded"
          f"{' + ' + str(n - 1 - len(k_values) * len(zeta_values)) + ' history' if n - 1 > len(k_values) * len(zeta_values) else ''}) "
          f"on {res.frames} frames in {res.wall_s:.2f} s ({res.workers} process"
          f"{'es' if res.workers > 1 else ''}; kinematics once in {res.prepare_s:.3f} s); "
          f"wrote {args.output}/sweep.csv and {len(res.histories)} histories")
    loaded = [r for r in res.rows if r["loaded"]]
    print(f"  pack position: {meta['position_note']}")
    out = [r["label"] for r in loaded if r["frames_out_of_travel"] or r["frames_tensile"]]
    if out:
        print(f"  FLAGGED: {len(out)} set(s) leave the +-{meta['travel_m']:g} m travel or turn "
              f"tensile in the analysis window: {', '.join(out)} (sweep.csv frames_out_of_travel, "
              "frames_tensile)")
    bad = [r["label"] for r in loaded if not r["pack_converged"]]
    if loaded:
        m = [r["mee_mean_J"] for r in loaded]
        print(f"  MEE per cycle {min(m):.1f}-{max(m):.1f} J loaded, "
              f"{res.rows[0]['mee_mean_J']:.1f} J unloaded; peak vertical pack force "
              f"{min(r['peak_pack_Fy_N'] for r in loaded):.1f}-"
              f"{max(r['peak_pack_Fy_N'] for r in loaded):.1f} N")
    if bad:
        print(f"  WARNING: pack cycle not steady for {', '.join(bad)} (pack_converged = 0)")
    return 0
