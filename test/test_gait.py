"""Gait events and contact state.

Truths used: synthetic gait with known contact times (a rigid foot that strikes with the heel,
rolls flat, rolls over the toe and swings with continuous velocity; overground and on a
treadmill), the Zeni extrema of those analytic curves computed densely, and the measured force
plates of the gait2354 treadmill trial.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from loadcarriage_ros.core import gait as G
from loadcarriage_ros.core import kinematics as K
from loadcarriage_ros.core.errors import ConfigError, DataError
from loadcarriage_ros.core.types import ContactState, SegmentFrames, SegmentStates

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
NAMES = ("pelvis", "foot_r", "foot_l")
CF = np.array([0.6115, 0.4415, 0.4415])

# ---------------------------------------------------------------- synthetic gait
T, DUTY, V, LF, R = 1.1, 0.62, 1.2, 0.2, 0.03     # cycle s, stance share, speed, foot, height
PHI_HS, PHI_TO, FLAT, HEEL_OFF = 0.35, 0.6, 0.10, 0.35
T_HS_R = 0.1


def _ease(u):
    return 0.5 - 0.5 * np.cos(np.pi * u)


def _stance(tau):
    """Heel (x, y) relative to the strike point and foot angle, tau s after heel strike:
    rotation about the heel to foot flat, flat, rotation about the toe tip until toe-off."""
    a, ho, to = FLAT * T, HEEL_OFF * T, DUTY * T
    hx, hy, phi = np.zeros_like(tau), np.zeros_like(tau), np.zeros_like(tau)
    m = tau < a
    phi[m] = PHI_HS * (1 - _ease(tau[m] / a))
    m = tau >= ho
    phi[m] = -PHI_TO * ((tau[m] - ho) / (to - ho)) ** 2
    hx[m] = LF - LF * np.cos(phi[m])
    hy[m] = -LF * np.sin(phi[m])
    return hx, hy, phi


def _herm(p0, p1, v0, v1, d, u):
    return ((2 * u ** 3 - 3 * u ** 2 + 1) * p0 + (u ** 3 - 2 * u ** 2 + u) * d * v0
            + (-2 * u ** 3 + 3 * u ** 2) * p1 + (u ** 3 - u ** 2) * d * v1)


def _foot(t, t_hs0):
    """Heel and toe over t (overground) of a foot striking at t_hs0 + k T, 0.3 m ahead of the
    pelvis; the swing joins toe-off to the next strike with continuous velocity."""
    k = np.floor((t - t_hs0) / T)
    tau = t - (t_hs0 + k * T)
    x0 = V * (t_hs0 + k * T) + 0.3
    hx, hy, phi = _stance(np.minimum(tau, DUTY * T))
    e = 1e-7
    a = _stance(np.array([DUTY * T - e, DUTY * T]))
    v0 = [(c[1] - c[0]) / e for c in a]
    sw = tau > DUTY * T
    d = (1 - DUTY) * T
    u = (tau[sw] - DUTY * T) / d
    hx[sw] = _herm(a[0][1], V * T, v0[0], 0.0, d, u)
    hy[sw] = _herm(a[1][1], 0.0, v0[1], 0.0, d, u) + 0.05 * np.sin(np.pi * u) ** 2
    phi[sw] = _herm(a[2][1], PHI_HS, v0[2], 0.0, d, u)
    heel = np.stack([x0 + hx, R + hy], -1)
    return heel, heel + LF * np.stack([np.cos(phi), np.sin(phi)], -1)


def _points(t, treadmill=False):
    px = V * t + 0.015 * np.sin(4 * np.pi * t / T)
    py = 0.95 + 0.02 * np.cos(4 * np.pi * t / T)
    pp = np.stack([px, py], -1)
    hr, tr = _foot(t, T_HS_R)
    hl, tl = _foot(t, T_HS_R + T / 2)
    prox = np.stack([pp, hr, hl], 1)
    dist = np.stack([pp + [0.02, 0.1], tr, tl], 1)
    if treadmill:      # the belt carries everything backwards at the walking speed
        prox[..., 0] -= V * t[:, None]
        dist[..., 0] -= V * t[:, None]
    return prox, dist


def _true_time(foot, kind, near):
    base = T_HS_R + (0 if foot == "r" else T / 2) + (DUTY * T if kind == "TO" else 0.0)
    return base + round((near - base) / T) * T


def _zeni_ideal(foot, kind, t_true):
    """The extremum the method looks for, on the dense noise-free analytic curves."""
    td = np.linspace(t_true - 0.25, t_true + 0.25, 5001)
    prox, dist = _points(td)
    pel = prox[:, 0, 0] + CF[0] * (dist[:, 0, 0] - prox[:, 0, 0])
    j = 1 if foot == "r" else 2
    if kind == "HS":
        return td[np.argmax(prox[:, j, 0] - pel)]
    return td[np.argmin(dist[:, j, 0] - pel)]


def _states(rate=100.0, dur=5.0, treadmill=False, noise=0.0, lag=None):
    t = np.arange(int(round(dur * rate))) / rate
    prox, dist = _points(t, treadmill)
    if noise:
        rng = np.random.default_rng(5)
        prox = prox + noise * rng.standard_normal(prox.shape)
        dist = dist + noise * rng.standard_normal(dist.shape)
    return K.segment_states(SegmentFrames(t, NAMES, prox, dist), CF, lag=lag)


# ---------------------------------------------------------------- events
@pytest.mark.parametrize("rate", [60.0, 120.0])
@pytest.mark.parametrize("treadmill", [False, True])
def test_synthetic_events_overground_and_treadmill(rate, treadmill):
    st = _states(rate=rate, treadmill=treadmill)
    ev = G.detect_events(st)
    # every contact event after the start-up window (confirmation + prominence history) is found
    expected = sorted((_true_time(f, k, x), f, k) for f in "rl" for k in ("HS", "TO")
                      for x in np.arange(0.0, 5.0, T) if 0.2 < _true_time(f, k, x) < 4.8)
    got = sorted((e.t, e.foot, e.kind) for e in ev)
    assert len(got) == len(expected)
    for (tg, f, k), (tt, fe, ke) in zip(got, expected):
        assert (f, k) == (fe, ke)
        assert abs(tg - _zeni_ideal(f, k, tt)) < 5e-3          # the method's extremum
        assert abs(tg - tt) < 0.05                              # the true contact event
    # Zeni's known biases on this foot model: HS early, TO late (measured -37 ms, +23 ms)
    hs = [tg - tt for (tg, f, k), (tt, _, _) in zip(got, expected) if k == "HS"]
    to = [tg - tt for (tg, f, k), (tt, _, _) in zip(got, expected) if k == "TO"]
    assert max(hs) < 0 < min(to)
    # events alternate per foot and carry the frame they were found at
    for f in "rl":
        kinds = [e.kind for e in ev if e.foot == f]
        assert all(a != b for a, b in zip(kinds, kinds[1:]))
    for e in ev:
        assert abs(st.t[e.frame] - e.t) <= 0.5 / rate + 1e-9


def test_treadmill_and_overground_give_the_same_events():
    a = G.detect_events(_states(treadmill=False))
    b = G.detect_events(_states(treadmill=True))
    assert [(e.foot, e.kind, e.frame) for e in a] == [(e.foot, e.kind, e.frame) for e in b]
    assert max(abs(x.t - y.t) for x, y in zip(a, b)) < 1e-3


def test_noise_does_not_add_events():
    clean = G.detect_events(_states(rate=120.0))
    noisy = G.detect_events(_states(rate=120.0, noise=2e-3))
    assert [(e.foot, e.kind) for e in noisy] == [(e.foot, e.kind) for e in clean]
    assert max(abs(x.t - y.t) for x, y in zip(clean, noisy)) < 0.01


def test_invalid_frames_do_not_create_events():
    """A hole of invalid frames (200-259 at 100 Hz): no event needs a frame from it, the others
    are the events of the complete data (the HS/TO alternation restarts after the hole)."""
    st = _states()
    st.valid[200:260] = False
    ev = [(e.foot, e.kind, e.frame) for e in G.detect_events(st)]
    ref = [(e.foot, e.kind, e.frame) for e in G.detect_events(_states())]
    w = 2
    assert not any(200 - w <= fr < 260 + w for _, _, fr in ev)
    outside = [x for x in ref if not 200 - w <= x[2] < 260 + w]
    assert ev == outside
    assert len(ref) - len(ev) == 2


# ---------------------------------------------------------------- contact state
def test_hindsight_contact_state():
    st = _states()
    ev = G.detect_events(st)
    c = G.contact_state(ev, st.t)
    for f in range(2):
        foot = "rl"[f]
        for k in range(len(st)):
            tt = st.t[k]
            past = [e for e in ev if e.foot == foot and e.t <= tt]
            if past:
                assert c.stance[k, f] == (past[-1].kind == "HS")
    for t_hs, t_to, lead in G.double_supports(ev):
        inside = (st.t >= t_hs) & (st.t < t_to)
        assert inside.any()
        assert c.stance[inside].all() and (c.leading[inside] == lead).all()
        np.testing.assert_allclose(c.ds_duration[inside], t_to - t_hs, atol=1e-12)
        np.testing.assert_allclose(c.ds_progress[inside], (st.t[inside] - t_hs) / (t_to - t_hs),
                                   atol=1e-12)
        # the detected double support is the true one widened by the method's biases
        assert 0.12 < t_to - t_hs < 0.22     # truth 0.132 s; HS 37 ms early, TO 23 ms late
    single = c.stance.sum(axis=1) == 1
    assert np.isnan(c.ds_progress[single]).all() and (c.leading[single] == -1).all()
    # against the true contact: mismatches only within 50 ms of a true event
    true_stance = np.zeros_like(c.stance)
    near = np.zeros(len(st), bool)
    for f, foot in enumerate("rl"):
        t_hs0 = T_HS_R + (0 if foot == "r" else T / 2)
        tau = np.mod(st.t - t_hs0, T)
        true_stance[:, f] = tau < DUTY * T
        for x in (0.0, DUTY * T):
            near |= np.abs(np.mod(st.t - t_hs0 - x + T / 2, T) - T / 2) < 0.05
    late = st.t > 0.3     # the first right heel strike (0.1 s) is before the detector's start-up
    assert np.array_equal(c.stance[late & ~near], true_stance[late & ~near])
    # hindsight start (0.15-0.2 s: truly a double support led by the right foot): no heel strike
    # known yet, the left foot lifts first, so the right leads and the progress rises to 1
    k = np.flatnonzero((st.t > 0.15) & (st.t < 0.2))
    assert (c.leading[k] == 0).all() and c.stance[k].all()
    assert np.all(np.diff(c.ds_progress[k]) > 0) and 0 < c.ds_progress[k].min() < 1


def test_predicted_duration_rule():
    st = _states()
    ev = G.detect_events(st)
    ds = G.double_supports(ev)
    c = G.contact_state(ev, st.t, predict=True, ds_default_s=0.1, ds_history=2)
    measured = []
    for t_hs, t_to, lead in ds:
        k = np.flatnonzero((st.t >= t_hs) & (st.t < t_to))
        want = 0.1 if not measured else float(np.mean(measured[-2:]))
        np.testing.assert_allclose(c.ds_duration[k], want, atol=1e-12)
        np.testing.assert_allclose(c.ds_progress[k],
                                   np.minimum((st.t[k] - t_hs) / want, 1.0), atol=1e-12)
        measured.append(t_to - t_hs)
    assert len(ds) >= 7


def test_streaming_tracker_equals_batch_predict():
    """Kinematics streamed at lag L, then the tracker: same events as batch on the lagged states,
    and the contact of each frame equals contact_state(..., predict=True) exactly."""
    L = 10
    st = _states(lag=L)
    ev_batch = G.detect_events(st)
    tr = G.ContactTracker(100.0)
    assert tr.delay_frames == 2
    got_t, rows = [], []
    ev_stream = []
    for k in range(len(st)):
        out = tr.step(st.take([k]))
        ev_stream += out.events
        if out.contact is not None:
            got_t.append(out.t)
            rows.append(out.contact)
    flushed = tr.flush()
    assert all(f.events == () for f in flushed)
    ts = [f.t for f in flushed]
    tail = ContactState(*(np.concatenate([getattr(f.contact, k) for f in flushed])
                          for k in ("stance", "ds_progress", "leading", "ds_duration")))
    assert ev_stream == ev_batch and tr.stats["late_events"] == 0
    assert np.allclose(got_t, st.t[:len(st) - 2]) and np.allclose(ts, st.t[-2:])
    ref = G.contact_state(ev_batch, st.t, predict=True)
    stance = np.concatenate([r.stance for r in rows] + [tail.stance])
    prog = np.concatenate([r.ds_progress for r in rows] + [tail.ds_progress])
    lead = np.concatenate([r.leading for r in rows] + [tail.leading])
    dur = np.concatenate([r.ds_duration for r in rows] + [tail.ds_duration])
    assert np.array_equal(stance, ref.stance) and np.array_equal(lead, ref.leading)
    assert np.array_equal(prog, ref.ds_progress, equal_nan=True)
    assert np.array_equal(dur, ref.ds_duration, equal_nan=True)
    # the streaming start-up: before any event both feet count as in stance, no leading foot
    assert ref.stance[0].all() and ref.leading[0] == -1 and ref.ds_progress[0] == 0.5


# ---------------------------------------------------------------- predicted events
@pytest.mark.parametrize("rate", [60.0, 120.0])
def test_predicted_events_come_before_confirmation_and_are_corrected(rate):
    """With predict_frames = 1 every event of the synthetic gait is predicted from the foot's
    approach within a few ms of the confirmed time, before the confirmation (w = 2 frames later),
    and the tracker's contact of a frame is known when the frame arrives."""
    st = _states(rate=rate, lag=10)
    confirmed = G.detect_events(st)
    det = G.GaitDetector(rate, predict_frames=1)
    heel, toe, refx = G._foot_signals(st, "pelvis")
    first_known = {}
    for k in range(len(st)):
        det.update(st.t[k], heel[k], toe[k], refx[k])
        for (f, kind), (ev, _) in det.pending.items():
            first_known.setdefault((ev.foot, kind, round(ev.t, 2)), (k, ev.t))
    s_ = det.stats
    assert s_["predicted"] == s_["confirmed"] == len(confirmed)
    assert s_["retracted"] == 0 and s_["unpredicted"] == 0
    assert s_["correction_abs_ms_max"] < 0.5 * 1000.0 / rate + 2.0   # within ~half a frame
    for e in confirmed:
        match = [v for (foot, kind, _), v in first_known.items()
                 if foot == e.foot and kind == e.kind and abs(v[1] - e.t) < 0.05]
        assert len(match) == 1
        k_pred, _ = match[0]
        assert k_pred <= e.frame + 1 < e.frame + det.w      # known before its confirmation
    # the detector's confirmed events do not depend on the prediction
    assert G.detect_events(st, predict_frames=1) == confirmed
    tr = G.ContactTracker(rate, predict_frames=1)
    assert tr.delay_frames == 0


