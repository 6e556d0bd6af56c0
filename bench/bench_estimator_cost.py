#!/usr/bin/env python3
"""Cost of the default estimator against the Butterworth, side by side (ratios; absolute times
move with the machine's load).

    .venv/bin/python bench/bench_estimator_cost.py [--repeats 3] [--estimators kalman,butterworth]

Two measurements, each estimator alternated with the others ``--repeats`` times, the median
kept: (1) the streaming kinematics (``FixedLagKinematics.step``) per frame at 120 Hz on the
bundled trial resampled and its first gait cycle looped 8 times, at 12 and 24 frames of lag;
(2) the batch pipeline with a lag (``run_batch``, the bag's 60 Hz, its cycle looped 40 times,
12 frames): ``segment_states(lag=L)`` has a linear-map fast path for the Butterworth and steps
any other estimator frame by frame. Quoted in docs/benchmarks.md ("The default estimator,
leave one trial out").
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

import _util as U


def alternated(fns: dict, repeats: int) -> dict:
    """Median seconds of each callable, run alternately (order reversed every other repeat)."""
    out = {k: [] for k in fns}
    keys = list(fns)
    for rep in range(repeats):
        for k in (keys if rep % 2 == 0 else keys[::-1]):
            t = time.perf_counter()
            fns[k]()
            out[k].append(time.perf_counter() - t)
    return {k: float(np.median(v)) for k, v in out.items()}


def main(argv=None) -> int:
    from loadcarriage_ros.core.kinematics import FixedLagKinematics
    from loadcarriage_ros.core.pipeline import loop_frames, run_batch
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--estimators", default="kalman,butterworth")
    a = ap.parse_args(argv)
    ests = [e.strip() for e in a.estimators.split(",") if e.strip()]
    cfg = U.config()
    bag = U.load_bag()
    f120 = U.resample(bag, 120.0)
    i0, i1 = U.cycle_rows(f120, cfg)
    lf = loop_frames(f120, i0, i1, 8)
    fc = cfg.body.com_fractions(lf.names)
    print(f"load average {U.machine().get('loadavg')}")
    for lag in (12, 24):
        def stream(est, lag=lag):
            def run():
                k = FixedLagKinematics(fc, 120.0, lag_frames=lag, names=lf.names,
                                       floor_y=lf.floor_y, estimator=est)
                for i in range(len(lf)):
                    k.step(lf.t[i], lf.proximal[i], lf.distal[i])
            return run
        med = alternated({e: stream(e) for e in ests}, a.repeats)
        base = med[ests[-1]]
        print(f"streaming kinematics, 120 Hz, lag {lag}: " + ", ".join(
            f"{e} {1e6 * med[e] / len(lf):.0f} us/frame ({med[e] / base:.2f}x)" for e in ests))
    i0, i1 = U.cycle_rows(bag, cfg)
    bf = loop_frames(bag, i0, i1, 40)
    med = alternated({e: (lambda e=e: run_batch(bf, replace(cfg, estimator=e).with_lag(12)))
                      for e in ests}, a.repeats)
    base = med[ests[-1]]
    print(f"run_batch, 60 Hz, lag 12, {len(bf)} frames: " + ", ".join(
        f"{e} {len(bf) / med[e]:.0f} frames/s ({med[e] / base:.2f}x the time)" for e in ests))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
