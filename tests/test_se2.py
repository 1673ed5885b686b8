"""Property tests of smr_viz.se2 (group axioms, exp/log round trips, eq. 21) and its agreement with the kernels."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from smr_viz import se2
from smr_viz.kernels import trig
from smr_viz.kernels.posture import alpha_and_derivative, posture_terms, wrap_angle
from smr_viz.model import Posture, kernel_params
from smr_viz.params import Gains, RobotParams, SimConfig

SETTINGS = settings(deadline=None, max_examples=150)

_coord = st.floats(-10.0, 10.0, allow_nan=False)


def _angle_in_domain() -> st.SearchStrategy[float]:
    """psi in (-pi, pi]: -pi itself is excluded (log maps it to +pi)."""
    return st.floats(-math.pi, math.pi, allow_nan=False).filter(lambda a: a > -math.pi)


# Samplers of exponential coordinates eta = [psi, s_x, s_y] with psi in (-pi, pi].
ETA_UNIFORM = st.tuples(_angle_in_domain(), _coord, _coord).map(np.array)
ETA_NEAR_IDENTITY = st.tuples(*(st.floats(-1e-7, 1e-7, allow_nan=False),) * 3).map(np.array)
ETA_NEAR_PI = st.tuples(
    st.one_of(
        st.floats(0.0, 1e-6).map(lambda d: math.pi - d),
        st.floats(1e-12, 1e-6).map(lambda d: -math.pi + d),
    ),
    _coord,
    _coord,
).map(np.array)


def _exp_of_randn(seed: int) -> np.ndarray:
    return se2.exp(np.random.default_rng(seed).standard_normal(3))


# Samplers of group elements P = [psi, x, y] (the three of jaxlie's tests plus near +-pi).
P_UNIFORM = st.tuples(st.floats(-math.pi, math.pi, allow_nan=False), _coord, _coord).map(np.array)
P_EXP_RANDN = st.integers(0, 2**32 - 1).map(_exp_of_randn)
P_NEAR_IDENTITY = ETA_NEAR_IDENTITY.map(se2.exp)
P_NEAR_PI = st.tuples(
    st.one_of(st.floats(0.0, 1e-6).map(lambda d: math.pi - d), st.floats(0.0, 1e-6).map(lambda d: -math.pi + d)),
    _coord,
    _coord,
).map(np.array)

GROUP_SAMPLERS = {
    "uniform": P_UNIFORM,
    "exp_randn": P_EXP_RANDN,
    "near_identity": P_NEAR_IDENTITY,
    "near_pi": P_NEAR_PI,
}
ALGEBRA_SAMPLERS = {"uniform": ETA_UNIFORM, "near_identity": ETA_NEAR_IDENTITY, "near_pi": ETA_NEAR_PI}


def _hat(eta: np.ndarray) -> np.ndarray:
    """eta-hat of eq. 21: [[0, -psi, s_x], [psi, 0, s_y], [0, 0, 0]]."""
    psi, sx, sy = eta
    return np.array([[0.0, -psi, sx], [psi, 0.0, sy], [0.0, 0.0, 0.0]])


def _assert_same_element(P: np.ndarray, Q: np.ndarray, tol: float = 1e-10) -> None:
    scale = max(1.0, float(np.max(np.abs(P[..., 1:]))), float(np.max(np.abs(Q[..., 1:]))))
    np.testing.assert_allclose(se2.matrix(P), se2.matrix(Q), rtol=0, atol=tol * scale)


@pytest.mark.parametrize("sampler", GROUP_SAMPLERS.values(), ids=GROUP_SAMPLERS.keys())
@SETTINGS
@given(data=st.data())
def test_exp_of_log_is_identity_map(sampler: st.SearchStrategy[np.ndarray], data: st.DataObject) -> None:
    P = data.draw(sampler)
    eta = se2.log(P)
    assert np.all(np.isfinite(eta))
    assert -math.pi < eta[0] <= math.pi
    _assert_same_element(se2.exp(eta), P)


@pytest.mark.parametrize("sampler", ALGEBRA_SAMPLERS.values(), ids=ALGEBRA_SAMPLERS.keys())
@SETTINGS
@given(data=st.data())
def test_log_of_exp_is_identity_map(sampler: st.SearchStrategy[np.ndarray], data: st.DataObject) -> None:
    eta = data.draw(sampler)
    back = se2.log(se2.exp(eta))
    assert back[0] == pytest.approx(eta[0], abs=1e-12)
    scale = max(1.0, float(np.max(np.abs(eta[1:]))))
    np.testing.assert_allclose(back[1:], eta[1:], rtol=0, atol=1e-10 * scale)


@pytest.mark.parametrize("sampler", ALGEBRA_SAMPLERS.values(), ids=ALGEBRA_SAMPLERS.keys())
@SETTINGS
@given(data=st.data())
def test_exp_is_the_matrix_exponential(sampler: st.SearchStrategy[np.ndarray], data: st.DataObject) -> None:
    """Independent of the V-matrix formula: scipy's expm of eta-hat (eq. 21)."""
    eta = data.draw(sampler)
    g = scipy.linalg.expm(_hat(eta))
    scale = max(1.0, float(np.max(np.abs(eta[1:]))))
    np.testing.assert_allclose(se2.matrix(se2.exp(eta)), g, rtol=0, atol=1e-11 * scale)


