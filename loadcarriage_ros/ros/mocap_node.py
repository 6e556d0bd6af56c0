"""Live source: rigid-body poses from a mocap driver -> one raw segment frame per camera frame
on the segments topic (``common.T_SEGMENTS``).

Input, by the live config's ``type`` (``io/mocap.py``):
  * ``pose_stamped``: one ``geometry_msgs/PoseStamped`` topic per body (vrpn_mocap,
    natnet_ros2, vicon bridges). Each body is stamped with the driver's clock when the driver
    handled it, so the bodies of one frame carry different stamps: frames are assembled by time
    (``io/frame_assembly.FrameAssembler``: clustering, a frame grid locked to the stream,
    counted statistics);
  * ``mocap4r2``: one ``mocap4r2_msgs/RigidBodies`` array per camera frame; its
    ``frame_number`` gives the frame, the assembler only puts it on the time grid.

Subscriptions are best effort (sensor data, as vrpn_mocap publishes by default; a best-effort
subscription also matches natnet_ros2's reliable publishers), deep enough for bursts.

Treatment of bad input (counted in the report and on /diagnostics):
  * a frame missing bodies ``frame_timeout_s`` after its first sample is published with those
    segments unseen (NaN; the kinematics node fills gaps up to max_gap frames) ->
    ``incomplete_frames``; a skipped grid index (dropped camera frame) reaches the kinematics
    node as a frame gap (filled there, counted as dropped frames);
  * a pose with non-finite values or a zero quaternion, or a mocap4r2 body with
    ``tracking_valid`` false, counts as missing -> ``bad_poses``; a mocap4r2 body whose name
    is not in the config -> ``unknown_bodies``;
  * a sample of a frame already published -> ``late_samples``;
  * ``header.frame_id`` other than the config's ``frame_id`` -> ``frame_id_mismatch`` (used,
    WARN logged once with the names, diagnostics WARN);
  * lab axes: a trunk that does not point along the config's ``lab.up`` (within 45 deg) in most
    frames means the axes are wrong -> ``trunk_not_up`` frames, WARN once it is the majority of
    at least 30 frames; a trunk with little of its length in the sagittal plane ->
    ``trunk_out_of_plane``.
Rate (``decimate``, from the graph launcher's ``live_decimation``: the live config's camera rate
over ``GraphSpec.max_rate_hz``): every ``decimate``-th camera frame is processed, the others are
counted as ``decimated_frames`` (diagnostics, the node's report, the run summary) and cost
almost nothing: a mocap4r2 array is judged by the ``frame_number`` read from its CDR bytes
before it is deserialised (``frame_number % decimate == 0`` is kept; the assembler sees
``frame_number // decimate`` at the processing rate, so a lost kept frame is still a counted
skip); PoseStamped bodies are assembled at the camera rate and every ``decimate``-th grid
index published. Published frames are numbered at the processing rate.

Backlog (``max_backlog_s``, ``release_frames`` from the launcher's ``live_release_frames``): a
live source cannot slow the camera down, so when the analysis falls behind, queueing would
make every later answer later still. The source keeps the stamps and publication times of the
frames whose joint loads have not come back (``joint_loads``, read raw). Frame k can be
answered only once the ``release_frames`` frames after it are out (the fixed lag and the gait
confirmation), so its backlog runs from the publication of frame k + ``release_frames``: while
that exceeds ``max_backlog_s`` (default 2 s) a new frame is not published but counted as
``shed_frames`` (diagnostics WARN; a gap the kinematics fills up to max_gap frames, or restarts
after). The release frames themselves are never shed (shedding them would leave frame k
unanswerable), and at most ``max_shed_run`` frames in a row are shed (the launcher: the
kinematics' max_gap - 1), then one is published: a shorter gap is filled by the kinematics,
which so keeps answering (longer gaps restart its filter, which then answers nothing until
its lag is full again: shedding everything would never let it catch up). While behind, the
graph so sees every ``max_shed_run + 1``-th frame; the backlog stays bounded and processing
never falls further behind as long as it can take that rate.
``answer_latency`` in the report: publication -> joint loads back, p50 / p99 / max and its
growth per second of stream.
The frame time is the assembler's grid time on the driver's clock; no /clock is published live
(``/clock`` means simulated time, which a live graph does not have).
End of stream: Ctrl-C, or ``idle_end_s`` seconds without any pose (tests, scripted sessions).
"""

