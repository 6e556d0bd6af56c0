"""Both real trials through the shipped marker maps: physical sanity that could fail.

Checks against independent facts: anthropometry (de Leva 1996 segment lengths from the
subject's stature), rigidity, the upright trunk, feet on the floor while the force plates
say so, the CoP under the foot that loads the plate, the treadmill belt speed, and the
plates' own events.
"""

from pathlib import Path

import numpy as np
import pytest

from loadcarriage_ros.io.marker_map import MarkerMap
from loadcarriage_ros.io.opensim import read_grf_mot
from loadcarriage_ros.io.segments import (body_mass_from_impulse, complete_frames,
                                          contact_intervals, forceplates_to_sagittal,
                                          markers_to_segments, plate_contacts, plates_by_foot,
                                          segment_points)
from loadcarriage_ros.io.trc import read_trc

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
G2354 = DATA / "gait2354"
C3D = DATA / "c3d" / "walking5.c3d"
MAP_G = ROOT / "config" / "markers_gait2354.yaml"
MAP_W = ROOT / "config" / "markers_walking5.yaml"
STATURE = 1.803  # gait2354 subject (data README)


def angles(fr):
    d = fr.distal - fr.proximal
    return np.degrees(np.arctan2(d[..., 1], d[..., 0]))


@pytest.fixture(scope="module")
def g2354():
    if not (G2354 / "subject01_walk1.trc").exists():
        pytest.skip(f"../shared/data not found: {G2354}")
    walk = read_trc(G2354 / "subject01_walk1.trc")
    static = read_trc(G2354 / "subject01_static.trc")
    mmap = MarkerMap.from_yaml(MAP_G)
    fr = markers_to_segments(walk, mmap, static)
    grf = read_grf_mot(G2354 / "subject01_walk1_grf.mot")
    return walk, static, mmap, fr, grf


@pytest.fixture(scope="module")
def w5():
    if not C3D.exists():
        pytest.skip(f"../shared/data not found: {C3D}")
    pytest.importorskip("ezc3d")
    from loadcarriage_ros.io.c3d import read_c3d
    md, fp = read_c3d(C3D)
    mmap = MarkerMap.from_yaml(MAP_W)
    fr = markers_to_segments(md, mmap)
    return md, fp, mmap, fr


# ------------------------------------------------------------------ gait2354 ----------------
def test_gait2354_all_frames_complete(g2354):
    walk, _, mmap, fr, _ = g2354
    assert fr.names == mmap.measured and len(fr.names) == 13
    assert complete_frames(fr).all()
    assert fr.floor_y == pytest.approx(-0.0075)


def test_gait2354_rigid_and_anthropometric_lengths(g2354):
    _, _, _, fr, _ = g2354
    L = np.linalg.norm(fr.distal - fr.proximal, axis=-1)
    for s in ("thigh_r", "thigh_l", "shank_r", "shank_l"):
        assert L[:, fr.index(s)].std() < 0.005, s   # a few mm over the trial
    # de Leva (1996) male: thigh 422.2 mm, shank 434.0 mm for 1741 mm stature
    for s, frac in (("thigh", 422.2 / 1741), ("shank", 434.0 / 1741)):
        for side in "rl":
            m = L[:, fr.index(f"{s}_{side}")].mean()
            assert abs(m / (frac * STATURE) - 1) < 0.12, (s, side, m)


def test_gait2354_cast_centres_plausible(g2354):
    walk, static, mmap, _, _ = g2354
    pts, cal, rms = segment_points(walk, mmap, static)
    for side in "RL":
        shank = mmap.points[f"AJC_{side}"].spec["cluster"]
        for pt, lo, hi in ((f"KJC_shank_{side}", 0.05, 0.25), (f"AJC_{side}", 0.15, 0.45)):
            for c in shank:
                d = np.linalg.norm(pts[pt] - walk.marker(c), axis=1)
                assert lo < d.min() and d.max() < hi, (pt, c)
        # the clusters stay rigid to a few mm while walking (soft-tissue artefact gauge)
        assert np.nanmax(rms[f"KJC_shank_{side}"]) < 0.005
        # the knee centre is between the epicondyles: the knee width in the static trial
        w = np.linalg.norm(static.marker(f"{side}.Knee.Lat") - static.marker(f"{side}.Knee.Med"),
                           axis=1)
        assert 0.07 < np.nanmedian(w) < 0.14


