"""Make the duel's screenshots in docs/: ``python docs/make_duel_screenshots.py [--cheap-lighting] [--size WxH]``.

Starts the app on a free port, drives headless Chromium (Debian's binary, as docs/make_screenshots.py) and writes

  duel.png          switching with a 5 N m bound: robot A clips its inputs and falls, robot B runs the
                    saturation-aware layer and drives on; both in the scene, in every chart, and the table
  before-after.png  parallel parking after sigma -0.2 -> -0.1 with the previous run kept: faded in the scene
                    and the charts

at 1600 x 1000 (``--size`` for another screen; the names then end in -WxH).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path
from typing import Any

from playwright.sync_api import sync_playwright

sys.path.insert(0, str(Path(__file__).resolve().parent))

from make_screenshots import DOCS, _close_note, _free_port, _number, _open, _wait

from smr_viz.app.app import App
from smr_viz.app.loop import SetPaused


def _check(page: Any, label: str) -> None:
    page.locator(
        "xpath=//div[contains(concat(' ', @class, ' '), ' mantine-Flex-root ')]"
        f"[./div//label[normalize-space(.)='{label}']]//input[@type='checkbox']"
    ).check()


def _close_notes(page: Any) -> None:
    notes = page.locator(".mantine-Notification-root")
    for _ in range(notes.count()):
        notes.first.locator("button").first.click()


def _duel(page: Any, session: Any) -> None:
    page.get_by_text("Duel: a second robot", exact=True).click()
    page.get_by_role("combobox", name="B runs").click()
    page.get_by_role("option", name="saturation-aware", exact=True).click()
    _check(page, "add robot B")
    _wait(lambda: session.loop.compare.rival is not None)
    _wait(lambda: session.loop.compare.clock(session.loop.sim) >= 9.0)  # robot A fell at 0.63 s; B runs on
    session.loop.post(SetPaused(True))
    _wait(lambda: session.loop.frame().paused)
    _wait(lambda: session.duel.gui_table.visible)
    page.get_by_text("peak |u2|", exact=True).scroll_into_view_if_needed()
    _close_notes(page)


def _before_after(page: Any, session: Any) -> None:
    page.get_by_text("Before / after", exact=True).click()
    _check(page, "keep previous run")
    _wait(lambda: session.loop.compare.keep)
    _wait(lambda: session.loop.sim.t >= 14.0)
    _number(page, "sigma (CL constant)", -0.1)
    _wait(lambda: session.loop.sim.gains.sigma == -0.1)
    _wait(lambda: session.loop.sim.t >= 8.0)
    session.loop.post(SetPaused(True))
    _wait(lambda: session.loop.frame().paused)
    page.get_by_text("Before / after", exact=True).scroll_into_view_if_needed()


SHOTS = {"duel": ("switching-saturated", _duel), "before-after": ("parallel-parking", _before_after)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--cheap-lighting", action="store_true")
    p.add_argument("--size", default="1600x1000", help="the screen, WIDTHxHEIGHT")
    p.add_argument("--only", nargs="*", default=None, help="the shots to make (default: all)")
    args = p.parse_args()
    w, h = (int(v) for v in args.size.split("x"))
    suffix = "" if (w, h) == (1600, 1000) else f"-{w}x{h}"
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=shutil.which("chromium"))
        for name, (scenario, until) in SHOTS.items():
            if args.only and name not in args.only:
                continue
            app = App("127.0.0.1", _free_port(), scenario, cheap_lighting=args.cheap_lighting)
            app.start()
            try:
                page, session = _open(browser, app, {"width": w, "height": h})
                until(page, session)
                _close_note(page)
                time.sleep(1.0)  # let the browser finish drawing (a picture, not a test)
                out = DOCS / f"{name}{suffix}.png"
                page.screenshot(path=str(out))
                page.close()
            finally:
                app.stop()
            print(f"wrote {out}")
        browser.close()


if __name__ == "__main__":
    main()
