"""The physics and control kernels: scalar code, compiled by numba when available.

Everything the simulator does per step lives here, written with ``math`` on scalars
so that it reads as the paper's equations (equation numbers in the comments) and
compiles to allocation-free machine code. The parameters travel as one packed
float64 vector (see :func:`smr_viz.model.pack`, indices ``I_*`` below), so a compiled
function takes ``(x, p)`` and nothing else.

State ``x = [x, y, psi, varphi, theta, psi_dot, varphi_dot, theta_dot]`` (SI, rad).

Where the paper is misprinted or ambiguous the reading used is the one recorded in
``PAPER-NOTES.md``; each such place is marked ``READING:`` below.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit, njit_holding_gil, njit_inline, njit_parallel, njit_stepper, prange, to_tuple
from .trig import atan, sincos

# ---- packed parameter vector layout ------------------------------------------------
I_J, I_H, I_A, I_B, I_ELL, I_R, I_G, I_C3, I_C4, I_L = range(10)
I_SIGMA, I_KAPPA, I_KD, I_KC, I_KB, I_KF = range(10, 16)
I_UMAX, I_GPSI, I_GX, I_GY, I_MODE, I_SIGN, I_EPS, I_SAT, I_THLIM = range(16, 25)
# Parameters of the saturation-aware motion layer (smr_viz.control.bounded).
I_AW0 = 25
# The baseline balance law (smr_viz.control.baseline): a flag and an LQR gain row.
I_BAL, I_LQR0 = 35, 36
N_PARAMS = 40
BAL_CL, BAL_LQR = 0.0, 1.0

MODE_NONE, MODE_BALANCE, MODE_FULL = 0.0, 1.0, 2.0
SAT_CLIP, SAT_AWARE = 0.0, 1.0

STATUS_OK, STATUS_FALLEN, STATUS_DIVERGED = 0, 1, 2

# Columns of a recorded row (the trace names of smr_viz.trace.TRACE_FIELDS).
N_COLS = 15


# ---- dynamics ------------------------------------------------------------------------
@njit_inline
def state_derivative(x, u1, u2, p):
    """x_dot for inputs (u1, u2), as a tuple: eq. 31 in its physically correct form, eq. 20.

    READING (PAPER-NOTES items 3-5): the psi_dot terms of lines 1 and 3 carry the
    factor ell, and line 3 has varphi_ddot (not varphi_dot):

      (J + h ell s^2) psi_dd + 2 h ell psi_d th_d s c + h r psi_d varphi_d s = u2
      a varphi_dd + h r c th_dd - h r s (psi_d^2 + th_d^2)                 = u1
      b th_dd + h r c varphi_dd - h ell psi_d^2 s c - h g s                = -u1
    """
    psi = x[2]
    th = x[4]
    psid = x[5]
    phid = x[6]
    thd = x[7]
    J = p[I_J]
    h = p[I_H]
    a = p[I_A]
    b = p[I_B]
    ell = p[I_ELL]
    r = p[I_R]
    g = p[I_G]
    s, c = sincos(th)
    spsi, cpsi = sincos(psi)
    # yaw, eq. 31 line 1
    psidd = (u2 - 2.0 * h * ell * psid * thd * s * c - h * r * psid * phid * s) / (J + h * ell * s * s)
    # wheel and pitch, eq. 31 lines 2-3: [[a, hrc], [hrc, b]] [phi_dd, th_dd] = [f1, f2]
    f1 = u1 + h * r * s * (psid * psid + thd * thd)
    f2 = -u1 + h * ell * psid * psid * s * c + h * g * s
    m12 = h * r * c
    det = a * b - m12 * m12
    phidd = (b * f1 - m12 * f2) / det
    thdd = (a * f2 - m12 * f1) / det
    # kinematics, eq. 20 / constraint eq. 5
    return r * phid * cpsi, r * phid * spsi, psid, phid, thd, psidd, phidd, thdd


@njit_inline
def forward_dynamics(x, u1, u2, p, out):
    """:func:`state_derivative` written to the array out."""
    d = state_derivative(x, u1, u2, p)
    for i in range(8):
        out[i] = d[i]


@njit
def energies(x, p):
    """(E, E_c): total mechanical energy T + V (eq. 29, reduced) and shaped energy (eq. 16).

    E_c = T_c + V of the (varphi, theta) subsystem with M_c of eq. 10 and
    rho = -(1 + h r cos th / a) / sigma; it does not include the yaw motion.
    """
    th = x[4]
    psid = x[5]
    phid = x[6]
    thd = x[7]
    J = p[I_J]
    h = p[I_H]
    a = p[I_A]
    b = p[I_B]
    ell = p[I_ELL]
    r = p[I_R]
    g = p[I_G]
    sigma = p[I_SIGMA]
    s, c = sincos(th)
    V = h * g * c
    T = 0.5 * ((J + h * ell * s * s) * psid * psid + a * phid * phid + 2.0 * h * r * c * phid * thd + b * thd * thd)
    rho = -(1.0 + h * r * c / a) / sigma
    mc12 = h * r * c + a * rho
    mc22 = b + (sigma + 1.0) * a * rho * rho + 2.0 * rho * h * r * c
    Tc = 0.5 * (a * phid * phid + 2.0 * mc12 * phid * thd + mc22 * thd * thd)
    return T + V, Tc + V


# ---- balance: controlled Lagrangian --------------------------------------------------
@njit_inline
def cl_input(theta, theta_dot, p):
    """u_c of eq. 15, the matching control of the controlled Lagrangian."""
    h = p[I_H]
    a = p[I_A]
    b = p[I_B]
    r = p[I_R]
    g = p[I_G]
    isg = 1.0 / p[I_SIGMA]
    s, c = sincos(theta)
    hrc = h * r * c
    num = isg * s * (h * g * (a + hrc) - (b + hrc) * h * r * theta_dot * theta_dot)
    k = 1.0 + hrc / a
    den = b + isg * a * k * k - hrc * hrc / a
    return num / den


@njit_inline
def dissipation_input(theta, varphi_dot, theta_dot, p):
    """u_d = -q_dot^T M_c M^-1 [1, -1]^T of eq. 18 (as printed; PAPER-NOTES item 7)."""
    h = p[I_H]
    a = p[I_A]
    b = p[I_B]
    r = p[I_R]
    sigma = p[I_SIGMA]
    c = sincos(theta)[1]
    hrc = h * r * c
    det = a * b - hrc * hrc
    # w = M^-1 [1, -1]^T with M = [[a, hrc], [hrc, b]] (eq. 7)
    w1 = (b + hrc) / det
    w2 = -(a + hrc) / det
    rho = -(1.0 + hrc / a) / sigma
    mc12 = hrc + a * rho
    mc22 = b + (sigma + 1.0) * a * rho * rho + 2.0 * rho * hrc
    v1 = a * w1 + mc12 * w2
    v2 = mc12 * w1 + mc22 * w2
    return -(varphi_dot * v1 + theta_dot * v2)


@njit_inline
def balance_input(x, p):
    """u_s = k_c u_c + k_d u_d, eq. 19; or the baseline u = -K [theta, varphi_dot, theta_dot]."""
    th = x[4]
    if p[I_BAL] == BAL_LQR:
        return -(p[I_LQR0] * th + p[I_LQR0 + 1] * x[6] + p[I_LQR0 + 2] * x[7])
    return p[I_KC] * cl_input(th, x[7], p) + p[I_KD] * dissipation_input(th, x[6], x[7], p)


# ---- posture: SE(2) logarithmic feedback + backstepping ------------------------------
@njit_inline
def wrap_angle(a):
    """a wrapped to (-pi, pi]."""
    w = a - 2.0 * math.pi * np.ceil((a - math.pi) / (2.0 * math.pi))  # np.ceil: a float (math.ceil gives an int)
    if w > math.pi:  # rounding can land one ulp above pi (e.g. a = -pi + 1 ulp)
        w -= 2.0 * math.pi
    return w


@njit_inline
def alpha_and_derivative(psi, sz, cz):
    """alpha(psi) = (psi/2) cot(psi/2) of eq. 21 and d alpha / d psi, given (sz, cz) = sincos(psi/2).

    NaN-free at 0 (a series below |psi| = 0.05).
    """
    p2 = psi * psi
    series_alpha = 1.0 - p2 / 12.0 - p2 * p2 / 720.0 - p2 * p2 * p2 / 30240.0
    series_dalpha = -psi / 6.0 - psi * p2 / 180.0 - psi * p2 * p2 / 5040.0 - psi * p2 * p2 * p2 / 151200.0
    z = 0.5 * psi
    small = abs(psi) < 0.05
    s = 1.0 if small else sz  # both forms are computed (a select, not a branch); no 0 / 0 at psi = 0
    cot = cz / s
    if small:
        return series_alpha, series_dalpha
    return z * cot, 0.5 * cot - 0.5 * z / (s * s)


@njit_inline
def posture_error(x, y, psi, p):
    """g_d^-1 g as (psi_e, x_e, y_e): the posture seen from the goal frame.

    READING: the paper steers to the identity; for a goal g_d we use the
    left-invariant error g_d^-1 g, which obeys the same kinematics (eq. 20).
    """
    gpsi = p[I_GPSI]
    dx = x - p[I_GX]
    dy = y - p[I_GY]
    sg, cg = sincos(gpsi)
    return wrap_angle(psi - gpsi), cg * dx + sg * dy, -sg * dx + cg * dy


@njit_inline
def posture_terms(x, p):
    """The kinematic law and its Lyapunov terms at state x.

    Returns (xb1, xb2, xb1_dot, xb2_dot, g1, g2, F):
      xi_bar = -[s_x / r, psi + kappa psi~] (eq. 22 in vartheta = [varphi_dot, psi_dot]
               units; READING, PAPER-NOTES item 11: the 1/r),
      xi_bar_dot = (d xi_bar / dP) B vartheta along the current motion,
      [g1, g2] = (dF/dP) B with F of eq. 23, and F itself.
    READING (PAPER-NOTES): psi~ = -arctan(s_y / s_x), principal value (backward
    driving allowed), s_x = 0 taken as +0; psi~ = 0 at s = 0. The law is singular at
    s = 0 (grad psi~ ~ 1/|s|): we use psi~_g = w psi~ with w = |s|^2 / (|s|^2 + eps^2),
    which equals psi~ away from the goal and makes every term bounded near it.
    """
    r = p[I_R]
    kappa = p[I_KAPPA]
    kF1 = p[I_KF] + 1.0
    eps2 = p[I_EPS] * p[I_EPS]
    psi, xe, ye = posture_error(x[0], x[1], x[2], p)
    half = 0.5 * psi
    sz, cz = sincos(half)
    alpha, dalpha = alpha_and_derivative(psi, sz, cz)
    # sin and cos of psi_e from those of psi_e / 2 (one sincos less per evaluation)
    spsi = 2.0 * sz * cz
    cpsi = 1.0 - 2.0 * sz * sz
    # s = A^-1(psi) p, eq. 21, and its partials w.r.t. (psi, x_e, y_e)
    sx = alpha * xe + half * ye
    sy = -half * xe + alpha * ye
    dsx_p = dalpha * xe + 0.5 * ye
    dsx_x = alpha
    dsx_y = half
    dsy_p = -0.5 * xe + dalpha * ye
    dsy_x = -half
    dsy_y = alpha
    ss = sx * sx + sy * sy
    if ss == 0.0:
        pt = 0.0
        dpt_p = 0.0
        dpt_x = 0.0
        dpt_y = 0.0
    else:
        if sx == 0.0:
            raw = -math.copysign(0.5 * math.pi, sy)
        else:
            raw = -atan(sy / sx)
        den = ss + eps2
        # d(w psi~) = w d psi~ + psi~ dw; w d psi~ = -(sx dsy - sy dsx) / den
        q = raw * 2.0 * eps2 / (den * den)
        dpt_p = -(sx * dsy_p - sy * dsx_p) / den + q * (sx * dsx_p + sy * dsy_p)
        dpt_x = -(sx * dsy_x - sy * dsx_x) / den + q * (sx * dsx_x + sy * dsy_x)
        dpt_y = -(sx * dsy_y - sy * dsx_y) / den + q * (sx * dsx_y + sy * dsy_y)
        pt = raw * ss / den
    # xi_bar (eq. 28, with the 1/r of PAPER-NOTES item 11)
    xb1 = -sx / r
    xb2 = -(psi + kappa * pt)
    # its rate along the motion: psi_e' = psi_dot, p_e' = r varphi_dot [cos psi_e, sin psi_e]
    psid = x[5]
    v = r * x[6]
    dxe = v * cpsi
    dye = v * spsi
    sx_dot = dsx_p * psid + dsx_x * dxe + dsx_y * dye
    pt_dot = dpt_p * psid + dpt_x * dxe + dpt_y * dye
    xb1_dot = -sx_dot / r
    xb2_dot = -(psid + kappa * pt_dot)
    # F of eq. 23 and its gradient
    F = psi * psi / kappa + ss + kF1 * pt * pt
    dF_p = 2.0 * psi / kappa + 2.0 * (sx * dsx_p + sy * dsy_p) + 2.0 * kF1 * pt * dpt_p
    dF_x = 2.0 * (sx * dsx_x + sy * dsy_x) + 2.0 * kF1 * pt * dpt_x
    dF_y = 2.0 * (sx * dsx_y + sy * dsy_y) + 2.0 * kF1 * pt * dpt_y
    # (dF/dP) B with B of eq. 27: columns varphi_dot and psi_dot
    g1 = r * (dF_x * cpsi + dF_y * spsi)
    g2 = dF_p
    return xb1, xb2, xb1_dot, xb2_dot, g1, g2, F


@njit_inline
def backstepping_input(x, p):
    """u_b of eq. 28: A^-1 (xi_bar_dot - ((dF/dP) B)^T - k_b (vartheta - xi_bar)).

    A = D M^-1 D^-1 = diag(1/c3, 1/c4) (PAPER-NOTES item 13), vartheta = [varphi_dot, psi_dot].
    """
    xb1, xb2, xb1_dot, xb2_dot, g1, g2, _F = posture_terms(x, p)
    kb = p[I_KB]
    ub1 = p[I_C3] * (xb1_dot - g1 - kb * (x[6] - xb1))
    ub2 = p[I_C4] * (xb2_dot - g2 - kb * (x[5] - xb2))
    return ub1, ub2


@njit
def clip(u, umax):
    if u > umax:
        return umax
    if u < -umax:
        return -umax
    return u


@njit_inline
def control(x, p):
    """The total inputs (u1, u2) at state x (sec. 5.2), saturated if u_max is set.

    READING (PAPER-NOTES "The posture controller"): u1 = u_s + sign * u_b1 with
    sign = -1 by default (the working reading) or +1 (as printed), u2 = u_b2.
    """
    mode = p[I_MODE]
    if mode == MODE_NONE:
        return 0.0, 0.0
    if mode == MODE_BALANCE:
        u1 = balance_input(x, p)
        u2 = 0.0
    elif p[I_SAT] == SAT_AWARE:
        u1, u2 = aware_inputs(x, p, balance_input(x, p))
    else:
        u1, u2 = paper_inputs(x, p)
    umax = p[I_UMAX]
    if umax < math.inf:
        u1 = clip(u1, umax)
        u2 = clip(u2, umax)
    return u1, u2


@njit_inline
def paper_inputs(x, p):
    """The paper's controller before saturation: u1 = u_s + sign * u_b1, u2 = u_b2 (eqs. 19, 28)."""
    us = balance_input(x, p)
    ub1, ub2 = backstepping_input(x, p)
    return us + p[I_SIGN] * ub1, ub2