from __future__ import annotations

import math
import struct
import time
from collections import deque

import numpy as np

from ..core.types import SegmentFrames
from ..io import timebase
from ..io.frame_assembly import FrameAssembler
from ..io.mocap import LiveConfig, endpoint_geometry, endpoints_from_poses, warm_kernels
from ..io.mocap4r2 import body_name, body_valid, bodies_of, marker_arrays, package_name
from . import convert
from .common import T_JOINT_LOADS, T_SEGMENTS, GraphNode


_STAMP = struct.Struct("<iI")


def numbered_cdr_reader(msg_type):
    """A function reading ``frame_number`` from the CDR bytes of a message that begins with a
    std_msgs/Header and then ``frame_number`` (mocap4r2 RigidBodies / Markers: uint64; older
    packages uint32), without deserialising it; None when the layout is not that (checked
    once against rclpy's own serialiser, so a different package version falls back to
    deserialising every message). CDR (little endian, XCDR1 as rmw writes it): 4-byte
    encapsulation, then stamp (int32, uint32), frame_id (uint32 length incl. NUL, bytes),
    frame_number aligned to its size from the payload start."""
    from rclpy.serialization import serialize_message
    kind = msg_type.get_fields_and_field_types().get("frame_number")
    fmt = {"uint64": "<Q", "uint32": "<I", "int64": "<q", "int32": "<i"}.get(kind)
    fields = list(msg_type.get_fields_and_field_types())
    if fmt is None or fields[:2] != ["header", "frame_number"]:
        return None
    size = struct.calcsize(fmt)
    unpack = struct.Struct(fmt).unpack_from

    def read(data: bytes) -> int:
        (n,) = struct.unpack_from("<I", data, 12)
        pos = 12 + n                               # payload offset after frame_id
        pos = (pos + size - 1) // size * size
        return unpack(data, 4 + pos)[0]
    for fid, fn in (("map", 123456789), ("", 7), ("world_frame_x", 2 ** 31 + 5)):
        m = msg_type()
        m.header.frame_id = fid
        m.header.stamp.sec, m.header.stamp.nanosec = 5, 6
        m.frame_number = fn
        try:
            if read(serialize_message(m)) != fn:
                return None
        except struct.error:
            return None
    return read


def _finite_pose(vals) -> bool:
    """A usable pose: every value finite and a non-zero quaternion (drivers send zeros, or
    NaN, for a body they lost)."""
    return all(math.isfinite(v) for v in vals) and tuple(vals[3:]) != (0, 0, 0, 0)


_POSE = struct.Struct("<7d")


