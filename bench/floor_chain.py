#!/usr/bin/env python3
"""The transport floor of the graph: a bare rclpy chain with the graph's hops, topics, message
types and sizes, and nothing else (no filtering, no dynamics, no MCAP writing).

Pass-through nodes mirror the graph's (bench_graph.py runs them in one process or one
process each, like the graph):

    source --segments,clock--> kinematics --kinematics,gait_phase,gait_events--> pack
    pack --pack/state,wrench,straps--> ; inverse_dynamics joins kinematics + gait_phase +
    pack/wrench by stamp --ground/right,left, joint_loads--> energetics (+ gait_events)
    viz (when the graph ran its TF node, i.e. its recording has the markers topic): joins
    kinematics + ground/right,left + pack/state,straps by stamp --/tf, markers,
    ground/right/wrench, ground/left/wrench-->
    recorder: raw (CDR) subscriptions to every data topic, counting

Every message is one the real graph published (the raw CDR of a graph recording, deserialized
once before the run; what the graph's nodes publish as CDR bytes, PUB_RAW_TOPICS, published as
those bytes, and what they receive as bytes, SUB_RAW_TOPICS, received raw: a floor node reads
only the stamp of such a message, where the graph's node reads every field into a view),
so sizes are identical; each node publishes frame k's messages when its
inputs of frame k have arrived. Same executor (ros.executor.make_executor, spun with a timeout),
same QoS (ros.common.DATA_QOS), the same source flow control as ros/source_node.py (a 1 ms timer,
at most ``window`` frames in flight against the joint-loads acknowledgement, 64 frames per
tick, start once every topic has its subscribers). The real nodes' control topic, diagnostics
and timers are left out: they are part of what the graph costs above this floor.

    python bench/floor_chain.py NODE DATA.pkl DOMAIN REPORT.json   (one node per process)
"""

from __future__ import annotations

import json
import pickle
import signal
import sys
import time
from pathlib import Path

import _util as U  # noqa: F401  (sys.path, LOCALHOST discovery)

T = "/loadcarriage"
TOPICS = {   # topic -> (type module, type name); the graph's (ros.graph.recorded_topics)
    f"{T}/segments": ("loadcarriage_ros.msg", "SegmentKinematics"),
    "/clock": ("rosgraph_msgs.msg", "Clock"),
    f"{T}/kinematics": ("loadcarriage_ros.msg", "SegmentKinematics"),
    f"{T}/gait_events": ("loadcarriage_ros.msg", "GaitEvent"),
    f"{T}/gait_phase": ("loadcarriage_ros.msg", "GaitPhase"),
    f"{T}/pack/state": ("loadcarriage_ros.msg", "PackState"),
    f"{T}/pack/wrench": ("geometry_msgs.msg", "WrenchStamped"),
    f"{T}/pack/straps": ("loadcarriage_ros.msg", "StrapForces"),
    f"{T}/ground/right": ("loadcarriage_ros.msg", "GroundReaction"),
    f"{T}/ground/left": ("loadcarriage_ros.msg", "GroundReaction"),
    f"{T}/joint_loads": ("loadcarriage_ros.msg", "JointLoads"),
    f"{T}/energetics": ("loadcarriage_ros.msg", "GaitCycleEnergetics"),
}
#: the TF / MarkerArray node's topics (ros/tf_node.py; the graph runs it by default, GraphSpec.tf)
VIZ_TOPICS = {
    "/tf": ("tf2_msgs.msg", "TFMessage"),
    f"{T}/markers": ("visualization_msgs.msg", "MarkerArray"),
    f"{T}/ground/right/wrench": ("geometry_msgs.msg", "WrenchStamped"),
    f"{T}/ground/left/wrench": ("geometry_msgs.msg", "WrenchStamped"),
}
TOPICS.update(VIZ_TOPICS)
NODES = ("recorder", "viz", "energetics", "inverse_dynamics", "pack", "kinematics", "source")
EXPECTED_SUBS = {f"{T}/segments": 2, f"{T}/kinematics": 3, f"{T}/gait_phase": 2,
                 f"{T}/gait_events": 2, f"{T}/joint_loads": 3, f"{T}/ground/right": 1,
                 f"{T}/ground/left": 1, f"{T}/energetics": 1, f"{T}/pack/state": 1,
                 f"{T}/pack/wrench": 2, f"{T}/pack/straps": 1}
