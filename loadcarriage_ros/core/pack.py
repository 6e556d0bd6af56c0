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
from ._jit import kernel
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


@kernel
def _solve_odd_cubic(r, p1, p2, p3):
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
        return _solve_odd_cubic(-float(target), float(a1), float(a2), float(a3))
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
        return cls(*_trunk_row(states, row, segment, with_position))


def _trunk_row(states: SegmentStates, row: int, segment: str = "trunk",
               with_position: bool = False) -> tuple:
    """(t, ax, ay, theta, omega, alpha, x, y) of one segment in one row of filtered kinematics,
    plain floats (x = y = None without ``with_position``): ``TrunkSample.from_states``'s fields."""
    try:
        i = states.names.index(segment)
    except ValueError:
        raise DataError(f"SegmentStates: no '{segment}' segment (have {list(states.names)})") \
            from None
    ax, ay = states.com_acc[row, i].tolist()
    x = y = None
    if with_position:
        x, y = states.com[row, i].tolist()
    return (float(states.t[row]), ax, ay, float(states.angle[row, i]),
            float(states.omega[row, i]), float(states.alpha[row, i]), x, y)


# --------------------------------------------------------------------------- compiled kernels
# The pack's per-frame work, written once as loops over floats and arrays (core/_jit.py: numba
# when available, plain Python otherwise) and shared by simulate_pack (batch) and
# PackIntegrator.step (streaming), so both run the same arithmetic on the same numbers.
#
# The suspension enters as a flat float array built once from a PackModel (``_kernel_params``);
# its slots:
_P_M, _P_A1, _P_A2, _P_A3, _P_B1, _P_B2, _P_B3, _P_C1, _P_C2, _P_C3 = range(10)
_P_M1 = 10      #: m_p + c1, the linear coefficient of G(u'') (eq. 8's left side)
_P_INV = 11     #: 1 / (m_p + c1)
_P_KS = 12      #: end-stop stiffness k_s (N/m^3), 0 = no stop
_P_TR = 13      #: travel (m)
_P_US = 14      #: upright static equilibrium u_static (m)
_P_DX = 15      #: d_x (m)
_P_DYU = 16     #: d_y of the unloaded spring (m), ``PackModel.d_y_unloaded``
_P_I = 17       #: pack inertia I_p (kg m^2)
_P_KIND = 18    #: 0 linear without stop, 1 linear with end-stop, 2 nonlinear terms present
_P_LINC = 19    #: 1 when c2 = c3 = 0 (G(u'') linear: closed form)
_P_CONVEX = 20  #: 1 when c2 >= 0 and c3 >= 0 (monotone Newton from the linear guess)
_NPAR = 21
#: Slots of one output row (``_output_row``): the state, eq. 6/7/5c forces, eq. 4 acceleration,
#: the pack COM relative to the trunk COM and global, eq. 9's wrench, position, flags.
_O_U, _O_V, _O_A, _O_FXP, _O_FYP, _O_MZP, _O_ACCX, _O_ACCY, _O_RELX, _O_RELY, _O_COMX, \
    _O_COMY, _O_FX, _O_FY, _O_MZ, _O_POS, _O_FLAGS = range(17)
_NOUT = 17


def _kernel_params(model: PackModel) -> np.ndarray:
    """The model's constants as the flat array the kernels read (slots ``_P_*`` above)."""
    p = np.zeros(_NPAR)
    p[:10] = (model.mass, model.a1, model.a2, model.a3, model.b1, model.b2, model.b3,
              model.c1, model.c2, model.c3)
    p[_P_M1] = model.mass + model.c1
    p[_P_INV] = 1.0 / p[_P_M1]
    p[_P_KS], p[_P_TR] = model.stop_stiffness, model.travel
    p[_P_US] = static_equilibrium(model)
    p[_P_DX], p[_P_DYU], p[_P_I] = model.d_x, model.d_y_unloaded, model.inertia
    linear = model.a2 == model.a3 == model.b2 == model.b3 == model.c2 == model.c3 == 0.0
    p[_P_KIND] = (0.0 if model.stop_stiffness == 0.0 else 1.0) if linear else 2.0
    p[_P_LINC] = 1.0 if model.c2 == 0.0 and model.c3 == 0.0 else 0.0
    p[_P_CONVEX] = 1.0 if model.c2 >= 0.0 and model.c3 >= 0.0 else 0.0
    return p


