"""States, postures, and the record of parameters the compiled kernels read.

Imported by every command, ``smr-viz --help`` and ``smr-viz scenarios`` included: numpy, scipy and the
kernels are imported by the functions that use them, not here (docs/performance.md, "Start-up").
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from .kernels.record import BALANCE_CODE, CONTROLLER_CODE, SATURATION_CODE, KernelParams
from .params import FieldSpec, Gains, RobotParams, SimConfig

if TYPE_CHECKING:
    import numpy as np

    from .kernels.backend import Backend

__all__ = ["State", "Posture", "STATE_FIELDS", "field_range", "kernel_params", "POSTURE_EPS"]

STATE_FIELDS: tuple[str, ...] = ("x", "y", "psi", "varphi", "theta", "psi_dot", "varphi_dot", "theta_dot")

# Radius (m) inside which the heading term psi~ of eq. 22 is blended out, see
# kernels.posture.posture_terms. Well below the 0.02 m at which a run counts as converged.
POSTURE_EPS = 0.01


# Allowed values of the state and posture fields: (lo, hi, unit, what). Wide enough for any
# manoeuvre a user can ask for, narrow enough that every derived quantity (the SE(2) log, the
# energies, the plots' ranges) stays finite.
_POSITION = (-1e4, 1e4, "m", "positions are within 10 km of the origin")
_ANGLE = (-1e4, 1e4, "rad", "angles are within 1e4 rad")
_RATE = (-1e3, 1e3, "rad/s", "rates are within 1000 rad/s")
_RANGES: dict[str, tuple[float, float, str, str]] = {
    "x": _POSITION,
    "y": _POSITION,
    "psi": _ANGLE,
    "varphi": (-1e7, 1e7, "rad", "the wheel angle is within 1e7 rad"),
    "theta": (-math.pi, math.pi, "rad", "the pitch is within [-pi, pi] (pi: hanging straight down)"),
    "psi_dot": _RATE,
    "varphi_dot": _RATE,
    "theta_dot": _RATE,
}


# What a GUI offers for them: (slider range, step) and the label's words.
_UI: dict[str, tuple[float, float, float]] = {
    "x": (-10.0, 10.0, 0.01),
    "y": (-10.0, 10.0, 0.01),
    "psi": (-math.pi, math.pi, 0.01),
    "varphi": (-10.0, 10.0, 0.01),
    "theta": (-math.pi, math.pi, 0.01),
    "psi_dot": (-10.0, 10.0, 0.01),
    "varphi_dot": (-10.0, 10.0, 0.01),
    "theta_dot": (-10.0, 10.0, 0.01),
}
_EXPLAIN = {  # one plain sentence per field, for a student (the app shows it under the control)
    "x": ("The start position along x.", "Where the robot should end up, along x."),
    "y": ("The start position along y.", "Where the robot should end up, along y."),
    "psi": (
        "The direction the robot faces at the start (0: along +x, pi/2: along +y).",
        "The direction the robot should face at the end (0: along +x, pi/2: along +y).",
    ),
    "varphi": ("The mean wheel angle at the start.", "The mean wheel angle."),
    "theta": ("The tilt of the body at the start: 0 is upright, positive leans forwards.", "The tilt of the body."),
    "psi_dot": ("The turning rate at the start.", "The turning rate."),
    "varphi_dot": ("The wheel speed at the start.", "The wheel speed."),
    "theta_dot": ("The tipping rate of the body at the start.", "The tipping rate of the body."),
}
_WORDS = {
    "x": "x",
    "y": "y",
    "psi": "heading psi",
    "varphi": "wheel angle varphi",
    "theta": "pitch theta",
    "psi_dot": "yaw rate psi_dot",
    "varphi_dot": "wheel rate varphi_dot",
    "theta_dot": "pitch rate theta_dot",
}


def field_range(cls: type, name: str) -> FieldSpec:
    """The definition of field ``name`` of :class:`State` (an initial condition) or :class:`Posture` (the goal),
    in the form of :func:`smr_viz.params.field_spec`: label, unit, allowed range, slider range."""
    if cls not in (State, Posture) or name not in {f.name for f in dataclasses.fields(cls)}:
        raise KeyError(name)
    lo, hi, unit, what = _RANGES[name]
    ui_min, ui_max, step = _UI[name]
    goal = cls is Posture
    return FieldSpec(
        name=name,
        label=f"goal {name}" if goal else f"{name}0",
        unit=unit,
        lo=lo,
        hi=hi,
        lo_open=False,
        hi_open=False,
        ui_min=ui_min,
        ui_max=ui_max,
        step=step,
        doc=f"{'the goal' if goal else 'the initial'} {_WORDS[name]}; {what}",
        explain=_EXPLAIN[name][1 if goal else 0],
    )


@dataclass(frozen=True)
class State:
    """Full state X = [x, y, psi, varphi, theta, psi_dot, varphi_dot, theta_dot] (m, rad, /s)."""

    x: float = 0.0
    y: float = 0.0
    psi: float = 0.0
    varphi: float = 0.0
    theta: float = 0.0
    psi_dot: float = 0.0
    varphi_dot: float = 0.0
    theta_dot: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, field_range(State, f.name).check(getattr(self, f.name), "initial"))

    def to_array(self) -> np.ndarray:
        import numpy as np

        return np.array([getattr(self, n) for n in STATE_FIELDS], dtype=np.float64)

    @classmethod
    def from_array(cls, x: np.ndarray) -> State:
        return cls(**{n: float(v) for n, v in zip(STATE_FIELDS, x, strict=True)})

    def replace(self, **changes: float) -> State:
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class Posture:
    """A planar posture P = [psi, x, y] (the paper's order), e.g. the goal."""

    psi: float = 0.0
    x: float = 0.0
    y: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, field_range(Posture, f.name).check(getattr(self, f.name), "goal"))

    def replace(self, **changes: float) -> Posture:
        return dataclasses.replace(self, **changes)


