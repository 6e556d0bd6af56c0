"""Streaming estimators of segment kinematics (core/estimators.py) against known truths.

Truths used: analytic positions and derivatives of polynomials and of gait-like periodic motions
(sums of harmonics of a 1.1 s stride), the Wiener/Butterworth equivalence of the Kalman noise rule
(half power at the cut-off), the zero-phase Butterworth of the whole trial (the predictive
estimator's infinite-lag limit, and its result on exactly periodic motion), and the definition of
the batch lag mode (the streaming class fed frame by frame).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from loadcarriage_ros.core import estimators as E
from loadcarriage_ros.core import kinematics as K
from loadcarriage_ros.core.errors import ConfigError
from loadcarriage_ros.core.types import SegmentFrames

NAMES = ("trunk", "shank_r", "foot_r")
CF = np.array([0.4985, 0.4395, 0.4415])
RATE = 120.0
STRIDE = 1.1
#: harmonics (k, amplitude m, phase) of the endpoint motions: gait's content is below ~6 Hz
HARM = [(1, 0.20, 0.0), (2, 0.05, 1.0), (3, 0.02, 2.0), (4, 0.008, 0.5), (5, 0.003, 1.5)]


def _gait_like(n=1200, rate=RATE, noise=0.0, seed=0, stride=STRIDE):
    """Endpoints of three segments moving periodically with the stride (analytic derivatives).

    Returns (frames, truth) with truth = (pos, vel, acc) of the flattened endpoint coordinates
    (n, 12) in the order of FixedLagKinematics (all proximal x, y, then all distal x, y).
    """
    t = np.arange(n) / rate
    w = 2 * np.pi / stride
    c = 12
    pos, vel, acc = np.zeros((n, c)), np.zeros((n, c)), np.zeros((n, c))
    base = np.array([0.0, 1.0, 0.1, 0.5, 0.1, 0.05, 0.0, 1.5, 0.1, 0.08, 0.3, 0.05])
    for j in range(c):
        pos[:, j] = base[j]
        scale = 0.3 + 0.7 * ((j * 7) % 5) / 4.0
        for k, a, ph in HARM:
            arg = k * w * t + ph + 0.7 * j
            pos[:, j] += scale * a * np.sin(arg)
            vel[:, j] += scale * a * k * w * np.cos(arg)
            acc[:, j] -= scale * a * (k * w) ** 2 * np.sin(arg)
    meas = pos.copy()
    if noise:
        meas += noise * np.random.default_rng(seed).standard_normal(meas.shape)
    fr = SegmentFrames(t=t, names=NAMES, proximal=meas[:, :6].reshape(n, 3, 2),
                       distal=meas[:, 6:].reshape(n, 3, 2))
    return fr, (pos, vel, acc)


def _varying_positions(t):
    """Endpoint coordinates (len(t), 12) of a gait-like motion whose strides all differ: the
    harmonics of HARM on a phase whose stride time drifts 1.0 .. 1.2 s (period 7 s) and with
    amplitudes modulated by +-15 % (period 3.3 s), so no stride repeats the one before."""
    w0, beta, big = 2 * np.pi / STRIDE, 0.6, 2 * np.pi / 7.0
    phase = w0 * t + beta * np.sin(big * t)
    amp = 1.0 + 0.15 * np.sin(2 * np.pi * t / 3.3)
    base = np.array([0.0, 1.0, 0.1, 0.5, 0.1, 0.05, 0.0, 1.5, 0.1, 0.08, 0.3, 0.05])
    pos = np.repeat(base[None, :], len(t), axis=0)
    for j in range(12):
        scale = 0.3 + 0.7 * ((j * 7) % 5) / 4.0
        for k, a, ph in HARM:
            pos[:, j] += scale * a * amp * np.sin(k * phase + ph + 0.7 * j)
    return pos


def _varying_gait(n=1500, rate=RATE, noise=0.001, seed=0):
    """(frames, (pos, vel, acc)) of :func:`_varying_positions`; the derivatives by central
    differences of the analytic function with h = 1e-4 s (truncation ~1e-8 of the values)."""
    t = np.arange(n) / rate
    h = 1e-4
    pos = _varying_positions(t)
    p1, m1 = _varying_positions(t + h), _varying_positions(t - h)
    vel = (p1 - m1) / (2 * h)
    acc = (p1 - 2 * pos + m1) / h ** 2
    meas = pos + noise * np.random.default_rng(seed).standard_normal(pos.shape)
    fr = SegmentFrames(t=t, names=NAMES, proximal=meas[:, :6].reshape(n, 3, 2),
                       distal=meas[:, 6:].reshape(n, 3, 2))
    return fr, (pos, vel, acc)


def _stream_raw(fr, lag, estimator, **params):
    """The filter stage's endpoint position/velocity/acceleration at lag L (streaming order)."""
    kin = K.FixedLagKinematics(CF, fr.rate, lag_frames=lag, names=NAMES, estimator=estimator,
                               estimator_params=params)
    out = []
    for k in range(len(fr)):
        s = kin.step(fr.t[k], fr.proximal[k], fr.distal[k])
        if s is not None:
            out.append(s)
    out.append(kin.flush())
    return out, kin


