"""Independent check of the inverse dynamics with Pinocchio's RNEA (test-only dependency).

The same planar 13-segment body (planar floating base at the mid-hip point + 12 revolute Z
joints, masses / COMs / inertias from BodyModel for the constant synthetic lengths) is built in
Pinocchio; the ground forces our ID predicts and the pack wrench are applied as external forces;
RNEA's joint torques must equal our net joint moments to 1e-6 N*m, RNEA's joint forces our joint
forces, and RNEA's floating-base wrench must vanish (our totals satisfy the whole-body dynamics).
"""

from __future__ import annotations

import importlib.util
import time
from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio", reason="Pinocchio (pip: pin) not installed")

from loadcarriage_ros.core.body import BodyModel  # noqa: E402
from loadcarriage_ros.core.inverse_dynamics import inverse_dynamics  # noqa: E402
from loadcarriage_ros.core.types import SEGMENTS  # noqa: E402

_spec = importlib.util.spec_from_file_location(
    "_id_synth", Path(__file__).resolve().parent / "test_inverse_dynamics.py")
syn = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(syn)

G = 9.81


def _se3(x, y):
    return pin.SE3(np.eye(3), np.array([x, y, 0.0]))


def build_model(body: BodyModel):
    """Pinocchio model of the synthetic rigid body in ``test_inverse_dynamics``.

    Every body frame has its origin at the segment's proximal-side joint (mid hips for the
    pelvis, the ankle for a foot) and its x axis along the segment axis (proximal -> distal);
    joint placements carry no rotation, so a revolute coordinate is theta_child - theta_parent.
    """
    rb = body.resolve(SEGMENTS)
    L = syn.LEN
    model = pin.Model()
    model.gravity = pin.Motion(np.array([0.0, -G, 0.0, 0.0, 0.0, 0.0]))
    jid = {}

    def inertia(name, lever):
        i = SEGMENTS.index(name)
        m = float(rb.mass[i])
        izz = float(rb.inertia_coef[i]) * L[name] ** 2
        return pin.Inertia(m, np.array([lever[0], lever[1], 0.0]), np.diag([izz, izz, izz]))

    def add(name, parent, placement, joint=None):
        j = model.addJoint(jid.get(parent, 0), joint or pin.JointModelRZ(), placement, name)
        f = body.segment(name).com_frac
        if name.startswith("foot"):
            lever = -syn.ANKLE_IN_FOOT + np.array([f * L[name], 0.0])
        else:
            lever = np.array([f * L[name], 0.0])
        model.appendBodyToJoint(j, inertia(name, lever), pin.SE3.Identity())
        jid[name] = j

    add("pelvis", None, pin.SE3.Identity(), pin.JointModelPlanar())
    add("trunk", "pelvis", _se3(L["pelvis"], 0.0))
    add("head", "trunk", _se3(L["trunk"], 0.0))
    for s in "rl":
        add(f"humerus_{s}", "trunk", _se3(*syn.SHOULDER_ON_TRUNK))
        add(f"forearm_{s}", f"humerus_{s}", _se3(L[f"humerus_{s}"], 0.0))
        add(f"thigh_{s}", "pelvis", _se3(0.0, 0.0))
        add(f"shank_{s}", f"thigh_{s}", _se3(L[f"thigh_{s}"], 0.0))
        add(f"foot_{s}", f"shank_{s}", _se3(L[f"shank_{s}"], 0.0))
    return model, jid


def _parent(name):
    return {"trunk": "pelvis", "head": "trunk", "humerus_r": "trunk", "humerus_l": "trunk",
            "forearm_r": "humerus_r", "forearm_l": "humerus_l", "thigh_r": "pelvis",
            "thigh_l": "pelvis", "shank_r": "thigh_r", "shank_l": "thigh_l",
            "foot_r": "shank_r", "foot_l": "shank_l"}[name]


def _rot2(th):
    c, s = np.cos(th), np.sin(th)
    return np.array([[c, -s], [s, c]])


