"""Kinematics: gap filling, zero-phase Butterworth, derivatives, fixed-lag streaming.

Truths used: scipy's filtfilt, the analytic Butterworth gain, analytic derivatives of sinusoids and
of a uniformly rotating segment, and the definition of the streaming output (the zero-phase result
of the data up to the newest frame).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.signal import filtfilt

from loadcarriage_ros.core import kinematics as K
from loadcarriage_ros.core.errors import ConfigError, DataError
from loadcarriage_ros.core.types import SegmentFrames

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
NAMES = ("trunk", "shank_r", "foot_r")
CF = np.array([0.4985, 0.4395, 0.4415])


def _frames(rate=60.0, n=360, noise=0.0, seed=0, t0=0.0):
    """Three segments moving with smooth, band-limited (< 3 Hz) motions."""
    t = t0 + np.arange(n) / rate
    w = 2 * np.pi * 1.1
    prox = np.empty((n, 3, 2))
    dist = np.empty((n, 3, 2))
    # trunk: bobbing, swaying about vertical
    prox[:, 0] = np.c_[0.05 * np.sin(w * t), 1.0 + 0.02 * np.cos(2 * w * t)]
    th = np.pi / 2 + 0.1 * np.sin(w * t + 0.3)
    dist[:, 0] = prox[:, 0] + 0.5 * np.c_[np.cos(th), np.sin(th)]
    # shank: swinging about -90 deg
    prox[:, 1] = np.c_[0.2 * np.sin(w * t + 1), 0.5 + 0.03 * np.sin(2 * w * t)]
    th = -np.pi / 2 + 0.4 * np.sin(w * t + 1.2)
    dist[:, 1] = prox[:, 1] + 0.42 * np.c_[np.cos(th), np.sin(th)]
    # foot: near horizontal
    prox[:, 2] = dist[:, 1]
    th = 0.3 * np.sin(w * t + 2)
    dist[:, 2] = prox[:, 2] + 0.2 * np.c_[np.cos(th), np.sin(th)]
    if noise:
        rng = np.random.default_rng(seed)
        prox = prox + noise * rng.standard_normal(prox.shape)
        dist = dist + noise * rng.standard_normal(dist.shape)
    return SegmentFrames(t=t, names=NAMES, proximal=prox, distal=dist)


def _sub(fr: SegmentFrames, rows) -> SegmentFrames:
    return SegmentFrames(t=fr.t[rows], names=fr.names, proximal=fr.proximal[rows],
                         distal=fr.distal[rows], floor_y=fr.floor_y)


def _fields(st):
    return ("proximal", "distal", "com", "com_vel", "com_acc", "angle", "omega", "alpha")


# ------------------------------------------------------------------ filter
def test_zero_phase_filter_equals_scipy_filtfilt():
    rng = np.random.default_rng(3)
    x = np.cumsum(rng.standard_normal((200, 5)), axis=0)
    b, a = K.butter_coefficients(100.0, 6.0, 4)
    for padlen in (2, 15, 40):
        ref = filtfilt(b, a, x, axis=0, padtype="odd", padlen=padlen)
        np.testing.assert_allclose(K.zero_phase_filter(x, b, a, padlen), ref, atol=1e-11)
    # runs shorter than the pad: pad n - 1, as filtfilt requires
    ref = filtfilt(b, a, x[:10], axis=0, padtype="odd", padlen=9)
    np.testing.assert_allclose(K.zero_phase_filter(x[:10], b, a, 40), ref, atol=1e-11)


@pytest.mark.parametrize("f_sig", [1.0, 3.0, 5.0])
def test_sinusoid_gain_and_derivatives_match_analytic(f_sig):
    """Below the cutoff a sinusoid comes out with the zero-phase gain |H(f)|^2, no phase shift,
    and 5-point derivatives equal the analytic ones (away from the edges)."""
    rate, fc, n = 100.0, 6.0, 800
    t = np.arange(n) / rate
    w = 2 * np.pi * f_sig
    A = 0.1
    prox = np.zeros((n, 1, 2))
    prox[:, 0, 0] = A * np.sin(w * t)
    prox[:, 0, 1] = 1.0
    dist = prox + np.array([0.0, 0.4])
    fr = SegmentFrames(t, ("trunk",), prox, dist)
    st, rep = K.segment_states(fr, [0.5], cutoff_hz=fc, return_report=True)
    gain = 1.0 / (1.0 + (np.tan(np.pi * f_sig / rate) / np.tan(np.pi * fc / rate)) ** 8)
    inner = slice(3 * rep.edge_frames, n - 3 * rep.edge_frames)
    x = st.com[inner, 0, 0]
    tt = t[inner]
    np.testing.assert_allclose(x, gain * A * np.sin(w * tt), atol=1e-6 * A)
    # 5-point stencils are 4th-order accurate: relative error ~ (w dt)^4 / 30
    tol = 2 * (w / rate) ** 4 / 30 + 1e-6
    np.testing.assert_allclose(st.com_vel[inner, 0, 0], gain * A * w * np.cos(w * tt),
                               atol=tol * A * w)
    np.testing.assert_allclose(st.com_acc[inner, 0, 0], -gain * A * w ** 2 * np.sin(w * tt),
                               atol=tol * A * w ** 2)
    assert 0.5 < gain <= 1.0
    if f_sig == 5.0:  # the attenuation near the cutoff is really applied
        assert abs(np.max(np.abs(x)) / A - gain) < 1e-3 and gain < 0.85


def test_rotating_segment_angle_unwraps_and_rates_are_exact():
    """A segment turning at a constant 0.5 rev/s for 3 turns: unwrapped angle = Omega t,
    omega = Omega, alpha = 0 (the filter only scales the length, never the angle)."""
    rate, n = 120.0, 720
    t = np.arange(n) / rate
    Om = 2 * np.pi * 0.5
    prox = np.zeros((n, 1, 2))
    dist = 0.3 * np.stack([np.cos(Om * t), np.sin(Om * t)], -1)[:, None, :]
    st, rep = K.segment_states(SegmentFrames(t, ("forearm_r",), prox, dist), [0.675],
                               return_report=True)
    inner = slice(3 * rep.edge_frames, n - 3 * rep.edge_frames)
    np.testing.assert_allclose(st.angle[inner, 0], Om * t[inner], atol=1e-6)
    np.testing.assert_allclose(st.omega[inner, 0], Om, atol=1e-5)
    np.testing.assert_allclose(st.alpha[inner, 0], 0.0, atol=1e-3)
    assert st.angle[-1, 0] > 5 * np.pi  # unwrapped through several turns


def test_com_is_on_the_segment_axis_at_the_fraction():
    fr = _frames()
    st = K.segment_states(fr, CF)
    np.testing.assert_allclose(st.com, st.proximal + CF[None, :, None] * (st.distal - st.proximal),
                               atol=1e-14)


def test_edge_frames_reported():
    assert K.edge_frames(60.0) == 21 and K.edge_frames(120.0) == 39
    fr = _frames()
    _, rep = K.segment_states(fr, CF, return_report=True)
    assert rep.edge.sum() == 2 * rep.edge_frames and rep.edge[0] and rep.edge[-1]
    assert not rep.edge[len(fr) // 2]


# ------------------------------------------------------------------ streaming
def test_streaming_output_is_zero_phase_of_data_so_far():
    """Frame j emitted at lag L equals the zero-phase batch of frames 0..j+L, at row j."""
    fr = _frames(noise=1e-3)
    for L in (0, 3, 12, 30):
        kin = K.FixedLagKinematics(CF, 60.0, lag_frames=L, names=NAMES, estimator="butterworth")
        out = {}
        for k in range(len(fr)):
            s = kin.step(fr.t[k], fr.proximal[k], fr.distal[k])
            if s is not None:
                for i in range(len(s)):
                    out[int(round(s.t[i] * 60))] = s.take([i])
        for j in (0, 1, 2, 10, 25, 200, 300):
            if j + L >= len(fr):
                continue
            if j + L + 1 < 3:   # a run of < 3 frames cannot be differentiated: invalid
                assert not out[j].valid[0] and np.isnan(out[j].com).all()
                continue
            ref = K.segment_states(_sub(fr, slice(0, j + L + 1)), CF, rate_hz=60.0)
            got = out[j]
            for key in _fields(got):
                np.testing.assert_allclose(getattr(got, key)[0], getattr(ref, key)[j],
                                           atol=1e-9, err_msg=f"L={L} j={j} {key}")


def test_lag_mode_is_the_streaming_code():
    fr = _frames(noise=1e-3)
    L = 7
    kin = K.FixedLagKinematics(CF, fr.rate, lag_frames=L, names=NAMES)
    parts = [kin.step(fr.t[k], fr.proximal[k], fr.distal[k]) for k in range(len(fr))]
    parts = [p for p in parts if p is not None] + [kin.flush()]
    assert all(len(p) == 1 for p in parts[:-1]) and len(parts[-1]) == L
    assert len(parts) - 1 == len(fr) - L
    batch = K.segment_states(fr, CF, lag=L, rate_hz=fr.rate)
    for key in _fields(batch):
        got = np.concatenate([getattr(p, key) for p in parts])
        assert np.array_equal(got, getattr(batch, key)), key


def test_streaming_converges_to_zero_phase_as_lag_grows():
    """Max error over a noisy 6 s trial vs the whole-trial result, at several lags (60 Hz).

    Measured: COM position 2.0e-3, 1.3e-3, 4.5e-5, 7.1e-7 m and COM acceleration 5.1, 1.3, 0.10,
    5e-4 m/s^2 at L = 5, 10, 20, 40 frames.
    """
    fr = _frames(noise=1e-3)
    ref = K.segment_states(fr, CF)
    pos, acc, alp = [], [], []
    for L in (5, 10, 20, 40):
        st = K.segment_states(fr, CF, lag=L, estimator="butterworth")
        assert st.valid.all()
        pos.append(np.abs(st.com - ref.com).max())
        acc.append(np.abs(st.com_acc - ref.com_acc).max())
        alp.append(np.abs(st.alpha - ref.alpha).max())
    for e in (pos, acc, alp):
        assert all(b < a for a, b in zip(e, e[1:])), e
        assert e[-1] < 1e-3 * e[0]
    assert pos[-1] < 1e-5 and acc[-1] < 1e-2
    # with a lag beyond the trial everything comes from the complete run: the batch result
    st = K.segment_states(fr, CF, lag=len(fr) + 5, estimator="butterworth")
    for key in _fields(st):
        np.testing.assert_allclose(getattr(st, key), getattr(ref, key), atol=1e-12)


# ------------------------------------------------------------------ gaps
def _hermite_bound(A, w, h):
    """Error bound of the gap fill for A sin(w t) (t in frames, gap h frames between the known
    samples): the cubic Hermite remainder A w^4 h^4 / 384 plus the effect of one-sided slopes,
    whose error is at most A w^2 / 2 per frame, through the basis h10 (max 4/27) times h."""
    return A * w ** 4 * h ** 4 / 384 + 4 / 27 * h * A * w ** 2 / 2


def test_fill_gaps_rule():
    n = 100
    t = np.arange(n, dtype=float)
    x = np.stack([0.3 * t + 2.0, np.sin(2 * np.pi * t / 60.0)], -1)
    y = x.copy()
    y[40:55] = np.nan          # 15 frames: filled
    y[70:86, 1] = np.nan       # 16 frames: not filled
    y[:3, 0] = np.nan          # leading: not extrapolated
    y[97:, 0] = np.nan         # trailing
    out, filled, bad, gaps = K.fill_gaps(y, max_gap=15)
    np.testing.assert_allclose(out[40:55, 0], x[40:55, 0], atol=1e-12)  # a line is exact
    # sine, amplitude 1, w = 2 pi / 60 per frame, h = 16 frames between the known samples:
    assert np.abs(out[40:55, 1] - x[40:55, 1]).max() < _hermite_bound(1.0, 2 * np.pi / 60, 16)
    assert filled[40:55].all() and filled.sum() == 30
    assert bad[70:86, 1].all() and np.isnan(out[70:86, 1]).all()
    assert bad[:3, 0].all() and bad[97:, 0].all()
    kinds = sorted((c, g0, g1, kd) for c, g0, g1, kd in gaps)
    assert kinds == [(0, 0, 2, "leading"), (0, 97, 99, "trailing"), (1, 70, 85, "long")]


def test_gaps_in_segment_states_filled_reported_or_refused():
    fr = _frames()
    p = fr.proximal.copy()
    d = fr.distal.copy()
    p[100:115, 1, :] = np.nan      # 15 frames of shank proximal: filled
    d[200:220, 2, 1] = np.nan      # 20 frames of foot distal y: too long
    bad = SegmentFrames(fr.t, fr.names, p, d)
    st, rep = K.segment_states(bad, CF, return_report=True)
    assert st.filled[100:115].tolist() == [2] * 15 and st.filled.sum() == 30
    assert st.valid[100:115].all()
    assert not st.valid[200:220].any() and st.valid[:200].all() and st.valid[220:].all()
    assert np.isnan(st.com[200:220]).all()
    assert rep.n_invalid == 20 and len(rep.gaps) == 1
    g = rep.gaps[0]
    assert (g.segment, g.endpoint, g.axis, g.first, g.last, g.kind) == \
        ("foot_r", "distal", "y", 200, 219, "long")
    # the filled stretch stays close to the truth: within the fill bound of the shank's largest
    # motion (x: 0.2 m at 1.1 Hz, 60 Hz frames, h = 16 frames)
    ref = K.segment_states(fr, CF)
    err = np.abs(st.proximal[100:115, 1] - ref.proximal[100:115, 1]).max()
    assert 0 < err < _hermite_bound(0.2, 2 * np.pi * 1.1 / 60, 16)
    with pytest.raises(DataError, match="foot_r.distal.y"):
        K.segment_states(bad, CF, strict=True)
    # the run after the long gap is filtered from scratch: away from its edges it matches
    ok = slice(220 + rep.edge_frames, len(fr) - rep.edge_frames)
    assert np.abs(st.com[ok] - ref.com[ok]).max() < 1e-4


def test_streaming_with_random_gaps_equals_batch_at_full_lag():
    """Random NaN bursts (short and long, whole endpoints or one coordinate): the streaming gap
    treatment is the batch one (same valid, filled, gaps, values)."""
    fr = _frames(n=300)
    rng = np.random.default_rng(11)
    for trial in range(12):
        p, d = fr.proximal.copy(), fr.distal.copy()
        for _ in range(rng.integers(1, 6)):
            arr = p if rng.random() < 0.5 else d
            g, ln = rng.integers(0, 300), rng.integers(1, 25)
            ax = slice(None) if rng.random() < 0.7 else int(rng.integers(2))
            arr[g:g + ln, rng.integers(3), ax] = np.nan
        gf = SegmentFrames(fr.t, fr.names, p, d)
        z, rz = K.segment_states(gf, CF, return_report=True)
        s, rs = K.segment_states(gf, CF, lag=400, return_report=True, estimator="butterworth")
        assert np.array_equal(z.valid, s.valid) and np.array_equal(z.filled, s.filled)
        assert sorted(map(str, rz.gaps)) == sorted(map(str, rs.gaps))
        for key in _fields(z):
            np.testing.assert_allclose(getattr(s, key), getattr(z, key), atol=1e-12,
                                       err_msg=f"trial {trial} {key}")


def test_streaming_nan_burst_recovers():
    """A 30-frame NaN burst of every marker: those frames come out invalid and counted, the filter
    restarts, and later frames are as good as if the burst had been the start of the data."""
    fr = _frames(noise=5e-4)
    p, d = fr.proximal.copy(), fr.distal.copy()
    p[150:180] = np.nan
    d[150:180] = np.nan
    gf = SegmentFrames(fr.t, fr.names, p, d)
    L = 20
    kin = K.FixedLagKinematics(CF, 60.0, lag_frames=L, names=NAMES)
    outs = [kin.step(gf.t[k], gf.proximal[k], gf.distal[k]) for k in range(len(gf))]
    outs = [o for o in outs if o is not None] + [kin.flush()]
    valid = np.concatenate([o.valid for o in outs])
    com = np.concatenate([o.com for o in outs])
    assert not valid[150:180].any() and valid[:150].all() and valid[180:].all()
    assert kin.stats["invalid"] == 30 and kin.stats["long_gaps"] == 12  # 3 segs x 2 ends x 2
    after = K.segment_states(_sub(gf, slice(180, None)), CF, lag=L, rate_hz=60.0)
    np.testing.assert_allclose(com[180:], after.com, atol=1e-12)
    ref = K.segment_states(fr, CF)
    e = kin.edge_frames
    assert np.abs(com[180 + e:-e] - ref.com[180 + e:-e]).max() < 2e-3


def test_streaming_short_gap_with_short_lag_is_late_then_used():
    """With L smaller than the gap, frames of a still-open gap are emitted invalid (counted as
    late); the gap is filled when it closes and the following frames are valid."""
    fr = _frames()
    p = fr.proximal.copy()
    p[100:110, 0] = np.nan
    gf = SegmentFrames(fr.t, fr.names, p, fr.distal)
    st, rep = K.segment_states(gf, CF, lag=4, return_report=True)
    late = ~st.valid
    assert late.sum() == rep.stats["late"] > 0
    assert np.flatnonzero(late).min() >= 100 and np.flatnonzero(late).max() <= 110
    assert st.valid[:100].all() and st.valid[111:].all()
    # with a lag of at least max_gap + 1 no frame is late and the gap is filled
    st2, rep2 = K.segment_states(gf, CF, lag=16, return_report=True)
    assert st2.valid.all() and rep2.stats["late"] == 0 and st2.filled[100:110].min() == 2
    # the bound is tight: a gap of max_gap = 15 frames needs lag 16 (it is filled when the frame
    # after its first sample arrives)
    p = fr.proximal.copy()
    p[100:115, 0] = np.nan
    gf = SegmentFrames(fr.t, fr.names, p, fr.distal)
    assert K.segment_states(gf, CF, lag=15, return_report=True)[1].stats["late"] == 1
    st3, rep3 = K.segment_states(gf, CF, lag=16, return_report=True)
    assert rep3.stats["late"] == 0 and st3.valid.all() and st3.filled.sum() == 30


# ------------------------------------------------------------------ time base
def test_rounded_millisecond_stamps_are_60hz():
    fr = _frames()
    t = np.round(fr.t, 3)
    assert set(np.round(np.diff(t), 3)) == {0.016, 0.017}
    assert abs(K.estimate_rate(t) - 60.0) < 0.05
    st = K.segment_states(SegmentFrames(t, fr.names, fr.proximal, fr.distal), CF)
    ref = K.segment_states(fr, CF)
    np.testing.assert_allclose(st.com_acc, ref.com_acc, rtol=0, atol=0.02)


def test_dropped_frame_is_a_filled_gap_and_bad_stamps_are_counted_or_refused():
    fr = _frames()
    keep = np.r_[0:100, 101:len(fr)]
    dropped = _sub(fr, keep)
    p, d = fr.proximal.copy(), fr.distal.copy()
    p[100] = np.nan
    d[100] = np.nan
    holed = SegmentFrames(fr.t, fr.names, p, d)
    for lag in (None, 25):
        a = K.segment_states(dropped, CF, lag=lag, rate_hz=60.0)
        b = K.segment_states(holed, CF, lag=lag, rate_hz=60.0)
        assert len(a) == len(fr) - 1
        for key in _fields(a):
            np.testing.assert_allclose(getattr(a, key), getattr(b, key)[keep], atol=1e-12)
    # streaming: duplicate and out-of-order stamps are dropped and counted
    kin = K.FixedLagKinematics(CF, 60.0, lag_frames=2, names=NAMES)
    n_out = 0
    for k in range(50):
        o = kin.step(fr.t[k], fr.proximal[k], fr.distal[k])
        n_out += 0 if o is None else len(o)
        if k == 20:
            assert kin.step(fr.t[k], fr.proximal[k], fr.distal[k]) is None
            assert kin.step(fr.t[k] - 0.05, fr.proximal[k], fr.distal[k]) is None
    assert kin.stats["duplicates"] == 1 and kin.stats["out_of_order"] == 1 and n_out == 48
    # an interval of 1.5 frames is neither a frame nor a dropped frame
    with pytest.raises(DataError, match="not a multiple"):
        kin.step(fr.t[49] + 1.5 / 60.0, fr.proximal[0], fr.distal[0])


# ------------------------------------------------------------------ bad input
def test_bad_parameters_and_data_are_refused():
    fr = _frames()
    with pytest.raises(ConfigError, match="cutoff"):
        K.segment_states(fr, CF, cutoff_hz=40.0)
    with pytest.raises(ConfigError, match="order"):
        K.segment_states(fr, CF, order=0)
    with pytest.raises(ConfigError, match="com_fraction"):
        K.segment_states(fr, CF[:2])
    with pytest.raises(ConfigError, match="lag_frames"):
        K.FixedLagKinematics(CF, 60.0, lag_frames=-1, names=NAMES)
    with pytest.raises(ConfigError, match="rate_hz"):
        K.FixedLagKinematics(CF, 0.0, names=NAMES)
    p = fr.proximal.copy()
    p[:, 2] = np.nan
    with pytest.raises(DataError, match="foot_r"):
        K.segment_states(SegmentFrames(fr.t, fr.names, p, fr.distal), CF)
    kin = K.FixedLagKinematics(CF, 60.0, names=NAMES)
    with pytest.raises(DataError, match="shape"):
        kin.step(0.0, np.zeros((2, 2)), np.zeros((3, 2)))


# ------------------------------------------------------------------ real trial
def test_real_trial_streaming_converges():
    """gait2354 (60 Hz, via the io layer): streaming error vs the whole-trial result falls with L.

    Measured: COM 1.2e-3, 6.1e-4, 5.9e-5, 9.7e-7 m; COM acceleration 4.3, 1.3, 0.12, 4.8e-4 m/s^2;
    angular acceleration 17.8, 4.7, 0.35, 3.7e-3 rad/s^2 at L = 5, 10, 20, 40.
    """
    walk = DATA / "gait2354" / "subject01_walk1.trc"
    if not walk.exists():
        pytest.skip(f"../shared/data not found: {walk}")
    from conftest import gait2354_frames
    from loadcarriage_ros.core.body import BodyModel
    fr = gait2354_frames()
    cf = BodyModel.default(72.6).com_fractions(fr.names)
    ref = K.segment_states(fr, cf)
    assert ref.valid.all()
    errs = []
    for L in (5, 10, 20, 40):
        st = K.segment_states(fr, cf, lag=L, estimator="butterworth")
        errs.append((np.abs(st.com - ref.com).max(), np.abs(st.com_acc - ref.com_acc).max(),
                     np.abs(st.alpha - ref.alpha).max()))
    errs = np.array(errs)
    assert np.all(np.diff(errs, axis=0) < 0), errs
    assert errs[-1, 0] < 1e-5 and errs[-1, 1] < 1e-2 and errs[-1, 2] < 5e-2


# ------------------------------------------------------------------ the fixed-lag linear map
@pytest.mark.parametrize("factor", [1, 2])
@pytest.mark.parametrize("rate,L", [(60.0, 0), (60.0, 7), (120.0, 12), (120.0, 40)])
def test_lag_map_is_the_truncated_zero_phase_window(rate, L, factor):
    """LagMap (one matrix product of the last forward outputs and raw samples) gives the window
    the procedure it replaces gives: odd end pad (P samples, or factor x P with
    ``end_pad_factor``), forward filter from the state after the newest sample, backward pass
    (the zero-phase filter of the run truncated at the newest sample)."""
    from scipy.signal import lfilter, lfilter_zi
    b, a = K.butter_coefficients(rate)
    P = K.edge_frames(rate)
    q = factor * P
    lm = K.LagMap(b, a, P, L, q)
    assert lm.Lx == q + 1 and lm.pad == q
    zi = lfilter_zi(b, a)[:, None]
    rng = np.random.default_rng(3)
    x = np.cumsum(rng.standard_normal((300, 5)), axis=0)
    for m in (150, 299):
        xs = x[:m + 1]
        ext = np.concatenate([K._odd_pad_start(xs, P), xs])
        yf = lfilter(b, a, ext, axis=0, zi=zi * ext[0])[0][P:]
        full = np.concatenate([K._odd_pad_start(xs, P), xs, K._odd_pad_end(xs, q)])
        y = lfilter(b, a, full, axis=0, zi=zi * full[0])[0]
        ref = lfilter(b, a, y[::-1], axis=0, zi=zi * y[-1])[0][::-1][P:]   # frames 0..m, pad
        if factor == 1:          # the library's zero-phase filter, with its P-sample pads
            np.testing.assert_allclose(ref[:m + 1 + P], K.zero_phase_filter(
                xs, b, a, P, keep_pad=True)[P:], rtol=0, atol=1e-12 * np.abs(x).max())
        got = lm.one(yf[-lm.Ly:], xs[-lm.Lx:])            # frames m-L-2 .. m-L+2
        j = m - L
        np.testing.assert_allclose(got, ref[j - 2:j + 3], rtol=0, atol=1e-9 * np.abs(x).max())


@pytest.mark.parametrize("estimator,factor", [("butterworth", 1), ("butterworth", 2),
                                              ("kalman", 1)])
@pytest.mark.parametrize("L", [0, 3, 12, 40, 400])
def test_batch_fixed_lag_is_bit_identical_to_stepping(L, estimator, factor, monkeypatch):
    """segment_states(lag=L) on a gap-free trial (the vectorised path: LagMap over all sliding
    windows) equals FixedLagKinematics stepped frame by frame to the last bit, counters and
    angles unwrapped over several full turns included; L = 400 > the trial takes the stepping
    path (nothing for the map to do). With ``end_pad_factor = 2`` the same: the map is built
    for the 2P-sample reflection and both sides take it (the stream's one-call LagMap step and
    the batch's sliding windows, counted). The Kalman (the default estimator): the stream's
    compiled one-call step, and the batch's one compiled loop of the same per-frame kernel
    (``KalmanRun.emit_rows``) over all but its first and last frames, both counted."""
    from loadcarriage_ros.core import estimators as E
    used = {"stream": 0, "batch": 0, "rows": 0}
    step_fast, batch_fast = K.FixedLagKinematics._lag_step_fast, K._fixed_lag_batch
    emit_rows = E.KalmanRun.emit_rows

    def count_rows(self, X, *a):
        used["rows"] += X.shape[0]
        return emit_rows(self, X, *a)

    def count_step(self, *a):
        used["stream"] += 1
        return step_fast(self, *a)

    def count_batch(*a, **k):
        out = batch_fast(*a, **k)
        used["batch"] += out is not None
        return out
    monkeypatch.setattr(K.FixedLagKinematics, "_lag_step_fast", count_step)
    monkeypatch.setattr(K, "_fixed_lag_batch", count_batch)
    monkeypatch.setattr(E.KalmanRun, "emit_rows", count_rows)
    ep = {"end_pad_factor": factor}
    fr = _frames(rate=120.0, n=360, noise=1e-3)
    t = fr.t
    prox, dist = fr.proximal.copy(), fr.distal.copy()
    th = 2.5 * 2 * np.pi * t / t[-1]                 # the foot turns 2.5 times
    dist[:, 2] = prox[:, 2] + 0.2 * np.c_[np.cos(th), np.sin(th)]
    fr = SegmentFrames(t=t, names=NAMES, proximal=prox, distal=dist)
    batch, rep = K.segment_states(fr, CF, lag=L, rate_hz=120.0, return_report=True,
                                  estimator=estimator, estimator_params=ep)
    kin = K.FixedLagKinematics(CF, 120.0, lag_frames=L, names=NAMES, estimator=estimator,
                               estimator_params=ep)
    parts = [kin.step(t[k], prox[k], dist[k]) for k in range(len(t))] + [kin.flush()]
    parts = [p for p in parts if p is not None]
    for key in _fields(batch) + ("t", "valid", "filled"):
        got = np.concatenate([getattr(p, key) for p in parts])
        assert np.array_equal(got, getattr(batch, key), equal_nan=True), key
    assert rep.stats == kin.stats
    if 0 < L < 400 and estimator == "butterworth":    # both sides ran the map for most frames
        assert used["batch"] == 1 and used["stream"] > len(t) - 2 * factor * 39 - L, used
    elif 0 < L < 400:           # the stream's one-call step, the batch's loop of its kernel
        n_fast = len(t) - L - 5
        assert used["batch"] == 1 and used["rows"] > n_fast, used
        assert n_fast < used["stream"] <= len(t) - L, used       # the batch steps one frame
    d = np.diff(batch.angle[batch.valid, 2])
    assert np.abs(d).max() < 0.5 and batch.angle[batch.valid, 2].max() > 4 * np.pi


def _zero_phase_reference(fr: SegmentFrames, rate: float, padlen: int, max_gap: int,
                          min_run: int) -> dict:
    """The zero-phase batch as the previous code computed it, run by run: fill_gaps, then per
    run zero_phase_filter (scipy's lfilter both ways), the 5-point derivatives (_derive) and
    numpy.unwrap of the raw angles, written into NaN-filled outputs."""
    gidx, xg = K._frames_to_grid(fr, rate, max_gap, 0.2)
    b, a = K.butter_coefficients(rate, 6.0, 4)
    filled, was_filled, bad, _ = K.fill_gaps(xg, max_gap)
    ng, s = xg.shape[0], len(fr.names)
    out = {k: np.full((ng, s, 2), np.nan) for k in ("proximal", "distal", "com", "com_vel",
                                                       "com_acc")}
    out.update({k: np.full((ng, s), np.nan) for k in ("angle", "omega", "alpha")})
    out["valid"] = np.zeros(ng, bool)
    out["filled"] = was_filled.sum(axis=1)
    d = np.diff(np.concatenate([[0], (~bad.any(axis=1)).astype(np.int8), [0]]))
    for r0, r1 in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
        if r1 - r0 < min_run:
            continue
        y = K.zero_phase_filter(filled[r0:r1], b, a, padlen, keep_pad=True)
        pp = min(padlen, r1 - r0 - 1)
        vals = K._derive(y[pp - 2:pp + (r1 - r0) + 2], CF, 1.0 / rate)
        for k, v in zip(("proximal", "distal", "com", "com_vel", "com_acc", "angle", "omega",
                         "alpha"), vals):
            out[k][r0:r1] = np.unwrap(v, axis=0) if k == "angle" else v
        out["valid"][r0:r1] = True
    return {k: v[gidx] for k, v in out.items()}


@pytest.mark.parametrize("padlen,max_gap,min_run", [(None, 15, 3), (60, 3, 5), (2, 15, 3)])
def test_zero_phase_batch_is_filter_derive_unwrap_to_the_bit(padlen, max_gap, min_run):
    """The zero-phase batch's one compiled pass (_zero_phase_runs: in-place odd padding, the
    forward-backward DF2T, derivatives, unwrap, NaN outside the runs) gives exactly the numbers
    of zero_phase_filter + _derive + numpy.unwrap run by run, on a trial with a spinning
    segment (angles through +-pi), filled, long, leading and trailing gaps, runs shorter than
    min_run and dropped frames."""
    rate, n = 100.0, 900
    t = np.arange(n) / rate
    rng = np.random.default_rng(11)
    prox = np.zeros((n, 3, 2))
    prox[..., 0] = t[:, None]
    prox[..., 1] = 1.0
    th = 9.0 * t[:, None] + np.array([0.0, 1.0, 2.0])[None]   # 9 rad/s: many wraps
    dist = prox + 0.3 * np.stack([np.cos(th), np.sin(th)], -1)
    prox += 1e-3 * rng.standard_normal(prox.shape)
    dist += 1e-3 * rng.standard_normal(dist.shape)
    prox[100:105, 1, 0] = np.nan            # short: filled
    dist[300:340, 2, 1] = np.nan            # long
    prox[600:602, 0] = np.nan
    dist[700] = np.nan
    prox[0:3, 2, 1] = np.nan                # leading
    prox[-2:, 1] = np.nan                   # trailing
    dist[500:517, 0, 0] = np.nan            # long, then runs of 1 and 2 frames
    dist[518, 0, 0] = dist[521:523, 0, 0] = np.nan
    keep = np.ones(n, bool)
    keep[[50, 51, 400, 800, 801, 802]] = False
    for rows in (np.ones(n, bool), keep):
        fr = SegmentFrames(t=t[rows], names=NAMES, proximal=prox[rows], distal=dist[rows])
        st = K.segment_states(fr, CF, rate_hz=rate, padlen=padlen, max_gap=max_gap,
                              min_run=min_run)
        p = max(2, padlen if padlen is not None else K.edge_frames(rate))
        ref = _zero_phase_reference(fr, rate, p, max_gap, min_run)
        assert 0 < int(ref["valid"].sum()) < len(fr)
        assert np.ptp(ref["angle"][ref["valid"]], axis=0).min() > 4 * np.pi
        for k, v in ref.items():
            np.testing.assert_array_equal(getattr(st, k), v, err_msg=k)
    with pytest.raises(ConfigError, match="min_run"):
        K.segment_states(fr, CF, rate_hz=rate, min_run=2)


def test_batch_filter_kernels_equal_the_stream_and_scipy_operations():
    """_df2t_rows (the batch's DF2T, loops interchanged) is _df2t to the bit; _filtfilt_run is
    zero_phase_filter(keep_pad=True) to the bit on runs longer and shorter than the pad;
    _mod_2pi is Python's float modulo up to the sign of a zero."""
    rng = np.random.default_rng(4)
    b, a = K.butter_coefficients(120.0, 6.0, 4)
    zi = K.lfilter_zi(b, a)
    x = np.cumsum(rng.standard_normal((300, 6)), axis=0)
    z1, z2 = np.outer(zi, x[0]), np.outer(zi, x[0])
    y1, y2 = np.empty(6), np.empty(6)
    for row in x:
        K._df2t(b, a, z1, row, y1)
        K._df2t_rows(b, a, z2, row, y2)
        assert np.array_equal(y1, y2) and np.array_equal(z1, z2)
    for r0, r1, p in ((0, 300, 39), (10, 40, 39), (5, 8, 39), (0, 300, 2)):
        ref = K.zero_phase_filter(x[r0:r1], b, a, p, keep_pad=True)
        y = np.full((ref.shape[0] + 3, 6), -7.0)
        assert K._filtfilt_run(x, r0, r1, p, b, a, zi, y) == min(p, r1 - r0 - 1)
        assert np.array_equal(y[:ref.shape[0]], ref) and np.all(y[ref.shape[0]:] == -7.0)
    for u in (0.0, -0.0, 1e-300, 3.0, 2 * np.pi, np.nextafter(2 * np.pi, 0), 7.0, -1e-9, -4.0,
              1e6, -1e6, np.inf, np.nan):
        got, want = K._mod_2pi(u), u % (2 * np.pi)
        assert (np.isnan(got) and np.isnan(want)) or got == want, u


class _PerCoordinateGapStage(K.FixedLagKinematics):
    """The streaming gap stage as it was before the compiled kernel (``_arrive`` ->
    ``_arrive_coord`` per coordinate -> ``_resolve_gap``; a copy of the code replaced in
    session 5, with the shared ``_hermite``), to check ``_arrive_gaps`` against it."""

    def _arrive_gaps(self, x, t, k):
        meas = np.isfinite(x)
        self._frames[k] = {"t": t, "x": x.copy(), "status": np.where(meas, 0, 3).astype(np.int8)}
        for c in range(self.C):
            self._arrive_coord(c, k, x[c], meas[c])

    def _arrive_coord(self, c, k, v, measured):
        if self._closing[c] >= 0:
            self._resolve_gap(c, self._closing[c], v if measured else None)
        if measured:
            if self._long[c]:
                self._record_long(c)
            if self._gap_start[c] >= 0:
                self._closing[c] = k
            self._prev_meas[c] = self._last_idx[c] == k - 1
            self._prev_val[c] = self._last_val[c]
            self._last_val[c] = v
            self._last_idx[c] = k
            return
        if self._long[c]:
            self._frames[k]["status"][c] = 2
            return
        if self._last_idx[c] < 0:
            self._long[c] = True
            self._long_start[c] = k
            self._long_kind[c] = "leading"
            self._frames[k]["status"][c] = 2
            return
        if self._gap_start[c] < 0:
            self._gap_start[c] = k
            p0 = self._last_val[c]
            self._m0[c] = (p0 - self._prev_val[c]) if self._prev_meas[c] else np.nan
        length = k - self._gap_start[c] + 1
        if length > self.max_gap:
            g = self._gap_start[c]
            self._gap_start[c] = -1
            self._long[c] = True
            self._long_start[c] = g
            self._long_kind[c] = "long"
            for i in range(g, k + 1):
                if i in self._frames:
                    self._frames[i]["status"][c] = 2


@pytest.mark.parametrize("estimator,params,L", [("butterworth", {}, 12),
                                                ("butterworth", {"end_pad_factor": 2}, 6),
                                                ("kalman", {}, 12), ("kalman", {}, 3)])
def test_compiled_gap_stage_equals_the_per_coordinate_code(estimator, params, L):
    """``_arrive_gaps`` (one compiled call for every coordinate) gives the per-coordinate code it
    replaced the same stream to the bit: dropped camera frames (1, 2, 5 in a row), single
    coordinates missing for 1-15 frames, a gap longer than max_gap, a coordinate missing from
    the start (leading) and one missing at the end (trailing), gaps overlapping other gaps and
    closing on a missing sample; the unfilled gaps and the counters too."""
    rng = np.random.default_rng(3)
    fr = _frames(rate=120.0, n=700, noise=1e-3)
    prox, dist = fr.proximal.copy(), fr.distal.copy()
    prox[:9, 1, 0] = np.nan                          # leading
    for _ in range(40):                              # short single-coordinate gaps
        k0, h = int(rng.integers(20, 650)), int(rng.integers(1, 16))
        arr = prox if rng.random() < 0.5 else dist
        arr[k0:k0 + h, rng.integers(0, 3), rng.integers(0, 2)] = np.nan
    dist[300:330, 2, 1] = np.nan                     # long (> max_gap 15)
    dist[690:, 0, 0] = np.nan                        # trailing
    drop = set(range(100, 101)) | set(range(200, 202)) | set(range(400, 405)) | \
        set(int(k) for k in rng.integers(30, 690, 15))
    keep = [k for k in range(len(fr)) if k not in drop]

    def run(cls):
        kin = cls(CF, 120.0, lag_frames=L, names=NAMES, estimator=estimator,
                  estimator_params=params)
        parts = [kin.step(fr.t[k], prox[k], dist[k]) for k in keep] + [kin.flush()]
        return [p for p in parts if p is not None], kin

    new, kn = run(K.FixedLagKinematics)
    old, ko = run(_PerCoordinateGapStage)
    assert kn.stats == ko.stats and kn.stats["dropped_frames"] > 20
    assert [str(g) for g in kn.gaps] == [str(g) for g in ko.gaps]
    assert {g.kind for g in kn.gaps} >= {"leading", "long", "trailing"}
    assert kn.stats["filled_coords"] > 50
    for key in _fields(new[0]) + ("t", "valid", "filled"):
        a = np.concatenate([getattr(p, key) for p in new])
        b = np.concatenate([getattr(p, key) for p in old])
        assert np.array_equal(a, b, equal_nan=True), key


def test_hermite_equals_the_numpy_basis_it_replaced():
    """``_hermite`` (the compiled basis with s^2, s^3 as products) against the numpy expression
    it replaced (``s ** 3``, which numpy may evaluate with a SIMD pow): to 1e-15 of the values'
    scale, over every gap length up to 40 and random end values and slopes."""
    rng = np.random.default_rng(0)
    for h in range(1, 41):
        for _ in range(20):
            p0, p1, m0, m1 = rng.normal(size=4)
            s = np.arange(1, h) / h
            ref = ((2 * s ** 3 - 3 * s ** 2 + 1) * p0 + (s ** 3 - 2 * s ** 2 + s) * h * m0
                   + (-2 * s ** 3 + 3 * s ** 2) * p1 + (s ** 3 - s ** 2) * h * m1)
            got = K._hermite(p0, p1, m0, m1, h)
            assert got.shape == ref.shape
            scale = 1.0 + abs(p0) + abs(p1) + h * (abs(m0) + abs(m1))
            np.testing.assert_allclose(got, ref, rtol=0, atol=1e-15 * scale)