"""What the Analysis panel draws, as uPlot data and options: built from the core's results, no viser here.

- :func:`locus_views`: the sigma locus (:func:`smr_viz.portraits.sigma_locus`) as two charts: the
  eigenvalues in the complex plane as sigma sweeps its range (a root locus in sigma, the current
  sigma's eigenvalues marked), and the largest real part against sigma with the stable interval
  shaded, eq. 17's bound and the current sigma drawn.
- :func:`roa_view`: the region of attraction (:func:`smr_viz.analysis.roa_map`): a point per start
  (theta0, theta_dot0), coloured settled / stayed up / fell, with the current run's trajectory.
- :func:`phase_view`: the current run's (theta, theta_dot) over the closed levels of E_c
  (:func:`smr_viz.portraits.phase_portrait`).
- :func:`table2_html`: Table 2 (:func:`smr_viz.analysis.table2`) with units and a definition for
  every column.

uPlot draws a series' points in the order of the rows and does not break a line at NaN (it joins the
points on either side), so every curve here is a series of its own rows (NaN in the others'), rows that
are not sorted in x are framed by a first and a last row holding the x range (uPlot finds the rows to
draw by bisecting x as if sorted), and each chart's ranges, ticks and tick labels are fixed here
(:mod:`smr_viz.app.charts`).
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..analysis import ROA_FELL, ROA_SETTLED, ROA_UP, RoaMap, Table2Row
from ..portraits import PhasePortrait, SigmaLocus
from .charts import MINUS, Axis, axis_for, uplot_axis, value_range

__all__ = [
    "ChartView",
    "locus_views",
    "locus_text",
    "phase_series",
    "phase_ranges",
    "phase_text",
    "roa_view",
    "phase_view",
    "table2_html",
    "sigma_axis",
    "LOCUS_SERIES",
    "REAL_SERIES",
    "ROA_SERIES",
    "PHASE_LEVELS",
    "PHASE_SERIES",
]

PHASE_LEVELS = 6  # level series of the phase chart (the portrait's levels, and the one the run started on)
GREEN, AMBER, GREY = "#2ca02c", "#e8a317", "#9e9e9e"


@dataclass(frozen=True)
class ChartView:
    """A chart's data (C-contiguous float64 arrays), scales and axes props, and a line saying what it shows."""

    data: tuple[np.ndarray, ...]
    scales: dict[str, Any]
    axes: tuple[dict[str, Any], ...]
    text: str = ""


def _columns(rows: int, n: int) -> np.ndarray:
    return np.full((n, rows), np.nan)


def _framed(block: np.ndarray, x0: float, x1: float) -> tuple[np.ndarray, ...]:
    """``block`` (series x rows, row 0 = x) with a first and a last row holding the x range (NaN elsewhere).

    A row whose x lies outside [x0, x1] (the locus's stiff pole far to the left) is not drawn: its x is put on
    the range's edge and its values are NaN, so that no x beyond the first and the last row misleads uPlot's
    bisection."""
    n, m = block.shape
    out = np.full((n, m + 2), np.nan)
    out[:, 1 : m + 1] = block
    x = out[0, 1 : m + 1]
    beyond = np.isfinite(x) & ((x < x0) | (x > x1))
    out[1:, 1 : m + 1][:, beyond] = np.nan
    out[0, 1 : m + 1] = np.clip(x, x0, x1)
    out[0, 0], out[0, m + 1] = x0, x1
    return tuple(np.ascontiguousarray(r) for r in out)


def _scales(x: Axis, y: Axis, ykey: str = "y") -> dict[str, Any]:
    return {"x": {"time": False, "auto": False, "range": (x.lo, x.hi)}, ykey: {"auto": False, "range": value_range(y)}}


