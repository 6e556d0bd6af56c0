#!/usr/bin/env python3
"""What a full garbage collection costs a live graph's process, with and without its heap frozen
(ros/heap.py), measured side by side in one process.

    .venv/bin/python bench/gc_pause.py [--repeats 5] [--out bench/_parts/gc_pause.json]

The one-process live graph of bench_latency.py (biofeedback recipe, 120 Hz, TF node) is built
as run_in_process builds it (every node, the live source warming the stages), without
spinning: then ``gc.collect()`` (a full, generation-2 pass) is timed ``--repeats`` times as the
graph would meet it mid-stream, then ``freeze_heap()`` is called as run_in_process calls it and
the same pass is timed again. A full pass stalls every callback of the process for its whole
duration, so its time is added to the latency of the outputs in flight (the 75 ms budget of
issue 18). Also reported: objects tracked, objects frozen.
"""

from __future__ import annotations

import argparse
import gc
import tempfile
import time
from pathlib import Path

import _util as U
import bench_latency as BL

RECIPE = {"kinematics": {"lag_frames": 6, "estimator": "butterworth", "end_pad_factor": 2},
          "gait": {"predict_frames": 1}}


def timed_collections(n: int) -> list[float]:
    out = []
    for _ in range(n):
        t = time.perf_counter()
        gc.collect()
        out.append((time.perf_counter() - t) * 1e3)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--domain", type=int, default=U.DOMAINS["latency"] + 3)
    ap.add_argument("--out", default=str(U.REPO / "bench" / "_parts" / "gc_pause.json"))
    args = ap.parse_args(argv)
    t_all = time.monotonic()
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from loadcarriage_ros.ros.graph import (GraphSpec, build_nodes, init_ros, pipeline_config,
                                            source_frames, _rate_of)
    from loadcarriage_ros.ros.heap import freeze_heap
    work = Path(tempfile.mkdtemp(prefix="lc_gc_pause_"))
    _lf, live, _cfg = BL.prepare(work, 1, U.REALTIME_HZ, RECIPE)
    spec = GraphSpec(output=str(work / "out"), live=str(live), pack_mass=U.PACK_MASS,
                     domain_id=args.domain, overrides=RECIPE, tf=True)
    cfg = pipeline_config(spec)
    frames, info = source_frames(spec, cfg)
    rate = _rate_of(frames, info)
    init_ros(spec, args.domain, signal_handler_options=SignalHandlerOptions.NO)
    nodes = {}
    try:
        build_nodes(spec, cfg, frames, rate, nodes)
        gc.collect()
        tracked = len(gc.get_objects())
        before = timed_collections(args.repeats)
        frozen = freeze_heap()
        after = timed_collections(args.repeats)
    finally:
        if "recorder" in nodes:
            nodes["recorder"].discard()
        for node in nodes.values():
            node.destroy_node()
        rclpy.try_shutdown()
    med_b, med_a = U.median(before), U.median(after)
    print(f"full collection in the built graph's process: {med_b:.1f} ms "
          f"(repeats {', '.join(f'{x:.1f}' for x in before)}); heap frozen ({frozen} of "
          f"{tracked} objects): {med_a:.3f} ms (repeats "
          f"{', '.join(f'{x:.3f}' for x in after)})", flush=True)
    doc = {"machine": U.machine(), "nodes": list(nodes), "tracked_objects": tracked,
           "frozen_objects": frozen, "full_collection_ms": before,
           "full_collection_frozen_ms": after,
           "median_ms": {"not frozen": med_b, "frozen": med_a}}
    return U.finish(args.out, doc, t_all)


if __name__ == "__main__":
    raise SystemExit(main())
