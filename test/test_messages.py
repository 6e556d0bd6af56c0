"""The package's message types: their definitions, a real DDS round trip between two processes,
and CDR bytes identical between rclpy and rosbags (what the recorder and bag reader rely on)."""

from __future__ import annotations

import json
import math
import os
import random
import re
import subprocess
import sys
import time
import uuid

import pytest

from pathlib import Path

from loadcarriage_ros.ros.selftest_samples import cdr_layout

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]
MSG_DIR = REPO / "msg"

MSG_FILES = sorted(MSG_DIR.glob("*.msg"))

D, S, U32, U8, B = "double", "string", "uint32", "uint8", "boolean"
SD, SS = "sequence<double>", "sequence<string>"
HEADER = {"header": "std_msgs/Header"}
#: The interface other modules program against: required fields and their ROS types.
REQUIRED = {
    "SegmentKinematics": {
        **HEADER, "frame": U32, "names": SS,
        **{f: SD for f in ("proximal_x", "proximal_y", "distal_x", "distal_y", "com_x", "com_y",
                           "angle", "com_vx", "com_vy", "omega", "com_ax", "com_ay", "alpha")},
        "floor_y": D, "valid": B, "filled": U32,
    },
    "PackState": {
        **HEADER, "frame": U32,
        **{f: D for f in ("u", "u_dot", "u_ddot", "force_normal", "force_tangential", "moment",
                          "pack_com_x", "pack_com_y")},
    },
    "StrapForces": {
        **HEADER, "frame": U32,
        **{f: D for f in ("shoulder_normal", "shoulder_tangential", "hip_normal",
                          "hip_tangential", "resultant_x", "resultant_y", "resultant_moment")},
    },
    "GroundReaction": {
        **HEADER, "frame": U32, "foot": S, "in_contact": B,
        **{f: D for f in ("force_x", "force_y", "cop_x", "cop_y", "moment_ankle", "ds_progress")},
    },
    "JointLoads": {
        **HEADER, "frame": U32, "names": SS,
        **{f: SD for f in ("force_x", "force_y", "moment", "power")},
        **{f: D for f in ("residual_force_x", "residual_force_y", "residual_moment")},
    },
    "GaitEvent": {**HEADER, "type": U8, "foot": S, "frame": U32},
    "GaitCycleEnergetics": {
        **HEADER, "cycle": U32, "start": "builtin_interfaces/Time", "end": "builtin_interfaces/Time",
        "joints": SS, "mee": SD, "positive_work": SD, "negative_work": SD, "mee_total": D,
    },
}


def _field_lines(path):
    """(type, name) of every field line of a .msg file (constants and comments left out)."""
    out = []
    for line in path.read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        ftype, rest = line.split(None, 1)
        if "=" in rest:  # constant
            continue
        out.append((ftype, rest.split()[0]))
    return out


MSG_NAMES = [p.stem for p in MSG_FILES]


def test_msg_folder_holds_the_documented_messages():
    missing = set(REQUIRED) - set(MSG_NAMES)
    assert not missing, f"msg/ lacks {sorted(missing)}"


@pytest.mark.parametrize("path", MSG_FILES, ids=lambda p: p.stem)
def test_every_message_starts_with_a_header(path):
    fields = _field_lines(path)
    assert fields and fields[0] == ("std_msgs/Header", "header"), f"{path.name}: {fields[:1]}"


@pytest.mark.parametrize("name", sorted(REQUIRED))
def test_generated_type_has_the_required_fields(ros, name):
    from loadcarriage_ros.ros.selftest_samples import package_message_types

    types = package_message_types()
    assert name in types, f"loadcarriage_ros.msg.{name} not generated; have {sorted(types)}"
    have = types[name].get_fields_and_field_types()
    missing = {f: t for f, t in REQUIRED[name].items() if have.get(f) != t}
    assert not missing, f"{name}: fields missing or of another type: {missing}; have {have}"


@pytest.mark.parametrize("name", MSG_NAMES)
def test_generated_type_has_the_msg_file_fields_in_order(ros, name):
    from loadcarriage_ros.ros.selftest_samples import package_message_types

    have = package_message_types()[name].get_fields_and_field_types()
    assert [n for _, n in _field_lines(MSG_DIR / f"{name}.msg")] == list(have)


