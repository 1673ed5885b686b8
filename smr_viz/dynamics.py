"""The reduced 5-DOF model in matrix form (numpy): the reference implementation.

M_bar(q) zeta_dot + C_bar(q, zeta) zeta + dV_bar(q) = B_bar u   (eq. 30)

with zeta = [psi_dot, varphi_dot, theta_dot], u = [u1, u2], and the kinematics of
eq. 20. This is the physically correct form of docs/paper-notes.md (items 3-5). The
compiled kernels (smr_viz.kernels.dynamics) implement the same equations in scalar form; the
tests check the two against each other and against a sympy derivation from eq. 29.
Dynamics functions take (t, x, u, params) in that order.
"""

from __future__ import annotations

import math

import numpy as np

from .params import RobotParams

__all__ = [
    "mass_matrix",
    "bias_forces",
    "INPUT_MAP",
    "forward_dynamics",
    "kinetic_energy",
    "potential_energy",
    "total_energy",
    "shaped_mass",
    "shaped_energy",
    "input_power",
]

# B_bar of eq. 30 for zeta = [psi_dot, varphi_dot, theta_dot] and u = [u1, u2]:
# u2 acts on yaw, u1 on the wheels and, as reaction, -u1 on the body.
INPUT_MAP = np.array([[0.0, 1.0], [1.0, 0.0], [-1.0, 0.0]])


def mass_matrix(theta: float, robot: RobotParams) -> np.ndarray:
    """M_bar = G^T M G = diag(J + h ell sin^2 th, [[a, h r cos th], [h r cos th, b]]) (eq. 30)."""
    s, c = math.sin(theta), math.cos(theta)
    h, r = robot.h, robot.r
    return np.array(
        [
            [robot.J + h * robot.ell * s * s, 0.0, 0.0],
            [0.0, robot.a, h * r * c],
            [0.0, h * r * c, robot.b],
        ]
    )


def bias_forces(x: np.ndarray, robot: RobotParams) -> np.ndarray:
    """C_bar zeta + dV_bar: Coriolis, centripetal and gravity terms of eq. 31 (corrected)."""
    th, psid, phid, thd = x[4], x[5], x[6], x[7]
    s, c = math.sin(th), math.cos(th)
    h, r, ell, g = robot.h, robot.r, robot.ell, robot.g
    return np.array(
        [
            2.0 * h * ell * psid * thd * s * c + h * r * psid * phid * s,
            -h * r * s * (psid * psid + thd * thd),
            -h * ell * psid * psid * s * c - h * g * s,
        ]
    )


def forward_dynamics(t: float, x: np.ndarray, u: np.ndarray, robot: RobotParams) -> np.ndarray:
    """x_dot = [kinematics (eq. 20); M_bar^-1 (B_bar u - bias)] for x of length 8."""
    del t  # time-invariant
    zeta_dot = np.linalg.solve(mass_matrix(x[4], robot), INPUT_MAP @ np.asarray(u) - bias_forces(x, robot))
    psi, phid = x[2], x[6]
    r = robot.r
    return np.concatenate(
        [
            [r * phid * math.cos(psi), r * phid * math.sin(psi), x[5], phid, x[7]],
            [zeta_dot[0], zeta_dot[1], zeta_dot[2]],
        ]
    )


def kinetic_energy(x: np.ndarray, robot: RobotParams) -> float:
    """T = zeta^T M_bar zeta / 2 (eq. 29 restricted to the constraint, eq. 5)."""
    zeta = np.array([x[5], x[6], x[7]])
    return 0.5 * float(zeta @ mass_matrix(x[4], robot) @ zeta)


def potential_energy(x: np.ndarray, robot: RobotParams) -> float:
    """V = h g cos(theta) (eq. 7)."""
    return robot.h * robot.g * math.cos(x[4])


def total_energy(x: np.ndarray, robot: RobotParams) -> float:
    """E = T + V."""
    return kinetic_energy(x, robot) + potential_energy(x, robot)


def shaped_mass(theta: float, robot: RobotParams, sigma: float) -> tuple[float, float, float]:
    """(rho, M_c12, M_c22) of the shaped mass matrix of eq. 10 at pitch theta.

    M_c = [[a, h r c + a rho], [h r c + a rho, b + (sigma + 1) a rho^2 + 2 rho h r c]] with
    rho = -(1 + h r cos(theta) / a) / sigma (the choice after eq. 14).
    """
    a = robot.a
    hrc = robot.h * robot.r * math.cos(theta)
    rho = -(1.0 + hrc / a) / sigma
    return rho, hrc + a * rho, robot.b + (sigma + 1.0) * a * rho * rho + 2.0 * rho * hrc


def shaped_energy(x: np.ndarray, robot: RobotParams, sigma: float) -> float:
    """E_c of eq. 16: a^-1 J_phi^2 / 2 + (b - a^-1 h^2 r^2 c^2 + sigma a rho^2) th_dot^2 / 2 + h g c."""
    th, phid, thd = x[4], x[6], x[7]
    a, b, h, r = robot.a, robot.b, robot.h, robot.r
    c = math.cos(th)
    rho = shaped_mass(th, robot, sigma)[0]
    J_phi = a * phid + (a * rho + h * r * c) * thd
    return 0.5 * J_phi**2 / a + 0.5 * (b - h * h * r * r * c * c / a + sigma * a * rho * rho) * thd**2 + h * robot.g * c


def input_power(x: np.ndarray, u: np.ndarray) -> float:
    """dE/dt = u1 (varphi_dot - theta_dot) + u2 psi_dot (work of the inputs, eq. 30)."""
    return float(u[0] * (x[6] - x[7]) + u[1] * x[5])
