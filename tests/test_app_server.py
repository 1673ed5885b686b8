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
