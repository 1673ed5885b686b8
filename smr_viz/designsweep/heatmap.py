"""Heat maps of a sweep result: one metric over two of its axes, as a PNG (``smr-viz sweep-plot``) or as pixels
for the app (smr_viz.app.sweep_view), with a point (the live robot's gains) marked.

A result is read whole into memory (its axis, status and metric columns, about 100 bytes a row) and
checked: a Parquet file written by ``smr-viz sweep``, whose schema metadata (``smr_viz.sweep``) names its
axes and metrics, with the columns of those names and types; at most MAX_ROWS rows. Nothing else in a
file is used (its content is data, never code). Files are read by path only, as the operator names them
(``sweep-plot``, ``server.py --sweep``): decoding Parquet can make a small file gigabytes large, so bytes
from a stranger are never read.

The map: each axis is the sorted distinct values of its column, one cell each (a grid's values, evenly
spaced whatever their spacing, with their values as tick labels); an axis with more than MAX_CATEGORIES
distinct values (random samples) is cut into ``bins`` equal bins. The rows of a cell (those that share
its x and y, over all other axes) are reduced: ``max`` (the worst case; a run without the metric, e.g.
a settling time of a run that never settled, counts as worse than any), ``min`` (the best case over the
runs with the metric), ``mean`` or ``median`` (over the runs with the metric). ``reached`` is a metric
of its own: the fraction of a cell's runs that settled (ended ok, inside the band), reduced by ``mean``
by default. ``where`` keeps the rows at one value of an axis (the nearest one it has).
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ..params import shown

__all__ = [
    "HeatmapError",
    "SweepResult",
    "HeatMap",
    "PixelMap",
    "load_result",
    "parse_where",
    "heat_map",
    "render_png",
    "render_rgb",
    "mark",
    "MAX_ROWS",
    "MAX_CATEGORIES",
    "REDUCTIONS",
    "UNITS",
]

MAX_ROWS = 20_000_000  # rows of a result read for a map (2e7 x ~100 bytes)
MAX_CATEGORIES = 64  # distinct values of an axis shown as cells; more are binned
MAX_BINS = 256
RING = (7.0, 12.0)  # px: the marker's inner and outer radius
REDUCTIONS = ("max", "min", "mean", "median")
METADATA_KEY = b"smr_viz.sweep"  # the key smr_viz.designsweep.store writes
UNITS = {
    "settling_time": "s", "last_outside": "s", "t_end": "s", "time_at_bound": "s", "peak_theta": "rad",
    "peak_u1": "N m", "peak_u2": "N m", "peak_tau1": "N m", "peak_tau2": "N m", "effort": "N^2 m^2 s",
    "final_position_error": "m", "final_heading_error": "rad", "reached": "fraction", "steps": "",
}  # fmt: skip


class HeatmapError(ValueError):
    """A result or a request that cannot be drawn; the message (one line) says why."""


@dataclass(frozen=True)
class SweepResult:
    """A checked sweep result: its axes and metrics (by the metadata), their columns, and the metadata."""

    name: str
    axes: tuple[str, ...]
    metrics: tuple[str, ...]
    columns: dict[str, np.ndarray]  # axis columns: float64 (NaN: u_max none) or object (strings); metrics: float64
    status: np.ndarray  # object array of "ok", "fallen", "diverged", "refused"
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def rows(self) -> int:
        return int(self.status.size)

    def numeric_axes(self) -> list[str]:
        return [a for a in self.axes if self.columns[a].dtype != object]

    @property
    def scenario(self) -> str:
        s = self.meta.get("spec", {}).get("scenario", {})
        return str(s.get("name", "")) if isinstance(s, dict) else ""


def load_result(source: str | Path, *, max_rows: int = MAX_ROWS) -> SweepResult:
    """Read and check the sweep result at path ``source``."""
    label = shown(str(source), 80)
    try:
        f = pq.ParquetFile(str(source))
    except FileNotFoundError:
        raise HeatmapError(f"sweep result {label} does not exist") from None
    except IsADirectoryError:
        raise HeatmapError(f"sweep result {label} is a directory") from None
    except (OSError, pa.ArrowException) as e:
        raise HeatmapError(f"{label} is not a Parquet file: {_first_line(e)}") from None
    meta_raw = (f.schema_arrow.metadata or {}).get(METADATA_KEY)
    if meta_raw is None:
        raise HeatmapError(f"{label} is a Parquet file but not a sweep result (no {METADATA_KEY.decode()} metadata)")
    try:
        meta = json.loads(meta_raw)
    except (ValueError, UnicodeDecodeError):
        raise HeatmapError(f"{label}: its sweep metadata is not JSON") from None
    axes, metrics = (meta.get(k) if isinstance(meta, dict) else None for k in ("axes", "metrics"))
    if not (isinstance(axes, list) and isinstance(metrics, list) and all(isinstance(a, str) for a in axes + metrics)):
        raise HeatmapError(f"{label}: its sweep metadata does not name its axes and metrics")
    rows = f.metadata.num_rows
    if rows > max_rows:
        raise HeatmapError(f"{label} has {rows} rows; a map reads at most {max_rows:.3g}")
    schema = f.schema_arrow
    want: dict[str, tuple[pa.DataType, ...]] = {"status": (pa.string(),)}
    for a in axes:
        want[a] = (pa.float64(), pa.string())
    for m in metrics:
        want[m] = (pa.float64(), pa.int64())
    for col, kinds in want.items():
        i = schema.get_field_index(col)
        if i < 0:
            raise HeatmapError(f"{label}: the column {shown(col)} its metadata names is missing")
        if schema.field(i).type not in kinds:
            raise HeatmapError(f"{label}: the column {shown(col)} is {schema.field(i).type}, not {kinds[0]}")
    try:
        table = f.read(columns=list(want))
    except (OSError, pa.ArrowException) as e:
        raise HeatmapError(f"{label}: cannot be read: {_first_line(e)}") from None
    columns: dict[str, np.ndarray] = {}
    for col in [*axes, *metrics]:
        arr = table.column(col)
        if pa.types.is_string(arr.type):
            columns[col] = np.array(arr.to_pylist(), dtype=object)
        else:
            columns[col] = arr.cast(pa.float64()).to_numpy(zero_copy_only=False)  # nulls -> NaN
    status = np.array(table.column("status").to_pylist(), dtype=object)
    return SweepResult(label, tuple(axes), tuple(metrics), columns, status, meta)


def _first_line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return shown(text[0] if text else type(e).__name__, 200).strip("'")


def parse_where(items: Sequence[str]) -> dict[str, float | str]:
    """``NAME=VALUE`` items (a number, or text for a choice axis) as a mapping."""
    out: dict[str, float | str] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name, text = name.strip(), text.strip()
        if not sep or not name or not text:
            raise HeatmapError(f"--where expects NAME=VALUE, got {shown(item)}")
        try:
            value: float | str = float(text)
            if not math.isfinite(value):
                raise HeatmapError(f"--where {shown(name)}: the value must be finite, got {shown(text)}")
        except ValueError:
            value = text
        out[name] = value
    return out


@dataclass(frozen=True)
class _AxisCells:
    """How one axis is cut into cells: labels of the cells, each row's cell, and value -> position (in cells)."""

    name: str
    labels: list[str]
    cell: np.ndarray
    edges: np.ndarray  # binned: the bin edges; else the sorted distinct values
    binned: bool

    def position(self, value: float | str) -> float:
        """Where ``value`` falls, in cell units (cell i spans i - 0.5 .. i + 0.5); NaN if it has no place (a
        label the axis does not have, a number on an axis of labels, NaN). ``"none"`` is u_max's unbounded cell."""
        if isinstance(value, str):
            return float(self.labels.index(value)) if value in self.labels and not self.binned else math.nan
        if self.edges.dtype == object or not math.isfinite(value):
            return math.nan
        if self.binned:
            lo, hi = float(self.edges[0]), float(self.edges[-1])
            return (value - lo) / (hi - lo) * (len(self.edges) - 1) - 0.5 if hi > lo else 0.0
        vals = self.edges.astype(float)
        if vals.size == 1:
            return 0.0
        if value < vals[0] or value > vals[-1]:  # beyond the ends: continue the end cells' spacing
            i = 0 if value < vals[0] else vals.size - 2
            return i + (value - vals[i]) / (vals[i + 1] - vals[i])
        return float(np.interp(value, vals, np.arange(vals.size, dtype=float)))


