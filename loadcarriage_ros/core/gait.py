"""Gait events (heel strike, toe-off) from foot kinematics alone, and per-frame foot contact.

The paper detects foot contact from foot marker kinematics (MODEL.md, Experiment; Mickelborough
2000) and switches the inverse dynamics between single and double support with them (MODEL.md,
double support: HS of the leading foot -> TO of the trailing foot).

**Method: foot position relative to the pelvis (Zeni et al. 2008).** With ``X`` the direction of
progression, per foot ``f``:

* heel strike = local **maximum** of ``heel_x - pelvis_x`` (the heel is furthest forward),
* toe-off     = local **minimum** of ``toe_x - pelvis_x`` (the toe is furthest back),

heel = the foot's proximal endpoint, toe = its distal endpoint, pelvis = the COM of the reference
segment (``pelvis``; ``trunk`` if there is no pelvis). The signal is invariant to a uniform
horizontal motion of everything, so a treadmill (stance foot carried backwards by the belt, pelvis
nearly still) and overground walking (stance foot still, pelvis moving) give the same events; rules
on foot velocity alone would need the belt speed. A candidate extremum at frame ``i`` must be the
extreme of the frames ``i - w .. i + w`` (``w = confirm_frames``; strictly beyond frame ``i-1``),
and must stand out by ``min_excursion`` metres from the opposite extreme over the preceding
``window_s`` seconds (this rejects jitter in stance); events of a foot must alternate HS, TO, HS,
... (a candidate of the same kind as the foot's previous event is rejected and counted; an invalid
frame resets this, since events may have been missed in it). The time
is refined to sub-frame by the vertex of the parabola through frames ``i-1, i, i+1``.

**Delay.** The rule is causal with a fixed delay: the event at frame ``i`` is known when frame
``i + w`` arrives (w = 2 frames by default: 33 ms at 60 Hz), on top of the kinematics lag. Batch
(:func:`detect_events`) evaluates the very same tests for all frames at once (vectorised, then the
alternation in order), so batch and streaming events are identical. Predicted events (below) remove this delay from the contact state.

**Accuracy** measured on the gait2354 treadmill trial (60 Hz, segments from the io layer, 6 Hz
zero-phase, vs force-plate events at 20 N): heel strikes 16.6-27.1 ms early (mean 22.5 ms),
toe-offs 0.2-7.0 ms late (mean 3.0 ms); so the detected double supports are about 25 ms longer
than the plates' (test_gait). The Zeni HS is early because the heel's forward motion relative to
the pelvis stops just before contact. Known
constant biases can be removed with ``hs_offset_s``/``to_offset_s`` (default 0: no tuning).

**Predicted events** (``predict_frames`` = P > 0, config ``gait.predict_frames``): besides the
confirmed events the detector predicts each extremum from the foot's approach, without waiting
for the ``w`` confirming frames: at every frame j the parabola through the last three samples
``j-2, j-1, j`` of the signal; when it turns the right way (a maximum for HS, a minimum for TO)
with its vertex ``x*`` frames after j in ``(-1, P]``, the foot's previous event is of the other
kind, and the vertex stands out by ``min_excursion`` from the opposite extreme of the past
``window_s``, an event is predicted at ``t_j + x* dt`` (once per extremum). The confirmed event
later replaces it; the correction ``t_confirmed - t_predicted`` is counted (``stats``:
``predicted``, ``confirmed``, ``correction_abs_ms_sum``/``_max``), a prediction not confirmed
within ``w + P + 2`` frames is withdrawn (``retracted``), and a confirmed event that was never
predicted is counted (``unpredicted``). With predictions the contact state of a frame is known
when the frame arrives (:class:`ContactTracker` ``delay_frames = 0``: the ``w`` frames of
confirmation delay are gone); its rule sees the confirmed events plus the pending predictions,
and the batch lag mode replays the tracker frame by frame (:func:`track_contact`), so batch and
streaming still agree exactly.

**Contact state** (:func:`contact_state`, :class:`ContactTracker`): a foot is in stance from its HS
to its TO. Double support = both feet in stance; the leading foot is the one that struck last;
``ds_progress = (t - t_HS_lead) / T_ds`` clipped to [0, 1]. ``T_ds`` in hindsight
(``predict=False``) is the measured ``t_TO_trailing - t_HS_lead``; streaming cannot know the
coming toe-off, so with ``predict=True`` it is the mean of the last ``ds_history`` (3) measured
double supports that ended before this one began, or ``ds_default_s`` (0.12 s) before the first
one; the progress then holds at 1 if the toe-off comes later than predicted. Before a foot's first
event its state is unknown: in hindsight it is inferred from the first event (a TO first means the
foot was in stance); the streaming rule (``predict=True``) assumes stance. When both feet are in
stance and neither heel strike is known (start of data), ``leading = -1``, ``ds_progress = 0.5``
(an even split) and ``ds_duration = NaN``.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from .errors import ConfigError, DataError
from .kinematics import estimate_rate
from .stages import AttrState, capture_attrs, restore_attrs
from .types import FEET, ContactState, SegmentStates

__all__ = ["GaitEvent", "GaitParams", "FootSample", "DetectorState", "GaitDetector",
           "ContactParams", "ContactStep", "ContactTrackerState", "ContactTracker",
           "detect_events", "contact_state", "cycle_bounds", "double_supports", "track_contact",
           "heel_strikes"]

HS, TO = "HS", "TO"


@dataclass(frozen=True)
class GaitEvent:
    """One gait event: time ``t`` (s, sub-frame), nearest frame row ``frame``, ``foot`` 'r'/'l',
    ``kind`` 'HS' (heel strike) or 'TO' (toe-off)."""

    t: float
    frame: int
    foot: str
    kind: str


def _foot_index(foot: str) -> int:
    if foot not in FEET:
        raise ConfigError(f"gait: foot={foot!r}, expected one of {FEET}")
    return FEET.index(foot)


@dataclass(frozen=True)
class GaitParams:
    """Parameters of the gait-event detector (module docstring), validated; the defaults live
    here (config/pipeline.yaml's gait section reads them). ``rate_hz``: frame rate of the
    filtered states."""

    rate_hz: float
    confirm_frames: int = 2
    window_s: float = 1.0
    min_excursion: float = 0.1
    hs_offset_s: float = 0.0
    to_offset_s: float = 0.0
    predict_frames: int = 0

    def __post_init__(self) -> None:
        rate_hz, predict_frames = self.rate_hz, self.predict_frames
        confirm_frames, window_s, min_excursion = (self.confirm_frames, self.window_s,
                                                   self.min_excursion)
        if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
            raise ConfigError(f"gait: rate_hz={rate_hz!r}, expected a positive frame rate")
        if not (isinstance(predict_frames, (int, np.integer)) and not isinstance(
                predict_frames, bool) and 0 <= predict_frames <= 10):
            raise ConfigError(f"gait: predict_frames={predict_frames!r}, expected an integer "
                              f"0..10 (0 = no predicted events)")
        if not (isinstance(confirm_frames, (int, np.integer)) and confirm_frames >= 1):
            raise ConfigError(f"gait: confirm_frames={confirm_frames!r}, expected an integer >= 1")
        if not (window_s > 0 and min_excursion >= 0):
            raise ConfigError(f"gait: window_s={window_s!r} must be > 0 and "
                              f"min_excursion={min_excursion!r} >= 0")
        for key in ("hs_offset_s", "to_offset_s"):
            val = getattr(self, key)
            if not (math.isfinite(val) and abs(val) <= 0.2):
                raise ConfigError(f"gait: {key}={val!r}, expected |offset| <= 0.2 s")


_GP = GaitParams


@dataclass(frozen=True)
class FootSample:
    """The detector's input for one frame: time, (right, left) heel X, (right, left) toe X and
    the reference (pelvis) X (NaN on an invalid frame)."""

    t: float
    heel_x: tuple
    toe_x: tuple
    ref_x: float


@dataclass(frozen=True, eq=False)
class DetectorState(AttrState):
    """State of the gait detector: its signal buffers, frame count, last event kind per foot,
    pending predictions and counters (a generic snapshot, core/stages.py ``AttrState``)."""


class GaitDetector:
    """Causal heel-strike/toe-off detector (module docstring), fed one frame at a time; the gait
    stage (core/stages.py): ``step(FootSample)`` returns the events confirmed by this frame,
    ``flush()`` -> [] (an extremum needs its confirming frames), ``params`` (GaitParams),
    ``state`` (DetectorState), ``from_state``. The older shape ``update(t, heel_x (2,),
    toe_x (2,), ref_x)`` is the same step with the frame's values.
    """

    #: attributes of the params alone (not snapshotted)
    _SHARED = ("params", "rate_hz", "w", "back", "min_excursion", "offsets", "maxlen",
               "predict_frames")

    def __init__(self, rate_hz: float, confirm_frames: int = _GP.confirm_frames,
                 window_s: float = _GP.window_s, min_excursion: float = _GP.min_excursion,
                 hs_offset_s: float = _GP.hs_offset_s, to_offset_s: float = _GP.to_offset_s,
                 predict_frames: int = _GP.predict_frames):
        self.params = GaitParams(rate_hz, confirm_frames, window_s, min_excursion, hs_offset_s,
                                 to_offset_s, predict_frames)
        self.rate_hz = float(rate_hz)
        self.w = int(confirm_frames)
        self.back = max(int(round(window_s * rate_hz)), self.w + 1)
        self.min_excursion = float(min_excursion)
        self.offsets = {HS: float(hs_offset_s), TO: float(to_offset_s)}
        self.maxlen = self.back + self.w + 2
        self._t: list[float] = []
        self._sig = {HS: [[], []], TO: [[], []]}   # kind -> foot -> values
        self._k = -1
        self.last_kind: list[str | None] = [None, None]
        self.stats = {"rejected_same_kind": 0, "nan_frames": 0}
        self.predict_frames = int(predict_frames)
        #: (foot index, kind) -> (predicted GaitEvent, detector frame it was issued at)
        self.pending: dict[tuple[int, str], tuple[GaitEvent, int]] = {}
        self._predicted_for: dict[tuple[int, str], float] = {}   # last predicted extremum time
        if self.predict_frames:
            self.stats.update(predicted=0, confirmed=0, retracted=0, unpredicted=0,
                              correction_abs_ms_sum=0.0, correction_abs_ms_max=0.0)

    @classmethod
    def from_params(cls, params: GaitParams) -> "GaitDetector":
        return cls(params.rate_hz, params.confirm_frames, params.window_s, params.min_excursion,
                   params.hs_offset_s, params.to_offset_s, params.predict_frames)

    @property
    def state(self) -> DetectorState:
        return DetectorState(capture_attrs(self, self._SHARED))

    @classmethod
    def from_state(cls, params: GaitParams, state: DetectorState) -> "GaitDetector":
        return restore_attrs(cls.from_params(params), state)

    def step(self, x: FootSample) -> list[GaitEvent]:
        """The events confirmed by this frame (module docstring)."""
        return self.update(x.t, x.heel_x, x.toe_x, x.ref_x)

    def flush(self) -> list:
        """Nothing to complete: a candidate without its confirming frames is no event."""
        return []

    @property
    def delay_frames(self) -> int:
        """Frames after an event's frame at which it is known (conservative for contact state):
        ``w`` plus the frames of a negative offset (sub-frame timing stays within half a frame,
        so an event not yet known at frame k is later than frame k - delay_frames)."""
        neg = max(0.0, -min(self.offsets.values()))
        return self.w + int(math.ceil(neg * self.rate_hz))

    def update(self, t: float, heel_x, toe_x, ref_x: float) -> list[GaitEvent]:
        self._k += 1
        ref = float(ref_x)
        h0, h1 = float(heel_x[0]) - ref, float(heel_x[1]) - ref
        t0, t1 = float(toe_x[0]) - ref, float(toe_x[1]) - ref
        if not (math.isfinite(h0) and math.isfinite(h1) and math.isfinite(t0)
                and math.isfinite(t1)):
            # unseen/invalid frame: events may have been missed, so forget the alternation
            self.stats["nan_frames"] += 1
            self.last_kind = [None, None]
        self._t.append(float(t))
        sh, st = self._sig[HS], self._sig[TO]
        sh[0].append(h0)
        sh[1].append(h1)
        st[0].append(t0)
        st[1].append(t1)
        if len(self._t) > self.maxlen:
            del self._t[0]
            del sh[0][0], sh[1][0], st[0][0], st[1][0]
        events = []
        n = len(self._t)
        i = n - 1 - self.w          # candidate index in the buffers
        if i >= 1:
            frame = self._k - self.w
            for f in range(2):
                # (the cheapest test of _candidate first: the centre above / below the frame
                # before; False for NaN as there)
                a, b = sh[f][i], sh[f][i - 1]
                if a > b and (ev := self._candidate(HS, f, i, frame)) is not None:
                    events.append(ev)
                a, b = st[f][i], st[f][i - 1]
                if -a > -b and (ev := self._candidate(TO, f, i, frame)) is not None:
                    events.append(ev)
            if len(events) > 1:
                events.sort(key=lambda e: e.t)
        if self.predict_frames:
            self._update_predictions(events)
        return events

    # -- predicted events ----------------------------------------------------------------------
    def _update_predictions(self, confirmed: list[GaitEvent]) -> None:
        """Match confirmed events with pending predictions, withdraw stale ones, predict anew."""
        for ev in confirmed:
            key = (FEET.index(ev.foot), ev.kind)
            if key in self.pending:
                pred, _ = self.pending.pop(key)
                corr = abs(ev.t - pred.t) * 1000.0
                self.stats["confirmed"] += 1
                self.stats["correction_abs_ms_sum"] += corr
                self.stats["correction_abs_ms_max"] = max(self.stats["correction_abs_ms_max"],
                                                          corr)
            else:
                self.stats["unpredicted"] += 1
        horizon = self.w + self.predict_frames + 2
        for key in [k for k, (_, k0) in self.pending.items() if self._k - k0 > horizon]:
            del self.pending[key]
            self.stats["retracted"] += 1
        n = len(self._t)
        if n < 3:
            return
        for f in range(2):
            for kind in (HS, TO):
                key = (f, kind)
                if key in self.pending:
                    continue
                ev = self._prediction(kind, f, n - 1)
                if ev is not None:
                    self.pending[key] = (ev, self._k)
                    self.stats["predicted"] += 1

    def _prediction(self, kind: str, f: int, j: int) -> GaitEvent | None:
        """An extremum predicted from the parabola through buffer samples j-2, j-1, j."""
        s = self._sig[kind][f]
        sign = 1.0 if kind == HS else -1.0
        a, b, c = sign * s[j - 2], sign * s[j - 1], sign * s[j]
        if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
            return None
        qa = 0.5 * (a - 2.0 * b + c)            # y(x) = qa x^2 + qb x + c, x in frames from j
        qb = 0.5 * (a - 4.0 * b + 3.0 * c)
        if not qa < 0:
            return None
        x = -qb / (2.0 * qa)
        if not (-1.0 < x <= self.predict_frames):
            return None
        peak = c + qb * x + qa * x * x
        past = [sign * s[i] for i in range(max(0, j - self.back), j + 1)]
        past = [v for v in past if math.isfinite(v)]
        if peak - min(past) < self.min_excursion:
            return None
        if self.last_kind[f] == kind:           # the confirmed previous event is of this kind
            return None
        dt = self._t[j] - self._t[j - 1]
        t = self._t[j] + x * dt + self.offsets[kind]
        last = self._predicted_for.get((f, kind))
        if last is not None and t - last < self.back / self.rate_hz / 2:
            return None                         # this extremum was predicted already
        self._predicted_for[(f, kind)] = t
        return GaitEvent(t=t, frame=self._k + int(round(x)), foot=FEET[f], kind=kind)

    def _candidate(self, kind: str, f: int, i: int, frame: int) -> GaitEvent | None:
        """An extremum at buffer index i (module docstring), checked cheapest test first."""
        s = self._sig[kind][f]
        sign = 1.0 if kind == HS else -1.0     # HS: maximum; TO: minimum (max of -s)
        centre = sign * s[i]
        if not math.isfinite(centre):
            return None
        prev = sign * s[i - 1]
        if not (math.isfinite(prev) and centre > prev):
            return None
        lo = max(0, i - self.w)
        for j in range(lo, i - 1):              # strictly above the frames before i - 1
            v = sign * s[j]
            if not (math.isfinite(v) and centre > v):
                return None
        for j in range(i + 1, i + 1 + self.w):  # not below the confirming frames after i
            v = sign * s[j]
            if not (math.isfinite(v) and centre >= v):
                return None
        past = [sign * s[j] for j in range(max(0, i - self.back), i + 1)]
        past = [v for v in past if math.isfinite(v)]
        if centre - min(past) < self.min_excursion:
            return None
        if self.last_kind[f] == kind:
            self.stats["rejected_same_kind"] += 1
            return None
        self.last_kind[f] = kind
        a, b, c = sign * s[i - 1], centre, sign * s[i + 1]
        den = a - 2 * b + c
        delta = 0.0 if den == 0 else min(max(0.5 * (a - c) / den, -0.5), 0.5)
        t = self._t
        step = (t[i + 1] - t[i]) if delta > 0 else (t[i] - t[i - 1])
        return GaitEvent(t=t[i] + delta * step + self.offsets[kind], frame=frame,
                         foot=FEET[f], kind=kind)


def _foot_signals(states: SegmentStates, reference: str):
    """Rows of (heel_x (2,), toe_x (2,), ref_x) from states (NaN on invalid frames)."""
    try:
        fr, fl = states.index("foot_r"), states.index("foot_l")
    except ValueError:
        raise DataError(f"gait: states need segments 'foot_r' and 'foot_l' (heel = proximal, "
                        f"toe = distal); have {states.names}") from None
    refs = [reference] + [r for r in ("pelvis", "trunk") if r != reference]
    ref = next((r for r in refs if r in states.names), None)
    if ref is None:
        raise DataError(f"gait: no reference segment among {refs} in {states.names}")
    ir = states.index(ref)
    heel = states.proximal[:, [fr, fl], 0]
    toe = states.distal[:, [fr, fl], 0]
    refx = states.com[:, ir, 0]
    bad = ~np.asarray(states.valid, bool)
    if bad.any():
        heel = heel.copy(); toe = toe.copy(); refx = refx.copy()
        heel[bad] = np.nan; toe[bad] = np.nan; refx[bad] = np.nan
    return heel, toe, refx


def detect_events(states: SegmentStates, rate_hz: float | None = None, *,
                  reference: str = "pelvis", confirm_frames: int = _GP.confirm_frames,
                  window_s: float = _GP.window_s, min_excursion: float = _GP.min_excursion,
                  hs_offset_s: float = _GP.hs_offset_s, to_offset_s: float = _GP.to_offset_s,
                  predict_frames: int = _GP.predict_frames) -> list[GaitEvent]:
    """Heel strikes and toe-offs of both feet from foot and pelvis kinematics (Zeni et al. 2008).

    The contact events that switch single/double support for eqs 3a/3b (MODEL.md, double support).
    Runs :class:`GaitDetector` over the frames (identical to streaming). Returns the confirmed
    events sorted by time (``predict_frames`` only affects what streaming knows early, not the
    confirmed events); ``frame`` is the row of ``states``. ``rate_hz`` defaults to
    ``kinematics.estimate_rate``.
    """
    n = len(states)
    if n < 3:
        raise DataError(f"detect_events: {n} frames; need at least 3")
    if rate_hz is None:
        rate_hz = estimate_rate(states.t)
    heel, toe, refx = _foot_signals(states, reference)
    det = GaitDetector(rate_hz, confirm_frames, window_s, min_excursion, hs_offset_s, to_offset_s)
    return _detect_all(det, np.asarray(states.t, float), heel, toe, refx)


def _detect_all(det: GaitDetector, t: np.ndarray, heel: np.ndarray, toe: np.ndarray,
                refx: np.ndarray) -> list[GaitEvent]:
    """The events ``det.update`` gives frame by frame over a whole trial, vectorised.

    The tests of :meth:`GaitDetector._candidate` that depend on the signal alone (an extremum of
    frames ``i - w .. i + w``, the excursion over the past ``back`` frames) are evaluated for all
    frames at once on the same float64 values; only the rest, the alternation of HS and TO per
    foot (reset by an invalid frame) and the sub-frame vertex, runs in order over the few frames
    that pass. Same events, times bit for bit, as the streaming detector (test_gait).
    """
    n = t.shape[0]
    w, back = det.w, det.back
    rel = {HS: heel - refx[:, None], TO: -(toe - refx[:, None])}    # sign applied: maxima
    bad = ~(np.isfinite(heel).all(axis=1) & np.isfinite(toe).all(axis=1) & np.isfinite(refx))
    passing: set[tuple[int, int, str]] = set()      # (frame, foot, kind) passing the tests
    if n - w > 1:
        c = np.arange(1, n - w)                       # a candidate needs frames c-1 and c+w
        for kind in (HS, TO):
            for f in range(2):
                s = rel[kind][:, f]
                fin = np.isfinite(s)
                centre = s[c]
                ok = fin[c] & fin[c - 1] & (centre > s[c - 1])
                for d in range(2, w + 1):             # strictly above frames c-w .. c-2
                    j = c - d
                    jj = np.maximum(j, 0)
                    ok &= (j < 0) | (fin[jj] & (centre > s[jj]))
                for d in range(1, w + 1):             # not below the confirming frames
                    ok &= fin[c + d] & (centre >= s[c + d])
                idx = c[ok]
                if idx.size:
                    padded = np.concatenate([np.full(back, np.inf), np.where(fin, s, np.inf)])
                    win = np.lib.stride_tricks.sliding_window_view(padded, back + 1)[idx]
                    keep = ~(s[idx] - win.min(axis=1) < det.min_excursion)
                    passing.update((i, f, kind) for i in idx[keep].tolist())
    events: list[GaitEvent] = []
    last = [None, None]
    resets = set(np.flatnonzero(bad).tolist())
    cand_frames = {i for i, _, _ in passing}
    # frame k: an invalid frame k resets the alternation before the candidate k - w is judged
    for k in sorted(resets | {i + w for i in cand_frames}):
        if k in resets:
            last = [None, None]
        i = k - w
        if i not in cand_frames:
            continue
        now = []
        for f in range(2):
            for kind in (HS, TO):
                if (i, f, kind) not in passing:
                    continue
                if last[f] == kind:
                    det.stats["rejected_same_kind"] += 1
                    continue
                last[f] = kind
                s = rel[kind][:, f]
                a, b, cc = float(s[i - 1]), float(s[i]), float(s[i + 1])
                den = a - 2 * b + cc
                delta = 0.0 if den == 0 else min(max(0.5 * (a - cc) / den, -0.5), 0.5)
                step = (float(t[i + 1]) - float(t[i])) if delta > 0 else \
                    (float(t[i]) - float(t[i - 1]))
                now.append(GaitEvent(t=float(t[i]) + delta * step + det.offsets[kind], frame=i,
                                     foot=FEET[f], kind=kind))
        now.sort(key=lambda e: e.t)
        events.extend(now)
    det.stats["nan_frames"] += len(resets)
    return events


# ----------------------------------------------------------------------------- contact state
def double_supports(events: list[GaitEvent]):
    """Double supports measurable from events: list of (t_HS_lead, t_TO_trail, lead_index).

    A double support starts at a heel strike of one foot while the other is in stance (its last
    event before is a HS, or its next event is a TO) and ends at the other foot's next toe-off.
    """
    ev = sorted(events, key=lambda e: e.t)
    n = len(ev)
    # one backward scan: for every position, the next event of each foot and its next toe-off
    nxt_any: list[list[GaitEvent | None]] = [[None] * n for _ in FEET]
    nxt_to: list[list[GaitEvent | None]] = [[None] * n for _ in FEET]
    cur_any: list[GaitEvent | None] = [None, None]
    cur_to: list[GaitEvent | None] = [None, None]
    for i in range(n - 1, -1, -1):
        for f in range(2):
            nxt_any[f][i], nxt_to[f][i] = cur_any[f], cur_to[f]
        fi = FEET.index(ev[i].foot)
        cur_any[fi] = ev[i]
        if ev[i].kind == TO:
            cur_to[fi] = ev[i]
    out = []
    for i, e in enumerate(ev):
        if e.kind != HS:
            continue
        f = FEET.index(e.foot)
        nxt = nxt_any[1 - f][i]
        if nxt is not None and nxt.kind == TO:
            # it must come before this foot's own next toe-off
            own = nxt_to[f][i]
            if own is None or own.t > nxt.t:
                out.append((e.t, nxt.t, f))
    return out


class _ContactRule:
    """Per-frame contact from a sorted event list; shared by batch and streaming."""

    def __init__(self, predict: bool, ds_default_s: float, ds_history: int):
        if not (ds_default_s > 0 and math.isfinite(ds_default_s)):
            raise ConfigError(f"gait: ds_default_s={ds_default_s!r}, expected a positive time")
        if not (isinstance(ds_history, (int, np.integer)) and ds_history >= 1):
            raise ConfigError(f"gait: ds_history={ds_history!r}, expected an integer >= 1")
        self.predict = bool(predict)
        self.ds_default = float(ds_default_s)
        self.ds_history = int(ds_history)

    def prepare(self, events: list[GaitEvent]) -> None:
        self.ev = sorted(events, key=lambda e: e.t)
        self.by_foot = [[e for e in self.ev if e.foot == f] for f in FEET]
        self.times = [[e.t for e in lst] for lst in self.by_foot]
        self.ds = double_supports(self.ev)       # sorted by start
        self.ds_end_sorted = sorted(self.ds, key=lambda d: d[1])
        self._ds_ends = [d[1] for d in self.ds_end_sorted]
        self._ds_durs = [d[1] - d[0] for d in self.ds_end_sorted]
        self.ds_mean_all = (float(np.mean([d[1] - d[0] for d in self.ds])) if self.ds
                            else self.ds_default)

    def _predicted(self, t_hs: float) -> float:
        j = bisect.bisect_right(self._ds_ends, t_hs)    # double supports ended by t_hs
        if j == 0:
            return self.ds_default
        return float(np.mean(self._ds_durs[max(0, j - self.ds_history):j]))

    def duration(self, lead: int, t_hs: float) -> float:
        """The double-support duration from the heel strike of ``lead`` at ``t_hs``: in
        hindsight the trailing foot's next toe-off (within its next 4 events), else (and always
        when predicting) the mean of the last ``ds_history`` measured ones (``_predicted``)."""
        if not self.predict:
            trail = 1 - lead
            j0 = bisect.bisect_right(self.times[trail], t_hs)
            nxt = next((e for e in self.by_foot[trail][j0:j0 + 4] if e.kind == TO), None)
            if nxt is not None:
                return nxt.t - t_hs
        return self._predicted(t_hs)

    def at(self, tau: float):
        stance = [False, False]
        last_hs = [None, None]
        for f in range(2):
            j = bisect.bisect_right(self.times[f], tau) - 1
            if j >= 0:
                stance[f] = self.by_foot[f][j].kind == HS
                last_hs[f] = self.by_foot[f][j].t if stance[f] else None
            elif self.predict or not self.by_foot[f]:
                stance[f] = True
            else:
                stance[f] = self.by_foot[f][0].kind == TO
        if not (stance[0] and stance[1]):
            return stance, np.nan, -1, np.nan
        known = [f for f in range(2) if last_hs[f] is not None]
        if known:
            lead = max(known, key=lambda f: last_hs[f])
            t_hs = last_hs[lead]
            dur = self.duration(lead, t_hs)
            prog = min(max((tau - t_hs) / dur, 0.0), 1.0)
            return stance, prog, lead, dur
        if self.predict:
            return stance, 0.5, -1, np.nan
        # hindsight at the start of data: the foot that lifts first is the trailing one
        firsts = [self.by_foot[f][0] if self.by_foot[f] else None for f in range(2)]
        tos = [(e.t, f) for f, e in enumerate(firsts) if e is not None and e.kind == TO]
        if not tos:
            return stance, 0.5, -1, np.nan
        t_to, trail = min(tos)
        dur = self.ds_mean_all
        prog = min(max(1.0 - (t_to - tau) / dur, 0.0), 1.0)
        return stance, prog, 1 - trail, dur


@dataclass(frozen=True)
class ContactParams:
    """Parameters of the contact stage (module docstring), validated; the defaults live here:
    the detector's (GaitParams), the reference segment of the foot signals, the double-support
    duration assumed before one is measured and the double supports averaged to predict one."""

    gait: GaitParams
    reference: str = "pelvis"
    ds_default_s: float = 0.12
    ds_history: int = 3

    def __post_init__(self) -> None:
        if not isinstance(self.gait, GaitParams):
            raise ConfigError(f"ContactTracker: gait must be GaitParams, got "
                              f"{type(self.gait).__name__}")
        _ContactRule(True, self.ds_default_s, self.ds_history)      # validates both


_CP = ContactParams


@dataclass(frozen=True)
class ContactStep:
    """One output of the contact stage: the events this input confirmed, and the contact
    (ContactState, N = 1) of the frame at time ``t`` that fell due (``delay_frames`` inputs
    back; ``t`` and ``contact`` None while the first frames are held)."""

    t: float | None
    contact: ContactState | None
    events: tuple[GaitEvent, ...] = ()


@dataclass(frozen=True, eq=False)
class ContactTrackerState(AttrState):
    """State of the contact stage: the detector's state, the recent events, pending predictions
    and the times of the frames held (a generic snapshot, core/stages.py ``AttrState``)."""


def contact_state(events: list[GaitEvent], t, predict: bool = False, *,
                  ds_default_s: float = _CP.ds_default_s,
                  ds_history: int = _CP.ds_history) -> ContactState:
    """Per-frame foot contact at times ``t`` (N,) from gait events (module docstring).

    The support phase and double-support progress that drive the transfer rules of the ground
    reaction split (MODEL.md, double support). ``predict=False``: hindsight, measured double-support
    durations; ``predict=True``: exactly the streaming rule of :class:`ContactTracker`.
    """
    t = np.atleast_1d(np.asarray(t, float))
    rule = _ContactRule(predict, ds_default_s, ds_history)
    rule.prepare(events)
    return _contact_many(rule, t)


def _contact_many(rule: "_ContactRule", t: np.ndarray) -> ContactState:
    """``rule.at`` for every time of t (N,) at once: each foot's last event by one
    ``searchsorted`` (``bisect_right``), the double-support duration once per leading heel
    strike (not per frame), the progress ``min(max((t - t_HS) / T, 0), 1)`` elementwise; the
    few frames of double support with no heel strike known in hindsight (start of data) by
    ``rule.at`` itself. Same numbers as ``rule.at`` frame by frame (test_gait)."""
    n = t.shape[0]
    stance = np.zeros((n, 2), bool)
    last_hs = np.full((n, 2), np.nan)
    for f in range(2):
        evs = rule.by_foot[f]
        j = np.searchsorted(np.asarray(rule.times[f], float), t, side="right") - 1
        has = j >= 0
        is_hs = np.array([e.kind == HS for e in evs], bool)
        if rule.predict or not evs:
            st = np.ones(n, bool)
        else:
            st = np.full(n, evs[0].kind == TO)
        st[has] = is_hs[j[has]]
        stance[:, f] = st
        sel = has & st
        last_hs[sel, f] = np.asarray(rule.times[f], float)[j[sel]]
    prog = np.full(n, np.nan)
    lead = np.full(n, -1, int)
    dur = np.full(n, np.nan)
    ds = stance[:, 0] & stance[:, 1]
    k0, k1 = ~np.isnan(last_hs[:, 0]), ~np.isnan(last_hs[:, 1])
    known = ds & (k0 | k1)
    # the foot that struck last (the first of equal ones, as max() picks)
    ld = np.where(k0 & k1, (last_hs[:, 1] > last_hs[:, 0]).astype(int), np.where(k0, 0, 1))
    rows = np.flatnonzero(known)
    if rows.size:
        ld = ld[rows]
        t_hs = last_hs[rows, ld]
        # one duration per run of frames with the same (leading foot, heel strike): the rows
        # are in time order, so a heel strike's frames are consecutive (rule.duration is a pure
        # function of the pair: no per-frame Python)
        new = np.ones(rows.size, bool)
        new[1:] = (ld[1:] != ld[:-1]) | (t_hs[1:] != t_hs[:-1])
        first = np.flatnonzero(new)
        d = np.array([rule.duration(a, b) for a, b in zip(ld[first].tolist(),
                                                          t_hs[first].tolist())],
                     float)[np.cumsum(new) - 1]
        lead[rows], dur[rows] = ld, d
        prog[rows] = np.minimum(np.maximum((t[rows] - t_hs) / d, 0.0), 1.0)
    rest = np.flatnonzero(ds & ~known)
    if rest.size and rule.predict:
        prog[rest] = 0.5
    elif rest.size:
        for k in rest.tolist():
            _, prog[k], lead[k], dur[k] = rule.at(float(t[k]))
    return ContactState(stance=stance, ds_progress=prog, leading=lead, ds_duration=dur)


class ContactTracker:
    """Streaming gait events and contact state, one filtered frame at a time; the contact stage
    (core/stages.py).

    ``step(state)`` with a SegmentStates of N = 1 returns a :class:`ContactStep`: the events
    this frame confirmed and the ContactState (N = 1) of the frame ``delay_frames`` steps
    earlier with its time (both None during the first ``delay_frames`` steps), computed with the
    streaming rule (``predict=True``), so it equals ``contact_state(events, t, predict=True)`` of
    the same events. ``flush()`` returns the ContactSteps of the frames still held at the end of
    the data (one per frame, no new events). ``params`` (ContactParams), ``state``
    (ContactTrackerState), ``from_state(params, state)``.
    """

    def __init__(self, rate_hz: float, *, reference: str = _CP.reference,
                 confirm_frames: int = _GP.confirm_frames, window_s: float = _GP.window_s,
                 min_excursion: float = _GP.min_excursion, hs_offset_s: float = _GP.hs_offset_s,
                 to_offset_s: float = _GP.to_offset_s, ds_default_s: float = _CP.ds_default_s,
                 ds_history: int = _CP.ds_history, predict_frames: int = _GP.predict_frames):
        self.params = ContactParams(GaitParams(rate_hz, confirm_frames, window_s, min_excursion,
                                               hs_offset_s, to_offset_s, predict_frames),
                                    reference, ds_default_s, ds_history)
        self.detector = GaitDetector.from_params(self.params.gait)
        self.rule = _ContactRule(True, ds_default_s, ds_history)
        self.max_events = 8 * (int(ds_history) + 4)
        self.reference = reference
        self.events: list[GaitEvent] = []
        # with predicted events the contact of a frame is known when it arrives
        self.delay_frames = 0 if self.detector.predict_frames else self.detector.delay_frames
        self._pending_seen: tuple = ()
        self._times: list[float] = []
        self._k = -1
        self._t_out: float | None = None       # time of the last frame whose contact was given
        self.stats = {"late_events": 0}
        self._foot_idx = None                  # (names, foot_r, foot_l, reference) indices
        self.rule.prepare(self.events)

    @classmethod
    def from_params(cls, params: ContactParams) -> "ContactTracker":
        g = params.gait
        return cls(g.rate_hz, reference=params.reference, confirm_frames=g.confirm_frames,
                   window_s=g.window_s, min_excursion=g.min_excursion,
                   hs_offset_s=g.hs_offset_s, to_offset_s=g.to_offset_s,
                   ds_default_s=params.ds_default_s, ds_history=params.ds_history,
                   predict_frames=g.predict_frames)

    #: attributes of the params alone (not snapshotted; the detector and the rule are)
    _SHARED = ("params", "max_events", "reference", "delay_frames", "_foot_idx")

    @property
    def state(self) -> ContactTrackerState:
        attrs = capture_attrs(self, self._SHARED + ("detector", "rule"))
        attrs["detector"] = self.detector.state
        return ContactTrackerState(attrs)

    @classmethod
    def from_state(cls, params: ContactParams, state: ContactTrackerState) -> "ContactTracker":
        tr = cls.from_params(params)
        attrs = dict(state.attrs)
        tr.detector = GaitDetector.from_state(params.gait, attrs.pop("detector"))
        restore_attrs(tr, ContactTrackerState(attrs))
        # the rule is derived: the events and pending predictions it was last prepared with
        tr.rule.prepare(tr.events + list(tr._pending_seen))
        return tr

    def _contact(self, tau: float) -> ContactState:
        s, p, ld, d = self.rule.at(tau)
        return ContactState(stance=np.array([s], bool), ds_progress=np.array([p]),
                            leading=np.array([ld]), ds_duration=np.array([d]))

    def _foot_row(self, state: SegmentStates):
        """(heel_x (2,), toe_x (2,), ref_x) of an N = 1 frame: ``_foot_signals``' values, the
        segment indices looked up once per segment names."""
        cache = self._foot_idx
        if cache is None or cache[0] is not state.names and cache[0] != state.names:
            heel, toe, refx = _foot_signals(state, self.reference)      # (validates names)
            fr, fl = state.index("foot_r"), state.index("foot_l")
            refs = [self.reference] + [r for r in ("pelvis", "trunk") if r != self.reference]
            ir = state.index(next(r for r in refs if r in state.names))
            self._foot_idx = (state.names, fr, fl, ir)
            return heel[0], toe[0], refx[0]
        _, fr, fl, ir = cache
        if not state.valid[0]:
            nan = math.nan
            return (nan, nan), (nan, nan), nan
        p, d = state.proximal[0], state.distal[0]
        return (p[fr, 0], p[fl, 0]), (d[fr, 0], d[fl, 0]), state.com[0, ir, 0]

    def step(self, state: SegmentStates) -> ContactStep:
        if state.t.shape[0] != 1:
            raise DataError(f"ContactTracker.step: expected a SegmentStates with N = 1, "
                            f"got N = {len(state)}")
        heel, toe, refx = self._foot_row(state)
        self._k += 1
        t = float(state.t[0])
        self._times.append(t)
        new = self.detector.update(t, heel, toe, refx)
        if new:
            # an event at or before a frame already emitted would make streaming differ from
            # batch; the delay is chosen so that this cannot happen, but count it if it does
            # (with predicted events every confirmation comes after its frame: what counts there
            # is the detector's 'unpredicted' and the corrections)
            if self._t_out is not None and not self.detector.predict_frames:
                self.stats["late_events"] += sum(e.t <= self._t_out for e in new)
            self.events.extend(new)
            # only recent events matter to the contact of frames still to come (the last
            # event of each foot and the last ds_history double supports): keep a bounded window
            if len(self.events) > self.max_events:
                del self.events[:len(self.events) - self.max_events]
        pend = tuple(sorted((ev for ev, _ in self.detector.pending.values()),
                           key=lambda e: (e.t, e.foot, e.kind))) \
            if self.detector.predict_frames else ()
        if new or pend != self._pending_seen:
            self._pending_seen = pend
            self.rule.prepare(self.events + list(pend))
        keep = self.delay_frames + 2
        if len(self._times) > keep:
            del self._times[0]
        if self._k < self.delay_frames:
            self._t_out = None
            return ContactStep(None, None, tuple(new))
        self._t_out = self._times[-(self.delay_frames + 1)]
        return ContactStep(self._t_out, self._contact(self._t_out), tuple(new))

    def flush(self) -> list[ContactStep]:
        """End of data: the contact of each of the last ``delay_frames`` frames (N = 1 each)."""
        n = min(self.delay_frames, self._k + 1)
        ts = self._times[len(self._times) - n:] if n > 0 else []
        if not ts:
            return []
        c = contact_state(self.events, ts, predict=True, ds_default_s=self.rule.ds_default,
                          ds_history=self.rule.ds_history)
        return [ContactStep(t, c.take(slice(i, i + 1))) for i, t in enumerate(ts)]


def track_contact(states: SegmentStates, rate_hz: float | None = None, *,
                  reference: str = "pelvis", **params):
    """Contact of every frame exactly as :class:`ContactTracker` streams it (the batch lag mode
    with predicted events). Returns ``(events, ContactState (N), stats)``: the confirmed events,
    each frame's contact as the tracker emitted it, and the tracker's counters (predictions,
    confirmations, corrections, withdrawals)."""
    n = len(states)
    if n < 3:
        raise DataError(f"track_contact: {n} frames; need at least 3")
    if rate_hz is None:
        rate_hz = estimate_rate(states.t)
    tr = ContactTracker(rate_hz, reference=reference, **params)
    stance = np.zeros((n, 2), bool)
    prog = np.full(n, np.nan)
    lead = np.full(n, -1, int)
    dur = np.full(n, np.nan)
    events: list[GaitEvent] = []
    row = 0
    steps = [tr.step(states.take(slice(k, k + 1))) for k in range(n)]
    for out in steps + tr.flush():
        events.extend(out.events)
        contact = out.contact
        if contact is not None:
            stance[row] = contact.stance[0]
            prog[row], lead[row], dur[row] = (contact.ds_progress[0], contact.leading[0],
                                              contact.ds_duration[0])
            row += 1
    if row != n:
        raise AssertionError(f"track_contact: {row} contact rows for {n} frames")
    stats = dict(tr.stats, **tr.detector.stats)
    return sorted(events, key=lambda e: e.t), ContactState(stance=stance, ds_progress=prog,
                                                           leading=lead, ds_duration=dur), stats


def heel_strikes(events: list[GaitEvent], foot: str = "r") -> list[float]:
    """Times of one foot's heel strikes: the bounds of the gait cycles for MEE (the streaming
    energetics closes a cycle at each of them, so batch and streaming agree)."""
    return [e.t for e in events if e.foot == foot and e.kind == HS]


def cycle_bounds(events: list[GaitEvent], foot: str = "r") -> list[tuple[float, float]]:
    """Gait cycles of one foot: (t_start, t_end) between consecutive heel strikes with that foot's
    toe-off in between (a cycle with a missed toe-off is skipped). For MEE per cycle (Energetics)."""
    f = FEET[_foot_index(foot)]
    ev = sorted((e for e in events if e.foot == f), key=lambda e: e.t)
    out = []
    hs_idx = [i for i, e in enumerate(ev) if e.kind == HS]
    for a, b in zip(hs_idx[:-1], hs_idx[1:]):
        if any(e.kind == TO for e in ev[a + 1:b]):
            out.append((ev[a].t, ev[b].t))
    return out
