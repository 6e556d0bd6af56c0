"""Data types that cross module boundaries inside the core (and out to io, ros, viz).

Conventions (the paper's sagittal frame, MODEL.md "Frames and segments"):
  * global X forward (direction of progression), Y up, Z = X x Y (to the subject's right);
  * angles counter-clockwise about +Z, measured from +X, radians;
  * SI units: metres, seconds, kilograms, newtons, N*m;
  * a 2-D cross product ``a x b`` means the Z component ``a_x b_y - a_y b_x``.

Arrays carry a leading frame axis N; the streaming forms use N = 1 and the same functions.
A segment's axis points from its proximal to its distal endpoint, so the trunk (omphalion ->
C7) is at about +90 deg when upright and a foot (heel -> 2nd metatarsal) at about 0 deg.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import DataError

#: The 13 segments of the paper's model, in a fixed canonical order.
SEGMENTS: tuple[str, ...] = (
    "head", "trunk", "pelvis",
    "humerus_r", "humerus_l", "forearm_r", "forearm_l",
    "thigh_r", "thigh_l", "shank_r", "shank_l", "foot_r", "foot_l",
)

#: The 12 joints as (name, parent segment, child segment), parent nearer the pelvis.
JOINTS: tuple[tuple[str, str, str], ...] = (
    ("neck", "trunk", "head"),
    ("waist", "pelvis", "trunk"),
    ("shoulder_r", "trunk", "humerus_r"),
    ("shoulder_l", "trunk", "humerus_l"),
    ("elbow_r", "humerus_r", "forearm_r"),
    ("elbow_l", "humerus_l", "forearm_l"),
    ("hip_r", "pelvis", "thigh_r"),
    ("hip_l", "pelvis", "thigh_l"),
    ("knee_r", "thigh_r", "shank_r"),
    ("knee_l", "thigh_l", "shank_l"),
    ("ankle_r", "shank_r", "foot_r"),
    ("ankle_l", "shank_l", "foot_l"),
)

#: Foot order used wherever an array has a foot axis of length 2.
FEET: tuple[str, str] = ("r", "l")


@dataclass
class SegmentFrames:
    """Raw sagittal segment endpoints, one row per mocap frame (what a bag or mocap delivers).

    t:        (N,) frame times in seconds, strictly increasing.
    names:    segment names present (a subset of SEGMENTS; missing ones are carried rigidly
              with a parent by the body model).
    proximal: (N, S, 2) proximal endpoint (x, y) of each segment, metres; NaN = not seen.
    distal:   (N, S, 2) distal endpoint (x, y).
    floor_y:  height of the walking surface in this frame (metres).
    """

    t: np.ndarray
    names: tuple[str, ...]
    proximal: np.ndarray
    distal: np.ndarray
    floor_y: float = 0.0

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float)
        self.names = tuple(self.names)
        self.proximal = np.asarray(self.proximal, dtype=float)
        self.distal = np.asarray(self.distal, dtype=float)
        n, s = self.t.shape[0], len(self.names)
        for key in ("proximal", "distal"):
            arr = getattr(self, key)
            if arr.shape != (n, s, 2):
                raise DataError(f"SegmentFrames.{key}: shape {arr.shape}, expected {(n, s, 2)}")
        unknown = [nm for nm in self.names if nm not in SEGMENTS]
        if unknown:
            raise DataError(f"SegmentFrames: unknown segment names {unknown}; known: {SEGMENTS}")
        if n > 1 and not np.all(np.diff(self.t) > 0):
            raise DataError("SegmentFrames.t: time stamps must be strictly increasing")

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def index(self, name: str) -> int:
        return self.names.index(name)

    @property
    def rate(self) -> float:
        """Nominal frame rate (Hz) from the median frame interval."""
        return float(1.0 / np.median(np.diff(self.t)))


@dataclass
class SegmentStates:
    """Filtered segment kinematics with derivatives, one row per frame (output of kinematics).

    Per segment (axis S, order of ``names``):
      proximal, distal: (N, S, 2) filtered endpoints;
      com, com_vel, com_acc: (N, S, 2) centre of mass position, velocity, acceleration;
      angle, omega, alpha: (N, S) segment angle (unwrapped), angular velocity, acceleration.
    ``length`` (N, S) is the per-frame endpoint distance.
    ``valid`` (N,) is False for frames that could not be produced (e.g. a gap too long to fill).
    ``filled`` (N,) counts the endpoint coordinates that were gap-filled in that frame.
    """

    t: np.ndarray
    names: tuple[str, ...]
    proximal: np.ndarray
    distal: np.ndarray
    com: np.ndarray
    com_vel: np.ndarray
    com_acc: np.ndarray
    angle: np.ndarray
    omega: np.ndarray
    alpha: np.ndarray
    valid: np.ndarray = field(default=None)  # type: ignore[assignment]
    filled: np.ndarray = field(default=None)  # type: ignore[assignment]
    floor_y: float = 0.0

    def __post_init__(self) -> None:
        n = np.asarray(self.t).shape[0]
        if self.valid is None:
            self.valid = np.ones(n, dtype=bool)
        if self.filled is None:
            self.filled = np.zeros(n, dtype=int)

    def __len__(self) -> int:
        return int(np.asarray(self.t).shape[0])

    def index(self, name: str) -> int:
        return self.names.index(name)

    @property
    def length(self) -> np.ndarray:
        return np.linalg.norm(self.distal - self.proximal, axis=-1)

    def take(self, rows) -> "SegmentStates":
        """A new SegmentStates holding the given frame rows (slice, index array or mask)."""
        def pick(a):
            return np.asarray(a)[rows]
        return SegmentStates(
            t=pick(self.t), names=self.names, proximal=pick(self.proximal),
            distal=pick(self.distal), com=pick(self.com), com_vel=pick(self.com_vel),
            com_acc=pick(self.com_acc), angle=pick(self.angle), omega=pick(self.omega),
            alpha=pick(self.alpha), valid=pick(self.valid), filled=pick(self.filled),
            floor_y=self.floor_y)


@dataclass
class ContactState:
    """Per-frame foot contact, the input of the ground-reaction split (MODEL.md, double support).

    stance:      (N, 2) bool, foot (right, left) on the ground.
    ds_progress: (N,) float, in double support the progress from the leading foot's heel strike
                 (0) to the trailing foot's toe-off (1); NaN outside double support.
    leading:     (N,) int, in double support the foot (0 = right, 1 = left) that struck last;
                 -1 outside double support.
    ds_duration: (N,) float, the double-support duration (s) the progress is based on: measured
                 in hindsight in batch, predicted from earlier cycles when streaming; NaN outside.
    """

    stance: np.ndarray
    ds_progress: np.ndarray
    leading: np.ndarray
    ds_duration: np.ndarray

    def __len__(self) -> int:
        return int(np.asarray(self.stance).shape[0])

    def take(self, rows) -> "ContactState":
        """A new ContactState holding the given frame rows (slice, index array or mask)."""
        return ContactState(stance=np.asarray(self.stance)[rows],
                            ds_progress=np.asarray(self.ds_progress)[rows],
                            leading=np.asarray(self.leading)[rows],
                            ds_duration=np.asarray(self.ds_duration)[rows])


@dataclass
class BodyWrench:
    """External wrench on one segment, expressed at that segment's COM in the global frame.

    force (N, 2) newtons, moment (N,) N*m about the segment COM (counter-clockwise positive).
    Used for the pack's load on the trunk (eq. 9) as an input of the inverse dynamics.
    """

    segment: str
    force: np.ndarray
    moment: np.ndarray
