"""Live motion capture as rigid-body poses: the live config, and poses <-> segment endpoints.

Mocap drivers (vrpn_mocap, natnet_ros2, vicon_bridge) publish one ``geometry_msgs/PoseStamped``
per rigid body and camera frame. Here each segment has a rigid body (topic in the config) and
its proximal and distal endpoints are fixed points in that body's local frame. The lab frame of
the poses has a forward and an up axis (config ``lab``); endpoints are projected onto them to
give the sagittal (X forward, Y up) coordinates of the core.

Live config (YAML, validated; unknown keys refused)::

    type: pose_stamped      # pose_stamped: one geometry_msgs/PoseStamped topic per rigid body
                            #   (vrpn_mocap, natnet_ros2, vicon bridges);
                            # mocap4r2: one mocap4r2_msgs/RigidBodies array per camera frame
                            #   on ``topic`` (mocap4ros2 drivers), bodies found by ``body`` name
    topic: /rigid_bodies    # mocap4r2 only: the RigidBodies topic
    frame_id: world         # the frame the driver stamps (vrpn_mocap and natnet_ros2: world);
                            # poses in another frame are used and counted, with a WARN
    rate_hz: 120            # the mocap frame rate
    body_mass: 72.6         # kg (or give --mass)
    floor_y: 0.0            # height of the walking surface along the lab's up axis, m
    lab: {forward: +x, up: +z}
    frame_timeout_s: 0.1    # a frame still missing segments this long after its first pose is
                            # published with those segments unseen (NaN -> gap-filled, counted)
    idle_end_s: null        # end of stream after this long without poses (null: until Ctrl-C)
    segments:
      trunk: {topic: /vrpn_mocap/trunk/pose, proximal: [0, 0, 0], distal: [0.45, 0, 0]}
      ...                   # (mocap4r2: {body: trunk, proximal: ..., distal: ...})

Frames are assembled from the per-body stamps by time (``io/frame_assembly.py``), or by the
array's ``frame_number`` (mocap4r2).

The mocap simulator (ros/mocap_sim.py) plays a segment bag as such poses: each body's origin is
the segment's proximal endpoint, its local x axis points along the segment, and the distal
endpoint is at (L, 0, 0) with L the segment's median length in the bag. So a simulated live
trial is the bag with every segment made rigid (``rigid_frames``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

import numpy as np
import yaml

from ..core._jit import kernel
from ..core.errors import ConfigError, DataError
from ..core.types import SEGMENTS, SegmentFrames

_TOP_KEYS = {"type", "topic", "frame_id", "rate_hz", "body_mass", "floor_y", "lab",
             "frame_timeout_s", "idle_end_s", "segments", "marker_map", "calibration", "static",
             "cast_rms_max_m"}
SOURCE_TYPES = ("pose_stamped", "mocap4r2", "markers")
_MARKER_KEYS = {"marker_map", "calibration", "static", "cast_rms_max_m"}
_AXES = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0),
         "+z": (0, 0, 1), "-z": (0, 0, -1)}


@dataclass(frozen=True)
class RigidSegment:
    name: str
    topic: str | None         # pose_stamped: the body's PoseStamped topic
    proximal: np.ndarray      # (3,) in the body's local frame, m
    distal: np.ndarray        # (3,)
    body: str | None = None   # mocap4r2: rigid_body_name in the RigidBodies array


@dataclass(frozen=True)
class LiveConfig:
    source: str
    rate_hz: float
    body_mass: float | None
    floor_y: float
    forward: np.ndarray
    up: np.ndarray
    frame_timeout_s: float
    idle_end_s: float | None
    segments: tuple[RigidSegment, ...]
    type: str = "pose_stamped"
    topic: str | None = None
    frame_id: str = "world"
    marker_map: str | None = None        # markers: the marker map YAML (as for convert)
    calibration: str | None = None       # markers: calibration YAML (loadcarriage calibrate)
    static: str | None = None            # markers: or a static trial file to calibrate from
    cast_rms_max: float = 0.01

    @property
    def names(self) -> tuple[str, ...]:
        if self.type == "markers":
            from .marker_map import load_marker_map
            return load_marker_map(self.marker_map).measured
        return tuple(s.name for s in self.segments)

    @classmethod
    def from_yaml(cls, path: str | Path) -> "LiveConfig":
        path = Path(path)
        try:
            doc = yaml.safe_load(path.read_text())
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read live config: {exc}") from None
        except yaml.YAMLError as exc:
            raise ConfigError(f"{path}: not valid YAML: {exc}") from None
        return cls.from_dict(doc, str(path))

    @classmethod
    def from_dict(cls, doc, source: str = "<live config>") -> "LiveConfig":
        if not isinstance(doc, Mapping):
            raise ConfigError(f"{source}: expected a mapping with keys {sorted(_TOP_KEYS)}")
        unknown = set(doc) - _TOP_KEYS
        if unknown:
            raise ConfigError(f"{source}: unknown key(s) {sorted(unknown)}; known: "
                              f"{sorted(_TOP_KEYS)}")

        def num(key, default=None, *, positive=False, allow_none=False):
            v = doc.get(key, default)
            if v is None and allow_none:
                return None
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or (positive and v <= 0):
                raise ConfigError(f"{source}: {key} = {v!r}, expected a "
                                  f"{'positive ' if positive else ''}number")
            return float(v)

        rate = num("rate_hz", positive=True)
        mass = num("body_mass", None, positive=True, allow_none=True)
        floor_y = num("floor_y", 0.0)
        timeout = num("frame_timeout_s", 0.1, positive=True)
        idle = num("idle_end_s", None, positive=True, allow_none=True)
        lab = doc.get("lab", {"forward": "+x", "up": "+z"})
        if not isinstance(lab, Mapping) or set(lab) - {"forward", "up"}:
            raise ConfigError(f"{source}: lab must be {{forward: AXIS, up: AXIS}}")
        fwd, up = lab.get("forward", "+x"), lab.get("up", "+z")
        for key, val in (("lab.forward", fwd), ("lab.up", up)):
            if val not in _AXES:
                raise ConfigError(f"{source}: {key} = {val!r}, expected one of {sorted(_AXES)}")
        f_vec, u_vec = np.array(_AXES[fwd], float), np.array(_AXES[up], float)
        if abs(f_vec @ u_vec) > 0:
            raise ConfigError(f"{source}: lab.forward {fwd} and lab.up {up} must be different axes")
        kind = doc.get("type", "pose_stamped")
        if kind not in SOURCE_TYPES:
            raise ConfigError(f"{source}: type = {kind!r}, expected one of {list(SOURCE_TYPES)}")
        frame_id = doc.get("frame_id", "world")
        if not isinstance(frame_id, str) or not frame_id:
            raise ConfigError(f"{source}: frame_id = {frame_id!r}, expected a frame name")
        array_topic = doc.get("topic")
        if kind == "markers":
            return cls._markers_from_dict(doc, source, rate, mass, timeout, idle, frame_id)
        extra = sorted(set(doc) & _MARKER_KEYS)
        if extra:
            raise ConfigError(f"{source}: {extra} are for type markers")
        if kind == "mocap4r2":
            if not isinstance(array_topic, str) or not array_topic:
                raise ConfigError(f"{source}: type mocap4r2 needs topic: the RigidBodies topic")
        elif array_topic is not None:
            raise ConfigError(f"{source}: topic is for type mocap4r2; pose_stamped gives each "
                              "segment its own topic")
        ref_key = "topic" if kind == "pose_stamped" else "body"
        segs = doc.get("segments")
        if not isinstance(segs, Mapping) or not segs:
            raise ConfigError(f"{source}: segments must map segment names to "
                              "{topic, proximal, distal}")
        out = []
        topics = set()
        for name, spec in segs.items():
            where = f"{source}: segments.{name}"
            if name not in SEGMENTS:
                raise ConfigError(f"{where}: unknown segment; known: {SEGMENTS}")
            if not isinstance(spec, Mapping) or set(spec) != {ref_key, "proximal", "distal"}:
                raise ConfigError(f"{where}: expected exactly the keys {ref_key}, proximal, distal "
                                  f"(type {kind})")
            topic = spec[ref_key]
            if not isinstance(topic, str) or not topic or (
                    ref_key == "topic" and not topic.startswith("/")):
                raise ConfigError(f"{where}.{ref_key} = {topic!r}, expected "
                                  + ("an absolute topic name" if ref_key == "topic"
                                     else "the rigid body's name"))
            if topic in topics:
                raise ConfigError(f"{where}.{ref_key} {topic} is used by two segments")
            topics.add(topic)
            pts = []
            for key in ("proximal", "distal"):
                p = spec[key]
                if not (isinstance(p, (list, tuple)) and len(p) == 3 and all(
                        isinstance(v, (int, float)) and not isinstance(v, bool)
                        and math.isfinite(v) for v in p)):
                    raise ConfigError(f"{where}.{key} = {p!r}, expected [x, y, z] in metres")
                pts.append(np.array(p, float))
            if np.linalg.norm(pts[1] - pts[0]) < 1e-3:
                raise ConfigError(f"{where}: proximal and distal coincide (segment length 0)")
            out.append(RigidSegment(name, topic if ref_key == "topic" else None, pts[0], pts[1],
                                    body=topic if ref_key == "body" else None))
        names = [s.name for s in out]
        if "pelvis" not in names or "trunk" not in names:
            raise ConfigError(f"{source}: segments must include at least pelvis and trunk")
        return cls(source=source, rate_hz=rate, body_mass=mass, floor_y=floor_y, forward=f_vec,
                   up=u_vec, frame_timeout_s=timeout, idle_end_s=idle, segments=tuple(out),
                   type=kind, topic=array_topic, frame_id=frame_id)


    @classmethod
    def _markers_from_dict(cls, doc, source, rate, mass, timeout, idle, frame_id):
        """type markers: a Markers topic, the marker map (segments, lab axes, floor) and its
        calibration; relative paths are relative to the config file's folder."""
        where = f"{source}: type markers"
        for key in ("segments", "lab", "floor_y"):
            if key in doc:
                raise ConfigError(f"{where}: {key} comes from the marker map; remove it")
        topic = doc.get("topic")
        if not isinstance(topic, str) or not topic.startswith("/"):
            raise ConfigError(f"{where}: topic = {topic!r}, expected the absolute name of the "
                              "Markers topic (e.g. /markers)")
        base = Path(source).parent if Path(source).suffix in (".yaml", ".yml") else Path(".")

        def path_of(key, required=False):
            v = doc.get(key)
            if v is None:
                if required:
                    raise ConfigError(f"{where}: {key} is required")
                return None
            if not isinstance(v, str) or not v:
                raise ConfigError(f"{where}: {key} = {v!r}, expected a file path")
            p = Path(v) if Path(v).is_absolute() else base / v
            if not p.exists():
                raise ConfigError(f"{where}: {key} {v!r}: no such file ({p})")
            return str(p)
        mmap = path_of("marker_map", True)
        cal, static = path_of("calibration"), path_of("static")
        if (cal is None) == (static is None):
            raise ConfigError(f"{where}: give exactly one of calibration (a YAML from "
                              "`loadcarriage calibrate`) or static (a static trial file)")
        from .marker_map import load_marker_map
        mm = load_marker_map(mmap)
        rms = doc.get("cast_rms_max_m", 0.01)
        if isinstance(rms, bool) or not isinstance(rms, (int, float)) or not rms > 0:
            raise ConfigError(f"{where}: cast_rms_max_m = {rms!r}, expected metres > 0")
        return cls(source=source, rate_hz=rate, body_mass=mass if mass is not None else
                   mm.body_mass, floor_y=0.0, forward=mm.axes()[0], up=mm.axes()[1],
                   frame_timeout_s=timeout, idle_end_s=idle, segments=(), type="markers",
                   topic=topic, frame_id=frame_id, marker_map=mmap, calibration=cal,
                   static=static, cast_rms_max=float(rms))


