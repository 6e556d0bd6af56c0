"""The graph's topics and its node/inputs/outputs table, in one rclpy-free place (io: the
readers of recordings and bags, the Rerun dashboard and the run summary name the same topics).

Every topic name of the graph is written here once (relative names resolve under the node's
namespace, default :data:`NS`; names starting with ``/`` are global, as ROS tools expect), with
its message type. :data:`NODES` says, per node role, the topics it subscribes to (and from which
upstream role, for the end-of-stream protocol of ros/common.py), the topics it publishes and when
the node is part of a graph (always, with a pack, with the TF view, with the Rerun view).
From it, without rclpy:

* :func:`graph_roles` -- the roles a graph runs (in launch order),
* :func:`inputs_of` -- a role's subscriptions in a given graph (an input whose upstream role is
  not running is not subscribed: the inverse dynamics without a pack has no pack wrench),
* :func:`recorded_topics` -- what the recorder writes (every output, plus the shared global
  topics ``/diagnostics``, control, ``/tf``, ``/tf_static``; not ``/clock``),
* :func:`expected_subscribers` -- the subscriptions each output has once the graph is up (the
  source waits for them before it sends data).

ros/graph.py derives the launch, the recording and the readiness from these functions;
test/test_topology.py checks that the nodes' own subscriptions and publishers are the table's.
:func:`absolute` gives a topic's name in the default namespace (what a recording of a default
graph shows).
"""

from __future__ import annotations

from dataclasses import dataclass

NS = "/loadcarriage"          #: default namespace of a graph (``-r __ns:=...`` overrides it)
T_SEGMENTS = "segments"
T_KINEMATICS = "kinematics"
T_GAIT_EVENTS = "gait_events"
T_GAIT_PHASE = "gait_phase"
T_PACK_STATE = "pack/state"
T_PACK_WRENCH = "pack/wrench"
T_PACK_STRAPS = "pack/straps"
T_GROUND_RIGHT = "ground/right"
T_GROUND_LEFT = "ground/left"
T_JOINT_LOADS = "joint_loads"
T_ENERGETICS = "energetics"
CONTROL_TOPIC = "control"
T_DIAGNOSTICS = "/diagnostics"
T_CLOCK = "/clock"
T_TF = "/tf"
T_TF_STATIC = "/tf_static"
T_MARKERS = "markers"
T_WRENCH_RIGHT = "ground/right/wrench"
T_WRENCH_LEFT = "ground/left/wrench"

_LC = "loadcarriage_ros/msg/"
_WRENCH = "geometry_msgs/msg/WrenchStamped"
#: message type of every topic ("package/msg/Type")
TOPIC_TYPES: dict[str, str] = {
    T_SEGMENTS: _LC + "SegmentKinematics", T_KINEMATICS: _LC + "SegmentKinematics",
    T_GAIT_EVENTS: _LC + "GaitEvent", T_GAIT_PHASE: _LC + "GaitPhase",
    T_PACK_STATE: _LC + "PackState", T_PACK_WRENCH: _WRENCH, T_PACK_STRAPS: _LC + "StrapForces",
    T_GROUND_RIGHT: _LC + "GroundReaction", T_GROUND_LEFT: _LC + "GroundReaction",
    T_JOINT_LOADS: _LC + "JointLoads", T_ENERGETICS: _LC + "GaitCycleEnergetics",
    CONTROL_TOPIC: "std_msgs/msg/String", T_DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
    T_CLOCK: "rosgraph_msgs/msg/Clock", T_TF: "tf2_msgs/msg/TFMessage",
    T_TF_STATIC: "tf2_msgs/msg/TFMessage", T_MARKERS: "visualization_msgs/msg/MarkerArray",
    T_WRENCH_RIGHT: _WRENCH, T_WRENCH_LEFT: _WRENCH,
}


@dataclass(frozen=True)
class NodeIO:
    """One node role: its inputs ((topic, upstream role), ...), its outputs, and the graph
    feature it needs (None: always; "pack", "tf", "rerun")."""

    role: str
    inputs: tuple[tuple[str, str], ...] = ()
    outputs: tuple[str, ...] = ()
    needs: str | None = None


