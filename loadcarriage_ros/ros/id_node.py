"""Inverse-dynamics node: joins the filtered kinematics, the contact state and the pack wrench
of each frame by exact time stamp and runs core.inverse_dynamics (eqs 1, 3, transfer rules).

in:  /loadcarriage/kinematics    SegmentKinematics (filtered)
     /loadcarriage/gait_phase    GaitPhase
     /loadcarriage/pack/wrench   WrenchStamped (only when a pack is carried)
out: /loadcarriage/ground/right, /loadcarriage/ground/left   GroundReaction
     /loadcarriage/joint_loads   JointLoads

Joins: bounded caches keyed by the stamp in integer nanoseconds; a frame whose parts do not all
arrive within ``cache_frames`` newer frames is evicted and counted as dropped ("join_evicted").
A frame whose kinematics is invalid is still published (NaN loads, counted as rejected), so
every frame of the stream has an answer.
"""

from __future__ import annotations

from ..core.errors import LoadCarriageError
from ..core.inverse_dynamics import IDOptions
from ..core.pipeline import DynamicsParams, FrameDynamics, JoinParams, PipelineConfig
from . import convert
from .common import (T_GAIT_PHASE, T_GROUND_LEFT, T_GROUND_RIGHT, T_JOINT_LOADS, T_KINEMATICS,
                     T_PACK_WRENCH, GraphNode, declare_pipeline_params)


class InverseDynamicsNode(GraphNode):
    def __init__(self, cfg: PipelineConfig, *, with_pack: bool, kinematics_node: str = "kinematics",
                 pack_node: str = "pack", cache_frames: int = 240, name: str = "inverse_dynamics",
                 **kw):
        super().__init__(name, role="inverse_dynamics", **kw)
        from geometry_msgs.msg import WrenchStamped
        from loadcarriage_ros.msg import GaitPhase, GroundReaction, JointLoads, SegmentKinematics
        cfg = declare_pipeline_params(self, cfg)   # inverse_dynamics.*
        self.cache_frames = self.param("cache_frames", int(cache_frames), "frames a partial "
                                       "join waits for its other parts before eviction",
                                       lo=1, hi=100000)
        self.cfg = cfg
        self.with_pack = bool(with_pack)
        # the core stage: parts joined by stamp -> inverse dynamics (as StreamingPipeline)
        self.stage = FrameDynamics(DynamicsParams(
            cfg.body, JoinParams(self.with_pack, self.cache_frames), IDOptions(**cfg.id_params)))
        self.pub_right = self.output(T_GROUND_RIGHT, GroundReaction)
        self.pub_left = self.output(T_GROUND_LEFT, GroundReaction)
        self.pub_joints = self.output(T_JOINT_LOADS, JointLoads)
        self.input(T_KINEMATICS, SegmentKinematics, lambda m: self._part(m, "kin"),
                   kinematics_node)
        self.input(T_GAIT_PHASE, GaitPhase, lambda m: self._part(m, "phase"), kinematics_node)
        if self.with_pack:
            self.input(T_PACK_WRENCH, WrenchStamped, lambda m: self._part(m, "pack"), pack_node)
        self.notes["join_evicted"] = 0

    _FROM_MSG = {"kin": convert.states_from_msg, "phase": convert.contact_from_msg,
                 "pack": convert.wrench_from_msg}

    def _part(self, msg, kind: str) -> None:
        key = convert.time_key(msg.header.stamp)
        kin = kind == "kin"
        try:     # FrameDynamics.put: step(FramePart(...)) without building the FramePart
            done = self.stage.put(key, kind, self._FROM_MSG[kind](msg),
                                  bool(msg.valid) if kin else True,
                                  int(msg.frame) if kin else None)
        except LoadCarriageError as exc:
            self.reject(f"{kind} at stamp {key} ns", exc)
            done = []
        self.notes["join_evicted"] = self.stage.join.evicted
        for out in done:
            self._publish(out)

    def _publish(self, out) -> None:
        res, states, contact, frame = out.id, out.parts["kin"], out.parts["phase"], \
            out.parts.get("frame", 0)
        if res.rejected[0]:
            self.rejected += 1
        for reason, n in res.counts.items():
            if reason not in ("frames", "rejected") and n:
                self.notes[f"frames_{reason}"] = self.notes.get(f"frames_{reason}", 0) + int(n)
        right, left, joints = convert.id_to_cdr(res, float(states.t[0]), frame, contact)
        self.send(self.pub_right, right)
        self.send(self.pub_left, left)
        self.send(self.pub_joints, joints)

    def finish(self) -> None:
        self.stage.flush()                     # partial frames left: counted as evicted
        self.notes["join_evicted"] = self.stage.join.evicted

    def status_values(self):
        waiting = {}
        for parts in self.stage.join.held.values():
            for kind in ("kin", "phase", "pack"):
                if kind == "pack" and not self.with_pack:
                    continue
                if kind not in parts:
                    waiting[kind] = waiting.get(kind, 0) + 1
        names = {"kin": "kinematics", "phase": "gait_phase", "pack": "pack/wrench"}
        out = {"join cache": len(self.stage.join.held), "join evicted": self.stage.join.evicted}
        out.update({f"frames waiting for {names[k]}": n for k, n in waiting.items()})
        return out
