"""Make the app screenshots in docs/: ``python docs/make_screenshots.py [--cheap-lighting]``.

Starts the app on a free port, drives headless Chromium (Debian's binary, see
../shared/BROWSER-TESTING.md) and writes

  app-default.png    the default view: parallel parking a few seconds in
  app-switching.png  the switching scenario mid-run, with the plots
  app-warning.png    sigma outside the stable interval for the current gains: the warning (paused just before the body goes)
"""

from __future__ import annotations

import argparse
import shutil
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from playwright.sync_api import sync_playwright

from smr_viz.app.app import App
from smr_viz.app.loop import Reset, SetPaused

DOCS = Path(__file__).resolve().parent
VIEWPORT = {"width": 1600, "height": 1000}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait(pred: Callable[[], Any], timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            raise TimeoutError("the app did not reach the state to photograph")
        time.sleep(0.05)


def _open(browser: Any, app: App) -> tuple[Any, Any]:
    assert app.server is not None
    page = browser.new_page(viewport=VIEWPORT)
    page.goto(f"{app.url}/?fixedDpr=1")
    page.get_by_text("Connected", exact=True).wait_for(timeout=60_000)
    _wait(lambda: app.sessions)
    session = next(iter(app.sessions.values()))
    note = page.locator(".mantine-Notification-root").filter(has_text="Software WebGL")
    if note.count():
        note.locator("button").first.click()
    return page, session


def _shoot(browser: Any, scenario: str, name: str, cheap: bool, until: Callable[[Any, Any], None]) -> None:
    app = App("127.0.0.1", _free_port(), scenario, cheap_lighting=cheap)
    app.start()
    try:
        page, session = _open(browser, app)
        until(page, session)
        page.screenshot(path=str(DOCS / name))
        page.close()
    finally:
        app.stop()
    print(f"wrote {DOCS / name}")


def _restart(session: Any) -> None:
    """Start the run again now: the first frames with shadows take a while in software WebGL."""
    epoch = session.loop.frame().epoch
    session.loop.post(Reset())
    _wait(lambda: session.loop.frame().epoch != epoch)


def _at(t: float) -> Callable[[Any, Any], None]:
    def until(page: Any, session: Any) -> None:
        _restart(session)
        _wait(lambda: session.loop.sim.t >= t)

    return until


def _warning(page: Any, session: Any) -> None:
    _restart(session)
    _wait(lambda: session.loop.sim.t >= 4.0)
    session.loop.post(SetPaused(True))  # the unstable upright goes within a tenth of a second: hold it
    _wait(lambda: session.loop.frame().paused)
    box = page.locator(
        "xpath=//div[contains(concat(' ', @class, ' '), ' mantine-Flex-root ')]"
        "[./div//label[normalize-space(.)='sigma (CL constant)']]//input[contains(@class, 'mantine-NumberInput-input')]"
    )
    box.fill("-1")
    box.press("Enter")
    page.get_by_text("is outside the stable interval").wait_for(timeout=30_000)
    time.sleep(1.0)  # let the browser finish drawing (a picture, not a test)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--cheap-lighting", action="store_true")
    args = p.parse_args()
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=shutil.which("chromium"))
        _shoot(browser, "parallel-parking", "app-default.png", args.cheap_lighting, _at(3.0))
        _shoot(browser, "switching", "app-switching.png", args.cheap_lighting, _at(6.0))
        _shoot(browser, "parallel-parking", "app-warning.png", args.cheap_lighting, _warning)
        browser.close()


if __name__ == "__main__":
    main()
