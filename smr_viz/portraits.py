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
- :func:`phase_portrait`: the closed level curves around the upright, named by their amplitude A
  (the curve through (+-A, 0)): E_c = J_phi^2 / (2 a) + h g cos A, so
  theta_dot = +-sqrt(2 h g (cos A - cos theta) / m(theta)) for |theta| <= A. A level is closed while
  m < 0 on [-A, A] (:func:`amplitude_limit`); for a sigma outside eq. 17's interval m(0) >= 0, the
  upright is no maximum of E_c and there are no closed levels. J_phi only shifts the levels' values,
  not their shapes.
- :func:`balance_verdict`: whether the upright is asymptotically stable for the gains in force, stable
  but not asymptotically (eigenvalues on the imaginary axis: the undamped CL law's bounded
  oscillation, E_c conserved), or unstable.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .analysis import stable_sigma_interval
from .control.linear import balance_eigenvalues, balance_linearization
from .dynamics import shaped_mass
from .params import Gains, RobotParams, field_spec, sigma_interval_eq17

__all__ = [
    "SigmaLocus",
    "sigma_locus",
    "EnergyLevels",
    "energy_levels",
    "level_at",
    "momentum",
    "Verdict",
    "balance_verdict",
    "PhasePortrait",
    "phase_portrait",
    "amplitude_limit",
    "amplitude_of",
    "closed_level",
]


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


# ---- the verdict for the gains in force ----------------------------------------------------------
VERDICT_TOL = 1e-9  # relative: a real part within 1e-9 of the largest eigenvalue's modulus counts as 0


@dataclass(frozen=True)
class Verdict:
    """How the balance loop behaves near the upright for the gains in force (from its linearization).

    ``kind``: ``asymptotic`` (every eigenvalue in the left half-plane: the body settles upright),
    ``marginal`` (the largest real part is 0 to rounding: a bounded oscillation that never dies out, as
    the undamped CL law's, which conserves E_c; stable but not asymptotically stable) or ``unstable``
    (an eigenvalue in the right half-plane: the swing grows). ``eigenvalues`` sorted by real part.
    """

    kind: Literal["asymptotic", "marginal", "unstable"]
    eigenvalues: np.ndarray
    max_real: float

    def sentence(self, gains: Gains) -> str:
        """The verdict in plain words, for the app's readout."""
        if self.kind == "asymptotic":
            return "asymptotically stable: a small push dies out and the body settles upright"
        if self.kind == "marginal":
            if gains.k_d == 0.0 and gains.k_c == 1.0:
                return (
                    "stable, but not asymptotically: with k_d = 0 the shaped energy E_c is conserved, so the "
                    "body keeps swinging with the same amplitude (it neither falls nor settles)"
                )
            return "stable, but not asymptotically: a small push leaves an oscillation that never dies out"
        return (
            f"unstable: an eigenvalue has real part {self.max_real:+.3g} /s > 0, so a small swing grows until "
            "the body falls"
        )


def balance_verdict(robot: RobotParams, gains: Gains) -> Verdict:
    """The :class:`Verdict` of the paper's balance law (eq. 19) linearized at the upright, for these gains."""
    ev = balance_eigenvalues(robot, gains)
    if not np.all(np.isfinite(ev)):
        return Verdict("unstable", ev, math.inf)
    top = float(np.max(np.real(ev)))
    tol = VERDICT_TOL * max(1.0, float(np.max(np.abs(ev))))
    kind: Literal["asymptotic", "marginal", "unstable"]
    kind = "asymptotic" if top < -tol else ("marginal" if top <= tol else "unstable")
    return Verdict(kind, ev, top)


# ---- the phase portrait: closed levels of E_c around the upright -------------------------------------
def amplitude_limit(robot: RobotParams, sigma: float, theta_max: float = math.pi / 2) -> float:
    """The largest amplitude A <= theta_max whose level is a closed curve: m(theta) < 0 on [0, A]
    (m is even in theta). 0 if m(0) >= 0 (sigma outside eq. 17's interval: no closed levels)."""
    if not (math.isfinite(sigma) and sigma < 0):
        raise ValueError(f"sigma = {sigma!r} is not allowed: it must be negative")
    if not (math.isfinite(theta_max) and 0 < theta_max <= math.pi):
        raise ValueError(f"theta_max = {theta_max!r} is not allowed: choose an angle in (0, pi] rad")
    grid = np.linspace(0.0, theta_max, 2001)
    m = _mass_theta(grid, robot, sigma)
    if m[0] >= 0:
        return 0.0
    bad = np.flatnonzero(m >= 0)
    if bad.size == 0:
        return theta_max
    lo, hi = float(grid[bad[0] - 1]), float(grid[bad[0]])
    for _ in range(60):  # bisect the sign change of m to machine precision
        mid = 0.5 * (lo + hi)
        if float(_mass_theta(np.array([mid]), robot, sigma)[0]) < 0:
            lo = mid
        else:
            hi = mid
    return lo * (1.0 - 1e-6)  # strictly inside, where the rate is finite


