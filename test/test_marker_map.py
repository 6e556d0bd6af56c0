"""Marker-map validation and the point constructions, on synthetic markers with known answers."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from loadcarriage_ros.core.errors import ConfigError, DataError
from loadcarriage_ros.core.types import SEGMENTS
from loadcarriage_ros.io.marker_map import MarkerMap
from loadcarriage_ros.io.segments import (calibrate, harrington_hjc, markers_to_segments,
                                          rigid_fit, segment_points)
from loadcarriage_ros.io.trc import MarkerData

ROOT = Path(__file__).resolve().parents[1]


def base_map(**over):
    doc = {
        "lab": {"forward": "+X", "up": "+Y"},
        "points": {"Mid": {"type": "mean", "of": ["A", "B"]}},
        "segments": {s: {"carried_with": "trunk"} for s in SEGMENTS if s != "trunk"},
    }
    doc["segments"]["trunk"] = {"proximal": "A", "distal": "Mid"}
    doc.update(over)
    return doc


def write_map(tmp_path, doc):
    p = tmp_path / "map.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


def md(points: dict, n=None, source="syn.trc"):
    labels = tuple(points)
    arr = np.stack([np.atleast_2d(np.asarray(points[k], float)) for k in labels], axis=1)
    n = arr.shape[0]
    return MarkerData(t=np.arange(n) / 100.0, labels=labels, xyz=arr, rate=100.0,
                      units_in_file="m", source=source)


@pytest.mark.parametrize("path", ["config/markers_gait2354.yaml", "config/markers_walking5.yaml"])
def test_shipped_maps_load(path):
    m = MarkerMap.from_yaml(ROOT / path)
    assert set(m.segments) == set(SEGMENTS)
    assert m.measured  # at least some segments with endpoints


def test_walking5_map_carries_head_and_arms():
    m = MarkerMap.from_yaml(ROOT / "config/markers_walking5.yaml")
    assert m.carried == {s: "trunk" for s in ("head", "humerus_r", "humerus_l",
                                              "forearm_r", "forearm_l")}
    np.testing.assert_allclose(m.axes(), [[-1, 0, 0], [0, 0, 1], [0, 1, 0]])


@pytest.mark.parametrize("mutate, key", [
    (lambda d: d.update(colour="red"), "colour"),
    (lambda d: d["lab"].update(forward="north"), "lab.forward"),
    (lambda d: d["lab"].update(up="-X"), "lab.up"),
    (lambda d: d["lab"].update(scale=2), "lab.scale"),
    (lambda d: d["segments"].pop("head"), "segments"),
    (lambda d: d["segments"].update(tail={"carried_with": "trunk"}), "segments.tail"),
    (lambda d: d["segments"].update(head={"carried_with": "neck"}), "segments.head.carried_with"),
    (lambda d: d["segments"].update(head={"carried_with": "pelvis"}), "segments.head.carried_with"),
    (lambda d: d["segments"].update(trunk={"proximal": "A"}), "segments.trunk"),
    (lambda d: d["points"].update(P={"type": "spline"}), "points.P.type"),
    (lambda d: d["points"].update(P={"type": "mean", "of": ["A"], "w": 1}), "points.P.w"),
    (lambda d: d["points"].update(P={"type": "mean"}), "points.P"),
    (lambda d: d["points"].update(P={"type": "cast", "landmark": "K", "cluster": ["A", "B"]}),
     "points.P.cluster"),
    (lambda d: d["points"].update(P={"type": "harrington", "side": "r", "rasis": "A",
                                     "lasis": "B"}), "points.P"),
    (lambda d: d["points"].update(P={"type": "offset", "from": "A",
                                     "steps": [{"direction": "sideways", "distance": 1}]}),
     "points.P.steps[0].direction"),
    (lambda d: d.update(body_mass=-3), "body_mass"),
    (lambda d: d.update(floor={"height": 0, "from_static": ["A"]}), "floor"),
])
def test_map_errors_name_file_and_key(tmp_path, mutate, key):
    doc = base_map()
    mutate(doc)
    p = write_map(tmp_path, doc)
    with pytest.raises(ConfigError) as e:
        MarkerMap.from_yaml(p)
    assert str(p) in str(e.value) and f": {key}:" in str(e.value), str(e.value)


def test_map_bad_yaml_and_missing(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("lab: [unclosed\n")
    with pytest.raises(ConfigError, match="invalid YAML"):
        MarkerMap.from_yaml(p)
    with pytest.raises(ConfigError, match="not found"):
        MarkerMap.from_yaml(tmp_path / "none.yaml")
    p.write_text("!!python/object:os.system {}\n")  # safe_load refuses arbitrary objects
    with pytest.raises(ConfigError):
        MarkerMap.from_yaml(p)


def test_mean_along_offset_and_projection():
    doc = base_map(lab={"forward": "-X", "up": "+Z"})
    doc["points"].update({
        "Al": {"type": "along", "from": "A", "to": "B", "fraction": 0.25},
        "Off": {"type": "offset", "from": "A", "steps": [
            {"direction": "up", "distance": 0.1},
            {"direction": ["A", "B"], "distance": {"fraction": 0.5, "of": ["A", "B"]}}]},
    })
    doc["segments"]["trunk"] = {"proximal": "Al", "distal": "Off"}
    m = MarkerMap.from_dict(doc)
    A = np.array([[1.0, 2.0, 3.0]])
    B = np.array([[3.0, 2.0, 3.0]])
    pts, _, _ = segment_points(md({"A": A, "B": B}), m)
    np.testing.assert_allclose(pts["Al"], [[1.5, 2, 3]])
    np.testing.assert_allclose(pts["Off"], [[2.0, 2.0, 3.1]])
    fr = markers_to_segments(md({"A": A, "B": B}), m)
    # forward = -X, up = +Z: sagittal (x, y) = (-X, Z)
    np.testing.assert_allclose(fr.proximal[0, 0], [-1.5, 3.0])
    np.testing.assert_allclose(fr.distal[0, 0], [-2.0, 3.1])
    assert fr.names == ("trunk",)


def test_missing_marker_gives_nan_not_invented():
    m = MarkerMap.from_dict(base_map())
    A = np.array([[0, 0, 0], [1, 1, 1.0], [2, 2, 2]])
    B = A + 1
    B[1] = np.nan
    fr = markers_to_segments(md({"A": A, "B": B}), m)
    assert np.all(np.isnan(fr.distal[1])) and np.all(np.isfinite(fr.proximal[1]))
    assert np.all(np.isfinite(fr.distal[[0, 2]]))


def test_unknown_name_and_clash():
    doc = base_map()
    doc["segments"]["trunk"] = {"proximal": "A", "distal": "Nowhere"}
    with pytest.raises(DataError, match="'Nowhere'.*segments.trunk.distal"):
        markers_to_segments(md({"A": [[0, 0, 0]], "B": [[1, 0, 0]]}), MarkerMap.from_dict(doc))
    with pytest.raises(ConfigError, match=r"points \['Mid'\] have the names of markers"):
        markers_to_segments(md({"A": [[0, 0, 0]], "B": [[1, 0, 0]], "Mid": [[0, 0, 0]]}),
                            MarkerMap.from_dict(base_map()))


def test_harrington_synthetic_pelvis():
    # pelvis aligned with the OpenSim lab: x forward, y up, z right; PW = 0.25, PD = 0.16
    ra = np.array([[0.0, 1.0, 0.125]])
    la = np.array([[0.0, 1.0, -0.125]])
    sac = np.array([[-0.16, 1.03, 0.0]])  # sacrum higher: PD is measured along the anterior axis
    r = harrington_hjc(ra, la, sac, "r")
    l = harrington_hjc(ra, la, sac, "l")
    # the pelvis frame tilts (sacrum above ASIS level); express the result in that frame
    z = np.array([0, 0, 1.0])
    a = np.array([0.16, -0.03, 0])
    x = a / np.linalg.norm(a)
    y = np.cross(z, x)
    pd = np.linalg.norm(a) * 1e3
    for h, sgn in ((r, 1), (l, -1)):
        v = (h[0] - np.array([0, 1.0, 0])) * 1e3
        assert v @ x == pytest.approx(-0.24 * pd - 9.9)
        assert v @ y == pytest.approx(-0.30 * 250 - 10.9)
        assert v @ z == pytest.approx(sgn * (0.33 * 250 + 7.3))


def random_rotation(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def test_rigid_fit_recovers_motion():
    rng = np.random.default_rng(1)
    ref = rng.normal(size=(4, 3))
    R = random_rotation(rng)
    t = rng.normal(size=3)
    R2, t2, rms = rigid_fit(ref, ref @ R.T + t)
    np.testing.assert_allclose(R2, R, atol=1e-10)
    np.testing.assert_allclose(t2, t, atol=1e-10)
    assert rms < 1e-10


def cast_map():
    doc = base_map()
    doc["points"] = {
        "Knee": {"type": "mean", "of": ["KL", "KM"]},
        "KJC": {"type": "cast", "landmark": "Knee", "cluster": ["C1", "C2", "C3", "C4"]},
    }
    doc["segments"]["trunk"] = {"proximal": "C1", "distal": "KJC"}
    return MarkerMap.from_dict(doc)


def test_cast_rebuilds_landmark_under_rigid_motion():
    rng = np.random.default_rng(7)
    cluster = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.12, 0], [0.03, 0.05, 0.08]]) + [0.2, 0.5, 0.1]
    kl, km = np.array([0.25, 0.3, 0.16]), np.array([0.25, 0.3, 0.04])
    static = md({"C1": np.repeat(cluster[None, 0], 5, 0), "C2": np.repeat(cluster[None, 1], 5, 0),
                 "C3": np.repeat(cluster[None, 2], 5, 0), "C4": np.repeat(cluster[None, 3], 5, 0),
                 "KL": np.repeat(kl[None], 5, 0), "KM": np.repeat(km[None], 5, 0)},
                source="static.trc")
    n = 20
    Rs = [random_rotation(rng) for _ in range(n)]
    ts = rng.normal(size=(n, 3))
    walk = {f"C{k + 1}": np.array([Rs[i] @ cluster[k] + ts[i] for i in range(n)]) for k in range(4)}
    walk["C4"][3] = np.nan            # one cluster marker lost: 3 remain, still rigid
    walk["C2"][5] = np.nan
    walk["C3"][5] = np.nan            # two lost: the point cannot be built
    m = cast_map()
    pts, cal, rms = segment_points(md(walk), m, static)
    truth = np.array([Rs[i] @ (0.5 * (kl + km)) + ts[i] for i in range(n)])
    ok = np.ones(n, bool)
    ok[5] = False
    np.testing.assert_allclose(pts["KJC"][ok], truth[ok], atol=1e-9)
    assert np.all(np.isnan(pts["KJC"][5]))
    assert cal.cast["KJC"].static_frames == 5
    assert np.nanmax(rms["KJC"]) < 1e-9


def test_cast_needs_static_and_a_seen_landmark():
    m = cast_map()
    walk = md({f"C{k}": [[k * 0.1, 0, k * 0.01 * k]] for k in range(1, 5)})
    with pytest.raises(DataError, match="static trial is required"):
        markers_to_segments(walk, m)
    static = md({**{f"C{k}": [[k * 0.1, 0.01 * k * k, k * 0.02]] for k in range(1, 5)},
                 "KL": [[np.nan] * 3], "KM": [[0, 0, 0]]}, source="st.trc")
    with pytest.raises(DataError, match="st.trc: CAST point 'KJC': no static frame"):
        calibrate(m, static)


def test_floor_from_static():
    doc = base_map(floor={"from_static": ["A", "B"], "clearance": 0.01})
    m = MarkerMap.from_dict(doc)
    static = md({"A": [[0, 0.05, 0], [0, 0.07, 0], [0, 0.05, 0]], "B": [[0, 0.03, 0]] * 3})
    assert calibrate(m, static).floor_y == pytest.approx(0.02)
