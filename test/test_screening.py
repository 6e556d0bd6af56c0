"""Marker swaps and jumps in raw frames are screened out (counted) before filtering."""

from pathlib import Path

import numpy as np
import pytest

from loadcarriage_ros.core.errors import ConfigError
from loadcarriage_ros.core.kinematics import estimate_rate
from loadcarriage_ros.core.pipeline import StreamingPipeline, load_config, run_batch
from loadcarriage_ros.core.screening import FrameScreen, screen_frames
from loadcarriage_ros.core.types import SegmentFrames

BAG = Path(__file__).resolve().parents[1] / "bags" / "gait2354_walk1"


@pytest.fixture(scope="module")
def frames():
    from loadcarriage_ros.io.bag import read_segment_bag
    return read_segment_bag(BAG)


def _copy(fr):
    return SegmentFrames(t=fr.t, names=fr.names, proximal=fr.proximal.copy(),
                         distal=fr.distal.copy(), floor_y=fr.floor_y)


def test_clean_real_trial_passes_untouched(frames):
    out, scr = screen_frames(frames)
    assert scr.total_rejected == 0
    assert np.array_equal(out.proximal, frames.proximal) and np.array_equal(out.distal,
                                                                            frames.distal)


def test_heel_toe_swap_and_jump_are_rejected_and_repaired(frames):
    bad = _copy(frames)
    f = frames.index("foot_r")
    s = frames.index("shank_l")
    rows = slice(60, 64)
    bad.proximal[rows, f], bad.distal[rows, f] = frames.distal[rows, f], frames.proximal[rows, f]
    bad.distal[90:93, s, 0] += 0.30          # a mislabelled ankle marker, 30 cm off
    out, scr = screen_frames(bad)
    assert scr.rejected[f] >= 4 and scr.rejected[s] == 3
    assert np.isnan(out.proximal[rows, f]).all() and np.isnan(out.distal[90:93, s]).all()
    others = np.ones(len(frames.names), bool)
    others[[f, s]] = False
    assert np.array_equal(out.proximal[:, others], frames.proximal[:, others])
    cfg = load_config(body_mass=72.6)
    clean = run_batch(frames, cfg.with_lag(None), pack_cycle=False)
    fixed = run_batch(bad, cfg.with_lag(None), pack_cycle=False)
    assert fixed.screen.total_rejected == scr.total_rejected and fixed.states.valid.all()
    err = np.abs(fixed.id.ground_force[..., 1] - clean.id.ground_force[..., 1])
    assert np.nanmax(err) < 0.15 * 72.6 * 9.81       # gap-filled, not a 30 cm jump in the ID
    nofix = run_batch(bad, load_config(body_mass=72.6, overrides={
        "screening": {"enabled": False}}).with_lag(None), pack_cycle=False)
    assert np.nanmax(np.abs(nofix.id.ground_force[..., 1] - clean.id.ground_force[..., 1])) > \
        2 * np.nanmax(err)


def test_streaming_screen_equals_batch(frames):
    bad = _copy(frames)
    bad.distal[70:72, frames.index("forearm_r"), 1] -= 0.4
    cfg = load_config(body_mass=72.6)
    b = run_batch(bad, cfg)
    sp = StreamingPipeline(cfg, bad.names, estimate_rate(bad.t), bad.floor_y)
    out = []
    for k in range(len(bad)):
        out += sp.step(bad.t[k], bad.proximal[k], bad.distal[k])
    out += sp.flush()
    assert sp.screen.total_rejected == b.screen.total_rejected == 2
    g = np.array([o.id.ground_force[0] for o in out])
    assert np.nanmax(np.abs(g - b.id.ground_force)) <= 1e-9 * np.nanmax(np.abs(b.id.ground_force))


def test_impossible_screen_parameters_are_refused():
    with pytest.raises(ConfigError, match="max_speed"):
        FrameScreen(3, max_speed=0)
    with pytest.raises(ConfigError, match="screening.max_speed"):
        load_config(body_mass=70, overrides={"screening": {"max_speed": -1}})


def test_batch_screen_makes_the_streaming_decisions_on_random_walks():
    rng = np.random.default_rng(7)
    n, s = 400, 4
    t = np.cumsum(rng.uniform(0.007, 0.009, n))
    p = np.cumsum(rng.normal(0, 0.01, (n, s, 2)), axis=0)
    ang = np.cumsum(rng.normal(0, 0.05, (n, s)), axis=0)
    d = p + 0.4 * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    d[50:53, 1] += 0.5                                   # jumps
    p[200, 2], d[200, 2] = d[200, 2].copy(), p[200, 2].copy()   # a swap
    d[300:303, 3] *= 1.4                                 # a length change
    p[120:124, 0] = np.nan                               # a gap
    fr = SegmentFrames(t=t, names=("head", "trunk", "pelvis", "foot_r"), proximal=p, distal=d)
    out, scr = screen_frames(fr)
    stream = FrameScreen(s)
    for k in range(n):
        sp, sd = stream.step(t[k], p[k], d[k])
        assert np.array_equal(np.isnan(sp), np.isnan(out.proximal[k]))
        assert np.array_equal(sd[~np.isnan(sd)], out.distal[k][~np.isnan(sd)])
    assert np.array_equal(stream.rejected, scr.rejected) and scr.rejected[1:].min() > 0
