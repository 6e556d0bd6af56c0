"""/tf, the MarkerArray and the foot wrenches as RViz and Foxglove read them from the recording:
the MCAP's schemas (ros2msg, standard type names) and frames, and the geometry against the
segments (feet at the floor in stance, stick lengths equal to the segment lengths, frames
where the forces act)."""

from __future__ import annotations

import json
import math
import os
import random
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
BAG = REPO / "bags" / "gait2354_walk1"
NS = "/subject7"
P = "subject7"


@pytest.fixture(scope="module")
def recording(tmp_path_factory, ros):
    from loadcarriage_ros.ros.graph import GraphSpec, run_in_process
    from loadcarriage_ros.ros.summary import summarize
    out = tmp_path_factory.mktemp("tf")
    dom = random.Random(os.getpid() * 13 + time.time_ns()).randint(150, 199)
    spec = GraphSpec(output=str(out), bag=str(BAG), pack_mass=10.0, domain_id=dom,
                     ros_args=["-r", f"__ns:={NS}"])
    res = run_in_process(spec, timeout=300)
    s = summarize(out, res)
    assert s["complete"], s["messages"]
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    mcap = next((out / "recording").glob("*.mcap"))
    msgs: dict[str, list] = {}
    schemas: dict[str, tuple[str, str]] = {}
    times: dict[str, list] = {}
    with open(mcap, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            msgs.setdefault(channel.topic, []).append(decoded)
            times.setdefault(channel.topic, []).append(message.log_time)
            schemas[channel.topic] = (schema.name, schema.encoding, channel.message_encoding)
    return out, msgs, schemas, times


def _tf_by_stamp(msgs):
    """{stamp ns: {child: (parent, (x, y, z), (qx, qy, qz, qw))}} from the recorded /tf."""
    out: dict[int, dict] = {}
    for m in msgs["/tf"]:
        for t in m.transforms:
            k = t.header.stamp.sec * 1_000_000_000 + t.header.stamp.nanosec
            tr, r = t.transform.translation, t.transform.rotation
            out.setdefault(k, {})[t.child_frame_id] = (t.header.frame_id, (tr.x, tr.y, tr.z),
                                                       (r.x, r.y, r.z, r.w))
    return out


def _rotate(q, v):
    x, y, z, w = q
    qv = np.array([x, y, z])
    v = np.asarray(v, float)
    return v + 2.0 * np.cross(qv, np.cross(qv, v) + w * v)


def test_schemas_are_the_standard_types_foxglove_knows(recording):
    _, msgs, schemas, _ = recording
    assert schemas["/tf"] == ("tf2_msgs/msg/TFMessage", "ros2msg", "cdr")
    assert schemas["/tf_static"] == ("tf2_msgs/msg/TFMessage", "ros2msg", "cdr")
    assert schemas[f"{NS}/markers"] == ("visualization_msgs/msg/MarkerArray", "ros2msg", "cdr")
    for foot in ("right", "left"):
        assert schemas[f"{NS}/ground/{foot}/wrench"][0] == "geometry_msgs/msg/WrenchStamped"
    static = msgs["/tf_static"][0].transforms[0]
    assert (static.header.frame_id, static.child_frame_id) == ("world", "lab")
    assert static.transform.rotation.w == 1.0


def test_log_times_are_the_mocap_stamps(recording):
    """/tf and the markers sit on the recording's one time base (the frames' stamps), so a
    viewer finds the transforms at the time of the data they belong to."""
    _, msgs, _, times = recording
    seg = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in msgs[f"{NS}/kinematics"]]
    assert times["/tf"] == seg
    assert times[f"{NS}/markers"] == seg


def test_tf_frames_reproduce_every_segment_and_the_feet_touch_the_floor(recording):
    _, msgs, _, _ = recording
    tf = _tf_by_stamp(msgs)
    kin = msgs[f"{NS}/kinematics"]
    phase = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec: m for m in msgs[f"{NS}/gait_phase"]}
    floor = kin[0].floor_y
    checked = stance_checked = 0
    lowest = {"right": [], "left": []}
    swing = {"right": [], "left": []}
    for m in kin:
        k = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
        frames = tf[k]
        for i, name in enumerate(m.names):
            parent, pos, q = frames[f"{P}/{name}"]
            assert parent == "lab"
            prox = np.array([m.proximal_x[i], 0.0, m.proximal_y[i]])
            dist = np.array([m.distal_x[i], 0.0, m.distal_y[i]])
            length = np.linalg.norm(dist - prox)
            # the distal end is (L, 0, 0) in the segment frame: frame + orientation = segment
            assert np.allclose(np.array(pos) + _rotate(q, [length, 0.0, 0.0]), dist, atol=1e-9)
            assert np.allclose(pos, prox, atol=1e-12)
            checked += 1
        ph = phase[k]
        for foot, stance in (("right", ph.stance_right), ("left", ph.stance_left)):
            _, pos, q = frames[f"{P}/foot_{foot[0]}"]
            i = list(m.names).index(f"foot_{foot[0]}")
            length = math.hypot(m.distal_x[i] - m.proximal_x[i], m.distal_y[i] - m.proximal_y[i])
            toe = np.array(pos) + _rotate(q, [length, 0.0, 0.0])
            (lowest if stance else swing)[foot].append(min(pos[2], toe[2]) - floor)
            stance_checked += bool(stance)
    assert checked > 1000 and stance_checked > 100
    for foot, z in lowest.items():
        z, zs = np.array(z), np.array(swing[foot])
        # in stance the foot's lowest end (heel or metatarsal joint centre, a few cm above the
        # sole) is on the floor: never below it, never more than 8.5 cm above, and lower than
        # in swing
        assert np.all(z > 0.0) and np.all(z < 0.085), (foot, z.min(), z.max())
        assert np.median(z) < np.median(zs) - 0.02, (foot, np.median(z), np.median(zs))