def test_generated_types_match_msg_files(ros):
    from loadcarriage_ros.ros.selftest_samples import package_message_types

    assert set(package_message_types()) == {p.stem for p in MSG_FILES}


def test_gait_event_constants(ros):
    from loadcarriage_ros.msg import GaitEvent

    assert (GaitEvent.HEEL_STRIKE, GaitEvent.TOE_OFF) == (0, 1)


# ---------------------------------------------------------------------------------------------
# CDR layout. rclpy's serialize_message (Fast CDR) leaves the alignment padding bytes
# uninitialised (they carry whatever was in memory: two serializations of one message can
# differ there), while rosbags writes zeros. Byte comparisons therefore mask the padding,
# whose offsets cdr_layout() computes from the CDR rules, independently of both libraries.

def assert_same_cdr(msg, a: bytes, b: bytes, what: str) -> int:
    """``a`` and ``b`` both start with the CDR of ``msg`` (equal outside the padding); returns
    its length. rclpy's serialize_message may return MORE bytes than that: with an empty
    sequence of 8-byte items its size estimate counts alignment the writer never emits, and the
    buffer keeps that junk tail (DDS payloads and raw subscriptions carry the exact length)."""
    pad, length = cdr_layout(msg)
    assert len(a) >= length and len(b) >= length, (
        f"{what}: lengths {len(a)}, {len(b)}, shorter than the {length} the layout needs")
    diff = [k for k in range(length) if k not in pad and a[k] != b[k]]
    assert not diff, f"{what}: CDR differs outside padding at offsets {diff[:8]}"
    return length


# ---------------------------------------------------------------------------------------------
# Samples: varied values from each type's introspection; sequences of 13 (the segments), 1 and 0
# (the optional derivative arrays are empty when not computed), one NaN ds_progress.

def _samples():
    from loadcarriage_ros.ros.selftest_samples import fill_message, package_message_types

    rng = random.Random(20050101)
    out = {}
    for name, cls in package_message_types().items():
        msgs = [fill_message(cls, rng, n=13), fill_message(cls, rng, n=1), fill_message(cls, rng, n=0)]
        if name == "GroundReaction":
            msgs[0].ds_progress = math.nan
            msgs[1].ds_progress = 0.25
        if name == "SegmentKinematics":
            for f in ("com_vx", "com_vy", "omega", "com_ax", "com_ay", "alpha"):
                setattr(msgs[1], f, [])  # optional arrays not computed
        out[f"loadcarriage_ros/msg/{name}"] = msgs
    return out


@pytest.fixture(scope="module")
def exchange(ros):
    """Publish every sample from this process; receive them in another process (real DDS)."""
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message

    samples = _samples()
    prefix = f"/loadcarriage_test_{uuid.uuid4().hex[:8]}"
    topics = {t: f"{prefix}/{t.split('/')[-1].lower()}" for t in samples}
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("loadcarriage_test_publisher", context=context)
        pubs = []
        for tname, msgs in samples.items():
            qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
            pub = node.create_publisher(type(msgs[0]), topics[tname], qos)
            for m in msgs:  # kept for the late-joining subscriber (transient local)
                pub.publish(m)
            pubs.append(pub)
        spec = {"timeout": 30.0, "topics": [
            {"type": t, "topic": topics[t], "count": len(m)} for t, m in samples.items()]}
        t0 = time.monotonic()
        proc = subprocess.run(
            [sys.executable, str(REPO / "test" / "ros_peer.py"), json.dumps(spec)],
            capture_output=True, text=True, timeout=90, cwd=REPO, env=os.environ.copy())
        elapsed = time.monotonic() - t0
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    lines = [json.loads(x) for x in proc.stdout.splitlines() if x.startswith("{")]
    received, raw = {}, {}
    for line in lines:
        if "fields" in line:
            received.setdefault(line["type"], []).append(line)
        elif "raw" in line:
            raw.setdefault(line["type"], []).append(line["raw"])
    sent_cdr = {t: [serialize_message(m).hex() for m in msgs] for t, msgs in samples.items()}
    return {"samples": samples, "received": received, "raw": raw, "proc": proc,
            "elapsed": elapsed, "sent_cdr": sent_cdr}


