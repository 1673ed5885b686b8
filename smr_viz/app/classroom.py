"""Lecturer mode (``server.py --lecturer``): one robot for the class; the lecturer steers it, everybody else watches.

**Who the lecturer is.** The server makes a random token when it starts (:func:`new_token`, 128 bits) and
prints a sign-in address, ``http://HOST:PORT/?lecturer=TOKEN``, on its console only. Opening it answers with
a redirect to the plain address and a cookie holding the token (``HttpOnly``, ``SameSite=Strict``), so the
token leaves the address bar before the page is shown on a projector, and every tab of that browser, and
its reconnections, are the lecturer's. A websocket is the lecturer's if its handshake carries the cookie
with the token (compared in constant time); every other one is a student's. Not "the first client": a
student who connects first, or the lecturer's own tab reconnecting after a network blip, would get or lose
the robot by accident. A stranger's raw websocket can send any cookie it likes but not the token, which is
never sent to anybody; a page of another origin cannot open a websocket to the app (the Origin check,
:mod:`smr_viz.app.guard`) and the browser does not attach a ``SameSite=Strict`` cookie to its requests.

**What each sees.** The robot lives in ``server.scene`` (one robot, drawn for every tab) with one
:class:`~smr_viz.app.loop.SimLoop`. A lecturer's tab (:class:`Desk`) gets the whole panel in its own
``client.gui``: every control, the analyses, the sweep map and the Lessons tab, all posting to the one
loop. A student's tab (:class:`Seat`) gets, in its own ``client.gui``, the status line, the settings in
force as read-only (disabled) inputs (the balance and posture gains and the torque limit; the robot's
parameters, the initial conditions and the analyses stay hidden), the lesson the lecturer chose with
its live "watch" line, and the charts. Nothing a student's tab shows can steer: a value a student sends
through a raw websocket for one of its inputs is refused and put back by the GUI guard; the lecturer's
inputs live in the lecturer's ``client.gui`` and do not exist for a student's connection; a student's drag
of the goal gizmo (the one shared handle) is refused and the gizmo put back on the goal in force.

One process only: with ``--workers`` each process would run a robot of its own, so the combination is
refused by ``server.py``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import hmac
import http
import math
import re
import secrets
import threading
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from typing import Any
from urllib.parse import parse_qs

from ..designsweep.heatmap import SweepResult
from ..lessons import Lesson
from ..params import Gains
from ..scenarios import Scenario
from .camera import CameraDirector
from .controls import RecordControls, from_client
from .frames import ViewData
from .guard import GuiGuard
from .lessons_tab import CHARTS, LessonsTab
from .loop import Command, Frame, SimLoop
from .panel import MAIN_WIDTH, SIDE_WIDTH, Panel, _budget_text, _status_text
from .plots import Plots
from .scene import RobotScene
from .sweep_view import SweepView
from .wakes import WakeBatch

__all__ = [
    "LecturerKey",
    "Classroom",
    "Desk",
    "Seat",
    "new_token",
    "request_headers",
    "STUDENT_NOTE",
    "LECTURER_NOTE",
    "SEAT_GAINS",
    "COOKIE_PREFIX",
]

COOKIE_PREFIX = "smr-viz-lecturer-"
_TOKEN = re.compile(r"^[A-Za-z0-9_-]{16,128}$")
STATUS_EVERY = 6  # frames per status refresh, as a Session's
STATUS_MAX_GAP = 0.25
SEAT_GAINS = ("sigma", "k_c", "k_d", "kappa")  # what a student's tab shows of the gains (read-only)
STUDENT_NOTE = (
    "**You are watching the lecturer's robot.** The lecturer steers it and chooses the lesson; the values in "
    "force show below (read-only), the charts in the Plots panel (on the left; below on a phone)."
)
LECTURER_NOTE = "**Lecturer:** you steer this robot; every other tab watches it and the lesson you choose."


def new_token() -> str:
    """A fresh lecturer token (128 random bits, URL-safe)."""
    return secrets.token_urlsafe(16)


class LecturerKey:
    """The lecturer's token: the sign-in redirect that sets its cookie, and the check of a websocket's cookie."""

    def __init__(self, token: str) -> None:
        if not isinstance(token, str) or not _TOKEN.match(token):
            raise ValueError("a lecturer token is 16 to 128 characters of A-Z a-z 0-9 _ -")
        self.token = token
        # named after the token: two servers on one host (cookies ignore the port) keep theirs apart
        self.cookie = COOKIE_PREFIX + hashlib.sha256(token.encode()).hexdigest()[:12]

    def sign_in(self, url: str) -> str:
        """The lecturer's address on a server reached at ``url``."""
        return f"{url}/?lecturer={self.token}"

    def respond(self, connection: Any, request: Any) -> Any:
        """A websockets ``process_request`` step: ``GET /?lecturer=...`` is answered with a redirect to the page
        without the query (with the cookie if the token is right); every other request goes on (None)."""
        if request.headers.get("Upgrade", "").lower() == "websocket":
            return None
        _path, _, query = request.path.partition("?")
        given = parse_qs(query, max_num_fields=20).get("lecturer")
        if not given:
            return None
        response = connection.respond(http.HTTPStatus.SEE_OTHER, "See Other\n")
        response.headers["Location"] = "./"
        response.headers["Cache-Control"] = "no-store"
        response.headers["Referrer-Policy"] = "no-referrer"
        if hmac.compare_digest(given[0].encode(), self.token.encode()):
            response.headers["Set-Cookie"] = f"{self.cookie}={self.token}; Path=/; HttpOnly; SameSite=Strict"
        return response

    def admits(self, headers: Any) -> bool:
        """Whether request headers carry this token's cookie."""
        try:
            values = headers.get_all("Cookie")
        except AttributeError:
            value = headers.get("Cookie") if headers is not None else None
            values = [value] if value else []
        for text in values[:8]:
            for part in str(text)[:8192].split(";"):
                name, sep, value = part.strip().partition("=")
                if sep and name == self.cookie and hmac.compare_digest(value.encode(), self.token.encode()):
                    return True
        return False


