"""The compiled array helpers that keep the GIL (smr_viz.arrays) against the numpy expressions they replace."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest


@pytest.fixture(autouse=True)
def _compiled_and_free_to_compile() -> Iterator[None]:
    """Each test starts from what a process that is not a live server runs: the compiled loops, free to compile a new
    argument layout. A live app that reached its compiled kernels earlier in this process (another test's) leaves them
    refusing any layout its warm-up did not load (use_compiled(True, loaded_only=True)), and COMPILED called directly
    with one then raises TypeError."""
    from smr_viz import arrays as A

    A.use_compiled(True)
    yield
    A.use_compiled(True)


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


def _same(got: object, want: object) -> None:
    """Equal values, and for arrays the same dtype, shape and memory layout (what numba types a call by)."""
    if isinstance(want, tuple):
        assert isinstance(got, tuple) and len(got) == len(want)
        for g, w in zip(got, want, strict=True):
            _same(g, w)
    elif isinstance(want, np.ndarray):
        assert isinstance(got, np.ndarray)
        assert (got.dtype, got.shape) == (want.dtype, want.shape)
        assert (got.flags.c_contiguous, got.flags.f_contiguous) == (want.flags.c_contiguous, want.flags.f_contiguous)
        np.testing.assert_array_equal(got, want)
    else:
        assert type(got) is type(want) and got == want


def test_the_numpy_stand_ins_return_what_the_compiled_loops_return() -> None:
    """Until the compiled helpers are loaded a live server runs their numpy stand-ins (arrays.NUMPY); an array made by
    one is later handed to the other, so each returns the same values, dtypes and layouts, for C, F and strided inputs."""
    from smr_viz import arrays as A

    rng = np.random.default_rng(5)
    for _ in range(300):
        n, k = int(rng.integers(0, 9)), int(rng.integers(1, 5))
        base = rng.normal(size=(n + 3, k + 2))
        for rows in (base[:n, :k].copy(), np.asfortranarray(base[:n, :k]), base[1 : n + 1, 1 : k + 1]):
            other = np.asfortranarray(rng.normal(size=(int(rng.integers(0, 5)), k)))
            third = rng.normal(size=(2, k))[:, ::-1]
            for name, args in (
                ("concat_rows", (rows, other)),
                ("concat_rows", (other, rows)),
                ("columns_of", (rows, other, third)),
                ("gather_columns", (rows, np.arange(k, dtype=np.intp)[::-1].copy())),
            ):
                _same(getattr(A.NUMPY, name)(*args), getattr(A.COMPILED, name)(*args))
        t = np.sort(rng.uniform(0.0, 2.0, size=n))
        _same(A.NUMPY.bucket_starts(t, 0.3), A.COMPILED.bucket_starts(t, 0.3))
        if n:
            v = rng.integers(0, 3, size=n).astype(float)
            a = int(rng.integers(0, n))
            _same(A.NUMPY.argmin_argmax(v, a, n), A.COMPILED.argmin_argmax(v, a, n))
            _same(A.NUMPY.searchsorted(t, 1.0, True), A.COMPILED.searchsorted(t, 1.0, True))
        cap = n + 2
        buf = rng.normal(size=(cap, 3))
        start, m = int(rng.integers(0, cap)), int(rng.integers(0, cap + 1))
        outs = [np.full((m, 3), np.nan) for _ in range(2)]
        A.NUMPY.copy_ring(buf, start, m, outs[0])
        A.COMPILED.copy_ring(buf, start, m, outs[1])
        _same(outs[0], outs[1])
        pts = int(rng.integers(1, 6))
        xs, ys = rng.normal(size=10), rng.normal(size=10)
        idx = np.sort(rng.integers(0, 10, size=pts)).astype(np.intp)
        segs = [np.full((7, 2, 3), np.nan, dtype=np.float32) for _ in range(2)]
        A.NUMPY.fill_segments(xs, ys, idx, 0.01, segs[0])
        A.COMPILED.fill_segments(xs, ys, idx, 0.01, segs[1])
        _same(segs[0], segs[1])


def test_the_entry_points_follow_the_switch() -> None:
    """arrays.copy_ring & co. run whichever implementation is in use; the switch changes no result."""
    from smr_viz import arrays as A

    rows = np.arange(12.0).reshape(4, 3)
    try:
        for compiled in (False, True):
            A.use_compiled(compiled)
            assert A.compiled_in_use() is compiled
            _same(A.concat_rows(rows, rows[:1]), np.concatenate((rows, rows[:1])))
    finally:
        A.use_compiled(True)


def test_loaded_only_runs_numpy_for_argument_types_not_compiled_yet() -> None:
    """With loaded_only (the live server once its compiled helpers are loaded) a call with argument types the helper
    was never compiled for runs the numpy stand-in: the same result, and nothing compiled in the caller's thread."""
    from smr_viz import arrays as A

    a = np.arange(6.0).reshape(3, 2)
    A.concat_rows(a, a)  # (C, C) compiled
    odd = np.arange(8).reshape(4, 2)[::-1]  # int64, strided: argument types no other test uses
    odd.setflags(write=False)
    known = list(A.COMPILED.concat_rows.signatures)
    try:
        A.use_compiled(True, loaded_only=True)
        _same(A.concat_rows(a, odd), A.NUMPY.concat_rows(a, odd))
        assert A.COMPILED.concat_rows.signatures == known
    finally:
        A.use_compiled(True)
    _same(A.concat_rows(a, odd), A.NUMPY.concat_rows(a, odd))  # compiling is allowed again
    assert len(A.COMPILED.concat_rows.signatures) == len(known) + 1