_ORIGIN = Posture()


def _lqr_row(robot: RobotParams) -> tuple[float, float, float]:
    """The LQR baseline's gain row, or ValueError saying why this robot has none."""
    import numpy as np

    from .control.baseline import lqr_gain

    try:
        k = lqr_gain(robot)
    except np.linalg.LinAlgError as e:  # the Riccati equation has no stabilizing solution (scipy gives up)
        raise ValueError(
            f"balance = 'lqr' is not available for this robot: its linearized pitch has no stabilizing LQR gain "
            f"for the baseline's weights ({e}); use balance = 'cl', the controlled-Lagrangian law"
        ) from None
    if not np.all(np.isfinite(k)):
        raise ValueError(
            "balance = 'lqr' is not available for this robot: its LQR gain is not finite; use balance = 'cl'"
        )
    return float(k[0]), float(k[1]), float(k[2])


def kernel_params(
    robot: RobotParams, gains: Gains, config: SimConfig, goal: Posture = _ORIGIN, *, kernels: Backend | None = None
) -> KernelParams:
    """The one record the compiled kernels read, built from the parameter dataclasses.

    Every caller (the simulator, the batched analyses, the sweeps) builds its kernel parameters
    here, so none can forget a part: the saturation-aware layer's caps (computed when that layer
    can run: ``saturation = "aware"`` with the full controller; zero otherwise), the LQR row
    (when ``balance = "lqr"``) and the number of RK4 substeps per step of ``config.dt``
    (:mod:`smr_viz.control.stiffness`; with the saturation-aware layer the rule also resolves its clamped
    regime, :attr:`~smr_viz.control.budget.MotionBudget.fastest_rate`) come with the rest. Raises
    :class:`~smr_viz.control.stiffness.StiffLoopError` (a ValueError) when the closed loop is too stiff
    for ``config.dt``. ``kernels``: the implementation the substep rule evaluates the closed loop with
    (:mod:`smr_viz.kernels.backend`; default the compiled one).
    """
    from .control.stiffness import with_substeps

    caps = (0.0, 0.0, 0.0, 0.0)
    regime_rate = 0.0
    if config.saturation == "aware" and config.controller == "full":
        from .control.budget import motion_budget

        budget = motion_budget(robot, gains, config.u_max, config.balance)
        caps = (budget.v_max, budget.omega_max, budget.e_max, budget.ref_gain)
        if math.isfinite(budget.fastest_rate):  # the clamped regime's stiffness (not finite: no linear loop)
            regime_rate = budget.fastest_rate
    lqr = _lqr_row(robot) if config.balance == "lqr" else (0.0, 0.0, 0.0)
    p = KernelParams(
        J=robot.J,
        h=robot.h,
        a=robot.a,
        b=robot.b,
        ell=robot.ell,
        r=robot.r,
        g=robot.g,
        c3=robot.c3,
        c4=robot.c4,
        l=robot.l,
        sigma=gains.sigma,
        kappa=gains.kappa,
        k_d=gains.k_d,
        k_c=gains.k_c,
        k_b=gains.k_b,
        k_F=gains.k_F,
        u_max=math.inf if config.u_max is None else config.u_max,
        controller=CONTROLLER_CODE[config.controller],
        posture_sign=-1.0 if config.posture_sign == "working" else 1.0,
        saturation=SATURATION_CODE[config.saturation],
        balance=BALANCE_CODE[config.balance],
        theta_limit=config.theta_limit,
        posture_eps=POSTURE_EPS,
        goal_psi=goal.psi,
        goal_x=goal.x,
        goal_y=goal.y,
        v_max=caps[0],
        omega_max=caps[1],
        e_max=caps[2],
        ref_gain=caps[3],
        lqr_theta=lqr[0],
        lqr_varphi_dot=lqr[1],
        lqr_theta_dot=lqr[2],
        substeps=1,
        fastest_rate=0.0,
    )
    return with_substeps(p, config.dt, regime_rate, kernels)
