#!/usr/bin/env python3
"""CPU per kept frame of the live source (ros/mocap_node.MocapSource) on a 1 kHz mocap4r2 stream,
decimated 1/8 (125 Hz kept): the raw subscription callback's work (frame number from the CDR,
decimation, RigidBodies read from the CDR, frame assembly, endpoints, the segments' CDR out),
called directly with serialised arrays, no DDS in the loop; then a cProfile of the same path.

    ROS_DOMAIN_ID=<id> .venv/bin/python bench/profile_live_source.py [bag] [camera frames]
"""
import os, sys, time, cProfile, pstats, tempfile
from pathlib import Path
import numpy as np, yaml
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
import rclpy
from rclpy.context import Context
from rclpy.serialization import serialize_message
from loadcarriage_ros.io.bag import read_segment_bag
from loadcarriage_ros.io.mocap import LiveConfig, config_for_bag
from loadcarriage_ros.io.mocap4r2 import rigid_bodies_type, make_body, set_bodies
from loadcarriage_ros.ros.mocap_node import MocapSource, numbered_cdr_reader
from loadcarriage_ros.ros.mocap_sim import poses_from_frames
BAG = sys.argv[1] if len(sys.argv) > 1 else str(REPO / "bags" / "gait2354_walk1")
frames = read_segment_bag(BAG)
tmp = Path(tempfile.mkdtemp()); live = tmp / "live.yaml"
live.write_text(yaml.safe_dump(config_for_bag(frames, rate_hz=1000.0, body_mass=72.6, kind="mocap4r2")))
cfg = LiveConfig.from_yaml(live)
ctx = Context(); rclpy.init(context=ctx, domain_id=int(os.environ.get("ROS_DOMAIN_ID", "0")))
node = MocapSource(cfg, decimate=8, max_backlog_s=2.0, release_frames=15, context=ctx)
Arr = rigid_bodies_type()
N = int(sys.argv[2]) if len(sys.argv) > 2 else 8000
msgs = []
for n in range(N):
    k = n % len(frames)
    pos, q = poses_from_frames(frames, k, cfg)
    m = Arr(); m.header.frame_id = cfg.frame_id
    t = 1_765_000_000_000_000_000 + n * 1_000_000 + int(np.random.default_rng(n).uniform(0, 3e5))
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(t, 1_000_000_000)
    m.frame_number = n
    rbs = []
    for i, s in enumerate(cfg.segments):
        rb = make_body(s.body); p, o = rb.pose.position, rb.pose.orientation
        p.x, p.y, p.z = map(float, pos[i]); o.x, o.y, o.z, o.w = map(float, q[i]); rbs.append(rb)
    set_bodies(m, rbs); msgs.append(serialize_message(m))
reader = numbered_cdr_reader(Arr)
def run(ms):
    for data in ms:
        fn = reader(data)
        if fn % node.decimate:
            node._decimated(None); continue
        node._on_array_cdr(data, fn // node.decimate)
run(msgs[:800])   # warm
h = (800 + N) // 2
w = msgs[800:h]
kept0 = node.notes["frames"]; t0 = time.process_time(); run(w); dt = time.process_time() - t0
kept = node.notes["frames"] - kept0
print(f"source: {kept} kept frames of {len(w)} camera frames, {dt/kept*1e6:.0f} us CPU per kept frame "
      f"({dt/len(w)*1e6:.1f} us per camera frame)")
pr = cProfile.Profile(); pr.enable(); run(msgs[h:]); pr.disable()
st = pstats.Stats(pr); st.sort_stats("tottime").print_stats(18)
node.destroy_node(); rclpy.try_shutdown(context=ctx)
