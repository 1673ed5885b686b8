"""The server against strangers (smr_viz.app.guard): a page from another origin is refused, and a value a
websocket client sends is checked by the core, reverted when refused, and leaves no trace.

Each client here is a raw websocket client (tests/rawclient.py) that sends what a hostile page or
script would: foreign origins, values no widget produces, props that are not a value."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from helpers import ROOT, connect, free_port, load_server_module, wait_for
from rawclient import RawClient

from smr_viz.app.app import App, Session
from smr_viz.app.panel import current_preset

pytestmark = pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection:UserWarning")


NUMBERS: list[Any] = [
    float("nan"), float("inf"), float("-inf"), 1e308, -1e308, 5e-324, -5e-324, 0, 0.0, -1.0, -1e6, 100,
    2**63 - 1, -(2**63), 2**64 - 1, True, "abc", "1.0", "", [1.0], [], {"a": 1}, None,
]  # fmt: skip


CHOICES: list[Any] = ["evil", "", "/etc/passwd", "x" * 5000, 5, 1.5, None, True, ["full"], {"a": 1}, float("nan")]


SWITCHES: list[Any] = ["true", "no", "", 1, 0, 1.0, None, [True], {"a": 1}, float("nan")]


INTERNAL: list[dict[str, Any]] = [
    {"update_cb": 1},
    {"sync_cb": None},
    {"removed": True},
    {"is_button": True},
    {"disabled": True},
    {"min": -1e9, "max": 1e9},
    {"label": "evil"},
    {"uuid": "other"},
    {},
]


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
    import time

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

    with pytest.raises(SystemExit) as e:
        load_server_module().main(["--allow-origin", bad])
    assert e.value.code == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "--allow-origin" in line and "is not an origin" in line


class Control:
    """A control of the panel: its handle, the value in force on the server, a valid change in its group."""

    def __init__(self, name: str, handle: Any, in_force: Any, sibling: Any, sibling_in_force: Any, values: list[Any]):
        self.name, self.handle, self.in_force = name, handle, in_force
        self.sibling, self.sibling_in_force, self.sibling_values = sibling, sibling_in_force, values


def controls(session: Session) -> list[Control]:
    panel, loop, scene = session.panel, session.loop, session.scene
    out: list[Control] = []

    def nudged(v: float) -> list[float]:
        return [v, round(v * 0.99, 6) if v else 0.01]

    def group(prefix: str, handles: dict[str, Any], obj: Any) -> None:
        names = list(handles)
        for i, name in enumerate(names):
            sib = names[(i + 1) % len(names)]
            out.append(
                Control(
                    f"{prefix}.{name}", handles[name], lambda name=name: getattr(obj(), name),
                    handles[sib], lambda sib=sib: getattr(obj(), sib), nudged(getattr(obj(), sib)),
                )
            )  # fmt: skip

    group("gains", panel.gains.gui, lambda: loop.sim.gains)
    group("goal", panel.goal.gui, lambda: loop.sim.goal)
    group("initial", panel.initial.gui, lambda: loop.pending_initial or loop.sim.initial)
    group("robot", panel.robot.gui, lambda: loop.pending_robot or loop.sim.robot)
    cfg = lambda: loop.sim.config  # noqa: E731
    ctrl = (panel.gui_controller, lambda: cfg().controller, ["full", "balance"])
    sign = (panel.gui_sign, lambda: cfg().posture_sign, ["working", "printed"])
    for name, handle, in_force, (sib, sib_in_force, values) in (
        ("config.u_max", panel.gui_u_max, lambda: cfg().u_max, ctrl),
        ("config.controller", panel.gui_controller, lambda: cfg().controller, sign),
        ("config.posture_sign", panel.gui_sign, lambda: cfg().posture_sign, ctrl),
        ("config.bounded", panel.gui_bounded, lambda: cfg().u_max is not None, sign),
        ("config.aware", panel.gui_aware, lambda: cfg().saturation == "aware", ctrl),
        ("speed", panel.gui_speed, lambda: loop.frame().speed, (panel.gui_speed, lambda: loop.frame().speed, [1.0, 2.0])),
        ("push size", panel.gui_push_size, lambda: panel.gui_push_size.value, (panel.gui_push_size, lambda: panel.gui_push_size.value, [1.0, 1.5])),
        ("marker interval", panel.gui_marker_interval, lambda: loop.view_settings.marker_interval,
         (panel.gui_marker_interval, lambda: loop.view_settings.marker_interval, [1.0, 1.25])),
        ("view.ghosts", panel.gui_markers, lambda: loop.view_settings.markers, (panel.gui_trail, lambda: loop.view_settings.trail, [True, False])),
        ("view.trail", panel.gui_trail, lambda: loop.view_settings.trail, (panel.gui_markers, lambda: loop.view_settings.markers, [True, False])),
        ("view.show_tau", panel.gui_show_tau, lambda: loop.view_settings.show_tau, (panel.gui_trail, lambda: loop.view_settings.trail, [True, False])),
        ("window", panel.gui_window, lambda: f"{loop.view_settings.plot_window:g} s", (panel.gui_trail, lambda: loop.view_settings.trail, [True, False])),
        ("camera", panel.gui_camera, lambda: session.camera.mode, (panel.gui_trail, lambda: loop.view_settings.trail, [True, False])),
        ("view.gizmo", panel.gui_gizmo, lambda: bool(scene.goal_handle.visible), (panel.gui_trail, lambda: loop.view_settings.trail, [True, False])),
        ("scenario", panel.gui_preset, lambda: current_preset(loop.scenario.name), (panel.gui_speed, lambda: loop.frame().speed, [1.0, 2.0])),
    ):  # fmt: skip
        out.append(Control(name, handle, in_force, sib, sib_in_force, values))
    return out


def hostile_values(handle: Any) -> list[Any]:
    v = handle.value
    if isinstance(v, bool):
        return SWITCHES
    if isinstance(v, str):
        return CHOICES
    return NUMBERS


def refusals(client: RawClient, since: int) -> list[dict[str, Any]]:
    return [note for note in client.notes_since(since) if note["title"] == "Value not accepted"]


def same(shown: Any, held: Any) -> bool:
    """What a tab shows equals what the server holds (a number the tab sent as an int is that float)."""
    if isinstance(held, float) and isinstance(shown, int) and not isinstance(shown, bool):
        return float(shown) == held
    return shown == held


def uuid_of(handle: Any) -> str:
    return handle._impl.uuid


@pytest.fixture(scope="module")
def bounded_app() -> Iterator[App]:
    a = App("127.0.0.1", free_port(), "switching-saturated", cheap_lighting=True)  # inputs bounded: u_max in force
    a.start()
    yield a
    a.stop()


def test_a_hostile_value_for_any_control_is_refused_reverted_and_leaves_the_group_working(bounded_app: App) -> None:
    client, session = connect(bounded_app)
    turn: dict[str, int] = {}
    counts = {"sent": 0, "refused": 0, "accepted": 0}

    def follow_up(c: Control) -> None:
        """A valid change of the control's group after the hostile one: it must be applied."""
        i = turn[c.name] = turn.get(c.name, 0) + 1
        want = c.sibling_values[i % 2]
        client.set_value(uuid_of(c.sibling), want)
        wait_for(
            lambda: c.sibling_in_force() == want, timeout=10, what=f"{c.name}: the valid change after it", poll=0.005
        )

    def settled(c: Control, what: str) -> None:
        """The control shows the value in force, on the server and in the tab, and the robot is not in error."""
        wait_for(
            lambda: c.handle.value == c.in_force(), timeout=10, what=f"{c.name} {what}: GUI == in force", poll=0.005
        )
        wait_for(
            lambda: same(client.shown(uuid_of(c.handle)), c.handle.value),
            timeout=10,
            what=f"{c.name} {what}: tab",
            poll=0.005,
        )
        assert session.loop.frame().status != "error", session.loop.frame().message

    with client:
        for c in controls(session):
            uuid = uuid_of(c.handle)
            for raw in hostile_values(c.handle):
                before, n = c.in_force(), len(client.notifications)
                client.set_value(uuid, raw)
                settled(c, f"= {raw!r:.30}")  # processed: taken, or refused and the tab told the value in force
                follow_up(c)
                settled(c, f"= {raw!r:.30}, then a valid change")
                counts["sent"] += 1
                if c.in_force() == before and c.handle.value != raw:
                    counts["refused"] += 1
                    notes = wait_for(
                        lambda n=n: refusals(client, n), timeout=10, what=f"{c.name}: a notification", poll=0.005
                    )
                    switch = isinstance(c.handle.value, bool)
                    field = c.handle.label if switch else c.name.split(".")[-1]  # the core's field, or the control
                    assert any(field in note["body"] or field in note["title"] for note in notes), (c.name, notes)
                    assert all(len(note["body"]) <= 300 for note in notes)
                else:
                    counts["accepted"] += 1  # a value the core takes (e.g. sigma = -1e308): it is in force
            valid = c.handle.value
            for updates in INTERNAL:
                client.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": updates})
                follow_up(c)
                settled(c, f"after {updates}")
                counts["sent"] += 1
            # the control still works: a message with a valid value and an internal prop applies the value only
            client.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": valid, "update_cb": 1}})
            follow_up(c)
            assert isinstance(c.handle._impl.update_cb, list)  # the handle's internals are its own
            settled(c, "after value + update_cb")
    # what the loop was asked to apply were values the core had accepted: no error, nothing pending wrongly
    assert counts["refused"] > 20 * len(NUMBERS), counts
    assert session.loop.frame().status != "error"


