"""Make the app screenshots in docs/: ``python docs/make_screenshots.py [--cheap-lighting] [--only NAME ...]``.

Starts the app on a free port, drives headless Chromium (Debian's binary, see
../shared/BROWSER-TESTING.md) and writes, at 1600 x 1000 unless the name says otherwise:

  app-default.png        parallel parking a few seconds in: plots on the left, controls on the right
  app-switching.png      the switching scenario mid-run, the camera following
  app-warning.png        sigma outside the stable interval for the current gains: the warning
  app-fig2.png           Fig. 2 (undamped): "stable, but not asymptotically", no warning
  app-top.png            the top view (the x-y path) of parallel parking
  app-side.png           the side view (the pitch in profile) of the switching run
  app-locus.png          Analysis, sigma locus
  app-region.png         Analysis, region of attraction with the run's path
  app-phase.png          Analysis, phase portrait of Fig. 2 over the levels of E_c
  app-lyapunov.png       Analysis, E_c and F over time
  app-table2.png         Analysis, Table 2 for this robot
  app-1280x720.png       the default view on a 1280 x 720 screen
  app-phone.png          the default view on a 420 x 900 phone screen
  app-phone-plots.png    the same, the plots tab scrolled into view
  timeline.png           the switching run branched at t = 1 s with k_d = 3, replayed at t = 4 s: the
                         old run as the orange ghost, the cursor in every chart (also -1280x720, -phone)
"""

from __future__ import annotations

import argparse
import contextlib
import re
import shutil
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from playwright.sync_api import sync_playwright

from smr_viz.app.app import App
from smr_viz.app.loop import Reset, SetPaused, SetSpeed
from smr_viz.app.timeline import Scrub

DOCS = Path(__file__).resolve().parent
BIG = {"width": 1600, "height": 1000}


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


def _open(browser: Any, app: App, viewport: dict[str, int]) -> tuple[Any, Any]:
    assert app.server is not None
    page = browser.new_page(viewport=viewport)
    page.goto(f"{app.url}/?fixedDpr=1")
    page.get_by_text("Connected", exact=True).wait_for(timeout=60_000)
    _wait(lambda: app.sessions)
    session = next(iter(app.sessions.values()))
    return page, session


def _close_note(page: Any) -> None:
    note = page.locator(".mantine-Notification-root").filter(has_text="Software WebGL")
    for _ in range(note.count()):
        with contextlib.suppress(Exception):  # closed meanwhile (a second note slides up as the first goes)
            note.locator("button").first.click(timeout=3000)


def _shoot(browser: Any, scenario: str, name: str, cheap: bool, until: Callable[[Any, Any], None],
           viewport: dict[str, int] = BIG) -> None:  # fmt: skip
    app = App("127.0.0.1", _free_port(), scenario, cheap_lighting=cheap)
    app.start()
    try:
        page, session = _open(browser, app, viewport)
        until(page, session)
        _close_note(page)
        time.sleep(1.0)  # let the browser finish drawing (a picture, not a test)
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


def _number(page: Any, label: str, value: float) -> None:
    box = page.locator(
        "xpath=//div[contains(concat(' ', @class, ' '), ' mantine-Flex-root ')]"
        f"[./div//label[normalize-space(.)='{label}']]//input[contains(@class, 'mantine-NumberInput-input')]"
    )
    box.fill(f"{value:g}")
    box.press("Enter")


def _at(t: float, then: Callable[[Any, Any], None] | None = None) -> Callable[[Any, Any], None]:
    def until(page: Any, session: Any) -> None:
        _restart(session)
        _wait(lambda: session.loop.sim.t >= t)
        if then is not None:
            then(page, session)

    return until


def _pause(page: Any, session: Any) -> None:
    session.loop.post(SetPaused(True))
    _wait(lambda: session.loop.frame().paused)


def _warning(page: Any, session: Any) -> None:
    _restart(session)
    _wait(lambda: session.loop.sim.t >= 4.0)
    _pause(page, session)  # the unstable upright goes within a tenth of a second: hold it
    _number(page, "sigma (CL constant)", -1)
    page.get_by_text("the upright is unstable for these gains").wait_for(timeout=30_000)


def _camera(mode: str, t: float) -> Callable[[Any, Any], None]:
    def until(page: Any, session: Any) -> None:
        page.get_by_role("combobox", name="camera").click()
        page.get_by_role("option", name=mode, exact=True).click()
        _at(t)(page, session)

    return until


