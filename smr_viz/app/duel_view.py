"""The browser's side of the controller duel and of before / after: two folders, robot B and the previous run in the scene.

**Duel: a second robot.** Tick *add robot B* and pick what B runs: the LQR baseline (``balance=lqr``), other
sigma / kappa / k_d, plain clipping or the saturation-aware layer, the printed sign, or settings typed in
the ``--set`` grammar (``NAME=VALUE ...``). B is drawn in orange beside the blue robot A, each with a label
over it; both start from the initial state, get the same pushes and step on one clock in the robot's loop
(:mod:`smr_viz.app.rival`); the charts draw both (:mod:`smr_viz.app.overlays`) and a table under the controls
gives both runs' summaries with units, read through :func:`smr_viz.duel.metric_rows` (the numbers
``smr-viz compare`` prints). Every value is tried by the core before it reaches an input (the GUI guard): a
refused one is put back and the client told why.

**Before / after.** Tick *keep previous run*: a change of a gain or an option then
starts the run again and the run before it stays, faded, as a path and a pale robot in the scene and as pale
series in the charts, until *clear* (or the box is unticked).

Callbacks only post commands to the robot's loop; :meth:`DuelView.update` (every frame) and
:meth:`DuelView.show` (the status line's rate) only send what the frame holds.
"""

from __future__ import annotations

import dataclasses
import math
import re
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ..duel import metric_rows
from ..metrics import RunMetrics
from ..params import Gains
from ..scenarios import Scenario
from .controls import as_number, click_check, explain_html, from_client, shown, switch_check
from .frames import TRAIL_SEGMENTS, quat_mul, quat_pitch, quat_yaw
from .guard import GuiGuard
from .loop import Command, Frame
from .rival import ClearPrevious, CompareFrame, EndDuel, KeepPrevious, PreviousState, StartDuel, rival_scenario
from .scene import RobotScene, marker_mesh
from .senders import markdown_sender, pose_sender, prop_sender

__all__ = ["DuelView", "RivalScene", "CHOICES", "settings_text", "parse_settings", "metrics_table", "table_cells"]

CHOICES = ("LQR baseline", "other sigma, kappa, k_d", "plain clipping", "saturation-aware", "printed sign", "typed")
_FIXED = {
    "LQR baseline": ("balance=lqr",),
    "plain clipping": ("saturation=clip",),
    "saturation-aware": ("saturation=aware",),
    "printed sign": ("posture_sign=printed",),
}
_WORDS = {
    "LQR baseline": "the LQR baseline in place of the balance law u_s (eq. 19)",
    "plain clipping": "the paper's inputs clipped at u_max",
    "saturation-aware": "the saturation-aware motion layer under u_max",
    "printed sign": "the posture torque with the sign printed in sec. 5.2 (u1 = u_s + u_b1)",
}
B_GAINS = ("sigma", "kappa", "k_d")
MAX_TEXT = 400  # characters of typed settings
RIVAL_BODY = (224, 100, 30, 255)
PREVIOUS_COLOR = (150, 150, 155)  # grey: apart from the trail (blue) and the markers
LABEL_HEIGHT = 0.25  # m above the body's top


def parse_settings(text: Any) -> tuple[str, ...]:
    """Typed settings: NAME=VALUE items separated by spaces or commas (checked by the core afterwards)."""
    if not isinstance(text, str):
        raise ValueError(f"robot B's settings are NAME=VALUE text, got {shown(text)}")
    if len(text) > MAX_TEXT:
        raise ValueError(f"robot B's settings are at most {MAX_TEXT} characters, got {len(text)}")
    return tuple(item for item in re.split(r"[,\s]+", text.strip()) if item)


def settings_text(settings: tuple[str, ...]) -> str:
    return " ".join(settings)


def _fmt(v: float | None) -> str:
    if v is None:
        return "not yet"
    if not math.isfinite(v):
        return "-"
    return f"{v:.4g}"


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def table_cells(line: str) -> list[str]:
    """The cells of one row of :func:`metrics_table` as they read (its escaped pipes unescaped)."""
    parts = re.split(r"(?<!\\)\|", line.strip())
    return [p.strip().replace("\\|", "|") for p in parts[1:-1]]


