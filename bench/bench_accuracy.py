#!/usr/bin/env python3
"""Accuracy against lag: the streaming pipeline at fixed lags 0-300 ms against the offline
zero-phase result on the same frames, for every streaming estimator (kinematics.estimator), on
the looped cycle and on every shared recorded trial with force plates.

    .venv/bin/python bench/bench_accuracy.py [--out bench/_parts/accuracy.json] [--loop 10]
        [--estimators butterworth,butterworth:end_pad_factor=2,kalman,predictive] [--rates 60,120]
        [--no-real] [--no-curves]
        [--no-cost] [--no-limits] [--no-spliced] [--set SECTION.KEY=VALUE ...]

Reference (``zero_phase_reference``): the zero-phase (filtfilt) pipeline with the streaming
contact rule (double supports predicted from earlier ones) and the pack started from rest, so
that the difference is the kinematics estimator's alone. Errors: RMS of the difference as % of
the reference signal's range (max - min), per channel (ground Fx, Fy of each foot; 12 joint
moments; pack Fx, Fy on the trunk); a group's figure is the mean over its channels (the worst
channel is kept too).

``curves``: for each estimator, rate (the bag's 60 Hz and resampled to 120 Hz) and lag (0 to
250 ms, plus 300 ms), ``StreamingPipeline`` over the bag's first gait cycle looped ``--loop``
times, made seamless (``seamless_cycle``: the splice's join steps removed); the first
``--skip-cycles`` cycles and the last are not compared. The loop is exactly periodic, which makes
the ``predictive`` estimator's extension the true future (error ~0: meaningless there).
``curves_spliced``: the same at 120 Hz on the loop as ``loop_frames`` splices it, for comparison.
Recommended lag per curve: the smallest lag whose error in every group is within 1 percentage
point of that group's error at 300 ms.

``real``: every shared recorded trial with plates (``shared_trials``: gait2354, treadmill,
60 Hz; walking5.c3d, overground, 250 Hz), not looped, at each of ``--rates`` (resampled by
_util.resample) and its native rate, each estimator at 50, 100 and 200 ms (``run_batch`` with
the lag = the streaming classes fed frame by frame): against the zero-phase reference (rows
0.5 s .. end - 0.3 s, and the rows after ``predict_max_stride_s + predict_match_s``, where the
predictive estimator has a whole stride of history, when the trial is that long) and against
the force plates (vertical and fore-aft ground force, RMSE in % body weight, pack off,
studies.validation.validate_trial masks). ``biofeedback`` entries repeat 50 ms with predicted gait
events (``gait.predict_frames: 1``: no confirmation delay). Each trial's RMS residual of the raw
endpoints about their zero-phase result is the marker noise ``kinematics.kalman_noise_m`` is set
from.

``limits`` (``lag_limits``): why a short lag costs what it costs (kernel beyond the lag,
acceleration change over the lag, each estimator's error split into a smooth-motion and a
residual part, the best in-sample linear filter). ``cost``: the kinematics stage per frame of
each estimator side by side (ratios to the Butterworth; absolute times move with the load).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import _util as U
from loadcarriage_ros.commands.run import section_key_value, set_overrides

#: 0-150 ms in steps of one 60 Hz frame (the issue's range), then beyond it up to the current
#: default at 60 Hz (12 frames = 200 ms) and 250 ms
LAGS_MS = [1000 / 60 * k for k in range(10)] + [1000 / 60 * k for k in (10, 11, 12, 15)]
REF_MS = 300.0
TOL_PP = 1.0


def zero_phase_reference(fr, cfg):
    """The offline result every estimator is judged against (the project's one definition:
    ``studies.validation.estimator_loo.zero_phase_reference``: zero-phase kinematics with the
    *streaming* contact rule and the pack started from rest, so that the difference is the
    kinematics estimator's alone; with hindsight double supports the difference at a long lag
    would be the first-steps / double-support prediction, the same for every estimator: on the
    looped cycle at 120 Hz 1.1 % of the ground reactions' range at 300 ms). Returns
    (batch result, signals)."""
    from loadcarriage_ros.studies.validation.estimator_loo import zero_phase_reference as ref
    zp = ref(fr, cfg)
    return zp, signals_of(zp)


def estimator_spec(spec: str):
    """(name, params) of an estimator spec: a name (core/estimators.py) or a variant
    ``name:key=value[:key=value]`` (e.g. ``butterworth:end_pad_factor=2``)."""
    name, *items = spec.split(":")
    params = {}
    for item in items:
        key, _, value = item.partition("=")
        params[key.strip()] = float(value) if "." in value else int(value)
    return name, params


def with_estimator(cfg, estimator):
    """``cfg`` with the estimator ``estimator`` (a spec: :func:`estimator_spec`), which labels it
    in the output."""
    from dataclasses import replace
    from loadcarriage_ros.core.estimators import check_estimator
    name, extra = estimator_spec(estimator)
    name, params = check_estimator(name, {**cfg.estimator_params, **extra})
    return replace(cfg, estimator=name, estimator_params=params)


def stream_signals(lf, cfg, lag, rate):
    from loadcarriage_ros.core.pipeline import StreamingPipeline
    sp = StreamingPipeline(cfg.with_lag(lag), lf.names, rate, lf.floor_y)
    out = []
    for k in range(len(lf)):
        out.extend(sp.step(lf.t[k], lf.proximal[k], lf.distal[k]))
    out.extend(sp.flush())
    t = np.array([r.t for r in out])
    gf = np.stack([r.id.ground_force[0] for r in out])
    gm = np.stack([r.id.joint_moment[0] for r in out])
    pf = np.stack([r.pack.wrench.force[0] if r.pack is not None else np.full(2, np.nan)
                   for r in out])
    return t, {"ground": np.concatenate([gf[:, 0, :], gf[:, 1, :]], axis=1), "moments": gm,
               "pack": pf}


def errors(ref: dict, got: dict, rows) -> dict:
    out = {}
    for g in ref:
        r, s = ref[g][rows], got[g][rows]
        ok = np.isfinite(r) & np.isfinite(s)
        per = []
        for c in range(r.shape[1]):
            m = ok[:, c]
            rng = np.ptp(r[m, c]) if m.any() else np.nan
            rms = np.sqrt(np.mean((s[m, c] - r[m, c]) ** 2)) if m.any() else np.nan
            per.append(100.0 * rms / rng if rng > 0 else np.nan)
        per = np.array(per)
        out[g] = {"mean_pct": float(np.nanmean(per)), "max_pct": float(np.nanmax(per)),
                  "per_channel_pct": per.tolist(),
                  "compared_frames": int(ok.all(axis=1).sum())}
    return out


def seamless_cycle(src, i0: int, i1: int):
    """``src`` with its cycle i0..i1 made to close on itself, and the join mismatch it had.

    ``loop_frames`` repeats frames i0..i1-1 shifted by the mean forward progression, so every
    endpoint coordinate jumps at each join by its own stride-to-stride mismatch
    ``x[i1] - x[i0] - dx`` (gait2354 at 120 Hz: 13.6 mm RMS, 66 mm at worst, against a typical
    frame-to-frame step of 4.6 mm). Such a step every 1.1 s is not walking: its high-frequency
    content favours whichever estimator rings least after a step, not the one that follows gait.
    The mismatch is removed by a linear ramp over the cycle (frame i0 + m gets ``-m/N`` of it),
    so the loop is continuous in position (its velocity still changes at the join by the ramp's
    slope, mismatch / period, ~1 cm/s)."""
    from loadcarriage_ros.core.types import SegmentFrames
    s = src.proximal.shape[1]
    both = np.concatenate([src.proximal, src.distal], axis=1)
    jump = both[i1] - both[i0]
    jump[:, 0] -= np.nanmean(jump[:, 0])
    ramp = (np.arange(i1 - i0 + 1) / (i1 - i0))[:, None, None] * jump[None]
    prox, dist = src.proximal.copy(), src.distal.copy()
    prox[i0:i1 + 1] -= ramp[:, :s]
    dist[i0:i1 + 1] -= ramp[:, s:]
    steps = np.diff(both[i0:i1], axis=0)
    info = {"join_mismatch_rms_m": float(np.sqrt(np.nanmean(jump ** 2))),
            "join_mismatch_max_m": float(np.nanmax(np.abs(jump))),
            "frame_step_rms_m": float(np.sqrt(np.nanmean(steps ** 2)))}
    return SegmentFrames(t=src.t, names=src.names, proximal=prox, distal=dist,
                         floor_y=src.floor_y), info


def looped_cycle(frames, cfg, rate: float, loop: int, seamless: bool = True):
    """The bag's first gait cycle at ``rate``, looped (seamless unless told otherwise)."""
    from loadcarriage_ros.core.pipeline import loop_frames
    src = frames if abs(frames.rate - rate) < 1e-6 * rate else U.resample(frames, rate)
    i0, i1 = U.cycle_rows(src, cfg)
    info = None
    if seamless:
        src, info = seamless_cycle(src, i0, i1)
    return loop_frames(src, i0, i1, loop), i0, i1, info


def curve(frames, cfg, rate: float, loop: int, skip_cycles: int, estimator: str,
          seamless: bool = True) -> dict:
    lf, i0, i1, info = looped_cycle(frames, cfg, rate, loop, seamless)
    b, ref = zero_phase_reference(lf, cfg)
    cfg = with_estimator(cfg, estimator)
    period = i1 - i0
    a, z = skip_cycles * period, len(lf) - period
    rows = np.arange(a, z)
    lags_ms = LAGS_MS + [REF_MS]
    points = []
    for ms in lags_ms:
        lag = int(round(ms * rate / 1000.0))
        t, got = stream_signals(lf, cfg, lag, rate)
        if len(t) != len(lf) or np.max(np.abs(t - b.t)) > 1e-9:
            raise RuntimeError(f"streaming at lag {lag} returned frames that do not line up")
        points.append({"lag_frames": lag, "lag_ms": lag * 1000.0 / rate,
                       "errors": errors(ref, got, rows)})
    refp = points[-1]
    rec = None
    for p in points[:-1]:
        if all(p["errors"][g]["mean_pct"] <= refp["errors"][g]["mean_pct"] + TOL_PP
               for g in ref):
            rec = p
            break
    return {"estimator": estimator, "rate_hz": rate, "frames": len(lf), "seamless": seamless,
            "join": info, "compared_rows": [int(a), int(z)],
            "points": points, "reference_lag_ms": refp["lag_ms"],
            "recommended": None if rec is None else
            {"lag_frames": rec["lag_frames"], "lag_ms": rec["lag_ms"]},
            "rule": f"smallest lag <= 250 ms with every group's mean error within {TOL_PP} "
                    f"percentage point of its error at {REF_MS:.0f} ms"}


REAL_LAGS_MS = (50.0, 100.0, 200.0)
BIOFEEDBACK_MS = 50.0


def with_gait(cfg, **gait):
    from dataclasses import replace
    return replace(cfg, gait=dict(cfg.gait, **gait))


def biofeedback_looped(frames, cfg, rate: float, loop: int, skip_cycles: int, estimators):
    """Each estimator at 50 ms with predicted gait events (gait.predict_frames = 1: no
    confirmation delay, so 50 ms is the whole algorithmic lag of the joint loads), looped cycle."""
    lf, i0, i1, _ = looped_cycle(frames, cfg, rate, loop)
    b, ref = zero_phase_reference(lf, cfg)
    period = i1 - i0
    rows = np.arange(skip_cycles * period, len(lf) - period)
    lag = int(round(BIOFEEDBACK_MS * rate / 1000.0))
    out = []
    for est in estimators:
        c = with_gait(with_estimator(cfg, est), predict_frames=1)
        t, got = stream_signals(lf, c, lag, rate)
        out.append({"estimator": est, "rate_hz": rate, "lag_frames": lag,
                    "lag_ms": lag * 1000.0 / rate, "predict_frames": 1,
                    "errors": errors(ref, got, rows)})
    return out


def shared_trials():
    """The shared recorded trials with force plates (/work/shared/data README): name -> (trial,
    plates, native rate); a trial whose files are absent is left out."""
    from loadcarriage_ros.io.plates import measured_plates
    from loadcarriage_ros.io.trial import load_trial
    data = U.REPO.parent / "shared" / "data"
    out = {}
    g = data / "gait2354"
    if (g / "subject01_walk1.trc").is_file():
        tr = load_trial(g / "subject01_walk1.trc", U.REPO / "config" / "markers_gait2354.yaml",
                        static=g / "subject01_static.trc")
        out["gait2354"] = (tr, measured_plates(tr, g / "subject01_walk1_grf.mot"))
    w = data / "c3d" / "walking5.c3d"
    if w.is_file():
        tr = load_trial(w, U.REPO / "config" / "markers_walking5.yaml")
        out["walking5"] = (tr, measured_plates(tr))     # the C3D's own plates
    return out


def trial_rates(native: float, rates) -> list:
    """The rates a recorded trial is run at: each of ``rates`` (the trial resampled by
    bench/_util.resample, up or down) and its native rate."""
    out = list(rates)
    if not any(abs(r - native) < 1e-6 * native for r in out):
        out.append(native)
    return sorted(out)


def real_trial(estimators, rates) -> dict:
    """Every shared recorded trial with plates (not looped; gait2354 treadmill at 60 Hz and
    resampled to 120 Hz, walking5 overground at 250 Hz and resampled to 120 and 60 Hz): each
    estimator at 50/100/200 ms against the zero-phase result and against the force plates."""
    from loadcarriage_ros.core.pipeline import load_config
    trials = shared_trials()
    if not trials:
        return {"skipped": "no shared trial found under ../shared/data"}
    out = {"trials": {}}
    for name, (trial, plates) in trials.items():
        base = load_config(body_mass=trial.body_mass)
        entries = []
        for rate in trial_rates(float(trial.frames.rate), rates):
            fr = (trial.frames if abs(rate - trial.frames.rate) < 1e-6 * rate
                  else U.resample(trial.frames, rate))
            entries.append(real_entry(fr, rate, base, plates, estimators))
        out["trials"][name] = {"native_rate_hz": float(trial.frames.rate),
                               "duration_s": float(trial.frames.t[-1] - trial.frames.t[0]),
                               "rates": entries}
    # the pre-issue-18 key (gait2354 only), kept for readers of older results
    if "gait2354" in out["trials"]:
        out["rates"] = out["trials"]["gait2354"]["rates"]
    return out


def real_entry(fr, rate, base, plates, estimators) -> dict:
    """One recorded trial at one rate: every estimator at REAL_LAGS_MS and the biofeedback
    configuration, against the zero-phase result (same streaming contact rule) and the plates."""
    from loadcarriage_ros.core.kinematics import segment_states
    from loadcarriage_ros.core.pipeline import run_batch
    from loadcarriage_ros.studies.validation import validate_trial
    zp, ref = zero_phase_reference(fr, base)
    t = zp.t - zp.t[0]
    rows = np.flatnonzero((t >= 0.5) & (t <= t[-1] - 0.3))
    # rows where the predictive estimator has its whole stride range of history (none in a
    # trial shorter than that range plus 0.3 s)
    pp = with_estimator(base, "predictive").estimator_params
    hist = pp["predict_max_stride_s"] + pp["predict_match_s"]
    rows2 = np.flatnonzero((t >= hist) & (t <= t[-1] - 0.3))
    # marker noise: raw endpoints about their zero-phase result
    raw = np.concatenate([fr.proximal.reshape(len(fr), -1), fr.distal.reshape(len(fr), -1)],
                         axis=1)
    st = segment_states(fr, base.body.com_fractions(fr.names), rate_hz=rate)
    filt = np.concatenate([st.proximal.reshape(len(fr), -1),
                           st.distal.reshape(len(fr), -1)], axis=1)
    noise = float(np.sqrt(np.nanmean((raw - filt) ** 2)))
    val0 = validate_trial(fr, base, plates).summary

    def both(res):
        sig = signals_of(res)
        return errors(ref, sig, rows), (errors(ref, sig, rows2) if rows2.size else None)

    entry = {"rate_hz": rate, "frames": len(fr), "compared_rows": [int(rows[0]), int(rows[-1])],
             "second_stride_rows": [int(rows2[0]), int(rows2[-1])] if rows2.size else None,
             "marker_residual_rms_m": noise, "zero_phase_vs_plates": plates_summary(val0),
             "points": [], "biofeedback": []}
    for est in estimators:
        cfg = with_estimator(base, est)
        for ms in REAL_LAGS_MS:
            lag = int(round(ms * rate / 1000.0))
            e, e2 = both(run_batch(fr, cfg.with_lag(lag), pack_cycle=False))
            nopack = run_batch(fr, cfg.with_lag(lag).with_pack(None), pack_cycle=False)
            val = validate_trial(fr, base, plates, result=nopack).summary
            entry["points"].append({"estimator": est, "lag_frames": lag,
                                    "lag_ms": lag * 1000.0 / rate, "errors": e,
                                    "errors_second_stride": e2,
                                    "vs_plates": plates_summary(val)})
        # the biofeedback configuration: 50 ms with predicted gait events
        lag = int(round(BIOFEEDBACK_MS * rate / 1000.0))
        pc = with_gait(cfg, predict_frames=1).with_lag(lag)
        res = run_batch(fr, pc, pack_cycle=False)
        e, e2 = both(res)
        nopack = run_batch(fr, pc.with_pack(None), pack_cycle=False)
        val = validate_trial(fr, base, plates, result=nopack).summary
        entry["biofeedback"].append({
            "estimator": est, "lag_frames": lag, "lag_ms": lag * 1000.0 / rate,
            "predict_frames": 1, "errors": e, "errors_second_stride": e2,
            "vs_plates": plates_summary(val), "gait_stats": res.report.stats.get("gait")})
    return entry


LIMIT_LAGS_MS = (50.0, 100.0, 200.0)
FIR_TAPS = 48


def _pct(est, ref) -> float:
    """RMS error as % of the reference's range, mean over columns (2-D arrays)."""
    return float(np.mean(100.0 * np.sqrt(np.mean((est - ref) ** 2, axis=0)) / np.ptp(ref, axis=0)))


def kernel_tails(rate: float, cutoff_hz: float = 6.0, order: int = 4) -> dict:
    """How far the zero-phase filter reaches into the future: the impulse response h of the
    4th-order Butterworth run forward and backward (|H|^2, 8th-power), and its acceleration
    kernel (h through the 5-point second-difference stencil of kinematics._derive); for each lag
    the fraction of sum |h| lying beyond +lag (the samples a causal estimator at that lag has not
    seen and must predict), and the same for the acceleration kernel."""
    from loadcarriage_ros.core import kinematics as K
    b, a = K.butter_coefficients(rate, cutoff_hz, order)
    n = int(4 * rate) | 1
    imp = np.zeros((n, 1))
    imp[n // 2] = 1.0
    h = K.zero_phase_filter(imp, b, a, K.edge_frames(rate, cutoff_hz, order))[:, 0]
    acc = np.zeros_like(h)
    acc[2:-2] = sum(c * h[k:n - 4 + k] for k, c in enumerate(K._D2))
    m = np.arange(n) - n // 2
    out = {"rate_hz": rate, "edge_frames": K.edge_frames(rate, cutoff_hz, order), "lags": []}
    for ms in LIMIT_LAGS_MS:
        L = int(round(ms * rate / 1000.0))
        out["lags"].append({"lag_ms": ms, "lag_frames": L,
                            "position_beyond_pct": float(100 * np.abs(h[m > L]).sum()
                                                         / np.abs(h).sum()),
                            "acceleration_beyond_pct": float(100 * np.abs(acc[m > L]).sum()
                                                             / np.abs(acc).sum())})
    return out


def lag_limits(estimators, rate: float = 120.0) -> dict:
    """Why a short lag costs what it costs (docs/benchmarks.md), on every shared recorded trial
    at ``rate`` (segment kinematics, the input of the inverse dynamics; rows 0.5 s .. end - 0.3 s):

    * ``acc_change_pct``: RMS of a(t + lag) - a(t) - lag * a'(t) of the zero-phase segment COM
      accelerations (% of range): how much gait's accelerations change over the horizon beyond
      a linear extrapolation of their exact current value and slope.
    * ``estimators``: each estimator's COM-acceleration and whole-body COM-acceleration error
      (mass-weighted over the tracked segments: what the ground reactions see) vs zero-phase,
      and its two parts: the estimator run on the zero-phase result itself (``smooth``: the
      lag's share, the smooth walking it cannot yet see) and on the residual the zero-phase
      filter removes (``residual``: marker noise and motion above the cut-off). For a linear
      estimator (all but ``predictive``) the error is exactly the sum of the two.
    * ``best_fir``: the best linear fixed-lag filter of that lag, FIR_TAPS taps shared by all
      coordinates, fit by least squares to this very trial's zero-phase result (in-sample: an
      optimistic floor for any linear estimator), and the same filter fit to the *other* trial
      (out-of-sample: what such a fit is worth on new walking).
    """
    from loadcarriage_ros.core.kinematics import segment_states
    from loadcarriage_ros.core.pipeline import load_config
    from loadcarriage_ros.core.types import SegmentFrames
    trials = shared_trials()
    prep = {}
    for name, (tr, _) in trials.items():
        fr = U.resample(tr.frames, rate)
        cfg = load_config(body_mass=tr.body_mass)
        cf = cfg.body.com_fractions(fr.names)
        mass = np.array([cfg.body.mass(s) for s in fr.names])
        t = fr.t - fr.t[0]
        rows = np.flatnonzero((t >= 0.5) & (t <= t[-1] - 0.3))
        ref = segment_states(fr, cf, rate_hz=rate)
        raw = np.concatenate([fr.proximal.reshape(len(fr), -1), fr.distal.reshape(len(fr), -1)],
                             axis=1)
        fil = np.concatenate([ref.proximal.reshape(len(fr), -1),
                              ref.distal.reshape(len(fr), -1)], axis=1)
        noise = float(np.sqrt(np.mean((raw - fil) ** 2)))
        prep[name] = (fr, cf, mass, rows, ref, noise)
    wb = lambda acc, mass: np.einsum("nsk,s->nk", acc, mass) / mass.sum()  # noqa: E731
    out = {"rate_hz": rate, "fir_taps": FIR_TAPS, "kernel": kernel_tails(rate), "trials": {}}
    fits = {}
    for name, (fr, cf, mass, rows, ref, noise) in prep.items():
        n = len(fr)
        a_ref = ref.com_acc.reshape(n, -1)
        jerk = np.gradient(a_ref, 1.0 / rate, axis=0)
        entry = {"marker_residual_rms_m": noise, "lags": []}
        # the two inputs the error splits into (exactly, for a linear estimator): the smooth part
        # (the zero-phase result itself) and the residual the zero-phase filter removes (marker
        # noise and motion above the cut-off), each run through the estimator
        parts = {}
        for part, (pp, dd) in {"smooth": (ref.proximal, ref.distal),
                               "residual": (fr.proximal - ref.proximal + fr.proximal[:1],
                                            fr.distal - ref.distal + fr.distal[:1])}.items():
            f = SegmentFrames(t=fr.t, names=fr.names, proximal=pp, distal=dd, floor_y=fr.floor_y)
            parts[part] = (f, segment_states(f, cf, rate_hz=rate))
        for ms in LIMIT_LAGS_MS:
            L = int(round(ms * rate / 1000.0))
            r = rows[rows + L < n]
            change = a_ref[r + L] - a_ref[r] - (L / rate) * jerk[r]
            row = {"lag_ms": ms, "lag_frames": L,
                   "acc_change_pct": float(np.mean(100 * np.sqrt(np.mean(change ** 2, axis=0))
                                                   / np.ptp(a_ref[rows], axis=0))),
                   "estimators": {}}
            for est in estimators:
                est_name, extra = estimator_spec(est)
                st = segment_states(fr, cf, rate_hz=rate, lag=L, estimator=est_name,
                                    estimator_params=extra)
                body_ref = wb(ref.com_acc, mass)[rows]
                e = {"com_acc_pct": _pct(st.com_acc.reshape(n, -1)[rows], a_ref[rows]),
                     "body_acc_pct": _pct(wb(st.com_acc, mass)[rows], body_ref)}
                for part, (f, zp) in parts.items():
                    sp = segment_states(f, cf, rate_hz=rate, lag=L, estimator=est_name,
                                        estimator_params=extra)
                    d = sp.com_acc - zp.com_acc
                    e[f"com_acc_{part}_pct"] = _pct(d.reshape(n, -1)[rows] + a_ref[rows],
                                                    a_ref[rows])
                    e[f"body_acc_{part}_pct"] = _pct(wb(d, mass)[rows] + body_ref, body_ref)
                row["estimators"][est] = e
            # best FIR: COM coordinates from their last FIR_TAPS raw samples
            x = (fr.proximal + cf[None, :, None] * (fr.distal - fr.proximal)).reshape(n, -1)
            r = rows[(rows - FIR_TAPS + 1 + L >= 0) & (rows + L < n)]
            X = np.stack([x[r + L - i] for i in range(FIR_TAPS)], axis=-1)     # (R, C, taps)
            fits[(name, L)] = (X, a_ref[r])
            w, *_ = np.linalg.lstsq(X.reshape(-1, FIR_TAPS), a_ref[r].reshape(-1), rcond=None)
            row["best_fir_in_sample_com_acc_pct"] = _pct((X.reshape(-1, FIR_TAPS) @ w).reshape(
                a_ref[r].shape), a_ref[r])
            row["_w"] = w
            entry["lags"].append(row)
        out["trials"][name] = entry
    # out-of-sample: each trial's filter applied to the other trial
    names = list(out["trials"])
    for name in names:
        for row in out["trials"][name]["lags"]:
            others = [o for o in names if o != name]
            if others:
                w = next(q["_w"] for q in out["trials"][others[0]]["lags"]
                         if q["lag_frames"] == row["lag_frames"])
                X, y = fits[(name, row["lag_frames"])]
                row["best_fir_other_trial_com_acc_pct"] = _pct(
                    (X.reshape(-1, FIR_TAPS) @ w).reshape(y.shape), y)
                row["best_fir_other_trial"] = others[0]
    for name in names:
        for row in out["trials"][name]["lags"]:
            row.pop("_w")
    return out


def signals_of(res) -> dict:
    gf = res.id.ground_force
    return {"ground": np.concatenate([gf[:, 0, :], gf[:, 1, :]], axis=1),
            "moments": res.id.joint_moment, "pack": res.pack.wrench.force}


def plates_summary(summary) -> dict:
    """RMSE (% body weight) of the predicted ground force against the plates."""
    return {"total_vertical_bw_pct": summary["total"]["vertical"]["rmse_bw_pct"],
            "total_ap_bw_pct": summary["total"]["ap"]["rmse_bw_pct"],
            "foot_vertical_bw_pct": float(np.mean([summary[s]["vertical"]["rmse_bw_pct"]
                                                   for s in ("right", "left")])),
            "foot_ap_bw_pct": float(np.mean([summary[s]["ap"]["rmse_bw_pct"]
                                             for s in ("right", "left")])),
            "frames": summary["frames"]}


def per_frame_cost(frames, cfg, estimators, rate: float = 120.0, lag_ms: float = 50.0,
                   repeats: int = 3) -> dict:
    """Kinematics-stage compute per frame of each estimator (FixedLagKinematics.step over the
    looped cycle at 120 Hz), measured side by side, alternating, median of ``repeats``; the
    ratio to the Butterworth is the figure (the machine is shared: absolute times move)."""
    from loadcarriage_ros.core.pipeline import loop_frames
    src = U.resample(frames, rate)
    i0, i1 = U.cycle_rows(src, cfg)
    lf = loop_frames(src, i0, i1, 6)
    lag = int(round(lag_ms * rate / 1000.0))
    times: dict = {e: [] for e in estimators}
    for rep_i in range(repeats):
        order = estimators if rep_i % 2 == 0 else estimators[::-1]
        for est in order:
            kin = with_estimator(cfg, est).with_lag(lag).make_kinematics(lf.names, rate,
                                                                          lf.floor_y)
            t0 = time.perf_counter()
            for k in range(len(lf)):
                kin.step(lf.t[k], lf.proximal[k], lf.distal[k])
            times[est].append((time.perf_counter() - t0) / len(lf) * 1e6)
    med = {e: float(np.median(v)) for e, v in times.items()}
    base = med.get("butterworth")
    return {"rate_hz": rate, "lag_frames": lag, "frames": len(lf), "us_per_frame": med,
            "ratio_to_butterworth": {e: (v / base if base else None) for e, v in med.items()}}


def print_limits(d: dict) -> None:
    for k in d["kernel"]["lags"]:
        print(f"zero-phase kernel beyond +{k['lag_ms']:.0f} ms: {k['position_beyond_pct']:.1f} % "
              f"of |h| (position), {k['acceleration_beyond_pct']:.1f} % (acceleration)", flush=True)
    for name, tr in d["trials"].items():
        for r in tr["lags"]:
            print(f"{name} {d['rate_hz']:.0f} Hz lag {r['lag_ms']:.0f} ms: acceleration change "
                  f"beyond linear extrapolation {r['acc_change_pct']:.1f} %; best FIR in-sample "
                  f"{r['best_fir_in_sample_com_acc_pct']:.2f} %, fit to "
                  f"{r.get('best_fir_other_trial')} "
                  f"{r.get('best_fir_other_trial_com_acc_pct', 0):.2f} %", flush=True)
            for e, v in r["estimators"].items():
                print(f"   {e:11s} COM acc {v['com_acc_pct']:.2f} % (smooth part "
                      f"{v['com_acc_smooth_pct']:.2f}, residual part "
                      f"{v['com_acc_residual_pct']:.2f});"
                      f" body COM acc {v['body_acc_pct']:.2f} % ({v['body_acc_smooth_pct']:.2f}, "
                      f"{v['body_acc_residual_pct']:.2f})", flush=True)


def print_real(name: str, r: dict) -> None:
    def fmt(e):
        return "-" if e is None else " / ".join(f"{e[g]['mean_pct']:.2f}" for g in e)
    print(f"recorded {name} {r['rate_hz']:.0f} Hz: marker residual "
          f"{1000 * r['marker_residual_rms_m']:.2f} mm; zero-phase vs plates total vertical "
          f"{r['zero_phase_vs_plates']['total_vertical_bw_pct']:.2f}% BW", flush=True)
    for p in r["points"] + [dict(b, estimator=b["estimator"] + " +events")
                            for b in r["biofeedback"]]:
        v = p["vs_plates"]
        print(f"  {p['estimator']:18s} lag {p['lag_ms']:6.1f} ms: vs zero-phase ground / moments"
              f" / pack {fmt(p['errors'])} (second stride {fmt(p['errors_second_stride'])}); vs "
              f"plates total vertical {v['total_vertical_bw_pct']:.2f}% BW, foot vertical "
              f"{v['foot_vertical_bw_pct']:.2f}% BW, foot AP {v['foot_ap_bw_pct']:.2f}% BW",
              flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(U.REPO / "bench" / "_parts" / "accuracy.json"))
    ap.add_argument("--loop", type=int, default=10)
    ap.add_argument("--skip-cycles", type=int, default=3)
    ap.add_argument("--rates", default="60,120")
    ap.add_argument("--estimators",
                    default="butterworth,butterworth:end_pad_factor=2,kalman,predictive")
    ap.add_argument("--no-real", action="store_true", help="skip the recorded-trial part")
    ap.add_argument("--no-curves", action="store_true", help="only the recorded-trial part")
    ap.add_argument("--no-cost", action="store_true", help="skip the per-frame cost part")
    ap.add_argument("--no-limits", action="store_true", help="skip the lag-limits part")
    ap.add_argument("--no-spliced", action="store_true",
                    help="skip the curves on the loop as spliced (join mismatch kept)")
    ap.add_argument("--set", type=section_key_value, action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="pipeline override, e.g. kinematics.kalman_order=3")
    args = ap.parse_args(argv)
    overrides = set_overrides(args.set)
    estimators = [e.strip() for e in args.estimators.split(",") if e.strip()]
    rates = [float(r) for r in args.rates.split(",")]
    frames = U.load_bag()
    cfg = U.config(**overrides)
    t0 = time.monotonic()
    doc = {"machine": U.machine(), "default_lag_frames": cfg.lag_frames, "overrides": overrides,
           "curves": []}
    for est in ([] if args.no_curves else estimators):
        for rate in rates:
            c = curve(frames, cfg, rate, args.loop, args.skip_cycles, est)
            doc["curves"].append(c)
            for p in c["points"]:
                e = p["errors"]
                print(f"{est:11s} {rate:5.0f} Hz lag {p['lag_ms']:6.1f} ms: ground "
                      f"{e['ground']['mean_pct']:.2f}%  moments {e['moments']['mean_pct']:.2f}%"
                      f"  pack {e['pack']['mean_pct']:.2f}%", flush=True)
            print(f"{est}: recommended at {rate:.0f} Hz: {c['recommended']}; loop join "
                  f"mismatch removed: {c['join']}", flush=True)
    if not (args.no_spliced or args.no_curves):
        doc["curves_spliced"] = []
        for est in estimators:
            c = curve(frames, cfg, 120.0, args.loop, args.skip_cycles, est, seamless=False)
            doc["curves_spliced"].append(c)
            for p in c["points"]:
                if p["lag_ms"] in (50.0, 100.0, 200.0):
                    e = p["errors"]
                    print(f"spliced loop {est:11s} 120 Hz lag {p['lag_ms']:6.1f} ms: ground "
                          f"{e['ground']['mean_pct']:.2f}%  moments "
                          f"{e['moments']['mean_pct']:.2f}%  pack {e['pack']['mean_pct']:.2f}%",
                          flush=True)
    if not args.no_curves:
        doc["biofeedback_looped"] = []
        for rate in rates:
            for p in biofeedback_looped(frames, cfg, rate, args.loop, args.skip_cycles,
                                        estimators):
                doc["biofeedback_looped"].append(p)
                e = p["errors"]
                print(f"biofeedback {p['estimator']:11s} {rate:5.0f} Hz lag {p['lag_ms']:.1f} ms "
                      f"+ predicted events: ground {e['ground']['mean_pct']:.2f}%  moments "
                      f"{e['moments']['mean_pct']:.2f}%  pack {e['pack']['mean_pct']:.2f}%",
                      flush=True)
    if not args.no_cost:
        doc["cost"] = per_frame_cost(frames, cfg, estimators)
        print(f"kinematics stage per frame at 120 Hz, lag {doc['cost']['lag_frames']}: "
              + ", ".join(f"{e} {v:.0f} us ({doc['cost']['ratio_to_butterworth'][e]:.2f}x)"
                          for e, v in doc["cost"]["us_per_frame"].items()), flush=True)
    if not args.no_real:
        doc["real"] = real_trial(estimators, rates)
        for name, tr in doc["real"].get("trials", {}).items():
            for r in tr["rates"]:
                print_real(name, r)
    if not args.no_limits:
        doc["limits"] = lag_limits(estimators)
        print_limits(doc["limits"])
    doc["elapsed_s"] = time.monotonic() - t0
    U.write_json(args.out, doc)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