def test_gait2354_trunk_upright_and_treadmill(g2354):
    walk, _, _, fr, grf = g2354
    a = angles(fr)
    assert np.all(np.abs(a[:, fr.index("trunk")] - 90) < 15)
    # treadmill: the pelvis stays put, a stance heel moves backwards at belt speed (~1.1 m/s)
    px = fr.proximal[:, fr.index("pelvis"), 0]
    assert np.ptp(px) < 0.10
    g = grf.resample(walk.t)
    for j, foot in enumerate("rl"):
        st = g.vertical[:, j] > 0.5 * 714.8
        vx = np.gradient(fr.proximal[:, fr.index(f"foot_{foot}"), 0], walk.t)
        assert -1.4 < vx[st].mean() < -0.8


def test_gait2354_feet_on_floor_and_cop_under_foot(g2354):
    walk, _, _, fr, grf = g2354
    g = grf.resample(walk.t)
    for j, foot in enumerate("rl"):
        i = fr.index(f"foot_{foot}")
        heel_y = fr.proximal[:, i, 1] - fr.floor_y
        toe_y = fr.distal[:, i, 1] - fr.floor_y
        assert min(heel_y.min(), toe_y.min()) > 0.0          # never under the floor
        st = g.vertical[:, j] > 0.5 * 714.8
        assert np.all(np.minimum(heel_y, toe_y)[st] < 0.09)  # a foot end near the floor
        cx = g.cop[st, j, 0]
        assert np.all(cx > fr.proximal[st, i, 0] - 0.03)
        assert np.all(cx < fr.distal[st, i, 0] + 0.06)


# ------------------------------------------------------------------ walking5 ----------------
def test_walking5_frames_and_direction(w5):
    md, _, mmap, fr = w5
    assert fr.names == ("trunk", "pelvis", "thigh_r", "thigh_l", "shank_r", "shank_l",
                        "foot_r", "foot_l")
    ok = complete_frames(fr)
    idx = np.flatnonzero(ok)
    # every marker the map needs is seen in frames 463..912 (1.852-3.648 s), none outside
    assert ok.sum() == 450 and idx[0] == 463 and idx[-1] == 912
    px = fr.proximal[ok, fr.index("pelvis"), 0]
    v = np.gradient(px, fr.t[ok])
    assert np.all(v > 0.8) and 1.2 < v.mean() < 2.0   # overground, forward = +X after mapping
    a = angles(fr)[ok]
    assert np.all(np.abs(a[:, fr.index("trunk")] - 90) < 15)


def test_walking5_centres_match_file_and_lengths(w5):
    md, _, mmap, fr = w5
    pts, _, _ = segment_points(md, mmap)
    # Nexus's virtual knee/ankle centres are the epicondyle/malleolus midpoints too
    for ours, theirs in (("KJC_R", "RKJC"), ("KJC_L", "LKJC"), ("AJC_R", "RAJC"),
                         ("AJC_L", "LAJC")):
        d = np.linalg.norm(pts[ours] - md.marker(theirs), axis=1)
        assert np.nanmax(d) < 1e-3
    # Harrington vs the file's hip centres (another regression): same hip within 6 cm
    for ours, theirs in (("HJC_R", "RHJC"), ("HJC_L", "LHJC")):
        d = np.linalg.norm(pts[ours] - md.marker(theirs), axis=1)
        assert np.nanmax(d) < 0.06
    ok = complete_frames(fr)
    L = np.linalg.norm(fr.distal - fr.proximal, axis=-1)[ok]
    for s in ("thigh_r", "thigh_l", "shank_r", "shank_l"):
        # skin epicondyle/malleolus markers over a fast stride: rigid to ~1 cm
        assert L[:, fr.index(s)].std() < 0.015, s


