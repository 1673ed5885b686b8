"""Array helpers for work done many times a second in a thread that shares the GIL: the one GIL policy.

The live app steps every robot and prepares every frame (the recent history, the plots' data,
the trail) in one stepping thread, beside viser's busy event-loop thread. numpy releases the GIL
for arrays of a few thousand numbers, and each release hands it to the event loop and waits to
get it back, up to the interpreter's switch interval. So the per-frame array work is done by the
small compiled loops here, which keep the GIL (:func:`smr_viz.kernels._jit.njit_holding_gil`),
and nowhere else: the history's window (:meth:`smr_viz.trace.History.rows`) and the views' data
(:mod:`smr_viz.app.frames`) are built from them. Each is tested equal to the numpy expression it
replaces. The measurements are in docs/performance.md.

Until its compiled loops are loaded, a live server runs the numpy expressions themselves
(:func:`use_compiled`, called by :mod:`smr_viz.app.backends`): the same results, without waiting for
numba. Every other process runs the compiled loops (each compiled, or loaded from numba's cache, at
its first call).
"""

from __future__ import annotations

import types
from typing import Any

import numpy as np

from .kernels._jit import njit_holding_gil

__all__ = [
    "copy_ring",
    "searchsorted",
    "bucket_starts",
    "argmin_argmax",
    "gather_columns",
    "concat_rows",
    "columns_of",
    "fill_segments",
    "use_compiled",
    "compiled_in_use",
    "COMPILED",
    "NUMPY",
]


# ---- the entry points: the compiled loops or the numpy expressions, whichever is in use ------------
def copy_ring(buf, start, n, out):
    """out[i] = buf[(start + i) % len(buf)] for i < n: the rows of a ring buffer in order."""
    try:
        _in_use.copy_ring(buf, start, n, out)
    except TypeError:  # compiled, but not loaded for these argument types (use_compiled)
        NUMPY.copy_ring(buf, start, n, out)


def searchsorted(a, x, right):
    """np.searchsorted(a, x, side="right" if right else "left") for a sorted 1-d array a (a column
    view is fine: numpy would copy a strided column first)."""
    try:
        return _in_use.searchsorted(a, x, right)
    except TypeError:  # compiled, but not loaded for these argument types (use_compiled)
        return NUMPY.searchsorted(a, x, right)


def bucket_starts(t, width):
    """(first row of each bucket, its bucket number floor(t / width)) of non-decreasing times t."""
    try:
        return _in_use.bucket_starts(t, width)
    except TypeError:  # compiled, but not loaded for these argument types (use_compiled)
        return NUMPY.bucket_starts(t, width)


def argmin_argmax(v, a, b):
    """(a + argmin, a + argmax) of v[a:b], first occurrences; NaN wins as in numpy (it is the first NaN for both)."""
    try:
        return _in_use.argmin_argmax(v, a, b)
    except TypeError:  # compiled, but not loaded for these argument types (use_compiled)
        return NUMPY.argmin_argmax(v, a, b)


def gather_columns(rows, cols):
    """np.ascontiguousarray(rows[:, cols].T)."""
    try:
        return _in_use.gather_columns(rows, cols)
    except TypeError:  # compiled, but not loaded for these argument types (use_compiled)
        return NUMPY.gather_columns(rows, cols)


def concat_rows(a, b):
    """np.concatenate((a, b)) of two (n, k) arrays."""
    try:
        return _in_use.concat_rows(a, b)
    except TypeError:  # compiled, but not loaded for these argument types (use_compiled)
        return NUMPY.concat_rows(a, b)


def columns_of(a, b, c):
    """np.ascontiguousarray(np.concatenate((a, b, c)).T) of three (n, k) arrays."""
    try:
        return _in_use.columns_of(a, b, c)
    except TypeError:  # compiled, but not loaded for these argument types (use_compiled)
        return NUMPY.columns_of(a, b, c)


def fill_segments(xs, ys, idx, z, seg):
    """seg[s] = the segment from point k - 1 to point k of the points (xs[idx], ys[idx], z) (float32), in the
    last k = len(idx) - 1 segments; the first ones degenerate at point 0 (a polyline of fixed size)."""
    try:
        _in_use.fill_segments(xs, ys, idx, z, seg)
    except TypeError:  # compiled, but not loaded for these argument types (use_compiled)
        NUMPY.fill_segments(xs, ys, idx, z, seg)


