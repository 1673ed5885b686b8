"""What the views of one robot show, prepared once per frame where the frame is made.

The loop (:class:`~smr_viz.app.loop.SimLoop`) records the run; at the frames meant to refresh
the plots it hands its recent history to a :class:`ViewPreparer`, which turns it into exactly what
the views send: the time charts' columns (thinned), the x-y chart's series and ranges, the trail's
segments and the robot-like markers' instances, each ``None`` when it did not change since the
last refresh (a robot at rest, a paused run: nothing is re-sent). The views (scene, plots) only
send what they are given. This runs in the one thread that steps every robot, beside viser's
event loop, so its array work uses the compiled helpers of :mod:`smr_viz.arrays` that keep the GIL.

Thinning: viser re-sends whole arrays on each update, so a time chart keeps at most ~MAX_POINTS
rows: per time bucket (:func:`bucket_width`, anchored at t = 0) the rows with the smallest and the
largest value of the chart's spikiest series, so a push survives. A bucket, once complete, never
changes: :class:`WindowThinner` keeps the buckets from one refresh to the next and thins only the
new rows.

Axes: each value axis of a chart has a range kept with hysteresis and ticks labelled here
(:mod:`smr_viz.app.charts`), sent only when they change; each chart has a readout of its series'
current values (a line of text, sent when it changes). The phase trajectory (theta, theta_dot of
the chosen window) for the analysis views is prepared at PHASE_HZ.

This module does not import viser.
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..arrays import (
    argmin_argmax,
    bucket_starts,
    columns_of,
    concat_rows,
    fill_segments,
    gather_columns,
    searchsorted,
)
from ..model import Posture
from ..params import RobotParams
from ..trace import TRACE_FIELDS, Trace
from .charts import Axis, RangeKeeper, axis_within, finite_extent, fmt_value, time_page

__all__ = [
    "PLOT_WINDOW",
    "PLOT_WINDOWS",
    "TRAIL_WINDOW",
    "HISTORY_WINDOW",
    "PHASE_POINTS",
    "ChartAxes",
    "CHART_AXES",
    "readout",
    "MAX_POINTS",
    "TRAIL_SEGMENTS",
    "MAX_MARKERS",
    "ChartSpec",
    "TIME_CHARTS",
    "ViewSettings",
    "ViewData",
    "ViewPreparer",
    "WindowThinner",
    "window",
    "bucket_width",
    "xy_ranges",
    "xy_series",
    "trail_segments",
    "marker_rows",
    "marker_gap",
    "marker_instances",
    "quat_yaw",
    "quat_pitch",
    "quat_mul",
    "wheel_angles",
]

PLOT_WINDOW = 20.0  # s of history the time charts show by default
PLOT_WINDOWS: tuple[float, ...] = (10.0, 20.0, 60.0)  # the windows a user may choose
HISTORY_WINDOW = max(PLOT_WINDOWS)  # s of history a robot's loop keeps
TRAIL_WINDOW = 30.0  # s of path the trail and the x-y chart show at least (longer with a longer plot window)
MAX_POINTS = 400  # rows of a time chart at most (about; see WindowThinner)
PHASE_POINTS = 240  # (theta, theta_dot) points of the phase trajectory at most
TRAIL_SEGMENTS = 600
TRAIL_HEIGHT = 0.004  # m above the ground
MAX_MARKERS = 60


# ---- rotations (unit quaternions w, x, y, z) -------------------------------------------------
def quat_yaw(psi: float) -> np.ndarray:
    """Rotation by psi about +z."""
    return np.array([math.cos(0.5 * psi), 0.0, 0.0, math.sin(0.5 * psi)])


def quat_pitch(a: float) -> np.ndarray:
    """Rotation by a about +y (the axle)."""
    return np.array([math.cos(0.5 * a), 0.0, math.sin(0.5 * a), 0.0])


def quat_mul(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Hamilton product q p (rotate by p, then by q)."""
    w1, x1, y1, z1 = q
    w2, x2, y2, z2 = p
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def wheel_angles(varphi: float, psi: float, robot: RobotParams) -> tuple[float, float]:
    """(phi1, phi2) = varphi +- (l / (2 r)) psi: the rolling angles of the right and left wheel (Lemma 1, eq. 2)."""
    d = 0.5 * robot.l / robot.r * psi
    return varphi + d, varphi - d


