"""The viser application: one robot per browser tab, or one for everybody (``shared``).

A :class:`Session` is one robot: its :class:`~smr_viz.app.loop.SimLoop`, its scene
nodes, its panel and plots. Per-tab sessions live in ``client.scene`` /
``client.gui`` (visible to that tab only) and are made and dropped in ``async``
connect/disconnect callbacks, which viser runs in order on its event loop (plain
callbacks run in a thread pool, where a short-lived client's disconnect can
overtake its connect). A shared session lives in ``server.scene`` / ``server.gui``,
whose GUI state viser synchronises between all clients.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import threading
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np
import viser

from ..designsweep.heatmap import SweepResult
from ..scenarios import Scenario, bundled_scenarios, load_scenario, scenario_dir
from .guard import GuiGuard, OriginPolicy, origin_check
from .loop import Frame, Kick, Reset, SetSpeed, SimLoop
from .panel import Panel
from .scene import RobotScene, setup_world
from .sweep_view import SweepView

__all__ = ["App", "Session", "DEFAULT_SCENARIO", "scenario_map"]

DEFAULT_SCENARIO = "parallel-parking"
STATUS_EVERY = 6  # frames per status-line refresh (10 Hz at 60 fps)


class Session:
    """One robot with its loop, scene, panel and plots."""

    def __init__(
        self,
        scene: Any,
        gui: Any,
        scenario: Scenario,
        notify: Callable[[str, str], None],
        *,
        atomic: Callable[[], Any] | None = None,
        fps: float = 60.0,
        plot_hz: float = 10.0,
        presets: Mapping[str, Scenario] | None = None,
        guard: GuiGuard | None = None,
        sweeps: Mapping[str, SweepResult] | None = None,
    ) -> None:
        self._notify = notify
        self._count = 0
        self._closed = threading.Event()
        self._atomic = atomic if atomic is not None else contextlib.nullcontext
        self.scene = RobotScene(scene, scenario.robot, atomic=atomic)
        self.loop = SimLoop(scenario, render=self._render, fps=fps, plot_hz=plot_hz)
        self.panel = Panel(gui, self.loop.post, scenario, self.scene, presets=presets, guard=guard)
        with self.panel.add_tab("Sweep map", "grid-dots"):
            self.sweep_view = SweepView(gui, sweeps or {}, guard)

    def _render(self, frame: Frame) -> None:
        if self._closed.is_set():
            return
        # One atomic block per frame: viser wakes its event loop (a cross-thread call) once when the
        # block ends instead of once per queued message (poses, plot data, status text).
        with self._atomic():
            if frame.refused:
                self.panel.resync(frame)
            self.scene.update(frame)
            if frame.views is not None:
                self.panel.plots.update(frame.views)
            if self._count % STATUS_EVERY == 0 or frame.events:
                self.panel.show(frame)
                self.sweep_view.show(frame)
        self._count += 1
        for title, body in frame.events:
            self._notify(title, body)

    @property
    def count(self) -> int:
        """Frames rendered so far."""
        return self._count

    def start(self) -> None:
        self.loop.start()

    def detach(self) -> None:
        """Stop rendering (the client is gone); the loop thread keeps running until :meth:`close`."""
        self._closed.set()
        self.sweep_view.close()

    def close(self) -> None:
        self._closed.set()
        self.sweep_view.close()
        self.loop.stop()


def _camera_for(scn: Scenario) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """A camera (position, look-at) that shows the start and the goal."""
    p0 = np.array([scn.initial.x, scn.initial.y])
    p1 = np.array([scn.goal.x, scn.goal.y])
    mid = 0.5 * (p0 + p1)
    span = max(float(np.linalg.norm(p0 - p1)), 1.5)
    d = 1.1 * span + 1.2
    pos = (float(mid[0]) + 0.45 * d, float(mid[1]) - 0.9 * d, 0.55 * d)
    return pos, (float(mid[0]), float(mid[1]), 0.3)


def scenario_map(extra: Iterable[Scenario] = ()) -> dict[str, Scenario]:
    """The scenarios a server offers, by name: every bundled one, then ``extra`` (a name given twice: the later).

    Loaded once, when the server starts: a client picks one of these by name and nothing a client
    sends is ever used to open a file.
    """
    offered = {name: load_scenario(scenario_dir() / f"{name}.json") for name in bundled_scenarios()}
    for scn in extra:
        offered[scn.name] = scn
    return offered


class App:
    """The live app. ``start()`` serves; ``stop()`` stops every loop and frees the port.

    ``scenario`` is the one shown first: a name among the offered scenarios (the bundled ones and
    ``scenarios``) or a Scenario, which is offered as well. The preset dropdown offers exactly these.
    ``sweeps``: design-space sweep results the sweep map offers, by name (read by the server at start,
    smr_viz.designsweep.heatmap.load_result).
    Only pages from the server's own address and from ``allow_origins`` may connect
    (:class:`~smr_viz.app.guard.OriginPolicy`).
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 8080,
        scenario: str | Scenario = DEFAULT_SCENARIO,
        *,
        scenarios: Iterable[Scenario] = (),
        sweeps: Mapping[str, SweepResult] | None = None,
        allow_origins: Iterable[str] = (),
        cheap_lighting: bool = False,
        shared: bool = False,
        fps: float = 60.0,
        plot_hz: float = 10.0,
    ) -> None:
        if not (math.isfinite(plot_hz) and 0 < plot_hz <= fps):
            raise ValueError(f"plot_hz = {plot_hz!r} is not allowed; choose a rate in (0, fps = {fps:g}] Hz")
        extra = [*scenarios, scenario] if isinstance(scenario, Scenario) else list(scenarios)
        self.scenarios = scenario_map(extra)
        if isinstance(scenario, Scenario):
            self.scenario = scenario
        elif scenario in self.scenarios:
            self.scenario = self.scenarios[scenario]
        else:
            raise ValueError(f"unknown scenario {scenario!r}; offered: {', '.join(self.scenarios)}")
        self.sweeps = dict(sweeps or {})
        self.host = host
        self.origins = OriginPolicy(host, allow_origins)
        self.requested_port = port
        self.cheap_lighting = cheap_lighting
        self.shared = shared
        self.fps = fps
        self.plot_hz = plot_hz
        self.server: viser.ViserServer | None = None
        self.sessions: dict[int, Session] = {}
        self.shared_session: Session | None = None
        self._lock = threading.Lock()

    @property
    def port(self) -> int:
        if self.server is None:
            raise RuntimeError("the app is not running")
        return self.server.get_port()

    @property
    def url(self) -> str:
        host = self.host
        if host in ("0.0.0.0", "::", ""):
            host = "127.0.0.1"
        if ":" in host:
            host = f"[{host}]"
        return f"http://{host}:{self.port}"

    def start(self) -> None:
        _warm_up(self.scenario)
        with origin_check(self.origins) as checked:
            server = viser.ViserServer(host=self.host, port=self.requested_port, verbose=False)
        if not checked:  # the block wraps only this server's start: a port recorded means the check is in place
            server.stop()
            raise RuntimeError(
                f"viser {viser.__version__} did not start its server through websockets.asyncio.server.serve, "
                "so the Origin check (smr_viz.app.guard) is not in place; refusing to serve"
            )
        self.server = server
        server.gui.configure_theme(control_width="large", dark_mode=False, show_logo=False)
        setup_world(server.scene, cheap_lighting=self.cheap_lighting)
        pos, look = _camera_for(self.scenario)
        server.initial_camera.position = pos
        server.initial_camera.look_at = look
        server.initial_camera.up = (0.0, 0.0, 1.0)

        def refused(client_id: int, title: str, body: str) -> None:  # a value a client sent was not accepted
            client = server.get_clients().get(client_id)
            if client is not None:
                client.add_notification(title, body, color="red", auto_close_seconds=8.0)

        shared_guard = GuiGuard(server.gui, refused)  # what clients send to server.gui (the shared robot's panel)
        if self.shared:

            def notify_all(title: str, body: str) -> None:
                for client in server.get_clients().values():
                    client.add_notification(title, body, color="red", auto_close_seconds=20.0)

            self.shared_session = Session(
                server.scene,
                server.gui,
                self.scenario,
                notify_all,
                atomic=server.atomic,
                fps=self.fps,
                plot_hz=self.plot_hz,
                presets=self.scenarios,
                guard=shared_guard,
                sweeps=self.sweeps,
            )
            self.shared_session.start()
            return

        @server.on_client_connect
        async def _(client: viser.ClientHandle) -> None:
            def notify(title: str, body: str) -> None:
                client.add_notification(title, body, color="red", auto_close_seconds=20.0)

            guard = GuiGuard(client.gui, refused)
            session = Session(
                client.scene, client.gui, self.scenario, notify, atomic=client.atomic, fps=self.fps,
                plot_hz=self.plot_hz, presets=self.scenarios, guard=guard, sweeps=self.sweeps,
            )  # fmt: skip
            with self._lock:
                self.sessions[client.client_id] = session
            session.start()

        @server.on_client_disconnect
        async def _(client: viser.ClientHandle) -> None:
            with self._lock:
                session = self.sessions.pop(client.client_id, None)
            if session is not None:
                session.detach()  # stop drawing into the gone client now; join the loop off the event loop
                await asyncio.to_thread(session.close)

    def stop(self) -> None:
        with self._lock:
            sessions = list(self.sessions.values())
            self.sessions.clear()
        if self.shared_session is not None:
            sessions.append(self.shared_session)
            self.shared_session = None
        for s in sessions:
            s.close()
        if self.server is not None:
            self.server.stop()
            self.server = None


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