@njit_inline
def closed_loop_rhs(x, p, out):
    """x_dot of the closed loop; returns the inputs used."""
    u1, u2 = control(x, p)
    forward_dynamics(x, u1, u2, p, out)
    return u1, u2


# ---- integration ---------------------------------------------------------------------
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


# A pitch change larger than this in one step is not a fall but a numerical blow-up
# (e.g. the denominator of eq. 15 crossing zero for sigma outside the stable range, or dt
# far too large): 0.5 rad per 1 ms step is 500 rad/s.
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
    """Fill one trace row [t, x(8), u1, u2, tau1, tau2, E, E_c] for state x."""
    row[0] = t
    for i in range(8):
        row[1 + i] = x[i]
    u1, u2 = control(x, p)
    row[9] = u1
    row[10] = u2
    # wheel torques from Lemma 1: u1 = (tau1 + tau2)/2, u2 = (r/l)(tau1 - tau2)
    half_diff = 0.5 * p[I_L] / p[I_R] * u2
    row[11] = u1 + half_diff
    row[12] = u1 - half_diff
    E, Ec = energies(x, p)
    row[13] = E
    row[14] = Ec


# _PARAMETERS_AS_VALUES: the step loops pass the parameters to the kernels as a tuple, not as
# the packed array. Read from an array, every parameter is a memory load that LLVM must repeat
# after each store to the state (the two might alias), and so is every expression of parameters
# alone (a b, h r, 1/sigma, the goal's sincos, ...); as a tuple they are values, and those
# expressions are computed once per call instead of once per right-hand side.


