"""Make the lesson screenshots in docs/: ``python docs/make_lesson_screenshots.py [--cheap-lighting] [--size WxH]``.

Starts the app on a free port and drives headless Chromium (Debian's binary, see ../shared/BROWSER-TESTING.md):

  lesson.png           the Lessons tab, lesson 2 (damping) 7 s after "show me": its text, what to watch, the robot
  lesson-student.png   lecturer mode, a student's page: the robot, the charts, the lesson; no controls

at 1600 x 1000 (``--size`` for another size, e.g. 1280x720 or 420x900, written as lesson-WxH.png and
lesson-student-WxH.png).
"""

from __future__ import annotations

import argparse
import re
import shutil
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from playwright.sync_api import sync_playwright

from smr_viz.app.app import App
from smr_viz.app.classroom import new_token
from smr_viz.app.loop import SetPaused, SetSpeed
from smr_viz.lessons import load_lessons

DOCS = Path(__file__).resolve().parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait(pred: Callable[[], Any], timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise TimeoutError("the app did not reach the state to photograph")
        time.sleep(0.05)


def _close_note(page: Any) -> None:
    note = page.locator(".mantine-Notification-root").filter(has_text="Software WebGL")
    for _ in range(note.count()):
        note.locator("button").first.click()


def _pick(page: Any, entry: str) -> None:
    tab = page.get_by_role("tab", name="Lessons")
    if not tab.is_visible():  # a phone: the views are a section of the bottom sheet, closed at first
        bar = page.get_by_text(re.compile("^Plots \u00b7 Analysis")).first
        bar.scroll_into_view_if_needed()
        bar.click()
    tab.scroll_into_view_if_needed()
    tab.click()
    page.get_by_role("combobox", name="lesson").click()
    page.get_by_role("option", name=entry).click()


def lesson(browser: Any, viewport: dict[str, int], name: str, cheap: bool) -> None:
    damping = load_lessons()[1]
    app = App("127.0.0.1", _free_port(), "parallel-parking", cheap_lighting=cheap)
    app.start()
    try:
        page = browser.new_page(viewport=viewport)
        page.goto(f"{app.url}/?fixedDpr=1")
        page.get_by_text("Connected", exact=True).wait_for(timeout=60_000)
        _wait(lambda: app.sessions)
        session = next(iter(app.sessions.values()))
        _pick(page, f"2. {damping.title}")
        _wait(lambda: session.loop.scenario == damping.scenario)
        page.get_by_role("button", name=f"Show me: {damping.show_me_label}").click()
        _wait(lambda: session.loop.sim.gains.k_d == 0.8)
        session.loop.post(SetSpeed(2.0))
        _wait(lambda: session.loop.sim.t > 7.0)
        session.loop.post(SetPaused(True))  # mid-swing, the charts full (a picture of the lesson, not of the fall)
        _wait(lambda: session.loop.frame().paused)
        _close_note(page)
        time.sleep(1.0)  # let the browser finish drawing (a picture, not a test)
        page.screenshot(path=str(DOCS / name))
        page.close()
    finally:
        app.stop()


def student(browser: Any, viewport: dict[str, int], name: str, cheap: bool) -> None:
    energy = load_lessons()[0]
    app = App("127.0.0.1", _free_port(), "parallel-parking", cheap_lighting=cheap, lecturer=new_token())
    app.start()
    room = app.classroom
    assert room is not None and app.lecturer_url is not None
    teacher, pupil = browser.new_context(viewport=viewport), browser.new_context(viewport=viewport)
    try:
        lp = teacher.new_page()
        lp.goto(app.lecturer_url)
        lp.get_by_role("button", name="Pause").wait_for(timeout=60_000)
        sp = pupil.new_page()
        sp.goto(f"{app.url}/?fixedDpr=1")
        sp.get_by_text("You are watching the lecturer's robot.").wait_for(timeout=60_000)
        _pick(lp, f"1. {energy.title}")
        _wait(lambda: room.loop.scenario == energy.scenario)
        _wait(lambda: room.loop.sim.t > 4.0)
        room.loop.post(SetPaused(True))
        _wait(lambda: room.loop.frame().paused)
        _close_note(sp)
        time.sleep(1.0)
        sp.screenshot(path=str(DOCS / name))
    finally:
        teacher.close()
        pupil.close()
        app.stop()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cheap-lighting", action="store_true")
    p.add_argument("--size", default="1600x1000", help="WxH of the browser window (default 1600x1000)")
    args = p.parse_args()
    w, h = (int(v) for v in args.size.lower().split("x"))
    suffix = "" if (w, h) == (1600, 1000) else f"-{w}x{h}"
    exe = shutil.which("chromium")
    if exe is None:
        raise SystemExit("Debian's chromium is needed: apt-get install -y chromium")
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=exe)
        try:
            viewport = {"width": w, "height": h}
            lesson(browser, viewport, f"lesson{suffix}.png", args.cheap_lighting)
            student(browser, viewport, f"lesson-student{suffix}.png", args.cheap_lighting)
        finally:
            browser.close()


if __name__ == "__main__":
    main()