def request_headers(client: Any) -> Any:
    """The headers of the websocket handshake of a viser client (None if this viser keeps them elsewhere)."""
    try:
        return client._viser_server._websock_server._live_connections[client.client_id].request.headers
    except (AttributeError, KeyError):
        return None


class _GatedGoal:
    """The shared goal gizmo as a lecturer's panel sees it: its callbacks run only for the lecturer's changes."""

    def __init__(self, handle: Any, steers: Callable[[int | None], bool], active: Callable[[], bool]) -> None:
        object.__setattr__(self, "_handle", handle)
        object.__setattr__(self, "_steers", steers)
        object.__setattr__(self, "_active", active)

    def on_update(self, fn: Callable[[Any], Any]) -> Any:
        steers, active = self._steers, self._active

        async def gated(event: Any) -> None:  # (viser keeps it after the tab is gone: then it does nothing)
            if active() and steers(getattr(event, "client_id", None)):
                out = fn(event)
                if hasattr(out, "__await__"):
                    await out

        return self._handle.on_update(gated)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._handle, name)

    def __setattr__(self, name: str, value: Any) -> None:
        setattr(self._handle, name, value)


class _DeskScene:
    """The shared RobotScene as a lecturer's panel uses it (the goal gizmo gated)."""

    def __init__(self, scene: RobotScene, steers: Callable[[int | None], bool], active: Callable[[], bool]) -> None:
        self._scene = scene
        self.goal_handle = _GatedGoal(scene.goal_handle, steers, active)

    def set_goal_pose(self, psi: float, x: float, y: float, *, force: bool = False) -> None:
        self._scene.set_goal_pose(psi, x, y, force=force)


