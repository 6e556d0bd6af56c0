"""Mechanical energy expenditure per gait cycle (Aleshinsky 1986; MODEL.md "Energetics").

MEE_j = integral over one gait cycle of |P_j| dt, with P_j = M_j (omega_child - omega_parent) the
joint power of the inverse dynamics; MEE = sum_j MEE_j over all joints. Per joint also the
positive work W+_j = integral of max(P_j, 0) and the negative work W-_j = integral of min(P_j, 0)
(<= 0), so MEE_j = W+_j - W-_j exactly.

Quadrature: the trapezoidal rule on the samples of |P|, max(P, 0) and min(P, 0), i.e. the exact
integral of the piecewise-linear interpolant of those sample values. Cycle bounds (e.g. right heel
strikes, given by the caller) may fall between samples: the interpolant is integrated up to the
bound, so a cycle's value does not depend on where the frames happen to fall.

The batch ``mee_per_cycle`` and the streaming ``MeeAccumulator`` run the same arithmetic in the
same order and return identical numbers (tested).

NaN power (frames the inverse dynamics rejected): ``nan="propagate"`` (default) makes a joint's
values of a cycle NaN if any interval of that cycle touches a NaN sample of that joint (and
counts those intervals); ``nan="skip"`` drops every sample with a NaN in any joint, so the
trapezoid bridges the gap (counted as ``skipped``).
"""

from __future__ import annotations

import functools
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._jit import kernel
from .errors import ConfigError, DataError


@kernel
def _mee_sample(p, dt, g0, b0, c0, k0, has_prev, g, bad, C, K):
    """One power sample p (J,) of the streaming MEE: g (3 J) = |P|, max(P, 0), min(P, 0) per
    joint with NaN -> 0 and bad (J,) its NaN flags; with a previous sample
    (g0, b0, its cumulative integrals c0 (3 J) and NaN counts k0 (J,)) dt seconds before, the
    trapezoid increments ``0.5 (g0 + g) dt`` (0 on an interval touching a NaN)
    added to c0 into C, and k0 + the NaN interval flags into K; without one C = 0, K = 0."""
    J = p.shape[0]
    for j in range(J):
        x = p[j]
        if x - x == 0.0:
            g[3 * j] = abs(x)
            g[3 * j + 1] = x if x > 0.0 else 0.0
            g[3 * j + 2] = x if x < 0.0 else 0.0
            bad[j] = False
        else:
            g[3 * j] = 0.0
            g[3 * j + 1] = 0.0
            g[3 * j + 2] = 0.0
            bad[j] = True
    for j in range(J):
        if not has_prev:
            C[3 * j] = C[3 * j + 1] = C[3 * j + 2] = 0.0
            K[j] = 0
        elif b0[j] or bad[j]:
            for q in range(3 * j, 3 * j + 3):
                C[q] = c0[q] + 0.0
            K[j] = k0[j] + 1
        else:
            for q in range(3 * j, 3 * j + 3):
                C[q] = c0[q] + 0.5 * (g0[q] + g[q]) * dt
            K[j] = k0[j]


@dataclass
class CycleMee:
    """One gait cycle [start, end]: per joint (J,) MEE, positive and negative work (J), total."""

    start: float
    end: float
    mee: np.ndarray
    positive: np.ndarray
    negative: np.ndarray
    total: float
    nan_intervals: np.ndarray


@dataclass
class MeeResult:
    """Batch result over C cycles: start, end (C,), mee/positive/negative (C, J), total (C,),
    nan_intervals (C, J); dropped = cycles whose bounds fall outside the samples; skipped =
    samples dropped by nan="skip"."""

    joint_names: tuple[str, ...] | None
    start: np.ndarray
    end: np.ndarray
    mee: np.ndarray
    positive: np.ndarray
    negative: np.ndarray
    total: np.ndarray
    nan_intervals: np.ndarray
    dropped: int
    skipped: int

    def __len__(self) -> int:
        return int(self.start.shape[0])

    def cycle(self, i: int) -> CycleMee:
        return CycleMee(float(self.start[i]), float(self.end[i]), self.mee[i], self.positive[i],
                        self.negative[i], float(self.total[i]), self.nan_intervals[i])


