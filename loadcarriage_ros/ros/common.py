"""What every node of the graph shares: topic names, QoS, counters, diagnostics, end of stream.

Names (ROS conventions): every graph topic is RELATIVE (``segments``, ``pack/wrench``, ...) and
resolves under the node's namespace (default ``/loadcarriage``; ``--ros-args -r __ns:=/subject1``
moves a whole graph), so remaps (``-r pack/wrench:=/rig/wrench``) work as on any ROS node;
``/diagnostics``, ``/tf`` and ``/clock`` stay global as ROS tools expect. A node's *role*
(``pack``, ``kinematics``, ...) is fixed; its ROS name can be overridden
(``-r pack:__node:=backpack``): the end-of-stream protocol speaks of roles, never of names.
Counters and reports use the fully resolved topic names (what a recording shows).

End of stream (exact completion, no lost frames): when a node's input ends it publishes on
``CONTROL_TOPIC`` a JSON ``{"node": role, "event": "end", "published": {topic: count}}``. A
downstream node finishes (flushes what it holds, then announces its own end) once every upstream
node it listens to has ended AND it has received on each input topic exactly the count the
upstream declared; if that count is not reached within ``end_timeout`` seconds the missing
messages are counted as dropped (reported on /diagnostics and in the summary) and it finishes
anyway. Queues are bounded everywhere (``QUEUE_DEPTH``); a gap in the frame numbers of an
input stream is counted as dropped as it happens.
"""

from __future__ import annotations

import inspect
import itertools
import json
import math
import time
from collections import defaultdict

from rclpy.node import Node

from ..core.errors import ConfigError, DataError, LoadCarriageError
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# topic names and the data topics: one place, rclpy-free (io/topics.py)
from ..io.topics import (CONTROL_TOPIC, DATA_TOPICS, NS, T_CLOCK, T_DIAGNOSTICS,  # noqa: E402,F401
                       T_ENERGETICS, T_GAIT_EVENTS, T_GAIT_PHASE, T_GROUND_LEFT, T_GROUND_RIGHT,
                       T_JOINT_LOADS, T_KINEMATICS, T_PACK_STATE, T_PACK_STRAPS, T_PACK_WRENCH,
                       T_SEGMENTS, T_TF)

QUEUE_DEPTH = 2000   #: history depth of every data topic (bounded; drops are counted)

DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QUEUE_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
CONTROL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


_DIAG_NODES = itertools.count()     # nodes built in this process (diagnostics phases)


