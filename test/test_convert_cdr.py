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


# ----------------------------------------------------------------------------- flat messages
@pytest.fixture(scope="module")
def results():
    """Per-frame FrameResults of the streaming chain on the bundled trial (pack carried)."""
    from loadcarriage_ros.core.pack import PackModel  # noqa: F401
    from loadcarriage_ros.core.pipeline import StreamingPipeline, load_config
    from loadcarriage_ros.io.bag import read_segment_bag
    frames = read_segment_bag(BAG)
    cfg = load_config(body_mass=72.6)
    cfg = cfg.with_pack(cfg.pack.with_mass(10.0))
    sp = StreamingPipeline(cfg, frames.names, frames.rate, frames.floor_y)
    out = []
    for k in range(len(frames)):
        out += sp.step(frames.t[k], frames.proximal[k], frames.distal[k])
    out += sp.flush()
    return out


def _same_fields(a, b, where=""):
    """Every field of two rclpy messages equal, floats bit for bit (NaN included)."""
    import array
    import struct
    fields = a.get_fields_and_field_types() if hasattr(a, "get_fields_and_field_types") else None
    if fields is None:
        if isinstance(a, float):
            assert struct.pack("<d", a) == struct.pack("<d", b), where
        elif isinstance(a, (list, tuple)) and a and hasattr(a[0], "get_fields_and_field_types"):
            assert len(a) == len(b), where
            for i, (x, y) in enumerate(zip(a, b)):
                _same_fields(x, y, f"{where}[{i}]")
        elif isinstance(a, (array.array, np.ndarray)):
            assert np.asarray(a, float).tobytes() == np.asarray(b, float).tobytes(), where
        else:
            assert a == b, where
        return
    for f in fields:
        _same_fields(getattr(a, f), getattr(b, f), f"{where}.{f}")


def _is_rclpys(ours: bytes, theirs) -> None:
    """``ours`` is what rclpy serialises ``theirs`` to: the same length, and rclpy reads from
    it every field it reads from its own serialisation of ``theirs``, bit for bit. (Not a byte comparison: rclpy's serialiser
    leaves the alignment padding unset, so its bytes there are whatever the buffer held;
    ours are zeros.)"""
    from rclpy.serialization import deserialize_message, serialize_message
    ref = serialize_message(theirs)
    assert len(ours) == len(ref), type(theirs).__name__
    # against what rclpy reads back from its own bytes (float32 fields are rounded there)
    _same_fields(deserialize_message(ours, type(theirs)),
                 deserialize_message(ref, type(theirs)), type(theirs).__name__)


@pytest.mark.parametrize("i", [0, 1, 40, 100, -1])
def test_flat_writers_are_rclpys_bytes(results, i):
    """GaitPhase, PackState, WrenchStamped, StrapForces, GroundReaction, JointLoads: our CDR is
    rclpy's serialize_message of the message the *_to_msgs functions build."""
    from loadcarriage_ros.ros import convert as C
    r = results[i]
    k = 1000 + (i % 7)
    _is_rclpys(C.contact_to_cdr(r.t, r.contact, k), C.contact_to_msg(r.t, r.contact, k))
    msgs = C.pack_to_msgs(r.pack, r.straps, k)
    msgs[1].header.frame_id = "subject/trunk_com"
    for ours, theirs in zip(C.pack_to_cdr(r.pack, r.straps, k, "subject/trunk_com"), msgs):
        _is_rclpys(ours, theirs)
    for ours, theirs in zip(C.id_to_cdr(r.id, r.t, k, r.contact),
                            C.id_to_msgs(r.id, r.t, k, r.contact)):
        _is_rclpys(ours, theirs)


def test_flat_writers_with_nan_and_odd_strings():
    """NaN (ds_progress outside double support, a missing pack COM), a negative int8, frame
    ids of every length mod 8 (the padding after them): still rclpy's bytes."""
    from types import SimpleNamespace as NS
    from loadcarriage_ros.core.types import ContactState
    from loadcarriage_ros.ros import convert as C
    c = ContactState(stance=np.array([[True, False]]), ds_progress=np.array([np.nan]),
                     leading=np.array([-1]), ds_duration=np.array([np.nan]))
    for fid in ("", "a", "ab", "abc", "abcd", "abcde", "abcdef", "abcdefg", "abcdefgh"):
        m = C.contact_to_msg(12.25, c, 3)
        m.header.frame_id = fid
        _is_rclpys(C.contact_to_cdr(12.25, c, 3, frame_id=fid), m)
    sample = NS(t=1.5, u=0.01, ud=-0.2, udd=3.0, u_rel=0.002, sag=0.008, position=0.1,
                flags=3, F_xp=1.0, F_yp=-98.0, M_zp=2.5, com=None,
                wrench=NS(force=np.array([[1.0, -98.0]]), moment=np.array([2.5])))
    straps = NS(normal=np.array([[10.0, 20.0]]), tangential=np.array([[-30.0, 40.0]]))
    for fid in ("x", "sagittal_long"):
        msgs = C.pack_to_msgs(sample, straps, 9)
        for m in (msgs[0], msgs[2]):
            m.header.frame_id = fid
        msgs[1].header.frame_id = fid + "/w"
        ours = C.pack_to_cdr(sample, straps, 9, fid + "/w", frame_id=fid)
        for a, b in zip(ours, msgs):
            _is_rclpys(a, b)


