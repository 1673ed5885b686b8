"""The Analysis panel: why the robot does what it does, computed for the robot, gains and bounds in force.

Tabs: the sigma locus, the region of attraction, the phase portrait over the levels of E_c, the
Lyapunov functions over time, Table 2. Each analysis runs in the background thread of
:mod:`smr_viz.app.background` (never in the stepping thread; one numba thread, a lower priority),
asked for again when what it depends on changed and then held still for SETTLE_S (a drag of sigma
asks once, for where it stops); the region and Table 2 show their progress. The charts are built by
:mod:`smr_viz.app.analysis_views`; a result is sent once, and the run's trajectory over the phase
portrait and the region at the rate the frame's views bring it (PHASE_HZ), only when it moved. A start
(theta0, theta_dot0) typed under the region map starts a run from there.
"""

from __future__ import annotations

import html
import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ..analysis import roa_map, table2, table2_steps
from ..limits import MAX_BATCH_STEPS
from ..model import State, field_range, kernel_params
from ..params import Gains, RobotParams, SimConfig, shown
from ..portraits import PhasePortrait, phase_portrait, sigma_locus
from .analysis_views import (
    LOCUS_SERIES,
    PHASE_SERIES,
    REAL_SERIES,
    ROA_SERIES,
    ChartView,
    locus_text,
    locus_views,
    phase_ranges,
    phase_series,
    phase_text,
    phase_view,
    roa_view,
    table2_html,
)
from .background import WORKER, Job, Worker
from .charts import RangeKeeper
from .controls import as_number, click_check, explain_html
from .guard import Check
from .senders import markdown_sender, prop_sender

__all__ = ["AnalysisPanel", "ROA_THETA0", "ROA_THETA_DOT0", "ROA_DURATION", "SETTLE_S", "parse_theta0s"]

ROA_THETA0 = np.linspace(-1.5, 1.5, 41)  # rad
ROA_THETA_DOT0 = np.linspace(-6.0, 6.0, 41)  # rad/s
ROA_DURATION = 5.0  # s
ROA_BUDGET = MAX_BATCH_STEPS // 2  # robot-substeps a map may take in the app (about 10 s of one core)
SETTLE_S = 0.3  # s a setting must hold still before its analyses are asked for
TABLE2_DEFAULT = "2 1 0.5 0.3 0.1"
TABLE2_MAX_ROWS = 8
ROA_EVERY = 2  # trajectories (at PHASE_HZ) per update of the region's overlay


def parse_theta0s(raw: Any) -> tuple[float, ...]:
    """The theta0 values (rad) of Table 2 typed as numbers separated by spaces or commas."""
    if not isinstance(raw, str):
        raise ValueError(f"Table 2's theta0 values are numbers separated by spaces, got {shown(raw)}")
    parts = raw.replace(",", " ").split()
    if not parts:
        raise ValueError("Table 2 needs at least one theta0 value in rad, e.g. 2 1 0.5 0.3 0.1")
    if len(parts) > TABLE2_MAX_ROWS:
        raise ValueError(f"Table 2 takes at most {TABLE2_MAX_ROWS} theta0 values, got {len(parts)}")
    out = []
    for p in parts:
        try:
            v = float(p)
        except ValueError:
            raise ValueError(f"Table 2's theta0 value {shown(p)} is not a number of rad") from None
        if not (1e-6 <= abs(v) < math.pi):
            raise ValueError(
                f"theta0 = {shown(p)} rad is not allowed: |theta0| must be in [1e-06, pi) (a tilt from the upright)"
            )
        out.append(v)
    return tuple(out)


def compute_region(
    robot: RobotParams, gains: Gains, config: SimConfig, progress: Callable[[float], None], *,
    theta0: np.ndarray = ROA_THETA0, theta_dot0: np.ndarray = ROA_THETA_DOT0, duration: float = ROA_DURATION,
) -> Any:  # fmt: skip
    """The region of attraction the panel shows (the batched kernels; ``progress`` told fractions of the work).
    The kernels' warm-up (:mod:`smr_viz.app.warm`) calls it on a small grid: the same kernels, the same types."""
    p = kernel_params(robot, gains, config)
    n_steps = round(duration / config.dt)
    work = theta0.size * theta_dot0.size * n_steps * int(p.substeps)
    if work > ROA_BUDGET:
        raise ValueError(
            f"the loop is stiff here ({int(p.substeps)} RK4 substeps per step), so the map would take "
            f"{work:.2g} robot-steps; the app computes at most {ROA_BUDGET:.0g} (choose sigma further from 0, "
            "or use smr-viz roa)"
        )
    total = theta0.size * theta_dot0.size * n_steps
    return roa_map(theta0, theta_dot0, robot, gains, config, duration=duration, progress=_counted(progress, total))