def test_stick_figure_lengths_and_force_arrows(recording):
    out, msgs, _, _ = recording
    kin = msgs[f"{NS}/kinematics"]
    markers = msgs[f"{NS}/markers"]
    ground = {f: msgs[f"{NS}/ground/{f}"] for f in ("right", "left")}
    straps = msgs[f"{NS}/pack/straps"]
    assert len(markers) == len(kin)
    scale = 1.0 / 1000.0
    for j, (m, arr) in enumerate(zip(kin, markers)):
        by = {(mk.ns, mk.id): mk for mk in arr.markers}
        stick = by[(f"{P}/stick_figure", 0)]
        assert stick.header.frame_id == "lab" and stick.type == 5      # LINE_LIST
        pts = np.array([[p.x, p.y, p.z] for p in stick.points]).reshape(-1, 2, 3)
        seg_len = np.hypot(np.subtract(m.distal_x, m.proximal_x),
                           np.subtract(m.distal_y, m.proximal_y))
        assert np.allclose(np.linalg.norm(pts[:, 1] - pts[:, 0], axis=1), seg_len, atol=1e-12)
        assert np.all(pts[:, :, 1] == 0.0)                              # the sagittal plane
        for k, foot in enumerate(("right", "left")):
            g = ground[foot][j]
            a = by[(f"{P}/ground_reaction", k)]
            if g.in_contact and np.all(np.isfinite([g.cop_x, g.cop_y, g.force_x, g.force_y])):
                assert a.action == 0 and a.type == 0                    # ADD ARROW
                assert (a.points[0].x, a.points[0].z) == (g.cop_x, g.cop_y)
                assert a.points[1].z - a.points[0].z == pytest.approx(scale * g.force_y, abs=1e-12)
            else:
                assert a.action == 2                                    # DELETE
        # strap arrows: shoulder + hip forces sum to the pack's resultant on the trunk
        sh, hip = by[(f"{P}/strap_force", 0)], by[(f"{P}/strap_force", 1)]
        fsum = (sh.points[1].x - sh.points[0].x + hip.points[1].x - hip.points[0].x) / scale
        zsum = (sh.points[1].z - sh.points[0].z + hip.points[1].z - hip.points[0].z) / scale
        assert fsum == pytest.approx(straps[j].resultant_x, abs=1e-6)
        assert zsum == pytest.approx(straps[j].resultant_y, abs=1e-6)


def test_wrenches_say_where_they_act(recording):
    _, msgs, _, _ = recording
    tf = _tf_by_stamp(msgs)
    pack = msgs[f"{NS}/pack/wrench"]
    kin = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec: m for m in msgs[f"{NS}/kinematics"]}
    for w in pack[::10]:
        assert w.header.frame_id == f"{P}/trunk_com"
        k = w.header.stamp.sec * 10**9 + w.header.stamp.nanosec
        parent, pos, q = tf[k][f"{P}/trunk_com"]
        m = kin[k]
        i = list(m.names).index("trunk")
        assert parent == "lab" and q == (0.0, 0.0, 0.0, 1.0)
        assert pos == (m.com_x[i], 0.0, m.com_y[i])
    for foot in ("right", "left"):
        gr = msgs[f"{NS}/ground/{foot}"]
        for g, w in zip(gr, msgs[f"{NS}/ground/{foot}/wrench"]):
            assert w.header.frame_id == f"{P}/cop_{foot}"
            if g.in_contact:
                assert (w.wrench.force.x, w.wrench.force.z) == (g.force_x, g.force_y)
                k = w.header.stamp.sec * 10**9 + w.header.stamp.nanosec
                if np.isfinite(g.cop_x):
                    assert tf[k][f"{P}/cop_{foot}"][1] == (g.cop_x, 0.0, g.cop_y)
