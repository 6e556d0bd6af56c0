"""Segment kinematics: gap filling, Butterworth low-pass, derivatives; batch and fixed-lag streaming.

This is the paper's kinematic pre-processing (MODEL.md, "Experiment": gaps up to 15 frames filled,
4th-order Butterworth low-pass at 6 Hz) followed by the derivatives the inverse dynamics (eqs 1a,
1b) needs: segment COM position, velocity, acceleration, and segment angle, angular velocity and
angular acceleration.

Pipeline, identical in batch and streaming (every step below is a documented, counted treatment):

1. **Time base.** Frames sit on a uniform grid of period ``dt = 1/rate``. An interval that is
   ``m * dt`` (within ``time_tol * dt``) means ``m - 1`` dropped frames: they are inserted as
   unseen (NaN) frames, at most ``max_gap + 2`` of them (more makes no difference: the gap is too
   long anyway). An interval that is not close to a multiple of ``dt`` is refused (DataError).
   Streaming also drops and counts duplicate (interval < ``time_tol * dt``) and out-of-order
   stamps; batch input cannot have them (``SegmentFrames`` refuses them).
2. **Gap filling**, per coordinate (x or y of one endpoint of one segment): an interior gap of at
   most ``max_gap`` frames is filled by a **cubic Hermite** curve between the last sample before
   and the first sample after the gap. Its end slopes are one-sided differences with the next
   measured sample outwards (``x[g-1]-x[g-2]`` and ``x[e+1]-x[e]``), or the secant across the gap
   when that neighbour is not measured. A gap longer than ``max_gap``, or one at the start or end
   of the data (leading/trailing: never extrapolated), is not filled: every frame in it is
   ``valid=False``, and the gap is reported (segment, endpoint, coordinate, frames). This rule
   is local (it needs one measured sample after the gap), so streaming can apply it exactly.
3. **Runs.** Maximal stretches of valid frames are filtered independently (a long gap restarts
   the filter, so it never corrupts later frames). Runs shorter than ``min_run`` (3) frames are
   marked invalid (the 5-point derivative stencil needs them).
4. **Zero-phase Butterworth** (``order`` 4, ``cutoff_hz`` 6) of the endpoint coordinates of a run,
   forward then backward (``filtfilt``); the cutoff is that of the single-pass design, so the
   zero-phase gain is ``|H(f)|^2`` (0.5 at the cutoff). Edge treatment as scipy's
   ``filtfilt(padtype='odd')``: each end is extended by ``P = min(padlen, n - 1)`` samples of odd
   reflection about the end sample, and each pass starts from the filter's steady state for its
   first sample. ``padlen`` defaults to :func:`edge_frames` (the frames for the slowest filter pole
   to decay to 1 %: 21 at 60 Hz, 39 at 120 Hz for 6 Hz); the same number of frames at each run
   end is flagged less trustworthy in the report (``KinematicsReport.edge``).
5. **Derived quantities** from the filtered endpoints p, d of each segment: COM
   ``c = p + f (d - p)`` (f = ``com_fraction``, Table 1 COM %), angle ``atan2(d - p)`` unwrapped
   along the run (starting on the principal branch at the first frame the run emits), and first and
   second derivatives by **5-point central differences** (4th-order accurate) on the filtered,
   padded signal, e.g. ``v_j = (x_{j-2} - 8 x_{j-1} + 8 x_{j+1} - x_{j+2}) / (12 dt)``; at the run
   ends the stencil reaches into the filtered padding, exactly as filtfilt produces it.

**Fixed-lag streaming** (:class:`FixedLagKinematics`): when grid frame k arrives, the state of
frame ``j = k - L`` is emitted, and it is *exactly* the zero-phase result of step 4-5 applied to the
run truncated at the newest resolved frame m (normally m = k). The forward IIR pass is carried
frame by frame (exact: it equals the batch forward pass, start padding included, once the run has
``P + 1`` frames; before that the short run is recomputed from scratch); each emission extends the
run end by its odd-reflection pad, runs the forward filter through the pad, and runs the backward
pass from the pad end (steady-state start) down to ``j - 2``. The only difference from the
whole-trial result is the end effect of the truncation, which decays like the filter's impulse
response as L grows (see test_kinematics for measured values). Frames whose gap is still open when
they fall due (possible only when ``L <= max_gap``) are emitted ``valid=False`` and counted
(``stats['late']``); the filter still uses them once the gap is filled. ``segment_states(...,
lag=L)`` equals this very class fed frame by frame (the last L frames from its flush, the
complete-run result) to the last bit.

**The fixed-lag emission as a linear map** (:class:`LagMap`). All of the above is linear in the
run's data: far enough from a run start, the five filtered values around the frame emitted at
the lag are one fixed (Ly + Lx, 5) matrix applied to the last ``Ly = max(L + 3, order)`` forward
outputs and the last ``Lx = max(Q + 1, order)`` raw samples (the forward state after the newest
sample being itself a combination of its last ``order`` inputs and outputs; Q the end pad's
length, P, or ``end_pad_factor`` x P for the longer reflection of core/estimators.py), the same
for every coordinate. The stream evaluates it once per frame, together with the forward filter
step, the 5-point derivatives and the angle unwrapping, in one compiled call (:func:`_lag_step`,
core/_jit.py; ring buffers of the map's inputs); ``segment_states(lag=L)`` on a trial with every
coordinate measured and no dropped frame evaluates it over all sliding windows at once
(:func:`_lag_rows`; the first frames, before the map applies, and the flushed last L frames
through the class itself), with the same kernels (sums in the order written, fastmath off) on
both sides so the numbers are the same to the bit; other trials step the class. Angles are unwrapped
by whole turns, ``angle = raw + 2 pi n`` with n advanced by ``round((previous raw - raw) / 2 pi)``
per emitted frame (exact integers, so the batch continues the stream's count with a cumulative
sum).

**Other estimators.** ``FixedLagKinematics(..., estimator='kalman' | 'predictive')`` keeps steps
1-3 and replaces the filter stage (steps 4-5) by a fixed-lag Kalman/RTS smoother or by the
Butterworth with a stride-matched end extension (core/estimators.py documents both).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import butter, lfilter, lfilter_zi

from ._jit import kernel
from .errors import ConfigError, DataError
from .screening import RawFrame
from .stages import AttrState, capture_attrs, restore_attrs
from .types import SEGMENTS, SegmentFrames, SegmentStates

__all__ = [
    "KinematicsParams", "KinematicsState", "KinematicsStage",
    "Gap", "KinematicsReport", "FixedLagKinematics", "LagMap", "butter_coefficients",
    "edge_frames",
    "zero_phase_filter", "fill_gaps", "segment_states", "estimate_rate",
]

_ENDPOINTS = ("proximal", "distal")
_AXES = ("x", "y")


# ----------------------------------------------------------------------------- stage protocol
@dataclass(frozen=True)
class KinematicsParams:
    """Parameters of the kinematics stage (core/stages.py protocol); the defaults live here
    (config/pipeline.yaml's kinematics section and ``FixedLagKinematics`` read them): the stream
    (segment COM fractions, frame rate, names, floor height) and the treatment (module docstring:
    Butterworth ``order`` at ``cutoff_hz``, gaps up to ``max_gap`` frames, ``lag_frames`` of
    fixed lag, odd-reflection ``padlen`` (None = ``edge_frames``), ``min_run``, the time-base
    tolerance, the filter stage ``estimator`` and its parameters, core/estimators.py).
    Validated when the stage is built (``FixedLagKinematics``'s checks)."""

    com_fraction: tuple
    rate_hz: float
    names: tuple
    floor_y: float = 0.0
    cutoff_hz: float = 6.0
    order: int = 4
    lag_frames: int | None = 12
    max_gap: int = 15
    padlen: int | None = None
    min_run: int = 3
    time_tol: float = 0.25
    estimator: str = "kalman"
    estimator_params: tuple = ()          # (key, value) pairs

    def __post_init__(self) -> None:
        object.__setattr__(self, "com_fraction",
                           tuple(float(v) for v in np.asarray(self.com_fraction, float).ravel()))
        object.__setattr__(self, "names", tuple(self.names))
        ep = self.estimator_params
        items = ep.items() if hasattr(ep, "items") else (ep or ())
        object.__setattr__(self, "estimator_params", tuple(sorted(dict(items).items())))


@dataclass(frozen=True, eq=False)
class KinematicsState(AttrState):
    """State of the kinematics stage: the time base, the per-frame records of the gap stage, the
    open filter run and the counters of a ``FixedLagKinematics`` (a generic snapshot, deep copies
    of its mutable attributes: core/stages.py ``AttrState``)."""


_KP = KinematicsParams     # the defaults FixedLagKinematics's signature reads


def _rows(states: SegmentStates | None) -> list[SegmentStates]:
    """The N = 1 rows of an emission (N > 1 only right after dropped frames)."""
    if states is None:
        return []
    n = len(states)
    return [states] if n == 1 else [states.take(slice(i, i + 1)) for i in range(n)]


class KinematicsStage:
    """The kinematics stage (core/stages.py) around a :class:`FixedLagKinematics`:
    ``step(RawFrame)`` returns the N = 1 SegmentStates that fell due (usually one, the frame
    ``lag_frames`` back; none while the lag fills, several after dropped frames); ``flush()``
    the held frames' rows; ``state`` (KinematicsState) / ``from_state(params, state)``.
    ``segment_states(..., lag=L)`` is its batch kernel (the same class run over a trial)."""

    #: FixedLagKinematics attributes built from the params alone (not snapshotted)
    _SHARED = ("estimator", "estimator_params", "com_fraction", "S", "C", "rate_hz", "dt",
               "cutoff_hz", "order", "lag", "max_gap", "min_run", "time_tol", "floor_y", "b",
               "a", "edge_frames", "padlen", "names", "_keep")

    def __init__(self, params: KinematicsParams):
        self.params = params
        self.kin = FixedLagKinematics(
            params.com_fraction, params.rate_hz, params.cutoff_hz, params.order,
            lag_frames=params.lag_frames, max_gap=params.max_gap, names=params.names,
            floor_y=params.floor_y, padlen=params.padlen, min_run=params.min_run,
            time_tol=params.time_tol, estimator=params.estimator,
            estimator_params=dict(params.estimator_params))

    from_params = classmethod(lambda cls, params: cls(params))

    @property
    def state(self) -> KinematicsState:
        return KinematicsState(capture_attrs(self.kin, self._SHARED))

    @classmethod
    def from_state(cls, params: KinematicsParams, state: KinematicsState) -> "KinematicsStage":
        stage = cls(params)
        restore_attrs(stage.kin, state)
        return stage

    def step(self, x: RawFrame) -> list[SegmentStates]:
        return _rows(self.kin.step(x.t, x.proximal, x.distal))

    def flush(self) -> list[SegmentStates]:
        return _rows(self.kin.flush())

    @property
    def names(self) -> tuple:
        return self.kin.names

    @property
    def stats(self) -> dict:
        return self.kin.stats

    @property
    def gaps(self) -> list:
        return self.kin.gaps


# ----------------------------------------------------------------------------- filter design
def _check_filter(rate_hz: float, cutoff_hz: float, order: int) -> None:
    if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
        raise ConfigError(f"kinematics: rate_hz={rate_hz!r}, expected a positive frame rate")
    if not (isinstance(cutoff_hz, (int, float)) and 0 < cutoff_hz < rate_hz / 2):
        raise ConfigError(f"kinematics: cutoff_hz={cutoff_hz!r}, expected 0 < cutoff < "
                          f"Nyquist = {rate_hz / 2:g} Hz")
    if not (isinstance(order, (int, np.integer)) and 1 <= order <= 10):
        raise ConfigError(f"kinematics: order={order!r}, expected an integer 1..10")


def butter_coefficients(rate_hz: float, cutoff_hz: float = 6.0, order: int = 4):
    """Digital Butterworth low-pass (b, a), bilinear design, -3 dB at ``cutoff_hz`` per pass.

    The paper's 4th-order, 6 Hz low-pass (MODEL.md, Experiment). Applied forward and backward the
    gain is ``|H|^2 = 1 / (1 + (tan(pi f/rate) / tan(pi fc/rate))^(2 order))``.
    """
    _check_filter(rate_hz, cutoff_hz, order)
    b, a = butter(int(order), cutoff_hz / (rate_hz / 2.0))
    return np.asarray(b, float), np.asarray(a, float)


def edge_frames(rate_hz: float, cutoff_hz: float = 6.0, order: int = 4, tol: float = 0.01) -> int:
    """Frames for the filter's slowest pole to decay to ``tol``: how far edge effects reach.

    Used as the default odd-reflection pad length and as the width of the less-trustworthy band at
    each run end (21 frames at 60 Hz, 39 at 120 Hz for the paper's 6 Hz, 4th order).
    """
    _, a = butter_coefficients(rate_hz, cutoff_hz, order)
    r = float(np.max(np.abs(np.roots(a))))
    return int(math.ceil(math.log(tol) / math.log(r)))


def _odd_pad_start(x: np.ndarray, p: int) -> np.ndarray:
    return 2.0 * x[0] - x[p:0:-1]


def _odd_pad_end(x: np.ndarray, p: int) -> np.ndarray:
    return 2.0 * x[-1] - x[-2:-p - 2:-1]


def zero_phase_filter(x: np.ndarray, b: np.ndarray, a: np.ndarray, padlen: int,
                      keep_pad: bool = False, zi: np.ndarray | None = None) -> np.ndarray:
    """Forward-backward filtering of ``x`` (n, C) along axis 0, odd-reflection padding.

    Same result as ``scipy.signal.filtfilt(b, a, x, axis=0, padtype='odd', padlen=P)`` with
    ``P = min(padlen, n - 1)``; with ``keep_pad`` the (n + 2P, C) padded output is returned (the
    derivative stencil reaches into it at the run ends). ``zi``: ``lfilter_zi(b, a)`` when the
    caller holds it (a stream calls this once a frame until its run is committed; solving it
    again each call was ~0.25 ms a frame of a Butterworth stream's first frames).
    """
    x = np.asarray(x, float)
    n = x.shape[0]
    p = min(int(padlen), n - 1)
    if zi is None:
        zi = lfilter_zi(b, a)
    if p > 0:
        ext = np.concatenate([_odd_pad_start(x, p), x, _odd_pad_end(x, p)], axis=0)
    else:
        ext = x.copy()
    # both passes over all coordinates at once, each a contiguous row of the transposed array
    # (the same per-sample recursion as along axis 0, so the same numbers, without the strided
    # access of filtering a (n, C) array down its columns)
    et = np.ascontiguousarray(ext.T if ext.ndim > 1 else ext)
    yf, _ = lfilter(b, a, et, axis=-1, zi=zi * et[..., :1])
    yf = np.ascontiguousarray(yf[..., ::-1])
    yb, _ = lfilter(b, a, yf, axis=-1, zi=zi * yf[..., :1])
    y = yb[..., ::-1]
    y = y.T if y.ndim > 1 else y
    return y if keep_pad else y[p:p + n]


# ----------------------------------------------------------------------------- gap filling
@dataclass
class Gap:
    """One unfilled gap of one coordinate: frames ``first..last`` (grid frame indices) of
    ``segment``'s ``endpoint`` coordinate ``axis``; ``kind`` is 'long', 'leading' or 'trailing'."""

    segment: str
    endpoint: str
    axis: str
    first: int
    last: int
    kind: str

    @property
    def length(self) -> int:
        return self.last - self.first + 1

    def __str__(self) -> str:
        return (f"{self.segment}.{self.endpoint}.{self.axis}: {self.kind} gap of {self.length} "
                f"frames ({self.first}..{self.last})")


def _coord_label(c: int, names: tuple[str, ...]):
    s = len(names)
    ep, rest = divmod(c, 2 * s)
    seg, ax = divmod(rest, 2)
    return names[seg], _ENDPOINTS[ep], _AXES[ax]


@kernel
def _hermite_into(p0, p1, m0, m1, h, out):
    """Cubic Hermite values at 1..h-1 frames after p0 into ``out[:h - 1]`` (p1 is h frames after
    p0; slopes m0, m1 per frame): the basis h00 = 2s^3 - 3s^2 + 1, h10 = s^3 - 2s^2 + s,
    h01 = -2s^3 + 3s^2, h11 = s^3 - s^2 at s = i / h (module docstring, step 2). s^2 and s^3
    as products, so the compiled kernel and plain Python give the same bits (numpy's ``s ** 3``
    may take a SIMD pow that differs from libm's by an ulp)."""
    for i in range(1, h):
        s = i / h
        s2 = s * s
        s3 = s2 * s
        h00 = 2.0 * s3 - 3.0 * s2 + 1.0
        h10 = s3 - 2.0 * s2 + s
        h01 = -2.0 * s3 + 3.0 * s2
        h11 = s3 - s2
        out[i - 1] = h00 * p0 + h10 * h * m0 + h01 * p1 + h11 * h * m1


def _hermite(p0: float, p1: float, m0: float, m1: float, h: int) -> np.ndarray:
    """Cubic Hermite values at 1..h-1 frames after p0 (p1 is h frames after p0; slopes per frame):
    :func:`_hermite_into`, the rule the batch (:func:`fill_gaps`) and the stream share."""
    out = np.empty(max(int(h) - 1, 0))
    _hermite_into(float(p0), float(p1), float(m0), float(m1), int(h), out)
    return out


@kernel
def _arrive_coords(X, ST, lo, k, meas, closing, gap_start, long_, long_start, new_long, ended,
                   last_val, last_idx, prev_meas, prev_val, m0, max_gap, fill):
    """The gap stage of frame k for every coordinate (module docstring, step 2), in place.

    X (n, C) values and ST (n, C) status codes (0 measured, 1 filled, 2 bad, 3 pending) of grid
    frames lo..k (row n - 1 = frame k, NaN where not measured; lo at or before the frame before
    every open gap); the per-coordinate gap state (``FixedLagKinematics``' arrays of the same
    names, without the underscore). Per coordinate, in this order: an open gap whose closing
    sample came last frame is filled by :func:`_hermite_into` (its right slope from this
    sample, or the secant when this one is missing too); a measured sample ends a long gap
    (``ended[c]`` = its first frame, else -1), arms the closing of an open gap and becomes the
    last value; a missing one extends a long gap (bad), starts a leading gap (``new_long[c]`` =
    1) or a short one (its left slope from the two samples before, if both measured), and a
    short gap longer than ``max_gap`` becomes long (``new_long[c]`` = 2, all its frames bad).
    ``fill``: scratch of at least ``max_gap`` values."""
    n, C = X.shape
    r = n - 1
    for c in range(C):
        new_long[c] = 0
        ended[c] = -1
        v = X[r, c]
        measured = meas[c]
        if closing[c] >= 0:                 # an open gap waits for this sample's slope
            e = closing[c]
            g = gap_start[c]
            p0 = X[g - 1 - lo, c]
            p1 = X[e - lo, c]
            h = e - (g - 1)
            sec = (p1 - p0) / h
            a = m0[c] if math.isfinite(m0[c]) else sec
            b = (v - p1) if measured else sec
            _hermite_into(p0, p1, a, b, h, fill)
            for i in range(g, e):
                X[i - lo, c] = fill[i - g]
                ST[i - lo, c] = 1
            gap_start[c] = -1
            closing[c] = -1
        if measured:
            if long_[c]:
                ended[c] = long_start[c]
                long_[c] = False
                long_start[c] = -1
            if gap_start[c] >= 0:
                closing[c] = k              # fill when the next frame arrives
            prev_meas[c] = last_idx[c] == k - 1
            prev_val[c] = last_val[c]
            last_val[c] = v
            last_idx[c] = k
            continue
        if long_[c]:
            ST[r, c] = 2
            continue
        if last_idx[c] < 0:                 # never seen since the start: leading gap
            long_[c] = True
            long_start[c] = k
            new_long[c] = 1
            ST[r, c] = 2
            continue
        if gap_start[c] < 0:                # a new gap; left slope if x[g-2] was measured
            gap_start[c] = k
            m0[c] = (last_val[c] - prev_val[c]) if prev_meas[c] else np.nan
        if k - gap_start[c] + 1 > max_gap:  # too long: every frame of it is bad
            g = gap_start[c]
            gap_start[c] = -1
            long_[c] = True
            long_start[c] = g
            new_long[c] = 2
            for i in range(g, k + 1):
                ST[i - lo, c] = 2


def fill_gaps(x: np.ndarray, max_gap: int = 15):
    """Fill interior gaps of at most ``max_gap`` frames in each column of ``x`` (n, C).

    Cubic Hermite rule of the module docstring (step 2). Returns ``(filled, was_filled, bad,
    gaps)``: the filled array (NaN where not filled), a bool mask of the filled entries, a bool
    mask of entries in unfilled gaps, and a list of ``(column, first, last, kind)`` per unfilled gap.
    """
    x = np.asarray(x, float)
    n, ncol = x.shape
    out = x.copy()
    was_filled = np.zeros_like(x, dtype=bool)
    bad = np.zeros_like(x, dtype=bool)
    gaps = []
    for c in range(ncol):
        col = x[:, c]
        meas = np.isfinite(col)
        if meas.all():
            continue
        d = np.diff(np.concatenate([[0], (~meas).astype(np.int8), [0]]))
        starts = np.flatnonzero(d == 1)
        ends = np.flatnonzero(d == -1)  # first measured frame after the gap (or n)
        for g, e in zip(starts, ends):
            if g == 0:
                kind = "leading"
            elif e == n:
                kind = "trailing"
            elif e - g > max_gap:
                kind = "long"
            else:
                p0, p1 = col[g - 1], col[e]
                h = e - (g - 1)
                sec = (p1 - p0) / h
                m0 = p0 - col[g - 2] if g >= 2 and meas[g - 2] else sec
                m1 = col[e + 1] - p1 if e + 1 < n and meas[e + 1] else sec
                out[g:e, c] = _hermite(p0, p1, m0, m1, h)
                was_filled[g:e, c] = True
                continue
            bad[g:e, c] = True
            gaps.append((c, int(g), int(e - 1), kind))
    return out, was_filled, bad, gaps


# ----------------------------------------------------------------------------- time base
def estimate_rate(t: np.ndarray) -> float:
    """Frame rate from time stamps: median interval, refined over the whole trial.

    Each interval counts as ``round(dt / median)`` frames and the rate is the number of frames over
    the elapsed time, so stamps rounded to the millisecond (0.016/0.017 s at 60 Hz) give 60 Hz.
    """
    t = np.asarray(t, float)
    if t.shape[0] < 2:
        raise DataError("kinematics: need at least 2 frames to estimate the frame rate")
    dt = np.diff(t)
    med = float(np.median(dt))
    if not med > 0:
        raise DataError("kinematics: time stamps do not increase")
    m = np.maximum(np.round(dt / med), 1)
    return float(m.sum() / (t[-1] - t[0]))


def _grid_steps(dt: float, period: float, time_tol: float, max_gap: int, where: str) -> int:
    """Grid frames advanced by an interval dt (>= 1), or raise DataError when off-grid."""
    m = int(round(dt / period))
    if m < 1 or abs(dt - m * period) > time_tol * period:
        raise DataError(f"{where}: frame interval {dt:.6g} s is not a multiple of the frame period "
                        f"{period:.6g} s (tolerance {time_tol:g} periods); resample the data or "
                        f"give the right rate_hz")
    return min(m, max_gap + 3)


# ----------------------------------------------------------------------------- report
@dataclass
class KinematicsReport:
    """What the kinematics did to a trial (all counts in frames unless stated)."""

    rate_hz: float
    cutoff_hz: float
    order: int
    padlen: int
    edge_frames: int
    lag: int | None
    max_gap: int
    n_frames: int
    n_invalid: int
    n_filled_coords: int
    gaps: list = field(default_factory=list)
    edge: np.ndarray | None = None
    stats: dict = field(default_factory=dict)

    def summary(self) -> str:
        lines = [f"{self.n_frames} frames at {self.rate_hz:.4g} Hz, Butterworth order {self.order} "
                 f"at {self.cutoff_hz:g} Hz, pad {self.padlen}, lag {self.lag}: "
                 f"{self.n_invalid} invalid frames, {self.n_filled_coords} coordinates gap-filled"]
        lines += [f"  {g}" for g in self.gaps]
        return "\n".join(lines)


# ----------------------------------------------------------------------------- derivatives
_D1 = np.array([1.0, -8.0, 0.0, 8.0, -1.0]) / 12.0
_D2 = np.array([-1.0, 16.0, -30.0, 16.0, -1.0]) / 12.0


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _derive(win: np.ndarray, com_fraction: np.ndarray, dt: float):
    """Kinematics at the centres of 5-point windows.

    win: (M + 4, C) filtered coordinates of consecutive frames; returns per centre frame (M of
    them) proximal, distal, com, com_vel, com_acc (M, S, 2) and raw angle, omega, alpha (M, S)
    (views of one (M, 13 S) block). Computed by the compiled :func:`_derive_span`: per frame the
    operations of :func:`_derive_row` (COM, 5-point stencils summed in order, angles unwrapped
    about the centre sample), so a frame's numbers do not depend on how many are computed.
    """
    win = np.ascontiguousarray(win, dtype=float)
    if win.ndim != 2:
        raise ValueError(f"_derive: windows of shape {win.shape}, expected (M + 4, C)")
    s = win.shape[1] // 4
    out = np.empty((win.shape[0] - 4, 13 * s))
    _derive_span(win, np.repeat(np.asarray(com_fraction, float), 2), _stencils(dt), out)
    return _split_rows(out, s)


@functools.lru_cache(maxsize=16)
def _stencils(dt: float) -> np.ndarray:
    """The first- and second-derivative 5-point stencils over dt, as (5, 2) columns (shared:
    never written; left writeable because numba types read-only arrays apart, and a kernel
    compiled for one would compile again for the other on a live frame)."""
    return np.stack([_D1 / dt, _D2 / dt ** 2], axis=1)


def _derive5(win: np.ndarray, com_fraction: np.ndarray, dt: float, f2=None):
    """:func:`_derive` of one 5-point window per frame, win (B, 5, C) -> per frame (B, ...):
    the same quantities (COM = p + f (d - p), 5-point first and second derivatives, angles
    unwrapped about the centre sample) by the compiled row kernel :func:`_derive_row`, the one
    the streaming LagMap step (B = 1) and the batch over all frames run, so a frame's numbers do
    not depend on B. ``f2``: the COM fractions repeated per coordinate (x, y of each segment),
    when the caller keeps them."""
    win = np.ascontiguousarray(win, dtype=float)
    B, C = win.shape[0], win.shape[-1]
    f2 = np.repeat(np.asarray(com_fraction, float), 2) if f2 is None else f2
    out = np.empty((B, 13 * (C // 4)))
    _derive_rows(win, f2, _stencils(dt), out)
    return _split_rows(out, C // 4)


def _split_rows(out: np.ndarray, s: int):
    """The (B, 13 S) rows of :func:`_derive_row` as (prox, dist, com, com_vel, com_acc (B, S, 2),
    angle, omega, alpha (B, S)) views."""
    B = out.shape[0]
    v = [out[:, 2 * s * i:2 * s * (i + 1)].reshape(B, s, 2) for i in range(5)]
    return (*v, out[:, 10 * s:11 * s], out[:, 11 * s:12 * s], out[:, 12 * s:13 * s])


# ----------------------------------------------------------------------------- kernels
# Compiled per-frame kernels (core/_jit.py): loops over floats written so that numba vectorises
# across coordinates while every sum runs in the order written (fastmath off), the same order in
# the stream and in the batch, so both give the same numbers to the bit.
@kernel
def _df2t(b, a, z, x, y):
    """One sample of ``lfilter(b, a, x[None], axis=0, zi=z)`` for every coordinate, in place:
    direct form II transposed with scipy's operations in its order (a[0] = 1), so the numbers
    are the same to the bit; z (order, C) becomes the state after the sample, y (C,) the
    output."""
    nz = z.shape[0]
    for c in range(x.shape[0]):
        xc = x[c]
        yc = z[0, c] + b[0] * xc
        for i in range(nz - 1):
            z[i, c] = (z[i + 1, c] + xc * b[i + 1]) - yc * a[i + 1]
        z[nz - 1, c] = xc * b[nz] - yc * a[nz]
        y[c] = yc


@kernel
def _lag_window(yr, y0, xr, x0, my, mx, win):
    """win (5, C) = the Ly forward outputs yr[y0 ..] weighted by my (Ly, 5) plus the Lx raw
    samples xr[x0 ..] by mx (Lx, 5) (LagMap), rows taken modulo the arrays' lengths (ring
    buffers; a plain array with no wrap-around in the batch): per output, the two sums over
    time in order (k = 0, 1, ...), then added."""
    ny, C = yr.shape
    nx = xr.shape[0]
    ly, lx = my.shape[0], mx.shape[0]
    acc = np.empty(C)
    for t in range(5):
        for c in range(C):
            win[t, c] = 0.0
            acc[c] = 0.0
        for k in range(ly):
            m = my[k, t]
            r = (y0 + k) % ny
            for c in range(C):
                win[t, c] += yr[r, c] * m
        for k in range(lx):
            m = mx[k, t]
            r = (x0 + k) % nx
            for c in range(C):
                acc[c] += xr[r, c] * m
        for c in range(C):
            win[t, c] += acc[c]


@kernel
def _com_angles(y, f2, com, ang):
    """Per row of filtered coordinates y (n, C): COM = p + f (d - p) per coordinate into com
    (n, 2 S) and the segment angle atan2(d - p) into ang (n, S)."""
    n, C = y.shape
    s2 = C // 2
    for r in range(n):
        for c in range(s2):
            p = y[r, c]
            com[r, c] = p + f2[c] * (y[r, s2 + c] - p)
        for i in range(C // 4):
            ang[r, i] = math.atan2(y[r, s2 + 2 * i + 1] - y[r, 2 * i + 1],
                                   y[r, s2 + 2 * i] - y[r, 2 * i])


@kernel
def _mod_2pi(u):
    """``u % (2 pi)`` (Python's float modulo: fmod, then the divisor's sign), returning u itself
    when 0 <= u < 2 pi, where fmod is exact and returns u (a -0.0 stays -0.0 where ``%`` gives
    +0.0; every caller subtracts pi next, which makes both -pi): the same numbers without the
    fmod call in the common case."""
    if u >= 0.0 and u < 2.0 * math.pi:
        return u
    return u % (2.0 * math.pi)


@kernel
def _df2t_rows(b, a, z, x, y):
    """:func:`_df2t` with the loops the other way round (per state slot, all coordinates:
    vectorisable across coordinates), the same operations on each coordinate in the same
    order, so the same numbers; x and y (C,) distinct arrays."""
    nz = z.shape[0]
    C = x.shape[0]
    b0 = b[0]
    for c in range(C):
        y[c] = z[0, c] + b0 * x[c]
    for i in range(nz - 1):
        bi, ai = b[i + 1], a[i + 1]
        for c in range(C):
            z[i, c] = (z[i + 1, c] + x[c] * bi) - y[c] * ai
    bn, an = b[nz], a[nz]
    for c in range(C):
        z[nz - 1, c] = x[c] * bn - y[c] * an


@kernel
def _centre_row(y, com, ang, m, w, out):
    """Kinematics at row m + 2 from rows m .. m + 4 of y, com, ang (:func:`_com_angles`) into
    out (13 S,): proximal, distal, COM, COM velocity, COM acceleration (2 S each, x/y per
    segment), raw angle, omega, alpha (S each); derivatives the 5-point stencils w (5, 2)
    summed in order, angles unwrapped about the centre sample."""
    s2 = com.shape[1]
    S = ang.shape[1]
    for c in range(s2):
        out[c] = y[m + 2, c]
        out[s2 + c] = y[m + 2, s2 + c]
        out[2 * s2 + c] = com[m + 2, c]
        out[3 * s2 + c] = 0.0
        out[4 * s2 + c] = 0.0
    for k in range(5):              # the sums over k in order, each coordinate on its own
        w0, w1 = w[k, 0], w[k, 1]
        for c in range(s2):
            out[3 * s2 + c] += com[m + k, c] * w0
            out[4 * s2 + c] += com[m + k, c] * w1
    for i in range(S):
        centre = ang[m + 2, i]
        om = 0.0
        al = 0.0
        for k in range(5):
            aw = centre + (_mod_2pi(ang[m + k, i] - centre + math.pi) - math.pi)
            om += aw * w[k, 0]
            al += aw * w[k, 1]
        out[10 * S + i] = centre
        out[11 * S + i] = om
        out[12 * S + i] = al


@kernel
def _derive_row(win, f2, w, out):
    """Kinematics at the centre of one 5-point window win (5, C) (module docstring, step 5)
    into out (13 S,) (:func:`_centre_row`'s layout)."""
    C = win.shape[1]
    com = np.empty((5, C // 2))
    ang = np.empty((5, C // 4))
    _com_angles(win, f2, com, ang)
    _centre_row(win, com, ang, 0, w, out)


@kernel
def _derive_span(y, f2, w, out):
    """:func:`_derive_row` of every 5-row window of y (M + 4, C) -> out (M, 13 S), the COM and
    the angle of each frame computed once (the same operations, so the same numbers as the
    row kernel on each window)."""
    n, C = y.shape
    com = np.empty((n, C // 2))
    ang = np.empty((n, C // 4))
    _com_angles(y, f2, com, ang)
    for m in range(n - 4):
        _centre_row(y, com, ang, m, w, out[m])


@kernel
def _filtfilt_run(x, r0, r1, p, b, a, zi, y):
    """:func:`zero_phase_filter` of rows r0..r1-1 of x (n, C) with ``keep_pad`` into
    y[:m] (m = r1 - r0 + 2 P, P = min(p, r1 - r0 - 1) >= 1): the odd reflections
    (2 x_0 - x_k, 2 x_last - x_k) read in place of a padded copy, the forward DF2T pass
    (:func:`_df2t_rows`, scipy's lfilter per sample in its order) from ``zi * first`` and the backward
    pass from ``zi * last forward output`` written back over the forward output, so the numbers
    are the function's to the bit. Returns P."""
    C = x.shape[1]
    nr = r1 - r0
    pp = min(p, nr - 1)
    m = nr + 2 * pp
    nz = zi.shape[0]
    z = np.empty((nz, C))
    xe = np.empty(C)
    yv = np.empty(C)
    for c in range(C):
        e0 = 2.0 * x[r0, c] - x[r0 + pp, c]
        for i in range(nz):
            z[i, c] = zi[i] * e0
    for j in range(m):
        if j < pp:                               # start pad: 2 x_0 - x[pp - j]
            for c in range(C):
                xe[c] = 2.0 * x[r0, c] - x[r0 + pp - j, c]
            _df2t_rows(b, a, z, xe, y[j])
        elif j < pp + nr:
            _df2t_rows(b, a, z, x[r0 + j - pp], y[j])
        else:                                    # end pad: 2 x_last - x[last - 1 - k]
            k = j - pp - nr
            for c in range(C):
                xe[c] = 2.0 * x[r1 - 1, c] - x[r1 - 2 - k, c]
            _df2t_rows(b, a, z, xe, y[j])
    for c in range(C):
        e0 = y[m - 1, c]
        for i in range(nz):
            z[i, c] = zi[i] * e0
    for j in range(m - 1, -1, -1):
        _df2t_rows(b, a, z, y[j], yv)
        for c in range(C):
            y[j, c] = yv[c]
    return pp


@kernel
def _zero_phase_runs(x, r0s, r1s, p, b, a, zi, f2, w, valid, prox, dist, com_p, com_v,
                     com_a, angle, omega, alpha):
    """The zero-phase kinematics of a whole grid x (n, C) in one pass: for each run
    r0s[q]..r1s[q]-1 (ascending, disjoint, >= 3 frames) :func:`_filtfilt_run`, then per frame
    :func:`_derive_span`'s operations (:func:`_com_angles`, :func:`_centre_row`) written
    straight into the outputs prox, dist, com_p, com_v, com_a (n, 2 S) and angle, omega, alpha
    (n, S), the angles unwrapped along the run with ``numpy.unwrap``'s operations (period
    2 pi: the difference wrapped by ``mod(dd + pi, 2 pi) - pi``, +pi kept for a +pi jump, no
    correction below pi, corrections summed in order); every row outside the runs NaN and
    ``valid`` False, inside True. The numbers of ``zero_phase_filter`` + ``_derive`` +
    ``numpy.unwrap`` per run, to the bit, without their intermediate arrays."""
    n, C = x.shape
    s2 = C // 2
    S = C // 4
    pi = math.pi
    mmax = 0
    for q in range(r0s.shape[0]):
        nr = r1s[q] - r0s[q]
        mmax = max(mmax, nr + 2 * min(p, nr - 1))
    y = np.empty((mmax, C))
    com = np.empty((mmax, s2))
    ang = np.empty((mmax, S))
    row = np.empty(13 * S)
    last = np.empty(S)
    cum = np.empty(S)
    nxt = 0
    for q in range(r0s.shape[0] + 1):
        r0 = r0s[q] if q < r0s.shape[0] else n
        for r in range(nxt, r0):                 # rows outside the runs: NaN, invalid
            valid[r] = False
            for c in range(s2):
                prox[r, c] = dist[r, c] = com_p[r, c] = com_v[r, c] = com_a[r, c] = math.nan
            for i in range(S):
                angle[r, i] = omega[r, i] = alpha[r, i] = math.nan
        if q == r0s.shape[0]:
            break
        r1 = r1s[q]
        nr = r1 - r0
        pp = _filtfilt_run(x, r0, r1, p, b, a, zi, y)
        win = y[pp - 2:pp + nr + 2]
        _com_angles(win, f2, com, ang)
        for k in range(nr):
            _centre_row(win, com, ang, k, w, row)
            r = r0 + k
            valid[r] = True
            for c in range(s2):
                prox[r, c] = row[c]
                dist[r, c] = row[s2 + c]
                com_p[r, c] = row[2 * s2 + c]
                com_v[r, c] = row[3 * s2 + c]
                com_a[r, c] = row[4 * s2 + c]
            for i in range(S):
                raw = row[10 * S + i]
                if k == 0:
                    angle[r, i] = raw
                else:
                    dd = raw - last[i]
                    ddmod = _mod_2pi(dd + pi) - pi
                    if ddmod == -pi and dd > 0.0:
                        ddmod = pi
                    ph = ddmod - dd
                    if abs(dd) < pi:
                        ph = 0.0
                    cum[i] = ph if k == 1 else cum[i] + ph
                    angle[r, i] = raw + cum[i]
                last[i] = raw
                omega[r, i] = row[11 * S + i]
                alpha[r, i] = row[12 * S + i]
        nxt = r1


@kernel
def _derive_rows(win, f2, w, out):
    """:func:`_derive_row` over B windows win (B, 5, C) -> out (B, 13 S)."""
    for r in range(win.shape[0]):
        _derive_row(win[r], f2, w, out[r])


@kernel
def _lag_rows(yf, x, m0, m1, my, mx, f2, w, out):
    """The LagMap emission for every newest frame m in m0..m1-1 of a run's forward output yf
    and raw samples x (n, C): :func:`_lag_window` over the sliding windows ending at m, then
    :func:`_derive_row` into out (m1 - m0, 13 S) (raw angles)."""
    ly, lx = my.shape[0], mx.shape[0]
    win = np.empty((5, yf.shape[1]))
    for m in range(m0, m1):
        _lag_window(yf, m - ly + 1, x, m - lx + 1, my, mx, win)
        _derive_row(win, f2, w, out[m - m0])


@kernel
def _lag_step(x, b, a, z, y, xr, yr, pos, my, mx, f2, w, last_raw, turns, out):
    """One streamed frame of a long run (the LagMap fast path of FixedLagKinematics.step):
    the forward filter step (:func:`_df2t`: z, y), the sample and its forward output into the
    ring buffers xr, yr (cap, C) at row ``pos``, the LagMap window of the frame at
    the lag (:func:`_lag_window`), its kinematics (:func:`_derive_row`, into out (13 S,)) and
    the angles unwrapped by whole turns (``_unwrap_rows``' rule; last_raw, turns (S,) updated
    in place). Returns the next ring position."""
    _df2t(b, a, z, x, y)
    cap = xr.shape[0]
    C = x.shape[0]
    for c in range(C):
        xr[pos, c] = x[c]
        yr[pos, c] = y[c]
    ly, lx = my.shape[0], mx.shape[0]
    win = np.empty((5, C))
    _lag_window(yr, pos + 1 - ly + cap, xr, pos + 1 - lx + cap, my, mx, win)
    _derive_row(win, f2, w, out)
    _unwrap_row(out, last_raw, turns)
    return (pos + 1) % cap


@kernel
def _unwrap_row(out, last_raw, turns):
    """The raw angles of a row out (13 S,) (offset 10 S) unwrapped by whole turns, in place:
    ``n = round((last raw - raw) / 2 pi) + turns``, ``angle = raw + 2 pi n`` (``_unwrap_rows``'
    rule for one emission); last_raw, turns (S,) updated."""
    S = out.shape[0] // 13
    two_pi = 2.0 * math.pi
    for i in range(S):
        raw = out[10 * S + i]
        n = np.rint((last_raw[i] - raw) / two_pi) + turns[i]
        out[10 * S + i] = raw + two_pi * n
        last_raw[i] = raw
        turns[i] = n


@kernel
def _pva_row(pos, vel, acc, f2, out):
    """Kinematics from estimated endpoint positions, velocities, accelerations (C,) each
    (:func:`_derive_pva`'s formulas) into out (13 S,), the layout of :func:`_derive_row`
    (raw angle)."""
    C = pos.shape[0]
    s2 = C // 2
    S = C // 4
    for c in range(s2):
        fc = f2[c]
        p, d = pos[c], pos[s2 + c]
        out[c] = p
        out[s2 + c] = d
        out[2 * s2 + c] = p + fc * (d - p)
        out[3 * s2 + c] = vel[c] + fc * (vel[s2 + c] - vel[c])
        out[4 * s2 + c] = acc[c] + fc * (acc[s2 + c] - acc[c])
    for i in range(S):
        ex = pos[s2 + 2 * i] - pos[2 * i]
        ey = pos[s2 + 2 * i + 1] - pos[2 * i + 1]
        e1x = vel[s2 + 2 * i] - vel[2 * i]
        e1y = vel[s2 + 2 * i + 1] - vel[2 * i + 1]
        e2x = acc[s2 + 2 * i] - acc[2 * i]
        e2y = acc[s2 + 2 * i + 1] - acc[2 * i + 1]
        n2 = ex ** 2 + ey ** 2
        out[10 * S + i] = math.atan2(ey, ex)
        if n2 == 0.0:                      # a zero-length segment has no rotation rate: NaN
            out[11 * S + i] = math.nan
            out[12 * S + i] = math.nan
            continue
        om = (ex * e1y - ey * e1x) / n2
        dot = ex * e1x + ey * e1y
        out[11 * S + i] = om
        out[12 * S + i] = (ex * e2y - ey * e2x) / n2 - 2.0 * dot * om / n2


@kernel
def _pva_rows(pos, vel, acc, f2, out):
    """:func:`_pva_row` over M rows (M, C) -> out (M, 13 S)."""
    for r in range(pos.shape[0]):
        _pva_row(pos[r], vel[r], acc[r], f2, out[r])


@functools.lru_cache(maxsize=1)
def _warm_kernels() -> bool:
    """Compile (or load from numba's cache) the kinematics kernels on dummy inputs of the real
    dtypes and layouts, once per process, so the first live frame does not compile."""
    C, order = 4, 4
    b, a = np.ones(order + 1), np.ones(order + 1)
    z, x, y = np.zeros((order, C)), np.zeros(C), np.zeros(C)
    xr, yr = np.zeros((4, C)), np.zeros((4, C))
    my, mx = np.zeros((3, 5)), np.zeros((4, 5))
    f2, w = np.zeros(C // 2), np.zeros((5, 2))
    out = np.zeros(13)
    _lag_step(x, b, a, z, y, xr, yr, 0, my, mx, f2, w, np.zeros(1), np.zeros(1), out)
    _lag_rows(np.zeros((6, C)), np.zeros((6, C)), 4, 6, my, mx, f2, w, np.zeros((2, 13)))
    _derive_rows(np.zeros((1, 5, C)), f2, w, np.zeros((1, 13)))
    _derive_span(np.zeros((6, C)), f2, w, np.zeros((2, 13)))
    _pva_rows(np.arange(1.0, C + 1)[None], np.ones((1, C)), np.ones((1, C)), f2,
              np.zeros((1, 13)))
    # the two a run calls from Python in its first frames (before its ring is set up)
    _df2t(b, a, z, x, y)
    _lag_window(yr, 0, xr, 0, my, mx, np.zeros((5, C)))
    # the gap stage (FixedLagKinematics._arrive_gaps; _hermite for the batch's fill_gaps too)
    i64 = np.zeros(C, np.int64)
    _arrive_coords(np.zeros((2, C)), np.zeros((2, C), np.int8), 0, 1, np.ones(C, bool),
                   i64 - 1, i64 - 1, np.zeros(C, bool), i64 - 1, np.zeros(C, np.int8), i64.copy(),
                   np.zeros(C), i64.copy(), np.zeros(C, bool), np.zeros(C), np.zeros(C), 15,
                   np.zeros(15))
    _hermite(0.0, 1.0, 0.0, 0.0, 3)
    return True


_TWO_PI = 2.0 * np.pi


def _unwrap_rows(ang: np.ndarray, last_raw, turns):
    """Angles unwrapped along a run, emission by emission: ``angle = raw + 2 pi n`` with the
    whole number of turns n advanced by ``round((previous raw - raw) / 2 pi)`` (the branch
    nearest the previous emitted angle; n = 0 at the run's first emitted frame, the principal
    branch). ang (R, S) raw angles of R consecutive emissions; ``last_raw``/``turns`` the run's
    state before them (None: none emitted yet). Returns (angles, last_raw, turns). The same
    elementwise operations frame by frame (streaming) and over a block (batch fixed lag): the
    turn counts are whole numbers, so their cumulative sum is exact."""
    if ang.shape[0] == 1 and turns is not None:   # one emission (the stream): same numbers
        n = np.round((last_raw - ang[0]) / _TWO_PI) + turns
        return (ang[0] + _TWO_PI * n)[None], ang[0].copy(), n
    d = np.round((np.concatenate([ang[:1] if last_raw is None else last_raw[None], ang[:-1]])
                  - ang) / _TWO_PI)
    if turns is None:
        d[0] = 0.0
        turns = np.zeros(ang.shape[1])
    n = np.cumsum(d, axis=0) + turns
    return ang + _TWO_PI * n, ang[-1].copy(), n[-1].copy()


def _derive_pva(pos: np.ndarray, vel: np.ndarray, acc: np.ndarray, com_fraction: np.ndarray):
    """Kinematics from estimated endpoint positions, velocities, accelerations (M, C) each.

    COM quantities are the same linear combination of the endpoints as the position; with the
    segment axis ``e = d - p``: angle ``atan2(e_y, e_x)``, ``omega = (e x e') / |e|^2`` and
    ``alpha = (e x e'') / |e|^2 - 2 (e . e') omega / |e|^2`` (its time derivative). Same outputs as
    :func:`_derive` (raw, not yet unwrapped, angle); computed by the row kernel
    :func:`_pva_row` (the streaming Kalman step's).
    """
    pos, vel, acc = (np.ascontiguousarray(v, dtype=float) for v in (pos, vel, acc))
    s = pos.shape[1] // 4
    out = np.empty((pos.shape[0], 13 * s))
    _pva_rows(pos, vel, acc, np.repeat(np.asarray(com_fraction, float), 2), out)
    return _split_rows(out, s)


def _check_com_fraction(com_fraction, s: int) -> np.ndarray:
    f = np.asarray(com_fraction, float).reshape(-1)
    if f.shape != (s,) or not np.all(np.isfinite(f)):
        raise ConfigError(f"kinematics: com_fraction has shape {np.shape(com_fraction)}, expected "
                          f"({s},) finite values (one per segment)")
    return f


def _empty_states(t, names, s, floor_y) -> SegmentStates:
    n = len(t)

    def nan(*shape):
        return np.full((n,) + shape, np.nan)
    return SegmentStates(t=np.asarray(t, float), names=names, proximal=nan(s, 2),
                         distal=nan(s, 2), com=nan(s, 2), com_vel=nan(s, 2),
                         com_acc=nan(s, 2), angle=nan(s), omega=nan(s),
                         alpha=nan(s), valid=np.zeros(n, bool), filled=np.zeros(n, int),
                         floor_y=floor_y)


# ----------------------------------------------------------------------------- streaming
def _forward_state(b: np.ndarray, a: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The DF2T state after the last sample from the last ``order`` inputs x and outputs y
    (rows, oldest first): z_i = sum_k (b_{i+1+k} x[-1-k] - a_{i+1+k} y[-1-k])."""
    n = len(a) - 1
    z = np.zeros((n,) + x.shape[1:])
    for i in range(n):
        for k in range(n - i):
            z[i] += b[i + 1 + k] * x[-1 - k] - a[i + 1 + k] * y[-1 - k]
    return z


def _tail_window(yf_seq: np.ndarray, pad: np.ndarray, zf: np.ndarray, b, a, zi):
    """The zero-phase values at the frames of ``yf_seq`` (forward output up to the newest
    sample) with the run truncated at the newest sample: the end extension ``pad`` (the odd
    reflection of the last P + 1 raw samples, ``_odd_pad_end``, or an estimator's own) run
    through the forward filter from the forward state ``zf``, then the backward pass from the
    pad end (steady-state start)."""
    ypad, _ = lfilter(b, a, pad, axis=0, zi=zf)
    full = np.concatenate([yf_seq, ypad], axis=0)
    yb, _ = lfilter(b, a, full[::-1], axis=0, zi=zi[:, None] * full[-1])
    return yb[::-1]


class LagMap:
    """The fixed-lag emission of a long run as one linear map.

    Far enough from a run start, the frame ``j = m - L`` emitted when frame m is the newest is
    (module docstring, steps 4-5) the backward pass over [forward output yf[j-2..m], forward
    filter of the odd-reflection end pad from the forward state after m], and the forward state
    after m is itself a linear combination of the last ``order`` inputs and forward outputs
    (:func:`_forward_state`). So the five filtered values at j-2..j+2 are
    ``yfwin @ My + xwin @ Mx`` with ``yfwin`` the last ``Ly = max(L + 3, order)`` forward
    outputs and ``xwin`` the last ``Lx = max(Q + 1, order)`` raw samples, for every coordinate
    at once (the matrices are that procedure applied to unit inputs). ``Q`` is the end pad's
    length: ``pad`` (default ``padlen``, the P-sample odd reflection; ``end_pad_factor`` F
    gives ``pad = F * P``, the same construction with a longer reflection,
    core/estimators.py). Evaluated by the compiled kernel :func:`_lag_window` (sums over
    time in order), so the streaming frame and the batch over all sliding windows give the same
    numbers to the bit.
    """

    def __init__(self, b: np.ndarray, a: np.ndarray, padlen: int, lag: int,
                 pad: int | None = None):
        order = len(a) - 1
        self.lag = int(lag)
        self.pad = int(padlen) if pad is None else int(pad)
        if self.pad < int(padlen):
            raise ConfigError(f"LagMap: end pad {self.pad} shorter than the pad length {padlen}")
        self.Ly = max(self.lag + 3, order)
        self.Lx = max(self.pad + 1, order)
        ly, lx = self.Ly, self.Lx
        eye = np.eye(ly + lx)
        yw, xw = eye[:ly], eye[ly:]                    # rows = time, columns = unit inputs
        zf = _forward_state(b, a, xw, yw)
        y = _tail_window(yw[ly - (self.lag + 3):], _odd_pad_end(xw, self.pad), zf, b, a,
                         lfilter_zi(b, a))
        y = y[:5]                                      # (5, Ly + Lx): frames j-2 .. j+2
        self.My = np.ascontiguousarray(y[:, :ly].T)    # (Ly, 5)
        self.Mx = np.ascontiguousarray(y[:, ly:].T)    # (Lx, 5)
        _warm_kernels()

    def one(self, yfwin: np.ndarray, xwin: np.ndarray) -> np.ndarray:
        """(5, C) values at j-2..j+2 from (Ly, C) forward outputs and (Lx, C) raw samples."""
        yfwin = np.ascontiguousarray(yfwin, dtype=float)
        win = np.empty((5, yfwin.shape[1]))
        _lag_window(yfwin, 0, np.ascontiguousarray(xwin, dtype=float), 0, self.My, self.Mx,
                    win)
        return win

    def rows(self, yf: np.ndarray, x: np.ndarray, m0: int, m1: int, f2: np.ndarray,
             dt: float) -> np.ndarray:
        """(m1 - m0, 13 S): the kinematics rows (:func:`_derive_row`, raw angles) of ``one``
        for every newest frame m in m0..m1-1 of the arrays yf, x (n, C)."""
        out = np.empty((m1 - m0, 13 * (yf.shape[1] // 4)))
        _lag_rows(np.ascontiguousarray(yf), np.ascontiguousarray(x), int(m0), int(m1),
                  self.My, self.Mx, f2, _stencils(dt), out)
        return out


class _Run:
    """One run of valid frames in the streaming filter stage."""

    def __init__(self, start: int, b, a, padlen: int, keep: int, lagmap: LagMap | None = None,
                 factor: int = 1):
        self.start = start          # grid index of the first frame
        self.n = 0
        self.b, self.a = b, a
        self.padlen = padlen
        self.factor = int(factor)   # end pad = factor x padlen samples (end_pad_factor)
        self.keep = max(keep, self.factor * padlen + 2)
        self.x: list[np.ndarray] = []    # raw (filled) samples, trimmed to the last `keep`
        self.yf: list[np.ndarray] = []   # forward output (committed runs), aligned with x
        self.zf = None                   # forward state after the last sample
        self.committed = False
        self.pad_yf = None               # forward output of the last 2 start-pad samples
        self.offset = 0                  # grid index of x[0] minus start
        self.last_angle = None           # last emitted unwrapped angle (S,)
        self.last_raw = None             # last emitted raw angle (S,) and whole turns (S,)
        self.turns = None
        self.zi = lfilter_zi(b, a)
        self.lagmap = lagmap             # fast emission at the stream's lag (LagMap), or None
        self._pad = None                 # a subclass's end pad, computed by fast_window
        self._ring = None                # the last samples for the LagMap (see _ring_init)
        self._fast = False               # ring set up and the end pad the odd reflection

    def append(self, xk: np.ndarray) -> None:
        self.x.append(xk)
        self.n += 1
        if self.committed:
            y = np.empty(xk.shape[0])
            _df2t(self.b, self.a, self.zf, xk, y)      # (zf: this run's own array, in place)
            self.yf.append(y)
            if getattr(self, "_ring", None) is not None:
                self._ring_put(xk, y)
        elif self.n >= self.padlen + 1:
            xa = np.asarray(self.x)
            p = self.padlen
            ext = np.concatenate([_odd_pad_start(xa, p), xa], axis=0)
            y, zf = lfilter(self.b, self.a, ext, axis=0, zi=self.zi[:, None] * ext[0])
            self.zf = np.ascontiguousarray(zf)
            self.pad_yf = y[p - 2:p] if p >= 2 else None
            self.yf = list(y[p:])
            self.committed = True
            if self.lagmap is not None:
                self._ring_init()
        if len(self.x) > self.keep and self.committed:
            drop = len(self.x) - self.keep
            del self.x[:drop]
            del self.yf[:drop]
            self.offset += drop

    def _ring_init(self) -> None:
        """Ring buffers of the last ``cap`` raw samples and forward outputs (row = sample index
        modulo cap; the kernels read them modulo cap, no list-to-array copy per frame)."""
        cap = max(self.lagmap.Ly, self.lagmap.Lx)
        C = self.x[-1].shape[0]
        self._ring = (np.empty((cap, C)), np.empty((cap, C)))
        self._cap, self._pos = cap, 0
        for xk, yk in zip(self.x[-cap:], self.yf[-cap:]):
            self._ring_put(xk, yk)
        # the one-call step (FixedLagKinematics._lag_step_fast) needs the plain odd reflection
        self._fast = type(self).end_pad is _Run.end_pad

    def fast_ready(self, lag: int) -> bool:
        """True when ``step_emit`` applies: the ring set up for a plain odd-reflection pad, an
        emission unwrapped already, the map's history kept."""
        lm = self.lagmap
        return (self.turns is not None and len(self.yf) >= lm.Ly and len(self.x) >= lm.Lx
                and lm.lag == lag)

    def step_emit(self, x: np.ndarray, lag: int, f2: np.ndarray, w: np.ndarray,
                  out: np.ndarray) -> None:
        """``append(x)`` and the kinematics row (13 S,) of the frame ``lag`` back into out, in
        one compiled call (:func:`_lag_step`), angles unwrapped."""
        self.x.append(x)
        self.n += 1
        y = np.empty(x.shape[0])
        lm = self.lagmap
        xr, yr = self._ring
        self._pos = _lag_step(x, self.b, self.a, self.zf, y, xr, yr, self._pos, lm.My, lm.Mx,
                              f2, w, self.last_raw, self.turns, out)
        self.yf.append(y)
        if len(self.x) > self.keep:
            del self.x[0]
            del self.yf[0]
            self.offset += 1

    def _ring_put(self, xk: np.ndarray, yk: np.ndarray) -> None:
        xr, yr = self._ring
        i = self._pos
        xr[i] = xk
        yr[i] = yk
        self._pos = (i + 1) % self._cap

    def _ring_window(self, lm: "LagMap", win: np.ndarray) -> None:
        """The LagMap window (5, C) from the ring (the last Ly outputs, Lx samples) into win."""
        xr, yr = self._ring
        cap, pos = self._cap, self._pos
        _lag_window(yr, pos - lm.Ly + cap, xr, pos - lm.Lx + cap, lm.My, lm.Mx, win)

    def end_pad(self, p: int) -> np.ndarray:
        """The samples that stand in for the future past the newest: odd reflection, ``factor``
        x P of them (fewer while the run is shorter: at most ``len(x) - 1``, never fewer than
        P)."""
        q = p if self.factor == 1 else max(p, min(self.factor * p, len(self.x) - 1))
        return _odd_pad_end(np.asarray(self.x[-(q + 1):]), q)

    def fast_window(self, j0: int, j1: int):
        """The (1, 5, C) window of frame j0 = j1 from the LagMap, when it applies (one frame at
        exactly the lag behind the newest, committed run with the map's history), else None."""
        lm = getattr(self, "lagmap", None)
        if not (lm is not None and self.committed and j0 == j1
                and self.start + self.n - 1 - j0 == lm.lag
                and len(self.yf) >= lm.Ly and len(self.x) >= lm.Lx):
            return None
        if type(self).end_pad is not _Run.end_pad:
            # a subclass's end extension (core/estimators.py): the map holds only when it
            # falls back to the odd reflection; otherwise window() uses the pad computed here
            p, q = self.padlen, lm.pad
            pad = self.end_pad(p)
            if not (pad.shape[0] == q and np.array_equal(
                    pad, _odd_pad_end(np.asarray(self.x[-(q + 1):]), q))):
                self._pad = pad
                return None
        if getattr(self, "_ring", None) is None:
            self._ring_init()
        win = np.empty((1, 5, self._ring[0].shape[1]))
        self._ring_window(lm, win[0])
        return win

    def window(self, j0: int, j1: int) -> np.ndarray:
        """Filtered values (zero-phase, data up to the newest sample) at grid frames
        j0-2 .. j1+2, for start <= j0 <= j1 <= newest frame."""
        if not self.committed:
            xa = np.asarray(self.x)
            y = zero_phase_filter(xa, self.b, self.a, self.padlen, keep_pad=True, zi=self.zi)
            p = min(self.padlen, self.n - 1)
            lo = p + (j0 - self.start) - 2
            return y[lo:p + (j1 - self.start) + 3]
        p = self.padlen  # n >= padlen + 1 here
        lo_rel = (j0 - self.start) - 2 - self.offset   # index into self.yf of frame j0-2
        if lo_rel >= 0:
            seq = np.asarray(self.yf[lo_rel:])
        else:
            if lo_rel < -2 or self.pad_yf is None or self.offset > 0:
                raise AssertionError("kinematics: streaming window outside the kept buffer")
            seq = np.concatenate([self.pad_yf[lo_rel:], np.asarray(self.yf)], axis=0)
        pad = getattr(self, "_pad", None)
        if pad is None:
            pad = self.end_pad(p)
        self._pad = None           # (a subclass's pad, already computed by fast_window)
        return _tail_window(seq, pad, self.zf, self.b, self.a, self.zi)[: (j1 - j0) + 5]


class FixedLagKinematics:
    """Streaming segment kinematics with a fixed lag of ``lag_frames`` frames.

    ``step(t, proximal (S, 2), distal (S, 2))`` takes one mocap frame and returns the
    :class:`SegmentStates` of the frame ``lag_frames`` grid frames earlier (N = 1; N = 0 -> None,
    N > 1 only right after dropped frames, whose own inserted rows are never emitted). The emitted
    state is the zero-phase Butterworth result (module docstring, steps 1-5) of the data up to the
    newest frame; it converges to the whole-trial result as the lag grows. ``flush()`` emits the
    frames still held at the end of the data (the complete-run result). Counters in ``stats``;
    unfilled gaps in ``gaps`` (grid frame indices). Every emitted frame is within ``lag_frames``
    of the end of the data it was computed from, so ``lag_frames >= edge_frames`` (attribute)
    keeps the truncation effect below 1 % of the edge transient; a lag of at least
    ``max_gap + 1`` lets every fillable gap be filled before its frames fall due.
    """

    def __init__(self, com_fraction, rate_hz: float, cutoff_hz: float = _KP.cutoff_hz,
                 order: int = _KP.order, lag_frames: int = _KP.lag_frames,
                 max_gap: int = _KP.max_gap, *, names=None, floor_y: float = 0.0,
                 padlen: int | None = None, min_run: int = _KP.min_run,
                 time_tol: float = _KP.time_tol, estimator: str = _KP.estimator,
                 estimator_params=None):
        from .estimators import check_estimator
        _check_filter(rate_hz, cutoff_hz, order)
        self.estimator, self.estimator_params = check_estimator(estimator, estimator_params)
        if not (isinstance(lag_frames, (int, np.integer)) and lag_frames >= 0):
            raise ConfigError(f"FixedLagKinematics: lag_frames={lag_frames!r}, expected an "
                              f"integer >= 0")
        if not (isinstance(max_gap, (int, np.integer)) and max_gap >= 0):
            raise ConfigError(f"FixedLagKinematics: max_gap={max_gap!r}, expected an integer >= 0")
        if not (isinstance(min_run, (int, np.integer)) and min_run >= 3):
            raise ConfigError(f"FixedLagKinematics: min_run={min_run!r}, expected an integer >= 3")
        if not (0 < time_tol < 0.5):
            raise ConfigError(f"FixedLagKinematics: time_tol={time_tol!r}, expected 0 < tol < 0.5")
        self.com_fraction = np.asarray(com_fraction, float).reshape(-1)
        s = self.com_fraction.shape[0]
        if names is None:
            if s != len(SEGMENTS):
                raise ConfigError(f"FixedLagKinematics: {s} segments but no names given")
            names = SEGMENTS
        self.names = tuple(names)
        if len(self.names) != s:
            raise ConfigError(f"FixedLagKinematics: {len(self.names)} names for {s} segments")
        _check_com_fraction(self.com_fraction, s)
        self.S = s
        self.C = 4 * s
        self.rate_hz = float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.cutoff_hz, self.order = float(cutoff_hz), int(order)
        self.lag = int(lag_frames)
        self.max_gap = int(max_gap)
        self.min_run = int(min_run)
        self.time_tol = float(time_tol)
        self.floor_y = float(floor_y)
        self.b, self.a = butter_coefficients(rate_hz, cutoff_hz, order)
        self.edge_frames = edge_frames(rate_hz, cutoff_hz, order)
        self.padlen = max(2, int(padlen) if padlen is not None else self.edge_frames)
        self.stats = {"frames": 0, "emitted": 0, "invalid": 0, "late": 0, "short_run": 0,
                      "filled_coords": 0, "dropped_frames": 0, "duplicates": 0,
                      "out_of_order": 0, "long_gaps": 0}
        if self.estimator == "predictive":
            self.stats.update(predict_used=0, predict_fallback=0)
        self.gaps: list[Gap] = []
        # time base
        self._t_last = None
        self._k = -1                      # grid index of the newest frame
        # per-frame records, grid index -> dict
        self._frames: dict[int, dict] = {}
        self._next_resolve = 0            # first grid frame not yet passed to the filter stage
        self._next_emit = 0               # first grid frame not yet emitted / skipped
        # gap stage, per coordinate
        c = self.C
        self._last_val = np.full(c, np.nan)    # last measured value
        self._last_idx = np.full(c, -1)
        self._prev_meas = np.zeros(c, bool)    # was frame last_idx-1 measured?
        self._prev_val = np.full(c, np.nan)
        self._gap_start = np.full(c, -1)       # open (short so far) gap start, -1 = none
        self._long = np.zeros(c, bool)         # in a long/leading gap (frames bad on arrival)
        self._long_start = np.full(c, -1)
        self._closing = np.full(c, -1)         # first measured frame after an open gap
        self._m0 = np.full(c, np.nan)          # left slope for the open gap
        self._fill = np.empty(max(self.max_gap, 1))    # _arrive_coords' scratch
        self._long_kind: dict[int, str] = {}
        # filter stage
        self._run: _Run | None = None
        self._final: dict[int, tuple] = {}     # grid index -> finished-run state row
        self._keep = self.lag + self.max_gap + self.padlen + 8
        self._f2 = np.repeat(self.com_fraction, 2)     # per coordinate (x, y of each segment)
        self._w = _stencils(self.dt)                   # the 5-point stencils (5, 2)
        self._quiet = True                             # no gap open (see _no_gap_open)
        self._new_run = self._run_factory()
        # the gap stage's and the derivatives' kernels, whatever the estimator (the LagMap
        # warms them for the Butterworth; the Kalman's run did not, so its first emission and
        # its first dropped frame loaded them mid-stream: test_live_startup)
        _warm_kernels()

    def _run_factory(self):
        """The filter stage of a new run, by estimator (core/estimators.py)."""
        from . import estimators as E
        if self.estimator == "kalman":
            model = E.kalman_model(self.rate_hz, self.cutoff_hz,
                                   self.estimator_params["kalman_order"],
                                   self.estimator_params["kalman_noise_m"])
            return lambda j: E.KalmanRun(j, model, self._keep)
        factor = int(self.estimator_params.get("end_pad_factor", 1))
        # the map of the end pad the run uses when it is the odd reflection: factor x P samples
        lagmap = LagMap(self.b, self.a, self.padlen, self.lag, factor * self.padlen)
        if self.estimator == "predictive":
            cls = E.make_predictive_run(_Run)

            def predictive(j):
                run = cls(j, self.b, self.a, self.padlen, self._keep, self.rate_hz,
                          self.estimator_params, self.stats)
                run.lagmap = lagmap            # used where its end pad is the odd reflection
                return run
            return predictive
        return lambda j: _Run(j, self.b, self.a, self.padlen, self._keep, lagmap, factor)

    # -- public -------------------------------------------------------------------------------
    @property
    def delay_s(self) -> float:
        """Output delay in seconds (lag frames / rate)."""
        return self.lag * self.dt

    def step(self, t: float, proximal, distal) -> SegmentStates | None:
        """Feed one frame; return the states that fell due (usually the frame k - lag), or None."""
        prox = np.asarray(proximal, float)
        dist = np.asarray(distal, float)
        if prox.size != 2 * self.S or dist.size != 2 * self.S:
            raise DataError(f"FixedLagKinematics.step(t={t}): proximal/distal shapes "
                            f"{np.shape(proximal)}, {np.shape(distal)}, expected ({self.S}, 2)")
        t = float(t)
        if not math.isfinite(t):
            raise DataError(f"FixedLagKinematics.step: time stamp {t} is not finite")
        if self._t_last is None:
            m = 1
        else:
            dt = t - self._t_last
            if dt < 0:
                self.stats["out_of_order"] += 1
                return None
            if dt < self.time_tol * self.dt:
                self.stats["duplicates"] += 1
                return None
            m = _grid_steps(dt, self.dt, self.time_tol, self.max_gap,
                            f"FixedLagKinematics.step(t={t:.6g})")
        x = np.concatenate((prox.reshape(-1), dist.reshape(-1)))
        run = self._run
        if m == 1 and math.isfinite(x.sum()) and (rec := self._fast_record()) is not None:
            return self._lag_step_fast(t, x, run, rec)
        self._t_last = t
        for i in range(m - 1):
            self.stats["dropped_frames"] += 1
            self._arrive(np.full(self.C, np.nan), None)
        self._arrive(x, t)
        return self._emit_due(self._k - self.lag)

    def _fast_record(self):
        """The record of the frame due at the lag when the next measured frame, arriving one
        grid step after the newest, takes ``_lag_step_fast`` (no gap open, the run's one-call
        step ready, nothing pending); None otherwise."""
        run = self._run
        if (self._quiet and run is not None and run._fast and self.lag > 0
                and self._next_resolve == self._k + 1 and self._next_emit == self._k + 1 - self.lag
                and run.fast_ready(self.lag)):
            rec = self._frames.get(self._next_emit)
            if rec is not None and rec["t"] is not None:
                return rec
        return None

    def _lag_step_fast(self, t: float, x: np.ndarray, run: "_Run", rec_j: dict) -> SegmentStates:
        """``step`` of a measured frame in a long run with nothing pending (the usual frame):
        what ``_arrive``, ``_advance_resolved`` and ``_emit_due`` do for it, with the filter
        step, the emission of the frame at the lag, its kinematics and the angle unwrapping in
        one compiled call (``run.step_emit``: :func:`_lag_step` for the Butterworth's LagMap,
        ``estimators._kalman_emit`` for the Kalman; the kernels of the other paths, so the same
        numbers)."""
        self._t_last = t
        self._k = k = self._k + 1
        stats = self.stats
        stats["frames"] += 1
        # the gap stage's records of a clean frame (as _arrive's clean branch)
        self._frames[k] = {"t": t, "x": x, "status": np.zeros(self.C, np.int8), "clean": True,
                           "filled": 0, "valid_in": True, "run": run}
        self._prev_meas = self._last_idx == k - 1
        self._prev_val = self._last_val
        self._last_val = x.copy()
        self._last_idx[:] = k
        self._next_resolve = k + 1
        # the run's append and the emission (one compiled call)
        S = self.S
        out = np.empty(13 * S)
        run.step_emit(x, self.lag, self._f2, self._w, out)
        j = k - self.lag
        self._next_emit = j + 1
        filled = rec_j.get("filled", int((rec_j["status"] == 1).sum()))
        stats["emitted"] += 1
        stats["filled_coords"] += filled
        run.last_angle = out[10 * S:11 * S]
        self._forget_records()
        v5 = out[:10 * S].reshape(5, 1, S, 2)
        v3 = out[10 * S:].reshape(3, 1, S)
        return SegmentStates(np.array([rec_j["t"]]), self.names, v5[0], v5[1], v5[2], v5[3],
                             v5[4], v3[0], v3[1], v3[2], np.ones(1, bool), np.array([filled]),
                             self.floor_y)

    def flush(self) -> SegmentStates | None:
        """End of data: resolve open gaps as trailing, finish the run, emit every held frame."""
        c_open = np.flatnonzero(self._closing >= 0)
        for c in c_open:
            self._resolve_gap(c, self._closing[c], None)
        for c in np.flatnonzero(self._gap_start >= 0):
            self._mark_bad(c, self._gap_start[c], self._k, "trailing")
            self._gap_start[c] = -1
        for c in np.flatnonzero(self._long):
            self._record_long(c, at_end=True)
        self._quiet = self._no_gap_open()
        self._advance_resolved()
        self._finish_run()
        return self._emit_due(self._k)

    def _no_gap_open(self) -> bool:
        """No coordinate has an open, closing or long gap (``_quiet``, kept by ``_arrive`` and
        ``flush``, the only places that change them)."""
        return bool(self._gap_start.max() < 0 and self._closing.max() < 0
                    and not self._long.any())

    # -- gap stage ----------------------------------------------------------------------------
    def _arrive(self, x: np.ndarray, t) -> None:
        self._k += 1
        k = self._k
        self.stats["frames"] += int(t is not None)
        if self._quiet and math.isfinite(x.sum()):
            # every coordinate measured and no gap open: no per-coordinate work
            rec = {"t": t, "x": x, "status": np.zeros(self.C, np.int8), "clean": True}
            self._frames[k] = rec   # status: 0 measured, 1 filled, 2 bad, 3 pending
            self._prev_meas = self._last_idx == k - 1
            self._prev_val = self._last_val
            self._last_val = x.copy()            # mutated per coordinate by later gaps
            self._last_idx[:] = k
        else:
            self._arrive_gaps(x, t, k)
            self._quiet = self._no_gap_open()
        self._advance_resolved()

    def _arrive_gaps(self, x: np.ndarray, t, k: int) -> None:
        """Frame k with a coordinate missing or a gap open: the gap stage of every coordinate in
        one compiled call (:func:`_arrive_coords`) on the records of frames lo..k gathered into
        arrays (lo: the frame before the oldest open gap), written back to the records in a gap;
        then the long gaps it ended (``gaps``, ``stats['long_gaps']``) and began (their kind)."""
        meas = np.isfinite(x)
        gs = self._gap_start
        lo = k
        if gs.max() >= 0:
            lo = min(k, int(gs[gs >= 0].min()) - 1)
        frames = self._frames
        recs = [frames[j] for j in range(lo, k)]
        C = self.C
        X = np.empty((k - lo + 1, C))
        ST = np.empty((k - lo + 1, C), np.int8)
        for i, r in enumerate(recs):
            X[i] = r["x"]
            ST[i] = r["status"]
        X[-1] = x
        ST[-1] = np.where(meas, 0, 3)
        new_long = np.empty(C, np.int8)
        ended = np.empty(C, np.int64)
        _arrive_coords(X, ST, lo, k, meas, self._closing, gs, self._long, self._long_start,
                       new_long, ended, self._last_val, self._last_idx, self._prev_meas,
                       self._prev_val, self._m0, self.max_gap, self._fill)
        for i, r in enumerate(recs):
            if not r.get("clean"):          # (a clean record is in no gap: never changed)
                r["x"][:] = X[i]
                r["status"][:] = ST[i]
        frames[k] = {"t": t, "x": X[-1].copy(), "status": ST[-1].copy()}
        for c in np.flatnonzero(ended >= 0):    # measured again after a long gap
            self._add_gap(int(c), int(ended[c]), k - 1, self._long_kind.get(int(c), "long"))
        for c in np.flatnonzero(new_long):
            self._long_kind[int(c)] = "leading" if new_long[c] == 1 else "long"

    def _record_long(self, c: int, at_end: bool = False) -> None:
        first = int(self._long_start[c])
        last = self._k - 1 if self._frames[self._k]["status"][c] != 2 else self._k
        kind = self._long_kind.get(c, "long")
        if at_end and kind == "long":
            kind = "trailing"
        self._add_gap(c, first, last, kind)
        self._long[c] = False
        self._long_start[c] = -1

    def _add_gap(self, c: int, first: int, last: int, kind: str) -> None:
        seg, ep, ax = _coord_label(c, self.names)
        self.gaps.append(Gap(seg, ep, ax, first, last, kind))
        self.stats["long_gaps"] += 1

    def _mark_bad(self, c: int, first: int, last: int, kind: str) -> None:
        for i in range(first, last + 1):
            if i in self._frames:
                self._frames[i]["status"][c] = 2
        self._add_gap(c, int(first), int(last), kind)

    def _resolve_gap(self, c: int, e: int, v_after) -> None:
        g = int(self._gap_start[c])
        p0 = self._last_val_before_gap(c, g)
        p1 = self._frames[e]["x"][c]
        h = e - (g - 1)
        sec = (p1 - p0) / h
        m0 = self._m0[c] if np.isfinite(self._m0[c]) else sec
        m1 = (v_after - p1) if v_after is not None else sec
        vals = _hermite(p0, p1, m0, m1, h)
        for i, val in zip(range(g, e), vals):
            rec = self._frames[i]
            rec["x"][c] = val
            rec["status"][c] = 1
        self._gap_start[c] = -1
        self._closing[c] = -1

    def _last_val_before_gap(self, c: int, g: int) -> float:
        return float(self._frames[g - 1]["x"][c])

    # -- filter stage -------------------------------------------------------------------------
    def _advance_resolved(self) -> None:
        while self._next_resolve <= self._k:
            j = self._next_resolve
            rec = self._frames[j]
            if rec.get("clean"):              # measured on arrival, nothing pending
                rec["filled"] = 0
                rec["valid_in"] = True
                if self._run is None:
                    self._run = self._new_run(j)
                self._run.append(rec["x"])
                rec["run"] = self._run
                self._next_resolve += 1
                continue
            st = rec["status"]
            if (st == 3).any():
                break
            rec["filled"] = int((st == 1).sum())
            if (st == 2).any():
                rec["valid_in"] = False
                self._finish_run()
            else:
                rec["valid_in"] = True
                if self._run is None:
                    self._run = self._new_run(j)
                self._run.append(rec["x"].copy())
                rec["run"] = self._run
            self._next_resolve += 1

    def _finish_run(self) -> None:
        run = self._run
        if run is None:
            return
        self._run = None
        last = run.start + run.n - 1
        first = max(self._next_emit, run.start)
        if first <= last:
            rows = self._rows_from_run(run, first, last)
            for j, row in zip(range(first, last + 1), rows):
                self._final[j] = row

    def _rows_from_run(self, run: _Run, j0: int, j1: int):
        """State rows (dicts) for frames j0..j1 of a run, from its current data."""
        if run.n < self.min_run:
            return [None] * (j1 - j0 + 1)
        if hasattr(run, "derivatives"):
            prox, dist, com, cv, ca, ang, om, al = _derive_pva(*run.derivatives(j0, j1),
                                                               self.com_fraction)
        elif (win := run.fast_window(j0, j1)) is not None:     # the LagMap (one frame)
            prox, dist, com, cv, ca, ang, om, al = _derive5(win, self.com_fraction, self.dt,
                                                            self._f2)
        else:
            win = run.window(j0, j1)
            prox, dist, com, cv, ca, ang, om, al = _derive(win, self.com_fraction, self.dt)
        rows = []
        for i in range(j1 - j0 + 1):
            rows.append((prox[i], dist[i], com[i], cv[i], ca[i], ang[i], om[i], al[i], run))
        return rows

    # -- emission -----------------------------------------------------------------------------
    def _emit_due(self, upto: int) -> SegmentStates | None:
        if upto < self._next_emit:
            return None
        js = [j for j in range(self._next_emit, upto + 1)]
        out_rows = []
        cur = self._run
        cur_last = cur.start + cur.n - 1 if cur is not None else -1
        in_cur = [j for j in js if cur is not None and cur.start <= j <= cur_last
                  and j not in self._final]
        cur_rows = {}
        if in_cur:
            rows = self._rows_from_run(cur, in_cur[0], in_cur[-1])
            cur_rows = dict(zip(range(in_cur[0], in_cur[-1] + 1), rows))
        for j in js:
            rec = self._frames.get(j)
            if rec is None or rec["t"] is None:     # inserted frame: never emitted
                self._final.pop(j, None)
                continue
            if j in self._final:
                row = self._final.pop(j)
                if row is None:
                    self.stats["short_run"] += 1
            elif j in cur_rows:
                row = cur_rows[j]
                if row is None:
                    self.stats["short_run"] += 1
            elif "valid_in" not in rec:
                row = None
                self.stats["late"] += 1
            else:
                row = None
            out_rows.append((j, rec, row))
        self._next_emit = upto + 1
        self._forget_records()
        if not out_rows:
            return None
        return self._states(out_rows)

    def _forget_records(self) -> None:
        """Drop the per-frame records no longer needed (emitted and resolved, outside the
        gap-fill reach)."""
        cut = min(min(self._next_emit, self._next_resolve) - 2, self._k - self.max_gap - 3)
        frames = self._frames
        while frames:                     # keys are consecutive grid indices, oldest first
            j = next(iter(frames))
            if j >= cut:
                break
            del frames[j]

    @staticmethod
    def _angle_state(run):
        """(last raw angle, turns) of a run; from ``last_angle`` alone (a run restored with only
        that) the raw angle is its principal value and the turns the rest."""
        turns = getattr(run, "turns", None)
        if turns is None and run.last_angle is not None:
            raw = _wrap(np.asarray(run.last_angle, float))
            return raw, np.round((run.last_angle - raw) / _TWO_PI)
        return getattr(run, "last_raw", None), turns

    def _states(self, out_rows) -> SegmentStates:
        if len(out_rows) == 1 and out_rows[0][2] is not None:     # the usual one frame
            _, rec, (prox, dist, com, cv, ca, ang, om, al, run) = out_rows[0]
            angle, run.last_raw, run.turns = _unwrap_rows(ang[None], *self._angle_state(run))
            run.last_angle = angle[0]
            filled = rec.get("filled", int((rec["status"] == 1).sum()))
            self.stats["emitted"] += 1
            self.stats["filled_coords"] += filled
            return SegmentStates(np.array([rec["t"]], float), self.names, prox[None],
                                 dist[None], com[None], cv[None], ca[None], angle,
                                 om[None], al[None], np.ones(1, bool),
                                 np.array([filled]), self.floor_y)
        t = [rec["t"] for _, rec, _ in out_rows]
        st = _empty_states(t, self.names, self.S, self.floor_y)
        for i, (j, rec, row) in enumerate(out_rows):
            st.filled[i] = rec.get("filled", int((rec["status"] == 1).sum()))
            if row is None:
                self.stats["invalid"] += 1
                continue
            prox, dist, com, cv, ca, ang, om, al, run = row
            angle, run.last_raw, run.turns = _unwrap_rows(ang[None], *self._angle_state(run))
            angle = angle[0]
            run.last_angle = angle
            st.proximal[i], st.distal[i], st.com[i] = prox, dist, com
            st.com_vel[i], st.com_acc[i] = cv, ca
            st.angle[i], st.omega[i], st.alpha[i] = angle, om, al
            st.valid[i] = True
        self.stats["emitted"] += len(out_rows)
        self.stats["filled_coords"] += int(st.filled.sum())
        return st


# ----------------------------------------------------------------------------- batch
def _frames_to_grid(frames: SegmentFrames, rate_hz: float, max_gap: int, time_tol: float):
    n = len(frames)
    period = 1.0 / rate_hz
    steps = np.ones(n, dtype=int)
    if n > 1:        # _grid_steps on every interval at once; the first refused one re-raised
        dt = np.diff(np.asarray(frames.t, float))
        m = np.round(dt / period)
        off = (m < 1) | (np.abs(dt - m * period) > time_tol * period)
        if off.any():
            i = int(np.flatnonzero(off)[0]) + 1
            _grid_steps(float(frames.t[i] - frames.t[i - 1]), period, time_tol, max_gap,
                        f"SegmentFrames frame {i} (t={frames.t[i]:.6g} s)")
        steps[1:] = np.minimum(m, max_gap + 3)
    gidx = np.cumsum(steps) - 1
    ng = int(gidx[-1]) + 1 if n else 0
    s = len(frames.names)
    if ng == n:       # no frame dropped: grid row = frame row (no NaN fill, no scatter)
        x = np.empty((ng, 4 * s))
        x[:, :2 * s] = frames.proximal.reshape(n, -1)
        x[:, 2 * s:] = frames.distal.reshape(n, -1)
        return gidx, x
    x = np.full((ng, 4 * s), np.nan)
    x[gidx, :2 * s] = frames.proximal.reshape(n, -1)
    x[gidx, 2 * s:] = frames.distal.reshape(n, -1)
    return gidx, x


def segment_states(frames: SegmentFrames, com_fraction, cutoff_hz: float = _KP.cutoff_hz,
                   order: int = _KP.order, max_gap: int = _KP.max_gap, lag: int | None = None, *,
                   rate_hz: float | None = None, padlen: int | None = None,
                   min_run: int = _KP.min_run, strict: bool = False,
                   time_tol: float = _KP.time_tol, return_report: bool = False,
                   estimator: str = _KP.estimator, estimator_params=None):
    """Filtered segment states of a whole trial (module docstring, steps 1-5).

    Implements the kinematic inputs of eqs 1a/1b (COM acceleration a_i, angular acceleration
    alpha_i) with the paper's pre-processing. ``lag=None``: zero-phase (whole-run filtfilt);
    ``lag=L``: exactly the output of :class:`FixedLagKinematics` with ``lag_frames=L`` fed frame by
    frame (the last L frames from its ``flush``), with the filter stage ``estimator``
    (core/estimators.py; the zero-phase result is always the paper's Butterworth, the reference
    every estimator is judged against). ``rate_hz`` defaults to :func:`estimate_rate`.
    ``strict=True`` raises DataError on the first gap that cannot be filled; otherwise its frames
    are ``valid=False`` and listed in the report. Returns SegmentStates, or (states,
    KinematicsReport) with ``return_report``.
    """
    if not isinstance(frames, SegmentFrames):
        raise DataError(f"segment_states: expected SegmentFrames, got {type(frames).__name__}")
    if not (isinstance(min_run, (int, np.integer)) and min_run >= 3):
        # the 5-point stencil needs 2 filtered samples either side of a run's frames
        raise ConfigError(f"segment_states: min_run={min_run!r}, expected an integer >= 3")
    n, s = len(frames), len(frames.names)
    f = _check_com_fraction(com_fraction, s)
    if n < 2:
        raise DataError(f"segment_states: {n} frame(s); need at least {max(min_run, 2)}")
    rate = float(rate_hz) if rate_hz is not None else estimate_rate(frames.t)
    _check_filter(rate, cutoff_hz, order)
    if not (isinstance(max_gap, (int, np.integer)) and max_gap >= 0):
        raise ConfigError(f"segment_states: max_gap={max_gap!r}, expected an integer >= 0")
    ef = edge_frames(rate, cutoff_hz, order)
    p = max(2, int(padlen) if padlen is not None else ef)
    if np.isfinite(frames.proximal).all() and np.isfinite(frames.distal).all():
        seen = np.ones(s, bool)       # (the reduction over frames below is slow: 30-50 ms)
    else:
        seen = (np.isfinite(frames.proximal).any(axis=(0, 2))
                & np.isfinite(frames.distal).any(axis=(0, 2)))
    all_nan = np.flatnonzero(~seen).tolist()
    if all_nan:
        raise DataError(f"segment_states: segment(s) {sorted({frames.names[i] for i in all_nan})} "
                        f"never seen in {n} frames; drop them from SegmentFrames.names")
    gidx, xg = _frames_to_grid(frames, rate, int(max_gap), time_tol)
    fast = None
    if lag is not None and estimator in ("butterworth", "kalman"):
        fast = _fixed_lag_batch(frames, f, rate, cutoff_hz, order, lag, max_gap, p, min_run,
                                time_tol, xg, estimator_params, estimator)
    if fast is not None:
        states, gaps, stats = fast
    elif lag is not None:
        kin = FixedLagKinematics(f, rate, cutoff_hz, order, lag_frames=lag, max_gap=max_gap,
                                 names=frames.names, floor_y=frames.floor_y, padlen=p,
                                 min_run=min_run, time_tol=time_tol, estimator=estimator,
                                 estimator_params=estimator_params)
        parts = []
        for i in range(n):
            out = kin.step(frames.t[i], frames.proximal[i], frames.distal[i])
            if out is not None:
                parts.append(out)
        out = kin.flush()
        if out is not None:
            parts.append(out)
        states = _concat(parts, frames)
        gaps = kin.gaps
        stats = dict(kin.stats)
    else:
        states, gaps, stats = _zero_phase_states(frames, f, rate, cutoff_hz, order, int(max_gap),
                                                 p, min_run, gidx, xg)
    if strict and gaps:
        raise DataError(f"segment_states: {len(gaps)} gap(s) cannot be filled (max_gap={max_gap}),"
                        f" first: {gaps[0]}; grid frame = row when no frames were dropped")
    if not return_report:
        return states
    edge = _edge_mask(states.valid, ef)
    report = KinematicsReport(rate_hz=rate, cutoff_hz=float(cutoff_hz), order=int(order),
                              padlen=p, edge_frames=ef, lag=lag, max_gap=int(max_gap),
                              n_frames=n, n_invalid=int((~states.valid).sum()),
                              n_filled_coords=int(states.filled.sum()), gaps=gaps, edge=edge,
                              stats=stats)
    return states, report


def _fixed_lag_batch(frames, f, rate, cutoff_hz, order, lag, max_gap, padlen, min_run,
                     time_tol, xg, estimator_params=None, estimator="butterworth"):
    """``FixedLagKinematics`` (Butterworth, or the Kalman: :func:`_kalman_lag_batch`) over a
    whole trial without stepping frame by frame, the same numbers to the bit; None when the
    trial does not qualify (then the caller steps).

    Qualifies: every coordinate measured in every frame and no dropped frame (one run over the
    whole trial, newest resolved frame = newest frame). Frames emitted before the stream's
    LagMap applies (the first ``max(P + 1, Ly, Lx, min_run) - 1 - L``) come from a
    FixedLagKinematics fed the first frames; the frames emitted at the lag while the run is
    long enough come from ``LagMap.rows`` over all sliding windows of the run's forward output
    (``lfilter`` over the run: the streaming forward pass to the bit) and raw samples (the
    stream's kernels); the last L frames are the complete-run result (``_tail_window``, with
    the end pad of ``end_pad_factor`` x P samples), as ``flush`` gives them; angles unwrapped
    by ``_unwrap_rows`` continuing the streaming state."""
    n, C = xg.shape
    L = int(lag)
    if n != len(frames) or not np.isfinite(xg).all():
        return None
    kin = FixedLagKinematics(f, rate, cutoff_hz, order, lag_frames=L, max_gap=max_gap,
                             names=frames.names, floor_y=frames.floor_y, padlen=padlen,
                             min_run=min_run, time_tol=time_tol, estimator=estimator,
                             estimator_params=estimator_params)
    if estimator == "kalman":
        return _kalman_lag_batch(kin, frames, xg)
    P = kin.padlen
    factor = int(kin.estimator_params.get("end_pad_factor", 1))
    lm = LagMap(kin.b, kin.a, P, L, factor * P)
    j_fast = max(0, max(P + 1, lm.Ly, lm.Lx, kin.min_run) - 1 - L)
    n_fast = n - L - j_fast                    # frames emitted at the lag through the map
    if n_fast < 1:
        return None
    parts = []
    for i in range(j_fast + L):                # the stream's first frames: its own code
        out = kin.step(frames.t[i], frames.proximal[i], frames.distal[i])
        if out is not None:
            parts.append(out)
    b, a, zi = kin.b, kin.a, lfilter_zi(kin.b, kin.a)
    ext = np.concatenate([_odd_pad_start(xg, P), xg], axis=0)
    yfe, zf = lfilter(b, a, ext, axis=0, zi=zi[:, None] * ext[0])
    yf = yfe[P:]
    s = len(frames.names)
    run = kin._run
    last_raw, turns = getattr(run, "last_raw", None), getattr(run, "turns", None)
    j_end = n - L                              # first frame of the flush
    # the output, filled in place: the stream's first frames, the map's rows, the flushed tail
    first = _concat(parts, None) if parts else None
    states = _empty_states(frames.t.copy(), frames.names, s, frames.floor_y)
    states.valid[:] = True
    keys = ("proximal", "distal", "com", "com_vel", "com_acc", "angle", "omega", "alpha")
    i0 = 0
    if first is not None:
        i0 = len(first)
        for k in keys + ("valid", "filled"):
            getattr(states, k)[:i0] = getattr(first, k)

    def put(vals):
        nonlocal last_raw, turns, i0
        prox, dist, com, cv, ca, ang, om, al = vals
        angle, last_raw, turns = _unwrap_rows(ang, last_raw, turns)
        i1 = i0 + len(angle)
        for k, v in zip(keys, (prox, dist, com, cv, ca, angle, om, al)):
            getattr(states, k)[i0:i1] = v
        i0 = i1

    put(_split_rows(lm.rows(yf, xg, j_fast + L, n, kin._f2, kin.dt), s))   # newest m = j + L
    if L > 0:
        seq = yf[j_end - 2:]
        y = _tail_window(seq, _odd_pad_end(xg, lm.pad), zf, b, a, zi)
        put(_derive(y[:L + 4], f, kin.dt))
    if i0 != n:
        raise AssertionError(f"kinematics: fixed-lag batch filled {i0} of {n} frames")
    stats = dict(kin.stats)
    stats["frames"] = n
    stats["emitted"] += n - j_fast
    gaps = list(kin.gaps)
    return states, gaps, stats


def _kalman_lag_batch(kin: FixedLagKinematics, frames: SegmentFrames, xg: np.ndarray):
    """The Kalman ``FixedLagKinematics`` kin (new) over a gap-free trial (frames = grid rows
    xg (n, C)), the stream's numbers to the bit: the frames before its one-call step applies
    and the last frame through ``kin.step``, the frames between in one compiled loop of the
    stream's per-frame kernel (``KalmanRun.emit_rows``: ``estimators._kalman_emit`` per frame),
    the stream's bookkeeping of those frames (``_lag_step_fast``'s) set once after it, then
    ``flush`` for the last L frames."""
    n = xg.shape[0]
    L, S = kin.lag, kin.S
    t, prox, dist = frames.t, frames.proximal, frames.distal
    parts = []
    i = 0
    while i < n and kin._fast_record() is None:     # the stream's first frames: its own code
        out = kin.step(t[i], prox[i], dist[i])
        if out is not None:
            parts.append(out)
        i += 1
    i_f, k = i, n - 2                 # frames i_f .. n-2 through the loop (k: its newest)
    R = k + 1 - i_f
    if R >= 1:
        run = kin._run
        j0 = i_f - L                  # emitted by the loop: frames j0 .. k - L
        filled = np.zeros(R, int)
        for j in range(j0, min(i_f, k - L + 1)):      # records from before the loop
            rec = kin._frames[j]
            filled[j - j0] = rec.get("filled", int((rec["status"] == 1).sum()))
        rows = np.empty((R, 13 * S))
        run.emit_rows(np.ascontiguousarray(xg[i_f:k + 1]), L, kin._f2, rows)
        # what _lag_step_fast leaves after frame k
        stats = kin.stats
        stats["frames"] += R
        stats["emitted"] += R
        stats["filled_coords"] += int(filled.sum())
        kin._t_last = float(t[k])
        kin._k = k
        kin._prev_meas = kin._last_idx == k - 1 if R == 1 else np.ones(kin.C, bool)
        kin._prev_val = kin._last_val if R == 1 else xg[k - 1].copy()
        kin._last_val = xg[k].copy()
        kin._last_idx[:] = k
        kin._next_resolve = k + 1
        kin._next_emit = k - L + 1
        run.last_angle = rows[-1, 10 * S:11 * S]
        cut = min(min(kin._next_emit, kin._next_resolve) - 2, k - kin.max_gap - 3)
        for j in range(max(i_f, cut), k + 1):
            kin._frames[j] = {"t": float(t[j]), "x": xg[j].copy(),
                              "status": np.zeros(kin.C, np.int8), "clean": True, "filled": 0,
                              "valid_in": True, "run": run}
        kin._forget_records()
        v5 = rows[:, :10 * S].reshape(R, 5, S, 2)
        v3 = rows[:, 10 * S:].reshape(R, 3, S)
        parts.append(SegmentStates(np.array(t[j0:k - L + 1], float), kin.names, v5[:, 0],
                                   v5[:, 1], v5[:, 2], v5[:, 3], v5[:, 4], v3[:, 0], v3[:, 1],
                                   v3[:, 2], np.ones(R, bool), filled, kin.floor_y))
        i = k + 1
    for i in range(i, n):
        out = kin.step(t[i], prox[i], dist[i])
        if out is not None:
            parts.append(out)
    out = kin.flush()
    if out is not None:
        parts.append(out)
    return _concat(parts, frames), list(kin.gaps), dict(kin.stats)


def _edge_mask(valid: np.ndarray, width: int) -> np.ndarray:
    """True for valid frames within ``width`` frames of a run boundary."""
    n = valid.shape[0]
    edge = np.zeros(n, bool)
    d = np.diff(np.concatenate([[0], valid.astype(np.int8), [0]]))
    for a0, a1 in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
        edge[a0:min(a0 + width, a1)] = True
        edge[max(a1 - width, a0):a1] = True
    return edge


def _concat(parts, frames: SegmentFrames | None) -> SegmentStates:
    def cat(key):
        return np.concatenate([getattr(p, key) for p in parts], axis=0)
    ref = frames if frames is not None else parts[0]
    st = SegmentStates(t=cat("t"), names=ref.names, proximal=cat("proximal"),
                       distal=cat("distal"), com=cat("com"), com_vel=cat("com_vel"),
                       com_acc=cat("com_acc"), angle=cat("angle"), omega=cat("omega"),
                       alpha=cat("alpha"), valid=cat("valid"), filled=cat("filled"),
                       floor_y=ref.floor_y)
    if frames is not None and len(st) != len(frames):
        raise AssertionError(f"kinematics: streaming emitted {len(st)} of {len(frames)} frames")
    return st


def _zero_phase_states(frames, f, rate, cutoff_hz, order, max_gap, padlen, min_run, gidx, xg):
    """The zero-phase batch (module docstring, steps 2-5) over the grid xg: gaps filled
    (:func:`fill_gaps`; a grid with no missing value is its own filled grid), then every run of
    at least ``min_run`` frames through one compiled pass (:func:`_zero_phase_runs`: the
    forward-backward Butterworth, the 5-point derivatives and the unwrapped angles written into
    the output arrays, NaN outside the runs)."""
    names = frames.names
    s = len(names)
    dt = 1.0 / rate
    b, a = butter_coefficients(rate, cutoff_hz, order)
    ng = xg.shape[0]
    gaps = []
    if np.isfinite(xg).all():       # nothing to fill (fill_gaps would return a copy of xg)
        filled, n_filled, valid_in = xg, np.zeros(ng, int), np.ones(ng, bool)
    else:
        filled, was_filled, bad, raw_gaps = fill_gaps(xg, max_gap)
        for c, g0, g1, kind in raw_gaps:
            seg, ep, ax = _coord_label(c, names)
            gaps.append(Gap(seg, ep, ax, g0, g1, kind))
        valid_in = ~bad.any(axis=1)
        n_filled = was_filled.sum(axis=1).astype(int)
    d = np.diff(np.concatenate([[0], valid_in.astype(np.int8), [0]]))
    r0s, r1s = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    keep = r1s - r0s >= min_run     # shorter runs are too short to filter: stay invalid
    out = SegmentStates(t=np.full(ng, np.nan), names=names, proximal=np.empty((ng, s, 2)),
                        distal=np.empty((ng, s, 2)), com=np.empty((ng, s, 2)),
                        com_vel=np.empty((ng, s, 2)), com_acc=np.empty((ng, s, 2)),
                        angle=np.empty((ng, s)), omega=np.empty((ng, s)),
                        alpha=np.empty((ng, s)), valid=np.empty(ng, bool), filled=n_filled,
                        floor_y=frames.floor_y)
    if a[0] != 1.0:                 # lfilter's normalisation (butter gives a[0] = 1)
        b, a = b / a[0], a / a[0]
    _zero_phase_runs(np.ascontiguousarray(filled, dtype=float), r0s[keep].astype(np.int64),
                     r1s[keep].astype(np.int64), int(padlen), b, a, lfilter_zi(b, a),
                     np.repeat(np.asarray(f, float), 2), _stencils(dt), out.valid,
                     *(v.reshape(ng, -1) for v in (out.proximal, out.distal, out.com,
                                                    out.com_vel, out.com_acc)),
                     out.angle, out.omega, out.alpha)
    # rows of the real frames (all of them when no frame was dropped: no copy)
    st = out if ng == len(frames) else out.take(gidx)
    st.t = frames.t.copy()
    stats = {"frames": len(frames), "invalid": int((~st.valid).sum()),
             "short_run": int((~st.valid & valid_in[gidx]).sum()),
             "filled_coords": int(st.filled.sum()),
             "dropped_frames": int(ng - len(frames)), "long_gaps": len(gaps)}
    return st, gaps, stats