def exchange_bytes(exchange, tname, i):
    return bytes.fromhex(exchange["sent_cdr"][tname][i])


@pytest.mark.parametrize("name", MSG_NAMES)
def test_received_intact_in_another_process(exchange, typestore, name):
    from loadcarriage_ros.ros.selftest_samples import diff_plain, to_plain

    tname = f"loadcarriage_ros/msg/{name}"
    proc = exchange["proc"]
    assert proc.returncode == 0, (
        f"receiver process exit {proc.returncode} after {exchange['elapsed']:.1f} s\n"
        f"stdout tail: {proc.stdout[-2000:]}\nstderr tail: {proc.stderr[-2000:]}")
    sent = exchange["samples"][tname]
    got = exchange["received"].get(tname, [])
    assert len(got) == len(sent), f"{tname}: received {len(got)} of {len(sent)}"
    assert len(exchange["raw"].get(tname, [])) == len(sent), f"{tname}: raw copies missing"
    for i, (msg, line) in enumerate(zip(sent, got)):
        assert line["index"] == i
        diffs = diff_plain(to_plain(msg), line["fields"])
        assert not diffs, f"{tname} #{i} differs after the trip: {diffs[:10]}"
        # the bytes the receiver would record equal the bytes this side serialized
        assert_same_cdr(msg, bytes.fromhex(exchange["sent_cdr"][tname][i]),
                        bytes.fromhex(line["cdr"]), f"{tname} #{i} sent vs received")
        # the raw DDS payload (what a recorder stores) has exactly the CDR length, and the bag
        # side (rosbags, types from msg/) reads it back to the values sent
        wire = bytes.fromhex(exchange["raw"][tname][i])
        length = assert_same_cdr(msg, exchange_bytes(exchange, tname, i), wire, f"{tname} #{i} wire")
        assert len(wire) == length, f"{tname} #{i}: wire payload {len(wire)} B, CDR {length} B"
        assert not diff_plain(to_plain(msg), _rosbags_plain(typestore.deserialize_cdr(wire, tname)))
    # spot checks that the comparison is not vacuous
    first = got[0]["fields"]
    assert first["header"]["stamp"] == to_plain(sent[0].header.stamp)
    if name == "GroundReaction":
        assert float.fromhex(got[0]["fields"]["ds_progress"]) != float.fromhex(got[0]["fields"]["ds_progress"])  # NaN
        assert float.fromhex(got[1]["fields"]["ds_progress"]) == 0.25
    if name == "SegmentKinematics":
        assert len(first["names"]) == 13 and len(first["com_x"]) == 13
        assert got[1]["fields"]["omega"] == [] and len(got[1]["fields"]["com_x"]) == 1


def test_diff_detects_a_changed_field(ros):
    """The field-by-field comparison used above does flag a difference (guards against a
    vacuous pass)."""
    from loadcarriage_ros.msg import PackState, SegmentKinematics
    from loadcarriage_ros.ros.selftest_samples import diff_messages

    a, b = PackState(u=0.01), PackState(u=0.01)
    assert diff_messages(a, b) == []
    b.u = math.nextafter(0.01, 1.0)
    assert diff_messages(a, b) == [f"u: {float.hex(0.01)!r} != {float.hex(b.u)!r}"]
    k1, k2 = SegmentKinematics(names=["trunk"]), SegmentKinematics(names=["trunk", "head"])
    assert diff_messages(k1, k2) == ["names: length 1 != 2"]


# ---------------------------------------------------------------------------------------------
# rosbags: types registered from the repo's .msg files serialize to rclpy's bytes.

_NUMPY_DTYPES = {"double": "float64", "float": "float32", "uint8": "uint8", "int8": "int8",
                 "uint16": "uint16", "int16": "int16", "uint32": "uint32", "int32": "int32",
                 "uint64": "uint64", "int64": "int64", "octet": "uint8", "boolean": "bool"}


