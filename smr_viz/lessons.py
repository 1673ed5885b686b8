"""Guided lessons as data: load and validate ``assets/lessons/*/``.

A lesson is a directory holding two files:

``lesson.md``
    Markdown: a ``# title`` line, then the text, with (at least) the sections ``## Set-up``,
    ``## What to watch`` and ``## Question``; the question section asks exactly one question
    (one ``?``).
``lesson.json``
    ``{"scenario": NAME_OR_FILE, "watch": [TRACE_COLUMN, ...], "show_me": {"label": TEXT, "set": [NAME=VALUE, ...]}}``:
    the scenario that sets the robot up (a bundled scenario's name, or a ``.json`` file in the lesson's
    directory, read by :func:`smr_viz.scenarios.load_scenario`), the trace columns to watch
    (:data:`smr_viz.trace.TRACE_FIELDS`), and the "show me" change: ``--set`` assignments
    (:mod:`smr_viz.settings`) applied on top of the scenario, with a button label.

Lessons are ordered by their directory names (``01-...``, ``02-...``). Anything malformed is refused
with a :class:`LessonError`, one line naming the lesson, the file and the problem.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .params import shown
from .scenarios import Scenario, ScenarioError, load_scenario
from .settings import SettingError, apply_settings
from .trace import TRACE_FIELDS

__all__ = ["Lesson", "LessonError", "lesson_dir", "load_lesson", "load_lessons", "SECTIONS"]

SECTIONS = ("Set-up", "What to watch", "Question")
MAX_TEXT = 20_000  # characters of a lesson's markdown
MAX_SETTINGS = 20
_KEYS = {"scenario", "watch", "show_me"}
_SLUG = re.compile(r"^[0-9]{2}-[a-z0-9-]{1,60}$")


class LessonError(ValueError):
    """A lesson that cannot be used; the message is one line saying why."""


def lesson_dir() -> Path:
    """Where the bundled lessons live (``SMR_VIZ_LESSONS`` overrides)."""
    env = os.environ.get("SMR_VIZ_LESSONS")
    if env:
        return Path(env)
    return Path(__file__).resolve().parent.parent / "assets" / "lessons"


@dataclass(frozen=True)
class Lesson:
    """One lesson: its text, the scenario that sets it up, what to watch, and the "show me" change."""

    slug: str
    title: str
    text: str
    scenario: Scenario
    watch: tuple[str, ...]
    show_me_label: str
    show_me: tuple[str, ...]

    def section(self, heading: str) -> str:
        """The text of the ``## heading`` section (without the heading)."""
        return _sections(self.text)[heading]

    @property
    def question(self) -> str:
        return self.section("Question")

    def show_me_scenario(self) -> Scenario:
        """The lesson's scenario with the "show me" change applied."""
        return apply_settings(self.scenario, self.show_me, f"{self.slug}: show_me")


def _sections(text: str) -> dict[str, str]:
    parts: dict[str, str] = {}
    current: str | None = None
    lines: list[str] = []
    for line in text.splitlines():
        if line.startswith("## "):
            if current is not None:
                parts[current] = "\n".join(lines).strip()
            current, lines = line[3:].strip(), []
        elif current is not None:
            lines.append(line)
    if current is not None:
        parts[current] = "\n".join(lines).strip()
    return parts


def _printable(where: str, text: Any, longest: int, *, lines: bool = False) -> str:
    ok = isinstance(text, str) and len(text.strip()) > 0 and len(text) <= longest
    if ok and not all(c.isprintable() or (lines and c == "\n") for c in text):
        ok = False
    if not ok:
        kind = "printable text (lines allowed)" if lines else "a printable line"
        raise LessonError(f"{where}: expected {kind} of at most {longest} characters, got {shown(text)}")
    return text


def _read_text(path: Path, where: str) -> str:
    try:
        data = path.read_bytes()[: MAX_TEXT * 4 + 1]
        return data.decode("utf-8")
    except FileNotFoundError:
        raise LessonError(f"{where}: missing") from None
    except (OSError, UnicodeDecodeError) as e:
        raise LessonError(f"{where}: cannot be read: {getattr(e, 'strerror', None) or e}") from None


