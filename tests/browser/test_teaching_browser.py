"""The teaching views in headless Chromium: the camera keeps the robot in view, the plots' ticks keep their signs,
the Analysis panel appears and follows sigma, the region's progress, and the layouts at 1280 x 720 and phone width.

Same recipe as test_app_browser.py (Debian's chromium, cheap lighting, ``?fixedDpr=1``, every wait polls).
What the browser shows is read back from the browser: the camera it reports (its pose, field of view and
canvas size, which viser sends to the server), uPlot's own tick splits and labels (the charts in
``window.__viserTestpoints``), the DOM's boxes, and screenshots with the robot shown and hidden.
"""

from __future__ import annotations

import io
import math
import re
import time
from typing import Any

import numpy as np
import pytest
from helpers import wait_for
from PIL import Image
from test_app_browser import browser, open_page, row, set_number, start_app  # noqa: F401 (browser: a fixture)

from smr_viz.app.app import App, Session
from smr_viz.app.camera import CameraPose, project, robot_points
from smr_viz.app.loop import SetSpeed

pytestmark = [
    pytest.mark.browser,
    pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection:UserWarning"),
]

MINUS = "\u2212"


# Records the text uPlot draws on each canvas (its tick labels and axis labels are drawn there, not in the DOM):
# ``window.__drawnTexts(canvas)`` is what was drawn since the canvas was last cleared whole (uPlot clears it
# before each redraw).
DRAWN_TEXT_SPY = """
(() => {
  const texts = new WeakMap();
  const P = CanvasRenderingContext2D.prototype;
  const fill = P.fillText, clear = P.clearRect;
  P.fillText = function (t, ...rest) {
    let a = texts.get(this.canvas);
    if (!a) texts.set(this.canvas, (a = []));
    a.push(String(t));
    return fill.call(this, t, ...rest);
  };
  P.clearRect = function (x, y, w, h) {
    if (x <= 0 && y <= 0 && w >= this.canvas.width && h >= this.canvas.height) texts.set(this.canvas, []);
    return clear.call(this, x, y, w, h);
  };
  window.__drawnTexts = (canvas) => (texts.get(canvas) || []).slice();
})();
"""


def open_at(browser: Any, app: App, width: int, height: int) -> tuple[Any, Session]:  # noqa: F811
    """A tab of the given size on the app, connected, with the drawn-text spy; returns (page, its session)."""
    assert app.server is not None
    before = set(app.server.get_clients())
    page = browser.new_page(viewport={"width": width, "height": height})
    page.add_init_script(DRAWN_TEXT_SPY)
    page.goto(f"{app.url}/?fixedDpr=1")
    page.get_by_text("Connected", exact=True).wait_for(timeout=30_000)
    new = wait_for(lambda: set(app.server.get_clients()) - before, what="the client to register")  # type: ignore[union-attr]
    (client_id,) = new
    session = wait_for(lambda: app.shared_session or app.sessions.get(client_id), what="the client's session")
    page.locator('.mantine-Flex-root:has(> div label:text-is("sigma (CL constant)"))').wait_for(timeout=30_000)
    return page, session


def client_of(app: App, session: Session) -> Any:
    assert app.server is not None
    for cid, s in app.sessions.items():
        if s is session:
            return app.server.get_clients()[cid]
    raise AssertionError("no client for the session")


def robot_on_screen(client: Any, session: Session) -> list[tuple[float, float]]:
    """The robot's box corners in the browser's picture ([0, 1]^2), from the camera the browser reported."""
    cam = client.camera
    pose = CameraPose(tuple(float(v) for v in cam.position), tuple(float(v) for v in cam.look_at))  # type: ignore[arg-type]
    x = session.loop.sim.state
    pts = robot_points(float(x[0]), float(x[1]), float(x[2]), session.loop.sim.robot)
    return project(pts, pose, float(cam.fov), float(cam.image_width) / float(cam.image_height))


def inside(uv: list[tuple[float, float]]) -> bool:
    return all(0.0 <= u <= 1.0 and 0.0 <= v <= 1.0 for u, v in uv)


