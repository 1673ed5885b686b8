"""The control panel (smr_viz.app.panel, smr_viz.app.controls) on stand-ins for viser's GUI API."""

from __future__ import annotations

from typing import Any

import pytest
from app_fakes import FakeGui, FakeScene

from smr_viz.app.app import Session
from smr_viz.app.loop import (
    SetSpeed,
)
from smr_viz.scenarios import load_scenario


@pytest.mark.parametrize("name", ["free-oscillation", "switching-saturated", "attitude-tilted"])
def test_every_view_survives_a_run_of_a_bundled_scenario(name: str) -> None:
    """Scene, panel and plots fed by the loop for ~2 s of a scenario (10x), also with the printed sign
    and the aware layer: the view must never raise (a raise would show as status 'error')."""
    from smr_viz.app.loop import SetConfig

    scn = load_scenario(name)
    notes: list[tuple[str, str]] = []
    session = Session(FakeScene(), FakeGui(), scn, lambda t, b: notes.append((t, b)))
    loop = session.loop
    loop.post(SetSpeed(10.0))
    frame = loop.run_ticks(15)
    loop.post(SetConfig(scn.config.replace(posture_sign="printed", saturation="aware", u_max=5.0)))
    frame = loop.run_ticks(15)
    assert frame.status != "error", frame.message
    assert session.panel.gui_status.content.startswith(f"**{name}**")
    assert "budget u_max = 5 N m" in session.panel.gui_budget.content
    assert all(title in ("The body fell", "The simulation diverged") for title, _ in notes)


# ---- on a real viser server: the echo guard, the generated controls ---------------------------------------------
@pytest.fixture()
def live_panel():
    """A Panel and RobotScene on a real viser server, built for the one raw client that connects; the commands the
    panel posts are recorded instead of reaching a loop."""
    import viser
    from helpers import free_port, wait_for
    from rawclient import RawClient

    from smr_viz.app.panel import Panel
    from smr_viz.app.scene import RobotScene

    scn = load_scenario("parallel-parking")
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    built: dict[str, Any] = {}
    posted: list[Any] = []

    @server.on_client_connect
    async def _(client: viser.ClientHandle) -> None:
        scene = RobotScene(client.scene, scn.robot)
        built["panel"] = Panel(client.gui, posted.append, scn, scene, presets={"switching": load_scenario("switching")})
        built["scene"] = scene

    raw = RawClient(server.get_port())
    try:
        wait_for(lambda: "panel" in built, what="the panel")
        raw.uuid("sigma (CL constant)")
        yield built["panel"], built["scene"], posted, raw, wait_for
    finally:
        raw.close()
        server.stop()


def test_values_the_server_writes_post_nothing_and_a_clients_change_posts_one_command(live_panel) -> None:
    """Echo guard: loading a scenario writes every input (viser calls their callbacks, with no client) and posts
    only the LoadScenario; a client's change of one input posts exactly one Change of that field."""
    import time

    from smr_viz.app.loop import Change, LoadScenario

    panel, _scene, posted, raw, wait_for = live_panel
    time.sleep(0.3)
    assert posted == []  # building the panel posted nothing
    panel.load(load_scenario("switching"))
    time.sleep(0.5)  # the inputs' callbacks run on viser's event loop
    assert [type(c) for c in posted] == [LoadScenario]
    posted.clear()
    raw.set_value(panel.gains.gui["k_d"]._impl.uuid, 1.5)
    wait_for(lambda: posted, what="the client's change")
    time.sleep(0.3)
    assert posted == [Change("gains", (("k_d", 1.5),))]


def test_a_drag_of_the_goal_posts_the_goal_once(live_panel) -> None:
    """Writing a dragged pose into the goal's three number boxes used to post the goal up to four times."""
    import time

    from smr_viz.app.loop import Change

    panel, scene, posted, raw, wait_for = live_panel
    name = scene.goal_handle.name
    owner = wait_for(lambda: raw.owners.get(name), what="the gizmo's owner scope")
    raw.send(
        {"type": "TransformControlsUpdateMessage", "name": name, "owner": owner, "position": [1.25, -0.5, 0.0],
         "wxyz": [0.9238795, 0.0, 0.0, 0.3826834]}
    )  # fmt: skip
    wait_for(lambda: posted, what="the drag's command")
    time.sleep(0.5)
    assert posted == [Change("goal", (("psi", 0.7854), ("x", 1.25), ("y", -0.5)))]
    assert (panel.goal.gui["x"].value, panel.goal.gui["y"].value, panel.goal.gui["psi"].value) == (1.25, -0.5, 0.7854)


