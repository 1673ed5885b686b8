"""The control panel of one robot (viser GUI): status, transport, the parameter folders, the plots.

The parameter inputs are generated from the parameter definitions (:mod:`smr_viz.app.controls`),
one :class:`~smr_viz.app.controls.RecordControls` per record (the gains, the goal, the initial
conditions, the robot), so there is no second table of ranges here; the option dropdowns offer
the choices :mod:`smr_viz.params` lists. Callbacks only post commands to the robot's
:class:`~smr_viz.app.loop.SimLoop`; each input posts a change of its own field, applied by the
loop to the values in force, so a value the simulator refused for one field never rides along
with a later change of another. Callbacks are ``async def``: viser runs them in order on its
event loop. An echo guard (:func:`~smr_viz.app.controls.from_client`) keeps values the server
writes into the inputs (a loaded scenario, a drag of the goal gizmo, a refused value put back)
from posting commands.

Every input has a check (:meth:`Panel.checks`): with a :class:`~smr_viz.app.guard.GuiGuard` the
value a client sends is tried by building the core's object with it before it reaches the input,
and a refused value is sent back to that client as the value in force, with the core's reason.
"""

from __future__ import annotations

import asyncio
import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import Any

from .. import sweep as sweeps
from ..model import Posture, State
from ..params import CONTROLLER_MODES, OPTION_SPECS, POSTURE_SIGNS, U_MAX_SPEC, Gains, RobotParams, SimConfig
from ..scenarios import Scenario
from .analysis_panel import AnalysisPanel
from .camera import CAMERA_MODES, MODE_WORDS, CameraDirector
from .controls import (
    RecordControls,
    as_number,
    click_check,
    explain_html,
    from_client,
    shown,
    switch_check,
    within_check,
)
from .frames import PLOT_WINDOW, PLOT_WINDOWS, ViewSettings
from .guard import NOTE_LIMIT, Check, GuiGuard
from .loop import SPEED_RANGE, Change, Command, Frame, Kick, LoadScenario, Reset, SetPaused, SetSpeed, SetView, Step
from .plots import Plots
from .scene import RobotScene
from .senders import markdown_sender
from .timeline_view import TimelinePanel

__all__ = ["Panel", "yaw_of", "fmt_interval", "current_preset", "MAIN_WIDTH", "SIDE_WIDTH", "START_HERE"]

SWEEP_BOUNDS = (2.0, 3.0, 5.0, 10.0, 20.0)  # N m, the sweep button's u_max values
# Docked widths (px): at 1280 px the 3D view keeps more than half the window (1280 - 330 - 290 - borders)
MAIN_WIDTH = 330  # the controls, docked right
SIDE_WIDTH = 290  # the plots and the analyses, docked left
CURRENT = " (running)"  # the preset dropdown shows the scenario in force as "NAME (running)"
START_HERE = (
    "**First time here?** The robot balances on two wheels and drives to its goal (the green arrow). "
    "Watch it park, then open **Balance** and change **sigma**: the plots on the left show the tilt, and "
    "**Analysis** there shows why it stays up or falls. **Reset** starts again; **Scenario** loads another case."
)
_WINDOW_LABELS = {f"{w:g} s": w for w in PLOT_WINDOWS}


def current_preset(name: str) -> str:
    """The dropdown's entry for the scenario in force (picking a scenario's plain name, even this one, loads it)."""
    return f"{name}{CURRENT}"


_STATE_WORDS = {
    "running": "running",
    "paused": "paused",
    "converged": "converged",
    "fallen": "**fallen**",
    "diverged": "**diverged**",
    "error": "**error**",
}


