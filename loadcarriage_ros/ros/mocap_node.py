"""Live source: assembles one raw segment frame per mocap time stamp from the rigid bodies'
``geometry_msgs/PoseStamped`` topics (the vrpn_mocap / natnet / vicon_bridge convention) and
publishes it on /loadcarriage/segments.

Treatment of bad input (counted in the report and on /diagnostics):
  * a frame is published as soon as every segment's pose of that stamp has arrived; one still
    missing segments ``frame_timeout_s`` after its first pose is published with those segments
    unseen (NaN; the kinematics node fills gaps up to max_gap frames) -> ``incomplete_frames``;
  * a pose with non-finite values counts as missing -> ``bad_poses``;
  * a pose whose stamp is not newer than the last published frame (late, duplicate or out of
    order) is dropped -> ``late_poses``;
  * pending frames are bounded (``max_pending``); overflow publishes the oldest early.
End of stream: Ctrl-C, or ``idle_end_s`` seconds without any pose (tests, scripted sessions).
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict

import numpy as np

from ..core.types import SegmentFrames
from ..io.mocap import LiveConfig, endpoints_from_poses
from . import convert
from .common import T_CLOCK, T_SEGMENTS, GraphNode


class MocapSource(GraphNode):
    def __init__(self, cfg: LiveConfig, *, max_pending: int = 64, name: str = "source", **kw):
        super().__init__(name, **kw)
        from geometry_msgs.msg import PoseStamped
        from rosgraph_msgs.msg import Clock
        from loadcarriage_ros.msg import SegmentKinematics
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        self.cfg = cfg
        self.names = cfg.names
        self.S = len(self.names)
        self.max_pending = int(max_pending)
        self.pub = self.output(T_SEGMENTS, SegmentKinematics)
        self.pub_clock = self.output(T_CLOCK, Clock)
        self._clock_type = Clock
        self._pending: OrderedDict[int, dict] = OrderedDict()   # stamp ns -> {i: (pos, q), t0}
        self._last_key: int | None = None
        self._frame = 0
        self._last_pose_wall: float | None = None
        self.done = False
        for key in ("incomplete_frames", "bad_poses", "late_poses", "frames"):
            self.notes[key] = 0
        # sensor-data style QoS as mocap drivers publish (best effort), deep enough for bursts
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                         reliability=ReliabilityPolicy.BEST_EFFORT)
        for i, seg in enumerate(cfg.segments):
            self.create_subscription(PoseStamped, seg.topic,
                                     lambda m, i=i: self._on_pose(i, m), qos)
            self.received.setdefault(seg.topic, 0)
        self.create_timer(0.01, self._tick)

    def _on_pose(self, i: int, msg) -> None:
        if self.done:
            return
        self.received[self.cfg.segments[i].topic] += 1
        self._last_pose_wall = time.monotonic()
        key = convert.time_key(msg.header.stamp)
        if self._last_key is not None and key <= self._last_key:
            self.notes["late_poses"] += 1
            return
        p, o = msg.pose.position, msg.pose.orientation
        vals = (p.x, p.y, p.z, o.x, o.y, o.z, o.w)
        entry = self._pending.get(key)
        if entry is None:
            entry = self._pending[key] = {"t0": time.monotonic(), "poses": {}}
        if not all(math.isfinite(v) for v in vals) or (o.x, o.y, o.z, o.w) == (0, 0, 0, 0):
            self.notes["bad_poses"] += 1
            return
        entry["poses"][i] = vals
        if len(entry["poses"]) == self.S:
            self._publish_through(key)
        while len(self._pending) > self.max_pending:
            self._publish_through(next(iter(self._pending)))

    def _publish_through(self, key: int) -> None:
        """Publish every pending frame up to and including ``key`` in stamp order."""
        for k in [k for k in self._pending if k <= key]:
            self._publish(k, self._pending.pop(k))

    def _publish(self, key: int, entry: dict) -> None:
        pos = np.full((self.S, 3), np.nan)
        quat = np.tile([0.0, 0.0, 0.0, 1.0], (self.S, 1))
        for i, vals in entry["poses"].items():
            pos[i], quat[i] = vals[:3], vals[3:]
        if len(entry["poses"]) < self.S:
            self.notes["incomplete_frames"] += 1
        prox, dist = endpoints_from_poses(self.cfg, pos, quat)
        t = key * 1e-9
        frames = SegmentFrames(t=np.array([t]), names=self.names, proximal=prox[None],
                               distal=dist[None], floor_y=self.cfg.floor_y)
        msg = convert.frame_to_msg(frames, 0, self._frame)
        msg.header.stamp.sec, msg.header.stamp.nanosec = key // 1_000_000_000, key % 1_000_000_000
        self.send(self.pub, msg)
        clock = self._clock_type()
        clock.clock = msg.header.stamp
        self.send(self.pub_clock, clock)
        self._frame += 1
        self.notes["frames"] = self._frame
        self._last_key = key

    def _tick(self) -> None:
        if self.done:
            return
        now = time.monotonic()
        due = [k for k, e in self._pending.items() if now - e["t0"] > self.cfg.frame_timeout_s]
        if due:
            self._publish_through(max(due))
        idle = self.cfg.idle_end_s
        if idle is not None and self._last_pose_wall is not None and \
                now - self._last_pose_wall > idle:
            self.stop_early()

    def stop_early(self) -> None:
        """End of the live stream: publish what is pending, announce the end."""
        if self.done:
            return
        if self._pending:
            self._publish_through(max(self._pending))
        self.done = True
        self.finished = True
        self.announce_end()

    def status_values(self):
        return {k: self.notes[k] for k in ("frames", "incomplete_frames", "bad_poses",
                                           "late_poses")} | {"pending": len(self._pending)}
