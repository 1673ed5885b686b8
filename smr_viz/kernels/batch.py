"""Batched stepping: many robots with the same parameters, vectorized across the robots of a block.

run_batch steps LANES robots together, one RK4 stage at a time for all of them, with each state
entry of the block stored contiguously (entry j of robot i at j * LANES + i). The loop over the
robots of a block then has no dependences between its iterations and calls nothing opaque (the
trigonometry is kernels.trig, not libm), so LLVM vectorizes it: several robots per SIMD
instruction. The arithmetic is the scalar path's, operation for operation (no fastmath, so no
reassociation and no fused multiply-adds), hence the results are bit-identical with run_steps /
advance robot by robot (tests/test_fast_path.py), and so are the metrics records (kernels.metrics), which
the blocks accumulate from the same function with entry k of robot i at k * LANES + i.
"""

from __future__ import annotations

import numpy as np

from ._jit import njit_inline, njit_parallel, njit_stepper, prange
from .balance import balance_input
from .control import clip, paper_inputs
from .dynamics import state_derivative
from .integrate import advance, check_status
from .metrics import M_T, N_METRICS, accumulate, fold_state
from .record import MODE_BALANCE, MODE_FULL, SAT_AWARE, STATUS_OK

__all__ = ["LANES", "run_batch"]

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
def _lane_stage_full(X, A, T, U, p, h, stage):
    """One RK4 stage of every robot of a block, the full controller of sec. 5.2 (clipped at u_max); the inputs
    applied go to U (u1 of robot i at i, u2 at LANES + i)."""
    for i in range(LANES):
        x = _lane_state(T, i)
        u1, u2 = paper_inputs(x, p)
        u1 = clip(u1, p.u_max)
        u2 = clip(u2, p.u_max)
        k = state_derivative(x, u1, u2, p)
        U[i] = u1
        U[LANES + i] = u2
        _lane_accumulate(X, A, T, i, k, h, stage)


@njit_stepper
def _lane_stage_balance(X, A, T, U, p, h, stage):
    """One RK4 stage of every robot of a block, the balance law alone (clipped at u_max); inputs to U."""
    for i in range(LANES):
        x = _lane_state(T, i)
        u1 = clip(balance_input(x, p), p.u_max)
        k = state_derivative(x, u1, 0.0, p)
        U[i] = u1
        U[LANES + i] = 0.0
        _lane_accumulate(X, A, T, i, k, h, stage)


@njit_stepper
def _lane_metrics(X, U, M, p, t, h):
    """Fold every robot's substep start (in X during the stages, at time t) with its first-stage inputs U into
    its record in M."""
    for i in range(LANES):
        accumulate(M, i, LANES, _lane_state(X, i), U[i], U[LANES + i], t, h, p)


@njit_stepper
def _lane_substep(X, A, T, h):
    """End of an RK4 substep inside a step, for every robot of a block: X = T = X + h/6 A (checked at the step's end)."""
    for i in range(LANES):
        for j in range(8):
            o = j * LANES + i
            v = X[o] + h / 6.0 * A[o]
            X[o] = v
            T[o] = v


@njit_stepper
def _lane_commit(X, A, T, X0, M, MB, h, t_end, theta_limit, status):
    """End of a step for every robot of a block: its last substep x + h/6 A, checked against the step's start
    X0 as in run_steps.

    A robot whose step falls or diverges gets its status and keeps its last good state and its record as it
    was before the step (from MB); its lane is still computed, its result never taken. Returns the number of
    robots still running.
    """
    running = 0
    for i in range(LANES):
        x = _lane_state(X, i)
        x0 = _lane_state(X0, i)
        a = _lane_state(A, i)
        xn = (
            x[0] + h / 6.0 * a[0],
            x[1] + h / 6.0 * a[1],
            x[2] + h / 6.0 * a[2],
            x[3] + h / 6.0 * a[3],
            x[4] + h / 6.0 * a[4],
            x[5] + h / 6.0 * a[5],
            x[6] + h / 6.0 * a[6],
            x[7] + h / 6.0 * a[7],
        )
        st = check_status(xn, x0, theta_limit)
        take = status[i] == STATUS_OK and st == STATUS_OK
        if status[i] == STATUS_OK:
            status[i] = st
        for j in range(8):
            o = j * LANES + i
            v = xn[j] if take else x0[j]
            X[o] = v
            T[o] = v
        for k in range(N_METRICS):
            o = k * LANES + i
            M[o] = M[o] if take else MB[o]
        o = M_T * LANES + i
        M[o] = t_end if take else M[o]
        running += 1 if take else 0
    return running


