"""`loadcarriage study MANIFEST.yaml`: convert / validate / sweep / optimize over many trials and
conditions, on Dask, into one tidy table with provenance (loadcarriage_ros/studies/cohort/)."""

from __future__ import annotations

import argparse

HELP = ("run a cohort study (trials x loads x suspensions; convert, validate, sweep, optimize) "
        "from a manifest on a local or remote Dask cluster; one Parquet/CSV table")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("manifest", metavar="MANIFEST.yaml", help="the study's manifest (trials, "
                   "conditions, tasks; schema in loadcarriage_ros/studies/cohort/ and docs/optimize.md)")
    p.add_argument("--output", "-o", required=True, help="output folder (study.parquet, "
                   "study.csv, study.json, study.log, cache/)")
    p.add_argument("--workers", type=int, default=2,
                   help="local Dask cluster of N worker processes (default 2); 0 = serial, no Dask")
    p.add_argument("--scheduler", metavar="tcp://HOST:8786",
                   help="use this Dask scheduler (and its workers) instead of a local cluster")
    p.add_argument("--force", action="store_true",
                   help="recompute trials whose inputs and parameters are unchanged")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    import sys

    from ..studies.cohort import load_manifest, run_study
    from ..core.errors import ConfigError

    if args.workers < 0:
        raise ConfigError(f"--workers {args.workers}: expected >= 0 (0 = serial)")
    if args.scheduler is not None and not str(args.scheduler).startswith(("tcp://", "tls://",
                                                                          "inproc://", "ws://")):
        raise ConfigError(f"--scheduler {args.scheduler!r}: expected an address such as "
                          "tcp://HOST:8786")
    man = load_manifest(args.manifest)
    prog = sys.stderr if (sys.stderr.isatty() and not args.no_progress) else None
    res = run_study(man, args.output, workers=args.workers, scheduler=args.scheduler,
                    force=args.force, progress=prog)
    ok = sum(r["status"] == "ok" for r in res.rows)
    print(f"study {man.study}: {len(man.trials)} trials ({len(res.computed)} computed, "
          f"{len(res.cached)} unchanged, {len(res.failed)} failed) -> {len(res.rows)} rows "
          f"({ok} ok) in {res.wall_s:.1f} s ({res.mode})")
    for r in res.rows:
        if r["status"] == "failed":
            print(f"  FAILED {r['trial']} ({r['task']}): {r['error']}")
    print(f"  wrote {args.output}/study.parquet, study.csv, study.json, study.log")
    return 0
