"""The Lessons tab and lecturer mode in headless Chromium.

Each lesson is chosen in the Lessons tab: the robot runs its scenario, the tab shows its text, and its "show me"
button makes its change (on the simulator, and in the control that holds it, read back from the DOM). In lecturer
mode the sign-in address makes a browser the lecturer's; another browser (a separate context: no cookie) gets the
student's page, which shows the robot (its pixels, from the shared scene) and the charts but none of the controls.
Same recipe as test_app_browser.py (Debian's chromium, cheap lighting, ``?fixedDpr=1``, every wait polls).
"""

from __future__ import annotations

import io
import re
from typing import Any

import numpy as np
import pytest
from helpers import wait_for
from PIL import Image
from playwright.sync_api import expect
from test_app_browser import VIEWPORT, browser, open_page, row, start_app  # noqa: F401 (browser: a fixture)

from smr_viz.app.app import App
from smr_viz.app.lessons_tab import show_me_commands
from smr_viz.app.loop import Change, SetPaused
from smr_viz.lessons import SECTIONS, load_lessons
from smr_viz.lessons import _sections as lesson_sections

pytestmark = [
    pytest.mark.browser,
    pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection:UserWarning"),
]

LESSONS = load_lessons()
TOKEN = "browser-test-lecturer-token-0123456789"


def settings(x: Any) -> tuple[Any, ...]:
    return x.robot, x.gains, x.config, x.initial, x.goal


def control_of(panel: Any, group: str, name: str) -> tuple[Any, Any]:
    """(the panel's input that holds a setting, how it shows the setting's value)."""
    if group == "gains":
        return panel.gains.gui[name], None
    handle = {"controller": panel.gui_controller, "posture_sign": panel.gui_sign, "saturation": panel.gui_aware}[name]
    return handle, (lambda v: v == "aware") if name == "saturation" else None


def expect_shown(page: Any, handle: Any, value: Any) -> None:
    """The DOM's control labelled like ``handle`` shows ``value``."""
    r = row(page, handle.label)
    if isinstance(value, bool):
        box = r.get_by_role("checkbox")
        expect(box).to_be_checked() if value else expect(box).not_to_be_checked()
    elif isinstance(value, str):
        expect(r.locator("input").first).to_have_value(value)
    else:
        expect(r.locator("input.mantine-NumberInput-input, input").first).to_have_value(re.compile(f"^{value:g}"))


def test_each_lesson_loads_in_the_lessons_tab_and_show_me_makes_its_change(browser: Any) -> None:  # noqa: F811
    app = start_app()
    try:
        page, session = open_page(browser, app)
        loop, panel = session.loop, session.panel
        page.get_by_role("tab", name="Lessons").click()
        for i, lesson in enumerate(LESSONS, 1):
            entry = f"{i}. {lesson.title}"
            page.get_by_role("combobox", name="lesson").click()
            page.get_by_role("option", name=entry).click()
            wait_for(lambda lesson=lesson: loop.scenario == lesson.scenario, what=f"{lesson.slug}: its scenario")
            assert settings(loop.sim) == settings(lesson.scenario)
            expect(page.get_by_role("heading", name=lesson.title)).to_be_visible()
            expect(page.get_by_role("heading", name="Question")).to_be_visible()
            after = next(n for n in lesson_sections(lesson.text) if n not in SECTIONS)  # "Show me" or "Answer"
            expect(page.get_by_role("heading", name=after, exact=True)).to_have_count(0)
            changes = [c for c in show_me_commands(lesson) if isinstance(c, Change)]
            for change in changes:  # the controls show the lesson's start
                for name, _new in change.fields:
                    handle, shown_as = control_of(panel, change.group, name)
                    start = getattr(getattr(lesson.scenario, change.group), name)
                    expect_shown(page, handle, shown_as(start) if shown_as else start)
            page.get_by_role("button", name=f"Show me: {lesson.show_me_label}").click()
            new = lesson.show_me_scenario()
            wait_for(lambda new=new: settings(loop.sim) == settings(new), what=f"{lesson.slug}: its change")
            expect(page.get_by_role("heading", name=after, exact=True)).to_be_visible()  # revealed
            for change in changes:  # ... and then the change
                for name, value in change.fields:
                    handle, shown_as = control_of(panel, change.group, name)
                    expect_shown(page, handle, shown_as(value) if shown_as else value)
        page.get_by_role("button", name="Back to the start").click()
        wait_for(lambda: settings(loop.sim) == settings(LESSONS[-1].scenario), what="back to the last lesson's start")
        page.close()
    finally:
        app.stop()


