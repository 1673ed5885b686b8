"""Shared helpers of the benchmarks: machine description, timers, the interpreted kernels."""

from __future__ import annotations

import datetime
import os
import platform
import time
import types
from collections.abc import Callable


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


def interpreted_kernels() -> types.SimpleNamespace:
    """The kernels as plain Python: each compiled function and each compiled call inside it.

    ``dispatcher.py_func`` alone would still call compiled callees. Here every function of
    the kernel modules is rebuilt from its code with globals in which every compiled function
    (and the kernels module itself) is replaced by its interpreted twin: the same scalar source,
    run by the interpreter (what ``SMR_VIZ_NO_JIT=1`` gives, without a second process).
    """
    from smr_viz import kernels as K
    from smr_viz.control import bounded

    modules = [K, bounded]
    names = {m.__name__ for m in modules}
    new_globals = {m.__name__: dict(vars(m)) for m in modules}
    clones: dict[int, types.FunctionType] = {}

    def clone(disp: object) -> types.FunctionType:
        fn = disp.py_func  # type: ignore[attr-defined]
        if id(disp) not in clones:
            g = new_globals[fn.__module__]
            clones[id(disp)] = types.FunctionType(fn.__code__, g, fn.__name__, fn.__defaults__, fn.__closure__)
        return clones[id(disp)]

    for g in new_globals.values():
        for name, value in list(g.items()):
            py_func = getattr(value, "py_func", None)
            if py_func is not None and py_func.__module__ in names:
                g[name] = clone(value)
    kernels_ns = types.SimpleNamespace(**new_globals[K.__name__])
    for g in new_globals.values():
        for name, value in list(g.items()):
            if value is K:
                g[name] = kernels_ns
    return kernels_ns
