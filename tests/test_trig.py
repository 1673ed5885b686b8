"""The kernels' own sin, cos and atan (smr_viz.kernels.trig) against the C library's (math.*).

They replace libm in the compiled kernels so that the batched stepper vectorizes; the
claim is that they are within 1 ulp of libm (both are within 1 ulp of the true value,
so they may differ by at most that) wherever a run can take them, and behave like libm
at zero, infinity and NaN.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from smr_viz.kernels import trig


def ulps(a: float, b: float) -> int:
    """How many representable doubles lie between a and b (0: equal; +0 and -0 count as equal)."""
    ia, ib = (int(np.float64(v).view(np.int64)) for v in (a, b))
    # map the sign-magnitude bit patterns onto one increasing integer line
    ia = ia if ia >= 0 else -(ia & 0x7FFFFFFFFFFFFFFF)
    ib = ib if ib >= 0 else -(ib & 0x7FFFFFFFFFFFFFFF)
    return abs(ia - ib)


def _samples(seed: int, lo: float, hi: float, n: int) -> list[float]:
    return np.random.default_rng(seed).uniform(lo, hi, n).tolist()


@pytest.mark.parametrize(
    ("lo", "hi"),
    [(-1e-6, 1e-6), (-math.pi / 4, math.pi / 4), (-10.0, 10.0), (-1e3, 1e3), (-1e6, 1e6)],
)
def test_sin_and_cos_are_within_one_ulp_of_libm(lo: float, hi: float) -> None:
    worst = 0
    for x in _samples(1, lo, hi, 4000):
        s, c = trig.sincos(x)
        worst = max(worst, ulps(s, math.sin(x)), ulps(c, math.cos(x)))
        assert (s, c) == (trig.sin(x), trig.cos(x))
    assert worst <= 1


def test_sin_and_cos_at_multiples_of_a_quarter_turn_and_at_the_quadrant_edges() -> None:
    # n pi/2 and the points where the reduction changes n: the polynomial's ends, +-pi/4 about each
    for k in range(-40, 41):
        for x in (k * math.pi / 2, k * math.pi / 2 + math.pi / 4, np.nextafter(k * math.pi / 2 + math.pi / 4, 0.0)):
            x = float(x)
            s, c = trig.sincos(x)
            assert ulps(s, math.sin(x)) <= 1 and ulps(c, math.cos(x)) <= 1, x


@settings(max_examples=2000, deadline=None)
@given(st.floats(min_value=-1.6e6, max_value=1.6e6, allow_nan=False))
def test_sin_and_cos_of_any_angle_a_run_can_reach(x: float) -> None:
    s, c = trig.sincos(x)
    assert ulps(s, math.sin(x)) <= 1
    assert ulps(c, math.cos(x)) <= 1


@settings(max_examples=2000, deadline=None)
@given(st.floats(allow_nan=False, allow_infinity=False))
def test_atan_of_any_finite_double(x: float) -> None:
    assert ulps(trig.atan(x), math.atan(x)) <= 1


@pytest.mark.parametrize("lo", [-40.0, -20.0, -5.0, -1.0, 0.0, 1.0, 5.0, 20.0])
def test_atan_over_every_magnitude(lo: float) -> None:
    # |x| = exp(u), u in [lo, lo + 20]: every reduction interval and both tails, both signs
    u = np.array(_samples(2, lo, lo + 20.0, 2000))
    xs = (np.exp(u) * np.where(np.arange(len(u)) % 2 == 0, 1.0, -1.0)).tolist()
    assert max(ulps(trig.atan(x), math.atan(x)) for x in xs) <= 1


def test_atan_at_the_reduction_points() -> None:
    for a in (0.4375, 0.6875, 1.1875, 2.4375, 0.5, 1.0, 1.5):
        for x in (a, float(np.nextafter(a, 0.0)), float(np.nextafter(a, 10.0))):
            for sx in (x, -x):
                assert ulps(trig.atan(sx), math.atan(sx)) <= 1, sx


def test_special_values_behave_like_libm() -> None:
    for x in (0.0, -0.0):
        s, c = trig.sincos(x)
        assert s == 0.0 and math.copysign(1.0, s) == math.copysign(1.0, x)
        assert c == 1.0
        t = trig.atan(x)
        assert t == 0.0 and math.copysign(1.0, t) == math.copysign(1.0, x)
    for x in (math.inf, -math.inf, math.nan):
        assert all(math.isnan(v) for v in trig.sincos(x))
    assert math.isnan(trig.atan(math.nan))
    assert trig.atan(math.inf) == math.atan(math.inf) == math.pi / 2
    assert trig.atan(-math.inf) == -math.pi / 2
    assert trig.atan(1.0) == math.atan(1.0)
    assert trig.sincos(1e-300) == (1e-300, 1.0)


def test_the_ulp_measure_itself() -> None:
    assert ulps(1.0, 1.0) == 0
    assert ulps(1.0, float(np.nextafter(1.0, 2.0))) == 1
    assert ulps(0.0, -0.0) == 0
    assert ulps(float(np.nextafter(0.0, 1.0)), float(np.nextafter(0.0, -1.0))) == 2
    assert ulps(1.0, 1.0 + 4 * 2.0**-52) == 4
