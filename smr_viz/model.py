"""States, postures and the packing of parameters for the compiled kernels."""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass

import numpy as np

from . import kernels as K
from .params import Gains, RobotParams, SimConfig, shown

__all__ = ["State", "Posture", "STATE_FIELDS", "pack", "POSTURE_EPS"]

STATE_FIELDS: tuple[str, ...] = ("x", "y", "psi", "varphi", "theta", "psi_dot", "varphi_dot", "theta_dot")

# Radius (m) inside which the heading term psi~ of eq. 22 is blended out, see
# kernels.posture_terms. Well below the 0.02 m at which a run counts as converged.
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


def _checked(owner: str, name: str, value: object) -> float:
    """value as a float if it is a number in the allowed range of field ``name``, else ValueError."""
    lo, hi, unit, what = _RANGES[name]
    allowed = f"[{lo:g}, {hi:g}] {unit}" if name != "theta" else "[-3.14159, 3.14159] rad"
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{owner}.{name} must be a number in {allowed}, got {shown(value)}")
    try:
        v = float(value)
    except OverflowError:  # an int too large for a float
        raise ValueError(f"{owner}.{name} = {shown(value)} is not allowed: {what}; allowed {allowed}") from None
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ValueError(f"{owner}.{name} = {v!r} is not allowed: {what}; allowed {allowed}")
    return v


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
            object.__setattr__(self, f.name, _checked("initial", f.name, getattr(self, f.name)))

    def to_array(self) -> np.ndarray:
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
            object.__setattr__(self, f.name, _checked("goal", f.name, getattr(self, f.name)))

    def replace(self, **changes: float) -> Posture:
        return dataclasses.replace(self, **changes)


def pack(
    robot: RobotParams,
    gains: Gains,
    config: SimConfig,
    goal: Posture = Posture(),
    aware: np.ndarray | None = None,
) -> np.ndarray:
    """The packed float64 parameter vector read by :mod:`smr_viz.kernels`."""
    p = np.zeros(K.N_PARAMS)
    p[K.I_J] = robot.J
    p[K.I_H] = robot.h
    p[K.I_A] = robot.a
    p[K.I_B] = robot.b
    p[K.I_ELL] = robot.ell
    p[K.I_R] = robot.r
    p[K.I_G] = robot.g
    p[K.I_C3] = robot.c3
    p[K.I_C4] = robot.c4
    p[K.I_L] = robot.l
    p[K.I_SIGMA] = gains.sigma
    p[K.I_KAPPA] = gains.kappa
    p[K.I_KD] = gains.k_d
    p[K.I_KC] = gains.k_c
    p[K.I_KB] = gains.k_b
    p[K.I_KF] = gains.k_F
    p[K.I_UMAX] = math.inf if config.u_max is None else config.u_max
    p[K.I_GPSI] = goal.psi
    p[K.I_GX] = goal.x
    p[K.I_GY] = goal.y
    p[K.I_MODE] = {"none": K.MODE_NONE, "balance": K.MODE_BALANCE, "full": K.MODE_FULL}[config.controller]
    p[K.I_SIGN] = -1.0 if config.posture_sign == "working" else 1.0
    p[K.I_EPS] = POSTURE_EPS
    p[K.I_SAT] = K.SAT_AWARE if config.saturation == "aware" else K.SAT_CLIP
    p[K.I_THLIM] = config.theta_limit
    if config.balance == "lqr":
        from .control.baseline import lqr_gain

        p[K.I_BAL] = K.BAL_LQR
        p[K.I_LQR0 : K.I_LQR0 + 3] = lqr_gain(robot)
    if aware is not None:
        p[K.I_AW0 : K.I_AW0 + len(aware)] = aware
    return p
