"""`loadcarriage convert` and the bundled bag bags/gait2354_walk1.

* the committed bag equals a fresh conversion of ../shared/data (every message's topic, type,
  stamp, CDR length and every field but the float64 endpoints exactly; the endpoints to 1e-12 m,
  see FLOAT_ATOL; the provenance in metadata.yaml);
* the bag is readable by rosbags' AnyReader and by the `mcap` reader, which decodes the package's
  own message from the schema stored in the file (no typestore of ours involved);
* bad inputs (truncated, malformed, mislabelled files, bad mass, existing output) give a one-line
  error naming the file, exit code 2, and no bag or partial bag left behind.
"""

from __future__ import annotations

import shlex
from pathlib import Path

import numpy as np
import pytest

from loadcarriage_ros.cli import main

REPO = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
G2354 = DATA / "gait2354"
BAG = REPO / "bags" / "gait2354_walk1"
MAP = REPO / "config" / "markers_gait2354.yaml"

# The endpoints pass through LAPACK's SVD and BLAS products (io/segments.py, the cluster fits),
# and numpy's OpenBLAS is a DYNAMIC_ARCH build that picks its kernels by CPU: the bag, converted
# on an Intel Xeon (SkylakeX kernels), and a conversion on an AMD EPYC (Haswell kernels) differ
# in 1 022 of 7 852 endpoint values by at most 3.9e-16 m (1-2 ulp); forcing
# OPENBLAS_CORETYPE=SkylakeX there gives the committed bytes again. OpenBLAS's maintainers say the
# same of Intel against AMD (OpenMathLib/OpenBLAS#4510). So the floats are compared to 1 pm,
# ~2 500 times that rounding and nine orders below a marker's noise: a change to the io code or
# the marker map moves them by micrometres or more and still fails here.
FLOAT_ATOL = 1e-12


def need_data():
    if not (G2354 / "subject01_walk1.trc").exists():
        pytest.skip(f"../shared/data not found: {G2354}")


def _convert(tmp_path, *extra, out=None):
    out = out or tmp_path / "bag"
    argv = ["convert", "--markers", str(G2354 / "subject01_walk1.trc"),
            "--static", str(G2354 / "subject01_static.trc"), "--marker-map", str(MAP),
            "--mass", "72.6", "--output", str(out), *extra]
    return main(argv), out


def _raw_messages(bag):
    from rosbags.highlevel import AnyReader

    from loadcarriage_ros.io.bag import typestore
    with AnyReader([Path(bag)], default_typestore=typestore()) as r:
        conns = [c for c in r.connections]
        out = [(c.topic, c.msgtype, ts, bytes(raw)) for c, ts, raw in r.messages()]
        return conns, out


# ------------------------------------------------------------------ the bundled bag
def test_bundled_bag_matches_fresh_conversion(tmp_path):
    """Re-convert from ../shared/data with the command recorded in the bag: same messages
    byte for byte, same decoded frames, same provenance (file names, sha256, mass, rate)."""
    need_data()
    from loadcarriage_ros.io.bag import read_segment_bag
    from loadcarriage_ros.io.trial import bag_body_mass, bag_custom_data
    assert BAG.is_dir(), f"bundled bag missing: {BAG}"
    committed = bag_custom_data(BAG)
    # the recorded command is the one in bags/README.md and names the files converted
    cmd = committed["loadcarriage.command"]
    assert cmd in (REPO / "bags" / "README.md").read_text()
    toks = shlex.split(cmd)
    assert toks[:2] == ["loadcarriage", "convert"]
    opts = dict(zip(toks[2::2], toks[3::2]))
    assert Path(opts["--markers"]).name == "subject01_walk1.trc"
    assert Path(opts["--static"]).name == "subject01_static.trc"
    assert (REPO / opts["--marker-map"]).resolve() == MAP.resolve()
    assert opts["--output"] == "bags/gait2354_walk1"

    rc, fresh = _convert(tmp_path, out=tmp_path / "gait2354_walk1")
    assert rc == 0
    new = bag_custom_data(fresh)
    assert {k: v for k, v in new.items() if k != "loadcarriage.command"} == \
        {k: v for k, v in committed.items() if k != "loadcarriage.command"}
    assert bag_body_mass(BAG) == 72.6
    c_old, m_old = _raw_messages(BAG)
    c_new, m_new = _raw_messages(fresh)
    assert len(m_old) == len(m_new) == 151
    assert [m[:3] for m in m_old] == [m[:3] for m in m_new]
    assert [len(a[3]) for a in m_old] == [len(b[3]) for b in m_new], "CDR lengths differ"
    from loadcarriage_ros.io.bag import typestore
    store = typestore()
    for k, (a, b) in enumerate(zip(m_old, m_new)):
        _same_message(store.deserialize_cdr(a[3], a[1]), store.deserialize_cdr(b[3], b[1]),
                      f"message {k}")
    fa, fb = read_segment_bag(BAG), read_segment_bag(fresh)
    assert fa.names == fb.names
    np.testing.assert_array_equal(fa.t, fb.t)
    np.testing.assert_allclose(fa.proximal, fb.proximal, rtol=0, atol=FLOAT_ATOL)
    np.testing.assert_allclose(fa.distal, fb.distal, rtol=0, atol=FLOAT_ATOL)
    assert fa.floor_y == fb.floor_y


