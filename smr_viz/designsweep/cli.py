"""``smr-viz sweep SPEC`` and ``smr-viz sweep-plot RESULT.parquet`` (registered by smr_viz.cli).

Nothing heavy is imported until a subcommand runs (pyarrow, tqdm, dask, matplotlib), so the other
subcommands start as fast as before.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

__all__ = ["add_cli", "cmd_sweep", "cmd_sweep_plot"]


def _count(what: str, hi: int) -> Any:
    def parse(text: str) -> int:
        if not text.isdigit() or not 1 <= int(text) <= hi:
            raise argparse.ArgumentTypeError(f"expected a number of {what} from 1 to {hi}, got {text[:40]!r}")
        return int(text)

    return parse


def _mb(n: float) -> str:
    return f"{n / 1e6:.3g} MB"


def cmd_sweep(args: argparse.Namespace) -> int:
    from ..cli import UsageError, _one_line, check_out
    from .chunks import CHUNK_ROW_BYTES, SweepPlan
    from .execute import DaskCluster, Executor, LocalThreads, in_flight_for, local_threads, parse_dask, run_sweep
    from .spec import SpecError, read_spec
    from .store import ChunkStore, StoreError

    out_text = args.out if args.out is not None else str(Path(args.spec).with_suffix(".parquet"))
    out = check_out("--out", out_text, (".parquet",))
    assert out is not None
    try:
        spec = read_spec(args.spec)
    except SpecError as e:
        raise UsageError(str(e)) from None
    if args.dask is not None and args.threads is not None:
        raise UsageError("--threads is for local threads; with --dask the cluster's workers run the chunks")
    plan = SweepPlan.of(spec)
    threads = args.threads or local_threads()
    dims = " x ".join(f"{n} {name}" for name, n in spec.dims()) or "1 (no axes)"
    chunk_mb = plan.chunk * CHUNK_ROW_BYTES

    def plan_line(done: int, where: str, workers: int) -> str:
        flight = in_flight_for(plan, workers)
        return (
            f"sweep {_one_line(spec.base.name)}: {plan.configurations} configurations ({dims}) in {plan.chunks} "
            f"chunks of {plan.chunk}; at most {plan.configurations * spec.steps_bound():.3g} robot-steps; "
            f"memory: {_mb(chunk_mb)} per chunk running, {_mb(flight * chunk_mb)} of rows in flight at most; "
            f"{done} chunks already done in {where}"
        )

    if args.dry_run:
        print(plan_line(0, _one_line(str(ChunkStore(out, plan).dir)), threads) + " (not checked: --dry-run)")
        return 0
    executor: Any
    try:
        if args.dask is not None:
            address, workers = parse_dask(args.dask)
            executor = DaskCluster(address, workers)
        else:
            executor = LocalThreads(threads)
    except (ValueError, RuntimeError) as e:
        raise UsageError(str(e)) from None

    def before(store: ChunkStore, finished: set[int]) -> None:
        workers = getattr(executor, "threads", None) or max(1, sum(executor.client.nthreads().values()))
        print(plan_line(len(finished), _one_line(str(store.dir)), workers) + f"; running on {executor.description}",
              flush=True)  # fmt: skip

    def run(ex: Executor) -> Any:
        return run_sweep(plan, out, ex, quiet=args.quiet, clean=args.clean, before=before)

    try:
        if isinstance(executor, DaskCluster):
            try:
                with executor as ex:
                    report = run(ex)
            except OSError as e:  # cannot reach the scheduler
                raise UsageError(
                    f"--dask {_one_line(str(args.dask))}: cannot connect: {_one_line(str(e), 300)}"
                ) from None
        else:
            report = run(executor)
    except StoreError as e:
        raise UsageError(f"--out: {e}") from None
    except OSError as e:
        raise UsageError(f"--out {_one_line(str(out))}: cannot write: {e.strerror or e}") from None
    counts = ", ".join(f"{k} {v}" for k, v in sorted(report.statuses.items()))
    print(
        f"wrote {report.configurations} rows to {_one_line(str(out))} in {report.seconds:.1f} s "
        f"({report.computed} chunks computed, {report.kept} kept from an earlier run): {counts}"
    )
    return 0


def cmd_sweep_plot(args: argparse.Namespace) -> int:
    from ..cli import UsageError, _one_line, check_out
    from .heatmap import HeatmapError, heat_map, load_result, parse_where, render_png

    out_text = args.out if args.out is not None else str(Path(args.result).with_suffix(".png"))
    out = check_out("--out", out_text, (".png",))
    assert out is not None
    try:
        result = load_result(args.result)
        where = parse_where(args.where or [])
        hm = heat_map(result, args.x, args.y, args.metric, reduce=args.reduce, where=where, bins=args.bins)
        render_png(hm, out)
    except HeatmapError as e:
        raise UsageError(str(e)) from None
    except OSError as e:
        raise UsageError(f"--out {_one_line(str(out))}: cannot write: {e.strerror or e}") from None
    print(f"wrote {_one_line(str(out))}: {hm.summary()}")
    return 0


def add_cli(sub: Any) -> None:
    """Register ``sweep`` and ``sweep-plot``."""
    p = sub.add_parser(
        "sweep",
        help="a design-space sweep from a JSON or TOML spec, on the batched kernel, to Parquet (resumable)",
        description=(
            "Run every configuration a spec names (a base scenario, axes over any --set parameter: grids, lists, "
            "random samples with a seed) on the batched kernel, in chunks, and write one row per configuration to "
            "a Parquet file: the axis values, the status, and the metrics of every integration step. Finished "
            "chunks are kept in OUT.chunks/ beside the output, so a rerun (after a kill) skips them. Chunks run "
            "in local threads, or with --dask on a dask.distributed cluster (pip install 'smr-viz[dask]'); the "
            "rows are the same, bit for bit. The spec format and the limits: README, 'Design-space sweeps'."
        ),
    )
    p.add_argument("spec", help="the sweep spec, a .json or .toml file")
    p.add_argument("--out", metavar="FILE.parquet", help="the result (default: the spec's name with .parquet)")
    p.add_argument("--threads", type=_count("threads", 1024), help="local threads (default: the cores of this machine)")
    p.add_argument("--dask", metavar="ADDRESS|local[:N]",
                   help="run the chunks on the dask.distributed scheduler at ADDRESS (tcp://HOST:PORT), or on a "
                   "LocalCluster of N worker processes on this machine (local; N defaults to the cores)")  # fmt: skip
    p.add_argument("--clean", action="store_true", help="remove the chunk folder once the result is written")
    p.add_argument("--quiet", action="store_true", help="no progress bar (there is none when stderr is not a terminal)")
    p.add_argument("--dry-run", action="store_true", help="print the plan (configurations, chunks, memory) and stop")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser(
        "sweep-plot",
        help="a heat map (PNG) of a sweep result over two of its axes",
        description=(
            "Draw METRIC over the axes X and Y of a sweep result. Where other axes vary, each cell reduces over "
            "them (--reduce; max by default: the worst case) or --where fixes them. Axes with many distinct "
            "values (random samples) are binned. Needs matplotlib: pip install 'smr-viz[plot]'."
        ),
    )
    p.add_argument("result", help="a sweep result (.parquet) written by 'smr-viz sweep'")
    p.add_argument("--x", required=True, help="the axis across (an axis of the sweep, e.g. sigma)")
    p.add_argument("--y", required=True, help="the axis up (e.g. kappa)")
    p.add_argument("--metric", default="settling_time",
                   help="a metric column or a unique prefix of one (settling = settling_time), or 'reached': the "
                   "fraction of runs that settled (default settling_time)")  # fmt: skip
    p.add_argument("--reduce", choices=("max", "min", "mean", "median"), default=None,
                   help="how a cell combines the runs of the other axes (default max, for reached mean; a run without the metric, "
                   "e.g. one that never settled, is the worst case for max and left out otherwise)")  # fmt: skip
    p.add_argument("--where", action="append", metavar="NAME=VALUE",
                   help="keep only the rows with this axis value (the nearest value of the axis); repeatable")  # fmt: skip
    p.add_argument(
        "--bins",
        type=_count("bins", 256),
        default=24,
        help="bins of an axis with more than 64 distinct values (default 24)",
    )
    p.add_argument("--out", metavar="FILE.png", help="the picture (default: the result's name with .png)")
    p.set_defaults(func=cmd_sweep_plot)