@pytest.mark.parametrize("sampler", GROUP_SAMPLERS.values(), ids=GROUP_SAMPLERS.keys())
@SETTINGS
@given(data=st.data())
def test_log_is_the_matrix_logarithm_of_eq21(sampler: st.SearchStrategy[np.ndarray], data: st.DataObject) -> None:
    """s = A^-1(psi) p with A = V(psi): A^-1 p solved as a linear system from the exp formula."""
    P = data.draw(sampler)
    psi = float(se2.wrap_angle(P[0]))
    if abs(psi) < 1e-3:  # V(psi) = I + O(psi): the direct solve is exact enough only away from 0
        V = np.array([[1.0 - psi * psi / 6, -psi / 2], [psi / 2, 1.0 - psi * psi / 6]])
    else:
        V = np.array([[math.sin(psi), math.cos(psi) - 1.0], [1.0 - math.cos(psi), math.sin(psi)]]) / psi
    s = np.linalg.solve(V, P[1:])
    np.testing.assert_allclose(se2.log(P)[1:], s, rtol=0, atol=1e-9 * max(1.0, float(np.max(np.abs(P[1:])))))


@pytest.mark.parametrize("sampler", GROUP_SAMPLERS.values(), ids=GROUP_SAMPLERS.keys())
@SETTINGS
@given(data=st.data())
def test_group_axioms(sampler: st.SearchStrategy[np.ndarray], data: st.DataObject) -> None:
    a, b, c = data.draw(sampler), data.draw(sampler), data.draw(sampler)
    e = se2.identity()
    _assert_same_element(se2.compose(a, e), a)
    _assert_same_element(se2.compose(e, a), a)
    _assert_same_element(se2.compose(a, se2.inverse(a)), e)
    _assert_same_element(se2.compose(se2.inverse(a), a), e)
    _assert_same_element(se2.compose(se2.compose(a, b), c), se2.compose(a, se2.compose(b, c)), tol=1e-9)
    _assert_same_element(se2.inverse(se2.inverse(a)), a)
    np.testing.assert_allclose(se2.matrix(se2.compose(a, b)), se2.matrix(a) @ se2.matrix(b), rtol=0, atol=1e-12 * 100)
    np.testing.assert_allclose(se2.matrix(se2.inverse(a)), np.linalg.inv(se2.matrix(a)), rtol=0, atol=1e-11)
    _assert_same_element(se2.from_matrix(se2.matrix(a)), a)
    for P in (se2.compose(a, b), se2.inverse(a), se2.from_matrix(se2.matrix(a))):
        assert -math.pi < P[0] <= math.pi


