"""The stage protocol (core/stages.py) for the screening, pack and energetics stages (the
inverse dynamics' is in test_id_model.py): each stage fed step by step equals its batch kernel;
flush at the end of the data; state round trip (snapshot, a fresh stage from it, continue: the
same outputs as never having stopped)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from loadcarriage_ros.core.body import BodyModel
from loadcarriage_ros.core.errors import DataError
from loadcarriage_ros.core.energetics import MeeAccumulator, MeeParams, MeeSample, mee_per_cycle
from loadcarriage_ros.core.inverse_dynamics import IDOptions, InverseDynamicsStream
from loadcarriage_ros.core.pack import (PackIntegrator, PackModel, PackParams, PackState,
                                        TrunkMotion, TrunkSample, simulate_pack)
from loadcarriage_ros.core.screening import FrameScreen, RawFrame, ScreenParams, screen_frames
from loadcarriage_ros.core.stages import Stage, run_stage
from loadcarriage_ros.core.types import SegmentFrames


# ---------------------------------------------------------------- inputs
def _raw_frames(seed=0, N=300, S=4):
    rng = np.random.default_rng(seed)
    t = np.arange(N) / 100.0
    base = rng.normal(0, 1, (1, S, 2)) + np.cumsum(rng.normal(0, 0.004, (N, S, 2)), axis=0)
    ang = 0.3 * np.sin(2 * np.pi * t)[:, None] + rng.uniform(-3, 3, S)[None, :]
    L = rng.uniform(0.2, 0.5, S)
    L[2] = 0.1
    ang[120, 2] += 0.6                      # a flip: turned 0.6 rad in 10 ms, endpoints slow
    dist = base + L[None, :, None] * np.stack([np.cos(ang), np.sin(ang)], -1)
    prox = base.copy()
    prox[50, 1] += 0.4                      # a speed jump (the whole segment moved)
    dist[50, 1] += 0.4
    dist[200:203, 0] += 0.25                # a length jump over three frames
    prox[250, 3] = np.nan                   # unseen
    names = ("trunk", "pelvis", "thigh_r", "shank_r")[:S]
    return SegmentFrames(t, names, prox, dist)


def _trunk(N=240, rate=100.0):
    t = np.arange(N) / rate
    w = 2 * np.pi * 1.8
    return TrunkMotion(t=t, ax=1.5 * np.sin(w * t), ay=3.0 * np.cos(2 * w * t),
                       theta=np.pi / 2 + 0.08 * np.sin(w * t), omega=0.08 * w * np.cos(w * t),
                       alpha=-0.08 * w * w * np.sin(w * t), x=1.2 * t, y=1.0 + 0 * t)


def _samples(trunk):
    return [TrunkSample(*(float(getattr(trunk, k)[i]) for k in
                          ("t", "ax", "ay", "theta", "omega", "alpha", "x", "y")))
            for i in range(len(trunk))]


def _power(seed=1, N=400, J=3):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.008, 0.012, N))
    P = rng.normal(0, 50, (N, J))
    P[100, 1] = np.nan
    return t, P


# ---------------------------------------------------------------- screening
def test_screen_is_a_stage_step_by_step_equals_batch_and_flush():
    fr = _raw_frames()
    scr = FrameScreen(len(fr.names))
    assert isinstance(scr, Stage) and isinstance(scr.params, ScreenParams)
    outs, tail = run_stage(scr, [RawFrame(fr.t[k], fr.proximal[k], fr.distal[k])
                                 for k in range(len(fr))])
    assert tail == []
    batch, bscr = screen_frames(fr)
    np.testing.assert_array_equal(np.stack([o[0] for o in outs]), batch.proximal)
    np.testing.assert_array_equal(np.stack([o[1] for o in outs]), batch.distal)
    assert scr.total_rejected == bscr.total_rejected > 0
    assert scr.reasons == bscr.reasons and all(v > 0 for v in scr.reasons.values())
    assert scr.state == bscr.state          # the batch leaves the stage where streaming would


@pytest.mark.parametrize("cut", [1, 49, 51, 121, 201, 299])
def test_screen_state_round_trip(cut):
    fr = _raw_frames()
    frames = [RawFrame(fr.t[k], fr.proximal[k], fr.distal[k]) for k in range(len(fr))]
    ref = FrameScreen(len(fr.names))
    whole = [ref.step(f) for f in frames]
    first = FrameScreen(len(fr.names))
    head = [first.step(f) for f in frames[:cut]]
    snap = first.state
    second = FrameScreen.from_state(first.params, snap)
    tail = [second.step(f) for f in frames[cut:]]
    for a, b in zip(whole, head + tail):
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
    assert second.total_rejected == ref.total_rejected and second.reasons == ref.reasons
    assert first.state == snap              # stepping the copy did not touch the snapshot


# ---------------------------------------------------------------- pack
@pytest.mark.parametrize("start", ["rest", "static"])
def test_pack_is_a_stage_step_by_step_equals_batch(start):
    trunk = _trunk()
    model = PackModel.from_k_zeta(0.5, 0.2, 12.0)
    params = PackParams(model, substeps=3, start=start)
    it = PackIntegrator.from_params(params)
    assert isinstance(it, Stage)
    outs, tail = run_stage(it, _samples(trunk))
    assert tail == []
    res = simulate_pack(trunk, model, substeps=3, start=start)
    np.testing.assert_allclose([o.u for o in outs], res.u, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose([o.F_yp for o in outs], res.F_yp, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.concatenate([o.wrench.force for o in outs]), res.wrench.force,
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.stack([o.com for o in outs]), res.com, rtol=1e-12)


@pytest.mark.parametrize("kw", [{}, dict(a2=500.0, a3=1e4, c2=0.3, stop_stiffness=1e6,
                                         travel=0.03)])
def test_pack_step_is_the_batch_kernel_to_the_bit(kw):
    """Step and batch run the same compiled interval and output kernels on the same stencil
    rows, so they agree exactly, not only to rounding (linear and nonlinear suspension)."""
    trunk = _trunk()
    model = PackModel(**kw)
    outs, _ = run_stage(PackIntegrator(model, 3, "static"), _samples(trunk))
    res = simulate_pack(trunk, model, substeps=3, start="static")
    for key in ("u", "ud", "udd", "F_xp", "F_yp", "flags"):
        np.testing.assert_array_equal([getattr(o, key) for o in outs], getattr(res, key), key)
    np.testing.assert_array_equal(np.concatenate([o.wrench.force for o in outs]), res.wrench.force)
    np.testing.assert_array_equal(np.stack([o.com for o in outs]), res.com)


@pytest.mark.parametrize("cut", [1, 2, 3, 4, 5, 117])
def test_pack_state_round_trip(cut):
    samples = _samples(_trunk())
    model = PackModel.from_k_zeta(1.0, 0.3, 10.0, stop_stiffness=2e6, travel=0.02)
    params = PackParams(model)
    ref = PackIntegrator.from_params(params)
    whole = [ref.step(s) for s in samples]
    first = PackIntegrator.from_params(params)
    head = [first.step(s) for s in samples[:cut]]
    snap = first.state
    assert isinstance(snap, PackState) and snap.frames == cut
    u, ud = snap                             # still unpacks as (u, u')
    assert (u, ud) == (head[-1].u, head[-1].ud)
    second = PackIntegrator.from_state(params, snap)
    tail = [second.step(s) for s in samples[cut:]]
    for a, b in zip(whole, head + tail):
        assert (a.frame, a.t, a.u, a.ud, a.udd, a.F_yp, a.flags) == \
            (b.frame, b.t, b.u, b.ud, b.udd, b.F_yp, b.flags)
    assert second.state == ref.state and second.out_of_travel == ref.out_of_travel > 0
    assert first.state == snap


def test_pack_step_old_and_new_shapes_agree():
    s = _samples(_trunk(N=10))
    a, b = PackIntegrator(PackModel()), PackIntegrator(PackModel())
    for x in s:
        pa = a.step(x)
        pb = b.step(x.t, x.ax, x.ay, x.theta, x.omega, x.alpha, x.x, x.y)
        assert (pa.u, pa.F_yp) == (pb.u, pb.F_yp)


# ---------------------------------------------------------------- energetics
def _mee_inputs(t, P, bounds, late: int):
    """Each bound delivered ``late`` samples after it passed (as the gait tracker does)."""
    ins, bi = [], 0
    for k in range(len(t)):
        due = []
        while bi < len(bounds) and (k - late >= 0 and bounds[bi] <= t[k - late]):
            due.append(bounds[bi])
            bi += 1
        ins.append(MeeSample(t[k], P[k], tuple(due)))
    return ins + [MeeSample(None, None, tuple(bounds[bi:]))]


@pytest.mark.parametrize("nan", ["propagate", "skip"])
def test_mee_is_a_stage_step_by_step_equals_batch_and_flush_counts_drops(nan):
    t, P = _power()
    bounds = [t[0] - 0.5, t[20] + 0.003, t[150] + 0.001, t[260], t[390] + 0.004,
              t[-1] + 0.2, t[-1] + 1.0]
    acc = MeeAccumulator.from_params(MeeParams(P.shape[1], ("a", "b", "c"), nan))
    assert isinstance(acc, Stage)
    outs, tail = run_stage(acc, _mee_inputs(t, P, bounds, late=3))
    assert tail == []
    cycles = [c for o in outs for c in o]
    ref = mee_per_cycle(t, P, bounds, nan=nan)
    assert len(cycles) == len(ref) == 3
    np.testing.assert_array_equal([c.start for c in cycles], ref.start)
    np.testing.assert_allclose(np.stack([c.mee for c in cycles]), ref.mee, rtol=1e-13)
    np.testing.assert_allclose([c.total for c in cycles], ref.total, rtol=1e-13, equal_nan=True)
    assert acc.dropped == ref.dropped == 3     # before the data (1), beyond its end (2)
    assert acc.skipped == ref.skipped


@pytest.mark.parametrize("cut", [1, 21, 24, 100, 151, 399])
def test_mee_state_round_trip(cut):
    t, P = _power()
    bounds = [t[10], t[150] + 0.001, t[260], t[390] + 0.004]
    ins = _mee_inputs(t, P, bounds, late=5)
    params = MeeParams(P.shape[1])
    ref = MeeAccumulator.from_params(params)
    whole = [ref.step(x) for x in ins]
    first = MeeAccumulator.from_params(params)
    head = [first.step(x) for x in ins[:cut]]
    snap = first.state
    second = MeeAccumulator.from_state(params, snap)
    tail = [second.step(x) for x in ins[cut:]]
    got = [c for o in head + tail for c in o]
    want = [c for o in whole for c in o]
    assert len(got) == len(want) == 3
    for a, b in zip(got, want):
        np.testing.assert_array_equal((a.start, a.end, a.total), (b.start, b.end, b.total))
        np.testing.assert_array_equal(a.mee, b.mee)
    first.step(MeeSample(t[-1] + 1.0, P[0]))           # the snapshot shares nothing mutable
    third = MeeAccumulator.from_state(params, snap)
    np.testing.assert_array_equal([c.total for x in ins[cut:] for c in third.step(x)],
                                  [c.total for o in tail for c in o])


def test_close_cycle_wrapper_equals_sample_bounds():
    t, P = _power(N=120)
    bounds = [t[10] + 0.002, t[60], t[110] + 0.001]
    a = MeeAccumulator(P.shape[1])
    b = MeeAccumulator(P.shape[1])
    ca, cb = [], []
    for x in _mee_inputs(t, P, bounds, late=2):
        for bd in x.bounds:
            c = a.close_cycle(bd)
            if c is not None:
                ca.append(c)
        if x.t is not None:
            ca.extend(a.step(x.t, x.power))
        cb.extend(b.step(x))
    assert len(ca) == len(cb) == 2
    np.testing.assert_array_equal([c.total for c in ca], [c.total for c in cb])


# ---------------------------------------------------------------- inverse dynamics
def test_inverse_dynamics_stream_is_a_stage():
    s = InverseDynamicsStream(BodyModel.default(70.0))
    assert isinstance(s, Stage) and s.flush() == []
    assert not math.isfinite(s.state.progress) and s.params == IDOptions()


def test_strap_forces_one_frame_equals_the_batch_rows():
    from loadcarriage_ros.core.pack import strap_forces
    from loadcarriage_ros.core.types import BodyWrench
    rng = np.random.default_rng(4)
    F, M, th = rng.normal(0, 80, (20, 2)), rng.normal(0, 9, 20), rng.uniform(1.2, 1.9, 20)
    model = PackModel()
    batch = strap_forces(BodyWrench("trunk", F, M), th, model)
    for k in range(20):
        one = strap_forces(BodyWrench("trunk", F[k:k + 1], M[k:k + 1]), th[k:k + 1], model)
        for key in ("normal", "tangential", "force", "position"):
            np.testing.assert_allclose(getattr(one, key), getattr(batch, key)[k:k + 1],
                                       rtol=1e-13, atol=1e-12, err_msg=key)


@pytest.mark.parametrize("p", [2, 3, 4])
def test_pack_kernel_drive_equals_the_lagrange_interpolant(p):
    """The kernel's drive at the RK4 nodes (``_node_drive``, what batch and streaming both run)
    equals eq. (8)'s r, q of the Lagrange polynomial through the stencil, here evaluated with
    numpy as sum_i w_i(tau) c_i on the whole node grid at once."""
    from loadcarriage_ros.core.pack import G as g, _kernel_params, _node_drive
    rng = np.random.default_rng(p)
    model = PackModel()
    tn = np.cumsum(rng.uniform(0.007, 0.01, p))
    ch = rng.normal(0, 2, (p, 5))
    rel = tn - tn[-2]
    tau = np.arange(7) / 6.0 * rel[-1]                  # 3 sub-steps: nodes j / (2 n)
    w = np.ones((p, tau.size))
    for i in range(p):
        for j in range(p):
            if j != i:
                w[i] = w[i] * ((tau - rel[j]) / (rel[i] - rel[j]))
    ax, ay, th, om, al = (w[:, :, None] * ch[:, None, :]).sum(0).T
    r = ax * np.cos(th) + ay * np.sin(th) + al * model.d_x - om ** 2 * model.d_y_unloaded \
        + g * np.sin(th)
    par = _kernel_params(model)
    RQ = np.array([_node_drive(par, tn, ch, 0, p - 1, x) for x in tau.tolist()])
    np.testing.assert_allclose(RQ[:, 0], r, rtol=1e-14, atol=1e-13)
    np.testing.assert_allclose(RQ[:, 1], om ** 2, rtol=1e-14, atol=1e-13)


def test_pack_frame_is_trunk_step_straps():
    from loadcarriage_ros.core.pack import pack_frame, strap_forces
    from loadcarriage_ros.core.types import SegmentStates
    tr = _trunk(N=6)
    N = len(tr)
    st = SegmentStates(tr.t, ("trunk",), np.zeros((N, 1, 2)), np.ones((N, 1, 2)),
                       np.stack([tr.x, tr.y], -1)[:, None], np.zeros((N, 1, 2)),
                       np.stack([tr.ax, tr.ay], -1)[:, None], tr.theta[:, None],
                       tr.omega[:, None], tr.alpha[:, None])
    a, b = PackIntegrator(PackModel()), PackIntegrator(PackModel())
    for k, x in enumerate(_samples(tr)):
        sample, straps = pack_frame(a, st, k, with_position=True)
        ref = b.step(x)
        assert (sample.u, sample.F_yp) == (ref.u, ref.F_yp)
        np.testing.assert_array_equal(sample.com, ref.com)
        np.testing.assert_array_equal(straps.force, strap_forces(ref.wrench, [x.theta],
                                                                 PackModel()).force)


# ---------------------------------------------------------------- kinematics
from loadcarriage_ros.core import gait as G                                     # noqa: E402
from loadcarriage_ros.core.kinematics import (FixedLagKinematics, KinematicsParams,  # noqa: E402
                                              KinematicsStage, estimate_rate, segment_states)
from loadcarriage_ros.core.types import ContactState, SegmentStates             # noqa: E402

GAIT_NAMES = ("pelvis", "foot_r", "foot_l")
GAIT_CF = (0.6115, 0.4415, 0.4415)
_FIELDS = ("t", "proximal", "distal", "com", "com_vel", "com_acc", "angle", "omega", "alpha",
           "valid", "filled")


def _gait_frames(rate=100.0, dur=4.0, gaps=True):
    """The synthetic walker of test_gait (pelvis, feet), with a short gap, a long gap and a
    dropped frame when ``gaps``."""
    from test_gait import _points
    t = np.arange(int(round(dur * rate))) / rate
    prox, dist = _points(t)
    if gaps:
        prox[60:64, 1] = np.nan               # fillable
        dist[200:230, 2, 0] = np.nan          # too long: a run break
        keep = np.ones(len(t), bool)
        keep[150] = False                     # a dropped frame
        t, prox, dist = t[keep], prox[keep], dist[keep]
    return SegmentFrames(t, GAIT_NAMES, prox, dist)


def _cat(rows: list) -> SegmentStates:
    return SegmentStates(*(np.concatenate([getattr(r, k) for r in rows])
                           for k in _FIELDS[:1]), GAIT_NAMES,
                         *(np.concatenate([getattr(r, k) for r in rows]) for k in _FIELDS[1:]))


def _assert_states_equal(a: SegmentStates, b: SegmentStates):
    for k in _FIELDS:
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)


def _kin_params(fr, lag, estimator="butterworth"):
    return KinematicsParams(GAIT_CF, 100.0, fr.names, lag_frames=lag, estimator=estimator)


def _raw(fr):
    return [RawFrame(fr.t[k], fr.proximal[k], fr.distal[k]) for k in range(len(fr))]


@pytest.mark.parametrize("lag", [4, 16])
def test_kinematics_is_a_stage_step_by_step_equals_segment_states_and_flush(lag):
    fr = _gait_frames()
    stage = KinematicsStage.from_params(_kin_params(fr, lag))
    assert isinstance(stage, Stage)
    outs, tail = run_stage(stage, _raw(fr))
    assert all(len(r) == 1 for o in outs for r in o) and len(tail) == lag
    assert sum(len(o) for o in outs[:lag]) == 0          # the lag fills first
    rows = [r for o in outs for r in o] + tail
    _assert_states_equal(_cat(rows), segment_states(fr, GAIT_CF, lag=lag, rate_hz=100.0,
                                                    estimator="butterworth"))
    assert stage.stats["dropped_frames"] == 1 and stage.gaps


@pytest.mark.parametrize("estimator", ["butterworth", "kalman"])
@pytest.mark.parametrize("cut", [1, 3, 62, 151, 215, 399])
def test_kinematics_state_round_trip(estimator, cut):
    fr = _gait_frames()
    params = _kin_params(fr, 12, estimator)
    frames = _raw(fr)
    ref = KinematicsStage(params)
    whole = [r for f in frames for r in ref.step(f)] + ref.flush()
    first = KinematicsStage(params)
    head = [r for f in frames[:cut] for r in first.step(f)]
    snap = first.state
    second = KinematicsStage.from_state(params, snap)
    tail = [r for f in frames[cut:] for r in second.step(f)] + second.flush()
    _assert_states_equal(_cat(whole), _cat(head + tail))
    assert second.stats == ref.stats and [str(g) for g in second.gaps] == \
        [str(g) for g in ref.gaps]
    # the snapshot shares nothing mutable: stepping the first stage on leaves it as it was
    for f in frames[cut:]:
        first.step(f)
    third = KinematicsStage.from_state(params, snap)
    again = [r for f in frames[cut:] for r in third.step(f)] + third.flush()
    _assert_states_equal(_cat(head + tail), _cat(head + again))


def test_default_lag_is_one_value_everywhere():
    import inspect
    from loadcarriage_ros.core.pipeline import _DEFAULTS, PipelineConfig
    lag = KinematicsParams.lag_frames
    sig = inspect.signature(FixedLagKinematics).parameters
    assert sig["lag_frames"].default == lag == _DEFAULTS["kinematics"]["lag_frames"]
    assert PipelineConfig.__dataclass_fields__["lag_frames"].default == lag
    assert _DEFAULTS["gait"]["confirm_frames"] == G.GaitParams.confirm_frames
    assert _DEFAULTS["gait"]["ds_history"] == G.ContactParams.ds_history
    assert _DEFAULTS["screening"]["max_speed"] == ScreenParams.max_speed
    assert _DEFAULTS["inverse_dynamics"]["r_to"] == IDOptions.r_to


# ---------------------------------------------------------------- gait events and contact
def _gait_states(lag=10, gaps=False):
    return segment_states(_gait_frames(gaps=gaps), GAIT_CF, lag=lag, rate_hz=100.0)


def _foot_samples(st):
    heel, toe, refx = G._foot_signals(st, "pelvis")
    return [G.FootSample(st.t[k], tuple(heel[k]), tuple(toe[k]), refx[k]) for k in range(len(st))]


def test_gait_detector_is_a_stage_step_by_step_equals_detect_events():
    st = _gait_states(gaps=True)
    det = G.GaitDetector.from_params(G.GaitParams(100.0))
    assert isinstance(det, Stage)
    outs, tail = run_stage(det, _foot_samples(st))
    assert tail == []
    events = [e for o in outs for e in o]
    assert events == G.detect_events(st, 100.0) and len(events) >= 10


@pytest.mark.parametrize("predict", [0, 1])
@pytest.mark.parametrize("cut", [1, 2, 57, 128, 250])
def test_gait_detector_state_round_trip(predict, cut):
    samples = _foot_samples(_gait_states())
    params = G.GaitParams(100.0, predict_frames=predict)
    ref = G.GaitDetector.from_params(params)
    whole = [ref.step(x) for x in samples]
    first = G.GaitDetector.from_params(params)
    head = [first.step(x) for x in samples[:cut]]
    snap = first.state
    second = G.GaitDetector.from_state(params, snap)
    assert head + [second.step(x) for x in samples[cut:]] == whole
    assert second.stats == ref.stats and second.pending == ref.pending
    first.step(samples[cut])                     # the snapshot shares nothing mutable
    third = G.GaitDetector.from_state(params, snap)
    assert [third.step(x) for x in samples[cut:]] == whole[cut:]


def _contact_rows(outs):
    got = [o for o in outs if o.contact is not None]
    return [o.t for o in got], ContactState(*(np.concatenate([getattr(o.contact, k)
                                                              for o in got])
                                              for k in ("stance", "ds_progress", "leading",
                                                        "ds_duration")))


def _assert_contact_equal(a: ContactState, b: ContactState):
    for k in ("stance", "ds_progress", "leading", "ds_duration"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)


@pytest.mark.parametrize("predict", [0, 1])
def test_contact_tracker_is_a_stage_step_by_step_equals_its_batch_kernel(predict):
    st = _gait_states(gaps=True)
    params = G.ContactParams(G.GaitParams(100.0, predict_frames=predict))
    tr = G.ContactTracker.from_params(params)
    assert isinstance(tr, Stage) and tr.params == params
    outs, tail = run_stage(tr, [st.take([k]) for k in range(len(st))])
    assert len(tail) == tr.delay_frames == (0 if predict else 2)
    assert all(o.events == () and o.contact is not None for o in tail)
    ts, contact = _contact_rows(outs + tail)
    np.testing.assert_array_equal(ts, st.t)
    events = [e for o in outs for e in o.events]
    if predict:
        ev, ref, _ = G.track_contact(st, 100.0, predict_frames=1)
        assert sorted(events, key=lambda e: e.t) == ev
    else:
        assert events == G.detect_events(st, 100.0)
        ref = G.contact_state(events, st.t, predict=True)
    _assert_contact_equal(contact, ref)


@pytest.mark.parametrize("predict", [0, 1])
@pytest.mark.parametrize("cut", [1, 2, 3, 101, 299])
def test_contact_tracker_state_round_trip(predict, cut):
    st = _gait_states()
    rows = [st.take([k]) for k in range(len(st))]
    params = G.ContactParams(G.GaitParams(100.0, predict_frames=predict), ds_history=2)
    ref = G.ContactTracker.from_params(params)
    whole = [ref.step(r) for r in rows] + ref.flush()
    first = G.ContactTracker.from_params(params)
    head = [first.step(r) for r in rows[:cut]]
    snap = first.state
    second = G.ContactTracker.from_state(params, snap)
    tail = [second.step(r) for r in rows[cut:]] + second.flush()
    got = head + tail
    assert [(o.t, o.events) for o in got] == [(o.t, o.events) for o in whole]
    _assert_contact_equal(_contact_rows(got)[1], _contact_rows(whole)[1])
    assert second.stats == ref.stats and second.events == ref.events
    first.step(rows[cut])
    third = G.ContactTracker.from_state(params, snap)
    assert [(o.t, o.events) for o in (third.step(r) for r in rows[cut:])] == \
        [(o.t, o.events) for o in tail[:len(rows) - cut]]


# ---------------------------------------------------------------- composite stages (the nodes')
from loadcarriage_ros.core.pipeline import (CycleEnergetics, CycleInput, CycleParams,  # noqa: E402
                                            FrameJoin, FramePart, JoinParams, KinematicsContact,
                                            KinematicsContactParams, MocapFrame, load_config,
                                            loop_cycle_rows, prepare_batch)


def _front_cfg(lag=10, predict=0):
    return load_config(body_mass=70.0, pack=None,
                       overrides={"kinematics": {"lag_frames": lag},
                                  "gait": {"predict_frames": predict}})


def _real_frames():
    """gait2354 (60 Hz, whole body, via the io layer), a jump the screen rejects at row 90."""
    from conftest import gait2354_frames
    fr = gait2354_frames()                       # skips when ../shared/data is absent
    prox, dist = fr.proximal.copy(), fr.distal.copy()
    prox[90, 0] += 0.5
    dist[90, 0] += 0.5
    return SegmentFrames(fr.t, fr.names, prox, dist, floor_y=fr.floor_y)


def _mocap(fr):
    return [MocapFrame(fr.t[k], fr.proximal[k], fr.distal[k], fr.names, fr.floor_y)
            for k in range(len(fr))]


@pytest.mark.parametrize("predict", [0, 1])
def test_kinematics_contact_step_by_step_equals_prepare_batch(predict):
    """Screening -> kinematics -> contact, frame by frame, is the batch front half with the
    same lag (screened states, events, each frame's contact), the held frames in flush."""
    fr = _real_frames()
    rate = estimate_rate(fr.t)
    cfg = _front_cfg(predict=predict)
    stage = KinematicsContact(KinematicsContactParams(cfg, rate))
    assert isinstance(stage, Stage) and stage.kinematics is None    # bound by the first frame
    outs, tail = run_stage(stage, _mocap(fr))
    rows = [r for o in outs for r in o] + tail
    assert all(r.states is None for r in tail[len(tail) - stage.contact.delay_frames:])
    ref = prepare_batch(fr, cfg, rate)
    _assert_states_equal(_cat([r.states for r in rows if r.states is not None]), ref.states)
    assert stage.screen.total_rejected == ref.screen.total_rejected > 0
    events = sorted((e for r in rows for e in r.contact.events), key=lambda e: e.t)
    assert events == ref.events
    ts, contact = _contact_rows([r.contact for r in rows])
    np.testing.assert_array_equal(ts, ref.states.t)
    _assert_contact_equal(contact, ref.contact)
    with pytest.raises(DataError, match="names changed"):
        stage.step(MocapFrame(100.0, fr.proximal[0][:2], fr.distal[0][:2], fr.names[:2]))


@pytest.mark.parametrize("cut", [1, 5, 91, 160, 299])
def test_kinematics_contact_state_round_trip(cut):
    fr = _real_frames()
    frames = _mocap(fr)
    params = KinematicsContactParams(_front_cfg(), estimate_rate(fr.t))

    def flat(rows):
        return [(None if r.states is None else float(r.states.t[0]), r.contact.t,
                 r.contact.events) for r in rows]

    ref = KinematicsContact(params)
    whole = [r for f in frames for r in ref.step(f)] + ref.flush()
    first = KinematicsContact(params)
    head = [r for f in frames[:cut] for r in first.step(f)]
    second = KinematicsContact.from_state(params, first.state)
    got = head + [r for f in frames[cut:] for r in second.step(f)] + second.flush()
    assert flat(got) == flat(whole)
    _assert_states_equal(_cat([r.states for r in got if r.states is not None]),
                         _cat([r.states for r in whole if r.states is not None]))
    _assert_contact_equal(_contact_rows([r.contact for r in got])[1],
                          _contact_rows([r.contact for r in whole])[1])
    assert second.screen.reasons == ref.screen.reasons
    fresh = KinematicsContact.from_state(params, KinematicsContact(params).state)
    assert fresh.kinematics is None and fresh.step(frames[0]) == []


def test_frame_join_completes_evicts_and_round_trips():
    join = FrameJoin(JoinParams(with_pack=True, cache_frames=3))
    assert isinstance(join, Stage)
    assert join.step(FramePart(1, "kin", "k1")) == []
    assert join.step(FramePart(1, "phase", "c1")) == []              # waits for the pack
    assert join.step(FramePart(1, "pack", "p1")) == [{"kin": "k1", "phase": "c1", "pack": "p1"}]
    assert join.step(FramePart(2, "phase", "c2")) == []              # contact before states
    # invalid kinematics have no pack output: complete without it
    assert join.step(FramePart(2, "kin", "k2", valid=False)) == [{"phase": "c2", "kin": "k2"}]
    for k in range(3, 8):
        join.step(FramePart(k, "kin", k))
    assert join.evicted == 2 and list(join.held) == [5, 6, 7]
    snap = join.state
    again = FrameJoin.from_state(join.params, snap)
    assert again.step(FramePart(6, "phase", "c")) == join.step(FramePart(6, "phase", "c")) == []
    assert again.step(FramePart(6, "pack", "p")) == join.step(FramePart(6, "pack", "p")) == \
        [{"kin": 6, "phase": "c", "pack": "p"}]
    assert join.flush() == [] and join.evicted == 4 and not join.held
    assert FrameJoin(JoinParams(with_pack=False)).step(FramePart(0, "phase", 1)) == []


def _events_and_power(seed=3):
    ev = G.detect_events(_gait_states(), 100.0)
    t, P = _power(seed, N=400)
    t = np.arange(400) / 100.0
    return ev, t, P


@pytest.mark.parametrize("late", [0, 4])
def test_cycle_energetics_equals_mee_per_cycle_of_the_heel_strikes(late):
    """Heel strikes of the cycle foot close the cycles (the batch's rule): the stage fed the
    events ``late`` frames after they happened, and events before the first power sample, equals
    mee_per_cycle on the heel strikes."""
    ev, t, P = _events_and_power()
    stage = CycleEnergetics(CycleParams("l"))
    assert isinstance(stage, Stage) and stage.acc is None
    ins = [CycleInput(events=tuple(e for e in ev if e.t < 0.5))]      # before any sample
    for k in range(len(t)):
        due = tuple(e for e in ev if 0.5 <= e.t and t[k - late] - 0.01 < e.t <= t[k - late]) \
            if k >= late else ()
        ins.append(CycleInput(events=due))
        ins.append(CycleInput(t[k], P[k], joint_names=("a", "b", "c")))
    outs, tail = run_stage(stage, ins)
    cycles = [c for o in outs for c in o]
    ref = mee_per_cycle(t, P, G.heel_strikes(ev, "l"))
    assert tail == [] and len(cycles) == len(ref) >= 2
    np.testing.assert_allclose([c.total for c in cycles], ref.total, rtol=1e-13)
    assert stage.acc.joint_names == ("a", "b", "c")
    # state round trip, before and after the accumulator exists
    for cut in (1, 150, 500):
        a = CycleEnergetics(CycleParams("l"))
        head = [c for x in ins[:cut] for c in a.step(x)]
        b = CycleEnergetics.from_state(a.params, a.state)
        got = head + [c for x in ins[cut:] for c in b.step(x)]
        np.testing.assert_array_equal([c.total for c in got], [c.total for c in cycles])


def test_loop_cycle_rows_is_the_first_heel_strike_cycle():
    """The cycle a looped replay repeats (ros/graph.py loop_bag) is the zero-phase batch's first
    gait cycle; a trial shorter than a cycle has none."""
    from conftest import gait2354_frames
    from loadcarriage_ros.core.pipeline import first_cycle_rows, run_batch
    fr = gait2354_frames()                       # skips when ../shared/data is absent
    cfg = load_config(body_mass=72.6, pack=None)
    rows = loop_cycle_rows(fr, cfg)
    zp = run_batch(fr, cfg.with_lag(None))
    assert rows is not None and rows == first_cycle_rows(zp.t, zp.cycles)
    short = SegmentFrames(fr.t[:40], fr.names, fr.proximal[:40], fr.distal[:40], fr.floor_y)
    assert loop_cycle_rows(short, cfg) is None


@pytest.mark.parametrize("cut", [3, 120])
def test_frame_dynamics_equals_the_batch_inverse_dynamics_and_round_trips(cut):
    """The inverse-dynamics node's stage (join by stamp -> InverseDynamicsStream) on the front's
    rows equals the batch inverse dynamics of the same states and contact; a snapshot taken with
    frames still waiting for their contact continues as if never stopped."""
    from loadcarriage_ros.core.inverse_dynamics import inverse_dynamics
    from loadcarriage_ros.core.pipeline import DynamicsParams, FrameDynamics
    fr = _real_frames()
    cfg = _front_cfg()
    front = KinematicsContact(KinematicsContactParams(cfg, estimate_rate(fr.t)))
    rows = [r for f in _mocap(fr) for r in front.step(f)] + front.flush()
    parts = []
    for r in rows:
        if r.states is not None:
            parts.append(FramePart(float(r.states.t[0]), "kin", r.states,
                                   bool(r.states.valid[0]), len(parts)))
        if r.contact.contact is not None:
            parts.append(FramePart(r.contact.t, "phase", r.contact.contact))
    params = DynamicsParams(cfg.body, JoinParams(with_pack=False), IDOptions(**cfg.id_params))
    stage = FrameDynamics.from_params(params)
    assert isinstance(stage, Stage)
    outs, tail = run_stage(stage, parts)
    done = [o for out in outs for o in out]
    ref = prepare_batch(fr, cfg, estimate_rate(fr.t))
    batch = inverse_dynamics(cfg.body, ref.states, ref.contact, None, **cfg.id_params)
    assert tail == [] and len(done) == len(ref.states) and stage.join.evicted == 0
    np.testing.assert_allclose(np.concatenate([o.id.joint_moment for o in done]),
                               batch.joint_moment, rtol=1e-9, atol=1e-9)
    first = FrameDynamics(params)
    head = [o for p in parts[:cut] for o in first.step(p)]
    assert first.join.held                                   # frames waiting for a contact
    second = FrameDynamics.from_state(params, first.state)
    got = head + [o for p in parts[cut:] for o in second.step(p)]
    np.testing.assert_array_equal(np.concatenate([o.id.joint_power for o in got]),
                                  np.concatenate([o.id.joint_power for o in done]))
    assert [o.parts.get("frame") for o in got] == [o.parts.get("frame") for o in done]
