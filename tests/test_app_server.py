"""The server against strangers: what a websocket client can and cannot make it do.

Each client here is a raw websocket client (tests/rawclient.py) that sends what a hostile page or
script would: file paths for the preset dropdown, foreign origins, values no widget produces.
"""

from __future__ import annotations

import json
import pathlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from helpers import free_port, wait_for
from rawclient import RawClient

from smr_viz.app.app import App, Session
from smr_viz.scenarios import load_scenario

pytestmark = pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection:UserWarning")


@pytest.fixture(scope="module")
def app() -> Iterator[App]:
    a = App("127.0.0.1", free_port(), "parallel-parking", cheap_lighting=True)
    a.start()
    yield a
    a.stop()


def connect(app: App, **kwargs: Any) -> tuple[RawClient, Session]:
    """A raw client connected to ``app`` and the session (robot) it got."""
    assert app.server is not None
    before = set(app.sessions)
    client = RawClient(app.port, **kwargs)
    new = wait_for(lambda: set(app.sessions) - before, what="the client's session")
    (client_id,) = new
    client.uuid("sigma (CL constant)")  # the panel has arrived
    return client, app.sessions[client_id]


# ---- item 7: a client chooses among the server's scenarios, never a file ----------------------------
def test_the_preset_dropdown_only_picks_a_scenario_the_server_loaded(
    app: App, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    secret = tmp_path / "secret.json"
    secret.write_text(json.dumps({"name": "secret", "description": "TOP-SECRET-CONTENT"}))
    (tmp_path / "not-json.json").write_text("TOP-SECRET-CONTENT, not a scenario")
    (tmp_path / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    touched: list[str] = []
    for method in ("read_text", "read_bytes", "open", "exists", "is_file", "stat"):
        original = getattr(pathlib.Path, method)

        def spy(self: pathlib.Path, *args: Any, _original: Any = original, **kwargs: Any) -> Any:
            if str(tmp_path) in str(self) or "etc" in str(self):
                touched.append(f"{_original.__name__} {self}")
            return _original(self, *args, **kwargs)

        monkeypatch.setattr(pathlib.Path, method, spy)

    client, session = connect(app)
    with client:
        preset = client.uuid("preset")
        assert "parallel-parking" in client.options[preset]
        hostile = [
            str(secret),
            str(tmp_path / "not-json.json"),
            str(tmp_path / "deep.json"),
            str(tmp_path / "missing.json"),
            "../" * 12 + str(secret).lstrip("/"),
            "/etc/hostname",
            "secret",
            "",
            "x" * 5000,
        ]
        for value in hostile:
            n = len(client.notifications)
            client.set_value(preset, value)
            (note,) = wait_for(lambda n=n: client.notes_since(n), what=f"a refusal of {value[:40]!r}")
            assert "TOP-SECRET" not in note["body"] and "exist" not in note["body"] and "JSON" not in note["body"]
            assert "preset" in note["body"] and "parallel-parking" in note["body"]  # the field and what is offered
            assert len(note["body"]) < 400  # a 5000-character value is not echoed whole
            wait_for(lambda: client.shown(preset) == "parallel-parking", what="the dropdown to be reverted")
            assert session.panel.preset.value == "parallel-parking"
            assert session.loop.scenario.name == "parallel-parking"
        assert touched == []  # no client string reached a file path
        assert set(client.options[preset]) == set(app.scenarios)
        client.set_value(preset, "attitude")  # the event loop still serves a valid choice
        wait_for(lambda: session.loop.scenario.name == "attitude", what="the offered preset to load")
        assert session.loop.scenario == load_scenario("attitude")


def test_a_scenario_named_on_the_command_line_is_offered_by_name_and_only_by_name(tmp_path: Path) -> None:
    path = tmp_path / "mine.json"
    path.write_text(json.dumps({"name": "mine", "initial": {"theta": 0.05}, "goal": {"x": 1.0}}))
    mine = load_scenario(path)
    app = App("127.0.0.1", free_port(), "parallel-parking", scenarios=[mine], cheap_lighting=True)
    app.start()
    try:
        client, session = connect(app)
        with client:
            preset = client.uuid("preset")
            assert "mine" in client.options[preset]
            n = len(client.notifications)
            client.set_value(preset, str(path))
            wait_for(lambda: client.notes_since(n), what="the refusal of the path")
            assert session.loop.scenario.name == "parallel-parking"
            client.set_value(preset, "mine")
            wait_for(lambda: session.loop.scenario.name == "mine", what="the named scenario to load")
            assert session.loop.scenario == mine
    finally:
        app.stop()


def test_an_unknown_start_scenario_is_refused_with_what_is_offered() -> None:
    with pytest.raises(ValueError, match=r"unknown scenario '/etc/passwd'; offered: attitude"):
        App("127.0.0.1", free_port(), "/etc/passwd")


def test_server_py_refuses_two_scenario_files_of_one_name(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from test_app_smoke import _load_server_module

    for stem in ("a", "b"):
        (tmp_path / f"{stem}.json").write_text(json.dumps({"name": "same", "goal": {"x": len(stem) + (stem == "b")}}))
    code = _load_server_module().main(["--scenario", str(tmp_path / "a.json"), "--scenario", str(tmp_path / "b.json")])
    assert code == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "another --scenario is also named 'same'" in line


# ---- item 8: only pages from the server's own address may connect ----------------------------------------
def handshake_status(port: int, origin: str | None, host: str = "127.0.0.1") -> int:
    """The HTTP status of a websocket handshake from ``origin``: 101 if accepted."""
    import asyncio

    import websockets.exceptions
    from rawclient import open_websocket

    async def attempt() -> int:
        try:
            ws = await open_websocket(port, origin=origin, host=host)
        except websockets.exceptions.InvalidStatus as e:
            return e.response.status_code
        await ws.close()
        return 101

    return asyncio.run(attempt())


def test_a_foreign_origin_is_refused_with_403_and_the_servers_own_is_accepted(app: App) -> None:
    port = app.port
    for origin in (
        "http://evil.example",
        f"http://evil.example:{port}",  # a DNS-rebinding page: a foreign name that resolves to 127.0.0.1
        f"http://127.0.0.1:{port + 1}",  # another server on this machine
        f"https://127.0.0.1:{port}",
        "null",  # a sandboxed frame or a file:// page
        f"http://127.0.0.1:{port}/path",
        "not an origin",
    ):
        assert handshake_status(port, origin) == 403, origin
    for origin in (f"http://127.0.0.1:{port}", f"http://localhost:{port}", f"http://[::1]:{port}", None):
        assert handshake_status(port, origin) == 101, origin
    assert app.server is not None and not app.server.get_clients()  # a refused handshake never became a client


def test_a_refused_page_gets_no_gui_and_an_allowed_origin_gets_one() -> None:
    import asyncio

    import websockets.exceptions
    from rawclient import open_websocket

    app = App("127.0.0.1", free_port(), "parallel-parking", cheap_lighting=True, allow_origins=["https://lab.example"])
    app.start()
    try:
        assert handshake_status(app.port, "https://lab.example") == 101
        assert handshake_status(app.port, "https://lab.example:8443") == 403

        async def evil_page() -> bytes | None:
            try:
                ws = await open_websocket(app.port, origin="http://evil.example")
            except websockets.exceptions.InvalidStatus as e:
                return e.response.body
            await ws.close()
            return None

        body = asyncio.run(evil_page())
        assert body is not None and b"Forbidden" in body and b"sigma" not in body
        client = RawClient(app.port, origin="https://lab.example")  # an allowed page gets the whole GUI
        with client:
            client.uuid("sigma (CL constant)")
    finally:
        app.stop()


def test_the_origin_hook_is_applied_or_the_app_refuses_to_serve(monkeypatch: pytest.MonkeyPatch) -> None:
    """If viser stopped starting its server through ``websockets.asyncio.server.serve`` (where the check is
    hooked in), the app must not start unchecked."""
    import types

    import viser.infra._infra as infra
    import websockets.asyncio.server as ws_server

    original = ws_server.serve
    # what a viser that imported serve some other way would see: the original function, not the hook
    shadow = types.SimpleNamespace(
        asyncio=types.SimpleNamespace(server=types.SimpleNamespace(serve=lambda *a, **k: original(*a, **k))),
        exceptions=infra.websockets.exceptions,
        datastructures=infra.websockets.datastructures,
    )
    monkeypatch.setattr(infra, "websockets", shadow)
    app = App("127.0.0.1", free_port(), "parallel-parking", cheap_lighting=True)
    with pytest.raises(RuntimeError, match="Origin check"):
        app.start()
    assert app.server is None


@pytest.mark.parametrize(
    ("host", "names"),
    [
        ("127.0.0.1", {"127.0.0.1", "localhost", "[::1]"}),
        ("localhost", {"127.0.0.1", "localhost", "[::1]"}),
        ("::1", {"127.0.0.1", "localhost", "[::1]"}),
        ("10.1.2.3", {"10.1.2.3"}),
    ],
)
def test_the_own_origins_of_a_host(host: str, names: set[str]) -> None:
    from smr_viz.app.guard import OriginPolicy

    policy = OriginPolicy(host)
    assert policy.names == names
    assert all(policy.allows(f"http://{name}:8080", 8080) for name in names)
    assert not any(policy.allows(f"http://{name}:8081", 8080) for name in names)
    assert not policy.allows("http://evil.example:8080", 8080) and policy.allows(None, 8080)


def test_a_wildcard_host_accepts_this_machines_addresses_only() -> None:
    from smr_viz.app.guard import OriginPolicy

    policy = OriginPolicy("0.0.0.0", ["http://proxy.example:80"])
    assert policy.allows("http://127.0.0.1:8080", 8080) and policy.allows("http://localhost:8080", 8080)
    assert policy.allows("http://127.0.0.2:8080", 8080)  # an address of this machine (all of 127/8 is)
    assert not policy.allows("http://192.0.2.1:8080", 8080)  # TEST-NET-1: not this machine's
    assert not policy.allows("http://evil.example:8080", 8080)
    assert policy.allows("http://PROXY.example", 8080)  # allowed explicitly (port 80 is http's default)


@pytest.mark.parametrize(("host", "warned"), [("127.0.0.1", False), ("localhost", False), ("0.0.0.0", True)])
def test_server_py_warns_when_it_listens_beyond_this_machine(host: str, warned: bool) -> None:
    import subprocess
    import sys
    import time

    from test_app_smoke import ROOT

    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "server.py"), "--host", host, "--port", str(port), "--cheap-lighting"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    try:
        assert proc.stdout is not None
        line, deadline = "", time.monotonic() + 90
        while "Open http" not in line and time.monotonic() < deadline:
            line = proc.stdout.readline()
            assert line or proc.poll() is None
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=30)
    warning = [ln for ln in err.splitlines() if "warning" in ln]
    assert bool(warning) == warned, err
    if warned:
        assert "anyone who reaches the port can steer the robots and see every scene" in warning[0]
        assert "no authentication" in warning[0]


@pytest.mark.parametrize("bad", ["evil.example", "ftp://x.example", "http://x.example/path", "http://x:99999"])
def test_server_py_refuses_a_malformed_allow_origin(bad: str, capsys: pytest.CaptureFixture[str]) -> None:
    from test_app_smoke import _load_server_module

    with pytest.raises(SystemExit) as e:
        _load_server_module().main(["--allow-origin", bad])
    assert e.value.code == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "--allow-origin" in line and "is not an origin" in line
