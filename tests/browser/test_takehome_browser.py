"""Take it home in headless Chromium: the CSV download has the documented header, the HTML replay plays from a
file:// address with no server running and shows the robot moving, and a malformed upload shows the error and
leaves the run as it was.

Same recipe as test_app_browser.py (Debian's chromium, cheap lighting, ``?fixedDpr=1``, every wait polls).
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import wait_for
from PIL import Image
from test_app_browser import browser, open_page, start_app  # noqa: F401 (browser: a fixture)

from smr_viz.app.loop import SetSpeed
from smr_viz.trace import TRACE_FIELDS

pytestmark = [
    pytest.mark.browser,
    pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection:UserWarning"),
]


def open_folder(page: Any) -> None:
    page.get_by_text("Take it home", exact=True).click()
    page.get_by_role("button", name="Download run (CSV)").wait_for(timeout=30_000)


def test_the_csv_download_has_the_documented_header_and_the_runs_samples(browser: Any) -> None:  # noqa: F811
    app = start_app()
    try:
        page, session = open_page(browser, app)
        session.loop.post(SetSpeed(5.0))
        wait_for(lambda: session.loop.sim.t > 2.0, what="two seconds of the run")
        open_folder(page)
        with page.expect_download(timeout=30_000) as info:
            page.get_by_role("button", name="Download run (CSV)").click()
        download = info.value
        assert download.suggested_filename == "parallel-parking-run.csv"
        text = Path(download.path()).read_text(encoding="utf-8")
        lines = text.splitlines()
        assert lines[0] == ",".join(TRACE_FIELDS)
        rows = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1)
        assert rows.shape[1] == len(TRACE_FIELDS) and rows[-1, 0] > 2.0 and rows[0, 0] == 0.0
        # the run's own rows, as the server recorded them
        recorded = session.loop.sim.trace().data
        assert np.array_equal(rows, recorded[: len(rows)])
    finally:
        app.stop()


def canvas(page: Any) -> np.ndarray:
    box = page.locator('canvas[data-engine^="three.js"]').bounding_box()
    png = page.screenshot(clip=box)
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def test_the_html_replay_plays_from_a_file_with_no_server_and_shows_the_robot_moving(browser: Any, tmp_path) -> None:  # noqa: F811
    app = start_app()
    try:
        page, session = open_page(browser, app)
        session.loop.post(SetSpeed(5.0))
        wait_for(lambda: session.loop.sim.t > 6.0, what="six seconds of the run")
        open_folder(page)
        with page.expect_download(timeout=60_000) as info:
            page.get_by_role("button", name="Download replay (HTML)").click()
        path = tmp_path / "replay.html"
        info.value.save_as(path)
        page.close()
    finally:
        app.stop()  # no server from here on
    assert path.stat().st_size > 500_000
    replay = browser.new_page(viewport={"width": 1000, "height": 700})
    seen: list[str] = []
    replay.on("request", lambda r: seen.append(r.url))
    try:
        replay.goto(path.as_uri())
        replay.locator('canvas[data-engine^="three.js"]').wait_for(timeout=30_000)
        shots: list[np.ndarray] = []

        def drawn() -> bool:
            shots.append(canvas(replay))
            return float(shots[-1].std()) > 10

        wait_for(drawn, what="a drawn scene")
        first = shots[-1]
        replay.screenshot(path=str(tmp_path / "replay.png"))
        wait_for(
            lambda: float(np.mean(np.max(np.abs(canvas(replay) - first), axis=2) > 30)) > 0.001,
            what="the robot and the cursor to move in the replay",
        )
        assert all(u.startswith(("file:", "data:", "blob:")) for u in seen), seen  # nothing fetched from a server
    finally:
        replay.close()


def test_a_malformed_upload_shows_the_error_and_leaves_the_run_as_it_was(browser: Any) -> None:  # noqa: F811
    app = start_app()
    try:
        page, session = open_page(browser, app)
        loop = session.loop
        wait_for(lambda: loop.sim.t > 0.5, what="the run to start")
        open_folder(page)
        before = (loop.scenario, loop.sim.gains, loop.frame().epoch)
        t0 = loop.sim.t
        upload = page.locator('input[type="file"]')
        bad = {"name": "x", "gains": {"sigma": "minus one"}}
        upload.set_input_files(
            files=[{"name": "broken.json", "mimeType": "application/json", "buffer": json.dumps(bad).encode()}]
        )
        page.get_by_text("Scenario file not loaded", exact=False).first.wait_for(timeout=30_000)
        page.get_by_text("gains.sigma: expected a finite number", exact=False).first.wait_for(timeout=30_000)
        assert (loop.scenario, loop.sim.gains, loop.frame().epoch) == before
        wait_for(lambda: loop.sim.t > t0 + 0.5, what="the run to go on")
        upload.set_input_files(files=[{"name": "junk.json", "mimeType": "application/json", "buffer": b"\x00\xff"}])
        page.get_by_text("not UTF-8 text", exact=False).first.wait_for(timeout=30_000)
        assert (loop.scenario, loop.sim.gains, loop.frame().epoch) == before
    finally:
        app.stop()


def test_settings_remembered_in_this_browser_are_offered_to_its_next_tab(browser: Any, tmp_path) -> None:  # noqa: F811
    from test_app_browser import VIEWPORT

    from smr_viz.app.loop import Change

    app = start_app()
    context = browser.new_context(viewport=VIEWPORT)  # one browser profile: its tabs share localStorage
    try:
        assert app.server is not None
        first = context.new_page()
        first.goto(f"{app.url}/?fixedDpr=1")
        first.get_by_text("Connected", exact=True).wait_for(timeout=30_000)
        session = wait_for(lambda: next(iter(app.sessions.values()), None), what="the first tab's robot")
        session.loop.post(Change("gains", (("kappa", 6.5),)))
        wait_for(lambda: session.loop.sim.gains.kappa == 6.5, what="kappa in force")
        open_folder(first)
        first.get_by_role("button", name="Remember in this browser").click()
        first.get_by_text("This browser remembers", exact=False).wait_for(timeout=30_000)
        first.screenshot(path=str(tmp_path / "folder.png"))
        second = context.new_page()
        second.goto(f"{app.url}/?fixedDpr=1")
        second.get_by_text("Connected", exact=True).wait_for(timeout=30_000)
        open_folder(second)
        button = second.get_by_role("button", name="Load remembered: parallel-parking")
        button.wait_for(timeout=30_000)
        other = wait_for(lambda: next((s for s in app.sessions.values() if s is not session), None), what="tab 2")
        assert other.loop.sim.gains.kappa != 6.5
        button.click()
        wait_for(lambda: other.loop.sim.gains.kappa == 6.5, what="the remembered settings in force in tab 2")
        fresh = browser.new_page()  # another browser profile remembers nothing
        try:
            fresh.goto(f"{app.url}/?fixedDpr=1")
            fresh.get_by_text("Connected", exact=True).wait_for(timeout=30_000)
            open_folder(fresh)
            fresh.get_by_role("button", name="Remember in this browser").wait_for()
            assert fresh.get_by_role("button", name="Load remembered: parallel-parking").count() == 0
        finally:
            fresh.close()
    finally:
        context.close()
        app.stop()
