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
     "theta_limit": rad, "balance": "cl" | "lqr",
     "pushes": [{"t": s, "theta_dot": rad/s}, ...]}

A push adds ``theta_dot`` to the pitch rate at the step nearest to ``t`` (0 <= t <= duration), as
:meth:`~smr_viz.simulator.Simulator.kick` does; at most MAX_PUSHES of them.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .model import Posture, State
from .params import Gains, RobotParams, SimConfig, shown
from .progress import NO_PROGRESS, Advance

if TYPE_CHECKING:
    from .simulator import Simulator

__all__ = [
    "Scenario",
    "ScenarioError",
    "load_scenario",
    "bundled_scenarios",
    "scenario_dir",
    "parse_scenario",
    "scenario_from_bytes",
    "MAX_NAME",
    "MAX_DESCRIPTION",
    "MAX_FILE_BYTES",
    "MAX_DEPTH",
    "MAX_PUSHES",
]

MAX_NAME = 80  # characters of a scenario's name
MAX_DESCRIPTION = 1000  # characters of its description
MAX_FILE_BYTES = 1_000_000  # a scenario file is a few hundred bytes; 1 MB leaves room for comments in descriptions
MAX_DEPTH = 16  # nesting of objects and arrays in a scenario file (the format needs 3 with pushes)
MAX_PUSHES = 1000  # pushes in one scenario
_PUSH_RATE = 1e3  # rad/s: the largest pitch-rate change of one push (the range of the state's rates)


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
    pushes: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        """Refuse fields of the wrong kind with a ValueError naming the field and the value."""
        _check_text("name", self.name, MAX_NAME, empty=False)
        _check_text("description", self.description, MAX_DESCRIPTION, empty=True)
        for name, cls in (
            ("robot", RobotParams), ("gains", Gains), ("config", SimConfig), ("initial", State), ("goal", Posture),
        ):  # fmt: skip
            value = getattr(self, name)
            if not isinstance(value, cls):
                raise ValueError(f"{name} must be a {cls.__name__}, got {shown(value)}")
        object.__setattr__(self, "pushes", _check_pushes(self.pushes, self.config.duration))

    @property
    def duration(self) -> float:
        return self.config.duration

    def simulator(self, **kwargs: Any) -> Simulator:
        """A simulator of this scenario (keyword arguments: :class:`~smr_viz.simulator.Simulator`'s)."""
        from .simulator import Simulator  # not at the top: listing scenarios needs neither numpy nor the kernels

        if self.pushes and kwargs.get("capacity") is None:  # room for the whole run: a push records a row of its own
            every = kwargs.get("record_every", 10)
            kwargs["capacity"] = math.ceil(self.duration / self.config.dt / every) + 2 + len(self.pushes)
        return Simulator(self.robot, self.gains, self.config, self.initial, self.goal, **kwargs)

    def run(self, **kwargs: Any) -> Simulator:
        """A simulator of this scenario (``kwargs`` as :class:`~smr_viz.simulator.Simulator` takes them) run
        for the scenario's duration with its pushes, each at the step nearest its time: what ``smr-viz
        simulate`` and ``smr-viz compare`` run, and what a live run with the same pushes records."""
        return self.play(self.simulator(**kwargs))

    def play(self, sim: Simulator, progress: Advance = NO_PROGRESS) -> Simulator:
        """Run ``sim`` (a simulator of this scenario, at its start) for the scenario's duration with its pushes,
        each at the step nearest its time; ``progress`` is told the steps taken (smr_viz.progress)."""
        for t, dv in self.pushes:
            step = min(round(t / sim.dt), round(self.duration / sim.dt))
            if step > sim.steps:
                before = sim.steps
                sim.step(step - sim.steps)
                progress(sim.steps - before)
            if sim.stopped:
                break
            sim.kick(dv)
        sim.run_until(self.duration, progress=progress)
        return sim

    @classmethod
    def from_simulator(cls, sim: Simulator, name: str, description: str = "") -> Scenario:
        """The settings now in force in ``sim`` (robot, gains, options, goal, initial state; a dt change
        that waits for a reset included) and the pushes since its reset, as a scenario: its run replays the
        simulator's run since the reset bit for bit when no setting changed on the way (a change made
        mid-run is replayed from the start)."""
        pushes = tuple(p for p in sim.pushes if p[0] <= sim.config.duration)
        return cls(name, description, sim.robot, sim.gains, sim.config, sim.initial, sim.goal, pushes)

    def replace(self, **changes: Any) -> Scenario:
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The scenario as a JSON-ready dict in the file format (round-trips through parse_scenario)."""
        c = self.config
        pushes = {"pushes": [{"t": t, "theta_dot": dv} for t, dv in self.pushes]} if self.pushes else {}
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
            **pushes,
        }

    def to_json(self) -> str:
        """The scenario file's text (:meth:`to_dict`; floats written exactly, so it replays bit for bit)."""
        return json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n"