@kernel
def _acc(par, u, v, r, q):
    """u'' = G^{-1}(m_p (q u - r) - S(u) - E(u - u_static) - D(u')) (eq. 8; E the end-stop,
    zero inside the travel; G(u'') = (m_p + c1) u'' + c2 sign(u'') u''^2 + c3 u''^3)."""
    m = par[_P_M]
    kind = par[_P_KIND]
    if kind == 0.0:
        return (m * (q * u - r) - par[_P_A1] * u - par[_P_B1] * v) * par[_P_INV]
    if kind == 1.0:
        rhs = m * (q * u - r) - par[_P_A1] * u - par[_P_B1] * v
    else:
        au = u if u >= 0.0 else -u
        av = v if v >= 0.0 else -v
        rhs = (m * (q * u - r) - u * (par[_P_A1] + au * (par[_P_A2] + par[_P_A3] * au))
               - v * (par[_P_B1] + av * (par[_P_B2] + par[_P_B3] * av)))
    ks = par[_P_KS]
    if ks != 0.0:
        w = u - par[_P_US]
        e = (w if w >= 0.0 else -w) - par[_P_TR]
        if e > 0.0:
            rhs -= ks * e * e * e if w > 0.0 else -ks * e * e * e
    if kind == 1.0 or par[_P_LINC] == 1.0:
        return rhs * par[_P_INV]
    M1, c2, c3 = par[_P_M1], par[_P_C2], par[_P_C3]
    if par[_P_CONVEX] == 1.0:
        # g(y) = y (M1 + y (c2 + c3 y)) is convex on y >= 0 and g(y0) >= |rhs| at the linear
        # guess y0 = |rhs| / M1, so Newton from y0 decreases monotonically to the root.
        rr = rhs if rhs >= 0.0 else -rhs
        y = rr * par[_P_INV]
        for _ in range(60):
            dy = (y * (M1 + y * (c2 + c3 * y)) - rr) / (M1 + y * (2.0 * c2 + 3.0 * c3 * y))
            y -= dy
            if dy <= 1e-15 * y:
                break
        return y if rhs >= 0.0 else -y
    return _solve_odd_cubic(rhs, M1, c2, c3)


@kernel
def _frame_drive(par, ax, ay, th, om, al):
    """Right-hand side pieces of eq. (8) at one time: r = ax cos th + ay sin th + alpha d_x
    - w^2 d_y + g sin th (d_y = ``PackModel.d_y_unloaded``), and q = w^2 (the centripetal
    coefficient of u)."""
    sn, cs = math.sin(th), math.cos(th)
    q = om * om
    return ax * cs + ay * sn + al * par[_P_DX] - q * par[_P_DYU] + G * sn, q


@kernel
def _node_drive(par, t, ch, s, k, tau):
    """The drive (r, q) at time t[k-1] + tau on the interval [t[k-1], t[k]]: each of the five
    channels ch[:, 0:5] = (ax, ay, theta, omega, alpha) interpolated by the Lagrange polynomial
    through rows s..k (the causal stencil, module docstring), times taken relative to t[k-1] so
    the end node is hit exactly (weights exactly 0 / 1), then ``_frame_drive``."""
    p = k - s + 1
    t2 = t[k - 1]
    ax = ay = th = om = al = 0.0
    for i in range(p):
        ri = t[s + i] - t2
        w = 1.0
        for j in range(p):
            if j != i:
                rj = t[s + j] - t2
                w = w * ((tau - rj) / (ri - rj))
        row = s + i
        ax += w * ch[row, 0]
        ay += w * ch[row, 1]
        th += w * ch[row, 2]
        om += w * ch[row, 3]
        al += w * ch[row, 4]
    return _frame_drive(par, ax, ay, th, om, al)