@kernel
def _mee_rows(t, P, G, bad, C, K):
    """:func:`_mee_sample` over the samples t (N,), P (N, J) in order (the batch's loop of the
    streaming sample kernel, so the same numbers): G (N, 3 J) the transformed samples, bad
    (N, J) their NaN flags, C (N, 3 J) the cumulative trapezoid integrals from t[0] and K (N, J)
    the cumulative NaN interval counts, each row the state after its sample."""
    for r in range(t.shape[0]):
        q = r - 1 if r > 0 else 0
        _mee_sample(P[r], t[r] - t[q], G[q], bad[q], C[q], K[q], r > 0, G[r], bad[r], C[r],
                    K[r])


def _partial(t0, g0, t1, g1, tau):
    """Integral of the linear interpolant of (t0,g0)-(t1,g1) from t0 to tau (t0 <= tau <= t1)."""
    gt = g0 + (g1 - g0) * ((tau - t0) / (t1 - t0))
    return 0.5 * (g0 + gt) * (tau - t0)


def _cycle(start, end, ca, ka, cb, kb, nan_mode) -> CycleMee:
    v = cb - ca
    nk = kb - ka
    if nan_mode == "propagate":
        v = np.where((nk > 0)[:, None], np.nan, v)
    return CycleMee(float(start), float(end), v[:, 0], v[:, 1], v[:, 2], float(v[:, 0].sum()), nk)


def _check_nan_mode(nan):
    if nan not in ("propagate", "skip"):
        raise ConfigError(f"energetics: nan={nan!r}, expected 'propagate' or 'skip'")


def mee_per_cycle(t, power, cycle_bounds, joint_names=None, nan: str = "propagate") -> MeeResult:
    """MEE per gait cycle (Aleshinsky; MODEL.md "Energetics"), batch.

    t (N,) strictly increasing s; power (N, J) W (``IDResult.joint_power``); cycle_bounds (B,)
    strictly increasing times (e.g. right heel strikes): cycles are [b_i, b_i+1]; or (C, 2)
    (start, end) pairs, e.g. ``gait.cycle_bounds(events, "r")``. Cycles with a bound outside
    [t[0], t[-1]] are dropped (counted).
    """
    _check_nan_mode(nan)
    t = np.asarray(t, float)
    P = np.asarray(power, float)
    b = np.asarray(cycle_bounds, float)
    if b.ndim == 2 and b.shape[1] == 2:
        pairs = b
        if not np.all(np.isfinite(b)) or not np.all(b[:, 1] > b[:, 0]):
            raise DataError(f"mee_per_cycle: cycle (start, end) pairs must be finite with "
                            f"end > start, got {b.tolist()}")
    elif b.ndim <= 1:
        b = b.ravel()
        pairs = None
    else:
        raise DataError(f"mee_per_cycle: cycle_bounds of shape {b.shape}; expected (B,) bound "
                        f"times or (C, 2) pairs")
    if P.ndim != 2 or t.ndim != 1 or P.shape[0] != t.shape[0]:
        raise DataError(f"mee_per_cycle: power shape {P.shape} and t shape {t.shape}; expected "
                        f"(N, J) and (N,)")
    if not np.all(np.isfinite(t)) or (t.size > 1 and not np.all(np.diff(t) > 0)):
        raise DataError("mee_per_cycle: t must be finite and strictly increasing")
    if pairs is None and (not np.all(np.isfinite(b)) or (b.size > 1 and not np.all(np.diff(b) > 0))):
        raise DataError(f"mee_per_cycle: cycle_bounds must be finite and strictly increasing, "
                        f"got {b}")
    J = P.shape[1]
    skipped = 0
    if nan == "skip":
        keep = np.isfinite(P).all(axis=1)
        skipped = int(np.count_nonzero(~keep))
        t, P = t[keep], P[keep]
    N = t.shape[0]
    Gs, bad_s = np.empty((N, J, 3)), np.empty((N, J), np.bool_)
    C, K = np.empty((N, J, 3)), np.empty((N, J), np.int64)
    _mee_rows(np.ascontiguousarray(t), np.ascontiguousarray(P), Gs.reshape(N, 3 * J), bad_s,
              C.reshape(N, 3 * J), K)
    if pairs is None:
        pairs = np.stack([b[:-1], b[1:]], axis=1) if b.size > 1 else np.zeros((0, 2))
    pairs = np.asarray(pairs, float).reshape(-1, 2)
    if N >= 2:
        keep = (pairs[:, 0] >= t[0]) & (pairs[:, 1] <= t[-1])
    else:
        keep = np.zeros(len(pairs), bool)
    dropped = int(np.count_nonzero(~keep))
    pairs = pairs[keep]
    C_ = len(pairs)
    if not C_:
        z = np.zeros((0, J))
        return MeeResult(tuple(joint_names) if joint_names is not None else None, np.zeros(0),
                         np.zeros(0), z, z.copy(), z.copy(), np.zeros(0), z.copy(), dropped,
                         skipped)
    # the cumulative integrals and NaN counts at every bound (both ends of every cycle at once:
    # the same elementwise operations as the stream's ``close_cycle``, so the same numbers)
    tau = pairs.reshape(-1)
    k = np.clip(np.searchsorted(t, tau, side="right") - 1, 0, N - 2)
    part = _partial(t[k][:, None, None], Gs[k], t[k + 1][:, None, None], Gs[k + 1],
                    tau[:, None, None])
    bi = bad_s[k] | bad_s[k + 1]
    part = np.where(bi[..., None], 0.0, part)
    cv = (C[k] + part).reshape(C_, 2, J, 3)
    kv = (K[k] + (bi & (tau > t[k])[:, None])).reshape(C_, 2, J)
    v = cv[:, 1] - cv[:, 0]                     # _cycle's rule, every cycle
    nk = kv[:, 1] - kv[:, 0]
    if nan == "propagate":
        v = np.where((nk > 0)[..., None], np.nan, v)
    total = np.array([float(v[i, :, 0].sum()) for i in range(C_)])   # _cycle's sum, per cycle
    return MeeResult(tuple(joint_names) if joint_names is not None else None,
                     pairs[:, 0].copy(), pairs[:, 1].copy(), v[..., 0].copy(), v[..., 1].copy(),
                     v[..., 2].copy(), total, nk, dropped, skipped)


