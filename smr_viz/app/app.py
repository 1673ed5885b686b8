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
import socket
import threading
import time
from collections.abc import Callable, Coroutine, Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import viser

from ..designsweep.heatmap import SweepResult
from ..lessons import Lesson, load_lessons
from ..scenarios import Scenario, bundled_scenarios, load_scenario, scenario_dir
from . import tabs
from .admission import Gate
from .backends import LIVE
from .camera import CameraDirector
from .classroom import Classroom, LecturerKey
from .duel_view import DuelView
from .guard import GuiGuard, OriginPolicy, origin_check
from .lessons_tab import LessonsTab
from .loop import Frame, SimLoop
from .panel import Panel, _note
from .push import BodyPush, add_hotkeys
from .scene import RobotScene, setup_world
from .sweep_view import SweepView
from .takehome import TakeHome
from .timeline_view import GhostScene
from .wakes import WakeBatch

__all__ = ["App", "Session", "DEFAULT_SCENARIO", "scenario_map", "url_for"]

DEFAULT_SCENARIO = "parallel-parking"
STATUS_EVERY = 6  # frames per status-line refresh (10 Hz at 60 fps)
STATUS_MAX_GAP = 0.25  # s: on a machine too busy for the full frame rate, the status line is still refreshed this often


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
        clients: Callable[[], Iterable[Any]] = lambda: (),
        lessons: Sequence[Lesson] = (),
    ) -> None:
        self._notify = notify
        self._count = 0
        self._status_at = -math.inf  # when the status line was last refreshed (time.monotonic)
        self._closed = threading.Event()
        self._atomic = atomic if atomic is not None else contextlib.nullcontext
        self.scene = RobotScene(scene, scenario.robot, atomic=atomic)
        # the cameras of the clients that show this robot (its tab's; every client's for the shared one)
        self.camera = CameraDirector(clients, scenario.robot)
        self.loop = SimLoop(scenario, render=self._render, fps=fps, plot_hz=plot_hz)
        self.panel = Panel(gui, self.loop.post, scenario, self.scene, presets=presets, guard=guard, camera=self.camera)
        with self.panel.add_view_tab("Sweep map", "grid-dots"):
            self.sweep_view = SweepView(gui, sweeps or {}, guard)
        with self.panel.add_view_tab("Lessons", "school"):
            self.lessons = LessonsTab(
                gui, lessons, self.panel.plots, panel=self.panel, post=self.loop.post, guard=guard
            )
        with gui.add_folder("Take it home", expand_by_default=False):
            self.takehome = TakeHome(gui, self.loop.post, self.panel.load, guard)
        # the timeline's ghost, the drag push and the hotkeys (smr_viz.app.timeline_view, smr_viz.app.push)
        self.ghost = GhostScene(scene, scenario.robot)
        self.push = BodyPush(scene, self.scene, self.loop.post, lambda c, why: _note(c, "Push not accepted", why))
        self.hotkeys = add_hotkeys(gui, self.panel)
        # the controller duel and before / after, in folders after the scenario's
        order = getattr(self.panel.gui_description, "order", None)
        self.duel = DuelView(
            scene, gui, self.loop.post, self.panel.shown_scenario, self.panel.read_gains, scenario.gains,
            guard=guard, atomic=atomic, order=float(order) + 0.5 if isinstance(order, (int, float)) else None,
        )  # fmt: skip

    def _render(self, frame: Frame) -> None:
        if self._closed.is_set():
            return
        # One atomic block per frame: viser wakes its event loop (a cross-thread call) once when the
        # block ends instead of once per queued message (poses, plot data, status text).
        with self._atomic():
            if frame.refused:
                self.panel.resync(frame)
                self.duel.resync(frame)
            self.scene.update(frame)
            self.ghost.update(frame)
            self.push.update(frame)
            self.duel.update(frame)
            self.camera.update(frame)
            if frame.views is not None:
                self.panel.plots.update(frame.views)
                self.panel.analysis.update(frame)
                self.lessons.update(frame)
            now = time.monotonic()
            if self._count % STATUS_EVERY == 0 or frame.events or now - self._status_at >= STATUS_MAX_GAP:
                self._status_at = now
                self.panel.show(frame)
                self.sweep_view.show(frame)
                self.duel.show(frame)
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
        self.panel.analysis.close()  # its analyses in the background are no longer wanted

    def close(self) -> None:
        self._closed.set()
        self.sweep_view.close()
        self.panel.analysis.close()
        self.loop.stop()


