"""One robot, full closed loop, dt = 1 ms: how much faster than real time, and than the baselines.

    python bench/sim_speed.py [--scenarios parallel-parking switching] [--repeats 5] [--quick]
    python bench/sim_speed.py --paired [REV ...] [--pairs 5]

--paired: only the fast path (Simulator.run_until, a trace row every 10 ms, and run_steps alone), in fresh processes
from this tree and from git worktrees of the given commits (default: main before the fast-start work, and the
commit before the metrics and substeps work), run alternately (paired), best of --repeats runs in each process;
prints x real time and us per step per run, the medians, and each baseline's median ratio to this tree.

For each scenario (the paper's full loop: CL balance + SE(2) posture + backstepping) it times,
side by side in this process:

  fast      the simulator the app and the CLI use (compiled RK4, smr_viz.kernels.integrate.run_steps,
            a trace row every 10 steps), over the whole scenario;
  kernel    the same without recording (run_steps, record_every = 0);
  solve_ivp scipy.integrate.solve_ivp, RK45, rtol 1e-6, atol 1e-9, over the whole scenario, on
            the same model, twice: with the compiled right-hand side (the strongest baseline: only
            scipy's own stepping is Python) and with the numpy model + interpreted controller;
  numpy     classical RK4 of the numpy matrix model (smr_viz.dynamics.forward_dynamics) with
            the controller run interpreted, over a shorter horizon (per-step cost extrapolated);
  python    the kernels' own scalar source run by the interpreter (RK4 and all), shorter horizon.

Prints simulated seconds per wall second (x real time), microseconds per step, and each
baseline's ratio to the fast path; wall time is the figure, CPU time of this thread is shown
beside it because the machine may be shared. Exit status 0 always (figures, not a test).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from contextlib import ExitStack

import numpy as np
from _common import BASE_COMMIT, ROOT, baseline_tree, best_of, describe, interpreted_kernels, machine_header, tree_env
from scipy.integrate import solve_ivp

from smr_viz import dynamics
from smr_viz.kernels.interpreted import compiled_kernels
from smr_viz.scenarios import load_scenario

K = compiled_kernels()

GOAL_REALTIME = 1000.0
GOAL_VS_IVP = 20.0
BEFORE_METRICS = "5fb438c"  # main before the metrics and substeps work (issue 9's numbers work)

PAIRED = r"""
import json, sys, time
import numpy as np
from smr_viz.scenarios import load_scenario
name, repeats = sys.argv[1], int(sys.argv[2])
sc = load_scenario(name)
steps = round(sc.duration / sc.config.dt)
def run():
    sim = sc.simulator(record_every=10)
    w0, c0 = time.perf_counter(), time.thread_time()
    sim.run_until(sc.duration)
    return time.perf_counter() - w0, time.thread_time() - c0
