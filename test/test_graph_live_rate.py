"""Live source at a camera rate above what the graph processes: integer decimation (counted) and a
bounded backlog (frames shed, counted, when the analysis falls behind): ros/mocap_node.py,
ros/graph.py ``live_decimation`` / ``live_release_frames``."""

from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
BAG = REPO / "bags" / "gait2354_walk1"
T = "/loadcarriage"


def test_live_decimation_factor():
    from loadcarriage_ros.core.errors import ConfigError
    from loadcarriage_ros.ros.graph import live_decimation
    assert live_decimation(1000.0, 125.0) == 8          # 125 Hz processed
    assert live_decimation(1000.0, 150.0) == 7          # 142.9 Hz <= 150
    assert live_decimation(250.0, 125.0) == 2
    assert live_decimation(240.0, 125.0) == 2
    assert live_decimation(120.0, 125.0) == 1          # every frame, as before
    assert live_decimation(60.0, 125.0) == 1
    assert live_decimation(1000.0, 0.0) == 1           # 0: never decimate
    for rate in (0.0, -5.0, float("nan")):
        with pytest.raises(ConfigError, match="stream rate"):
            live_decimation(rate, 125.0)


def test_live_release_frames_are_the_lag_plus_the_confirmation_delay():
    from loadcarriage_ros.core.gait import ContactTracker
    from loadcarriage_ros.core.pipeline import load_config
    from loadcarriage_ros.ros.graph import live_release_frames
    cfg = load_config(body_mass=72.6)
    for rate in (60.0, 125.0):
        assert live_release_frames(cfg, rate) == cfg.lag_frames + ContactTracker(
            rate, **cfg.detector_params, **cfg.contact_params).delay_frames


def test_frame_number_read_from_the_cdr_bytes_equals_rclpys(ros):
    from rclpy.serialization import serialize_message
    from loadcarriage_ros.io.mocap4r2 import make_body, markers_type, rigid_bodies_type, set_bodies
    from loadcarriage_ros.ros.mocap_node import numbered_cdr_reader
    Arr = rigid_bodies_type()
    read = numbered_cdr_reader(Arr)
    assert read is not None
    rng = np.random.default_rng(3)
    for fid in ("", "m", "map", "world", "a_longer_reference_frame"):
        for fn in (0, 1, 7, 999, 2 ** 32 + 3, int(rng.integers(0, 2 ** 62))):
            m = Arr()
            m.header.frame_id = fid
            m.header.stamp.sec, m.header.stamp.nanosec = 1_700_000_000, 123_456_789
            m.frame_number = fn
            set_bodies(m, [make_body(n) for n in ("pelvis", "trunk")])
            assert read(serialize_message(m)) == fn, (fid, fn)
    assert numbered_cdr_reader(markers_type()) is not None
    # a type without a header-then-frame_number layout is not read from its bytes
    from geometry_msgs.msg import PoseStamped
    assert numbered_cdr_reader(PoseStamped) is None


def _frame(index, t_ns):
    from loadcarriage_ros.io.frame_assembly import AssembledFrame
    return AssembledFrame(index=index, t_ns=t_ns, samples={}, complete=False,
                          stamp_spread_ns=0)