def test_a_button_takes_only_a_click(bounded_app: App) -> None:
    client, session = connect(bounded_app)
    with client:
        loop, panel = session.loop, session.panel
        epoch, paused = loop.frame().epoch, loop.frame().paused
        for raw in (False, "yes", 1, 0, None, [True], {"a": 1}, float("nan")):
            n = len(client.notifications)
            for button in (panel.gui_pause, panel.gui_reset, panel.gui_step, panel.gui_push):
                client.set_value(uuid_of(button), raw)
            wait_for(lambda n=n: len(refusals(client, n)) >= 4, what=f"refusals of {raw!r}")
        assert loop.frame().epoch == epoch and loop.frame().paused == paused  # no reset, no pause
        client.set_value(uuid_of(panel.gui_reset), True)  # a real click still works
        wait_for(lambda: loop.frame().epoch != epoch, what="the reset")


def test_a_file_upload_aimed_at_a_control_does_not_reach_it(bounded_app: App) -> None:
    client, session = connect(bounded_app)
    with client:
        sigma = session.panel.gains.gui["sigma"]
        for part_count in (0, 1):
            client.send(
                {"type": "FileTransferStartUpload", "source_component_uuid": uuid_of(sigma), "transfer_uuid": f"t{part_count}",
                 "filename": "x.json", "mime_type": "application/json", "part_count": part_count, "size_bytes": 3}
            )  # fmt: skip
            if part_count:
                client.send(
                    {"type": "FileTransferPart", "source_component_uuid": uuid_of(sigma), "transfer_uuid": "t1",
                     "part_index": 0, "content": b"abc"}
                )  # fmt: skip
        client.set_value(uuid_of(session.panel.gains.gui["k_c"]), 7.0)
        wait_for(lambda: session.loop.sim.gains.k_c == 7.0, what="the valid change after the uploads")
        assert sigma.value == session.loop.sim.gains.sigma == -0.2
        assert session.loop.frame().status != "error"