def canvas_shot(page: Any) -> np.ndarray:
    box = page.locator('canvas[data-engine^="three.js"]').bounding_box()
    png = page.screenshot(clip=box)
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def robot_pixels(page: Any, session: Session) -> int:
    """How many pixels of the 3D view change when the robot is hidden (the run paused, so nothing else moves)."""
    node = session.scene._nodes["robot"]
    shown = canvas_shot(page)
    node.visible = False
    try:
        changed = wait_for(
            lambda: int(np.sum(np.max(np.abs(canvas_shot(page) - shown), axis=2) > 40)) or None,
            what="the view without the robot",
        )
    finally:
        node.visible = True
    return int(changed)


def close_webgl_note(page: Any) -> None:
    note = page.locator(".mantine-Notification-root").filter(has_text="Software WebGL")
    if note.count():
        note.locator("button").first.click()


def test_follow_keeps_the_robot_in_view_through_the_switching_run_and_after_a_goal_change(browser: Any) -> None:  # noqa: F811
    app = start_app(scenario="switching")
    try:
        page, session = open_at(browser, app, 1280, 720)
        client = client_of(app, session)
        loop = session.loop
        loop.post(SetSpeed(4.0))
        samples = outside = 0
        t_end = loop.sim.config.duration
        last = -1.0
        while loop.sim.t < min(t_end, 20.0) - 0.1:
            t = loop.sim.t
            if t - last >= 0.25:
                last = t
                samples += 1
                if not inside(robot_on_screen(client, session)):
                    outside += 1
            time.sleep(0.02)
        assert samples >= 20 and outside == 0, (samples, outside)
        page.get_by_role("button", name="Pause").click()
        wait_for(lambda: loop.frame().paused, what="the loop to pause")
        close_webgl_note(page)
        assert robot_pixels(page, session) > 200  # the robot is drawn, not just projected inside
        page.get_by_role("button", name="Resume").click()
        # a goal far to the side: the robot drives there and stays in view all the way
        set_number(page, "goal x [m]", 4.0)
        set_number(page, "goal y [m]", -3.0)
        wait_for(lambda: loop.sim.goal.x == 4.0 and loop.sim.goal.y == -3.0, what="the new goal")
        start = loop.sim.t
        samples = outside = 0
        while loop.sim.t < start + 15.0:
            time.sleep(0.05)
            samples += 1
            outside += not inside(robot_on_screen(client, session))
        assert outside <= 1, (samples, outside)  # one sample may fall in the reframing's first frame
        x = loop.sim.state
        assert math.hypot(x[0] - 4.0, x[1] + 3.0) < 0.5  # it got there, in view
        assert inside(robot_on_screen(client, session))
        page.close()
    finally:
        app.stop()


TICKS_JS = """(titles) => {
  const reg = (window.__viserTestpoints || {}).uplots || {};
  const out = [];
  for (const {chart} of Object.values(reg)) {
    const el = chart.root.querySelector('.u-title');
    const title = el ? el.textContent : '';
    if (!titles.some((t) => title.startsWith(t)) || !chart.root.isConnected) continue;
    const drawn = window.__drawnTexts(chart.ctx.canvas);
    chart.axes.forEach((ax, i) => {
      const sc = chart.scales[ax.scale];
      if (ax.show === false || !sc || sc.min == null) return;
      // the ticks and labels the server sent for this axis (uPlot keeps the static arrays as functions
      // returning them), those inside the axis's range, and what uPlot drew on the chart's canvas
      const splits = Array.from(ax.splits(chart, i, sc.min, sc.max, 1, 50, false) || []);
      const values = Array.from(ax.values(chart, splits, i, 50, 1) || []).map(String);
      const inside = splits.map((s, k) => [s, values[k]]).filter(([s]) => s >= sc.min - 1e-9 * Math.abs(sc.max - sc.min) && s <= sc.max + 1e-9 * Math.abs(sc.max - sc.min));
      out.push({title, axis: i, min: sc.min, max: sc.max, splits: inside.map(([s]) => s),
                values: inside.map(([, v]) => v), drawn});
    });
  }
  return out;
}"""
TIME_CHARTS = ("pitch", "motor inputs", "Lyapunov")


