"""The saturation-aware motion layer: the paper's controller under |u1|, |u2| <= u_max.

Why plain clipping fails. The wheel torque reaches the wheel speed of a balancing
robot through a right-half-plane zero (PAPER-NOTES, "The posture controller"): to
drive forward the wheels must first roll back so that the body leans forward. Eq. 28
asks for the wheel speed xi_bar_1 directly through u_b1, for up to ~240 N m; clipped
at 5 N m the motion term and the balance term u_s fight over the same 5 N m and the
body falls within a second.

The layer keeps the paper's two blocks and changes only how they are connected, as a
cascade  posture law -> governed velocity reference -> balance loop in the moving frame:

1. Posture law (eqs. 21-22, PAPER-NOTES item 11), unchanged:
   xi_bar = -[s_x / r, psi + kappa psi~]  in vartheta = [varphi_dot, psi_dot] units.

2. Reference governor (a positive scalar speed factor):
   lambda = (1 + (r xi_bar_1 / v_max)^2 + (xi_bar_2 / omega_max)^2)^(-1/2) in (0, 1],
   vartheta_ref = lambda xi_bar, so |r varphi_dot_ref| < v_max and |psi_dot_ref| < omega_max.
   A positive scalar factor only re-times the kinematic flow: the governed kinematic law
   has the very paths of the paper's law (eq. 22), F of eq. 23 still decreases along it
   (dF/dt = lambda (dF/dP) B xi_bar), and lambda -> 1 near the goal, so the local
   convergence of eq. 22 is untouched.

3. Balance in the frame moving with the reference (eqs. 15, 18, 19), shown at most the
   wheel-speed error e_max:
   e = sat(varphi_dot - varphi_dot_ref, e_max),  varphi_dot_ref* = varphi_dot - e,
   u1 = u_s(theta, e, theta_dot)
      = k_c u_c(theta, theta_dot) + k_d u_d(theta, e, theta_dot)
      = u_s(x) + u_m,   u_m = -k_d u_d(theta, varphi_dot_ref*, 0)    (u_d is linear in the rates).
   varphi is cyclic and varphi_dot does not enter lines 2-3 of eq. 31, so for a constant
   reference the error e = varphi_dot - varphi_dot_ref obeys exactly the equations that
   varphi_dot obeys at rest: the shaped energy E_c(theta, e, theta_dot) of eq. 16 is a
   Lyapunov function of the tracking loop (dE_c/dt = -(...)^2 <= 0, PAPER-NOTES item 7),
   with the basin of the paper's balance law. The velocity reference enters through the
   damping u_d; the lean that accelerates the robot comes out of the balance loop itself,
   which handles the non-minimum-phase start (wheels back, body forward) automatically.
   While the error is clamped the loop sees a constant error e_max: the body settles at a
   constant lean and the robot accelerates at a constant rate (the budgeted acceleration)
   until the error is inside the clamp again; this bounds every jump of the reference (the
   start, the reversal on the cut locus psi_e = +-pi of the SE(2) log where s_x changes
   sign, a goal moved while driving) to what the budget allows.

4. Yaw: u2 = u_b2 of eq. 28 on the governed reference,
   u2 = c4 (psi_dot_ref' - lambda g2 - k_b (psi_dot - psi_dot_ref)),  g2 = dF/dpsi (eq. 23),
   psi_dot_ref' = lambda xi_bar_2' + lambda' xi_bar_2 along the current motion.
   The coupling term g2 is scaled like the reference it serves: far from the goal
   (lambda << 1) the k_F-weighted gradient, which gives the paper's yaw peaks of ~225 N m,
   cannot spin the robot faster than the governor allows; near the goal lambda -> 1 and
   u2 is exactly u_b2 of eq. 28. Yaw is fully actuated (line 1 of eq. 31); clipping this
   first-order rate loop keeps the sign of the correction and only slows it.

The budget (computed from the linearized balance loop by :func:`motion_budget`). A
step Delta in the wheel-speed error makes the closed balance loop answer with a fast
spike (the stiff pole, ~-171 /s for the paper's gains; clipping it only slows it by a few
ms) and a slow response whose torque peaks at S_u Delta and whose lean peaks at
S_theta Delta; an error held at Delta (the clamped regime) needs at most S_h Delta and a
lean of at most Theta_h Delta. So

   e_max = min(beta u_max / S_u, beta u_max / S_h, theta_b / S_theta, theta_b / Theta_h)
   v_max = r min(beta u_max / S_u, theta_b / S_theta),   omega_max = sqrt(gamma g / ell)

gives motion at most the share beta of u_max (the rest is reserved for balance) and a
lean of at most theta_b (the region where the linear budget holds) whatever the reference
does; v_max is the speed whose step from rest the loop could take within the same budget,
and omega_max keeps the centrifugal pitch torque h ell psi_dot^2 sin(theta) cos(theta)
(eq. 31 line 3) below the share gamma of gravity's h g sin(theta). For the paper's robot
S_u = 0.96, S_h = 1.40 N m and S_theta = 0.038, Theta_h = 0.060 rad per rad/s, so u_max =
5 N m gives e_max = 2.85 rad/s (an acceleration of 0.78 m/s^2) and v_max = 0.83 m/s. The
runs confirm the budget: with e_max scaled up the switching case first falls at beta =
1.1-1.2 (u_max = 2.5 to 5 N m); without the clamp it falls at the reversal (docs/bounded.md).

Where it can fail: a lean beyond what u_max can hold (u* = a h g sin th / (a + h r cos th)
= u_max at 0.21 rad for 5 N m) cannot be recovered by any law; disturbances larger than
the reserve (1 - beta) u_max (at 5 N m a pitch-rate kick of 1.3 rad/s while driving is
absorbed, 1.4 rad/s is not; the balance law alone at rest falls from 1.4 rad/s too); gains
for which the balance loop is not asymptotically stable (k_d = 0 or sigma outside the
interval of ``analysis.stable_sigma_interval``): then v_max = 0 and the layer only
balances; and small u_max makes the motion slow (v_max is proportional to
u_max), so the goal is reached later than a fixed duration may allow.

This is static state feedback: the closed loop stays the ODE x_dot = f(x), there is no
filter or hysteresis state.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .. import kernels as K
from .._jit import njit
from ..params import Gains, RobotParams, SimConfig

__all__ = [
    "MOTION_SHARE",
    "LEAN_BUDGET",
    "YAW_CENTRIFUGAL_SHARE",
    "MotionBudget",
    "motion_budget",
    "aware_params",
    "governed_reference",
    "motion_input",
    "aware_inputs",
    "torque_split",
    "I_VMAX",
    "I_WMAX",
    "I_EMAX",
    "N_AWARE",
]

# Share beta of u_max that the slow response to the largest reference jump may use.
MOTION_SHARE = 0.8
# Lean theta_b (rad) that the largest reference jump may cause (the linear region).
LEAN_BUDGET = 0.2
# Share gamma of gravity's pitch torque that the centrifugal term may add at omega_max.
YAW_CENTRIFUGAL_SHARE = 0.25

# Layout of the layer's parameters in the packed vector (smr_viz.model.pack).
I_VMAX = K.I_AW0  # v_max, m/s
I_WMAX = K.I_AW0 + 1  # omega_max, rad/s
I_EMAX = K.I_AW0 + 2  # e_max, rad/s: the largest wheel-speed error the balance loop is shown
N_AWARE = 3


@dataclass(frozen=True)
class MotionBudget:
    """The caps of the layer and the sensitivities they come from (module docstring).

    ``v_max`` (m/s) and ``omega_max`` (rad/s): the governor's speed caps; ``e_max`` (rad/s):
    the clamp on the wheel-speed error shown to the balance loop; ``accel_max`` (m/s^2):
    the acceleration of the robot while the error is clamped. Per m/s of translational
    speed error (divide by r for rad/s): ``torque_per_speed`` (S_u / r) and
    ``lean_per_speed`` (S_theta / r) for a step, ``held_torque_per_speed`` (S_h / r) and
    ``held_lean_per_speed`` (Theta_h / r) for a held error. ``stable``: whether the
    linearized balance loop is asymptotically stable (if not, the caps are 0 and the
    layer only balances).
    """

    v_max: float
    omega_max: float
    e_max: float
    accel_max: float
    torque_per_speed: float
    lean_per_speed: float
    held_torque_per_speed: float
    held_lean_per_speed: float
    stable: bool


def _balance_jacobian(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A, du): the balance loop linearized at the upright, from the kernels themselves.

    z = (theta, varphi_dot, theta_dot); z_dot = A z under u1 = u_s (kernels.balance_input,
    eq. 19, or whichever balance law p selects) and eq. 31 lines 2-3; u_s = du . z.
    Central differences of the compiled kernels, so the budget always matches the model
    that is simulated (analysis.balance_linearization is the closed form for eq. 19).
    """
    idx = (4, 6, 7)
    A = np.zeros((3, 3))
    du = np.zeros(3)
    out_p = np.empty(8)
    out_m = np.empty(8)
    for j, i in enumerate(idx):
        h = 1e-7
        xp = np.zeros(8)
        xm = np.zeros(8)
        xp[i] = h
        xm[i] = -h
        up = K.balance_input(xp, p)
        um = K.balance_input(xm, p)
        K.forward_dynamics(xp, up, 0.0, p, out_p)
        K.forward_dynamics(xm, um, 0.0, p, out_m)
        A[:, j] = (out_p[list(idx)] - out_m[list(idx)]) / (2.0 * h)
        du[j] = (up - um) / (2.0 * h)
    return A, du