# (a pose with strings or None where numbers go never gets here: viser's decoder casts them and closes that
# client's connection)
@pytest.mark.parametrize(
    "pose",
    [
        {"position": [float("nan"), 0.0, 0.0], "wxyz": [1.0, 0.0, 0.0, 0.0]},
        {"position": [1e308, 0.0, 0.0], "wxyz": [1.0, 0.0, 0.0, 0.0]},
        {"position": [0.0, -2e4, 0.0], "wxyz": [1.0, 0.0, 0.0, 0.0]},
        {"position": [1.0, 2.0], "wxyz": [1.0, 0.0, 0.0, 0.0]},
        {"position": [1.0, 2.0, 0.0], "wxyz": [0.0, 0.0, 0.0, 0.0]},
        {"position": [1.0, 2.0, 0.0], "wxyz": [float("inf"), 0.0, 0.0, 1.0]},
    ],
)
def test_a_goal_gizmo_pose_that_is_not_a_goal_is_refused_and_the_gizmo_put_back(
    bounded_app: App, pose: dict[str, Any]
) -> None:

    client, session = connect(bounded_app)
    with client:
        goal = session.loop.sim.goal
        name = session.scene.goal_handle.name
        owner = wait_for(lambda: client.owners.get(name), what="the gizmo's owner scope")
        n = len(client.notifications)
        client.send({"type": "TransformControlsUpdateMessage", "name": name, "owner": owner, **pose})
        (note,) = wait_for(lambda: refusals(client, n), what="the refusal")
        assert "goal" in note["body"]
        handle = session.scene.goal_handle
        wait_for(
            lambda: np.array_equal(np.asarray(handle.position, dtype=float), [goal.x, goal.y, 0.0]), what="the gizmo"
        )
        assert session.loop.sim.goal == goal and session.panel.read_goal() == goal
        client.set_value(uuid_of(session.panel.goal.gui["x"]), 1.5)  # the goal still takes a valid change
        wait_for(lambda: session.loop.sim.goal.x == 1.5, what="the typed goal")
        wait_for(lambda: tuple(np.round(handle.position, 6)) == (1.5, goal.y, 0.0), what="the gizmo to follow")
        client.send(
            {"type": "TransformControlsUpdateMessage", "name": name, "owner": owner, "position": [2.0, -1.0, 0.0],
             "wxyz": [1.0, 0.0, 0.0, 0.0]}
        )  # fmt: skip
        wait_for(lambda: (session.loop.sim.goal.x, session.loop.sim.goal.y) == (2.0, -1.0), what="a valid drag")
        assert session.loop.frame().status != "error"