class _CatchUp:
    """What the charts were last sent, field by field: a tab that joins later gets it with its first refresh (a
    frame's views carry only what changed since the previous refresh, e.g. the axes only when a range changes)."""

    def __init__(self) -> None:
        self.charts: dict[str, Any] = {}
        self.axes: dict[str, Any] = {}
        self.readouts: dict[str, str] = {}
        self.xy: Any = None
        self.xy_ranges: Any = None

    def add(self, views: ViewData) -> ViewData:
        """Keep what ``views`` sent; returns ``views`` with everything sent so far (for a tab that joins now)."""
        self.charts.update(views.charts or {})
        self.axes.update(views.axes or {})
        self.readouts.update(views.readouts or {})
        self.xy = views.xy if views.xy is not None else self.xy
        self.xy_ranges = views.xy_ranges if views.xy_ranges is not None else self.xy_ranges
        return dataclasses.replace(
            views, charts=dict(self.charts) or None, axes=dict(self.axes) or None, readouts=dict(self.readouts) or None,
            xy=self.xy, xy_ranges=self.xy_ranges,
        )  # fmt: skip


def _values_key(frame: Frame) -> tuple[object, ...]:
    return (frame.scenario, frame.gains, frame.config, frame.goal, frame.next_robot, frame.next_initial)


class Desk:
    """A lecturer's tab: the whole panel and the Lessons tab in its ``client.gui``, steering the class's robot."""

    def __init__(self, room: Classroom, client: Any) -> None:
        self.client = client
        self.fresh = True  # not drawn into yet
        self._room = room
        self._closed = False
        gui = client.gui
        self.guard = GuiGuard(gui, room.refused)
        frame = room.loop.frame()
        scn = room.loop.scenario
        self.panel = Panel(
            gui, self.post, scn, _DeskScene(room.scene, room.steers, lambda: not self._closed), presets=room.presets,  # type: ignore[arg-type]
            guard=self.guard, camera=room.camera,
        )  # fmt: skip
        with self.panel.add_view_tab("Sweep map", "grid-dots"):
            self.sweep_view = SweepView(gui, room.sweeps, self.guard)
        with self.panel.add_view_tab("Lessons", "school"):
            self.lessons = LessonsTab(
                gui, room.lessons, self.panel.plots, panel=self.panel, post=self.post, guard=self.guard,
                on_change=room.lesson_changed,
            )  # fmt: skip
        self.note = gui.add_markdown(LECTURER_NOTE, order=_before(self.panel.gui_status))
        self.panel.resync(frame)  # the values in force (another lecturer tab may have changed them)
        if room.lesson is not None:
            self.lessons.follow(room.lesson, room.revealed)
        self._known = _values_key(frame)

    def post(self, command: Command) -> None:
        self._room.steering = self
        self._room.loop.post(command)

    def render(self, frame: Frame, status: bool) -> None:
        if frame.refused:
            self.panel.resync(frame)
        if status:
            key = _values_key(frame)
            if key != self._known:
                # changed by another lecturer tab: show them here (this tab's own inputs already show its changes,
                # and writing them back while a slider is dragged would pull it back)
                if self._room.steering is not self and not frame.refused:
                    self.panel.resync(frame)
                self._known = key
        if frame.views is not None:
            self.panel.plots.update(frame.views)
            self.panel.analysis.update(frame)
            self.lessons.update(frame)
        if status:
            self.panel.show(frame)
            self.sweep_view.show(frame)

    def close(self) -> None:
        self._closed = True
        self.sweep_view.close()
        self.panel.analysis.close()


def _before(handle: Any) -> float | None:
    order = getattr(handle, "order", None)
    return float(order) - 0.5 if isinstance(order, (int, float)) and math.isfinite(order) else None


