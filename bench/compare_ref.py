#!/usr/bin/env python3
"""The core benchmarks of this tree side by side with another git revision's package.

    .venv/bin/python bench/compare_ref.py [--ref main] [--rounds 2] [--only streaming,batch]
        [--batch-repeats 3] [--batch-warmup-frames 2000]

The reference revision's ``loadcarriage_ros`` and ``config`` are extracted (``git archive``)
into a temporary folder; ``bench/bench_core.py`` of this tree (the same measurements, the same
bag) then runs alternately with that package first on ``sys.path``
(``LOADCARRIAGE_BENCH_PKG``) and with this tree's, ``--rounds`` times each, one process per
run, so both sides see the same machine load. Prints per side the median over rounds of: the
streaming p50 / p99 per frame, the per-stage medians, the kinematics stage alone per estimator,
and the batch frames per second; writes them to ``bench/_parts/core_vs_ref.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _extract(ref: str, dest: Path) -> str:
    sha = subprocess.run(["git", "-C", str(REPO), "rev-parse", ref], check=True,
                         capture_output=True, text=True).stdout.strip()
    arch = subprocess.run(["git", "-C", str(REPO), "archive", sha, "loadcarriage_ros", "config"],
                          check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=arch, check=True)
    return sha


def _flat(doc: dict) -> dict:
    out = {}
    st = doc.get("streaming")
    if st:
        out["streaming p50 us"] = st["p50_us"]
        out["streaming p99 us"] = st["p99_us"]
        for k, v in st["stages"]["stages_us_p50"].items():
            out[f"stage {k} us (p50)"] = v
        for k, v in st.get("kinematics_estimators", {}).items():
            out[f"kinematics alone {k} p50 us"] = v["p50_us"]
            out[f"kinematics alone {k} p99 us"] = v["p99_us"]
    b = doc.get("batch")
    if b:
        out["batch zero-phase frames/s"] = b["zero_phase_fps_median"]
        out["batch fixed-lag frames/s"] = b["fixed_lag_fps_median"]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ref", default="main")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--only", default="streaming,batch")
    ap.add_argument("--batch-frames", type=int, default=100_000)
    ap.add_argument("--batch-repeats", type=int, default=3)
    ap.add_argument("--batch-warmup-frames", type=int, default=2000,
                    help="bench_core's untimed warm-up run per flavour (0: time the cold first "
                         "call, as bench_core did before session 5)")
    ap.add_argument("--out", default=str(REPO / "bench" / "_parts" / "core_vs_ref.json"))
    args = ap.parse_args(argv)
    head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], check=True,
                          capture_output=True, text=True).stdout.strip()
    runs: dict = {"ref": [], "head": []}
    with tempfile.TemporaryDirectory() as tmp:
        ref_dir = Path(tmp, "ref")
        ref_dir.mkdir()
        ref_sha = _extract(args.ref, ref_dir)
        for r in range(args.rounds):
            for side in ("ref", "head"):
                env = dict(os.environ)
                env.pop("LOADCARRIAGE_BENCH_PKG", None)
                if side == "ref":
                    env["LOADCARRIAGE_BENCH_PKG"] = str(ref_dir)
                out = Path(tmp, f"{side}{r}.json")
                print(f"round {r + 1}/{args.rounds}: {side}", flush=True)
                subprocess.run([sys.executable, str(REPO / "bench" / "bench_core.py"),
                                "--only", args.only, "--no-profile", "--out", str(out),
                                "--batch-frames", str(args.batch_frames),
                                "--batch-repeats", str(args.batch_repeats),
                                "--batch-warmup-frames", str(args.batch_warmup_frames)],
                               check=True, env=env)
                runs[side].append(_flat(json.loads(out.read_text())))
    keys = list(dict.fromkeys(k for side in runs.values() for d in side for k in d))
    table = {}
    for k in keys:
        vals = {side: statistics.median([d[k] for d in runs[side] if k in d])
                for side in runs if any(k in d for d in runs[side])}
        table[k] = vals
    print(f"\n| quantity | {args.ref} ({ref_sha[:7]}) | this tree ({head[:7]}) | ratio |")
    print("|---|---:|---:|---:|")
    for k, v in table.items():
        a, b = v.get("ref"), v.get("head")
        ratio = f"{b / a:.2f}" if a and b else ""
        fa = f"{a:,.1f}" if a is not None else "-"
        fb = f"{b:,.1f}" if b is not None else "-"
        print(f"| {k} | {fa} | {fb} | {ratio} |")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"ref": args.ref, "ref_sha": ref_sha, "head": head,
                                          "rounds": args.rounds, "median": table,
                                          "runs": runs}, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