def canvas_shot(page: Any) -> np.ndarray:
    box = page.locator('canvas[data-engine^="three.js"]').bounding_box()
    return np.asarray(Image.open(io.BytesIO(page.screenshot(clip=box))).convert("RGB"), dtype=np.int16)


def test_a_students_page_in_lecturer_mode_shows_the_robot_but_not_the_controls(browser: Any) -> None:  # noqa: F811
    app: App = start_app(lecturer=TOKEN)
    room = app.classroom
    assert room is not None and app.lecturer_url is not None
    teacher = browser.new_context(viewport=VIEWPORT)
    student = browser.new_context(viewport=VIEWPORT)
    try:
        lp = teacher.new_page()
        lp.goto(app.lecturer_url)
        wait_for(lambda: "lecturer" not in lp.url, what="the sign-in redirect")  # the token left the address bar
        lp.get_by_text("Connected", exact=True).wait_for(timeout=30_000)
        wait_for(lambda: room.desks, what="the lecturer's desk")
        lp.get_by_role("button", name="Pause").wait_for(timeout=30_000)
        sp = student.new_page()
        sp.goto(f"{app.url}/?fixedDpr=1")
        sp.get_by_text("Connected", exact=True).wait_for(timeout=30_000)
        wait_for(lambda: room.seats, what="the student's seat")
        expect(sp.get_by_text("You are watching the lecturer's robot.")).to_be_visible(timeout=30_000)
        # no controls: no transport, no scenario picker, no lesson picker, nothing but the read-only gains
        for name in ("Pause", "Reset", "Step", "Push", "Show me", "Back to the start"):
            expect(sp.get_by_role("button", name=name)).to_have_count(0)
        for name in ("scenario", "lesson", "controller"):
            expect(sp.get_by_role("combobox", name=name)).to_have_count(0)
        expect(sp.get_by_text("Robot parameters (apply on Reset)")).to_have_count(0)
        expect(sp.get_by_role("tab", name="Analysis")).to_have_count(0)
        sigma = row(sp, "sigma (CL constant)")
        expect(sigma.locator("input")).to_be_disabled()
        expect(sigma.get_by_role("slider")).to_have_count(0)
        # the charts are there (uPlot's canvases in the docked panel)
        expect(sp.locator(".uplot canvas").first).to_be_visible()
        # the robot is: hiding it changes the student's picture (the run paused, so nothing else moves)
        room.loop.post(SetPaused(True))
        wait_for(lambda: room.loop.frame().paused, what="the pause")
        wait_for(lambda: float(canvas_shot(sp).std()) > 10, what="a rendered canvas")
        node = room.scene._nodes["robot"]
        shown = canvas_shot(sp)
        node.visible = False
        try:
            wait_for(
                lambda: np.mean(np.max(np.abs(canvas_shot(sp) - shown), axis=2) > 30) > 0.001,
                what="the robot's pixels to go",
            )
        finally:
            node.visible = True
        # what the lecturer does, the student's page shows
        box = row(lp, "sigma (CL constant)").locator("input.mantine-NumberInput-input")
        box.fill("-0.5")
        box.press("Enter")
        wait_for(lambda: room.loop.sim.gains.sigma == -0.5, what="the lecturer's sigma on the robot")
        expect(sigma.locator("input")).to_have_value("-0.5")
    finally:
        teacher.close()
        student.close()
        app.stop()