_KIN, _ID, _PACK = "kinematics", "inverse_dynamics", "pack"
#: the graph, in launch order (the recorder's inputs are every recorded topic: recorded_topics)
NODES: tuple[NodeIO, ...] = (
    # the replay source waits for the joint loads of older frames (flow control)
    NodeIO("source", ((T_JOINT_LOADS, _ID),), (T_SEGMENTS,)),
    NodeIO(_KIN, ((T_SEGMENTS, "source"),), (T_KINEMATICS, T_GAIT_EVENTS, T_GAIT_PHASE)),
    NodeIO(_PACK, ((T_KINEMATICS, _KIN),), (T_PACK_STATE, T_PACK_WRENCH, T_PACK_STRAPS), "pack"),
    NodeIO(_ID, ((T_KINEMATICS, _KIN), (T_GAIT_PHASE, _KIN), (T_PACK_WRENCH, _PACK)),
           (T_GROUND_RIGHT, T_GROUND_LEFT, T_JOINT_LOADS)),
    NodeIO("energetics", ((T_JOINT_LOADS, _ID), (T_GAIT_EVENTS, _KIN)), (T_ENERGETICS,)),
    NodeIO("viz", ((T_KINEMATICS, _KIN), (T_GROUND_RIGHT, _ID), (T_GROUND_LEFT, _ID),
                   (T_PACK_STATE, _PACK), (T_PACK_STRAPS, _PACK)),
           (T_MARKERS, T_WRENCH_RIGHT, T_WRENCH_LEFT, T_TF, T_TF_STATIC), "tf"),
    NodeIO("recorder"),
    NodeIO("rerun", ((T_KINEMATICS, _KIN), (T_GROUND_RIGHT, _ID), (T_GROUND_LEFT, _ID),
                     (T_JOINT_LOADS, _ID), (T_ENERGETICS, "energetics"), (T_PACK_STATE, _PACK),
                     (T_PACK_STRAPS, _PACK)), (), "rerun"),
)
ROLES = tuple(n.role for n in NODES)
_BY_ROLE = {n.role: n for n in NODES}

#: the data topics of a graph (relative): a publisher on one of them that is not part of the
#: graph is a foreign feed (another graph, a stray driver) and the graph refuses to start
DATA_TOPICS = tuple(t for r in ("source", _KIN, _PACK, _ID, "energetics")
                    for t in _BY_ROLE[r].outputs)
#: topics every graph shares with every other one (recorded whole, never counted as its own)
SHARED_TOPICS = (T_DIAGNOSTICS, CONTROL_TOPIC)


def _features(pack: bool, tf: bool, rerun: bool) -> set:
    return {f for f, on in (("pack", pack), ("tf", tf), ("rerun", rerun)) if on}


def graph_roles(pack: bool, tf: bool = False, rerun: bool = False) -> tuple[str, ...]:
    """The node roles of a graph, in launch order."""
    on = _features(pack, tf, rerun)
    return tuple(n.role for n in NODES if n.needs is None or n.needs in on)


def inputs_of(role: str, pack: bool, tf: bool = False,
              rerun: bool = False) -> tuple[tuple[str, str], ...]:
    """(topic, upstream role) a role subscribes to in this graph (the recorder: every recorded
    topic, upstream None for the shared and global ones)."""
    roles = graph_roles(pack, tf, rerun)
    if role == "recorder":
        return tuple((t, pub) for t, pub in recorded_topics(pack, tf))
    return tuple((t, up) for t, up in _BY_ROLE[role].inputs if up in roles)


def recorded_topics(pack: bool, tf: bool = False) -> tuple[tuple[str, str | None], ...]:
    """(topic, publishing role) of everything the recorder writes: the outputs of the graph's
    nodes (always-present nodes first, then the shared topics, then the optional nodes'), the
    publisher None for shared and global topics. /clock is not recorded: it repeats the data's
    own stamps."""
    roles = graph_roles(pack, tf)
    core = [(t, n.role) for n in NODES if n.needs is None and n.role in roles for t in n.outputs]
    extra = [(t, None if t.startswith("/") else n.role) for n in NODES
             if n.needs is not None and n.role in roles for t in n.outputs]
    return tuple(core + [(t, None) for t in SHARED_TOPICS] + extra)


def expected_subscribers(pack: bool, tf: bool = False, rerun: bool = False) -> dict[str, int]:
    """Subscriptions each output topic of the graph has once the whole graph is up: its
    subscribing nodes plus the recorder."""
    roles = graph_roles(pack, tf, rerun)
    recorded = {t for t, _ in recorded_topics(pack, tf)}
    out: dict[str, int] = {}
    for role in roles:
        for t in _BY_ROLE[role].outputs:
            out[t] = int(t in recorded) + sum(
                t in dict(inputs_of(r, pack, tf, rerun)) for r in roles if r != "recorder")
    return out


def absolute(topic: str, namespace: str = NS) -> str:
    """A relative topic under ``namespace`` (global topics stay as they are)."""
    return topic if topic.startswith("/") else f"{namespace.rstrip('/')}/{topic}"


def message_class(topic: str):
    """The message class of a topic (imports its interface package; needs a ROS install)."""
    import importlib
    pkg, _, name = TOPIC_TYPES[topic].split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)
