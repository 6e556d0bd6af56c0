"""Cohort studies (loadcarriage_ros/cohort.py, `loadcarriage study`) on the shared trials.

* a study over the shared trials and synthetic variants (scaled body mass, resampled rate) on a
  2-worker local Dask cluster gives the same table as a serial run, bit for bit;
* a corrupt trial is a failed row with its reason (naming the file), the other trials complete;
* a re-run skips the unchanged trials (content hash) and gives the same table; a changed
  parameter recomputes;
* a worker killed (SIGKILL) while it runs a trial: the scheduler retries the task elsewhere and
  the table is complete and equal to the serial one.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import threading
import time
from pathlib import Path

import pytest

from conftest import SHARED_DATA

REPO = Path(__file__).resolve().parents[1]
G2354 = SHARED_DATA / "gait2354"

pytestmark = pytest.mark.skipif(not (G2354 / "subject01_walk1.trc").exists(),
                                reason=f"../shared/data not found: {G2354}")


def _manifest(tmp: Path, *, pack_mass=(10,), optimize=True, extra_trials="") -> Path:
    bad = tmp / "corrupt_walk.trc"
    lines = (G2354 / "subject01_walk1.trc").read_text().splitlines(keepends=True)
    bad.write_text("".join(lines[:60]) + "61\t1.000\t12.5\tnot-a-number\n")
    text = f"""
study: test-cohort
write_bags: true
tasks: [convert, validate, sweep{', optimize' if optimize else ''}]
conditions:
  pack_mass: {list(pack_mass)}
  suspensions: [{{k: 0.4, zeta: 0.3}}, {{k: 1.0, zeta: 0.3}}]
optimize: {{objective: strap_peak, bounds: "k=0.2:1,zeta=0.15:0.6", max_travel: 0.05,
           no_tensile: true, popsize: 3, maxiter: 3}}