def load_lesson(directory: str | os.PathLike[str]) -> Lesson:
    """The lesson in ``directory`` (LessonError if it is not a valid lesson)."""
    d = Path(directory)
    slug = d.name
    if not _SLUG.match(slug):
        raise LessonError(f"lesson {shown(slug)}: a lesson directory is named NN-words (two digits, lowercase, -)")
    md = _read_text(d / "lesson.md", f"{slug}/lesson.md").replace("\r\n", "\n")
    text = _printable(f"{slug}/lesson.md", md, MAX_TEXT, lines=True)
    first = text.lstrip("\n").split("\n", 1)[0]
    if not first.startswith("# ") or not first[2:].strip():
        raise LessonError(f"{slug}/lesson.md: the first line is the title, '# ...'")
    sections = _sections(text)
    for name in SECTIONS:
        if not sections.get(name):
            raise LessonError(f"{slug}/lesson.md: missing the section '## {name}' (sections: {', '.join(SECTIONS)})")
    if sections["Question"].count("?") != 1:
        raise LessonError(f"{slug}/lesson.md: the section '## Question' asks exactly one question (one '?')")
    raw = _read_text(d / "lesson.json", f"{slug}/lesson.json")
    try:
        doc = json.loads(raw)
    except (json.JSONDecodeError, RecursionError) as e:
        raise LessonError(f"{slug}/lesson.json: not valid JSON: {getattr(e, 'msg', e)}") from None
    where = f"{slug}/lesson.json"
    if not isinstance(doc, dict):
        raise LessonError(f"{where}: expected an object with keys {', '.join(sorted(_KEYS))}, got {shown(doc)}")
    unknown = sorted(str(k) for k in doc if k not in _KEYS)
    missing = sorted(_KEYS - set(doc))
    if unknown or missing:
        what = f"unknown key {shown(unknown[0])}" if unknown else f"missing key {missing[0]!r}"
        raise LessonError(f"{where}: {what}; the keys are {', '.join(sorted(_KEYS))}")
    ref = _printable(f"{where}: scenario", doc["scenario"], 200)
    try:
        if ref.endswith(".json"):
            if "/" in ref or "\\" in ref or ref.startswith("."):
                raise LessonError(f"{where}: scenario {shown(ref)} must be a file in the lesson's directory")
            scenario = load_scenario(d / ref)
        else:
            scenario = load_scenario(ref)
    except ScenarioError as e:
        raise LessonError(f"{where}: scenario: {e}") from None
    watch = doc["watch"]
    if not (isinstance(watch, list) and watch and all(isinstance(w, str) and w in TRACE_FIELDS for w in watch)):
        raise LessonError(f"{where}: watch is a non-empty list of trace columns ({', '.join(TRACE_FIELDS)})")
    show = doc["show_me"]
    if not (isinstance(show, dict) and set(show) == {"label", "set"}):
        raise LessonError(f"{where}: show_me is an object with the keys label and set")
    label = _printable(f"{where}: show_me.label", show["label"], 80)
    settings = show["set"]
    if not (isinstance(settings, list) and 0 < len(settings) <= MAX_SETTINGS):
        raise LessonError(f"{where}: show_me.set is a list of 1 to {MAX_SETTINGS} NAME=VALUE settings")
    try:
        apply_settings(scenario, settings, f"{slug}: show_me")
    except SettingError as e:
        raise LessonError(str(e)) from None
    title = first[2:].strip()
    return Lesson(slug, title, text, scenario, tuple(watch), label, tuple(settings))


def load_lessons(directory: str | os.PathLike[str] | None = None) -> list[Lesson]:
    """Every lesson of ``directory`` (default :func:`lesson_dir`), in the order of their names."""
    d = Path(directory) if directory is not None else lesson_dir()
    if not d.is_dir():
        return []
    return [load_lesson(p) for p in sorted(d.iterdir()) if p.is_dir()]
