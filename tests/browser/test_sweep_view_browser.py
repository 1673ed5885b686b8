"""The sweep map in headless Chromium: a result the server was started with, shown in its tab beside the live
robot, the ring on the robot's gains moving on screen when sigma and kappa are typed in the panel.

The shared browser, page and control helpers are those of test_app_browser (../shared/BROWSER-TESTING.md).
"""

from __future__ import annotations

import io
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import wait_for
from PIL import Image
from playwright.sync_api import expect
from sweep_specs import GRID, write
from test_app_browser import browser, open_page, set_number, start_app  # noqa: F401 (browser: a fixture)
from test_cli_contract import check_contract

from smr_viz.app.app import App, Session
from smr_viz.designsweep.heatmap import load_result

pytest.importorskip("matplotlib")
pytestmark = [
    pytest.mark.browser,
    pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection:UserWarning"),
]


@pytest.fixture(scope="module")
def sweep_app(tmp_path_factory: Any) -> Iterator[App]:
    d: Path = tmp_path_factory.mktemp("sweep-browser")
    rc, _, _ = check_contract(["sweep", str(write(d, "g.toml", GRID)), "--quiet"])
    assert rc == 0
    app = start_app(sweeps={"g.parquet": load_result(d / "g.parquet")})
    yield app
    app.stop()


def map_image(page: Any, session: Session) -> tuple[Any, np.ndarray]:
    """The map's <img> in the page (the one as wide as the server's picture allows) and its pixels on screen."""
    img = page.locator("img").filter(visible=True).last
    return img, np.asarray(Image.open(io.BytesIO(img.screenshot())).convert("RGB"), dtype=np.int16)


def ring_on_screen(session: Session, box: dict[str, float], sigma: float, kappa: float) -> tuple[float, float]:
    """Where the server draws the ring for (sigma, kappa), in the displayed image's pixels."""
    base = session.sweep_view._base
    assert base is not None
    _, hm, rgb, pixels = base
    cx, cy = pixels.pixel(hm.x.position(sigma), hm.y.position(kappa))
    scale = box["width"] / rgb.shape[1]
    return cx * scale, cy * scale


def test_the_ring_on_the_map_moves_when_sigma_and_kappa_are_typed(browser: Any, sweep_app: App) -> None:  # noqa: F811
    page, session = open_page(browser, sweep_app)
    try:
        page.get_by_role("tab", name="Sweep map").click()
        expect(page.get_by_text("ring: this robot, sigma = -0.2, kappa = 5")).to_be_visible(timeout=60_000)
        img, before = map_image(page, session)
        box = img.bounding_box()
        assert box is not None and box["width"] > 200 and before.std() > 20  # a picture, not the blank
        set_number(page, "sigma (CL constant)", -0.4)
        set_number(page, "kappa (heading gain)", 3)
        wait_for(lambda: (session.loop.sim.gains.sigma, session.loop.sim.gains.kappa) == (-0.4, 3.0), what="gains")
        expect(page.get_by_text("ring: this robot, sigma = -0.4, kappa = 3")).to_be_visible(timeout=60_000)

        def moved() -> list[np.ndarray]:
            after = map_image(page, session)[1]
            return [after] if after.shape == before.shape and np.abs(after - before).max() > 60 else []

        (after,) = wait_for(moved, timeout=30, what="the picture on screen to change")
        changed = np.argwhere(np.abs(after - before).max(axis=2) > 60)
        old = ring_on_screen(session, box, -0.2, 5.0)
        new = ring_on_screen(session, box, -0.4, 3.0)
        d_old = np.hypot(changed[:, 1] - old[0], changed[:, 0] - old[1])
        d_new = np.hypot(changed[:, 1] - new[0], changed[:, 0] - new[1])
        reach = 14.0 * box["width"] / session.sweep_view._base[2].shape[1] + 2  # type: ignore[index]
        assert np.all(np.minimum(d_old, d_new) <= reach)  # only the two rings' pixels changed
        assert np.any(d_old <= reach / 2) and np.any(d_new <= reach / 2)  # the old one went, the new one came
        assert new[0] < old[0] - 20 and new[1] > old[1] + 20  # left (smaller sigma) and down (smaller kappa)
    finally:
        page.close()