def drawn_ticks(page: Any, titles: tuple[str, ...], charts: int) -> list[dict[str, Any]]:
    """Every axis of the charts titled ``titles`` (``charts`` of them) once each has drawn every tick label the
    server sent for it on its canvas; fails with what was drawn if that does not happen."""
    got: list[dict[str, Any]] = []

    def complete() -> list[dict[str, Any]] | None:
        got[:] = page.evaluate(TICKS_JS, list(titles))
        if len({a["title"] for a in got}) < charts:
            return None
        ok = all(len(a["values"]) >= 2 and all(v in a["drawn"] for v in a["values"]) for a in got)
        return got if ok else None

    try:
        return wait_for(complete, timeout=20, what="every tick label drawn")
    except AssertionError:
        missing = [(a["title"][:20], a["axis"], [v for v in a["values"] if v not in a["drawn"]]) for a in got]
        raise AssertionError(f"tick labels not drawn (chart, axis, labels): {missing}") from None


def test_every_time_chart_draws_its_tick_labels_with_their_signs(browser: Any, app: App) -> None:  # noqa: F811
    """Read back from each chart's canvas: every tick label the server made for every axis of the time charts
    (time, pitch, pitch rate, inputs, E_c, F) is drawn, and a negative tick's label with its minus sign."""
    page, session = open_at(browser, app, 1280, 720)
    try:
        wait_for(lambda: session.loop.sim.t > 4.0, what="four seconds of the run")
        axes = drawn_ticks(page, TIME_CHARTS[:2], 2)
        page.get_by_role("tab", name="Analysis").click()
        page.get_by_role("tab", name="Lyapunov").click()
        axes += drawn_ticks(page, TIME_CHARTS[2:], 1)
        assert len(axes) == 8, [(a["title"], a["axis"]) for a in axes]  # time and 2, 1 and 2 value axes
        negative = 0
        for a in axes:
            for s, label in zip(a["splits"], a["values"], strict=True):
                assert float(label.replace(MINUS, "-")) == pytest.approx(s, rel=1e-6, abs=1e-12), a
                if s < 0:
                    negative += 1
                    assert label.startswith(MINUS), a
        assert negative >= 3  # the pitch, its rate and the inputs swing both ways in parallel parking
    finally:
        page.close()


def _chart(page: Any, title: str) -> Any:
    return page.evaluate(
        """(title) => {
          const reg = (window.__viserTestpoints || {}).uplots || {};
          for (const {chart} of Object.values(reg)) {
            const t = chart.root.querySelector('.u-title');
            if (t && t.textContent.startsWith(title)) {
              return chart.data.map((c) => Array.from(c).map((v) => (v == null || Number.isNaN(v)) ? null : v));
            }
          }
          return null;
        }""",
        title,
    )


def test_the_analysis_panel_shows_the_locus_region_and_phase_and_follows_sigma(browser: Any, app: App) -> None:  # noqa: F811
    page, session = open_at(browser, app, 1600, 1000)
    analysis = session.panel.analysis
    try:
        page.get_by_role("tab", name="Analysis").click()
        locus = wait_for(
            lambda: (lambda d: d if d and len(d[0]) > 100 else None)(_chart(page, "eigenvalues as")),
            what="the sigma locus in the browser",
        )
        assert (
            sum(v is not None for v in locus[4]) >= 2
        )  # the current sigma's slow eigenvalues (the stiff one is off to the left)
        page.get_by_role("tab", name="Region").click()
        wait_for(lambda: analysis._roa is not None, timeout=120, what="the region map")

        def points() -> int:
            region = _chart(page, "region of attraction") or [[]] * 4
            return sum(v is not None for c in region[1:4] for v in c)

        wait_for(lambda: points() == 41 * 41, what="every start of the 41 x 41 region in the browser")
        page.get_by_role("tab", name="Phase").click()
        phase = wait_for(
            lambda: (lambda d: d if d and any(v is not None for v in d[1]) else None)(_chart(page, "phase portrait")),
            what="the phase portrait in the browser",
        )
        # sigma changes: the locus's marks, the levels and the region follow
        set_number(page, "sigma (CL constant)", -0.5)
        wait_for(lambda: session.loop.sim.gains.sigma == -0.5, what="sigma = -0.5 in the simulator")
        page.get_by_role("tab", name="\u03c3 locus").click()
        wait_for(lambda: (_chart(page, "eigenvalues as") or [None] * 5)[4] != locus[4], what="the locus to follow")
        page.get_by_role("tab", name="Phase").click()
        wait_for(lambda: (_chart(page, "phase portrait") or [None, None])[1] != phase[1], what="new levels of E_c")
        wait_for(lambda: analysis._roa is not None and analysis._roa_key[1].sigma == -0.5, timeout=120,
                 what="the region for sigma = -0.5")  # fmt: skip
    finally:
        page.close()


