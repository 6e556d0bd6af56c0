"""Replay source: publishes the frames of a segment bag (``loadcarriage convert``) as raw
SegmentKinematics on the segments topic, with /clock for nodes that run on ``use_sim_time``.

/clock carries the replayed data's time (simulated time), so only a replay publishes it (a live
graph has no simulated time), with the QoS ROS uses for /clock (rclpy's ``TimeSource``
subscribes with depth 1, best effort; rclcpp's ``ClockQoS``). It is not one of the graph's
counted, recorded topics: a bag player regenerates it (``ros2 bag play --clock``).

Pacing: ``speed`` > 0 publishes frame k at wall time (t_k - t_0) / speed after the start (1 =
real time); ``speed`` = 0 replays as fast as the graph takes it. In both modes at most
``window`` frames are in flight: the source waits for the joint loads of older frames
(``ack_topic``) before it publishes more, so no queue of the graph can overflow and no frame is
dropped; if no acknowledgement arrives for ``ack_timeout`` s it goes on and counts a stall.
Progress (frames, real-time factor) goes to a terminal on stderr and stays quiet otherwise.
"""

from __future__ import annotations

import sys
import time

from ..core.errors import LoadCarriageError
from ..core.types import SegmentFrames
from . import convert
from .common import T_CLOCK, T_JOINT_LOADS, T_SEGMENTS, GraphNode


