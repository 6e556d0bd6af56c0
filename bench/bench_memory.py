#!/usr/bin/env python3
"""Resident memory over a long run: does it stay flat?

    .venv/bin/python bench/bench_memory.py [--out bench/_parts/memory.json]
        [--stream-frames 432000] [--graph-loop 100]

1. Core streaming: ``StreamingPipeline`` over --stream-frames frames of 120 Hz input (default
   432 000 = one hour), the bundled trial resampled to 120 Hz and its first gait cycle looped,
   generated frame by frame (nothing of the input is held), as fast as it runs. RSS of the
   process (/proc/self/status VmRSS) every 10 000 frames; growth = last sample - the sample
   after the first 10 000 frames (warm-up: imports, caches, first allocations).
2. Graph: the whole graph in one process (ros/graph.py run_in_process, MCAP recorder
   included) replaying the trial looped --graph-loop times as fast as it goes; RSS sampled
   every 0.5 s by a thread, progress from the joint-loads count (timing_shim.py); growth is
   counted after the first 2 500 frames (the DDS histories of depth 2000 fill first). The graph
   runs at a few hundred frames/s, so an hour of 120 Hz input (432 000 frames) is not practical
   in minutes: --graph-loop 300 = 22 200 frames (3 min of 120 Hz input); the growth over the
   run and its slope (MB per 100 000 frames) are reported, the hour an extrapolation of that
   slope, said so.
Each part runs in its own process (``--part``) so one does not inherit the other's heap.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

import _util as U


def part_stream(n_frames: int, every: int) -> dict:
    from loadcarriage_ros.core.pipeline import StreamingPipeline, loop_frames
    rate = U.REALTIME_HZ
    cfg = U.config()
    f = U.resample(U.load_bag(), rate)
    i0, i1 = U.cycle_rows(f, cfg)
    two = loop_frames(f, i0, i1, 2)
    L = i1 - i0
    P, D, tc = two.proximal[:L].copy(), two.distal[:L].copy(), two.t[:L] - two.t[0]
    period = float(two.t[L] - two.t[0])
    dx = float(two.proximal[L, 0, 0] - two.proximal[0, 0, 0])
    names, floor_y = two.names, two.floor_y
    del f, two
    sp = StreamingPipeline(cfg, names, rate, floor_y)
    samples = [(0, U.rss_mb())]
    produced = 0
    shift = np.zeros(2)
    t0 = time.perf_counter()
    for k in range(n_frames):
        r, i = divmod(k, L)
        shift[0] = r * dx
        produced += len(sp.step(tc[i] + r * period, P[i] + shift, D[i] + shift))
        if (k + 1) % every == 0:
            samples.append((k + 1, U.rss_mb()))
    produced += len(sp.flush())
    dt = time.perf_counter() - t0
    samples.append((n_frames, U.rss_mb()))
    import pickle
    # what the pipeline keeps by design: the completed gait cycles (MEE) until a caller takes them
    kept = len(pickle.dumps(sp.completed)) / 2 ** 20
    return _growth(samples, every, {"frames": n_frames, "produced": produced,
                                    "completed_cycles_pickled_mb": kept,
                                    "input_hours_at_120hz": n_frames / rate / 3600.0,
                                    "elapsed_s": dt, "mean_us_per_frame": dt / n_frames * 1e6,
                                    "completed_cycles": len(sp.completed)})


def _growth(samples, warm_frames, doc) -> dict:
    fr = np.array([s[0] for s in samples], float)
    mb = np.array([s[1] for s in samples], float)
    w = int(np.searchsorted(fr, warm_frames))
    base = mb[w] if w < len(mb) else mb[0]
    slope = np.polyfit(fr[w:], mb[w:], 1)[0] if len(fr) - w >= 3 else np.nan
    doc.update({"rss_start_mb": float(mb[0]), "rss_after_warmup_mb": float(base),
                "rss_end_mb": float(mb[-1]), "rss_max_mb": float(mb.max()),
                "growth_after_warmup_mb": float(mb[-1] - base),
                "slope_mb_per_100k_frames": float(slope * 1e5),
                "warmup_frames": int(fr[w]) if w < len(fr) else 0,
                "samples": [[int(a), round(float(b), 2)] for a, b in zip(fr, mb)]})
    return doc


def part_graph(loop: int, domain: int) -> dict:
    import timing_shim
    from loadcarriage_ros.ros.graph import GraphSpec, run_in_process
    record: dict = {}
    timing_shim.install(record)
    work = Path(tempfile.mkdtemp(prefix="lc_bench_mem_"))
    samples = []
    stop = threading.Event()

    def sampler():
        while not stop.is_set():
            e = record.get("inverse_dynamics", {}).get("/loadcarriage/joint_loads")
            samples.append((e[2] if e else 0, U.rss_mb()))
            stop.wait(0.5)
    th = threading.Thread(target=sampler, daemon=True)
    spec = GraphSpec(output=str(work / "out"), bag=str(U.BAG), loop=loop, speed=0.0,
                     pack_mass=U.PACK_MASS, domain_id=domain)
    t0 = time.monotonic()
    th.start()
    try:
        res = run_in_process(spec, timeout=3600)
    finally:
        stop.set()
        th.join()
    wall = time.monotonic() - t0
    n = int(res["info"]["frames"])
    # keep the samples while frames were flowing (before the end-of-stream / recorder close)
    flow = [s for s in samples if 0 < s[0] < n] or samples
    # warm-up: every publisher's DDS history (DATA_QOS, depth QUEUE_DEPTH = 2000 messages per
    # topic) fills during the first 2000 frames; growth is counted after that
    from loadcarriage_ros.ros.common import QUEUE_DEPTH
    doc = _growth(flow, max(QUEUE_DEPTH + 500, n // 10), {"frames": n, "wall_s": wall,
                                            "input_minutes_at_120hz": n / U.REALTIME_HZ / 60})
    doc["extrapolated_growth_mb_per_432k_frames"] = doc["slope_mb_per_100k_frames"] * 4.32
    doc["rss_after_run_mb"] = U.rss_mb()
    import shutil
    shutil.rmtree(work, ignore_errors=True)
    return doc


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(U.REPO / "bench" / "_parts" / "memory.json"))
    ap.add_argument("--stream-frames", type=int, default=432_000)
    ap.add_argument("--sample-every", type=int, default=10_000)
    ap.add_argument("--graph-loop", type=int, default=300)
    ap.add_argument("--domain", type=int, default=U.DOMAINS["memory"])
    ap.add_argument("--part", choices=("stream", "graph"))
    args = ap.parse_args(argv)
    if args.part == "stream":
        U.write_json(args.out, part_stream(args.stream_frames, args.sample_every))
        return 0
    if args.part == "graph":
        U.write_json(args.out, part_graph(args.graph_loop, args.domain))
        return 0
    doc = {"machine": U.machine()}
    with tempfile.TemporaryDirectory() as tmp:
        for part in ("stream", "graph"):
            out = Path(tmp) / f"{part}.json"
            t0 = time.monotonic()
            subprocess.run([sys.executable, __file__, "--part", part, "--out", str(out),
                            "--stream-frames", str(args.stream_frames), "--sample-every",
                            str(args.sample_every), "--graph-loop", str(args.graph_loop),
                            "--domain", str(args.domain)], check=True)
            doc[part] = json.loads(out.read_text())
            d = doc[part]
            print(f"memory {part}: {d['frames']} frames, RSS {d['rss_after_warmup_mb']:.1f} -> "
                  f"{d['rss_end_mb']:.1f} MB (growth {d['growth_after_warmup_mb']:+.1f} MB, "
                  f"{d['slope_mb_per_100k_frames']:+.2f} MB/100k frames) in "
                  f"{time.monotonic() - t0:.0f} s", flush=True)
    U.write_json(args.out, doc)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
