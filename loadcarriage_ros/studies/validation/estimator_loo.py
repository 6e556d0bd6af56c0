"""The default streaming estimator chosen by leave-one-trial-out (``kinematics.estimator``).

``python -m loadcarriage_ros.studies.validation.loo --estimator [--data ../shared/data]
[--json out.json]`` prints the tables of README "Choosing the lag" / docs/benchmarks.md
("The default estimator, leave one trial out").

The project's rule (docs/validation.md): a default is chosen on the other trials and judged on
the one left out. Here the default is the filter stage of the streaming kinematics
(core/estimators.py: ``butterworth``, ``kalman``, ``predictive``) at the default algorithmic lag,
200 ms (``kinematics.lag_frames: 12`` at 60 Hz; the same 200 ms is 24 frames at 120 Hz and 50 at
250 Hz), and again with the config's 12 frames at every rate (:data:`DEFAULT_LAG_FRAMES`:
100 ms at 120 Hz, 48 ms at 250 Hz). Every shared trial with plates (:func:`loo.load`) is run at 60 and 120 Hz and at its
native rate (gait2354 60 Hz; walking5 250 Hz; other rates resampled by
``io.segments.resample_frames``, as bench/bench_accuracy.py does). Per trial and rate each
candidate gets two errors:

* **against the zero-phase result** (what a streaming estimator is for): the batch pipeline at
  the lag (``run_batch``: the streaming classes frame by frame) against zero-phase (filtfilt)
  kinematics with the *streaming* contact rule and the pack started from rest
  (:func:`zero_phase_reference`), RMS difference in % of each channel's range (ground Fx/Fy of
  both feet, 12 joint moments, pack Fx/Fy on the trunk), the mean per group, on the rows
  0.5 s .. end - 0.3 s (:data:`ROWS_S`), as bench_accuracy's ``real`` part;
* **against the force plates**: ``loo.score`` of the pack-off result (mean RMSE, % body weight,
  of the total's and each compared foot's vertical and fore-aft force; plates low-passed the
  same fixed way, ``loo.PLATE_CUTOFF_HZ``).

A trial's score per criterion is the mean over its rates (zero-phase: and over the three
groups). The fold's choice is the candidate with the lowest score on the training trial(s),
by each criterion; the Kalman's one data-set parameter, ``kalman_noise_m`` (its start prior:
only the ratio q/r, fixed by ``cutoff_hz``, enters the steady gains), is set in each fold from
the *training* trials' marker residual (RMS of the raw endpoints about their 6 Hz zero-phase
result, at the native rate, mean over the training trials), never from the held-out one.
The default is switched only when both criteria choose the same candidate on every fold.

Robustness of each candidate beside the Butterworth (:func:`robustness`, 120 Hz): the start of
a stream (which the table leaves out), and holes punched in the markers (:data:`HOLES`: a foot
and shank unseen for 10 frames, filled by the gap rule, and every segment unseen for 30
frames, longer than ``max_gap``: a new run of the filter), with the counts of the gap report,
which are the same for every estimator (the gaps are handled before the filter stage,
core/kinematics.py).
No MODEL.md equation: this is the validation protocol.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from . import loo

#: candidates (kinematics.estimator) and their config parameters.
CANDIDATES = ("butterworth", "kalman", "predictive")
#: the default algorithmic lag, ms (kinematics.lag_frames 12 at 60 Hz).
DEFAULT_LAG_MS = 200.0
#: the config's lag_frames, also tried as frames at every rate (48 ms at 250 Hz)
DEFAULT_LAG_FRAMES = 12
#: rates each trial is run at besides its native one (Hz).
RATES = (60.0, 120.0)
#: compared rows: from this many s after the start to this many s before the end.
ROWS_S = (0.5, 0.3)
#: holes of the robustness check: (segments, start s, frames at 120 Hz). 10 frames < max_gap
#: (filled); 30 frames > max_gap (a new run of the filter).
HOLES = ((("foot_r", "shank_r"), 0.5, 10), (None, 0.95, 30))
#: judged after each hole (s); the robustness stream's start is judged over this many s
HOLE_WINDOW_S = 0.5
START_S = 0.5
GROUPS = ("ground", "moments", "pack")


def zero_phase_reference(fr, cfg):
    """The offline result a streaming estimator is judged against: zero-phase kinematics with
    the streaming contact rule (double supports predicted from earlier ones) and the pack
    started from rest, so that the difference is the kinematics estimator's alone."""
    from ...core.gait import contact_state
    from ...core.pipeline import finish_batch, prepare_batch
    zcfg = cfg.with_lag(None)
    inp = prepare_batch(fr, zcfg)
    inp = replace(inp, predict=True, contact=contact_state(inp.events, inp.states.t,
                                                           predict=True, **zcfg.contact_params))
    return finish_batch(inp, zcfg, pack_cycle=False)