def joint_space(model, jid, ang, root, n):
    """q, v, a of frame n from the segment angles and the mid-hip trajectory."""
    q = np.zeros(model.nq)
    v = np.zeros(model.nv)
    a = np.zeros(model.nv)
    th, om, al = (x[n] for x in ang["pelvis"])
    pos, vel, acc = (x[n] for x in root)
    R = _rot2(th)
    j = model.joints[jid["pelvis"]]
    q[j.idx_q:j.idx_q + 4] = [pos[0], pos[1], np.cos(th), np.sin(th)]
    vb = R.T @ vel                                   # body-frame linear velocity
    ab = R.T @ acc - om * np.array([-vb[1], vb[0]])  # d/dt of the body-frame velocity
    v[j.idx_v:j.idx_v + 3] = [vb[0], vb[1], om]
    a[j.idx_v:j.idx_v + 3] = [ab[0], ab[1], al]
    for name in SEGMENTS:
        if name == "pelvis":
            continue
        p = _parent(name)
        jj = model.joints[jid[name]]
        q[jj.idx_q] = ang[name][0][n] - ang[p][0][n]
        v[jj.idx_v] = ang[name][1][n] - ang[p][1][n]
        a[jj.idx_v] = ang[name][2][n] - ang[p][2][n]
    return q, v, a


def _force_local(data, j, F, M_about_origin):
    """World force F (2,) and world z-moment about joint j's frame origin -> local pin.Force."""
    R = data.oMi[j].rotation
    lin = R.T @ np.array([F[0], F[1], 0.0])
    ang = R.T @ np.array([0.0, 0.0, M_about_origin])
    return pin.Force(lin, ang)


def test_joint_moments_match_pinocchio_rnea():
    body = BodyModel.default(syn.BODY_MASS)
    t, st, P, contact, pack = syn._dynamic_case(N=240, seed=3)
    ang = syn.gait_like_angles(t, seed=3)
    root = syn.gait_root(t)
    res = inverse_dynamics(body, st, contact, pack)
    assert res.counts["rejected"] == 0
    model, jid = build_model(body)
    data = model.createData()
    ti = st.index("trunk")
    t_pin = 0.0
    worst_m = worst_f = worst_base = 0.0
    for n in range(len(t)):
        q, v, a = joint_space(model, jid, ang, root, n)
        pin.forwardKinematics(model, data, q, v, a)
        if n == 0:
            # the base's classical acceleration must be the mid-hip acceleration we prescribed
            acc = pin.getClassicalAcceleration(model, data, jid["pelvis"],
                                               pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).linear
            np.testing.assert_allclose(acc[:2], root[2][0], atol=1e-12)
        fext = [pin.Force.Zero() for _ in range(model.njoints)]
        for i, f in enumerate(("foot_r", "foot_l")):
            j = jid[f]
            # ground moment about the ankle = the foot frame origin
            fext[j] = _force_local(data, j, res.ground_force[n, i], res.ground_moment[n, i])
        j = jid["trunk"]
        o = data.oMi[j].translation[:2]
        Fp = pack.force[n]
        d = st.com[n, ti] - o
        Mo = pack.moment[n] + d[0] * Fp[1] - d[1] * Fp[0]
        fext[j] = _force_local(data, j, Fp, Mo)
        t0 = time.perf_counter()
        tau = pin.rnea(model, data, q, v, a, fext)
        t_pin += time.perf_counter() - t0
        base = model.joints[jid["pelvis"]]
        worst_base = max(worst_base, np.abs(tau[base.idx_v:base.idx_v + 3]).max())
        for name in SEGMENTS:
            if name == "pelvis":
                continue
            jn = {"head": "neck", "trunk": "waist"}.get(name) or (
                name.replace("humerus", "shoulder").replace("forearm", "elbow")
                .replace("thigh", "hip").replace("shank", "knee").replace("foot", "ankle"))
            k = res.joint(jn)
            jj = model.joints[jid[name]]
            worst_m = max(worst_m, abs(tau[jj.idx_v] - res.joint_moment[n, k]))
            # RNEA's force transmitted to the body through its joint (local) -> world
            f_w = data.oMi[jid[name]].rotation @ data.f[jid[name]].linear
            worst_f = max(worst_f, np.abs(f_w[:2] - res.joint_force[n, k]).max())
    print(f"\nPinocchio RNEA: {1e6 * t_pin / len(t):.1f} us/frame (python call per frame); "
          f"max |dM| {worst_m:.2e} N*m, max |dF| {worst_f:.2e} N, base wrench {worst_base:.2e}")
    assert worst_m < 1e-6
    assert worst_f < 1e-6
    assert worst_base < 1e-6


