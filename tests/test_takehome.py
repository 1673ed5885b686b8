"""Take it home (smr_viz.app.takehome, smr_viz.app.replay): the downloads read back, the scenario file replays the
app's run bit for bit through ``smr-viz simulate``, hostile uploads are refused with the run untouched, the HTML
replay holds the robot moving and the traces, and the browser remembers settings.

The sessions run on the stand-ins of tests/app_fakes.py, driven by ``run_ticks``; a button's callback runs in a
thread of its own (as viser runs plain callbacks in its thread pool) while the test ticks the loop, which hands
the run over at a step boundary.
"""

from __future__ import annotations

import asyncio
import base64
import csv
import io
import json
import os
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import pytest
import zstandard
from app_fakes import FakeGui, FakeScene
from helpers import ROOT, wait_for

from smr_viz.app.app import Session
from smr_viz.app.loop import Change, Kick, SetSpeed
from smr_viz.app.replay import MAX_REPLAY_BYTES, MAX_REPLAY_SECONDS, REPLAY_FPS, ReplayError, replay_html
from smr_viz.app.takehome import STORAGE_KEY, TakeHome, file_stem, replay_command
from smr_viz.cli import main
from smr_viz.scenarios import MAX_FILE_BYTES, load_scenario
from smr_viz.trace import TRACE_FIELDS, Trace


class FakeStorage:
    def __init__(self) -> None:
        self.items: dict[str, str] = {}

    def set_item(self, key: str, value: str) -> None:
        self.items[key] = value

    def get_item(self, key: str, timeout: float | None = None) -> str | None:
        return self.items.get(key)


class FakeClient:
    """A client as the folder uses it: downloads and notifications are kept."""

    def __init__(self) -> None:
        self.files: list[tuple[str, bytes]] = []
        self.notes: list[tuple[str, str]] = []
        self.local_storage = FakeStorage()

    def send_file_download(self, filename: str, content: bytes, save_immediately: bool = False) -> None:
        self.files.append((filename, content))

    def add_notification(self, title: str, body: str, **kwargs: Any) -> None:
        self.notes.append((title, body))


def session_of(name: str = "parallel-parking", **changes: Any) -> Session:
    scn = load_scenario(name)
    if changes:
        scn = scn.replace(config=scn.config.replace(**changes))
    return Session(FakeScene(), FakeGui(), scn, lambda t, b: None)


def clicked(session: Session, action: Callable[[], Any]) -> Any:
    """Run a button's action in a thread (viser's pool) while this thread ticks the robot's loop."""
    out: dict[str, Any] = {}
    worker = threading.Thread(target=lambda: out.setdefault("value", action()))
    worker.start()
    while worker.is_alive():
        session.loop.run_ticks(1, wall_per_tick=0.0)  # serves the mailbox without stepping the run
        worker.join(0.005)
    return out.get("value")


def folder(session: Session) -> TakeHome:
    return session.takehome


# ---- the run as CSV ---------------------------------------------------------------------------------------
def test_the_csv_download_reads_back_with_the_documented_header_and_the_runs_rows() -> None:
    session = session_of()
    session.loop.post(SetSpeed(10.0))
    session.loop.run_ticks(30)
    session.loop.post(Kick(0.7))
    session.loop.run_ticks(10)
    client = FakeClient()
    content = clicked(session, lambda: folder(session).download_csv(client))
    assert client.files == [("parallel-parking-run.csv", content)]
    header = next(csv.reader(io.StringIO(content.decode())))
    assert tuple(header) == TRACE_FIELDS
    rows = np.loadtxt(io.BytesIO(content), delimiter=",", skiprows=1)
    expected = session.loop.sim.trace().data
    assert rows.shape == expected.shape and rows.shape[0] > 400
    assert np.array_equal(rows, expected)  # every float written as the shortest text of its bits
    assert content.decode() == session.loop.sim.trace().to_csv()  # the writer of smr-viz simulate --out x.csv
    assert "Sent parallel-parking-run.csv" in folder(session).gui_info.content