@njit
def run_steps(x, p, dt, step0, n_steps, record_every, rec):
    """Advance x in place by up to n_steps RK4 steps; record every record_every-th step.

    Step k (counted from the start of the run, so step0 + i + 1) is at t = k dt,
    computed from the integer count so that time does not drift. Rows are written to
    rec[0], rec[1], ... Stops before the step after which the state would be
    non-finite or |theta| would reach the fall angle: x is left at the last good state
    and steps_done counts only the steps taken. Returns (status, steps_done, rows_written).
    """
    work = np.empty((3, x.shape[0]))  # one allocation per call for the RK4 stages
    return run_steps_into(x, p, dt, step0, n_steps, record_every, rec, work)


@njit_holding_gil
def run_steps_holding_gil(x, p, dt, step0, n_steps, record_every, rec):
    """:func:`run_steps` without releasing the GIL, for short calls (a frame's worth of steps) from a
    thread that shares the GIL with busy ones (see :func:`smr_viz._jit.njit_holding_gil`)."""
    work = np.empty((3, x.shape[0]))
    return run_steps_into(x, p, dt, step0, n_steps, record_every, rec, work)


@njit_holding_gil
def copy_ring(buf, start, n, out):
    """out[i] = buf[(start + i) % len(buf)] for i < n: the rows of a ring buffer in order.

    Compiled and holding the GIL: numpy releases the GIL to copy a block this large (the app's
    recent history, ~3000 x 15 doubles, for every client at 10 Hz), and each release hands it to
    a busy thread and waits to get it back.
    """
    cap = buf.shape[0]
    for i in range(n):
        j = (start + i) % cap
        for c in range(buf.shape[1]):
            out[i, c] = buf[j, c]


