"""Suspension identification from load-carriage rig records (loadcarriage_ros/identify.py) and the
rig simulator (loadcarriage_ros/rig_sim.py).

Truths are the parameters the simulator ran (core/pack.py's own RK4 of eq. 8), analytic
steady-state solutions of the linear suspension, and the physics identity of the upright rig
(F_yp = m_p (a_p + g)); never numbers the identification produced itself.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from loadcarriage_ros.cli import main
from loadcarriage_ros.core.errors import DataError
from loadcarriage_ros.core.pack import (G, PackModel, TrunkMotion, simulate_pack,
                                        static_equilibrium)
from loadcarriage_ros.io.rig_csv import RigTest, read_rig_csv, read_rig_files, write_rig_csv
from loadcarriage_ros.studies.identify import (COND_MAX, FitRefused, NotSineTest, analyse_test,
                                               identify, parse_terms, predict_force)
from loadcarriage_ros.studies.identify.rig_sim import (RigTestSpec, mannequin_motion, parse_noise,
                                                       parse_sweep, parse_tests, simulate_rig)

LINEAR = PackModel.default()                      # 10 kg, a1 = 1600 N/m, zeta = 0.3
NONLINEAR = PackModel(mass=10.0, a1=1600.0, a3=1.5e6, b1=60.0, b2=150.0)   # hardening, quadratic damper
LIN_DESIGN = "f=1,A=0.02;f=1.5,A=0.02;f=2.5,A=0.01;f=3,A=0.01;f=4,A=0.005"
NL_DESIGN = ("f=1,A=0.02;f=1.5,A=0.01;f=1.5,A=0.025;f=2,A=0.01;f=2.5,A=0.005;f=2.5,A=0.015;"
             "f=3,A=0.01;f=4,A=0.005")
HOLDOUT = "f=2,A=0.015"                            # not in either design


def as_tests(recs, disp=True, clean=False):
    """RigTest objects from simulator records (noisy channels, or the clean ones)."""
    out = []
    for r in recs:
        c = r.clean if clean else {k: getattr(r, k) for k in ("acc_mannequin", "acc_pack",
                                                                "force_load_cell", "disp_rel")}
        out.append(RigTest(name=r.name, source="sim", t=r.t, acc_mannequin=c["acc_mannequin"],
                           acc_pack=c["acc_pack"], force_load_cell=c["force_load_cell"],
                           disp_rel=c["disp_rel"] if disp else None))
    return out


def holdout_error(model_id: PackModel, truth: PackModel, spec: RigTestSpec) -> float:
    """RMS of (identified - true) simulated pack force on a held-back test, as a fraction of the
    true dynamic force RMS (about its mean); both driven by the same clean mannequin motion."""
    rec = simulate_rig(truth, [spec], noise={"acc": 0, "force": 0, "disp": 0})[0]
    test = as_tests([rec], clean=True)[0]
    _, F_id, _ = predict_force(model_id, test)
    F_true = rec.clean["F_yp"]
    dyn = F_true - F_true.mean()
    return float(np.sqrt(np.mean((F_id - F_true) ** 2)) / np.sqrt(np.mean(dyn ** 2)))


def check_recovered(ident, truth: PackModel, rel_sigma: dict[str, float]):
    for tm in ident.terms:
        true = getattr(truth, tm)
        est, sig = ident.coef[tm], ident.sigma[tm]
        assert sig > 0
        assert abs(est - true) < 3 * sig, f"{tm}: {est} vs truth {true} (sigma {sig})"
        assert sig < rel_sigma[tm], f"{tm}: sigma {sig} not below {rel_sigma[tm]}"


# --------------------------------------------------------------------------- simulator physics
def test_mannequin_motion_derivatives_are_consistent():
    t = np.linspace(0, 8, 8001)
    for spec in (RigTestSpec("sine", 1.5, 0.02, 8), parse_sweep("0.5:4:8", 0.01),
                 RigTestSpec("step", 1.0, 0.02, 8)):
        y, v, a = mannequin_motion(spec, t)
        dt = t[1] - t[0]
        # integrals (trapezoid) of a and v give v and y: the derivatives are those of y
        vi = np.concatenate([[0.0], np.cumsum(0.5 * (a[1:] + a[:-1]) * dt)])
        yi = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * dt)])
        assert np.allclose(vi, v, atol=1e-3 * np.abs(v).max())
        assert np.allclose(yi, y, atol=1e-3 * np.abs(y).max())
        assert abs(y[0]) < 1e-12 and abs(v[0]) < 1e-12       # starts at rest


def test_rig_sim_matches_linear_steady_state_and_newton():
    """Linear pack, steady sine: relative motion amplitude equals the analytic
    |U/Y| = w^2 m / |K - w^2 m + j w b1| (eq. 8 upright), and F_yp = m_p (a_p + g)."""
    f, A = 1.7, 0.01
    rec = simulate_rig(LINEAR, [RigTestSpec("sine", f, A, 20.0)], noise={"acc": 0, "force": 0, "disp": 0})[0]
    w = 2 * math.pi * f
    m = LINEAR.mass
    ratio = w * w * m / abs(LINEAR.a1 - w * w * m + 1j * w * LINEAR.b1)
    sel = rec.t > 10.0
    u = rec.clean["u"][sel]
    amp = 0.5 * (u.max() - u.min())
    assert amp == pytest.approx(ratio * A, rel=2e-3)
    assert np.mean(u) == pytest.approx(static_equilibrium(LINEAR), abs=1e-5)
    assert np.allclose(rec.clean["F_yp"], m * (rec.clean["acc_pack"] + G), atol=1e-6)
    F_lc = (40.0 + m) * G + 40.0 * rec.clean["acc_mannequin"] + m * rec.clean["acc_pack"]
    assert np.allclose(rec.force_load_cell, F_lc)


def test_rig_sim_noise_levels():
    nz = parse_noise("acc=0.1,force=3")
    assert nz["disp"] == 0.0005
    rec = simulate_rig(LINEAR, parse_tests("f=2,A=0.01"), noise=nz, seed=3)[0]
    assert np.std(rec.acc_pack - rec.clean["acc_pack"]) == pytest.approx(0.1, rel=0.1)
    assert np.std(rec.force_load_cell - rec.clean["force_load_cell"]) == pytest.approx(3, rel=0.1)
    assert np.std(rec.disp_rel - rec.clean["disp_rel"]) == pytest.approx(5e-4, rel=0.1)


# --------------------------------------------------------------------------- identification
def test_noise_free_linear_fit_is_exact():
    recs = simulate_rig(LINEAR, parse_tests(LIN_DESIGN), noise={"acc": 0, "force": 0, "disp": 0})
    ident = identify(as_tests(recs, disp=False), LINEAR.mass, "linear")
    assert ident.coef["a1"] == pytest.approx(LINEAR.a1, rel=1e-4)
    assert ident.coef["b1"] == pytest.approx(LINEAR.b1, rel=1e-4)
    assert abs(ident.coef["c1"]) < 1e-3
    for q in ident.tests:   # per-test harmonic analysis: dynamic stiffness and damping of the fundamental
        assert q.k_dynamic == pytest.approx(LINEAR.a1, rel=1e-4)
        assert q.c_equivalent == pytest.approx(LINEAR.b1, rel=1e-4)


@pytest.mark.parametrize("seed,disp", [(0, False), (1, True), (2, False)])
def test_linear_round_trip(seed, disp):
    recs = simulate_rig(LINEAR, parse_tests(LIN_DESIGN), seed=seed, displacement=disp)
    ident = identify(as_tests(recs, disp=disp), LINEAR.mass, "linear")
    check_recovered(ident, LINEAR, {"a1": 0.01 * LINEAR.a1, "b1": 0.01 * LINEAR.b1, "c1": 0.05})
    L = ident.linear
    assert abs(L["zeta"] - LINEAR.zeta) < 3 * L["zeta_sigma"] and L["zeta_sigma"] < 0.003
    assert abs(L["f_n"] - LINEAR.natural_frequency) < 3 * L["f_n_sigma"] and L["f_n_sigma"] < 0.01
    assert 0.5 < ident.chi2 < 2.0            # residuals at the channels' noise level
    lc = ident.load_cell                      # load cell: masses of the rig model
    assert abs(lc["mannequin_mass"] - 40.0) < 3 * lc["mannequin_mass_sigma"] + 1e-9
    assert abs(lc["pack_mass"] - LINEAR.mass) < 3 * lc["pack_mass_sigma"] + 1e-9
    model = ident.pack_model()
    assert holdout_error(model, LINEAR, parse_tests(HOLDOUT)[0]) < 0.02
    assert holdout_error(model, LINEAR, parse_sweep("0.5:5:20", 0.01)) < 0.02


def test_nonlinear_round_trip():
    recs = simulate_rig(NONLINEAR, parse_tests(NL_DESIGN), seed=5, displacement=False)
    tests = as_tests(recs, disp=False)
    ident = identify(tests, NONLINEAR.mass, "a1,a3,b1,b2")
    check_recovered(ident, NONLINEAR, {"a1": 0.08 * 1600, "a3": 0.03 * 1.5e6, "b1": 0.02 * 60,
                                       "b2": 0.03 * 150})
    model = ident.pack_model()
    assert holdout_error(model, NONLINEAR, parse_tests(HOLDOUT)[0]) < 0.02
    assert holdout_error(model, NONLINEAR, parse_sweep("0.5:5:20", 0.01)) < 0.02
    # a linear fit cannot explain these data: chi^2 far above 1, and it is said
    lin = identify(tests, NONLINEAR.mass, "linear")
    assert lin.chi2 > 10 and any("chi^2" in n for n in lin.notes)
    # the full cubic (nine terms) on the same data still brackets every true coefficient
    cub = identify(tests, NONLINEAR.mass, "cubic")
    for tm in cub.terms:
        assert abs(cub.coef[tm] - getattr(NONLINEAR, tm)) < 3 * cub.sigma[tm], tm
    assert cub.sigma["a3"] < 0.05 * 1.5e6 and cub.sigma["b2"] < 0.1 * 150


def test_accelerometer_offsets_do_no_harm():
    """Offsets (< 0.5 m/s^2) on both accelerometers carry no information on the suspension: the
    nonlinear fit still brackets the truth and is unchanged by them."""
    recs = simulate_rig(NONLINEAR, parse_tests(NL_DESIGN), seed=11, displacement=False)
    tests = as_tests(recs, disp=False)
    ref = identify(tests, 10.0, "a1,a3,b1,b2")
    for t in tests:
        t.acc_pack = t.acc_pack + 0.3
        t.acc_mannequin = t.acc_mannequin - 0.2
    off = identify(tests, 10.0, "a1,a3,b1,b2")
    check_recovered(off, NONLINEAR, {"a1": 0.08 * 1600, "a3": 0.03 * 1.5e6, "b1": 0.02 * 60,
                                     "b2": 0.03 * 150})
    for tm in off.terms:
        assert off.coef[tm] == pytest.approx(ref.coef[tm], rel=1e-6)


def test_load_cell_flags_a_wrong_pack_mass():
    recs = simulate_rig(LINEAR, parse_tests(LIN_DESIGN), seed=12)
    right = identify(as_tests(recs), 10.0, "linear")
    assert not any("load cell" in n for n in right.notes)
    wrong = identify(as_tests(recs), 12.0, "linear")
    assert any("load cell disagrees with --pack-mass 12" in n for n in wrong.notes)
    assert abs(wrong.load_cell["pack_mass"] - 10.0) < 3 * wrong.load_cell["pack_mass_sigma"]


# --------------------------------------------------------------------------- refusals
def test_refuses_cubic_with_one_frequency():
    recs = simulate_rig(LINEAR, parse_tests("f=2,A=0.005;f=2,A=0.01;f=2,A=0.02"), seed=1)
    tests = as_tests(recs)
    with pytest.raises(FitRefused, match="one frequency"):
        identify(tests, 10.0, "cubic")
    with pytest.raises(FitRefused, match="one frequency"):
        identify(tests, 10.0, "linear")          # a1 and c1: K - w^2 M at one w
    ident = identify(tests, 10.0, "a1,b1")     # stiffness and damping alone: one frequency suffices
    check_recovered(ident, LINEAR, {"a1": 0.01 * LINEAR.a1, "b1": 0.01 * LINEAR.b1})
    with pytest.raises(FitRefused, match="amplitude levels"):
        identify(tests[:2], 10.0, "a1,a2,a3,b1")


def test_refuses_ill_conditioned_design():
    """Three tests close in frequency (2 clusters) and amplitude (3 levels) pass the counting
    rules but cannot separate nine terms: the condition number exceeds COND_MAX."""
    recs = simulate_rig(LINEAR, parse_tests("f=2,A=0.01;f=2.03,A=0.012;f=2.06,A=0.0144"), seed=2)
    tests = as_tests(recs, disp=False)
    with pytest.raises(FitRefused, match="condition number"):
        identify(tests, 10.0, "cubic")
    ok = identify(tests, 10.0, "linear")
    assert ok.cond < COND_MAX


def test_invalid_fitted_pack_is_refused_with_the_estimates():
    import dataclasses
    from loadcarriage_ros.studies.identify import build_pack
    recs = simulate_rig(LINEAR, parse_tests(LIN_DESIGN), seed=0)
    ident = identify(as_tests(recs), 10.0, "a1,b1,b3")
    assert abs(ident.coef["b3"]) < 3 * ident.sigma["b3"]         # truth 0
    bad = dataclasses.replace(ident, coef={**ident.coef, "b3": -abs(ident.sigma["b3"])})
    with pytest.raises(FitRefused, match=r"damper must dissipate.*consistent with zero.*b3"):
        build_pack(bad)


def test_parse_terms():
    assert parse_terms("linear") == ("a1", "b1", "c1")
    assert parse_terms("b2,a1") == ("a1", "b2")
    assert len(parse_terms("cubic")) == 9
    for bad in ("a4", "b1,c1", "a1,a1", ""):
        with pytest.raises(Exception):
            parse_terms(bad)


def test_sweep_is_not_harmonic():
    rec = simulate_rig(LINEAR, [parse_sweep("0.5:5:20", 0.01)])
    with pytest.raises(NotSineTest, match="not a steady sine"):
        analyse_test(as_tests(rec)[0], 10.0)


# --------------------------------------------------------------------------- files and CLI
@pytest.fixture(scope="module")
def rig_csv(tmp_path_factory):
    d = tmp_path_factory.mktemp("rig")
    recs = simulate_rig(LINEAR, parse_tests(LIN_DESIGN) + parse_tests(HOLDOUT), seed=4)
    return write_rig_csv(d / "rig.csv", recs, header="test rig"), recs


def test_csv_round_trip(rig_csv):
    path, recs = rig_csv
    tests = read_rig_csv(path)
    assert [t.name for t in tests] == [r.name for r in recs]
    for t, r in zip(tests, recs):
        assert np.allclose(t.t, r.t) and np.allclose(t.acc_pack, r.acc_pack, rtol=1e-6, atol=1e-6)
        assert np.allclose(t.disp_rel, r.disp_rel, rtol=1e-6, atol=1e-9)


def test_cli_simulate_identify_and_use_the_pack(tmp_path, capsys):
    rig = tmp_path / "rig.csv"
    assert main(["rig-sim", "--tests", LIN_DESIGN + ";" + HOLDOUT, "--step", "0.02",
                 "--output", str(rig)]) == 0
    out = tmp_path / "pack_identified.yaml"
    assert main(["identify", "--rig", str(rig), "--pack-mass", "10", "--terms", "linear",
                 "--holdout", "6", "--output", str(out), "--json", str(tmp_path / "id.json")]) == 0
    text = capsys.readouterr().out
    assert "a1 =" in text and "+-" in text and "R2" in text and "check on test 6" in text
    assert "check on test 7 (non-sine)" in text           # the step: a check, not fitted
    model = PackModel.from_yaml(out)
    assert model.mass == 10.0 and model.d_x == LINEAR.d_x and model.inertia == LINEAR.inertia
    import json
    doc = json.loads((tmp_path / "id.json").read_text())
    for tm in ("a1", "b1", "c1"):
        assert getattr(model, tm) == pytest.approx(doc["coefficients"][tm], rel=1e-12, abs=1e-15)
        assert abs(doc["coefficients"][tm] - getattr(LINEAR, tm)) < 3 * doc["sigma"][tm]
    assert [q["name"] for q in doc["tests"]] == ["1", "2", "3", "4", "5"]
    # the identified pack runs in the pack model on a walking-like trunk motion
    t = np.arange(0, 2, 0.01)
    trunk = TrunkMotion(t=t, ax=0.5 * np.sin(2 * np.pi * t), ay=1.5 * np.sin(4 * np.pi * t),
                        theta=np.pi / 2 + 0.05 * np.sin(2 * np.pi * t),
                        omega=0.1 * np.pi * np.cos(2 * np.pi * t),
                        alpha=-0.2 * np.pi ** 2 * np.sin(2 * np.pi * t))
    res = simulate_pack(trunk, model, start="static")
    ref = simulate_pack(trunk, LINEAR, start="static")
    assert np.all(np.isfinite(res.F_yp))
    dyn = ref.F_yp - ref.F_yp.mean()
    assert np.sqrt(np.mean((res.F_yp - ref.F_yp) ** 2)) < 0.02 * np.sqrt(np.mean(dyn ** 2))


def test_cli_nonlinear_yaml_round_trip(tmp_path, capsys):
    pack = tmp_path / "nl.yaml"
    pack.write_text("pack: {mass: 10.0}\nsuspension: {a1: 1600.0, a3: 1500000.0, b1: 60.0, b2: 150.0}\n")
    rig = tmp_path / "rig.csv"
    assert main(["rig-sim", "--pack", str(pack), "--tests", NL_DESIGN, "--no-disp",
                 "--seed", "7", "--output", str(rig)]) == 0
    out = tmp_path / "id.yaml"
    assert main(["identify", "--rig", str(rig), "--pack-mass", "10", "--terms", "a1,a3,b1,b2",
                 "--d-x", "-0.25", "--output", str(out)]) == 0
    m = PackModel.from_yaml(out)
    assert m.d_x == -0.25 and m.b3 == 0.0 and m.a2 == 0.0
    assert holdout_error(m, NONLINEAR, parse_tests(HOLDOUT)[0]) < 0.02


def _csv_lines(path):
    return path.read_text().splitlines()


def _one_line_error(capsys, argv, *needles):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for n in needles:
        assert n in err, err
    return err


def test_bad_rig_files(tmp_path, capsys, rig_csv):
    src, _ = rig_csv
    lines = _csv_lines(src)
    hi = next(i for i, ln in enumerate(lines) if not ln.startswith("#"))
    header = lines[hi].split(",")
    base = ["identify", "--pack-mass", "10", "--output", str(tmp_path / "p.yaml"), "--rig"]

    # missing channel
    j = header.index("acc_pack")
    p = tmp_path / "missing.csv"
    p.write_text("\n".join(",".join(x for k, x in enumerate(ln.split(",")) if k != j)
                           if i >= hi else ln for i, ln in enumerate(lines)) + "\n")
    _one_line_error(capsys, base + [str(p)], "missing.csv", "missing column", "acc_pack")
    with pytest.raises(DataError):
        read_rig_csv(p)

    # non-monotonic time: swap two rows of test 1
    bad = list(lines)
    bad[hi + 50], bad[hi + 51] = bad[hi + 51], bad[hi + 50]
    p = tmp_path / "nonmono.csv"
    p.write_text("\n".join(bad) + "\n")
    _one_line_error(capsys, base + [str(p)], "nonmono.csv", "test 1", "not strictly increasing",
                    f"line {hi + 52}")

    # saturation: acc_pack of test 2 clipped at a rail
    rows = [ln.split(",") for ln in lines[hi + 1:]]
    vals = np.array([float(r[j]) for r in rows if r[1] == "2"])
    rail = 0.8 * vals.max()
    for r in rows:
        if r[1] == "2" and float(r[j]) > rail:
            r[j] = f"{rail:.7g}"
    p = tmp_path / "sat.csv"
    p.write_text("\n".join(lines[:hi + 1] + [",".join(r) for r in rows]) + "\n")
    _one_line_error(capsys, base + [str(p)], "sat.csv", "test 2", "acc_pack", "saturated")

    # NaN
    bad = list(lines)
    f = bad[hi + 10].split(",")
    f[header.index("force_load_cell")] = "nan"
    bad[hi + 10] = ",".join(f)
    p = tmp_path / "nan.csv"
    p.write_text("\n".join(bad) + "\n")
    _one_line_error(capsys, base + [str(p)], "nan.csv", f"line {hi + 11}", "force_load_cell")

    # too short for the frequency: 1 Hz, 5 s -> 2 periods after the 3 s skip
    recs = simulate_rig(LINEAR, parse_tests("f=1,A=0.02,T=5;f=2,A=0.01"))
    p = write_rig_csv(tmp_path / "short.csv", recs)
    _one_line_error(capsys, base + [str(p)], "short.csv", "test 1", "too short", "periods")


def test_gravity_in_accelerometer_is_refused():
    rec = simulate_rig(LINEAR, parse_tests("f=2,A=0.01"))[0]
    t = as_tests([rec])[0]
    t.acc_pack = t.acc_pack + G
    with pytest.raises(DataError, match="gravity is included"):
        analyse_test(t, 10.0)


def test_cli_refusal_exit_2(tmp_path, capsys):
    rig = tmp_path / "onef.csv"
    assert main(["rig-sim", "--tests", "f=2,A=0.005;f=2,A=0.01;f=2,A=0.02", "--output", str(rig)]) == 0
    capsys.readouterr()
    _one_line_error(capsys, ["identify", "--rig", str(rig), "--pack-mass", "10", "--terms", "cubic",
                             "--output", str(tmp_path / "p.yaml")], "one frequency")
    assert not (tmp_path / "p.yaml").exists()


def test_several_files(tmp_path):
    a = write_rig_csv(tmp_path / "a.csv", simulate_rig(LINEAR, parse_tests("f=1,A=0.02;f=2,A=0.01"), seed=8))
    b = write_rig_csv(tmp_path / "b.csv", simulate_rig(LINEAR, parse_tests("f=3,A=0.01;f=4,A=0.005"), seed=9))
    tests = read_rig_files([a, b])
    assert [t.name for t in tests] == ["a:1", "a:2", "b:1", "b:2"]
    ident = identify(tests, 10.0, "linear")
    check_recovered(ident, LINEAR, {"a1": 0.01 * 1600, "b1": 0.01 * LINEAR.b1, "c1": 0.05})
