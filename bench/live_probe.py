#!/usr/bin/env python3
"""The mocap side of the live-latency benchmark, in its own process: the mocap simulator
(ros/mocap_sim.py, one PoseStamped per segment and frame, paced in real time; the time of each
frame's first pose is recorded) and a probe that subscribes to the joint loads
and the pack wrench as any consumer of the graph would (DATA_QOS), recording when each frame's
message arrives. Both clocks are time.monotonic() (CLOCK_MONOTONIC, shared by all processes).

    python bench/live_probe.py FRAMES.npz LIVE.yaml DOMAIN OUT.json [--start-delay S]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import _util as U  # noqa: F401  (sys.path, LOCALHOST discovery)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("frames")
    ap.add_argument("live")
    ap.add_argument("domain", type=int)
    ap.add_argument("out")
    ap.add_argument("--start-delay", type=float, default=5.0)
    ap.add_argument("--tail", type=float, default=4.0, help="s to listen after the last pose")
    ap.add_argument("--driver", default="vrpn", help="simulated driver: vrpn (one PoseStamped "
                    "per body) or mocap4r2 (one RigidBodies array per camera frame)")
    ap.add_argument("--hard-end", type=float, default=60.0,
                    help="s to listen at most after the last pose")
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
    pub0 = sim.pub_array if args.driver == "mocap4r2" else sim.pubs[0]
    orig_publish = pub0.publish

    def publish_first(msg):
        first_pose.append(time.monotonic())
        orig_publish(msg)
    pub0.publish = publish_first
    probe = Node("latency_probe", namespace="/loadcarriage")   # the graph's topics are relative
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

    def on_seg(msg):
        seg_frame[msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec] = msg.frame
    probe.create_subscription(SegmentKinematics, T_SEGMENTS, on_seg, DATA_QOS)
    probe.create_subscription(JointLoads, T_JOINT_LOADS, cb("joint_loads"), DATA_QOS)
    probe.create_subscription(WrenchStamped, T_PACK_WRENCH, cb("pack_wrench"), DATA_QOS)
    ex = make_executor()
    ex.add_node(sim)
    ex.add_node(probe)
    n = len(frames)
    try:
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
    doc = {"t": frames.t.tolist(), "publish_wall": first_pose,
           "publish_wall_after_poses": [sim.publish_wall.get(k) for k in range(n)],
           "recv": {k: {str(s): w for s, w in v.items()} for k, v in recv.items()},
           "segment_frames": {str(s): k for s, k in seg_frame.items()}}
    with open(args.out, "w") as f:
        json.dump(doc, f)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
