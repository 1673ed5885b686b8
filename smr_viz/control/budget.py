"""The budget of the saturation-aware motion layer: its caps for a bound u_max, and where it holds.

The layer (compiled: :mod:`smr_viz.kernels.bounded`; design, stability argument and
measurements: docs/bounded.md) shows the balance loop at most the wheel-speed error e_max and
slows the posture law's command by the governor's factor lambda (at most ref_gain, so that
|r varphi_dot_ref| < v_max and |psi_dot_ref| < omega_max). The caps come from the balance loop
linearized at the upright (:mod:`smr_viz.control.linear`): with the error
e = varphi_dot - varphi_dot_ref, z = (theta, e, theta_dot) obeys z_dot = A z (varphi is cyclic).
A step Delta of the error makes the loop answer with a fast spike (a stiff real pole, when
there is one) and a slow response whose torque peaks at S_u Delta and whose lean peaks at
S_theta Delta; an error held at Delta (the clamped regime) needs at most S_h Delta and a lean of
at most Theta_h Delta, and accelerates the robot at alpha_h Delta. So

   e_max = min(beta u_max / S_u, beta u_max / S_h, theta_b / S_theta, theta_b / Theta_h)
   v_max = r min(beta u_max / S_u, theta_b / S_theta)
   omega_max = min(sqrt(gamma g / ell), (beta u_max / J) t_v),   t_v = v_max / accel_max

gives motion at most the share beta of u_max (the rest is reserved for balance) and a lean of
at most theta_b whatever the reference does. omega_max keeps the centrifugal pitch torque
h ell psi_dot^2 sin(theta) cos(theta) (eq. 31 line 3) below the share gamma of gravity's
h g sin(theta), and is no more than the yaw rate that beta u_max spins the yaw inertia J up to
in the time t_v the robot takes to reach v_max (a light yaw budget, e.g. a short or heavy robot,
otherwise asks for turns the bound cannot make: the yaw input sits at the bound and the heading
spins). ref_gain (:func:`reference_gain`) is the governor's factor at the goal: the largest
c <= 1 at which the layer linearized at the goal (:func:`goal_loop`) settles at least at the
share GOAL_RATE_SHARE of the kinematic rate c. If the linearized balance loop is not
asymptotically stable the caps are 0 and the layer only balances.

:func:`layer_validity` says whether the layer is expected to reach the goal for these
parameters, and if not why; :func:`holdable_tilt` is the largest start lean any law can recover
under the bound. :func:`coverage_note` puts both together with the region the layer was measured
over (:func:`measured_ranges`: bench/aware_coverage.py, docs/bounded.md "Coverage") in one sentence
for the app and the command line.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..params import BALANCE_LAWS, U_MAX_SPEC, FieldSpec, Gains, RobotParams, field_spec
from .baseline import lqr_gain
from .linear import cl_row, closed_loop, linear_model

__all__ = [
    "MOTION_SHARE",
    "LEAN_BUDGET",
    "YAW_CENTRIFUGAL_SHARE",
    "GOAL_RATE_SHARE",
    "DAMPING_MIN",
    "TRIP_DISTANCE",
    "SETTLE_LIMIT",
    "MotionBudget",
    "motion_budget",
    "reference_gain",
    "goal_loop",
    "goal_decay",
    "loop_rates",
    "holdable_tilt",
    "LayerValidity",
    "layer_validity",
    "MEASURED_BALANCE",
    "MEASURED_TILT",
    "measured_ranges",
    "coverage_note",
]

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
# At the goal the layer's reference is lambda xi_bar with lambda -> ref_gain: the largest ref_gain <= 1
# for which the loop linearized there decays at least at this share of the kinematic rate ref_gain.
GOAL_RATE_SHARE = 0.25
# The smallest ref_gain searched; below it the layer counts as unable to settle (ref_gain = 0).
REF_GAIN_MIN = 1e-4
# The band (m) the estimate MotionBudget.time_to_goal aims at (the reach criterion of smr_viz.sweep).
REACH_BAND = 0.05
# layer_validity: a start this far from the goal (the bench's and the app's range), the time beyond
# which the layer counts as too slow to be of use, and the least damping ratio of the balance loop's
# modes (below it the runs measured in docs/bounded.md fall: the motion keeps exciting a mode that
# hardly decays, and the saturated loop loses it).
TRIP_DISTANCE = 7.0  # m
SETTLE_LIMIT = 600.0  # s
DAMPING_MIN = 0.005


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
    layer only balances). ``ref_gain``: the governor's factor at the goal (:func:`reference_gain`)
    and ``goal_rate`` (1/s) the rate at which the layer then settles there (:func:`goal_decay`);
    ``balance_rate`` (1/s), ``damping`` and ``fastest_rate`` (1/s): the slowest decay rate and the
    least damping ratio of the balance loop's modes, and the fastest rate of the balance loop, its
    clamped regime and the yaw-rate loop (:func:`loop_rates`; what an explicit integrator's step must
    resolve).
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
    ref_gain: float
    goal_rate: float
    balance_rate: float
    damping: float
    fastest_rate: float

    def trip_phases(self, distance: float) -> tuple[float, float, float]:
        """Estimated (accelerate, cruise, approach) times (s) from rest at ``distance`` (m) into the
        REACH_BAND: reach v_max at accel_max, cruise at v_max until the governor lets go (at the distance
        v_max / ref_gain), then the final approach at goal_rate. inf if the layer cannot move."""
        if not (self.v_max > 0.0 and self.goal_rate > 0.0 and self.accel_max > 0.0 and self.ref_gain > 0.0):
            return math.inf, math.inf, math.inf
        near = self.v_max / self.ref_gain
        cruise = max(0.0, distance - near) / self.v_max
        approach = math.log(max(min(distance, near), REACH_BAND) / REACH_BAND) / self.goal_rate
        return self.v_max / self.accel_max, cruise, approach

    def time_to_goal(self, distance: float) -> float:
        """The sum of :meth:`trip_phases`: the budget's estimate of the time to the goal (s)."""
        return sum(self.trip_phases(distance))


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


