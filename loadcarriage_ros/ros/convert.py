"""Core data <-> ROS messages, and the sagittal <-> REP-103 lab frame mapping (one place).

Frames:
  * core (the paper's sagittal frame): X forward, Y up, Z = X x Y to the subject's right;
  * ROS lab frame (REP-103, z up): x forward, y left, z up. So x = X, y = -Z, z = Y, and a
    moment about sagittal +Z (CCW in the sagittal view) is a torque about ROS -y.

Float64 values travel bit-exact (CDR float64), so a node that rebuilds core arrays from a
message computes exactly what the batch pipeline computes. Time stamps: a frame's core time t
(s since io/timebase.ORIGIN_NS) is sent as the absolute stamp in integer ns (``stamp_ns``) and
read back by ``from_time``; the bag reader uses the same io/timebase, so batch and graph see
identical times.
"""

from __future__ import annotations

import array
import math
import operator
import struct

import numpy as np

from ..core.types import ContactState, SegmentFrames, SegmentStates
from ..io import timebase

LAB_FRAME = "lab"            # REP-103 z-up lab frame of the 3-D messages
SAGITTAL_FRAME = "sagittal"  # the core's frame (x forward, y up) of the custom messages
FOOT_NAMES = ("right", "left")


# ----------------------------------------------------------------------------- time
def stamp_ns(t: float) -> int:
    """Core seconds -> the absolute stamp in integer ns (io/timebase.py: the core's seconds
    count from ORIGIN_NS, stamps are wall-clock)."""
    return timebase.stamp_ns(t)


def to_time(t: float):
    from builtin_interfaces.msg import Time
    ns = stamp_ns(t)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def from_time(stamp) -> float:
    """A header stamp -> core seconds (io/timebase.py)."""
    return timebase.core_time(stamp)


