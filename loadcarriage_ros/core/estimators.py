"""Streaming estimators of segment kinematics: the filter stage of :class:`FixedLagKinematics`.

:class:`~loadcarriage_ros.core.kinematics.FixedLagKinematics` does the time base, gap filling,
runs and emission (kinematics module docstring, steps 1-3); the *filter stage* turns the filled
endpoint coordinates of a run into positions and their derivatives at a fixed lag L behind the
newest frame. Three estimators, selected by ``kinematics.estimator`` (config/pipeline.yaml):

``butterworth``
    The zero-phase Butterworth of the data so far, the end extended by odd reflection
    (kinematics module docstring, steps 4-5; ``kinematics._Run``). Its infinite-lag limit is the
    paper's offline filter; at a short lag the odd reflection (a point-symmetric continuation of
    the last samples) stands in for the unknown future.

    ``end_pad_factor`` (default 1: the emitted state is then exactly the zero-phase Butterworth of
    the data so far, P = edge_frames samples of odd reflection at each end): the end pad is
    ``end_pad_factor * P`` samples instead (``kinematics._Run(factor=...)``; its ``LagMap`` is
    built for the longer reflection, so the stream and the batch keep the one-product fast
    path). The backward pass starts
    at the pad's end from the steady state of a *constant*; a moving segment is not one, and
    after P samples 1 % of that start transient is still there, which at a short lag is a
    visible error in the accelerations (0.16 m/s^2 on uniform motion at lag 6, 120 Hz); after
    2P samples it is 1e-4 (the same reason the predictive extension is 2P long). The
    infinite-lag limit is unchanged. With 2, on the recorded trials at 50 ms and 120 Hz the
    joint moments' error falls from 4.42 to 3.96 % (gait2354) and from 5.91 to 4.18 %
    (walking5) of range (bench/bench_accuracy.py, ``butterworth:end_pad_factor=2``).

``kalman`` (default, chosen by leaving one trial out: ``loo --estimator``): fixed-lag Kalman/RTS smoother
    (:class:`KalmanModel`, :class:`KalmanRun`).
    Per coordinate, a chain of ``n = kalman_order`` integrators driven by white noise
    (n = 3: constant acceleration, white jerk; n = 4, the default: constant jerk, white snap) and
    observed in white noise of variance ``r``. State ``s = (x, x', ..., x^(n-1))``,
    ``s_{k+1} = F s_k + w``, ``F = exp(A dt)`` (A the shift matrix), the exact discretised process
    noise ``Q_ij = q dt^(2n-i-j-1) / ((n-1-i)! (n-1-j)! (2n-i-j-1))`` (Bar-Shalom, Li &
    Kirubarajan 2001, "Estimation with Applications to Tracking", sec. 6.2-6.3), measurement
    ``z = x + v``. Filter: ``s-_k = F s_{k-1}``, ``K_k = P-_k H' / (H P-_k H' + r)``,
    ``s_k = s-_k + K_k (z_k - s-_k[0])``. Fixed-lag smoothing by the Rauch-Tung-Striebel
    backward pass over the last L frames from the newest filtered state:
    ``s^_j = s_j + G_j (s^_{j+1} - s-_{j+1})``, ``G_j = P_j F' (P-_{j+1})^-1`` (Rauch, Tung &
    Striebel 1965). The model is linear time-invariant and every coordinate shares it, so the gain
    sequences K_k, G_k (time-varying from the run's start prior, then constant at the steady
    state, the solution of the discrete Riccati equation) are computed once per model and every
    frame costs one (n x n)(n x C) product plus L of them.

    **Noise rule.** The steady-state RTS smoother of an n-fold integrated white noise (spectral
    density q) seen in white noise of density ``r dt`` is the Wiener smoother
    ``1 / (1 + (r dt / q) w^(2n))``: a zero-phase Butterworth-squared response of order n
    (Kalman & Bucy 1961; the smoothing-spline/Butterworth equivalence). So ``q = r dt wc^(2n)``
    with ``wc = (2/dt) tan(pi fc dt)`` (the bilinear pre-warped cut-off of the digital
    Butterworth) puts its half-power point at the paper's ``cutoff_hz``: with n = 4 the infinite
    lag limit is the same 8th-power response as the paper's 4th-order filtfilt. The sampled
    smoother is a little wider than the continuous one (gain 0.52 at 6 Hz at 120 Hz, 0.57 at
    60 Hz), so q is then refined by bisection on log q until the discrete steady-state smoother's
    gain at ``cutoff_hz`` is exactly 1/2 (:meth:`KalmanModel.smoother_gain`). Only the ratio
    q/r enters the gains once the start transient is over; ``r = kalman_noise_m ** 2`` sets the
    start prior (``P0 = diag(r, (1 m/s)^2, (20 m/s^2)^2, ...)``, the position known to the marker
    noise, the derivatives to gait's physical range). ``kalman_noise_m`` (default 1.5 mm) lies
    between the RMS residuals of the raw endpoint coordinates about their 6 Hz zero-phase result
    on the two shared trials, 0.85 mm (gait2354, 60 Hz) and 1.83 mm (walking5, 250 Hz), which
    bench/bench_accuracy.py prints.
    Positions, velocities and accelerations come from the state itself, not from differences.

``predictive``: Butterworth with a stride-matched end extension (:func:`make_predictive_run`)
    The same zero-phase Butterworth as ``butterworth``, but the unknown future past the newest
    frame k is predicted from the stride before instead of by odd reflection ("analog"
    forecasting, Lorenz 1969, applied to the periodicity of gait): among the frames c with
    ``k - c`` in ``[predict_min_stride_s, predict_max_stride_s]`` (and c at least the pad length
    P back) the one whose last ``W = predict_match_s * rate`` frames best match the newest W
    frames, all coordinates together, each relative to its own value at the window's end
    (sum of squares), is chosen, and the extension is ``x_k + (x_{c+m} - x_c) + b m``,
    m = 1..2P (twice the Butterworth pad, so that the backward pass starts where the filter's
    transient has decayed to 1e-4), ``b`` the least-squares slope of the difference between the
    two windows (intercept fixed at the junction: continuous position, matched velocity). A match
    worse than ``predict_max_rms_m`` RMS per coordinate falls back to the odd reflection.
    Before one stride of history exists the odd reflection is used (``stats['predict_fallback']``
    counts those emissions). Its infinite-lag limit is exactly the paper's filter; at a short lag
    its error is the stride-to-stride variability of the walking, not the shape of the
    extension, so it is at its best on steady walking (treadmill) and no better than
    ``butterworth`` on the first stride of a stream or at a change of pace.

**Stated error bounds** (test/test_estimators.py; RMS error against the *true* motion, % of
its range, 1 mm marker noise, 120 Hz): position / COM velocity / COM acceleration, for a
gait-like periodic motion (1.1 s stride, harmonics 1-5; ``BOUNDS`` "periodic") and for the
same harmonics on a stride time drifting 1.0-1.2 s with +-15 % amplitude modulation, so that
no stride repeats (``BOUNDS`` "varying")

=============  ==================  ==================  ==================  ==================
estimator      periodic, lag 6     periodic, lag 24    varying, lag 6      varying, lag 24
=============  ==================  ==================  ==================  ==================
butterworth    0.45 / 2.6 / 5.0    0.25 / 0.8 / 2.3    0.4 / 2.0 / 3.7     0.2 / 0.6 / 1.6
(pad x 2)      0.45 / 2.6 / 5.0    0.25 / 0.8 / 2.3    0.4 / 2.0 / 3.7     0.2 / 0.6 / 1.6
kalman         0.3 / 1.3 / 4.5     0.25 / 0.8 / 2.2    0.25 / 1.0 / 3.3    0.2 / 0.6 / 1.5
predictive     0.25 / 1.1 / 3.6    0.25 / 0.8 / 2.0    0.3 / 1.3 / 3.7     0.2 / 0.6 / 1.5
=============  ==================  ==================  ==================  ==================

On uniform motion (``UNIFORM_BOUNDS``) the Kalman is exact to rounding at every lag; the
Butterworth (and the predictive fallback) keeps the residual of its backward pass's start from
a constant's steady state at the pad's end (0.17 mm, 8 mm/s, 0.16 m/s^2 at worst at lag 6),
200 times less with ``end_pad_factor: 2`` (2e-6 m, 4e-5 m/s, 3e-3 m/s^2).
The Kalman (order 4) also tracks any cubic exactly (zero steady-state error of a type-4 loop) at
every lag, which the odd reflection cannot; the predictive one equals the whole-trial zero-phase
Butterworth on exactly periodic motion at any lag once it has a stride of history.

**Against the zero-phase result at 200 ms** (bench/bench_accuracy.py) every estimator is at least
as close as the Butterworth on both recorded trials (and on the bench's looped cycle once its
join is made seamless). The Kalman's state derivatives are not the cause of any difference
from the reference: they equal the reference's 5-point stencil applied to the Kalman's own
smoothed positions to 1e-4 % of range (test). What differs is the treatment of the unseen
future: the RTS smoother's fixed-lag estimate converges in the lag faster than the odd
reflection on the smooth motion, but lets through more of the residual above the cut-off
(noise, fast transients: bench ``limits``, 0.25 against 0.10 % of the COM accelerations' range
at 200 ms on gait2354, where the Butterworth's smooth-motion part is the larger one, 0.69
against the Kalman's 0.31 %).

Each estimator is causal with the declared algorithmic lag ``lag_frames`` (frame j is emitted when
frame j + L arrives). ``segment_states(..., lag=L, estimator=...)`` runs the very same classes, so
batch and streaming agree to rounding.
"""