class Seat:
    """A student's tab: the status line, the settings in force (read-only), the lesson and the charts."""

    def __init__(self, room: Classroom, client: Any) -> None:
        self.client = client
        self.fresh = True  # not drawn into yet
        gui = client.gui
        self.guard = GuiGuard(gui, room.refused)
        frame = room.loop.frame()
        self.gui_status = gui.add_markdown("starting ...")
        gui.add_markdown(STUDENT_NOTE)
        self.plot_panel = gui.add_panel()
        with self.plot_panel.add_tab("Plots", "chart-line"):
            self.plots = Plots(gui)
        with self.plot_panel.add_tab("Energy", "chart-dots"):
            self.plots.add_lyapunov(gui)
        with gui.add_folder("Lesson"):
            self.lessons = LessonsTab(
                gui, room.lessons, self.plots, places={CHARTS["lyapunov"][2]: "Energy tab, Lyapunov chart"}
            )
        with gui.add_folder("Settings in force (the lecturer's)"):
            self.gains = RecordControls(Gains, "gains", Gains)
            self.gains.add(gui, frame.gains, SEAT_GAINS, widget="number")  # (a disabled slider keeps its box live)
            self.gui_config = gui.add_markdown(" ")
        for handle in self.gains.gui.values():
            handle.disabled = True
        for handle, check in self.gains.checks():
            self.guard.check(handle, check)  # disabled: the guard refuses every value and puts back the one in force
        self.plot_panel.dock_left()
        self.plot_panel.set_width(SIDE_WIDTH)
        main = getattr(gui, "main_panel", None)
        if main is not None:
            main.dock_right()
            main.set_width(MAIN_WIDTH)
        self._shown: tuple[object, ...] | None = None
        self._status = ""
        if room.lesson is not None:
            self.lessons.follow(room.lesson, room.revealed)
        self._show_values(frame)

    def _show_values(self, frame: Frame) -> None:
        key = (frame.gains, frame.config)
        if key == self._shown:
            return
        self._shown = key
        self.gains.show(frame.gains)
        cfg = frame.config
        bound = "none" if cfg.u_max is None else f"{cfg.u_max:g} N m ({cfg.saturation})"
        self.gui_config.content = (
            f"controller **{cfg.controller}**, posture sign **{cfg.posture_sign}**, torque limit **{bound}**"
        )

    def render(self, frame: Frame, status: bool) -> None:
        if frame.views is not None:
            self.plots.update(frame.views)
            self.lessons.update(frame)
        if status:
            text = f"{_status_text(frame)}  \n{_budget_text(frame)}"
            if text != self._status:
                self._status = text
                self.gui_status.content = text
            self._show_values(frame)

    def close(self) -> None:
        return None


