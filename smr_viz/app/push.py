"""Push the robot with the mouse and steer the run from the keyboard.

**Drag the body.** A left-drag on the robot's body (viser's scene ``on_drag`` on the body's frame, which holds
its meshes) pushes it: at release the pitch rate jumps by :func:`drag_push` of the drag, an impulse on theta_dot
proportional to how far the pointer went along the robot's heading (:data:`PUSH_GAIN` rad/s per metre, forwards
tips the body forwards), at most :data:`PUSH_LIMIT` rad/s either way (the Push slider's range). While the drag
lasts a red arrow in the scene shows the push it will give, with its value; viser draws its own orange line from
the grab point to the pointer. The push is posted as a :class:`~smr_viz.app.loop.Kick`, so it is recorded with
the run (a replay shows it, a branch keeps it, an exported scenario replays it). What a client sends for a drag
(positions, phases) is checked here: anything but finite coordinates is refused with a notification and pushes
nothing.

**Keys** (viser's command palette, ``gui.add_command`` with a hotkey; typing in a number box does not trigger
them): K (and space) pauses or resumes, S steps 10 ms, R resets, P pushes by the Push slider's size. They do what
the buttons do, through the same callbacks. Space is registered as viser documents it (``hotkey="space"``), but
the client of viser 1.1.1 never fires it: in Chromium the keydown (key " ", code "Space") reaches the page, is not
prevented, and no trigger is sent, while P and S are (its Mantine 9.5.1 ``useHotkeys`` does not match " " to
"space"); so K, as in video players, does the same.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .controls import from_client
from .loop import Command, Frame, Kick, Reset
from .scene import RobotScene

__all__ = ["PUSH_GAIN", "PUSH_LIMIT", "ARROW_PER_RAD_S", "HOTKEYS", "drag_push", "BodyPush", "add_hotkeys"]

PUSH_GAIN = 10.0  # rad/s of pitch rate per metre the pointer is dragged along the robot's heading
PUSH_LIMIT = 5.0  # rad/s: the largest push a drag gives, either way (the Push slider's range)
ARROW_PER_RAD_S = 0.1  # m of the push arrow per rad/s of the push (0.5 m at the limit)
ARROW_COLOR = (215, 45, 35)


def _point(value: Any, what: str) -> tuple[float, float, float]:
    """Three finite coordinates (m), or ValueError naming what the client sent."""
    try:
        p = tuple(float(v) for v in value)
    except (TypeError, ValueError, OverflowError):
        p = ()
    if len(p) != 3 or not all(math.isfinite(v) for v in p):
        raise ValueError(f"the drag sent {what} = {value!r:.60}, which is not three finite coordinates in metres")
    return p  # type: ignore[return-value]


def drag_push(start: Sequence[float], end: Sequence[float], psi: float) -> float:
    """The pitch-rate change (rad/s) of a drag of the body from ``start`` to ``end`` (world coordinates, m) with the
    robot heading ``psi`` (rad): PUSH_GAIN times the drag's horizontal component along the heading
    (cos psi, sin psi), clipped to [-PUSH_LIMIT, PUSH_LIMIT]. ValueError for positions that are not three finite
    numbers or a heading that is not finite."""
    a, b = _point(start, "a start"), _point(end, "an end")
    if not math.isfinite(psi):
        raise ValueError(f"the heading psi = {psi!r} is not finite")
    along = (b[0] - a[0]) * math.cos(psi) + (b[1] - a[1]) * math.sin(psi)
    return max(-PUSH_LIMIT, min(PUSH_LIMIT, PUSH_GAIN * along))


class BodyPush:
    """The drag handler on one robot's body and the arrow that shows the push (in that robot's scene)."""

    def __init__(
        self,
        scene: Any,
        robot_scene: RobotScene,
        post: Callable[[Command], None],
        note: Callable[[Any, str], None],
        *,
        prefix: str = "",
    ) -> None:
        self._post = post
        self._note = note  # (client, why)
        self._psi = 0.0  # the heading of the robot shown (set from the frames)
        self.pushes: list[float] = []  # the pushes posted (tests, diagnostics)
        self.arrow = scene.add_arrows(
            f"{prefix}/push/arrow", np.zeros((1, 2, 3), dtype=np.float32), ARROW_COLOR, shaft_radius=0.012,
            head_radius=0.03, head_length=0.06, visible=False,
        )  # fmt: skip
        self.label = scene.add_label(f"{prefix}/push/label", "", font_screen_scale=0.8, visible=False)
        robot_scene.on_rebuild(self._attach)

    def _attach(self, robot_scene: RobotScene) -> None:
        """(Again, for a rebuilt robot) the drag handler on the body."""
        robot_scene.body_handle.on_drag("left")(self.on_drag)

    def update(self, frame: Frame) -> None:
        if frame.finite:
            self._psi = float(frame.state[2])

    async def on_drag(self, event: Any) -> None:
        phase = getattr(event, "phase", None)
        try:
            start = _point(event.start_position, "a start")
            push = drag_push(start, event.end_position, self._psi)
        except ValueError as e:
            self._hide()
            if phase in ("end", "start"):
                self._note(getattr(event, "client", None), str(e))
            return
        if phase == "end":
            self._hide()
            if push != 0.0:
                self.pushes.append(push)
                self._post(Kick(push))
            return
        self._show(start, push)

    def _show(self, start: tuple[float, float, float], push: float) -> None:
        c, s = math.cos(self._psi), math.sin(self._psi)
        length = ARROW_PER_RAD_S * push
        tip = (start[0] + c * length, start[1] + s * length, start[2])
        self.arrow.points = np.array([[start, tip]], dtype=np.float32)
        self.label.position = (tip[0], tip[1], tip[2] + 0.06)
        self.label.text = f"push {push:+.2f} rad/s (at most \u00b1{PUSH_LIMIT:g})"
        if not self.arrow.visible:
            self.arrow.visible = True
            self.label.visible = True

    def _hide(self) -> None:
        if self.arrow.visible:
            self.arrow.visible = False
            self.label.visible = False


# (hotkey, label, what it does): the actions are the panel's button callbacks
HOTKEYS: tuple[tuple[str, str, str], ...] = (
    ("K", "Pause / resume", "pause or resume the run (during a replay: back to the live run)"),
    ("space", "Pause / resume (space)", "the same as K, where the browser's viser client binds space"),
    ("S", "Step", "advance 10 ms (during a replay: the next 10 ms of the recording)"),
    ("R", "Reset", "back to the initial conditions"),
    ("P", "Push", "kick the body by the push size"),
)


def add_hotkeys(gui: Any, panel: Any) -> list[Any]:
    """The commands of HOTKEYS in ``gui``'s command palette, each bound to its key and to the panel's action."""
    actions: dict[str, Callable[[Any], Any]] = {
        "K": panel.toggle_pause,
        "space": panel.toggle_pause,
        "S": panel.step,
        "R": lambda _event: panel.post(Reset()),
        "P": panel.push,
    }
    handles = []
    for key, label, description in HOTKEYS:
        handle = gui.add_command(label, description=description, hotkey=key)
        handle.on_trigger(from_client(actions[key]))
        handles.append(handle)
    return handles