from __future__ import annotations

import functools
import math
from typing import Any, Mapping

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from ._jit import kernel
from .errors import ConfigError
from .kinematics import _pva_row, _unwrap_row

__all__ = ["ESTIMATORS", "ESTIMATOR_DEFAULTS", "KalmanModel", "KalmanRun", "kalman_model",
           "make_predictive_run", "check_estimator"]

ESTIMATORS = ("butterworth", "kalman", "predictive")

#: Parameters of each estimator and their defaults (config/pipeline.yaml, section kinematics).
ESTIMATOR_DEFAULTS: dict[str, dict[str, Any]] = {
    "butterworth": {"end_pad_factor": 1},
    "kalman": {"kalman_order": 4, "kalman_noise_m": 0.0015},
    "predictive": {"predict_match_s": 0.25, "predict_min_stride_s": 0.8,
                   "predict_max_stride_s": 1.6, "predict_max_rms_m": 0.02, "end_pad_factor": 1},
}

ALL_KEYS = tuple(dict.fromkeys(k for d in ESTIMATOR_DEFAULTS.values() for k in d))


def check_estimator(name: str, params: Mapping[str, Any] | None, where: str = "kinematics"):
    """Validated ``(name, params)`` (defaults filled in); ConfigError naming the key otherwise.

    Keys of other estimators are accepted and ignored (one config file serves all estimators).
    """
    if name not in ESTIMATORS:
        raise ConfigError(f"{where}.estimator = {name!r}, expected one of {list(ESTIMATORS)}")
    params = dict(params or {})
    for key in params:
        if key not in ALL_KEYS:
            raise ConfigError(f"{where}.{key}: unknown estimator parameter; known: "
                              f"{sorted(ALL_KEYS)}")
    out = dict(ESTIMATOR_DEFAULTS[name])
    out.update({k: v for k, v in params.items() if k in out and v is not None})

    def num(key, lo, hi, integer=False):
        v = out[key]
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        if ok and integer:
            ok = float(v).is_integer()
        if not (ok and lo <= v <= hi):
            kind = "an integer" if integer else "a number"
            raise ConfigError(f"{where}.{key} = {v!r}, expected {kind} in {lo:g}..{hi:g}")
        out[key] = int(v) if integer else float(v)

    if "end_pad_factor" in out:
        num("end_pad_factor", 1, 4, integer=True)
    if name == "kalman":
        num("kalman_order", 3, 5, integer=True)
        num("kalman_noise_m", 1e-5, 0.05)
    elif name == "predictive":
        num("predict_match_s", 0.02, 1.0)
        num("predict_min_stride_s", 0.2, 3.0)
        num("predict_max_stride_s", 0.2, 4.0)
        num("predict_max_rms_m", 1e-4, 1.0)
        if out["predict_max_stride_s"] <= out["predict_min_stride_s"]:
            raise ConfigError(f"{where}.predict_max_stride_s = {out['predict_max_stride_s']:g} "
                              f"must exceed predict_min_stride_s = "
                              f"{out['predict_min_stride_s']:g}")
    return name, out


