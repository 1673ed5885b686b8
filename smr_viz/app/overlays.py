"""Other runs drawn over a robot's own in its charts: a duel's second robot, the previous run (before / after).

The loop's :class:`~smr_viz.app.frames.ViewPreparer` prepares a robot's own views; when the robot is
compared with other runs (:mod:`smr_viz.app.rival`), :class:`OverlayPreparer` adds theirs to the same
charts: each time chart gets the other runs' series (:data:`OVERLAY_COLUMNS`) on one time column, the
x-y chart their paths and robots, the value axes ranges that hold every series, and each chart's readout
a line per run. The runs are sampled at different instants (a thinned window each, another run's
times), so the charts' time column is the union of their times and each series is its run's polyline
read at those times (linear between its own samples, which the union holds: the line drawn is the
one its own samples make), NaN outside the run's span (uPlot leaves those points out).

The scene's paths of the other runs (their trails) are prepared here too. This module does not import
viser; it runs where the frame is made (the stepping thread), on arrays of a few thousand numbers at
the plots' rate, and only while a run is compared.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..arrays import bucket_starts, searchsorted
from ..model import Posture
from ..trace import TRACE_FIELDS, Trace
from .charts import Axis, RangeKeeper, axis_within, finite_extent, time_page
from .frames import (
    CHART_AXES,
    MAX_POINTS,
    TIME_CHARTS,
    ViewData,
    ViewSettings,
    WindowThinner,
    bucket_width,
    readout,
    trail_segments,
    xy_ranges,
)

__all__ = [
    "OverlayStyle",
    "Overlay",
    "OVERLAY_COLUMNS",
    "OverlayPreparer",
    "merge_columns",
    "chart_columns",
    "overlay_series",
    "xy_overlay_series",
    "OWN_COLOR",
    "RIVAL_COLOR",
]

OWN_COLOR = "#1f5fb4"  # robot A in the charts during a duel (its body's blue)
RIVAL_COLOR = "#e0590b"  # robot B: its body, trail and series
FADE = "59"  # the alpha (hex, about 35 %) of the previous run's series
DASH = (6, 3)  # the second series of a chart when the colours name the runs (a duel)

# the series another run adds to each time chart (they hold the chart's spike column, which the thinning keeps)
OVERLAY_COLUMNS: dict[str, tuple[str, ...]] = {
    "theta": ("theta", "theta_dot"),
    "inputs": ("u1", "u2"),
    "lyapunov": ("E_c", "F"),
}


@dataclass(frozen=True)
class OverlayStyle:
    """How the charts draw another run: ``key`` names it in the legend ("B", "before"), ``label`` in full
    ("B: LQR baseline"); ``color``: one colour for all its series (a duel's robot), or None for the robot's
    own colours; ``faded``: drawn pale and thin (the previous run)."""

    key: str
    label: str
    color: str | None = None
    faded: bool = False


@dataclass(frozen=True)
class Overlay:
    """Another run to draw: its style, its recorded history and a number that changes when the run restarts."""

    style: OverlayStyle
    trace: Trace
    epoch: int


def _faded(color: str) -> str:
    return f"{color}{FADE}" if color.startswith("#") and len(color) == 7 else color


def overlay_series(
    name: str, own: tuple[dict[str, Any], ...], styles: tuple[OverlayStyle, ...]
) -> tuple[dict[str, Any], ...]:
    """uPlot's series of time chart ``name`` (after the time column) for the robot's own series ``own`` (one per
    column of the chart) with the other runs of ``styles``, in the order of :func:`chart_columns`. In a duel the
    colours name the robots (A blue, B orange; a chart's second quantity dashed) and the labels start with
    "A " and "B "; the previous run is drawn in the robot's own colours, pale and thin, labelled "before"."""
    duel = any(not st.faded for st in styles)
    cols = TIME_CHARTS[name].columns[1:]
    second = OVERLAY_COLUMNS[name][1]
    out: list[dict[str, Any]] = []
    for c, series in zip(cols, own, strict=True):
        if duel:
            dash = DASH if c == second else (1, 3) if "dash" in series else None
            series = {**series, "label": f"A {series['label']}", "stroke": OWN_COLOR}
            series.pop("dash", None)
            if dash is not None:
                series["dash"] = dash
        out.append(series)
    for st in styles:
        for c in OVERLAY_COLUMNS[name]:
            base = own[cols.index(c)]
            stroke = st.color or base["stroke"]
            series = {
                "label": f"{st.key} {base['label']}",
                "stroke": _faded(stroke) if st.faded else stroke,
                "width": 1.2 if st.faded else 1.5,
                "scale": base["scale"],
            }
            if st.color is not None and c == second:
                series["dash"] = DASH
            out.append(series)
    return tuple(out)


def xy_overlay_series(own: tuple[dict[str, Any], ...], styles: tuple[OverlayStyle, ...]) -> tuple[dict[str, Any], ...]:
    """The x-y chart's series (x, path, goal, robot: ``own``) with a path and a robot per other run (the x-y block of
    :meth:`OverlayPreparer.merge`)."""
    duel = any(not st.faded for st in styles)
    x, path, goal, robot = own
    if duel:
        path = {**path, "label": "A path", "stroke": OWN_COLOR}
        robot = {**robot, "label": "A", "stroke": OWN_COLOR, "points": {**robot["points"], "fill": OWN_COLOR}}
    out = [x, path, goal, robot]
    for st in styles:
        color = st.color or own[1]["stroke"]
        color = _faded(color) if st.faded else color
        out.append({"label": f"{st.key} path", "stroke": color, "width": 1.2 if st.faded else 1.5})
        out.append({"label": st.key, "stroke": color, "width": 0, "points": {"show": True, "size": 9, "fill": color}})
    return tuple(out)


def chart_columns(name: str, styles: tuple[OverlayStyle, ...]) -> tuple[str, ...]:
    """The value columns of time chart ``name`` with the runs of ``styles`` drawn over the robot's own, as
    "column" (the robot's) and "KEY:column" (another run's), in the order of the merged data."""
    own = TIME_CHARTS[name].columns[1:]
    return (*own, *(f"{s.key}:{c}" for s in styles for c in OVERLAY_COLUMNS[name]))


def merge_columns(blocks: list[np.ndarray]) -> np.ndarray:
    """One chart block from several: row 0 the sorted union of their times (row 0 of each), then every value row
    of each block in order, read at those times (linear between the block's own times, NaN outside its span)."""
    times = [b[0] for b in blocks if b.shape[1]]
    t = np.unique(np.concatenate(times)) if times else np.zeros(0)
    out = np.full((1 + sum(len(b) - 1 for b in blocks), len(t)), np.nan)
    out[0] = t
    j = 1
    for b in blocks:
        for row in b[1:]:
            if b.shape[1]:
                out[j] = np.interp(t, b[0], row, left=np.nan, right=np.nan)
            j += 1
    return out


def _span(trace: Trace, lo: float, hi: float) -> np.ndarray:
    rows = trace.data
    t = rows[:, 0]
    return rows[searchsorted(t, lo - 1e-9, False) : searchsorted(t, hi + 1e-9, True)]


def _evenly(n: int, m: int) -> np.ndarray:
    return np.linspace(0, n - 1, m).round().astype(np.intp) if n > m else np.arange(n)


class OverlayPreparer:
    """Adds other runs to a robot's :class:`~smr_viz.app.frames.ViewData` (module docstring), remembering what
    was sent last; a new set of styles starts over (every chart and axis sent again)."""

    def __init__(self) -> None:
        self.styles: tuple[OverlayStyle, ...] = ()
        self._reset()

    def _reset(self) -> None:
        self._own: dict[str, np.ndarray] = {}  # the robot's own thinned chart blocks, the last ones sent
        self._own_count = 0  # how many times they were sent
        self._own_xy: np.ndarray | None = None
        self._thinners: dict[tuple[str, str], WindowThinner] = {}
        self._keepers = {
            name: tuple(RangeKeeper(floor, zero=zero) for _key, _cols, floor, zero in spec.axes)
            for name, spec in CHART_AXES.items()
        }
        self._page: tuple[float, float] | None = None
        self._key: tuple[object, ...] | None = None
        self._ranges: tuple[tuple[float, float], tuple[float, float]] | None = None
        self._readouts: dict[str, str] = {}
        self._trail_keys: dict[str, tuple[object, ...]] = {}

    def restyle(self, styles: tuple[OverlayStyle, ...]) -> bool:
        """Take the styles of the runs drawn from now on; True if they changed (all is sent again)."""
        if styles == self.styles:
            return False
        self.styles = styles
        self._reset()
        return True

    def merge(
        self, views: ViewData, own: Trace, others: list[Overlay], goal: Posture, clock: float
    ) -> tuple[ViewData, dict[str, np.ndarray]]:
        """``views`` (the robot's own, from its trace ``own``) with the ``others`` drawn over it, their styles
        :attr:`styles`; ``clock``: the time the charts' page follows (a duel's robot may run on after the robot
        stopped). Also returns the scene trail of each other run whose path changed (by style key)."""
        settings = views.settings
        if views.charts is not None:
            self._own = {name: np.asarray(block) for name, block in views.charts.items()}
            self._own_count += 1
        if views.xy is not None:
            self._own_xy = np.asarray(views.xy)
        trails = self._trails(others, clock, settings)
        if not self._own or self._own_xy is None or len(own) == 0:
            return views, trails  # the robot's own views only (nothing of its own to draw the others over yet)
        page = time_page(clock, settings.plot_window)
        key = (
            self._own_count,
            tuple((o.style.key, o.epoch, len(o.trace), float(o.trace.data[-1, 0]) if len(o.trace) else 0.0)
                  for o in others),
            page, settings.plot_window, settings.show_tau,
        )  # fmt: skip
        if key == self._key:
            return replace(views, charts=None, xy=None, xy_ranges=None, axes=None, readouts=None,
                           overlays=self.styles), trails  # fmt: skip
        self._key = key
        charts: dict[str, tuple[np.ndarray, ...]] = {}
        for name in TIME_CHARTS:
            blocks = [np.asarray(self._own[name])]
            for o in others:
                blocks.append(self._thinned(name, o, page, settings.plot_window))
            charts[name] = tuple(merge_columns(blocks))
        axes = self._axes(charts, settings, page)
        readouts = self._readout(own, others, clock)
        xy, ranges = self._xy(others, goal, clock)
        if ranges is not None:
            (x0, x1), (y0, y1) = ranges
            axes = dict(axes or {})
            axes["xy"] = (axis_within(x0, x1), axis_within(y0, y1))
        return replace(views, charts=charts, xy=xy, xy_ranges=ranges, axes=axes, readouts=readouts,
                       overlays=self.styles), trails  # fmt: skip

    # ---- the time charts ---------------------------------------------------------------------------------
    def _thinned(self, name: str, o: Overlay, page: tuple[float, float], plot_window: float) -> np.ndarray:
        """The other run's rows of the page, thinned as the robot's own ([t, *columns in _SHOWN order])."""
        rows = _span(o.trace, *page)
        cols = ("t", *OVERLAY_COLUMNS[name])
        th = self._thinners.get((o.style.key, name))
        if th is None:
            th = self._thinners[(o.style.key, name)] = WindowThinner(TIME_CHARTS[name].spike, cols)
        if len(rows) > MAX_POINTS:
            t = rows[:, 0]
            width = bucket_width(float(t[-1] - t[0]), MAX_POINTS, plot_window)
            buckets = (width, *bucket_starts(t, width))
        else:
            buckets = (0.0, np.zeros(0, dtype=np.intp), np.zeros(0))
        return np.asarray(th.update(rows, o.epoch, buckets))

    def _axes(
        self, charts: dict[str, tuple[np.ndarray, ...]], settings: ViewSettings, page: tuple[float, float]
    ) -> dict[str, tuple[Axis, ...]] | None:
        out: dict[str, tuple[Axis, ...]] = {}
        new_page = page != self._page
        self._page = page
        time_axis = axis_within(*page)
        for name, spec in CHART_AXES.items():
            names = chart_columns(name, self.styles)
            data = charts[name]
            changed = new_page
            for keeper, (_scale, cols, _floor, _zero) in zip(self._keepers[name], spec.axes, strict=True):
                shown = [c for c in cols if settings.show_tau or c not in ("tau1", "tau2")]
                rows = [data[1 + j] for j, n in enumerate(names) if n.rpartition(":")[2] in shown]
                lo, hi = finite_extent(*rows)
                changed = keeper.update(lo, hi) is not None or changed
            if changed and all(k.axis is not None for k in self._keepers[name]):
                out[name] = (time_axis, *(k.axis for k in self._keepers[name] if k.axis is not None))
        return out or None

    def _readout(self, own: Trace, others: list[Overlay], clock: float) -> dict[str, str] | None:
        """Per chart, a line for the robot and one for each other run (its values at the robot's time, or its last)."""
        out: dict[str, str] = {}
        t_own = float(own.data[-1, 0])
        for name in TIME_CHARTS:
            cols = TIME_CHARTS[name].columns[1:]
            lines = []
            own_row = own.data[-1]
            own_text = readout(cols, own_row[[TRACE_FIELDS.index(c) for c in cols]])
            lines.append(f"{'A: ' if any(not s.faded for s in self.styles) else ''}{own_text}")
            for o in others:
                if len(o.trace) == 0:
                    continue
                t = o.trace.data[:, 0]
                at = t_own if o.style.faded else clock
                i = min(max(searchsorted(t, at + 1e-9, True) - 1, 0), len(t) - 1)
                row = o.trace.data[i]
                shown = OVERLAY_COLUMNS[name]
                lines.append(f"{o.style.key}: " + readout(shown, row[[TRACE_FIELDS.index(c) for c in shown]]))
            text = "  \n".join(lines)
            if self._readouts.get(name) != text:
                self._readouts[name] = out[name] = text
        return out or None

    # ---- the x-y chart -----------------------------------------------------------------------------------
    def _xy(
        self, others: list[Overlay], goal: Posture, clock: float
    ) -> tuple[tuple[np.ndarray, ...], tuple[tuple[float, float], tuple[float, float]] | None]:
        """The x-y block with each other run's path and robot added (rows: x, own path, goal, own robot, then a
        path and a robot per run), its x sentinels at the ranges that hold every path; the ranges if changed."""
        own = self._own_xy
        assert own is not None
        inner = own[:, 1:-1]  # the robot's own columns without the sentinels
        extra: list[tuple[np.ndarray, np.ndarray, float, float]] = []
        for o in others:
            rows = o.trace.data
            if len(rows) == 0:
                extra.append((np.zeros(0), np.zeros(0), math.nan, math.nan))
                continue
            idx = _evenly(len(rows), MAX_POINTS)
            xs, ys = rows[idx, 1], rows[idx, 2]
            if o.style.faded:  # the previous run: where it was at the robot's time
                t = rows[:, 0]
                i = min(max(searchsorted(t, clock + 1e-9, True) - 1, 0), len(t) - 1)
            else:
                i = len(rows) - 1
            extra.append((xs, ys, float(rows[i, 1]), float(rows[i, 2])))
        all_x = np.concatenate([inner[0], *(e[0] for e in extra)])
        all_y = np.concatenate([inner[1], *(e[1] for e in extra)])
        good = np.isfinite(all_x) & np.isfinite(all_y)
        ranges = xy_ranges(all_x[good], all_y[good], goal) if good.any() else ((-1.0, 1.0), (-1.0, 1.0))
        m = inner.shape[1]
        n = 1 + m + sum(len(e[0]) + 1 for e in extra) + 1
        data = np.full((4 + 2 * len(extra), n), np.nan)
        (x0, x1), _ = ranges
        data[0, 0], data[0, n - 1] = x0, x1
        data[:4, 1 : m + 1] = inner
        j = m + 1
        for k, (xs, ys, rx, ry) in enumerate(extra):
            data[0, j : j + len(xs)] = xs
            data[4 + 2 * k, j : j + len(xs)] = ys
            j += len(xs)
            data[0, j] = rx
            data[5 + 2 * k, j] = ry
            j += 1
        changed = ranges != self._ranges
        self._ranges = ranges
        return tuple(data), ranges if changed else None

    # ---- the scene ---------------------------------------------------------------------------------------
    def _trails(self, others: list[Overlay], clock: float, settings: ViewSettings) -> dict[str, np.ndarray]:
        """The scene trail of each other run whose path changed: a duel's robot the recent path as the robot's
        own trail; the previous run the whole recorded path."""
        out: dict[str, np.ndarray] = {}
        for o in others:
            rows = o.trace.data if o.style.faded else _span(o.trace, clock - settings.history, math.inf)
            if len(rows) == 0:
                continue
            xs, ys = rows[:, 1], rows[:, 2]  # column views, as the robot's own trail takes them
            key = (o.epoch, len(xs), float(xs[0]), float(ys[0]), float(xs[-1]), float(ys[-1]))
            if self._trail_keys.get(o.style.key) != key:
                self._trail_keys[o.style.key] = key
                out[o.style.key] = trail_segments(xs, ys)
        return out