def _fmt(v: float) -> str:
    return f"{v:.3g}"


def _cells(name: str, col: np.ndarray, bins: int) -> _AxisCells:
    if col.dtype == object:
        values = sorted({str(v) for v in col})
        index = {v: i for i, v in enumerate(values)}
        return _AxisCells(name, values, np.array([index[str(v)] for v in col]), np.array(values, dtype=object), False)
    finite = col[np.isfinite(col)]
    distinct = np.unique(finite)
    has_none = bool(np.isnan(col).any())  # u_max = none
    if distinct.size <= MAX_CATEGORIES or has_none:
        labels = [_fmt(v) for v in distinct] + (["none"] if has_none else [])
        cell = np.searchsorted(distinct, col)
        cell[np.isnan(col)] = distinct.size
        return _AxisCells(name, labels, cell, distinct, False)
    edges = np.linspace(float(distinct[0]), float(distinct[-1]), bins + 1)
    cell = np.clip(np.searchsorted(edges, col, side="right") - 1, 0, bins - 1)
    labels = [f"{_fmt(a)}..{_fmt(b)}" for a, b in itertools.pairwise(edges)]
    return _AxisCells(name, labels, cell, edges, True)


@dataclass(frozen=True)
class HeatMap:
    """A metric reduced on the cells of two axes: ``values[iy, ix]`` (NaN: no value), ``counts`` runs per cell,
    ``missing`` runs without the metric per cell."""

    source: str
    scenario: str
    x: _AxisCells
    y: _AxisCells
    metric: str
    reduce: str
    values: np.ndarray
    counts: np.ndarray
    missing: np.ndarray
    where: dict[str, float | str]
    rows: int

    def summary(self) -> str:
        shown_cells = int(np.isfinite(self.values).sum())
        per = self.counts[self.counts > 0]
        runs = f"{int(per.min())}" if per.size and per.min() == per.max() else f"{int(per.min())}-{int(per.max())}"
        rng = ""
        if shown_cells:
            v = self.values[np.isfinite(self.values)]
            rng = f", {_fmt(float(v.min()))} .. {_fmt(float(v.max()))} {UNITS.get(self.metric, '')}".rstrip()
        return (
            f"{self.metric} ({self.reduce} of {runs} runs a cell) over {self.x.name} x {self.y.name}, "
            f"{len(self.x.labels)} x {len(self.y.labels)} cells, {shown_cells} with a value{rng}"
        )

    @property
    def title(self) -> str:
        unit = UNITS.get(self.metric, "")
        what = "fraction of runs that settled" if self.metric == "reached" else self.metric.replace("_", " ")
        fixed = ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}" for k, v in self.where.items())
        head = f"{self.scenario}: " if self.scenario else ""
        return f"{head}{what}{f' [{unit}]' if unit and unit != 'fraction' else ''}" + (f" at {fixed}" if fixed else "")