def _same_message(a, b, where):
    """Field by field: equal, float64 arrays and floats to FLOAT_ATOL (NaN where NaN)."""
    if hasattr(a, "__dataclass_fields__"):
        assert type(a).__name__ == type(b).__name__, where
        for name in a.__dataclass_fields__:
            _same_message(getattr(a, name), getattr(b, name), f"{where}.{name}")
    elif isinstance(a, np.ndarray) and a.dtype.kind == "f":
        assert a.dtype == b.dtype and a.shape == b.shape, where
        np.testing.assert_allclose(a, b, rtol=0, atol=FLOAT_ATOL, err_msg=where)
    elif isinstance(a, float):
        np.testing.assert_allclose(a, b, rtol=0, atol=FLOAT_ATOL, err_msg=where)
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _same_message(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=where)
    else:
        assert a == b, where


def test_bundled_bag_equals_the_markers_pipeline():
    """The bag's endpoints are the io pipeline's segments of the trial (to float64 rounding of the
    BLAS kernels, FLOAT_ATOL)."""
    need_data()
    from loadcarriage_ros.io.bag import read_segment_bag
    from loadcarriage_ros.io.trial import load_trial
    tr = load_trial(G2354 / "subject01_walk1.trc", MAP, static=G2354 / "subject01_static.trc",
                    mass=72.6)
    f = read_segment_bag(BAG)
    assert f.names == tr.frames.names
    np.testing.assert_allclose(f.t, tr.frames.t, atol=1e-9)   # ns stamps
    np.testing.assert_allclose(f.proximal, tr.frames.proximal, rtol=0, atol=FLOAT_ATOL)
    np.testing.assert_allclose(f.distal, tr.frames.distal, rtol=0, atol=FLOAT_ATOL)