# ----------------------------------------------------------------------------- Kalman / RTS
class KalmanModel:
    """The integrator-chain model of one coordinate and its precomputed gain sequences.

    ``K[i]``, ``G[i]`` are the filter and smoother gains at run index i (0 = the run's first
    sample) up to convergence to the steady state (``K[-1]``, ``G[-1]`` are used from there on).
    """

    def __init__(self, rate_hz: float, cutoff_hz: float, order: int = 4, noise_m: float = 0.0015,
                 tol: float = 1e-13, max_steps: int = 5000):
        n = int(order)
        dt = 1.0 / float(rate_hz)
        self.n, self.dt = n, dt
        self.F = expm(np.diag(np.ones(n - 1), 1) * dt)
        wc = 2.0 / dt * math.tan(math.pi * cutoff_hz * dt)
        self.r = float(noise_m) ** 2
        self.q_rule = self.r * dt * wc ** (2 * n)
        H = np.zeros((1, n))
        H[0, 0] = 1.0
        self.q = self._calibrate(cutoff_hz, H)
        Q = self._q_matrix(self.q)
        self.Q = Q
        # start prior: position from the first sample, derivatives within gait's range
        spread = [1.0, 20.0, 500.0, 1.0e4]
        p0 = np.diag([self.r] + [s ** 2 for s in spread[:n - 1]])
        # the filter at the first sample: update of the prior mean (x0, 0, ...) with z0
        Ks, Ps = [], []
        pp = p0
        Pp_next = []
        for _ in range(max_steps):
            k = pp[:, :1] / (pp[0, 0] + self.r)
            pf = pp - k @ pp[:1, :]
            pf = 0.5 * (pf + pf.T)
            Ks.append(k[:, 0].copy())
            Ps.append(pf)
            pp = self.F @ pf @ self.F.T + Q
            Pp_next.append(pp)
            if len(Ks) > 2 and np.max(np.abs(Ks[-1] - Ks[-2])) <= tol * np.max(np.abs(Ks[-1])):
                break
        # steady state check against the Riccati solution (a wrong model would not converge)
        pinf = solve_discrete_are(self.F.T, H.T, Q, np.array([[self.r]]))
        kinf = pinf[:, 0] / (pinf[0, 0] + self.r)
        if np.max(np.abs(Ks[-1] - kinf)) > 1e-6 * np.max(np.abs(kinf)):
            raise ConfigError(f"kalman: gain did not converge in {max_steps} steps "
                              f"(rate {rate_hz} Hz, cutoff {cutoff_hz} Hz, order {n})")
        self.K = np.array(Ks)                                   # (N, n)
        self.G = np.array([pf @ self.F.T @ np.linalg.inv(pn) for pf, pn in zip(Ps, Pp_next)])
        self.K.flags.writeable = False          # shared between streams (kalman_model cache)
        self.G.flags.writeable = False
        self.steady = len(Ks) - 1

    def _q_matrix(self, q: float) -> np.ndarray:
        n, dt = self.n, self.dt
        Q = np.empty((n, n))
        for i in range(n):
            for j in range(n):
                p = 2 * n - i - j - 1
                Q[i, j] = q * dt ** p / (math.factorial(n - 1 - i) * math.factorial(n - 1 - j) * p)
        return Q

    def smoother_gain(self, q: float, f_hz: float, H: np.ndarray) -> float:
        """|position response| of the steady-state (infinite-lag) RTS smoother at ``f_hz``.

        Steady state: ``s_k = A s_{k-1} + K z_k`` with ``A = (I - K H) F``, and
        ``s^_k = (I - G F) s_k + G s^_{k+1}``; for ``z_k = e^{i w k}`` the responses are
        ``(I - A e^{-iw})^-1 K`` and ``(I - G e^{iw})^-1 (I - G F)`` times it.
        """
        n = self.n
        Q = self._q_matrix(q)
        P = solve_discrete_are(self.F.T, H.T, Q, np.array([[self.r]]))
        K = P[:, :1] / (P[0, 0] + self.r)
        Pf = P - K @ P[:1, :]
        G = Pf @ self.F.T @ np.linalg.inv(P)
        w = 2.0 * math.pi * f_hz * self.dt
        eye = np.eye(n)
        A = (eye - K @ H) @ self.F
        hf = np.linalg.solve(eye - A * np.exp(-1j * w), K[:, 0])
        hs = np.linalg.solve(eye - G * np.exp(1j * w), (eye - G @ self.F) @ hf)
        return float(abs(hs[0]))

    def _calibrate(self, cutoff_hz: float, H: np.ndarray) -> float:
        """q for which the discrete smoother's gain at the cut-off is exactly 1/2 (bisection on
        log q from the continuous rule, which is off by a few % at 6 Hz / 120 Hz)."""
        lo, hi = math.log(self.q_rule) - 6.0, math.log(self.q_rule) + 6.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if self.smoother_gain(math.exp(mid), cutoff_hz, H) > 0.5:
                hi = mid          # too wide: less process noise
            else:
                lo = mid
        return math.exp(0.5 * (lo + hi))

    def gains(self, i: int):
        i = min(i, self.steady)
        return self.K[i], self.G[i]


