"""The timeline in the browser: the Timeline folder (scrub, play back, back to live, branch) and the old run's
ghost in the scene. They only send what the frames carry (:mod:`smr_viz.app.timeline`) and post commands.

The time slider spans the recording (its first instant to the live end, at least the last
:data:`~smr_viz.app.timeline.RECORD_WINDOW` s). Moving it posts a :class:`~smr_viz.app.timeline.Scrub`: the live
run pauses and the robot, the trail and a cursor in every time chart show that instant. While a client drags it,
the server does not write the slider (its value would fight the thumb) until the frames show the instant it asked
for. **Play** plays the recording back at the replay speed; **Back to live** ends the replay; **Branch from here**
restarts the simulation from the instant shown with the settings now in force and keeps the old run as a faded
ghost: a translucent robot on the old path, in step with the new run's time, and dashed series in the charts.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ..params import RobotParams
from .controls import as_number, click_check, explain_html, from_client, shown, within_check
from .frames import TRAIL_SEGMENTS, quat_mul, quat_pitch, quat_yaw
from .guard import Check
from .loop import Command, Frame
from .scene import marker_mesh
from .timeline import PLAY_RANGE, RECORD_WINDOW, BackToLive, Branch, ForgetGhost, HoldReplay, Play, Scrub

__all__ = ["TimelinePanel", "GhostScene", "GHOST_COLOR", "SCRUB_HOLD"]

GHOST_COLOR = (235, 125, 50)  # the old run: orange, faded
SCRUB_HOLD = 1.0  # s after a client moved the slider during which the server does not write it (unless it arrived)
SLIDER_STEP = 0.01  # s: the recording's row interval at the default dt and sampling
# s of wall time: while live, the slider's range and value are re-sent at most this often (each write re-renders
# the slider in the browser, and a number being typed into its box then); at once when the end moved back
LIVE_EVERY = 1.0


def _round(t: float) -> float:
    return round(t / SLIDER_STEP) * SLIDER_STEP


class TimelinePanel:
    """The Timeline folder's controls (built in the current GUI container) and what they post."""

    def __init__(self, gui: Any, post: Callable[[Command], None], note: Callable[[Any, str], None]) -> None:
        self._gui = gui
        self._post = post
        self._note = note  # (client, why): tell a client its value was not accepted
        self._held_until = -math.inf  # the server leaves the slider alone until then (a client is dragging it)
        self._asked: float | None = None  # the instant a client asked for last
        self._live_at = -math.inf  # when the slider was last written while live
        self._shown: dict[str, object] = {}
        self.gui_status = gui.add_markdown("**live**")
        self.gui_time = gui.add_slider(
            "time [s]", min=0.0, max=RECORD_WINDOW, step=SLIDER_STEP, initial_value=0.0,
            hint="drag to show an earlier instant of the run (the live run pauses)",
        )  # fmt: skip
        gui.add_html(
            explain_html(
                f"Drag to go back in time (the last {RECORD_WINDOW:g} s or more are kept): the robot and a "
                "cursor in every plot show that instant."
            )
        )
        self.gui_play = gui.add_button("Play", hint="play the recording back from the instant shown")
        self.gui_speed = gui.add_slider(
            "replay speed [x]", min=PLAY_RANGE[0], max=PLAY_RANGE[1], step=0.05, initial_value=1.0,
            hint="recorded seconds per wall-clock second of the playback",
        )  # fmt: skip
        self.gui_live = gui.add_button("Back to live", hint="end the replay: the run goes on from where it was")
        self.gui_branch = gui.add_button(
            "Branch from here",
            hint="restart the simulation from the instant shown, with the settings now in force",
        )
        gui.add_html(
            explain_html(
                "Branch from here: change a gain, then restart from this instant with it. The old run stays as an "
                "orange ghost (dashed in the plots) to compare against."
            )
        )
        self.gui_forget = gui.add_button("Forget the old run", hint="remove the ghost of the run branched from")
        self.gui_forget.visible = False
        self._wire()

    # ---- GUI -> mailbox ----------------------------------------------------------------------------------
    def _send(self, make: Callable[[], Command], client: Any) -> None:
        try:
            self._post(make())
        except ValueError as e:
            self._note(client, str(e))

    def _wire(self) -> None:
        self.gui_time.on_update(from_client(self._scrubbed))
        self.gui_play.on_click(from_client(self._play))
        self.gui_speed.on_update(from_client(self._speed_changed))
        self.gui_live.on_click(from_client(lambda _e: self._post(BackToLive())))
        self.gui_branch.on_click(from_client(lambda _e: self._post(Branch())))
        self.gui_forget.on_click(from_client(lambda _e: self._post(ForgetGhost())))

    def _scrubbed(self, event: Any) -> None:
        t = float(self.gui_time.value)
        self._held_until = time.monotonic() + SCRUB_HOLD
        self._asked = t
        self._send(lambda: Scrub(t), event.client)

    def _play(self, event: Any) -> None:
        if self.gui_play.label == "Hold":
            self._post(HoldReplay())
        else:
            self._send(lambda: Play(float(self.gui_speed.value)), event.client)

    def _speed_changed(self, event: Any) -> None:
        if self.gui_play.label == "Hold":  # playing: at the new speed
            self._send(lambda: Play(float(self.gui_speed.value)), event.client)

    # ---- what a client may send ----------------------------------------------------------------------------
    def _time_check(self, raw: Any) -> float:
        v = as_number(raw)
        lo, hi = float(self.gui_time.min), float(self.gui_time.max)
        if isinstance(v, bool) or not isinstance(v, float) or not math.isfinite(v) or not lo - 1e-9 <= v <= hi + 1e-9:
            raise ValueError(
                f"time = {shown(raw)} is not allowed; choose an instant of the recording, {lo:g} to {hi:g} s"
            )
        return v

    def checks(self) -> list[tuple[Any, Check]]:
        buttons = (self.gui_play, self.gui_live, self.gui_branch, self.gui_forget)
        return [
            (self.gui_time, self._time_check),
            (self.gui_speed, within_check("replay speed", PLAY_RANGE[0], PLAY_RANGE[1], "x")),
            *((h, click_check(h.label)) for h in buttons),
        ]

    # ---- loop -> GUI (a few times a second) --------------------------------------------------------------
    def _set(self, key: str, handle: Any, attr: str, value: object) -> None:
        if self._shown.get(key) != value:
            self._shown[key] = value
            setattr(handle, attr, value)

    def show(self, frame: Frame) -> None:
        tl = frame.timeline
        if tl is None:
            return
        start, end = _round(tl.start), _round(tl.end)
        if tl.replaying:
            cursor = _round(tl.cursor)
            words = "playing back" if tl.playing else "replay"
            status = (
                f"**{words}** at t = {tl.cursor:.2f} s · recorded {tl.start:.1f} to {tl.end:.1f} s (live run paused)"
            )
        else:
            cursor = end
            status = f"**live** at t = {tl.cursor:.2f} s · recorded {tl.start:.1f} to {tl.end:.1f} s"
        if tl.ghost is not None:
            status += f"  \nold run (orange) branched at t = {tl.ghost.branched_at:.2f} s"
        self._set("status", self.gui_status, "content", status)
        held = time.monotonic() < self._held_until
        arrived = self._asked is not None and tl.replaying and abs(tl.cursor - self._asked) <= SLIDER_STEP
        if arrived:
            self._asked, self._held_until, held = None, -math.inf, False
        last_max = self._shown.get("max")
        now = time.monotonic()
        stale = not isinstance(last_max, float) or end < last_max or now - self._live_at >= LIVE_EVERY
        if not held and (tl.replaying or stale):
            self._live_at = now
            hi = max(end, start + SLIDER_STEP)
            self._set("max", self.gui_time, "max", hi)  # the range only moves on: the new end first
            self._set("min", self.gui_time, "min", start)
            self._set("value", self.gui_time, "value", min(max(cursor, start), hi))
        self._set("play", self.gui_play, "label", "Hold" if tl.playing else "Play")
        self._set("forget", self.gui_forget, "visible", tl.ghost is not None)