def signals(res) -> dict:
    """ground (N, 4), moments (N, 12), pack (N, 2) of a result (pack NaN when off)."""
    gf = res.id.ground_force
    pack = (res.pack.wrench.force if res.pack is not None
            else np.full((len(res.id.joint_moment), 2), np.nan))
    return {"ground": np.concatenate([gf[:, 0, :], gf[:, 1, :]], axis=1),
            "moments": res.id.joint_moment, "pack": pack}


def range_errors(ref: dict, got: dict, rows) -> dict:
    """Per group: the mean over channels of the RMS difference in % of the reference's range
    on ``rows`` (NaN for a group with no finite channel)."""
    out = {}
    for g in GROUPS:
        r, s = ref[g][rows], got[g][rows]
        per = []
        for c in range(r.shape[1]):
            m = np.isfinite(r[:, c]) & np.isfinite(s[:, c])
            rng = np.ptp(r[m, c]) if m.any() else 0.0
            if rng > 0:
                per.append(100.0 * math.sqrt(float(np.mean((s[m, c] - r[m, c]) ** 2))) / rng)
        out[g] = float(np.mean(per)) if per else float("nan")
    return out


def marker_residual_m(fr, cfg) -> float:
    """RMS of the raw endpoint coordinates about their zero-phase result (the marker noise
    ``kinematics.kalman_noise_m`` stands for)."""
    from ...core.kinematics import segment_states
    st = segment_states(fr, cfg.body.com_fractions(fr.names), cfg.cutoff_hz, cfg.order,
                        cfg.max_gap, rate_hz=float(fr.rate))
    d = np.concatenate([(fr.proximal - st.proximal).ravel(), (fr.distal - st.distal).ravel()])
    return float(np.sqrt(np.nanmean(d ** 2)))


def with_estimator(cfg, name: str, **params):
    """``cfg`` with the filter stage ``name`` and these parameters over its config ones."""
    from ...core.estimators import check_estimator
    name, p = check_estimator(name, {**cfg.estimator_params, **params})
    return replace(cfg, estimator=name, estimator_params=p)


def rates_of(native: float) -> list[float]:
    out = list(RATES)
    if not any(abs(r - native) < 1e-6 * native for r in out):
        out.append(native)
    return sorted(out)


def at_rate(frames, rate: float):
    from ...io.segments import resample_frames
    return frames if abs(rate - frames.rate) < 1e-6 * rate else resample_frames(frames, rate)


def lag_at(rate: float, lag_ms: float | None, lag_frames: int | None) -> int:
    """The lag in frames at ``rate``: ``lag_frames`` when given (the config's frames at every
    rate), else ``lag_ms``."""
    return int(lag_frames) if lag_frames is not None else int(round(lag_ms * rate / 1000.0))


