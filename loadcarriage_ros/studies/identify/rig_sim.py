"""Load-carriage test-rig simulator: the project's own pack model on a ram-driven mannequin.

The rig (Ren, Jones & Howard 2005, Fig. 4; Gretton & Howard 2000): a hydraulic ram drives a
mannequin wearing the loaded pack vertically.  With the mannequin upright (trunk angle 90 deg, no
rotation, no horizontal motion) eq. (8) of MODEL.md reduces to

    m_p (a_m + u'') = F_yp(u, u', u'') - m_p g,   F_yp = -[S(u) + D(u') + C(u'')]   (eqs 7, 8)

with a_m the mannequin's vertical acceleration and a_p = a_m + u'' the pack's absolute vertical
acceleration.  The mannequin (mass m_man) is pushed by the ram through the load cell, and the
pack pushes back on it with -F_yp, so the load cell reads

    F_lc = m_man (a_m + g) - F_yp = (m_man + m_p) g + m_man a_m + m_p a_p.

The pack is integrated with ``core.pack.simulate_pack`` (RK4 of eq. 8, the very kernel the pipeline
uses) driven by ``TrunkMotion(ax=0, ay=a_m, theta=pi/2, omega=0, alpha=0)``, starting from the
static equilibrium (the pack at rest on the mannequin at rest).  Mannequin motions (analytic
displacement, velocity, acceleration): a sine with a raised-cosine fade-in, a linear sine sweep
with fade-in/out, and a smoothed (quintic, continuous acceleration) step up and back down.
Gaussian white noise is added to every recorded channel; the clean signals are kept for tests.
The records are written in the documented rig format by ``io.rig_csv.write_rig_csv``
(docs/identify.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ...core.errors import ConfigError
from ...core.pack import G, PackModel, TrunkMotion, simulate_pack, static_equilibrium


DEFAULT_NOISE = {"acc": 0.05, "force": 2.0, "disp": 0.0005}   #: std devs: m/s^2, N, m
DEFAULT_RATE = 200.0               #: Hz
DEFAULT_MANNEQUIN_MASS = 40.0      #: kg


@dataclass(frozen=True)
class RigTestSpec:
    """One rig test: ``kind`` 'sine' (frequency f Hz, displacement amplitude A m), 'sweep'
    (linear sweep f -> f1 Hz at displacement amplitude A) or 'step' (height A m); duration T s."""

    kind: str
    f: float
    A: float
    T: float
    f1: float = math.nan

    def label(self) -> str:
        if self.kind == "sine":
            return f"sine f={self.f:g} Hz A={self.A:g} m"
        if self.kind == "sweep":
            return f"sweep {self.f:g}->{self.f1:g} Hz A={self.A:g} m"
        return f"step A={self.A:g} m"


def default_duration(f: float) -> float:
    """Default sine-test length: 3 s (fade-in and settling, what ``identify --skip`` drops by
    default) plus 1 period more fade-in below 1 Hz, plus 12 periods."""
    return 3.0 + max(1.0 / f - 1.0, 0.0) + 12.0 / f


def parse_tests(spec: str) -> list[RigTestSpec]:
    """``"f=1,A=0.02;f=2,A=0.02,T=10"`` -> sine tests (T optional, default ``default_duration``)."""
    out = []
    for i, part in enumerate(p for p in spec.split(";") if p.strip()):
        kv: dict[str, float] = {}
        for item in part.split(","):
            if "=" not in item:
                raise ConfigError(f"--tests item {i + 1} {part.strip()!r}: expected KEY=VALUE pairs "
                                  "f=<Hz>,A=<m>[,T=<s>]")
            k, v = (s.strip() for s in item.split("=", 1))
            if k not in ("f", "A", "T"):
                raise ConfigError(f"--tests item {i + 1}: unknown key {k!r} (expected f, A, T)")
            try:
                kv[k] = float(v)
            except ValueError:
                raise ConfigError(f"--tests item {i + 1}: {k}={v!r} is not a number") from None
        if "f" not in kv or "A" not in kv:
            raise ConfigError(f"--tests item {i + 1} {part.strip()!r}: needs f=<Hz> and A=<m>")
        f, A = kv["f"], kv["A"]
        T = kv.get("T", default_duration(f) if f > 0 else 0.0)
        _check_test(f"--tests item {i + 1}", f, A, T)
        out.append(RigTestSpec("sine", f, A, T))
    return out


def parse_sweep(spec: str, amplitude: float) -> RigTestSpec:
    """``"f0:f1:T"`` -> a linear sine sweep test of displacement amplitude ``amplitude``."""
    try:
        f0, f1, T = (float(x) for x in spec.split(":"))
    except ValueError:
        raise ConfigError(f"--sweep {spec!r}: expected f0:f1:T (Hz:Hz:s)") from None
    _check_test("--sweep", min(f0, f1), amplitude, T)
    if T < 4.0:
        raise ConfigError(f"--sweep {spec!r}: T = {T} s; expected >= 4 s (1 s fade-in and -out)")
    return RigTestSpec("sweep", f0, amplitude, T, f1)


def parse_noise(spec: str | None) -> dict[str, float]:
    """``"acc=0.05,force=2,disp=0.0005"`` (standard deviations; missing keys keep the defaults)."""
    out = dict(DEFAULT_NOISE)
    if not spec:
        return out
    for item in spec.split(","):
        if "=" not in item:
            raise ConfigError(f"--noise {spec!r}: expected acc=..,force=..,disp=..")
        k, v = (s.strip() for s in item.split("=", 1))
        if k not in out:
            raise ConfigError(f"--noise: unknown channel {k!r} (expected {list(out)})")
        try:
            out[k] = float(v)
        except ValueError:
            raise ConfigError(f"--noise: {k}={v!r} is not a number") from None
        if not (out[k] >= 0 and math.isfinite(out[k])):
            raise ConfigError(f"--noise: {k}={v}: expected a standard deviation >= 0")
    return out


def _check_test(where: str, f: float, A: float, T: float) -> None:
    for nm, v in (("f", f), ("A", A), ("T", T)):
        if not math.isfinite(v):
            raise ConfigError(f"{where}: {nm} = {v}: expected a finite number")
    if not f > 0:
        raise ConfigError(f"{where}: f = {f} Hz: expected > 0")
    if not A > 0:
        raise ConfigError(f"{where}: A = {A} m: expected > 0")
    if not T > 0:
        raise ConfigError(f"{where}: T = {T} s: expected > 0")


# --------------------------------------------------------------------------- mannequin motion
def _fade(t: np.ndarray, Tr: float):
    """Quintic-smoothstep fade-in over [0, Tr] (continuous up to the second derivative, so the
    mannequin acceleration has no jump): value, first and second derivative."""
    s, ds, dds = _smoothstep(np.asarray(t, dtype=float) / Tr)
    return s, ds / Tr, dds / Tr ** 2


def _smoothstep(x: np.ndarray):
    """Quintic 10x^3 - 15x^4 + 6x^5 on [0, 1] (clamped): value, d/dx, d2/dx2."""
    xc = np.clip(x, 0.0, 1.0)
    inside = (x > 0) & (x < 1)
    s = xc ** 3 * (10 - 15 * xc + 6 * xc * xc)
    ds = np.where(inside, 30 * xc ** 2 * (1 - xc) ** 2, 0.0)
    dds = np.where(inside, 60 * xc * (1 - xc) * (1 - 2 * xc), 0.0)
    return s, ds, dds


def mannequin_motion(spec: RigTestSpec, t: np.ndarray):
    """Analytic mannequin displacement, velocity and acceleration (m, m/s, m/s^2) at times t.

    sine: y = A e(t) sin(2 pi f t), e a smoothstep fade-in over one period (at least 1 s).
    sweep: y = A e(t) sin(phi), phi = 2 pi (f0 t + (f1 - f0) t^2 / (2 T)), e fading in over the
    first and out over the last second.  step: up by A at 1 s and back at T/2 + 1 s, each a quintic
    smoothstep over 0.15 s (continuous acceleration)."""
    t = np.asarray(t, dtype=float)
    A = spec.A
    if spec.kind in ("sine", "sweep"):
        if spec.kind == "sine":
            w = 2 * math.pi * spec.f
            phi, dphi, ddphi = w * t, np.full_like(t, w), np.zeros_like(t)
            e, de, dde = _fade(t, max(1.0 / spec.f, 1.0))
        else:
            k = (spec.f1 - spec.f) / spec.T
            phi = 2 * math.pi * (spec.f * t + 0.5 * k * t * t)
            dphi = 2 * math.pi * (spec.f + k * t)
            ddphi = np.full_like(t, 2 * math.pi * k)
            e1, de1, dde1 = _fade(t, 1.0)
            e2, de2, dde2 = _fade(spec.T - t, 1.0)
            e, de, dde = e1 * e2, de1 * e2 - e1 * de2, dde1 * e2 - 2 * de1 * de2 + e1 * dde2
        s, c = np.sin(phi), np.cos(phi)
        y = A * e * s
        v = A * (de * s + e * dphi * c)
        a = A * (dde * s + 2 * de * dphi * c + e * (ddphi * c - dphi * dphi * s))
        return y, v, a
    tr = 0.15
    y = np.zeros_like(t)
    v = np.zeros_like(t)
    a = np.zeros_like(t)
    for t0, sign in ((1.0, 1.0), (0.5 * spec.T + 1.0, -1.0)):
        s, ds, dds = _smoothstep((t - t0) / tr)
        y += sign * A * s
        v += sign * A * ds / tr
        a += sign * A * dds / tr ** 2
    return y, v, a


# --------------------------------------------------------------------------- simulation
@dataclass
class RigTestRecord:
    """One simulated test: recorded (noisy) channels and the clean truth.

    t (s, from 0 per test); acc_mannequin, acc_pack (m/s^2, gravity removed, up positive),
    force_load_cell (N), disp_rel (m, pack - mannequin, zeroed at the static rest position) or
    None.  ``clean``: the same channels without noise plus u (absolute slide of eq. 8), F_yp
    (suspension force on the pack, N, eq. 7)."""

    name: str
    spec: RigTestSpec
    t: np.ndarray
    acc_mannequin: np.ndarray
    acc_pack: np.ndarray
    force_load_cell: np.ndarray
    disp_rel: np.ndarray | None
    clean: dict = field(default_factory=dict)


def simulate_rig(model: PackModel, tests: list[RigTestSpec], *, rate: float = DEFAULT_RATE,
                 mannequin_mass: float = DEFAULT_MANNEQUIN_MASS,
                 noise: dict[str, float] | None = None, seed: int = 0, displacement: bool = True,
                 substeps: int = 4) -> list[RigTestRecord]:
    """Simulate rig tests of ``model`` (eqs 7, 8 upright; load cell as in the module docstring).

    Each test starts with pack and mannequin at rest (pack at its static equilibrium) and is
    sampled at ``rate`` Hz; noise std devs ``noise`` = {acc, force, disp} (default
    ``DEFAULT_NOISE``) are added with a NumPy generator seeded by ``seed``."""
    if not isinstance(model, PackModel):
        raise ConfigError(f"simulate_rig: model must be a PackModel, got {type(model).__name__}")
    if not (rate > 0 and math.isfinite(rate)):
        raise ConfigError(f"rig rate {rate}: expected > 0 Hz")
    if not (mannequin_mass > 0 and math.isfinite(mannequin_mass)):
        raise ConfigError(f"mannequin mass {mannequin_mass}: expected > 0 kg")
    if not tests:
        raise ConfigError("simulate_rig: no tests given")
    nz = dict(DEFAULT_NOISE if noise is None else noise)
    rng = np.random.default_rng(seed)
    u_s = static_equilibrium(model)
    out = []
    for i, spec in enumerate(tests):
        fmax = max(spec.f, spec.f1) if spec.kind == "sweep" else spec.f
        if spec.kind != "step" and fmax * 8 > rate:
            raise ConfigError(f"test {i + 1} ({spec.label()}): rate {rate} Hz is below 8 samples "
                              f"per period at {fmax} Hz")
        n = int(round(spec.T * rate)) + 1
        t = np.arange(n) / rate
        _, _, a_m = mannequin_motion(spec, t)
        z = np.zeros(n)
        trunk = TrunkMotion(t=t, ax=z, ay=a_m, theta=np.full(n, math.pi / 2), omega=z, alpha=z)
        res = simulate_pack(trunk, model, substeps=substeps, start="static")
        a_p = a_m + res.udd
        F_yp = res.F_yp
        m_p = model.mass
        F_lc = (mannequin_mass + m_p) * G + mannequin_mass * a_m + m_p * a_p
        disp = res.u - u_s
        rec = RigTestRecord(
            name=str(i + 1), spec=spec, t=t,
            acc_mannequin=a_m + rng.normal(0.0, nz["acc"], n) if nz["acc"] else a_m.copy(),
            acc_pack=a_p + rng.normal(0.0, nz["acc"], n) if nz["acc"] else a_p.copy(),
            force_load_cell=F_lc + rng.normal(0.0, nz["force"], n) if nz["force"] else F_lc.copy(),
            disp_rel=(disp + rng.normal(0.0, nz["disp"], n) if nz["disp"] else disp.copy())
            if displacement else None,
            clean=dict(acc_mannequin=a_m, acc_pack=a_p, force_load_cell=F_lc, disp_rel=disp,
                       u=res.u.copy(), F_yp=F_yp.copy()))
        out.append(rec)
    return out


__all__ = ["DEFAULT_NOISE", "RigTestSpec", "RigTestRecord", "parse_tests", "parse_sweep",
           "parse_noise", "mannequin_motion", "simulate_rig", "default_duration"]