def _resolve_metric(result: SweepResult, metric: str) -> str:
    if metric == "reached" or metric in result.metrics:
        return metric
    hits = [m for m in result.metrics if m.startswith(metric)]
    if len(hits) == 1:
        return hits[0]
    choices = ", ".join([*result.metrics, "reached"])
    if hits:
        raise HeatmapError(
            f"--metric {shown(metric)} names several metrics ({', '.join(hits)}); choose one of {choices}"
        )
    raise HeatmapError(f"--metric {shown(metric)}: {result.name} has no such metric; choose one of {choices}")


def heat_map(
    result: SweepResult,
    x: str,
    y: str,
    metric: str = "settling_time",
    *,
    reduce: str | None = None,
    where: Mapping[str, float | str] | None = None,
    bins: int = 24,
) -> HeatMap:
    """The map of ``metric`` over axes ``x`` (across) and ``y`` (up); see the module docstring."""
    for flag, name in (("--x", x), ("--y", y)):
        if name not in result.axes:
            axes = ", ".join(result.axes) or "(none)"
            raise HeatmapError(f"{flag} {shown(name)}: {result.name} has no such axis; its axes are {axes}")
    if x == y:
        raise HeatmapError(f"--x and --y are both {shown(x)}; give two different axes")
    if not 1 <= bins <= MAX_BINS:
        raise HeatmapError(f"--bins {bins}: from 1 to {MAX_BINS}")
    metric = _resolve_metric(result, metric)
    reduce = reduce or ("mean" if metric == "reached" else "max")
    if reduce not in REDUCTIONS:
        raise HeatmapError(f"--reduce {shown(reduce)}: choose one of {', '.join(REDUCTIONS)}")
    keep = np.ones(result.rows, dtype=bool)
    fixed: dict[str, float | str] = {}
    for name, value in (where or {}).items():
        if name not in result.axes or name in (x, y):
            raise HeatmapError(
                f"--where {shown(name)}: not one of the other axes ({', '.join(a for a in result.axes if a not in (x, y))})"
            )
        col = result.columns[name]
        if col.dtype == object:
            if str(value) not in set(col.tolist()):
                raise HeatmapError(
                    f"--where {name}: {shown(value)} is not one of its values ({', '.join(sorted(set(col.tolist())))})"
                )
            keep &= col == str(value)
            fixed[name] = str(value)
        else:
            if isinstance(value, str):
                raise HeatmapError(f"--where {name}: expected a number, got {shown(value)}")
            vals = np.unique(col[np.isfinite(col)])
            nearest = float(vals[np.argmin(np.abs(vals - value))]) if vals.size else math.nan
            keep &= col == nearest
            fixed[name] = nearest
    if not keep.any():
        raise HeatmapError(f"{result.name}: no rows left after --where")
    if metric == "reached":
        settle = result.columns.get("settling_time")
        if settle is None:
            raise HeatmapError(f"--metric reached needs the settling_time column, which {result.name} does not have")
        v = np.isfinite(settle).astype(float)
    else:
        v = result.columns[metric].astype(float)
    xc, yc = _cells(x, result.columns[x][keep], bins), _cells(y, result.columns[y][keep], bins)
    v = v[keep]
    nx, ny = len(xc.labels), len(yc.labels)
    cell = yc.cell * nx + xc.cell
    counts = np.bincount(cell, minlength=nx * ny)
    missing = np.bincount(cell, weights=~np.isfinite(v), minlength=nx * ny).astype(int)
    values = np.full(nx * ny, np.nan)
    order = np.argsort(cell, kind="stable")
    starts = np.searchsorted(cell[order], np.arange(nx * ny))
    ends = np.searchsorted(cell[order], np.arange(nx * ny), side="right")
    for c in np.flatnonzero(counts):
        vals = v[order[starts[c] : ends[c]]]
        ok = vals[np.isfinite(vals)]
        if reduce == "max":
            values[c] = np.nan if ok.size < vals.size else ok.max()
        elif ok.size:
            values[c] = {"min": np.min, "mean": np.mean, "median": np.median}[reduce](ok)
    return HeatMap(
        result.name, result.scenario, xc, yc, metric, reduce, values.reshape(ny, nx), counts.reshape(ny, nx),
        missing.reshape(ny, nx), fixed, int(keep.sum()),
    )  # fmt: skip


