"""The timeline (smr_viz.app.timeline, smr_viz.app.timeline_view): scrub, play back, back to live, branch, the ghost.

Headless: a SimLoop driven with run_ticks, and a Session on the stand-ins of tests/app_fakes.py (what the scene,
the charts and the Timeline folder were sent is read back from the fakes).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from app_fakes import Event, FakeGui, FakeScene

from smr_viz.app.app import Session
from smr_viz.app.frames import readout
from smr_viz.app.loop import Change, Kick, Reset, SetPaused, SetSpeed, SimLoop, Step
from smr_viz.app.timeline import (
    GHOST_COLUMNS,
    PLAY_RANGE,
    RECORD_WINDOW,
    BackToLive,
    Branch,
    ForgetGhost,
    HoldReplay,
    Play,
    Scrub,
    history_capacity,
)
from smr_viz.limits import TRACE_ROW_BYTES
from smr_viz.scenarios import load_scenario
from smr_viz.trace import TRACE_FIELDS

TICK = 1.0 / 60.0


def row_at(rows: np.ndarray, t: float) -> np.ndarray:
    """The last row at or before t (what a scrub shows and a branch restarts from)."""
    return rows[int(np.searchsorted(rows[:, 0], t + 1e-9, side="right")) - 1]


def running_loop(name: str = "parallel-parking", seconds: float = 3.0) -> SimLoop:
    loop = SimLoop(load_scenario(name))
    loop.post(SetSpeed(10.0))
    loop.run_ticks(max(1, round(seconds / (10.0 * 0.25))), wall_per_tick=0.25)  # 2.5 simulated s per tick
    return loop


def test_the_recording_holds_the_last_60_s_with_room_for_pushes() -> None:
    loop = running_loop("free-oscillation", 0.0)
    sim = loop.sim
    assert sim.history.capacity == history_capacity(sim.dt) >= RECORD_WINDOW / (10 * sim.dt) + 256
    assert history_capacity(0.001) * TRACE_ROW_BYTES < 900_000  # the memory stated: 852 kB per robot at dt = 1 ms
    for k in range(100):  # pushes record extra rows
        loop.post(Kick(0.001 * (-1) ** k))
        loop.run_ticks(1, wall_per_tick=0.25)
    loop.run_ticks(28, wall_per_tick=0.25)  # 70 s and more
    frame = loop.frame()
    tl = frame.timeline
    assert tl is not None and not tl.replaying
    rows = sim.history.rows()
    assert rows[-1, 0] - rows[0, 0] >= RECORD_WINDOW
    assert tl.end == rows[-1, 0] and tl.start == rows[0, 0] and tl.end - tl.start >= RECORD_WINDOW


def test_scrub_shows_the_recorded_pose_and_pauses_the_live_run() -> None:
    session = Session(FakeScene(), FakeGui(), load_scenario("parallel-parking"), lambda t, b: None)
    loop = session.loop
    loop.post(SetSpeed(10.0))
    loop.run_ticks(2, wall_per_tick=0.25)
    live_t, rows = loop.sim.t, loop.sim.history.rows()
    assert live_t > 4.0
    loop.post(Scrub(1.234))
    frame = loop.run_ticks(1, wall_per_tick=0.25)
    row = row_at(rows, 1.234)
    assert frame.status == "replay" and frame.paused
    assert frame.t == row[0] and np.array_equal(frame.state, row[1:9])  # bit for bit: the recorded state
    assert frame.timeline is not None and frame.timeline.replaying and frame.timeline.cursor == row[0]
    node = session.scene._nodes["robot"]
    assert tuple(node.position) == (row[1], row[2], loop.sim.robot.r)  # the scene shows the recorded pose
    body = session.scene._nodes["body"]
    assert tuple(body.wxyz) == pytest.approx((math.cos(row[5] / 2), 0.0, math.sin(row[5] / 2), 0.0), abs=1e-3)
    frame = loop.run_ticks(12, wall_per_tick=0.25)  # the live run waits
    assert loop.sim.t == live_t and frame.t == row[0]
    # an earlier instant, then one before the recording (its first row), one after it (the last)
    for t, want in ((0.5, row_at(rows, 0.5)), (-3.0, rows[0]), (1e6, rows[-1])):
        loop.post(Scrub(t))
        frame = loop.run_ticks(1)
        assert np.array_equal(frame.state, want[1:9]) and frame.t == want[0]
    # the Timeline folder shows the replay
    session.panel.show(frame)
    assert session.panel.timeline.gui_status.content.startswith("**replay** at t =")


def test_a_cursor_in_every_time_chart_at_the_instant_replayed() -> None:
    session = Session(FakeScene(), FakeGui(), load_scenario("parallel-parking"), lambda t, b: None)
    loop, plots = session.loop, session.panel.plots
    loop.post(SetSpeed(10.0))
    loop.run_ticks(4, wall_per_tick=0.25)
    assert all(len(plots._charts[name].data) == n for name, n in (("theta", 3), ("inputs", 5), ("lyapunov", 3)))
    rows = loop.sim.history.rows()
    for t in (7.0, 3.0):  # back in time: the charts are made again, with the cursor where it is now
        loop.post(Scrub(t))
        loop.run_ticks(6)
        row = row_at(rows, t)
        for name, base in (("theta", 3), ("inputs", 5), ("lyapunov", 3)):
            chart = plots._charts[name]
            data = chart.data
            assert len(data) == base + len(GHOST_COLUMNS[name]) + 1
            assert len(chart.series) == len(data)  # a series for every column
            cursor = data[-1]
            at = np.flatnonzero(np.isfinite(cursor))
            assert list(cursor[at]) == [0.0, 1.0] and list(data[0][at]) == [row[0], row[0]]
            # the live series pass through the recorded values at the cursor
            own = ("theta", "theta_dot") if name == "theta" else ("E_c", "F") if name == "lyapunov" else ("u1",)
            for k, c in enumerate(own, start=1):
                assert data[k][at[0]] == row[TRACE_FIELDS.index(c)]
            assert np.all(np.isnan(np.concatenate(data[base:-1])))  # no ghost yet
            assert np.all(np.diff(data[0]) >= 0)  # times still sorted (uPlot bisects them)
        want = readout(("theta", "theta_dot"), row[[TRACE_FIELDS.index("theta"), TRACE_FIELDS.index("theta_dot")]])
        assert plots.gui_theta_now.content == f"now: {want}"  # the values recorded at the instant
    loop.post(BackToLive())
    frame = loop.run_ticks(6)
    assert not frame.timeline.replaying and np.array_equal(frame.state, loop.sim.state)
    assert all(len(plots._charts[name].data) == n for name, n in (("theta", 3), ("inputs", 5), ("lyapunov", 3)))


def test_play_back_at_a_speed_stops_at_the_end_and_back_to_live_restores_the_run() -> None:
    loop = running_loop(seconds=5.0)
    live_t = loop.sim.t
    loop.post(Scrub(1.0))
    loop.post(Play(2.0))
    frame = loop.run_ticks(10, wall_per_tick=0.1)  # 1 s of wall time at 2x: 2 s of the recording
    assert frame.timeline.playing and frame.t == pytest.approx(3.0, abs=0.011)
    loop.post(HoldReplay())
    held = loop.run_ticks(5, wall_per_tick=0.1)
    assert not held.timeline.playing and held.t == frame.t
    loop.post(Play(4.0))
    frame = loop.run_ticks(40, wall_per_tick=0.1)
    assert not frame.timeline.playing and frame.t == loop.sim.history.last()[0]  # stopped at the end
    assert loop.sim.t == live_t
    loop.post(BackToLive())
    frame = loop.run_ticks(1, wall_per_tick=0.25)
    assert frame.status == "running" and loop.sim.t > live_t  # it was running before the replay: it runs
    # paused before the replay: paused after it
    loop.post(SetPaused(True))
    loop.run_ticks(1)
    t_paused = loop.sim.t
    loop.post(Scrub(2.0))
    loop.post(BackToLive())
    frame = loop.run_ticks(3, wall_per_tick=0.25)
    assert frame.paused and loop.sim.t == t_paused and np.array_equal(frame.state, loop.sim.state)


def test_the_transport_during_a_replay_steps_the_recording_resumes_live_and_refuses_a_push() -> None:
    loop = running_loop(seconds=5.0)
    rows = loop.sim.history.rows()
    live_t, live_x = loop.sim.t, loop.sim.state
    loop.post(Scrub(2.0))
    loop.post(Step(10))  # 10 ms of the recording
    frame = loop.run_ticks(1)
    assert frame.t == row_at(rows, 2.01)[0] and frame.t > 2.0
    loop.post(Kick(1.0))
    frame = loop.run_ticks(1)
    assert any(isinstance(c, Kick) for c in frame.refused)
    assert np.array_equal(loop.sim.state, live_x) and loop.sim.t == live_t  # the live run untouched
    loop.post(SetPaused(False))  # Resume: back to the live run, running
    frame = loop.run_ticks(1, wall_per_tick=0.25)
    assert not frame.timeline.replaying and not frame.paused and loop.sim.t > live_t


def _branch_run(loop: SimLoop, t: float, wall: float, ticks: int) -> np.ndarray:
    loop.post(Scrub(t))
    loop.post(Branch())
    loop.run_ticks(ticks, wall_per_tick=wall)
    rows = loop.sim.history.rows()
    return rows[rows[:, 0] > t]


def test_branch_restarts_from_the_recorded_row_and_two_branches_are_identical_bit_for_bit() -> None:
    loop = running_loop("switching", 6.0)
    old = loop.sim.history.rows()
    loop.post(Scrub(2.5))
    loop.post(Branch())
    frame = loop.run_ticks(1, wall_per_tick=0.0)  # applied at a step boundary, no step taken yet
    row = row_at(old, 2.5)
    assert loop.sim.t == row[0] and np.array_equal(loop.sim.state, row[1:9])  # the recorded state, to the bit
    assert not frame.timeline.replaying and frame.status == "running"
    ghost = frame.timeline.ghost
    assert ghost is not None and ghost.branched_at == row[0]
    assert np.array_equal(loop._timeline.ghost.rows, old[old[:, 0] >= row[0]])  # the old run from there on
    # unchanged settings: the branch repeats the recorded continuation
    loop.run_ticks(2, wall_per_tick=0.25)
    again = loop.sim.history.rows()
    n = min(len(again[again[:, 0] > row[0]]), len(old[old[:, 0] > row[0]]))
    assert n > 100 and np.array_equal(again[again[:, 0] > row[0]][:n], old[old[:, 0] > row[0]][:n])
    # new settings: two branches from one instant are the same run, bit for bit, however the ticks fell
    loop.post(Change("gains", (("k_d", 2.0),)))
    a = _branch_run(loop, 2.5, 0.25, 3)
    b = _branch_run(loop, 2.5, 0.013, 3 * round(0.25 / 0.013) + 8)
    n = min(len(a), len(b))
    assert n > 500 and a[:n].tobytes() == b[:n].tobytes()
    before = old[old[:, 0] > 2.5]
    assert not np.array_equal(a[: len(before)], before)  # and not the old run: k_d changed it
    assert loop.frame().timeline.branches == 3


def test_a_branch_from_before_a_fall_runs_again_and_keeps_the_fallen_run_as_the_ghost() -> None:
    scn = load_scenario("switching")
    loop = SimLoop(scn.replace(gains=scn.gains.replace(sigma=-1.5)))  # unstable: it falls (or diverges)
    loop.post(SetSpeed(10.0))
    frame = loop.run_ticks(20, wall_per_tick=0.25)
    assert loop.sim.stopped and frame.paused
    fell = loop.sim.t
    loop.post(Scrub(0.0))
    loop.post(Change("gains", (("sigma", scn.gains.sigma),)))
    loop.post(Branch())
    frame = loop.run_ticks(4, wall_per_tick=0.25)
    assert not loop.sim.stopped and not frame.paused and loop.sim.t > 5.0
    ghost = frame.timeline.ghost
    assert ghost is not None and loop._timeline.ghost.end == pytest.approx(fell, abs=0.011)


def test_the_ghost_in_the_charts_and_the_scene_and_forgetting_it() -> None:
    session = Session(FakeScene(), FakeGui(), load_scenario("switching"), lambda t, b: None)
    loop, plots = session.loop, session.panel.plots
    loop.post(SetSpeed(10.0))
    loop.run_ticks(3, wall_per_tick=0.25)
    old = loop.sim.history.rows()
    loop.post(Change("gains", (("k_d", 2.0),)))
    loop.post(Branch(2.0))
    loop.post(SetSpeed(1.0))
    frame = loop.run_ticks(12)
    data = plots._charts["theta"].data
    assert len(data) == 3 + 2 + 1 and len(plots._charts["theta"].series) == 6
    t = data[0]
    ghost_theta = data[3]
    seen = np.isfinite(ghost_theta)
    assert seen.any() and np.all(t[seen] >= 2.0 - 1e-9)  # the old run from the branch on
    for k in np.flatnonzero(seen):
        assert ghost_theta[k] == row_at(old, float(t[k]))[TRACE_FIELDS.index("theta")]
    assert np.all(np.isnan(data[-1]))  # live: no cursor
    # the scene: the old path and a translucent robot where the old run was at the frame's instant
    ghost = session.ghost
    assert ghost.trail.visible and ghost.robot.visible
    want = row_at(old, frame.t)
    assert tuple(ghost.robot.position) == pytest.approx((want[1], want[2], loop.sim.robot.r), abs=2e-4)
    session.panel.show(frame)
    assert "old run (orange) branched at t = 2.00 s" in session.panel.timeline.gui_status.content
    assert session.panel.timeline.gui_forget.visible
    loop.post(ForgetGhost())
    frame = loop.run_ticks(6)
    assert frame.timeline.ghost is None and not ghost.trail.visible and not ghost.robot.visible
    assert len(plots._charts["theta"].data) == 3 and len(plots._charts["theta"].series) == 3
    loop.post(Branch(1.0))
    loop.run_ticks(6)
    loop.post(Reset())
    frame = loop.run_ticks(1)
    assert frame.timeline.ghost is None and frame.timeline.branches == 2  # a new run drops the ghost


def test_refused_timeline_values_change_nothing() -> None:
    for bad in (math.nan, math.inf, "3", True, None):
        with pytest.raises(ValueError, match="time = .* is not allowed; it is a finite number of seconds"):
            Scrub(bad)  # type: ignore[arg-type]
    for bad in (math.nan, -math.inf, "3", False):
        with pytest.raises(ValueError, match="branch time = .* is not allowed"):
            Branch(bad)  # type: ignore[arg-type]
    for bad in (0.0, PLAY_RANGE[1] + 0.1, math.nan):
        with pytest.raises(ValueError, match="replay speed = .* is not allowed"):
            Play(bad)
    # a branch from before the recording (the oldest rows are gone after 70 s) is refused: nothing changes
    loop = running_loop("free-oscillation", 72.0)
    first = loop.sim.history.rows()[0, 0]
    assert first > 5.0
    t, x = loop.sim.t, loop.sim.state
    loop.post(SetPaused(True))
    loop.post(Branch(1.0))
    frame = loop.run_ticks(1)
    assert [type(c) for c in frame.refused] == [Branch]
    assert loop.sim.t == t and np.array_equal(loop.sim.state, x) and frame.timeline.ghost is None


def test_the_timeline_folder_posts_and_refuses_values_outside_the_recording() -> None:
    posted: list[Any] = []
    notes: list[str] = []
    from smr_viz.app.timeline_view import TimelinePanel

    panel = TimelinePanel(FakeGui(), posted.append, lambda client, why: notes.append(why))
    check = dict((id(h), c) for h, c in panel.checks())[id(panel.gui_time)]
    panel.gui_time.min, panel.gui_time.max = 0.0, 12.5
    assert check(3.25) == 3.25 and check(3) == 3.0
    for bad in (-1.0, 13.0, math.nan, "3", True, [1.0]):
        with pytest.raises(
            ValueError, match="time = .* is not allowed; choose an instant of the recording, 0 to 12.5 s"
        ):
            check(bad)
    panel.gui_time.value = 3.25
    for cb in panel.gui_time.callbacks:
        _run(cb(Event()))
    for cb in panel.gui_branch.callbacks:
        _run(cb(Event()))
    for cb in panel.gui_play.callbacks:
        _run(cb(Event()))
    assert posted == [Scrub(3.25), Branch(), Play(1.0)]


def _run(out: Any) -> None:
    import asyncio

    if hasattr(out, "__await__"):
        asyncio.run(out)


def test_a_hostile_time_or_replay_speed_from_a_tab_is_refused_and_put_back() -> None:
    """On a real server through the GUI guard: the value a raw websocket client sends for the time slider or the
    replay speed is refused unless it is an instant of the recording (a speed in PLAY_RANGE), the tab is sent the
    value in force again, and the run is not touched; a valid time starts the replay there."""
    from helpers import connect, free_port, wait_for

    from smr_viz.app.app import App

    app = App("127.0.0.1", free_port(), "parallel-parking", cheap_lighting=True)
    app.start()
    try:
        client, session = connect(app)
        with client:
            loop, panel = session.loop, session.panel.timeline
            wait_for(lambda: loop.sim.t > 2.0, what="two seconds of the run")
            for handle, name in ((panel.gui_time, "time"), (panel.gui_speed, "replay speed")):
                uuid = handle._impl.uuid
                for raw in (math.nan, math.inf, 1e308, -5.0, 1e4, "abc", True, None, [1.0], {"a": 1}):
                    n = len(client.notifications)
                    client.set_value(uuid, raw)
                    notes = wait_for(
                        lambda n=n: [m for m in client.notes_since(n) if m["title"] == "Value not accepted"],
                        what=f"{name} = {raw!r:.20}: refused",
                    )
                    assert any(name in m["body"] for m in notes), notes
                    wait_for(lambda uuid=uuid, handle=handle: client.shown(uuid) == handle.value, what="put back")
                    assert loop.frame().status not in ("replay", "error")
            client.set_value(panel.gui_time._impl.uuid, 1.0)
            frame = wait_for(lambda: (lambda f: f if f.status == "replay" else None)(loop.frame()), what="the replay")
            assert frame.t == pytest.approx(1.0, abs=0.011)
    finally:
        app.stop()
