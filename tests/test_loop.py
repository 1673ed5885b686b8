"""The simulation loop of one robot (smr_viz.app.loop), driven headless: its mailbox, pacing, pauses, refusals, and the
analyses it keeps off the stepping thread."""

from __future__ import annotations

import time
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from app_fakes import FakeGui, FakeScene
from helpers import wait_for

from smr_viz.app import app as app_module
from smr_viz.app import loop as loop_module
from smr_viz.app.app import Session
from smr_viz.app.frames import (
    TRAIL_WINDOW,
)
from smr_viz.app.loop import (
    CATCH_UP,
    MAILBOX_SIZE,
    RTF_WINDOW,
    Change,
    Frame,
    Kick,
    LoadScenario,
    Reset,
    SetGains,
    SetInitial,
    SetPaused,
    SetRobot,
    SetSpeed,
    SimLoop,
    Step,
)
from smr_viz.params import RobotParams
from smr_viz.scenarios import load_scenario


# ---- the loop, driven synchronously -------------------------------------------------------------
def test_commands_take_effect_at_the_next_step_without_a_reset() -> None:
    scn = load_scenario("parallel-parking")
    loop = SimLoop(scn)
    loop.run_ticks(30)
    t = loop.sim.t
    assert t > 0.4
    loop.post(SetGains(scn.gains.replace(sigma=-0.5, kappa=3.0)))
    frame = loop.run_ticks(1)
    assert loop.sim.gains.sigma == -0.5 and loop.sim.gains.kappa == 3.0
    assert frame.t > t  # the run went on, nothing was reset
    assert frame.gains.sigma == -0.5


def test_pause_step_kick_and_reset() -> None:
    scn = load_scenario("parallel-parking")
    loop = SimLoop(scn)
    loop.run_ticks(10)
    loop.post(SetPaused(True))
    frame = loop.run_ticks(5)
    assert frame.status == "paused" and frame.paused
    t_paused = loop.sim.t
    loop.run_ticks(5)
    assert loop.sim.t == t_paused
    loop.post(Step(10))
    loop.run_ticks(1)
    assert loop.sim.steps == round(t_paused / loop.sim.dt) + 10
    before = loop.sim.state[7]
    loop.post(Kick(1.5))
    loop.run_ticks(1)
    assert loop.sim.state[7] == pytest.approx(before + 1.5, abs=1e-12)
    loop.post(Reset())
    frame = loop.run_ticks(1)
    assert frame.t == 0.0
    np.testing.assert_array_equal(loop.sim.state, scn.initial.to_array())


def test_robot_and_initial_conditions_wait_for_reset() -> None:
    scn = load_scenario("parallel-parking")
    loop = SimLoop(scn)
    loop.run_ticks(3)
    heavier = scn.robot.replace(m_b=20.0)
    loop.post(SetRobot(heavier))
    loop.post(SetInitial(scn.initial.replace(theta=0.1)))
    frame = loop.run_ticks(1)
    assert loop.sim.robot == scn.robot
    assert frame.pending == ("robot parameters", "initial conditions")
    loop.post(Reset())
    frame = loop.run_ticks(1)
    assert loop.sim.robot == heavier and loop.sim.initial.theta == 0.1 and frame.pending == ()
    assert loop.sim.state[4] == pytest.approx(0.1, abs=0.01)


def test_a_fall_pauses_with_a_message_and_reset_recovers() -> None:
    scn = load_scenario("parallel-parking")
    loop = SimLoop(scn)
    loop.post(SetInitial(scn.initial.replace(theta=0.6)))
    loop.post(Reset())
    loop.post(SetGains(scn.gains.replace(sigma=-5.0)))
    events: list[tuple[str, str]] = []
    for _ in range(600):
        frame = loop.run_ticks(1)
        events += frame.events
        if frame.status == "fallen":
            break
    assert frame.status == "fallen" and frame.paused
    assert events and events[0][0] == "The body fell" and "theta" in events[0][1]
    frame = wait_for(lambda: (f := loop.run_ticks(1)).stable_status == "ready" and f, what="the stability readout")
    assert frame.stable is not None and not frame.sigma_stable
    loop.post(SetGains(scn.gains))
    loop.post(Reset())
    frame = loop.run_ticks(3)
    assert frame.status == "running" and not frame.paused and 0 < frame.t < 0.2


