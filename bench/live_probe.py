#!/usr/bin/env python3
"""The mocap side of the live-latency benchmark, in its own process: the mocap simulator
(ros/mocap_sim.py, one PoseStamped per segment and frame, paced in real time; the time of each
frame's first pose is recorded) and a probe that subscribes to the joint loads
and the pack wrench as any consumer of the graph would (DATA_QOS), recording when each frame's
message arrives. Both clocks are time.monotonic() (CLOCK_MONOTONIC, shared by all processes).

    python bench/live_probe.py FRAMES.npz LIVE.yaml DOMAIN OUT.json [--start-delay S]
        [--late-every N --late-ms MS]

Placing the outputs on the simulator's frames (:func:`match_sim_frames`). The outputs carry the
live source's frame stamp, its grid time (io/frame_assembly.py step 3), and the source's frame
number is its grid index. Neither is the simulator's frame: when the simulator's timer runs
late, the frames it then hands out carry late stamps, the grid counts camera frames as skipped
and numbers every later frame ahead (each late frame is "crowded" onto the next slot), and the
offset stays. Nearest stamp is no better (the driver's per-body stamps jitter by more than half
a frame). What the source does carry through exactly is the poses: its raw segments frame holds
the endpoints it computed from the poses it assembled (io.mocap.endpoints_from_poses, the
inverse of the simulator's poses_from_frames to rounding). So the probe keeps every raw
segments frame's stamp, frame number and endpoints, and after the run matches the endpoints to
the simulator's frames: among the frames whose first pose was stamped within
:data:`MATCH_WINDOW_S` of the segments frame's stamp (the looped trial repeats its cycle, so the
window is shorter than a cycle), the one whose endpoints equal the frame's to
:data:`MATCH_TOL_M` (every seen coordinate) is its simulator frame; a frame matching none (a
frame the assembler mixed from two camera frames) or more than one is left unmatched and
counted. An output then maps stamp -> grid index -> simulator frame, and the frame that released
it is the simulator frame of the first grid index at or after its own + the release lag
(bench_latency.latencies).

``--late-every N --late-ms MS`` makes the simulator's timer late on purpose: every N-th tick of
its timer sleeps MS before it polls (the frames due by then go out together, stamped late), as
a loaded machine does; for the test of the mapping (test/test_live_latency.py).
"""

from __future__ import annotations

import argparse
import json
import struct
import time

import numpy as np

import _util as U  # noqa: F401  (sys.path, LOCALHOST discovery)

#: simulator frames considered for a segments frame: first pose stamped within this of its
#: stamp (s); shorter than the looped cycle (~1.1 s), longer than any grid offset seen
MATCH_WINDOW_S = 0.4
#: endpoints equal to this (m): the pose round trip is exact to ~1e-15 m, consecutive frames at
#: 1 kHz differ by > 1e-5 m
MATCH_TOL_M = 1e-7