@kernel
def _interval(par, t, ch, k, n, u, v):
    """Advance (u, u') over the frame interval [t[k-1], t[k]] with ``n`` classical RK4 sub-steps
    on the causal cubic (stencil rows max(0, k-3)..k; shorter at start-up); the drive is
    evaluated at the 2n + 1 nodes j / (2n) of the interval.  Returns (u, u', u'') at t[k]."""
    s = k - 3 if k >= 3 else 0
    span = t[k] - t[k - 1]
    h = span / n
    hh = 0.5 * h
    h6 = h / 6.0
    m2 = 2 * n
    r0, q0 = _node_drive(par, t, ch, s, k, 0.0 * span)
    for j in range(n):
        r1, q1 = _node_drive(par, t, ch, s, k, ((2 * j + 1) / m2) * span)
        r2, q2 = _node_drive(par, t, ch, s, k, ((2 * j + 2) / m2) * span)
        k1v = _acc(par, u, v, r0, q0)
        v2 = v + hh * k1v
        k2v = _acc(par, u + hh * v, v2, r1, q1)
        v3 = v + hh * k2v
        k3v = _acc(par, u + hh * v2, v3, r1, q1)
        v4 = v + h * k3v
        k4v = _acc(par, u + h * v3, v4, r2, q2)
        u = u + h6 * (v + 2.0 * v2 + 2.0 * v3 + v4)
        v = v + h6 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        r0, q0 = r2, q2
    return u, v, _acc(par, u, v, r0, q0)


@kernel
def _integrate(par, t, ch, k0, k1, n, u, v, out_u, out_v, out_a, o0):
    """Intervals ending at rows k0..k1-1 of (t, ch) from the state (u, u') at row k0 - 1; the
    state and u'' at the end of interval i go to out_*[o0 + i].  Returns -1, or the index i of
    the first interval whose result is not finite (its values written, the rest not)."""
    for i in range(k1 - k0):
        u, v, a = _interval(par, t, ch, k0 + i, n, u, v)
        out_u[o0 + i] = u
        out_v[o0 + i] = v
        out_a[o0 + i] = a
        if a - a != 0.0 or u - u != 0.0:
            return i
    return -1


@kernel
def _frame_acc(par, ch, row, u, v):
    """u'' at a frame itself (eq. 8 on the frame's own trunk motion): the first frame's."""
    r, q = _frame_drive(par, ch[row, 0], ch[row, 1], ch[row, 2], ch[row, 3], ch[row, 4])
    return _acc(par, u, v, r, q)


@kernel
def _output_row(par, ax, ay, th, om, al, u, v, a, x, y, out, o):
    """Per-frame pack outputs (eqs 4, 5c, 6, 7, 9) into out[o, :] (slots ``_O_*``)."""
    m = par[_P_M]
    s, c = math.sin(th), math.cos(th)
    q = om * om
    dy = par[_P_DYU] + u
    d_x = par[_P_DX]
    xpp = ax * s - ay * c - al * dy - q * d_x - 2.0 * om * v               # (4a)
    ypp = ax * c + ay * s + al * d_x - q * dy + a                          # (4b)
    F_xp = m * (xpp - G * c)                                               # (6)
    au = u if u >= 0.0 else -u
    av = v if v >= 0.0 else -v
    aa = a if a >= 0.0 else -a
    e = 0.0                                                                # end-stop E(u_rel)
    w = u - par[_P_US]
    ks = par[_P_KS]
    ex = (w if w >= 0.0 else -w) - par[_P_TR]
    if ks != 0.0 and ex > 0.0:
        e = math.copysign(ks * ex * ex * ex, w)
    F_yp = -(u * (par[_P_A1] + au * (par[_P_A2] + par[_P_A3] * au))         # (7) + end-stop
             + v * (par[_P_B1] + av * (par[_P_B2] + par[_P_B3] * av))
             + a * (par[_P_C1] + aa * (par[_P_C2] + par[_P_C3] * aa)) + e)
    M_zp = par[_P_I] * al                                                  # (5c)
    relx = d_x * s + dy * c
    rely = -d_x * c + dy * s
    fx = -(F_xp * s + F_yp * c)                                            # (9)
    fy = F_xp * c - F_yp * s
    out[o, _O_U] = u
    out[o, _O_V] = v
    out[o, _O_A] = a
    out[o, _O_FXP] = F_xp
    out[o, _O_FYP] = F_yp
    out[o, _O_MZP] = M_zp
    out[o, _O_ACCX] = xpp * s + ypp * c
    out[o, _O_ACCY] = -xpp * c + ypp * s
    out[o, _O_RELX] = relx
    out[o, _O_RELY] = rely
    out[o, _O_COMX] = relx + x
    out[o, _O_COMY] = rely + y
    out[o, _O_FX] = fx
    out[o, _O_FY] = fy
    out[o, _O_MZ] = relx * fy - rely * fx - M_zp
    out[o, _O_POS] = dy
    out[o, _O_FLAGS] = (1.0 if ex > 0.0 else 0.0) + (2.0 if F_yp < 0.0 else 0.0)