_TOP_KEYS = {
    "name", "description", "duration", "controller", "initial", "goal", "robot", "gains",
    "u_max", "dt", "posture_sign", "saturation", "theta_limit", "balance", "pushes",
}  # fmt: skip


def _check_pushes(pushes: Any, duration: float) -> tuple[tuple[float, float], ...]:
    """pushes as a tuple of (t, theta_dot) floats in time order (a stable sort), or ValueError naming the push."""
    if not isinstance(pushes, (tuple, list)):
        raise ValueError(f"pushes must be a list of (t, theta_dot) pairs, got {shown(pushes)}")
    if len(pushes) > MAX_PUSHES:
        raise ValueError(f"pushes: at most {MAX_PUSHES} pushes, got {len(pushes)}")
    out = []
    for i, p in enumerate(pushes):
        ok = isinstance(p, (tuple, list)) and len(p) == 2
        ok = ok and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in p)
        if not ok:
            raise ValueError(f"pushes[{i}] must be a pair (t in s, theta_dot in rad/s), got {shown(p)}")
        t, dv = float(p[0]), float(p[1])
        if not (math.isfinite(t) and 0.0 <= t <= duration):
            raise ValueError(f"pushes[{i}]: t = {shown(p[0])} s is not within the run, [0, {duration:g}] s")
        if not (math.isfinite(dv) and abs(dv) <= _PUSH_RATE):
            raise ValueError(
                f"pushes[{i}]: theta_dot = {shown(p[1])} is not allowed: a push changes the pitch rate by at most "
                f"{_PUSH_RATE:g} rad/s"
            )
        out.append((t, dv))
    return tuple(sorted(out, key=lambda p: p[0]))


_SECTIONS: dict[str, type] = {"initial": State, "goal": Posture, "robot": RobotParams, "gains": Gains}


def _check_text(name: str, value: Any, longest: int, *, empty: bool) -> None:
    """A name or description: a string of printable characters (no control characters, line breaks
    or lone surrogates, so that it can be printed anywhere), non-blank unless ``empty``, not too long."""
    what = "a printable string" if empty else "a non-empty printable string"
    if not (isinstance(value, str) and len(value) <= longest and value.isprintable() and (empty or value.strip())):
        raise ValueError(f"{name} must be {what} of at most {longest} characters, got {shown(value)}")


class _HugeInteger(float):
    """An integer literal of a scenario file too long for a float: infinite, and shown by its length."""

    digits: int

    def __new__(cls, digits: int) -> _HugeInteger:
        self = super().__new__(cls, math.inf)
        self.digits = digits
        return self

    def __repr__(self) -> str:
        return f"a {self.digits}-digit integer"


def _parse_int(text: str) -> int | float:
    # Python refuses to convert more than 4300 digits (and a float holds at most 309); keep the
    # length so that the key it belongs to is refused by name, with the length in the message
    return int(text) if len(text.lstrip("-")) <= 300 else _HugeInteger(len(text.lstrip("-")))


def _number(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"{where}: expected a finite number, got {shown(value)}")
    try:
        v = float(value)
    except OverflowError:  # an int too large for a float
        v = math.inf
    if not math.isfinite(v):
        raise ScenarioError(f"{where}: expected a finite number, got {shown(value)}")
    return v


def _keys(where: str, raw: dict[Any, Any], allowed: set[str]) -> None:
    """Refuse the first unknown key (in sorted order, keys that are not strings first)."""
    unknown = [k for k in raw if not isinstance(k, str)][:1] or sorted(k for k in raw if k not in allowed)
    if unknown:
        raise ScenarioError(f"{where}: unknown key {shown(unknown[0])}; allowed keys are {', '.join(sorted(allowed))}")


