"""Optional JIT compilation with numba.

The physics kernels are written as plain scalar Python (``math`` only) so that they
read like the paper's equations and run without numba. When numba is importable (it
is a declared dependency) they are compiled to machine code and cached on disk.
Set ``SMR_VIZ_NO_JIT=1`` to run the same functions as plain Python (slow, but handy
for debugging and for checking that the compiled and interpreted paths agree).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

_DISABLED = os.environ.get("SMR_VIZ_NO_JIT", "").strip() not in ("", "0")

try:
    if _DISABLED:
        raise ImportError("disabled by SMR_VIZ_NO_JIT")
    import numba as _numba

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised with SMR_VIZ_NO_JIT=1
    _numba = None
    HAVE_NUMBA = False


def njit(fn: F) -> F:
    """Compile ``fn`` in nopython mode with an on-disk cache (identity without numba)."""
    if _numba is None:
        return fn
    return _numba.njit(cache=True, fastmath=False, error_model="numpy")(fn)  # type: ignore[no-any-return]


def njit_parallel(fn: F) -> F:
    """Like :func:`njit`, with ``prange`` loops run in parallel threads."""
    if _numba is None:
        return fn
    return _numba.njit(cache=True, parallel=True, fastmath=False, error_model="numpy")(fn)  # type: ignore[no-any-return]


# Inside compiled code numba recognises ``numba.prange`` itself; outside it is ``range``.
prange: Callable[..., range] = _numba.prange if _numba is not None else range
