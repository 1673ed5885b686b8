"""The compiled array helpers that keep the GIL (smr_viz.arrays) against the numpy expressions they replace."""

from __future__ import annotations

import numpy as np


def test_compiled_plot_plumbing_equals_numpy() -> None:
    """The thinning's compiled helpers (they keep the GIL) against the numpy calls they replace:
    argmin/argmax with ties and NaN, bisection, bucket starts, column gathers and concatenations."""
    from smr_viz import arrays as A
    from smr_viz.arrays import searchsorted

    rng = np.random.default_rng(11)
    for _ in range(2000):
        n = int(rng.integers(1, 14))
        v = rng.integers(0, 4, size=n).astype(float)
        for _ in range(int(rng.integers(0, 3))):
            if rng.random() < 0.3:
                v[rng.integers(0, n)] = np.nan
        a = int(rng.integers(0, n))
        b = int(rng.integers(a + 1, n + 1))
        assert A.argmin_argmax(v, a, b) == (a + int(v[a:b].argmin()), a + int(v[a:b].argmax()))
        s = np.sort(rng.integers(0, 6, size=n).astype(float))
        x = float(rng.integers(-1, 7))
        for side in ("left", "right"):
            assert searchsorted(s, x, side == "right") == int(np.searchsorted(s, x, side=side))
        assert searchsorted(np.repeat(s[:, None], 3, axis=1)[:, 1], x, False) == int(np.searchsorted(s, x))
        t = np.sort(rng.uniform(0.0, 3.0, size=n))
        starts, ids = A.bucket_starts(t, 0.25)
        k = np.floor(t / 0.25)
        want = np.concatenate(([0], np.flatnonzero(k[1:] != k[:-1]) + 1))
        np.testing.assert_array_equal(starts, want)
        np.testing.assert_array_equal(ids, k[want])
    rows = rng.normal(size=(50, 15))
    cols = np.array([0, 5, 8], dtype=np.intp)
    np.testing.assert_array_equal(A.gather_columns(rows, cols), rows[:, cols].T)
    p, q, r = rows[:3, :4], rows[10:30, :4], rows[40:, :4]
    np.testing.assert_array_equal(A.concat_rows(p, q), np.concatenate((p, q)))
    got = A.columns_of(p, q, r)
    np.testing.assert_array_equal(got, np.concatenate((p, q, r)).T)
    assert got.flags.c_contiguous