def test_track_contact_is_the_streaming_tracker_with_predictions():
    """The batch replay (track_contact) equals stepping ContactTracker, and its stance differs
    from the confirmed-events rule only within a frame or two of an event."""
    rate = 120.0
    st = _states(rate=rate, lag=6)
    ev, contact, stats = G.track_contact(st, rate, predict_frames=1)
    tr = G.ContactTracker(rate, predict_frames=1)
    rows = [tr.step(st.take([k])).contact for k in range(len(st))]
    assert all(r is not None for r in rows) and tr.flush() == []
    assert np.array_equal(np.concatenate([r.stance for r in rows]), contact.stance)
    assert np.array_equal(np.concatenate([r.ds_progress for r in rows]), contact.ds_progress,
                          equal_nan=True)
    assert ev == G.detect_events(st) and stats["confirmed"] == len(ev)
    ref = G.contact_state(ev, st.t, predict=True)
    differ = np.flatnonzero((ref.stance != contact.stance).any(axis=1))
    near = [min(abs(st.t[i] - e.t) for e in ev) for i in differ]
    assert all(d <= 2.5 / rate for d in near), near


def test_predict_frames_is_checked():
    with pytest.raises(ConfigError, match="predict_frames"):
        G.GaitDetector(100.0, predict_frames=-1)
    with pytest.raises(ConfigError, match="predict_frames"):
        G.ContactTracker(100.0, predict_frames=1.5)


