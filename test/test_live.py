"""Live mode: rigid-body PoseStamped topics -> frames -> the same graph, via the mocap simulator."""

from __future__ import annotations

import os
import re
import random
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from loadcarriage_ros.core.errors import ConfigError
from loadcarriage_ros.io.mocap import (LiveConfig, config_for_bag, endpoints_from_poses,
                                       poses_from_frames, rigid_frames)

REPO = Path(__file__).resolve().parents[1]
BAG = REPO / "bags" / "gait2354_walk1"
T = "/loadcarriage"


@pytest.fixture(scope="module")
def frames():
    from loadcarriage_ros.io.bag import read_segment_bag
    return read_segment_bag(BAG)


@pytest.mark.parametrize("forward,up", [("+x", "+z"), ("-y", "+z"), ("+x", "+y"), ("+z", "-x")])
def test_poses_round_trip_to_rigid_endpoints_in_any_lab_axes(frames, forward, up):
    doc = config_for_bag(frames, rate_hz=60, body_mass=72.6)
    doc["lab"] = {"forward": forward, "up": up}
    cfg = LiveConfig.from_dict(doc)
    rf = rigid_frames(frames)
    for k in (0, 75, 150):
        pos, q = poses_from_frames(rf, k, cfg)
        assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
        p, d = endpoints_from_poses(cfg, pos, q)
        assert np.allclose(p, rf.proximal[k], atol=1e-12)
        assert np.allclose(d, rf.distal[k], atol=1e-12)


def test_live_config_refuses_bad_entries(frames):
    good = config_for_bag(frames, rate_hz=60, body_mass=72.6)
    for mutate, match in [
        (lambda d: d.update(rate_hz=0), "rate_hz"),
        (lambda d: d.update(extra=1), "unknown key"),
        (lambda d: d["lab"].update(up="+x"), "different axes"),
        (lambda d: d["segments"]["trunk"].update(distal=[0, 0, 0]), "length 0"),
        (lambda d: d["segments"]["shank_r"].update(topic=d["segments"]["shank_l"]["topic"]),
         "two segments"),
        (lambda d: d["segments"].update(tail={"topic": "/t", "proximal": [0, 0, 0],
                                              "distal": [1, 0, 0]}), "unknown segment"),
    ]:
        d = yaml.safe_load(yaml.safe_dump(good))
        mutate(d)
        with pytest.raises(ConfigError, match=match):
            LiveConfig.from_dict(d, "live.yaml")


def _live_run(tmp_path, frames, *, driver="vrpn", kind="pose_stamped", faults=None,
              name="out", sim_args=(), spec_kw=None):
    """A driver simulator in a separate process publishes the bag in real time; the live graph
    (this process, real DDS) assembles it. Returns (graph result, recording, batch, doc, sim out)."""
    from loadcarriage_ros.core.pipeline import run_batch
    from loadcarriage_ros.io.recording import read_recording
    from loadcarriage_ros.ros.graph import GraphSpec, pipeline_config, run_in_process
    domain = int(os.environ.get("ROS_DOMAIN_ID", "71"))
    live = tmp_path / f"{name}.yaml"
    doc = config_for_bag(frames, rate_hz=60.0, body_mass=72.6, idle_end_s=1.5, kind=kind)
    live.write_text(yaml.safe_dump(doc))
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    cmd = [sys.executable, "-m", "loadcarriage_ros.cli", "mocap-sim", "--bag", str(BAG),
           "--config", str(live), "--driver", driver, "--speed", "1", "--start-delay", "4"]
    if faults:
        cmd += ["--faults", faults]
    cmd += list(sim_args)
    sim = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True)
    try:
        spec = GraphSpec(output=str(tmp_path / name), live=str(live), pack_mass=10.0,
                         domain_id=domain, **dict(spec_kw or {}))
        res = run_in_process(spec, timeout=120)
        out, err = sim.communicate(timeout=60)
    finally:
        if sim.poll() is None:
            sim.kill()
    assert sim.returncode == 0, err
    cfg = pipeline_config(spec)
    rf = rigid_frames(frames, [doc["segments"][n]["distal"][0] for n in frames.names])
    return res, read_recording(tmp_path / name / "recording"), run_batch(rf, cfg), out