def metrics_table(a: RunMetrics, b: RunMetrics, label_b: str, status: tuple[str, str]) -> str:
    """The duel's table (Markdown): each summary row of :func:`smr_viz.duel.metric_rows` with its unit, for A and B."""
    lines = [
        f"**A** (blue): the settings in force · **B** (orange): {label_b.removeprefix('B: ')}",
        "",
        "| | unit | A | B |",
        "|---|---|---:|---:|",
        f"| status | | {status[0]} | {status[1]} |",
    ]
    for (_k, label, unit, va), (_k2, _l2, _u2, vb) in zip(metric_rows(a), metric_rows(b), strict=True):
        lines.append(f"| {_cell(label)} | {unit} | {_fmt(va)} | {_fmt(vb)} |")
    lines.append("")
    lines.append("So far in this run; the same numbers as `smr-viz compare` for a whole run (settling: within the band, "
                 "'not yet' until then).")  # fmt: skip
    return "\n".join(lines)


class RivalScene(RobotScene):
    """Robot B in the scene: the robot's meshes with an orange body and trail, no goal and no markers."""

    body_color = RIVAL_BODY
    trail_rgb = (224.0, 89.0, 11.0)
    with_goal = False

    def _build(self, robot: Any) -> None:
        super()._build(robot)
        self._nodes["markers"].visible = False

    def show_trail(self, segments: np.ndarray) -> None:
        self._send["trail"](segments)

    def remove(self) -> None:
        """Remove B's nodes (the robot's frame takes its children along)."""
        for key in ("robot", "trail", "markers"):
            node = self._nodes.get(key)
            if node is not None:
                node.remove()
        self._nodes = {}


