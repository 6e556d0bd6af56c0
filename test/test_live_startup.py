"""The live graph's start: the stages' kernels loaded before the first camera frame, and the
nodes of one process publishing their diagnostics at different moments of the period."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_warm_stages_loads_every_kernel_a_live_stream_uses(ros):
    """ros/mocap_node.warm_stages (what the live source runs at construction) leaves nothing for
    numba to load at the stream's frames: in a fresh process, after it, the stages the graph's
    nodes build at their first message (a StreamingPipeline of the same config, as the nodes'
    stages are) and a whole stream through them add no signature to any core / io kernel. The
    biofeedback configuration and the default one."""
    from loadcarriage_ros.core import _jit
    if not _jit.ENABLED:
        pytest.skip("numba not active")
    code = textwrap.dedent("""
        import importlib, pkgutil, sys
        import loadcarriage_ros
        from numba.core.registry import CPUDispatcher
        from loadcarriage_ros.core.pipeline import StreamingPipeline, load_config, loop_frames
        from loadcarriage_ros.io.bag import read_segment_bag
        from loadcarriage_ros.io.segments import resample_frames
        from loadcarriage_ros.ros.mocap_node import warm_stages
        mods = [importlib.import_module(m.name) for m in pkgutil.walk_packages(
            loadcarriage_ros.__path__, "loadcarriage_ros.") if m.name.split(".")[1] in ("core", "io")]
        kernels = {f"{m.__name__}.{k}": v for m in mods for k, v in vars(m).items()
                   if isinstance(v, CPUDispatcher)}
        kin = {"estimator": "butterworth", "lag_frames": 6, "end_pad_factor": 2} \\
            if sys.argv[1] == "bio" else {}
        cfg = load_config(body_mass=72.6, overrides={"kinematics": kin,
                                                     "gait": {"predict_frames": 1}})
        fr = resample_frames(read_segment_bag("bags/gait2354_walk1"), 120.0)
        lf = loop_frames(fr, 0, len(fr) - 1, 2)
        assert warm_stages(cfg, lf.names, 120.0, lf.floor_y) > 0
        before = {k: len(v.signatures) for k, v in kernels.items()}
        sp = StreamingPipeline(cfg, lf.names, 120.0, lf.floor_y)
        for k in range(len(lf)):
            sp.step(lf.t[k], lf.proximal[k], lf.distal[k])
        sp.flush()
        gained = {k: (before[k], len(v.signatures)) for k, v in kernels.items()
                  if len(v.signatures) != before[k]}
        print(sum(1 for v in before.values() if v), gained)
        assert not gained, gained
        """)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    env.pop("LOADCARRIAGE_NO_JIT", None)
    for which in ("bio", "default"):
        out = subprocess.run([sys.executable, "-c", code, which], env=env, cwd=REPO,
                             capture_output=True, text=True, timeout=600)
        assert out.returncode == 0, out.stderr[-3000:]
        assert int(out.stdout.split()[0]) >= 10      # kernels loaded by warm_stages alone


def test_nodes_of_one_process_publish_diagnostics_at_staggered_phases(ros):
    """Three nodes built one after the other in one process (as run_in_process builds the graph)
    publish their /diagnostics once a period each, at moments at least a tenth of the period
    apart (they used to fire in the same executor turn), and keep the period."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from loadcarriage_ros.io.topics import T_DIAGNOSTICS
    from loadcarriage_ros.ros.common import GraphNode
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(os.environ.get("ROS_DOMAIN_ID", "42")))
    try:
        period = 0.4
        nodes = [GraphNode(f"stagger{i}", diagnostics_period=period, context=ctx,
                           namespace="/staggertest") for i in range(3)]
        seen: dict[str, list[float]] = {}
        listener = rclpy.create_node("stagger_listener", context=ctx)
        listener.create_subscription(
            DiagnosticArray, T_DIAGNOSTICS,
            lambda m: [seen.setdefault(s.name, []).append(time.monotonic()) for s in m.status
                       if "stagger" in s.name], 10)
        ex = SingleThreadedExecutor(context=ctx)
        for n in (*nodes, listener):
            ex.add_node(n)
        t_end = time.monotonic() + 6 * period
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.01)
        assert len(seen) == 3, seen.keys()
        for name, ts in seen.items():
            assert 4 <= len(ts) <= 7, (name, len(ts))
            gaps = [b - a for a, b in zip(ts[2:], ts[3:])]
            assert all(0.5 * period < g < 1.5 * period for g in gaps), (name, gaps)
        phases = sorted((ts[-1] % period) for ts in seen.values())
        apart = [min(abs(a - b), period - abs(a - b)) for i, a in enumerate(phases)
                 for b in phases[i + 1:]]
        assert min(apart) > 0.1 * period, phases
    finally:
        rclpy.try_shutdown(context=ctx)
