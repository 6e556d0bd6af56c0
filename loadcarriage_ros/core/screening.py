"""Screening of raw segment frames for jumps (marker swaps, mislabelled markers), before filtering.

A marker swap or a mislabelled marker makes a segment's endpoints jump: its length departs from
the segment's recent length, an endpoint moves faster than a body point can, or the segment
flips. Such a segment's endpoints in that frame are replaced by NaN (unseen), so the kinematics
fills them as a gap (up to ``max_gap`` frames) or marks the frames invalid; nothing is invented
and every rejection is counted per segment and per reason.

Rules, per segment and frame (each segment is screened on its own):
  * length jump: |L - L_ref| > max(length_tol_m, length_tol_frac * L_ref), with L_ref the median
    of the last ``history`` accepted lengths (no length test before ``min_history`` of them);
  * speed jump: an endpoint moved more than ``max_speed`` * (t - t_last) from its last accepted
    position (t_last: that segment's last accepted frame);
  * flip: the segment's angle turned by more than ``max_omega`` * (t - t_last) (a heel-toe or
    proximal-distal swap turns it by 180 deg while keeping its length).
The first frame of a segment is accepted as it is (nothing to compare with).

Streaming (``FrameScreen.step``) and batch (``screen_frames``) make the same decisions with the
same per-segment rule (``_SegmentScreen.accept``); batch first checks a whole segment at once
under the hypothesis that nothing is rejected and runs the rule frame by frame only for segments
where that check finds a suspect frame.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from .errors import ConfigError
from .types import SegmentFrames

REASONS = ("length", "speed", "flip")


def _median(values) -> float:
    s = sorted(values)
    n = len(s)
    return s[n // 2] if n % 2 else (s[n // 2 - 1] + s[n // 2]) / 2


class _SegmentScreen:
    """The rule for one segment (module docstring); state = its last accepted frame."""

    __slots__ = ("p", "lengths", "last", "rejected", "reasons", "_sorted")

    def __init__(self, params: "ScreenParams"):
        self.p = params
        self.lengths: deque = deque(maxlen=params.history)
        self._sorted: list[float] = []            # the same lengths, sorted (for the median)
        self.last: tuple | None = None            # (t, px, py, dx, dy, theta)
        self.rejected = 0
        self.reasons = dict.fromkeys(REASONS, 0)

    def accept(self, t: float, px: float, py: float, dx: float, dy: float) -> bool:
        if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(dx)
                and math.isfinite(dy)):
            return True                            # unseen stays unseen (not a rejection)
        p = self.p
        L = math.hypot(dx - px, dy - py)
        th = math.atan2(dy - py, dx - px)
        bad = None
        srt = self._sorted
        n = len(srt)
        if n >= p.min_history:
            ref = srt[n // 2] if n % 2 else (srt[n // 2 - 1] + srt[n // 2]) / 2   # _median
            if abs(L - ref) > max(p.length_tol_m, p.length_tol_frac * ref):
                bad = "length"
        if bad is None and self.last is not None:
            t0, px0, py0, dx0, dy0, th0 = self.last
            dt = t - t0
            reach = p.max_speed * dt
            if math.hypot(px - px0, py - py0) > reach or math.hypot(dx - dx0, dy - dy0) > reach:
                bad = "speed"
            elif abs((th - th0 + math.pi) % (2 * math.pi) - math.pi) > p.max_omega * dt:
                bad = "flip"
        if bad is not None:
            self.rejected += 1
            self.reasons[bad] += 1
            return False
        lengths = self.lengths
        if len(lengths) == lengths.maxlen:
            del srt[bisect.bisect_left(srt, lengths[0])]
        lengths.append(L)
        bisect.insort(srt, L)
        self.last = (t, px, py, dx, dy, th)
        return True

    def load_lengths(self, values) -> None:
        """Replace the recent accepted lengths (state restore, batch bring-up)."""
        self.lengths.clear()
        self.lengths.extend(values)
        self._sorted = sorted(self.lengths)


@dataclass(frozen=True)
class ScreenParams:
    """Parameters of the jump screen (module docstring), validated; the defaults live here."""

    length_tol_frac: float = 0.15
    length_tol_m: float = 0.03
    max_speed: float = 12.0
    max_omega: float = 40.0
    history: int = 31
    min_history: int = 5

    def __post_init__(self) -> None:
        for name in ("length_tol_frac", "length_tol_m", "max_speed", "max_omega"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                    and v > 0):
                raise ConfigError(f"screening: {name} = {v!r}, expected a number > 0")
            object.__setattr__(self, name, float(v))
        h, m = self.history, self.min_history
        if not (isinstance(h, int) and h >= 1 and isinstance(m, int) and 1 <= m <= h):
            raise ConfigError(f"screening: history {h!r} / min_history {m!r}, "
                              "expected integers with 1 <= min_history <= history")


@dataclass(frozen=True)
class RawFrame:
    """One raw frame, the screen's input: time, proximal (S, 2) and distal (S, 2) endpoints."""

    t: float
    proximal: np.ndarray
    distal: np.ndarray