# ---- the settings as a scenario file: replayed by smr-viz simulate, bit for bit ----------------------------
def replayed(tmp_path: Path, content: bytes, command: str, capsys: Any) -> str:
    path = tmp_path / "exported.json"
    path.write_bytes(content)
    args = command.split()[1:]  # smr-viz simulate FILE --out replayed.csv [--sample-dt S]
    args[1] = str(path)
    args[args.index("--out") + 1] = str(tmp_path / "replayed.csv")
    assert main(args) in (0, 1)
    capsys.readouterr()
    return (tmp_path / "replayed.csv").read_text()


@pytest.mark.parametrize(
    ("name", "changes", "ticks"),
    [
        ("parallel-parking", {}, 45),  # 4.5 s at 10x: within the duration
        ("switching", {"dt": 0.002}, 45),  # another dt: samples every 20 ms (--sample-dt 0.02)
        ("free-oscillation", {"duration": 2.0}, 45),  # past the duration: the file's covers the run
    ],
)
def test_a_downloaded_scenario_replays_the_apps_run_bit_for_bit(tmp_path, capsys, name, changes, ticks) -> None:
    session = session_of(name, **changes)
    loop = session.loop
    loop.post(Change("gains", (("k_d", 1.25),)))  # a setting changed before the run starts: part of the run
    loop.post(SetSpeed(10.0))
    loop.run_ticks(ticks // 3)
    loop.post(Kick(0.9))  # pushes mid-run, replayed at their steps
    loop.run_ticks(ticks // 3)
    loop.post(Kick(-1.4))
    loop.run_ticks(ticks // 3)
    client = FakeClient()
    th = folder(session)
    content = clicked(session, lambda: th.download_scenario(client))
    snap = clicked(session, th.snapshot)
    assert snap.exact and snap.t == loop.sim.t and len(snap.scenario.pushes) == 2
    doc = json.loads(content)
    assert doc["gains"]["k_d"] == 1.25 and [p["theta_dot"] for p in doc["pushes"]] == [0.9, -1.4]
    assert doc["duration"] >= loop.sim.t
    assert "replays this run bit for bit" in th.gui_info.content
    app_csv = clicked(session, lambda: th.download_csv(client)).decode()
    cli_csv = replayed(tmp_path, content, replay_command(snap, "FILE"), capsys)
    app_lines, cli_lines = app_csv.splitlines(), cli_csv.splitlines()
    assert len(app_lines) > 300, len(app_lines)
    assert cli_lines[: len(app_lines)] == app_lines, (app_lines[:3], cli_lines[:3])  # the same text: the same bits


def test_a_setting_changed_mid_run_is_said_and_the_file_replays_the_run_from_the_start(tmp_path, capsys) -> None:
    session = session_of()
    loop = session.loop
    loop.post(SetSpeed(10.0))
    loop.run_ticks(20)
    loop.post(Change("gains", (("sigma", -0.3),)))
    loop.run_ticks(20)
    client = FakeClient()
    th = folder(session)
    content = clicked(session, lambda: th.download_scenario(client))
    snap = clicked(session, th.snapshot)
    assert not snap.exact and snap.changed_at is not None and 3.0 < snap.changed_at < 3.6
    assert "A setting changed at t = " in th.gui_info.content
    app_lines = clicked(session, lambda: th.download_csv(client)).decode().splitlines()
    cli_lines = replayed(tmp_path, content, replay_command(snap, "FILE"), capsys).splitlines()
    assert cli_lines[: len(app_lines)] != app_lines  # honestly not the same run
    loop.post(__import__("smr_viz.app.loop", fromlist=["Reset"]).Reset())
    loop.run_ticks(5)
    assert clicked(session, th.snapshot).exact  # a reset starts a run that one file replays


def test_download_names_never_carry_a_path() -> None:
    assert file_stem("../../etc/passwd") == "etc-passwd"
    assert file_stem("a b/c\\d\0e") == "a-b-c-d-e"
    assert file_stem("///") == "run"
    assert file_stem("x" * 200) == "x" * 60


# ---- uploads --------------------------------------------------------------------------------------------------
def _deep(n: int) -> bytes:
    return ('{"name": "x", "gains": ' + "[" * n + "]" * n + "}").encode()


HOSTILE: list[tuple[str, Any, str]] = [
    ("bad.json", b"{not json", "not valid JSON"),
    ("empty.json", b"", "not valid JSON"),
    ("picture.png", b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 4, "not UTF-8 text"),
    ("nul.json", b'{"name": "x\x00"}', "not valid JSON"),
    ("list.json", b"[1, 2, 3]", "a scenario must be a JSON object"),
    ("fields.json", json.dumps({"name": "x", "gainz": {"sigma": -0.2}}).encode(), "unknown key 'gainz'"),
    ("nameless.json", json.dumps({"gains": {"sigma": -0.2}}).encode(), "missing key 'name'"),
    ("range.json", json.dumps({"name": "x", "gains": {"k_d": -5}}).encode(), "k_d"),
    ("nan.json", b'{"name": "x", "initial": {"theta": NaN}}', "expected a finite number"),
    ("type.json", json.dumps({"name": "x", "controller": 3}).encode(), "controller must be a string"),
    ("option.json", json.dumps({"name": "x", "saturation": "magic"}).encode(), "saturation"),
    ("pushes.json", json.dumps({"name": "x", "duration": 2, "pushes": [{"t": 5, "theta_dot": 1}]}).encode(), "pushes"),
    ("huge.json", b" " * (MAX_FILE_BYTES + 1), "larger than 1 MB"),
    ("deep.json", _deep(5000), "nest more than"),
    ("digits.json", b'{"name": "x", "duration": 1' + b"0" * 5000 + b"}", "5001-digit integer"),
    ("long.json", json.dumps({"name": "x", "duration": 1e6, "dt": 1e-6}).encode(), "limited to"),  # the simulator's
    ("text", "a str, not bytes", "content is bytes"),
    (str(ROOT / "assets" / "scenarios" / "switching.json"), b"{", "not valid JSON"),  # a real path: never opened
    ("../../../etc/passwd\x00\x1b[31m", b"{", "not valid JSON"),
]


def test_a_hostile_upload_is_refused_with_the_reason_and_the_run_is_untouched(monkeypatch) -> None:
    session, twin = session_of(), session_of()  # the twin gets no uploads: the run must stay the same as its
    for s in (session, twin):
        s.loop.post(SetSpeed(5.0))
        s.loop.run_ticks(10)
    opened: list[Any] = []
    real_open = os.open
    monkeypatch.setattr(os, "open", lambda path, *a, **k: opened.append(path) or real_open(path, *a, **k))
    th = folder(session)
    panel_before = (session.panel.gui_preset.value, session.panel.gains.gui["sigma"].value)
    for name, content, needle in HOSTILE:
        client = FakeClient()
        assert th.upload(name, content, client) is None, name
        assert client.notes and client.notes[0][0] == "Scenario file not loaded", name
        assert needle in client.notes[0][1], (name, client.notes[0][1])
        assert "Scenario file not loaded" in th.gui_info.content
        assert "\x00" not in th.gui_info.content and "\x1b" not in th.gui_info.content
        for s in (session, twin):
            s.loop.run_ticks(1)
    assert opened == []  # no name a client sent was opened (nor any other file)
    assert (session.panel.gui_preset.value, session.panel.gains.gui["sigma"].value) == panel_before
    assert session.loop.scenario.name == "parallel-parking" and session.loop.frame().epoch == twin.loop.frame().epoch
    assert np.array_equal(session.loop.sim.trace().data, twin.loop.sim.trace().data)  # the same run, bit for bit


def test_a_good_upload_is_loaded_and_runs() -> None:
    session = session_of()
    session.loop.run_ticks(5)
    scn = load_scenario("switching").replace(name="my run", description="from home")
    scn = scn.replace(gains=scn.gains.replace(sigma=-0.25, k_d=2.5))
    client = FakeClient()
    loaded = folder(session).upload("my-run.json", scn.to_json().encode(), client)
    assert loaded == scn and client.notes == []
    frame = session.loop.run_ticks(20)
    assert session.loop.scenario == scn and frame.scenario == "my run" and frame.gains == scn.gains
    assert frame.t > 0 and frame.status in ("running", "converged")
    assert session.panel.gains.gui["sigma"].value == -0.25
    assert session.panel.gui_preset.value == "my run (running)"
    assert "Loaded **my run**" in folder(session).gui_info.content


# ---- the upload button through the GUI guard (a raw websocket client sends what a hostile page would) -----------
def test_the_guard_lets_files_reach_the_upload_button_only_and_refuses_a_large_one_at_its_start(app) -> None:
    from helpers import connect

    client, session = connect(app)
    with client:
        upload = session.takehome.gui_upload._impl.uuid
        sigma = session.panel.gains.gui["sigma"]
        good = load_scenario("free-oscillation").replace(name="uploaded").to_json().encode()
        client.send(
            {"type": "FileTransferStartUpload", "source_component_uuid": upload, "transfer_uuid": "big",
             "filename": "big.json", "mime_type": "application/json", "part_count": 3, "size_bytes": MAX_FILE_BYTES + 1}
        )  # fmt: skip
        wait_for(lambda: "1 MB are accepted" in session.takehome.gui_info.content, what="the refusal of a large file")
        # parts that name another input than the transfer started for go nowhere
        client.send(
            {"type": "FileTransferStartUpload", "source_component_uuid": upload, "transfer_uuid": "t1",
             "filename": "x.json", "mime_type": "application/json", "part_count": 1, "size_bytes": len(good)}
        )  # fmt: skip
        client.send(
            {"type": "FileTransferPart", "source_component_uuid": sigma._impl.uuid, "transfer_uuid": "t1",
             "part_index": 0, "content": good}
        )  # fmt: skip
        # more than declared: dropped
        client.send(
            {"type": "FileTransferStartUpload", "source_component_uuid": upload, "transfer_uuid": "t2",
             "filename": "x.json", "mime_type": "application/json", "part_count": 1, "size_bytes": 5}
        )  # fmt: skip
        client.send(
            {"type": "FileTransferPart", "source_component_uuid": upload, "transfer_uuid": "t2", "part_index": 0,
             "content": good}
        )  # fmt: skip
        # and a good one, sent as the browser sends it, is loaded
        client.send(
            {"type": "FileTransferStartUpload", "source_component_uuid": upload, "transfer_uuid": "t3",
             "filename": "good.json", "mime_type": "application/json", "part_count": 1, "size_bytes": len(good)}
        )  # fmt: skip
        client.send(
            {"type": "FileTransferPart", "source_component_uuid": upload, "transfer_uuid": "t3", "part_index": 0,
             "content": good}
        )  # fmt: skip
        wait_for(lambda: session.loop.scenario.name == "uploaded", what="the good upload to load")
        assert sigma.value == session.loop.sim.gains.sigma  # the part aimed at sigma never reached it
        assert session.takehome.gui_info.content.startswith("Loaded **uploaded**")


# ---- the HTML replay -------------------------------------------------------------------------------------------
def recording(html: bytes) -> dict[str, Any]:
    """The recording an as_html() file carries (window.__VISER_EMBED_DATA__: base64 of viser's zstd + msgpack)."""
    text = html.decode()
    start = text.index('window.__VISER_EMBED_DATA__="') + len('window.__VISER_EMBED_DATA__="')
    raw = base64.b64decode(text[start : text.index('"', start)])
    inner = zstandard.ZstdDecompressor().decompress(raw[8:], max_output_size=int.from_bytes(raw[:8], "little"))
    n = int.from_bytes(inner[:8], "little")
    return msgspec.msgpack.decode(inner[8 : 8 + n])


def run_trace(seconds: float, name: str = "parallel-parking") -> tuple[Trace, Any]:
    scn = load_scenario(name)
    sim = scn.simulator()
    sim.run_until(seconds)
    return sim.trace(), scn


def test_the_replay_holds_the_robot_moving_the_traces_and_plays_without_a_server() -> None:
    trace, scn = run_trace(8.0)
    html = replay_html(trace, scn.robot, (scn.goal.x, scn.goal.y, scn.goal.psi), "smr-viz replay: test")
    assert html.lower().startswith(b"<!doctype html>") and len(html) < MAX_REPLAY_BYTES
    assert b"ws://" not in html.split(b"__VISER_EMBED_DATA__")[1][:100]  # the data inline, right after the marker
    rec = recording(html)
    assert abs(rec["durationSeconds"] - (8.0 + 1.0)) < 0.05
    msgs = [m for _, m in rec["messages"]]
    names = {m.get("name") for m in msgs}
    for node in ("/robot", "/robot/body", "/robot/wheel_1", "/robot/wheel_2", "/goal", "/path",
                 "/charts/theta/trace", "/charts/u1/trace", "/charts/cursor", "/charts/theta/label"):  # fmt: skip
        assert node in names, node
    moves = [
        (t, m["position"]) for t, m in rec["messages"] if m["type"] == "SetPositionMessage" and m["name"] == "/robot"
    ]
    assert len(moves) >= 8.0 * REPLAY_FPS
    times = [t for t, _ in moves]
    assert times == sorted(times) and times[-1] - times[0] > 7.9
    x = trace["x"]
    assert abs(moves[-1][1][0] - float(x[-1])) < 1e-6 and abs(moves[0][1][0] - float(x[0])) < 1e-6
    labels = {m["props"]["text"] for m in msgs if m["type"] == "LabelMessage"}
    assert {"\u03b8 [rad]", "u1 [N m]", "smr-viz replay: test"} <= labels


def test_the_replay_is_bounded_to_the_last_minute_and_in_size() -> None:
    trace, scn = run_trace(75.0, "switching")
    html = replay_html(trace, scn.robot, (scn.goal.x, scn.goal.y, scn.goal.psi), "long")
    rec = recording(html)
    assert rec["durationSeconds"] <= MAX_REPLAY_SECONDS + 1.0 + 1e-6
    assert len(html) < MAX_REPLAY_BYTES
    print(f"a {MAX_REPLAY_SECONDS:g} s replay: {len(html) / 1e6:.2f} MB")


def test_a_replay_of_nothing_is_refused_in_words() -> None:
    scn = load_scenario("parallel-parking")
    with pytest.raises(ReplayError, match="nothing to replay"):
        replay_html(scn.simulator().trace(), scn.robot, (0.0, 0.0, 0.0), "x")


def test_building_a_replay_sends_nothing_to_a_live_server() -> None:
    import viser
    from helpers import free_port

    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        buffer = server._websock_server._broadcast_buffer
        before = dict(buffer.message_from_id)
        trace, scn = run_trace(2.0)
        replay_html(trace, scn.robot, (0.0, 0.0, 0.0), "x")
        assert dict(buffer.message_from_id) == before
    finally:
        server.stop()


def test_the_replay_button_sends_the_html_of_the_run() -> None:
    session = session_of()
    session.loop.post(SetSpeed(10.0))
    session.loop.run_ticks(20)
    client = FakeClient()
    content = clicked(session, lambda: folder(session).download_replay(client))
    assert client.files == [("parallel-parking-replay.html", content)]
    assert recording(content)["durationSeconds"] > 2.0
    assert folder(session).gui_replay.disabled is False


# ---- remembered per browser -----------------------------------------------------------------------------------
def test_settings_remembered_in_the_browser_are_offered_and_loaded_on_the_next_visit() -> None:
    session = session_of()
    session.loop.post(Change("gains", (("kappa", 7.5),)))
    session.loop.run_ticks(3)
    client = FakeClient()
    text = clicked(session, lambda: folder(session).remember(client))
    assert client.local_storage.items == {STORAGE_KEY: text}
    later = session_of("switching")  # the next visit: a new tab with the default scenario
    th = folder(later)
    assert th.gui_restore.visible is False
    offered = asyncio.run(th.offer_remembered(client))
    assert offered is not None and offered.gains.kappa == 7.5 and th.gui_restore.visible is True
    assert th.restore(client) == offered
    assert later.loop.run_ticks(2).gains.kappa == 7.5
    for junk in ("{", "[]", json.dumps({"name": "x", "gains": {"k_d": -1}}), ""):  # a stored entry is untrusted
        client.local_storage.items[STORAGE_KEY] = junk
        fresh = folder(session_of())
        assert asyncio.run(fresh.offer_remembered(client)) is None and fresh.gui_restore.visible is False