def test_an_exception_in_the_view_pauses_and_reports() -> None:
    calls = {"n": 0}

    def render(frame: Frame) -> None:
        calls["n"] += 1
        if calls["n"] == 3:
            raise RuntimeError("view broke")

    loop = SimLoop(load_scenario("parallel-parking"), render=render)
    frame = loop.run_ticks(6)
    assert frame.status == "error" and frame.paused
    assert "view broke" in frame.message
    loop.post(Reset())
    frame = loop.run_ticks(2)
    assert frame.status == "running"


def test_loading_a_scenario_starts_it() -> None:
    loop = SimLoop(load_scenario("parallel-parking"))
    loop.run_ticks(5)
    tilted = load_scenario("attitude-tilted")
    loop.post(LoadScenario(tilted))
    frame = loop.run_ticks(1)
    assert frame.scenario == "attitude-tilted" and frame.t < 0.05
    assert loop.sim.initial == tilted.initial and loop.sim.gains == tilted.gains


def test_the_frames_trace_is_the_last_trail_window_of_the_history() -> None:

    loop = SimLoop(load_scenario("parallel-parking"))
    for ticks in (1, 30, 600, 1500, 2100):
        loop.run_ticks(ticks)
        if ticks == 600:
            loop.post(Kick(2.0))  # a row recorded at the push's instant, at the same t as the last one
        sim = loop.sim
        rows = sim.history.rows()
        window = rows[rows[:, 0] >= sim.t - TRAIL_WINDOW]  # the plain boolean-mask cut
        np.testing.assert_array_equal(sim.trace(since_t=sim.t - TRAIL_WINDOW).data, window)
        for _ in range(60):  # on to the next frame that carries a trace (plots at 10 Hz of 60)
            frame = loop.run_ticks(1)
            if frame.trace is not None:
                break
        assert frame.trace is not None
        rows = loop.sim.history.rows()
        np.testing.assert_array_equal(frame.trace.data, rows[rows[:, 0] >= loop.sim.t - TRAIL_WINDOW])


