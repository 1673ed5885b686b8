"""The planar rigid-motion group SE(2) for postures P = [psi, x, y] (the paper's order).

A posture P = [psi, x, y] is the group element

    g = [[cos psi, -sin psi, x], [sin psi, cos psi, y], [0, 0, 1]]     (eq. 20)

and its exponential coordinates are eta = [psi, s_x, s_y] with s = A^-1(psi) p,
p = [x, y] (eq. 21). Angles are kept wrapped to (-pi, pi], the domain on which the
paper defines the logarithm.

Formulas:
  exp:  p = V(psi) s with the standard SE(2) "V matrix"
        V(psi) = [[sin psi / psi, -(1 - cos psi) / psi], [(1 - cos psi) / psi, sin psi / psi]]
        (e.g. Lynch & Park, Modern Robotics, sec. 3.3.3 in the planar case; Eade,
        "Lie groups for 2D and 3D transformations", sec. 3; V(psi) is the paper's A(psi));
  log:  s = A^-1(psi) p, A^-1(psi) = [[alpha, psi/2], [-psi/2, alpha]],
        alpha(psi) = (psi/2) cot(psi/2) (eq. 21), which is V(psi)^-1.
Near psi = 0 the ratios are evaluated by their Taylor series (explicit branches, so
no 0/0 and no NaN); the series are truncated where the next term is below 1e-16 at
the branch boundary |psi| = 0.05.

All functions take array-likes whose last axis has length 3 and are vectorised over
any leading axes; they return float64 arrays of the same leading shape.
"""

from __future__ import annotations

import math
from typing import overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "wrap_angle",
    "alpha",
    "exp",
    "log",
    "compose",
    "inverse",
    "matrix",
    "from_matrix",
    "identity",
]

FloatArray = NDArray[np.float64]

# |psi| below which the series branches are used (next series term < 1e-16 there).
_SMALL = 0.05


