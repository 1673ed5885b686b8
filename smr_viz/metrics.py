"""A run's summary, computed from every integration step: :class:`RunMetrics`.

The compiled step loops fold every integration step (every substep) into a metrics record
(:mod:`smr_viz.kernels.metrics`), so the peaks, the effort and the settling time do not depend on how
often the trace is sampled. :meth:`smr_viz.simulator.Simulator.metrics` and
:func:`smr_viz.kernels.batch.run_batch` give the same record, bit for bit; everything that reports a
summary (the command line, the saturation sweep, the region-of-attraction map) reads it from there.

Settling is defined once: the last time at which the posture error was outside a band (distance to
the goal > band position or |heading error| > band heading). The band is an explicit choice of whoever
makes the record; SETTLE_BAND (0.02 m, 0.02 rad) is the default and the band of
:meth:`~smr_viz.simulator.Simulator.converged`; the saturation sweep uses its own, wider reach band
(:data:`smr_viz.sweep.REACH_BAND`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .kernels import metrics as K

__all__ = ["SETTLE_POSITION", "SETTLE_HEADING", "SETTLE_BAND", "RunMetrics", "new_records", "check_band"]

SETTLE_POSITION = 0.02  # m
SETTLE_HEADING = 0.02  # rad
SETTLE_BAND: tuple[float, float] = (SETTLE_POSITION, SETTLE_HEADING)


def check_band(band: tuple[float, float]) -> tuple[float, float]:
    """band as two floats if both are positive and finite, else ValueError."""
    try:
        pos, head = (float(v) for v in band)
    except (TypeError, ValueError):
        raise ValueError(f"a settling band is (distance in m, heading in rad), got {band!r}") from None
    if not (math.isfinite(pos) and pos > 0 and math.isfinite(head) and head > 0):
        raise ValueError(f"a settling band must be two positive finite numbers (m, rad), got {band!r}")
    return pos, head


def new_records(n: int, band: tuple[float, float] = SETTLE_BAND) -> np.ndarray:
    """n empty metrics records (an (n, N_METRICS) array) with the settling band, e.g. for run_batch."""
    pos, head = check_band(band)
    row = np.empty(K.N_METRICS)
    K.init_metrics(row, pos, head)
    return np.tile(row, (n, 1))


@dataclass(frozen=True)
class RunMetrics:
    """A run's summary from every integration step (kernels.metrics), up to and including its last state.

    Peaks are of |theta| (rad), |u1|, |u2| (N m, the inputs applied) and |tau1|, |tau2| (N m, the right and
    the left wheel's motor torque), each with the first time it was reached. ``effort`` is the integral of
    u1^2 + u2^2 dt (N^2 m^2 s, trapezoidal over the steps); ``time_at_bound`` the time with |u1| or |u2|
    at u_max (s; 0 without a bound); ``last_outside`` the last time the posture error was outside
    ``settle_band`` (None: never); ``settling_time`` that time (0 if never outside) when the run is ``ok``
    and ends inside the band, else None. ``steps`` counts the integration steps (substeps) summarized.
    """

    t_end: float
    steps: int
    peak_theta: float
    t_peak_theta: float
    peak_u1: float
    t_peak_u1: float
    peak_u2: float
    t_peak_u2: float
    peak_tau1: float
    t_peak_tau1: float
    peak_tau2: float
    t_peak_tau2: float
    effort: float
    time_at_bound: float
    settle_band: tuple[float, float]
    last_outside: float | None
    settling_time: float | None
    final_position_error: float
    final_heading_error: float
    status: str

    @classmethod
    def from_record(cls, record: np.ndarray, final_error: tuple[float, float], status: str) -> RunMetrics:
        """From a record with its last state folded in (kernels.metrics.fold_state), the final posture error
        (m, rad) and the run's status (ok / fallen / diverged)."""
        r = np.asarray(record, dtype=np.float64)
        band = (float(r[K.M_BAND_POSITION]), float(r[K.M_BAND_HEADING]))
        last_out = float(r[K.M_LAST_OUT])
        inside = final_error[0] <= band[0] and final_error[1] <= band[1]
        settled = status == "ok" and inside
        return cls(
            t_end=float(r[K.M_T]),
            steps=int(r[K.M_STEPS]),
            peak_theta=float(r[K.M_THETA]),
            t_peak_theta=float(r[K.M_T_THETA]),
            peak_u1=float(r[K.M_U1]),
            t_peak_u1=float(r[K.M_T_U1]),
            peak_u2=float(r[K.M_U2]),
            t_peak_u2=float(r[K.M_T_U2]),
            peak_tau1=float(r[K.M_TAU1]),
            t_peak_tau1=float(r[K.M_T_TAU1]),
            peak_tau2=float(r[K.M_TAU2]),
            t_peak_tau2=float(r[K.M_T_TAU2]),
            effort=float(r[K.M_EFFORT]),
            time_at_bound=float(r[K.M_AT_BOUND]),
            settle_band=band,
            last_outside=None if last_out < 0.0 else last_out,
            settling_time=(max(last_out, 0.0) if settled else None),
            final_position_error=float(final_error[0]),
            final_heading_error=float(final_error[1]),
            status=status,
        )

    @property
    def peak_wheel_torque(self) -> float:
        """max(|tau1|, |tau2|) over the run (N m)."""
        return max(self.peak_tau1, self.peak_tau2)

    def as_dict(self) -> dict[str, object]:
        d = asdict(self)
        d["settle_band"] = list(self.settle_band)
        return d
