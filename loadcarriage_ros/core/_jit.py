"""Compiled per-frame kernels: numba's ``njit`` where numba is installed, plain Python otherwise.

The streaming core's hot loops (the one-frame inverse-dynamics kernel, the RK4 pack integration,
the per-frame filter and detector steps) are written once, as loops over floats and numpy arrays
that numba can compile (https://numba.readthedocs.io/en/stable/user/jit.html: ``nopython`` mode,
``cache=True`` keeps the machine code beside the source, or in numba's user-wide cache directory
when that is read-only). The same functions run unchanged as plain Python when numba is absent or
when ``LOADCARRIAGE_NO_JIT=1`` is set, so results never depend on the compiler being there, only
speed does: ``test_jit`` runs the kernels both ways and compares them.

numba compiles with ``fastmath`` off (IEEE-754 arithmetic in the order written), so a compiled
kernel and its plain-Python run agree to rounding of the libm functions (a few ulp), not to a
tolerance chosen to pass.
"""

from __future__ import annotations

import os
from typing import Any, Callable

ENABLED = False
"""True when the kernels are compiled by numba (numba importable, LOADCARRIAGE_NO_JIT unset)."""

_njit: Any = None
if os.environ.get("LOADCARRIAGE_NO_JIT", "") not in ("1", "true", "yes"):
    try:
        import numba as _numba

        _njit = _numba.njit
        ENABLED = True
    except ImportError:  # numba is optional: the same code runs as Python
        _njit = None


def kernel(fn: Callable) -> Callable:
    """Compile ``fn`` with ``numba.njit(cache=True, nogil=True)`` if enabled, else return it as is.

    Compilation is lazy (at the first call with a given argument signature), so importing the core
    stays cheap; the machine code is cached on disk, so only the first process ever compiles.
    """
    if _njit is None:
        return fn
    return _njit(cache=True, nogil=True)(fn)


def backend() -> str:
    """'numba <version>' or 'python': what runs the kernels, for run summaries and benches."""
    if not ENABLED:
        return "python"
    import numba

    return f"numba {numba.__version__}"