#: what the viz node adds: it listens to kinematics, ground reactions, pack state and straps;
#: the recorder records its outputs
VIZ_SUBS = {f"{T}/kinematics": 1, f"{T}/ground/right": 1, f"{T}/ground/left": 1,
            f"{T}/pack/state": 1, f"{T}/pack/straps": 1, "/tf": 1, f"{T}/markers": 1,
            f"{T}/ground/right/wrench": 1, f"{T}/ground/left/wrench": 1}


def topics_of(data: dict) -> list[str]:
    """The topics of this floor run: the viz node's only when the graph's recording has them."""
    return [t for t in TOPICS if t not in VIZ_TOPICS or data.get("viz")]


def nodes_of(data: dict) -> tuple[str, ...]:
    return tuple(n for n in NODES if n != "viz" or data.get("viz"))


def expected_subs(data: dict) -> dict[str, int]:
    subs = dict(EXPECTED_SUBS)
    if data.get("viz"):
        for t, k in VIZ_SUBS.items():
            subs[t] = subs.get(t, 0) + k
    return subs


def msg_type(topic):
    import importlib
    mod, name = TOPICS[topic]
    return getattr(importlib.import_module(mod), name)


def prepare(recording: str | Path, n_frames: int | None = None) -> dict:
    """Raw CDR of every data topic of a graph recording, cut to the first ``n_frames`` frames;
    gait events and energetics carry the frame on which the floor publishes them."""
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader
    raw: dict[str, list[bytes]] = {t: [] for t in TOPICS}
    with Reader(recording) as r:
        conns = [c for c in r.connections if c.topic in TOPICS]
        viz = any(c.topic == f"{T}/markers" for c in r.connections)
        for c, _ts, data in r.messages(connections=conns):
            raw[c.topic].append(bytes(data))
    if not viz:
        for t in VIZ_TOPICS:
            del raw[t]
    n = len(raw[f"{T}/joint_loads"]) if n_frames is None else int(n_frames)
    per_frame = [t for t in raw if t not in (f"{T}/gait_events", f"{T}/energetics",
                                              "/clock")]   # /clock is rebuilt from frames
    for t in per_frame:
        if len(raw[t]) < n:
            raise RuntimeError(f"{recording}: {t} has {len(raw[t])} < {n} messages")
        raw[t] = raw[t][:n]
    # stamps of the frames (ns), to place events and cycles on a frame
    jl = msg_type(f"{T}/joint_loads")
    stamps = []
    for b in raw[f"{T}/joint_loads"]:
        m = deserialize_message(b, jl)
        stamps.append(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)

    def frame_at(b, t):
        m = deserialize_message(b, msg_type(t))
        key = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        return next((k for k, s in enumerate(stamps) if s >= key), None)
    for t in (f"{T}/gait_events", f"{T}/energetics"):
        placed = [(frame_at(b, t), b) for b in raw[t]]
        raw[t] = [(k, b) for k, b in placed if k is not None]
    return {"n": n, "raw": raw, "viz": viz}


