"""Markers -> sagittal segment endpoints (core.types.SegmentFrames), driven by a marker map.

Pipeline: every point of the map is computed in 3-D in the lab axes of the marker file
(metres), then projected onto the sagittal axes of the paper (MODEL.md "Frames and segments":
X forward, Y up, Z = X x Y to the right) with the map's ``lab.forward`` / ``lab.up``:
``x = p . forward``, ``y = p . up``.  A point that needs a marker missing in a frame is NaN in
that frame -- nothing is interpolated or invented here (gap filling is the kinematics
module's documented job).  CAST points (Cappozzo et al. 1995) are calibrated from a static
trial: the landmark is expressed in the cluster's rigid frame there and rebuilt in every
walking frame by a least-squares rigid fit (Soderkvist & Wedin 1993) of the static cluster
onto whichever >= 3 of its markers are seen in that frame.

Also here: force plates to the sagittal axes, plate-to-foot assignment from foot markers,
per-foot ground reaction from plates, and a body-mass estimate from the plates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..core.constants import G
from ..core.errors import ConfigError, DataError
from ..core.types import SEGMENTS, SegmentFrames
from .marker_map import HARRINGTON_MM, MarkerMap, load_marker_map
from .opensim import ForcePlateData
from .trc import LENGTH_UNITS, MarkerData



# ------------------------------------------------------------------------------------------
# rigid fit and CAST
# ------------------------------------------------------------------------------------------
def rigid_fit(ref: np.ndarray, cur: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-squares rotation R and translation t with cur ~ R ref + t (Kabsch / SVD).

    ref, cur: (K, 3), K >= 3 non-collinear points.  Returns (R, t, rms residual in metres).
    """
    cr, cc = ref.mean(axis=0), cur.mean(axis=0)
    H = (ref - cr).T @ (cur - cc)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    D = np.diag([1.0, 1.0, d])
    R = Vt.T @ D @ U.T
    t = cc - R @ cr
    res = cur - (ref @ R.T + t)
    return R, t, float(np.sqrt(np.mean(np.sum(res ** 2, axis=1))))


