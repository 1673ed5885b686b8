"""The sweep map beside the live robot: a design-space sweep's heat map with the robot's current values marked.

The map is the one ``smr-viz sweep-plot`` draws (:mod:`smr_viz.designsweep.heatmap`), in a tab of the
panel. A ring marks where the robot's values in force (its gains, options, goal; robot parameters and
initial state as the next reset uses them) lie on the map's two axes; a red square at the edge says
that they lie beyond it.

Where results come from, and only from there: the files the server was started with
(``server.py --sweep FILE``, read and checked once by the server when it starts,
:func:`~smr_viz.designsweep.heatmap.load_result`, and offered by name). A client picks a name among those
offered, as with the preset dropdown; no string from a client reaches a file path. There is no upload:
reading a Parquet file decodes it (dictionary and run-length pages, compression), so a file of a few
kilobytes can expand to gigabytes, and the sizes a file declares are the sender's own claims: no check on
the bytes a client sends bounds the memory the server would spend reading them.

Drawing (matplotlib, a tenth of a second or more) and marking run in one worker thread shared by every
tab, never in the stepping thread or in viser's event loop: :meth:`SweepView.show` (called with the
status line's frames) only compares the marked values with the last ones and, when they changed, asks
the worker for a new picture; a tab's newer request replaces its older one.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import threading
from collections.abc import Callable, Mapping
from dataclasses import fields
from typing import Any

import numpy as np

from ..designsweep.heatmap import REDUCTIONS, HeatMap, HeatmapError, PixelMap, SweepResult, heat_map, mark
from ..params import Gains, RobotParams, SimConfig, shown
from .guard import GuiGuard

__all__ = ["SweepView", "value_in_force", "matplotlib_missing"]

NONE = "(none)"
_WORKER = cf.ThreadPoolExecutor(1, thread_name_prefix="sweep-map")
_BLANK = np.full((40, 460, 3), 245, dtype=np.uint8)
_ROBOT = {f.name for f in fields(RobotParams)}
_GAINS = {f.name for f in fields(Gains)}
_CONFIG = {f.name for f in fields(SimConfig)}


def matplotlib_missing() -> str | None:
    """Why the map cannot be drawn here (matplotlib is the optional extra ``plot``), or None."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return "the sweep map needs matplotlib: pip install 'smr-viz[plot]'"
    return None


def value_in_force(frame: Any, name: str) -> float | str | None:
    """The value of parameter ``name`` (a ``--set`` name) for the robot of ``frame``; None if it has none."""
    if name in _GAINS:
        return getattr(frame.gains, name)
    if name in _ROBOT:
        return getattr(frame.next_robot, name)
    if name in _CONFIG:
        v = getattr(frame.config, name)
        return "none" if name == "u_max" and v is None else v
    if name.startswith("initial."):
        return getattr(frame.next_initial, name[len("initial.") :], None)
    if name.startswith("goal."):
        return getattr(frame.goal, name[len("goal.") :], None)
    return None