def test_the_controls_are_generated_from_the_parameter_definitions(live_panel) -> None:
    import dataclasses

    from smr_viz.model import Posture, State, field_range
    from smr_viz.params import CONTROLLER_MODES, POSTURE_SIGNS, Gains, RobotParams, field_spec

    panel = live_panel[0]
    for record, cls, spec in (
        (panel.gains, Gains, field_spec),
        (panel.robot, RobotParams, field_spec),
        (panel.goal, Posture, field_range),
        (panel.initial, State, field_range),
    ):
        assert set(record.gui) <= {f.name for f in dataclasses.fields(cls)}
        for name, handle in record.gui.items():
            s = spec(cls, name)
            assert handle.label.startswith(s.label) and (s.unit in handle.label)
            assert handle.min <= s.ui_min or handle.min is None
    assert set(panel.gains.gui) == {f.name for f in dataclasses.fields(Gains)}
    assert set(panel.robot.gui) == {f.name for f in dataclasses.fields(RobotParams)}
    assert tuple(panel.gui_controller.options) == CONTROLLER_MODES
    assert tuple(panel.gui_sign.options) == POSTURE_SIGNS
    assert panel.read_gains() == Gains() and panel.read_robot() == RobotParams()


def test_the_panel_says_when_the_saturation_aware_layer_is_outside_where_it_holds() -> None:
    """Trust issue, item 14: with the layer on and a setup where it is not expected to hold (here a barely damped
    balance loop, sigma at the edge of its interval), the status line and a warning beside the saturation controls
    say why in one sentence; back inside the region, or with plain clipping, the warning goes."""
    from smr_viz.app.app import STATUS_EVERY
    from smr_viz.app.loop import Change, SetConfig

    ticks = 2 * STATUS_EVERY  # the status is shown every STATUS_EVERY frames
    scn = load_scenario("switching-saturated")
    session = Session(FakeScene(), FakeGui(), scn, lambda t, b: None)
    loop, panel = session.loop, session.panel
    loop.post(SetConfig(scn.config.replace(saturation="aware")))
    loop.run_ticks(ticks)
    assert not panel.gui_layer_note.visible and "saturation-aware layer" not in panel.gui_status.content
    loop.post(Change("gains", (("sigma", -0.76),)))
    frame = loop.run_ticks(ticks)
    assert frame.layer_note.startswith(
        "The saturation-aware layer is not expected to reach the goal here: barely damped"
    )
    assert panel.gui_layer_note.visible and frame.layer_note in panel.gui_layer_note.content
    assert frame.layer_note in panel.gui_status.content
    loop.post(SetConfig(scn.config.replace(saturation="clip")))
    loop.run_ticks(ticks)
    assert not panel.gui_layer_note.visible and "saturation-aware layer" not in panel.gui_status.content


# ---- issue 11's words and actions, through a session on the fakes -----------------------------------------------
def _settle(loop: Any, ticks: int = 40) -> Any:
    """Run the loop until the stability readout is computed (it is asked for in the background)."""
    import time

    frame = loop.run_ticks(1)
    deadline = time.monotonic() + 60
    while frame.stable_status == "computing" and time.monotonic() < deadline:
        time.sleep(0.05)
        frame = loop.run_ticks(1)
    return loop.run_ticks(ticks)


def test_the_undamped_fig2_loop_is_called_stable_not_asymptotically_and_not_warned_about() -> None:
    from smr_viz.app.loop import Change

    session = Session(FakeScene(), FakeGui(), load_scenario("free-oscillation"), lambda t, b: None)
    panel = session.panel
    frame = _settle(session.loop)
    assert frame.verdict is not None and frame.verdict.kind != "unstable"
    text = panel.gui_sigma_info.content
    assert "stable, but not asymptotically" in text and "E_c is conserved" in text, text
    assert not panel.gui_warning.visible and "Warning" not in panel.gui_warning.content
    session.loop.post(Change("gains", (("sigma", -4.0),)))  # outside eq. 17's interval: unstable, warned
    _settle(session.loop)
    assert panel.gui_warning.visible and "**Warning:**" in panel.gui_warning.content
    assert "unstable" in panel.gui_warning.content


def test_picking_the_running_scenario_again_restarts_it() -> None:
    from app_fakes import Event

    scn = load_scenario("switching")
    session = Session(FakeScene(), FakeGui(), scn, lambda t, b: None)
    loop, panel = session.loop, session.panel
    loop.post(SetSpeed(10.0))
    frame = loop.run_ticks(30)
    assert frame.t > 1.0
    panel.gui_preset.value = scn.name  # the plain entry, not "switching (running)"
    panel._preset(Event())
    frame = loop.run_ticks(1)
    assert frame.t < 0.2, frame.t  # started again from t = 0


def test_a_typed_start_of_the_region_starts_a_run_from_that_state_at_the_goal() -> None:
    import asyncio

    from app_fakes import Event

    scn = load_scenario("parallel-parking")
    session = Session(FakeScene(), FakeGui(), scn, lambda t, b: None)
    loop, analysis = session.loop, session.panel.analysis
    loop.run_ticks(5)
    analysis.gui_start_theta.value = 0.4
    analysis.gui_start_rate.value = -1.5
    asyncio.run(analysis._clicked_run_from(Event()))
    loop.run_ticks(1)
    first = loop.sim.history.rows()[0]
    goal = scn.goal
    assert first[0] == 0.0
    assert (first[1], first[2], first[3]) == (goal.x, goal.y, goal.psi)  # x, y, psi at the goal
    assert first[5] == 0.4 and first[8] == -1.5  # theta, theta_dot as typed
    assert first[6] == 0.0 and first[7] == 0.0  # at rest otherwise
