"""The suspension optimiser (loadcarriage_ros/optimize.py, `loadcarriage optimize`).

* on the bundled trial, in the paper's grid box, the optimum is at least as good as the best
  feasible point of the paper's grid and its constraints hold when the optimum's pack is
  evaluated again (fresh, through the sweep's kernel);
* on a base-excited linear oscillator (a pack on a trunk moving sinusoidally up and down) the
  same optimiser code finds the closed-form constrained optimum of the transmitted force within
  1 %; the simulated metrics equal the analytic transmissibility first (so the harness is right);
* the Pareto front is non-dominated against every feasible point evaluated;
* the written pack.yaml loads with PackModel.from_yaml to the optimum's suspension; user errors
  exit 2 with one line.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from loadcarriage_ros.studies import optimize as O
from loadcarriage_ros.studies import sweep
from loadcarriage_ros.core.errors import ConfigError
from loadcarriage_ros.core.pack import G, PackModel, TrunkMotion, simulate_pack

REPO = Path(__file__).resolve().parents[1]
BAG = REPO / "bags" / "gait2354_walk1"


@pytest.fixture(scope="module")
def trial():
    frames, cfg, base, mass = sweep.load_inputs(BAG)
    prep = sweep.prepare_trial(frames, cfg)
    return prep, base


# ----------------------------------------------------------------------------- paper grid
def test_optimum_beats_the_paper_grid_and_meets_its_constraints(trial):
    prep, base = trial
    ev = O.TrialEvaluator(prep, base, 10.0)
    space = O.DesignSpace.parse("k=0.2:1,zeta=0.15:0.6")
    cons = O.Constraints(travel_max=0.040, no_tensile=True)
    res = O.optimize_design(ev, space, O.Objective.parse("knee_peak"), cons, popsize=8,
                            maxiter=20, seed=1)
    best = res.result.best
    assert best is not None
    # the grid really is the paper's 20 points, and the travel limit excludes some of them
    assert len(res.grid) == len(sweep.PAPER_K) * len(sweep.PAPER_ZETA)
    assert 0 < sum(p.feasible for p in res.grid) < len(res.grid)
    gb = res.grid_best
    assert gb is not None and gb.feasible
    obj = res.problem.objective
    # the search alone (grid points are not part of its candidates) is at least as good
    assert obj(best.metrics) <= obj(gb.metrics) + 1e-9
    # constraints hold at the optimum, re-evaluated from scratch by the sweep's kernel
    params = space.params(best.x)
    m = ev(params)
    assert m["travel"] <= 0.040 + 1e-12
    assert m["tensile"] <= 0.0
    assert m["converged"] == 1.0
    assert m["knee_peak"] == pytest.approx(best.metrics["knee_peak"], rel=1e-12)
    # and the optimum's tidy row is the sweep's row for that pack (same kernel, same numbers)
    pack = ev.pack(params)
    assert pack.k == pytest.approx(params["k"], rel=1e-12)
    assert pack.zeta == pytest.approx(params["zeta"], rel=1e-12)
    row = res.rows["optimum"]
    direct = sweep.summary_row(prep, sweep.evaluate(prep, pack),
                               sweep.SuspensionSet(params["k"], params["zeta"], 10.0))
    for c in ("peak_knee_r_vertical_N", "peak_knee_l_vertical_N", "mee_mean_J", "peak_u_rel_m"):
        assert row[c] == pytest.approx(direct[c], rel=1e-12)
    assert max(row["peak_knee_r_vertical_N"], row["peak_knee_l_vertical_N"]) >= m["knee_peak"] - 1e-9
    # sensitivity: one row per variable, the optimum itself is a local minimum among the
    # feasible neighbours
    assert [s["parameter"] for s in res.sensitivity] == ["k", "zeta"]
    for s in res.sensitivity:
        for side in ("minus", "plus"):
            if s[f"{side}_feasible"]:
                assert s[f"{side}_f"] >= obj(best.metrics) - 1e-9


def test_weighted_objective_is_normalised_at_the_reference(trial):
    prep, base = trial
    ev = O.TrialEvaluator(prep, base, 10.0)
    space = O.DesignSpace.parse("k=0.2:1,zeta=0.15:0.6")
    ref = {"k": 1.0, "zeta": 0.3}
    pb = O.Problem(space, ev, O.Objective.parse("strap_peak=1,mee=2"), ref_params=ref)
    m_ref = ev(ref)
    assert pb.objective(m_ref) == pytest.approx(3.0, rel=1e-12)
    m = ev({"k": 0.4, "zeta": 0.2})
    assert pb.objective(m) == pytest.approx(m["strap_peak"] / m_ref["strap_peak"]
                                            + 2 * m["mee"] / m_ref["mee"], rel=1e-12)


def test_pack_metrics_read_the_steady_cycle_frames(trial):
    """travel, tensile and pack_fy_peak are taken over the analysis window's frames i0..i1:
    found here by TIME in the pack result (independently of its row mapping) and equal to the
    sweep row's columns for the same pack. The pack is integrated through every frame, so its
    rows are the trial's rows; reading them shifted by i0 (the old mapping) gives other frames."""
    prep, base = trial
    i0, i1 = prep.cycle
    assert i0 > 0                      # else a shift by i0 could not show
    t0, t1 = float(prep.states.t[i0]), float(prep.states.t[i1])
    ev = O.TrialEvaluator(prep, base, 10.0)
    differ = []
    for k, zeta in ((1.0, 0.3), (0.4, 0.15), (0.2, 0.6), (0.062, 0.27)):
        pack = ev.pack({"k": k, "zeta": zeta})
        res = sweep.evaluate(prep, pack)
        m = O.trial_metrics(prep, res)
        pr = res.pack
        sel = (pr.t >= t0 - 1e-9) & (pr.t <= t1 + 1e-9)
        assert np.count_nonzero(sel) == i1 - i0 + 1
        travel = float(np.max(np.abs(pr.u_rel[sel])))
        tensile = float(np.max(-pr.F_yp[sel]))
        fy = float(np.max(np.abs(pr.wrench.force[sel, 1])))
        assert m["travel"] == pytest.approx(travel, rel=1e-12)
        assert m["tensile"] == pytest.approx(tensile, rel=1e-12, abs=1e-12)
        assert m["pack_fy_peak"] == pytest.approx(fy, rel=1e-12)
        row = sweep.summary_row(prep, res, sweep.SuspensionSet(k, zeta, 10.0))
        assert m["travel"] == pytest.approx(row["peak_u_rel_m"], rel=1e-12)
        assert m["pack_fy_peak"] == pytest.approx(row["peak_pack_Fy_N"], rel=1e-12)
        assert (m["tensile"] > 0) == (row["frames_tensile"] > 0)
        # the shifted reading (rows i0 too early: a period of the lead-in) is another number
        shifted = O.pack_metrics(pr, np.flatnonzero(sel) - i0, pack)
        differ += [abs(shifted[q] - m[q]) > 1e-6 * abs(m[q]) for q in ("travel", "tensile",
                                                                       "pack_fy_peak")]
    assert any(differ)                 # so the checks above can fail


