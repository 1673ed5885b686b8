"""What the views show, prepared once per frame (smr_viz.app.frames): each fast path equals its plain version."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from smr_viz.app.frames import (
    MAX_MARKERS,
    MAX_POINTS,
    PLOT_WINDOW,
    TIME_CHARTS,
    TRAIL_SEGMENTS,
    TRAIL_WINDOW,
    marker_rows,
    quat_mul,
    quat_pitch,
    quat_yaw,
    trail_segments,
    wheel_angles,
    window,
    xy_ranges,
    xy_series,
)
from smr_viz.app.loop import (
    Frame,
    Kick,
    LoadScenario,
    Reset,
    SetPaused,
    SimLoop,
)
from smr_viz.model import Posture
from smr_viz.params import RobotParams
from smr_viz.scenarios import load_scenario
from smr_viz.trace import TRACE_FIELDS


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


def _markers_reference(trace, interval: float, robot: RobotParams, max_markers: int) -> np.ndarray:
    """The markers' rows written plainly (np.unique over floor(t / interval), numpy scalars): never closer than
    the robot's footprint and a tenth (1.1 max(2 r, l, 0.2)) to the previous one or to the robot."""
    t = trace["t"]
    k = np.floor(t / interval + 1e-9).astype(np.int64)
    _, first = np.unique(k, return_index=True)
    first = first[t[first] - k[first] * interval < 0.5 * interval]
    gap = 1.1 * max(2 * robot.r, robot.l, 0.2)
    xs, ys = trace["x"], trace["y"]

    def apart(i: int, j: int) -> bool:
        return bool(math.hypot(float(xs[i] - xs[j]), float(ys[i] - ys[j])) > gap)

    keep: list[int] = []
    for i in first:
        if not keep or apart(int(i), keep[-1]):
            keep.append(int(i))
    while keep and not apart(keep[-1], len(xs) - 1):
        keep.pop()
    return np.asarray(keep, dtype=np.int64)[-max_markers:]


def _recorded_runs():
    """Traces of real runs every 0.5 s: driving (parallel parking, with a push), turning, at rest."""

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

    checked = 0
    for trace, robot in _recorded_runs():
        for interval in (0.25, 1.0, 2.5):
            got = marker_rows(trace, interval, robot)
            np.testing.assert_array_equal(got, _markers_reference(trace, interval, robot, MAX_MARKERS))
            checked += len(got)
    assert checked > 100  # markers were actually placed (and dropped) along the way


def test_markers_never_overlap_each_other_or_the_robot_so_they_do_not_pile_up_in_motion() -> None:
    """Two markers (or a marker and the robot) closer than the robot's footprint draw one blur; a robot that
    turns while it drives (parallel parking, switching) used to leave them overlapping."""
    for trace, robot in _recorded_runs():
        rows = marker_rows(trace, 0.25, robot)
        xs, ys = trace["x"], trace["y"]
        pts = [(float(xs[i]), float(ys[i])) for i in rows] + [(float(xs[-1]), float(ys[-1]))]
        foot = max(2 * robot.r, robot.l)
        for (x1, y1), (x2, y2) in itertools.pairwise(pts):
            assert math.hypot(x1 - x2, y1 - y2) > foot


def _xy_reference(trace, goal, max_points: int) -> tuple[np.ndarray, ...]:
    """The x-y plot's series as first written (np.unique of the even indices, four concatenations)."""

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
    for trace, _ in _recorded_runs():
        for goal in (Posture(0.0, 0.0, 0.0), Posture(-2.5, 1.0, 7.0)):
            got, ranges = xy_series(trace, goal)
            assert (got[0][0], got[0][-1]) == ranges[0]  # the sentinels hold the x range
            want = _xy_reference(trace, goal, MAX_POINTS)
            assert len(got) == 4
            for g, w in zip(got, want, strict=True):
                np.testing.assert_array_equal(g, w)
                assert g.dtype == np.float64 and g.flags.c_contiguous  # what viser stores and sends


