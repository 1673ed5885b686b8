"""Pushing the robot with the mouse and the keyboard (smr_viz.app.push), on the stand-ins of tests/app_fakes.py."""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass
from typing import Any

import pytest
from app_fakes import Event, FakeGui, FakeScene

from smr_viz.app.app import Session
from smr_viz.app.loop import Kick, SetPaused, SetSpeed
from smr_viz.app.push import HOTKEYS, PUSH_GAIN, PUSH_LIMIT, drag_push
from smr_viz.app.timeline import Scrub
from smr_viz.scenarios import load_scenario


@dataclass
class Drag:
    """What viser passes to an on_drag callback (the fields the handler reads)."""

    phase: str
    start_position: Any
    end_position: Any
    client: Any = None
    client_id: int = 1


def test_drag_push_is_the_gain_times_the_drag_along_the_heading_within_the_bound() -> None:
    assert drag_push((0, 0, 0.3), (0.2, 0, 0.3), 0.0) == pytest.approx(PUSH_GAIN * 0.2)
    assert drag_push((1, 1, 0.3), (1.0, 1.3, 0.5), math.pi / 2) == pytest.approx(PUSH_GAIN * 0.3)
    assert drag_push((0, 0, 0.3), (0.0, 0.4, 0.3), 0.0) == 0.0  # sideways: along the axle, no pitch
    assert drag_push((0, 0, 0.3), (0.0, 0.0, 2.0), 0.0) == 0.0  # upwards: none either
    assert drag_push((0, 0, 0.3), (-0.1, 0, 0.3), 0.0) == pytest.approx(-PUSH_GAIN * 0.1)  # backwards
    assert drag_push((0, 0, 0), (5.0, 0, 0), 0.0) == PUSH_LIMIT  # bounded
    assert drag_push((0, 0, 0), (-5.0, 0, 0), math.pi * 2) == -PUSH_LIMIT
    for start, end in (((0, 0, math.nan), (1, 0, 0)), ((0, 0), (1, 0, 0)), ((0, 0, 0), "abc"), ((0, 0, 0), None)):
        with pytest.raises(ValueError, match="not three finite coordinates in metres"):
            drag_push(start, end, 0.0)  # type: ignore[arg-type]


def _paused_session(notes: list[tuple[str, str]] | None = None) -> Session:
    session = Session(FakeScene(), FakeGui(), load_scenario("parallel-parking"), lambda t, b: None)
    session.push._note = lambda client, why: (notes if notes is not None else []).append(("push", why))
    loop = session.loop
    loop.post(SetSpeed(10.0))
    loop.run_ticks(2, wall_per_tick=0.25)
    loop.post(SetPaused(True))
    loop.run_ticks(1)
    return session


def _drag(session: Session, *events: Drag) -> None:
    callbacks = session.scene.body_handle.drags
    assert len(callbacks) == 1
    for e in events:
        asyncio.run(callbacks[0](e))


def test_a_drag_of_the_body_changes_theta_dot_on_the_server_by_the_stated_amount() -> None:
    session = _paused_session()
    loop = session.loop
    psi = float(loop.sim.state[2])
    before = loop.sim.state
    grab = (float(before[0]), float(before[1]), 0.35)
    c, s = math.cos(psi), math.sin(psi)
    end = (grab[0] + 0.2 * c - 0.3 * s, grab[1] + 0.2 * s + 0.3 * c, 0.5)  # 0.2 m forwards, 0.3 m sideways, up
    _drag(session, Drag("start", grab, grab), Drag("update", grab, end))
    arrow = session.push.arrow
    assert arrow.visible and session.push.label.visible  # the arrow shows the push while dragging
    expected = drag_push(grab, end, psi)
    assert expected == pytest.approx(PUSH_GAIN * 0.2, rel=1e-12)  # only the part along the heading counts
    tip = arrow.points[0][1]
    assert math.hypot(tip[0] - grab[0], tip[1] - grab[1]) == pytest.approx(0.1 * expected, abs=1e-6)
    assert "rad/s" in session.push.label.text
    loop.run_ticks(1)
    assert float(loop.sim.state[7]) == float(before[7])  # nothing until the release
    _drag(session, Drag("end", grab, end))
    assert not arrow.visible
    loop.run_ticks(1)
    after = loop.sim.state
    assert float(after[7]) == float(before[7]) + expected  # theta_dot += the push, exactly
    assert (after[:7] == before[:7]).all() and loop.sim.pushes[-1] == (loop.sim.t, expected)
    # a long drag pushes at most PUSH_LIMIT
    far = (grab[0] + 10.0 * math.cos(psi), grab[1] + 10.0 * math.sin(psi), 0.35)
    _drag(session, Drag("start", grab, grab), Drag("end", grab, far))
    loop.run_ticks(1)
    assert float(loop.sim.state[7]) == float(after[7]) + PUSH_LIMIT


