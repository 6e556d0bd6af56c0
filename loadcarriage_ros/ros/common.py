"""What every node of the graph shares: topic names, QoS, counters, diagnostics, end of stream.

End of stream (exact completion, no lost frames): when a node's input ends it publishes on
``CONTROL_TOPIC`` a JSON ``{"node": name, "event": "end", "published": {topic: count}}``. A
downstream node finishes (flushes what it holds, then announces its own end) once every upstream
node it listens to has ended AND it has received on each input topic exactly the count the
upstream declared; if that count is not reached within ``end_timeout`` seconds the missing
messages are counted as dropped (reported on /diagnostics and in the summary) and it finishes
anyway. Queues are bounded everywhere (``QUEUE_DEPTH``); a gap in the frame numbers of an
input stream is counted as dropped as it happens.
"""

from __future__ import annotations

import json
import time
from collections import defaultdict

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

NS = "/loadcarriage"
T_SEGMENTS = f"{NS}/segments"
T_KINEMATICS = f"{NS}/kinematics"
T_GAIT_EVENTS = f"{NS}/gait_events"
T_GAIT_PHASE = f"{NS}/gait_phase"
T_PACK_STATE = f"{NS}/pack/state"
T_PACK_WRENCH = f"{NS}/pack/wrench"
T_PACK_STRAPS = f"{NS}/pack/straps"
T_GROUND_RIGHT = f"{NS}/ground/right"
T_GROUND_LEFT = f"{NS}/ground/left"
T_JOINT_LOADS = f"{NS}/joint_loads"
T_ENERGETICS = f"{NS}/energetics"
CONTROL_TOPIC = f"{NS}/control"
T_DIAGNOSTICS = "/diagnostics"
T_CLOCK = "/clock"

QUEUE_DEPTH = 2000   #: history depth of every data topic (bounded; drops are counted)

DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QUEUE_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
CONTROL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


