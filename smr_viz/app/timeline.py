"""Replay and branch: the recorded run on a timeline, and the old run kept as a ghost (no viser).

Every robot's loop records its run (the simulator's history, one row every ``record_every`` steps,
the last :data:`RECORD_WINDOW` s at least: :func:`history_capacity`). The timeline is that recording:

- **Scrub** (:class:`Scrub`) shows the recorded instant t: the live run pauses (the simulator does
  not step) and the frames carry the state of the last row at or before t, the same row a branch
  from t restarts from, so what is shown is what a branch continues. The recording is copied once
  when the replay starts (:class:`Replay`); nothing records while the run is paused, so the copy
  stays the recording until the replay ends.
- **Play** (:class:`Play`) plays the recording back from the instant shown, at a chosen number of
  recorded seconds per wall-clock second; it stops at the end of the recording.
- **Back to live** (:class:`BackToLive`) ends the replay: the run goes on from where it was, paused
  or running as it was before the replay began.
- **Branch** (:class:`Branch`) restarts the simulation from the recorded state at t with the settings
  now in force (:meth:`smr_viz.simulator.Simulator.branch`, applied by the loop at a step boundary);
  the old run from that instant on is kept as the :class:`Ghost`: its time series are drawn faded in
  the time charts and its path and pose in the scene, to compare against. A branch is deterministic
  (the recorded row holds the whole state to the bit and the controllers have no other state), so
  two branches from one instant with the same settings give the same run, bit for bit.

:func:`decorate` adds to the views of a frame what the timeline shows in the time charts: the ghost's
columns (sampled at the chart's own times) and a vertical cursor at the instant shown (two rows at
that time on a scale of its own, [0, 1], so the line spans the chart's height).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..arrays import searchsorted
from ..model import Posture
from ..params import RobotParams
from ..simulator import Simulator
from ..trace import TRACE_FIELDS, Trace
from .frames import TIME_CHARTS, ViewData, ViewPreparer, ViewSettings, readout, trail_segments

__all__ = [
    "RECORD_WINDOW",
    "PUSH_ROOM",
    "PLAY_RANGE",
    "GHOST_COLUMNS",
    "CURSOR_SCALE",
    "history_capacity",
    "Scrub",
    "Play",
    "HoldReplay",
    "BackToLive",
    "Branch",
    "ForgetGhost",
    "TimelineCommand",
    "Replay",
    "Ghost",
    "GhostView",
    "TimelineState",
    "Timeline",
    "decorate",
    "chart_end",
    "ReplayViews",
]

RECORD_WINDOW = 60.0  # s of the run the timeline holds at least (the longest chart window too)
PUSH_ROOM = 256  # rows beyond the window: each push records one more row, at its instant
PLAY_RANGE = (0.1, 4.0)  # recorded seconds per wall-clock second of a playback
# the old run's series drawn in each time chart (after the chart's own), then the cursor
GHOST_COLUMNS: dict[str, tuple[str, ...]] = {
    "theta": ("theta", "theta_dot"),
    "inputs": ("u1", "u2"),
    "lyapunov": ("E_c", "F"),
}
SEEK_TOLERANCE = 1e-6  # s: a slider's value within this of a row's time shows that row (rows are >= 10 steps apart)
CURSOR_SCALE = "cursor"  # the cursor's scale in the time charts: [0, 1], the chart's height
_T = TRACE_FIELDS.index("t")


def history_capacity(dt: float, record_every: int = 10) -> int:
    """Rows a robot's loop keeps: :data:`RECORD_WINDOW` s of rows and room for :data:`PUSH_ROOM` pushes.

    At dt = 1 ms and a row every 10 steps: 6264 rows of 17 float64, 852 kB per robot (a row is
    :data:`smr_viz.limits.TRACE_ROW_BYTES`).
    """
    return math.ceil(RECORD_WINDOW / (record_every * dt) - 1e-9) + PUSH_ROOM + 8


def _finite(value: object, what: str, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{what} = {value!r:.40} is not allowed; it is a finite number of {unit}")
    try:
        v = float(value)
    except OverflowError:
        v = math.inf
    if not math.isfinite(v):
        raise ValueError(f"{what} = {value!r:.40} is not allowed; it is a finite number of {unit}")
    return v


# ---- commands (posted to the robot's loop, applied at a step boundary) --------------------------------
@dataclass(frozen=True)
class Scrub:
    """Show the recorded instant ``t`` (s): the live run pauses; the frames show the last row at or before t
    (a time before the recording shows its first row, one after it the last)."""

    t: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "t", _finite(self.t, "time", "seconds"))


@dataclass(frozen=True)
class Play:
    """Play the recording back from the instant shown (from its start if live or at its end), at ``speed``
    recorded seconds per wall-clock second, in :data:`PLAY_RANGE`."""

    speed: float

    def __post_init__(self) -> None:
        lo, hi = PLAY_RANGE
        v = _finite(self.speed, "replay speed", "recorded seconds per second")
        if not lo <= v <= hi:
            raise ValueError(f"replay speed = {self.speed!r:.40} is not allowed; choose a factor in [{lo:g}, {hi:g}]")
        object.__setattr__(self, "speed", v)


@dataclass(frozen=True)
class HoldReplay:
    """Stop a playback at the instant it shows (the replay goes on: scrub, play, branch or go back to live)."""


@dataclass(frozen=True)
class BackToLive:
    """End the replay: the run goes on from its live state, paused or running as before the replay."""


@dataclass(frozen=True)
class Branch:
    """Restart from the state recorded at ``t`` (None: the instant shown, or now when live) with the settings in
    force; the old run is kept as the ghost. The run then goes on (unpaused)."""

    t: float | None = None

    def __post_init__(self) -> None:
        if self.t is not None:
            object.__setattr__(self, "t", _finite(self.t, "branch time", "seconds"))


@dataclass(frozen=True)
class ForgetGhost:
    """Drop the old run kept since the last branch."""


TimelineCommand = Scrub | Play | HoldReplay | BackToLive | Branch | ForgetGhost
TIMELINE_COMMANDS = (Scrub, Play, HoldReplay, BackToLive, Branch, ForgetGhost)
__all__ += ["TIMELINE_COMMANDS"]


# ---- the replay ---------------------------------------------------------------------------------------
class Replay:
    """The recording being replayed: a copy of the rows, the row shown and the playback."""

    def __init__(self, rows: np.ndarray, was_paused: bool) -> None:
        if len(rows) == 0:
            raise ValueError("there is no recording to replay yet")
        self.rows = rows
        self.times = np.ascontiguousarray(rows[:, _T])
        self.was_paused = was_paused
        self.index = len(rows) - 1
        self.playing = False
        self.speed = 1.0
        self._clock = float(self.times[-1])  # the playback's time, between rows

    @property
    def start(self) -> float:
        return float(self.times[0])

    @property
    def end(self) -> float:
        return float(self.times[-1])

    @property
    def t(self) -> float:
        """The instant shown: the time of the row shown."""
        return float(self.times[self.index])

    @property
    def row(self) -> np.ndarray:
        return self.rows[self.index]

    @property
    def state(self) -> np.ndarray:
        """The state recorded at the instant shown (a copy)."""
        return np.array(self.rows[self.index, 1:9], dtype=np.float64)

    def seek(self, t: float) -> None:
        """Show the last row at or before t (to within SEEK_TOLERANCE; the first row for a t before the
        recording). A push records two rows at its instant (before, after); the one after is shown, as
        :meth:`Simulator.branch` restarts from it."""
        n = int(searchsorted(self.times, t + SEEK_TOLERANCE, True))
        self.index = min(max(n - 1, 0), len(self.times) - 1)
        self._clock = min(max(t, self.start), self.end)

    def play(self, speed: float) -> None:
        if self.index >= len(self.times) - 1:  # at the end: from the start
            self.seek(self.start)
        self.playing = True
        self.speed = speed

    def advance(self, wall: float) -> None:
        """A playback's step: ``wall`` s of wall-clock time at its speed; it stops at the end of the recording."""
        if not self.playing:
            return
        self.seek(self._clock + wall * self.speed)
        if self.index >= len(self.times) - 1:
            self.playing = False


