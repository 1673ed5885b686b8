"""States, postures and the packing of parameters for the compiled kernels."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from . import kernels as K
from .params import Gains, RobotParams, SimConfig

__all__ = ["State", "Posture", "STATE_FIELDS", "pack", "POSTURE_EPS"]

STATE_FIELDS: tuple[str, ...] = ("x", "y", "psi", "varphi", "theta", "psi_dot", "varphi_dot", "theta_dot")

# Radius (m) inside which the heading term psi~ of eq. 22 is blended out, see
# kernels.posture_terms. Well below the 0.02 m at which a run counts as converged.
POSTURE_EPS = 0.01


def _finite(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return float(value)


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
            object.__setattr__(self, f.name, _finite(f.name, getattr(self, f.name)))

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
            object.__setattr__(self, f.name, _finite(f.name, getattr(self, f.name)))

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
