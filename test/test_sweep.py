"""The suspension sweep (loadcarriage_ros/sweep.py, `loadcarriage sweep`) on the bundled trial.

* every CSV row of a small grid equals a direct ``run_batch`` for the same parameters, with the
  pack built independently (``PackModel.linear``) and the columns recomputed here from the
  TrialResult (so a wrong k/zeta mapping, window or peak definition in sweep.py fails);
* the parallel map returns the serial numbers;
* identities of the paper's method with the same kinematics loaded and unloaded: the mean
  vertical pack force is the pack weight, the total ground force grows by exactly the pack's
  load on the trunk at every frame, and so does the sum over both legs of each leg joint force;
* bad arguments give one-line errors and exit status 2.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from loadcarriage_ros.io import tables
from loadcarriage_ros.commands import sweep as sweep_args
from loadcarriage_ros.core.errors import ConfigError
from loadcarriage_ros.studies import sweep
from loadcarriage_ros.cli import main
from loadcarriage_ros.core.pack import G, PackModel
from loadcarriage_ros.core.pipeline import run_batch

REPO = Path(__file__).resolve().parents[1]
BAG = REPO / "bags" / "gait2354_walk1"


@pytest.fixture(scope="module")
def trial():
    if not BAG.is_dir():
        pytest.skip(f"bundled bag not found: {BAG}")
    pytest.importorskip("rosbags")
    frames, cfg, base, mass = sweep.load_inputs(BAG)
    return frames, cfg, base, mass


def _direct(frames, cfg, base, k, zeta, mp, **nonlinear):
    """run_batch with a PackModel built by PackModel.linear (not study's replace())."""
    if k is None:
        return run_batch(frames, cfg.with_pack(None), pack_cycle=True)
    geo = dict(inertia=base.inertia, d_x=base.d_x, d_y=base.d_y, straps=base.straps)
    pack = PackModel.linear(mp, k=k, zeta=zeta, K0=base.K0, **geo, **nonlinear)
    return run_batch(frames, cfg.with_pack(pack), pack_cycle=True)


def _check_row(row, res, cycle, mp, k, zeta, K0):
    i0, i1 = cycle
    w = slice(i0, i1 + 1)
    idr = res.id
    assert row["mee_mean_J"] == pytest.approx(float(np.mean(res.mee.total)), rel=1e-12)
    assert row["mee_cycle1_J"] == pytest.approx(float(res.mee.total[0]), rel=1e-12)
    for f, s in enumerate("rl"):
        assert row[f"peak_ground_Fy_{s}_N"] == pytest.approx(
            np.abs(idr.ground_force[w, f, 1]).max(), rel=1e-12)
        assert row[f"peak_ground_Fx_{s}_N"] == pytest.approx(
            np.abs(idr.ground_force[w, f, 0]).max(), rel=1e-12)
    for jn in ("hip", "knee", "ankle"):
        for s in "rl":
            j = idr.joint_names.index(f"{jn}_{s}")
            assert row[f"peak_{jn}_{s}_vertical_N"] == pytest.approx(
                np.abs(idr.joint_force[w, j, 1]).max(), rel=1e-12)
            assert row[f"peak_{jn}_{s}_shear_N"] == pytest.approx(
                np.abs(idr.joint_force[w, j, 0]).max(), rel=1e-12)
    if res.pack is None:
        assert row["loaded"] == 0 and math.isnan(row["k"]) and math.isnan(row["peak_pack_Fy_N"])
        return
    p = res.pack
    assert (row["k"], row["zeta"], row["pack_mass_kg"]) == (k, zeta, mp)
    assert row["K_N_per_m"] == pytest.approx(k * K0, rel=1e-12)
    assert row["c_N_s_per_m"] == pytest.approx(2 * zeta * math.sqrt(k * K0 * mp), rel=1e-12)
    assert row["pack_converged"] == 1
    # the pack result holds every frame (integrated through the trial from the steady cycle
    # i0..i1-1); the window is frames i0..i1 inclusive
    assert len(p) == len(res.t)
    Fy, Fx, M = p.wrench.force[w, 1], p.wrench.force[w, 0], p.wrench.moment[w]
    tw = res.t[w]
    for name, x, unit in (("pack_Fy", Fy, "N"), ("pack_Fx", Fx, "N"), ("pack_M", M, "Nm")):
        assert row[f"peak_{name}_{unit}"] == pytest.approx(np.abs(x).max(), rel=1e-12)
        assert row[f"range_{name}_{unit}"] == pytest.approx(np.ptp(x), rel=1e-12)
        # the cycle's time mean: trapezoid over the period, written out
        tm = np.sum(0.5 * (x[1:] + x[:-1]) * np.diff(tw)) / (tw[-1] - tw[0])
        assert row[f"mean_{name}_{unit}"] == pytest.approx(tm, rel=1e-9, abs=1e-9)
    for j, sup in enumerate(("shoulder", "hip")):
        assert row[f"peak_{sup}_normal_N"] == pytest.approx(
            np.abs(res.straps.normal[w, j]).max(), rel=1e-12)
        assert row[f"peak_{sup}_tangential_N"] == pytest.approx(
            np.abs(res.straps.tangential[w, j]).max(), rel=1e-12)
    assert row["peak_u_m"] == pytest.approx(np.abs(p.u[w]).max(), rel=1e-12)
    assert row["peak_u_rel_m"] == pytest.approx(np.abs(p.u_rel[w]).max(), rel=1e-12)
    assert row["range_u_rel_m"] == pytest.approx(np.ptp(p.u_rel[w]), rel=1e-12)


def test_csv_rows_equal_direct_run_batch(trial, tmp_path):
    frames, cfg, base, _ = trial
    out = tmp_path / "sw"
    rc = main(["sweep", "--bag", str(BAG), "--k", "0.5,1.0", "--zeta", "0.1,0.4",
               "--pack-mass", "12", "--history", "0.5:0.4,0.3:0.2", "--workers", "1",
               "--output", str(out)])
    assert rc == 0
    rows = tables.read_csv(out / "sweep.csv")
    # unloaded + 2 x 2 grid + one history set off the grid (0.5:0.4 is on it)
    assert [r["label"] for r in rows] == ["unloaded", "k0.5_z0.1", "k0.5_z0.4", "k1_z0.1",
                                         "k1_z0.4", "k0.3_z0.2"]
    assert [r["role"] for r in rows] == ["unloaded"] + ["grid"] * 4 + ["history"]
    cycle = None
    for row in rows[1:]:
        k, z = row["k"], row["zeta"]
        res = _direct(frames, cfg, base, k, z, 12.0)
        cycle = res.pack.cycle
        _check_row(row, res, cycle, 12.0, k, z, base.K0)
    res0 = _direct(frames, cfg, base, None, None, 0.0)
    _check_row(rows[0], res0, cycle, 0.0, None, None, base.K0)
    # the histories: every frame of the trial, equal to the direct run's time series
    assert sorted(p.name for p in out.glob("history_*.csv")) == [
        "history_k0.3_z0.2.csv", "history_k0.5_z0.4.csv", "history_unloaded.csv"]
    h = tables.read_history(out / "history_k0.5_z0.4.csv")
    res = _direct(frames, cfg, base, 0.5, 0.4, 12.0)
    i0, i1 = res.pack.cycle
    assert len(h["t_s"]) == len(frames)
    np.testing.assert_allclose(h["t_s"], res.t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(h["ground_Fy_r_N"], res.id.ground_force[:, 0, 1], rtol=1e-12)
    np.testing.assert_allclose(h["knee_l_shear_N"],
                               res.id.joint_force[:, res.id.joint("knee_l"), 0], rtol=1e-12)
    L = i1 - i0
    np.testing.assert_allclose(h["pack_Fy_N"], res.pack.wrench.force[:, 1], rtol=1e-12)
    np.testing.assert_allclose(h["u_rel_m"], res.pack.u_rel, rtol=1e-12)
    assert h["cycle_pct"][i0] == 0.0 and h["cycle_pct"][i1] == pytest.approx(100.0)
    assert h["in_cycle"].sum() == L + 1
    hu = tables.read_history(out / "history_unloaded.csv")
    assert np.isnan(hu["pack_Fy_N"]).all()
    np.testing.assert_allclose(hu["hip_r_vertical_N"],
                               res0.id.joint_force[:, res0.id.joint("hip_r"), 1], rtol=1e-12)


def test_nonlinear_row_equals_direct_run(trial, tmp_path):
    frames, cfg, base, _ = trial
    out = tmp_path / "nl"
    assert main(["sweep", "--bag", str(BAG), "--k", "0.8", "--zeta", "0.3", "--history", "none",
                 "--nonlinear", "a3=2e5,b2=40", "--output", str(out)]) == 0
    rows = tables.read_csv(out / "sweep.csv")
    assert rows[1]["nonlinear"] == "a3=200000;b2=40"
    res = _direct(frames, cfg, base, 0.8, 0.3, 10.0, a3=2e5, b2=40.0)
    _check_row(rows[1], res, res.pack.cycle, 10.0, 0.8, 0.3, base.K0)
    # and the nonlinear terms matter (not silently dropped)
    lin = _direct(frames, cfg, base, 0.8, 0.3, 10.0)
    assert abs(np.abs(lin.pack.u_rel).max() - rows[1]["peak_u_rel_m"]) > 1e-4


def test_parallel_equals_serial(trial):
    frames, cfg, base, _ = trial
    sets = sweep.parameter_grid((0.3, 0.9), (0.2, 0.5), base=base)
    prep = sweep.prepare_trial(frames, cfg)
    serial = sweep.run_sweep(prep, sets, base, history=["k0.3_z0.2"], workers=1)
    par = sweep.run_sweep(prep, sets, base, history=["k0.3_z0.2"], workers=2)
    assert par.workers == 2 and serial.workers == 1
    for a, b in zip(serial.rows, par.rows):
        assert a.keys() == b.keys()
        for key in a:
            va, vb = a[key], b[key]
            assert (va == vb) or (isinstance(va, float) and math.isnan(va) and math.isnan(vb)), key
    for col, x in serial.histories["k0.3_z0.2"].items():
        np.testing.assert_array_equal(x, par.histories["k0.3_z0.2"][col])


def test_paper_identities_same_kinematics(trial):
    """Mean vertical pack force = pack weight; loaded - unloaded ground force = the pack's load
    on the trunk at every frame, and the r + l hip/knee/ankle forces change by the same amount
    (whole-body balance, eq. 3a, with identical kinematics)."""
    frames, cfg, base, _ = trial
    prep = sweep.prepare_trial(frames, cfg)
    un = sweep.evaluate(prep, None)
    for k, z, mp in ((0.2, 0.15, 10.0), (1.0, 0.05, 10.0), (0.6, 0.6, 20.0)):
        spec = sweep.SuspensionSet(k, z, mp)
        res = sweep.evaluate(prep, spec.pack_model(base))
        row = sweep.summary_row(prep, res, spec)
        W = mp * G
        assert row["mean_pack_Fy_N"] == pytest.approx(-W, rel=5e-3)
        assert abs(row["mean_pack_Fx_N"]) < 0.02 * W
        F = res.pack.wrench.force[res.pack_rows]
        np.testing.assert_allclose(res.id.total_ground_force - un.id.total_ground_force, -F,
                                   atol=1e-9 * W)
        for jn in ("hip", "knee", "ankle"):
            js = [res.id.joint(f"{jn}_{s}") for s in "rl"]
            d = (res.id.joint_force[:, js].sum(axis=1) - un.id.joint_force[:, js].sum(axis=1))
            np.testing.assert_allclose(d, F, atol=1e-9 * W)
            # so on average over the cycle the legs carry the pack weight more (compressive)
            assert row[f"mean_joint_Fy_{jn}_N"] - sweep.summary_row(
                prep, un, sweep.SuspensionSet(None, None, 0.0, (), "unloaded"))[
                f"mean_joint_Fy_{jn}_N"] == pytest.approx(-W, rel=5e-3)
        assert row["mean_ground_Fy_N"] - sweep.summary_row(
            prep, un, sweep.SuspensionSet(None, None, 0.0, (), "unloaded"))[
            "mean_ground_Fy_N"] == pytest.approx(W, rel=5e-3)


@pytest.mark.parametrize("corrupt", [False, True])
def test_evaluate_equals_run_batch_everything(trial, corrupt):
    """The prepared (shared-kinematics) evaluation is run_batch to the last bit, also on frames
    with a marker jump (which run_batch's jump screening turns into a filled gap)."""
    import dataclasses
    frames, cfg, base, _ = trial
    if corrupt:
        dist = frames.distal.copy()
        dist[20, frames.index("forearm_r"), 0] += 0.4        # a 0.4 m jump of one endpoint
        frames = dataclasses.replace(frames, distal=dist)
    prep = sweep.prepare_trial(frames, cfg)
    pack = sweep.SuspensionSet(0.7, 0.05, 10.0).pack_model(base)
    a = sweep.evaluate(prep, pack)
    b = run_batch(frames, cfg.with_pack(pack), pack_cycle=True)
    np.testing.assert_array_equal(a.states.com_acc, b.states.com_acc)
    if corrupt:   # the jump was screened out (else the two could agree on garbage)
        clean = run_batch(trial[0], cfg.with_pack(pack), pack_cycle=True)
        j = frames.index("forearm_r")
        assert np.abs(b.states.distal[20, j] - clean.states.distal[20, j]).max() < 0.05
    for key in ("ground_force", "joint_force", "joint_moment", "joint_power"):
        np.testing.assert_array_equal(getattr(a.id, key), getattr(b.id, key))
    np.testing.assert_array_equal(a.mee.total, b.mee.total)
    np.testing.assert_array_equal(a.pack.u, b.pack.u)
    np.testing.assert_array_equal(a.straps.normal, b.straps.normal)


def test_grid_sets_and_validation():
    sets = sweep.parameter_grid((0.2, 0.4), (0.1,), history=((0.4, 0.1), (0.7, 0.05)))
    assert [s.label for s in sets] == ["unloaded", "k0.2_z0.1", "k0.4_z0.1", "k0.7_z0.05"]
    assert [s.role for s in sets] == ["unloaded", "grid", "grid", "history"]
    with pytest.raises(ConfigError, match="twice"):
        sweep.parameter_grid((0.2, 0.2), (0.1,))
    with pytest.raises(ConfigError, match="k = 0"):
        sweep.parameter_grid((0.0,), (0.1,))
    with pytest.raises(ConfigError, match="zeta = -0.1"):
        sweep.parameter_grid((0.5,), (-0.1,))
    with pytest.raises(ConfigError, match="'d1'"):
        sweep_args.parse_nonlinear("d1=3")
    with pytest.raises(ConfigError, match="not a number"):
        sweep_args.parse_floats("0.2,x", "--k")
    assert sweep_args.parse_pairs("0.4:0.05, 1:0.1", "--history") == [(0.4, 0.05), (1.0, 0.1)]
    # an impossible nonlinear spring (quadratic softening without a cubic) fails before any work
    with pytest.raises(ConfigError, match="spring"):
        sweep.parameter_grid((0.5,), (0.1,), nonlinear={"a2": -1e4}, base=PackModel.default())


@pytest.mark.parametrize("argv, needle", [
    (["--k", "0,0.5"], "k = 0.0"),
    (["--k", "-1"], "k = -1.0"),
    (["--zeta", "-0.2"], "zeta = -0.2"),
    (["--zeta", "0.1,abc"], "'abc' is not a number"),
    (["--nonlinear", "q2=4"], "'q2': unknown"),
    (["--nonlinear", "a2"], "not KEY=VALUE"),
    (["--history", "0.4-0.05"], "not K:ZETA"),
    (["--pack-mass", "0"], "pack mass = 0.0"),
    (["--K0", "-5"], "K0 = -5.0"),
    (["--workers", "0"], "--workers"),
    (["--bag", "/nonexistent/bag_folder"], "no such bag"),
])
def test_bad_arguments_exit_2(argv, needle, tmp_path, capsys):
    base = ["sweep", "--bag", str(BAG), "--output", str(tmp_path / "o")]
    if "--bag" in argv:
        base = ["sweep", "--output", str(tmp_path / "o")]
    rc = main(base + argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1, err
    assert err.startswith("loadcarriage sweep: error:") and needle in err, err
    assert not (tmp_path / "o" / "sweep.csv").exists()


@pytest.mark.parametrize("argv", [["--help"], ["sweep", "--help"], ["figures", "--help"],
                                  ["report", "--help"]])
def test_help_renders(argv, capsys):
    """argparse %-expands help strings: a stray '%' in a HELP crashes `loadcarriage --help`."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "sweep" in out or "--k" in out or "--sweep" in out or "--bag" in out


@pytest.mark.parametrize("position", ["loaded", "unloaded"])
def test_rows_say_where_the_pack_sat(trial, position):
    """sag_m = m_p g / K; pack_position_m = the cycle mean of the pack COM's position along the
    trunk axis. Loaded convention (the sweep's default): the loaded pack's mean position stays
    at d_y for every stiffness (the mean suspension force carries the weight, so the mean
    u_rel is ~0); unloaded convention: it hangs m_p g / K below d_y, 0.31 m at k = 20 %."""
    from dataclasses import replace
    frames, cfg, base, _ = trial
    base = replace(base, position=position)
    prep = sweep.prepare_trial(frames, cfg)
    for k in (0.2, 1.0):
        spec = sweep.SuspensionSet(k, 0.3, 10.0)
        res = sweep.evaluate(prep, spec.pack_model(base))
        row = sweep.summary_row(prep, res, spec)
        sag = 10.0 * G / (k * base.K0)
        assert row["sag_m"] == pytest.approx(sag, rel=1e-12)
        assert row["position_convention"] == position
        w = prep.window
        t, pos = res.t[w], res.pack.position[w]
        tm = np.sum(0.5 * (pos[1:] + pos[:-1]) * np.diff(t)) / (t[-1] - t[0])
        assert row["pack_position_m"] == pytest.approx(tm, rel=1e-12)
        want = base.d_y if position == "loaded" else base.d_y - sag
        assert row["pack_position_m"] == pytest.approx(want, abs=0.005)
        assert row["frames_out_of_travel"] == int(np.count_nonzero(np.abs(res.pack.u_rel[w]) > base.travel))
        assert row["frames_tensile"] == int(np.count_nonzero(res.pack.F_yp[w] < 0))


def test_end_stop_options_reach_the_sets(trial, tmp_path):
    """--travel / --stop-stiffness: the resonant k = 70 %, zeta = 5 % set leaves a 40 mm travel;
    with a stiff stop its slide stays nearer the travel and the rows say so."""
    rc = main(["sweep", "--bag", str(BAG), "--k", "0.7", "--zeta", "0.05", "--history", "none",
               "--travel", "0.04", "--output", str(tmp_path / "free")])
    assert rc == 0
    rc = main(["sweep", "--bag", str(BAG), "--k", "0.7", "--zeta", "0.05", "--history", "none",
               "--travel", "0.04", "--stop-stiffness", "2e7", "--output", str(tmp_path / "stop")])
    assert rc == 0
    free = tables.read_csv(tmp_path / "free" / "sweep.csv")[1]
    stop = tables.read_csv(tmp_path / "stop" / "sweep.csv")[1]
    assert free["travel_m"] == stop["travel_m"] == 0.04
    assert free["frames_out_of_travel"] > 0
    assert stop["peak_u_rel_m"] < free["peak_u_rel_m"]
    rc = main(["sweep", "--bag", str(BAG), "--k", "0.7", "--zeta", "0.05", "--history", "none",
               "--stop-stiffness", "-1", "--output", str(tmp_path / "bad")])
    assert rc == 2
