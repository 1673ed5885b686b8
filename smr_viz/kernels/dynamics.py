"""The 5-DOF model as scalar code: eq. 31 in its physically correct form, eq. 20, the energies.

The numpy matrix form of the same model is :mod:`smr_viz.dynamics` (the reference); the tests
check the two against each other and against a sympy derivation from eq. 29.
State ``x = [x, y, psi, varphi, theta, psi_dot, varphi_dot, theta_dot]`` (SI, rad).
"""

from __future__ import annotations

from ._jit import njit, njit_inline
from .trig import sincos

__all__ = ["state_derivative", "forward_dynamics", "shaped_mass", "energies"]


@njit_inline
def state_derivative(x, u1, u2, p):
    """x_dot for inputs (u1, u2), as a tuple: eq. 31 in its physically correct form, eq. 20.

    READING (docs/paper-notes.md items 3-5): the psi_dot terms of lines 1 and 3 carry the
    factor ell, and line 3 has varphi_ddot (not varphi_dot):

      (J + h ell s^2) psi_dd + 2 h ell psi_d th_d s c + h r psi_d varphi_d s = u2
      a varphi_dd + h r c th_dd - h r s (psi_d^2 + th_d^2)                 = u1
      b th_dd + h r c varphi_dd - h ell psi_d^2 s c - h g s                = -u1
    """
    psi = x[2]
    th = x[4]
    psid = x[5]
    phid = x[6]
    thd = x[7]
    J = p.J
    h = p.h
    a = p.a
    b = p.b
    ell = p.ell
    r = p.r
    g = p.g
    s, c = sincos(th)
    spsi, cpsi = sincos(psi)
    # yaw, eq. 31 line 1
    psidd = (u2 - 2.0 * h * ell * psid * thd * s * c - h * r * psid * phid * s) / (J + h * ell * s * s)
    # wheel and pitch, eq. 31 lines 2-3: [[a, hrc], [hrc, b]] [phi_dd, th_dd] = [f1, f2]
    f1 = u1 + h * r * s * (psid * psid + thd * thd)
    f2 = -u1 + h * ell * psid * psid * s * c + h * g * s
    m12 = h * r * c
    det = a * b - m12 * m12
    phidd = (b * f1 - m12 * f2) / det
    thdd = (a * f2 - m12 * f1) / det
    # kinematics, eq. 20 / constraint eq. 5
    return r * phid * cpsi, r * phid * spsi, psid, phid, thd, psidd, phidd, thdd


@njit_inline
def forward_dynamics(x, u1, u2, p, out):
    """:func:`state_derivative` written to the array out."""
    d = state_derivative(x, u1, u2, p)
    for i in range(8):
        out[i] = d[i]


@njit_inline
def shaped_mass(hrc, p):
    """(rho, M_c12, M_c22) of eq. 10 at h r cos(theta) = hrc, with rho = -(1 + h r cos th / a) / sigma.

    M_c = [[a, h r c + a rho], [h r c + a rho, b + (sigma + 1) a rho^2 + 2 rho h r c]]; the
    compiled twin of :func:`smr_viz.dynamics.shaped_mass` (tested equal).
    """
    a = p.a
    sigma = p.sigma
    rho = -(1.0 + hrc / a) / sigma
    return rho, hrc + a * rho, p.b + (sigma + 1.0) * a * rho * rho + 2.0 * rho * hrc


@njit
def energies(x, p):
    """(E, E_c): total mechanical energy T + V (eq. 29, reduced) and shaped energy (eq. 16).

    E_c = T_c + V of the (varphi, theta) subsystem with M_c of eq. 10; it does not include
    the yaw motion.
    """
    th = x[4]
    psid = x[5]
    phid = x[6]
    thd = x[7]
    h = p.h
    a = p.a
    r = p.r
    s, c = sincos(th)
    V = h * p.g * c
    hrc = h * r * c
    T = 0.5 * ((p.J + h * p.ell * s * s) * psid * psid + a * phid * phid + 2.0 * hrc * phid * thd + p.b * thd * thd)
    _rho, mc12, mc22 = shaped_mass(hrc, p)
    Tc = 0.5 * (a * phid * phid + 2.0 * mc12 * phid * thd + mc22 * thd * thd)
    return T + V, Tc + V