@SETTINGS
@given(eta=ETA_UNIFORM, t1=st.floats(-1.0, 1.0), t2=st.floats(-1.0, 1.0))
def test_one_parameter_subgroup(eta: np.ndarray, t1: float, t2: float) -> None:
    """exp(t1 eta) exp(t2 eta) = exp((t1 + t2) eta)."""
    _assert_same_element(se2.compose(se2.exp(t1 * eta), se2.exp(t2 * eta)), se2.exp((t1 + t2) * eta), tol=1e-9)


def test_angle_wrapping_and_boundary() -> None:
    assert se2.wrap_angle(-math.pi) == math.pi
    assert se2.wrap_angle(math.pi) == math.pi
    assert se2.wrap_angle(3 * math.pi) == pytest.approx(math.pi)
    assert se2.wrap_angle(-3 * math.pi / 2) == pytest.approx(math.pi / 2)
    # at psi = pi: alpha = 0, A^-1 = [[0, pi/2], [-pi/2, 0]]
    np.testing.assert_allclose(se2.log([math.pi, 1.0, 2.0]), [math.pi, math.pi, -math.pi / 2], atol=1e-15)
    # -pi and +pi are the same element; log gives the +pi representative
    np.testing.assert_array_equal(se2.log([-math.pi, 1.0, 2.0]), se2.log([math.pi, 1.0, 2.0]))
    assert se2.from_matrix(se2.matrix([-math.pi, 0.0, 0.0]))[0] == math.pi


def test_small_angle_branches_are_exact_and_nan_free() -> None:
    for psi in (0.0, -0.0, 1e-300, 5e-324, 1e-12, -1e-7, 0.049999, 0.05, 0.050001):
        eta = se2.log([psi, 3.0, -4.0])
        assert np.all(np.isfinite(eta)), psi
        _assert_same_element(se2.exp(eta), np.array([psi, 3.0, -4.0]), tol=1e-14)
    np.testing.assert_array_equal(se2.log([0.0, 3.0, -4.0]), [0.0, 3.0, -4.0])
    np.testing.assert_array_equal(se2.exp([0.0, 3.0, -4.0]), [0.0, 3.0, -4.0])
    # the series and the closed form agree across the branch boundary |psi| = 0.05
    for edge in (0.05, -0.05):
        below, above = np.nextafter(edge, 0.0), edge
        assert se2.alpha(below) == pytest.approx(se2.alpha(above), abs=2e-16)
        np.testing.assert_allclose(se2.exp([below, 1.0, 1.0])[1:], se2.exp([above, 1.0, 1.0])[1:], atol=3e-16)


def test_vectorised_over_leading_axes() -> None:
    rng = np.random.default_rng(1)
    P = se2.exp(rng.standard_normal((4, 5, 3)))
    Q = se2.exp(rng.standard_normal((4, 5, 3)))
    eta = se2.log(P)
    assert eta.shape == (4, 5, 3) and se2.matrix(P).shape == (4, 5, 3, 3)
    for i in range(4):
        for j in range(5):
            np.testing.assert_array_equal(eta[i, j], se2.log(P[i, j]))
            np.testing.assert_array_equal(se2.compose(P, Q)[i, j], se2.compose(P[i, j], Q[i, j]))
            np.testing.assert_array_equal(se2.inverse(P)[i, j], se2.inverse(P[i, j]))
    # broadcasting one element against many
    np.testing.assert_allclose(se2.compose(P[0, 0], Q), se2.compose(np.broadcast_to(P[0, 0], Q.shape), Q))
    with pytest.raises(ValueError, match="length 3"):
        se2.log([1.0, 2.0])
    with pytest.raises(ValueError, match="3, 3"):
        se2.from_matrix(np.eye(2))