@dataclass(frozen=True)
class SegmentScreenState:
    """One segment's screen state: recent accepted lengths, last accepted frame (t, px, py, dx,
    dy, theta), rejections in total and per reason."""

    lengths: tuple[float, ...] = ()
    last: tuple | None = None
    rejected: int = 0
    reasons: tuple[tuple[str, int], ...] = tuple((r, 0) for r in REASONS)


@dataclass(frozen=True)
class ScreenState:
    """State of the screen stage: one SegmentScreenState per segment."""

    segments: tuple[SegmentScreenState, ...]


class FrameScreen:
    """Streaming screen of S segments, the screening stage (core/stages.py):
    ``step(RawFrame)`` (or the older ``step(t, proximal (S,2), distal (S,2))``) returns
    (proximal, distal) copies with rejected segments NaN; ``flush()`` -> [] (nothing held);
    ``params`` (ScreenParams), ``state`` (ScreenState), ``from_state(params, state)``."""

    def __init__(self, n_segments: int, *, length_tol_frac: float = 0.15,
                 length_tol_m: float = 0.03, max_speed: float = 12.0, max_omega: float = 40.0,
                 history: int = 31, min_history: int = 5, params: ScreenParams | None = None):
        self.params = params if params is not None else ScreenParams(
            length_tol_frac, length_tol_m, max_speed, max_omega, history, min_history)
        self.S = int(n_segments)
        self.segments = [_SegmentScreen(self.params) for _ in range(self.S)]

    @classmethod
    def from_params(cls, n_segments: int, params: ScreenParams) -> "FrameScreen":
        return cls(n_segments, params=params)

    @property
    def state(self) -> ScreenState:
        return ScreenState(tuple(SegmentScreenState(tuple(sg.lengths), sg.last, sg.rejected,
                                                    tuple(sg.reasons.items()))
                                 for sg in self.segments))

    @classmethod
    def from_state(cls, params: ScreenParams, state: ScreenState) -> "FrameScreen":
        scr = cls(len(state.segments), params=params)
        for sg, st in zip(scr.segments, state.segments):
            sg.load_lengths(st.lengths)
            sg.last = st.last
            sg.rejected = st.rejected
            sg.reasons = dict(st.reasons)
        return scr

    def flush(self) -> list:
        """Nothing is held back: every step answers its own frame."""
        return []

    def step(self, t, proximal: np.ndarray | None = None, distal: np.ndarray | None = None):
        """Screen one frame: returns (proximal, distal) copies with rejected segments NaN."""
        if isinstance(t, RawFrame):
            t, proximal, distal = t.t, t.proximal, t.distal
        p = np.array(proximal, float, copy=True).reshape(self.S, 2)
        d = np.array(distal, float, copy=True).reshape(self.S, 2)
        pl, dl = p.tolist(), d.tolist()
        t = float(t)
        for i, seg in enumerate(self.segments):
            if not seg.accept(t, pl[i][0], pl[i][1], dl[i][0], dl[i][1]):
                p[i] = d[i] = np.nan
        return p, d

    @property
    def rejected(self) -> np.ndarray:
        """(S,) frames rejected per segment."""
        return np.array([s.rejected for s in self.segments], int)

    @property
    def reasons(self) -> dict[str, int]:
        return {r: sum(s.reasons[r] for s in self.segments) for r in REASONS}

    @property
    def total_rejected(self) -> int:
        return int(self.rejected.sum())