class GraphNode(Node):
    """Base of the graph's nodes: counted publishing and receiving, diagnostics, end of stream.

    Subclasses call ``self.input(topic, type, callback, upstream)`` for each input,
    ``self.output(topic, type)`` for each output, publish with ``self.send(pub, msg)``, and
    implement ``finish()`` (flush held frames) which the base calls once all input has arrived.
    """

    def __init__(self, name: str, *, end_timeout: float = 10.0, diagnostics_period: float = 1.0,
                 stall_s: float = 2.0, **kwargs):
        super().__init__(name, **kwargs)
        self.published: dict[str, int] = defaultdict(int)
        self.received: dict[str, int] = defaultdict(int)
        self.dropped: dict[str, int] = defaultdict(int)
        self.late: dict[str, int] = defaultdict(int)
        self.rejected = 0
        self.notes: dict[str, object] = {}
        self._last_frame: dict[str, int] = {}
        self._inputs: dict[str, str] = {}          # topic -> upstream node name
        self._outputs: dict[str, object] = {}      # topic -> publisher
        self.ready_nodes: set[str] = set()
        self._expected: dict[str, int] = {}
        self._ended_upstream: set[str] = set()
        self._end_seen_at: float | None = None
        self.finished = False
        self.end_timeout = float(end_timeout)
        self._control_pub = self.create_publisher(_string_type(), CONTROL_TOPIC, CONTROL_QOS)
        self.create_subscription(_string_type(), CONTROL_TOPIC, self._on_control, CONTROL_QOS)
        from diagnostic_msgs.msg import DiagnosticArray
        self._diag_pub = self.create_publisher(DiagnosticArray, T_DIAGNOSTICS, 10)
        self._t_start = time.monotonic()
        self.stall_s = float(stall_s)
        self._last_input: float | None = None
        self.stalls = 0               # episodes of no input for stall_s while the stream is open
        self._stalled = False
        self.create_timer(diagnostics_period, self.publish_diagnostics)
        self.create_timer(0.1, self._check_end)

    # -- wiring ---------------------------------------------------------------------------------
    def output(self, topic: str, msg_type):
        pub = self.create_publisher(msg_type, topic, DATA_QOS)
        self.published.setdefault(topic, 0)
        self._outputs[topic] = pub
        return pub

    # -- readiness: every output matched by the subscriptions the graph will have ---------------
    def expect_subscribers(self, expected: dict[str, int]) -> None:
        """Announce ``ready`` on the control topic once each output topic of this node has the
        given number of matched subscriptions (DDS matching, not just graph discovery), so the
        source can wait before it sends data that volatile topics would otherwise lose."""
        self._expected_subs = {t: n for t, n in expected.items() if t in self._outputs}
        self._ready_sent = False
        self.create_timer(0.05, self._check_ready)

    def _check_ready(self) -> None:
        if self._ready_sent:
            return
        if all(self._outputs[t].get_subscription_count() >= n
               for t, n in self._expected_subs.items()):
            self._ready_sent = True
            msg = _string_type()()
            msg.data = json.dumps({"node": self.get_name(), "event": "ready"})
            self._control_pub.publish(msg)

    def input(self, topic: str, msg_type, callback, upstream: str, *, raw: bool = False):
        self._inputs[topic] = upstream
        self.received.setdefault(topic, 0)

        def _cb(msg, _topic=topic):
            if self.finished:
                self.late[_topic] += 1          # after our end of stream: counted, not used
                return
            self.received[_topic] += 1
            self._last_input = time.monotonic()
            self._stalled = False
            frame = None if raw else getattr(msg, "frame", None)
            if frame is not None and _topic not in (T_GAIT_EVENTS,):
                last = self._last_frame.get(_topic)
                if last is not None and frame > last + 1:
                    self.dropped[_topic] += frame - last - 1
                self._last_frame[_topic] = max(frame, last if last is not None else frame)
            callback(msg)
            self._check_end()

        return self.create_subscription(msg_type, topic, _cb, DATA_QOS, raw=raw)

    def reject(self, what: str, exc: Exception) -> None:
        """Count a message the node could not use and log why (at most once a second)."""
        self.rejected += 1
        now = time.monotonic()
        if now - getattr(self, "_last_reject_log", 0.0) > 1.0:
            self._last_reject_log = now
            self.get_logger().warning(f"{what}: {exc} (rejected so far: {self.rejected})")

    def send(self, pub, msg) -> None:
        pub.publish(msg)
        self.published[pub.topic_name] += 1

    # -- end of stream ----------------------------------------------------------------------------
    def announce_end(self) -> None:
        msg = _string_type()()
        msg.data = json.dumps({"node": self.get_name(), "event": "end",
                               "published": dict(self.published),
                               "dropped": dict(self.dropped), "rejected": self.rejected,
                               "notes": self.notes})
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

    def input_silence(self) -> float | None:
        """Seconds since the last input while the stream is open (None: no inputs, or ended)."""
        if not self._inputs or self.finished or self._last_input is None:
            return None
        if not set(self._inputs.values()) - self._ended_upstream:
            return None
        return time.monotonic() - self._last_input

    def publish_diagnostics(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        elapsed = max(time.monotonic() - self._t_start, 1e-9)
        silence = self.input_silence()
        stalled = silence is not None and silence > self.stall_s
        if stalled and not self._stalled:
            self.stalls += 1
        self._stalled = stalled
        values = {f"published {t}": n for t, n in self.published.items()}
        values.update({f"received {t}": n for t, n in self.received.items()})
        values.update({f"dropped {t}": n for t, n in self.dropped.items() if n})
        values["rejected frames"] = self.rejected
        values["rate in (msg/s)"] = round(sum(self.received.values()) / elapsed, 1)
        values.update(self.status_values())
        st = DiagnosticStatus()
        st.name = f"loadcarriage/{self.get_name()}"
        st.hardware_id = "loadcarriage_ros"
        lost = sum(self.dropped.values())
        values["input stalls"] = self.stalls
        st.level = DiagnosticStatus.WARN if (lost or self.rejected or stalled) \
            else DiagnosticStatus.OK
        st.message = (f"{lost} dropped, {self.rejected} rejected" if (lost or self.rejected)
                      else "ok") + (" (finished)" if self.finished else "")
        if stalled:
            st.message = f"no input for {silence:.1f} s (upstream stalled or gone); " + st.message
        st.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self._diag_pub.publish(arr)

    def report(self) -> dict[str, object]:
        """Counters for the run summary."""
        return {"published": dict(self.published), "received": dict(self.received),
                "dropped": {t: n for t, n in self.dropped.items() if n},
                "rejected": self.rejected, "finished": self.finished,
                "input_stalls": self.stalls, "late": {t: n for t, n in self.late.items() if n},
                **self.notes}


def _string_type():
    from std_msgs.msg import String
    return String