# ---- agreement with the compiled kernels ------------------------------------------------------------------------
_ANGLES = st.floats(-1e4, 1e4) | st.sampled_from(
    [math.pi, -math.pi, math.nextafter(math.pi, 0), math.nextafter(-math.pi, 0), 3 * math.pi, -3 * math.pi, 0.0, -0.0]
)


@settings(deadline=None, max_examples=500)
@given(a=_ANGLES)
def test_one_angle_wrap_host_scalar_host_array_and_compiled_agree_bit_for_bit(a: float) -> None:
    """se2.wrap_angle (for a float and for an array) and its compiled twin kernels.posture.wrap_angle."""
    w = se2.wrap_angle(a)
    assert isinstance(w, float) and -math.pi < w <= math.pi
    assert w == float(se2.wrap_angle(np.array([a]))[0]) == wrap_angle(a)
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-11) and math.isclose(
        math.sin(w), math.sin(a), abs_tol=1e-11
    )


def test_kernel_alpha_agrees_with_se2_and_finite_differences() -> None:
    h = 1e-6
    for psi in np.concatenate([np.linspace(-3.1, 3.1, 63), [0.0, 1e-9, -0.049, 0.051, 0.0499999, 0.0500001]]):
        a_k, da_k = alpha_and_derivative(float(psi), *trig.sincos(0.5 * float(psi)))
        assert a_k == pytest.approx(float(se2.alpha(psi)), rel=1e-14, abs=1e-15)
        if abs(psi) < 0.05:  # the same series, term for term
            assert a_k == float(se2.alpha(psi))
        fd = (float(se2.alpha(psi + h)) - float(se2.alpha(psi - h))) / (2 * h)
        assert da_k == pytest.approx(fd, abs=1e-8)


@settings(deadline=None, max_examples=200)
@given(
    P=st.tuples(st.floats(-3.1, 3.1), _coord, _coord),
    goal=st.tuples(st.floats(-3.1, 3.1), st.floats(-5.0, 5.0), st.floats(-5.0, 5.0)),
)
def test_kernel_posture_terms_use_the_se2_log_of_the_goal_error(
    P: tuple[float, float, float], goal: tuple[float, float, float]
) -> None:
    """posture_terms' s (eq. 21) equals se2.log(g_d^-1 g): s_x from xi_bar_1 = -s_x / r, s_y from psi~ and F.

    With the guard radius eps = 0 the kernel's psi~ is the unguarded -arctan(s_y / s_x) (eq. 22), so
    s_y = -s_x tan(psi~) and |s|^2 = F - psi^2 / kappa - (k_F + 1) psi~^2 (eq. 23).
    """
    robot, gains = RobotParams(), Gains()
    p = kernel_params(robot, gains, SimConfig(), Posture(psi=goal[0], x=goal[1], y=goal[2]))._replace(posture_eps=0.0)
    x = np.array([P[1], P[2], P[0], 0.3, 0.1, 0.7, -1.2, 0.4])
    xb1, xb2, _xb1d, _xb2d, _g1, _g2, F = posture_terms(x, p)
    eta = se2.log(se2.compose(se2.inverse(np.array(goal)), np.array(P)))
    psi_e, sx, sy = eta
    assert -xb1 * robot.r == pytest.approx(sx, abs=1e-10)
    pt = (-xb2 - psi_e) / gains.kappa
    ss = F - psi_e**2 / gains.kappa - (gains.k_F + 1.0) * pt**2
    assert ss == pytest.approx(sx * sx + sy * sy, rel=1e-8, abs=1e-8)
    # Near s = 0 the direction of s, and near s_x = 0 the branch of arctan, are decided by rounding
    # (the kernel and se2 round differently); compare psi~ away from these switching surfaces.
    if math.hypot(sx, sy) > 1e-6 and abs(sx) > 1e-9:
        assert pt == pytest.approx(-math.atan(sy / sx), abs=1e-8)