def time_key(stamp) -> int:
    """Exact join key of a header stamp (integer nanoseconds)."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def header(t: float, frame_id: str = SAGITTAL_FRAME):
    from std_msgs.msg import Header
    return Header(stamp=to_time(t), frame_id=frame_id)


def set_header(h, t: float, frame_id: str = SAGITTAL_FRAME) -> None:
    """Fill a message's own (freshly constructed) header with what ``header(t, frame_id)``
    holds, without building a new Header and Time (three constructors a message)."""
    h.stamp.sec, h.stamp.nanosec = divmod(stamp_ns(t), 1_000_000_000)
    h.frame_id = frame_id


def _darr(x) -> array.array:
    a = array.array("d")
    a.frombytes(np.ascontiguousarray(x, dtype=np.float64).tobytes())
    return a


def _np(a) -> np.ndarray:
    return np.frombuffer(a, dtype=np.float64) if isinstance(a, array.array) \
        else np.asarray(a, dtype=np.float64)


# ----------------------------------------------------------------------------- sagittal <-> lab
def sagittal_to_lab_vector(vx: float, vy: float) -> tuple[float, float, float]:
    """A sagittal (X forward, Y up) vector as REP-103 (x forward, y left, z up)."""
    return float(vx), 0.0, float(vy)


def sagittal_to_lab_moment(mz: float) -> tuple[float, float, float]:
    """A moment about sagittal +Z (to the right) as a REP-103 torque (about -y)."""
    return 0.0, -float(mz), 0.0


# ----------------------------------------------------------------------------- segments
def frame_to_msg(frames: SegmentFrames, k: int, frame_index: int | None = None):
    """Raw row k of SegmentFrames as a SegmentKinematics message (endpoints only)."""
    from loadcarriage_ros.msg import SegmentKinematics
    prox, dist = frames.proximal[k], frames.distal[k]
    msg = SegmentKinematics()
    set_header(msg.header, frames.t[k])
    msg.frame = int(k if frame_index is None else frame_index)
    msg.names = list(frames.names)
    msg.proximal_x, msg.proximal_y = _darr(prox[:, 0]), _darr(prox[:, 1])
    msg.distal_x, msg.distal_y = _darr(dist[:, 0]), _darr(dist[:, 1])
    msg.floor_y = float(frames.floor_y)
    msg.filtered = False
    msg.valid = bool(np.isfinite(prox).all() and np.isfinite(dist).all())
    msg.filled = 0
    return msg


def _check_lengths(msg, fields) -> int:
    from ..core.errors import DataError
    n = len(msg.names)
    bad = [f for f in fields if len(getattr(msg, f)) != n]
    if bad:
        raise DataError(f"SegmentKinematics frame {msg.frame}: {len(msg.names)} names but "
                        f"{[len(getattr(msg, f)) for f in bad]} values in {bad}")
    return n


def raw_from_msg(msg) -> tuple[float, tuple[str, ...], np.ndarray, np.ndarray, float]:
    """(t, names, proximal (S,2), distal (S,2), floor_y) of a raw SegmentKinematics message.
    DataError when the arrays do not have one value per name."""
    b = getattr(msg, "block", None)
    if b is not None and b.shape[0] >= 4 and b.shape[1] == len(msg.names):
        # a view whose endpoints are rows of one block (kinematics_from_cdr): one copy each
        return (from_time(msg.header.stamp), tuple(msg.names), b[0:2].T.copy(),
                b[2:4].T.copy(), float(msg.floor_y))
    _check_lengths(msg, ("proximal_x", "proximal_y", "distal_x", "distal_y"))
    prox = np.stack([_np(msg.proximal_x), _np(msg.proximal_y)], axis=-1)
    dist = np.stack([_np(msg.distal_x), _np(msg.distal_y)], axis=-1)
    return from_time(msg.header.stamp), tuple(msg.names), prox, dist, float(msg.floor_y)


def states_to_msg(states: SegmentStates, i: int, frame_index: int):
    """Row i of filtered SegmentStates as a SegmentKinematics message (with derivatives)."""
    from loadcarriage_ros.msg import SegmentKinematics
    msg = SegmentKinematics()
    set_header(msg.header, float(states.t[i]))
    msg.frame = int(frame_index)
    msg.names = list(states.names)
    msg.proximal_x, msg.proximal_y = _darr(states.proximal[i, :, 0]), _darr(states.proximal[i, :, 1])
    msg.distal_x, msg.distal_y = _darr(states.distal[i, :, 0]), _darr(states.distal[i, :, 1])
    msg.com_x, msg.com_y = _darr(states.com[i, :, 0]), _darr(states.com[i, :, 1])
    msg.angle = _darr(states.angle[i])
    msg.com_vx, msg.com_vy = _darr(states.com_vel[i, :, 0]), _darr(states.com_vel[i, :, 1])
    msg.omega = _darr(states.omega[i])
    msg.com_ax, msg.com_ay = _darr(states.com_acc[i, :, 0]), _darr(states.com_acc[i, :, 1])
    msg.alpha = _darr(states.alpha[i])
    msg.floor_y = float(states.floor_y)
    msg.filtered = True
    msg.valid = bool(np.asarray(states.valid)[i])
    msg.filled = int(np.asarray(states.filled)[i])
    return msg


def states_from_msg(msg) -> SegmentStates:
    """A filtered SegmentKinematics message as SegmentStates with N = 1 (bit-exact floats).
    DataError when an array does not have one value per name."""
    n = len(msg.names)
    b = getattr(msg, "block", None)
    if b is not None and b.shape == (len(KIN_ARRAYS), n):
        # a view whose 13 arrays are rows of one block (kinematics_from_cdr): the five (x, y)
        # pairs in one gather, the three angles in another; each field a contiguous slice
        xy = b[_XY_ROWS].reshape(5, 2, n).transpose(0, 2, 1).copy()
        ang = b[_ANGLE_ROWS]
        return SegmentStates(
            t=np.array([from_time(msg.header.stamp)]), names=tuple(msg.names),
            proximal=xy[0:1], distal=xy[1:2], com=xy[2:3], com_vel=xy[3:4], com_acc=xy[4:5],
            angle=ang[0:1], omega=ang[1:2], alpha=ang[2:3],
            valid=np.array([bool(msg.valid)]), filled=np.array([int(msg.filled)]),
            floor_y=float(msg.floor_y))
    _check_lengths(msg, ("proximal_x", "proximal_y", "distal_x", "distal_y", "com_x", "com_y",
                         "angle", "com_vx", "com_vy", "omega", "com_ax", "com_ay", "alpha"))

    def xy(a, b):
        out = np.empty((1, n, 2))
        out[0, :, 0] = _np(a)
        out[0, :, 1] = _np(b)
        return out

    return SegmentStates(
        t=np.array([from_time(msg.header.stamp)]), names=tuple(msg.names),
        proximal=xy(msg.proximal_x, msg.proximal_y), distal=xy(msg.distal_x, msg.distal_y),
        com=xy(msg.com_x, msg.com_y), com_vel=xy(msg.com_vx, msg.com_vy),
        com_acc=xy(msg.com_ax, msg.com_ay), angle=_np(msg.angle)[None].copy(),
        omega=_np(msg.omega)[None].copy(), alpha=_np(msg.alpha)[None].copy(),
        valid=np.array([bool(msg.valid)]), filled=np.array([int(msg.filled)]),
        floor_y=float(msg.floor_y))


#: rows of a KinematicsView's block (KIN_ARRAYS order) of the (x, y) pairs proximal, distal,
#: com, com_vel, com_acc, and of angle, omega, alpha
_XY_ROWS = np.array([0, 1, 2, 3, 4, 5, 7, 8, 10, 11])
_ANGLE_ROWS = np.array([6, 9, 12])


# ----------------------------------------------------------------------------- segments as CDR
# SegmentKinematics is the graph's largest and most frequent message (published twice a frame,
# received by up to five subscriptions). rclpy builds a Python message object for every
# publish and receive (about 10 constructor and 20 property calls, 14 array copies); the
# functions below write and read its CDR (the bytes on the wire, the same as rclpy's
# serialize_message, checked in test/test_convert_cdr.py) directly, so a node publishes the bytes
# (``Publisher.publish`` accepts them) and its subscribers read them into a light read-only
# view. Float64 values are copied bit for bit, so the view holds exactly what the message holds.
#: the float64[] fields of SegmentKinematics, in message order (msg/SegmentKinematics.msg)
KIN_ARRAYS = ("proximal_x", "proximal_y", "distal_x", "distal_y", "com_x", "com_y", "angle",
              "com_vx", "com_vy", "omega", "com_ax", "com_ay", "alpha")
_CDR_LE = b"\x00\x01\x00\x00"        #: encapsulation header: plain CDR, little endian
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_PAD = b"\x00" * 8
_names_cdr: dict = {}
_names_read: dict = {}     #: buffer length -> the layout of its frame_id and names


def _cdr_string(out: bytearray, text: str) -> None:
    b = text.encode()
    out += b"\x00" * (-(len(out) - 4) % 4)
    out += _U32.pack(len(b) + 1)
    out += b
    out += b"\x00"


def _kin_prefix(frame_id: str, names) -> tuple[bytes, int]:
    """The CDR from the frame_id to the end of the names (constant for a stream, cached) and
    the offset of the frame field in it."""
    key = (frame_id, tuple(names))
    hit = _names_cdr.get(key)
    if hit is None:
        out = bytearray(_CDR_LE + b"\x00" * 8)          # stamp, written per message
        _cdr_string(out, frame_id)
        out += b"\x00" * (-(len(out) - 4) % 4)
        at = len(out)
        out += b"\x00" * 4                                 # frame, written per message
        out += _U32.pack(len(key[1]))
        for n in key[1]:
            _cdr_string(out, n)
        hit = _names_cdr[key] = (bytes(out), at)
        if len(_names_cdr) > 64:                           # bounded (a stream has one key)
            _names_cdr.pop(next(iter(_names_cdr)))
    return hit


def kinematics_cdr(ns: int, frame: int, names, arrays, floor_y: float, filtered: bool,
                   valid: bool, filled: int, frame_id: str = SAGITTAL_FRAME) -> bytes:
    """The CDR of a SegmentKinematics message (stamp ``ns`` integer ns; ``arrays``: a mapping
    of the KIN_ARRAYS fields present to 1-D float sequences, the others empty)."""
    prefix, at = _kin_prefix(frame_id, names)
    out = bytearray(prefix)
    _STAMP.pack_into(out, 4, ns // 1_000_000_000, ns % 1_000_000_000)
    _U32.pack_into(out, at, int(frame))
    for f in KIN_ARRAYS:
        a = arrays.get(f)
        n = 0 if a is None else len(a)
        out += _PAD[:-(len(out) - 4) % 4]
        out += _U32.pack(n)
        if n:
            out += _PAD[:-(len(out) - 4) % 8]
            out += np.ascontiguousarray(a, dtype="<f8").tobytes()
    out += _PAD[:-(len(out) - 4) % 8]
    out += struct.pack("<d??", float(floor_y), bool(filtered), bool(valid))
    out += _PAD[:-(len(out) - 4) % 4]
    out += _U32.pack(int(filled))
    return bytes(out)


def kin_rows(m: int, n: int) -> np.ndarray:
    """An (m, n + 1) float64 block for ``kinematics_rows_cdr``: row j holds the j-th
    KIN_ARRAYS field (n values from column 1); column 0 holds n as the CDR length (uint32) and
    its 4 bytes of alignment padding (zero), so a row is its sequence's bytes."""
    rows = np.empty((m, n + 1), "<f8")
    rows.view("<u8")[:, 0] = n
    return rows