@kernel
def _outputs_rows(par, ch, rows, u, v, a, xy, out):
    """``_output_row`` for every row: trunk channels ch[rows[i]], pack state u[i], v[i], a[i],
    trunk COM xy[rows[i]] (zeros when absent)."""
    for i in range(rows.shape[0]):
        r = rows[i]
        _output_row(par, ch[r, 0], ch[r, 1], ch[r, 2], ch[r, 3], ch[r, 4], u[i], v[i], a[i],
                    xy[r, 0], xy[r, 1], out, i)


@kernel
def _put_frame(ts, chs, row, t, ax, ay, th, om, al):
    """Write one frame's time and trunk channels into row ``row`` of (ts, chs)."""
    ts[row] = t
    chs[row, 0] = ax
    chs[row, 1] = ay
    chs[row, 2] = th
    chs[row, 3] = om
    chs[row, 4] = al


@kernel
def _pack_step(par, ht, hch, nh, n, t, ax, ay, th, om, al, x, y, uv, wt, wch, out):
    """One streaming frame: the history (ht, hch: the last nh <= 4 frames' times and channels)
    and the state uv = (u, u') advanced to the new frame (t, ax, ..., al), its outputs in
    out[0, :].  The new frame's interval uses the last <= 3 history rows and the new one
    (copied to the work buffers wt, wch), the very stencil ``simulate_pack`` uses.  Returns the
    new history length, or -1 when the integration diverged (nothing changed but ``out``)."""
    u = uv[0]
    v = uv[1]
    if nh == 0:
        r, q = _frame_drive(par, ax, ay, th, om, al)
        a = _acc(par, u, v, r, q)
    else:
        keep = nh if nh < 3 else 3
        for i in range(keep):
            src = nh - keep + i
            wt[i] = ht[src]
            for c in range(5):
                wch[i, c] = hch[src, c]
        _put_frame(wt, wch, keep, t, ax, ay, th, om, al)
        u, v, a = _interval(par, wt, wch, keep, n, u, v)
        if a - a != 0.0 or u - u != 0.0:
            out[0, _O_U] = u
            out[0, _O_A] = a
            return -1
    if nh == 4:
        for i in range(3):
            ht[i] = ht[i + 1]
            for c in range(5):
                hch[i, c] = hch[i + 1, c]
        nh = 3
    _put_frame(ht, hch, nh, t, ax, ay, th, om, al)
    uv[0] = u
    uv[1] = v
    _output_row(par, ax, ay, th, om, al, u, v, a, x, y, out, 0)
    return nh + 1


def _diverged(frame: int, u: float, a: float, n: int) -> DataError:
    return DataError(f"pack integration diverged at frame {frame} (u = {u}, u'' = {a}); use more "
                     f"substeps (now {n}) or check the trunk motion and the suspension")


def _run(par, t, ch, k0: int, k1: int, n: int, u: float, v: float, frame_of_row: int = 0):
    """(u, u', u'') arrays: the state (u, v) at row k0 - 1 and its integration over the intervals
    ending at rows k0..k1-1 (``_integrate``); DataError naming the frame (row + frame_of_row)
    where it diverged."""
    m = k1 - k0 + 1
    ou, ov, oa = np.empty(m), np.empty(m), np.empty(m)
    ou[0], ov[0] = u, v
    oa[0] = _frame_acc(par, ch, k0 - 1, u, v)
    bad = _integrate(par, t, ch, k0, k1, n, u, v, ou, ov, oa, 1)
    if bad >= 0:
        raise _diverged(k0 + bad + frame_of_row, ou[bad + 1], oa[bad + 1], n)
    return ou, ov, oa


