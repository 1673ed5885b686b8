"""Design-space sweeps: configurations per second locally and on a LocalCluster, the per-chunk overhead, and what
that means for N machines.

    python bench/sweep.py [--configs 1024] [--duration 5] [--workers 2] [--skip-dask]

Two sweeps of the parallel-parking scenario, --duration s each configuration (dt = 1 ms):

  initial-state sweep   one parameter set, a grid of initial theta x initial x (groups as large as a chunk: every
                        chunk is run_batch's vectorized blocks);
  parameter sweep       a grid of sigma x kappa, each configuration its own kernel parameters (groups of one:
                        robot by robot, plus building the parameters per configuration).

Each is run (after a warm-up that compiles or loads the kernels) by

  numba threads    chunk after chunk in this thread, each chunk with numba's prange over all cores (what one
                   run_batch call parallelizes by itself);
  thread pool      smr_viz.designsweep.execute.LocalThreads: chunks side by side, one numba thread each (the
                   default of `smr-viz sweep`);
  LocalCluster     smr_viz.designsweep.execute.DaskCluster(local:--workers), one process per worker.

The per-chunk overhead is measured with chunks of one configuration of one step (so that nothing but the overhead
is left): the task alone (the chunk's values, the scenario with its axis values, the kernel parameters, the Arrow
table), the driver's Parquet write of a chunk, and the whole round trip through the thread pool and through the
cluster. From those figures it prints the scaling of a sweep to N machines (see the end of the output). Every
figure is printed with the load average (the machine may be shared: the figures are then low and noisy); CPU/wall
is the cores this process kept busy (about the cores on an idle machine, less when others compete for them). The
rows of every executor are checked to be the same. Exit status 0 always.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
from _common import machine_header

from smr_viz.designsweep.chunks import TARGET_CHUNK_STEPS, SweepPlan, run_chunk
from smr_viz.designsweep.execute import DaskCluster, LocalThreads, local_threads, run_sweep
from smr_viz.designsweep.spec import parse_spec
from smr_viz.designsweep.store import ChunkStore


def load() -> str:
    a = os.getloadavg()
    return f"load {a[0]:.2f} {a[1]:.2f} {a[2]:.2f}"


def specs(configs: int, duration: float) -> dict[str, dict]:
    side = max(2, round(math.sqrt(configs)))
    common = {"scenario": "parallel-parking", "set": {"duration": duration}}
    return {
        "initial-state sweep": common | {"axes": {
            "initial.theta": {"grid": [-0.3, 0.3, side]}, "initial.x": {"grid": [-1.0, 1.0, side]}}},
        "parameter sweep": common | {"axes": {"sigma": {"grid": [-0.6, -0.15, side]}, "kappa": {"grid": [3, 9, side]}}},
    }  # fmt: skip


def steps_taken(table) -> float:
    return float(sum(table.column("t_end").to_pylist())) / 1e-3


def run_numba_threads(plan: SweepPlan) -> list:
    return [run_chunk(plan, i, numba_threads=local_threads()) for i in range(plan.chunks)]


def timed(fn):
    t0 = time.perf_counter()
    value = fn()
    return time.perf_counter() - t0, value


def timed_cpu(fn):
    """(wall s, CPU s of this process: all its threads) of fn()."""
    t0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - t0, time.process_time() - c0


def throughput(args: argparse.Namespace, folder: Path, cluster: DaskCluster | None) -> dict[str, float]:
    rates: dict[str, float] = {}
    for name, doc in specs(args.configs, args.duration).items():
        plan = SweepPlan.of(parse_spec(doc, name))
        run_chunk(SweepPlan(plan.spec, 1), 0)  # warm-up: compile or load the kernels here
        n = plan.configurations
        print(f"\n{name}: {n} configurations of {args.duration:g} s in {plan.chunks} chunks of {plan.chunk} "
              f"(groups of {plan.spec.group_size})")  # fmt: skip
        tables = {}
        parts: list = []
        wall, cpu = timed_cpu(lambda plan=plan, parts=parts: parts.extend(run_numba_threads(plan)))
        tables["numba threads"] = pa.concat_tables(parts)
        runs = [("numba threads", wall, cpu)]
        out = folder / f"{name.split()[0]}-threads.parquet"
        wall, cpu = timed_cpu(lambda plan=plan, out=out: run_sweep(plan, out, LocalThreads(), quiet=True))
        tables["thread pool"] = pq.read_table(out).replace_schema_metadata(None)
        runs.append((f"thread pool ({local_threads()})", wall, cpu))
        if cluster is not None:
            out = folder / f"{name.split()[0]}-dask.parquet"
            wall, _ = timed(lambda plan=plan, out=out: run_sweep(plan, out, cluster, quiet=True))
            tables["LocalCluster"] = pq.read_table(out).replace_schema_metadata(None)
            runs.append((f"LocalCluster ({args.workers} processes)", wall, math.nan))
        steps = steps_taken(tables["thread pool"])
        print(f"  {'':<28} {'wall':>9} {'configurations/s':>18} {'robot-steps/s':>14} {'CPU/wall':>9}")
        for label, w, c in runs:
            ratio = "-" if math.isnan(c) else f"{c / w:.2f}"
            print(f"  {label:<28} {w:7.2f} s {n / w:18.1f} {steps / w / 1e6:12.2f} M {ratio:>9}  [{load()}]")
        first = tables["thread pool"]
        same = all(t.equals(first) for t in tables.values())
        print(f"  rows identical across executors: {same}")
        rates[name] = steps / min(w for _, w, _ in runs)
    return rates


def overhead(args: argparse.Namespace, folder: Path, cluster: DaskCluster | None) -> dict[str, float]:
    n = args.tiny
    doc = {"scenario": "parallel-parking", "set": {"duration": 0.001}, "chunk": 1,
           "axes": {"sigma": {"grid": [-0.6, -0.15, n]}}}  # fmt: skip
    plan = SweepPlan.of(parse_spec(doc, "tiny"))
    run_chunk(plan, 0)
    print(f"\nper-chunk overhead: {n} chunks of one configuration of one step")
    figures: dict[str, float] = {}
    wall, tables = timed(lambda: [run_chunk(plan, i) for i in range(n)])
    figures["task"] = wall / n
    print(
        f"  the task alone (values, scenario, kernel parameters, run, Arrow table)  {1e3 * wall / n:7.3f} ms  [{load()}]"
    )
    store = ChunkStore(folder / "tiny-write.parquet", plan)
    store.open()
    wall, _ = timed(lambda: [store.write(i, t) for i, t in enumerate(tables)])
    store.close()
    figures["write"] = wall / n
    print(
        f"  the driver's Parquet write of a chunk                                  {1e3 * wall / n:7.3f} ms  [{load()}]"
    )
    wall, _ = timed(lambda: run_sweep(plan, folder / "tiny-threads.parquet", LocalThreads(), quiet=True))
    figures["threads"] = wall / n
    print(
        f"  thread pool, end to end (incl. write and assembly)                     {1e3 * wall / n:7.3f} ms  [{load()}]"
    )
    if cluster is not None:
        wall, _ = timed(lambda: run_sweep(plan, folder / "tiny-dask.parquet", cluster, quiet=True))
        figures["dask"] = wall / n
        print(
            f"  LocalCluster, end to end (scheduler, transfer, write)                  {1e3 * wall / n:7.3f} ms  [{load()}]"
        )
    return figures


def scaling(rates: dict[str, float], figures: dict[str, float], args: argparse.Namespace) -> None:
    cores = local_threads()
    per_core = min(rates.values()) / cores  # the slower kind of sweep, robot-steps/s per core
    o = figures.get("dask", figures["threads"])  # seconds the driver and the scheduler spend per chunk
    t_chunk = TARGET_CHUNK_STEPS / per_core  # a default chunk's compute time on one core
    print(
        f"\nscaling on paper: a core does {per_core / 1e6:.2f} M robot-steps/s (the slower sweep above, per core); "
        f"each chunk costs the driver and the scheduler o = {1e3 * o:.2f} ms (measured end to end above, "
        f"{'LocalCluster' if 'dask' in figures else 'thread pool'}), in series; a default chunk is "
        f"{TARGET_CHUNK_STEPS:.0e} robot-steps = {t_chunk:.1f} s of one core."
    )
    print(
        "  N workers (cores) finish N chunks every t_c seconds while the driver handles at most 1/o chunks a second, so"
    )
    print("  speed-up(N) = min(N, t_c / o) and the efficiency stays above 90 % while N < 0.9 t_c / o:")
    print(
        f"  {'cores':>8} {'chunk (robot-steps)':>20} {'t_c (s)':>8} {'speed-up':>9} {'efficiency':>10}  chunk for 90 %"
    )
    for n_cores in (2, 16, 64, 256, 1024, 4096):
        for steps in (TARGET_CHUNK_STEPS,):
            t_c = steps / per_core
            speedup = min(n_cores, t_c / o)
            need = n_cores * o / 0.9 * per_core
            print(f"  {n_cores:>8} {steps:>20.2g} {t_c:>8.2f} {speedup:>9.0f} {100 * speedup / n_cores:>9.0f} %  "
                  f">= {need:.2g} robot-steps")  # fmt: skip
    print(f"  (a 1e6-configuration sweep of 20 s runs is 2e10 robot-steps: {2e10 / per_core / 3600:.2f} core-hours)")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--configs", type=int, default=1024, help="configurations of each sweep (a square grid)")
    p.add_argument("--duration", type=float, default=5.0, help="simulated seconds of each configuration")
    p.add_argument("--workers", type=int, default=local_threads(), help="worker processes of the LocalCluster")
    p.add_argument("--tiny", type=int, default=400, help="chunks of the per-chunk overhead measurement")
    p.add_argument("--skip-dask", action="store_true", help="no LocalCluster (without the dask extra)")
    args = p.parse_args()
    print(machine_header("design-space sweeps (smr_viz.designsweep)"))
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        cluster = None
        if not args.skip_dask:
            t0 = time.perf_counter()
            cluster = DaskCluster(None, args.workers).__enter__()
            plan = SweepPlan.of(parse_spec({"scenario": "parallel-parking", "set": {"duration": 0.01}, "chunk": 1,
                                            "axes": {"sigma": {"grid": [-0.3, -0.2, 2 * args.workers]}}}, "warm"))  # fmt: skip
            run_sweep(plan, folder / "warm.parquet", cluster, quiet=True)  # every worker loads the kernels
            print(
                f"LocalCluster of {args.workers} processes started and warm in {time.perf_counter() - t0:.1f} s  [{load()}]"
            )
        try:
            rates = throughput(args, folder, cluster)
            figures = overhead(args, folder, cluster)
        finally:
            if cluster is not None:
                cluster.__exit__(None, None, None)
        scaling(rates, figures, args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