def _as_triples(a: ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != 3:
        raise ValueError(
            f"{name} must have a last axis of length 3 ([psi, x, y] or [psi, s_x, s_y]), got shape {arr.shape}"
        )
    return arr


@overload
def wrap_angle(a: float) -> float: ...
@overload
def wrap_angle(a: ArrayLike) -> FloatArray: ...
def wrap_angle(a: ArrayLike | float) -> FloatArray | float:
    """An angle wrapped to (-pi, pi] (so -pi maps to +pi); a float for a float, else an array.

    w = a - 2 pi ceil((a - pi) / 2 pi), folded back once where the division's rounding lands one ulp
    outside. The one angle wrap of the project (:func:`smr_viz.kernels.posture.wrap_angle` is its
    compiled twin, the same formula, tested equal bit for bit).
    """
    if isinstance(a, float):
        w = a - 2.0 * math.pi * math.ceil((a - math.pi) / (2.0 * math.pi)) if math.isfinite(a) else math.nan
        if w > math.pi:
            return w - 2.0 * math.pi
        return w + 2.0 * math.pi if w <= -math.pi else w
    arr = np.asarray(a, dtype=np.float64)
    w = arr - 2.0 * math.pi * np.ceil((arr - math.pi) / (2.0 * math.pi))
    w = np.where(w > math.pi, w - 2.0 * math.pi, w)
    return np.where(w <= -math.pi, w + 2.0 * math.pi, w)


def _sinc_and_cosc(psi: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(sin psi / psi, (1 - cos psi) / psi): the entries of V(psi), series near 0."""
    small = np.abs(psi) < _SMALL
    safe = np.where(small, 1.0, psi)
    p2 = psi * psi
    sinc_series = 1.0 - p2 / 6.0 + p2 * p2 / 120.0 - p2 * p2 * p2 / 5040.0
    cosc_series = psi * (0.5 - p2 / 24.0 + p2 * p2 / 720.0 - p2 * p2 * p2 / 40320.0)
    sinc = np.where(small, sinc_series, np.sin(safe) / safe)
    cosc = np.where(small, cosc_series, (1.0 - np.cos(safe)) / safe)
    return sinc, cosc


def alpha(psi: ArrayLike) -> FloatArray:
    """alpha(psi) = (psi/2) cot(psi/2) of eq. 21 (= 1 at psi = 0; 0 at psi = +-pi)."""
    psi = np.asarray(psi, dtype=np.float64)
    small = np.abs(psi) < _SMALL
    half = 0.5 * np.where(small, 1.0, psi)
    p2 = psi * psi
    series = 1.0 - p2 / 12.0 - p2 * p2 / 720.0 - p2 * p2 * p2 / 30240.0
    return np.where(small, series, half * np.cos(half) / np.sin(half))


def exp(eta: ArrayLike) -> FloatArray:
    """The posture [psi, x, y] = exp([psi, s_x, s_y]): p = V(psi) s (matrix exponential of eq. 21's eta-hat).

    The angle of the result is wrapped to (-pi, pi].
    """
    eta = _as_triples(eta, "eta")
    psi, sx, sy = eta[..., 0], eta[..., 1], eta[..., 2]
    sinc, cosc = _sinc_and_cosc(psi)
    x = sinc * sx - cosc * sy
    y = cosc * sx + sinc * sy
    return np.stack([wrap_angle(psi), x, y], axis=-1)


def log(P: ArrayLike) -> FloatArray:
    """Exponential coordinates eta = [psi, s_x, s_y] of the posture P = [psi, x, y] (eq. 21).

    psi is first wrapped to (-pi, pi]; then s = A^-1(psi) p with
    A^-1 = [[alpha, psi/2], [-psi/2, alpha]], alpha = (psi/2) cot(psi/2).
    """
    P = _as_triples(P, "P")
    psi = wrap_angle(P[..., 0])
    x, y = P[..., 1], P[..., 2]
    al = alpha(psi)
    half = 0.5 * psi
    sx = al * x + half * y
    sy = -half * x + al * y
    return np.stack([psi, sx, sy], axis=-1)


def compose(P1: ArrayLike, P2: ArrayLike) -> FloatArray:
    """The product g1 g2 as a posture: [psi1 + psi2, p1 + R(psi1) p2] (angle wrapped)."""
    P1 = _as_triples(P1, "P1")
    P2 = _as_triples(P2, "P2")
    c, s = np.cos(P1[..., 0]), np.sin(P1[..., 0])
    x = P1[..., 1] + c * P2[..., 1] - s * P2[..., 2]
    y = P1[..., 2] + s * P2[..., 1] + c * P2[..., 2]
    psi = wrap_angle(P1[..., 0] + P2[..., 0])
    return np.stack(np.broadcast_arrays(psi, x, y), axis=-1)


def inverse(P: ArrayLike) -> FloatArray:
    """g^-1 as a posture: [-psi, -R(psi)^T p] (angle wrapped)."""
    P = _as_triples(P, "P")
    c, s = np.cos(P[..., 0]), np.sin(P[..., 0])
    x, y = P[..., 1], P[..., 2]
    return np.stack([wrap_angle(-P[..., 0]), -(c * x + s * y), s * x - c * y], axis=-1)


def matrix(P: ArrayLike) -> FloatArray:
    """The 3x3 homogeneous matrix g of eq. 20 (shape (..., 3, 3))."""
    P = _as_triples(P, "P")
    c, s = np.cos(P[..., 0]), np.sin(P[..., 0])
    g = np.zeros((*P.shape[:-1], 3, 3))
    g[..., 0, 0] = c
    g[..., 0, 1] = -s
    g[..., 1, 0] = s
    g[..., 1, 1] = c
    g[..., 0, 2] = P[..., 1]
    g[..., 1, 2] = P[..., 2]
    g[..., 2, 2] = 1.0
    return g


def from_matrix(g: ArrayLike) -> FloatArray:
    """The posture [psi, x, y] of a homogeneous matrix (psi = atan2(g10, g00), wrapped to (-pi, pi])."""
    g = np.asarray(g, dtype=np.float64)
    if g.ndim < 2 or g.shape[-2:] != (3, 3):
        raise ValueError(f"an SE(2) matrix has shape (..., 3, 3), got shape {g.shape}")
    psi = wrap_angle(np.arctan2(g[..., 1, 0], g[..., 0, 0]))
    return np.stack([psi, g[..., 0, 2], g[..., 1, 2]], axis=-1)


def identity() -> FloatArray:
    """The identity posture [0, 0, 0]."""
    return np.zeros(3)