def use_compiled(compiled: bool, *, loaded_only: bool = False) -> None:
    """Run the compiled loops (``True``, the default) or the numpy expressions (``False``) from now on.

    ``loaded_only``: the compiled loops run only for the argument types they are already compiled or loaded for;
    any other call runs the numpy expression instead (numba refuses it with a TypeError rather than compiling it in
    the caller's thread, which may be the app's stepping thread). An array's type includes its layout, and a
    one-row array is both C- and F-contiguous, so a layout that the app's warm-up never made can turn up later.
    """
    global _in_use
    chosen = {}
    for name, fn in vars(COMPILED).items():
        loaded = bool(getattr(fn, "signatures", True))
        if hasattr(fn, "disable_compile") and loaded:  # a numba dispatcher
            fn.disable_compile(compiled and loaded_only)
        chosen[name] = fn if compiled and (loaded or not loaded_only) else getattr(NUMPY, name)
    _in_use = types.SimpleNamespace(**chosen)


def compiled_in_use() -> bool:
    """Whether the compiled loops run (:func:`use_compiled`)."""
    return _in_use.copy_ring is COMPILED.copy_ring


# ---- the numpy expressions (what the compiled loops replace) ----------------------------------------
# Each returns what its compiled twin returns, down to the dtype and the memory layout: an array one of them
# made is passed to the other after the switch, and a layout numba has not seen would be compiled there.
def _numpy_copy_ring(buf: np.ndarray, start: int, n: int, out: np.ndarray) -> None:
    first = min(n, buf.shape[0] - start)
    out[:first] = buf[start : start + first]
    out[first:n] = buf[: n - first]


def _numpy_searchsorted(a: np.ndarray, x: float, right: bool) -> int:
    return int(np.searchsorted(a, x, side="right" if right else "left"))


