"""The node graph on the bundled bag: same numbers as the batch pipeline, nothing lost."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
BAG = REPO / "bags" / "gait2354_walk1"
T = "/loadcarriage"


def _domain() -> int:
    # a domain of its own, so that a concurrent run on this machine cannot cross-talk
    return random.Random(os.getpid() + time.time_ns()).randint(100, 149)


def _batch_same_lag(spec):
    from loadcarriage_ros.core.pipeline import run_batch
    from loadcarriage_ros.ros.graph import pipeline_config, source_frames
    cfg = pipeline_config(spec)
    frames, _ = source_frames(spec, cfg)
    return cfg, frames, run_batch(frames, cfg)


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape
    assert np.array_equal(np.isnan(a), np.isnan(b))
    scale = np.nanmax(np.abs(b))
    return np.nanmax(np.abs(a - b)) / scale if scale > 0 else np.nanmax(np.abs(a - b))


def _check_against_batch(out: Path, spec):
    from loadcarriage_ros.io.recording import read_recording
    cfg, frames, b = _batch_same_lag(spec)
    rec = read_recording(out / "recording")
    n = len(frames)
    assert rec.count(f"{T}/segments") == n
    for foot, f in (("right", 0), ("left", 1)):
        topic = f"{T}/ground/{foot}"
        assert rec.count(topic) == n
        assert _rel(rec.scalar(topic, "force_y"), b.id.ground_force[:, f, 1]) < 1e-9
        assert _rel(rec.scalar(topic, "force_x"), b.id.ground_force[:, f, 0]) < 1e-9
        assert _rel(rec.scalar(topic, "cop_x"), b.id.cop[:, f, 0]) < 1e-9
    jl = f"{T}/joint_loads"
    assert rec.names(jl) == b.id.joint_names
    assert _rel(rec.vector(jl, "moment"), b.id.joint_moment) < 1e-9
    assert _rel(rec.vector(jl, "force_y"), b.id.joint_force[..., 1]) < 1e-9
    assert _rel(rec.vector(jl, "power"), b.id.joint_power) < 1e-9
    assert _rel(rec.scalar(f"{T}/pack/state", "u"), b.pack.u) < 1e-9
    assert _rel(rec.scalar(f"{T}/pack/straps", "resultant_y"), b.pack.wrench.force[:, 1]) < 1e-9
    cycles = rec.messages[f"{T}/energetics"]
    assert len(cycles) == len(b.mee) >= 1
    assert _rel([c.mee_total for c in cycles], b.mee.total) < 1e-9
    return rec, b


@pytest.fixture(scope="module")
def graph_run(tmp_path_factory, ros):
    if not BAG.is_dir():
        pytest.fail(f"bundled bag missing: {BAG}")
    from loadcarriage_ros.ros.graph import GraphSpec, run_in_process
    from loadcarriage_ros.ros.summary import summarize
    out = tmp_path_factory.mktemp("graph")
    spec = GraphSpec(output=str(out), bag=str(BAG), loop=4, pack_mass=10.0,
                     domain_id=_domain())
    res = run_in_process(spec, timeout=300)
    return out, spec, res, summarize(out, res)


def test_graph_equals_batch_with_the_same_lag(graph_run):
    out, spec, res, _ = graph_run
    assert not res["info"]["interrupted"]
    _check_against_batch(out, spec)


def test_graph_is_close_to_the_zero_phase_batch(graph_run):
    """Fixed-lag streaming vs the paper's offline analysis (README: streaming vs zero-phase).

    Two documented differences: the fixed-lag filter's truncation (small at the default lag) and
    the double-support duration, which streaming predicts from the double supports it has seen;
    before the first one it assumes ``gait.ds_default_s``. So the comparison starts after the
    stream's first double support and stops before the filter's end effect at the last frames.
    """
    from loadcarriage_ros.core.gait import double_supports
    from loadcarriage_ros.core.pipeline import run_batch
    from loadcarriage_ros.ros.graph import pipeline_config, source_frames
    from loadcarriage_ros.io.recording import read_recording
    out, spec, _, _ = graph_run
    cfg = pipeline_config(spec)
    frames, _ = source_frames(spec, cfg)
    zp = run_batch(frames, cfg.with_lag(None), pack_cycle=False)
    rec = read_recording(out / "recording")
    body_weight = cfg.body.body_mass * 9.81
    t = zp.t
    first_ds_end = double_supports(zp.events)[0][1]
    ok = (t > first_ds_end) & (t < t[-1] - 0.5)
    assert ok.sum() > 100
    for foot, f in (("right", 0), ("left", 1)):
        for comp, c in (("force_y", 1), ("force_x", 0)):
            graph = rec.scalar(f"{T}/ground/{foot}", comp)[ok]
            ref = zp.id.ground_force[ok, f, c]
            rms = np.sqrt(np.mean((graph - ref) ** 2))
            assert rms < 0.01 * body_weight, (foot, comp, rms / body_weight)
    moments = rec.vector(f"{T}/joint_loads", "moment")[ok]
    scale = np.ptp(zp.id.joint_moment[ok], axis=0)
    rms_m = np.sqrt(np.mean((moments - zp.id.joint_moment[ok]) ** 2, axis=0))
    hip_knee_ankle = [i for i, n in enumerate(zp.id.joint_names)
                      if n.startswith(("hip", "knee", "ankle"))]
    assert np.all(rms_m[hip_knee_ankle] < 0.03 * scale[hip_knee_ankle])


def test_recording_holds_every_published_message(graph_run):
    out, _, res, summary = graph_run
    assert summary["complete"], summary["messages"]
    assert not summary["dropped"]
    for topic, v in summary["messages"].items():
        assert v["recorded"] == v["published"] > 0, topic
    # the mcap reader (not rosbags) decodes the package's own types from the file's schemas
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    mcaps = list((out / "recording").glob("*.mcap"))
    assert len(mcaps) == 1 and (out / "recording" / "metadata.yaml").is_file()
    counts: dict[str, int] = {}
    with open(mcaps[0], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == f"{T}/pack/straps":
                assert np.isfinite(decoded.resultant_y)
    for topic, v in summary["messages"].items():
        assert counts[topic] == v["published"], topic


def test_summary_reports_cycles_and_peaks(graph_run):
    _, _, _, s = graph_run
    cyc = s["energetics"]["cycles"]
    assert len(cyc) >= 2 and all(150 < c["mee_total_j"] < 400 for c in cyc)
    # a steady looped cycle: the pack carries its weight on average, the peaks exceed it
    assert s["pack"]["resultant_y_range_n"][0] < -98.1 < s["pack"]["resultant_y_range_n"][1]
    for foot in ("right", "left"):
        assert 1.0 < s["ground"][foot]["peak_vertical_n"] / (82.6 * 9.81) < 1.6


def test_graph_spins_with_its_heap_frozen_and_gives_it_back(graph_run):
    """The built graph's objects are out of the collector's full passes while it spins (a full
    pass walks all of them: ~150 ms, bench/gc_pause.py), and back in it once the graph is done,
    for the rest of the process (here: the test session)."""
    import gc
    _out, _spec, res, _summary = graph_run
    assert res["info"]["gc_frozen"] > 10_000
    assert gc.get_freeze_count() == 0


def test_graph_in_separate_processes_equals_batch(tmp_path, ros):
    from loadcarriage_ros.ros.graph import GraphSpec, run_processes
    spec = GraphSpec(output=str(tmp_path), bag=str(BAG), loop=3, pack_mass=10.0,
                     domain_id=_domain())
    res = run_processes(spec, timeout=300)
    assert not res["info"]["interrupted"]
    assert all(r.get("exit_code") == 0 for r in res["nodes"].values()), res["nodes"]
    # each node process froze its built heap before spinning (ros/heap.py)
    assert all(r.get("gc_frozen", 0) > 10_000 for r in res["nodes"].values()), res["nodes"]
    _check_against_batch(tmp_path, spec)


def _cli(args, **kw):
    env = dict(os.environ, ROS_DOMAIN_ID=str(_domain()))
    return subprocess.Popen([sys.executable, "-m", "loadcarriage_ros.cli", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def test_cli_run_writes_recording_and_summary_and_is_quiet_off_a_terminal(tmp_path, ros):
    p = _cli(["run", "--bag", str(BAG), "--output", str(tmp_path), "--pack-mass", "10",
              "--no-rerun"])
    out, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    assert "replay: frame" not in err      # progress only on a terminal
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["complete"] and s["messages"][f"{T}/segments"]["recorded"] == 151
    assert "MEE" in out


def test_ctrl_c_leaves_a_complete_indexed_recording(tmp_path, ros):
    from loadcarriage_ros.io.recording import read_recording
    p = _cli(["run", "--bag", str(BAG), "--output", str(tmp_path), "--speed", "1", "--loop", "4",
              "--no-rerun"])
    # wait for the replay to be under way (the recording grows as frames are written: a fixed
    # sleep fired before the first frame on a loaded machine), then about a gait cycle more
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and p.poll() is None:
        mcaps = list((tmp_path / "recording").glob("*.mcap"))
        if mcaps and mcaps[0].stat().st_size > 100_000:
            break
        time.sleep(0.1)
    time.sleep(1.0)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert (tmp_path / "recording" / "metadata.yaml").is_file(), err
    rec = read_recording(tmp_path / "recording")
    n = rec.count(f"{T}/segments")
    assert 0 < n < 4 * 74, (out, err)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["run"]["interrupted"]
    # everything each node published before the stop is in the bag
    for topic, v in s["messages"].items():
        assert v["recorded"] == v["published"], topic