def test_cdr_layout_refuses_a_wrong_number_of_values():
    from loadcarriage_ros.ros.convert import CdrLayout
    lay = CdrLayout(("stamp", ("str", "f"), "I", "d"))
    assert len(lay.pack((1, 2, 3, 4.0))) > 0
    with pytest.raises(ValueError, match="values"):
        lay.pack((1, 2, 3))
    with pytest.raises(ValueError, match="unknown item"):
        CdrLayout(("stamp", "q"))


def test_tf_message_and_wrench_writers_are_rclpys():
    """/tf (TFMessage of TransformStamped) and the foot wrenches as the TF node writes them."""
    from geometry_msgs.msg import TransformStamped, WrenchStamped
    from tf2_msgs.msg import TFMessage
    from loadcarriage_ros.ros import convert as C
    rng = np.random.default_rng(11)
    sec, nsec = 1_700_000_123, 456_789
    for n in (0, 1, 5, 16):
        rows = [("lab" if j % 3 else "world_long", f"loadcarriage/seg{j}" + "x" * (j % 5),
                 *map(float, rng.normal(size=7))) for j in range(n)]
        if n:
            rows[0] = rows[0][:2] + (float("nan"),) + rows[0][3:]
        msg = TFMessage()
        for parent, child, *v in rows:
            t = TransformStamped()
            t.header.stamp.sec, t.header.stamp.nanosec = sec, nsec
            t.header.frame_id, t.child_frame_id = parent, child
            tr, r = t.transform.translation, t.transform.rotation
            tr.x, tr.y, tr.z, r.x, r.y, r.z, r.w = v
            msg.transforms.append(t)
        _is_rclpys(C.tf_message_cdr(sec, nsec, rows), msg)
    w = WrenchStamped()
    w.header.stamp.sec, w.header.stamp.nanosec = sec, nsec
    w.header.frame_id = "loadcarriage/cop_right"
    w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = 12.5, -0.0, 700.25
    _is_rclpys(C.wrench_stamped_cdr(sec, nsec, "loadcarriage/cop_right", (12.5, -0.0, 700.25),
                                    (0.0, 0.0, 0.0)), w)


def test_marker_array_writer_is_rclpys():
    """The TF node's MarkerArray (LINE_LIST with points, CUBE with a pose, ARROWs, a DELETE
    without points) written from the Markers' fields: what rclpy serialises; a Marker with
    per-point colors is left to rclpy (None)."""
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker, MarkerArray
    from loadcarriage_ros.ros import convert as C
    ms = []
    for j, (mtype, action, npts) in enumerate(((Marker.LINE_LIST, 0, 26), (Marker.CUBE, 0, 0),
                                               (Marker.ARROW, 0, 2), (Marker.ARROW, 2, 0))):
        m = Marker()
        m.header.frame_id, m.ns, m.id, m.type, m.action = "lab", f"lc/ns{'x' * j}", j, mtype, \
            action
        m.header.stamp.sec, m.header.stamp.nanosec = 1_700_000_000, 999
        m.pose.position.x, m.pose.position.z = 0.25 * j, float("nan") if j == 1 else 1.0
        m.pose.orientation.y, m.pose.orientation.w = 0.6, 0.8
        m.scale.x, m.scale.y, m.scale.z = 0.02, 0.04, 0.06
        m.color.r, m.color.g, m.color.b, m.color.a = 0.1, 0.8, 0.2, 0.7
        m.lifetime.sec, m.frame_locked = 2, j == 2
        m.points = [Point(x=0.1 * i, y=0.0, z=-float(i)) for i in range(npts)]
        ms.append(m)
    for n in (0, 1, 4):
        _is_rclpys(C.marker_array_cdr(ms[:n]), MarkerArray(markers=ms[:n]))
    ms[2].colors = [ColorRGBA(r=1.0), ColorRGBA(g=1.0)]
    assert C.marker_array_cdr(ms) is None


