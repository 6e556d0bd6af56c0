"""Compiled kernels (core/_jit.py) against the same source run as plain Python.

Each test computes with the kernels as this process has them (numba-compiled when numba is
installed) and again in a subprocess with ``LOADCARRIAGE_NO_JIT=1`` (the identity decorator:
the very functions as Python), and compares.  fastmath is off, so the two differ only by the
rounding of libm functions (sin, cos, atan2, hypot: a few ulp), hence tolerances of ~1e-12
relative on floats and exact equality on decisions (flags, rejections).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from loadcarriage_ros.core import _jit

REPO = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(not _jit.ENABLED, reason="numba not active: nothing to compare")


def _run_plain(code: str, out: Path) -> dict:
    """Run ``code`` (which defines ``results()`` returning a dict of arrays) as plain Python in
    a subprocess and return what it saved."""
    script = textwrap.dedent(code) + textwrap.dedent(f"""
        import numpy as _np
        from loadcarriage_ros.core import _jit as _j
        assert not _j.ENABLED
        _np.savez({str(out)!r}, **results())
        """)
    env = dict(os.environ, LOADCARRIAGE_NO_JIT="1", PYTHONPATH=str(REPO))
    subprocess.run([sys.executable, "-c", script], check=True, env=env, cwd=REPO, timeout=600)
    with np.load(out) as z:
        return {k: z[k] for k in z.files}


def _exec(code: str) -> dict:
    ns: dict = {}
    exec(textwrap.dedent(code), ns)
    return ns["results"]()


# ---------------------------------------------------------------- pack (core/pack.py)
PACK_CODE = """
import math
import numpy as np
from loadcarriage_ros.core.pack import PackIntegrator, PackModel, TrunkMotion, simulate_pack

MODELS = {"linear": {}, "stop": dict(stop_stiffness=2e6, travel=0.02),
          "nonlinear": dict(a2=500.0, a3=1e4, b2=10.0, b3=5.0, c1=0.5, c2=0.3, c3=0.1,
                            stop_stiffness=1e6, travel=0.03),
          "c2_negative": dict(c1=1.0, c2=-0.5, c3=0.2)}

def trunk():
    rng = np.random.default_rng(0)
    N = 300
    t = np.cumsum(rng.uniform(0.008, 0.0087, N))
    ph = 2 * np.pi * t / 1.1
    return TrunkMotion(t=t, ax=3 * np.sin(ph) + 0.2 * rng.normal(size=N), ay=5 * np.cos(2 * ph),
                       theta=np.pi / 2 + 0.1 * np.sin(ph), omega=0.5 * np.cos(ph),
                       alpha=-0.3 * np.sin(ph), x=t, y=1 + 0 * t)

def results():
    tr = trunk()
    out = {}
    for name, kw in MODELS.items():
        m = PackModel(**kw)
        for mode, args in (("rest", {}), ("static", dict(start="static")),
                           ("through", dict(cycle=(20, 150), through=True))):
            r = simulate_pack(tr, m, **args)
            out[f"{name}/{mode}"] = np.column_stack([r.u, r.ud, r.udd, r.F_xp, r.F_yp,
                                                     r.wrench.force, r.wrench.moment, r.com,
                                                     r.flags])
        it = PackIntegrator(m, substeps=3)
        rows = []
        for k in range(len(tr)):
            s = it.step(tr.t[k], tr.ax[k], tr.ay[k], tr.theta[k], tr.omega[k], tr.alpha[k],
                        tr.x[k], tr.y[k])
            rows.append([s.u, s.ud, s.udd, s.F_yp, *s.wrench.force[0], s.wrench.moment[0],
                         s.flags])
        out[f"{name}/stream"] = np.array(rows)
    return out
