"""Backpack model (MODEL.md eqs 4-9): identities, analytic solutions, integrator properties,
parameter validation.  Nothing here compares against numbers the code itself produced before."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from loadcarriage_ros.core.errors import ConfigError, DataError
from loadcarriage_ros.core.pack import (
    DEFAULT_CONFIG, G, PackIntegrator, PackModel, StrapGeometry, TrunkMotion, simulate_pack,
    static_equilibrium,
)
from loadcarriage_ros.core.types import SEGMENTS, SegmentStates

T_CYCLE = 1.1
OMEGA = 2 * math.pi / T_CYCLE


def _sines(t, terms, d=0):
    """sum A sin(w t + p) and its d-th time derivative."""
    out = np.zeros_like(t)
    for A, w, p in terms:
        out += A * w ** d * np.sin(w * t + p + d * math.pi / 2)
    return out


#: A walking-like trunk motion, periodic in T_CYCLE (plus constant forward speed).
X_TERMS = [(0.015, 2 * OMEGA, 1.2), (0.004, 4 * OMEGA, 0.1)]
Y_TERMS = [(0.025, 2 * OMEGA, 0.0), (0.004, 4 * OMEGA, 0.7)]
TH_TERMS = [(0.02, 2 * OMEGA, 0.4), (0.01, OMEGA, 0.2)]


def analytic_trunk(t, speed=1.1, y0=1.25, th0=math.pi / 2 + 0.06, scale=1.0) -> TrunkMotion:
    """TrunkMotion whose accelerations/rates are the exact derivatives of its positions/angle."""
    xs = [(a * scale, w, p) for a, w, p in X_TERMS]
    ys = [(a * scale, w, p) for a, w, p in Y_TERMS]
    ths = [(a * scale, w, p) for a, w, p in TH_TERMS]
    return TrunkMotion(
        t=t, ax=_sines(t, xs, 2), ay=_sines(t, ys, 2), theta=th0 + _sines(t, ths),
        omega=_sines(t, ths, 1), alpha=_sines(t, ths, 2),
        x=speed * t + _sines(t, xs), y=y0 + _sines(t, ys))


def nonlinear_model(**kw) -> PackModel:
    base = dict(mass=10.0, inertia=0.14, d_x=-0.2, d_y=0.1, a1=1200.0, a2=4000.0, a3=2.0e5,
                b1=60.0, b2=40.0, b3=300.0, c1=1.5, c2=4.0, c3=20.0)
    base.update(kw)
    return PackModel(**base)


def rest_trunk(n, rate, theta=math.pi / 2) -> TrunkMotion:
    z = np.zeros(n)
    return TrunkMotion(t=np.arange(n) / rate, ax=z, ay=z, theta=z + theta, omega=z, alpha=z)


# --------------------------------------------------------------------------- parameters
def test_default_file_matches_documented_defaults():
    """config/pack.yaml and the dataclass defaults are the same documented model; f_n ~ 2 Hz."""
    m = PackModel.from_yaml(DEFAULT_CONFIG)
    assert m == PackModel()
    assert m.mass == 10.0 and m.d_x < 0
    assert 1.8 < m.natural_frequency < 2.3
    assert m.k == pytest.approx(1.0) and m.zeta == pytest.approx(0.30)


def test_stiffness_and_damping_forms_agree():
    a = PackModel.from_dict({"suspension": {"K0": 2000.0, "k": 0.4, "zeta": 0.15}})
    b = PackModel.from_dict({"suspension": {"K0": 2000.0, "K": 800.0,
                                            "b1": 2 * 0.15 * math.sqrt(800.0 * 10.0)}})
    c = PackModel.linear(10.0, k=0.4, zeta=0.15, K0=2000.0)
    assert a.a1 == pytest.approx(800.0) and b.a1 == 800.0 and c.a1 == pytest.approx(800.0)
    assert a.b1 == pytest.approx(b.b1, rel=1e-15) and c.b1 == pytest.approx(b.b1, rel=1e-15)
    assert a.zeta == pytest.approx(0.15) and a.k == pytest.approx(0.4)


@pytest.mark.parametrize("d, key", [
    ({"pack": {"mass": -1.0}}, "pack.mass"),
    ({"pack": {"mass": 0}}, "pack.mass"),
    ({"pack": {"inertia": -0.1}}, "pack.inertia"),
    ({"pack": {"mass": "ten"}}, "pack.mass"),
    ({"pack": {"d_x": True}}, "pack.d_x"),
    ({"pack": {"d_y": float("nan")}}, "pack.d_y"),
    ({"pack": {"colour": 1.0}}, "colour"),
    ({"bag": {}}, "bag"),
    ({"suspension": {"K": 0.0}}, "zeta"),              # zeta needs K > 0 (divides)
    ({"suspension": {"k": 0.0, "zeta": 0.2}}, "zeta"),
    ({"suspension": {"K0": 0.0}}, "K0"),
    ({"suspension": {"K": 1000.0, "k": 0.5}}, "one of a1 / K / k"),
    ({"suspension": {"b1": 10.0, "zeta": 0.5}}, "one of b1 / zeta"),
    ({"suspension": {"zeta": -0.1}}, "zeta"),
    ({"suspension": {"a1": -100.0, "b1": 1.0}}, "a1"),
    ({"suspension": {"b1": -1.0}}, "b1"),
    ({"suspension": {"b2": -50.0}}, "b1, b2, b3"),
    ({"suspension": {"c1": -10.0}}, "c1"),             # m_p + c1 = 0: eq. (8) not solvable
    ({"suspension": {"c2": -1.0}}, "c1, c2, c3"),      # c2 < 0 without c3: G not monotone
    ({"suspension": {"c2": -10.0, "c3": 1.0}}, "c1, c2, c3"),
    ({"suspension": {"c3": -1.0}}, "c1, c2, c3"),
    ({"suspension": {"a2": -100.0}}, "a1, a2, a3"),
    ({"straps": {"shoulder_y": -0.3}}, "shoulder_y"),
    ({"straps": {"hip_tangential_share": 1.5}}, "hip_tangential_share"),
    ({"straps": {"belt": 1.0}}, "belt"),
    ([1, 2], "mapping"),
    ({"pack": [1]}, "pack"),
])
def test_bad_parameters_are_refused_with_key(d, key):
    with pytest.raises(ConfigError) as e:
        PackModel.from_dict(d, source="my_pack.yaml")
    assert "my_pack.yaml" in str(e.value) and key in str(e.value)


def test_bad_yaml_file_names_file(tmp_path):
    p = tmp_path / "pack.yaml"
    p.write_text("pack:\n  mass: [10\n")
    with pytest.raises(ConfigError, match="pack.yaml"):
        PackModel.from_yaml(p)
    p.write_text("pack:\n  mass: -3\n")
    with pytest.raises(ConfigError, match=r"pack\.yaml.*pack\.mass"):
        PackModel.from_yaml(p)
    with pytest.raises(ConfigError, match="cannot read"):
        PackModel.from_yaml(tmp_path / "missing.yaml")


def test_direct_construction_is_validated():
    with pytest.raises(ConfigError, match="mass"):
        PackModel(mass=-2.0)
    with pytest.raises(ConfigError, match="c1"):
        PackModel(c1=-12.0)
    with pytest.raises(ConfigError, match="d_x"):
        PackModel(d_x=float("inf"))
    with pytest.raises(ConfigError):
        StrapGeometry(shoulder_y=0.1, hip_y=0.1)
    with pytest.raises(ConfigError, match="substeps"):
        PackIntegrator(PackModel(), substeps=0)
    with pytest.raises(ConfigError, match="start"):
        PackIntegrator(PackModel(), start="moving")


def test_too_long_substep_is_refused():
    stiff = PackModel.linear(1.0, K=1.0e6, zeta=0.1)   # w_n = 1000 rad/s
    with pytest.raises(ConfigError, match="substeps"):
        simulate_pack(rest_trunk(20, 60.0), stiff, substeps=2)


# --------------------------------------------------------------------------- statics
@pytest.mark.parametrize("theta", [math.pi / 2, math.radians(80.0)])
def test_linear_pack_hangs_at_minus_mg_over_K(theta):
    """Trunk at rest: (8) reduces to K u = -m_p g sin(th); F_xp = -m_p g cos(th) (eq. 6)."""
    m = PackModel.linear(10.0, K=1600.0, zeta=0.7)
    res = simulate_pack(rest_trunk(1200, 100.0, theta), m)     # 12 s, decays like e^-8.8t
    u_exact = -m.mass * G * math.sin(theta) / 1600.0
    assert res.u[-1] == pytest.approx(u_exact, rel=1e-9)
    assert abs(res.ud[-1]) < 1e-9
    assert static_equilibrium(m, theta) == pytest.approx(u_exact, rel=1e-14)
    assert res.F_xp[-1] == pytest.approx(-m.mass * G * math.cos(theta), abs=1e-9)
    # the resting pack's load on the trunk is its weight
    np.testing.assert_allclose(res.wrench.force[-1], [0.0, -m.mass * G], atol=1e-7)


def test_nonlinear_pack_static_equilibrium():
    """Nonlinear spring: a1 u + a2 sign(u) u^2 + a3 u^3 = -m_p g, root found independently."""
    from scipy.optimize import brentq
    m = nonlinear_model(b1=2 * 0.7 * math.sqrt(1200.0 * 10.0))
    f = lambda u: 1200.0 * u + 4000.0 * np.sign(u) * u * u + 2.0e5 * u ** 3 + m.mass * G
    u_exact = brentq(f, -1.0, 0.0, xtol=1e-15)
    assert static_equilibrium(m) == pytest.approx(u_exact, rel=1e-12)
    res = simulate_pack(rest_trunk(2000, 100.0), m)
    assert res.u[-1] == pytest.approx(u_exact, rel=1e-9)
    assert res.u_rel[-1] == pytest.approx(0.0, abs=1e-9)


def test_static_start_begins_at_equilibrium():
    m = nonlinear_model()
    res = simulate_pack(rest_trunk(50, 100.0), m, start="static")
    np.testing.assert_allclose(res.u, static_equilibrium(m), rtol=1e-12)
    np.testing.assert_allclose(res.ud, 0.0, atol=1e-12)


# --------------------------------------------------------------------------- dynamics
def test_sinusoidal_vertical_drive_matches_transfer_function():
    """Linear suspension, trunk upright and not rotating, trunk COM y_t = Y sin(W t).

    Eq. (8) with F_yp = -(K u + b u' + c1 u''), th = pi/2, w_t = alpha_t = 0:
        -K u - b u' - c1 u'' - m u'' = m (y_t'' + g).
    With u = -m g / K + xi:  (m + c1) xi'' + b xi' + K xi = -m y_t'' = m Y W^2 sin(W t),
    so in steady state xi = Im(Z e^{iWt}) = |Z| sin(W t + arg Z) with
        Z = m Y W^2 / (K - (m + c1) W^2 + i b W).
    """
    m = PackModel.linear(10.0, K=1600.0, zeta=0.2, c1=2.0)
    rate, L = 200.0, 111                   # exactly one period in L frames (f = 1.80 Hz)
    W = 2 * math.pi * rate / L
    Y = 0.02
    t = np.arange(L + 1) / rate
    z = np.zeros_like(t)
    trunk = TrunkMotion(t=t, ax=z, ay=-Y * W * W * np.sin(W * t), theta=z + math.pi / 2,
                        omega=z, alpha=z)
    res = simulate_pack(trunk, m, substeps=4, cycle=(0, L), tol=1e-10)
    assert res.converged and res.cycles > 2
    Z = m.mass * Y * W ** 2 / (m.a1 - (m.mass + m.c1) * W ** 2 + 1j * m.b1 * W)
    tt = res.t
    A = np.column_stack([np.ones_like(tt), np.sin(W * tt), np.cos(W * tt)])
    (mean, P, Qc), *_ = np.linalg.lstsq(A, res.u, rcond=None)
    assert mean == pytest.approx(-m.mass * G / m.a1, rel=1e-6)
    assert math.hypot(P, Qc) == pytest.approx(abs(Z), rel=1e-4)
    assert math.atan2(Qc, P) == pytest.approx(np.angle(Z), abs=1e-4)
    # nothing left at other frequencies
    assert np.max(np.abs(A @ [mean, P, Qc] - res.u)) < 1e-5 * abs(Z)


@pytest.mark.parametrize("model", [
    PackModel(),                                                  # linear fast path
    nonlinear_model(a2=0.0, b2=0.0, c2=0.0, c3=0.005),            # general path
], ids=["linear", "nonlinear"])
def test_wrench_equals_weight_minus_inertia_of_pack(model):
    """The pack's load on the body is m_p (g - a_p) at its COM and -I_p alpha_t (eq. 9 vs 5), with
    a_p from differentiating the pack COM's global position twice (4th-order differences).
    Smooth suspension terms only: a2, b2, c2 put kinks into the 4th derivative of u at sign
    changes, which the difference stencil would see as O(h^2) errors."""
    m = model
    rate = 1000.0
    t = np.arange(3000) / rate
    trunk = analytic_trunk(t, scale=2.0)
    res = simulate_pack(trunk, m, substeps=2)
    p = res.com
    h = 1.0 / rate
    a_num = (-p[4:] + 16 * p[3:-1] - 30 * p[2:-2] + 16 * p[1:-3] - p[:-4]) / (12 * h * h)
    sl = slice(2, -2)
    np.testing.assert_allclose(res.acc[sl], a_num, atol=2e-5)             # eq. (4) itself
    gvec = np.array([0.0, -G])
    np.testing.assert_allclose(res.wrench.force[sl], m.mass * (gvec - a_num), atol=2e-4)
    r = res.com_rel
    f = res.wrench.force
    m_at_pack = res.wrench.moment - (r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0])
    np.testing.assert_allclose(m_at_pack, -m.inertia * trunk.alpha, atol=1e-12)
    # the pack really moves: the check is not on a trivially static pack
    assert np.ptp(res.u[500:]) > 0.01


def test_mean_vertical_pack_force_is_pack_weight_over_steady_cycle():
    """Periodic trunk motion (zero mean acceleration): over the steady pack cycle the pack's load
    on the trunk averages to its weight (vertical) and to zero (horizontal)."""
    m = PackModel()
    rate = 120.0
    L = int(round(T_CYCLE * rate))               # 132 frames
    t = 0.5 + np.arange(3 * L + 1) / rate
    trunk = analytic_trunk(t)
    res = simulate_pack(trunk, m, cycle=(L, 2 * L), tol=1e-8)
    assert res.converged and len(res) == L
    weight = m.mass * G
    fy = res.wrench.force[:, 1]
    assert np.mean(fy) == pytest.approx(-weight, rel=0.01)
    assert abs(np.mean(res.wrench.force[:, 0])) < 0.01 * weight
    assert np.ptp(fy) > 0.2 * weight                    # it does fluctuate (Fig. 5)
    # the pack is behind the trunk: its moment on the trunk is counter-clockwise (Fig. 5)
    assert np.all(res.wrench.moment > 0)


def test_rk4_error_falls_at_fourth_order():
    """Fixed interpolant (frames fixed), sub-step halved: error vs a 512-sub-step reference falls
    ~16x per halving.  Smooth nonlinear terms only (a3, b3, c3): the kinks of the sign(s) s^2
    terms at sign changes (a2, b2, c2) cost RK4 some of its order."""
    m = PackModel(mass=10.0, a1=8000.0, a2=0.0, a3=2.0e5, b1=30.0, b2=0.0, b3=500.0,
                  c1=1.0, c2=0.0, c3=0.005)
    t = np.arange(101) / 50.0
    trunk = analytic_trunk(t, scale=3.0)
    ref = simulate_pack(trunk, m, substeps=512, start="static").u
    runs = [simulate_pack(trunk, m, substeps=n, start="static").u for n in (2, 4, 8, 16)]
    errs = [np.max(np.abs(u - ref)) for u in runs]
    assert errs[-1] > 1e-12                              # above rounding
    ratios = [errs[i] / errs[i + 1] for i in range(3)]
    for r in ratios:
        assert 16 / 1.6 < r < 16 * 1.6, (errs, ratios)


def test_batch_equals_streaming_to_rounding():
    m = nonlinear_model()
    rng = np.random.default_rng(3)
    t = np.arange(400) / 120.0 + rng.uniform(-1e-3, 1e-3, 400)     # jittered time stamps
    trunk = analytic_trunk(t, scale=2.0)
    res = simulate_pack(trunk, m, substeps=3)
    integ = PackIntegrator(m, substeps=3)
    samples = [integ.step(trunk.t[k], trunk.ax[k], trunk.ay[k], trunk.theta[k], trunk.omega[k],
                          trunk.alpha[k], trunk.x[k], trunk.y[k]) for k in range(len(t))]
    for name in ("u", "ud", "udd", "F_xp", "F_yp", "M_zp"):
        np.testing.assert_allclose([getattr(s, name) for s in samples], getattr(res, name),
                                   rtol=1e-12, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(np.array([s.wrench.force[0] for s in samples]), res.wrench.force,
                               rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose([s.wrench.moment[0] for s in samples], res.wrench.moment,
                               rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(np.array([s.com for s in samples]), res.com, rtol=1e-13)
    assert all(s.wrench.segment == "trunk" for s in samples[:3])


def test_integration_is_causal():
    """Frames after k never change the result at frame k (what makes streaming possible)."""
    m = nonlinear_model()
    trunk = analytic_trunk(np.arange(300) / 120.0, scale=2.0)
    full = simulate_pack(trunk, m)
    k = 150
    part = simulate_pack(TrunkMotion(t=trunk.t[:k + 1], ax=trunk.ax[:k + 1], ay=trunk.ay[:k + 1],
                                     theta=trunk.theta[:k + 1], omega=trunk.omega[:k + 1],
                                     alpha=trunk.alpha[:k + 1]), m)
    np.testing.assert_allclose(part.u, full.u[:k + 1], rtol=1e-14, atol=1e-16)
    np.testing.assert_allclose(part.F_yp, full.F_yp[:k + 1], rtol=1e-13, atol=1e-12)


def test_cycle_mode_matches_long_repeated_trial():
    """Steady cycle from cycle mode == the last cycle of a long trial of repeated cycles run from
    rest (seamless periodic wrap), and the convergence report is consistent."""
    m = PackModel.linear(10.0, k=1.0, zeta=0.15)
    rate = 120.0
    L = int(round(T_CYCLE * rate))
    reps = 40
    t = np.arange(reps * L + 1) / rate
    trunk = analytic_trunk(t)
    long = simulate_pack(trunk, m)
    cyc = simulate_pack(trunk, m, cycle=(0, L), tol=1e-9, max_cycles=500)
    assert cyc.converged and 2 < cyc.cycles < 500 and cyc.change < 1e-9
    assert cyc.tol == 1e-9 and "metres" in cyc.criterion
    last = slice((reps - 1) * L, reps * L)
    np.testing.assert_allclose(cyc.u, long.u[last], atol=1e-8)
    np.testing.assert_allclose(cyc.wrench.force, long.wrench.force[last], atol=1e-5)
    np.testing.assert_array_equal(cyc.frame, np.arange(L))
    assert max(abs(v) for v in cyc.wrap_mismatch.values()) < 1e-9     # exactly periodic motion
    # a looser tolerance needs fewer repeats
    loose = simulate_pack(trunk, m, cycle=(0, L), tol=1e-4)
    assert loose.converged and loose.cycles < cyc.cycles


def test_undamped_cycle_reports_non_convergence():
    m = PackModel.linear(10.0, k=1.0, zeta=0.0)
    t = np.arange(3 * 132 + 1) / 120.0
    with pytest.warns(RuntimeWarning, match="not steady"):
        res = simulate_pack(analytic_trunk(t), m, cycle=(0, 132), tol=1e-9, max_cycles=7)
    assert not res.converged and res.cycles == 7 and res.change >= 1e-9


# --------------------------------------------------------------------------- bad input
def test_nan_trunk_input_batch_is_refused_naming_frame():
    trunk = analytic_trunk(np.arange(50) / 60.0)
    ay = trunk.ay.copy()
    ay[17] = np.nan
    with pytest.raises(DataError, match=r"ay.*\[17\]"):
        TrunkMotion(t=trunk.t, ax=trunk.ax, ay=ay, theta=trunk.theta, omega=trunk.omega,
                    alpha=trunk.alpha)
    with pytest.raises(DataError, match="increase"):
        TrunkMotion(t=trunk.t[::-1], ax=trunk.ax, ay=trunk.ay, theta=trunk.theta,
                    omega=trunk.omega, alpha=trunk.alpha)
    with pytest.raises(DataError, match="frames"):
        TrunkMotion(t=trunk.t, ax=trunk.ax[:-1], ay=trunk.ay, theta=trunk.theta,
                    omega=trunk.omega, alpha=trunk.alpha)


def test_streaming_refuses_nan_frame_without_corrupting_state():
    m = nonlinear_model()
    trunk = analytic_trunk(np.arange(120) / 120.0, scale=2.0)
    keep = [k for k in range(120) if k != 40]

    def frame(k):
        return (trunk.t[k], trunk.ax[k], trunk.ay[k], trunk.theta[k], trunk.omega[k],
                trunk.alpha[k])

    a = PackIntegrator(m)
    got = []
    for k in range(120):
        if k == 40:
            f = list(frame(k))
            f[3] = float("nan")
            with pytest.raises(DataError, match="non-finite"):
                a.step(*f)
            with pytest.raises(DataError, match="not after"):
                a.step(trunk.t[k - 5], *frame(k)[1:])
            continue
        got.append(a.step(*frame(k)).u)
    assert a.rejected == 2 and a.frames == 119
    b = PackIntegrator(m)
    ref = [b.step(*frame(k)).u for k in keep]
    np.testing.assert_array_equal(got, ref)
    assert np.all(np.isfinite(got))


def test_from_states_picks_trunk_and_refuses_invalid_frames():
    n, s = 60, len(SEGMENTS)
    t = np.arange(n) / 60.0
    trunk = analytic_trunk(t)
    i = SEGMENTS.index("trunk")
    z2 = np.zeros((n, s, 2))
    z1 = np.zeros((n, s))
    com, acc = z2.copy(), z2.copy()
    com[:, i] = np.column_stack([trunk.x, trunk.y])
    acc[:, i] = np.column_stack([trunk.ax, trunk.ay])
    ang, om, al = z1.copy(), z1.copy(), z1.copy()
    ang[:, i], om[:, i], al[:, i] = trunk.theta, trunk.omega, trunk.alpha
    st = SegmentStates(t=t, names=SEGMENTS, proximal=z2, distal=z2, com=com, com_vel=z2,
                       com_acc=acc, angle=ang, omega=om, alpha=al)
    tm = TrunkMotion.from_states(st)
    for name in ("ax", "ay", "theta", "omega", "alpha", "x", "y"):
        np.testing.assert_array_equal(getattr(tm, name), getattr(trunk, name))
    st.valid = np.ones(n, bool)
    st.valid[[5, 9]] = False
    with pytest.raises(DataError, match=r"\[5, 9\]"):
        TrunkMotion.from_states(st)


def _real_trunk():
    data = Path(__file__).resolve().parents[2] / "shared" / "data" / "gait2354"
    if not (data / "subject01_walk1.trc").exists():
        pytest.skip(f"../shared/data not found: {data}")
    from loadcarriage_ros.core.body import BodyModel
    from loadcarriage_ros.core.kinematics import segment_states
    from conftest import gait2354_frames
    frames = gait2354_frames()
    states = segment_states(frames, BodyModel.default(72.6).com_fractions(frames.names))
    return TrunkMotion.from_states(states)


def test_real_trial_steady_cycle():
    """gait2354 trunk motion, right heel strikes 0.617 -> 1.852 s (data README): the steady pack
    cycle's mean vertical load is the pack weight (1 %: the real cycle is only nearly periodic),
    the moment on the trunk is counter-clockwise all cycle and a softer pack lowers the peak
    vertical force (paper's Figs. 5, 10); batch == streaming exactly on real data."""
    trunk = _real_trunk()
    i0, i1 = (int(np.argmin(np.abs(trunk.t - s))) for s in (0.617, 1.852))
    peaks = []
    for k in (1.0, 0.4):
        m = PackModel.linear(10.0, k=k, zeta=0.3)
        res = simulate_pack(trunk, m, cycle=(i0, i1))
        assert res.converged
        fy = res.wrench.force[:, 1]
        assert np.mean(fy) == pytest.approx(-m.mass * G, rel=0.01)
        assert np.all(res.wrench.moment > 0)
        peaks.append(-fy.min())
    assert peaks[1] < peaks[0]
    m = PackModel()
    b = simulate_pack(trunk, m)
    it = PackIntegrator(m)
    s = [it.step(trunk.t[j], trunk.ax[j], trunk.ay[j], trunk.theta[j], trunk.omega[j],
                 trunk.alpha[j]).u for j in range(len(trunk))]
    np.testing.assert_allclose(s, b.u, rtol=1e-13, atol=1e-15)


def test_whole_scheme_converges_with_frame_rate():
    """Interpolation + RK4 against a 5120 Hz reference of the same analytic trunk motion.
    Cycle mode (periodic stencil, no start-up): the error falls ~16x per halving of the frame
    interval, i.e. the causal cubic is 4th order.  From rest, the two start-up intervals (line,
    quadratic: the only causal choices) leave a one-off O(dt^3) error: ~8x per halving."""
    m = PackModel.linear(10.0, K=4000.0, zeta=0.3)

    def run(rate, cyc):
        L = int(round(T_CYCLE * rate))
        t = np.arange(L + 1) / rate
        return simulate_pack(analytic_trunk(t, scale=2.0), m, substeps=2,
                             cycle=(0, L) if cyc else None, tol=1e-13, max_cycles=1000).u

    for cyc, lo, hi in ((True, 13.0, 19.0), (False, 6.5, 10.0)):
        ref = run(5120, cyc)
        errs = [np.max(np.abs(run(rate, cyc) - ref[::5120 // rate])) for rate in (40, 80, 160, 320)]
        for a, b in zip(errs, errs[1:]):
            assert lo < a / b < hi, (cyc, errs)


def test_static_start_streaming_equals_batch():
    m = nonlinear_model()
    trunk = analytic_trunk(np.arange(100) / 120.0)
    res = simulate_pack(trunk, m, start="static")
    it = PackIntegrator(m, start="static")
    u = [it.step(trunk.t[k], trunk.ax[k], trunk.ay[k], trunk.theta[k], trunk.omega[k],
                 trunk.alpha[k]).u for k in range(100)]
    np.testing.assert_allclose(u, res.u, rtol=1e-13, atol=1e-15)
    assert u[0] == pytest.approx(static_equilibrium(m, trunk.theta[0]), rel=1e-14)


@pytest.mark.parametrize("kw", [
    dict(),                                              # convex Newton path (c2, c3 >= 0)
    dict(c2=-3.0, c3=2.0),                               # non-convex G: safeguarded Newton
    dict(a1=0.0, a2=0.0, a3=4.0e5, b1=50.0),             # purely cubic spring
    dict(a1=1000.0, a2=-3000.0, a3=1.0e5),               # softening then stiffening spring
], ids=["convex", "nonconvex-c", "cubic-spring", "a2-negative"])
def test_outputs_satisfy_eq8_and_static_root(kw):
    """Every output frame satisfies eq. (8) with F_yp from eq. (7), written out here:
    F_yp + m_p (w^2 u - u'') = m_p (ax cos th + ay sin th + alpha d_x - w^2 d_y + g sin th)
    (d_y of eq. 8 = the unloaded spring's offset, m.d_y_unloaded);
    and the static equilibrium solves S(u) = -m_p g (checked against brentq)."""
    from scipy.optimize import brentq
    m = nonlinear_model(**kw)
    tr = analytic_trunk(np.arange(600) / 120.0, scale=3.0)
    res = simulate_pack(tr, m, substeps=4)
    P = lambda s, p1, p2, p3: p1 * s + p2 * np.sign(s) * s * s + p3 * s ** 3
    u, v, a = res.u, res.ud, res.udd
    F = -(P(u, m.a1, m.a2, m.a3) + P(v, m.b1, m.b2, m.b3) + P(a, m.c1, m.c2, m.c3))
    np.testing.assert_allclose(res.F_yp, F, rtol=1e-12, atol=1e-9)
    th, w = tr.theta, tr.omega
    rhs = m.mass * (tr.ax * np.cos(th) + tr.ay * np.sin(th) + tr.alpha * m.d_x - w * w * m.d_y_unloaded
                    + G * np.sin(th))
    np.testing.assert_allclose(F + m.mass * (w * w * u - a), rhs, atol=1e-9 * m.mass * G)
    assert np.ptp(a) > 1.0                                        # a real dynamic test
    u0 = brentq(lambda s: P(s, m.a1, m.a2, m.a3) + m.mass * G, -2.0, 0.0, xtol=1e-15)
    assert static_equilibrium(m) == pytest.approx(u0, rel=1e-12)


def test_swap_model_continues_as_a_fresh_stage_from_the_state():
    """PackIntegrator.swap_model (the pack node's run-time change) = continuing from the stage's
    state with the new model's params (PackIntegrator.from_state), and differs from keeping A."""
    from loadcarriage_ros.core.pack import PackIntegrator, PackModel, PackParams
    a = PackModel.from_k_zeta(0.1, 0.3, 10.0)
    b = a.with_mass(14.0)
    t = np.arange(300) / 120.0
    ay = 2.0 * np.sin(2 * np.pi * 0.9 * t) + 0.6 * np.sin(2 * np.pi * 1.8 * t + 0.4)
    ax = 0.8 * np.cos(2 * np.pi * 0.9 * t)
    th = np.pi / 2 + 0.05 * np.sin(2 * np.pi * 0.9 * t)
    om = np.gradient(th, t)
    al = np.gradient(om, t)

    def run(swap):
        it = PackIntegrator(a)
        out = []
        for i in range(len(t)):
            if i == 150:
                if swap == "method":
                    it.swap_model(b)
                elif swap == "state":
                    it = PackIntegrator.from_state(PackParams(b, it.substeps, it.start), it.state)
            out.append(it.step(t[i], ax[i], ay[i], th[i], om[i], al[i]).u)
        return np.array(out), it
    u_m, it_m = run("method")
    u_s, _ = run("state")
    u_a, _ = run(None)
    assert np.array_equal(u_m, u_s)
    assert it_m.params.model == b
    assert np.max(np.abs(u_m[160:] - u_a[160:])) > 1e-4
    with pytest.raises(ConfigError, match="PackModel"):
        it_m.swap_model("heavy")
