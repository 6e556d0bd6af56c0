#!/usr/bin/env python3
"""Live latency at 120 Hz through the mocap simulator: from a pose's publication to the joint
loads and to the pack wrench of that frame.

    .venv/bin/python bench/bench_latency.py [--out bench/_parts/latency.json] [--cycles 8]

Input: the bundled 60 Hz trial resampled to 120 Hz (cubic spline; the same walking, not a time
stretch), its first gait cycle looped ``--cycles`` times, played by the mocap simulator at real
time (speed 1) in its own process (live_probe.py) with a live config of rate_hz 120. The graph
(live source, kinematics, pack, inverse dynamics, energetics, recorder) runs in one process and
with --processes, alternating, ``--repeats`` each; the probe in the simulator's process receives
/loadcarriage/joint_loads and /loadcarriage/pack/wrench.

Split of the latency of frame k:
  * algorithmic lag: the joint loads of frame k can only be computed once frame
    k + L + c has arrived (L = kinematics.lag_frames, c = gait.confirm_frames: the contact state
    waits for the gait-event confirmation; c = 0 with gait.predict_frames > 0), the pack wrench once frame k + L has arrived;
    nominally (L + c) / rate and L / rate;
  * compute + transport = arrival of frame k's output - publication of the first pose of the
    frame that released it (k + L + c or k + L), i.e. the mocap -> source -> kinematics -> pack -> inverse dynamics
    -> probe path and all the computation on it. Target p99 <= 5 ms.
Frames are the simulator's: an output is placed by its stamp on the source's grid index and by
that frame's endpoints on the simulator frame it came from (live_probe.py, ``latencies``), and
the releasing frame is the simulator frame of grid index + L + c (+ L): exact even when the
simulator's timer runs late and the source's grid numbers frames ahead of the simulator's
(which made compute + transport negative before, p50 -46 ms with --processes).
total = arrival - publication of frame k's first pose. The last L + c frames (released by the
end-of-stream flush, not by a frame) are left out.
Peers: OpenSimRT ~30 ms for real-time inverse dynamics, RTOSIM < 31.5 ms; gait biofeedback
wants < 75 ms in total.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

import _util as U
from loadcarriage_ros.commands.run import section_key_value, set_overrides

PROBE = Path(__file__).resolve().parent / "live_probe.py"


def prepare(work: Path, cycles: int, rate: float, overrides: dict | None = None,
            kind: str = "pose_stamped", seconds: float | None = None):
    """The looped, resampled trial as frames.npz and its live config (``kind``: the driver's
    message layout; ``seconds``: loop at least this long instead of ``cycles`` cycles)."""
    from loadcarriage_ros.core.pipeline import loop_frames
    from loadcarriage_ros.io.mocap import config_for_bag
    cfg = U.config(**(overrides or {}))
    f = U.resample(U.load_bag(), rate)
    i0, i1 = U.cycle_rows(f, cfg)
    if seconds is not None:
        cycles = max(1, int(np.ceil(seconds * rate / (i1 - i0))))
    lf = loop_frames(f, i0, i1, cycles)
    np.savez(work / "frames.npz", t=lf.t, names=np.array(lf.names), proximal=lf.proximal,
             distal=lf.distal, floor_y=lf.floor_y)
    live = work / "live120.yaml"
    live.write_text(yaml.safe_dump(config_for_bag(lf, rate_hz=rate, body_mass=U.BODY_MASS,
                                                  idle_end_s=1.0, kind=kind)))
    return lf, live, cfg


def one_run(mode: str, work: Path, live: Path, domain: int, tag: str, start_delay: float,
            with_rerun: bool = False, overrides: dict | None = None, tf: bool = True,
            probe_args: tuple = (), timeout: float = 300, spec_kw: dict | None = None) -> dict:
    from loadcarriage_ros.ros.graph import GraphSpec, run_in_process, run_processes
    from loadcarriage_ros.io.topics import graph_roles
    out = work / f"probe_{tag}.json"
    # the stream starts once every node that announces readiness has (all but the source)
    roles = [r for r in graph_roles(True, tf=tf, rerun=with_rerun) if r not in ("source", "rerun")]
    probe = subprocess.Popen([sys.executable, str(PROBE), str(work / "frames.npz"), str(live),
                              str(domain), str(out), "--start-delay", str(start_delay),
                              "--wait-ready", ",".join(roles), *map(str, probe_args)],
                             stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        spec = GraphSpec(output=str(work / f"out_{tag}"), live=str(live), pack_mass=U.PACK_MASS,
                         domain_id=domain, rerun=with_rerun, overrides=dict(overrides or {}),
                         tf=tf, **dict(spec_kw or {}))
        res = (run_in_process if mode == "one process" else run_processes)(spec,
                                                                          timeout=timeout)
        _o, err = probe.communicate(timeout=max(120, timeout))
    finally:
        if probe.poll() is None:
            probe.kill()
    if probe.returncode != 0:
        raise RuntimeError(f"live probe failed: {err[-2000:]}")
    return {"probe": json.loads(out.read_text()), "source": res["nodes"]["source"],
            "nodes": res["nodes"]}


def frame_map(probe: dict) -> tuple[dict, np.ndarray, np.ndarray]:
    """(stamp key -> grid index, sorted grid indices, their simulator frames) of the raw segments
    frames the probe matched to a simulator frame by their endpoints
    (live_probe.match_sim_frames: exact, whatever the grid did). A probe output without that
    match (older probes) falls back to grid index = simulator frame."""
    if "segment_sim_frames" in probe:
        items = {int(s): (int(g), int(k)) for s, (g, k) in probe["segment_sim_frames"].items()}
    else:
        items = {int(s): (int(g), int(g)) for s, g in probe.get("segment_frames", {}).items()}
    grid = {s: g for s, (g, _k) in items.items()}
    pairs = sorted({g: k for g, k in items.values()}.items())
    return (grid, np.array([g for g, _ in pairs], dtype=np.int64),
            np.array([k for _, k in pairs], dtype=np.int64))


def match_stamp(seg_ns: np.ndarray, key) -> int | None:
    """Index in ``seg_ns`` (sorted raw segments stamps, ns) of the frame an output with stamp
    ``key`` belongs to: the nearest stamp, within 1 us (downstream stamps are the segments'
    to within the ns rounding of the core's seconds); None when there is none."""
    key = int(key)
    i = int(np.searchsorted(seg_ns, key))
    cand = [j for j in (i - 1, i) if 0 <= j < len(seg_ns)]
    if not cand:
        return None
    j = min(cand, key=lambda j: abs(int(seg_ns[j]) - key))
    return j if abs(int(seg_ns[j]) - key) <= 1000 else None


def latencies(probe: dict, rate: float, L: int, c: int,
              source_frames: int | None = None) -> dict:
    """Total and compute + transport latency of every output (module docstring). An output's
    stamp is its raw segments frame's (the source's grid time: downstream stamps are the same
    time to within the ns rounding of the core's seconds, so within 1 us), which gives its grid
    index g and, by the frame's endpoints, the simulator frame k it came from (``frame_map``);
    it was released by the first grid index at or after g + release (a dropped grid index is
    filled by the kinematics when the next frame arrives), whose simulator frame k_r is the one
    whose publication starts the compute + transport. When the probe saw fewer raw segments
    frames than the source published (``source_frames``: one lost on the way would make a later
    one look like the releaser), only outputs whose grid index + release was itself seen
    count."""
    pub = np.array([np.nan if w is None else w for w in probe["publish_wall"]])
    n = len(pub)
    out = {}
    grid, g_sorted, k_of = frame_map(probe)
    seg_ns = np.array(sorted(grid), dtype=np.int64)
    exact = source_frames is not None and len(grid) < int(source_frames)
    for kind, release in (("joint_loads", L + c), ("pack_wrench", L)):
        total, ct, seen, unmapped = [], [], 0, 0
        for key, w in probe["recv"][kind].items():
            j = match_stamp(seg_ns, key)
            if j is None:
                unmapped += 1
                continue
            g = grid[int(seg_ns[j])]
            a = int(np.searchsorted(g_sorted, g))
            k = int(k_of[a]) if a < len(g_sorted) and g_sorted[a] == g else -1
            if not (0 <= k < n):
                unmapped += 1
                continue
            seen += 1
            r = int(np.searchsorted(g_sorted, g + release))
            # released by a frame (not by the end-of-stream flush), itself placed
            if r < len(g_sorted) and 0 <= k_of[r] < n and \
                    not (exact and g_sorted[r] != g + release):
                total.append(w - pub[k])
                ct.append(w - pub[k_of[r]])
        ct = np.array(ct) * 1e3
        # backlog: does compute + transport grow through the run (the graph not keeping up)?
        half = len(ct) // 2
        growth = float(np.median(ct[half:]) - np.median(ct[:half])) if half > 10 else np.nan
        out[kind] = {"total_ms": np.array(total) * 1e3, "ct_ms": ct, "received": seen,
                     "unmapped": unmapped, "frames": n, "ct_growth_ms": growth}
    return out


def stats(x) -> dict:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if not x.size:
        return {"n": 0}
    return {"n": int(x.size), "p50": U.pct(x, 50), "p99": U.pct(x, 99), "max": float(x.max()),
            "min": float(x.min())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(U.REPO / "bench" / "_parts" / "latency.json"))
    ap.add_argument("--cycles", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--rate", type=float, default=U.REALTIME_HZ)
    ap.add_argument("--domain", type=int, default=U.DOMAINS["latency"])
    ap.add_argument("--set", type=section_key_value, action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="pipeline override for the graph, e.g. kinematics.estimator=predictive "
                         "--set kinematics.lag_frames=6 (the biofeedback configuration)")
    ap.add_argument("--no-tf", action="store_true",
                    help="leave the TF / MarkerArray node out (as `run --no-tf`)")
    ap.add_argument("--late-every", type=int, default=0,
                    help="make every N-th tick of the simulator's timer late (live_probe.py)")
    ap.add_argument("--late-ms", type=float, default=0.0, help="how late, ms")
    ap.add_argument("--trace", action="store_true",
                    help="the probe records the simulator's ticks and its process's gc passes "
                         "(live_probe.py --trace; for latency_split.py)")
    ap.add_argument("--modes", default="one process,processes",
                    help="comma-separated: 'one process', 'processes' (domain +1)")
    args = ap.parse_args(argv)
    overrides = set_overrides(args.set)
    work = Path(tempfile.mkdtemp(prefix="lc_bench_latency_"))
    t_all = time.monotonic()
    lf, live, cfg = prepare(work, args.cycles, args.rate, overrides)
    from loadcarriage_ros.core.gait import ContactTracker
    # frames the contact waits for: confirm_frames, or 0 with predicted events
    L = cfg.lag_frames
    c = ContactTracker(args.rate, **cfg.detector_params, **cfg.contact_params).delay_frames
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    pooled = {m: {"joint_loads": {"total_ms": [], "ct_ms": []},
                  "pack_wrench": {"total_ms": [], "ct_ms": []}} for m in modes}
    runs = []
    for rep in range(args.repeats):
        for j, mode in enumerate(modes if rep % 2 == 0 else modes[::-1]):
            tag = f"{rep}_{j}"
            r = one_run(mode, work, live, args.domain + (0 if mode == "one process" else 1), tag,
                        start_delay=5.0 if mode == "one process" else 9.0,
                        overrides=overrides, tf=not args.no_tf,
                        probe_args=("--late-every", args.late_every, "--late-ms", args.late_ms,
                                    *(("--trace",) if args.trace else ())))
            src = r["source"]
            lat = latencies(r["probe"], args.rate, L, c, src.get("frames"))
            info = {"mode": mode, "frames": len(lf), "source_frames": src.get("frames"),
                    "incomplete_frames": src.get("incomplete_frames"),
                    "late_samples": src.get("late_samples"),
                    "assembly": src.get("assembly_summary"),
                    "probe_segments": len(r["probe"].get("segment_frames", {})),
                    "segments_unmatched": r["probe"].get("segment_unmatched"),
                    "segments_ambiguous": r["probe"].get("segment_ambiguous")}
            for kind in ("joint_loads", "pack_wrench"):
                for part in ("total_ms", "ct_ms"):
                    pooled[mode][kind][part].extend(lat[kind][part].tolist())
                info[kind] = {"received": lat[kind]["received"],
                              "unmapped": lat[kind]["unmapped"],
                              "ct_growth_second_half_ms": lat[kind]["ct_growth_ms"],
                              "compute_transport_ms": stats(lat[kind]["ct_ms"]),
                              "total_ms": stats(lat[kind]["total_ms"])}
            runs.append(info)
            # a run that missed outputs (e.g. a graph still compiling when the stream started)
            # is kept in the pooled figures only for what it answered, and said
            info["answered_all"] = info["joint_loads"]["received"] == len(lf)
            jl = info["joint_loads"]["compute_transport_ms"]
            if not info["answered_all"]:
                print(f"{mode:12s}: run {tag} answered only {info['joint_loads']['received']} "
                      f"of {len(lf)} frames", flush=True)
            print(f"{mode:12s}: joint loads compute+transport p50 {jl.get('p50', np.nan):.2f} ms "
                  f"p99 {jl.get('p99', np.nan):.2f} ms max {jl.get('max', np.nan):.2f} ms; "
                  f"received {info['joint_loads']['received']}/{len(lf)}", flush=True)
    summary = {}
    for mode in modes:
        summary[mode] = {}
        for kind, release in (("joint_loads", L + c), ("pack_wrench", L)):
            summary[mode][kind] = {
                "algorithmic_lag_ms": release * 1000.0 / args.rate,
                "algorithmic_lag_frames": release,
                "compute_transport_ms": stats(pooled[mode][kind]["ct_ms"]),
                "total_ms": stats(pooled[mode][kind]["total_ms"])}
    doc = {"machine": U.machine(), "rate_hz": args.rate, "lag_frames": L, "confirm_frames": c,
           "estimator": cfg.estimator, "overrides": overrides,
           "frames_per_run": len(lf), "repeats": args.repeats, "summary": summary,
           "runs_incomplete": sum(1 for r in runs if not r["answered_all"]),
           "runs": runs, "peers_ms": {"OpenSimRT inverse dynamics": 30.0, "RTOSIM": 31.5,
                                      "biofeedback total budget": 75.0}}
    return U.finish(args.out, doc, t_all)


if __name__ == "__main__":
    raise SystemExit(main())
