"""The paper's suspension study as a tool: a grid of pack suspensions on one trial (no rclpy).

Method (Ren, Jones & Howard 2005, "Results"; MODEL.md "Experiment and results"): the zero-phase
batch pipeline with the **steady pack cycle** (eq. 8 repeated over the first complete gait cycle
until steady, ``run_batch(..., pack_cycle=True)``), and the **same kinematics for every set**:
filtered segment states, gait events and contact are computed once (:func:`prepare_trial`) and
reused; per parameter set only the pack (eqs 4-9), the strap split, the inverse dynamics
(eqs 1, 3 and the transfer rules) and MEE (Aleshinsky) are recomputed (:func:`evaluate`), which
is exactly what ``run_batch`` computes for that pack (tested against it). Loaded and unloaded
therefore differ by the pack's load alone: like the paper's simulation, gait changes caused by
the load are neglected.

Parameters of a set (:class:`SuspensionSet`): relative stiffness k = K / K0 and damping ratio
zeta = c / (2 sqrt(K m_p)) (the paper's Fig. 9 definitions), the pack mass, optional nonlinear
coefficients (a2, a3, b2, b3, c1, c2, c3 of eq. 7) shared by every set; the pack geometry, K0
and the strap supports come from the base pack model (``config/pack.yaml``). ``k=None`` = the
unloaded reference (pack off).

One tidy row per set (:func:`summary_row`, columns :data:`ROW_COLUMNS` + ``mee_cycle<i>_J``),
evaluated over the **analysis window** = frames i0..i1 of the steady pack cycle (the first
complete gait cycle, 0-100 %: frame i1 is the next heel strike, same pack phase as i0):

* ``peak_*`` = the largest magnitude max |x| over the window; ``range_*`` = max x - min x;
  ``mean_*`` = the time mean over the cycle (trapezoid over t[i0]..t[i1] divided by the period);
* pack force and moment = the pack's wrench ON THE TRUNK at the trunk COM (eq. 9), global
  components: ``pack_Fy`` vertical (negative = pressing the trunk down), ``pack_Fx`` horizontal
  (forward positive), ``pack_M`` moment (counter-clockwise about +Z positive);
* strap forces (``core.pack.strap_forces``): shoulder straps and hip belt, normal (x_p) and
  tangential (y_p) components on the trunk;
* ground force per foot (r, l): force of the ground on the foot; vertical (y) and horizontal (x);
* joint forces at hip, knee, ankle per side: force of the PARENT ON THE CHILD (pelvis on thigh,
  thigh on shank, shank on foot; docs/design.md), **vertical = global Y component** (negative =
  compressive, the child pushed down, as in the paper's Fig. 7) and **shear = global X component**
  (horizontal, forward positive; the paper's Fig. 8 does not say which axis it uses, the global
  horizontal pairs with its global vertical of Fig. 7);
* ``mee_<joint>_J`` = MEE of that joint (mean over the complete gait cycles), all 12 joints;
* ``mean_joint_Fy_<joint>_N`` = cycle mean of the r + l vertical force at that joint, and
  ``mean_ground_Fy_N`` of the total ground vertical force: the loaded-minus-unloaded difference of
  these is the share of the pack's weight that goes down the legs;
* pack slide u (m, from u = 0 where the suspension is unstretched) and u_rel = u - u_static
  (relative to the static equilibrium of the upright pack): peaks and range;
* where the pack sat: ``position_convention`` (``loaded``: every set's loaded pack rests at the
  base model's d_y, the sweep's default, so the grid changes the suspension and not where the
  pack hangs; ``unloaded``: the paper's reading, the pack hangs ``sag_m`` below d_y),
  ``sag_m`` = m_p g / K (static sag, ``PackModel.sag``), ``pack_position_m`` = the cycle mean of
  the pack COM's position along the trunk axis from the trunk COM (``PackResult.position``),
  its min and max; ``travel_m`` and the frames of the window out of travel
  (``frames_out_of_travel``, |u_rel| > travel) and with a tensile suspension force
  (``frames_tensile``, F_yp < 0), core/pack.py.

Parallel map (:func:`run_sweep`): sets are spread over worker processes (fork start method, the
prepared trial is inherited, not pickled per task); small grids run serially when that is
faster (``workers=None``: estimated from the time of the first sets, see :func:`run_sweep`).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field, replace
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from ...core.constants import damping_from_ratio
from ...core.errors import ConfigError, DataError
from ...core.kinematics import estimate_rate
from ...core.pack import FLAG_OUT_OF_TRAVEL, FLAG_TENSILE, PackModel, TrunkMotion
from ...core.pipeline import (PipelineConfig, TrialResult, finish_batch, first_cycle_rows,
                            prepare_batch)
from ...core.types import JOINTS as _JOINTS
from ...core.types import ContactState, SegmentFrames, SegmentStates

#: Keys allowed in ``nonlinear`` (a1 and b1 are set by k and zeta).
NONLINEAR_KEYS: tuple[str, ...] = ("a2", "a3", "b2", "b3", "c1", "c2", "c3")

#: The paper's Fig. 9 grid: k = 20 .. 100 % in 5 steps, zeta = 15, 30, 45, 60 %.
PAPER_K: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8, 1.0)
PAPER_ZETA: tuple[float, ...] = (0.15, 0.30, 0.45, 0.60)
#: The paper's Figs. 10-11 sets: k = 40, 70, 100 % at zeta = 5 %.
PAPER_HISTORY: tuple[tuple[float, float], ...] = ((0.4, 0.05), (0.7, 0.05), (1.0, 0.05))

LEG_JOINTS: tuple[str, ...] = ("hip", "knee", "ankle")
#: Every joint of the model (core/types.py JOINTS), for the per-joint MEE columns.
JOINT_NAMES: tuple[str, ...] = tuple(j[0] for j in _JOINTS)
SIDES: tuple[str, ...] = ("r", "l")


# ----------------------------------------------------------------------------- parameter sets
@dataclass(frozen=True)
class SuspensionSet:
    """One suspension of the sweep: k = K/K0, zeta = c / (2 sqrt(K m_p)), pack mass (kg),
    nonlinear coefficients (eq. 7, as ((key, value), ...)), role ("grid", "history",
    "unloaded"). ``k is None`` = the unloaded reference (pack off)."""

    k: float | None
    zeta: float | None
    mass: float = 10.0
    nonlinear: tuple[tuple[str, float], ...] = ()
    role: str = "grid"

    @property
    def loaded(self) -> bool:
        return self.k is not None

    @property
    def label(self) -> str:
        """File-name label: ``k0.4_z0.05`` or ``unloaded``."""
        if not self.loaded:
            return "unloaded"
        return f"k{_short(self.k)}_z{_short(self.zeta)}"

    def pack_model(self, base: PackModel) -> PackModel | None:
        """The PackModel of this set: ``base`` (geometry, K0, straps) with mass m_p, a1 = k K0,
        b1 = 2 zeta sqrt(a1 m_p) (the paper's zeta, Fig. 9) and this set's nonlinear coefficients
        (any nonlinear terms of ``base`` are replaced: zero unless given, the paper's linear case).
        ``base.position`` is kept: with "loaded" (the default) every set's loaded pack rests at
        base.d_y whatever its K; with "unloaded" it hangs m_p g / K below it."""
        if not self.loaded:
            return None
        a1 = self.k * base.K0
        b1 = damping_from_ratio(self.zeta, a1, self.mass)
        terms = {key: 0.0 for key in NONLINEAR_KEYS}
        terms.update(self.nonlinear)
        return replace(base, mass=float(self.mass), a1=a1, b1=b1, **terms,
                       source=f"sweep set {self.label}")


def _short(x: float) -> str:
    return format(float(x), "g")


def check_set_values(k: float, zeta: float, mass: float) -> None:
    """ConfigError unless k > 0, zeta >= 0 and the pack mass > 0 are finite numbers."""
    for name, v in (("k", k), ("zeta", zeta), ("pack mass", mass)):
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            raise ConfigError(f"{name} = {v!r}: expected a finite number")
    if k <= 0:
        raise ConfigError(f"k = {k}: the relative stiffness K/K0 must be > 0")
    if zeta < 0:
        raise ConfigError(f"zeta = {zeta}: the damping ratio must be >= 0")
    if mass <= 0:
        raise ConfigError(f"pack mass = {mass} kg: expected > 0")


def check_nonlinear(nonlinear: Mapping[str, float] | None) -> tuple[tuple[str, float], ...]:
    """Validated nonlinear coefficients (keys :data:`NONLINEAR_KEYS`, finite numbers)."""
    if not nonlinear:
        return ()
    out = []
    for key, v in nonlinear.items():
        if key not in NONLINEAR_KEYS:
            raise ConfigError(f"nonlinear coefficient {key!r}: unknown; expected some of "
                              f"{', '.join(NONLINEAR_KEYS)} (a1, b1 come from k and zeta)")
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            raise ConfigError(f"nonlinear coefficient {key} = {v!r}: expected a finite number")
        out.append((key, float(v)))
    return tuple(sorted(out))


def parameter_grid(k_values: Iterable[float], zeta_values: Iterable[float], *,
                   mass: float = 10.0, nonlinear: Mapping[str, float] | None = None,
                   history: Iterable[tuple[float, float]] = (), unloaded: bool = True,
                   base: PackModel | None = None) -> list[SuspensionSet]:
    """The sets of a sweep: the unloaded reference (if ``unloaded``), the k x zeta grid (k outer,
    zeta inner) and the extra ``history`` (k, zeta) sets not already on the grid. Every value is
    checked (k > 0, zeta >= 0, mass > 0, known nonlinear keys) and, when ``base`` is given, the
    resulting PackModel is built once so impossible suspensions fail before any work."""
    nl = check_nonlinear(nonlinear)
    ks = [float(k) for k in k_values]
    zs = [float(z) for z in zeta_values]
    if not ks or not zs:
        raise ConfigError("the grid needs at least one k and one zeta value")
    sets: list[SuspensionSet] = [SuspensionSet(None, None, 0.0, (), "unloaded")] if unloaded else []
    seen = set()
    for k in ks:
        for z in zs:
            check_set_values(k, z, mass)
            if (k, z) in seen:
                raise ConfigError(f"k = {k}, zeta = {z} appears twice in the grid")
            seen.add((k, z))
            sets.append(SuspensionSet(k, z, float(mass), nl, "grid"))
    for k, z in history:
        k, z = float(k), float(z)
        check_set_values(k, z, mass)
        if (k, z) not in seen:
            seen.add((k, z))
            sets.append(SuspensionSet(k, z, float(mass), nl, "history"))
    if base is not None:
        for s in sets:
            s.pack_model(base)
    return sets


# ----------------------------------------------------------------------------- one trial, many packs
@dataclass
class PreparedTrial:
    """What every set shares: the zero-phase kinematics, gait events, contact and the steady
    cycle's rows ``cycle = (i0, i1)`` (``core.pipeline.prepare_batch``, computed once)."""

    cfg: PipelineConfig
    states: SegmentStates
    events: list
    contact: ContactState
    bounds: list[tuple[float, float]]
    strikes: list[float]
    cycle: tuple[int, int]
    trunk: TrunkMotion | None
    report: Any = None
    screen: Any = None
    inputs: Any = None       # the core.pipeline.BatchInputs behind the fields above

    @property
    def window(self) -> slice:
        """Rows i0..i1 (inclusive) of the analysis window (0-100 % of the gait cycle)."""
        return slice(self.cycle[0], self.cycle[1] + 1)

    @property
    def cycle_pct(self) -> np.ndarray:
        """Every frame's time as % of the pack cycle: 0 at frame i0, 100 at frame i1."""
        t = self.states.t
        i0, i1 = self.cycle
        return 100.0 * (t - t[i0]) / (t[i1] - t[i0])


def prepare_trial(frames: SegmentFrames, cfg: PipelineConfig,
                  rate_hz: float | None = None) -> PreparedTrial:
    """Jump screening, kinematics, gait events, contact and the first complete gait cycle of a
    trial, exactly as ``run_batch`` computes them with ``cfg.lag_frames = None`` (the zero-phase batch the paper
    uses; a config with a lag is refused)."""
    if cfg.lag_frames is not None:
        raise ConfigError("the sweep uses the zero-phase batch pipeline (the paper's method): "
                          f"give a config with lag_frames=None, not {cfg.lag_frames}")
    inp = prepare_batch(frames, cfg, rate_hz)
    cycle = first_cycle_rows(inp.states.t, inp.bounds)
    if cycle is None:
        raise DataError("sweep: no complete gait cycle (heel strike to heel strike of the "
                        f"{cfg.gait['cycle_foot']} foot) in the trial's {len(inp.states)} frames; "
                        "the steady pack cycle needs one")
    return PreparedTrial(cfg=cfg, states=inp.states, events=inp.events, contact=inp.contact,
                         bounds=inp.bounds, strikes=inp.strikes, cycle=cycle, trunk=inp.trunk,
                         report=inp.report, screen=inp.screen, inputs=inp)


def evaluate(prep: PreparedTrial, pack: PackModel | None) -> TrialResult:
    """``run_batch(frames, cfg.with_pack(pack), pack_cycle=True)`` on the prepared kinematics
    (``core.pipeline.finish_batch``): the steady pack cycle (eqs 4-9), reused periodically outside
    the cycle, its strap forces, the inverse dynamics (eqs 1, 3, transfer rules) and MEE per
    cycle (Aleshinsky)."""
    try:
        return finish_batch(prep.inputs, prep.cfg.with_pack(pack), pack_cycle=True,
                            cycle=prep.cycle)
    except DataError as exc:
        raise DataError(f"sweep: {exc}") from None


# ----------------------------------------------------------------------------- the tidy row
def _peak(x: np.ndarray) -> float:
    return float(np.max(np.abs(x)))


def _range(x: np.ndarray) -> float:
    return float(np.max(x) - np.min(x))


def _cycle_mean(t: np.ndarray, x: np.ndarray) -> float:
    return float(np.trapezoid(x, t) / (t[-1] - t[0]))


def _row_columns() -> tuple[str, ...]:
    cols = ["role", "label", "loaded", "k", "zeta", "K_N_per_m", "c_N_s_per_m", "K0_N_per_m",
            "pack_mass_kg", "f_n_hz", "nonlinear", "pack_converged", "pack_repeats",
            "cycle_start_s", "cycle_end_s", "n_mee_cycles", "mee_mean_J"]
    for q, unit in (("pack_Fy", "N"), ("pack_Fx", "N"), ("pack_M", "Nm")):
        cols += [f"mean_{q}_{unit}", f"peak_{q}_{unit}", f"range_{q}_{unit}",
                 f"min_{q}_{unit}", f"max_{q}_{unit}"]
    for sup in ("shoulder", "hip"):
        cols += [f"peak_{sup}_normal_N", f"peak_{sup}_tangential_N"]
    for s in SIDES:
        cols += [f"peak_ground_Fy_{s}_N", f"peak_ground_Fx_{s}_N"]
    for j in LEG_JOINTS:
        for s in SIDES:
            cols += [f"peak_{j}_{s}_vertical_N", f"peak_{j}_{s}_shear_N"]
    cols += ["mean_ground_Fy_N"] + [f"mean_joint_Fy_{j}_N" for j in LEG_JOINTS]
    cols += ["peak_u_m", "peak_u_rel_m", "range_u_rel_m", "min_u_rel_m", "max_u_rel_m",
             "position_convention", "sag_m", "pack_position_m", "min_pack_position_m",
             "max_pack_position_m", "travel_m", "frames_out_of_travel", "frames_tensile"]
    cols += [f"mee_{j}_J" for j in JOINT_NAMES]
    return tuple(cols)


#: Fixed columns of a sweep row, in CSV order; ``mee_cycle<i>_J`` (i = 1..) follow them.
ROW_COLUMNS: tuple[str, ...] = _row_columns()


def summary_row(prep: PreparedTrial, result: TrialResult, spec: SuspensionSet) -> dict[str, Any]:
    """The tidy row of one set (module docstring for every column), over the analysis window
    rows i0..i1 of ``prep``. Pack quantities are eq. 9's wrench on the trunk and eq. 7's slide;
    joint forces parent-on-child (vertical = global Y, shear = global X)."""
    w = prep.window
    t = result.t[w]
    idr = result.id
    pk = result.config.pack
    row: dict[str, Any] = {c: math.nan for c in ROW_COLUMNS}
    row.update(role=spec.role, label=spec.label, loaded=int(spec.loaded),
               nonlinear=";".join(f"{k}={v:g}" for k, v in spec.nonlinear),
               cycle_start_s=float(result.t[prep.cycle[0]]),
               cycle_end_s=float(result.t[prep.cycle[1]]),
               pack_mass_kg=float(spec.mass) if spec.loaded else 0.0)
    mee = np.asarray(result.mee.total, float)
    row["n_mee_cycles"] = int(mee.size)
    row["mee_mean_J"] = float(np.mean(mee)) if mee.size else math.nan
    for i, v in enumerate(mee):
        row[f"mee_cycle{i + 1}_J"] = float(v)
    if mee.size and result.mee.joint_names is not None:
        per = np.mean(np.asarray(result.mee.mee, float), axis=0)
        for jn, v in zip(result.mee.joint_names, per):
            row[f"mee_{jn}_J"] = float(v)
    if pk is not None:
        # k and zeta as requested (pk.zeta recomputed from b1 differs in the last bits)
        row.update(k=float(spec.k), zeta=float(spec.zeta), K_N_per_m=pk.K, c_N_s_per_m=pk.b1, K0_N_per_m=pk.K0,
                   f_n_hz=pk.natural_frequency, pack_converged=int(bool(result.pack.converged)),
                   pack_repeats=int(result.pack.cycles))
        i0 = prep.cycle[0]
        rows = result.pack_rows[w] - int(result.pack.frame[0])   # pack rows of the window frames
        F = result.pack.wrench.force[rows]
        M = result.pack.wrench.moment[rows]
        for q, unit, x in (("pack_Fy", "N", F[:, 1]), ("pack_Fx", "N", F[:, 0]),
                           ("pack_M", "Nm", M)):
            row[f"mean_{q}_{unit}"] = _cycle_mean(t, x)
            row[f"peak_{q}_{unit}"] = _peak(x)
            row[f"range_{q}_{unit}"] = _range(x)
            row[f"min_{q}_{unit}"] = float(np.min(x))
            row[f"max_{q}_{unit}"] = float(np.max(x))
        st = result.straps
        for j, sup in enumerate(("shoulder", "hip")):
            row[f"peak_{sup}_normal_N"] = _peak(st.normal[w, j])
            row[f"peak_{sup}_tangential_N"] = _peak(st.tangential[w, j])
        u = result.pack.u[rows]
        ur = result.pack.u_rel[rows]
        row.update(peak_u_m=_peak(u), peak_u_rel_m=_peak(ur), range_u_rel_m=_range(ur),
                   min_u_rel_m=float(np.min(ur)), max_u_rel_m=float(np.max(ur)))
        pos = result.pack.position[rows]
        fl = result.pack.flags[rows]
        row.update(position_convention=pk.position, sag_m=pk.sag,
                   pack_position_m=_cycle_mean(t, pos), min_pack_position_m=float(np.min(pos)),
                   max_pack_position_m=float(np.max(pos)), travel_m=pk.travel,
                   frames_out_of_travel=int(np.count_nonzero(fl & FLAG_OUT_OF_TRAVEL)),
                   frames_tensile=int(np.count_nonzero(fl & FLAG_TENSILE)))
    gf = idr.ground_force[w]
    for f, s in enumerate(SIDES):
        row[f"peak_ground_Fy_{s}_N"] = _peak(gf[:, f, 1])
        row[f"peak_ground_Fx_{s}_N"] = _peak(gf[:, f, 0])
    row["mean_ground_Fy_N"] = _cycle_mean(t, idr.total_ground_force[w, 1])
    jf = idr.joint_force[w]
    for jn in LEG_JOINTS:
        both = np.zeros(len(t))
        for s in SIDES:
            j = idr.joint(f"{jn}_{s}")
            row[f"peak_{jn}_{s}_vertical_N"] = _peak(jf[:, j, 1])
            row[f"peak_{jn}_{s}_shear_N"] = _peak(jf[:, j, 0])
            both = both + jf[:, j, 1]
        row[f"mean_joint_Fy_{jn}_N"] = _cycle_mean(t, both)
    return row


# ----------------------------------------------------------------------------- time histories
def history_columns() -> tuple[str, ...]:
    """Columns of a time-history table (:func:`history_table`)."""
    cols = ["t_s", "cycle_pct", "in_cycle", "stance_r", "stance_l",
            "u_m", "u_rel_m", "pack_position_m", "pack_flags", "ud_m_per_s", "F_xp_N", "F_yp_N", "M_zp_Nm",
            "pack_Fx_N", "pack_Fy_N", "pack_M_Nm",
            "shoulder_normal_N", "shoulder_tangential_N", "hip_normal_N", "hip_tangential_N"]
    for s in SIDES:
        cols += [f"ground_Fx_{s}_N", f"ground_Fy_{s}_N", f"ground_M_{s}_Nm"]
    cols += ["total_ground_Fx_N", "total_ground_Fy_N"]
    for j in LEG_JOINTS:
        for s in SIDES:
            cols += [f"{j}_{s}_shear_N", f"{j}_{s}_vertical_N", f"{j}_{s}_moment_Nm"]
    cols += ["joint_power_abs_sum_W"]
    return tuple(cols)


def history_table(prep: PreparedTrial, result: TrialResult) -> dict[str, np.ndarray]:
    """Every frame of the trial for one set (columns :func:`history_columns`): pack slide and
    forces (pack frame on the pack, eqs 6-7, and on the trunk, eq. 9; NaN when unloaded), strap
    forces, ground force and moment (about the ankle) per foot, hip/knee/ankle forces (parent on
    child; shear = global X, vertical = global Y) and moments, sum of |joint power|.
    ``cycle_pct``: 0 at frame i0, 100 at frame i1 of the steady cycle (``in_cycle`` = 1 there)."""
    n = len(result.t)
    nan = np.full(n, np.nan)
    pct = prep.cycle_pct
    out: dict[str, np.ndarray] = {
        "t_s": result.t.copy(), "cycle_pct": pct,
        "in_cycle": ((np.arange(n) >= prep.cycle[0]) & (np.arange(n) <= prep.cycle[1])).astype(float),
        "stance_r": result.contact.stance[:, 0].astype(float),
        "stance_l": result.contact.stance[:, 1].astype(float)}
    if result.pack is not None:
        r = result.pack_rows - int(result.pack.frame[0])
        p = result.pack
        out.update(u_m=p.u[r], u_rel_m=p.u_rel[r], pack_position_m=p.position[r],
                   pack_flags=p.flags[r].astype(float), ud_m_per_s=p.ud[r], F_xp_N=p.F_xp[r],
                   F_yp_N=p.F_yp[r], M_zp_Nm=p.M_zp[r], pack_Fx_N=p.wrench.force[r, 0],
                   pack_Fy_N=p.wrench.force[r, 1], pack_M_Nm=p.wrench.moment[r])
        st = result.straps
        out.update(shoulder_normal_N=st.normal[:, 0], shoulder_tangential_N=st.tangential[:, 0],
                   hip_normal_N=st.normal[:, 1], hip_tangential_N=st.tangential[:, 1])
    idr = result.id
    for f, s in enumerate(SIDES):
        out[f"ground_Fx_{s}_N"] = idr.ground_force[:, f, 0]
        out[f"ground_Fy_{s}_N"] = idr.ground_force[:, f, 1]
        out[f"ground_M_{s}_Nm"] = idr.ground_moment[:, f]
    out["total_ground_Fx_N"] = idr.total_ground_force[:, 0]
    out["total_ground_Fy_N"] = idr.total_ground_force[:, 1]
    for jn in LEG_JOINTS:
        for s in SIDES:
            j = idr.joint(f"{jn}_{s}")
            out[f"{jn}_{s}_shear_N"] = idr.joint_force[:, j, 0]
            out[f"{jn}_{s}_vertical_N"] = idr.joint_force[:, j, 1]
            out[f"{jn}_{s}_moment_Nm"] = idr.joint_moment[:, j]
    out["joint_power_abs_sum_W"] = np.sum(np.abs(idr.joint_power), axis=1)
    return {c: np.asarray(out.get(c, nan), float) for c in history_columns()}


# ----------------------------------------------------------------------------- the sweep
@dataclass
class SweepResult:
    """Rows (one dict per set, in set order), histories {label: table} for the chosen sets, and
    timing: wall_s of the set evaluations, workers used, prepare_s (kinematics once)."""

    sets: list[SuspensionSet]
    rows: list[dict[str, Any]]
    histories: dict[str, dict[str, np.ndarray]]
    prepare_s: float
    wall_s: float
    workers: int
    frames: int
    mee_cycles: int = 0
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def columns(self) -> tuple[str, ...]:
        return ROW_COLUMNS + tuple(f"mee_cycle{i + 1}_J" for i in range(self.mee_cycles))


_WORKER: dict[str, Any] = {}


def _run_one(prep: PreparedTrial, base: PackModel, spec: SuspensionSet, want_history: bool):
    res = evaluate(prep, spec.pack_model(base))
    row = summary_row(prep, res, spec)
    return row, (history_table(prep, res) if want_history else None)


def _worker_init(prep: PreparedTrial, base: PackModel) -> None:
    _WORKER["prep"] = prep
    _WORKER["base"] = base


def _worker_chunk(tasks):
    prep, base = _WORKER["prep"], _WORKER["base"]
    return [_run_one(prep, base, spec, h) for spec, h in tasks]


def available_cores() -> int:
    """Cores this process may run on (affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


#: ``workers=None`` runs serially when the estimated serial time is below this (s): starting
#: worker processes costs ~0.05-0.1 s each on this machine (bench/bench_sweep.py).
AUTO_SERIAL_BELOW_S = 0.5


def run_sweep(prep: PreparedTrial, sets: Sequence[SuspensionSet], base: PackModel, *,
              history: Iterable[str] = (), workers: int | None = None) -> SweepResult:
    """Evaluate every set on the prepared trial (same kinematics) and collect the tidy rows and
    the time histories of the sets whose label is in ``history`` ("unloaded" included).

    ``workers``: 1 = serial in this process; N > 1 = N worker processes (fork; worker w evaluates
    sets w, w + N, ...); None = automatic: the first loaded set is timed, and the rest run
    serially if the estimate for all of them is under AUTO_SERIAL_BELOW_S seconds, else over
    min(cores, sets) processes. Rows come back in set order either way, identical numbers."""
    sets = list(sets)
    if not sets:
        raise ConfigError("sweep: no parameter sets")
    want = set(history)
    labels = {s.label for s in sets}
    missing = sorted(want - labels)
    if missing:
        raise ConfigError(f"sweep: history requested for {missing}, which are not sets of the "
                          f"sweep (sets: {sorted(labels)})")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ConfigError(f"workers = {workers!r}: expected an integer >= 1")
    tasks = [(s, s.label in want) for s in sets]
    t0 = time.perf_counter()
    out: list = []
    if workers is None:
        # time the sets up to and including the first loaded one (the unloaded set is cheap)
        n0 = next((i for i, s in enumerate(sets) if s.loaded), 0) + 1
        for tk in tasks[:n0]:
            t1 = time.perf_counter()
            out.append(_run_one(prep, base, *tk))
            per_set = time.perf_counter() - t1
        rest = tasks[n0:]
        cores = available_cores()
        n_workers = 1 if (per_set * len(rest) < AUTO_SERIAL_BELOW_S or cores < 2
                          or len(rest) < 2) else min(cores, len(rest))
    else:
        rest = tasks
        n_workers = min(workers, len(tasks))
    if n_workers <= 1:
        out.extend(_run_one(prep, base, *tk) for tk in rest)
    else:
        out.extend(_parallel(prep, base, rest, n_workers))
    wall = time.perf_counter() - t0
    rows = [r for r, _ in out]
    hist = {s.label: h for s, (_, h) in zip(sets, out) if h is not None}
    ncyc = max(int(r["n_mee_cycles"]) for r in rows)
    return SweepResult(sets=sets, rows=rows, histories=hist, prepare_s=math.nan, wall_s=wall,
                       workers=max(1, n_workers), frames=len(prep.states), mee_cycles=ncyc)


def _parallel(prep, base, tasks, n_workers):
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    methods = mp.get_all_start_methods()
    ctx = mp.get_context("fork" if "fork" in methods else "spawn")
    # interleaved chunks (worker w gets sets w, w + n, ...): soft, lightly damped sets need
    # more repeats to reach the steady cycle and sit together on the grid
    n = min(n_workers, len(tasks))
    chunks = [tasks[w::n] for w in range(n)]
    with ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_worker_init,
                             initargs=(prep, base)) as ex:
        parts = list(ex.map(_worker_chunk, chunks))
    out = [None] * len(tasks)
    for w, part in enumerate(parts):
        out[w::n] = part
    return out


def sweep_trial(frames: SegmentFrames, cfg: PipelineConfig, sets: Sequence[SuspensionSet],
                base: PackModel, *, history: Iterable[str] = (),
                workers: int | None = None) -> SweepResult:
    """:func:`prepare_trial` once, then :func:`run_sweep`; ``prepare_s`` is the kinematics time."""
    t0 = time.perf_counter()
    prep = prepare_trial(frames, cfg)
    prep_s = time.perf_counter() - t0
    res = run_sweep(prep, sets, base, history=history, workers=workers)
    res.prepare_s = prep_s
    t = prep.states.t
    i0, i1 = prep.cycle
    pel = prep.states.index("pelvis") if "pelvis" in prep.states.names else 0
    res.info.update(cycle_rows=[int(i0), int(i1)], cycle_s=[float(t[i0]), float(t[i1])],
                    mee_cycles_s=[list(map(float, b)) for b in prep.bounds],
                    rate_hz=float(estimate_rate(t)),
                    pelvis_mean_vx_m_per_s=float(np.mean(prep.states.com_vel[i0:i1 + 1, pel, 0])),
                    events=[(e.foot, e.kind, float(e.t)) for e in prep.events])
    return res




__all__ = ["SuspensionSet", "PreparedTrial", "SweepResult", "parameter_grid", "prepare_trial",
           "evaluate", "summary_row", "history_table", "history_columns", "run_sweep",
           "sweep_trial", "check_nonlinear", "check_set_values", "ROW_COLUMNS", "NONLINEAR_KEYS",
           "PAPER_K", "PAPER_ZETA", "PAPER_HISTORY", "LEG_JOINTS", "JOINT_NAMES", "SIDES",
           "available_cores", "AUTO_SERIAL_BELOW_S"]