def _outputs(par, ch, rows, u, v, a, xy=None) -> dict:
    """Per-frame pack outputs of ``rows`` (eqs 4, 5c, 6, 7, 9; ``_output_row``) as arrays."""
    out = np.empty((rows.shape[0], _NOUT))
    _outputs_rows(par, ch, rows, u, v, a, np.zeros((ch.shape[0], 2)) if xy is None else xy, out)
    return dict(F_xp=out[:, _O_FXP], F_yp=out[:, _O_FYP], M_zp=out[:, _O_MZP],
                acc=out[:, _O_ACCX:_O_ACCY + 1], com_rel=out[:, _O_RELX:_O_RELY + 1],
                com=None if xy is None else out[:, _O_COMX:_O_COMY + 1],
                force=out[:, _O_FX:_O_FY + 1], moment=out[:, _O_MZ],
                flags=out[:, _O_FLAGS].astype(np.int64), position=out[:, _O_POS])

class PackIntegrator:
    """Streaming pack dynamics, the pack stage (core/stages.py): one ``step`` per mocap frame
    (eqs 4-9), RK4 with ``substeps`` sub-steps per frame interval on the causal cubic
    interpolant of the trunk motion (module docstring).  The first frame sets the initial state
    (``start='rest'``: u = u' = 0 as in the paper; ``'static'``: upright-at-rest equilibrium for
    that frame's trunk angle).

    ``step(TrunkSample)`` (or the older ``step(t, ax, ay, theta, omega, alpha, x, y)``) ->
    PackSample; ``flush()`` -> [] (nothing is held back); ``params`` (PackParams), ``state``
    (PackState) and ``from_state(params, state)`` as the protocol says.  The frame's work is
    one call of the compiled kernel ``_pack_step`` (the interval integration ``simulate_pack``
    runs, then the outputs), compiled at construction.

    A frame with non-finite values or a time not after the previous frame is refused with a
    DataError and counted in ``rejected``; the state and history are left untouched, so the next
    good frame continues as if the bad one had never arrived (its interval spans the gap).
    """

    def __init__(self, model: PackModel, substeps: int = 4, start: str = "rest") -> None:
        self.params = PackParams(model, substeps, start)
        self.substeps = self.params.substeps
        self.start = start
        self._set_model(model)
        self.reset()
        self._warm()

    def _set_model(self, model: PackModel) -> None:
        self.model = model
        self._par = _kernel_params(model)
        self.u_static = float(self._par[_P_US])
        self._wn = math.sqrt(model.a1 / (model.mass + model.c1))

    def _warm(self) -> None:
        """Compile (or load from numba's cache) the step kernel on dummy buffers of the real
        dtypes, so that the first live frame does not wait for the compiler."""
        ht, hch, uv = np.zeros(4), np.zeros((4, 5)), np.zeros(2)
        out = np.empty((1, _NOUT))
        nh = 0
        for k in range(2):
            nh = _pack_step(self._par, ht, hch, nh, self.substeps, 0.01 * k, 0.0, 0.0,
                            math.pi / 2, 0.0, 0.0, 0.0, 0.0, uv, self._wt, self._wch, out)

    @classmethod
    def from_params(cls, params: PackParams) -> "PackIntegrator":
        return cls(params.model, params.substeps, params.start)

    @classmethod
    def from_state(cls, params: PackParams, state: PackState) -> "PackIntegrator":
        """A fresh integrator continuing from ``state`` (same outputs as never stopping)."""
        it = cls.from_params(params)
        if not isinstance(state, PackState):
            raise ConfigError(f"PackIntegrator.from_state: expected a PackState, got {state!r}")
        nh = len(state.t)
        if nh > 4 or len(state.channels) != nh:
            raise ConfigError(f"PackIntegrator.from_state: {nh} times and "
                              f"{len(state.channels)} channel rows, expected the same <= 4")
        it._nh = nh
        if nh:
            it._t[:nh] = state.t
            it._ch[:nh] = state.channels
        it._uv[:] = (float(state.u), float(state.ud))
        it.frames, it.rejected = int(state.frames), int(state.rejected)
        it.out_of_travel, it.tensile = int(state.out_of_travel), int(state.tensile)
        return it

    @property
    def state(self) -> PackState:
        """A snapshot of the stage's state (PackState; ``u, ud = state`` still unpacks)."""
        nh = self._nh
        return PackState(tuple(self._t[:nh].tolist()),
                         tuple(tuple(c) for c in self._ch[:nh].tolist()),
                         float(self._uv[0]), float(self._uv[1]),
                         self.frames, self.rejected, self.out_of_travel, self.tensile)

    def flush(self) -> list:
        """Nothing is held back: every step answers its own frame."""
        return []

    def reset(self) -> None:
        """Forget the history and state (next step is a first frame)."""
        self._t = np.zeros(4)                 # the last <= 4 frames' times (first _nh rows)
        self._ch = np.zeros((4, 5))           # and their trunk channels (ax, ay, th, w, alpha)
        self._nh = 0
        self._uv = np.zeros(2)                # (u, u')
        self._wt = np.zeros(4)                # the kernel's stencil buffers
        self._wch = np.zeros((4, 5))
        self.frames = 0
        self.rejected = 0
        self.out_of_travel = 0      # frames with |u_rel| > travel (FLAG_OUT_OF_TRAVEL)
        self.tensile = 0            # frames with F_yp < 0 (FLAG_TENSILE)

    def swap_model(self, model: PackModel) -> None:
        """Continue with another suspension from the next frame (a run-time parameter change):
        the state (u, u') and the trunk-motion history carry over, the params, the kernel's
        constants (eq. 8) and the static equilibrium are the new model's."""
        if not isinstance(model, PackModel):
            raise ConfigError(f"PackIntegrator.swap_model: expected a PackModel, got {model!r}")
        self.params = PackParams(model, self.substeps, self.start)
        self._set_model(model)

    def set_state(self, u: float, ud: float) -> None:
        """Replace the current (u, u') after at least one frame (e.g. with the steady cycle's
        state at that frame); the next step integrates from it.  The trunk-motion history is
        kept, so the interpolant stays the causal cubic of the frames."""
        if not self._nh:
            raise ConfigError("PackIntegrator.set_state: no frame yet; the first frame's state "
                              "comes from ``start``")
        u, ud = float(u), float(ud)
        if not (math.isfinite(u) and math.isfinite(ud)):
            raise DataError(f"PackIntegrator.set_state: non-finite state ({u}, {ud})")
        self._uv[0], self._uv[1] = u, ud

    def step(self, t, ax: float | None = None, ay: float | None = None,
             theta: float | None = None, omega: float | None = None, alpha: float | None = None,
             x: float | None = None, y: float | None = None) -> PackSample:
        """Advance to the frame of a TrunkSample (or to time t given that frame's trunk motion
        as scalars); returns the frame's outputs."""
        if isinstance(t, TrunkSample):
            t, ax, ay, theta, omega, alpha, x, y = (t.t, t.ax, t.ay, t.theta, t.omega, t.alpha,
                                                    t.x, t.y)
        try:
            fv = (float(t), float(ax), float(ay), float(theta), float(omega), float(alpha))
            has_xy = x is not None
            fx = (float(x), float(y)) if has_xy else (0.0, 0.0)
        except (TypeError, ValueError) as e:
            self.rejected += 1
            raise DataError(f"PackIntegrator.step frame {self.frames} (t = {t!r}): non-numeric input: {e}") from None
        isf = math.isfinite
        if not (isf(fv[0]) and isf(fv[1]) and isf(fv[2]) and isf(fv[3]) and isf(fv[4])
                and isf(fv[5]) and isf(fx[0]) and isf(fx[1])):
            bad = [nm for nm, z in zip(("t",) + _CHANNELS + ("x", "y"), fv + fx) if not isf(z)]
            self.rejected += 1
            raise DataError(f"PackIntegrator.step frame {self.frames} (t = {t!r}): non-finite "
                            f"{bad}; frame refused (rejected so far: {self.rejected}), state kept")
        nh = self._nh
        if nh:
            last = self._t[nh - 1]
            if not fv[0] > last:
                self.rejected += 1
                raise DataError(f"PackIntegrator.step frame {self.frames}: t = {fv[0]} is not "
                                f"after the previous frame's t = {float(last)}; frame refused")
            h = (fv[0] - last) / self.substeps
            if self._wn * h > 2.0:
                _check_step_size(self.model, [h], self.substeps)
        else:
            self._uv[:] = _initial_state(self.model, self.start, fv[3])
        out = np.empty((1, _NOUT))
        nh = _pack_step(self._par, self._t, self._ch, nh, self.substeps, *fv, *fx, self._uv,
                        self._wt, self._wch, out)
        if nh < 0:
            raise _diverged(self.frames, float(out[0, _O_U]), float(out[0, _O_A]), self.substeps)
        self._nh = nh
        o = out[0]
        v = o.tolist()
        flags = int(v[_O_FLAGS])
        self.out_of_travel += flags & 1
        self.tensile += (flags & 2) >> 1
        k = self.frames
        self.frames += 1
        u = v[_O_U]
        return PackSample(frame=k, t=fv[0], u=u, ud=v[_O_V], udd=v[_O_A],
                          u_rel=u - self.u_static, F_xp=v[_O_FXP], F_yp=v[_O_FYP],
                          M_zp=v[_O_MZP], com_rel=o[_O_RELX:_O_RELY + 1],
                          com=o[_O_COMX:_O_COMY + 1] if has_xy else None,
                          acc=o[_O_ACCX:_O_ACCY + 1],
                          wrench=BodyWrench("trunk", out[:, _O_FX:_O_FY + 1], out[:, _O_MZ]),
                          sag=-self.u_static, position=v[_O_POS], flags=flags)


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
    identical to looping ``PackIntegrator.step`` over the frames (the same compiled interval
    kernel, ``_interval``, on the same stencil rows).  With ``cycle = (i0, i1)``:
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
    par = _kernel_params(model)
    ch = _channels(trunk)
    t = np.ascontiguousarray(trunk.t, dtype=float)
    u_static = float(par[_P_US])
    if cycle is None:
        N = len(trunk)
        _check_step_size(model, np.diff(t) / n, n)
        u0, v0 = _initial_state(model, start, float(ch[0, 2])) if initial is None else \
            (float(initial[0]), float(initial[1]))
        u_a, v_a, a_a = _run(par, t, ch, 1, N, n, u0, v0)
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
        _check_step_size(model, np.diff(np.append(tl, T)) / n, n)
        # the cycle's frames with the periodic wrap written out: rows 0..L+3 are local frames
        # -3..L (frame j + L = frame j one period T later), so the interval ending at local
        # frame k (1..L) is row k + 3 with its full four-frame stencil
        raw = np.arange(-3, L + 1)
        wrap_n = np.floor_divide(raw, L)
        idx = raw - wrap_n * L
        te = tl[idx] + wrap_n * T
        che = np.ascontiguousarray(ch[i0:i1][idx])
        u, v = _initial_state(model, start, float(ch[i0, 2]))
        scale = T / (2 * math.pi)
        converged = False
        change = math.nan
        for cycles in range(1, int(max_cycles) + 1):
            u_a, v_a, a_a = _run(par, te, che, 4, L + 4, n, u, v, frame_of_row=i0 - 3)
            u1, v1 = float(u_a[L]), float(v_a[L])
            u_a, v_a, a_a = u_a[:L], v_a[:L], a_a[:L]   # frame i1 = the next repeat's first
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
            u_a, v_a, a_a, lead_jump = _through(model, par, t, ch, n, i0, i1, (u_a, v_a, a_a),
                                                (u, v))
            rows = np.arange(len(trunk))
        tol_out, crit = float(tol), CRITERION
        wrap = {nm: float(ch[i1, j] - ch[i0, j]) for j, nm in enumerate(_CHANNELS)}
    xy = None if trunk.x is None else np.stack([trunk.x, trunk.y], axis=1)
    o = _outputs(par, ch, rows, u_a, v_a, a_a, xy)
    return PackResult(
        frame=rows, t=t[rows], u=u_a, ud=v_a, udd=a_a, u_rel=u_a - u_static, u_static=u_static,
        F_xp=o["F_xp"], F_yp=o["F_yp"], M_zp=o["M_zp"], com_rel=o["com_rel"], com=o["com"],
        acc=o["acc"], wrench=BodyWrench(segment="trunk", force=o["force"], moment=o["moment"]),
        theta=trunk.theta[rows].copy(), substeps=n, cycle=None if cycle is None else (i0, i1),
        converged=converged, cycles=cycles if cycle is not None else 0, change=change,
        tol=tol_out, criterion=crit, wrap_mismatch=wrap, sag=-u_static,
        position=o["position"], flags=o["flags"], counts=flag_counts(o["flags"]),
        lead_in_jump=lead_jump)


