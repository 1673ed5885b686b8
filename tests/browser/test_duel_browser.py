"""The controller duel and before / after in headless Chromium: robot B appears as a second robot in the browser's
scene (its meshes in the scene tree, its pixels drawn), every chart draws both robots' series in two colours, the
metrics table shows both runs' numbers with units, removing B leaves one robot; a kept previous run shows faded.

Same recipe as test_app_browser.py (Debian's chromium, cheap lighting, ``?fixedDpr=1``, every wait polls). The
scene tree is read from the browser (``window.__viserSceneTree``), the charts from uPlot's own objects
(``window.__viserTestpoints``), the table from the DOM.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from helpers import wait_for
from test_app_browser import browser, row, set_number, start_app  # noqa: F401 (browser: a fixture)
from test_teaching_browser import canvas_shot, close_webgl_note, open_at

from smr_viz.app.duel_view import table_cells
from smr_viz.app.overlays import OWN_COLOR, RIVAL_COLOR

pytestmark = [
    pytest.mark.browser,
    pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection:UserWarning"),
]

SCENE_JS = "() => Object.keys(window.__viserSceneTree ? window.__viserSceneTree.getState() : {})"

CHARTS_JS = """() => {
  const reg = (window.__viserTestpoints || {}).uplots || {};
  const out = {};
  for (const {chart} of Object.values(reg)) {
    const t = chart.root.querySelector('.u-title');
    if (!t) continue;
    out[t.textContent] = chart.series.slice(1).map((s, i) => ({
      label: s.label, stroke: typeof s.stroke === 'function' ? s.stroke(chart, i + 1) : s.stroke, show: s.show,
      finite: Array.from(chart.data[i + 1] || []).filter((v) => v != null && Number.isFinite(v)).length,
    }));
  }
  return out;
}"""

TABLE_JS = """() => {
  for (const table of document.querySelectorAll('table')) {
    const head = Array.from(table.querySelectorAll('th')).map((th) => th.textContent.trim());
    if (head.includes('unit') && head.includes('B')) {
      return Array.from(table.querySelectorAll('tbody tr')).map(
        (tr) => Array.from(tr.querySelectorAll('td')).map((td) => td.textContent.trim()));
    }
  }
  return null;
}"""


def _open_folder(page: Any, title: str) -> None:
    page.get_by_text(title, exact=True).click()


def _charts_with(page: Any, prefixes: tuple[str, ...]) -> dict[str, Any] | None:
    """The time charts and the x-y chart, once every one draws a series of each prefix with data."""
    charts = page.evaluate(CHARTS_JS)
    wanted = {k: v for k, v in charts.items() if k.startswith(("pitch", "motor", "path"))}
    if len(wanted) < 3:
        return None
    for series in wanted.values():
        for p in prefixes:
            if not any(s["label"].startswith(p) and s["finite"] > 5 for s in series):
                return None
    return wanted


def test_a_duel_shows_two_robots_two_series_per_plot_and_the_metrics_table(browser: Any) -> None:  # noqa: F811
    app = start_app(scenario="parallel-parking")
    try:
        page, session = open_at(browser, app, 1600, 1000)
        loop = session.loop
        wait_for(lambda: loop.sim.t > 0.5, what="the run to start")
        assert not any(n.startswith("/duel_b/") for n in page.evaluate(SCENE_JS))
        _open_folder(page, "Duel: a second robot")
        row(page, "add robot B").locator("input[type=checkbox]").check()
        wait_for(lambda: loop.compare.rival is not None, what="robot B on the server")
        rival = loop.compare.rival
        assert rival is not None and rival.settings == ("balance=lqr",) and rival.label == "B: LQR baseline"
        # the browser's scene holds two robots: A's meshes and B's, and B's label
        names = wait_for(
            lambda: (lambda n: n if "/duel_b/robot/body/shell" in n and "/duel/label_b" in n else None)(
                set(page.evaluate(SCENE_JS))
            ),
            what="robot B in the browser's scene tree",
        )
        assert {"/robot/body/shell", "/robot/wheel_1/tyre", "/duel_b/robot/wheel_1/tyre"} <= names
        # every chart draws A and B, each in its own colour, with data
        charts = wait_for(lambda: _charts_with(page, ("A", "B")), what="both robots in every chart")
        for title, series in charts.items():
            shown = [s for s in series if s["show"] is not False and s["label"][:1] in "AB"]
            colours = {s["label"][0]: s["stroke"] for s in shown}
            assert colours == {"A": OWN_COLOR, "B": RIVAL_COLOR}, (title, shown)
        # the metrics table, both columns, with units, the server's numbers
        wait_for(lambda: session.duel.gui_table.visible, what="the table on the server")
        table = wait_for(lambda: page.evaluate(TABLE_JS), what="the metrics table in the page")
        cells = {r[0]: r for r in table}
        for label, unit in (("settling time", "s"), ("peak |theta|", "rad"), ("peak |u1|", "N m"),
                            ("peak |u2|", "N m"), ("effort, integral of (u1^2 + u2^2) dt", "N^2 m^2 s"),
                            ("time at the bound u_max", "s"), ("final position error", "m")):  # fmt: skip
            assert cells[label][1] == unit, cells[label]
        page.get_by_role("button", name="Pause").click()
        wait_for(lambda: loop.frame().paused, what="the loop to pause")

        def table_is_the_servers() -> bool:
            served = [table_cells(r) for r in session.duel.gui_table.content.splitlines() if r.startswith("| ")]
            got = page.evaluate(TABLE_JS) or []
            return len(served) > 8 and served[1:] == got  # every row after the header

        wait_for(table_is_the_servers, what="the page's table to equal the server's")
        # robot B is drawn: hiding its body changes the picture (nothing else moves while paused)
        close_webgl_note(page)
        scene = session.duel._rival_scene
        assert scene is not None
        shown_px = canvas_shot(page)
        scene._nodes["robot"].visible = False
        changed = wait_for(
            lambda: int(np.sum(np.max(np.abs(canvas_shot(page) - shown_px), axis=2) > 40)) or None,
            what="the view without robot B",
        )
        scene._nodes["robot"].visible = True
        assert changed > 100, changed
        # removing the duel leaves one robot
        row(page, "add robot B").locator("input[type=checkbox]").uncheck()
        wait_for(lambda: loop.compare.rival is None, what="robot B gone on the server")
        wait_for(
            lambda: not any(n.startswith(("/duel_b/", "/duel/")) for n in page.evaluate(SCENE_JS)) or None,
            what="robot B gone from the browser's scene",
        )
        page.get_by_role("button", name="Resume").click()

        def a_alone() -> bool:
            charts = {k: v for k, v in page.evaluate(CHARTS_JS).items() if k.startswith(("pitch", "motor", "path"))}
            return len(charts) == 3 and all(not s["label"].startswith("B") for v in charts.values() for s in v)

        wait_for(a_alone, what="the charts with robot A alone")
        page.close()
    finally:
        app.stop()


def test_keeping_the_previous_run_shows_it_faded_after_a_gain_change(browser: Any) -> None:  # noqa: F811
    app = start_app(scenario="parallel-parking")
    try:
        page, session = open_at(browser, app, 1600, 1000)
        loop = session.loop
        _open_folder(page, "Before / after")
        row(page, "keep previous run").locator("input[type=checkbox]").check()
        wait_for(lambda: loop.compare.keep, what="keep on the server")
        wait_for(lambda: loop.sim.t > 2.0, what="two seconds of the run")
        set_number(page, "sigma (CL constant)", -0.1)
        wait_for(lambda: loop.sim.gains.sigma == -0.1, what="the new sigma")
        assert loop.compare._previous is not None and loop.compare._previous.trace["t"][-1] > 2.0
        wait_for(lambda: "/previous/path" in page.evaluate(SCENE_JS), what="the previous path in the scene")
        charts = wait_for(lambda: _charts_with(page, ("before",)), what="the previous run in every chart")
        for title, series in charts.items():
            faded = [s for s in series if s["label"].startswith("before")]
            assert faded and all(len(s["stroke"]) == 9 for s in faded), (title, faded)  # #rrggbb + alpha
        page.get_by_role("button", name="Clear the previous run").click()
        wait_for(lambda: "/previous/path" not in page.evaluate(SCENE_JS), what="the previous run cleared")
        page.close()
    finally:
        app.stop()
