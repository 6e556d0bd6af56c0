"""Mocap driver simulators: play a segment bag as a real driver publishes it, in real time (or at
a speed factor), so live mode is tested against the drivers' behaviour, not our assumptions.
Poses follow ``io.mocap.poses_from_frames`` (body origin at the proximal endpoint, local x along
the segment) in the live config's lab axes; faults (drops, missing bodies, jitter, drift) come
from ``io.driver_model``.

``driver="vrpn"`` -- alvinsunyixiao/vrpn_mocap (``src/client.cpp``, ``src/tracker.cpp``,
``include/vrpn_mocap/tracker.hpp``): the connection is polled by a wall timer at
``update_freq`` (default 100 Hz); each poll hands out every frame captured since the last one,
and ``Tracker::HandlePose`` stamps each body ``get_clock()->now()`` as it publishes it, with
``frame_id`` = the ``frame_id`` parameter (default ``world``), on ``<tracker>/pose`` in the
client's namespace (``/vrpn_mocap/<tracker>/pose``); ``sensor_data_qos`` (default true) means
rclcpp's SensorDataQoS: best effort, keep last 5, volatile.

``driver="natnet"`` -- L2S-lab/natnet_ros2 (``src/natnet_ros2.cpp``): the NatNet frame callback
runs ``process_frame`` for each frame as it arrives, and ``process_rigid_body`` stamps each body
``get_clock()->now()``, ``frame_id`` = ``global_frame`` (default ``world``), topic
``<body name>/pose``, QoS ``rclcpp::QoS(1000)`` (reliable, keep last 1000).

``driver="mocap4r2"`` -- MOCAP4ROS2-Project/mocap4ros2_optitrack
(``mocap4r2_optitrack_driver/src/mocap4r2_optitrack_driver/mocap4r2_optitrack_driver.cpp``):
``process_frame`` runs from the NatNet frame callback and publishes one ``RigidBodies`` per
frame on ``rigid_bodies`` with ``rclcpp::QoS(1000)``, ``header.stamp = now() - frame_delay``
(the system's reported latency; here 0), ``frame_id`` = ``reference_frame`` (default ``map``),
``frame_number`` = the driver's own count of frames received (``frame_number_++``), so a
dropped camera frame leaves no gap in it. Message package: ``io/mocap4r2.py``.
"""

from __future__ import annotations

import struct
import time

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..core.types import SegmentFrames
from ..io.driver_model import DriverFaults, DriverSchedule
from ..io.mocap import LiveConfig, poses_from_frames
from ..io.mocap4r2 import make_body, set_bodies

DRIVERS = ("vrpn", "natnet", "mocap4r2")
#: time the driver's handler takes per body (stamp i of a frame is now() + i * HANDLER_S): a
#: C++ callback that fills and publishes a PoseStamped, tens of microseconds
HANDLER_S = 20e-6

SENSOR_DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                             reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.VOLATILE)   # rclcpp::SensorDataQoS
NATNET_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)        # rclcpp::QoS(1000)
#: the frame_id each driver stamps by default (vrpn_mocap frame_id, natnet_ros2 global_frame,
#: mocap4r2_optitrack_driver reference_frame)
DEFAULT_FRAME_ID = {"vrpn": "world", "natnet": "world", "mocap4r2": "map"}

_SENTINEL_NS = 1_234_567_890_987_654_321     # stamp / frame number values found in a template
_SENTINEL_FN = 0x0FEDCBA987654321


