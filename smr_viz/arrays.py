"""Array helpers for work done many times a second in a thread that shares the GIL: the one GIL policy.

The live app steps every robot and prepares every frame (the recent history, the plots' data,
the trail) in one stepping thread, beside viser's busy event-loop thread. numpy releases the GIL
for arrays of a few thousand numbers, and each release hands it to the event loop and waits to
get it back, up to the interpreter's switch interval. So the per-frame array work is done by the
small compiled loops here, which keep the GIL (:func:`smr_viz.kernels._jit.njit_holding_gil`),
and nowhere else: the history's window (:meth:`smr_viz.trace.History.rows`) and the views' data
(:mod:`smr_viz.app.frames`) are built from them. Each is tested equal to the numpy expression it
replaces. The measurements are in docs/performance.md.
"""

from __future__ import annotations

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
]


@njit_holding_gil
def copy_ring(buf, start, n, out):
    """out[i] = buf[(start + i) % len(buf)] for i < n: the rows of a ring buffer in order."""
    cap = buf.shape[0]
    for i in range(n):
        j = (start + i) % cap
        for c in range(buf.shape[1]):
            out[i, c] = buf[j, c]


@njit_holding_gil
def searchsorted(a, x, right):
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
def bucket_starts(t, width):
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
def argmin_argmax(v, a, b):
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
def gather_columns(rows, cols):
    """np.ascontiguousarray(rows[:, cols].T)."""
    out = np.empty((len(cols), rows.shape[0]))
    for c in range(len(cols)):
        for i in range(rows.shape[0]):
            out[c, i] = rows[i, cols[c]]
    return out


@njit_holding_gil
def concat_rows(a, b):
    """np.concatenate((a, b)) of two (n, k) arrays."""
    out = np.empty((a.shape[0] + b.shape[0], a.shape[1]))
    out[: a.shape[0]] = a
    out[a.shape[0] :] = b
    return out


@njit_holding_gil
def columns_of(a, b, c):
    """np.ascontiguousarray(np.concatenate((a, b, c)).T) of three (n, k) arrays."""
    out = np.empty((a.shape[1], a.shape[0] + b.shape[0] + c.shape[0]))
    _put_transposed(out, a, 0)
    _put_transposed(out, b, a.shape[0])
    _put_transposed(out, c, a.shape[0] + b.shape[0])
    return out


@njit_holding_gil
def _put_transposed(out, part, j0):
    for i in range(part.shape[0]):
        for col in range(part.shape[1]):
            out[col, j0 + i] = part[i, col]


@njit_holding_gil
def fill_segments(xs, ys, idx, z, seg):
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