def _through(model, par, t, ch, n, i0, i1, steady, end_state):
    """Rows 0..N-1 around a steady cycle (``simulate_pack(through=True)``): the lead-in frames
    0..i0-1 integrated forward from the steady cycle's state at frame 0's phase, the steady rows
    i0..i1-1, then forward from ``end_state`` (the steady state at i1) over frames i1..N-1, all on
    the real frames' causal cubic interpolant.  Returns (u, u', u'') arrays and the lead-in's
    mismatch (du, du') with the steady state at i0."""
    su, sv, sa = steady
    N = t.shape[0]
    L = i1 - i0
    _check_step_size(model, np.diff(t) / n, n)
    fu = fv = fa = np.empty(0)
    if i1 <= N - 1:
        fu, fv, fa = _run(par, t, ch, i1 + 1, N, n, *end_state)
    bu = bv = ba = np.empty(0)
    jump = (0.0, 0.0)
    if i0 > 0:
        j = (0 - i0) % L                              # steady row at frame 0's phase
        bu, bv, ba = _run(par, t, ch, 1, i0 + 1, n, float(su[j]), float(sv[j]))
        jump = (float(bu[-1] - su[0]), float(bv[-1] - sv[0]))
        bu, bv, ba = bu[:-1], bv[:-1], ba[:-1]        # frame i0 is the steady cycle's
    return (np.concatenate([bu, su, fu]), np.concatenate([bv, sv, fv]),
            np.concatenate([ba, sa, fa]), jump)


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
    v = np.array([Ns, Nh, Ts, Th, Ns * s + Ts * c, Ns * -c + Ts * s, Nh * s + Th * c,
                  Nh * -c + Th * s, g.shoulder_y * c, g.shoulder_y * s, g.hip_y * c,
                  g.hip_y * s]).reshape(1, 12)             # one array, the fields views of it
    return StrapForces(normal=v[:, 0:2], tangential=v[:, 2:4], force=v[:, 4:8].reshape(1, 2, 2),
                       position=v[:, 8:12].reshape(1, 2, 2))


