"""Energetics: joint power and MEE per gait cycle (Aleshinsky; MODEL.md "Energetics")."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from loadcarriage_ros.core.body import BodyModel
from loadcarriage_ros.core.energetics import MeeAccumulator, mee_per_cycle
from loadcarriage_ros.core.errors import ConfigError, DataError
from loadcarriage_ros.core.inverse_dynamics import inverse_dynamics

_spec = importlib.util.spec_from_file_location(
    "_id_synth_e", Path(__file__).resolve().parent / "test_inverse_dynamics.py")
syn = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(syn)


def test_sinusoidal_power_analytic_mee_and_second_order_convergence():
    A = np.array([10.0, 3.0])
    w = 2 * np.pi * 1.3
    T = 2 * np.pi / w
    errs = []
    for dt in (1e-3, 5e-4):
        t = np.arange(-0.1, 2 * T + 0.1, dt)
        P = A[None, :] * np.sin(w * t)[:, None]
        res = mee_per_cycle(t, P, [0.0, T, 2 * T])   # bounds fall between samples
        assert len(res) == 2 and res.dropped == 0
        np.testing.assert_allclose(res.mee, np.tile(4 * A / w, (2, 1)), rtol=1e-5)
        np.testing.assert_allclose(res.positive, np.tile(2 * A / w, (2, 1)), rtol=1e-5)
        np.testing.assert_allclose(res.negative, np.tile(-2 * A / w, (2, 1)), rtol=1e-5)
        np.testing.assert_allclose(res.mee, res.positive - res.negative, rtol=1e-13)
        np.testing.assert_allclose(res.total, res.mee.sum(1), rtol=1e-13)
    # order of the rule: P = -exp(t) on [0, 1] (bounds on samples): error (e - 1) dt^2 / 12
    for n in (101, 201):
        t = np.linspace(0.0, 1.0, n)
        q = mee_per_cycle(t, -np.exp(t)[:, None], [0.0, 1.0])
        np.testing.assert_allclose(q.positive, 0.0)
        dt = t[1]
        errs.append(q.mee[0, 0] - (np.e - 1))
        np.testing.assert_allclose(errs[-1], (np.e - 1) * dt ** 2 / 12, rtol=1e-3)
    assert 3.9 < errs[0] / errs[1] < 4.1


def test_elbow_lift_power_sign_and_work_equal_potential_energy():
    """Static body, right forearm raised from hanging to horizontal and lowered again about the
    static elbow, theta = -pi/2 + (pi/4)(1 - cos(pi t / T)): elbow moment (hand-derived)
    m g x_lever + (I + m (fL)^2) alpha; power M omega > 0 while lifting, < 0 while lowering;
    positive work = -negative work = m g f L (the inertial part integrates to 1/2 J omega^2 = 0)."""
    body = BodyModel.default(75.0)
    T = 1.0
    t = np.linspace(0.0, 2 * T, 2001)
    th = -np.pi / 2 + (np.pi / 4) * (1 - np.cos(np.pi * t / T))
    om = (np.pi ** 2 / (4 * T)) * np.sin(np.pi * t / T)
    al = (np.pi ** 3 / (4 * T ** 2)) * np.cos(np.pi * t / T)
    ang = syn.static_angles(len(t))
    ang["forearm_r"] = (th, om, al)
    st, P = syn.synthetic_body(t, ang, syn.static_root(len(t)))
    c = syn._contact([[True, False]] * len(t), np.nan, -1)
    res = inverse_dynamics(body, st, c)
    k = res.joint("elbow_r")
    seg = body.segment("forearm_r")
    m = body.mass("forearm_r")
    L = syn.LEN["forearm_r"]
    fL = seg.com_frac * L
    J = m * (seg.gyration_frac * L) ** 2 + m * fL ** 2
    np.testing.assert_allclose(res.joint_moment[:, k], m * 9.81 * fL * np.cos(th) + J * al,
                               atol=1e-9)
    inner = (t > 0) & (t < 2 * T)
    lifting = inner & (t < T)
    assert np.all(res.joint_power[lifting, k] > 0)
    assert np.all(res.joint_power[inner & (t > T), k] < 0)
    e = mee_per_cycle(t, res.joint_power, [0.0, 2 * T], joint_names=res.joint_names)
    work = m * 9.81 * fL
    np.testing.assert_allclose(e.positive[0, k], work, rtol=1e-5)
    np.testing.assert_allclose(e.negative[0, k], -work, rtol=1e-5)
    np.testing.assert_allclose(e.mee[0, k], 2 * work, rtol=1e-5)
    # the humerus is static, so the shoulder does no work
    np.testing.assert_allclose(e.mee[0, res.joint("shoulder_r")], 0.0, atol=1e-12)


def _stream(t, P, bounds, lag_frames, **kw):
    """Feed samples one at a time; call close_cycle for each bound `lag_frames` samples late
    (negative: that many samples early, i.e. a bound in the future)."""
    acc = MeeAccumulator(P.shape[1], **kw)
    out = []
    bi = 0
    for n in range(len(t)):
        out += acc.step(t[n], P[n])
        ref = t[n - lag_frames] if 0 <= n - lag_frames < len(t) else None
        while bi < len(bounds) and ref is not None and bounds[bi] <= ref:
            c = acc.close_cycle(bounds[bi])
            if c is not None:
                out.append(c)
            bi += 1
    return out, acc


@pytest.mark.parametrize("lag", [0, 3, 17, -5])
@pytest.mark.parametrize("nan", ["propagate", "skip"])
def test_streaming_equals_batch_exactly(lag, nan):
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.005, 0.012, 800))
    P = rng.normal(0, 50, (800, 12))
    P[100, 3] = np.nan
    P[400:403] = np.nan
    bounds = np.sort(rng.uniform(t[0] - 0.3, t[-1] + 0.3, 9))
    bounds[0] = t[0] - 0.2
    batch = mee_per_cycle(t, P, bounds, nan=nan)
    out, acc = _stream(t, P, bounds, lag, nan=nan)
    assert len(out) == len(batch) > 3
    for i, c in enumerate(out):
        np.testing.assert_array_equal(c.mee, batch.mee[i])
        np.testing.assert_array_equal(c.positive, batch.positive[i])
        np.testing.assert_array_equal(c.negative, batch.negative[i])
        assert c.total == batch.total[i] or (np.isnan(c.total) and np.isnan(batch.total[i]))
        assert (c.start, c.end) == (batch.start[i], batch.end[i])
    assert acc.skipped == batch.skipped
    if nan == "propagate":
        hit = (batch.start < t[403]) & (batch.end > t[399])
        assert np.isnan(batch.mee[hit]).all() and hit.any()
        assert np.isfinite(batch.mee[~hit][:, [0, 1, 2, 4]]).all()
    else:
        assert np.isfinite(batch.mee).all() and batch.skipped == 4


def test_bad_input():
    t = np.arange(10) * 0.01
    P = np.zeros((10, 2))
    with pytest.raises(DataError, match="strictly increasing"):
        mee_per_cycle(t[::-1], P, [0.0, 0.05])
    with pytest.raises(DataError, match="cycle_bounds"):
        mee_per_cycle(t, P, [0.05, 0.01])
    with pytest.raises(DataError, match="shape"):
        mee_per_cycle(t, P[:5], [0.0, 0.05])
    with pytest.raises(ConfigError, match="nan"):
        mee_per_cycle(t, P, [0.0, 0.05], nan="zero")
    r = mee_per_cycle(t, P, [-1.0, 0.05, 0.08, 5.0])
    assert len(r) == 1 and r.dropped == 2
    acc = MeeAccumulator(2, history=0.03)
    for n in range(10):
        acc.step(t[n], P[n])
    with pytest.raises(DataError, match="older than the kept history"):
        acc.close_cycle(0.01)
    with pytest.raises(DataError, match="does not increase"):
        acc.step(0.05, P[0])
    with pytest.raises(DataError, match="expected 2"):
        acc.step(1.0, np.zeros(3))


def test_cycle_pairs_equal_consecutive_bounds():
    rng = np.random.default_rng(4)
    t = np.cumsum(rng.uniform(0.005, 0.01, 400))
    P = rng.normal(0, 20, (400, 3))
    b = np.array([t[10] + 0.001, t[150] + 0.002, t[300] - 0.001])
    seq = mee_per_cycle(t, P, b)
    pairs = mee_per_cycle(t, P, [(b[0], b[1]), (b[1], b[2])])
    np.testing.assert_array_equal(pairs.mee, seq.mee)
    np.testing.assert_array_equal(pairs.total, seq.total)
    with pytest.raises(DataError, match="end > start"):
        mee_per_cycle(t, P, [(b[1], b[0])])


def test_batch_cumulative_integrals_equal_the_array_formula():
    """``mee_per_cycle``'s cumulative integrals come from one compiled loop of the streaming
    sample kernel (``energetics._mee_rows``): equal, to the last bit, to the array form of the
    same trapezoid (|P|, max(P, 0), min(P, 0) with NaN -> 0; increments 0.5 (g0 + g1) dt, 0 on
    an interval touching a NaN; cumulative sums) on uneven samples with NaNs."""
    from loadcarriage_ros.core.energetics import _mee_rows
    rng = np.random.default_rng(11)
    N, J = 700, 4
    t = np.cumsum(0.008 + 0.002 * rng.random(N))
    P = 40 * rng.standard_normal((N, J))
    P[rng.random((N, J)) < 0.02] = np.nan
    P[5, 2] = np.inf
    bad = ~np.isfinite(P)
    q = np.where(bad, 0.0, P)
    g = np.stack([np.abs(q), np.maximum(q, 0.0), np.minimum(q, 0.0)], axis=-1)
    bad_i = bad[:-1] | bad[1:]
    inc = np.where(bad_i[..., None], 0.0, 0.5 * (g[:-1] + g[1:]) * (t[1:] - t[:-1])[:, None, None])
    C_ref = np.concatenate([np.zeros((1, J, 3)), np.cumsum(inc, axis=0)])
    K_ref = np.concatenate([np.zeros((1, J), np.int64), np.cumsum(bad_i, axis=0)])
    G, B = np.empty((N, J, 3)), np.empty((N, J), np.bool_)
    C, K = np.full((N, J, 3), -7.0), np.full((N, J), -7, np.int64)
    _mee_rows(t, P, G.reshape(N, 3 * J), B, C.reshape(N, 3 * J), K)
    assert np.array_equal(G, g) and np.array_equal(B, bad)
    assert np.array_equal(C, C_ref) and np.array_equal(K, K_ref)
    res = mee_per_cycle(t, P, t[[3, 150, 333, 600]] + 0.001)
    assert len(res) == 3 and np.isnan(res.mee).all() and (res.nan_intervals > 0).all()
    res = mee_per_cycle(t, P, t[[3, 150, 333, 600]] + 0.001, nan="skip")
    assert len(res) == 3 and np.isfinite(res.mee).all() and res.skipped == int(bad.any(1).sum())
