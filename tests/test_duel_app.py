"""The controller duel and before / after in the app (smr_viz.app.rival, overlays, duel_view), headless on stand-ins
for viser: two robots on one clock with the same pushes, the metrics table against `smr-viz compare`'s numbers,
refused settings of robot B, both robots in every chart, the previous run kept as a faded overlay."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from app_fakes import Event, FakeGui, FakeScene
from helpers import COMPILE_SPY, run_app_script

from smr_viz.app.app import Session
from smr_viz.app.duel_view import CHOICES, metrics_table, parse_settings, table_cells
from smr_viz.app.frames import TIME_CHARTS
from smr_viz.app.loop import Change, Frame, Kick, Reset, SetPaused, SimLoop, Step
from smr_viz.app.overlays import OVERLAY_COLUMNS, chart_columns, merge_columns
from smr_viz.app.rival import PREVIOUS_MIN, ClearPrevious, EndDuel, KeepPrevious, StartDuel
from smr_viz.duel import Duel, alternative, compare, metric_rows
from smr_viz.scenarios import load_scenario

LQR = StartDuel(("balance=lqr",), "B: LQR baseline")


def _ticks_to_plot_frame(loop: SimLoop) -> Frame:
    """Run ticks until a frame that refreshes the plots (it carries views and the run summaries)."""
    for _ in range(12):
        frame = loop.run_ticks(1)
        if frame.views is not None:
            return frame
    raise AssertionError("no frame refreshed the plots")


# ---- the loop: one clock, one start, the same pushes ------------------------------------------------------------
def test_both_robots_step_in_lockstep_with_the_same_pushes_as_a_core_duel() -> None:
    """Robot B in the loop is the core's Duel: the same steps and pushes give both robots' traces bit for bit."""
    scn = load_scenario("parallel-parking")
    loop = SimLoop(scn)
    loop.run_ticks(20)  # robot A alone for a while: starting the duel restarts both from the initial state
    loop.post(LQR)
    loop.run_ticks(40)
    rival = loop.compare.rival
    assert rival is not None and rival.sim.steps == loop.sim.steps > 0
    n1 = loop.sim.steps
    loop.post(Kick(0.8))
    loop.run_ticks(30)
    n2 = loop.sim.steps
    loop.post(Kick(-1.5))
    loop.post(SetPaused(True))
    loop.post(Step(333))
    loop.run_ticks(2)
    n3 = loop.sim.steps
    assert rival.sim.steps == n3 == n2 + 333
    duel = Duel(scn, alternative(scn, ["balance=lqr"]))
    duel.step(n1)
    duel.kick(0.8)
    duel.step(n2 - n1)
    duel.kick(-1.5)
    duel.step(n3 - n2)
    for live, core in zip((loop.sim, rival.sim), duel.sims, strict=True):
        assert np.array_equal(live.trace().data, core.trace().data)
        assert live.pushes == core.pushes == ((n1 * scn.config.dt, 0.8), (n2 * scn.config.dt, -1.5))
        assert live.metrics() == core.metrics()
    assert not np.array_equal(loop.sim.trace()["theta"], rival.sim.trace()["theta"])  # another controller


def test_reset_restarts_both_and_ending_the_duel_leaves_one_robot() -> None:
    scn = load_scenario("parallel-parking")
    loop = SimLoop(scn)
    loop.post(LQR)
    loop.run_ticks(30)
    loop.post(Reset())
    frame = loop.run_ticks(1)
    rival = loop.compare.rival
    assert rival is not None and frame.compare is not None and frame.compare.rival is not None
    assert rival.sim.steps == loop.sim.steps and 0 < loop.sim.t < 0.1
    np.testing.assert_array_equal(rival.sim.trace().data[0, :9], loop.sim.trace().data[0, :9])  # one start (t, state)
    frame = _ticks_to_plot_frame(loop)
    assert frame.views is not None and [s.key for s in frame.views.overlays] == ["B"]
    loop.post(EndDuel())
    frame = _ticks_to_plot_frame(loop)
    assert loop.compare.rival is None and frame.compare is None
    assert frame.views is not None and frame.views.overlays == () and frame.views.charts is not None
    assert len(frame.views.charts["theta"]) == len(TIME_CHARTS["theta"].columns)  # its own series again


def test_a_robot_that_falls_stays_down_while_the_other_runs_on_and_both_down_pauses() -> None:
    scn = load_scenario("switching-saturated")  # plain clipping at 5 N m: A falls at 0.63 s; the aware layer holds
    events: list[tuple[str, str]] = []
    loop = SimLoop(scn, render=lambda f: events.extend(f.events))
    loop.post(StartDuel(("saturation=aware",), "B: saturation-aware"))
    loop.post(SetPaused(True))
    loop.post(Step(3000))
    loop.post(SetPaused(False))
    frame = loop.run_ticks(3)
    assert loop.sim.status == "fallen" and frame.compare is not None and frame.compare.rival is not None
    assert frame.compare.rival.status == "ok" and frame.compare.rival.t > 3.0
    assert not frame.paused and frame.status == "fallen"
    assert [t for t, body in events if "Robot B runs on" in body] == ["Robot A: the body fell"]  # told, once
    loop.post(Kick(0.5))  # a fallen robot is not pushed; B is
    loop.run_ticks(1)
    assert loop.compare.rival is not None and len(loop.compare.rival.sim.pushes) == 1 and loop.sim.pushes == ()
    loop.post(Kick(-80.0))  # B falls too: now the run pauses
    frame = loop.run_ticks(6)
    assert loop.compare.rival.sim.stopped and frame.paused and "Robot B stopped too" in [t for t, _ in events]


@pytest.mark.parametrize(
    ("name", "settings"),
    [("switching-saturated", ("saturation=aware",)), ("parallel-parking", ("balance=lqr",))],
)
def test_the_metrics_table_holds_the_numbers_of_compare_for_a_whole_run(name: str, settings: tuple[str, ...]) -> None:
    """Run the duel in the app for the scenario's duration: the table's numbers are compare()'s (smr-viz compare),
    which equal two separate simulate runs (tests/test_duel.py), for both robots."""
    scn = load_scenario(name)
    session = Session(FakeScene(), FakeGui(), scn, lambda t, b: None)
    loop = session.loop
    loop.post(SetPaused(True))
    loop.post(StartDuel(settings, "B: other"))
    loop.post(Step(round(scn.duration / scn.config.dt)))
    frame = _ticks_to_plot_frame(loop)
    assert frame.compare is not None and frame.compare.metrics is not None
    want = compare(scn, alternative(scn, list(settings)))
    assert frame.compare.metrics == (want.runs[0].metrics, want.runs[1].metrics)
    for _ in range(8):  # the status line's rate: the table is shown
        loop.run_ticks(1)
    table = session.duel.gui_table.content
    rows = {table_cells(line)[0]: table_cells(line) for line in table.splitlines() if line.startswith("| ")}
    for (_key, label, unit, va), (_k, _l, _u, vb) in zip(
        metric_rows(want.runs[0].metrics), metric_rows(want.runs[1].metrics), strict=True
    ):
        cells = rows[label]
        assert cells[1] == unit
        assert cells[2:] == [f"{v:.4g}" if v is not None else "not yet" for v in (va, vb)], (label, cells)
    assert table == metrics_table(*frame.compare.metrics, "B: other", _statuses(want))


def _statuses(c: Any) -> tuple[str, str]:
    out = []
    for run in c.runs:
        out.append("running" if run.status == "ok" else f"{run.status} at {run.trace['t'][-1]:.2f} s")
    return out[0], out[1]


# ---- refused settings -------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("settings", "why"),
    [
        (("kappa=-1",), "robot B: kappa = -1.0 is not allowed"),
        (("dt=0.002",), "one clock"),
        (("initial.theta=0.1",), "one state"),
        (("bogus=1",), "unknown parameter 'bogus'"),
        (("sigma",), "expects NAME=VALUE"),
    ],
)
def test_the_loop_refuses_settings_robot_b_cannot_run_and_nothing_changes(settings: tuple[str, ...], why: str) -> None:
    scn = load_scenario("parallel-parking")
    loop = SimLoop(scn)
    loop.run_ticks(10)
    t = loop.sim.t
    loop.post(StartDuel(settings, "B"))
    frame = loop.run_ticks(1)
    assert loop.compare.rival is None and frame.compare is None
    assert [type(c) for c in frame.refused] == [StartDuel]
    assert any(why in body for _title, body in frame.events), frame.events
    assert loop.sim.t > t  # no restart


def test_a_refused_setting_of_robot_b_is_put_back_with_the_reason() -> None:
    """The inputs' checks try B's settings with the core (the --set grammar on the settings in force) before a value
    reaches them; the loop's own refusal (a setting that the robot's later change made impossible) unticks the box."""
    scn = load_scenario("parallel-parking")
    session = Session(FakeScene(), FakeGui(), scn, lambda t, b: None)
    duel = session.duel
    checks = dict((id(h), c) for h, c in duel.checks())
    with pytest.raises(ValueError, match=r"^robot B: kappa = -1\.0 is not allowed"):
        checks[id(duel.gui_settings)]("kappa=-1")
    with pytest.raises(ValueError, match="one clock"):
        checks[id(duel.gui_settings)]("dt=0.01")
    with pytest.raises(ValueError, match="at most 400 characters"):
        checks[id(duel.gui_settings)]("k_d=1 " * 100)
    with pytest.raises(ValueError, match="not offered"):
        checks[id(duel.gui_runs)]("the best one")
    with pytest.raises(ValueError, match=r"robot B: .*sigma"):
        checks[id(duel.gui_b["sigma"])](0.5)  # sigma is negative (eq. 17)
    with pytest.raises(ValueError, match="finite"):
        checks[id(duel.gui_b["k_d"])](float("nan"))
    assert checks[id(duel.gui_settings)]("sigma=-0.3, k_d=0.8") == "sigma=-0.3, k_d=0.8"
    assert checks[id(duel.gui_runs)](CHOICES[0]) == CHOICES[0]
    assert parse_settings(" sigma=-0.3,k_d=0.8  kappa=3 ") == ("sigma=-0.3", "k_d=0.8", "kappa=3")
    # the loop refuses what it cannot take: the box shows the duel is off again
    duel.gui_duel.value = True
    session.loop.post(StartDuel(("kappa=-1",), "B"))
    session.loop.run_ticks(1)
    assert duel.gui_duel.value is False


def test_the_folder_posts_robot_b_with_the_settings_it_shows() -> None:
    scn = load_scenario("parallel-parking")
    posted: list[Any] = []
    session = Session(FakeScene(), FakeGui(), scn, lambda t, b: None)
    duel = session.duel
    duel._post = posted.append  # type: ignore[method-assign]  # record instead of reaching the loop

    async def fire(handle: Any) -> None:
        for cb in handle.callbacks:
            await cb(Event(handle))

    import asyncio

    duel.gui_duel.value = True
    asyncio.run(fire(duel.gui_duel))
    assert posted[-1] == StartDuel(("balance=lqr",), "B: LQR baseline")
    duel.gui_runs.value = CHOICES[1]  # other gains: B's sigma, kappa, k_d where they differ from A's
    asyncio.run(fire(duel.gui_runs))
    assert posted[-1] == StartDuel((), "B: the same settings as A")
    duel.gui_b["k_d"].value = 2.5
    asyncio.run(fire(duel.gui_b["k_d"]))
    assert posted[-1] == StartDuel(("k_d=2.5",), "B: k_d = 2.5") and duel.gui_settings.value == "k_d=2.5"
    duel.gui_settings.value = "posture_sign=printed kappa=3"
    asyncio.run(fire(duel.gui_settings))
    assert duel.gui_runs.value == "typed"
    assert posted[-1] == StartDuel(("posture_sign=printed", "kappa=3"), "B: posture_sign = printed, kappa = 3")
    duel.gui_duel.value = False
    asyncio.run(fire(duel.gui_duel))
    assert posted[-1] == EndDuel()


# ---- the views: two robots in the scene, two series per chart ---------------------------------------------------
def test_both_robots_are_in_the_scene_and_in_every_chart_named_in_the_legends() -> None:
    scn = load_scenario("parallel-parking")
    scene = FakeScene()
    session = Session(scene, FakeGui(), scn, lambda t, b: None)
    loop, plots = session.loop, session.panel.plots
    loop.post(LQR)
    loop.run_ticks(40)
    assert "/duel_b/robot/body/shell" in scene.nodes and "/robot/body/shell" in scene.nodes  # two robot meshes
    assert not scene.nodes["/duel_b/robot/body/shell"].removed
    assert "/duel/label_b" in scene.nodes and "/duel/label_a" in scene.nodes
    styles = plots.overlays
    assert [s.label for s in styles] == ["B: LQR baseline"]
    for name, chart in (("theta", plots.gui_theta), ("inputs", plots.gui_inputs)):
        labels = [s["label"] for s in chart.series[1:]]
        cols = chart_columns(name, styles)
        assert len(labels) == len(cols) == len(chart.data) - 1
        assert [lab.split(" ")[0] for lab in labels] == ["A"] * (len(cols) - 2) + ["B", "B"]
        strokes = {s["stroke"] for s in chart.series[1:] if s.get("show", True)}
        assert len(strokes) == 2  # one colour per robot
    # the B series are B's trace: read at B's own sample times they are its values
    theta = plots.gui_theta.data
    b_rows = loop.compare.rival.sim.trace().data  # type: ignore[union-attr]
    t = theta[0]
    j = 1 + len(TIME_CHARTS["theta"].columns) - 1  # after A's series
    mask = np.isin(t, b_rows[:, 0]) & np.isfinite(theta[j])
    assert mask.sum() > 10
    idx = np.searchsorted(b_rows[:, 0], t[mask], side="right") - 1
    np.testing.assert_array_equal(theta[j][mask], b_rows[idx, 5])
    assert len(plots.gui_xy.series) == 6 and [s["label"] for s in plots.gui_xy.series[4:]] == ["B path", "B"]
    loop.post(EndDuel())
    loop.run_ticks(12)
    assert scene.nodes["/duel_b/robot"].removed and scene.nodes["/duel/label_b"].removed  # its frame, children and all
    assert len(plots.gui_theta.series) == 3 and plots.overlays == ()


def test_merged_columns_read_each_run_at_the_union_of_their_times() -> None:
    a = np.array([[0.0, 1.0, 2.0], [0.0, 10.0, 20.0]])
    b = np.array([[0.5, 1.5], [5.0, 7.0]])
    out = merge_columns([a, b])
    np.testing.assert_array_equal(out[0], [0.0, 0.5, 1.0, 1.5, 2.0])
    np.testing.assert_array_equal(out[1], [0.0, 5.0, 10.0, 15.0, 20.0])  # a's polyline, unchanged
    np.testing.assert_array_equal(out[2][1:4], [5.0, 6.0, 7.0])
    assert np.isnan(out[2][0]) and np.isnan(out[2][4])  # outside b's span
    assert set(OVERLAY_COLUMNS) == set(TIME_CHARTS)


# ---- before / after ---------------------------------------------------------------------------------------------
def test_a_gain_change_keeps_the_previous_run_faded_until_cleared() -> None:
    scn = load_scenario("parallel-parking")
    scene = FakeScene()
    session = Session(scene, FakeGui(), scn, lambda t, b: None)
    loop, plots = session.loop, session.panel.plots
    loop.post(KeepPrevious(True))
    loop.run_ticks(150)  # 2.5 s
    before = loop.sim.trace().data.copy()
    loop.post(Change("gains", (("sigma", -0.1),)))
    frame = loop.run_ticks(1)
    assert loop.sim.t < 0.1 and frame.gains.sigma == -0.1  # the change restarted the run
    assert frame.compare is not None and frame.compare.previous is not None
    assert frame.compare.previous.duration == pytest.approx(before[-1, 0])
    assert frame.compare.previous.gains.sigma == scn.gains.sigma
    key = frame.compare.previous.key
    frame = _ticks_to_plot_frame(loop)
    assert frame.views is not None and [(s.key, s.faded) for s in frame.views.overlays] == [("before", True)]
    loop.run_ticks(12)
    labels = [s["label"].split(" ")[0] for s in plots.gui_theta.series[1:]]
    assert labels == ["\u03b8", "\u03b8\u0307", "before", "before"]
    assert all(len(s["stroke"]) == 9 for s in plots.gui_theta.series[3:])  # faded: a colour with its alpha
    assert "/previous/path" in scene.nodes and "/previous/robot" in scene.nodes
    assert "sigma -0.2 \u2192 -0.1" in session.duel.gui_previous_info.content
    # the previous run's series are its trace (its first seconds are on the page)
    theta = plots.gui_theta.data
    j = len(TIME_CHARTS["theta"].columns)
    mask = np.isin(theta[0], before[:, 0]) & np.isfinite(theta[j])
    idx = np.searchsorted(before[:, 0], theta[0][mask], side="right") - 1
    assert mask.sum() > 10
    np.testing.assert_array_equal(theta[j][mask], before[idx, 5])
    # a change within PREVIOUS_MIN s (a slider dragged) restarts the run and keeps the run kept before
    assert loop.sim.t < PREVIOUS_MIN
    loop.post(Change("gains", (("sigma", -0.3),)))
    frame = loop.run_ticks(1)
    assert frame.compare is not None and frame.compare.previous is not None and frame.compare.previous.key == key
    loop.post(ClearPrevious())
    loop.run_ticks(12)
    assert loop.run_ticks(1).compare == _keep_only()
    assert scene.nodes["/previous/path"].removed and len(plots.gui_theta.series) == 3


def _keep_only() -> Any:
    from smr_viz.app.rival import CompareFrame

    return CompareFrame(keep=True)


def test_without_keep_a_gain_change_neither_restarts_nor_keeps_and_reset_keeps_with_it() -> None:
    scn = load_scenario("parallel-parking")
    loop = SimLoop(scn)
    loop.run_ticks(90)
    t = loop.sim.t
    loop.post(Change("gains", (("k_d", 1.0),)))
    frame = loop.run_ticks(1)
    assert loop.sim.t > t and frame.compare is None
    loop.post(KeepPrevious(True))
    loop.post(Reset())
    frame = loop.run_ticks(1)
    assert frame.compare is not None and frame.compare.previous is not None
    assert frame.compare.previous.duration == pytest.approx(t, abs=0.1)
    loop.post(KeepPrevious(False))  # unticked: the previous run goes too
    assert loop.run_ticks(1).compare is None


def test_with_a_duel_and_keep_a_gain_change_restarts_both_and_b_follows_with_its_own_on_top() -> None:
    scn = load_scenario("parallel-parking")
    loop = SimLoop(scn)
    loop.post(StartDuel(("sigma=-0.3",), "B: sigma = -0.3"))
    loop.post(KeepPrevious(True))
    loop.run_ticks(90)
    loop.post(Change("gains", (("k_d", 1.0), ("sigma", -0.1))))
    loop.run_ticks(1)
    rival = loop.compare.rival
    assert rival is not None and rival.sim.gains.k_d == 1.0 and rival.sim.gains.sigma == -0.3
    assert loop.sim.gains.sigma == -0.1
    assert rival.sim.steps == loop.sim.steps and loop.sim.t < 0.1


# ---- nothing compiles in the stepping thread with a duel and a previous run -----------------------------------
_DUEL_SCRIPT = (
    COMPILE_SPY
    + r"""