def _spec(spec):
    """(estimator, params) of ``name`` or ``name:key=value`` (as bench_accuracy's specs)."""
    name, *items = spec.split(":")
    return name, {k: int(v) for k, v in (i.split("=") for i in items)}


def _rel_rms(est, true, rows):
    """RMS error over rows as % of the true signal's range, mean over coordinates."""
    e = np.sqrt(np.mean((est[rows] - true[rows]) ** 2, axis=0))
    return float(np.mean(100 * e / np.ptp(true[rows], axis=0)))


# ------------------------------------------------------------------ config
def test_estimator_names_and_parameters_are_checked():
    assert E.check_estimator("kalman", None)[1] == E.ESTIMATOR_DEFAULTS["kalman"]
    with pytest.raises(ConfigError, match="kinematics.estimator = 'kalmann'"):
        E.check_estimator("kalmann", None)
    with pytest.raises(ConfigError, match="kalman_order = 2"):
        E.check_estimator("kalman", {"kalman_order": 2})
    with pytest.raises(ConfigError, match="kinematics.predict_max_stride_s"):
        E.check_estimator("predictive", {"predict_min_stride_s": 1.0,
                                         "predict_max_stride_s": 0.9})
    with pytest.raises(ConfigError, match="unknown estimator parameter"):
        E.check_estimator("kalman", {"kalman_gain": 1.0})
    with pytest.raises(ConfigError, match="end_pad_factor = 0"):
        E.check_estimator("butterworth", {"end_pad_factor": 0})
    assert E.check_estimator("kalman", {"end_pad_factor": 2})[1] == E.ESTIMATOR_DEFAULTS["kalman"]
    with pytest.raises(ConfigError, match="estimator"):
        K.FixedLagKinematics(CF, RATE, names=NAMES, estimator="spline")


def test_pipeline_config_selects_the_estimator(tmp_path):
    from loadcarriage_ros.core.pipeline import load_config
    cfg = load_config(body_mass=72.6, overrides={"kinematics": {"estimator": "kalman",
                                                                "kalman_order": 3,
                                                                "lag_frames": 6}})
    assert cfg.estimator == "kalman" and cfg.estimator_params["kalman_order"] == 3
    from loadcarriage_ros.core.types import SEGMENTS
    kin = cfg.make_kinematics(SEGMENTS, RATE)
    assert kin.estimator == "kalman" and kin.lag == 6
    bad = tmp_path / "p.yaml"
    bad.write_text("body: {mass: 70}\nkinematics: {estimator: wiener}\n")
    with pytest.raises(ConfigError, match=r"p.yaml: kinematics.estimator = 'wiener'"):
        load_config(bad, base_dir=load_config.__globals__["CONFIG_DIR"])


