"""Scenarios as data: load and validate ``assets/scenarios/*.json``.

A scenario file is a JSON object with these keys, all optional except ``name``;
missing entries take the paper's defaults (sec. 5.2), unknown keys are refused::

    {"name": str, "description": str, "duration": s,
     "controller": "full" | "balance" | "none",
     "initial": {"x", "y", "psi", "varphi", "theta", "psi_dot", "varphi_dot", "theta_dot"},
     "goal": {"x", "y", "psi"},
     "robot": {"m_w", "m_b", "J_w2", "J_w3", "J_b2", "J_b3", "l", "ell", "r", "g"},
     "gains": {"sigma", "kappa", "k_d", "k_c", "k_b", "k_F"},
     "u_max": number | null, "dt": s,
     "posture_sign": "working" | "printed", "saturation": "clip" | "aware",
     "theta_limit": rad, "balance": "cl" | "lqr"}
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .model import Posture, State
from .params import Gains, RobotParams, SimConfig
from .simulator import Simulator

__all__ = ["Scenario", "ScenarioError", "load_scenario", "bundled_scenarios", "scenario_dir", "parse_scenario"]


class ScenarioError(ValueError):
    """A scenario file or name that cannot be used; the message says why."""


def scenario_dir() -> Path:
    """Where the bundled scenarios live (``SMR_VIZ_SCENARIOS`` overrides)."""
    env = os.environ.get("SMR_VIZ_SCENARIOS")
    if env:
        return Path(env)
    return Path(__file__).resolve().parent.parent / "assets" / "scenarios"


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str = ""
    robot: RobotParams = field(default_factory=RobotParams)
    gains: Gains = field(default_factory=Gains)
    config: SimConfig = field(default_factory=SimConfig)
    initial: State = field(default_factory=State)
    goal: Posture = field(default_factory=Posture)

    @property
    def duration(self) -> float:
        return self.config.duration

    def simulator(self, **kwargs: Any) -> Simulator:
        return Simulator(self.robot, self.gains, self.config, self.initial, self.goal, **kwargs)

    def replace(self, **changes: Any) -> Scenario:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The scenario as a JSON-ready dict in the file format (round-trips through parse_scenario)."""
        c = self.config
        return {
            "name": self.name,
            "description": self.description,
            "duration": c.duration,
            "controller": c.controller,
            "initial": dataclasses.asdict(self.initial),
            "goal": dataclasses.asdict(self.goal),
            "robot": dataclasses.asdict(self.robot),
            "gains": dataclasses.asdict(self.gains),
            "u_max": c.u_max,
            "dt": c.dt,
            "posture_sign": c.posture_sign,
            "saturation": c.saturation,
            "theta_limit": c.theta_limit,
            "balance": c.balance,
        }


_TOP_KEYS = {
    "name", "description", "duration", "controller", "initial", "goal", "robot", "gains",
    "u_max", "dt", "posture_sign", "saturation", "theta_limit", "balance",
}  # fmt: skip
_SECTIONS: dict[str, type] = {"initial": State, "goal": Posture, "robot": RobotParams, "gains": Gains}


def _number(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{where}: expected a finite number, got {json.dumps(value)}")
    return float(value)


def _section(where: str, cls: type, raw: Any) -> Any:
    if not isinstance(raw, dict):
        raise ScenarioError(f"{where}: expected an object with keys from {_names(cls)}, got {json.dumps(raw)}")
    allowed = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(raw) - allowed)
    if unknown:
        raise ScenarioError(f"{where}: unknown key {unknown[0]!r}; allowed keys are {_names(cls)}")
    values = {k: _number(f"{where}.{k}", v) for k, v in raw.items()}
    try:
        return cls(**values)
    except ValueError as e:
        raise ScenarioError(f"{where}: {e}") from None


def _names(cls: type) -> str:
    return ", ".join(f.name for f in dataclasses.fields(cls))


def parse_scenario(doc: Any, source: str = "scenario") -> Scenario:
    """Validate a decoded JSON document and build the Scenario; errors name the key."""
    if not isinstance(doc, dict):
        raise ScenarioError(f"{source}: a scenario must be a JSON object, got {type(doc).__name__}")
    unknown = sorted(set(doc) - _TOP_KEYS)
    if unknown:
        raise ScenarioError(f"{source}: unknown key {unknown[0]!r}; allowed keys are {', '.join(sorted(_TOP_KEYS))}")
    if "name" not in doc:
        raise ScenarioError(f"{source}: missing key 'name' (a short identifier, e.g. \"parallel-parking\")")
    name = doc["name"]
    if not isinstance(name, str) or not name.strip():
        raise ScenarioError(f"{source}: 'name' must be a non-empty string, got {json.dumps(name)}")
    description = doc.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(f"{source}: 'description' must be a string, got {json.dumps(description)}")
    parts = {k: _section(f"{source}: {k}", cls, doc[k]) for k, cls in _SECTIONS.items() if k in doc}
    cfg: dict[str, Any] = {}
    for key in ("duration", "dt", "theta_limit"):
        if key in doc:
            cfg[key] = _number(f"{source}: {key}", doc[key])
    if "u_max" in doc:
        cfg["u_max"] = None if doc["u_max"] is None else _number(f"{source}: u_max", doc["u_max"])
    for key in ("controller", "posture_sign", "saturation", "balance"):
        if key in doc:
            if not isinstance(doc[key], str):
                raise ScenarioError(f"{source}: {key} must be a string, got {json.dumps(doc[key])}")
            cfg[key] = doc[key]
    try:
        config = SimConfig(**cfg)
    except ValueError as e:
        raise ScenarioError(f"{source}: {e}") from None
    return Scenario(name=name, description=description, config=config, **parts)


def load_scenario(name_or_path: str | os.PathLike[str]) -> Scenario:
    """A bundled scenario by name, or a scenario file by path."""
    text = str(name_or_path)
    path = Path(text)
    if not (text.endswith(".json") or os.sep in text or path.exists()):
        path = scenario_dir() / f"{text}.json"
        if not path.exists():
            names = ", ".join(bundled_scenarios()) or "(none found)"
            raise ScenarioError(
                f"unknown scenario {text!r}; bundled scenarios are: {names} (or give a path to a .json file)"
            )
    if not path.is_file():
        raise ScenarioError(f"scenario file {text!r} does not exist")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise ScenarioError(f"{path.name}: not valid JSON: {e.msg} at line {e.lineno}, column {e.colno}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(f"{path.name}: cannot be read: {e}") from None
    return parse_scenario(doc, path.name)


def bundled_scenarios() -> list[str]:
    """Names of the bundled scenarios, sorted."""
    d = scenario_dir()
    return sorted(p.stem for p in d.glob("*.json")) if d.is_dir() else []
