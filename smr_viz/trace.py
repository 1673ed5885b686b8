"""A run's history as frozen, named arrays; export to CSV and JSON."""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .arrays import copy_ring, searchsorted

__all__ = ["TRACE_FIELDS", "UNITS", "DESCRIPTIONS", "Trace", "History"]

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
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(TRACE_FIELDS)
        for row in self.data:
            w.writerow([repr(float(v)) for v in row])
        return buf.getvalue()

    def to_json(self, meta: dict[str, object] | None = None) -> str:
        doc: dict[str, object] = {"units": UNITS, "descriptions": DESCRIPTIONS, "columns": self.as_dict()}
        if meta:
            doc = {**meta, **doc}
        return json.dumps(doc, allow_nan=False, indent=None)

    def write(self, path: str | Path, meta: dict[str, object] | None = None) -> None:
        """Write CSV (``.csv``) or JSON (``.json``), chosen by the file's suffix."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix == ".csv":
            path.write_text(self.to_csv())
        elif suffix == ".json":
            path.write_text(self.to_json(meta))
        else:
            raise ValueError(f"cannot write {path.name!r}: the output file must end in .csv or .json")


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
