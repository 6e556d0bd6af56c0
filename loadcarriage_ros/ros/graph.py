"""The node graph: builds the nodes from one JSON-able spec, runs them in one process
(executor.make_executor) or each in its own process, and waits for an exact end of stream.

    source (bag replay | live mocap) -> kinematics -> pack -> inverse_dynamics -> energetics
                                              \\______________/            recorder (all topics)

The spec (``GraphSpec``) holds everything a node needs to build itself, so a node started in a
child process (``python -m loadcarriage_ros.ros.node_main NAME SPEC.json``) is configured
exactly like the in-process one.

Names and privacy: the nodes live in ``spec.namespace`` (default ``/loadcarriage``) with
relative topic names; ``spec.ros_args`` (what follows ``--ros-args`` on the command line:
remaps, ``__ns``, ``-p``, ``--params-file``) go to ``rclpy.init`` of every process, so they act
as on any ROS node. A REPLAY is private by default: unless a domain or a namespace is given, it
runs in a ROS domain of its own, picked among 215..232 then 1..101 where a probe sees no other
node, so two replays started at once never hear each other. Every graph first probes its domain and refuses
to start (ConfigError naming them) when publishers already feed its topics in its namespace;
while running, each node watches its inputs for a second publisher (diagnostics ERROR).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ..core.errors import ConfigError, DataError
from ..core.pack import PackModel
from ..core.pipeline import PipelineConfig, load_config, loop_cycle_rows, loop_frames
from ..core.types import SegmentFrames
from ..io import topics

NODE_NAMES = topics.ROLES         #: every node role, in launch order (io/topics.py)
RRD_NAME = "dashboard.rrd"   #: the Rerun recording the graph writes into its output folder


@dataclass
class GraphSpec:
    """Everything that defines one run of the graph (JSON-serialisable)."""

    output: str
    bag: str | None = None
    live: str | None = None                 # live mocap config YAML (instead of ``bag``)
    body_mass: float | None = None
    pipeline_config: str | None = None      # default config/pipeline.yaml
    overrides: dict = field(default_factory=dict)
    pack: bool = True
    pack_config: str | None = None          # default: the pipeline config's pack.model
    pack_mass: float | None = None
    loop: int = 1
    speed: float = 0.0
    window: int = 48
    end_timeout: float = 10.0
    rerun: bool = False
    tf: bool = True                         # the TF / MarkerArray node (ros/tf_node.py)
    rerun_sink: str = "save"                # save (OUTPUT/dashboard.rrd) | spawn | serve
    rerun_bind: str = "127.0.0.1"           # spawn/serve: the viewer's bind address (opt-in)
    rerun_port: int = 9876                  # spawn/serve: the viewer's gRPC port
    rerun_web_port: int = 9090              # serve: the web viewer's HTTP port
    domain_id: int | None = None            # ROS_DOMAIN_ID for this graph (None: environment)
    # --processes: a command prefix per node, e.g. {"source": ["ip", "netns", "exec", "lab1"]}
    # or ["ssh", "host2"] to start a node on another machine of a lab network
    node_prefix: dict = field(default_factory=dict)
    node_env: dict = field(default_factory=dict)   # extra environment of the node processes
    namespace: str = topics.NS              # ROS namespace of the nodes (``-r __ns:=`` wins)
    ros_args: list = field(default_factory=list)   # ROS arguments (after ``--ros-args``)
    private: bool | None = None             # own domain; None: a replay without domain/namespace
    discovery_s: float = 1.0                # how long the start-up probe listens, s
    # live: the highest rate the graph processes; a faster camera stream is decimated by the
    # smallest integer factor that brings it to or below this (0: never decimate);
    # see live_decimation and ros/mocap_node.py
    max_rate_hz: float = 125.0
    # live: seconds an unanswered frame may wait for its joint loads once the frame that
    # releases it is out, before the source sheds new frames (counted; 0: never shed)
    max_backlog_s: float = 2.0

    def to_json(self) -> str:
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str) -> "GraphSpec":
        return cls(**json.loads(text))


def pipeline_config(spec: GraphSpec) -> PipelineConfig:
    """The PipelineConfig of a spec (body mass from the spec or the bag's metadata)."""
    mass = spec.body_mass
    if mass is None and spec.live:
        from ..io.mocap import LiveConfig
        mass = LiveConfig.from_yaml(spec.live).body_mass
    if mass is None and spec.bag and Path(spec.bag).is_dir():
        from ..io.trial import bag_body_mass
        mass = bag_body_mass(spec.bag)
    if mass is None:
        raise ConfigError("the body mass is not known: pass --mass (the bag does not say)")
    pack: PackModel | None | str
    if not spec.pack:
        pack = None
    elif spec.pack_config:
        pack = PackModel.from_yaml(spec.pack_config)
    else:
        pack = "config"
    cfg = load_config(spec.pipeline_config, overrides=spec.overrides, body_mass=mass, pack=pack)
    if cfg.pack is not None and spec.pack_mass is not None:
        # K = k K0 and zeta kept, inertia scaled; b1 kept for a pack with no linear spring
        # (K <= 0, zeta undefined); a mass <= 0 is refused naming the pack model
        cfg = cfg.with_pack(cfg.pack.with_mass(spec.pack_mass))
    if cfg.lag_frames is None:
        raise ConfigError("the graph streams: kinematics.lag_frames must be a number of frames")
    return cfg


def source_frames(spec: GraphSpec, cfg: PipelineConfig) -> tuple[SegmentFrames | None, dict]:
    """The frames the replay source publishes: the bag, or one gait cycle of it looped.
    (None for a live source.)"""
    from ..io.bag import read_segment_bag
    if spec.live:
        from ..io.mocap import LiveConfig
        live = LiveConfig.from_yaml(spec.live)
        factor = live_decimation(live.rate_hz, spec.max_rate_hz)
        return None, {"live": str(spec.live), "stream_rate_hz": live.rate_hz,
                      "decimate": factor, "rate_hz": live.rate_hz / factor}
    if not spec.bag:
        raise ConfigError("no --bag to replay and no --live config")
    return loop_bag(read_segment_bag(spec.bag), spec, cfg)


def live_decimation(stream_rate_hz: float, max_rate_hz: float) -> int:
    """The integer factor a live stream of ``stream_rate_hz`` (the live config's camera rate,
    which the frame assembler's grid locks to) is decimated by so that the graph processes at
    most ``max_rate_hz`` frames per second: the smallest n >= 1 with rate / n <= max_rate_hz
    (1 when ``max_rate_hz`` <= 0). 1 kHz with the default 125 Hz: 8 (125 Hz processed); 120 or
    60 Hz: 1 (every frame). Keeping every n-th camera frame is decimation without an
    anti-alias filter: the kinematics' low-pass (6 Hz by default) is far below the processing
    rate's Nyquist frequency, and gait spectra have little above it."""
    import math
    if not max_rate_hz or max_rate_hz <= 0:
        return 1
    if not (math.isfinite(stream_rate_hz) and stream_rate_hz > 0):
        raise ConfigError(f"live stream rate {stream_rate_hz!r} Hz: expected a positive number")
    return max(1, math.ceil(stream_rate_hz / float(max_rate_hz) - 1e-9))


def loop_bag(frames: SegmentFrames, spec: GraphSpec, cfg: PipelineConfig):
    """The bag's frames, or (``spec.loop`` > 1) its first complete gait cycle looped."""
    info: dict = {"bag": str(spec.bag), "bag_frames": len(frames), "loop": spec.loop}
    if spec.loop and spec.loop > 1:
        rows = loop_cycle_rows(frames, cfg)
        if rows is None:
            raise DataError(f"{spec.bag}: no complete gait cycle to loop (--loop needs one)")
        frames = loop_frames(frames, rows[0], rows[1], int(spec.loop))
        info["loop_rows"] = list(rows)
    info["frames"] = len(frames)
    return frames, info


def recorded_topics(cfg: PipelineConfig, *, tf: bool = False):
    """(topic, message class, publishing node) of everything the recorder writes (``tf``: the
    TF / MarkerArray node runs), from the graph's table (io/topics.py). /clock is not
    recorded: it repeats the data's own stamps."""
    return [(t, topics.message_class(t), pub)
            for t, pub in topics.recorded_topics(cfg.pack is not None, tf)]


def expected_subscribers(cfg: PipelineConfig, spec: GraphSpec | None = None) -> dict[str, int]:
    """Subscriptions each graph topic has once the whole graph is up (the source waits for
    them), from the graph's table (io/topics.py)."""
    return topics.expected_subscribers(cfg.pack is not None,
                                         tf=spec is not None and bool(spec.tf),
                                         rerun=spec is not None and bool(spec.rerun))


def node_names(cfg: PipelineConfig, spec: GraphSpec) -> tuple[str, ...]:
    return topics.graph_roles(cfg.pack is not None, tf=bool(spec.tf), rerun=bool(spec.rerun))


def build_node(name: str, spec: GraphSpec, cfg: PipelineConfig, frames: SegmentFrames | None,
               rate_hz: float, **node_kw):
    """One node of the graph, configured from the spec (and told which subscriptions its
    outputs will have, so it can announce when it is ready)."""
    node = _build_node(name, spec, cfg, frames, rate_hz, **node_kw)
    if name != "source":
        node.expect_subscribers(expected_subscribers(cfg, spec))
    return node


def _build_node(name: str, spec: GraphSpec, cfg: PipelineConfig, frames: SegmentFrames | None,
                rate_hz: float, **node_kw):
    from . import common as c
    kw = {"end_timeout": spec.end_timeout, "namespace": spec.namespace, **node_kw}
    if name == "source" and spec.live:
        from ..io.mocap import LiveConfig
        from .mocap_node import MocapSource
        live = LiveConfig.from_yaml(spec.live)
        factor = live_decimation(live.rate_hz, spec.max_rate_hz)
        shed = spec.max_backlog_s and spec.max_backlog_s > 0
        return MocapSource(live, decimate=factor,
                           max_backlog_s=float(spec.max_backlog_s) if shed else None,
                           release_frames=live_release_frames(cfg, live.rate_hz / factor),
                           max_shed_run=max(1, int(cfg.max_gap) - 1), **kw)
    if name == "source":
        from .source_node import ReplaySource
        return ReplaySource(frames, speed=spec.speed, window=spec.window,
                            expected_subscribers={
                                t: n for t, n in expected_subscribers(cfg, spec).items()
                                if t == c.T_SEGMENTS},
                            wait_ready=tuple(n for n in node_names(cfg, spec)
                                             if n not in ("source", "rerun")),
                            publish_clock=publishes_clock(spec), **kw)
    if name == "kinematics":
        from .kinematics_node import KinematicsNode
        if frames is not None and not spec.live:
            # a replay's names and floor are known: the stage is set up before the stream
            kw.update(names=frames.names, floor_y=float(frames.floor_y))
        return KinematicsNode(cfg, rate_hz, **kw)
    if name == "pack":
        from .pack_node import PackNode
        return PackNode(cfg.pack, cfg.substeps, cfg.pack_start, **kw)
    if name == "inverse_dynamics":
        from .id_node import InverseDynamicsNode
        return InverseDynamicsNode(cfg, with_pack=cfg.pack is not None, **kw)
    if name == "energetics":
        from .energetics_node import EnergeticsNode
        return EnergeticsNode(cfg.gait["cycle_foot"], **kw)
    if name == "recorder":
        from ..io.timebase import stamp_ns as _stamp_ns
        from .recorder_node import RecorderNode
        return RecorderNode(Path(spec.output) / "recording", recorded_topics(cfg, tf=spec.tf),
                            log_clock="receive" if spec.live else "data",
                            start_ns=0 if frames is None else _stamp_ns(frames.t[0]),
                            **kw)
    if name == "viz":
        from .tf_node import TfNode
        return TfNode(cfg.pack, **kw)
    if name == "rerun":
        from .rerun_node import RerunNode
        return RerunNode(Path(spec.output) / RRD_NAME, with_pack=cfg.pack is not None,
                         sink=spec.rerun_sink, bind=spec.rerun_bind, port=spec.rerun_port,
                         web_port=spec.rerun_web_port, **kw)
    raise ConfigError(f"unknown node {name!r}; known: {NODE_NAMES}")


def live_release_frames(cfg: PipelineConfig, rate_hz: float) -> int:
    """Frames after frame k the analysis needs before it answers frame k (its joint loads):
    the kinematics' fixed lag plus the contact tracker's confirmation delay, at the
    processing rate ``rate_hz``."""
    from ..core.gait import ContactTracker
    return int(cfg.lag_frames) + ContactTracker(rate_hz, **cfg.detector_params,
                                                **cfg.contact_params).delay_frames


def _rate_of(frames: SegmentFrames | None, info: dict | None = None) -> float:
    if frames is None:
        return float(info["rate_hz"])
    from ..core.kinematics import estimate_rate
    return estimate_rate(frames.t)


class _Stop:
    """Signal handler: the first signal asks for a clean stop, later ones are counted."""

    def __init__(self):
        self.requested = False
        self.signal: int | None = None
        self.count = 0

    def __call__(self, signum, _frame):
        if self.requested:
            self.count += 1
        self.requested = True
        self.signal = signum


def build_nodes(spec: GraphSpec, cfg, frames, rate: float, nodes: dict) -> dict:
    """Every node of the one-process graph into ``nodes`` (name -> node), downstream first so
    every subscription exists before the source starts publishing; a live source warms the
    stages of this process's nodes (mocap_node.warm_stages). If one fails to build (e.g. a bad
    ROS parameter) the recorder discards its empty recording, which would make the corrected
    re-run refuse the output folder, and the error propagates (the nodes built so far stay in
    ``nodes`` for the caller to destroy)."""
    try:
        for name in reversed(node_names(cfg, spec)):
            warm = {"pipeline": cfg} if name == "source" and spec.live else {}
            nodes[name] = build_node(name, spec, cfg, frames, rate, **warm)
    except BaseException:
        if "recorder" in nodes:
            nodes["recorder"].discard()
        raise
    return nodes


def run_in_process(spec: GraphSpec, *, timeout: float | None = None) -> dict:
    """Run the whole graph in this process; returns the node reports and timings."""
    import rclpy
    from .executor import make_executor
    import gc
    from .heap import freeze_heap, thaw_heap

    cfg = pipeline_config(spec)
    frames, info = source_frames(spec, cfg)
    rate = _rate_of(frames, info)
    Path(spec.output).mkdir(parents=True, exist_ok=True)
    stop = _Stop()
    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    own_context = not rclpy.ok()
    domain = spec.domain_id
    if own_context:
        from rclpy.signals import SignalHandlerOptions
        domain = choose_domain(spec)
        init_ros(spec, domain, signal_handler_options=SignalHandlerOptions.NO)
    info.update({"namespace": graph_namespace(spec), "domain_id": domain})
    nodes = {}
    executor = make_executor()
    t0 = time.monotonic()
    frozen_before = gc.get_freeze_count()
    try:
        build_nodes(spec, cfg, frames, rate, nodes)
        for node in nodes.values():
            executor.add_node(node)
        # the built graph's heap out of the collector's full passes (ros/heap.py)
        info["gc_frozen"] = freeze_heap()
        recorder = nodes["recorder"]
        deadline = None if timeout is None else t0 + timeout
        stopping_since = None
        viewer = nodes.get("rerun")
        while not (recorder.closed and (viewer is None or viewer.finished)):
            executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            if deadline is not None and now > deadline and stopping_since is None:
                info["timed_out"] = True
                stop.requested = True
            if stop.requested and stopping_since is None:
                # first Ctrl-C / SIGTERM / timeout: end the stream here and let it drain
                stopping_since = now
                stop.count = 0
                nodes["source"].stop_early()
            if stopping_since is not None and (stop.count > 0 or now - stopping_since > 15.0):
                break           # a second signal, or the drain takes too long
        interrupted = stopping_since is not None
        recorder.stop()
        if viewer is not None and not viewer.finished:
            viewer.finished = True
            viewer.finish()
        wall = time.monotonic() - t0
        reports = {n: node.report() for n, node in nodes.items()}
    finally:
        for node in nodes.values():
            executor.remove_node(node)
            node.destroy_node()
        if own_context:
            rclpy.try_shutdown()
        for s, h in old.items():
            signal.signal(s, h)
        thaw_heap(frozen_before)
    info.update({"mode": "one process", "wall_s": wall, "interrupted": interrupted,
                 "signal": stop.signal, "rate_hz": rate})
    return {"info": info, "nodes": reports}


def _child_env(spec: GraphSpec) -> dict[str, str]:
    env = os.environ.copy()
    env.update({str(k): str(v) for k, v in spec.node_env.items()})
    if spec.domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(int(spec.domain_id))
    return env


# -- names, ROS arguments, privacy ---------------------------------------------------------------
def ros_arg_namespace(ros_args) -> str | None:
    """The namespace a global ``-r __ns:=/x`` (or ``--remap``) among ``ros_args`` sets, if any."""
    args = list(ros_args or [])
    for i, a in enumerate(args[:-1]):
        if a in ("-r", "--remap") and args[i + 1].startswith("__ns:="):
            ns = args[i + 1].split(":=", 1)[1]
            return ns if ns.startswith("/") else "/" + ns
    return None


def graph_namespace(spec: GraphSpec) -> str:
    return ros_arg_namespace(spec.ros_args) or spec.namespace


def rclpy_args(spec: GraphSpec, argv0: str = "loadcarriage") -> list[str]:
    return [argv0, "--ros-args", *map(str, spec.ros_args)] if spec.ros_args else [argv0]


def init_ros(spec: GraphSpec, domain: int | None, *, context=None, **kw) -> None:
    """``rclpy.init`` with the spec's ROS arguments; a malformed argument or a missing params
    file is a ConfigError naming the arguments (not a traceback)."""
    import rclpy
    if domain is not None:
        kw["domain_id"] = int(domain)
    try:
        rclpy.init(args=rclpy_args(spec), context=context, **kw)
    except Exception as exc:              # rclpy raises its own RCL error types here
        raise ConfigError(f"--ros-args {' '.join(map(str, spec.ros_args))}: {exc}") from None


def publishes_clock(spec: GraphSpec) -> bool:
    """A replay drives /clock only when it is alone in its domain (private)."""
    return bool(spec.live) or is_private(spec)


def is_private(spec: GraphSpec) -> bool:
    if spec.private is not None:
        return bool(spec.private)
    return (spec.live is None and spec.domain_id is None
            and ros_arg_namespace(spec.ros_args) is None)


def probe(spec: GraphSpec, domain: int | None, *, private: bool) -> list[str]:
    """Listen ``spec.discovery_s`` s in ``domain`` (own context, graph namespace and ROS
    arguments) and return what stands in the graph's way: any other node (``private``), or the
    publishers already on the graph's data topics in its namespace."""
    import rclpy
    from rclpy.context import Context
    from . import common as c
    ctx = Context()
    init_ros(spec, domain, context=ctx)
    name = f"loadcarriage_probe_{os.getpid()}"
    node = rclpy.create_node(name, namespace=spec.namespace, context=ctx,
                             start_parameter_services=False, enable_rosout=False)
    found: list[str] = []
    try:
        t_end = time.monotonic() + spec.discovery_s
        while time.monotonic() < t_end:
            time.sleep(0.05)
            if private:
                others = [f"{ns.rstrip('/')}/{n}" for n, ns in
                          node.get_node_names_and_namespaces() if n != name]
                if others:
                    return sorted(set(others))
        if not private:
            for t in c.DATA_TOPICS:
                topic = c._resolve(node, t)
                pubs = node.get_publishers_info_by_topic(topic)
                if pubs:
                    found.append(f"{topic} (published by "
                                 f"{', '.join(sorted(c._fq(p.node_namespace, p.node_name) for p in pubs))})")
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    return found


def choose_domain(spec: GraphSpec) -> int | None:
    """The domain the graph runs in: a free private one (replay default), else the spec's or
    the environment's after checking that nothing foreign publishes on the graph's topics."""
    if is_private(spec):
        import random
        env = os.environ.get("ROS_DOMAIN_ID")
        rng = random.Random(os.getpid() * 1_000_003 + time.time_ns())
        # the safe ROS_DOMAIN_IDs on Linux are 0..101 and 215..232 (docs.ros.org, "The ROS
        # DOMAIN ID"); 215..232 first, since people and test suites pick from the low range
        high = [d for d in range(215, 233) if str(d) != env]
        low = [d for d in range(1, 102) if str(d) != env]
        rng.shuffle(high)
        rng.shuffle(low)
        candidates = high[:5] + low
        busy = {}
        for d in candidates[:8]:
            others = probe(spec, d, private=True)
            if not others:
                return d
            busy[d] = others[:3]
        raise ConfigError(f"no free ROS domain for a private replay (busy: {busy}); pass "
                          "--domain-id N or a namespace (--ros-args -r __ns:=/name)")
    found = probe(spec, spec.domain_id, private=False)
    if found:
        ns = graph_namespace(spec)
        raise ConfigError(f"the graph's topics in namespace {ns} already have publishers: "
                          f"{'; '.join(found)}; another graph or driver runs there: give this "
                          "one its own namespace (--ros-args -r __ns:=/subject2) or domain "
                          "(--domain-id)")
    return spec.domain_id


def run_processes(spec: GraphSpec, *, timeout: float | None = None) -> dict:
    """Each node in its own process (real inter-process DDS). The nodes' reports come back as
    JSON files in ``OUTPUT/nodes/``."""
    cfg = pipeline_config(spec)
    frames, info = source_frames(spec, cfg)   # validates the bag before anything starts
    out = Path(spec.output)
    (out / "nodes").mkdir(parents=True, exist_ok=True)
    from dataclasses import replace as _replace
    private = is_private(spec)
    spec = _replace(spec, domain_id=choose_domain(spec), private=private)   # the children
    info.update({"namespace": graph_namespace(spec), "domain_id": spec.domain_id})
    spec_path = out / "nodes" / "spec.json"
    spec_path.write_text(spec.to_json())
    stop = _Stop()
    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    procs: dict[str, subprocess.Popen] = {}
    t0 = time.monotonic()
    try:
        names = list(reversed(node_names(cfg, spec)))
        for name in names:
            report = out / "nodes" / f"{name}.json"
            report.unlink(missing_ok=True)
            prefix = [str(a) for a in spec.node_prefix.get(name, [])]
            procs[name] = subprocess.Popen(
                prefix + [sys.executable, "-m", "loadcarriage_ros.ros.node_main", name,
                          str(spec_path)],
                stdin=subprocess.DEVNULL, env=_child_env(spec),
                start_new_session=True)   # a terminal's Ctrl-C reaches the launcher only
        deadline = None if timeout is None else t0 + timeout
        stopping_since = None
        def running_sinks():
            return [n for n in ("recorder", "rerun") if n in procs and procs[n].poll() is None]

        while running_sinks():
            time.sleep(0.05)
            now = time.monotonic()
            if deadline is not None and now > deadline and stopping_since is None:
                info["timed_out"] = True
                stop.requested = True
            if stop.requested and stopping_since is None:
                stopping_since = now           # end the stream at the source, let it drain
                stop.count = 0
                if procs["source"].poll() is None:
                    procs["source"].send_signal(signal.SIGINT)
            if stopping_since is not None and (stop.count > 0 or now - stopping_since > 20.0):
                break
        interrupted = stopping_since is not None
        grace = time.monotonic() + 5.0      # the others exit by themselves on the recorder's end
        while time.monotonic() < grace and any(p.poll() is None for p in procs.values()):
            time.sleep(0.05)
        for name in names:
            p = procs[name]
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for name in names:
            try:
                procs[name].wait(timeout=15)
            except subprocess.TimeoutExpired:
                procs[name].kill()
        wall = time.monotonic() - t0
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
        for s, h in old.items():
            signal.signal(s, h)
    reports = {}
    for name in procs:
        f = out / "nodes" / f"{name}.json"
        reports[name] = json.loads(f.read_text()) if f.exists() else {"error": "no report"}
        reports[name]["exit_code"] = procs[name].returncode
    info.update({"mode": "processes", "wall_s": wall, "interrupted": interrupted,
                 "signal": stop.signal, "rate_hz": _rate_of(frames, info)})
    return {"info": info, "nodes": reports}