@functools.lru_cache(maxsize=32)
def kalman_model(rate_hz: float, cutoff_hz: float, order: int, noise_m: float) -> KalmanModel:
    """The shared (read-only) model of these parameters: its calibration and gain sequences are
    computed once per process, not per stream (and the run's kernels compiled for it)."""
    model = KalmanModel(rate_hz, cutoff_hz, order, noise_m)
    run = KalmanRun(0, model, 4)                 # compile the kernels before the first frame
    f2 = np.zeros(2)
    x = np.arange(1.0, 5.0)
    for _ in range(3):
        run.append(x)
    run.derivatives(1, 2)
    run.last_raw, run.turns = np.zeros(1), np.zeros(1)
    run.step_emit(x, 1, f2, None, np.empty(13))
    _kalman_emit_rows(x[None], model.F, model.K, run.xf, run.xp, run.n, model.G, model.steady,
                      1, f2, run.last_raw, run.turns, np.empty((1, 13)))
    return model


class KalmanRun:
    """One run of valid frames through the fixed-lag Kalman/RTS smoother (all coordinates).

    Same role as ``kinematics._Run``: ``append(x)`` one filled sample (C,), and
    ``derivatives(j0, j1)`` the smoothed position, velocity, acceleration (M, C) each at grid
    frames j0..j1 given the data up to the newest sample (``start <= j0 <= j1 <= newest``).
    The filtered and predicted states of the last ``keep`` samples are kept in ring buffers
    (``xf``, ``xp``: (keep, order, C), row = run index modulo keep) and both steps are compiled
    kernels (:func:`_kalman_filter`, :func:`_kalman_smooth`); ``step_emit`` is the streaming
    frame in one call (filter step, smoother back to the lag, kinematics of the state).
    """

    _fast = True                            # FixedLagKinematics may use step_emit

    def __init__(self, start: int, model: KalmanModel, keep: int):
        self.start = start
        self.n = 0
        self.model = model
        self.keep = max(int(keep), 2)
        self.xf = None                     # (keep, order, C) filtered states, ring
        self.xp = None                     # predicted states, same rows
        self.last_angle = None
        self.committed = True

    @property
    def offset(self) -> int:
        """Run index of the oldest kept sample."""
        return max(0, self.n - self.keep)

    def _alloc(self, C: int) -> None:
        m = self.model
        self.xf = np.zeros((self.keep, m.n, C))
        self.xp = np.zeros((self.keep, m.n, C))

    def append(self, z: np.ndarray) -> None:
        if self.xf is None:
            self._alloc(z.shape[0])
        m = self.model
        k, _ = m.gains(self.n)
        _kalman_filter(np.ascontiguousarray(z, dtype=float), m.F, k, self.xf, self.xp, self.n)
        self.n += 1

    def fast_ready(self, lag: int) -> bool:
        """True when ``step_emit`` applies (a sample kept, the lag inside the kept buffer)."""
        return self.n >= 1 and lag + 1 < self.keep and getattr(self, "turns", None) is not None

    def step_emit(self, z: np.ndarray, lag: int, f2: np.ndarray, w, out: np.ndarray) -> None:
        """``append(z)``, then the kinematics (``kinematics._derive_pva``'s rule, compiled) of the
        frame ``lag`` samples back into out (13 S,), angles unwrapped by whole turns
        (``kinematics._unwrap_rows``' rule, ``last_raw``/``turns`` updated in place)."""
        m = self.model
        k, _ = m.gains(self.n)
        _kalman_emit(z, m.F, k, self.xf, self.xp, self.n, m.G, m.steady, lag, f2, self.last_raw,
                     self.turns, out)
        self.n += 1

    def emit_rows(self, X: np.ndarray, lag: int, f2: np.ndarray, out: np.ndarray) -> None:
        """``step_emit`` of each row of X (R, C) in turn, in one compiled loop
        (:func:`_kalman_emit_rows`), rows of out (R, 13 S); the batch fixed lag's path."""
        m = self.model
        _kalman_emit_rows(X, m.F, m.K, self.xf, self.xp, self.n, m.G, m.steady, lag, f2,
                          self.last_raw, self.turns, out)
        self.n += X.shape[0]

    def derivatives(self, j0: int, j1: int):
        m = self.model
        newest = self.n - 1
        i0, i1 = j0 - self.start, j1 - self.start
        if not (0 <= i0 <= i1 <= newest) or i0 < self.offset:
            raise AssertionError("kinematics: Kalman window outside the kept buffer")
        out = np.empty((i1 - i0 + 1, 3, self.xf.shape[2]))
        _kalman_smooth(self.xf, self.xp, newest, i0, i1, m.G, m.steady, out)
        return out[:, 0], out[:, 1], out[:, 2]


