"""Live uPlot charts of one robot: they read the trace, never compute physics.

Time plots show the last :data:`~smr_viz.app.loop.PLOT_WINDOW` seconds with the x
axis in seconds (``time: False``); the data are thinned to at most ``MAX_POINTS``
rows, because viser re-sends whole arrays on each update (~10 Hz).

The x-y plot draws the path, the goal (a dot and a short heading stroke) and the
robot in one aligned uPlot: the extra rows carry NaN in the other series (the
canvas skips NaN points), both scales have explicit ranges, and sentinel rows at
the ends of the x range keep uPlot's sorted-x bisection exact.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from ..model import Posture
from ..trace import TRACE_FIELDS, Trace
from .loop import PLOT_WINDOW, Frame
from .senders import prop_sender

__all__ = ["Plots", "xy_ranges", "window", "thin"]

MAX_POINTS = 400
_X_SECONDS = {"time": False, "auto": True}


def window(trace: Trace, t_end: float, span: float = PLOT_WINDOW) -> np.ndarray:
    """Rows of ``trace`` in [t_end - span, t_end] (a view: a trace's times never decrease)."""
    rows = trace.data
    return rows[int(np.searchsorted(rows[:, 0], t_end - span - 1e-9, side="left")) :]


@functools.lru_cache(maxsize=64)
def _buckets(n: int, max_points: int) -> tuple[np.ndarray, np.ndarray]:
    """(first row of each non-empty bucket, [bucket, k] -> row index padded with the bucket's last row)."""
    edges = np.linspace(0, n, max_points // 2 + 1).astype(int)
    a, b = edges[:-1], edges[1:]
    a, b = a[b > a], b[b > a]
    idx = np.minimum(a[:, None] + np.arange(int(np.max(b - a)))[None, :], (b - 1)[:, None])
    a.setflags(write=False)
    idx.setflags(write=False)
    return a, idx


def thin(rows: np.ndarray, column: str, max_points: int = MAX_POINTS) -> np.ndarray:
    """At most ~max_points rows that keep the extremes of ``column``: the min and the max row of each of
    max_points / 2 buckets (so a short spike, e.g. a push, survives), plus the first and the last row."""
    n = len(rows)
    if n <= max_points:
        return rows
    v = rows[:, TRACE_FIELDS.index(column)]
    # All buckets at once (one numpy call instead of two per bucket: this ran at 10 Hz x 3 plots x
    # every client and was the app's largest CPU cost): pad each bucket to the longest by repeating
    # its last row; argmin/argmax return the first occurrence, so the padding never wins. The bucket
    # layout depends only on n (cached), and the kept indices come out sorted (buckets in order, the
    # smaller of each bucket's two first), so dropping repeats replaces np.unique's sort.
    a, idx = _buckets(n, max_points)
    vals = v[idx]
    lo = a + np.argmin(vals, axis=1)
    hi = a + np.argmax(vals, axis=1)
    keep = np.empty(2 * len(a) + 2, dtype=np.int64)
    keep[0], keep[-1] = 0, n - 1
    keep[1:-1:2] = np.minimum(lo, hi)
    keep[2:-1:2] = np.maximum(lo, hi)
    first = np.ones(len(keep), dtype=bool)
    first[1:] = keep[1:] != keep[:-1]
    return rows[keep[first]]


@functools.lru_cache(maxsize=64)
def _evenly(n: int, max_points: int) -> np.ndarray:
    """max_points row indices spread evenly over n rows (first and last included, no repeats)."""
    idx = np.unique(np.linspace(0, n - 1, max_points).round().astype(int))
    idx.setflags(write=False)
    return idx


def xy_ranges(
    xs: np.ndarray, ys: np.ndarray, goal: Posture, margin: float = 0.5
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Square plot ranges (rounded out to 0.5 m) that hold the path and the goal."""
    xa = np.concatenate([xs, [goal.x]])
    ya = np.concatenate([ys, [goal.y]])
    x0, x1 = float(np.min(xa)) - margin, float(np.max(xa)) + margin
    y0, y1 = float(np.min(ya)) - margin, float(np.max(ya)) + margin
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

        def cols(column: str, *names: str) -> tuple[np.ndarray, ...]:
            r = thin(rows, column)
            # one gather, then each series is a contiguous row of the transposed copy
            return tuple(np.ascontiguousarray(r[:, [TRACE_FIELDS.index(n) for n in ("t", *names)]].T, dtype=np.float64))

        self._send["theta"](cols("theta_dot", "theta", "theta_dot"))
        self._send["inputs"](cols("u1", "u1", "u2", "tau1", "tau2"))
        self._send["energy"](cols("E_c", "E_c"))
        self._update_xy(trace, frame.goal)

    def _update_xy(self, trace: Trace, goal: Posture) -> None:
        rows = trace.data
        if len(rows) > MAX_POINTS:
            rows = rows[_evenly(len(rows), MAX_POINTS)]
        xs, ys = rows[:, 1], rows[:, 2]
        ranges = xy_ranges(xs, ys, goal)
        if ranges != self._xy_scales:
            self._xy_scales = ranges
            self.xy.scales = self._xy_scale_props(ranges)
        (x0, x1), _ = ranges
        stroke = min(0.4, 0.08 * (x1 - x0))  # inside the 0.5 m margin of xy_ranges
        nan = np.full(len(xs), np.nan)
        # Sentinel rows at the x range's ends (NaN in every series): uPlot finds the drawn index range by
        # bisecting the x data as if sorted, which the sentinels make exact: first row = min, last = max.
        self._send["xy"](
            (
                np.concatenate([[x0], xs, [goal.x, goal.x + stroke * math.cos(goal.psi), xs[-1]], [x1]]),
                np.concatenate([[np.nan], ys, [np.nan, np.nan, np.nan], [np.nan]]),
                np.concatenate([[np.nan], nan, [goal.y, goal.y + stroke * math.sin(goal.psi), np.nan], [np.nan]]),
                np.concatenate([[np.nan], nan, [np.nan, np.nan, ys[-1]], [np.nan]]),
            )
        )