@dataclass(frozen=True)
class MeeParams:
    """Parameters of the energetics stage (core/stages.py protocol): number of joints J, their
    names, the NaN treatment (module docstring) and the history kept for late bounds (s)."""

    n_joints: int
    joint_names: tuple[str, ...] | None = None
    nan: str = "propagate"
    history: float = 10.0

    def __post_init__(self) -> None:
        _check_nan_mode(self.nan)
        if int(self.n_joints) <= 0:
            raise ConfigError(f"MeeAccumulator: n_joints must be positive, got {self.n_joints}")
        if not self.history > 0:
            raise ConfigError(f"MeeAccumulator: history must be > 0 s, got {self.history}")
        object.__setattr__(self, "n_joints", int(self.n_joints))
        object.__setattr__(self, "history", float(self.history))
        if self.joint_names is not None:
            object.__setattr__(self, "joint_names", tuple(self.joint_names))


@dataclass(frozen=True)
class MeeSample:
    """The energetics stage's input: cycle bounds that became known (e.g. right heel strikes,
    possibly in the past or the future; applied first, in order) and one power sample (t, (J,)
    W; both None for bounds only)."""

    t: float | None = None
    power: Any = None
    bounds: tuple[float, ...] = ()


@dataclass(frozen=True)
class MeeState:
    """State of the energetics stage: the kept samples (times, transformed values, NaN masks,
    cumulative integrals and NaN counts), bounds not yet reached, the open cycle's start, the
    last bound, the first sample time and the dropped / skipped counters."""

    t: tuple = ()
    g: tuple = ()
    bad: tuple = ()
    C: tuple = ()
    K: tuple = ()
    pending: tuple = ()
    open: tuple | None = None
    open_invalid: bool = False
    last_bound: float | None = None
    first_t: float | None = None
    dropped: int = 0
    skipped: int = 0


@functools.lru_cache(maxsize=1)
def _warm_kernels() -> bool:
    """Compile (or load from numba's cache) :func:`_mee_sample` once per process, before the
    first live sample."""
    g, c = np.zeros(3), np.zeros(3)
    bad, k = np.zeros(1, np.bool_), np.zeros(1, np.int64)
    _mee_sample(np.ones(1), 0.01, g, bad, c, k, True, g.copy(), bad.copy(), c.copy(), k.copy())
    _mee_rows(np.arange(2.0), np.ones((2, 1)), np.zeros((2, 3)), np.zeros((2, 1), np.bool_),
              np.zeros((2, 3)), np.zeros((2, 1), np.int64))
    return True


