"""Screening of raw segment frames for jumps (marker swaps, mislabelled markers), before filtering.

A marker swap or a mislabelled marker makes a segment's endpoints jump: its length departs from
the segment's recent length, or an endpoint moves faster than a body point can. Such a segment's
endpoints in that frame are replaced by NaN (unseen), so the kinematics fills them as a gap (up
to ``max_gap`` frames) or marks the frames invalid; nothing is invented and every rejection is
counted per segment.

Rules, per segment and frame (streaming and batch run the same ``FrameScreen.step``):
  * length jump: |L - L_ref| > max(length_tol_m, length_tol_frac * L_ref), with L_ref the median
    of the last ``history`` accepted lengths (no length test before ``min_history`` of them);
  * speed jump: an endpoint moved more than ``max_speed`` * (t - t_last) from its last accepted
    position (t_last: that segment's last accepted frame);
  * flip: the segment's angle turned by more than ``max_omega`` * (t - t_last) (a heel-toe or
    proximal-distal swap turns it by 180 deg while keeping its length).
The first frames of a segment are accepted as they are (nothing to compare with).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from .errors import ConfigError
from .types import SegmentFrames


class FrameScreen:
    def __init__(self, n_segments: int, *, length_tol_frac: float = 0.15,
                 length_tol_m: float = 0.03, max_speed: float = 12.0, max_omega: float = 40.0,
                 history: int = 31, min_history: int = 5):
        for name, v in (("length_tol_frac", length_tol_frac), ("length_tol_m", length_tol_m),
                        ("max_speed", max_speed), ("max_omega", max_omega)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"screening: {name} = {v!r}, expected a number > 0")
        if not (isinstance(history, int) and history >= 1 and isinstance(min_history, int)
                and 1 <= min_history <= history):
            raise ConfigError(f"screening: history {history!r} / min_history {min_history!r}, "
                              "expected integers with 1 <= min_history <= history")
        self.S = int(n_segments)
        self.frac, self.tol_m, self.vmax = float(length_tol_frac), float(length_tol_m), \
            float(max_speed)
        self.wmax = float(max_omega)
        self.min_history = min_history
        self._len = [deque(maxlen=history) for _ in range(self.S)]
        self._last_p = np.full((self.S, 2), np.nan)
        self._last_d = np.full((self.S, 2), np.nan)
        self._last_t = np.full(self.S, np.nan)
        self.rejected = np.zeros(self.S, int)        # per segment: frames rejected
        self.reasons = {"length": 0, "speed": 0, "flip": 0}
        self._last_th = np.full(self.S, np.nan)

    def step(self, t: float, proximal: np.ndarray, distal: np.ndarray):
        """Screen one frame: returns (proximal, distal) copies with rejected segments NaN."""
        p = np.array(proximal, float, copy=True).reshape(self.S, 2)
        d = np.array(distal, float, copy=True).reshape(self.S, 2)
        for i in range(self.S):
            pi, di = p[i], d[i]
            if not (np.isfinite(pi).all() and np.isfinite(di).all()):
                continue
            L = math.hypot(di[0] - pi[0], di[1] - pi[1])
            bad = None
            hist = self._len[i]
            if len(hist) >= self.min_history:
                ref = float(np.median(hist))
                if abs(L - ref) > max(self.tol_m, self.frac * ref):
                    bad = "length"
            th = math.atan2(di[1] - pi[1], di[0] - pi[0])
            if bad is None and math.isfinite(self._last_t[i]):
                dt = t - self._last_t[i]
                reach = self.vmax * dt
                if (math.hypot(*(pi - self._last_p[i])) > reach or
                        math.hypot(*(di - self._last_d[i])) > reach):
                    bad = "speed"
                else:
                    turn = abs((th - self._last_th[i] + math.pi) % (2 * math.pi) - math.pi)
                    if turn > self.wmax * dt:
                        bad = "flip"
            if bad is not None:
                self.rejected[i] += 1
                self.reasons[bad] += 1
                p[i] = d[i] = np.nan
                continue
            hist.append(L)
            self._last_p[i], self._last_d[i], self._last_t[i] = pi, di, t
            self._last_th[i] = th
        return p, d

    @property
    def total_rejected(self) -> int:
        return int(self.rejected.sum())


def screen_frames(frames: SegmentFrames, **params) -> tuple[SegmentFrames, FrameScreen]:
    """Batch form: every frame through one FrameScreen (identical to streaming)."""
    scr = FrameScreen(len(frames.names), **params)
    prox = np.empty_like(frames.proximal)
    dist = np.empty_like(frames.distal)
    for k in range(len(frames)):
        prox[k], dist[k] = scr.step(float(frames.t[k]), frames.proximal[k], frames.distal[k])
    return SegmentFrames(t=frames.t, names=frames.names, proximal=prox, distal=dist,
                         floor_y=frames.floor_y), scr