def _warm_up(scn: Scenario) -> None:
    """Compile (or load from numba's cache) every kernel that frames and plot updates call, before serving.

    A first call of a compiled function compiles it (or loads it from the cache) where it is made; made
    in the shared stepping thread, the first frame, push or plot update that needed a kernel froze every
    robot (11-30 s on a cold cache). So a robot runs here headless through the very views the app draws
    with (scene, panel, plots on stand-ins for viser), long enough for the time plots to thin (> 400
    rows) and to slide their buckets, with a push and a reset. numba compiles a kernel once per argument
    layout: a run's first frame has a trace of one row, whose columns are contiguous (later ones are
    strided views), so that frame is drawn too.
    """
    session = Session(_Headless(), _Headless(), scn, lambda title, body: None)
    loop = session.loop
    loop.run_ticks(1, wall_per_tick=0.0)  # the first frame of a run: a trace of one row
    loop.post(SetSpeed(10.0))
    loop.run_ticks(60)  # 10 s of simulated time: the plots fill and thin
    loop.post(Kick(0.5))
    loop.run_ticks(48)
    loop.post(Reset())
    frame = loop.run_ticks(12)
    if frame.status == "error" or not math.isfinite(frame.t):
        raise RuntimeError(f"the app's views failed on {scn.name!r} before serving: {frame.message}")