# ---- what the loop does with a value it cannot use ------------------------------------------------------
def test_a_command_the_simulator_refuses_keeps_the_values_in_force_without_an_error(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The simulator's setters store, then pack; a value the dataclass took but packing refuses (today e.g.
    sigma = 5e-324: LinAlgError) must not leave the robot in "error" nor half-set."""
    from smr_viz.app.app import Session
    from smr_viz.simulator import Simulator

    real = Simulator.set_gains

    def picky(self: Simulator, gains: Any) -> None:
        real(self, gains)
        if gains.k_c == 7.0:
            raise ArithmeticError("k_c = 7 cannot be packed")

    monkeypatch.setattr(Simulator, "set_gains", picky)
    scn = load_scenario("parallel-parking")
    notes: list[tuple[str, str]] = []
    session = Session(FakeScene(), FakeGui(), scn, lambda t, b: notes.append((t, b)))
    loop, panel = session.loop, session.panel
    loop.run_ticks(5)
    params = loop.sim.params
    panel.gains.gui["k_c"].value = 7.0  # the control took it (the core's Gains accepts k_c = 7)
    loop.post(SetGains(scn.gains.replace(k_c=7.0)))
    frame = loop.run_ticks(1)
    assert frame.status == "running" and loop.sim.gains == scn.gains
    np.testing.assert_array_equal(loop.sim.params[:20], params[:20])  # packed as before
    assert notes and notes[-1][0] == "Value not accepted" and "k_c = 7 cannot be packed" in notes[-1][1]
    assert panel.gains.gui["k_c"].value == 10.0  # the control shows the value in force again
    loop.post(Change("gains", (("k_d", 0.5),)))  # another field of the group still changes
    loop.run_ticks(1)
    assert loop.sim.gains == scn.gains.replace(k_d=0.5)


def test_a_change_applies_to_the_values_in_force_and_a_refused_one_changes_nothing() -> None:
    scn = load_scenario("parallel-parking")
    loop = SimLoop(scn)
    loop.post(Change("gains", (("sigma", float("nan")),)))
    loop.post(Change("gains", (("k_c", 7.0),)))
    loop.post(Change("goal", (("x", 1e308),)))
    loop.post(Change("robot", (("m_b", 20.0),)))
    frame = loop.run_ticks(1)
    assert frame.status == "running"
    assert loop.sim.gains == scn.gains.replace(k_c=7.0) and loop.sim.goal == scn.goal
    assert loop.pending_robot == scn.robot.replace(m_b=20.0) and frame.next_robot == loop.pending_robot
    assert [type(c).__name__ for c in frame.refused] == ["Change", "Change"]
    assert [t for t, _ in frame.events] == ["Value not accepted"] * 2
    assert "sigma = nan" in frame.events[0][1] and "goal.x" in frame.events[1][1]


class _Clock:
    """Stands in for the time module in smr_viz.app.loop: a wall clock that moves only when told."""

    def __init__(self) -> None:
        self.now = 1000.0

    def perf_counter(self) -> float:
        return self.now


def _iterate_at(loop: SimLoop, clock: _Clock, walls: list[float]) -> list[tuple[float, float]]:
    """Run one iteration of ``loop`` after each wall time in ``walls`` (as the stepping thread would, late or on time);
    returns (wall clock, simulated time) after each."""
    loop._last = loop._next_tick = clock.now  # what start() sets, without joining the shared stepping thread
    seen = []
    for w in walls:
        clock.now += w
        loop._iterate()
        seen.append((clock.now, loop.sim.t))
    return seen


def test_the_real_time_factor_shown_is_the_simulated_time_achieved_over_the_wall_time(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """On a loaded machine the stepping thread runs late: here every other iteration comes 600 ms after the one
    before (it makes up only for a bounded part of that), the others 1 ms after. The factor shown must be the
    simulated time over the wall time of the last second, not the mean of the per-iteration ratios (about 1 and
    0.1 here: the old moving average showed 0.47 where the robot achieved 0.11)."""
    import smr_viz.app.loop as loop_module

    clock = _Clock()
    monkeypatch.setattr(loop_module, "time", clock)
    loop = SimLoop(load_scenario("parallel-parking"))
    seen = _iterate_at(loop, clock, [0.001, 0.6] * 10)
    frame = loop.frame()
    (w0, t0), (w1, t1) = next(p for p in seen if p[0] >= seen[-1][0] - RTF_WINDOW), seen[-1]
    achieved = (t1 - t0) / (w1 - w0)
    ratios = [(b[1] - a[1]) / (b[0] - a[0]) for a, b in zip(seen[-5:], seen[-4:], strict=False)]
    assert achieved < 0.6 and sum(ratios) / len(ratios) > achieved + 0.2  # the two measures differ here
    assert frame.rtf == pytest.approx(achieved, rel=0.03)
    assert frame.rtf == pytest.approx((t1 - seen[0][1]) / (w1 - seen[0][0]), rel=0.03)  # the same over the whole run
    # on time again: the factor comes back to 1 within a window; paused it is 0, and it starts afresh after
    _iterate_at(loop, clock, [1 / 60] * 70)
    assert loop.frame().rtf == pytest.approx(1.0, abs=0.02)
    loop.post(SetPaused(True))
    assert _iterate_at(loop, clock, [1 / 60]) and loop.frame().rtf == 0.0
    loop.post(SetPaused(False))
    _iterate_at(loop, clock, [1 / 60] * 3)
    assert loop.frame().rtf == pytest.approx(1.0, abs=0.02)


def test_the_mailbox_is_bounded_and_the_commands_that_do_not_fit_are_refused() -> None:
    """A client posting faster than its robot applies commands (a flood, or a loop starved of CPU) cannot make the
    mailbox grow without bound: at most MAILBOX_SIZE wait, the rest are refused at the next step boundary (the views
    show the values in force again) with one notice per flood, and the loop takes commands again afterwards."""
    loop = SimLoop(load_scenario("parallel-parking"))
    speeds = [round(0.1 + 0.01 * i, 2) for i in range(MAILBOX_SIZE + 40)]
    for v in speeds:
        loop.post(SetSpeed(v))
    frame = loop.run_ticks(1)
    assert frame.speed == speeds[MAILBOX_SIZE - 1]  # the ones that fit, in order
    assert list(frame.refused) == [SetSpeed(v) for v in speeds[MAILBOX_SIZE:]]
    assert [t for t, _ in frame.events] == ["Too many commands"]
    assert "40 commands came while 256 were waiting" in frame.events[0][1]
    for v in speeds:  # the flood goes on: refused again, noticed once
        loop.post(SetSpeed(v))
    frame = loop.run_ticks(1)
    assert len(frame.refused) == 40 and not frame.events
    loop.post(SetSpeed(2.0))
    frame = loop.run_ticks(1)
    assert frame.speed == 2.0 and not frame.refused and not frame.events


def test_a_drain_applies_only_the_commands_there_when_it_began(monkeypatch: pytest.MonkeyPatch) -> None:
    """Commands that keep coming while the loop applies them (each one applied posts the next, as a client faster
    than its robot would) wait for the next iteration: the old drain took commands until none was left, so one
    robot's iteration, and with it the shared stepping thread, never ended (capped here at 500 commands)."""
    loop = SimLoop(load_scenario("parallel-parking"))
    applied: list[int] = []
    real_apply = loop._apply

    def apply_and_post(cmd: Any) -> None:
        real_apply(cmd)
        applied.append(1)
        if len(applied) < 500:
            loop.post(Kick(0.0))

    monkeypatch.setattr(loop, "_apply", apply_and_post)
    loop.post(Kick(0.0))
    loop.run_ticks(1)
    assert len(applied) == 1
    loop.run_ticks(3)
    assert len(applied) == 4


