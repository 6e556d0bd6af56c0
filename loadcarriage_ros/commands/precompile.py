"""Compile the package's numba kernels into numba's on-disk cache, once, at set-up.

    python -m loadcarriage_ros.commands.precompile

Without it the first process that uses a kernel compiles it (core/_jit.py: lazy, cached): on
the 2-core machine ~25 s in all, so a fresh machine's first ``make run`` ran the bundled trial
at 0.3x real time instead of ~2.5x, and a first live graph missed its first ~25 s of mocap
while its stages compiled (bench_latency's first run on a new machine received none of its
1 176 frames). ``scripts/setup_env.sh`` runs this as its ``kernels`` step, so both start warm.

What is compiled is what the product runs, built the way it runs it: the zero-phase batch on
the bundled trial, the streaming pipeline of every estimator (each stage loads its kernels
when it is built: test_jit), and the live source's kernels (pose projection, frame assembly).
Prints how many of the package's kernels (found by walking core and io) hold a compiled
signature in this process (once cached, a kernel called only by other kernels is loaded inside
them and shows none); a kernel no path above reaches compiles at its first call, as before.
"""

from __future__ import annotations

import importlib
import pkgutil
import sys
import time
from pathlib import Path

BAG = Path(__file__).resolve().parents[2] / "bags" / "gait2354_walk1"


def kernels() -> dict:
    """Every compiled kernel (numba dispatcher) of the core and io, by qualified name; empty
    when numba is not active."""
    import loadcarriage_ros
    from loadcarriage_ros.core import _jit
    if not _jit.ENABLED:
        return {}
    from numba.core.registry import CPUDispatcher
    mods = [importlib.import_module(m.name) for m in pkgutil.walk_packages(
        loadcarriage_ros.__path__, "loadcarriage_ros.")
        if m.name.split(".")[1] in ("core", "io")]
    return {f"{mod.__name__}.{k}": v for mod in mods for k, v in vars(mod).items()
            if isinstance(v, CPUDispatcher)}


def compile_all(bag: Path = BAG) -> dict:
    """Run every path above once; returns {"kernels": n, "compiled": n, "seconds": s}."""
    from loadcarriage_ros.core.estimators import ESTIMATORS
    from loadcarriage_ros.core.pipeline import StreamingPipeline, load_config, run_batch
    from loadcarriage_ros.io import frame_assembly, mocap
    from loadcarriage_ros.io.bag import read_segment_bag
    from loadcarriage_ros.io.segments import resample_frames
    t0 = time.monotonic()
    frames = resample_frames(read_segment_bag(bag), 120.0)
    cfg = load_config(body_mass=72.6)
    run_batch(frames, cfg)                     # the fixed-lag batch (the graph's reference)
    run_batch(frames, cfg.with_lag(None))      # the zero-phase batch (validate, study, bench)
    for est in ESTIMATORS:
        for predict in (0, 1):
            c = load_config(body_mass=72.6, overrides={"kinematics": {"estimator": est},
                                                       "gait": {"predict_frames": predict}})
            sp = StreamingPipeline(c, frames.names, 120.0, frames.floor_y)
            for k in range(min(len(frames), 40)):
                sp.step(frames.t[k], frames.proximal[k], frames.distal[k])
    mocap.warm_kernels()
    frame_assembly._compile_grid_kernels()
    ks = kernels()
    return {"kernels": len(ks), "compiled": sum(1 for v in ks.values() if v.signatures),
            "seconds": time.monotonic() - t0}


def main(argv=None) -> int:
    from loadcarriage_ros.core import _jit
    if not _jit.ENABLED:
        print("precompile: numba not active (LOADCARRIAGE_NO_JIT or no numba): nothing to do")
        return 0
    r = compile_all()
    print(f"precompile: the product's paths run in {r['seconds']:.1f} s ({_jit.backend()}); "
          f"{r['compiled']} of {r['kernels']} kernels hold a signature in this process")
    return 0


if __name__ == "__main__":
    sys.exit(main())