def test_bundled_bag_readable_by_rosbags_and_mcap():
    """rosbags AnyReader (no typestore given: the bag's own definitions) and the mcap reader
    with mcap_ros2's decoder (schemas from the file) decode the same values."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    assert BAG.is_dir(), f"bundled bag missing: {BAG}"
    with AnyReader([BAG]) as r:
        conns = r.connections
        assert [c.topic for c in conns] == ["/loadcarriage/segments"]
        assert conns[0].msgtype == "loadcarriage_ros/msg/SegmentKinematics"
        ros = [r.deserialize(raw, c.msgtype) for c, _, raw in r.messages()]
    files = sorted(BAG.glob("*.mcap"))
    assert len(files) == 1
    with open(files[0], "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        dec = [(s, ch, m, d) for s, ch, m, d in reader.iter_decoded_messages()]
    assert len(dec) == len(ros) == 151
    for (schema, ch, msg, d), a in zip(dec, ros):
        assert schema.name == "loadcarriage_ros/msg/SegmentKinematics"
        assert schema.encoding == "ros2msg" and ch.message_encoding == "cdr"
        assert list(d.names) == list(a.names)
        assert d.frame == a.frame
        assert (d.header.stamp.sec, d.header.stamp.nanosec) == \
            (a.header.stamp.sec, a.header.stamp.nanosec)
        assert msg.log_time == a.header.stamp.sec * 10**9 + a.header.stamp.nanosec
        for key in ("proximal_x", "proximal_y", "distal_x", "distal_y"):
            np.testing.assert_array_equal(np.asarray(getattr(d, key)), getattr(a, key))
        assert d.floor_y == a.floor_y and d.valid == a.valid and not d.filtered
    assert all(a.valid for a in ros)


# ------------------------------------------------------------------ conversion behaviour
def test_convert_writes_mass_and_refuses_to_overwrite(tmp_path, capsys):
    need_data()
    from loadcarriage_ros.io.trial import bag_custom_data
    rc, out = _convert(tmp_path)
    assert rc == 0 and (out / "metadata.yaml").is_file()
    cd = bag_custom_data(out)
    assert float(cd["loadcarriage.body_mass_kg"]) == 72.6
    assert float(cd["loadcarriage.rate_hz"]) == 60.0
    assert "subject01_walk1.trc" in cd["loadcarriage.sources"]
    before = sorted(p.name for p in out.iterdir())
    capsys.readouterr()
    rc, _ = _convert(tmp_path)
    err = capsys.readouterr().err
    assert rc == 2 and str(out) in err and "--overwrite" in err and len(err.splitlines()) == 1
    assert sorted(p.name for p in out.iterdir()) == before
    rc, _ = _convert(tmp_path, "--overwrite")
    assert rc == 0


def _bad_run(tmp_path, capsys, argv, must_name):
    out = tmp_path / "out_bag"
    capsys.readouterr()
    rc = main(argv + ["--output", str(out)])
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("loadcarriage convert: error: ")
    assert str(must_name) in lines[0], lines[0]
    assert "Traceback" not in err
    assert not out.exists(), "a bag was left behind"
    assert not any(p.name.startswith("out_bag") for p in tmp_path.iterdir()), \
        "a partial bag was left behind"
    return lines[0]


def _trc_lines():
    return (G2354 / "subject01_walk1.trc").read_text().splitlines(keepends=True)


def test_truncated_trc(tmp_path, capsys):
    need_data()
    bad = tmp_path / "truncated.trc"
    bad.write_text("".join(_trc_lines()[:60]))
    msg = _bad_run(tmp_path, capsys, ["convert", "--markers", str(bad), "--static",
                                      str(G2354 / "subject01_static.trc"),
                                      "--marker-map", str(MAP), "--mass", "72.6"], bad)
    assert "NumFrames" in msg


def test_malformed_trc_cell(tmp_path, capsys):
    need_data()
    lines = _trc_lines()
    cells = lines[20].split("\t")
    cells[5] = "1.2.3"
    lines[20] = "\t".join(cells)
    bad = tmp_path / "malformed.trc"
    bad.write_text("".join(lines))
    msg = _bad_run(tmp_path, capsys, ["convert", "--markers", str(bad), "--static",
                                      str(G2354 / "subject01_static.trc"),
                                      "--marker-map", str(MAP), "--mass", "72.6"], bad)
    assert ":21:" in msg and "1.2.3" in msg


def test_mislabelled_c3d_that_is_text(tmp_path, capsys):
    """A TRC renamed .c3d: the C3D reader refuses it, naming the file."""
    need_data()
    bad = tmp_path / "actually_trc.c3d"
    bad.write_text("".join(_trc_lines()))
    _bad_run(tmp_path, capsys, ["convert", "--markers", str(bad), "--marker-map", str(MAP),
                                "--mass", "72.6"], bad)


def test_mislabelled_trc_that_is_binary(tmp_path, capsys):
    """A C3D renamed .trc: refused as not a text TRC file."""
    c3d = DATA / "c3d" / "walking5.c3d"
    if not c3d.exists():
        pytest.skip(f"../shared/data not found: {c3d}")
    bad = tmp_path / "binary.trc"
    bad.write_bytes(c3d.read_bytes())
    msg = _bad_run(tmp_path, capsys, ["convert", "--markers", str(bad), "--marker-map",
                                      str(REPO / "config" / "markers_walking5.yaml"),
                                      "--mass", "70"], bad)
    assert "TRC" in msg


def test_truncated_c3d(tmp_path, capsys):
    c3d = DATA / "c3d" / "walking5.c3d"
    if not c3d.exists():
        pytest.skip(f"../shared/data not found: {c3d}")
    bad = tmp_path / "truncated.c3d"
    raw = c3d.read_bytes()
    for cut in (len(raw) // 3, len(raw) - 600):   # ezc3d itself reads both without a word
        bad.write_bytes(raw[:cut])
        msg = _bad_run(tmp_path, capsys, ["convert", "--markers", str(bad), "--marker-map",
                                          str(REPO / "config" / "markers_walking5.yaml"),
                                          "--mass", "70"], bad)
        assert "truncated" in msg and "1103 frames" in msg and f"has {cut} bytes" in msg


def test_marker_map_of_another_marker_set(tmp_path, capsys):
    """gait2354 markers with the walking5 map: the missing marker is named."""
    need_data()
    msg = _bad_run(tmp_path, capsys, ["convert", "--markers",
                                      str(G2354 / "subject01_walk1.trc"), "--marker-map",
                                      str(REPO / "config" / "markers_walking5.yaml"),
                                      "--mass", "72.6"], "subject01_walk1.trc")
    assert "marker" in msg


def test_missing_static_and_bad_mass_and_unknown_extension(tmp_path, capsys):
    need_data()
    base = ["convert", "--markers", str(G2354 / "subject01_walk1.trc"), "--marker-map",
            str(MAP)]
    msg = _bad_run(tmp_path, capsys, base + ["--mass", "72.6"], MAP.name)
    assert "static" in msg
    msg = _bad_run(tmp_path, capsys, base + ["--static", str(G2354 / "subject01_static.trc"),
                                             "--mass", "nan"], "--mass")
    assert "20..300" in msg
    other = tmp_path / "markers.csv"
    other.write_text("a,b\n1,2\n")
    msg = _bad_run(tmp_path, capsys, ["convert", "--markers", str(other), "--marker-map",
                                      str(MAP), "--mass", "72.6"], other)
    assert ".trc or .c3d" in msg
    msg = _bad_run(tmp_path, capsys, ["convert", "--markers", str(tmp_path / "nope.trc"),
                                      "--marker-map", str(MAP), "--mass", "72.6"], "nope.trc")
    assert "not found" in msg


def test_failure_while_writing_leaves_no_partial_bag(tmp_path, monkeypatch, capsys):
    """A DataError raised in the middle of writing the messages: no bag, no .partial folder."""
    need_data()
    from loadcarriage_ros.core.errors import DataError
    from loadcarriage_ros.io import bag as bagmod
    real = bagmod.frame_message
    calls = {"n": 0}

    def failing(frames, k, *a, **kw):
        calls["n"] += 1
        if k == 75:
            raise DataError("injected failure at frame 75")
        return real(frames, k, *a, **kw)

    monkeypatch.setattr(bagmod, "frame_message", failing)
    msg = _bad_run(tmp_path, capsys, ["convert", "--markers", str(G2354 / "subject01_walk1.trc"),
                                      "--static", str(G2354 / "subject01_static.trc"),
                                      "--marker-map", str(MAP), "--mass", "72.6"],
                   "injected failure at frame 75")
    assert calls["n"] == 76 and msg


def test_c3d_trial_is_trimmed_to_complete_frames(tmp_path):
    """walking5.c3d: every endpoint is seen only in frames 463-912; the bag keeps those rows and
    the mass comes from the force plates when no --mass is given."""
    c3d = DATA / "c3d" / "walking5.c3d"
    if not c3d.exists():
        pytest.skip(f"../shared/data not found: {c3d}")
    from loadcarriage_ros.io.bag import read_segment_bag
    from loadcarriage_ros.io.trial import bag_custom_data
    out = tmp_path / "w5"
    rc = main(["convert", "--markers", str(c3d), "--marker-map",
               str(REPO / "config" / "markers_walking5.yaml"), "--output", str(out)])
    assert rc == 0
    f = read_segment_bag(out)
    cd = bag_custom_data(out)
    assert cd["loadcarriage.rows"] == "463:913"
    assert len(f) == 450 and np.isfinite(f.proximal).all() and np.isfinite(f.distal).all()
    from loadcarriage_ros.io.marker_map import load_marker_map
    mmap = load_marker_map(REPO / "config" / "markers_walking5.yaml")
    if mmap.body_mass is not None:       # the map's estimate wins over the plates'
        assert cd["loadcarriage.mass_source"] == "marker map markers_walking5.yaml"
        assert float(cd["loadcarriage.body_mass_kg"]) == mmap.body_mass
    else:
        assert "force plates" in cd["loadcarriage.mass_source"]
    assert 40 < float(cd["loadcarriage.body_mass_kg"]) < 120


def test_mislabelled_units(tmp_path, capsys):
    """A TRC in mm whose header says m: the marker magnitudes contradict the unit."""
    need_data()
    lines = _trc_lines()
    cells = lines[2].split("\t")
    assert cells[4] == "mm"
    cells[4] = "m"
    lines[2] = "\t".join(cells)
    bad = tmp_path / "units_m.trc"
    bad.write_text("".join(lines))
    msg = _bad_run(tmp_path, capsys, ["convert", "--markers", str(bad), "--static",
                                      str(G2354 / "subject01_static.trc"),
                                      "--marker-map", str(MAP), "--mass", "72.6"], bad)
    assert "unit" in msg.lower()


# ------------------------------------- round trip of other writers' TRC layouts ---------------
def _trc_as_written_by(kind: str, src: Path) -> str:
    """The shared gait2354 TRC rewritten in another writer's layout (same numbers)."""
    lines = src.read_text().splitlines()
    head, rows = lines[:5], [ln for ln in lines[5:] if ln.strip()]
    if kind == "cortex_double_tabs":
        head[1] = "\t\t".join(head[1].split("\t"))
        head[2] = "\t\t".join(c.strip() for c in head[2].split("\t"))
    elif kind == "spaces_in_header":
        head[1] = " ".join(head[1].split())
        head[2] = "  ".join(head[2].split())
    elif kind == "names_with_spaces":
        head[3] = head[3].replace("R.Heel", "R Heel").replace("L.Heel", "L Heel")
    elif kind == "no_time_column":
        head[3] = "\t".join(c for k, c in enumerate(head[3].split("\t")) if k != 1)
        head[4] = "\t".join(c for k, c in enumerate(head[4].split("\t")) if k != 1)
        rows = ["\t".join(c for k, c in enumerate(r.split("\t")) if k != 1) for r in rows]
    elif kind == "time_restarts":
        half = len(rows) // 2
        t0 = float(rows[half].split("\t")[1])
        rows = rows[:half] + ["\t".join([c[0], f"{float(c[1]) - t0:.6f}"] + c[2:])
                              for c in (r.split("\t") for r in rows[half:])]
    elif kind == "trailing_tabs_crlf":
        rows = [r + "\t\t" for r in rows]
        return "\r\n".join(head + [""] + rows) + "\r\n"
    return "\n".join(head + [""] + rows) + "\n"