def _thin_reference(rows: np.ndarray, column: str, max_points: int) -> np.ndarray:
    """The time plots' thinning written plainly: all rows up to max_points, else the first and the last
    row and, per time bucket floor(t / width), the rows of the smallest and the largest value."""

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
    """The views prepared by the loop through a push, a pause, a reset and another scenario: every refresh of
    each time chart is exactly the full thinning of its window (the remembered buckets are right), and the
    push's spike survives; a refresh that has nothing new (paused) sends nothing."""
    held: dict[str, tuple[np.ndarray, ...]] = {}  # what each chart shows: the data last sent
    checked = {"updates": 0, "thinned": 0, "spike": 0, "unchanged": 0}

    def render(frame: Frame) -> None:
        if frame.trace is None:
            assert frame.views is None
            return
        assert frame.views is not None
        if frame.views.charts is None:
            checked["unchanged"] += 1
        else:
            held.update(frame.views.charts)
        rows = window(frame.trace, float(frame.trace.data[-1, 0]))
        for name, spec in TIME_CHARTS.items():
            want = _thin_reference(rows, spec.spike, MAX_POINTS)[:, [TRACE_FIELDS.index(c) for c in spec.columns]].T
            got = held[name]
            columns = spec.columns
            assert len(got) == len(columns)
            for g, w in zip(got, want, strict=True):
                np.testing.assert_array_equal(g, w)
                assert g.dtype == np.float64 and g.flags.c_contiguous
        checked["updates"] += 1
        checked["thinned"] += len(rows) > MAX_POINTS
        theta_dot = rows[:, TRACE_FIELDS.index("theta_dot")]
        if len(rows) > MAX_POINTS and theta_dot.max() > 1.0:  # the push is in the window: its peak is plotted
            assert max(held["theta"][2]) == theta_dot.max()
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
    assert checked["unchanged"] >= 4  # the paused half second


# ---- readable charts: own axes, signed ticks, live values, a chosen window ------------------------------
def _views_until(loop: SimLoop, ticks: int) -> list:
    """The views of every refresh over ``ticks`` loop iterations."""
    out = []
    for _ in range(ticks):
        f = loop.run_ticks(1)
        if f.views is not None:
            out.append(f.views)
    return out


def test_theta_and_theta_dot_have_their_own_axes_with_signed_ticks_that_hold_their_data() -> None:
    from smr_viz.app.charts import MINUS

    loop = SimLoop(load_scenario("switching"))
    axes: dict[str, tuple] = {}
    for views in _views_until(loop, 60 * 6):
        if views.axes:
            axes.update(views.axes)
        if views.charts:
            theta, rate = views.charts["theta"][1], views.charts["theta"][2]
            _t, th_ax, rate_ax = axes["theta"]
            assert th_ax.lo <= theta.min() and theta.max() <= th_ax.hi
            assert rate_ax.lo <= rate.min() and rate.max() <= rate_ax.hi
    _t, th_ax, rate_ax = axes["theta"]
    assert (th_ax.lo, th_ax.hi) != (rate_ax.lo, rate_ax.hi)  # theta is not flattened on theta_dot's range
    for ax in (th_ax, rate_ax, *axes["inputs"][1:]):
        for t, label in zip(ax.ticks, ax.labels, strict=True):
            assert (t < 0) == label.startswith(MINUS)
            assert float(label.replace(MINUS, "-")) == pytest.approx(t)


def test_the_readouts_carry_the_current_values_and_the_window_is_chosen() -> None:
    from smr_viz.app.frames import PLOT_WINDOWS, ViewSettings
    from smr_viz.app.loop import SetView

    loop = SimLoop(load_scenario("parallel-parking"))
    views = _views_until(loop, 60 * 3)
    text = next(v.readouts for v in reversed(views) if v.readouts)["theta"]
    theta = float(loop.sim.state[4])
    assert text.startswith("\u03b8 = ") and "rad/s" in text
    assert (theta < 0) == text[4:].startswith("\u2212")
    assert PLOT_WINDOWS == (10.0, 20.0, 60.0)
    loop.run_ticks(60 * 10)
    loop.post(SetView(ViewSettings(plot_window=10.0)))
    views = [v for v in _views_until(loop, 30) if v.charts]
    t = views[-1].charts["theta"][0]
    assert 9.5 < t[-1] - t[0] <= 10.0  # the rows of the last 10 s
    loop.post(SetView(ViewSettings(plot_window=60.0)))
    views = [v for v in _views_until(loop, 30) if v.charts]
    t = views[-1].charts["theta"][0]
    assert t[0] == 0.0 and t[-1] > 13.0  # the whole young run
    with pytest.raises(ValueError, match="not offered"):
        ViewSettings(plot_window=30.0)


def test_an_all_zero_signal_is_drawn_on_a_small_range_not_0_to_100() -> None:
    """At rest upright (attitude's goal reached, or a robot that never moves) theta is 0 to rounding."""
    from smr_viz.model import State

    scn = load_scenario("parallel-parking")
    at_goal = State(x=scn.goal.x, y=scn.goal.y, psi=scn.goal.psi)
    loop = SimLoop(scn.replace(initial=at_goal))
    axes: dict[str, tuple] = {}
    for v in _views_until(loop, 60 * 2):
        if v.axes:
            axes.update(v.axes)
    _t, th_ax, rate_ax = axes["theta"]
    assert th_ax.hi - th_ax.lo <= 0.05 and rate_ax.hi - rate_ax.lo <= 0.2
    assert len(set(th_ax.labels)) == len(th_ax.labels)