# ----------------------------------------------------------------------------- flat messages read
def _flat_messages(results, idx=(0, 1, 40, 100, -1)):
    """rclpy messages of every FLAT_SCHEMAS type, as the graph's writers fill them."""
    from loadcarriage_ros.ros import convert as C
    out = []
    for i in idx:
        r = results[i]
        k = 2000 + (i % 5)
        out.append(C.contact_to_msg(r.t, r.contact, k))
        st, w, sf = C.pack_to_msgs(r.pack, r.straps, k)
        w.header.frame_id = "loadcarriage/trunk_com"
        out += [st, w, sf]
        out += list(C.id_to_msgs(r.id, r.t, k, r.contact))
    return out


def _same_as_rclpys(view, ref, where):
    """Every field rclpy deserialises, equal in the view; floats bit for bit (NaN included)."""
    import array
    import struct
    for f in ref.get_fields_and_field_types():
        a, b = getattr(view, f), getattr(ref, f)
        w = f"{where}.{f}"
        if hasattr(b, "get_fields_and_field_types"):
            _same_as_rclpys(a, b, w)
        elif isinstance(b, float):
            assert isinstance(a, float) and struct.pack("<d", a) == struct.pack("<d", b), w
        elif isinstance(b, (array.array, np.ndarray)):
            assert isinstance(a, np.ndarray) and a.dtype == np.float64, w
            assert a.tobytes() == np.asarray(b, np.float64).tobytes(), w
        else:
            assert type(a) is type(b) and a == b, (w, a, b)


def test_flat_reader_reads_what_rclpy_reads(results):
    """GaitPhase, PackState, WrenchStamped, StrapForces, GroundReaction, JointLoads read from
    rclpy's serialisation by convert.FlatReader: every field as rclpy deserialises it, bit for
    bit, through the compiled layout (second read) as through the first parse."""
    from rclpy.serialization import deserialize_message, serialize_message
    from loadcarriage_ros.ros import convert as C
    readers = {}
    for m in _flat_messages(results):
        t = type(m)
        rd = readers.setdefault(t, C.flat_reader(t))
        assert rd is not None, t.__name__
        b = serialize_message(m)
        ref = deserialize_message(b, t)
        for _ in range(2):
            _same_as_rclpys(rd.read(b), ref, t.__name__)
        assert rd.layout is not None
    assert len(readers) == 6
    # our own writers' bytes read back to the same fields
    r = results[40]
    rd = C.flat_reader(type(C.contact_to_msg(r.t, r.contact, 1)))
    _same_as_rclpys(rd.read(C.contact_to_cdr(r.t, r.contact, 1)),
                    C.contact_to_msg(r.t, r.contact, 1), "GaitPhase")


def test_flat_reader_follows_changed_strings_and_nan():
    """A stream whose strings change (frame ids of every length mod 8, another foot, other
    joint names) and NaN values: each message read as rclpy reads it (the compiled layout is
    only used while its constant bytes match)."""
    from rclpy.serialization import deserialize_message, serialize_message
    from loadcarriage_ros.msg import GroundReaction, JointLoads
    from loadcarriage_ros.ros import convert as C
    rg, rj = C.flat_reader(GroundReaction), C.flat_reader(JointLoads)
    for j, fid in enumerate(("", "a", "ab", "abc", "abcd", "abcde", "abcdef", "abcdefg",
                             "abcdefgh", "a")):
        g = GroundReaction()
        g.header.frame_id, g.frame, g.foot = fid, j, ("right", "left", "l")[j % 3]
        g.header.stamp.sec, g.header.stamp.nanosec = 1_700_000_000 + j, 999_999_999
        g.in_contact, g.force_x, g.cop_y, g.ds_progress = bool(j % 2), -1.5 * j, 0.25, np.nan
        b = serialize_message(g)
        _same_as_rclpys(rg.read(b), deserialize_message(b, GroundReaction), f"GR {fid!r}")
        jl = JointLoads()
        jl.header.frame_id, jl.frame = fid, j
        jl.names = [f"joint{i}" + "x" * (j % 4) for i in range(j % 4)]
        n = len(jl.names)
        jl.force_x = [float(i) for i in range(n)]
        jl.force_y = [np.nan] * n
        jl.moment = [-0.0] * n
        jl.power = [1e300] * n
        jl.residual_moment = np.nan
        b = serialize_message(jl)
        _same_as_rclpys(rj.read(b), deserialize_message(b, JointLoads), f"JL {fid!r}")