def test_cycle_bounds():
    ev = G.detect_events(_states())
    for foot in "rl":
        cyc = G.cycle_bounds(ev, foot)
        assert len(cyc) >= 3
        for a, b in cyc:
            assert abs((b - a) - T) < 2e-3
    # a missing toe-off breaks the cycle
    hs_r = [e for e in ev if e.foot == "r" and e.kind == "HS"]
    to_r = [e for e in ev if e.foot == "r" and e.kind == "TO"]
    drop = next(e for e in to_r if hs_r[0].t < e.t < hs_r[1].t)
    assert len(G.cycle_bounds([e for e in ev if e is not drop], "r")) == len(G.cycle_bounds(ev, "r")) - 1
    with pytest.raises(ConfigError):
        G.cycle_bounds(ev, "x")


def test_bad_input():
    st = _states(dur=2.0)
    renamed = SegmentStates(t=st.t, names=("pelvis", "foot_r", "shank_l"), proximal=st.proximal,
                            distal=st.distal, com=st.com, com_vel=st.com_vel, com_acc=st.com_acc,
                            angle=st.angle, omega=st.omega, alpha=st.alpha)
    with pytest.raises(DataError, match="foot_l"):
        G.detect_events(renamed)
    with pytest.raises(ConfigError, match="confirm_frames"):
        G.detect_events(st, confirm_frames=0)
    with pytest.raises(ConfigError, match="ds_default_s"):
        G.contact_state([], st.t, ds_default_s=-1.0)
    tr = G.ContactTracker(100.0)
    with pytest.raises(DataError, match="N = 1"):
        tr.step(st.take(slice(0, 3)))


