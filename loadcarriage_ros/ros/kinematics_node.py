"""Kinematics and gait-events node: raw segment frames in, filtered states, gait events and the
per-frame contact state out (core.kinematics.FixedLagKinematics + core.gait.ContactTracker).

in:  /loadcarriage/segments     SegmentKinematics (raw)
out: /loadcarriage/kinematics   SegmentKinematics (filtered, with derivatives; fixed lag)
     /loadcarriage/gait_events  GaitEvent
     /loadcarriage/gait_phase   GaitPhase (contact state of each frame; confirm_frames later)
"""

from __future__ import annotations

from ..core.errors import DataError, LoadCarriageError
from ..core.gait import ContactTracker
from ..core.kinematics import FixedLagKinematics
from ..core.pipeline import PipelineConfig
from . import convert
from .common import (T_GAIT_EVENTS, T_GAIT_PHASE, T_KINEMATICS, T_SEGMENTS, GraphNode,
                     declare_pipeline_params)


class KinematicsNode(GraphNode):
    def __init__(self, cfg: PipelineConfig, rate_hz: float, *, upstream: str = "source",
                 name: str = "kinematics", **kw):
        super().__init__(name, role="kinematics", **kw)
        from loadcarriage_ros.msg import GaitEvent, GaitPhase, SegmentKinematics
        cfg = declare_pipeline_params(self, cfg)   # kinematics.*, gait.*, screening.*
        self.cfg = cfg
        self.rate_hz = float(rate_hz)
        self.kin: FixedLagKinematics | None = None
        self.tracker = ContactTracker(self.rate_hz, **cfg.detector_params, **cfg.contact_params)
        self.pub_kin = self.output(T_KINEMATICS, SegmentKinematics)
        self.pub_events = self.output(T_GAIT_EVENTS, GaitEvent)
        self.pub_phase = self.output(T_GAIT_PHASE, GaitPhase)
        self.input(T_SEGMENTS, SegmentKinematics, self.on_frame, upstream)
        self._frame_of: dict[float, int] = {}   # emitted time -> frame number (bounded below)
        self._next_frame = 0

    def _make(self, names, floor_y):
        self.screen = self.cfg.make_screen(len(names))
        self.kin = self.cfg.make_kinematics(names, self.rate_hz, floor_y)

    def on_frame(self, msg) -> None:
        try:
            t, names, prox, dist, floor_y = convert.raw_from_msg(msg)
            if self.kin is None:
                self._make(names, floor_y)
            elif names != self.kin.names:
                raise DataError(f"segment names changed from {self.kin.names} to {names}")
            if self.screen is not None:
                prox, dist = self.screen.step(t, prox, dist)
            states = self.kin.step(t, prox, dist)
        except LoadCarriageError as exc:
            self.reject(f"frame {msg.frame}", exc)
            return
        if states is not None:
            self._emit(states)

    def _emit(self, states) -> None:
        for i in range(len(states)):
            st = states.take(slice(i, i + 1))
            t = float(st.t[0])
            k = self._next_frame
            self._next_frame += 1
            self._frame_of[t] = k
            self.send(self.pub_kin, convert.states_to_cdr(st, 0, k))
            contact, events = self.tracker.step(st)
            for ev in events:
                self.send(self.pub_events, convert.event_to_msg(ev, self._frame_near(ev.t)))
            if contact is not None:
                self._send_phase(self.tracker.t_out, contact)

    def _frame_near(self, t: float) -> int:
        return min(self._frame_of, key=lambda s: abs(s - t)) if self._frame_of else 0

    def _send_phase(self, t: float, contact) -> None:
        k = self._frame_of.pop(t, None)
        if k is None:                      # cannot happen on an ordered stream; never crash
            k = self._frame_near(t)
            self.notes["phase_frame_guessed"] = self.notes.get("phase_frame_guessed", 0) + 1
        for old in [s for s in self._frame_of if s < t - 5.0]:
            del self._frame_of[old]
        self.send(self.pub_phase, convert.contact_to_msg(t, contact, k))

    def finish(self) -> None:
        if self.kin is None:
            return
        states = self.kin.flush()
        if states is not None:
            self._emit(states)
        ts, contact = self.tracker.flush()
        for i, t in enumerate(ts):
            from ..core.types import ContactState
            self._send_phase(t, ContactState(
                stance=contact.stance[i:i + 1], ds_progress=contact.ds_progress[i:i + 1],
                leading=contact.leading[i:i + 1], ds_duration=contact.ds_duration[i:i + 1]))
        self.notes["kinematics"] = dict(self.kin.stats)
        if self.screen is not None:
            self.notes["screened_segment_frames"] = self.screen.total_rejected
        self.notes["gait_events"] = len(self.tracker.events)

    def status_values(self):
        out = {"lag (s)": self.cfg.lag_frames / self.rate_hz}
        if self.kin is not None:
            out.update({f"kinematics {k}": v for k, v in self.kin.stats.items()})
        if getattr(self, "screen", None) is not None:
            out["screened segment-frames (jumps)"] = self.screen.total_rejected
        return out