# ------------------------------------------------------------------ Kalman / RTS
def test_kalman_noise_rule_puts_half_power_at_the_cutoff():
    """Long-lag Kalman/RTS (order 4) on pure sines: gain 1/(1 + (f/fc)^8), as the 4th-order
    zero-phase Butterworth (0.5 at 6 Hz); measured in the middle of a 10 s record."""
    t = np.arange(1200) / RATE
    for f_sig, want in ((2.0, 1.0 / (1 + (2 / 6.0) ** 8)), (6.0, 0.5),
                        (9.0, 1.0 / (1 + (9 / 6.0) ** 8))):
        x = 0.05 * np.sin(2 * np.pi * f_sig * t)
        fr = SegmentFrames(t=t, names=NAMES, proximal=np.repeat(x[:, None, None], 3, 1)
                           * np.array([1.0, 0.5]) + np.array([0.0, 1.0]),
                           distal=np.repeat(x[:, None, None], 3, 1) * np.array([0.5, 1.0])
                           + np.array([0.3, 0.5]))
        st = K.segment_states(fr, CF, lag=60, rate_hz=RATE, estimator="kalman")
        y = st.proximal[300:900, 0, 0]
        gain = np.sqrt(2) * np.sqrt(np.mean(y ** 2)) / 0.05
        # exact at the cut-off (q is calibrated there), the same 8th-power shape elsewhere
        tol = 0.005 if f_sig == 6.0 else 0.02
        assert gain == pytest.approx(want, abs=tol), (f_sig, gain, want)
    from loadcarriage_ros.core.estimators import KalmanModel
    m = KalmanModel(RATE, 6.0)
    assert m.smoother_gain(m.q, 6.0, np.array([[1.0, 0, 0, 0]])) == pytest.approx(0.5, abs=1e-9)
    # the continuous rule alone would be wider (gain > 1/2 at the cut-off)
    assert m.smoother_gain(m.q_rule, 6.0, np.array([[1.0, 0, 0, 0]])) > 0.51


def test_kalman_state_derivatives_equal_the_stencil_of_its_smoothed_positions():
    """The Kalman's accelerations come from its smoothed state, the zero-phase reference's from
    the 5-point stencil of filtered positions (kinematics._derive); the two differ by < 1e-3 %
    of range (measured 1e-4 % at lags 6 and 24): the fixed-lag smoothed trajectory is
    self-consistent, so the way of differentiating is not what separates the Kalman from the
    Butterworth at a lag (issue-18 diagnosis)."""
    fr, _ = _varying_gait(n=700)
    x = np.concatenate([fr.proximal.reshape(len(fr), -1), fr.distal.reshape(len(fr), -1)], 1)
    model = E.kalman_model(RATE, 6.0, 4, 0.0015)
    for lag in (6, 24):
        run = E.KalmanRun(0, model, 200)
        a_state, a_stencil = [], []
        for k in range(len(x)):
            run.append(x[k])
            j = k - lag
            if j >= 300:
                p, _, a = run.derivatives(j - 2, j + 2)
                a_state.append(a[2])
                a_stencil.append(sum(c * p[i] for i, c in enumerate(K._D2)) * RATE ** 2)
        a_state, a_stencil = np.array(a_state), np.array(a_stencil)
        diff = np.sqrt(np.mean((a_state - a_stencil) ** 2, axis=0)) / np.ptp(a_state, axis=0)
        assert np.max(100 * diff) < 1e-3, (lag, np.max(100 * diff))


def test_kalman_reproduces_a_cubic_exactly_at_any_lag():
    """A constant-jerk model has zero steady-state error on cubics (positions, velocities and
    accelerations), even at lag 0; the start transient decays within the first second."""
    n = 600
    t = np.arange(n) / RATE
    p = lambda tt: 0.1 + 0.5 * tt - 0.3 * tt ** 2 + 0.05 * tt ** 3       # noqa: E731
    dp = lambda tt: 0.5 - 0.6 * tt + 0.15 * tt ** 2                       # noqa: E731
    ddp = lambda tt: -0.6 + 0.3 * tt                                      # noqa: E731
    prox = np.zeros((n, 3, 2))
    prox[..., 0] = p(t)[:, None]
    prox[..., 1] = 1.0
    dist = prox + np.array([0.0, -0.4])
    fr = SegmentFrames(t=t, names=NAMES, proximal=prox, distal=dist)
    for lag in (0, 3, 12):
        st = K.segment_states(fr, CF, lag=lag, rate_hz=RATE, estimator="kalman")
        rows = slice(240, n - lag)
        assert np.max(np.abs(st.com[rows, 1, 0] - p(t[rows]))) < 1e-7
        assert np.max(np.abs(st.com_vel[rows, 1, 0] - dp(t[rows]))) < 1e-6
        assert np.max(np.abs(st.com_acc[rows, 1, 0] - ddp(t[rows]))) < 1e-5
        assert np.max(np.abs(st.omega[rows])) < 1e-9     # pure translation
    # the Butterworth's odd reflection cannot do this at a short lag (the curvature flips)
    bw = K.segment_states(fr, CF, lag=3, rate_hz=RATE, estimator="butterworth")
    assert np.max(np.abs(bw.com_acc[240:n - 3, 1, 0] - ddp(t[240:n - 3]))) > 0.05