def test_live_source_sheds_frames_while_the_backlog_exceeds_max_backlog_and_counts_them(
        ros, tmp_path, monkeypatch):
    """No joint loads come back: frame 0 can be answered once its ``release_frames`` (3 here)
    successors are out; once frame 3 has been out longer than ``max_backlog_s`` the source
    publishes nothing more but counts each new frame as shed; joint loads of a frame free
    every frame up to it and publishing resumes. The release frames are never shed (frame 0
    would stay unanswerable: the deadlock a plain age limit on the oldest frame makes).
    (A clock the test moves: 8 ms a frame.)"""
    import rclpy
    from rclpy.context import Context
    from loadcarriage_ros.io.bag import read_segment_bag
    from loadcarriage_ros.io.mocap import LiveConfig, config_for_bag
    from loadcarriage_ros.ros import mocap_node
    from loadcarriage_ros.ros.mocap_node import MocapSource
    frames = read_segment_bag(BAG)
    live = tmp_path / "live.yaml"
    live.write_text(yaml.safe_dump(config_for_bag(frames, rate_hz=1000.0, body_mass=72.6,
                                                  kind="mocap4r2")))
    clock = {"t": 100.0}
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(os.environ.get("ROS_DOMAIN_ID", "71")))
    try:
        node = MocapSource(LiveConfig.from_yaml(live), decimate=8, max_backlog_s=0.035,
                           release_frames=3, max_shed_run=20, context=ctx)
        monkeypatch.setattr(mocap_node.time, "monotonic", lambda: clock["t"])
        assert node.notes["rate_hz"] == 125.0 and node.notes["decimate"] == 8
        period = 8_000_000                                # 125 Hz, ns

        def frame(k):
            clock["t"] = 100.0 + k * 0.008
            node._publish([_frame(k, 10**12 + k * period)])

        def ack(k, off=0):
            node._on_ack(bytes(bytearray(b"\x00\x01\x00\x00") + struct.pack(
                "<iI", *divmod(10**12 + k * period + off, 1_000_000_000)) + b"\x00" * 8))
        for k in range(14):
            frame(k)
        # frame 3 (published at 24 ms) releases frame 0; 35 ms later (at 59 ms, frame 8) the
        # backlog is over the limit: frames 0..7 published, 8..13 shed
        assert node.published[T + "/segments"] == 8
        assert node.notes["shed_frames"] == 6
        ack(2, -1)                             # joint loads of frame 2 (core ns rounding)
        assert len(node._in_flight) == 5                  # frames 3..7 still out
        assert node._answer[-1][1] == pytest.approx(13 * 0.008 - 2 * 0.008)
        frame(14)                 # frame 6 (releases 3) out 64 ms: still shed
        assert node.notes["shed_frames"] == 7
        ack(4)
        frame(15)                 # frames 5..7 out: fewer than release + 1, published
        assert node.published[T + "/segments"] == 9 and node.notes["shed_frames"] == 7
        st = node.diagnostic_status()
        assert st.level == st.WARN and "7 frames shed" in st.message
        # at most max_shed_run frames in a row are shed, then one goes out (a gap the
        # kinematics fills, so it keeps answering)
        node.max_shed_run = 4
        for k in range(16, 26):
            frame(k)
        # out: 5, 6, 7, 15 (frame 15, at 120 ms, releases frame 5); 16-19 published (within
        # 35 ms of 120 ms), 20-23 shed (4 in a row), 24 published, 25 shed
        assert node.notes["shed_frames"] == 7 + 5
        assert node.published[T + "/segments"] == 9 + 5
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_live_graph_decimates_a_stream_above_max_rate_and_counts_it(tmp_path, ros):
    """A 60 Hz mocap4r2 stream with ``max_rate_hz`` 30: every second camera frame is processed
    (frame numbers consecutive at 30 Hz, stamps 1/30 s apart), the others counted as
    decimated; every processed frame gets its joint loads; the summary says so."""
    from loadcarriage_ros.io.bag import read_segment_bag
    from loadcarriage_ros.ros.summary import summarize
    from test_live import _live_run          # the driver simulator + live graph of test_live
    frames = read_segment_bag(BAG)
    res, rec, _batch, _out = _live_run(tmp_path, frames, driver="mocap4r2", kind="mocap4r2",
                                       spec_kw={"max_rate_hz": 30.0, "tf": False})
    src = res["nodes"]["source"]
    assert res["info"]["decimate"] == 2 and res["info"]["rate_hz"] == 30.0
    received = src["received"][f"{T}/rigid_bodies"] if f"{T}/rigid_bodies" in src["received"] \
        else sum(src["received"].values())
    assert received > 0.8 * len(frames)
    published = src["published"][f"{T}/segments"]
    assert src["decimated_frames"] >= received // 2 - 1
    assert src["decimated_frames"] + published + src["shed_frames"] <= received
    assert abs(published - received / 2) <= 3 + src["shed_frames"]
    seg_t, seg_k = rec.times(f"{T}/segments"), rec.frames(f"{T}/segments")
    assert len(seg_t) == published
    if src["shed_frames"] == 0:
        assert np.all(np.diff(seg_k) >= 1)
        assert np.median(np.diff(seg_t)) == pytest.approx(2 / 60.0, rel=0.02)
    assert rec.count(f"{T}/joint_loads") == rec.count(f"{T}/kinematics")
    s = summarize(tmp_path / "out", res)
    assert s["live_source"]["decimate"] == 2
    assert s["live_source"]["decimated_frames"] == src["decimated_frames"]
    assert s["live_source"]["stream_rate_hz"] == 60.0