def pack_frame(integrator: "PackIntegrator", states: SegmentStates, row: int = 0,
               with_position: bool = False) -> tuple["PackSample", StrapForces]:
    """The pack stage on one row of filtered kinematics: the trunk's motion
    (``TrunkSample.from_states``'s fields) -> ``integrator.step`` (eqs 4-9) -> ``strap_forces``
    of its wrench (its one-row form).  What ``StreamingPipeline`` and the pack node do per frame, in one place;
    ``with_position`` adds the trunk COM (for the pack COM's global position)."""
    trunk = _trunk_row(states, row, with_position=with_position)      # TrunkSample's fields
    sample = integrator.step(*trunk)
    fx, fy = sample.wrench.force[0].tolist()
    return sample, _strap_forces_1(integrator.model.straps, fx, fy, float(sample.wrench.moment[0]),
                                   trunk[3])         # = strap_forces(wrench, [theta], model)


__all__ = [
    "pack_frame",
    "G", "DEFAULT_K0", "PackModel", "static_slide", "PackParams", "PackState", "TrunkSample", "StrapGeometry", "TrunkMotion", "PackIntegrator",
    "PackSample", "PackResult", "simulate_pack", "static_equilibrium", "strap_forces",
    "StrapForces", "SUPPORTS", "CRITERION", "POSITIONS", "FLAG_OUT_OF_TRAVEL", "FLAG_TENSILE",
    "end_stop_force", "flag_counts",
]
