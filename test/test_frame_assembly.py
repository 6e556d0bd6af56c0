"""Frame assembly without DDS: the driver's delivery schedule (io/driver_model.py) played through
the assembler with the stamps vrpn_mocap would put on each body (poll time + offsets)."""

from __future__ import annotations

import numpy as np
import pytest

from loadcarriage_ros.io.driver_model import DriverFaults, DriverSchedule
from loadcarriage_ros.io.frame_assembly import FrameAssembler

EPOCH = 1_765_000_000.0


def _play(n, rate, faults=None, *, update_freq=100.0, starve=0.0, seed=0, numbered=False,
          S=13):
    """Frames out, assembler, schedule. Each sample carries its true frame index."""
    sch = DriverSchedule(n, S, rate, faults)
    fa = FrameAssembler(S, rate)
    rng = np.random.default_rng(seed)
    out, e, count = [], 0.0, 0
    while not sch.done:
        e += 1.0 / update_freq
        late = rng.uniform(0.012, 0.03) if rng.random() < starve else rng.uniform(0, 0.001)
        now = e + late
        for k, bodies in sch.poll(now):
            # numbered="system": the camera's frame number; "counter": the driver's count of
            # frames received (mocap4r2_optitrack_driver), which hides dropped frames
            fn = None if not numbered else (k if numbered == "system" else count)
            count += 1
            for b in bodies:
                st = int(round((EPOCH + now + sch.stamp_offset(k, b)) * 1e9))
                out += fa.add(b, st, (k,), now, frame_number=fn)
        out += fa.poll(now)
    out += fa.flush()
    return out, fa, sch


def _truth(f):
    ks = {v[0] for v in f.samples.values()}
    assert len(ks) == 1, f"frame {f.index} mixes camera frames {sorted(ks)}"
    return ks.pop()


@pytest.mark.parametrize("rate,update_freq", [(60.0, 100.0), (100.0, 250.0), (120.0, 250.0)])
def test_clean_stream_gives_every_camera_frame_once_with_its_index(rate, update_freq):
    out, fa, _ = _play(1200, rate, update_freq=update_freq)
    assert [f.index for f in out] == list(range(1200))
    assert [_truth(f) for f in out] == list(range(1200))
    assert all(f.complete for f in out) and fa.stats["skipped_indices"] == 0
    # the grid follows the camera's period and is strictly increasing
    assert fa.stats["period_ms"] == pytest.approx(1e3 / rate, rel=1e-3)
    t = np.array([f.t_ns for f in out])
    assert np.all(np.diff(t) > 0)


def test_camera_faster_than_the_driver_loop_two_frames_in_one_poll():
    """120 Hz camera, vrpn_mocap's default 100 Hz loop: some polls carry two frames of each
    body with the same stamps; the body rule keeps them apart."""
    out, fa, _ = _play(1200, 120.0, update_freq=100.0)
    assert len(out) == 1200 and all(f.complete for f in out)
    assert [_truth(f) for f in out] == list(range(1200))
    assert fa.stats["crowded"] > 0


def test_faults_are_counted_and_complete_frames_are_exact():
    faults = DriverFaults(drop_frames=0.01, missing_bodies=0.005, jitter_s=0.002,
                          spread_s=0.001, drift=0.002, seed=3)
    out, fa, sch = _play(3000, 60.0, faults)
    st = fa.stats
    assert st["skipped_indices"] == sch.counts()["dropped_frames"] > 0
    truth = [_truth(f) for f in out]
    assert [f.index - out[0].index for f in out] == [k - truth[0] for k in truth]
    sent = 3000 - sch.counts()["dropped_frames"]
    with_missing = int(sch.missing.any(axis=1).sum())
    assert st["frames"] == sent and st["incomplete"] == with_missing
    assert st["period_ms"] == pytest.approx(1e3 / 60.0 / 1.002, rel=5e-4)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_starved_driver_loop_delivers_late_but_every_frame_keeps_its_slot(seed):
    """3 % of the driver's polls 12-30 ms late (a loaded lab PC): late frames are held until
    the frames after them show they were late, not dropped; every frame keeps its slot."""
    out, fa, _ = _play(3000, 60.0, starve=0.03, seed=seed)
    truth = np.array([_truth(f) for f in out])
    idx = np.array([f.index for f in out])
    assert len(out) == 3000 and np.array_equal(idx, truth)
    assert fa.stats["skipped_indices"] == 0 and fa.stats["late_frames"] > 0


