"""The server: start and stop, server.py's flags, the scenarios it offers, served at once, nothing compiled while it steps."""

from __future__ import annotations

import json
import pathlib
import shutil
import signal
import socket
import time
from pathlib import Path
from typing import Any

import pytest
from helpers import (
    COMPILE_SPY,
    connect,
    free_port,
    load_server_module,
    port_is_free,
    run_app_script,
    server_process,
    wait_for,
)

from smr_viz.app.app import App
from smr_viz.scenarios import load_scenario

pytestmark = pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection:UserWarning")


_NO_COMPILE_IN_THE_STEPPING_THREAD = (
    COMPILE_SPY
    + r"""
t0 = time.monotonic()
from smr_viz.app.app import App
from smr_viz.app.backends import LIVE
from smr_viz.app.loop import Kick, Reset, SetPaused, SetSpeed

app = App("127.0.0.1", int(sys.argv[1]), "parallel-parking", cheap_lighting=True, shared=True)
app.start()  # serves at once; the kernels are compiled (or loaded) in the background
state_at_start = LIVE.state
loop = app.shared_session.loop
deadline = time.monotonic() + 400
while app.shared_session.count < 1 and time.monotonic() < deadline:
    time.sleep(0.01)
first = {"s": time.monotonic() - t0, "kernels": repr(loop.frame().backend), "note": loop.frame().kernels_note}
while not LIVE.ready.wait(0.05) and time.monotonic() < deadline:
    pass
time.sleep(0.3)  # a few frames on the compiled kernels
switched = repr(loop.sim.backend)
loop.post(SetSpeed(10.0))
t_switch = loop.sim.t
while loop.sim.t < t_switch + 14.0 and time.monotonic() < deadline:  # the plots fill, thin and slide
    time.sleep(0.05)
loop.post(Kick(0.5))
time.sleep(0.5)
t = loop.sim.t - t_switch
loop.post(SetPaused(True))
loop.post(Reset())  # paused: the next frames' traces hold one row
time.sleep(0.5)
loop.post(SetPaused(False))
time.sleep(0.5)
app.stop()
print(json.dumps({"t": t, "state": state_at_start, "first": first, "switched": switched, "compiled": compiled,
                  "compiled_here": LIVE.compiled_here}))
"""
)


# ---- the server ------------------------------------------------------------------------------------------
def test_server_runs_a_few_hundred_steps_stops_and_frees_the_port() -> None:
    port = free_port()
    app = App("127.0.0.1", port, "parallel-parking", cheap_lighting=True, shared=True)
    app.start()
    try:
        assert app.url == f"http://127.0.0.1:{app.port}"
        with socket.create_connection(("127.0.0.1", app.port), timeout=5):
            pass
        session = app.shared_session
        assert session is not None
        wait_for(lambda: session.loop.sim.steps >= 300, timeout=30, what="300 simulation steps")
        assert session.loop.frame().status in ("running", "converged")
    finally:
        app.stop()
    assert not session.loop.running
    wait_for(lambda: port_is_free(port), timeout=10, what="the port to be freed")


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--port", "http"], "argument --port: must be an integer in 1..65535, got 'http'"),
        (["--port", "70000"], "argument --port: must be an integer in 1..65535, got 70000"),
        (["--scenario", "no-such-scenario"], "unknown scenario 'no-such-scenario'; bundled scenarios are: attitude"),
        (["--colour"], "unrecognized arguments: --colour"),
        (["--host", "999.1.1.1"], "--host '999.1.1.1' is not an address of this machine"),
    ],
)
def test_bad_flags_give_one_line_and_exit_2(args: list[str], needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    server = load_server_module()
    try:
        code = server.main(args)
    except SystemExit as e:
        code = e.code
    assert code == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], err


def test_server_py_prints_the_url_and_ctrl_c_exits_cleanly() -> None:
    port = free_port()
    proc = server_process("--port", str(port), "--cheap-lighting")
    try:
        assert proc.stdout is not None
        line = ""
        deadline = time.monotonic() + 90
        while "Open http" not in line and time.monotonic() < deadline:
            line = proc.stdout.readline()
            assert line or proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        assert f"http://127.0.0.1:{port}" in line
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0
    assert "stopped" in out
    wait_for(lambda: port_is_free(port), timeout=10, what="the port to be freed")


# ---- item 7: a client chooses among the server's scenarios, never a file ----------------------------
RUNNING = "parallel-parking (running)"  # the dropdown's entry for the scenario in force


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
        preset = client.uuid("scenario")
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
            assert "scenario" in note["body"] and "parallel-parking" in note["body"]  # the field and what is offered
            assert len(note["body"]) < 400  # a 5000-character value is not echoed whole
            wait_for(lambda: client.shown(preset) == RUNNING, what="the dropdown to be reverted")
            assert session.panel.gui_preset.value == RUNNING
            assert session.loop.scenario.name == "parallel-parking"
        assert touched == []  # no client string reached a file path
        assert set(client.options[preset]) == set(app.scenarios) | {"parallel-parking (running)"}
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
            preset = client.uuid("scenario")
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

    for stem in ("a", "b"):
        (tmp_path / f"{stem}.json").write_text(json.dumps({"name": "same", "goal": {"x": len(stem) + (stem == "b")}}))
    code = load_server_module().main(["--scenario", str(tmp_path / "a.json"), "--scenario", str(tmp_path / "b.json")])
    assert code == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "another --scenario is also named 'same'" in line


def _run_app_script(env: dict[str, str]) -> dict[str, Any]:
    return run_app_script(_NO_COMPILE_IN_THE_STEPPING_THREAD, env)


def test_nothing_compiles_in_the_stepping_thread() -> None:
    """In a fresh interpreter: the app serves at once; the kernels are compiled or loaded from the cache by the
    loader thread (or the process it runs), the robot switches to them, and no kernel is ever compiled or loaded
    in the stepping thread, before the switch or after it (plots filling, a push, a reset)."""
    result = _run_app_script({})
    assert result["t"] > 14.0
    assert result["switched"] == "<compiled kernels>"
    stepping = [name for thread, name in result["compiled"] if thread != "kernel-loader"]
    assert stepping == [], stepping
    assert any(thread == "kernel-loader" for thread, _ in result["compiled"])


def test_a_cold_start_serves_on_the_interpreted_kernels_and_switches_when_they_are_compiled(tmp_path: Path) -> None:
    """An empty kernel cache (here: numba's cache of the kernels without the app's entry-point file, so that the
    compiling process has little to compile): the first frame is served on the interpreted kernels, saying so, while
    a background process builds the compiled ones; then the robot switches and nothing compiles in the stepping thread
    (the old code compiled for 20-40 s before it served)."""
    from smr_viz.app.backends import ENTRY_FILE
    from smr_viz.kernels._jit import kernel_cache_dir

    numba_dir = tmp_path / "numba-cache"
    warm = Path(kernel_cache_dir())
    if warm.is_dir():
        shutil.copytree(warm, numba_dir, ignore=shutil.ignore_patterns(ENTRY_FILE))
    result = _run_app_script({"NUMBA_CACHE_DIR": str(numba_dir)})
    assert result["state"] == "compiling"
    assert result["first"]["kernels"] == "<interpreted kernels>"
    assert "interpreted kernels while the compiled ones are built" in result["first"]["note"]
    assert result["switched"] == "<compiled kernels>" and result["compiled_here"] == 0
    stepping = [name for thread, name in result["compiled"] if thread != "kernel-loader"]
    assert stepping == [], stepping
    assert list(numba_dir.glob(f"smr-viz-*/{ENTRY_FILE}"))
