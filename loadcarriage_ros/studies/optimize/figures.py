"""The figures of a design study (matplotlib, Agg)."""

from __future__ import annotations

import numpy as np

from .search import METRICS, DesignResult


def design_figures(res: DesignResult, out, grid_map) -> list:
    """``optimize.png`` (objective map of the first two variables + convergence) and, with a
    Pareto front, ``pareto.png`` in ``out``; returns the paths."""
    from ..plotting import pyplot
    plt = pyplot()
    pb, r, sp = res.problem, res.result, res.problem.space
    obj = pb.objective
    paths = []
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), dpi=100)
    ax = axes[0]
    if grid_map is not None and r.best is not None:
        a, b, val, ok = grid_map
        cs = ax.contourf(b, a, val, levels=20, cmap="viridis")
        fig.colorbar(cs, ax=ax, label=f"{obj.name} ({obj.unit})")
        if not ok.all():
            ax.contourf(b, a, (~ok).astype(float), levels=[0.5, 1.5], colors="none",
                        hatches=["//"])
            ax.contour(b, a, ok.astype(float), levels=[0.5], colors="w", linewidths=1)
        gx = [p.x for p in res.grid]
        if gx:
            ax.plot([x[1] for x in gx], [x[0] for x in gx], "o", mfc="none", mec="w",
                    label="paper grid")
        if res.grid_best is not None:
            ax.plot(res.grid_best.x[1], res.grid_best.x[0], "s", mfc="none", mec="r", ms=10,
                    label="best grid point")
        ax.plot(r.best.x[1], r.best.x[0], "*", color="r", ms=14, label="optimum")
        ax.set_xlabel(sp.names[1])
        ax.set_ylabel(sp.names[0])
        ax.set_title("objective (hatched: infeasible)")
        ax.legend(loc="best", fontsize=8)
    else:
        ax.axis("off")
    ax = axes[1]
    if r.history:
        ax.plot(np.arange(1, len(r.history) + 1), r.history, "-o", ms=3)
        ax.set_xlabel("generation")
        ax.set_ylabel(f"best penalised {obj.name}")
        ax.set_title(f"convergence ({r.n_eval} evaluations)")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "optimize.png")
    plt.close(fig)
    paths.append(out / "optimize.png")
    if res.pareto is not None and res.pareto.front:
        pr = res.pareto
        n1, n2 = pr.objectives
        fig, ax = plt.subplots(figsize=(6, 4.5), dpi=100)
        feas = [p for p in pb.points() if p.feasible]
        ax.plot([p.metrics[n1] for p in feas], [p.metrics[n2] for p in feas], ".", color="0.75",
                ms=3, label="feasible evaluations")
        ax.plot([p.metrics[n1] for p in pr.front], [p.metrics[n2] for p in pr.front], "o-",
                color="C3", ms=4, label="non-dominated")
        ax.set_xlabel(f"{n1} ({METRICS[n1][1]})")
        ax.set_ylabel(f"{n2} ({METRICS[n2][1]})")
        ax.legend()
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(out / "pareto.png")
        plt.close(fig)
        paths.append(out / "pareto.png")
    return paths


__all__ = ["design_figures"]
