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
    # /tf and the foot wrenches are written as CDR bytes (convert.tf_message_cdr,
    # wrench_stamped_cdr; test_convert_cdr checks them against rclpy). The markers are built
    # from objects kept between frames (one Marker per (ns, id) and action, the points of the
    # stick figure) and written as bytes from their fields (convert.marker_array_cdr):
    # rclpy serialises a message when it is published, so re-filling the same objects gives the
    # same bytes as building new ones, without constructing ~60 message objects a frame (the
    # constructors were most of this node's time, docs/benchmarks.md).
    def _transform(self, stamp, child: str, x: float, y: float, z: float, q=(0.0, 0.0, 0.0, 1.0),
                   parent: str | None = None):
        cache = self.__dict__.setdefault("_tf_cache", {})
        t = cache.get((child, parent))
        if t is None:
            from geometry_msgs.msg import TransformStamped
            t = cache[(child, parent)] = TransformStamped()
            t.header.frame_id = parent or self.lab_frame
            t.child_frame_id = child
        t.header.stamp = stamp
        tr, r = t.transform.translation, t.transform.rotation
        tr.x, tr.y, tr.z = float(x), float(y), float(z)
        r.x, r.y, r.z, r.w = float(q[0]), float(q[1]), float(q[2]), float(q[3])
        return t

    def _send_static(self, stamp) -> None:
        from tf2_msgs.msg import TFMessage
        msg = TFMessage()
        msg.transforms = [self._transform(stamp, self.lab_frame, 0.0, 0.0, 0.0,
                                          parent=self.world_frame)]
        self.pub_static.publish(msg)
        self._static_sent = True

    def _publish(self, parts: dict) -> None:
        kin = parts["kin"]
        stamp = kin.header.stamp
        if not self._static_sent:
            self._send_static(stamp)
        p = self.prefix
        tfs = []           # (parent, child, x, y, z, qx, qy, qz, qw): /tf as CDR bytes
        lab = self.lab_frame

        def tf(child, x, y, z, q=(0.0, 0.0, 0.0, 1.0)):
            tfs.append((lab, child, float(x), float(y), float(z), float(q[0]), float(q[1]),
                        float(q[2]), float(q[3])))
        lines = []
        names = list(kin.names)
        prox_x, prox_y, dist_x, dist_y = kin.proximal_x, kin.proximal_y, kin.distal_x, kin.distal_y
        seg_frames = self.__dict__.setdefault("_seg_frames", {})
        for i, name in enumerate(names):
            px, py = prox_x[i], prox_y[i]
            dx, dy = dist_x[i], dist_y[i]
            if not _finite(px, py, dx, dy):
                continue
            theta = math.atan2(dy - py, dx - px)
            child = seg_frames.get(name)
            if child is None:
                child = seg_frames[name] = f"{p}/{name}"
            tf(child, px, 0.0, py, sagittal_angle_to_lab_rotation(theta))
            lines += [(px, py), (dx, dy)]
        markers = [self._stick(stamp, lines)]
        trunk = names.index("trunk") if "trunk" in names else None
        if trunk is not None and _finite(kin.com_x[trunk], kin.com_y[trunk]):
            tf(f"{p}/trunk_com", kin.com_x[trunk], 0.0, kin.com_y[trunk])
        if self.with_pack and "state" in parts and trunk is not None:
            st, sf = parts["state"], parts["straps"]
            theta = math.atan2(dist_y[trunk] - prox_y[trunk], dist_x[trunk] - prox_x[trunk])
            if _finite(st.pack_com_x, st.pack_com_y, theta):
                q = sagittal_angle_to_lab_rotation(theta)
                tf(f"{p}/pack", st.pack_com_x, 0.0, st.pack_com_y, q)
                markers.append(self._pack_marker(stamp, st.pack_com_x, st.pack_com_y, q))
            markers += self._strap_markers(stamp, kin, trunk, theta, sf)
        for k, foot in enumerate(("right", "left")):
            g = parts[foot]
            ok = _finite(g.cop_x, g.cop_y, g.force_x, g.force_y) and g.in_contact
            if _finite(g.cop_x, g.cop_y):
                tf(f"{p}/cop_{foot}", g.cop_x, 0.0, g.cop_y)
            markers.append(self._arrow(stamp, "ground_reaction", k, (g.cop_x, g.cop_y),
                                       (g.force_x, g.force_y), ok, (0.1, 0.8, 0.2)))
            self.send(self.pub_wrench[foot], self._foot_wrench(g, foot))
        self.pub_tf.publish(convert.tf_message_cdr(stamp.sec, stamp.nanosec, tfs))
        self.tf_messages += 1
        data = convert.marker_array_cdr(markers)      # None: a field the writer leaves out
        if data is None:
            data = self._marker_array()
            data.markers = markers
        self.send(self.pub_markers, data)

    def _marker_array(self):
        """The MarkerArray re-filled every frame."""
        msg = self.__dict__.get("_marker_array_msg")
        if msg is None:
            from visualization_msgs.msg import MarkerArray
            msg = self._marker_array_msg = MarkerArray()
        return msg

    def _foot_wrench(self, g, foot: str):
        """The foot's ground reaction in the frame where it acts (<p>/cop_<foot>, lab axes):
        force (Fx, 0, Fy) REP-103; no torque about the CoP in the sagittal model (the moment
        about the ankle is GroundReaction.moment_ankle)."""
        fx, fy = (g.force_x, g.force_y) if g.in_contact else (0.0, 0.0)
        return convert.wrench_stamped_cdr(g.header.stamp.sec, g.header.stamp.nanosec,
                                          f"{self.prefix}/cop_{foot}",
                                          convert.sagittal_to_lab_vector(fx, fy), (0.0, 0.0, 0.0))

    # -- markers -----------------------------------------------------------------------------
    def _marker(self, stamp, ns: str, mid: int, mtype: int, color, action: int = 0):
        """The kept Marker of (ns, id, action) with this frame's stamp (``action`` 0 = ADD,
        2 = DELETE: kept apart, so a DELETE never carries an ADD's points or scale)."""
        cache = self.__dict__.setdefault("_marker_cache", {})
        m = cache.get((ns, mid, mtype, action))
        if m is None:
            from visualization_msgs.msg import Marker
            m = cache[(ns, mid, mtype, action)] = Marker()
            m.header.frame_id = self.lab_frame
            m.ns = f"{self.prefix}/{ns}"
            m.id = int(mid)
            m.type = mtype
            m.action = int(action)
            m.pose.orientation.w = 1.0
            m.color.r, m.color.g, m.color.b = color
            m.color.a = 1.0
        m.header.stamp = stamp
        return m

    def _points(self, key, xy):
        """Kept Point objects for ``key``, set to the sagittal points ``xy`` (lab x = X, z = Y)."""
        cache = self.__dict__.setdefault("_point_cache", {})
        pool = cache.get(key)
        if pool is None or len(pool) < len(xy):
            from geometry_msgs.msg import Point
            pool = cache[key] = [Point() for _ in range(max(len(xy), 2 * len(pool or ())))]
        out = pool[:len(xy)]
        for pt, (x, y) in zip(out, xy):
            pt.x, pt.z = float(x), float(y)
        return out

    def _stick(self, stamp, lines):
        from visualization_msgs.msg import Marker
        m = self._marker(stamp, "stick_figure", 0, Marker.LINE_LIST, (0.9, 0.9, 0.9))
        m.scale.x = 0.02
        m.points = self._points("stick_figure", lines)
        return m

    def _pack_marker(self, stamp, x: float, y: float, q):
        from visualization_msgs.msg import Marker
        m = self._marker(stamp, "pack", 0, Marker.CUBE, (0.8, 0.4, 0.1))
        pos = m.pose.position
        pos.x, pos.y, pos.z = float(x), 0.0, float(y)
        (m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
         m.pose.orientation.w) = q
        m.scale.x, m.scale.y, m.scale.z = self.pack_size
        m.color.a = 0.8
        return m

    def _arrow(self, stamp, ns: str, mid: int, at, force, ok: bool, color):
        """An ARROW from ``at`` along ``force`` (sagittal, N) scaled by ``force_scale``; DELETE
        when there is nothing to draw (foot in the air, or non-finite values)."""
        from visualization_msgs.msg import Marker
        if not ok:
            return self._marker(stamp, ns, mid, Marker.ARROW, color, Marker.DELETE)
        m = self._marker(stamp, ns, mid, Marker.ARROW, color)
        s = self.force_scale
        m.points = self._points((ns, mid), (at, (at[0] + s * force[0], at[1] + s * force[1])))
        m.scale.x, m.scale.y, m.scale.z = 0.02, 0.04, 0.06   # shaft and head diameter, head
        return m

    def _strap_markers(self, stamp, kin, trunk: int, theta: float, sf):
        """Shoulder-strap and hip-belt forces on the trunk (core.pack.strap_forces): arrows at
        the supports, trunk COM + s y_p, of N x_p + T y_p (y_p along the trunk, x_p = (sin th,
        -cos th))."""
        c, s = math.cos(theta), math.sin(theta)
        cx, cy = kin.com_x[trunk], kin.com_y[trunk]
        out = []
        for k, (pos, n, t) in enumerate(((self.straps.shoulder_y, sf.shoulder_normal,
                                          sf.shoulder_tangential),
                                         (self.straps.hip_y, sf.hip_normal, sf.hip_tangential))):
            at = (cx + pos * c, cy + pos * s)
            f = (n * s + t * c, -n * c + t * s)
            out.append(self._arrow(stamp, "strap_force", k, at, f,
                                   _finite(*at, *f), (0.2, 0.5, 1.0)))
        return out

    def status_values(self):
        return {"tf messages": self.tf_messages, "join cache": len(self._parts),
                "join evicted": self.notes["join_evicted"], "frame prefix": self.prefix}