class GraphNode(Node):
    """Base of the graph's nodes: counted publishing and receiving, diagnostics, end of stream,
    ROS parameters.

    Subclasses call ``self.input(topic, type, callback, upstream)`` for each input (``upstream``
    = the publishing node's ROLE), ``self.output(topic, type)`` for each output, publish with
    ``self.send(pub, msg)``, declare their parameters with ``self.param(...)`` and implement
    ``finish()`` (flush held frames) which the base calls once all input has arrived.

    Base parameters (read-only): ``end_timeout`` (s), ``diagnostics_period`` (s), ``stall_s``
    (input silence reported as WARN), ``stale_s`` (longer silence reported as STALE).
    """

    def __init__(self, name: str, *, end_timeout: float = 10.0, diagnostics_period: float = 1.0,
                 stall_s: float = 2.0, stale_s: float | None = None, namespace: str = NS,
                 role: str | None = None, **kwargs):
        super().__init__(name, namespace=namespace, **kwargs)
        self.role = role or name
        # rclpy's logger finds its caller with inspect.getframeinfo, whose first call in a
        # process maps every loaded module to its file (inspect.getmodule: a realpath of each of
        # ~1 600 modules): 50-600 ms of CPU inside the first callback that logged a warning
        # mid-stream (found with cProfile around the energetics node's callback of a live
        # run). Done here, at construction, the first log call finds the map built.
        inspect.getframeinfo(inspect.currentframe())
        self.hardware_id = "none"     # diagnostic_updater: "none" for a device-less task
        self._param_specs: dict[str, dict] = {}
        self._runtime_handlers: dict[str, object] = {}
        self._runtime: set[str] = set()     # parameters that may change while running
        self.published: dict[str, int] = _TopicCounts(self)
        self.received: dict[str, int] = _TopicCounts(self)
        self.dropped: dict[str, int] = _TopicCounts(self)
        self.late: dict[str, int] = _TopicCounts(self)
        self.rejected = 0
        self.notes: dict[str, object] = {}
        self._last_frame: dict[str, int] = {}
        self._inputs: dict[str, str] = {}          # resolved topic -> upstream node role
        self._outputs: dict[str, object] = {}      # topic as given (relative) -> publisher
        self._pub_names: dict[object, str] = {}    # publisher -> its resolved topic name
        self.ready_nodes: set[str] = set()
        self._expected: dict[str, int] = {}
        self._ended_upstream: set[str] = set()
        self._end_seen_at: float | None = None
        self.finished = False
        self.end_timeout = self.param("end_timeout", float(end_timeout),
                                      "seconds without progress after an upstream's end before "
                                      "the missing messages are counted and the node finishes",
                                      lo=0.1, hi=3600.0)
        period = self.param("diagnostics_period", float(diagnostics_period),
                            "period of the /diagnostics status, s", lo=0.05, hi=60.0)
        self.stall_s = self.param("stall_s", float(stall_s), "input silence (s) while the "
                                  "stream is open reported as WARN", lo=0.1, hi=3600.0)
        self.stale_s = self.param("stale_s", float(stale_s if stale_s is not None
                                                   else 2.5 * self.stall_s),
                                  "input silence (s) reported as STALE (> stall_s)",
                                  lo=0.1, hi=7200.0)
        if not self.stale_s > self.stall_s:
            raise ConfigError(f"node {self.get_name()}: parameter stale_s = {self.stale_s} must "
                              f"be greater than stall_s = {self.stall_s}")
        self._control_pub = self.create_publisher(_string_type(), CONTROL_TOPIC, CONTROL_QOS)
        self.create_subscription(_string_type(), CONTROL_TOPIC, self._on_control, CONTROL_QOS)
        from diagnostic_msgs.msg import DiagnosticArray
        self._diag_pub = self.create_publisher(DiagnosticArray, T_DIAGNOSTICS, 10)
        self._t_start = time.monotonic()
        self._last_input: float | None = None
        self.stalls = 0               # episodes of no input for stall_s while the stream is open
        self._stalled = False
        self.foreign: dict[str, list[str]] = {}   # input topic -> foreign publishers seen
        self.add_on_set_parameters_callback(self._on_set_parameters)
        # the nodes of one process publish their status at staggered phases of the period (the
        # k-th node built in the process at k x 0.618 periods, modulo the period): built within
        # milliseconds of each other, their 1 Hz timers fired in one executor turn, ~1-2 ms each,
        # a 6-10 ms burst a second on the graph's thread that the frames arriving then waited
        # behind (bench/latency_tail.py: part of the live latency's p99)
        self._diag_period = period
        phase = (next(_DIAG_NODES) * 0.6180339887) % 1.0 * period
        if phase > 0.01 * period:
            self._diag_start = self.create_timer(phase, self._start_diagnostics)
        else:
            self.create_timer(period, self.publish_diagnostics)
        self.create_timer(0.1, self._check_end)

    def _start_diagnostics(self) -> None:
        """The one-shot timer at a node's diagnostics phase: publish, then every period."""
        start, self._diag_start = self._diag_start, None
        if start is None:             # (a second firing before the cancel took effect)
            return
        start.cancel()
        self.destroy_timer(start)
        self.create_timer(self._diag_period, self.publish_diagnostics)
        self.publish_diagnostics()

    # -- ROS parameters -------------------------------------------------------------------------
    def param(self, name: str, default, description: str, *, lo: float | None = None,
              hi: float | None = None, read_only: bool = True, choices=None, on_change=None):
        """Declare ROS parameter ``name`` (default ``default``, type from the default) with a
        descriptor (description, range, read_only) and return its value, which a params file or
        ``-p`` may have overridden. A value out of range or of the wrong type is refused with a
        ConfigError naming the node and the parameter. ``on_change(name, value)`` (for
        ``read_only=False``) is called after a run-time change passed validation; it may raise
        ConfigError to refuse the value."""
        from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                        ParameterType)
        from rclpy.exceptions import (InvalidParameterTypeException,
                                      InvalidParameterValueException)
        kinds = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
                 float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}
        ptype = kinds[type(default)]
        desc = ParameterDescriptor(name=name, type=ptype, description=description,
                                   read_only=read_only)
        if choices:
            desc.additional_constraints = f"one of {list(choices)}"
        if lo is not None and ptype == ParameterType.PARAMETER_DOUBLE:
            desc.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                            to_value=float(hi), step=0.0)]
        elif lo is not None and ptype == ParameterType.PARAMETER_INTEGER:
            desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        self._param_specs[name] = {"lo": lo, "hi": hi, "choices": choices, "type": type(default)}
        where = f"node {self.get_fully_qualified_name()}: parameter {name}"
        self._declaring = True        # rclpy runs the set-parameters callbacks on declare too
        try:
            value = self.declare_parameter(name, default, desc).value
        except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
            raise ConfigError(f"{where}: {exc}") from None
        finally:
            self._declaring = False
        err = self._check_value(name, value)
        if err:
            raise ConfigError(f"{where} = {value!r}: {err}")
        if not read_only:
            self._runtime.add(name)
        if on_change is not None:
            self._runtime_handlers[name] = on_change
        return value

    def _check_value(self, name: str, value) -> str | None:
        spec = self._param_specs.get(name)
        if spec is None:
            return None
        want = spec["type"]
        if want is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, want) or (want is int and isinstance(value, bool)):
            return f"expected a {want.__name__}"
        if spec["choices"] and value not in spec["choices"]:
            return f"expected one of {list(spec['choices'])}"
        if spec["lo"] is not None and not (spec["lo"] <= value <= spec["hi"]):
            return f"expected {spec['lo']}..{spec['hi']}"
        if want is float and not math.isfinite(value):
            return "expected a finite number"
        return None

    def _on_set_parameters(self, params):
        """Run-time changes (parameter service): refuse a read-only or invalid value, let the
        node refuse what its model refuses, and log every accepted change on the control topic
        (so it is in the recording) and in the log."""
        from rcl_interfaces.msg import SetParametersResult
        if getattr(self, "_declaring", False):
            return SetParametersResult(successful=True)
        changes = {}
        for p in params:
            if p.name not in self._param_specs:
                continue            # e.g. use_sim_time: rclpy's own
            err = self._check_value(p.name, p.value)
            if err is None and p.name not in self._runtime:
                err = "read-only while the graph runs"
            if err:
                return SetParametersResult(successful=False, reason=f"{p.name} = {p.value!r}: "
                                                                    f"{err}")
            changes[p.name] = p.value
        if not changes:
            return SetParametersResult(successful=True)
        try:
            applied = self.apply_runtime_parameters(changes)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        doc = {"node": self.role, "event": "parameters", "changes": changes}
        doc.update(applied or {})
        msg = _string_type()()
        msg.data = json.dumps(doc)
        self._control_pub.publish(msg)
        self.notes.setdefault("parameter_changes", []).append(doc)
        self.get_logger().info(f"parameters changed: {json.dumps(doc)}")
        return SetParametersResult(successful=True)

    def apply_runtime_parameters(self, changes: dict) -> dict | None:
        """Apply validated run-time changes (default: each parameter's ``on_change``); raise
        ConfigError to refuse them. Returns extra fields for the logged change."""
        for name, value in changes.items():
            handler = self._runtime_handlers.get(name)
            if handler is not None:
                handler(name, value)
        return None

    # -- wiring ---------------------------------------------------------------------------------
    def output(self, topic: str, msg_type):
        pub = self.create_publisher(msg_type, topic, DATA_QOS)
        self.published.setdefault(pub.topic_name, 0)
        self._outputs[topic] = pub
        return pub

    # -- readiness: every output matched by the subscriptions the graph will have ---------------
    def expect_subscribers(self, expected: dict[str, int]) -> None:
        """Announce ``ready`` on the control topic once each output topic of this node has the
        given number of matched subscriptions (DDS matching, not just graph discovery), so the
        source can wait before it sends data that volatile topics would otherwise lose."""
        self._expected_subs = {t: n for t, n in expected.items() if t in self._outputs}
        self._ready_sent = False
        self._ready_timer = self.create_timer(0.05, self._check_ready)

    def _check_ready(self) -> None:
        if self._ready_sent:
            self._ready_timer.cancel()       # announced once: no 20 Hz callback for the run
            return
        if all(self._outputs[t].get_subscription_count() >= n
               for t, n in self._expected_subs.items()):
            self._ready_sent = True
            msg = _string_type()()
            msg.data = json.dumps({"node": self.role, "event": "ready"})
            self._control_pub.publish(msg)

    def input(self, topic: str, msg_type, callback, upstream: str, *, raw: bool = False):
        resolved = self.resolve_topic_name(topic)
        self._inputs[resolved] = upstream
        self.received.setdefault(resolved, 0)
        gap_counted = topic != T_GAIT_EVENTS      # events are sparse: no frame-gap counting
        # SegmentKinematics and the small per-frame messages (convert.FLAT_SCHEMAS: GaitPhase,
        # PackState, StrapForces, GroundReaction, JointLoads, WrenchStamped) arrive as their CDR
        # bytes and are read into read-only views with the message's field names
        # (convert.kinematics_from_cdr, convert.FlatReader: bit-exact, without rclpy's message
        # objects); bytes that cannot be read are counted as rejected, never used
        read = None
        if not raw:
            from . import convert
            if _is_segment_kinematics(msg_type):
                def read(data, _t=msg_type):
                    try:
                        return convert.kinematics_from_cdr(data, _t)
                    except Exception as exc:        # noqa: BLE001 - rclpy's reader refused it
                        raise DataError(f"SegmentKinematics: malformed CDR ({len(data)} "
                                        f"bytes): {exc}") from None
            else:
                reader = convert.flat_reader(msg_type)
                read = reader.read if reader is not None else None
        view = read is not None
        received = self.received

        def _cb(msg, _topic=resolved):
            if self.finished:
                self.late[_topic] += 1          # after our end of stream: counted, not used
                return
            dict.__setitem__(received, _topic, dict.__getitem__(received, _topic) + 1)
            if view:
                try:
                    msg = read(msg)
                except LoadCarriageError as exc:
                    self.reject(f"{_topic}: a message that could not be read", exc)
                    return
            self._last_input = time.monotonic()
            self._stalled = False
            frame = None if raw else getattr(msg, "frame", None)
            if frame is not None and gap_counted:
                last = self._last_frame.get(_topic)
                if last is not None and frame > last + 1:
                    self.dropped[_topic] += frame - last - 1
                self._last_frame[_topic] = max(frame, last if last is not None else frame)
            callback(msg)
            if self._ended_upstream:            # nothing can be complete before an end notice
                self._check_end()

        return self.create_subscription(msg_type, topic, _cb, DATA_QOS, raw=raw or view)

    def foreign_publishers(self) -> dict[str, list[str]]:
        """Input topics with more publishers than the one upstream node of the graph: the
        publishers' node names (a foreign graph or driver feeding this graph's input)."""
        out = {}
        for topic in self._inputs:
            infos = self.get_publishers_info_by_topic(topic)
            if len(infos) > 1:
                out[topic] = sorted(_fq(i.node_namespace, i.node_name) for i in infos)
        return out

    def reject(self, what: str, exc: Exception) -> None:
        """Count a message the node could not use and log why (at most once a second)."""
        self.rejected += 1
        now = time.monotonic()
        if now - getattr(self, "_last_reject_log", 0.0) > 1.0:
            self._last_reject_log = now
            self.get_logger().warning(f"{what}: {exc} (rejected so far: {self.rejected})")

    def send(self, pub, msg) -> None:
        """Publish ``msg`` (a message, or its CDR bytes) and count it."""
        pub.publish(msg)
        name = self._pub_names.get(pub)
        if name is None:
            name = self._pub_names[pub] = pub.topic_name
        dict.__setitem__(self.published, name, dict.get(self.published, name, 0) + 1)

    # -- end of stream ----------------------------------------------------------------------------
    def announce_end(self) -> None:
        msg = _string_type()()
        msg.data = json.dumps({"node": self.role, "event": "end",
                               "published": dict(self.published),
                               "dropped": dict(self.dropped), "rejected": self.rejected,
                               "notes": self.notes}, default=str)
        self._control_pub.publish(msg)
        self.publish_diagnostics()

    def _on_control(self, msg) -> None:
        try:
            doc = json.loads(msg.data)
        except ValueError:
            return
        if doc.get("event") == "ready":
            self.ready_nodes.add(str(doc.get("node")))
            return
        if doc.get("event") != "end":
            return
        node = doc.get("node")
        mine = [t for t, up in self._inputs.items() if up == node]
        if not mine:
            return
        self._ended_upstream.add(node)
        for t in mine:
            self._expected[t] = int(doc.get("published", {}).get(t, 0))
        if self._end_seen_at is None:
            self._end_seen_at = time.monotonic()
        self._check_end()

    def _check_end(self) -> None:
        if self.finished or not self._inputs:
            return
        if set(self._inputs.values()) - self._ended_upstream:
            return
        complete = all(self.received[t] >= self._expected.get(t, 0) for t in self._inputs)
        # give up waiting only after end_timeout s without progress (not since the end notice:
        # under load the notice can overtake data still queued on the input topics)
        last = max(self._end_seen_at or 0.0, self._last_input or 0.0)
        timed_out = self._end_seen_at is not None and \
            time.monotonic() - last > self.end_timeout
        if not (complete or timed_out):
            return
        for t in self._inputs:
            missing = self._expected.get(t, 0) - self.received[t]
            if missing > 0:
                # what the frame numbers already counted as dropped is part of this shortfall
                self.dropped[t] = max(self.dropped[t], missing)
        self.finished = True
        self.finish()
        self.announce_end()

    def finish(self) -> None:
        """Flush what the node still holds (end of stream). Default: nothing."""

    # -- health -----------------------------------------------------------------------------------
    def status_values(self) -> dict[str, object]:
        """Extra key/values for /diagnostics (subclasses extend)."""
        return {}

    def fault(self) -> str | None:
        """A condition that makes this node's output wrong or lost (diagnostics level ERROR):
        subclasses extend (the recorder: a write error such as a full disk)."""
        if self.foreign:
            return "foreign publishers on input topics: " + "; ".join(
                f"{t}: {', '.join(n)}" for t, n in sorted(self.foreign.items()))
        return None

    def input_silence(self) -> float | None:
        """Seconds since the last input while the stream is open (None: no inputs, or ended)."""
        if not self._inputs or self.finished or self._last_input is None:
            return None
        if not set(self._inputs.values()) - self._ended_upstream:
            return None
        return time.monotonic() - self._last_input

    def diagnostic_status(self):
        """This node's DiagnosticStatus as ``diagnostic_updater`` writes one (ros/diagnostics,
        diagnostic_updater/_diagnostic_updater.py ``Updater.publish``: name ``"<node>: <task>"``,
        ``hardware_id`` ("none" for a task with no device), values as KeyValue pairs). Levels:
        ERROR = output wrong or lost (``fault()``: a write error such as a full disk, foreign
        publishers on an input); STALE = an open input silent for more than ``stale_s``;
        WARN = silent for more than ``stall_s``, or messages dropped or rejected; else OK."""
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
        if self._inputs and not self.finished:
            seen = self.foreign_publishers()
            if seen and not self.foreign:
                self.get_logger().error(f"foreign publishers on input topics: {seen}")
            self.foreign.update(seen)
            if self.foreign:
                self.notes["foreign_publishers"] = dict(self.foreign)
        elapsed = max(time.monotonic() - self._t_start, 1e-9)
        silence = self.input_silence()
        stalled = silence is not None and silence > self.stall_s
        stale = silence is not None and silence > self.stale_s
        if stalled and not self._stalled:
            self.stalls += 1
        self._stalled = stalled
        values = {f"published {t}": n for t, n in self.published.items()}
        values.update({f"received {t}": n for t, n in self.received.items()})
        values.update({f"dropped {t}": n for t, n in self.dropped.items() if n})
        values["rejected frames"] = self.rejected
        values["rate in (msg/s)"] = round(sum(self.received.values()) / elapsed, 1)
        values.update(self.status_values())
        values["input stalls"] = self.stalls
        values["finished"] = self.finished
        st = DiagnosticStatus()
        st.name = f"{self.get_name()}: {self.role}"
        st.hardware_id = str(self.hardware_id)
        lost = sum(self.dropped.values())
        fault = self.fault()
        summary = (f"{lost} dropped, {self.rejected} rejected" if (lost or self.rejected)
                   else "ok") + (" (finished)" if self.finished else "")
        if fault:
            st.level, st.message = DiagnosticStatus.ERROR, f"{fault}; {summary}"
        elif stale:
            st.level = DiagnosticStatus.STALE
            st.message = f"no input for {silence:.1f} s (stale: upstream gone?); {summary}"
        elif stalled:
            st.level = DiagnosticStatus.WARN
            st.message = f"no input for {silence:.1f} s (upstream stalled?); {summary}"
        else:
            st.level = DiagnosticStatus.WARN if (lost or self.rejected) else DiagnosticStatus.OK
            st.message = summary
        st.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
        return st

    def publish_diagnostics(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [self.diagnostic_status()]
        self._diag_pub.publish(arr)

    def report(self) -> dict[str, object]:
        """Counters for the run summary."""
        return {"published": dict(self.published), "received": dict(self.received),
                "dropped": {t: n for t, n in self.dropped.items() if n},
                "rejected": self.rejected, "finished": self.finished,
                "input_stalls": self.stalls, "late": {t: n for t, n in self.late.items() if n},
                "name": self.get_fully_qualified_name(), **self.notes}


class _TopicCounts(defaultdict):
    """Counts keyed by the fully resolved topic name; a relative name (``segments``) given to
    look one up is resolved for this node first, so ``received[T_SEGMENTS]`` works."""

    def __init__(self, node):
        super().__init__(int)
        self._node = node

    def _key(self, topic):
        if isinstance(topic, str) and not topic.startswith("/"):
            return self._node.resolve_topic_name(topic)
        return topic

    def __getitem__(self, topic):
        return super().__getitem__(self._key(topic))

    def __setitem__(self, topic, value):
        super().__setitem__(self._key(topic), value)

    def __contains__(self, topic):
        return super().__contains__(self._key(topic))

    def get(self, topic, default=None):
        return super().get(self._key(topic), default)

    def setdefault(self, topic, default=None):
        return super().setdefault(self._key(topic), default)

    def __reduce__(self):                     # dict(...) / json see plain resolved keys
        return (dict, (dict(self),))


def _is_segment_kinematics(msg_type) -> bool:
    return getattr(msg_type, "__name__", "") == "SegmentKinematics" and \
        getattr(msg_type, "__module__", "").startswith("loadcarriage_ros.msg")


def _fq(namespace: str, name: str) -> str:
    return (namespace.rstrip("/") + "/" + name) if namespace else "/" + name


def _resolve(node: Node, topic: str) -> str:
    """Fully qualified topic name (namespace expansion and the context's remap rules), as the
    subscription or publisher created with ``topic`` would have."""
    return node.resolve_topic_name(topic)


def _string_type():
    from std_msgs.msg import String
    return String


# -- pipeline parameters as ROS parameters -------------------------------------------------------
#: ROS parameter (``section.key``, nested in a params file exactly as in config/pipeline.yaml)
#: -> (type, description, range or choices). All are read-only: a change mid-stream would
#: break the stream's filter, detector or join state.
PIPELINE_PARAMS: dict[str, tuple] = {
    "kinematics.cutoff_hz": (float, "Butterworth low-pass cut-off, Hz (paper: 6)", (0.1, 100.0)),
    "kinematics.order": (int, "Butterworth order", (1, 12)),
    "kinematics.max_gap": (int, "longest gap filled, frames (paper: 15)", (0, 10000)),
    "kinematics.lag_frames": (int, "fixed lag of the streaming filter, frames", (0, 10000)),
    "gait.confirm_frames": (int, "frames after an extremum before a gait event is confirmed",
                            (0, 1000)),
    "gait.window_s": (float, "look-back window of the excursion test, s", (0.01, 60.0)),
    "gait.min_excursion": (float, "foot-to-pelvis excursion that makes an event, m", (0.0, 5.0)),
    "gait.hs_offset_s": (float, "shift of detected heel strikes, s", (-1.0, 1.0)),
    "gait.to_offset_s": (float, "shift of detected toe-offs, s", (-1.0, 1.0)),
    "gait.ds_default_s": (float, "double support assumed before one is measured, s", (0.0, 2.0)),
    "gait.ds_history": (int, "double supports averaged to predict the next one", (1, 100)),
    "gait.cycle_foot": (str, "gait cycles (MEE) run heel strike to heel strike of this foot",
                        ("r", "l")),
    "pack.substeps": (int, "RK4 sub-steps per frame interval", (1, 1000)),
    "pack.start": (str, "initial pack state: rest (the paper's) or static", ("rest", "static")),
    "inverse_dynamics.transfer": (str, "double-support vertical split", ("linear", "smooth")),
    "inverse_dynamics.r_to": (float, "trailing foot's Fx/Fy at toe-off", (-10.0, 10.0)),
    "inverse_dynamics.cop_rule": (str, "centre-of-pressure transfer reading", ("cop", "moment")),
    "screening.enabled": (bool, "raw-frame jump screen on/off", None),
    "screening.length_tol_frac": (float, "segment length tolerance, fraction", (1e-6, 10.0)),
    "screening.length_tol_m": (float, "segment length tolerance, m", (1e-6, 10.0)),
    "screening.max_speed": (float, "fastest plausible endpoint speed, m/s", (1e-6, 1000.0)),
    "screening.max_omega": (float, "fastest plausible segment rotation, rad/s", (1e-6, 10000.0)),
}

#: which node declares which pipeline parameters (the ones it uses)
NODE_PIPELINE_PARAMS = {
    "kinematics": tuple(k for k in PIPELINE_PARAMS
                        if k.split(".")[0] in ("kinematics", "gait", "screening")
                        and k != "gait.cycle_foot"),
    "pack": ("pack.substeps", "pack.start"),
    "inverse_dynamics": ("inverse_dynamics.transfer", "inverse_dynamics.r_to",
                         "inverse_dynamics.cop_rule"),
    "energetics": ("gait.cycle_foot",),
}


def pipeline_values(cfg) -> dict[str, object]:
    """Current ``section.key`` values of a PipelineConfig (the defaults the nodes declare)."""
    from ..core.pipeline import _DEFAULTS
    scr = cfg.screening if cfg.screening is not None else {
        k: v for k, v in _DEFAULTS["screening"].items() if k != "enabled"}
    out = {"kinematics.cutoff_hz": cfg.cutoff_hz, "kinematics.order": cfg.order,
           "kinematics.max_gap": cfg.max_gap, "kinematics.lag_frames": cfg.lag_frames,
           "pack.substeps": cfg.substeps, "pack.start": cfg.pack_start,
           "inverse_dynamics.transfer": cfg.transfer, "inverse_dynamics.r_to": cfg.r_to,
           "inverse_dynamics.cop_rule": cfg.cop_rule,
           "screening.enabled": cfg.screening is not None}
    out.update({f"gait.{k}": v for k, v in cfg.gait.items()})
    out.update({f"screening.{k}": v for k, v in scr.items()})
    return out


def declare_pipeline_params(node: GraphNode, cfg):
    """Declare the node's pipeline parameters (defaults = ``cfg``, i.e. config/pipeline.yaml and
    ``--set``), and return ``cfg`` with what a params file or ``-p`` changed, validated by the
    same code as the YAML (core.pipeline.load_config: a bad value is a ConfigError naming
    ``section.key``)."""
    from dataclasses import replace
    from ..core.pipeline import load_config
    current = pipeline_values(cfg)
    changed: dict[str, dict] = {}
    for key in NODE_PIPELINE_PARAMS[node.role]:
        kind, desc, rng = PIPELINE_PARAMS[key]
        default = kind(current[key])
        kw = {}
        if kind in (int, float) and rng is not None:
            kw = {"lo": rng[0], "hi": rng[1]}
        elif kind is str:
            kw = {"choices": rng}
        value = node.param(key, default, desc, **kw)
        if value != default:
            sec, k = key.split(".", 1)
            changed.setdefault(sec, {})[k] = value
    if not changed:
        return cfg
    merged: dict[str, dict] = {}
    for key, value in current.items():
        sec, k = key.split(".", 1)
        merged.setdefault(sec, {})[k] = value
    for sec, vals in changed.items():
        merged[sec].update(vals)
    try:
        new = load_config(None, overrides=merged, body_mass=cfg.body.body_mass, pack=cfg.pack)
    except ConfigError as exc:
        raise ConfigError(f"node {node.get_fully_qualified_name()}: ROS parameters: {exc}") \
            from None
    node.notes["ros_parameters"] = changed
    return replace(cfg, cutoff_hz=new.cutoff_hz, order=new.order, max_gap=new.max_gap,
                   lag_frames=new.lag_frames, substeps=new.substeps, pack_start=new.pack_start,
                   transfer=new.transfer, r_to=new.r_to, cop_rule=new.cop_rule, gait=new.gait,
                   screening=new.screening)