#: stated bounds (core/estimators.py docstring): RMS error against the TRUE motion, % of range,
#: 120 Hz, 1 mm marker noise; (motion, estimator, lag) -> (position, COM velocity, COM
#: acceleration). "periodic": _gait_like after the first 2 s, measured x ~1.5; "varying":
#: _varying_gait (no stride repeats) after 2.5 s, measured x ~1.4
BOUNDS = {
    ("periodic", "butterworth", 6): (0.45, 2.6, 5.0),
    ("periodic", "butterworth", 24): (0.25, 0.8, 2.3),
    ("periodic", "kalman", 6): (0.3, 1.3, 4.5),
    ("periodic", "kalman", 24): (0.25, 0.8, 2.2),
    ("periodic", "predictive", 6): (0.25, 1.1, 3.6),
    ("periodic", "predictive", 24): (0.25, 0.8, 2.0),
    ("varying", "butterworth", 6): (0.4, 2.0, 3.7),
    ("varying", "butterworth", 24): (0.2, 0.6, 1.6),
    ("varying", "kalman", 6): (0.25, 1.0, 3.3),
    ("varying", "kalman", 24): (0.2, 0.6, 1.5),
    ("varying", "predictive", 6): (0.3, 1.3, 3.7),
    ("varying", "predictive", 24): (0.2, 0.6, 1.5),
    # the Butterworth with a twice longer end pad (measured 0.30 / 1.80 / 3.46, 0.15 / 0.49 /
    # 1.51, 0.26 / 1.41 / 2.57, 0.14 / 0.39 / 1.11): the Butterworth's bounds hold
    ("periodic", "butterworth:end_pad_factor=2", 6): (0.45, 2.6, 5.0),
    ("periodic", "butterworth:end_pad_factor=2", 24): (0.25, 0.8, 2.3),
    ("varying", "butterworth:end_pad_factor=2", 6): (0.4, 2.0, 3.7),
    ("varying", "butterworth:end_pad_factor=2", 24): (0.2, 0.6, 1.6),
}


def _errors_vs_truth(fr, truth, estimator, lag, start_s):
    """RMS errors (% of range) of the streamed endpoint positions and of the COM velocities and
    accelerations (linear in the endpoints: the same truth applies) against the truth."""
    pos, vel, acc = truth
    name, params = _spec(estimator)
    out, _ = _stream_raw(fr, lag, name, **params)
    st = K._concat([o for o in out if o is not None], fr)
    n = len(fr)
    rows = slice(int(start_s * RATE), n - lag - 5)
    got_p = np.concatenate([st.proximal.reshape(n, -1), st.distal.reshape(n, -1)], axis=1)
    f = CF[None, :, None]
    cv = vel[:, :6].reshape(n, 3, 2) * (1 - f) + vel[:, 6:].reshape(n, 3, 2) * f
    ca = acc[:, :6].reshape(n, 3, 2) * (1 - f) + acc[:, 6:].reshape(n, 3, 2) * f
    return (_rel_rms(got_p, pos, rows), _rel_rms(st.com_vel.reshape(n, -1), cv.reshape(n, -1), rows),
            _rel_rms(st.com_acc.reshape(n, -1), ca.reshape(n, -1), rows))


@pytest.mark.parametrize("motion,estimator,lag", sorted(BOUNDS))
def test_estimators_meet_their_error_bound(motion, estimator, lag):
    """Sines at gait frequencies plus 1 mm marker noise, periodic or with drifting stride time
    and amplitude: the stated bound against the true positions, COM velocities and
    accelerations."""
    if motion == "periodic":
        fr, truth = _gait_like(noise=0.001)
        e = _errors_vs_truth(fr, truth, estimator, lag, 2.0)
    else:
        fr, truth = _varying_gait()
        e = _errors_vs_truth(fr, truth, estimator, lag, 2.5)
    print(f"{estimator} lag {lag} {motion}: position / velocity / acceleration "
          + " / ".join(f"{x:.3f}" for x in e) + " % of range")
    assert all(x < b for x, b in zip(e, BOUNDS[(motion, estimator, lag)])), e