def _analysis(tab: str, t: float, ready: Callable[[Any], bool]) -> Callable[[Any, Any], None]:
    def until(page: Any, session: Any) -> None:
        page.get_by_role("tab", name="Analysis").click()
        page.get_by_role("tab", name=tab, exact=True).click()
        _at(t)(page, session)
        _wait(lambda: ready(session.panel.analysis), timeout=180.0)
        time.sleep(0.6)  # one more refresh of the run's overlay

    return until


def _table2(page: Any, session: Any) -> None:
    page.get_by_role("tab", name="Analysis").click()
    page.get_by_role("tab", name="Table 2", exact=True).click()
    _wait(lambda: session.loop.sim.t > 1.0)
    page.get_by_role("button", name="Compute Table 2").click()
    page.get_by_text("undamped (k_c = 1, k_d = 0) as the paper made its table").wait_for(timeout=180_000)


def _phone_plots(page: Any, session: Any) -> None:
    _at(3.0)(page, session)
    bar = page.get_by_text(re.compile("^Plots \u00b7 Analysis"))  # the views' bar in the bottom sheet
    bar.scroll_into_view_if_needed()
    bar.click()
    page.locator(".uplot").first.scroll_into_view_if_needed()


def _timeline(page: Any, session: Any) -> None:
    """Branch the switching run at 1 s with k_d = 3, run on, then replay t = 4 s (smr_viz.app.timeline)."""
    loop = session.loop
    _restart(session)
    loop.post(SetSpeed(4.0))
    _wait(lambda: loop.sim.t >= 10.0)
    loop.post(Scrub(1.0))  # posted, not typed: a slow software-rendered page may be too late for the recording
    _wait(lambda: loop.frame().status == "replay")
    _number(page, "k_d (dissipation)", 3.0)
    _wait(lambda: loop.sim.gains.k_d == 3.0)
    page.get_by_role("button", name="Branch from here").click()
    _wait(lambda: loop.frame().status != "replay" and loop.sim.t >= 10.0)
    loop.post(Scrub(4.0))
    _wait(lambda: loop.frame().status == "replay" and session.ghost.robot.visible)


SHOTS: dict[str, tuple[str, Callable[[Any, Any], None], dict[str, int]]] = {
    "app-default.png": ("parallel-parking", _at(3.0), BIG),
    "app-switching.png": ("switching", _at(6.0), BIG),
    "app-warning.png": ("parallel-parking", _warning, BIG),
    "app-fig2.png": ("free-oscillation", _at(3.0), BIG),
    "app-top.png": ("parallel-parking", _camera("top", 12.0), BIG),
    "app-side.png": ("switching", _camera("side", 2.0), BIG),
    "app-locus.png": ("parallel-parking", _analysis("\u03c3 locus", 2.0, lambda a: a._asked.get("locus")), BIG),
    "app-region.png": ("parallel-parking", _analysis("Region", 4.0, lambda a: a._roa is not None), BIG),
    "app-phase.png": ("free-oscillation", _analysis("Phase", 4.0, lambda a: a._phase is not None), BIG),
    "app-lyapunov.png": ("parallel-parking", _analysis("Lyapunov", 8.0, lambda a: True), BIG),
    "app-table2.png": ("parallel-parking", _table2, BIG),
    "app-1280x720.png": ("parallel-parking", _at(3.0), {"width": 1280, "height": 720}),
    "app-phone.png": ("parallel-parking", _at(3.0), {"width": 420, "height": 900}),
    "app-phone-plots.png": ("parallel-parking", _phone_plots, {"width": 420, "height": 900}),
    "timeline.png": ("switching", _timeline, BIG),
    "timeline-1280x720.png": ("switching", _timeline, {"width": 1280, "height": 720}),
    "timeline-phone.png": ("switching", _timeline, {"width": 420, "height": 900}),
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--cheap-lighting", action="store_true")
    p.add_argument("--only", nargs="*", default=None, help="the file names to make (default: all)")
    args = p.parse_args()
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=shutil.which("chromium"))
        for name, (scenario, until, viewport) in SHOTS.items():
            if args.only and name not in args.only:
                continue
            _shoot(browser, scenario, name, args.cheap_lighting, until, viewport)
        browser.close()


if __name__ == "__main__":
    main()