def _compare_with_batch(rec, b, body_weight):
    """RMS differences (ground and joint forces in % body weight, joint moments in N m) of the
    recorded live results from the batch ones on the same camera frames, after the first
    double support of the batch contact state."""
    seg_t = rec.times(f"{T}/segments")
    seg_k = rec.frames(f"{T}/segments")
    row_of = {round(t, 6): int(k) for t, k in zip(seg_t, seg_k)}   # grid index = camera frame
    ds = np.flatnonzero(b.contact.stance.all(axis=1))
    start = int(ds[0]) if ds.size else 0
    out = {}
    for topic, fields in ((f"{T}/ground/right", ("force_x", "force_y")),
                          (f"{T}/ground/left", ("force_x", "force_y")),
                          (f"{T}/joint_loads", ("force_x", "force_y", "moment"))):
        rows = np.array([row_of[round(t, 6)] for t in rec.times(topic)])
        # (an index past the trial can only come from a mis-assembled frame: it stays out of
        # the comparison, and the frame-count assertions bound how many there may be)
        keep = (rows >= start) & (rows < len(b.t))
        for fld in fields:
            if topic.endswith("joint_loads"):
                live = rec.vector(topic, fld)[keep]
                ref = {"force_x": b.id.joint_force[..., 0], "force_y": b.id.joint_force[..., 1],
                       "moment": b.id.joint_moment}[fld][rows[keep]]
            else:
                f = 0 if topic.endswith("right") else 1
                live = rec.scalar(topic, fld)[keep]
                ref = b.id.ground_force[rows[keep], f, 0 if fld == "force_x" else 1]
            d = live - ref
            ok = np.isfinite(d)
            rms = np.sqrt(np.mean(d[ok] ** 2, axis=0))
            rms = np.max(rms) if np.ndim(rms) else float(rms)
            out[f"{topic.rsplit('/', 1)[-1]}.{fld}"] = float(
                rms if fld == "moment" else 100.0 * rms / body_weight)
    return out


def _assert_within(errs):
    print("RMS differences from batch:", {k: round(v, 4) for k, v in errs.items()})
    for key, v in errs.items():
        limit = 2.0 if key.endswith("moment") else 1.0
        assert v <= limit, (key, v, errs)


@pytest.mark.parametrize("driver", ["vrpn", "natnet", "mocap4r2"])
def test_live_graph_through_a_driver_faithful_simulator_matches_batch(tmp_path, frames, ros,
                                                                      driver):
    """vrpn_mocap / natnet_ros2 stamp every body with now() as the driver handles it (13
    different stamps per camera frame); the live source assembles the frames by time and the
    graph's results match the batch pipeline on the same (rigid) frames."""
    res, rec, b, _ = _live_run(tmp_path, frames, driver=driver,
                               kind="mocap4r2" if driver == "mocap4r2" else "pose_stamped")
    src = res["nodes"]["source"]
    asm = src["assembly"]
    assert asm["complete"] >= 0.99 * len(frames), src["assembly_summary"]
    # (exact counts under any schedule: test_frame_assembly.py; over DDS on a loaded machine
    # the simulator's own timer can be starved for tens of ms, and a frame it stamps across
    # such a pause may be split: counted, and within the 1 % the issue allows)
    assert len(frames) <= src["frames"] <= 1.01 * len(frames), str(asm)
    assert src["frame_id_mismatch"] == 0 and src["trunk_not_up"] == 0
    if driver != "mocap4r2":
        # the stamps of one frame really differ (else this test would prove nothing)
        assert asm["spread_max_ms"] > 0.0
    else:
        assert src["mocap4r2_package"] == "mocap4r2_interfaces"
    assert rec.count(f"{T}/joint_loads") == src["frames"], {
        n: {k: v for k, v in r.items() if k in ("dropped", "rejected", "kinematics", "received",
                                               "published", "late", "finished")}
        for n, r in res["nodes"].items() if n in ("kinematics", "inverse_dynamics")}
    assert np.all(np.diff(rec.frames(f"{T}/segments")) >= 1)
    _assert_within(_compare_with_batch(rec, b, 72.6 * 9.81))


