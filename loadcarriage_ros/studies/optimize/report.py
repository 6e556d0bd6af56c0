"""The human report of a design study (optimize.md)."""

from __future__ import annotations

from typing import Any, Mapping

from .search import DesignResult, DesignSpace


def _fmt_params(space: DesignSpace, x) -> str:
    return ", ".join(f"{n} = {v:.4g}" for n, v in zip(space.names, x))


def report_markdown(res: DesignResult, meta: Mapping[str, Any]) -> str:
    """The human report of a design study (written as optimize.md)."""
    pb, r, sp = res.problem, res.result, res.problem.space
    obj = pb.objective
    L = [f"# Suspension optimum: {obj.name}", ""]
    if meta.get("command"):
        L += ["```", str(meta["command"]), "```", ""]
    L += [f"* trial: {meta.get('bag', '?')} (body mass {meta.get('body_mass_kg', float('nan')):g} kg), "
          f"pack {res.problem.evaluate.mass:g} kg, K0 = {res.problem.evaluate.base.K0:g} N/m",
          f"* objective: {obj.name} ({obj.unit}) over the steady gait cycle",
          f"* constraints: {pb.constraints.text()}; the pack cycle must reach its steady state",
          f"* bounds: {sp.text()}",
          f"* search: differential evolution, {r.generations} generations, then Nelder-Mead: "
          f"{r.n_eval} model evaluations in {r.wall_s:.1f} s ({pb.workers} process"
          f"{'es' if pb.workers > 1 else ''}); best found after {r.evals_to_best} "
          f"evaluations; DE best {r.de_best.value:.5g}, after the polish {r.polished.value:.5g}", ""]
    if r.best is None:
        L += ["**No feasible design was found** in the box under these constraints.", ""]
        return "\n".join(L) + "\n"
    b = r.best
    pk = res.pack
    L += ["## Optimum", "",
          f"{_fmt_params(sp, b.x)}: objective **{obj(b.metrics):.4g} {obj.unit}**; "
          f"K = {pk.a1:.1f} N/m (k = {pk.k:.3f}), b1 = {pk.b1:.1f} N s/m (zeta = {pk.zeta:.3f}), "
          f"f_n = {pk.natural_frequency:.2f} Hz. Pack file: `pack.yaml` "
          "(`loadcarriage run --bag BAG --pack-config pack.yaml`).", ""]
    cols = [("strap_peak", "N", 1), ("strap_rms", "N", 1), ("pack_fy_peak", "N", 1),
            ("hip_peak", "N", 0), ("knee_peak", "N", 0), ("mee", "J", 1), ("travel", "mm", 1),
            ("tensile", "N", 1), ("f_n", "Hz", 2)]
    L += ["| design | " + " | ".join(f"{c} ({u})" for c, u, _ in cols) + " | objective |",
          "| --- |" + " --- |" * (len(cols) + 1)]

    def line(name, p):
        vals = []
        for c, u, d in cols:
            v = p.metrics[c] * (1000 if u == "mm" else 1)
            vals.append(f"{v:.{d}f}")
        return f"| {name} | " + " | ".join(vals) + f" | {obj(p.metrics):.4g} |"
    L.append(line("optimum", b))
    if res.grid_best is not None:
        L.append(line(f"best paper-grid point ({_fmt_params(sp, res.grid_best.x)})",
                      res.grid_best))
    ref = pb.point(tuple(res.info["reference_params"][n] for n in sp.names))
    L.append(line(f"reference ({_fmt_params(sp, ref.x)})", ref))
    L.append("")
    nf = sum(p.feasible for p in res.grid)
    if res.grid:
        if res.grid_best is not None:
            g = obj(res.grid_best.metrics)
            outside = sum(any(not (lo <= v <= hi) for v, lo, hi in zip(p.x, sp.lo, sp.hi))
                          for p in res.grid)
            L += [f"Paper grid ({len(res.grid)} points, {nf} feasible"
                  + (f", {outside} outside the box" if outside else "")
                  + f"): best {g:.4g} {obj.unit}; "
                  f"the optimum is {100 * (g - obj(b.metrics)) / g:.2f} % lower.", ""]
        else:
            L += [f"Paper grid: none of its {len(res.grid)} points satisfies the constraints.", ""]
    L += ["## Sensitivity around the optimum", "",
          "Objective at the optimum with one parameter moved by 2 % of its range (clipped to the "
          "box); elasticity = d ln f / d ln p (central difference).", "",
          "| parameter | at optimum | - step | f(- step) change | + step | f(+ step) change | elasticity |",
          "| --- | --- | --- | --- | --- | --- | --- |"]
    for s in res.sensitivity:
        def side(k):
            ch = f"{100 * s[k + '_rel']:+.2f} %"
            return f"{s[k + '_x']:.4g} | {ch}{'' if s[k + '_feasible'] else ' (infeasible)'}"
        L.append(f"| {s['parameter']} | {s['value']:.4g} | {side('minus')} | {side('plus')} | "
                 f"{s['elasticity']:.3g} |")
    L.append("")
    if res.pareto is not None:
        pr = res.pareto
        n1, n2 = pr.objectives
        L += [f"## Pareto front: {n1} vs {n2}", "",
              f"{len(pr.front)} non-dominated designs of {pr.n_feasible} feasible evaluated "
              f"({pr.n_eval} new evaluations, {pr.wall_s:.1f} s): `pareto.csv`, `pareto.png`.", "",
              "| " + " | ".join(sp.names) + f" | {n1} | {n2} |",
              "|" + " --- |" * (len(sp.names) + 2)]
        step = max(1, len(pr.front) // 12)
        for p in pr.front[::step]:
            L.append("| " + " | ".join(f"{v:.4g}" for v in p.x) +
                     f" | {p.metrics[n1]:.2f} | {p.metrics[n2]:.2f} |")
        L.append("")
    L += ["![optimum](optimize.png)", ""]
    return "\n".join(L) + "\n"


__all__ = ["report_markdown"]
