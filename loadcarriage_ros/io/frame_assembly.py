"""Group per-body mocap samples into camera frames by time, as real drivers stamp them (no rclpy).

What the drivers put in ``header.stamp`` (read in their sources):

* vrpn_mocap (alvinsunyixiao/vrpn_mocap, ``src/tracker.cpp``, ``Tracker::HandlePose``):
  ``msg.header.stamp = tracker->get_clock()->now()`` inside the VRPN change handler, which runs
  from ``MainLoop`` on a wall timer of ``update_freq`` (default 100 Hz, ``src/client.cpp``). So
  a stamp is the time the driver's loop handled that body, not the camera's capture time: the
  13 bodies of one camera frame carry 13 different stamps, quantised to the loop's ticks (with a
  60 Hz camera and a 100 Hz loop consecutive frames are 10 or 20 ms apart), and with a camera
  faster than the loop two frames of one body can be handled in one tick, microseconds apart.
* natnet_ros2 (L2S-lab/natnet_ros2, ``src/natnet_ros2.cpp``, ``NatNetNode::process_rigid_body``):
  ``header.stamp = get_clock()->now()`` (minus the reported latency with ``remove_latency``),
  per body, while walking the frame's rigid bodies; ``frame_id`` = ``global_frame`` ("world").
* mocap4r2 drivers publish one ``RigidBodies`` / ``Markers`` array per camera frame with the
  system's ``frame_number``: there the frame is given and only its time needs a clock.

So a frame is found by time, never by identical stamps:

1. **Clustering.** A sample joins the open frame nearest in time (mean of its stamps) that has
   no sample of that body yet, if within ``join_tol`` (default 0.35 frame periods); of two
   near-equal candidates the older (a body appears once per camera frame, and DDS keeps each
   topic in order, so a second sample of a body opens the next frame even when both carry
   almost the same stamp). Why 0.35: with vrpn_mocap's 100 Hz loop and a 60 Hz camera,
   consecutive frames are stamped at least one loop (10 ms = 0.6 periods) apart, and a sample
   deviates from its frame's mean by its jitter and spread; 0.35 periods keeps the frames
   apart while those stay below about 0.25 periods (4 ms at 60 Hz). A frame that lands on the
   grid slot of the frame before it is a straggler of that frame (``stray_samples``). A
   sample further than ``join_tol`` from an open frame that it continues in the driver's
   handling order (learned from complete frames) is the rest of a frame the driver paused in,
   and is merged into it on release (``merged_splits``). With a
   frame number (mocap4r2) the frame number is the cluster key, and the index advances by the
   frame numbers' difference, or by the grid's count of periods when that is larger (a driver
   that numbers only the frames it received, as mocap4r2_optitrack_driver does, hides drops;
   ``frame_number_behind``).
2. **Release.** A frame is released as soon as it holds every body (no added latency), when a
   later frame is released (frames leave in order), when the stream has moved ``timeout_s``
   past it (stream time, see ``poll``), after ``quiet_s`` without any sample, or when more
   than ``max_open`` frames are open.
3. **Frame grid locked to the stream.** The released frame's time is the median of its stamps.
   Stamps are delivery times, capture + a delay >= 0, so the grid time = a + b * k is the
   lower envelope of the last ``fit_window`` frames' (grid index k, median stamp) (``_grid``),
   and a frame's index is the latest slot its stamp allows (``_upper``); a dropped camera frame
   shows as a skipped index (held until ``confirm_frames`` later frames confirm it: a late
   delivery looks the same), and a slowly drifting camera rate is followed by b. The frame is published at its
   grid time a + b k (smooth, on the driver's clock; consecutive frames a whole number of
   periods apart, ``grid_held`` when an offset shift was held back) with the grid index as
   frame number. Without a frame number the grid can only tell frames apart while the
   driver's delivery delays stay within a period: keep vrpn_mocap's ``update_freq`` at least
   twice the camera rate (its 100 Hz default suits cameras up to 50-60 Hz).

Counted in ``stats``: frames (released), complete / incomplete, samples, late samples (of a
frame already released), duplicate samples (same body twice in a numbered frame), skipped grid
indices (dropped camera frames), residuals of the stamps about the grid (RMS, max, in ms),
frames off the grid (a stamp outside [-margin, 1 - margin] periods of its slot: near the limit
of telling frames apart), relocks (the grid restarted after more than ``relock_s`` without
frames), crowded frames (delivered with the frame before), late frames (a suspected skip that
the next frame did not confirm), merged splits, stray samples, and ``frame_number_behind`` /
``time_cannot_count`` (numbered frames, step 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..core._jit import kernel


# -- the grid fit as compiled kernels (core/_jit.kernel) ---------------------------------------
# The fit is the one FrameAssembler._grid documents, computed over the fit window held in a
# contiguous buffer (no list -> array conversion per frame) in compiled loops; each percentile is
# numpy's default ('linear', Hyndman & Fan method 7: virtual index (n - 1) q, numpy's _lerp), so
# the grid is bit for bit np.percentile's (test_frame_assembly compares them). The grid is
# recomputed once per frame placed on it (the window changes only then), not once per use.

@kernel
def _pct_linear(x: np.ndarray, q: float) -> float:
    """np.percentile(x, 100 q) (method 'linear') of a float64 array without NaN: index
    v = (n - 1) q between the sorted values i = floor(v) and i + 1, weight g = v - i, and
    numpy's _lerp (a + (b - a) g, or b - (b - a)(1 - g) when g >= 0.5). The two order
    statistics by selection (a partition of a copy at i, then the least value above it): O(n)."""
    n = x.size
    v = (n - 1) * q
    if v >= n - 1:
        return np.max(x)
    i = int(math.floor(v))
    g = v - i
    s = np.partition(x, i)
    lo, hi = s[i], np.min(s[i + 1:])
    d = hi - lo
    if g >= 0.5:
        return hi - d * (1.0 - g)
    return lo + d * g


@kernel
def _grid_fit(k: np.ndarray, t: np.ndarray, period: float, slope_fit: int, lo: float,
              hi: float):
    """(a, b, clamped) of the grid t = a + b k over the window (k, t): the lower-envelope slope
    (two passes of the 10th percentiles of the residuals of the older and the newer half,
    ``len >= slope_fit``, clamped to [lo, hi]) and offset (10th percentile); see
    FrameAssembler._grid. Means of k are exact (integer grid indices)."""
    n = k.size
    k0, t0 = k[n - 1], t[n - 1]
    b = period
    clamped = 0
    r = np.empty(n)
    if n >= slope_fit and n >= 2:
        h = n // 2
        s1 = 0.0
        for j in range(h):
            s1 += k[j]
        s2 = 0.0
        for j in range(h, n):
            s2 += k[j]
        dk = s2 / (n - h) - s1 / h
        for _ in range(2):
            for j in range(n):
                r[j] = (t[j] - t0) - b * (k[j] - k0)
            q1 = _pct_linear(r[:h], 0.1)
            q2 = _pct_linear(r[h:], 0.1)
            if dk > 0:
                b += (q2 - q1) / dk
        if not (lo <= b <= hi):
            clamped = 1
        b = min(max(b, lo), hi)
    for j in range(n):
        r[j] = (t[j] - t0) - b * (k[j] - k0)
    a = t0 + _pct_linear(r, 0.1) - b * k0
    return a, b, clamped


@kernel
def _delay_spread(k: np.ndarray, t: np.ndarray, a: float, b: float) -> float:
    """90th minus 10th percentile of the residuals t - (a + b k) (FrameAssembler._time_can_count)."""
    n = k.size
    r = np.empty(n)
    for j in range(n):
        r[j] = t[j] - (a + b * k[j])
    return _pct_linear(r, 0.9) - _pct_linear(r, 0.1)


def _median_of_ints(v) -> float:
    """np.median of a list of integers (stamps, ns) without building an array: the middle
    value, or the mean of the two middle ones as numpy takes it (each as float64, summed, / 2)."""
    s = sorted(v)
    n = len(s)
    m = n // 2
    if n % 2:
        return float(s[m])
    return (float(s[m - 1]) + float(s[m])) / 2.0


_compiled = False


def _compile_grid_kernels() -> None:
    """Compile the grid kernels once per process (at the first assembler's construction, not at
    its first live frame; numba's on-disk cache makes later processes load them)."""
    global _compiled
    if not _compiled:
        k = np.arange(4.0)
        _grid_fit(k, k * 10.0, 10.0, 2, 9.0, 11.0)
        _delay_spread(k, k * 10.0, 0.0, 10.0)
        _compiled = True


class _FitWindow:
    """The last ``cap`` (grid index, median stamp) pairs as two contiguous float64 views: a
    buffer of twice the window, the newest at the end, shifted back once per ``cap`` appends
    (O(1) amortised, no per-frame copy)."""

    def __init__(self, cap: int):
        self.cap = max(1, int(cap))
        self._k = np.empty(2 * self.cap)
        self._t = np.empty(2 * self.cap)
        self._end = 0
        self.n = 0
        self.version = 0

    def append(self, k: float, t: float) -> None:
        if self._end == self._k.size:
            s = self._end - self.n
            self._k[:self.n] = self._k[s:self._end]
            self._t[:self.n] = self._t[s:self._end]
            self._end = self.n
        self._k[self._end] = k
        self._t[self._end] = t
        self._end += 1
        self.n = min(self.n + 1, self.cap)
        self.version += 1

    def clear(self) -> None:
        self._end = self.n = 0
        self.version += 1

    def __len__(self) -> int:
        return self.n

    def __bool__(self) -> bool:
        return self.n > 0

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return self._k[self._end - self.n:self._end], self._t[self._end - self.n:self._end]


@dataclass
class AssembledFrame:
    """One camera frame: grid index and time (ns, driver clock), the samples by body index."""

    index: int
    t_ns: int
    samples: dict[int, tuple]
    complete: bool
    stamp_spread_ns: int          # max - min stamp of its samples
    frame_number: int | None = None


@dataclass
class _Open:
    first_recv: float
    stamps: dict[int, int] = field(default_factory=dict)
    samples: dict[int, tuple] = field(default_factory=dict)
    frame_number: int | None = None
    # the bodies of the camera frame this cluster belongs to: its own, or shared with the
    # cluster it continues (a frame split by a pause of the driver, see FrameAssembler.add)
    group: set = field(default_factory=set)

    def centre(self) -> float:
        v = list(self.stamps.values())
        return sum(v) / len(v)


class FrameAssembler:
    """Per-body samples in, camera frames out (module docstring)."""

    def __init__(self, n_bodies: int, rate_hz: float, *, timeout_s: float = 0.1,
                 join_tol: float = 0.35, max_open: int = 32, fit_window: int = 600,
                 relock_s: float = 1.0, min_fit: int = 60, max_drift: float = 0.005,
                 slope_fit: int = 300,
                 tie_s: float = 0.001, margin: float = 0.25, merge_tol: float = 0.75,
                 confirm_frames: int = 3, quiet_s: float | None = None):
        if n_bodies < 1 or not rate_hz > 0:
            raise ValueError(f"FrameAssembler: n_bodies {n_bodies}, rate_hz {rate_hz}")
        self.S = int(n_bodies)
        self.period_ns = 1e9 / float(rate_hz)
        self.timeout_s = float(timeout_s)
        self.join_ns = float(join_tol) * self.period_ns
        self.max_open = int(max_open)
        self.relock_ns = float(relock_s) * 1e9
        self.min_fit, self.max_drift = int(min_fit), float(max_drift)
        self.slope_fit = max(int(slope_fit), self.min_fit)
        self.tie_ns = float(tie_s) * 1e9
        self.margin = float(margin)
        self.merge_ns = float(merge_tol) * self.period_ns
        self.confirm_frames = int(confirm_frames)
        self.quiet_s = max(0.5, 4 * self.timeout_s) if quiet_s is None else float(quiet_s)
        self._nq: list[tuple[_Open, float]] = []   # numbered frames held for confirmation
        self._uq: list[tuple[_Open, float]] = []   # frames without numbers held likewise
        self._open: list[_Open] = []
        self.per_body = [0] * self.S            # samples received of each body
        self._fit = _FitWindow(fit_window)
        _compile_grid_kernels()
        self._grid_at: tuple[int, tuple[float, float]] | None = None   # (window version, grid)
        self._last_index: int | None = None
        self._last_stamp: float | None = None      # median stamp of the last released frame
        self._last_fn: int | None = None
        self._res_sq = 0.0
        self.stats = {"samples": 0, "frames": 0, "complete": 0, "incomplete": 0,
                      "late_samples": 0, "duplicate_samples": 0, "skipped_indices": 0,
                      "off_grid": 0, "relocks": 0, "rate_clamped": 0, "stray_samples": 0,
                      "crowded": 0, "late_frames": 0, "merged_splits": 0,
                      "frame_number_behind": 0, "time_cannot_count": 0, "grid_held": 0,
                      "residual_rms_ms": 0.0,
                      "residual_max_ms": 0.0, "spread_max_ms": 0.0, "period_ms": None}

    # -- input ------------------------------------------------------------------------------------
    def add(self, body: int, stamp_ns: int, sample: tuple, recv_s: float,
            frame_number: int | None = None) -> list[AssembledFrame]:
        """Take one sample of body ``body`` (0..S-1); return the frames released by it."""
        self.stats["samples"] += 1
        self._last_recv = recv_s
        self._newest_stamp = max(self._newest_stamp, stamp_ns)
        self.per_body[body] += 1
        if frame_number is not None:
            return self._add_numbered(body, stamp_ns, sample, recv_s, int(frame_number))
        if self._last_stamp is not None and (
                stamp_ns < self._last_stamp - self.join_ns or
                (stamp_ns <= self._last_stamp + self.join_ns and body not in self._last_bodies
                 and not self._open_near(stamp_ns))):
            self.stats["late_samples"] += 1     # belongs to a frame already released
            return []
        # the nearest open frame without this body (the oldest of near-ties: with a camera
        # faster than the driver's loop two frames can carry almost the same stamps)
        target, best = None, None
        for o in self._open:                    # oldest first
            d = abs(stamp_ns - o.centre())
            if body in o.group or d > self.join_ns:
                continue
            if best is None or d < best - self.tie_ns:
                target, best = o, d
        if target is None:
            target = _Open(first_recv=recv_s)
            parent = self._continued(body, stamp_ns)
            if parent is not None:
                target.group = parent.group     # the rest of a frame the driver paused in
            self._open.append(target)
            self._open.sort(key=lambda o: o.centre() if o.stamps else stamp_ns)
        target.stamps[body] = int(stamp_ns)
        target.samples[body] = sample
        target.group.add(body)
        return self._release_ready(target)

    def _continued(self, body: int, stamp_ns: int) -> "_Open | None":
        """The open frame a sample beyond ``join_tol`` continues, if any: a driver paused
        between two bodies of one frame (a preempted thread) stamps the rest later. Told from
        the next frame's first body (which the driver handles first) by the order the driver
        handles bodies in, learned from complete frames: a continuation comes later in that
        order than every body the frame has; within ``merge_tol`` periods."""
        if self._rank is None or self._ranked < 3:
            return None
        for o in reversed(self._open):
            if body in o.group or o.frame_number is not None or \
                    abs(stamp_ns - o.centre()) > self.merge_ns:
                continue
            if self._rank[body] > max(self._rank[b] for b in o.group):
                return o
            return None
        return None

    def _learn_order(self, o: _Open) -> None:
        """Running mean position of each body in the driver's handling order (by stamp)."""
        stamps = sorted(o.stamps.items(), key=lambda kv: kv[1])
        if stamps[-1][1] == stamps[0][1]:
            return                              # one stamp for all: no order to learn
        pos = np.empty(self.S)
        for r, (b, _s) in enumerate(stamps):
            pos[b] = r
        self._ranked += 1
        self._rank = pos if self._rank is None else self._rank + (pos - self._rank) / min(
            self._ranked, 50)

    def _open_near(self, stamp_ns: int) -> bool:
        return any(abs(stamp_ns - o.centre()) <= self.join_ns for o in self._open)

    def _add_numbered(self, body, stamp_ns, sample, recv_s, fn) -> list[AssembledFrame]:
        if self._last_fn is not None and fn <= self._last_fn:
            self.stats["late_samples"] += 1
            return []
        target = next((o for o in self._open if o.frame_number == fn), None)
        if target is None:
            target = _Open(first_recv=recv_s, frame_number=fn)
            self._open.append(target)
            self._open.sort(key=lambda o: o.frame_number)
        if body in target.stamps:
            self.stats["duplicate_samples"] += 1
            return []
        target.stamps[body] = int(stamp_ns)
        target.samples[body] = sample
        return self._release_ready(target)

    def _release_ready(self, touched: _Open) -> list[AssembledFrame]:
        out: list[AssembledFrame] = []
        if len(touched.stamps) == self.S:
            out += self._release_through(touched)
        while len(self._open) > self.max_open:
            out += self._release_through(self._open[0])
        return out

    def poll(self, now_s: float) -> list[AssembledFrame]:
        """Release the frames the stream has left behind, and all older ones.

        Timeouts run on the stream's own clock: a frame is due once a sample stamped
        ``timeout_s`` after it has arrived. A receiver that was starved for a while (a loaded
        PC) then finds its frames' remaining samples still queued, instead of releasing the
        frames half-filled. Only when no sample at all has arrived for ``quiet_s`` of receive
        time (default max(0.5 s, 4 timeouts): the stream paused or ended, not a starved
        receiver) is everything open released."""
        if self._last_recv is not None and now_s - self._last_recv > self.quiet_s:
            out = self._release_through(self._open[-1]) if self._open else []
        else:
            due = [o for o in self._open
                   if self._newest_stamp - o.centre() > self.timeout_s * 1e9]
            out = self._release_through(due[-1]) if due else []
        return out + self._release_held(now_s)

    def flush(self) -> list[AssembledFrame]:
        """End of stream: release every open frame."""
        out = self._release_through(self._open[-1]) if self._open else []
        return out + self._release_held(None)

    @property
    def pending(self) -> int:
        return len(self._open) + len(self._uq) + len(self._nq)

    # -- output -----------------------------------------------------------------------------------
    def _release_through(self, last: _Open) -> list[AssembledFrame]:
        i = self._open.index(last)
        batch, self._open = self._open[:i + 1], self._open[i + 1:]
        # the rest of a split frame (add, _continued) leaves with it
        groups = {id(o.group) for o in batch}
        rest = [o for o in self._open if id(o.group) in groups]
        if rest:
            batch += rest
            self._open = [o for o in self._open if id(o.group) not in groups]
        merged: list[_Open] = []
        heads: dict[int, _Open] = {}
        for o in batch:
            head = heads.get(id(o.group))
            if head is not None:
                head.stamps.update(o.stamps)
                head.samples.update(o.samples)
                self.stats["merged_splits"] += 1
                continue
            heads[id(o.group)] = o
            merged.append(o)
        out: list[AssembledFrame] = []
        for o in merged:
            out += self._place(o)
        return out

    def _grid(self) -> tuple[float, float] | None:
        """(a, b) of the grid: capture time of frame k = a + b k on the driver's clock.

        Stamps are delivery times, capture + a delay >= 0 (minus jitter): b is the slope of the
        lower envelope of (k, median stamp) over the last ``fit_window`` frames (nominal until
        ``slope_fit`` frames are in: over a few seconds a drift of 0.2 % moves the grid by less
        than the delivery jitter, so a slope fitted sooner follows the jitter; at most
        ``max_drift`` from nominal, since a camera clock drifts
        only slightly and a fit that wanders further has locked onto something else, e.g. the
        driver's loop period), and a the lower envelope (10th percentile) of t - b k."""
        if not self._fit:
            return None
        if self._grid_at is not None and self._grid_at[0] == self._fit.version:
            return self._grid_at[1]
        k, t = self._fit.arrays()
        lo, hi = self.period_ns * (1 - self.max_drift), self.period_ns * (1 + self.max_drift)
        a, b, clamped = _grid_fit(k, t, self.period_ns, self.slope_fit, lo, hi)
        if clamped:
            self.stats["rate_clamped"] += 1     # once per grid update (per frame placed)
        self._grid_at = (self._fit.version, (float(a), float(b)))
        return self._grid_at[1]

    def _upper(self, med: float) -> int:
        """The latest grid index a frame stamped ``med`` can have (its delay is >= 0, its jitter
        below ``margin`` periods)."""
        a, b = self._grid()
        return int(math.floor((med - a) / b + self.margin))

    def _place(self, o: _Open) -> list[AssembledFrame]:
        """Give a released frame its grid index (module docstring, step 3) and emit it; a frame
        whose stamp says that camera frames were skipped is held until ``confirm_frames`` later
        frames confirm the skip (or ``timeout_s`` passes), since a frame that the driver
        delivered late says the same."""
        if not o.stamps:
            return []
        med = _median_of_ints(o.stamps.values())
        st = self.stats
        out: list[AssembledFrame] = []
        if self._last_index is None:
            out.append(self._emit(o, med, 0))
            return out
        if o.frame_number is not None and self._last_fn is not None:
            # the frame number says how many frames passed; a driver that numbers the frames it
            # received (mocap4r2_optitrack_driver: frame_number_++ per callback) hides dropped
            # frames, which the time grid still shows: the larger of the two counts
            # (a frame whose stamp says more: held with the frames after it until
            # ``confirm_frames`` of them agree, since a late delivery says the same)
            cand = self._last_index + max(1, o.frame_number - self._last_fn)
            if self._nq or (self._time_can_count() and self._upper(med) > cand):
                self._nq.append((o, med))
                self._nq_since = self._nq_since if len(self._nq) > 1 else o.first_recv
                if len(self._nq) > self.confirm_frames:
                    out += self._resolve_numbered()
            else:
                out.append(self._emit(o, med, cand))
            return out
        if med - self._last_stamp > self.relock_ns:
            st["relocks"] += 1
            self._fit.clear()
            self._fit.append(self._last_index, self._last_stamp)
            out.append(self._emit(o, med, self._last_index + max(1, int(round(
                (med - self._last_stamp) / self.period_ns)))))
            return out
        if self._uq:                    # frames held behind a suspected skip
            self._uq.append((o, med))
            if len(self._uq) > self.confirm_frames:
                out += self._resolve_free()
            return out
        return out + self._place_free(o, med)

    def _place_free(self, o: _Open, med: float) -> list[AssembledFrame]:
        """Index of a frame without a frame number, from its stamp (step 3)."""
        st = self.stats
        u = self._upper(med)
        if u <= self._last_index:
            if not set(o.samples) & self._last_bodies:
                # on the grid slot of the frame before it, with only bodies that frame lacked:
                # stragglers of that frame (stamped further from it than join_tol)
                st["stray_samples"] += len(o.samples)
                return []
            st["crowded"] += 1          # delivered together with the frame before it
            return [self._emit(o, med, self._last_index + 1)]
        if u == self._last_index + 1:
            return [self._emit(o, med, u)]
        # the stamp says camera frames were skipped; a frame the driver delivered late says the
        # same: held with the frames after it until ``confirm_frames`` of them agree
        self._uq = [(o, med)]
        self._uq_since = o.first_recv
        return []

    def _resolve_free(self, *, all_: bool = False) -> list[AssembledFrame]:
        """Emit the oldest held frame without a frame number: the skip its stamp suggests is
        taken only as far as every frame after it confirms (each later frame p places it at
        most at its own slot - p: lateness only ever adds), then place the rest again."""
        st = self.stats
        out: list[AssembledFrame] = []
        while self._uq:
            (h, hmed), rest = self._uq[0], self._uq[1:]
            ev = min([self._upper(hmed)] + [self._upper(m) - p
                                            for p, (_o, m) in enumerate(rest, 1)])
            if len(rest) < self.confirm_frames and not all_:
                break
            fallback = self._last_index + 1
            if ev > fallback:
                idx = ev
            else:
                idx = fallback
                st["late_frames"] += 1
            self._uq = []
            out.append(self._emit(h, hmed, idx))
            for o, m in rest:
                if self._uq:
                    self._uq.append((o, m))
                else:
                    out += self._place_free(o, m)
            if not all_ and len(self._uq) <= self.confirm_frames:
                break
        return out

    def _emit(self, o: _Open, med: float, index: int) -> AssembledFrame:
        st = self.stats
        if self._last_index is not None and index > self._last_index + 1:
            st["skipped_indices"] += index - self._last_index - 1
        self._fit.append(index, med)
        a, b = self._grid()
        t_ns = a + b * index
        res = med - t_ns
        n = st["frames"] + 1
        self._res_sq += res * res
        st["residual_rms_ms"] = math.sqrt(self._res_sq / n) * 1e-6
        st["residual_max_ms"] = max(st["residual_max_ms"], abs(res) * 1e-6)
        if res > (1.0 - self.margin) * b or res < -self.margin * b:
            st["off_grid"] += 1
        st["period_ms"] = b * 1e-6
        # grid times advance by whole periods (the kinematics checks the intervals): a shift
        # of the grid's offset between two frames is not passed on to the frame times
        if self._last_t is not None:
            steps = index - self._last_index
            if abs((t_ns - self._last_t) - steps * b) > 0.1 * b:
                t_ns = self._last_t + steps * b
                st["grid_held"] += 1
        self._last_t = t_ns
        self._last_index, self._last_stamp = index, med
        self._last_bodies = frozenset(o.samples)
        if o.frame_number is not None:
            self._last_fn = o.frame_number
        stamps = sorted(o.stamps.values())
        spread = stamps[-1] - stamps[0]
        st["spread_max_ms"] = max(st["spread_max_ms"], spread * 1e-6)
        st["frames"] += 1
        complete = len(o.samples) == self.S
        st["complete" if complete else "incomplete"] += 1
        if complete and o.frame_number is None:
            self._learn_order(o)
        return AssembledFrame(index=index, t_ns=int(round(t_ns)), samples=dict(o.samples),
                              complete=complete, stamp_spread_ns=int(spread),
                              frame_number=o.frame_number)

    def _time_can_count(self) -> bool:
        """Whether the stamps can count frames: at least ``min_fit`` frames on the grid and
        their delivery delays spread (10th to 90th percentile) over less than half a period. A
        driver that polls slower than the camera (120 Hz camera, 100 Hz loop) spreads them over
        more than a period; then the frame numbers alone count."""
        if len(self._fit) < self.min_fit:
            return False
        a, b = self._grid()
        k, t = self._fit.arrays()
        ok = float(_delay_spread(k, t, a, b)) < 0.5 * b
        if not ok:
            self.stats["time_cannot_count"] += 1
        return ok

    def _resolve_numbered(self, *, all_: bool = False) -> list[AssembledFrame]:
        """Emit the oldest held numbered frame: its index is the frame numbers' count, raised
        to what the time grid says only when every frame after it says so too (the least of
        their implied indices: lateness only ever adds), then any frames after it that are
        not themselves suspicious."""
        out: list[AssembledFrame] = []
        st = self.stats
        while self._nq:
            h, hmed = self._nq[0]
            cand = self._last_index + max(1, h.frame_number - self._last_fn)
            ev = min([self._upper(hmed)] + [self._upper(m) - (o.frame_number - h.frame_number)
                                            for o, m in self._nq[1:]])
            if ev > cand and len(self._nq) <= self.confirm_frames and not all_:
                break                   # still waiting for the frames that would confirm it
            if ev > cand:
                st["frame_number_behind"] += 1
                cand = ev
            elif self._upper(hmed) > cand:
                st["late_frames"] += 1
            self._nq.pop(0)
            out.append(self._emit(h, hmed, cand))
        return out

    def _release_held(self, now_s: float | None) -> list[AssembledFrame]:
        out: list[AssembledFrame] = []
        if self._nq and (now_s is None or now_s - self._nq_since > self.timeout_s):
            out += self._resolve_numbered(all_=True)
        while self._uq and (now_s is None or now_s - self._uq_since > self.timeout_s):
            out += self._resolve_free(all_=True)
        return out

    _last_t: float | None = None
    _uq: list = []                      # (instances set their own; see _place_free)
    _uq_since: float = 0.0
    _nq_since: float = 0.0
    _last_recv: float | None = None
    _rank: np.ndarray | None = None
    _ranked: int = 0
    _newest_stamp: float = float("-inf")
    _last_bodies: frozenset = frozenset()

    def summary(self) -> str:
        """One line on how well the frames were assembled (for logs and 'no valid frames')."""
        s = self.stats
        return (f"{s['complete']} of {s['frames']} frames complete from {s['samples']} samples; "
                f"{s['late_samples']} late, {s['skipped_indices']} camera frames skipped, "
                f"grid residual {s['residual_rms_ms']:.2f} ms RMS (max "
                f"{s['residual_max_ms']:.2f} ms), {s['off_grid']} off the grid")
