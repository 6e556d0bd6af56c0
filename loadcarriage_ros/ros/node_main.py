"""One node of the graph in its own process: ``python -m loadcarriage_ros.ros.node_main NAME SPEC``,
or standalone as a ROS executable (``ros2 run loadcarriage_ros pack_node --ros-args ...``; the
``<role>_node`` console scripts and the colcon install's lib/loadcarriage_ros/<role>_node).

Standalone, the graph's definition comes from ROS parameters ``graph.*`` of the node
(``GRAPH_PARAMS``: ``graph.bag``, ``graph.output``, ...; give them to every node of the graph,
e.g. with ``/**`` in a params file, as launch/loadcarriage.launch.py does); the node's own
parameters (``kinematics.cutoff_hz``, ``suspension.b1``, ...) as usual.

Builds the node from the GraphSpec (exactly as the in-process graph does), spins it
(executor.make_executor, spun with a timeout; never MultiThreadedExecutor), and exits once the
recorder has announced the end of the recording (the recorder itself once its bag is closed), or
on SIGINT/SIGTERM after flushing. Writes its report to ``OUTPUT/nodes/NAME.json``.
"""

from __future__ import annotations

import json
import signal
import sys
from pathlib import Path


#: graph.* ROS parameters of a standalone node -> (default, description); "" / 0 = not given
GRAPH_PARAMS = {
    "bag": ("", "segment bag to replay (or graph.live)"),
    "live": ("", "live mocap config YAML (instead of graph.bag)"),
    "output": ("", "output folder (recording/, nodes/)"),
    "body_mass": (0.0, "body mass, kg (0: from the bag)"),
    "pack": (True, "carry the pack (a pack node runs)"),
    "pack_config": ("", "pack YAML (default: the pipeline config's)"),
    "pack_mass": (0.0, "pack mass, kg (0: the pack config's)"),
    "pipeline_config": ("", "pipeline YAML (default: the installed config/pipeline.yaml)"),
    "loop": (1, "replay one gait cycle N times"),
    "speed": (0.0, "replay speed (0: as fast as the graph takes it)"),
    "window": (48, "frames in flight before the source waits"),
    "end_timeout": (10.0, "end-of-stream timeout, s"),
    "rerun": (False, "a Rerun node runs"),
    "rerun_sink": ("save", "Rerun sink: save | spawn | serve"),
    "tf": (True, "the TF / MarkerArray node runs"),
}


def spec_from_parameters(name: str, ros_args: list[str]):
    """A GraphSpec from the ``graph.*`` ROS parameters the node called ``name`` is given (read by
    a short-lived node of that name, so per-node and ``/**`` params-file entries both apply)."""
    import rclpy
    from ..core.errors import ConfigError
    from .common import NS
    from .graph import GraphSpec
    boot = rclpy.create_node(name, namespace=NS, allow_undeclared_parameters=True,
                             automatically_declare_parameters_from_overrides=True,
                             start_parameter_services=False)
    try:
        got = {}
        for key, (default, _desc) in GRAPH_PARAMS.items():
            if boot.has_parameter(f"graph.{key}"):
                v = boot.get_parameter(f"graph.{key}").value
                if type(default) is float and isinstance(v, int) and not isinstance(v, bool):
                    v = float(v)
                if type(v) is not type(default):
                    raise ConfigError(f"node {name}: parameter graph.{key} = {v!r}: expected a "
                                      f"{type(default).__name__}")
                got[key] = v
    finally:
        boot.destroy_node()
    vals = {k: got.get(k, d) for k, (d, _) in GRAPH_PARAMS.items()}
    if not vals["output"]:
        raise ConfigError(f"node {name}: parameter graph.output is not set (the graph's output "
                          "folder)")
    if not vals["bag"] and not vals["live"]:
        raise ConfigError(f"node {name}: set parameter graph.bag (replay) or graph.live")
    opt = {k: (vals[k] or None) for k in ("bag", "live", "pack_config", "pipeline_config",
                                          "body_mass", "pack_mass")}
    return GraphSpec(output=vals["output"], loop=vals["loop"], speed=vals["speed"],
                     window=vals["window"], end_timeout=vals["end_timeout"], pack=vals["pack"],
                     rerun=vals["rerun"], rerun_sink=vals["rerun_sink"], tf=vals["tf"],
                     private=False, ros_args=list(ros_args), **opt)