def test_drops_in_a_starved_stream_are_all_counted():
    """Drops and a starved driver loop together: every dropped frame is counted; a frame next
    to both may be put a slot off for a moment (at most 0.2 % of frames here)."""
    out, fa, sch = _play(3000, 60.0, DriverFaults(drop_frames=0.01, seed=2), starve=0.03,
                         seed=1)
    assert fa.stats["skipped_indices"] == sch.counts()["dropped_frames"] > 20
    err = np.array([f.index for f in out]) - np.array([_truth(f) for f in out])
    assert np.count_nonzero(err - err[0]) <= 0.002 * len(out)


def test_frame_numbers_give_the_frames_directly():
    faults = DriverFaults(drop_frames=0.02, jitter_s=0.004, seed=5)
    out, fa, sch = _play(1000, 120.0, faults, numbered="system", starve=0.05)
    assert [f.index - out[0].index for f in out] == [_truth(f) - _truth(out[0]) for f in out]
    assert fa.stats["skipped_indices"] == sch.counts()["dropped_frames"]


def test_a_driver_counter_that_hides_drops_is_corrected_by_the_time_grid():
    faults = DriverFaults(drop_frames=0.01, seed=4)
    out, fa, sch = _play(2000, 60.0, faults, numbered="counter", update_freq=1000.0)
    assert sch.counts()["dropped_frames"] > 0
    assert [f.index - out[0].index for f in out] == [_truth(f) - _truth(out[0]) for f in out]
    assert fa.stats["skipped_indices"] == sch.counts()["dropped_frames"]
    assert fa.stats["frame_number_behind"] == sch.counts()["dropped_frames"]


def test_late_and_duplicate_samples_are_counted_not_used():
    fa = FrameAssembler(3, 100.0, timeout_s=0.05, quiet_s=0.05)
    t0 = int(EPOCH * 1e9)
    assert fa.add(0, t0, ("a",), 0.0) == [] and fa.add(1, t0 + 1000, ("b",), 0.0) == []
    (f,) = fa.poll(0.1)                          # body 2 never came within the timeout
    assert not f.complete and f.index == 0 and set(f.samples) == {0, 1}
    assert fa.add(2, t0 + 2000, ("late",), 0.11) == []
    assert fa.stats["late_samples"] == 1 and fa.pending == 0
    fa2 = FrameAssembler(2, 100.0)
    fa2.add(0, t0, ("a",), 0.0, frame_number=7)
    fa2.add(0, t0, ("a",), 0.0, frame_number=7)
    assert fa2.stats["duplicate_samples"] == 1
    fa2.add(1, t0, ("b",), 0.0, frame_number=7)
    fa2.add(1, t0, ("b",), 0.0, frame_number=6)
    assert fa2.stats["late_samples"] == 1


def test_a_driver_paused_between_two_bodies_of_a_frame_gives_one_frame():
    """2 % of frames: the driver thread is preempted for 8 ms between two bodies, so the rest
    of the frame is stamped half a period later (and 0.5 % bodies missing besides): the rest is
    recognised by the driver's body order and merged, no frame mixes camera frames."""
    # (the handler's own time per body spreads a frame's stamps over 0.5 ms, as now() per body
    # does in vrpn_mocap; the first frames are never faulty: the order is learned from them)
    faults = DriverFaults(pauses=0.02, pause_s=0.008, missing_bodies=0.005, spread_s=0.0005,
                          seed=8)
    out, fa, sch = _play(3000, 60.0, faults)
    assert sch.counts()["paused_frames"] > 30
    truth = [_truth(f) for f in out]
    assert truth == list(range(3000)) and [f.index for f in out] == truth
    assert fa.stats["merged_splits"] > 0
    assert fa.stats["incomplete"] == int(sch.missing.any(axis=1).sum())