def yaw_of(wxyz: Any) -> float:
    """The yaw (rotation about +z) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = (float(v) for v in wxyz)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _gizmo_pose(handle: Any) -> tuple[float, float, float] | None:
    """(psi, x, y) of the goal gizmo rounded to 1e-4, or None if what it holds is not a pose."""
    try:
        position = [float(v) for v in handle.position]
        wxyz = [float(v) for v in handle.wxyz]
    except (TypeError, ValueError, OverflowError):
        return None
    norm = math.hypot(*wxyz) if len(wxyz) == 4 else math.nan
    if len(position) != 3 or not (math.isfinite(norm) and norm > 0):
        return None
    return round(yaw_of([q / norm for q in wxyz]), 4), round(position[0], 4), round(position[1], 4)


def _note(client: Any, title: str, body: str) -> None:
    if client is not None:
        client.add_notification(title, body[:NOTE_LIMIT], color="red", auto_close_seconds=8.0)


def fmt_interval(iv: tuple[float, float] | None) -> str:
    if iv is None:
        return "for no sigma"
    lo, hi = iv
    lo_s = "-inf" if lo == -math.inf else f"{lo:.4g}"
    return f"{lo_s} < sigma < {hi:.4g}"


class Panel:
    """Controls, status line and plots of one robot, in ``gui`` (``server.gui`` or ``client.gui``)."""

    def __init__(
        self,
        gui: Any,
        post: Callable[[Command], None],
        scenario: Scenario,
        scene: RobotScene,
        *,
        presets: Mapping[str, Scenario] | None = None,
        guard: GuiGuard | None = None,
        camera: CameraDirector | None = None,
    ) -> None:
        self._gui = gui
        self._guard = guard
        self._camera = camera
        self._post = post
        self._scene = scene
        self._scenario = scenario
        self._sweeping = False
        self._shown: dict[str, Any] = {}
        self._md_send: dict[str, Callable[[str], None]] = {}
        self._last_paused = False  # what the user last asked for (or the loop last reported)
        self._frame_paused = False
        # the scenarios the dropdown offers (loaded once by the server): a client picks a name among them
        self.presets: dict[str, Scenario] = dict(presets or {})
        self.presets.setdefault(scenario.name, scenario)
        self._base_config = scenario.config
        self.gains = RecordControls(Gains, "gains", Gains)
        self.goal = RecordControls(Posture, "goal", Posture)
        self.initial = RecordControls(State, "initial", lambda **kw: self._scenario.initial.replace(**kw))
        self.robot = RecordControls(RobotParams, "robot", RobotParams)
        self._build(scenario)
        self._wire()
        self._scene.set_goal_pose(scenario.goal.psi, scenario.goal.x, scenario.goal.y)
        if guard is not None:
            for handle, check in self.checks():
                guard.check(handle, check)

    # ---- construction -------------------------------------------------------------------
    def _build(self, scn: Scenario) -> None:
        gui = self._gui
        self.gui_status = gui.add_markdown("starting ...")
        self.gui_warning = gui.add_markdown("", visible=False)
        self._build_transport()
        with gui.add_folder("Timeline: replay and branch"):
            self.timeline = TimelinePanel(gui, self._post, lambda client, why: _note(client, "Value not accepted", why))
        with gui.add_folder("Start here"):
            gui.add_markdown(START_HERE)
        with gui.add_folder("Scenario"):
            self.gui_preset = gui.add_dropdown(
                "scenario", self._preset_options(scn.name), initial_value=current_preset(scn.name),
                hint="pick a scenario to start it from the beginning (the one running too)",
            )  # fmt: skip
            self._explain("Pick one to start it from the beginning (pick the running one to restart it).")
            self.gui_description = gui.add_markdown(scn.description or "")
        with gui.add_folder("View"):
            self._build_view()
        with gui.add_folder("Balance (eqs. 10-19)"):
            self.gains.add(gui, scn.gains, ("sigma",))
            self.gui_sigma_info = gui.add_markdown("")
            self.gains.add(gui, scn.gains, ("k_c", "k_d"))
        with gui.add_folder("Posture (eqs. 21-28)"):
            self.gains.add(gui, scn.gains, ("kappa",))
            self.gui_kappa_info = gui.add_markdown("")
            self.gains.add(gui, scn.gains, ("k_b", "k_F"))
            self._build_posture_options(scn.config)
        with gui.add_folder("Motor torque limit"):
            self._build_saturation(scn.config)
        with gui.add_folder("Goal posture"):
            self.goal.add(gui, scn.goal, ("psi", "x", "y"), widget="number")
            self.gui_gizmo = gui.add_checkbox(
                "goal gizmo", True, hint="drag the goal in the scene (planar translation and yaw)"
            )
            self._explain("Drag the arrows or the ring at the goal in the 3D view to move or turn it.")
        with gui.add_folder("Initial conditions (apply on Reset)"):
            self.initial.add(gui, scn.initial, ("psi", "x", "y", "theta"), widget="number")
        with gui.add_folder("Robot parameters (apply on Reset)", expand_by_default=False):
            gui.add_markdown("Changes take effect when you press **Reset**.")
            self.robot.add(gui, scn.robot, [f.name for f in dataclasses.fields(RobotParams)], widget="number")
        self.gui_plot_panel = gui.add_panel()
        with self.gui_plot_panel.add_tab("Plots", "chart-line"):
            self.gui_window = gui.add_dropdown(
                "window", tuple(_WINDOW_LABELS), initial_value=f"{PLOT_WINDOW:g} s",
                hint="how many seconds of the run the time plots show",
            )  # fmt: skip
            self.gui_show_tau = gui.add_checkbox(
                "show \u03c41, \u03c42", False,
                hint="the wheel torques: tau1 (right) = u1/2 + (r/l) u2, tau2 (left) = u1/2 - (r/l) u2",
            )  # fmt: skip
            self._explain(
                "The dashed curves: the torque of the right and the left motor (u1 drives the wheels, u2 turns)."
            )
            self.plots = Plots(gui)
        with self.gui_plot_panel.add_tab("Analysis", "chart-dots"):
            self.analysis = AnalysisPanel(gui, self.plots.add_lyapunov, self.run_from)
        self.gui_plot_panel.dock_left()
        self.gui_plot_panel.set_width(SIDE_WIDTH)
        main = getattr(gui, "main_panel", None)
        if main is not None:
            main.dock_right()
            main.set_width(MAIN_WIDTH)

    def add_view_tab(self, title: str, icon: str | None = None) -> Any:
        """Another tab of the docked view panel, next to Plots and Analysis: ``with panel.add_view_tab("Sweep
        map", "grid-dots"): ...`` builds into it (the layouts keep it reachable like the others)."""
        return self.gui_plot_panel.add_tab(title, icon)

    def _explain(self, text: str, eq: str = "") -> Any:
        """The plain explanation under the control just added."""
        return self._gui.add_html(explain_html(text, eq))

    def _preset_options(self, name: str) -> tuple[str, ...]:
        return (current_preset(name), *self.presets)

    def _build_transport(self) -> None:
        gui = self._gui
        self.gui_pause = gui.add_button("Pause", hint="pause or resume the simulation")
        self.gui_step = gui.add_button("Step", hint="advance 10 ms of simulated time")
        self.gui_reset = gui.add_button(
            "Reset", hint="back to the initial conditions (applies robot parameters and initial conditions)"
        )
        self._explain("Step moves 10 ms on; Reset starts the run again from its initial conditions.")
        self.gui_speed = gui.add_slider(
            "speed [x]", min=SPEED_RANGE[0], max=SPEED_RANGE[1], step=0.1, initial_value=1.0,
            marks=(0.1, 1.0, 5.0, 10.0), hint="simulated seconds per wall-clock second",
        )  # fmt: skip
        self._explain("Simulated seconds per real second: 0.1 is slow motion, 10 fast forward.")
        self.gui_push_size = gui.add_slider(
            "push [rad/s]", min=-5.0, max=5.0, step=0.1, initial_value=1.0,
            hint="the pitch-rate impulse theta_dot += size",
        )  # fmt: skip
        self.gui_push = gui.add_button("Push", hint="kick the body: add the push size to theta_dot, now")
        self._explain("Kicks the body: its tipping rate jumps by this much (positive tips it forwards).")

    def _build_posture_options(self, cfg: SimConfig) -> None:
        gui = self._gui
        spec = OPTION_SPECS["controller"]
        self.gui_controller = gui.add_dropdown(
            spec.label, CONTROLLER_MODES, initial_value=cfg.controller,
            hint="; ".join(f"{k}: {v}" for k, v in spec.choices.items()),
        )  # fmt: skip
        self._explain(f"{spec.explain} " + "; ".join(f"{k}: {v}" for k, v in spec.choices.items()) + ".", spec.eq)
        spec = OPTION_SPECS["posture_sign"]
        self.gui_sign = gui.add_dropdown(
            spec.label, POSTURE_SIGNS, initial_value=cfg.posture_sign,
            hint="; ".join(f"{k}: {v}" for k, v in spec.choices.items()),
        )  # fmt: skip
        self._explain(f"{spec.explain} " + "; ".join(f"{k}: {v}" for k, v in spec.choices.items()) + ".", spec.eq)

    def _build_saturation(self, cfg: SimConfig) -> None:
        gui = self._gui
        s = U_MAX_SPEC
        value = 5.0 if cfg.u_max is None else cfg.u_max
        self.gui_bounded = gui.add_checkbox("bound torque", cfg.u_max is not None, hint="|u1|, |u2| <= u_max")
        self._explain("Tick it to give the motors a limit, as real motors have.")
        self.gui_u_max = gui.add_slider(
            f"{s.label} [{s.unit}]", min=min(s.ui_min, value), max=max(s.ui_max, value), step=s.step,
            initial_value=float(value), hint=f"{s.doc}; allowed {s.allowed()}",
        )  # fmt: skip
        self._explain(s.explain, s.eq)
        spec = OPTION_SPECS["saturation"]
        self.gui_aware = gui.add_checkbox(
            spec.label, cfg.saturation == "aware",
            hint=f"{spec.explain} Off: {spec.choices['clip']}. On: {spec.choices['aware']}.",
        )  # fmt: skip
        self._explain(f"Off: {spec.choices['clip']}. On: {spec.choices['aware']}.")
        self.gui_budget = gui.add_markdown("")
        # why the layer, when on, is outside the region where its reaching the goal holds and was measured
        self.gui_layer_note = gui.add_markdown(" ")
        self.gui_layer_note.visible = False
        self.gui_sweep = gui.add_button(
            "sweep u_max " + " ".join(f"{u:g}" for u in SWEEP_BOUNDS),
            hint="run this setup with and without the saturation-aware layer for each bound",
        )
        self._explain("Runs this setup once per bound, with the torque cut (clip) and with the aware layer.")
        self.gui_sweep_table = gui.add_markdown("")

    def _build_view(self) -> None:
        gui = self._gui
        self.gui_camera = gui.add_dropdown(
            "camera", CAMERA_MODES, initial_value=self._camera.mode if self._camera is not None else "follow",
            hint="; ".join(f"{k}: {v}" for k, v in MODE_WORDS.items()),
        )  # fmt: skip
        self.gui_camera_info = self._explain(self._camera_words("follow"))
        self.gui_markers = gui.add_checkbox("markers", True, hint="poses left along the path at an interval")
        self.gui_marker_interval = gui.add_slider("every [s]", min=0.25, max=5.0, step=0.25, initial_value=1.0)
        self._explain("Ghost robots left along the path every few seconds (never closer than one robot).")
        self.gui_trail = gui.add_checkbox("trail", True)
        self._explain("The path of the last half minute, fading with age.")

    @staticmethod
    def _camera_words(mode: str) -> str:
        return f"{mode}: {MODE_WORDS[mode]}."

    # ---- reading the GUI ------------------------------------------------------------------
    # Each read_* builds the core's object from the inputs, with the values in ``over`` (by field) in
    # place of theirs: how a check tries a value a client sent before it reaches an input.
    def read_gains(self, over: Mapping[str, Any] | None = None) -> Gains:
        return self.gains.read(over)

    def read_goal(self, over: Mapping[str, Any] | None = None) -> Posture:
        return self.goal.read(over)

    def read_initial(self, over: Mapping[str, Any] | None = None) -> State:
        return self.initial.read(over)

    def read_robot(self, over: Mapping[str, Any] | None = None) -> RobotParams:
        return self.robot.read(over)

    def shown_scenario(self) -> Scenario:
        """The scenario in force with the values the inputs show (robot parameters and initial conditions as the
        next reset applies them)."""
        return self._scenario.replace(
            robot=self.read_robot(), gains=self.read_gains(), config=self.read_config(), initial=self.read_initial(),
            goal=self.read_goal(),
        )  # fmt: skip

    def read_config(self, over: Mapping[str, Any] | None = None) -> SimConfig:
        v = {
            "bounded": self.gui_bounded.value,
            "u_max": self.gui_u_max.value,
            "controller": self.gui_controller.value,
            "posture_sign": self.gui_sign.value,
            "aware": self.gui_aware.value,
        } | dict(over or {})
        return self._base_config.replace(
            u_max=v["u_max"] if v["bounded"] else None,
            controller=v["controller"],
            posture_sign=v["posture_sign"],
            saturation="aware" if v["aware"] else "clip",
        )

    def read_view(self, over: Mapping[str, Any] | None = None) -> ViewSettings:
        v = {
            "markers": self.gui_markers.value,
            "marker_interval": self.gui_marker_interval.value,
            "trail": self.gui_trail.value,
            "window": self.gui_window.value,
            "show_tau": self.gui_show_tau.value,
        } | dict(over or {})
        if v["window"] not in _WINDOW_LABELS:
            raise ValueError(f"window {shown(v['window'])} is not offered; choose one of {', '.join(_WINDOW_LABELS)}")
        return ViewSettings(
            markers=bool(v["markers"]), marker_interval=float(v["marker_interval"]), trail=bool(v["trail"]),
            plot_window=_WINDOW_LABELS[v["window"]], show_tau=bool(v["show_tau"]),
        )  # fmt: skip

    # ---- what an input accepts ---------------------------------------------------------------
    def checks(self) -> list[tuple[Any, Check]]:
        """(input, its check) for every input: the value a client sent -> the value to store, or ValueError."""
        checks = [*self.gains.checks(), *self.goal.checks(), *self.initial.checks(), *self.robot.checks()]
        checks += [
            (self.gui_u_max, self._u_max),
            (self.gui_controller, lambda raw: self.read_config({"controller": raw}).controller),
            (self.gui_sign, lambda raw: self.read_config({"posture_sign": raw}).posture_sign),
            (self.gui_speed, lambda raw: SetSpeed(as_number(raw)).speed),
            (self.gui_push_size, within_check("push size", self.gui_push_size.min, self.gui_push_size.max, "rad/s")),
            (
                self.gui_marker_interval,
                within_check("marker interval", self.gui_marker_interval.min, self.gui_marker_interval.max, "s"),
            ),
            (self.gui_preset, self._offered),
            (self.gui_window, lambda raw: self._window(raw)),
            (self.gui_camera, self._camera_mode),
            *self.analysis.checks(),
            *self.timeline.checks(),
        ]
        switches = (
            self.gui_bounded,
            self.gui_aware,
            self.gui_gizmo,
            self.gui_markers,
            self.gui_trail,
            self.gui_show_tau,
        )
        checks += [(h, switch_check(h.label)) for h in switches]
        buttons = (self.gui_pause, self.gui_step, self.gui_reset, self.gui_push, self.gui_sweep)
        checks += [(h, click_check(h.label)) for h in buttons]
        return checks

    def _u_max(self, raw: Any) -> float:
        u_max = self.read_config({"u_max": as_number(raw), "bounded": True}).u_max
        if u_max is None:  # the slider holds a bound; "unbounded" is the checkbox's
            raise ValueError(f"u_max = None is not allowed: {U_MAX_SPEC.doc}; allowed range {U_MAX_SPEC.allowed()}")
        return u_max

    def _offered(self, raw: Any) -> str:
        if isinstance(raw, str) and raw == current_preset(self._scenario.name):
            return raw  # the entry of the scenario in force (picking it changes nothing)
        if not isinstance(raw, str) or raw not in self.presets:
            raise ValueError(f"scenario {shown(raw)} is not offered; choose one of {', '.join(self.presets)}")
        return raw

    @staticmethod
    def _window(raw: Any) -> str:
        if not isinstance(raw, str) or raw not in _WINDOW_LABELS:
            raise ValueError(f"window {shown(raw)} is not offered; choose one of {', '.join(_WINDOW_LABELS)}")
        return raw

    @staticmethod
    def _camera_mode(raw: Any) -> str:
        if not isinstance(raw, str) or raw not in CAMERA_MODES:
            raise ValueError(f"camera {shown(raw)} is not offered; choose one of {', '.join(CAMERA_MODES)}")
        return raw

    # ---- callbacks: GUI -> mailbox ----------------------------------------------------------
    def _send(self, make: Callable[[], Command], client: Any) -> None:
        try:
            self._post(make())
        except ValueError as e:
            _note(client, "Value not accepted", str(e))

    def _config(self, fields: Callable[[], dict[str, Any]]) -> Callable[[Any], Any]:
        return from_client(lambda event: self._send(lambda: Change("config", tuple(fields().items())), event.client))

    def _wire(self) -> None:
        post = self._post
        for record in (self.gains, self.initial, self.robot):
            record.wire(post)
        self.goal.wire(post, after=lambda _name: self._follow_goal())

        def u_max() -> dict[str, Any]:
            return {"u_max": float(self.gui_u_max.value) if self.gui_bounded.value else None}

        self.gui_bounded.on_update(self._config(u_max))
        self.gui_u_max.on_update(self._config(u_max))
        self.gui_controller.on_update(self._config(lambda: {"controller": self.gui_controller.value}))
        self.gui_sign.on_update(self._config(lambda: {"posture_sign": self.gui_sign.value}))
        self.gui_aware.on_update(self._config(lambda: {"saturation": "aware" if self.gui_aware.value else "clip"}))
        self._scene.goal_handle.on_update(from_client(self._dragged))
        self.gui_gizmo.on_update(
            from_client(lambda _: setattr(self._scene.goal_handle, "visible", self.gui_gizmo.value))
        )
        self.gui_pause.on_click(from_client(self._pause))
        self.gui_step.on_click(from_client(self._step))
        self.gui_reset.on_click(from_client(lambda _: post(Reset())))
        self.gui_sweep.on_click(from_client(self._sweep))
        self.gui_speed.on_update(
            from_client(lambda e: self._send(lambda: SetSpeed(float(self.gui_speed.value)), e.client))
        )
        self.gui_push.on_click(from_client(self.push))
        self.gui_preset.on_update(from_client(self._preset))
        for h in (self.gui_markers, self.gui_trail, self.gui_marker_interval, self.gui_window, self.gui_show_tau):
            h.on_update(from_client(lambda e: self._send(lambda: SetView(self.read_view()), e.client)))
        self.gui_camera.on_update(from_client(self._camera_changed))

    def _camera_changed(self, _event: Any) -> None:
        mode = self.gui_camera.value
        if self._camera is not None and mode in CAMERA_MODES:
            self._camera.set_mode(mode)
            self.gui_camera_info.content = explain_html(self._camera_words(mode))

    def run_from(self, theta0: float, theta_dot0: float) -> None:
        """Start a run from tilt theta0 and tilt rate theta_dot0, at the goal and otherwise at rest (the state the
        region of attraction is computed for)."""
        goal = self.read_goal()
        try:
            new = self.read_initial().replace(
                psi=goal.psi, x=goal.x, y=goal.y, varphi=0.0, theta=theta0, psi_dot=0.0, varphi_dot=0.0,
                theta_dot=theta_dot0,
            )  # fmt: skip
        except ValueError:
            return
        self.initial.show(new)  # echo-guarded: posts nothing
        fields = tuple((f.name, float(getattr(new, f.name))) for f in dataclasses.fields(State))
        self._post(Change("initial", fields))
        self._post(Reset())

    def _follow_goal(self) -> None:
        """A typed goal moves the gizmo (a dragged one is already there: the numbers match it, rounded)."""
        g = self.read_goal()
        pose = _gizmo_pose(self._scene.goal_handle)
        if pose != (round(g.psi, 4), round(g.x, 4), round(g.y, 4)):
            self._scene.set_goal_pose(g.psi, g.x, g.y, force=pose is None)

    async def _dragged(self, event: Any) -> None:
        pose = _gizmo_pose(event.target)  # what the client sent, as viser stored it
        try:
            if pose is None:
                raise ValueError("the goal gizmo sent a pose that is not three coordinates and a rotation")
            Posture(psi=pose[0], x=pose[1], y=pose[2])
        except ValueError as e:
            g = self.read_goal()  # the goal in force: put the gizmo back on it
            self._scene.set_goal_pose(g.psi, g.x, g.y, force=True)
            _note(event.client, "Value not accepted", str(e))
            return
        psi, x, y = pose
        self.goal.show(Posture(psi=psi, x=x, y=y))  # echo-guarded: posts nothing
        self._send(lambda: Change("goal", (("psi", psi), ("x", x), ("y", y))), event.client)

    # ---- the transport's actions (its buttons, and the hotkeys of smr_viz.app.push) ----------------------------
    def post(self, command: Command) -> None:
        self._post(command)

    def toggle_pause(self, event: Any) -> None:
        self._pause(event)

    def step(self, event: Any) -> None:
        self._step(event)

    def push(self, event: Any) -> None:
        """A push by the push slider's size."""
        self._send(lambda: Kick(float(self.gui_push_size.value)), getattr(event, "client", None))

    def _pause(self, _event: Any) -> None:
        want = not self._last_paused
        self._last_paused = want
        self._post(SetPaused(want))
        self.gui_pause.label = "Resume" if want else "Pause"

    def _step(self, _event: Any) -> None:
        self._last_paused = True
        self._post(SetPaused(True))
        self.gui_pause.label = "Resume"
        self._post(Step(max(1, round(0.01 / self._base_config.dt))))

    async def _sweep(self, event: Any) -> None:
        if self._sweeping:  # one sweep at a time (the button is disabled meanwhile; a client can click anyway)
            _note(event.client, "Value not accepted", "a sweep is running; wait for its table")
            return
        try:
            scn = self._scenario.replace(
                robot=self.read_robot(), gains=self.read_gains(), config=self.read_config(),
                initial=self.read_initial(), goal=self.read_goal(),
            )  # fmt: skip
        except ValueError as e:
            self.gui_sweep_table.content = f"cannot sweep: {e}"
            return
        self._sweeping = True
        self.gui_sweep.disabled = True
        self.gui_sweep_table.content = "running the sweep ..."
        try:  # off the event loop: ten full runs take a few seconds
            rows = await asyncio.to_thread(sweeps.saturation_sweep, scn, SWEEP_BOUNDS)
            self.gui_sweep_table.content = f"**{scn.name}**, {scn.config.duration:g} s\n\n" + sweeps.sweep_markdown(
                rows
            )
        except Exception as e:  # the sweep's simulators refused this setup
            self.gui_sweep_table.content = f"cannot sweep: {type(e).__name__}: {e}"
        finally:
            self._sweeping = False
            self.gui_sweep.disabled = False

    def _preset(self, event: Any) -> None:
        name = self.gui_preset.value
        if name == current_preset(self._scenario.name):
            return  # the entry of the one in force: nothing to do
        try:
            scn = self.presets[self._offered(name)]
        except ValueError as e:  # not offered (viser does not hold a dropdown to its options)
            self.gui_preset.value = current_preset(self._scenario.name)
            _note(event.client, "Value not accepted", str(e))
            return
        self.load(scn)

    # ---- showing values in force ---------------------------------------------------------------
    def _show_config(self, cfg: SimConfig) -> None:
        self._base_config = cfg
        self.gui_controller.value = cfg.controller
        self.gui_sign.value = cfg.posture_sign
        self.gui_bounded.value = cfg.u_max is not None
        if cfg.u_max is not None:
            if cfg.u_max > self.gui_u_max.max:
                self.gui_u_max.max = cfg.u_max
            if cfg.u_max < self.gui_u_max.min:
                self.gui_u_max.min = cfg.u_max
            self.gui_u_max.value = cfg.u_max
        self.gui_aware.value = cfg.saturation == "aware"

    def load(self, scn: Scenario) -> None:
        """Show a scenario's values in the GUI and start it in the loop."""
        self._scenario = scn
        self._show_preset(scn.name)
        self.gui_description.content = scn.description or ""
        self.show_values(scn)
        self._post(LoadScenario(scn))

    def show_values(self, scn: Scenario) -> None:
        """Show a scenario's parameter values in the inputs without loading it (posts nothing; the caller posts
        the commands that set them, e.g. a lesson's "show me", smr_viz.app.lessons_tab)."""
        self.gains.show(scn.gains)
        self.goal.show(scn.goal)
        self.initial.show(scn.initial)
        self.robot.show(scn.robot)
        self._show_config(scn.config)
        self._scene.set_goal_pose(scn.goal.psi, scn.goal.x, scn.goal.y)

    def _show_preset(self, name: str) -> None:
        """The dropdown shows "NAME (running)" over every scenario's plain name, so that picking NAME, even the
        one running, restarts it (a dropdown tells nothing when its current entry is picked again)."""
        options = self._preset_options(name)
        if tuple(self.gui_preset.options) != options:
            self.gui_preset.options = options
        self.gui_preset.value = current_preset(name)

    def resync(self, frame: Frame) -> None:
        """Show the values in force again (the simulator refused a command the inputs had taken)."""
        if frame.scenario != self._scenario.name and frame.scenario in self.presets:
            self._scenario = self.presets[frame.scenario]
            self._show_preset(frame.scenario)
            self.gui_description.content = self._scenario.description or ""
        self.gains.show(frame.gains)
        self._show_config(frame.config)
        self.goal.show(frame.goal)
        self._scene.set_goal_pose(frame.goal.psi, frame.goal.x, frame.goal.y)
        self.initial.show(frame.next_initial)
        self.robot.show(frame.next_robot)

    # ---- loop -> GUI (status) ------------------------------------------------------------------
    def _show(self, key: str, handle: Any, content: str) -> None:
        if self._shown.get(key) != content:
            self._shown[key] = content
            send = self._md_send.get(key)
            if send is None:
                send = self._md_send[key] = markdown_sender(handle)
            send(content)

    def show(self, frame: Frame) -> None:
        """Status line, stability readouts and the torque budget from a frame (cheap; call at a few Hz)."""
        self._show("status", self.gui_status, _status_text(frame))
        self.timeline.show(frame)
        if frame.paused != self._frame_paused:  # a transition (also an automatic pause on a fall)
            self._frame_paused = frame.paused
            self._last_paused = frame.paused
            self.gui_pause.label = "Resume" if frame.paused else "Pause"
        self._show("sigma", self.gui_sigma_info, _sigma_text(frame))
        warn = _sigma_warning(frame)
        self._show("warning", self.gui_warning, warn or " ")
        if self.gui_warning.visible != bool(warn):
            self.gui_warning.visible = bool(warn)
        kappa = frame.gains.kappa
        self._show(
            "kappa",
            self.gui_kappa_info,
            f"paper's condition kappa > 2: {'met' if kappa > 2.0 else '**not met**'} (kappa = {kappa:.3g})",
        )
        self._show("budget", self.gui_budget, _budget_text(frame))
        note = _layer_note_text(frame)
        self._show("layer", self.gui_layer_note, note or " ")
        if self.gui_layer_note.visible != bool(note):
            self.gui_layer_note.visible = bool(note)


def _status_text(frame: Frame) -> str:
    rtf = f"{frame.rtf:.2f}x" if not frame.paused else "-"
    slow = (
        " (**slower than asked**: the machine cannot keep up)"
        if not frame.paused and frame.rtf < 0.8 * frame.speed and frame.t > 1.0
        else ""
    )
    dist, head = frame.error
    lines = [
        f"**{frame.scenario}** · t = {frame.t:.2f} s · {_STATE_WORDS.get(frame.status, frame.status)}",
        f"real-time factor {rtf} of {frame.speed:.1f}x asked{slow}",
        f"posture error {dist:.3f} m, {head:.3f} rad",
    ]
    if frame.status in ("fallen", "diverged", "error"):
        lines.append(f"{frame.message}")
    if frame.pending:
        lines.append(f"pending until Reset: {', '.join(frame.pending)}")
    if frame.substep_note:
        lines.append(frame.substep_note)
    if frame.layer_note:
        lines.append(frame.layer_note)
    if frame.kernels_note:
        lines.append(frame.kernels_note)
    return "  \n".join(lines)


def _layer_note_text(frame: Frame) -> str:
    """The layer's note as a warning next to the saturation controls ('' when there is none)."""
    return f"**Warning:** {frame.layer_note}" if frame.layer_note else ""


def _sigma_text(frame: Frame) -> str:
    if frame.stable_status == "ready":
        stable = fmt_interval(frame.stable)
    elif frame.stable_status == "computing":
        stable = "computing ..."
    else:
        stable = f"cannot be computed for these values ({frame.stable_error[:120]})"
    verdict = frame.verdict
    now = f"Now: {verdict.sentence(frame.gains)}.  \n" if verdict is not None else ""
    return (
        f"{now}Asymptotically stable for these gains: {stable}  \n"
        f"Eq. 17 (energy shaping alone, u_c): {fmt_interval(frame.eq17)}"
    )


def _sigma_warning(frame: Frame) -> str:
    """A warning when the upright is unstable for the gains in force (an undamped, bounded oscillation is
    stable, not asymptotically: said in the readout, not warned about)."""
    verdict = frame.verdict
    if frame.stable_status != "ready" or verdict is None or verdict.kind != "unstable":
        return ""
    where = (
        f"outside the interval where it is ({fmt_interval(frame.stable)})"
        if frame.stable is not None
        else "and no sigma makes it asymptotically stable for these gains"
    )
    return (
        f"**Warning:** with sigma = {frame.gains.sigma:.4g} the upright is unstable for these gains, {where}: "
        "a small swing grows until the body falls."
    )


def _budget_text(frame: Frame) -> str:
    u1, u2 = frame.inputs
    us = frame.u_s
    umax = frame.config.u_max
    motion = u1 - us
    if umax is None:
        return f"balance |u_s| = {abs(us):.2f} N m, motion u1 - u_s = {motion:+.2f} N m, u2 = {u2:+.2f} N m (unbounded)"
    return (
        f"budget u_max = {umax:.3g} N m: balance |u_s| = {abs(us):.2f} N m ({100 * abs(us) / umax:.0f} %), "
        f"motion gets u1 - u_s = {motion:+.2f} N m ({100 * abs(motion) / umax:.0f} %)"
    )