def evaluate(t: "loo.Loaded", name: str, params: dict, lag_ms: float = DEFAULT_LAG_MS,
             lag_frames: int | None = None) -> dict:
    """One candidate on one trial at every rate: errors against the zero-phase result and the
    plates score, and their means over the rates (the fold's criteria)."""
    from ...core.pipeline import load_config, run_batch
    from .analysis import validate_trial
    base = load_config(body_mass=t.trial.body_mass)
    per_rate = []
    for rate in rates_of(float(t.trial.frames.rate)):
        fr = at_rate(t.trial.frames, rate)
        ref = signals(zero_phase_reference(fr, base))
        tt = fr.t - fr.t[0]
        rows = np.flatnonzero((tt >= ROWS_S[0]) & (tt <= tt[-1] - ROWS_S[1]))
        lag = lag_at(rate, lag_ms, lag_frames)
        cfg = with_estimator(base, name, **params).with_lag(lag)
        zp = range_errors(ref, signals(run_batch(fr, cfg, pack_cycle=False)), rows)
        nopack = run_batch(fr, cfg.with_pack(None), pack_cycle=False)
        s = validate_trial(fr, base, t.plates, result=nopack,
                           grf_cutoff=loo.PLATE_CUTOFF_HZ).summary
        per_rate.append({"rate_hz": rate, "lag_frames": lag, "vs_zero_phase": zp,
                         "plates_score": loo.score(s),
                         "total_vertical_bw_pct": s["total"]["vertical"]["rmse_bw_pct"]})
    return {"rates": per_rate,
            "zero_phase_score": float(np.mean([np.mean([r["vs_zero_phase"][g] for g in GROUPS])
                                               for r in per_rate])),
            "plates_score": float(np.mean([r["plates_score"] for r in per_rate]))}


def candidate_params(name: str, train: list) -> dict:
    """The candidate's data-set parameters chosen on ``train`` (the Kalman's noise prior)."""
    if name != "kalman":
        return {}
    from ...core.pipeline import load_config
    return {"kalman_noise_m": float(np.mean([
        marker_residual_m(t.trial.frames, load_config(body_mass=t.trial.body_mass, pack=None))
        for t in train]))}


def estimator_folds(trials: list, lag_ms: float = DEFAULT_LAG_MS,
                    lag_frames: int | None = None) -> dict:
    """Every fold: the candidates' scores on the training trials, the choice by each criterion,
    and the held-out trial's numbers with the choice and with the Butterworth; plus the
    decision (switch only if both criteria choose one candidate on every fold)."""
    cache: dict = {}

    def ev(t, name, params):
        key = (t.name, name, tuple(sorted(params.items())))
        if key not in cache:
            cache[key] = evaluate(t, name, params, lag_ms, lag_frames)
        return cache[key]

    folds = []
    for k, held in enumerate(trials):
        train = [t for j, t in enumerate(trials) if j != k]
        params = {c: candidate_params(c, train) for c in CANDIDATES}
        scores = {c: {"zero_phase": float(np.mean([ev(t, c, params[c])["zero_phase_score"]
                                                   for t in train])),
                      "plates": float(np.mean([ev(t, c, params[c])["plates_score"]
                                               for t in train]))} for c in CANDIDATES}
        choice = {crit: min(CANDIDATES, key=lambda c: scores[c][crit])
                  for crit in ("zero_phase", "plates")}
        held_rows = {c: ev(held, c, params[c]) for c in set(choice.values()) | {"butterworth"}}
        folds.append({"held_out": held.name, "chosen_on": [t.name for t in train],
                      "params": params, "train_scores": scores, "choice": choice,
                      "held_out_rows": held_rows})
    chosen = {f["choice"]["zero_phase"] for f in folds} | {f["choice"]["plates"] for f in folds}
    decision = chosen.pop() if len(chosen) == 1 else "butterworth"
    return {"lag_ms": None if lag_frames is not None else lag_ms, "lag_frames": lag_frames,
            "candidates": list(CANDIDATES), "folds": folds,
            "decision": decision, "unanimous": not chosen}


def punch_holes(fr, holes=HOLES):
    """A copy of ``fr`` with the :data:`HOLES` made unseen (NaN), and the rows of each hole."""
    prox, dist = fr.proximal.copy(), fr.distal.copy()
    spans = []
    for segs, t0, n in holes:
        i0 = int(np.searchsorted(fr.t - fr.t[0], t0))
        cols = list(range(len(fr.names))) if segs is None else [fr.names.index(s) for s in segs]
        prox[i0:i0 + n, cols] = np.nan
        dist[i0:i0 + n, cols] = np.nan
        spans.append((i0, i0 + n))
    return replace(fr, proximal=prox, distal=dist), spans


