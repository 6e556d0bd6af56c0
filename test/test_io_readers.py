"""Readers: TRC, OpenSim .mot/.sto, C3D (markers + force plates) on real and broken files."""

from pathlib import Path

import numpy as np
import pytest

from loadcarriage_ros.core.errors import DataError
from loadcarriage_ros.io.opensim import ForcePlateData, read_grf_mot, read_mot, read_sto
from loadcarriage_ros.io.trc import read_trc

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
WALK = DATA / "gait2354" / "subject01_walk1.trc"
GRF = DATA / "gait2354" / "subject01_walk1_grf.mot"
IK = DATA / "gait2354" / "subject01_walk1_ik.mot"
C3D = DATA / "c3d" / "walking5.c3d"


def need(p):
    if not p.exists():
        pytest.skip(f"../shared/data not found: {p}")


# ---------------------------------------------------------------- synthetic TRC -------------
def trc_text(rows=3, labels=("A", "B"), units="mm", times=None, values=None, nframes=None,
             nmarkers=None):
    m = len(labels)
    times = times if times is not None else [i / 100 for i in range(rows)]
    head = ["PathFileType\t4\t(X/Y/Z)\tx.trc",
            "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate",
            f"100\t100\t{nframes if nframes is not None else rows}\t"
            f"{nmarkers if nmarkers is not None else m}\t{units}\t100",
            "Frame#\tTime\t" + "\t\t\t".join(labels) + "\t\t\t",
            "\t\t" + "\t".join(f"{a}{k + 1}" for k in range(m) for a in "XYZ"), ""]
    body = []
    for i, t in enumerate(times):
        vals = values[i] if values is not None else [str(100.0 * (k + 1) + i) for k in range(3 * m)]
        body.append(f"{i + 1}\t{t}\t" + "\t".join(vals))
    return "\n".join(head + body) + "\n"