# ---- the time charts ---------------------------------------------------------------------------
@dataclass(frozen=True)
class ChartSpec:
    """A time chart: its trace columns (the first is t) and the series its thinning keeps the spikes of."""

    columns: tuple[str, ...]
    spike: str


TIME_CHARTS: dict[str, ChartSpec] = {
    "theta": ChartSpec(("t", "theta", "theta_dot"), "theta_dot"),
    "inputs": ChartSpec(("t", "u1", "u2", "tau1", "tau2"), "u1"),
    "lyapunov": ChartSpec(("t", "E_c", "F"), "E_c"),
}


@dataclass(frozen=True)
class ChartAxes:
    """The value axes of a time chart: per axis (scale key, the trace columns on it, its floor, whether its
    range holds 0). The first axis is drawn on the left, a second on the right."""

    axes: tuple[tuple[str, tuple[str, ...], float, bool], ...]


# theta and theta_dot on their own axes (a large rate would flatten the angle on a shared one); the inputs on
# one axis (tau1, tau2 count only while shown); E_c (eq. 16, near h g = 44 J for the paper's robot) and F
# (eq. 23, from its start down to 0) on their own axes. Floors: the smallest half-range drawn.
CHART_AXES: dict[str, ChartAxes] = {
    "theta": ChartAxes((("y", ("theta",), 0.01, True), ("rate", ("theta_dot",), 0.05, True))),
    "inputs": ChartAxes((("y", ("u1", "u2", "tau1", "tau2"), 0.5, True),)),
    "lyapunov": ChartAxes((("y", ("E_c",), 0.05, False), ("F", ("F",), 0.01, True))),
}
_UNITS = {"theta": "rad", "theta_dot": "rad/s", "u1": "N m", "u2": "N m", "tau1": "N m", "tau2": "N m",
          "E_c": "J", "F": "m\u00b2"}  # fmt: skip
_SYMBOLS = {"theta": "\u03b8", "theta_dot": "\u03b8\u0307", "u1": "u1", "u2": "u2", "tau1": "\u03c41",
            "tau2": "\u03c42", "E_c": "E_c", "F": "F"}  # fmt: skip


def readout(columns: tuple[str, ...], row: np.ndarray) -> str:
    """The current values of a chart's series, one line: "θ = +0.0123 rad · θ̇ = −0.301 rad/s"."""
    return " \u00b7 ".join(
        f"{_SYMBOLS[c]} = {fmt_value(float(v))} {_UNITS[c]}" for c, v in zip(columns, row.tolist(), strict=True)
    )


def window(trace: Trace, t_end: float, span: float = PLOT_WINDOW) -> np.ndarray:
    """Rows of ``trace`` in [t_end - span, t_end] (a view: a trace's times never decrease)."""
    rows = trace.data
    return rows[searchsorted(rows[:, 0], t_end - span - 1e-9, False) :]


