"""Small helpers shared by the app's tests (tests/ is on pytest's pythonpath)."""

from __future__ import annotations

import importlib.util
import os
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for(pred: Callable[[], Any], timeout: float = 20.0, what: str = "condition", poll: float = 0.03) -> Any:
    """Poll ``pred`` until it returns something truthy (returned), or fail after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = pred()
        if value:
            return value
        time.sleep(poll)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")


# The start of a script run in a fresh interpreter (:func:`run_app_script`) that records every kernel compiled, or
# loaded from numba's cache, with the name of the thread that did it: ``compiled``, a list of (thread, kernel).
COMPILE_SPY = r"""
import json, os, sys, threading, time
from numba.core import dispatcher, sigutils

compiled = []
original = dispatcher.Dispatcher.compile

def spy(self, sig):
    args, _ = sigutils.normalize_signature(sig)
    if tuple(args) not in self.overloads:  # a first call: compiled here, or loaded from the cache here
        compiled.append((threading.current_thread().name, self.py_func.__qualname__))
    return original(self, sig)

dispatcher.Dispatcher.compile = spy
"""


def run_app_script(script: str, env: dict[str, str] | None = None) -> dict[str, Any]:
    """Run ``script`` (it takes a free port as its argument) in a fresh interpreter; the JSON of its last line."""
    import json

    out = subprocess.run(
        [sys.executable, "-c", script, str(free_port())],
        capture_output=True, text=True, cwd=ROOT, timeout=600, env={**os.environ, **(env or {})},
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def port_is_free(port: int) -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
        return True


def server_process(*args: str) -> subprocess.Popen[str]:
    """``python server.py ARGS`` in a subprocess, its output piped."""
    return subprocess.Popen(
        [sys.executable, str(ROOT / "server.py"), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )


def load_server_module() -> Any:
    """server.py imported as a module (it is a script, not part of the package)."""
    spec = importlib.util.spec_from_file_location("smr_viz_server_script", ROOT / "server.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def connect(app: Any, **kwargs: Any) -> tuple[Any, Any]:
    """A raw websocket client connected to a running ``App`` and the session (robot) it got."""
    from rawclient import RawClient

    assert app.server is not None
    before = set(app.sessions)
    client = RawClient(app.port, **kwargs)
    new = wait_for(lambda: set(app.sessions) - before, what="the client's session")
    (client_id,) = new
    client.uuid("sigma (CL constant)")  # the panel has arrived
    return client, app.sessions[client_id]