class GhostScene:
    """The old run kept at a branch, in the scene: its path (a faded trail) and a translucent robot posed where the
    old run was at the frame's instant (hidden where it was not recorded)."""

    def __init__(self, scene: Any, robot: RobotParams, *, prefix: str = "") -> None:
        self._scene = scene
        self._prefix = prefix
        self._robot: RobotParams | None = None
        self._number = 0
        self._shown = False
        self._pose: tuple[float, ...] | None = None
        self._colors = np.tile(np.array(GHOST_COLOR, dtype=np.uint8), (TRAIL_SEGMENTS, 2, 1))
        self.trail = scene.add_line_segments(
            f"{prefix}/ghost/trail", np.zeros((TRAIL_SEGMENTS, 2, 3), dtype=np.float32), self._colors,
            thickness=0.02, visible=False,
        )  # fmt: skip
        self.robot: Any = None
        self._build(robot)

    def _build(self, robot: RobotParams) -> None:
        if self.robot is not None:
            self.robot.remove()
        g = marker_mesh(robot)
        self.robot = self._scene.add_mesh_simple(
            f"{self._prefix}/ghost/robot", np.asarray(g.vertices, dtype=np.float32),
            np.asarray(g.faces, dtype=np.uint32), color=GHOST_COLOR, opacity=0.45, cast_shadow=False,
            receive_shadow=False, visible=False,
        )  # fmt: skip
        self._robot = robot
        self._pose = None

    def update(self, frame: Frame) -> None:
        """Per frame: cheap when there is no ghost (one attribute read)."""
        tl = frame.timeline
        ghost = tl.ghost if tl is not None else None
        if ghost is None:
            if self._shown:
                self._shown = False
                self.trail.visible = False
                self.robot.visible = False
            return
        if frame.robot != self._robot:
            self._build(frame.robot)
        if ghost.number != self._number:
            self._number = ghost.number
            self.trail.points = ghost.trail
        if not self._shown:
            self._shown = True
            self.trail.visible = True
        state = ghost.state
        if state is None:
            if self.robot.visible:
                self.robot.visible = False
            return
        x, y, psi, _varphi, theta = (float(v) for v in state[:5])
        pose = (round(x, 4), round(y, 4), round(psi, 3), round(theta, 3))
        if pose != self._pose:
            self._pose = pose
            self.robot.position = (x, y, frame.robot.r)
            self.robot.wxyz = tuple(float(v) for v in quat_mul(quat_yaw(psi), quat_pitch(theta)))
        if not self.robot.visible:
            self.robot.visible = True
