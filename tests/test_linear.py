"""The balance loop linearized at the upright (smr_viz.control.linear) against the compiled kernels."""

import numpy as np
import pytest

from smr_viz.control.baseline import lqr_gain, lqr_linearization
from smr_viz.control.linear import balance_eigenvalues, balance_linearization, cl_row, closed_loop, linear_model
from smr_viz.dynamics import shaped_mass
from smr_viz.kernels.control import closed_loop_rhs, input_parts
from smr_viz.kernels.dynamics import shaped_mass as compiled_shaped_mass
from smr_viz.model import kernel_params
from smr_viz.params import Gains, RobotParams, SimConfig


def fd_jacobian(robot, gains, balance="cl"):
    """(A, du) by central differences of the compiled closed loop u1 = u_s alone at the upright."""
    p = kernel_params(robot, gains, SimConfig(controller="balance", balance=balance))

    def f(z):
        x = np.zeros(8)
        x[4], x[6], x[7] = z
        out = np.empty(8)
        closed_loop_rhs(x, p, out)
        return out[[4, 6, 7]], input_parts(x, p)[0]

    h = 1e-6
    cols = [(f(h * e), f(-h * e)) for e in np.eye(3)]
    A = np.array([(fp[0] - fm[0]) / (2 * h) for fp, fm in cols]).T
    du = np.array([(fp[1] - fm[1]) / (2 * h) for fp, fm in cols])
    return A, du


GAINS = [Gains(), Gains(k_c=1, k_d=0), Gains(sigma=-0.6, k_c=3, k_d=2), Gains(sigma=-0.05, k_d=5.0)]
ROBOTS = [RobotParams(), RobotParams(m_b=40.0, ell=0.8, r=0.35), RobotParams(m_w=0.5, m_b=2.0, r=0.05, ell=0.1)]


@pytest.mark.parametrize("gains", GAINS)
@pytest.mark.parametrize("robot", ROBOTS)
def test_linearization_equals_a_finite_difference_jacobian_of_the_kernels(robot, gains):
    A_fd, du_fd = fd_jacobian(robot, gains)
    assert np.allclose(balance_linearization(robot, gains), A_fd, rtol=1e-6, atol=1e-6 * np.abs(A_fd).max())
    assert np.allclose(cl_row(robot, gains), du_fd, rtol=1e-6, atol=1e-6 * np.abs(du_fd).max())


@pytest.mark.parametrize("robot", ROBOTS)
def test_lqr_linearization_equals_the_kernels(robot):
    A_fd, du_fd = fd_jacobian(robot, Gains(), "lqr")
    assert np.allclose(lqr_linearization(robot), A_fd, rtol=1e-6, atol=1e-6 * np.abs(A_fd).max())
    assert np.allclose(-lqr_gain(robot), du_fd, rtol=1e-6)


def test_the_stack_over_sigma_is_the_loop_at_each_sigma_bit_for_bit():
    from smr_viz.control.linear import balance_linearizations

    sigmas = -np.logspace(3, -3, 97)
    for gains in (Gains(), Gains(k_c=1.0, k_d=0.0), Gains(k_d=5.0, k_c=30.0)):
        stack = balance_linearizations(ROBOTS[0], gains, sigmas)
        for s, A in zip(sigmas, stack, strict=True):
            np.testing.assert_array_equal(A, balance_linearization(ROBOTS[0], gains.replace(sigma=float(s))))
    # at eq. 17's lower edge (exactly singular for this robot) the scalar form refuses and the stack says NaN
    from smr_viz.params import sigma_interval_eq17

    robot = RobotParams(m_b=15.0, ell=0.5)
    edge = sigma_interval_eq17(robot)[0]
    assert np.isnan(balance_linearizations(robot, Gains(), np.array([edge]))).any()
    with pytest.raises(ValueError, match="lower edge"):
        balance_linearization(robot, Gains(sigma=edge))


def test_the_open_loop_is_the_plant_alone():
    A0, _ = linear_model(RobotParams())
    assert np.array_equal(closed_loop(RobotParams(), np.zeros(3)), A0)
    assert np.allclose(balance_linearization(RobotParams(), Gains(k_c=0.0, k_d=0.0)), A0, atol=1e-12)


def test_eigenvalues_are_sorted_by_real_part():
    ev = balance_eigenvalues(RobotParams(), Gains())
    assert list(ev.real) == sorted(ev.real, reverse=True)
    assert sorted(ev.real) == pytest.approx([-171.16, -1.2109, -1.2109], abs=0.01)


@pytest.mark.parametrize("theta", [0.0, 0.3, -1.2, 2.5])
@pytest.mark.parametrize("sigma", [-0.2, -0.01, -3.0])
def test_the_compiled_shaped_mass_is_the_host_one(theta, sigma):
    robot = RobotParams()
    p = kernel_params(robot, Gains(sigma=sigma), SimConfig())
    assert compiled_shaped_mass(robot.h * robot.r * np.cos(theta), p) == shaped_mass(theta, robot, sigma)
    rho, mc12, mc22 = shaped_mass(theta, robot, sigma)
    # eq. 10: M_c12 = h r cos th + a rho, M_c22 = b + (sigma + 1) a rho^2 + 2 rho h r cos th
    hrc = robot.h * robot.r * np.cos(theta)
    assert mc12 == pytest.approx(hrc + robot.a * rho)
    assert mc22 == pytest.approx(robot.b + (sigma + 1) * robot.a * rho**2 + 2 * rho * hrc)