"""


def test_pack_kernels_compiled_equal_plain_python(tmp_path):
    jit = _exec(PACK_CODE)
    plain = _run_plain(PACK_CODE, tmp_path / "pack.npz")
    assert set(jit) == set(plain)
    for key, a in jit.items():
        b = plain[key]
        assert a.shape == b.shape, key
        np.testing.assert_array_equal(a[:, -1], b[:, -1], err_msg=key)          # flags exactly
        scale = np.abs(b).max(axis=0)
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * scale.max(), err_msg=key)
    assert np.any(jit["stop/stream"][:, -1] > 0)      # the flags are exercised, not all zero


# ---------------------------------------------------------------- screening (core/screening.py)
SCREEN_CODE = """
import numpy as np
from loadcarriage_ros.core.screening import FrameScreen, screen_frames
from loadcarriage_ros.core.types import SegmentFrames

def frames():
    rng = np.random.default_rng(1)
    N, S = 2000, 5
    t = np.cumsum(rng.uniform(0.008, 0.009, N))
    ang = np.pi / 2 + 0.3 * np.sin(t)[:, None] + np.arange(S)
    p = np.stack([0.1 * np.cos(t)[:, None] + np.zeros(S),
                  1 + 0.05 * np.sin(3 * t)[:, None] + np.zeros(S)], -1)
    d = p + (0.3 + 0.1 * np.arange(S))[None, :, None] * np.stack([np.cos(ang), np.sin(ang)], -1)
    d = d + rng.normal(0, 0.004, d.shape)
    for k in rng.integers(10, N, 60):                 # jumps, swaps, gaps, a shifted run
        i, kind = rng.integers(S), rng.integers(4)
        if kind == 0:
            d[k, i] += 0.2
        elif kind == 1:
            p[k, i], d[k, i] = d[k, i].copy(), p[k, i].copy()
        elif kind == 2:
            p[k, i] = np.nan
        else:
            d[k:k + 5, i] += 0.08
    return SegmentFrames(t=t, names=("head", "trunk", "pelvis", "thigh_r", "shank_r"),
                         proximal=p, distal=d, floor_y=0.0)

def results():
    fr = frames()
    out, scr = screen_frames(fr)
    fs = FrameScreen(len(fr.names), max_omega=8.0)
    rows = [np.concatenate(fs.step(fr.t[k], fr.proximal[k], fr.distal[k]), axis=1)
            for k in range(len(fr))]
    st = scr.state.segments
    return {"batch": np.concatenate([out.proximal, out.distal], axis=2),
            "stream": np.array(rows),
            "counts": np.array([[s.rejected] + [c for _, c in s.reasons] for s in st]
                               + [[fs.total_rejected] + list(fs.reasons.values())]),
            "lengths": np.array([s.lengths for s in st]),
            "last": np.array([s.last for s in st])}
