"""Inverse dynamics (MODEL.md eqs 1a, 1b, 3a, 3b and the double-support transfer rules).

Synthetic motions come from an analytic rigid 13-segment chain with constant segment lengths
(``synthetic_body``): every point's position, velocity and acceleration follows from the segment
angles by the rigid-body formulas, so the inputs are exact. Hand statics and the closed-form
checks below are written independently of the library's recursion.
"""

from __future__ import annotations

from pathlib import Path

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st_

from loadcarriage_ros.core.body import BodyModel
from loadcarriage_ros.core.errors import ConfigError, DataError
from loadcarriage_ros.core.inverse_dynamics import (
    FLAG_CONTACT, FLAG_EVEN_SPLIT, FLAG_NO_STANCE, FLAG_STATES, InverseDynamicsStream, inverse_dynamics)
from loadcarriage_ros.core.types import (SEGMENTS, BodyWrench, ContactState, SegmentFrames,
                                         SegmentStates)

G = 9.81
BODY_MASS = 75.0

# ---------------------------------------------------------------- synthetic rigid body
# lengths (m); the trunk is 0.4576 m so that the YAML's nominal carried poses are in metres known
LEN = {"pelvis": 0.10, "trunk": 0.4576, "head": 0.5308 * 0.4576,
       "humerus_r": 0.28, "humerus_l": 0.29, "forearm_r": 0.27, "forearm_l": 0.26,
       "thigh_r": 0.42, "thigh_l": 0.43, "shank_r": 0.41, "shank_l": 0.40,
       "foot_r": 0.20, "foot_l": 0.21}
# the ankle in the foot frame, from the heel (along the heel->toe axis, and +90 deg CCW of it)
ANKLE_IN_FOOT = np.array([0.05, 0.07])
# the shoulder on the trunk: (along from omphalion, off-axis +90 deg CCW), metres
SHOULDER_ON_TRUNK = np.array([0.88 * 0.4576, 0.02])
# parent of each segment in the chain and where its proximal-side joint sits
CHAIN = ("pelvis", "trunk", "head", "humerus_r", "humerus_l", "forearm_r", "forearm_l",
         "thigh_r", "thigh_l", "shank_r", "shank_l", "foot_r", "foot_l")


def _rot(th):
    return np.stack([np.cos(th), np.sin(th)], -1)


def _perp(v):
    return np.stack([-v[..., 1], v[..., 0]], -1)


def _point(base, base_v, base_a, th, om, al, local):
    """Point fixed in a body at local offset (along, normal) from `base` (rigid-body formulas)."""
    e = _rot(th)
    r = local[0] * e + local[1] * _perp(e)
    pos = base + r
    vel = base_v + om[:, None] * _perp(r)
    acc = base_a + al[:, None] * _perp(r) - (om ** 2)[:, None] * r
    return pos, vel, acc


def synthetic_body(t, angles, root, names=SEGMENTS, body=None, floor_y=0.0, carried_rigid=False):
    """SegmentStates of a rigid chain with constant lengths.

    angles: {segment: (theta, omega, alpha)} arrays (N,), segment axis angles (global).
    root: (pos, vel, acc) of the pelvis proximal point (mid hips), each (N, 2).
    carried_rigid: place head/humeri/forearms at the YAML's nominal carried pose on the trunk.
    Returns (states of `names`, dict of all endpoints for hand checks).
    """
    body = body or BodyModel.default(BODY_MASS)
    N = len(t)
    P = {}  # name -> (prox pos, vel, acc), (dist pos, vel, acc)

    def seg(name, prox):
        th, om, al = angles[name]
        dist = _point(*prox, th, om, al, np.array([LEN[name], 0.0]))
        P[name] = (prox, dist)

    th, om, al = angles["pelvis"]
    seg("pelvis", root)
    seg("trunk", P["pelvis"][1])
    tt, to, ta = angles["trunk"]
    seg("head", P["trunk"][1])
    for side in "rl":
        sh = _point(*P["trunk"][0], tt, to, ta, SHOULDER_ON_TRUNK)
        seg(f"humerus_{side}", sh)
        seg(f"forearm_{side}", P[f"humerus_{side}"][1])
        seg(f"thigh_{side}", P["pelvis"][0])
        seg(f"shank_{side}", P[f"thigh_{side}"][1])
        ank = P[f"shank_{side}"][1]
        fth, fom, fal = angles[f"foot_{side}"]
        heel = _point(*ank, fth, fom, fal, -ANKLE_IN_FOOT)
        seg(f"foot_{side}", heel)
    frac = body.com_fractions(names)
    S = len(names)
    prox = np.zeros((N, S, 2))
    dist = np.zeros((N, S, 2))
    com = np.zeros((N, S, 2))
    vel = np.zeros((N, S, 2))
    acc = np.zeros((N, S, 2))
    ang = np.zeros((N, S))
    omg = np.zeros((N, S))
    alp = np.zeros((N, S))
    for i, n in enumerate(names):
        (pp, pv, pa), (dp, dv, da) = P[n]
        f = frac[i]
        prox[:, i], dist[:, i] = pp, dp
        com[:, i] = pp + f * (dp - pp)
        vel[:, i] = pv + f * (dv - pv)
        acc[:, i] = pa + f * (da - pa)
        ang[:, i], omg[:, i], alp[:, i] = angles[n]
    st = SegmentStates(t=np.asarray(t, float), names=tuple(names), proximal=prox, distal=dist,
                       com=com, com_vel=vel, com_acc=acc, angle=ang, omega=omg, alpha=alp,
                       floor_y=floor_y)
    return st, P


def sines(t, mean, amp, freq, phase):
    w = 2 * np.pi * freq
    th = mean + amp * np.sin(w * t + phase)
    return th, amp * w * np.cos(w * t + phase), -amp * w * w * np.sin(w * t + phase)


def gait_like_angles(t, rigid_upper=False, seed=0):
    rng = np.random.default_rng(seed)
    base = {"pelvis": np.pi / 2, "trunk": np.pi / 2 - 0.05, "head": np.pi / 2,
            "humerus_r": -np.pi / 2, "humerus_l": -np.pi / 2, "forearm_r": -np.pi / 2 + 0.3,
            "forearm_l": -np.pi / 2 + 0.3, "thigh_r": -np.pi / 2, "thigh_l": -np.pi / 2,
            "shank_r": -np.pi / 2 - 0.1, "shank_l": -np.pi / 2 - 0.1, "foot_r": 0.0,
            "foot_l": 0.0}
    ang = {}
    for n, m0 in base.items():
        ph = np.pi if n.endswith("_l") else 0.0
        ang[n] = sines(t, m0, 0.05 + 0.3 * rng.random(), 1.0 + 0.3 * rng.random(),
                       ph + rng.random())
    if rigid_upper:  # head and arms rigidly with the trunk, at the YAML's nominal pose
        th, om, al = ang["trunk"]
        ang["head"] = (th, om, al)
        for s in ("humerus_r", "humerus_l", "forearm_r", "forearm_l"):
            ang[s] = (th + np.pi, om, al)
    return ang


