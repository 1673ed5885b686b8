"""Worker processes on one socket: tabs spread over them, a limit on the tabs, a worker restarted when it dies."""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import time
from collections.abc import Iterator
from typing import Any

import pytest
import websockets.exceptions
from helpers import free_port, load_server_module, port_is_free, wait_for
from rawclient import RawClient, close_received, open_websocket

from smr_viz.app import tabs
from smr_viz.app.admission import ELSEWHERE_CODE, FULL_CODE, SPREAD
from smr_viz.app.app import App
from smr_viz.app.workers import Supervisor, WorkerConfig
from smr_viz.scenarios import load_scenario

pytestmark = pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection:UserWarning")


def config(max_clients: int | None = None) -> WorkerConfig:
    return WorkerConfig("127.0.0.1", load_scenario("parallel-parking"), cheap_lighting=True, max_clients=max_clients)


@pytest.fixture(scope="module")
def supervisor() -> Iterator[Supervisor]:
    sup = Supervisor(config(max_clients=6), 2, free_port(), say=lambda line: None)
    sup.start()
    wait_for(lambda: all(p is not None for p in sup.pids()), timeout=180, what="both workers to serve")
    yield sup
    sup.stop()


def open_tab(port: int, storage: dict[str, str] | None = None, tries: int = 20) -> RawClient:
    """A tab as viser's page opens one: reconnect when a worker passes it on, until it has a robot."""
    for _ in range(tries):
        client = RawClient(port, storage=storage)
        got = wait_for(lambda c=client: c.closed.is_set() or c.sim_time() is not None, timeout=60, what="a robot")
        if got and not client.closed.is_set():
            return client
        code, _ = close_received(client._ws)
        client.close()
        assert code == ELSEWHERE_CODE, f"closed with {code}"
    raise AssertionError(f"no worker took the tab in {tries} tries")


def pid_of(client: RawClient) -> int:
    """The worker process that serves this tab (the token it stored in the tab's browser)."""
    token = wait_for(lambda: tabs.parse_tokens(client.storage.get(tabs.KEY)), what="the worker's token")[-1]
    return int(token.split(".")[1])


def advancing(client: RawClient, within: float = 15.0) -> bool:
    """Whether the simulated time this tab shows moves on (within a generous ``within`` s: the machine is shared)."""
    t0 = client.sim_time()
    deadline = time.monotonic() + within
    while time.monotonic() < deadline:
        time.sleep(0.1)
        t1 = client.sim_time()
        if t0 is not None and t1 is not None and t1 > t0:
            return True
    return False


def standing(client: RawClient, seconds: float = 1.0) -> bool:
    """Whether the simulated time this tab shows stays put for ``seconds``."""
    t0 = client.sim_time()
    time.sleep(seconds)
    return t0 is not None and client.sim_time() == t0


async def close_of(port: int) -> tuple[int | None, str | None]:
    """How the server closes a websocket that would be one tab too many."""
    ws = await open_websocket(port)
    with contextlib.suppress(websockets.exceptions.ConnectionClosed):
        await asyncio.wait_for(ws.recv(), 20)
    return close_received(ws)


def test_tabs_are_spread_over_the_workers_and_each_has_its_own_robot(supervisor: Supervisor) -> None:
    tabs_ = [open_tab(supervisor.port) for _ in range(4)]
    try:
        counts = supervisor.clients()
        assert sum(counts) == 4 and max(counts) - min(counts) <= SPREAD and min(counts) >= 1
        assert len({pid_of(c) for c in tabs_}) == 2 and set(supervisor.pids()) == {pid_of(c) for c in tabs_}
        pause = tabs_[0].uuid("Pause")
        tabs_[0].set_value(pause, True)
        wait_for(lambda: standing(tabs_[0]), what="the paused tab to stop")
        assert all(advancing(c) for c in tabs_[1:])  # the others, on both workers, run on
    finally:
        for c in tabs_:
            c.close()
    wait_for(lambda: supervisor.clients() == [0, 0], what="the workers to free the places")


