"""Batched simulation: robot-steps per second for N robots (the region-of-attraction workload).

    python bench/batch.py [--robots 10000] [--steps 1000] [--scenario parallel-parking]

N robots with the scenario's parameters and initial posture, and initial lean and pitch rate
spread over theta in [-0.6, 0.6] rad, theta_dot in [-2, 2] rad/s (some of them fall and stop
early, as in a region-of-attraction map), are advanced by --steps RK4 steps of 1 ms:

  run_batch     smr_viz.kernels.batch.run_batch, numba prange over robots, all threads (NUMBA_NUM_THREADS);
  run_batch/1   the same on one thread (numba.set_num_threads(1)), for the parallel speed-up;
  one by one    a Python loop calling the compiled run_steps once per robot (no trace);
  Simulator     one Simulator per robot, run_until, a trace row every 10 steps (the plain API),
                timed on the first --sim-robots robots and extrapolated.

Robot-steps counts the steps actually taken (fallen robots stop). The results of run_batch and
the one-by-one loop are checked to be bit-identical. Exit status 0 always.
"""

from __future__ import annotations

import argparse
import os
import time

import numba
import numpy as np
from _common import machine_header

from smr_viz.kernels.interpreted import compiled_kernels
from smr_viz.metrics import new_records
from smr_viz.model import State
from smr_viz.scenarios import load_scenario
from smr_viz.simulator import Simulator

K = compiled_kernels()

GOAL = 1e7


def initial_states(name: str, n: int, seed: int = 1) -> np.ndarray:
    sc = load_scenario(name)
    rng = np.random.default_rng(seed)
    X = np.tile(sc.initial.to_array(), (n, 1))
    X[:, 4] = rng.uniform(-0.6, 0.6, n)
    X[:, 7] = rng.uniform(-2.0, 2.0, n)
    return X


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robots", type=int, default=10_000)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--scenario", default="parallel-parking")
    ap.add_argument("--sim-robots", type=int, default=300, help="robots timed through the Simulator API")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()

    print(machine_header("batch: N robots, full closed loop, RK4 at dt = 1 ms"))
    sc = load_scenario(args.scenario)
    p = sc.simulator().params
    dt = sc.config.dt
    X0 = initial_states(args.scenario, args.robots)
    n, steps = args.robots, args.steps

    # compile (or load the cache) outside the timings
    K.run_batch(X0[:2].copy(), p, dt, 2, np.zeros(2, np.int64), new_records(2))
    K.run_steps(X0[0].copy(), p, dt, 0, 2, 0, np.empty((1, K.N_COLS)), np.empty((2, K.N_METRICS)))
    layer = numba.threading_layer()
    threads = numba.get_num_threads()
    print(
        f"numba threading layer {layer}, {threads} threads (NUMBA_NUM_THREADS={os.environ.get('NUMBA_NUM_THREADS', 'unset')})"
    )

    def batch() -> tuple[float, float, np.ndarray, np.ndarray]:
        X = X0.copy()
        status = np.zeros(n, np.int64)
        records = new_records(n)
        w0, c0 = time.perf_counter(), time.process_time()
        K.run_batch(X, p, dt, steps, status, records)
        return time.perf_counter() - w0, time.process_time() - c0, X, status

    results = {}
    for label, nthreads in (("run_batch", threads), ("run_batch/1", 1)):
        numba.set_num_threads(nthreads)
        best = min((batch() for _ in range(args.repeats)), key=lambda r: r[0])
        results[label] = best
    numba.set_num_threads(threads)
    _, _, Xb, status_b = results["run_batch"]

    # robot-steps actually taken: rerun one by one, which also gives the per-robot step counts
    rec = np.empty((1, K.N_COLS))
    acc = np.empty((2, K.N_METRICS))
    done_total = 0
    Xs = X0.copy()
    w0, c0 = time.perf_counter(), time.thread_time()
    for i in range(n):
        x = Xs[i]
        acc[0] = new_records(1)[0]
        _st, done, _rows = K.run_steps(x, p, dt, 0, steps, 0, rec, acc)
        done_total += int(done)
    one_wall, one_cpu = time.perf_counter() - w0, time.thread_time() - c0
    identical = bool(np.array_equal(Xs, Xb))

    m = min(args.sim_robots, n)
    sim_steps = 0
    w0 = time.perf_counter()
    for i in range(m):
        sim = Simulator(sc.robot, sc.gains, sc.config, State.from_array(X0[i]), sc.goal, record_every=10)
        sim.run_until(steps * dt)
        sim_steps += sim.steps
    sim_rate = sim_steps / (time.perf_counter() - w0) if sim_steps else float("nan")

    fell = int(np.sum(status_b != K.STATUS_OK))
    print(f"{n} robots x up to {steps} steps; {fell} fell; {done_total} robot-steps taken")
    print(f"\n{'path':<44} {'wall s':>9} {'CPU s':>8} {'robot-steps/s':>15} {'run_batch is':>13}")
    rate = done_total / results["run_batch"][0]
    for label in ("run_batch", "run_batch/1"):
        wall, cpu, _, _ = results[label]
        print(f"{label:<44} {wall:>9.3f} {cpu:>8.3f} {done_total / wall:>15.3g} {rate / (done_total / wall):>12.2f}x")
    print(
        f"{'one by one (compiled run_steps per robot)':<44} {one_wall:>9.3f} {one_cpu:>8.3f} {done_total / one_wall:>15.3g} {rate / (done_total / one_wall):>12.2f}x"
    )
    print(
        f"{f'Simulator per robot ({m} robots, extrapolated)':<44} {'':>9} {'':>8} {sim_rate:>15.3g} {rate / sim_rate:>12.2f}x"
    )
    print(f"\nrun_batch == one by one, bit for bit: {identical}")
    print(
        f"goal 2: {rate:.3g} robot-steps/s with {threads} threads (goal >= {GOAL:.0e}: {'met' if rate >= GOAL else 'NOT met'}); "
        f"{rate / (done_total / one_wall):.2f}x the one-by-one loop"
    )


if __name__ == "__main__":
    main()