def test_the_region_shows_its_progress_while_another_tab_runs_in_real_time(browser: Any, app: App) -> None:  # noqa: F811
    watcher, other = open_at(browser, app, 1280, 720)
    page, session = open_at(browser, app, 1280, 720)
    try:
        wait_for(lambda: other.loop.sim.t > 1.0, what="the other tab's robot to run")
        page.get_by_role("tab", name="Analysis").click()
        page.get_by_role("tab", name="Region").click()
        wait_for(lambda: session.panel.analysis._roa is not None, timeout=120, what="the first region")
        set_number(page, "k_d (dissipation)", 1.7)  # a new region to compute
        bar = page.get_by_role("progressbar")
        seen: set[float] = set()
        t0, s0 = time.perf_counter(), other.loop.sim.t
        wall = sim = 0.0

        def progress() -> bool:
            nonlocal wall, sim
            v = bar.first.get_attribute("aria-valuenow")
            if v is not None:
                seen.add(float(v))
            wall, sim = time.perf_counter() - t0, other.loop.sim.t - s0
            return (
                session.panel.analysis._roa_key is not None
                and session.panel.analysis._roa_key[1].k_d == 1.7
                and (session.panel.analysis._roa is not None)
            )

        wait_for(progress, timeout=120, what="the region for k_d = 1.7")
        assert any(0 < v < 100 for v in seen), seen  # the bar moved through the computation
        print(f"\nthe other tab's real-time factor while the region was computed: {sim / wall:.2f} ({wall:.1f} s)")
    finally:
        page.close()
        watcher.close()


def _box(page: Any, selector: str) -> dict[str, float]:
    return page.locator(selector).first.bounding_box()


def test_at_1280_by_720_the_3d_view_keeps_half_the_width_and_every_plot_is_reachable(browser: Any, app: App) -> None:  # noqa: F811
    page, _session = open_at(browser, app, 1280, 720)
    try:
        canvas = _box(page, 'canvas[data-engine^="three.js"]')  # the docked panels shrink the canvas
        covered = canvas["width"]
        assert covered >= 640, covered
        for tab, title in (("Plots", "pitch"), ("Plots", "motor inputs"), ("Plots", "path in the x-y plane")):
            page.get_by_role("tab", name=tab).click()
            chart = page.locator(".uplot").filter(has_text=title).first
            chart.scroll_into_view_if_needed()
            expect_visible(chart)
    finally:
        page.close()


def expect_visible(locator: Any) -> None:
    from playwright.sync_api import expect

    expect(locator).to_be_visible()


# The texts of the GUI (labels, explanations, Markdown) whose content is wider than their box: cut off or
# spilling over what is beside them.
CLIPPED_JS = """() => {
  const out = [];
  for (const el of document.querySelectorAll('label, .mantine-Text-root, p, .mantine-Button-label')) {
    if (!el.offsetParent || !el.textContent.trim()) continue;
    if (el.scrollWidth > el.clientWidth + 1) out.push([el.textContent.slice(0, 60), el.scrollWidth, el.clientWidth]);
  }
  return out;
}"""


def test_at_phone_width_the_robot_is_visible_and_the_plots_reachable(browser: Any, app: App) -> None:  # noqa: F811
    page, session = open_at(browser, app, 420, 900)
    client = client_of(app, session)
    try:
        wait_for(lambda: session.loop.sim.t > 1.0, what="the run to start")
        wait_for(lambda: inside(robot_on_screen(client, session)), what="the robot in the picture")
        page.get_by_role("button", name="Pause").click()
        wait_for(lambda: session.loop.frame().paused, what="the loop to pause")
        close_webgl_note(page)
        assert robot_pixels(page, session) > 100
        # every word of the controls' sheet fits its box: no label, explanation or status line cut off
        clipped = page.evaluate(CLIPPED_JS)
        assert clipped == [], clipped
        bar = page.get_by_text(re.compile("^Plots \u00b7 Analysis"))  # the views' bar in the bottom sheet
        bar.scroll_into_view_if_needed()
        bar.click()
        chart = page.locator(".uplot").filter(has_text="pitch").first
        chart.scroll_into_view_if_needed()
        expect_visible(chart)
    finally:
        page.close()