@kernel
def _kalman_filter(z, F, k, xf, xp, i):
    """Filter step of run sample i (module docstring): ``s-_i = F s_{i-1}`` (the prior mean
    (z, 0, ...) at i = 0), ``s_i = s-_i + K_i (z_i - s-_i[0])``, into ring row i % keep of
    xf, xp (keep, n, C)."""
    keep, n, C = xf.shape
    r = i % keep
    if i == 0:
        for c in range(C):
            xp[r, 0, c] = z[c]
            for a in range(1, n):
                xp[r, a, c] = 0.0
    else:
        q = (i - 1) % keep
        for a in range(n):
            for c in range(C):
                xp[r, a, c] = 0.0
            for b in range(n):
                fab = F[a, b]
                for c in range(C):
                    xp[r, a, c] += fab * xf[q, b, c]
    for a in range(n):
        ka = k[a]
        for c in range(C):
            xf[r, a, c] = xp[r, a, c] + ka * (z[c] - xp[r, 0, c])


@kernel
def _kalman_smooth(xf, xp, newest, i0, i1, G, steady, out):
    """Rauch-Tung-Striebel pass from the newest filtered state back to run index i0:
    ``s^_i = s_i + G_i (s^_{i+1} - s-_{i+1})``; position, velocity, acceleration of i0..i1 into
    out (i1 - i0 + 1, 3, C)."""
    keep, n, C = xf.shape
    s = xf[newest % keep].copy()
    d = np.empty((n, C))
    if i1 == newest:
        for a in range(3):
            for c in range(C):
                out[i1 - i0, a, c] = s[a, c]
    for i in range(newest - 1, i0 - 1, -1):
        g = G[min(i, steady)]
        r, q = i % keep, (i + 1) % keep
        for a in range(n):
            for c in range(C):
                d[a, c] = s[a, c] - xp[q, a, c]
        for a in range(n):
            for c in range(C):
                s[a, c] = xf[r, a, c]
            for b in range(n):
                gab = g[a, b]
                for c in range(C):
                    s[a, c] += gab * d[b, c]
        if i <= i1:
            for a in range(3):
                for c in range(C):
                    out[i - i0, a, c] = s[a, c]