def _to_rosbags(msg, store):
    """The rosbags object with the same content as the rclpy message ``msg``."""
    import numpy as np

    pkg = type(msg).__module__.split(".")[0]
    cls = store.types[f"{pkg}/msg/{type(msg).__name__}"]
    kwargs = {}
    for fname, ftype in type(msg).get_fields_and_field_types().items():
        value = getattr(msg, fname)
        seq = ftype.startswith("sequence<")
        etype = ftype[len("sequence<"):-1] if seq else ftype
        if seq and etype in _NUMPY_DTYPES:
            value = np.array(list(value), dtype=_NUMPY_DTYPES[etype])
        elif seq and etype == "string":
            value = list(value)
        elif seq:
            value = [_to_rosbags(v, store) for v in value]
        elif "/" in etype:
            value = _to_rosbags(value, store)
        elif etype == "octet":
            value = value[0]
        kwargs[fname] = value
    return cls(**kwargs)


@pytest.fixture(scope="module")
def typestore():
    rosbags_typesys = pytest.importorskip("rosbags.typesys")
    store = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_JAZZY)
    types = {}
    for path in MSG_FILES:
        types.update(rosbags_typesys.get_types_from_msg(
            path.read_text(encoding="utf-8"), f"loadcarriage_ros/msg/{path.stem}"))
    store.register(types)
    return store


@pytest.mark.parametrize("name", MSG_NAMES)
def test_rosbags_serializes_to_rclpy_bytes(ros, typestore, name):
    from rclpy.serialization import deserialize_message, serialize_message

    from loadcarriage_ros.ros.selftest_samples import diff_messages, diff_plain, to_plain

    tname = f"loadcarriage_ros/msg/{name}"
    samples = _samples()[tname]
    for i, msg in enumerate(samples):
        ours = serialize_message(msg)
        theirs = bytes(typestore.serialize_cdr(_to_rosbags(msg, typestore), tname))
        length = assert_same_cdr(msg, ours, theirs, f"{tname} #{i} rclpy vs rosbags")
        assert len(theirs) == length, f"{tname} #{i}: rosbags wrote {len(theirs)} B, layout {length}"
        pad, _ = cdr_layout(msg)
        assert all(theirs[k] == 0 for k in pad), f"{tname} #{i}: rosbags padding not zero"
        # the bytes rosbags writes are exactly rclpy's CDR with the padding zeroed
        assert theirs == bytes(0 if k in pad else x for k, x in enumerate(ours[:length]))
        # each side reads the other's bytes back to the same values
        back = typestore.deserialize_cdr(ours[:length], tname)
        assert not diff_plain(to_plain(msg), _rosbags_plain(back)), f"{tname} #{i}: rosbags read"
        again = deserialize_message(theirs, type(msg))
        assert not diff_messages(msg, again), f"{tname} #{i}: rclpy read of rosbags bytes"


def _rosbags_plain(obj):
    """to_plain's form of a rosbags object (dataclass with numpy arrays)."""
    import dataclasses

    import numpy as np

    if dataclasses.is_dataclass(obj):
        return {f.name: _rosbags_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                if not f.name.startswith("__") and not f.name.isupper()}  # constants
    if isinstance(obj, np.ndarray):
        return [_rosbags_plain(v.item()) for v in obj]
    if isinstance(obj, list):
        return [_rosbags_plain(v) for v in obj]
    if isinstance(obj, float):
        return float.hex(obj)
    return obj


def test_rosbags_definitions_match_generated_field_order(ros, typestore):
    """The rosbags types registered from msg/ have the fields of the generated rclpy types, in
    order (the CDR layout)."""
    import dataclasses

    from loadcarriage_ros.ros.selftest_samples import package_message_types

    for name, cls in package_message_types().items():
        rb = typestore.types[f"loadcarriage_ros/msg/{name}"]
        names = [f.name for f in dataclasses.fields(rb)
                 if not f.name.startswith("__") and not f.name.isupper()]  # constants
        assert names == list(cls.get_fields_and_field_types()), name


def test_selftest_command_round_trips_every_type(ros, capsys):
    """`loadcarriage selftest` (the main job for now) sends and receives every type intact."""
    from loadcarriage_ros.cli import main

    assert main(["selftest", "--count", "2", "--timeout", "20"]) == 0
    out = capsys.readouterr().out
    for name in MSG_NAMES:
        assert re.search(rf"OK\s+loadcarriage_ros/msg/{name}\s.*intact 2", out), out
    assert "selftest: OK" in out
