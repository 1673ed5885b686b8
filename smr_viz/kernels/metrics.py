"""A run's summary, accumulated at every integration step: peaks with their times, effort, time at the bound, settling.

A metrics record is a float64 row of N_METRICS entries (the M_* indices). The step loops
(kernels.integrate, kernels.batch) fold into it the state at the start of every integration step
(every substep) with the inputs that RK4's first stage evaluates there anyway, so a summary sees
every step whatever the trace's sampling (a peak of u1 that lasts one step is not lost between
samples) at the cost of a few comparisons per step. :func:`fold_state` adds the run's last state,
which no step has started from (the host does it when it reads the record, and on a push).

  M_T                  time of the last state taken (s)
  M_THETA, M_T_THETA   max |theta| (rad) and the first time it was reached; likewise
  M_U1.., M_TAU2..     max |u1|, |u2| (N m) and max |tau1|, |tau2| (N m, kernels.control.wheel_torques)
  M_EFFORT             the integral of u1^2 + u2^2 dt (N^2 m^2 s), trapezoidal rule over the steps
  M_PENDING            h/2 of the last step started: the trapezoid's weight on the state that ends it
  M_AT_BOUND           time with |u1| or |u2| at the bound u_max at a step's start (left rule; s)
  M_LAST_OUT           the last time the posture error was outside the settling band (-1: never)
  M_BAND_POSITION,     the settling band: distance to the goal (m) and |heading error| (rad); set when
  M_BAND_HEADING       the record is made (:func:`init_metrics`), read by :func:`accumulate`
  M_STEPS              integration steps (substeps) folded in

The same compiled functions serve one robot and a block of robots (a record with entry k of
robot i at o + k s: o = 0, s = 1 for one record, o = i, s = LANES in kernels.batch), so batched
and one-by-one runs give bit-identical records.
"""

from __future__ import annotations

import math

from ._jit import njit, njit_inline
from .control import input_parts, wheel_torques
from .posture import wrap_angle

__all__ = [
    "M_T",
    "M_THETA",
    "M_T_THETA",
    "M_U1",
    "M_T_U1",
    "M_U2",
    "M_T_U2",
    "M_TAU1",
    "M_T_TAU1",
    "M_TAU2",
    "M_T_TAU2",
    "M_EFFORT",
    "M_PENDING",
    "M_AT_BOUND",
    "M_LAST_OUT",
    "M_BAND_POSITION",
    "M_BAND_HEADING",
    "M_STEPS",
    "N_METRICS",
    "init_metrics",
    "accumulate",
    "fold_state",
]

M_T = 0
M_THETA, M_T_THETA = 1, 2
M_U1, M_T_U1 = 3, 4
M_U2, M_T_U2 = 5, 6
M_TAU1, M_T_TAU1 = 7, 8
M_TAU2, M_T_TAU2 = 9, 10
M_EFFORT = 11
M_PENDING = 12
M_AT_BOUND = 13
M_LAST_OUT = 14
M_BAND_POSITION = 15
M_BAND_HEADING = 16
M_STEPS = 17
N_METRICS = 18


@njit
def init_metrics(m, band_position, band_heading):
    """An empty record in the row m, at t = 0, with the settling band (m, rad)."""
    for k in range(m.shape[0]):
        m[k] = 0.0
    for k in (M_THETA, M_U1, M_U2, M_TAU1, M_TAU2):
        m[k] = -1.0  # below any magnitude: the first state sets the peak and its time
    m[M_LAST_OUT] = -1.0
    m[M_BAND_POSITION] = band_position
    m[M_BAND_HEADING] = band_heading


@njit_inline
def _peak(m, i, it, value, t):
    """Raise the peak m[i] to value (stamped t in m[it]) if value is larger: a select, for the vectorized loops."""
    old = m[i]
    larger = value > old
    m[i] = value if larger else old
    m[it] = t if larger else m[it]


@njit_inline
def _state_terms(m, o, s, x, u1, u2, t, p):
    """The peaks and the settling band at state x, time t, with inputs (u1, u2); returns u1^2 + u2^2."""
    _peak(m, o + M_THETA * s, o + M_T_THETA * s, abs(x[4]), t)
    _peak(m, o + M_U1 * s, o + M_T_U1 * s, abs(u1), t)
    _peak(m, o + M_U2 * s, o + M_T_U2 * s, abs(u2), t)
    tau1, tau2 = wheel_torques(u1, u2, p)
    _peak(m, o + M_TAU1 * s, o + M_T_TAU1 * s, abs(tau1), t)
    _peak(m, o + M_TAU2 * s, o + M_T_TAU2 * s, abs(tau2), t)
    dx = x[0] - p.goal_x
    dy = x[1] - p.goal_y
    bp = m[o + M_BAND_POSITION * s]
    outside = dx * dx + dy * dy > bp * bp or abs(wrap_angle(x[2] - p.goal_psi)) > m[o + M_BAND_HEADING * s]
    lo = o + M_LAST_OUT * s
    m[lo] = t if outside else m[lo]
    return u1 * u1 + u2 * u2


@njit
def accumulate(m, o, s, x, u1, u2, t, h, p):
    """Fold into the record (entry k at m[o + k s]) the start x, at time t, of an integration step of length h
    whose inputs at x are (u1, u2) (RK4's first stage)."""
    power = _state_terms(m, o, s, x, u1, u2, t, p)
    e = o + M_EFFORT * s
    w = o + M_PENDING * s
    m[e] = m[e] + (m[w] + 0.5 * h) * power
    m[w] = 0.5 * h
    at_bound = abs(u1) >= p.u_max or abs(u2) >= p.u_max
    b = o + M_AT_BOUND * s
    m[b] = m[b] + (h if at_bound else 0.0)
    n = o + M_STEPS * s
    m[n] = m[n] + 1.0


@njit
def fold_state(m, x, p):
    """Fold the state x that ends the steps so far (at m[M_T]) into the record m, in place: its peaks, its
    place in the settling band, and the trapezoid's last half step of effort (which it then closes)."""
    u1, u2, _us = input_parts(x, p)  # a call: the controller compiled once for every caller
    power = _state_terms(m, 0, 1, x, u1, u2, m[M_T], p)
    if math.isfinite(power):  # a state set from outside may be non-finite (the run then stops as diverged)
        m[M_EFFORT] = m[M_EFFORT] + m[M_PENDING] * power
    m[M_PENDING] = 0.0
