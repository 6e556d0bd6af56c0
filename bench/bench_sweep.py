#!/usr/bin/env python3
"""Benchmark of the suspension sweep (loadcarriage_ros/studies/sweep/): the paper's grid on the
bundled trial, serial vs parallel, measured side by side in one run.

    .venv/bin/python bench/bench_sweep.py [--repeats 5] [--out bench/results_sweep.json]

Grids: "paper" = unloaded + k 0.2..1.0 (5) x zeta 0.15..0.6 (4) = 21 sets (the paper's Fig. 9);
"large" = unloaded + 16 k x 8 zeta = 129 sets, where process start-up is a smaller share.
For each grid and repeat, alternated: ``naive`` = ``run_batch`` per set (kinematics, events and
contact recomputed every time), ``serial`` = ``run_sweep(workers=1)`` (kinematics once, reused),
``parallel`` = ``run_sweep(workers=<cores>)`` (fork pool started inside the timing, as the CLI
does), ``auto`` = ``run_sweep(workers=None)`` (the CLI default). Wall times are medians over the
repeats; frames/s = sets x trial frames / wall time; CPU s = user + system time of this process
and its worker processes (cpu/wall near 1 for serial = it had a core to itself; well below 1 =
it waited for a CPU, i.e. the machine was loaded, see load_average). Also checks that serial and
parallel rows are identical. No ROS.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

BAG = REPO / "bags" / "gait2354_walk1"


def _same(rows_a, rows_b) -> bool:
    import math
    for a, b in zip(rows_a, rows_b):
        for k in a:
            va, vb = a[k], b[k]
            if not (va == vb or (isinstance(va, float) and math.isnan(va) and math.isnan(vb))):
                return False
    return len(rows_a) == len(rows_b)


def _cpu() -> float:
    """CPU seconds of this process and its reaped children (user + system)."""
    import resource
    a = resource.getrusage(resource.RUSAGE_SELF)
    b = resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def bench_grid(name, frames, cfg, base, ks, zetas, repeats, cores) -> dict:
    from loadcarriage_ros.studies import sweep
    from loadcarriage_ros.core.pipeline import run_batch

    sets = sweep.parameter_grid(ks, zetas, base=base)
    n = len(frames)
    times = {"naive": [], "serial": [], "parallel": [], "auto": [], "prepare": []}
    cpu = {"naive": [], "serial": [], "parallel": [], "auto": []}
    identical = True
    auto_workers = None
    for _ in range(repeats):
        c0, t0 = _cpu(), time.perf_counter()
        for s in sets:
            run_batch(frames, cfg.with_pack(s.pack_model(base)), pack_cycle=True)
        times["naive"].append(time.perf_counter() - t0)
        cpu["naive"].append(_cpu() - c0)

        c0, t0 = _cpu(), time.perf_counter()
        prep = sweep.prepare_trial(frames, cfg)
        times["prepare"].append(time.perf_counter() - t0)
        ser = sweep.run_sweep(prep, sets, base, workers=1)
        times["serial"].append(time.perf_counter() - t0)
        cpu["serial"].append(_cpu() - c0)

        c0, t0 = _cpu(), time.perf_counter()
        prep_p = sweep.prepare_trial(frames, cfg)
        par = sweep.run_sweep(prep_p, sets, base, workers=cores)
        times["parallel"].append(time.perf_counter() - t0)
        cpu["parallel"].append(_cpu() - c0)

        c0, t0 = _cpu(), time.perf_counter()
        prep_a = sweep.prepare_trial(frames, cfg)
        aut = sweep.run_sweep(prep_a, sets, base, workers=None)
        times["auto"].append(time.perf_counter() - t0)
        cpu["auto"].append(_cpu() - c0)
        auto_workers = aut.workers
        identical &= _same(ser.rows, par.rows) and _same(ser.rows, aut.rows)
    med = {k: statistics.median(v) for k, v in times.items()}
    out = {"grid": name, "sets": len(sets), "k": list(ks), "zeta": list(zetas), "frames": n,
           "repeats": repeats, "workers_parallel": cores, "workers_auto": auto_workers,
           "wall_s_median": med, "wall_s_all": times,
           "cpu_s_median": {k: statistics.median(v) for k, v in cpu.items()},
           "cpu_s_all": cpu,
           "cpu_share_of_wall": {k: statistics.median(v) / med[k] for k, v in cpu.items()},
           "frames_per_s": {k: len(sets) * n / med[k] for k in ("naive", "serial", "parallel", "auto")},
           "sets_per_s": {k: len(sets) / med[k] for k in ("naive", "serial", "parallel", "auto")},
           "speedup_parallel_vs_serial": med["serial"] / med["parallel"],
           "speedup_reuse_vs_naive": med["naive"] / med["serial"],
           "serial_equals_parallel": bool(identical)}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default=str(REPO / "bench" / "results_sweep.json"))
    ap.add_argument("--no-large", action="store_true", help="only the paper's grid")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")

    import numpy as np
    from loadcarriage_ros.studies import sweep

    frames, cfg, base, mass = sweep.load_inputs(BAG)
    cores = sweep.available_cores()
    sweep.run_sweep(sweep.prepare_trial(frames, cfg), sweep.parameter_grid((1.0,), (0.3,)),
                    base, workers=1)                       # warm-up (imports, caches)
    grids = [("paper", sweep.PAPER_K, sweep.PAPER_ZETA)]
    if not args.no_large:
        grids.append(("large", tuple(np.round(np.linspace(0.1, 1.6, 16), 3)),
                      tuple(np.round(np.linspace(0.05, 0.75, 8), 3))))
    results = [bench_grid(name, frames, cfg, base, ks, zs, args.repeats, max(2, cores))
               for name, ks, zs in grids]
    doc = {"benchmark": "sweep", "script": "bench/bench_sweep.py",
           "timestamp_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
           "bag": str(BAG.relative_to(REPO)), "body_mass_kg": mass, "cores": cores,
           "cpu_count": os.cpu_count(), "python": platform.python_version(),
           "load_average_1min_at_end": os.getloadavg()[0],
           "auto_serial_below_s": sweep.AUTO_SERIAL_BELOW_S, "grids": results}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(doc, indent=2) + "\n")

    print(f"sweep benchmark: {BAG.name}, {results[0]['frames']} frames, {cores} core(s), "
          f"median of {args.repeats}; load average {doc['load_average_1min_at_end']:.1f}")
    print(f"{'grid':6} {'sets':>4}  {'mode':9} {'wall s':>8} {'cpu s':>7} {'frames/s':>10} {'sets/s':>8}")
    for r in results:
        for mode in ("naive", "serial", "parallel", "auto"):
            extra = ""
            if mode == "parallel":
                extra = f"  ({r['workers_parallel']} processes, {r['speedup_parallel_vs_serial']:.2f}x serial)"
            if mode == "auto":
                extra = f"  (chose {r['workers_auto']} process(es))"
            if mode == "serial":
                extra = f"  (kinematics once: {r['speedup_reuse_vs_naive']:.2f}x naive)"
            print(f"{r['grid']:6} {r['sets']:4d}  {mode:9} {r['wall_s_median'][mode]:8.3f} "
                  f"{r['cpu_s_median'][mode]:7.3f} "
                  f"{r['frames_per_s'][mode]:10.0f} {r['sets_per_s'][mode]:8.1f}{extra}")
        print(f"{'':6} {'':4}  serial and parallel rows identical: {r['serial_equals_parallel']}")
    print(f"wrote {args.out}")
    return 0 if all(r["serial_equals_parallel"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