# ---- the ghost: the old run kept after a branch ----------------------------------------------------------
@dataclass(frozen=True)
class GhostView:
    """What a frame says about the ghost: its number (a new branch makes a new one), its trail (float32
    segments, as the live trail), the instant it branched at, and its state at the frame's instant (None
    when the old run was not recorded there)."""

    number: int
    trail: np.ndarray
    branched_at: float
    state: np.ndarray | None


class Ghost:
    """The old run from the branch instant on (its recorded rows; read-only)."""

    def __init__(self, rows: np.ndarray, number: int) -> None:
        if len(rows) == 0:
            raise ValueError("a ghost needs at least one recorded row")
        self.rows = np.array(rows, dtype=np.float64)
        self.rows.setflags(write=False)
        self.times = np.ascontiguousarray(self.rows[:, _T])
        self.number = number
        self.trail = trail_segments(self.rows[:, TRACE_FIELDS.index("x")], self.rows[:, TRACE_FIELDS.index("y")])
        self.trail.setflags(write=False)

    @property
    def start(self) -> float:
        return float(self.times[0])

    @property
    def end(self) -> float:
        return float(self.times[-1])

    def index_at(self, t: float) -> int | None:
        """The row of the old run at t (the last at or before it), None outside its recording."""
        if not self.start <= t <= self.end + 1e-12:
            return None
        return max(0, int(searchsorted(self.times, t + 1e-12, True)) - 1)

    def state_at(self, t: float) -> np.ndarray | None:
        i = self.index_at(t)
        return None if i is None else np.array(self.rows[i, 1:9], dtype=np.float64)

    def sample(self, times: np.ndarray, columns: tuple[str, ...]) -> list[np.ndarray]:
        """The old run's ``columns`` at ``times`` (the row at or before each), NaN outside its recording."""
        t = np.asarray(times, dtype=np.float64)
        idx = np.searchsorted(self.times, t + 1e-12, side="right") - 1
        inside = (t >= self.start - 1e-12) & (t <= self.end + 1e-12) & (idx >= 0)
        idx = np.clip(idx, 0, len(self.times) - 1)
        out = []
        for c in columns:
            v = self.rows[idx, TRACE_FIELDS.index(c)]
            out.append(np.where(inside, v, np.nan))
        return out

    def view(self, t: float) -> GhostView:
        return GhostView(self.number, self.trail, self.start, self.state_at(t))


