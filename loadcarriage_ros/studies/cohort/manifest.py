"""The manifest of a cohort study: trials, conditions, tasks, validated (schema: the package
docstring, docs/optimize.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from ...core.errors import ConfigError

TASKS: tuple[str, ...] = ("convert", "validate", "sweep", "optimize")


@dataclass(frozen=True)
class TrialSpec:
    """One trial of a manifest, with its files resolved (absolute paths) and its variant."""

    id: str
    markers: str | None = None
    static: str | None = None
    marker_map: str | None = None
    grf: str | None = None
    bag: str | None = None
    mass: float | None = None
    variant_of: str | None = None
    scale_mass: float | None = None
    resample_hz: float | None = None

    @property
    def files(self) -> dict[str, str]:
        return {r: p for r, p in (("markers", self.markers), ("static", self.static),
                                  ("marker_map", self.marker_map), ("grf", self.grf))
                if p is not None}

    @property
    def variant(self) -> str:
        parts = []
        if self.scale_mass is not None:
            parts.append(f"mass x{self.scale_mass:g}")
        if self.resample_hz is not None:
            parts.append(f"resampled {self.resample_hz:g} Hz")
        return ", ".join(parts)


@dataclass(frozen=True)
class Manifest:
    """A parsed, validated manifest (module docstring)."""

    path: str
    study: str
    tasks: tuple[str, ...]
    trials: tuple[TrialSpec, ...]
    pack_masses: tuple[float, ...]
    suspensions: tuple[tuple[float, float], ...]
    optimize: dict = field(default_factory=dict)
    pipeline_config: str | None = None
    pack_config: str | None = None
    write_bags: bool = False


_TRIAL_KEYS = {"id", "markers", "static", "marker_map", "grf", "bag", "mass", "variant_of",
               "scale_mass", "resample_hz"}
_TOP_KEYS = {"study", "tasks", "trials", "conditions", "optimize", "pipeline_config",
             "pack_config", "write_bags"}
_OPT_KEYS = {"objective", "bounds", "max_travel", "no_tensile", "fn_band", "popsize", "maxiter",
             "seed", "tol"}


def _num(v, where: str, *, positive: bool = True) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f"{where}: expected a finite number, got {v!r}")
    if positive and not v > 0:
        raise ConfigError(f"{where}: expected > 0, got {v!r}")
    return float(v)


def load_manifest(path) -> Manifest:
    """Read and check a manifest; every refusal names the file and the key."""
    import yaml
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the manifest: {exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(doc, Mapping):
        raise ConfigError(f"{path}: expected a mapping with 'trials' (and study, tasks, "
                          "conditions, optimize)")
    bad = sorted(set(doc) - _TOP_KEYS)
    if bad:
        raise ConfigError(f"{path}: unknown key(s) {bad}; expected some of {sorted(_TOP_KEYS)}")
    here = path.resolve().parent

    def rel(v, where):
        if not isinstance(v, str) or not v:
            raise ConfigError(f"{path}: {where}: expected a path, got {v!r}")
        p = Path(v)
        return str(p if p.is_absolute() else (here / p).resolve())

    tasks = doc.get("tasks", ["convert", "sweep"])
    if not isinstance(tasks, list) or not tasks or any(t not in TASKS for t in tasks):
        raise ConfigError(f"{path}: tasks: expected a list of {', '.join(TASKS)}, got {tasks!r}")
    cond = doc.get("conditions") or {}
    if not isinstance(cond, Mapping):
        raise ConfigError(f"{path}: conditions: expected a mapping")
    badc = sorted(set(cond) - {"pack_mass", "suspensions", "grid"})
    if badc:
        raise ConfigError(f"{path}: conditions: unknown key(s) {badc}; expected pack_mass, "
                          "suspensions, grid")
    masses = cond.get("pack_mass", [10.0])
    masses = masses if isinstance(masses, list) else [masses]
    masses = tuple(_num(m, f"{path}: conditions.pack_mass") for m in masses)
    sus: list[tuple[float, float]] = []
    for i, s in enumerate(cond.get("suspensions") or []):
        if not isinstance(s, Mapping) or set(s) != {"k", "zeta"}:
            raise ConfigError(f"{path}: conditions.suspensions[{i}]: expected {{k: .., zeta: ..}}, "
                              f"got {s!r}")
        sus.append((_num(s["k"], f"{path}: conditions.suspensions[{i}].k"),
                    _num(s["zeta"], f"{path}: conditions.suspensions[{i}].zeta", positive=False)))
    grid = cond.get("grid")
    if grid is not None:
        if not isinstance(grid, Mapping) or set(grid) != {"k", "zeta"}:
            raise ConfigError(f"{path}: conditions.grid: expected {{k: [..], zeta: [..]}}")
        for k in grid["k"]:
            for z in grid["zeta"]:
                sus.append((_num(k, f"{path}: conditions.grid.k"),
                            _num(z, f"{path}: conditions.grid.zeta", positive=False)))
    if "sweep" in tasks and not sus:
        raise ConfigError(f"{path}: the sweep task needs conditions.suspensions or conditions.grid")
    opt = dict(doc.get("optimize") or {})
    bado = sorted(set(opt) - _OPT_KEYS)
    if bado:
        raise ConfigError(f"{path}: optimize: unknown key(s) {bado}; expected some of "
                          f"{sorted(_OPT_KEYS)}")
    if "optimize" in tasks:
        _optimize_setup(opt, f"{path}: optimize")        # validated before any work
    raw = doc.get("trials")
    if not isinstance(raw, list) or not raw:
        raise ConfigError(f"{path}: trials: expected a non-empty list")
    specs: dict[str, dict] = {}
    order = []
    for i, t in enumerate(raw):
        where = f"{path}: trials[{i}]"
        if not isinstance(t, Mapping):
            raise ConfigError(f"{where}: expected a mapping")
        badt = sorted(set(t) - _TRIAL_KEYS)
        if badt:
            raise ConfigError(f"{where}: unknown key(s) {badt}; expected some of "
                              f"{sorted(_TRIAL_KEYS)}")
        tid = t.get("id")
        if not isinstance(tid, str) or not tid:
            raise ConfigError(f"{where}: id: expected a name")
        if tid in specs:
            raise ConfigError(f"{where}: id {tid!r} appears twice")
        d: dict[str, Any] = {"id": tid}
        if "variant_of" in t:
            src = t["variant_of"]
            if src not in specs or specs[src].get("variant_of"):
                raise ConfigError(f"{where}: variant_of {src!r}: expected the id of an earlier "
                                  "trial that is not itself a variant")
            d.update({k: v for k, v in specs[src].items() if k != "id"})
            d["variant_of"] = src
            if any(k in t for k in ("markers", "static", "marker_map", "grf", "bag")):
                raise ConfigError(f"{where}: a variant takes its files from {src!r}")
        for k in ("markers", "static", "marker_map", "grf", "bag"):
            if k in t:
                d[k] = rel(t[k], f"trials[{i}].{k}")
        if "mass" in t:
            d["mass"] = _num(t["mass"], f"{where}.mass")
        if "scale_mass" in t:
            d["scale_mass"] = _num(t["scale_mass"], f"{where}.scale_mass")
        if "resample_hz" in t:
            d["resample_hz"] = _num(t["resample_hz"], f"{where}.resample_hz")
        if not d.get("bag") and not (d.get("markers") and d.get("marker_map")):
            raise ConfigError(f"{where}: give a bag, or markers and marker_map")
        if d.get("bag") and d.get("markers"):
            raise ConfigError(f"{where}: give a bag or markers, not both")
        specs[tid] = d
        order.append(tid)
    wb = doc.get("write_bags", False)
    if not isinstance(wb, bool):
        raise ConfigError(f"{path}: write_bags: expected true or false, got {wb!r}")
    return Manifest(path=str(path), study=str(doc.get("study", path.stem)), tasks=tuple(tasks),
                    write_bags=wb,
                    trials=tuple(TrialSpec(**specs[i]) for i in order), pack_masses=masses,
                    suspensions=tuple(sus), optimize=opt,
                    pipeline_config=rel(doc["pipeline_config"], "pipeline_config")
                    if doc.get("pipeline_config") else None,
                    pack_config=rel(doc["pack_config"], "pack_config")
                    if doc.get("pack_config") else None)


def _optimize_setup(opt: Mapping[str, Any], where: str):
    from .. import optimize as O
    try:
        space = O.DesignSpace.parse(opt.get("bounds", "k=0.2:1,zeta=0.15:0.6"))
        objective = O.Objective.parse(opt.get("objective", "strap_peak"))
        band = opt.get("fn_band")
        cons = O.Constraints(travel_max=opt.get("max_travel"), no_tensile=bool(opt.get("no_tensile")),
                             fn_band=tuple(band) if band is not None else None)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    kw = {}
    for key, default in (("popsize", 8), ("maxiter", 30), ("seed", 0)):
        v = opt.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int) or v < (0 if key == "seed" else 1):
            raise ConfigError(f"{where}.{key}: expected an integer, got {v!r}")
        kw[key] = v
    kw["tol"] = _num(opt.get("tol", 1e-3), f"{where}.tol")
    return space, objective, cons, kw


__all__ = ["TASKS", "TrialSpec", "Manifest", "load_manifest"]
