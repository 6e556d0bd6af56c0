#!/usr/bin/env python3
"""Where a live run's compute + transport goes: the source stage against the analysis chain.

    .venv/bin/python bench/latency_split.py WORKDIR [--release 6]

WORKDIR is a ``bench_latency.py`` work folder (``/tmp/lc_bench_latency_*``: ``probe_R.json``
and ``out_R/recording`` per run, one-process mode). For every joint-loads output released by a
frame (``bench_latency.latencies``' rule, release = ``--release`` grid frames: lag_frames plus
the contact's confirmation frames, 6 for the biofeedback recipe at 120 Hz) its compute +
transport is split at the recorder, which runs in the graph's process and logs the receive time
of every message (``log_clock="receive"`` for a live graph):

* source stage: the simulator's publication of the releasing camera frame (probe clock,
  CLOCK_MONOTONIC) -> the recorder's receipt of that frame's raw /segments (system clock),
  i.e. DDS from the simulator's process, the live source's frame assembly and its publish; the
  two clocks differ by a constant, so this is reported relative to its median;
* analysis chain: the recorder's receipt of the releasing frame's /segments -> its receipt of
  the output's /joint_loads (one clock): kinematics, pack, inverse dynamics and their hops;
* probe receipt: the probe's receipt of /joint_loads against the recorder's (relative to its
  median), i.e. whether the consumer's own process adds to the measured tail.
"""

from __future__ import annotations

import argparse
import json
import struct
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_latency as BL  # noqa: E402


def _stamp(data: bytes) -> int:
    sec, ns = struct.unpack_from("<iI", data, 4)      # CDR header, then header.stamp
    return sec * 1_000_000_000 + ns


def split(probe: dict, mcap_path: Path, release: int, ns: str = "/loadcarriage") -> dict:
    from mcap.reader import make_reader
    pub = np.array([np.nan if w is None else w for w in probe["publish_wall"]])
    grid, g_sorted, k_of = BL.frame_map(probe)
    seg_rec, jl_rec = {}, []
    with open(mcap_path, "rb") as f:
        for _s, ch, m in make_reader(f).iter_messages(topics=[f"{ns}/joint_loads",
                                                             f"{ns}/segments"]):
            if ch.topic.endswith("joint_loads"):
                jl_rec.append((_stamp(m.data), m.log_time * 1e-9))
            else:
                seg_rec[_stamp(m.data)] = m.log_time * 1e-9
    seg_ns = np.array(sorted(grid), dtype=np.int64)
    t_of = {grid[s]: seg_rec[s] for s in grid if s in seg_rec}
    k_at = {}
    for g in t_of:
        a = int(np.searchsorted(g_sorted, g))
        k_at[g] = int(k_of[a])
    jl_probe = {int(k): w for k, w in probe["recv"]["joint_loads"].items()}
    src, chain, rx = [], [], []
    for key, t in jl_rec:
        j = BL.match_stamp(seg_ns, key)
        if j is None or (grid[int(seg_ns[j])] + release) not in t_of:
            continue
        gr = grid[int(seg_ns[j])] + release
        src.append(t_of[gr] - pub[k_at[gr]])
        chain.append(t - t_of[gr])
        if key in jl_probe:
            rx.append(jl_probe[key] - t)
    src, chain, rx = (np.asarray(x) * 1e3 for x in (src, chain, rx))
    src -= np.median(src)
    rx -= np.median(rx)

    def q(x):
        return {"p50": float(np.median(x)), "p99": float(np.percentile(x, 99)),
                "max": float(x.max())}
    return {"outputs": int(len(chain)), "source_stage_rel_ms": q(src),
            "analysis_chain_ms": q(chain), "probe_receipt_rel_ms": q(rx)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("workdir", type=Path)
    ap.add_argument("--release", type=int, default=6)
    args = ap.parse_args(argv)
    runs = sorted(args.workdir.glob("probe_*.json"))
    if not runs:
        print(f"{args.workdir}: no probe_*.json (a bench_latency.py work folder?)",
              file=sys.stderr)
        return 2
    for pj in runs:
        r = pj.stem[len("probe_"):]
        rec = args.workdir / f"out_{r}" / "recording" / "recording.mcap"
        if not rec.is_file():
            print(f"{r}: no {rec}", file=sys.stderr)
            continue
        s = split(json.loads(pj.read_text()), rec, args.release)
        f = "p50 {p50:.1f} p99 {p99:.1f} max {max:.1f}"
        print(f"run {r}: {s['outputs']} outputs; source stage (rel.) "
              f"{f.format(**s['source_stage_rel_ms'])} | analysis chain "
              f"{f.format(**s['analysis_chain_ms'])} | probe receipt (rel.) "
              f"{f.format(**s['probe_receipt_rel_ms'])} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