def test_one_sweep_per_client_at_a_time(bounded_app: App, monkeypatch: pytest.MonkeyPatch) -> None:
    import threading

    import smr_viz.sweep

    running: list[int] = []
    peak = {"n": 0, "calls": 0}
    lock = threading.Lock()

    def slow_sweep(scn: Any, bounds: Any) -> list[Any]:
        with lock:
            running.append(1)
            peak["n"] = max(peak["n"], len(running))
            peak["calls"] += 1
        time.sleep(1.5)
        with lock:
            running.pop()
        return []

    monkeypatch.setattr(smr_viz.sweep, "saturation_sweep", slow_sweep)
    monkeypatch.setattr(smr_viz.sweep, "sweep_markdown", lambda rows: "swept")
    a, session_a = connect(bounded_app)
    b, session_b = connect(bounded_app)
    with a, b:
        n_a = len(a.notifications)
        for _ in range(12):
            a.set_value(uuid_of(session_a.panel.gui_sweep), True)
        b.set_value(uuid_of(session_b.panel.gui_sweep), True)  # another client's own sweep may run meanwhile
        wait_for(lambda: peak["calls"] == 2, what="both clients' sweeps to start")
        wait_for(lambda: len(refusals(a, n_a)) >= 11, what="11 refusals")
        assert all("sweep" in note["body"] for note in refusals(a, n_a))
        wait_for(lambda: session_a.panel.gui_sweep_table.content.endswith("swept"), what="the first sweep's table")
        assert peak == {"n": 2, "calls": 2}
        a.set_value(uuid_of(session_a.panel.gui_sweep), True)  # once it is done, a new one may start
        wait_for(lambda: peak["calls"] == 3, what="a sweep after the first")


