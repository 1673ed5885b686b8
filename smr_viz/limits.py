"""How much one run or one analysis may compute and record: the stated limits, checked before any work.

A request beyond a limit is refused at once with a ValueError that names the limit, the amount
asked for and what to change; nothing starts computing first. The limits are generous for what
the tool is for (the paper's runs are 40,000 steps; the default region-of-attraction map is 4e6
robot-steps) and keep the longest allowed request well under a minute of computing, even at 1e6
steps/s for one robot (docs/performance.md measures 1.5-2e6 steps/s for one robot, and for a batch
1.6e7 robot-steps/s on two cores, 4.5e6 on an older AVX2-only machine):

``MAX_STEPS``        integration steps of one run, duration / dt times the RK4 substeps of a stiff
                     loop (smr_viz.control.stiffness): 2e7, e.g. 20,000 s at dt = 1 ms (about 10-20 s
                     of computing). Also the budget of a whole Table 2 and of a whole saturation
                     sweep, which are made of many runs.
``MAX_TRACE_ROWS``   rows of a recorded trace: 2e6 (17 float64 columns: 272 MB in memory, about
                     0.6 GB as CSV), e.g. 20,000 s sampled every 10 ms.
``MAX_BATCH_STEPS``  robots x steps of one batch (the region-of-attraction map): 1e8, e.g. a
                     141 x 141 grid for 5 s at dt = 1 ms (about 6 s of computing; 22 s on the
                     older machine).
"""

from __future__ import annotations

import math
import numbers

__all__ = [
    "MAX_STEPS",
    "MAX_TRACE_ROWS",
    "MAX_BATCH_STEPS",
    "TRACE_ROW_BYTES",
    "steps_of",
    "check_run",
    "check_batch",
    "check_work",
]

MAX_STEPS = 20_000_000
MAX_TRACE_ROWS = 2_000_000
MAX_BATCH_STEPS = 100_000_000
TRACE_ROW_BYTES = 17 * 8  # a trace row: 17 float64 columns (smr_viz.trace.TRACE_FIELDS; not imported: no numba here)

_RUN = f"a run is limited to {MAX_STEPS:.0e} steps (about 20 s of computing)"
_TRACE = f"a trace is limited to {MAX_TRACE_ROWS:.0e} samples ({MAX_TRACE_ROWS * TRACE_ROW_BYTES / 1e6:.0f} MB)"
_BATCH = f"a batch is limited to {MAX_BATCH_STEPS:.0e} robot-steps (about 10 s of computing)"


def _bytes(n: float) -> str:
    for unit, size in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n:.0f} bytes"


def steps_of(duration: float, dt: float) -> float:
    """duration / dt rounded to whole steps, as the simulator counts them (a float: inf or nan if absurd)."""
    n = duration / dt
    return float(round(n)) if math.isfinite(n) else n


def check_run(
    duration: float,
    dt: float,
    record_every: int | None = None,
    capacity: int | None = None,
    *,
    duration_name: str = "duration",
    dt_name: str = "dt",
    sample_name: str = "record_every",
    substeps: int = 1,
) -> int:
    """The number of steps of a run of ``duration`` s at step ``dt``, if it is within the limits.

    ``record_every``: steps per recorded row (a whole number >= 1), and ``capacity``: the rows kept
    (None: enough for the whole run, as :class:`smr_viz.simulator.Simulator` sizes its history).
    The ``*_name`` arguments say how the message names the quantities (e.g. the CLI's flags).
    ``substeps``: the RK4 substeps each step takes (a stiff loop, smr_viz.control.stiffness); they count.
    Raises ValueError naming the limit, the amount asked for and what to change.
    """
    if not (math.isfinite(duration) and duration > 0 and math.isfinite(dt) and dt > 0):
        raise ValueError(f"{duration_name} {duration!r} s at {dt_name} {dt!r} s: both must be positive and finite")
    steps = steps_of(duration, dt)
    if not steps <= MAX_STEPS:
        raise ValueError(
            f"{duration_name} {duration:g} s at {dt_name} {dt:g} s is {steps:.3g} integration steps; "
            f"{_RUN}: shorten the duration or enlarge {dt_name}"
        )
    n = int(steps)
    if n * substeps > MAX_STEPS:
        raise ValueError(
            f"{duration_name} {duration:g} s at {dt_name} {dt:g} s is {n:.3g} steps of {substeps} RK4 substeps each "
            f"(the closed loop is stiff for this dt), {n * substeps:.3g} in all; {_RUN}: shorten the duration"
        )
    if record_every is not None:
        if isinstance(record_every, bool) or not isinstance(record_every, numbers.Integral) or record_every < 1:
            raise ValueError(f"{sample_name} must be a whole number of steps >= 1, got {record_every!r}")
        if record_every > MAX_STEPS:
            raise ValueError(f"{sample_name} = {record_every:.3g} steps is more than a run may take ({MAX_STEPS:.0e})")
    if capacity is not None:
        if isinstance(capacity, bool) or not isinstance(capacity, numbers.Integral) or capacity < 1:
            raise ValueError(f"capacity must be a whole number of rows >= 1, got {capacity!r}")
        if capacity > MAX_TRACE_ROWS:
            raise ValueError(
                f"capacity = {capacity:.3g} rows would take {_bytes(capacity * TRACE_ROW_BYTES)}; {_TRACE}"
            )
    elif record_every is not None:
        rows = n // int(record_every)  # and the samples at the start and at the end
        if rows > MAX_TRACE_ROWS:
            every = int(record_every) * dt
            raise ValueError(
                f"{duration_name} {duration:g} s sampled every {every:g} s is {rows:.3g} samples "
                f"({_bytes(rows * TRACE_ROW_BYTES)}); {_TRACE}: enlarge {sample_name} or shorten the duration"
            )
    return n


def check_batch(
    robots: int, duration: float, dt: float, *, duration_name: str = "duration", dt_name: str = "dt"
) -> int:
    """The steps per robot of a batch of ``robots`` runs of ``duration`` s at ``dt``, if within the limits."""
    n = check_run(duration, dt, duration_name=duration_name, dt_name=dt_name)
    if robots * n > MAX_BATCH_STEPS:
        raise ValueError(
            f"{robots} robots x {n} steps ({duration_name} {duration:g} s at {dt_name} {dt:g} s) is "
            f"{robots * n:.3g} robot-steps; {_BATCH}: use fewer grid points or a shorter {duration_name}"
        )
    return n


def check_work(steps: float, what: str, change: str) -> None:
    """Refuse an analysis ``what`` of ``steps`` integration steps in all if it is beyond MAX_STEPS."""
    if not steps <= MAX_STEPS:
        raise ValueError(
            f"{what} is {steps:.3g} integration steps in all; an analysis is limited to {MAX_STEPS:.0e} steps "
            f"(about 20 s of computing): {change}"
        )
