"""The saturation-aware motion layer as scalar code: the paper's controller under |u1|, |u2| <= u_max.

A cascade of the paper's two blocks (docs/bounded.md has the design, the argument and the
measurements): the SE(2) posture law's velocity command slowed by one scalar factor (a
reference governor), the controlled-Lagrangian balance law (eq. 19) applied to the clamped
wheel-speed error relative to that command, and eq. 28's yaw input on the governed command.
Its caps (v_max, omega_max, e_max and the governor's factor at the goal ref_gain, in the record)
come from the linearized balance loop: :func:`smr_viz.control.budget.motion_budget`.
"""

from __future__ import annotations

import math

from ._jit import njit
from .balance import dissipation_input
from .posture import posture_terms
from .record import BAL_LQR

__all__ = ["governed_reference", "motion_input", "aware_inputs"]


@njit
def governed_reference(x, p):
    """(ref1, ref2, ref1_dot, ref2_dot, lambda, g2): lambda xi_bar and its rate along the motion.

    xi_bar and xi_bar_dot come from the posture law (eqs. 21-22, kernels.posture.posture_terms);
    lambda = (1 / c^2 + (r xi_bar_1 / v_max)^2 + (xi_bar_2 / omega_max)^2)^(-1/2) in (0, c] is the
    governor's speed factor, so |r varphi_dot_ref| < v_max and |psi_dot_ref| < omega_max, and
    lambda -> c = ref_gain at the goal (c = 1 where the balance loop tracks the kinematic law's rate;
    smaller where it would circle the goal, control.budget.reference_gain). g2 = dF/dpsi of eq. 23.
    """
    xb1, xb2, xb1d, xb2d, _g1, g2, _F = posture_terms(x, p)
    vmax = p.v_max
    wmax = p.omega_max
    c = p.ref_gain
    if not (vmax > 0.0 and wmax > 0.0 and c > 0.0):
        return 0.0, 0.0, 0.0, 0.0, 0.0, g2
    r = p.r
    q1 = r * xb1 / vmax
    q2 = xb2 / wmax
    lam = 1.0 / math.sqrt(1.0 / (c * c) + q1 * q1 + q2 * q2)
    # lambda' = -lambda^3 (q1 q1' + q2 q2')
    lamd = -lam * lam * lam * (q1 * r * xb1d / vmax + q2 * xb2d / wmax)
    return lam * xb1, lam * xb2, lamd * xb1 + lam * xb1d, lamd * xb2 + lam * xb2d, lam, g2


@njit
def motion_input(x, ref1, p):
    """u_m = u_s(theta, varphi_dot - varphi_dot_ref, theta_dot) - u_s(x): what moving the frame adds.

    Both balance laws are linear in varphi_dot: for eq. 19 this is -k_d u_d(theta,
    varphi_dot_ref, 0) (u_d of eq. 18 is linear in the rates, u_c of eq. 15 has no
    varphi_dot); for the LQR baseline u = -K z it is K_varphi_dot varphi_dot_ref.
    """
    if p.balance == BAL_LQR:
        return p.lqr_varphi_dot * ref1
    return -p.k_d * dissipation_input(x[4], ref1, 0.0, p)


@njit
def aware_inputs(x, p, us):
    """(u1, u2) of the saturation-aware layer before the final clip at u_max (kernels.control.control).

    u1 = u_s + u_m = u_s(theta, sat(varphi_dot - varphi_dot_ref, e_max), theta_dot) (eq. 19
    in the frame moving with the governed reference, error clamped); u2 = u_b2 of eq. 28 on
    that reference, u2 = c4 (psi_dot_ref' - lambda g2 - k_b (psi_dot - psi_dot_ref)).
    """
    ref1, ref2, _ref1d, ref2d, lam, g2 = governed_reference(x, p)
    emax = p.e_max
    e = x[6] - ref1
    if e > emax:
        ref1 = x[6] - emax
    elif e < -emax:
        ref1 = x[6] + emax
    u1 = us + motion_input(x, ref1, p)
    u2 = p.c4 * (ref2d - lam * g2 - p.k_b * (x[5] - ref2))
    return u1, u2
