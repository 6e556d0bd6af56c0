"""Defaults chosen across trials: leave-one-trial-out over every shared trial with force plates.

``python -m loadcarriage_ros.studies.validation.loo [--data ../shared/data] [--json out.json]
[--plot-double-supports PNG]`` prints the tables of docs/validation.md ("Defaults chosen by leave-one-trial-out",
"Double-support transfer, measured") and optionally draws its double-support figure;
with ``--estimator`` instead the leave-one-trial-out choice of the default streaming estimator
(``kinematics.estimator``, :mod:`.estimator_loo`).

Every parameter of the kinematics-only prediction that is chosen or fitted on data is chosen on
the OTHER trials and judged on the one left out, never on the trial it is judged on:

1. ``kinematics.cutoff_hz`` from the grid :data:`CUTOFFS` (the other parameters at their
   config values), by the score below;
2. ``inverse_dynamics.transfer`` x ``cop_rule`` (:data:`RULES`: linear x cop/moment, and smooth,
   whose published form has no CoP reading), with that cut-off;
3. the gait-event offsets ``hs_offset_s`` / ``to_offset_s`` and ``r_to`` by
   :func:`validation.fit_transfer` with those choices.

The held-out trial is then run with the fold's choices and, for comparison, with the config's
defaults.  **Plates are low-passed the same fixed way for every setting** (zero-phase 4th-order
Butterworth at :data:`PLATE_CUTOFF_HZ`), so a lower kinematic cut-off cannot look better by
smoothing the reference too.  Score (lower is better): the mean RMSE (% body weight) of the
total vertical and fore-aft force and of each foot's vertical and fore-aft force (a foot with
no stance compared, e.g. walking5's left foot whose only plate contact is partial, is not
counted).

Besides the fixed grid, a per-trial cut-off chosen from the markers alone (Winter's residual
analysis, :func:`core.residual.residual_cutoff`) is compared with a fixed 6 Hz on each trial.
No MODEL.md equation: this is the validation protocol.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: kinematic cut-offs tried (Hz); 6 Hz is the paper's.
CUTOFFS = (4.0, 5.0, 6.0, 7.0, 8.0, 10.0)
#: transfer rule / CoP reading pairs tried.  ``cop_rule`` applies to the linear rule only: Ren et
#: al. (2008)'s smooth transition as published splits the ground moment itself
#: (core/inverse_dynamics.py), so it is tried once (with the ignored cop_rule at "cop").
RULES = ("linear/cop", "linear/moment", "smooth/cop")
#: the fixed low-pass of the plates for every setting (Hz).
PLATE_CUTOFF_HZ = 6.0
REPO = Path(__file__).resolve().parents[3]


def shared_trials(data: Path) -> dict[str, dict]:
    """The shared trials with plates, as validate would read them."""
    g = data / "gait2354"
    return {
        "gait2354": dict(markers=g / "subject01_walk1.trc", static=g / "subject01_static.trc",
                         marker_map=REPO / "config" / "markers_gait2354.yaml",
                         grf=g / "subject01_walk1_grf.mot"),
        "walking5": dict(markers=data / "c3d" / "walking5.c3d", static=None,
                         marker_map=REPO / "config" / "markers_walking5.yaml", grf=None),
    }


@dataclass
class Loaded:
    name: str
    trial: object
    plates: object
    exclude: object = None     # frames outside the widest filter-edge band of all settings


def load(data: Path) -> list[Loaded]:
    from ...io.plates import measured_plates
    from ...io.trial import load_trial

    out = []
    for name, spec in shared_trials(data).items():
        if not Path(spec["markers"]).exists():
            continue
        tr = load_trial(spec["markers"], spec["marker_map"], static=spec["static"])
        out.append(Loaded(name, tr, measured_plates(tr, spec["grf"])))
    return out


#: the untuned starting point (before this protocol): the paper's 6 Hz, the 2005 linear rule,
#: the CoP reading, r_to 0.35 (read off the gait2354 plates when the core was written), no
#: event offsets.  The config's own values are never used here (they came out of this
#: protocol, on all trials), so a fold cannot see its held-out trial through them.
DEFAULTS = {"cutoff_hz": 6.0, "transfer": "linear", "cop_rule": "cop", "r_to": 0.35,
            "hs_offset_s": 0.0, "to_offset_s": 0.0}


def validate_with(t: Loaded, params: dict, *, keep=False):
    """validate_trial of one trial with ``params`` (None = the config's value); plates fixed."""
    from ...core.pipeline import load_config
    from .analysis import validate_trial

    kin = {} if params.get("cutoff_hz") is None else {"cutoff_hz": float(params["cutoff_hz"])}
    idp = {k: params[k] for k in ("transfer", "cop_rule", "r_to") if params.get(k) is not None}
    over = {"gait": {"hs_offset_s": 0.0, "to_offset_s": 0.0}}   # offsets applied below only
    if kin:
        over["kinematics"] = kin
    if idp:
        over["inverse_dynamics"] = idp
    cfg = load_config(body_mass=t.trial.body_mass, pack=None, overrides=over)
    v = validate_trial(t.trial.frames, cfg, t.plates, grf_cutoff=PLATE_CUTOFF_HZ,
                       hs_offset_s=params.get("hs_offset_s", 0.0),
                       to_offset_s=params.get("to_offset_s", 0.0), exclude=t.exclude)
    return v if keep else v.summary


def common_frames(trials: list[Loaded], lowest_hz: float) -> None:
    """Set each trial's ``exclude`` to the filter-edge band of the lowest cut-off compared (the
    widest band), so that every setting is judged on the same frames."""
    from ...core.pipeline import load_config, run_batch
    from .analysis import zero_phase_no_pack

    for t in trials:
        cfg = load_config(body_mass=t.trial.body_mass, pack=None,
                          overrides={"kinematics": {"cutoff_hz": float(lowest_hz)}})
        res = run_batch(t.trial.frames, zero_phase_no_pack(cfg))
        t.exclude = np.asarray(res.report.edge, bool)


def cop_mean(s: dict) -> float:
    v = [s[k]["cop_rmse_mm"] for k in ("right", "left")
         if s[k]["cop_rmse_mm"] is not None and math.isfinite(s[k]["cop_rmse_mm"])]
    return float(np.mean(v)) if v else float("inf")


def score(s: dict) -> float:
    """Mean RMSE % BW of the total's and each compared foot's vertical and fore-aft force."""
    vals = [s["total"]["vertical"]["rmse_bw_pct"], s["total"]["ap"]["rmse_bw_pct"]]
    for side in ("right", "left"):
        if s[side]["vertical"]["r"] is not None and math.isfinite(s[side]["vertical"]["r"]):
            vals += [s[side]["vertical"]["rmse_bw_pct"], s[side]["ap"]["rmse_bw_pct"]]
    return float(np.mean(vals))


def choose(train: list[Loaded]) -> tuple[dict, dict]:
    """The parameters chosen on ``train`` (steps 1-3 of the module docstring) and the log."""
    from .analysis import fit_transfer

    log: dict = {}
    cut = {c: float(np.mean([score(validate_with(t, dict(DEFAULTS, cutoff_hz=c)))
                             for t in train]))
           for c in CUTOFFS}
    best_c = min(cut, key=cut.get)
    log["cutoff_scores"] = cut
    rules, cops = {}, {}
    for key in RULES:
        tr_, cr = key.split("/")
        p = dict(DEFAULTS, cutoff_hz=best_c, transfer=tr_, cop_rule=cr)
        ss = [validate_with(t, p) for t in train]
        rules[key] = float(np.mean([score(x) for x in ss]))
        cops[key] = float(np.mean([cop_mean(x) for x in ss]))
    # the force score first; the CoP RMSE breaks ties (cop_rule does not change the forces)
    best_r = min(rules, key=lambda k: (round(rules[k], 6), cops[k]))
    log["rule_cop_mm"] = cops
    log["rule_scores"] = rules
    transfer, cop_rule = best_r.split("/")
    base = dict(DEFAULTS, cutoff_hz=best_c, transfer=transfer, cop_rule=cop_rule)
    fits = [fit_transfer(validate_with(t, base, keep=True)) for t in train]
    w_hs = [f["n_hs"] for f in fits]
    w_to = [f["n_to"] for f in fits]
    params = dict(base,
                  hs_offset_s=float(np.average([f["hs_offset_s"] for f in fits],
                                               weights=w_hs)) if sum(w_hs) else 0.0,
                  to_offset_s=float(np.average([f["to_offset_s"] for f in fits],
                                               weights=w_to)) if sum(w_to) else 0.0,
                  r_to=float(np.mean([f["r_to"] for f in fits])))
    log["fits"] = fits
    return params, log


def _row(s: dict) -> dict:
    def pair(d):
        return [d["r"], d["rmse_bw_pct"]]
    return {"total_vertical": pair(s["total"]["vertical"]), "total_ap": pair(s["total"]["ap"]),
            "right_vertical": pair(s["right"]["vertical"]), "right_ap": pair(s["right"]["ap"]),
            "left_vertical": pair(s["left"]["vertical"]), "left_ap": pair(s["left"]["ap"]),
            "right_cop_mm": s["right"]["cop_rmse_mm"], "left_cop_mm": s["left"]["cop_rmse_mm"],
            "frames": s["frames"], "partial_contacts": s["partial_contacts"]["count"],
            "score": score(s)}


def leave_one_out(trials: list[Loaded]) -> dict:
    """Every fold (held-out trial, parameters chosen on the others, its numbers with them and
    with the config defaults) and the residual-analysis comparison per trial."""
    from ...core.pipeline import load_config
    from ...core.residual import residual_cutoff

    resid_fc = {}
    for t in trials:
        cfg = load_config(body_mass=t.trial.body_mass, pack=None)
        resid_fc[t.name] = residual_cutoff(t.trial.frames, order=cfg.order)
    common_frames(trials, min(min(CUTOFFS), min(fc for fc, _ in resid_fc.values())))
    folds = []
    for k, held in enumerate(trials):
        train = [t for j, t in enumerate(trials) if j != k]
        params, log = choose(train)
        folds.append({"held_out": held.name, "chosen_on": [t.name for t in train],
                      "params": params, "log": log,
                      "held_out_chosen": _row(validate_with(held, params)),
                      "held_out_defaults": _row(validate_with(held, DEFAULTS))})
    resid = []
    for t in trials:
        fc, info = resid_fc[t.name]
        resid.append({"trial": t.name, "residual_cutoff_hz": fc, "signals": info["n"],
                      "fixed_6hz": _row(validate_with(t, dict(DEFAULTS, cutoff_hz=6.0))),
                      "residual": _row(validate_with(t, dict(DEFAULTS, cutoff_hz=fc)))})
    final, flog = choose(trials)
    return {"plate_cutoff_hz": PLATE_CUTOFF_HZ, "cutoffs": list(CUTOFFS), "folds": folds,
            "residual": resid, "pooled": {"params": final, "log": flog,
                                          "rows": {t.name: _row(validate_with(t, final))
                                                   for t in trials}},
            "double_supports": double_support_rules(trials),
            "config": {"params": config_params(),
                       "rows": {t.name: _row(validate_with(t, config_params())) for t in trials}}}


def double_support_rules(trials: list[Loaded]) -> list[dict]:
    """The double supports the plates alone show (:func:`validation.measured_double_supports`,
    force-plate events), per episode: the RMS difference of the trailing foot's measured share of
    the vertical force from the linear rule's 1 - p (Ren et al. 2005), from exp(-(2p)^3) and from
    Ren et al. (2008)'s rule as published applied to the measured totals (trailing force
    Fy(HS) f(p), so its share is Fy(HS) f(p) / Fy(p): :func:`core.inverse_dynamics.sta_component`),
    and the trailing foot's Fx/Fy at the first and last sample where it carries > 50 N."""
    from ...core.inverse_dynamics import sta_component
    from .analysis import measured_double_supports

    out = []
    for t in trials:
        v = np.nan_to_num(t.plates.vertical, nan=0.0)
        for e in measured_double_supports(t.plates):
            sel = (t.plates.t >= e["t_hs"]) & (t.plates.t <= e["t_to"])
            tot = v[sel].sum(axis=1)
            p, sh = e["p"], e["share"]
            with np.errstate(invalid="ignore", divide="ignore"):
                pub = tot[0] * sta_component(p) / tot
            ok = np.isfinite(sh) & np.isfinite(pub)

            def rms(model):
                return float(np.sqrt(np.mean((sh[ok] - model[ok]) ** 2)))
            ratio = e["ratio"][np.isfinite(e["ratio"])]
            out.append({"trial": t.name, "leading": e["leading"], "t_hs": float(e["t_hs"]),
                        "t_ds": float(e["t_to"] - e["t_hs"]), "rms_linear": rms(1.0 - p),
                        "rms_exp": rms(sta_component(p)), "rms_published": rms(pub),
                        "ratio_first": float(ratio[0]) if ratio.size else float("nan"),
                        "ratio_last": float(ratio[-1]) if ratio.size else float("nan")})
    return out


def config_params() -> dict:
    """The committed config/pipeline.yaml's values of the parameters this protocol chooses."""
    from ...core.pipeline import load_config

    cfg = load_config(body_mass=70.0, pack=None)
    return {"cutoff_hz": cfg.cutoff_hz, "transfer": cfg.transfer, "cop_rule": cfg.cop_rule,
            "r_to": cfg.r_to, "hs_offset_s": float(cfg.gait.get("hs_offset_s", 0.0)),
            "to_offset_s": float(cfg.gait.get("to_offset_s", 0.0))}


def rule_label(key: str, sep: str = "/") -> str:
    """``linear/cop`` as ``linear<sep>cop``; the smooth rule without the cop_rule it ignores."""
    tr_, cr = key.split("/")
    return "smooth (2008)" if tr_ == "smooth" else f"{tr_}{sep}{cr}"


def _f(x, fmt="{:.2f}"):
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt.format(x)


def markdown(res: dict) -> str:
    """The tables of docs/validation.md from a :func:`leave_one_out` result."""
    L = ["| held out | chosen on | cut-off Hz | transfer / cop_rule | HS offset ms | "
         "TO offset ms | r_to |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for f in res["folds"]:
        p = f["params"]
        L.append(f"| {f['held_out']} | {', '.join(f['chosen_on'])} | {p['cutoff_hz']:g} | "
                 f"{rule_label(p['transfer'] + '/' + p['cop_rule'], ' / ')} | "
                 f"{1e3 * p['hs_offset_s']:+.1f} | "
                 f"{1e3 * p['to_offset_s']:+.1f} | {p['r_to']:.3f} |")
    L += ["", "| held out, with | score % BW | total vertical r / % BW | total fore-aft | "
              "right vertical | right fore-aft | left vertical | left fore-aft | "
              "CoP r / l mm | frames | partial |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for f in res["folds"]:
        for label, row in (("untuned", f["held_out_defaults"]),
                           ("LOO choice", f["held_out_chosen"])):
            cells = []
            for k in ("total_vertical", "total_ap", "right_vertical", "right_ap",
                      "left_vertical", "left_ap"):
                r, e = row[k]
                cells.append(f"{_f(r, '{:.3f}')} / {_f(e)}")
            L.append(f"| {f['held_out']}, {label} | {row['score']:.2f} | " + " | ".join(cells)
                     + f" | {_f(row['right_cop_mm'], '{:.0f}')} / "
                       f"{_f(row['left_cop_mm'], '{:.0f}')} | {row['frames']} | "
                       f"{row['partial_contacts']} |")
    L += ["", "| trial | Winter cut-off Hz (signals) | score, fixed 6 Hz | score, residual | "
              "total vertical % BW 6 Hz / residual | right vertical | left vertical |",
          "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in res["residual"]:
        a, b = r["fixed_6hz"], r["residual"]
        L.append(f"| {r['trial']} | {r['residual_cutoff_hz']:.2f} ({r['signals']}) | "
                 f"{a['score']:.2f} | {b['score']:.2f} | {_f(a['total_vertical'][1])} / "
                 f"{_f(b['total_vertical'][1])} | {_f(a['right_vertical'][1])} / "
                 f"{_f(b['right_vertical'][1])} | {_f(a['left_vertical'][1])} / "
                 f"{_f(b['left_vertical'][1])} |")
    p = res["pooled"]["params"]
    L += ["", f"Chosen on all trials together (in-sample for each): cut-off {p['cutoff_hz']:g} Hz, "
              f"{p['transfer']} / {p['cop_rule']}, HS offset {1e3 * p['hs_offset_s']:+.1f} ms, "
              f"TO offset {1e3 * p['to_offset_s']:+.1f} ms, r_to {p['r_to']:.3f}; scores "
          + ", ".join(f"{n} {r['score']:.2f}" for n, r in res["pooled"]["rows"].items()),
          ""]
    c = res["config"]["params"]
    L += [f"The committed config/pipeline.yaml: cut-off {c['cutoff_hz']:g} Hz, {c['transfer']} / "
          f"{c['cop_rule']}, HS offset {1e3 * c['hs_offset_s']:+.1f} ms, TO offset "
          f"{1e3 * c['to_offset_s']:+.1f} ms, r_to {c['r_to']:.3f} (in-sample for both trials):",
          "", "| trial, config | score % BW | total vertical r / % BW | total fore-aft | "
              "right vertical | right fore-aft | left vertical | left fore-aft | CoP r / l mm | "
              "frames | partial |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for n, row in res["config"]["rows"].items():
        cells = []
        for k in ("total_vertical", "total_ap", "right_vertical", "right_ap", "left_vertical",
                  "left_ap"):
            r, e = row[k]
            cells.append(f"{_f(r, '{:.3f}')} / {_f(e)}")
        L.append(f"| {n} | {row['score']:.2f} | " + " | ".join(cells)
                 + f" | {_f(row['right_cop_mm'], '{:.0f}')} / {_f(row['left_cop_mm'], '{:.0f}')}"
                   f" | {row['frames']} | {row['partial_contacts']} |")
    L += ["", "Scores of the choices on the training trials:"]
    for f in res["folds"]:
        cs = ", ".join(f"{c:g} Hz {v:.2f}" for c, v in f["log"]["cutoff_scores"].items())
        rs = ", ".join(f"{rule_label(k)} {v:.2f}" for k, v in f["log"]["rule_scores"].items())
        L.append(f"* chosen on {', '.join(f['chosen_on'])}: cut-off {cs}; rules {rs}")
    L += ["", "Double supports measured by the plates alone (trailing foot's share of the vertical "
              "force, RMS difference from each rule; its Fx/Fy where it carries > 50 N):", "",
          "| trial | leading HS s | T_ds s | RMS vs 1 - p (2005) | RMS vs exp(-(2p)^3) | "
          "RMS vs 2008 as published | trailing Fx/Fy first / last |",
          "| --- | --- | --- | --- | --- | --- | --- |"]
    for d in res["double_supports"]:
        L.append(f"| {d['trial']} | {d['leading']} {d['t_hs']:.3f} | {d['t_ds']:.3f} | "
                 f"{d['rms_linear']:.3f} | {d['rms_exp']:.3f} | {d['rms_published']:.3f} | "
                 f"{_f(d['ratio_first'])} / {_f(d['ratio_last'])} |")
    return "\n".join(L) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m loadcarriage_ros.studies.validation.loo",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data"))
    ap.add_argument("--json", help="also write the whole result as JSON here")
    ap.add_argument("--plot-double-supports", metavar="PNG",
                    help="also plot the plates' double supports against both rules "
                         "(validation.plot_double_supports) to this PNG")
    ap.add_argument("--estimator", action="store_true",
                    help="the default streaming estimator by leave-one-trial-out "
                         "(estimator_loo) instead of the tables of docs/validation.md")
    a = ap.parse_args(argv)
    trials = load(Path(a.data))
    if len(trials) < 2:
        raise SystemExit(f"{a.data}: leave-one-trial-out needs at least 2 trials with plates, "
                         f"found {len(trials)}")
    if a.estimator:
        from . import estimator_loo as E
        res = {"folds": [E.estimator_folds(trials),
                         E.estimator_folds(trials, lag_frames=E.DEFAULT_LAG_FRAMES)],
               "robustness": E.robustness(trials)}
        if a.json:
            Path(a.json).write_text(json.dumps(res, indent=1, default=float))
        print(E.markdown(res["folds"], res["robustness"]), end="")
        return 0
    if a.plot_double_supports:
        from .analysis import measured_double_supports
        from .plots import plot_double_supports
        plot_double_supports({t.name: measured_double_supports(t.plates) for t in trials},
                             a.plot_double_supports)
    res = leave_one_out(trials)
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1, default=float))
    print(markdown(res), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
