#!/usr/bin/env python3
"""Graph replay throughput next to the floor of its transport, measured side by side.

    .venv/bin/python bench/bench_graph.py [--out bench/_parts/graph.json] [--loop 10] [--repeats 3]

The whole graph (ros/graph.py: replay source, kinematics + gait, pack, inverse dynamics,
energetics, MCAP recorder; the Rerun node as a third variant when ros/rerun_node.py exists)
replays the bundled trial's first gait cycle looped ``--loop`` times as fast as it goes
(speed 0), in one process and with ``--processes`` (one process per node). Next to it, in the
same run and alternating with it, the transport floor (floor_chain.py): the same hops, topics,
message types and sizes, executor and QoS with pass-through nodes, publishing as bytes what the
graph publishes as bytes (the per-frame messages: SegmentKinematics, GaitPhase, pack and
inverse-dynamics outputs, /tf, the MarkerArray and the foot wrenches) and as rclpy messages
the rest (gait events, energetics, /clock), and receiving raw what the graph's nodes receive
raw (floor_chain.SUB_RAW_TOPICS: SegmentKinematics and the per-frame flat messages; gait events
and energetics as rclpy messages). Then what the floor is made of (``floor_breakdown``): the
one-process floor without the TF / markers node, with every topic published as CDR bytes, and
receiving only SegmentKinematics raw (the floor before the graph read its small inputs raw).

Throughput = frames / streaming time, the streaming time running from the source's first
/segments publish to the inverse-dynamics node's last /joint_loads publish (timing_shim.py wraps
GraphNode.send; for --processes it is each node's command prefix); start-up, discovery and the
end-of-stream hand-shake are reported separately as ``wall_s``. Real time = 120 frames/s (the
bag is 60 Hz; the targets are stated for 120 Hz input, so frames/s are counted against 120).
Targets: graph >= 50 % of the floor, >= 10x real time (1200 frames/s).
"""

from __future__ import annotations

import argparse
import json
import pickle
import shutil
import sys
import tempfile
import time
from pathlib import Path

import _util as U
import floor_chain as F
import timing_shim

T_SEG = "/loadcarriage/segments"
T_JL = "/loadcarriage/joint_loads"
SHIM = Path(__file__).resolve().parent / "timing_shim.py"


def rerun_available() -> bool:
    try:
        import loadcarriage_ros.ros.rerun_node  # noqa: F401
        return True
    except Exception:       # noqa: BLE001 - absent or broken: measured without it
        return False


def graph_run(mode: str, loop: int, out: Path, domain: int, rerun: bool = False) -> dict:
    from loadcarriage_ros.ros.graph import NODE_NAMES, GraphSpec, run_in_process, run_processes
    if out.exists():
        shutil.rmtree(out)
    spec = GraphSpec(output=str(out), bag=str(U.BAG), loop=loop, speed=0.0,
                     pack_mass=U.PACK_MASS, domain_id=domain, rerun=rerun)
    record: dict = {}
    t0 = time.monotonic()
    if mode == "one process":
        timing_shim.install(record)
        res = run_in_process(spec, timeout=600)
    else:
        tdir = out / "timing"
        tdir.mkdir(parents=True)
        spec.node_prefix = {n: [sys.executable, str(SHIM)] for n in NODE_NAMES}
        spec.node_env = {"LC_BENCH_TIMING_DIR": str(tdir)}
        res = run_processes(spec, timeout=600)
        for f in tdir.glob("*.json"):
            record.update(json.loads(f.read_text()))
    wall = time.monotonic() - t0
    n = int(res["info"]["frames"])
    first = record["source"][T_SEG][0]
    last, count = record["inverse_dynamics"][T_JL][1], record["inverse_dynamics"][T_JL][2]
    dropped = sum(sum(v.get("dropped", {}).values()) for v in res["nodes"].values()
                  if isinstance(v.get("dropped"), dict))
    return {"frames": n, "stream_s": last - first, "fps": n / (last - first), "wall_s": wall,
            "complete": count == n and not res["info"].get("interrupted"), "dropped": dropped}


def floor_run(mode: str, data: dict, data_path: Path, domain: int, work: Path) -> dict:
    t0 = time.monotonic()
    if mode == "one process":
        r = F.run_in_process(data, domain)
    else:
        r = F.run_processes(data_path, data["n"], domain, work)
    r["wall_s"] = time.monotonic() - t0
    r["fps"] = r["frames"] / r["stream_s"]
    return r


def floor_variants(data: dict) -> dict[str, dict]:
    """The one-process floor as the graph runs (SegmentKinematics as bytes), without the TF /
    markers node, and with every topic published as CDR bytes and received raw."""
    all_raw = tuple(t for t in F.TOPICS if t != "/clock")
    out = {"floor (as the graph)": data}
    if data.get("viz"):
        out["floor without TF / markers node"] = dict(data, viz=False)
    raw = {"pub_raw_topics": all_raw, "sub_raw_topics": all_raw}
    out["floor, every topic as CDR bytes"] = dict(data, **raw)
    if data.get("viz"):
        out["floor without TF / markers, CDR bytes"] = dict(data, viz=False, **raw)
    # what the floor was before the graph received its small messages as bytes (s4-graph)
    out["floor, receiving only SegmentKinematics raw"] = dict(data, sub_raw_topics=F.RAW_TOPICS)
    # what the floor was before the graph published its small messages as bytes
    out["floor, only SegmentKinematics as bytes"] = dict(data, pub_raw_topics=F.RAW_TOPICS,
                                                         sub_raw_topics=F.RAW_TOPICS)
    return out


