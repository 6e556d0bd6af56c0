"""Shared helpers of the benchmark scripts (not part of the package).

Every script runs with the repository on ``sys.path``, DDS kept on this machine
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) and a ROS domain from the benchmark range 201-230, so
it cannot cross-talk with the test suite or other engineers' graphs on the same host.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))
if os.environ.get("LOADCARRIAGE_BENCH_PKG"):
    # another tree's package (bench/compare_ref.py: the reference side of a side-by-side run)
    sys.path.insert(0, os.environ["LOADCARRIAGE_BENCH_PKG"])
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

BAG = REPO / "bags" / "gait2354_walk1"
BODY_MASS = 72.6          #: kg, the bundled trial's subject (bag metadata)
PACK_MASS = 10.0          #: kg, the pack carried in every graph benchmark
REALTIME_HZ = 120.0       #: the mocap rate the real-time targets are stated for
DOMAINS = {"graph": 201, "latency": 205, "memory": 209, "core": 213}   # + offsets below 4


def rss_mb(pid: int | str = "self") -> float:
    """Resident set size of a process (MB = 2**20 bytes) from /proc (Linux)."""
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError(f"no VmRSS for pid {pid}")


def pct(values, q) -> float:
    """Percentile q (0-100) of a sequence (linear interpolation), NaN when empty."""
    import numpy as np
    v = np.asarray(list(values), float)
    return float(np.percentile(v, q)) if v.size else math.nan


def median(values) -> float:
    import numpy as np
    v = [x for x in values if x is not None and math.isfinite(x)]
    return float(np.median(v)) if v else math.nan


def load_bag():
    from loadcarriage_ros.io.bag import read_segment_bag
    return read_segment_bag(BAG)


def config(lag_frames="default", **overrides):
    """The project's pipeline config (config/pipeline.yaml) for the bundled subject."""
    from loadcarriage_ros.core.pipeline import load_config
    cfg = load_config(body_mass=BODY_MASS, overrides=overrides or None)
    return cfg if lag_frames == "default" else cfg.with_lag(lag_frames)


def cycle_rows(frames, cfg):
    """(i0, i1) rows of the first complete right gait cycle (as the graph's --loop uses)."""
    from loadcarriage_ros.core.pipeline import loop_cycle_rows
    rows = loop_cycle_rows(frames, cfg)
    if rows is None:
        raise RuntimeError("no complete gait cycle in the bundled bag")
    return rows


def looped(frames, cfg, n_frames: int):
    """The first gait cycle looped to at least ``n_frames`` frames (core.pipeline.loop_frames)."""
    from loadcarriage_ros.core.pipeline import loop_frames
    i0, i1 = cycle_rows(frames, cfg)
    return loop_frames(frames, i0, i1, max(1, math.ceil(n_frames / (i1 - i0))))


def resample(frames, rate_hz: float):
    """The same motion sampled at ``rate_hz`` (io.segments.resample_frames: a cubic spline
    through every endpoint coordinate). Used to make 120 Hz input from the 60 Hz bag without
    changing the walking speed (a time stretch would double the cadence and quadruple the
    accelerations)."""
    from loadcarriage_ros.io.segments import resample_frames
    return resample_frames(frames, rate_hz)


def write_json(path, doc) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=1, default=_default))


def finish(path, doc: dict, t_start: float) -> int:
    """A bench script's end: its elapsed time into ``doc``, ``doc`` written to ``path`` (JSON),
    one line said; returns the exit code 0."""
    doc["elapsed_s"] = time.monotonic() - t_start
    write_json(path, doc)
    print(f"wrote {path} ({doc['elapsed_s']:.0f} s)")
    return 0


def _default(o):
    import numpy as np
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def machine() -> dict:
    """What the numbers were measured on (load average: the machine is shared)."""
    import platform
    info = {"cpus": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform(), "time_utc": time.strftime("%Y-%m-%d %H:%M:%S",
                                                                        time.gmtime())}
    try:
        import subprocess
        info["git_head"] = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short",
                                           "HEAD"], capture_output=True, text=True,
                                          timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain",
                                "loadcarriage_ros"], capture_output=True, text=True,
                               timeout=10).stdout.split("\n")
        info["uncommitted_package_files"] = [ln[3:] for ln in dirty if ln.strip()]
    except (OSError, subprocess.SubprocessError):
        pass
    try:
        info["loadavg"] = [round(x, 2) for x in os.getloadavg()]
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    info["cpu"] = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return info


def profile_top(fn, n: int = 12) -> dict:
    """cProfile of ``fn()``: the ``n`` functions with the most own time (``own``), and the ``n``
    functions of the project (loadcarriage_ros) with the most cumulative time (``project``)."""
    import cProfile
    import pstats
    prof = cProfile.Profile()
    prof.enable()
    fn()
    prof.disable()
    st = pstats.Stats(prof)
    total = st.total_tt
    rows = []
    for (file, line, name), (_cc, nc, tt, ct, _callers) in st.stats.items():
        rows.append({"function": f"{_short(file)}:{line}({name})", "calls": nc,
                     "tottime_s": round(tt, 4), "cumtime_s": round(ct, 4),
                     "tottime_share": round(tt / total, 4) if total else math.nan,
                     "cumtime_share": round(ct / total, 4) if total else math.nan})
    own = sorted(rows, key=lambda r: r["tottime_s"], reverse=True)[:n]
    project = sorted((r for r in rows if r["function"].startswith("loadcarriage_ros/")),
                     key=lambda r: r["cumtime_s"], reverse=True)[:n]
    return {"total_s": total, "own": own, "project": project}


def _short(file: str) -> str:
    for marker in ("site-packages/", f"{REPO}/", "/work/main/"):   # REPO: this checkout
        if marker in file:
            return file.split(marker, 1)[1]
    return file