class _TemplateWriter:
    """Messages as CDR bytes for ``Publisher.publish`` (rclpy publishes bytes raw) without
    building message objects per publish: one template per key (a set of bodies), serialised by
    rclpy once, then the stamp and the fields written into a copy at their offsets (found in the
    template by sentinel values). A template whose written bytes do not deserialise to the same
    message (checked at its first use; the bytes themselves are not compared: rclpy leaves CDR's
    alignment padding uninitialised) is dropped and that key published as messages
    (``fallbacks`` counts them; test_live.py checks the bytes against the messages).

    A writer says what its message is (``message``), where the sentinels lie in a template
    (``_locate``: offsets or None) and how its fields go in (``_fill_bytes``)."""

    def __init__(self, msg_type, frame_id: str):
        self.Msg, self.frame_id = msg_type, frame_id
        self._templates: dict[tuple, tuple | None] = {}
        self.fallbacks = 0

    def _header(self, msg, stamp_ns: int):
        from builtin_interfaces.msg import Time
        msg.header.frame_id = self.frame_id
        msg.header.stamp = Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
        return msg

    def _template(self, key: tuple, sentinel_msg):
        """(bytes, stamp offset, the writer's offsets) of ``sentinel_msg``, or None."""
        from rclpy.serialization import serialize_message
        try:
            data = serialize_message(sentinel_msg)
        except (AssertionError, ValueError, TypeError, OverflowError):
            return None          # e.g. a uint32 frame_number (older packages): messages
        stamp = struct.pack("<iI", *divmod(_SENTINEL_NS, 1_000_000_000))
        offs = self._locate(key, data)
        if data.count(stamp) != 1 or offs is None:
            return None
        return bytearray(data), data.find(stamp), offs

    def _bytes(self, key: tuple, stamp_ns: int, args: tuple):
        """The bytes of ``self.message(*args)`` (stamped ``stamp_ns``), or the message itself
        for a key whose template failed."""
        fresh = key not in self._templates
        if fresh:
            self._templates[key] = self._template(key, self._sentinel_message(key))
        tpl = self._templates[key]
        if tpl is None:
            self.fallbacks += 1
            return self.message(*args)
        buf, o_st, offs = tpl
        out = bytearray(buf)
        struct.pack_into("<iI", out, o_st, *divmod(int(stamp_ns), 1_000_000_000))
        self._fill_bytes(out, offs, *args)
        data = bytes(out)
        if fresh:
            from rclpy.serialization import deserialize_message
            if deserialize_message(data, self.Msg) != self.message(*args):
                self._templates[key] = None
                self.fallbacks += 1
                return self.message(*args)
        return data


def _pack_pose(out: bytearray, offset: int, p, q) -> None:
    """geometry_msgs/Pose's 7 float64 (position x y z, orientation x y z w) at ``offset``."""
    struct.pack_into("<7d", out, offset, *(float(v) for v in p), *(float(v) for v in q))


class ArrayWriter(_TemplateWriter):
    """mocap4r2 RigidBodies arrays as CDR bytes, one template per set of bodies in a frame. The
    simulator in Python otherwise spends ~0.3 ms of CPU per 13-body array (1 kHz: a third of a
    core the 2-core machine then lacks for the graph, where the real driver is C++)."""

    def __init__(self, msg_type, frame_id: str, names: list[str]):
        super().__init__(msg_type, frame_id)
        self.names = list(names)

    def message(self, bodies, stamp_ns: int, fn: int, pos, quat):
        """The message the driver publishes (the reference the bytes are checked against)."""
        msg = self._header(self.Msg(), stamp_ns)
        msg.frame_number = fn
        rbs = []
        for i in bodies:
            rb = make_body(self.names[i])
            MocapSimulator._fill(rb.pose, pos[i], quat[i])
            rbs.append(rb)
        set_bodies(msg, rbs)
        return msg

    def _sentinel_pos(self):
        S = len(self.names)
        pos = np.array([[1e7 + 17.0 * i + 0.125, 2e7 + i, 3e7 + i] for i in range(S)])
        quat = np.array([[4e7 + i, 5e7 + i, 6e7 + i, 7e7 + i] for i in range(S)])
        return pos, quat

    def _sentinel_message(self, bodies):
        pos, quat = self._sentinel_pos()
        return self.message(bodies, _SENTINEL_NS, _SENTINEL_FN, pos, quat)

    def _locate(self, bodies, data):
        pos, _ = self._sentinel_pos()
        fn_b = struct.pack("<Q", _SENTINEL_FN)
        offs = [data.find(struct.pack("<d", pos[i, 0])) for i in bodies]
        if data.count(fn_b) != 1 or min(offs, default=0) < 0:
            return None
        return data.find(fn_b), offs

    def _fill_bytes(self, out, offs, bodies, stamp_ns, fn, pos, quat):
        o_fn, o_bodies = offs
        struct.pack_into("<Q", out, o_fn, int(fn))
        for i, o in zip(bodies, o_bodies):
            _pack_pose(out, o, pos[i], quat[i])

    def __call__(self, bodies, stamp_ns: int, fn: int, pos, quat):
        """Bytes (or, for a body set whose template failed its check, the message)."""
        return self._bytes(tuple(bodies), stamp_ns, (bodies, stamp_ns, fn, pos, quat))