@njit_stepper
def _lane_advance(X, A, T, X0, U, M, MB, p, dt, n_steps, full, status):
    """Advance the robots of a block (state in X, their records in M; scratch A, T, X0, U, MB) like
    :func:`advance` each."""
    theta_limit = p.theta_limit
    nsub = p.substeps
    h = dt / nsub
    for step in range(n_steps):
        for o in range(8 * LANES):
            X0[o] = X[o]
        for o in range(N_METRICS * LANES):
            MB[o] = M[o]
        t0 = step * dt
        for s in range(nsub):
            for stage in range(4):
                hh = h if stage == 2 else 0.5 * h
                if full:
                    _lane_stage_full(X, A, T, U, p, hh, stage)
                else:
                    _lane_stage_balance(X, A, T, U, p, hh, stage)
                if stage == 0:
                    _lane_metrics(X, U, M, p, t0 + s * h, h)
            if s < nsub - 1:
                _lane_substep(X, A, T, h)
        if _lane_commit(X, A, T, X0, M, MB, h, (step + 1) * dt, theta_limit, status) == 0:
            break


@njit_parallel
def run_batch(X, p, dt, n_steps, status, metrics):
    """Advance N robots (rows of X, in place) by n_steps steps of dt (each p.substeps RK4 substeps) with the same
    parameters, and accumulate each one's metrics record (kernels.metrics) in its row of metrics.

    metrics is (N, N_METRICS), each row a record made by kernels.metrics.init_metrics (which carries its
    settling band); on return it holds the run's summary including the last state (fold_state), bit for
    bit what a Simulator reports for that robot (smr_viz.simulator.Simulator.metrics). Each robot stops at
    its own fall or divergence; status[i] is written (as :func:`advance` robot by robot, bit for bit). The
    paper's controller and the balance law alone run in blocks of LANES robots, vectorized; the
    saturation-aware layer and the uncontrolled robot run one robot per call of :func:`advance`. Blocks (or
    robots) run in parallel threads (numba prange).
    """
    N = X.shape[0]
    mode = p.controller
    if (mode == MODE_FULL and p.saturation != SAT_AWARE) or mode == MODE_BALANCE:
        full = mode == MODE_FULL
        for b in prange((N + LANES - 1) // LANES):
            i0 = b * LANES
            m = min(LANES, N - i0)
            S = np.zeros((4, 8 * LANES))
            MM = np.zeros((2, N_METRICS * LANES))
            U = np.zeros(2 * LANES)
            st = np.zeros(LANES, dtype=np.int64)
            for i in range(LANES):
                src = i0 + (i if i < m else 0)  # pad the last block with copies of its first robot
                for j in range(8):
                    S[0, j * LANES + i] = X[src, j]
                    S[2, j * LANES + i] = X[src, j]
                for k in range(N_METRICS):
                    MM[0, k * LANES + i] = metrics[src, k]
            _lane_advance(S[0], S[1], S[2], S[3], U, MM[0], MM[1], p, dt, n_steps, full, st)
            for i in range(m):
                for j in range(8):
                    X[i0 + i, j] = S[0, j * LANES + i]
                for k in range(N_METRICS):
                    metrics[i0 + i, k] = MM[0, k * LANES + i]
                status[i0 + i] = st[i]
                fold_state(metrics[i0 + i], X[i0 + i], p)
        return
    for i in prange(N):
        x = X[i].copy()
        work = np.empty((4, 8))
        acc = np.empty((2, N_METRICS))
        for k in range(N_METRICS):
            acc[0, k] = metrics[i, k]
        st_i, _done = advance(x, p, dt, n_steps, work, acc)
        for j in range(8):
            X[i, j] = x[j]
        for k in range(N_METRICS):
            metrics[i, k] = acc[0, k]
        status[i] = st_i
        fold_state(metrics[i], X[i], p)
