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

import argparse
import json
import math
from collections.abc import Iterable, Sequence
from typing import Any

from .scenarios import Scenario, ScenarioError, load_scenario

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
    "add_cli",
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


def run_bounded(scenario: Scenario | str, u_max: float, mode: str, record_every: int = 10) -> dict[str, Any]:
    """Run ``scenario`` with |u_i| <= u_max in saturation mode ``mode`` and summarise it (module docstring)."""
    sc = _scenario(scenario)
    u_max = _check_bound(u_max)
    mode = _check_mode(mode)
    cfg = sc.config.replace(u_max=u_max, saturation=mode)
    sim = sc.replace(config=cfg).simulator(record_every=record_every, settle_band=REACH_BAND)
    sim.run_until(cfg.duration)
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
    scenario: Scenario | str, u_max_values: Iterable[float], modes: Sequence[str] = MODES
) -> list[dict[str, Any]]:
    """One row per (u_max, mode): see the module docstring for the fields."""
    sc = _scenario(scenario)
    values = [_check_bound(u) for u in u_max_values]
    if not values:
        raise ValueError("u_max_values is empty: give at least one input bound in N m")
    for m in modes:
        _check_mode(m)
    return [run_bounded(sc, u, m) for u in values for m in modes]


def smallest_bound(
    scenario: Scenario | str, mode: str, lo: float = 0.01, hi: float = 1024.0, rel_tol: float = 0.02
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
        return bool(run_bounded(sc, u, mode)["reached"])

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


def sweep_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """The rows of :func:`saturation_sweep` as a compact Markdown table (for the app)."""
    lines = [
        "| u_max | mode | goal | settle s | max θ rad | max u | effort |",
        "|---:|:---|:---|---:|---:|---:|---:|",
    ]
    for r in rows:
        if r["reached"]:
            goal = "yes"
        elif r["status"] == "ok":
            goal = "no"
        else:
            goal = f"{'fell' if r['status'] == 'fallen' else r['status']} {r['t_end']:.2f} s"
        lines.append(
            f"| {r['u_max']:g} | {r['mode']} | {goal} | {_fmt(r['settling_time'], '.1f')} "
            f"| {r['peak_theta']:.2f} | {max(r['peak_u1'], r['peak_u2']):.3g} | {r['effort']:.3g} |"
        )
    return "\n".join(lines)


# ---- command line (registered by smr_viz.cli) --------------------------------------------
SMALLEST_LO = 0.01  # N m, where --smallest starts doubling
SMALLEST_HI = 1024.0  # N m, where it gives up


def _smallest_runs(lo: float = SMALLEST_LO, hi: float = SMALLEST_HI, rel_tol: float = 0.02) -> int:
    """At most how many runs :func:`smallest_bound` makes: lo, the doublings to hi, the bisection."""
    return 1 + math.ceil(math.log2(hi / lo)) + math.ceil(math.log2(1.0 / rel_tol))


def _fmt(v: float | None, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def cmd_saturation_sweep(args: argparse.Namespace) -> int:
    from .cli import UsageError
    from .limits import MAX_STEPS, check_run, check_work

    try:
        sc = load_scenario(args.scenario)
    except ScenarioError as e:
        raise UsageError(str(e)) from None
    lo = SMALLEST_LO
    extra = len(MODES) * _smallest_runs() if args.smallest else 0
    runs = len(args.umax) * len(MODES) + extra
    try:
        steps = check_run(sc.config.duration, sc.config.dt, 10, duration_name="the scenario's duration")
        most = (MAX_STEPS // max(steps, 1) - extra) // len(MODES)
        change = f"give at most {most} bounds" if most >= 1 else "choose a shorter scenario"
        check_work(runs * steps, f"a sweep of {runs} runs of {sc.config.duration:g} s", change)
        rows = saturation_sweep(sc, args.umax)
        smallest = {m: smallest_bound(sc, m, lo=lo, hi=SMALLEST_HI) for m in MODES} if args.smallest else None
    except ValueError as e:
        raise UsageError(f"saturation-sweep: {e}") from None
    if args.json:
        doc: dict[str, Any] = {"scenario": sc.name, "duration": sc.config.duration, "rows": rows}
        if smallest is not None:
            doc["smallest_bound"] = smallest
        print(json.dumps(doc, indent=2, allow_nan=False))
        return 0
    print(
        f"{sc.name}: |u1|, |u2| <= u_max for {sc.config.duration:g} s; reached = within {REACH_POSITION} m and "
        f"{REACH_HEADING} rad at the end; settling = last time outside that band"
    )
    print(
        f"{'u_max':>7} {'mode':>5} {'reached':>8} {'settling s':>11} {'peak |th|':>10} {'peak |u|':>9} {'effort':>10}  status"
    )
    for r in rows:
        status = r["status"] if r["status"] == "ok" else f"{r['status']} at {r['t_end']:.2f} s"
        print(
            f"{r['u_max']:>7g} {r['mode']:>5} {'yes' if r['reached'] else 'no':>8} "
            f"{_fmt(r['settling_time'], '.1f'):>11} {r['peak_theta']:>10.3f} {max(r['peak_u1'], r['peak_u2']):>9.3g} {r['effort']:>10.4g}  {status}"
        )
    if smallest is not None:
        for m, v in smallest.items():
            text = f"none up to {SMALLEST_HI:g} N m" if v is None else (f"<= {lo:g} N m" if v <= lo else f"{v:.3g} N m")
            print(f"smallest u_max that reaches the goal with {m}: {text}")
    return 0


def add_cli(sub: Any) -> None:
    """Register ``smr-viz saturation-sweep SCENARIO --umax ... [--json] [--smallest]``."""
    from .cli import number_arg
    from .params import U_MAX_SPEC

    p = sub.add_parser(
        "saturation-sweep",
        help="for each input bound u_max: does plain clipping / the saturation-aware layer reach the goal?",
        description=(
            "Run SCENARIO with |u1|, |u2| <= u_max for each bound, once with the paper's inputs clipped (clip) "
            "and once with the saturation-aware motion layer (aware), and report whether the goal is reached "
            f"(within {REACH_POSITION} m and {REACH_HEADING} rad at the end of the scenario's duration, upright), "
            "the settling time (the last time the posture error is outside that band), the peak |theta|, the "
            "control effort (integral of u1^2 + u2^2) and the status."
        ),
    )
    p.add_argument("scenario", help="a bundled scenario name (see 'smr-viz scenarios') or a path to a .json file")
    p.add_argument("--umax", type=number_arg(U_MAX_SPEC), nargs="+", default=[2.0, 3.0, 5.0, 10.0, 20.0], metavar="N_M",
                   help="input bounds in N m (default: 2 3 5 10 20)")  # fmt: skip
    p.add_argument("--smallest", action="store_true", help="also bisect for the smallest bound of each mode")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_saturation_sweep)