class PoseWriter(_TemplateWriter):
    """PoseStamped as CDR bytes, one template: the driver's C++ handler fills and publishes a
    body in tens of microseconds (:data:`HANDLER_S`), where building 13 rclpy messages a frame
    took the simulator ~1.3 ms a tick (bench_latency --trace), all of it added to the frame's
    last body and so to the measured latency."""

    _SENTINEL_POSE = (1e7 + 0.125, 2e7 + 0.25, 3e7 + 0.5, 4e7, 5e7, 6e7, 7e7)

    def message(self, stamp_ns: int, p, q):
        m = self._header(self.Msg(), stamp_ns)
        MocapSimulator._fill(m.pose, p, q)
        return m

    def _sentinel_message(self, _key):
        v = self._SENTINEL_POSE
        return self.message(_SENTINEL_NS, v[:3], v[3:])

    def _locate(self, _key, data):
        o_pose = data.find(struct.pack("<7d", *self._SENTINEL_POSE))
        return None if o_pose < 0 else o_pose

    def _fill_bytes(self, out, o_pose, stamp_ns, p, q):
        _pack_pose(out, o_pose, p, q)

    def __call__(self, stamp_ns: int, p, q):
        """Bytes (or, with no usable template, the message)."""
        return self._bytes((), stamp_ns, (stamp_ns, p, q))


def _stream_time(sim) -> float | None:
    """Seconds of the recording a simulator should have played by now (wall time since its
    first tick after ``start_delay``, times ``speed``); None while done or still waiting."""
    if sim.done:
        return None
    now = time.monotonic()
    if now < sim._start:
        return None
    if sim._t0 is None:
        sim._t0 = now
    return (now - sim._t0) * sim.speed


class MocapSimulator(Node):
    def __init__(self, frames: SegmentFrames, cfg: LiveConfig, *, driver: str = "vrpn",
                 speed: float = 1.0, start_delay: float = 2.0, update_freq: float = 100.0,
                 faults: DriverFaults | None = None, frame_id: str | None = None,
                 name: str = "mocap_simulator"):
        super().__init__(name)
        if driver not in DRIVERS:
            raise ValueError(f"driver {driver!r}: expected one of {DRIVERS}")
        if (driver == "mocap4r2") != (cfg.type == "mocap4r2"):
            from ..core.errors import ConfigError
            raise ConfigError(f"{cfg.source}: type {cfg.type} does not fit driver {driver}")
        self.frames, self.cfg, self.driver = frames, cfg, driver
        self.speed = float(speed)
        self.frame_id = DEFAULT_FRAME_ID[driver] if frame_id is None else frame_id
        self.schedule = DriverSchedule(len(frames), len(cfg.segments), frames.rate, faults)
        if driver == "mocap4r2":
            from ..io.mocap4r2 import rigid_bodies_type
            self._Arr = rigid_bodies_type()
            self.pub_array = self.create_publisher(self._Arr, cfg.topic, NATNET_QOS)
            self._writer = ArrayWriter(self._Arr, self.frame_id, [s.body for s in cfg.segments])
        else:
            from geometry_msgs.msg import PoseStamped
            qos = SENSOR_DATA_QOS if driver == "vrpn" else NATNET_QOS
            self.pubs = [self.create_publisher(PoseStamped, s.topic, qos) for s in cfg.segments]
            self._pose_writer = PoseWriter(PoseStamped, self.frame_id)
        self.published = 0
        self.frames_sent = 0
        self.publish_wall: dict[int, float] = {}     # frame -> wall time of its first sample
        self._t0: float | None = None
        self._start = time.monotonic() + float(start_delay)
        self.done = False
        # vrpn_mocap polls on a wall timer; natnet / mocap4r2 publish from the frame callback
        period = 1.0 / float(update_freq) if driver == "vrpn" else 0.001
        self.create_timer(period, self._tick)

    @staticmethod
    def _fill(pose, p, q) -> None:
        pose.position.x, pose.position.y, pose.position.z = (float(v) for v in p)
        (pose.orientation.x, pose.orientation.y, pose.orientation.z,
         pose.orientation.w) = (float(v) for v in q)

    def _tick(self) -> None:
        t = _stream_time(self)
        if t is None:
            return
        for k, bodies in self.schedule.poll(t):
            pos, q = poses_from_frames(self.frames, k, self.cfg)
            self.publish_wall[k] = time.monotonic()
            if self.driver == "mocap4r2":
                # stamp now(), frame_number the driver's count (as upstream), as CDR bytes
                self.pub_array.publish(self._writer(bodies, self.get_clock().now().nanoseconds,
                                                    self.frames_sent, pos, q))
                self.published += 1
            else:
                # one clock reading per frame plus the modelled per-body offsets: the driver's
                # C++ handler takes microseconds per body, this Python loop milliseconds on a
                # loaded machine, which must not leak into the stamps
                base = self.get_clock().now().nanoseconds
                for j, i in enumerate(bodies):
                    off = self.schedule.stamp_offset(k, i) + HANDLER_S * j
                    self.pubs[i].publish(self._pose_writer(base + int(round(off * 1e9)),
                                                           pos[i], q[i]))
                    self.published += 1
            self.frames_sent += 1
        if self.schedule.done:
            self.done = True