@kernel
def _kalman_emit(z, F, k, xf, xp, i, G, steady, lag, f2, last_raw, turns, out):
    """:func:`_kalman_filter` of sample i, :func:`_kalman_smooth` of sample i - lag, its
    kinematics (kinematics._pva_row) and the angles unwrapped (kinematics._lag_step's rule)."""
    C = z.shape[0]
    _kalman_filter(z, F, k, xf, xp, i)
    pva = np.empty((1, 3, C))
    _kalman_smooth(xf, xp, i, i - lag, i - lag, G, steady, pva)
    _pva_row(pva[0, 0], pva[0, 1], pva[0, 2], f2, out)
    _unwrap_row(out, last_raw, turns)


@kernel
def _kalman_emit_rows(X, F, K, xf, xp, i0, G, steady, lag, f2, last_raw, turns, out):
    """:func:`_kalman_emit` of run samples i0 .. i0 + R - 1 (X (R, C), one measured frame a
    row; filter gain ``K[min(i, steady)]`` as ``KalmanModel.gains``) into out (R, 13 S): the
    batch fixed lag's loop over the frames the stream takes its one-call step for, the same
    kernel per frame, so the same numbers to the bit."""
    for r in range(X.shape[0]):
        i = i0 + r
        _kalman_emit(X[r], F, K[min(i, steady)], xf, xp, i, G, steady, lag, f2, last_raw,
                     turns, out[r])


