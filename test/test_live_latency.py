"""The live latency bench places outputs on the simulator's frames exactly (bench/live_probe.py
match_sim_frames, bench/bench_latency.py latencies): never a negative compute + transport, also
when the simulator's timer runs late and the live source's grid numbers frames ahead."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))

import bench_latency as BL  # noqa: E402
import live_probe as LP  # noqa: E402


def _synthetic(n=300, S=4, ahead_from=100, ahead=5, rate=120.0, seed=3):
    """Simulator frames, their first-pose stamps and publication times; a source whose grid
    index runs ``ahead`` frames ahead of the simulator's from frame ``ahead_from`` (as after a
    late timer), stamping each frame with its grid time; outputs arriving 2 ms after the frame
    that released them."""
    rng = np.random.default_rng(seed)
    prox = np.cumsum(rng.normal(0, 0.01, (n, S, 2)), axis=0)
    dist = prox + 0.4
    period = 1.0 / rate
    pub = 100.0 + np.arange(n) * period
    stamp0 = 5_000_000_000
    pub_stamp = stamp0 + np.round(np.arange(n) * period * 1e9).astype(np.int64)
    grid = np.arange(n) + np.where(np.arange(n) >= ahead_from, ahead, 0)
    gstamp = stamp0 + np.round(grid * period * 1e9).astype(np.int64)
    seg = {int(gstamp[k]): (int(grid[k]), prox[k], dist[k]) for k in range(n)}
    return prox, dist, pub, pub_stamp, grid, gstamp, seg


def _probe(prox, dist, pub, pub_stamp, grid, gstamp, seg, release):
    m = LP.match_sim_frames(seg, prox, dist, pub_stamp)
    recv = {}
    k_of_g = {int(g): k for k, g in enumerate(grid)}
    for k, g in enumerate(grid):
        rel = next((k_of_g[x] for x in range(g + release, g + release + 10) if x in k_of_g),
                   None)
        if rel is not None:
            recv[str(int(gstamp[k]) + 300)] = float(pub[rel] + 0.002)   # stamp within 1 us
    return {"publish_wall": pub.tolist(), "recv": {"joint_loads": recv, "pack_wrench": recv},
            "segment_frames": {str(s): g for s, (g, _p, _d) in seg.items()},
            "segment_sim_frames": {str(s): v for s, v in m["frames"].items()}}, m


def test_match_sim_frames_recovers_the_simulator_frame_when_the_grid_runs_ahead():
    prox, dist, pub, ps, grid, gs, seg = _synthetic()
    m = LP.match_sim_frames(seg, prox, dist, ps)
    assert m["unmatched"] == 0 and m["ambiguous"] == 0
    for k in range(len(grid)):
        assert m["frames"][int(gs[k])] == (int(grid[k]), k)
    # an unseen segment (NaN) still matches on the seen ones; a frame of none matches nothing
    key = int(gs[50])
    g, p, d = seg[key]
    p = p.copy()
    p[1] = np.nan
    m2 = LP.match_sim_frames({key: (g, p, d), 1: (0, p + 1.0, d)}, prox, dist, ps)
    assert m2["frames"][key] == (g, 50) and m2["frames"][1] == (0, -1)
    assert m2["unmatched"] == 1


def test_latencies_compute_transport_never_negative_with_the_grid_ahead():
    prox, dist, pub, ps, grid, gs, seg = _synthetic()
    probe, _m = _probe(prox, dist, pub, ps, grid, gs, seg, release=14)
    lat = BL.latencies(probe, 120.0, 12, 2)
    ct = lat["joint_loads"]["ct_ms"]
    assert ct.size > 200 and np.allclose(ct, 2.0)
    assert np.all(lat["pack_wrench"]["ct_ms"] > -1e-9)       # released earlier than k + 12
    # the old mapping (grid index = simulator frame) gives the negative split this replaced
    old = dict(probe)
    del old["segment_sim_frames"]
    ct_old = BL.latencies(old, 120.0, 12, 2)["joint_loads"]["ct_ms"]
    assert ct_old.min() < -35.0                # 5 frames at 120 Hz, less the 2 ms


def test_live_run_with_a_late_simulator_timer_never_gives_negative_compute_transport(ros,
                                                                                     tmp_path):
    """The real graph (--processes), the simulator in the probe's process with every 40th
    tick of its 240 Hz timer 45 ms late: the source counts camera frames as skipped and its
    grid runs ahead of the simulator's frames, and still every output's compute + transport
    from the frame that released it is >= 0."""
    import os
    from loadcarriage_ros.core.gait import ContactTracker
    dom = int(os.environ.get("ROS_DOMAIN_ID", "42"))
    lf, live, cfg = BL.prepare(tmp_path, 2, 120.0)
    # --processes (as the bench rows that went negative): a node that hangs is killed at the
    # timeout, where the one-process graph would hang the test
    r = BL.one_run("processes", tmp_path, live, dom, "late", start_delay=9.0, tf=False,
                   probe_args=("--late-every", 40, "--late-ms", 45, "--tail", 3,
                               "--hard-end", 30), timeout=150)
    probe = r["probe"]
    assert probe["late_ticks"] >= 5
    # the stream started once the whole graph had announced ready (live_probe --wait-ready),
    # and each analysis node in its own process had loaded its stages' kernels before that
    # (node_main._warm_live_stages)
    assert probe["start"]["ready_s"] is not None and not probe["start"]["timed_out"], \
        probe["start"]
    from loadcarriage_ros.ros.node_main import ANALYSIS_ROLES
    assert all(r["nodes"][n].get("warm_stages_s") for n in ANALYSIS_ROLES), r["nodes"]
    sim = {int(s): v for s, v in probe["segment_sim_frames"].items()}
    assert sim and probe["segment_ambiguous"] == 0
    matched = [(g, k) for g, k in sim.values() if k >= 0]
    assert len(matched) >= 0.9 * len(sim) and len(matched) >= 60
    # the scenario happened: the grid numbers some frames ahead of the simulator's
    print(f"\nlate ticks {probe['late_ticks']}; source: {r['source'].get('assembly_summary')}; "
          f"grid - simulator frame: {sorted(set(g - k for g, k in matched))}; matched "
          f"{len(matched)}/{len(sim)}")
    skipped = (r["source"].get("assembly") or {}).get("skipped_indices", 0)
    assert skipped > 0 or any(g != k for g, k in matched)
    c = ContactTracker(120.0, **cfg.detector_params, **cfg.contact_params).delay_frames
    lat = BL.latencies(probe, 120.0, cfg.lag_frames, c, r["source"].get("frames"))
    old = dict(probe)
    del old["segment_sim_frames"]
    old_lat = BL.latencies(old, 120.0, cfg.lag_frames, c)
    for kind in ("joint_loads", "pack_wrench"):
        ct = lat[kind]["ct_ms"]
        print(f"{kind}: compute + transport min / p50 / p99 {ct.min():.1f} / "
              f"{np.percentile(ct, 50):.1f} / {np.percentile(ct, 99):.1f} ms; old placement "
              f"min / p50 {old_lat[kind]['ct_ms'].min():.1f} / "
              f"{np.percentile(old_lat[kind]['ct_ms'], 50):.1f} ms")
        assert ct.size >= 0.5 * len(matched), kind      # (a loaded machine drops poses)
        assert ct.min() >= 0.0, (kind, ct.min())