@njit_holding_gil
def searchsorted(a, x, right):
    """np.searchsorted(a, x, side="right" if right else "left") for a sorted 1-d array a (a column
    view is fine): compiled and holding the GIL, where numpy copies a strided column and releases
    the GIL (the app cuts each client's plot window with it at 10 Hz)."""
    lo, hi = 0, len(a)
    while lo < hi:
        mid = (lo + hi) // 2
        if a[mid] < x or (right and a[mid] == x):
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit_stepper
def run_steps_into(x, p, dt, step0, n_steps, record_every, rec, work):
    """:func:`run_steps` with the caller's (3, n) scratch array ``work`` (no allocation)."""
    n = x.shape[0]
    xn, k, tmp = work[0], work[1], work[2]
    theta_limit = p[I_THLIM]
    P = to_tuple(p, N_PARAMS)  # values, not memory: see _PARAMETERS_AS_VALUES
    rows = 0
    for i in range(n_steps):
        rk4_step(x, P, dt, xn, k, tmp)
        status = check_status(xn, x, theta_limit)
        if status != STATUS_OK:
            # The step that falls or diverges is not taken: x keeps the last good state,
            # so a trace never ends on a blown-up (inf/NaN or absurd) row.
            return status, i, rows
        for j in range(n):
            x[j] = xn[j]
        step = step0 + i + 1
        if record_every > 0 and step % record_every == 0 and rows < rec.shape[0]:
            record_row(x, P, step * dt, rec[rows])
            rows += 1
    return STATUS_OK, n_steps, rows