# ----------------------------------------------------------------------------- real trial
JOINT_AT = {  # joint: (parent, child, endpoint that locates it), as config/body_model.yaml
    "neck": ("trunk", "head", "child.proximal"), "waist": ("pelvis", "trunk", "child.proximal"),
    "shoulder_r": ("trunk", "humerus_r", "child.proximal"),
    "shoulder_l": ("trunk", "humerus_l", "child.proximal"),
    "elbow_r": ("humerus_r", "forearm_r", "child.proximal"),
    "elbow_l": ("humerus_l", "forearm_l", "child.proximal"),
    "hip_r": ("pelvis", "thigh_r", "child.proximal"), "hip_l": ("pelvis", "thigh_l", "child.proximal"),
    "knee_r": ("thigh_r", "shank_r", "child.proximal"),
    "knee_l": ("thigh_l", "shank_l", "child.proximal"),
    "ankle_r": ("shank_r", "foot_r", "parent.distal"),
    "ankle_l": ("shank_l", "foot_l", "parent.distal"),
}
TREE_ORDER = ("trunk", "head", "humerus_r", "humerus_l", "forearm_r", "forearm_l", "thigh_r",
              "thigh_l", "shank_r", "shank_l", "foot_r", "foot_l")   # parents before children


def _joint_of(child):
    return next((k, v) for k, v in JOINT_AT.items() if v[1] == child)


def _jpos(st, n, jn):
    p, c, at = JOINT_AT[jn]
    seg, end = at.split(".")
    name = c if seg == "child" else p
    arr = st.proximal if end == "proximal" else st.distal
    return arr[n, st.index(name)]


def _perp2(v):
    return np.stack([-v[..., 1], v[..., 0]], -1)


def rigidify(st):
    """Copy of the states whose COM accelerations are those of a rigid chain with each frame's
    geometry, angular velocities and accelerations (the pelvis COM acceleration kept): the input
    a per-frame Pinocchio model can reproduce exactly."""
    out = st.take(slice(None))
    acc = np.array(st.com_acc)
    vel = np.array(st.com_vel)
    for c in TREE_ORDER:
        jn, (p, _, _) = _joint_of(c)
        ip, ic = st.index(p), st.index(c)
        P = np.array([_jpos(st, n, jn) for n in range(len(st))])
        rp = P - st.com[:, ip]
        a_j = (acc[:, ip] + st.alpha[:, ip, None] * _perp2(rp)
               - (st.omega[:, ip] ** 2)[:, None] * rp)
        v_j = vel[:, ip] + st.omega[:, ip, None] * _perp2(rp)
        rc = st.com[:, ic] - P
        acc[:, ic] = (a_j + st.alpha[:, ic, None] * _perp2(rc)
                      - (st.omega[:, ic] ** 2)[:, None] * rc)
        vel[:, ic] = v_j + st.omega[:, ic, None] * _perp2(rc)
    out.com_acc = acc
    out.com_vel = vel
    return out


