"""A design-space sweep described as data: the spec file, its stated limits, and the configurations it names.

A spec is a small JSON or TOML file (by its suffix)::

    scenario = "parallel-parking"        # a bundled scenario, a .json path (relative to the spec's folder),
                                         # or an inline scenario table in the scenario file format
    description = "..."                  # optional
    set = { duration = 10, u_max = 20 }  # optional: the base overrides, any name `--set` accepts
    metrics = ["settling_time", "peak_theta", "peak_u1"]   # optional: the metric columns (default DEFAULT_METRICS)
    band = [0.05, 0.05]                  # optional: the settling band (m, rad); default smr_viz.metrics.SETTLE_BAND
    chunk = 500                          # optional: configurations per chunk (default: chosen, see chunk_size)
    samples = 200                        # with random axes: the number of joint random samples
    seed = 1                             # with random axes: the seed (the same spec draws the same samples)

    [axes]                               # every name `--set` accepts (smr_viz.settings.settable_names)
    sigma = { grid = [-0.5, -0.1, 9] }   # lo, hi, n: numpy.linspace
    k_d = { log = [0.1, 10, 5] }         # lo, hi, n: numpy.geomspace (lo, hi of one sign)
    kappa = { values = [3, 5, 8] }       # a list (strings for controller, saturation, balance, posture_sign;
                                         # "none" or null for u_max)
    "initial.theta" = { random = [-0.3, 0.3] }   # uniform on [lo, hi)
    m_b = { random_log = [5, 50] }       # log-uniform on [lo, hi)

The configurations are the Cartesian product of the grid and list axes, crossed with ``samples`` joint
random samples (every random axis drawn together for each sample). Their order, which the ``index``
column of the result keeps, puts the parameter axes outside and the initial-state axes (``initial.*``)
inside, so consecutive configurations share their kernel parameters and run in one batch
(:mod:`smr_viz.designsweep.chunks`): the dimensions, outermost first, are the parameter axes in the
spec's order, the samples if any random axis is a parameter, the initial-state axes, and the samples if
every random axis is an initial state. Random sample i is drawn from ``numpy.random.default_rng([seed,
i // SAMPLE_BLOCK])``, so a chunk draws only its own samples and any executor draws the same ones.

Every value is checked when the spec is read, as ``--set`` checks it (:func:`smr_viz.settings.apply_settings`:
the same names, ranges and messages); what only a combination can refuse (a loop too stiff for dt, no
LQR gain) makes that configuration's row ``refused`` instead of stopping the sweep.

The stated limits (a sweep is big on purpose: these are its own, not one run's of smr_viz.limits):

``MAX_CONFIGURATIONS``  configurations of one spec: 1e7 (a million-point sweep is the use in view)
``MAX_AXES``            axes: 16
``MAX_AXIS_VALUES``     values of one grid or list axis: 1e5
``MAX_SWEEP_STEPS``     robot-steps of one sweep, configurations x steps of the longest run: 1e12
                        (about a day of this 2-core machine at 1e7 robot-steps/s; an hour of 25 such)
``MAX_CHUNK``           configurations per chunk: 1e5 (bounds a chunk's memory, see chunks.CHUNK_ROW_BYTES)
and each configuration is one run within smr_viz.limits.MAX_STEPS.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import stat
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..limits import check_run
from ..metrics import SETTLE_BAND, RunMetrics, check_band
from ..params import shown
from ..scenarios import Scenario, ScenarioError, load_scenario, parse_scenario
from ..settings import SettingError, apply_settings, settable_names

__all__ = [
    "SpecError",
    "Axis",
    "SweepSpec",
    "read_spec",
    "parse_spec",
    "METRICS",
    "DEFAULT_METRICS",
    "CHOICE_NAMES",
    "MAX_CONFIGURATIONS",
    "MAX_AXES",
    "MAX_AXIS_VALUES",
    "MAX_SWEEP_STEPS",
    "MAX_CHUNK",
    "MAX_SPEC_BYTES",
    "SAMPLE_BLOCK",
]

MAX_CONFIGURATIONS = 10_000_000
MAX_AXES = 16
MAX_AXIS_VALUES = 100_000
MAX_SWEEP_STEPS = 1e12
MAX_CHUNK = 100_000
MAX_SPEC_BYTES = 4_000_000  # a list axis of 1e5 numbers fits
MAX_SEED = 2**63 - 1
SAMPLE_BLOCK = 1024  # random samples drawn per generator (sample i from the generator of block i // SAMPLE_BLOCK)

AXIS_KINDS = ("values", "grid", "log", "random", "random_log")
CHOICE_NAMES = ("controller", "posture_sign", "saturation", "balance")
_SPEC_KEYS = ("scenario", "description", "set", "axes", "metrics", "band", "chunk", "samples", "seed")

# The metric columns a sweep can report: the numeric fields of the metrics record (smr_viz.metrics.RunMetrics).
METRICS: tuple[str, ...] = tuple(
    f.name for f in dataclasses.fields(RunMetrics) if f.name not in ("settle_band", "status")
)
DEFAULT_METRICS: tuple[str, ...] = (
    "settling_time", "peak_theta", "peak_u1", "peak_u2", "effort", "final_position_error", "final_heading_error",
    "time_at_bound", "t_end",
)  # fmt: skip


class SpecError(ValueError):
    """A spec that cannot be used; the message (one line) names the file, the key and what is allowed."""


Value = float | str | None


@dataclass(frozen=True)
class Axis:
    """One axis of a sweep: the parameter ``name`` (a ``--set`` name) and how its values are given.

    ``kind`` is one of AXIS_KINDS; ``values`` holds the values of a list axis and the computed values
    of a grid (``grid``, ``log``); a random axis (``random``, ``random_log``) holds its range ``lo``, ``hi``.
    """

    name: str
    kind: str
    values: tuple[Value, ...] = ()
    lo: float = 0.0
    hi: float = 0.0

    @property
    def initial(self) -> bool:
        """Whether the axis sets an initial state (varies within one batch of the kernel)."""
        return self.name.startswith("initial.")

    @property
    def random(self) -> bool:
        return self.kind in ("random", "random_log")

    @property
    def numeric(self) -> bool:
        return self.name not in CHOICE_NAMES

    def describe(self) -> dict[str, Any]:
        if self.random:
            return {self.kind: [self.lo, self.hi]}
        return {"values": list(self.values)}


@dataclass(frozen=True)
class SweepSpec:
    """A parsed, checked spec (see the module docstring); ``base`` is the scenario with ``set`` applied."""

    base: Scenario
    axes: tuple[Axis, ...]
    metrics: tuple[str, ...] = DEFAULT_METRICS
    band: tuple[float, float] = SETTLE_BAND
    chunk: int | None = None
    samples: int = 0
    seed: int = 0
    description: str = ""
    source: str = "spec"

    # ---- the configuration space --------------------------------------------------------------------
    @property
    def grid_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if not a.random)

    @property
    def random_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if a.random)

    @property
    def samples_are_parameters(self) -> bool:
        """Whether a random sample changes the kernel parameters (some random axis is not an initial state)."""
        return any(not a.initial for a in self.random_axes)

    def dims(self) -> list[tuple[str, int]]:
        """The dimensions of the configuration space, outermost first: (axis name or "samples", size)."""
        outer = [(a.name, len(a.values)) for a in self.grid_axes if not a.initial]
        inner = [(a.name, len(a.values)) for a in self.grid_axes if a.initial]
        if self.random_axes:
            (outer if self.samples_are_parameters else inner).append(("samples", self.samples))
        return outer + inner

    @property
    def configurations(self) -> int:
        return math.prod(n for _, n in self.dims())

    @property
    def group_size(self) -> int:
        """Consecutive configurations that share their kernel parameters (differ only in the initial state)."""
        inner = [a.name for a in self.grid_axes if a.initial]
        if self.random_axes and not self.samples_are_parameters:
            inner.append("samples")
        return math.prod(n for name, n in self.dims() if name in inner)

    def longest_run(self) -> tuple[float, float]:
        """(the longest duration, the smallest dt) any configuration has (s)."""
        durations = [self.base.config.duration]
        dts = [self.base.config.dt]
        for a in self.axes:
            if a.name in ("duration", "dt"):
                vals = [a.lo, a.hi] if a.random else [float(v) for v in a.values]  # type: ignore[arg-type]
                (durations if a.name == "duration" else dts).extend(vals)
        return max(durations), min(dts)

    def steps_bound(self) -> float:
        """Steps of the longest run (without substeps)."""
        duration, dt = self.longest_run()
        return float(round(duration / dt))

    def values(self, start: int, stop: int) -> dict[str, list[Value] | np.ndarray]:
        """The axis values of configurations start .. stop - 1, by axis name (float64 arrays for numeric grid and
        random axes, lists for choice axes and u_max, whose values may be None)."""
        idx = np.arange(start, stop, dtype=np.int64)
        dims = self.dims()
        coords = np.unravel_index(idx, [n for _, n in dims]) if dims else ()
        where = {name: c for (name, _), c in zip(dims, coords, strict=True)}
        out: dict[str, list[Value] | np.ndarray] = {}
        for a in self.grid_axes:
            sel = where[a.name]
            if a.numeric and a.name != "u_max":
                out[a.name] = np.asarray(a.values, dtype=np.float64)[sel]
            else:
                out[a.name] = [a.values[int(i)] for i in sel]
        if self.random_axes:
            draws = self.random_values(where["samples"])
            for j, a in enumerate(self.random_axes):
                out[a.name] = draws[:, j]
        return out

    def random_values(self, samples: np.ndarray) -> np.ndarray:
        """The random axes' values of the given sample numbers, (len(samples), number of random axes)."""
        axes = self.random_axes
        out = np.empty((samples.size, len(axes)))
        if samples.size == 0:
            return out
        blocks = samples // SAMPLE_BLOCK
        for b in np.unique(blocks):
            u = np.random.default_rng([self.seed, int(b)]).random((SAMPLE_BLOCK, len(axes)))
            rows = blocks == b
            picked = u[samples[rows] - b * SAMPLE_BLOCK]
            for j, a in enumerate(axes):
                if a.kind == "random":
                    out[rows, j] = a.lo + (a.hi - a.lo) * picked[:, j]
                else:  # log-uniform between lo and hi of one sign
                    sign = -1.0 if a.lo < 0 else 1.0
                    la, lb = math.log(abs(a.lo)), math.log(abs(a.hi))
                    out[rows, j] = sign * np.exp(la + (lb - la) * picked[:, j])
        return out

    # ---- identity -------------------------------------------------------------------------------------
    def canonical(self) -> dict[str, Any]:
        """The spec as plain data that names every configuration and every number of its rows."""
        return {
            "scenario": self.base.to_dict(),
            "axes": [{"name": a.name, **a.describe()} for a in self.axes],
            "metrics": list(self.metrics),
            "band": list(self.band),
            "samples": self.samples,
            "seed": self.seed,
        }

    def digest(self) -> str:
        text = json.dumps(self.canonical(), sort_keys=True, allow_nan=False, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()


# ---- reading -----------------------------------------------------------------------------------------
def _read_text(path: Path) -> str:
    label = shown(str(path), width=160)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(path, flags)  # non-blocking: a FIFO must not wait for a writer
    except FileNotFoundError:
        raise SpecError(f"sweep spec {label} does not exist") from None
    except IsADirectoryError:
        raise SpecError(f"sweep spec {label} is a directory, not a file") from None
    except (OSError, ValueError) as e:
        raise SpecError(f"sweep spec {label} cannot be opened: {getattr(e, 'strerror', None) or e}") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise SpecError(f"sweep spec {label} is a directory, not a file")
        if not stat.S_ISREG(st.st_mode):
            raise SpecError(f"sweep spec {label} is not a regular file")
        with os.fdopen(fd, "rb", closefd=False) as f:
            data = f.read(MAX_SPEC_BYTES + 1)
    except OSError as e:
        raise SpecError(f"sweep spec {label} cannot be read: {e.strerror}") from None
    finally:
        os.close(fd)
    if len(data) > MAX_SPEC_BYTES:
        raise SpecError(f"sweep spec {label} is larger than {MAX_SPEC_BYTES / 1e6:g} MB")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise SpecError(f"sweep spec {label} is not UTF-8 text: {e.reason} at byte {e.start}") from None


def read_spec(path: str | os.PathLike[str]) -> SweepSpec:
    """Read and check a spec file (``.json`` or ``.toml``); SpecError saying what is wrong."""
    p = Path(path)
    name = shown(p.name, width=80)
    suffix = p.suffix.lower()
    if suffix not in (".json", ".toml"):
        raise SpecError(f"sweep spec {name}: the file must end in .json or .toml")
    text = _read_text(p)
    try:
        if suffix == ".json":
            doc = json.loads(text, parse_constant=_no_constant)
        else:
            doc = tomllib.loads(text)
    except json.JSONDecodeError as e:
        raise SpecError(f"{name}: not valid JSON: {e.msg} at line {e.lineno}, column {e.colno}") from None
    except tomllib.TOMLDecodeError as e:
        raise SpecError(f"{name}: not valid TOML: {str(e).splitlines()[0]}") from None
    except RecursionError:
        raise SpecError(f"{name}: objects or arrays nest too deep") from None
    except ValueError as e:  # e.g. an integer of more digits than Python converts, NaN
        raise SpecError(f"{name}: not a valid spec: {e}") from None
    return parse_spec(doc, name, folder=p.parent)


def _no_constant(text: str) -> float:
    raise ValueError(f"{text} is not a number a spec may hold")


def _number(where: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise SpecError(f"{where}: expected a number, got {shown(v)}")
    try:
        f = float(v)
    except OverflowError:
        f = math.inf
    if not math.isfinite(f):
        raise SpecError(f"{where}: expected a finite number, got {shown(v)}")
    return f


def _whole(where: str, v: object, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise SpecError(f"{where}: expected a whole number from {lo} to {hi:.3g}, got {shown(v)}")
    return int(v)


def _as_text(name: str, v: Value) -> str:
    """A value as ``--set`` takes it (a float's repr round-trips exactly)."""
    if v is None:
        return "none"
    return v if isinstance(v, str) else repr(float(v))


def _value(where: str, name: str, v: object) -> Value:
    """One value of parameter ``name`` as the spec gives it: a number, or a string for a choice, or none for u_max."""
    if name in CHOICE_NAMES:
        if not isinstance(v, str):
            raise SpecError(f"{where}: {name} takes a string, got {shown(v)}")
        return v
    if name == "u_max" and (v is None or (isinstance(v, str) and v.lower() in ("none", "null", "inf"))):
        return None
    return _number(where, v)


def _check_values(where: str, base: Scenario, name: str, values: Sequence[Value]) -> None:
    """Each distinct kind of value is tried on the base scenario as ``--set`` would take it."""
    if name in CHOICE_NAMES or name == "u_max":
        tried = list(dict.fromkeys(values))
    else:
        nums = [float(v) for v in values if v is not None]
        tried = [min(nums), max(nums)] if nums else []  # the ranges are intervals: the ends decide
    for v in tried:
        try:
            apply_settings(base, [f"{name}={_as_text(name, v)}"])
        except SettingError as e:
            raise SpecError(f"{where}: {str(e).removeprefix('--set: ').removeprefix('--set ')}") from None


def _flatten(where: str, table: object) -> dict[str, object]:
    """A table of names; TOML's dotted keys (initial.theta = ...) arrive nested and are flattened back."""
    if not isinstance(table, dict):
        raise SpecError(f"{where}: expected a table of parameter names, got {shown(table)}")
    out: dict[str, object] = {}
    for key, v in table.items():
        if key in ("initial", "goal") and isinstance(v, dict) and not (set(v) & set(AXIS_KINDS)):
            for sub, w in v.items():
                out[f"{key}.{sub}"] = w
        else:
            out[str(key)] = v
    return out


def _known(where: str, name: str) -> None:
    if name not in settable_names():
        raise SpecError(f"{where}: unknown parameter {shown(name)}; the names are those of --set: "
                        f"{', '.join(settable_names())}")  # fmt: skip


def _axis(where: str, name: str, doc: object, base: Scenario) -> Axis:
    _known(where, name)
    if not isinstance(doc, dict) or len(doc) != 1 or next(iter(doc)) not in AXIS_KINDS:
        raise SpecError(f"{where}: an axis is one of {{values = [...]}}, {{grid = [lo, hi, n]}}, {{log = [lo, hi, n]}}, "
                        f"{{random = [lo, hi]}}, {{random_log = [lo, hi]}}; got {shown(doc)}")  # fmt: skip
    kind, arg = next(iter(doc.items()))
    where = f"{where}.{kind}"
    if not isinstance(arg, list):
        raise SpecError(f"{where}: expected an array, got {shown(arg)}")
    if kind != "values" and name in CHOICE_NAMES:
        raise SpecError(f"{where}: {name} is a choice; give its values as a list (values = [...])")
    if kind == "values":
        if not 1 <= len(arg) <= MAX_AXIS_VALUES:
            raise SpecError(f"{where}: a list axis has 1 to {MAX_AXIS_VALUES:.0e} values, got {len(arg)}")
        values = tuple(_value(f"{where}[{i}]", name, v) for i, v in enumerate(arg))
        _check_values(where, base, name, values)
        return Axis(name, kind, values)
    if kind in ("grid", "log"):
        if len(arg) != 3:
            raise SpecError(f"{where}: expected [lo, hi, n], got an array of {len(arg)} items")
        lo, hi = _number(f"{where}[0]", arg[0]), _number(f"{where}[1]", arg[1])
        n = _whole(f"{where}[2]", arg[2], 1, MAX_AXIS_VALUES)
        if kind == "log" and not (lo * hi > 0):
            raise SpecError(f"{where}: a log grid needs lo and hi of one sign, both nonzero; got {lo:g}, {hi:g}")
        _check_values(where, base, name, [lo, hi])
        grid = np.linspace(lo, hi, n) if kind == "grid" else np.geomspace(lo, hi, n)
        return Axis(name, kind, tuple(float(v) for v in grid))
    if len(arg) != 2:
        raise SpecError(f"{where}: expected [lo, hi], got an array of {len(arg)} items")
    lo, hi = _number(f"{where}[0]", arg[0]), _number(f"{where}[1]", arg[1])
    if not lo < hi:
        raise SpecError(f"{where}: expected lo < hi, got {lo:g}, {hi:g}")
    if kind == "random_log" and not (lo * hi > 0):
        raise SpecError(f"{where}: a log-uniform range needs lo and hi of one sign, both nonzero; got {lo:g}, {hi:g}")
    _check_values(where, base, name, [lo, hi])
    return Axis(name, kind, (), lo, hi)


def _base(label: str, doc: object, folder: Path | None) -> Scenario:
    where = f"{label}: scenario"
    if isinstance(doc, dict):
        try:
            return parse_scenario(doc, where)
        except ScenarioError as e:
            raise SpecError(str(e)) from None
    if not isinstance(doc, str) or not doc:
        raise SpecError(
            f"{where}: expected a bundled scenario's name, a .json path or a scenario table, got {shown(doc)}"
        )
    text = doc
    if folder is not None and (text.endswith(".json") or "/" in text) and not os.path.isabs(text):
        text = str(folder / text)
    try:
        return load_scenario(text)
    except ScenarioError as e:
        raise SpecError(f"{where}: {e}") from None


def parse_spec(doc: object, label: str = "spec", *, folder: Path | None = None) -> SweepSpec:
    """Check a spec document (the parsed JSON or TOML); ``folder`` resolves a relative scenario path."""
    if not isinstance(doc, dict):
        raise SpecError(f"{label}: a spec is a table (a JSON object), got {shown(doc)}")
    unknown = [k for k in doc if k not in _SPEC_KEYS]
    if unknown:
        raise SpecError(f"{label}: unknown key {shown(unknown[0])}; a spec has {', '.join(_SPEC_KEYS)}")
    if "scenario" not in doc:
        raise SpecError(f"{label}: missing key 'scenario' (a bundled scenario's name, e.g. \"parallel-parking\")")
    base = _base(label, doc["scenario"], folder)
    overrides = _flatten(f"{label}: set", doc.get("set", {}))
    items = []
    for name, v in overrides.items():
        _known(f"{label}: set", name)
        items.append(f"{name}={_as_text(name, _value(f'{label}: set.{name}', name, v))}")
    try:
        base = apply_settings(base, items)
    except SettingError as e:
        raise SpecError(f"{label}: set: {str(e).removeprefix('--set: ').removeprefix('--set ')}") from None
    axes_doc = _flatten(f"{label}: axes", doc.get("axes", {}))
    if len(axes_doc) > MAX_AXES:
        raise SpecError(f"{label}: axes: at most {MAX_AXES} axes, got {len(axes_doc)}")
    axes = tuple(_axis(f"{label}: axes.{name}", name, a, base) for name, a in axes_doc.items())
    metrics = doc.get("metrics", list(DEFAULT_METRICS))
    if not isinstance(metrics, list) or not metrics or not all(isinstance(m, str) for m in metrics):
        raise SpecError(f"{label}: metrics: expected a non-empty list of names among {', '.join(METRICS)}")
    for m in metrics:
        if m not in METRICS:
            raise SpecError(f"{label}: metrics: unknown metric {shown(m)}; choose among {', '.join(METRICS)}")
    if len(set(metrics)) != len(metrics):
        raise SpecError(f"{label}: metrics: a metric is named twice")
    band = doc.get("band", list(SETTLE_BAND))
    if not isinstance(band, list) or len(band) != 2:
        raise SpecError(f"{label}: band: expected [distance in m, heading in rad], got {shown(band)}")
    try:
        band_t = check_band((_number(f"{label}: band[0]", band[0]), _number(f"{label}: band[1]", band[1])))
    except ValueError as e:
        raise SpecError(f"{label}: band: {e}") from None
    chunk = doc.get("chunk")
    chunk_n = None if chunk is None else _whole(f"{label}: chunk", chunk, 1, MAX_CHUNK)
    random = [a for a in axes if a.random]
    if random:
        for key in ("samples", "seed"):
            if key not in doc:
                raise SpecError(
                    f"{label}: random axes ({random[0].name}) need '{key}' (samples = how many, seed = an integer)"
                )
        samples = _whole(f"{label}: samples", doc["samples"], 1, MAX_CONFIGURATIONS)
        seed = _whole(f"{label}: seed", doc["seed"], 0, MAX_SEED)
    else:
        for key in ("samples", "seed"):
            if key in doc:
                raise SpecError(f"{label}: '{key}' is for random axes and this spec has none")
        samples, seed = 0, 0
    description = doc.get("description", "")
    if not isinstance(description, str) or len(description) > 1000 or not description.isprintable():
        raise SpecError(f"{label}: description: expected printable text of at most 1000 characters")
    spec = SweepSpec(base, axes, tuple(metrics), band_t, chunk_n, samples, seed, description, label)
    _check_size(spec, label)
    return spec


def _check_size(spec: SweepSpec, label: str) -> None:
    sizes = [n for _, n in spec.dims()]
    total = math.prod(sizes)  # exact (Python integers), however many axes
    if total > MAX_CONFIGURATIONS:
        shape = " x ".join(str(n) for n in sizes)
        raise SpecError(f"{label}: {shape} = {total:.3g} configurations; a sweep is limited to "
                        f"{MAX_CONFIGURATIONS:.0e} configurations per spec: use fewer values or split it")  # fmt: skip
    duration, dt = spec.longest_run()
    try:
        steps = check_run(duration, dt, duration_name="the longest duration", dt_name="the smallest dt")
    except ValueError as e:
        raise SpecError(f"{label}: each configuration is one run: {e}") from None
    work = total * steps
    if work > MAX_SWEEP_STEPS:
        raise SpecError(
            f"{label}: {total:.3g} configurations x {steps:.3g} steps = {work:.3g} robot-steps; a sweep is limited to "
            f"{MAX_SWEEP_STEPS:.0e} robot-steps (about a day of a 2-core machine): use fewer configurations or "
            "shorter runs"
        )
