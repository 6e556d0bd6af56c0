"""Identify a backpack's suspension (a1..a3, b1..b3, c1..c3 of eq. 7) from load-carriage rig tests
(read by io/rig_csv.py).

Rig model (docs/identify.md; Ren, Jones & Howard 2005 Fig. 4): a ram drives a mannequin wearing
the pack vertically; the mannequin stays upright (trunk angle 90 deg, no rotation), so eq. (8) of
MODEL.md reduces to

    m_p a_p = F_yp(u, u', u'') - m_p g,    F_yp = -[S(u) + D(u') + C(u'')]       (eqs 7, 8)

with a_p = a_m + u'' the pack's absolute vertical acceleration (pack accelerometer), a_m the
mannequin's (mannequin accelerometer) and u the slide of the pack relative to the mannequin,
measured from the suspension's unloaded (zero-force) position.  Channels and their use:

* ``acc_pack`` -> the suspension force on the pack, F_yp = m_p (a_p + g)  (Newton, the fit target);
* ``acc_pack - acc_mannequin`` = u''  -> u and u' by frequency-domain integration (harmonic k of the
  test frequency: U_k = -A_k / (k w)^2, U'_k = j k w U_k; the mean and any drift are outside the
  harmonics, so nothing drifts);
* ``disp_rel`` (optional) -> u and u' directly (its harmonics), u'' still from the accelerometers;
* ``force_load_cell`` = (m_man + m_p) g + m_man a_m + m_p a_p  -> a cross-check: least squares of
  its harmonics on those of a_m and a_p gives the mannequin mass and an independent pack mass, to
  compare with the ``pack_mass`` given.

The zero of u is not observable from accelerations (and a displacement transducer's zero is
arbitrary), so every test carries its own offset u0: u = u0 + u~(t), u~ the zero-mean part.
Gravity pins it: the mean of F_yp is m_p g.

Harmonic analysis (the paper's source, Gretton 2003): per test the steady part (after ``skip``
seconds, a whole number of periods of the test frequency, estimated from the mannequin motion) of
every channel is fitted by a Fourier series of ``harmonics`` harmonics (least squares).  The
model's terms P(s) (s in u, u', u''; P = s, sign(s) s^2, s^3) are evaluated on one period of the
reconstructed motion and projected on the same harmonics, so the fit is made on the harmonic
coefficients, k = 0 (mean) .. H (real and imaginary parts), of all tests together:

    F_k = -sum_j theta_j Phi_jk(u0_test)

(least squares, Levenberg-Marquardt on the u0's when the elastic terms are nonlinear; linear
otherwise).  Coefficient covariance s^2 (J^T J)^-1 with s^2 = RSS / (rows - parameters) from the
harmonic residuals (white noise gives independent harmonic coefficients of equal variance; the
mean row is weighted by sqrt 2 to match).

Refusals before fitting (``FitRefused``, a DataError): elastic and inertial terms of the same order
need tests at >= 2 frequencies (at one frequency u'' = -w^2 u on the fundamental); n terms in one
quantity (u, u' or u'') need >= n distinct amplitude levels of it (a polynomial of n terms through
the origin needs n points); the design of the terms (the noise-weighted
Jacobian columns of the coefficients at the fitted offsets, each scaled to unit norm) must have a
condition number <= ``COND_MAX`` = 1e3: beyond it a noise-to-signal ratio of 0.1 % in the
harmonics (a typical rig) can move some combination of the coefficients by 100 %, i.e. the terms
trade off against each other within the noise.  (Measured: linear designs ~1, a1,a3,b1,b2 ~12, a
full cubic on 5-8 tests spread over 1-4 Hz and 5-25 mm ~ 270-300; three tests within 3 % in
frequency and 20 % in amplitude asked for a full cubic ~ 2600-3400.)  A fit whose coefficients make an invalid PackModel (e.g. a term consistent with
zero coming out negative) is refused with the estimates and the PackModel's reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ...core.constants import damping_ratio
from ...core.errors import ConfigError, DataError
from ...core.pack import G, PackModel, TrunkMotion, simulate_pack, static_slide
from ...io.rig_csv import RigTest


TERMS = ("a1", "a2", "a3", "b1", "b2", "b3", "c1", "c2", "c3")
TERM_SETS = {"linear": ("a1", "b1", "c1"), "cubic": TERMS,
             "stiffness-damping": ("a1", "b1")}
_QUANTITY = {"a": "u", "b": "u'", "c": "u''"}

COND_MAX = 1e3            #: largest accepted condition number of the normalised term design
MIN_PERIODS = 3           #: a test's analysed window must hold at least this many periods
FREQ_TOL = 0.02           #: tests within 2 % in frequency count as one frequency
AMP_TOL = 0.10            #: amplitude levels closer than 10 % count as one level
SINE_FRACTION = 0.95      #: harmonics of f must hold >= 95 % of the mannequin acceleration power
ACC_MEAN_MAX = 0.5        #: m/s^2: larger mean acceleration over whole periods = gravity/offset
GRID = 256                #: points per period for evaluating the nonlinear terms


class FitRefused(DataError):
    """The data cannot determine the terms asked for (too few frequencies/amplitudes, singular)."""


class NotSineTest(DataError):
    """A test is not a steady single-frequency sine (a sweep, a step): no harmonic analysis."""


def parse_terms(spec: str | Sequence[str]) -> tuple[str, ...]:
    """``linear`` (a1, b1, c1), ``stiffness-damping`` (a1, b1), ``cubic`` (all nine) or a comma
    list such as ``a1,a3,b1,b2``; returned in ``TERMS`` order.  Needs an elastic term."""
    if isinstance(spec, str):
        s = spec.strip()
        items = TERM_SETS[s] if s in TERM_SETS else tuple(x.strip() for x in s.split(",") if x.strip())
    else:
        items = tuple(spec)
    bad = [x for x in items if x not in TERMS]
    if bad or not items:
        raise ConfigError(f"--terms {spec!r}: unknown term(s) {bad}; expected "
                          f"{' / '.join(TERM_SETS)} or a comma list of {list(TERMS)}")
    if len(set(items)) != len(items):
        raise ConfigError(f"--terms {spec!r}: a term is repeated")
    if not any(x[0] == "a" for x in items):
        raise ConfigError(f"--terms {spec!r}: needs at least one elastic term (a1, a2 or a3): "
                          "without a spring the pack has no static equilibrium")
    return tuple(x for x in TERMS if x in items)


# --------------------------------------------------------------------------- harmonic analysis
@dataclass
class HarmonicTest:
    """One sine test after harmonic analysis (k = 0..H; complex amplitudes, x = Re sum X_k e^{jkwt},
    X_0 the mean).  U, V, A: u~ (zero-mean slide), u', u''; F: force on the pack m_p (a_p + g);
    M, P, L: mannequin and pack acceleration, load cell.  window (t0, t1), periods, n samples."""

    name: str
    source: str
    f: float
    window: tuple[float, float]
    periods: int
    n: int
    U: np.ndarray
    V: np.ndarray
    A: np.ndarray
    F: np.ndarray
    M: np.ndarray
    P: np.ndarray
    L: np.ndarray
    disp_used: bool
    stationarity: float          # relative change of |A_1| between the window's halves
    sine_fraction: float
    noise: dict = field(default_factory=dict)   # per channel std about the Fourier series
    disp_weight: np.ndarray | None = None       # weight of disp_rel in U_k, k = 1..H

    @property
    def omega(self) -> float:
        return 2 * math.pi * self.f

    def grid(self, m: int = GRID):
        """u~, u', u'' on ``m`` uniform points of one period (t = 0 .. T)."""
        tau = np.arange(m) / m
        return tuple(_synth(X, tau) for X in (self.U, self.V, self.A))

    def at(self, X: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Evaluate a harmonic series at absolute times t."""
        return _synth(X, (np.asarray(t) - self.window[0]) * self.f)


def _synth(X: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """x(tau) = Re X_0 + sum_k Re(X_k e^{j 2 pi k tau}), tau in periods."""
    k = np.arange(len(X))
    return np.real(np.exp(2j * math.pi * np.outer(tau, k)) @ X)


def _project(x: np.ndarray, H: int) -> np.ndarray:
    """Harmonics 0..H of one period sampled on a uniform grid (FFT; X_k = 2/m sum x e^{-jk..})."""
    c = np.fft.rfft(x) / x.size
    c[1:] *= 2.0
    return c[:H + 1]


def _fourier_fit(t: np.ndarray, x: np.ndarray, f: float, H: int, t0: float) -> np.ndarray:
    """Least-squares Fourier series of H harmonics of f on samples (any spacing); complex X_k."""
    w = 2 * math.pi * f * (t - t0)
    cols = [np.ones_like(t)]
    for k in range(1, H + 1):
        cols += [np.cos(k * w), np.sin(k * w)]
    B = np.stack(cols, axis=1)
    coef, *_ = np.linalg.lstsq(B, x, rcond=None)
    X = np.zeros(H + 1, complex)
    X[0] = coef[0]
    X[1:] = coef[1::2] - 1j * coef[2::2]
    return X


def _residual_std(t: np.ndarray, x: np.ndarray, X: np.ndarray, f: float, t0: float) -> float:
    """Std of a channel about its Fourier series (the channel's noise level)."""
    r = x - _synth(X, (t - t0) * f)
    return float(np.sqrt(np.sum(r * r) / max(x.size - 2 * len(X) + 1, 1)))


def _estimate_frequency(t: np.ndarray, x: np.ndarray) -> float:
    """Dominant frequency of x (zero-padded FFT peak, refined by minimising the residual of a
    least-squares sinusoid plus constant)."""
    from scipy.optimize import minimize_scalar
    dt = float(np.median(np.diff(t)))
    xc = x - x.mean()
    nfft = 1 << int(math.ceil(math.log2(8 * xc.size)))
    spec = np.abs(np.fft.rfft(xc * np.hanning(xc.size), nfft))
    freqs = np.fft.rfftfreq(nfft, dt)
    spec[0] = 0.0
    f0 = float(freqs[int(np.argmax(spec))])
    df = 1.0 / (t[-1] - t[0])

    def rss(f):
        w = 2 * math.pi * f * (t - t[0])
        B = np.stack([np.cos(w), np.sin(w), np.ones_like(w)], axis=1)
        c, *_ = np.linalg.lstsq(B, x, rcond=None)
        r = x - B @ c
        return float(r @ r)
    r = minimize_scalar(rss, bounds=(max(f0 - df, 0.5 * f0), f0 + df), method="bounded",
                        options={"xatol": 1e-7 * max(f0, 1e-3)})
    return float(r.x)


def analyse_test(test: RigTest, pack_mass: float, skip: float = 3.0, harmonics: int = 7,
                 use_disp: bool = True) -> HarmonicTest:
    """Harmonic analysis of one steady sine test (module docstring): frequency, window of whole
    periods after ``skip`` s, Fourier series of every channel, u~ and u' from u'' (or from the
    displacement channel), force on the pack F = m_p (a_p + g) (eq. 8 upright).  Raises DataError
    (naming file and test) if the window is shorter than MIN_PERIODS periods or the test is not a
    single-frequency sine (e.g. a sweep or a step)."""
    where = f"{test.source}: test {test.name}"
    t = test.t
    sel = t >= t[0] + skip
    if sel.sum() < 16:
        raise DataError(f"{where}: too short: {t[-1] - t[0]:.3g} s of data, nothing left after "
                        f"skipping the first {skip:g} s (transient)")
    ts = t[sel]
    am = test.acc_mannequin[sel]
    f = _estimate_frequency(ts, am)
    span = ts[-1] - ts[0]
    periods = int(math.floor(span * f + 1e-9))
    if periods < MIN_PERIODS:
        raise DataError(f"{where}: too short for its frequency: {span:.3g} s after the first "
                        f"{skip:g} s holds {span * f:.2f} periods of {f:.3g} Hz; at least "
                        f"{MIN_PERIODS} are needed")
    dt = float(np.median(np.diff(ts)))
    H = max(1, min(int(harmonics), int(0.4 / (dt * f))))
    t0 = float(ts[0])
    t1 = t0 + periods / f
    w = (ts >= t0) & (ts <= t1 + 0.5 * dt)
    tw = ts[w]
    ch = {c: v[sel][w] for c, v in test.channels().items()}
    X = {c: _fourier_fit(tw, v, f, H, t0) for c, v in ch.items()}
    for c in ("acc_mannequin", "acc_pack"):
        mean = float(X[c][0].real)
        if abs(mean) > ACC_MEAN_MAX:
            hint = (" (it looks like gravity is included: subtract g = 9.81)"
                    if abs(abs(mean) - G) < 1.0 else " (accelerometer offset or wrong units?)")
            raise DataError(f"{where}: {c} averages {mean:.3g} m/s^2 over {periods} whole periods; "
                            f"a bounded motion averages 0 and the rig format wants the kinematic "
                            f"acceleration with gravity removed{hint}")
    Mx = X["acc_mannequin"]
    pw = np.var(ch["acc_mannequin"])
    fit_pw = 0.5 * float(np.sum(np.abs(Mx[1:]) ** 2))
    frac = fit_pw / pw if pw > 0 else 0.0
    if frac < SINE_FRACTION:
        raise NotSineTest(f"{where}: not a steady sine test: the harmonics of {f:.3g} Hz carry only "
                        f"{100 * frac:.0f} % of the mannequin acceleration (need "
                        f"{100 * SINE_FRACTION:.0f} %); a sweep or step cannot be analysed "
                        "harmonically (use it as a hold-out check)")
    wv = 2 * math.pi * f
    k = np.arange(H + 1)
    jkw = 1j * k * wv
    A = X["acc_pack"] - Mx
    A[0] = 0.0
    U = np.zeros(H + 1, complex)
    U[1:] = A[1:] / jkw[1:] ** 2
    disp_used = use_disp and "disp_rel" in X
    noise = {c: _residual_std(tw, v, X[c], f, t0) for c, v in ch.items()}
    noise["acc_rel"] = _residual_std(tw, ch["acc_pack"] - ch["acc_mannequin"],
                                     X["acc_pack"] - Mx, f, t0)
    wd = np.zeros(H)
    if disp_used:
        # inverse-variance blend, per harmonic, of u from the displacement channel and from u''
        var_a = noise["acc_rel"] ** 2 / np.abs(jkw[1:]) ** 4
        var_d = noise["disp_rel"] ** 2
        wd = var_a / (var_a + var_d) if var_d > 0 else np.ones(H)
        U[1:] = wd * X["disp_rel"][1:] + (1.0 - wd) * U[1:]
    V = jkw * U
    F = pack_mass * X["acc_pack"]
    # over whole periods of a steady motion the pack's true mean acceleration is 0: the mean force
    # is m_p g exactly, and the accelerometer's mean (its offset) is not used
    F[0] = pack_mass * G
    # stationarity: fundamental of u'' in each half of the window; the change counts only when
    # it exceeds 4 standard errors of the difference (noise level of u'' over half the window)
    half = periods // 2
    stat = 0.0
    if half >= 1:
        amps, ns = [], []
        for a0, a1 in ((t0, t0 + half / f), (t1 - half / f, t1)):
            m = (tw >= a0 - 0.5 * dt) & (tw <= a1 + 0.5 * dt)
            ar = ch["acc_pack"][m] - ch["acc_mannequin"][m]
            amps.append(abs(_fourier_fit(tw[m], ar, f, 1, t0)[1]))
            ns.append(int(m.sum()))
        se = noise["acc_rel"] * math.sqrt(2.0 / ns[0] + 2.0 / ns[1])
        change = abs(amps[1] - amps[0])
        stat = change / max(amps[0], amps[1], 1e-300) if change > 4.0 * se else 0.0
    return HarmonicTest(name=test.name, source=test.source, f=f, window=(t0, t1),
                        periods=periods, n=int(tw.size), U=U, V=V, A=A, F=F, M=Mx,
                        P=X["acc_pack"], L=X["force_load_cell"], disp_used=disp_used,
                        stationarity=stat, sine_fraction=frac, noise=noise, disp_weight=wd)


# --------------------------------------------------------------------------- fitting
def _basis(term: str, u: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """The term's function P_p(s) on the grid: s, sign(s) s^2 or s^3 (eq. 7)."""
    s = {"a": u, "b": v, "c": a}[term[0]]
    p = int(term[1])
    return s if p == 1 else (s * np.abs(s) if p == 2 else s ** 3)


def _dbasis_du(term: str, u: np.ndarray) -> np.ndarray:
    p = int(term[1])
    return np.ones_like(u) if p == 1 else (2 * np.abs(u) if p == 2 else 3 * u * u)


def _row_sd(h: HarmonicTest, terms, th, u0, grid, m_p: float) -> np.ndarray:
    """Noise std of each harmonic row (``_rows`` order) of the residual F + Phi theta, from the
    channels' noise levels (Fourier-fit residuals) propagated through the reconstruction of
    u, u', u'' and the model linearised by its mean slopes k_u, k_v, k_a over the period:
    r_k = m_p dP_k + (k_u + j k w k_v) dU_k + k_a dA_k, dA = dP - dM,
    dU_k = w_d dD_k + (1 - w_d) dA_k / (j k w)^2; each Fourier coefficient has variance 2 s^2 / n."""
    ut, v, a = grid
    q = {"a": u0 + ut, "b": v, "c": a}
    k_ = {"a": 0.0, "b": 0.0, "c": 0.0}
    for tm, c in zip(terms, th):
        k_[tm[0]] += c * float(np.mean(_dbasis_du(tm, q[tm[0]])))
    H = len(h.U) - 1
    jkw = 1j * np.arange(1, H + 1) * h.omega
    wd = h.disp_weight if h.disp_weight is not None else np.zeros(H)
    g = k_["a"] + jkw * k_["b"]
    gA = g * (1.0 - wd) / jkw ** 2 + k_["c"]
    sP, sM = h.noise.get("acc_pack", 0.0), h.noise.get("acc_mannequin", 0.0)
    sD = h.noise.get("disp_rel", 0.0)
    var = (2.0 / h.n) * (np.abs(m_p + gA) ** 2 * sP ** 2 + np.abs(gA) ** 2 * sM ** 2
                         + np.abs(g * wd) ** 2 * sD ** 2)
    var0 = (2.0 / h.n) * (m_p * sP) ** 2
    sd = np.sqrt(np.concatenate([[var0], var, var]))
    floor = 1e-9 * max(float(np.max(np.abs(h.F[1:]))), 1e-300)
    return np.maximum(sd, floor)


def _rows(X: np.ndarray) -> np.ndarray:
    """Real rows of harmonics 0..H: sqrt(2) Re X_0, then Re, Im of X_1..X_H."""
    return np.concatenate([[math.sqrt(2.0) * X[0].real], X[1:].real, X[1:].imag])


@dataclass
class TestQuality:
    """Fit quality of one test: R^2 and RMS (N) of the measured force on the pack against the
    model over the analysed window (time domain, noise included), harmonic R^2 (on harmonics
    1..H), RMS as % of the dynamic force RMS; frequency, amplitudes (fundamental) of the
    mannequin motion and of u; dynamic stiffness Re(H) and equivalent damping Im(H)/w of the
    fundamental H = -F_1/U_1 (N/m, N s/m); K_eq = Re(H) + w^2 c1."""

    name: str
    f: float
    periods: int
    amp_mannequin: float
    amp_u: float
    r2: float
    rms: float
    rms_pct: float
    r2_harmonic: float
    k_dynamic: float
    c_equivalent: float
    k_equivalent: float
    u0: float
    stationarity: float


@dataclass
class Identification:
    """Result of ``identify``: coefficients (all nine; unfitted = 0) and 1-sigma uncertainties
    of the fitted ones, covariance (fitted terms, in ``terms`` order), residual std s (N),
    degrees of freedom, condition number of the normalised design, per-test quality, equivalent
    linear K, zeta, f_n (with sigmas) at the static equilibrium, load-cell cross-check."""

    terms: tuple[str, ...]
    pack_mass: float
    coef: dict[str, float]
    sigma: dict[str, float]
    cov: np.ndarray
    s: float
    chi2: float
    dof: int
    cond: float
    cond_offsets: float
    tests: list[TestQuality]
    harmonics: int
    linear: dict[str, float]
    load_cell: dict[str, float]
    notes: list[str] = field(default_factory=list)
    analysed: list[HarmonicTest] = field(default_factory=list)
    force_noise: float = 0.0   # noise std of the measured force on the pack, m_p x acc_pack noise

    def pack_model(self, base: PackModel | None = None, source: str = "identified") -> PackModel:
        """A PackModel with the identified suspension; mass = pack_mass, geometry, K0 and straps
        from ``base`` (default: config/pack.yaml)."""
        b = base if base is not None else PackModel.default()
        return PackModel(mass=self.pack_mass, inertia=b.inertia, d_x=b.d_x, d_y=b.d_y, K0=b.K0,
                         straps=b.straps, position=b.position, travel=b.travel,
                         stop_stiffness=b.stop_stiffness, source=source, **self.coef)


def _clusters(values: Sequence[float], tol: float) -> list[float]:
    """Distinct levels: sorted values, a new level when > (1 + tol) x the level's first value."""
    out: list[float] = []
    for v in sorted(values):
        if not out or v > out[-1] * (1 + tol):
            out.append(v)
    return out


def check_design(tests: Sequence[HarmonicTest], terms: Sequence[str]) -> None:
    """Refuse terms the tests cannot determine (FitRefused; rules in the module docstring)."""
    freqs = _clusters([h.f for h in tests], FREQ_TOL)
    for p in (1, 2, 3):
        if f"a{p}" in terms and f"c{p}" in terms and len(freqs) < 2:
            raise FitRefused(
                f"terms a{p} and c{p} (elastic and inertial, order {p}) cannot be told apart with "
                f"tests at one frequency ({', '.join(f'{f:.3g}' for f in freqs)} Hz: u'' = -w^2 u); "
                f"add tests at >= 2 frequencies or drop c{p}")
    amp = {"a": [abs(h.U[1]) for h in tests], "b": [abs(h.V[1]) for h in tests],
           "c": [abs(h.A[1]) for h in tests]}
    units = {"a": ("mm", 1e3), "b": ("mm/s", 1e3), "c": ("m/s^2", 1.0)}
    for q in "abc":
        n = sum(1 for x in terms if x[0] == q)
        levels = _clusters(amp[q], AMP_TOL)
        if n > len(levels):
            unit, sc = units[q]
            raise FitRefused(
                f"terms {[x for x in terms if x[0] == q]} need >= {n} distinct amplitude levels of "
                f"{_QUANTITY[q]} (more than {100 * AMP_TOL:.0f} % apart); the {len(tests)} test(s) "
                f"at {len(freqs)} frequency(ies) give {len(levels)} "
                f"({', '.join(f'{sc * x:.3g}' for x in levels)} {unit}): add tests at more "
                f"amplitudes or frequencies, or ask for fewer terms")


def _model_harmonics(h: HarmonicTest, terms, theta, u0, grid, deriv: bool = True):
    """Phi (terms x harmonics) and dPhi/du0 (None unless ``deriv``) for one test at offset u0."""
    ut, v, a = grid
    u = u0 + ut
    H = len(h.U) - 1
    Phi = np.stack([_project(_basis(tm, u, v, a), H) for tm in terms])
    if not deriv:
        return Phi, None
    dPhi = np.stack([_project(_dbasis_du(tm, u), H) if tm[0] == "a" else np.zeros(H + 1, complex)
                     for tm in terms])
    return Phi, dPhi


def identify(rig_tests: Sequence[RigTest], pack_mass: float, terms: Sequence[str] = ("a1", "b1", "c1"),
             skip: float = 3.0, harmonics: int = 7, use_disp: bool = True,
             cond_max: float = COND_MAX) -> Identification:
    """Fit the suspension terms of eq. (7) to rig tests (eqs 7, 8 upright; module docstring):
    harmonic analysis per test, design checks, least squares on the harmonic coefficients with
    per-test offsets u0, covariance from the residuals, per-test quality and equivalents."""
    from scipy.optimize import least_squares
    if not (isinstance(pack_mass, (int, float)) and math.isfinite(pack_mass) and pack_mass > 0):
        raise ConfigError(f"--pack-mass {pack_mass!r}: expected a mass > 0 kg")
    terms = parse_terms(terms)
    if not rig_tests:
        raise DataError("identify: no rig tests")
    hs = [analyse_test(t, pack_mass, skip=skip, harmonics=harmonics, use_disp=use_disp)
          for t in rig_tests]
    notes = []
    for h in hs:
        if h.stationarity > 0.03:
            notes.append(f"test {h.name}: fundamental of u'' changes {100 * h.stationarity:.1f} % "
                         "between the halves of the window: not steady? (increase --skip)")
    check_design(hs, terms)
    grids = [h.grid() for h in hs]
    nt = len(terms)
    ntest = len(hs)
    # --- start: linear fit of a1, b1, c1 on harmonics >= 1, offsets from the means
    lin = [x for x in ("a1", "b1", "c1") if x in terms or x == "a1"]
    rows_l, y_l = [], []
    for h in hs:
        cols = {"a1": h.U, "b1": h.V, "c1": h.A}
        rows_l.append(np.stack([np.concatenate([cols[x][1:].real, cols[x][1:].imag]) for x in lin], 1))
        y_l.append(-np.concatenate([h.F[1:].real, h.F[1:].imag]))
    th_l, *_ = np.linalg.lstsq(np.concatenate(rows_l), np.concatenate(y_l), rcond=None)
    K_lin = float(th_l[0]) if th_l[0] > 0 else pack_mass * (2 * math.pi * 2.0) ** 2
    u0_init = np.array([-h.F[0].real / K_lin for h in hs])
    theta0 = np.zeros(nt)
    us = float(np.mean(u0_init))
    for i, tm in enumerate(terms):
        if tm in lin:
            theta0[i] = float(th_l[lin.index(tm)])
    if "a1" not in terms:          # spread the stiffness on the first nonlinear elastic term
        first = next(i for i, tm in enumerate(terms) if tm[0] == "a")
        p = int(terms[first][1])
        theta0[first] = K_lin / (p * abs(us) ** (p - 1))
    Frows = [_rows(h.F) for h in hs]
    wrow = np.ones(sum(len(f) for f in Frows))

    def resid_raw(x):
        th, u0 = x[:nt], x[nt:]
        out = []
        for i, h in enumerate(hs):
            Phi, _ = _model_harmonics(h, terms, th, u0[i], grids[i])
            out.append(Frows[i] + np.stack([_rows(P) for P in Phi]).T @ th)
        return np.concatenate(out)

    def jac_raw(x):
        th, u0 = x[:nt], x[nt:]
        blocks = []
        for i, h in enumerate(hs):
            Phi, dPhi = _model_harmonics(h, terms, th, u0[i], grids[i])
            Jt = np.stack([_rows(P) for P in Phi]).T
            Ju = np.zeros((Jt.shape[0], ntest))
            Ju[:, i] = np.stack([_rows(P) for P in dPhi]).T @ th
            blocks.append(np.concatenate([Jt, Ju], axis=1))
        return np.concatenate(blocks)

    def resid(x):
        return resid_raw(x) * wrow

    def jac(x):
        return jac_raw(x) * wrow[:, None]

    def projected(u0):
        """Variable projection: for offsets u0 the model is linear in theta (weighted LS);
        returns theta and the weighted residual."""
        Js = np.concatenate([np.stack([_rows(P) for P in _model_harmonics(
            h, terms, None, u0[i], grids[i], deriv=False)[0]]).T for i, h in enumerate(hs)])
        Js = Js * wrow[:, None]
        y = -np.concatenate(Frows) * wrow
        th, *_ = np.linalg.lstsq(Js, y, rcond=None)
        return th, Js @ th - y

    def theta_for(u0):
        return projected(u0)[0]

    def resid_vp(u0):
        return projected(u0)[1]

    x = np.concatenate([theta0, u0_init])
    for _ in range(2):      # weights from the current coefficients (noise model), then refit
        sd = np.concatenate([_row_sd(h, terms, x[:nt], x[nt + i], grids[i], pack_mass)
                             for i, h in enumerate(hs)])
        wrow = 1.0 / sd if np.all(sd > 0) else np.ones_like(sd)
        sol = least_squares(resid_vp, x[nt:], method="lm", x_scale=0.01, xtol=1e-12,
                            ftol=1e-12, gtol=1e-12, max_nfev=200 * (ntest + 1))
        u0 = sol.x
        x = np.concatenate([theta_for(u0), u0])
    J = jac(x)
    r = resid(x)
    r_raw = resid_raw(x)
    norms = np.linalg.norm(J, axis=0)
    if np.any(norms == 0):
        zero = [(list(terms) + [f"u0[{h.name}]" for h in hs])[i] for i in np.flatnonzero(norms == 0)]
        raise FitRefused(f"singular design: {zero} have no effect on the data")
    sv = np.linalg.svd(J / norms, compute_uv=False)
    cond_full = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    svt = np.linalg.svd(J[:, :nt] / norms[:nt], compute_uv=False)
    cond = float(svt[0] / svt[-1]) if svt[-1] > 0 else math.inf

    if not cond <= cond_max:
        raise FitRefused(
            f"singular / ill-conditioned design for terms {list(terms)}: condition number "
            f"{cond:.3g} of the normalised design exceeds {cond_max:.0e}; the tests "
            f"({', '.join(f'{h.f:.3g} Hz/{1e3 * abs(h.U[1]):.3g} mm' for h in hs)}) cannot separate "
            "these terms: add frequencies/amplitudes or ask for fewer terms")
    nrow, npar = J.shape
    dof = nrow - npar
    if dof < 1:
        raise FitRefused(f"{nrow} harmonic equations for {npar} unknowns: add tests or harmonics")
    s2 = float(r @ r) / dof
    _, svn, Vt = np.linalg.svd(J / norms, full_matrices=False)   # column-scaled: well posed
    cov_full = s2 * ((Vt.T / svn ** 2) @ Vt) / np.outer(norms, norms)
    th = x[:nt]
    u0 = x[nt:]
    cov = cov_full[:nt, :nt]
    coef = {tm: 0.0 for tm in TERMS}
    sigma = {}
    for i, tm in enumerate(terms):
        coef[tm] = float(th[i])
        sigma[tm] = float(math.sqrt(max(cov[i, i], 0.0)))
    # --- quality per test
    quality = []
    for i, h in enumerate(hs):
        test = rig_tests[i]
        tw_sel = (test.t >= h.window[0] - 1e-9) & (test.t <= h.window[1] + 1e-9)
        tw = test.t[tw_sel]
        Fm = pack_mass * (test.acc_pack[tw_sel] + G)
        ug = u0[i] + h.at(h.U, tw)
        vg, ag = h.at(h.V, tw), h.at(h.A, tw)
        Fp = -sum(coef[tm] * _basis(tm, ug, vg, ag) for tm in terms)
        res = Fm - Fp
        sst = float(np.sum((Fm - Fm.mean()) ** 2))
        rms = float(np.sqrt(np.mean(res ** 2)))
        dyn = float(np.sqrt(sst / Fm.size))
        Phi, _ = _model_harmonics(h, terms, th, u0[i], grids[i])
        Fh = -(Phi.T @ th)
        num = float(np.sum(np.abs(h.F[1:] - Fh[1:]) ** 2))
        den = float(np.sum(np.abs(h.F[1:]) ** 2))
        Hc = -h.F[1] / h.U[1]
        w = h.omega
        quality.append(TestQuality(
            name=h.name, f=h.f, periods=h.periods, amp_mannequin=float(abs(h.M[1]) / w ** 2),
            amp_u=float(abs(h.U[1])), r2=1.0 - float(np.sum(res ** 2)) / sst if sst > 0 else math.nan,
            rms=rms, rms_pct=100.0 * rms / dyn if dyn > 0 else math.nan,
            r2_harmonic=1.0 - num / den if den > 0 else math.nan, k_dynamic=float(Hc.real),
            c_equivalent=float(Hc.imag / w), k_equivalent=float(Hc.real + w * w * coef["c1"]),
            u0=float(u0[i]), stationarity=h.stationarity))
    if s2 > 3.0:
        notes.append(f"chi^2/dof = {s2:.3g} (> 3): the residuals are far above the channels' noise, "
                     "so the model misses structure in the data (try more terms, e.g. nonlinear "
                     "ones); the uncertainties are scaled by it")
    linear = _equivalent_linear(coef, cov, terms, pack_mass)
    lc = _load_cell_check(hs, pack_mass)
    if lc and abs(lc["pack_mass"] - pack_mass) > max(3 * lc["pack_mass_sigma"], 0.05 * pack_mass):
        notes.append(f"load cell disagrees with --pack-mass {pack_mass:g} kg: it gives a pack mass "
                     f"of {lc['pack_mass']:.3g} +- {lc['pack_mass_sigma']:.2g} kg (check the mass "
                     "or the accelerometer calibration)")
    noise_p = float(np.median([h.noise.get("acc_pack", 0.0) for h in hs]))
    return Identification(terms=terms, pack_mass=float(pack_mass), coef=coef, sigma=sigma, cov=cov,
                          s=float(np.sqrt(np.mean(r_raw ** 2))), chi2=s2, dof=dof, cond=cond,
                          cond_offsets=cond_full, tests=quality,
                          harmonics=len(hs[0].U) - 1, linear=linear, load_cell=lc, notes=notes,
                          analysed=hs, force_noise=pack_mass * noise_p)


def _equivalent_linear(coef, cov, terms, m) -> dict[str, float]:
    """Linearisation at the upright static equilibrium u_s (S(u_s) = -m_p g): K = S'(u_s),
    C = D'(0) = b1, added mass c1; zeta = C / (2 sqrt(K m_p)) (as PackModel.zeta),
    f_n = sqrt(K / (m_p + c1)) / 2pi; sigmas by the delta method (numerical gradient)."""
    def f(th):
        c = dict(coef)
        for i, tm in enumerate(terms):
            c[tm] = th[i]
        a1, a2, a3 = c["a1"], c["a2"], c["a3"]
        try:
            us = static_slide(a1, a2, a3, m)
        except ValueError:
            return np.full(4, math.nan)
        K = a1 + 2 * a2 * abs(us) + 3 * a3 * us * us
        if K <= 0 or m + c["c1"] <= 0:
            return np.full(4, math.nan)
        return np.array([K, damping_ratio(c["b1"], K, m),
                         math.sqrt(K / (m + c["c1"])) / (2 * math.pi), us])
    th = np.array([coef[tm] for tm in terms])
    v = f(th)
    Jg = np.zeros((4, len(th)))
    for i in range(len(th)):
        hstep = 1e-6 * max(abs(th[i]), 1e-3)
        d = np.zeros_like(th)
        d[i] = hstep
        Jg[:, i] = (f(th + d) - f(th - d)) / (2 * hstep)
    sig = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", Jg, cov, Jg), 0.0))
    return {"K": float(v[0]), "K_sigma": float(sig[0]), "zeta": float(v[1]),
            "zeta_sigma": float(sig[1]), "f_n": float(v[2]), "f_n_sigma": float(sig[2]),
            "u_static": float(v[3])}


def _load_cell_check(hs: Sequence[HarmonicTest], pack_mass: float) -> dict[str, float]:
    """Least squares of the load cell's harmonics (k >= 1) on those of a_m and a_p:
    F_lc,k = m_man M_k + m_p P_k (rig model, module docstring) -> m_man, m_p with sigmas and the
    RMS of the load cell's harmonic residual (N)."""
    B = np.concatenate([np.stack([_rows(h.M)[1:], _rows(h.P)[1:]], 1) for h in hs])
    y = np.concatenate([_rows(h.L)[1:] for h in hs])
    if B.shape[0] <= 2:
        return {}
    c, *_ = np.linalg.lstsq(B, y, rcond=None)
    r = y - B @ c
    s2 = float(r @ r) / (B.shape[0] - 2)
    try:
        cov = s2 * np.linalg.inv(B.T @ B)
    except np.linalg.LinAlgError:
        return {}
    return {"mannequin_mass": float(c[0]), "mannequin_mass_sigma": float(math.sqrt(cov[0, 0])),
            "pack_mass": float(c[1]), "pack_mass_sigma": float(math.sqrt(cov[1, 1])),
            "residual_rms": float(math.sqrt(s2))}


# --------------------------------------------------------------------------- outputs
def predict_force(model: PackModel, test: RigTest, substeps: int = 4):
    """Simulate ``model`` on a test's measured mannequin acceleration (eq. 8 upright, from the
    static equilibrium) -> (t, F_yp predicted, F measured = m_p (a_p + g))."""
    z = np.zeros_like(test.t)
    trunk = TrunkMotion(t=test.t, ax=z, ay=test.acc_mannequin, theta=np.full_like(z, math.pi / 2),
                        omega=z, alpha=z)
    res = simulate_pack(trunk, model, substeps=substeps, start="static")
    return test.t, res.F_yp, model.mass * (test.acc_pack + G)


@dataclass
class RigValidation:
    """A test simulated with the identified pack: RMS of predicted - measured force on the pack
    (N), as % of the measured dynamic force RMS (about its mean), R^2."""

    name: str
    kind: str
    rms: float
    rms_pct: float
    r2: float


def validate_on(model: PackModel, test: RigTest, kind: str = "hold-out") -> RigValidation:
    """Simulate ``model`` on a test's mannequin motion (``predict_force``) and compare with the
    measured force on the pack m_p (a_p + g) over the whole test."""
    _, Fp, Fm = predict_force(model, test)
    res = Fp - Fm
    dyn = Fm - Fm.mean()
    sst = float(dyn @ dyn)
    rms = float(np.sqrt(np.mean(res ** 2)))
    return RigValidation(name=test.name, kind=kind, rms=rms,
                      rms_pct=100.0 * rms / math.sqrt(sst / Fm.size) if sst > 0 else math.nan,
                      r2=1.0 - float(res @ res) / sst if sst > 0 else math.nan)


def build_pack(ident: "Identification", base: PackModel | None = None,
               source: str = "identified") -> PackModel:
    """``ident.pack_model`` with a refusal (FitRefused) naming the estimates when the fitted
    coefficients do not make a valid PackModel (e.g. a term consistent with 0 came out < 0)."""
    try:
        return ident.pack_model(base, source=source)
    except ConfigError as e:
        est = ", ".join(f"{tm} = {ident.coef[tm]:.4g} +- {ident.sigma[tm]:.2g}" for tm in ident.terms)
        zero = [tm for tm in ident.terms if abs(ident.coef[tm]) < 2 * ident.sigma[tm]]
        hint = (f"terms consistent with zero (|estimate| < 2 sigma): {', '.join(zero)}; drop them "
                "and fit again" if zero else "try fewer terms")
        raise FitRefused(f"the fitted suspension is not a usable pack model ({est}): {e}; "
                         f"{hint}") from None


__all__ = ["TERMS", "TERM_SETS", "COND_MAX", "FitRefused", "NotSineTest", "parse_terms",
           "HarmonicTest", "analyse_test", "check_design", "identify", "Identification",
           "TestQuality", "predict_force", "RigValidation", "validate_on", "build_pack"]
