"""What the compiled kernels read: one typed, immutable record of named values.

:class:`KernelParams` holds everything a right-hand side needs (the robot's derived constants,
the gains, the options, the goal, the saturation-aware layer's caps and the LQR row) as one
named tuple of plain floats and ints. numba passes it by value, so inside a compiled loop
the fields are values in registers, not loads from memory; a kernel reads ``p.sigma``,
never an index. It is built in one place from the parameter dataclasses:
:func:`smr_viz.model.kernel_params`.

It imports only :mod:`smr_viz.params` (for the option names): the kernels and the host code both stand on it.
"""

from __future__ import annotations

from typing import NamedTuple

from ..params import BALANCE_LAWS, CONTROLLER_MODES, SATURATIONS

__all__ = [
    "KernelParams",
    "MODE_NONE",
    "MODE_BALANCE",
    "MODE_FULL",
    "SAT_CLIP",
    "SAT_AWARE",
    "BAL_CL",
    "BAL_LQR",
    "CONTROLLER_CODE",
    "SATURATION_CODE",
    "BALANCE_CODE",
    "STATUS_OK",
    "STATUS_FALLEN",
    "STATUS_DIVERGED",
    "N_COLS",
]

# The options as small integers (SimConfig's string choices, in the order params.py lists them).
MODE_NONE, MODE_BALANCE, MODE_FULL = (CONTROLLER_MODES.index(m) for m in ("none", "balance", "full"))
SAT_CLIP, SAT_AWARE = (SATURATIONS.index(m) for m in ("clip", "aware"))
BAL_CL, BAL_LQR = (BALANCE_LAWS.index(m) for m in ("cl", "lqr"))
CONTROLLER_CODE: dict[str, int] = {m: i for i, m in enumerate(CONTROLLER_MODES)}
SATURATION_CODE: dict[str, int] = {m: i for i, m in enumerate(SATURATIONS)}
BALANCE_CODE: dict[str, int] = {m: i for i, m in enumerate(BALANCE_LAWS)}

# How a run (or one robot of a batch) stands after a step.
STATUS_OK, STATUS_FALLEN, STATUS_DIVERGED = 0, 1, 2

# Columns of a recorded row (the trace names of smr_viz.trace.TRACE_FIELDS).
N_COLS = 17


class KernelParams(NamedTuple):
    """The kernels' parameters (SI units, rad). Built by :func:`smr_viz.model.kernel_params`."""

    # robot: Table 1 and Lemma 1 (derived constants, computed by RobotParams)
    J: float  # yaw inertia J = J_w3 + J_b3
    h: float  # m_b ell
    a: float  # J_w2 + m r^2
    b: float  # J_b2 + m_b ell^2
    ell: float  # axle to the body's centre of mass
    r: float  # wheel radius
    g: float  # gravity
    c3: float  # Lemma 1
    c4: float  # Lemma 1
    l: float  # wheel distance
    # gains (sec. 5.2)
    sigma: float  # eq. 10
    kappa: float  # eq. 22
    k_d: float  # eq. 19
    k_c: float  # eq. 19
    k_b: float  # eq. 28
    k_F: float  # eq. 23
    # options
    u_max: float  # bound on |u1|, |u2| (inf: unbounded)
    controller: int  # MODE_NONE, MODE_BALANCE, MODE_FULL
    posture_sign: float  # -1: u1 = u_s - u_b1 (working), +1: u1 = u_s + u_b1 (as printed)
    saturation: int  # SAT_CLIP, SAT_AWARE
    balance: int  # BAL_CL (eq. 19) or BAL_LQR (the baseline)
    theta_limit: float  # |theta| at which the body counts as fallen
    posture_eps: float  # radius inside which the heading term of eq. 22 is blended out
    # the goal posture P_d = [psi, x, y]
    goal_psi: float
    goal_x: float
    goal_y: float
    # the saturation-aware layer's caps (smr_viz.control.budget; 0 when it only balances)
    v_max: float  # m/s
    omega_max: float  # rad/s
    e_max: float  # rad/s, the largest wheel-speed error the balance loop is shown
    ref_gain: float  # the governor's factor at the goal (<= 1: the near-goal cascade's stability)
    # the LQR baseline's row u1 = -K [theta, varphi_dot, theta_dot] (smr_viz.control.baseline)
    lqr_theta: float
    lqr_varphi_dot: float
    lqr_theta_dot: float
    # integration (smr_viz.control.stiffness): a step of dt is `substeps` RK4 substeps of dt / substeps
    substeps: int  # from the closed loop's fastest mode at the goal; 1 for the paper's gains at dt = 1 ms
    fastest_rate: float  # 1/s, the spectral radius the rule used (not read by the kernels; for messages)