def goal_loop(robot: RobotParams, gains: Gains, balance: str, ref_gain: float) -> np.ndarray:
    """The layer linearized at the goal along the heading: w_dot = M w, w = (x_e, theta, varphi_dot, theta_dot).

    Near the goal xi_bar_1 = -s_x / r with s_x = x_e, so the reference is ref1 = -ref_gain x_e / r;
    x_e' = r varphi_dot and u1 = du . (theta, varphi_dot - ref1, theta_dot) (the balance loop in the frame
    moving with the reference; the clamp is inactive for small errors).
    """
    A, du = _loop(robot, gains, balance)
    _A0, B0 = linear_model(robot)
    M = np.zeros((4, 4))
    M[0, 2] = robot.r
    M[1:, 1:] = A
    M[1:, 0] = B0[:, 0] * du[1] * ref_gain / robot.r
    return M


def goal_decay(robot: RobotParams, gains: Gains, balance: str, ref_gain: float) -> float:
    """-max Re(eig(goal_loop)): the rate (1/s) at which the layer settles at the goal (<= 0: it does not)."""
    ev = np.linalg.eigvals(goal_loop(robot, gains, balance, ref_gain))
    if not np.all(np.isfinite(ev)):
        return -math.inf
    return -float(np.max(ev.real))


def _goal_ok(robot: RobotParams, gains: Gains, balance: str, ref_gain: float) -> bool:
    return goal_decay(robot, gains, balance, ref_gain) >= GOAL_RATE_SHARE * ref_gain


@functools.lru_cache(maxsize=256)
def reference_gain(robot: RobotParams, gains: Gains, balance: str = "cl") -> float:
    """The governor's factor at the goal: the largest c <= 1 with goal_decay(c) >= GOAL_RATE_SHARE c.

    1 where the paper's rate is fine; smaller where the balance loop tracks the reference too slowly
    for the kinematic law's rate 1/s (then, at c = 1, the goal is an unstable focus and the robot
    circles it in a limit cycle); 0 if even c = REF_GAIN_MIN does not settle. Found on a log grid from 1
    down and refined by bisection between the first grid value that passes and the one above it.
    """
    if _goal_ok(robot, gains, balance, 1.0):
        return 1.0
    grid = np.logspace(0.0, math.log10(REF_GAIN_MIN), 81)
    for i in range(1, len(grid)):
        if _goal_ok(robot, gains, balance, float(grid[i])):
            lo, hi = float(grid[i]), float(grid[i - 1])
            for _ in range(30):
                mid = math.sqrt(lo * hi)
                if _goal_ok(robot, gains, balance, mid):
                    lo = mid
                else:
                    hi = mid
            return lo
    return 0.0


def holdable_tilt(robot: RobotParams, u_max: float | None) -> float:
    """The largest lean (rad) at which |u1| <= u_max can hold the body: u*(theta) = u_max.

    u*(theta) = a h g sin(theta) / (a + h r cos(theta)) (analysis.holding_torque) increases on [0, pi/2]
    up to h g; solved in closed form: A sin(theta) - B cos(theta) = C with A = a h g, B = u h r, C = u a.
    pi/2 if u_max >= h g (or None).
    """
    a, h, r, g = robot.a, robot.h, robot.r, robot.g
    if u_max is None or u_max >= h * g:
        return 0.5 * math.pi
    A, Bc, C = a * h * g, u_max * h * r, u_max * a
    return math.atan2(Bc, A) + math.asin(C / math.hypot(A, Bc))


