#!/usr/bin/env python3
"""Cost of the Rerun dashboard per mocap frame, and whether the Rerun node keeps up at 120 Hz.

    .venv/bin/python bench/rerun_bench.py [--recording OUT/recording] [--live]

1. Logging cost: the dashboard's logging functions (viz/rerun_dashboard.py) on the messages of a
   graph recording (all 7 topics of each frame), sent in batches of B frames as the node's logging
   thread does (B = 6 is its 50 ms flush at 120 Hz), to an .rrd file: µs per frame.
2. --live: the whole graph in one process replaying the bundled 60 Hz trial at speed 2 (120 Hz
   input), with the Rerun node; reports the node's counters (dropped visual frames, logging and
   callback cost) and the graph's wall time against real time.
Without --recording it first runs the main job (bundled trial, --loop 6) without Rerun.
"""

from __future__ import annotations

import argparse
import os
import random
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def logging_cost(recording: Path, batches=(1, 6, 12, 60, 1000)) -> dict[int, float]:
    from loadcarriage_ros.io.recording import read_recording
    from loadcarriage_ros.viz import rerun_dashboard as dash
    rec_data = read_recording(recording, topics=list(dash.TOPICS))
    n_frames = rec_data.count(dash.T_KINEMATICS)
    by_frame: dict[int, list] = {}
    for topic in dash.TOPICS:
        for m in rec_data.messages.get(topic, []):
            f = getattr(m, "frame", None)
            by_frame.setdefault(f if f is not None else -1, []).append((topic, m))
    frames = sorted(k for k in by_frame if k >= 0)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for b in batches:
            rec = dash.new_recording()
            rec.save(Path(tmp) / f"b{b}.rrd", default_blueprint=dash.blueprint(True))
            lg = dash.DashboardLogger(rec, with_pack=True)
            lg.log(dash.T_KINEMATICS, rec_data.messages[dash.T_KINEMATICS][:1])   # warm-up
            t0 = time.perf_counter()
            for i in range(0, len(frames), b):
                groups: dict[str, list] = {}
                for f in frames[i:i + b]:
                    for topic, m in by_frame[f]:
                        groups.setdefault(topic, []).append(m)
                for topic in dash.TOPICS:
                    if topic in groups:
                        lg.log(topic, groups[topic])
            dt = time.perf_counter() - t0
            rec.flush()
            rec.disconnect()
            out[b] = 1e6 * dt / len(frames)
    print(f"logging cost on {n_frames} frames (7 topics each):")
    for b, us in out.items():
        print(f"  batch {b:5d} frames: {us:8.1f} us per frame "
              f"({us / 8333.3 * 100:5.1f} % of a 120 Hz frame period)")
    return out


def live(out: Path) -> dict:
    from loadcarriage_ros.ros.graph import GraphSpec, run_in_process
    walls = {}
    for rerun in (False, True):
        spec = GraphSpec(output=str(out / str(rerun)), bag=str(REPO / "bags" / "gait2354_walk1"),
                         loop=6, pack_mass=10, rerun=rerun, speed=2.0,
                         domain_id=random.randint(150, 199))
        t0 = time.process_time()
        res = run_in_process(spec, timeout=120)
        walls[rerun] = (res["info"]["wall_s"], time.process_time() - t0)
    print(f"graph at 120 Hz input: wall {walls[False][0]:.2f} s, CPU {walls[False][1]:.2f} s "
          f"without Rerun; wall {walls[True][0]:.2f} s, CPU {walls[True][1]:.2f} s with it")
    r = res["nodes"]["rerun"]
    n = r["received"].get("/loadcarriage/kinematics", 0)
    dur = n / (2 * res["info"]["rate_hz"])
    print(f"live, 120 Hz input, {n} frames: wall {res['info']['wall_s']:.1f} s for "
          f"{dur:.1f} s of input; rerun node: dropped visual frames {r['dropped visual frames']}, "
          f"logging {r['logging us per frame']} us/frame wall, "
          f"{r['logging cpu us per frame']} us/frame CPU, in {r['logging batches']} batches, "
          f"callback {r['callback us per message']} us/message (max {r['callback max us']} us), "
          f"queue high-water {r['queue max']}")
    return r


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recording")
    ap.add_argument("--live", action="store_true")
    args = ap.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    with tempfile.TemporaryDirectory(prefix="rerun_bench_") as tmp:
        recording = Path(args.recording) if args.recording else None
        if recording is None:
            from loadcarriage_ros.ros.graph import GraphSpec, run_in_process
            spec = GraphSpec(output=str(Path(tmp) / "main"), bag=str(REPO / "bags" /
                             "gait2354_walk1"), loop=6, pack_mass=10, rerun=False,
                             domain_id=random.randint(150, 199))
            run_in_process(spec, timeout=120)
            recording = Path(tmp) / "main" / "recording"
        logging_cost(recording)
        if args.live:
            live(Path(tmp) / "live")
    return 0


if __name__ == "__main__":
    sys.exit(main())
