"""Whole-body sagittal inverse dynamics driven by kinematics only (MODEL.md eqs 1a, 1b, 3a, 3b).

Conventions (docs/design.md): X forward, Y up, moments CCW (+Z) positive, ``a x b = ax by - ay bx``.
Joint loads are those of the PARENT ON THE CHILD at the joint point; joint power
P_j = M_j (omega_child - omega_parent). Gravity g = (0, -g).

Sequence per frame (MODEL.md "Sequence per frame"):
1. the pack wrench (``BodyWrench`` on a present segment, force at that segment's ``states.com``
   point, moment about it) is an input;
2.-3. total ground force (3a)  F_g = sum_i m_i (a_i - g) - F_p  and total ground moment (3b), here
   about the global origin, M_g,O = sum_i [I_i alpha_i + c_i x m_i (a_i - g)] - (M_p + c_t x F_p)
   (the same whole-body balance as (3b); reported as ``total_ground_moment`` about the floor point
   (0, floor_y));
   single support: all of it on the stance foot; double support: split by the transfer rules;
4.-7. joint forces (1a) and net moments (1b) from the loaded feet and the free ends (head,
   forearms, swing foot) inwards to the pelvis. ``method="kernel"`` (default) runs the
   compiled one-frame kernel ``_id_frame`` over the rows (the recursion leaves-first, frame by
   frame); ``method="subtree"`` evaluates the recursion vectorised over the frames in closed form: the load at joint j equals the sum of (1a)/(1b) over the segments
   distal to j, F_j = sum_T [m_s (a_s - g) - F_ext,s] and M_j = sum_T [I_s alpha_s + c_s x m_s
   (a_s - g) - M_ext,s,O] - p_j x F_j (two matrix products with a precomputed (J, S) subtree
   matrix); ``method="recursion"`` runs the explicit segment-by-segment recursion; all three
   give the same numbers (tested to 1e-12). The pelvis (root) is the last segment: its own (1a)/(1b), evaluated with
   the loads of its child joints, is the residual (force, and moment about the pelvis COM), zero to
   rounding when the ground totals are consistent.

Double-support transfer rules (paper p. 9, Fig. 2; progress p = ``contact.ds_progress`` from the
leading foot's heel strike (0) to the trailing foot's toe-off (1)):
* ``transfer="linear"`` (Ren et al. 2005):
* vertical: leading share Fy_lead / Fy = p;
* horizontal: the trailing foot's Fx/Fy goes linearly in p from its value at heel strike, r_HS, to
  ``r_to`` at toe-off; r_HS is the total Fx/Fy at the first frame of the double-support episode
  (at heel strike the trailing foot carries everything). Fx_lead = Fx - Fx_trail. ``r_to``
  defaults to 0.35 (read off the gait2354 force plates, Fx/Fy of the toe-off foot at Fy ~ 100 N;
  a provisional value to be fitted on data); it assumes walking towards +X;
* centre of pressure, with CoP_i = M_i / Fy_i (ground moment about that foot's ankle over its
  vertical force, Fig. 2 caption). ``cop_rule="cop"`` (default) reads the text literally:
  CoP_lead / (CoP_lead + CoP_trail) = p, so CoP_lead = p S, CoP_trail = (1 - p) S with S fixed by
  the moment balance  sum_i M_i = M_g,O - sum_i ankle_i x F_i.
  ``cop_rule="moment"``: the ankle moments themselves split, M_lead = p (sum_i M_i).
  Both leave the trailing foot with everything at p = 0 and nothing at p = 1. Double-support
  frames without vertical load (p Fy_lead + (1 - p) Fy_trail <= 0, where S is undefined) use the
  "moment" split (counted as ``cop_rule_fallback``).
A segment whose lumped COM lies off its axis (``ResolvedBody.com_normal`` != 0, only with a
user table placing carried segments off the axis) has that COM moved rigidly with the segment:
c = com + n L e_n, a = a_com + alpha k x r - omega^2 r (r = c - com; length changes ignored).

The per-foot centre of pressure on the floor follows from the moment about the ankle:
M_i = (cop_x - ank_x) Fy_i - (floor_y - ank_y) Fx_i; it is NaN where the foot carries no vertical
load (Fy_i <= 0).

``transfer="smooth"``: the smooth transition assumption of Ren, Jones & Howard (2008), "Whole body
inverse dynamics over a complete gait cycle based only on measured kinematics", J Biomech
41:2750-2759, as published: the trailing foot's ground reactions decay from their heel-strike
values (the whole-body totals at the first frame of the episode, when the trailing foot carries
everything), the leading foot takes the rest of the current total, component by component:

    Fy_trail(p) = Fy(HS) f(p),        f(p)    = exp(-(2 p)^3)                     (sta_component)
    Fx_trail(p) = Fx(HS) f_AP(p),     f_AP(p) = e^(4/9) exp(-(2p - 2/3)^2) - e^(-4/3) p (sta_anterior)
    M_trail(p)  = M_T(HS) f(p),       M_T = total ground moment about the trailing foot's ankle
    Fy_lead = Fy - Fy_trail,  Fx_lead = Fx - Fx_trail,  M_lead = sum_i M_i - M_trail.

The CoP of each foot then follows from its force and moment (below); ``cop_rule`` and ``r_to``
apply to the linear rule only.  In the sagittal plane there is no free moment (it acts about the
vertical axis).  What could be verified: f and f_AP with their constants, the multiplication by
the heel-strike value and the leading foot taking the remainder (two independent secondary
reproductions, cited in ``sta_component``); the paper's own text is not among the stored sources,
so the point about which it resolves the ground moment is this module's choice (the trailing
ankle: independent of where the lab origin is; the trailing foot keeps its heel-strike CoP offset
from the ankle while it unloads).  At p = 1 the trailing foot still carries exp(-8) = 3.4e-4 of
its heel-strike vertical load.

Double support with no known leading foot (``leading == -1``; core/gait.py emits it at the start of
a stream, before any heel strike, with progress 0.5): ``unknown_leading="split"`` (default) splits
the vertical and horizontal force and the ankle moments evenly between the feet (flag bit 16,
counted as ``even_split``; the frame counts as solved); ``"reject"`` rejects the frame.

Measured ground reactions (``ground=(force, cop)``, per foot, force of the ground on the foot
and its CoP; zero force = unloaded) replace steps 2-3 and the split: the recursion then is the
traditional inverse dynamics and the pelvis residual measures the kinematics-vs-plates
inconsistency instead of vanishing. Non-finite measured values reject the frame (bit 4).

Model/Data split (docs/design.md "Stages"): ``IDModel`` holds what a stream does not change
(resolved body, index plan, validated ``IDOptions``; built once, memoised, immutable),
``IDData`` the per-stream buffer (one float64 array: the double-support memory, the frame's
counts and outputs, scratch). ``IDModel.solve`` runs one frame through ``_id_frame``, a loop
kernel compiled by numba (core/_jit.py; plain Python without it) over the model's flat constant
array and the data buffer: the same equations and rules, subtree sums accumulated leaves-first;
the streaming path (``InverseDynamicsStream.step`` with N = 1) moves a frame's inputs into it
and wraps the record in a ``FrameResult``. ``inverse_dynamics`` (``_id_block``) runs, on N
frames, by default (``method="kernel"``) the same compiled kernel over the rows (``_id_rows``),
or the vectorised numpy kernel (``"subtree"``, ``"recursion"``, and always with measured ground
forces). The compiled and the vectorised kernels are tested equal to 1e-12.

Frames that cannot be solved are rejected: every output of such a frame is NaN and ``flags``
says why (bit 1: ``states.valid`` False or non-finite kinematics; 2: no foot in stance (flight);
4: inconsistent contact (double support with a leading foot other than 0/1/-1, or without a
finite progress; single support with a leading foot); 8: non-finite pack wrench).
``IDResult.rejected`` = any of these bits. ``counts`` holds the number of frames per reason.
Double-support progress outside [0, 1] is clipped (counted as ``clipped_progress``).
A double-support episode restarts (new r_HS) after a rejected or even-split frame.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

from types import MappingProxyType

import numpy as np

from ._jit import kernel
from .body import BodyModel, ResolvedBody
from .constants import G, ID_REJECT_MASK, IDFlag
from .errors import ConfigError, DataError
from .types import BodyWrench, ContactState, SegmentStates

# the flag bits (core/constants.py IDFlag; IntFlag members compare equal to the bare integers)
FLAG_STATES = IDFlag.STATES
FLAG_NO_STANCE = IDFlag.NO_STANCE
FLAG_CONTACT = IDFlag.CONTACT
FLAG_PACK = IDFlag.PACK
FLAG_EVEN_SPLIT = IDFlag.EVEN_SPLIT     # solved, but double support without a known leading foot
REJECT_MASK = ID_REJECT_MASK     # a plain int (bit tests in the kernels stay int arithmetic)

FEET_SEGMENTS = ("foot_r", "foot_l")


@dataclass
class IDResult:
    """Output of ``inverse_dynamics`` (N frames, J present joints in types.JOINTS order).

    ground_force (N,2,2) [frame, foot (r,l), xy] force of the ground on each foot, N;
    cop (N,2,2) centre of pressure on the floor (y = floor_y), NaN where a foot is unloaded;
    ground_moment (N,2) ground moment about each foot's ankle joint, N*m;
    joint_force (N,J,2), joint_moment (N,J): loads of the parent on the child at each joint;
    joint_position (N,J,2): where each joint sits; joint_power (N,J) = M (omega_c - omega_p), W;
    residual_force (N,2), residual_moment (N,): pelvis (1a)/(1b) residual (moment about its COM);
    total_ground_force (N,2) (3a); total_ground_moment (N,) (3b) about (0, floor_y);
    hs_ratio (N,): r_HS = total Fx/Fy at the episode's heel strike, in double support (NaN
    elsewhere);
    flags (N,) int: bits (module doc); ``rejected`` = any of REJECT_MASK (outputs NaN);
    bit 16 = solved with an even split; counts: frames per reason.
    ds_memory: state to pass to the next call when streaming (``InverseDynamicsStream``).
    """

    t: np.ndarray
    joint_names: tuple[str, ...]
    ground_force: np.ndarray
    cop: np.ndarray
    ground_moment: np.ndarray
    joint_force: np.ndarray
    joint_moment: np.ndarray
    joint_position: np.ndarray
    joint_power: np.ndarray
    residual_force: np.ndarray
    residual_moment: np.ndarray
    total_ground_force: np.ndarray
    total_ground_moment: np.ndarray
    hs_ratio: np.ndarray
    flags: np.ndarray
    counts: dict = field(default_factory=dict)
    ds_memory: tuple | None = None

    def __len__(self) -> int:
        return int(self.flags.shape[0])

    @property
    def rejected(self) -> np.ndarray:
        return (self.flags & REJECT_MASK) != 0

    def joint(self, name: str) -> int:
        return self.joint_names.index(name)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


class _Plan:
    """Precomputed index arrays for one ResolvedBody (part of an ``IDModel``; immutable use)."""

    def __init__(self, rb: ResolvedBody):
        self.rb = rb
        names = rb.names
        for f in FEET_SEGMENTS:
            if f not in names:
                raise DataError(f"inverse_dynamics: segment {f!r} is required (ground contact) "
                                f"but absent from states.names {names}")
        self.feet = np.array([names.index(f) for f in FEET_SEGMENTS])
        J = len(rb.joints)
        self.jp = np.array([j[1] for j in rb.joints], dtype=int)
        self.jc = np.array([j[2] for j in rb.joints], dtype=int)
        self.jseg = np.array([j[2] if j[3].startswith("child") else j[1] for j in rb.joints],
                             dtype=int)
        self.jend = np.array([0 if j[3].endswith("proximal") else 1 for j in rb.joints], dtype=int)
        self.ankle = np.array([int(rb.parent_joint[f]) for f in self.feet])
        self.subtree = np.array(rb.subtree)
        self.subtree_T = np.ascontiguousarray(self.subtree.T)
        self.root = rb.root
        self.root_children = np.array([k for k in range(J) if self.jp[k] == rb.root], dtype=int)
        self.child_joints = {s: [k for k in range(J) if self.jp[k] == s] for s in range(len(names))}
        self.mass = np.array(rb.mass)
        self.icoef = np.array(rb.inertia_coef)
        self.along = np.array(rb.com_along)
        self.normal = np.array(rb.com_normal)
        self.has_normal = bool(np.any(self.normal != 0))
        for a in (self.feet, self.jp, self.jc, self.jseg, self.jend, self.ankle, self.subtree,
                  self.subtree_T, self.root_children, self.mass, self.icoef, self.along,
                  self.normal):
            a.setflags(write=False)
        S = len(names)
        self.S, self.J = S, J
        self.shape2, self.shape1 = (1, S, 2), (1, S)
        self.index = {n: i for i, n in enumerate(names)}
        self.joint_names = rb.joint_names


@dataclass(frozen=True)
class IDOptions:
    """The inverse dynamics' options (module docstring), validated once on construction.

    transfer "linear" | "smooth"; r_to (linear rule: trailing Fx/Fy at toe-off); cop_rule
    "cop" | "moment"; g > 0 [m/s^2]; method "kernel" | "subtree" | "recursion" (batch
    evaluation: the compiled one-frame kernel over the rows, or the vectorised kernel with the
    subtree matrix or the explicit recursion; measured ground forces always take the vectorised
    kernel, "kernel" then meaning "subtree"); unknown_leading "split" |
    "reject"; com_tolerance [m] or None (no COM placement check).
    """

    transfer: str = "linear"
    r_to: float = 0.35
    cop_rule: str = "cop"
    g: float = G
    method: str = "kernel"
    unknown_leading: str = "split"
    com_tolerance: float | None = 1e-3

    def __post_init__(self) -> None:
        for name, allowed in (("transfer", ("linear", "smooth")), ("cop_rule", ("cop", "moment")),
                              ("method", ("kernel", "subtree", "recursion")),
                              ("unknown_leading", ("split", "reject"))):
            value = getattr(self, name)
            if value not in allowed:
                raise ConfigError(f"inverse_dynamics: {name}={value!r}, expected "
                                  + " or ".join(repr(a) for a in allowed))
        try:
            r_to, g = float(self.r_to), float(self.g)
        except (TypeError, ValueError):
            raise ConfigError(f"inverse_dynamics: r_to={self.r_to!r} and g={self.g!r} must be "
                              f"numbers") from None
        if not np.isfinite(r_to):
            raise ConfigError(f"inverse_dynamics: r_to must be finite, got {self.r_to}")
        if not (np.isfinite(g) and g > 0):
            raise ConfigError(f"inverse_dynamics: g must be a positive number, got {self.g}")
        object.__setattr__(self, "r_to", r_to)
        object.__setattr__(self, "g", g)
        if self.com_tolerance is not None:
            object.__setattr__(self, "com_tolerance", float(self.com_tolerance))


@dataclass(frozen=True)
class DsMemory:
    """The double-support memory carried from frame to frame (the state of the inverse
    dynamics stage): whether the previous frame was a solved double-support frame, its leading
    foot and (clipped) progress, and the episode's heel-strike values (r_HS, total Fx, Fy, total
    ground moment about the trailing ankle). Iterates as the 4-tuple ``ds_memory`` was."""

    ds: bool = False
    leading: int = -1
    progress: float = math.nan
    values: tuple[float, float, float, float] = (math.nan,) * 4

    def __iter__(self):
        return iter((self.ds, self.leading, self.progress, self.values))

    @classmethod
    def of(cls, memory) -> "DsMemory":
        """From a DsMemory, a 4-tuple (the older ``ds_memory`` form) or None (fresh)."""
        if memory is None:
            return cls()
        if isinstance(memory, DsMemory):
            return memory
        d, ld, pp, v = memory
        return cls(bool(d), int(ld), float(pp), tuple(float(x) for x in v))


class IDModel:
    """Everything about one stream's inverse dynamics that does not change from frame to frame
    (Pinocchio's ``Model``): the body resolved for the present segments, the index plan (numpy
    arrays for the batch kernel; one flat float64 array ``K`` for the compiled one-frame kernel
    ``_id_frame``, layout in ``_pack_model``) and the validated options. Built once
    (``IDModel.build``, memoised), immutable; the per-stream mutable part is an :class:`IDData`
    (``create_data()``), like Pinocchio's ``model.createData()``. Construction runs the one-frame
    kernel once on dummy inputs of the live dtypes and shapes, so numba compiles (or loads its
    cached machine code) here and not on the first live frame.
    """

    __slots__ = ("body", "names", "rb", "options", "plan", "K", "layout", "n_out", "n_buf",
                 "record", "fields")

    def __init__(self, body: BodyModel, names, options: IDOptions):
        if not isinstance(options, IDOptions):
            raise ConfigError(f"IDModel: options must be an IDOptions, got {options!r}")
        rb = body.resolve(tuple(names))
        plan = _Plan(rb)
        K = _pack_model(plan, options)
        K.setflags(write=False)
        J = plan.J
        o = 10 + 6 * J
        # the IDResult fields of one frame in the data buffer (offsets from _WS_OUT), with shapes
        lay = {"ground_force": (0, 4, (1, 2, 2)), "cop": (4, 8, (1, 2, 2)),
               "ground_moment": (8, 10, (1, 2)), "joint_force": (10, 10 + 2 * J, (1, J, 2)),
               "joint_moment": (10 + 2 * J, 10 + 3 * J, (1, J)),
               "joint_position": (10 + 3 * J, 10 + 5 * J, (1, J, 2)),
               "joint_power": (10 + 5 * J, o, (1, J)), "residual_force": (o, o + 2, (1, 2)),
               "residual_moment": (o + 2, o + 3, (1,)),
               "total_ground_force": (o + 3, o + 5, (1, 2)),
               "total_ground_moment": (o + 5, o + 6, (1,)), "hs_ratio": (o + 6, o + 7, (1,)),
               "t": (o + 7, o + 8, (1,))}
        object.__setattr__(self, "body", body)
        object.__setattr__(self, "names", rb.names)
        object.__setattr__(self, "rb", rb)
        object.__setattr__(self, "options", options)
        object.__setattr__(self, "plan", plan)
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "n_out", o + 8)
        object.__setattr__(self, "n_buf", _WS_OUT + o + 8)     # ws[:n_buf]: a frame's record
        object.__setattr__(self, "layout", MappingProxyType(
            {k: (_WS_OUT + a, _WS_OUT + b, shp) for k, (a, b, shp) in lay.items()}))
        # per slot of a frame's record: where its field starts and how wide it is (one slot
        # per field below _WS_OUT), for the batch kernel's field-by-field output (_id_rows)
        fa = np.arange(_WS_OUT + o + 8, dtype=np.int64)
        fw = np.ones(_WS_OUT + o + 8, dtype=np.int64)
        for a, b, _ in lay.values():
            fa[_WS_OUT + a:_WS_OUT + b] = _WS_OUT + a
            fw[_WS_OUT + a:_WS_OUT + b] = b - a
        for x in (fa, fw):
            x.setflags(write=False)
        object.__setattr__(self, "fields", (fa, fw))
        # the same record as a numpy structured dtype over ws[:n_buf] (FrameResult's fields are
        # its fields: one C-level view each), with the flags as int64 where the kernel puts them
        object.__setattr__(self, "record", np.dtype({
            "names": [*lay, "flags"],
            "formats": [(np.float64, shp) for _, _, shp in lay.values()] + [(np.int64, (1,))],
            "offsets": [8 * (_WS_OUT + a) for a, _, _ in lay.values()] + [8 * _WS_IFLAGS],
            "itemsize": 8 * (_WS_OUT + o + 8)}))
        self.create_data()._warm()

    def __setattr__(self, key, value):
        raise AttributeError(f"IDModel is immutable (cannot set {key!r})")

    @staticmethod
    def build(body: BodyModel, names, options: IDOptions | None = None, **params) -> "IDModel":
        """The model for ``body``, the present segment ``names`` and the options (an IDOptions,
        or its fields as keywords); memoised per (body, names, options)."""
        opts = options if options is not None else IDOptions(**params)
        if options is not None and params:
            raise ConfigError("IDModel.build: give options or keyword parameters, not both")
        return _build_model(body, tuple(names), opts)

    def create_data(self) -> "IDData":
        return IDData(self)

    def solve(self, data: "IDData", prox, dist, com, acc, omega, alpha, valid: bool,
              stance_r: bool, stance_l: bool, progress: float, leading: int, floor_y: float,
              pack_force=None, pack_moment: float = 0.0, pack_segment: str = "trunk",
              t: float = math.nan) -> "IDData":
        """One frame (Pinocchio's ``rnea(model, data, q, v, a, fext)``): prox, dist, com, acc
        float64 arrays (1, S, 2) of the S present segments in ``names`` order, omega, alpha
        (1, S), the frame's contact and the pack wrench (force (fx, fy) at the segment's
        ``com``, moment about it; None = no pack). Runs the compiled kernel ``_id_frame``,
        which writes every output and the double-support memory into ``data.ws``; returns
        ``data`` (its fields, or ``data.result()`` for an IDResult)."""
        _frame_call(self, data, prox, dist, com, acc, omega, alpha, valid, stance_r, stance_l,
                    progress, leading, floor_y, pack_force, pack_moment, pack_segment, t)
        return data


@functools.lru_cache(maxsize=64)
def _build_model(body: BodyModel, names: tuple[str, ...], options: IDOptions) -> IDModel:
    return IDModel(body, names, options)


# ---------------------------------------------------------------- the compiled one-frame kernel
# Model array K (float64, read-only, built by _pack_model): header slots, then the plan.
_K_HDR = 16         # S, J, root, foot_r, foot_l, ankle_r, ankle_l, transfer (0 linear, 1 smooth),
                    # cop_rule (0 cop, 1 moment), unknown_leading (1 split, 0 reject), has_normal,
                    # number of root children, r_to, g, com tolerance (inf = none), unused
# Data array ws (float64, IDData.ws): the double-support memory, the frame's counts, the outputs
# (IDModel.layout), then scratch rows (9 S) used inside the kernel.
_WS_MEM = 0         # ds (0/1), leading, progress, r_HS, Fx(HS), Fy(HS), M_T(HS)
_WS_CNT = 7         # flags, clipped, even, fallback, unloaded, COM error (m), worst segment
_WS_IFLAGS = 14     # the flags again, as the bits of an int64 (FrameResult.flags)
_WS_OUT = 16
_REJECT = int(REJECT_MASK)


def _pack_model(pl: "_Plan", o: IDOptions) -> np.ndarray:
    """The flat float64 model array of the one-frame kernel (layout: ``_K_HDR`` and
    ``_id_frame``); indices are stored as floats (exact for these small integers)."""
    S, J = pl.S, pl.J
    post = [(s, int(pl.rb.parent_joint[s])) for s in pl.rb.order if s != pl.root]
    kptr, kids = [0], []
    for s in range(S):
        kids.extend(int(pl.jc[k]) for k in pl.child_joints[s])
        kptr.append(len(kids))
    head = [S, J, pl.root, pl.feet[0], pl.feet[1], pl.ankle[0], pl.ankle[1],
            0 if o.transfer == "linear" else 1, 0 if o.cop_rule == "cop" else 1,
            1 if o.unknown_leading == "split" else 0, 1 if pl.has_normal else 0,
            len(pl.root_children), o.r_to, o.g,
            math.inf if o.com_tolerance is None else o.com_tolerance, 0.0]
    return np.ascontiguousarray(np.concatenate([
        np.array(head, float), pl.jseg, pl.jend, pl.jp, pl.jc, [q[0] for q in post],
        [q[1] for q in post], kptr, kids, pl.root_children, pl.mass, pl.mass * o.g, pl.icoef,
        pl.along, pl.normal]).astype(np.float64))


@kernel
def _div(a, b):
    """a / b with IEEE semantics (inf or NaN for b = 0, as numpy gives; numba's default
    error model would raise ZeroDivisionError)."""
    if b != 0.0:
        return a / b
    if a != a or a == 0.0:
        return math.nan
    return math.copysign(math.inf, a) * math.copysign(1.0, b)


@kernel
def _id_frame(K, ws, prox, dist, com, acc, om, al, n, valid, st_r, st_l, prog, lead, floor_y,
              has_pack, fpx, fpy, mp, ti, t):
    """Row ``n`` of the states (prox, dist, com, acc (N, S, 2), om, al (N, S)) with its contact
    (stance flags, double-support progress, leading foot), floor height and pack wrench (force
    at segment ``ti``'s COM, moment about it): the equations of ``_id_block`` (eqs 3a, 3b, the
    transfer rules, 1a, 1b) for one frame, with the same flags and rules, the subtree sums
    accumulated leaves-first (the recursion's order) instead of the batch's matrix product
    (equal to 1e-12, tested). Reads and updates the double-support memory in ``ws`` and writes
    the outputs there (IDModel.layout). Returns 0, or 1 when a COM lies farther than the
    tolerance from its axis point (the error and the segment are in ws[_WS_CNT + 5 : + 7])."""
    S = int(K[0])
    J = int(K[1])
    rt = int(K[2])
    o_jseg = _K_HDR
    o_jend = o_jseg + J
    o_jp = o_jend + J
    o_jc = o_jp + J
    o_ps = o_jc + J
    o_pj = o_ps + S - 1
    o_kp = o_pj + S - 1
    o_kid = o_kp + S + 1
    o_rc = o_kid + int(K[o_kp + S])
    o_m = o_rc + int(K[11])
    o_mg = o_m + S
    o_ic = o_mg + S
    o_al = o_ic + S
    o_nr = o_al + S
    GF = _WS_OUT
    CP = GF + 4
    GM = GF + 8
    JF = GF + 10
    JM = JF + 2 * J
    JP = JM + J
    PW = JP + 2 * J
    RS = PW + J                       # residual force (2), moment, total force (2), moment,
    NOUT = RS + 8 - _WS_OUT           # hs_ratio, t
    Wx = _WS_OUT + NOUT
    Wy = Wx + S
    H = Wy + S
    Cx = H + S
    Cy = Cx + S
    Iz = Cy + S
    Xx = Iz + S
    Xy = Xx + S
    Y = Xy + S
    nan = math.nan
    ws[RS + 7] = t
    # ---- flags (as the batch kernel)
    fin = True
    for s in range(S):
        if not (math.isfinite(prox[n, s, 0]) and math.isfinite(prox[n, s, 1])
                and math.isfinite(dist[n, s, 0]) and math.isfinite(dist[n, s, 1])
                and math.isfinite(com[n, s, 0]) and math.isfinite(com[n, s, 1])
                and math.isfinite(acc[n, s, 0]) and math.isfinite(acc[n, s, 1])
                and math.isfinite(om[n, s]) and math.isfinite(al[n, s])):
            fin = False
            break
    flags = 0
    if not (valid and fin):
        flags |= 1
    nst = (1 if st_r else 0) + (1 if st_l else 0)
    if nst == 0:
        flags |= 2
    ds = nst == 2
    single = nst == 1
    lead_known = lead == 0 or lead == 1
    even = ds and lead == -1 and K[9] != 0.0
    if ((ds and not lead_known and not even) or (ds and lead_known and not math.isfinite(prog))
            or (single and lead != -1)):
        flags |= 4
    if even:
        flags |= 16
    if has_pack and not (math.isfinite(fpx) and math.isfinite(fpy) and math.isfinite(mp)):
        flags |= 8
    ok = (flags & _REJECT) == 0
    c0 = _WS_CNT
    ws[c0] = flags
    ws.view(np.int64)[_WS_IFLAGS] = flags
    ws[c0 + 1] = 0.0
    ws[c0 + 2] = 0.0
    ws[c0 + 3] = 0.0
    ws[c0 + 4] = 0.0
    p = prog if ds else 0.0
    p = 0.0 if p < 0.0 else (1.0 if p > 1.0 else p)
    dsv = ds and ok and lead_known
    if not ok:
        for i in range(_WS_OUT, _WS_OUT + NOUT - 1):
            ws[i] = nan
        ws[_WS_MEM] = 0.0
        ws[_WS_MEM + 1] = lead
        ws[_WS_MEM + 2] = p
        for i in range(3, 7):
            ws[_WS_MEM + i] = nan
        return 0
    if ds and (prog < 0.0 or prog > 1.0):
        ws[c0 + 1] = 1.0
    if even:
        ws[c0 + 2] = 1.0
    # ---- per segment: W = m (a - g), H = I alpha + c x W (about the origin), COM check;
    # a lumped COM off its segment's axis (K normal != 0): c = com + n L e_n, moved rigidly
    Fgx = 0.0
    Fgy = 0.0
    Mg = 0.0
    werr = -1.0
    worst = 0
    for s in range(S):
        px = prox[n, s, 0]
        py = prox[n, s, 1]
        dx = dist[n, s, 0] - px
        dy = dist[n, s, 1] - py
        cx = com[n, s, 0]
        cy = com[n, s, 1]
        ax = acc[n, s, 0]
        ay = acc[n, s, 1]
        a_s = al[n, s]
        f = K[o_al + s]
        e = max(abs(cx - (px + f * dx)), abs(cy - (py + f * dy)))
        if e > werr:
            werr = e
            worst = s
        nr = K[o_nr + s]
        if nr != 0.0:
            rx = -nr * dy
            ry = nr * dx
            cx = cx + rx
            cy = cy + ry
            w2 = om[n, s] * om[n, s]
            ax, ay = ax + a_s * -ry - w2 * rx, ay + a_s * rx - w2 * ry
        Is = K[o_ic + s] * (dx * dx + dy * dy)
        m = K[o_m + s]
        wx = m * ax
        wy = m * ay + K[o_mg + s]
        h = Is * a_s + (cx * wy - cy * wx)
        ws[Wx + s] = wx
        ws[Wy + s] = wy
        ws[H + s] = h
        ws[Cx + s] = cx
        ws[Cy + s] = cy
        ws[Iz + s] = Is
        Fgx += wx
        Fgy += wy
        Mg += h
    if werr > K[14]:
        ws[c0 + 5] = werr
        ws[c0 + 6] = worst
        return 1
    Mp_O = 0.0
    if has_pack:
        Mp_O = mp + (com[n, ti, 0] * fpy - com[n, ti, 1] * fpx)
        Fgx -= fpx
        Fgy -= fpy
        Mg -= Mp_O
    # ---- joint positions, ankles
    for k in range(J):
        sg = int(K[o_jseg + k])
        if K[o_jend + k] == 1.0:
            ws[JP + 2 * k] = dist[n, sg, 0]
            ws[JP + 2 * k + 1] = dist[n, sg, 1]
        else:
            ws[JP + 2 * k] = prox[n, sg, 0]
            ws[JP + 2 * k + 1] = prox[n, sg, 1]
    a0 = JP + 2 * int(K[5])
    a1 = JP + 2 * int(K[6])
    a0x = ws[a0]
    a0y = ws[a0 + 1]
    a1x = ws[a1]
    a1y = ws[a1 + 1]
    # ---- split between the feet
    if dsv:
        li = lead
        tr = 1 - li
        atx = a1x if tr == 1 else a0x
        aty = a1y if tr == 1 else a0y
        if ws[_WS_MEM] != 0.0 and int(ws[_WS_MEM + 1]) == li and ws[_WS_MEM + 2] <= p:
            v0 = ws[_WS_MEM + 3]
            v1 = ws[_WS_MEM + 4]
            v2 = ws[_WS_MEM + 5]
            v3 = ws[_WS_MEM + 6]
        else:                       # a new episode: the totals at its heel strike
            v0 = _div(Fgx, Fgy)
            v1 = Fgx
            v2 = Fgy
            v3 = Mg - (atx * Fgy - aty * Fgx)
        ws[_WS_MEM] = 1.0
        ws[_WS_MEM + 1] = li
        ws[_WS_MEM + 2] = p
        ws[_WS_MEM + 3] = v0
        ws[_WS_MEM + 4] = v1
        ws[_WS_MEM + 5] = v2
        ws[_WS_MEM + 6] = v3
        hs = v0
        fT = 0.0
        if K[7] == 0.0:                                         # linear (Ren 2005)
            ws[GF + 2 * li + 1] = p * Fgy
            ws[GF + 2 * tr + 1] = (1.0 - p) * Fgy
            r = (1.0 - p) * v0 + p * K[12]
            fx_trail = r * ws[GF + 2 * tr + 1]
        else:                                                   # smooth (Ren 2008)
            fT = math.exp(-(2.0 * p) ** 3)
            fy_trail = v2 * fT
            ws[GF + 2 * tr + 1] = fy_trail
            ws[GF + 2 * li + 1] = Fgy - fy_trail
            fx_trail = v1 * (STA_K1 * math.exp(-(2.0 * p - 2.0 / 3.0) ** 2) - 2.0 * STA_K2 * p)
        ws[GF + 2 * tr] = fx_trail
        ws[GF + 2 * li] = Fgx - fx_trail
        B = Mg - ((a0x * ws[GF + 1] - a0y * ws[GF]) + (a1x * ws[GF + 3] - a1y * ws[GF + 2]))
        gm_l = p * B                                            # cop_rule="moment"
        gm_t = (1.0 - p) * B
        if K[7] != 0.0:
            m_trail = v3 * fT
            gm_t = m_trail
            gm_l = B - m_trail
        elif K[8] == 0.0:                                       # cop_rule="cop"
            fyl = ws[GF + 2 * li + 1]
            fyt = ws[GF + 2 * tr + 1]
            den = p * fyl + (1.0 - p) * fyt
            if den > 0:
                Ssum = B / den
                gm_l = p * Ssum * fyl
                gm_t = (1.0 - p) * Ssum * fyt
            else:                       # no vertical load: the moment split, counted
                ws[c0 + 3] = 1.0
        ws[GM + li] = gm_l
        ws[GM + tr] = gm_t
    else:
        ws[_WS_MEM] = 0.0
        ws[_WS_MEM + 1] = lead
        ws[_WS_MEM + 2] = p
        for i in range(3, 7):
            ws[_WS_MEM + i] = nan
        hs = nan
        if even:
            sr = 0.5
            sl = 0.5
        elif single:
            sr = 1.0 if st_r else 0.0
            sl = 1.0 if st_l else 0.0
        else:
            sr = 0.0
            sl = 0.0
        ws[GF] = sr * Fgx
        ws[GF + 1] = sr * Fgy
        ws[GF + 2] = sl * Fgx
        ws[GF + 3] = sl * Fgy
        B = Mg - ((a0x * ws[GF + 1] - a0y * ws[GF]) + (a1x * ws[GF + 3] - a1y * ws[GF + 2]))
        ws[GM] = sr * B
        ws[GM + 1] = sl * B
    # ---- centre of pressure
    for f in range(2):
        fy = ws[GF + 2 * f + 1]
        if fy > 0:
            ax_ = a0x if f == 0 else a1x
            ay_ = a0y if f == 0 else a1y
            ws[CP + 2 * f] = ax_ + (ws[GM + f] + (floor_y - ay_) * ws[GF + 2 * f]) / fy
            ws[CP + 2 * f + 1] = floor_y
        else:
            ws[CP + 2 * f] = nan
            ws[CP + 2 * f + 1] = nan
    # ---- external loads -> X = W - F_ext, Y = H - M_ext,O per segment
    for s in range(S):
        ws[Xx + s] = ws[Wx + s]
        ws[Xy + s] = ws[Wy + s]
        ws[Y + s] = ws[H + s]
    for f in range(2):
        sg = int(K[3 + f])
        gx = ws[GF + 2 * f]
        gy = ws[GF + 2 * f + 1]
        ax_ = a0x if f == 0 else a1x
        ay_ = a0y if f == 0 else a1y
        ws[Xx + sg] -= gx
        ws[Xy + sg] -= gy
        ws[Y + sg] -= ws[GM + f] + (ax_ * gy - ay_ * gx)
    if has_pack:
        ws[Xx + ti] -= fpx
        ws[Xy + ti] -= fpy
        ws[Y + ti] -= Mp_O
    rfx = ws[Xx + rt]                       # the root's own X, and M_ext,O
    rfy = ws[Xy + rt]
    ext_m = ws[H + rt] - ws[Y + rt]
    ext_fx = ws[Wx + rt] - rfx
    ext_fy = ws[Wy + rt] - rfy
    # ---- joint loads (1a, 1b): subtree sums, leaves first
    for q in range(S - 1):
        s = int(K[o_ps + q])
        j = int(K[o_pj + q])
        fx = ws[Xx + s]
        fy = ws[Xy + s]
        y = ws[Y + s]
        for kk in range(int(K[o_kp + s]), int(K[o_kp + s + 1])):
            c = int(K[o_kid + kk])
            fx += ws[Xx + c]
            fy += ws[Xy + c]
            y += ws[Y + c]
        ws[Xx + s] = fx                     # now the subtree sums of s
        ws[Xy + s] = fy
        ws[Y + s] = y
        ws[JF + 2 * j] = fx
        ws[JF + 2 * j + 1] = fy
        ws[JM + j] = y - (ws[JP + 2 * j] * fy - ws[JP + 2 * j + 1] * fx)
    # ---- root residual (pelvis): its own (1a)/(1b) with its child joints' loads
    crx = ws[Cx + rt]
    cry = ws[Cy + rt]
    rm = ws[Iz + rt] * al[n, rt] - (ext_m - (crx * ext_fy - cry * ext_fx))
    for q in range(int(K[11])):
        k = int(K[o_rc + q])
        jfx = ws[JF + 2 * k]
        jfy = ws[JF + 2 * k + 1]
        rfx += jfx
        rfy += jfy
        rm += ws[JM + k] + ((ws[JP + 2 * k] - crx) * jfy - (ws[JP + 2 * k + 1] - cry) * jfx)
    for k in range(J):
        ws[PW + k] = ws[JM + k] * (om[n, int(K[o_jc + k])] - om[n, int(K[o_jp + k])])
    ws[RS] = rfx
    ws[RS + 1] = rfy
    ws[RS + 2] = rm
    ws[RS + 3] = Fgx
    ws[RS + 4] = Fgy
    ws[RS + 5] = Mg + floor_y * Fgx
    ws[RS + 6] = hs
    if Fgy <= 0:
        ws[c0 + 4] = 1.0
    return 0


_F8 = np.dtype(np.float64)


def _karr(a, dtype=np.float64) -> np.ndarray:
    """``a`` as an aligned, writeable, C-contiguous array of ``dtype`` (itself when it already is
    one): the array type the kernels are compiled for (numba types read-only and
    non-contiguous arrays apart, and would compile again for them)."""
    return np.require(a, dtype, ("C", "A", "W"))


def _f8(a) -> np.ndarray:
    """``a`` as the kernels' float64 array (``_karr``)."""
    return _karr(a)


def _shape_error(model: IDModel, prox, dist, com, acc, om, al) -> DataError:
    S = model.plan.S
    for key, arr, shp in (("proximal", prox, (1, S, 2)), ("distal", dist, (1, S, 2)),
                          ("com", com, (1, S, 2)), ("com_acc", acc, (1, S, 2)),
                          ("omega", om, (1, S)), ("alpha", al, (1, S))):
        if np.shape(arr) != shp:
            return DataError(f"inverse_dynamics: states.{key} has shape {np.shape(arr)}, "
                             f"expected {shp}")
    return DataError("inverse_dynamics: states arrays are not numeric")


def _frame_call(M: IDModel, D: "IDData", prox, dist, com, acc, om, al, valid, st_r, st_l, prog,
                lead, floor_y, Fp, Mp, pseg, t) -> None:
    """Check one frame's inputs (shapes, dtypes: converted to float64 when they differ), run
    ``_id_frame`` on row 0, raise the COM-placement DataError it reports."""
    shp2 = M.plan.shape2
    shp1 = M.plan.shape1
    if not (type(prox) is type(dist) is type(com) is type(acc) is type(om) is type(al)
            is np.ndarray and prox.dtype is dist.dtype is com.dtype is acc.dtype is om.dtype
            is al.dtype is _F8):
        try:
            prox, dist, com, acc, om, al = (_f8(a) for a in (prox, dist, com, acc, om, al))
        except (TypeError, ValueError):
            raise _shape_error(M, prox, dist, com, acc, om, al) from None
    if not (prox.shape == dist.shape == com.shape == acc.shape == shp2
            and om.shape == al.shape == shp1):
        raise _shape_error(M, prox, dist, com, acc, om, al)
    if not (prox.flags.carray and dist.flags.carray and com.flags.carray and acc.flags.carray
            and om.flags.carray and al.flags.carray):       # C order, aligned, writeable
        prox, dist, com, acc, om, al = (_f8(a) for a in (prox, dist, com, acc, om, al))
    if Fp is None:
        has_pack, fpx, fpy, mp, ti = False, 0.0, 0.0, 0.0, -1
    else:
        ti = M.plan.index.get(pseg, -1)
        if ti < 0:
            raise DataError(f"inverse_dynamics: pack wrench acts on {pseg!r}, which is not "
                            f"a present segment ({M.names})")
        has_pack, fpx, fpy, mp = True, float(Fp[0]), float(Fp[1]), float(Mp)
    if _id_frame(M.K, D.ws, prox, dist, com, acc, om, al, 0, bool(valid), bool(st_r),
                 bool(st_l), float(prog), int(lead), float(floor_y), has_pack, fpx, fpy, mp,
                 ti, float(t)):
        _raise_com(M, D)


def _raise_com(M: IDModel, D: "IDData") -> None:
    """The DataError for the COM-placement failure the kernel left in ``D.ws``."""
    c = D.ws[_WS_CNT + 5:_WS_CNT + 7]
    worst = int(c[1])
    raise DataError(
        f"inverse_dynamics: states.com of {M.names[worst]!r} is {c[0]:.4g} m from "
        f"proximal + {M.plan.along[worst]:.4f} (distal - proximal); compute the COMs with "
        f"body.com_fractions(states.names)")


_FRAME_ARRAYS = ("t", "ground_force", "cop", "ground_moment", "joint_force", "joint_moment",
                 "joint_position", "joint_power", "residual_force", "residual_moment",
                 "total_ground_force", "total_ground_moment", "hs_ratio", "flags")


class _FrameDerived:
    """``counts`` and ``ds_memory`` of a one-frame IDResult, made from its buffer on first read
    and then kept in the instance (a non-data descriptor: later reads are attribute reads)."""

    __slots__ = ("name",)

    def __init__(self, name: str):
        self.name = name

    def __get__(self, obj, cls=None):
        if obj is None:
            return self
        f = obj._flat
        if self.name == "counts":
            v = _counts(f)
        else:
            m = f[_WS_MEM:_WS_MEM + 7].tolist()
            v = (m[0] != 0.0, int(m[1]), m[2], (m[3], m[4], m[5], m[6]))
        obj.__dict__[self.name] = v
        return v


class FrameResult(IDResult):
    """The IDResult of one frame (N = 1) from the one-frame kernel: its arrays are the fields of
    the frame's record (``IDModel.record``, a numpy structured dtype) over the result's own copy
    of the data buffer (one allocation per frame, independent of later frames); ``counts`` and
    ``ds_memory`` are made from it when first read."""

    def __init__(self, flat: np.ndarray, model: IDModel):
        rec = np.ndarray((), model.record, flat)
        d = self.__dict__
        d["_flat"] = flat
        d["joint_names"] = model.plan.joint_names
        for k in _FRAME_ARRAYS:
            d[k] = rec[k]


FrameResult.counts = _FrameDerived("counts")
FrameResult.ds_memory = _FrameDerived("ds_memory")

_COUNTS: dict = {}


def _counts(ws) -> dict:
    """The counts of the frame in a data buffer, keys as ``IDResult.counts`` (a new dict; the
    few distinct ones are memoised by their five numbers)."""
    key = tuple(ws[_WS_CNT:_WS_CNT + 5].tolist())
    c = _COUNTS.get(key)
    if c is None:
        fl, cl, ev, fb, un = (int(x) for x in key)
        c = {"frames": 1, "rejected": 1 if fl & _REJECT else 0,
             "invalid_states": fl & 1, "no_stance": (fl & 2) >> 1,
             "bad_contact": (fl & 4) >> 2, "bad_pack": (fl & 8) >> 3,
             "clipped_progress": cl, "even_split": ev, "cop_rule_fallback": fb,
             "unloaded_stance": un}
        if len(_COUNTS) < 4096:
            _COUNTS[key] = c
    return dict(c)


class IDData:
    """Per-stream buffers and state of the inverse dynamics (Pinocchio's ``Data``): one float64
    array ``ws`` written in place by the kernel for one frame, overwritten by the next
    (layout: ``_WS_MEM``, ``_WS_CNT``, ``IDModel.layout``, scratch).

    Read-outs (plain floats and lists of the last frame, the IDResult fields of one frame):
    ground_force [fx_r, fy_r, fx_l, fy_l], cop [x_r, y_r, x_l, y_l], ground_moment [M_r, M_l],
    joint_force (2J), joint_moment (J), joint_position (2J), joint_power (J), residual_force
    [x, y], residual_moment, total_ground_force [x, y], total_ground_moment, hs_ratio, flags,
    ``counts()``; ``result()`` an IDResult. State: ``memory`` (DsMemory), carried to the next
    frame.
    """

    __slots__ = ("model", "ws")

    def __init__(self, model: IDModel, memory: DsMemory | None = None):
        self.model = model
        self.ws = np.full(_WS_OUT + model.n_out + 9 * model.plan.S, math.nan)
        self.ws[_WS_CNT:_WS_OUT] = 0.0
        self.memory = memory if memory is not None else DsMemory()

    def _warm(self) -> None:
        """Run the kernel once on a dummy frame (compiles it, or loads numba's cache)."""
        S = self.model.plan.S
        z2, z1 = np.zeros((1, S, 2)), np.zeros((1, S))
        _id_frame(self.model.K, self.ws, z2, z2, z2, z2, z1, z1, 0, False, True, True, 0.5, 0,
                  0.0, True, 0.0, 0.0, 0.0, 0, 0.0)
        if self.model.options.method == "kernel":      # the batch form: compiled here too
            e2, e1 = np.zeros((0, S, 2)), np.zeros(0)
            _id_rows(self.model.K, self.ws, e2, e2, e2, e2, np.zeros((0, S)), np.zeros((0, S)),
                     np.zeros(0, np.bool_), np.zeros((0, 2), np.bool_), e1,
                     np.zeros(0, np.int64), 0.0, True, np.zeros((0, 2)), e1, 0, e1,
                     *self.model.fields, e1)
        self.memory = DsMemory()

    @property
    def memory(self) -> DsMemory:
        m = self.ws[_WS_MEM:_WS_MEM + 7].tolist()
        return DsMemory(bool(m[0]), int(m[1]), m[2], tuple(m[3:7]))

    @memory.setter
    def memory(self, value) -> None:
        d, ld, pp, v = DsMemory.of(value)
        self.ws[_WS_MEM:_WS_MEM + 7] = (1.0 if d else 0.0, ld, pp, *v)

    def _field(self, name: str) -> list:
        a, b, _ = self.model.layout[name]
        return self.ws[a:b].tolist()

    ground_force = property(lambda self: self._field("ground_force"))
    cop = property(lambda self: self._field("cop"))
    ground_moment = property(lambda self: self._field("ground_moment"))
    joint_force = property(lambda self: self._field("joint_force"))
    joint_moment = property(lambda self: self._field("joint_moment"))
    joint_position = property(lambda self: self._field("joint_position"))
    joint_power = property(lambda self: self._field("joint_power"))
    residual_force = property(lambda self: self._field("residual_force"))
    residual_moment = property(lambda self: self._field("residual_moment")[0])
    total_ground_force = property(lambda self: self._field("total_ground_force"))
    total_ground_moment = property(lambda self: self._field("total_ground_moment")[0])
    hs_ratio = property(lambda self: self._field("hs_ratio")[0])
    flags = property(lambda self: int(self.ws[_WS_CNT]))

    def counts(self) -> dict:
        """The frame's counts, keys as ``IDResult.counts``."""
        return _counts(self.ws)

    def result(self, t: float | None = None) -> "IDResult":
        """A one-frame IDResult (its own copy of the buffer, independent of later frames);
        ``t`` overrides the frame time given to the kernel."""
        flat = self.ws[:self.model.n_buf].copy()
        if t is not None:
            flat[self.model.layout["t"][0]] = t
        return FrameResult(flat, self.model)


def inverse_dynamics(body: BodyModel, states: SegmentStates, contact: ContactState,
                     pack: BodyWrench | None = None, transfer: str = "linear",
                     r_to: float = 0.35, cop_rule: str = "cop", g: float = G,
                     method: str = "kernel", ds_memory: tuple | None = None,
                     unknown_leading: str = "split", com_tolerance: float = 1e-3,
                     block: int = 2048, ground: tuple | None = None) -> IDResult:
    """Whole-body inverse dynamics (MODEL.md eqs 3a, 3b, transfer rules, 1a, 1b), vectorised.

    body: BodyModel; states: SegmentStates (N frames; COMs must sit at ``body.com_fractions``,
    checked to ``com_tolerance`` m); contact: ContactState (N); pack: optional BodyWrench;
    transfer: "linear" (2005) | "smooth" (Ren 2008 as published); r_to: trailing-foot Fx/Fy at
    toe-off and cop_rule: "cop" | "moment" (both for "linear"); method: "kernel" | "subtree" | "recursion" (IDOptions); ds_memory: from the previous call's result when
    streaming frame by frame; unknown_leading: "split" | "reject" for double support with
    ``leading == -1``; ground: optional measured (force (N,2,2), cop (N,2,2)) per foot to drive
    the recursion instead of the predicted split (traditional ID; ``contact`` may then be None).
    See the module docstring for the conventions and rules. With the vectorised methods large batches are processed in blocks of ``block`` frames
    (cache-friendly; the double-support memory is carried across blocks, so the result does not
    depend on it); ``method="kernel"`` runs all frames in one compiled loop.
    """
    N = len(states)
    if block is None or N <= block or (method == "kernel" and ground is None):
        return _inverse_dynamics(body, states, contact, pack, transfer, r_to, cop_rule, g, method,
                                 ds_memory, unknown_leading, com_tolerance, ground)
    if int(block) < 1:
        raise ConfigError(f"inverse_dynamics: block={block!r}, expected a positive frame count")
    # every per-frame array must have N rows before it is cut into blocks
    arrays = [(f"states.{k}", getattr(states, k)) for k in (
        "t", "proximal", "distal", "com", "com_acc", "omega", "alpha", "valid")]
    if contact is not None:
        arrays += [(f"contact.{k}", getattr(contact, k))
                   for k in ("stance", "ds_progress", "leading")]
    if ground is not None:
        if not (isinstance(ground, (tuple, list)) and len(ground) == 2):
            raise DataError("inverse_dynamics: ground must be (force (N,2,2), cop (N,2,2))")
        arrays += [("ground force", ground[0]), ("ground cop", ground[1])]
    if pack is not None:
        arrays += [("pack.force", pack.force), ("pack.moment", pack.moment)]
    for key, arr in arrays:
        if np.shape(arr)[:1] != (N,):
            raise DataError(f"inverse_dynamics: {key} has shape {np.shape(arr)}, expected "
                            f"{N} frames first")
    parts = []
    mem = ds_memory
    for a in range(0, N, int(block)):
        rows = slice(a, min(N, a + int(block)))
        c = None if contact is None else ContactState(
            np.asarray(contact.stance)[rows], np.asarray(contact.ds_progress)[rows],
            np.asarray(contact.leading)[rows],
            np.asarray(contact.ds_duration)[rows] if contact.ds_duration is not None else None)
        gr = None if ground is None else (np.asarray(ground[0])[rows], np.asarray(ground[1])[rows])
        p = None if pack is None else BodyWrench(pack.segment, np.asarray(pack.force)[rows],
                                                 np.asarray(pack.moment)[rows])
        r = _inverse_dynamics(body, states.take(rows), c, p, transfer, r_to, cop_rule, g, method,
                              mem, unknown_leading, com_tolerance, gr)
        mem = r.ds_memory
        parts.append(r)
    cat = {k: np.concatenate([getattr(r, k) for r in parts]) for k in (
        "t", "ground_force", "cop", "ground_moment", "joint_force", "joint_moment",
        "joint_position", "joint_power", "residual_force", "residual_moment",
        "total_ground_force", "total_ground_moment", "hs_ratio", "flags")}
    counts = {k: sum(r.counts[k] for r in parts) for k in parts[0].counts}
    return IDResult(joint_names=parts[0].joint_names, counts=counts, ds_memory=mem, **cat)


def _inverse_dynamics(body, states, contact, pack, transfer, r_to, cop_rule, g, method,
                      ds_memory, unknown_leading, com_tolerance, ground=None) -> IDResult:
    """One block of frames of ``inverse_dynamics`` (same arguments)."""
    opts = IDOptions(transfer, r_to, cop_rule, g, method, unknown_leading, com_tolerance)
    return _id_block(IDModel.build(body, states.names, opts), states, contact, pack, ds_memory,
                     ground)


def _id_block(model: "IDModel", states, contact, pack, ds_memory, ground=None) -> IDResult:
    """N frames for a built IDModel (options already validated): the inputs checked, then the
    compiled kernel over the rows (``method="kernel"`` without measured ground forces,
    ``_id_rows_result``) or the vectorised kernel below."""
    o = model.options
    transfer, r_to, cop_rule, g, method = o.transfer, o.r_to, o.cop_rule, o.g, o.method
    unknown_leading, com_tolerance = o.unknown_leading, o.com_tolerance
    if tuple(states.names) != model.names:
        raise DataError(f"inverse_dynamics: states.names {tuple(states.names)} differ from the "
                        f"model's {model.names}")
    rb = model.rb
    pl = model.plan
    N = len(states)
    S = len(rb.names)
    prox = np.asarray(states.proximal, float)
    dist = np.asarray(states.distal, float)
    com = np.asarray(states.com, float)
    acc = np.asarray(states.com_acc, float)
    om = np.asarray(states.omega, float)
    al = np.asarray(states.alpha, float)
    for key, arr, shp in (("proximal", prox, (N, S, 2)), ("distal", dist, (N, S, 2)),
                          ("com", com, (N, S, 2)), ("com_acc", acc, (N, S, 2)),
                          ("omega", om, (N, S)), ("alpha", al, (N, S)),
                          ("valid", np.asarray(states.valid), (N,))):
        if arr.shape != shp:
            raise DataError(f"inverse_dynamics: states.{key} has shape {arr.shape}, expected {shp}")
    if contact is None:
        if ground is None:
            raise DataError("inverse_dynamics: contact is required unless measured ground "
                            "forces are given")
        # measured ground: contact only for the flags; any loaded foot counts as stance
        gF = np.asarray(ground[0], float)
        if gF.shape != (N, 2, 2):
            raise DataError(f"inverse_dynamics: ground force has shape {gF.shape}, expected "
                            f"{(N, 2, 2)}")
        st_m = gF[..., 1] > 0
        contact = ContactState(st_m, np.where(st_m.all(1), 0.5, np.nan),
                               np.where(st_m.all(1), 0, -1), np.full(N, np.nan))
    stance = np.asarray(contact.stance)
    prog = np.asarray(contact.ds_progress, float)
    lead = np.asarray(contact.leading)
    if stance.shape != (N, 2) or prog.shape != (N,) or lead.shape != (N,):
        raise DataError(f"inverse_dynamics: contact arrays have shapes stance {stance.shape}, "
                        f"ds_progress {prog.shape}, leading {lead.shape}; expected (N,2), (N,), "
                        f"(N,) with N = {N}")
    stance = stance.astype(bool)
    lead = lead.astype(int)
    floor_y = float(states.floor_y)
    if method == "kernel" and ground is None:
        return _id_rows_result(model, states, prox, dist, com, acc, om, al, stance, prog, lead,
                               floor_y, pack, ds_memory)

    # ---- per-frame validity
    flags = np.zeros(N, dtype=np.int64)
    fin = (np.isfinite(prox).all(axis=(1, 2)) & np.isfinite(dist).all(axis=(1, 2))
           & np.isfinite(com).all(axis=(1, 2)) & np.isfinite(acc).all(axis=(1, 2))
           & np.isfinite(om).all(axis=1) & np.isfinite(al).all(axis=1))
    valid = np.asarray(states.valid, bool) & fin
    flags[~valid] |= FLAG_STATES
    nst = stance.sum(axis=1)
    flags[nst == 0] |= FLAG_NO_STANCE
    ds = nst == 2
    single = nst == 1
    lead_known = (lead == 0) | (lead == 1)
    if unknown_leading == "split":
        even = ds & (lead == -1)
    else:
        even = np.zeros(N, dtype=bool)
    bad_c = ((ds & ~lead_known & ~even) | (ds & lead_known & ~np.isfinite(prog))
             | (single & (lead != -1)))
    flags[bad_c] |= FLAG_CONTACT
    flags[even] |= FLAG_EVEN_SPLIT
    if pack is not None:
        Fp, Mp = _pack_arrays(pack, rb, N)
        flags[~(np.isfinite(Fp).all(axis=1) & np.isfinite(Mp))] |= FLAG_PACK
    if ground is not None:
        gF = np.asarray(ground[0], float)
        gC = np.asarray(ground[1], float)
        if gF.shape != (N, 2, 2) or gC.shape != (N, 2, 2):
            raise DataError(f"inverse_dynamics: ground force/cop shapes {gF.shape}/{gC.shape}, "
                            f"expected {(N, 2, 2)} each")
        unloaded = (gF == 0).all(axis=2)
        gC = np.where(unloaded[..., None], 0.0, gC)
        flags = flags & ~(FLAG_NO_STANCE | FLAG_CONTACT | FLAG_EVEN_SPLIT)
        flags[~(np.isfinite(gF).all(axis=(1, 2)) & np.isfinite(gC).all(axis=(1, 2)))] |= FLAG_CONTACT
    ok = (flags & REJECT_MASK) == 0

    # ---- COM placement check (kinematics must have used body.com_fractions)
    if com_tolerance is not None and ok.any():
        expect = prox + pl.along[None, :, None] * (dist - prox)
        err = np.abs(com[ok] - expect[ok]).max(axis=(0, 2))
        worst = int(np.argmax(err))
        if err[worst] > com_tolerance:
            raise DataError(
                f"inverse_dynamics: states.com of {rb.names[worst]!r} is {err[worst]:.4g} m from "
                f"proximal + {pl.along[worst]:.4f} (distal - proximal); compute the COMs with "
                f"body.com_fractions(states.names)")

    with np.errstate(invalid="ignore", divide="ignore"):
        d = dist - prox
        L2 = (d * d).sum(-1)                                    # (N,S)
        if pl.has_normal:
            rn = pl.normal[None, :, None] * np.stack([-d[..., 1], d[..., 0]], -1)
            c = com + rn
            a = acc + al[..., None] * np.stack([-rn[..., 1], rn[..., 0]], -1) - (om ** 2)[..., None] * rn
        else:
            c, a = com, acc
        I = pl.icoef[None, :] * L2                              # (N,S)
        m = pl.mass
        W = m[None, :, None] * a
        W[..., 1] += m[None, :] * g                             # m (a - g), g = (0, -g)
        H = I * al + _cross(c, W)                               # about the origin

        # ---- totals (3a), (3b)
        Fg = W.sum(axis=1)
        Mg = H.sum(axis=1)
        if pack is not None:
            ti = rb.names.index(pack.segment)
            Mp_O = Mp + _cross(com[:, ti], Fp)
            Fg = Fg - Fp
            Mg = Mg - Mp_O

        # ---- split between the feet
        P = np.where(pl.jend[None, :, None] == 1, dist[:, pl.jseg], prox[:, pl.jseg])  # (N,J,2)
        ank = P[:, pl.ankle]                                    # (N,2 feet,2)
        p = np.clip(np.where(ds, prog, 0.0), 0.0, 1.0)
        clipped = int(np.count_nonzero(ok & ds & ((prog < 0) | (prog > 1))))
        dsv = ds & ok & lead_known
        evn = even & ok
        leadc = np.where(dsv, lead, 0)
        rows = np.nonzero(dsv)[0]
        li = leadc[rows]
        ti_ = 1 - li
        pr = p[rows]
        # values at the first frame of each double-support episode (the heel strike): total
        # Fx/Fy (r_HS), total Fx, Fy, and the total ground moment about the trailing ankle
        ank_t = ank[np.arange(N), 1 - leadc]
        ratio = Fg[:, 0] / Fg[:, 1]
        vals = np.stack([ratio, Fg[:, 0], Fg[:, 1], Mg - _cross(ank_t, Fg)], axis=-1)
        v0, ds_memory_out = _episode_start(dsv, lead, p, vals, ds_memory)
        v0 = v0[rows]
        if transfer == "linear":
            s_lead = pr
        else:
            fT = sta_component(pr)                              # Ren 2008: trailing foot
            s_lead = 1.0 - fT       # provisional; the trailing Fy is set from its HS value below
        share = stance.astype(float) * (single & ok)[:, None]
        share[rows, li] = s_lead
        share[rows, ti_] = 1.0 - s_lead
        share[evn] = 0.5
        GF = np.zeros((N, 2, 2))
        GF[..., 1] = share * Fg[:, None, 1]
        # horizontal
        GF[..., 0] = share * Fg[:, None, 0] * ((single & ok) | evn)[:, None]  # single: all Fx
        rhs_all = np.full(N, np.nan)
        rhs_all[rows] = v0[:, 0]
        if transfer == "linear":
            r = (1.0 - pr) * v0[:, 0] + pr * r_to
            fx_trail = r * GF[rows, ti_, 1]
        else:                                                   # Ren 2008, as published
            fy_trail = v0[:, 2] * fT
            GF[rows, ti_, 1] = fy_trail
            GF[rows, li, 1] = Fg[rows, 1] - fy_trail
            fx_trail = v0[:, 1] * sta_anterior(pr)
        GF[rows, ti_, 0] = fx_trail
        GF[rows, li, 0] = Fg[rows, 0] - fx_trail
        # moments about the ankles
        if ground is not None:                                  # measured: replaces the split
            GF = gF.copy()
            GM = _cross(gC - ank, GF)
            rhs_all[:] = np.nan
        else:
            B = Mg - _cross(ank, GF).sum(axis=1)                # = sum_i M_i
            GM = share * B[:, None] * ((single & ok) | evn)[:, None]
            GM[rows, li] = pr * B[rows]                         # cop_rule="moment"
            GM[rows, ti_] = (1.0 - pr) * B[rows]
            if transfer == "smooth":                            # Ren 2008: trailing moment
                m_trail = v0[:, 3] * fT
                GM[rows, ti_] = m_trail
                GM[rows, li] = B[rows] - m_trail
            elif cop_rule == "cop":
                fyl = GF[rows, li, 1]
                fyt = GF[rows, ti_, 1]
                den = pr * fyl + (1.0 - pr) * fyt
                good = den > 0          # else (no vertical load): the moment split, counted
                fallback = int(np.count_nonzero(~good))
                Ssum = B[rows[good]] / den[good]
                GM[rows[good], li[good]] = pr[good] * Ssum * fyl[good]
                GM[rows[good], ti_[good]] = (1.0 - pr[good]) * Ssum * fyt[good]
        fy = GF[..., 1]
        cop = np.empty((N, 2, 2))
        cop[..., 0] = np.where(fy > 0, ank[..., 0] + (GM + (floor_y - ank[..., 1]) * GF[..., 0]) / fy,
                               np.nan)
        cop[..., 1] = np.where(fy > 0, floor_y, np.nan)
        if ground is not None:
            cop = np.where(unloaded[..., None], np.nan, gC)

        # ---- external loads per segment (about the origin)
        EF = np.zeros((N, S, 2))
        EM = np.zeros((N, S))
        EF[:, pl.feet] = GF
        EM[:, pl.feet] = GM + _cross(ank, GF)
        if pack is not None:
            EF[:, ti] += Fp
            EM[:, ti] += Mp_O
        X = W - EF
        Y = H - EM
        if method == "subtree":
            JF = np.matmul(pl.subtree, X)                       # (N,J,2)
            JM = Y @ pl.subtree_T - _cross(P, JF)               # (N,J)
        else:
            J = len(pl.jp)
            JF = np.zeros((N, J, 2))
            JM = np.zeros((N, J))
            for s in rb.order:
                if s == pl.root:
                    continue
                j = int(rb.parent_joint[s])
                f = X[:, s].copy()
                mom = I[:, s] * al[:, s] - (EM[:, s] - _cross(c[:, s], EF[:, s]))
                for k in pl.child_joints[s]:
                    f += JF[:, k]
                    mom += JM[:, k] + _cross(P[:, k] - c[:, s], JF[:, k])
                JF[:, j] = f
                JM[:, j] = mom - _cross(P[:, j] - c[:, s], f)
        # ---- residual at the root (pelvis): its own (1a)/(1b) with its child joints' loads
        rt = pl.root
        kk = pl.root_children
        cr = c[:, rt]
        RF = X[:, rt] + JF[:, kk].sum(axis=1)
        RM = (I[:, rt] * al[:, rt] + (JM[:, kk] + _cross(P[:, kk] - cr[:, None], JF[:, kk])).sum(axis=1)
              - (EM[:, rt] - _cross(cr, EF[:, rt])))
        JP = JM * (om[:, pl.jc] - om[:, pl.jp])
        TGM = Mg + floor_y * Fg[:, 0]        # about (0, floor_y): M_O - (0, floor_y) x F

    if ground is not None or cop_rule != "cop" or transfer != "linear":
        fallback = 0
    bad = ~ok
    if bad.any():
        for arr in (GF, cop, GM, JF, JM, P, JP, RF, RM, Fg, TGM, rhs_all):
            arr[bad] = np.nan
    counts = {
        "frames": N,
        "rejected": int(np.count_nonzero(bad)),
        "invalid_states": int(np.count_nonzero(flags & FLAG_STATES)),
        "no_stance": int(np.count_nonzero(flags & FLAG_NO_STANCE)),
        "bad_contact": int(np.count_nonzero(flags & FLAG_CONTACT)),
        "bad_pack": int(np.count_nonzero(flags & FLAG_PACK)),
        "clipped_progress": clipped,
        "even_split": int(np.count_nonzero(evn)),
        "cop_rule_fallback": fallback,
        "unloaded_stance": int(np.count_nonzero(ok & (Fg[:, 1] <= 0))),
    }
    return IDResult(np.asarray(states.t, float), rb.joint_names, GF, cop, GM, JF, JM, P, JP,
                    RF, RM, Fg, TGM, rhs_all, flags, counts, ds_memory_out)


def _pack_arrays(pack: BodyWrench, rb: ResolvedBody, N: int):
    """The pack wrench's (N, 2) force and (N,) moment, checked (segment present, shapes)."""
    if pack.segment not in rb.names:
        raise DataError(f"inverse_dynamics: pack wrench acts on {pack.segment!r}, which is not "
                        f"a present segment ({rb.names})")
    Fp = np.asarray(pack.force, float)
    Mp = np.asarray(pack.moment, float)
    if Fp.shape != (N, 2) or Mp.shape != (N,):
        raise DataError(f"inverse_dynamics: pack force/moment shapes {Fp.shape}/{Mp.shape}, "
                        f"expected {(N, 2)}/{(N,)}")
    return Fp, Mp


@kernel
def _id_rows(K, ws, prox, dist, com, acc, om, al, valid, stance, prog, lead, floor_y, has_pack,
             Fp, Mp, ti, t, fa, fw, out):
    """``_id_frame`` over every row n of N (the double-support memory carried in ``ws`` from
    row to row), row n's record ws[:n_buf] scattered into ``out`` (N n_buf) field by field:
    slot i of a field starting at fa[i] with fw[i] values per frame goes to
    out[N fa[i] + n fw[i] + i - fa[i]], so each field is one C-ordered (N, ...) block. Returns
    -1, or the first row whose COM check failed (its error in ws, as ``_id_frame`` leaves it)."""
    N = prox.shape[0]
    nb = fa.shape[0]
    for n in range(N):
        fpx = 0.0
        fpy = 0.0
        mp = 0.0
        if has_pack:
            fpx = Fp[n, 0]
            fpy = Fp[n, 1]
            mp = Mp[n]
        if _id_frame(K, ws, prox, dist, com, acc, om, al, n, valid[n], stance[n, 0],
                     stance[n, 1], prog[n], lead[n], floor_y, has_pack, fpx, fpy, mp, ti, t[n]):
            return n
        for i in range(nb):
            out[N * fa[i] + n * fw[i] + i - fa[i]] = ws[i]
    return -1


def _id_rows_result(M: IDModel, states, prox, dist, com, acc, om, al, stance, prog, lead,
                    floor_y, pack, ds_memory) -> IDResult:
    """``method="kernel"``: the N frames through ``_id_rows`` (inputs checked by ``_id_block``),
    the records gathered into an IDResult. A COM farther than the tolerance from its axis point
    raises for the first such frame."""
    N = prox.shape[0]
    data = IDData(M, DsMemory.of(ds_memory))
    if pack is not None:
        Fp, Mp = _pack_arrays(pack, M.rb, N)
        ti = M.plan.index[pack.segment]
    else:
        Fp, Mp, ti = np.zeros((0, 2)), np.zeros(0), -1
    out = np.empty(N * M.n_buf)
    fa, fw = M.fields
    bad = _id_rows(M.K, data.ws, *(_f8(a) for a in (prox, dist, com, acc, om, al)),
                   _karr(states.valid, np.bool_), _karr(stance, np.bool_), _f8(prog),
                   _karr(lead, np.int64), floor_y, pack is not None,
                   _f8(Fp), _f8(Mp), ti, _f8(states.t), fa, fw, out)
    if bad >= 0:
        _raise_com(M, data)
    f = {k: out[N * a:N * b].reshape((N,) + shp[1:]) for k, (a, b, shp) in M.layout.items()}
    flags = out[N * _WS_CNT:N * (_WS_CNT + 1)].astype(np.int64)
    cnt = out[N * (_WS_CNT + 1):N * (_WS_CNT + 5)].reshape(4, N).sum(axis=1).astype(int).tolist()
    counts = {"frames": N, "rejected": int(np.count_nonzero(flags & _REJECT)),
              "invalid_states": int(np.count_nonzero(flags & FLAG_STATES)),
              "no_stance": int(np.count_nonzero(flags & FLAG_NO_STANCE)),
              "bad_contact": int(np.count_nonzero(flags & FLAG_CONTACT)),
              "bad_pack": int(np.count_nonzero(flags & FLAG_PACK)),
              "clipped_progress": cnt[0], "even_split": cnt[1], "cop_rule_fallback": cnt[2],
              "unloaded_stance": cnt[3]}
    t = f.pop("t")
    return IDResult(t, M.plan.joint_names, flags=flags, counts=counts,
                    ds_memory=tuple(data.memory), **f)


def _episode_start(dsv, lead, p, vals, memory):
    """Per frame, the values ``vals`` (N, K) at the first frame of its double-support episode
    (r_HS and the totals at heel strike; NaN outside double support).

    An episode starts at a double-support frame whose previous frame was not a solved
    double-support frame with the same leading foot and a progress not larger than this one.
    ``memory`` = (prev_ds, prev_lead, prev_p, prev_values) carries the episode over calls.
    """
    N, K = vals.shape
    if memory is None:
        memory = (False, -1, np.nan, (np.nan,) * K)
    m_ds, m_lead, m_p, m_v = memory
    m_v = np.asarray(m_v, dtype=float)
    if N == 1:                                   # streaming: the same rule on scalars
        d, ld, pp = bool(dsv[0]), int(lead[0]), float(p[0])
        cont = m_ds and m_lead == ld and m_p <= pp
        v = (vals[0] if not cont else m_v) if d else np.full(K, np.nan)
        return v[None, :].copy(), (d, ld, pp, tuple(float(x) for x in v))
    prev_ds = np.concatenate([[m_ds], dsv[:-1]])
    prev_lead = np.concatenate([[m_lead], lead[:-1]])
    prev_p = np.concatenate([[m_p], p[:-1]])
    with np.errstate(invalid="ignore"):
        cont = prev_ds & (prev_lead == lead) & (prev_p <= p)
    start = dsv & ~cont
    idx = np.where(start, np.arange(N), -1)
    last = np.maximum.accumulate(idx) if N else idx
    out = np.where((last >= 0)[:, None], vals[np.maximum(last, 0)], m_v[None, :])
    out = np.where(dsv[:, None], out, np.nan)
    if N:
        new_mem = (bool(dsv[-1]), int(lead[-1]), float(p[-1]), tuple(float(x) for x in out[-1]))
    else:
        new_mem = memory
    return out, new_mem


#: Ren et al. (2008) constants of the anterior-posterior transition function (see sta_anterior).
STA_K1 = float(np.exp(4.0 / 9.0))
STA_K2 = 0.5 * STA_K1 * float(np.exp(-16.0 / 9.0))


def sta_component(p):
    """Ren et al. (2008) smooth transition function of the trailing foot's ground reactions other
    than the fore-aft force (vertical force, and here the sagittal ground moment about its ankle):

        f(p) = exp(-(2 p)^3)     (Ren's f(t) = exp(-(t / T)^3), T = half the double support)

    p = t / T_ds in [0, 1] from the leading foot's heel strike; f(0) = 1, f(0.5) = exp(-1),
    f(1) = exp(-8) = 3.4e-4.  Source: Ren L, Jones RK, Howard D (2008) J Biomech 41:2750-2759,
    doi:10.1016/j.jbiomech.2008.06.001, as reproduced in OpenSimRT (mitkof6/OpenSimRT,
    RealTime/src/GRFMPrediction*.cpp, "STA functions by Ren et al.": exp(-(2 t / T_ds)^3)) and
    in the AP/vertical forms of J. Morales Galera (2017, Univ. Sevilla) quoted with T = half the
    double support; the paper's own text is not among the stored sources."""
    p = np.asarray(p, dtype=float)
    return np.exp(-(2.0 * p) ** 3)


def sta_anterior(p):
    """Ren et al. (2008) transition function of the trailing foot's fore-aft (anterior) force:

        f_AP(p) = k1 exp(-((t - t_P) / T)^2) - k2 t / T,   t_P = 2T/3, T = half the double support
                = e^(4/9) exp(-(2 p - 2/3)^2) - e^(-4/3) p   (p = t / T_ds)
        k1 = e^(4/9),  k2 = (k1 / 2) e^(-16/9)

    f_AP(0) = 1, f_AP(1) = 0 exactly; it rises to about 1.47 near p = 0.31 (the trailing foot's
    push-off exceeds the whole-body fore-aft force while the leading foot brakes).  Sources as
    ``sta_component`` (OpenSimRT: ``k1 exp(-(2 (t - T_ds/3) / T_ds)^2) - 2 k2 t / T_ds``)."""
    p = np.asarray(p, dtype=float)
    return STA_K1 * np.exp(-(2.0 * p - 2.0 / 3.0) ** 2) - 2.0 * STA_K2 * p


class InverseDynamicsStream:
    """Streaming form, the inverse-dynamics stage: ``step(states, contact, pack)`` with N = 1
    (or any N) frames per call; results equal the batch results frame by frame.

    Model/Data split: ``self.model`` (IDModel: resolved body, plan, validated options) is built
    once, on the first frame's segment names (or at construction when ``names`` is given);
    ``self.data`` (IDData) holds the per-stream buffer and the double-support memory. An N = 1
    call runs the compiled one-frame kernel ``_id_frame`` on the frame's arrays (no
    allocation but the result's one copy of the frame record, no re-planning, no re-validation
    of the string options) and returns a ``FrameResult``; other calls the vectorised batch
    kernel with the same model. Stage protocol (core/stages.py): ``state`` is the DsMemory,
    ``from_state`` rebuilds a stream that continues from it, ``flush()`` returns nothing
    (no frame is held back).
    """

    def __init__(self, body: BodyModel, names=None, **params):
        self.body = body
        self.options = IDOptions(**params)
        self.params = self.options          # the stage protocol's name for its parameters
        self.model: IDModel | None = None
        self.data: IDData | None = None
        self._memory = DsMemory()
        if names is not None:
            self._bind(tuple(names))

    def _bind(self, names: tuple) -> None:
        self.model = IDModel.build(self.body, names, self.options)
        self.data = self.model.create_data()
        self.data.memory = self._memory

    @property
    def memory(self) -> tuple | None:
        """The double-support memory as the ``ds_memory`` 4-tuple."""
        return tuple(self.state)

    @memory.setter
    def memory(self, value) -> None:
        m = DsMemory.of(value)
        self._memory = m
        if self.data is not None:
            self.data.memory = m

    @property
    def state(self) -> DsMemory:
        """The stage's state (the double-support memory)."""
        return self.data.memory if self.data is not None else self._memory

    @classmethod
    def from_state(cls, body: BodyModel, state: DsMemory, names=None,
                   **params) -> "InverseDynamicsStream":
        s = cls(body, names, **params)
        s.memory = state
        return s

    def flush(self) -> list:
        """Nothing is held back: every step answers its own frame."""
        return []

    def step(self, states: SegmentStates, contact: ContactState,
             pack: BodyWrench | None = None) -> IDResult:
        names = states.names
        if self.model is None or names != self.model.names:
            if self.model is not None:
                self._memory = self.data.memory
            self._bind(tuple(names))
        model, data = self.model, self.data
        tt = states.t
        n = tt.shape[0] if type(tt) is np.ndarray else len(states)
        if n != 1 or contact is None:
            res = _id_block(model, states, contact, pack, data.memory)
            data.memory = DsMemory.of(res.ds_memory)
            return res
        stance, prog, lead = contact.stance, contact.ds_progress, contact.leading
        if not (type(stance) is type(prog) is type(lead) is np.ndarray):
            stance, prog, lead = np.asarray(stance), np.asarray(prog), np.asarray(lead)
        if stance.shape != (1, 2) or prog.shape != (1,) or lead.shape != (1,):
            raise DataError(f"inverse_dynamics: contact arrays have shapes stance "
                            f"{stance.shape}, ds_progress {prog.shape}, leading {lead.shape}; "
                            f"expected (N,2), (N,), (N,) with N = 1")
        valid = states.valid
        if type(valid) is not np.ndarray or valid.shape != (1,):
            if np.shape(valid) != (1,):
                raise DataError(f"inverse_dynamics: states.valid has shape {np.shape(valid)}, "
                                f"expected (1,)")
            valid = np.asarray(valid)
        st = stance.tolist()[0]
        Fp = Mp = None
        seg = "trunk"
        if pack is not None:
            Fp, Mpa = pack.force, pack.moment
            if not (type(Fp) is type(Mpa) is np.ndarray):
                Fp, Mpa = np.asarray(Fp, float), np.asarray(Mpa, float)
            if Fp.shape != (1, 2) or Mpa.shape != (1,):
                raise DataError(f"inverse_dynamics: pack force/moment shapes {Fp.shape}/"
                                f"{Mpa.shape}, expected {(1, 2)}/{(1,)}")
            Fp, Mp, seg = Fp.tolist()[0], Mpa.tolist()[0], pack.segment
        _frame_call(model, data, states.proximal, states.distal, states.com, states.com_acc,
                    states.omega, states.alpha, valid[0], st[0], st[1], prog[0], lead[0],
                    states.floor_y, Fp, Mp, seg, tt[0])
        return FrameResult(data.ws[:model.n_buf].copy(), model)