class MeeAccumulator:
    """Streaming MEE per gait cycle, the energetics stage (core/stages.py): ``step(MeeSample)``
    per frame (cycle bounds first, then the power sample) returns the cycles completed;
    ``flush()`` at the end of the data counts the cycles that cannot complete (as the batch
    counts them dropped). Same quadrature, same numbers as ``mee_per_cycle``.

    Older shapes, kept as wrappers: ``step(t, power)`` for a sample alone and
    ``close_cycle(t)`` for a bound alone (may be a time already passed, within ``history``
    seconds, or a time not yet reached; returns the cycle it completes now, or None).
    """

    def __init__(self, n_joints: int, joint_names=None, nan: str = "propagate",
                 history: float = 10.0):
        self.params = MeeParams(n_joints, joint_names, nan, history)
        self.J = self.params.n_joints
        self.joint_names = self.params.joint_names
        self.nan = nan
        self.history = self.params.history
        self._t: deque = deque()     # sample times
        # per sample, arrays (joint-major, as (J, 3) rows flattened):
        self._g: deque = deque()     # 3J transformed samples |P|, max(P,0), min(P,0)
        self._bad: deque = deque()   # J NaN flags
        self._C: deque = deque()     # 3J cumulative integrals at the samples
        self._K: deque = deque()     # J cumulative NaN-interval counts
        self._pending: list[float] = []
        self._open: tuple | None = None    # (time, C, K) of the open cycle's start bound
        self._open_invalid = False
        self._last_bound: float | None = None
        self._first_t: float | None = None
        self.dropped = 0
        self.skipped = 0
        _warm_kernels()

    @classmethod
    def from_params(cls, params: MeeParams) -> "MeeAccumulator":
        return cls(params.n_joints, params.joint_names, params.nan, params.history)

    @property
    def state(self) -> MeeState:
        """A snapshot of the stage's state (arrays copied)."""
        cp = lambda d: tuple(tuple(x.tolist()) for x in d)   # noqa: E731
        op = None if self._open is None else (self._open[0], self._open[1].copy(),
                                              self._open[2].copy())
        return MeeState(tuple(self._t), cp(self._g), cp(self._bad), cp(self._C), cp(self._K),
                        tuple(self._pending), op, self._open_invalid, self._last_bound,
                        self._first_t, self.dropped, self.skipped)

    @classmethod
    def from_state(cls, params: MeeParams, state: MeeState) -> "MeeAccumulator":
        acc = cls.from_params(params)
        acc._t = deque(state.t)
        acc._g, acc._bad, acc._C, acc._K = (
            deque(np.array(x, dtype) for x in d) for d, dtype in (
                (state.g, float), (state.bad, np.bool_), (state.C, float), (state.K, np.int64)))
        acc._pending = list(state.pending)
        acc._open = None if state.open is None else (state.open[0], state.open[1].copy(),
                                                     state.open[2].copy())
        acc._open_invalid, acc._last_bound = state.open_invalid, state.last_bound
        acc._first_t, acc.dropped, acc.skipped = state.first_t, state.dropped, state.skipped
        return acc

    def flush(self) -> list[CycleMee]:
        """End of data: bounds never reached end cycles that cannot complete; they are counted
        in ``dropped`` (as ``mee_per_cycle`` drops a cycle whose end lies beyond the last
        sample) and forgotten. Returns [] (no cycle completes without samples)."""
        if self._pending:
            self.dropped += len(self._pending) - (0 if (self._last_bound is not None) else 1)
            self._last_bound = self._pending[-1]
            self._pending = []
            self._open, self._open_invalid = None, False
        return []

    def step(self, t, power=None) -> list[CycleMee]:
        """Add a MeeSample (bounds, then its power sample), or one sample (time s, power (J,)
        W); returns the cycles completed."""
        if isinstance(t, MeeSample):
            return self.put(t.t, t.power, t.bounds)
        return self._sample(t, power)

    def put(self, t, power, bounds=()) -> list[CycleMee]:
        """``step`` of the MeeSample with these fields (without building one)."""
        out = []
        for b in bounds:
            c = self.close_cycle(b)
            if c is not None:
                out.append(c)
        if t is not None:
            out.extend(self._sample(t, power))
        return out

    def _sample(self, t: float, power) -> list[CycleMee]:
        t = float(t)
        # (a fresh C-ordered float64 array: the type _mee_sample was compiled for, whatever the
        # power's memory, e.g. a field of a read-only structured record)
        p = np.array(power, float).reshape(-1)
        if p.shape != (self.J,):
            raise DataError(f"MeeAccumulator.step: power has {p.size} values, expected {self.J}")
        if not np.isfinite(t):
            raise DataError(f"MeeAccumulator.step: time {t} is not finite")
        if self._t and not t > self._t[-1]:
            raise DataError(f"MeeAccumulator.step: time {t} does not increase "
                            f"(last {self._t[-1]})")
        if self.nan == "skip" and not np.isfinite(p).all():
            self.skipped += 1
            return []
        # |P|, max(P, 0), min(P, 0) per joint with NaN -> 0 (``_transform``); the increments
        # and sums are the batch's (``_increment``, cumsum), element by element (_mee_sample)
        J = self.J
        g = np.empty(3 * J)
        bad = np.empty(J, np.bool_)
        C = np.empty(3 * J)
        K = np.empty(J, np.int64)
        if self._t:
            _mee_sample(p, t - self._t[-1], self._g[-1], self._bad[-1], self._C[-1],
                        self._K[-1], True, g, bad, C, K)
        else:
            self._first_t = t
            _mee_sample(p, 0.0, g, bad, C, K, False, g, bad, C, K)
        self._t.append(t)
        self._g.append(g)
        self._bad.append(bad)
        self._C.append(C)
        self._K.append(K)
        out = []
        while self._pending and self._pending[0] <= t:
            c = self._resolve(self._pending.pop(0))
            if c is not None:
                out.append(c)
        self._trim()
        return out

    def close_cycle(self, t: float) -> CycleMee | None:
        """Mark a cycle bound at time t (e.g. a right heel strike)."""
        t = float(t)
        if not np.isfinite(t):
            raise DataError(f"MeeAccumulator.close_cycle: time {t} is not finite")
        last = self._pending[-1] if self._pending else self._last_bound
        if last is not None and not t > last:
            raise DataError(f"MeeAccumulator.close_cycle: bound {t} does not follow the previous "
                            f"bound {last}")
        if not self._t or t > self._t[-1]:
            self._pending.append(t)     # not reached yet: completed by a later step()
            return None
        return self._resolve(t)

    def _value(self, tau):
        ts = self._t
        n = len(ts)
        J = self.J
        if n < 2:
            return np.array(self._C[0]).reshape(J, 3), np.array(self._K[0])
        # index of the interval [t_k, t_k+1] holding tau (the last one if tau == t_last)
        arr = np.fromiter(ts, float, n)
        k = int(np.searchsorted(arr, tau, side="right")) - 1
        k = min(max(k, 0), n - 2)
        t0, t1 = ts[k], ts[k + 1]
        g0 = np.array(self._g[k]).reshape(J, 3)
        g1 = np.array(self._g[k + 1]).reshape(J, 3)
        bi = np.array(self._bad[k]) | np.array(self._bad[k + 1])
        part = np.where(bi[:, None], 0.0, _partial(t0, g0, t1, g1, tau))
        return (np.array(self._C[k]).reshape(J, 3) + part,
                np.array(self._K[k]) + (bi & (tau > t0)))

    def _resolve(self, tau) -> CycleMee | None:
        self._last_bound = tau
        if tau < self._first_t:
            # before the first sample (as a batch bound outside the data): cycle not complete
            if self._open is not None or self._open_invalid:
                self.dropped += 1
            self._open, self._open_invalid = None, True
            return None
        if tau < self._t[0]:
            raise DataError(f"MeeAccumulator.close_cycle: bound {tau} is older than the kept "
                            f"history (from {self._t[0]}); raise history=")
        C, K = self._value(tau)
        out = None
        if self._open is not None:
            ts, Ca, Ka = self._open
            out = _cycle(ts, tau, Ca, Ka, C, K, self.nan)
        elif self._open_invalid:
            self.dropped += 1
        self._open, self._open_invalid = (tau, C, K), False
        return out

    def _trim(self):
        limit = self._t[-1] - self.history
        while len(self._t) > 2 and self._t[1] <= limit:
            for d in (self._t, self._g, self._bad, self._C, self._K):
                d.popleft()
