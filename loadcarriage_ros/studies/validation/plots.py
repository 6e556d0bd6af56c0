"""Figures of the validation against force plates (matplotlib, Agg backend, no rclpy)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...core.constants import G
from ..plotting import pyplot, save
from .analysis import Validation, true_runs


def plot_double_supports(episodes: dict[str, list[dict]], path) -> Path:
    """PNG: measured trailing-foot share of the vertical force and its Fx/Fy against the
    double-support progress, with the linear (2005) and smooth (2008) rules."""
    plt = pyplot()

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for name, eps in episodes.items():
        for e in eps:
            lab = f"{name}: {e['leading']} HS {e['t_hs']:.2f} s, T_ds {e['t_to'] - e['t_hs']:.3f} s"
            ax[0].plot(e["p"], e["share"], lw=1.2, label=lab)
            ax[1].plot(e["p"], e["ratio"], lw=1.2)
    pp = np.linspace(0, 1, 101)
    ax[0].plot(pp, 1 - pp, "k--", lw=2, label="linear rule (2005): 1 - p")
    ax[0].plot(pp, np.exp(-(2 * pp) ** 3), "k:", lw=2, label="smooth rule (2008): exp(-(2p)^3)")
    ax[0].set_xlabel("double-support progress p (force-plate events)")
    ax[0].set_ylabel("trailing foot's share of the vertical force")
    ax[0].legend(fontsize=7)
    ax[1].set_xlabel("double-support progress p")
    ax[1].set_ylabel("trailing foot's Fx/Fy (where Fy > 50 N)")
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    return save(fig, path, 100, mkdir=True)


def plot_validation(val: Validation, path, title: str = "") -> Path:
    """PNG of predicted vs measured vertical and fore-aft force per foot and in total
    (matplotlib, Agg), in % body weight; frames outside each panel's mask are shaded grey."""
    plt = pyplot()

    t = val.result.states.t
    bw = val.body_mass * G
    fig, axs = plt.subplots(2, 3, figsize=(14, 6.5), sharex=True)
    cols = (("right", val.measured.force[:, 0], val.idr.ground_force[:, 0], val.masks.foot[:, 0]),
            ("left", val.measured.force[:, 1], val.idr.ground_force[:, 1], val.masks.foot[:, 1]),
            ("total", val.measured.force.sum(axis=1), val.idr.total_ground_force,
             val.masks.total))
    for j, (side, meas, pred, mask) in enumerate(cols):
        for i, (comp, lab, key) in enumerate(((1, "vertical", "vertical"),
                                              (0, "fore-aft", "ap"))):
            ax = axs[i, j]
            for a, b in true_runs(~mask):
                ax.axvspan(t[a], t[b - 1], color="0.88", lw=0)
            ax.plot(t, 100 * meas[:, comp] / bw, "k-", lw=1.4, label="measured (plates)")
            ax.plot(t, 100 * pred[:, comp] / bw, "C3--", lw=1.4,
                    label="predicted (kinematics only)")
            st = val.summary[side][key]
            name = f"{side} foot" if side != "total" else "total"
            ax.set_title(f"{name}, {lab}: r {st['r']:.3f}, RMSE {st['rmse_bw_pct']:.1f} % BW",
                         fontsize=9)
            if j == 0:
                ax.set_ylabel("% body weight")
            ax.grid(alpha=0.3)
            if i == 1:
                ax.set_xlabel("time (s)")
    axs[0, 0].legend(fontsize=8, loc="upper right")
    fig.suptitle(title + "  (grey: frames not compared)", fontsize=10)
    fig.tight_layout()
    return save(fig, path, 100, mkdir=True)


__all__ = ["plot_validation", "plot_double_supports"]
