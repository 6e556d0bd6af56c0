"""TF and standard views: the walker where RViz and Foxglove look (REP-103 / REP-105).

in:  kinematics (filtered SegmentKinematics), ground/right, ground/left (GroundReaction),
     pack/state (PackState), pack/straps (StrapForces) when a pack is carried
out: /tf_static  tf2_msgs/TFMessage  world -> lab (identity; REP-105 style fixed parent)
     /tf         tf2_msgs/TFMessage  per frame: lab -> <p>/<segment> for every segment,
                 lab -> <p>/trunk_com, lab -> <p>/pack, lab -> <p>/cop_right, <p>/cop_left
     markers     visualization_msgs/MarkerArray  stick figure (LINE_LIST), pack (CUBE), ground
                 reactions (ARROW from the CoP), strap forces (ARROW from the support points)
     ground/right/wrench, ground/left/wrench  geometry_msgs/WrenchStamped in <p>/cop_<foot>

Frames (REP-103: x forward, y left, z up, SI): ``lab`` is the z-up lab frame of
ros/convert.py (x = sagittal X, y = -Z, z = sagittal Y); ``<p>`` is the graph's namespace
without its leading slash (``loadcarriage``, ``subject1``), so two subjects in one lab share
``world`` and ``lab`` and keep their own frames (the tf2 multi-robot convention of frame
prefixes; tf2 frame ids carry no leading slash). A segment frame has its origin at the
segment's proximal end and its x axis along the segment towards the distal end (a rotation
about lab y, since the model is sagittal), so the distal end is at (L, 0, 0) in it. ``trunk_com``
and the CoP frames are lab-aligned (translation only): the pack wrench (pack/wrench, REP-103
axes) acts at the trunk COM and says so with frame ``<p>/trunk_com``; each foot's ground
reaction acts at its centre of pressure. All stamps are the mocap frame's time.

/tf and /tf_static are global topics shared by every graph in a domain (as ROS expects), so they
are recorded like /diagnostics, not counted as this graph's messages.
"""

from __future__ import annotations

import math
from collections import OrderedDict

from ..core.pack import PackModel
from . import convert
from .common import (T_GROUND_LEFT, T_GROUND_RIGHT, T_KINEMATICS, T_PACK_STATE, T_PACK_STRAPS,
                     GraphNode)
from ..io.topics import T_MARKERS, T_TF, T_TF_STATIC, T_WRENCH_LEFT, T_WRENCH_RIGHT  # noqa: F401

WORLD_FRAME = "world"

FORCE_SCALE = 1.0 / 1000.0   #: arrow length per newton in the MarkerArray, m/N (1 m per kN)


def frame_prefix(namespace: str) -> str:
    """tf2 frame prefix of a graph namespace (no leading slash; "/" -> "loadcarriage")."""
    p = namespace.strip("/")
    return p if p else "loadcarriage"


