"""Suspension design: the pack parameters that minimise a load or energy objective (no rclpy).

The paper (Ren, Jones & Howard 2005) asks which stiffness and damping lower the loads of carrying
a pack; it answers with a 20-point grid (k = 20..100 % x zeta = 15..60 %, sweep.PAPER_K /
PAPER_ZETA). This module searches the bounded parameter box instead.

**Design variables** (:data:`PARAMETERS`): the linear stiffness as ``k`` (= K / K0) or ``K``
(N/m), the linear damping as ``zeta`` (= b1 / (2 sqrt(K m_p))) or ``b1`` (N s/m), the nonlinear
eq. (7) terms ``a2, a3, b2, b3`` and the strap geometry's ``hip_share`` (hip belt's share of the
along-trunk load, which changes the strap forces, not the pack's motion). Every candidate is built
by the sweep's own constructor, :meth:`sweep.SuspensionSet.pack_model` on the base pack
(geometry, K0, straps, pack-position convention), and evaluated by the sweep's batch kernel
:func:`sweep.evaluate` on the trial prepared once by :func:`sweep.prepare_trial`: the steady pack
cycle (eq. 8 repeated over the first complete gait cycle), strap split, inverse dynamics (eqs 1, 3)
and MEE (Aleshinsky) -- exactly a ``sweep`` row for that pack.

**Metrics** (:data:`METRICS`, over the steady cycle's frames i0..i1, the sweep's analysis window):
``strap_peak`` / ``strap_rms`` = peak / RMS magnitude of the shoulder-strap force vector on the
trunk (``core.pack.strap_forces``); ``pack_fy_peak`` = peak |vertical pack force on the trunk|
(eq. 9); ``hip_peak`` / ``knee_peak`` = the larger side's peak COMPRESSIVE vertical joint force
(max of -F_y, parent on child); ``mee`` = mean MEE per gait cycle; and for the constraints
``travel`` = max |u_rel| (slide from the upright static equilibrium), ``tensile`` = max of -F_yp
(the suspension force on the pack along the trunk axis; > 0 = the pack pulls the trunk UP along
its axis, which straps cannot do), ``f_n`` = the linearised natural frequency.

**Objective**: one metric, or a weighted sum ``sum_i w_i f_i(x) / f_i(x_ref)`` with each term
normalised by its value at the reference pack (the base pack; so weights are dimensionless).

**Constraints** (a designer's): travel <= limit, tensile <= 0, f_lo <= f_n <= f_hi; a pack cycle
that does not reach its steady state, or parameters the pack model refuses (e.g. a damper that
feeds energy in), count as infeasible. They enter as an exact L1 penalty,
``f + rho * sum(violation_j / scale_j)`` with ``rho`` = 10 x |objective at the reference|, and the
reported optimum is the best FEASIBLE point evaluated (never a penalised infeasible one).

**Search**: ``scipy.optimize.differential_evolution`` on the box (global; Storn & Price 1997;
scipy docs: ``updating='deferred'`` with a map-like ``workers`` for parallel evaluation of a
generation), then a bounded Nelder-Mead polish in the unit-scaled box (the peaks are max()
functions, not smooth, so a gradient polish by finite differences would stall). Every
evaluation is cached and archived: the Pareto front of two objectives
(:func:`pareto_front`) is the non-dominated filter of all feasible evaluations of Chebyshev-
scalarised searches between the two single-objective optima (a weighted SUM would miss the
non-convex parts of the front).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ...core.constants import damping_from_ratio, damping_ratio
from ...core.errors import ConfigError, LoadCarriageError
from ...core.pack import PackModel

#: Design variables: name -> (meaning, unit).
PARAMETERS: dict[str, tuple[str, str]] = {
    "k": ("relative stiffness K / K0", ""),
    "K": ("linear stiffness a1", "N/m"),
    "zeta": ("damping ratio b1 / (2 sqrt(K m_p))", ""),
    "b1": ("linear damping", "N s/m"),
    "a2": ("quadratic spring term", "N/m^2"),
    "a3": ("cubic spring term", "N/m^3"),
    "b2": ("quadratic damping term", "N s^2/m^2"),
    "b3": ("cubic damping term", "N s^3/m^3"),
    "hip_share": ("hip belt's share of the along-trunk load", ""),
}

#: Metrics: name -> (meaning, unit). The first six are objectives, all of them may be constrained.
METRICS: dict[str, tuple[str, str]] = {
    "strap_peak": ("peak shoulder-strap force magnitude on the trunk", "N"),
    "strap_rms": ("RMS shoulder-strap force magnitude over the cycle", "N"),
    "pack_fy_peak": ("peak |vertical pack force on the trunk|", "N"),
    "hip_peak": ("peak compressive hip vertical force (larger side)", "N"),
    "knee_peak": ("peak compressive knee vertical force (larger side)", "N"),
    "mee": ("mechanical energy expenditure per gait cycle", "J"),
    "travel": ("max |u_rel|, pack slide from the static equilibrium", "m"),
    "tensile": ("max of -F_yp, > 0 = the pack pulls the trunk up along its axis", "N"),
    "f_n": ("linearised natural frequency", "Hz"),
}
OBJECTIVES: tuple[str, ...] = ("strap_peak", "strap_rms", "pack_fy_peak", "hip_peak",
                               "knee_peak", "mee")


# ----------------------------------------------------------------------------- the design space
@dataclass(frozen=True)
class DesignSpace:
    """Named bounded box: ``names[i]`` in [lo[i], hi[i]] (lo < hi)."""

    names: tuple[str, ...]
    lo: tuple[float, ...]
    hi: tuple[float, ...]

    def __post_init__(self) -> None:
        if not self.names:
            raise ConfigError("optimize: no design variables (give --bounds NAME=LO:HI,...)")
        for n, a, b in zip(self.names, self.lo, self.hi):
            if n not in PARAMETERS:
                raise ConfigError(f"optimize --bounds: unknown parameter {n!r}; expected some of "
                                  f"{', '.join(PARAMETERS)}")
            if not (math.isfinite(a) and math.isfinite(b) and a < b):
                raise ConfigError(f"optimize --bounds {n}={a:g}:{b:g}: expected finite LO < HI")
        if len(set(self.names)) != len(self.names):
            raise ConfigError(f"optimize --bounds: a parameter appears twice in {self.names}")
        for a, b in (("k", "K"), ("zeta", "b1")):
            if a in self.names and b in self.names:
                raise ConfigError(f"optimize --bounds: give {a} or {b}, not both (same quantity)")
        for n in ("k", "K"):
            if n in self.names and self.lo[self.names.index(n)] <= 0:
                raise ConfigError(f"optimize --bounds {n}: the stiffness must stay > 0")
        for n in ("zeta", "b1", "hip_share"):
            if n in self.names and self.lo[self.names.index(n)] < 0:
                raise ConfigError(f"optimize --bounds {n}: must stay >= 0")
        if "hip_share" in self.names and self.hi[self.names.index("hip_share")] > 1:
            raise ConfigError("optimize --bounds hip_share: a share, at most 1")

    @classmethod
    def parse(cls, text: str) -> "DesignSpace":
        """``"k=0.2:1,zeta=0.15:0.6"`` -> DesignSpace; ConfigError naming the item otherwise."""
        names, lo, hi = [], [], []
        for item in str(text).split(","):
            item = item.strip()
            if "=" not in item or ":" not in item.split("=", 1)[1]:
                raise ConfigError(f"optimize --bounds {text!r}: {item!r} is not NAME=LO:HI "
                                  "(e.g. k=0.2:1,zeta=0.15:0.6)")
            n, rng = (s.strip() for s in item.split("=", 1))
            a, b = (s.strip() for s in rng.split(":", 1))
            try:
                a, b = float(a), float(b)
            except ValueError:
                raise ConfigError(f"optimize --bounds {text!r}: {item!r}: LO and HI must be "
                                  "numbers") from None
            names.append(n)
            lo.append(a)
            hi.append(b)
        return cls(tuple(names), tuple(lo), tuple(hi))

    @property
    def bounds(self) -> list[tuple[float, float]]:
        return list(zip(self.lo, self.hi))

    def params(self, x: Sequence[float]) -> dict[str, float]:
        return {n: float(v) for n, v in zip(self.names, x)}

    def to_unit(self, x) -> np.ndarray:
        lo, hi = np.array(self.lo), np.array(self.hi)
        return (np.asarray(x, float) - lo) / (hi - lo)

    def from_unit(self, z) -> np.ndarray:
        lo, hi = np.array(self.lo), np.array(self.hi)
        return lo + np.clip(np.asarray(z, float), 0.0, 1.0) * (hi - lo)

    def text(self) -> str:
        return ",".join(f"{n}={a:g}:{b:g}" for n, a, b in zip(self.names, self.lo, self.hi))


def design_pack(base: PackModel, params: Mapping[str, float], mass: float | None = None) -> PackModel:
    """The PackModel of a design point: the base pack with the given parameters (others kept).

    Built with :meth:`sweep.SuspensionSet.pack_model` (the sweep's constructor, so the pack
    position convention is the sweep's): k from ``k`` or ``K`` / K0, zeta from ``zeta`` or ``b1``
    (b1 / (2 sqrt(K m_p))), the base's nonlinear terms unless overridden; ``hip_share`` sets the
    strap geometry. Raises ConfigError for parameters the pack model refuses."""
    from ..sweep import NONLINEAR_KEYS, SuspensionSet

    m = float(base.mass if mass is None else mass)
    p = dict(params)
    if "K" in p:
        k = p.pop("K") / base.K0
    else:
        k = p.pop("k", base.k)
    K = k * base.K0
    if K <= 0:
        raise ConfigError(f"design: stiffness K = {K} N/m, expected > 0")
    if "b1" in p:
        zeta = damping_ratio(p.pop("b1"), K, m)
    else:
        zeta = p.pop("zeta", base.zeta)
    share = p.pop("hip_share", None)
    nl = {key: getattr(base, key) for key in NONLINEAR_KEYS}
    for key in list(p):
        if key not in NONLINEAR_KEYS:
            raise ConfigError(f"design: unknown parameter {key!r}")
        nl[key] = float(p.pop(key))
    nl = tuple(sorted((key, v) for key, v in nl.items() if v != 0.0))
    pack = SuspensionSet(float(k), float(zeta), m, nl, "design").pack_model(base)
    if share is not None:
        pack = replace(pack, straps=replace(pack.straps, hip_tangential_share=float(share)))
    return replace(pack, source="optimize design " + ",".join(f"{n}={v:.6g}" for n, v in
                                                             sorted(params.items())))


# ----------------------------------------------------------------------------- metrics
def _cycle_rms(t: np.ndarray, x: np.ndarray) -> float:
    return float(math.sqrt(np.trapezoid(x * x, t) / (t[-1] - t[0])))


def pack_metrics(pack_result, rows: np.ndarray, model: PackModel) -> dict[str, float]:
    """travel, tensile, pack_fy_peak, f_n and the steady-cycle flag from a ``PackResult``
    (``rows`` = its rows over the analysis window)."""
    F = pack_result.wrench.force[rows]
    return {"travel": float(np.max(np.abs(pack_result.u_rel[rows]))),
            "tensile": float(np.max(-pack_result.F_yp[rows])),
            "pack_fy_peak": float(np.max(np.abs(F[:, 1]))),
            "f_n": float(model.natural_frequency),
            "converged": float(bool(pack_result.converged))}


def trial_metrics(prep, result) -> dict[str, float]:
    """Every :data:`METRICS` entry of one evaluated pack on a prepared trial (sweep.evaluate)."""
    w = prep.window
    t = result.t[w]
    pk = result.config.pack
    # pack rows of the window frames: since the pack is integrated through every frame
    # (core.pipeline.finish_batch, simulate_pack(through=True)) its rows are the trial's
    # rows; map by the pack result's own first frame, as sweep.summary_row does
    rows = result.pack_rows[w] - int(result.pack.frame[0])
    out = pack_metrics(result.pack, rows, pk)
    st = result.straps
    mag = np.hypot(st.normal[w, 0], st.tangential[w, 0])
    out["strap_peak"] = float(np.max(mag))
    out["strap_rms"] = _cycle_rms(t, mag)
    jf = result.id.joint_force[w]
    for jn in ("hip", "knee"):
        out[f"{jn}_peak"] = max(float(np.max(-jf[:, result.id.joint(f"{jn}_{s}"), 1]))
                                for s in ("r", "l"))
    mee = np.asarray(result.mee.total, float)
    out["mee"] = float(np.mean(mee)) if mee.size else math.nan
    return out


class TrialEvaluator:
    """params -> metrics on one prepared trial (``sweep.prepare_trial``), through
    :func:`design_pack` and :func:`sweep.evaluate`. Picklable (holds the prepared trial)."""

    def __init__(self, prep, base: PackModel, mass: float | None = None) -> None:
        self.prep = prep
        self.base = base
        self.mass = float(base.mass if mass is None else mass)

    def pack(self, params: Mapping[str, float]) -> PackModel:
        return design_pack(self.base, params, self.mass)

    def __call__(self, params: Mapping[str, float]) -> dict[str, float]:
        from ..sweep import evaluate
        pack = self.pack(params)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)   # non-steady cycle: flagged below
            res = evaluate(self.prep, pack)
        return trial_metrics(self.prep, res)

    def row(self, params: Mapping[str, float], role: str = "optimum") -> dict[str, Any]:
        """The sweep's tidy row (sweep.summary_row) of a design point."""
        from ..sweep import SuspensionSet, evaluate, summary_row
        pack = self.pack(params)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            res = evaluate(self.prep, pack)
        nl = tuple((key, getattr(pack, key)) for key in ("a2", "a3", "b2", "b3", "c1", "c2", "c3")
                   if getattr(pack, key) != 0.0)
        spec = SuspensionSet(pack.k, pack.zeta, pack.mass, nl, role)
        return summary_row(self.prep, res, spec)


# ----------------------------------------------------------------------------- objective, constraints
@dataclass(frozen=True)
class Objective:
    """``terms`` = ((metric, weight), ...); one term = that metric (unnormalised); more = the
    weighted sum of each metric over its value at the reference point (``ref``)."""

    terms: tuple[tuple[str, float], ...]
    ref: tuple[tuple[str, float], ...] = ()

    @classmethod
    def parse(cls, text: str) -> "Objective":
        """``"strap_peak"`` or ``"strap_peak=1,mee=2"``."""
        terms = []
        for item in str(text).split(","):
            item = item.strip()
            name, _, w = item.partition("=")
            name = name.strip()
            if name not in OBJECTIVES:
                raise ConfigError(f"optimize --objective {text!r}: {name!r} is not an objective; "
                                  f"expected some of {', '.join(OBJECTIVES)}")
            try:
                wt = float(w) if w.strip() else 1.0
            except ValueError:
                raise ConfigError(f"optimize --objective {text!r}: weight {w!r} is not a number") from None
            if not (math.isfinite(wt) and wt > 0):
                raise ConfigError(f"optimize --objective {text!r}: weight of {name} must be > 0")
            terms.append((name, wt))
        if len({n for n, _ in terms}) != len(terms):
            raise ConfigError(f"optimize --objective {text!r}: a metric appears twice")
        return cls(tuple(terms))

    @property
    def name(self) -> str:
        if len(self.terms) == 1:
            return self.terms[0][0]
        return " + ".join(f"{w:g} {n}/ref" for n, w in self.terms)

    @property
    def unit(self) -> str:
        return METRICS[self.terms[0][0]][1] if len(self.terms) == 1 else "(normalised)"

    def with_ref(self, metrics: Mapping[str, float]) -> "Objective":
        if len(self.terms) == 1:
            return self
        ref = tuple((n, float(metrics[n])) for n, _ in self.terms)
        for n, v in ref:
            if not (math.isfinite(v) and v != 0):
                raise ConfigError(f"optimize: {n} at the reference pack is {v}: cannot normalise")
        return replace(self, ref=ref)

    def __call__(self, m: Mapping[str, float]) -> float:
        if len(self.terms) == 1:
            return float(m[self.terms[0][0]])
        ref = dict(self.ref)
        return float(sum(w * m[n] / ref[n] for n, w in self.terms))


@dataclass(frozen=True)
class Constraints:
    """travel <= travel_max (m), tensile <= 0 (if ``no_tensile``), fn_band[0] <= f_n <= fn_band[1]."""

    travel_max: float | None = None
    no_tensile: bool = False
    fn_band: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.travel_max is not None and not (math.isfinite(self.travel_max) and self.travel_max > 0):
            raise ConfigError(f"optimize --max-travel {self.travel_max}: expected a limit > 0 m")
        if self.fn_band is not None:
            a, b = self.fn_band
            if not (math.isfinite(a) and math.isfinite(b) and 0 <= a < b):
                raise ConfigError(f"optimize --fn-band {a}:{b}: expected 0 <= LO < HI (Hz)")

    def violations(self, m: Mapping[str, float]) -> dict[str, float]:
        """Each constraint's violation, scaled (0 = satisfied): travel in units of the limit,
        tensile in units of 10 N, f_n in units of the band's width; the steady cycle 0/1."""
        v = {"steady": 0.0 if m.get("converged", 1.0) else 1.0}
        if self.travel_max is not None:
            v["travel"] = max(0.0, m["travel"] - self.travel_max) / self.travel_max
        if self.no_tensile:
            v["tensile"] = max(0.0, m["tensile"]) / 10.0
        if self.fn_band is not None:
            a, b = self.fn_band
            v["f_n"] = max(0.0, a - m["f_n"], m["f_n"] - b) / (b - a)
        return v

    def text(self) -> str:
        parts = []
        if self.travel_max is not None:
            parts.append(f"|u_rel| <= {self.travel_max * 1000:g} mm")
        if self.no_tensile:
            parts.append("no tensile interface force (F_yp >= 0)")
        if self.fn_band is not None:
            parts.append(f"{self.fn_band[0]:g} <= f_n <= {self.fn_band[1]:g} Hz")
        return "; ".join(parts) or "none"

    def as_dict(self) -> dict[str, Any]:
        return {"travel_max_m": self.travel_max, "no_tensile": self.no_tensile,
                "fn_band_hz": list(self.fn_band) if self.fn_band else None}


# ----------------------------------------------------------------------------- evaluation with archive
@dataclass
class Point:
    """One evaluated design point: x (parameter values), metrics (None = refused), penalised
    value, violation (sum of scaled violations; inf = refused) and why it was refused."""

    x: tuple[float, ...]
    metrics: dict[str, float] | None
    value: float
    violation: float
    error: str = ""

    @property
    def feasible(self) -> bool:
        return self.metrics is not None and self.violation == 0.0


_POOL_EVAL: dict[str, Any] = {}


def _pool_init(evaluate) -> None:
    _POOL_EVAL["f"] = evaluate


def _pool_call(params):
    return _safe_eval(_POOL_EVAL["f"], params)


def _safe_eval(evaluate, params):
    try:
        return evaluate(params), ""
    except LoadCarriageError as exc:
        return None, str(exc)
    except FloatingPointError as exc:
        return None, f"floating point error: {exc}"


class Problem:
    """An objective and constraints over a design space, evaluated by ``evaluate(params) ->
    metrics``; every evaluation is cached and kept in ``archive`` (in evaluation order).

    ``workers`` > 1 evaluates a generation in that many processes (fork; the evaluator is
    inherited, not pickled per call). ``ref_params``: the reference design for the weighted sum's
    normalisation and the penalty weight (default: the middle of the box)."""

    def __init__(self, space: DesignSpace, evaluate: Callable[[Mapping[str, float]], Mapping[str, float]],
                 objective: Objective, constraints: Constraints = Constraints(), *,
                 ref_params: Mapping[str, float] | None = None, workers: int = 1) -> None:
        self.space = space
        self.evaluate = evaluate
        self.constraints = constraints
        self.workers = int(workers)
        self.cache: dict[tuple[float, ...], tuple[dict | None, str]] = {}
        self.archive: list[tuple[tuple[float, ...], dict | None, str]] = []
        self._pool = None
        self.trackers: list[list] = []
        ref = dict(ref_params) if ref_params else space.params(
            [(a + b) / 2 for a, b in space.bounds])
        m, err = _safe_eval(evaluate, ref)
        if m is None:
            raise ConfigError(f"optimize: the reference design {ref} cannot be evaluated: {err}")
        self.ref_params = ref
        self.ref_metrics = dict(m)
        self.objective = objective.with_ref(m)
        self.rho = 10.0 * max(abs(self.objective(m)), 1e-9)
        self.n_eval = 1

    # -- evaluation
    def _key(self, x) -> tuple[float, ...]:
        return tuple(float(v) for v in x)

    def _record(self, key, res) -> None:
        self.cache[key] = res
        self.archive.append((key, res[0], res[1]))

    def evaluate_many(self, xs) -> list[tuple[dict | None, str]]:
        keys = [self._key(x) for x in xs]
        for tr in self.trackers:
            tr.extend(keys)
        todo = [k for k in dict.fromkeys(keys) if k not in self.cache]
        if todo:
            params = [self.space.params(k) for k in todo]
            if self.workers > 1 and len(todo) > 1:
                results = list(self._executor().map(_pool_call, params,
                                                    chunksize=max(1, len(todo) // (4 * self.workers))))
            else:
                results = [_safe_eval(self.evaluate, p) for p in params]
            self.n_eval += len(todo)
            for k, r in zip(todo, results):
                self._record(k, r)
        return [self.cache[k] for k in keys]

    def _executor(self):
        if self._pool is None:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor
            ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx,
                                             initializer=_pool_init, initargs=(self.evaluate,))
        return self._pool

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def point(self, x, objective: Callable | None = None) -> Point:
        (m, err), = self.evaluate_many([x])
        return self._point(self._key(x), m, err, objective or self.objective)

    def _point(self, key, m, err, objective) -> Point:
        if m is None:
            return Point(key, None, self.rho * 1e3, math.inf, err)
        v = sum(self.constraints.violations(m).values())
        f = objective(m)
        if not math.isfinite(f):
            return Point(key, m, self.rho * 1e3, math.inf, "objective not finite")
        return Point(key, m, f + self.rho * v, v)

    def points(self, objective: Callable | None = None) -> list[Point]:
        """Every archived evaluation as a Point under ``objective`` (default the problem's)."""
        obj = objective or self.objective
        return [self._point(k, m, e, obj) for k, m, e in self.archive]

    def map_values(self, objective: Callable | None = None):
        """A map-like callable for differential_evolution's ``workers``: penalised values of a
        generation (the scipy-wrapped function it passes is not used: same values, cached)."""
        obj = objective or self.objective

        def _map(_func, xs):
            xs = list(xs)
            res = self.evaluate_many(xs)
            return [self._point(self._key(x), m, e, obj).value for x, (m, e) in zip(xs, res)]
        return _map


# ----------------------------------------------------------------------------- the search
@dataclass
class SearchResult:
    """The best feasible point (``best``; None if none was feasible), the search's record:
    evaluations (new model runs, cache hits excluded), generations, wall time, DE's message,
    the best penalised value after each generation (``history``), and the polish's gain."""

    best: Point | None
    de_best: Point
    polished: Point
    n_eval: int
    generations: int
    wall_s: float
    message: str
    history: list[float] = field(default_factory=list)
    evals_to_best: int = 0


def search(problem: Problem, *, objective: Callable | None = None, popsize: int = 15,
           maxiter: int = 60, tol: float = 1e-3, seed: int | None = 0, polish: bool = True,
           polish_maxfev: int = 200, init: str = "sobol") -> SearchResult:
    """Differential evolution on the box, then a bounded Nelder-Mead polish (module docstring).

    ``popsize`` x (number of variables) members per generation, at most ``maxiter``
    generations, DE's relative convergence ``tol``; deterministic for a given ``seed``."""
    from scipy.optimize import differential_evolution, minimize

    obj = objective or problem.objective
    sp = problem.space
    n0 = problem.n_eval
    t0 = time.perf_counter()
    hist: list[float] = []
    seen: list = []
    problem.trackers.append(seen)

    def fun(x):              # used only when scipy evaluates outside the map (never with workers)
        return problem.point(x, obj).value

    def cb(intermediate_result):
        hist.append(float(intermediate_result.fun))

    de = differential_evolution(fun, sp.bounds, popsize=popsize, maxiter=maxiter, tol=tol,
                                seed=seed, polish=False, init=init, updating="deferred",
                                workers=problem.map_values(obj), callback=cb)
    de_best = problem.point(de.x, obj)
    pol = de_best
    if polish:
        z0 = sp.to_unit(de.x)
        cache_obj = lambda z: problem.point(sp.from_unit(z), obj).value  # noqa: E731
        d = len(sp.names)
        simplex = [z0] + [np.clip(z0 + 0.05 * np.eye(d)[i] * (1 if z0[i] < 0.5 else -1), 0, 1)
                          for i in range(d)]
        nm = minimize(cache_obj, z0, method="Nelder-Mead", bounds=[(0, 1)] * d,
                      options={"maxfev": polish_maxfev, "xatol": 1e-5, "fatol": 1e-7,
                               "initial_simplex": np.array(simplex)})
        pol = problem.point(sp.from_unit(nm.x), obj)
    problem.trackers.remove(seen)
    # the best FEASIBLE point this search asked for (DE's members and the polish's vertices);
    # points other searches evaluated on the problem do not count
    order = list(dict.fromkeys(seen))
    pts = [problem._point(k, *problem.cache[k], obj) for k in order]
    feas = [p for p in pts if p.feasible]
    best = min(feas, key=lambda p: p.value) if feas else None
    evals_to_best = order.index(best.x) + 1 if best is not None else 0
    return SearchResult(best=best, de_best=de_best, polished=pol, n_eval=problem.n_eval - n0,
                        generations=int(de.nit), wall_s=time.perf_counter() - t0,
                        message=str(de.message), history=hist, evals_to_best=evals_to_best)


def sensitivity(problem: Problem, x, *, step: float = 0.02) -> list[dict[str, Any]]:
    """Objective around ``x``: per parameter, the value at x -/+ ``step`` x (its range) (clipped
    to the box), the relative changes, the elasticity d ln f / d ln p (central difference where
    both sides exist) and whether each neighbour is feasible."""
    sp = problem.space
    f0 = problem.point(x).metrics
    v0 = problem.objective(f0)
    out = []
    for i, n in enumerate(sp.names):
        h = step * (sp.hi[i] - sp.lo[i])
        row: dict[str, Any] = {"parameter": n, "value": float(x[i]), "step": h}
        xs = {}
        for side, sgn in (("minus", -1), ("plus", 1)):
            xi = list(x)
            xi[i] = min(max(x[i] + sgn * h, sp.lo[i]), sp.hi[i])
            xs[side] = xi[i]
            p = problem.point(xi)
            val = problem.objective(p.metrics) if p.metrics is not None else math.nan
            row[f"{side}_x"] = xi[i]
            row[f"{side}_f"] = val
            row[f"{side}_rel"] = (val - v0) / v0 if v0 else math.nan
            row[f"{side}_feasible"] = bool(p.feasible)
        dx = xs["plus"] - xs["minus"]
        row["elasticity"] = ((row["plus_f"] - row["minus_f"]) / dx * x[i] / v0
                             if dx > 0 and v0 and x[i] != 0 else math.nan)
        out.append(row)
    return out


# ----------------------------------------------------------------------------- Pareto
def non_dominated(F: np.ndarray) -> np.ndarray:
    """Indices of the rows of F (n, m), all objectives minimised, that no other row dominates
    (another row <= in every objective and < in at least one); duplicates keep their first."""
    F = np.asarray(F, float)
    keep = []
    for i in range(F.shape[0]):
        le = np.all(F <= F[i], axis=1)
        lt = np.any(F < F[i], axis=1)
        dominated = np.any(le & lt)
        dup_before = np.any(np.all(F[:i] == F[i], axis=1)) if i else False
        if not dominated and not dup_before:
            keep.append(i)
    return np.array(keep, int)


@dataclass
class ParetoResult:
    objectives: tuple[str, str]
    front: list[Point]                 # sorted by the first objective
    anchors: tuple[Point | None, Point | None]
    n_eval: int
    wall_s: float
    n_feasible: int


def pareto_front(problem: Problem, names: tuple[str, str], *, n_weights: int = 5,
                 popsize: int = 10, maxiter: int = 30, seed: int | None = 0,
                 polish_maxfev: int = 100) -> ParetoResult:
    """Two-objective front: each objective minimised alone (the anchors), then ``n_weights``
    Chebyshev scalarisations max_i w_i (f_i - f_i*) / (f_i^max - f_i*) between them; the front
    is the non-dominated filter of every feasible point evaluated (all searches' archives)."""
    for n in names:
        if n not in OBJECTIVES:
            raise ConfigError(f"optimize --pareto: {n!r} is not an objective ({', '.join(OBJECTIVES)})")
    if names[0] == names[1]:
        raise ConfigError("optimize --pareto: give two different objectives")
    t0 = time.perf_counter()
    n0 = problem.n_eval
    start = len(problem.archive)
    kw = dict(popsize=popsize, maxiter=maxiter, seed=seed, polish_maxfev=polish_maxfev)
    objs = [Objective(((n, 1.0),)) for n in names]
    anchors = [search(problem, objective=o, **kw).best for o in objs]
    if all(a is not None for a in anchors):
        ideal = [objs[i](anchors[i].metrics) for i in range(2)]
        nadir = [objs[i](anchors[1 - i].metrics) for i in range(2)]
        scale = [max(nadir[i] - ideal[i], 1e-9 * max(abs(ideal[i]), 1.0)) for i in range(2)]
        for j in range(1, n_weights + 1):
            w = j / (n_weights + 1)
            ws = (w, 1.0 - w)

            def cheb(m, ws=ws):
                return max(ws[i] * (objs[i](m) - ideal[i]) / scale[i] for i in range(2))
            search(problem, objective=cheb, **kw)
    pts = [Point(k, m, 0.0, sum(problem.constraints.violations(m).values()) if m else math.inf, e)
           for k, m, e in problem.archive[start:]]
    feas = [p for p in pts if p.feasible]
    if not feas:
        return ParetoResult(tuple(names), [], tuple(anchors), problem.n_eval - n0,
                            time.perf_counter() - t0, 0)
    F = np.array([[p.metrics[names[0]], p.metrics[names[1]]] for p in feas])
    idx = non_dominated(F)
    front = sorted((feas[i] for i in idx), key=lambda p: p.metrics[names[0]])
    return ParetoResult(tuple(names), front, tuple(anchors), problem.n_eval - n0,
                        time.perf_counter() - t0, len(feas))


# ----------------------------------------------------------------------------- paper grid
def grid_points(space: DesignSpace, base: PackModel, mass: float,
                k_values: Sequence[float], zeta_values: Sequence[float]) -> list[tuple[float, ...]]:
    """The paper's (k, zeta) grid expressed in the space's variables (k or K, zeta or b1; other
    variables at the base pack's value, clipped to the box). [] if the space has no stiffness
    or no damping variable."""
    names = space.names
    if not (("k" in names or "K" in names) and ("zeta" in names or "b1" in names)):
        return []
    out = []
    for k in k_values:
        for z in zeta_values:
            K = k * base.K0
            vals = {"k": k, "K": K, "zeta": z, "b1": damping_from_ratio(z, K, mass),
                    "hip_share": base.straps.hip_tangential_share}
            x = []
            for i, n in enumerate(names):
                v = vals.get(n, getattr(base, n, 0.0))
                x.append(float(v))
            out.append(tuple(x))
    return out


# ----------------------------------------------------------------------------- one design study
@dataclass
class DesignResult:
    """Everything ``loadcarriage optimize`` reports (see :func:`optimize_design`)."""

    problem: Problem
    result: SearchResult
    pack: PackModel | None
    grid: list[Point]
    grid_best: Point | None
    sensitivity: list[dict[str, Any]]
    pareto: ParetoResult | None
    rows: dict[str, dict[str, Any]]
    info: dict[str, Any] = field(default_factory=dict)


def optimize_design(evaluator: TrialEvaluator, space: DesignSpace, objective: Objective,
                    constraints: Constraints = Constraints(), *, popsize: int = 15,
                    maxiter: int = 60, tol: float = 1e-3, seed: int | None = 0, workers: int = 1,
                    pareto: tuple[str, str] | None = None, pareto_weights: int = 5,
                    grid_k: Sequence[float] | None = None,
                    grid_zeta: Sequence[float] | None = None) -> DesignResult:
    """The optimum of ``objective`` under ``constraints`` on one prepared trial, its sensitivity,
    the best feasible point of the paper's grid under the same objective and constraints, and
    (with ``pareto``) the two-objective front. The reference design (normalisation, penalty) is
    the base pack's own parameters, clipped to the box."""
    from ..sweep import PAPER_K, PAPER_ZETA
    base, mass = evaluator.base, evaluator.mass
    cur = {"k": base.k, "K": base.K, "zeta": base.zeta, "b1": base.b1,
           "hip_share": base.straps.hip_tangential_share}
    ref = {n: min(max(float(cur.get(n, getattr(base, n, 0.0))), a), b)
           for n, a, b in zip(space.names, space.lo, space.hi)}
    problem = Problem(space, evaluator, objective, constraints, ref_params=ref, workers=workers)
    try:
        grid_x = grid_points(space, base, mass, PAPER_K if grid_k is None else grid_k,
                             PAPER_ZETA if grid_zeta is None else grid_zeta)
        res = search(problem, popsize=popsize, maxiter=maxiter, tol=tol, seed=seed)
        grid = [problem.point(x) for x in grid_x]
        feas_grid = [p for p in grid if p.feasible]
        grid_best = min(feas_grid, key=lambda p: p.value) if feas_grid else None
        # the optimum is the search's own best (grid points do not count for it)
        best = res.best
        sens = sensitivity(problem, best.x) if best is not None else []
        par = (pareto_front(problem, pareto, n_weights=pareto_weights,
                            popsize=max(5, popsize // 2), maxiter=max(10, maxiter // 2), seed=seed)
               if pareto else None)
    finally:
        problem.close()
    pack = evaluator.pack(space.params(best.x)) if best is not None else None
    rows = {}
    if best is not None:
        rows["optimum"] = evaluator.row(space.params(best.x), "optimum")
    if grid_best is not None:
        rows["grid_best"] = evaluator.row(space.params(grid_best.x), "grid_best")
    rows["reference"] = evaluator.row(ref, "reference")
    info = {"grid_evaluations": len(grid), "reference_params": ref,
            "reference_metrics": problem.ref_metrics, "penalty_rho": problem.rho}
    return DesignResult(problem, res, pack, grid, grid_best, sens, par, rows, info)


def objective_map(problem: Problem, x_best, n: int = 21):
    """The penalised objective and feasibility on an n x n grid of the first two variables
    (the others at ``x_best``): (axis0, axis1, value (n, n), feasible (n, n))."""
    sp = problem.space
    a = np.linspace(sp.lo[0], sp.hi[0], n)
    b = np.linspace(sp.lo[1], sp.hi[1], n)
    val = np.full((n, n), np.nan)
    ok = np.zeros((n, n), bool)
    xs = []
    for i in range(n):
        for j in range(n):
            x = list(x_best)
            x[0], x[1] = a[i], b[j]
            xs.append(tuple(x))
    problem.evaluate_many(xs)
    for idx, x in enumerate(xs):
        p = problem.point(x)
        i, j = divmod(idx, n)
        if p.metrics is not None:
            val[i, j] = problem.objective(p.metrics)
        ok[i, j] = p.feasible
    return a, b, val, ok


__all__ = ["PARAMETERS", "METRICS", "OBJECTIVES", "DesignSpace", "design_pack", "pack_metrics",
           "trial_metrics", "TrialEvaluator", "Objective", "Constraints", "Point", "Problem",
           "SearchResult", "search", "sensitivity", "non_dominated", "ParetoResult",
           "pareto_front", "grid_points", "DesignResult", "optimize_design", "objective_map"]
