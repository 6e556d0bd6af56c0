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


def _reference_screen(t, p, d, par):
    """The module docstring's rule written plainly (lists, statistics of the kept lengths,
    hypot and the wrapped atan2 difference, no shortcuts): per segment the rejected frames and
    the kept lengths, oldest first."""
    import math
    from collections import deque
    n, s = p.shape[:2]
    rejected = np.zeros((n, s), bool)
    kept = [deque(maxlen=par.history) for _ in range(s)]
    last = [None] * s
    for k in range(n):
        for i in range(s):
            (px, py), (dx, dy) = p[k, i], d[k, i]
            if not np.isfinite([px, py, dx, dy]).all():
                continue
            vx, vy = dx - px, dy - py
            L = math.sqrt(vx * vx + vy * vy)
            bad = False
            if len(kept[i]) >= par.min_history:
                srt = sorted(kept[i])
                m = len(srt) // 2
                ref = srt[m] if len(srt) % 2 else (srt[m - 1] + srt[m]) / 2
                bad = abs(L - ref) > max(par.length_tol_m, par.length_tol_frac * ref)
            if not bad and last[i] is not None:
                t0, qx, qy, ex, ey = last[i]
                reach = par.max_speed * (t[k] - t0)
                bad = math.hypot(px - qx, py - qy) > reach or math.hypot(dx - ex, dy - ey) > reach
                if not bad:
                    turn = math.atan2(vy, vx) - math.atan2(ey - qy, ex - qx)
                    bad = abs((turn + math.pi) % (2 * math.pi) - math.pi) > \
                        par.max_omega * (t[k] - t0)
            if bad:
                rejected[k, i] = True
                continue
            kept[i].append(L)
            last[i] = (t[k], px, py, dx, dy)
    return rejected, [list(q) for q in kept]


@pytest.mark.parametrize("history,min_history", [(31, 5), (7, 3), (4, 4), (1, 1)])
def test_screen_kernel_makes_the_rules_decisions(history, min_history):
    """The compiled screen (_screen_rows / _accept: the sorted ring of lengths updated by
    counting) against the rule written plainly, on random walks with jumps, swaps, length
    changes, gaps and lengths rounded to 1 mm (many equal lengths: ties in the sorted ring):
    the same rejected segment-frames, the same kept lengths, and the kernel's sorted copy is
    the kept lengths sorted."""
    rng = np.random.default_rng(history)
    n, s = 1500, 5
    t = np.cumsum(rng.uniform(0.007, 0.009, n))
    p = np.cumsum(rng.normal(0, 0.01, (n, s, 2)), axis=0)
    ang = np.cumsum(rng.normal(0, 0.05, (n, s)), axis=0)
    length = np.round(0.4 + 0.02 * rng.standard_normal((n, s)), 3)
    length[:, 4] = 0.4                                   # one segment of constant length
    d = p + length[..., None] * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    hit = rng.random((n, s)) < 0.03
    d[hit] += rng.normal(0, 0.3, (int(hit.sum()), 2))    # jumps
    sw = rng.random((n, s)) < 0.01
    p[sw], d[sw] = d[sw].copy(), p[sw].copy()            # swaps
    p[rng.random((n, s)) < 0.02] = np.nan                # unseen
    fr = SegmentFrames(t=t, names=("head", "trunk", "pelvis", "foot_r", "foot_l"), proximal=p,
                       distal=d)
    out, scr = screen_frames(fr, history=history, min_history=min_history)
    ref_rej, ref_kept = _reference_screen(t, p, d, scr.params)
    got_rej = np.isnan(out.proximal[..., 0]) & ~np.isnan(p[..., 0])
    assert ref_rej.sum() > 50
    np.testing.assert_array_equal(got_rej, ref_rej)
    state = scr.state
    for i in range(s):
        assert list(state.segments[i].lengths) == ref_kept[i]
        kept = len(ref_kept[i])
        assert list(scr._srt[i, :kept]) == sorted(ref_kept[i])