def about_y(angle: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation by ``angle`` about lab +y."""
    return 0.0, math.sin(angle / 2.0), 0.0, math.cos(angle / 2.0)


def sagittal_angle_to_lab_rotation(theta: float) -> tuple[float, float, float, float]:
    """The rotation whose x axis is the sagittal direction theta (from +X towards +Y up): in the
    lab that direction is (cos theta, 0, sin theta), a rotation by -theta about lab +y."""
    return about_y(-theta)


def _finite(*v) -> bool:
    return all(math.isfinite(float(x)) for x in v)


def _floats(a) -> list:
    """A float64[] field (numpy array of a view, or array.array of a message) as floats."""
    return a.tolist()


#: visualization_msgs/Marker type and action codes used here
_ARROW, _CUBE, _LINE_LIST, _DELETE = 0, 1, 5, 2


class TfNode(GraphNode):
    """Publishes /tf, the MarkerArray and the per-foot ground wrenches of every frame once its
    kinematics, both ground reactions and (with a pack) its pack state and strap forces have
    arrived (joined by exact stamp, bounded cache like the inverse-dynamics node)."""

    def __init__(self, pack: PackModel | None, *, name: str = "viz", cache_frames: int = 240,
                 **kw):
        super().__init__(name, role="viz", **kw)
        from geometry_msgs.msg import WrenchStamped
        from loadcarriage_ros.msg import (GroundReaction, PackState, SegmentKinematics,
                                          StrapForces)
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from tf2_msgs.msg import TFMessage
        from visualization_msgs.msg import MarkerArray
        self.prefix = self.param("frame_prefix", frame_prefix(self.get_namespace()),
                                 "prefix of this subject's tf frames (default: the namespace)")
        self.lab_frame = self.param("lab_frame", convert.LAB_FRAME, "the z-up lab frame")
        self.world_frame = self.param("world_frame", WORLD_FRAME, "fixed parent of the lab")
        self.force_scale = self.param("force_scale", FORCE_SCALE, "arrow length per newton "
                                      "in the MarkerArray, m/N", lo=1e-6, hi=1.0,
                                      read_only=False, on_change=self._set_scale)
        self.cache_frames = int(cache_frames)
        self.with_pack = pack is not None
        self.straps = pack.straps if pack is not None else None
        self.pack_size = (0.35, 0.30, 0.20)    # along the trunk, across, depth (m): drawing only
        # tf2's own QoS for /tf (reliable, volatile) and /tf_static (transient local, depth 1)
        self.pub_tf = self.create_publisher(TFMessage, T_TF, 100)
        static_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pub_static = self.create_publisher(TFMessage, T_TF_STATIC, static_qos)
        self._outputs[T_TF] = self.pub_tf
        self._outputs[T_TF_STATIC] = self.pub_static
        self.pub_markers = self.output(T_MARKERS, MarkerArray)
        self.pub_wrench = {"right": self.output(T_WRENCH_RIGHT, WrenchStamped),
                           "left": self.output(T_WRENCH_LEFT, WrenchStamped)}
        self._parts: OrderedDict[int, dict] = OrderedDict()
        self._static_sent = False
        self.tf_messages = 0
        self.notes["join_evicted"] = 0
        self.input(T_KINEMATICS, SegmentKinematics, lambda m: self._part(m, "kin"), "kinematics")
        self.input(T_GROUND_RIGHT, GroundReaction, lambda m: self._part(m, "right"),
                   "inverse_dynamics")
        self.input(T_GROUND_LEFT, GroundReaction, lambda m: self._part(m, "left"),
                   "inverse_dynamics")
        if self.with_pack:
            self.input(T_PACK_STATE, PackState, lambda m: self._part(m, "state"), "pack")
            self.input(T_PACK_STRAPS, StrapForces, lambda m: self._part(m, "straps"), "pack")

    def _set_scale(self, _name, value) -> None:
        self.force_scale = float(value)

    def _on_control(self, msg) -> None:
        super()._on_control(msg)
        import json
        try:
            doc = json.loads(msg.data)
        except ValueError:
            return
        if doc.get("event") == "parameters" and doc.get("node") == "pack" and self.straps:
            from dataclasses import replace
            ch = doc.get("changes", {})
            kw = {k.split(".", 1)[1]: float(v) for k, v in ch.items() if k.startswith("straps.")}
            if kw:
                self.straps = replace(self.straps, **kw)   # draw the supports where they now are

    # -- join --------------------------------------------------------------------------------
    def _needed(self) -> tuple[str, ...]:
        return ("kin", "right", "left") + (("state", "straps") if self.with_pack else ())

    def _part(self, msg, kind: str) -> None:
        key = convert.time_key(msg.header.stamp)
        parts = self._parts.setdefault(key, {})
        parts[kind] = msg
        kin = parts.get("kin")
        need = self._needed() if (kin is None or kin.valid) else ("kin", "right", "left")
        if all(k in parts for k in need):
            del self._parts[key]
            self._publish(parts)
        while len(self._parts) > self.cache_frames:
            self._parts.popitem(last=False)
            self.notes["join_evicted"] += 1

    def finish(self) -> None:
        if self._parts:
            self.notes["join_evicted"] += len(self._parts)
            self._parts.clear()
        self.notes["tf_messages"] = self.tf_messages

    # -- output ------------------------------------------------------------------------------
    # Everything this node publishes per frame is written as CDR bytes from plain numbers:
    # /tf (convert.tf_message_cdr), the foot wrenches (convert.wrench_stamped_cdr) and the
    # MarkerArray (convert.marker_row / marker_rows_cdr: the bytes of the visualization_msgs
    # Markers the node used to fill, every other field at its default; test_convert_cdr checks
    # the writers against rclpy, test_tf_views the published views). The inputs are read as
    # Python floats once (``tolist``) instead of numpy scalars element by element.
    def _transform(self, stamp, child: str, x: float, y: float, z: float, q=(0.0, 0.0, 0.0, 1.0),
                   parent: str | None = None):
        from geometry_msgs.msg import TransformStamped
        t = TransformStamped()
        t.header.frame_id = parent or self.lab_frame
        t.child_frame_id = child
        t.header.stamp = stamp
        tr, r = t.transform.translation, t.transform.rotation
        tr.x, tr.y, tr.z = float(x), float(y), float(z)
        r.x, r.y, r.z, r.w = float(q[0]), float(q[1]), float(q[2]), float(q[3])
        return t

    def _send_static(self, stamp) -> None:
        from builtin_interfaces.msg import Time
        from tf2_msgs.msg import TFMessage
        msg = TFMessage()
        msg.transforms = [self._transform(Time(sec=stamp.sec, nanosec=stamp.nanosec),
                                          self.lab_frame, 0.0, 0.0, 0.0, parent=self.world_frame)]
        self.pub_static.publish(msg)
        self._static_sent = True

    def _names(self, p: str, names) -> tuple:
        """(segment names, their tf child frames, the trunk's index or None) of a stream,
        cached (a stream has one list of names)."""
        key = tuple(names)
        hit = self.__dict__.get("_names_hit")
        if hit is None or hit[0] != key:
            hit = self._names_hit = (key, tuple(f"{p}/{n}" for n in key),
                                     key.index("trunk") if "trunk" in key else None)
        return hit

    def _publish(self, parts: dict) -> None:
        kin = parts["kin"]
        stamp = kin.header.stamp
        sec, nsec = stamp.sec, stamp.nanosec
        if not self._static_sent:
            self._send_static(stamp)
        p = self.prefix
        lab = self.lab_frame
        isfinite, atan2, sin, cos = math.isfinite, math.atan2, math.sin, math.cos
        tfs = []           # (parent, child, x, y, z, qx, qy, qz, qw): /tf as CDR bytes
        pts = []           # the stick figure's LINE_LIST: (x, 0, z) pairs of segment ends
        _key, children, trunk = self._names(p, kin.names)
        prox_x, prox_y = _floats(kin.proximal_x), _floats(kin.proximal_y)
        dist_x, dist_y = _floats(kin.distal_x), _floats(kin.distal_y)
        for i, child in enumerate(children):
            px, py, dx, dy = prox_x[i], prox_y[i], dist_x[i], dist_y[i]
            if not (isfinite(px) and isfinite(py) and isfinite(dx) and isfinite(dy)):
                continue
            half = -atan2(dy - py, dx - px) / 2.0     # sagittal_angle_to_lab_rotation
            tfs.append((lab, child, px, 0.0, py, 0.0, sin(half), 0.0, cos(half)))
            pts += ((px, 0.0, py), (dx, 0.0, dy))
        ns = self.__dict__.get("_ns")
        if ns is None:
            ns = self._ns = {k: f"{p}/{k}" for k in ("stick_figure", "pack", "ground_reaction",
                                                      "strap_force")}
        markers = [convert.marker_row(lab, ns["stick_figure"], sec, nsec, 0, _LINE_LIST, 0,
                                      (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), (0.02, 0.0, 0.0),
                                      (0.9, 0.9, 0.9, 1.0), pts)]
        if trunk is not None:
            cx, cy = float(kin.com_x[trunk]), float(kin.com_y[trunk])
            if isfinite(cx) and isfinite(cy):
                tfs.append((lab, f"{p}/trunk_com", cx, 0.0, cy, 0.0, 0.0, 0.0, 1.0))
        if self.with_pack and "state" in parts and trunk is not None:
            st, sf = parts["state"], parts["straps"]
            theta = atan2(dist_y[trunk] - prox_y[trunk], dist_x[trunk] - prox_x[trunk])
            qx, qy, qz, qw = sagittal_angle_to_lab_rotation(theta)
            pcx, pcy = float(st.pack_com_x), float(st.pack_com_y)
            if _finite(pcx, pcy, theta):
                tfs.append((lab, f"{p}/pack", pcx, 0.0, pcy, qx, qy, qz, qw))
                markers.append(convert.marker_row(
                    lab, ns["pack"], sec, nsec, 0, _CUBE, 0, (pcx, 0.0, pcy), (qx, qy, qz, qw),
                    self.pack_size, (0.8, 0.4, 0.1, 0.8)))
            markers += self._strap_markers(ns["strap_force"], sec, nsec, cx, cy, theta, sf)
        for k, foot in enumerate(("right", "left")):
            g = parts[foot]
            gx, gy, fx, fy = float(g.cop_x), float(g.cop_y), float(g.force_x), float(g.force_y)
            ok = _finite(gx, gy, fx, fy) and g.in_contact
            if isfinite(gx) and isfinite(gy):
                tfs.append((lab, f"{p}/cop_{foot}", gx, 0.0, gy, 0.0, 0.0, 0.0, 1.0))
            markers.append(self._arrow(ns["ground_reaction"], sec, nsec, k, (gx, gy), (fx, fy),
                                       ok, (0.1, 0.8, 0.2)))
            self.send(self.pub_wrench[foot], self._foot_wrench(g, foot))
        self.pub_tf.publish(convert.tf_message_cdr(sec, nsec, tfs))
        self.tf_messages += 1
        self.send(self.pub_markers, convert.marker_rows_cdr(markers))

    def _foot_wrench(self, g, foot: str):
        """The foot's ground reaction in the frame where it acts (<p>/cop_<foot>, lab axes):
        force (Fx, 0, Fy) REP-103; no torque about the CoP in the sagittal model (the moment
        about the ankle is GroundReaction.moment_ankle)."""
        fx, fy = (g.force_x, g.force_y) if g.in_contact else (0.0, 0.0)
        return convert.wrench_stamped_cdr(g.header.stamp.sec, g.header.stamp.nanosec,
                                          f"{self.prefix}/cop_{foot}",
                                          convert.sagittal_to_lab_vector(fx, fy), (0.0, 0.0, 0.0))

    # -- markers -----------------------------------------------------------------------------
    def _arrow(self, ns: str, sec: int, nsec: int, mid: int, at, force, ok: bool, color):
        """An ARROW Marker from ``at`` along ``force`` (sagittal, N) scaled by ``force_scale``,
        shaft and head diameter 0.02 / 0.04 m, head 0.06 m; a DELETE (no points, scale 0)
        when there is nothing to draw (foot in the air, or non-finite values)."""
        rgba = (*color, 1.0)
        if not ok:
            return convert.marker_row(self.lab_frame, ns, sec, nsec, mid, _ARROW, _DELETE,
                                      (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0),
                                      rgba)
        s = self.force_scale
        x, y = float(at[0]), float(at[1])
        tip = (float(x + s * force[0]), 0.0, float(y + s * force[1]))
        return convert.marker_row(self.lab_frame, ns, sec, nsec, mid, _ARROW, 0,
                                  (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), (0.02, 0.04, 0.06),
                                  rgba, ((x, 0.0, y), tip))

    def _strap_markers(self, ns: str, sec: int, nsec: int, cx: float, cy: float, theta: float,
                       sf):
        """Shoulder-strap and hip-belt forces on the trunk (core.pack.strap_forces): arrows at
        the supports, trunk COM + s y_p, of N x_p + T y_p (y_p along the trunk, x_p = (sin th,
        -cos th))."""
        c, s = math.cos(theta), math.sin(theta)
        out = []
        for k, (pos, n, t) in enumerate(((self.straps.shoulder_y, sf.shoulder_normal,
                                          sf.shoulder_tangential),
                                         (self.straps.hip_y, sf.hip_normal, sf.hip_tangential))):
            at = (cx + pos * c, cy + pos * s)
            f = (n * s + t * c, -n * c + t * s)
            out.append(self._arrow(ns, sec, nsec, k, at, f, _finite(*at, *f), (0.2, 0.5, 1.0)))
        return out

    def status_values(self):
        return {"tf messages": self.tf_messages, "join cache": len(self._parts),
                "join evicted": self.notes["join_evicted"], "frame prefix": self.prefix}
