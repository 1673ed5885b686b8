"""Actuator sizing: how each saturation mode fares for a range of input bounds u_max.

For every bound and for both ways of meeting it ("clip": the paper's controller with
its total inputs clipped; "aware": the saturation-aware motion layer of
:mod:`smr_viz.kernels.bounded`) the scenario is run for its own duration and reported:

``reached``        the run ends upright (status ``ok``) within ``REACH_POSITION`` = 0.05 m
                   and ``REACH_HEADING`` = 0.05 rad of the goal posture (the issue's criterion);
``settling_time``  the last integration step's time at which the posture error was outside
                   that band (position > 0.05 m or heading > 0.05 rad), in s; ``None`` when the
                   goal is not reached;
``peak_theta``     max |theta| (rad); ``peak_u1``, ``peak_u2``: max |u1|, |u2| (N m);
``effort``         the integral of u1^2 + u2^2 over the run (N^2 m^2 s, trapezoidal rule
                   over the integration steps);
``time_at_bound``  the time with |u1| or |u2| at u_max (s);
``status``         ``ok``, ``fallen`` or ``diverged``, and ``t_end`` when the run stopped.

Every figure is the run's summary from every integration step
(:meth:`smr_viz.simulator.Simulator.metrics`), not from the trace's samples.

:func:`smallest_bound` finds, by bisection, the smallest u_max at which a mode reaches
the goal. Reaching is not guaranteed to be monotonic in u_max; the bisection returns a
bound that reaches with one that does not just below it (within the tolerance).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

from .progress import NO_PROGRESS, Advance
from .scenarios import Scenario, load_scenario

__all__ = [
    "REACH_POSITION",
    "REACH_HEADING",
    "REACH_BAND",
    "MODES",
    "run_bounded",
    "saturation_sweep",
    "smallest_bound",
    "sizing_table",
    "sweep_markdown",
    "smallest_runs",
    "SMALLEST_LO",
    "SMALLEST_HI",
    "SWEEP_COLUMNS",
]

REACH_POSITION = 0.05  # m
REACH_HEADING = 0.05  # rad
REACH_BAND: tuple[float, float] = (REACH_POSITION, REACH_HEADING)  # the settling band of the sweep's summaries
MODES: tuple[str, ...] = ("clip", "aware")


def _scenario(scenario: Scenario | str) -> Scenario:
    return load_scenario(scenario) if isinstance(scenario, str) else scenario


def _check_bound(u_max: float) -> float:
    if isinstance(u_max, bool) or not isinstance(u_max, (int, float)) or not (math.isfinite(u_max) and u_max > 0):
        raise ValueError(f"u_max = {u_max!r} is not allowed: an input bound must be a positive finite number in N m")
    return float(u_max)


def _check_mode(mode: str) -> str:
    if mode not in MODES:
        raise ValueError(f"mode = {mode!r} is not allowed; choose one of {', '.join(MODES)}")
    return mode


def run_bounded(
    scenario: Scenario | str, u_max: float, mode: str, record_every: int = 10, progress: Advance = NO_PROGRESS
) -> dict[str, Any]:
    """Run ``scenario`` with |u_i| <= u_max in saturation mode ``mode`` and summarise it (module docstring);
    ``progress`` is told the steps taken (smr_viz.progress)."""
    sc = _scenario(scenario)
    u_max = _check_bound(u_max)
    mode = _check_mode(mode)
    cfg = sc.config.replace(u_max=u_max, saturation=mode)
    sim = sc.replace(config=cfg).simulator(record_every=record_every, settle_band=REACH_BAND)
    sim.run_until(cfg.duration, progress=progress)
    m = sim.metrics()
    return {
        "scenario": sc.name,
        "u_max": u_max,
        "mode": mode,
        "reached": m.settling_time is not None,  # ok, and within the band at the end
        "settling_time": m.settling_time,
        "peak_theta": m.peak_theta,
        "peak_u1": m.peak_u1,
        "peak_u2": m.peak_u2,
        "effort": m.effort,
        "time_at_bound": m.time_at_bound,
        "status": m.status,
        "t_end": m.t_end,
        "final_position_error": m.final_position_error,
        "final_heading_error": m.final_heading_error,
    }


def saturation_sweep(
    scenario: Scenario | str,
    u_max_values: Iterable[float],
    modes: Sequence[str] = MODES,
    progress: Advance = NO_PROGRESS,
) -> list[dict[str, Any]]:
    """One row per (u_max, mode): see the module docstring for the fields; ``progress`` is told the steps taken."""
    sc = _scenario(scenario)
    values = [_check_bound(u) for u in u_max_values]
    if not values:
        raise ValueError("u_max_values is empty: give at least one input bound in N m")
    for m in modes:
        _check_mode(m)
    return [run_bounded(sc, u, m, progress=progress) for u in values for m in modes]


def smallest_bound(
    scenario: Scenario | str,
    mode: str,
    lo: float = 0.01,
    hi: float = 1024.0,
    rel_tol: float = 0.02,
    progress: Advance = NO_PROGRESS,
) -> float | None:
    """The smallest u_max (N m) in [lo, hi] at which ``mode`` reaches the goal, by bisection.

    Doubles from ``lo`` until a bound reaches (None if even ``hi`` does not), then bisects
    between the last failing and the first reaching bound until they are within ``rel_tol``;
    returns the reaching end (``lo`` itself if ``lo`` already reaches: the answer is <= lo).
    """
    sc = _scenario(scenario)
    mode = _check_mode(mode)
    lo, hi = _check_bound(lo), _check_bound(hi)
    if not (lo < hi and 0.0 < rel_tol < 1.0):
        raise ValueError(f"need lo < hi and 0 < rel_tol < 1, got lo = {lo!r}, hi = {hi!r}, rel_tol = {rel_tol!r}")

    def reaches(u: float) -> bool:
        return bool(run_bounded(sc, u, mode, progress=progress)["reached"])

    if reaches(lo):
        return lo
    bad = lo
    good = None
    u = lo
    while u < hi:
        u = min(2.0 * u, hi)
        if reaches(u):
            good = u
            break
        bad = u
    if good is None:
        return None
    while good - bad > rel_tol * good:
        mid = 0.5 * (bad + good)
        if reaches(mid):
            good = mid
        else:
            bad = mid
    return good


def sizing_table(scenarios: Sequence[Scenario | str], rel_tol: float = 0.02) -> list[dict[str, Any]]:
    """For each scenario: the smallest bound for each mode and the unbounded controller's peak inputs."""
    rows = []
    for s in scenarios:
        sc = _scenario(s)
        sim = sc.replace(config=sc.config.replace(u_max=None, saturation="clip")).simulator()
        sim.run_until(sc.config.duration)
        m = sim.metrics()
        row: dict[str, Any] = {"scenario": sc.name, "unbounded_peak_u1": m.peak_u1, "unbounded_peak_u2": m.peak_u2}
        for m in MODES:
            row[f"smallest_{m}"] = smallest_bound(sc, m, rel_tol=rel_tol)
        rows.append(row)
    return rows