def bucket_width(span: float, max_points: int = MAX_POINTS, plot_window: float = PLOT_WINDOW) -> float:
    """The time bucket (s) of the thinning for a window of ``plot_window`` s whose rows span ``span`` s.

    plot_window / (max_points / 2) (a full window: max_points / 2 buckets, two rows each), halved while
    the span holds fewer than max_points / 4 buckets (a young run), so a window keeps max_points / 2 to
    max_points rows. It changes only while the run is younger than the window.
    """
    width = plot_window / (max_points // 2)
    for _ in range(40):
        if span >= width * (max_points // 4):
            break
        width /= 2
    return width


def _extremes(v: np.ndarray, a: int, b: int) -> list[int]:
    """The rows of the smallest and the largest v in [a, b) (first occurrences), in order, once each."""
    lo, hi = argmin_argmax(v, a, b)
    return [lo] if lo == hi else [min(lo, hi), max(lo, hi)]


class WindowThinner:
    """The thinned rows of a sliding chart window, computed from the new rows only.

    :meth:`update` returns the window's ``columns`` (a C-contiguous [column, row] float64 block) at
    the rows a full thinning keeps: all rows if there are at most ``max_points``, else the first and
    the last row and, per bucket of :func:`bucket_width` s, the row of the smallest and of the
    largest ``column`` (the first of equal ones). A bucket strictly between the window's first
    (partly cut off) and last (still filling) bucket has all its rows in the window and never changes
    (a trace's times never decrease), so its kept rows are remembered until it leaves the window; a
    new epoch (reset, scenario) or bucket width starts over.
    """

    def __init__(self, column: str, columns: tuple[str, ...], max_points: int = MAX_POINTS) -> None:
        self._col = TRACE_FIELDS.index(column)
        self._cols = np.array([TRACE_FIELDS.index(c) for c in columns], dtype=np.intp)
        self.max_points = max_points
        self._key: tuple[int, float] | None = None
        self._ids = np.zeros(0)  # bucket number of each remembered row (non-decreasing)
        self._rows = np.zeros((0, len(self._cols)))  # the remembered rows' columns
        self._done = -math.inf  # buckets up to this number are remembered (or were complete and dropped)

    def update(self, rows: np.ndarray, epoch: int, buckets: tuple[float, np.ndarray, np.ndarray]) -> np.ndarray:
        """``rows``: the window; ``buckets``: (width, first row, number) of its buckets (the same for every
        chart of the window: :func:`bucket_width` of its span and :func:`smr_viz.arrays.bucket_starts`)."""
        n = len(rows)
        if n <= self.max_points:
            self._key = None
            return gather_columns(rows, self._cols)
        width, starts, ids = buckets
        if (epoch, width) != self._key:
            self._key = (epoch, width)
            self._ids, self._rows, self._done = self._ids[:0], self._rows[:0], -math.inf
        v = rows[:, self._col]
        cols = self._cols
        m = len(starts)
        # remembered buckets that are now the first one (partly cut off) or gone
        drop = searchsorted(self._ids, ids[0], True)
        if drop:
            self._ids, self._rows = self._ids[drop:], self._rows[drop:]
        # buckets completed since the last update (not the first, not the last)
        j0 = max(1, searchsorted(ids, self._done, True))
        if j0 < m - 1:
            new: list[int] = []
            counts: list[int] = []
            for a, b in itertools.pairwise(starts[j0:m].tolist()):
                kept = _extremes(v, a, b)
                new += kept
                counts.append(len(kept))
            self._rows = concat_rows(self._rows, rows[new][:, cols])
            self._ids = np.concatenate((self._ids, np.repeat(ids[j0 : m - 1], counts)))
        if m == 1:  # one bucket holds the whole window
            return np.ascontiguousarray(rows[sorted({0, n - 1, *_extremes(v, 0, n)})][:, cols].T)
        self._done = max(self._done, float(ids[m - 2]))
        head = sorted({0, *_extremes(v, 0, int(starts[1]))})
        tail = sorted({n - 1, *_extremes(v, int(starts[m - 1]), n)})
        edges = rows[head + tail][:, cols]
        return columns_of(edges[: len(head)], self._rows, edges[len(head) :])


# ---- the x-y chart -------------------------------------------------------------------------------
@functools.lru_cache(maxsize=64)
def _evenly(n: int, max_points: int) -> np.ndarray:
    """max_points row indices spread evenly over n > max_points rows (first and last included; the step
    exceeds 1, so the rounded indices increase strictly: no repeats to drop)."""
    idx = np.linspace(0, n - 1, max_points).round().astype(np.intp)
    idx.setflags(write=False)
    return idx


def xy_ranges(
    xs: np.ndarray, ys: np.ndarray, goal: Posture, margin: float = 0.5
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Square chart ranges (rounded out to 0.5 m) that hold the path and the goal."""
    x0, x1 = min(float(xs.min()), goal.x) - margin, max(float(xs.max()), goal.x) + margin
    y0, y1 = min(float(ys.min()), goal.y) - margin, max(float(ys.max()), goal.y) + margin
    half = max(x1 - x0, y1 - y0, 2.0) / 2
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2

    def rounded(c: float) -> tuple[float, float]:
        return math.floor(2 * (c - half)) / 2, math.ceil(2 * (c + half)) / 2

    return rounded(cx), rounded(cy)


def xy_series(
    trace: Trace, goal: Posture
) -> tuple[tuple[np.ndarray, ...], tuple[tuple[float, float], tuple[float, float]]]:
    """The x-y chart's four series (path x, path y, goal, robot) and its ranges.

    One aligned uPlot: the goal (a dot and a short heading stroke) and the robot are extra rows with
    NaN in the other series (the canvas skips NaN points). uPlot finds the drawn index range by
    bisecting the x data as if sorted; sentinel rows at the ends of the x range (NaN in every series)
    make that exact: first row = min, last = max. Columns: [x0 sentinel, path..., goal, goal heading
    stroke, robot, x1 sentinel], one C-contiguous block, so each series is a contiguous row.
    """
    rows = trace.data
    if len(rows) > MAX_POINTS:
        idx = _evenly(len(rows), MAX_POINTS)
        xs, ys = rows[idx, 1], rows[idx, 2]
    else:
        xs, ys = rows[:, 1], rows[:, 2]
    ranges = xy_ranges(xs, ys, goal)
    (x0, x1), _ = ranges
    stroke = min(0.4, 0.08 * (x1 - x0))  # inside the 0.5 m margin of xy_ranges
    m = len(xs)
    data = np.full((4, m + 5), np.nan)
    data[0, 0], data[0, m + 4] = x0, x1
    data[0, 1 : m + 1] = xs
    data[0, m + 1 : m + 4] = (goal.x, goal.x + stroke * math.cos(goal.psi), xs[-1])
    data[1, 1 : m + 1] = ys
    data[2, m + 1 : m + 3] = (goal.y, goal.y + stroke * math.sin(goal.psi))
    data[3, m + 3] = ys[-1]
    return tuple(data), ranges


# ---- the trail and the robot-like markers ------------------------------------------------------------
@functools.lru_cache(maxsize=8)
def _trail_index(n: int) -> np.ndarray:
    """min(n, TRAIL_SEGMENTS + 1) row indices spread evenly over n rows (first and last included)."""
    idx = np.linspace(0, n - 1, min(n, TRAIL_SEGMENTS + 1)).round().astype(int)
    idx.setflags(write=False)
    return idx


def trail_segments(xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """The trail as TRAIL_SEGMENTS line segments (float32, [segment, end, xyz]) through up to
    TRAIL_SEGMENTS + 1 points spread evenly over the path; unused segments are degenerate at its start."""
    seg = np.empty((TRAIL_SEGMENTS, 2, 3), dtype=np.float32)
    fill_segments(xs, ys, _trail_index(len(xs)), TRAIL_HEIGHT, seg)
    return seg


def marker_gap(robot: RobotParams) -> float:
    """The least distance (m) between two markers: the robot's footprint and a tenth more, so that markers
    never overlap into a blur (a robot turning on the spot leaves none)."""
    return 1.1 * max(2.0 * robot.r, robot.l, 0.2)


def marker_rows(trace: Trace, interval: float, robot: RobotParams) -> np.ndarray:
    """Row indices of the robot-like markers: the first row at (or within half an interval after) each
    multiple of ``interval`` s, without markers closer than :func:`marker_gap` to the previous one or to
    the robot itself (a robot at rest leaves one), the last MAX_MARKERS of them.

    One pass over the change points of floor(t / interval) (a trace's times never decrease), in plain floats.
    """
    t = trace["t"]
    if len(t) == 0:
        return np.zeros(0, dtype=np.int64)
    k = np.floor(t / interval + 1e-9)
    first = np.flatnonzero(k[1:] != k[:-1]) + 1
    first = np.concatenate((np.zeros(1, dtype=first.dtype), first))
    first = first[t[first] - k[first] * interval < 0.5 * interval]
    gap = marker_gap(robot)
    xs, ys = trace["x"], trace["y"]
    cx, cy = xs[first].tolist(), ys[first].tolist()

    def apart(x1: float, y1: float, x2: float, y2: float) -> bool:
        return math.hypot(x1 - x2, y1 - y2) > gap

    keep: list[int] = []
    for j in range(len(cx)):
        if not keep or apart(cx[j], cy[j], cx[keep[-1]], cy[keep[-1]]):
            keep.append(j)
    lx, ly = float(xs[-1]), float(ys[-1])
    while keep and not apart(cx[keep[-1]], cy[keep[-1]], lx, ly):
        keep.pop()
    return first[keep][-MAX_MARKERS:].astype(np.int64)


def marker_instances(trace: Trace, rows: np.ndarray, robot: RobotParams) -> tuple[np.ndarray, ...]:
    """(wxyz, positions, scales) of the MAX_MARKERS instances of the markers' batched mesh (float32): the poses
    at ``rows``, the unused instances at scale 0. Only these arrays change, so a new marker neither
    re-creates the node nor blinks."""
    m = len(rows)
    wxyz = np.tile(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32), (MAX_MARKERS, 1))
    pos = np.zeros((MAX_MARKERS, 3), dtype=np.float32)
    scales = np.zeros(MAX_MARKERS, dtype=np.float32)
    if m:
        psis, ths = trace["psi"][rows], trace["theta"][rows]
        wxyz[:m] = [quat_mul(quat_yaw(a), quat_pitch(b)) for a, b in zip(psis, ths, strict=True)]
        pos[:m] = np.stack([trace["x"][rows], trace["y"][rows], np.full(m, robot.r)], axis=1)
        scales[:m] = 1.0
    return wxyz, pos, scales


# ---- one frame's views ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class ViewSettings:
    """What the user chose to see: markers and their interval, the trail, the time charts' window (one of
    PLOT_WINDOWS, s) and whether the input chart shows the wheel torques tau1, tau2."""

    markers: bool = True
    marker_interval: float = 1.0
    trail: bool = True
    plot_window: float = PLOT_WINDOW
    show_tau: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.marker_interval) and self.marker_interval > 0):
            raise ValueError(f"marker interval = {self.marker_interval!r} is not allowed: it must be positive")
        if self.plot_window not in PLOT_WINDOWS:
            raise ValueError(
                f"plot window = {self.plot_window!r} s is not offered; choose one of "
                + ", ".join(f"{w:g}" for w in PLOT_WINDOWS)
            )

    @property
    def history(self) -> float:
        """The seconds of history the views need: the charts' window, and at least TRAIL_WINDOW of path."""
        return max(self.plot_window, TRAIL_WINDOW)


@dataclass(frozen=True)
class ViewData:
    """What the views send at a refresh; ``None`` where nothing changed since the last refresh.

    ``axes``: per time chart whose ranges changed, its :class:`~smr_viz.app.charts.Axis` of time (the
    chart's page, :func:`~smr_viz.app.charts.time_page`) and per value axis of CHART_AXES (and "xy": the x
    and y axes of the x-y chart); ``readouts``: per chart, the line of its
    current values, where it changed; ``phase``: (theta, theta_dot) of the window, at most PHASE_POINTS
    rows, at PHASE_EVERY refreshes (for the analysis views); ``epoch``: the run's.
    """

    charts: dict[str, tuple[np.ndarray, ...]] | None = None
    xy: tuple[np.ndarray, ...] | None = None
    xy_ranges: tuple[tuple[float, float], tuple[float, float]] | None = None
    trail: np.ndarray | None = None
    markers: tuple[np.ndarray, ...] | None = None
    settings: ViewSettings = field(default_factory=ViewSettings)
    axes: dict[str, tuple[Axis, ...]] | None = None
    readouts: dict[str, str] | None = None
    phase: tuple[np.ndarray, np.ndarray] | None = None
    epoch: int = 0
    # the other runs drawn over the robot's own (a duel's robot, the previous run: smr_viz.app.overlays), whose
    # series follow the robot's in ``charts`` and ``xy``
    overlays: tuple[Any, ...] = ()


PHASE_EVERY = 5  # refreshes per phase trajectory (2 Hz at the default 10 Hz of the plots)


class ViewPreparer:
    """Turns a refresh's recent history into :class:`ViewData`, remembering what was sent last."""

    def __init__(self) -> None:
        self._thinners = {name: WindowThinner(spec.spike, spec.columns) for name, spec in TIME_CHARTS.items()}
        self._keepers = {
            name: tuple(RangeKeeper(floor, zero=zero) for _key, _cols, floor, zero in spec.axes)
            for name, spec in CHART_AXES.items()
        }
        self._chart_key: tuple[object, ...] | None = None
        self._trail_key: tuple[object, ...] | None = None
        self._marker_key: tuple[object, ...] | None = None
        self._ranges: tuple[tuple[float, float], tuple[float, float]] | None = None
        self._readouts: dict[str, str] = {}
        self._refreshes = 0
        self._phase_key: tuple[object, ...] | None = None
        self._page: tuple[float, float] | None = None
        self._time_axis: Axis | None = None

    def prepare(self, trace: Trace, goal: Posture, robot: RobotParams, epoch: int, settings: ViewSettings) -> ViewData:
        self._refreshes += 1
        if len(trace) == 0:
            return ViewData(settings=settings, epoch=epoch)
        rows = trace.data
        t_end = float(rows[-1, 0])
        charts = xy = ranges = trail = markers = axes = readouts = phase = None
        key = (epoch, t_end, len(rows), goal, settings.plot_window, settings.show_tau)
        if key != self._chart_key:  # else paused or at rest: the charts hold what they show
            self._chart_key = key
            recent = window(trace, t_end, settings.plot_window)
            if len(recent) > MAX_POINTS:
                t = recent[:, 0]
                width = bucket_width(float(t[-1] - t[0]), MAX_POINTS, settings.plot_window)
                buckets = (width, *bucket_starts(t, width))
            else:
                buckets = (0.0, np.zeros(0, dtype=np.intp), np.zeros(0))
            charts = {name: tuple(th.update(recent, epoch, buckets)) for name, th in self._thinners.items()}
            axes = self._axes(charts, settings, time_page(t_end, settings.plot_window))
            readouts = self._readout(rows[-1])
            xy, new_ranges = xy_series(trace, goal)
            if new_ranges != self._ranges:
                self._ranges = ranges = new_ranges
                (x0, x1), (y0, y1) = new_ranges
                axes = dict(axes or {})
                axes["xy"] = (axis_within(x0, x1), axis_within(y0, y1))
        if settings.trail:
            xs, ys = trace["x"], trace["y"]
            # the path in the window did not change (a robot at rest, or paused): nothing to resend
            tkey = (epoch, len(xs), float(xs[0]), float(ys[0]), float(xs[-1]), float(ys[-1]))
            if tkey != self._trail_key:
                self._trail_key = tkey
                trail = trail_segments(xs, ys)
        if settings.markers:
            picked = marker_rows(trace, settings.marker_interval, robot)
            mkey = (epoch, settings.marker_interval, tuple(trace["t"][picked].tolist()))
            if mkey != self._marker_key:
                self._marker_key = mkey
                markers = marker_instances(trace, picked, robot)
        pkey = (epoch, t_end, len(rows), settings.plot_window)
        if pkey != self._phase_key and (self._refreshes % PHASE_EVERY == 1 or self._phase_key is None
                                        or self._phase_key[0] != epoch):  # fmt: skip
            self._phase_key = pkey
            phase = phase_trajectory(window(trace, t_end, settings.plot_window))
        return ViewData(charts, xy, ranges, trail, markers, settings, axes, readouts, phase, epoch)

    def _axes(
        self, charts: dict[str, tuple[np.ndarray, ...]], settings: ViewSettings, page: tuple[float, float]
    ) -> dict[str, tuple[Axis, ...]] | None:
        """The axes of the time charts whose ranges changed: (time, *values) of each such chart."""
        out: dict[str, tuple[Axis, ...]] = {}
        new_page = page != self._page or self._time_axis is None
        if new_page:
            self._page = page
            self._time_axis = axis_within(*page)
        time_axis = self._time_axis
        assert time_axis is not None
        for name, spec in CHART_AXES.items():
            data = charts[name]
            columns = TIME_CHARTS[name].columns
            changed = new_page
            for keeper, (_scale, cols, _floor, _zero) in zip(self._keepers[name], spec.axes, strict=True):
                shown = [c for c in cols if settings.show_tau or c not in ("tau1", "tau2")]
                lo, hi = finite_extent(*(data[columns.index(c)] for c in shown))
                changed = keeper.update(lo, hi) is not None or changed
            if changed:
                out[name] = (time_axis, *(k.axis for k in self._keepers[name] if k.axis is not None))
        return out or None

    def _readout(self, row: np.ndarray) -> dict[str, str] | None:
        """The charts' readouts that changed since they were last sent."""
        out: dict[str, str] = {}
        for name, spec in TIME_CHARTS.items():
            cols = spec.columns[1:]
            text = readout(cols, row[[TRACE_FIELDS.index(c) for c in cols]])
            if self._readouts.get(name) != text:
                self._readouts[name] = out[name] = text
        return out or None

    def forget(self) -> None:
        """Send everything again at the next refresh (a view was rebuilt)."""
        self._chart_key = self._trail_key = self._marker_key = self._ranges = self._phase_key = self._page = None
        self._time_axis = None
        self._readouts = {}
        for keepers in self._keepers.values():
            for k in keepers:
                k.reset()


def phase_trajectory(rows: np.ndarray, max_points: int = PHASE_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """(theta, theta_dot) of ``rows`` (trace rows), at most ``max_points`` of them spread evenly, the last
    row included (fresh C-contiguous float64 arrays)."""
    n = len(rows)
    idx = _evenly(n, max_points) if n > max_points else slice(None)
    th = np.ascontiguousarray(rows[idx, TRACE_FIELDS.index("theta")], dtype=np.float64)
    thd = np.ascontiguousarray(rows[idx, TRACE_FIELDS.index("theta_dot")], dtype=np.float64)
    return th, thd


__all__ += ["phase_trajectory", "PHASE_EVERY"]