# ---- sigma locus ----------------------------------------------------------------------------------------
LOCUS_SERIES: tuple[dict[str, Any], ...] = (
    {"label": "Re \u03bb [1/s]"},
    {"label": "branch 1", "stroke": "#1f77b4", "width": 1.5},
    {"label": "branch 2", "stroke": "#ff7f0e", "width": 1.5},
    {"label": "branch 3", "stroke": "#9467bd", "width": 1.5},
    {"label": "now", "stroke": "#d62728", "width": 0, "points": {"show": True, "size": 9, "fill": "#d62728"}},
    {"label": "Re \u03bb = 0", "stroke": "#444", "width": 1, "dash": (4, 4)},
)
REAL_SERIES: tuple[dict[str, Any], ...] = (
    {"label": "\u03c3"},
    # the band: y at the top inside the stable interval and at the bottom outside, filled down to far below
    {"label": "stable", "stroke": "rgba(44,160,44,0)", "width": 0, "fill": "rgba(44,160,44,0.18)", "fillTo": -1e9},
    {"label": "largest Re \u03bb [1/s]", "stroke": "#1f77b4", "width": 2},
    {"label": "eq. 17 bound", "stroke": "#555", "width": 1.5, "dash": (6, 4)},
    {"label": "\u03c3 now", "stroke": "#d62728", "width": 2},
    {"label": "0", "stroke": "#444", "width": 1},
)
_SIGMA_TICKS = (-1000, -500, -200, -100, -50, -20, -10, -5, -2, -1, -0.5, -0.2, -0.1, -0.05, -0.02, -0.01, -0.005,
                -0.002, -0.001)  # fmt: skip


def sigma_axis(sigmas: np.ndarray) -> tuple[Axis, np.ndarray]:
    """The x axis of a chart against sigma < 0 on a log scale of |sigma| (x = -log10 |sigma|, sigma = -5 on
    the left, -0.01 on the right) with ticks at 1, 2, 5 times powers of ten labelled with sigma's value;
    and the x of each of ``sigmas``."""
    x = -np.log10(-np.asarray(sigmas, dtype=np.float64))
    lo, hi = float(x.min()), float(x.max())
    ticks = [(-math.log10(-s), s) for s in _SIGMA_TICKS if lo - 1e-9 <= -math.log10(-s) <= hi + 1e-9]
    labels = tuple(f"{s:g}".replace("-", MINUS) for _, s in ticks)
    return Axis(lo, hi, tuple(t for t, _ in ticks), labels), x


def locus_views(loc: SigmaLocus) -> tuple[ChartView, ChartView]:
    """(the root locus in the complex plane, the largest real part against sigma)."""
    ev = loc.eigenvalues
    n = len(loc.sigma)
    # the complex plane: the slow part (the stiff pole runs off to -1/sigma^2: the range leaves it out)
    mod = np.abs(ev)
    near = ev[mod < max(60.0, 3.0 * float(np.sort(np.abs(loc.current_eigenvalues))[1]))]
    re_lo = min(-2.0, float(np.real(near).min()) if near.size else -2.0)
    re_hi = max(1.0, float(np.real(near).max()) if near.size else 1.0)
    im = max(1.0, float(np.abs(np.imag(near)).max()) if near.size else 1.0)
    xa = axis_for(re_lo - 0.05 * (re_hi - re_lo), re_hi + 0.05 * (re_hi - re_lo))
    ya = axis_for(-1.08 * im, 1.08 * im)
    rows = 3 * n + 3 + 2
    block = _columns(rows, len(LOCUS_SERIES))
    for k in range(3):
        block[0, k * n : (k + 1) * n] = np.real(ev[:, k])
        block[1 + k, k * n : (k + 1) * n] = np.imag(ev[:, k])
    cur = loc.current_eigenvalues
    block[0, 3 * n : 3 * n + 3] = np.real(cur)
    block[4, 3 * n : 3 * n + 3] = np.imag(cur)
    block[0, 3 * n + 3 :] = 0.0
    block[5, 3 * n + 3 :] = (ya.lo, ya.hi)
    plane = ChartView(
        _framed(block, xa.lo, xa.hi),
        _scales(xa, ya),
        (
            uplot_axis(xa, scale="x", side=2, label="real part [1/s]"),
            uplot_axis(ya, scale="y", side=3, label="imaginary part [1/s]"),
        ),
    )
    # the largest real part against sigma, the stable interval shaded, eq. 17's bound, sigma now
    sx, x = sigma_axis(loc.sigma)
    top = loc.max_real
    span = float(np.nanmax(np.abs(top[np.isfinite(top)]))) if np.isfinite(top).any() else 1.0
    inner = top[(top < 0) & np.isfinite(top)]
    y = min(6.0, max(0.5, 1.3 * (float(-inner.min()) if inner.size else 0.5 * span)))
    ya2 = axis_for(-y, y)
    y_lo, y_hi = ya2.lo, value_range(ya2)[1]  # the band and the lines up to the top of the chart
    extra: list[tuple[float, int, float]] = []  # (x, series, value): rows of the vertical lines and the band's edges

    def vertical(sigma: float, series: int) -> None:
        xs = -math.log10(-sigma)
        if sx.lo <= xs <= sx.hi:
            extra.extend(((xs, series, y_lo), (xs, series, y_hi)))

    stable = loc.stable
    band = np.full(n, y_lo)
    if stable is not None:
        lo_s, hi_s = stable
        inside = (loc.sigma > lo_s) & (loc.sigma < hi_s)
        band[inside] = y_hi
        if math.isfinite(lo_s) and lo_s < 0:
            xs = -math.log10(-lo_s)
            if sx.lo <= xs <= sx.hi:
                extra.extend(((xs, 1, y_lo), (xs + 1e-12, 1, y_hi)))
        if hi_s < 0:
            xs = -math.log10(-hi_s)
            if sx.lo <= xs <= sx.hi:
                extra.extend(((xs, 1, y_hi), (xs + 1e-12, 1, y_lo)))
    vertical(loc.eq17[0], 3)
    vertical(loc.current, 4)
    m = n + len(extra)
    block = _columns(m, len(REAL_SERIES))
    block[0, :n] = x
    block[1, :n] = band
    block[2, :n] = np.clip(top, y_lo - 10 * (y_hi - y_lo), y_hi + 10 * (y_hi - y_lo))
    block[5, :n] = 0.0
    for i, (xs, series, value) in enumerate(extra):
        block[0, n + i] = xs
        block[series, n + i] = value
        if series == 1:
            block[5, n + i] = 0.0
    order = np.argsort(block[0], kind="stable")  # x sorted: the band's edges and the lines in place
    block = block[:, order]
    real = ChartView(
        tuple(np.ascontiguousarray(r) for r in block),
        _scales(sx, ya2),
        (
            uplot_axis(sx, scale="x", side=2, label="\u03c3 (log scale)"),
            uplot_axis(ya2, scale="y", side=3, label="largest Re \u03bb [1/s]"),
        ),
    )
    return plane, real