trials:
  - id: gait2354
    markers: {G2354 / 'subject01_walk1.trc'}
    static: {G2354 / 'subject01_static.trc'}
    marker_map: {REPO / 'config' / 'markers_gait2354.yaml'}
    grf: {G2354 / 'subject01_walk1_grf.mot'}
  - id: heavier
    variant_of: gait2354
    scale_mass: 1.2
  - id: at120hz
    variant_of: gait2354
    resample_hz: 120
  - id: corrupt
    markers: corrupt_walk.trc
    static: {G2354 / 'subject01_static.trc'}
    marker_map: {REPO / 'config' / 'markers_gait2354.yaml'}
  - id: bundled
    bag: {REPO / 'bags' / 'gait2354_walk1'}
{extra_trials}"""
    p = tmp / "manifest.yaml"
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    import logging
    cl = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=logging.ERROR)
    client = distributed.Client(cl)
    yield client
    client.close()
    cl.close()


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    from loadcarriage_ros.studies.cohort import load_manifest, run_study
    tmp = tmp_path_factory.mktemp("serial")
    man = load_manifest(_manifest(tmp))
    res = run_study(man, tmp / "out", workers=0)
    return man, res, tmp


def _table(out: Path):
    import pyarrow.parquet as pq
    return pq.read_table(out / "study.parquet")


def _same(a, b) -> bool:
    """Two tables equal cell by cell, NaN equal to NaN (pyarrow's equals says NaN != NaN)."""
    if a.column_names != b.column_names or a.num_rows != b.num_rows:
        return False
    for c in a.column_names:
        for x, y in zip(a[c].to_pylist(), b[c].to_pylist()):
            if not (x == y or (isinstance(x, float) and isinstance(y, float) and x != x and y != y)):
                return False
    return True


def test_serial_study_rows_failures_and_provenance(serial):
    import pyarrow.csv as pcsv
    man, res, tmp = serial
    out = tmp / "out"
    assert res.failed == ["corrupt"]
    bad = [r for r in res.rows if r["trial"] == "corrupt"]
    assert len(bad) == 1 and bad[0]["status"] == "failed" and bad[0]["task"] == "convert"
    assert "corrupt_walk.trc" in bad[0]["error"]
    assert "corrupt" in (out / "study.log").read_text()
    by = {}
    for r in res.rows:
        by.setdefault((r["trial"], r["task"]), []).append(r)
    for t in ("gait2354", "heavier", "at120hz", "bundled"):
        assert len(by[(t, "convert")]) == 1
        assert len(by[(t, "sweep")]) == 1 + 2            # unloaded + 2 suspensions x 1 load
        assert len(by[(t, "optimize")]) == 1
        assert all(r["status"] == "ok" for r in by[(t, "sweep")] + by[(t, "optimize")])
    # validate: a real number for the real trials, skipped with a reason otherwise
    assert by[("gait2354", "validate")][0]["status"] == "ok"
    assert 0 < by[("gait2354", "validate")][0]["val_total_vertical_rmse_bw_pct"] < 5
    assert by[("heavier", "validate")][0]["status"] == "skipped"
    assert by[("bundled", "validate")][0]["status"] == "skipped"
    # synthetic variants really are variants: mass scaled, rate doubled, same pack loads
    g, h, f = (by[(t, "convert")][0] for t in ("gait2354", "heavier", "at120hz"))
    assert h["body_mass_kg"] == pytest.approx(1.2 * g["body_mass_kg"])
    assert f["rate_hz"] == pytest.approx(120.0, rel=1e-9) and g["rate_hz"] == pytest.approx(60, rel=0.02)
    gs = {r["label"]: r for r in by[("gait2354", "sweep")]}
    hs = {r["label"]: r for r in by[("heavier", "sweep")]}
    assert hs["k0.4_z0.3"]["strap_peak"] == gs["k0.4_z0.3"]["strap_peak"]   # body mass: no effect on the pack
    assert hs["unloaded"]["mee_mean_J"] > gs["unloaded"]["mee_mean_J"]
    # the optimiser's metrics in a sweep row read the same window frames as the sweep's columns
    for r in gs.values():
        if r["loaded"]:
            assert r["travel"] == pytest.approx(r["peak_u_rel_m"], rel=1e-12)
            assert r["pack_fy_peak"] == pytest.approx(r["peak_pack_Fy_N"], rel=1e-12)
            assert (r["tensile"] > 0) == (r["frames_tensile"] > 0)
    # the bundled bag is this very trial converted: same sweep numbers to rounding
    bs = {r["label"]: r for r in by[("bundled", "sweep")]}
    assert bs["k1_z0.3"]["mee_mean_J"] == pytest.approx(gs["k1_z0.3"]["mee_mean_J"], rel=1e-6)
    # the converted bags (variant applied) read back with their provenance
    from loadcarriage_ros.io.bag import read_segment_bag
    from loadcarriage_ros.io.trial import bag_body_mass, bag_custom_data
    assert h["bag"] == "bags/heavier"
    assert bag_body_mass(out / "bags" / "heavier") == pytest.approx(h["body_mass_kg"])
    fb = read_segment_bag(out / "bags" / "at120hz")
    assert len(fb) == f["frames"] and float(bag_custom_data(out / "bags" / "at120hz")[
        "loadcarriage.rate_hz"]) == pytest.approx(120.0)
    # provenance on every row
    for r in res.rows:
        assert r["code_version"] and r["study"] == "test-cohort"
        if r["trial"] != "corrupt":
            src = json.loads(r["sources"])
            assert all(len(v["sha256"]) == 64 for v in src.values())
            assert len(r["input_hash"]) == 64
    assert set(json.loads(by[("gait2354", "convert")][0]["sources"])) == {
        "markers", "static", "marker_map", "grf"}
    # Parquet and CSV hold the same table
    tp = _table(out)
    tc = pcsv.read_csv(out / "study.csv")
    assert tp.num_rows == tc.num_rows == len(res.rows)
    assert tp.column_names == tc.column_names == res.columns


def test_dask_cluster_gives_the_serial_table(serial, cluster, tmp_path):
    from loadcarriage_ros.studies.cohort import run_study
    man, res, tmp = serial
    r2 = run_study(man, tmp_path / "dask", client=cluster)
    assert r2.mode.startswith("dask")
    assert _same(_table(tmp_path / "dask"), _table(tmp / "out"))
    # the work really went to the two workers
    pids = set(json.loads((tmp_path / "dask" / "study.json").read_text())["trial_worker_pid"].values())
    assert os.getpid() not in pids and len(pids - {None}) == 2
    # the same through a scheduler address (what --scheduler tcp://HOST:8786 does)
    addr = cluster.scheduler.address
    r3 = run_study(man, tmp_path / "remote", scheduler=addr)
    assert r3.mode == f"dask scheduler {addr}"
    assert _same(_table(tmp_path / "remote"), _table(tmp / "out"))


def test_rerun_skips_unchanged_trials_and_recomputes_changed_ones(serial, tmp_path):
    from loadcarriage_ros.studies.cohort import load_manifest, run_study
    man, res, tmp = serial
    out = tmp_path / "rerun"
    shutil.copytree(tmp / "out", out)             # the serial run's output and cache
    before = _table(out)
    t0 = time.perf_counter()
    again = run_study(man, out, workers=0)
    assert sorted(again.cached) == ["at120hz", "bundled", "gait2354", "heavier"]
    assert again.computed == ["corrupt"]                   # failures are never cached
    assert _same(_table(out), before)
    assert time.perf_counter() - t0 < res.wall_s
    assert "unchanged (input hash" in (out / "study.log").read_text()
    # a changed condition changes every trial's hash
    changed = load_manifest(_manifest(tmp_path, pack_mass=(10, 15)))
    r3 = run_study(changed, out, workers=0)
    assert r3.cached == [] and len(r3.computed) == 5
    assert any(r.get("pack_mass_kg") == 15 for r in r3.rows)


def test_killed_worker_has_its_task_retried(serial, cluster, tmp_path):
    from loadcarriage_ros.studies.cohort import run_study
    man, res, tmp = serial
    out = tmp_path / "killed"
    box = {}

    def go():
        box["res"] = run_study(man, out, client=cluster, force=True)

    th = threading.Thread(target=go)
    th.start()
    victim = None
    deadline = time.time() + 60
    while time.time() < deadline and victim is None:
        busy = {w: ts for w, ts in cluster.processing().items() if ts}
        if busy:
            addr = sorted(busy)[0]
            victim = cluster.run(os.getpid, workers=[addr])[addr]
            os.kill(victim, signal.SIGKILL)
            break
        time.sleep(0.05)
    th.join(timeout=240)
    assert victim is not None, "no task was ever seen running"
    assert not th.is_alive()
    r = box["res"]
    assert r.failed == ["corrupt"]
    assert _same(_table(out), _table(tmp / "out"))
    pids = set(json.loads((out / "study.json").read_text())["trial_worker_pid"].values())
    assert victim not in pids
    cluster.wait_for_workers(2, timeout=60)             # the nanny restarted it


def test_manifest_errors_name_the_file_and_key(tmp_path, capsys):
    from loadcarriage_ros.cli import main
    p = tmp_path / "m.yaml"
    for text, key in (("trials: []", "trials"),
                      ("trials: [{id: a, bag: x}]\nconditions: {pack_mass: [-1]}", "pack_mass"),
                      ("trials: [{id: a, bagg: x}]", "bagg"),
                      ("tasks: [sweep]\ntrials: [{id: a, bag: x}]", "suspensions"),
                      ("tasks: [optimize]\noptimize: {bounds: 'k=1:0'}\ntrials: [{id: a, bag: x}]",
                       "bounds"),
                      ("trials: [{id: b, variant_of: a, scale_mass: 2}]", "variant_of")):
        if not text.startswith("tasks"):
            text = "tasks: [convert]\n" + text
        p.write_text(text)
        assert main(["study", str(p), "--output", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err
        assert str(p) in err and key in err and "Traceback" not in err