# ---- drawing -------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PixelMap:
    """Cell positions -> pixels (column, row from the top) of a rendered map: affine in each axis."""

    x0: float
    sx: float
    y0: float
    sy: float
    width: int
    height: int

    def pixel(self, px: float, py: float) -> tuple[float, float]:
        return self.x0 + self.sx * px, self.y0 + self.sy * py


def _figure(hm: HeatMap, size: tuple[float, float], dpi: int) -> tuple[Any, Any]:
    try:
        from matplotlib.colors import ListedColormap
        from matplotlib.figure import Figure
    except ImportError:
        raise HeatmapError("drawing a map needs matplotlib: pip install 'smr-viz[plot]'") from None
    import matplotlib as mpl

    fig = Figure(figsize=size, dpi=dpi, layout="constrained")
    ax = fig.add_subplot()
    cmap = mpl.colormaps["viridis"]
    if hm.metric == "reached":
        cmap = ListedColormap(mpl.colormaps["RdYlGn"](np.linspace(0.1, 0.9, 256)))
    cmap = cmap.with_extremes(bad="#d9d9d9")
    data = np.ma.masked_invalid(hm.values)
    finite = hm.values[np.isfinite(hm.values)]
    vmin, vmax = (
        (0.0, 1.0)
        if hm.metric == "reached"
        else ((float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0))
    )
    if vmin == vmax:
        vmin, vmax = vmin - 0.5, vmax + 0.5
    im = ax.imshow(data, origin="lower", aspect="auto", cmap=cmap, vmin=vmin, vmax=vmax, interpolation="nearest")
    nx, ny = len(hm.x.labels), len(hm.y.labels)

    def ticks(n: int) -> list[int]:
        step = max(1, math.ceil(n / 10))
        return list(range(0, n, step))

    ax.set_xticks(ticks(nx), [hm.x.labels[i] for i in ticks(nx)], rotation=45 if hm.x.binned or nx > 8 else 0,
                  ha="right" if hm.x.binned or nx > 8 else "center", fontsize=8)  # fmt: skip
    ax.set_yticks(ticks(ny), [hm.y.labels[i] for i in ticks(ny)], fontsize=8)
    ax.set_xlabel(hm.x.name)
    ax.set_ylabel(hm.y.name)
    ax.set_title(hm.title, fontsize=9)
    if nx * ny <= 150:
        for iy in range(ny):
            for ix in range(nx):
                val = hm.values[iy, ix]
                if hm.counts[iy, ix] == 0:
                    continue
                text = "-" if not np.isfinite(val) else (f"{val:.0%}" if hm.metric == "reached" else f"{val:.3g}")
                shade = 0.0 if not np.isfinite(val) else (val - vmin) / (vmax - vmin)
                ax.text(
                    ix,
                    iy,
                    text,
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="black" if shade > 0.55 else "white" if np.isfinite(val) else "black",
                )
    bar = fig.colorbar(im, ax=ax, shrink=0.9)
    unit = UNITS.get(hm.metric, "")
    bar.set_label(f"{hm.reduce} of {hm.metric}" + (f" [{unit}]" if unit and unit != "fraction" else ""), fontsize=8)
    if hm.missing.any() and hm.metric != "reached":
        settling = hm.metric in ("settling_time", "last_outside")
        if hm.reduce == "max":
            why = "did not settle (fell, diverged or ended outside the band)" if settling else "has no value"
            what = f"grey / '-': a run of the cell {why}"
        else:
            what = f"grey / '-': {'no run of the cell settled' if settling else 'no run of the cell has a value'}"
        fig.supxlabel(what, x=0.01, ha="left", fontsize=7, color="#555555")  # in the layout: below the x label
    return fig, ax


