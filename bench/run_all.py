#!/usr/bin/env python3
"""Run every benchmark of bench/ and write bench/results.json and bench/results.md.

    .venv/bin/python bench/run_all.py [--quick] [--only core,accuracy,graph,latency,sweep,memory]

Each measurement runs in its own process (bench_core.py, bench_accuracy.py, bench_graph.py,
bench_latency.py, bench_sweep.py when present, bench_memory.py last: it is the longest and does
not time anything), writes bench/_parts/NAME.json, and is merged here; a part that fails is
recorded with its error and the others still run. ROS graphs use domains 201-230 with
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST. ``--quick`` shrinks every size (a smoke run of a few
minutes; its numbers are not the published ones).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import _util as U  # noqa: E402

PARTS = {
    "core": ["bench_core.py"],
    "accuracy": ["bench_accuracy.py"],
    "graph": ["bench_graph.py"],
    "latency": ["bench_latency.py"],
    "live_1khz": ["bench_live_1khz.py"],
    "sweep": None,                    # bench_sweep.py (another engineer's) when present
    "optimize": ["bench_optimize.py"],
    "memory": ["bench_memory.py"],
}
QUICK = {
    "core": ["--batch-frames", "5000", "--id-frames", "1500", "--stream-frames", "1500",
             "--repeats", "3", "--profile-frames", "800"],
    "accuracy": ["--loop", "6"],
    "graph": ["--loop", "4", "--repeats", "1", "--profile-loop", "2"],
    "latency": ["--cycles", "3", "--repeats", "1"],
    "live_1khz": ["--seconds", "5"],
    "optimize": ["--trials", "4", "--popsize", "8", "--maxiter", "20"],
    "memory": ["--stream-frames", "20000", "--sample-every", "2000", "--graph-loop", "40"],
}


def run_part(name: str, quick: bool, env: dict) -> dict:
    t0 = time.monotonic()
    if name == "sweep":
        script = HERE / "bench_sweep.py"
        if not script.exists():
            return {"skipped": "bench/bench_sweep.py not present"}
        cmd = [sys.executable, str(script)] + (["--no-large", "--repeats", "2"] if quick else [])
        print(f"== sweep: {' '.join(str(c) for c in cmd[1:])}", flush=True)
        proc = subprocess.run(cmd, env=env, cwd=U.REPO)
        res = HERE / "results_sweep.json"
        doc = json.loads(res.read_text()) if res.exists() else {}
        if proc.returncode != 0:
            doc = {"error": f"bench_sweep.py exited with {proc.returncode}", "partial": doc}
        doc["runner_elapsed_s"] = time.monotonic() - t0
        return doc
    out = HERE / "_parts" / f"{name}.json"
    out.unlink(missing_ok=True)
    cmd = [sys.executable, str(HERE / PARTS[name][0]), "--out", str(out)]
    cmd += QUICK.get(name, []) if quick else []
    print(f"== {name}: {' '.join(cmd[1:])}", flush=True)
    proc = subprocess.run(cmd, env=env, cwd=U.REPO)
    if proc.returncode != 0 or not out.exists():
        return {"error": f"{PARTS[name][0]} exited with {proc.returncode}",
                "runner_elapsed_s": time.monotonic() - t0}
    doc = json.loads(out.read_text())
    doc["runner_elapsed_s"] = time.monotonic() - t0
    doc["command"] = " ".join(["python"] + [str(Path(c).relative_to(U.REPO))
                                            if str(c).startswith(str(U.REPO)) else c
                                            for c in cmd[1:]])
    return doc


# ----------------------------------------------------------------------------- table
def _f(x, digits=0, unit=""):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:,.{digits}f}{unit}"


def _met(ok):
    return "n/a" if ok is None else ("yes" if ok else "**no**")


def table(doc: dict) -> str:
    rows = []

    def row(what, value, reference="", ratio="", target="", met=None):
        rows.append(f"| {what} | {value} | {reference} | {ratio} | {target} | {_met(met)} |")

    c = doc.get("core", {})
    if "batch" in c:
        b = c["batch"]
        # targets of issue 17: 100 000 frames/s zero-phase, 50 000 fixed lag
        for key, label, goal in (
                ("zero_phase_fps_median", "zero-phase", 100_000),
                ("fixed_lag_fps_median", f"fixed lag ({b['lag_frames_fixed']} frames)", 50_000)):
            row(f"Batch pipeline, {label}, {b['frames']:,} frames", _f(b[key], 0, " frames/s"),
                f"target {goal:,} frames/s".replace(",", " "), _f(b[key] / goal, 3, "x"),
                f">= {goal:,} frames/s".replace(",", " "), b[key] >= goal)
    if "id_vs_pinocchio" in c:
        p = c["id_vs_pinocchio"]
        row(f"Inverse dynamics per frame, batch call ({p['frames']:,} frames)",
            _f(p["ours_batch_us_per_frame"], 2, " µs"),
            f"Pinocchio RNEA {_f(p['pinocchio_rnea_us_per_frame'], 2, ' µs')}",
            _f(p["ratio_batch_to_pinocchio"], 2, "x"), "<= 3x Pinocchio",
            p["ratio_batch_to_pinocchio"] <= 3)
        if "ours_kernel_us_per_frame" in p:
            row("Inverse dynamics per frame, one-frame kernel IDModel.solve (inputs prepared)",
                _f(p["ours_kernel_us_per_frame"], 1, " µs"),
                f"Pinocchio RNEA {_f(p['pinocchio_rnea_us_per_frame'], 2, ' µs')}",
                _f(p["ratio_kernel_to_pinocchio"], 1, "x"), "<= 3x Pinocchio",
                p["ratio_kernel_to_pinocchio"] <= 3)
        row("Inverse dynamics per frame, streaming call (N = 1)",
            _f(p["ours_stream_us_per_frame"], 1, " µs"),
            f"Pinocchio RNEA {_f(p['pinocchio_rnea_us_per_frame'], 2, ' µs')}",
            _f(p["ratio_stream_to_pinocchio"], 1, "x"), "<= 3x Pinocchio",
            p["ratio_stream_to_pinocchio"] <= 3)
    if "streaming" in c:
        s = c["streaming"]
        row(f"Streaming compute per frame (core, {s['rate_hz']:.0f} Hz), p50 / p99",
            f"{_f(s['p50_us'], 0)} / {_f(s['p99_us'], 0)} µs",
            f"frame interval {_f(s['frame_budget_us'], 0)} µs",
            _f(s["p99_us"] / s["frame_budget_us"], 2, "x of interval (p99)"), "p50 <= 100 µs",
            s["p50_us"] <= 100)
    g = doc.get("graph", {})
    if "summary" in g:
        S, R = g["summary"], g["ratios"]
        for mode in ("one process", "processes"):
            gs, fs = S[f"graph / {mode}"], S[f"floor / {mode}"]
            row(f"Graph replay, {mode} ({gs['frames']} frames)",
                _f(gs["fps_median"], 0, " frames/s"),
                f"transport floor {_f(fs['fps_median'], 0, ' frames/s')}",
                _f(R[mode]["graph_to_floor"] * 100, 0, " % of floor"), ">= 50 % of floor",
                R[mode]["graph_to_floor"] >= 0.5)
            row(f"Graph replay, {mode}: real-time factor for 120 Hz input",
                _f(gs["realtime_x_120hz"], 2, "x"), "120 frames/s = 1x",
                _f(gs["realtime_x_120hz"], 2, "x"), ">= 10x", gs["realtime_x_120hz"] >= 10)
        if "graph+rerun / one process" in S:
            gr = S["graph+rerun / one process"]
            row("Graph replay + Rerun node, one process", _f(gr["fps_median"], 0, " frames/s"),
                f"graph without Rerun {_f(S['graph / one process']['fps_median'], 0)}",
                _f(R["rerun cost"]["graph+rerun_to_graph"] * 100, 0, " %"), "", None)
        elif "rerun_node" in g:
            row("Graph replay + Rerun node", "not measured", "ros/rerun_node.py absent", "", "",
                None)
        fb = g.get("floor_breakdown", {})
        ref = fb.get("floor (as the graph)", {}).get("fps_median")
        for key, v in fb.items():
            if key != "floor (as the graph)" and ref:
                row(f"Transport floor, one process: {key[len('floor'):].lstrip(' ,')}",
                    _f(v["fps_median"], 0, " frames/s"),
                    f"floor as the graph runs it {_f(ref, 0, ' frames/s')}",
                    _f(v["fps_median"] / ref * 100, 0, " %"), "", None)
    lt = doc.get("latency", {})
    if "summary" in lt:
        for mode, m in lt["summary"].items():
            for kind, label in (("joint_loads", "joint loads"), ("pack_wrench", "pack wrench")):
                k = m[kind]
                ct, tot = k["compute_transport_ms"], k["total_ms"]
                if not ct.get("n"):
                    row(f"Live latency 120 Hz, {mode}, {label}", "no data", "", "", "", None)
                    continue
                row(f"Live 120 Hz, {mode}, pose -> {label}: compute + transport p50 / p99 / max",
                    f"{_f(ct['p50'], 2)} / {_f(ct['p99'], 2)} / {_f(ct['max'], 1)} ms",
                    "OpenSimRT ~30 ms, RTOSIM < 31.5 ms",
                    _f(ct["p99"] / 5.0, 2, "x of target (p99)"), "p99 <= 5 ms", ct["p99"] <= 5.0)
                row(f"Live 120 Hz, {mode}, pose -> {label}: total p50 / p99 "
                    f"(algorithmic lag {_f(k['algorithmic_lag_ms'], 1)} ms)",
                    f"{_f(tot['p50'], 1)} / {_f(tot['p99'], 1)} ms", "biofeedback < 75 ms",
                    _f(tot["p99"] / 75.0, 2, "x of budget (p99)"), "< 75 ms", tot["p99"] < 75.0)
    lk = doc.get("live_1khz", {})
    for mode, r in lk.get("runs", {}).items():
        b = r.get("backlog_ms")
        if not b:
            row(f"Live {_f(lk['rate_hz'], 0)} Hz ({lk['driver']}), {mode}", "no data", "", "",
                "", None)
            continue
        row(f"Live {_f(lk['rate_hz'], 0)} Hz ({lk['driver']}), {mode}, {_f(lk['seconds'], 0)} s: "
            f"backlog p50 / p99, growth",
            f"{_f(b['p50'], 1)} / {_f(b['p99'], 1)} ms, "
            + (f"{_f(r['growth_ms_per_s'], 1)} ms/s" if r.get("growth_ms_per_s") is not None
               else "growth n/a (frames lost)"),
            (f"{r['joint_loads_received']:,} of {r.get('segments_published', 0):,} processed "
             f"frames' joint loads (camera frames {r['frames']:,}: 1/{cf['decimate']} kept, "
             f"{cf.get('shed') or 0:,} shed by the source); graph "
             if (cf := r.get("camera_frames")) else
             f"{r['joint_loads_received']:,} of {r['frames']:,} frames' joint loads "
             f"({r.get('segments_published', 0):,} assembled by the source); graph ")
            + f"{_f(r.get('graph_fps') or float('nan'), 0)} frames/s",
            "", "no growing backlog", bool(r.get("held")))
    me = doc.get("memory", {})
    if "stream" in me:
        s = me["stream"]
        row(f"Memory, core streaming, {s['frames']:,} frames "
            f"({s['input_hours_at_120hz']:.2f} h of 120 Hz)",
            _f(s["growth_after_warmup_mb"], 1, " MB growth"),
            f"RSS {_f(s['rss_after_warmup_mb'], 1)} -> {_f(s['rss_end_mb'], 1)} MB",
            _f(s["slope_mb_per_100k_frames"], 2, " MB/100k frames"), "flat", None)
    if "graph" in me:
        s = me["graph"]
        row(f"Memory, graph one process, {s['frames']:,} frames "
            f"({s['input_minutes_at_120hz']:.1f} min of 120 Hz)",
            _f(s["growth_after_warmup_mb"], 1, " MB growth"),
            f"RSS {_f(s['rss_after_warmup_mb'], 1)} -> {_f(s['rss_end_mb'], 1)} MB",
            _f(s["slope_mb_per_100k_frames"], 1, " MB/100k frames") +
            f" (1 h extrapolated: {_f(s['extrapolated_growth_mb_per_432k_frames'], 0)} MB)",
            "flat", None)
    sw = doc.get("sweep", {})
    if sw:
        if "skipped" in sw:
            row("Sweep of the paper's grid", "not measured", sw["skipped"], "", "", None)
        elif "error" in sw:
            row("Sweep of the paper's grid", "failed", sw["error"], "", "", None)
        else:
            for gr in sw.get("grids", []):
                w = gr["wall_s_median"]
                row(f"Sweep, {gr['grid']} grid ({gr['sets']} parameter sets x {gr['frames']} "
                    f"frames), CLI default (auto, {gr['workers_auto']} process(es))",
                    _f(w["auto"], 2, " s"),
                    f"naive run_batch per set {_f(w['naive'], 2, ' s')}; serial "
                    f"{_f(w['serial'], 2, ' s')}; parallel ({gr['workers_parallel']}) "
                    f"{_f(w['parallel'], 2, ' s')}",
                    _f(w["naive"] / w["auto"], 1, "x faster than naive"), "", None)
    op = doc.get("optimize", {})
    if "error" in op:
        row("Suspension optimiser / cohort study", "failed", op["error"], "", "", None)
    elif op:
        o = op.get("optimizer", {})
        runs = {r["workers"]: r for r in o.get("runs", [])}
        if 1 in runs:
            r1 = runs[1]
            ref = (f"2 workers {_f(runs[2]['wall_s'], 2, ' s')}" if 2 in runs else "")
            row(f"Optimiser, {o['objective']} in {o['bounds']} (popsize {o['popsize']}), "
                f"serial", _f(r1["wall_s"], 2, " s"), ref,
                f"{r1['evaluations']} evaluations ({r1['generations']} generations, best after "
                f"{r1['evaluations_to_best']}), {_f(r1['ms_per_evaluation'], 1, ' ms')} each",
                "", None)
        c = op.get("cohort", {})
        if "serial_trials_per_s" in c:
            row(f"Cohort study, {c['trials']} trials x 4 conditions (convert + sweep), "
                f"{c['workers']}-worker local Dask cluster", _f(c["dask_trials_per_s"], 2,
                                                               " trials/s"),
                f"serial {_f(c['serial_trials_per_s'], 2, ' trials/s')}; cluster start "
                f"{_f(c['dask_cluster_startup_s'], 1, ' s')}",
                _f(c["speedup"], 2, "x serial"), "", None)
    head = ("| measurement | value | reference (same run) | ratio | target | met |\n"
            "| --- | --- | --- | --- | --- | --- |")
    out = [head] + rows
    acc = doc.get("accuracy", {})
    if "curves" in acc:
        out.append("")
        out.append("Accuracy against lag: RMS error of streaming vs zero-phase batch, % of each "
                   "signal's range (mean over channels: ground Fx/Fy of both feet, 12 joint "
                   "moments, pack Fx/Fy)" + _join_note(acc["curves"][0]))
        out.append("")
        hdr = "| lag (ms) |" + "".join(f" {c.get('estimator', 'butterworth')} {c['rate_hz']:.0f}"
                                       f" Hz: lag frames / ground / moments / pack |"
                                       for c in acc["curves"])
        out.append(hdr)
        out.append("| --- |" + " --- |" * len(acc["curves"]))
        n = len(acc["curves"][0]["points"])
        for i in range(n):
            ms = acc["curves"][0]["points"][i]["lag_ms"]
            cells = []
            for cv in acc["curves"]:
                p = cv["points"][i]
                e = p["errors"]
                cells.append(f" {p['lag_frames']} / {e['ground']['mean_pct']:.2f} / "
                             f"{e['moments']['mean_pct']:.2f} / {e['pack']['mean_pct']:.2f} |")
            out.append(f"| {ms:.1f} |" + "".join(cells))
        for cv in acc["curves"]:
            r = cv["recommended"]
            out.append("")
            out.append(f"Recommended for {cv.get('estimator', 'butterworth')} at "
                       f"{cv['rate_hz']:.0f} Hz ({cv['rule']}): "
                       + ("none in range" if r is None else
                          f"{r['lag_frames']} frames = {r['lag_ms']:.1f} ms"))
    real = acc.get("real", {})
    trials = real.get("trials") or ({"gait2354": {"rates": real["rates"]}} if real.get("rates")
                                    else {})
    for name, tr in trials.items():
        out.append("")
        dur = f"{tr['duration_s']:.1f} s, " if "duration_s" in tr else ""
        out.append(f"Recorded {name} trial ({dur}not looped): RMS error vs its zero-phase "
                   "kinematics with the same streaming contact rule, % of range, ground / "
                   "moments / pack (rows 0.5 s .. end - 0.3 s; then the rows after the "
                   "predictive estimator has its whole stride range of history, - when the trial "
                   "is too short), and total vertical ground force vs the force plates, RMSE % "
                   "body weight")
        out.append("")
        out.append("| rate | estimator | lag (ms) | vs zero-phase | with stride history | "
                   "vs plates |")
        out.append("| --- | --- | --- | --- | --- | --- |")

        def cells(e):
            return "-" if e is None else " / ".join(f"{e[g]['mean_pct']:.2f}" for g in e)
        for r in tr["rates"]:
            zpv = r["zero_phase_vs_plates"]["total_vertical_bw_pct"]
            out.append(f"| {r['rate_hz']:.0f} Hz | zero-phase | - | - | - | {zpv:.2f} |")
            for p in r["points"] + [dict(q, estimator=q["estimator"] + " + predicted events")
                                    for q in r.get("biofeedback", [])]:
                out.append(f"| {r['rate_hz']:.0f} Hz | {p['estimator']} | {p['lag_ms']:.0f} | "
                           f"{cells(p['errors'])} | {cells(p['errors_second_stride'])} | "
                           f"{p['vs_plates']['total_vertical_bw_pct']:.2f} |")
    lim = acc.get("limits")
    if lim:
        out.append("")
        out.append(f"Why the short lags cost what they cost ({lim['rate_hz']:.0f} Hz, segment COM "
                   "accelerations, the inverse dynamics' input, RMS error vs zero-phase, % of "
                   "range; bench_accuracy.lag_limits): the zero-phase kernel's share beyond the "
                   "lag, the change of gait's accelerations over the lag beyond a linear "
                   "extrapolation, each estimator's error split into the part from the smooth "
                   "walking (lag) and from the residual the filter removes (noise, > cut-off), "
                   f"and the best {lim['fir_taps']}-tap linear filter fit to the trial itself "
                   "(in-sample floor) and to the other trial")
        out.append("")
        kern = {k["lag_ms"]: k for k in lim["kernel"]["lags"]}
        out.append("| trial | lag (ms) | kernel beyond lag: position / acceleration | acc. change "
                   "| " + " | ".join(f"{e}: total (smooth, residual)" for e in
                                     next(iter(lim["trials"].values()))["lags"][0]["estimators"])
                   + " | best FIR in-sample / other trial |")
        ne = len(next(iter(lim["trials"].values()))["lags"][0]["estimators"])
        out.append("| --- | --- | --- | --- |" + " --- |" * ne + " --- |")
        for name, tr in lim["trials"].items():
            for r in tr["lags"]:
                k = kern[r["lag_ms"]]
                cells = [f"{v['com_acc_pct']:.2f} ({v['com_acc_smooth_pct']:.2f}, "
                         f"{v['com_acc_residual_pct']:.2f})" for v in r["estimators"].values()]
                other = r.get("best_fir_other_trial_com_acc_pct")
                out.append(f"| {name} | {r['lag_ms']:.0f} | {k['position_beyond_pct']:.1f} / "
                           f"{k['acceleration_beyond_pct']:.1f} % | {r['acc_change_pct']:.1f} | "
                           + " | ".join(cells) + f" | {r['best_fir_in_sample_com_acc_pct']:.2f} / "
                           + ("-" if other is None else f"{other:.2f}") + " |")
    if acc.get("biofeedback_looped"):
        out.append("")
        out.append("Biofeedback configuration on the looped cycle (50 ms lag and predicted gait "
                   "events, gait.predict_frames = 1: 50 ms is the whole algorithmic lag of the "
                   "joint loads): ground / moments / pack, %")
        out.append("")
        for p in acc["biofeedback_looped"]:
            e = p["errors"]
            out.append(f"* {p['estimator']} {p['rate_hz']:.0f} Hz, {p['lag_frames']} frames: "
                       + " / ".join(f"{e[g]['mean_pct']:.2f}" for g in e))
    spl = acc.get("curves_spliced")
    if spl:
        out.append("")
        j = spl[0].get("join") or {}
        out.append("Looped cycle as spliced by loop_frames (join steps kept), 120 Hz, ground / "
                   "moments / pack at 50 / 100 / 200 ms (the curves above remove the join "
                   "mismatch)")
        out.append("")
        for c in spl:
            pts = {round(p["lag_ms"]): p["errors"] for p in c["points"]}
            out.append(f"* {c['estimator']}: " + "; ".join(
                f"{ms} ms " + " / ".join(f"{pts[ms][g]['mean_pct']:.2f}" for g in pts[ms])
                for ms in (50, 100, 200) if ms in pts))
    cost = acc.get("cost")
    if cost:
        out.append("")
        out.append(f"Kinematics stage per frame at {cost['rate_hz']:.0f} Hz, lag "
                   f"{cost['lag_frames']} frames (side by side, median of alternated repeats): "
                   + ", ".join(f"{e} {v:.0f} µs ({cost['ratio_to_butterworth'][e]:.2f}x)"
                               for e, v in cost["us_per_frame"].items()))
    return "\n".join(out) + "\n"


def _join_note(curve: dict) -> str:
    j = curve.get("join")
    if not j:
        return ""
    return (f"; the bag's first gait cycle looped, its join mismatch "
            f"({1000 * j['join_mismatch_rms_m']:.1f} mm RMS, "
            f"{1000 * j['join_mismatch_max_m']:.0f} mm at worst, against a "
            f"{1000 * j['frame_step_rms_m']:.1f} mm RMS frame-to-frame step at "
            f"{curve['rate_hz']:.0f} Hz) removed by a linear ramp (bench_accuracy.seamless_cycle); reference: zero-phase with the "
            "streaming contact rule")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only", default=",".join(PARTS))
    ap.add_argument("--results", default=str(HERE / "results.json"))
    ap.add_argument("--table", default=str(HERE / "results.md"))
    ap.add_argument("--merge", action="store_true",
                    help="keep the parts of the existing results file that are not re-run")
    ap.add_argument("--render", action="store_true",
                    help="only rewrite the table from the existing results file")
    args = ap.parse_args(argv)
    if args.render:
        write_table(json.loads(Path(args.results).read_text()), args.table)
        return 0
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    env.setdefault("ROS_DOMAIN_ID", "230")
    wanted = [p for p in args.only.split(",") if p]
    unknown = set(wanted) - set(PARTS)
    if unknown:
        ap.error(f"unknown parts {sorted(unknown)}; known: {list(PARTS)}")
    t0 = time.monotonic()
    doc = {"command": "python bench/run_all.py" + (" --quick" if args.quick else "")
           + ("" if args.only == ",".join(PARTS) else f" --only {args.only}"),
           "quick": args.quick, "machine_start": U.machine()}
    if args.merge and Path(args.results).exists():
        old = json.loads(Path(args.results).read_text())
        for name in PARTS:
            if name not in wanted and name in old:
                doc[name] = old[name]
                doc.setdefault("merged_from_earlier_run", []).append(name)
        doc["command"] += " --merge"
    for name in PARTS:
        if name in wanted:
            doc[name] = run_part(name, args.quick, env)
    doc["machine_end"] = U.machine()
    doc["elapsed_s"] = time.monotonic() - t0
    U.write_json(args.results, doc)
    write_table(doc, args.table)
    print(f"wrote {args.results} and {args.table}")
    return 0


def _part_when(part: dict) -> str:
    m = part.get("machine") or {}
    if m:
        return f"{m.get('time_utc', '?')} UTC, commit {m.get('git_head', '?')}"
    return f"{part.get('timestamp_utc', '?')}"


def write_table(doc: dict, path) -> None:
    """results.md from a results document (also ``--render``)."""
    merged = doc.get("merged_from_earlier_run")
    note = ""
    if merged:
        note = (" Kept from the earlier run (time and commit as each part recorded them): "
                + "; ".join(f"{p} {_part_when(doc[p])}" for p in merged if p in doc) + ".")
    md = (f"# Benchmark results\n\nCommand: `{doc['command']}` (from the repository root, "
          f"project venv). Machine: {doc['machine_start'].get('cpus')} CPUs "
          f"({doc['machine_start'].get('cpu', '?')}), shared: load average "
          f"{doc['machine_start'].get('loadavg')} at the start, "
          f"{doc['machine_end'].get('loadavg')} at the end. Run {doc['machine_start']['time_utc']}"
          f" UTC, {doc['elapsed_s'] / 60:.1f} min, code at commit "
          f"{doc['machine_start'].get('git_head', '?')} (at the end: "
          f"{doc['machine_end'].get('git_head', '?')}).{note}\n\n" + table(doc))
    Path(path).write_text(md)
    print(md)


if __name__ == "__main__":
    raise SystemExit(main())
