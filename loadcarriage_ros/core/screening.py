"""Screening of raw segment frames for jumps (marker swaps, mislabelled markers), before filtering.

A marker swap or a mislabelled marker makes a segment's endpoints jump: its length departs from
the segment's recent length, an endpoint moves faster than a body point can, or the segment
flips. Such a segment's endpoints in that frame are replaced by NaN (unseen), so the kinematics
fills them as a gap (up to ``max_gap`` frames) or marks the frames invalid; nothing is invented
and every rejection is counted per segment and per reason.

Rules, per segment and frame (each segment is screened on its own):
  * length jump: |L - L_ref| > max(length_tol_m, length_tol_frac * L_ref), with
    L = sqrt(dx^2 + dy^2) the proximal-to-distal length and L_ref the median
    of the last ``history`` accepted lengths (no length test before ``min_history`` of them);
  * speed jump: an endpoint moved more than ``max_speed`` * (t - t_last) from its last accepted
    position (t_last: that segment's last accepted frame);
  * flip: the segment's angle turned by more than ``max_omega`` * (t - t_last) (a heel-toe or
    proximal-distal swap turns it by 180 deg while keeping its length).
The first frame of a segment is accepted as it is (nothing to compare with).

Streaming (``FrameScreen.step``) and batch (``screen_frames``) make the same decisions with the
same per-segment rule, one compiled kernel (``_accept`` inside ``_screen_rows``; core/_jit.py)
that the step runs on one frame and the batch on all frames at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._jit import kernel
from .errors import ConfigError
from .types import SegmentFrames

REASONS = ("length", "speed", "flip")


# ---------------------------------------------------------------- the rule, compiled
# The per-segment rule as one kernel (core/_jit.py) run by both the streaming step and the
# batch: the state of S segments lives in arrays, segment i's row of each.  Parameters in a flat
# array (slots below); the recent accepted lengths in a ring (fifo, oldest at head) and the same
# lengths sorted (for the median).
_Q_FRAC, _Q_TOLM, _Q_SPEED, _Q_OMEGA, _Q_MINH = range(5)
_TWO_PI = 2 * math.pi


_SURE = 1e-12        # relative margin of the sure-pass bounds below (far above their rounding)


@kernel
def _accept(par, t, px, py, dx, dy, fs, st, h):
    """The rule (module docstring) for one segment's frame: True = accepted (state updated),
    False = rejected (counted in st[3] and st[4..6] = length, speed, flip).  A frame with a
    non-finite endpoint is unseen: True, nothing changed.  The segment's state is its row of
    each state array (``_screen_rows``): fs (2 h + 5,) = [fifo (h) | sorted (h) | last (t, px,
    py, dx, dy)], st (7,) = [head, count, has_last, rejected, 3 reasons] (contiguous rows:
    plain offsets, no strided views).

    The speed and flip tests first try a cheap sufficient condition for a pass (squared
    distances against the squared reach; the turn bounded by (pi/2) |sin| when the directions
    are less than 90 deg apart), each with a margin of 1e-12 relative, and evaluate the rule's
    own expressions (hypot, the wrapped atan2 difference) only when that is inconclusive: the
    decisions are the rule's, exactly."""
    if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(dx)
            and math.isfinite(dy)):
        return True
    vx = dx - px
    vy = dy - py
    L = math.sqrt(vx * vx + vy * vy)
    bad = 0
    n = st[1]
    q0 = 2 * h                          # the last accepted frame's slots
    if n >= par[_Q_MINH]:
        m = n >> 1                      # shifts and compares here, no integer division (slow)
        ref = fs[h + m] if n & 1 else (fs[h + m - 1] + fs[h + m]) / 2        # median
        tol = par[_Q_FRAC] * ref
        if abs(L - ref) > (par[_Q_TOLM] if par[_Q_TOLM] >= tol else tol):
            bad = 1
    if bad == 0 and st[2]:
        dt = t - fs[q0]
        reach = par[_Q_SPEED] * dt
        r2 = reach * reach * (1.0 - _SURE)
        ex, ey = px - fs[q0 + 1], py - fs[q0 + 2]
        fx, fy = dx - fs[q0 + 3], dy - fs[q0 + 4]
        if not (ex * ex + ey * ey < r2 and fx * fx + fy * fy < r2):
            if math.hypot(ex, ey) > reach or math.hypot(fx, fy) > reach:
                bad = 2
        if bad == 0:
            lim = par[_Q_OMEGA] * dt
            wx, wy = fs[q0 + 3] - fs[q0 + 1], fs[q0 + 4] - fs[q0 + 2]    # last direction
            dot = wx * vx + wy * vy
            cross = wx * vy - wy * vx
            ll = math.sqrt(wx * wx + wy * wy) * L
            # for a turn phi < 90 deg, phi <= (pi / 2) sin(phi) = (pi / 2) |cross| / (L L0)
            if not (dot > 0.0 and 0.5 * math.pi * abs(cross) < lim * ll * (1.0 - _SURE)):
                th = math.atan2(vy, vx)
                th0 = math.atan2(wy, wx)                 # = the last accepted frame's angle
                if abs((th - th0 + math.pi) % _TWO_PI - math.pi) > lim:
                    bad = 3
    if bad != 0:
        st[3] += 1
        st[3 + bad] += 1
        return False
    hd = st[0]
    if n == h:                      # the oldest length leaves, L enters: one sorted move
        old = fs[hd]
        jo = 0                      # the (first) slot holding ``old`` (bisect_left) and the
        c = 0                       # count of lengths <= L, by counting (no unpredictable
        for j in range(n):          # branches; the sorted contents are the same either way)
            v = fs[h + j]
            if v < old:
                jo += 1
            if v <= L:
                c += 1
        if L >= old:                # insort right of equal values: slots jo+1..c-1 move down
            for j in range(jo, c - 1):
                fs[h + j] = fs[h + j + 1]
            j = c - 1
        else:                       # slots c..jo-1 move up
            for j in range(jo, c, -1):
                fs[h + j] = fs[h + j - 1]
            j = c
        fs[h + j] = L
        fs[hd] = L
        st[0] = hd + 1 if hd + 1 < h else 0
    else:
        q = hd + n
        fs[q if q < h else q - h] = L
        j = n
        while j > 0 and fs[h + j - 1] > L:      # insort (right of equal values)
            fs[h + j] = fs[h + j - 1]
            j -= 1
        fs[h + j] = L
        st[1] = n + 1
    fs[q0] = t
    fs[q0 + 1] = px
    fs[q0 + 2] = py
    fs[q0 + 3] = dx
    fs[q0 + 4] = dy
    st[2] = 1
    return True


