#!/usr/bin/env python3
"""CPU of the streaming kinematics' step (core.kinematics.FixedLagKinematics) per camera frame,
on the bundled trial resampled to 125 Hz, clean and with one camera frame in ``every`` dropped
(the gap path: the frames are filled when the next ones arrive), this thread's CPU
(``time.thread_time``, so other processes on the cores do not count).

    .venv/bin/python bench/profile_kinematics_gaps.py [estimator] [every] [lag]

estimator: kalman (default), butterworth, butterworth2 (end_pad_factor 2). Prints mean, p50,
p99 and max per step, and the steps above 300 us by position.
"""
from __future__ import annotations

import sys
import time

import numpy as np

import _util as U
from loadcarriage_ros.core.kinematics import FixedLagKinematics


def run(f, est, params, lag, every):
    kin = FixedLagKinematics(np.full(len(f.names), 0.45), 125.0, lag_frames=lag, names=f.names,
                             estimator=est, estimator_params=params)
    ts = []
    for k in range(len(f)):
        if every and k % every == 7:
            continue
        t0 = time.thread_time()
        kin.step(f.t[k], f.proximal[k], f.distal[k])
        ts.append(time.thread_time() - t0)
    return np.array(ts) * 1e6, kin.stats["dropped_frames"]


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    est = argv[0] if argv else "kalman"
    every = int(argv[1]) if len(argv) > 1 else 20
    lag = int(argv[2]) if len(argv) > 2 else 12
    params = {"end_pad_factor": 2} if est == "butterworth2" else None
    est = "butterworth" if est == "butterworth2" else est
    f = U.resample(U.load_bag(), 125.0)
    run(f, est, params, lag, every)                      # warm (numba's cache, first calls)
    for drop in (0, every):
        ts, dropped = run(f, est, params, lag, drop)
        print(f"{est}{' pad 2' if params else ''} lag {lag}, "
              f"{'1 in %d dropped (%d)' % (every, dropped) if drop else 'clean'}: {len(ts)} "
              f"steps, mean {ts.mean():.1f} us, p50 {np.median(ts):.1f}, p99 "
              f"{np.percentile(ts, 99):.1f}, max {ts.max():.0f}; above 300 us at "
              f"{[int(i) for i in np.where(ts > 300)[0]][:20]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
