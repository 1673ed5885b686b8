"""Make the design-space sweep figures in docs/: ``python docs/make_sweep_figures.py``.

Runs the example sweep (docs/sweep-example.toml) into a temporary folder, draws its heat map as
``smr-viz sweep-plot`` does and photographs the app with that result (``server.py --sweep``) in headless
Chromium (Debian's binary, see ../shared/BROWSER-TESTING.md):

  sweep-example.png    settling time over sigma x kappa (the worst of the three starting pitches)
  app-sweep-map.png    the app's sweep map tab beside the live robot, its gains marked
"""

from __future__ import annotations

import shutil
import socket
import sys
import tempfile
import time
from pathlib import Path

from playwright.sync_api import sync_playwright

from smr_viz.app.app import App
from smr_viz.cli import main
from smr_viz.designsweep.heatmap import load_result

DOCS = Path(__file__).resolve().parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def shoot(result: Path) -> None:
    app = App(
        "127.0.0.1", _free_port(), "parallel-parking", cheap_lighting=True, sweeps={result.name: load_result(result)}
    )
    app.start()
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=shutil.which("chromium"))
            page = browser.new_page(viewport={"width": 1600, "height": 1000})
            page.goto(f"{app.url}/?fixedDpr=1")
            page.get_by_text("Connected", exact=True).wait_for(timeout=60_000)
            note = page.locator(".mantine-Notification-root").filter(has_text="Software WebGL")
            if note.count():
                note.locator("button").first.click()
            page.get_by_role("tab", name="Sweep map").click()
            deadline = time.monotonic() + 60
            while not any("ring: this robot" in s.sweep_view.gui_caption.content for s in app.sessions.values()):
                if time.monotonic() > deadline:
                    raise TimeoutError("the sweep map was not drawn")
                time.sleep(0.1)
            time.sleep(4.0)  # the robot drives off; the picture arrives
            page.screenshot(path=str(DOCS / "app-sweep-map.png"))
            browser.close()
    finally:
        app.stop()


def run() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        result = Path(tmp) / "sweep-example.parquet"
        if main(["sweep", str(DOCS / "sweep-example.toml"), "--out", str(result), "--quiet"]) != 0:
            return 1
        argv = ["sweep-plot", str(result), "--x", "sigma", "--y", "kappa", "--metric", "settling"]
        if main([*argv, "--out", str(DOCS / "sweep-example.png")]) != 0:
            return 1
        shoot(result)
    return 0


if __name__ == "__main__":
    sys.exit(run())