def compute_table2(theta0s: tuple[float, ...], robot: RobotParams, sigma: float,
                   progress: Callable[[float], None], *, duration: float = 10.0) -> Any:  # fmt: skip
    """Table 2 as the panel shows it (``progress`` told fractions of the work; the warm-up calls it too)."""
    total = table2_steps(len(theta0s), duration)
    return table2(theta0s, robot, sigma, duration=duration, progress=_counted(progress, total))


def _counted(progress: Callable[[float], None], total: int) -> Callable[[int], None]:
    """The core's progress counter (smr_viz.progress: told the work done) as fractions of ``total`` for the
    background thread's ``progress`` (which raises to stop a superseded job)."""
    done = 0

    def advance(amount: int) -> None:
        nonlocal done
        done += int(amount)
        progress(min(1.0, done / max(1, total)))

    return advance


class AnalysisPanel:
    """The analyses of one robot, in the GUI container active when it is made (module docstring).

    ``run_from(theta0, theta_dot0)``: start a run from that tilt and tilt rate (the panel owning the
    initial conditions does it). :meth:`update` takes each frame that carries views (the stepping
    thread); results arrive from the worker thread.
    """

    def __init__(self, gui: Any, lyapunov: Callable[[Any], Any], run_from: Callable[[float, float], None], *,
                 worker: Worker = WORKER) -> None:  # fmt: skip
        self._gui = gui
        self._worker = worker
        self._run_from = run_from
        self._lock = threading.RLock()  # the worker thread and the stepping thread both send the charts
        self._asked: dict[str, object] = {}  # kind -> the key last asked for
        self._want: dict[str, tuple[object, float]] = {}  # kind -> (key, since when it held)
        self._robot: RobotParams | None = None
        self._gains: Gains | None = None
        self._config: SimConfig | None = None
        self._epoch = -1
        self._start: tuple[float, float] | None = None
        self._trajectory: tuple[np.ndarray, np.ndarray] | None = None
        self._phase: PhasePortrait | None = None
        self._roa = None
        self._trajectories = 0
        self._phase_keepers = (RangeKeeper(0.05), RangeKeeper(0.2))
        self._phase_axes: tuple[Any, Any] | None = None
        self._progress_shown: dict[str, float] = {}
        self._closed = False
        self._roa_key: Any = None  # (robot, gains, config) of the region shown (None before the first)
        self._ready = False  # the robot runs on the compiled kernels (the region and Table 2 need them)
        self._kernels_note = ""
        self._waiting_shown: str | None = None  # the note last shown while waiting for the compiled kernels
        self._table2_pending: tuple[float, ...] | None = None  # asked for before the compiled kernels were in
        self._tabs = tabs = gui.add_tab_group()
        with tabs.add_tab("\u03c3 locus"):
            self._build_locus(gui)
        with tabs.add_tab("Region"):
            self._build_region(gui)
        with tabs.add_tab("Phase"):
            self._build_phase(gui)
        with tabs.add_tab("Lyapunov"):
            gui.add_html(
                explain_html(
                    "E_c is the shaped energy of the balance law: the paper's law (k_d > 0) makes it rise to its "
                    "peak at the upright. F is the posture law's distance to the goal: it only ever shrinks.",
                    "eqs. 16, 23",
                )
            )
            self.gui_lyapunov = lyapunov(gui)
        with tabs.add_tab("Table 2"):
            self._build_table2(gui)

    def add_tab(self, title: str, icon: str | None = None) -> Any:
        """Another tab next to the analyses (``with panel.add_tab("Sweep map"): ...`` builds into it)."""
        return self._tabs.add_tab(title, icon)

    # ---- construction -------------------------------------------------------------------------------------------
    def _chart(self, gui: Any, series: tuple[dict[str, Any], ...], title: str, *, legend: bool = True,
               aspect: float = 1.1) -> Any:  # fmt: skip
        empty = np.zeros(1)
        # no padding of ours: with one, viser's client never rebuilds the chart at its width and uPlot then
        # draws no tick labels (smr_viz.app.charts)
        chart = gui.add_uplot(
            (empty,) * len(series),
            series,
            title=title,
            scales={"x": {"time": False, "auto": True}},
            legend={"show": legend, "live": False},
            aspect=aspect,
            cursor={"show": False},
        )
        return chart

    def _build_locus(self, gui: Any) -> None:
        gui.add_html(
            explain_html(
                "How the balance loop's eigenvalues move as sigma changes (the other gains as they are). An "
                "eigenvalue with a positive real part means the upright is unstable.",
                "eqs. 15-19",
            )
        )
        self.gui_locus_plane = self._chart(gui, LOCUS_SERIES, "eigenvalues as \u03c3 goes from \u22125 to \u22120.01")
        self.gui_locus_real = self._chart(gui, REAL_SERIES, "largest real part against \u03c3")
        self.gui_locus_text = gui.add_markdown("computing the \u03c3 locus ...")
        self._send_locus_text = markdown_sender(self.gui_locus_text)
        self._send_plane = prop_sender(self.gui_locus_plane, "data")
        self._send_real = prop_sender(self.gui_locus_real, "data")

    def _build_region(self, gui: Any) -> None:
        gui.add_html(
            explain_html(
                "Which starting tilts and tilt rates the robot recovers from (all else at rest at its goal), for "
                "the robot, gains, controller and torque bound in force: one simulated robot per point, 5 s each."
            )
        )
        self.gui_roa_progress = gui.add_progress_bar(0.0, animated=False)
        self.gui_roa_status = gui.add_markdown("waiting ...")
        self._send_roa_status = markdown_sender(self.gui_roa_status)
        self.gui_roa = self._chart(gui, ROA_SERIES, "region of attraction", aspect=1.0)
        self._send_roa = prop_sender(self.gui_roa, "data")
        t = field_range(State, "theta")
        td = field_range(State, "theta_dot")
        self.gui_start_theta = gui.add_number("\u03b80 [rad]", 0.5, min=t.lo, max=t.hi, step=0.01)
        self.gui_start_rate = gui.add_number("\u03b8\u03070 [rad/s]", 0.0, min=-20.0, max=20.0, step=0.1)
        self._start_checks = (t, td)
        self.gui_run_from = gui.add_button("Run from this start")
        gui.add_html(
            explain_html(
                "Type a start and press the button: a run begins from it at the goal (the blue path then starts "
                "at that point of the map)."
            )
        )
        self.gui_run_from.on_click(self._clicked_run_from)

    def _build_phase(self, gui: Any) -> None:
        gui.add_html(
            explain_html(
                "The tilt against the tilt rate, over curves of equal shaped energy E_c: the energy the balance "
                "law works with.",
                "eq. 16",
            )
        )
        self.gui_phase = self._chart(gui, PHASE_SERIES, "phase portrait", legend=False, aspect=1.15)
        self._send_phase = prop_sender(self.gui_phase, "data")
        self.gui_phase_text = gui.add_markdown("computing the levels of E_c ...")
        self._send_phase_text = markdown_sender(self.gui_phase_text)

    def _build_table2(self, gui: Any) -> None:
        gui.add_html(
            explain_html(
                "The paper's actuator sizing for this robot and sigma: how much torque the undamped swing from "
                "each start tilt needs, and below which bound the body falls.",
                "Table 2",
            )
        )
        self.gui_table2_theta0 = gui.add_text("\u03b80 list [rad]", TABLE2_DEFAULT)
        self.gui_table2_go = gui.add_button("Compute Table 2")
        self.gui_table2_progress = gui.add_progress_bar(0.0, visible=False)
        self.gui_table2 = gui.add_html("")
        self.gui_table2_go.on_click(self._clicked_table2)

    # ---- what the inputs accept --------------------------------------------------------------------------------
    def checks(self) -> list[tuple[Any, Check]]:
        t, td = self._start_checks

        def start(spec: Any, lo: float, hi: float) -> Check:
            def check(raw: Any) -> float:
                v = as_number(raw)
                if isinstance(v, bool) or not isinstance(v, float) or not (lo <= v <= hi):
                    raise ValueError(
                        f"{spec.label} = {shown(raw)} is not allowed; choose a value in [{lo:g}, {hi:g}] {spec.unit}"
                    )
                return v

            return check

        def theta0s(raw: Any) -> str:
            parse_theta0s(raw)
            return raw

        return [
            (self.gui_start_theta, start(t, t.lo, t.hi)),
            (self.gui_start_rate, start(td, -20.0, 20.0)),
            (self.gui_table2_theta0, theta0s),
            (self.gui_run_from, click_check(self.gui_run_from.label)),
            (self.gui_table2_go, click_check(self.gui_table2_go.label)),
        ]

    # ---- callbacks (viser's event loop) -------------------------------------------------------------------------
    async def _clicked_run_from(self, event: Any) -> None:
        if getattr(event, "client_id", None) is None:
            return
        self._run_from(float(self.gui_start_theta.value), float(self.gui_start_rate.value))

    async def _clicked_table2(self, event: Any) -> None:
        if getattr(event, "client_id", None) is None:
            return
        try:
            theta0s = parse_theta0s(self.gui_table2_theta0.value)
        except ValueError as e:
            self.gui_table2.content = html.escape(f"cannot compute: {e}")
            return
        with self._lock:
            if self._robot is None or self._gains is None:
                return
            if not self._ready:  # started by update() once the compiled kernels are in
                self._table2_pending = theta0s
                self.gui_table2.content = html.escape(self._preparing("Table 2"))
                return
        self._submit_table2(theta0s)

    def _submit_table2(self, theta0s: tuple[float, ...]) -> None:
        robot, gains = self._robot, self._gains
        if robot is None or gains is None:
            return
        sigma = gains.sigma
        self.gui_table2_progress.value = 0.0
        self.gui_table2_progress.visible = True
        self.gui_table2.content = "computing Table 2 ..."

        def run(progress: Callable[[float], None]) -> Any:
            return compute_table2(theta0s, robot, sigma, progress)

        def done(rows: Any) -> None:
            self.gui_table2_progress.visible = False
            self.gui_table2.content = table2_html(rows, sigma)

        def failed(message: str) -> None:
            self.gui_table2_progress.visible = False
            self.gui_table2.content = html.escape(f"cannot compute Table 2 for \u03c3 = {sigma:g}: {message}")

        self._worker.submit(Job(self, "table2", (robot, sigma, theta0s), run, done, failed, self._progress("table2")))

    def _preparing(self, what: str) -> str:
        """What the region and Table 2 say while the compiled kernels they need are not in yet."""
        note = self._kernels_note or "the compiled kernels are being prepared"
        if "could not be built" in note:
            return f"{what} needs the compiled kernels, which could not be built here ({note}); the command line (smr-viz) computes it."
        return f"preparing {what}: it runs on the compiled kernels, which are not in yet ({note}); it starts by itself when they are."

    def _progress(self, kind: str) -> Callable[[float], None]:
        bar = self.gui_roa_progress if kind == "roa" else self.gui_table2_progress

        def show(fraction: float) -> None:
            pct = round(100.0 * fraction, 1)
            if abs(pct - self._progress_shown.get(kind, -100.0)) >= 2.0 or pct >= 100.0:
                self._progress_shown[kind] = pct
                bar.value = pct
                if kind == "roa":
                    self._send_roa_status(f"computing the region for the values in force ... {pct:.0f} %")

        return show

    # ---- the stepping thread: one call per frame that carries views ---------------------------------------------
    def update(self, frame: Any, now: float | None = None) -> None:
        if self._closed:
            return
        now = time.perf_counter() if now is None else now
        self._robot, self._gains, self._config = frame.robot, frame.gains, frame.config
        views = frame.views
        if views is not None and views.phase is not None:
            if views.epoch != self._epoch:
                self._epoch = views.epoch
                th, thd = views.phase
                self._start = (round(float(th[0]), 4), round(float(thd[0]), 4)) if len(th) else None
            self._trajectory = views.phase
            self._trajectories += 1
            self._show_phase()
            if self._trajectories % ROA_EVERY == 0:
                self._show_roa()
        robot, gains, config = frame.robot, frame.gains, frame.config
        self._ask("locus", (robot, gains), now)
        # the region and Table 2 run on the compiled kernels only: interpreted, a map would take many minutes,
        # and compiling them here would stall the server (the warm-up compiles them, smr_viz.app.warm)
        backend = getattr(frame, "backend", None)
        note = getattr(frame, "kernels_note", "")
        with self._lock:
            self._ready = backend is None or backend.is_compiled
            self._kernels_note = note
            pending, self._table2_pending = (
                (self._table2_pending, None) if self._ready else (None, self._table2_pending)
            )
        if self._ready:
            self._ask("roa", (robot, gains, config), now)
            if pending is not None:
                self._submit_table2(pending)
        elif note != self._waiting_shown:
            self._waiting_shown = note
            self._send_roa_status(self._preparing("the region"))
        if self._start is not None:
            self._ask("phase", (robot, gains.sigma, self._start), now)

    def _ask(self, kind: str, key: object, now: float) -> None:
        """Ask for ``kind`` at ``key`` once the key has held still for SETTLE_S."""
        if self._asked.get(kind) == key:
            self._want.pop(kind, None)
            return
        want = self._want.get(kind)
        if want is None or want[0] != key:
            self._want[kind] = (key, now)
            if kind in self._asked:
                return  # a change: wait until it holds
        elif now - want[1] < SETTLE_S:
            return
        self._want.pop(kind, None)
        self._asked[kind] = key
        getattr(self, f"_submit_{kind}")(key)

    def _submit_locus(self, key: Any) -> None:
        robot, gains = key
        s = gains.sigma
        sigmas = -np.logspace(math.log10(max(5.0, -1.5 * s)), math.log10(min(0.01, -s / 1.5)), 300)

        def run(progress: Callable[[float], None]) -> Any:
            loc = sigma_locus(robot, gains, sigmas)
            return loc, locus_views(loc), locus_text(loc)

        def done(result: Any) -> None:
            _loc, (plane, real), text = result
            self._show_chart(self.gui_locus_plane, self._send_plane, plane)
            self._show_chart(self.gui_locus_real, self._send_real, real)
            self._send_locus_text(text)

        def failed(message: str) -> None:
            self._send_locus_text(f"cannot compute the \u03c3 locus for these values: {message}")

        self._worker.submit(Job(self, "locus", key, run, done, failed))

    def _submit_roa(self, key: Any) -> None:
        robot, gains, config = key
        self.gui_roa_progress.value = 0.0
        self._progress_shown.pop("roa", None)
        self._send_roa_status("computing the region for the values in force ...")

        def run(progress: Callable[[float], None]) -> Any:
            return compute_region(robot, gains, config, progress)

        def done(m: Any) -> None:
            self._roa = m
            self._roa_key = key
            self.gui_roa_progress.value = 100.0
            view = roa_view(m, self._trajectory, self._start)
            self._send_roa_status(view.text)
            self._show_chart(self.gui_roa, self._send_roa, view, force=True)

        def failed(message: str) -> None:
            self._roa = None
            self._send_roa_status(f"cannot compute the region: {message}")

        self._worker.submit(Job(self, "roa", key, run, done, failed, self._progress("roa")))

    def _submit_phase(self, key: Any) -> None:
        robot, sigma, start = key

        def run(progress: Callable[[float], None]) -> Any:
            return phase_portrait(robot, sigma, through=start, n_levels=5, n=40)

        def done(p: Any) -> None:
            self._phase = p
            self.gui_phase.series = phase_series(p.through)
            k_d = self._gains.k_d if self._gains is not None else 0.8
            k_c = self._gains.k_c if self._gains is not None else 10.0
            self._send_phase_text(phase_text(p, k_d, k_c))
            self._show_phase(force=True)

        def failed(message: str) -> None:
            self._send_phase_text(f"cannot compute the levels of E_c: {message}")

        self._worker.submit(Job(self, "phase", key, run, done, failed))

    # ---- sending ---------------------------------------------------------------------------------------------------
    def _show_chart(self, handle: Any, send: Callable[[Any], None], view: ChartView, *, force: bool = True) -> None:
        with self._lock:
            if force or handle.scales != view.scales:
                handle.scales = view.scales
                handle.axes = view.axes
            send(view.data)

    def _show_phase(self, force: bool = False) -> None:
        with self._lock:
            self._show_phase_locked(force)

    def _show_phase_locked(self, force: bool) -> None:
        p = self._phase
        if p is None and self._trajectory is None:
            return
        th, thd = phase_ranges(p, self._trajectory)
        a = self._phase_keepers[0].update(-th, th)
        b = self._phase_keepers[1].update(-thd, thd)
        axes = (self._phase_keepers[0].axis, self._phase_keepers[1].axis)
        if axes[0] is None or axes[1] is None:
            return
        changed = force or a is not None or b is not None or self._phase_axes is None
        self._phase_axes = axes  # type: ignore[assignment]
        view = phase_view(p, self._trajectory, axes)  # type: ignore[arg-type]
        self._show_chart(self.gui_phase, self._send_phase, view, force=changed)

    def _show_roa(self) -> None:
        with self._lock:
            if self._roa is None:
                return
            view = roa_view(self._roa, self._trajectory, self._start)
            self._show_chart(self.gui_roa, self._send_roa, view, force=False)

    def close(self) -> None:
        self._closed = True
        self._worker.cancel(self)