def floor_breakdown(data: dict, domain: int, work: Path, repeats: int) -> dict:
    """What the floor is made of: its variants (floor_variants) alternated, one process."""
    variants = floor_variants(data)
    runs: dict[str, list] = {k: [] for k in variants}
    for rep in range(repeats):
        keys = list(variants) if rep % 2 == 0 else list(reversed(variants))
        for key in keys:
            r = floor_run("one process", variants[key], work / "floor.pkl", domain, work)
            runs[key].append(r)
            print(f"{key:40s} {r['fps']:7.0f} frames/s", flush=True)
    return {k: {"fps_median": U.median(r["fps"] for r in rs), "fps": [r["fps"] for r in rs],
                "complete": all(r["complete"] for r in rs)} for k, rs in runs.items()}


def graph_profile(loop: int, out: Path, domain: int) -> list:
    from loadcarriage_ros.ros.graph import GraphSpec, run_in_process
    spec = GraphSpec(output=str(out), bag=str(U.BAG), loop=loop, speed=0.0,
                     pack_mass=U.PACK_MASS, domain_id=domain)
    return U.profile_top(lambda: run_in_process(spec, timeout=600), n=15)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(U.REPO / "bench" / "_parts" / "graph.json"))
    ap.add_argument("--loop", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--profile-loop", type=int, default=8)
    ap.add_argument("--domain", type=int, default=U.DOMAINS["graph"])
    ap.add_argument("--no-breakdown", dest="breakdown", action="store_false",
                    help="leave out the one-process floor's variants (without the TF / "
                    "markers node, every topic as CDR bytes: what the floor is made of)")
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="lc_bench_graph_"))
    d_graph, d_floor, d_rerun = args.domain, args.domain + 1, args.domain + 2
    t_all = time.monotonic()
    try:
        # a first graph run: warms up, and its recording gives the floor its exact messages
        warm = graph_run("one process", args.loop, work / "warm", d_graph)
        data = F.prepare(work / "warm" / "recording")
        if data["n"] != warm["frames"]:
            raise RuntimeError("the warm-up recording is incomplete")
        data_path = work / "floor.pkl"
        data_path.write_bytes(pickle.dumps(data))
        variants = [("graph", "one process"), ("floor", "one process"),
                    ("graph", "processes"), ("floor", "processes")]
        with_rerun = rerun_available()
        if with_rerun:
            variants.append(("graph+rerun", "one process"))
        runs: dict[str, list] = {f"{s} / {m}": [] for s, m in variants}
        for rep in range(args.repeats):
            order = variants if rep % 2 == 0 else [variants[i ^ 1] if i < 4 else variants[i]
                                                   for i in range(len(variants))]
            for side, mode in order:
                if side == "floor":
                    r = floor_run(mode, data, data_path, d_floor, work)
                else:
                    r = graph_run(mode, args.loop, work / f"g_{rep}_{mode[0]}",
                                  d_rerun if side == "graph+rerun" else d_graph,
                                  rerun=side == "graph+rerun")
                runs[f"{side} / {mode}"].append(r)
                print(f"{side:12s} {mode:12s} {r['frames']} frames: {r['fps']:7.0f} frames/s "
                      f"(stream {r['stream_s']:.2f} s, wall {r['wall_s']:.1f} s"
                      f"{'' if r['complete'] else ', INCOMPLETE'})", flush=True)
        summary = {}
        for key, rs in runs.items():
            summary[key] = {"fps_median": U.median(r["fps"] for r in rs),
                            "fps": [r["fps"] for r in rs],
                            "wall_s_median": U.median(r["wall_s"] for r in rs),
                            "complete": all(r["complete"] for r in rs),
                            "frames": rs[0]["frames"]}
            summary[key]["realtime_x_120hz"] = summary[key]["fps_median"] / U.REALTIME_HZ
        ratios = {}
        for mode in ("one process", "processes"):
            g, f = runs[f"graph / {mode}"], runs[f"floor / {mode}"]
            ratios[mode] = {"graph_to_floor": summary[f"graph / {mode}"]["fps_median"]
                            / summary[f"floor / {mode}"]["fps_median"],
                            "per_repeat": [a["fps"] / b["fps"] for a, b in zip(g, f)]}
        if with_rerun:
            ratios["rerun cost"] = {"graph+rerun_to_graph": summary["graph+rerun / one process"]
                                    ["fps_median"] / summary["graph / one process"]["fps_median"]}
        doc = {"machine": U.machine(), "loop": args.loop, "repeats": args.repeats,
               "rerun_node": with_rerun, "summary": summary, "ratios": ratios,
               "runs": runs, "warmup": warm}
        if args.breakdown:
            doc["floor_breakdown"] = floor_breakdown(data, d_floor, work, args.repeats)
        if summary["graph / one process"]["fps_median"] < 0.5 * summary["floor / one process"][
                "fps_median"] or summary["graph / one process"]["fps_median"] < 1200:
            doc["profile_one_process"] = {"loop": args.profile_loop, **graph_profile(
                args.profile_loop, work / "profile", d_graph)}
        doc["elapsed_s"] = time.monotonic() - t_all
        U.write_json(args.out, doc)
        print(f"wrote {args.out} ({doc['elapsed_s']:.0f} s)")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