def test_a_drag_that_is_not_coordinates_is_refused_and_pushes_nothing() -> None:
    notes: list[tuple[str, str]] = []
    session = _paused_session(notes)
    loop = session.loop
    before = loop.sim.state
    _drag(
        session,
        Drag("start", (0.0, 0.0, 0.3), (0.0, 0.0, 0.3)),
        Drag("update", (0.0, 0.0, 0.3), (math.nan, 0.0, 0.3)),
        Drag("end", (0.0, 0.0, 0.3), ("1e999", 0.0, 0.3)),
        Drag("end", "x", (0.1, 0.0, 0.3)),
    )
    loop.run_ticks(1)
    assert (loop.sim.state == before).all() and not session.push.arrow.visible
    assert len(notes) == 2 and all("not three finite coordinates" in why for _, why in notes)


def test_a_push_during_a_replay_is_refused_by_the_loop() -> None:
    session = _paused_session()
    loop = session.loop
    x = loop.sim.state
    loop.post(Scrub(1.0))
    loop.run_ticks(1)
    _drag(session, Drag("start", (0.0, 0.0, 0.3), (0.0, 0.0, 0.3)), Drag("end", (0.0, 0.0, 0.3), (0.3, 0.0, 0.3)))
    frame = loop.run_ticks(1)
    assert any(isinstance(c, Kick) for c in frame.refused) and (loop.sim.state == x).all()
    assert any("branch from here or go back to live" in body for _, body in frame.events)


def test_the_drag_handler_follows_a_rebuilt_robot() -> None:
    session = _paused_session()
    old = session.scene.body_handle
    loop = session.loop
    robot = loop.sim.robot
    from smr_viz.app.loop import Change, Reset

    loop.post(Change("robot", (("r", robot.r * 1.2),)))
    loop.post(Reset())
    loop.run_ticks(1)
    new = session.scene.body_handle
    assert new is not old and old.removed and len(new.drags) == 1


def test_hotkeys_k_space_s_r_p_do_what_the_buttons_do() -> None:
    gui = FakeGui()
    session = Session(FakeScene(), gui, load_scenario("parallel-parking"), lambda t, b: None)
    commands = {h.kwargs["hotkey"]: h for method, h in gui.handles if method == "add_command"}
    assert list(commands) == [key for key, _label, _what in HOTKEYS] == ["K", "space", "S", "R", "P"]
    loop = session.loop
    loop.post(SetSpeed(10.0))
    loop.run_ticks(2, wall_per_tick=0.25)

    def press(key: str) -> None:
        for cb in commands[key].callbacks:
            asyncio.run(cb(Event()))
        loop.run_ticks(1)

    press("K")
    assert loop.frame().paused
    press("space")
    assert not loop.frame().paused
    press("space")
    assert loop.frame().paused
    t = loop.sim.t
    press("S")
    assert loop.sim.t == pytest.approx(t + 0.01) and loop.frame().paused
    before = float(loop.sim.state[7])
    session.panel.gui_push_size.value = 2.5
    press("P")
    assert float(loop.sim.state[7]) == before + 2.5
    press("K")
    assert not loop.frame().paused
    press("R")
    assert loop.sim.t < 0.3
    # a trigger the server made (no client) does nothing (the echo guard)
    for cb in commands["space"].callbacks:
        asyncio.run(cb(Event(client_id=None)))
    loop.run_ticks(1)
    assert not loop.frame().paused
