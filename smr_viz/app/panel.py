"""The control panel of one robot (viser GUI, folders).

Every slider and number box is generated from the field metadata in
:mod:`smr_viz.params` (``field_spec``: label, unit, allowed range, slider range),
so there is no second table of ranges here. Callbacks only read the GUI and post
commands to the robot's :class:`~smr_viz.app.loop.SimLoop`; each callback posts the
whole object it belongs to (all gains, the whole config, ...), rebuilt from the
current GUI values, so the order in which callbacks run does not matter.
Callbacks are ``async def``: viser runs them in order on its event loop.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

from ..model import Posture, State
from ..params import U_MAX_SPEC, Gains, RobotParams, SimConfig, field_spec
from ..scenarios import Scenario, ScenarioError, bundled_scenarios, load_scenario
from .loop import (
    SPEED_RANGE,
    Command,
    Frame,
    Kick,
    LoadScenario,
    Reset,
    SetConfig,
    SetGains,
    SetGoal,
    SetInitial,
    SetPaused,
    SetRobot,
    SetSpeed,
    Step,
)
from .plots import Plots
from .scene import RobotScene
from .senders import markdown_sender

__all__ = ["Panel", "yaw_of", "fmt_interval"]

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


def fmt_interval(iv: tuple[float, float] | None) -> str:
    if iv is None:
        return "none (no sigma gives an asymptotically stable upright for these gains)"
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
        presets: list[str] | None = None,
    ) -> None:
        self._gui = gui
        self._post = post
        self._scene = scene
        self._scenario = scenario
        self._shown: dict[str, Any] = {}
        self._md_send: dict[str, Callable[[str], None]] = {}
        self._last_paused = False  # what the user last asked for (or the loop last reported)
        self._frame_paused = False
        self.presets = presets if presets is not None else bundled_scenarios()
        if scenario.name not in self.presets:
            self.presets = [*self.presets, scenario.name]
        self._custom = {scenario.name: scenario}
        self._build(scenario)

    # ---- construction -------------------------------------------------------------------
    def _slider(self, cls: type, name: str, value: float) -> Any:
        s = field_spec(cls, name)
        lo, hi = min(s.ui_min, value), max(s.ui_max, value)
        unit = f" [{s.unit}]" if s.unit else ""
        return self._gui.add_slider(
            f"{s.label}{unit}" if unit else s.label, min=lo, max=hi, step=s.step, initial_value=float(value),
            hint=f"{s.doc}; allowed {s.allowed()}",
        )  # fmt: skip

    def _number(self, cls: type, name: str, value: float) -> Any:
        s = field_spec(cls, name)
        unit = f" [{s.unit}]" if s.unit else ""
        return self._gui.add_number(
            f"{s.label}{unit}", float(value), min=s.ui_min if s.ui_min <= value else None,
            max=s.ui_max if s.ui_max >= value else None, step=s.step, hint=f"{s.doc}; allowed {s.allowed()}",
        )  # fmt: skip

    def _build(self, scn: Scenario) -> None:
        gui = self._gui
        cfg = scn.config
        self.status = gui.add_markdown("starting ...")
        self.warning = gui.add_markdown("", visible=False)
        self.pause = gui.add_button("Pause", hint="pause or resume the simulation")
        self.step = gui.add_button("Step", hint="advance 10 ms of simulated time")
        self.reset = gui.add_button(
            "Reset", hint="back to the initial conditions (applies robot parameters and initial conditions)"
        )
        self.speed = gui.add_slider(
            "speed (x real time)", min=SPEED_RANGE[0], max=SPEED_RANGE[1], step=0.1, initial_value=1.0,
            marks=(0.1, 1.0, 5.0, 10.0), hint="simulated seconds per wall-clock second",
        )  # fmt: skip
        self.push_size = gui.add_slider(
            "push size [rad/s]",
            min=-5.0,
            max=5.0,
            step=0.1,
            initial_value=1.0,
            hint="the pitch-rate impulse theta_dot += size",
        )
        self.push = gui.add_button("Push", hint="kick the body: add the push size to theta_dot, now")

        with gui.add_folder("Scenario"):
            self.preset = gui.add_dropdown(
                "preset", self.presets, initial_value=scn.name, hint="load a bundled scenario (restarts the run)"
            )
            self.description = gui.add_markdown(scn.description or "")

        g = scn.gains
        self.gains: dict[str, Any] = {}
        with gui.add_folder("Balance (eqs. 10-19)"):
            self.gains["sigma"] = self._slider(Gains, "sigma", g.sigma)
            self.sigma_info = gui.add_markdown("")
            for name in ("k_c", "k_d"):
                self.gains[name] = self._slider(Gains, name, getattr(g, name))
        with gui.add_folder("Posture (eqs. 21-28)"):
            self.gains["kappa"] = self._slider(Gains, "kappa", g.kappa)
            self.kappa_info = gui.add_markdown("")
            for name in ("k_b", "k_F"):
                self.gains[name] = self._slider(Gains, name, getattr(g, name))
            self.controller = gui.add_dropdown(
                "controller",
                ("full", "balance", "none"),
                initial_value=cfg.controller,
                hint="full = u_s + posture; balance = u_s only; none = no input",
            )
            self.sign = gui.add_dropdown(
                "posture torque sign", ("working", "printed"), initial_value=cfg.posture_sign,
                hint="working: u1 = u_s - u_b1; printed: u1 = u_s + u_b1 as in the paper (drives the robot away; docs/paper-notes.md)",
            )  # fmt: skip
        with gui.add_folder("Saturation"):
            self.bounded = gui.add_checkbox("bound the inputs", cfg.u_max is not None, hint="|u1|, |u2| <= u_max")
            self.u_max = self._u_max_slider(cfg.u_max)
            self.aware = gui.add_checkbox(
                "saturation-aware",
                cfg.saturation == "aware",
                hint="SimConfig.saturation = aware: governed velocity reference, balance in the moving frame (docs/bounded.md)",
            )
            self.budget = gui.add_markdown("")
            self.sweep = gui.add_button(
                "sweep u_max 2 3 5 10 20", hint="run this setup with clip and aware for each bound (smr_viz.sweep)"
            )
            self.sweep_table = gui.add_markdown("")
        with gui.add_folder("Goal posture"):
            self.goal = {
                "psi": gui.add_number("goal psi [rad]", scn.goal.psi, step=0.01),
                "x": gui.add_number("goal x [m]", scn.goal.x, step=0.01),
                "y": gui.add_number("goal y [m]", scn.goal.y, step=0.01),
            }
            self.gizmo = gui.add_checkbox(
                "goal gizmo", True, hint="drag the goal in the scene (planar translation and yaw)"
            )
        with gui.add_folder("Initial conditions (apply on Reset)"):
            init = scn.initial
            self.initial = {
                "psi": gui.add_number("psi0 [rad]", init.psi, step=0.01),
                "x": gui.add_number("x0 [m]", init.x, step=0.01),
                "y": gui.add_number("y0 [m]", init.y, step=0.01),
                "theta": gui.add_number("theta0 [rad]", init.theta, step=0.01),
            }
        with gui.add_folder("Robot parameters (apply on Reset)", expand_by_default=False):
            gui.add_markdown("Changes take effect when you press **Reset**.")
            self.robot = {
                f.name: self._number(RobotParams, f.name, getattr(scn.robot, f.name))
                for f in dataclasses.fields(RobotParams)
            }
        with gui.add_folder("View"):
            self.ghosts = gui.add_checkbox(
                "robot-like markers", True, hint="ghost poses left along the path at a fixed interval"
            )
            self.ghost_interval = gui.add_slider("marker interval [s]", min=0.25, max=5.0, step=0.25, initial_value=1.0)
            self.trail = gui.add_checkbox("trail", True)
            self.show_tau = gui.add_checkbox(
                "plot tau1, tau2", False, hint="wheel torques, right (tau1), left (tau2): u1/2 +- (r/l) u2"
            )
        self.plot_panel = gui.add_panel()
        with self.plot_panel.add_tab("Plots (last 20 s)", "chart-line"):
            self.plots = Plots(gui)
        self.plot_panel.dock_left()
        self.plot_panel.set_width(360)
        self._base_config = cfg
        self._wire()
        self._scene.set_goal_pose(scn.goal.psi, scn.goal.x, scn.goal.y)

    def _u_max_slider(self, u_max: float | None) -> Any:
        s = U_MAX_SPEC
        value = 5.0 if u_max is None else u_max
        return self._gui.add_slider(
            f"{s.label} [{s.unit}]", min=min(s.ui_min, value), max=max(s.ui_max, value), step=s.step,
            initial_value=float(value), hint=f"{s.doc}; allowed {s.allowed()}",
        )  # fmt: skip

    # ---- reading the GUI ------------------------------------------------------------------
    def read_gains(self) -> Gains:
        return Gains(**{k: float(h.value) for k, h in self.gains.items()})

    def read_config(self) -> SimConfig:
        return self._base_config.replace(
            u_max=float(self.u_max.value) if self.bounded.value else None,
            controller=self.controller.value,
            posture_sign=self.sign.value,
            saturation="aware" if self.aware.value else "clip",
        )

    def read_goal(self) -> Posture:
        return Posture(**{k: float(h.value) for k, h in self.goal.items()})

    def read_initial(self) -> State:
        return self._scenario.initial.replace(**{k: float(h.value) for k, h in self.initial.items()})

    def read_robot(self) -> RobotParams:
        return RobotParams(**{k: float(h.value) for k, h in self.robot.items()})

    # ---- callbacks: GUI -> mailbox ----------------------------------------------------------
    def _send(self, make: Callable[[], Command], client: Any) -> None:
        try:
            self._post(make())
        except ValueError as e:
            if client is not None:
                client.add_notification("Value not accepted", str(e), color="red", auto_close_seconds=8.0)

    def _wire(self) -> None:
        async def gains(event: Any) -> None:
            self._send(lambda: SetGains(self.read_gains()), event.client)

        for h in self.gains.values():
            h.on_update(gains)

        async def config(event: Any) -> None:
            self._send(lambda: SetConfig(self.read_config()), event.client)

        for h in (self.controller, self.sign, self.bounded, self.u_max, self.aware):
            h.on_update(config)

        async def goal(event: Any) -> None:
            self._send(lambda: SetGoal(self.read_goal()), event.client)
            g = self.read_goal()
            handle = self._scene.goal_handle
            # move the gizmo only for a typed change: the numbers a drag wrote (rounded to 1e-4) match it
            if (
                abs(math.remainder(yaw_of(handle.wxyz) - g.psi, 2 * math.pi)) > 1e-3
                or abs(handle.position[0] - g.x) > 1e-3
                or abs(handle.position[1] - g.y) > 1e-3
            ):
                self._scene.set_goal_pose(g.psi, g.x, g.y)

        for h in self.goal.values():
            h.on_update(goal)

        @self._scene.goal_handle.on_update
        async def dragged(event: Any) -> None:
            handle = event.target
            x, y = float(handle.position[0]), float(handle.position[1])
            psi = yaw_of(handle.wxyz)
            self.goal["x"].value = round(x, 4)
            self.goal["y"].value = round(y, 4)
            self.goal["psi"].value = round(psi, 4)
            self._send(lambda: SetGoal(self.read_goal()), event.client)

        async def gizmo(_: Any) -> None:
            self._scene.goal_handle.visible = bool(self.gizmo.value)

        self.gizmo.on_update(gizmo)

        async def initial(event: Any) -> None:
            self._send(lambda: SetInitial(self.read_initial()), event.client)

        for h in self.initial.values():
            h.on_update(initial)

        async def robot(event: Any) -> None:
            self._send(lambda: SetRobot(self.read_robot()), event.client)

        for h in self.robot.values():
            h.on_update(robot)

        @self.pause.on_click
        async def _(event: Any) -> None:
            want = not self._last_paused
            self._last_paused = want
            self._post(SetPaused(want))
            self.pause.label = "Resume" if want else "Pause"

        @self.step.on_click
        async def _(event: Any) -> None:
            self._last_paused = True
            self._post(SetPaused(True))
            self.pause.label = "Resume"
            self._post(Step(max(1, round(0.01 / self._base_config.dt))))

        @self.reset.on_click
        async def _(event: Any) -> None:
            self._post(Reset())

        @self.sweep.on_click
        async def _(event: Any) -> None:
            import asyncio

            from ..sweep import saturation_sweep, sweep_markdown

            try:
                scn = self._scenario.replace(
                    robot=self.read_robot(), gains=self.read_gains(), config=self.read_config(),
                    initial=self.read_initial(), goal=self.read_goal(),
                )  # fmt: skip
            except ValueError as e:
                self.sweep_table.content = f"cannot sweep: {e}"
                return
            self.sweep.disabled = True
            self.sweep_table.content = "running the sweep ..."
            try:  # off the event loop: ten full runs take a few seconds
                rows = await asyncio.to_thread(saturation_sweep, scn, (2.0, 3.0, 5.0, 10.0, 20.0))
                self.sweep_table.content = f"**{scn.name}**, {scn.config.duration:g} s\n\n" + sweep_markdown(rows)
            finally:
                self.sweep.disabled = False

        @self.speed.on_update
        async def _(event: Any) -> None:
            self._send(lambda: SetSpeed(float(self.speed.value)), event.client)

        @self.push.on_click
        async def _(event: Any) -> None:
            self._send(lambda: Kick(float(self.push_size.value)), event.client)

        @self.preset.on_update
        async def _(event: Any) -> None:
            name = self.preset.value
            if name == self._scenario.name:
                return
            try:
                scn = self._custom.get(name) or load_scenario(name)
            except ScenarioError as e:
                if event.client is not None:
                    event.client.add_notification("Cannot load the scenario", str(e), color="red")
                return
            self.load(scn)

        async def view(_: Any) -> None:
            self._scene.show_ghosts = bool(self.ghosts.value)
            self._scene.show_trail = bool(self.trail.value)
            self._scene.ghost_interval = float(self.ghost_interval.value)

        for h in (self.ghosts, self.trail, self.ghost_interval):
            h.on_update(view)

        @self.show_tau.on_update
        async def _(_: Any) -> None:
            self.plots.set_show_tau(bool(self.show_tau.value))

    def load(self, scn: Scenario) -> None:
        """Show a scenario's values in the GUI and start it in the loop."""
        self._scenario = scn
        self._base_config = scn.config
        self.preset.value = scn.name
        self.description.content = scn.description or ""
        for k, h in self.gains.items():
            self._set(h, getattr(scn.gains, k))
        for k, h in self.goal.items():
            h.value = float(getattr(scn.goal, k))
        for k, h in self.initial.items():
            h.value = float(getattr(scn.initial, k))
        for k, h in self.robot.items():
            h.value = float(getattr(scn.robot, k))
        cfg = scn.config
        self.controller.value = cfg.controller
        self.sign.value = cfg.posture_sign
        self.bounded.value = cfg.u_max is not None
        if cfg.u_max is not None:
            self._set(self.u_max, cfg.u_max)
        self.aware.value = cfg.saturation == "aware"
        self._scene.set_goal_pose(scn.goal.psi, scn.goal.x, scn.goal.y)
        self._post(LoadScenario(scn))

    @staticmethod
    def _set(slider: Any, value: float) -> None:
        if value < slider.min:
            slider.min = value
        if value > slider.max:
            slider.max = value
        slider.value = float(value)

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
        self._show("status", self.status, "  \n".join(lines))
        if frame.paused != self._frame_paused:  # a transition (also an automatic pause on a fall)
            self._frame_paused = frame.paused
            self._last_paused = frame.paused
            self.pause.label = "Resume" if frame.paused else "Pause"

        sigma = frame.gains.sigma
        self._show(
            "sigma",
            self.sigma_info,
            f"stable for these gains (linearization): {fmt_interval(frame.stable)}  \n"
            f"eq. 17 bound (CL law u_c alone): {fmt_interval(frame.eq17)}",
        )
        if frame.sigma_stable:
            warn = ""
        else:
            warn = (
                f"**Warning:** sigma = {sigma:.4g} is outside the stable interval "
                f"({fmt_interval(frame.stable)}): the upright is not asymptotically stable for these gains."
            )
        self._show("warning", self.warning, warn or " ")
        if self.warning.visible != bool(warn):
            self.warning.visible = bool(warn)

        kappa = frame.gains.kappa
        ok = kappa > 2.0
        self._show(
            "kappa",
            self.kappa_info,
            f"paper's condition kappa > 2: {'met' if ok else '**not met**'} (kappa = {kappa:.3g})",
        )

        u1, u2 = frame.inputs
        us = frame.u_s
        umax = frame.config.u_max
        motion = u1 - us
        if umax is None:
            text = f"balance |u_s| = {abs(us):.2f} N m, motion u1 - u_s = {motion:+.2f} N m, u2 = {u2:+.2f} N m (unbounded)"
        else:
            text = (
                f"budget u_max = {umax:.3g} N m: balance |u_s| = {abs(us):.2f} N m ({100 * abs(us) / umax:.0f} %), "
                f"motion gets u1 - u_s = {motion:+.2f} N m ({100 * abs(motion) / umax:.0f} %)"
            )
        self._show("budget", self.budget, text)