# ----------------------------------------------------------------------------- quaternions
def quat_rotate(q_xyzw: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vector(s) v (..., 3) by unit quaternion(s) q = (x, y, z, w) (normalised here)."""
    q = np.asarray(q_xyzw, float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    u, w = q[..., :3], q[..., 3:4]
    v = np.asarray(v, float)
    t = 2.0 * _cross(u, v)
    return v + w * t + _cross(u, t)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis of 3-vectors (broadcast): np.cross's products and differences
    written out, without its axis handling, which cost ~100 us a call on one frame's 13 bodies
    (the live source rotates every frame's bodies twice)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack(np.broadcast_arrays(a1 * b2 - a2 * b1, a2 * b0 - a0 * b2,
                                        a0 * b1 - a1 * b0), axis=-1)


def sagittal_quat(theta: np.ndarray, forward: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Quaternion(s) (x, y, z, w) turning the local x axis to cos(theta) forward + sin(theta) up.

    The rotation axis is up x forward (the sagittal plane's normal pointing to the subject's
    left when forward x up is to the right), by the angle theta.
    """
    axis = np.cross(forward, up)          # the sagittal +Z (to the subject's right) ...
    # ... rotation by theta about +Z maps forward -> cos forward + sin up
    th = np.asarray(theta, float)
    s = np.sin(th / 2.0)[..., None]
    q = np.concatenate([axis * s, np.cos(th / 2.0)[..., None]], axis=-1)
    # the body's local x must be the lab's forward first: compose with forward <- x if needed
    x = np.array([1.0, 0.0, 0.0])
    if not np.allclose(forward, x):
        q0 = _quat_between(x, forward)
        q = quat_multiply(q, q0)
    return q


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of (x, y, z, w) quaternions (rotation b first, then a)."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, float), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, float) * np.ones_like(np.asarray(a, float)),
                                 -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def _quat_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    c = float(a @ b)
    if c < -1 + 1e-12:                      # opposite: any perpendicular axis, 180 deg
        perp = np.cross(a, [0, 0, 1]) if abs(a[2]) < 0.9 else np.cross(a, [0, 1, 0])
        perp /= np.linalg.norm(perp)
        return np.array([*perp, 0.0])
    axis = np.cross(a, b)
    q = np.array([*axis, 1.0 + c])
    return q / np.linalg.norm(q)


# ----------------------------------------------------------------------------- endpoints
def endpoint_geometry(cfg: LiveConfig) -> tuple:
    """(local proximal (S, 3), local distal (S, 3), forward (3,), up (3,)) of a config, as the
    contiguous float arrays :func:`endpoints_from_poses` takes (a live source builds them once)."""
    return (np.ascontiguousarray(np.stack([s.proximal for s in cfg.segments]), float),
            np.ascontiguousarray(np.stack([s.distal for s in cfg.segments]), float),
            np.ascontiguousarray(cfg.forward, float), np.ascontiguousarray(cfg.up, float))


@kernel
def _rotate_project(pos, quat, loc_p, loc_d, fwd, up, prox, dist):
    """Per body i: the unit quaternion q = quat[i] / |quat[i]| (x, y, z, w; a zero one gives
    NaN) rotates the local endpoints v (loc_p[i], loc_d[i]) as v + 2 w (u x v) + u x (2 u x v)
    (u the vector part: the expansion of q v q*), adds pos[i], and projects the lab point on
    forward and up into prox[i], dist[i] (2,). What :func:`quat_rotate` and the projection do
    for one frame's bodies, without the temporary arrays."""
    for i in range(pos.shape[0]):
        qx, qy, qz, qw = quat[i, 0], quat[i, 1], quat[i, 2], quat[i, 3]
        n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        if n == 0.0:
            n = math.nan
        ux, uy, uz, w = qx / n, qy / n, qz / n, qw / n
        for e in range(2):
            loc = loc_p if e == 0 else loc_d
            out = prox if e == 0 else dist
            vx, vy, vz = loc[i, 0], loc[i, 1], loc[i, 2]
            tx = 2.0 * (uy * vz - uz * vy)
            ty = 2.0 * (uz * vx - ux * vz)
            tz = 2.0 * (ux * vy - uy * vx)
            px = pos[i, 0] + (vx + w * tx + (uy * tz - uz * ty))
            py = pos[i, 1] + (vy + w * ty + (uz * tx - ux * tz))
            pz = pos[i, 2] + (vz + w * tz + (ux * ty - uy * tx))
            out[i, 0] = px * fwd[0] + py * fwd[1] + pz * fwd[2]
            out[i, 1] = px * up[0] + py * up[1] + pz * up[2]


def endpoints_from_poses(cfg: LiveConfig, positions: np.ndarray, quats: np.ndarray,
                         geometry: tuple | None = None):
    """Sagittal (proximal (S, 2), distal (S, 2)) of one frame from the S bodies' poses.

    positions (S, 3), quats (S, 4) as (x, y, z, w), in the order of ``cfg.segments``; a body with
    non-finite pose (or a zero quaternion) gives NaN endpoints. The rotation and projection are
    the compiled :func:`_rotate_project` (equal to :func:`quat_rotate` and ``@ [forward, up]``
    to rounding: test_live); ``geometry``: :func:`endpoint_geometry` of ``cfg``, built here when
    not given.
    """
    loc_p, loc_d, fwd, up = endpoint_geometry(cfg) if geometry is None else geometry
    pos = np.ascontiguousarray(positions, float)
    q = np.ascontiguousarray(quats, float)
    if pos.shape != loc_p.shape or q.shape != (loc_p.shape[0], 4):
        raise DataError(f"endpoints_from_poses: positions {pos.shape}, quats {q.shape}, "
                         f"expected ({loc_p.shape[0]}, 3) and ({loc_p.shape[0]}, 4)")
    prox = np.empty((loc_p.shape[0], 2))
    dist = np.empty((loc_p.shape[0], 2))
    _rotate_project(pos, q, loc_p, loc_d, fwd, up, prox, dist)
    return prox, dist


def warm_kernels() -> None:
    """Compile (or load from numba's cache) :func:`_rotate_project` for the live source's
    argument types, so its first frame does not wait for numba."""
    z3, z2 = np.zeros((1, 3)), np.zeros((1, 2))
    _rotate_project(z3, np.array([[0.0, 0.0, 0.0, 1.0]]), z3, z3, np.zeros(3), np.zeros(3),
                    z2, z2.copy())


def segment_lengths(frames: SegmentFrames) -> np.ndarray:
    """(S,) median endpoint distance of each segment over a trial."""
    return np.nanmedian(np.linalg.norm(frames.distal - frames.proximal, axis=-1), axis=0)


def rigid_frames(frames: SegmentFrames, lengths: np.ndarray | None = None) -> SegmentFrames:
    """The frames as rigid segments: distal = proximal + L (cos theta, sin theta), L constant.

    What the mocap simulator's poses carry (module docstring), so that a live run through the
    simulator can be compared with the batch pipeline on exactly these frames.
    """
    L = segment_lengths(frames) if lengths is None else np.asarray(lengths, float)
    d = frames.distal - frames.proximal
    th = np.arctan2(d[..., 1], d[..., 0])
    dist = frames.proximal + L[None, :, None] * np.stack([np.cos(th), np.sin(th)], axis=-1)
    return SegmentFrames(t=frames.t, names=frames.names, proximal=frames.proximal.copy(),
                         distal=dist, floor_y=frames.floor_y)


def poses_from_frames(frames: SegmentFrames, k: int, cfg: LiveConfig):
    """Lab positions (S, 3) and quaternions (S, 4) of frame k as the simulator publishes them
    (segments in ``cfg.segments`` order; origin at the proximal endpoint)."""
    idx = [frames.index(s.name) for s in cfg.segments]
    prox = frames.proximal[k, idx]
    d = frames.distal[k, idx] - prox
    th = np.arctan2(d[:, 1], d[:, 0])
    pos = prox[:, 0:1] * cfg.forward + (prox[:, 1:2] + 0.0) * cfg.up
    q = sagittal_quat(th, cfg.forward, cfg.up)
    return pos, q


def config_for_bag(frames: SegmentFrames, *, rate_hz: float, body_mass: float | None,
                   topic_prefix: str = "/vrpn_mocap", idle_end_s: float | None = None,
                   kind: str = "pose_stamped", array_topic: str = "/rigid_bodies") -> dict:
    """A live config (as a dict) for simulating ``frames`` as rigid bodies (z-up lab, x forward).

    pose_stamped: topics as vrpn_mocap names them (``/vrpn_mocap/<tracker>/pose``, the client
    node's namespace, then the tracker's node name, then ``pose``: alvinsunyixiao/vrpn_mocap
    ``src/tracker.cpp``); mocap4r2: one RigidBodies topic, bodies by segment name."""
    L = segment_lengths(frames)
    doc = {"type": kind}
    if kind == "mocap4r2":
        doc["topic"] = array_topic
    key = "topic" if kind == "pose_stamped" else "body"
    doc.update({
        "frame_id": "map" if kind == "mocap4r2" else "world",
        "rate_hz": float(rate_hz), "body_mass": body_mass, "floor_y": float(frames.floor_y),
        "lab": {"forward": "+x", "up": "+z"}, "frame_timeout_s": 0.1, "idle_end_s": idle_end_s,
        "segments": {n: {key: f"{topic_prefix}/{n}/pose" if key == "topic" else n,
                         "proximal": [0.0, 0.0, 0.0], "distal": [float(L[i]), 0.0, 0.0]}
                     for i, n in enumerate(frames.names)},
    })
    return doc
