"""Posture: the SE(2) logarithmic feedback (eqs. 21-23) and its backstepping (eq. 28) as scalar code.

The host-side SE(2) is :mod:`smr_viz.se2` (exp, log, compose, the angle wrap); the functions here
are its compiled twins for one posture at a time, tested equal to it.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit_inline
from .trig import atan, sincos

__all__ = ["wrap_angle", "alpha_and_derivative", "posture_error", "posture_terms", "backstepping_input"]


@njit_inline
def wrap_angle(a):
    """a wrapped to (-pi, pi]: the compiled twin of :func:`smr_viz.se2.wrap_angle` (same formula)."""
    w = a - 2.0 * math.pi * np.ceil((a - math.pi) / (2.0 * math.pi))  # np.ceil: a float (math.ceil gives an int)
    # rounding in the division can land one ulp outside (-pi, pi] (e.g. a = -pi + 1 ulp): fold back
    if w > math.pi:
        w -= 2.0 * math.pi
    elif w <= -math.pi:
        w += 2.0 * math.pi
    return w


@njit_inline
def alpha_and_derivative(psi, sz, cz):
    """alpha(psi) = (psi/2) cot(psi/2) of eq. 21 and d alpha / d psi, given (sz, cz) = sincos(psi/2).

    NaN-free at 0 (a series below |psi| = 0.05).
    """
    p2 = psi * psi
    series_alpha = 1.0 - p2 / 12.0 - p2 * p2 / 720.0 - p2 * p2 * p2 / 30240.0
    series_dalpha = -psi / 6.0 - psi * p2 / 180.0 - psi * p2 * p2 / 5040.0 - psi * p2 * p2 * p2 / 151200.0
    z = 0.5 * psi
    small = abs(psi) < 0.05
    s = 1.0 if small else sz  # both forms are computed (a select, not a branch); no 0 / 0 at psi = 0
    cot = cz / s
    if small:
        return series_alpha, series_dalpha
    return z * cot, 0.5 * cot - 0.5 * z / (s * s)


@njit_inline
def posture_error(x, y, psi, p):
    """g_d^-1 g as (psi_e, x_e, y_e): the posture seen from the goal frame.

    READING: the paper steers to the identity; for a goal g_d we use the
    left-invariant error g_d^-1 g, which obeys the same kinematics (eq. 20).
    """
    gpsi = p.goal_psi
    dx = x - p.goal_x
    dy = y - p.goal_y
    sg, cg = sincos(gpsi)
    return wrap_angle(psi - gpsi), cg * dx + sg * dy, -sg * dx + cg * dy


@njit_inline
def posture_terms(x, p):
    """The kinematic law and its Lyapunov terms at state x.

    Returns (xb1, xb2, xb1_dot, xb2_dot, g1, g2, F):
      xi_bar = -[s_x / r, psi + kappa psi~] (eq. 22 in vartheta = [varphi_dot, psi_dot]
               units; READING, docs/paper-notes.md item 11: the 1/r),
      xi_bar_dot = (d xi_bar / dP) B vartheta along the current motion,
      [g1, g2] = (dF/dP) B with F of eq. 23, and F itself.
    READING (docs/paper-notes.md): psi~ = -arctan(s_y / s_x), principal value (backward
    driving allowed), s_x = 0 taken as +0; psi~ = 0 at s = 0. The law is singular at
    s = 0 (grad psi~ ~ 1/|s|): we use psi~_g = w psi~ with w = |s|^2 / (|s|^2 + eps^2),
    which equals psi~ away from the goal and makes every term bounded near it.
    """
    r = p.r
    kappa = p.kappa
    kF1 = p.k_F + 1.0
    eps2 = p.posture_eps * p.posture_eps
    psi, xe, ye = posture_error(x[0], x[1], x[2], p)
    half = 0.5 * psi
    sz, cz = sincos(half)
    alpha, dalpha = alpha_and_derivative(psi, sz, cz)
    # sin and cos of psi_e from those of psi_e / 2 (one sincos less per evaluation)
    spsi = 2.0 * sz * cz
    cpsi = 1.0 - 2.0 * sz * sz
    # s = A^-1(psi) p, eq. 21, and its partials w.r.t. (psi, x_e, y_e)
    sx = alpha * xe + half * ye
    sy = -half * xe + alpha * ye
    dsx_p = dalpha * xe + 0.5 * ye
    dsx_x = alpha
    dsx_y = half
    dsy_p = -0.5 * xe + dalpha * ye
    dsy_x = -half
    dsy_y = alpha
    ss = sx * sx + sy * sy
    if ss == 0.0:
        pt = 0.0
        dpt_p = 0.0
        dpt_x = 0.0
        dpt_y = 0.0
    else:
        if sx == 0.0:
            raw = -math.copysign(0.5 * math.pi, sy)
        else:
            raw = -atan(sy / sx)
        den = ss + eps2
        # d(w psi~) = w d psi~ + psi~ dw; w d psi~ = -(sx dsy - sy dsx) / den
        q = raw * 2.0 * eps2 / (den * den)
        dpt_p = -(sx * dsy_p - sy * dsx_p) / den + q * (sx * dsx_p + sy * dsy_p)
        dpt_x = -(sx * dsy_x - sy * dsx_x) / den + q * (sx * dsx_x + sy * dsy_x)
        dpt_y = -(sx * dsy_y - sy * dsx_y) / den + q * (sx * dsx_y + sy * dsy_y)
        pt = raw * ss / den
    # xi_bar (eq. 28, with the 1/r of docs/paper-notes.md item 11)
    xb1 = -sx / r
    xb2 = -(psi + kappa * pt)
    # its rate along the motion: psi_e' = psi_dot, p_e' = r varphi_dot [cos psi_e, sin psi_e]
    psid = x[5]
    v = r * x[6]
    dxe = v * cpsi
    dye = v * spsi
    sx_dot = dsx_p * psid + dsx_x * dxe + dsx_y * dye
    pt_dot = dpt_p * psid + dpt_x * dxe + dpt_y * dye
    xb1_dot = -sx_dot / r
    xb2_dot = -(psid + kappa * pt_dot)
    # F of eq. 23 and its gradient
    F = psi * psi / kappa + ss + kF1 * pt * pt
    dF_p = 2.0 * psi / kappa + 2.0 * (sx * dsx_p + sy * dsy_p) + 2.0 * kF1 * pt * dpt_p
    dF_x = 2.0 * (sx * dsx_x + sy * dsy_x) + 2.0 * kF1 * pt * dpt_x
    dF_y = 2.0 * (sx * dsx_y + sy * dsy_y) + 2.0 * kF1 * pt * dpt_y
    # (dF/dP) B with B of eq. 27: columns varphi_dot and psi_dot
    g1 = r * (dF_x * cpsi + dF_y * spsi)
    g2 = dF_p
    return xb1, xb2, xb1_dot, xb2_dot, g1, g2, F


@njit_inline
def backstepping_input(x, p):
    """u_b of eq. 28: A^-1 (xi_bar_dot - ((dF/dP) B)^T - k_b (vartheta - xi_bar)).

    A = D M^-1 D^-1 = diag(1/c3, 1/c4) (docs/paper-notes.md item 13), vartheta = [varphi_dot, psi_dot].
    """
    xb1, xb2, xb1_dot, xb2_dot, g1, g2, _F = posture_terms(x, p)
    kb = p.k_b
    ub1 = p.c3 * (xb1_dot - g1 - kb * (x[6] - xb1))
    ub2 = p.c4 * (xb2_dot - g2 - kb * (x[5] - xb2))
    return ub1, ub2
