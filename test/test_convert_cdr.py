"""SegmentKinematics written and read as CDR bytes (ros/convert.py kinematics_cdr,
kinematics_from_cdr): what rclpy reads from our bytes is the message states_to_msg /
frame_to_msg builds, and what we read from rclpy's bytes is that message, bit for bit."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
BAG = REPO / "bags" / "gait2354_walk1"

pytest.importorskip("rclpy")


@pytest.fixture(scope="module")
def data():
    from loadcarriage_ros.core.kinematics import segment_states
    from loadcarriage_ros.core.pipeline import load_config
    from loadcarriage_ros.io.bag import read_segment_bag
    frames = read_segment_bag(BAG)
    cfg = load_config(body_mass=72.6)
    st = segment_states(frames, cfg.body.com_fractions(frames.names), cfg.cutoff_hz, cfg.order,
                        cfg.max_gap)
    return frames, st


def _same(view, msg):
    from loadcarriage_ros.ros import convert as C
    assert (view.header.stamp.sec, view.header.stamp.nanosec, view.header.frame_id) == \
        (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id)
    for f in ("frame", "floor_y", "filtered", "valid", "filled"):
        assert getattr(view, f) == getattr(msg, f), f
    assert list(view.names) == list(msg.names)
    for f in C.KIN_ARRAYS:
        a, b = np.asarray(getattr(view, f)), np.asarray(getattr(msg, f))
        assert a.dtype == np.float64 and a.tobytes() == b.tobytes(), f      # bit for bit


@pytest.mark.parametrize("k", [0, 17, 150])
def test_our_bytes_are_the_message_rclpy_reads(data, k):
    from rclpy.serialization import deserialize_message
    from loadcarriage_ros.msg import SegmentKinematics
    from loadcarriage_ros.ros import convert as C
    frames, st = data
    got = deserialize_message(C.states_to_cdr(st, k, k + 5), SegmentKinematics)
    _same(got, C.states_to_msg(st, k, k + 5))
    got = deserialize_message(C.frame_to_cdr(frames, k, k + 2), SegmentKinematics)
    _same(got, C.frame_to_msg(frames, k, k + 2))
    ns = 1_700_000_000_123_456_789
    got = deserialize_message(C.frame_to_cdr(frames, k, 3, ns=ns), SegmentKinematics)
    assert (got.header.stamp.sec, got.header.stamp.nanosec) == divmod(ns, 1_000_000_000)


@pytest.mark.parametrize("k", [0, 17, 150])
def test_we_read_rclpys_bytes_bit_for_bit(data, k):
    from rclpy.serialization import serialize_message
    from loadcarriage_ros.ros import convert as C
    frames, st = data
    for msg in (C.states_to_msg(st, k, k), C.frame_to_msg(frames, k, k)):
        view = C.kinematics_from_cdr(serialize_message(msg))
        assert isinstance(view, C.KinematicsView)
        _same(view, msg)
        _same(C.kinematics_from_cdr(serialize_message(msg)), msg)   # the cached names path
    # the N = 1 states a node rebuilds are the same from the view as from the message
    msg = C.states_to_msg(st, k, k)
    a, b = C.states_from_msg(C.kinematics_from_cdr(serialize_message(msg))), \
        C.states_from_msg(msg)
    for f in ("t", "proximal", "distal", "com", "com_vel", "com_acc", "angle", "omega",
              "alpha", "valid", "filled"):
        assert np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True), f


def test_nan_and_other_names_survive(data):
    from rclpy.serialization import serialize_message
    from loadcarriage_ros.ros import convert as C
    frames, st = data
    msg = C.frame_to_msg(frames, 3, 3)
    msg.proximal_x[2] = float("nan")
    msg.names = [n + "_x" for n in msg.names]
    msg.valid = False
    view = C.kinematics_from_cdr(serialize_message(msg))
    assert np.isnan(view.proximal_x[2]) and view.names == list(msg.names) and not view.valid


def test_truncated_bytes_are_refused_not_read_as_a_frame(data):
    from rclpy.serialization import serialize_message
    from loadcarriage_ros.ros import convert as C
    frames, _ = data
    b = serialize_message(C.frame_to_msg(frames, 3, 3))
    with pytest.raises(Exception):
        C.kinematics_from_cdr(b[:len(b) // 2])          # rclpy's reader refuses it