def test_past_max_clients_a_tab_is_told_the_server_is_full(supervisor: Supervisor) -> None:
    tabs_ = [open_tab(supervisor.port) for _ in range(6)]
    try:
        code, reason = asyncio.run(close_of(supervisor.port))
        assert code == FULL_CODE and reason is not None and "Server full" in reason and "6 places" in reason
        assert all(advancing(c) for c in tabs_)  # the tabs served keep their pace
        tabs_.pop().close()  # a place frees up: the next tab gets it
        wait_for(lambda: sum(supervisor.clients()) == 5, what="the place to be freed")
        tabs_.append(open_tab(supervisor.port))
    finally:
        for c in tabs_:
            c.close()


def test_a_worker_that_dies_is_restarted_and_only_its_tabs_are_told(supervisor: Supervisor) -> None:
    browser_a: dict[str, str] = {}
    a = open_tab(supervisor.port, browser_a)
    b = open_tab(supervisor.port, {})
    while pid_of(b) == pid_of(a):  # b on the other worker (the gate spreads them: at most a few tries)
        b.close()
        b = open_tab(supervisor.port, {})  # another browser: its storage names only the worker serving it
    victim = pid_of(a)
    index = supervisor.pids().index(victim)
    try:
        os.kill(victim, signal.SIGKILL)
        wait_for(lambda: a.closed.is_set(), what="the dead worker's tab to lose its websocket")
        a.close()
        again = open_tab(supervisor.port, browser_a)  # what viser's page does by itself: reconnect
        note = wait_for(lambda: [n for n in again.notifications if n.get("title") == tabs.LOST_TITLE], what="notice")
        assert "fresh robot" in note[0]["body"]
        assert advancing(again)
        assert advancing(b) and not b.closed.is_set()
        assert not [n for n in b.notifications if n.get("title") == tabs.LOST_TITLE]
        wait_for(lambda: supervisor.pids()[index] not in (None, victim), timeout=180, what="the worker to be restarted")
        assert [e.what for e in supervisor.events if e.index == index][-3:] == ["died", "restarting", "serving"]
        again.close()
        third = open_tab(supervisor.port, browser_a)  # the next tab of that browser is not told again
        time.sleep(1.0)
        assert not [n for n in third.notifications if n.get("title") == tabs.LOST_TITLE]
        third.close()
    finally:
        a.close()
        b.close()


def test_one_process_also_says_full_past_max_clients() -> None:
    app = App("127.0.0.1", free_port(), "parallel-parking", cheap_lighting=True, max_clients=1)
    app.start()
    try:
        first = RawClient(app.port)
        first.uuid("sigma (CL constant)")
        code, reason = asyncio.run(close_of(app.port))
        assert code == FULL_CODE and reason is not None and "1 places" in reason
        assert len(app.sessions) == 1
        first.close()
    finally:
        app.stop()


def test_the_supervisor_stops_its_workers_and_frees_the_port() -> None:
    port = free_port()
    sup = Supervisor(config(), 2, port, say=lambda line: None)
    sup.start()
    procs: list[Any] = []
    try:
        assert sup.port == port and sup.url == f"http://127.0.0.1:{port}"
        wait_for(lambda: all(p is not None for p in sup.pids()), timeout=180, what="both workers")
        procs = [w.process for w in sup._workers if w is not None]
    finally:
        sup.stop()
    assert procs and not any(p.is_alive() for p in procs)
    wait_for(lambda: port_is_free(port), timeout=10, what="the port to be freed")


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--workers", "0"], "argument --workers: must be a whole number in 1..64, got 0"),
        (["--workers", "two"], "argument --workers: must be a whole number in 1..64, got 'two'"),
        (["--max-clients", "-1"], "argument --max-clients: must be a whole number in 1..100000, got -1"),
        (["--shared", "--workers", "2"], "--shared runs one robot for everybody in one process"),
    ],
)
def test_bad_worker_flags_give_one_line_and_exit_2(
    args: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    server = load_server_module()
    with pytest.raises(SystemExit) as e:
        server.parse_args(args)
    assert e.value.code == 2
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], lines
