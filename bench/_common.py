"""Shared helpers of the benchmarks: machine description, timers, the interpreted kernels."""

from __future__ import annotations

import datetime
import os
import platform
import time
from collections.abc import Callable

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
