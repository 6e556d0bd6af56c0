#!/usr/bin/env python3
"""Pack dynamics and jump screening, before and after, side by side in one run (issue 17).

    .venv/bin/python bench/bench_pack_screen.py [--before TREE] [--repeats 2] [--out FILE]

Runs the same measurements in alternating subprocesses on (a) this tree with its kernels
compiled (core/_jit.py: numba), (b) this tree as plain Python (``LOADCARRIAGE_NO_JIT=1``) and,
with ``--before TREE``, (c) another checkout's package (e.g. ``git archive main | tar -x -C
/tmp/before``), so the before / after ratios come from the same minutes of the same machine.
Per variant and repeat:

* batch: ``simulate_pack`` as ``run_batch`` calls it (the steady first cycle, then
  ``through=True`` over every frame) and ``screen_frames``, on the bundled trial's first gait
  cycle looped to --frames frames (--frames-python for the plain-Python variant, whose
  per-frame cost is what is compared); ``run_batch`` frames/s, zero-phase and fixed-lag;
* streaming: ``pack_frame`` (trunk row -> ``PackIntegrator.step`` -> strap forces) and
  ``FrameScreen.step`` per frame at 120 Hz over --stream-frames frames, median and p99 µs;
  and the whole ``StreamingPipeline``'s per-stage medians (``bench_core.streaming_stages``).

CPU time (``time.process_time``) is reported beside wall time for the batch parts: on a shared
machine it is the less load-dependent of the two.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _timed(fn) -> tuple[float, float]:
    t0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - t0, time.process_time() - c0


def measure(frames_n: int, stream_n: int) -> dict:
    """One variant's figures (runs in the subprocess, package from sys.path)."""
    import numpy as np

    import _util as U
    import bench_core as BC
    from loadcarriage_ros.core import pipeline as PL
    from loadcarriage_ros.core.pack import PackIntegrator, pack_frame, simulate_pack
    from loadcarriage_ros.core.screening import FrameScreen, screen_frames
    try:
        from loadcarriage_ros.core._jit import backend
        be = backend()
    except ImportError:
        be = "python (no core/_jit.py)"
    frames, cfg = U.load_bag(), U.config()
    lf = U.looped(frames, cfg, frames_n)
    inp = PL.prepare_batch(lf, cfg)
    cycle = PL.first_cycle_rows(inp.states.t, inp.bounds)
    out: dict = {"backend": be, "package": str(Path(PL.__file__).resolve().parents[2]),
                 "frames": len(lf)}

    def pack():
        simulate_pack(inp.trunk, cfg.pack, substeps=cfg.substeps, cycle=cycle,
                      start=cfg.pack_start, through=True)
    small = U.looped(frames, cfg, 2000)          # warm-up (compilation / cache load)
    screen_frames(small)
    PL.run_batch(small, cfg.with_lag(None))
    for key, fn in (("simulate_pack", pack), ("screen_frames", lambda: screen_frames(lf))):
        wall, cpu = _timed(fn)
        out[f"{key}_s"], out[f"{key}_cpu_s"] = wall, cpu
        out[f"{key}_us_per_frame"] = cpu / len(lf) * 1e6
    for key, lag in (("zero_phase", None), ("fixed_lag", cfg.lag_frames)):
        wall, cpu = _timed(lambda: PL.run_batch(lf, cfg.with_lag(lag)))
        out[f"run_batch_{key}_fps"] = len(lf) / wall
        out[f"run_batch_{key}_cpu_fps"] = len(lf) / cpu
    # streaming, one stage at a time on the same per-frame inputs the pipeline gives them
    f120 = U.looped(U.resample(frames, U.REALTIME_HZ), cfg, stream_n)
    tr = PL.run_batch(f120, cfg.with_lag(None))
    rows = [tr.states.take(slice(k, k + 1)) for k in range(len(tr.states))]
    it = PackIntegrator(cfg.pack, cfg.substeps, cfg.pack_start)
    dt = np.empty(len(rows))
    for k, r in enumerate(rows):
        t0 = time.perf_counter()
        pack_frame(it, r)
        dt[k] = time.perf_counter() - t0
    scr = FrameScreen(len(f120.names))
    ds = np.empty(len(f120))
    for k in range(len(f120)):
        t0 = time.perf_counter()
        scr.step(f120.t[k], f120.proximal[k], f120.distal[k])
        ds[k] = time.perf_counter() - t0
    w = slice(20, None)
    out.update(pack_frame_us_p50=float(np.median(dt[w])) * 1e6,
               pack_frame_us_p99=float(np.percentile(dt[w], 99)) * 1e6,
               screen_step_us_p50=float(np.median(ds[w])) * 1e6,
               screen_step_us_p99=float(np.percentile(ds[w], 99)) * 1e6)
    st = BC.streaming_stages(frames, cfg, stream_n, U.REALTIME_HZ)
    out["pipeline_stages_us_p50"] = st["stages_us_p50"]
    out["pipeline_total_us_p50"] = st["total_us_p50"]
    return out


def _child(args) -> int:
    sys.path.insert(0, str(HERE))
    import _util  # noqa: F401  (puts its own repository on sys.path ...)
    if args.tree:                                # ... unless another tree is measured
        sys.path.insert(0, str(Path(args.tree).resolve()))
    print(json.dumps(measure(args.frames, args.stream_frames)))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--before", help="another checkout whose package is measured too")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--frames-python", type=int, default=10_000)
    ap.add_argument("--stream-frames", type=int, default=3_000)
    ap.add_argument("--no-python", action="store_true", help="skip the plain-Python variant")
    ap.add_argument("--out", default=str(HERE / "_parts" / "pack_screen.json"))
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--tree", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        return _child(args)
    variants = [("compiled", None, {}, args.frames)]
    if not args.no_python:
        variants.append(("python", None, {"LOADCARRIAGE_NO_JIT": "1"}, args.frames_python))
    if args.before:
        variants.append(("before", args.before, {}, args.frames))
    doc: dict = {"started": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
                 "load_start": os.getloadavg(), "runs": []}
    for rep in range(args.repeats):
        for name, tree, env, n in variants:
            cmd = [sys.executable, str(Path(__file__).resolve()), "--child", "--frames", str(n),
                   "--stream-frames", str(args.stream_frames)] + (["--tree", tree] if tree else [])
            res = subprocess.run(cmd, env=dict(os.environ, **env), capture_output=True, text=True,
                                 check=True)
            r = json.loads(res.stdout.strip().splitlines()[-1])
            r.update(variant=name, repeat=rep)
            doc["runs"].append(r)
            print(f"{name:9s} rep {rep}: pack {r['simulate_pack_us_per_frame']:.2f} us/frame, "
                  f"screen {r['screen_frames_us_per_frame']:.2f} us/frame (CPU); run_batch "
                  f"{r['run_batch_zero_phase_fps']:.0f} / {r['run_batch_fixed_lag_fps']:.0f} "
                  f"frames/s; pack_frame p50 {r['pack_frame_us_p50']:.1f} us, screen step p50 "
                  f"{r['screen_step_us_p50']:.1f} us; pipeline stages "
                  + ", ".join(f"{k} {v:.0f}" for k, v in r["pipeline_stages_us_p50"].items()),
                  flush=True)
    doc["load_end"] = os.getloadavg()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(doc, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
