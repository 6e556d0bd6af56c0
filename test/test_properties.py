"""Property-based tests (hypothesis): parsers and the nodes' message handlers, fed random
lengths, NaNs and extreme values, never raise anything but the documented errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from loadcarriage_ros.core.errors import LoadCarriageError
from loadcarriage_ros.core.pipeline import StreamingPipeline, load_config
from loadcarriage_ros.core.screening import FrameScreen
from loadcarriage_ros.core.types import SEGMENTS

FLOATS = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                   st.floats(-5, 5), st.just(float("nan")))
SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


# ----------------------------------------------------------------------------- parsers
def _text_file(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


TRC_HEAD = ("PathFileType\t4\t(X/Y/Z)\tx.trc\n"
            "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame"
            "\tOrigNumFrames\n60\t60\t{n}\t2\tmm\t60\t1\t{n}\nFrame#\tTime\tA\t\t\tB\t\t\t\n"
            "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n\n")


@SETTINGS
@given(rows=st.lists(st.lists(st.one_of(FLOATS.map(repr), st.text(max_size=4)), min_size=0,
                              max_size=9), min_size=0, max_size=6),
       declared=st.integers(-2, 8))
def test_trc_reader_raises_only_data_errors(tmp_path_factory, rows, declared):
    from loadcarriage_ros.io.trc import read_trc
    body = "".join("\t".join([str(i + 1), f"{i / 60:.4f}", *r]) + "\n" for i, r in enumerate(rows))
    path = _text_file(tmp_path_factory.mktemp("trc"), "x.trc", TRC_HEAD.format(n=declared) + body)
    try:
        m = read_trc(path)
    except LoadCarriageError as exc:
        assert str(path) in str(exc) or "x.trc" in str(exc)
    else:
        assert m.xyz.shape[1] == 2 and np.all(np.diff(m.t) > 0)


@SETTINGS
@given(header=st.sampled_from(["", "nRows=3\n", "nColumns=3\n", "inDegrees=yes\n", "endheader\n"]),
       cols=st.lists(st.sampled_from(["time", "ground_force_vy", "x", "time"]), max_size=4),
       rows=st.lists(st.lists(FLOATS.map(repr), max_size=5), max_size=5))
def test_sto_reader_raises_only_data_errors(tmp_path_factory, header, cols, rows):
    from loadcarriage_ros.io.opensim import read_sto
    text = "x\nversion=1\n" + header + "endheader\n" + "\t".join(cols) + "\n" + "".join(
        "\t".join(r) + "\n" for r in rows)
    path = _text_file(tmp_path_factory.mktemp("sto"), "x.sto", text)
    try:
        read_sto(path)
    except LoadCarriageError:
        pass


@SETTINGS
@given(data=st.binary(max_size=400))
def test_bag_readers_raise_only_data_errors_on_garbage(tmp_path_factory, data):
    from loadcarriage_ros.io.bag import read_segment_bag
    from loadcarriage_ros.io.recording import read_recording
    d = tmp_path_factory.mktemp("bag")
    (d / "x.mcap").write_bytes(b"\x89MCAP0\r\n" + data)
    for reader in (read_segment_bag, read_recording):
        try:
            reader(d / "x.mcap")
        except LoadCarriageError:
            pass


# ----------------------------------------------------------------------------- handlers
@pytest.fixture(scope="module")
def cfg():
    return load_config(body_mass=72.6)


@SETTINGS
@given(frames=st.lists(st.tuples(st.floats(-1e-3, 0.05), st.lists(FLOATS, min_size=52,
                                                                   max_size=52)),
                       min_size=1, max_size=40))
def test_streaming_pipeline_takes_any_frame_stream(cfg, frames):
    """Random stamps (duplicates, out of order, gaps), NaN/inf/extreme coordinates: the core's
    streaming path only ever raises documented errors, and every output is a finite number or
    NaN-flagged (never a silent garbage number) for rejected frames."""
    sp = StreamingPipeline(cfg, SEGMENTS, 60.0, 0.0)
    t = 0.0
    for dt, vals in frames:
        t += dt
        a = np.array(vals, float).reshape(13, 4)
        try:
            out = sp.step(t, a[:, :2], a[:, 2:])
        except LoadCarriageError:
            continue
        for r in out:
            bad = r.id.rejected[0]
            g = r.id.ground_force[0]
            assert bad or np.all(np.isfinite(g))
    try:
        sp.flush()
    except LoadCarriageError:
        pass


@SETTINGS
@given(vals=st.lists(st.lists(FLOATS, min_size=8, max_size=8), min_size=1, max_size=30))
def test_frame_screen_never_invents_values(vals):
    scr = FrameScreen(2)
    for k, v in enumerate(vals):
        a = np.array(v).reshape(2, 4)
        p, d = scr.step(k / 60, a[:, :2], a[:, 2:])
        for got, given_ in ((p, a[:, :2]), (d, a[:, 2:])):
            keep = ~np.isnan(got)
            assert np.array_equal(got[keep], given_[keep])


@pytest.fixture(scope="module")
def ros_nodes(ros):
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    import random
    import time
    own = not rclpy.ok()
    if own:
        rclpy.init(args=[], domain_id=random.Random(time.time_ns()).randint(100, 149),
                   signal_handler_options=SignalHandlerOptions.NO)
    from loadcarriage_ros.ros.id_node import InverseDynamicsNode
    from loadcarriage_ros.ros.kinematics_node import KinematicsNode
    from loadcarriage_ros.ros.pack_node import PackNode
    c = load_config(body_mass=72.6)
    nodes = (KinematicsNode(c, 60.0, name="prop_kin"), PackNode(c.pack, name="prop_pack"),
             InverseDynamicsNode(c, with_pack=True, name="prop_id"))
    yield nodes
    for n in nodes:
        n.destroy_node()
    if own:
        rclpy.try_shutdown()


@SETTINGS
@given(n=st.integers(0, 14), vals=st.lists(FLOATS, min_size=56, max_size=56),
       sec=st.integers(0, 2**31 - 1), nsec=st.integers(0, 999_999_999), valid=st.booleans())
def test_node_handlers_take_any_message(ros_nodes, n, vals, sec, nsec, valid):
    """Malformed messages (wrong array lengths, unknown names, NaN, extreme stamps) reach the
    handlers directly: they count and skip, they never raise."""
    from loadcarriage_ros.msg import GaitPhase, SegmentKinematics
    kin, pack, idn = ros_nodes
    m = SegmentKinematics()
    m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
    m.names = list(SEGMENTS[:n]) if n <= 13 else ["tail"] * 3
    arr = [float(v) for v in vals]
    for i, field in enumerate(("proximal_x", "proximal_y", "distal_x", "distal_y", "com_x",
                               "com_y", "angle", "com_vx", "com_vy", "omega", "com_ax", "com_ay",
                               "alpha")):
        setattr(m, field, arr[i * 4:(i * 4) + (n % 5)])
    m.valid = valid
    kin.on_frame(m)
    pack.on_states(m)
    idn._part(m, "kin")
    ph = GaitPhase()
    ph.header = m.header
    ph.ds_progress = arr[-1]
    ph.leading = 1
    idn._part(ph, "phase")