def _peaks(A: np.ndarray, du: np.ndarray, z0: np.ndarray, t_fast: float, t_end: float) -> tuple[float, float]:
    """(peak |u| for t >= t_fast, peak |theta|) along z_dot = A z from z0, in closed form (eigenvectors)."""
    ev, V = np.linalg.eig(A)
    c = np.linalg.solve(V, z0)
    t = np.linspace(0.0, t_end, 6001)
    Z = np.real((V * c) @ np.exp(np.outer(ev, t)))  # columns are z(t)
    u = du @ Z
    return float(np.max(np.abs(u[t >= t_fast]))), float(np.max(np.abs(Z[0])))


@functools.lru_cache(maxsize=64)
def _sensitivities(packed: tuple[float, ...]) -> tuple[float, float, float, float, float] | None:
    """(S_u, S_theta, S_h, Theta_h, alpha_h) per rad/s of wheel-speed error; None if not stable.

    With e = varphi_dot - varphi_dot_ref, z = (theta, e, theta_dot) obeys the linearized
    balance loop z_dot = A z (varphi is cyclic, so the shift changes nothing else). A step:
    z(0) = (0, -1, 0) under A. A held error: the same with the e row of A zeroed (e stays
    -1), whose steady state is the constant lean theta_h and the acceleration alpha_h
    (rad/s^2) of the clamped regime.
    """
    A, du = _balance_jacobian(np.array(packed))
    decay = -np.real(np.linalg.eigvals(A))
    if not np.all(decay > 0.0):
        return None
    t_fast = 5.0 / float(np.max(decay))
    z0 = np.array([0.0, -1.0, 0.0])
    S_u, S_th = _peaks(A, du, z0, t_fast, 12.0 / float(np.min(decay)))
    Ah = A.copy()
    Ah[1, :] = 0.0
    sub = Ah[np.ix_((0, 2), (0, 2))]
    decay_h = -np.real(np.linalg.eigvals(sub))
    if not np.all(decay_h > 0.0):
        return None
    S_h, Th_h = _peaks(Ah, du, z0, t_fast, 12.0 / float(np.min(decay_h)))
    # steady state of the held regime: theta_dot = 0 and the theta_ddot row gives theta_h
    theta_h = -A[2, 1] * z0[1] / A[2, 0]
    alpha_h = A[1, 0] * theta_h + A[1, 1] * z0[1]
    return S_u, S_th, S_h, max(Th_h, abs(float(theta_h))), abs(float(alpha_h))


