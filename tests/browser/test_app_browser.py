"""End-to-end tests of the live app in headless Chromium: one headless Chromium per module (Debian's binary), apps on free ports.

See ../shared/BROWSER-TESTING.md: playwright drives ``shutil.which("chromium")`` (never a
downloaded browser); the app runs with cheap lighting; the page is opened with
``?fixedDpr=1`` so viser's adaptive resolution cannot change the pixels of a still scene.
Nothing here sleeps a fixed time: every wait polls a condition.
"""

from __future__ import annotations

import io
import os
import re
import shutil
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from helpers import free_port, wait_for
from PIL import Image
from playwright.sync_api import expect, sync_playwright

from smr_viz.app.app import App, Session
from smr_viz.scenarios import load_scenario

VIEWPORT = {"width": 1280, "height": 820}


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    exe = shutil.which("chromium")
    if exe is None:
        message = "Debian's chromium is needed for the browser tests: apt-get install -y chromium"
        if os.environ.get("SMR_VIZ_REQUIRE_BROWSER", "").strip() not in ("", "0"):
            pytest.fail(message + " (SMR_VIZ_REQUIRE_BROWSER is set, as in .ci/run)")
        pytest.skip(message)
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe)
        yield b
        b.close()


def start_app(**kwargs: Any) -> App:
    app = App("127.0.0.1", free_port(), kwargs.pop("scenario", "parallel-parking"), cheap_lighting=True, **kwargs)
    app.start()
    return app


@pytest.fixture(scope="module")
def app() -> Iterator[App]:
    a = start_app()
    yield a
    a.stop()


def open_page(browser: Any, app: App) -> tuple[Any, Session]:
    """A new tab on the app, connected; returns (page, the session that tab sees)."""
    assert app.server is not None
    before = set(app.server.get_clients())
    page = browser.new_page(viewport=VIEWPORT)
    page.goto(f"{app.url}/?fixedDpr=1")
    page.get_by_text("Connected", exact=True).wait_for(timeout=30_000)
    new = wait_for(lambda: set(app.server.get_clients()) - before, what="the client to register")
    (client_id,) = new
    session = wait_for(lambda: app.shared_session or app.sessions.get(client_id), what="the client's session")
    page.locator('.mantine-Flex-root:has(> div label:text-is("sigma (CL constant)"))').wait_for(timeout=30_000)
    return page, session


def row(page: Any, label: str) -> Any:
    """The row of the control labelled ``label`` (XPath on the label's text: viser puts <wbr> after _ and /,
    which defeats :text-is)."""
    return page.locator(
        f"xpath=//div[contains(concat(' ', @class, ' '), ' mantine-Flex-root ')][./div//label[normalize-space(.)='{label}']]"
    )


def set_number(page: Any, label: str, value: float) -> None:
    box = row(page, label).locator("input.mantine-NumberInput-input")
    box.fill(f"{value:g}")
    box.press("Enter")


def canvas_pixels(page: Any) -> np.ndarray:
    """The 3D view's pixels left of the control panel (which floats over the canvas and whose status line
    changes while the run goes); the robot and the goal are in the part kept."""
    canvas = page.locator('canvas[data-engine^="three.js"]')
    box = canvas.bounding_box()
    panel = page.get_by_role("button", name=re.compile("^(Pause|Resume)$")).bounding_box()
    clip = {"x": box["x"], "y": box["y"], "width": panel["x"] - 24 - box["x"], "height": box["height"]}
    png = page.screenshot(clip=clip)
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def changed_fraction(a: np.ndarray, b: np.ndarray, threshold: int = 30) -> float:
    """Share of pixels whose colour changed by more than threshold (max over channels)."""
    return float(np.mean(np.max(np.abs(a - b), axis=2) > threshold))


pytestmark = [
    pytest.mark.browser,
    # a frame being drawn while its tab closes queues a last update to the gone client; viser drops it
    pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection:UserWarning"),
]


