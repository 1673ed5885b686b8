"""The budget of the saturation-aware motion layer: its caps e_max, v_max, omega_max for a bound u_max.

The layer (compiled: :mod:`smr_viz.kernels.bounded`; design, stability argument and
measurements: docs/bounded.md) shows the balance loop at most the wheel-speed error e_max and
slows the posture law's command to at most v_max and omega_max. The caps come from the
balance loop linearized at the upright (:mod:`smr_viz.control.linear`): with the error
e = varphi_dot - varphi_dot_ref, z = (theta, e, theta_dot) obeys z_dot = A z (varphi is cyclic).
A step Delta of the error makes the loop answer with a fast spike (a stiff real pole, when
there is one) and a slow response whose torque peaks at S_u Delta and whose lean peaks at
S_theta Delta; an error held at Delta (the clamped regime) needs at most S_h Delta and a lean of
at most Theta_h Delta. So

   e_max = min(beta u_max / S_u, beta u_max / S_h, theta_b / S_theta, theta_b / Theta_h)
   v_max = r min(beta u_max / S_u, theta_b / S_theta),   omega_max = sqrt(gamma g / ell)

gives motion at most the share beta of u_max (the rest is reserved for balance) and a lean of
at most theta_b whatever the reference does; omega_max keeps the centrifugal pitch torque
h ell psi_dot^2 sin(theta) cos(theta) (eq. 31 line 3) below the share gamma of gravity's
h g sin(theta). If the linearized balance loop is not asymptotically stable the caps are 0
and the layer only balances.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ..params import BALANCE_LAWS, Gains, RobotParams
from .baseline import lqr_gain
from .linear import cl_row, closed_loop

__all__ = ["MOTION_SHARE", "LEAN_BUDGET", "YAW_CENTRIFUGAL_SHARE", "MotionBudget", "motion_budget"]

# Share beta of u_max that the slow response to the largest reference jump may use.
MOTION_SHARE = 0.8
# Lean theta_b (rad) that the largest reference jump may cause (the linear region).
LEAN_BUDGET = 0.2
# Share gamma of gravity's pitch torque that the centrifugal term may add at omega_max.
YAW_CENTRIFUGAL_SHARE = 0.25
# A real pole counts as the loop's fast spike when it decays this many times faster than
# every other mode oscillates or decays; its first 5 time constants are left out of the peaks.
FAST_POLE_SEPARATION = 10.0
# Samples per period of the fastest remaining mode when the responses are evaluated.
SAMPLES_PER_PERIOD = 16
MIN_SAMPLES, MAX_SAMPLES = 6001, 400_001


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


def _fast_time(ev: np.ndarray) -> float:
    """5 time constants of the loop's fast real pole, or 0 if no pole is that far apart from the rest."""
    decay = -np.real(ev)
    i = int(np.argmax(decay))
    others = np.abs(np.delete(ev, i))
    if np.imag(ev[i]) != 0.0 or (others.size and decay[i] < FAST_POLE_SEPARATION * float(np.max(others))):
        return 0.0
    return 5.0 / float(decay[i])


def _peaks(A: np.ndarray, du: np.ndarray, z0: np.ndarray, t_skip: float, t_end: float) -> tuple[float, float]:
    """(peak |du . z| for t >= t_skip, peak |theta|) along z_dot = A z from z0 over [0, t_end], in closed
    form (eigenvectors). The sampling resolves the fastest oscillation; a skip longer than half the
    horizon is shortened to half of it, so the peak is never taken over an empty window."""
    ev, V = np.linalg.eig(A)
    c = np.linalg.solve(V, z0)
    t_skip = min(t_skip, 0.5 * t_end)
    n = t_end * float(np.max(np.abs(np.imag(ev)))) * SAMPLES_PER_PERIOD / math.tau
    t = np.linspace(0.0, t_end, int(min(MAX_SAMPLES, max(MIN_SAMPLES, n))))
    Z = np.real((V * c) @ np.exp(np.outer(ev, t)))  # columns are z(t)
    u = du @ Z
    return float(np.max(np.abs(u[t >= t_skip]))), float(np.max(np.abs(Z[0])))


def _loop(robot: RobotParams, gains: Gains, balance: str) -> tuple[np.ndarray, np.ndarray]:
    """(A, du): the closed balance loop at the upright and its input row u1 = du . z."""
    if balance == "lqr":
        du = -lqr_gain(robot)
    elif balance == "cl":
        du = cl_row(robot, gains)
    else:
        raise ValueError(f"balance = {balance!r} is not allowed; choose one of {', '.join(BALANCE_LAWS)}")
    return closed_loop(robot, du), du


@functools.lru_cache(maxsize=256)
def _sensitivities(robot: RobotParams, gains: Gains, balance: str) -> tuple[float, float, float, float, float] | None:
    """(S_u, S_theta, S_h, Theta_h, alpha_h) per rad/s of wheel-speed error; None if not stable.

    A step: z(0) = (0, -1, 0) under A. A held error: the same with the e row of A zeroed (e stays
    -1), whose steady state is the constant lean theta_h and the acceleration alpha_h (rad/s^2)
    of the clamped regime.
    """
    try:
        A, du = _loop(robot, gains, balance)
    except (ValueError, np.linalg.LinAlgError):  # no linear loop to size by (sigma at eq. 17's edge; no LQR gain)
        return None
    if not np.all(np.isfinite(A)):
        return None
    ev = np.linalg.eigvals(A)
    if not np.all(ev.real < 0.0):
        return None
    t_skip = _fast_time(ev)
    z0 = np.array([0.0, -1.0, 0.0])
    S_u, S_th = _peaks(A, du, z0, t_skip, 12.0 / float(np.min(-ev.real)))
    Ah = A.copy()
    Ah[1, :] = 0.0
    decay_h = -np.linalg.eigvals(Ah[np.ix_((0, 2), (0, 2))]).real
    if not np.all(decay_h > 0.0):
        return None
    S_h, Th_h = _peaks(Ah, du, z0, t_skip, 12.0 / float(np.min(decay_h)))
    # steady state of the held regime: theta_dot = 0 and the theta_ddot row gives theta_h
    theta_h = -A[2, 1] * z0[1] / A[2, 0]
    alpha_h = A[1, 0] * theta_h + A[1, 1] * z0[1]
    out = (S_u, S_th, S_h, max(Th_h, abs(float(theta_h))), abs(float(alpha_h)))
    return out if all(math.isfinite(v) and v > 0.0 for v in out[:4]) else None


def motion_budget(robot: RobotParams, gains: Gains, u_max: float | None, balance: str = "cl") -> MotionBudget:
    """The layer's caps e_max, v_max, omega_max for the input bound u_max (None = unbounded).

    e_max = min(beta u_max / S_u, beta u_max / S_h, theta_b / S_theta, theta_b / Theta_h),
    v_max = r min(beta u_max / S_u, theta_b / S_theta), omega_max = sqrt(gamma g / ell)
    (module docstring). ``balance`` selects the balance law: "cl" (eq. 19) or "lqr" (the baseline).
    """
    if u_max is not None and not (math.isfinite(u_max) and u_max > 0.0):
        raise ValueError(f"u_max = {u_max!r} is not allowed: the input bound must be a positive finite number or None")
    sens = _sensitivities(robot, gains, balance)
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