def render_png(hm: HeatMap, path: Path, *, size: tuple[float, float] = (6.4, 4.8), dpi: int = 110) -> None:
    """Write the map as a PNG."""
    fig, _ax = _figure(hm, size, dpi)
    with open(path, "wb") as f:
        fig.savefig(f, format="png")


def render_rgb(hm: HeatMap, *, size: tuple[float, float] = (4.6, 3.8), dpi: int = 100) -> tuple[np.ndarray, PixelMap]:
    """The map as an (H, W, 3) uint8 image and the pixel map of its cells (for :func:`mark`)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig, ax = _figure(hm, size, dpi)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    h, w = rgba.shape[:2]
    (ax0, ay0), (ax1, ay1) = ax.transData.transform([(0.0, 0.0), (1.0, 1.0)])
    return np.ascontiguousarray(rgba[:, :, :3]), PixelMap(ax0, ax1 - ax0, h - ay0, -(ay1 - ay0), w, h)


def mark(rgb: np.ndarray, pixels: PixelMap, hm: HeatMap, xv: float | str, yv: float | str) -> tuple[np.ndarray, bool]:
    """A copy of the map with a ring at (xv, yv) (axis values); and whether the point lies on the map.

    A point beyond the map's cells is drawn at its edge, as a hollow square."""
    px, py = hm.x.position(xv), hm.y.position(yv)
    out = rgb.copy()
    if not (math.isfinite(px) and math.isfinite(py)):
        return out, False
    nx, ny = len(hm.x.labels), len(hm.y.labels)
    inside = -0.5 <= px <= nx - 0.5 and -0.5 <= py <= ny - 0.5
    px, py = min(max(px, -0.5), nx - 0.5), min(max(py, -0.5), ny - 0.5)
    cx, cy = pixels.pixel(px, py)
    yy, xx = np.mgrid[0 : rgb.shape[0], 0 : rgb.shape[1]]
    if inside:
        d = np.hypot(xx - cx, yy - cy)
        out[(d >= RING[0]) & (d <= RING[1])] = (0, 0, 0)
        out[(d >= RING[0] + 1.5) & (d <= RING[1] - 1.5)] = (255, 255, 255)
        out[d <= 2.0] = (0, 0, 0)
    else:
        d = np.maximum(np.abs(xx - cx), np.abs(yy - cy))
        out[(d >= RING[0]) & (d <= RING[1])] = (220, 0, 0)
    return out, inside
