"""One robot run towards its goal with the figures a coverage measurement needs (bench/aware_coverage.py).

The same RK4 steps and checks as :func:`smr_viz.kernels.integrate.advance`, bit for bit, plus the peak
inputs applied at every step and the last time the posture error was outside a band.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit
from .control import control
from .integrate import check_status, rk4_step
from .posture import posture_error
from .record import STATUS_OK

__all__ = ["run_to_goal"]


@njit
def run_to_goal(x, p, dt, n_steps, band_position, band_heading):
    """Advance x in place by up to n_steps RK4 steps, stopping at a fall or divergence like ``advance``.

    Returns (status, steps_done, peak |theta|, peak |u1|, peak |u2|, t_out): the peaks over the start and
    every step's state (the inputs are those the controller applies there, after the bound), and t_out
    the last step time at which the posture error was outside (band_position m, band_heading rad).
    """
    xn = np.empty(8)
    k = np.empty(8)
    tmp = np.empty(8)
    peak_theta = abs(x[4])
    u1, u2 = control(x, p)
    peak_u1 = abs(u1)
    peak_u2 = abs(u2)
    t_out = 0.0
    for i in range(n_steps):
        rk4_step(x, p, dt, xn, k, tmp)
        st = check_status(xn, x, p.theta_limit)
        if st != STATUS_OK:
            return st, i, peak_theta, peak_u1, peak_u2, t_out
        for j in range(8):
            x[j] = xn[j]
        peak_theta = max(peak_theta, abs(x[4]))
        u1, u2 = control(x, p)
        peak_u1 = max(peak_u1, abs(u1))
        peak_u2 = max(peak_u2, abs(u2))
        psi_e, x_e, y_e = posture_error(x[0], x[1], x[2], p)
        if math.hypot(x_e, y_e) > band_position or abs(psi_e) > band_heading:
            t_out = (i + 1) * dt
    return STATUS_OK, n_steps, peak_theta, peak_u1, peak_u2, t_out