#: uniform motion (0.9 m/s forward, -0.2 m/s down): max |error| of COM position (m), velocity
#: (m/s), acceleration (m/s^2) at lags 0, 6, 24 after 2 s. The Kalman's type-4 loop is exact to
#: rounding; the Butterworth's backward pass starts from the steady state of a *constant* at the
#: end of the pad (P = edge_frames samples, 1 % decay), which a ramp is not, so its short-lag
#: error is that residual transient (measured 0.17 mm, 8 mm/s, 0.16 m/s^2 at worst); the stride
#: match falls back to it or continues the line.
UNIFORM_BOUNDS = {"butterworth": (3e-4, 0.012, 0.25), "kalman": (1e-9, 1e-9, 1e-9),
                  "predictive": (3e-4, 0.012, 0.25),
                  # twice the pad: the transient has decayed to 1e-4 (measured 2e-6 m,
                  # 4e-5 m/s, 3e-3 m/s^2)
                  "butterworth:end_pad_factor=2": (1e-5, 2e-4, 6e-3)}


@pytest.mark.parametrize("estimator", sorted(UNIFORM_BOUNDS))
def test_estimators_on_a_uniform_motion_at_every_lag(estimator):
    """Constant velocity in every coordinate (a polynomial of degree 1): positions, velocities
    and the zero accelerations within UNIFORM_BOUNDS at lags 0, 6 and 24; pure translation, so
    the angular acceleration is zero to rounding for all."""
    n = 480
    t = np.arange(n) / RATE
    v = np.array([0.9, -0.2])
    prox = np.zeros((n, 3, 2)) + np.array([0.0, 1.0]) + t[:, None, None] * v
    dist = prox + np.array([[0.1, -0.4], [0.05, -0.45], [0.2, -0.05]])
    fr = SegmentFrames(t=t, names=NAMES, proximal=prox, distal=dist)
    com = prox + CF[None, :, None] * (dist - prox)
    bp, bv, ba = UNIFORM_BOUNDS[estimator]
    name, params = _spec(estimator)
    for lag in (0, 6, 24):
        st = K.segment_states(fr, CF, lag=lag, rate_hz=RATE, estimator=name,
                              estimator_params=params)
        rows = slice(240, n - lag)
        assert np.max(np.abs(st.com[rows] - com[rows])) < bp, lag
        assert np.max(np.abs(st.com_vel[rows] - v)) < bv, lag
        assert np.max(np.abs(st.com_acc[rows])) < ba, lag
        assert np.max(np.abs(st.alpha[rows])) < 1e-8, lag


def test_no_estimator_worse_than_the_butterworth_at_200ms_on_recorded_walking():
    """The issue-18 rule on the recorded gait2354 trial (60 Hz, lag 12 = 200 ms): every
    estimator's COM and angular accelerations (the inverse dynamics' inputs) are at least as
    close to the zero-phase result as the Butterworth's (rows 0.5 s .. end - 0.3 s)."""
    from conftest import gait2354_frames
    from loadcarriage_ros.core.body import BodyModel
    fr = gait2354_frames()
    cf = BodyModel.default(72.6).com_fractions(fr.names)
    zp = K.segment_states(fr, cf)
    t = fr.t - fr.t[0]
    rows = np.flatnonzero((t >= 0.5) & (t <= t[-1] - 0.3))
    n = len(fr)

    def err(spec):
        est, params = _spec(spec)
        st = K.segment_states(fr, cf, lag=12, estimator=est, estimator_params=params)
        return (_rel_rms(st.com_acc.reshape(n, -1), zp.com_acc.reshape(n, -1), rows),
                _rel_rms(st.alpha, zp.alpha, rows))
    bw = err("butterworth")
    for est in ("kalman", "predictive", "butterworth:end_pad_factor=2"):
        e = err(est)
        print(est, e, "butterworth", bw)
        assert e[0] <= bw[0] and e[1] <= bw[1], (est, e, bw)


