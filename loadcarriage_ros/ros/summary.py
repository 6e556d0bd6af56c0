"""The run summary (``summary.json``): what the graph computed, read back from its recording.

Everything in it comes from the recorded messages (so it states what a user can find in the
MCAP), plus the nodes' own counters: per-cycle MEE, peak strap forces, peak ground and joint
forces, message counts per topic (recorded vs published), drops and rejections, timing.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..io.recording import read_recording
from ..io.timebase import core_time
from ..io.topics import NS

T = NS


def _peak(x: np.ndarray) -> float | None:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(x[np.argmax(np.abs(x))]) if x.size else None


def _range(x: np.ndarray) -> list | None:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return [float(x.min()), float(x.max())] if x.size else None


def _window_mask(times: np.ndarray, window) -> np.ndarray:
    if window is None:
        return np.ones(times.shape, bool)
    return (times >= window[0]) & (times <= window[1])


def summarize(output: str | Path, run: dict) -> dict:
    """Build (and write to OUTPUT/summary.json) the summary of a finished run."""
    output = Path(output)
    # the graph's namespace (``--ros-args -r __ns:=/subject1``); topics are recorded under it
    T = (run.get("info", {}).get("namespace") or NS).rstrip("/")
    rec = read_recording(output / "recording")
    s: dict = {"recording": str(output / "recording"), "run": run.get("info", {})}
    cycles = rec.messages.get(f"{T}/energetics", [])
    s["energetics"] = {
        "cycles": [{"cycle": int(c.cycle), "start_s": core_time(c.start),
                    "end_s": core_time(c.end), "mee_total_j": float(c.mee_total),
                    "mee_j": dict(zip(c.joints, map(float, c.mee)))} for c in cycles],
    }
    totals = [float(c.mee_total) for c in cycles if math.isfinite(c.mee_total)]
    if totals:
        s["energetics"]["mee_mean_j"] = float(np.mean(totals))
        s["energetics"]["mee_last_j"] = totals[-1]
    # peaks over the last complete gait cycle (the steady state of a looped replay), and over
    # the whole run (which includes the pack's start-up from rest)
    last = None
    if s["energetics"]["cycles"]:
        c = s["energetics"]["cycles"][-1]
        last = (c["start_s"], c["end_s"])
    s["peaks_over"] = "last complete gait cycle" if last else "whole run"
    s["peaks_window_s"] = list(last) if last else None
    straps = f"{T}/pack/straps"
    if rec.count(straps):
        m = _window_mask(rec.times(straps), last)
        ms = _window_mask(rec.times(f"{T}/pack/state"), last)

        def sc(name):
            return rec.scalar(straps, name)[m]
        s["pack"] = {
            "peak_shoulder_normal_n": _peak(sc("shoulder_normal")),
            "peak_shoulder_tangential_n": _peak(sc("shoulder_tangential")),
            "peak_hip_normal_n": _peak(sc("hip_normal")),
            "peak_hip_tangential_n": _peak(sc("hip_tangential")),
            "resultant_y_range_n": _range(sc("resultant_y")),
            "resultant_x_range_n": _range(sc("resultant_x")),
            "moment_range_nm": _range(sc("resultant_moment")),
            "u_range_m": _range(rec.scalar(f"{T}/pack/state", "u")[ms]),
            "u_rel_range_m": _range(rec.scalar(f"{T}/pack/state", "u_rel")[ms]),
            "sag_m": float(rec.scalar(f"{T}/pack/state", "sag")[-1]),
            "position_mean_m": float(np.mean(rec.scalar(f"{T}/pack/state", "position")[ms])),
            "frames_out_of_travel": int(np.count_nonzero(
                rec.scalar(f"{T}/pack/state", "travel_flags").astype(int) & 1)),
            "frames_tensile": int(np.count_nonzero(
                rec.scalar(f"{T}/pack/state", "travel_flags").astype(int) & 2)),
            "whole_run_resultant_y_range_n": _range(rec.scalar(straps, "resultant_y")),
        }
    ground = {}
    for foot in ("right", "left"):
        topic = f"{T}/ground/{foot}"
        if rec.count(topic):
            m = _window_mask(rec.times(topic), last)
            ground[foot] = {"peak_vertical_n": _peak(rec.scalar(topic, "force_y")[m]),
                            "peak_fore_aft_n": _peak(rec.scalar(topic, "force_x")[m])}
    s["ground"] = ground
    jl = f"{T}/joint_loads"
    if rec.count(jl):
        names = rec.names(jl)
        m = _window_mask(rec.times(jl), last)
        fy, fx = rec.vector(jl, "force_y")[m], rec.vector(jl, "force_x")[m]
        mz = rec.vector(jl, "moment")[m]
        s["joints"] = {n: {"peak_force_y_n": _peak(fy[:, j]), "peak_force_x_n": _peak(fx[:, j]),
                           "peak_moment_nm": _peak(mz[:, j])}
                       for j, n in enumerate(names) if n.startswith(("hip", "knee", "ankle"))}
    nodes = run.get("nodes", {})
    published: dict[str, int] = {}
    for rep in nodes.values():
        for topic, n in rep.get("published", {}).items():
            published[topic] = published.get(topic, 0) + int(n)
    counts = rec.counts()
    s["messages"] = {t: {"published": n, "recorded": counts.get(t, 0)}
                     for t, n in sorted(published.items())}
    s["complete"] = all(v["recorded"] == v["published"] for v in s["messages"].values())
    s["dropped"] = {name: rep.get("dropped", {}) for name, rep in nodes.items()
                    if rep.get("dropped")}
    s["rejected_frames"] = {name: rep.get("rejected", 0) for name, rep in nodes.items()
                            if rep.get("rejected")}
    s["nodes"] = nodes
    src = nodes.get("source", {})
    if "decimate" in src:
        # live: the camera frames processed, decimated (integer factor) and shed (analysis behind)
        s["live_source"] = {k: src.get(k) for k in (
            "stream_rate_hz", "rate_hz", "decimate", "decimated_frames", "shed_frames",
            "max_backlog_s", "release_frames", "max_seen_in_flight", "answer_latency", "frames")}
    info = s["run"]
    frames = rec.count(f"{T}/segments")
    if info.get("wall_s"):
        dur = frames / info.get("rate_hz", 1.0)
        info["frames_per_s"] = frames / info["wall_s"]
        info["realtime_factor"] = dur / info["wall_s"]
    s["valid_frames"] = _valid_frames(rec, T)
    s["frames_in"] = frames
    if not s["valid_frames"]:
        s["no_valid_frames"] = no_valid_frames_reason(frames, nodes)
    (output / "summary.json").write_text(json.dumps(s, indent=1, default=str))
    return s


def _valid_frames(rec, ns: str = T) -> int:
    """Frames with finite joint loads (the inverse dynamics' output) in the recording of a graph
    under namespace ``ns``."""
    jl = f"{ns}/joint_loads"
    if not rec.count(jl):
        return 0
    m = rec.vector(jl, "moment")
    return int(np.sum(np.all(np.isfinite(m), axis=1))) if m.size else 0


def no_valid_frames_reason(frames_in: int, nodes: dict) -> str:
    """One line: why a run produced no valid frame (for the printout and summary.json)."""
    src = nodes.get("source", {})
    parts = []
    if src.get("assembly_summary"):
        parts.append(f"frame assembly: {src['assembly_summary']}")
    elif src.get("frames") is not None:
        parts.append(f"{src.get('frames')} frames from the source")
    if src.get("bodies_never_seen"):
        parts.append("no sample ever of " + ", ".join(src["bodies_never_seen"])
                     + ": check those topics / body names against the driver's")
    if not frames_in:
        parts.append("no frame reached the graph (no poses on the configured topics? check "
                     "`type`, the topics / body names and the ROS_DOMAIN_ID of the driver)")
    kin = nodes.get("kinematics", {}).get("kinematics", {})
    if kin:
        bad = {k: v for k, v in kin.items() if v and k not in ("frames",)}
        if bad:
            parts.append(f"kinematics: {bad}")
    rej = {n: r.get("rejected") for n, r in nodes.items() if r.get("rejected")}
    if rej:
        parts.append(f"rejected frames: {rej}")
    return f"no valid frames: {frames_in} frames in, 0 with joint loads; " + "; ".join(parts)
