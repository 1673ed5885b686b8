"""What a robot's run is compared with inside its loop: a duel's second robot B, and the previous run.

**Controller duel.** :class:`StartDuel` adds a second robot B to a :class:`~smr_viz.app.loop.SimLoop`:
the settings in force with B's ``NAME=VALUE`` settings on top (the ``--set`` grammar,
:func:`smr_viz.duel.alternative`; a duel's checks, :func:`smr_viz.duel.check_duel`: one clock, one initial
state). Both robots restart from the initial state and step on one clock as :class:`smr_viz.duel.Duel`'s
do (a stopped one stays where it stopped while the other runs on); every push goes to both; Reset resets
both; a change of the first robot's settings goes to B too, with B's settings kept on top; a new scenario
takes B along. B runs on the kernels the loop runs on (never compiled here). :class:`EndDuel` removes B.

**Before / after.** With :class:`KeepPrevious` on, a change of a gain or an option restarts the run from
its initial state and keeps the run so far as *the previous run* (so both start alike and a student sees
what the change did), and so does Reset; a run shorter than :data:`PREVIOUS_MIN` s (a slider being dragged
restarts it at each step) does not replace the one kept. :class:`ClearPrevious` drops it.

:class:`Comparisons` is the loop's part of both: it owns B's simulator and the previous run, the loop calls
it at its step boundaries, and it prepares the frame's :class:`CompareFrame` and the other runs' views
(:mod:`smr_viz.app.overlays`). This module does not import viser.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..arrays import searchsorted
from ..duel import alternative, check_duel
from ..kernels.backend import Backend
from ..metrics import RunMetrics
from ..model import Posture
from ..params import Gains, RobotParams, SimConfig
from ..scenarios import Scenario
from ..simulator import Simulator
from ..trace import Trace
from .frames import ViewData, ViewSettings
from .overlays import OWN_COLOR, RIVAL_COLOR, Overlay, OverlayPreparer, OverlayStyle

__all__ = [
    "StartDuel",
    "EndDuel",
    "KeepPrevious",
    "ClearPrevious",
    "Rival",
    "RivalState",
    "PreviousState",
    "CompareFrame",
    "Comparisons",
    "rival_scenario",
    "DUEL_FLAG",
    "PREVIOUS_MIN",
    "MAX_SETTINGS",
    "RIVAL_COLOR",
    "OWN_COLOR",
]

DUEL_FLAG = "robot B"  # how a refused setting of B is named: "robot B: kappa = -1.0 is not allowed ..."
PREVIOUS_MIN = 1.0  # s: a shorter run does not replace the previous run kept
MAX_SETTINGS = 16  # NAME=VALUE settings of B at most
MAX_LABEL = 60  # characters of B's label


# ---- commands (posted to the loop like its own) -----------------------------------------------------------
@dataclass(frozen=True)
class StartDuel:
    """Run robot B beside the robot (the settings in force with ``settings`` on top), both from the initial state;
    ``label`` names B in the scene, the legends and the table. Posted again with other settings: a new duel."""

    settings: tuple[str, ...]
    label: str

    def __post_init__(self) -> None:
        settings = self.settings
        if not isinstance(settings, (tuple, list)) or not all(isinstance(s, str) for s in settings):
            raise ValueError(f"{DUEL_FLAG}: settings are NAME=VALUE texts, got {settings!r:.60}")
        if len(settings) > MAX_SETTINGS:
            raise ValueError(f"{DUEL_FLAG}: at most {MAX_SETTINGS} settings, got {len(settings)}")
        if not isinstance(self.label, str) or not 0 < len(self.label) <= MAX_LABEL:
            raise ValueError(f"{DUEL_FLAG}: the label is a text of 1 to {MAX_LABEL} characters, got {self.label!r:.60}")
        object.__setattr__(self, "settings", tuple(settings))


@dataclass(frozen=True)
class EndDuel:
    """Remove robot B (the robot runs on alone)."""


@dataclass(frozen=True)
class KeepPrevious:
    """Keep the previous run when a gain or an option changes (restarting the run) or on Reset; off drops it."""

    keep: bool

    def __post_init__(self) -> None:
        if not isinstance(self.keep, bool):
            raise ValueError(f"keep the previous run is on or off (true or false), got {self.keep!r:.40}")


@dataclass(frozen=True)
class ClearPrevious:
    """Drop the previous run kept (it leaves the scene and the plots)."""


CompareCommand = StartDuel | EndDuel | KeepPrevious | ClearPrevious


def rival_scenario(base: Scenario, settings: Sequence[str]) -> Scenario:
    """Robot B's scenario: ``base`` (the settings in force) with B's ``settings`` on top, checked by the core (the
    ``--set`` grammar, the parameters' ranges) and as a duel (one clock, one initial state); ValueError says why
    not, naming :data:`DUEL_FLAG`."""
    alt = alternative(base, list(settings), flag=DUEL_FLAG)
    try:
        check_duel(base, alt)
    except ValueError as e:
        raise ValueError(f"{DUEL_FLAG}: {e}") from None
    return alt


class Rival:
    """Robot B: a simulator of :func:`rival_scenario` (the loop steps it on its robot's clock)."""

    def __init__(self, base: Scenario, settings: Sequence[str], label: str, *, capacity: int, backend: Backend) -> None:
        self.settings = tuple(settings)
        self.label = label
        self.scenario = rival_scenario(base, self.settings)
        self.sim = self.scenario.simulator(record_every=10, capacity=capacity, backend=backend)
        self.capacity = capacity
        self.reported = False  # its stop was told
        self.epoch = 0

    def follow(self, base: Scenario) -> None:
        """Take the robot's settings now in force, with B's on top (a refused one: ValueError, nothing changed)."""
        alt = rival_scenario(base, self.settings)
        sim = self.sim
        done: list[tuple[str, object]] = []
        try:
            for name, new in (("gains", alt.gains), ("config", alt.config), ("goal", alt.goal)):
                old = getattr(sim, name)
                if new != old:
                    getattr(sim, f"set_{name}")(new)
                    done.append((name, old))
        except Exception:
            for name, old in reversed(done):
                getattr(sim, f"set_{name}")(old)
            raise
        self.scenario = alt.replace(robot=sim.robot, initial=sim.initial)

    def restart(self, base: Scenario, backend: Backend) -> None:
        """Start again from the robot's initial state with its settings in force (B's on top)."""
        self.scenario = rival_scenario(base, self.settings)
        self.sim = self.scenario.simulator(record_every=10, capacity=self.capacity, backend=backend)
        self.reported = False
        self.epoch += 1


# ---- what a frame carries ------------------------------------------------------------------------------
@dataclass(frozen=True)
class RivalState:
    """Robot B in a frame: its label and settings, its state, status and settings in force; ``trail``: its
    path's segments for the scene when they changed (else None); ``epoch`` changes when it restarts."""

    label: str
    settings: tuple[str, ...]
    t: float
    state: np.ndarray
    status: str
    message: str
    robot: RobotParams
    gains: Gains
    config: SimConfig
    epoch: int
    trail: np.ndarray | None = None

    @property
    def finite(self) -> bool:
        return all(map(math.isfinite, self.state.tolist()))

    @property
    def views(self) -> None:
        """None: a robot scene draws B's trail from :attr:`trail` (B has no markers)."""
        return None


@dataclass(frozen=True)
class PreviousState:
    """The previous run kept: ``key`` changes with each one kept; its settings (what the change changed), its
    length, the pose (x, y, psi, theta) it had at the robot's time (the faded robot; its last after it ended),
    ``path``: its scene path when it changed (else None)."""

    key: int
    gains: Gains
    config: SimConfig
    robot: RobotParams
    duration: float
    pose: tuple[float, float, float, float]
    path: np.ndarray | None = None


@dataclass(frozen=True)
class CompareFrame:
    """The comparisons of one frame: robot B (or None), the previous run (or None), and on the frames that refresh
    the plots the run summaries of the robot and of B (``metrics``: (A's, B's), what ``smr-viz compare`` prints)."""

    rival: RivalState | None = None
    previous: PreviousState | None = None
    metrics: tuple[RunMetrics, RunMetrics] | None = None
    keep: bool = False
    notes: tuple[str, ...] = field(default=())


@dataclass(frozen=True)
class _Previous:
    key: int
    trace: Trace
    gains: Gains
    config: SimConfig
    robot: RobotParams


class Comparisons:
    """The loop's part of the duel and of before / after (module docstring). The loop calls it from its own
    thread at step boundaries; nothing here is shared with another thread."""

    def __init__(self) -> None:
        self.rival: Rival | None = None
        self.keep = False
        self._previous: _Previous | None = None
        self._ran_with: tuple[Gains, SimConfig] | None = None  # the run's settings before a change restarts it
        self._keys = 0
        self._overlays = OverlayPreparer()

    # ---- stepping (one clock: smr_viz.duel.Duel.step) -------------------------------------------------
    def step(self, sim: Simulator, n: int) -> None:
        """Advance the robot and B to the same step, n steps past the one further on (a stopped one stays)."""
        rival = self.rival
        if rival is None:
            if not sim.stopped:
                sim.step(n)
            return
        target = max(sim.steps, rival.sim.steps) + n
        for s in (sim, rival.sim):
            if not s.stopped:
                s.step(target - s.steps)

    def clock(self, sim: Simulator) -> float:
        """The time of the robot that has run longest (s)."""
        return sim.t if self.rival is None else max(sim.t, self.rival.sim.t)

    def stopped(self, sim: Simulator) -> bool:
        """Whether no robot runs any more."""
        return sim.stopped and (self.rival is None or self.rival.sim.stopped)

    def kick(self, sim: Simulator, dv: float) -> None:
        """A push on the robot and on B, each that still runs (smr_viz.duel.Duel.kick)."""
        for s in (sim, *(() if self.rival is None else (self.rival.sim,))):
            if not s.stopped:
                s.kick(dv)

    # ---- settings and restarts -------------------------------------------------------------------------
    def start(self, cmd: StartDuel, base: Scenario, capacity: int, backend: Backend) -> None:
        """Make robot B (a refused setting raises ValueError and leaves the duel as it was); the loop then resets."""
        rival = Rival(base, cmd.settings, cmd.label, capacity=capacity, backend=backend)
        if self.rival is not None:
            rival.epoch = self.rival.epoch + 1
        self.rival = rival

    def end(self) -> None:
        self.rival = None

    def followed(self, base: Scenario) -> str:
        """The robot's settings changed: B takes them (B's own on top); '' or why B kept its settings."""
        if self.rival is None:
            return ""
        try:
            self.rival.follow(base)
        except Exception as e:  # B's settings on top of the new ones are refused: B keeps its own
            return f"Robot B keeps its settings: {e}"
        return ""

    def before_change(self, sim: Simulator) -> None:
        """A setting is about to change: remember the ones the run had (a change with keep on restarts it)."""
        self._ran_with = (sim.gains, sim.config) if self.keep else None

    def before_reset(self, sim: Simulator) -> None:
        """The run is about to restart: keep it as the previous run (with keep on, unless it is too short)."""
        ran_with, self._ran_with = self._ran_with, None
        if not self.keep:
            return
        if sim.t < PREVIOUS_MIN and self._previous is not None:
            return  # restarted again at once (a slider dragged): the run kept before stays
        if sim.t <= 0.0:
            return
        gains, config = ran_with if ran_with is not None else (sim.gains, sim.config)
        self._keys += 1
        self._previous = _Previous(self._keys, sim.trace(), gains, config, sim.robot)

    def after_reset(self, base: Scenario, backend: Backend) -> str:
        """The robot restarted: so does B (from the same initial state); '' or why B was removed."""
        if self.rival is None:
            return ""
        try:
            self.rival.restart(base, backend)
        except Exception as e:  # B's settings do not fit the new scenario or robot
            self.rival = None
            return f"Robot B was removed: {e}"
        return ""

    def loaded(self) -> None:
        """A new scenario: the previous run (of another scenario) is dropped."""
        self._previous = None

    def set_keep(self, keep: bool) -> None:
        self.keep = keep
        if not keep:
            self._previous = None

    def clear(self) -> None:
        self._previous = None

    # ---- frames ---------------------------------------------------------------------------------------
    def styles(self) -> tuple[OverlayStyle, ...]:
        out = []
        if self.rival is not None:
            out.append(OverlayStyle("B", self.rival.label, RIVAL_COLOR))
        if self._previous is not None:
            out.append(OverlayStyle("before", "the previous run", None, faded=True))
        return tuple(out)

    def restyle(self) -> bool:
        """Take the runs to draw now; True if they changed (the robot's own views are then all sent again)."""
        return self._overlays.restyle(self.styles())

    def frame(
        self,
        sim: Simulator,
        views: ViewData | None,
        trace: Trace | None,
        settings: ViewSettings,
        goal: Posture,
    ) -> tuple[ViewData | None, CompareFrame | None]:
        """The frame's comparisons, and its views with the other runs drawn in (plot frames: ``views`` given)."""
        rival, prev = self.rival, self._previous
        if rival is None and prev is None:
            return views, (CompareFrame(keep=True) if self.keep else None)
        trails: dict[str, np.ndarray] = {}
        metrics = None
        if views is not None and trace is not None:
            styles = {st.key: st for st in self._overlays.styles}
            others = []
            if rival is not None and "B" in styles:
                rtrace = rival.sim.trace(since_t=self.clock(sim) - settings.history)
                others.append(Overlay(styles["B"], rtrace, rival.epoch))
            if prev is not None and "before" in styles:
                others.append(Overlay(styles["before"], prev.trace, prev.key))
            views, trails = self._overlays.merge(views, trace, others, goal, self.clock(sim))
            if rival is not None:
                metrics = (sim.metrics(), rival.sim.metrics())
        rstate = None
        if rival is not None:
            s = rival.sim
            rstate = RivalState(
                rival.label, rival.settings, s.t, s.state, s.status, s.message(), s.robot, s.gains, s.config,
                rival.epoch, trails.get("B"),
            )  # fmt: skip
        pstate = None
        if prev is not None:
            pstate = PreviousState(
                prev.key, prev.gains, prev.config, prev.robot, float(prev.trace.data[-1, 0]),
                _pose_at(prev.trace, sim.t), trails.get("before"),
            )  # fmt: skip
        return views, CompareFrame(rstate, pstate, metrics, self.keep)


def _pose_at(trace: Trace, t: float) -> tuple[float, float, float, float]:
    """(x, y, psi, theta) of the trace's last row at or before t (its first before it began)."""
    rows = trace.data
    i = min(max(searchsorted(rows[:, 0], t + 1e-9, True) - 1, 0), len(rows) - 1)
    x, y, psi, _varphi, theta = rows[i, 1:6].tolist()
    return x, y, psi, theta