class LayerValidity(NamedTuple):
    """Whether the saturation-aware layer is expected to reach the goal for these parameters, and why not.

    ``time_to_goal``: the budget's estimate for a start TRIP_DISTANCE from the goal (inf if it cannot move).
    """

    ok: bool
    reason: str
    time_to_goal: float


def layer_validity(robot: RobotParams, gains: Gains, u_max: float | None, balance: str = "cl") -> LayerValidity:
    """(ok, reason, time_to_goal): is the layer expected to reach a goal TRIP_DISTANCE away within SETTLE_LIMIT?

    Not if the balance loop is not asymptotically stable (the layer then only balances), if one of its
    modes is damped less than DAMPING_MIN, or if the budget's time to the goal (MotionBudget.time_to_goal)
    is longer than SETTLE_LIMIT. ``reason`` is one line for the app and the command line ("" if ok). The
    start matters too: a lean beyond :func:`holdable_tilt` cannot be recovered under the bound by any law.
    Measured over the space the app reaches in docs/bounded.md ("Coverage").
    """
    b = motion_budget(robot, gains, u_max, balance)
    if not b.stable:
        return LayerValidity(
            False,
            "no stable balance loop: the balance loop linearized at the upright is not asymptotically "
            "stable for these gains (sigma outside the stable interval, or k_d = 0), so the layer only balances",
            math.inf,
        )
    if b.damping < DAMPING_MIN:
        return LayerValidity(
            False,
            f"barely damped balance loop: a mode with damping ratio {b.damping:.2g} < {DAMPING_MIN:g} "
            "(sigma near the edge of its stable interval, or a small k_d): the motion keeps exciting it and "
            "the saturated loop can lose it",
            b.time_to_goal(TRIP_DISTANCE),
        )
    phases = b.trip_phases(TRIP_DISTANCE)
    t = sum(phases)
    if t > SETTLE_LIMIT:
        names = ("the acceleration", "the cruise speed", "the final approach")
        limit = names[int(np.argmax(phases))] if math.isfinite(t) else "a goal loop that does not settle"
        return LayerValidity(
            False,
            f"too slow: about {t:.3g} s to a goal {TRIP_DISTANCE:g} m away, set by {limit} (v_max = {b.v_max:.3g} "
            f"m/s; the balance loop's slowest mode decays at {b.balance_rate:.3g} /s, the layer settles at the goal "
            f"at {b.goal_rate:.3g} /s)",
            t,
        )
    return LayerValidity(True, "", t)


def loop_rates(robot: RobotParams, gains: Gains, balance: str = "cl") -> tuple[float, float, float]:
    """(slowest decay rate, least damping ratio, fastest rate) in 1/s of the loops at the upright.

    The first two are the balance loop's. The fastest rate is the largest of: the balance loop's
    eigenvalues, those of its clamped regime (e fixed: the (theta, theta_dot) block of A: with the error
    clamped the wheel no longer takes up the body's motion, and that block can be far stiffer than the
    loop, 6978 /s against 183 /s for a light-wheeled robot of the coverage bench), and the yaw-rate
    loop's pole k_b c4 / J (psi_dd = u2 / J with u2 = -c4 k_b psi_dot + ..., eq. 28; 2 r^2 / l^2 in c4
    makes it stiff for a narrow robot with large wheels). What an explicit integrator's step must resolve.
    """
    A, _du = _loop(robot, gains, balance)
    ev = np.linalg.eigvals(A)
    evh = np.linalg.eigvals(A[np.ix_((0, 2), (0, 2))])
    mag = np.abs(ev)
    damping = float(np.min(np.where(mag > 0.0, -ev.real / np.where(mag > 0.0, mag, 1.0), 0.0))) + 0.0
    yaw = gains.k_b * robot.c4 / robot.J
    return -float(np.max(ev.real)) + 0.0, damping, float(max(np.max(mag), np.max(np.abs(evh)), yaw))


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
        finite = bool(np.all(np.isfinite(_loop(robot, gains, balance)[0])))
        rates = loop_rates(robot, gains, balance) if finite else (0.0, 0.0, inf)
        return MotionBudget(0.0, 0.0, 0.0, 0.0, inf, inf, inf, inf, False, 0.0, 0.0, *rates)
    S_u, S_th, S_h, Th_h, alpha_h = sens
    r = robot.r
    step = LEAN_BUDGET / S_th
    e_max = min(step, LEAN_BUDGET / Th_h)
    if u_max is not None:
        step = min(step, MOTION_SHARE * u_max / S_u)
        e_max = min(e_max, MOTION_SHARE * u_max / S_u, MOTION_SHARE * u_max / S_h)
    omega_max = math.sqrt(YAW_CENTRIFUGAL_SHARE * robot.g / robot.ell)
    accel_max = r * alpha_h * e_max
    if u_max is not None:
        # the yaw rate that MOTION_SHARE u_max spins up in the time the robot takes to reach v_max (0 if a tiny
        # bound underflows the acceleration: then v_max is 0 too and the layer only balances)
        spin = MOTION_SHARE * u_max / robot.J * (r * step) / accel_max if accel_max > 0.0 else 0.0
        omega_max = min(omega_max, spin)
    c = reference_gain(robot, gains, balance)
    rates = loop_rates(robot, gains, balance)
    return MotionBudget(
        v_max=r * step,
        omega_max=omega_max,
        e_max=e_max,
        accel_max=accel_max,
        torque_per_speed=S_u / r,
        lean_per_speed=S_th / r,
        held_torque_per_speed=S_h / r,
        held_lean_per_speed=Th_h / r,
        stable=True,
        ref_gain=c,
        goal_rate=goal_decay(robot, gains, balance, c) if c > 0.0 else 0.0,
        balance_rate=rates[0],
        damping=rates[1],
        fastest_rate=rates[2],
    )


