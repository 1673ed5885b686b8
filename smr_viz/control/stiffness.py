"""How many RK4 substeps one step of dt needs: the rule, from the closed loop linearized at the goal.

The balance loop's fastest pole grows like 1/sigma^2 near sigma = 0 (-171 /s at the paper's sigma = -0.2,
-3,650 /s at -0.05, -97,000 /s at -0.01, from the k_d u_d term of eq. 19: M_c of eq. 10 grows like
1/sigma^2), and the yaw loop's like (1 + k_b) c4 / J (-25 /s for the paper's robot; -41,000 /s with
r = 1 m, l = 5 cm and k_b = 50). RK4 with a step h is stable for h lambda inside its region, which reaches
-2.785 on the negative real axis and +-2.828i on the imaginary one; outside it a fast mode grows by a
factor per step and the run "diverges" although the robot is stable (parallel parking at sigma = -0.05
blew up at t = 0.010 s with dt = 1 ms).

The rule. rho is the spectral radius of the Jacobian of the closed loop, state for state as the kernels
compute it (every controller, balance law, saturation mode and posture sign), at the goal equilibrium
(upright, at rest, at the goal posture; the input bound is inactive there), by central differences of
the compiled closed loop (:func:`smr_viz.kernels.control.input_parts` and the dynamics). A step of dt is taken as n equal RK4 substeps with

    n = ceil(dt rho / SUBSTEP_REACH),   SUBSTEP_REACH = 0.5,

so that h rho <= 0.5 for h = dt / n. That resolves the fast mode instead of merely keeping it stable: at
h lambda = -0.5 RK4's amplification per step, 0.60677, is within 4e-4 of the exact e^-0.5 (at -1 it is
off by 2 %, at -2.5 it is 0.65 against 0.08, and beyond -2.785 it grows), so halving the step changes a
stable run by about that relative amount, which tests/test_stiffness.py checks over the gains' slider
ranges. The margin to the stability limit (5.6x) covers the state dependence of the Jacobian away from
the goal: measured along parallel parking and switching at the ends of the gain sliders, the spectral
radius stays within 1.5x of its value at the goal on every run that does not fall. What the rule does not
see: within eps = 1 cm of the goal with a large heading error, the blended heading term of eq. 22 is stiff
for a few milliseconds (attitude-tilted, which starts there: 2,300 /s at t = 16 ms against 154 /s at the
goal, so h rho = 2.3 at 1 ms, inside the stability region but not resolved), and the law switches there
(s_x = 0, and the log's cut at psi = +-pi), where no fixed step is better than first order (README,
"Results against the paper"). For the paper's gains
at dt = 1 ms, dt rho = 0.15 and n = 1: those runs are integrated exactly as before. The first sigma that
substeps at dt = 1 ms with the paper's other gains is about -0.125; sigma = -0.05 takes 8 substeps,
-0.01 (the end of the GUI's slider) 195.

Above MAX_SUBSTEPS substeps (200x the work of a step) the simulator refuses, with :class:`StiffLoopError`
naming the rate, the substeps it would take, and a dt (and, when it helps, a sigma) that would work.
"""

from __future__ import annotations

import math

import numpy as np

from ..kernels import backend as _backend
from ..kernels.record import BAL_CL, MODE_NONE, SAT_AWARE, KernelParams

__all__ = [
    "SUBSTEP_REACH",
    "MAX_SUBSTEPS",
    "StiffLoopError",
    "goal_state",
    "closed_loop_jacobian",
    "fastest_rate",
    "substeps_for",
    "with_substeps",
    "substep_note",
]

SUBSTEP_REACH = 0.5  # the largest h rho a substep may have (RK4's real stability limit is 2.785)
MAX_SUBSTEPS = 200  # beyond this the simulator refuses rather than take 200x the work per step
_FD_STEP = 1e-12  # absolute, in every state component at the equilibrium (closed_loop_jacobian)


class StiffLoopError(ValueError):
    """The closed loop is too stiff for the step: it would need more than MAX_SUBSTEPS substeps per step."""


def goal_state(p: KernelParams) -> np.ndarray:
    """The closed loop's equilibrium: at the goal posture, upright, at rest."""
    return np.array([p.goal_x, p.goal_y, p.goal_psi, 0.0, 0.0, 0.0, 0.0, 0.0])


def closed_loop_jacobian(
    p: KernelParams, x: np.ndarray | None = None, kernels: _backend.Backend | None = None
) -> np.ndarray:
    """d x_dot / d x (8 x 8) of the compiled closed loop at x (default: the goal equilibrium), central differences.

    ``kernels``: the implementation to differentiate (default the compiled one; the interpreted one gives the
    same bits, :mod:`smr_viz.kernels.backend`).

    At the goal: the loop is invariant under moving the goal (the posture error g_d^-1 g is left-invariant),
    so it is differentiated with the goal at the origin, where every state component is 0 and an absolute
    step of 1e-12 is exact. The heading term of eq. 22 is blended out as w psi~ with
    w = |s|^2 / (|s|^2 + eps^2): of second order at the goal, but psi~ itself jumps there, so a difference
    picks up (pi / 2) step / eps^2 = 1.6e-8 per unit of gain (kappa k_b c4 / J in the yaw row), negligible;
    every other term keeps its relative precision (all of them vanish at the equilibrium). Elsewhere: steps of 1e-7 (1 + |x_j|),
    divided by the step actually taken.
    """
    if x is None:
        p = p._replace(goal_x=0.0, goal_y=0.0, goal_psi=0.0)
        x0 = np.zeros(8)
        steps = np.full(8, _FD_STEP)
    else:
        x0 = np.asarray(x, dtype=np.float64)
        steps = 1e-7 * (1.0 + np.abs(x0))
    rows = np.zeros((16, 9))
    for j in range(8):
        rows[2 * j, 1:] = x0
        rows[2 * j + 1, 1:] = x0
        rows[2 * j, 1 + j] += steps[j]
        rows[2 * j + 1, 1 + j] -= steps[j]
    taken = rows[0::2, 1:].diagonal() - rows[1::2, 1:].diagonal()
    f = np.empty((16, 8))
    k = kernels or _backend.compiled()
    input_parts, forward_dynamics = k.input_parts, k.forward_dynamics
    for i in range(16):  # closed_loop_rhs as two calls that other callers compile anyway (no third copy)
        xi = rows[i, 1:]
        u1, u2, _us = input_parts(xi, p)
        forward_dynamics(xi, u1, u2, p, f[i])
    return ((f[0::2] - f[1::2]) / taken[:, None]).T


