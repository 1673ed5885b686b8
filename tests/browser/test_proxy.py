"""The lecture-hall deployment: two servers behind nginx (deploy/hall.py), two browsers in headless Chromium.

Each browser (a browser context: its own cookies and storage) is kept on one server by nginx's
cookie, keeps its own robot, and survives the restart of the other browser's server: that browser
reconnects by itself, gets a fresh robot and is told why; the other notices nothing. Needs Debian's
``nginx`` and ``chromium``; without them the test is skipped, unless
SMR_VIZ_REQUIRE_NGINX / SMR_VIZ_REQUIRE_BROWSER is set (as in .ci/run), which makes it fail.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import websockets.exceptions
from helpers import ROOT, free_port, port_is_free, wait_for
from rawclient import open_websocket
from test_app_browser import browser  # noqa: F401 (a fixture)

from smr_viz.app import tabs

STORAGE_KEY = f"viser-user:{tabs.KEY}"  # viser's page prefixes the keys it stores


def _required(name: str) -> bool:
    return os.environ.get(name, "").strip() not in ("", "0")


@pytest.fixture(scope="module")
def nginx() -> str:
    exe = shutil.which("nginx") or ("/usr/sbin/nginx" if Path("/usr/sbin/nginx").is_file() else None)
    if exe is None:
        message = "Debian's nginx is needed for the proxy test: apt-get install -y nginx"
        if _required("SMR_VIZ_REQUIRE_NGINX"):
            pytest.fail(message + " (SMR_VIZ_REQUIRE_NGINX is set, as in .ci/run)")
        pytest.skip(message)
    return exe


@pytest.fixture(scope="module")
def hall(nginx: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[int, list[str]]]:
    """deploy/hall.py with two servers of one process each behind nginx on a free port."""
    port = free_port()
    first = free_port()
    while first in (port, port + 1) or not port_is_free(first + 1):
        first = free_port()
    run = tmp_path_factory.mktemp("hall")
    proc = subprocess.Popen(
        [
            sys.executable, str(ROOT / "deploy" / "hall.py"), "--servers", "2", "--port", str(port),
            "--first-server-port", str(first), "--run-dir", str(run), "--nginx", nginx,
            "--", "--workers", "1", "--cheap-lighting",
        ],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    lines: list[str] = []
    assert proc.stdout is not None
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line and proc.poll() is not None:
            break
        lines.append(line)
        if "smr-viz hall:" in line and "Open http" in line:
            break
    else:
        proc.kill()
    assert any("Open http" in ln for ln in lines), "".join(lines)
    log: list[str] = lines
    reader = _Reader(proc, log)
    reader.start()
    yield port, log
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(60)
    finally:
        if proc.poll() is None:
            proc.kill()
    reader.join(10)
    assert proc.returncode == 0, "".join(log)
    assert "smr-viz hall: stopped" in "".join(log)
    wait_for(lambda: port_is_free(port) and port_is_free(first) and port_is_free(first + 1), what="the ports")


class _Reader:
    """Keeps reading the hall's output (so its pipe never fills) into ``log``."""

    def __init__(self, proc: subprocess.Popen[str], log: list[str]) -> None:
        import threading

        self._thread = threading.Thread(target=self._run, args=(proc, log), daemon=True)

    def _run(self, proc: subprocess.Popen[str], log: list[str]) -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            log.append(line)

    def start(self) -> None:
        self._thread.start()

    def join(self, timeout: float) -> None:
        self._thread.join(timeout)


def open_browser(browser: Any, port: int) -> tuple[Any, Any]:  # noqa: F811
    """A new browser (its own cookies and storage) on the hall, with its robot running: (context, page)."""
    context = browser.new_context(viewport={"width": 1100, "height": 760})
    page = context.new_page()
    page.goto(f"http://127.0.0.1:{port}/?fixedDpr=1")
    page.get_by_text("Connected", exact=True).wait_for(timeout=60_000)
    wait_for(lambda: sim_time(page) is not None, timeout=60, what="the status line")
    return context, page