def com_acc_error(ref, got, rows) -> float:
    """RMS error of the segment COM accelerations (the inverse dynamics' input) on ``rows``, %
    of each coordinate's range in ``ref`` over the whole trial, mean over segments and axes."""
    r, g = ref.com_acc, got.com_acc
    rng = np.ptp(r, axis=0)
    d = g[rows] - r[rows]
    ok = np.isfinite(d)
    with np.errstate(invalid="ignore"):
        rms = np.sqrt(np.where(ok, d, 0.0).__pow__(2).sum(axis=0) / ok.sum(axis=0))
    return float(np.nanmean(100.0 * rms / rng))


def robustness(trials: list, lag_ms: float = DEFAULT_LAG_MS, rate: float = 120.0) -> list:
    """Per trial and candidate at ``rate``: the error of the streaming segment kinematics (COM
    accelerations, :func:`com_acc_error`) against the zero-phase kinematics of the whole, intact
    trial (where every judged frame is interior: the truth as well as the markers tell it) in

    * ``start``: the first :data:`START_S` of a stream started ``START_S`` into the trial (the
      zero-phase result of the stream itself would begin with the Butterworth's own odd-reflection
      start, which the streaming Butterworth reproduces exactly: no judge of a start);
    * ``after_holes``: the ``HOLE_WINDOW_S`` after each of the :data:`HOLES` punched into the
      trial (up to ``ROWS_S[1]`` before its end);

    and ``intact``: the same windows of the intact stream (the estimator's error there without
    the start or the hole). With the gap report's counts (the same for every estimator) and
    the frames each emits as valid. Kinematics, not loads: the contact state of a stream that
    starts mid-stride, or after a long hole, waits for the next gait events alike for every
    estimator, and would swamp the comparison."""
    from ...core.kinematics import segment_states
    from ...core.pipeline import load_config
    out = []
    for t in trials:
        base = load_config(body_mass=t.trial.body_mass, pack=None)
        fr = at_rate(t.trial.frames, rate)
        f = base.body.com_fractions(fr.names)
        lag = int(round(lag_ms * rate / 1000.0))

        def states(x, c=None):
            if c is None:
                return segment_states(x, f, base.cutoff_hz, base.order, base.max_gap,
                                      rate_hz=rate, return_report=True)
            cfg = with_estimator(base, c)
            return segment_states(x, f, base.cutoff_hz, base.order, base.max_gap, lag=lag,
                                  rate_hz=rate, estimator=cfg.estimator,
                                  estimator_params=cfg.estimator_params, return_report=True)
        ref, _ = states(fr)
        tt = fr.t - fr.t[0]
        i_cut = int(np.searchsorted(tt, START_S))
        cut = replace(fr, t=fr.t[i_cut:], proximal=fr.proximal[i_cut:],
                      distal=fr.distal[i_cut:])
        ref_cut = ref.take(np.arange(i_cut, len(fr)))
        first = np.flatnonzero(cut.t - cut.t[0] < START_S)
        holed, spans = punch_holes(fr)
        end = int(np.searchsorted(tt, tt[-1] - ROWS_S[1]))
        after = [np.arange(b, min(b + int(HOLE_WINDOW_S * rate), end)) for _a, b in spans]
        for c in CANDIDATES:
            whole, _ = states(fr, c)
            st_cut, _ = states(cut, c)
            st_h, rep = states(holed, c)
            out.append({"trial": t.name, "rate_hz": rate, "lag_frames": lag, "estimator": c,
                        "start": com_acc_error(ref_cut, st_cut, first),
                        "start_intact": com_acc_error(ref, whole, first + i_cut),
                        "after_holes": [com_acc_error(ref, st_h, r) for r in after],
                        "after_holes_intact": [com_acc_error(ref, whole, r) for r in after],
                        "gaps": {"filled": int(rep.n_filled_coords),
                                 "invalid": int(rep.n_invalid),
                                 "valid_emitted": int(np.sum(np.asarray(st_h.valid, bool)))}})
    return out


