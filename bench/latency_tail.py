#!/usr/bin/env python3
"""Where the live latency's tail sits in a run: the outputs with the largest compute +
transport, by their position in the order the probe received them (0 = the stream's first
output), for one one-process run of bench_latency's set-up (same simulator, probe and frame
placement: bench_latency.prepare / one_run / latencies).

    .venv/bin/python bench/latency_tail.py [--no-tf] [--set SECTION.KEY=VALUE ...]

Prints p50 / p99 of compute + transport to the joint loads, the 15 worst outputs
(position, ms) and the positions of every output above 15 ms, so a start-up transient
(the first outputs of a stream) is told apart from spikes spread over the run.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

import _util as U  # noqa: F401  (sys.path, LOCALHOST discovery)
import bench_latency as BL


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-tf", action="store_true")
    ap.add_argument("--set", type=BL.section_key_value, action="append", default=[],
                    metavar="SECTION.KEY=VALUE")
    ap.add_argument("--cycles", type=int, default=8)
    ap.add_argument("--domain", type=int, default=77)
    args = ap.parse_args(argv)
    overrides = BL.set_overrides(args.set)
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
    worst = np.argsort(ct)[-15:]
    print(f"compute + transport to the joint loads: {len(ct)} outputs, p50 {np.median(ct):.1f} ms, "
          f"p99 {np.percentile(ct, 99):.1f} ms")
    print("15 worst (position in the stream, ms):",
          sorted((int(i), round(float(ct[i]), 1)) for i in worst))
    print("positions above 15 ms:", np.where(ct > 15)[0].tolist())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