def motion_budget(
    robot: RobotParams, gains: Gains, u_max: float | None, config: SimConfig | None = None
) -> MotionBudget:
    """The layer's caps e_max, v_max, omega_max for the input bound u_max (None = unbounded).

    e_max = min(beta u_max / S_u, beta u_max / S_h, theta_b / S_theta, theta_b / Theta_h),
    v_max = r min(beta u_max / S_u, theta_b / S_theta), omega_max = sqrt(gamma g / ell)
    (module docstring). ``config`` selects the balance law (default: the paper's, eq. 19);
    its u_max is ignored.
    """
    if u_max is not None and not (math.isfinite(u_max) and u_max > 0.0):
        raise ValueError(f"u_max = {u_max!r} is not allowed: the input bound must be a positive finite number or None")
    from ..model import pack

    packed = pack(robot, gains, (config or SimConfig()).replace(u_max=None))
    sens = _sensitivities(tuple(float(v) for v in packed))
    if sens is None:
        inf = math.inf
        return MotionBudget(0.0, 0.0, 0.0, 0.0, inf, inf, inf, inf, False)
    S_u, S_th, S_h, Th_h, alpha_h = sens
    r = robot.r
    step = LEAN_BUDGET / S_th
    e_max = min(step, LEAN_BUDGET / Th_h)
    if u_max is not None:
        step = min(step, MOTION_SHARE * u_max / S_u)
        e_max = min(e_max, MOTION_SHARE * u_max / S_u, MOTION_SHARE * u_max / S_h)
    omega_max = math.sqrt(YAW_CENTRIFUGAL_SHARE * robot.g / robot.ell)
    return MotionBudget(
        v_max=r * step,
        omega_max=omega_max,
        e_max=e_max,
        accel_max=r * alpha_h * e_max,
        torque_per_speed=S_u / r,
        lean_per_speed=S_th / r,
        held_torque_per_speed=S_h / r,
        held_lean_per_speed=Th_h / r,
        stable=True,
    )


