"""Headless tests of the live app: the simulation loop and its mailbox, the server's start/stop, server.py's flags."""

from __future__ import annotations

import importlib.util
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import free_port, wait_for

from smr_viz.app.app import App
from smr_viz.app.loop import (
    Change,
    Frame,
    Kick,
    LoadScenario,
    Reset,
    SetGains,
    SetInitial,
    SetPaused,
    SetRobot,
    SimLoop,
    Step,
)
from smr_viz.app.scene import quat_mul, quat_pitch, quat_yaw, wheel_angles
from smr_viz.params import RobotParams
from smr_viz.scenarios import load_scenario

ROOT = Path(__file__).resolve().parent.parent


def port_is_free(port: int) -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
        return True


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


# ---- the scene's kinematics -------------------------------------------------------------------------
def test_wheel_angles_follow_lemma_1() -> None:
    robot = RobotParams()
    # straight rolling: both wheels turn with varphi
    assert wheel_angles(1.0, 0.0, robot) == (1.0, 1.0)
    # turning on the spot: equal and opposite, psi_dot = (r / l)(phi1_dot - phi2_dot) (eq. 2)
    phi1, phi2 = wheel_angles(0.0, 0.3, robot)
    assert phi1 == -phi2
    assert robot.r / robot.l * (phi1 - phi2) == pytest.approx(0.3)


def test_pose_quaternions_tilt_the_body_forward() -> None:
    def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
        qv = np.concatenate([[0.0], v])
        conj = q * np.array([1, -1, -1, -1])
        return quat_mul(quat_mul(q, qv), conj)[1:]

    # R_b = R_z(psi) R_y(theta): the CoM direction R_b e3 leans towards the heading for theta > 0
    q = quat_mul(quat_yaw(math.pi / 2), quat_pitch(0.3))
    np.testing.assert_allclose(rotate(q, np.array([0.0, 0.0, 1.0])), [0.0, math.sin(0.3), math.cos(0.3)], atol=1e-12)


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


def _server(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, str(ROOT / "server.py"), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )


def _load_server_module():
    spec = importlib.util.spec_from_file_location("smr_viz_server_script", ROOT / "server.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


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
    server = _load_server_module()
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
    proc = _server("--port", str(port), "--cheap-lighting")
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


class _FakeNode:
    def __init__(self, log: list[str], name: str) -> None:
        self._log, self.name, self.removed = log, name, False

    def remove(self) -> None:
        self.removed = True
        self._log.append(f"remove {self.name}")

    def on_update(self, fn):
        return fn


class _FakeScene:
    """Records the scene calls of RobotScene (viser's scene API, without a server)."""

    def __init__(self) -> None:
        self.log: list[str] = []
        self.nodes: dict[str, _FakeNode] = {}

    def __getattr__(self, method: str):
        def add(name: str, *args: object, **kwargs: object) -> _FakeNode:
            self.log.append(f"{method} {name}")
            node = self.nodes[name] = _FakeNode(self.log, name)
            return node

        return add


def test_the_scene_poses_the_robot_and_rebuilds_it_for_new_parameters() -> None:
    scn = load_scenario("parallel-parking")
    fake = _FakeScene()
    from smr_viz.app.scene import RobotScene

    scene = RobotScene(fake, scn.robot)
    goal = scene.goal_handle
    loop = SimLoop(scn, render=scene.update)
    frame = loop.run_ticks(90)
    robot_node = fake.nodes["/robot"]
    assert robot_node.position[:2] == pytest.approx(tuple(frame.state[:2]))  # type: ignore[attr-defined]
    assert robot_node.wxyz == pytest.approx(tuple(quat_yaw(frame.state[2])))  # type: ignore[attr-defined]
    ghosts = fake.nodes["/ghosts"]
    shown = ghosts.batched_scales > 0  # type: ignore[attr-defined]
    assert shown.sum() >= 1  # a robot-like marker after the first second
    np.testing.assert_allclose(ghosts.batched_positions[shown][0, :2], scn.initial.to_array()[:2], atol=1e-6)  # type: ignore[attr-defined]
    loop.post(Reset())
    loop.post(SetPaused(True))
    loop.run_ticks(12)
    assert not (ghosts.batched_scales > 0).any()  # type: ignore[attr-defined]  # the old run's markers go with it
    loop.post(SetPaused(False))
    loop.post(SetRobot(scn.robot.replace(r=0.3, ell=0.4)))
    loop.post(Reset())
    loop.run_ticks(2)
    assert robot_node.removed and fake.nodes["/robot"] is not robot_node  # rebuilt at the new size
    assert fake.nodes["/robot"].position[2] == pytest.approx(0.3)  # type: ignore[attr-defined]
    assert scene.goal_handle is goal and not goal.removed  # the gizmo (and its drag callback) survives


class _FakeHandle:
    """A GUI handle: holds the attributes the panel sets; on_update/on_click register callbacks."""

    def __init__(self, label: object = None, value: object = None, **kwargs: object) -> None:
        self.label, self.value, self.visible, self.content = label, value, True, ""
        self.min = kwargs.get("min")
        self.max = kwargs.get("max")
        self.callbacks: list[object] = []

    def on_update(self, fn):
        self.callbacks.append(fn)
        return fn

    on_click = on_update

    def __enter__(self) -> _FakeHandle:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def add_tab(self, *args: object, **kwargs: object) -> _FakeHandle:
        return _FakeHandle()

    def dock_left(self) -> None:
        return None

    def set_width(self, width: float) -> None:
        return None


class _FakeGui:
    def __getattr__(self, method: str):
        def add(*args: object, **kwargs: object) -> _FakeHandle:
            label = args[0] if args else None
            value = kwargs.get("initial_value", args[1] if len(args) > 1 and method != "add_uplot" else None)
            if method == "add_markdown":
                h = _FakeHandle()
                h.content = "" if label is None else str(label)
                return h
            return _FakeHandle(label, value, **kwargs)

        return add


@pytest.mark.parametrize("name", ["free-oscillation", "switching-saturated", "attitude-tilted"])
def test_every_view_survives_a_run_of_a_bundled_scenario(name: str) -> None:
    """Scene, panel and plots fed by the loop for ~2 s of a scenario (10x), also with the printed sign
    and the aware layer: the view must never raise (a raise would show as status 'error')."""
    from smr_viz.app.app import Session
    from smr_viz.app.loop import SetConfig, SetSpeed

    scn = load_scenario(name)
    notes: list[tuple[str, str]] = []
    session = Session(_FakeScene(), _FakeGui(), scn, lambda t, b: notes.append((t, b)))
    loop = session.loop
    loop.post(SetSpeed(10.0))
    frame = loop.run_ticks(15)
    loop.post(SetConfig(scn.config.replace(posture_sign="printed", saturation="aware", u_max=5.0)))
    frame = loop.run_ticks(15)
    assert frame.status != "error", frame.message
    assert session.panel.status.content.startswith(f"**{name}**")
    assert "budget u_max = 5 N m" in session.panel.budget.content
    assert all(title in ("The body fell", "The simulation diverged") for title, _ in notes)


# ---- the per-client views' fast paths equal their plain versions --------------------------------
def _trail_reference(xs: np.ndarray, ys: np.ndarray, segments: int) -> np.ndarray:
    """The trail's segments as first written (np.linspace, np.stack)."""
    idx = np.linspace(0, len(xs) - 1, min(len(xs), segments + 1)).round().astype(int)
    p = np.stack([xs[idx], ys[idx], np.full(len(idx), 0.004)], axis=1).astype(np.float32)
    seg = np.empty((segments, 2, 3), dtype=np.float32)
    k = len(p) - 1
    seg[:] = p[0]
    if k > 0:
        seg[segments - k :, 0] = p[:-1]
        seg[segments - k :, 1] = p[1:]
    return seg


def _ghosts_reference(trace, interval: float, robot: RobotParams, max_ghosts: int) -> np.ndarray:
    """The markers' rows as first written (np.unique over floor(t / interval), numpy scalars)."""
    t = trace["t"]
    k = np.floor(t / interval + 1e-9).astype(np.int64)
    _, first = np.unique(k, return_index=True)
    first = first[t[first] - k[first] * interval < 0.5 * interval]
    gap = 0.5 * max(2 * robot.r, 0.2)
    xs, ys, psis = trace["x"], trace["y"], trace["psi"]

    def apart(i: int, j: int) -> bool:
        turned = abs(math.remainder(float(psis[i] - psis[j]), 2 * math.pi)) > 0.35
        return bool(math.hypot(float(xs[i] - xs[j]), float(ys[i] - ys[j])) > gap or turned)

    keep: list[int] = []
    for i in first:
        if not keep or apart(int(i), keep[-1]):
            keep.append(int(i))
    while keep and not apart(keep[-1], len(xs) - 1):
        keep.pop()
    return np.asarray(keep, dtype=np.int64)[-max_ghosts:]


def _recorded_runs():
    """Traces of real runs every 0.5 s: driving (parallel parking, with a push), turning, at rest."""
    from smr_viz.app.loop import TRAIL_WINDOW

    for name, seconds in (
        ("parallel-parking", 45.0),
        ("attitude", 12.0),
        ("switching", 12.0),
        ("free-oscillation", 6.0),
    ):
        scn = load_scenario(name)
        sim = scn.simulator(record_every=10, capacity=int(TRAIL_WINDOW / (10 * scn.config.dt)) + 8)
        steps = round(0.5 / scn.config.dt)
        while sim.t < seconds and not sim.stopped:
            sim.step(steps)
            if abs(sim.t - 7.0) < 0.26:
                sim.kick(1.5)
            yield sim.trace(since_t=sim.t - TRAIL_WINDOW), scn.robot


def test_trail_segments_equal_the_plain_version() -> None:
    from smr_viz.app.scene import TRAIL_SEGMENTS, trail_segments

    rng = np.random.default_rng(3)
    for n in (1, 2, 3, TRAIL_SEGMENTS, TRAIL_SEGMENTS + 1, TRAIL_SEGMENTS + 2, 1234, 3008):
        xy = rng.normal(size=(n, 15)).cumsum(axis=0)  # strided columns, as the trace's are
        np.testing.assert_array_equal(
            trail_segments(xy[:, 1], xy[:, 2]), _trail_reference(xy[:, 1], xy[:, 2], TRAIL_SEGMENTS)
        )
    for trace, _ in _recorded_runs():
        np.testing.assert_array_equal(
            trail_segments(trace["x"], trace["y"]), _trail_reference(trace["x"], trace["y"], TRAIL_SEGMENTS)
        )


def test_marker_rows_equal_the_plain_version() -> None:
    from smr_viz.app.scene import MAX_GHOSTS, ghost_rows

    checked = 0
    for trace, robot in _recorded_runs():
        for interval in (0.25, 1.0, 2.5):
            got = ghost_rows(trace, interval, robot)
            np.testing.assert_array_equal(got, _ghosts_reference(trace, interval, robot, MAX_GHOSTS))
            checked += len(got)
    assert checked > 100  # markers were actually placed (and dropped) along the way


def _xy_reference(trace, goal, max_points: int) -> tuple[np.ndarray, ...]:
    """The x-y plot's series as first written (np.unique of the even indices, four concatenations)."""
    from smr_viz.app.plots import xy_ranges

    rows = trace.data
    if len(rows) > max_points:
        rows = rows[np.unique(np.linspace(0, len(rows) - 1, max_points).round().astype(int))]
    xs, ys = rows[:, 1], rows[:, 2]
    (x0, x1), _ = xy_ranges(xs, ys, goal)
    stroke = min(0.4, 0.08 * (x1 - x0))
    nan = np.full(len(xs), np.nan)
    return (
        np.concatenate([[x0], xs, [goal.x, goal.x + stroke * math.cos(goal.psi), xs[-1]], [x1]]),
        np.concatenate([[np.nan], ys, [np.nan, np.nan, np.nan], [np.nan]]),
        np.concatenate([[np.nan], nan, [goal.y, goal.y + stroke * math.sin(goal.psi), np.nan], [np.nan]]),
        np.concatenate([[np.nan], nan, [np.nan, np.nan, ys[-1]], [np.nan]]),
    )


def test_xy_plot_series_equal_the_plain_version() -> None:
    from smr_viz.app.plots import MAX_POINTS, Plots
    from smr_viz.model import Posture

    plots = Plots(_FakeGui())
    for trace, _ in _recorded_runs():
        for goal in (Posture(0.0, 0.0, 0.0), Posture(-2.5, 1.0, 7.0)):
            got = plots._xy_data(trace, goal)
            want = _xy_reference(trace, goal, MAX_POINTS)
            assert len(got) == 4
            for g, w in zip(got, want, strict=True):
                np.testing.assert_array_equal(g, w)
                assert g.dtype == np.float64 and g.flags.c_contiguous  # what viser stores and sends


def test_the_frames_trace_is_the_last_trail_window_of_the_history() -> None:
    from smr_viz.app.loop import TRAIL_WINDOW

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


def _thin_reference(rows: np.ndarray, column: str, max_points: int) -> np.ndarray:
    """The time plots' thinning written plainly: all rows up to max_points, else the first and the last
    row and, per time bucket floor(t / width), the rows of the smallest and the largest value."""
    from smr_viz.app.loop import PLOT_WINDOW
    from smr_viz.trace import TRACE_FIELDS

    n = len(rows)
    if n <= max_points:
        return rows
    t, v = rows[:, 0], rows[:, TRACE_FIELDS.index(column)]
    width = PLOT_WINDOW / (max_points // 2)
    while t[-1] - t[0] < width * (max_points // 4):
        width /= 2
    keep = {0, n - 1}
    a = 0
    for i in range(1, n + 1):
        if i == n or math.floor(t[i] / width) != math.floor(t[a] / width):
            keep.update((a + int(np.argmin(v[a:i])), a + int(np.argmax(v[a:i]))))
            a = i
    return rows[sorted(keep)]


def test_the_time_plots_thin_only_new_rows_and_keep_exactly_the_full_thinning() -> None:
    """Plots fed by the loop through a push, a pause, a reset and another scenario: every update of each
    time plot is exactly the full thinning of its window (the remembered buckets are right), and the
    push's spike survives."""
    from smr_viz.app.plots import MAX_POINTS, Plots, window
    from smr_viz.trace import TRACE_FIELDS

    plots = Plots(_FakeGui())
    specs = {
        "theta": ("theta_dot", ("t", "theta", "theta_dot")),
        "inputs": ("u1", ("t", "u1", "u2", "tau1", "tau2")),
        "energy": ("E_c", ("t", "E_c")),
    }
    checked = {"updates": 0, "thinned": 0, "spike": 0}

    def render(frame: Frame) -> None:
        plots.update(frame)
        if frame.trace is None:
            return
        rows = window(frame.trace, float(frame.trace.data[-1, 0]))
        for name, (column, columns) in specs.items():
            want = _thin_reference(rows, column, MAX_POINTS)[:, [TRACE_FIELDS.index(c) for c in columns]].T
            got = getattr(plots, name).data
            assert len(got) == len(columns)
            for g, w in zip(got, want, strict=True):
                np.testing.assert_array_equal(g, w)
                assert g.dtype == np.float64 and g.flags.c_contiguous
        checked["updates"] += 1
        checked["thinned"] += len(rows) > MAX_POINTS
        theta_dot = rows[:, TRACE_FIELDS.index("theta_dot")]
        if len(rows) > MAX_POINTS and theta_dot.max() > 1.0:  # the push is in the window: its peak is plotted
            assert max(plots.theta.data[2]) == theta_dot.max()
            checked["spike"] += 1

    loop = SimLoop(load_scenario("parallel-parking"), render=render)
    loop.run_ticks(60 * 12)
    loop.post(Kick(3.0))
    loop.run_ticks(60 * 14)  # past 20 s: the full window, the buckets slide
    loop.post(SetPaused(True))
    loop.run_ticks(30)
    loop.post(SetPaused(False))
    loop.run_ticks(60 * 3)
    loop.post(Reset())  # a new epoch: the young run's narrower buckets again
    loop.run_ticks(60 * 8)
    loop.post(LoadScenario(load_scenario("switching")))
    loop.run_ticks(60 * 6)
    assert checked["updates"] > 400 and checked["thinned"] > 250 and checked["spike"] > 50, checked


def test_compiled_plot_plumbing_equals_numpy() -> None:
    """The thinning's compiled helpers (they keep the GIL) against the numpy calls they replace:
    argmin/argmax with ties and NaN, bisection, bucket starts, column gathers and concatenations."""
    from smr_viz.app import plots as PL
    from smr_viz.arrays import searchsorted

    rng = np.random.default_rng(11)
    for _ in range(2000):
        n = int(rng.integers(1, 14))
        v = rng.integers(0, 4, size=n).astype(float)
        for _ in range(int(rng.integers(0, 3))):
            if rng.random() < 0.3:
                v[rng.integers(0, n)] = np.nan
        a = int(rng.integers(0, n))
        b = int(rng.integers(a + 1, n + 1))
        assert PL._argmin_argmax(v, a, b) == (a + int(v[a:b].argmin()), a + int(v[a:b].argmax()))
        s = np.sort(rng.integers(0, 6, size=n).astype(float))
        x = float(rng.integers(-1, 7))
        for side in ("left", "right"):
            assert searchsorted(s, x, side == "right") == int(np.searchsorted(s, x, side=side))
        assert searchsorted(np.repeat(s[:, None], 3, axis=1)[:, 1], x, False) == int(np.searchsorted(s, x))
        t = np.sort(rng.uniform(0.0, 3.0, size=n))
        starts, ids = PL.bucket_starts(t, 0.25)
        k = np.floor(t / 0.25)
        want = np.concatenate(([0], np.flatnonzero(k[1:] != k[:-1]) + 1))
        np.testing.assert_array_equal(starts, want)
        np.testing.assert_array_equal(ids, k[want])
    rows = rng.normal(size=(50, 15))
    cols = np.array([0, 5, 8], dtype=np.intp)
    np.testing.assert_array_equal(PL._gather_columns(rows, cols), rows[:, cols].T)
    p, q, r = rows[:3, :4], rows[10:30, :4], rows[40:, :4]
    np.testing.assert_array_equal(PL._concat_rows(p, q), np.concatenate((p, q)))
    got = PL._columns_of(p, q, r)
    np.testing.assert_array_equal(got, np.concatenate((p, q, r)).T)
    assert got.flags.c_contiguous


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
    session = Session(_FakeScene(), _FakeGui(), scn, lambda t, b: notes.append((t, b)))
    loop, panel = session.loop, session.panel
    loop.run_ticks(5)
    params = loop.sim.params
    panel.gains["k_c"].value = 7.0  # the control took it (the core's Gains accepts k_c = 7)
    loop.post(SetGains(scn.gains.replace(k_c=7.0)))
    frame = loop.run_ticks(1)
    assert frame.status == "running" and loop.sim.gains == scn.gains
    np.testing.assert_array_equal(loop.sim.params[:20], params[:20])  # packed as before
    assert notes and notes[-1][0] == "Value not accepted" and "k_c = 7 cannot be packed" in notes[-1][1]
    assert panel.gains["k_c"].value == 10.0  # the control shows the value in force again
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


@pytest.mark.parametrize("speed", [float("nan"), float("inf"), 0.0, 100.0, -1.0, "2", None, True, 2**64])
def test_a_speed_outside_its_range_is_refused_when_made(speed: Any) -> None:
    from smr_viz.app.loop import SetSpeed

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
    session = Session(_FakeScene(), _FakeGui(), scn, lambda t, b: None)
    loop = session.loop
    frame = loop.run_ticks(6)  # the first request is being computed (blocked): the loop runs on
    assert frame.t > 0 and frame.stable_status == "computing" and not frame.sigma_stable
    assert "computing" in session.panel.sigma_info.content and not session.panel.warning.content.strip()
    wait_for(lambda: asked == [-0.2], what="the worker to take the first request")
    for sigma in (-0.3, -0.4, -0.5):  # a drag: each frame asks for the newest sigma only
        loop.post(Change("gains", (("sigma", sigma),)))
        loop.run_ticks(1)
    release.set()
    frame = wait_for(lambda: (f := loop.run_ticks(1)).stable_status == "ready" and f, what="the readout")
    assert frame.gains.sigma == -0.5 and frame.stable == real(scn.robot, frame.gains)
    assert asked == [-0.2, -0.5]  # -0.3 and -0.4 were superseded before the worker got to them
    loop.run_ticks(6)
    assert "computing" not in session.panel.sigma_info.content