def test_page_connects_and_the_robot_moves_only_while_running(browser: Any, app: App) -> None:
    page, session = open_page(browser, app)
    try:
        shots: list[np.ndarray] = []

        def rendered() -> bool:
            shots.append(canvas_pixels(page))
            return float(shots[-1].std()) > 10

        wait_for(rendered, what="a rendered (not blank) canvas")
        first = shots[-1]
        wait_for(lambda: changed_fraction(first, canvas_pixels(page)) > 0.002, what="the robot to move on screen")
        page.get_by_role("button", name="Pause").click()
        wait_for(lambda: session.loop.frame().paused, what="the loop to pause")
        t_paused = session.loop.sim.t
        page.get_by_role("button", name="Resume").wait_for()
        # frames already on their way and the follow camera's short reframing (it may end while paused) settle
        # first; a robot still running would never give two equal pictures 0.3 s apart
        settled: list[np.ndarray] = [canvas_pixels(page)]

        def still_for_a_moment() -> bool:
            time.sleep(0.3)
            settled.append(canvas_pixels(page))
            return changed_fraction(settled[-2], settled[-1]) == 0.0

        wait_for(still_for_a_moment, timeout=30, what="the paused picture to settle")
        still = settled[-1]
        ticks = session.count
        wait_for(lambda: session.count > ticks + 30, what="30 more frames")  # ~0.5 s of a paused loop
        assert session.loop.sim.t == t_paused
        assert changed_fraction(still, canvas_pixels(page)) == 0.0
        page.get_by_role("button", name="Resume").click()
        wait_for(lambda: session.loop.sim.t > t_paused + 0.2, what="the run to resume")
    finally:
        page.close()


def test_gains_set_in_the_gui_reach_the_simulator_and_sigma_warns(browser: Any, app: App) -> None:
    page, session = open_page(browser, app)
    sim = session.loop.sim
    try:
        set_number(page, "sigma (CL constant)", -0.5)
        wait_for(lambda: sim.gains.sigma == -0.5, what="sigma = -0.5 in the simulator")
        expect(row(page, "sigma (CL constant)").locator("input.mantine-NumberInput-input")).to_have_value("-0.5")
        set_number(page, "kappa (heading gain)", 3)
        wait_for(lambda: sim.gains.kappa == 3.0, what="kappa = 3 in the simulator")
        expect(page.get_by_text("paper's condition kappa > 2: met (kappa = 3)")).to_be_visible()
        set_number(page, "kappa (heading gain)", 1.5)
        expect(page.get_by_text("(kappa = 1.5)")).to_be_visible()
        assert sim.config.u_max is None
        row(page, "bound torque").locator("input[type=checkbox]").check()
        set_number(page, "u_max (bound) [N m]", 7)
        wait_for(lambda: sim.config.u_max == 7.0, what="u_max = 7 in the simulator")
        expect(row(page, "u_max (bound) [N m]").locator("input.mantine-NumberInput-input")).to_have_value("7")
        expect(page.get_by_text("budget u_max = 7 N m")).to_be_visible()
        # sigma in eq. 17's interval but outside the one of the current (damped) gains: a warning
        warning = page.get_by_text("the upright is unstable for these gains")
        expect(warning).to_be_hidden()
        set_number(page, "sigma (CL constant)", -1.0)
        wait_for(lambda: sim.gains.sigma == -1.0, what="sigma = -1 in the simulator")
        expect(warning).to_be_visible()
        assert not session.loop.frame().sigma_stable
        set_number(page, "sigma (CL constant)", -0.2)
        expect(warning).to_be_hidden()
        # the goal typed as numbers reaches the simulator and moves the gizmo
        set_number(page, "goal x [m]", 1.5)
        wait_for(lambda: sim.goal.x == 1.5, what="goal x = 1.5 in the simulator")
        wait_for(lambda: abs(session.scene.goal_handle.position[0] - 1.5) < 1e-9, what="the gizmo to move")
    finally:
        page.close()


def test_a_preset_starts_that_scenario(browser: Any, app: App) -> None:
    page, session = open_page(browser, app)
    try:
        page.get_by_role("combobox", name="scenario").click()
        page.get_by_role("option", name="attitude-tilted").click()
        expected = load_scenario("attitude-tilted")
        wait_for(lambda: session.loop.scenario.name == "attitude-tilted", what="the preset to load")
        sim = session.loop.sim
        assert sim.initial == expected.initial and sim.goal == expected.goal
        assert sim.gains == expected.gains and sim.robot == expected.robot and sim.config == expected.config
        expect(row(page, "theta0 [rad]").locator("input")).to_have_value("0.2")
        expect(row(page, "psi0 [rad]").locator("input")).to_have_value(re.compile(r"^3\.14"))
    finally:
        page.close()


