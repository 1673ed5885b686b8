"""The Lessons tab: the guided lessons of ``assets/lessons/`` (:mod:`smr_viz.lessons`) in the browser.

Choosing a lesson loads its scenario into this tab's robot (the panel shows its values and posts
``LoadScenario`` to the robot's loop), shows the lesson's text (the set-up, what to watch, the
question) and points at what to watch: the charts that carry a watched column get a "watch" mark
in their titles, and a line under the text gives each watched column's current value and where it
is plotted. **Show me** applies the lesson's change: its ``set`` assignments, read by the ``--set``
grammar (:func:`smr_viz.lessons.Lesson.show_me_scenario`, :mod:`smr_viz.settings`), are posted as
:class:`~smr_viz.app.loop.Change` commands on top of the lesson's start, then a ``Reset``, so the run
the student sees is the one the lesson's text describes (and its tests check); the text then also
shows what the change does. **Back to the start** loads the lesson's scenario again.

The lessons are the server's, read once when it starts; a client picks one by its entry in the
dropdown (anything else is refused by the GUI guard), and nothing a client sends reaches a path.
A read-only tab (a student's in lecturer mode, :mod:`smr_viz.app.classroom`) has no picker and no
buttons: it shows the lesson the lecturer chose (:meth:`LessonsTab.follow`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from ..lessons import Lesson
from ..trace import TRACE_FIELDS, UNITS
from .controls import click_check, explain_html, from_client, shown
from .guard import Check, GuiGuard
from .loop import Change, Command, Frame, Group, Reset
from .plots import TITLES

__all__ = [
    "LessonsTab",
    "lesson_markdown",
    "show_me_commands",
    "watch_places",
    "NO_LESSON",
    "WATCH_MARK",
    "CHARTS",
]

NO_LESSON = "(choose a lesson)"
WATCH_MARK = "\u25b6 watch: "  # put before the title of a chart that carries a watched column
# the charts of smr_viz.app.plots: (the Plots attribute of the handle, its title, where it is, what it holds)
CHARTS: dict[str, tuple[str, str, str, tuple[str, ...]]] = {
    "theta": ("gui_theta", TITLES["theta"], "Plots tab, pitch chart", ("theta", "theta_dot")),
    "inputs": ("gui_inputs", TITLES["inputs"], "Plots tab, motor inputs chart", ("u1", "u2", "tau1", "tau2")),
    "xy": ("gui_xy", "path in the x-y plane [m]", "Plots tab, x-y path chart", ("x", "y")),
    "lyapunov": ("gui_lyapunov", TITLES["lyapunov"], "Analysis tab, Lyapunov chart", ("E_c", "F")),
}
_SYMBOLS = {
    "theta": "\u03b8",
    "theta_dot": "\u03b8\u0307",
    "psi": "\u03c8",
    "psi_dot": "\u03c8\u0307",
    "varphi": "\u03c6",
    "varphi_dot": "\u03c6\u0307",
    "tau1": "\u03c41",
    "tau2": "\u03c42",
}
_GROUPS: tuple[Group, ...] = ("robot", "gains", "config", "goal", "initial")
_FIRST = ("Set-up", "What to watch", "Question")  # shown before "show me"; the other sections after it


def watch_places(columns: Sequence[str], charts: Sequence[str] = tuple(CHARTS)) -> list[tuple[str, str | None]]:
    """(column, where it is plotted) for each watched column (None: on no chart; its value is in the watch line)."""
    out: list[tuple[str, str | None]] = []
    for col in columns:
        where = next((CHARTS[c][2] for c in charts if c in CHARTS and col in CHARTS[c][3]), None)
        out.append((col, where))
    return out


def _sections(lesson: Lesson) -> list[tuple[str, str]]:
    """(heading, text) of the lesson's ``##`` sections, in their order."""
    out: list[tuple[str, str]] = []
    for line in lesson.text.splitlines():
        if line.startswith("## "):
            name = line[3:].strip()
            out.append((name, lesson.section(name)))
    return out


def lesson_markdown(lesson: Lesson, revealed: bool) -> str:
    """The lesson's text for the tab: its set-up, what to watch and the question; with ``revealed`` (after "show
    me") also its other sections (what the change does, an answer)."""
    parts = [f"#### {lesson.title}"]
    for name, text in _sections(lesson):
        if name in _FIRST or revealed:
            parts.append(f"###### {name}\n\n{text}")
    if not revealed:
        parts.append(f"*Press **Show me: {lesson.show_me_label}** to see the change.*")
    return "\n\n".join(parts)