def _g(e: dict) -> str:
    return " / ".join(f"{e[g]:.2f}" for g in GROUPS if math.isfinite(e[g]))


def markdown(res, rob: list | None = None) -> str:
    """The tables of the module docstring from :func:`estimator_folds` (one result or a list)
    and :func:`robustness`."""
    if isinstance(res, list):
        return "\n".join(markdown(r) for r in res) + (markdown_robustness(rob) if rob else "")
    return _folds_markdown(res) + (markdown_robustness(rob) if rob else "")


def _folds_markdown(res: dict) -> str:
    at = (f"{res['lag_frames']} frames at every rate" if res.get("lag_frames") is not None
          else f"{res['lag_ms']:.0f} ms")
    L = [f"Default estimator by leave-one-trial-out at {at} "
         f"(candidates {', '.join(res['candidates'])}):", "",
         "| held out | chosen on | Kalman noise prior (mm) | training scores: zero-phase % / "
         "plates % BW | choice by zero-phase / by plates |", "| --- | --- | --- | --- | --- |"]
    for f in res["folds"]:
        sc = "; ".join(f"{c} {s['zero_phase']:.2f} / {s['plates']:.2f}"
                       for c, s in f["train_scores"].items())
        L.append(f"| {f['held_out']} | {', '.join(f['chosen_on'])} | "
                 f"{1e3 * f['params']['kalman']['kalman_noise_m']:.2f} | {sc} | "
                 f"{f['choice']['zero_phase']} / {f['choice']['plates']} |")
    L += ["", "| held out, estimator | rate Hz (lag frames) | vs zero-phase: ground / moments / "
              "pack % of range | vs plates: score / total vertical % BW |",
          "| --- | --- | --- | --- |"]
    for f in res["folds"]:
        chosen = list(dict.fromkeys(f["choice"].values()))
        for c in dict.fromkeys(chosen + ["butterworth"]):
            tag = "LOO choice" if c in chosen else "the Butterworth"
            if c in chosen and c == "butterworth":
                tag = "LOO choice = the Butterworth"
            for r in f["held_out_rows"][c]["rates"]:
                L.append(f"| {f['held_out']}, {c} ({tag}) | {r['rate_hz']:g} ({r['lag_frames']})"
                         f" | {_g(r['vs_zero_phase'])} | {r['plates_score']:.2f} / "
                         f"{r['total_vertical_bw_pct']:.2f} |")
            h = f["held_out_rows"][c]
            L.append(f"| {f['held_out']}, {c}: mean over rates | | "
                     f"{h['zero_phase_score']:.2f} (all groups) | {h['plates_score']:.2f} |")
    L += ["", f"Decision: {res['decision']} "
              f"({'the same choice on every fold by both criteria' if res['unanimous'] else 'the folds or criteria disagree: the Butterworth stays'})."]
    return "\n".join(L) + "\n"


def markdown_robustness(rob: list) -> str:
    L = []
    if rob:
        L += ["", "Robustness (120 Hz, same lag): RMS error of the segment COM accelerations "
                  "against the intact trial's zero-phase kinematics, % of range "
                  "(estimator_loo.robustness); in brackets the same frames of the intact "
                  "stream", "",
              "| trial | estimator | first 0.5 s of a stream started 0.5 s in | 0.5 s after a "
              "10-frame foot/shank hole (filled) | 0.5 s after a 30-frame hole of every "
              "segment (new run) | gap report: filled coordinates / invalid frames / valid "
              "frames emitted |", "| --- | --- | --- | --- | --- | --- |"]
        for r in rob:
            g = r["gaps"]
            h, hi = r["after_holes"], r["after_holes_intact"]
            L.append(f"| {r['trial']} | {r['estimator']} | {r['start']:.2f} "
                     f"({r['start_intact']:.2f}) | {h[0]:.2f} ({hi[0]:.2f}) | "
                     f"{h[1]:.2f} ({hi[1]:.2f}) | {g['filled']} / {g['invalid']} / "
                     f"{g['valid_emitted']} |")
    return "\n".join(L) + "\n"