def rigid_bodies_cdr_reader(msg_type):
    """A function reading a mocap4r2_interfaces 2.0.0 ``RigidBodies`` from its CDR bytes:
    (stamp ns, frame_id, [(name, tracking_valid, (px, py, pz, qx, qy, qz, qw)), ...]), the
    markers skipped; None for another layout (older packages), checked once against rclpy's
    serialiser with bodies that carry markers. Layout (XCDR1, aligned from the payload
    start): header, uint64 frame_number, uint32 count, then per RigidBody int32 id, string
    name, bool tracking_valid, Pose (7 float64), float32 mean_error, Marker[] (int32 id,
    string name, Point (3 float64), bool occluded, float32 residual)."""
    from rclpy.serialization import serialize_message
    from ..io.mocap4r2 import rigid_body_type
    body = rigid_body_type()
    if list(msg_type.get_fields_and_field_types()) != ["header", "frame_number",
                                                         "rigid_bodies"] or \
            list(body.get_fields_and_field_types()) != ["id", "name", "tracking_valid", "pose",
                                                         "mean_error", "markers"]:
        return None
    u32 = struct.Struct("<I").unpack_from

    def string(data, o):
        o += -(o - 4) % 4
        (n,) = u32(data, o)
        return data[o + 4:o + 3 + n].decode(), o + 4 + n

    def read(data):
        sec, nsec = _STAMP.unpack_from(data, 4)
        frame_id, o = string(data, 12)
        o += -(o - 4) % 8 + 8                          # frame_number (uint64)
        (count,) = u32(data, o)
        o += 4
        bodies = []
        for _ in range(count):
            o += -(o - 4) % 4 + 4                      # id
            name, o = string(data, o)
            valid = data[o] != 0
            o += 1
            o += -(o - 4) % 8
            pose = _POSE.unpack_from(data, o)
            o += 56 + 4                                # pose, mean_error (float32, aligned)
            (nm,) = u32(data, o)
            o += 4
            for _ in range(nm):                        # markers: skipped
                o += -(o - 4) % 4 + 4
                _, o = string(data, o)
                o += -(o - 4) % 8 + 24 + 1             # position, occluded
                o += -(o - 4) % 4 + 4                  # residual
            bodies.append((name, valid, pose))
        return sec * 1_000_000_000 + nsec, frame_id, bodies

    from ..io.mocap4r2 import make_body, marker_type, set_bodies
    m = msg_type()
    m.header.frame_id, m.frame_number = "map_x", 77
    m.header.stamp.sec, m.header.stamp.nanosec = 12, 34
    rbs = []
    for j, (name, valid) in enumerate((("pelvis", True), ("a_long_body_name", False),
                                       ("t", True))):
        rb = make_body(name)
        rb.tracking_valid = valid
        rb.pose.position.x, rb.pose.position.y, rb.pose.position.z = 0.5 + j, -1.25, 3.0
        rb.pose.orientation.x, rb.pose.orientation.w = 0.6, 0.8
        rb.mean_error = 0.001
        mk = []
        for q in range(j + 1):
            k = marker_type()()
            k.name, k.position.x, k.occluded, k.residual = "m" * (q + 1), 1.0 + q, q == 1, 0.5
            mk.append(k)
        rb.markers = mk
        rbs.append(rb)
    set_bodies(m, rbs)
    try:
        stamp, fid, got = read(serialize_message(m))
    except (struct.error, IndexError, UnicodeDecodeError):
        return None
    want = [(rb.name, rb.tracking_valid, (rb.pose.position.x, rb.pose.position.y,
                                          rb.pose.position.z, rb.pose.orientation.x,
                                          rb.pose.orientation.y, rb.pose.orientation.z,
                                          rb.pose.orientation.w)) for rb in rbs]
    if (stamp, fid, got) != (12_000_000_034, "map_x", want):
        return None
    return read


def answer_latency_stats(samples) -> dict:
    """p50 / p99 / max (ms) of the latencies (publication of a frame -> its joint loads back
    at the source) and their growth (slope of a straight line through (publication time,
    latency), ms per s of stream): a graph that keeps up holds it flat, one that falls behind
    makes it grow until frames are shed."""
    t = np.array([a for a, _ in samples]) - samples[0][0]
    lat = np.array([b for _, b in samples]) * 1e3
    return {"n": int(lat.size), "p50_ms": float(np.percentile(lat, 50)),
            "p99_ms": float(np.percentile(lat, 99)), "max_ms": float(lat.max()),
            "growth_ms_per_s": float(np.polyfit(t, lat, 1)[0]) if t[-1] > 1.0 else None,
            "span_s": float(t[-1])}


def sensor_qos(depth: int = 100):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


def warm_stages(pipeline, names, rate_hz: float, floor_y: float) -> float | None:
    """Build the streaming analysis stages of ``pipeline`` (a PipelineConfig) once, as
    core.pipeline.StreamingPipeline, and drop them; returns the seconds it took (None for a
    zero-phase config, which has no stream).

    Every stage compiles, or loads from numba's cache, the kernels it steps with when it is
    constructed (test_jit: a whole stream adds no signature), but the graph's analysis nodes
    construct their stages at their first message (the segment names and floor come with it):
    in a live graph that is the stream's first frame, and loading ~20 kernels there (~0.25 s
    on the 2-core bench machine) stalled the first outputs, which then queued behind it
    (bench/latency_tail.py: the first 9-27 outputs 50-110 ms over the lag). Building the same
    stages here, when the live source is built and before any camera frame, loads them into
    this process: the nodes of a one-process graph find them loaded. (Nodes in their own
    processes load them in theirs.)"""
    if getattr(pipeline, "lag_frames", None) is None:
        return None
    from ..core.pipeline import StreamingPipeline
    t0 = time.monotonic()
    StreamingPipeline(pipeline, names, float(rate_hz), float(floor_y))
    return time.monotonic() - t0


