"""Strap-force statics (core/pack.py strap_forces): the split must reproduce the resultant wrench."""

from __future__ import annotations

import math

import numpy as np
import pytest

from loadcarriage_ros.core.errors import ConfigError, DataError
from loadcarriage_ros.core.pack import (
    G, PackModel, StrapGeometry, TrunkMotion, simulate_pack, strap_forces,
)
from loadcarriage_ros.core.types import BodyWrench


def _cross(r, f):
    return r[..., 0] * f[..., 1] - r[..., 1] * f[..., 0]


def _check_sums(sf, wrench):
    np.testing.assert_allclose(sf.force.sum(axis=1), wrench.force, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(_cross(sf.position, sf.force).sum(axis=1), wrench.moment,
                               rtol=1e-12, atol=1e-10)


def test_random_wrenches_sum_back():
    rng = np.random.default_rng(7)
    n = 500
    w = BodyWrench("trunk", force=rng.normal(0, 100, (n, 2)), moment=rng.normal(0, 20, n))
    theta = rng.uniform(math.radians(60), math.radians(120), n)
    g = StrapGeometry(shoulder_y=0.23, hip_y=-0.19, hip_tangential_share=0.7)
    sf = strap_forces(w, theta, g)
    _check_sums(sf, w)
    # tangential share as configured; components consistent with the global vectors
    np.testing.assert_allclose(sf.tangential[:, 1], 0.7 * sf.tangential.sum(axis=1), rtol=1e-12)
    yp = np.stack([np.cos(theta), np.sin(theta)], -1)
    xp = np.stack([np.sin(theta), -np.cos(theta)], -1)
    for j in range(2):
        np.testing.assert_allclose(np.einsum("ij,ij->i", sf.force[:, j], xp), sf.normal[:, j],
                                   atol=1e-10)
        np.testing.assert_allclose(np.einsum("ij,ij->i", sf.force[:, j], yp),
                                   sf.tangential[:, j], atol=1e-10)


def test_hanging_pack_shoulders_pull_back_hip_pushes_forward():
    """Upright trunk, pack of weight W hanging behind it (d_x < 0): moment on the trunk -d_x W
    (counter-clockwise).  Taking moments about the hip support: the shoulder normal force N_s
    alone balances it, -d_x W = -(s_s - s_h) N_s, so N_s = d_x W / (s_s - s_h) < 0 (pulls the
    shoulders back), N_h = -N_s; the weight is shared along the axis by the belt share."""
    m = PackModel()
    W = m.mass * G
    wrench = BodyWrench("trunk", force=np.array([[0.0, -W]]), moment=np.array([-m.d_x * W]))
    sf = strap_forces(wrench, [math.pi / 2], m)
    span = m.straps.shoulder_y - m.straps.hip_y
    assert sf.normal[0, 0] == pytest.approx(m.d_x * W / span, rel=1e-12)
    assert sf.normal[0, 0] < 0 < sf.normal[0, 1]
    assert sf.normal[0, 1] == pytest.approx(-sf.normal[0, 0], rel=1e-12)
    beta = m.straps.hip_tangential_share
    np.testing.assert_allclose(sf.tangential[0], [-(1 - beta) * W, -beta * W], rtol=1e-12)
    _check_sums(sf, wrench)


def test_full_hip_share_leaves_no_tangential_load_on_shoulders():
    g = StrapGeometry(hip_tangential_share=1.0)
    w = BodyWrench("trunk", force=np.array([[10.0, -90.0]]), moment=np.array([15.0]))
    sf = strap_forces(w, [math.radians(95)], g)
    assert sf.tangential[0, 0] == 0.0
    _check_sums(sf, w)


def test_simulated_pack_wrench_splits_and_sums_back():
    t = np.arange(264) / 120.0
    W = 2 * math.pi / 1.1
    trunk = TrunkMotion(t=t, ax=0.8 * np.sin(2 * W * t), ay=-0.025 * (2 * W) ** 2 * np.sin(2 * W * t),
                        theta=math.pi / 2 + 0.05 + 0.02 * np.sin(2 * W * t + 0.4),
                        omega=0.04 * W * np.cos(2 * W * t + 0.4),
                        alpha=-0.08 * W * W * np.sin(2 * W * t + 0.4))
    res = simulate_pack(trunk, PackModel(), cycle=(0, 132))
    sf = res.strap_forces(PackModel().straps)
    _check_sums(sf, res.wrench)
    assert sf.normal.shape == (132, 2) and sf.force.shape == (132, 2, 2)


def test_bad_strap_input():
    w = BodyWrench("trunk", force=np.zeros((3, 2)), moment=np.zeros(3))
    with pytest.raises(DataError, match="angles"):
        strap_forces(w, np.zeros(2), StrapGeometry())
    with pytest.raises(ConfigError):
        strap_forces(w, np.zeros(3), {"shoulder_y": 0.2})
    with pytest.raises(ConfigError, match="shoulder_y"):
        StrapGeometry(shoulder_y=-0.3, hip_y=-0.2)
    with pytest.raises(ConfigError, match="hip_tangential_share"):
        StrapGeometry(hip_tangential_share=-0.1)
