"""Body model: Table 1 (MODEL.md), validation of user tables, carried-segment lumping."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from loadcarriage_ros.core.body import DEFAULT_TABLE, BodyModel
from loadcarriage_ros.core.errors import ConfigError, DataError
from loadcarriage_ros.core.types import SEGMENTS

YAML = Path(__file__).resolve().parents[1] / "config" / "body_model.yaml"

# MODEL.md Table 1, typed in again here: mass %, COM %, radius of gyration %
TABLE1 = {"head": (6.94, 50.02, 30.3), "trunk": (32.29, 49.85, 33.74),
          "pelvis": (11.17, 61.15, 61.5), "humerus": (2.71, 57.72, 28.5),
          "forearm": (2.23, 67.5, 43.88), "thigh": (14.16, 40.95, 32.9),
          "shank": (4.33, 43.95, 25.1), "foot": (1.37, 44.15, 25.7)}


def _row(name):
    return TABLE1[name.split("_")[0]]


def test_default_is_table1_and_yaml_equals_default():
    b = BodyModel.default(75.0)
    for s in b.segments:
        m, c, r = _row(s.name)
        assert s.mass_frac == pytest.approx(m / 100)
        assert s.com_frac == pytest.approx(c / 100)
        assert s.gyration_frac == pytest.approx(r / 100)
    assert b.total_mass == pytest.approx(75.0, rel=1e-12)
    y = BodyModel.from_yaml(YAML, 75.0)
    assert y.segments == b.segments and y.joints == b.joints
    ankle = [j for j in y.joints if j.name == "ankle_r"][0]
    assert ankle.at == "parent.distal" and ankle.parent == "shank_r"


def test_scaling_full_set():
    b = BodyModel.default(80.0)
    r = b.resolve(SEGMENTS)
    for i, n in enumerate(SEGMENTS):
        m, c, g = _row(n)
        assert r.mass[i] == pytest.approx(80.0 * m / 100)
        assert r.com_along[i] == pytest.approx(c / 100)
        # I = m (r_g L)^2 -> coefficient of L^2
        assert r.inertia_coef[i] == pytest.approx(80.0 * m / 100 * (g / 100) ** 2)
    assert np.all(r.com_normal == 0)
    np.testing.assert_allclose(b.com_fractions(SEGMENTS), [_row(n)[1] / 100 for n in SEGMENTS])
    assert len(r.joints) == 12 and r.names[r.root] == "pelvis"


def test_lumping_head_into_trunk_by_hand():
    bm = 70.0
    b = BodyModel.default(bm)
    names = tuple(n for n in SEGMENTS if n != "head")
    r = b.resolve(names)
    i = names.index("trunk")
    mt, ct, rt = 0.3229 * bm, 0.4985, 0.3374
    mh, ch, rh = 0.0694 * bm, 0.5002, 0.303
    Lh = 1.5308 - 1.0                    # head length in trunk lengths (YAML pose)
    xh = 1.0 + ch * Lh                   # head COM along the trunk axis, trunk lengths
    M = mt + mh
    x = (mt * ct + mh * xh) / M
    I = mt * rt ** 2 + mh * (rh * Lh) ** 2 + mt * (ct - x) ** 2 + mh * (xh - x) ** 2
    assert r.mass[i] == pytest.approx(M)
    assert r.com_along[i] == pytest.approx(x)
    assert r.inertia_coef[i] == pytest.approx(I)
    assert r.carried == {"head": "trunk"}
    assert "neck" not in r.joint_names
    assert r.mass.sum() == pytest.approx(bm)


def test_lumping_chain_forearm_via_humerus_and_off_axis():
    table = copy.deepcopy(DEFAULT_TABLE)
    # humerus hangs 0.1 trunk lengths behind the axis (+n is backward for an upright trunk)
    table["segments"]["humerus_r"]["carried"] = {"in": "trunk", "proximal": [0.9, 0.1],
                                                 "distal": [0.3, 0.1]}
    b = BodyModel.from_table(table, 60.0)
    lower = ("pelvis", "trunk", "humerus_l", "forearm_l", "thigh_r", "thigh_l", "shank_r",
             "shank_l", "foot_r", "foot_l")
    r = b.resolve(lower)
    assert r.carried["forearm_r"] == "trunk" and r.carried["humerus_r"] == "trunk"
    i = lower.index("trunk")
    # forearm in line with the humerus: from 0.3 to 0.3 - 0.9545 * 0.6 along, at n = 0.1
    mt, mh, mf, mhd = 0.3229 * 60, 0.0271 * 60, 0.0223 * 60, 0.0694 * 60
    xf = 0.3 - 0.675 * 0.9545 * 0.6
    xh = 0.9 - 0.5772 * 0.6
    xhd = 1.0 + 0.5002 * 0.5308
    M = mt + mh + mf + mhd
    assert r.mass[i] == pytest.approx(M)
    assert r.com_along[i] == pytest.approx((mt * 0.4985 + mh * xh + mf * xf + mhd * xhd) / M)
    assert r.com_normal[i] == pytest.approx((mh + mf) * 0.1 / M)
    # com_fractions gives the along-axis part
    assert b.com_fractions(lower)[i] == pytest.approx(r.com_along[i])


@pytest.mark.parametrize("edit, match", [
    (lambda t: t["segments"]["thigh_r"].update(mass=15.16), "add to 101"),
    (lambda t: t["segments"]["shank_l"].update(gyration=-1.0), "shank_l.gyration: negative"),
    (lambda t: t["segments"]["foot_r"].update(com=120.0), "foot_r.com"),
    (lambda t: t["segments"].update(tail={"mass": 0, "com": 50, "gyration": 30}), "tail"),
    (lambda t: t["segments"].pop("head"), "missing entries for \\['head'\\]"),
    (lambda t: t["segments"]["head"].update(mass="heavy"), "head.mass: expected a number"),
    (lambda t: t["joints"]["knee_r"].update(parent="femur"), "knee_r.parent: unknown segment"),
    (lambda t: t["joints"]["knee_r"].update(at="somewhere"), "knee_r.at"),
    (lambda t: t["joints"]["waist"].update(parent="head"), "cycle"),
    (lambda t: t["joints"]["hip_l"].update(child="thigh_r"), "already has a parent"),
    (lambda t: t["joints"].update(tail={"parent": "trunk", "child": "head", "at": "child.proximal"}),
     "joints.tail: unknown joint"),
    (lambda t: t["segments"]["trunk"].update(
        carried={"in": "head", "proximal": [0, 0], "distal": [1, 0]}), "carried: cycle"),
    (lambda t: t["segments"]["head"].update(
        carried={"in": "hat", "proximal": [0, 0], "distal": [1, 0]}), "carried.in: unknown"),
    (lambda t: t["segments"]["head"].update(
        carried={"in": "trunk", "proximal": [1, 0], "distal": [1, 0]}), "zero length"),
])
def test_bad_tables_are_refused_naming_the_entry(edit, match):
    table = copy.deepcopy(DEFAULT_TABLE)
    edit(table)
    with pytest.raises(ConfigError, match=match):
        BodyModel.from_table(table, 75.0)


def test_mass_tolerance_and_body_mass(tmp_path):
    table = copy.deepcopy(DEFAULT_TABLE)
    table["segments"]["trunk"]["mass"] += 0.05       # 100.05 %: within the stated 0.1 %
    BodyModel.from_table(table, 75.0)
    table["mass_tolerance_pct"] = 0.01
    with pytest.raises(ConfigError, match="100.05"):
        BodyModel.from_table(table, 75.0)
    for bad in (0.0, -3.0, float("nan"), "x"):
        with pytest.raises(ConfigError, match="body_mass"):
            BodyModel.default(bad)
    p = tmp_path / "bad.yaml"
    p.write_text("segments: [1, 2\n")
    with pytest.raises(ConfigError, match="bad.yaml"):
        BodyModel.from_yaml(p, 75.0)
    with pytest.raises(ConfigError, match="not found"):
        BodyModel.from_yaml(tmp_path / "none.yaml", 75.0)
    # a user table round-trips through YAML and errors name the file
    t2 = copy.deepcopy(DEFAULT_TABLE)
    t2["segments"]["pelvis"]["mass"] = -11.17
    p2 = tmp_path / "user.yaml"
    p2.write_text(yaml.safe_dump(t2))
    with pytest.raises(ConfigError, match="user.yaml: segments.pelvis.mass: negative"):
        BodyModel.from_yaml(p2, 75.0)


def test_resolve_refuses_impossible_marker_sets():
    b = BodyModel.default(75.0)
    with pytest.raises(DataError, match="unknown segment names"):
        b.resolve(("pelvis", "tail"))
    with pytest.raises(DataError, match="'thigh_r' is absent"):
        b.resolve(tuple(n for n in SEGMENTS if n != "thigh_r"))
    with pytest.raises(DataError, match="root segment"):
        b.resolve(tuple(n for n in SEGMENTS if n != "pelvis"))
    # forearm present but its humerus lumped away: cannot be connected
    names = tuple(n for n in SEGMENTS if n != "humerus_r")
    with pytest.raises(DataError, match="'forearm_r' is present but its parent 'humerus_r'"):
        b.resolve(names)
    # immutability
    with pytest.raises(Exception):
        b.body_mass = 3.0
    r = b.resolve(SEGMENTS)
    with pytest.raises(ValueError):
        r.mass[0] = 1.0