def show_me_commands(lesson: Lesson) -> list[Command]:
    """The commands that apply the lesson's "show me" change on top of its start: a Change per group of settings
    it changes (robot parameters and initial conditions take effect at the Reset), then a Reset."""
    base, new = lesson.scenario, lesson.show_me_scenario()
    out: list[Command] = []
    for group in _GROUPS:
        old_rec, new_rec = getattr(base, group), getattr(new, group)
        fields = tuple(
            (f.name, getattr(new_rec, f.name))
            for f in dataclasses.fields(new_rec)
            if getattr(new_rec, f.name) != getattr(old_rec, f.name)
        )
        if fields:
            out.append(Change(group, fields))
    out.append(Reset())
    return out


def _value_text(column: str, value: float) -> str:
    unit = UNITS.get(column, "")
    name = _SYMBOLS.get(column, column)
    number = f"{value:.4g}" if math.isfinite(value) else str(value)
    return f"{name} = {number}" + (f" {unit}" if unit and unit != "1" else "")


class LessonsTab:
    """The lessons in one GUI container (a tab of the panel's views).

    ``panel`` (a :class:`~smr_viz.app.panel.Panel`) and ``post`` (its robot's loop's ``post``): the robot the
    lessons set up; without them the tab is read-only and shows the lesson :meth:`follow` is given. ``plots``: the
    charts whose titles mark what to watch; ``places`` renames where a chart is (a student's page has no Analysis
    tab). ``on_change(lesson, revealed)`` is told when the lesson or its "show me" state changes (the lecturer mode
    shows the students the same).
    """

    def __init__(
        self,
        gui: Any,
        lessons: Sequence[Lesson],
        plots: Any,
        *,
        panel: Any = None,
        post: Callable[[Command], None] | None = None,
        guard: GuiGuard | None = None,
        on_change: Callable[[Lesson | None, bool], None] | None = None,
        places: Mapping[str, str] | None = None,
    ) -> None:
        self._gui = gui
        self._places = dict(places or {})  # where a chart is, in words, where this tab's GUI puts it elsewhere
        self._plots = plots
        self._panel = panel
        self._post = post
        self._on_change = on_change
        self.lessons: dict[str, Lesson] = {f"{i}. {lesson.title}": lesson for i, lesson in enumerate(lessons, 1)}
        self.lesson: Lesson | None = None
        self.revealed = False
        self._watch_text = ""
        self._titles: dict[str, str] = {}
        self.read_only = panel is None or post is None
        if not self.lessons:
            gui.add_markdown("No lessons are installed (assets/lessons/ is empty).")
        if self.read_only:
            self.gui_intro = gui.add_markdown("The lecturer chooses the lesson; it shows here.")
        else:
            self.gui_intro = gui.add_markdown(
                "Each lesson sets the robot up, says what to watch and asks one question; **Show me** makes "
                "the change the lesson is about."
            )
            self.gui_lesson = gui.add_dropdown(
                "lesson", (NO_LESSON, *self.lessons), initial_value=NO_LESSON,
                hint="choose a lesson: it loads its scenario into the robot",
            )  # fmt: skip
            self.gui_show_me = gui.add_button("Show me", disabled=True, hint="apply the lesson's change and run again")
            self.gui_back = gui.add_button("Back to the start", disabled=True, hint="load the lesson's scenario again")
            gui.add_html(explain_html("Show me restarts the lesson's run with its change; Back to the start without."))
        self.gui_watch = gui.add_markdown(" ")  # above the text, so that it stays in view
        self.gui_note = gui.add_markdown(" ")
        self.gui_note.visible = False
        self.gui_text = gui.add_markdown(" ")
        if not self.read_only:
            self.gui_lesson.on_update(from_client(self._picked))
            self.gui_show_me.on_click(from_client(lambda _e: self.show_me()))
            self.gui_back.on_click(from_client(lambda _e: self.back()))
            if guard is not None:
                for handle, check in self.checks():
                    guard.check(handle, check)

    # ---- what a client may send -----------------------------------------------------------------------
    def _offered(self, raw: Any) -> str:
        if not isinstance(raw, str) or (raw != NO_LESSON and raw not in self.lessons):
            raise ValueError(f"lesson {shown(raw)} is not offered; choose one of {', '.join(self.lessons)}")
        return raw

    def checks(self) -> list[tuple[Any, Check]]:
        """(input, its check) for the picker and the buttons (none in a read-only tab)."""
        if self.read_only:
            return []
        return [
            (self.gui_lesson, self._offered),
            (self.gui_show_me, click_check("Show me")),
            (self.gui_back, click_check("Back to the start")),
        ]

    # ---- actions ------------------------------------------------------------------------------------------
    def _picked(self, _event: Any) -> None:
        lesson = self.lessons.get(self.gui_lesson.value)
        if lesson is not None:
            self.choose(lesson)
        else:  # "(choose a lesson)": no lesson (the robot runs on as it is)
            self.follow(None, False)
            if self._on_change is not None:
                self._on_change(None, False)

    def choose(self, lesson: Lesson) -> None:
        """Set the robot up for ``lesson`` (its scenario, from the start) and show its text."""
        assert self._panel is not None, "a read-only lessons tab does not steer"
        self._panel.load(lesson.scenario)
        self.gui_lesson.value = self._entry(lesson)
        self.gui_show_me.label = f"Show me: {lesson.show_me_label}"
        self.gui_show_me.disabled = False
        self.gui_back.disabled = False
        self._set_lesson(lesson, False)

    def show_me(self) -> None:
        """Apply the lesson's change on top of its start and run it again (the inputs show the new values)."""
        lesson = self.lesson
        if lesson is None or self._panel is None or self._post is None:
            return
        self._panel.load(lesson.scenario)
        self._panel.show_values(lesson.show_me_scenario())  # what the commands below set (posts nothing)
        for command in show_me_commands(lesson):
            self._post(command)
        self._set_lesson(lesson, True)

    def back(self) -> None:
        """The lesson's scenario again, from its start (the text keeps what was revealed)."""
        lesson = self.lesson
        if lesson is None or self._panel is None:
            return
        self._panel.load(lesson.scenario)
        self._set_lesson(lesson, self.revealed)

    def follow(self, lesson: Lesson | None, revealed: bool) -> None:
        """Show ``lesson`` as chosen elsewhere (by a lecturer's tab): its text, the picker and the buttons, without
        loading anything and without telling ``on_change``."""
        if not self.read_only:
            self.gui_lesson.value = NO_LESSON if lesson is None else self._entry(lesson)
            if lesson is not None:
                self.gui_show_me.label = f"Show me: {lesson.show_me_label}"
            self.gui_show_me.disabled = self.gui_back.disabled = lesson is None
        self._set_lesson(lesson, revealed, notify=False)

    def _entry(self, lesson: Lesson) -> str:
        return next(k for k, v in self.lessons.items() if v == lesson)

    def _set_lesson(self, lesson: Lesson | None, revealed: bool, *, notify: bool = True) -> None:
        changed = lesson is not self.lesson or revealed != self.revealed
        self.lesson, self.revealed = lesson, revealed
        if self.read_only:
            self.gui_intro.visible = lesson is None
        self.gui_text.content = lesson_markdown(lesson, revealed) if lesson is not None else " "
        self._watch_text = ""
        self.gui_watch.content = self._watch_line(lesson, None) if lesson is not None else " "
        self._highlight(lesson.watch if lesson is not None else ())
        if changed and notify and self._on_change is not None:
            self._on_change(lesson, revealed)

    # ---- pointing at what to watch ----------------------------------------------------------------------
    def _charts(self) -> dict[str, Any]:
        out = {}
        for name, (attr, _title, _where, _cols) in CHARTS.items():
            handle = getattr(self._plots, attr, None)
            if handle is not None:
                out[name] = handle
        return out

    def _highlight(self, columns: Sequence[str]) -> None:
        """Mark the titles of the charts that carry a watched column (and unmark the others)."""
        for name, handle in self._charts().items():
            plain = CHARTS[name][1]
            watched = any(c in CHARTS[name][3] for c in columns)
            title = f"{WATCH_MARK}{plain}" if watched else plain
            if self._titles.get(name, plain) != title:
                handle.title = title
            self._titles[name] = title

    def _watch_line(self, lesson: Lesson, values: dict[str, float] | None) -> str:
        items = []
        for col, where in watch_places(lesson.watch, tuple(self._charts())):
            where = self._places.get(where, where) if where is not None else None
            text = _value_text(col, values[col]) if values is not None else _SYMBOLS.get(col, col)
            items.append(f"**{text}** ({where or 'its value is only here'})")
        return "**Watch now:** " + " · ".join(items)

    def update(self, frame: Frame) -> None:
        """The watched values of the frame's last recorded row (frames that carry a trace), and a note when the
        robot no longer runs this lesson's scenario."""
        lesson = self.lesson
        if lesson is None:
            return
        away = frame.scenario != lesson.scenario.name
        note = (
            f"The robot now runs **{frame.scenario}**, not this lesson's scenario; "
            + ("the lecturer can load it again." if self.read_only else "**Back to the start** loads it again.")
            if away
            else ""
        )
        if self.gui_note.visible != bool(note):
            self.gui_note.visible = bool(note)
        if note and self.gui_note.content != note:
            self.gui_note.content = note
        trace = frame.trace
        if trace is None or trace.data.shape[0] == 0:
            return
        row = trace.data[-1]
        values = {col: float(row[TRACE_FIELDS.index(col)]) for col in lesson.watch}
        text = self._watch_line(lesson, values)
        if text != self._watch_text:
            self._watch_text = text
            self.gui_watch.content = text