from smr_viz.app.app import App
from smr_viz.app.backends import LIVE
from smr_viz.app.loop import Change, Kick, Reset, SetSpeed
from smr_viz.app.rival import KeepPrevious, StartDuel

app = App("127.0.0.1", int(sys.argv[1]), "parallel-parking", cheap_lighting=True, shared=True)
app.start()
loop = app.shared_session.loop
deadline = time.monotonic() + 400
while not LIVE.ready.wait(0.05) and time.monotonic() < deadline:
    pass
time.sleep(0.3)
loop.post(StartDuel(("balance=lqr",), "B: LQR baseline"))
loop.post(KeepPrevious(True))
loop.post(SetSpeed(10.0))
t0 = time.monotonic()
while loop.compare.clock(loop.sim) < 12.0 and time.monotonic() < deadline:  # the charts fill, thin and slide with both robots
    time.sleep(0.05)
loop.post(Kick(0.5))
loop.post(Change("gains", (("k_d", 1.0),)))  # restarts both, keeps the run so far
time.sleep(0.5)
while loop.compare.clock(loop.sim) < 12.0 and time.monotonic() < deadline:
    time.sleep(0.05)
loop.post(Reset())
time.sleep(0.5)
rival = loop.compare.rival
table = app.shared_session.duel.gui_table.content
app.stop()
print(json.dumps({"compiled": compiled, "rival": rival is not None and rival.sim.t > 0, "kernels": repr(LIVE.backend),
                  "note": LIVE.note(),
                  "previous": loop.compare._previous is not None, "table": "peak" in table}))
