"""A run's history as frozen, named arrays; export to CSV, JSON and Parquet.

The writers stream: a file is written a block of rows (CSV, Parquet) or of one column's values (JSON) at a
time, so an export needs memory for one block beside the trace, whatever its length. CSV and JSON hold each
float as the shortest text that reads back to the same bits, written by orjson (the Ryu algorithm, ~15x faster
than Python's ``repr``, which finds the same digits: ``1e-7`` where ``repr`` writes ``1e-07``). Parquet (with
pyarrow) holds the float64 columns themselves, with each column's unit
and description in its field's metadata and the run's description (``meta``) in the file's.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import orjson

from .arrays import copy_ring, searchsorted

__all__ = ["TRACE_FIELDS", "UNITS", "DESCRIPTIONS", "FORMATS", "Trace", "History", "ExportError", "check_format"]

FORMATS: tuple[str, ...] = (".csv", ".json", ".parquet")  # what Trace.write writes, by the file's suffix
BLOCK_ROWS = 8192  # rows per block of a streamed CSV or Parquet file (~1 MB of CSV text)
BLOCK_VALUES = 65536  # values per block of a JSON column


class ExportError(ValueError):
    """A trace that cannot be written as asked (the format, or pyarrow missing); the message says why."""


TRACE_FIELDS: tuple[str, ...] = (
    "t", "x", "y", "psi", "varphi", "theta", "psi_dot", "varphi_dot", "theta_dot",
    "u1", "u2", "tau1", "tau2", "E", "E_c", "u_s", "F",
)  # fmt: skip
UNITS: dict[str, str] = {
    "t": "s", "x": "m", "y": "m", "psi": "rad", "varphi": "rad", "theta": "rad",
    "psi_dot": "rad/s", "varphi_dot": "rad/s", "theta_dot": "rad/s",
    "u1": "N m", "u2": "N m", "tau1": "N m", "tau2": "N m", "E": "J", "E_c": "J", "u_s": "N m", "F": "m^2",
}  # fmt: skip
DESCRIPTIONS: dict[str, str] = {
    "t": "time",
    "x": "axle midpoint, x",
    "y": "axle midpoint, y",
    "psi": "yaw (heading)",
    "varphi": "mean wheel angle (phi1 + phi2) / 2",
    "theta": "pitch of the body from the upright",
    "psi_dot": "yaw rate",
    "varphi_dot": "mean wheel speed",
    "theta_dot": "pitch rate",
    "u1": "input on varphi (eq. 31; the reaction -u1 acts on theta)",
    "u2": "input on psi (eq. 31)",
    "tau1": "motor torque on the right wheel (wheel_1, at -l/2 along the axle, angle phi1 = varphi + (l/2r) psi)",
    "tau2": "motor torque on the left wheel (wheel_2, at +l/2, angle phi2 = varphi - (l/2r) psi)",
    "E": "total mechanical energy T + V (eq. 29)",
    "E_c": "shaped energy of the controlled Lagrangian (eq. 16)",
    "u_s": "balance input of eq. 19 inside u1 (the LQR baseline's in its place; 0 with no controller)",
    "F": "Lyapunov function of eq. 23 at the posture error (psi^2 / kappa + |s|^2 + (k_F + 1) psi~^2, "
    "angles counted as lengths in m)",
}


@dataclass(frozen=True)
class Trace:
    """Rows of [t, x, y, psi, varphi, theta, psi_dot, varphi_dot, theta_dot, u1, u2, tau1, tau2, E, E_c, u_s, F].

    ``trace["theta"]`` (or ``trace.theta``) gives one column as a read-only array. Units: :data:`UNITS`;
    what each column is: :data:`DESCRIPTIONS`. The wheel torques are tau1 = u1/2 + (r/l) u2 on the right
    wheel and tau2 = u1/2 - (r/l) u2 on the left one (u1 = tau1 + tau2, u2 = (l/2r)(tau1 - tau2): the
    generalized forces of eq. 31 by virtual work; :func:`smr_viz.kernels.control.wheel_torques`).
    """

    data: np.ndarray

    def __post_init__(self) -> None:
        data = np.array(self.data, dtype=np.float64, copy=True).reshape(-1, len(TRACE_FIELDS))
        data.setflags(write=False)
        object.__setattr__(self, "data", data)

    @classmethod
    def adopt(cls, data: np.ndarray) -> Trace:
        """A trace over ``data`` itself, not a copy: for a fresh float64 array of trace rows that the
        caller hands over (it becomes read-only), such as :meth:`History.rows` makes."""
        if data.dtype != np.float64 or data.ndim != 2 or data.shape[1] != len(TRACE_FIELDS):
            raise ValueError(
                f"a trace adopts a float64 array of shape (n, {len(TRACE_FIELDS)}), got {data.dtype} {data.shape}"
            )
        trace = object.__new__(cls)
        data.setflags(write=False)
        object.__setattr__(trace, "data", data)
        return trace

    def __len__(self) -> int:
        return int(self.data.shape[0])

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[:, TRACE_FIELDS.index(name)]
        except ValueError:
            raise KeyError(f"no trace field {name!r}; fields are {', '.join(TRACE_FIELDS)}") from None

    def __getattr__(self, name: str) -> np.ndarray:
        if name in TRACE_FIELDS:
            return self[name]
        raise AttributeError(name)

    def as_dict(self) -> dict[str, list[float]]:
        return {n: self[n].tolist() for n in TRACE_FIELDS}

    def to_csv(self) -> str:
        """The trace as CSV text (header, then one line per row); :meth:`write` streams the same text to a file."""
        return b"".join(self._csv_blocks()).decode()

    def to_json(self, meta: dict[str, object] | None = None) -> str:
        """The trace as JSON: ``meta``'s entries, then units, descriptions and the columns (lists of numbers)."""
        return b"".join(self._json_blocks(meta)).decode()

    def _csv_blocks(self) -> Iterator[bytes]:
        yield (",".join(TRACE_FIELDS) + "\n").encode()
        for i in range(0, len(self), BLOCK_ROWS):
            block = self.data[i : i + BLOCK_ROWS]  # C-contiguous rows
            if np.isfinite(block).all():
                # "[[a,b],[c,d]]": every float as the shortest text that reads back to its bits (orjson: Ryu)
                yield orjson.dumps(block, option=orjson.OPT_SERIALIZE_NUMPY)[2:-2].replace(b"],[", b"\n") + b"\n"
            else:  # orjson writes null for inf and NaN; Python's repr writes inf, nan (which csv readers take)
                yield "".join(",".join(map(repr, row)) + "\n" for row in block.tolist()).encode()

    def _json_blocks(self, meta: dict[str, object] | None) -> Iterator[bytes]:
        if not np.isfinite(self.data).all():  # what json.dumps(..., allow_nan=False) refuses
            raise ValueError("Out of range float values are not JSON compliant")
        head = {k: v for k, v in (meta or {}).items() if k not in ("units", "descriptions", "columns")}
        text = json.dumps({**head, "units": UNITS, "descriptions": DESCRIPTIONS}, allow_nan=False)
        yield (text[:-1] + ', "columns": {').encode()
        for j, name in enumerate(TRACE_FIELDS):
            yield ("" if j == 0 else ", ").encode() + json.dumps(name).encode() + b": ["
            for i in range(0, len(self), BLOCK_VALUES):
                values = np.ascontiguousarray(self.data[i : i + BLOCK_VALUES, j])
                yield (b"" if i == 0 else b",") + orjson.dumps(values, option=orjson.OPT_SERIALIZE_NUMPY)[1:-1]
            yield b"]"
        yield b"}}"

    def write(self, path: str | Path, meta: dict[str, object] | None = None) -> None:
        """Write CSV (``.csv``), JSON (``.json``) or Parquet (``.parquet``), chosen by the file's suffix, streamed.

        ``meta`` (JSON-ready: the scenario, the status, the summary) goes into a JSON file's top level and a
        Parquet file's metadata (key ``smr_viz``); CSV has the columns only. ExportError for another suffix, or
        for Parquet without pyarrow."""
        path = Path(path)
        check_format(path)
        suffix = path.suffix.lower()
        if suffix == ".parquet":
            self._write_parquet(path, meta)
            return
        blocks = self._csv_blocks() if suffix == ".csv" else self._json_blocks(meta)
        first = next(blocks)  # a trace JSON refuses fails here, before the file is touched
        with path.open("wb") as f:
            f.write(first)
            for block in blocks:
                f.write(block)

    def _write_parquet(self, path: Path, meta: dict[str, object] | None) -> None:
        pa, pq = _pyarrow()
        fields = [
            pa.field(n, pa.float64(), nullable=False, metadata={"unit": UNITS[n], "description": DESCRIPTIONS[n]})
            for n in TRACE_FIELDS
        ]
        info = json.dumps({**(meta or {}), "units": UNITS}, allow_nan=True)
        schema = pa.schema(fields, metadata={"smr_viz": info})
        with pq.ParquetWriter(path, schema) as writer:
            for i in range(0, max(len(self), 1), BLOCK_ROWS):
                block = self.data[i : i + BLOCK_ROWS]
                writer.write_table(pa.table([block[:, j] for j in range(len(TRACE_FIELDS))], schema=schema))


