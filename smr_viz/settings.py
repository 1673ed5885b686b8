"""The ``NAME=VALUE`` grammar of settings: what ``--set`` (and ``compare --with``, a lesson's "show me") accepts.

One grammar, one set of messages: a name is a robot parameter (``m_w m_b J_w2 J_w3 J_b2 J_b3 l ell r g``),
a gain (``sigma kappa k_d k_c k_b k_F``), ``dt duration theta_limit``, ``u_max`` (a number or ``none``),
an option (``controller posture_sign saturation balance``), ``initial.<state>`` or ``goal.<psi|x|y>``;
every value is checked by the parameter dataclasses (their ranges, :mod:`smr_viz.params`). A refused
assignment raises :class:`SettingError`, one line naming the flag, the name, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

from .model import Posture, State
from .params import Gains, RobotParams, shown
from .scenarios import Scenario

__all__ = ["SettingError", "apply_settings", "settable_names", "SIM_FLOATS", "SIM_CHOICES"]

SIM_FLOATS = ("dt", "duration", "theta_limit")
SIM_CHOICES = ("controller", "posture_sign", "saturation", "balance")


class SettingError(ValueError):
    """A ``NAME=VALUE`` assignment that cannot be applied; the message is one line saying why."""


def settable_names() -> list[str]:
    """Every name an assignment may set, in the order the help lists them."""
    names = [f.name for f in dataclasses.fields(RobotParams)] + [f.name for f in dataclasses.fields(Gains)]
    names += [*SIM_FLOATS, "u_max", *SIM_CHOICES]
    names += [f"initial.{f.name}" for f in dataclasses.fields(State)]
    names += [f"goal.{f.name}" for f in dataclasses.fields(Posture)]
    return names


def _parse_float(flag: str, name: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise SettingError(f"{flag} {shown(name)}: {shown(text)} is not a number") from None
    if not math.isfinite(value):
        raise SettingError(f"{flag} {shown(name)}: the value must be a finite number, got {shown(text)}")
    return value


def apply_settings(scenario: Scenario, assignments: Sequence[str], flag: str = "--set") -> Scenario:
    """``scenario`` with the ``NAME=VALUE`` assignments applied (later ones win); ``flag`` names them in messages.

    Raises :class:`SettingError` for a malformed assignment, an unknown name or a refused value.
    """
    groups: dict[str, dict[str, Any]] = {"robot": {}, "gains": {}, "config": {}, "initial": {}, "goal": {}}
    robot_names = {f.name for f in dataclasses.fields(RobotParams)}
    gain_names = {f.name for f in dataclasses.fields(Gains)}
    state_names = {f.name for f in dataclasses.fields(State)}
    goal_names = {f.name for f in dataclasses.fields(Posture)}
    for item in assignments:
        if not isinstance(item, str):
            raise SettingError(f"{flag} expects NAME=VALUE text, got {shown(item)}")
        name, sep, text = item.partition("=")
        name, text = name.strip(), text.strip()
        if not sep or not name:
            raise SettingError(f"{flag} expects NAME=VALUE, got {shown(item)}")
        if name in robot_names:
            groups["robot"][name] = _parse_float(flag, name, text)
        elif name in gain_names:
            groups["gains"][name] = _parse_float(flag, name, text)
        elif name in SIM_FLOATS:
            groups["config"][name] = _parse_float(flag, name, text)
        elif name == "u_max":
            none = text.lower() in ("none", "null", "inf")
            groups["config"][name] = None if none else _parse_float(flag, name, text)
        elif name in SIM_CHOICES:
            groups["config"][name] = text
        elif name.startswith("initial.") and name[8:] in state_names:
            groups["initial"][name[8:]] = _parse_float(flag, name, text)
        elif name.startswith("goal.") and name[5:] in goal_names:
            groups["goal"][name[5:]] = _parse_float(flag, name, text)
        else:
            raise SettingError(
                f"{flag}: unknown parameter {shown(name)}; settable names are {', '.join(settable_names())}"
            )
    try:
        return scenario.replace(
            robot=dataclasses.replace(scenario.robot, **groups["robot"]),
            gains=dataclasses.replace(scenario.gains, **groups["gains"]),
            config=dataclasses.replace(scenario.config, **groups["config"]),
            initial=dataclasses.replace(scenario.initial, **groups["initial"]),
            goal=dataclasses.replace(scenario.goal, **groups["goal"]),
        )
    except ValueError as e:
        raise SettingError(f"{flag}: {e}") from None