def _fmt(v: float | None, spec: str) -> str:
    return "-" if v is None else format(v, spec)


SWEEP_COLUMNS: tuple[tuple[str, str], ...] = (
    ("u_max [N m]", "the torque bound tried: |u1| and |u2| are kept within it"),
    ("layer", "clip: the torque is cut at the bound; aware: the saturation-aware layer slows the motion"),
    ("goal", "whether the robot ended within 0.05 m and 0.05 rad of its goal (or when it fell)"),
    ("settles [s]", "the last time the robot was farther than 0.05 m or 0.05 rad from its goal"),
    ("max tilt [rad]", "the largest tilt of the body, |\u03b8|"),
    ("max torque [N m]", "the largest torque applied, |u1| or |u2|"),
    ("effort [N\u00b2 m\u00b2 s]", "the integral of u1\u00b2 + u2\u00b2 over the run: how hard the motors worked"),
)


def sweep_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """The rows of :func:`saturation_sweep` as a compact Markdown table (for the app), with the unit and the
    meaning of every column."""
    lines = [
        "| " + " | ".join(name for name, _ in SWEEP_COLUMNS) + " |",
        "|---:|:---|:---|---:|---:|---:|---:|",
    ]
    for r in rows:
        if r["reached"]:
            goal = "yes"
        elif r["status"] == "ok":
            goal = "no"
        else:
            goal = f"{'fell' if r['status'] == 'fallen' else r['status']} at {r['t_end']:.2f} s"
        lines.append(
            f"| {r['u_max']:g} | {r['mode']} | {goal} | {_fmt(r['settling_time'], '.1f')} "
            f"| {r['peak_theta']:.2f} | {max(r['peak_u1'], r['peak_u2']):.3g} | {r['effort']:.3g} |"
        )
    defs = "  \n".join(f"**{name}**: {what}." for name, what in SWEEP_COLUMNS)
    return "\n".join(lines) + "\n\n" + defs


SMALLEST_LO = 0.01  # N m, where a search for the smallest bound starts doubling
SMALLEST_HI = 1024.0  # N m, where it gives up


def smallest_runs(lo: float = SMALLEST_LO, hi: float = SMALLEST_HI, rel_tol: float = 0.02) -> int:
    """At most how many runs :func:`smallest_bound` makes: lo, the doublings to hi, the bisection."""
    return 1 + math.ceil(math.log2(hi / lo)) + math.ceil(math.log2(1.0 / rel_tol))