def locus_text(loc: SigmaLocus) -> str:
    """What the sigma locus shows, in words, for the gains it was computed for."""
    ev = ", ".join(_complex(e) for e in loc.current_eigenvalues)
    if loc.stable is None:
        where = "no sigma makes the upright asymptotically stable for these gains"
    else:
        lo, hi = loc.stable
        lo_t = "-inf" if lo == -math.inf else f"{lo:.4g}"
        where = f"asymptotically stable for {lo_t} < \u03c3 < {hi:.4g} (green)"
    return (
        f"\u03c3 = {loc.current:g}: eigenvalues {ev} 1/s. The upright is {where}; eq. 17's bound for the "
        f"energy-shaping term alone is {loc.eq17[0]:.4g} < \u03c3 < 0 (dashed)."
    ).replace("-", MINUS)


def _complex(z: complex) -> str:
    if abs(z.imag) < 1e-9 * max(1.0, abs(z)):
        return f"{z.real:.3g}"
    return f"{z.real:.3g} {'+' if z.imag >= 0 else '-'} {abs(z.imag):.3g}j"


# ---- region of attraction ----------------------------------------------------------------------------------
ROA_SERIES: tuple[dict[str, Any], ...] = (
    {"label": "\u03b80 [rad]"},
    {"label": "settled", "stroke": GREEN, "width": 0, "points": {"show": True, "size": 5, "fill": GREEN, "width": 0}},
    {"label": "stayed up", "stroke": AMBER, "width": 0, "points": {"show": True, "size": 5, "fill": AMBER, "width": 0}},
    {"label": "fell", "stroke": GREY, "width": 0, "points": {"show": True, "size": 5, "fill": GREY, "width": 0}},
    {"label": "this run", "stroke": "#1f4fb4", "width": 2},
    {"label": "its start", "stroke": "#000", "width": 0, "points": {"show": True, "size": 8, "fill": "#000"}},
)  # fmt: skip


