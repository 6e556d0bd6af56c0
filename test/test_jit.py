"""Compiled kernels (core/_jit.py) against the same source run as plain Python.

Each test runs a piece of the core once in this process (numba, when installed) and once in a
subprocess with ``LOADCARRIAGE_NO_JIT=1`` (the identity decorator: the functions are plain
Python), and compares. numba compiles with fastmath off, so the two agree to rounding of the
libm functions (atan2): compared to 1e-12 of each quantity's scale.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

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
