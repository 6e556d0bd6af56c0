"""Mocap simulator: plays a segment bag as one ``geometry_msgs/PoseStamped`` per segment and
frame, in real time (or at a speed factor), as a mocap driver would, so live mode can be tested
and demonstrated without a mocap system. Poses follow ``io.mocap.poses_from_frames`` (body origin
at the proximal endpoint, local x along the segment), in the live config's lab axes.
"""

from __future__ import annotations

import time

from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..core.types import SegmentFrames
from ..io.mocap import LiveConfig, poses_from_frames
from . import convert


class MocapSimulator(Node):
    def __init__(self, frames: SegmentFrames, cfg: LiveConfig, *, speed: float = 1.0,
                 start_delay: float = 2.0, name: str = "mocap_simulator"):
        super().__init__(name)
        from geometry_msgs.msg import PoseStamped
        self._Pose = PoseStamped
        self.frames, self.cfg = frames, cfg
        self.speed = float(speed)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                         reliability=ReliabilityPolicy.BEST_EFFORT)
        self.pubs = [self.create_publisher(PoseStamped, s.topic, qos) for s in cfg.segments]
        self.next = 0
        self.published = 0
        self.publish_wall: dict[int, float] = {}     # frame -> wall time of its poses (latency)
        self._t0: float | None = None
        self._start = time.monotonic() + float(start_delay)
        self.done = False
        self.create_timer(0.0005, self._tick)

    def _tick(self) -> None:
        if self.done:
            return
        now = time.monotonic()
        if now < self._start:
            return
        if self._t0 is None:
            self._t0 = now
        n = len(self.frames)
        while self.next < n:
            k = self.next
            if (self.frames.t[k] - self.frames.t[0]) / self.speed > now - self._t0:
                break
            pos, q = poses_from_frames(self.frames, k, self.cfg)
            stamp = convert.to_time(self.frames.t[k])
            for i, pub in enumerate(self.pubs):
                m = self._Pose()
                m.header.stamp = stamp
                m.header.frame_id = "mocap"
                m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in pos[i])
                (m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
                 m.pose.orientation.w) = (float(v) for v in q[i])
                pub.publish(m)
                self.published += 1
            self.publish_wall[k] = time.monotonic()
            self.next += 1
        if self.next >= n:
            self.done = True