def roa_view(
    m: RoaMap, trajectory: tuple[np.ndarray, np.ndarray] | None, start: tuple[float, float] | None
) -> ChartView:
    """The map as points per start and class, the run's (theta, theta_dot) and its start over it."""
    th, td = m.theta0, m.theta_dot0
    TD, TH = np.meshgrid(td, th, indexing="ij")
    order = np.argsort(TH.ravel(order="F"), kind="stable")  # by theta0 (x), then theta_dot0
    xs = TH.ravel(order="F")[order]
    ys = TD.ravel(order="F")[order]
    codes = m.code.ravel(order="F")[order]
    k = len(xs)
    t = 0 if trajectory is None else len(trajectory[0])
    block = _columns(k + t + 1, len(ROA_SERIES))
    block[0, :k] = xs
    for series, code in ((1, ROA_SETTLED), (2, ROA_UP), (3, ROA_FELL)):
        block[series, :k] = np.where(codes == code, ys, np.nan)
    if trajectory is not None and t:
        block[0, k : k + t] = trajectory[0]
        block[4, k : k + t] = trajectory[1]
    if start is not None:
        block[0, k + t] = start[0]
        block[5, k + t] = start[1]
    dx = 0.5 * (th[-1] - th[0]) / max(1, len(th) - 1)
    dy = 0.5 * (td[-1] - td[0]) / max(1, len(td) - 1)
    xa = axis_for(float(th[0]) - dx, float(th[-1]) + dx)
    ya = axis_for(float(td[0]) - dy, float(td[-1]) + dy)
    settled, up = 100 * m.fraction(ROA_SETTLED), 100 * (m.fraction(ROA_UP) - m.fraction(ROA_SETTLED))
    text = (
        f"{len(th)} \u00d7 {len(td)} starts, {m.duration:g} s each: settled {settled:.0f} %, stayed up but did "
        f"not settle {up:.0f} %, fell {100 - settled - up:.0f} %."
    )
    return ChartView(
        _framed(block, xa.lo, xa.hi),
        _scales(xa, ya),
        (
            uplot_axis(xa, scale="x", side=2, label="start tilt \u03b80 [rad]"),
            uplot_axis(ya, scale="y", side=3, label="start rate \u03b8\u03070 [rad/s]"),
        ),
        text,
    )


# ---- phase portrait ---------------------------------------------------------------------------------------
PHASE_SERIES: tuple[dict[str, Any], ...] = (
    {"label": "\u03b8 [rad]"},
    *({"label": f"E_c level {k + 1}", "stroke": "#b9a3d6", "width": 1.2} for k in range(PHASE_LEVELS)),
    {"label": "this run", "stroke": "#1f4fb4", "width": 2},
    {"label": "now", "stroke": "#d62728", "width": 0, "points": {"show": True, "size": 9, "fill": "#d62728"}},
)
THROUGH_STROKE = "#6a3d9a"


def phase_series(through: int | None) -> tuple[dict[str, Any], ...]:
    """The phase chart's series, the level the run started on drawn darker."""
    out = list(PHASE_SERIES)
    if through is not None and through < PHASE_LEVELS:
        out[1 + through] = {**out[1 + through], "stroke": THROUGH_STROKE, "width": 2}
    return tuple(out)


def phase_ranges(p: PhasePortrait | None, trajectory: tuple[np.ndarray, np.ndarray] | None) -> tuple[float, float]:
    """The half-ranges (theta, theta_dot) that hold the levels and the trajectory."""
    th = thd = 0.0
    if p is not None:
        for c in p.curves[:PHASE_LEVELS]:
            th = max(th, float(np.max(np.abs(c[:, 0]))))
            thd = max(thd, float(np.nanmax(np.abs(c[:, 1]))))
    if trajectory is not None and len(trajectory[0]):
        good = np.isfinite(trajectory[0]) & np.isfinite(trajectory[1])
        if good.any():
            th = max(th, float(np.max(np.abs(trajectory[0][good]))))
            thd = max(thd, float(np.max(np.abs(trajectory[1][good]))))
    return max(th, 0.05), max(thd, 0.2)


def phase_view(p: PhasePortrait | None, trajectory: tuple[np.ndarray, np.ndarray] | None,
               axes: tuple[Axis, Axis]) -> ChartView:  # fmt: skip
    """The levels of ``p`` (the first PHASE_LEVELS of them) and the run's (theta, theta_dot), on the given axes."""
    curves = [] if p is None else list(p.curves[:PHASE_LEVELS])
    t = 0 if trajectory is None else len(trajectory[0])
    sizes = [len(c) for c in curves]
    rows = sum(sizes) + t + (1 if t else 0)
    block = _columns(rows, len(PHASE_SERIES))
    r = 0
    for k, c in enumerate(curves):
        block[0, r : r + len(c)] = c[:, 0]
        block[1 + k, r : r + len(c)] = c[:, 1]
        r += len(c)
    if trajectory is not None and t:
        block[0, r : r + t] = trajectory[0]
        block[1 + PHASE_LEVELS, r : r + t] = trajectory[1]
        block[0, r + t] = trajectory[0][-1]
        block[2 + PHASE_LEVELS, r + t] = trajectory[1][-1]
    xa, ya = axes
    return ChartView(
        _framed(block, xa.lo, xa.hi),
        _scales(xa, ya),
        (
            uplot_axis(xa, scale="x", side=2, label="tilt \u03b8 [rad]"),
            uplot_axis(ya, scale="y", side=3, label="tilt rate \u03b8\u0307 [rad/s]"),
        ),
    )