@njit_stepper
def advance(x, p, dt, n_steps, work):
    """Advance one robot's x in place by up to n_steps RK4 steps, without recording.

    work is a (3, 8) scratch array. Stops early like :func:`run_steps`. Returns
    (status, steps_done, max |theta| over the start and every step).
    """
    xn, k, tmp = work[0], work[1], work[2]
    theta_limit = p[I_THLIM]
    P = to_tuple(p, N_PARAMS)  # values, not memory: see _PARAMETERS_AS_VALUES
    mt = abs(x[4])
    for i in range(n_steps):
        rk4_step(x, P, dt, xn, k, tmp)
        st = check_status(xn, x, theta_limit)
        if st != STATUS_OK:
            return st, i, mt  # as run_steps: the failing step is not taken
        for j in range(8):
            x[j] = xn[j]
        a = abs(x[4])
        if a > mt:
            mt = a
    return STATUS_OK, n_steps, mt


# ---- batched stepping: blocks of robots, vectorized across the robots of a block ----------
# run_batch steps LANES robots together, one RK4 stage at a time for all of them, with each
# state entry of the block stored contiguously (entry j of robot i at j * LANES + i). The loop
# over the robots of a block then has no dependences between its iterations and calls nothing
# opaque (the trigonometry is smr_viz.trig, not libm), so LLVM vectorizes it: several robots per
# SIMD instruction (four doubles to an AVX2 register). The arithmetic is the scalar path's, operation for operation (no fastmath,
# so no reassociation and no fused multiply-adds), hence the results are bit-identical with
# run_steps / advance robot by robot (tests/test_fast_path.py).
LANES = 64


