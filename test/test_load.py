"""Load: a long 1 kHz stream and bursts through the streaming core stay bounded in memory and
in per-frame cost (no structure grows with the length of the stream)."""

import numpy as np
import pytest

from loadcarriage_ros.core.pipeline import StreamingPipeline, load_config, loop_frames
from loadcarriage_ros.core.types import SegmentFrames
from pathlib import Path

BAG = Path(__file__).resolve().parents[1] / "bags" / "gait2354_walk1"


def _resampled(rate_hz: float, cycles: int) -> SegmentFrames:
    from scipy.interpolate import CubicSpline
    from loadcarriage_ros.io.bag import read_segment_bag
    fr = loop_frames(read_segment_bag(BAG), 36, 110, cycles)
    t = np.arange(fr.t[0], fr.t[-1], 1.0 / rate_hz)
    return SegmentFrames(t=t, names=fr.names, proximal=CubicSpline(fr.t, fr.proximal)(t),
                         distal=CubicSpline(fr.t, fr.distal)(t), floor_y=fr.floor_y)


def _sizes(sp: StreamingPipeline) -> dict:
    return {"kin_frames": len(sp.kin._frames), "held": len(sp._held),
            "events": len(sp.contact.events), "contact_times": len(sp.contact._times),
            "mee_samples": len(sp.mee._t), "pack_history": len(sp.pack._t)}


def test_a_long_1khz_stream_keeps_every_buffer_bounded():
    fr = _resampled(1000.0, 14)                 # 17 s of 1 kHz frames, 17 000 frames
    cfg = load_config(body_mass=72.6, overrides={"kinematics": {"lag_frames": 200}})
    sp = StreamingPipeline(cfg, fr.names, 1000.0, fr.floor_y)
    seen = []
    n_out = 0
    for k in range(len(fr)):
        n_out += len(sp.step(fr.t[k], fr.proximal[k], fr.distal[k]))
        if k in (11000, 13500, 16500):
            seen.append(_sizes(sp))
    # after the longest time window (MEE history, 10 s) has filled, nothing may grow further
    for key in seen[0]:
        assert seen[-1][key] <= max(seen[0][key], 1) * 1.05 + 64, (key, seen)
    assert sp.mee._t and len(sp.mee._t) < 1000 * sp.mee.history * 1.2
    assert n_out >= len(fr) - 300
    assert len(sp.completed) >= 10


def test_bursts_and_stalls_in_the_stream_are_absorbed():
    """Frames arriving in bursts (stamps regular, arrival irregular) give the same results as a
    steady stream: the core is driven by stamps, not by arrival times."""
    fr = _resampled(120.0, 3)
    cfg = load_config(body_mass=72.6)
    a = StreamingPipeline(cfg, fr.names, 120.0, fr.floor_y)
    steady = [r for k in range(len(fr)) for r in a.step(fr.t[k], fr.proximal[k], fr.distal[k])]
    b = StreamingPipeline(cfg, fr.names, 120.0, fr.floor_y)
    bursty = []
    k = 0
    rng = np.random.default_rng(1)
    while k < len(fr):
        m = int(rng.integers(1, 40))                # 1..40 frames at once
        for j in range(k, min(k + m, len(fr))):
            bursty += b.step(fr.t[j], fr.proximal[j], fr.distal[j])
        k += m
    assert len(steady) == len(bursty)
    g1 = np.array([r.id.ground_force[0] for r in steady])
    g2 = np.array([r.id.ground_force[0] for r in bursty])
    assert np.array_equal(np.isnan(g1), np.isnan(g2)) and np.nanmax(np.abs(g1 - g2)) == 0.0