def test_push_changes_theta_dot_and_the_theta_plot_shows_it(browser: Any, app: App) -> None:
    page, session = open_page(browser, app)
    loop = session.loop
    try:
        wait_for(lambda: loop.sim.t > 0.5, what="the run to start")
        page.get_by_role("button", name="Pause").click()
        wait_for(lambda: loop.frame().paused, what="the loop to pause")
        before = float(loop.sim.state[7])
        set_number(page, "push [rad/s]", 2.5)
        wait_for(lambda: session.panel.gui_push_size.value == 2.5, what="the push size to arrive")
        page.get_by_role("button", name="Push").click()
        wait_for(lambda: abs(loop.sim.state[7] - (before + 2.5)) < 1e-9, what="theta_dot += 2.5 on the server")

        def plotted_peak() -> float:
            return page.evaluate(
                """() => {
                  const reg = (window.__viserTestpoints || {}).uplots || {};
                  for (const {chart} of Object.values(reg)) {
                    if (chart.series[2] && chart.series[2].label === "\u03b8\u0307 [rad/s]") {
                      return Math.max(...Array.from(chart.data[2]).map(Math.abs));
                    }
                  }
                  return -1;
                }"""
            )

        wait_for(lambda: plotted_peak() > 2.0, what="the theta_dot plot to show the push")
    finally:
        page.close()


def test_two_tabs_get_independent_robots(browser: Any, app: App) -> None:
    page1, s1 = open_page(browser, app)
    page2, s2 = open_page(browser, app)
    try:
        assert s1 is not s2 and s1.loop.sim is not s2.loop.sim
        set_number(page2, "sigma (CL constant)", -0.4)
        wait_for(lambda: s2.loop.sim.gains.sigma == -0.4, what="sigma = -0.4 in the second tab's robot")
        assert s1.loop.sim.gains.sigma == -0.2
        expect(row(page1, "sigma (CL constant)").locator("input.mantine-NumberInput-input")).to_have_value("-0.2")
    finally:
        page1.close()
        page2.close()
    wait_for(lambda: not app.sessions, what="the closed tabs' sessions to go")
    wait_for(lambda: not s1.loop.running and not s2.loop.running, what="the closed tabs' loops to stop")


def test_shared_mode_gives_every_tab_the_same_robot(browser: Any) -> None:
    shared = start_app(shared=True)
    try:
        page1, s1 = open_page(browser, shared)
        page2, s2 = open_page(browser, shared)
        assert s1 is s2
        set_number(page1, "sigma (CL constant)", -0.3)
        wait_for(lambda: s1.loop.sim.gains.sigma == -0.3, what="sigma = -0.3 in the shared robot")
        expect(row(page2, "sigma (CL constant)").locator("input.mantine-NumberInput-input")).to_have_value("-0.3")
        page1.close()
        page2.close()
    finally:
        shared.stop()


def test_a_fall_pauses_with_a_message_reset_recovers_and_the_server_still_serves(browser: Any, app: App) -> None:
    page, session = open_page(browser, app)
    loop = session.loop
    try:
        set_number(page, "theta0 [rad]", 0.6)
        wait_for(lambda: loop.pending_initial is not None, what="theta0 to arrive")
        page.get_by_role("button", name="Reset").click()
        wait_for(lambda: loop.sim.initial.theta == 0.6, what="the reset with theta0 = 0.6")
        set_number(page, "sigma (CL constant)", -5)
        expect(page.get_by_text("The body fell", exact=True)).to_be_visible(timeout=20_000)
        frame = loop.frame()
        assert frame.status == "fallen" and frame.paused
        expect(page.get_by_role("button", name="Resume")).to_be_visible()
        set_number(page, "sigma (CL constant)", -0.2)
        wait_for(lambda: loop.sim.gains.sigma == -0.2, what="sigma back to -0.2")
        page.get_by_role("button", name="Reset").click()
        wait_for(
            lambda: loop.frame().status in ("running", "converged") and loop.sim.t > 0.3, what="the run to recover"
        )
        expect(page.get_by_role("button", name="Pause")).to_be_visible()
        page2, other = open_page(browser, app)
        assert other is not session
        wait_for(lambda: other.loop.sim.t > 0.2, what="the second tab's robot to run")
        page2.close()
    finally:
        page.close()


def test_tabs_coming_and_going_leave_no_sessions_behind(browser: Any, app: App) -> None:
    assert app.server is not None
    seen: dict[int, Session] = {}
    pages = [browser.new_page(viewport=VIEWPORT) for _ in range(3)]
    for p in pages:
        p.goto(f"{app.url}/?fixedDpr=1", wait_until="commit")
    pages[0].close()  # one tab leaves while the others are still connecting

    def connected() -> bool:
        seen.update(app.sessions)
        return len(app.sessions) >= 2

    wait_for(connected, timeout=60, what="two tabs' sessions")
    for p in pages[1:]:
        p.close()
    wait_for(lambda: not app.sessions and not app.server.get_clients(), what="every session and client to go")
    wait_for(lambda: not any(s.loop.running for s in seen.values()), what="every loop thread to stop")
    assert len(seen) >= 2
