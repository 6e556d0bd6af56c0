"""Kinematics-only ground reactions and joint moments against measurements (no rclpy).

What is compared (docs/validation.md explains the choices and gives the numbers):

* **Prediction**: :func:`core.pipeline.run_batch` zero-phase (``lag=None``), pack off; the ground
  reaction per foot and in total from MODEL.md eqs (3a), (3b) and the double-support transfer
  rules, the joint moments from eqs (1a), (1b).
* **Measured ground reaction per foot**, sagittal axes (X forward, Y up): the OpenSim GRF .mot
  (one force per foot already) or a C3D's plates, each plate given to the foot whose heel-toe
  line its CoP follows (io/segments.assign_plates_to_feet) and summed per foot
  (io/segments.plates_by_foot).
* **Filtering** (:func:`lowpass_plates`, default ``grf_cutoff="match"``): the plate forces are
  low-passed with the kinematics' zero-phase Butterworth (same cut-off and order), so both sides
  have the same bandwidth; ``grf_cutoff=None`` compares the raw plates (both are reported).
* **Resampling** (:func:`plates_to_frames`): the plates' samples are **averaged over each marker
  frame's interval** [t_k - dt/2, t_k + dt/2) (a box-car anti-alias filter; linear interpolation
  would alias the impact transients); the CoP is the vertical-force-weighted mean over the
  loaded samples of the interval. A frame whose interval is not wholly inside the plate record
  is NaN (not compared).
* **Masks** (:func:`comparison_masks`), all restricted to frames the inverse dynamics solved and
  outside the kinematics' filter-edge bands (``KinematicsReport.edge``: ``edge_frames`` =
  the frames the slowest Butterworth pole needs to decay to 1 %, at each end of each valid run;
  21 frames at 60 Hz, 81 at 250 Hz):
  - a foot's numbers use frames where that foot is on a plate or in the air: each stance run of
    the foot **as the kinematics detects it** is "on a plate" when the measured plates of that
    foot are loaded (> ``threshold``) in at least half of its frames; the frames of every other
    stance run, widened by ``margin_s`` on each side (so a late or early kinematic event cannot
    let an off-plate contact in), are left out;
  - partial contacts (a C3D plate the foot stood on only partly, a measured CoP leaving the
    foot: :func:`cop_off_foot_stances`) leave their kinematic stance run out the same way,
    counted (``Masks.partial``, ``summary["partial_contacts"]``);
  - the total uses frames where both feet's masks hold, i.e. every foot the kinematics puts in
    stance is on a plate (and no off-plate contact is near).
* **Metrics** (:func:`compare`): Pearson r, RMSE in N and in % of body weight (m g, g = 9.81);
  per-foot CoP RMSE (mm, fore-aft) over masked frames where the measured foot carries more than
  10 % BW and the prediction has a CoP.
* **Joint moments** against OpenSim's inverse dynamics (:func:`compare_moments`): OpenSim's
  ``hip_flexion_{s}_moment``, ``knee_angle_{s}_moment``, ``ankle_angle_{s}_moment`` are the
  generalized forces of rotations about the joint's +Z axis, which in OpenSim's Y-up, X-forward
  frame points to the subject's right, like ours: hip flexion, knee extension (gait2354's
  knee_angle is negative in flexion) and ankle dorsiflexion are all counter-clockwise rotations of
  the child seen with +Z towards the viewer, and the generalized force is the load the parent
  applies on the child. So ours (moment of the parent on the child, CCW about +Z) = **+1 x**
  OpenSim's for all six with gait2354/2392 (:data:`MOMENT_SIGNS`); another model's coordinates
  (e.g. Rajagopal's knee, flexion positive: -1) are read from its .osim by
  :func:`moment_mapping` (io/osim_model.moment_sign), and the mapping used is reported. The
  reference is interpolated linearly onto our frames inside its time range.
* **Fitted parameters** (:func:`fit_transfer`): the constant heel-strike / toe-off time offsets
  of the kinematic events (force-plate event minus kinematic event) and ``r_to`` (minimising the
  per-foot fore-aft RMSE) of one trial; they are reported on the *other* trial
  (docs/validation.md, loadcarriage_ros/studies/validation/loo.py: leave-one-trial-out), never on the one fitted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ...core.constants import G
from ...core.errors import DataError
from ...core.gait import GaitEvent, contact_state
from ...core.inverse_dynamics import IDResult, inverse_dynamics
from ...core.pipeline import PipelineConfig, TrialResult, run_batch
from ...io.opensim import ForcePlateData


#: ours = sign * OpenSim's generalized force (see module docstring).
MOMENT_SIGNS: dict[str, tuple[str, float]] = {
    f"{j}_{s}": (f"{col}_{s}_moment", 1.0)
    for s in ("r", "l")
    for j, col in (("hip", "hip_flexion"), ("knee", "knee_angle"), ("ankle", "ankle_angle"))
}


# ------------------------------------------------------------------------------------------
# measured ground reaction on the marker frames
# ------------------------------------------------------------------------------------------
@dataclass
class MeasuredGRF:
    """Measured ground reaction per foot (r, l) on the marker frames, sagittal axes.

    force (N, 2, 2) [frame, foot, (x fore-aft, y vertical)], N; cop_x (N, 2) fore-aft CoP, m
    (NaN where the foot is unloaded); loaded (N, 2) bool, vertical > threshold;
    complete (N,) bool, the frame's interval lies wholly inside the plate record.
    """

    t: np.ndarray
    force: np.ndarray
    cop_x: np.ndarray
    loaded: np.ndarray
    complete: np.ndarray
    source: str = "<memory>"


def plates_to_frames(fp: ForcePlateData, t: np.ndarray, *, threshold: float = 20.0) -> MeasuredGRF:
    """Average per-foot sagittal plates (names ("r", "l"), axes fwd/up/right, ``up="+Y"``) over
    each marker frame's interval (module docstring); the CoP is Fy-weighted over loaded samples.
    No MODEL.md equation (measurement resampling)."""
    if tuple(fp.names) != ("r", "l"):
        raise DataError(f"{fp.source}: plates_to_frames needs per-foot plates named ('r', 'l'), "
                        f"got {fp.names}")
    if fp.up != "+Y":
        raise DataError(f"{fp.source}: plates_to_frames needs sagittal plates (up +Y), got "
                        f"{fp.up}")
    t = np.asarray(t, float)
    n = t.size
    if n < 2:
        raise DataError(f"{fp.source}: need at least 2 marker frames to resample plates")
    dt = np.diff(t)
    lo = np.concatenate([[t[0] - dt[0] / 2], t[:-1] + dt / 2])
    hi = np.concatenate([t[:-1] + dt / 2, [t[-1] + dt[-1] / 2]])
    ts = fp.t
    half = 0.5 / fp.rate if math.isfinite(fp.rate) and fp.rate > 0 else \
        0.5 * float(np.median(np.diff(ts)))
    complete = (lo >= ts[0] - half) & (hi <= ts[-1] + half)
    a = np.searchsorted(ts, lo, side="left")
    b = np.searchsorted(ts, hi, side="left")
    cnt = (b - a).astype(float)
    complete &= cnt > 0
    fxy = np.nan_to_num(fp.force[:, :, :2], nan=0.0)      # (S, 2, 2)
    fy = fxy[:, :, 1]
    cop = fp.cop[:, :, 0]
    ok = np.isfinite(cop) & (fy > threshold)
    wc = np.where(ok, fy * np.nan_to_num(cop), 0.0)
    w = np.where(ok, fy, 0.0)

    def csum(x):
        return np.concatenate([np.zeros((1,) + x.shape[1:]), np.cumsum(x, axis=0)], axis=0)

    cf, cwc, cw = csum(fxy), csum(wc), csum(w)
    with np.errstate(invalid="ignore", divide="ignore"):
        force = (cf[b] - cf[a]) / cnt[:, None, None]
        cop_x = (cwc[b] - cwc[a]) / (cw[b] - cw[a])
    force[~complete] = np.nan
    loaded = force[:, :, 1] > threshold
    cop_x[~loaded] = np.nan
    cop_x[~complete] = np.nan
    return MeasuredGRF(t=t, force=force, cop_x=cop_x, loaded=loaded & complete[:, None],
                       complete=complete, source=fp.source)


def lowpass_plates(fp: ForcePlateData, cutoff_hz: float | None, order: int = 4) -> ForcePlateData:
    """The plates' forces low-passed like the kinematics: zero-phase Butterworth of ``order``
    at ``cutoff_hz`` (single-pass design, run forward and backward; scipy ``sosfiltfilt``).

    Matching the ground reaction's bandwidth to the kinematics' is the usual practice when
    forces and motion are combined or compared (Kristianslund, Krosshaug & van den Bogert 2012,
    J Biomech 45:666): the prediction cannot hold what the 6 Hz kinematics removed, so an
    unfiltered plate would measure the filter, not the model. CoP and free moment are kept as
    recorded (they are read where the foot is loaded). ``cutoff_hz=None`` returns ``fp``.
    No MODEL.md equation (the kinematics' filter, MODEL.md Experiment: 6 Hz)."""
    if cutoff_hz is None:
        return fp
    from scipy.signal import butter, sosfiltfilt

    t = np.asarray(fp.t, float)
    if t.size < 16:
        raise DataError(f"{fp.source}: {t.size} plate samples, too few to low-pass")
    # the rate from the record's span: OpenSim .mot times are rounded (gait2354: 3 decimals at
    # 600 Hz), so the median step misreads it; the samples must lie on a uniform grid
    rate = (t.size - 1) / (t[-1] - t[0])
    dev = np.max(np.abs(t - (t[0] + np.arange(t.size) / rate)))
    if dev > 0.5 / rate:
        raise DataError(f"{fp.source}: plate samples are not uniformly spaced (a sample is "
                        f"{dev * 1e3:.2f} ms off the {rate:.4g} Hz grid); cannot low-pass")
    if not 0 < cutoff_hz < rate / 2:
        raise DataError(f"{fp.source}: plate low-pass cut-off {cutoff_hz} Hz outside "
                        f"(0, {rate / 2:g}) Hz")
    sos = butter(int(order), cutoff_hz / (rate / 2.0), output="sos")
    f = np.nan_to_num(fp.force, nan=0.0)
    padlen = min(f.shape[0] - 1, 3 * int(rate / cutoff_hz))
    ff = sosfiltfilt(sos, f, axis=0, padtype="odd", padlen=padlen)
    return ForcePlateData(t=fp.t, names=fp.names, force=ff, cop=fp.cop, moment=fp.moment,
                          up=fp.up, rate=fp.rate, corners=fp.corners,
                          loaded_threshold=fp.loaded_threshold, baseline=fp.baseline,
                          source=fp.source, meta=dict(fp.meta, lowpass_hz=cutoff_hz))


def true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs [a, b) of True."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(int))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


@dataclass
class Masks:
    """Frames compared (module docstring). ``foot`` (N, 2); ``total`` (N,); ``base`` (N,):
    solved by the ID, outside the filter edges and with complete plate data;
    ``off_plate`` lists the kinematic stance runs (foot, t_start, t_end) left out."""

    base: np.ndarray
    foot: np.ndarray
    total: np.ndarray
    edge: np.ndarray
    off_plate: list = field(default_factory=list)
    partial: list = field(default_factory=list)

    def counts(self) -> dict[str, int]:
        return {"base": int(self.base.sum()), "right": int(self.foot[:, 0].sum()),
                "left": int(self.foot[:, 1].sum()), "total": int(self.total.sum()),
                "edge": int(self.edge.sum()), "partial_stances": len(self.partial)}


def cop_off_foot_stances(res: TrialResult, meas: MeasuredGRF, *, margin_m: float = 0.05,
                         fraction: float = 0.25, min_bw: float = 0.1) -> list[tuple]:
    """Stances whose measured CoP leaves the foot: [(foot, t_start, t_end, reason)].

    For each kinematic stance run of a foot, over its frames where the measured foot carries
    more than ``min_bw`` of body weight, the measured fore-aft CoP is compared with the foot's
    heel-to-toe extent (the foot segment's filtered endpoints) widened by ``margin_m`` (the
    toes and the heel pad reach beyond the markers); more than ``fraction`` of those frames
    outside means the plate is not measuring that foot alone (two feet on one plate, a foot
    partly off it, a plate given to the wrong foot). No MODEL.md equation (measurement check)."""
    s = res.states
    bw = float(res.config.body.body_mass) * G
    stance = np.asarray(res.contact.stance, bool)
    out = []
    for j, nm in enumerate(("r", "l")):
        k = s.names.index(f"foot_{nm}")
        hx, tx = s.proximal[:, k, 0], s.distal[:, k, 0]
        lo, hi = np.minimum(hx, tx) - margin_m, np.maximum(hx, tx) + margin_m
        c = meas.cop_x[:, j]
        load = (np.nan_to_num(meas.force[:, j, 1]) > min_bw * bw) & np.isfinite(c)
        for a, b in true_runs(stance[:, j]):
            L = load[a:b]
            if L.sum() < 3:
                continue
            out_ = ((c[a:b] < lo[a:b]) | (c[a:b] > hi[a:b]))[L]
            if out_.mean() > fraction:
                out.append((nm, float(s.t[a]), float(s.t[b - 1]),
                            f"measured CoP off the foot (+/- {100 * margin_m:.0f} cm) in "
                            f"{100 * out_.mean():.0f} % of its loaded frames"))
    return out


def comparison_masks(res: TrialResult, meas: MeasuredGRF, *, margin_s: float = 0.1,
                     on_fraction: float = 0.5, partial: list | None = None) -> Masks:
    """The masks of the module docstring, from the kinematic contact state and the plates.
    ``partial``: measured contacts known to be partial, [(foot, t_on, t_off, reason)] (a C3D
    plate the foot stood on only partly, :func:`io.segments.plate_contacts`; a CoP leaving the
    foot, :func:`cop_off_foot_stances`): every kinematic stance run of that foot overlapping
    one is left out like an off-plate step (widened by ``margin_s``) and listed in
    ``Masks.partial``. No MODEL.md equation."""
    n = len(res.states)
    edge = np.zeros(n, bool) if res.report is None or res.report.edge is None \
        else np.asarray(res.report.edge, bool)
    base = ~res.id.rejected & ~edge & meas.complete & np.asarray(res.states.valid, bool)
    stance = np.asarray(res.contact.stance, bool)
    t = res.states.t
    foot = np.zeros((n, 2), bool)
    off = []
    part = []
    for j, nm in enumerate(("r", "l")):
        keep = base.copy()
        for a, b in true_runs(stance[:, j]):
            near = (t >= t[a] - margin_s) & (t <= t[b - 1] + margin_s)
            if meas.loaded[a:b, j].mean() < on_fraction:
                keep &= ~near
                off.append((nm, float(t[a]), float(t[b - 1])))
                continue
            why = [r for f, on, off_, r in (partial or [])
                   if f == nm and on <= t[b - 1] and off_ >= t[a]]
            if why:
                keep &= ~near
                part.append((nm, float(t[a]), float(t[b - 1]), why[0]))
        foot[:, j] = keep
    return Masks(base=base, foot=foot, total=foot.all(axis=1), edge=edge, off_plate=off,
                 partial=part)


# ------------------------------------------------------------------------------------------
# metrics
# ------------------------------------------------------------------------------------------
def _stats(pred: np.ndarray, meas: np.ndarray, bw: float | None = None) -> dict[str, float]:
    """Pearson r and RMSE (and RMSE in % BW when ``bw`` is given) of two 1-D series."""
    pred, meas = np.asarray(pred, float), np.asarray(meas, float)
    ok = np.isfinite(pred) & np.isfinite(meas)
    if ok.sum() < 3:
        out = {"r": float("nan"), "rmse_n" if bw else "rmse_nm": float("nan")}
        if bw:
            out["rmse_bw_pct"] = float("nan")
        return out
    p, m = pred[ok], meas[ok]
    rmse = float(np.sqrt(np.mean((p - m) ** 2)))
    r = float(np.corrcoef(p, m)[0, 1]) if np.std(p) > 0 and np.std(m) > 0 else float("nan")
    if bw:
        return {"r": r, "rmse_n": rmse, "rmse_bw_pct": 100.0 * rmse / bw}
    return {"r": r, "rmse_nm": rmse}


def compare_grf(idr: IDResult, meas: MeasuredGRF, masks: Masks, body_mass: float,
                *, cop_min_bw: float = 0.1) -> dict[str, Any]:
    """Per-foot and total fore-aft/vertical force statistics and per-foot CoP RMSE (mm).
    Compares eq. (3a) (total) and the transfer-rule split (MODEL.md, double support)."""
    bw = body_mass * G
    out: dict[str, Any] = {}
    tot_p = idr.total_ground_force
    tot_m = meas.force.sum(axis=1)
    sel = masks.total
    out["total"] = {"vertical": _stats(tot_p[sel, 1], tot_m[sel, 1], bw),
                    "ap": _stats(tot_p[sel, 0], tot_m[sel, 0], bw)}
    for j, side in enumerate(("right", "left")):
        s = masks.foot[:, j]
        d = {"vertical": _stats(idr.ground_force[s, j, 1], meas.force[s, j, 1], bw),
             "ap": _stats(idr.ground_force[s, j, 0], meas.force[s, j, 0], bw)}
        cs = s & (meas.force[:, j, 1] > cop_min_bw * bw) & np.isfinite(idr.cop[:, j, 0]) \
            & np.isfinite(meas.cop_x[:, j])
        e = idr.cop[cs, j, 0] - meas.cop_x[cs, j]
        d["cop_rmse_mm"] = float(1e3 * np.sqrt(np.mean(e ** 2))) if cs.sum() >= 3 else float("nan")
        out[side] = d
    return out


def moment_mapping(model=None) -> dict[str, tuple[str, float, str]]:
    """{joint: (OpenSim column, sign, reason)}: ours = sign x OpenSim's generalized force.

    ``model``: an OpenSim model (path or :class:`io.osim_model.OsimModel`) whose coordinates'
    ranges and joint axes decide each sign (:func:`io.osim_model.moment_sign`: gait2354/2392
    knee flexion negative -> +1, Rajagopal knee flexion positive -> -1); None assumes the
    gait2354/2392 convention (:data:`MOMENT_SIGNS`, +1 for all) and says so."""
    from ...io.osim_model import OsimModel, moment_sign, read_osim

    m = None if model is None else (model if isinstance(model, OsimModel) else read_osim(model))
    out = {}
    for joint, (col, _) in MOMENT_SIGNS.items():
        j, side = joint.rsplit("_", 1)
        sign, why = moment_sign(m, j, side)
        out[joint] = (col, sign, why)
    return out


def compare_moments(idr: IDResult, t: np.ndarray, ref, mask: np.ndarray,
                    mapping: dict | None = None) -> dict[str, dict]:
    """Sagittal joint moments against an OpenSim ID table (module docstring for the signs;
    ``mapping`` from :func:`moment_mapping`, default the gait2354 convention). Each entry holds
    r, RMSE and the ``sign`` applied. Compares eq. (1b) joint moments."""
    t = np.asarray(t, float)
    inside = (t >= ref.time[0]) & (t <= ref.time[-1]) & np.asarray(mask, bool)
    mapping = mapping if mapping is not None else {
        j: (c, sg, "gait2354/2392 convention assumed") for j, (c, sg) in MOMENT_SIGNS.items()}
    out = {}
    for joint, (col, sign, _why) in mapping.items():
        if joint not in idr.joint_names:
            continue
        y = np.interp(t[inside], ref.time, ref[col]) * sign
        x = idr.joint_moment[inside, idr.joint(joint)]
        out[joint] = dict(_stats(x, y), sign=sign)
    return out


# ------------------------------------------------------------------------------------------
# whole validation
# ------------------------------------------------------------------------------------------
@dataclass
class Validation:
    """What :func:`validate_trial` computed: the summary dict (JSON shape of the issue), the
    pipeline result, the measured GRF on the frames, the masks and the reference table."""

    summary: dict
    result: TrialResult
    measured: MeasuredGRF
    masks: Masks
    body_mass: float
    idr: IDResult
    plates: ForcePlateData | None = None
    moment_map: dict | None = None


def zero_phase_no_pack(cfg: PipelineConfig) -> PipelineConfig:
    """The configuration validation runs: zero-phase kinematics, no pack."""
    return cfg.with_lag(None).with_pack(None)


def validate_trial(frames, cfg: PipelineConfig, plates_foot: ForcePlateData, *,
                   reference=None, margin_s: float = 0.1, threshold: float = 20.0,
                   result: TrialResult | None = None, id_params: dict | None = None,
                   grf_cutoff: float | None | str = "match", hs_offset_s: float = 0.0,
                   to_offset_s: float = 0.0, moment_map: dict | None = None,
                   partial_contacts: bool = True,
                   exclude: np.ndarray | None = None) -> Validation:
    """Run the batch pipeline (zero-phase, pack off) and compare with the plates (and an OpenSim
    ID table ``reference``). ``plates_foot``: per-foot sagittal plates (names r, l).
    ``id_params`` overrides transfer / r_to / cop_rule for the ID on the same kinematics.
    ``grf_cutoff``: "match" (default) low-passes the plates at the kinematics' cut-off and
    order (:func:`lowpass_plates`), a number at that cut-off, None leaves them raw.
    ``hs_offset_s`` / ``to_offset_s``: constant shifts of the kinematic event times
    (:func:`shift_events`; fitted on another trial by :func:`fit_transfer`).
    ``partial_contacts``: leave out the stances whose measured contact is partial
    (``plates_foot.meta["partial_contacts"]`` from a C3D's plate outlines, and the CoP leaving
    the foot, :func:`cop_off_foot_stances`); counted in ``summary["partial_contacts"]``.
    ``exclude``: (N,) frames also left out of every comparison (to compare settings whose
    filter edges differ on the same frames)."""
    cfg = zero_phase_no_pack(cfg)
    res = result if result is not None else run_batch(frames, cfg)
    if hs_offset_s or to_offset_s:
        events = shift_events(res.events, hs_offset_s, to_offset_s)
        contact = contact_state(events, res.states.t, predict=False, **cfg.contact_params)
        res = replace(res, events=events, contact=contact,
                      id=inverse_dynamics(cfg.body, res.states, contact, None, **cfg.id_params))
    idr = res.id
    if id_params:
        p = dict(cfg.id_params, **id_params)
        idr = inverse_dynamics(cfg.body, res.states, res.contact, None, **p)
    cut = cfg.cutoff_hz if grf_cutoff == "match" else grf_cutoff
    meas = plates_to_frames(lowpass_plates(plates_foot, cut, cfg.order), res.states.t,
                            threshold=threshold)
    partial = None
    if partial_contacts:
        partial = list(plates_foot.meta.get("partial_contacts", [])) + \
            cop_off_foot_stances(res, meas)
    masks = comparison_masks(res, meas, margin_s=margin_s, partial=partial)
    if exclude is not None:
        ex = np.asarray(exclude, bool)
        if ex.shape != masks.base.shape:
            raise DataError(f"validate_trial: exclude has {ex.shape}, expected "
                            f"{masks.base.shape}")
        masks.base &= ~ex
        masks.foot &= ~ex[:, None]
        masks.total &= ~ex
    masks.base &= ~idr.rejected
    masks.foot &= ~idr.rejected[:, None]
    masks.total &= ~idr.rejected
    mass = float(cfg.body.body_mass)
    summary = compare_grf(idr, meas, masks, mass)
    summary["moments"] = {} if reference is None else compare_moments(
        idr, res.states.t, reference, masks.base, moment_map)
    summary["frames"] = int(masks.total.sum())
    summary["partial_contacts"] = {
        "count": len(masks.partial),
        "stances": [{"foot": f, "t_start": a, "t_end": b, "why": w}
                    for f, a, b, w in masks.partial]}
    return Validation(summary=summary, result=res, measured=meas, masks=masks, body_mass=mass,
                      idr=idr, plates=plates_foot, moment_map=moment_map)


def measured_ground_id(val: Validation, *, threshold: float = 20.0) -> IDResult:
    """Our inverse dynamics driven by the MEASURED ground reactions (traditional bottom-up ID,
    ``core.inverse_dynamics(..., ground=(force, cop))``, MODEL.md eqs 1a, 1b): the plates'
    per-foot force on the frames and their fore-aft CoP on the floor (``floor_y``); a foot at or
    below ``threshold`` N is unloaded (zero force). Compared with OpenSim's moments it isolates
    the model's differences from those of the predicted ground reaction."""
    res, meas = val.result, val.measured
    cfg = res.config
    F = np.array(meas.force, float)
    loaded = np.nan_to_num(F[:, :, 1], nan=0.0) > threshold
    F[~loaded] = 0.0
    cop = np.zeros_like(F)
    cop[..., 0] = np.where(loaded, meas.cop_x, 0.0)
    cop[..., 1] = np.where(loaded, res.states.floor_y, 0.0)
    return inverse_dynamics(cfg.body, res.states, res.contact, None, **cfg.id_params,
                            ground=(F, cop))


# ------------------------------------------------------------------------------------------
# gait events: kinematic vs force plate, and the fitted transfer parameters

def plate_driven_moments(val: Validation, reference, moment_map=None, *,
                         threshold: float = 20.0) -> dict[str, dict[str, float]]:
    """Joint moments of our inverse dynamics driven by the measured plates
    (:func:`measured_ground_id`, eqs 1a/1b) against OpenSim's (``reference``), over the frames
    ``val`` compares that the plate-driven recursion solved: {joint: {r, rmse_nm, ...}} as
    :func:`compare_moments`. Separates the kinematics-and-segment-model part of the moment
    error from the predicted ground reactions' part (``val.summary["moments"]``)."""
    idm = measured_ground_id(val, threshold=threshold)
    return compare_moments(idm, val.result.states.t, reference, val.masks.base & ~idm.rejected,
                           moment_map)

# ------------------------------------------------------------------------------------------
def shift_events(events: list[GaitEvent], hs_offset_s: float = 0.0,
                 to_offset_s: float = 0.0) -> list[GaitEvent]:
    """Events with their times shifted by a constant per kind (positive = later): the same as
    ``core.gait``'s ``hs_offset_s`` / ``to_offset_s`` (the detection frame is kept).
    No MODEL.md equation."""
    off = {"HS": float(hs_offset_s), "TO": float(to_offset_s)}
    return sorted((replace(e, t=e.t + off[e.kind]) for e in events), key=lambda e: e.t)


def plate_events(plates_foot: ForcePlateData, threshold: float = 20.0) -> list[tuple]:
    """Force-plate events per foot: (t, foot, kind), HS = vertical rising above ``threshold``,
    TO = falling to it or below (a contact already loaded at the record's first sample, or
    still loaded at its last, gives no event there). No MODEL.md equation."""
    v = np.nan_to_num(plates_foot.vertical, nan=0.0)
    t = plates_foot.t
    out = []
    for k, foot in enumerate(plates_foot.names):
        on = v[:, k] > threshold
        d = np.diff(on.astype(int))
        out += [(float(t[i + 1]), foot, "HS") for i in np.flatnonzero(d == 1)]
        out += [(float(t[i + 1]), foot, "TO") for i in np.flatnonzero(d == -1)]
    return sorted(out)


def event_errors(events: list[GaitEvent], plate_ev: list[tuple], *, max_dt: float = 0.1,
                 valid_t: np.ndarray | None = None) -> list[tuple]:
    """Kinematic events matched to force-plate events of the same foot and kind within
    ``max_dt``: [(foot, kind, t_plate, t_kinematic - t_plate)]. ``valid_t``: times of the
    frames the kinematics is trusted at (events elsewhere are not matched).
    No MODEL.md equation."""
    out = []
    for e in events:
        if valid_t is not None and (valid_t.size == 0 or
                                    np.min(np.abs(valid_t - e.t)) > 0.6 * _dt(valid_t)):
            continue
        cand = [(abs(tp - e.t), tp) for tp, f, k in plate_ev if f == e.foot and k == e.kind]
        if cand:
            d, tp = min(cand)
            if d <= max_dt:
                out.append((e.foot, e.kind, tp, e.t - tp))
    return out


def _dt(t: np.ndarray) -> float:
    return float(np.median(np.diff(t))) if t.size > 1 else 1.0


def fit_transfer(val: Validation, *, bounds: tuple[float, float] = (-0.2, 1.0)) -> dict:
    """The parameters this project fits on data, fitted on ONE trial (report them on another):

    * ``hs_offset_s``, ``to_offset_s``: mean time of the force-plate event minus the kinematic
      one (heel strikes, toe-offs matched within 0.1 s, outside the filter edges) -- the
      constant bias of the Zeni detector; the plate "heel strike" of a partial contact
      (``Masks.partial``: the heel landed off the plate, the plate is loaded later) is not used;
    * ``r_to``: the trailing foot's Fx/Fy at toe-off minimising the per-foot fore-aft RMSE (both
      feet, their masks), with the contact state rebuilt from the offset events.
    Returns those, the event counts and the RMSE reached.
    """
    from scipy.optimize import minimize_scalar

    if val.plates is None:
        raise DataError("fit_transfer: the validation holds no plates")
    res = val.result
    cfg = res.config
    good_t = res.states.t[val.masks.base]
    # a partial contact's first loading is not a heel strike (the heel landed off the plate)
    pev = [(tp, f, k) for tp, f, k in plate_events(val.plates)
           if not (k == "HS" and any(f == pf and a - 0.1 <= tp <= b
                                     for pf, a, b, _ in val.masks.partial))]
    errs = event_errors(res.events, pev, valid_t=good_t)
    hs = [-d for _, k, _, d in errs if k == "HS"]
    to = [-d for _, k, _, d in errs if k == "TO"]
    hs_off = float(np.mean(hs)) if hs else 0.0
    to_off = float(np.mean(to)) if to else 0.0
    events = shift_events(res.events, hs_off, to_off)
    contact = contact_state(events, res.states.t, predict=False, **cfg.contact_params)
    meas, masks = val.measured, val.masks
    bw = val.body_mass * G

    def cost(r):
        p = dict(cfg.id_params, r_to=float(r))
        idr = inverse_dynamics(cfg.body, res.states, contact, None, **p)
        e = []
        for j in range(2):
            s = masks.foot[:, j] & ~idr.rejected
            e.append(idr.ground_force[s, j, 0] - meas.force[s, j, 0])
        e = np.concatenate(e)
        return float(np.sqrt(np.mean(e ** 2)))

    opt = minimize_scalar(cost, bounds=bounds, method="bounded", options={"xatol": 1e-4})
    return {"hs_offset_s": hs_off, "to_offset_s": to_off, "n_hs": len(hs), "n_to": len(to),
            "r_to": float(opt.x), "ap_rmse_bw_pct": 100.0 * float(opt.fun) / bw}


def measured_double_supports(plates_foot: ForcePlateData, *, threshold: float = 20.0,
                             max_ds_s: float = 0.4) -> list[dict]:
    """Double supports seen by the plates alone (MODEL.md transfer rules, measured): a heel strike
    of one foot while the other foot is loaded, up to that foot's toe-off (within ``max_ds_s``).

    Per episode: ``t_hs``, ``t_to``, leading foot, and arrays over the plate samples of the
    progress ``p`` (0 at HS, 1 at TO), the trailing foot's share of the vertical force
    (the linear rule says 1 - p, the smooth one exp(-(2p)^3)) and its Fx/Fy (``r_to`` is its
    value at p = 1).
    """
    ev = plate_events(plates_foot, threshold)
    v = np.nan_to_num(plates_foot.vertical, nan=0.0)
    fx = np.nan_to_num(plates_foot.force[:, :, 0], nan=0.0)
    t = plates_foot.t
    out = []
    for t1, f1, k1 in ev:
        if k1 != "HS":
            continue
        other = "l" if f1 == "r" else "r"
        j = plates_foot.names.index(other)
        i1 = int(np.searchsorted(t, t1))
        if v[i1, j] <= threshold:
            continue
        tos = [tt for tt, f, k in ev if f == other and k == "TO" and t1 < tt <= t1 + max_ds_s]
        if not tos:
            continue
        t2 = tos[0]
        sel = (t >= t1) & (t <= t2)
        tot = v[sel].sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            out.append({"t_hs": t1, "t_to": t2, "leading": f1, "p": (t[sel] - t1) / (t2 - t1),
                        "share": v[sel, j] / tot,
                        "ratio": np.where(v[sel, j] > 50.0, fx[sel, j] / v[sel, j], np.nan)})
    return out


__all__ = ["MOMENT_SIGNS", "MeasuredGRF", "plates_to_frames", "lowpass_plates", "true_runs",
           "Masks", "cop_off_foot_stances", "comparison_masks", "compare_grf", "moment_mapping",
           "compare_moments", "Validation", "zero_phase_no_pack", "validate_trial",
           "measured_ground_id", "plate_driven_moments", "shift_events", "plate_events",
           "event_errors", "fit_transfer", "measured_double_supports"]
