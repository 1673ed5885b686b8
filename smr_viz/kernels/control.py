"""The controller of sec. 5.2: which law runs, how the blocks combine, and the bound on the inputs."""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit, njit_holding_gil, njit_inline
from .balance import balance_input
from .bounded import aware_inputs
from .dynamics import forward_dynamics
from .posture import backstepping_input, posture_terms
from .record import MODE_BALANCE, MODE_NONE, SAT_AWARE

__all__ = [
    "clip",
    "control",
    "paper_inputs",
    "closed_loop_rhs",
    "closed_loop_rates",
    "input_parts",
    "lyapunov",
    "wheel_torques",
]


@njit
def clip(u, umax):
    """u clipped to [-umax, umax]."""
    if u > umax:
        return umax
    if u < -umax:
        return -umax
    return u


@njit_inline
def control(x, p):
    """The total inputs (u1, u2) at state x (sec. 5.2), saturated if u_max is set.

    READING (docs/paper-notes.md, "The posture controller"): u1 = u_s + sign * u_b1 with
    sign = -1 by default (the working reading) or +1 (as printed), u2 = u_b2.
    """
    mode = p.controller
    if mode == MODE_NONE:
        return 0.0, 0.0
    if mode == MODE_BALANCE:
        u1 = balance_input(x, p)
        u2 = 0.0
    elif p.saturation == SAT_AWARE:
        u1, u2 = aware_inputs(x, p, balance_input(x, p))
    else:
        u1, u2 = paper_inputs(x, p)
    umax = p.u_max
    if umax < math.inf:
        u1 = clip(u1, umax)
        u2 = clip(u2, umax)
    return u1, u2


@njit_inline
def paper_inputs(x, p):
    """The paper's controller before saturation: u1 = u_s + sign * u_b1, u2 = u_b2 (eqs. 19, 28)."""
    us = balance_input(x, p)
    ub1, ub2 = backstepping_input(x, p)
    return us + p.posture_sign * ub1, ub2


@njit_inline
def closed_loop_rhs(x, p, out):
    """x_dot of the closed loop; returns the inputs used."""
    u1, u2 = control(x, p)
    forward_dynamics(x, u1, u2, p, out)
    return u1, u2


@njit
def closed_loop_rates(rows, p, out):
    """out[i] = the closed loop's x_dot at the state of trace row i (columns 1..8 of a recorded row)."""
    x = np.empty(8)
    xd = np.empty(8)
    for i in range(rows.shape[0]):
        for j in range(8):
            x[j] = rows[i, 1 + j]
        closed_loop_rhs(x, p, xd)
        for j in range(8):
            out[i, j] = xd[j]


@njit_holding_gil
def input_parts(x, p):
    """(u1, u2, u_s) at state x: the inputs applied (:func:`control`) and the balance part u_s of eq. 19.

    Keeps the GIL when called from Python: the live app reads it for its status line from the
    thread that steps every robot (kernels._jit.njit_holding_gil).
    """
    u1, u2 = control(x, p)
    us = 0.0 if p.controller == MODE_NONE else balance_input(x, p)
    return u1, u2, us


@njit
def lyapunov(x, p):
    """F of eq. 23 at the posture error of state x (kernels.posture.posture_terms)."""
    return posture_terms(x, p)[6]


@njit_inline
def wheel_torques(u1, u2, p):
    """(tau1, tau2): the motor torques on the right wheel (wheel_1, at -l/2 along the axle) and the left one.

    u1 and u2 are the generalized forces of eq. 31 on varphi (the mean wheel angle; the reaction -u1 acts on
    theta) and on psi = (r/l)(phi1 - phi2). With phi1,2 = varphi +- (l/2r) psi, the motors' power
    tau1 (phi1_dot - theta_dot) + tau2 (phi2_dot - theta_dot) equals u1 (varphi_dot - theta_dot) + u2 psi_dot
    (virtual work) iff u1 = tau1 + tau2 and u2 = (l/2r)(tau1 - tau2), i.e.
    tau1,2 = u1/2 +- (r/l) u2. (Lemma 1's u1 = (tau1 + tau2)/2, u2 = (r/l)(tau1 - tau2) belong to its own
    normalisation c3 varphi_dd = u1, not to eq. 31; docs/paper-notes.md item 15.)
    """
    half = 0.5 * u1
    d = p.r / p.l * u2
    return half + d, half - d