@pytest.mark.parametrize("speed", [float("nan"), float("inf"), 0.0, 100.0, -1.0, "2", None, True, 2**64])
def test_a_speed_outside_its_range_is_refused_when_made(speed: Any) -> None:

    with pytest.raises(ValueError, match=r"speed = .* is not allowed; choose a factor in \[0.1, 10\]"):
        SetSpeed(speed)


@pytest.mark.parametrize("push", [float("nan"), float("inf"), -float("inf"), "1", None, True])
def test_a_push_that_is_not_a_number_is_refused_when_made(push: Any) -> None:
    with pytest.raises(ValueError, match="the push is a finite number of rad/s"):
        Kick(push)


def test_the_stability_readout_is_computed_off_the_loop_and_a_newer_request_supersedes(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import threading

    import smr_viz.app.loop as loop_module
    from smr_viz.app.app import Session

    real = loop_module.stable_sigma_interval
    release = threading.Event()
    asked: list[float] = []

    def blocked(robot: RobotParams, gains: Any) -> Any:
        asked.append(gains.sigma)
        release.wait(20)
        return real(robot, gains)

    monkeypatch.setattr(loop_module, "stable_sigma_interval", blocked)
    scn = load_scenario("parallel-parking")
    scn = scn.replace(gains=scn.gains.replace(k_b=13.375))  # gains no other test has had analysed
    session = Session(FakeScene(), FakeGui(), scn, lambda t, b: None)
    loop = session.loop
    frame = loop.run_ticks(6)  # the first request is being computed (blocked): the loop runs on
    assert frame.t > 0 and frame.stable_status == "computing" and not frame.sigma_stable
    assert "computing" in session.panel.gui_sigma_info.content and not session.panel.gui_warning.content.strip()
    wait_for(lambda: asked == [-0.2], what="the worker to take the first request")
    for sigma in (-0.3, -0.4, -0.5):  # a drag: each frame asks for the newest sigma only
        loop.post(Change("gains", (("sigma", sigma),)))
        loop.run_ticks(1)
    release.set()
    frame = wait_for(lambda: (f := loop.run_ticks(1)).stable_status == "ready" and f, what="the readout")
    assert frame.gains.sigma == -0.5 and frame.stable == real(scn.robot, frame.gains)
    assert asked == [-0.2, -0.5]  # -0.3 and -0.4 were superseded before the worker got to them
    loop.run_ticks(6)
    assert "computing" not in session.panel.gui_sigma_info.content


def test_a_client_dragging_sigma_does_not_slow_another_clients_robot(monkeypatch: pytest.MonkeyPatch) -> None:
    """Two robots on the shared stepping thread, drawn through the app's views; one gets a new sigma every
    50 ms for 4 s. The stability analysis must never run in the stepping thread, and the other robot keeps
    its real-time factor (>= 0.9, or within 0.05 of the same window without the drag on a machine too
    loaded to reach 0.9 at all). The analysis is made ~5x slower, as on a busy machine (1-3 s there)."""
    import threading

    import smr_viz.app.loop as loop_module
    from smr_viz.app.loop import Change

    real = loop_module.stable_sigma_interval
    threads: list[str] = []

    def busy_analysis(robot: Any, gains: Any) -> Any:
        threads.append(threading.current_thread().name)
        for _ in range(4):
            real(robot, gains)
        return real(robot, gains)

    monkeypatch.setattr(loop_module, "stable_sigma_interval", busy_analysis)
    scn = load_scenario("parallel-parking")
    dragged, other = (Session(FakeScene(), FakeGui(), scn, lambda t, b: None) for _ in range(2))
    for s in (dragged, other):
        s.start()
    try:
        wait_for(lambda: other.loop.frame().stable_status == "ready", what="the first stability readout")

        def window(drag: bool, seconds: float = 4.0) -> float:
            t0, w0 = other.loop.sim.t, time.perf_counter()
            i = 0
            while time.perf_counter() - w0 < seconds:
                if drag:
                    sigma = -0.2 - 0.3 * (i % 40) / 40 - 1e-6 * i  # a new value each time, never cached
                    dragged.loop.post(Change("gains", (("sigma", sigma),)))
                    i += 1
                time.sleep(0.05)
            return (other.loop.sim.t - t0) / (time.perf_counter() - w0)

        calm = window(drag=False)
        busy = window(drag=True)
        shown = dragged.panel.gui_sigma_info.content
    finally:
        for s in (dragged, other):
            s.close()
    assert "sim-loops" not in threads and len(threads) >= 5, threads  # analyses ran, never in the stepping thread
    assert busy >= min(0.9, calm - 0.05), f"real-time factor {busy:.2f} while the other drags sigma, {calm:.2f} without"
    assert "stable for these gains" in shown
    print(f"real-time factor of the other robot: {calm:.3f} without the drag, {busy:.3f} with it")


# ---- a busy machine ---------------------------------------------------------------------------------
class _Clock:
    """A wall clock for the loop that moves only when told (the loop module's ``time``)."""

    def __init__(self) -> None:
        self.now = 1000.0

    def perf_counter(self) -> float:
        return self.now


def test_a_busy_machine_slows_the_robots_only_below_a_few_frames_per_second_and_shows_the_rate_achieved(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    clock = _Clock()
    monkeypatch.setattr(loop_module, "time", clock)
    loop = SimLoop(load_scenario("switching"))
    loop._last = clock.now
    dt = loop.sim.dt

    def frames(n: int, wall: float) -> tuple[float, float]:
        """n iterations ``wall`` s apart (the stepping thread iterated at 1 / wall frames per second):
        (simulated seconds per wall second achieved, the real-time factor the last frame shows)."""
        t0 = loop.sim.t
        for _ in range(n):
            clock.now += wall
            loop._iterate()
        return (loop.sim.t - t0) / (n * wall), loop.frame().rtf

    achieved, shown = frames(10, 0.2)  # 5 frames per second: the robot keeps real time
    assert achieved == pytest.approx(1.0, abs=2 * dt / 2.0)
    assert shown == pytest.approx(achieved, abs=0.01)
    # stalls of 2 s: each frame makes up for CATCH_UP s at most, the run slows down instead of jumping ahead
    # (or queueing the backlog for later frames), and the status line says so
    achieved, shown = frames(40, 2.0)
    assert achieved == pytest.approx(CATCH_UP / 2.0, abs=2 * dt / 2.0)
    assert shown == pytest.approx(achieved, abs=0.02)  # the shown factor settles on the achieved one
    # the machine is free again: real time, no burst to catch up; the shown factor is the achieved one over the
    # last RTF_WINDOW s of wall time, so it reads 1.0 once that window holds only the free frames
    achieved, shown = frames(round(1.5 * RTF_WINDOW * 60), 1 / 60)
    assert achieved == pytest.approx(1.0, abs=2 * dt / (1.5 * RTF_WINDOW))
    assert shown == pytest.approx(1.0, abs=0.02)


def test_at_a_few_frames_per_second_the_status_line_is_still_refreshed_a_few_times_a_second(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    session = Session(FakeScene(), FakeGui(), load_scenario("switching"), lambda t, b: None)
    shown: list[float] = []
    monkeypatch.setattr(session.panel, "show", lambda frame: shown.append(frame.t))
    clock = SimpleNamespace(now=0.0)
    monkeypatch.setattr(app_module, "time", SimpleNamespace(monotonic=lambda: clock.now))

    def frames(n: int, wall: float) -> int:
        before = len(shown)
        for _ in range(n):
            clock.now += wall
            session.loop.run_ticks(1, wall_per_tick=wall)
        return len(shown) - before

    assert frames(60, 1 / 60) == 10  # 60 frames per second: every 6th frame, 10 a second
    assert frames(12, 0.3) == 12  # 3.3 frames per second: every frame (every 6th would be 0.56 a second)
    # 10 frames per second: every 3rd frame, no two refreshes more than 0.25 s and a frame apart (every 6th: 0.6 s)
    assert frames(20, 0.1) == 7
    session.close()


def test_after_a_reset_with_a_new_torque_bound_the_inputs_plot_holds_no_sample_beyond_it() -> None:
    """A run's first inputs are large (|u1| near 19 N m at t = 0 for parallel parking); after u_max = 5 and a
    Reset, every sample the inputs chart is sent, its first included, is within the bound (the issue saw a stale
    unbounded sample at t = 0 stay on the plot)."""
    scn = load_scenario("parallel-parking")
    loop = SimLoop(scn)
    seen: list[np.ndarray] = []
    for _ in range(30):
        frame = loop.run_ticks(1)
        if frame.views is not None and frame.views.charts is not None and "inputs" in frame.views.charts:
            seen.append(np.asarray(frame.views.charts["inputs"][1]))
    assert seen and max(float(np.nanmax(np.abs(u))) for u in seen) > 10.0  # unbounded: a large first input
    loop.post(Change("config", (("u_max", 5.0),)))
    loop.post(Reset())
    seen.clear()
    for _ in range(30):
        frame = loop.run_ticks(1)
        if frame.views is not None and frame.views.charts is not None and "inputs" in frame.views.charts:
            seen.append(np.asarray(frame.views.charts["inputs"][1]))
    assert loop.sim.config.u_max == 5.0 and loop.sim.t < 1.0
    assert seen and max(float(np.nanmax(np.abs(u))) for u in seen) <= 5.0 + 1e-9