def closed_level(robot: RobotParams, sigma: float, amplitude: float, n: int = 48) -> np.ndarray:
    """The closed level of amplitude A as an (2 n, 2) array of (theta, theta_dot): the upper branch from
    (-A, 0) to (A, 0), then the lower one back; the points bunched towards the turning points (theta =
    -A cos s, s evenly spaced), which both branches reach exactly."""
    A = float(amplitude)
    if not (0 < A <= math.pi):
        raise ValueError(f"amplitude = {amplitude!r} is not allowed: choose an angle in (0, pi] rad")
    s = np.linspace(0.0, math.pi, n)
    theta = -A * np.cos(s)
    m = _mass_theta(theta, robot, sigma)
    num = 2.0 * robot.h * robot.g * (math.cos(A) - np.cos(theta))
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.sqrt(np.maximum(num / m, 0.0))
    rate[0] = rate[-1] = 0.0  # the turning points, exactly
    upper = np.column_stack([theta, rate])
    lower = np.column_stack([theta[::-1], -rate[::-1]])
    return np.vstack([upper, lower])


def amplitude_of(theta: float, theta_dot: float, robot: RobotParams, sigma: float) -> float | None:
    """The amplitude of the closed level through (theta, theta_dot), or None if that level is not closed
    around the upright (then it is not one of the portrait's curves)."""
    m = float(_mass_theta(np.array([theta]), robot, sigma)[0])
    if m >= 0:
        return None
    c = math.cos(theta) + m * theta_dot * theta_dot / (2.0 * robot.h * robot.g)
    if not -1.0 <= c <= 1.0:
        return None
    A = math.acos(c)
    return A if 0 < A <= amplitude_limit(robot, sigma) else None


@dataclass(frozen=True)
class PhasePortrait:
    """Closed levels of E_c around the upright in the (theta, theta_dot) plane, for one sigma.

    ``amplitudes[k]`` names curve ``curves[k]`` (see :func:`closed_level`) and ``levels[k]`` is its value of
    E_c at momentum ``J_phi`` (J); ``through`` is the index of the curve through the state asked for (or
    None); ``limit`` the largest closed amplitude (0: none, sigma outside eq. 17's interval).
    """

    sigma: float
    J_phi: float
    amplitudes: np.ndarray
    levels: np.ndarray
    curves: tuple[np.ndarray, ...]
    limit: float
    through: int | None = None


def phase_portrait(
    robot: RobotParams,
    sigma: float,
    J_phi: float = 0.0,
    through: tuple[float, float] | None = None,
    n_levels: int = 5,
    theta_max: float = math.pi / 2,
    n: int = 48,
) -> PhasePortrait:
    """``n_levels`` closed levels evenly spaced in amplitude up to :func:`amplitude_limit` (a tenth short of
    it), plus the level through the state ``through`` = (theta, theta_dot) if that one is closed."""
    if not (isinstance(n_levels, int) and 1 <= n_levels <= 50):
        raise ValueError(f"n_levels = {n_levels!r} is not allowed: choose from 1 to 50 levels")
    limit = amplitude_limit(robot, sigma, theta_max)
    amps: list[float] = []
    if limit > 0:
        amps = [0.9 * limit * (k + 1) / n_levels for k in range(n_levels)]
    idx = None
    if through is not None:
        a = amplitude_of(float(through[0]), float(through[1]), robot, sigma)
        if a is not None:
            amps.append(a)
            amps.sort()
            idx = amps.index(a)
    amplitudes = np.array(amps, dtype=np.float64)
    levels = J_phi * J_phi / (2.0 * robot.a) + robot.h * robot.g * np.cos(amplitudes)
    curves = tuple(closed_level(robot, sigma, a, n) for a in amps)
    return PhasePortrait(float(sigma), float(J_phi), amplitudes, levels, curves, limit, idx)
