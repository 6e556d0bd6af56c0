"""Compiled kernels (core/_jit.py) against the same functions run as plain Python: each
kernel's numba machine code and its ``py_func`` give the same numbers (fastmath off: equal to
the rounding of libm's exp/pow, compared at 1e-12 relative) on the same inputs."""

from __future__ import annotations

import numpy as np
import pytest

from loadcarriage_ros.core import _jit


def _needs_numba():
    if not _jit.ENABLED:
        pytest.skip("numba not compiling (absent or LOADCARRIAGE_NO_JIT=1): nothing to compare")


# ---------------------------------------------------------------- inverse dynamics (_id_frame)
@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("opts", [dict(), dict(cop_rule="moment"),
                                  dict(transfer="smooth", unknown_leading="reject")])
def test_id_frame_kernel_compiled_equals_python(seed, opts):
    """``inverse_dynamics._id_frame`` compiled vs its plain-Python source, frame by frame on
    random states with rejected, even-split and clipped frames and a pack wrench: the whole
    data buffer (memory, counts, outputs) agrees, NaNs in the same places."""
    _needs_numba()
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
    _needs_numba()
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