# ----------------------------------------------------------------------------- analytic oscillator
M_P, K0 = 10.0, 1600.0
F_DRIVE, Y_AMP = 2.0, 0.02          # trunk moves up and down 20 mm at 2 Hz
N_PER_PERIOD = 120


class Oscillator:
    """A pack on an upright trunk (theta = pi/2, no rotation) whose COM moves y = Y sin(w t):
    eq. (8) is then m u'' + b1 u' + K u = -m (y'' + g), a base-excited linear oscillator with
    relative motion u - u_static. Metrics through optimize.pack_metrics, the same code as on a
    trial; ``__call__`` is the evaluator the optimiser drives."""

    def __init__(self):
        w = 2 * math.pi * F_DRIVE
        T = 1.0 / F_DRIVE
        t = np.arange(N_PER_PERIOD + 1) * T / N_PER_PERIOD
        z = np.zeros_like(t)
        self.trunk = TrunkMotion(t=t, ax=z, ay=-Y_AMP * w * w * np.sin(w * t),
                                 theta=np.full_like(t, math.pi / 2), omega=z, alpha=z)
        self.base = PackModel.linear(M_P, k=1.0, zeta=0.3, K0=K0)

    def pack(self, params):
        return O.design_pack(self.base, params, M_P)

    def __call__(self, params):
        pk = self.pack(params)
        res = simulate_pack(self.trunk, pk, substeps=4, cycle=(0, N_PER_PERIOD), tol=1e-9,
                            max_cycles=400)
        return O.pack_metrics(res, np.arange(len(res)), pk)


def analytic(k, zeta):
    """Steady state of the base-excited oscillator: relative amplitude Z = Y r^2 / D and
    transmitted force amplitude m w^2 Y sqrt(1 + (2 zeta r)^2) / D, D = sqrt((1 - r^2)^2 +
    (2 zeta r)^2), r = w / w_n (e.g. Rao, Mechanical Vibrations, base excitation)."""
    w = 2 * math.pi * F_DRIVE
    wn = math.sqrt(k * K0 / M_P)
    r = w / wn
    D = math.sqrt((1 - r * r) ** 2 + (2 * zeta * r) ** 2)
    return {"travel": Y_AMP * r * r / D,
            "pack_fy_peak": M_P * G + M_P * w * w * Y_AMP * math.sqrt(1 + (2 * zeta * r) ** 2) / D}


