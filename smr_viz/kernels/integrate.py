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
from .balance import balance_input
from .control import closed_loop_rhs, control
from .dynamics import energies
from .posture import posture_terms
from .record import MODE_NONE, STATUS_DIVERGED, STATUS_FALLEN, STATUS_OK

__all__ = [
    "rk4_step",
    "rk4_substeps",
    "MAX_PITCH_STEP",
    "check_status",
    "wheel_torques",
    "record_row",
    "run_steps",
    "run_steps_holding_gil",
    "run_steps_into",
    "advance",
]


@njit_inline
def rk4_step(x, p, dt, xn, k, tmp):
    """One classical Runge-Kutta step of the closed loop; writes x(t + dt) to xn.

    k1 = f(x), k2 = f(x + dt/2 k1), k3 = f(x + dt/2 k2), k4 = f(x + dt k3),
    x(t + dt) = x + dt/6 (k1 + 2 k2 + 2 k3 + k4), the sum accumulated in xn stage by stage
    (the same additions in the same order). k and tmp are scratch arrays. The stages are a loop
    around one call of the right-hand side, so that the inlined closed loop is compiled once,
    and no array variable is rebound per stage.
    """
    n = x.shape[0]
    for i in range(n):
        tmp[i] = x[i]
    for stage in range(4):
        closed_loop_rhs(tmp, p, k)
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


@njit_inline
def rk4_substeps(x, p, dt, xn, k, tmp, y):
    """One step of dt as p.substeps RK4 substeps of dt / p.substeps (smr_viz.control.stiffness); writes x(t + dt)
    to xn. With one substep it is :func:`rk4_step` itself, bit for bit. y is a scratch array; one call site of
    the inlined right-hand side, as in rk4_step."""
    nsub = p.substeps
    h = dt / nsub
    n = x.shape[0]
    for i in range(n):
        y[i] = x[i]
    for s in range(nsub):
        rk4_step(y, p, h, xn, k, tmp)
        if s < nsub - 1:
            for i in range(n):
                y[i] = xn[i]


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


@njit_inline
def wheel_torques(u1, u2, p):
    """(tau1, tau2): the motor torques on the right wheel (wheel_1, at -l/2 along the axle) and the left one.

    u1 and u2 are the generalized forces of eq. 31 on varphi (the mean wheel angle; the reaction -u1 acts on
    theta) and on psi = (r/l)(phi1 - phi2). With phi1,2 = varphi +- (l/2r) psi, the motors' power
    tau1 (phi1_dot - theta_dot) + tau2 (phi2_dot - theta_dot) equals u1 (varphi_dot - theta_dot) + u2 psi_dot
    (virtual work) iff u1 = tau1 + tau2 and u2 = (l/2r)(tau1 - tau2), i.e.
    tau1,2 = u1/2 +- (r/l) u2. (Lemma 1's u1 = (tau1 + tau2)/2, u2 = (r/l)(tau1 - tau2) belong to its own
    normalisation c3 varphi_dd = u1, not to eq. 31; docs/paper-notes.md item 15.)
    """
    half = 0.5 * u1
    d = p.r / p.l * u2
    return half + d, half - d


@njit
def record_row(x, p, t, row):
    """Fill one trace row [t, x(8), u1, u2, tau1, tau2, E, E_c, u_s, F] for state x (smr_viz.trace.TRACE_FIELDS).

    u_s is the balance input of eq. 19 inside u1 (0 with no controller), F the Lyapunov function of eq. 23
    at the posture error.
    """
    row[0] = t
    for i in range(8):
        row[1 + i] = x[i]
    u1, u2 = control(x, p)
    row[9] = u1
    row[10] = u2
    tau1, tau2 = wheel_torques(u1, u2, p)
    row[11] = tau1
    row[12] = tau2
    E, Ec = energies(x, p)
    row[13] = E
    row[14] = Ec
    row[15] = 0.0 if p.controller == MODE_NONE else balance_input(x, p)
    row[16] = posture_terms(x, p)[6]


@njit
def run_steps(x, p, dt, step0, n_steps, record_every, rec):
    """Advance x in place by up to n_steps steps of dt (each p.substeps RK4 substeps); record every record_every-th step.

    Step k (counted from the start of the run, so step0 + i + 1) is at t = k dt,
    computed from the integer count so that time does not drift. Rows are written to
    rec[0], rec[1], ... Stops before the step after which the state would be
    non-finite or |theta| would reach the fall angle: x is left at the last good state
    and steps_done counts only the steps taken. Returns (status, steps_done, rows_written).
    """
    work = np.empty((4, x.shape[0]))  # one allocation per call for the RK4 stages
    return run_steps_into(x, p, dt, step0, n_steps, record_every, rec, work)


@njit_holding_gil
def run_steps_holding_gil(x, p, dt, step0, n_steps, record_every, rec):
    """:func:`run_steps` without releasing the GIL, for short calls (a frame's worth of steps) from a
    thread that shares the GIL with busy ones (see :func:`smr_viz.kernels._jit.njit_holding_gil`)."""
    work = np.empty((4, x.shape[0]))
    return run_steps_into(x, p, dt, step0, n_steps, record_every, rec, work)


@njit_stepper
def run_steps_into(x, p, dt, step0, n_steps, record_every, rec, work):
    """:func:`run_steps` with the caller's (4, n) scratch array ``work`` (no allocation)."""
    n = x.shape[0]
    xn, k, tmp, y = work[0], work[1], work[2], work[3]
    theta_limit = p.theta_limit
    rows = 0
    for i in range(n_steps):
        rk4_substeps(x, p, dt, xn, k, tmp, y)
        status = check_status(xn, x, theta_limit)
        if status != STATUS_OK:
            # The step that falls or diverges is not taken: x keeps the last good state,
            # so a trace never ends on a blown-up (inf/NaN or absurd) row.
            return status, i, rows
        for j in range(n):
            x[j] = xn[j]
        step = step0 + i + 1
        if record_every > 0 and step % record_every == 0 and rows < rec.shape[0]:
            record_row(x, p, step * dt, rec[rows])
            rows += 1
    return STATUS_OK, n_steps, rows


@njit_stepper
def advance(x, p, dt, n_steps, work):
    """Advance one robot's x in place by up to n_steps steps of dt, without recording.

    work is a (4, 8) scratch array. Stops early like :func:`run_steps`. Returns
    (status, steps_done, max |theta| over the start and every step).
    """
    xn, k, tmp, y = work[0], work[1], work[2], work[3]
    theta_limit = p.theta_limit
    mt = abs(x[4])
    for i in range(n_steps):
        rk4_substeps(x, p, dt, xn, k, tmp, y)
        st = check_status(xn, x, theta_limit)
        if st != STATUS_OK:
            return st, i, mt  # as run_steps: the failing step is not taken
        for j in range(8):
            x[j] = xn[j]
        a = abs(x[4])
        if a > mt:
            mt = a
    return STATUS_OK, n_steps, mt