def test_rigid_bodies_read_from_the_cdr_bytes_equal_rclpys(ros):
    """What the live source reads from a RigidBodies array's bytes (names, tracking_valid,
    poses) is what rclpy deserialises, for bodies with and without markers and names of every
    length mod 4."""
    from rclpy.serialization import deserialize_message, serialize_message
    from loadcarriage_ros.io.mocap4r2 import (bodies_of, make_body, marker_type,
                                              rigid_bodies_type, set_bodies)
    from loadcarriage_ros.ros.mocap_node import rigid_bodies_cdr_reader
    Arr = rigid_bodies_type()
    read = rigid_bodies_cdr_reader(Arr)
    assert read is not None
    rng = np.random.default_rng(5)
    for trial in range(20):
        m = Arr()
        m.header.frame_id = "m" * int(rng.integers(0, 9))
        m.header.stamp.sec, m.header.stamp.nanosec = int(rng.integers(0, 2**31)), 999_999_999
        m.frame_number = int(rng.integers(0, 2**40))
        rbs = []
        for j in range(int(rng.integers(0, 14))):
            rb = make_body("b" * int(rng.integers(1, 12)) + str(j))
            rb.tracking_valid = bool(rng.integers(0, 2))
            p, q = rng.normal(size=3), rng.normal(size=4)
            rb.pose.position.x, rb.pose.position.y, rb.pose.position.z = map(float, p)
            (rb.pose.orientation.x, rb.pose.orientation.y, rb.pose.orientation.z,
             rb.pose.orientation.w) = map(float, q)
            mk = []
            for _ in range(int(rng.integers(0, 4))):
                k = marker_type()()
                k.name = "x" * int(rng.integers(0, 6))
                k.position.x, k.occluded, k.residual = float(rng.normal()), True, 0.25
                mk.append(k)
            rb.markers = mk
            rbs.append(rb)
        set_bodies(m, rbs)
        data = serialize_message(m)
        back = deserialize_message(data, Arr)
        stamp, fid, bodies = read(data)
        assert stamp == back.header.stamp.sec * 1_000_000_000 + back.header.stamp.nanosec
        assert fid == back.header.frame_id
        want = [(rb.name, rb.tracking_valid,
                 (rb.pose.position.x, rb.pose.position.y, rb.pose.position.z,
                  rb.pose.orientation.x, rb.pose.orientation.y, rb.pose.orientation.z,
                  rb.pose.orientation.w)) for rb in bodies_of(back)]
        assert bodies == want, trial


def test_a_truncated_array_is_an_error_the_source_counts(ros):
    """Bytes cut short raise one of the errors the live source's raw callback counts as
    ``unreadable_messages`` (rejected), never a wrong pose."""
    from rclpy.serialization import serialize_message
    from loadcarriage_ros.io.mocap4r2 import make_body, rigid_bodies_type, set_bodies
    from loadcarriage_ros.ros.mocap_node import rigid_bodies_cdr_reader
    Arr = rigid_bodies_type()
    read = rigid_bodies_cdr_reader(Arr)
    m = Arr()
    m.header.frame_id, m.frame_number = "map", 3
    set_bodies(m, [make_body("pelvis"), make_body("trunk")])
    data = serialize_message(m)
    assert [b[0] for b in read(data)[2]] == ["pelvis", "trunk"]
    for cut in (10, 20, len(data) // 2, len(data) - 9):
        with pytest.raises((struct.error, IndexError, UnicodeDecodeError)):
            read(data[:cut])
