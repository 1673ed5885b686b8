"""Shared helpers of the benchmarks: machine description, timers, the interpreted kernels, the baseline's tree."""

from __future__ import annotations

import contextlib
import datetime
import os
import platform
import shutil
import subprocess
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from smr_viz.kernels.interpreted import interpreted_kernels as interpreted_kernels


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_header(title: str) -> str:
    """Date, machine, cores, load and versions: printed at the top of every benchmark."""
    import numba
    import numpy
    import scipy

    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    return "\n".join(
        [
            f"== {title}",
            f"date {now}; {cpu_model()}, {os.cpu_count()} cores; load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}",
            f"python {platform.python_version()}, numpy {numpy.__version__}, scipy {scipy.__version__}, "
            f"numba {numba.__version__}",
        ]
    )


def best_of(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """(best wall seconds, best CPU seconds of this thread) over ``repeats`` calls of fn."""
    wall = cpu = float("inf")
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.thread_time()
        fn()
        w1, c1 = time.perf_counter(), time.thread_time()
        wall = min(wall, w1 - w0)
        cpu = min(cpu, c1 - c0)
    return wall, cpu


# ---- the code before a change, in the same run ------------------------------------------------------------
ROOT = Path(__file__).resolve().parent.parent
BASE_COMMIT = "ac438ff"  # main before the fast-start work (issue 13): the baseline of every "before" figure


@contextlib.contextmanager
def baseline_tree(rev: str = BASE_COMMIT) -> Iterator[Path]:
    """A git worktree of ``rev`` in a temporary directory (removed afterwards), to run the old code beside the new."""
    where = Path(tempfile.mkdtemp(prefix="smr-viz-baseline-"))
    subprocess.run(["git", "worktree", "add", "--detach", str(where), rev], cwd=ROOT, check=True, capture_output=True)
    try:
        yield where
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(where)], cwd=ROOT, capture_output=True)
        shutil.rmtree(where, ignore_errors=True)


def tree_env(tree: Path, **extra: str) -> dict[str, str]:
    """The environment that makes ``import smr_viz`` (and ``python -m smr_viz``) the code of ``tree``."""
    return {**os.environ, "PYTHONPATH": str(tree), "PYTHONUNBUFFERED": "1", **extra}


def describe(tree: Path) -> str:
    """``tree``'s commit, and '+ changes' if its work tree differs from it."""
    rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=tree, capture_output=True, text=True).stdout
    dirty = subprocess.run(["git", "status", "--porcelain"], cwd=tree, capture_output=True, text=True).stdout.strip()
    return rev.strip() + (" + changes" if dirty else "")