# ---------------------------------------------------------------- real trial
def test_real_treadmill_events_against_force_plates():
    """gait2354 (60 Hz treadmill) events vs force-plate contact (20 N): every plate event found,
    within two frames. Measured: HS -16.6, -27.1, -22.6, -23.5 ms; TO +7.0, +1.0, +3.9, +0.2 ms."""
    walk = DATA / "gait2354" / "subject01_walk1.trc"
    if not walk.exists():
        pytest.skip(f"../shared/data not found: {walk}")
    from conftest import gait2354_frames
    from loadcarriage_ros.io.segments import contact_intervals
    from loadcarriage_ros.io.opensim import read_grf_mot
    from loadcarriage_ros.core.body import BodyModel
    fr = gait2354_frames()
    cf = BodyModel.default(72.6).com_fractions(fr.names)
    fp = read_grf_mot(walk.parent / "subject01_walk1_grf.mot")
    plates = contact_intervals(fp, threshold=20.0)
    truth = []
    for foot in "rl":
        for on, off in plates[foot]:
            if on > fp.t[0]:
                truth.append((on, foot, "HS"))
            if off < fp.t[-1]:
                truth.append((off, foot, "TO"))
    truth.sort()
    assert len(truth) == 8
    for lag in (None, 10):
        ev = G.detect_events(K.segment_states(fr, cf, lag=lag))
        assert len(ev) == len(truth)
        for e, (tt, foot, kind) in zip(ev, truth):
            assert (e.foot, e.kind) == (foot, kind)
            assert abs(e.t - tt) < 2 / 60.0
        hs = [e.t - tt for e, (tt, _, k) in zip(ev, truth) if k == "HS"]
        assert np.mean(hs) < 0          # heel strikes early, as Zeni's rule is known to be