def test_oscillator_metrics_match_the_analytic_transmissibility():
    osc = Oscillator()
    for k, z in ((0.2, 0.4), (0.6, 0.1), (1.5, 0.3)):
        m = osc({"k": k, "zeta": z})
        a = analytic(k, z)
        assert m["converged"] == 1.0
        assert m["travel"] == pytest.approx(a["travel"], rel=2e-3)
        assert m["pack_fy_peak"] == pytest.approx(a["pack_fy_peak"], rel=2e-3)


def test_optimiser_finds_the_analytic_constrained_optimum():
    # minimise the peak transmitted force with travel <= 1.1 Y and f_n >= 0.8 Hz: above
    # r = sqrt(2) the force falls with softer springs and less damping, so both constraints are
    # active: f_n = f_lo, and the least damping whose relative amplitude is Zmax
    f_lo, zmax = 0.8, 1.1 * Y_AMP
    k_star = M_P * (2 * math.pi * f_lo) ** 2 / K0
    r = F_DRIVE / f_lo
    zeta_star = math.sqrt((r ** 4 * Y_AMP ** 2 / zmax ** 2) - (1 - r * r) ** 2) / (2 * r)
    f_star = analytic(k_star, zeta_star)["pack_fy_peak"]
    # that this corner is the constrained optimum of the closed form: no feasible point of a
    # dense scan of the box is better
    K, Z = np.meshgrid(np.linspace(0.1, 2.0, 1500), np.linspace(0.02, 0.8, 1500), indexing="ij")
    w = 2 * math.pi * F_DRIVE
    rr = w / np.sqrt(K * K0 / M_P)
    D = np.sqrt((1 - rr ** 2) ** 2 + (2 * Z * rr) ** 2)
    force = M_P * G + M_P * w * w * Y_AMP * np.sqrt(1 + (2 * Z * rr) ** 2) / D
    ok = (Y_AMP * rr ** 2 / D <= zmax) & (np.sqrt(K * K0 / M_P) / (2 * math.pi) >= f_lo)
    assert analytic(0.7, 0.3)["pack_fy_peak"] == pytest.approx(
        (M_P * G + M_P * w * w * Y_AMP * np.sqrt(1 + (0.6 * w / np.sqrt(0.7 * K0 / M_P)) ** 2)
         / np.sqrt((1 - w * w / (0.7 * K0 / M_P)) ** 2 + (0.6 * w / np.sqrt(0.7 * K0 / M_P)) ** 2)))
    best = (float(np.min(force[ok])),)
    assert best[0] >= f_star - 1e-9

    osc = Oscillator()
    space = O.DesignSpace.parse("k=0.1:2,zeta=0.02:0.8")
    cons = O.Constraints(travel_max=zmax, fn_band=(f_lo, 3.0))
    pb = O.Problem(space, osc, O.Objective.parse("pack_fy_peak"), cons,
                   ref_params={"k": 1.0, "zeta": 0.3})
    res = O.search(pb, popsize=8, maxiter=40, seed=3)
    b = res.best
    assert b is not None and b.feasible
    assert b.x[0] == pytest.approx(k_star, rel=0.01)
    assert b.x[1] == pytest.approx(zeta_star, rel=0.01)
    assert b.metrics["pack_fy_peak"] == pytest.approx(f_star, rel=0.01)
    # the dynamic part alone (force minus the weight) within 1 % too: a stricter measure
    assert b.metrics["pack_fy_peak"] - M_P * G == pytest.approx(f_star - M_P * G, rel=0.01)
    assert res.n_eval > 0 and res.generations >= 1


# ----------------------------------------------------------------------------- Pareto
def test_non_dominated_filter_against_brute_force():
    rng = np.random.default_rng(5)
    F = rng.random((300, 2))
    F[10] = F[3]                                      # a duplicate
    idx = set(O.non_dominated(F).tolist())
    for i in range(len(F)):
        dominated = any(np.all(F[j] <= F[i]) and np.any(F[j] < F[i]) for j in range(len(F)))
        first = not any(np.all(F[j] == F[i]) for j in range(i))
        assert (i in idx) == (not dominated and first)


