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
