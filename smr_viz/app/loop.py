"""One simulation loop per robot: it owns the simulator and reads a mailbox.

GUI callbacks never touch the simulator. They :meth:`SimLoop.post` small command
objects; at each of its iterations the loop drains the mailbox at a step boundary,
advances the simulator in real time (fixed physics step, wall-clock pacing times the
chosen speed) and hands an immutable :class:`Frame` to its ``render`` callback. The
iterations of all running loops are run in turn by one shared stepping thread
(:class:`_Ticker`), each loop at its own pace. If the
machine cannot keep up, the loop drops the backlog (the simulation slows down and
the achieved real-time factor in the frame says so: simulated time over wall time of
the last :data:`RTF_WINDOW` s); it never blocks the server. Nothing waits without
bound: a loop's mailbox holds at most :data:`MAILBOX_SIZE` commands (the rest are
refused, and the views show the values in force again).

This module does not import viser: the loop can be driven and tested headless.
"""

from __future__ import annotations

import math
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any, Generic, Literal, TypeVar

import numpy as np

from ..analysis import stable_sigma_interval
from ..kernels.backend import Backend
from ..kernels.record import KernelParams
from ..model import Posture, State
from ..params import Gains, RobotParams, SimConfig, sigma_interval_eq17
from ..portraits import Verdict, balance_verdict
from ..scenarios import Scenario
from ..simulator import Simulator, inputs_at, posture_error
from ..trace import Trace
from .backends import LIVE
from .frames import ViewData, ViewPreparer, ViewSettings
from .rival import ClearPrevious, CompareCommand, CompareFrame, Comparisons, EndDuel, KeepPrevious, StartDuel
from .timeline import (
    TIMELINE_COMMANDS,
    BackToLive,
    Branch,
    ForgetGhost,
    HoldReplay,
    Play,
    ReplayViews,
    Scrub,
    Timeline,
    TimelineCommand,
    TimelineState,
    decorate,
    history_capacity,
)

__all__ = [
    "Frame",
    "SimLoop",
    "SetGains",
    "SetConfig",
    "SetGoal",
    "SetRobot",
    "SetInitial",
    "Change",
    "SetPaused",
    "Step",
    "Reset",
    "SetSpeed",
    "Kick",
    "LoadScenario",
    "SetView",
    "Snapshot",
    "RunSnapshot",
    "live_simulator",
    "RECORD_EVERY",
    "SPEED_RANGE",
    "MAILBOX_SIZE",
    "RTF_WINDOW",
    "CATCH_UP",
    "defer_to_pass_end",
]

SPEED_RANGE = (0.1, 10.0)  # simulated seconds per wall-clock second
MAILBOX_SIZE = 256  # commands waiting for one loop; more are refused until it has drained them
RTF_WINDOW = 1.0  # s of wall time the real-time factor of a frame is measured over
# s of wall time an iteration makes up for at most: a busy machine that runs the loop at 4-10 frames per
# second still keeps its robots in real time (the steps are cheap next to drawing a frame); after a
# longer stall the run slows down instead of jumping ahead
CATCH_UP = 0.25
RECORD_EVERY = 10  # physics steps per recorded row of a live run (10 ms at the default dt)


# ---- commands (the mailbox's vocabulary) ------------------------------------------------
@dataclass(frozen=True)
class SetGains:
    gains: Gains


@dataclass(frozen=True)
class SetConfig:
    config: SimConfig


@dataclass(frozen=True)
class SetGoal:
    goal: Posture


@dataclass(frozen=True)
class SetRobot:
    """New robot parameters; they take effect at the next reset."""

    robot: RobotParams


@dataclass(frozen=True)
class SetInitial:
    """New initial conditions; they take effect at the next reset."""

    initial: State


Group = Literal["gains", "config", "goal", "robot", "initial"]


@dataclass(frozen=True)
class Change:
    """New values for some fields of one group, the others kept as they are in force: what a control posts.

    ``fields`` are (name, value) pairs of the group's dataclass (``Gains``, ``SimConfig``, ``Posture``,
    ``RobotParams``, ``State``). Robot parameters and initial conditions change the pending values (they
    take effect at the next reset). A change the core refuses leaves every value as it was.
    """

    group: Group
    fields: tuple[tuple[str, Any], ...]


@dataclass(frozen=True)
class SetPaused:
    paused: bool


@dataclass(frozen=True)
class Step:
    """Advance ``steps`` physics steps (meant for a paused run)."""

    steps: int


@dataclass(frozen=True)
class Reset:
    """Back to the initial state (with pending robot parameters and initial conditions)."""