def check_format(path: str | Path) -> None:
    """ExportError unless :meth:`Trace.write` can write ``path``'s format here (its suffix; pyarrow for Parquet)."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise ExportError(f"cannot write {Path(path).name!r}: the output file must end in .csv, .json or .parquet")
    if suffix == ".parquet":
        _pyarrow()


def _pyarrow() -> tuple[Any, Any]:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ExportError(
            "writing Parquet needs pyarrow, which is not installed: pip install pyarrow (or write .csv, .json)"
        ) from None
    return pa, pq


class History:
    """A bounded ring buffer of trace rows; the oldest rows are dropped when it is full."""

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"history capacity must be at least 1, got {capacity}")
        self._buf = np.empty((capacity, len(TRACE_FIELDS)))
        self._start = 0
        self._len = 0

    @property
    def capacity(self) -> int:
        return int(self._buf.shape[0])

    def __len__(self) -> int:
        return self._len

    def clear(self) -> None:
        self._start = 0
        self._len = 0

    def extend(self, rows: np.ndarray) -> None:
        cap = self.capacity
        rows = rows[-cap:]
        n = rows.shape[0]
        if n == 0:
            return
        end = (self._start + self._len) % cap
        first = min(n, cap - end)
        self._buf[end : end + first] = rows[:first]
        self._buf[: n - first] = rows[first:]
        overflow = max(0, self._len + n - cap)
        self._len = min(cap, self._len + n)
        self._start = (self._start + overflow) % cap

    def last(self) -> np.ndarray | None:
        if self._len == 0:
            return None
        return self._buf[(self._start + self._len - 1) % self.capacity].copy()

    def first(self) -> np.ndarray | None:
        """The oldest row kept (a copy), None if there is none."""
        if self._len == 0:
            return None
        return self._buf[self._start].copy()

    def rows(self, since_t: float | None = None) -> np.ndarray:
        """The rows, oldest first (a copy), optionally only those at t >= since_t.

        The live app reads its recent history this way for every frame it plots: the copy and the cut
        are compiled and keep the GIL (smr_viz.arrays).
        """
        out = np.empty((self._len, self._buf.shape[1]))
        copy_ring(self._buf, self._start, self._len, out)
        if since_t is not None:
            out = out[searchsorted(out[:, 0], since_t, False) :]  # a history's times never decrease
        return out

    def trace(self, since_t: float | None = None) -> Trace:
        return Trace.adopt(self.rows(since_t))  # rows() is a fresh copy