# ----------------------------------------------------------------------------- long end pad
def long_odd_pad(run, p: int, factor: int) -> np.ndarray:
    """``factor * p`` samples of odd reflection past the newest (fewer while the run is shorter:
    at most ``len(run.x) - 1``, and never fewer than the base class's ``p``)."""
    from .kinematics import _odd_pad_end
    q = max(p, min(factor * p, len(run.x) - 1))
    return _odd_pad_end(np.asarray(run.x[-(q + 1):], float), q)


# ----------------------------------------------------------------------------- predictive
@functools.lru_cache(maxsize=None)
def make_predictive_run(base_cls):
    """The stride-matched variant of the Butterworth run class ``base_cls`` (kinematics._Run)."""

    class PredictiveRun(base_cls):
        """``kinematics._Run`` whose end pad is the stride-matched prediction (module docstring).
        """

        def __init__(self, start, b, a, padlen, keep, rate_hz, params, stats):
            self.rate_hz = float(rate_hz)
            self.match = max(2, int(round(params["predict_match_s"] * rate_hz)))
            # the prediction runs twice the Butterworth pad: the backward pass then starts where
            # the filter's transient has decayed to 1e-4 (edge_frames' 1 %, squared)
            self.pred_len = 2 * padlen
            self.tmin = max(int(round(params["predict_min_stride_s"] * rate_hz)), self.pred_len)
            self.tmax = max(int(round(params["predict_max_stride_s"] * rate_hz)), self.tmin + 1)
            self.stats = stats
            self.max_ms = float(params["predict_max_rms_m"]) ** 2
            self.factor = int(params.get("end_pad_factor", 1))
            super().__init__(start, b, a, padlen, max(keep, self.tmax + self.match + 2,
                                                      self.factor * padlen + 2))

        def fallback_pad(self, p: int) -> np.ndarray:
            """The odd reflection (``end_pad_factor`` x P samples) used without a match."""
            self.stats["predict_fallback"] += 1
            return long_odd_pad(self, p, self.factor) if self.factor > 1 else super().end_pad(p)

        def end_pad(self, p: int) -> np.ndarray:
            """The samples after the newest: 2P of the stride-matched continuation, or P of odd
            reflection while less than one stride of history is kept."""
            xa = self.x
            n = len(xa)
            w = self.match
            # candidate ends c (indices into xa) with k - c in [tmin, tmax], window inside xa
            k = n - 1
            c_lo = k - self.tmax
            c_hi = k - self.tmin
            if c_lo < w - 1:                  # less than the whole stride range in history
                return self.fallback_pad(p)
            arr = np.asarray(xa[c_lo - w + 1:], float)          # frames c_lo-w+1 .. k
            recent = arr[-w:] - arr[-1]
            ncand = c_hi - c_lo + 1
            # windows ending at each candidate c, each relative to its own last sample
            win = np.lib.stride_tricks.sliding_window_view(arr[:ncand + w - 1], w, axis=0)
            # win: (ncand, C, w)
            dev = win - win[:, :, -1:]                  # one temporary, reused in place
            dev -= recent.T[None]
            cost = np.einsum("ncw,ncw->n", dev, dev)
            best = int(np.argmin(cost))
            if cost[best] > self.max_ms * w * arr.shape[1]:
                return self.fallback_pad(p)           # no stride like the recent one
            p = self.pred_len
            c = c_lo + best
            # continuation of the matched stride, joined to the newest sample: the offset makes
            # it continuous at k, the slope (least squares over the match window, intercept
            # fixed at the junction) removes the mismatch in velocity between the two strides
            d = dev[best].T                                        # (w, C): candidate - recent
            i = np.arange(-w + 1, 1, dtype=float)[:, None]
            slope = -(i * d).sum(axis=0) / (i * i).sum()
            m = np.arange(1, p + 1, dtype=float)[:, None]
            seg = np.asarray(xa[c + 1:c + 1 + p], float) - np.asarray(xa[c], float)
            self.stats["predict_used"] += 1
            return np.asarray(xa[-1], float)[None, :] + seg + slope[None, :] * m

    return PredictiveRun

