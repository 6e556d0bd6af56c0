#!/usr/bin/env python3
"""Where the one-process graph replay's time goes, and this tree against another revision.

    .venv/bin/python bench/graph_profile.py callbacks [--loop 10] [--domain 152]
    .venv/bin/python bench/graph_profile.py ref [--ref main] [--rounds 6] [--domain 152]

``callbacks``: one warm-up replay, then one ``--loop`` replay of the bundled trial (as
bench_graph.py's one-process run) with the executor thread's CPU time (``time.thread_time``)
summed around every subscription and timer callback (per node and topic), every
``GraphNode.send``, the core stages (KinematicsContact.put, FrameDynamics.put, pack_frame,
CycleEnergetics.put) and every ``spin_once``; printed per frame, largest first, with the
distribution of the kinematics stage's per-frame cost. The wrappers add ~1 µs a call.

``ref``: ``bench_graph.graph_run("one process")`` of REF's package (``git archive`` of
loadcarriage_ros and config into a temporary folder, first on PYTHONPATH) and of this tree's,
each in a fresh process, alternated ``--rounds`` times (a warm-up replay in each side's first
two rounds: numba caches, discovery); frames/s and the process CPU (all threads,
``time.process_time``) from the source's first /segments publish to the last /joint_loads
publish, per frame. Not part of run_all: a diagnostic for docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _util as U

HERE = Path(__file__).resolve().parent


def callbacks(loop: int, domain: int) -> int:
    from rclpy.node import Node
    import loadcarriage_ros.core.pipeline as P
    import loadcarriage_ros.ros.executor as EX
    import loadcarriage_ros.ros.pack_node as PN
    from loadcarriage_ros.ros import common
    from loadcarriage_ros.ros.graph import GraphSpec, run_in_process
    import numpy as np
    acc: dict = collections.defaultdict(float)
    cnt: collections.Counter = collections.Counter()
    kin: list = []
    tt = time.thread_time

    def timed(key, fn, keep=None):
        def wrapped(*a, **k):
            t0 = tt()
            r = fn(*a, **k)
            d = tt() - t0
            acc[key] += d
            cnt[key] += 1
            if keep is not None:
                keep.append(d)
            return r
        return wrapped

    sub, timer = Node.create_subscription, Node.create_timer
    Node.create_subscription = lambda self, t, topic, cb, *a, **kw: sub(
        self, t, topic, timed(f"{self.get_name()} <- {topic}", cb), *a, **kw)
    Node.create_timer = lambda self, period, cb, *a, **kw: timer(
        self, period, timed(f"{self.get_name()} timer {getattr(cb, '__name__', '?')}", cb),
        *a, **kw)
    send = common.GraphNode.send

    def timed_send(self, pub, msg):
        t0 = tt()
        send(self, pub, msg)
        acc[f"{self.get_name()} send"] += tt() - t0
    common.GraphNode.send = timed_send
    P.KinematicsContact.put = timed("stage KinematicsContact.put", P.KinematicsContact.put, kin)
    P.FrameDynamics.put = timed("stage FrameDynamics.put", P.FrameDynamics.put)
    P.CycleEnergetics.put = timed("stage CycleEnergetics.put", P.CycleEnergetics.put)
    PN.pack_frame = timed("stage pack_frame", PN.pack_frame)
    make = EX.make_executor

    class Timed:
        def __init__(self, ex):
            self.ex = ex

        def __getattr__(self, name):
            return getattr(self.ex, name)

        def spin_once(self, timeout_sec=None):
            t0 = tt()
            self.ex.spin_once(timeout_sec=timeout_sec)
            acc["spin_once (whole executor thread)"] += tt() - t0
    EX.make_executor = lambda: Timed(make())

    def spec(out, n):
        return GraphSpec(output=str(out), bag=str(U.BAG), loop=n, speed=0.0,
                         pack_mass=U.PACK_MASS, domain_id=domain)
    with tempfile.TemporaryDirectory(prefix="lc_graph_profile_") as tmp:
        run_in_process(spec(Path(tmp) / "warm", 1), timeout=600)
        acc.clear()
        cnt.clear()
        kin.clear()
        res = run_in_process(spec(Path(tmp) / "run", loop), timeout=600)
    n = int(res["info"]["frames"])
    print(f"{n} frames; executor thread CPU per frame, µs (calls per frame); load "
          f"{os.getloadavg()}")
    for key, v in sorted(acc.items(), key=lambda kv: -kv[1]):
        print(f"{1e6 * v / n:9.1f}  ({cnt[key] / n:5.2f})  {key}")
    per_node: dict = collections.defaultdict(float)
    for key, v in acc.items():
        if " <- " in key or " timer " in key:
            per_node[key.split(" ")[0]] += v
    spin = acc.get("spin_once (whole executor thread)", 0.0)
    sends = sum(v for k, v in acc.items() if k.endswith(" send"))
    stages = sum(v for k, v in acc.items() if k.startswith("stage "))
    print("summary, µs a frame: callbacks of each node (their sends and stages included) "
          + ", ".join(f"{k} {1e6 * v / n:.0f}" for k, v in
                      sorted(per_node.items(), key=lambda kv: -kv[1]))
          + f"; all sends {1e6 * sends / n:.0f}; all core stages {1e6 * stages / n:.0f}; the "
          f"executor outside the callbacks {1e6 * (spin - sum(per_node.values())) / n:.0f}")
    if kin:
        d = np.array(kin) * 1e6
        print(f"KinematicsContact.put per frame, µs: p50 {np.percentile(d, 50):.0f}, p90 "
              f"{np.percentile(d, 90):.0f}, p99 {np.percentile(d, 99):.0f}, max {d.max():.0f}, "
              f"mean {d.mean():.0f}")
    return 0


_CHILD = r'''
import json, os, sys, time
from pathlib import Path
sys.path.insert(0, os.getcwd())
import bench_graph as B
from loadcarriage_ros.ros import common
send, cpu = common.GraphNode.send, {}
def timed(self, pub, msg):
    send(self, pub, msg)
    name = pub.topic_name
    if name.endswith("/segments") and "first" not in cpu:
        cpu["first"] = time.process_time()
    elif name.endswith("/joint_loads"):
        cpu["last"] = time.process_time()
common.GraphNode.send = timed
if sys.argv[3] == "warm":
    B.graph_run("one process", 1, Path(sys.argv[1]), int(sys.argv[2]))
    cpu.clear()
r = B.graph_run("one process", int(sys.argv[4]), Path(sys.argv[1]), int(sys.argv[2]))
r["cpu_s"] = cpu["last"] - cpu["first"]
print("RESULT", json.dumps(r))
'''


def ref(rev: str, rounds: int, loop: int, domain: int) -> int:
    with tempfile.TemporaryDirectory(prefix="lc_graph_ref_") as tmp:
        sha = subprocess.run(["git", "-C", str(U.REPO), "rev-parse", rev], check=True,
                             capture_output=True, text=True).stdout.strip()
        arch = subprocess.run(["git", "-C", str(U.REPO), "archive", sha, "loadcarriage_ros",
                               "config"], check=True, capture_output=True).stdout
        pkg = Path(tmp) / "ref"
        pkg.mkdir()
        subprocess.run(["tar", "-x", "-C", str(pkg)], input=arch, check=True)
        sides = {f"ref {sha[:7]}": str(pkg), "this tree": str(U.REPO)}
        got: dict = {k: [] for k in sides}
        for rnd in range(rounds):
            for side in (list(sides) if rnd % 2 == 0 else list(reversed(sides))):
                env = dict(os.environ, PYTHONPATH=sides[side])
                p = subprocess.run([sys.executable, "-c", _CHILD, str(Path(tmp) / "out"),
                                    str(domain), "warm" if rnd < 2 else "no", str(loop)],
                                   cwd=HERE, env=env, capture_output=True, text=True,
                                   timeout=900)
                line = [x for x in p.stdout.splitlines() if x.startswith("RESULT ")]
                if not line:
                    print(f"{side}: failed\n{p.stderr[-3000:]}")
                    return 1
                r = json.loads(line[0][7:])
                got[side].append(r)
                print(f"{side:14s} {r['fps']:7.0f} frames/s, CPU {1e3 * r['cpu_s'] / r['frames']:.2f}"
                      f" ms a frame{'' if r['complete'] else ', INCOMPLETE'}; load "
                      f"{os.getloadavg()[0]:.1f}", flush=True)
        for side, rs in got.items():
            fps = sorted(r["fps"] for r in rs)
            cpu = sorted(1e3 * r["cpu_s"] / r["frames"] for r in rs)
            print(f"{side}: median {U.median(fps):.0f} frames/s ({', '.join(f'{x:.0f}' for x in fps)}),"
                  f" CPU {U.median(cpu):.2f} ms a frame ({cpu[0]:.2f}-{cpu[-1]:.2f})")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mode", choices=("callbacks", "ref"))
    ap.add_argument("--ref", default="main")
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--loop", type=int, default=10)
    ap.add_argument("--domain", type=int, default=U.DOMAINS["graph"] + 3)
    a = ap.parse_args(argv)
    if a.mode == "callbacks":
        return callbacks(a.loop, a.domain)
    return ref(a.ref, a.rounds, a.loop, a.domain)


if __name__ == "__main__":
    raise SystemExit(main())
