#!/usr/bin/env python3
"""Benchmark of the suspension optimiser and the cohort study, measured side by side in one run.

    .venv/bin/python bench/bench_optimize.py [--out bench/_parts/optimize.json] [--trials 8]

* **optimizer**: `loadcarriage optimize`'s search (optimize.optimize_design) on the bundled
  trial, objective knee_peak, travel <= 40 mm and no tensile force, in the paper's box; the CLI
  defaults (popsize 15, maxiter 60) serially and with 2 worker processes evaluating each
  generation; wall time, model evaluations, generations, evaluations until the best point, time
  per evaluation, and whether both found the same optimum.
* **cohort**: a study of ``--trials`` trials (the shared gait2354 trial, its synthetic variants
  with scaled body masses and resampled rates, the bundled bag) x 2 loads x 2 suspensions,
  tasks convert + sweep: serial (no Dask) vs a 2-worker local Dask cluster (cluster start-up
  timed apart), trials per second, and that the tables are equal.

The machine is shared: load_average is recorded at the start and the end; numbers taken under
load are not idle-machine numbers. No ROS.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import _util as U  # noqa: E402

SHARED = U.REPO.parent / "shared" / "data" / "gait2354"


def bench_optimizer(workers_list=(1, 2), popsize=15, maxiter=60) -> dict:
    from loadcarriage_ros.studies import optimize as O
    from loadcarriage_ros.studies import sweep
    frames, cfg, base, mass = sweep.load_inputs(U.BAG)
    prep = sweep.prepare_trial(frames, cfg)
    space = O.DesignSpace.parse("k=0.2:1,zeta=0.15:0.6")
    cons = O.Constraints(travel_max=0.040, no_tensile=True)
    out = {"objective": "knee_peak", "bounds": space.text(), "constraints": cons.text(),
           "popsize": popsize, "maxiter": maxiter, "runs": []}
    for w in workers_list:
        ev = O.TrialEvaluator(prep, base, 10.0)
        t0 = time.perf_counter()
        pb = O.Problem(space, ev, O.Objective.parse("knee_peak"), cons,
                       ref_params={"k": 1.0, "zeta": 0.3}, workers=w)
        try:
            r = O.search(pb, popsize=popsize, maxiter=maxiter, seed=0)
        finally:
            pb.close()
        wall = time.perf_counter() - t0
        out["runs"].append({"workers": w, "wall_s": wall, "search_wall_s": r.wall_s,
                            "evaluations": r.n_eval, "generations": r.generations,
                            "evaluations_to_best": r.evals_to_best,
                            "ms_per_evaluation": 1e3 * r.wall_s / max(r.n_eval, 1),
                            "optimum": list(r.best.x), "objective": r.best.value,
                            "message": r.message})
    xs = [tuple(run["optimum"]) for run in out["runs"]]
    out["same_optimum"] = all(x == xs[0] for x in xs)
    return out


def _manifest(tmp: Path, n: int) -> Path:
    trials = [f"""  - id: gait2354
    markers: {SHARED / 'subject01_walk1.trc'}
    static: {SHARED / 'subject01_static.trc'}
    marker_map: {U.REPO / 'config' / 'markers_gait2354.yaml'}""",
              f"""  - id: bundled
    bag: {U.BAG}"""]
    variants = [("scale_mass", 0.8), ("scale_mass", 1.2), ("resample_hz", 100),
                ("resample_hz", 120), ("scale_mass", 1.4), ("resample_hz", 90),
                ("scale_mass", 0.9), ("resample_hz", 150)]
    for i in range(max(0, n - 2)):
        key, v = variants[i % len(variants)]
        trials.append(f"""  - id: var{i}_{key}{v:g}
    variant_of: gait2354
    {key}: {v}""")
    p = tmp / "bench_manifest.yaml"
    p.write_text("study: bench\ntasks: [convert, sweep]\nconditions:\n  pack_mass: [10, 20]\n"
                 "  suspensions: [{k: 0.4, zeta: 0.3}, {k: 1.0, zeta: 0.3}]\ntrials:\n"
                 + "\n".join(trials) + "\n")
    return p


def _warm():
    import loadcarriage_ros.studies.cohort  # noqa: F401
    import loadcarriage_ros.studies.optimize  # noqa: F401
    import loadcarriage_ros.studies.sweep  # noqa: F401
    import loadcarriage_ros.io.trial  # noqa: F401
    return True


def bench_cohort(n_trials: int, workers: int = 2) -> dict:
    import logging
    from distributed import Client, LocalCluster
    from loadcarriage_ros.studies.cohort import load_manifest, run_study
    if not SHARED.is_dir():
        return {"skipped": f"{SHARED} not found"}
    tmp = Path(tempfile.mkdtemp(prefix="bench_cohort_"))
    man = load_manifest(_manifest(tmp, n_trials))
    t0 = time.perf_counter()
    ser = run_study(man, tmp / "serial", workers=0, force=True)
    serial_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    cl = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      dashboard_address=None, silence_logs=logging.ERROR)
    client = Client(cl)
    startup_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    client.run(_warm)                 # each worker imports the package once (not per trial)
    warm_s = time.perf_counter() - t0
    try:
        t0 = time.perf_counter()
        par = run_study(man, tmp / "dask", client=client, force=True)
        dask_s = time.perf_counter() - t0
    finally:
        client.close()
        cl.close()
    import pyarrow.parquet as pq
    a = pq.read_table(tmp / "serial" / "study.parquet")
    b = pq.read_table(tmp / "dask" / "study.parquet")
    same = a.column_names == b.column_names and all(
        (x == y) or (isinstance(x, float) and x != x and y != y)
        for c in a.column_names for x, y in zip(a[c].to_pylist(), b[c].to_pylist()))
    n = len(man.trials)
    return {"trials": n, "rows": len(ser.rows), "workers": workers,
            "serial_s": serial_s, "dask_s": dask_s, "dask_cluster_startup_s": startup_s,
            "dask_worker_import_s": warm_s,
            "serial_trials_per_s": n / serial_s, "dask_trials_per_s": n / dask_s,
            "dask_trials_per_s_with_startup": n / (dask_s + startup_s + warm_s),
            "speedup": serial_s / dask_s, "tables_equal": bool(same),
            "failed": ser.failed + par.failed, "cpus": os.cpu_count()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(HERE / "_parts" / "optimize.json"))
    ap.add_argument("--trials", type=int, default=8)
    ap.add_argument("--popsize", type=int, default=15)
    ap.add_argument("--maxiter", type=int, default=60)
    args = ap.parse_args(argv)
    doc = {"machine": U.machine(), "command": "python bench/bench_optimize.py "
           + " ".join(argv if argv is not None else sys.argv[1:])}
    doc["optimizer"] = bench_optimizer(popsize=args.popsize, maxiter=args.maxiter)
    doc["cohort"] = bench_cohort(args.trials)
    doc["machine_end"] = U.machine()
    U.write_json(args.out, doc)
    o, c = doc["optimizer"], doc["cohort"]
    for r in o["runs"]:
        print(f"optimizer, {r['workers']} worker(s): {r['wall_s']:.2f} s, {r['evaluations']} "
              f"evaluations ({r['generations']} generations, best after "
              f"{r['evaluations_to_best']}), {r['ms_per_evaluation']:.1f} ms each")
    if "skipped" not in c:
        print(f"cohort, {c['trials']} trials: serial {c['serial_trials_per_s']:.2f} trials/s, "
              f"Dask {c['workers']} workers {c['dask_trials_per_s']:.2f} trials/s "
              f"(+{c['dask_cluster_startup_s']:.1f} s cluster start, {c['dask_worker_import_s']:.1f} s "
              f"worker imports); tables equal "
              f"{c['tables_equal']}")
    print(f"load average {doc['machine']['loadavg']} -> {doc['machine_end']['loadavg']}; wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