class Classroom:
    """One robot for every client of ``server``; the clients ``key`` admits steer it (:class:`Desk`), the others
    watch (:class:`Seat`). ``refused(client_id, title, body)`` tells a client why a value was refused."""

    def __init__(
        self,
        server: Any,
        scenario: Scenario,
        key: LecturerKey,
        *,
        presets: Mapping[str, Scenario],
        lessons: Sequence[Lesson] = (),
        sweeps: Mapping[str, SweepResult] | None = None,
        refused: Callable[[int, str, str], None],
        wakes: WakeBatch | None = None,
        fps: float = 60.0,
        plot_hz: float = 10.0,
        headers: Callable[[Any], Any] = request_headers,
    ) -> None:
        if headers is request_headers and not isinstance(
            getattr(getattr(server, "_websock_server", None), "_live_connections", None), dict
        ):
            raise RuntimeError(
                "this viser does not keep its clients' websocket handshakes as viser 1.1 does, so the lecturer "
                "cannot be told from a student (smr_viz.app.classroom); refusing lecturer mode"
            )
        self._server = server
        self.key = key
        self.presets = dict(presets)
        self.lessons = tuple(lessons)
        self.sweeps = dict(sweeps or {})
        self.refused = refused
        self._wakes = wakes if wakes is not None else WakeBatch()
        self._headers = headers
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self._count = 0
        self._status_at = -math.inf
        self.desks: dict[int, Desk] = {}
        self.seats: dict[int, Seat] = {}
        self._blocks: dict[int, Callable[[], Any]] = {}
        self.lesson: Lesson | None = None
        self.revealed = False
        self.steering: Desk | None = None  # the lecturer's tab that posted the latest command
        self._catch_up = _CatchUp()
        self.scene = RobotScene(server.scene, scenario.robot, atomic=server.atomic)
        self.camera = CameraDirector(lambda: list(server.get_clients().values()), scenario.robot)
        self.loop = SimLoop(scenario, render=self._render, fps=fps, plot_hz=plot_hz)
        self.scene.goal_handle.on_update(from_client(self._goal_moved))
        server.on_client_connect(self._connect)
        server.on_client_disconnect(self._disconnect)

    # ---- who steers ---------------------------------------------------------------------------------------
    def steers(self, client_id: int | None) -> bool:
        """Whether the client ``client_id`` is a lecturer's tab."""
        with self._lock:
            return client_id is not None and client_id in self.desks

    async def _goal_moved(self, event: Any) -> None:
        """A student dragged the goal gizmo: refused, and the gizmo put back on the goal in force."""
        if self.steers(event.client_id):
            return
        goal = self.loop.frame().goal
        self.scene.set_goal_pose(goal.psi, goal.x, goal.y, force=True)
        self.refused(
            event.client_id, "Value not accepted", "the goal: only the lecturer steers the robot in this class"
        )

    # ---- clients -------------------------------------------------------------------------------------------
    async def _connect(self, client: Any) -> None:
        lecturer = self.key.admits(self._headers(client))
        view: Desk | Seat = Desk(self, client) if lecturer else Seat(self, client)
        block = self._wakes.atomic(client)
        with self._lock:
            (self.desks if lecturer else self.seats)[client.client_id] = view  # type: ignore[index]
            self._blocks[client.client_id] = block

    async def _disconnect(self, client: Any) -> None:
        with self._lock:
            view = self.desks.pop(client.client_id, None) or self.seats.pop(client.client_id, None)
            self._blocks.pop(client.client_id, None)
            if self.steering is view:
                self.steering = None
        if view is not None:
            view.close()

    def lesson_changed(self, lesson: Lesson | None, revealed: bool) -> None:
        """A lecturer chose a lesson or pressed "show me": every other tab shows the same."""
        self.lesson, self.revealed = lesson, revealed
        with self._lock:
            desks, seats = list(self.desks.values()), list(self.seats.values())
        for desk in desks:
            desk.lessons.follow(lesson, revealed)
        for seat in seats:
            seat.lessons.follow(lesson, revealed)

    # ---- frames ----------------------------------------------------------------------------------------------
    def _render(self, frame: Frame) -> None:
        if self._closed.is_set():
            return
        with self._server.atomic():
            self.scene.update(frame)
            self.camera.update(frame)
        now = time.monotonic()
        status = self._count % STATUS_EVERY == 0 or bool(frame.events) or now - self._status_at >= STATUS_MAX_GAP
        if status:
            self._status_at = now
        caught_up = None
        if frame.views is not None:
            caught_up = dataclasses.replace(frame, views=self._catch_up.add(frame.views))
        with self._lock:
            views: list[tuple[Desk | Seat, Callable[[], Any]]] = [
                (v, self._blocks[cid]) for cid, v in (*self.desks.items(), *self.seats.items()) if cid in self._blocks
            ]
        for view, block in views:
            try:
                with block():
                    if view.fresh and caught_up is not None:  # its charts get what the others were sent before
                        view.fresh = False
                        view.render(caught_up, status)
                    else:
                        view.render(frame, status)
            except Exception:  # one tab's view failed: report it, keep the class's robot and the other tabs going
                traceback.print_exc()
        self._count += 1
        if frame.events:
            for client in list(self._server.get_clients().values()):
                for title, body in frame.events:
                    client.add_notification(title, body, color="red", auto_close_seconds=20.0)

    @property
    def count(self) -> int:
        """Frames rendered so far."""
        return self._count

    def start(self) -> None:
        self.loop.start()

    def close(self) -> None:
        self._closed.set()
        with self._lock:
            views = [*self.desks.values(), *self.seats.values()]
            self.desks.clear()
            self.seats.clear()
            self._blocks.clear()
        for view in views:
            view.close()
        self.loop.stop()
