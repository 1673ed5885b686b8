"""Live uPlot charts of one robot: they read the trace, never compute physics.

Time plots show the last :data:`~smr_viz.app.loop.PLOT_WINDOW` seconds with the x
axis in seconds (``time: False``); the data are thinned to at most ~``MAX_POINTS``
rows, because viser re-sends whole arrays on each update (~10 Hz): per time bucket
(:func:`bucket_width`, anchored at t = 0) the rows with the smallest and the largest
value of the plot's spikiest series, so a push survives. The buckets are anchored so
that a bucket, once complete, never changes: :class:`WindowThinner` keeps them from one
update to the next and thins only the new rows.

The x-y plot draws the path, the goal (a dot and a short heading stroke) and the
robot in one aligned uPlot: the extra rows carry NaN in the other series (the
canvas skips NaN points), both scales have explicit ranges, and sentinel rows at
the ends of the x range keep uPlot's sorted-x bisection exact.
"""

from __future__ import annotations

import functools
import itertools
import math
from typing import Any

import numpy as np

from ..arrays import searchsorted
from ..kernels._jit import njit_holding_gil
from ..model import Posture
from ..trace import TRACE_FIELDS, Trace
from .loop import PLOT_WINDOW, Frame
from .senders import prop_sender

__all__ = ["Plots", "xy_ranges", "window", "bucket_width", "bucket_starts", "WindowThinner"]

MAX_POINTS = 400
_X_SECONDS = {"time": False, "auto": True}


def window(trace: Trace, t_end: float, span: float = PLOT_WINDOW) -> np.ndarray:
    """Rows of ``trace`` in [t_end - span, t_end] (a view: a trace's times never decrease)."""
    rows = trace.data
    return rows[searchsorted(rows[:, 0], t_end - span - 1e-9, False) :]


