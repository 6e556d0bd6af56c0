#!/usr/bin/env python3
"""Accuracy against lag: the streaming pipeline at fixed lags 0-150 ms against the zero-phase
batch result on the same frames, for every streaming estimator (kinematics.estimator).

    .venv/bin/python bench/bench_accuracy.py [--out bench/_parts/accuracy.json] [--loop 10]
        [--estimators butterworth,kalman,predictive] [--rates 60,120] [--no-real] [--no-curves]
        [--set SECTION.KEY=VALUE ...]

Every estimator is run over the same curve (``curves``: one per estimator and rate). The looped
cycle is exactly periodic, which flatters the ``predictive`` estimator (its extension is then
the true future); so ``real`` repeats the comparison on the trial as recorded (gait2354, 2.5 s,
not looped, 60 Hz and resampled to 120 Hz): against its zero-phase kinematics with the same
(streaming) contact rule (rows from 0.5 s to 0.3 s before the end, and separately the rows after
the first ``predict_max_stride_s + predict_match_s``, where the predictive estimator has a whole
stride of history). ``cost`` times the kinematics stage per frame of each estimator side by side
(ratios to the Butterworth; absolute times move with the machine's load). and against the force plates (vertical and fore-aft ground force, RMSE in
% body weight, pack off, validation.validate_trial masks), at 50, 100 and 200 ms. The
``biofeedback`` entries repeat 50 ms with predicted gait events (``gait.predict_frames: 1``),
which removes the 2 confirmation frames from the joint loads' latency. It also prints
the RMS residual of the raw endpoint coordinates about their zero-phase result (the marker noise
``kinematics.kalman_noise_m`` is set from).

For each rate (the bag's 60 Hz and the bag resampled to 120 Hz) and each lag L (frames; 0 to
150 ms in steps of one 60 Hz frame, plus a 300 ms reference point), ``StreamingPipeline`` with
``lag_frames = L`` runs over the first gait cycle looped ``--loop`` times, and its ground
reactions (Fx, Fy of each foot), joint moments (12 joints) and pack force (Fx, Fy on the trunk)
are compared with ``run_batch`` zero-phase (filtfilt, hindsight double support, steady-state
pack) on the same frames: RMS of the difference as % of the batch signal's range (max - min),
per channel; a group's figure is the mean over its channels (the worst channel is kept too).
The first ``--skip-cycles`` gait cycles (the streaming pack starts from rest, the batch pack is
in its steady state) and the last cycle are not compared.

Default lag recommended from the curve: the smallest lag whose error in every group is within
1 percentage point of that group's error at the 300 ms reference (what remains at a long lag is
not lag: predicted vs hindsight double support and the pack's start). Lags past 150 ms (up to
250 ms) are measured too, since the curve is still falling at 150 ms.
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


def batch_signals(lf, cfg):
    from loadcarriage_ros.core.pipeline import run_batch
    b = run_batch(lf, cfg.with_lag(None))
    # the pack's row of every trial frame: pack.frame holds the trial frames its rows cover
    # (since issue 16 every frame, the steady cycle only initialising it; before, the cycle's)
    pf = b.pack.wrench.force[b.pack_rows - int(b.pack.frame[0])]
    gf = b.id.ground_force
    return b, {"ground": np.concatenate([gf[:, 0, :], gf[:, 1, :]], axis=1),
               "moments": b.id.joint_moment, "pack": pf}


def with_estimator(cfg, estimator):
    from dataclasses import replace
    from loadcarriage_ros.core.estimators import check_estimator
    name, params = check_estimator(estimator, cfg.estimator_params)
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


def curve(frames, cfg, rate: float, loop: int, skip_cycles: int, estimator: str) -> dict:
    from loadcarriage_ros.core.pipeline import loop_frames
    src = frames if abs(frames.rate - rate) < 1e-6 * rate else U.resample(frames, rate)
    i0, i1 = U.cycle_rows(src, cfg)
    lf = loop_frames(src, i0, i1, loop)
    b, ref = batch_signals(lf, cfg)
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
    return {"estimator": estimator, "rate_hz": rate, "frames": len(lf), "compared_rows": [int(a), int(z)],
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
    from loadcarriage_ros.core.pipeline import loop_frames
    src = frames if abs(frames.rate - rate) < 1e-6 * rate else U.resample(frames, rate)
    i0, i1 = U.cycle_rows(src, cfg)
    lf = loop_frames(src, i0, i1, loop)
    b, ref = batch_signals(lf, cfg)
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


def real_trial(estimators, rates) -> dict:
    """The recorded gait2354 trial (not looped): each estimator at 50/100/200 ms against the
    zero-phase result and against the force plates."""
    from loadcarriage_ros.io.plates import measured_plates
    from loadcarriage_ros.core.kinematics import segment_states
    from dataclasses import replace
    from loadcarriage_ros.core.gait import contact_state
    from loadcarriage_ros.core.pipeline import finish_batch, load_config, prepare_batch, run_batch
    from loadcarriage_ros.io.trial import load_trial
    from loadcarriage_ros.studies.validation import validate_trial
    data = U.REPO.parent / "shared" / "data" / "gait2354"
    if not (data / "subject01_walk1.trc").is_file():
        return {"skipped": f"{data} not found"}
    trial = load_trial(data / "subject01_walk1.trc", U.REPO / "config" / "markers_gait2354.yaml",
                       static=data / "subject01_static.trc")
    plates = measured_plates(trial, data / "subject01_walk1_grf.mot")
    base = load_config(body_mass=trial.body_mass)
    out = {"trial": str(data / "subject01_walk1.trc"), "rates": []}
    for rate in rates:
        fr = trial.frames if abs(rate - 60.0) < 1e-6 else U.resample(trial.frames, rate)
        # reference: zero-phase kinematics with the streaming contact rule (double supports
        # predicted from earlier ones), so that the difference is the estimator's alone (with
        # hindsight double supports the 2.5 s trial's first steps differ by ~7 % whatever the
        # estimator: the first-steps prediction, not the kinematics)
        zcfg = base.with_lag(None)
        inp = prepare_batch(fr, zcfg)
        inp = replace(inp, predict=True, contact=contact_state(inp.events, inp.states.t,
                                                               predict=True,
                                                               **zcfg.contact_params))
        zp = finish_batch(inp, zcfg, pack_cycle=False)
        t = zp.t - zp.t[0]
        rows = np.flatnonzero((t >= 0.5) & (t <= t[-1] - 0.3))
        # rows where the predictive estimator has its whole stride range of history
        pp = with_estimator(base, "predictive").estimator_params
        hist = pp["predict_max_stride_s"] + pp["predict_match_s"]
        rows2 = np.flatnonzero((t >= hist) & (t <= t[-1] - 0.3))
        ref = signals_of(zp)
        # marker noise: raw endpoints about their zero-phase result
        raw = np.concatenate([fr.proximal.reshape(len(fr), -1), fr.distal.reshape(len(fr), -1)],
                             axis=1)
        st = segment_states(fr, base.body.com_fractions(fr.names), rate_hz=rate)
        filt = np.concatenate([st.proximal.reshape(len(fr), -1),
                               st.distal.reshape(len(fr), -1)], axis=1)
        noise = float(np.sqrt(np.nanmean((raw - filt) ** 2)))
        val0 = validate_trial(fr, base, plates).summary
        entry = {"rate_hz": rate, "frames": len(fr), "compared_rows": [int(rows[0]),
                                                                       int(rows[-1])],
                 "second_stride_rows": [int(rows2[0]), int(rows2[-1])],
                 "marker_residual_rms_m": noise, "zero_phase_vs_plates": plates_summary(val0),
                 "points": []}
        for est in estimators:
            cfg = with_estimator(base, est)
            for ms in REAL_LAGS_MS:
                lag = int(round(ms * rate / 1000.0))
                res = run_batch(fr, cfg.with_lag(lag), pack_cycle=False)
                e = errors(ref, signals_of(res), rows)
                e2 = errors(ref, signals_of(res), rows2)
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
            nopack = run_batch(fr, pc.with_pack(None), pack_cycle=False)
            val = validate_trial(fr, base, plates, result=nopack).summary
            entry["biofeedback"] = entry.get("biofeedback", []) + [{
                "estimator": est, "lag_frames": lag, "lag_ms": lag * 1000.0 / rate,
                "predict_frames": 1, "errors": errors(ref, signals_of(res), rows),
                "errors_second_stride": errors(ref, signals_of(res), rows2),
                "vs_plates": plates_summary(val), "gait_stats": res.report.stats.get("gait")}]
        out["rates"].append(entry)
    out["walking5_marker_residual_rms_m"] = walking5_residual()
    return out


def walking5_residual():
    """RMS residual of walking5.c3d's raw endpoints about their 6 Hz zero-phase result (250 Hz)
    or None when the file is absent: the second trial the Kalman noise default is set from."""
    from loadcarriage_ros.core.kinematics import segment_states
    from loadcarriage_ros.core.pipeline import load_config
    from loadcarriage_ros.io.trial import load_trial
    path = U.REPO.parent / "shared" / "data" / "c3d" / "walking5.c3d"
    if not path.is_file():
        return None
    tr = load_trial(path, U.REPO / "config" / "markers_walking5.yaml")
    fr = tr.frames
    cfg = load_config(body_mass=tr.body_mass)
    st = segment_states(fr, cfg.body.com_fractions(fr.names), rate_hz=fr.rate)
    raw = np.concatenate([fr.proximal.reshape(len(fr), -1), fr.distal.reshape(len(fr), -1)], 1)
    fil = np.concatenate([st.proximal.reshape(len(fr), -1), st.distal.reshape(len(fr), -1)], 1)
    return float(np.sqrt(np.nanmean((raw - fil) ** 2)))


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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(U.REPO / "bench" / "_parts" / "accuracy.json"))
    ap.add_argument("--loop", type=int, default=10)
    ap.add_argument("--skip-cycles", type=int, default=3)
    ap.add_argument("--rates", default="60,120")
    ap.add_argument("--estimators", default="butterworth,kalman,predictive")
    ap.add_argument("--no-real", action="store_true", help="skip the recorded-trial part")
    ap.add_argument("--no-curves", action="store_true", help="only the recorded-trial part")
    ap.add_argument("--no-cost", action="store_true", help="skip the per-frame cost part")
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
            print(f"{est}: recommended at {rate:.0f} Hz: {c['recommended']}", flush=True)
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
        w5 = doc["real"].get("walking5_marker_residual_rms_m")
        if w5 is not None:
            print(f"walking5.c3d (250 Hz): marker residual {1000 * w5:.2f} mm", flush=True)
        for r in doc["real"].get("rates", []):
            print(f"recorded trial {r['rate_hz']:.0f} Hz: marker residual "
                  f"{1000 * r['marker_residual_rms_m']:.2f} mm; zero-phase vs plates "
                  f"{r['zero_phase_vs_plates']}", flush=True)
            for p in r["points"]:
                e, e2, v = p["errors"], p["errors_second_stride"], p["vs_plates"]
                print(f"  {p['estimator']:11s} lag {p['lag_ms']:6.1f} ms: vs zero-phase ground "
                      f"{e['ground']['mean_pct']:.2f}% moments {e['moments']['mean_pct']:.2f}% "
                      f"pack {e['pack']['mean_pct']:.2f}% (second stride "
                      f"{e2['ground']['mean_pct']:.2f} / {e2['moments']['mean_pct']:.2f} / "
                      f"{e2['pack']['mean_pct']:.2f}); vs plates total vertical "
                      f"{v['total_vertical_bw_pct']:.2f}% BW, foot vertical "
                      f"{v['foot_vertical_bw_pct']:.2f}% BW, foot AP {v['foot_ap_bw_pct']:.2f}% BW",
                      flush=True)
            for p in r.get("biofeedback", []):
                e, e2, v = p["errors"], p["errors_second_stride"], p["vs_plates"]
                print(f"  biofeedback {p['estimator']:11s} {p['lag_ms']:.1f} ms + predicted "
                      f"events: " + " / ".join(f"{e[g]['mean_pct']:.2f}" for g in e)
                      + " (second stride " + " / ".join(f"{e2[g]['mean_pct']:.2f}" for g in e2)
                      + f"); vs plates total vertical {v['total_vertical_bw_pct']:.2f}% BW; "
                      f"gait {p['gait_stats']}", flush=True)
    doc["elapsed_s"] = time.monotonic() - t0
    U.write_json(args.out, doc)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
