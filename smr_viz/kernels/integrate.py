"""Integration: the fixed-step RK4 of the closed loop, the run's checks, and the recorded rows.

The parameters arrive as one :class:`~smr_viz.kernels.record.KernelParams` tuple, i.e. values:
LLVM keeps them (and every expression of parameters alone, such as a b, h r, 1/sigma, the
goal's sincos) in registers across the stores to the state, instead of reloading them from
memory after each store.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit, njit_holding_gil, njit_inline, njit_stepper
from .control import closed_loop_rhs, input_parts, lyapunov, wheel_torques
from .dynamics import energies
from .metrics import M_T, accumulate
from .record import STATUS_DIVERGED, STATUS_FALLEN, STATUS_OK

__all__ = [
    "rk4_step",
    "rk4_substeps",
    "MAX_PITCH_STEP",
    "check_status",
    "record_row",
    "run_steps",
    "run_steps_holding_gil",
    "run_steps_into",
    "advance",
]


@njit_inline
def rk4_step(x, p, dt, xn, k, tmp):
    """One classical Runge-Kutta step of the closed loop; writes x(t + dt) to xn and returns the inputs (u1, u2)
    at x (the first stage's).

    k1 = f(x), k2 = f(x + dt/2 k1), k3 = f(x + dt/2 k2), k4 = f(x + dt k3),
    x(t + dt) = x + dt/6 (k1 + 2 k2 + 2 k3 + k4), the sum accumulated in xn stage by stage
    (the same additions in the same order). k and tmp are scratch arrays. The stages are a loop
    around one call of the right-hand side, so that the inlined closed loop is compiled once,
    and no array variable is rebound per stage.
    """
    n = x.shape[0]
    for i in range(n):
        tmp[i] = x[i]
    u10 = 0.0
    u20 = 0.0
    for stage in range(4):
        u1, u2 = closed_loop_rhs(tmp, p, k)
        if stage == 0:
            u10 = u1
            u20 = u2
        h = dt if stage == 2 else 0.5 * dt
        for i in range(n):
            if stage == 0:
                xn[i] = k[i]
            elif stage == 3:
                xn[i] += k[i]
            else:
                xn[i] += 2.0 * k[i]
            if stage < 3:
                tmp[i] = x[i] + h * k[i]
    for i in range(n):
        xn[i] = x[i] + dt / 6.0 * xn[i]
    return u10, u20


@njit_inline
def rk4_substeps(x, p, dt, xn, k, tmp, y, m, t):
    """One step of dt from time t as p.substeps RK4 substeps of dt / p.substeps (smr_viz.control.stiffness);
    writes x(t + dt) to xn and folds every substep's start into the metrics record m (kernels.metrics).

    With one substep it is :func:`rk4_step` itself, bit for bit. y is a scratch array; one call site of the
    inlined right-hand side, as in rk4_step. The caller keeps m if the step is not taken.
    """
    nsub = p.substeps
    h = dt / nsub
    n = x.shape[0]
    for i in range(n):
        xn[i] = x[i]
    for s in range(nsub):  # no branch inside: LLVM would duplicate the inlined closed loop around one
        for i in range(n):
            y[i] = xn[i]
        u1, u2 = rk4_step(y, p, h, xn, k, tmp)
        accumulate(m, 0, 1, y, u1, u2, t + s * h, h, p)


# A pitch change larger than this in one step is not a fall but a numerical blow-up
# (e.g. the denominator of eq. 15 crossing zero for sigma outside the stable range, or dt
# far too large): 0.5 rad per 1 ms step is 500 rad/s. It is checked over the whole step of dt,
# between the step's start and its end, whatever the number of substeps inside it.
MAX_PITCH_STEP = 0.5


@njit_inline
def check_status(xn, x, theta_limit):
    """Status of the step x -> xn: diverged (non-finite, or a pitch jump), fallen, or ok."""
    for i in range(len(xn)):
        if not math.isfinite(xn[i]):
            return STATUS_DIVERGED
    if abs(xn[4] - x[4]) > MAX_PITCH_STEP:
        return STATUS_DIVERGED
    if abs(xn[4]) >= theta_limit:
        return STATUS_FALLEN
    return STATUS_OK


@njit
def record_row(x, p, t, row):
    """Fill one trace row [t, x(8), u1, u2, tau1, tau2, E, E_c, u_s, F] for state x (smr_viz.trace.TRACE_FIELDS).

    u_s is the balance input of eq. 19 inside u1 (0 with no controller), F the Lyapunov function of eq. 23
    at the posture error.
    """
    row[0] = t
    for i in range(8):
        row[1 + i] = x[i]
    u1, u2, us = input_parts(x, p)  # a call, not inlined: one compiled copy of the controller serves the host too
    row[9] = u1
    row[10] = u2
    tau1, tau2 = wheel_torques(u1, u2, p)
    row[11] = tau1
    row[12] = tau2
    E, Ec = energies(x, p)
    row[13] = E
    row[14] = Ec
    row[15] = us
    row[16] = lyapunov(x, p)


@njit
def run_steps(x, p, dt, step0, n_steps, record_every, rec, acc):
    """Advance x in place by up to n_steps steps of dt (each p.substeps RK4 substeps); record every record_every-th
    step; fold every integration step into the metrics record acc[0] (acc is (2, N_METRICS): the record and a
    scratch row, kernels.metrics).

    Step k (counted from the start of the run, so step0 + i + 1) is at t = k dt,
    computed from the integer count so that time does not drift. Rows are written to
    rec[0], rec[1], ... Stops before the step after which the state would be
    non-finite or |theta| would reach the fall angle: x is left at the last good state,
    acc[0] as it was after it, and steps_done counts only the steps taken. Returns
    (status, steps_done, rows_written).
    """
    work = np.empty((4, x.shape[0]))  # one allocation per call for the RK4 stages
    return run_steps_into(x, p, dt, step0, n_steps, record_every, rec, work, acc)


@njit_holding_gil
def run_steps_holding_gil(x, p, dt, step0, n_steps, record_every, rec, acc):
    """:func:`run_steps` without releasing the GIL, for short calls (a frame's worth of steps) from a
    thread that shares the GIL with busy ones (see :func:`smr_viz.kernels._jit.njit_holding_gil`)."""
    work = np.empty((4, x.shape[0]))
    return run_steps_into(x, p, dt, step0, n_steps, record_every, rec, work, acc)


@njit_inline
def _take_step(x, p, dt, k0, work, acc):
    """Step k0 -> k0 + 1 of x into work[0] with the metrics in acc[0]; undone in acc if it fails. Returns its status."""
    m = acc[0]
    bak = acc[1]
    for j in range(m.shape[0]):
        bak[j] = m[j]
    rk4_substeps(x, p, dt, work[0], work[1], work[2], work[3], m, k0 * dt)
    status = check_status(work[0], x, p.theta_limit)
    if status != STATUS_OK:
        # The step that falls or diverges is not taken: x keeps the last good state and the record
        # what it had, so neither a trace nor a summary ever ends on a blown-up (inf/NaN or absurd) state.
        for j in range(m.shape[0]):
            m[j] = bak[j]
        return status
    for j in range(x.shape[0]):
        x[j] = work[0, j]
    m[M_T] = (k0 + 1) * dt
    return STATUS_OK


@njit_stepper
def run_steps_into(x, p, dt, step0, n_steps, record_every, rec, work, acc):
    """:func:`run_steps` with the caller's (4, n) scratch array ``work`` (no allocation)."""
    rows = 0
    for i in range(n_steps):
        status = _take_step(x, p, dt, step0 + i, work, acc)
        if status != STATUS_OK:
            return status, i, rows
        step = step0 + i + 1
        if record_every > 0 and step % record_every == 0 and rows < rec.shape[0]:
            record_row(x, p, step * dt, rec[rows])
            rows += 1
    return STATUS_OK, n_steps, rows


@njit_stepper
def advance(x, p, dt, n_steps, work, acc):
    """Advance one robot's x in place by up to n_steps steps of dt, without recording; the metrics in acc[0].

    work is a (4, 8) scratch array, acc (2, N_METRICS) as in :func:`run_steps`. Stops early like
    :func:`run_steps`. Returns (status, steps_done).
    """
    for i in range(n_steps):
        st = _take_step(x, p, dt, i, work, acc)
        if st != STATUS_OK:
            return st, i
    return STATUS_OK, n_steps