def test_long_end_pad_is_the_zero_phase_of_the_data_so_far_with_a_longer_pad():
    """``end_pad_factor = F``: frame j emitted at lag L is the forward-backward Butterworth of
    frames 0..j+L extended by odd reflection, P samples before the first and F * P after the
    newest (P = edge_frames), both passes started from the steady state of their first
    sample (kinematics.zero_phase_filter with a longer end pad), then the 5-point derivatives."""
    from scipy.signal import lfilter, lfilter_zi
    fr, _ = _gait_like(n=400, noise=0.001)
    b, a = K.butter_coefficients(RATE, 6.0, 4)
    p = K.edge_frames(RATE)
    zi = lfilter_zi(b, a)
    x = np.concatenate([fr.proximal.reshape(len(fr), -1), fr.distal.reshape(len(fr), -1)], 1)
    for lag, factor in ((6, 2), (12, 3)):
        st = K.segment_states(fr, CF, lag=lag, rate_hz=RATE, estimator="butterworth",
                              estimator_params={"end_pad_factor": factor})
        for j in (150, 260, 330):
            xs = x[:j + lag + 1]
            q = min(factor * p, len(xs) - 1)
            ext = np.concatenate([K._odd_pad_start(xs, p), xs, K._odd_pad_end(xs, q)], axis=0)
            y, _ = lfilter(b, a, ext, axis=0, zi=zi[:, None] * ext[0])
            y, _ = lfilter(b, a, y[::-1], axis=0, zi=zi[:, None] * y[-1])
            y = y[::-1][p:p + len(xs)]
            ref = K._derive(y[j - 2:j + 3], CF, 1.0 / RATE)
            np.testing.assert_allclose(st.com[j], ref[2][0], atol=1e-9)
            np.testing.assert_allclose(st.com_acc[j], ref[4][0], atol=1e-7)
            np.testing.assert_allclose(st.alpha[j], ref[7][0], atol=1e-7)


# ------------------------------------------------------------------ predictive
def test_predictive_equals_the_zero_phase_result_on_exactly_periodic_motion():
    """Noise-free periodic motion: once a stride of history exists, the stride-matched extension
    is the true continuation, so even at lag 2 the result is the whole-trial zero-phase
    Butterworth (the odd reflection is far from it)."""
    fr, _ = _gait_like(n=900)
    zp = K.segment_states(fr, CF, rate_hz=RATE)
    st, rep = K.segment_states(fr, CF, lag=2, rate_hz=RATE, estimator="predictive",
                               return_report=True)
    bw = K.segment_states(fr, CF, lag=2, rate_hz=RATE)
    rows = slice(int(2.2 * RATE), len(fr) - 60)
    scale = np.ptp(zp.com_acc[rows])
    err = np.max(np.abs(st.com_acc[rows] - zp.com_acc[rows])) / scale
    err_bw = np.max(np.abs(bw.com_acc[rows] - zp.com_acc[rows])) / scale
    assert err < 1e-3 and err_bw > 0.05, (err, err_bw)
    assert rep.stats["predict_used"] > 0 and rep.stats["predict_fallback"] > 0


def test_predictive_falls_back_without_a_matching_stride():
    """A motion with no repeat (a ramp in speed) gets the odd reflection: same as butterworth."""
    n = 600
    t = np.arange(n) / RATE
    prox = np.zeros((n, 3, 2))
    prox[..., 0] = (0.3 * t ** 2)[:, None]        # accelerating: no window repeats
    prox[..., 1] = (1.0 + 0.2 * np.sin(0.5 * t ** 2))[:, None]
    dist = prox + np.array([0.1, -0.4])
    fr = SegmentFrames(t=t, names=NAMES, proximal=prox, distal=dist)
    st, rep = K.segment_states(fr, CF, lag=6, rate_hz=RATE, estimator="predictive",
                               return_report=True, estimator_params={"predict_max_rms_m": 0.002})
    bw = K.segment_states(fr, CF, lag=6, rate_hz=RATE, estimator="butterworth")
    assert rep.stats["predict_used"] == 0 and rep.stats["predict_fallback"] > 0
    assert np.array_equal(st.com_acc, bw.com_acc)