@pytest.mark.parametrize("kind", ["cortex_double_tabs", "spaces_in_header", "names_with_spaces",
                                  "no_time_column", "time_restarts", "trailing_tabs_crlf"])
def test_trc_variant_round_trip_convert_bag_validate(tmp_path, capsys, kind):
    """Each writer's layout -> convert -> bag: the same frames as the original file's bag; and
    validate on the variant gives the original's numbers."""
    import json

    from loadcarriage_ros.io.bag import read_segment_bag
    need_data()
    trc = tmp_path / f"walk_{kind}.trc"
    trc.write_text(_trc_as_written_by(kind, G2354 / "subject01_walk1.trc"))
    mmap = MAP
    if kind == "names_with_spaces":
        mmap = tmp_path / "map.yaml"
        mmap.write_text(MAP.read_text().replace("R.Heel", "'R Heel'").replace("L.Heel", "'L Heel'"))
    out = tmp_path / "bag"
    assert main(["convert", "--markers", str(trc), "--static", str(G2354 / "subject01_static.trc"),
                 "--marker-map", str(mmap), "--mass", "72.6", "--output", str(out)]) == 0
    got, ref = read_segment_bag(out), read_segment_bag(BAG)
    np.testing.assert_array_equal(got.t, ref.t)
    np.testing.assert_allclose(got.proximal, ref.proximal, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.distal, ref.distal, rtol=0, atol=1e-12)

    def validate(markers, m):
        capsys.readouterr()
        assert main(["validate", "--markers", str(markers), "--static",
                     str(G2354 / "subject01_static.trc"), "--marker-map", str(m), "--grf",
                     str(G2354 / "subject01_walk1_grf.mot"), "--mass", "72.6", "--json"]) == 0
        return json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    a, b = validate(trc, mmap), validate(G2354 / "subject01_walk1.trc", MAP)
    for k in ("total", "right", "left"):
        for q in ("vertical", "ap"):
            assert a[k][q] == pytest.approx(b[k][q], abs=1e-9)
