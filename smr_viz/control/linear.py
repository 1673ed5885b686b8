"""The balance loop linearized at the upright, in closed form.

z = (theta, varphi_dot, theta_dot); varphi itself is cyclic (no term depends on it) and is
left out. Eq. 31 lines 2-3 at the upright give the plant

    M0 [varphi_dd, theta_dd] = [u1, -u1 + h g theta],  M0 = [[a, h r], [h r, b]],

i.e. z_dot = A0 z + B0 u1 (:func:`linear_model`), and every balance law of the simulator is
linear there, u1 = du . z: eq. 19's u_s = k_c u_c + k_d u_d (:func:`cl_row`) with u_c = K_c theta
(eq. 15 linearized: K_c = h g (a + h r) / (sigma D0), D0 = b + a (1 + h r / a)^2 / sigma -
h^2 r^2 / a) and u_d of eq. 18 (linear in the rates, its coefficients taken at theta = 0); or
the LQR baseline's u1 = -K z (:mod:`smr_viz.control.baseline`). The closed loop is
z_dot = (A0 + B0 du) z (:func:`closed_loop`). The tests check it against a finite-difference
Jacobian of the compiled kernels.
"""

from __future__ import annotations

import numpy as np

from ..dynamics import shaped_mass
from ..params import Gains, RobotParams

__all__ = [
    "linear_model",
    "cl_row",
    "cl_rows",
    "closed_loop",
    "balance_linearization",
    "balance_linearizations",
    "balance_eigenvalues",
]


def linear_model(robot: RobotParams) -> tuple[np.ndarray, np.ndarray]:
    """(A0, B0) of z_dot = A0 z + B0 u1 at the upright, z = (theta, varphi_dot, theta_dot)."""
    a, b, h, r, g = robot.a, robot.b, robot.h, robot.r, robot.g
    hr = h * r
    det = a * b - hr * hr
    A0 = np.array([[0.0, 0.0, 1.0], [-hr * h * g / det, 0.0, 0.0], [a * h * g / det, 0.0, 0.0]])
    B0 = np.array([[0.0], [(b + hr) / det], [-(a + hr) / det]])
    return A0, B0


def cl_row(robot: RobotParams, gains: Gains) -> np.ndarray:
    """du of eq. 19 at the upright: u_s = du . (theta, varphi_dot, theta_dot)."""
    a, b, h, r, g = robot.a, robot.b, robot.h, robot.r, robot.g
    sigma = gains.sigma
    hr = h * r
    D0 = b + a * (1.0 + hr / a) ** 2 / sigma - hr * hr / a
    if D0 == 0.0:  # sigma exactly at the lower edge of eq. 17, where u_c of eq. 15 is singular at the upright
        raise ValueError(f"sigma = {sigma!r} is the lower edge of eq. 17's interval: u_c (eq. 15) is singular there")
    Kc = h * g * (a + hr) / (sigma * D0)
    det = a * b - hr * hr
    w1, w2 = (b + hr) / det, -(a + hr) / det  # M0^-1 [1, -1]^T
    _rho, mc12, mc22 = shaped_mass(0.0, robot, sigma)
    v1, v2 = a * w1 + mc12 * w2, mc12 * w1 + mc22 * w2  # M_c M0^-1 [1, -1]^T
    return np.array([gains.k_c * Kc, -gains.k_d * v1, -gains.k_d * v2])


def cl_rows(robot: RobotParams, gains: Gains, sigmas: np.ndarray) -> np.ndarray:
    """:func:`cl_row` for each sigma of ``sigmas`` (one row each, the same arithmetic elementwise); NaN where
    u_c is singular at the upright (sigma exactly at eq. 17's lower edge)."""
    a, b, h, r, g = robot.a, robot.b, robot.h, robot.r, robot.g
    sigma = np.asarray(sigmas, dtype=np.float64)
    hr = h * r
    D0 = b + a * (1.0 + hr / a) ** 2 / sigma - hr * hr / a
    with np.errstate(divide="ignore", invalid="ignore"):
        Kc = np.where(D0 == 0.0, np.nan, h * g * (a + hr) / (sigma * D0))
    det = a * b - hr * hr
    w1, w2 = (b + hr) / det, -(a + hr) / det
    rho = -(1.0 + hr / a) / sigma  # shaped_mass at theta = 0, for every sigma at once
    mc12 = hr + a * rho
    mc22 = b + (sigma + 1.0) * a * rho * rho + 2.0 * rho * hr
    v1, v2 = a * w1 + mc12 * w2, mc12 * w1 + mc22 * w2
    return np.stack([gains.k_c * Kc, -gains.k_d * v1, -gains.k_d * v2], axis=-1)


def closed_loop(robot: RobotParams, du: np.ndarray) -> np.ndarray:
    """A0 + B0 du: the plant at the upright under the linear balance law u1 = du . z."""
    A0, B0 = linear_model(robot)
    return A0 + B0 @ np.asarray(du, dtype=np.float64)[None, :]


def balance_linearization(robot: RobotParams, gains: Gains) -> np.ndarray:
    """A of z_dot = A z, z = (theta, varphi_dot, theta_dot), for the paper's balance law (eq. 19) at the upright."""
    return closed_loop(robot, cl_row(robot, gains))


def balance_linearizations(robot: RobotParams, gains: Gains, sigmas: np.ndarray) -> np.ndarray:
    """:func:`balance_linearization` for each sigma of ``sigmas``: an (n, 3, 3) stack (NaN where singular)."""
    A0, B0 = linear_model(robot)
    rows = cl_rows(robot, gains, sigmas)
    return A0[None, :, :] + B0[None, :, :] * rows[:, None, :]


def balance_eigenvalues(robot: RobotParams, gains: Gains) -> np.ndarray:
    """Eigenvalues of :func:`balance_linearization`, sorted by real part (largest first)."""
    ev = np.linalg.eigvals(balance_linearization(robot, gains))
    return ev[np.argsort(-ev.real)]
