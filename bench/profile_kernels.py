"""Where the time of one simulation step goes: per-kernel costs and the Python wrapper's share.

    python bench/profile_kernels.py [--calls 200000]

1. Per-kernel cost in nanoseconds, measured by compiled loops (numba, not cached) that call each
   kernel many times at states taken from the switching scenario; the loop overhead itself is
   measured and subtracted. Inside the RK4 step the kernels are inlined, so the sum of the parts
   is an upper bound of the step's cost.
2. The math library calls the closed loop makes per right-hand-side evaluation, counted from the
   compiled code (none: the kernels use smr_viz.kernels.trig), and the cost of libm's sin/cos/atan and of
   smr_viz.kernels.trig's.
3. Whether the kernels release the GIL (a 1 ms ticker thread during a long run_steps).
4. cProfile of the Python wrapper (Simulator.step) in the app's pattern: 17 steps per call (one
   60 Hz frame of real time at dt = 1 ms), to show the share of dispatch, history and tracing.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import math
import pstats
import threading
import time

import numba
import numpy as np
from _common import machine_header

from smr_viz.kernels import balance, control, dynamics, integrate, metrics, posture, record, trig
from smr_viz.scenarios import load_scenario


@numba.njit(cache=False)
def _states(x0, p, n):
    """n states along the run from x0 (every 5 ms), to call the kernels at realistic points."""
    X = np.empty((n, 8))
    x = x0.copy()
    work = np.empty((4, 8))
    acc = np.zeros((2, metrics.N_METRICS))
    for i in range(n):
        integrate.advance(x, p, 1e-3, 5, work, acc)
        X[i] = x
    return X


# The timing loops are compiled like the real step loops (smr_viz.kernels._jit.njit_stepper): without
# numba's reference counting, scratch arrays passed in.
_timing_loop = numba.njit(cache=False, _nrt=False)


@_timing_loop
def _loop_empty(X, p, calls, w):
    acc = 0.0
    m = X.shape[0]
    for i in range(calls):
        acc += X[i % m, 4] * p.sigma
    return acc


@_timing_loop
def _loop_forward(X, p, calls, w):
    out = w[0]
    acc = 0.0
    m = X.shape[0]
    for i in range(calls):
        dynamics.forward_dynamics(X[i % m], 0.1, 0.2, p, out)
        acc += out[7]
    return acc


@_timing_loop
def _loop_balance(X, p, calls, w):
    acc = 0.0
    m = X.shape[0]
    for i in range(calls):
        acc += balance.balance_input(X[i % m], p)
    return acc


@_timing_loop
def _loop_posture(X, p, calls, w):
    acc = 0.0
    m = X.shape[0]
    for i in range(calls):
        r = posture.posture_terms(X[i % m], p)
        acc += r[0] + r[3]
    return acc


@_timing_loop
def _loop_backstepping(X, p, calls, w):
    acc = 0.0
    m = X.shape[0]
    for i in range(calls):
        a, b = posture.backstepping_input(X[i % m], p)
        acc += a + b
    return acc


@_timing_loop
def _loop_control(X, p, calls, w):
    acc = 0.0
    m = X.shape[0]
    for i in range(calls):
        a, b = control.control(X[i % m], p)
        acc += a + b
    return acc


@_timing_loop
def _loop_rhs(X, p, calls, w):
    out = w[0]
    acc = 0.0
    m = X.shape[0]
    for i in range(calls):
        control.closed_loop_rhs(X[i % m], p, out)
        acc += out[7]
    return acc


@_timing_loop
def _loop_record(X, p, calls, w):
    row = w[0]
    acc = 0.0
    m = X.shape[0]
    for i in range(calls):
        integrate.record_row(X[i % m], p, 0.0, row)
        acc += row[14]
    return acc


@_timing_loop
def _loop_rk4(X, p, calls, w):
    acc = 0.0
    m = X.shape[0]
    for i in range(calls):
        integrate.rk4_step(X[i % m], p, 1e-3, w[0], w[1], w[2])
        acc += w[0, 7]
    return acc


@_timing_loop
def _loop_sincos(X, calls, w):
    acc = 0.0
    m = X.shape[0]
    for i in range(calls):
        t = X[i % m, 2]
        acc += math.sin(t) * math.cos(t)
    return acc


@_timing_loop
def _loop_atan(X, calls, w):
    acc = 0.0
    m = X.shape[0]
    for i in range(calls):
        acc += math.atan(X[i % m, 2] + 0.5)
    return acc


@_timing_loop
def _loop_trig_sincos(X, calls, w):
    acc = 0.0
    m = X.shape[0]
    for i in range(calls):
        s, c = trig.sincos(X[i % m, 2])
        acc += s * c
    return acc


@_timing_loop
def _loop_trig_atan(X, calls, w):
    acc = 0.0
    m = X.shape[0]
    for i in range(calls):
        acc += trig.atan(X[i % m, 2] + 0.5)
    return acc


LOOPS = [
    ("forward_dynamics (eq. 31, 20)", _loop_forward, True),
    ("balance_input (eqs. 15, 18, 19)", _loop_balance, True),
    ("posture_terms (eqs. 21-23, 28)", _loop_posture, True),
    ("backstepping_input (eq. 28)", _loop_backstepping, True),
    ("control (all inputs, sec. 5.2)", _loop_control, True),
    ("closed_loop_rhs (control + dynamics)", _loop_rhs, True),
    ("rk4_step (4 right-hand sides)", _loop_rk4, True),
    ("record_row (one trace row, every 10 steps)", _loop_record, True),
    ("libm sin + cos of one angle (-> sincos)", _loop_sincos, False),
    ("libm atan", _loop_atan, False),
    ("smr_viz.kernels.trig sincos (what the kernels call)", _loop_trig_sincos, False),
    ("smr_viz.kernels.trig atan (what the kernels call)", _loop_trig_atan, False),
]


def per_call_ns(fn, X, p, calls, with_p: bool, empty_ns: float) -> float:
    w = np.empty((3, record.N_COLS))
    args = (X, p) if with_p else (X,)
    fn(*args, 10, w)  # compile
    best = math.inf
    for _ in range(5):
        t0 = time.thread_time()
        fn(*args, calls, w)
        best = min(best, time.thread_time() - t0)
    return best / calls * 1e9 - empty_ns


def count_libm_calls() -> dict[str, int]:
    """Calls into libm in the compiled closed_loop_rhs (after inlining), from its assembly."""
    import re

    @numba.njit(cache=False)
    def rhs(x, p, out):
        return control.closed_loop_rhs(x, p, out)

    sc = load_scenario("switching")
    x = sc.initial.to_array()
    p = sc.simulator().params
    rhs(x, p, np.empty(8))
    asm = rhs.inspect_asm(rhs.signatures[0])
    counts: dict[str, int] = {}
    # numba loads each external symbol's address into a register, then calls through it
    for sym in ("sincos", "sin", "cos", "atan", "atan2", "tan", "sqrt", "pow", "exp"):
        n = len(re.findall(rf"movabsq\s+\${sym},", asm))
        if n:
            counts[sym] = n
    return counts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--calls", type=int, default=200_000)
    args = ap.parse_args()
    print(machine_header("profile_kernels: where one RK4 step's time goes (CPU time of one thread)"))
    sc = load_scenario("switching")
    p = sc.simulator().params
    X = _states(sc.initial.to_array(), p, 4000)  # 20 s of the switching run, every 5 ms
    w = np.empty((3, record.N_COLS))
    _loop_empty(X, p, 10, w)
    t0 = time.thread_time()
    _loop_empty(X, p, args.calls, w)
    empty_ns = (time.thread_time() - t0) / args.calls * 1e9
    print(f"\n{'kernel':<46} {'ns per call':>12}")
    for label, fn, with_p in LOOPS:
        print(f"{label:<46} {per_call_ns(fn, X, p, args.calls, with_p, empty_ns):>12.1f}")
    print(f"(loop overhead {empty_ns:.1f} ns per iteration, subtracted)")
    print(f"\nlibm call sites in the compiled closed_loop_rhs: {count_libm_calls()}")
    print(
        "(each call site runs at most once per evaluation; none: the kernels call smr_viz.kernels.trig, which"
        " vectorizes in run_batch)"
    )

    # the GIL: a thread ticking every 1 ms keeps running while run_steps computes (nogil kernels)
    ticks: list[float] = []
    stop = threading.Event()

    def ticker() -> None:
        while not stop.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    th = threading.Thread(target=ticker)
    th.start()
    time.sleep(0.05)
    x = sc.initial.to_array()
    t0 = time.perf_counter()
    integrate.run_steps(x, p, 1e-3, 0, 200_000, 0, np.empty((1, record.N_COLS)), np.zeros((2, metrics.N_METRICS)))
    t1 = time.perf_counter()
    stop.set()
    th.join()
    inside = [t for t in ticks if t0 <= t <= t1]
    gap = max(np.diff([t0, *inside, t1]))
    print(
        f"\nGIL: during a {1e3 * (t1 - t0):.0f} ms run_steps call a 1 ms ticker thread ticked {len(inside)} times, "
        f"longest gap {1e3 * gap:.1f} ms (a kernel holding the GIL would give one gap as long as the call)"
    )

    # the Python wrapper in the app's pattern
    sim = sc.simulator(record_every=10, capacity=100_000)
    sim.step(17)
    n_calls = 2000
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    for _ in range(n_calls):
        sim.step(17)
    prof.disable()
    wall = time.perf_counter() - t0
    print(
        f"\nSimulator.step(17) x {n_calls} under cProfile: {wall / n_calls * 1e6:.1f} us per call "
        f"({wall / (17 * n_calls) * 1e6:.2f} us per step including the profiler)"
    )
    s = io.StringIO()
    pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(8)
    print("\n".join(line for line in s.getvalue().splitlines() if line.strip())[:3000])
    t0 = time.perf_counter()
    for _ in range(n_calls):
        sim.step(17)
    wall = time.perf_counter() - t0
    print(f"without the profiler: {wall / n_calls * 1e6:.1f} us per Simulator.step(17)")


if __name__ == "__main__":
    main()
