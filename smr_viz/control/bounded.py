"""The saturation-aware motion layer (parameters packed for the kernels)."""

from __future__ import annotations

import numpy as np

from ..params import Gains, RobotParams, SimConfig


def aware_params(robot: RobotParams, gains: Gains, config: SimConfig) -> np.ndarray:
    """Packed parameters of the saturation-aware layer (none yet)."""
    del robot, gains, config
    return np.zeros(0)
