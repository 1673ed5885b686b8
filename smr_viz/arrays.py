"""Array helpers for work done many times a second in a thread that shares the GIL.

The live app steps every robot and prepares every frame (the recent history, the plots' data,
the trail) in one stepping thread, beside viser's busy event-loop thread. numpy releases the GIL
for arrays of a few thousand numbers, and each release hands it to the event loop and waits to
get it back, up to the interpreter's switch interval. So the per-frame array work is done by the
small compiled loops here, which keep the GIL (:func:`smr_viz.kernels._jit.njit_holding_gil`);
each is tested equal to the numpy expression it replaces. The measurements are in
docs/performance.md.
"""

from __future__ import annotations

from .kernels._jit import njit_holding_gil

__all__ = ["copy_ring", "searchsorted"]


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