def test_live_assembly_with_jitter_drops_missing_bodies_and_drift(tmp_path, frames, ros):
    """+-2 ms jitter per body, 1 % dropped camera frames, 0.5 % missing bodies, a camera clock
    0.2 % fast: counted, no crash, results as above on the frames that are complete."""
    faults = "jitter_ms=2,drop=0.01,missing=0.005,drift=0.002,spread_ms=1,seed=2"
    from loadcarriage_ros.io.driver_model import DriverFaults, DriverSchedule
    sch = DriverSchedule(len(frames), len(frames.names), 60.0, DriverFaults.from_args(faults))
    truth = sch.counts()
    assert truth["dropped_frames"] >= 1 and truth["missing_body_samples"] >= 1, truth
    res, rec, b, out = _live_run(tmp_path, frames, faults=faults,
                                 sim_args=("--frame-id", "mocap"))
    src = res["nodes"]["source"]
    asm = src["assembly"]
    sent = len(frames) - truth["dropped_frames"]
    assert asm["skipped_indices"] == truth["dropped_frames"], (asm, truth)
    assert src["frames"] == sent, src
    frames_missing = int(sch.missing.any(axis=1).sum())
    assert asm["incomplete"] == frames_missing and asm["complete"] == sent - frames_missing, asm
    # the driver stamps another frame than the config says: used, counted, named
    assert src["frame_id_mismatch"] == sum(res["nodes"]["source"]["received"].values())
    assert src["frame_ids_seen"] == ["mocap"]
    kept = set(rec.frames(f"{T}/segments").tolist())
    assert kept == set(np.flatnonzero(~sch.dropped).tolist())
    _assert_within(_compare_with_batch(rec, b, 72.6 * 9.81))