def _stepwise(t, heel, toe, refx, **kw):
    """The streaming detector fed frame by frame (what the graph runs), with its stats."""
    det = G.GaitDetector(K.estimate_rate(t), **kw)
    ev = []
    for k in range(len(t)):
        ev.extend(det.update(t[k], heel[k], toe[k], refx[k]))
    return ev, det.stats


@pytest.mark.parametrize("case", ["clean", "noisy", "holes", "jitter_excursion", "offsets",
                                  "quantised"])
def test_batch_detector_equals_the_frame_by_frame_detector(case):
    """detect_events (vectorised) = GaitDetector.update over the frames: same events, same
    frames, times bit for bit, same counters; on clean, noisy (unfiltered jitter: same-kind
    rejections) and holed data (alternation resets), a small excursion threshold and offsets."""
    kw = {}
    st = _states(rate=120.0 if case in ("noisy", "jitter_excursion", "quantised") else 60.0)
    if case == "holes":
        st.valid[200:203] = False
        st.valid[233] = False
        st.valid[1] = False
    heel, toe, refx = G._foot_signals(st, "pelvis")
    rng = np.random.default_rng(11)
    if case in ("noisy", "jitter_excursion"):        # jitter on the filtered signals
        heel = heel + 4e-3 * rng.standard_normal(heel.shape)
        toe = toe + 4e-3 * rng.standard_normal(toe.shape)
    if case == "jitter_excursion":
        kw = {"min_excursion": 0.005, "confirm_frames": 1}
    if case == "quantised":                          # 1 cm steps: equal neighbours (ties)
        heel, toe = (np.round((a - refx[:, None]) / 1e-2) * 1e-2 for a in (heel, toe))
        refx = np.zeros_like(refx)
    if case == "offsets":
        kw = {"hs_offset_s": 0.021, "to_offset_s": -0.003, "confirm_frames": 3,
              "window_s": 0.4}
    t = np.asarray(st.t, float)
    ref, ref_stats = _stepwise(t, heel, toe, refx, **kw)
    det = G.GaitDetector(K.estimate_rate(t), **kw)
    got = G._detect_all(det, t, heel, toe, refx)
    assert len(ref) > 4
    assert [(e.foot, e.kind, e.frame, e.t) for e in got] == \
        [(e.foot, e.kind, e.frame, e.t) for e in ref]
    assert det.stats == ref_stats
    if case in ("noisy", "jitter_excursion"):
        assert ref_stats["rejected_same_kind"] > 0       # the alternation rule was exercised
    if case == "holes":
        assert ref_stats["nan_frames"] == 5
    if case == "quantised":
        r = heel - refx[:, None]
        assert (np.diff(r, axis=0) == 0).sum() > 20      # ties were there to be judged
    if case in ("clean", "holes", "offsets"):
        assert G.detect_events(st, **kw) == got

