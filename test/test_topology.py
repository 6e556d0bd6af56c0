"""The graph's node/inputs/outputs table (io/topics.py): rclpy-free, and what the nodes
really subscribe to and publish."""

from __future__ import annotations

import itertools
import subprocess
import sys

import pytest

from loadcarriage_ros.io import topics as T


def test_topology_imports_without_rclpy():
    code = ("import sys; import loadcarriage_ros.io.topics as t; "
            "assert 'rclpy' not in sys.modules, 'rclpy imported'; print(len(t.NODES))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


@pytest.mark.parametrize("pack,tf,rerun", list(itertools.product([False, True], repeat=3)))
def test_expected_subscribers_count_the_subscribing_nodes_and_the_recorder(pack, tf, rerun):
    roles = T.graph_roles(pack, tf, rerun)
    assert ("pack" in roles) == pack and ("viz" in roles) == tf and ("rerun" in roles) == rerun
    exp = T.expected_subscribers(pack, tf, rerun)
    recorded = dict(T.recorded_topics(pack, tf))
    for role in roles:
        for topic, up in T.inputs_of(role, pack, tf, rerun):
            assert up is None or up in roles, (role, topic, up)
            if up is not None and role != "recorder":
                assert topic in T.NODES[T.ROLES.index(up)].outputs
    for topic, n in exp.items():
        subs = [r for r in roles if r != "recorder" and topic in dict(T.inputs_of(r, pack, tf,
                                                                                  rerun))]
        assert n == len(subs) + (topic in recorded)
    # every graph topic is recorded; /clock never is
    assert set(exp) <= set(recorded) and T.T_CLOCK not in recorded
    assert ("pack/wrench" in dict(T.inputs_of("inverse_dynamics", pack))) == pack


@pytest.fixture(scope="module")
def rclpy_context(ros):
    import random
    import time

    import rclpy
    from rclpy.signals import SignalHandlerOptions
    own = not rclpy.ok()
    if own:
        rclpy.init(args=[], domain_id=random.Random(time.time_ns()).randint(150, 199),
                   signal_handler_options=SignalHandlerOptions.NO)
    yield
    if own:
        rclpy.try_shutdown()


@pytest.mark.parametrize("pack", [True, False])
def test_nodes_subscribe_and_publish_what_the_table_says(rclpy_context, pack):
    from loadcarriage_ros.core.pipeline import load_config
    from loadcarriage_ros.ros.energetics_node import EnergeticsNode
    from loadcarriage_ros.ros.id_node import InverseDynamicsNode
    from loadcarriage_ros.ros.kinematics_node import KinematicsNode
    from loadcarriage_ros.ros.pack_node import PackNode
    from loadcarriage_ros.ros.tf_node import TfNode
    cfg = load_config(body_mass=72.6, pack="config" if pack else None)
    sfx = "p" if pack else "n"
    nodes = {"kinematics": KinematicsNode(cfg, 60.0, name=f"topo_kin_{sfx}"),
             "inverse_dynamics": InverseDynamicsNode(cfg, with_pack=pack, name=f"topo_id_{sfx}"),
             "energetics": EnergeticsNode(name=f"topo_en_{sfx}"),
             "viz": TfNode(cfg.pack, name=f"topo_viz_{sfx}")}
    if pack:
        nodes["pack"] = PackNode(cfg.pack, name=f"topo_pack_{sfx}")
    try:
        for role, node in nodes.items():
            want_in = {node.resolve_topic_name(t): up
                       for t, up in T.inputs_of(role, pack, tf=True)}
            assert dict(node._inputs) == want_in, role
            assert set(node._outputs) == set(T.NODES[T.ROLES.index(role)].outputs), role
    finally:
        for node in nodes.values():
            node.destroy_node()
