#!/usr/bin/env python3
"""Times the graph's publishing without changing it: wraps ``GraphNode.send`` (every data
publish of every graph node goes through it) to keep, per node and topic, the monotonic time of
the first and the last publish and the count.

In the benchmark process: ``install(record)``. For a node process of ``run_processes``, used as
the node's command prefix (GraphSpec.node_prefix):

    python bench/timing_shim.py PYTHON -m loadcarriage_ros.ros.node_main NAME SPEC.json

runs the node module unchanged and writes the record to $LC_BENCH_TIMING_DIR/NAME.json at exit.
time.monotonic() is CLOCK_MONOTONIC, one clock for all processes of this machine.
"""

from __future__ import annotations

import atexit
import json
import os
import runpy
import sys
import time


def install(record: dict) -> None:
    from loadcarriage_ros.ros import common
    orig = common.GraphNode.send
    if getattr(orig, "_bench_timed", False):
        orig = orig._bench_orig

    def send(self, pub, msg):
        orig(self, pub, msg)
        now = time.monotonic()
        per = record.setdefault(self.get_name(), {})
        e = per.get(pub.topic_name)
        if e is None:
            per[pub.topic_name] = [now, now, 1]
        else:
            e[1] = now
            e[2] += 1
    send._bench_timed = True
    send._bench_orig = orig
    common.GraphNode.send = send


def main() -> None:
    args = sys.argv[1:]
    if len(args) < 3 or args[1] != "-m":
        print(__doc__, file=sys.stderr)
        raise SystemExit(2)
    module, rest = args[2], args[3:]
    record: dict = {}
    out_dir = os.environ.get("LC_BENCH_TIMING_DIR")
    name = rest[0] if rest else "node"

    def dump():
        if out_dir:
            with open(os.path.join(out_dir, f"{name}.json"), "w") as f:
                json.dump(record, f)
    atexit.register(dump)
    install(record)
    sys.argv = [module] + rest
    runpy.run_module(module, run_name="__main__", alter_sys=True)


if __name__ == "__main__":
    main()