class ReplaySource(GraphNode):
    def __init__(self, frames: SegmentFrames, *, speed: float = 1.0, window: int = 48,
                 ack_topic: str | None = T_JOINT_LOADS, ack_timeout: float = 5.0,
                 start_delay: float = 0.2, progress: bool | None = None, name: str = "source",
                 expected_subscribers: dict[str, int] | None = None,
                 wait_ready: tuple[str, ...] = (), discovery_timeout: float = 30.0,
                 publish_clock: bool = True, **kw):
        super().__init__(name, role="source", **kw)
        from rosgraph_msgs.msg import Clock
        from loadcarriage_ros.msg import JointLoads, SegmentKinematics
        self.frames = frames
        self.speed = self.param("speed", float(speed), "replay speed: 1 = real time, 0 = as "
                                "fast as the graph takes it", lo=0.0, hi=1000.0)
        self.window = self.param("window", int(window), "frames in flight before the source "
                                 "waits for their joint loads", lo=1, hi=100000)
        self.ack_timeout = float(ack_timeout)
        self.pub = self.output(T_SEGMENTS, SegmentKinematics)
        # /clock is global: only a graph alone in its domain (a private replay) may drive it,
        # as `ros2 bag play --clock` is opt-in; in a shared domain two replays would fight.
        # QoS of /clock as ROS uses it (rclcpp::ClockQoS, which rosbag2's player publishes with,
        # and rclpy's TimeSource subscription): best effort, keep last 1; not a counted graph
        # output, not recorded.
        self.publish_clock = self.param("publish_clock", bool(publish_clock), "publish the "
                                        "replay's time on /clock (for use_sim_time nodes)")
        self.pub_clock = None
        if self.publish_clock:
            from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
            self.pub_clock = self.create_publisher(Clock, T_CLOCK, QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=1,
                reliability=ReliabilityPolicy.BEST_EFFORT))
        self.notes["clock_published"] = 0
        self._clock_type = Clock
        self.next = 0
        self.acked = -1 if ack_topic else None
        self._last_progress = time.monotonic()
        self.stalls = 0
        if ack_topic:
            # the acknowledgement's frame read from the bytes (convert.FlatReader), not a
            # deserialised JointLoads
            self._ack_reader = convert.flat_reader(JointLoads)
            self.create_subscription(JointLoads, ack_topic, self._on_ack, 10, raw=True)
        self.progress = sys.stderr.isatty() if progress is None else bool(progress)
        self._t_wall0: float | None = None
        self._start_at = time.monotonic() + float(start_delay)
        self.expected_subscribers = dict(expected_subscribers or {})
        self.wait_ready = tuple(wait_ready)
        self._discovery_deadline = self._start_at + float(discovery_timeout)
        self._last_print = 0.0
        self.done = False
        self.create_timer(0.001, self._tick)

    def _graph_ready(self, now: float) -> bool:
        """True once every graph topic has its expected subscribers (volatile topics deliver
        nothing to a subscriber that is not there yet), or after ``discovery_timeout``."""
        mine = {T_SEGMENTS: self.pub}
        missing = {t: n for t, n in self.expected_subscribers.items()
                   if (mine[t].get_subscription_count() if t in mine
                       else self.count_subscribers(t)) < n}
        not_ready = set(self.wait_ready) - self.ready_nodes
        if not missing and not not_ready:
            return True
        if not_ready:
            missing["nodes not ready"] = sorted(not_ready)
        if now > self._discovery_deadline:
            self.get_logger().warning(f"starting without all subscribers: {missing}")
            self.notes["missing_subscribers"] = missing
            return True
        return False

    def _on_ack(self, data) -> None:
        try:
            msg = self._ack_reader.read(data)
        except LoadCarriageError as exc:
            self.reject("an acknowledgement that could not be read", exc)
            return
        if msg.frame > self.acked:
            self.acked = msg.frame
            self._last_progress = time.monotonic()

    def _in_flight_ok(self) -> bool:
        if self.acked is None:
            return True
        if self.next - self.acked <= self.window:
            return True
        if time.monotonic() - self._last_progress > self.ack_timeout:
            self.stalls += 1
            self._last_progress = time.monotonic()
            self.get_logger().warning(f"no acknowledgement for {self.ack_timeout:.1f} s at "
                                      f"frame {self.next}; going on (stall {self.stalls})")
            self.acked = self.next - 1
            return True
        return False

    def _tick(self) -> None:
        if self.done:
            return
        now = time.monotonic()
        if now < self._start_at:
            return
        if self._t_wall0 is None and not self._graph_ready(now):
            return
        if self._t_wall0 is None:
            self._t_wall0 = now
            self._last_progress = now
        n = len(self.frames)
        t0 = self.frames.t[0]
        budget = 64
        while self.next < n and budget > 0 and self._in_flight_ok():
            k = self.next
            if self.speed > 0 and (self.frames.t[k] - t0) / self.speed > now - self._t_wall0:
                break
            ns = convert.stamp_ns(self.frames.t[k])
            self.send(self.pub, convert.frame_to_cdr(self.frames, k, ns=ns))
            if self.pub_clock is None:
                self.next += 1
                budget -= 1
                continue
            clock = self._clock_type()
            clock.clock.sec, clock.clock.nanosec = divmod(ns, 1_000_000_000)
            self.pub_clock.publish(clock)
            self.notes["clock_published"] += 1
            self.next += 1
            budget -= 1
        self._print_progress(now)
        if self.next >= n:
            self.done = True
            self._print_progress(now, final=True)
            self.notes["stalls"] = self.stalls
            self.notes["frames"] = n
            self.finished = True
            self.announce_end()

    def stop_early(self) -> None:
        """End the stream now (Ctrl-C): publish nothing more and announce the end, so every
        node downstream flushes and the recorder closes a complete bag."""
        if self.done:
            return
        self.done = True
        self.notes["stopped_at_frame"] = self.next
        self.notes["stalls"] = self.stalls
        self.notes["frames"] = self.next
        self.finished = True
        self.announce_end()

    def realtime_factor(self, now: float | None = None) -> float:
        if self._t_wall0 is None or self.next == 0:
            return 0.0
        now = time.monotonic() if now is None else now
        return (self.frames.t[self.next - 1] - self.frames.t[0]) / max(now - self._t_wall0, 1e-9)

    def _print_progress(self, now: float, final: bool = False) -> None:
        if not self.progress or (not final and now - self._last_print < 0.25):
            return
        self._last_print = now
        end = "\n" if final else ""
        sys.stderr.write(f"\rreplay: frame {self.next}/{len(self.frames)}  "
                         f"{self.realtime_factor(now):6.1f}x real time{end}")
        sys.stderr.flush()

    def status_values(self):
        return {"frames sent": self.next, "frames total": len(self.frames),
                "real-time factor": round(self.realtime_factor(), 2), "stalls": self.stalls}
