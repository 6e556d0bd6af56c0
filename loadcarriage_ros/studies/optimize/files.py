"""The files of a design study: the optimum's pack YAML, optimize.json / .md / .png, pareto.csv."""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from ...core.pack import PackModel
from .figures import design_figures
from .report import report_markdown
from .search import METRICS, DesignResult, objective_map


def pack_yaml_text(pack: PackModel, base_doc: Mapping[str, Any] | None, header: str) -> str:
    """A pack YAML (config/pack.yaml schema) of ``pack``: the base file's sections as the user
    wrote them (geometry, K0, position convention), with the suspension's stiffness, damping and
    nonlinear terms and the strap share replaced by the design's (K and b1 in SI units)."""
    import yaml
    doc = {k: dict(v or {}) for k, v in (base_doc or {}).items()}
    for sec in ("pack", "suspension", "straps"):
        doc.setdefault(sec, {})
    doc["pack"]["mass"] = pack.mass
    susp = doc["suspension"]
    for key in ("a1", "K", "k", "b1", "zeta"):
        susp.pop(key, None)
    susp["K0"] = pack.K0
    susp["K"] = pack.a1
    susp["b1"] = pack.b1
    for key in ("a2", "a3", "b2", "b3", "c1", "c2", "c3"):
        susp[key] = getattr(pack, key)
    doc["straps"]["hip_tangential_share"] = pack.straps.hip_tangential_share
    body = yaml.safe_dump({"pack": doc["pack"], "suspension": susp, "straps": doc["straps"],
                           **{k: v for k, v in doc.items() if k not in ("pack", "suspension", "straps")}},
                          sort_keys=False)
    return "".join(f"# {line}\n" for line in header.splitlines()) + body


def pack_yaml_mismatch(path, pack: PackModel) -> list[str]:
    """The PackModel fields in which the pack file at ``path`` (read back by PackModel.from_yaml,
    as ``run --pack-config`` reads it) differs from ``pack``; [] = it is the optimum's pack."""
    from dataclasses import fields
    back = PackModel.from_yaml(path)
    return [f.name for f in fields(PackModel) if f.compare
            and getattr(back, f.name) != getattr(pack, f.name)]


def write_design(res: DesignResult, out_dir, meta: Mapping[str, Any], *,
                 base_doc: Mapping[str, Any] | None = None, map_points: int = 21) -> list:
    """``pack.yaml`` (the optimum, for ``run --pack-config``), ``optimize.json`` (everything),
    ``optimize.md`` (the report), ``optimize.png`` (objective map + convergence) and, with a
    Pareto front, ``pareto.csv`` and ``pareto.png``. Returns the paths written."""
    import json
    from pathlib import Path
    from ...io.tables import write_rows_csv
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pb, r, sp = res.problem, res.result, res.problem.space
    obj = pb.objective
    paths = []
    best = r.best
    doc: dict[str, Any] = {"inputs": dict(meta), "objective": obj.name, "objective_unit": obj.unit,
                           "objective_terms": [list(t) for t in obj.terms],
                           "objective_reference": dict(obj.ref),
                           "constraints": pb.constraints.as_dict(), "bounds": sp.text(),
                           "search": {"evaluations": r.n_eval, "generations": r.generations,
                                      "wall_s": r.wall_s, "message": r.message,
                                      "evaluations_to_best": r.evals_to_best,
                                      "de_best": r.de_best.value, "polished": r.polished.value,
                                      "history": r.history, "workers": pb.workers},
                           **res.info}
    if best is not None:
        doc["optimum"] = {"params": sp.params(best.x), "objective": obj(best.metrics),
                          "metrics": best.metrics,
                          "pack": {"K_N_per_m": res.pack.a1, "k": res.pack.k,
                                   "b1_N_s_per_m": res.pack.b1, "zeta": res.pack.zeta,
                                   "f_n_hz": res.pack.natural_frequency}}
        text = pack_yaml_text(res.pack, base_doc, (
            f"Pack of the optimum found by `loadcarriage optimize` ({meta.get('command', '')}).\n"
            f"Objective {obj.name} = {obj(best.metrics):.6g} {obj.unit}; constraints: "
            f"{pb.constraints.text()}; bounds {sp.text()}.\n"
            f"Use it with: loadcarriage run --bag BAG --pack-config pack.yaml"))
        (out / "pack.yaml").write_text(text)
        paths.append(out / "pack.yaml")
    if res.grid_best is not None:
        gb = res.grid_best
        doc["grid_best"] = {"params": sp.params(gb.x), "objective": obj(gb.metrics),
                            "metrics": gb.metrics}
        if best is not None:
            doc["improvement_vs_grid"] = (obj(gb.metrics) - obj(best.metrics)) / obj(gb.metrics)
    doc["grid"] = [{"params": sp.params(p.x), "objective": obj(p.metrics) if p.metrics else None,
                    "feasible": p.feasible, "error": p.error} for p in res.grid]
    doc["sensitivity"] = res.sensitivity
    doc["rows"] = res.rows
    if res.pareto is not None:
        pr = res.pareto
        n1, n2 = pr.objectives
        doc["pareto"] = {"objectives": list(pr.objectives), "points": len(pr.front),
                         "feasible_evaluated": pr.n_feasible, "evaluations": pr.n_eval,
                         "wall_s": pr.wall_s,
                         "front": [{**sp.params(p.x), n1: p.metrics[n1], n2: p.metrics[n2]}
                                   for p in pr.front]}
        cols = list(sp.names) + [n1, n2] + [m for m in METRICS if m not in (n1, n2)]
        write_rows_csv(out / "pareto.csv", cols,
                       [{**sp.params(p.x), **p.metrics} for p in pr.front])
        paths.append(out / "pareto.csv")
    grid_map = None
    if best is not None and len(sp.names) >= 2 and map_points >= 3:
        grid_map = objective_map(pb, best.x, map_points)
    paths += design_figures(res, out, grid_map)
    (out / "optimize.json").write_text(json.dumps(doc, indent=1, default=_json_default) + "\n")
    paths.append(out / "optimize.json")
    (out / "optimize.md").write_text(report_markdown(res, meta))
    paths.append(out / "optimize.md")
    return paths


def _json_default(v):
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return str(v)


__all__ = ["pack_yaml_text", "pack_yaml_mismatch", "write_design"]