def _number(value: object) -> float | None:
    """``value`` as a float if it is a finite int or float (not a bool), else None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        v = float(value)
    except OverflowError:
        return None
    return v if math.isfinite(v) else None


@dataclass(frozen=True)
class SetSpeed:
    """Simulated seconds per wall-clock second, in :data:`SPEED_RANGE`."""

    speed: float

    def __post_init__(self) -> None:
        lo, hi = SPEED_RANGE
        v = _number(self.speed)
        if v is None or not lo <= v <= hi:
            raise ValueError(f"speed = {self.speed!r:.40} is not allowed; choose a factor in [{lo:g}, {hi:g}]")
        object.__setattr__(self, "speed", v)


@dataclass(frozen=True)
class Kick:
    """A push: add ``theta_dot`` rad/s to the pitch rate (a finite number)."""

    theta_dot: float

    def __post_init__(self) -> None:
        v = _number(self.theta_dot)
        if v is None:
            raise ValueError(f"push = {self.theta_dot!r:.40} is not allowed; the push is a finite number of rad/s")
        object.__setattr__(self, "theta_dot", v)


@dataclass(frozen=True)
class LoadScenario:
    scenario: Scenario


@dataclass(frozen=True)
class SetView:
    """What the views show (markers, their interval, the trail): the loop prepares their data so."""

    settings: ViewSettings


@dataclass(frozen=True)
class RunSnapshot:
    """The run as it stood at a step boundary (what a download is made from; :class:`Snapshot`).

    ``scenario``: the settings in force and the pushes since the reset (:meth:`Scenario.from_simulator`), its
    duration extended to the whole seconds the run has gone past it, so that ``smr-viz simulate`` replays the
    whole run; None, with ``error`` saying why, if they make no scenario (e.g. more pushes than a file holds).
    ``trace``: the recorded rows (the last :data:`~smr_viz.app.frames.HISTORY_WINDOW` s of the run, one every
    ``record_every`` steps and one at each push). ``changed_at``: the first time a setting changed during the
    run (None: none did), and ``dt_waits``: a new dt waits for the reset; either way the file replays the
    run from the start with the settings now in force, which is not the run recorded. ``pending``: what waits
    for the reset (robot parameters, initial conditions; not in the file, which has those in force).
    """

    scenario: Scenario | None
    error: str
    trace: Trace
    t: float
    dt: float
    status: str
    record_every: int
    robot: RobotParams
    goal: Posture
    changed_at: float | None
    dt_waits: bool
    pending: tuple[str, ...]

    @property
    def exact(self) -> bool:
        """Whether the scenario replays the recorded run bit for bit."""
        return self.scenario is not None and self.changed_at is None and not self.dt_waits


@dataclass(frozen=True)
class Snapshot:
    """Ask for the run as it stands: at the next step boundary ``reply`` gets a :class:`RunSnapshot` (copies)."""

    reply: Future[RunSnapshot]


Command = (
    SetGains
    | SetConfig
    | SetGoal
    | SetRobot
    | SetInitial
    | Change
    | SetPaused
    | Step
    | Reset
    | SetSpeed
    | Kick
    | LoadScenario
    | SetView
    | Snapshot
    | TimelineCommand
    | CompareCommand
)


# ---- what the loop publishes ----------------------------------------------------------------
_T = TypeVar("_T")


class _lazy(Generic[_T]):
    """A property computed when first read and then kept in the instance's ``__dict__``.

    Like ``functools.cached_property`` without its lock (in Python 3.11 one lock per property shared by
    every instance: all the robots' loop threads queued on it). Two threads reading a fresh value at
    once may both compute it; they get equal values.
    """

    def __init__(self, func: Callable[[Any], _T]) -> None:
        self.func = func
        self.name = func.__name__
        self.__doc__ = func.__doc__

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, instance: Any, owner: type | None = None) -> _T:
        if instance is None:
            return self  # type: ignore[return-value]
        try:
            return instance.__dict__[self.name]
        except KeyError:
            value = instance.__dict__[self.name] = self.func(instance)
            return value


@dataclass(frozen=True)
class Frame:
    """A snapshot of one robot for the scene, the plots and the status line.

    ``status``: running / paused / converged / fallen / diverged / error.
    ``epoch`` changes whenever the run restarts (reset or scenario), so a view can
    drop its trail and ghosts. ``next_robot`` and ``next_initial`` are what the next reset
    uses (the pending values, else those in force). ``refused`` lists the commands the
    simulator did not accept since the last frame (the values in force were kept): a view
    shows the values in force again. ``trace`` is the recent history (the seconds the views
    need: ViewSettings.history) and ``views`` what the scene and the plots send from it
    (:mod:`smr_viz.app.frames`); both are set only on frames meant to refresh the plots.
    The readouts (``inputs``, ``u_s``, ``error``, ``eq17``) are computed from the frame's
    own state and packed parameters when first read: the scene reads only the pose at
    60 Hz, the status line reads them at a few Hz. ``stable`` (the interval of sigma with
    an asymptotically stable upright) is computed off the stepping thread
    (:class:`_Analyses`): ``stable_status`` is ``ready``, ``computing`` or ``failed``
    (``stable_error`` says why), and so is ``verdict``: whether the upright is asymptotically stable,
    stable but not asymptotically, or unstable for the gains in force. ``substep_note`` says how many RK4 substeps a step takes and why
    when the closed loop is stiff for dt ('' otherwise); ``layer_note`` why the saturation-aware layer, when it
    runs, is outside the region where its reaching the goal holds and was measured ('' inside it;
    :attr:`smr_viz.simulator.Simulator.layer_note`). ``backend`` is the kernels the simulator ran
    on (the readouts use them too); ``kernels_note`` says why when they are not the compiled ones
    ('' otherwise; :mod:`smr_viz.app.backends`).
    """

    t: float
    state: np.ndarray
    params: KernelParams
    status: str
    message: str
    paused: bool
    speed: float
    rtf: float
    robot: RobotParams
    gains: Gains
    config: SimConfig
    goal: Posture
    next_robot: RobotParams
    next_initial: State
    pending: tuple[str, ...]
    epoch: int
    scenario: str
    substep_note: str = ""
    layer_note: str = ""
    stable: tuple[float, float] | None = None
    stable_status: str = "computing"
    stable_error: str = ""
    verdict: Verdict | None = None
    trace: Trace | None = None
    views: ViewData | None = None
    events: tuple[tuple[str, str], ...] = field(default=())
    refused: tuple[Command, ...] = field(default=())
    backend: Backend | None = None
    kernels_note: str = ""
    timeline: TimelineState | None = None
    compare: CompareFrame | None = None  # a duel's robot B and the previous run (smr_viz.app.rival)

    @_lazy
    def finite(self) -> bool:
        return all(map(math.isfinite, self.state.tolist()))  # plain floats, not a numpy reduction

    @_lazy
    def _inputs(self) -> tuple[float, float, float]:
        return inputs_at(self.state, self.params, self.backend) if self.finite else (math.nan, math.nan, math.nan)

    @property
    def inputs(self) -> tuple[float, float]:
        """(u1, u2) the controller applies at this state."""
        return self._inputs[:2]

    @property
    def u_s(self) -> float:
        """The balance input u_s of eq. 19 at this state."""
        return self._inputs[2]

    @_lazy
    def error(self) -> tuple[float, float]:
        """(distance, |heading error|) to the goal."""
        return posture_error(self.state, self.goal) if self.finite else (math.nan, math.nan)

    @_lazy
    def eq17(self) -> tuple[float, float]:
        return sigma_interval_eq17(self.robot)

    @property
    def sigma_stable(self) -> bool:
        """Whether sigma is known to lie in the interval with an asymptotically stable upright."""
        iv = self.stable
        return self.stable_status == "ready" and iv is not None and iv[0] < self.gains.sigma < iv[1]


Render = Callable[[Frame], None]

Stability = tuple[str, "tuple[float, float] | None", str, "Verdict | None"]  # (status, interval, error, verdict)


class _Analyses:
    """The stable-sigma intervals of (robot, gains), computed in a worker thread, never in the stepping one.

    ``stable_sigma_interval`` takes 20-100 ms on an idle machine and seconds on a busy one; computed in
    the shared stepping thread on every gain change, one client dragging sigma stalled every robot. A
    loop asks with :meth:`lookup` when it builds a frame and gets ``computing`` until the result is in;
    each loop has at most one request waiting (a newer one supersedes it: a drag asks for the last
    position, not each one it passed). Results are cached per (robot, gains) for the whole process
    (the default gains are shared by every new tab). The worker exits when idle.
    """

    def __init__(self, size: int = 256) -> None:
        self._size = size
        self._cond = threading.Condition()
        self._results: dict[tuple[RobotParams, Gains], Stability] = {}
        self._wanted: dict[object, tuple[RobotParams, Gains]] = {}  # owner -> its newest request, oldest first
        self._thread: threading.Thread | None = None
        self.computed = 0  # analyses run so far (tests, diagnostics)

    def lookup(self, owner: object, robot: RobotParams, gains: Gains) -> Stability:
        key = (robot, gains)
        with self._cond:
            hit = self._results.get(key)
            if hit is not None:
                if self._wanted.get(owner) == key:
                    del self._wanted[owner]
                return hit
            if self._wanted.get(owner) != key:
                self._wanted.pop(owner, None)  # superseded
                self._wanted[owner] = key
                if self._thread is None:
                    self._thread = threading.Thread(target=self._run, name="sim-analyses", daemon=True)
                    self._thread.start()
                self._cond.notify()
        return ("computing", None, "", None)

    def forget(self, owner: object) -> None:
        with self._cond:
            self._wanted.pop(owner, None)

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._wanted:
                    if not self._cond.wait(timeout=2.0) and not self._wanted:
                        self._thread = None
                        return
                owner = next(iter(self._wanted))
                key = self._wanted.pop(owner)
                if key in self._results:
                    continue
            try:
                result: Stability = ("ready", stable_sigma_interval(*key), "", balance_verdict(*key))
            except Exception as e:  # report it in the readout; the robot runs on
                result = ("failed", None, f"{type(e).__name__}: {e}", None)
            with self._cond:
                if len(self._results) >= self._size:
                    del self._results[next(iter(self._results))]
                self._results[key] = result
                self.computed += 1


_ANALYSES = _Analyses()


class _Ticker:
    """The one thread that steps every running :class:`SimLoop` of the process, each at its own fps.

    One thread per robot (the first design) made 30 robots 30 threads contending for the GIL at
    60 Hz: each wake-up, each GIL-releasing kernel call and each cross-thread wake of viser's event
    loop handed the GIL around, and a thread waiting for it lost up to a switch interval (5 ms).
    Here the robots stay independent (own simulator, mailbox, pacing, real-time factor, error
    handling) but are iterated in turn by one thread, which sleeps until the next loop is due and
    exits when no loop is left.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._loops: list[SimLoop] = []
        self._thread: threading.Thread | None = None
        self._wake = threading.Event()
        self._deferred: list[Callable[[], None]] = []  # run at the end of the pass in progress
        self._epoch = time.perf_counter()

    def aligned(self, t: float, period: float) -> float:
        """The first time >= ``t`` on the grid of ``period`` shared by every loop.

        Loops of one rate fall due together, so one pass iterates them all: the thread wakes once per
        frame, not once per robot, and the views can do once per pass what they would do per robot.
        """
        return self._epoch + math.ceil((t - self._epoch) / period - 1e-9) * period

    def defer(self, fn: Callable[[], None]) -> bool:
        """Run ``fn`` at the end of the current pass over the loops (once, however often it is deferred in
        the pass); False outside a pass.

        Only the stepping thread is ever in a pass; a caller that gets False does its work at once.
        """
        if threading.current_thread() is not self._thread:
            return False
        if fn not in self._deferred:
            self._deferred.append(fn)
        return True

    def _end_pass(self) -> None:
        deferred, self._deferred = self._deferred, []
        for fn in deferred:
            try:
                fn()
            except Exception:  # a view's flush failed: report it, keep stepping the robots
                traceback.print_exc()

    def add(self, loop: SimLoop) -> None:
        with self._lock:
            self._loops.append(loop)
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name="sim-loops", daemon=True)
                self._thread.start()
        self._wake.set()

    def remove(self, loop: SimLoop) -> None:
        with self._lock:
            if loop in self._loops:
                self._loops.remove(loop)
        self._wake.set()

    @property
    def loops(self) -> int:
        """How many loops are running."""
        with self._lock:
            return len(self._loops)

    def _run(self) -> None:
        while True:
            with self._lock:
                loops = list(self._loops)
                if not loops:
                    self._thread = None
                    return
            for loop in loops:
                if loop._next_tick <= time.perf_counter():
                    with loop._busy:
                        if loop._running:  # not stopped since the snapshot
                            loop._iterate()
            self._end_pass()
            due = min(loop._next_tick for loop in loops)
            delay = due - time.perf_counter()
            if delay > 0:
                self._wake.wait(delay)
                self._wake.clear()