def test_pareto_front_is_non_dominated(trial):
    prep, base = trial
    ev = O.TrialEvaluator(prep, base, 10.0)
    space = O.DesignSpace.parse("k=0.1:2,zeta=0.05:0.8")
    pb = O.Problem(space, ev, O.Objective.parse("strap_peak"),
                   O.Constraints(travel_max=0.05, no_tensile=True))
    pr = O.pareto_front(pb, ("strap_peak", "mee"), n_weights=3, popsize=5, maxiter=8, seed=2,
                        polish_maxfev=40)
    assert len(pr.front) >= 3
    feas = [p for p in pb.points() if p.feasible]
    assert pr.n_feasible <= len(feas)
    F = np.array([[p.metrics["strap_peak"], p.metrics["mee"]] for p in feas])
    for p in pr.front:
        assert p.feasible
        f = np.array([p.metrics["strap_peak"], p.metrics["mee"]])
        assert not np.any(np.all(F <= f, axis=1) & np.any(F < f, axis=1))
    a1 = [p.metrics["strap_peak"] for p in pr.front]
    a2 = [p.metrics["mee"] for p in pr.front]
    assert a1 == sorted(a1) and a2 == sorted(a2, reverse=True)
    # the anchors are the ends of the front
    assert pr.front[0].metrics["strap_peak"] == pytest.approx(pr.anchors[0].metrics["strap_peak"])
    assert pr.front[-1].metrics["mee"] == pytest.approx(pr.anchors[1].metrics["mee"])


# ----------------------------------------------------------------------------- design points, files, CLI
def test_design_pack_conversions_and_refusals():
    base = PackModel.linear(10.0, k=1.0, zeta=0.3, K0=1600.0)
    p = O.design_pack(base, {"K": 800.0, "b1": 2 * 0.25 * math.sqrt(800.0 * 10.0)}, 10.0)
    assert p.a1 == pytest.approx(800.0) and p.zeta == pytest.approx(0.25)
    p = O.design_pack(base, {"k": 0.5, "zeta": 0.2, "a3": 1e4, "hip_share": 0.8}, 10.0)
    assert p.a3 == 1e4 and p.straps.hip_tangential_share == 0.8
    with pytest.raises(ConfigError):
        O.design_pack(base, {"k": 0.5, "b2": -100.0}, 10.0)      # a damper feeding energy in
    for bad in ("k=1:0.2", "k=0.2:1,K=100:200", "foo=1:2", "k=0.2", "zeta=-1:1"):
        with pytest.raises(ConfigError):
            O.DesignSpace.parse(bad)
    with pytest.raises(ConfigError):
        O.Objective.parse("travel")
    # a refused design is an infeasible point, never an exception inside the search
    space = O.DesignSpace.parse("k=0.2:1,b2=-200:0")
    osc = Oscillator()
    pb = O.Problem(space, osc, O.Objective.parse("pack_fy_peak"), ref_params={"k": 1.0, "b2": 0.0})
    pt = pb.point((0.5, -200.0))
    assert pt.metrics is None and not pt.feasible and "dissipate" in pt.error


def test_cli_writes_a_pack_run_can_load(tmp_path, capsys):
    from loadcarriage_ros.cli import main
    out = tmp_path / "opt"
    rc = main(["optimize", "--bag", str(BAG), "--objective", "strap_peak=1,mee=1",
               "--bounds", "k=0.2:1,zeta=0.15:0.6", "--max-travel", "0.05", "--no-tensile",
               "--fn-band", "0.5:2.5", "--popsize", "5", "--maxiter", "5", "--map-points", "5",
               "--output", str(out)])
    assert rc == 0
    doc = json.loads((out / "optimize.json").read_text())
    pk = PackModel.from_yaml(out / "pack.yaml")
    # the file is the optimum's pack, field for field (as `run --pack-config` reads it)
    assert O.pack_yaml_mismatch(out / "pack.yaml", O.design_pack(
        PackModel.default(), doc["optimum"]["params"], 10.0)) == []
    assert pk.a1 == pytest.approx(doc["optimum"]["pack"]["K_N_per_m"], rel=1e-12)
    assert pk.b1 == pytest.approx(doc["optimum"]["pack"]["b1_N_s_per_m"], rel=1e-12)
    assert pk.k == pytest.approx(doc["optimum"]["params"]["k"], rel=1e-12)
    assert 0.5 <= pk.natural_frequency <= 2.5
    assert doc["optimum"]["metrics"]["travel"] <= 0.05
    for f in ("optimize.md", "optimize.png"):
        assert (out / f).stat().st_size > 0
    assert "optimum" in capsys.readouterr().out
    # user errors: one line, exit 2
    rc = main(["optimize", "--bag", str(BAG), "--bounds", "k=1:0.5", "--output", str(out)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "--bounds" in err and "Traceback" not in err


def test_parallel_generations_give_the_serial_search(trial):
    prep, base = trial
    space = O.DesignSpace.parse("k=0.2:1,zeta=0.15:0.6")
    out = []
    for w in (1, 2):
        pb = O.Problem(space, O.TrialEvaluator(prep, base, 10.0), O.Objective.parse("mee"),
                       O.Constraints(travel_max=0.05), ref_params={"k": 1.0, "zeta": 0.3},
                       workers=w)
        try:
            r = O.search(pb, popsize=5, maxiter=4, seed=4, polish_maxfev=20)
        finally:
            pb.close()
        out.append((r.best.x, r.best.value, r.n_eval, r.history))
    assert out[0] == out[1]