def test_in_a_shared_session_a_refused_value_never_reaches_the_other_clients() -> None:
    app = App("127.0.0.1", free_port(), "parallel-parking", cheap_lighting=True, shared=True)
    app.start()
    try:
        session = app.shared_session
        assert session is not None
        a, b = RawClient(app.port), RawClient(app.port)
        with a, b:
            sigma, k_c = a.uuid("sigma (CL constant)"), b.uuid("k_c (CL gain)")
            seen: list[Any] = []
            b_take = b._take

            def spy(m: dict[str, Any]) -> None:  # every value b is told for sigma
                if m.get("type") == "GuiUpdateMessage" and m.get("uuid") == sigma and "value" in m.get("updates", {}):
                    seen.append(m["updates"]["value"])
                b_take(m)

            b._take = spy  # type: ignore[method-assign]
            a.set_value(sigma, float("nan"))
            wait_for(lambda: refusals(a, 0), what="the refusal")
            wait_for(lambda: a.shown(sigma) == -0.2, what="a's sigma reverted")
            b.set_value(k_c, 7.0)
            wait_for(lambda: session.loop.sim.gains.k_c == 7.0, what="b's change")
            wait_for(lambda: a.shown(k_c) == 7.0, what="a to see b's change")
            assert all(v == -0.2 for v in seen) and b.shown(sigma) == -0.2 and not refusals(b, 0)
            assert session.loop.sim.gains.sigma == -0.2 and session.panel.gains.gui["sigma"].value == -0.2
    finally:
        app.stop()


def test_a_check_that_fails_unexpectedly_still_refuses(bounded_app: App) -> None:
    client, session = connect(bounded_app)
    with client:
        k_d = session.panel.gains.gui["k_d"]
        guard = session.panel._guard
        assert guard is not None and guard.checked(k_d)

        def broken(raw: Any) -> float:
            return 1 / 0

        guard.check(k_d, broken)
        client.set_value(uuid_of(k_d), 0.5)
        (note,) = wait_for(lambda: refusals(client, 0), what="the refusal")
        assert "k_d" in note["body"] and k_d.value == session.loop.sim.gains.k_d == 0.8


def test_every_input_of_a_tab_takes_any_hostile_value_and_the_robot_keeps_running(bounded_app: App) -> None:
    """Beyond the parameter controls above: every input the tab has (the duel's, the timeline's, the lessons', the
    take-home folder's, the analyses', the sweep map's) gets every hostile value of its kind from a raw client. The
    server-side values stay of their kind and finite, the robot's loop never ends in an error, and the tab still
    steps its robot afterwards."""
    import math

    from smr_viz.app.loop import LoadScenario, SetPaused
    from smr_viz.app.timeline import BackToLive
    from smr_viz.scenarios import load_scenario

    client, session = connect(bounded_app)
    inputs = dict(session.panel._gui._gui_input_handle_from_uuid)
    fields = [h for h in inputs.values() if not h._impl.is_button]
    assert len(fields) >= 40, len(fields)  # the whole tab, not only the parameter folders
    kinds = {uuid_of(h): type(h.value) for h in fields}
    sent = 0
    with client:
        for handle in fields:
            for raw in hostile_values(handle):
                client.set_value(uuid_of(handle), raw)
                sent += 1
            wait_for(
                lambda: session.loop.frame().status != "error",
                timeout=10,
                what=f"{getattr(handle, 'label', uuid_of(handle))}: no error",
            )
        frames = session.count
        wait_for(lambda: session.count > frames + 10, timeout=30, what="the tab still drawn")
        for handle in fields:
            kind, value = kinds[uuid_of(handle)], handle.value
            assert type(value) is kind or (kind in (int, float) and type(value) in (int, float)), (handle, value)
            if isinstance(value, float):
                assert math.isfinite(value), (handle, value)
        assert session.loop.frame().status != "error", session.loop.frame().message
        frames = session.count  # the flood's commands applied (or refused past the mailbox's bound) first
        wait_for(lambda: session.count > frames + 30, timeout=30, what="30 more frames")
        # the values it accepted may well make a robot that falls at once (they are in range, not sensible):
        # the scenario loaded again runs
        session.loop.post(BackToLive())
        session.loop.post(LoadScenario(load_scenario("switching-saturated")))
        session.loop.post(SetPaused(False))
        t0 = session.loop.sim.t
        wait_for(lambda: session.loop.sim.t > t0 + 0.1, timeout=30, what="the robot to run again")
    print(f"\n{sent} hostile values over {len(fields)} inputs")