# ---- what a frame says about the timeline ---------------------------------------------------------------
@dataclass(frozen=True)
class TimelineState:
    """The timeline in a frame: whether a replay is on (``replaying``; the frame's state is then the recorded
    one at ``cursor``) and playing, the instant shown (``cursor``; the live time when live), the recording's
    span (``start`` .. ``end``: the live end), the playback speed, how many branches were taken and the
    ghost (None when there is none)."""

    replaying: bool
    playing: bool
    cursor: float
    start: float
    end: float
    speed: float
    branches: int
    ghost: GhostView | None = None


class Timeline:
    """The replay and the ghost of one robot's loop; only the loop's stepping thread uses it."""

    def __init__(self) -> None:
        self.replay: Replay | None = None
        self.ghost: Ghost | None = None
        self.branches = 0
        self._ghosts = 0
        self.speed = 1.0

    @property
    def replaying(self) -> bool:
        return self.replay is not None

    def clear(self) -> None:
        """A new run (reset, scenario): no replay, no ghost."""
        self.replay = None
        self.ghost = None

    def enter(self, sim: Simulator, paused: bool) -> Replay:
        """The replay (started now from the simulator's recording if none is on)."""
        if self.replay is None:
            self.replay = Replay(sim.history.rows(), was_paused=paused)
        return self.replay

    def leave(self) -> bool:
        """End the replay; returns whether the run was paused before it began (False if no replay was on)."""
        replay, self.replay = self.replay, None
        return replay.was_paused if replay is not None else False

    def branch(self, sim: Simulator, t: float | None) -> float:
        """Restart ``sim`` from the state recorded at t (None: the instant shown, or now when live); the old run
        from that instant on becomes the ghost. Returns the restart time. ValueError (nothing changed) as
        :meth:`Simulator.branch` raises it."""
        if t is None:
            t = self.replay.t if self.replay is not None else sim.t
        rows, n, _steps, _x = sim.restart_point(t)  # checked first: a refused branch changes nothing
        old = rows[n - 1 :]
        sim.branch(t)
        self._ghosts += 1
        self.ghost = Ghost(old, self._ghosts)
        self.branches += 1
        self.replay = None
        return float(old[0, _T])

    def state(self, sim: Simulator, t: float) -> TimelineState:
        """The timeline for a frame at instant ``t`` (the replayed one, or the live time)."""
        ghost = self.ghost.view(t) if self.ghost is not None else None
        r = self.replay
        if r is not None:
            return TimelineState(True, r.playing, r.t, r.start, r.end, r.speed, self.branches, ghost)
        first, last = sim.history.first(), sim.history.last()
        end = float(last[_T]) if last is not None else sim.t
        start = float(first[_T]) if first is not None else end
        return TimelineState(False, False, sim.t, start, end, self.speed, self.branches, ghost)


# ---- the charts: the ghost's columns and the cursor --------------------------------------------------------
def chart_end(cursor: float, live_end: float, window: float) -> float:
    """Where the time charts' data end while replaying: half a window past the cursor, at most the live end (a
    cursor in the last half window shows the live charts)."""
    return min(live_end, cursor + 0.5 * window)


