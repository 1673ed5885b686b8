"""Compile every kernel the live app calls into numba's cache: ``python -m smr_viz.app.warm OUT``.

The process :class:`smr_viz.app.backends.LiveKernels` runs in the background on a cold start (at a lower
priority than the server). It runs robots headless through the very views the app draws with (scene,
panel and plots on stand-ins for viser) on the compiled kernels: long enough for the time plots to
thin (> 400 rows) and slide their buckets, with a push, a gain change, a long step, a reset and the
first frame of a run (a trace of one row, whose columns are contiguous: numba compiles a kernel once
per argument layout). Then it runs the Analysis panel's background work on small cases through the very
functions the panel's jobs call (the region of attraction on the batched kernels, Table 2): the same
kernels with the same argument types as the full ones, so the server never compiles them either. Then it writes to OUT the argument types every entry point was called with, as JSON
(:func:`smr_viz.app.backends.save_signatures`), which the server loads from the cache. Exit status 0
when done, 1 (with one line on stderr) if a view failed.
"""

from __future__ import annotations

import math
import os
import sys
from typing import Any

from ..scenarios import Scenario, load_scenario
from .analysis_panel import ROA_THETA0, ROA_THETA_DOT0, compute_region, compute_table2
from .app import DEFAULT_SCENARIO, Session
from .backends import save_signatures
from .loop import Change, Kick, Reset, SetSpeed, Step
from .rival import EndDuel, KeepPrevious, StartDuel

__all__ = ["warm_up", "main"]


class _Headless:
    """Stands in for viser's scene and GUI APIs and for every handle they give: takes any call and assignment."""

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        return _Headless()

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return _Headless()

    def __enter__(self) -> Any:
        return self

    def __exit__(self, *exc: object) -> None:
        return None


def warm_up(scn: Scenario) -> None:
    """Run one robot of ``scn`` headless through the app's views, calling every kernel a live session calls."""
    session = Session(_Headless(), _Headless(), scn, lambda title, body: None)
    session.panel.analysis.close()  # its analyses are run below, small, in this thread
    loop = session.loop
    loop.run_ticks(1, wall_per_tick=0.0)  # the first frame of a run: a trace of one row
    loop.post(SetSpeed(10.0))
    loop.run_ticks(60)  # 10 s of simulated time: the plots fill and thin
    loop.post(Kick(0.5))
    loop.post(Change("gains", (("k_d", scn.gains.k_d * 1.01),)))  # new kernel parameters: the substep rule
    loop.run_ticks(48)
    loop.post(Step(3000))  # a long step releases the GIL (smr_viz.simulator.GIL_RELEASE_STEPS)
    loop.post(Reset())
    loop.run_ticks(12)
    loop.post(SetSpeed(0.1))  # few rows per plot update: one-row arrays (both C- and F-contiguous)
    frame = loop.run_ticks(90)
    loop.sim.metrics()
    if frame.status == "error" or not math.isfinite(frame.t):
        raise RuntimeError(f"the app's views failed on {scn.name!r}: {frame.message}")
    # a duel's robot B and a previous run kept (smr_viz.app.rival): their views, pushes and restarts
    loop.post(SetSpeed(10.0))
    loop.post(StartDuel(("balance=lqr",), "B: LQR baseline"))
    loop.post(KeepPrevious(True))
    loop.run_ticks(60)
    loop.post(Kick(0.5))
    loop.post(Change("gains", (("k_d", scn.gains.k_d * 1.02),)))  # restarts both, keeps the run so far
    loop.run_ticks(60)
    loop.post(Reset())
    loop.run_ticks(12)
    loop.post(EndDuel())
    loop.post(KeepPrevious(False))
    frame = loop.run_ticks(12)
    if frame.status == "error" or not math.isfinite(frame.t):
        raise RuntimeError(f"the duel's views failed on {scn.name!r}: {frame.message}")
    warm_analyses(scn)


def warm_analyses(scn: Scenario) -> None:
    """Run the Analysis panel's kernels on small cases: a 2 x 2 region for 0.1 s and a one-row Table 2 for 0.1 s."""

    def progress(fraction: float) -> None:
        return None

    m = compute_region(scn.robot, scn.gains, scn.config, progress, theta0=ROA_THETA0[:2].copy(),
                       theta_dot0=ROA_THETA_DOT0[:2].copy(), duration=0.1)  # fmt: skip
    if m.code.shape != (2, 2):
        raise RuntimeError("the region of attraction's warm-up gave no map")
    compute_table2((0.1,), scn.robot, -0.2, progress, duration=0.1)  # the paper's sigma: a bounded swing


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        sys.stderr.write("usage: python -m smr_viz.app.warm OUT\n")
        return 2
    if hasattr(os, "nice"):
        os.nice(10)  # the server's robots and the browser go first
    try:
        warm_up(load_scenario(DEFAULT_SCENARIO))
        save_signatures(args[0])
    except Exception as e:
        sys.stderr.write(f"{type(e).__name__}: {e}\n")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