def _section(where: str, cls: type, raw: Any) -> Any:
    if not isinstance(raw, dict):
        raise ScenarioError(f"{where}: expected an object with keys from {_names(cls)}, got {shown(raw)}")
    _keys(where, raw, {f.name for f in dataclasses.fields(cls)})
    values = {k: _number(f"{where}.{k}", v) for k, v in raw.items()}
    try:
        return cls(**values)
    except ValueError as e:
        raise ScenarioError(f"{where}: {e}") from None


def _pushes(where: str, raw: Any) -> tuple[tuple[float, float], ...]:
    """The file's pushes, [{"t": s, "theta_dot": rad/s}, ...], as (t, theta_dot) pairs (checked by Scenario)."""
    if not isinstance(raw, list):
        raise ScenarioError(f'{where}: expected a list of {{"t": s, "theta_dot": rad/s}} objects, got {shown(raw)}')
    if len(raw) > MAX_PUSHES:
        raise ScenarioError(f"{where}: at most {MAX_PUSHES} pushes, got {len(raw)}")
    out = []
    for i, item in enumerate(raw):
        if not isinstance(item, dict):
            raise ScenarioError(f'{where}[{i}]: expected an object {{"t": s, "theta_dot": rad/s}}, got {shown(item)}')
        _keys(f"{where}[{i}]", item, {"t", "theta_dot"})
        if set(item) != {"t", "theta_dot"}:
            raise ScenarioError(f"{where}[{i}]: a push has both keys t and theta_dot")
        out.append((_number(f"{where}[{i}].t", item["t"]), _number(f"{where}[{i}].theta_dot", item["theta_dot"])))
    return tuple(out)


def _names(cls: type) -> str:
    return ", ".join(f.name for f in dataclasses.fields(cls))


def _label(text: str, width: int = 60) -> str:
    """A file name or source label for the start of a message: as is if printable, else escaped."""
    if len(text) > width:
        text = text[:width] + "..."
    return text if text.isprintable() else repr(text)[1:-1]


def parse_scenario(doc: Any, source: str = "scenario") -> Scenario:
    """Validate a decoded JSON document and build the Scenario; errors name the key.

    Raises ScenarioError (a ValueError) for anything but a valid scenario document, whatever it holds.
    """
    source = _label(str(source))
    if not isinstance(doc, dict):
        raise ScenarioError(f"{source}: a scenario must be a JSON object, got {shown(doc)}")
    _keys(source, doc, _TOP_KEYS)
    if "name" not in doc:
        raise ScenarioError(f"{source}: missing key 'name' (a short identifier, e.g. \"parallel-parking\")")
    parts = {k: _section(f"{source}: {k}", cls, doc[k]) for k, cls in _SECTIONS.items() if k in doc}
    if "pushes" in doc:
        parts["pushes"] = _pushes(f"{source}: pushes", doc["pushes"])
    cfg: dict[str, Any] = {}
    for key in ("duration", "dt", "theta_limit"):
        if key in doc:
            cfg[key] = _number(f"{source}: {key}", doc[key])
    if "u_max" in doc:
        cfg["u_max"] = None if doc["u_max"] is None else _number(f"{source}: u_max", doc["u_max"])
    for key in ("controller", "posture_sign", "saturation", "balance"):
        if key in doc:
            if not isinstance(doc[key], str):
                raise ScenarioError(f"{source}: {key} must be a string, got {shown(doc[key])}")
            cfg[key] = doc[key]
    try:
        config = SimConfig(**cfg)
        return Scenario(name=doc["name"], description=doc.get("description", ""), config=config, **parts)
    except ValueError as e:
        raise ScenarioError(f"{source}: {e}") from None


# A JSON string (with its escapes): removed before the brackets are counted
_JSON_STRING = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"', re.S)
_BRACKETS = re.compile(r"[^\[\]{}]+")


def _depth(text: str) -> int:
    """How deep objects and arrays nest in the JSON text (counted, not parsed: no recursion)."""
    depth = deepest = 0
    for ch in _BRACKETS.sub("", _JSON_STRING.sub('""', text)):
        depth += 1 if ch in "[{" else -1
        if depth > deepest:
            deepest = depth
            if deepest > MAX_DEPTH:
                break
    return deepest