# -- the grid fit: compiled kernels over a contiguous window == the numpy batch fit they replace --

def _grid_batch(k, t, period, slope_fit, max_drift):
    """The batch fit FrameAssembler._grid computed before the kernels (np.percentile over
    arrays built from the window every call), kept here as the reference."""
    k = np.asarray(k, float)
    t = np.asarray(t, float)
    k0, t0 = k[-1], t[-1]
    b = period
    if len(k) >= slope_fit:
        h = len(k) // 2
        for _ in range(2):
            r = (t - t0) - b * (k - k0)
            q1, q2 = np.percentile(r[:h], 10), np.percentile(r[h:], 10)
            dk = float(np.mean(k[h:]) - np.mean(k[:h]))
            if dk > 0:
                b += float(q2 - q1) / dk
        b = min(max(b, period * (1 - max_drift)), period * (1 + max_drift))
    a = t0 + float(np.percentile((t - t0) - b * (k - k0), 10)) - b * k0
    return a, b


@pytest.mark.parametrize("n", [1, 2, 3, 59, 60, 299, 300, 301, 600])
@pytest.mark.parametrize("seed", [0, 1])
def test_grid_kernel_equals_the_numpy_batch_fit_bit_for_bit(n, seed):
    """Same arithmetic in the same order and numpy's 'linear' percentile rule: equal, not close
    (the grid times are rounded to ns and the indices floor()ed, so any difference could
    change a decision)."""
    from loadcarriage_ros.io.frame_assembly import _delay_spread, _grid_fit
    rng = np.random.default_rng(seed)
    period = 1e9 / 125.0 * (1 + 0.002 * seed)
    k = np.cumsum(rng.integers(1, 3, n)).astype(float) + 10_000.0    # skipped indices too
    late = np.where(rng.random(n) < 0.1, rng.uniform(0, 2e7, n), rng.uniform(0, 1e6, n))
    t = np.round(EPOCH * 1e9 + k * period + late)
    for slope_fit in (1, 60, 300):
        for drift in (0.005, 1e-5):              # 1e-5: the clamp is hit
            a, b, _c = _grid_fit(k, t, 8e6, slope_fit, 8e6 * (1 - drift), 8e6 * (1 + drift))
            if n >= 2 or slope_fit > 1:          # (the batch fit fails on one point, slope on)
                assert (a, b) == _grid_batch(k, t, 8e6, slope_fit, drift)
            r = t - (a + b * k)
            assert _delay_spread(k, t, a, b) == float(np.percentile(r, 90) - np.percentile(r, 10))


def test_fit_window_holds_the_last_entries_in_order_across_its_shifts():
    from loadcarriage_ros.io.frame_assembly import _FitWindow
    from collections import deque
    w, ref = _FitWindow(7), deque(maxlen=7)
    for i in range(40):
        w.append(i, 10.0 * i + 0.5)
        ref.append((i, 10.0 * i + 0.5))
        k, t = w.arrays()
        assert list(zip(k, t)) == list(ref) and len(w) == len(ref)
        if i == 20:
            w.clear()
            ref.clear()
            assert not w and w.arrays()[0].size == 0


def test_median_of_integer_stamps_is_numpys():
    from loadcarriage_ros.io.frame_assembly import _median_of_ints
    rng = np.random.default_rng(3)
    for n in range(1, 16):
        v = [int(x) for x in rng.integers(1_765_000_000_000_000_000, 1_765_000_000_100_000_000, n)]
        assert _median_of_ints(v) == float(np.median(v))


def test_the_grid_is_computed_once_per_frame_placed():
    """Cached per window version: the fit runs once per frame placed on the grid, however many
    times the placement asks for it."""
    import loadcarriage_ros.io.frame_assembly as FA
    calls = []
    orig = FA._grid_fit
    try:
        FA._grid_fit = lambda *a: calls.append(1) or orig(*a)
        out, fa, _ = _play(400, 120.0, update_freq=250.0, numbered="counter")
    finally:
        FA._grid_fit = orig
    assert len(out) == 400 and len(calls) <= fa.stats["frames"]