"""


def test_screening_kernel_compiled_equals_plain_python(tmp_path):
    jit = _exec(SCREEN_CODE)
    plain = _run_plain(SCREEN_CODE, tmp_path / "screen.npz")
    for key in ("batch", "stream"):                  # the same segment-frames rejected (NaN)
        np.testing.assert_array_equal(np.isnan(jit[key]), np.isnan(plain[key]), err_msg=key)
        np.testing.assert_array_equal(jit[key], plain[key], err_msg=key)
    np.testing.assert_array_equal(jit["counts"], plain["counts"])
    assert jit["counts"][:, 0].sum() > 0 and jit["counts"][-1, 3] > 0   # rejections, flips too
    # lengths are sqrt(dx^2 + dy^2): IEEE-exact operations, so the same bits both ways; the
    # snapshot's theta is Python's atan2 in both
    np.testing.assert_array_equal(jit["lengths"], plain["lengths"])
    np.testing.assert_array_equal(jit["last"], plain["last"])


# ---------------------------------------------------------------- inverse dynamics (_id_frame)
@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("opts", [dict(), dict(cop_rule="moment"),
                                  dict(transfer="smooth", unknown_leading="reject")])
def test_id_frame_kernel_compiled_equals_python(seed, opts):
    """``inverse_dynamics._id_frame`` compiled vs its plain-Python source, frame by frame on
    random states with rejected, even-split and clipped frames and a pack wrench: the whole
    data buffer (memory, counts, outputs) agrees, NaNs in the same places."""
    from test_id_model import _random_case

    from loadcarriage_ros.core.inverse_dynamics import IDModel, _id_frame
    body, st, c, pack = _random_case(seed)
    model = IDModel.build(body, st.names, r_to=0.3, **opts)
    dj, dp = model.create_data(), model.create_data()
    args = [np.ascontiguousarray(a, float) for a in (st.proximal, st.distal, st.com, st.com_acc,
                                                     st.omega, st.alpha)]
    ti = st.names.index("trunk")
    n_out = model.n_buf
    for n in range(len(st)):
        frame = (n, bool(st.valid[n]), bool(c.stance[n, 0]), bool(c.stance[n, 1]),
                 float(c.ds_progress[n]), int(c.leading[n]), float(st.floor_y), True,
                 float(pack.force[n, 0]), float(pack.force[n, 1]), float(pack.moment[n]), ti,
                 float(st.t[n]))
        rj = _id_frame(model.K, dj.ws, *args, *frame)
        rp = _id_frame.py_func(model.K, dp.ws, *args, *frame)
        assert rj == rp == 0
        a, b = dj.ws[:n_out], dp.ws[:n_out]
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=f"frame {n}")
        scale = max(1.0, float(np.nanmax(np.abs(b))))
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * scale, err_msg=f"frame {n}")
    assert dj.memory.leading == dp.memory.leading and dj.memory.ds == dp.memory.ds


def test_id_rows_batch_kernel_compiled_equals_python():
    """``inverse_dynamics._id_rows`` (the batch form: ``_id_frame`` over the rows, records
    scattered field by field) compiled vs its plain-Python source on the same rows."""
    from test_id_model import _random_case

    from loadcarriage_ros.core.inverse_dynamics import IDModel, _f8, _id_rows
    body, st, c, pack = _random_case(4)
    model = IDModel.build(body, st.names, transfer="smooth")
    N = len(st)
    args = [_f8(a) for a in (st.proximal, st.distal, st.com, st.com_acc, st.omega, st.alpha)]
    rest = (np.asarray(st.valid, np.bool_), np.asarray(c.stance, np.bool_), _f8(c.ds_progress),
            np.asarray(c.leading, np.int64), float(st.floor_y), True, _f8(pack.force),
            _f8(pack.moment), st.names.index("trunk"), _f8(st.t), *model.fields)
    outs = []
    for fn in (_id_rows, _id_rows.py_func):
        d = model.create_data()
        out = np.full(N * model.n_buf, -7.0)
        assert fn(model.K, d.ws, *args, *rest, out) == -1
        outs.append(out)
    assert not np.any(outs[0] == -7.0)                    # every slot of every frame written
    np.testing.assert_array_equal(np.isnan(outs[0]), np.isnan(outs[1]))
    scale = max(1.0, float(np.nanmax(np.abs(outs[1]))))
    np.testing.assert_allclose(outs[0], outs[1], rtol=1e-12, atol=1e-12 * scale)


# ---------------------------------------------------------------- kinematics and MEE kernels
# A whole streaming run once in this process (numba, when installed) and once in a subprocess
# with LOADCARRIAGE_NO_JIT=1 (the identity decorator: the functions are plain Python),
# compared; numba compiles with fastmath off, so the two agree to rounding of libm's atan2
# (1e-12 of each quantity's scale).
REPO = Path(__file__).resolve().parents[1]

_STREAMS = textwrap.dedent('''
    import sys
    import numpy as np
    from loadcarriage_ros.core import _jit
    from loadcarriage_ros.core.energetics import MeeAccumulator
    from loadcarriage_ros.core.kinematics import FixedLagKinematics, segment_states
    from loadcarriage_ros.core.types import SegmentFrames
    rate, n = 120.0, 260
    t = np.arange(n) / rate
    names = ("pelvis", "thigh_r", "foot_r")
    cf = np.array([0.6, 0.43, 0.44])
    rng = np.random.default_rng(7)
    prox = np.zeros((n, 3, 2))
    prox[..., 0] = 1.2 * t[:, None] + 0.05 * np.sin(2 * np.pi * t / 1.1)[:, None]
    prox[..., 1] = np.array([1.0, 0.9, 0.1]) + 0.02 * np.cos(2 * np.pi * t / 1.1)[:, None]
    th = 2.2 * 2 * np.pi * t / t[-1]
    dist = prox + np.array([0.0, -0.4])
    dist[:, 2] = prox[:, 2] + 0.2 * np.c_[np.cos(th), np.sin(th)]
    prox += 1e-3 * rng.standard_normal(prox.shape)
    out = {"jit": np.array(_jit.ENABLED)}
    for name, est, ep in (("bw", "butterworth", {}), ("bw2", "butterworth", {"end_pad_factor": 2}),
                          ("kal", "kalman", {})):
        kin = FixedLagKinematics(cf, rate, lag_frames=12, names=names, estimator=est,
                                 estimator_params=ep)
        rows = [kin.step(t[k], prox[k], dist[k]) for k in range(n)] + [kin.flush()]
        rows = [r for r in rows if r is not None]
        for key in ("com", "com_acc", "angle", "alpha"):
            out[f"{name}_{key}"] = np.concatenate([getattr(r, key) for r in rows])
        fr = SegmentFrames(t=t, names=names, proximal=prox, distal=dist)
        b = segment_states(fr, cf, lag=12, rate_hz=rate, estimator=est, estimator_params=ep)
        out[f"{name}_batch_alpha"] = b.alpha
    zp = segment_states(SegmentFrames(t=t, names=names, proximal=prox, distal=dist), cf,
                        rate_hz=rate)
    out["zp_alpha"] = zp.alpha
    acc = MeeAccumulator(3)
    power = 50 * np.sin(np.arange(3 * n).reshape(n, 3) / 7.0)
    power[40, 1] = np.nan
    cyc = []
    for k in range(n):
        for c in acc.put(t[k], power[k], (t[k] - 0.5,) if k % 90 == 89 else ()):
            cyc.append(np.r_[c.mee, c.positive, c.negative])
    out["mee"] = np.array(cyc)
    np.savez(sys.argv[1], **out)
''')


def _run(path: Path, no_jit: bool) -> dict:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    env.pop("LOADCARRIAGE_NO_JIT", None)
    if no_jit:
        env["LOADCARRIAGE_NO_JIT"] = "1"
    subprocess.run([sys.executable, "-c", _STREAMS, str(path)], check=True, env=env,
                   cwd=str(REPO), timeout=600)
    with np.load(path) as z:
        return dict(z)


def test_streaming_kernels_compiled_equal_plain_python(tmp_path):
    """The kinematics kernels (LagMap step with P and 2P end pads, the Kalman filter/RTS step,
    the batch's sliding windows, the zero-phase filter) and the MEE sample kernel give the same
    numbers compiled and as plain Python."""
    pytest.importorskip("numba")
    jit = _run(tmp_path / "jit.npz", no_jit=False)
    py = _run(tmp_path / "py.npz", no_jit=True)
    assert bool(jit.pop("jit")) and not bool(py.pop("jit"))
    assert jit.keys() == py.keys()
    for key, v in jit.items():
        scale = max(1.0, float(np.nanmax(np.abs(v))))
        np.testing.assert_allclose(py[key], v, rtol=0, atol=1e-12 * scale, err_msg=key)
        assert np.array_equal(np.isnan(py[key]), np.isnan(v)), key
    # and the stream is the batch (each side on its own backend)
    for d in (jit, py):
        for name in ("bw", "bw2", "kal"):
            np.testing.assert_array_equal(d[f"{name}_alpha"], d[f"{name}_batch_alpha"])


@pytest.mark.parametrize("estimator,params", [("butterworth", {}),
                                              ("butterworth", {"end_pad_factor": 2}),
                                              ("kalman", {})])
def test_streaming_kernels_compiled_at_construction(estimator, params):
    """Building the kinematics stage (and the MEE accumulator) compiles, or loads from numba's
    cache, every kernel its frames use, for the argument types a live frame passes: streaming
    frames and the flush add no signature (a first live frame never waits for a compile)."""
    from loadcarriage_ros.core import energetics as EN
    from loadcarriage_ros.core import estimators as E
    from loadcarriage_ros.core import kinematics as K
    names = ("pelvis", "thigh_r", "foot_r")
    kin = K.FixedLagKinematics(np.array([0.6, 0.43, 0.44]), 120.0, lag_frames=12, names=names,
                               estimator=estimator, estimator_params=params)
    acc = EN.MeeAccumulator(3)
    kernels = (K._lag_step, K._derive_rows, K._derive_span, K._pva_rows, EN._mee_sample,
               E._kalman_emit, E._kalman_filter, E._kalman_smooth)
    before = [len(f.signatures) for f in kernels]
    t = np.arange(300) / 120.0
    for k in range(300):
        p = np.c_[1.2 * t[k] + np.zeros(3), np.array([1.0, 0.9, 0.1])]
        kin.step(t[k], p, p + np.array([0.1, -0.4]))
        acc.put(t[k], np.sin(np.arange(3) + k / 9.0))
    kin.flush()
    assert [len(f.signatures) for f in kernels] == before


def test_kalman_emit_rows_batch_kernel_compiled_equals_python():
    """``estimators._kalman_emit_rows`` (the batch fixed lag's loop of the stream's per-frame
    Kalman kernel) compiled vs its plain-Python source on the same run: ring buffers, angle
    state and every emitted row agree to 1e-12 of their scale (libm atan2 rounding)."""
    from loadcarriage_ros.core import estimators as E
    model = E.kalman_model(120.0, 6.0, 4, 0.0015)
    rng = np.random.default_rng(3)
    t = np.arange(200) / 120.0
    X = np.c_[np.sin(t), np.cos(2 * t), 0.3 * t, 1.0 + np.sin(3 * t) ** 2]
    X = np.ascontiguousarray(X + 1e-3 * rng.standard_normal(X.shape))
    f2 = np.array([0.4, 0.4])
    got = []
    for fn in (E._kalman_emit_rows, E._kalman_emit_rows.py_func):
        run = E.KalmanRun(0, model, 40)
        for x in X[:20]:
            run.append(x)
        run.last_raw, run.turns = np.zeros(1), np.zeros(1)
        out = np.full((len(X) - 20, 13), -7.0)
        fn(X[20:], model.F, model.K, run.xf, run.xp, 20, model.G, model.steady, 12, f2,
           run.last_raw, run.turns, out)
        got.append((out, run.xf, run.xp, run.last_raw, run.turns))
    assert not np.any(got[0][0] == -7.0)
    for a, b in zip(*got):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * max(1.0, float(np.abs(b).max())))


def test_mee_rows_batch_kernel_compiled_equals_python():
    """``energetics._mee_rows`` (the batch MEE's loop of the streaming sample kernel) compiled
    vs its plain-Python source: the same transformed samples, flags, integrals and counts
    (sums and products only: to the last bit)."""
    from loadcarriage_ros.core.energetics import _mee_rows
    rng = np.random.default_rng(5)
    N, J = 300, 3
    t = np.cumsum(0.008 + 0.002 * rng.random(N))
    P = 30 * rng.standard_normal((N, J))
    P[rng.random((N, J)) < 0.03] = np.nan
    outs = []
    for fn in (_mee_rows, _mee_rows.py_func):
        o = (np.empty((N, 3 * J)), np.empty((N, J), np.bool_), np.empty((N, 3 * J)),
             np.empty((N, J), np.int64))
        fn(t, P, *o)
        outs.append(o)
    for a, b in zip(*outs):
        assert np.array_equal(a, b)


def test_frame_grid_kernels_compiled_equal_python():
    """io/frame_assembly's grid fit and delay spread, compiled vs their own source as Python
    (sorting and IEEE arithmetic only, no libm: equal)."""
    from loadcarriage_ros.io import frame_assembly as FA
    rng = np.random.default_rng(5)
    for n in (2, 61, 300, 600):
        k = np.cumsum(rng.integers(1, 3, n)).astype(float)
        t = np.round(1.765e18 + k * 8e6 + rng.uniform(0, 3e6, n))
        for sf in (60, 300):
            got = FA._grid_fit(k, t, 8e6, sf, 8e6 * 0.995, 8e6 * 1.005)
            py = FA._grid_fit.py_func(k, t, 8e6, sf, 8e6 * 0.995, 8e6 * 1.005)
            assert tuple(got) == tuple(py)
            a, b = got[0], got[1]
            assert FA._delay_spread(k, t, a, b) == FA._delay_spread.py_func(k, t, a, b)


def test_frame_grid_kernels_compiled_at_assembler_construction():
    """The live source builds its FrameAssembler at start-up: the grid kernels are compiled
    then (float64 arrays, the live signature), not at the first live frame (the percentile
    helper they call is compiled into them)."""
    code = textwrap.dedent("""
        from loadcarriage_ros.io import frame_assembly as FA
        before = len(FA._grid_fit.signatures) + len(FA._delay_spread.signatures)
        FA.FrameAssembler(13, 125.0)
        print(before, len(FA._grid_fit.signatures), len(FA._delay_spread.signatures))
        """)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    out = subprocess.run([sys.executable, "-c", code], check=True, env=env, cwd=REPO,
                         capture_output=True, text=True, timeout=300).stdout.split()
    assert out[0] == "0" and all(int(v) >= 1 for v in out[1:])


def test_streaming_pipeline_adds_no_kernel_signature_on_the_bundled_trial():
    """Every compiled kernel of the core and io (found by walking the package, not listed by
    hand) that the whole StreamingPipeline uses on the bundled trial, looped through several
    gait cycles (starts of runs, first heel strikes, first closed cycles), was compiled or
    loaded from numba's cache when the pipeline was built: the stream adds no signature. A
    kernel first loaded mid-stream stalls that frame for milliseconds (bench/latency_tail.py
    found such stalls at the first gait events of a live stream)."""
    from loadcarriage_ros.commands.precompile import kernels as package_kernels
    from loadcarriage_ros.core.pipeline import StreamingPipeline, load_config, loop_frames
    from loadcarriage_ros.io.bag import read_segment_bag
    from loadcarriage_ros.io.segments import resample_frames

    kernels = package_kernels()
    assert len(kernels) > 10
    fr = resample_frames(read_segment_bag(REPO / "bags" / "gait2354_walk1"), 120.0)
    for kin in ({"estimator": "butterworth", "lag_frames": 6, "end_pad_factor": 2},
                {"estimator": "kalman"}):
        cfg = load_config(body_mass=72.6, overrides={"kinematics": kin,
                                                     "gait": {"predict_frames": 1}})
        lf = loop_frames(fr, 0, len(fr) - 1, 3)
        sp = StreamingPipeline(cfg, lf.names, 120.0, lf.floor_y)
        before = {k: len(v.signatures) for k, v in kernels.items()}
        for k in range(len(lf)):
            sp.step(lf.t[k], lf.proximal[k], lf.distal[k])
        sp.flush()
        gained = {k: (before[k], len(v.signatures)) for k, v in kernels.items()
                  if len(v.signatures) != before[k]}
        assert not gained, f"{kin}: kernels first compiled or loaded mid-stream: {gained}"


def test_zero_phase_batch_kernels_compiled_equal_python():
    """The zero-phase batch's kernels (kinematics._zero_phase_runs and its parts
    _filtfilt_run, _df2t_rows, _mod_2pi, and _centre_row through _derive_span) compiled vs
    their plain-Python source on a grid with several runs and rows between them: the same
    outputs (1e-12 of scale: libm atan2 rounding), NaN and valid rows exactly."""
    from loadcarriage_ros.core import kinematics as K
    rng = np.random.default_rng(8)
    n, S = 400, 3
    t = np.arange(n) / 120.0
    th = 7.0 * t[:, None] + np.arange(S)[None]
    prox = np.c_[np.repeat(t[:, None], S, 1), np.ones((n, S))].reshape(n, 2, S)
    prox = prox.transpose(0, 2, 1).reshape(n, 2 * S)
    dist = prox + 0.3 * np.stack([np.cos(th), np.sin(th)], -1).reshape(n, 2 * S)
    x = np.ascontiguousarray(np.c_[prox, dist] + 1e-3 * rng.standard_normal((n, 4 * S)))
    b, a = K.butter_coefficients(120.0, 6.0, 4)
    zi = K.lfilter_zi(b, a)
    f2 = np.repeat([0.4, 0.5, 0.45], 2)
    w = K._stencils(1 / 120.0)
    r0s, r1s = np.array([3, 60, 200], np.int64), np.array([50, 64, 390], np.int64)
    outs = []
    for fn in (K._zero_phase_runs, K._zero_phase_runs.py_func):
        o = [np.full(n, True)] + [np.full((n, 2 * S), -7.0) for _ in range(5)] + [
            np.full((n, S), -7.0) for _ in range(3)]
        fn(x, r0s, r1s, 39, b, a, zi, f2, w, *o)
        outs.append(o)
    assert not np.any(outs[0][1] == -7.0) and outs[0][0].sum() == 47 + 4 + 190
    for u, v in zip(*outs):
        np.testing.assert_array_equal(np.isnan(u), np.isnan(v))
        scale = max(1.0, float(np.nanmax(np.abs(v))))
        np.testing.assert_allclose(u, v, rtol=0, atol=1e-12 * scale)
    ys = []
    for fn in (K._filtfilt_run, K._filtfilt_run.py_func):
        y = np.empty((n + 80, 4 * S))
        assert fn(x, 10, 300, 39, b, a, zi, y) == 39
        ys.append(y[:290 + 78])
    np.testing.assert_allclose(ys[0], ys[1], rtol=0, atol=1e-12 * np.abs(ys[1]).max())
    for fn in (K._df2t_rows, K._df2t_rows.py_func):
        z, y = np.outer(zi, x[0]), np.empty(4 * S)
        for row in x[:50]:
            fn(b, a, z, row, y)
        ys.append(np.r_[y, z.ravel()])
    assert np.array_equal(ys[2], ys[3])
    for u in (0.5, -0.5, 7.0, -0.0, 1e5):
        assert K._mod_2pi(u) == K._mod_2pi.py_func(u)
    spans = []
    for fn in (K._derive_span, K._derive_span.py_func):
        out = np.empty((n - 4, 13 * S))
        fn(x, f2, w, out)
        spans.append(out)
    np.testing.assert_allclose(spans[0], spans[1], rtol=0, atol=1e-12 * np.abs(spans[1]).max())


# ------------------------------------------- the streaming gap stage (core/kinematics.py)
GAP_CODE = """
import numpy as np
from loadcarriage_ros.core import kinematics as K

def stream():
    rng = np.random.default_rng(5)
    n = 600
    t = np.arange(n) / 120.0
    w = 2 * np.pi * 1.1
    prox = np.stack([np.c_[0.1 * np.sin(w * t + i), 1.0 - 0.3 * i + 0.02 * np.cos(2 * w * t)]
                     for i in range(3)], axis=1)
    dist = prox + np.stack([0.4 * np.c_[np.cos(w * t + i), np.sin(w * t + i)]
                            for i in range(3)], axis=1)
    prox[:7, 2, 1] = np.nan
    for _ in range(30):
        k0, h = int(rng.integers(10, 560)), int(rng.integers(1, 16))
        (prox if rng.random() < 0.5 else dist)[k0:k0 + h, rng.integers(0, 3),
                                                rng.integers(0, 2)] = np.nan
    dist[250:280, 1, 0] = np.nan
    keep = [k for k in range(n) if k % 23 != 5 and k not in (300, 301, 302)]
    return t, prox, dist, keep

def results():
    t, prox, dist, keep = stream()
    out = {}
    for name, est, ep in (("bw2", "butterworth", {"end_pad_factor": 2}), ("kal", "kalman", {})):
        kin = K.FixedLagKinematics(np.array([0.5, 0.43, 0.44]), 120.0, lag_frames=6,
                                   names=("a", "b", "c"), estimator=est, estimator_params=ep)
        parts = [kin.step(t[k], prox[k], dist[k]) for k in keep] + [kin.flush()]
        parts = [p for p in parts if p is not None]
        for key in ("com", "com_vel", "angle", "alpha", "filled"):
            out[name + "_" + key] = np.concatenate([getattr(p, key) for p in parts])
        out[name + "_gaps"] = np.array([[g.first, g.last] for g in kin.gaps])
        out[name + "_dropped"] = np.array(kin.stats["dropped_frames"])
    rng = np.random.default_rng(1)
    out["hermite"] = np.concatenate([K._hermite(*rng.normal(size=4), h) for h in range(1, 20)])
    return out
"""


def test_gap_stage_kernels_compiled_equal_plain_python(tmp_path):
    """The streaming gap stage (``_arrive_coords``, ``_hermite_into``) on a stream with dropped
    camera frames, short, long and leading gaps: the same outputs compiled and as plain Python
    (the filter kernels after it to ~1e-12; the gap fill itself has no libm call: exact)."""
    jit = _exec(GAP_CODE)
    py = _run_plain(GAP_CODE, tmp_path / "gap_py.npz")
    assert jit.keys() == py.keys() and int(jit["kal_dropped"]) > 20
    np.testing.assert_array_equal(py["hermite"], jit["hermite"])
    for key, v in jit.items():
        scale = max(1.0, float(np.nanmax(np.abs(v)))) if v.size else 1.0
        np.testing.assert_allclose(py[key], v, rtol=0, atol=1e-12 * scale, err_msg=key)
        assert np.array_equal(np.isnan(py[key]), np.isnan(v)), key


def test_gap_stage_kernels_compiled_at_construction():
    """Building the kinematics stage compiles (or loads) the gap stage's kernels: a stream with
    dropped frames and gaps adds no signature to them (a first dropped camera frame live does not
    wait for numba)."""
    from loadcarriage_ros.core import kinematics as K
    ns: dict = {}
    exec(textwrap.dedent(GAP_CODE), ns)
    t, prox, dist, keep = ns["stream"]()
    kin = K.FixedLagKinematics(np.array([0.5, 0.43, 0.44]), 120.0, lag_frames=6,
                               names=("a", "b", "c"), estimator="kalman")
    kernels = (K._arrive_coords, K._hermite_into)
    before = [len(f.signatures) for f in kernels]
    assert all(before)
    for k in keep:
        kin.step(t[k], prox[k], dist[k])
    kin.flush()
    assert kin.stats["dropped_frames"] > 20 and kin.stats["filled_coords"] > 100
    assert [len(f.signatures) for f in kernels] == before


def test_endpoints_kernel_compiled_equals_python():
    """io/mocap._rotate_project (a live frame's endpoints from its bodies' poses) compiled and
    as plain Python (``py_func``): equal to the last bit (products, sums, one sqrt: no libm
    function whose rounding numba and CPython could take differently); warm_kernels compiles
    the live source's signature."""
    from loadcarriage_ros.io import mocap as M
    M.warm_kernels()
    n_sig = len(M._rotate_project.signatures)
    assert n_sig >= 1
    rng = np.random.default_rng(2)
    pos, q = rng.normal(size=(13, 3)), rng.normal(size=(13, 4))
    q[3] = 0.0
    pos[5, 1] = np.nan
    lp, ld = rng.normal(size=(13, 3)), rng.normal(size=(13, 3))
    fwd, up = np.array([0.0, -1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    outs = []
    for fn in (M._rotate_project, M._rotate_project.py_func):
        p, d = np.empty((13, 2)), np.empty((13, 2))
        fn(pos, q, lp, ld, fwd, up, p, d)
        outs.append((p, d))
    for a, b in zip(*outs):
        np.testing.assert_array_equal(a, b)
    assert len(M._rotate_project.signatures) == n_sig