_TICKER = _Ticker()


class _Mailbox:
    """The commands posted to one loop: first in, first out, at most ``size`` waiting, all taken at once.

    A loop drains its mailbox at every iteration. A client posting faster than the loop applies commands
    (a flood, or a loop starved of CPU on a busy machine) grew the old unbounded queue without end, and
    a drain that took commands until the queue was empty never ended while they kept coming: every
    robot of the shared stepping thread stalled. Now a post beyond ``size`` is not queued but kept to be
    reported refused (the newest ``size`` of them), and a drain takes only what was there when it began.
    """

    def __init__(self, size: int = MAILBOX_SIZE) -> None:
        self._size = size
        self._lock = threading.Lock()
        self._queue: deque[Command] = deque()
        self._dropped: deque[Command] = deque(maxlen=size)
        self._n_dropped = 0

    def put(self, command: Command) -> None:
        with self._lock:
            if len(self._queue) < self._size:
                self._queue.append(command)
            else:
                self._dropped.append(command)
                self._n_dropped += 1

    def take(self) -> tuple[list[Command], list[Command], int]:
        """(the commands to apply, in order; the newest refused ones; how many were refused) since the last take."""
        with self._lock:
            commands, dropped, n = list(self._queue), list(self._dropped), self._n_dropped
            self._queue.clear()
            self._dropped.clear()
            self._n_dropped = 0
        return commands, dropped, n


