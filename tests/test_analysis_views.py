"""What the Analysis panel draws (smr_viz.app.analysis_views), from the core's results on small cases."""

from __future__ import annotations

import html
import math

import numpy as np

from smr_viz.analysis import ROA_FELL, ROA_SETTLED, ROA_UP, Table2Row, roa_map
from smr_viz.app.analysis_views import (
    LOCUS_SERIES,
    PHASE_LEVELS,
    PHASE_SERIES,
    REAL_SERIES,
    ROA_SERIES,
    TABLE2_COLUMNS,
    locus_text,
    locus_views,
    phase_text,
    phase_view,
    roa_view,
    sigma_axis,
    table2_html,
)
from smr_viz.app.charts import MINUS, axis_for
from smr_viz.params import Gains, RobotParams
from smr_viz.portraits import phase_portrait, sigma_locus

ROBOT = RobotParams()


def _uplot_ok(data: tuple[np.ndarray, ...], n_series: int) -> None:
    assert len(data) == n_series
    assert len({len(c) for c in data}) == 1
    assert all(c.dtype == np.float64 and c.flags.c_contiguous for c in data)
    x = data[0]
    finite = x[np.isfinite(x)]
    # the x range is the data's (uPlot takes the first and the last row, and bisects x to find what to draw)
    assert x[0] == finite.min() and x[-1] == finite.max()


def test_the_locus_charts_mark_the_current_sigma_and_shade_the_stable_interval() -> None:
    sigmas = -np.logspace(math.log10(5.0), math.log10(0.01), 120)
    loc = sigma_locus(ROBOT, Gains(), sigmas)
    plane, real = locus_views(loc)
    _uplot_ok(plane.data, len(LOCUS_SERIES))
    assert len(real.data) == len(REAL_SERIES) and np.all(np.diff(real.data[0]) >= 0)
    # the "now" series holds the current eigenvalues' imaginary parts at their real parts
    now = plane.data[4]
    rows = np.flatnonzero(np.isfinite(now))
    got = np.array(sorted(zip(plane.data[0][rows].tolist(), now[rows].tolist(), strict=True)))
    x0, x1 = plane.scales["x"]["range"]
    want = np.array(sorted((e.real, e.imag) for e in loc.current_eigenvalues if x0 <= e.real <= x1))
    assert len(want) >= 2
    np.testing.assert_allclose(got, want, rtol=1e-12)
    # the band is up inside the stable interval (-0.767, 0) and down outside
    sx, x = sigma_axis(loc.sigma)
    band = real.data[1]
    y_hi = real.scales["y"]["range"][1]
    inside = np.isin(real.data[0], x[(loc.sigma > loc.stable[0] + 1e-3)])
    outside = np.isin(real.data[0], x[(loc.sigma < loc.stable[0] - 1e-3)])
    assert np.all(band[inside] == y_hi) and np.all(band[outside] < y_hi)
    assert all(label.startswith(MINUS) for label in sx.labels)  # every sigma tick with its sign
    text = locus_text(loc)
    assert "\u03c3 = " in text and "eq. 17" in text and "-" not in text


def test_the_region_view_shows_each_start_once_in_its_class_and_the_run_over_it() -> None:
    m = roa_map(np.linspace(-1.5, 1.5, 7), np.linspace(-6.0, 6.0, 5), duration=2.0)
    traj = (np.array([0.5, 0.3, 0.1]), np.array([0.0, -0.4, -0.2]))
    v = roa_view(m, traj, (0.5, 0.0))
    _uplot_ok(v.data, len(ROA_SERIES))
    for series, code in ((1, ROA_SETTLED), (2, ROA_UP), (3, ROA_FELL)):
        assert int(np.isfinite(v.data[series]).sum()) == int((m.code == code).sum())
    assert int(np.isfinite(v.data[4]).sum()) == 3 and int(np.isfinite(v.data[5]).sum()) == 1
    assert "7 \u00d7 5 starts" in v.text


def test_the_phase_view_draws_the_levels_and_the_run_and_says_what_k_d_does() -> None:
    p = phase_portrait(ROBOT, -0.2, through=(1.0, 0.0))
    traj = (np.linspace(1.0, -1.0, 20), np.linspace(0.0, 0.5, 20))
    axes = (axis_for(-1.6, 1.6), axis_for(-6.0, 6.0))
    v = phase_view(p, traj, axes)
    _uplot_ok(v.data, len(PHASE_SERIES))
    drawn = sum(1 for k in range(PHASE_LEVELS) if np.isfinite(v.data[1 + k]).any())
    assert drawn == min(PHASE_LEVELS, len(p.curves))
    assert int(np.isfinite(v.data[1 + PHASE_LEVELS]).sum()) == 20
    assert "conserved" in phase_text(p, 0.0, 1.0) and "inward" in phase_text(p, 0.8, 10.0)
    none = phase_portrait(ROBOT, -10.0)
    assert "no closed levels" in phase_text(none, 0.8, 10.0)


def _table_cells(text: str) -> list[list[str]]:
    """The cells of the first HTML table in ``text``, row by row (header cells too)."""
    from html.parser import HTMLParser

    rows: list[list[str]] = []

    class Cells(HTMLParser):
        cell: list[str] | None = None

        def handle_starttag(self, tag: str, attrs: object) -> None:
            if tag == "tr":
                rows.append([])
            elif tag in ("td", "th"):
                self.cell = []

        def handle_endtag(self, tag: str) -> None:
            if tag in ("td", "th") and self.cell is not None:
                rows[-1].append("".join(self.cell).strip())
                self.cell = None

        def handle_data(self, data: str) -> None:
            if self.cell is not None:
                self.cell.append(data)

    Cells().feed(text)
    return rows


def test_table2_is_a_table_of_the_papers_columns_with_units_and_the_papers_values_beside() -> None:
    rows = [Table2Row(0.5, 12.3, 11.0, 2.5, 10.9, 12.0, 11.0, 2.4), Table2Row(0.25, 6.0, math.inf, 1.0, 5.5)]
    text = table2_html(rows, -0.2)
    head, *body = _table_cells(text)
    names = [name for name, _ in TABLE2_COLUMNS]
    # theta0, then each of the paper's columns with the paper's value beside it (u* is not in the paper)
    assert head == [names[0], names[1], "paper", names[2], "paper", names[3], names[4], "paper"]
    assert all("[" in n and "]" in n for n in names)  # every column with its unit
    assert body == [
        ["0.5", "12.3", "12", "11", "11", "10.9", "2.5", "2.4"],
        ["0.25", "6", "", "\u2013", "", "5.5", "1", ""],
    ]
    for name, what in TABLE2_COLUMNS:  # and what each column means
        assert f"<b>{html.escape(name)}</b>: {html.escape(what)}." in text