#: the nodes whose streaming stages load compiled kernels when they are built
ANALYSIS_ROLES = ("kinematics", "pack", "inverse_dynamics", "energetics")


def _warm_live_stages(spec, cfg, rate_hz: float) -> float | None:
    """A live analysis node in its own process loads its stages' kernels before it spins (and
    so before it announces ready), as the one-process live source does for its whole process
    (mocap_node.warm_stages): its stage is built at the stream's first frame (the segment names
    come with it), where loading the kernels made the first outputs up to 0.55 s late on the
    2-core machine, the lateness draining over the first ~65 frames (bench_latency --modes
    processes, biofeedback recipe: total p99 0.51-0.52 s over 1 176 frames without, 64 ms
    with)."""
    from ..io.mocap import LiveConfig
    from .mocap_node import warm_stages
    live = LiveConfig.from_yaml(spec.live)
    return warm_stages(cfg, live.names, rate_hz, live.floor_y)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    own_ros_args = []
    if "--ros-args" in argv:       # ROS arguments of this process (as ros2 run passes them)
        i = argv.index("--ros-args")
        argv, own_ros_args = argv[:i], [a for a in argv[i + 1:] if a != "--ros-args"]
    if len(argv) not in (1, 2):
        print("usage: python -m loadcarriage_ros.ros.node_main NAME [SPEC.json] [--ros-args ...]",
              file=sys.stderr)
        return 2
    name = argv[0]
    spec_path = argv[1] if len(argv) == 2 else None
    import rclpy
    from .executor import make_executor
    from std_msgs.msg import String

    from ..core.errors import LoadCarriageError
    from .common import CONTROL_QOS, CONTROL_TOPIC
    from .graph import GraphSpec, build_node, pipeline_config, source_frames, _rate_of

    stop = {"flag": False}

    def on_signal(_s, _f):
        stop["flag"] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    from dataclasses import replace
    from rclpy.signals import SignalHandlerOptions
    from .graph import NODE_NAMES, init_ros
    if name not in NODE_NAMES:
        print(f"{name}: error: unknown node; known: {', '.join(NODE_NAMES)}", file=sys.stderr)
        return 2
    try:
        if spec_path is None:          # standalone: ROS arguments first, the graph from them
            init_ros(GraphSpec(output="", ros_args=own_ros_args), None,
                     signal_handler_options=SignalHandlerOptions.NO)
            spec = spec_from_parameters(name, own_ros_args)
        else:
            spec = GraphSpec.from_json(Path(spec_path).read_text())
            spec = replace(spec, ros_args=list(spec.ros_args) + own_ros_args)
        cfg = pipeline_config(spec)
        frames, info = source_frames(spec, cfg)
        if spec_path is not None:
            init_ros(spec, spec.domain_id, signal_handler_options=SignalHandlerOptions.NO)
        rate = _rate_of(frames, info)      # a live source: the stream's rate after decimation
        node = build_node(name, spec, cfg, frames if name in ("source", "kinematics") else None,
                          rate)
        if spec.live and name in ANALYSIS_ROLES:
            node.notes["warm_stages_s"] = _warm_live_stages(spec, cfg, rate)
    except LoadCarriageError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    import time as _time
    from .common import T_SEGMENTS, _fq

    def foreign_feeds() -> dict:
        """A second publisher on one of the node's inputs (or, for the source, on its own
        segments output): another graph or driver in this namespace."""
        found = node.foreign_publishers()
        if name == "source":
            topic = node.resolve_topic_name(T_SEGMENTS)
            pubs = node.get_publishers_info_by_topic(topic)
            if len(pubs) > 1:
                found[topic] = sorted(_fq(p.node_namespace, p.node_name) for p in pubs)
        return found

    def refuse(found: dict) -> int:
        # DDS can know a publisher before its node's name (rmw reports
        # _NODE_NAME_UNKNOWN_ until the participant's node info arrives): wait briefly for the
        # name, so that the refusal says which node feeds the topic
        deadline = _time.monotonic() + 3.0
        while any("_UNKNOWN_" in n for ns in found.values() for n in ns) \
                and _time.monotonic() < deadline:
            _time.sleep(0.1)
            found = foreign_feeds() or found
        print(f"{name}: error: other publishers already feed this graph's topics: "
              + "; ".join(f"{t} (published by {', '.join(n)})" for t, n in sorted(found.items()))
              + "; give this graph its own namespace (-r __ns:=/subject2)", file=sys.stderr)
        return 2

    if spec_path is None:
        # standalone (ros2 run / launch): no launcher probed the domain, so the node does, for a
        # discovery window before it spins; the source goes on checking until its first frame
        t_end = _time.monotonic() + spec.discovery_s
        while _time.monotonic() < t_end:
            _time.sleep(0.05)
        found = foreign_feeds()
        if found:
            node.destroy_node()
            rclpy.try_shutdown()
            return refuse(found)
    recorder_done = {"flag": False}

    def on_control(msg):
        try:
            doc = json.loads(msg.data)
        except ValueError:
            return
        if doc.get("node") == "recorder" and doc.get("event") == "end":
            recorder_done["flag"] = True

    node.create_subscription(String, CONTROL_TOPIC, on_control, CONTROL_QOS)
    ex = make_executor()
    ex.add_node(node)
    from .heap import freeze_heap
    node.notes["gc_frozen"] = freeze_heap()      # the built node's heap (ros/heap.py)
    next_check = _time.monotonic() + 0.5
    try:
        while True:
            ex.spin_once(timeout_sec=0.05)
            if spec_path is None and name == "source" and getattr(node, "next", 1) == 0 \
                    and _time.monotonic() > next_check:
                next_check = _time.monotonic() + 0.5
                found = foreign_feeds()          # discovery can be slow on a loaded machine
                if found:
                    return refuse(found)         # (the finally below cleans up)
            if stop["flag"]:
                if name == "source" and not getattr(node, "done", True):
                    node.stop_early()       # end of stream; downstream drains and finishes
                    stop["flag"] = False
                    continue
                break
            if name == "recorder" and node.closed:
                break
            if name == "rerun":
                if node.finished:
                    break
            elif recorder_done["flag"] and name != "recorder":
                break
        if name == "recorder":
            node.stop()
        elif not node.finished and name != "source":
            node.finished = True
            node.finish()
            node.announce_end()
        for _ in range(10):          # let reliable messages and the end notice go out
            ex.spin_once(timeout_sec=0.02)
        report = node.report()
        out = Path(spec.output) / "nodes" / f"{name}.json"
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(report, indent=1, default=str))
    finally:
        ex.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _entry(role: str):
    def run() -> None:
        sys.exit(main([role] + sys.argv[1:]))
    run.__name__ = f"{role}_node"
    return run


#: console entry points (setup.py) and colcon executables: ``<role>_node [--ros-args ...]``
source_node = _entry("source")
kinematics_node = _entry("kinematics")
pack_node = _entry("pack")
inverse_dynamics_node = _entry("inverse_dynamics")
energetics_node = _entry("energetics")
viz_node = _entry("viz")
recorder_node = _entry("recorder")
rerun_node = _entry("rerun")


if __name__ == "__main__":
    sys.exit(main())
