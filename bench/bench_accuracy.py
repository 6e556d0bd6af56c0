#!/usr/bin/env python3
"""Accuracy against lag: the streaming pipeline at fixed lags 0-150 ms against the zero-phase
batch result on the same frames.

    .venv/bin/python bench/bench_accuracy.py [--out bench/_parts/accuracy.json] [--loop 10]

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

#: 0-150 ms in steps of one 60 Hz frame (the issue's range), then beyond it up to the current
#: default at 60 Hz (12 frames = 200 ms) and 250 ms
LAGS_MS = [1000 / 60 * k for k in range(10)] + [1000 / 60 * k for k in (10, 11, 12, 15)]
REF_MS = 300.0
TOL_PP = 1.0


def batch_signals(lf, cfg):
    from loadcarriage_ros.core.pipeline import first_cycle_rows, run_batch
    b = run_batch(lf, cfg.with_lag(None))
    i0, _ = first_cycle_rows(b.states.t, b.cycles)
    pf = b.pack.wrench.force[b.pack_rows - i0]
    gf = b.id.ground_force
    return b, {"ground": np.concatenate([gf[:, 0, :], gf[:, 1, :]], axis=1),
               "moments": b.id.joint_moment, "pack": pf}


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


def curve(frames, cfg, rate: float, loop: int, skip_cycles: int) -> dict:
    from loadcarriage_ros.core.pipeline import loop_frames
    src = frames if abs(frames.rate - rate) < 1e-6 * rate else U.resample(frames, rate)
    i0, i1 = U.cycle_rows(src, cfg)
    lf = loop_frames(src, i0, i1, loop)
    b, ref = batch_signals(lf, cfg)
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
    return {"rate_hz": rate, "frames": len(lf), "compared_rows": [int(a), int(z)],
            "points": points, "reference_lag_ms": refp["lag_ms"],
            "recommended": None if rec is None else
            {"lag_frames": rec["lag_frames"], "lag_ms": rec["lag_ms"]},
            "rule": f"smallest lag <= 250 ms with every group's mean error within {TOL_PP} "
                    f"percentage point of its error at {REF_MS:.0f} ms"}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(U.REPO / "bench" / "_parts" / "accuracy.json"))
    ap.add_argument("--loop", type=int, default=10)
    ap.add_argument("--skip-cycles", type=int, default=3)
    ap.add_argument("--rates", default="60,120")
    args = ap.parse_args(argv)
    frames = U.load_bag()
    cfg = U.config()
    t0 = time.monotonic()
    doc = {"machine": U.machine(), "default_lag_frames": cfg.lag_frames, "curves": []}
    for rate in (float(r) for r in args.rates.split(",")):
        c = curve(frames, cfg, rate, args.loop, args.skip_cycles)
        doc["curves"].append(c)
        for p in c["points"]:
            e = p["errors"]
            print(f"{rate:5.0f} Hz lag {p['lag_ms']:6.1f} ms: ground {e['ground']['mean_pct']:.2f}%"
                  f"  moments {e['moments']['mean_pct']:.2f}%  pack {e['pack']['mean_pct']:.2f}%",
                  flush=True)
        print(f"recommended at {rate:.0f} Hz: {c['recommended']}", flush=True)
    doc["elapsed_s"] = time.monotonic() - t0
    U.write_json(args.out, doc)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