def test_batch_detector_equals_frame_by_frame_on_real_walking():
    """Same on the two shared trials with plates (both rates' kinematics, fixed lag too)."""
    from conftest import gait2354_frames
    walk = DATA / "gait2354" / "subject01_walk1.trc"
    if not walk.exists():
        pytest.skip(f"../shared/data not found: {walk}")
    from loadcarriage_ros.core.body import BodyModel
    fr = gait2354_frames()
    cf = BodyModel.default(72.6).com_fractions(fr.names)
    for lag in (None, 6):
        st = K.segment_states(fr, cf, lag=lag)
        ref, _ = _stepwise(np.asarray(st.t, float), *G._foot_signals(st, "pelvis"))
        got = G.detect_events(st)
        assert len(ref) == 8
        assert [(e.foot, e.kind, e.frame, e.t) for e in got] == \
            [(e.foot, e.kind, e.frame, e.t) for e in ref]


@pytest.mark.parametrize("predict", [False, True])
@pytest.mark.parametrize("start", [0, 7, 40])
def test_contact_state_vectorised_equals_the_rule_frame_by_frame(predict, start):
    """contact_state evaluates the contact rule for all frames at once (one searchsorted per
    foot, one duration per heel strike); it equals ``_ContactRule.at`` called frame by frame,
    bit for bit, in hindsight and predicting, including the start of data before a foot's first
    event (events dropped from the start so each foot begins with either kind)."""
    st = _states()
    ev = sorted(G.detect_events(st), key=lambda e: e.t)[start:]
    rule = G._ContactRule(predict, 0.12, 3)
    rule.prepare(ev)
    t = np.concatenate([st.t, st.t[-1] + np.arange(1, 30) / 60.0])   # and past the last event
    c = G.contact_state(ev, t, predict=predict)
    for k, tau in enumerate(t):
        s, p, ld, d = rule.at(float(tau))
        assert c.stance[k].tolist() == list(s)
        assert c.leading[k] == ld
        assert np.array_equal([c.ds_progress[k], c.ds_duration[k]], [p, d], equal_nan=True), k