def phase_text(p: PhasePortrait | None, k_d: float, k_c: float) -> str:
    if p is None:
        return "computing the levels of E_c ..."
    if p.limit == 0:
        return (
            f"For \u03c3 = {p.sigma:g} the shaped energy E_c has no peak at the upright (\u03c3 is outside eq. 17's "
            "interval), so there are no closed levels around it: energy shaping alone cannot hold the body."
        ).replace("-", MINUS)
    start = "; dark purple: the level the run started on" if p.through is not None else ""
    if k_d == 0.0 and k_c == 1.0:
        hint = "With k_d = 0 (and k_c = 1) E_c is conserved: the run stays on its level."
    elif k_d > 0:
        hint = "With k_d > 0 the run crosses the levels; inward (towards the upright) means the swing dies out."
    else:
        hint = "The run crosses the levels as the balance law adds or removes energy."
    return (
        f"Light purple: closed levels of E_c (eq. 16) for \u03c3 = {p.sigma:g}{start}; blue: the run (the chosen "
        f"window); red dot: now. {hint}"
    ).replace("-", MINUS)


# ---- Table 2 -------------------------------------------------------------------------------------------------------
TABLE2_COLUMNS = (
    ("\u03b80 [rad]", "the tilt the body starts from, at rest"),
    ("max |u1| [N m]", "the largest torque of the undamped swing that follows (u1 = u_c, k_c = 1, k_d = 0)"),
    ("falls below [N m]", "the torque bound below which the body falls instead of swinging back"),
    ("u* [N m]", "the torque that just holds the body still at \u03b80 (a h g sin \u03b80 / (a + h r cos \u03b80))"),
    ("max |r \u03c6\u0308| [m/s\u00b2]", "the largest acceleration of the robot along the ground"),
)


def _cell(v: float | None, digits: int = 4) -> str:
    if v is None:
        return ""
    if not math.isfinite(v):
        return "\u2013"  # no value: the body never falls below any bound tried
    return f"{v:.{digits}g}".replace("-", MINUS)


def table2_html(rows: Sequence[Table2Row], sigma: float) -> str:
    """Table 2 as an HTML table: a row per theta0, the paper's columns with their units, the paper's value beside
    each of ours (where the paper has one: sigma = -0.2 and its theta0s), and what each column means."""
    th = 'style="padding:2px 4px;border-bottom:1px solid #bbb;text-align:right;vertical-align:bottom"'
    td = 'style="padding:2px 4px;text-align:right;white-space:nowrap"'
    paper = 'style="padding:2px 4px;text-align:right;white-space:nowrap;color:#777"'
    names = [html.escape(name) for name, _ in TABLE2_COLUMNS]
    head = [names[0]]
    for k, name in enumerate(names[1:], start=1):
        head.append(name)
        if k in _PAPER_OF:
            head.append("paper")
    out = [
        '<div style="font-size:0.8em;margin:0 0.5em">',
        f"<p>For this robot, \u03c3 = {_cell(sigma)}, undamped (k_c = 1, k_d = 0) as the paper made its table; "
        "grey: the paper's value.</p>",
        '<div style="overflow-x:auto"><table style="border-collapse:collapse">',
        "<tr>" + "".join(f"<th {th}>{h}</th>" for h in head) + "</tr>",
    ]
    for r in rows:
        ours = (r.max_input, r.divergence_input, r.holding_torque, r.max_accel)
        cells = [f"<td {td}>{_cell(r.theta0)}</td>"]
        for k, v in enumerate(ours, start=1):
            cells.append(f"<td {td}>{_cell(v)}</td>")
            if k in _PAPER_OF:
                cells.append(f"<td {paper}>{_cell(getattr(r, _PAPER_OF[k]))}</td>")
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table></div>")
    out.append("<p>" + "<br>".join(f"<b>{html.escape(n)}</b>: {html.escape(w)}." for n, w in TABLE2_COLUMNS))
    out.append("<br><b>paper</b>: the paper's Table 2 (\u03c3 = \u22120.2), beside the value it compares with.</p>")
    out.append("</div>")
    return "".join(out)


# the columns of TABLE2_COLUMNS (by index) the paper gives, and the Table2Row field of the paper's value
_PAPER_OF = {1: "paper_max_input", 2: "paper_divergence_input", 4: "paper_max_accel"}