class MarkerSimulator(Node):
    """Labelled markers as a mocap4r2 driver publishes them: one ``Markers`` per camera frame
    (MOCAP4ROS2-Project/mocap4ros2_optitrack ``mocap4r2_optitrack_driver.cpp``: topic
    ``markers``, ``rclcpp::QoS(1000)``, ``header.stamp = now()``, ``frame_id`` =
    ``reference_frame``, ``frame_number`` = the driver's count), positions in metres in the lab
    axes of the trial (mocap4r2_interfaces ``Marker.msg``). Faults: occluded markers
    (``missing``: ``occluded`` true, position the last one seen, as the message defines), and the
    labeller's odd mistake, two labels swapped in a frame (``swaps``)."""

    def __init__(self, markers, topic: str, *, speed: float = 1.0, start_delay: float = 2.0,
                 faults: DriverFaults | None = None, frame_id: str = "map",
                 name: str = "marker_simulator"):
        super().__init__(name)
        from ..io.mocap4r2 import markers_type
        self.m = markers
        self.speed = float(speed)
        self.frame_id = frame_id
        self.schedule = DriverSchedule(len(markers), len(markers.labels), markers.rate, faults)
        self.pub = self.create_publisher(markers_type(), topic, NATNET_QOS)
        self.published = self.frames_sent = 0
        self.publish_wall: dict[int, float] = {}
        self._last = np.full((len(markers.labels), 3), np.nan)
        self._t0: float | None = None
        self._start = time.monotonic() + float(start_delay)
        self.done = False
        self.create_timer(0.001, self._tick)

    def _tick(self) -> None:
        from ..io.mocap4r2 import make_markers
        t = _stream_time(self)
        if t is None:
            return
        for k, seen in self.schedule.poll(t):
            xyz = self.m.xyz[k].copy()
            occluded = np.ones(len(xyz), bool)
            occluded[seen] = False
            occluded |= ~np.isfinite(xyz).all(axis=1)
            ok = ~occluded
            self._last[ok] = xyz[ok]
            xyz[occluded] = np.nan_to_num(self._last[occluded])
            labels = list(self.m.labels)
            if k in self.schedule.swap:
                a, b = self.schedule.swap[k]
                labels[a], labels[b] = labels[b], labels[a]
            stamp = self.get_clock().now().to_msg()
            self.publish_wall[k] = time.monotonic()
            self.pub.publish(make_markers(labels, xyz, self.frames_sent, self.frame_id, stamp,
                                          occluded))
            self.published += 1
            self.frames_sent += 1
        if self.schedule.done:
            self.done = True