def _segment_is_clean(t, p, d, params) -> bool:
    """True if no frame of one segment breaks a rule when nothing before it was rejected (then
    the frame-by-frame rule accepts every frame, and the segment needs no further work)."""
    ok = np.isfinite(p).all(axis=1) & np.isfinite(d).all(axis=1)
    if not ok.all():
        return False                     # gaps change which frame is "last accepted"
    n = t.shape[0]
    v = d - p
    L = np.hypot(v[:, 0], v[:, 1])
    th = np.arctan2(v[:, 1], v[:, 0])
    dt = np.diff(t)
    reach = params.max_speed * dt
    if np.any(np.hypot(*np.diff(p, axis=0).T) > reach) or \
            np.any(np.hypot(*np.diff(d, axis=0).T) > reach):
        return False
    turn = np.abs((np.diff(th) + np.pi) % (2 * np.pi) - np.pi)
    if np.any(turn > params.max_omega * dt):
        return False
    h, m = params.history, params.min_history
    for k in range(m, min(h, n)):        # growing window at the start
        ref = _median(L[:k].tolist())
        if abs(L[k] - ref) > max(params.length_tol_m, params.length_tol_frac * ref):
            return False
    if n > h:
        win = np.lib.stride_tricks.sliding_window_view(L[:-1], h)     # windows before k = h..
        # the median lies between the window's min and max, so a frame within tol_m (or
        # frac * min) of both passes for sure: the exact median only for the other frames
        lo, hi = win.min(axis=1), win.max(axis=1)
        Lk = L[h:]
        sure = np.maximum(Lk - lo, hi - Lk) <= np.maximum(params.length_tol_m,
                                                           params.length_tol_frac * lo)
        if not sure.all():
            rest = ~sure
            ref = np.median(win[rest], axis=1)
            if np.any(np.abs(Lk[rest] - ref) > np.maximum(params.length_tol_m,
                                                          params.length_tol_frac * ref)):
                return False
    return True


def screen_frames(frames: SegmentFrames, **params) -> tuple[SegmentFrames, FrameScreen]:
    """Batch form: the same decisions as feeding every frame to one FrameScreen."""
    scr = FrameScreen(len(frames.names), **params)
    prox = frames.proximal.copy()
    dist = frames.distal.copy()
    t = np.asarray(frames.t, float)
    tl = t.tolist()
    for i, seg in enumerate(scr.segments):
        if _segment_is_clean(t, prox[:, i], dist[:, i], scr.params):
            seg.rejected = 0
            # bring the state to the end of the trial, as streaming would have
            n = len(tl)
            h = scr.params.history
            v = dist[:, i] - prox[:, i]
            seg.load_lengths(np.hypot(v[max(0, n - h):, 0], v[max(0, n - h):, 1]).tolist())
            seg.last = (tl[-1], *prox[-1, i].tolist(), *dist[-1, i].tolist(),
                        math.atan2(v[-1, 1], v[-1, 0]))
            continue
        pl, dl = prox[:, i].tolist(), dist[:, i].tolist()
        for k in range(len(tl)):
            if not seg.accept(tl[k], pl[k][0], pl[k][1], dl[k][0], dl[k][1]):
                prox[k, i] = dist[k, i] = np.nan
    return SegmentFrames(t=frames.t, names=frames.names, proximal=prox, distal=dist,
                         floor_y=frames.floor_y), scr
