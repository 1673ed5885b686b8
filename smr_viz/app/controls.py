"""Controls generated from the parameter definitions, and what each accepts from a client.

A :class:`RecordControls` holds the inputs of one parameter record (``Gains``, ``RobotParams``,
``Posture``, the initial ``State``): one input per field, generated from the field's definition
(:func:`smr_viz.params.field_spec` or :func:`smr_viz.model.field_range`: label, unit, allowed
range, slider range, and a plain sentence with the equation it appears in, shown under the control
so that it is read without hovering), so the GUI has no table of its own. ``read()`` builds the record from the
inputs; ``show(record)`` writes a record into them; ``checks()`` says what each input accepts (the
value a client sent is tried by building the core's record with it, so the client is told the
core's own reason); ``wire(post)`` makes each input post a :class:`~smr_viz.app.loop.Change` of
its own field.

Echo guard: viser calls an input's callbacks for a value the server writes too (with no client);
:func:`from_client` lets only a client's change through, so writing the values in force (a loaded
scenario, a drag of the goal gizmo, a refused value put back) never posts a command.
"""

from __future__ import annotations

import html
import math
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from ..model import field_range
from ..params import FieldSpec, field_spec
from .guard import Check
from .loop import Change, Command, Group

__all__ = [
    "RecordControls",
    "from_client",
    "as_number",
    "shown",
    "switch_check",
    "click_check",
    "within_check",
    "explain_html",
]


def explain_html(text: str, eq: str = "") -> str:
    """One line of plain explanation under a control, in small grey type (visible without hovering)."""
    tail = f' <span style="color:#8a8a8a">({html.escape(eq)})</span>' if eq else ""
    return (
        '<div style="font-size:0.78em;line-height:1.3;color:#5c5c5c;margin:-0.3em 0.75em 0.6em 0.75em">'
        f"{html.escape(text)}{tail}</div>"
    )


def shown(value: Any, limit: int = 40) -> str:
    """``repr(value)`` cut to ``limit`` characters, for echoing what a client sent."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[: limit - 3]}..."


def as_number(value: Any) -> Any:
    """What a number input stores for ``value``: an int as a float (beyond the float range: +-inf, which the
    core refuses with its range); anything else as it is, for the core to refuse by name."""
    if isinstance(value, int) and not isinstance(value, bool):
        try:
            return float(value)
        except OverflowError:
            return math.copysign(math.inf, value)
    return value


def from_client(callback: Callable[[Any], Any]) -> Callable[[Any], Any]:
    """An input callback that runs only for a change a client made (not for a value the server wrote)."""

    async def guarded(event: Any) -> None:
        if getattr(event, "client_id", None) is None:
            return
        out = callback(event)
        if hasattr(out, "__await__"):
            await out

    return guarded


def switch_check(label: str) -> Check:
    def check(raw: Any) -> bool:
        if not isinstance(raw, bool):
            raise ValueError(f"{label} is on or off (true or false), got {shown(raw)}")
        return raw

    return check


def click_check(label: str) -> Check:
    def check(raw: Any) -> bool:
        if raw is not True:
            raise ValueError(f"{label} is a button: a click sends true, got {shown(raw)}")
        return raw

    return check


def within_check(name: str, lo: float, hi: float, unit: str) -> Check:
    """A view setting of the app's own (its slider's range), not a parameter of the core."""

    def check(raw: Any) -> float:
        v = as_number(raw)
        if isinstance(v, bool) or not isinstance(v, float) or not lo <= v <= hi:
            raise ValueError(f"{name} = {shown(raw)} is not allowed; choose a value in [{lo:g}, {hi:g}] {unit}")
        return v

    return check


def _spec(cls: type, name: str) -> FieldSpec:
    try:
        return field_spec(cls, name)
    except KeyError:
        return field_range(cls, name)


class RecordControls:
    """The inputs of one parameter record, generated from its fields' definitions (module docstring).

    ``make(**fields)`` builds the record (e.g. ``Gains``, or ``initial.replace`` for the state);
    ``group`` names it in the commands the inputs post. Inputs are added with :meth:`add`, in any
    GUI container (a record's fields may sit in more than one folder).
    """

    def __init__(self, cls: type, group: Group, make: Callable[..., Any]) -> None:
        self.cls = cls
        self.group: Group = group
        self._make = make
        self.gui: dict[str, Any] = {}
        self.explained: dict[str, Any] = {}  # the explanation under each input

    def add(
        self,
        gui: Any,
        record: Any,
        names: Iterable[str],
        *,
        widget: str = "slider",
        hint: str = "",
        explain: bool = True,
    ) -> None:
        """Inputs for the fields ``names`` of ``record`` (its values), as sliders or number boxes, each with its
        explanation under it (``explain``)."""
        for name in names:
            s = _spec(self.cls, name)
            value = float(getattr(record, name))
            label = f"{s.label} [{s.unit}]" if s.unit else s.label
            help_text = f"{s.doc}; allowed {s.allowed()}" + (f". {hint}" if hint else "")
            if widget == "slider":
                self.gui[name] = gui.add_slider(
                    label, min=min(s.ui_min, value), max=max(s.ui_max, value), step=s.step, initial_value=value,
                    hint=help_text,
                )  # fmt: skip
            else:
                self.gui[name] = gui.add_number(
                    label, value, min=s.ui_min if s.ui_min <= value else None,
                    max=s.ui_max if s.ui_max >= value else None, step=s.step, hint=help_text,
                )  # fmt: skip
            if explain and s.explain:
                self.explained[name] = gui.add_html(explain_html(s.explain, s.eq))

    def read(self, over: Mapping[str, Any] | None = None) -> Any:
        """The record the inputs hold, with the values in ``over`` (by field) in place of theirs."""
        return self._make(**({k: h.value for k, h in self.gui.items()} | dict(over or {})))

    def show(self, record: Any) -> None:
        """Write ``record``'s values into the inputs (a slider's range grows to hold a value outside it)."""
        for name, h in self.gui.items():
            value = float(getattr(record, name))
            if getattr(h, "min", None) is not None and value < h.min:
                h.min = value
            if getattr(h, "max", None) is not None and value > h.max:
                h.max = value
            h.value = value

    def checks(self) -> list[tuple[Any, Check]]:
        """(input, what it accepts): the value a client sent, tried in the record -> the value to store."""

        def check(name: str) -> Check:
            return lambda raw: float(getattr(self.read({name: as_number(raw)}), name))

        return [(h, check(name)) for name, h in self.gui.items()]

    def wire(self, post: Callable[[Command], None], after: Callable[[str], None] | None = None) -> None:
        """Each input posts a change of its own field when a client changes it; then ``after(name)``."""
        for name, h in self.gui.items():

            def changed(_event: Any, name: str = name, h: Any = h) -> None:
                post(Change(self.group, ((name, float(h.value)),)))
                if after is not None:
                    after(name)

            h.on_update(from_client(changed))
