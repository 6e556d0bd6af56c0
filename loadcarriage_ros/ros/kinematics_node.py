"""Kinematics and gait-events node: raw segment frames in, filtered states, gait events and the
per-frame contact state out: one core stage, core.pipeline.KinematicsContact (jump screening ->
fixed-lag kinematics -> gait events and contact), the first link of StreamingPipeline.

in:  /loadcarriage/segments     SegmentKinematics (raw)
out: /loadcarriage/kinematics   SegmentKinematics (filtered, with derivatives; fixed lag)
     /loadcarriage/gait_events  GaitEvent
     /loadcarriage/gait_phase   GaitPhase (contact state of each frame; confirm_frames later)
"""

from __future__ import annotations

from ..core.errors import LoadCarriageError
from ..core.pipeline import KinematicsContact, KinematicsContactParams, PipelineConfig
from . import convert
from .common import (T_GAIT_EVENTS, T_GAIT_PHASE, T_KINEMATICS, T_SEGMENTS, GraphNode,
                     declare_pipeline_params)


class KinematicsNode(GraphNode):
    """Message conversion around one core stage, ``core.pipeline.KinematicsContact``
    (screening -> fixed-lag kinematics -> gait events and contact), as StreamingPipeline runs
    it."""

    def __init__(self, cfg: PipelineConfig, rate_hz: float, *, upstream: str = "source",
                 name: str = "kinematics", names=None, floor_y: float = 0.0, **kw):
        super().__init__(name, role="kinematics", **kw)
        from loadcarriage_ros.msg import GaitEvent, GaitPhase, SegmentKinematics
        cfg = declare_pipeline_params(self, cfg)   # kinematics.*, gait.*, screening.*
        self.cfg = cfg
        self.rate_hz = float(rate_hz)
        # ``names`` (and ``floor_y``) known before the stream (a replay): the stage is set up
        # now (the fixed-lag estimator's calibration, ~0.1 s) instead of on the first frame;
        # a first frame with other names or another floor sets it up again from that frame
        self._params = KinematicsContactParams(cfg, self.rate_hz)
        self._prebound = None if names is None else (tuple(names), float(floor_y))
        self.stage = KinematicsContact(self._params, *(self._prebound or ()))
        self.pub_kin = self.output(T_KINEMATICS, SegmentKinematics)
        self.pub_events = self.output(T_GAIT_EVENTS, GaitEvent)
        self.pub_phase = self.output(T_GAIT_PHASE, GaitPhase)
        self.input(T_SEGMENTS, SegmentKinematics, self.on_frame, upstream)
        self._frame_of: dict[float, int] = {}   # emitted time -> frame number (bounded below)
        self._next_frame = 0

    def on_frame(self, msg) -> None:
        try:
            t, names, prox, dist, floor_y = convert.raw_from_msg(msg)
            if self._prebound is not None:
                if self._prebound != (names, floor_y):
                    self.stage = KinematicsContact(self._params)    # bound by this frame
                    self.notes["stage_set_up_again"] = True
                self._prebound = None
            # KinematicsContact.put: step(MocapFrame(...)) without building the MocapFrame
            rows = self.stage.put(t, prox, dist, names, floor_y)
        except LoadCarriageError as exc:
            self.reject(f"frame {msg.frame}", exc)
            return
        self._emit(rows)

    def _emit(self, rows) -> None:
        for row in rows:
            if row.states is not None:
                t = float(row.states.t[0])
                k = self._next_frame
                self._next_frame += 1
                self._frame_of[t] = k
                self.send(self.pub_kin, convert.states_to_cdr(row.states, 0, k))
            for ev in row.contact.events:
                self.send(self.pub_events, convert.event_to_msg(ev, self._frame_near(ev.t)))
            if row.contact.contact is not None:
                self._send_phase(row.contact.t, row.contact.contact)

    def _frame_near(self, t: float) -> int:
        return min(self._frame_of, key=lambda s: abs(s - t)) if self._frame_of else 0

    def _send_phase(self, t: float, contact) -> None:
        k = self._frame_of.pop(t, None)
        if k is None:                      # cannot happen on an ordered stream; never crash
            k = self._frame_near(t)
            self.notes["phase_frame_guessed"] = self.notes.get("phase_frame_guessed", 0) + 1
        for old in [s for s in self._frame_of if s < t - 5.0]:
            del self._frame_of[old]
        self.send(self.pub_phase, convert.contact_to_cdr(t, contact, k))

    def finish(self) -> None:
        if self.stage.kinematics is None:
            return
        self._emit(self.stage.flush())
        self.notes["kinematics"] = dict(self.stage.kinematics.stats)
        if self.stage.screen is not None:
            self.notes["screened_segment_frames"] = self.stage.screen.total_rejected
        self.notes["gait_events"] = len(self.stage.contact.events)

    def status_values(self):
        out = {"lag (s)": self.cfg.lag_frames / self.rate_hz}
        if self.stage.kinematics is not None:
            out.update({f"kinematics {k}": v for k, v in self.stage.kinematics.stats.items()})
        if self.stage.screen is not None:
            out["screened segment-frames (jumps)"] = self.stage.screen.total_rejected
        return out
