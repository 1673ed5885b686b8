"""Balance: the controlled-Lagrangian law (eqs. 15, 18, 19), or the LQR baseline in its place."""

from __future__ import annotations

from ._jit import njit_inline
from .dynamics import shaped_mass
from .record import BAL_LQR
from .trig import sincos

__all__ = ["cl_input", "dissipation_input", "balance_input"]


@njit_inline
def cl_input(theta, theta_dot, p):
    """u_c of eq. 15, the matching control of the controlled Lagrangian."""
    h = p.h
    a = p.a
    b = p.b
    r = p.r
    g = p.g
    isg = 1.0 / p.sigma
    s, c = sincos(theta)
    hrc = h * r * c
    num = isg * s * (h * g * (a + hrc) - (b + hrc) * h * r * theta_dot * theta_dot)
    k = 1.0 + hrc / a
    den = b + isg * a * k * k - hrc * hrc / a
    return num / den


@njit_inline
def dissipation_input(theta, varphi_dot, theta_dot, p):
    """u_d = -q_dot^T M_c M^-1 [1, -1]^T of eq. 18 (as printed; docs/paper-notes.md item 7)."""
    a = p.a
    b = p.b
    c = sincos(theta)[1]
    hrc = p.h * p.r * c
    det = a * b - hrc * hrc
    # w = M^-1 [1, -1]^T with M = [[a, hrc], [hrc, b]] (eq. 7)
    w1 = (b + hrc) / det
    w2 = -(a + hrc) / det
    _rho, mc12, mc22 = shaped_mass(hrc, p)
    v1 = a * w1 + mc12 * w2
    v2 = mc12 * w1 + mc22 * w2
    return -(varphi_dot * v1 + theta_dot * v2)


@njit_inline
def balance_input(x, p):
    """u_s = k_c u_c + k_d u_d, eq. 19; or the baseline u = -K [theta, varphi_dot, theta_dot]."""
    th = x[4]
    if p.balance == BAL_LQR:
        return -(p.lqr_theta * th + p.lqr_varphi_dot * x[6] + p.lqr_theta_dot * x[7])
    return p.k_c * cl_input(th, x[7], p) + p.k_d * dissipation_input(th, x[6], x[7], p)