@kernel
def _screen_rows(par, t, prox, dist, fstate, istate):
    """Screen frames t[k], prox[k], dist[k] (N, S, 2) in order, every segment; rejected
    segment-frames set to NaN in place.  One row (N = 1) is the streaming step.  The state of
    the S segments is two arrays (few arguments: each costs at the call), segment i's row of
    each: fstate (S, 2 h + 5) = [fifo (h) | sorted (h) | last (t, px, py, dx, dy)] and
    istate (S, 7) = [head, count, has_last, rejected, 3 reasons]."""
    h = (fstate.shape[1] - 5) >> 1
    S = prox.shape[1]
    for k in range(t.shape[0]):          # frame by frame: the S segments' state stays in cache
        for i in range(S):
            if not _accept(par, t[k], prox[k, i, 0], prox[k, i, 1], dist[k, i, 0],
                           dist[k, i, 1], fstate[i], istate[i], h):
                prox[k, i, 0] = prox[k, i, 1] = math.nan
                dist[k, i, 0] = dist[k, i, 1] = math.nan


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
    ``params`` (ScreenParams), ``state`` (ScreenState), ``from_state(params, state)``.
    The rule runs in the compiled kernel ``_screen_rows`` (compiled at construction)."""

    def __init__(self, n_segments: int, *, length_tol_frac: float = 0.15,
                 length_tol_m: float = 0.03, max_speed: float = 12.0, max_omega: float = 40.0,
                 history: int = 31, min_history: int = 5, params: ScreenParams | None = None):
        self.params = params if params is not None else ScreenParams(
            length_tol_frac, length_tol_m, max_speed, max_omega, history, min_history)
        p = self.params
        self.S = S = int(n_segments)
        self._par = np.array([p.length_tol_frac, p.length_tol_m, p.max_speed, p.max_omega,
                              p.min_history], float)
        h = p.history
        self._fs = np.zeros((S, 2 * h + 5))          # the kernel's state (``_screen_rows``)
        self._is = np.zeros((S, 4 + len(REASONS)), np.int64)
        self._fifo = self._fs[:, :h]                 # recent accepted lengths, ring
        self._srt = self._fs[:, h:2 * h]             # the same lengths sorted (first _cnt)
        self._last = self._fs[:, 2 * h:]             # last accepted (t, px, py, dx, dy)
        self._head = self._is[:, 0]                  # the ring's oldest entry
        self._cnt = self._is[:, 1]                   # how many lengths it holds
        self._has_last = self._is[:, 2]
        self._rej = self._is[:, 3]
        self._reasons = self._is[:, 4:]
        self._t1 = np.zeros(1)                       # the step's time, as the kernel takes it
        self._warm()

    def _state_arrays(self) -> tuple:
        return self._fs, self._is

    def _warm(self) -> None:
        """Compile (or load from numba's cache) the kernel on a dummy screen of one segment."""
        _screen_rows(self._par, np.zeros(1), np.zeros((1, 1, 2)), np.ones((1, 1, 2)),
                     np.zeros((1, self._fs.shape[1])), np.zeros((1, self._is.shape[1]), np.int64))

    @classmethod
    def from_params(cls, n_segments: int, params: ScreenParams) -> "FrameScreen":
        return cls(n_segments, params=params)

    def _segment_state(self, i: int) -> SegmentScreenState:
        n, h0, h = int(self._cnt[i]), int(self._head[i]), self.params.history
        lengths = tuple(float(self._fifo[i, (h0 + j) % h]) for j in range(n))
        last = None
        if self._has_last[i]:
            t, px, py, dx, dy = self._last[i].tolist()
            last = (t, px, py, dx, dy, math.atan2(dy - py, dx - px))
        return SegmentScreenState(lengths, last, int(self._rej[i]),
                                  tuple(zip(REASONS, self._reasons[i].tolist())))

    @property
    def state(self) -> ScreenState:
        return ScreenState(tuple(self._segment_state(i) for i in range(self.S)))

    @classmethod
    def from_state(cls, params: ScreenParams, state: ScreenState) -> "FrameScreen":
        scr = cls(len(state.segments), params=params)
        for i, st in enumerate(state.segments):
            lengths = list(st.lengths)[-params.history:]
            n = len(lengths)
            scr._fifo[i, :n] = lengths
            scr._srt[i, :n] = sorted(lengths)
            scr._cnt[i] = n
            if st.last is not None:
                scr._last[i] = st.last[:5]     # its theta follows from the endpoints
                scr._has_last[i] = 1
            scr._rej[i] = st.rejected
            counts = dict(st.reasons)
            scr._reasons[i] = [counts.get(r, 0) for r in REASONS]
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
        self._t1[0] = t
        _screen_rows(self._par, self._t1, p[None], d[None], self._fs, self._is)
        return p, d

    @property
    def rejected(self) -> np.ndarray:
        """(S,) frames rejected per segment."""
        return self._rej.astype(int)

    @property
    def reasons(self) -> dict[str, int]:
        return {r: int(self._reasons[:, j].sum()) for j, r in enumerate(REASONS)}

    @property
    def total_rejected(self) -> int:
        return int(self._rej.sum())


def screen_frames(frames: SegmentFrames, **params) -> tuple[SegmentFrames, FrameScreen]:
    """Batch form: the same decisions as feeding every frame to one FrameScreen (the same
    kernel, ``_screen_rows``, over all frames at once)."""
    scr = FrameScreen(len(frames.names), **params)
    prox = np.array(frames.proximal, float, order="C", copy=True)
    dist = np.array(frames.distal, float, order="C", copy=True)
    t = np.ascontiguousarray(frames.t, dtype=float)
    _screen_rows(scr._par, t, prox, dist, *scr._state_arrays())
    return SegmentFrames(t=frames.t, names=frames.names, proximal=prox, distal=dist,
                         floor_y=frames.floor_y), scr
