#!/usr/bin/env python3
"""A live 1 kHz mocap stream through the live path: does the graph keep up (no growing backlog)?

    .venv/bin/python bench/bench_live_1khz.py [--out bench/_parts/live_1khz.json] [--seconds 20]

Input: the bundled 60 Hz trial resampled to ``--rate`` (default 1000 Hz; cubic spline, the same
walking), its first gait cycle looped to at least ``--seconds`` s, played in real time by the
mocap simulator in its own process (live_probe.py) as a ``--driver`` publishes it: ``mocap4r2``
(default: one RigidBodies array per camera frame, as mocap4r2_optitrack_driver publishes, i.e.
1 000 messages/s) or ``vrpn`` (one PoseStamped per body and frame, 13 000 messages/s from a
Python simulator). The graph (live source, kinematics, pack, inverse dynamics, energetics,
TF, recorder; the default pipeline config) runs in one process or with --processes.

Backlog of frame k = arrival of its joint loads at the probe - publication of the frame that
releases it (k + lag + confirmation frames): the compute + transport time of bench_latency.py.
A graph that keeps up holds it flat; one that falls behind makes it grow by (its cost per frame
x rate - 1) s per s of stream. Reported: its p50 / p99 / max, its growth (slope of a straight
line through (publication time, backlog), ms per s of stream, and the median of the last 2 s
minus that of the first 2 s after the first 2 s), the frames whose joint loads arrived, and
the throughput the graph reached (frames / time from the first to the last joint loads).
The probe's backlog places outputs on camera frames by the source's frame numbers and the
simulator's publication times; when the simulator itself runs slower than real time (it shares
the 2 cores) the source's time grid and numbering drift from the camera frames, so the verdict
uses the live source's own measure instead: ``answer_latency`` (ros/mocap_node.py), the time
from publishing a frame to its joint loads coming back. Held = that latency flat (growth below
1 ms per s) with a p99 below the algorithmic lag + 100 ms, every processed frame answered, and
fewer than 1 % of the kept camera frames shed.

The live source decimates a stream above ``GraphSpec.max_rate_hz`` (default 125 Hz: 1 kHz is
processed at 125 Hz, every 8th camera frame; ``--max-rate``) and sheds frames (counted) while
its oldest frame has waited for its joint loads longer than the lag plus
``GraphSpec.max_backlog_s``
(``--max-backlog``): processed frames are the source's published segments (numbered at the
processing rate: camera frame = number x decimate), the release is lag + confirmation frames at
the processing rate, and the report gives the camera frames decimated, shed and processed.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

import _util as U
import bench_latency as BL


def backlog(probe: dict, rate: float, release: int, decimate: int = 1) -> dict:
    """Backlog (ms) per frame against the publication time of the releasing frame (s).
    ``release``: frames at the processing rate (camera rate / ``decimate``)."""
    pub = np.array([np.nan if w is None else w for w in probe["publish_wall"]])
    n = len(pub)
    # outputs are placed on camera frames by their stamp (downstream stamps are the segments'
    # to within the ns rounding of the core's seconds): the simulator frame whose poses made
    # the frame (bench_latency.frame_map, live_probe.match_sim_frames), not the source's grid
    # index x decimate, which runs ahead by `decimate` camera frames at every grid index the
    # assembler skipped (older probe files without the match: grid index x decimate)
    grid, g_sorted, k_of = BL.frame_map(probe)
    if "segment_sim_frames" not in probe:
        k_of = k_of * decimate
    seg = sorted((s, int(k_of[np.searchsorted(g_sorted, g)])) for s, g in grid.items())
    seg_ns = np.array([s for s, _ in seg], dtype=np.int64)
    t_rel, ct, arrived = [], [], []
    for key, w in probe["recv"]["joint_loads"].items():
        j = BL.match_stamp(seg_ns, key)
        if j is None:
            continue
        arrived.append(w)                          # an answer to a published frame
        k = seg[j][1]                              # its camera frame
        if not 0 <= k < n:
            continue
        kr = k + release * decimate                # the camera frame that releases it
        if kr < n:
            t_rel.append(pub[kr] - pub[0])
            ct.append((w - pub[kr]) * 1e3)
    order = np.argsort(t_rel)
    t_rel, ct = np.asarray(t_rel)[order], np.asarray(ct)[order]
    out = {"frames": n, "joint_loads_received": len(arrived),
           "segments_published": len(seg), "stream_s": float(pub[-1] - pub[0]),
           "pack_wrench_received": len(probe["recv"].get("pack_wrench", {}))}
    if len(ct) < 10:
        return out
    slope = float(np.polyfit(t_rel, ct, 1)[0])
    first = ct[(t_rel >= 2.0) & (t_rel < 4.0)]
    last = ct[t_rel >= t_rel[-1] - 2.0]
    arrived = np.sort(arrived)
    out.update({
        "backlog_ms": {"p50": U.pct(ct, 50), "p99": U.pct(ct, 99), "max": float(ct.max())},
        "growth_ms_per_s": slope,
        "last_2s_minus_first_2s_ms": (float(np.median(last) - np.median(first))
                                      if first.size and last.size else None),
        "graph_fps": float((len(arrived) - 1) / (arrived[-1] - arrived[0]))
        if len(arrived) > 1 else None,
        "per_second_median_ms": [float(np.median(ct[(t_rel >= s) & (t_rel < s + 1)]))
                                 for s in range(int(t_rel[-1]))
                                 if ((t_rel >= s) & (t_rel < s + 1)).any()],
    })
    out["held"] = bool(len(arrived) >= len(seg) and slope < 1.0
                       and out["backlog_ms"]["p99"] < 100.0)
    if len(arrived) < 0.9 * len(seg):
        # most frames never came through: the slope over the few that did says nothing
        out["growth_ms_per_s"] = None
        out["growth_note"] = ("not computed: fewer than 90 % of the processed frames' joint "
                              "loads arrived")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(U.REPO / "bench" / "_parts" / "live_1khz.json"))
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--driver", default="mocap4r2", choices=("mocap4r2", "vrpn"))
    ap.add_argument("--modes", default="one process",
                    help="comma-separated: 'one process', 'processes' (domain +1)")
    ap.add_argument("--no-tf", action="store_true", help="leave the TF / MarkerArray node out")
    ap.add_argument("--domain", type=int, default=U.DOMAINS["latency"] + 2)
    ap.add_argument("--max-rate", type=float, default=None,
                    help="GraphSpec.max_rate_hz (default: the spec's, 125 Hz; 0: no decimation)")
    ap.add_argument("--callbacks", action="store_true",
                    help="time every callback of the one-process graph (latency_tail.py's "
                         "table: CPU per processed frame)")
    ap.add_argument("--max-backlog", type=float, default=None,
                    help="GraphSpec.max_backlog_s (default: the spec's, 2 s; 0: never shed)")
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="lc_bench_1khz_"))
    t_all = time.monotonic()
    kind = "mocap4r2" if args.driver == "mocap4r2" else "pose_stamped"
    lf, live, cfg = BL.prepare(work, 1, args.rate, kind=kind, seconds=args.seconds)
    from loadcarriage_ros.core.gait import ContactTracker
    from loadcarriage_ros.ros.graph import GraphSpec, live_decimation
    spec_kw = {}
    if args.max_rate is not None:
        spec_kw["max_rate_hz"] = args.max_rate
    if args.max_backlog is not None:
        spec_kw["max_backlog_s"] = args.max_backlog
    decimate = live_decimation(args.rate, spec_kw.get("max_rate_hz",
                                                      GraphSpec(output="").max_rate_hz))
    release = cfg.lag_frames + ContactTracker(args.rate / decimate, **cfg.detector_params,
                                              **cfg.contact_params).delay_frames
    rec = None
    if args.callbacks:
        import latency_tail
        rec = latency_tail.time_callbacks()
    runs = {}
    for i, mode in enumerate(m.strip() for m in args.modes.split(",") if m.strip()):
        r = BL.one_run(mode, work, live, args.domain + i, f"1khz_{i}",
                       start_delay=6.0 if mode == "one process" else 10.0, tf=not args.no_tf,
                       probe_args=("--driver", args.driver, "--hard-end", 600),
                       timeout=60.0 + 40.0 * args.seconds, spec_kw=spec_kw)
        res = backlog(r["probe"], args.rate, release, decimate)
        res["source"] = {k: r["source"].get(k) for k in (
            "frames", "incomplete_frames", "late_samples", "dropped", "received", "decimate",
            "decimated_frames", "shed_frames", "max_backlog_s", "release_frames", "max_seen_in_flight",
            "assembly", "rate_hz", "stream_rate_hz")}
        src = res["source"]
        res["answer_latency"] = r["source"].get("answer_latency")
        al = res["answer_latency"] or {}
        rel_ms = release * decimate / args.rate * 1e3     # the algorithmic lag, ms
        shed = src.get("shed_frames") or 0
        processed = res["segments_published"]
        # held: the source's answer latency (publication -> joint loads back) flat (growth < 1
        # ms per s) with a p99 within the algorithmic lag + 100 ms, every processed frame
        # answered, and fewer than 1 % of the kept camera frames shed
        res["held"] = bool(al and al.get("growth_ms_per_s") is not None
                           and al["growth_ms_per_s"] < 1.0 and al["p99_ms"] < rel_ms + 100.0
                           and res["joint_loads_received"] >= processed
                           and shed < 0.01 * (processed + shed))
        res["held_rule"] = ("source answer latency growth < 1 ms/s, p99 < algorithmic lag "
                            f"({rel_ms:.0f} ms) + 100 ms, every processed frame answered, "
                            "< 1 % of kept frames shed")
        res["camera_frames"] = {"stream": len(lf), "decimate": decimate,
                                "decimated": src.get("decimated_frames"),
                                "shed": src.get("shed_frames"),
                                "processed": res["segments_published"]}
        runs[mode] = res
        if rec is not None:
            import latency_tail
            print(latency_tail.callback_table(rec, max(1, int(processed))), flush=True)
            rec.clear()
        b = res.get("backlog_ms", {})
        print(f"{mode:12s}: {len(lf)} camera frames, decimated 1/{decimate} "
              f"({src.get('decimated_frames')}), shed {src.get('shed_frames')}, processed "
              f"{res['segments_published']}; "
              f"{res['joint_loads_received']}/{res['segments_published']} joint loads, backlog "
              f"p50 {b.get('p50', np.nan):.1f} p99 {b.get('p99', np.nan):.1f} max "
              f"{b.get('max', np.nan):.1f} ms, growth {res.get('growth_ms_per_s') or np.nan:.1f} "
              f"ms/s, graph {res.get('graph_fps') or np.nan:.0f} frames/s; answer latency at the source "
              f"p50 {al.get('p50_ms', np.nan):.1f} p99 {al.get('p99_ms', np.nan):.1f} ms, "
              f"growth {al.get('growth_ms_per_s') or np.nan:.1f} ms/s -> held: "
              f"{res.get('held')}", flush=True)
    doc = {"machine": U.machine(), "rate_hz": args.rate, "driver": args.driver,
           "seconds": args.seconds, "frames": len(lf), "lag_frames": cfg.lag_frames,
           "release_frames": release, "decimate": decimate, "spec": spec_kw,
           "tf": not args.no_tf, "runs": runs}
    return U.finish(args.out, doc, t_all)


if __name__ == "__main__":
    raise SystemExit(main())
