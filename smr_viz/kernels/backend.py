"""Which implementation of the kernels the host calls: compiled by numba, or the same source interpreted.

A :class:`Backend` is the handful of kernel entry points that host code calls from Python: the step
loops, the trace row, the inputs at a state, the dynamics, the metrics record's start and last
state. The :class:`~smr_viz.simulator.Simulator` and the substep rule
(:mod:`smr_viz.control.stiffness`) take one (the compiled one unless told otherwise), so the live
app can run a robot on the interpreted kernels while the compiled ones are being built and switch
at a step boundary (:mod:`smr_viz.app.backends`).

Both run the very same source (:mod:`smr_viz.kernels.interpreted`): numba compiles it without
``fastmath`` (no reassociation, no fused multiply-adds) and the kernels call no libm
(:mod:`smr_viz.kernels.trig`), so a step gives the same bits either way (tests/test_backend.py).
The interpreted one costs ~150-300 us per RK4 step (docs/performance.md): enough for one robot at
dt = 1 ms in real time, not for the batched analyses, which always run compiled.

Nothing here imports numba until :func:`compiled` is called.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["Backend", "compiled", "interpreted", "ENTRY_POINTS"]

# The kernels host code calls through a backend (the fields of Backend after its name).
ENTRY_POINTS: tuple[str, ...] = (
    "run_steps",
    "run_steps_holding_gil",
    "record_row",
    "rk4_substeps",
    "input_parts",
    "forward_dynamics",
    "fold_state",
    "init_metrics",
)


@dataclass(frozen=True, eq=False)
class Backend:
    """The kernel entry points of one implementation (see the modules named beside each)."""

    name: str  # "compiled" or "interpreted"
    run_steps: Callable[..., Any]  # kernels.integrate: the step loop (a compiled call releases the GIL)
    run_steps_holding_gil: Callable[..., Any]  # the same, keeping the GIL (a frame's worth of steps)
    record_row: Callable[..., Any]  # kernels.integrate: one trace row
    rk4_substeps: Callable[..., Any]  # kernels.integrate: one step of dt
    input_parts: Callable[..., Any]  # kernels.control: (u1, u2, u_s) at a state
    forward_dynamics: Callable[..., Any]  # kernels.dynamics: eq. 31
    fold_state: Callable[..., Any]  # kernels.metrics: a record's last state
    init_metrics: Callable[..., Any]  # kernels.metrics: an empty record

    @property
    def is_compiled(self) -> bool:
        return self.name == "compiled"

    def __repr__(self) -> str:
        return f"<{self.name} kernels>"


def _from(name: str, ns: Any) -> Backend:
    return Backend(name, *(getattr(ns, entry) for entry in ENTRY_POINTS))


@functools.cache
def compiled() -> Backend:
    """The kernels compiled by numba (each compiled, or loaded from the cache, at its first call)."""
    from .interpreted import compiled_kernels

    return _from("compiled", compiled_kernels())


@functools.cache
def interpreted() -> Backend:
    """The same kernels run by the interpreter: no compiling, ~300x slower per step than :func:`compiled`."""
    from .interpreted import interpreted_kernels

    return _from("interpreted", interpreted_kernels())