# ------------------------------------------------------------------ batch == streaming
@pytest.mark.parametrize("estimator", ["kalman", "predictive", "butterworth:end_pad_factor=2",
                                       "predictive:end_pad_factor=2"])
def test_batch_lag_mode_is_the_streaming_code_with_gaps(estimator):
    """segment_states(lag=L) equals FixedLagKinematics fed frame by frame (to 1e-9), with short
    (filled) and long (run-breaking) gaps and a dropped frame."""
    fr, _ = _gait_like(n=700, noise=0.001, seed=3)
    prox, dist = fr.proximal.copy(), fr.distal.copy()
    prox[100:104, 1] = np.nan            # filled
    dist[300:330, 2] = np.nan            # too long: breaks the run
    keep = np.r_[0:450, 451:700]          # a dropped frame
    gf = SegmentFrames(t=fr.t[keep], names=NAMES, proximal=prox[keep], distal=dist[keep])
    estimator, params = _spec(estimator)
    for lag in (0, 6, 20):
        batch, rep = K.segment_states(gf, CF, lag=lag, rate_hz=RATE, estimator=estimator,
                                      return_report=True, estimator_params=params)
        out, kin = _stream_raw(gf, lag, estimator, **params)
        st = K._concat([o for o in out if o is not None], gf)
        for key in ("proximal", "com", "com_vel", "com_acc", "angle", "omega", "alpha"):
            a, b = getattr(st, key), getattr(batch, key)
            assert np.array_equal(np.isnan(a), np.isnan(b)), key
            assert np.nanmax(np.abs(a - b)) <= 1e-9 * np.nanmax(np.abs(b)), key
        assert np.array_equal(st.valid, batch.valid)
        assert rep.stats["long_gaps"] >= 1 and rep.stats["dropped_frames"] == 1
        assert batch.valid[200] and not batch.valid[310]


@pytest.mark.parametrize("estimator,predict_frames", [("kalman", 0), ("predictive", 0),
                                                      ("predictive", 1), ("butterworth", 1)])
def test_streaming_pipeline_equals_batch_for_each_estimator(estimator, predict_frames):
    """StreamingPipeline (the classes the node graph runs) equals run_batch(lag=L) to 1e-9 for
    every estimator (the Butterworth case is test_pipeline's), also with predicted gait events
    (gait.predict_frames: the batch replays the contact tracker)."""
    from conftest import gait2354_frames
    from loadcarriage_ros.core.kinematics import estimate_rate
    from loadcarriage_ros.core.pipeline import StreamingPipeline, load_config, run_batch
    frames = gait2354_frames()
    cfg = load_config(body_mass=72.6, overrides={"kinematics": {"estimator": estimator,
                                                                "lag_frames": 3},
                                                 "gait": {"predict_frames": predict_frames}})
    batch = run_batch(frames, cfg)
    if predict_frames:
        g = batch.report.stats["gait"]
        assert g["predicted"] >= g["confirmed"] == len(batch.events) >= 6
        assert g["unpredicted"] == 0
    sp = StreamingPipeline(cfg, frames.names, estimate_rate(frames.t), frames.floor_y)
    out = []
    for k in range(len(frames)):
        out += sp.step(frames.t[k], frames.proximal[k], frames.distal[k])
    out += sp.flush()
    assert [o.t for o in out] == pytest.approx(list(batch.t), abs=0)
    gs = np.array([o.id.ground_force[0] for o in out])
    ms = np.array([o.id.joint_moment[0] for o in out])
    us = np.array([o.pack.u for o in out])
    assert np.nanmax(np.abs(gs - batch.id.ground_force)) <= 1e-9 * np.nanmax(
        np.abs(batch.id.ground_force))
    assert np.nanmax(np.abs(ms - batch.id.joint_moment)) <= 1e-9 * np.nanmax(
        np.abs(batch.id.joint_moment))
    assert np.max(np.abs(us - batch.pack.u)) <= 1e-9 * np.max(np.abs(batch.pack.u))
    # without prediction: the confirmation frames plus the frames of a negative event offset
    neg = max(0.0, -cfg.detector_params["to_offset_s"], -cfg.detector_params["hs_offset_s"])
    expected = cfg.detector_params["confirm_frames"] + math.ceil(neg * estimate_rate(frames.t))
    assert sp.contact.delay_frames == (0 if predict_frames else expected)