def bucket_width(span: float, max_points: int = MAX_POINTS) -> float:
    """The time bucket (s) of the time plots' thinning for a window whose rows span ``span`` s.

    PLOT_WINDOW / (max_points / 2) (a full window: max_points / 2 buckets, two rows each), halved while
    the span holds fewer than max_points / 4 buckets (a young run), so a window keeps max_points / 2 to
    max_points rows. It changes only while the run is younger than the window.
    """
    width = PLOT_WINDOW / (max_points // 2)
    for _ in range(40):
        if span >= width * (max_points // 4):
            break
        width /= 2
    return width


def bucket_starts(t: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
    """(first row of each bucket, its bucket number floor(t / width)) of non-decreasing times ``t``."""
    return _bucket_starts(t, width)


@njit_holding_gil
def _bucket_starts(t, width):
    # one compiled pass that keeps the GIL (numpy's floor, compare and flatnonzero over a window
    # each released it, and every release waits to get it back from viser's busy event loop)
    starts = np.empty(len(t), dtype=np.intp)
    ids = np.empty(len(t))
    m = 0
    for i in range(len(t)):
        b = np.floor(t[i] / width)
        if m == 0 or b != ids[m - 1]:
            starts[m] = i
            ids[m] = b
            m += 1
    return starts[:m].copy(), ids[:m].copy()


def _extremes(v: np.ndarray, a: int, b: int) -> list[int]:
    """The rows of the smallest and the largest v in [a, b) (first occurrences), in order, once each."""
    lo, hi = _argmin_argmax(v, a, b)
    return [lo] if lo == hi else [min(lo, hi), max(lo, hi)]


@njit_holding_gil
def _argmin_argmax(v, a, b):
    """(a + argmin, a + argmax) of v[a:b], first occurrences; NaN wins as in numpy (it is the first
    NaN for both). Compiled and holding the GIL: numpy's argmin releases it even for 10 numbers."""
    lo = hi = a
    for i in range(a + 1, b):
        x = v[i]
        if np.isnan(v[lo]):
            break
        if np.isnan(x):
            lo = hi = i
            break
        if x < v[lo]:
            lo = i
        if x > v[hi]:
            hi = i
    return lo, hi


class WindowThinner:
    """The thinned rows of a sliding plot window, computed from the new rows only.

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
        plot of the window: :func:`bucket_width` of its span and :func:`bucket_starts`)."""
        n = len(rows)
        if n <= self.max_points:
            self._key = None
            return _gather_columns(rows, self._cols)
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
            bounds = starts[j0:m].tolist()
            for a, b in itertools.pairwise(bounds):
                kept = _extremes(v, a, b)
                new += kept
                counts.append(len(kept))
            self._rows = _concat_rows(self._rows, rows[new][:, cols])
            self._ids = np.concatenate((self._ids, np.repeat(ids[j0 : m - 1], counts)))
        if m == 1:  # one bucket holds the whole window
            return np.ascontiguousarray(rows[sorted({0, n - 1, *_extremes(v, 0, n)})][:, cols].T)
        self._done = max(self._done, float(ids[m - 2]))
        head = sorted({0, *_extremes(v, 0, int(starts[1]))})
        tail = sorted({n - 1, *_extremes(v, int(starts[m - 1]), n)})
        edges = rows[head + tail][:, cols]
        return _columns_of(edges[: len(head)], self._rows, edges[len(head) :])


# Compiled array plumbing of WindowThinner that keeps the GIL: numpy's concatenate and transposed
# copies of a few thousand numbers each released it, and each release waited to get it back from
# viser's busy event loop (the thinning runs for every client at 10 Hz).
@njit_holding_gil
def _gather_columns(rows, cols):
    """np.ascontiguousarray(rows[:, cols].T)."""
    out = np.empty((len(cols), rows.shape[0]))
    for c in range(len(cols)):
        for i in range(rows.shape[0]):
            out[c, i] = rows[i, cols[c]]
    return out


@njit_holding_gil
def _concat_rows(a, b):
    """np.concatenate((a, b)) of two (n, k) arrays."""
    out = np.empty((a.shape[0] + b.shape[0], a.shape[1]))
    out[: a.shape[0]] = a
    out[a.shape[0] :] = b
    return out


@njit_holding_gil
def _columns_of(a, b, c):
    """np.ascontiguousarray(np.concatenate((a, b, c)).T) of three (n, k) arrays."""
    out = np.empty((a.shape[1], a.shape[0] + b.shape[0] + c.shape[0]))
    _put_transposed(out, a, 0)
    _put_transposed(out, b, a.shape[0])
    _put_transposed(out, c, a.shape[0] + b.shape[0])
    return out


@njit_holding_gil
def _put_transposed(out, part, j0):
    for i in range(part.shape[0]):
        for col in range(part.shape[1]):
            out[col, j0 + i] = part[i, col]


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
    """Square plot ranges (rounded out to 0.5 m) that hold the path and the goal."""
    x0, x1 = min(float(xs.min()), goal.x) - margin, max(float(xs.max()), goal.x) + margin
    y0, y1 = min(float(ys.min()), goal.y) - margin, max(float(ys.max()), goal.y) + margin
    half = max(x1 - x0, y1 - y0, 2.0) / 2
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2

    def rounded(c: float) -> tuple[float, float]:
        return math.floor(2 * (c - half)) / 2, math.ceil(2 * (c + half)) / 2

    return rounded(cx), rounded(cy)


def _series(label: str, stroke: str, **kw: Any) -> dict[str, Any]:
    return {"label": label, "stroke": stroke, "width": 1.5, **kw}


class Plots:
    """The four charts, created once in a GUI container; :meth:`update` refreshes their data."""

    def __init__(self, gui: Any) -> None:
        empty = np.zeros(1)
        self.show_tau = False
        self._key: tuple[Any, ...] | None = None
        self._xy_scales: tuple[Any, ...] | None = None
        self.theta = gui.add_uplot(
            (empty, empty, empty),
            (
                {"label": "t [s]"},
                _series("theta [rad]", "#1f77b4"),
                _series("theta_dot [rad/s]", "#ff7f0e"),
            ),
            title="pitch theta, theta_dot",
            scales={"x": _X_SECONDS},
            legend={"show": True},
            aspect=1.6,
        )
        self.inputs = gui.add_uplot(
            (empty,) * 5,
            self._input_series(),
            title="inputs u1, u2 [N m]",
            scales={"x": _X_SECONDS},
            legend={"show": True},
            aspect=1.6,
        )
        self.xy = gui.add_uplot(
            (empty, empty, empty, empty),
            self._xy_series(),
            title="path in the x-y plane [m]",
            scales=self._xy_scale_props(((-1.0, 1.0), (-1.0, 1.0))),
            legend={"show": True},
            aspect=1.0,
        )
        self.energy = gui.add_uplot(
            (empty, empty),
            ({"label": "t [s]"}, _series("E_c [J]", "#9467bd")),
            title="shaped energy E_c (eq. 10)",
            scales={"x": _X_SECONDS},
            legend={"show": True},
            aspect=1.6,
        )
        # uPlot data go straight to viser's queue (its generic setter spent ~10 us per array on typing
        # subscriptions): fresh C-contiguous float64 arrays, the dtype viser stores them in.
        self._send = {name: prop_sender(getattr(self, name), "data") for name in ("theta", "inputs", "xy", "energy")}
        # the time plots' thinning: by their spikiest series (a push shows in theta_dot), remembered buckets
        self._thinners = {
            "theta": WindowThinner("theta_dot", ("t", "theta", "theta_dot")),
            "inputs": WindowThinner("u1", ("t", "u1", "u2", "tau1", "tau2")),
            "energy": WindowThinner("E_c", ("t", "E_c")),
        }

    def _input_series(self) -> tuple[dict[str, Any], ...]:
        return (
            {"label": "t [s]"},
            _series("u1", "#2ca02c"),
            _series("u2", "#d62728"),
            _series("tau1", "#17becf", show=self.show_tau, dash=(4, 3)),
            _series("tau2", "#bcbd22", show=self.show_tau, dash=(4, 3)),
        )

    @staticmethod
    def _xy_series() -> tuple[dict[str, Any], ...]:
        return (
            {"label": "x [m]"},
            _series("path y", "#1f77b4"),
            _series("goal", "#2ca02c", width=2.5, points={"show": True, "size": 9, "fill": "#2ca02c"}),
            _series("robot", "#d62728", width=0, points={"show": True, "size": 10, "fill": "#d62728"}),
        )

    @staticmethod
    def _xy_scale_props(ranges: tuple[tuple[float, float], tuple[float, float]]) -> dict[str, Any]:
        (x0, x1), (y0, y1) = ranges
        return {"x": {"time": False, "auto": False, "range": (x0, x1)}, "y": {"auto": False, "range": (y0, y1)}}

    def set_show_tau(self, show: bool) -> None:
        self.show_tau = bool(show)
        self.inputs.series = self._input_series()

    def update(self, frame: Frame) -> None:
        """New data from the frame's trace (frames without a trace are ignored)."""
        trace = frame.trace
        if trace is None or len(trace) == 0:
            return
        key = (frame.epoch, float(trace.data[-1, 0]), len(trace), frame.goal)
        if key == self._key:
            return  # paused: nothing new to send
        self._key = key
        rows = window(trace, float(trace.data[-1, 0]))
        if len(rows) > MAX_POINTS:
            t = rows[:, 0]
            width = bucket_width(float(t[-1] - t[0]))
            buckets = (width, *bucket_starts(t, width))
        else:
            buckets = (0.0, np.zeros(0, dtype=np.intp), np.zeros(0))
        for name, thinner in self._thinners.items():
            self._send[name](tuple(thinner.update(rows, frame.epoch, buckets)))
        self._update_xy(trace, frame.goal)

    def _update_xy(self, trace: Trace, goal: Posture) -> None:
        self._send["xy"](self._xy_data(trace, goal))

    def _xy_data(self, trace: Trace, goal: Posture) -> tuple[np.ndarray, ...]:
        """The x-y plot's four series (path x, path y, goal, robot); sets the scales when the ranges change."""
        rows = trace.data
        if len(rows) > MAX_POINTS:
            idx = _evenly(len(rows), MAX_POINTS)
            xs, ys = rows[idx, 1], rows[idx, 2]
        else:
            xs, ys = rows[:, 1], rows[:, 2]
        ranges = xy_ranges(xs, ys, goal)
        if ranges != self._xy_scales:
            self._xy_scales = ranges
            self.xy.scales = self._xy_scale_props(ranges)
        (x0, x1), _ = ranges
        stroke = min(0.4, 0.08 * (x1 - x0))  # inside the 0.5 m margin of xy_ranges
        # Sentinel rows at the x range's ends (NaN in every series): uPlot finds the drawn index range by
        # bisecting the x data as if sorted, which the sentinels make exact: first row = min, last = max.
        # Columns: [x0 sentinel, path..., goal, goal heading stroke, robot, x1 sentinel]; one C-contiguous
        # block, so each series is a contiguous row.
        m = len(xs)
        data = np.full((4, m + 5), np.nan)
        data[0, 0], data[0, m + 4] = x0, x1
        data[0, 1 : m + 1] = xs
        data[0, m + 1 : m + 4] = (goal.x, goal.x + stroke * math.cos(goal.psi), xs[-1])
        data[1, 1 : m + 1] = ys
        data[2, m + 1 : m + 3] = (goal.y, goal.y + stroke * math.sin(goal.psi))
        data[3, m + 3] = ys[-1]
        return tuple(data)