@dataclass
class CastCalibration:
    """One CAST landmark: the static cluster geometry and the landmark in that geometry."""

    point: str
    cluster: tuple[str, ...]
    ref_cluster: np.ndarray     # (K, 3) static cluster, lab axes of the static trial
    ref_landmark: np.ndarray    # (3,)
    static_frames: int          # static frames used
    static_rms: float           # mean rigid-fit residual over the static frames (m)

    def rebuild(self, cluster_xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Landmark (N, 3) from cluster trajectories (N, K, 3); NaN where < 3 markers seen.

        Also returns the per-frame rigid-fit rms residual (N,), a soft-tissue artefact gauge.
        """
        n = cluster_xyz.shape[0]
        out = np.full((n, 3), np.nan)
        rms = np.full(n, np.nan)
        ok = np.all(np.isfinite(cluster_xyz), axis=-1)  # (N, K)
        for i in np.flatnonzero(ok.sum(axis=1) >= 3):
            sel = ok[i]
            R, t, r = rigid_fit(self.ref_cluster[sel], cluster_xyz[i, sel])
            out[i] = R @ self.ref_landmark + t
            rms[i] = r
        return out, rms


def calibrate_cast(static_cluster: np.ndarray, static_landmark: np.ndarray, point: str,
                   cluster: tuple[str, ...], source: str) -> CastCalibration:
    """Calibrate a landmark into a cluster from a static trial (CAST, Cappozzo et al. 1995).

    Every static frame with the whole cluster and the landmark seen is rigidly mapped onto the
    first such frame and averaged, so sway during the static trial does not blur the result.
    """
    ok = np.all(np.isfinite(static_cluster), axis=(1, 2)) & np.all(np.isfinite(static_landmark),
                                                                  axis=1)
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        raise DataError(f"{source}: CAST point {point!r}: no static frame sees the landmark and "
                        f"all of the cluster {list(cluster)}")
    ref0 = static_cluster[idx[0]]
    span = np.linalg.svd(ref0 - ref0.mean(axis=0), compute_uv=False)
    if span[1] < 0.01:
        raise DataError(f"{source}: CAST point {point!r}: cluster {list(cluster)} is (nearly) "
                        f"collinear in the static trial; it cannot define a rigid frame")
    cl_acc, lm_acc, rms = [], [], []
    for i in idx:
        R, t, r = rigid_fit(static_cluster[i], ref0)
        cl_acc.append(static_cluster[i] @ R.T + t)
        lm_acc.append(R @ static_landmark[i] + t)
        rms.append(r)
    return CastCalibration(point=point, cluster=tuple(cluster),
                           ref_cluster=np.mean(cl_acc, axis=0),
                           ref_landmark=np.mean(lm_acc, axis=0), static_frames=int(idx.size),
                           static_rms=float(np.mean(rms)))


# ------------------------------------------------------------------------------------------
# point evaluation
# ------------------------------------------------------------------------------------------
def harrington_hjc(rasis, lasis, mid_psis, side: str) -> np.ndarray:
    """Hip joint centre (N, 3), Harrington et al. 2007 (PW, PD regression; see marker_map).

    Pelvis frame: origin mid-ASIS, z = unit(RASIS - LASIS) (right), x = the component of
    (mid-ASIS - mid-PSIS) orthogonal to z (anterior), y = z x x (superior).  PW = |RASIS -
    LASIS|, PD = (mid-ASIS - mid-PSIS) . x.  Coefficients in mm, applied in metres.
    """
    mid = 0.5 * (rasis + lasis)
    z = rasis - lasis
    pw = np.linalg.norm(z, axis=-1)
    z = z / pw[..., None]
    a = mid - mid_psis
    x = a - z * np.sum(a * z, axis=-1, keepdims=True)
    pd = np.linalg.norm(x, axis=-1)
    x = x / pd[..., None]
    y = np.cross(z, x)
    pw_mm, pd_mm = pw * 1e3, pd * 1e3
    dims = {"PW": pw_mm, "PD": pd_mm}
    cx = HARRINGTON_MM["x"][0] * dims[HARRINGTON_MM["x"][1]] + HARRINGTON_MM["x"][2]
    cy = HARRINGTON_MM["y"][0] * dims[HARRINGTON_MM["y"][1]] + HARRINGTON_MM["y"][2]
    cz = HARRINGTON_MM["z"][0] * dims[HARRINGTON_MM["z"][1]] + HARRINGTON_MM["z"][2]
    if side == "l":
        cz = -cz
    return mid + 1e-3 * (cx[..., None] * x + cy[..., None] * y + cz[..., None] * z)


class _Evaluator:
    """Computes named points (markers or map points) on one trial, with caching."""

    def __init__(self, markers: MarkerData, mmap: MarkerMap, scale: float,
                 cast: dict[str, CastCalibration] | None, static_mode: bool):
        self.m = markers
        self.map = mmap
        self.scale = scale
        self.cast = cast or {}
        self.static_mode = static_mode
        self.cache: dict[str, np.ndarray] = {}
        self.cast_rms: dict[str, np.ndarray] = {}
        clash = sorted(set(mmap.points) & set(markers.labels))
        if clash:
            raise ConfigError(f"{mmap.source}: points {clash} have the names of markers in "
                              f"{markers.source}; rename the points")

    def get(self, name: str, needed_by: str = "") -> np.ndarray:
        if name in self.cache:
            return self.cache[name]
        if name in self.m.labels:
            v = self.m.marker(name) * self.scale
        elif name in self.map.points:
            v = self._point(self.map.points[name])
        else:
            by = f" (needed by {needed_by})" if needed_by else ""
            raise DataError(f"{self.m.source}: marker {name!r}{by} is neither a marker of the "
                            f"file nor a point of the marker map {self.map.source}")
        self.cache[name] = v
        return v

    def _point(self, p) -> np.ndarray:
        s, key = p.spec, f"points.{p.name}"
        if p.type == "marker":
            return self.get(s["marker"], key)
        if p.type == "mean":
            arrs = np.stack([self.get(n, key) for n in s["of"]], axis=0)
            w = np.asarray(s.get("weights", [1.0] * len(s["of"])), float)
            return np.tensordot(w / w.sum(), arrs, axes=(0, 0))
        if p.type == "along":
            a, b = self.get(s["from"], key), self.get(s["to"], key)
            return a + float(s["fraction"]) * (b - a)
        if p.type == "offset":
            out = self.get(s["from"], key).copy()
            for st in s["steps"]:
                d = st["direction"]
                if isinstance(d, str):
                    u = np.broadcast_to(self.map.lab_direction(d), out.shape)
                else:
                    v = self.get(d[1], key) - self.get(d[0], key)
                    u = v / np.linalg.norm(v, axis=-1, keepdims=True)
                dist = st["distance"]
                if isinstance(dist, dict):
                    a, b = (self.get(n, key) for n in dist["of"])
                    dd = float(dist["fraction"]) * np.linalg.norm(b - a, axis=-1)[:, None]
                else:
                    dd = float(dist)
                out = out + dd * u
            return out
        if p.type == "harrington":
            ra, la = self.get(s["rasis"], key), self.get(s["lasis"], key)
            if "sacrum" in s:
                mp = self.get(s["sacrum"], key)
            else:
                mp = 0.5 * (self.get(s["rpsis"], key) + self.get(s["lpsis"], key))
            return harrington_hjc(ra, la, mp, s["side"])
        if p.type == "cast":
            if self.static_mode:
                raise ConfigError(f"{self.map.source}: {key}: a CAST point cannot be used "
                                  f"inside the static trial (landmark of another CAST point?)")
            cal = self.cast.get(p.name)
            if cal is None:
                raise DataError(f"{self.map.source}: {key}: CAST point needs a static trial "
                                f"(none given)")
            cl = np.stack([self.get(n, key) for n in cal.cluster], axis=1)
            v, rms = cal.rebuild(cl)
            self.cast_rms[p.name] = rms
            return v
        raise ConfigError(f"{self.map.source}: {key}: unknown type {p.type}")  # pragma: no cover


def _scale(markers: MarkerData, mmap: MarkerMap) -> float:
    """Extra factor when the map overrides the file's length unit (lab.units != file)."""
    if mmap.units == "file" or mmap.units == markers.units_in_file.lower():
        return 1.0
    file_u = markers.units_in_file.lower()
    if file_u not in LENGTH_UNITS:
        raise DataError(f"{markers.source}: unknown file unit {markers.units_in_file!r}")
    return LENGTH_UNITS[mmap.units] / LENGTH_UNITS[file_u]


@dataclass
class Calibration:
    """What a static trial gives a map: CAST landmarks and the floor height (sagittal y)."""

    cast: dict[str, CastCalibration] = field(default_factory=dict)
    floor_y: float = 0.0


def calibrate(mmap, static: MarkerData | None) -> Calibration:
    """Calibrate every CAST point and the floor of a marker map from a static trial."""
    mmap = load_marker_map(mmap)
    if static is None:
        if mmap.needs_static():
            raise DataError(f"{mmap.source}: this marker map has CAST points or a floor from "
                            f"the static trial; a static trial is required")
        return Calibration(floor_y=float(mmap.floor.get("height", 0.0)))
    ev = _Evaluator(static, mmap, _scale(static, mmap), None, static_mode=True)
    cal: dict[str, CastCalibration] = {}
    for p in mmap.points.values():
        if p.type != "cast":
            continue
        cl = np.stack([ev.get(n, f"points.{p.name}.cluster") for n in p.spec["cluster"]], axis=1)
        lm = ev.get(p.spec["landmark"], f"points.{p.name}.landmark")
        cal[p.name] = calibrate_cast(cl, lm, p.name, tuple(p.spec["cluster"]), static.source)
    if "from_static" in mmap.floor:
        up = mmap.axes()[1]
        heights = []
        for n in mmap.floor["from_static"]:
            h = ev.get(n, "floor.from_static") @ up
            if not np.isfinite(h).any():
                raise DataError(f"{static.source}: floor marker {n!r} never seen in the static "
                                f"trial")
            heights.append(np.nanmedian(h))
        floor_y = float(min(heights) - float(mmap.floor.get("clearance", 0.0)))
    else:
        floor_y = float(mmap.floor["height"])
    return Calibration(cast=cal, floor_y=floor_y)


def segment_points(markers: MarkerData, marker_map, static: MarkerData | None = None, *,
                   calibration: Calibration | None = None) -> tuple[dict, Calibration, dict]:
    """3-D lab points of every measured segment endpoint: ({name: (N, 3)}, calibration, rms).

    ``rms`` maps each CAST point to its per-frame rigid-fit residual (m).
    """
    mmap = load_marker_map(marker_map)
    cal = calibration if calibration is not None else calibrate(mmap, static)
    ev = _Evaluator(markers, mmap, _scale(markers, mmap), cal.cast, static_mode=False)
    pts = {}
    for s in mmap.measured:
        d = mmap.segments[s]
        pts[d.proximal] = ev.get(d.proximal, f"segments.{s}.proximal")
        pts[d.distal] = ev.get(d.distal, f"segments.{s}.distal")
    return pts, cal, dict(ev.cast_rms)


def to_sagittal(xyz: np.ndarray, marker_map) -> np.ndarray:
    """Lab 3-D vectors/points (..., 3) -> sagittal axes (..., 3): (forward, up, right)."""
    return np.asarray(xyz) @ load_marker_map(marker_map).axes().T


def markers_to_segments(markers: MarkerData, marker_map, static: MarkerData | None = None, *,
                        calibration: Calibration | None = None) -> SegmentFrames:
    """Sagittal segment endpoints of every measured segment of the map (MODEL.md Table 1).

    markers: the walking trial; marker_map: MarkerMap, YAML path or dict; static: the static
    trial when the map has CAST points or a floor from the static trial.
    Endpoints: 3-D points per the map, projected x = p . forward, y = p . up.  Frames where a
    needed marker is missing carry NaN for the endpoints that need it.  ``names`` are the
    measured segments in SEGMENTS order; the carried ones (``MarkerMap.carried``) are left to
    the body model.  ``floor_y`` is the floor height along up (metres).
    """
    mmap = load_marker_map(marker_map)
    pts, cal, _ = segment_points(markers, mmap, static, calibration=calibration)
    names = mmap.measured
    n = len(markers)
    prox = np.empty((n, len(names), 2))
    dist = np.empty_like(prox)
    ax = mmap.axes()
    for k, s in enumerate(names):
        d = mmap.segments[s]
        prox[:, k] = (pts[d.proximal] @ ax.T)[:, :2]
        dist[:, k] = (pts[d.distal] @ ax.T)[:, :2]
    return SegmentFrames(t=markers.t, names=names, proximal=prox, distal=dist,
                         floor_y=cal.floor_y)


def complete_frames(frames: SegmentFrames) -> np.ndarray:
    """(N,) bool: every endpoint of every segment finite in that frame."""
    return (np.all(np.isfinite(frames.proximal), axis=(1, 2))
            & np.all(np.isfinite(frames.distal), axis=(1, 2)))


# ------------------------------------------------------------------------------------------
# force plates
# ------------------------------------------------------------------------------------------
def resample_frames(frames: SegmentFrames, rate_hz: float) -> SegmentFrames:
    """The segment endpoints resampled to ``rate_hz`` over the same time span, by a cubic
    spline per coordinate (scipy CubicSpline, not-a-knot): the same walking at another camera
    rate (a time stretch would change the cadence). A trial with unseen endpoints (NaN) is
    refused: the spline would invent the gaps."""
    from scipy.interpolate import CubicSpline
    t = frames.t
    if not (np.all(np.isfinite(frames.proximal)) and np.all(np.isfinite(frames.distal))):
        raise DataError(f"resample_hz {rate_hz:g}: the trial has unseen endpoints (gaps); "
                        "resampling would invent them")
    n = int(math.floor((t[-1] - t[0]) * rate_hz + 1e-9)) + 1
    tn = t[0] + np.arange(n) / rate_hz
    prox = CubicSpline(t, frames.proximal, axis=0)(tn)
    dist = CubicSpline(t, frames.distal, axis=0)(tn)
    return SegmentFrames(t=tn, names=frames.names, proximal=prox, distal=dist,
                         floor_y=frames.floor_y)


def forceplates_to_sagittal(fp: ForcePlateData, marker_map) -> ForcePlateData:
    """The same plates with force, CoP, moment and corners in sagittal axes (fwd, up, right).

    The map's up axis must be the plates' vertical (``fp.up``), else DataError.
    """
    mmap = load_marker_map(marker_map)
    if fp.up != mmap.up:
        raise DataError(f"{fp.source}: force plates are vertical along {fp.up} but the marker "
                        f"map {mmap.source} says up is {mmap.up}")
    A = mmap.axes()
    out = ForcePlateData(t=fp.t, names=fp.names, force=fp.force @ A.T, cop=fp.cop @ A.T,
                         moment=fp.moment @ A.T, up="+Y", rate=fp.rate,
                         corners=None if fp.corners is None else fp.corners @ A.T,
                         loaded_threshold=fp.loaded_threshold, baseline=fp.baseline,
                         source=fp.source, meta=dict(fp.meta, sagittal=True))
    return out


def _inside(poly: np.ndarray, pts: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(N,) bool: points (N, 3) inside the convex polygon ``poly`` (4, 3), seen from above."""
    f = np.cross(up, [1.0, 0, 0]) if abs(up[0]) < 0.9 else np.cross(up, [0, 1.0, 0])
    f = f / np.linalg.norm(f)
    g = np.cross(up, f)
    P = np.stack([poly @ f, poly @ g], axis=1)
    Q = np.stack([pts @ f, pts @ g], axis=1)
    sgn = []
    for i in range(len(P)):
        a, b = P[i], P[(i + 1) % len(P)]
        sgn.append((b[0] - a[0]) * (Q[:, 1] - a[1]) - (b[1] - a[1]) * (Q[:, 0] - a[0]))
    sgn = np.stack(sgn, axis=1)
    return np.all(sgn >= 0, axis=1) | np.all(sgn <= 0, axis=1)


def plate_contacts(fp: ForcePlateData, markers: MarkerData, marker_map,
                   static: MarkerData | None = None, *, threshold: float = 50.0,
                   max_distance: float = 0.15) -> dict[str, dict]:
    """Which foot loaded each plate, and whether the whole foot was on it.

    For the marker frames where a plate carries more than ``threshold`` N, the horizontal
    distance from its CoP to each foot's heel -> toe line (the map's foot endpoints, 3-D) is
    measured; the plate goes to the foot with the smaller median distance when that is under
    ``max_distance`` and 3 cm clearer than the other foot, else ``foot`` is None.
    ``inside``: fraction of those frames with both foot endpoints inside the plate outline
    (plates with corners only, else None); ``clean`` = inside >= 0.9 -- a foot half off a plate
    (heel on the floor, forefoot on the plate) loads the plate only partly and must not be
    compared with a whole-foot prediction.
    Returns {plate: {foot, distance, other_distance, on, off, inside, clean}}.
    """
    mmap = load_marker_map(marker_map)
    pts, _, _ = segment_points(markers, mmap, static)
    up = mmap.axes()[1]
    fps = fp.resample(markers.t)
    out: dict[str, dict] = {}
    for k, nm in enumerate(fp.names):
        load = np.nan_to_num(fps.vertical[:, k]) > threshold
        cop = fps.cop[:, k]
        dists = {}
        for foot in ("r", "l"):
            sd = mmap.segments[f"foot_{foot}"]
            a, b = pts[sd.proximal], pts[sd.distal]
            ah = a - np.outer(a @ up, up)
            bh = b - np.outer(b @ up, up)
            ch = cop - np.outer(cop @ up, up)
            ab = bh - ah
            with np.errstate(invalid="ignore", divide="ignore"):
                tt = np.clip(np.sum((ch - ah) * ab, axis=1) / np.sum(ab * ab, axis=1), 0, 1)
            d = np.linalg.norm(ch - (ah + tt[:, None] * ab), axis=1)
            ok = load & np.isfinite(d)
            dists[foot] = float(np.median(d[ok])) if ok.any() else np.inf
        best = min(dists, key=dists.get)
        other = "l" if best == "r" else "r"
        foot = best if (dists[best] < max_distance and dists[other] - dists[best] > 0.03) \
            else None
        inside = None
        if foot is not None and fp.corners is not None:
            sd = mmap.segments[f"foot_{foot}"]
            a, b = pts[sd.proximal], pts[sd.distal]
            seen = load & np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(b), axis=1)
            if seen.any():
                both = _inside(fp.corners[k], a[seen], up) & _inside(fp.corners[k], b[seen], up)
                inside = float(both.mean())
        idx = np.flatnonzero(load)
        out[nm] = {"foot": foot, "distance": dists[best], "other_distance": dists[other],
                   "on": float(markers.t[idx[0]]) if idx.size else None,
                   "off": float(markers.t[idx[-1]]) if idx.size else None,
                   "inside": inside, "clean": foot is not None and (inside is None
                                                                    or inside >= 0.9)}
    return out


def assign_plates_to_feet(fp: ForcePlateData, markers: MarkerData, marker_map,
                          static: MarkerData | None = None, *, threshold: float = 50.0,
                          max_distance: float = 0.15,
                          clean_only: bool = False) -> dict[str, str | None]:
    """{plate: "r" | "l" | None} from :func:`plate_contacts`; ``clean_only`` drops plates a
    foot only partly stood on (they map to None)."""
    rep = plate_contacts(fp, markers, marker_map, static, threshold=threshold,
                         max_distance=max_distance)
    return {p: (r["foot"] if (r["clean"] or not clean_only) else None) for p, r in rep.items()}


def plates_by_foot(fp: ForcePlateData, assignment: dict[str, str | None]) -> ForcePlateData:
    """Per-foot ground reaction ("r", "l") summed over the plates assigned to each foot.

    CoP: vertical-force-weighted mean of the plates' CoPs (exact for one loaded plate);
    moment: sum of the free moments.  A foot with no plate gets NaN everywhere.
    ``meta["on_plate"]`` (N, 2) bool: the foot loads an assigned plate above the threshold.
    """
    n = len(fp)
    force = np.full((n, 2, 3), np.nan)
    cop = np.full_like(force, np.nan)
    mom = np.full_like(force, np.nan)
    on = np.zeros((n, 2), bool)
    vert = fp.vertical
    for j, foot in enumerate(("r", "l")):
        ks = [fp.index(p) for p, f in assignment.items() if f == foot]
        if not ks:
            continue
        force[:, j] = np.nansum(fp.force[:, ks], axis=1)
        w = np.where(fp.loaded()[:, ks], vert[:, ks], 0.0)
        wsum = w.sum(axis=1)
        c = np.where(np.isfinite(fp.cop[:, ks]), fp.cop[:, ks], 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            cop[:, j] = np.sum(c * w[:, :, None], axis=1) / wsum[:, None]
        mom[:, j] = np.nansum(np.where(np.isfinite(fp.moment[:, ks]), fp.moment[:, ks], 0),
                              axis=1)
        on[:, j] = wsum > 0
        cop[~on[:, j], j] = np.nan
        mom[~on[:, j], j] = np.nan
    return ForcePlateData(t=fp.t, names=("r", "l"), force=force, cop=cop, moment=mom, up=fp.up,
                          rate=fp.rate, loaded_threshold=fp.loaded_threshold,
                          baseline=fp.baseline, source=fp.source,
                          meta=dict(fp.meta, on_plate=on, assignment=dict(assignment)))


def contact_intervals(fp: ForcePlateData, threshold: float = 20.0) -> dict[str, list]:
    """Loaded intervals per plate/foot: {name: [(t_on, t_off), ...]} (vertical > threshold).

    t_on is the first sample above the threshold, t_off the first sample at or below it after
    (or the last sample).  The force-plate gait events used to validate kinematic ones.
    """
    out = {}
    v = fp.vertical
    for k, nm in enumerate(fp.names):
        on = np.nan_to_num(v[:, k], nan=0.0) > threshold
        d = np.diff(on.astype(int))
        starts = list(np.flatnonzero(d == 1) + 1)
        ends = list(np.flatnonzero(d == -1) + 1)
        if on[0]:
            starts.insert(0, 0)
        if on[-1]:
            ends.append(len(on) - 1)
        out[nm] = [(float(fp.t[s]), float(fp.t[e])) for s, e in zip(starts, ends)]
    return out


def body_mass_from_impulse(fp: ForcePlateData, window: tuple[float, float], *,
                           com_t: np.ndarray | None = None, com_z: np.ndarray | None = None,
                           g: float = G) -> float:
    """Body mass from the vertical impulse over a window where every foot on the ground is on
    a plate: m = sum(integral F_v dt) / (g T + v_z(t2) - v_z(t1))  (Newton II, integrated).

    ``com_t``/``com_z``: a centre-of-mass height trajectory (e.g. the pelvis-marker centroid,
    a proxy) whose vertical velocity at both ends (quadratic fit over +/- 40 ms) corrects
    for the COM not returning to the same vertical speed; without it v_z(t2) = v_z(t1).
    """
    a, b = window
    sel = (fp.t >= a) & (fp.t < b)
    if sel.sum() < 2:
        raise DataError(f"{fp.source}: window {window} holds fewer than 2 plate samples")
    total = np.nansum(fp.vertical[sel], axis=1)
    impulse = float(np.trapezoid(total, fp.t[sel]))
    T = float(fp.t[sel][-1] - fp.t[sel][0])
    dv = 0.0
    if com_z is not None:
        ct = np.asarray(com_t, float)
        cz = np.asarray(com_z, float)

        def vz(tt, h=0.04):
            s = (ct > tt - h) & (ct < tt + h) & np.isfinite(cz)
            if s.sum() < 4:
                raise DataError(f"COM trajectory not seen around t = {tt:.3f} s")
            return np.polyfit(ct[s] - tt, cz[s], 2)[1]
        dv = vz(fp.t[sel][-1]) - vz(fp.t[sel][0])
    return impulse / (g * T + dv)


def body_mass_from_plates(fp: ForcePlateData, *, threshold: float = 20.0,
                          g: float = G) -> tuple[float, tuple[float, float]]:
    """Body mass (kg) from an overground trial's plates, and the time window used.

    Two consecutive plate contacts of opposite feet A (strike t_A) and B (strike t_B, while A
    is still down) give the step time T = t_B - t_A.  Over [t_B, t_B + T] both feet's forces
    are measured (A until its toe-off, B throughout, and the next strike of A falls at the end
    of the window); over a whole step of steady walking the vertical COM velocity returns to
    its value, so the mean vertical force equals body weight (impulse-momentum).  DataError if
    the plates hold no such pair.
    """
    iv = contact_intervals(fp, threshold)
    contacts = sorted((on, off, nm) for nm, lst in iv.items() for on, off in lst
                      if off - on > 0.2)
    for (a_on, a_off, a), (b_on, b_off, b) in zip(contacts, contacts[1:]):
        if a == b or not (a_on < b_on < a_off):
            continue
        T = b_on - a_on
        if b_off < b_on + T:
            continue
        sel = (fp.t >= b_on) & (fp.t < b_on + T)
        total = np.nansum(fp.vertical[sel], axis=1)
        return float(total.mean() / g), (b_on, b_on + T)
    raise DataError(f"{fp.source}: no two overlapping plate contacts of different plates long "
                    f"enough to average a whole step")


__all__ = [
    "markers_to_segments", "segment_points", "calibrate", "Calibration", "CastCalibration",
    "rigid_fit", "calibrate_cast", "harrington_hjc", "to_sagittal", "complete_frames", "resample_frames",
    "forceplates_to_sagittal", "plate_contacts", "assign_plates_to_feet", "plates_by_foot",
    "body_mass_from_impulse",
    "contact_intervals", "body_mass_from_plates", "SEGMENTS",
]
