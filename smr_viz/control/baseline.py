"""A baseline balance controller to compare the controlled Lagrangian against: LQR.

The textbook design for a wheeled inverted pendulum: take the (varphi, theta) subsystem of
eq. 31 linearized at the upright (:func:`smr_viz.control.linear.linear_model`) and
u1 = -K z, z = (theta, varphi_dot, theta_dot), with K from the continuous algebraic Riccati
equation for weights Q, R (Bryson's rule: Q = diag(1/0.1^2, 1/1^2, 1/1^2) for 0.1 rad,
1 rad/s, 1 rad/s; R = 1/10^2 for 10 N m). With the posture law it is combined exactly like
u_s (u1 = u_lqr - u_b1). How it compares with the CL law: README, "Region of attraction and
a baseline".
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ..params import RobotParams
from .linear import closed_loop, linear_model

__all__ = ["lqr_gain", "lqr_linearization", "LQR_Q", "LQR_R"]

LQR_Q = np.diag([1 / 0.1**2, 1.0, 1.0])
LQR_R = np.array([[1 / 10.0**2]])


def lqr_gain(robot: RobotParams, Q: np.ndarray = LQR_Q, R: np.ndarray = LQR_R) -> np.ndarray:
    """K (length 3) minimizing the integral of z^T Q z + R u1^2 for the linear model."""
    A0, B0 = linear_model(robot)
    P = scipy.linalg.solve_continuous_are(A0, B0, Q, R)
    return (np.linalg.solve(R, B0.T @ P)).ravel()


def lqr_linearization(robot: RobotParams) -> np.ndarray:
    """A - B K: the balance loop at the upright under the LQR baseline."""
    return closed_loop(robot, -lqr_gain(robot))
