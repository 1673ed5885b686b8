"""Live uPlot charts of one robot: they send what the frame's views hold, never compute physics.

The data come prepared (:mod:`smr_viz.app.frames`: thinned time charts, the x-y chart's series and
ranges); this module creates the charts once in a GUI container and sends their new data at each
refresh. Time charts show the last PLOT_WINDOW seconds with the x axis in seconds (``time: False``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .frames import PLOT_WINDOW, TIME_CHARTS, ViewData
from .senders import prop_sender

__all__ = ["Plots"]

_X_SECONDS = {"time": False, "auto": True}


def _series(label: str, stroke: str, **kw: Any) -> dict[str, Any]:
    return {"label": label, "stroke": stroke, "width": 1.5, **kw}


class Plots:
    """The four charts, created once in a GUI container; :meth:`update` sends their new data."""

    def __init__(self, gui: Any) -> None:
        empty = np.zeros(1)
        self.show_tau = False

        def time_chart(name: str, series: tuple[dict[str, Any], ...], title: str) -> Any:
            assert len(series) == len(TIME_CHARTS[name].columns)
            return gui.add_uplot(
                (empty,) * len(series), series, title=title, scales={"x": _X_SECONDS}, legend={"show": True},
                aspect=1.6,
            )  # fmt: skip

        self.gui_theta = time_chart(
            "theta",
            ({"label": "t [s]"}, _series("theta [rad]", "#1f77b4"), _series("theta_dot [rad/s]", "#ff7f0e")),
            f"pitch theta, theta_dot (last {PLOT_WINDOW:g} s)",
        )
        self.gui_inputs = time_chart("inputs", self._input_series(), "inputs u1, u2 [N m]")
        self.gui_xy = gui.add_uplot(
            (empty,) * 4,
            self._xy_series(),
            title="path in the x-y plane [m]",
            scales=self._xy_scale_props(((-1.0, 1.0), (-1.0, 1.0))),
            legend={"show": True},
            aspect=1.0,
        )
        self.gui_energy = time_chart(
            "energy", ({"label": "t [s]"}, _series("E_c [J]", "#9467bd")), "shaped energy E_c (eq. 16)"
        )
        # straight to viser's queue, past its generic setter's casts (smr_viz.app.senders); the data are
        # fresh C-contiguous float64 arrays, the dtype viser stores them in
        self._send = {
            "theta": prop_sender(self.gui_theta, "data"),
            "inputs": prop_sender(self.gui_inputs, "data"),
            "energy": prop_sender(self.gui_energy, "data"),
            "xy": prop_sender(self.gui_xy, "data"),
        }

    def _input_series(self) -> tuple[dict[str, Any], ...]:
        return (
            {"label": "t [s]"},
            _series("u1", "#2ca02c"),
            _series("u2", "#d62728"),
            _series("tau1 (right)", "#17becf", show=self.show_tau, dash=(4, 3)),
            _series("tau2 (left)", "#bcbd22", show=self.show_tau, dash=(4, 3)),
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
        self.gui_inputs.series = self._input_series()

    def update(self, views: ViewData) -> None:
        """Send the charts' new data (the parts of ``views`` that changed)."""
        if views.charts is not None:
            for name, data in views.charts.items():
                self._send[name](data)
        if views.xy_ranges is not None:
            self.gui_xy.scales = self._xy_scale_props(views.xy_ranges)
        if views.xy is not None:
            self._send["xy"](views.xy)
