"""The graph as a citizen of a ROS 2 system (issue 14): relative names under a namespace, ROS
arguments and params files, parameters read back and changed through the parameter service,
two namespaced graphs side by side in one domain, and the refusal of foreign publishers."""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
BAG = REPO / "bags" / "gait2354_walk1"


def _domain() -> int:
    return random.Random(os.getpid() * 7 + time.time_ns()).randint(150, 199)


def _cli(args, domain: int, **kw):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    return subprocess.Popen([sys.executable, "-m", "loadcarriage_ros.cli", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape, (a.shape, b.shape)
    return np.nanmax(np.abs(a - b)) / np.nanmax(np.abs(b))


def _batch(pack_mass: float):
    from loadcarriage_ros.core.pipeline import run_batch
    from loadcarriage_ros.ros.graph import GraphSpec, pipeline_config, source_frames
    spec = GraphSpec(output="unused", bag=str(BAG), pack_mass=pack_mass)
    cfg = pipeline_config(spec)
    frames, _ = source_frames(spec, cfg)
    return run_batch(frames, cfg)


def test_two_namespaced_graphs_in_one_domain_each_give_their_own_bags_result(tmp_path, ros):
    """Two subjects, one domain, started at once: /subject1 carries 10 kg, /subject2 20 kg;
    each recording equals the batch result of its own pack, nothing foreign was heard."""
    domain = _domain()
    runs = {}
    for ns, mass in (("/subject1", 10.0), ("/subject2", 20.0)):
        out = tmp_path / ns.strip("/")
        runs[ns] = (mass, out, _cli(["run", "--bag", str(BAG), "-o", str(out), "--pack-mass",
                                     str(mass), "--no-rerun", "--domain-id", str(domain),
                                     "--ros-args", "-r", f"__ns:={ns}"], domain))
    from loadcarriage_ros.io.recording import read_recording
    peaks = {}
    for ns, (mass, out, p) in runs.items():
        stdout, stderr = p.communicate(timeout=300)
        assert p.returncode == 0, stderr[-3000:]
        s = json.loads((out / "summary.json").read_text())
        assert s["complete"] and s["run"]["namespace"] == ns
        assert all(t.startswith(ns + "/") or t == "/diagnostics" for t in s["messages"]), \
            s["messages"]
        assert not any(r.get("foreign_publishers") for r in s["nodes"].values())
        rec = read_recording(out / "recording")
        b = _batch(mass)
        assert rec.count(f"{ns}/segments") == len(b.t)
        for foot, f in (("right", 0), ("left", 1)):
            assert _rel(rec.scalar(f"{ns}/ground/{foot}", "force_y"),
                        b.id.ground_force[:, f, 1]) < 1e-9
        assert _rel(rec.scalar(f"{ns}/pack/state", "u"), b.pack.u) < 1e-9
        peaks[ns] = s["ground"]["right"]["peak_vertical_n"]
    assert peaks["/subject1"] != peaks["/subject2"]


def test_a_graph_refuses_to_start_when_foreign_publishers_feed_its_topics(tmp_path, ros):
    import rclpy
    from rclpy.context import Context
    from loadcarriage_ros.core.errors import ConfigError
    from loadcarriage_ros.msg import SegmentKinematics
    from loadcarriage_ros.ros.graph import GraphSpec, run_in_process
    domain = _domain()
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    intruder = rclpy.create_node("stray_driver", namespace="/lab", context=ctx)
    intruder.create_publisher(SegmentKinematics, "/subjectX/segments", 10)
    try:
        spec = GraphSpec(output=str(tmp_path), bag=str(BAG), domain_id=domain, rerun=False,
                         ros_args=["-r", "__ns:=/subjectX"], discovery_s=1.5)
        with pytest.raises(ConfigError, match=r"/subjectX/segments \(published by "
                                              r"/lab/stray_driver\)"):
            run_in_process(spec, timeout=60)
        assert not (tmp_path / "recording").exists()
    finally:
        intruder.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_nodes_take_namespace_params_file_and_p_and_read_back(tmp_path, ros):
    """Build every node of the graph under ``--ros-args -r __ns:=/subject1 --params-file P -p
    ...``; every parameter reads back as the file / -p / pipeline.yaml say and every topic of
    every node is under /subject1 (but /diagnostics, /clock)."""
    import rclpy
    from rclpy.context import Context
    import yaml
    from loadcarriage_ros.core.pipeline import _DEFAULTS, CONFIG_DIR, _merge
    from loadcarriage_ros.core.pack import PackModel
    from loadcarriage_ros.ros import common as c
    from loadcarriage_ros.ros.graph import (GraphSpec, build_node, node_names, pipeline_config,
                                            source_frames, init_ros)
    from loadcarriage_ros.ros.pack_node import PACK_PARAMS, pack_values
    params = tmp_path / "params.yaml"
    params.write_text("/**:\n  ros__parameters:\n    end_timeout: 7.5\n"
                      "/subject1/kinematics:\n  ros__parameters:\n"
                      "    kinematics:\n      cutoff_hz: 5.5\n      lag_frames: 10\n"
                      "    gait:\n      ds_history: 4\n"
                      "/subject1/pack:\n  ros__parameters:\n"
                      "    suspension:\n      b1: 80.0\n    straps:\n      hip_y: -0.25\n")
    spec = GraphSpec(output=str(tmp_path), bag=str(BAG), pack_mass=10.0, rerun=False,
                     ros_args=["-r", "__ns:=/subject1", "--params-file", str(params),
                               "-p", "inverse_dynamics.r_to:=0.3", "-p", "speed:=2.0"])
    cfg = pipeline_config(spec)
    frames, info = source_frames(spec, cfg)
    ctx = Context()
    init_ros(spec, _domain(), context=ctx)
    nodes = {}
    try:
        for name in reversed(node_names(cfg, spec)):
            nodes[name] = build_node(name, spec, cfg, frames, 60.0, context=ctx)
        for name, node in nodes.items():
            assert node.get_fully_qualified_name() == f"/subject1/{name}"
            assert node.get_parameter("end_timeout").value == 7.5
            assert node.end_timeout == 7.5
            topics = [t for t, _ in node.get_publisher_names_and_types_by_node(
                node.get_name(), node.get_namespace())]
            topics += [t for t, _ in node.get_subscriber_names_and_types_by_node(
                node.get_name(), node.get_namespace())]
            assert topics
            for t in topics:
                assert t.startswith("/subject1/") or t in ("/diagnostics", "/clock", "/tf",
                                                           "/tf_static",
                                                           "/parameter_events", "/rosout"), t
        kin = nodes["kinematics"]
        assert kin.get_parameter("kinematics.cutoff_hz").value == 5.5
        assert kin.cfg.cutoff_hz == 5.5 and kin.cfg.lag_frames == 10
        assert kin.get_parameter("gait.ds_history").value == 4
        # the rest as config/pipeline.yaml says (over the code's defaults)
        shipped = _merge(_DEFAULTS, yaml.safe_load((CONFIG_DIR / "pipeline.yaml").read_text()),
                         "pipeline.yaml")
        for key in c.NODE_PIPELINE_PARAMS["kinematics"]:
            sec, k = key.split(".")
            if key not in ("kinematics.cutoff_hz", "kinematics.lag_frames", "gait.ds_history"):
                assert kin.get_parameter(key).value == shipped[sec][k], key
        assert nodes["inverse_dynamics"].get_parameter("inverse_dynamics.r_to").value == 0.3
        assert nodes["inverse_dynamics"].cfg.r_to == 0.3
        assert nodes["source"].speed == 2.0
        pack = nodes["pack"]
        base = pack_values(cfg.pack)
        for key in PACK_PARAMS:
            want = {"suspension.b1": 80.0, "straps.hip_y": -0.25}.get(key, base[key])
            assert pack.get_parameter(key).value == pytest.approx(want, rel=1e-12), key
        assert pack.model.b1 == 80.0 and pack.model.straps.hip_y == -0.25
        # EVERY declared parameter of every node reads back as the file, -p or the defaults
        # (config/pipeline.yaml, config/pack.yaml with --pack-mass 10, the node's own) say
        from loadcarriage_ros.ros.common import pipeline_values
        pipe = pipeline_values(cfg)
        pipe.update({"kinematics.cutoff_hz": 5.5, "kinematics.lag_frames": 10,
                     "gait.ds_history": 4, "inverse_dynamics.r_to": 0.3})
        packv = dict(base, **{"suspension.b1": 80.0, "straps.hip_y": -0.25})
        common = {"end_timeout": 7.5, "diagnostics_period": 1.0, "stall_s": 2.0, "stale_s": 5.0}
        own = {"source": {"speed": 2.0, "window": 48, "publish_clock": False},
               "inverse_dynamics": {"cache_frames": 240},
               "pack": {"frame_prefix": "subject1"},
               "viz": {"frame_prefix": "subject1", "lab_frame": "lab", "world_frame": "world",
                       "force_scale": 0.001},
               "recorder": {}, "energetics": {}, "kinematics": {}}
        for name, node in nodes.items():
            want = dict(common, **own[name])
            want.update({k: pipe[k] for k in c.NODE_PIPELINE_PARAMS.get(name, ())})
            if name == "pack":
                want.update({k: packv[k] for k in PACK_PARAMS})
                want.update({"pack.substeps": pipe["pack.substeps"],
                             "pack.start": pipe["pack.start"]})
            if name == "energetics":
                want["gait.cycle_foot"] = pipe["gait.cycle_foot"]
            assert set(node._param_specs) == set(want), (name, set(node._param_specs) ^ set(want))
            for key, value in want.items():
                got = node.get_parameter(key).value
                assert got == pytest.approx(value, rel=1e-12) if isinstance(value, float) \
                    else got == value, (name, key, got, value)
        d = pack.describe_parameter("pack.mass")
        assert d.read_only and d.description and d.floating_point_range
        assert not pack.describe_parameter("suspension.b1").read_only
    finally:
        for n in nodes.values():
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_a_bad_ros_parameter_is_a_clear_error_naming_it(tmp_path, ros):
    p = _cli(["run", "--bag", str(BAG), "-o", str(tmp_path), "--no-rerun",
              "--ros-args", "-p", "straps.hip_tangential_share:=1.5"], _domain())
    out, err = p.communicate(timeout=120)
    assert p.returncode == 2, err
    assert "straps.hip_tangential_share" in err and "Traceback" not in err
    # the same through `run --params-file` (the shorthand of --ros-args --params-file), with a
    # value the range allows but the pack model refuses
    params = tmp_path / "p.yaml"
    params.write_text("/**:\n  ros__parameters:\n    suspension:\n      c1: -20.0\n")
    p = _cli(["run", "--bag", str(BAG), "-o", str(tmp_path), "--no-rerun",
              "--params-file", str(params)], _domain())
    out, err = p.communicate(timeout=120)
    assert p.returncode == 2, err
    assert "/loadcarriage/pack: ROS parameters: suspension c1" in err and "Traceback" not in err


def _set_params(node, ex, service: str, values: dict, atomically: bool = False) -> list:
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters, SetParametersAtomically
    srv = SetParametersAtomically if atomically else SetParameters
    cli = node.create_client(srv, service + ("_atomically" if atomically else ""))
    deadline = time.monotonic() + 60
    while not cli.service_is_ready():
        ex.spin_once(timeout_sec=0.1)
        assert time.monotonic() < deadline, f"no service {service}"
    req = srv.Request()
    req.parameters = [Parameter(name=k, value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE, double_value=float(v))) for k, v in values.items()]
    fut = cli.call_async(req)
    while not fut.done():
        ex.spin_once(timeout_sec=0.1)
        assert time.monotonic() < deadline
    res = fut.result()
    return [res.result] if atomically else res.results


def test_pack_parameter_changed_mid_run_through_the_parameter_service(tmp_path, ros):
    """While a real-time replay runs, a client sets suspension parameters of /subjectP/pack: a
    bad value is refused (state unchanged), a good one applies from the logged frame on: the
    recorded pack state equals an offline integration that swaps the model at that frame."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from loadcarriage_ros.core.pack import PackIntegrator
    from loadcarriage_ros.io.recording import read_recording
    from loadcarriage_ros.ros import convert
    from loadcarriage_ros.ros.graph import GraphSpec, pipeline_config
    from loadcarriage_ros.ros.pack_node import pack_model_from_values, pack_values
    domain = _domain()
    p = _cli(["run", "--bag", str(BAG), "-o", str(tmp_path), "--pack-mass", "10", "--no-rerun",
              "--speed", "1", "--loop", "3", "--domain-id", str(domain),
              "--ros-args", "-r", "__ns:=/subjectP"], domain)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("tester", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        bad = _set_params(node, ex, "/subjectP/pack/set_parameters", {"suspension.c1": -20.0})
        assert not bad[0].successful and "c1" in bad[0].reason
        ro = _set_params(node, ex, "/subjectP/pack/set_parameters", {"pack.mass": 12.0})
        assert not ro[0].successful
        t_end = time.monotonic() + 1.5          # let the pack integrate some frames first
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.1)
        ok = _set_params(node, ex, "/subjectP/pack/set_parameters",
                         {"suspension.b1": 40.0, "suspension.a1": 2500.0}, atomically=True)
        assert ok[0].successful, ok[0].reason
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    out, err = p.communicate(timeout=300)
    assert p.returncode == 0, err[-3000:]
    rec = read_recording(tmp_path / "recording")
    events = [json.loads(m.data) for m in rec.messages["/subjectP/control"]]
    changes = [e for e in events if e.get("event") == "parameters"]
    assert len(changes) == 1 and changes[0]["changes"] == {"suspension.b1": 40.0,
                                                           "suspension.a1": 2500.0}
    k = changes[0]["from_frame"]
    kin = rec.messages["/subjectP/kinematics"]
    assert 0 < k < len(kin) - 10
    cfg = pipeline_config(GraphSpec(output="x", bag=str(BAG), pack_mass=10.0))
    model_a = cfg.pack
    model_b = pack_model_from_values(dict(pack_values(model_a), **changes[0]["changes"]), "B")
    integ = PackIntegrator(model_a, cfg.substeps, cfg.pack_start)
    u = []
    for msg in kin:
        if msg.frame == k:
            from loadcarriage_ros.core.pack import _make_acc, static_equilibrium
            integ.model, integ._acc = model_b, _make_acc(model_b)
            integ.u_static = static_equilibrium(model_b)
        st = convert.states_from_msg(msg)
        i = list(msg.names).index("trunk")
        s = integ.step(float(st.t[0]), *st.com_acc[0, i], float(st.angle[0, i]),
                       st.omega[0, i], st.alpha[0, i], st.com[0, i, 0], st.com[0, i, 1])
        u.append(s.u)
    recorded = rec.scalar("/subjectP/pack/state", "u")
    assert _rel(recorded, u) < 1e-9
    # and the change mattered: integrating with model A throughout differs after frame k
    integ_a = PackIntegrator(model_a, cfg.substeps, cfg.pack_start)
    ua = []
    for msg in kin:
        st = convert.states_from_msg(msg)
        i = list(msg.names).index("trunk")
        ua.append(integ_a.step(float(st.t[0]), *st.com_acc[0, i], float(st.angle[0, i]),
                               st.omega[0, i], st.alpha[0, i], st.com[0, i, 0],
                               st.com[0, i, 1]).u)
    assert np.allclose(ua[:k], recorded[:k], rtol=0, atol=1e-12)
    assert np.max(np.abs(np.array(ua[k:]) - recorded[k:])) > 1e-4


def test_a_node_renamed_by_remap_keeps_the_graph_whole(tmp_path, ros):
    """``-r pack:__node:=backpack`` renames one node; the end-of-stream protocol speaks of roles,
    so the graph still finishes complete and the pack topics keep their names."""
    from loadcarriage_ros.ros.graph import GraphSpec, run_in_process
    from loadcarriage_ros.ros.summary import summarize
    spec = GraphSpec(output=str(tmp_path), bag=str(BAG), rerun=False, tf=False,
                     ros_args=["-r", "pack:__node:=backpack"])
    res = run_in_process(spec, timeout=120)
    s = summarize(tmp_path, res)
    assert s["complete"] and res["info"]["domain_id"] is not None     # private by default
    assert res["nodes"]["pack"]["name"] == "/loadcarriage/backpack"
    assert s["messages"]["/loadcarriage/pack/state"]["recorded"] == 151


def test_rerun_sink_switched_off_and_on_at_run_time(tmp_path, ros):
    """The Rerun node's ``enabled`` parameter is a run-time switch: off, messages are counted
    and not logged; on again, they are logged; a non-boolean value is refused."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from loadcarriage_ros.core.types import JOINTS
    from loadcarriage_ros.msg import JointLoads
    from loadcarriage_ros.ros.common import DATA_QOS
    from loadcarriage_ros.ros.rerun_node import RerunNode
    ctx = Context()
    rclpy.init(context=ctx, domain_id=_domain())
    node = RerunNode(tmp_path / "x.rrd", with_pack=False, flush_interval=0.1, context=ctx)
    peer = rclpy.create_node("peer", namespace="/loadcarriage", context=ctx)
    pub = peer.create_publisher(JointLoads, "joint_loads", DATA_QOS)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(peer)

    def burst(n, start):
        for k in range(start, start + n):
            m = JointLoads()
            m.header.stamp.sec, m.header.stamp.nanosec = k // 100, (k % 100) * 10_000_000
            m.frame = k
            m.names = [j[0] for j in JOINTS]
            m.force_x = m.force_y = m.moment = m.power = [0.0] * len(JOINTS)
            pub.publish(m)
        t_end = time.monotonic() + 20
        while node.received["joint_loads"] < start + n and time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)

    try:
        t_end = time.monotonic() + 10
        while pub.get_subscription_count() < 1 and time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
        bad = node.set_parameters([Parameter("enabled", value="off")])[0]
        assert not bad.successful
        assert node.set_parameters([Parameter("enabled", value=False)])[0].successful
        burst(20, 0)
        assert node.skipped_off == 20
        assert node.set_parameters([Parameter("enabled", value=True)])[0].successful
        burst(10, 20)
        t_end = time.monotonic() + 20
        while node.logged_messages < 10 and time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
        assert node.logged_messages == 10 and node.skipped_off == 20
        assert [c["changes"] for c in node.notes["parameter_changes"]] == [
            {"enabled": False}, {"enabled": True}]
    finally:
        node.finished = True
        node.finish()
        ex.shutdown()
        node.destroy_node()
        peer.destroy_node()
        rclpy.try_shutdown(context=ctx)