@njit_inline
def _lane_state(S, i):
    """Robot i of a block buffer S (entry j at j * LANES + i) as a state tuple."""
    return (
        S[i],
        S[LANES + i],
        S[2 * LANES + i],
        S[3 * LANES + i],
        S[4 * LANES + i],
        S[5 * LANES + i],
        S[6 * LANES + i],
        S[7 * LANES + i],
    )


@njit_inline
def _lane_accumulate(X, A, T, i, k, h, stage):
    """rk4_step's stage update for robot i: A accumulates k1 + 2 k2 + 2 k3 + k4, T = x + h k."""
    for j in range(8):
        o = j * LANES + i
        a = A[o]  # read unconditionally (not used at stage 0): a plain vector load, not a masked one
        A[o] = k[j] if stage == 0 else (a + k[j] if stage == 3 else a + 2.0 * k[j])
        T[o] = X[o] + h * k[j]


@njit_stepper
def _lane_stage_full(X, A, T, p, h, stage):
    """One RK4 stage of every robot of a block, the full controller of sec. 5.2 (clipped at u_max)."""
    for i in range(LANES):
        x = _lane_state(T, i)
        u1, u2 = paper_inputs(x, p)
        k = state_derivative(x, clip(u1, p[I_UMAX]), clip(u2, p[I_UMAX]), p)
        _lane_accumulate(X, A, T, i, k, h, stage)


@njit_stepper
def _lane_stage_balance(X, A, T, p, h, stage):
    """One RK4 stage of every robot of a block, the balance law alone (clipped at u_max)."""
    for i in range(LANES):
        x = _lane_state(T, i)
        k = state_derivative(x, clip(balance_input(x, p), p[I_UMAX]), 0.0, p)
        _lane_accumulate(X, A, T, i, k, h, stage)