def match_sim_frames(seg: dict, proximal: np.ndarray, distal: np.ndarray,
                     pub_stamp_ns) -> dict:
    """Simulator frame of each raw segments frame, by its endpoints (module docstring).

    ``seg``: stamp key (int ns) -> (grid index, proximal (S, 2), distal (S, 2)) as the source
    published it (NaN: unseen); ``proximal``/``distal``: the simulator's frames (N, S, 2);
    ``pub_stamp_ns``: the stamp of each simulator frame's first pose (N,), on the same clock as
    the segments' stamps. Returns stamp key -> (grid index, simulator frame or -1) and the
    counts of unmatched / ambiguous frames."""
    ps = np.asarray(pub_stamp_ns, dtype=np.int64)
    both = np.concatenate([proximal.reshape(len(proximal), -1),
                           distal.reshape(len(distal), -1)], axis=1)
    win = int(MATCH_WINDOW_S * 1e9)
    out, unmatched, ambiguous = {}, 0, 0
    for key, (g, p, d) in seg.items():
        x = np.concatenate([np.asarray(p, float).ravel(), np.asarray(d, float).ravel()])
        seen = np.isfinite(x)
        lo, hi = np.searchsorted(ps, int(key) - win), np.searchsorted(ps, int(key) + win)
        hit = []
        if seen.any():
            dev = np.abs(both[lo:hi][:, seen] - x[seen]).max(axis=1)
            hit = (lo + np.flatnonzero(dev <= MATCH_TOL_M)).tolist()
        if len(hit) == 1:
            out[int(key)] = (int(g), int(hit[0]))
            continue
        out[int(key)] = (int(g), -1)
        if hit:
            ambiguous += 1
        else:
            unmatched += 1
    return {"frames": out, "unmatched": unmatched, "ambiguous": ambiguous}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("frames")
    ap.add_argument("live")
    ap.add_argument("domain", type=int)
    ap.add_argument("out")
    ap.add_argument("--start-delay", type=float, default=5.0,
                    help="s after launch before the first frame, at least (see --wait-ready)")
    ap.add_argument("--wait-ready", default="",
                    help="comma-separated graph roles: the first frame waits until each has "
                         "announced ready on the control topic and every pose topic has a "
                         "matched subscription, then --settle s (at most --ready-timeout s)")
    ap.add_argument("--settle", type=float, default=1.0)
    ap.add_argument("--ready-timeout", type=float, default=90.0)
    ap.add_argument("--tail", type=float, default=4.0, help="s to listen after the last pose")
    ap.add_argument("--driver", default="vrpn", help="simulated driver: vrpn (one PoseStamped "
                    "per body) or mocap4r2 (one RigidBodies array per camera frame)")
    ap.add_argument("--hard-end", type=float, default=60.0,
                    help="s to listen at most after the last pose")
    ap.add_argument("--late-every", type=int, default=0,
                    help="make every N-th tick of the simulator's timer late (0: never)")
    ap.add_argument("--late-ms", type=float, default=0.0, help="how late, ms")
    ap.add_argument("--trace", action="store_true",
                    help="record the simulator's ticks and this process's gc passes")
    args = ap.parse_args()
    import rclpy
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions
    from geometry_msgs.msg import WrenchStamped
    from loadcarriage_ros.core.types import SegmentFrames
    from loadcarriage_ros.io.mocap import LiveConfig
    from loadcarriage_ros.msg import JointLoads
    from loadcarriage_ros.ros.common import DATA_QOS, T_JOINT_LOADS, T_PACK_WRENCH
    from loadcarriage_ros.ros.executor import make_executor
    from loadcarriage_ros.ros.mocap_sim import MocapSimulator

    z = np.load(args.frames)
    frames = SegmentFrames(t=z["t"], names=tuple(z["names"]), proximal=z["proximal"],
                           distal=z["distal"], floor_y=float(z["floor_y"]))
    cfg = LiveConfig.from_yaml(args.live)
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO, domain_id=args.domain)
    # vrpn_mocap as a lab should configure it for this camera: update_freq at least twice the
    # camera rate (its 100 Hz default delivers a 120 Hz camera's frames in pairs, which no
    # receiver can place on the camera's grid by their stamps)
    sim = MocapSimulator(frames, cfg, driver=args.driver, speed=1.0,
                         start_delay=args.start_delay, update_freq=max(100.0, 2.0 * cfg.rate_hz))
    # the simulator stamps a frame after handing its 13 poses to DDS; the latency is measured
    # from the first pose of the frame instead (the publisher of the first segment, wrapped;
    # with an array driver the frame's one message)
    first_pose: list[float] = []
    first_stamp: list[int] = []          # the header stamp the simulator put in that pose
    pub0 = sim.pub_array if args.driver == "mocap4r2" else sim.pubs[0]
    orig_publish = pub0.publish

    def publish_first(msg):
        first_pose.append(time.monotonic())
        if isinstance(msg, bytes):      # the simulators publish CDR bytes (Pose/ArrayWriter)
            sec, nsec = struct.unpack_from("<iI", msg, 4)
        else:
            sec, nsec = msg.header.stamp.sec, msg.header.stamp.nanosec
        first_stamp.append(sec * 1_000_000_000 + nsec)
        orig_publish(msg)
    pub0.publish = publish_first
    # trace: every pose's publish time (frame of the simulator's current tick) and the
    # garbage collector's passes in this process
    import gc
    trace = {"tick": [], "gc": [], "last_pose": {}}
    if args.trace:
        gc_t0 = {}

        def on_gc(phase, info):
            if phase == "start":
                gc_t0["t"] = time.monotonic()
            else:
                trace["gc"].append((gc_t0.get("t", 0.0), time.monotonic() - gc_t0.get("t", 0.0),
                                    info["generation"]))
        gc.callbacks.append(on_gc)
        orig_tick = sim._tick

        def traced_tick():
            t0 = time.monotonic()
            before = sim.frames_sent
            orig_tick()
            if sim.frames_sent != before:
                trace["tick"].append((t0, time.monotonic(), before, sim.frames_sent))
        for tm in sim.timers:
            tm.callback = traced_tick
    late = {"ticks": 0, "late": 0}
    if args.late_every > 0 and args.late_ms > 0:
        # the simulator's timer made late on purpose: every N-th tick sleeps before it polls
        def late_tick(cb):
            def f():
                late["ticks"] += 1
                if sim._t0 is not None and late["ticks"] % args.late_every == 0:
                    late["late"] += 1
                    time.sleep(args.late_ms * 1e-3)
                return cb()
            return f
        for tm in sim.timers:
            tm.callback = late_tick(tm.callback)
    probe = Node("latency_probe", namespace="/loadcarriage")   # the graph's topics are relative
    # the graph's readiness (a node announces ``ready`` on the control topic once its outputs
    # have their subscriptions, after it is built: ros/common.py expect_subscribers): the stream
    # starts when the whole graph is up, so what is measured is the running graph, not its start
    # (node processes that import and load their kernels side by side on 2 cores take longer
    # than any fixed delay that suits one process)
    want_ready = {r for r in args.wait_ready.split(",") if r}
    ready: dict[str, float] = {}
    start_info = {"waited_for": sorted(want_ready), "ready_s": None, "timed_out": False}
    if want_ready:
        from std_msgs.msg import String
        from loadcarriage_ros.ros.common import CONTROL_QOS, CONTROL_TOPIC

        def on_control(msg):
            try:
                doc = json.loads(msg.data)
            except ValueError:
                return
            if doc.get("event") == "ready":
                ready.setdefault(str(doc.get("node")), time.monotonic())
        probe.create_subscription(String, CONTROL_TOPIC, on_control, CONTROL_QOS)
        earliest = sim._start
        sim._start = float("inf")            # held until the graph is ready (below)
        t_launch = time.monotonic()
    recv = {"joint_loads": {}, "pack_wrench": {}}

    def cb(kind):
        def f(msg):
            now = time.monotonic()
            key = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            recv[kind].setdefault(key, now)
        return f
    # the live source stamps a frame with its grid time on the driver's clock: the probe learns
    # stamp -> camera frame (the segments' frame number) to place the outputs on frames
    from loadcarriage_ros.msg import SegmentKinematics
    from loadcarriage_ros.ros.common import T_SEGMENTS
    seg_frame: dict[int, int] = {}
    seg_xy: dict[int, tuple] = {}       # stamp -> (grid index, proximal, distal) as published
    cfg_names = [sg.name for sg in cfg.segments]

    def on_seg(msg):
        if msg.filtered:
            return
        key = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        seg_frame[key] = msg.frame
        # in the live config's segment order (unseen, and segments it does not have: NaN)
        order = [list(msg.names).index(nm) if nm in msg.names else -1 for nm in cfg_names]
        p = np.column_stack([msg.proximal_x, msg.proximal_y])
        d = np.column_stack([msg.distal_x, msg.distal_y])
        pad = np.full((1, 2), np.nan)
        p, d = np.vstack([p, pad])[order], np.vstack([d, pad])[order]
        seg_xy[key] = (msg.frame, p, d)
    probe.create_subscription(SegmentKinematics, T_SEGMENTS, on_seg, DATA_QOS)
    probe.create_subscription(JointLoads, T_JOINT_LOADS, cb("joint_loads"), DATA_QOS)
    probe.create_subscription(WrenchStamped, T_PACK_WRENCH, cb("pack_wrench"), DATA_QOS)
    ex = make_executor()
    ex.add_node(sim)
    ex.add_node(probe)
    # the driver being simulated is C++, with no collector to pause it: this process's heap is
    # kept out of the collector's full passes (~80 ms each here), as the graph's is
    from loadcarriage_ros.ros.heap import freeze_heap
    freeze_heap()
    n = len(frames)
    pubs = [sim.pub_array] if args.driver == "mocap4r2" else list(sim.pubs)
    try:
        while want_ready and sim._start == float("inf"):
            ex.spin_once(timeout_sec=0.01)
            now = time.monotonic()
            up = want_ready <= set(ready) and all(p.get_subscription_count() > 0 for p in pubs)
            overdue = now - t_launch > args.ready_timeout
            if up or overdue:
                start_info.update(ready_s=now - t_launch, timed_out=not up,
                                  not_ready=sorted(want_ready - set(ready)))
                sim._start = max(earliest, now + args.settle)
        while not sim.done:
            ex.spin_once(timeout_sec=0.001)
        # listen until every frame's joint loads arrived, or nothing new for --tail s (60 s max)
        hard_end = time.monotonic() + args.hard_end
        last, quiet_since = -1, time.monotonic()
        while len(recv["joint_loads"]) < n and time.monotonic() < hard_end:
            ex.spin_once(timeout_sec=0.01)
            got = len(recv["joint_loads"]) + len(recv["pack_wrench"])
            if got != last:
                last, quiet_since = got, time.monotonic()
            elif time.monotonic() - quiet_since > args.tail:
                break
    finally:
        ex.remove_node(sim)
        ex.remove_node(probe)
        sim.destroy_node()
        probe.destroy_node()
        rclpy.try_shutdown()
    if len(first_pose) != n:
        raise SystemExit(f"live_probe: {len(first_pose)} first poses for {n} frames")
    # the endpoints the source computes from each simulator frame's poses (its round trip)
    from loadcarriage_ros.io.mocap import endpoints_from_poses, poses_from_frames
    ends = [endpoints_from_poses(cfg, *poses_from_frames(frames, k, cfg)) for k in range(n)]
    m = match_sim_frames(seg_xy, np.stack([p for p, _ in ends]), np.stack([d for _, d in ends]),
                         first_stamp)
    doc = {"t": frames.t.tolist(), "publish_wall": first_pose, "publish_stamp_ns": first_stamp,
           "publish_wall_after_poses": [sim.publish_wall.get(k) for k in range(n)],
           "recv": {k: {str(s): w for s, w in v.items()} for k, v in recv.items()},
           "segment_frames": {str(s): k for s, k in seg_frame.items()},
           "segment_sim_frames": {str(s): v for s, v in m["frames"].items()},
           "segment_unmatched": m["unmatched"], "segment_ambiguous": m["ambiguous"],
           "late_ticks": late["late"], "trace": trace, "start": start_info}
    with open(args.out, "w") as f:
        json.dump(doc, f)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