def _exists(path: Path) -> bool:
    try:
        return path.exists()
    except (OSError, ValueError):  # a name too long, a NUL character
        return False


def _decode(data: bytes, label: str) -> str:
    """The text of a scenario file's bytes: at most MAX_FILE_BYTES, UTF-8 (a byte-order mark allowed)."""
    if len(data) > MAX_FILE_BYTES:
        raise ScenarioError(
            f"scenario file {label} is larger than {MAX_FILE_BYTES / 1e6:g} MB; a scenario is a few hundred bytes"
        )
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ScenarioError(f"scenario file {label} is not UTF-8 text: {e.reason} at byte {e.start}") from None


def _read(path: Path, label: str) -> bytes:
    """The bytes of a scenario file: a regular file, at most MAX_FILE_BYTES + 1 of them read."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(path, flags)  # non-blocking: opening a FIFO must not wait for a writer
    except FileNotFoundError:
        raise ScenarioError(f"scenario file {label} does not exist") from None
    except IsADirectoryError:
        raise ScenarioError(f"scenario file {label} is a directory, not a file") from None
    except (OSError, ValueError) as e:
        raise ScenarioError(f"scenario file {label} cannot be opened: {getattr(e, 'strerror', None) or e}") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise ScenarioError(f"scenario file {label} is a directory, not a file")
        if not stat.S_ISREG(st.st_mode):
            raise ScenarioError(f"scenario file {label} is not a regular file (a device, a FIFO or a socket)")
        with os.fdopen(fd, "rb", closefd=False) as f:
            return f.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise ScenarioError(f"scenario file {label} cannot be read: {e.strerror}") from None
    finally:
        os.close(fd)


def _from_text(content: str, source: str) -> Scenario:
    """A scenario from a file's text; ``source`` (the file's name) labels the messages."""
    label = _label(source)
    if _depth(content) > MAX_DEPTH:
        raise ScenarioError(f"{label}: objects or arrays nest more than {MAX_DEPTH} levels deep (a scenario needs 3)")
    try:
        doc = json.loads(content, parse_int=_parse_int)
    except json.JSONDecodeError as e:
        raise ScenarioError(f"{label}: not valid JSON: {e.msg} at line {e.lineno}, column {e.colno}") from None
    except RecursionError:  # a safety net: the count above reads valid JSON as the parser does
        raise ScenarioError(f"{label}: objects or arrays nest too deep") from None
    return parse_scenario(doc, source)


def scenario_from_bytes(data: bytes, source: str = "scenario.json") -> Scenario:
    """A scenario from the bytes of a file that did not come from disk (e.g. an upload), checked exactly as
    :func:`load_scenario` checks a file: size, UTF-8, nesting, JSON, keys and values. ScenarioError (one line,
    starting with ``source``) otherwise."""
    if not isinstance(data, (bytes, bytearray)):
        raise ScenarioError(f"a scenario file's content is bytes, got {shown(data)}")
    return _from_text(_decode(bytes(data[: MAX_FILE_BYTES + 1]), _label(str(source))), str(source))


def load_scenario(name_or_path: str | os.PathLike[str]) -> Scenario:
    """A bundled scenario by name, or a scenario file by path (ScenarioError if neither is usable)."""
    text = os.fspath(name_or_path)
    if not isinstance(text, str):
        raise ScenarioError(f"a scenario is given by a name or a path string, got {shown(text)}")
    if "\0" in text:
        raise ScenarioError(f"scenario name or path {shown(text)} contains a NUL character")
    path = Path(text)
    if not (text.endswith(".json") or os.sep in text or _exists(path)):
        path = scenario_dir() / f"{text}.json"
        if not _exists(path):
            names = ", ".join(bundled_scenarios()) or "(none found)"
            raise ScenarioError(
                f"unknown scenario {shown(text)}; bundled scenarios are: {names} (or give a path to a .json file)"
            )
    label = shown(text, width=160)  # paths: long enough to keep the file's name
    return _from_text(_decode(_read(path, label), label), path.name)


def bundled_scenarios() -> list[str]:
    """Names of the bundled scenarios, sorted."""
    d = scenario_dir()
    return sorted(p.stem for p in d.glob("*.json")) if d.is_dir() else []