def aware_params(robot: RobotParams, gains: Gains, config: SimConfig) -> np.ndarray:
    """The layer's packed parameters [v_max, omega_max, e_max] (written at kernels.I_AW0)."""
    budget = motion_budget(robot, gains, config.u_max, config)
    out = np.zeros(N_AWARE)
    out[I_VMAX - K.I_AW0] = budget.v_max
    out[I_WMAX - K.I_AW0] = budget.omega_max
    out[I_EMAX - K.I_AW0] = budget.e_max
    return out


@njit
def governed_reference(x, p):
    """(ref1, ref2, ref1_dot, ref2_dot, lambda, g2): lambda xi_bar and its rate along the motion.

    xi_bar and xi_bar_dot come from the posture law (eqs. 21-22, kernels.posture_terms);
    lambda is the governor's speed factor (module docstring, step 2). g2 = dF/dpsi of eq. 23.
    """
    xb1, xb2, xb1d, xb2d, _g1, g2, _F = K.posture_terms(x, p)
    vmax = p[I_VMAX]
    wmax = p[I_WMAX]
    if not (vmax > 0.0 and wmax > 0.0):
        return 0.0, 0.0, 0.0, 0.0, 0.0, g2
    r = p[K.I_R]
    q1 = r * xb1 / vmax
    q2 = xb2 / wmax
    lam = 1.0 / math.sqrt(1.0 + q1 * q1 + q2 * q2)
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
    if p[K.I_BAL] == K.BAL_LQR:
        return p[K.I_LQR0 + 1] * ref1
    return -p[K.I_KD] * K.dissipation_input(x[4], ref1, 0.0, p)


@njit
def aware_inputs(x, p, us):
    """(u1, u2) of the saturation-aware layer before the final clip at u_max (kernels.control).

    u1 = u_s + u_m = u_s(theta, sat(varphi_dot - varphi_dot_ref, e_max), theta_dot) (eq. 19
    in the frame moving with the governed reference, error clamped); u2 = u_b2 of eq. 28 on
    that reference.
    """
    ref1, ref2, _ref1d, ref2d, lam, g2 = governed_reference(x, p)
    emax = p[I_EMAX]
    e = x[6] - ref1
    if e > emax:
        ref1 = x[6] - emax
    elif e < -emax:
        ref1 = x[6] + emax
    u1 = us + motion_input(x, ref1, p)
    u2 = p[K.I_C4] * (ref2d - lam * g2 - p[K.I_KB] * (x[5] - ref2))
    return u1, u2


@njit
def torque_split(x, p):
    """(u_balance, u_motion, u_yaw) before clipping, for showing how the budget is used.

    u_balance = u_s of eq. 19; u_motion = u_m of the layer (saturation "aware") or
    sign * u_b1 of eq. 28 (plain "clip"); u_yaw = the u2 of the same mode. With
    controller "balance" or "none" the motion parts are 0.
    """
    mode = p[K.I_MODE]
    if mode == K.MODE_NONE:
        return 0.0, 0.0, 0.0
    us = K.balance_input(x, p)
    if mode == K.MODE_BALANCE:
        return us, 0.0, 0.0
    if p[K.I_SAT] == K.SAT_AWARE:
        u1, u2 = aware_inputs(x, p, us)
        return us, u1 - us, u2
    ub1, ub2 = K.backstepping_input(x, p)
    return us, p[K.I_SIGN] * ub1, ub2