def _key(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


#: the SegmentKinematics topics (received raw by the graph since s3-graph)
RAW_TOPICS = (f"{T}/segments", f"{T}/kinematics")
#: topics the graph's nodes receive as CDR bytes: ros/common.py GraphNode.input subscribes raw
#: to SegmentKinematics and to every message type of convert.FLAT_SCHEMAS (GaitPhase, PackState,
#: StrapForces, GroundReaction, JointLoads, WrenchStamped) and reads them into views
#: (convert.kinematics_from_cdr, convert.FlatReader); the sources' acknowledgement of the joint
#: loads is raw too (ros/source_node.py). Gait events and energetics stay rclpy messages.
SUB_RAW_TOPICS = RAW_TOPICS + (f"{T}/gait_phase", f"{T}/pack/state", f"{T}/pack/wrench",
                               f"{T}/pack/straps", f"{T}/ground/right", f"{T}/ground/left",
                               f"{T}/joint_loads")
#: topics the graph's nodes publish as CDR bytes (ros/convert.py: kinematics_cdr and the flat
#: writers contact_to_cdr, pack_to_cdr, id_to_cdr, tf_message_cdr, wrench_stamped_cdr,
#: marker_array_cdr); their
#: subscribers other than the recorder take them as rclpy messages
PUB_RAW_TOPICS = RAW_TOPICS + (f"{T}/gait_phase", f"{T}/pack/state", f"{T}/pack/wrench",
                               f"{T}/pack/straps", f"{T}/ground/right", f"{T}/ground/left",
                               f"{T}/joint_loads", "/tf", f"{T}/markers",
                               f"{T}/ground/right/wrench", f"{T}/ground/left/wrench")


def _cdr_key(b: bytes) -> int:
    """The header stamp (ns) of a stamped message's CDR (after the 4-byte encapsulation)."""
    import struct
    sec, nsec = struct.unpack_from("<iI", b, 4)
    return sec * 1_000_000_000 + nsec


def _stamp_of(m) -> int:
    """The header stamp (ns) of a message or of its CDR bytes."""
    return _cdr_key(m) if isinstance(m, (bytes, bytearray)) else _key(m.header.stamp)


class _Stamped:
    """What a floor node needs of a raw message: its frame and its stamp."""
    __slots__ = ("frame", "header")

    def __init__(self, frame: int, key: int):
        import types
        self.frame = frame
        self.header = types.SimpleNamespace(stamp=types.SimpleNamespace(
            sec=key // 1_000_000_000, nanosec=key % 1_000_000_000))


def build(name: str, data: dict, window: int = 48):
    """One pass-through node of the floor chain."""
    from rclpy.node import Node
    from rclpy.serialization import deserialize_message
    from loadcarriage_ros.ros.common import DATA_QOS
    raw = data["raw"]
    n = data["n"]
    raw_topics = tuple(data.get("pub_raw_topics", PUB_RAW_TOPICS))    # published as bytes
    sub_raw = tuple(data.get("sub_raw_topics", SUB_RAW_TOPICS))       # received as bytes

    def msgs(t):
        if t in raw_topics:            # published as the CDR bytes, as the graph does
            return list(raw[t])
        return [deserialize_message(b, msg_type(t)) for b in raw[t]]

    stamp_frame = {}                   # stamp (ns) -> frame of the per-frame messages
    for t in sub_raw:
        if raw.get(t) and not isinstance(raw[t][0], tuple):
            for k, b in enumerate(raw[t]):
                stamp_frame.setdefault(_cdr_key(b), k)

    def subscribe(t, cb):
        """A subscription as the graph's: raw for the raw topics (the callback gets the frame
        and stamp read from the bytes, the graph's nodes a view read from them)."""
        if t not in sub_raw:
            return node.create_subscription(msg_type(t), t, cb, DATA_QOS)

        def raw_cb(b):
            key = _cdr_key(b)
            cb(_Stamped(stamp_frame[key], key))
        return node.create_subscription(msg_type(t), t, raw_cb, DATA_QOS, raw=True)

    def placed(t):
        out: dict[int, list] = {}
        for k, b in raw[t]:
            out.setdefault(k, []).append(b if t in raw_topics
                                         else deserialize_message(b, msg_type(t)))
        return out

    node = Node(f"floor_{name}")
    node.report = {"name": name}
    node.done = False
    pub = {}

    def out(t):
        pub[t] = node.create_publisher(msg_type(t), t, DATA_QOS)
        return pub[t]

    if name == "source":
        seg = msgs(f"{T}/segments")
        # recordings no longer hold /clock (a player regenerates it): rebuild it from the frames
        clk = [msg_type("/clock")(clock=deserialize_message(b, msg_type(f"{T}/segments"))
                                  .header.stamp) for b in raw[f"{T}/segments"]]
        out(f"{T}/segments")
        out("/clock")
        state = {"next": 0, "acked": -1, "t0": None}

        def on_ack(m):
            frame = stamp_frame[_cdr_key(m)] if isinstance(m, bytes) else m.frame
            state["acked"] = max(state["acked"], frame)
        # raw when the graph's source reads its acknowledgement raw (as the graph's nodes)
        node.create_subscription(msg_type(f"{T}/joint_loads"), f"{T}/joint_loads", on_ack, 10,
                                 raw=f"{T}/joint_loads" in sub_raw)

        def tick():
            if node.done:
                return
            if state["t0"] is None:
                if any(node.count_subscribers(t) < c for t, c in expected_subs(data).items()):
                    return
                state["t0"] = time.monotonic()
                node.report["t_first"] = state["t0"]
            budget = 64
            while state["next"] < n and budget > 0 and state["next"] - state["acked"] <= window:
                k = state["next"]
                pub[f"{T}/segments"].publish(seg[k])
                pub["/clock"].publish(clk[k])
                state["next"] += 1
                budget -= 1
            if state["next"] >= n:
                node.done = True
        node.create_timer(0.001, tick)
    elif name == "kinematics":
        kin, phase, ev = msgs(f"{T}/kinematics"), msgs(f"{T}/gait_phase"), \
            placed(f"{T}/gait_events")
        for t in (f"{T}/kinematics", f"{T}/gait_events", f"{T}/gait_phase"):
            out(t)

        def on_seg(m):
            k = m.frame
            pub[f"{T}/kinematics"].publish(kin[k])
            for e in ev.get(k, ()):
                pub[f"{T}/gait_events"].publish(e)
            pub[f"{T}/gait_phase"].publish(phase[k])
        subscribe(f"{T}/segments", on_seg)
    elif name == "pack":
        st, wr, sp = msgs(f"{T}/pack/state"), msgs(f"{T}/pack/wrench"), msgs(f"{T}/pack/straps")
        for t in (f"{T}/pack/state", f"{T}/pack/wrench", f"{T}/pack/straps"):
            out(t)

        def on_kin(m):
            k = m.frame
            pub[f"{T}/pack/state"].publish(st[k])
            pub[f"{T}/pack/wrench"].publish(wr[k])
            pub[f"{T}/pack/straps"].publish(sp[k])
        subscribe(f"{T}/kinematics", on_kin)
    elif name == "inverse_dynamics":
        gr, gl, jl = msgs(f"{T}/ground/right"), msgs(f"{T}/ground/left"), \
            msgs(f"{T}/joint_loads")
        frame_of = {_stamp_of(m): k for k, m in enumerate(jl)}
        for t in (f"{T}/ground/right", f"{T}/ground/left", f"{T}/joint_loads"):
            out(t)
        parts: dict[int, set] = {}

        def part(m, kind):
            key = _key(m.header.stamp)
            p = parts.setdefault(key, set())
            p.add(kind)
            if len(p) == 3:
                del parts[key]
                k = frame_of[key]
                pub[f"{T}/ground/right"].publish(gr[k])
                pub[f"{T}/ground/left"].publish(gl[k])
                pub[f"{T}/joint_loads"].publish(jl[k])
                node.report["t_last"] = time.monotonic()
        for t, kind in ((f"{T}/kinematics", "kin"), (f"{T}/gait_phase", "phase"),
                        (f"{T}/pack/wrench", "pack")):
            subscribe(t, lambda m, kind=kind: part(m, kind))
    elif name == "energetics":
        cyc = placed(f"{T}/energetics")
        out(f"{T}/energetics")

        def on_loads(m):
            for c in cyc.get(m.frame, ()):
                pub[f"{T}/energetics"].publish(c)
        subscribe(f"{T}/joint_loads", on_loads)
        node.create_subscription(msg_type(f"{T}/gait_events"), f"{T}/gait_events",
                                 lambda m: None, DATA_QOS, raw=f"{T}/gait_events" in sub_raw)
    elif name == "viz":
        # the TF node: joins kinematics, both ground reactions, pack state and straps by stamp,
        # then publishes /tf, the MarkerArray and the two foot wrenches of that frame
        tf, mk = msgs("/tf"), msgs(f"{T}/markers")
        wr_r, wr_l = msgs(f"{T}/ground/right/wrench"), msgs(f"{T}/ground/left/wrench")
        frame_of = {_stamp_of(m): k for k, m in enumerate(msgs(f"{T}/joint_loads"))}
        for t in VIZ_TOPICS:
            out(t)
        vparts: dict[int, set] = {}
        vtopics = ((f"{T}/kinematics", "kin"), (f"{T}/ground/right", "right"),
                   (f"{T}/ground/left", "left"), (f"{T}/pack/state", "state"),
                   (f"{T}/pack/straps", "straps"))

        def vpart(m, kind):
            key = _key(m.header.stamp)
            p = vparts.setdefault(key, set())
            p.add(kind)
            if len(p) == len(vtopics):
                del vparts[key]
                k = frame_of[key]
                pub[f"{T}/ground/right/wrench"].publish(wr_r[k])
                pub[f"{T}/ground/left/wrench"].publish(wr_l[k])
                pub["/tf"].publish(tf[k])
                pub[f"{T}/markers"].publish(mk[k])
        for t, kind in vtopics:
            subscribe(t, lambda m, kind=kind: vpart(m, kind))
    elif name == "recorder":
        rec_topics = topics_of(data)
        expected = {t: len(raw[t]) for t in rec_topics}
        got = {t: 0 for t in rec_topics}
        node.report["expected"] = expected

        def make_cb(t):
            def cb(_data):
                got[t] += 1
                if got[t] == expected[t] and all(got[x] >= expected[x] for x in rec_topics):
                    node.done = True
                    node.report["t_last"] = time.monotonic()
            return cb
        for t in rec_topics:
            node.create_subscription(msg_type(t), t, make_cb(t), DATA_QOS, raw=True)
        node.report["received"] = got
    else:
        raise ValueError(f"unknown floor node {name!r}")
    return node


def run_in_process(data: dict, domain: int, timeout: float = 120.0) -> dict:
    """All six floor nodes in one process on one executor; returns wall and streaming times."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from loadcarriage_ros.ros.executor import make_executor
    t_start = time.monotonic()
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO, domain_id=domain)
    ex = make_executor()
    nodes = {}
    try:
        for name in nodes_of(data):
            nodes[name] = build(name, data)
            ex.add_node(nodes[name])
        deadline = time.monotonic() + timeout
        while not nodes["recorder"].done and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        rep = {"frames": data["n"], "complete": nodes["recorder"].done,
               "stream_s": nodes["inverse_dynamics"].report.get("t_last", float("nan"))
               - nodes["source"].report.get("t_first", float("nan"))}
    finally:
        for node in nodes.values():
            ex.remove_node(node)
            node.destroy_node()
        rclpy.try_shutdown()
    rep["wall_s"] = time.monotonic() - t_start
    return rep


def run_processes(data_path: Path, n: int, domain: int, workdir: Path,
                  timeout: float = 120.0) -> dict:
    """Each floor node in its own process (like the graph's --processes)."""
    import os
    import subprocess
    t_start = time.monotonic()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    procs = {}
    data = pickle.loads(Path(data_path).read_bytes())
    reports = {nm: workdir / f"floor_{nm}.json" for nm in nodes_of(data)}
    for p in reports.values():
        p.unlink(missing_ok=True)
    try:
        for nm in reports:
            procs[nm] = subprocess.Popen([sys.executable, str(Path(__file__)), nm, str(data_path),
                                          str(domain), str(reports[nm])], env=env,
                                         stdin=subprocess.DEVNULL, start_new_session=True)
        try:
            procs["recorder"].wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            pass
        for nm in reports:
            if procs[nm].poll() is None:
                procs[nm].send_signal(signal.SIGINT)
        for nm in reports:
            try:
                procs[nm].wait(timeout=10)
            except subprocess.TimeoutExpired:
                procs[nm].kill()
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
    wall = time.monotonic() - t_start
    def rep(nm):
        return json.loads(reports[nm].read_text()) if reports[nm].exists() else {}
    rec, src, idn = rep("recorder"), rep("source"), rep("inverse_dynamics")
    return {"frames": n, "complete": bool(rec.get("done")), "wall_s": wall,
            "stream_s": idn.get("t_last", float("nan")) - src.get("t_first", float("nan"))}


def node_main(name: str, data_path: str, domain: int, report_path: str) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from loadcarriage_ros.ros.executor import make_executor
    stop = {"flag": False}
    signal.signal(signal.SIGINT, lambda *_: stop.update(flag=True))
    signal.signal(signal.SIGTERM, lambda *_: stop.update(flag=True))
    data = pickle.loads(Path(data_path).read_bytes())
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO, domain_id=domain)
    node = build(name, data)
    ex = make_executor()
    ex.add_node(node)
    try:
        while not stop["flag"]:
            ex.spin_once(timeout_sec=0.05)
            if name == "recorder" and node.done:
                break
        for _ in range(5):
            ex.spin_once(timeout_sec=0.02)
        rep = dict(node.report, done=node.done)
        Path(report_path).write_text(json.dumps(rep, default=str))
    finally:
        ex.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 5:
        print(__doc__, file=sys.stderr)
        raise SystemExit(2)
    raise SystemExit(node_main(sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]))