def url_for(host: str, port: int) -> str:
    """The address to open for a server listening on ``host``:``port`` (this machine's for a wildcard host)."""
    if host in ("0.0.0.0", "::", ""):
        host = "127.0.0.1"
    if ":" in host:
        host = f"[{host}]"
    return f"http://{host}:{port}"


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
    (:class:`~smr_viz.app.guard.OriginPolicy`). At most ``max_clients`` tabs are served at once (None:
    no limit); a later one is told the server is full (:mod:`smr_viz.app.admission`). A worker process of
    :mod:`smr_viz.app.workers` passes the listening socket it shares (``sock``) and its ``gate`` (which
    counts the clients of all the workers) instead.
    ``lessons``: the Lessons tab's lessons (None: the bundled ones, :func:`smr_viz.lessons.load_lessons`, read
    here once). ``lecturer``: a token (:func:`smr_viz.app.classroom.new_token`) for lecturer mode: one robot
    for everybody, steered only by the tabs that signed in at :attr:`lecturer_url`
    (:mod:`smr_viz.app.classroom`; ``shared`` is then implied).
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
        max_clients: int | None = None,
        sock: socket.socket | None = None,
        gate: Gate | None = None,
        lessons: Sequence[Lesson] | None = None,
        lecturer: str | None = None,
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
        # the lessons offered in the Lessons tab: read once here (smr_viz.lessons); a client picks one by name
        self.lessons: tuple[Lesson, ...] = tuple(load_lessons() if lessons is None else lessons)
        # lecturer mode (smr_viz.app.classroom): one robot, steered by the tabs that signed in with this token
        self.lecturer = LecturerKey(lecturer) if lecturer is not None else None
        self.classroom: Classroom | None = None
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
        self.sock = sock
        self.gate = gate if gate is not None else Gate(max_clients)
        self._lock = threading.Lock()
        self._tasks: set[asyncio.Future[Any]] = set()
        self._wakes = WakeBatch()  # the clients' frames of one pass of the stepping thread: one wake-up

    @property
    def port(self) -> int:
        if self.server is None:
            raise RuntimeError("the app is not running")
        return self.server.get_port()

    @property
    def url(self) -> str:
        return url_for(self.host, self.port)

    @property
    def lecturer_url(self) -> str | None:
        """The lecturer's sign-in address in lecturer mode (None otherwise): print it on the console only."""
        return None if self.lecturer is None else self.lecturer.sign_in(self.url)

    def start(self) -> None:
        # Serve at once: the robots run on the interpreted kernels until the compiled ones are loaded (compiled
        # in a background process on a cold cache); each switches at a step boundary (smr_viz.app.backends).
        LIVE.start()
        self.gate.open()  # before viser serves: a place taken from here on is counted
        try:
            respond = self.lecturer.respond if self.lecturer is not None else None
            with origin_check(self.origins, sock=self.sock, gate=self.gate, respond=respond) as checked:
                server = viser.ViserServer(host=self.host, port=self.requested_port, verbose=False)
        except BaseException:
            self.gate.close()
            LIVE.stop()
            raise
        if not checked:  # the block wraps only this server's start: a port recorded means the check is in place
            self.gate.close()
            server.stop()
            LIVE.stop()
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
        if self.lecturer is not None:
            self.classroom = Classroom(
                server, self.scenario, self.lecturer, presets=self.scenarios, lessons=self.lessons,
                sweeps=self.sweeps, refused=refused, wakes=self._wakes, fps=self.fps, plot_hz=self.plot_hz,
            )  # fmt: skip
            self.classroom.start()
            return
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
                clients=lambda: list(server.get_clients().values()),
                lessons=self.lessons,
            )
            self.shared_session.start()
            return

        @server.on_client_connect
        async def _(client: viser.ClientHandle) -> None:
            def notify(title: str, body: str) -> None:
                client.add_notification(title, body, color="red", auto_close_seconds=20.0)

            guard = GuiGuard(client.gui, refused)
            session = Session(
                client.scene, client.gui, self.scenario, notify, atomic=self._wakes.atomic(client), fps=self.fps,
                plot_hz=self.plot_hz, presets=self.scenarios, guard=guard, sweeps=self.sweeps,
                clients=lambda: (client,), lessons=self.lessons,
            )  # fmt: skip
            with self._lock:
                self.sessions[client.client_id] = session
            session.start()
            # Was this browser's robot on a process that died? Does it remember settings? (Asked once the
            # callback has returned: viser sends a client nothing before.)
            asyncio.get_running_loop().call_soon(self._follow, client, notify)
            asyncio.get_running_loop().call_soon(self._keep, session.takehome.offer_remembered(client))

        @server.on_client_disconnect
        async def _(client: viser.ClientHandle) -> None:
            with self._lock:
                session = self.sessions.pop(client.client_id, None)
            if session is not None:
                session.detach()  # stop drawing into the gone client now; join the loop off the event loop
                await asyncio.to_thread(session.close)

    def _follow(self, client: viser.ClientHandle, notify: Callable[[str, str], None]) -> None:
        """Tell the client if its browser's robot was on a process that died (:mod:`smr_viz.app.tabs`)."""
        self._keep(tabs.follow(client, notify))

    def _keep(self, work: Coroutine[Any, Any, Any]) -> None:
        """Run ``work`` on the event loop, kept referenced until it is done."""
        task = asyncio.ensure_future(work)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    def stop(self) -> None:
        self.gate.close()
        with self._lock:
            sessions = list(self.sessions.values())
            self.sessions.clear()
        if self.shared_session is not None:
            sessions.append(self.shared_session)
            self.shared_session = None
        for s in sessions:
            s.close()
        if self.classroom is not None:
            self.classroom.close()
            self.classroom = None
        if self.server is not None:
            self.server.stop()
            self.server = None
            LIVE.stop()