def _numpy_bucket_starts(t: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
    k = np.floor(t / width)
    if len(k) == 0:
        return np.empty(0, dtype=np.intp), k
    starts = np.concatenate(([0], np.flatnonzero(k[1:] != k[:-1]) + 1)).astype(np.intp)
    return starts, np.ascontiguousarray(k[starts])


def _numpy_argmin_argmax(v: np.ndarray, a: int, b: int) -> tuple[int, int]:
    return a + int(np.argmin(v[a:b])), a + int(np.argmax(v[a:b]))


def _numpy_gather_columns(rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    out = np.empty((len(cols), rows.shape[0]))
    out[:] = rows[:, cols].T
    return out


def _numpy_concat_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.empty((a.shape[0] + b.shape[0], a.shape[1]))  # C order, as the compiled loop's (not np.concatenate's)
    out[: a.shape[0]] = a
    out[a.shape[0] :] = b
    return out


def _numpy_columns_of(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    out = np.empty((a.shape[1], a.shape[0] + b.shape[0] + c.shape[0]))
    out[:, : a.shape[0]] = a.T
    out[:, a.shape[0] : a.shape[0] + b.shape[0]] = b.T
    out[:, a.shape[0] + b.shape[0] :] = c.T
    return out


def _numpy_fill_segments(xs: np.ndarray, ys: np.ndarray, idx: np.ndarray, z: float, seg: np.ndarray) -> None:
    k = len(idx) - 1
    m = seg.shape[0]
    px = xs[idx].astype(np.float32)
    py = ys[idx].astype(np.float32)
    seg[: m - k, :, 0] = px[0]
    seg[: m - k, :, 1] = py[0]
    seg[m - k :, 0, 0] = px[:-1]
    seg[m - k :, 0, 1] = py[:-1]
    seg[m - k :, 1, 0] = px[1:]
    seg[m - k :, 1, 1] = py[1:]
    seg[:, :, 2] = np.float32(z)


# ---- the compiled loops -------------------------------------------------------------------------------
@njit_holding_gil
def _compiled_copy_ring(buf, start, n, out):
    """out[i] = buf[(start + i) % len(buf)] for i < n: the rows of a ring buffer in order."""
    cap = buf.shape[0]
    for i in range(n):
        j = (start + i) % cap
        for c in range(buf.shape[1]):
            out[i, c] = buf[j, c]


@njit_holding_gil
def _compiled_searchsorted(a, x, right):
    """np.searchsorted(a, x, side="right" if right else "left") for a sorted 1-d array a (a column
    view is fine: numpy would copy a strided column first)."""
    lo, hi = 0, len(a)
    while lo < hi:
        mid = (lo + hi) // 2
        if a[mid] < x or (right and a[mid] == x):
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit_holding_gil
def _compiled_bucket_starts(t, width):
    """(first row of each bucket, its bucket number floor(t / width)) of non-decreasing times t."""
    starts = np.empty(len(t), dtype=np.intp)
    ids = np.empty(len(t))
    m = 0
    for i in range(len(t)):
        b = np.floor(t[i] / width)
        if m == 0 or b != ids[m - 1]:
            starts[m] = i
            ids[m] = b
            m += 1
    return starts[:m].copy(), ids[:m].copy()


@njit_holding_gil
def _compiled_argmin_argmax(v, a, b):
    """(a + argmin, a + argmax) of v[a:b], first occurrences; NaN wins as in numpy (it is the first NaN for both)."""
    lo = hi = a
    for i in range(a + 1, b):
        x = v[i]
        if np.isnan(v[lo]):
            break
        if np.isnan(x):
            lo = hi = i
            break
        if x < v[lo]:
            lo = i
        if x > v[hi]:
            hi = i
    return lo, hi


@njit_holding_gil
def _compiled_gather_columns(rows, cols):
    """np.ascontiguousarray(rows[:, cols].T)."""
    out = np.empty((len(cols), rows.shape[0]))
    for c in range(len(cols)):
        for i in range(rows.shape[0]):
            out[c, i] = rows[i, cols[c]]
    return out


@njit_holding_gil
def _compiled_concat_rows(a, b):
    """np.concatenate((a, b)) of two (n, k) arrays."""
    out = np.empty((a.shape[0] + b.shape[0], a.shape[1]))
    out[: a.shape[0]] = a
    out[a.shape[0] :] = b
    return out


@njit_holding_gil
def _compiled_columns_of(a, b, c):
    """np.ascontiguousarray(np.concatenate((a, b, c)).T) of three (n, k) arrays."""
    out = np.empty((a.shape[1], a.shape[0] + b.shape[0] + c.shape[0]))
    _compiled_put_transposed(out, a, 0)
    _compiled_put_transposed(out, b, a.shape[0])
    _compiled_put_transposed(out, c, a.shape[0] + b.shape[0])
    return out


@njit_holding_gil
def _compiled_put_transposed(out, part, j0):
    for i in range(part.shape[0]):
        for col in range(part.shape[1]):
            out[col, j0 + i] = part[i, col]


@njit_holding_gil
def _compiled_fill_segments(xs, ys, idx, z, seg):
    """seg[s] = the segment from point k - 1 to point k of the points (xs[idx], ys[idx], z) (float32), in the
    last k = len(idx) - 1 segments; the first ones degenerate at point 0 (a polyline of fixed size)."""
    k = len(idx) - 1
    m = seg.shape[0]
    zz = np.float32(z)
    x0, y0 = np.float32(xs[idx[0]]), np.float32(ys[idx[0]])
    for s in range(m - k):
        for e in range(2):
            seg[s, e, 0], seg[s, e, 1], seg[s, e, 2] = x0, y0, zz
    for j in range(k):
        s = m - k + j
        seg[s, 0, 0], seg[s, 0, 1], seg[s, 0, 2] = np.float32(xs[idx[j]]), np.float32(ys[idx[j]]), zz
        seg[s, 1, 0], seg[s, 1, 1], seg[s, 1, 2] = np.float32(xs[idx[j + 1]]), np.float32(ys[idx[j + 1]]), zz


def _namespace(prefix: str) -> types.SimpleNamespace:
    g: dict[str, Any] = globals()
    return types.SimpleNamespace(**{n: g[f"{prefix}{n}"] for n in __all__[:8]})


COMPILED = _namespace("_compiled_")  # the compiled loops (numba dispatchers), by the entry points' names
NUMPY = _namespace("_numpy_")  # the numpy expressions
_in_use = COMPILED