def fastest_rate(p: KernelParams, kernels: _backend.Backend | None = None) -> float:
    """rho: the spectral radius of :func:`closed_loop_jacobian` at the goal (1/s); inf if it is not finite."""
    J = closed_loop_jacobian(p, kernels=kernels)
    if not np.all(np.isfinite(J)):
        return math.inf
    return float(np.max(np.abs(np.linalg.eigvals(J))))


def substeps_for(rate: float, dt: float) -> int:
    """n = ceil(dt rho / SUBSTEP_REACH), at least 1 (may exceed MAX_SUBSTEPS; inf rate: a huge number)."""
    need = dt * rate / SUBSTEP_REACH
    if not math.isfinite(need):
        return 2**62
    return max(1, math.ceil(need))


def _sigma_that_works(p: KernelParams, dt: float, kernels: _backend.Backend | None) -> float | None:
    """A sigma (further from 0) at which the loop needs at most MAX_SUBSTEPS substeps, if changing sigma helps.

    The stiffness that grows near sigma = 0 is the CL law's; with the LQR baseline, no controller, or a
    stiffness from elsewhere (the yaw loop) no sigma helps. Bisected to 2 significant digits.
    """
    if p.controller == MODE_NONE or p.balance != BAL_CL:
        return None
    limit = MAX_SUBSTEPS * SUBSTEP_REACH / dt

    def ok(s: float) -> bool:
        return fastest_rate(p._replace(sigma=s), kernels) <= limit

    bad, good = p.sigma, None
    s = p.sigma
    for _ in range(60):
        s *= 1.5
        if s < -5.0:  # the end of the GUI's sigma slider; the upright is unstable long before
            return None
        if ok(s):
            good = s
            break
        bad = s
    if good is None:
        return None
    while abs(good - bad) > 0.005 * abs(good):
        mid = 0.5 * (good + bad)
        if ok(mid):
            good = mid
        else:
            bad = mid
    return good


def with_substeps(
    p: KernelParams, dt: float, regime_rate: float = 0.0, kernels: _backend.Backend | None = None
) -> KernelParams:
    """p with ``substeps`` and ``fastest_rate`` set by the rule for a step of dt; StiffLoopError above MAX_SUBSTEPS.

    ``regime_rate`` (1/s): the fastest rate of a regime the loop enters away from the goal, which the Jacobian at
    the goal does not see; the rule uses the larger of the two. The saturation-aware layer's clamped regime is one
    (:attr:`smr_viz.control.budget.MotionBudget.fastest_rate`: with the wheel-speed error clamped, the body's
    (theta, theta_dot) block can be 40x stiffer than the loop at the goal, and RK4 then chatters and the wheel
    runs away).
    ``kernels``: the implementation the rule evaluates the closed loop with (default the compiled one).
    """
    at_goal = fastest_rate(p, kernels)
    rate = max(at_goal, regime_rate)
    n = substeps_for(rate, dt)
    if n > MAX_SUBSTEPS:
        if not math.isfinite(rate):
            if p.balance == BAL_CL:
                why = f"choose sigma (now {p.sigma:g}) inside the stable interval (smr-viz stability)"
            else:
                why = "the LQR baseline's gain for this robot is too large; use balance = 'cl'"
            raise StiffLoopError(
                "the closed loop is singular at the upright: its linearization is not finite, so no step "
                f"integrates it; {why}"
            )
        hint = f"use dt <= {MAX_SUBSTEPS * SUBSTEP_REACH / rate:.2g} s"
        sigma = (
            _sigma_that_works(p, dt, kernels) if rate == at_goal else None
        )  # its search sees the rate at the goal only
        if sigma is not None:
            hint += f", or sigma <= {sigma:.2g} with these gains"
        where = "at the goal" if rate == at_goal else "in the saturation-aware layer's clamped regime"
        raise StiffLoopError(
            f"the closed loop is too stiff for dt = {dt:g} s: its fastest mode {where} is {rate:.3g} /s "
            f"(sigma = {p.sigma:g}, k_d = {p.k_d:g}, k_b = {p.k_b:g}), so RK4 would need {n} substeps per step, "
            f"more than the {MAX_SUBSTEPS} allowed; {hint}"
        )
    return p._replace(substeps=n, fastest_rate=rate)


def substep_note(p: KernelParams, dt: float) -> str:
    """One line on how a step of dt is integrated: '' with one substep, else how many and why."""
    n = p.substeps
    if n <= 1:
        return ""
    where = (
        "at the goal"
        if p.saturation != SAT_AWARE
        else "(at the goal or in the saturation-aware layer's clamped regime)"
    )
    return (
        f"each step of dt = {dt:g} s is {n} RK4 substeps of {dt / n:.3g} s: the closed loop's fastest mode {where} "
        f"is {p.fastest_rate:.3g} /s, and a substep h keeps h x rate <= {SUBSTEP_REACH:g} (dt x rate = "
        f"{dt * p.fastest_rate:.3g})"
    )
