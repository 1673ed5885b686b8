"""One wake-up of viser's event loop per pass of the stepping thread, and every client still gets its frames."""

from __future__ import annotations

import threading
import time
from typing import Any

import pytest
from helpers import connect, free_port, wait_for

from smr_viz.app.app import App
from smr_viz.app.loop import SetSpeed

pytestmark = pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection:UserWarning")


def test_the_frames_of_a_pass_wake_viser_once_and_every_client_gets_its_frames() -> None:
    app = App("127.0.0.1", free_port(), "switching", cheap_lighting=True)
    app.start()
    clients: list[Any] = []
    try:
        for _ in range(4):
            client, session = connect(app)
            clients.append(client)
            session.loop.post(SetSpeed(2.0))  # robots on the move: every frame has poses to send
        assert app.server is not None
        loop = app.server._websock_server._background_event_loop
        assert loop is not None
        inner = loop.call_soon_threadsafe
        wakes: list[str] = []

        def counted(*args: Any, **kwargs: Any) -> Any:
            wakes.append(threading.current_thread().name)
            return inner(*args, **kwargs)

        frames0 = sum(s.count for s in app.sessions.values())
        times0 = [c.sim_time() for c in clients]
        loop.call_soon_threadsafe = counted  # type: ignore[method-assign]
        try:
            time.sleep(1.5)
        finally:
            loop.call_soon_threadsafe = inner  # type: ignore[method-assign]
        frames = sum(s.count for s in app.sessions.values()) - frames0
        from_stepping = wakes.count("sim-loops")
        assert frames > 20
        # one robot per client, all due together: about a wake-up per pass, not one per frame drawn
        assert from_stepping <= 0.5 * frames, (from_stepping, frames)
        for c, t0 in zip(clients, times0, strict=True):  # and every client's status line moved on
            wait_for(lambda c=c, t0=t0: (c.sim_time() or 0.0) > (t0 or 0.0), what="the client's status line")
    finally:
        for c in clients:
            c.close()
        app.stop()
