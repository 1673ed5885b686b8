"""A baseline balance controller to compare the controlled Lagrangian against: LQR.

The textbook design for a wheeled inverted pendulum: linearize the (varphi, theta)
subsystem of eq. 31 at the upright,

    M0 [varphi_dd, theta_dd] = [u1, -u1 + h g theta],  M0 = [[a, h r], [h r, b]],

and take u1 = -K z, z = (theta, varphi_dot, theta_dot), with K from the continuous
algebraic Riccati equation for weights Q, R (Bryson's rule: Q = diag(1/0.1^2, 1/1^2,
1/1^2) for 0.1 rad, 1 rad/s, 1 rad/s; R = 1/10^2 for 10 N m). With the posture law
it is combined exactly like u_s (u1 = u_lqr - u_b1).

What the comparison shows (``smr-viz roa --set balance=lqr``; 31 x 21 grid, theta0 in
[-1.5, 1.5], theta_dot0 in [-10, 10], 5 s): with unbounded torque this LQR settles
98 % of the grid against 90 % for the paper's CL gains (it simply pushes harder);
with |u1| <= 10, 30, 60 N m the CL law keeps the larger region (22/60/82 % against
20/57/79 %). With the posture law, the LQR parks in parallel parking but falls in the
switching scenario, where the CL law copes.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ..params import RobotParams

__all__ = ["linear_model", "lqr_gain", "LQR_Q", "LQR_R"]

LQR_Q = np.diag([1 / 0.1**2, 1.0, 1.0])
LQR_R = np.array([[1 / 10.0**2]])


def linear_model(robot: RobotParams) -> tuple[np.ndarray, np.ndarray]:
    """(A0, B0) of z_dot = A0 z + B0 u1 at the upright, z = (theta, varphi_dot, theta_dot)."""
    a, b, h, r, g = robot.a, robot.b, robot.h, robot.r, robot.g
    hr = h * r
    det = a * b - hr * hr
    A0 = np.array([[0.0, 0.0, 1.0], [-hr * h * g / det, 0.0, 0.0], [a * h * g / det, 0.0, 0.0]])
    B0 = np.array([[0.0], [(b + hr) / det], [-(a + hr) / det]])
    return A0, B0


def lqr_gain(robot: RobotParams, Q: np.ndarray = LQR_Q, R: np.ndarray = LQR_R) -> np.ndarray:
    """K (length 3) minimizing the integral of z^T Q z + R u1^2 for the linear model."""
    A0, B0 = linear_model(robot)
    P = scipy.linalg.solve_continuous_are(A0, B0, Q, R)
    return (np.linalg.solve(R, B0.T @ P)).ravel()
