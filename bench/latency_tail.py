#!/usr/bin/env python3
"""Where the live latency's tail sits in a run: the outputs with the largest compute +
transport, by their position in the order the probe received them (0 = the stream's first
output), for one one-process run of bench_latency's set-up (same simulator, probe and frame
placement: bench_latency.prepare / one_run / latencies).

    .venv/bin/python bench/latency_tail.py [--no-tf] [--callbacks] [--set SECTION.KEY=VALUE ...]

Prints p50 / p99 of compute + transport to the joint loads, the 15 worst outputs
(position, ms) and the positions of every output above 15 ms, so a start-up transient
(the first outputs of a stream) is told apart from spikes spread over the run.

``--callbacks``: also time every subscription and timer callback of the graph (wrapped where
the nodes create them, rclpy.node.Node.create_subscription / create_timer): per callback, the
calls, wall p50 / p99 / max and CPU (this thread's, ``time.thread_time``) per stream frame, and
the callbacks above 4 ms of CPU; the garbage collector's passes are listed the same way (they
run inside whichever callback allocated last, whose time includes them). CPU is what the graph's own work costs whatever else runs on
the machine; wall includes waiting for the cores (another process running).
"""

from __future__ import annotations

import argparse
import collections
import gc
import tempfile
import time
from pathlib import Path

import numpy as np

import _util as U  # noqa: F401  (sys.path, LOCALHOST discovery)
import bench_latency as BL


def time_callbacks() -> list:
    """Wrap every callback the graph's nodes create from now on; returns the list the wrappers
    append (name, start, wall s, cpu s) to."""
    import rclpy.node as RN
    rec: list = []

    def wrap(cb, name):
        def timed(*a, **k):
            t0, c0 = time.perf_counter(), time.thread_time()
            try:
                return cb(*a, **k)
            finally:
                rec.append((name, t0, time.perf_counter() - t0, time.thread_time() - c0))
        return timed

    sub, tim = RN.Node.create_subscription, RN.Node.create_timer

    def create_subscription(self, msg_type, topic, cb, *a, **k):
        return sub(self, msg_type, topic, wrap(cb, f"{self.get_name()}: {topic}"), *a, **k)

    def create_timer(self, period, cb, *a, **k):
        name = getattr(cb, "__name__", type(cb).__name__)
        return tim(self, period, wrap(cb, f"{self.get_name()}: timer {name}"), *a, **k)

    RN.Node.create_subscription, RN.Node.create_timer = create_subscription, create_timer
    start: dict = {}

    def on_gc(phase, info):              # the collector's passes, as pseudo-callbacks
        if phase == "start":
            start["t"] = (time.perf_counter(), time.thread_time())
        elif "t" in start:
            t0, c0 = start.pop("t")
            rec.append((f"(gc generation {info['generation']})", t0, time.perf_counter() - t0,
                        time.thread_time() - c0))
    gc.callbacks.append(on_gc)
    return rec


def callback_table(rec: list, frames: int) -> str:
    agg = collections.defaultdict(list)
    for name, _t0, wall, cpu in rec:
        agg[name].append((wall, cpu))
    lines = [f"{'callback':58s} {'calls':>6s} {'wall p50':>8s} {'p99':>6s} {'max':>6s} ms "
             f"{'cpu/frame':>9s} us"]
    total = 0.0
    for name, v in sorted(agg.items(), key=lambda kv: -sum(c for _, c in kv[1])):
        w = np.array([x for x, _ in v]) * 1e3
        cpu = sum(c for _, c in v)
        total += cpu
        lines.append(f"{name[:58]:58s} {len(v):6d} {np.median(w):8.2f} {np.percentile(w, 99):6.2f} "
                     f"{w.max():6.2f}    {cpu / frames * 1e6:9.0f}")
    lines.insert(1, f"(per frame: over the {frames} frames the source published)")
    lines.append(f"all callbacks: {total / frames * 1e6:.0f} us CPU per published frame")
    calls: collections.Counter = collections.Counter()
    big = []
    for n, _t, _w, c in rec:
        calls[n] += 1
        if c > 0.004:
            big.append((c, n, calls[n]))
    big.sort(reverse=True)
    t_first = min((t for n, t, _w, _c in rec if n.startswith("source: /")), default=None)
    if t_first is not None:              # the collector's passes during the stream only
        gcs = [(t - t_first, c) for n, t, _w, c in rec if n.startswith("(gc generation 2")
               and t >= t_first]
        lines.append(f"full collections during the stream: {len(gcs)}"
                     + "".join(f", at {t:.1f} s {c * 1e3:.1f} ms CPU" for t, c in gcs))
    lines.append(f"callbacks above 4 ms CPU: {len(big)} (ms, its call number): "
                 + ", ".join(f"{n} {c * 1e3:.1f} (#{i})" for c, n, i in big[:12]))
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-tf", action="store_true")
    ap.add_argument("--callbacks", action="store_true",
                    help="time every callback of the graph (CPU and wall, per callback)")
    ap.add_argument("--set", type=BL.section_key_value, action="append", default=[],
                    metavar="SECTION.KEY=VALUE")
    ap.add_argument("--cycles", type=int, default=8)
    ap.add_argument("--domain", type=int, default=77)
    args = ap.parse_args(argv)
    overrides = BL.set_overrides(args.set)
    rec = time_callbacks() if args.callbacks else None
    with tempfile.TemporaryDirectory() as td:
        work = Path(td)
        lf, live, cfg = BL.prepare(work, args.cycles, U.REALTIME_HZ, overrides)
        r = BL.one_run("one process", work, live, args.domain, "tail", 5.0,
                       overrides=overrides, tf=not args.no_tf)
        from loadcarriage_ros.core.gait import ContactTracker
        c = ContactTracker(U.REALTIME_HZ, **cfg.detector_params,
                           **cfg.contact_params).delay_frames
        lat = BL.latencies(r["probe"], U.REALTIME_HZ, cfg.lag_frames, c,
                           r["source"].get("frames"))
    ct = lat["joint_loads"]["ct_ms"]
    tot = lat["joint_loads"]["total_ms"]
    worst = np.argsort(ct)[-15:]
    print(f"compute + transport to the joint loads: {len(ct)} outputs, p50 {np.median(ct):.1f} ms, "
          f"p99 {np.percentile(ct, 99):.1f} ms (total p50 {np.median(tot):.1f}, p99 "
          f"{np.percentile(tot, 99):.1f} ms)")
    print("first 20 (ms):", [round(float(x), 1) for x in ct[:20]])
    print("15 worst (position in the stream, ms):",
          sorted((int(i), round(float(ct[i]), 1)) for i in worst))
    print("positions above 15 ms:", np.where(ct > 15)[0].tolist())
    if rec is not None:
        print(callback_table(rec, int(r["source"].get("frames") or len(lf))))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