class MocapSource(GraphNode):
    def __init__(self, cfg: LiveConfig, *, max_pending: int = 32, name: str = "source",
                 decimate: int = 1, max_backlog_s: float | None = None,
                 release_frames: int = 0, max_shed_run: int = 14, pipeline=None, **kw):
        super().__init__(name, **kw)
        if not (isinstance(decimate, int) and decimate >= 1):
            from ..core.errors import ConfigError
            raise ConfigError(f"live source: decimate = {decimate!r}, expected an integer >= 1")
        self.decimate = int(decimate)
        self.max_backlog_s = None if max_backlog_s is None else float(max_backlog_s)
        self.release_frames = max(0, int(release_frames))
        self.max_shed_run = max(1, int(max_shed_run))
        self._shed_run = 0
        from loadcarriage_ros.msg import SegmentKinematics
        self.cfg = cfg
        self.names = cfg.names
        self.S = len(self.names)
        self.pub = self.output(T_SEGMENTS, SegmentKinematics)
        self.markers = None
        if cfg.type == "markers":
            from ..io.live_markers import LiveMarkerModel, calibration_for
            from ..io.marker_map import load_marker_map
            mm = load_marker_map(cfg.marker_map)
            static = None
            if cfg.static:
                from ..io.trial import read_markers
                static = read_markers(cfg.static, "static")[0]
            self.markers = LiveMarkerModel(mm, calibration_for(
                mm, calibration=cfg.calibration, static=static), cast_rms_max=cfg.cast_rms_max)
            self.floor_y = self.markers.cal.floor_y
        else:
            self.floor_y = cfg.floor_y
        # a Markers array is one sample of one "body" (the whole frame)
        # numbered frames (mocap4r2) are decimated before assembly, so the assembler's grid
        # runs at the processing rate; PoseStamped bodies are assembled at the camera rate
        self._numbered = cfg.type in ("mocap4r2", "markers")
        grid_rate = cfg.rate_hz / self.decimate if self._numbered else cfg.rate_hz
        self.assembler = FrameAssembler(1 if self.markers else self.S, grid_rate,
                                        timeout_s=cfg.frame_timeout_s, max_open=max_pending)
        self._frame = 0
        self._last_pose_wall: float | None = None
        self.done = False
        for key in ("incomplete_frames", "bad_poses", "late_samples", "frames",
                    "frame_id_mismatch", "trunk_not_up", "trunk_out_of_plane",
                    "axes_checked", "decimated_frames", "shed_frames"):
            self.notes[key] = 0
        self.notes["decimate"] = self.decimate
        self.notes["stream_rate_hz"] = float(cfg.rate_hz)
        self.notes["rate_hz"] = float(cfg.rate_hz) / self.decimate
        self.notes["max_backlog_s"] = self.max_backlog_s
        self.notes["release_frames"] = self.release_frames
        self._in_flight: deque[int] = deque()      # stamps (ns) published, joint loads pending
        self._pub_wall: deque[float] = deque()     # their publication times (monotonic)
        self._answer: deque = deque(maxlen=200_000)   # (published, latency s) per answer
        self.max_seen_in_flight = 0
        self._other_frame_ids: set[str] = set()
        self._warned: set[str] = set()
        self._trunk = self.names.index("trunk")
        # length of the trunk body's local axis (rigid bodies; a marker config has no bodies)
        self._trunk_len = float(np.linalg.norm(
            np.asarray(cfg.segments[self._trunk].distal, float)
            - np.asarray(cfg.segments[self._trunk].proximal, float))) \
            if self._trunk < len(cfg.segments) else 0.0
        # the bodies' local endpoints and the lab axes, once; the endpoints kernel compiled
        # (or loaded from numba's cache) now, not at the first frame
        self._geometry = endpoint_geometry(cfg) if not self.markers else None
        warm_kernels()
        # the analysis stages of this process (one-process graph), warmed before the stream
        self.notes["warm_stages_s"] = None if pipeline is None else warm_stages(
            pipeline, self.names, cfg.rate_hz / self.decimate, self.floor_y)
        qos = sensor_qos()
        if cfg.type == "markers":
            from ..io.mocap4r2 import markers_type
            self.notes["mocap4r2_package"] = package_name()
            self._subscribe_numbered(markers_type(), self._on_markers, qos)
        elif cfg.type == "pose_stamped":
            from geometry_msgs.msg import PoseStamped
            for i, seg in enumerate(cfg.segments):
                self.create_subscription(PoseStamped, seg.topic,
                                         lambda m, i=i: self._on_pose(i, m), qos)
                self.received.setdefault(seg.topic, 0)
        else:
            from ..io.mocap4r2 import rigid_bodies_type
            self.notes["mocap4r2_package"] = package_name()
            self._body_index = {s.body: i for i, s in enumerate(cfg.segments)}
            self.notes["unknown_bodies"] = 0
            self._subscribe_numbered(rigid_bodies_type(), self._on_array, qos)
        if self.max_backlog_s is not None:
            from loadcarriage_ros.msg import JointLoads
            self.create_subscription(JointLoads, T_JOINT_LOADS, self._on_ack, 10, raw=True)
        self.create_timer(0.01, self._tick)

    # -- decimation before deserialisation (numbered arrays) --------------------------------------
    def _subscribe_numbered(self, msg_type, handler, qos) -> None:
        """Subscribe to the array topic raw when its layout is known: the frame number is read
        from the CDR (``numbered_cdr_reader``), so a decimated frame is never deserialised, and
        a RigidBodies array is read from its bytes (``rigid_bodies_cdr_reader``); otherwise
        (another package version) as messages, decimated after deserialising."""
        self.received.setdefault(self.cfg.topic, 0)
        # raw where the bytes save work: decimation (a dropped frame is never deserialised)
        # and RigidBodies (read from its CDR); a Markers array at full rate as before
        raw = self.decimate > 1 or handler == self._on_array
        reader = numbered_cdr_reader(msg_type) if raw else None
        if reader is None:
            def cb(msg):
                fn = int(msg.frame_number)
                if fn % self.decimate:
                    self._decimated(msg)
                    return
                handler(msg, fn // self.decimate)
            self.create_subscription(msg_type, self.cfg.topic, cb, qos)
            return
        from rclpy.serialization import deserialize_message
        if self.decimate > 1:
            self.notes["decimated_before_deserialising"] = True
        read_bodies = rigid_bodies_cdr_reader(msg_type) if handler == self._on_array else None
        if read_bodies is not None:
            self._read_bodies = read_bodies
            self.notes["read_from_cdr"] = True

        def raw_cb(data: bytes):
            try:
                fn = reader(data)
                if fn % self.decimate:
                    self._decimated(None)
                    return
                if read_bodies is not None:
                    self._on_array_cdr(data, fn // self.decimate)
                else:
                    handler(deserialize_message(data, msg_type), fn // self.decimate)
            except (struct.error, IndexError, UnicodeDecodeError) as exc:
                # bytes that are not this layout (a truncated or foreign message): counted
                self.notes["unreadable_messages"] = self.notes.get("unreadable_messages", 0) + 1
                self.reject(f"{self.cfg.topic}: unreadable message", exc)
        self.create_subscription(msg_type, self.cfg.topic, raw_cb, qos, raw=True)

    def _decimated(self, msg) -> None:
        """A camera frame left out by decimation: counted as received and decimated."""
        if self.done:
            return
        self.received[self.cfg.topic] += 1
        self._last_pose_wall = time.monotonic()
        self.notes["decimated_frames"] += 1

    def _on_ack(self, data: bytes) -> None:
        """Joint loads came back up to this stamp: those frames are no longer in flight."""
        if len(data) < 12:
            return
        sec, nsec = _STAMP.unpack_from(data, 4)
        upto = sec * 1_000_000_000 + nsec + 2_000     # the core's seconds round to the ns
        q, pub = self._in_flight, self._pub_wall
        t_pub = None
        while q and q[0] <= upto:
            q.popleft()
            t_pub = pub.popleft()
        if t_pub is not None:
            # the answer's latency: publication of the frame -> its joint loads back here
            # (the algorithmic lag, the analysis and its transport)
            now = time.monotonic()
            self._answer.append((t_pub, now - t_pub))

    # -- input ------------------------------------------------------------------------------------
    def _check_frame_id(self, frame_id: str) -> None:
        if frame_id != self.cfg.frame_id:
            self.notes["frame_id_mismatch"] += 1
            if frame_id not in self._other_frame_ids:
                self._other_frame_ids.add(frame_id)
                self.get_logger().warning(
                    f"poses in frame_id {frame_id!r}, the live config {self.cfg.source} says "
                    f"frame_id {self.cfg.frame_id!r}: check the driver's frame (vrpn_mocap "
                    "frame_id, natnet_ros2 global_frame) and the config's lab axes; counted "
                    "as frame_id_mismatch")

    @staticmethod
    def _values(pose):
        p, o = pose.position, pose.orientation
        vals = (p.x, p.y, p.z, o.x, o.y, o.z, o.w)
        return vals if _finite_pose(vals) else None

    def _arrived(self, topic: str, msg) -> float | None:
        """Count a message of ``topic`` and check its frame_id; its arrival time (monotonic),
        or None once the source is done (the message is then ignored)."""
        if self.done:
            return None
        self.received[topic] += 1
        now = time.monotonic()
        self._last_pose_wall = now
        self._check_frame_id(msg.header.frame_id)
        return now

    def _on_pose(self, i: int, msg) -> None:
        now = self._arrived(self.cfg.segments[i].topic, msg)
        if now is None:
            return
        vals = self._values(msg.pose)
        if vals is None:
            self.notes["bad_poses"] += 1
            return
        self._publish(self.assembler.add(i, convert.time_key(msg.header.stamp), vals, now))

    def _on_array(self, msg, fn: int) -> None:
        now = self._arrived(self.cfg.topic, msg)
        if now is None:
            return
        bodies = [(body_name(rb), body_valid(rb), self._values(rb.pose)) for rb in bodies_of(msg)]
        self._array_bodies(convert.time_key(msg.header.stamp), fn, bodies, now)

    def _on_array_cdr(self, data: bytes, fn: int) -> None:
        """A RigidBodies array read from its CDR (``rigid_bodies_from_cdr``): the same as
        ``_on_array`` on the deserialised message, without building ~60 message objects."""
        stamp, frame_id, bodies = self._read_bodies(data)
        if self.done:
            return
        self.received[self.cfg.topic] += 1
        now = time.monotonic()
        self._last_pose_wall = now
        self._check_frame_id(frame_id)
        self._array_bodies(stamp, fn, [(n, v, p if _finite_pose(p) else None)
                                       for n, v, p in bodies], now)

    def _array_bodies(self, stamp: int, fn: int, bodies, now: float) -> None:
        out = []
        for name, valid, vals in bodies:
            i = self._body_index.get(name)
            if i is None:
                self.notes["unknown_bodies"] += 1
                continue
            if not valid or vals is None:
                self.notes["bad_poses"] += 1
                continue
            out += self.assembler.add(i, stamp, vals, now, frame_number=fn)
        self._publish(out)

    def _on_markers(self, msg, fn: int) -> None:
        now = self._arrived(self.cfg.topic, msg)
        if now is None:
            return
        labels, xyz = marker_arrays(msg)
        self._publish(self.assembler.add(0, convert.time_key(msg.header.stamp), (labels, xyz),
                                         now, frame_number=fn))

    # -- output -----------------------------------------------------------------------------------
    def _publish(self, frames) -> None:
        for f in frames:
            self._publish_frame(f)
        self.notes["late_samples"] = self.assembler.stats["late_samples"]

    def _publish_frame(self, f) -> None:
        index = f.index
        if not self._numbered and self.decimate > 1:
            if f.index % self.decimate:            # PoseStamped: decimated after assembly
                self.notes["decimated_frames"] += 1
                return
            index = f.index // self.decimate
        if self.max_backlog_s is not None and len(self._pub_wall) > self.release_frames and \
                time.monotonic() - self._pub_wall[self.release_frames] > self.max_backlog_s \
                and self._shed_run < self.max_shed_run:
            self.notes["shed_frames"] += 1         # the analysis is behind: bounded backlog
            self._shed_run += 1
            return
        self._shed_run = 0
        t = timebase.core_time_ns(f.t_ns)
        if self.markers is not None:
            labels, xyz = f.samples[0]
            prox, dist = self.markers.segments(t, labels, xyz)
            self.notes["cast_rejected"] = self.markers.stats["cast_rejected"]
            self.notes["occluded_markers"] = self.markers.stats["occluded_markers"]
            self._send_frame(f, index, t, prox, dist)
            return
        pos = np.full((self.S, 3), np.nan)
        quat = np.tile([0.0, 0.0, 0.0, 1.0], (self.S, 1))
        for i, vals in f.samples.items():
            pos[i], quat[i] = vals[:3], vals[3:]
        if not f.complete:
            self.notes["incomplete_frames"] += 1
        prox, dist = endpoints_from_poses(self.cfg, pos, quat, self._geometry)
        self._check_axes(f, prox, dist)
        self._send_frame(f, index, t, prox, dist)

    def _send_frame(self, f, index, t, prox, dist) -> None:
        frames = SegmentFrames(t=np.array([t]), names=self.names, proximal=prox[None],
                               distal=dist[None], floor_y=self.floor_y)
        self.send(self.pub, convert.frame_to_cdr(frames, 0, index, ns=f.t_ns))
        if self.max_backlog_s is not None:
            self._in_flight.append(int(f.t_ns))
            self._pub_wall.append(time.monotonic())
            self.max_seen_in_flight = max(self.max_seen_in_flight, len(self._in_flight))
            self.notes["max_seen_in_flight"] = self.max_seen_in_flight
        self._frame += 1
        self.notes["frames"] = self._frame

    def _check_axes(self, f, prox, dist) -> None:  # noqa: C901 (rigid bodies only)
        """Count frames whose trunk axis is not along the config's up axis (lab axes check).
        The trunk's axis in the lab is its rotated local axis (distal - proximal): its
        components along the config's forward and up are the sagittal endpoints' difference
        (io.mocap.endpoints_from_poses projects on exactly those), its length the local
        axis's (a rotation keeps lengths)."""
        i = self._trunk
        if i not in f.samples:
            return
        n = self._trunk_len
        if not n > 0:
            return
        self.notes["axes_checked"] += 1
        up = float(dist[i, 1] - prox[i, 1]) / n
        fwd = float(dist[i, 0] - prox[i, 0]) / n
        if up < math.cos(math.radians(45)):
            self.notes["trunk_not_up"] += 1
        if math.hypot(up, fwd) < 0.7:
            self.notes["trunk_out_of_plane"] += 1
        checked = self.notes["axes_checked"]
        if checked >= 30 and "axes" not in self._warned and \
                self.notes["trunk_not_up"] > checked / 2:
            self._warned.add("axes")
            self.get_logger().warning(
                f"lab axes: the trunk is not along lab.up in {self.notes['trunk_not_up']} of "
                f"{checked} frames; check lab: {{forward, up}} of {self.cfg.source} against the "
                f"driver's frame {self.cfg.frame_id!r}")

    def _tick(self) -> None:
        if self.done:
            return
        now = time.monotonic()
        self._publish(self.assembler.poll(now))
        idle = self.cfg.idle_end_s
        if idle is not None and self._last_pose_wall is not None and \
                now - self._last_pose_wall > idle:
            self.stop_early()

    def stop_early(self) -> None:
        """End of the live stream: publish what is pending, announce the end."""
        if self.done:
            return
        self._publish(self.assembler.flush())
        self.done = True
        self.finished = True
        self.notes["assembly"] = dict(self.assembler.stats)
        self.notes["assembly_summary"] = self.assembler.summary()
        never = [(s.name, s.topic or s.body) for s, n in
                 zip(self.cfg.segments, self.assembler.per_body) if n == 0]
        if never:
            self.notes["bodies_never_seen"] = [f"{n} ({src})" for n, src in never]
        if self._other_frame_ids:
            self.notes["frame_ids_seen"] = sorted(self._other_frame_ids)
        if len(self._answer) >= 10:
            self.notes["answer_latency"] = answer_latency_stats(self._answer)
        self.announce_end()

    def diagnostic_status(self):
        """As every node's, and WARN while frames are shed (the analysis is behind)."""
        from diagnostic_msgs.msg import DiagnosticStatus
        st = super().diagnostic_status()
        shed = self.notes["shed_frames"]
        if shed and st.level == DiagnosticStatus.OK:
            st.level = DiagnosticStatus.WARN
            st.message = f"{shed} frames shed (analysis behind); {st.message}"
        return st

    def publish_diagnostics(self) -> None:
        self.notes["assembly"] = dict(self.assembler.stats)
        super().publish_diagnostics()

    def status_values(self):
        st = self.assembler.stats
        out = {k: self.notes[k] for k in ("frames", "incomplete_frames", "bad_poses",
                                          "late_samples", "frame_id_mismatch", "trunk_not_up")}
        out.update({"decimate": self.decimate, "decimated frames": self.notes["decimated_frames"],
                    "shed frames (analysis behind)": self.notes["shed_frames"],
                    "frames in flight": len(self._in_flight)})
        out.update({"pending": self.assembler.pending,
                    "camera frames skipped": st["skipped_indices"],
                    "grid residual RMS (ms)": round(st["residual_rms_ms"], 3),
                    "grid period (ms)": st["period_ms"] and round(st["period_ms"], 4),
                    "frames off the grid": st["off_grid"]})
        return out