def test_a_standalone_source_refuses_a_namespace_another_source_feeds(tmp_path, ros):
    """`source_node` started by ros2 run / launch (no launcher to probe the domain) checks
    itself: another publisher on its segments topic makes it exit 2, naming that publisher."""
    import rclpy
    from rclpy.context import Context
    from loadcarriage_ros.msg import SegmentKinematics
    domain = _domain()
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    stray = rclpy.create_node("other_source", namespace="/subjectS", context=ctx)
    stray.create_publisher(SegmentKinematics, "/subjectS/segments", 10)
    try:
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
        p = subprocess.run([sys.executable, "-m", "loadcarriage_ros.ros.node_main", "source",
                            "--ros-args", "-r", "__ns:=/subjectS", "-p", f"graph.bag:={BAG}",
                            "-p", f"graph.output:={tmp_path}"], env=env, capture_output=True,
                           text=True, timeout=120)
    finally:
        stray.destroy_node()
        rclpy.try_shutdown(context=ctx)
    assert p.returncode == 2, p.stderr
    assert "/subjectS/segments (published by " in p.stderr and "/subjectS/other_source" in p.stderr
    assert "Traceback" not in p.stderr


def test_two_default_replays_started_at_once_stay_private(tmp_path, ros):
    """The issue's case: two `run` commands with default settings at once on one machine (a 10
    kg and a 20 kg pack) used to mix their messages. Each now runs in a private domain of its
    own and reports its own pack."""
    from loadcarriage_ros.io.recording import read_recording
    env_domain = _domain()
    runs = {}
    for mass in (10.0, 20.0):
        out = tmp_path / f"m{int(mass)}"
        runs[mass] = (out, _cli(["run", "--bag", str(BAG), "-o", str(out), "--pack-mass",
                                 str(mass), "--no-rerun", "--no-tf"], env_domain))
    domains = set()
    for mass, (out, p) in runs.items():
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err[-3000:]
        s = json.loads((out / "summary.json").read_text())
        assert s["complete"]
        domains.add(s["run"]["domain_id"])
        rec = read_recording(out / "recording")
        assert _rel(rec.scalar("/loadcarriage/pack/state", "u"), _batch(mass).pack.u) < 1e-9
    assert len(domains) == 2 and str(env_domain) not in {str(d) for d in domains}