def gait_root(t):
    x = sines(t, 0.0, 0.03, 2.0, 0.3)
    y = sines(t, 0.95, 0.02, 2.0, 1.1)
    v = 1.2
    return (np.stack([v * t + x[0], y[0]], -1), np.stack([v + x[1], y[1]], -1),
            np.stack([x[2], y[2]], -1))


def gait_contact(t, period=1.0, ds_frac=0.12):
    """Right single -> DS (left leads) -> left single -> DS (right leads), repeating."""
    ph = (t / period) % 1.0
    N = len(t)
    stance = np.zeros((N, 2), bool)
    prog = np.full(N, np.nan)
    lead = -np.ones(N, int)
    dur = np.full(N, np.nan)
    a = ph < 0.5 - ds_frac
    b = (ph >= 0.5 - ds_frac) & (ph < 0.5)
    c = (ph >= 0.5) & (ph < 1.0 - ds_frac)
    d = ph >= 1.0 - ds_frac
    stance[a, 0] = True
    stance[b] = True
    lead[b] = 1
    prog[b] = (ph[b] - (0.5 - ds_frac)) / ds_frac
    stance[c, 1] = True
    stance[d] = True
    lead[d] = 0
    prog[d] = (ph[d] - (1.0 - ds_frac)) / ds_frac
    dur[b | d] = ds_frac * period
    return ContactState(stance=stance, ds_progress=prog, leading=lead, ds_duration=dur)


def static_angles(N, forearm_horizontal=True):
    z = np.zeros(N)

    def c(v):
        return (np.full(N, v), z, z)
    fa = 0.0 if forearm_horizontal else -np.pi / 2
    return {"pelvis": c(np.pi / 2), "trunk": c(np.pi / 2), "head": c(np.pi / 2),
            "humerus_r": c(-np.pi / 2), "humerus_l": c(-np.pi / 2), "forearm_r": c(fa),
            "forearm_l": c(-np.pi / 2), "thigh_r": c(-np.pi / 2 + 0.1), "thigh_l": c(-np.pi / 2),
            "shank_r": c(-np.pi / 2 - 0.05), "shank_l": c(-np.pi / 2), "foot_r": c(0.0),
            "foot_l": c(0.05)}


def static_root(N):
    z = np.zeros((N, 2))
    return (np.tile([0.3, 0.9], (N, 1)), z, z)


def _contact(stance, prog, lead):
    stance = np.atleast_2d(np.asarray(stance, bool))
    N = stance.shape[0]
    prog = np.broadcast_to(np.asarray(prog, float), (N,)).copy()
    lead = np.broadcast_to(np.asarray(lead, int), (N,)).copy()
    return ContactState(stance=stance, ds_progress=prog, leading=lead,
                        ds_duration=np.where(np.isfinite(prog), 0.12, np.nan))


# ---------------------------------------------------------------- hand statics
SIDE_TREE = {  # segments distal to each joint (written out by hand)
    "neck": ["head"], "shoulder_r": ["humerus_r", "forearm_r"],
    "shoulder_l": ["humerus_l", "forearm_l"], "elbow_r": ["forearm_r"], "elbow_l": ["forearm_l"],
    "hip_r": ["thigh_r", "shank_r", "foot_r"], "hip_l": ["thigh_l", "shank_l", "foot_l"],
    "knee_r": ["shank_r", "foot_r"], "knee_l": ["shank_l", "foot_l"],
    "ankle_r": ["foot_r"], "ankle_l": ["foot_l"],
    "waist": ["trunk", "head", "humerus_r", "humerus_l", "forearm_r", "forearm_l"],
}


def test_static_single_support_matches_hand_statics():
    body = BodyModel.default(BODY_MASS)
    N = 3
    st, P = synthetic_body(np.arange(N) * 0.01, static_angles(N), static_root(N))
    res = inverse_dynamics(body, st, _contact([[True, False]] * N, np.nan, -1))
    W = BODY_MASS * G
    np.testing.assert_allclose(res.total_ground_force, np.tile([0.0, W], (N, 1)), atol=1e-9)
    np.testing.assert_allclose(res.ground_force[:, 0], np.tile([0.0, W], (N, 1)), atol=1e-9)
    np.testing.assert_allclose(res.ground_force[:, 1], 0.0, atol=1e-12)
    # body COM above the CoP (static)
    m = {n: body.mass(n) for n in SEGMENTS}
    com = {n: P[n][0][0] + body.segment(n).com_frac * (P[n][1][0] - P[n][0][0]) for n in SEGMENTS}
    xcom = sum(m[n] * com[n][:, 0] for n in SEGMENTS) / BODY_MASS
    np.testing.assert_allclose(res.cop[:, 0, 0], xcom, atol=1e-12)
    np.testing.assert_allclose(res.cop[:, 0, 1], 0.0)
    assert np.isnan(res.cop[:, 1]).all()
    # joint moments by hand: a free subtree hangs from its joint: M = sum (x_c - x_j) m g;
    # on the stance side the rest of the body rests on the joint: M = -sum_rest (x_c - x_j) m g
    joint_pt = {"neck": P["head"][0][0], "waist": P["trunk"][0][0],
                "shoulder_r": P["humerus_r"][0][0], "shoulder_l": P["humerus_l"][0][0],
                "elbow_r": P["forearm_r"][0][0], "elbow_l": P["forearm_l"][0][0],
                "hip_r": P["thigh_r"][0][0], "hip_l": P["thigh_l"][0][0],
                "knee_r": P["shank_r"][0][0], "knee_l": P["shank_l"][0][0],
                "ankle_r": P["shank_r"][1][0], "ankle_l": P["shank_l"][1][0]}
    for jn, below in SIDE_TREE.items():
        x_j = joint_pt[jn][:, 0]
        if "foot_r" in below:  # stance side
            rest = [n for n in SEGMENTS if n not in below]
            M = -sum((com[n][:, 0] - x_j) * m[n] * G for n in rest)
            Fy = -sum(m[n] for n in rest) * G
        else:
            M = sum((com[n][:, 0] - x_j) * m[n] * G for n in below)
            Fy = sum(m[n] for n in below) * G
        k = res.joint(jn)
        np.testing.assert_allclose(res.joint_moment[:, k], M, atol=1e-9, err_msg=jn)
        np.testing.assert_allclose(res.joint_force[:, k, 1], Fy, atol=1e-9, err_msg=jn)
        np.testing.assert_allclose(res.joint_force[:, k, 0], 0.0, atol=1e-9, err_msg=jn)
    # the horizontal forearm: elbow moment = m g x lever, CCW positive (forearm points forward)
    lever = body.segment("forearm_r").com_frac * LEN["forearm_r"]
    np.testing.assert_allclose(res.joint_moment[:, res.joint("elbow_r")],
                               body.mass("forearm_r") * G * lever, rtol=1e-12)
    np.testing.assert_allclose(res.joint_power, 0.0, atol=1e-12)
    np.testing.assert_allclose(res.residual_force, 0.0, atol=1e-9)
    np.testing.assert_allclose(res.residual_moment, 0.0, atol=1e-9)