def test_flat_reader_refuses_truncated_and_malformed_bytes(results):
    """Bytes cut anywhere, or with a string length that runs past the end: DataError, never a
    view with numbers read from the wrong bytes; the reader then still reads good bytes."""
    from rclpy.serialization import serialize_message
    from loadcarriage_ros.core.errors import DataError
    from loadcarriage_ros.ros import convert as C
    for m in _flat_messages(results, idx=(40,)):
        rd = C.flat_reader(type(m))
        b = serialize_message(m)
        full = rd._compile(b).end               # the bytes the fields need
        rd.read(b)
        for cut in range(0, full):
            with pytest.raises(DataError):
                rd.read(b[:cut])
        bad = bytearray(b)
        bad[12:16] = (10_000).to_bytes(4, "little")    # frame_id's length past the end
        with pytest.raises(DataError, match="past the end"):
            rd.read(bytes(bad))
        assert rd.read(b).header.stamp.sec == m.header.stamp.sec
    assert C.flat_reader(type(results[0].contact)) is None      # not a message type


def test_graph_node_counts_an_unreadable_message_as_rejected(ros):
    """A GraphNode input of a flat type takes its bytes raw; bytes it cannot read are counted
    (received and rejected), the callback never sees them; good bytes reach it as a view."""
    import os
    import rclpy
    from rclpy.context import Context
    from rclpy.serialization import serialize_message
    from loadcarriage_ros.msg import GaitPhase
    from loadcarriage_ros.ros.common import GraphNode
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(os.environ.get("ROS_DOMAIN_ID", "71")))
    try:
        node = GraphNode("flat_reader_probe", context=ctx)
        got = []
        sub = node.input("gait_phase", GaitPhase, got.append, "kinematics")
        m = GaitPhase()
        m.frame, m.stance_left, m.ds_progress = 7, True, 0.5
        b = serialize_message(m)
        sub.callback(b[:10])
        assert node.rejected == 1 and got == []
        sub.callback(b)
        assert len(got) == 1 and (got[0].frame, got[0].stance_left, got[0].ds_progress) == \
            (7, True, 0.5)
        assert node.received["gait_phase"] == 2
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


def test_kinematics_view_block_and_row_writer(data):
    """The view's arrays as rows of one block: states_from_msg / raw_from_msg of the view equal
    those of rclpy's message (bit for bit, C-contiguous), for segment names of every length mod
    8 (both alignments of the first array); kinematics_rows_cdr writes kinematics_cdr's bytes."""
    from rclpy.serialization import deserialize_message
    from types import SimpleNamespace
    from loadcarriage_ros.core.types import SegmentStates
    from loadcarriage_ros.msg import SegmentKinematics
    from loadcarriage_ros.ros import convert as C
    frames, st = data
    fields = ("t", "proximal", "distal", "com", "com_vel", "com_acc", "angle", "omega", "alpha",
              "valid", "filled")
    for extra in range(8):
        names = tuple(n + "q" * extra for n in st.names)
        s2 = SegmentStates(**{f: getattr(st, f) for f in fields}, names=names,
                           floor_y=st.floor_y)
        # frame_to_cdr reads these fields (SegmentFrames refuses unknown segment names)
        f2 = SimpleNamespace(t=frames.t, names=names, proximal=frames.proximal,
                             distal=frames.distal, floor_y=frames.floor_y)
        for k in (0, 33):
            b = C.states_to_cdr(s2, k, k)
            arrays = {f: getattr(C.states_to_msg(s2, k, k), f) for f in C.KIN_ARRAYS}
            assert b == C.kinematics_cdr(C.stamp_ns(float(s2.t[k])), k, names, arrays,
                                         s2.floor_y, True, bool(s2.valid[k]),
                                         int(s2.filled[k]))
            view, msg = C.kinematics_from_cdr(b), deserialize_message(b, SegmentKinematics)
            assert view.block is not None and view.block.shape == (13, len(names))
            a, r = C.states_from_msg(view), C.states_from_msg(msg)
            for f in fields:
                x, y = np.asarray(getattr(a, f)), np.asarray(getattr(r, f))
                assert x.shape == y.shape and x.dtype == y.dtype and x.tobytes() == y.tobytes()
                assert x.flags.c_contiguous, f
            rb = C.frame_to_cdr(f2, k, k)
            rv, rm = C.kinematics_from_cdr(rb), deserialize_message(rb, SegmentKinematics)
            assert rv.block is not None and rv.block.shape == (4, len(names))
            for x, y in zip(C.raw_from_msg(rv), C.raw_from_msg(rm)):
                if isinstance(x, np.ndarray):
                    assert x.tobytes() == y.tobytes() and x.flags.c_contiguous
                else:
                    assert x == y