class _Achieved:
    """The real-time factor achieved: simulated time advanced over wall time, both summed over the last ``window`` s.

    The old factor was a moving average of per-iteration ratios, which counts an iteration that came 600 ms
    late (a loaded machine; it makes up for at most 4 frame periods) as much as one that came after 1 ms, and
    so showed 0.47 where the robot achieved 0.11 (tests/test_loop.py).
    """

    def __init__(self, window: float = RTF_WINDOW) -> None:
        self._window = window
        self._parts: deque[tuple[float, float]] = deque()  # (wall s, simulated s) of each iteration
        self._wall = self._sim = 0.0

    def add(self, wall: float, advanced: float) -> float:
        """Count one iteration; returns the factor over the window."""
        parts = self._parts
        parts.append((wall, advanced))
        self._wall += wall
        self._sim += advanced
        while len(parts) > 1 and (self._wall - parts[0][0] >= self._window or len(parts) > 4096):
            w, a = parts.popleft()
            self._wall -= w
            self._sim -= a
        return self._sim / self._wall if self._wall > 0 else 0.0

    def clear(self) -> None:
        self._parts.clear()
        self._wall = self._sim = 0.0


def live_simulator(scenario: Scenario) -> Simulator:
    """The simulator a loop runs ``scenario`` on (a row every :data:`RECORD_EVERY` steps, the views' window of
    history, the app's kernels); ValueError, naming the value, if the core refuses the scenario."""
    capacity = history_capacity(scenario.config.dt, RECORD_EVERY)
    return scenario.simulator(record_every=RECORD_EVERY, capacity=capacity, backend=LIVE.backend)


def defer_to_pass_end(fn: Callable[[], None]) -> bool:
    """Have the stepping thread run ``fn`` once it has iterated every loop due now (False: not called from it).

    What a view uses to do once per pass what it would otherwise do once per robot (waking viser's
    event loop: :mod:`smr_viz.app.wakes`).
    """
    return _TICKER.defer(fn)


