"""Backpack sliding along the trunk on a nonlinear suspension (MODEL.md "Backpack model", eqs 4-9).

Frames and signs (MODEL.md):
  * pack frame: ``y_p = (cos th, sin th)`` along the trunk axis (waist -> neck), ``x_p = (sin th,
    -cos th)`` normal, pointing from the pack towards the trunk (th = trunk angle from +X);
  * pack COM relative to the trunk COM: ``d_x x_p + (d_y + u) y_p``; ``d_x < 0`` = pack behind the
    trunk; ``u`` is the slide of the pack along the trunk axis (positive towards the neck);
  * ``F_xp, F_yp, M_zp``: interface force (pack-frame components) and moment **on the pack**.

Suspension (eq. 7) with this package's sign convention::

    F_yp = -[ S(u) + D(u') + C(u'') ],   P(s) = p1 s + p2 sign(s) s^2 + p3 s^3
    S = P(a1, a2, a3) elastic,  D = P(b1, b2, b3) damping,  C = P(c1, c2, c3) inertial

i.e. the paper's eq. (7) with the overall sign folded in, so that **positive linear coefficients
mean a restoring spring (a1), a dissipating damper (b1) and an added mass (c1)**.  With (4b) in
(5b) this gives eq. (8), solved for u''::

    m_p u'' + C(u'') = m_p (w_t^2 u - r) - S(u) - D(u')
    r = ax cos th + ay sin th + alpha d_x - w_t^2 d_y + g sin th

(``ax, ay`` trunk COM acceleration, ``w_t, alpha`` trunk angular velocity / acceleration).  The
left side G(u'') is odd and, for accepted parameters, strictly increasing, so u'' is unique; it is
found in closed form when c2 = c3 = 0 and by safeguarded Newton otherwise.  Parameters that make
G non-invertible (m_p + c1 <= 0, c3 < 0, or a c2 < 0 too large for c3) are refused, as are a
non-monotone spring S and a damper D that can feed energy in.

Time integration: classical RK4 on (u, u') with ``substeps`` equal sub-steps per frame interval.
The trunk motion between frames k-1 and k is the **causal** cubic (Lagrange) through frames
k-3..k evaluated on [t_{k-1}, t_k] (its last interval: interpolation, never extrapolation), for
each of ax, ay, th, w_t, alpha separately.  Start-up: the interval ending at frame 1 uses the
line through frames 0, 1, the one ending at frame 2 the quadratic through 0..2 (the only causal
choices; they leave a one-off O(dt^3) error, ~5 um at 100 Hz for a walking-like motion, against
the O(dt^4) of the cubic: test_whole_scheme_converges_with_frame_rate).  A streaming step
at frame k therefore needs frames <= k only, and batch and streaming run the very same kernel.
In cycle mode the stencil wraps periodically (frame i1 is frame i0 one period later), so the
repeated cycle is seamless.  The interpolant is fixed by the frames, independent of ``substeps``,
so RK4 converges at 4th order in the sub-step on it.

Default parameters (``config/pack.yaml``; MODEL.md's last paragraph): 10 kg, K0 = 1600 N/m,
i.e. f_n = sqrt(K0/m_p)/2pi = 2.01 Hz for the 10 kg pack -- the "soft pack near 2 Hz" that
reproduces the paper's magnitudes, and inside the 1.9-2.3 Hz that the compliant-pack stiffnesses
of Yang et al. 2022 (0.7-1.05 kN/m for 5 kg) give.  k = K/K0 = 1, damping ratio
zeta = b1 / (2 sqrt(a1 m_p)) = 0.30 (middle of the paper's Fig. 9 range).  Geometry: d_x = -0.20 m,
d_y = +0.10 m (pack COM about a hand's breadth behind the back, at upper-back height),
I_p = 0.14 kg m^2 (a 10 kg box 0.35 m x 0.20 m: m (h^2 + d^2) / 12).  These are assumptions.

Where the pack sits (``PackModel.position``).  ``u`` is measured from the unloaded spring, as in
the paper, so a loaded pack at rest on an upright trunk hangs ``sag = m_p g / K`` below it
(``static_equilibrium``: S(u) = -m_p g).  ``position="loaded"`` (the default, where a designer
measures it) makes ``d_y`` the pack COM's offset along the trunk axis of the LOADED pack at rest on
an upright trunk: the unloaded spring then sits at ``d_y_unloaded = d_y + sag`` and the loaded pack
at rest exactly at ``d_y``, whatever K.  ``position="unloaded"`` is the paper's reading: ``d_y`` is
the unloaded spring's position and the loaded pack settles ``sag`` below it, so softer springs also
move the pack down the trunk (at K0 = 1600 N/m, 10 kg: 0.06 m at k = 1, 0.31 m at k = 0.2).
Either way the pack COM along the trunk axis is ``d_y_unloaded + u`` (``PackResult.position``)
and eqs 4-9 use ``d_y_unloaded`` where MODEL.md writes d_y.

Travel and end-stops.  ``travel`` [m] is the slide the suspension allows either side of the
upright rest position (u_rel = u - u_static in [-travel, travel]); ``stop_stiffness`` k_s
[N/m^3] adds an end-stop, a bump-stop term of the odd-polynomial family of eq. 7 in the excess
over the travel::

    E(u_rel) = k_s sign(u_rel) (|u_rel| - travel)^3   for |u_rel| > travel,  0 inside

(odd in u_rel, continuous with its first two derivatives at |u_rel| = travel), added to the
restoring force: F_yp = -[S(u) + E(u_rel) + D(u') + C(u'')].  It is centred on the rest position
so it never changes the static equilibrium.  k_s = 0 (the shipped default, the paper's linear
model) keeps no stop.  The sub-step check (w_n h <= 2) covers the linear spring only: a stiff stop
raises the local stiffness to 3 k_s (|u_rel| - travel)^2, so give it enough ``substeps`` (a
diverging integration is refused naming the frame).  Each frame is flagged (``flags``, counted in ``counts``) when
|u_rel| > travel (``FLAG_OUT_OF_TRAVEL``: the pack left its travel; with k_s = 0 a real pack would
hit its stops there) or F_yp < 0 (``FLAG_TENSILE``: the suspension would have to pull the pack
down the trunk, i.e. push the trunk up; shoulder straps and a hip belt can only pull, so a real
pack would lift off).

Strap forces (``strap_forces``): statics model, two supports on the trunk axis at
``shoulder_y`` and ``hip_y`` (metres along y_p from the trunk COM).  The hip belt carries a share
``hip_tangential_share`` of the tangential (along-trunk) load, the shoulder straps the rest; the
two normal forces follow from force and moment balance about the trunk COM.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, fields
from functools import cached_property
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .constants import G, PackFlag, damping_from_ratio, damping_ratio
from .errors import ConfigError, DataError
from .types import BodyWrench, SegmentStates

# G (gravitational acceleration, m/s^2) comes from core/constants.py and stays importable here

DEFAULT_K0 = 1600.0      #: reference stiffness K0 (N/m), see the module docstring
DEFAULT_MASS = 10.0
DEFAULT_ZETA = 0.30
DEFAULT_K_REL = 1.0
DEFAULT_TRAVEL = 0.10    #: allowed slide either side of the rest position (m), see the module docstring
#: Conventions for where ``d_y`` is measured (module docstring).
POSITIONS: tuple[str, ...] = ("loaded", "unloaded")
FLAG_OUT_OF_TRAVEL = PackFlag.OUT_OF_TRAVEL   #: frame flag: |u_rel| > travel (== 1)
FLAG_TENSILE = PackFlag.TENSILE               #: frame flag: F_yp < 0 (== 2)

#: Default config file (repository's ``config/pack.yaml``).
DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "config" / "pack.yaml"


def _odd_cubic(s, p1: float, p2: float, p3: float):
    """P(s) = p1 s + p2 sign(s) s^2 + p3 s^3 (one term of eq. 7); floats or arrays."""
    a = abs(s) if isinstance(s, float) else np.abs(s)
    return s * (p1 + a * (p2 + p3 * a))


# --------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class StrapGeometry:
    """Supports of the strap statics model (see ``strap_forces``).

    shoulder_y, hip_y: positions of the shoulder-strap and hip-belt supports along the trunk axis
    (y_p, waist -> neck), metres from the trunk COM; shoulder_y > hip_y.
    hip_tangential_share: fraction (0..1) of the tangential load carried by the hip belt.
    """

    shoulder_y: float = 0.20
    hip_y: float = -0.22
    hip_tangential_share: float = 0.5

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not _is_number(v) or not math.isfinite(v):
                raise ConfigError(f"straps.{f.name}: expected a finite number, got {v!r}")
        if not self.shoulder_y > self.hip_y:
            raise ConfigError(
                f"straps: shoulder_y ({self.shoulder_y}) must lie above hip_y ({self.hip_y}) "
                "along the trunk axis (two distinct supports are needed for moment balance)")
        if not 0.0 <= self.hip_tangential_share <= 1.0:
            raise ConfigError(
                f"straps.hip_tangential_share: expected a fraction in [0, 1], "
                f"got {self.hip_tangential_share}")


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


_DEFAULT_B1 = damping_from_ratio(DEFAULT_ZETA, DEFAULT_K_REL * DEFAULT_K0, DEFAULT_MASS)


@dataclass(frozen=True)
class PackModel:
    """Backpack parameters (MODEL.md eqs 4-9), validated on construction.

    mass m_p [kg] > 0; inertia I_p [kg m^2] >= 0 about the pack COM; d_x [m] (< 0 behind the
    trunk) and d_y [m] pack COM offset from the trunk COM normal to / along the trunk axis.
    a1..a3 elastic (in u), b1..b3 damping (in u'), c1..c3 inertial (in u''); each term
    p1 s + p2 sign(s) s^2 + p3 s^3 (eq. 7), positive linear coefficients = restoring spring,
    dissipating damper, added mass (F_yp = -(S + D + C), see module docstring).
    K0 [N/m]: reference stiffness for the relative stiffness k = a1 / K0.
    straps: the strap-support geometry for ``strap_forces``.
    position: "loaded" (default: d_y = the loaded pack's rest position on an upright trunk) or
    "unloaded" (the paper's: d_y = the unloaded spring's position); module docstring.
    travel [m] > 0: allowed slide either side of the rest position; stop_stiffness [N/m^3] >= 0:
    end-stop E(u_rel) beyond it (0 = none, flag only); module docstring.
    """

    mass: float = DEFAULT_MASS
    inertia: float = 0.14
    d_x: float = -0.20
    d_y: float = 0.10
    a1: float = DEFAULT_K_REL * DEFAULT_K0
    a2: float = 0.0
    a3: float = 0.0
    b1: float = _DEFAULT_B1
    b2: float = 0.0
    b3: float = 0.0
    c1: float = 0.0
    c2: float = 0.0
    c3: float = 0.0
    K0: float = DEFAULT_K0
    straps: StrapGeometry = field(default_factory=StrapGeometry)
    position: str = "loaded"
    travel: float = DEFAULT_TRAVEL
    stop_stiffness: float = 0.0
    source: str = field(default="PackModel(...)", compare=False)

    _SCALARS = ("mass", "inertia", "d_x", "d_y", "a1", "a2", "a3", "b1", "b2", "b3",
                "c1", "c2", "c3", "K0", "travel", "stop_stiffness")

    def __post_init__(self) -> None:
        src = self.source
        for name in self._SCALARS:
            v = getattr(self, name)
            if not _is_number(v):
                raise ConfigError(f"{src}: {name}: expected a number, got {type(v).__name__} {v!r}")
            if not math.isfinite(v):
                raise ConfigError(f"{src}: {name}: expected a finite number, got {v!r}")
            object.__setattr__(self, name, float(v))
        if not isinstance(self.straps, StrapGeometry):
            raise ConfigError(f"{src}: straps: expected a StrapGeometry, got {self.straps!r}")
        if self.mass <= 0:
            raise ConfigError(f"{src}: pack.mass: expected > 0 kg, got {self.mass}")
        if self.inertia < 0:
            raise ConfigError(f"{src}: pack.inertia: expected >= 0 kg m^2, got {self.inertia}")
        if self.K0 <= 0:
            raise ConfigError(f"{src}: suspension.K0: expected > 0 N/m, got {self.K0}")
        if self.position not in POSITIONS:
            raise ConfigError(f"{src}: pack.position: expected one of {list(POSITIONS)} (where "
                              f"d_y is measured), got {self.position!r}")
        if not self.travel > 0:
            raise ConfigError(f"{src}: suspension.travel: expected > 0 m, got {self.travel}")
        if self.stop_stiffness < 0:
            raise ConfigError(f"{src}: suspension.stop_stiffness: expected >= 0 N/m^3, got "
                              f"{self.stop_stiffness}")
        why = _monotone_problem(self.a1, self.a2, self.a3)
        if why:
            raise ConfigError(
                f"{src}: suspension a1, a2, a3 = {self.a1}, {self.a2}, {self.a3}: the spring S(u) "
                f"must be strictly increasing (restoring) with a static equilibrium: {why}")
        if self.b1 < 0 or self.b3 < 0 or (self.b2 < 0 and self.b2 * self.b2 > 4 * self.b1 * self.b3):
            raise ConfigError(
                f"{src}: suspension b1, b2, b3 = {self.b1}, {self.b2}, {self.b3}: the damper must "
                "dissipate, u' D(u') >= 0 for every u' (needs b1 >= 0, b3 >= 0, b2^2 <= 4 b1 b3 "
                "when b2 < 0)")
        why = _monotone_problem(self.mass + self.c1, self.c2, self.c3)
        if why:
            raise ConfigError(
                f"{src}: suspension c1, c2, c3 = {self.c1}, {self.c2}, {self.c3} with mass "
                f"{self.mass}: m_p u'' + C(u'') must be strictly increasing in u'' so eq. (8) "
                f"has one solution u'': {why}")
        if self.mass + self.c1 <= 0:
            raise ConfigError(f"{src}: suspension.c1: m_p + c1 = {self.mass + self.c1} must be > 0")

    # ----- derived quantities
    @property
    def K(self) -> float:
        """Linear stiffness a1 [N/m]."""
        return self.a1

    @property
    def k(self) -> float:
        """Relative stiffness k = K / K0."""
        return self.a1 / self.K0

    @property
    def zeta(self) -> float:
        """Damping ratio zeta = b1 / (2 sqrt(a1 m_p)) (NaN when a1 = 0)."""
        return damping_ratio(self.b1, self.a1, self.mass) if self.a1 > 0 else math.nan

    @property
    def natural_frequency(self) -> float:
        """Linearised undamped natural frequency sqrt(a1 / (m_p + c1)) / 2pi [Hz]."""
        return math.sqrt(self.a1 / (self.mass + self.c1)) / (2 * math.pi)

    @cached_property
    def sag(self) -> float:
        """Static sag of the loaded pack at rest on an upright trunk, -u_static >= 0 [m]
        (linear: m_p g / K)."""
        return -static_equilibrium(self)

    @property
    def d_y_unloaded(self) -> float:
        """Pack COM offset along the trunk axis when the spring is unloaded (u = 0), the d_y of
        eqs 4-9 [m]: d_y + sag for ``position="loaded"``, d_y for ``"unloaded"``."""
        return self.d_y + self.sag if self.position == "loaded" else self.d_y

    @property
    def d_y_loaded(self) -> float:
        """Pack COM offset along the trunk axis of the loaded pack at rest, upright [m]."""
        return self.d_y_unloaded - self.sag

    @property
    def is_linear(self) -> bool:
        """True when only a1, b1, c1 are non-zero (the paper's simulated case)."""
        return self.a2 == self.a3 == self.b2 == self.b3 == self.c2 == self.c3 == 0.0

    # ----- constructors
    @classmethod
    def linear(cls, mass: float = DEFAULT_MASS, *, K: float | None = None, k: float | None = None,
               zeta: float = DEFAULT_ZETA, K0: float = DEFAULT_K0, source: str = "PackModel.linear",
               **other) -> "PackModel":
        """Linear suspension from stiffness K [N/m] (or relative k = K/K0) and damping ratio
        zeta = b1 / (2 sqrt(K m_p)); other fields (inertia, d_x, ..., c1) passed through."""
        if K is not None and k is not None:
            raise ConfigError(f"{source}: give either K or k, not both")
        for nm, v in (("mass", mass), ("K", K), ("k", k), ("zeta", zeta), ("K0", K0)):
            if v is not None and (not _is_number(v) or not math.isfinite(v)):
                raise ConfigError(f"{source}: {nm}: expected a finite number, got {v!r}")
        if K0 <= 0:
            raise ConfigError(f"{source}: K0: expected > 0 N/m, got {K0}")
        stiff = DEFAULT_K_REL * K0 if K is None and k is None else (K if K is not None else k * K0)
        if stiff <= 0:
            raise ConfigError(f"{source}: stiffness K = {stiff} N/m: expected > 0 (a damping "
                              "ratio needs a stiffness to be defined)")
        if zeta < 0:
            raise ConfigError(f"{source}: zeta: expected >= 0, got {zeta}")
        if mass <= 0:
            raise ConfigError(f"{source}: mass: expected > 0 kg, got {mass}")
        b1 = damping_from_ratio(zeta, stiff, mass)
        return cls(mass=mass, a1=stiff, b1=b1, K0=K0, source=source, **other)

    @classmethod
    def from_k_zeta(cls, k: float, zeta: float, mass: float = DEFAULT_MASS, *,
                    K0: float = DEFAULT_K0, source: str = "PackModel.from_k_zeta",
                    **other) -> "PackModel":
        """Linear suspension from the paper's two parameters (Fig. 9): relative stiffness
        k = K / K0 and damping ratio zeta, b1 = 2 zeta sqrt(K m_p); other fields passed
        through (``linear``)."""
        return cls.linear(mass, k=k, zeta=zeta, K0=K0, source=source, **other)

    def with_mass(self, mass: float, source: str | None = None) -> "PackModel":
        """The same pack carrying another mass: stiffness K (= k K0, a property of the
        suspension) and damping ratio zeta kept (b1 = 2 zeta sqrt(K m_p) recomputed; b1 kept
        when K = 0, where zeta is undefined), inertia scaled with the mass, geometry, nonlinear
        terms, travel and straps unchanged (d_y keeps its ``position`` meaning)."""
        if not _is_number(mass) or not math.isfinite(mass) or not mass > 0:
            raise ConfigError(f"{self.source}: pack mass {mass!r}: expected a mass > 0 kg")
        mass = float(mass)
        b1 = damping_from_ratio(self.zeta, self.a1, mass) if self.a1 > 0 else self.b1
        from dataclasses import replace
        return replace(self, mass=mass, inertia=self.inertia * mass / self.mass, b1=b1,
                       source=source if source is not None else f"{self.source} with mass {mass}")

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """The model as the sections of ``config/pack.yaml`` (``from_dict(m.to_dict()) == m``),
        with the suspension in its primary coefficients (a1, b1, ...)."""
        return {"pack": {"mass": self.mass, "inertia": self.inertia, "d_x": self.d_x,
                         "d_y": self.d_y, "position": self.position},
                "suspension": {k: getattr(self, k) for k in (
                    "K0", "a1", "a2", "a3", "b1", "b2", "b3", "c1", "c2", "c3", "travel",
                    "stop_stiffness")},
                "straps": {"shoulder_y": self.straps.shoulder_y, "hip_y": self.straps.hip_y,
                           "hip_tangential_share": self.straps.hip_tangential_share}}

    @classmethod
    def from_yaml(cls, path: str | Path) -> "PackModel":
        """Load and validate a pack model file (schema: ``config/pack.yaml``)."""
        import yaml
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as e:
            raise ConfigError(f"{path}: cannot read pack model: {e}") from e
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as e:
            raise ConfigError(f"{path}: not valid YAML: {e}") from e
        return cls.from_dict(data, source=str(path))

    @classmethod
    def default(cls) -> "PackModel":
        """The shipped ``config/pack.yaml`` if present, else the built-in (identical) defaults."""
        return cls.from_yaml(DEFAULT_CONFIG) if DEFAULT_CONFIG.exists() else cls()

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None, source: str = "<dict>") -> "PackModel":
        """Build from a mapping with sections ``pack``, ``suspension``, ``straps`` (all optional;
        missing keys take the documented defaults).  In ``suspension`` the linear stiffness is
        one of ``a1``/``K`` [N/m] or ``k`` (= K/K0), the linear damping one of ``b1`` [N s/m] or
        ``zeta``.  Unknown keys, non-numbers and impossible values raise ConfigError naming
        ``source`` and the key."""
        if d is None:
            d = {}
        if not isinstance(d, Mapping):
            raise ConfigError(f"{source}: expected a mapping with sections pack/suspension/straps, "
                              f"got {type(d).__name__}")
        allowed = {"pack": ("mass", "inertia", "d_x", "d_y", "position"),
                   "suspension": ("K0", "a1", "K", "k", "a2", "a3", "b1", "zeta", "b2", "b3",
                                  "c1", "c2", "c3", "travel", "stop_stiffness"),
                   "straps": ("shoulder_y", "hip_y", "hip_tangential_share")}
        unknown = [k for k in d if k not in allowed]
        if unknown:
            raise ConfigError(f"{source}: unknown section(s) {unknown}; expected {list(allowed)}")
        sec: dict[str, dict[str, float]] = {}
        for name, keys in allowed.items():
            s = d.get(name, {})
            if s is None:
                s = {}
            if not isinstance(s, Mapping):
                raise ConfigError(f"{source}: {name}: expected a mapping, got {type(s).__name__}")
            bad = [k for k in s if k not in keys]
            if bad:
                raise ConfigError(f"{source}: {name}: unknown key(s) {bad}; expected some of {list(keys)}")
            for k, v in s.items():
                if name == "pack" and k == "position":
                    if v not in POSITIONS:
                        raise ConfigError(f"{source}: pack.position: expected one of "
                                          f"{list(POSITIONS)}, got {v!r}")
                    continue
                if not _is_number(v):
                    raise ConfigError(f"{source}: {name}.{k}: expected a number, got "
                                      f"{type(v).__name__} {v!r}")
                if not math.isfinite(v):
                    raise ConfigError(f"{source}: {name}.{k}: expected a finite number, got {v!r}")
            sec[name] = {k: (v if k == "position" else float(v)) for k, v in s.items()}
        p, s, st = sec["pack"], sec["suspension"], sec["straps"]
        mass = p.get("mass", DEFAULT_MASS)
        if mass <= 0:
            raise ConfigError(f"{source}: pack.mass: expected > 0 kg, got {mass}")
        K0 = s.get("K0", DEFAULT_K0)
        if K0 <= 0:
            raise ConfigError(f"{source}: suspension.K0: expected > 0 N/m, got {K0}")
        given = [k for k in ("a1", "K", "k") if k in s]
        if len(given) > 1:
            raise ConfigError(f"{source}: suspension: give one of a1 / K / k, got {given}")
        if not given:
            a1 = DEFAULT_K_REL * K0
        elif given[0] == "k":
            a1 = s["k"] * K0
        else:
            a1 = s[given[0]]
        dgiven = [k for k in ("b1", "zeta") if k in s]
        if len(dgiven) > 1:
            raise ConfigError(f"{source}: suspension: give one of b1 / zeta, got {dgiven}")
        zeta = s.get("zeta", DEFAULT_ZETA if not dgiven else None)
        if zeta is not None:
            if zeta < 0:
                raise ConfigError(f"{source}: suspension.zeta: expected >= 0, got {zeta}")
            if a1 <= 0:
                raise ConfigError(
                    f"{source}: suspension.{given[0] if given else 'k'}: the damping ratio zeta "
                    f"needs a linear stiffness > 0 (zeta = b1 / (2 sqrt(K m_p))), got K = {a1}; "
                    "give b1 instead")
            b1 = damping_from_ratio(zeta, a1, mass)
        else:
            b1 = s["b1"]
        try:
            straps = StrapGeometry(**st)
        except ConfigError as e:
            raise ConfigError(f"{source}: {e}") from None
        kw = {k: s[k] for k in ("a2", "a3", "b2", "b3", "c1", "c2", "c3", "travel",
                                "stop_stiffness") if k in s}
        return cls(mass=mass, a1=a1, b1=b1, K0=K0, straps=straps, source=source, **_pack_rest(p), **kw)


def _pack_rest(p: Mapping[str, float]) -> dict[str, float]:
    """The ``pack`` section's keys other than mass (helper of PackModel.from_dict)."""
    return {k: v for k, v in p.items() if k != "mass"}


def _monotone_problem(p1: float, p2: float, p3: float) -> str:
    """Why s -> p1 s + p2 sign(s) s^2 + p3 s^3 is not strictly increasing & unbounded ('' if it is)."""
    if p1 < 0:
        return f"linear coefficient {p1} < 0"
    if p3 < 0:
        return f"cubic coefficient {p3} < 0"
    if p1 == 0 and p2 <= 0 and p3 == 0:
        return "all coefficients zero (no stiffness)" if p2 == 0 else f"quadratic {p2} < 0 alone"
    if p2 < 0 and not (p3 > 0 and p2 * p2 <= 3.0 * p1 * p3):
        return (f"quadratic coefficient {p2} < 0 needs a cubic coefficient with "
                f"p2^2 <= 3 p1 p3 (here {p2 * p2} > {3.0 * p1 * p3})")
    return ""


def _solve_odd_cubic(r: float, p1: float, p2: float, p3: float) -> float:
    """The s with p1 s + p2 sign(s) s^2 + p3 s^3 = r, for a strictly increasing polynomial.

    Odd symmetry reduces it to y >= 0 with g(y) = y (p1 + y (p2 + p3 y)) = |r|; Newton steps are
    kept inside a bisection bracket [lo, hi] (found by doubling), so it always converges."""
    if r == 0.0:
        return 0.0
    rr = abs(r)
    if p2 == 0.0 and p3 == 0.0:
        return r / p1
    lo = 0.0
    hi = rr / p1 if p1 > 0 else 1.0
    while hi * (p1 + hi * (p2 + p3 * hi)) < rr:
        lo = hi
        hi *= 2.0
    y = hi
    for _ in range(100):
        gy = y * (p1 + y * (p2 + p3 * y)) - rr
        if gy == 0.0:
            break
        if gy > 0.0:
            hi = y
        else:
            lo = y
        dg = p1 + y * (2.0 * p2 + 3.0 * p3 * y)
        y_new = y - gy / dg if dg > 0.0 else 0.5 * (lo + hi)
        if not lo < y_new < hi:
            y_new = 0.5 * (lo + hi)
        if abs(y_new - y) <= 4e-16 * y or hi - lo <= 4e-16 * hi:
            y = y_new
            break
        y = y_new
    return y if r > 0 else -y


def static_equilibrium(model: PackModel, theta: float = math.pi / 2) -> float:
    """Slide u of a pack at rest on a trunk at rest at angle theta: S(u) = -m_p g sin(theta)
    (eq. 8 with all trunk and pack rates zero); linear: u = -m_p g sin(theta) / K."""
    return static_slide(model.a1, model.a2, model.a3, model.mass, theta)


def static_slide(a1: float, a2: float, a3: float, mass: float,
                 theta: float = math.pi / 2) -> float:
    """``static_equilibrium`` from the spring coefficients and the mass (for callers, such as
    the rig identification, holding fitted coefficients rather than a PackModel): the u with
    S(u) = -m g sin(theta).  A spring S that is not increasing everywhere (a fit's a2 < 0, say)
    still has the equilibrium nearest u = 0 on the loaded side when S increases between it and
    0: found by bisection on a doubling bracket (y = -u in 1e-3 .. 1e3 m); ValueError when there
    is none."""
    target = mass * G * math.sin(theta)
    if not _monotone_problem(a1, a2, a3):
        return _solve_odd_cubic(-target, a1, a2, a3)
    if not target > 0:
        raise ValueError("no static equilibrium: a non-monotone spring needs a downward load")

    def g(y):                            # S(-y) + target, y = -u >= 0
        return y * (a1 + y * (a2 + a3 * y)) - target
    hi = 1e-3
    while g(hi) < 0:
        hi *= 2
        if hi > 1e3:
            raise ValueError("no static equilibrium")
    lo = 0.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if g(mid) < 0:
            lo = mid
        else:
            hi = mid
    return -0.5 * (lo + hi)


# --------------------------------------------------------------------------- trunk motion
_CHANNELS = ("ax", "ay", "theta", "omega", "alpha")


@dataclass
class TrunkMotion:
    """Trunk motion driving the pack (eq. 8), one row per frame.

    t (N,) s strictly increasing; ax, ay (N,) trunk COM acceleration, global frame, m/s^2;
    theta (N,) trunk angle from +X, rad (~pi/2 upright); omega, alpha (N,) angular velocity and
    acceleration.  x, y (N,) optional trunk COM position (for the pack COM's global position).
    Non-finite values raise DataError naming the frames.
    """

    t: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    alpha: np.ndarray
    x: np.ndarray | None = None
    y: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float).reshape(-1)
        n = self.t.shape[0]
        for name in _CHANNELS + ("x", "y"):
            v = getattr(self, name)
            if v is None:
                if name in _CHANNELS:
                    raise DataError(f"TrunkMotion.{name}: missing")
                continue
            a = np.asarray(v, dtype=float).reshape(-1)
            if a.shape != (n,):
                raise DataError(f"TrunkMotion.{name}: {a.shape[0]} frames, expected {n} (as t)")
            setattr(self, name, a)
        if (self.x is None) != (self.y is None):
            raise DataError("TrunkMotion: give both x and y trunk COM positions, or neither")
        if n < 2:
            raise DataError(f"TrunkMotion: {n} frame(s); at least 2 are needed to integrate")
        for name in ("t",) + _CHANNELS + ("x", "y"):
            a = getattr(self, name)
            if a is None:
                continue
            bad = np.flatnonzero(~np.isfinite(a))
            if bad.size:
                raise DataError(f"TrunkMotion.{name}: non-finite values at {bad.size} frame(s), "
                                f"first frames {bad[:5].tolist()}; the pack model needs a complete "
                                "trunk motion (fill or cut the gap first)")
        dt = np.diff(self.t)
        if not np.all(dt > 0):
            k = int(np.flatnonzero(~(dt > 0))[0]) + 1
            raise DataError(f"TrunkMotion.t: time stamps must increase strictly (frame {k}: "
                            f"{self.t[k - 1]} -> {self.t[k]})")

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @classmethod
    def from_states(cls, states: SegmentStates, segment: str = "trunk") -> "TrunkMotion":
        """The trunk's COM acceleration, angle and angular rates from filtered kinematics."""
        if segment not in states.names:
            raise DataError(f"SegmentStates: no '{segment}' segment (have {list(states.names)})")
        i = states.index(segment)
        valid = np.asarray(states.valid, dtype=bool)
        if not valid.all():
            bad = np.flatnonzero(~valid)
            raise DataError(f"SegmentStates: {bad.size} invalid frame(s) (first {bad[:5].tolist()}); "
                            "the pack model needs a complete trunk motion")
        com = np.asarray(states.com)[:, i]
        acc = np.asarray(states.com_acc)[:, i]
        return cls(t=states.t, ax=acc[:, 0], ay=acc[:, 1], theta=np.asarray(states.angle)[:, i],
                   omega=np.asarray(states.omega)[:, i], alpha=np.asarray(states.alpha)[:, i],
                   x=com[:, 0], y=com[:, 1])


# --------------------------------------------------------------------------- interpolation
def _node_fractions(substeps: int) -> np.ndarray:
    """Fractions of a frame interval where RK4 evaluates the drive: j / (2 n), j = 0..2n."""
    return np.arange(2 * substeps + 1, dtype=float) / (2 * substeps)


def _lagrange_last_interval(tn: np.ndarray, vn: np.ndarray, frac: np.ndarray) -> np.ndarray:
    """Evaluate the polynomial through nodes (tn[:, j], vn[:, j, :]) on its last interval.

    tn (K, p) node times (p = 2..4), vn (K, p, C) values; evaluated at
    tau = tn[:, -2] + frac (tn[:, -1] - tn[:, -2]).  Returns (K, M, C).  Times are taken
    relative to tn[:, -2] so the node tn[:, -1] is hit exactly (weights exactly 0/1)."""
    rel = tn - tn[:, -2:-1]
    tau = frac[None, :] * rel[:, -1:]                     # (K, M)
    p = tn.shape[1]
    out = np.zeros((tn.shape[0], frac.shape[0], vn.shape[2]))
    for i in range(p):
        w = np.ones_like(tau)
        for j in range(p):
            if j != i:
                w = w * ((tau - rel[:, j:j + 1]) / (rel[:, i:i + 1] - rel[:, j:j + 1]))
        out += w[:, :, None] * vn[:, i, None, :]
    return out


def _drive(model: PackModel, ax, ay, th, om, al):
    """Right-hand side pieces of eq. (8): r = ax cos th + ay sin th + alpha d_x - w^2 d_y
    + g sin th (d_y = ``model.d_y_unloaded``), and q = w^2 (the centripetal coefficient of u)."""
    s, c = np.sin(th), np.cos(th)
    q = om * om
    r = ax * c + ay * s + al * model.d_x - q * model.d_y_unloaded + G * s
    return r, q


def _interval_drives(model: PackModel, t: np.ndarray, ch: np.ndarray, frac: np.ndarray,
                     periodic_period: float | None = None):
    """Drive (r, q) at the RK4 nodes of every frame interval, causal cubic interpolation.

    t (N,), ch (N, 5) channels.  Non-periodic: intervals k = 1..N-1 (stencil k-3..k, shorter at
    start-up).  Periodic (cycle of N frames, period T): intervals ending at local frames 1..N
    (frame N = frame 0 one period later), stencil wrapped.  Returns r, q as (K, M) arrays."""
    n = t.shape[0]
    if periodic_period is None:
        parts = []
        for k0, k1, p in ((1, min(2, n), 2), (2, min(3, n), 3), (3, n, 4)):
            if k1 <= k0:
                continue
            ks = np.arange(k0, k1)
            idx = ks[:, None] + np.arange(-p + 1, 1)[None, :]
            parts.append(_lagrange_last_interval(t[idx], ch[idx], frac))
        vals = np.concatenate(parts, axis=0)
    else:
        T = periodic_period
        ks = np.arange(1, n + 1)
        off = np.arange(-3, 1)
        raw = ks[:, None] + off[None, :]                # local indices, may be <0 or == n
        wrap = np.floor_divide(raw, n)
        idx = raw - wrap * n
        tn = t[idx] + wrap * T
        vals = _lagrange_last_interval(tn, ch[idx], frac)
    r, q = _drive(model, vals[..., 0], vals[..., 1], vals[..., 2], vals[..., 3], vals[..., 4])
    return r, q


# --------------------------------------------------------------------------- RK4 kernel
def _make_acc(model: PackModel):
    """u'' = G^{-1}(m_p (q u - r) - S(u) - E(u - u_static) - D(u')) as a plain-float function
    (eq. 8; E the end-stop, zero inside the travel)."""
    m = model.mass
    a1, a2, a3, b1, b2, b3 = model.a1, model.a2, model.a3, model.b1, model.b2, model.b3
    M1, c2, c3 = m + model.c1, model.c2, model.c3
    ks, tr, us = model.stop_stiffness, model.travel, static_equilibrium(model)
    if a2 == a3 == b2 == b3 == c2 == c3 == 0.0:
        inv = 1.0 / M1
        if ks == 0.0:
            def acc(u, v, r, q):
                return (m * (q * u - r) - a1 * u - b1 * v) * inv
            return acc

        def acc(u, v, r, q):
            rhs = m * (q * u - r) - a1 * u - b1 * v
            w = u - us
            e = (w if w >= 0.0 else -w) - tr
            if e > 0.0:
                rhs -= ks * e * e * e if w > 0.0 else -ks * e * e * e
            return rhs * inv
        return acc
    lin_c = c2 == 0.0 and c3 == 0.0
    convex = c2 >= 0.0 and c3 >= 0.0
    inv = 1.0 / M1

    def acc(u, v, r, q):
        au = u if u >= 0.0 else -u
        av = v if v >= 0.0 else -v
        rhs = m * (q * u - r) - u * (a1 + au * (a2 + a3 * au)) - v * (b1 + av * (b2 + b3 * av))
        if ks != 0.0:
            w = u - us
            e = (w if w >= 0.0 else -w) - tr
            if e > 0.0:
                rhs -= ks * e * e * e if w > 0.0 else -ks * e * e * e
        if lin_c:
            return rhs * inv
        if convex:
            # g(y) = y (M1 + y (c2 + c3 y)) is convex on y >= 0 and g(y0) >= |rhs| at the linear
            # guess y0 = |rhs| / M1, so Newton from y0 decreases monotonically to the root.
            rr = rhs if rhs >= 0.0 else -rhs
            y = rr * inv
            for _ in range(60):
                dy = (y * (M1 + y * (c2 + c3 * y)) - rr) / (M1 + y * (2.0 * c2 + 3.0 * c3 * y))
                y -= dy
                if dy <= 1e-15 * y:
                    break
            return y if rhs >= 0.0 else -y
        return _solve_odd_cubic(rhs, M1, c2, c3)
    return acc


def _rk4_intervals(acc, u: float, v: float, R: list, Q: list, H: list, n: int, nint: int,
                   out_u: list, out_v: list, out_a: list, frame0: int = 0):
    """Advance (u, u') over ``nint`` frame intervals with ``n`` RK4 sub-steps each.

    R, Q: drive at the 2n+1 nodes of every interval, flattened (interval-major); H: sub-step of
    every interval.  Appends the state and u'' at the end of each interval to out_*."""
    m2 = 2 * n + 1
    for i in range(nint):
        h = H[i]
        hh = 0.5 * h
        h6 = h / 6.0
        base = i * m2
        for j in range(n):
            o = base + 2 * j
            r0, q0, r1, q1, r2, q2 = R[o], Q[o], R[o + 1], Q[o + 1], R[o + 2], Q[o + 2]
            k1v = acc(u, v, r0, q0)
            v2 = v + hh * k1v
            k2v = acc(u + hh * v, v2, r1, q1)
            v3 = v + hh * k2v
            k3v = acc(u + hh * v2, v3, r1, q1)
            v4 = v + h * k3v
            k4v = acc(u + h * v3, v4, r2, q2)
            u = u + h6 * (v + 2.0 * v2 + 2.0 * v3 + v4)
            v = v + h6 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        o = base + m2 - 1
        a = acc(u, v, R[o], Q[o])
        if a - a != 0.0 or u - u != 0.0:
            raise DataError(
                f"pack integration diverged at frame {frame0 + i + 1} (u = {u}, u'' = {a}); "
                f"use more substeps (now {n}) or check the trunk motion and the suspension")
        out_u.append(u)
        out_v.append(v)
        out_a.append(a)
    return u, v


# --------------------------------------------------------------------------- outputs
def _outputs(model: PackModel, ax, ay, th, om, al, u, v, a, x=None, y=None) -> dict:
    """Per-frame pack outputs from trunk motion and pack state (eqs 4, 5c, 6, 7, 9), vectorised."""
    m = model.mass
    s, c = np.sin(th), np.cos(th)
    q = om * om
    dy = model.d_y_unloaded + u
    # (4a, 4b): pack COM acceleration, pack-frame components
    xpp = ax * s - ay * c - al * dy - q * model.d_x - 2.0 * om * v
    ypp = ax * c + ay * s + al * model.d_x - q * dy + a
    F_xp = m * (xpp - G * c)                                              # (6)
    F_yp = -(_odd_cubic(u, model.a1, model.a2, model.a3) + _odd_cubic(v, model.b1, model.b2, model.b3)
             + _odd_cubic(a, model.c1, model.c2, model.c3)
             + end_stop_force(model, u - static_equilibrium(model)))        # (7) + end-stop
    M_zp = model.inertia * al                                            # (5c)
    acc = np.stack([xpp * s + ypp * c, -xpp * c + ypp * s], axis=-1)      # global
    rel = np.stack([model.d_x * s + dy * c, -model.d_x * c + dy * s], axis=-1)
    fx = -(F_xp * s + F_yp * c)                                           # (9)
    fy = F_xp * c - F_yp * s
    mz = rel[..., 0] * fy - rel[..., 1] * fx - M_zp
    com = None if x is None else rel + np.stack([x, y], axis=-1)
    flags = ((np.abs(u - static_equilibrium(model)) > model.travel) * FLAG_OUT_OF_TRAVEL
             + (F_yp < 0) * FLAG_TENSILE).astype(np.int64)
    return dict(F_xp=F_xp, F_yp=F_yp, M_zp=M_zp, acc=acc, com_rel=rel, com=com,
                force=np.stack([fx, fy], axis=-1), moment=mz, flags=flags, position=dy)


def end_stop_force(model: PackModel, u_rel):
    """End-stop E(u_rel) = k_s sign(u_rel) (|u_rel| - travel)^3 beyond the travel, 0 inside
    (module docstring; odd, C2-continuous); floats or arrays, N.  Part of the restoring force."""
    ks, tr = model.stop_stiffness, model.travel
    if isinstance(u_rel, float):
        e = abs(u_rel) - tr
        return 0.0 if (ks == 0.0 or e <= 0.0) else math.copysign(ks * e * e * e, u_rel)
    u_rel = np.asarray(u_rel, dtype=float)
    e = np.maximum(np.abs(u_rel) - tr, 0.0)
    return np.sign(u_rel) * ks * e ** 3


def flag_counts(flags) -> dict[str, int]:
    """Frames out of travel / with a tensile interface force in an array of pack flags."""
    f = np.asarray(flags, dtype=np.int64)
    return {"out_of_travel": int(np.count_nonzero(f & FLAG_OUT_OF_TRAVEL)),
            "tensile": int(np.count_nonzero(f & FLAG_TENSILE))}


@dataclass
class PackResult:
    """Batch result of ``simulate_pack``, one row per output frame.

    frame: trial frame indices of the rows; t their times.  u, ud, udd: slide, its rate and
    acceleration (m, m/s, m/s^2); u_rel = u - u_static with u_static the upright static
    equilibrium (``static_equilibrium(model)``).  F_xp, F_yp, M_zp: interface force (pack frame)
    and moment on the pack (eqs 6, 7, 5c).  com_rel (N, 2): pack COM relative to the trunk COM,
    global; com (N, 2) or None: global pack COM (needs trunk x, y); acc (N, 2): pack COM global
    acceleration (eq. 4).  wrench: the pack's load on the trunk at the trunk COM (eq. 9).
    Cycle mode: cycle = (i0, i1), converged, cycles (repeats run), change (last change of the
    cycle-start state, metres, see ``criterion``), tol.  Without a cycle: converged True,
    cycles 0, change NaN.  wrap_mismatch (cycle mode): trunk motion at frame i1 minus frame i0
    per channel (ax, ay, theta, omega, alpha), i.e. the jump the periodic wrap hides; large
    values mean the chosen frames are not one clean cycle.
    sag: static sag -u_static (m); position (N,): pack COM along the trunk axis from the trunk
    COM, d_y_unloaded + u (m); flags (N,): FLAG_OUT_OF_TRAVEL | FLAG_TENSILE per row, counted
    in counts (``flag_counts``).  lead_in_jump (``through=True`` with frames before i0): the
    lead-in integration's state at i0 minus the steady state there, (m, m/s).
    """

    frame: np.ndarray
    t: np.ndarray
    u: np.ndarray
    ud: np.ndarray
    udd: np.ndarray
    u_rel: np.ndarray
    u_static: float
    F_xp: np.ndarray
    F_yp: np.ndarray
    M_zp: np.ndarray
    com_rel: np.ndarray
    com: np.ndarray | None
    acc: np.ndarray
    wrench: BodyWrench
    theta: np.ndarray
    substeps: int
    cycle: tuple[int, int] | None = None
    converged: bool = True
    cycles: int = 0
    change: float = math.nan
    tol: float = math.nan
    criterion: str = ""
    wrap_mismatch: dict | None = None
    sag: float = math.nan
    position: np.ndarray | None = None
    flags: np.ndarray | None = None
    counts: dict = field(default_factory=dict)
    lead_in_jump: tuple[float, float] | None = None

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def strap_forces(self, geometry: "StrapGeometry | PackModel") -> "StrapForces":
        """``strap_forces(self.wrench, self.theta, geometry)``."""
        return strap_forces(self.wrench, self.theta, geometry)


@dataclass
class PackSample:
    """Streaming result of ``PackIntegrator.step`` for one frame (fields as in PackResult)."""

    frame: int
    t: float
    u: float
    ud: float
    udd: float
    u_rel: float
    F_xp: float
    F_yp: float
    M_zp: float
    com_rel: np.ndarray
    com: np.ndarray | None
    acc: np.ndarray
    wrench: BodyWrench     # N = 1 arrays
    sag: float = math.nan
    position: float = math.nan
    flags: int = 0


def _check_substeps(substeps) -> int:
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise ConfigError(f"substeps: expected an integer >= 1, got {substeps!r}")
    return int(substeps)


def _check_step_size(model: PackModel, H, substeps: int) -> None:
    """Refuse sub-steps beyond RK4's stability for the linearised suspension (w_n h > 2)."""
    wn = math.sqrt(model.a1 / (model.mass + model.c1))
    hmax = float(max(H)) if type(H) is list else float(np.max(H))
    if wn * hmax > 2.0:
        raise ConfigError(
            f"substeps = {substeps}: sub-step {hmax:.4g} s is too long for the suspension "
            f"(w_n h = {wn * hmax:.3g} > 2, RK4 unstable/inaccurate); use substeps >= "
            f"{math.ceil(substeps * wn * hmax / 0.5)}")


def _initial_state(model: PackModel, start: str, theta0: float) -> tuple[float, float]:
    if start == "rest":
        return 0.0, 0.0
    if start == "static":
        return static_equilibrium(model, theta0), 0.0
    raise ConfigError(f"start: expected 'rest' (u = u' = 0, the paper's) or 'static', got {start!r}")


@dataclass(frozen=True)
class PackParams:
    """Parameters of the pack stage (core/stages.py protocol), validated, defaults held here:
    the model (eqs 4-9), RK4 sub-steps per frame interval and the initial state (``start``:
    "rest" u = u' = 0 as in the paper, or "static": upright-at-rest equilibrium)."""

    model: PackModel
    substeps: int = 4
    start: str = "rest"

    def __post_init__(self) -> None:
        if not isinstance(self.model, PackModel):
            raise ConfigError(f"PackIntegrator: model must be a PackModel, got "
                              f"{type(self.model).__name__}")
        object.__setattr__(self, "substeps", _check_substeps(self.substeps))
        _initial_state(self.model, self.start, math.pi / 2)   # validates ``start``


@dataclass(frozen=True)
class PackState:
    """State of the pack stage: the last <= 4 frames' times and trunk channels (the causal
    cubic's stencil), the pack state (u, u'), and the frame / refusal / flag counters."""

    t: tuple[float, ...] = ()
    channels: tuple[tuple[float, ...], ...] = ()
    u: float = 0.0
    ud: float = 0.0
    frames: int = 0
    rejected: int = 0
    out_of_travel: int = 0
    tensile: int = 0

    def __iter__(self):
        """Unpacks as the (u, u') pair ``PackIntegrator.state`` used to be."""
        return iter((self.u, self.ud))


@dataclass(frozen=True)
class TrunkSample:
    """One frame of trunk motion, the pack stage's input (one row of TrunkMotion): time, trunk
    COM acceleration (ax, ay), angle, angular velocity and acceleration; optional trunk COM
    position (x, y) for the pack COM's global position."""

    t: float
    ax: float
    ay: float
    theta: float
    omega: float
    alpha: float
    x: float | None = None
    y: float | None = None

    @classmethod
    def from_states(cls, states: SegmentStates, row: int = 0, segment: str = "trunk",
                    with_position: bool = False) -> "TrunkSample":
        """The trunk's motion in one row of filtered kinematics (``TrunkMotion.from_states``
        for one frame)."""
        if segment not in states.names:
            raise DataError(f"SegmentStates: no '{segment}' segment (have {list(states.names)})")
        i = states.names.index(segment)
        ax, ay = states.com_acc[row, i]
        x = y = None
        if with_position:
            x, y = (float(v) for v in states.com[row, i])
        return cls(float(states.t[row]), float(ax), float(ay), float(states.angle[row, i]),
                   float(states.omega[row, i]), float(states.alpha[row, i]), x, y)


class PackIntegrator:
    """Streaming pack dynamics, the pack stage (core/stages.py): one ``step`` per mocap frame
    (eqs 4-9), RK4 with ``substeps`` sub-steps per frame interval on the causal cubic
    interpolant of the trunk motion (module docstring).  The first frame sets the initial state
    (``start='rest'``: u = u' = 0 as in the paper; ``'static'``: upright-at-rest equilibrium for
    that frame's trunk angle).

    ``step(TrunkSample)`` (or the older ``step(t, ax, ay, theta, omega, alpha, x, y)``) ->
    PackSample; ``flush()`` -> [] (nothing is held back); ``params`` (PackParams), ``state``
    (PackState) and ``from_state(params, state)`` as the protocol says.

    A frame with non-finite values or a time not after the previous frame is refused with a
    DataError and counted in ``rejected``; the state and history are left untouched, so the next
    good frame continues as if the bad one had never arrived (its interval spans the gap).
    """

    def __init__(self, model: PackModel, substeps: int = 4, start: str = "rest") -> None:
        self.params = PackParams(model, substeps, start)
        self.model = model
        self.substeps = self.params.substeps
        self.start = start
        self._acc = _make_acc(model)
        self._frac = _node_fractions(self.substeps)
        self._frac_l = self._frac.tolist()
        self.u_static = static_equilibrium(model)
        self.reset()

    @classmethod
    def from_params(cls, params: PackParams) -> "PackIntegrator":
        return cls(params.model, params.substeps, params.start)

    @classmethod
    def from_state(cls, params: PackParams, state: PackState) -> "PackIntegrator":
        """A fresh integrator continuing from ``state`` (same outputs as never stopping)."""
        it = cls.from_params(params)
        if not isinstance(state, PackState):
            raise ConfigError(f"PackIntegrator.from_state: expected a PackState, got {state!r}")
        it._t = list(state.t)
        it._ch = [tuple(c) for c in state.channels]
        it._u, it._v = float(state.u), float(state.ud)
        it.frames, it.rejected = int(state.frames), int(state.rejected)
        it.out_of_travel, it.tensile = int(state.out_of_travel), int(state.tensile)
        return it

    @property
    def state(self) -> PackState:
        """A snapshot of the stage's state (PackState; ``u, ud = state`` still unpacks)."""
        return PackState(tuple(self._t), tuple(tuple(c) for c in self._ch), self._u, self._v,
                         self.frames, self.rejected, self.out_of_travel, self.tensile)

    def flush(self) -> list:
        """Nothing is held back: every step answers its own frame."""
        return []

    def reset(self) -> None:
        """Forget the history and state (next step is a first frame)."""
        self._t: list[float] = []
        self._ch: list[tuple[float, ...]] = []
        self._u = 0.0
        self._v = 0.0
        self.frames = 0
        self.rejected = 0
        self.out_of_travel = 0      # frames with |u_rel| > travel (FLAG_OUT_OF_TRAVEL)
        self.tensile = 0            # frames with F_yp < 0 (FLAG_TENSILE)

    def set_state(self, u: float, ud: float) -> None:
        """Replace the current (u, u') after at least one frame (e.g. with the steady cycle's
        state at that frame); the next step integrates from it.  The trunk-motion history is
        kept, so the interpolant stays the causal cubic of the frames."""
        if not self._t:
            raise ConfigError("PackIntegrator.set_state: no frame yet; the first frame's state "
                              "comes from ``start``")
        u, ud = float(u), float(ud)
        if not (math.isfinite(u) and math.isfinite(ud)):
            raise DataError(f"PackIntegrator.set_state: non-finite state ({u}, {ud})")
        self._u, self._v = u, ud

    def step(self, t, ax: float | None = None, ay: float | None = None,
             theta: float | None = None, omega: float | None = None, alpha: float | None = None,
             x: float | None = None, y: float | None = None) -> PackSample:
        """Advance to the frame of a TrunkSample (or to time t given that frame's trunk motion
        as scalars); returns the frame's outputs."""
        if isinstance(t, TrunkSample):
            t, ax, ay, theta, omega, alpha, x, y = (t.t, t.ax, t.ay, t.theta, t.omega, t.alpha,
                                                    t.x, t.y)
        vals = (t, ax, ay, theta, omega, alpha)
        try:
            fv = tuple(float(z) for z in vals)
            fx = None if x is None else (float(x), float(y))
        except (TypeError, ValueError) as e:
            self.rejected += 1
            raise DataError(f"PackIntegrator.step frame {self.frames} (t = {t!r}): non-numeric input: {e}") from None
        bad = [nm for nm, z in zip(("t",) + _CHANNELS, fv) if not math.isfinite(z)]
        if fx is not None:
            bad += [nm for nm, z in zip(("x", "y"), fx) if not math.isfinite(z)]
        if bad:
            self.rejected += 1
            raise DataError(f"PackIntegrator.step frame {self.frames} (t = {t!r}): non-finite "
                            f"{bad}; frame refused (rejected so far: {self.rejected}), state kept")
        if self._t and not fv[0] > self._t[-1]:
            self.rejected += 1
            raise DataError(f"PackIntegrator.step frame {self.frames}: t = {fv[0]} is not after "
                            f"the previous frame's t = {self._t[-1]}; frame refused")
        model = self.model
        if not self._t:
            self._u, self._v = _initial_state(model, self.start, fv[3])
            r0, q0 = _drive(model, fv[1], fv[2], fv[3], fv[4], fv[5])
            a = self._acc(self._u, self._v, float(r0), float(q0))
        else:
            tn = self._t[-3:] + [fv[0]]
            H = [(tn[-1] - tn[-2]) / self.substeps]
            _check_step_size(model, H, self.substeps)
            R, Q = _interval_drives_1(model, tn, self._ch[-3:] + [fv[1:]], self._frac_l)
            ou, ov, oa = [], [], []
            self._u, self._v = _rk4_intervals(self._acc, self._u, self._v, R, Q, H, self.substeps,
                                              1, ou, ov, oa, frame0=self.frames - 1)
            a = oa[0]
        self._t.append(fv[0])
        self._ch.append(fv[1:])
        if len(self._t) > 4:
            del self._t[0], self._ch[0]
        k = self.frames
        self.frames += 1
        o = _outputs_1(model, self.u_static, *fv[1:], self._u, self._v, a, fx)
        flags = o[-1]
        self.out_of_travel += flags & 1
        self.tensile += (flags & 2) >> 1
        F_xp, F_yp, M_zp, acc, rel, com, force, mz, position = o[:-1]
        return PackSample(frame=k, t=fv[0], u=self._u, ud=self._v, udd=a,
                          u_rel=self._u - self.u_static, F_xp=F_xp, F_yp=F_yp, M_zp=M_zp,
                          com_rel=np.array(rel), com=None if com is None else np.array(com),
                          acc=np.array(acc),
                          wrench=BodyWrench(segment="trunk", force=np.array([force]),
                                            moment=np.array([mz])),
                          sag=-self.u_static, position=position, flags=flags)


def _interval_drives_1(model: PackModel, tn: list, ch: list, frac: list):
    """One interval's node drives on plain floats (the streaming step's form): the causal
    Lagrange polynomial through the last <= 4 frames (tn, ch rows of the 5 channels) evaluated
    at the RK4 nodes of its last interval, then the drive (r, q) of eq. (8) there; the same
    operations in the same order as ``_lagrange_last_interval`` and ``_drive``."""
    p = len(tn)
    t2 = tn[-2]
    rel = [x - t2 for x in tn]
    span = rel[-1]
    dx, dyu = model.d_x, model.d_y_unloaded
    R, Q = [], []
    sin, cos = math.sin, math.cos
    if p == 4:
        # the loop below unrolled for four nodes (the steady case), with the node differences
        # computed once: the same divisions and products in the same order, the same numbers
        r0, r1, r2, r3 = rel
        d01, d02, d03 = r0 - r1, r0 - r2, r0 - r3
        d10, d12, d13 = r1 - r0, r1 - r2, r1 - r3
        d20, d21, d23 = r2 - r0, r2 - r1, r2 - r3
        d30, d31, d32 = r3 - r0, r3 - r1, r3 - r2
        c0, c1, c2, c3 = ch
        for f in frac:
            tau = f * span
            e0, e1, e2, e3 = tau - r0, tau - r1, tau - r2, tau - r3
            w0 = e1 / d01 * (e2 / d02) * (e3 / d03)
            w1 = e0 / d10 * (e2 / d12) * (e3 / d13)
            w2 = e0 / d20 * (e1 / d21) * (e3 / d23)
            w3 = e0 / d30 * (e1 / d31) * (e2 / d32)
            ax = 0.0 + w0 * c0[0] + w1 * c1[0] + w2 * c2[0] + w3 * c3[0]
            ay = 0.0 + w0 * c0[1] + w1 * c1[1] + w2 * c2[1] + w3 * c3[1]
            th = 0.0 + w0 * c0[2] + w1 * c1[2] + w2 * c2[2] + w3 * c3[2]
            om = 0.0 + w0 * c0[3] + w1 * c1[3] + w2 * c2[3] + w3 * c3[3]
            al = 0.0 + w0 * c0[4] + w1 * c1[4] + w2 * c2[4] + w3 * c3[4]
            sn, cs = sin(th), cos(th)
            q = om * om
            R.append(ax * cs + ay * sn + al * dx - q * dyu + G * sn)
            Q.append(q)
        return R, Q
    for f in frac:
        tau = f * span
        ws = []
        for i in range(p):
            w = 1.0
            ri = rel[i]
            for j in range(p):
                if j != i:
                    w = w * ((tau - rel[j]) / (ri - rel[j]))
            ws.append(w)
        v = [0.0, 0.0, 0.0, 0.0, 0.0]
        for i in range(p):
            wi, ci = ws[i], ch[i]
            v[0] += wi * ci[0]
            v[1] += wi * ci[1]
            v[2] += wi * ci[2]
            v[3] += wi * ci[3]
            v[4] += wi * ci[4]
        ax, ay, th, om, al = v
        sn, cs = sin(th), cos(th)
        q = om * om
        R.append(ax * cs + ay * sn + al * dx - q * dyu + G * sn)
        Q.append(q)
    return R, Q


def _outputs_1(model: PackModel, u_static: float, ax, ay, th, om, al, u, v, a, xy=None):
    """``_outputs`` for one frame on plain floats (eqs 4, 5c, 6, 7, 9; same order of
    operations): (F_xp, F_yp, M_zp, acc (x, y), com_rel (x, y), com (x, y) or None,
    force (x, y), moment, position, flags)."""
    m = model.mass
    s, c = math.sin(th), math.cos(th)
    q = om * om
    dy = model.d_y_unloaded + u
    d_x = model.d_x
    xpp = ax * s - ay * c - al * dy - q * d_x - 2.0 * om * v
    ypp = ax * c + ay * s + al * d_x - q * dy + a
    F_xp = m * (xpp - G * c)
    F_yp = -(_odd_cubic(u, model.a1, model.a2, model.a3) + _odd_cubic(v, model.b1, model.b2, model.b3)
             + _odd_cubic(a, model.c1, model.c2, model.c3)
             + end_stop_force(model, u - u_static))
    M_zp = model.inertia * al
    acc = (xpp * s + ypp * c, -xpp * c + ypp * s)
    rel = (d_x * s + dy * c, -d_x * c + dy * s)
    fx = -(F_xp * s + F_yp * c)
    fy = F_xp * c - F_yp * s
    mz = rel[0] * fy - rel[1] * fx - M_zp
    com = None if xy is None else (rel[0] + xy[0], rel[1] + xy[1])
    flags = (1 if abs(u - u_static) > model.travel else 0) + (2 if F_yp < 0 else 0)
    return F_xp, F_yp, M_zp, acc, rel, com, (fx, fy), mz, dy, flags


def _channels(trunk: TrunkMotion) -> np.ndarray:
    return np.stack([trunk.ax, trunk.ay, trunk.theta, trunk.omega, trunk.alpha], axis=1)


CRITERION = ("max(|du|, |du'| T / 2pi) between the pack state at the start of consecutive "
             "repeats of the cycle (T = cycle period), metres")


def simulate_pack(trunk: TrunkMotion, model: PackModel, substeps: int = 4,
                  cycle: tuple[int, int] | None = None, tol: float = 1e-6, max_cycles: int = 200,
                  start: str = "rest", through: bool = False,
                  initial: tuple[float, float] | None = None) -> PackResult:
    """Pack dynamics over a trial (eqs 4-9): RK4 of eq. (8) on the causal cubic interpolant.

    Without ``cycle``: integrates the whole trial from ``start`` (u(0) = u'(0) = 0 by default);
    identical to looping ``PackIntegrator.step`` over the frames.  With ``cycle = (i0, i1)``:
    frames i0..i1-1 are one gait cycle and frame i1 the next cycle's first frame (period
    T = t[i1] - t[i0]); the cycle is repeated (periodic wrap: frame i0's motion stands in for
    frame i1's) until the state at the cycle start changes by less than ``tol`` (see
    ``CRITERION``) between repeats, at most ``max_cycles`` times; the result holds the last
    (steady) repeat for frames i0..i1-1.  If not converged, ``converged`` is False and a
    RuntimeWarning is issued.

    ``through=True`` (with a cycle): the steady cycle only initialises the pack, which is then
    integrated through every frame of the trial on the real trunk motion: forward from the
    steady state at frame i1 through frames i1..N-1 (later cycles of any length: one continuous
    integration, no periodic reuse; continuous at i1 and at every later cycle boundary).  The
    lead-in frames 0..i0-1 (before the first complete cycle, outside every MEE cycle) are
    integrated forward from the steady cycle's state at frame 0's phase; where they meet the
    steady cycle at i0 the state may jump, by ``lead_in_jump``.  (Integrating backward from i0
    instead is ill-conditioned: the damping amplifies any mismatch by exp(zeta w_n t), metres
    after one cycle.)  Rows i0..i1-1 remain the steady cycle, so rows = all N frames.
    ``initial`` = (u, u') overrides ``start`` (without a cycle).
    """
    if not isinstance(trunk, TrunkMotion):
        raise DataError(f"simulate_pack: trunk must be a TrunkMotion, got {type(trunk).__name__}")
    if not isinstance(model, PackModel):
        raise ConfigError(f"simulate_pack: model must be a PackModel, got {type(model).__name__}")
    n = _check_substeps(substeps)
    acc = _make_acc(model)
    frac = _node_fractions(n)
    ch = _channels(trunk)
    t = trunk.t
    u_static = static_equilibrium(model)
    ou: list = []
    ov: list = []
    oa: list = []
    if cycle is None:
        N = len(trunk)
        H = (np.diff(t) / n)
        _check_step_size(model, H, n)
        R, Q = _interval_drives(model, t, ch, frac)
        u0, v0 = _initial_state(model, start, float(ch[0, 2])) if initial is None else \
            (float(initial[0]), float(initial[1]))
        r0, q0 = _drive(model, *ch[0])
        ou.append(u0)
        ov.append(v0)
        oa.append(acc(u0, v0, float(r0), float(q0)))
        _rk4_intervals(acc, u0, v0, R.ravel().tolist(), Q.ravel().tolist(), H.tolist(), n, N - 1,
                       ou, ov, oa)
        rows = np.arange(N)
        lead_jump = None
        converged, cycles, change, tol_out, crit = True, 0, math.nan, math.nan, ""
        wrap = None
    else:
        try:
            i0, i1 = (int(cycle[0]), int(cycle[1]))
        except (TypeError, ValueError, IndexError):
            raise ConfigError(f"cycle: expected (i0, i1) frame indices, got {cycle!r}") from None
        if not 0 <= i0 < i1 < len(trunk) or i1 - i0 < 4:
            raise ConfigError(f"cycle = {cycle}: need 0 <= i0 < i1 < {len(trunk)} (frames of the "
                              "trial) and at least 4 frames in the cycle")
        if not (isinstance(tol, (int, float)) and tol > 0 and math.isfinite(tol)):
            raise ConfigError(f"tol: expected a finite number > 0 (metres), got {tol!r}")
        if isinstance(max_cycles, bool) or not isinstance(max_cycles, (int, np.integer)) or max_cycles < 1:
            raise ConfigError(f"max_cycles: expected an integer >= 1, got {max_cycles!r}")
        L = i1 - i0
        T = float(t[i1] - t[i0])
        tl = t[i0:i1] - t[i0]
        chl = ch[i0:i1]
        H = np.diff(np.append(tl, T)) / n
        _check_step_size(model, H, n)
        R, Q = _interval_drives(model, tl, chl, frac, periodic_period=T)
        Rl, Ql, Hl = R.ravel().tolist(), Q.ravel().tolist(), H.tolist()
        r0, q0 = _drive(model, *chl[0])
        r0, q0 = float(r0), float(q0)
        u, v = _initial_state(model, start, float(chl[0, 2]))
        scale = T / (2 * math.pi)
        converged = False
        change = math.nan
        for cycles in range(1, int(max_cycles) + 1):
            ou, ov, oa = [u], [v], [acc(u, v, r0, q0)]
            u1, v1 = _rk4_intervals(acc, u, v, Rl, Ql, Hl, n, L, ou, ov, oa, frame0=i0)
            del ou[-1], ov[-1], oa[-1]          # frame i1 = the next repeat's first frame
            change = max(abs(u1 - u), abs(v1 - v) * scale)
            u, v = u1, v1
            if change < tol:
                converged = True
                break
        if not converged:
            warnings.warn(f"simulate_pack: cycle {cycle} not steady after {max_cycles} repeats "
                          f"(change {change:.3g} m >= tol {tol:g}); result flagged converged=False",
                          RuntimeWarning, stacklevel=2)
        rows = np.arange(i0, i1)
        lead_jump = None
        if through:
            ou, ov, oa, lead_jump = _through(model, acc, t, ch, frac, n, i0, i1, (ou, ov, oa),
                                             (u, v))
            rows = np.arange(len(trunk))
        tol_out, crit = float(tol), CRITERION
        wrap = {nm: float(ch[i1, j] - ch[i0, j]) for j, nm in enumerate(_CHANNELS)}
    u_a, v_a, a_a = np.array(ou), np.array(ov), np.array(oa)
    x = None if trunk.x is None else trunk.x[rows]
    y = None if trunk.y is None else trunk.y[rows]
    o = _outputs(model, *(ch[rows].T), u_a, v_a, a_a, x, y)
    return PackResult(
        frame=rows, t=t[rows], u=u_a, ud=v_a, udd=a_a, u_rel=u_a - u_static, u_static=u_static,
        F_xp=o["F_xp"], F_yp=o["F_yp"], M_zp=o["M_zp"], com_rel=o["com_rel"], com=o["com"],
        acc=o["acc"], wrench=BodyWrench(segment="trunk", force=o["force"], moment=o["moment"]),
        theta=trunk.theta[rows].copy(), substeps=n, cycle=None if cycle is None else (i0, i1),
        converged=converged, cycles=cycles if cycle is not None else 0, change=change,
        tol=tol_out, criterion=crit, wrap_mismatch=wrap, sag=-u_static,
        position=o["position"], flags=o["flags"], counts=flag_counts(o["flags"]),
        lead_in_jump=lead_jump)


def _through(model, acc, t, ch, frac, n, i0, i1, steady, end_state):
    """Rows 0..N-1 around a steady cycle (``simulate_pack(through=True)``): the lead-in frames
    0..i0-1 integrated forward from the steady cycle's state at frame 0's phase, the steady rows
    i0..i1-1, then forward from ``end_state`` (the steady state at i1) over frames i1..N-1, all on
    the real frames' causal cubic interpolant.  Returns (u, u', u'') lists and the lead-in's
    mismatch (du, du') with the steady state at i0."""
    su, sv, sa = steady
    N = t.shape[0]
    L = i1 - i0
    R, Q = _interval_drives(model, t, ch, frac)        # interval j: frame j -> j + 1
    H = np.diff(t) / n
    _check_step_size(model, H, n)
    fu, fv, fa = [], [], []
    if i1 <= N - 1:
        u, v = end_state
        r1, q1 = _drive(model, *ch[i1])
        fu, fv, fa = [u], [v], [acc(u, v, float(r1), float(q1))]
        if i1 < N - 1:
            _rk4_intervals(acc, u, v, R[i1:].ravel().tolist(), Q[i1:].ravel().tolist(),
                           H[i1:].tolist(), n, N - 1 - i1, fu, fv, fa, frame0=i1)
    bu, bv, ba = [], [], []
    jump = (0.0, 0.0)
    if i0 > 0:
        j = (0 - i0) % L                              # steady row at frame 0's phase
        u, v = su[j], sv[j]
        r0, q0 = _drive(model, *ch[0])
        bu, bv, ba = [u], [v], [acc(u, v, float(r0), float(q0))]
        ue, ve = _rk4_intervals(acc, u, v, R[:i0].ravel().tolist(), Q[:i0].ravel().tolist(),
                                H[:i0].tolist(), n, i0, bu, bv, ba, frame0=0)
        jump = (ue - su[0], ve - sv[0])
        del bu[-1], bv[-1], ba[-1]                    # frame i0 is the steady cycle's
    return bu + list(su) + fu, bv + list(sv) + fv, ba + list(sa) + fa, jump


# --------------------------------------------------------------------------- strap forces
SUPPORTS: tuple[str, str] = ("shoulder", "hip")


@dataclass
class StrapForces:
    """Forces of the two pack supports ON THE TRUNK, order ``SUPPORTS`` = (shoulder, hip).

    normal (N, 2): component along x_p (from the pack towards the trunk: positive = the support
    pushes the trunk forward, negative = pulls it back towards the pack); tangential (N, 2):
    component along y_p (waist -> neck; negative = pulls the trunk down).  force (N, 2, 2):
    the same as global vectors; position (N, 2, 2): support points relative to the trunk COM,
    global.  Their sum and moment about the trunk COM equal the resultant wrench.
    """

    normal: np.ndarray
    tangential: np.ndarray
    force: np.ndarray
    position: np.ndarray


def strap_forces(wrench: BodyWrench, theta, geometry: "StrapGeometry | PackModel") -> StrapForces:
    """Split the pack's wrench on the trunk (eq. 9, at the trunk COM, global) into shoulder-strap
    and hip-belt forces (statics model).

    Supports on the trunk axis at s_s = shoulder_y and s_h = hip_y (along y_p from the trunk COM).
    Tangential load F_t = F . y_p: hip T_h = beta F_t, shoulder T_s = (1 - beta) F_t
    (beta = hip_tangential_share); forces along the axis through axis points have no moment.
    Normal load F_n = F . x_p and moment M (about +Z; y_p x x_p = -1, so a normal force N at s
    has moment -s N):  N_s + N_h = F_n,  -(s_s N_s + s_h N_h) = M, hence
    N_s = -(M + s_h F_n) / (s_s - s_h),  N_h = (M + s_s F_n) / (s_s - s_h).
    """
    g = geometry.straps if isinstance(geometry, PackModel) else geometry
    if not isinstance(g, StrapGeometry):
        raise ConfigError(f"strap_forces: geometry must be a StrapGeometry or PackModel, got {type(geometry).__name__}")
    F = np.asarray(wrench.force, dtype=float).reshape(-1, 2)
    M = np.asarray(wrench.moment, dtype=float).reshape(-1)
    th = np.asarray(theta, dtype=float).reshape(-1)
    if F.shape[0] == M.shape[0] == th.shape[0] == 1:
        return _strap_forces_1(g, *F[0].tolist(), float(M[0]), float(th[0]))
    if not (F.shape[0] == M.shape[0] == th.shape[0]):
        raise DataError(f"strap_forces: {F.shape[0]} forces, {M.shape[0]} moments, {th.shape[0]} "
                        "angles; expected one of each per frame")
    s, c = np.sin(th), np.cos(th)
    xp = np.stack([s, -c], axis=-1)
    yp = np.stack([c, s], axis=-1)
    Fn = np.einsum("ij,ij->i", F, xp)
    Ft = np.einsum("ij,ij->i", F, yp)
    beta = g.hip_tangential_share
    span = g.shoulder_y - g.hip_y
    Ns = -(M + g.hip_y * Fn) / span
    Nh = (M + g.shoulder_y * Fn) / span
    normal = np.stack([Ns, Nh], axis=-1)
    tang = np.stack([(1.0 - beta) * Ft, beta * Ft], axis=-1)
    force = normal[..., None] * xp[:, None, :] + tang[..., None] * yp[:, None, :]
    pos = np.array([g.shoulder_y, g.hip_y])[None, :, None] * yp[:, None, :]
    return StrapForces(normal=normal, tangential=tang, force=force, position=pos)


def _strap_forces_1(g: StrapGeometry, fx: float, fy: float, M: float, th: float) -> StrapForces:
    """``strap_forces`` for one frame on plain floats (the streaming form; same equations)."""
    s, c = math.sin(th), math.cos(th)
    Fn = fx * s + fy * -c
    Ft = fx * c + fy * s
    beta = g.hip_tangential_share
    span = g.shoulder_y - g.hip_y
    Ns = -(M + g.hip_y * Fn) / span
    Nh = (M + g.shoulder_y * Fn) / span
    Ts, Th = (1.0 - beta) * Ft, beta * Ft
    return StrapForces(
        normal=np.array([[Ns, Nh]]), tangential=np.array([[Ts, Th]]),
        force=np.array([[[Ns * s + Ts * c, Ns * -c + Ts * s],
                         [Nh * s + Th * c, Nh * -c + Th * s]]]),
        position=np.array([[[g.shoulder_y * c, g.shoulder_y * s],
                            [g.hip_y * c, g.hip_y * s]]]))


def pack_frame(integrator: "PackIntegrator", states: SegmentStates, row: int = 0,
               with_position: bool = False) -> tuple["PackSample", StrapForces]:
    """The pack stage on one row of filtered kinematics: the trunk's motion
    (``TrunkSample.from_states``) -> ``integrator.step`` (eqs 4-9) -> ``strap_forces`` of its
    wrench.  What ``StreamingPipeline`` and the pack node do per frame, in one place;
    ``with_position`` adds the trunk COM (for the pack COM's global position)."""
    trunk = TrunkSample.from_states(states, row, with_position=with_position)
    sample = integrator.step(trunk)
    return sample, strap_forces(sample.wrench, np.array([trunk.theta]), integrator.model)


__all__ = [
    "pack_frame",
    "G", "DEFAULT_K0", "PackModel", "static_slide", "PackParams", "PackState", "TrunkSample", "StrapGeometry", "TrunkMotion", "PackIntegrator",
    "PackSample", "PackResult", "simulate_pack", "static_equilibrium", "strap_forces",
    "StrapForces", "SUPPORTS", "CRITERION", "POSITIONS", "FLAG_OUT_OF_TRAVEL", "FLAG_TENSILE",
    "end_stop_force", "flag_counts",
]