def write(tmp_path, text, name="x.trc"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_trc_synthetic_roundtrip_units(tmp_path):
    md = read_trc(write(tmp_path, trc_text()))
    assert md.xyz.shape == (3, 2, 3)
    assert md.labels == ("A", "B")
    np.testing.assert_allclose(md.xyz[1, 0], [0.101, 0.201, 0.301])
    np.testing.assert_allclose(md.t, [0, 0.01, 0.02])
    assert md.units_in_file == "mm"


def test_trc_missing_cell_is_nan(tmp_path):
    vals = [[str(100.0 + k) for k in range(6)] for _ in range(3)]
    vals[1][3:6] = ["", "", ""]
    md = read_trc(write(tmp_path, trc_text(values=vals)))
    assert np.all(np.isnan(md.xyz[1, 1])) and np.all(np.isfinite(md.xyz[1, 0]))


@pytest.mark.parametrize("kind, needle", [
    ("truncated", "NumFrames = 5 but 3 data rows"),
    ("ragged", ":8: ragged row"),
    ("nonnumeric", ":7: marker B Y (column 7): 'abc'"),
    ("duplicate", "duplicated marker labels ['A']"),
    ("time", ":9: time 0.0 not after"),
    ("header", "truncated header"),
    ("nmarkers", "3 marker labels but header NumMarkers = 2"),
    ("badunit", "unknown length unit 'furlong'"),
])
def test_trc_malformed(tmp_path, kind, needle):
    if kind == "truncated":
        text = trc_text(nframes=5)
    elif kind == "ragged":
        lines = trc_text().splitlines()
        lines[7] = "\t".join(lines[7].split("\t")[:-2])
        text = "\n".join(lines)
    elif kind == "nonnumeric":
        vals = [[str(100.0 + k) for k in range(6)] for _ in range(3)]
        vals[0][4] = "abc"
        text = trc_text(values=vals)
    elif kind == "duplicate":
        text = trc_text(labels=("A", "A"))
    elif kind == "time":
        text = trc_text(times=[0.0, 0.01, 0.0])
    elif kind == "header":
        text = "PathFileType\t4\n1\t2\n"
    elif kind == "nmarkers":
        text = trc_text(labels=("A", "B", "C"), nmarkers=2)
    else:
        text = trc_text(units="furlong")
    p = write(tmp_path, text)
    with pytest.raises(DataError) as e:
        read_trc(p)
    assert str(p) in str(e.value) and needle in str(e.value), str(e.value)


def test_trc_wrong_units_flagged_and_override(tmp_path):
    # millimetre values (hundreds) declared as metres
    p = write(tmp_path, trc_text(units="m"))
    with pytest.raises(DataError, match="probably smaller than declared"):
        read_trc(p)
    with pytest.warns(UserWarning):
        read_trc(p, strict_units=False)
    md = read_trc(p, units="mm")
    assert 0.05 < np.nanmax(np.abs(md.xyz)) < 1.0
    # metre values declared as millimetres
    vals = [[f"{0.001 * k:.4f}" for k in range(6)] for _ in range(3)]
    with pytest.raises(DataError, match="probably larger than declared"):
        read_trc(write(tmp_path, trc_text(values=vals), "y.trc"))


def test_trc_real_slices(tmp_path):
    need(WALK)
    lines = WALK.read_text().splitlines()
    # truncated copy: header still says 151 frames
    p = write(tmp_path, "\n".join(lines[:60]) + "\n", "trunc.trc")
    with pytest.raises(DataError, match="NumFrames = 151 but"):
        read_trc(p)
    # a relabelled copy with a duplicated marker name
    bad = list(lines)
    bad[3] = bad[3].replace("L.ASIS", "R.ASIS")
    with pytest.raises(DataError, match=r"duplicated marker labels \['R.ASIS'\]"):
        read_trc(write(tmp_path, "\n".join(bad) + "\n", "dup.trc"))


def test_trc_real_walk():
    need(WALK)
    md = read_trc(WALK)
    assert md.xyz.shape == (151, 41, 3) and md.rate == 60.0 and md.units_in_file == "mm"
    assert md.time_regularised
    np.testing.assert_allclose(np.diff(md.t), 1 / 60, rtol=1e-12)
    # pelvis markers about a metre above the floor (Y up), so mm were converted to m
    y = md.marker("V.Sacral")[:, 1]
    assert 0.9 < np.nanmean(y) < 1.2
    with pytest.raises(DataError, match="no marker 'C7'"):
        md.marker("C7")


# ---------------------------------------------------------------- OpenSim -------------------
MOT = """demo
version=1
nRows={n}
nColumns=3
inDegrees=yes
endheader
time\tknee_angle_r\tpelvis_tx
"""


def mot_text(rows, n=None):
    return MOT.format(n=len(rows) if n is None else n) + "\n".join("\t".join(r) for r in rows) + "\n"


def test_mot_degrees_honoured(tmp_path):
    p = write(tmp_path, mot_text([["0", "90", "1.5"], ["0.01", "-45", "1.6"]]), "a.mot")
    tab = read_mot(p)
    np.testing.assert_allclose(tab["knee_angle_r"], [np.pi / 2, -np.pi / 4])
    np.testing.assert_allclose(tab["pelvis_tx"], [1.5, 1.6])  # a translation stays metres
    assert tab.converted == ("knee_angle_r",)
    raw = read_mot(p, to_radians=False)
    np.testing.assert_allclose(raw["knee_angle_r"], [90, -45])


@pytest.mark.parametrize("text, needle", [
    ("version=1\ntime\ta\n0\t1\n", "no 'endheader'"),
    (MOT.format(n=2) + "0\t1\t2\n0.1\t1\n", ":9: ragged row: 2 values, expected 3"),
    (MOT.format(n=2) + "0\t1\t2\n0.1\tx\t2\n", ":9: column 2 (knee_angle_r): 'x'"),
    (MOT.format(n=3) + "0\t1\t2\n0.1\t1\t2\n", "nRows=3 but 2 data rows"),
    (MOT.format(n=2) + "0\t1\t2\n0\t1\t2\n", ":9: time 0.0 not after"),
    ("endheader\ntime\ta\ta\n0\t1\t2\n", "duplicated column labels ['a']"),
    ("endheader\n", "column labels missing"),
])
def test_mot_malformed(tmp_path, text, needle):
    p = write(tmp_path, text, "b.mot")
    with pytest.raises(DataError) as e:
        read_sto(p)
    assert str(p) in str(e.value) and needle in str(e.value), str(e.value)


def test_grf_mot_stride_mean_matches_readme():
    need(GRF)
    fp = read_grf_mot(GRF)
    assert fp.names == ("r", "l") and fp.rate == pytest.approx(600, rel=0.01)
    # data README: right heel strikes at 0.617 and 1.852 s; mean vertical force 714.8 N
    sel = (fp.t >= 0.617) & (fp.t < 1.852)
    assert np.sum(fp.vertical, axis=1)[sel].mean() == pytest.approx(714.8, rel=0.01)
    # CoP masked while unloaded, present while loaded
    assert np.all(np.isnan(fp.cop[~fp.loaded()]))
    assert np.all(np.isfinite(fp.cop[fp.loaded()]))
    # README events at 20 N: right toe-off 0.163 s, right heel strike 0.617 s
    v = fp.vertical[:, 0]
    off = fp.t[np.flatnonzero((v[:-1] > 20) & (v[1:] <= 20))]
    on = fp.t[np.flatnonzero((v[:-1] <= 20) & (v[1:] > 20)) + 1]
    assert np.min(np.abs(off - 0.163)) < 0.004 and np.min(np.abs(on - 0.617)) < 0.004


def test_ik_mot_real_in_radians():
    need(IK)
    tab = read_mot(IK)
    assert tab.in_degrees and "knee_angle_r" in tab.converted
    assert "pelvis_tx" not in tab.converted
    k = tab["knee_angle_r"]
    assert -1.6 < k.min() and k.max() < 0.3  # OpenSim knee flexion is negative, < ~ 90 deg


def test_forceplate_resample_masks_cop():
    t = np.linspace(0, 1, 11)
    f = np.zeros((11, 1, 3))
    f[:, 0, 1] = np.where(t < 0.5, 100.0, 0.0)
    cop = np.zeros_like(f)
    cop[t >= 0.5] = np.nan
    fp = ForcePlateData(t=t, names=("1",), force=f, cop=cop, moment=np.zeros_like(f), up="+Y")
    r = fp.resample(np.array([0.05, 0.35, 0.95]))
    np.testing.assert_allclose(r.vertical[:, 0], [100, 100, 0])
    assert np.isfinite(r.cop[0, 0]).all() and np.isnan(r.cop[2, 0]).all()


# ---------------------------------------------------------------- C3D -----------------------
def test_c3d_markers_and_plates():
    need(C3D)
    ezc3d = pytest.importorskip("ezc3d")
    from loadcarriage_ros.io.c3d import read_c3d
    md, fp = read_c3d(C3D)
    assert md.rate == 250 and md.xyz.shape == (1103, 40, 3) and md.units_in_file == "mm"
    assert fp.up == "+Z" and fp.names == ("1", "2") and fp.rate == 2000
    # independent check: ezc3d's own platform computation (no baseline removal there)
    _, raw = read_c3d(C3D, baseline="none")
    c = ezc3d.c3d(str(C3D), extract_forceplat_data=True)
    for k, pf in enumerate(c["data"]["platform"]):
        L = raw.vertical[:, k] > 100
        np.testing.assert_allclose(raw.force[L, k], pf["force"].T[L], atol=1e-9)
        np.testing.assert_allclose(raw.cop[L, k], pf["center_of_pressure"].T[L] / 1000,
                                   atol=1e-9)
    # baseline: plates read ~15-18 N unloaded in the file; after removal ~0
    assert np.all(np.abs(fp.baseline[:, 2]) > 5)
    quiet = fp.t < 1.5
    assert np.all(np.abs(np.median(fp.vertical[quiet], axis=0)) < 1.0)
    # under load: vertical force up, CoP inside the plate's corners
    for k in range(2):
        L = fp.vertical[:, k] > 50
        assert L.sum() > 0.3 * 2000
        lo = fp.corners[k].min(axis=0) - 1e-6
        hi = fp.corners[k].max(axis=0) + 1e-6
        cop = fp.cop[L, k]
        assert np.all((cop[:, :2] >= lo[:2]) & (cop[:, :2] <= hi[:2]))


def test_c3d_broken_file(tmp_path):
    need(C3D)
    pytest.importorskip("ezc3d")
    from loadcarriage_ros.io.c3d import read_c3d
    p = tmp_path / "broken.c3d"
    p.write_bytes(C3D.read_bytes()[:700])
    with pytest.raises(DataError) as e:
        read_c3d(p)
    assert str(p) in str(e.value)
    with pytest.raises(DataError, match="file not found"):
        read_c3d(tmp_path / "absent.c3d")