@pytest.mark.parametrize("transfer", ["linear", "smooth"])
@pytest.mark.parametrize("cop_rule", ["cop", "moment"])
def test_static_double_support_with_pack(transfer, cop_rule):
    body = BodyModel.default(BODY_MASS)
    N = 5
    prog = np.linspace(0.0, 1.0, N)
    st, P = synthetic_body(np.arange(N) * 0.01, static_angles(N), static_root(N))
    # a static 10 kg pack 0.15 m behind and 0.1 m above the trunk COM: its weight on the trunk
    mp = 10.0
    d = np.array([-0.15, 0.10])
    force = np.tile([0.0, -mp * G], (N, 1))
    moment = np.full(N, d[0] * (-mp * G) - d[1] * 0.0)
    pack = BodyWrench("trunk", force, moment)
    res = inverse_dynamics(body, st, _contact([[True, True]] * N, prog, 1), pack=pack,
                           transfer=transfer, cop_rule=cop_rule, r_to=0.3)
    W = (BODY_MASS + mp) * G
    np.testing.assert_allclose(res.total_ground_force, np.tile([0.0, W], (N, 1)), atol=1e-9)
    np.testing.assert_allclose(res.ground_force.sum(axis=1), res.total_ground_force, atol=1e-9)
    lead_share = res.ground_force[:, 1, 1] / W
    expect = prog if transfer == "linear" else 1.0 - np.exp(-(2 * prog) ** 3)
    np.testing.assert_allclose(lead_share, expect, atol=1e-12)
    # horizontal: static so r_HS = 0; linear: trailing Fx/Fy = p r_to, leading takes the rest
    # (sum 0); smooth (Ren 2008): trailing Fx = Fx(HS) f_AP(p) = 0
    fy_t = res.ground_force[:, 0, 1]
    want_fx = prog * 0.3 * fy_t if transfer == "linear" else 0.0 * fy_t
    np.testing.assert_allclose(res.ground_force[:, 0, 0], want_fx, atol=1e-9)
    # whole-body moment balance about the origin, written by hand: ground + pack + gravity = 0
    com = {n: P[n][0][0] + body.segment(n).com_frac * (P[n][1][0] - P[n][0][0]) for n in SEGMENTS}
    grav = sum(-com[n][:, 0] * body.mass(n) * G for n in SEGMENTS)
    trunk_c = com["trunk"]
    pack_m = moment + trunk_c[:, 0] * force[:, 1]
    ground_m = sum(res.ground_moment[:, i] + _cross2(res.joint_position[:, res.joint(a)],
                                                     res.ground_force[:, i])
                   for i, a in enumerate(("ankle_r", "ankle_l")))
    np.testing.assert_allclose(ground_m + grav + pack_m, 0.0, atol=1e-9)
    # the CoP rule on the loaded frames
    loaded = (res.ground_force[:, :, 1] > 1e-9).all(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = res.ground_moment / res.ground_force[:, :, 1]
    if transfer == "smooth":
        # Ren 2008: the trailing ankle moment decays from its heel-strike value like Fy, so the
        # trailing CoP keeps its heel-strike offset from the ankle (cop_rule does not apply)
        np.testing.assert_allclose(res.ground_moment[:, 0],
                                   res.ground_moment[0, 0] * np.exp(-(2 * prog) ** 3), atol=1e-9)
        np.testing.assert_allclose(res.cop[:, 0, 0], res.cop[0, 0, 0], atol=1e-9)
    elif cop_rule == "cop":
        np.testing.assert_allclose((c[:, 1] / (c[:, 0] + c[:, 1]))[loaded], prog[loaded], atol=1e-9)
    else:
        B = res.ground_moment.sum(axis=1)
        np.testing.assert_allclose(res.ground_moment[:, 1], prog * B, atol=1e-9)
    # hand statics for the free limbs (unaffected by the split)
    x_e = P["forearm_r"][0][0][:, 0]
    np.testing.assert_allclose(res.joint_moment[:, res.joint("elbow_r")],
                               (com["forearm_r"][:, 0] - x_e) * body.mass("forearm_r") * G,
                               atol=1e-9)
    # the stance-side ankle moments from each foot's own statics: M_ankle + M_ground + foot weight
    for i, f in enumerate(("foot_r", "foot_l")):
        a = res.joint_position[:, res.joint(f"ankle_{f[-1]}")]
        M = -(res.ground_moment[:, i] - (com[f][:, 0] - a[:, 0]) * body.mass(f) * G)
        np.testing.assert_allclose(res.joint_moment[:, res.joint(f"ankle_{f[-1]}")], M, atol=1e-9)
    np.testing.assert_allclose(res.residual_force, 0.0, atol=1e-9)
    np.testing.assert_allclose(res.residual_moment, 0.0, atol=1e-9)


def _cross2(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _dynamic_case(N=600, rate=120.0, pack=True, seed=0):
    t = np.arange(N) / rate
    st, P = synthetic_body(t, gait_like_angles(t, seed=seed), gait_root(t))
    contact = gait_contact(t)
    wrench = None
    if pack:
        rng = np.random.default_rng(seed + 1)
        wrench = BodyWrench("trunk", np.stack([10 * np.sin(7 * t), -98 + 20 * np.cos(5 * t)], -1)
                            + rng.normal(0, 1, (N, 2)), 8 + 3 * np.sin(3 * t))
    return t, st, P, contact, wrench


@pytest.mark.parametrize("transfer", ["linear", "smooth"])
def test_residual_zero_and_methods_agree_dynamic(transfer):
    body = BodyModel.default(BODY_MASS)
    t, st, P, contact, pack = _dynamic_case()
    a = inverse_dynamics(body, st, contact, pack, transfer=transfer, method="subtree")
    b = inverse_dynamics(body, st, contact, pack, transfer=transfer, method="recursion")
    assert a.counts["rejected"] == 0
    scale = BODY_MASS * G
    assert np.abs(a.residual_force).max() < 1e-10 * scale
    assert np.abs(a.residual_moment).max() < 1e-10 * scale
    assert np.abs(b.residual_force).max() < 1e-10 * scale
    assert np.abs(b.residual_moment).max() < 1e-10 * scale
    np.testing.assert_allclose(a.joint_moment, b.joint_moment, atol=1e-9)
    np.testing.assert_allclose(a.joint_force, b.joint_force, atol=1e-9)
    # (3a) by hand: sum m (a - g) - F_p
    body_r = body.resolve(st.names)
    tot = (body_r.mass[None, :, None] * (st.com_acc - np.array([0.0, -G]))).sum(1) - pack.force
    np.testing.assert_allclose(a.total_ground_force, tot, atol=1e-9)
    np.testing.assert_allclose(a.ground_force.sum(1), tot, atol=1e-9)
    # no load on a swing foot, and the horizontal rule in double support
    sw = ~contact.stance
    assert np.all(a.ground_force[sw] == 0.0)
    ds = contact.stance.all(1)
    rows = np.nonzero(ds)[0]
    lead = contact.leading[rows]
    trail = 1 - lead
    p = contact.ds_progress[rows]
    fy_t = a.ground_force[rows, trail, 1]
    r_t = a.ground_force[rows, trail, 0] / fy_t
    # r_HS: the total Fx/Fy at each episode's first frame, found here by walking the frames
    rhs = np.empty(len(rows))
    hs = np.empty(len(rows), int)
    for k, n in enumerate(rows):
        if k == 0 or rows[k - 1] != n - 1:
            r0, n0 = tot[n, 0] / tot[n, 1], n
        rhs[k], hs[k] = r0, n0
    if transfer == "linear":
        np.testing.assert_allclose(r_t, (1 - p) * rhs + p * 0.35, rtol=1e-9, atol=1e-12)
    else:
        # Ren 2008, written out: trailing = heel-strike value x transition function
        f = np.exp(-(2 * p) ** 3)
        f_ap = math.exp(4 / 9) * np.exp(-(2 * p - 2 / 3) ** 2) - math.exp(-4 / 3) * p
        np.testing.assert_allclose(fy_t, tot[hs, 1] * f, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(a.ground_force[rows, trail, 0], tot[hs, 0] * f_ap,
                                   rtol=1e-12, atol=1e-9)
        ank = a.joint_position[:, [a.joint("ankle_r"), a.joint("ankle_l")]]
        at = ank[hs, trail]
        floor = np.array([0.0, st.floor_y])
        m_hs = a.total_ground_moment[hs] - _cross2(at - floor, tot[hs])
        np.testing.assert_allclose(a.ground_moment[rows, trail], m_hs * f, rtol=1e-9, atol=1e-9)
    # joint power = M (omega_child - omega_parent) for the knee, by name
    k = a.joint("knee_r")
    w = st.omega[:, st.index("shank_r")] - st.omega[:, st.index("thigh_r")]
    np.testing.assert_allclose(a.joint_power[:, k], a.joint_moment[:, k] * w, rtol=1e-12)


def test_single_support_dynamic_ankle_by_foot_newton_euler():
    """The stance foot's own Newton-Euler equations, written by hand, hold with the ID's loads."""
    body = BodyModel.default(BODY_MASS)
    t, st, P, contact, pack = _dynamic_case(N=200)
    res = inverse_dynamics(body, st, contact, pack)
    for i, side in enumerate("rl"):
        f = st.index(f"foot_{side}")
        m = body.mass(f"foot_{side}")
        L = np.linalg.norm(st.distal[:, f] - st.proximal[:, f], axis=1)
        I = m * (body.segment(f"foot_{side}").gyration_frac * L) ** 2
        k = res.joint(f"ankle_{side}")
        Fa = res.joint_force[:, k]
        Fg = res.ground_force[:, i]
        np.testing.assert_allclose(m * st.com_acc[:, f], Fa + Fg + [0, -m * G], atol=1e-9)
        c = st.com[:, f]
        a = res.joint_position[:, k]
        Mg_c = res.ground_moment[:, i] + _cross2(a - c, Fg)   # ground moment about the foot COM
        lhs = I * st.alpha[:, f]
        rhs = res.joint_moment[:, k] + _cross2(a - c, Fa) + Mg_c
        np.testing.assert_allclose(lhs, rhs, atol=1e-9)
        # CoP on the floor reproduces the moment about the ankle
        on = Fg[:, 1] > 0
        cop = res.cop[on, i]
        np.testing.assert_allclose(cop[:, 1], st.floor_y)
        np.testing.assert_allclose(_cross2(cop - a[on], Fg[on]), res.ground_moment[on, i],
                                   atol=1e-9)


def test_lumped_trunk_and_legs_equals_full_model_with_rigid_upper_body():
    """Head and arms moving rigidly with the trunk at the YAML's nominal pose: the trunk-and-legs
    marker set (head and arms lumped into the trunk) gives the same loads at the waist and below."""
    body = BodyModel.default(BODY_MASS)
    N = 300
    t = np.arange(N) / 120.0
    ang = gait_like_angles(t, rigid_upper=True)
    # shoulder on the trunk axis as in the YAML
    global SHOULDER_ON_TRUNK
    saved = SHOULDER_ON_TRUNK
    SHOULDER_ON_TRUNK = np.array([0.88 * 0.4576, 0.0])
    LEN_saved = dict(LEN)
    LEN.update({"humerus_r": (0.88 - 0.2644) * 0.4576, "humerus_l": (0.88 - 0.2644) * 0.4576,
                "forearm_r": 0.9545 * (0.88 - 0.2644) * 0.4576,
                "forearm_l": 0.9545 * (0.88 - 0.2644) * 0.4576})
    try:
        full, _ = synthetic_body(t, ang, gait_root(t))
        lower = ("pelvis", "trunk", "thigh_r", "thigh_l", "shank_r", "shank_l", "foot_r", "foot_l")
        part, _ = synthetic_body(t, ang, gait_root(t), names=lower)
    finally:
        SHOULDER_ON_TRUNK = saved
        LEN.clear()
        LEN.update(LEN_saved)
    contact = gait_contact(t)
    a = inverse_dynamics(body, full, contact)
    b = inverse_dynamics(body, part, contact)
    assert b.joint_names == ("waist", "hip_r", "hip_l", "knee_r", "knee_l", "ankle_r", "ankle_l")
    np.testing.assert_allclose(b.total_ground_force, a.total_ground_force, atol=1e-8)
    np.testing.assert_allclose(b.ground_force, a.ground_force, atol=1e-8)
    for jn in b.joint_names:
        np.testing.assert_allclose(b.joint_moment[:, b.joint(jn)], a.joint_moment[:, a.joint(jn)],
                                   atol=1e-8, err_msg=jn)
        np.testing.assert_allclose(b.joint_force[:, b.joint(jn)], a.joint_force[:, a.joint(jn)],
                                   atol=1e-8, err_msg=jn)
    assert np.abs(b.residual_moment).max() < 1e-9


def test_streaming_equals_batch():
    body = BodyModel.default(BODY_MASS)
    t, st, P, contact, pack = _dynamic_case(N=240)
    batch = inverse_dynamics(body, st, contact, pack, transfer="smooth")
    stream = InverseDynamicsStream(body, transfer="smooth")
    out = []
    for n in range(len(t)):
        c1 = ContactState(contact.stance[n:n + 1], contact.ds_progress[n:n + 1],
                          contact.leading[n:n + 1], contact.ds_duration[n:n + 1])
        p1 = BodyWrench("trunk", pack.force[n:n + 1], pack.moment[n:n + 1])
        out.append(stream.step(st.take(slice(n, n + 1)), c1, p1))
    jm = np.concatenate([o.joint_moment for o in out])
    gf = np.concatenate([o.ground_force for o in out])
    np.testing.assert_allclose(jm, batch.joint_moment, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(gf, batch.ground_force, rtol=1e-12, atol=1e-9)


def _one_frame_steps(stream, st, contact, pack, conv=lambda a: a):
    out = []
    for n in range(len(st)):
        s1 = st.take(slice(n, n + 1))
        for k in ("proximal", "distal", "com", "com_acc", "omega", "alpha"):
            setattr(s1, k, conv(getattr(s1, k)))
        c1 = ContactState(contact.stance[n:n + 1], contact.ds_progress[n:n + 1],
                          contact.leading[n:n + 1], contact.ds_duration[n:n + 1])
        p1 = BodyWrench("trunk", pack.force[n:n + 1], pack.moment[n:n + 1])
        out.append(stream.step(s1, c1, p1))
    return out


def test_one_frame_kernel_is_compiled_at_construction_and_takes_any_numeric_input():
    """The stream compiles its kernel when the model is built (numba on): the live frames add no
    signature, so no frame pays a compile; float32, Fortran-ordered and list inputs go through
    the float64 conversion and give the numbers of the same values given as float64."""
    from loadcarriage_ros.core import _jit
    from loadcarriage_ros.core.inverse_dynamics import _id_frame
    body = BodyModel.default(BODY_MASS)
    t, st, P, contact, pack = _dynamic_case(N=60)
    stream = InverseDynamicsStream(body, st.names, transfer="smooth")
    n_sig = len(_id_frame.signatures) if _jit.ENABLED else 0
    if _jit.ENABLED:
        assert n_sig >= 1
    ref = _one_frame_steps(stream, st, contact, pack)
    if _jit.ENABLED:
        assert len(_id_frame.signatures) == n_sig
    f32 = _one_frame_steps(InverseDynamicsStream(body, transfer="smooth"), st, contact, pack,
                           lambda a: a.astype(np.float32))
    f32_as_64 = _one_frame_steps(InverseDynamicsStream(body, transfer="smooth"), st, contact,
                                 pack, lambda a: a.astype(np.float32).astype(np.float64))
    fort = _one_frame_steps(InverseDynamicsStream(body, transfer="smooth"), st, contact, pack,
                            np.asfortranarray)
    lists = _one_frame_steps(InverseDynamicsStream(body, transfer="smooth"), st, contact, pack,
                             lambda a: a.tolist())

    def read_only(a):
        a = a.copy()
        a.setflags(write=False)
        return a
    ro = _one_frame_steps(InverseDynamicsStream(body, transfer="smooth"), st, contact, pack,
                          read_only)
    if _jit.ENABLED:                    # converted, not compiled for: still no new signature
        assert len(_id_frame.signatures) == n_sig
    for key in ("joint_moment", "ground_force", "cop", "residual_force", "hs_ratio", "flags"):
        np.testing.assert_array_equal(np.concatenate([getattr(o, key) for o in f32]),
                                      np.concatenate([getattr(o, key) for o in f32_as_64]), key)
        for other in (fort, lists, ro):
            np.testing.assert_array_equal(np.concatenate([getattr(o, key) for o in other]),
                                          np.concatenate([getattr(o, key) for o in ref]), key)
    assert not np.array_equal(np.concatenate([o.joint_moment for o in f32]),
                              np.concatenate([o.joint_moment for o in ref]))


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("opts", [dict(), dict(cop_rule="moment", unknown_leading="reject"),
                                  dict(transfer="smooth")])
def test_batch_kernel_equals_vectorised_batch(seed, opts):
    """``method="kernel"`` (the compiled one-frame kernel over the rows, the default) against
    the vectorised ``method="subtree"`` and ``"recursion"`` on random states with rejected,
    even-split and clipped frames: every output to 1e-12 (relative to the largest load), NaNs,
    flags, counts and the double-support memory equal; also across blocks and without pack."""
    import copy as _copy

    from test_id_model import FIELDS, _random_case

    from loadcarriage_ros.core.body import DEFAULT_TABLE
    body, st, c, pack = _random_case(seed)
    if seed == 3:                                   # an off-axis lumped COM (head off the trunk)
        table = _copy.deepcopy(DEFAULT_TABLE)
        table["segments"]["head"]["carried"]["proximal"] = [1.0, 0.08]
        table["segments"]["head"]["carried"]["distal"] = [1.5, 0.12]
        names = tuple(n for n in SEGMENTS if n != "head")
        body, st, c, pack = _random_case(seed, body=BodyModel.from_table(table, 80.0),
                                         names=names)
    for p in (pack, None):
        ref = inverse_dynamics(body, st, c, p, method="subtree", r_to=0.3, **opts)
        rec = inverse_dynamics(body, st, c, p, method="recursion", r_to=0.3, **opts)
        for got in (inverse_dynamics(body, st, c, p, r_to=0.3, **opts),
                    inverse_dynamics(body, st, c, p, method="kernel", r_to=0.3, block=7, **opts)):
            scale = max(1.0, float(np.nanmax(np.abs(ref.joint_moment))),
                        float(np.nanmax(np.abs(ref.joint_force))))
            for key in FIELDS + ("t",):
                for want in (ref, rec):
                    a, b = getattr(got, key), getattr(want, key)
                    assert a.shape == b.shape, key
                    np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=key)
                    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * scale, err_msg=key)
            np.testing.assert_array_equal(got.flags, ref.flags)
            assert got.flags.dtype == ref.flags.dtype and got.joint_names == ref.joint_names
            assert got.counts == ref.counts
            assert got.ds_memory[:3] == ref.ds_memory[:3] or (
                got.ds_memory[:2] == ref.ds_memory[:2] and np.isnan(ref.ds_memory[2])
                and np.isnan(got.ds_memory[2]))
            np.testing.assert_allclose(got.ds_memory[3], ref.ds_memory[3], rtol=1e-12)
    assert ref.counts["rejected"] >= 4


def test_flight_nan_and_bad_contact_frames_are_flagged_not_invented():
    body = BodyModel.default(BODY_MASS)
    t, st, P, contact, pack = _dynamic_case(N=120, pack=False)
    ref = inverse_dynamics(body, st, contact)
    stance = contact.stance.copy()
    lead = contact.leading.copy()
    prog = contact.ds_progress.copy()
    stance[10] = False                      # flight
    ds_rows = np.nonzero(stance.all(1))[0]
    lead[ds_rows[0]] = 2                    # double support with an impossible leading foot
    single_rows = np.nonzero(stance.sum(1) == 1)[0]
    lead[single_rows[3]] = 0                # single support claiming a leading foot
    bad = ContactState(stance, prog, lead, contact.ds_duration)
    st2 = st.take(slice(None))
    st2.com_acc = st2.com_acc.copy()
    st2.com_acc[20, 3, 1] = np.nan          # a NaN kinematic frame
    st2.valid = st2.valid.copy()
    st2.valid[30] = False                   # a frame the kinematics could not produce
    res = inverse_dynamics(body, st2, bad)
    assert res.flags[10] & FLAG_NO_STANCE
    assert res.flags[ds_rows[0]] & FLAG_CONTACT
    assert res.flags[single_rows[3]] & FLAG_CONTACT
    assert res.flags[20] & FLAG_STATES and res.flags[30] & FLAG_STATES
    rej = np.zeros(len(t), bool)
    rej[[10, ds_rows[0], single_rows[3], 20, 30]] = True
    assert res.counts["rejected"] == 5
    assert res.counts["no_stance"] == 1 and res.counts["invalid_states"] == 2
    assert res.counts["bad_contact"] == 2
    assert np.isnan(res.joint_moment[rej]).all() and np.isnan(res.ground_force[rej]).all()
    assert np.isnan(res.residual_moment[rej]).all()
    # the other frames are untouched, except the double-support episode whose first frame was
    # rejected: it restarts (r_HS from its next frame), which only changes horizontal forces there
    same = ~rej
    ep = np.zeros(len(t), bool)
    k = ds_rows[0]
    while k < len(t) and contact.stance[k].all():
        ep[k] = True
        k += 1
    keep = same & ~ep
    np.testing.assert_allclose(res.joint_moment[keep], ref.joint_moment[keep], atol=1e-12)
    np.testing.assert_allclose(res.ground_force[same][:, :, 1], ref.ground_force[same][:, :, 1],
                               atol=1e-12)


def test_double_support_with_unknown_leading_foot_even_split_or_reject():
    body = BodyModel.default(BODY_MASS)
    N = 3
    st, _ = synthetic_body(np.arange(N) * 0.01, static_angles(N), static_root(N))
    c = _contact([[True, True]] * N, 0.5, -1)
    res = inverse_dynamics(body, st, c)
    assert res.counts["even_split"] == N and res.counts["rejected"] == 0
    assert np.all(res.flags & FLAG_EVEN_SPLIT) and not res.rejected.any()
    np.testing.assert_allclose(res.ground_force[:, 0], res.ground_force[:, 1], atol=1e-12)
    np.testing.assert_allclose(res.ground_force[:, 0, 1], BODY_MASS * G / 2, rtol=1e-12)
    np.testing.assert_allclose(res.ground_moment[:, 0], res.ground_moment[:, 1], atol=1e-12)
    assert np.abs(res.residual_moment).max() < 1e-9
    rej = inverse_dynamics(body, st, c, unknown_leading="reject")
    assert rej.rejected.all() and rej.counts["bad_contact"] == N
    assert np.isnan(rej.joint_moment).all()


def test_progress_outside_unit_interval_is_clipped_and_counted():
    body = BodyModel.default(BODY_MASS)
    N = 4
    st, _ = synthetic_body(np.arange(N) * 0.01, static_angles(N), static_root(N))
    res = inverse_dynamics(body, st, _contact([[True, True]] * N, [-0.2, 0.5, 1.0, 1.3], 0))
    assert res.counts["clipped_progress"] == 2
    W = BODY_MASS * G
    np.testing.assert_allclose(res.ground_force[:, 0, 1] / W, [0.0, 0.5, 1.0, 1.0], atol=1e-12)


def test_bad_structure_raises():
    body = BodyModel.default(BODY_MASS)
    N = 3
    st, _ = synthetic_body(np.arange(N) * 0.01, static_angles(N), static_root(N))
    c = _contact([[True, False]] * N, np.nan, -1)
    # unknown segment name
    bad = st.take(slice(None))
    bad.names = ("skull",) + st.names[1:]
    with pytest.raises(DataError, match="skull"):
        inverse_dynamics(body, bad, c)
    # a foot missing (no place for the ground force)
    keep = [i for i, n in enumerate(SEGMENTS) if n != "foot_l"]
    st2 = SegmentStates(st.t, tuple(SEGMENTS[i] for i in keep), st.proximal[:, keep],
                        st.distal[:, keep], st.com[:, keep], st.com_vel[:, keep],
                        st.com_acc[:, keep], st.angle[:, keep], st.omega[:, keep],
                        st.alpha[:, keep])
    with pytest.raises(DataError, match="foot_l"):
        inverse_dynamics(body, st2, c)
    # COMs not at the body model's fractions
    wrong = st.take(slice(None))
    wrong.com = wrong.proximal + 0.5 * (wrong.distal - wrong.proximal)
    with pytest.raises(DataError, match="com_fractions"):
        inverse_dynamics(body, wrong, c)
    # contact of the wrong length; pack on an absent segment; bad options
    with pytest.raises(DataError, match="contact"):
        inverse_dynamics(body, st, _contact([[True, False]] * (N + 1), np.nan, -1))
    with pytest.raises(DataError, match="pack"):
        inverse_dynamics(body, st, c,
                         BodyWrench("trunk", np.zeros((N + 1, 2)), np.zeros(N + 1)))
    with pytest.raises(ConfigError, match="transfer"):
        inverse_dynamics(body, st, c, transfer="cubic")
    with pytest.raises(ConfigError, match="cop_rule"):
        inverse_dynamics(body, st, c, cop_rule="x")


# ---------------------------------------------------------------- the real trial (if io is ready)
DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


@pytest.fixture(scope="module")
def real_trial():
    """gait2354 walking trial through io (TRC, marker map, CAST) + kinematics + gait events."""
    data = DATA / "gait2354"
    if not (data / "subject01_walk1.trc").exists():
        pytest.skip(f"../shared/data not found: {data}")
    from loadcarriage_ros.core.gait import contact_state, detect_events
    from loadcarriage_ros.core.kinematics import segment_states
    from conftest import gait2354_frames
    frames = gait2354_frames()
    body = BodyModel.default(72.6)
    states = segment_states(frames, body.com_fractions(frames.names))
    contact = contact_state(detect_events(states), states.t)
    real_trial_frames[:] = [frames]
    return body, states, contact


real_trial_frames: list = []


def test_real_trial_residual_zero_every_frame(real_trial):
    body, states, contact = real_trial
    scale = 72.6 * G
    for transfer in ("linear", "smooth"):
        res = inverse_dynamics(body, states, contact, transfer=transfer)
        ok = ~res.rejected
        assert ok.sum() > 0.9 * len(res), res.counts
        assert np.abs(res.residual_force[ok]).max() < 1e-10 * scale
        assert np.abs(res.residual_moment[ok]).max() < 1e-10 * scale
        b = inverse_dynamics(body, states, contact, transfer=transfer, method="recursion")
        np.testing.assert_allclose(b.joint_moment[ok], res.joint_moment[ok], atol=1e-9)
        assert np.abs(b.residual_moment[ok]).max() < 1e-10 * scale


def test_real_trial_against_force_plates_and_opensim(real_trial):
    """Predicted ground reactions (kinematics only) against the measured plates, and sagittal
    joint moments against OpenSim's 3-D ID (driven by the measured forces): a plausibility and
    sign-convention check (measured when written: total Fy RMS 3.3 % BW, per-foot Fy 5-7 % BW,
    moment correlations 0.68-0.88)."""
    from loadcarriage_ros.io.opensim import read_grf_mot, read_sto
    from loadcarriage_ros.io.segments import forceplates_to_sagittal
    body, st, contact = real_trial
    repo = Path(__file__).resolve().parents[1]
    fp = forceplates_to_sagittal(read_grf_mot(DATA / "gait2354" / "subject01_walk1_grf.mot"),
                                 repo / "config" / "markers_gait2354.yaml")
    assert fp.names == ("r", "l")
    F = np.stack([np.stack([np.interp(st.t, fp.t, fp.force[:, k, d]) for d in range(2)], -1)
                  for k in range(2)], 1)
    res = inverse_dynamics(body, st, contact)
    ok = ~res.rejected
    BW = 72.6 * G

    def rms(a):
        return float(np.sqrt(np.mean(a ** 2)))
    e_tot_y = rms(res.total_ground_force[ok, 1] - F[ok].sum(1)[:, 1]) / BW
    e_tot_x = rms(res.total_ground_force[ok, 0] - F[ok].sum(1)[:, 0]) / BW
    e_foot = [rms(res.ground_force[ok, k, 1] - F[ok, k, 1]) / BW for k in range(2)]
    ref = read_sto(DATA / "gait2354" / "ref_inverse_dynamics.sto")
    corr = {}
    for side in "rl":
        for jn, col in (("hip", "hip_flexion"), ("knee", "knee_angle"), ("ankle", "ankle_angle")):
            y = ref[f"{col}_{side}_moment"]
            x = np.interp(ref.time, st.t, res.joint_moment[:, res.joint(f"{jn}_{side}")])
            corr[f"{jn}_{side}"] = float(np.corrcoef(x, y)[0, 1])
    print(f"\nreal trial: total Fy RMS {100 * e_tot_y:.1f} % BW, Fx {100 * e_tot_x:.1f} % BW, "
          f"per-foot Fy {100 * e_foot[0]:.1f} / {100 * e_foot[1]:.1f} % BW; moment correlation "
          f"with OpenSim {', '.join(f'{k} {v:.2f}' for k, v in corr.items())}")
    assert e_tot_y < 0.05 and e_tot_x < 0.05
    assert max(e_foot) < 0.10
    assert min(corr.values()) > 0.5      # same sign conventions (CCW = flexion/extension/dorsi)
    # double support only: the transfer rules against the plates (the CoP readings compared by
    # the ground moment about each ankle, measured = (cop - ankle) x F, free moment ignored)
    ds = contact.stance.all(1) & ok
    cop_meas = np.stack([np.interp(st.t, fp.t, fp.cop[:, k, 0]) for k in range(2)], 1)
    report = []
    for transfer in ("linear", "smooth"):
        for rule in ("cop", "moment"):
            r = inverse_dynamics(body, st, contact, transfer=transfer, cop_rule=rule)
            ank = r.joint_position[:, [r.joint("ankle_r"), r.joint("ankle_l")]]
            Mm = ((cop_meas - ank[..., 0]) * F[..., 1] - (st.floor_y - ank[..., 1]) * F[..., 0])
            loaded = (F[..., 1] > 50) & ds[:, None]
            e_m = rms((r.ground_moment - Mm)[loaded])
            e_fy = rms((r.ground_force[..., 1] - F[..., 1])[ds]) / BW
            report.append(f"{transfer}/{rule}: Fy {100 * e_fy:.1f} % BW, M_ankle {e_m:.1f} N*m")
            if transfer == "linear":
                assert e_fy < 0.15
    print("double support vs plates: " + "; ".join(report))
    # the same recursion driven by the measured plates (traditional ID) against OpenSim
    cop_m = np.stack([cop_meas, np.full_like(cop_meas, st.floor_y)], -1)
    Fm = np.where((F[..., 1] > 20)[..., None], F, 0.0)
    meas = inverse_dynamics(body, st, None, ground=(Fm, np.nan_to_num(cop_m)))
    corr_m = {}
    for side in "rl":
        for jn, col in (("hip", "hip_flexion"), ("knee", "knee_angle"), ("ankle", "ankle_angle")):
            y = ref[f"{col}_{side}_moment"]
            x = np.interp(ref.time, st.t, meas.joint_moment[:, meas.joint(f"{jn}_{side}")])
            corr_m[f"{jn}_{side}"] = (float(np.corrcoef(x, y)[0, 1]), rms(x - y))
    print("measured-force ID vs OpenSim, correlation / RMS (N*m): "
          + ", ".join(f"{k} {c:.2f} / {e:.1f}" for k, (c, e) in corr_m.items()))
    assert min(c for c, _ in corr_m.values()) > 0.75
    assert corr_m["ankle_r"][0] > 0.95 and corr_m["ankle_l"][0] > 0.95


def test_real_trial_fixed_lag_kinematics_converge_to_batch(real_trial):
    """Inverse dynamics on the streaming (fixed-lag) kinematics approaches the zero-phase batch
    result as the lag grows (same contact state, interior frames 20..130)."""
    from loadcarriage_ros.core.kinematics import segment_states
    body, st, contact = real_trial
    frames = real_trial_frames[0]
    ref = inverse_dynamics(body, st, contact)
    errs = {}
    for lag in (10, 20, 40):
        sl = segment_states(frames, body.com_fractions(frames.names), lag=lag,
                            estimator="butterworth")
        r = inverse_dynamics(body, sl, contact)
        d = (r.joint_moment - ref.joint_moment)[20:131]
        errs[lag] = float(np.sqrt(np.mean(d ** 2)))
    print(f"\nfixed-lag ID joint-moment RMS error vs batch (N*m): {errs}")
    assert errs[10] > errs[20] > errs[40]
    assert errs[40] < 0.01


def test_blocked_batch_equals_single_block():
    body = BodyModel.default(BODY_MASS)
    t, st, P, contact, pack = _dynamic_case(N=500)
    one = inverse_dynamics(body, st, contact, pack, block=None)
    blk = inverse_dynamics(body, st, contact, pack, block=37)
    for k in ("ground_force", "joint_moment", "joint_force", "residual_moment", "hs_ratio",
              "cop", "flags"):
        np.testing.assert_array_equal(getattr(blk, k), getattr(one, k), err_msg=k)
    assert blk.counts == one.counts
    with pytest.raises(DataError, match="pack.force"):
        inverse_dynamics(body, st, contact, BodyWrench("trunk", pack.force[:-1], pack.moment),
                         block=37)


def test_measured_ground_closure_and_residual_identity():
    """Feeding the predicted ground reactions back as 'measured' reproduces every joint load; a
    perturbed 'measurement' leaves exactly the perturbation as the pelvis residual."""
    body = BodyModel.default(BODY_MASS)
    t, st, P, contact, pack = _dynamic_case(N=300)
    pred = inverse_dynamics(body, st, contact, pack)
    cop = pred.cop.copy()
    F = pred.ground_force.copy()
    meas = inverse_dynamics(body, st, None, pack, ground=(F, cop), block=64)
    assert meas.counts["rejected"] == 0
    np.testing.assert_allclose(meas.joint_moment, pred.joint_moment, atol=1e-8)
    np.testing.assert_allclose(meas.joint_force, pred.joint_force, atol=1e-9)
    np.testing.assert_allclose(meas.ground_moment, pred.ground_moment, atol=1e-8)
    dF = np.array([3.0, -7.0])
    F2 = F.copy()
    loaded = F[:, 0, 1] > 0
    F2[loaded, 0] += dF
    m2 = inverse_dynamics(body, st, None, pack, ground=(F2, cop))
    np.testing.assert_allclose(m2.residual_force[loaded], np.tile(-dF, (loaded.sum(), 1)),
                               atol=1e-9)
    bad = cop.copy()
    bad[5, 0, 0] = np.nan
    F3 = F.copy()
    F3[5, 0] = [1.0, 100.0]
    m3 = inverse_dynamics(body, st, None, ground=(F3, bad))
    assert m3.rejected[5] and m3.counts["rejected"] == 1


def test_real_overground_trunk_and_legs_trial_walking5():
    """walking5.c3d (overground, trunk + legs only: head and arms carried with the trunk): zero
    residual every frame with the lumped model, and the predicted right-foot reaction against
    plate 2, which holds a whole right step (the left step is only partly on plate 1: during left
    single support that plate reads about half the body weight, so it is not compared)."""
    c3d = DATA / "c3d" / "walking5.c3d"
    if not c3d.exists():
        pytest.skip(f"../shared/data not found: {c3d}")
    pytest.importorskip("ezc3d")
    from loadcarriage_ros.core.gait import contact_state, detect_events
    from loadcarriage_ros.core.kinematics import segment_states
    from loadcarriage_ros.io.c3d import read_c3d
    from loadcarriage_ros.io.segments import (assign_plates_to_feet, complete_frames,
                                              forceplates_to_sagittal, markers_to_segments,
                                              plates_by_foot)
    mm = Path(__file__).resolve().parents[1] / "config" / "markers_walking5.yaml"
    markers, fp = read_c3d(c3d)
    frames = markers_to_segments(markers, mm)
    full = np.nonzero(complete_frames(frames))[0]
    rows = slice(full[0], full[-1] + 1)
    frames = SegmentFrames(frames.t[rows], frames.names, frames.proximal[rows],
                           frames.distal[rows], frames.floor_y)
    assert "head" not in frames.names and "humerus_r" not in frames.names
    import yaml
    mass = float(yaml.safe_load(mm.read_text())["body_mass"])   # the map's estimate (66.5 kg)
    body = BodyModel.default(mass)
    st = segment_states(frames, body.com_fractions(frames.names))
    contact = contact_state(detect_events(st), st.t)
    res = inverse_dynamics(body, st, contact)
    ok = ~res.rejected
    assert ok.sum() > 0.9 * len(res)
    BW = mass * G
    assert np.abs(res.residual_force[ok]).max() < 1e-10 * BW
    assert np.abs(res.residual_moment[ok]).max() < 1e-10 * BW
    pf = forceplates_to_sagittal(plates_by_foot(fp, assign_plates_to_feet(fp, markers, mm)), mm)
    k = pf.names.index("r")
    Fy = np.interp(st.t, pf.t, pf.force[:, k, 1])
    sel = ok & contact.stance[:, 0] & (Fy > 20)
    assert sel.sum() > 50
    e = float(np.sqrt(np.mean((res.ground_force[sel, 0, 1] - Fy[sel]) ** 2))) / BW
    print(f"\nwalking5 right step on plate 2: predicted Fy RMS error {100 * e:.1f} % BW "
          f"over {sel.sum()} frames")
    assert e < 0.15


def test_double_support_without_vertical_load_falls_back_counted():
    """Every segment accelerating down at 2 g: the ground must pull (Fy < 0); the CoP reading
    is undefined, the moment split is used instead and counted; loads stay consistent."""
    body = BodyModel.default(BODY_MASS)
    N = 4
    st, _ = synthetic_body(np.arange(N) * 0.01, static_angles(N), static_root(N))
    st.com_acc = st.com_acc + np.array([0.0, -2 * G])
    res = inverse_dynamics(body, st, _contact([[True, True]] * N, [0.2, 0.4, 0.6, 0.8], 0))
    np.testing.assert_allclose(res.total_ground_force[:, 1], -BODY_MASS * G, rtol=1e-12)
    assert res.counts["cop_rule_fallback"] == N and res.counts["unloaded_stance"] == N
    assert np.isfinite(res.joint_moment).all() and np.isnan(res.cop).all()
    B = res.ground_moment.sum(1)
    np.testing.assert_allclose(res.ground_moment[:, 0], [0.2, 0.4, 0.6, 0.8] * B, atol=1e-9)
    assert np.abs(res.residual_moment).max() < 1e-9


@settings(max_examples=40, deadline=None)
@given(seed=st_.integers(0, 2 ** 31 - 1), transfer=st_.sampled_from(["linear", "smooth"]),
       cop_rule=st_.sampled_from(["cop", "moment"]))
def test_property_random_states_and_contacts(seed, transfer, cop_rule):
    """Arbitrary (not even rigid) segment states, contacts and pack loads: the split always sums
    to the totals (3a)/(3b), the pelvis residual vanishes and both evaluations agree."""
    rng = np.random.default_rng(seed)
    body = BodyModel.default(float(rng.uniform(40, 120)))
    N, S = 25, len(SEGMENTS)
    prox = rng.normal(0, 0.5, (N, S, 2)) + [rng.uniform(-20, 20), 1.0]
    dist = prox + rng.normal(0, 0.3, (N, S, 2))
    f = body.com_fractions(SEGMENTS)
    com = prox + f[None, :, None] * (dist - prox)
    states = SegmentStates(np.arange(N) / 100.0, SEGMENTS, prox, dist, com,
                           rng.normal(0, 1, (N, S, 2)), rng.normal(0, 5, (N, S, 2)),
                           rng.uniform(-3, 3, (N, S)), rng.normal(0, 3, (N, S)),
                           rng.normal(0, 30, (N, S)), floor_y=float(rng.uniform(-0.1, 0.1)))
    stance = rng.random((N, 2)) < 0.7
    stance[~stance.any(1), 0] = True
    ds = stance.all(1)
    lead = np.where(ds, rng.integers(0, 2, N), -1)
    prog = np.where(ds, rng.random(N), np.nan)
    contact = ContactState(stance, prog, lead, np.where(ds, 0.1, np.nan))
    pack = BodyWrench("trunk", rng.normal(0, 50, (N, 2)), rng.normal(0, 10, N))
    a = inverse_dynamics(body, states, contact, pack, transfer=transfer, cop_rule=cop_rule)
    b = inverse_dynamics(body, states, contact, pack, transfer=transfer, cop_rule=cop_rule,
                         method="recursion", block=7)
    assert a.counts["rejected"] == 0
    scale = max(1.0, float(np.abs(a.joint_moment).max()), float(np.abs(a.joint_force).max()))
    np.testing.assert_allclose(a.ground_force.sum(1), a.total_ground_force, atol=1e-9 * scale)
    ank = a.joint_position[:, [a.joint("ankle_r"), a.joint("ankle_l")]]
    about_floor = a.ground_moment + _cross2(ank - [0.0, states.floor_y], a.ground_force)
    np.testing.assert_allclose(about_floor.sum(1), a.total_ground_moment, atol=1e-9 * scale)
    assert np.abs(a.residual_force).max() < 1e-10 * scale
    assert np.abs(a.residual_moment).max() < 1e-10 * scale
    np.testing.assert_allclose(b.joint_moment, a.joint_moment, atol=1e-9 * scale)
    np.testing.assert_allclose(b.joint_force, a.joint_force, atol=1e-9 * scale)
    swing = ~stance
    assert np.all(a.ground_force[swing] == 0) and np.all(a.ground_moment[swing] == 0)