# The region bench/aware_coverage.py draws its setups from (docs/bounded.md, "Coverage"): every robot parameter and
# gain over its GUI slider range (FieldSpec ui_min..ui_max; sigma within the stable interval), u_max over
# U_MAX_SPEC's, the CL balance law, starts within TRIP_DISTANCE of the goal.
MEASURED_BALANCE = "cl"
MEASURED_TILT = 0.1  # rad, the largest start lean drawn (from rest, within TRIP_DISTANCE of the goal)


def measured_ranges() -> dict[str, FieldSpec]:
    """The field specs whose slider ranges (ui_min..ui_max) the coverage was measured over, by name."""
    specs = {f: field_spec(RobotParams, f) for f in RobotParams.__dataclass_fields__}
    specs.update({f: field_spec(Gains, f) for f in Gains.__dataclass_fields__})
    specs["u_max"] = U_MAX_SPEC
    return specs


def _outside_measured(robot: RobotParams, gains: Gains, u_max: float | None, balance: str) -> str:
    if balance != MEASURED_BALANCE:
        return f"it was measured with the balance law {MEASURED_BALANCE!r} only, not {balance!r}"
    if u_max is None:
        return (
            f"it was measured with the inputs bounded (u_max {U_MAX_SPEC.ui_min:g} to {U_MAX_SPEC.ui_max:g} "
            f"{U_MAX_SPEC.unit}); without a bound, only on the bundled scenarios"
        )
    for name, spec in measured_ranges().items():
        v = float(u_max if name == "u_max" else getattr(gains if name in Gains.__dataclass_fields__ else robot, name))
        if not spec.ui_min <= v <= spec.ui_max:
            unit = f" {spec.unit}" if spec.unit else ""
            return f"{name} = {v:.4g}{unit} is outside {spec.ui_min:g} to {spec.ui_max:g}{unit}, the range it was measured over"
    return ""


@functools.lru_cache(maxsize=256)
def coverage_note(
    robot: RobotParams,
    gains: Gains,
    u_max: float | None,
    balance: str = "cl",
    theta0: float = 0.0,
    distance: float = 0.0,
    at_rest: bool = True,
) -> str:
    """'' if the saturation-aware layer is expected to reach the goal here and was measured to, else one sentence why not.

    In this order: :func:`layer_validity` (the layer itself does not hold: no stable or a barely damped balance
    loop, too slow), a start lean theta0 beyond :func:`holdable_tilt` (no law recovers it under the bound), and a
    setup outside the region the layer was measured over (a parameter outside its slider range, no bound, another
    balance law than the one measured, or a start further than TRIP_DISTANCE from the goal, leaning more than
    MEASURED_TILT or moving).
    """
    v = layer_validity(robot, gains, u_max, balance)
    if not v.ok:
        return f"The saturation-aware layer is not expected to reach the goal here: {v.reason}."
    tilt = holdable_tilt(robot, u_max)
    if abs(theta0) > tilt and u_max is not None:
        return (
            f"The saturation-aware layer cannot reach the goal from here: the start lean {abs(theta0):.3g} rad is more "
            f"than u_max = {u_max:g} N m can hold ({tilt:.3g} rad), so no controller brings the robot back."
        )
    why = _outside_measured(robot, gains, u_max, balance)
    if not why and distance > TRIP_DISTANCE:
        why = f"the start is {distance:.3g} m from the goal; it was measured from starts within {TRIP_DISTANCE:g} m"
    if not why and abs(theta0) > MEASURED_TILT:
        why = f"the start lean is {abs(theta0):.3g} rad; it was measured from leans up to {MEASURED_TILT:g} rad"
    if not why and not at_rest:
        why = "the start is moving; it was measured from starts at rest"
    if why:
        return f"The saturation-aware layer was not measured for this setup: {why} (docs/bounded.md, Coverage)."
    return ""