def _append_rows(out: bytearray, rows: np.ndarray) -> None:
    """Append consecutive float64[] sequences of equal length n > 0 held as a ``kin_rows``
    block (CDR: each a uint32 length aligned to 4, its values aligned to 8)."""
    out += _PAD[:-(len(out) - 4) % 4]
    if (len(out) - 4) % 8:
        # the first length ends on an 8-byte boundary: its values follow without padding
        out += _U32.pack(rows.shape[1] - 1)
        out += rows[0, 1:].tobytes()
        out += rows[1:].tobytes()
    else:
        out += rows.tobytes()


def kinematics_rows_cdr(ns: int, frame: int, names, rows: np.ndarray, floor_y: float,
                        filtered: bool, valid: bool, filled: int,
                        frame_id: str = SAGITTAL_FRAME) -> bytes:
    """``kinematics_cdr`` of the first m KIN_ARRAYS fields, all of n > 0 values, given as a
    ``kin_rows`` block (the other fields empty): the same bytes, written as the block's bytes
    instead of field by field."""
    m, n = rows.shape[0], rows.shape[1] - 1
    prefix, at = _kin_prefix(frame_id, names)
    out = bytearray(prefix)
    _STAMP.pack_into(out, 4, ns // 1_000_000_000, ns % 1_000_000_000)
    _U32.pack_into(out, at, int(frame))
    _append_rows(out, rows)
    out += b"\x00" * (4 * (len(KIN_ARRAYS) - m))        # the empty fields' lengths
    out += _PAD[:-(len(out) - 4) % 8]
    out += struct.pack("<d??", float(floor_y), bool(filtered), bool(valid))
    out += _PAD[:-(len(out) - 4) % 4]
    out += _U32.pack(int(filled))
    return bytes(out)


class _Stamp:
    __slots__ = ("sec", "nanosec")

    def __init__(self, sec: int, nanosec: int):
        self.sec, self.nanosec = sec, nanosec


class _Header:
    __slots__ = ("stamp", "frame_id")

    def __init__(self, stamp, frame_id: str):
        self.stamp, self.frame_id = stamp, frame_id


class KinematicsView:
    """A received SegmentKinematics read from its CDR: the message's field names, the float64[]
    fields as read-only float64 numpy arrays (bit-exact), ``names`` a list of str."""

    __slots__ = ("header", "frame", "names", *KIN_ARRAYS, "floor_y", "filtered", "valid",
                 "filled", "block")


def _cdr_str_at(data, o: int) -> tuple[str, int]:
    o += -(o - 4) % 4
    n = _U32.unpack_from(data, o)[0]
    if n == 0 or o + 4 + n > len(data):
        raise ValueError(f"bad string length {n} at byte {o}")
    return bytes(data[o + 4:o + 3 + n]).decode(), o + 4 + n


def kinematics_from_cdr(data, msg_type=None):
    """A SegmentKinematics CDR (as a raw subscription receives it) -> KinematicsView. Bytes in
    another encapsulation than little-endian plain CDR, or too short for the fields they
    declare, are deserialised by rclpy (``msg_type``) instead, which raises on a malformed
    buffer. (Fast-CDR's buffers may be longer than their fields: its size is an upper bound.)

    The arrays' layout of a stream (their lengths and offsets) is kept after its first message
    (``_arrays_read``) and checked on every message with one unpack of the 13 lengths; the
    float64[] fields are then views of one strided block (``KinematicsView.block``: rows in
    KIN_ARRAYS order, the leading rows of equal length) or of the buffer."""
    if bytes(data[:2]) != _CDR_LE[:2]:
        from rclpy.serialization import deserialize_message
        if msg_type is None:
            from loadcarriage_ros.msg import SegmentKinematics as msg_type
        return deserialize_message(bytes(data), msg_type)
    try:
        v = KinematicsView()
        sec, nsec = _STAMP.unpack_from(data, 4)
        # frame_id and names are the same in every message of a stream: compare their bytes
        # with the last stream's (two memcmp) instead of decoding 14 strings
        hit = _names_read.get(len(data))
        if hit is not None and data[12:hit[0]] == hit[2] and data[hit[0] + 4:hit[1]] == hit[3]:
            at, o, _h, _t, frame_id, names = hit
            v.frame = _U32.unpack_from(data, at)[0]
        else:
            frame_id, o = _cdr_str_at(data, 12)
            o += -(o - 4) % 4
            at = o
            v.frame, count = struct.unpack_from("<II", data, o)
            o += 8
            names = []
            for _ in range(count):
                name, o = _cdr_str_at(data, o)
                names.append(name)
            if len(_names_read) > 8:
                _names_read.clear()
            _names_read[len(data)] = (at, o, bytes(data[12:at]), bytes(data[at + 4:o]),
                                      frame_id, tuple(names))
        v.header = _Header(_Stamp(sec, nsec), frame_id)
        v.names = list(names)
        lay = _arrays_read.get((len(data), o))
        if lay is None or lay[0].unpack_from(data, lay[1]) != lay[2]:
            lay = _arrays_layout(data, o)
        _cs, _co, _counts, specs, block, tail = lay
        if block is not None:
            rows, n, off, stride = block
            b = v.block = np.ndarray((rows, n), "<f8", data, off, (stride, 8))
            for i in range(rows):
                setattr(v, KIN_ARRAYS[i], b[i])
        else:
            v.block = None
        for f, off, n in specs:
            setattr(v, f, np.frombuffer(data, "<f8", count=n, offset=off) if n else _EMPTY)
        o = tail
        v.floor_y, v.filtered, v.valid = struct.unpack_from("<d??", data, o)
        o += 10
        o += -(o - 4) % 4
        v.filled = _U32.unpack_from(data, o)[0]
    except (struct.error, ValueError):
        v = None
    if v is None or o + 4 > len(data):
        # truncated, or not laid out as CDR lays it out: rclpy's reader (raises on bad bytes)
        from rclpy.serialization import deserialize_message
        if msg_type is None:
            from loadcarriage_ros.msg import SegmentKinematics as msg_type
        return deserialize_message(bytes(data), msg_type)
    return v


_arrays_read: dict = {}     #: (buffer length, offset after the names) -> the arrays' layout
_EMPTY = np.empty(0)        #: the value of an empty float64[] of a view (read-only)
_EMPTY.flags.writeable = False


def _arrays_layout(data, o: int) -> tuple:
    """The layout of the 13 float64[] of a SegmentKinematics CDR from offset ``o`` (after the
    names): a Struct unpacking their lengths from the first one's offset, those lengths, the
    (field, offset, count) of the arrays outside the block, the block (rows, count, offset,
    stride) of the leading arrays of one nonzero length at a constant stride (or None), and the
    offset of floor_y. Raises ValueError when the arrays run past the end of ``data``."""
    key = (len(data), o)
    fmt, first, cur = "", None, None
    counts, offs = [], []
    for _f in KIN_ARRAYS:
        o += -(o - 4) % 4
        if first is None:
            first = cur = o
        if o > cur:
            fmt += f"{o - cur}x"
        fmt += "I"
        cur = o + 4                      # where the Struct stands after this length
        n = _U32.unpack_from(data, o)[0]
        o += 4
        if n:
            o += -(o - 4) % 8
        if o + 8 * n > len(data):
            raise ValueError(f"float64[{n}] at byte {o} runs past the end")
        counts.append(n)
        offs.append(o)
        o += 8 * n
    o += -(o - 4) % 8
    rows = 0
    n0 = counts[0]
    if n0:
        rows = 1
        stride = offs[1] - offs[0] if len(offs) > 1 else 0
        while rows < len(KIN_ARRAYS) and counts[rows] == n0 and \
                offs[rows] - offs[rows - 1] == stride:
            rows += 1
        if rows == 1:
            stride = 8 * n0
    block = (rows, n0, offs[0], stride) if rows else None
    specs = tuple((KIN_ARRAYS[i], offs[i], counts[i]) for i in range(rows, len(KIN_ARRAYS)))
    lay = (struct.Struct("<" + fmt), first, tuple(counts), specs, block, o)
    if len(_arrays_read) > 16:
        _arrays_read.clear()
    _arrays_read[key] = lay
    return lay


def frame_to_cdr(frames: SegmentFrames, k: int, frame_index: int | None = None,
                 ns: int | None = None) -> bytes:
    """frame_to_msg as CDR bytes (``ns``: the stamp in integer ns, default the frame's time)."""
    prox, dist = frames.proximal[k], frames.distal[k]
    n = prox.shape[0]
    ns = stamp_ns(frames.t[k]) if ns is None else int(ns)
    k_out = int(k if frame_index is None else frame_index)
    valid = bool(np.isfinite(prox).all() and np.isfinite(dist).all())
    if not n:
        return kinematics_cdr(ns, k_out, frames.names, {}, frames.floor_y, False, valid, 0)
    rows = kin_rows(4, n)
    rows[0:2, 1:] = prox.T
    rows[2:4, 1:] = dist.T
    return kinematics_rows_cdr(ns, k_out, frames.names, rows, frames.floor_y, False, valid, 0)


def states_to_cdr(states: SegmentStates, i: int, frame_index: int) -> bytes:
    """states_to_msg as CDR bytes."""
    n = len(states.names)
    ns = stamp_ns(float(states.t[i]))
    valid, filled = bool(np.asarray(states.valid)[i]), int(np.asarray(states.filled)[i])
    if not n:
        return kinematics_cdr(ns, int(frame_index), states.names, {}, states.floor_y, True,
                              valid, filled)
    rows = kin_rows(len(KIN_ARRAYS), n)
    v = rows[:, 1:]
    v[0:2] = states.proximal[i].T
    v[2:4] = states.distal[i].T
    v[4:6] = states.com[i].T
    v[6] = states.angle[i]
    v[7:9] = states.com_vel[i].T
    v[9] = states.omega[i]
    v[10:12] = states.com_acc[i].T
    v[12] = states.alpha[i]
    return kinematics_rows_cdr(ns, int(frame_index), states.names, rows, states.floor_y, True,
                               valid, filled)


# ----------------------------------------------------------------------------- gait
def contact_to_msg(t: float, contact: ContactState, frame_index: int):
    from loadcarriage_ros.msg import GaitPhase
    msg = GaitPhase()
    set_header(msg.header, t)
    msg.frame = int(frame_index)
    msg.stance_right = bool(contact.stance[0, 0])
    msg.stance_left = bool(contact.stance[0, 1])
    msg.ds_progress = float(contact.ds_progress[0])
    msg.leading = int(contact.leading[0])
    msg.ds_duration = float(contact.ds_duration[0])
    return msg


def contact_from_msg(msg) -> ContactState:
    return ContactState(stance=np.array([[msg.stance_right, msg.stance_left]], bool),
                        ds_progress=np.array([msg.ds_progress], float),
                        leading=np.array([msg.leading], int),
                        ds_duration=np.array([msg.ds_duration], float))


def event_to_msg(ev, frame_index: int):
    from loadcarriage_ros.msg import GaitEvent
    msg = GaitEvent()
    set_header(msg.header, ev.t)
    msg.type = GaitEvent.HEEL_STRIKE if ev.kind == "HS" else GaitEvent.TOE_OFF
    msg.foot = FOOT_NAMES[0] if ev.foot == "r" else FOOT_NAMES[1]
    msg.frame = int(frame_index)
    return msg


def event_from_msg(msg):
    """A GaitEvent message as the core's GaitEvent (foot None when it names neither foot)."""
    from loadcarriage_ros.msg import GaitEvent as GaitEventMsg

    from ..core.gait import GaitEvent
    foot = {FOOT_NAMES[0]: "r", FOOT_NAMES[1]: "l"}.get(msg.foot)
    kind = "HS" if msg.type == GaitEventMsg.HEEL_STRIKE else "TO"
    return GaitEvent(from_time(msg.header.stamp), int(msg.frame), foot, kind)


# ----------------------------------------------------------------------------- pack
def pack_to_msgs(sample, straps, frame_index: int):
    """(PackState, WrenchStamped in the REP-103 lab frame, StrapForces) of one PackSample."""
    from geometry_msgs.msg import WrenchStamped
    from loadcarriage_ros.msg import PackState, StrapForces
    t = sample.t
    st = PackState()
    set_header(st.header, t)
    st.frame = int(frame_index)
    st.u, st.u_dot, st.u_ddot = float(sample.u), float(sample.ud), float(sample.udd)
    if hasattr(st, "u_rel"):
        st.u_rel = float(sample.u_rel)
    if hasattr(st, "sag"):      # issue 16: sag, position along the trunk, travel flags
        st.sag, st.position = float(sample.sag), float(sample.position)
        st.travel_flags = int(sample.flags)
    st.force_normal, st.force_tangential = float(sample.F_xp), float(sample.F_yp)
    st.moment = float(sample.M_zp)
    com = sample.com if sample.com is not None else (math.nan, math.nan)
    st.pack_com_x, st.pack_com_y = float(com[0]), float(com[1])

    fx, fy = (float(v) for v in np.asarray(sample.wrench.force).reshape(2))
    mz = float(np.asarray(sample.wrench.moment).reshape(-1)[0])
    w = WrenchStamped()
    set_header(w.header, t, LAB_FRAME)
    w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = sagittal_to_lab_vector(fx, fy)
    w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z = sagittal_to_lab_moment(mz)

    sf = StrapForces()
    set_header(sf.header, t)
    sf.frame = int(frame_index)
    sf.shoulder_normal, sf.hip_normal = (float(v) for v in straps.normal[0])
    sf.shoulder_tangential, sf.hip_tangential = (float(v) for v in straps.tangential[0])
    sf.resultant_x, sf.resultant_y, sf.resultant_moment = fx, fy, mz
    return st, w, sf


def wrench_from_msg(msg):
    """A WrenchStamped (REP-103 lab frame) as the sagittal (force (1,2), moment (1,)) on the trunk."""
    from ..core.types import BodyWrench
    f, tq = msg.wrench.force, msg.wrench.torque
    return BodyWrench(segment="trunk", force=np.array([[f.x, f.z]]), moment=np.array([-tq.y]))


# ----------------------------------------------------------------------------- inverse dynamics
def id_to_msgs(res, t: float, frame_index: int, contact: ContactState):
    """(GroundReaction right, GroundReaction left, JointLoads) of one frame of an IDResult."""
    from loadcarriage_ros.msg import GroundReaction, JointLoads
    out = []
    for f, name in enumerate(FOOT_NAMES):
        g = GroundReaction()
        set_header(g.header, t)
        g.frame = int(frame_index)
        g.foot = name
        g.in_contact = bool(contact.stance[0, f])
        g.force_x, g.force_y = (float(v) for v in res.ground_force[0, f])
        g.cop_x, g.cop_y = (float(v) for v in res.cop[0, f])
        g.moment_ankle = float(res.ground_moment[0, f])
        g.ds_progress = float(contact.ds_progress[0])
        out.append(g)
    j = JointLoads()
    set_header(j.header, t)
    j.frame = int(frame_index)
    j.names = list(res.joint_names)
    j.force_x, j.force_y = _darr(res.joint_force[0, :, 0]), _darr(res.joint_force[0, :, 1])
    j.moment = _darr(res.joint_moment[0])
    j.power = _darr(res.joint_power[0])
    j.residual_force_x, j.residual_force_y = (float(v) for v in res.residual_force[0])
    j.residual_moment = float(res.residual_moment[0])
    out.append(j)
    return tuple(out)


def joint_power_from_msg(msg) -> tuple[float, np.ndarray]:
    return from_time(msg.header.stamp), _np(msg.power).copy()


# ----------------------------------------------------------------------------- energetics
def cycle_to_msg(cycle, index: int, joint_names):
    from loadcarriage_ros.msg import GaitCycleEnergetics
    m = GaitCycleEnergetics()
    set_header(m.header, cycle.end)
    m.cycle = int(index)
    m.start, m.end = to_time(cycle.start), to_time(cycle.end)
    m.joints = list(joint_names)
    m.mee = _darr(cycle.mee)
    m.positive_work = _darr(cycle.positive)
    m.negative_work = _darr(cycle.negative)
    m.mee_total = float(cycle.total)
    return m


# ----------------------------------------------------------------------------- flat messages as CDR
# The graph's small per-frame messages (GaitPhase, PackState, WrenchStamped, StrapForces,
# GroundReaction, JointLoads) have a layout that is fixed for a stream once its strings are
# (frame_id, foot, joint names): a node compiles it once (``CdrLayout``) and then writes a
# message with one struct.pack per run of numbers between constant strings, instead of
# constructing an rclpy message, setting ~12 properties and letting rclpy convert it
# (test/test_convert_cdr.py checks every writer bit for bit against rclpy's serialize_message).
_SIZE = {"I": 4, "i": 4, "d": 8, "f": 4, "?": 1, "b": 1, "B": 1}


class CdrLayout:
    """A compiled CDR layout (little endian, XCDR1 as rmw writes it: each primitive aligned to
    its size from the payload start, which is after the 4-byte encapsulation header).

    ``items``: ``("stamp",)`` (int32 sec, uint32 nanosec), ``("str", text)`` (a constant
    string), ``("strseq", texts)`` (a constant string[]), ``("f64seq", n)`` (a float64[] of n
    values), ``("count", n)`` (the constant length of a sequence of messages whose items
    follow), or a struct code of one primitive (``"I"``, ``"i"``, ``"d"``, ``"?"``, ``"b"``,
    ``"B"``). ``pack(values)`` takes the values of the non-constant items in order (a stamp
    is two values, an ``f64seq`` n) and returns the message's bytes."""

    __slots__ = ("parts", "counts", "total", "consts", "one", "order")

    def __init__(self, items):
        parts: list = []            # bytes (constant) or struct.Struct (values)
        counts: list = []
        const = bytearray(_CDR_LE)
        fmt = ""
        nvals = 0
        off = 0                     # payload offset (bytes after the encapsulation)

        def pad(n: int) -> int:
            return -off % n

        def flush_fmt():
            nonlocal fmt, nvals
            if fmt:
                parts.append(struct.Struct("<" + fmt))
                counts.append(nvals)
                fmt, nvals = "", 0

        def flush_const():
            nonlocal const
            if const:
                parts.append(bytes(const))
                counts.append(0)
                const = bytearray()

        def add_const(b: bytes):
            nonlocal off
            flush_fmt()
            const.extend(b)
            off += len(b)

        def add_var(code: str, n: int = 1):
            nonlocal fmt, nvals, off
            p = pad(_SIZE[code])
            if p:
                if fmt:
                    fmt += f"{p}x"
                    off += p
                else:
                    add_const(b"\x00" * p)
            flush_const()
            fmt += code * n if n < 4 else f"{n}{code}"
            nvals += n
            off += _SIZE[code] * n

        def string(text: str):
            b = text.encode()
            add_const(b"\x00" * pad(4) + _U32.pack(len(b) + 1) + b + b"\x00")

        for it in items:
            kind = it[0] if isinstance(it, tuple) else it
            if kind == "stamp":
                add_var("i")
                add_var("I")
            elif kind == "str":
                string(it[1])
            elif kind == "strseq":
                add_const(b"\x00" * pad(4) + _U32.pack(len(it[1])))
                for text in it[1]:
                    string(text)
            elif kind == "count":                        # a constant sequence length
                add_const(b"\x00" * pad(4) + _U32.pack(int(it[1])))
            elif kind == "f64seq":
                add_const(b"\x00" * pad(4) + _U32.pack(int(it[1])))
                if it[1]:
                    add_var("d", int(it[1]))
            elif kind in _SIZE:
                add_var(kind)
            else:
                raise ValueError(f"CdrLayout: unknown item {it!r}")
        flush_fmt()
        flush_const()
        self.parts, self.counts = tuple(parts), tuple(counts)
        self.total = sum(counts)
        # the whole message as ONE Struct: each constant run a "<n>s" field, its bytes taken
        # from ``consts`` appended after the values; ``order`` picks the Struct's arguments
        # from values + consts (operator.itemgetter: one C call, no loop over the parts)
        fmt, order, consts = "<", [], []
        i = 0
        for part, n in zip(self.parts, self.counts):
            if n:
                fmt += part.format[1:]
                order += range(i, i + n)
                i += n
            else:
                fmt += f"{len(part)}s"
                order.append(-1 - len(consts))
                consts.append(part)
        self.consts = tuple(consts)
        order = [j if j >= 0 else self.total + (-1 - j) for j in order]
        self.one = struct.Struct(fmt)
        self.order = operator.itemgetter(*order) if len(order) > 1 else \
            (lambda src, _j=order[0]: (src[_j],))

    def pack(self, values) -> bytes:
        if len(values) != self.total:
            raise ValueError(f"CdrLayout.pack: {len(values)} values, the layout takes "
                             f"{self.total}")
        return self.one.pack(*self.order(tuple(values) + self.consts))


def _sec_nsec(t: float) -> tuple[int, int]:
    return divmod(stamp_ns(t), 1_000_000_000)


_layouts: dict = {}


def _layout(key, items_fn) -> CdrLayout:
    hit = _layouts.get(key)
    if hit is None:
        if len(_layouts) > 256:                 # bounded (a stream has a few keys)
            _layouts.pop(next(iter(_layouts)))
        hit = _layouts[key] = CdrLayout(items_fn())
    return hit


def contact_to_cdr(t: float, contact: ContactState, frame_index: int,
                   frame_id: str = SAGITTAL_FRAME) -> bytes:
    """contact_to_msg (GaitPhase) as CDR bytes."""
    lay = _layout(("GaitPhase", frame_id), lambda: (
        "stamp", ("str", frame_id), "I", "?", "?", "d", "b", "d"))
    return lay.pack((*_sec_nsec(t), int(frame_index), bool(contact.stance[0, 0]),
                     bool(contact.stance[0, 1]), float(contact.ds_progress[0]),
                     int(contact.leading[0]), float(contact.ds_duration[0])))


def pack_to_cdr(sample, straps, frame_index: int, wrench_frame: str = LAB_FRAME,
                frame_id: str = SAGITTAL_FRAME) -> tuple[bytes, bytes, bytes]:
    """pack_to_msgs (PackState, WrenchStamped in the REP-103 lab frame with header frame_id
    ``wrench_frame``, StrapForces) as CDR bytes."""
    sec, nsec = _sec_nsec(sample.t)
    k = int(frame_index)
    com = sample.com if sample.com is not None else (math.nan, math.nan)
    st = _layout(("PackState", frame_id), lambda: (
        "stamp", ("str", frame_id), "I", "d", "d", "d", "d", "B", "d", "d", "d", "d", "d", "d",
        "d")).pack((sec, nsec, k, float(sample.u), float(sample.u_rel), float(sample.sag),
                    float(sample.position), int(sample.flags), float(sample.ud),
                    float(sample.udd), float(sample.F_xp), float(sample.F_yp),
                    float(sample.M_zp), float(com[0]), float(com[1])))
    fx, fy = (float(v) for v in np.asarray(sample.wrench.force).reshape(2))
    mz = float(np.asarray(sample.wrench.moment).reshape(-1)[0])
    w = wrench_stamped_cdr(sec, nsec, wrench_frame, sagittal_to_lab_vector(fx, fy),
                           sagittal_to_lab_moment(mz))
    (sn, hn), (stg, htg) = straps.normal[0], straps.tangential[0]
    sf = _layout(("StrapForces", frame_id), lambda: (
        "stamp", ("str", frame_id), "I", "d", "d", "d", "d", "d", "d", "d")).pack(
        (sec, nsec, k, float(sn), float(stg), float(hn), float(htg), fx, fy, mz))
    return st, w, sf


def id_to_cdr(res, t: float, frame_index: int, contact: ContactState,
              frame_id: str = SAGITTAL_FRAME) -> tuple[bytes, bytes, bytes]:
    """id_to_msgs (GroundReaction right, GroundReaction left, JointLoads) as CDR bytes."""
    sec, nsec = _sec_nsec(t)
    k = int(frame_index)
    out = []
    dsp = float(contact.ds_progress[0])
    for f, name in enumerate(FOOT_NAMES):
        gf, cop = res.ground_force[0, f], res.cop[0, f]
        out.append(_layout(("GroundReaction", frame_id, name), lambda name=name: (
            "stamp", ("str", frame_id), "I", ("str", name), "?", "d", "d", "d", "d", "d",
            "d")).pack((sec, nsec, k, bool(contact.stance[0, f]), float(gf[0]), float(gf[1]),
                        float(cop[0]), float(cop[1]), float(res.ground_moment[0, f]), dsp)))
    names = tuple(res.joint_names)
    J = len(names)
    jf = res.joint_force[0]
    lay = _layout(("JointLoads", frame_id, names), lambda: (
        "stamp", ("str", frame_id), "I", ("strseq", names), ("f64seq", J), ("f64seq", J),
        ("f64seq", J), ("f64seq", J), "d", "d", "d"))
    rf = res.residual_force[0]
    out.append(lay.pack((sec, nsec, k, *jf[:, 0].tolist(), *jf[:, 1].tolist(),
                         *res.joint_moment[0].tolist(), *res.joint_power[0].tolist(),
                         float(rf[0]), float(rf[1]), float(res.residual_moment[0]))))
    return tuple(out)


def wrench_stamped_cdr(sec: int, nsec: int, frame_id: str, force, torque) -> bytes:
    """A geometry_msgs/WrenchStamped as CDR bytes (force, torque: 3 floats each, lab axes)."""
    return _layout(("WrenchStamped", frame_id), lambda: (
        "stamp", ("str", frame_id), "d", "d", "d", "d", "d", "d")).pack(
        (sec, nsec, *force, *torque))


def tf_message_cdr(sec: int, nsec: int, transforms) -> bytes:
    """A tf2_msgs/TFMessage as CDR bytes: ``transforms`` a sequence of (parent, child, x, y,
    z, qx, qy, qz, qw), every TransformStamped stamped (sec, nsec). The layout is compiled
    once per list of (parent, child) (a stream has one or a few)."""
    frames = tuple((p, c) for p, c, *_ in transforms)

    def items():
        out = [("count", len(frames))]
        for parent, child in frames:
            out += ["stamp", ("str", parent), ("str", child)] + ["d"] * 7
        return out
    values = []
    for _p, _c, *v in transforms:
        values += (sec, nsec, *v)
    return _layout(("TFMessage", frames), items).pack(values)


def _marker_items(k):
    """CdrLayout items of one visualization_msgs/Marker (Jazzy) from its constant part ``k``
    (frame_id, ns, number of points, texture_resource, texture frame_id and format, text,
    mesh_resource, mesh filename); colors, uv_coordinates and the texture and mesh data
    empty."""
    frame_id, ns, npts, tex_res, tex_fid, tex_fmt, text, mesh_res, mesh_fn = k
    out = ["stamp", ("str", frame_id), ("str", ns), "i", "i", "i"] + ["d"] * 10 + ["f"] * 4 + [
        "i", "I", "?", ("count", npts)] + ["d"] * (3 * npts) + [
        ("count", 0), ("str", tex_res), "stamp", ("str", tex_fid), ("str", tex_fmt),
        ("count", 0), ("count", 0), ("str", text), ("str", mesh_res), ("str", mesh_fn),
        ("count", 0), "?"]
    return out


def marker_array_cdr(markers) -> bytes | None:
    """A visualization_msgs/MarkerArray of filled Marker messages as CDR bytes, read from
    their fields; None when a marker uses what this writer leaves out (per-point colors, uv
    coordinates, texture or mesh data), so the caller publishes the message instead."""
    rows = []
    for m in markers:
        if m.colors or m.uv_coordinates or m.texture.data or m.mesh_file.data:
            return None
        tex = m.texture
        pts = m.points
        key = (m.header.frame_id, m.ns, len(pts), m.texture_resource, tex.header.frame_id,
               tex.format, m.text, m.mesh_resource, m.mesh_file.filename)
        st, p, o, sc, c, lt = (m.header.stamp, m.pose.position, m.pose.orientation, m.scale,
                               m.color, m.lifetime)
        values = [st.sec, st.nanosec, m.id, m.type, m.action, p.x, p.y, p.z, o.x, o.y, o.z,
                  o.w, sc.x, sc.y, sc.z, c.r, c.g, c.b, c.a, lt.sec, lt.nanosec,
                  m.frame_locked]
        for q in pts:
            values += (q.x, q.y, q.z)
        values += (tex.header.stamp.sec, tex.header.stamp.nanosec,
                   m.mesh_use_embedded_materials)
        rows.append((key, values))
    return marker_rows_cdr(rows)


def marker_row(frame_id: str, ns: str, sec: int, nsec: int, mid: int, mtype: int, action: int,
               position, orientation, scale, color, points=()) -> tuple:
    """One Marker of ``marker_rows_cdr`` from plain values (no texture, mesh, text, per-point
    colors; lifetime 0, not frame-locked): what a visualization_msgs/Marker with these fields
    and the others at their defaults serialises to. ``points``: (x, y, z) tuples."""
    values = [sec, nsec, mid, mtype, action, *position, *orientation, *scale, *color, 0, 0,
              False]
    for q in points:
        values += q
    values += (0, 0, False)
    return (frame_id, ns, len(points), "", "", "", "", "", ""), values


def marker_rows_cdr(rows) -> bytes:
    """A MarkerArray as CDR bytes from (constant key, values) rows (``marker_row``, or read
    from Marker messages by ``marker_array_cdr``); the layout is compiled once per list of
    keys (a stream has a few: the markers drawn and their point counts)."""
    key = tuple(k for k, _ in rows)
    values = []
    for _, v in rows:
        values += v

    def items():
        out = [("count", len(key))]
        for k in key:
            out += _marker_items(k)
        return out
    return _layout(("MarkerArray", key), items).pack(values)


# ----------------------------------------------------------------------------- flat messages read
# The same messages received as their CDR bytes (a raw subscription) and read into a light
# read-only view with the message's field names, instead of rclpy building a message object
# (a constructor and ~12 property calls a message, a Header and a Time each). A stream's strings
# (frame_id, foot, joint names) are constant, so the first message of a stream compiles its
# layout (``_FlatLayout``: where each run of numbers sits, which bytes are constant) and the
# next are read with one ``struct.unpack_from`` per run after a comparison of the constant
# bytes; anything else (other strings, lengths, padding) is parsed field by field with bounds
# checks. test/test_convert_cdr.py reads rclpy's serialisation of every message this way and
# compares each field, bit for bit, with rclpy's own deserialisation, and refuses truncated
# bytes (DataError, never a number read past the end).
#: per message type: its fields in message order, (name, code); codes: "stamp" (the header's
#: builtin_interfaces/Time), "str" (string), "strseq" (string[]), "f64seq" (float64[]), or a
#: struct code of one primitive. ``header.frame_id`` is the string after the stamp.
FLAT_SCHEMAS = {
    "GaitPhase": (("stamp", "stamp"), ("frame_id", "str"), ("frame", "I"),
                  ("stance_right", "?"), ("stance_left", "?"), ("ds_progress", "d"),
                  ("leading", "b"), ("ds_duration", "d")),
    "PackState": (("stamp", "stamp"), ("frame_id", "str"), ("frame", "I"), ("u", "d"),
                  ("u_rel", "d"), ("sag", "d"), ("position", "d"), ("travel_flags", "B"),
                  ("u_dot", "d"), ("u_ddot", "d"), ("force_normal", "d"),
                  ("force_tangential", "d"), ("moment", "d"), ("pack_com_x", "d"),
                  ("pack_com_y", "d")),
    "StrapForces": (("stamp", "stamp"), ("frame_id", "str"), ("frame", "I"),
                    ("shoulder_normal", "d"), ("shoulder_tangential", "d"), ("hip_normal", "d"),
                    ("hip_tangential", "d"), ("resultant_x", "d"), ("resultant_y", "d"),
                    ("resultant_moment", "d")),
    "GroundReaction": (("stamp", "stamp"), ("frame_id", "str"), ("frame", "I"), ("foot", "str"),
                       ("in_contact", "?"), ("force_x", "d"), ("force_y", "d"), ("cop_x", "d"),
                       ("cop_y", "d"), ("moment_ankle", "d"), ("ds_progress", "d")),
    "JointLoads": (("stamp", "stamp"), ("frame_id", "str"), ("frame", "I"), ("names", "strseq"),
                   ("force_x", "f64seq"), ("force_y", "f64seq"), ("moment", "f64seq"),
                   ("power", "f64seq"), ("residual_force_x", "d"), ("residual_force_y", "d"),
                   ("residual_moment", "d")),
    # geometry_msgs/WrenchStamped: wrench.force.{x,y,z}, wrench.torque.{x,y,z}
    "WrenchStamped": (("stamp", "stamp"), ("frame_id", "str"), ("force_x", "d"),
                      ("force_y", "d"), ("force_z", "d"), ("torque_x", "d"), ("torque_y", "d"),
                      ("torque_z", "d")),
}
#: the message module each flat type comes from (a raw subscription of another package's type
#: of the same name is not read this way)
_FLAT_PACKAGES = {"WrenchStamped": "geometry_msgs"}


class _Vector3:
    __slots__ = ("x", "y", "z")

    def __init__(self, x: float, y: float, z: float):
        self.x, self.y, self.z = x, y, z


class _Wrench:
    __slots__ = ("force", "torque")

    def __init__(self, force, torque):
        self.force, self.torque = force, torque


def _view_class(type_name: str, schema):
    names = ["header", "sec", "nanosec"] + [n for n, c in schema if n != "stamp"]
    if type_name == "WrenchStamped":
        names.append("wrench")
    return type(f"{type_name}View", (), {"__slots__": tuple(names), "__doc__":
                f"A received {type_name} read from its CDR (convert.FlatReader): the message's "
                "field names, float64[] fields as read-only float64 arrays, string[] as a list."})


class _FlatLayout:
    """Where the fields of one message of a stream sit: ``consts`` (offset, bytes) that must
    match (encapsulation, string lengths and texts, sequence lengths), ``runs`` (offset,
    Struct, field names) of numbers, ``arrays`` (offset, count, field) of float64[], the
    strings' values, and the length the message needs (``end``)."""

    __slots__ = ("consts", "runs", "arrays", "strings", "end")


class FlatReader:
    """Reads one FLAT_SCHEMAS message type from its CDR (little-endian plain CDR, XCDR1 as
    rmw writes it) into a view (``read``). The layout compiled from the last stream's first
    message is reused while its constant bytes match and the buffer is long enough; otherwise
    the message is parsed field by field (and its layout kept for the next). Bytes in another
    encapsulation are deserialised by rclpy and returned as its message (same field names).
    Malformed or truncated bytes raise DataError."""

    def __init__(self, type_name: str, msg_type=None):
        self.type_name = type_name
        self.schema = FLAT_SCHEMAS[type_name]
        self.msg_type = msg_type
        self.view_class = _view_class(type_name, self.schema)
        self.layout: _FlatLayout | None = None

    def _error(self, data, why: str):
        from ..core.errors import DataError
        return DataError(f"{self.type_name}: malformed CDR ({len(data)} bytes): {why}")

    def _compile(self, data) -> _FlatLayout:
        """Parse ``data`` field by field (bounds checked) into a layout."""
        n = len(data)
        if n < 4 or bytes(data[:2]) != _CDR_LE[:2]:
            raise self._error(data, "not little-endian plain CDR")
        lay = _FlatLayout()
        consts, runs, arrays, strings = [(0, bytes(data[:2]))], [], [], {}
        o = 4
        run_at, fmt, run_names = None, "", []

        def end_run():
            nonlocal run_at, fmt, run_names
            if fmt:
                runs.append((run_at, struct.Struct("<" + fmt), tuple(run_names)))
            run_at, fmt, run_names = None, "", []

        def need(k: int, what: str):
            if o + k > n:
                raise self._error(data, f"{what} at byte {o} runs past the end")

        def u32(what: str) -> int:
            nonlocal o
            o += -(o - 4) % 4
            need(4, what)
            v = _U32.unpack_from(data, o)[0]
            o += 4
            return v

        def text(what: str) -> str:
            nonlocal o
            start = o
            k = u32(what)
            if k == 0:
                raise self._error(data, f"{what}: string length 0 at byte {o - 4}")
            need(k, what)
            if data[o + k - 1] != 0:
                raise self._error(data, f"{what}: string not NUL-terminated")
            try:
                s = bytes(data[o:o + k - 1]).decode()
            except UnicodeDecodeError as exc:
                raise self._error(data, f"{what}: {exc}") from None
            o += k
            consts.append((start, bytes(data[start:o])))
            return s

        for name, code in self.schema:
            if code == "stamp":
                code_fmt, names_ = "iI", ("sec", "nanosec")
                size, align = 8, 4
            elif code in ("str", "strseq", "f64seq"):
                end_run()
                if code == "str":
                    strings[name] = text(name)
                elif code == "strseq":
                    start = o
                    count = u32(name)
                    if count > n:
                        raise self._error(data, f"{name}: {count} strings")
                    consts.append((start, bytes(data[start:o])))
                    strings[name] = tuple(text(f"{name}[{i}]") for i in range(count))
                else:
                    start = o
                    count = u32(name)
                    consts.append((start, bytes(data[start:o])))
                    if count:
                        o += -(o - 4) % 8
                    need(8 * count, name)
                    arrays.append((o, count, name))
                    o += 8 * count
                continue
            else:
                code_fmt, names_ = code, (name,)
                size = align = _SIZE[code]
            p = -(o - 4) % align
            if run_at is None:
                o += p
                run_at = o
            elif p:
                fmt += f"{p}x"
                o += p
            need(size, name)
            fmt += code_fmt
            run_names += names_
            o += size
        end_run()
        # the constant bytes of adjacent strings and lengths as one run each (their alignment
        # padding included: our writers zero it; bytes with other padding are parsed again)
        merged: list = []
        for at, b in consts:
            if merged and merged[-1][0] + len(merged[-1][1]) == at:
                merged[-1] = (merged[-1][0], merged[-1][1] + b)
            else:
                merged.append((at, b))
        lay.consts, lay.runs, lay.arrays, lay.end = tuple(merged), tuple(runs), tuple(arrays), o
        lay.strings = tuple(strings.items())
        return lay

    def _matches(self, lay: _FlatLayout, data) -> bool:
        if len(data) < lay.end:
            return False
        for at, b in lay.consts:
            if data[at:at + len(b)] != b:
                return False
        return True

    def read(self, data):
        lay = self.layout
        if lay is None or not self._matches(lay, data):
            if bytes(data[:2]) != _CDR_LE[:2] and len(data) >= 4 and self.msg_type is not None:
                from rclpy.serialization import deserialize_message
                try:
                    return deserialize_message(bytes(data), self.msg_type)
                except Exception as exc:         # noqa: BLE001 - rclpy's own error types
                    raise self._error(data, str(exc)) from None
            lay = self.layout = self._compile(data)
        v = self.view_class()
        for k, x in lay.strings:
            setattr(v, k, list(x) if isinstance(x, tuple) else x)   # string[]: a list
        for at, st, names in lay.runs:
            for k, x in zip(names, st.unpack_from(data, at)):
                setattr(v, k, x)
        for at, count, name in lay.arrays:
            setattr(v, name, np.frombuffer(data, "<f8", count=count, offset=at))
        v.header = _Header(_Stamp(v.sec, v.nanosec), v.frame_id)
        if self.type_name == "WrenchStamped":
            v.wrench = _Wrench(_Vector3(v.force_x, v.force_y, v.force_z),
                               _Vector3(v.torque_x, v.torque_y, v.torque_z))
        return v


def flat_reader(msg_type) -> FlatReader | None:
    """A FlatReader for a message class of FLAT_SCHEMAS (None for any other type)."""
    name = getattr(msg_type, "__name__", "")
    pkg = _FLAT_PACKAGES.get(name, "loadcarriage_ros")
    if name in FLAT_SCHEMAS and getattr(msg_type, "__module__", "").startswith(pkg + ".msg"):
        return FlatReader(name, msg_type)
    return None