def frame_model(body, st, n):
    """Pinocchio model with frame n's geometry: body frames at each segment's proximal-side joint
    (the pelvis: its proximal endpoint), x along the segment axis; q, v, a of that frame."""
    rb = body.resolve(st.names)
    model = pin.Model()
    model.gravity = pin.Motion(np.array([0.0, -G, 0.0, 0.0, 0.0, 0.0]))
    origin = {}
    jid = {}
    th = {s: st.angle[n, st.index(s)] for s in SEGMENTS}

    def add(name, parent_id, placement, joint):
        i = st.index(name)
        L2 = float(np.sum((st.distal[n, i] - st.proximal[n, i]) ** 2))
        lever = _rot2(th[name]).T @ (st.com[n, i] - origin[name])
        izz = float(rb.inertia_coef[i]) * L2
        j = model.addJoint(parent_id, joint, placement, name)
        model.appendBodyToJoint(j, pin.Inertia(float(rb.mass[i]), np.r_[lever, 0.0],
                                               np.diag([izz, izz, izz])), pin.SE3.Identity())
        jid[name] = j

    origin["pelvis"] = st.proximal[n, st.index("pelvis")]
    add("pelvis", 0, pin.SE3.Identity(), pin.JointModelPlanar())
    for c in TREE_ORDER:
        jn, (p, _, _) = _joint_of(c)
        origin[c] = _jpos(st, n, jn)
        loc = _rot2(th[p]).T @ (origin[c] - origin[p])
        add(c, jid[p], _se3(*loc), pin.JointModelRZ())
    # joint-space motion
    q = np.zeros(model.nq)
    v = np.zeros(model.nv)
    a = np.zeros(model.nv)
    ip = st.index("pelvis")
    r = st.com[n, ip] - origin["pelvis"]
    w, al = st.omega[n, ip], st.alpha[n, ip]
    vo = st.com_vel[n, ip] - w * _perp2(r)
    ao = st.com_acc[n, ip] - al * _perp2(r) + w ** 2 * r
    R = _rot2(th["pelvis"])
    vb = R.T @ vo
    ab = R.T @ ao - w * np.array([-vb[1], vb[0]])
    jb = model.joints[jid["pelvis"]]
    q[jb.idx_q:jb.idx_q + 4] = [origin["pelvis"][0], origin["pelvis"][1], R[0, 0], R[1, 0]]
    v[jb.idx_v:jb.idx_v + 3] = [vb[0], vb[1], w]
    a[jb.idx_v:jb.idx_v + 3] = [ab[0], ab[1], al]
    for c in TREE_ORDER:
        _, (p, _, _) = _joint_of(c)
        jj = model.joints[jid[c]]
        q[jj.idx_q] = th[c] - th[p]
        v[jj.idx_v] = st.omega[n, st.index(c)] - st.omega[n, st.index(p)]
        a[jj.idx_v] = st.alpha[n, st.index(c)] - st.alpha[n, st.index(p)]
    return model, jid, q, v, a


def test_real_trial_per_frame_models_match_rnea():
    """gait2354: for every frame, a Pinocchio model with that frame's segment lengths and joint
    positions, driven by the frame's segment angles, angular velocities and accelerations
    (COM accelerations made rigid-chain consistent for both), with our predicted ground forces
    and a pack wrench applied: RNEA torques = our joint moments to 1e-6 N*m."""
    data = syn.DATA / "gait2354"
    if not (data / "subject01_walk1.trc").exists():
        pytest.skip(f"../shared/data not found: {data}")
    from loadcarriage_ros.core.gait import contact_state, detect_events
    from loadcarriage_ros.core.kinematics import segment_states
    from loadcarriage_ros.core.types import BodyWrench
    from conftest import gait2354_frames
    frames = gait2354_frames()
    body = BodyModel.default(72.6)
    st = rigidify(segment_states(frames, body.com_fractions(frames.names)))
    contact = contact_state(detect_events(st), st.t)
    N = len(st)
    pack = BodyWrench("trunk", np.stack([5 * np.sin(3 * st.t), -98.1 + 15 * np.cos(4 * st.t)], -1),
                      9.0 + 2 * np.sin(5 * st.t))
    res = inverse_dynamics(body, st, contact, pack)
    ok = np.nonzero(~res.rejected)[0]
    assert len(ok) > 0.9 * N
    ti = st.index("trunk")
    worst = 0.0
    worst_base = 0.0
    for n in ok:
        model, jid, q, v, a = frame_model(body, st, n)
        data_ = model.createData()
        pin.forwardKinematics(model, data_, q, v, a)
        fext = [pin.Force.Zero() for _ in range(model.njoints)]
        for i, f in enumerate(("foot_r", "foot_l")):
            fext[jid[f]] = _force_local(data_, jid[f], res.ground_force[n, i],
                                        res.ground_moment[n, i])
        o = data_.oMi[jid["trunk"]].translation[:2]
        d = st.com[n, ti] - o
        Fp = pack.force[n]
        fext[jid["trunk"]] = _force_local(data_, jid["trunk"], Fp,
                                          pack.moment[n] + d[0] * Fp[1] - d[1] * Fp[0])
        tau = pin.rnea(model, data_, q, v, a, fext)
        jb = model.joints[jid["pelvis"]]
        worst_base = max(worst_base, np.abs(tau[jb.idx_v:jb.idx_v + 3]).max())
        for c in TREE_ORDER:
            jn, _ = _joint_of(c)
            worst = max(worst, abs(tau[model.joints[jid[c]].idx_v]
                                   - res.joint_moment[n, res.joint(jn)]))
    print(f"\nreal trial, {len(ok)} per-frame Pinocchio models: max |dM| {worst:.2e} N*m, "
          f"base wrench {worst_base:.2e}")
    assert worst < 1e-6
    assert worst_base < 1e-6