"""
)


def test_nothing_compiles_in_the_stepping_thread_with_a_duel_and_a_previous_run() -> None:
    """As tests/test_server.py's check, with robot B and the previous run drawn: their views use the array helpers
    in the layouts the app's own views use (or numpy), so the stepping thread never compiles or loads a kernel."""
    result = run_app_script(_DUEL_SCRIPT)
    assert result["rival"] and result["previous"] and result["table"]
    assert result["kernels"] == "<compiled kernels>", result["note"]  # the warm-up ran the duel's views too
    stepping = [name for thread, name in result["compiled"] if thread == "sim-loops"]  # the stepping thread
    assert stepping == [], stepping


def test_a_duel_beside_the_timeline_draws_as_many_series_as_columns_and_refuses_a_branch() -> None:
    """The duel and the timeline in one chart: the series always match the data; starting robot B restarts the
    run (the timeline's ghost goes); a branch while robot B runs is refused with the reason (B cannot go back
    with A) and changes nothing; a replay's charts show the recording alone, with the cursor, and robot B's series
    come back with the live run."""
    from smr_viz.app.loop import SetSpeed
    from smr_viz.app.timeline import BackToLive, Branch, Scrub

    scn = load_scenario("switching")
    session = Session(FakeScene(), FakeGui(), scn, lambda t, b: None)
    loop, plots = session.loop, session.panel.plots
    loop.post(SetSpeed(10.0))
    loop.run_ticks(3, wall_per_tick=0.25)
    loop.post(Branch(2.0))  # one robot: the branch is taken and its old run kept as the ghost
    loop.run_ticks(12)
    assert loop._timeline.ghost is not None
    loop.post(LQR)
    loop.run_ticks(24)
    assert loop._timeline.ghost is None  # robot B restarted the run
    for chart in (plots.gui_theta, plots.gui_inputs):
        assert len(chart.series) == len(chart.data)
    assert any(s["label"].startswith("B ") for s in plots.gui_theta.series[1:])
    t_before, b_t = loop.sim.t, loop.compare.rival.sim.t  # type: ignore[union-attr]
    loop.post(Branch(1.0))
    frame = loop.run_ticks(1)
    assert any(isinstance(c, Branch) for c in frame.refused)
    assert loop.sim.t >= t_before and loop.compare.rival.sim.t >= b_t  # type: ignore[union-attr]
    assert loop._timeline.ghost is None
    loop.post(Scrub(1.0))  # a replay: the charts show the recording alone, with the cursor
    loop.run_ticks(12)
    labels = [s["label"] for s in plots.gui_theta.series[1:]]
    assert len(plots.gui_theta.series) == len(plots.gui_theta.data)
    assert labels[-1] == "replay" and not any(lab.startswith("B ") for lab in labels)
    loop.post(BackToLive())
    loop.run_ticks(12)
    assert len(plots.gui_theta.series) == len(plots.gui_theta.data)
    assert any(s["label"].startswith("B ") for s in plots.gui_theta.series[1:])
