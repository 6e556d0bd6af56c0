#!/usr/bin/env python3
"""Figure of the accuracy-vs-lag curves of every estimator (README "Choosing the lag").

    .venv/bin/python bench/plot_accuracy.py [--json bench/_parts/accuracy.json]
        [--out docs/figures/accuracy_vs_lag.png]

Reads the output of bench_accuracy.py (nothing is recomputed): per group (ground reactions,
joint moments, pack force) the mean RMS error against the zero-phase result, % of range, against
the algorithmic lag in ms; solid lines 120 Hz, dashed 60 Hz; the issue-18 targets at 50 ms
(ground 1.2 %, moments 4.3 %, pack 2.4 %) as crosses. Top: the looped cycle (every lag);
bottom: every shared recorded trial at 120 Hz (50, 100, 200 ms; rows 0.5 s .. end - 0.3 s),
where strides differ.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TARGETS_50MS = {"ground": 1.2, "moments": 4.3, "pack": 2.4}
TITLES = {"ground": "ground reactions", "moments": "joint moments", "pack": "pack force"}
COLORS = {"butterworth": "tab:blue", "butterworth:end_pad_factor=2": "tab:purple",
          "kalman": "tab:orange", "predictive": "tab:green"}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", default=str(REPO / "bench" / "_parts" / "accuracy.json"))
    ap.add_argument("--out", default=str(REPO / "docs" / "figures" / "accuracy_vs_lag.png"))
    args = ap.parse_args(argv)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    doc = json.loads(Path(args.json).read_text())
    trials = doc.get("real", {}).get("trials") or {}
    # recorded trials at 120 Hz (native or resampled): one line style per trial
    real = [(name, r) for name, tr in trials.items() for r in tr["rates"]
            if abs(r["rate_hz"] - 120.0) < 1e-6]
    nrow = 2 if real else 1
    fig, axs = plt.subplots(nrow, 3, figsize=(13, 4.2 * nrow), sharex=True, squeeze=False)
    axes = axs[0]
    for ax, g in zip(axes, ("ground", "moments", "pack")):
        for c in doc["curves"]:
            est = c.get("estimator", "butterworth")
            ms = [p["lag_ms"] for p in c["points"]]
            err = [p["errors"][g]["mean_pct"] for p in c["points"]]
            style = "-" if c["rate_hz"] > 100 else "--"
            ax.plot(ms, err, style, color=COLORS.get(est, "k"), marker="." if style == "-" else
                    None, label=f"{est} {c['rate_hz']:.0f} Hz")
        ax.plot([50], [TARGETS_50MS[g]], "kx", ms=10, mew=2, label="target at 50 ms")
        ax.axvline(75, color="0.7", lw=0.8)
        ax.set_yscale("log")
        ax.set_title(TITLES[g])
        ax.set_xlabel("algorithmic lag (ms)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("looped cycle (seamless, periodic):\nRMS error vs zero-phase (% of range)")
    axes[2].legend(fontsize=8)
    if real:
        for ax, g in zip(axs[1], ("ground", "moments", "pack")):
            for i, (name, r) in enumerate(real):
                for est in COLORS:
                    pts = [p for p in r["points"] if p["estimator"] == est]
                    if not pts:
                        continue
                    style = ("-", "--", "-.")[i % 3]
                    # the Butterworth wide and pale underneath: on a trial shorter than a
                    # stride range the predictive estimator falls back to it exactly
                    wide = est == "butterworth"
                    ax.plot([p["lag_ms"] for p in pts],
                            [p["errors"][g]["mean_pct"] for p in pts], style,
                            color=COLORS[est], marker="o", lw=4 if wide else 1.5,
                            alpha=0.45 if wide else 1.0, ms=9 if wide else 5,
                            label=f"{est}, {name}")
            ax.plot([50], [TARGETS_50MS[g]], "kx", ms=10, mew=2)
            ax.axvline(75, color="0.7", lw=0.8)
            ax.set_yscale("log")
            ax.set_xlabel("algorithmic lag (ms)")
            ax.grid(True, which="both", alpha=0.3)
        axs[1][0].set_ylabel("recorded trials at 120 Hz:\nRMS error vs zero-phase (% of range)")
        axs[1][2].legend(fontsize=8)
    fig.suptitle("Streaming vs offline zero-phase (bench/bench_accuracy.py): top gait2354 cycle "
                 "looped, bottom the recorded trials; grey line: 75 ms")
    fig.tight_layout()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