class DuelView:
    """The two folders (duel, before / after), robot B's and the previous run's nodes in ``scene``."""

    def __init__(
        self,
        scene: Any,
        gui: Any,
        post: Callable[[Command], None],
        base: Callable[[], Scenario],
        gains: Callable[[], Gains],
        start: Gains,
        *,
        guard: GuiGuard | None = None,
        atomic: Any = None,
        order: float | None = None,
    ) -> None:
        self._scene = scene
        self._post = post
        self._base = base  # the settings the panel shows (in force), as a scenario: B's are tried on top of them
        self._gains = gains
        self._atomic = atomic
        self._rival_scene: RivalScene | None = None
        self._labels: dict[str, Any] = {}
        self._label_text: dict[str, str] = {}
        self._label_send: dict[str, Callable[[tuple[float, ...]], None]] = {}
        self._previous: dict[str, Any] = {}
        self._previous_key: int | None = None
        self._shown: dict[str, str] = {}
        self._md: dict[str, Callable[[str], None]] = {}
        self._asked = -math.inf  # when a StartDuel was last posted (time.monotonic)
        self._metrics: tuple[RunMetrics, RunMetrics] | None = None
        self._build(gui, order, start)
        self._wire()
        if guard is not None:
            for handle, check in self.checks():
                guard.check(handle, check)

    # ---- construction ----------------------------------------------------------------------------------
    def _build(self, gui: Any, order: float | None, g0: Gains) -> None:
        with gui.add_folder("Duel: a second robot", order=order, expand_by_default=False):
            self.gui_duel = gui.add_checkbox(
                "add robot B", False, hint="a second robot in the same scene, from the same start, same pushes"
            )
            gui.add_html(explain_html(
                "Robot B (orange) starts with robot A (blue), gets the same pushes and runs beside it with one "
                "change: pick it below. Both start again when you tick this or change B."
            ))  # fmt: skip
            self.gui_runs = gui.add_dropdown(
                "B runs", CHOICES, initial_value=CHOICES[0], hint="what robot B runs in place of the settings in force"
            )
            self.gui_runs_info = gui.add_html(explain_html(_WORDS[CHOICES[0]]))
            self.gui_b = {
                name: gui.add_number(f"B: {name}", float(getattr(g0, name)), step=0.01, visible=False,
                                     hint=f"robot B's {name} (robot A keeps its own)")
                for name in B_GAINS
            }  # fmt: skip
            self.gui_settings = gui.add_text(
                "B's settings", settings_text(_FIXED[CHOICES[0]]),
                hint="NAME=VALUE ... as smr-viz --set takes them, e.g. sigma=-0.3 k_d=0.8 (not dt or initial.*)",
            )  # fmt: skip
            gui.add_html(explain_html("What B runs, in the words of smr-viz --set: edit it to try any change."))
            self.gui_table = gui.add_markdown(" ")
            self.gui_table.visible = False
        with gui.add_folder("Before / after", order=None if order is None else order + 0.25, expand_by_default=False):
            self.gui_keep = gui.add_checkbox(
                "keep previous run", False,
                hint="a gain or option change restarts the run and keeps the run before it, faded",
            )  # fmt: skip
            gui.add_html(explain_html(
                "Keep the previous run when I change a gain: the change starts the run again and the run before "
                "stays faded (grey in the scene, pale in the plots), so you see what the change did. Reset keeps "
                "it too."
            ))  # fmt: skip
            self.gui_clear = gui.add_button("Clear the previous run", hint="remove the faded run")
            self.gui_previous_info = gui.add_markdown(" ")
            self.gui_previous_info.visible = False

    # ---- what the inputs accept (the core decides) --------------------------------------------------------
    def settings_for(self, choice: str, gains: dict[str, Any] | None = None, text: Any = None) -> tuple[str, ...]:
        """Robot B's settings for ``choice`` (B's gains ``gains``, the typed ``text``: the inputs' unless given)."""
        if choice in _FIXED:
            return _FIXED[choice]
        if choice == "typed":
            return parse_settings(self.gui_settings.value if text is None else text)
        values = {name: h.value for name, h in self.gui_b.items()} | dict(gains or {})
        own = self._gains()
        return tuple(
            f"{name}={float(values[name])!r}" for name in B_GAINS if float(values[name]) != float(getattr(own, name))
        )

    def label_for(self, choice: str, settings: tuple[str, ...]) -> str:
        if choice in _FIXED:
            return f"B: {choice}"
        text = ", ".join(s.replace("=", " = ") for s in settings) or "the same settings as A"
        return f"B: {text}"[:60]

    def _try(self, settings: tuple[str, ...]) -> None:
        """Refuse (ValueError, the core's reason) settings robot B cannot run beside the settings in force."""
        rival_scenario(self._base(), settings)

    def _choice(self, raw: Any) -> str:
        if not isinstance(raw, str) or raw not in CHOICES:
            raise ValueError(f"B runs {shown(raw)}: not offered; choose one of {', '.join(CHOICES)}")
        self._try(self.settings_for(raw))
        return raw

    def _gain_check(self, name: str) -> Callable[[Any], float]:
        def check(raw: Any) -> float:
            v = as_number(raw)
            if isinstance(v, bool) or not isinstance(v, float) or not math.isfinite(v):
                raise ValueError(f"robot B's {name} = {shown(raw)} is not a finite number")
            self._try(self.settings_for(CHOICES[1], {name: v}))
            return v

        return check

    def _text_check(self, raw: Any) -> str:
        self._try(parse_settings(raw))
        assert isinstance(raw, str)
        return raw

    def checks(self) -> list[tuple[Any, Callable[[Any], Any]]]:
        out: list[tuple[Any, Callable[[Any], Any]]] = [
            (self.gui_duel, switch_check(self.gui_duel.label)),
            (self.gui_keep, switch_check(self.gui_keep.label)),
            (self.gui_clear, click_check(self.gui_clear.label)),
            (self.gui_runs, self._choice),
            (self.gui_settings, self._text_check),
        ]
        out += [(h, self._gain_check(name)) for name, h in self.gui_b.items()]
        return out

    # ---- callbacks: GUI -> mailbox ----------------------------------------------------------------------
    def _wire(self) -> None:
        self.gui_duel.on_update(from_client(lambda _e: self._restart()))
        self.gui_runs.on_update(from_client(lambda _e: self._picked()))
        for h in self.gui_b.values():
            h.on_update(from_client(lambda _e: self._gains_changed()))
        self.gui_settings.on_update(from_client(lambda _e: self._typed()))
        self.gui_keep.on_update(from_client(lambda _e: self._post(KeepPrevious(bool(self.gui_keep.value)))))
        self.gui_clear.on_click(from_client(lambda _e: self._post(ClearPrevious())))

    def _restart(self) -> None:
        """Post what the inputs hold: robot B with its settings (both robots restart), or no robot B."""
        if not self.gui_duel.value:
            self._post(EndDuel())
            return
        choice = str(self.gui_runs.value)
        try:
            settings = self.settings_for(choice)
            self._try(settings)
        except ValueError:
            return  # the inputs hold what the guard let through; a change of A since then: the loop says why
        self._asked = time.monotonic()
        self._post(StartDuel(settings, self.label_for(choice, settings)))

    def _picked(self) -> None:
        choice = str(self.gui_runs.value)
        for h in self.gui_b.values():
            h.visible = choice == CHOICES[1]
        if choice != "typed":
            self.gui_settings.value = settings_text(self.settings_for(choice))
        self.gui_runs_info.content = explain_html(_WORDS.get(choice, self._words(choice)))
        if self.gui_duel.value:
            self._restart()

    @staticmethod
    def _words(choice: str) -> str:
        if choice == "typed":
            return "the settings typed below, on top of the settings in force"
        return "the gains below for robot B; robot A keeps its own"

    def _gains_changed(self) -> None:
        if self.gui_runs.value == CHOICES[1]:
            self.gui_settings.value = settings_text(self.settings_for(CHOICES[1]))
            if self.gui_duel.value:
                self._restart()

    def _typed(self) -> None:
        if self.gui_runs.value != "typed":
            self.gui_runs.value = "typed"
            self.gui_runs_info.content = explain_html(self._words("typed"))
            for h in self.gui_b.values():
                h.visible = False
        if self.gui_duel.value:
            self._restart()

    # ---- loop -> scene (every frame) ------------------------------------------------------------------------
    def update(self, frame: Frame) -> None:
        """Pose robot B and the previous run's robot, move the labels, send new paths (what the frame holds)."""
        c = frame.compare
        rival = c.rival if c is not None else None
        if rival is not None:
            if self._rival_scene is None:
                self._rival_scene = RivalScene(self._scene, rival.robot, prefix="/duel_b", atomic=self._atomic)
            self._rival_scene.update(rival)  # type: ignore[arg-type]  # a RivalState has a Frame's pose fields
            if rival.trail is not None:
                self._rival_scene.show_trail(rival.trail)
            self._label("a", "A: the settings in force", frame.state, frame.robot.ell)
            self._label("b", rival.label, rival.state, rival.robot.ell)
        elif self._rival_scene is not None:
            self._rival_scene.remove()
            self._rival_scene = None
            for key in ("a", "b"):
                self._drop_label(key)
        if c is not None and c.metrics is not None:
            self._metrics = c.metrics
        self._show_previous(c.previous if c is not None else None, frame)

    def _label(self, key: str, text: str, state: np.ndarray, ell: float) -> None:
        handle = self._labels.get(key)
        if handle is not None and self._label_text.get(key) != text:
            self._drop_label(key)
            handle = None
        if handle is None:
            handle = self._labels[key] = self._scene.add_label(
                f"/duel/label_{key}", text, position=(0.0, 0.0, 0.0), font_screen_scale=0.9, anchor="bottom-center"
            )
            self._label_send[key] = pose_sender(handle, "position")
            self._label_text[key] = text
        x, y = float(state[0]), float(state[1])
        if math.isfinite(x) and math.isfinite(y):
            self._label_send[key]((x, y, 2.0 * ell + LABEL_HEIGHT + 0.1))

    def _drop_label(self, key: str) -> None:
        handle = self._labels.pop(key, None)
        self._label_send.pop(key, None)
        self._label_text.pop(key, None)
        if handle is not None:
            handle.remove()

    def _show_previous(self, prev: PreviousState | None, frame: Frame) -> None:
        nodes = self._previous
        if prev is None:
            if nodes:
                for h in nodes.values():
                    h.remove()
                nodes.clear()
                self._previous_key = None
            return
        if not nodes:
            seg = np.zeros((TRAIL_SEGMENTS, 2, 3), dtype=np.float32)
            nodes["path"] = self._scene.add_line_segments(
                "/previous/path", seg, np.array(PREVIOUS_COLOR, dtype=np.uint8), thickness=0.02
            )
            g = marker_mesh(frame.robot)
            nodes["robot"] = self._scene.add_mesh_simple(
                "/previous/robot", np.asarray(g.vertices, dtype=np.float32), np.asarray(g.faces, dtype=np.uint32),
                color=PREVIOUS_COLOR, opacity=0.35, cast_shadow=False, receive_shadow=False,
            )  # fmt: skip
            self._previous_send = {
                "path": prop_sender(nodes["path"], "points"),
                "position": pose_sender(nodes["robot"], "position"),
                "wxyz": pose_sender(nodes["robot"], "wxyz"),
            }
        if prev.path is not None:
            self._previous_send["path"](prev.path)
            self._previous_key = prev.key
        x, y, psi, theta = prev.pose
        if all(map(math.isfinite, prev.pose)):
            self._previous_send["position"]((x, y, prev.robot.r))
            self._previous_send["wxyz"](tuple(float(v) for v in quat_mul(quat_yaw(psi), quat_pitch(theta))))

    # ---- loop -> panel (a few times a second) -------------------------------------------------------------
    def _md_show(self, key: str, handle: Any, content: str) -> None:
        if self._shown.get(key) != content:
            self._shown[key] = content
            send = self._md.get(key)
            if send is None:
                send = self._md[key] = markdown_sender(handle)
            send(content)

    def show(self, frame: Frame) -> None:
        """The metrics table, the previous run's words; the box unticked if robot B is gone (removed by the loop)."""
        c = frame.compare
        rival = c.rival if c is not None else None
        if rival is None:
            self._metrics = None
            if self.gui_table.visible:
                self.gui_table.visible = False
            if self.gui_duel.value and time.monotonic() - self._asked > 1.0:
                self.gui_duel.value = False  # echo-guarded: posts nothing
        elif self._metrics is not None:
            status = (_status(frame.status, frame.t), _status(rival.status, rival.t))
            self._md_show("table", self.gui_table, metrics_table(*self._metrics, rival.label, status))
            if not self.gui_table.visible:
                self.gui_table.visible = True
        prev = c.previous if c is not None else None
        text = _previous_words(prev, frame) if prev is not None else ""
        self._md_show("previous", self.gui_previous_info, text or " ")
        if self.gui_previous_info.visible != bool(text):
            self.gui_previous_info.visible = bool(text)

    def resync(self, frame: Frame) -> None:
        """Show what is in force again (the loop refused robot B's settings)."""
        if not any(isinstance(cmd, StartDuel) for cmd in frame.refused):
            return
        c: CompareFrame | None = frame.compare
        rival = c.rival if c is not None else None
        self.gui_duel.value = rival is not None
        if rival is not None:
            self.gui_settings.value = settings_text(rival.settings)

    def close(self) -> None:
        if self._rival_scene is not None:
            self._rival_scene.remove()
            self._rival_scene = None
        for key in list(self._labels):
            self._drop_label(key)
        for h in self._previous.values():
            h.remove()
        self._previous.clear()


def _status(status: str, t: float) -> str:
    """A robot's status in the table: running, or fallen / diverged and when."""
    return f"{status} at {t:.2f} s" if status in ("fallen", "diverged", "error") else "running"


def _previous_words(prev: PreviousState, frame: Frame) -> str:
    """What differs between the previous run and the settings in force, in a sentence."""
    changes = []
    for before, now in ((prev.gains, frame.gains), (prev.config, frame.config), (prev.robot, frame.robot)):
        for f in dataclasses.fields(before):
            a, b = getattr(before, f.name), getattr(now, f.name)
            if a != b:
                changes.append(f"{f.name} {a:.4g} \u2192 {b:.4g}" if isinstance(a, float) and isinstance(b, float)
                               else f"{f.name} {a} \u2192 {b}")  # fmt: skip
    what = ", ".join(changes) if changes else "the same settings"
    return f"Faded: the previous run ({prev.duration:.1f} s), with {what}."
