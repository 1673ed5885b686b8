"""Portraits of the balance loop: its eigenvalues along sigma, and the shaped energy's level sets.

- :func:`sigma_locus`: the eigenvalues of the balance loop linearized at the upright
  (:mod:`smr_viz.control.linear`, eq. 19 with eqs. 15 and 18) as sigma sweeps a range: a root
  locus in sigma, each of the three branches followed continuously, with the interval in which the
  upright is asymptotically stable for these gains and eq. 17's bound for u_c alone.
- :func:`energy_levels`: level curves of the shaped energy E_c of eq. 16 in the (theta, theta_dot)
  plane at a fixed momentum J_phi (conserved by the controlled Lagrangian when k_d = 0):

      E_c = J_phi^2 / (2 a) + m(theta) theta_dot^2 / 2 + h g cos(theta),
      m(theta) = b - h^2 r^2 cos^2(theta) / a + sigma a rho(theta)^2,

  so on the level E the rate is theta_dot = +-sqrt(2 (E - J_phi^2 / (2 a) - h g cos theta) / m(theta)),
  in closed form. With k_d = 0 a run stays on one level; with k_d > 0 it crosses inward (towards
  the upright, the maximum of E_c: eq. 17 makes m(0) < 0).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from .analysis import stable_sigma_interval
from .control.linear import balance_linearization
from .dynamics import shaped_mass
from .params import Gains, RobotParams, field_spec, sigma_interval_eq17

__all__ = ["SigmaLocus", "sigma_locus", "EnergyLevels", "energy_levels", "level_at", "momentum"]


@dataclass(frozen=True)
class SigmaLocus:
    """Eigenvalues of the linearized balance loop along sigma.

    ``eigenvalues[i, k]`` is branch k at ``sigma[i]`` (the branches are continued from one sigma to
    the next by nearest match, so each column is one continuous curve); ``current`` and
    ``current_eigenvalues`` are the gains' own sigma; ``stable`` the interval with an asymptotically
    stable upright for these gains (None if there is none); ``eq17`` eq. 17's interval for u_c alone.
    """

    sigma: np.ndarray
    eigenvalues: np.ndarray
    current: float
    current_eigenvalues: np.ndarray
    stable: tuple[float, float] | None
    eq17: tuple[float, float]

    @property
    def max_real(self) -> np.ndarray:
        """The largest real part at each sigma (< 0: asymptotically stable)."""
        return np.max(np.real(self.eigenvalues), axis=1)


def _follow(prev: np.ndarray, ev: np.ndarray) -> np.ndarray:
    """ev reordered so that entry k is the one nearest prev[k] (the permutation with the least total distance)."""
    best = min(itertools.permutations(range(len(ev))), key=lambda p: float(np.sum(np.abs(ev[list(p)] - prev))))
    return ev[list(best)]


def sigma_locus(robot: RobotParams, gains: Gains, sigmas: np.ndarray | None = None, n: int = 300) -> SigmaLocus:
    """The locus over ``sigmas`` (default: n values log-spaced in |sigma| over the GUI slider's range of sigma)."""
    if sigmas is None:
        spec = field_spec(Gains, "sigma")
        sigmas = -np.logspace(math.log10(-spec.ui_min), math.log10(-spec.ui_max), n)
    sigmas = np.asarray(sigmas, dtype=np.float64)
    if sigmas.ndim != 1 or sigmas.size == 0 or not np.all(np.isfinite(sigmas)) or np.any(sigmas >= 0):
        raise ValueError("sigma_locus needs a non-empty list of finite negative sigmas")
    out = np.empty((len(sigmas), 3), dtype=np.complex128)
    prev: np.ndarray | None = None
    for i, s in enumerate(sigmas):
        ev = np.linalg.eigvals(balance_linearization(robot, gains.replace(sigma=float(s))))
        ev = ev[np.argsort(-ev.real)] if prev is None else _follow(prev, ev)
        out[i] = prev = ev
    current = np.linalg.eigvals(balance_linearization(robot, gains))
    return SigmaLocus(
        sigma=sigmas,
        eigenvalues=out,
        current=gains.sigma,
        current_eigenvalues=current[np.argsort(-current.real)],
        stable=stable_sigma_interval(robot, gains),
        eq17=sigma_interval_eq17(robot),
    )


def momentum(x: np.ndarray, robot: RobotParams, sigma: float) -> float:
    """J_phi = a varphi_dot + (a rho + h r cos theta) theta_dot: the momentum conjugate to varphi (proof of Prop. 1)."""
    _rho, mc12, _mc22 = shaped_mass(float(x[4]), robot, sigma)
    return robot.a * float(x[6]) + mc12 * float(x[7])


@dataclass(frozen=True)
class EnergyLevels:
    """Level curves of E_c in the (theta, theta_dot) plane at momentum ``J_phi``.

    ``curves[k]`` is an (m, 2) array of (theta, theta_dot) points on the level ``levels[k]``: the upper
    branch left to right, then the lower branch right to left (a closed curve where the level is one),
    with NaN rows where the level has no point (uPlot and other plotters break the line there).
    """

    levels: np.ndarray
    curves: tuple[np.ndarray, ...]
    J_phi: float
    sigma: float


def _mass_theta(theta: np.ndarray, robot: RobotParams, sigma: float) -> np.ndarray:
    """m(theta) = b - h^2 r^2 cos^2(theta) / a + sigma a rho^2 (eq. 16's theta_dot^2 coefficient, times 2)."""
    c = np.cos(theta)
    rho = -(1.0 + robot.h * robot.r * c / robot.a) / sigma
    return robot.b - (robot.h * robot.r * c) ** 2 / robot.a + sigma * robot.a * rho * rho


def level_at(theta: np.ndarray, theta_dot: np.ndarray, robot: RobotParams, sigma: float, J_phi: float) -> np.ndarray:
    """E_c of eq. 16 at (theta, theta_dot) and momentum J_phi: the level of the portrait a state lies on."""
    theta = np.asarray(theta, dtype=np.float64)
    return (
        J_phi * J_phi / (2.0 * robot.a)
        + 0.5 * _mass_theta(theta, robot, sigma) * np.asarray(theta_dot) ** 2
        + (robot.h * robot.g * np.cos(theta))
    )


def energy_levels(
    robot: RobotParams,
    sigma: float,
    levels: np.ndarray,
    J_phi: float = 0.0,
    theta_range: tuple[float, float] = (-math.pi, math.pi),
    n: int = 721,
) -> EnergyLevels:
    """The curves E_c(theta, theta_dot) = E for each E in ``levels`` (module docstring), over theta_range."""
    if not (math.isfinite(sigma) and sigma < 0):
        raise ValueError(f"sigma = {sigma!r} is not allowed: it must be negative")
    theta = np.linspace(theta_range[0], theta_range[1], n)
    m = _mass_theta(theta, robot, sigma)
    base = J_phi * J_phi / (2.0 * robot.a) + robot.h * robot.g * np.cos(theta)
    curves = []
    for level in np.asarray(levels, dtype=np.float64):
        with np.errstate(invalid="ignore", divide="ignore"):
            rate = np.sqrt(2.0 * (level - base) / m)
        rate[~np.isfinite(rate)] = np.nan
        upper = np.column_stack([theta, rate])
        lower = np.column_stack([theta[::-1], -rate[::-1]])
        curves.append(np.vstack([upper, [[np.nan, np.nan]], lower]))
    return EnergyLevels(np.asarray(levels, dtype=np.float64), tuple(curves), float(J_phi), float(sigma))
