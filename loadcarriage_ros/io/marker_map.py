"""Marker maps: YAML that says how a marker set becomes the 13 sagittal segments.

Full documented example: ``docs/marker_maps.md``; shipped maps: ``config/markers_*.yaml``.

Top-level keys (unknown keys are refused with ConfigError naming file and key)::

    name:      free text
    lab:       {forward: "+X", up: "+Y", units: file|mm|m}   # lab axes of the marker file
    body_mass: kg (optional; the CLI's --mass overrides)
    floor:     {height: metres} | {from_static: [markers...], clearance: metres}
    points:    NAME: {type: ..., ...}       # derived points, evaluated in the order written
    segments:  SEGMENT: {proximal: P, distal: Q} | {carried_with: PARENT}

Point types (P, Q, A, B... name a marker of the file or an earlier point):

    marker      {type: marker, marker: A}                       an alias
    mean        {type: mean, of: [A, B, ...], weights: [..]}     (weighted) mean; midpoint of 2
    harrington  {type: harrington, side: r|l, rasis: A, lasis: B, sacrum: C}
                or with rpsis: / lpsis: instead of sacrum      Harrington et al. 2007 hip centre
    cast        {type: cast, landmark: L, cluster: [A, B, C, ...]}
                L is evaluated in the static trial, expressed in the cluster (>= 3 markers),
                and rebuilt in every walking frame from the cluster's rigid motion (CAST)
    along       {type: along, from: A, to: B, fraction: f}       A + f (B - A)
    offset      {type: offset, from: A, steps: [{direction: D, distance: d}, ...]}
                D = [B, C] (unit vector B -> C) or up|down|forward|backward|right|left (lab);
                d = metres or {fraction: f, of: [B, C]} (f |C - B|, per frame)

Every segment of ``core.types.SEGMENTS`` must be listed, either with both endpoints or as
``carried_with`` another listed segment (the body model lumps its mass into the parent).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from ..core.errors import ConfigError
from ..core.types import SEGMENTS

AXES = ("+X", "-X", "+Y", "-Y", "+Z", "-Z")
LAB_DIRECTIONS = ("up", "down", "forward", "backward", "right", "left")
POINT_TYPES: dict[str, tuple[set, set]] = {
    # type: (required keys, optional keys)   ('type' itself is implied)
    "marker": ({"marker"}, set()),
    "mean": ({"of"}, {"weights"}),
    "harrington": ({"side", "rasis", "lasis"}, {"sacrum", "rpsis", "lpsis"}),
    "cast": ({"landmark", "cluster"}, set()),
    "along": ({"from", "to", "fraction"}, set()),
    "offset": ({"from", "steps"}, set()),
}
TOP_KEYS = {"name", "lab", "body_mass", "floor", "points", "segments", "notes"}

#: Harrington et al. (2007) J Biomech 40:595-602, regression on pelvis width PW (inter-ASIS
#: distance) and depth PD (mid-ASIS to mid-PSIS along the pelvis anterior axis), in the pelvis
#: frame (origin mid-ASIS, x anterior, y superior, z right), millimetres:
#:   x = -0.24 PD - 9.9,  y = -0.30 PW - 10.9,  z = +/-(0.33 PW + 7.3)  (+ right hip).
HARRINGTON_MM = {"x": (-0.24, "PD", -9.9), "y": (-0.30, "PW", -10.9), "z": (0.33, "PW", 7.3)}


@dataclass
class PointDef:
    name: str
    type: str
    spec: dict


@dataclass
class SegmentDef:
    name: str
    proximal: str | None = None
    distal: str | None = None
    carried_with: str | None = None


@dataclass
class MarkerMap:
    """A validated marker map (see module docstring); build with :meth:`from_yaml`."""

    forward: str
    up: str
    units: str = "file"
    name: str = ""
    body_mass: float | None = None
    floor: dict = field(default_factory=lambda: {"height": 0.0})
    points: dict[str, PointDef] = field(default_factory=dict)
    segments: dict[str, SegmentDef] = field(default_factory=dict)
    source: str = "<memory>"

    # -- construction ---------------------------------------------------------------------------
    @classmethod
    def from_yaml(cls, path) -> "MarkerMap":
        """Load and validate a marker-map YAML file (yaml.safe_load)."""
        p = Path(path)
        try:
            doc = yaml.safe_load(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ConfigError(f"{p}: marker map not found") from None
        except yaml.YAMLError as e:
            raise ConfigError(f"{p}: invalid YAML: {e}") from None
        return cls.from_dict(doc, source=str(p))

    @classmethod
    def from_dict(cls, doc, source: str = "<dict>") -> "MarkerMap":
        """Validate a parsed marker-map document; ConfigError names ``source`` and the key."""
        def err(key, msg):
            return ConfigError(f"{source}: {key}: {msg}")
        if not isinstance(doc, dict):
            raise ConfigError(f"{source}: a marker map must be a mapping at top level")
        unknown = set(doc) - TOP_KEYS
        if unknown:
            raise err(sorted(unknown)[0], f"unknown key; allowed: {sorted(TOP_KEYS)}")
        lab = doc.get("lab")
        if not isinstance(lab, dict):
            raise err("lab", "required mapping {forward, up, units}")
        bad = set(lab) - {"forward", "up", "units"}
        if bad:
            raise err(f"lab.{sorted(bad)[0]}", "unknown key; allowed: forward, up, units")
        fwd, up = lab.get("forward"), lab.get("up")
        for k, v in (("forward", fwd), ("up", up)):
            if v not in AXES:
                raise err(f"lab.{k}", f"{v!r} is not one of {AXES}")
        if fwd[-1] == up[-1]:
            raise err("lab.up", f"forward {fwd} and up {up} are the same lab axis")
        units = str(lab.get("units", "file"))
        if units not in ("file", "mm", "cm", "m"):
            raise err("lab.units", f"{units!r}; expected file, mm, cm or m")
        mass = doc.get("body_mass")
        if mass is not None:
            if isinstance(mass, bool) or not isinstance(mass, (int, float)) or not 0 < mass < 500:
                raise err("body_mass", f"{mass!r}; expected kilograms in (0, 500)")
            mass = float(mass)
        floor = doc.get("floor", {"height": 0.0})
        if not isinstance(floor, dict):
            raise err("floor", "expected {height: m} or {from_static: [markers], clearance: m}")
        fk = set(floor)
        if fk - {"height", "from_static", "clearance"}:
            raise err(f"floor.{sorted(fk - {'height', 'from_static', 'clearance'})[0]}",
                      "unknown key; allowed: height, from_static, clearance")
        if ("height" in fk) == ("from_static" in fk):
            raise err("floor", "give exactly one of 'height' or 'from_static'")
        if "height" in fk and not _is_num(floor["height"]):
            raise err("floor.height", f"{floor['height']!r} is not a number (metres)")
        if "from_static" in fk:
            fs = floor["from_static"]
            if not (isinstance(fs, list) and fs and all(isinstance(s, str) for s in fs)):
                raise err("floor.from_static", "expected a non-empty list of marker names")
            if "clearance" in fk and not _is_num(floor["clearance"]):
                raise err("floor.clearance", "expected a number (metres)")
        elif "clearance" in fk:
            raise err("floor.clearance", "only used with from_static")

        points: dict[str, PointDef] = {}
        raw_pts = doc.get("points") or {}
        if not isinstance(raw_pts, dict):
            raise err("points", "expected a mapping NAME: {type: ...}")
        for nm, spec in raw_pts.items():
            key = f"points.{nm}"
            if not isinstance(spec, dict) or "type" not in spec:
                raise err(key, "expected a mapping with a 'type' "
                               f"(one of {sorted(POINT_TYPES)})")
            typ = spec["type"]
            if typ not in POINT_TYPES:
                raise err(f"{key}.type", f"{typ!r}; expected one of {sorted(POINT_TYPES)}")
            req, opt = POINT_TYPES[typ]
            have = set(spec) - {"type"}
            if req - have:
                raise err(key, f"type {typ} needs {sorted(req - have)}")
            if have - req - opt:
                raise err(f"{key}.{sorted(have - req - opt)[0]}",
                          f"unknown key for type {typ}; allowed: {sorted(req | opt)}")
            _check_point(typ, spec, key, err)
            points[str(nm)] = PointDef(str(nm), typ, dict(spec))

        raw_seg = doc.get("segments")
        if not isinstance(raw_seg, dict):
            raise err("segments", "required mapping SEGMENT: {proximal, distal} or "
                                  "{carried_with}")
        segs: dict[str, SegmentDef] = {}
        for nm, spec in raw_seg.items():
            key = f"segments.{nm}"
            if nm not in SEGMENTS:
                raise err(key, f"unknown segment; known: {SEGMENTS}")
            if not isinstance(spec, dict):
                raise err(key, "expected {proximal: P, distal: Q} or {carried_with: PARENT}")
            ks = set(spec)
            if ks == {"carried_with"}:
                segs[nm] = SegmentDef(nm, carried_with=str(spec["carried_with"]))
            elif ks == {"proximal", "distal"}:
                for e in ("proximal", "distal"):
                    if not isinstance(spec[e], str) or not spec[e]:
                        raise err(f"{key}.{e}", "expected a marker or point name")
                segs[nm] = SegmentDef(nm, proximal=spec["proximal"], distal=spec["distal"])
            else:
                extra = sorted(ks - {"proximal", "distal", "carried_with"})
                raise err(f"{key}.{extra[0]}" if extra else key,
                          "expected exactly {proximal, distal} or {carried_with}")
        missing = [s for s in SEGMENTS if s not in segs]
        if missing:
            raise err("segments", f"segments {missing} not listed; give their endpoints or "
                                  f"'carried_with: <parent>'")
        for s in segs.values():
            if s.carried_with is not None:
                par = segs.get(s.carried_with)
                if par is None:
                    raise err(f"segments.{s.name}.carried_with",
                              f"{s.carried_with!r} is not a segment")
                if par.carried_with is not None:
                    raise err(f"segments.{s.name}.carried_with",
                              f"parent {s.carried_with!r} is itself carried; name a measured "
                              f"segment")
        if not any(s.carried_with is None for s in segs.values()):
            raise err("segments", "no segment has endpoints")
        return cls(forward=fwd, up=up, units=units, name=str(doc.get("name", "")),
                   body_mass=mass, floor=dict(floor), points=points, segments=segs,
                   source=source)

    # -- queries ---------------------------------------------------------------------------------
    @property
    def measured(self) -> tuple[str, ...]:
        """Segments with endpoints, in SEGMENTS order."""
        return tuple(s for s in SEGMENTS if self.segments[s].carried_with is None)

    @property
    def carried(self) -> dict[str, str]:
        """Carried segment -> parent."""
        return {s: d.carried_with for s, d in self.segments.items() if d.carried_with}

    def needs_static(self) -> bool:
        """True when a CAST point or ``floor.from_static`` needs a static trial."""
        return any(p.type == "cast" for p in self.points.values()) or "from_static" in self.floor

    def axes(self) -> np.ndarray:
        """(3, 3) rows = lab unit vectors of sagittal forward (X), up (Y) and right (Z = X x Y)."""
        f = axis_vector(self.forward)
        u = axis_vector(self.up)
        return np.stack([f, u, np.cross(f, u)])

    def lab_direction(self, word: str) -> np.ndarray:
        f, u, r = self.axes()
        return {"forward": f, "backward": -f, "up": u, "down": -u, "right": r, "left": -r}[word]


def axis_vector(spec: str) -> np.ndarray:
    """Lab unit vector of "+X" / "-Z" / ..."""
    v = np.zeros(3)
    v["XYZ".index(spec[-1].upper())] = -1.0 if spec.startswith("-") else 1.0
    return v


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)


def _names(v) -> bool:
    return isinstance(v, list) and all(isinstance(s, str) and s for s in v)


def _check_point(typ: str, s: dict, key: str, err) -> None:
    if typ == "marker" and not isinstance(s["marker"], str):
        raise err(f"{key}.marker", "expected a marker name")
    if typ == "mean":
        if not _names(s["of"]) or len(s["of"]) < 1:
            raise err(f"{key}.of", "expected a non-empty list of names")
        if "weights" in s:
            w = s["weights"]
            if not (isinstance(w, list) and len(w) == len(s["of"]) and all(_is_num(x) for x in w)
                    and sum(w) > 0 and min(w) >= 0):
                raise err(f"{key}.weights", "expected one non-negative number per name, "
                                            "sum > 0")
    if typ == "harrington":
        if s["side"] not in ("r", "l"):
            raise err(f"{key}.side", f"{s['side']!r}; expected r or l")
        has_sac = "sacrum" in s
        has_psis = "rpsis" in s and "lpsis" in s
        if has_sac == has_psis:
            raise err(key, "give either 'sacrum' or both 'rpsis' and 'lpsis'")
    if typ == "cast":
        if not isinstance(s["landmark"], str):
            raise err(f"{key}.landmark", "expected a marker or point name of the static trial")
        if not _names(s["cluster"]) or len(set(s["cluster"])) < 3:
            raise err(f"{key}.cluster", "expected >= 3 distinct tracking markers")
    if typ == "along":
        if not (isinstance(s["from"], str) and isinstance(s["to"], str)):
            raise err(key, "'from' and 'to' must be names")
        if not _is_num(s["fraction"]):
            raise err(f"{key}.fraction", "expected a number")
    if typ == "offset":
        if not isinstance(s["from"], str):
            raise err(f"{key}.from", "expected a name")
        st = s["steps"]
        if not (isinstance(st, list) and st):
            raise err(f"{key}.steps", "expected a non-empty list of {direction, distance}")
        for i, step in enumerate(st):
            k2 = f"{key}.steps[{i}]"
            if not isinstance(step, dict) or set(step) != {"direction", "distance"}:
                raise err(k2, "expected exactly {direction, distance}")
            d = step["direction"]
            if not ((isinstance(d, str) and d in LAB_DIRECTIONS)
                    or (_names(d) and len(d) == 2)):
                raise err(f"{k2}.direction", f"{d!r}; expected [A, B] or one of "
                                             f"{LAB_DIRECTIONS}")
            dist = step["distance"]
            if _is_num(dist):
                continue
            if not (isinstance(dist, dict) and set(dist) == {"fraction", "of"}
                    and _is_num(dist["fraction"]) and _names(dist["of"])
                    and len(dist["of"]) == 2):
                raise err(f"{k2}.distance", "expected metres or {fraction: f, of: [A, B]}")


def load_marker_map(m) -> MarkerMap:
    """A MarkerMap from a MarkerMap, a path or a parsed dict."""
    if isinstance(m, MarkerMap):
        return m
    if isinstance(m, dict):
        return MarkerMap.from_dict(m)
    return MarkerMap.from_yaml(m)