run()
best = min(run() for _ in range(repeats))
print(json.dumps({"wall": best[0], "cpu": best[1], "steps": steps, "sim_s": sc.duration}))
"""


def paired(revs: list[str], names: list[str], pairs: int, repeats: int) -> None:
    print(machine_header("sim_speed --paired: one robot, Simulator.run_until, this tree vs baselines"))
    with ExitStack() as stack:
        trees = {"new": ROOT, **{rev: stack.enter_context(baseline_tree(rev)) for rev in revs}}
        print("; ".join(f"{k}: {describe(t)}" for k, t in trees.items()))
        for name in names:
            runs: dict[str, list[dict[str, float]]] = {k: [] for k in trees}
            for _ in range(pairs + 1):  # the first round fills each tree's numba cache; not counted
                for key, tree in trees.items():
                    out = subprocess.run(
                        [sys.executable, "-c", PAIRED, name, str(repeats)], cwd=tree, env=tree_env(tree),
                        capture_output=True, text=True,
                    )  # fmt: skip
                    runs[key].append(json.loads(out.stdout.strip().splitlines()[-1]))
            print(f"\n-- {name}: x real time (wall) per round; CPU us per step (thread time) per round")
            med = {}
            for key, rs in runs.items():
                rs = rs[1:]
                xrt = [r["sim_s"] / r["wall"] for r in rs]
                us = [r["cpu"] / r["steps"] * 1e6 for r in rs]
                med[key] = statistics.median(us)
                print(
                    f"{key:<9} {' '.join(f'{v:7.0f}' for v in xrt)}   median {statistics.median(xrt):6.0f}x; "
                    f"CPU {' '.join(f'{v:.3f}' for v in us)} us/step, median {med[key]:.3f}"
                )
            for key in revs:
                print(f"{key} / new, median CPU per step: {med[key] / med['new']:.2f}")
    print(f"load average after: {' '.join(f'{v:.2f}' for v in __import__('os').getloadavg())}")


def time_fast(name: str, repeats: int) -> dict[str, float]:
    sc = load_scenario(name)
    steps = round(sc.duration / sc.config.dt)

    def run() -> None:
        sim = sc.simulator(record_every=10)
        sim.run_until(sc.duration)
        assert sim.steps == steps, (sim.status, sim.steps)

    run()  # compile or load the cache outside the timing
    wall, cpu = best_of(run, repeats)

    p = sc.simulator().params
    rec = np.empty((1, K.N_COLS))
    acc = np.zeros((2, K.N_METRICS))

    def raw() -> None:
        x = sc.initial.to_array()
        K.run_steps(x, p, sc.config.dt, 0, steps, 0, rec, acc)

    kwall, kcpu = best_of(raw, repeats)
    return {"steps": steps, "sim_s": sc.duration, "wall": wall, "cpu": cpu, "kwall": kwall, "kcpu": kcpu}


def time_ivp(name: str, py: object | None = None) -> dict[str, float]:
    """solve_ivp on the compiled right-hand side, or (py given) on the numpy model + interpreted controller."""
    sc = load_scenario(name)
    p = sc.simulator().params
    out = np.empty(8)
    robot = sc.robot

    if py is None:

        def f(_t: float, x: np.ndarray) -> np.ndarray:
            K.closed_loop_rhs(x, p, out)
            return out.copy()

    else:
        control = py.control  # type: ignore[attr-defined]

        def f(_t: float, x: np.ndarray) -> np.ndarray:
            return dynamics.forward_dynamics(0.0, x, np.array(control(x, p)), robot)

    t_eval = np.arange(0.0, sc.duration + 1e-9, 0.01)  # the same 10 ms trace as the fast path
    f(0.0, sc.initial.to_array())  # compile or load the cached kernel outside the timing
    w0, c0 = time.perf_counter(), time.thread_time()
    sol = solve_ivp(f, (0.0, sc.duration), sc.initial.to_array(), method="RK45", rtol=1e-6, atol=1e-9, t_eval=t_eval)
    w1, c1 = time.perf_counter(), time.thread_time()
    fast = sc.simulator(record_every=10)
    fast.run_until(sc.duration)
    diff = float(np.max(np.abs(sol.y[:, -1] - fast.state)))
    return {"wall": w1 - w0, "cpu": c1 - c0, "nfev": sol.nfev, "ok": sol.success, "final_diff": diff}


def time_numpy(name: str, horizon: float, py: object) -> dict[str, float]:
    sc = load_scenario(name)
    p = sc.simulator().params
    robot = sc.robot
    dt = sc.config.dt
    control = py.control  # type: ignore[attr-defined]

    def f(x: np.ndarray) -> np.ndarray:
        return dynamics.forward_dynamics(0.0, x, np.array(control(x, p)), robot)

    n = round(horizon / dt)
    x = sc.initial.to_array()
    w0, c0 = time.perf_counter(), time.thread_time()
    for _ in range(n):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    w1, c1 = time.perf_counter(), time.thread_time()
    return {"steps": n, "wall": w1 - w0, "cpu": c1 - c0}


def time_python(name: str, horizon: float, py: object) -> dict[str, float]:
    sc = load_scenario(name)
    p = sc.simulator().params
    dt = sc.config.dt
    n = round(horizon / dt)
    x = sc.initial.to_array()
    rec = np.empty((n // 10 + 2, K.N_COLS))
    w0, c0 = time.perf_counter(), time.thread_time()
    py.run_steps(x, p, dt, 0, n, 10, rec, np.zeros((2, K.N_METRICS)))  # type: ignore[attr-defined]
    w1, c1 = time.perf_counter(), time.thread_time()
    return {"steps": n, "wall": w1 - w0, "cpu": c1 - c0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenarios", nargs="+", default=["parallel-parking", "switching"])
    ap.add_argument("--repeats", type=int, default=5, help="best of this many runs of the fast path")
    ap.add_argument("--quick", action="store_true", help="shorter interpreted baselines (0.1 s instead of 1 s)")
    ap.add_argument("--paired", nargs="*", metavar="REV", default=None, help="this tree against these commits")
    ap.add_argument("--pairs", type=int, default=5)
    args = ap.parse_args()
    if args.paired is not None:
        paired(args.paired or [BASE_COMMIT, BEFORE_METRICS], args.scenarios, args.pairs, args.repeats)
        return
    horizon = 0.1 if args.quick else 1.0

    print(machine_header("sim_speed: one robot, full closed loop, RK4 at dt = 1 ms"))
    py = interpreted_kernels()
    for name in args.scenarios:
        fast = time_fast(name, args.repeats)
        ivp = time_ivp(name)
        ivp_np = time_ivp(name, py)
        npy = time_numpy(name, horizon, py)
        pyk = time_python(name, horizon, py)
        us_step = fast["wall"] / fast["steps"] * 1e6
        rt = fast["sim_s"] / fast["wall"]
        print(f"\n-- {name}: {fast['sim_s']:g} s simulated, {fast['steps']} steps")
        print(f"{'path':<46} {'x real time':>12} {'us/step':>10} {'CPU us/step':>12} {'fast is':>10}")

        fast_wall_per_sim_s = fast["wall"] / fast["sim_s"]

        def row(
            label: str, wall: float, cpu: float, steps: int, sim_s: float, ref: float = fast_wall_per_sim_s
        ) -> None:
            ratio = (wall / sim_s) / ref
            print(
                f"{label:<46} {sim_s / wall:>12.1f} {wall / steps * 1e6:>10.3f} {cpu / steps * 1e6:>12.3f} "
                f"{ratio:>9.1f}x"
            )

        row("fast: Simulator.run_until, trace every 10 ms", fast["wall"], fast["cpu"], fast["steps"], fast["sim_s"])
        row("  kernel only: run_steps, no trace", fast["kwall"], fast["kcpu"], fast["steps"], fast["sim_s"])
        # solve_ivp: "per step" means per 1 ms of simulated time, to compare like with like
        row(
            f"solve_ivp RK45 rtol 1e-6 ({ivp['nfev']} RHS calls)", ivp["wall"], ivp["cpu"], fast["steps"], fast["sim_s"]
        )
        row(
            f"solve_ivp RK45 rtol 1e-6, numpy model RHS ({ivp_np['nfev']})",
            ivp_np["wall"],
            ivp_np["cpu"],
            fast["steps"],
            fast["sim_s"],
        )
        row(f"numpy matrix model + RK4 ({horizon:g} s)", npy["wall"], npy["cpu"], npy["steps"], npy["steps"] * 1e-3)
        row(f"same scalar code interpreted ({horizon:g} s)", pyk["wall"], pyk["cpu"], pyk["steps"], pyk["steps"] * 1e-3)
        vs_ivp = ivp["wall"] / fast["wall"]
        vs_ivp_np = ivp_np["wall"] / fast["wall"]
        print(
            f"goal 1: {rt:.0f}x real time (goal >= {GOAL_REALTIME:.0f}x: {'met' if rt >= GOAL_REALTIME else 'NOT met'}); "
            f"{us_step:.3f} us per step; faster than solve_ivp (goal >= {GOAL_VS_IVP:.0f}x): "
            f"{vs_ivp_np:.1f}x on the numpy model ({'met' if vs_ivp_np >= GOAL_VS_IVP else 'NOT met'}), "
            f"{vs_ivp:.1f}x when solve_ivp calls the compiled RHS ({'met' if vs_ivp >= GOAL_VS_IVP else 'NOT met'})"
        )
        print(
            f"solve_ivp {'succeeded' if ivp['ok'] else 'FAILED'}; its final state differs from the fast path's by "
            f"{ivp['final_diff']:.1e} (max over the 8 state entries)"
        )


if __name__ == "__main__":
    main()