class SweepView:
    """The sweep map's controls and picture, in the GUI container in force when it is made (a tab)."""

    def __init__(
        self,
        gui: Any,
        results: Mapping[str, SweepResult],
        guard: GuiGuard | None = None,
    ) -> None:
        self._gui = gui
        self._offered: dict[str, SweepResult] = dict(results)  # the server's: shared by every tab, never changed
        self._lock = threading.Lock()
        self._want: dict[str, Any] = {}
        self._queued = False
        self._base: tuple[tuple[Any, ...], HeatMap, np.ndarray, PixelMap] | None = None
        self._marked: tuple[Any, Any] | None = None
        self._closed = False
        self.missing = matplotlib_missing()
        names = tuple(self._offered) or (NONE,)
        self.gui_intro = gui.add_markdown(self._intro())
        self.gui_result = gui.add_dropdown("sweep result", names, initial_value=names[0],
                                           hint="a result the server was started with (server.py --sweep FILE)")  # fmt: skip
        self.gui_x = gui.add_dropdown("across (x)", (NONE,), initial_value=NONE)
        self.gui_y = gui.add_dropdown("up (y)", (NONE,), initial_value=NONE)
        self.gui_metric = gui.add_dropdown("metric", (NONE,), initial_value=NONE)
        self.gui_reduce = gui.add_dropdown(
            "over the other axes", REDUCTIONS, initial_value="max",
            hint="how a cell combines the runs of the other axes (max: the worst case)",
        )  # fmt: skip
        self.gui_image = gui.add_image(_BLANK, format="png")
        self.gui_caption = gui.add_markdown("")
        for handle in (self.gui_result, self.gui_x, self.gui_y, self.gui_metric, self.gui_reduce):
            handle.on_update(self._changed)
        if guard is not None:
            for handle in (self.gui_result, self.gui_x, self.gui_y, self.gui_metric, self.gui_reduce):
                guard.check(handle, self._offered_option(handle))
        if self._offered:
            self._select(names[0])

    # ---- what the inputs offer ------------------------------------------------------------------------
    def _intro(self) -> str:
        if self.missing:
            return self.missing
        if not self._offered:
            return "No sweep loaded: start the server with `python server.py --sweep RESULT.parquet` (a result of `smr-viz sweep`)."
        return "A design-space sweep's map; the ring marks this robot's values."

    @staticmethod
    def _offered_option(handle: Any) -> Callable[[Any], Any]:
        def check(raw: Any) -> Any:
            options = tuple(handle.options)
            if not isinstance(raw, str) or raw not in options:
                raise ValueError(f"{handle.label}: {shown(raw)} is not offered; choose one of {', '.join(options)}")
            return raw

        return check

    def _select(self, name: str) -> None:
        """Show result ``name`` with axes and a metric it has (the first two numeric axes, settling if there)."""
        result = self._offered[name]
        self.gui_result.options = tuple(self._offered)
        self.gui_result.value = name
        axes = tuple(result.axes) or (NONE,)
        metrics = (*result.metrics, "reached") if "settling_time" in result.metrics else tuple(result.metrics)
        numeric = result.numeric_axes() or list(axes)
        x = numeric[0]
        y = next((a for a in numeric if a != x), next((a for a in axes if a != x), x))
        for handle, options, value in (
            (self.gui_x, axes, x),
            (self.gui_y, axes, y),
            (self.gui_metric, metrics or (NONE,), "settling_time" if "settling_time" in metrics else metrics[0]),
        ):
            handle.options = options
            handle.value = value
        self._marked = None
        self._request()

    # ---- callbacks (viser's event loop) ---------------------------------------------------------------------
    async def _changed(self, event: Any) -> None:
        if event.client is None:  # the server set it (self._select): the request follows from there
            return
        if event.target is self.gui_result:
            name = self.gui_result.value
            if name in self._offered:
                self._select(name)
            return
        self._marked = None  # other axes: show() marks the robot's values of these at the next status frame
        self._request()

    # ---- drawing (the worker) ------------------------------------------------------------------------------
    def close(self) -> None:
        """The tab is gone: draw nothing more for it."""
        with self._lock:
            self._closed = True

    def _request(self, marker: tuple[Any, Any] | None = None) -> None:
        with self._lock:
            if self._closed:
                return
            self._want = {
                "result": self.gui_result.value, "x": self.gui_x.value, "y": self.gui_y.value,
                "metric": self.gui_metric.value, "reduce": self.gui_reduce.value,
                "marker": marker if marker is not None else self._marked,
            }  # fmt: skip
            if self._queued:
                return
            self._queued = True
        _WORKER.submit(self._draw)

    def show(self, frame: Any) -> None:
        """Mark the robot's values of the map's axes, if they changed (cheap: call with the status frames)."""
        if self._base is None and not self._want:
            return
        marker = (value_in_force(frame, self.gui_x.value), value_in_force(frame, self.gui_y.value))
        if marker != self._marked:
            self._marked = marker
            self._request(marker)

    def _draw(self) -> None:
        with self._lock:
            want = dict(self._want)
            self._queued = False
            if self._closed:
                return
        try:
            self._draw_now(want)
        except HeatmapError as e:
            self.gui_caption.content = f"cannot draw this map: {e}"
        except Exception as e:  # a result the checks let through that matplotlib cannot draw: say so, keep serving
            self.gui_caption.content = f"cannot draw this map: {type(e).__name__}: {shown(str(e), 200)}"

    def _draw_now(self, want: dict[str, Any]) -> None:
        from ..designsweep.heatmap import render_rgb

        if self.missing or want.get("result") not in self._offered:
            return
        result = self._offered[want["result"]]
        key = (want["result"], id(result), want["x"], want["y"], want["metric"], want["reduce"])
        if self._base is None or self._base[0] != key:
            hm = heat_map(result, want["x"], want["y"], want["metric"], reduce=want["reduce"])
            rgb, pixels = render_rgb(hm)
            self._base = (key, hm, rgb, pixels)
        _, hm, rgb, pixels = self._base
        marker = want.get("marker")
        where = "no robot values yet"
        image = rgb
        if marker is not None:
            xv, yv = (_number_or_label(v) for v in marker)
            off = next((f"{a.name} = {_fmt(v)}" for a, v in ((hm.x, xv), (hm.y, yv)) if v is not None
                        and not math.isfinite(a.position(v))), None)  # fmt: skip
            if xv is None or yv is None:
                where = f"this robot has no value of {hm.x.name if xv is None else hm.y.name} to mark"
            elif off is not None:
                where = f"this robot's {off} is not a value of this map's axis"
            else:
                image, inside = mark(rgb, pixels, hm, xv, yv)
                values = f"{hm.x.name} = {_fmt(xv)}, {hm.y.name} = {_fmt(yv)}"
                where = (
                    f"ring: this robot, {values}" if inside else f"this robot ({values}) is beyond the map (red square)"
                )
        self.gui_image.image = image
        self.gui_caption.content = f"{hm.summary()}  \n{where}"


def _number_or_label(v: Any) -> float | str | None:
    if v is None:
        return None
    if isinstance(v, str):
        return v
    f = float(v)
    return f if math.isfinite(f) else None


def _fmt(v: float | str) -> str:
    return v if isinstance(v, str) else f"{v:.4g}"
