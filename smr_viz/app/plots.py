"""Live uPlot charts of one robot: they send what the frame's views hold, never compute physics.

The data come prepared (:mod:`smr_viz.app.frames`: thinned time charts, the x-y chart's series and
ranges, the value axes with their ticks and labels, the readouts of the current values); this module
creates the charts once in GUI containers and sends their new data at each refresh. Time charts show
the chosen window with the x axis in seconds (``time: False``); their value axes are fixed ranges
with the ticks and labels made by :mod:`smr_viz.app.charts` (each axis as wide as its longest
label), re-sent only when a range changes. Each chart has a line of text under it with the current
value of each series (uPlot's own legend shows values only under a mouse pointer).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .charts import HEADROOM, Axis, RangeKeeper, axis_within, time_page, uplot_axis, value_range
from .frames import CHART_AXES, PLOT_WINDOW, TIME_CHARTS, ViewData
from .overlays import OverlayStyle, overlay_series, xy_overlay_series
from .senders import markdown_sender, prop_sender
from .timeline import CURSOR_SCALE, GHOST_COLUMNS

__all__ = ["Plots", "COLORS", "time_axes"]

COLORS = {
    "theta": "#1f77b4",
    "theta_dot": "#e66100",
    "u1": "#2ca02c",
    "u2": "#d62728",
    "tau1": "#17becf",
    "tau2": "#9a8f00",
    "E_c": "#7b3fb0",
    "F": "#8c564b",
}
LABELS = {
    "theta": "\u03b8 [rad]",
    "theta_dot": "\u03b8\u0307 [rad/s]",
    "u1": "u1 [N m]",
    "u2": "u2 [N m]",
    "tau1": "\u03c41 right [N m]",
    "tau2": "\u03c42 left [N m]",
    "E_c": "E_c [J]",
    "F": "F [m\u00b2]",
}
TITLES = {
    "theta": "pitch \u03b8 (left axis) and pitch rate \u03b8\u0307 (right axis)",
    "inputs": "motor inputs u1 (wheels), u2 (turning)",
    "lyapunov": "Lyapunov functions: E_c (eq. 16, left), F (eq. 23, right)",
}
_LEGEND = {"show": True, "live": False}  # labels only: values are in the readout under the chart


def _series(column: str, scale: str, **kw: Any) -> dict[str, Any]:
    return {"label": LABELS[column], "stroke": COLORS[column], "width": 1.5, "scale": scale, **kw}


def time_axes(name: str, axes: tuple[Axis, ...], *, plain: bool = False) -> tuple[dict[str, Any], dict[str, Any]]:
    """(scales, axes) props of time chart ``name`` for its axes (time, then each value axis): every range fixed
    with the given ticks; time in seconds below, the first value axis on the left, a second on the right in
    its series' colour (``plain``: in the text's, when colours name runs: a duel). (A fixed time range, moved in steps by the server: with an auto-ranged time axis viser's
    client loses the range when a chart is rebuilt for new value ranges.)"""
    spec = CHART_AXES[name]
    t = axes[0]
    scales: dict[str, Any] = {"x": {"time": False, "auto": False, "range": (t.lo, t.hi)}}
    scales[CURSOR_SCALE] = {"auto": False, "range": (0.0, 1.0)}  # the timeline's cursor: the chart's height
    out = [{**uplot_axis(t, scale="x", side=2, label="t [s]"), "size": 34}]
    for k, ((scale, cols, _floor, _zero), axis) in enumerate(zip(spec.axes, axes[1:], strict=True)):
        scales[scale] = {"auto": False, "range": value_range(axis)}
        two = len(spec.axes) > 1
        out.append(
            uplot_axis(
                axis, scale=scale, side=3 if k == 0 else 1, label=LABELS[cols[0]] if two else "u [N m]",
                stroke=COLORS[cols[0]] if two and not plain else None,
            )
        )  # fmt: skip
    return scales, tuple(out)  # type: ignore[return-value]


def timeline_series(name: str) -> tuple[dict[str, Any], ...]:
    """The series the timeline adds after a time chart's own (:func:`smr_viz.app.timeline.decorate`): the old run
    kept at a branch (faded and dashed, on the axes of the live series) and the cursor at the instant replayed."""
    scale = {c: key for key, cols, _floor, _zero in CHART_AXES[name].axes for c in cols}
    ghosts = tuple(
        {"label": f"old run {LABELS[c].split(' [')[0]}", "stroke": f"{COLORS[c]}a0", "width": 1.5, "dash": (6, 4),
         "scale": scale[c]}
        for c in GHOST_COLUMNS[name]
    )  # fmt: skip
    return (*ghosts, {"label": "replay", "stroke": "#222222", "width": 1.5, "scale": CURSOR_SCALE})


def _initial_axes(name: str) -> tuple[Axis, ...]:
    out = [axis_within(*time_page(0.0, PLOT_WINDOW))]
    for _scale, _cols, floor, zero in CHART_AXES[name].axes:
        axis = RangeKeeper(floor, zero=zero).update(0.0, 0.0 if zero else 1.0)
        assert axis is not None
        out.append(axis)
    return tuple(out)


class Plots:
    """The live charts: pitch, inputs and path in one container, the Lyapunov chart where
    :meth:`add_lyapunov` is called; :meth:`update` sends their new data."""

    def __init__(self, gui: Any) -> None:
        self._gui = gui
        self.show_tau = False
        self.overlays: tuple[OverlayStyle, ...] = ()  # the other runs drawn over the robot's (smr_viz.app.overlays)
        self._charts: dict[str, Any] = {}
        self._series: dict[str, tuple[dict[str, Any], ...]] = {}  # each time chart's own series (t first)
        self._width: dict[str, int] = {}  # the columns each time chart is drawing now
        self._readouts: dict[str, Any] = {}
        self._send: dict[str, Any] = {}
        self._time_chart(gui, "theta", (_series("theta", "y"), _series("theta_dot", "rate")))
        self._time_chart(gui, "inputs", self._input_series())
        empty = np.zeros(1)
        (x0, x1), (y0, y1) = (-1.0, 1.0), (-1.0, 1.0)
        self.gui_xy = gui.add_uplot(
            (empty,) * 4,
            self._xy_series(),
            title="path in the x-y plane [m]",
            scales=self._xy_scale_props(((x0, x1), (y0, y1))),
            axes=self._xy_axes(axis_within(x0, x1), axis_within(y0, y1)),
            legend=_LEGEND,
            aspect=1.0,
        )
        self._send["xy"] = prop_sender(self.gui_xy, "data")

    @property
    def gui_theta(self) -> Any:
        return self._charts["theta"]

    @property
    def gui_inputs(self) -> Any:
        return self._charts["inputs"]

    @property
    def gui_lyapunov(self) -> Any:
        return self._charts.get("lyapunov")

    def add_lyapunov(self, gui: Any) -> Any:
        """The Lyapunov functions' chart (E_c of the balance law, F of the posture law), in the current container."""
        return self._time_chart(gui, "lyapunov", self._own_series("lyapunov"))

    def _own_series(self, name: str) -> tuple[dict[str, Any], ...]:
        if name == "theta":
            return (_series("theta", "y"), _series("theta_dot", "rate"))
        if name == "inputs":
            return self._input_series()
        return (_series("E_c", "y"), _series("F", "F"))

    def _restyle(self, overlays: tuple[OverlayStyle, ...]) -> None:
        """Draw the other runs of ``overlays`` over the robot's own series from now on (no other run: its own only)."""
        self.overlays = overlays
        for name in self._charts:
            self._own_changed(name)
        self.gui_xy.series = xy_overlay_series(self._xy_series(), overlays)

    def _time_chart(self, gui: Any, name: str, series: tuple[dict[str, Any], ...]) -> Any:
        columns = TIME_CHARTS[name].columns
        assert len(series) + 1 == len(columns)
        empty = np.zeros(1)
        scales, axes = time_axes(name, _initial_axes(name))
        # no padding of ours: with one, viser's client never rebuilds the chart at its width and uPlot then
        # draws no tick labels (smr_viz.app.charts)
        chart = gui.add_uplot(
            (empty,) * len(columns),
            ({"label": "t [s]"}, *series),
            title=TITLES[name],
            scales=scales,
            axes=axes,
            legend=_LEGEND,
            aspect=1.25,
        )
        self._charts[name] = chart
        self._series[name] = ({"label": "t [s]"}, *series)
        self._width[name] = len(columns)
        # straight to viser's queue, past its generic setter's casts (smr_viz.app.senders); the data are
        # fresh C-contiguous float64 arrays, the dtype viser stores them in
        self._send[name] = prop_sender(chart, "data")
        md = gui.add_markdown(" ")
        self._readouts[name] = markdown_sender(md)
        setattr(self, f"gui_{name}_now", md)
        return chart

    def _input_series(self) -> tuple[dict[str, Any], ...]:
        return (
            _series("u1", "y"),
            _series("u2", "y"),
            _series("tau1", "y", show=self.show_tau, dash=(4, 3)),
            _series("tau2", "y", show=self.show_tau, dash=(4, 3)),
        )

    @staticmethod
    def _xy_series() -> tuple[dict[str, Any], ...]:
        return (
            {"label": "x [m]"},
            {"label": "path", "stroke": "#1f77b4", "width": 1.5},
            {"label": "goal", "stroke": "#2ca02c", "width": 2.5, "points": {"show": True, "size": 9, "fill": "#2ca02c"}},
            {"label": "robot", "stroke": "#d62728", "width": 0, "points": {"show": True, "size": 10, "fill": "#d62728"}},
        )  # fmt: skip

    @staticmethod
    def _xy_scale_props(ranges: tuple[tuple[float, float], tuple[float, float]]) -> dict[str, Any]:
        (x0, x1), (y0, y1) = ranges
        y = (y0, y1 + HEADROOM * (y1 - y0))  # room for the top tick's label (charts.value_range)
        return {"x": {"time": False, "auto": False, "range": (x0, x1)}, "y": {"auto": False, "range": y}}

    @staticmethod
    def _xy_axes(x: Axis, y: Axis) -> tuple[dict[str, Any], ...]:
        return (
            uplot_axis(x, scale="x", side=2, label="x [m]"),
            uplot_axis(y, scale="y", side=3, label="y [m]"),
        )

    def _set_show_tau(self, show: bool) -> None:
        self.show_tau = bool(show)
        self._own_changed("inputs")

    def _own_changed(self, name: str) -> None:
        """Chart ``name``'s own series changed (tau shown or not, the other runs drawn over it): draw them."""
        own = overlay_series(name, self._own_series(name), self.overlays)
        self._series[name] = ({"label": "t [s]"}, *own)
        self._charts[name].series = self._series_for(name, self._width[name])

    def _series_for(self, name: str, width: int) -> tuple[dict[str, Any], ...]:
        """A time chart's series for data of ``width`` columns: its own (with the other runs of a duel or a
        before / after), and the timeline's when they are there (its columns come last)."""
        own = self._series[name]
        return own if width <= len(own) else (*own, *timeline_series(name))

    def _fit(self, name: str, width: int) -> None:
        """The chart draws as many series as the data have columns (the timeline adds some while it is in use)."""
        if self._width.get(name, width) != width:
            self._width[name] = width
            self._charts[name].series = self._series_for(name, width)

    def update(self, views: ViewData) -> None:
        """Send the charts' new data (the parts of ``views`` that changed)."""
        if views.settings.show_tau != self.show_tau:
            self._set_show_tau(views.settings.show_tau)
        if views.overlays != self.overlays:
            self._restyle(views.overlays)
        plain = any(not s.faded for s in self.overlays)
        if views.axes is not None:
            for name, axes in views.axes.items():
                if name == "xy":
                    continue  # with its ranges, below
                chart = self._charts.get(name)
                if chart is not None:
                    chart.scales, chart.axes = time_axes(name, axes, plain=plain)
        if views.charts is not None:
            for name, data in views.charts.items():
                send = self._send.get(name)
                if send is not None:
                    # more columns: the data first, then the series that draw them (a uPlot series without its
                    # column fails in the browser); fewer: the series first
                    if len(data) > self._width.get(name, len(data)):
                        send(data)
                        self._fit(name, len(data))
                    else:
                        self._fit(name, len(data))
                        send(data)
        if views.xy_ranges is not None:
            self.gui_xy.scales = self._xy_scale_props(views.xy_ranges)
            if views.axes is not None and "xy" in views.axes:
                self.gui_xy.axes = self._xy_axes(*views.axes["xy"])
        if views.xy is not None:
            self._send["xy"](views.xy)
        if views.readouts is not None:
            for name, text in views.readouts.items():
                send = self._readouts.get(name)
                if send is not None:
                    send(f"now: {text}")