@njit_stepper
def _lane_commit(X, A, T, dt, theta_limit, status, max_abs_theta):
    """End of an RK4 step for every robot of a block: x + dt/6 A, checked as in run_steps.

    A robot whose step falls or diverges gets its status and keeps its last good state (its
    lane is still computed, its result never taken). Returns the number of robots still running.
    """
    running = 0
    for i in range(LANES):
        x = _lane_state(X, i)
        a = _lane_state(A, i)
        xn = (
            x[0] + dt / 6.0 * a[0],
            x[1] + dt / 6.0 * a[1],
            x[2] + dt / 6.0 * a[2],
            x[3] + dt / 6.0 * a[3],
            x[4] + dt / 6.0 * a[4],
            x[5] + dt / 6.0 * a[5],
            x[6] + dt / 6.0 * a[6],
            x[7] + dt / 6.0 * a[7],
        )
        st = check_status(xn, x, theta_limit)
        take = status[i] == STATUS_OK and st == STATUS_OK
        if status[i] == STATUS_OK:
            status[i] = st
        for j in range(8):
            o = j * LANES + i
            v = xn[j] if take else x[j]
            X[o] = v
            T[o] = v
        m = abs(xn[4])
        if take and m > max_abs_theta[i]:
            max_abs_theta[i] = m
        running += 1 if take else 0
    return running


@njit_stepper
def _lane_advance(X, A, T, p, dt, n_steps, full, status, max_abs_theta):
    """Advance the robots of a block (state in X, scratch A and T) like :func:`advance` each."""
    theta_limit = p[I_THLIM]
    for _step in range(n_steps):
        for stage in range(4):
            h = dt if stage == 2 else 0.5 * dt
            if full:
                _lane_stage_full(X, A, T, p, h, stage)
            else:
                _lane_stage_balance(X, A, T, p, h, stage)
        if _lane_commit(X, A, T, dt, theta_limit, status, max_abs_theta) == 0:
            break


@njit_parallel
def run_batch(X, p, dt, n_steps, status, max_abs_theta):
    """Advance N robots (rows of X, in place) by n_steps with the same parameters.

    Each robot stops at its own fall or divergence; status[i] and max_abs_theta[i]
    are written (as :func:`advance` robot by robot, bit for bit). The paper's controller and
    the balance law alone run in blocks of LANES robots, vectorized; the saturation-aware
    layer and the uncontrolled robot run one robot per call of :func:`advance`. Blocks (or
    robots) run in parallel threads (numba prange).
    """
    N = X.shape[0]
    mode = p[I_MODE]
    if (mode == MODE_FULL and p[I_SAT] != SAT_AWARE) or mode == MODE_BALANCE:
        P = to_tuple(p, N_PARAMS)
        full = mode == MODE_FULL
        for b in prange((N + LANES - 1) // LANES):
            i0 = b * LANES
            m = min(LANES, N - i0)
            S = np.zeros((3, 8 * LANES))
            st = np.zeros(LANES, dtype=np.int64)
            mt = np.empty(LANES)
            for i in range(LANES):
                src = i0 + (i if i < m else 0)  # pad the last block with copies of its first robot
                for j in range(8):
                    S[0, j * LANES + i] = X[src, j]
                    S[2, j * LANES + i] = X[src, j]
                mt[i] = abs(X[src, 4])
            _lane_advance(S[0], S[1], S[2], P, dt, n_steps, full, st, mt)
            for i in range(m):
                for j in range(8):
                    X[i0 + i, j] = S[0, j * LANES + i]
                status[i0 + i] = st[i]
                max_abs_theta[i0 + i] = mt[i]
        return
    for i in prange(N):
        x = X[i].copy()
        work = np.empty((3, 8))
        st, _done, mt = advance(x, p, dt, n_steps, work)
        for j in range(8):
            X[i, j] = x[j]
        status[i] = st
        max_abs_theta[i] = mt


# The saturation-aware layer lives in smr_viz.control.bounded (it calls the kernels above);
# numba resolves this global when control() is first compiled.
from .control.bounded import aware_inputs  # noqa: E402