class SimLoop:
    """The loop of one robot. Start it with :meth:`start`, stop it with :meth:`stop`.

    ``render(frame)`` is called from the stepping thread at ``fps`` (poses) with a trace
    every ``fps / plot_hz`` frames (plots). Exceptions raised by the simulator or by
    ``render`` are caught: the loop pauses and reports the error in the next
    frame's ``events`` (title, body), then carries on serving commands.
    """

    def __init__(
        self,
        scenario: Scenario,
        render: Render | None = None,
        *,
        fps: float = 60.0,
        plot_hz: float = 10.0,
        compute_share: float = 0.6,
        name: str = "sim-loop",
    ) -> None:
        self._mailbox = _Mailbox()
        self._render = render
        self._fps = float(fps)
        self._plot_every = max(1, round(fps / plot_hz))
        self._compute_share = float(compute_share)
        self._name = name
        self._running = False
        self._busy = threading.RLock()  # held by the ticker during an iteration of this loop
        self._last = self._next_tick = 0.0
        self._carry = 0.0
        self._lock = threading.Lock()
        self._frame: Frame | None = None
        self._speed = 1.0
        self._paused = False
        self._auto_paused = False
        self._epoch = 0
        self._tick = 0
        self._rtf = 0.0
        self._achieved = _Achieved()
        self._overflowing = False
        self._events: list[tuple[str, str]] = []
        self._refused: list[Command] = []
        self._error: str | None = None
        self._stability: tuple[RobotParams | None, Gains | None, Stability] = (
            None,
            None,
            ("computing", None, "", None),
        )
        self._views = ViewPreparer()
        self._view_settings = ViewSettings()
        self._timeline = Timeline()  # the replay and the ghost (smr_viz.app.timeline)
        self._compare = Comparisons()
        self._replay_views = ReplayViews()
        self._load(scenario)

    # ---- public API (any thread) ----------------------------------------------------------
    def post(self, command: Command) -> None:
        """Hand a command to the loop; it takes effect at the next step boundary (with :data:`MAILBOX_SIZE` already
        waiting it is refused there instead: the frame lists it in ``refused``)."""
        self._mailbox.put(command)

    @property
    def sim(self) -> Simulator:
        """The simulator (read it for tests and diagnostics; only the loop thread writes it)."""
        return self._sim

    @property
    def scenario(self) -> Scenario:
        return self._scenario

    @property
    def view_settings(self) -> ViewSettings:
        """What the views show (the last :class:`SetView` applied)."""
        return self._view_settings

    @property
    def compare(self) -> Comparisons:
        """The duel's robot B and the previous run (read it for tests; only the loop thread writes it)."""
        return self._compare

    @property
    def pending_robot(self) -> RobotParams | None:
        return self._pending_robot

    @property
    def pending_initial(self) -> State | None:
        return self._pending_initial

    def frame(self) -> Frame:
        """The latest published frame."""
        with self._lock:
            if self._frame is None:
                self._frame = self._make_frame(None, take_events=False)
            return self._frame

    def start(self) -> None:
        """Run the loop: its iterations join the shared stepping thread (see :class:`_Ticker`)."""
        if self._running:
            raise RuntimeError("the simulation loop is already running")
        now = time.perf_counter()
        self._last = now
        self._next_tick = _TICKER.aligned(now, 1.0 / self._fps)
        self._carry = 0.0
        self._running = True
        _TICKER.add(self)

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the loop; returns once its iteration in progress (if any) has finished."""
        if not self._running:
            return
        self._running = False
        _TICKER.remove(self)
        _ANALYSES.forget(self)
        if self._busy.acquire(timeout=timeout):  # wait for the iteration in progress, if any
            self._busy.release()

    @property
    def running(self) -> bool:
        return self._running

    # ---- the loop -------------------------------------------------------------------------
    def _load(self, scenario: Scenario) -> None:
        sim = live_simulator(scenario)
        self._end_timeline()
        self._scenario = scenario
        self._changed_at: float | None = None
        self._sim = sim
        self._capacity = history_capacity(scenario.config.dt, RECORD_EVERY)  # robot B's history
        self._pending_robot: RobotParams | None = None
        self._pending_initial: State | None = None
        self._error = None
        self._reported = False
        self._epoch += 1
        self._compare.loaded()
        self._tell(self._compare.after_reset(self._in_force(), sim.backend))  # robot B takes the new scenario along

    def _in_force(self) -> Scenario:
        """The settings in force as a scenario (robot B's base)."""
        return Scenario.from_simulator(self._sim, self._scenario.name)

    def _tell(self, note: str) -> None:
        if note:
            self._events.append(("Robot B", note))

    def _iterate(self) -> None:
        """One iteration (a frame): drain the mailbox, advance by the wall time since the last one, publish."""
        period = 1.0 / self._fps
        now = time.perf_counter()
        wall = now - self._last
        self._last = now
        try:
            self._follow_kernels()
            self._drain()
            if self._timeline.replay is not None:
                self._timeline.replay.advance(wall)
            advanced = 0.0
            if not self._paused and not self._compare.stopped(self._sim):
                advanced, self._carry = self._advance(wall, self._carry, period)
            else:
                self._carry = 0.0
            if self._paused:
                self._achieved.clear()
                self._rtf = 0.0
            elif wall > 0:
                self._rtf = self._achieved.add(wall, advanced)
            self._check_stopped()
            self._publish()
        except Exception as e:  # never let the loop die: report and pause
            self._fail(e)
        self._tick += 1
        self._next_tick += period
        if self._next_tick < time.perf_counter() - period:  # far behind: do not try to catch up
            self._next_tick = _TICKER.aligned(time.perf_counter(), period)

    def _follow_kernels(self) -> None:
        """Step on the kernels the app runs on now (a step boundary: the compiled ones replace the interpreted
        ones once they are loaded, :mod:`smr_viz.app.backends`; the results are the same bits)."""
        kernels = LIVE.backend
        if kernels is not self._sim.backend:
            self._sim.use_backend(kernels)
        rival = self._compare.rival
        if rival is not None and kernels is not rival.sim.backend:
            rival.sim.use_backend(kernels)

    def _advance(self, wall: float, carry: float, period: float) -> tuple[float, float]:
        """Step the simulator by wall * speed seconds within a compute budget; returns (advanced, carry)."""
        sim = self._sim
        dt = sim.dt
        budget = min(wall, CATCH_UP) * self._speed + carry
        n = int(budget / dt)
        carry = budget - n * dt
        deadline = time.perf_counter() + self._compute_share * period
        compare = self._compare
        t0 = compare.clock(sim)
        chunk = 100
        while n > 0 and not compare.stopped(sim):
            k = min(chunk, n)
            compare.step(sim, k)  # with a duel, robot B too, on the same clock
            n -= k
            if time.perf_counter() > deadline:
                carry = 0.0  # cannot keep up: drop the backlog, the run slows down
                break
        return compare.clock(sim) - t0, carry

    def _drain(self) -> None:
        commands, dropped, n = self._mailbox.take()
        for cmd in commands:
            self._apply(cmd)
        self._refused.extend(dropped)
        if n and not self._overflowing:  # once per flood, not once per frame
            self._events.append(
                (
                    "Too many commands",
                    f"{n} commands came while {MAILBOX_SIZE} were waiting for this robot and were not applied; "
                    "the values in force are kept.",
                )
            )
        self._overflowing = n > 0

    def _refuse(self, cmd: Command, what: str, e: Exception) -> None:
        """The simulator did not take ``cmd``: the values in force stay, the view is told (no error state)."""
        self._refused.append(cmd)
        self._events.append(
            (
                "Value not accepted",
                f"The simulator did not accept {what}: {type(e).__name__}: {e}. The values in force are kept.",
            )
        )

    def _set(self, cmd: Command, what: str, setter: Callable[[Any], None], old: Any, new: Any) -> bool:
        try:
            setter(new)
        except Exception as e:
            setter(old)  # the simulator's setters store before they pack: put the old value back
            self._refuse(cmd, what, e)
            return False
        if new != old and self._sim.steps > 0 and self._changed_at is None:
            self._changed_at = self._sim.t  # the run since the reset is no longer one scenario's run
        return True

    def _changed(self, group: str, ok: bool) -> None:
        """A setting in force changed (``ok``): robot B takes it; with the previous run kept, a gain or an option
        restarts the run (before / after, smr_viz.app.rival)."""
        if not ok:
            return
        self._tell(self._compare.followed(self._in_force()))
        if self._compare.keep and group in ("gains", "config"):
            self._reset()

    def _apply(self, cmd: Command) -> None:
        sim = self._sim
        if isinstance(cmd, (SetGains, SetConfig, Change)):
            self._compare.before_change(sim)  # the settings the run had, should the change restart it
        if isinstance(cmd, TIMELINE_COMMANDS) or (
            self._timeline.replaying and isinstance(cmd, (SetPaused, Step, Kick))
        ):
            self._apply_timeline(cmd)
        elif isinstance(cmd, SetGains):
            self._changed("gains", self._set(cmd, "these gains", sim.set_gains, sim.gains, cmd.gains))
        elif isinstance(cmd, SetConfig):
            self._changed("config", self._set(cmd, "this configuration", sim.set_config, sim.config, cmd.config))
        elif isinstance(cmd, SetGoal):
            self._changed("goal", self._set(cmd, "this goal", sim.set_goal, sim.goal, cmd.goal))
        elif isinstance(cmd, Change):
            self._change(cmd)
        elif isinstance(cmd, SetRobot):
            self._pending_robot = None if cmd.robot == sim.robot else cmd.robot
        elif isinstance(cmd, SetInitial):
            self._pending_initial = None if cmd.initial == sim.initial else cmd.initial
        elif isinstance(cmd, SetPaused):
            self._paused = bool(cmd.paused)
            self._auto_paused = False
        elif isinstance(cmd, Step):
            self._compare.step(sim, max(0, int(cmd.steps)))
        elif isinstance(cmd, Reset):
            self._reset()
        elif isinstance(cmd, SetSpeed):
            self._speed = cmd.speed  # checked when the command was made
        elif isinstance(cmd, Kick):
            self._compare.kick(sim, cmd.theta_dot)  # with a duel, robot B too
        elif isinstance(cmd, SetView):
            self._view_settings = cmd.settings
        elif isinstance(cmd, Snapshot):
            if not cmd.reply.done():
                cmd.reply.set_result(self._snapshot())
        elif isinstance(cmd, LoadScenario):
            try:
                self._load(cmd.scenario)
            except Exception as e:
                self._refuse(cmd, f"the scenario {cmd.scenario.name!r}", e)
                return
            if self._auto_paused:
                self._paused = False
                self._auto_paused = False
        elif isinstance(cmd, (StartDuel, EndDuel, KeepPrevious, ClearPrevious)):
            self._compare_command(cmd)
        else:  # pragma: no cover - a programming error
            raise TypeError(f"unknown command {cmd!r}")

    def _compare_command(self, cmd: CompareCommand) -> None:
        """The duel and before / after (smr_viz.app.rival): a new or another robot B restarts both robots."""
        compare = self._compare
        if isinstance(cmd, StartDuel):
            try:
                compare.start(cmd, self._in_force(), self._capacity, self._sim.backend)
            except Exception as e:  # B's settings, or a simulator that cannot run them: nothing changes
                self._refuse(cmd, "robot B's settings", e)
                return
            self._reset()
        elif isinstance(cmd, EndDuel):
            compare.end()
        elif isinstance(cmd, KeepPrevious):
            compare.set_keep(cmd.keep)
        else:
            compare.clear()

    def _apply_timeline(self, cmd: Command) -> None:
        """A command of the timeline (smr_viz.app.timeline), or a transport command during a replay: Pause stops a
        playback, Resume goes back to the live run and runs it, Step moves the instant shown, a push is refused."""
        tl, sim = self._timeline, self._sim
        if isinstance(cmd, (Scrub, Play)):
            if not tl.replaying:
                self._replay_views = ReplayViews()  # the replay's views start afresh (the live ones were shown)
            try:
                replay = tl.enter(sim, self._paused)
            except ValueError as e:
                self._refuse(cmd, "a replay", e)
                return
            self._paused = True  # the live run waits
            if isinstance(cmd, Scrub):
                replay.playing = False
                replay.seek(cmd.t)
            else:
                tl.speed = cmd.speed
                replay.play(cmd.speed)
        elif isinstance(cmd, HoldReplay) or (isinstance(cmd, SetPaused) and cmd.paused):
            if tl.replay is not None:
                tl.replay.playing = False
        elif isinstance(cmd, (BackToLive, SetPaused)):
            if tl.replaying:
                was_paused = tl.leave()
                self._paused = False if isinstance(cmd, SetPaused) else was_paused
                self._views.forget()  # the views showed the replay: send the live ones again
        elif isinstance(cmd, Step):
            replay = tl.replay
            if replay is not None:
                replay.playing = False
                replay.seek(replay.t + max(0, int(cmd.steps)) * sim.dt)
        elif isinstance(cmd, Kick):
            self._refuse(cmd, "a push", ValueError("the view shows the recording; branch from here or go back to live"))
        elif isinstance(cmd, Branch):
            if self._compare.rival is not None:
                self._refuse(
                    cmd, "the branch", ValueError("a duel is on: robot B cannot go back with it; remove robot B first")
                )
                return
            try:
                tl.branch(sim, cmd.t)
            except ValueError as e:
                self._refuse(cmd, "the branch", e)
                return
            self._error = None
            self._reported = False
            self._epoch += 1
            self._paused = False
            self._auto_paused = False
        elif isinstance(cmd, ForgetGhost):
            tl.ghost = None
            self._views.forget()

    def _end_timeline(self) -> None:
        """A new run (reset, scenario): the replay ends (the run paused or running as before it), the ghost goes."""
        if self._timeline.replaying:
            self._paused = self._timeline.leave()
        self._timeline.clear()

    def _change(self, cmd: Change) -> None:
        sim = self._sim
        current: Any = {
            "gains": sim.gains,
            "config": sim.config,
            "goal": sim.goal,
            "robot": self._pending_robot or sim.robot,
            "initial": self._pending_initial or sim.initial,
        }[cmd.group]
        what = f"{cmd.group} " + ", ".join(f"{k} = {v!r:.30}" for k, v in cmd.fields)
        try:
            new = current.replace(**dict(cmd.fields))
        except (ValueError, TypeError) as e:  # panels check first; a caller that did not is told here
            self._refuse(cmd, what, e)
            return
        if cmd.group == "gains":
            self._changed("gains", self._set(cmd, what, sim.set_gains, sim.gains, new))
        elif cmd.group == "config":
            self._changed("config", self._set(cmd, what, sim.set_config, sim.config, new))
        elif cmd.group == "goal":
            self._changed("goal", self._set(cmd, what, sim.set_goal, sim.goal, new))
        elif cmd.group == "robot":
            self._pending_robot = None if new == sim.robot else new
        else:
            self._pending_initial = None if new == sim.initial else new

    def _reset(self) -> None:
        sim = self._sim
        self._compare.before_reset(sim)  # with the previous run kept, this run is it
        if self._pending_robot is not None:
            robot, self._pending_robot = self._pending_robot, None
            self._set(SetRobot(robot), "these robot parameters", sim.set_robot, sim.robot, robot)
        sim.reset(self._pending_initial)
        self._end_timeline()
        self._pending_initial = None
        self._changed_at = None
        self._error = None
        self._reported = False
        self._epoch += 1
        self._tell(self._compare.after_reset(self._in_force(), sim.backend))  # robot B restarts with it
        if self._auto_paused:  # paused by a fall or an error: Reset resumes
            self._paused = False
            self._auto_paused = False

    def _check_stopped(self) -> None:
        sim = self._sim
        rival = self._compare.rival
        if sim.stopped and not self._reported:
            self._reported = True
            title = "The body fell" if sim.status == "fallen" else "The simulation diverged"
            msg = sim.message()
            if rival is not None and not rival.sim.stopped:  # a duel: robot B runs on
                self._events.append((f"Robot A: {title.lower()}", f"{msg[:1].upper()}{msg[1:]}. Robot B runs on."))
            else:
                self._pause_with(
                    title, f"{msg[:1].upper()}{msg[1:]}. The run is paused: press Reset (or change the gains first)."
                )
        if rival is not None and rival.sim.stopped and not rival.reported:
            rival.reported = True
            msg = rival.sim.message()
            body = f"{rival.label}: {msg}."
            if sim.stopped:
                self._pause_with("Robot B stopped too", f"{body} The run is paused: press Reset.")
            else:
                self._events.append(("Robot B stopped", f"{body} Robot A runs on."))

    def _pause_with(self, title: str, body: str) -> None:
        if not self._paused:
            self._paused = True
            self._auto_paused = True
        self._events.append((title, body))

    def _fail(self, e: Exception) -> None:
        self._error = f"{type(e).__name__}: {e}"
        traceback.print_exc()
        self._pause_with("Simulation error", f"{self._error} (the run is paused; press Reset)")
        try:
            self._publish()
        except Exception:  # the view itself failed: keep the loop alive
            traceback.print_exc()

    def _snapshot(self) -> RunSnapshot:
        """The run as it stands (copies: the stepping thread goes on with the simulator)."""
        sim = self._sim
        scenario, error = None, ""
        try:
            scenario = Scenario.from_simulator(sim, self._scenario.name, self._scenario.description)
            if sim.t > scenario.duration:  # a live run goes on past the duration: the file covers all of it
                longer = scenario.config.replace(duration=float(math.ceil(sim.t)))
                scenario = scenario.replace(config=longer, pushes=sim.pushes)
        except ValueError as e:
            error = str(e)
        pending = tuple(
            name
            for name, v in (("robot parameters", self._pending_robot), ("initial conditions", self._pending_initial))
            if v is not None
        )
        return RunSnapshot(
            scenario=scenario, error=error, trace=sim.trace(), t=sim.t, dt=sim.dt, status=self._status(),
            record_every=sim.record_every, robot=sim.robot, goal=sim.goal, changed_at=self._changed_at,
            dt_waits=sim.config.dt != sim.dt, pending=pending,
        )  # fmt: skip

    # ---- frames ---------------------------------------------------------------------------
    def _stable(self, robot: RobotParams, gains: Gains) -> Stability:
        """The stability readout for (robot, gains), from the analyses' worker (never computed here)."""
        r, g, result = self._stability
        if r is not robot or g is not gains or result[0] == "computing":
            result = _ANALYSES.lookup(self, robot, gains)
            self._stability = (robot, gains, result)
        return result

    def _status(self) -> str:
        sim = self._sim
        if self._error is not None:
            return "error"
        if self._timeline.replaying:
            return "replay"
        if sim.stopped:
            return sim.status
        if self._paused:
            return "paused"
        return "converged" if sim.converged() else "running"

    def _make_frame(
        self,
        trace: Trace | None,
        views: ViewData | None = None,
        *,
        take_events: bool = True,
        compare: CompareFrame | None = None,
    ) -> Frame:
        sim = self._sim
        pending = tuple(
            name
            for name, v in (("robot parameters", self._pending_robot), ("initial conditions", self._pending_initial))
            if v is not None
        )
        message = self._error if self._error is not None else sim.message()
        events: tuple[tuple[str, str], ...] = ()
        refused: tuple[Command, ...] = ()
        stable_status, stable, stable_error, verdict = self._stable(sim.robot, sim.gains)
        replay = self._timeline.replay
        t, state = (replay.t, replay.state) if replay is not None else (sim.t, sim.state)
        if take_events:
            events, self._events = tuple(self._events), []
            refused, self._refused = tuple(self._refused), []
        return Frame(
            t=t,
            state=state,
            params=sim.params,
            status=self._status(),
            message=message,
            paused=self._paused,
            speed=self._speed,
            rtf=self._rtf,
            robot=sim.robot,
            gains=sim.gains,
            config=sim.config,
            goal=sim.goal,
            next_robot=self._pending_robot or sim.robot,
            next_initial=self._pending_initial or sim.initial,
            pending=pending,
            epoch=self._epoch,
            scenario=self._scenario.name,
            substep_note=sim.substep_note,
            layer_note=sim.layer_note,
            stable=stable,
            stable_status=stable_status,
            stable_error=stable_error,
            verdict=verdict,
            trace=trace,
            views=views,
            events=events,
            refused=refused,
            backend=sim.backend,
            kernels_note="" if sim.backend.is_compiled else (LIVE.note() or "interpreted kernels"),
            timeline=self._timeline.state(sim, t),
            compare=compare,
        )

    def _publish(self) -> None:
        trace = views = None
        sim, tl = self._sim, self._timeline
        replay = tl.replay
        replaying = replay is not None
        if self._tick % self._plot_every == 0:
            if self._compare.restyle():  # robot B or the previous run came or went: send every view again
                self._views.forget()
            if replay is not None:  # the recording up to a little past the instant shown, with its cursor
                trace, views = self._replay_views.prepare(
                    replay, tl.ghost, sim.goal, sim.robot, self._epoch, self._view_settings
                )
            else:
                trace = sim.trace(since_t=sim.t - self._view_settings.history)
                views = self._views.prepare(trace, sim.goal, sim.robot, self._epoch, self._view_settings)
        if replaying:  # the charts show the recording alone; robot B and the previous run stay in the scene
            _, compare = self._compare.frame(sim, None, None, self._view_settings, sim.goal)
        else:
            # the other runs' columns after the robot's own, then the timeline's ghost after them
            views, compare = self._compare.frame(sim, views, trace, self._view_settings, sim.goal)
            if views is not None:
                views = decorate(views, tl.ghost, None)
        frame = self._make_frame(trace, views, compare=compare)
        with self._lock:
            self._frame = frame
        if self._render is not None:
            self._render(frame)

    # ---- headless driving (tests, benchmarks) -------------------------------------------
    def run_ticks(self, n: int, wall_per_tick: float | None = None) -> Frame:
        """Run n loop iterations synchronously in this thread, as if ``wall_per_tick`` s passed each."""
        if self.running:
            raise RuntimeError("run_ticks drives a stopped loop; this one runs in its thread")
        period = 1.0 / self._fps
        wall = period if wall_per_tick is None else wall_per_tick
        carry = 0.0
        for _ in range(n):
            try:
                self._follow_kernels()
                self._drain()
                if self._timeline.replay is not None:
                    self._timeline.replay.advance(wall)
                if not self._paused and not self._compare.stopped(self._sim):
                    _, carry = self._advance(wall, carry, math.inf)
                self._check_stopped()
                self._publish()
            except Exception as e:
                self._fail(e)
            self._tick += 1
        return self.frame()