def test_live_run_with_no_valid_frame_exits_cleanly_with_a_one_line_reason(tmp_path, frames,
                                                                         ros):
    """A lab mistake: the pelvis topic of the config is not the driver's (a typo), so every
    frame lacks the pelvis and no frame has joint loads. `run --live` says so in one line and
    exits with the documented code 3, no traceback."""
    domain = int(os.environ.get("ROS_DOMAIN_ID", "71"))
    doc = config_for_bag(frames, rate_hz=60.0, body_mass=72.6, idle_end_s=1.5)
    (tmp_path / "driver.yaml").write_text(yaml.safe_dump(doc))
    doc["segments"]["pelvis"]["topic"] = "/vrpn_mocap/pelvis_typo/pose"
    (tmp_path / "live.yaml").write_text(yaml.safe_dump(doc))
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    sim = subprocess.Popen([sys.executable, "-m", "loadcarriage_ros.cli", "mocap-sim", "--bag",
                            str(BAG), "--config", str(tmp_path / "driver.yaml"),
                            "--start-delay", "4"], env=env, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    try:
        run = subprocess.run([sys.executable, "-m", "loadcarriage_ros.cli", "run", "--live",
                              str(tmp_path / "live.yaml"), "--output", str(tmp_path / "out"),
                              "--no-rerun", "--pack-mass", "10", "--timeout", "90"],
                             env=env, capture_output=True, text=True, timeout=150)
        sim.communicate(timeout=60)
    finally:
        if sim.poll() is None:
            sim.kill()
    assert "Traceback" not in run.stderr and "Traceback" not in run.stdout, run.stderr
    assert run.returncode == 3, (run.returncode, run.stdout, run.stderr)
    line = [ln for ln in run.stdout.splitlines() if "no valid frames" in ln]
    assert len(line) == 1 and re.search(r"0 of \d+ frames complete", line[0]), run.stdout
    assert "pelvis (/vrpn_mocap/pelvis_typo/pose)" in line[0], line[0]
    import json
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["valid_frames"] == 0 and s["no_valid_frames"].startswith("no valid frames")


G2354 = REPO.parent / "shared" / "data" / "gait2354"
MAP = REPO / "config" / "markers_gait2354.yaml"


def _marker_config(tmp_path, **extra) -> Path:
    doc = {"type": "markers", "topic": "/markers", "frame_id": "map", "rate_hz": 60.0,
           "body_mass": 72.6, "marker_map": str(MAP), "idle_end_s": 1.5, **extra}
    path = tmp_path / "live_markers.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def _sim(args, env):
    return subprocess.Popen([sys.executable, "-m", "loadcarriage_ros.cli", "mocap-sim",
                             "--driver", "markers", "--speed", "1", "--start-delay", "4", *args],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_live_labelled_markers_with_the_convert_marker_map_match_batch(tmp_path, ros):
    """Labelled markers (mocap4r2 Markers, one array per frame) with occlusions and the odd
    swapped label, turned into segments live with the same marker map as `convert` (CAST knee
    and ankle centres from a calibration written by `loadcarriage calibrate`): the results
    match the batch pipeline on the trial's segments."""
    if not (G2354 / "subject01_walk1.trc").exists():
        pytest.skip(f"../shared/data not found: {G2354}")
    from loadcarriage_ros.commands.calibrate import add_arguments, run as calibrate_run
    from loadcarriage_ros.core.pipeline import run_batch
    from loadcarriage_ros.io.recording import read_recording
    from loadcarriage_ros.io.segments import markers_to_segments
    from loadcarriage_ros.io.trc import read_trc
    from loadcarriage_ros.ros.graph import GraphSpec, pipeline_config, run_in_process
    import argparse
    p = argparse.ArgumentParser()
    add_arguments(p)
    cal = tmp_path / "cal.yaml"
    assert calibrate_run(p.parse_args(["--static", str(G2354 / "subject01_static.trc"),
                                       "--marker-map", str(MAP), "-o", str(cal)])) == 0
    live = _marker_config(tmp_path, calibration=str(cal))
    domain = int(os.environ.get("ROS_DOMAIN_ID", "71"))
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    faults = "missing=0.005,swaps=0.02,seed=3"
    sim = _sim(["--markers", str(G2354 / "subject01_walk1.trc"), "--config", str(live),
                "--faults", faults], env)
    try:
        spec = GraphSpec(output=str(tmp_path / "out"), live=str(live), pack_mass=10.0,
                         domain_id=domain)
        res = run_in_process(spec, timeout=120)
        out, err = sim.communicate(timeout=60)
    finally:
        if sim.poll() is None:
            sim.kill()
    assert sim.returncode == 0, err
    assert '"swapped_frames": ' in out and '"swapped_frames": 0' not in out, out
    src = res["nodes"]["source"]
    frames = markers_to_segments(read_trc(G2354 / "subject01_walk1.trc"), MAP,
                                 read_trc(G2354 / "subject01_static.trc"))
    assert src["assembly"]["complete"] >= 0.99 * len(frames), src["assembly_summary"]
    assert src["occluded_markers"] > 0 and src["mocap4r2_package"] == "mocap4r2_interfaces"
    rec = read_recording(tmp_path / "out" / "recording")
    b = run_batch(frames, pipeline_config(spec))
    _assert_within(_compare_with_batch(rec, b, 72.6 * 9.81))


def test_calibrate_from_a_live_static_capture_equals_the_file_calibration(tmp_path, ros):
    """`loadcarriage calibrate --live` records the Markers topic while the subject stands still
    (here the static trial streamed by the marker simulator) and writes the same CAST landmarks
    as calibrating from the static file (to the capture's frames: a 3 s window of 5 s)."""
    if not (G2354 / "subject01_static.trc").exists():
        pytest.skip(f"../shared/data not found: {G2354}")
    from loadcarriage_ros.io.live_markers import load_calibration
    from loadcarriage_ros.io.marker_map import load_marker_map
    from loadcarriage_ros.io.segments import calibrate
    from loadcarriage_ros.io.trc import read_trc
    live = _marker_config(tmp_path, static=str(G2354 / "subject01_static.trc"))
    env = dict(os.environ, ROS_DOMAIN_ID=os.environ.get("ROS_DOMAIN_ID", "71"))
    sim = _sim(["--markers", str(G2354 / "subject01_static.trc"), "--config", str(live)], env)
    try:
        cal = tmp_path / "live_cal.yaml"
        run = subprocess.run([sys.executable, "-m", "loadcarriage_ros.cli", "calibrate",
                              "--live", str(live), "--seconds", "2", "-o", str(cal)],
                             env=env, capture_output=True, text=True, timeout=90)
        sim.communicate(timeout=60)
    finally:
        if sim.poll() is None:
            sim.kill()
    assert run.returncode == 0, run.stderr + run.stdout
    mm = load_marker_map(MAP)
    got = load_calibration(cal, mm)
    ref = calibrate(mm, read_trc(G2354 / "subject01_static.trc"))
    assert set(got.cast) == set(ref.cast) and got.floor_y == pytest.approx(ref.floor_y)
    for name, c in ref.cast.items():
        # the landmark in its cluster's frame: the same point to within the subject's sway
        g = got.cast[name]
        assert g.static_frames >= 60
        d_ref = np.linalg.norm(c.ref_landmark - c.ref_cluster.mean(axis=0))
        d_got = np.linalg.norm(g.ref_landmark - g.ref_cluster.mean(axis=0))
        assert abs(d_got - d_ref) < 1e-3, (name, d_got, d_ref)


def test_simulator_array_bytes_are_rclpys_serialisation_of_the_driver_message(frames, ros):
    """mocap4r2 simulator: the RigidBodies bytes written into a template (ArrayWriter) are the
    message the driver publishes (deserialised field for field, rclpy's length), for every
    body and a subset (a camera frame with bodies missing), stamps across a second boundary,
    large counts; and what the live source reads from them is those poses."""
    from rclpy.serialization import deserialize_message, serialize_message
    from loadcarriage_ros.ros.mocap_node import rigid_bodies_cdr_reader
    from loadcarriage_ros.io.mocap4r2 import rigid_bodies_type
    from loadcarriage_ros.ros.mocap_sim import ArrayWriter
    cfg = LiveConfig.from_dict(config_for_bag(frames, rate_hz=1000, body_mass=72.6,
                                              kind="mocap4r2"))
    w = ArrayWriter(rigid_bodies_type(), "map", [s.body for s in cfg.segments])
    S = len(cfg.segments)
    rng = np.random.default_rng(4)
    for n, bodies in enumerate([list(range(S)), [0, 2, 5, S - 1], list(range(S)), [3]] * 3):
        pos, q = poses_from_frames(frames, 10 * n, cfg)
        pos = pos + rng.normal(0, 1e-3, pos.shape)
        stamp = 1_765_000_000_999_999_000 + n * 1_000_000 + int(rng.integers(0, 999))
        fn = 2 ** 40 + n
        data = w(bodies, stamp, fn, pos, q)
        assert isinstance(data, bytes)
        want = w.message(bodies, stamp, fn, pos, q)
        assert deserialize_message(data, rigid_bodies_type()) == want
        # the same length and every byte but CDR's alignment padding (uninitialised by rclpy)
        ref = serialize_message(want)
        assert len(ref) == len(data)
        assert deserialize_message(ref, rigid_bodies_type()) == want
        st, fid, got = rigid_bodies_cdr_reader(rigid_bodies_type())(data)
        assert (st, fid) == (stamp, "map")
        assert got == [(cfg.segments[i].body, True, tuple(map(float, (*pos[i], *q[i]))))
                       for i in bodies]
    assert w.fallbacks == 0 and len(w._templates) == 3


def test_simulator_pose_bytes_are_rclpys_serialisation_of_the_driver_message(frames, ros):
    """vrpn / natnet simulators: the PoseStamped bytes written into a template (PoseWriter) are
    the message the driver publishes (deserialised field for field, rclpy's length), for stamps
    across a second boundary, either frame_id and random poses (the live source receives them
    as rclpy messages, deserialised from these bytes; test_live's graph runs use them)."""
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import deserialize_message, serialize_message
    from loadcarriage_ros.ros.mocap_sim import PoseWriter
    rng = np.random.default_rng(5)
    cfg = LiveConfig.from_dict(config_for_bag(frames, rate_hz=120, body_mass=72.6))
    for frame_id in ("world", "mocap_lab_frame_with_a_longer_name"):
        w = PoseWriter(PoseStamped, frame_id)
        for n in range(12):
            pos, q = poses_from_frames(frames, 7 * n, cfg)
            i = n % len(cfg.segments)
            p = pos[i] + rng.normal(0, 1e-3, 3)
            stamp = 1_765_000_000_999_999_000 + n * 700 + int(rng.integers(0, 999))
            data = w(stamp, p, q[i])
            assert isinstance(data, bytes)
            want = w.message(stamp, p, q[i])
            assert deserialize_message(data, PoseStamped) == want
            assert len(serialize_message(want)) == len(data)
            got = deserialize_message(data, PoseStamped)
            assert got.header.stamp.sec * 1_000_000_000 + got.header.stamp.nanosec == stamp
            assert got.header.frame_id == frame_id
            assert [got.pose.position.x, got.pose.position.y, got.pose.position.z] == list(p)
        assert w.fallbacks == 0


def test_endpoints_kernel_equals_quaternion_rotation_and_projection(frames):
    """endpoints_from_poses (the compiled _rotate_project) against the numpy reference it
    replaced (quat_rotate of the local endpoints, + position, @ [forward, up]): random bodies
    with non-unit quaternions, to 1e-12 m; a NaN pose and a zero quaternion give NaN endpoints
    for that body only; wrong shapes are refused."""
    from loadcarriage_ros.core.errors import DataError
    from loadcarriage_ros.io.mocap import endpoint_geometry, quat_rotate
    for forward, up in (("+x", "+z"), ("-y", "+z"), ("+z", "-x")):
        doc = config_for_bag(frames, rate_hz=60, body_mass=72.6)
        doc["lab"] = {"forward": forward, "up": up}
        cfg = LiveConfig.from_dict(doc)
        S = len(cfg.segments)
        rng = np.random.default_rng(4)
        loc_p = np.stack([s.proximal for s in cfg.segments])
        loc_d = np.stack([s.distal for s in cfg.segments])
        proj = np.stack([cfg.forward, cfg.up], axis=1)
        for _ in range(50):
            pos = rng.normal(size=(S, 3))
            q = rng.normal(size=(S, 4)) * rng.uniform(0.5, 2.0)
            p, d = endpoints_from_poses(cfg, pos, q, endpoint_geometry(cfg))
            np.testing.assert_allclose(p, (pos + quat_rotate(q, loc_p)) @ proj, atol=1e-12)
            np.testing.assert_allclose(d, (pos + quat_rotate(q, loc_d)) @ proj, atol=1e-12)
        pos[2] = np.nan
        q[4] = 0.0
        p, d = endpoints_from_poses(cfg, pos, q)
        bad = np.zeros(S, bool)
        bad[[2, 4]] = True
        assert np.isnan(p[bad]).all() and np.isnan(d[bad]).all()
        assert np.isfinite(p[~bad]).all() and np.isfinite(d[~bad]).all()
        with pytest.raises(DataError, match="positions"):
            endpoints_from_poses(cfg, pos[:-1], q)