def decorate(views: ViewData, ghost: Ghost | None, cursor: np.ndarray | None, *, readouts: bool = False) -> ViewData:
    """``views`` with the timeline's columns after each time chart's own: the ghost's GHOST_COLUMNS of the chart
    (NaN where the old run has no row, or all NaN without a ghost), then the cursor (NaN but at two rows added at
    the cursor's time, 0 and 1: a vertical line). ``cursor``: the recorded row shown, or None (no cursor).
    ``readouts``: the charts' readouts are the cursor row's values. The x-y chart's robot is moved to the cursor.
    With neither a ghost nor a cursor the views are returned as they are (the charts keep their own columns)."""
    if ghost is None and cursor is None:
        return views
    changes: dict[str, object] = {}
    if views.charts is not None:
        charts = {}
        for name, data in views.charts.items():
            charts[name] = _chart_columns(name, data, ghost, cursor)
        changes["charts"] = charts
    if cursor is not None:
        if readouts:
            changes["readouts"] = {
                name: readout(spec.columns[1:], cursor[[TRACE_FIELDS.index(c) for c in spec.columns[1:]]])
                for name, spec in TIME_CHARTS.items()
            }
        if views.xy is not None:
            xs, ys = (np.array(views.xy[0]), np.array(views.xy[3]))
            xs[-2] = cursor[TRACE_FIELDS.index("x")]
            ys[-2] = cursor[TRACE_FIELDS.index("y")]
            changes["xy"] = (xs, views.xy[1], views.xy[2], ys)
    return dataclasses.replace(views, **changes)  # type: ignore[arg-type]


def _chart_columns(
    name: str, data: tuple[np.ndarray, ...], ghost: Ghost | None, cursor: np.ndarray | None
) -> tuple[np.ndarray, ...]:
    """One chart's columns (t, own series..., ghost series..., cursor), fresh C-contiguous float64 arrays."""
    t = np.asarray(data[0], dtype=np.float64)
    own = [np.asarray(c, dtype=np.float64) for c in data[1:]]
    extra = GHOST_COLUMNS[name]
    if ghost is not None:
        ghosts = ghost.sample(t, extra)
    else:
        ghosts = [np.full(len(t), np.nan) for _ in extra]
    line = np.full(len(t), np.nan)
    if cursor is not None and len(t):
        tc = float(cursor[_T])
        k = int(np.searchsorted(t, tc, side="right"))
        cols = TIME_CHARTS[name].columns[1:]
        at = cursor[[TRACE_FIELDS.index(c) for c in cols]]
        g_at = ghost.sample(np.array([tc]), extra) if ghost is not None else [np.array([np.nan])] * len(extra)
        t = np.insert(t, k, (tc, tc))
        own = [np.insert(v, k, (a, a)) for v, a in zip(own, at.tolist(), strict=True)]
        ghosts = [np.insert(v, k, (float(g[0]), float(g[0]))) for v, g in zip(ghosts, g_at, strict=True)]
        line = np.insert(line, k, (0.0, 1.0))
    return tuple(np.ascontiguousarray(c) for c in (t, *own, *ghosts, line))


class ReplayViews:
    """The views of a replay, prepared in the stepping thread as the live ones are: the recording up to
    :func:`chart_end` (the last ``settings.history`` s of it) by a :class:`ViewPreparer` of its own, a new one
    whenever that end moves back (a thinner's window only slides forwards), and the charts sent again with the
    cursor whenever it moves."""

    def __init__(self) -> None:
        self._prep: ViewPreparer | None = None
        self._end = -math.inf
        self._charts: dict[str, tuple[np.ndarray, ...]] | None = None
        self._shown: tuple[object, ...] | None = None

    def prepare(
        self, replay: Replay, ghost: Ghost | None, goal: Posture, robot: RobotParams, epoch: int, settings: ViewSettings
    ) -> tuple[Trace, ViewData]:
        end = chart_end(replay.t, replay.end, settings.plot_window)
        n = int(searchsorted(replay.times, end + SEEK_TOLERANCE, True))
        first = int(searchsorted(replay.times, end - settings.history, False))
        trace = Trace.adopt(np.array(replay.rows[first:n], dtype=np.float64))
        if self._prep is None or end < self._end:
            self._prep = ViewPreparer()
            self._charts = None
        self._end = end
        views = self._prep.prepare(trace, goal, robot, epoch, settings)
        if views.charts is not None:
            self._charts = views.charts
        key = (replay.index, end, id(ghost), settings)
        if key != self._shown and views.charts is None and self._charts is not None:
            views = dataclasses.replace(views, charts=self._charts)  # the cursor moved: the charts again
        if key == self._shown and views.charts is None:
            return trace, views
        self._shown = key
        return trace, decorate(views, ghost, replay.row, readouts=True)