def served_by(page: Any) -> int:
    """The pid of the server process that serves this browser (the token it stored in the browser)."""
    value = wait_for(
        lambda: page.evaluate(f"localStorage.getItem({STORAGE_KEY!r})"), timeout=120, what="the server's token"
    )
    return int(tabs.parse_tokens(value)[-1].split(".")[1])


def sim_time(page: Any) -> float | None:
    m = re.search(r"t = ([0-9.]+) s", page.inner_text("body"))
    return float(m.group(1)) if m else None


def advancing(page: Any, within: float = 20.0) -> bool:
    t0 = sim_time(page)
    deadline = time.monotonic() + within
    while time.monotonic() < deadline:
        time.sleep(0.2)
        t1 = sim_time(page)
        if t0 is not None and t1 is not None and t1 > t0:
            return True
    return False


def lost_notice(page: Any) -> Any:
    return page.get_by_text(tabs.LOST_TITLE, exact=True)


def handshake_status(port: int, origin: str) -> int:
    """The HTTP status of a websocket handshake through the proxy from a page of ``origin`` (101: accepted)."""

    async def status() -> int:
        try:
            ws = await open_websocket(port, origin=origin)
        except websockets.exceptions.InvalidStatus as e:
            return e.response.status_code
        await ws.close()
        return 101

    with concurrent.futures.ThreadPoolExecutor(1) as pool:  # playwright runs an event loop in this thread
        return pool.submit(asyncio.run, status()).result(60)


def test_two_browsers_on_two_servers_keep_their_robots_and_survive_a_server_restart(
    browser: Any,  # noqa: F811
    hall: tuple[int, list[str]],
) -> None:
    port, log = hall
    # the Origin check works behind the proxy: its own pages are accepted, a foreign page is refused
    assert handshake_status(port, f"http://127.0.0.1:{port}") == 101
    assert handshake_status(port, "http://evil.example") == 403

    opened = [open_browser(browser, port)]
    a = opened[0][1]
    for _ in range(24):  # nginx hashes each browser's cookie to a server: open browsers until one is elsewhere
        context, page = open_browser(browser, port)
        if served_by(page) != served_by(a):
            opened.append((context, page))
            break
        context.close()  # software WebGL: every open page costs the machine
    assert len(opened) == 2, "24 browsers in a row on one server: nginx does not spread browsers"
    b = opened[1][1]
    try:
        server_a, server_b = served_by(a), served_by(b)
        assert server_a != server_b
        for _ in range(3):  # sticky: a reload reaches the same server
            a.reload()
            a.get_by_text("Connected", exact=True).wait_for(timeout=60_000)
            wait_for(lambda: sim_time(a) is not None, timeout=60, what="the status line after a reload")
            assert served_by(a) == server_a

        # each browser has its own robot: pausing one leaves the other running
        a.get_by_role("button", name="Pause").click()
        wait_for(lambda: a.get_by_role("button", name="Resume").count() > 0, what="the Resume button")
        t_paused = sim_time(a)
        assert advancing(b)
        assert sim_time(a) == t_paused

        # restart a's server: a reconnects by itself, is told, and runs a fresh robot; b notices nothing
        t_b = sim_time(b)
        assert t_b is not None
        os.kill(server_a, signal.SIGKILL)
        lost_notice(a).wait_for(timeout=120_000)
        wait_for(lambda: a.get_by_role("button", name="Pause").count() > 0, timeout=60, what="a running robot")
        assert advancing(a)
        assert served_by(a) != server_a
        t_b_now = sim_time(b)
        assert t_b_now is not None and t_b_now > t_b and advancing(b)
        assert lost_notice(b).count() == 0 and served_by(b) == server_b
        wait_for(lambda: "starting server" in "".join(log), what="the hall to start the stopped server again")
    finally:
        for context, _ in opened:
            context.close()