def test_walking5_plates(w5):
    md, fp, mmap, fr = w5
    rep = plate_contacts(fp, md, mmap)
    # plate 1 by the left foot with its heel off the plate, plate 2 cleanly by the right
    assert rep["1"]["foot"] == "l" and not rep["1"]["clean"] and rep["1"]["inside"] < 0.2
    assert rep["2"]["foot"] == "r" and rep["2"]["clean"]
    assert rep["2"]["distance"] < 0.05 and rep["2"]["other_distance"] > 0.2
    # body mass (not in the file) from the vertical impulse, two windows that share little:
    # the right foot's single support (left toe-off -> left heel strike 2.812 s from LCAL)
    # and a whole step from the right strike (plate 2) over both plates; Newton's second law
    # with the pelvis-marker centroid's vertical velocity change must give the same mass
    pel = np.mean(np.stack([md.marker(n) for n in ("RASI", "LASI", "RPSI", "LPSI")]), axis=0)
    iv = contact_intervals(fp)
    lto = iv["1"][0][1]
    m_ss = body_mass_from_impulse(fp, (lto, 2.812), com_t=md.t, com_z=pel[:, 2])
    hs1, hs2 = iv["1"][0][0], iv["2"][0][0]
    m_step = body_mass_from_impulse(fp, (hs2, 2 * hs2 - hs1), com_t=md.t, com_z=pel[:, 2])
    assert m_ss == pytest.approx(m_step, rel=0.04)
    assert m_ss == pytest.approx(mmap.body_mass, abs=0.5)   # the map's documented estimate
    bw = m_ss * 9.81
    peak = fp.vertical[:, 1].max()
    assert 1.0 < peak / bw < 1.6            # fast walking (1.6 m/s) on the clean plate
    sag = forceplates_to_sagittal(fp, mmap)
    assert sag.up == "+Y" and np.all(sag.vertical[fp.loaded()] > 0)
    # CoP under the right foot on plate 2 (sagittal x between heel and toe, with push-off)
    pf = plates_by_foot(sag.resample(md.t), {"1": None, "2": "r"})
    st = pf.vertical[:, 0] > 0.5 * bw
    i = fr.index("foot_r")
    assert st.sum() > 50
    cx = pf.cop[st, 0, 0]
    assert np.all(cx > fr.proximal[st, i, 0] - 0.03) and np.all(cx < fr.distal[st, i, 0] + 0.06)
    assert np.all(fr.proximal[st, i, 1] - fr.floor_y > 0)
    assert np.all(np.minimum(fr.proximal[st, i, 1], fr.distal[st, i, 1]) - fr.floor_y < 0.09)


def test_walking5_plate_events_inside_marker_window(w5):
    md, fp, _, fr = w5
    iv = contact_intervals(fp, 20.0)
    ok = complete_frames(fr)
    t0, t1 = fr.t[ok][0], fr.t[ok][-1]
    for plate in ("1", "2"):
        assert len(iv[plate]) == 1
        on, off = iv[plate][0]
        assert t0 < on < off < t1
        assert 0.45 < off - on < 0.7   # one stance per plate


def test_walking5_kinematic_events_vs_clean_plate(w5):
    """The core's kinematic gait events against the plates' 20 N events (plate 2 is clean; of
    plate 1 only the toe-off is usable, the heel struck beside the plate)."""
    gait = pytest.importorskip("loadcarriage_ros.core.gait")
    from loadcarriage_ros.core.body import BodyModel
    from loadcarriage_ros.core.kinematics import segment_states
    from loadcarriage_ros.core.types import SegmentFrames
    md, fp, mmap, fr = w5
    ok = complete_frames(fr)
    crop = SegmentFrames(t=fr.t[ok], names=fr.names, proximal=fr.proximal[ok],
                         distal=fr.distal[ok], floor_y=fr.floor_y)
    st = segment_states(crop, BodyModel.default(66.5).com_fractions(crop.names))
    ev = gait.detect_events(st)
    iv = contact_intervals(fp, 20.0)
    for foot, kind, t_ref, tol in (("r", "HS", iv["2"][0][0], 0.04),
                                   ("r", "TO", iv["2"][0][1], 0.02),
                                   ("l", "TO", iv["1"][0][1], 0.02)):
        cand = [e.t for e in ev if e.foot == foot and e.kind == kind]
        assert cand, (foot, kind)
        err = min(cand, key=lambda x: abs(x - t_ref)) - t_ref
        assert abs(err) < tol, (foot, kind, err)
