"""The headless command line: ``smr-viz scenarios | simulate | table2 | stability | roa | saturation-sweep | sweep |
sweep-plot``.

Exit status 0: done; 1: the run fell or diverged; 2: a bad argument, reported in one line on
stderr naming the flag, the value and what is allowed (never a traceback). A long command (simulate,
table2, roa, saturation-sweep) draws a progress bar on stderr when stderr is a terminal (not with
``--quiet``; :mod:`smr_viz.progress`). Every request is
checked against the limits of :mod:`smr_viz.limits` before anything is computed, so no argument
makes the command hang, and every value echoed from the command line or a file is escaped.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from .limits import MAX_STEPS, check_batch, check_run, check_work
from .params import (
    FALL_HORIZON,
    FALL_MARGIN,
    U_MAX_SPEC,
    FieldSpec,
    RobotParams,
    SimConfig,
    field_spec,
    shown,
    sigma_interval_eq17,
)
from .scenarios import Scenario, ScenarioError, bundled_scenarios, load_scenario
from .settings import SettingError, apply_settings, settable_names

# What a command computes with (numpy, scipy, the compiled kernels) is imported by that command, not here:
# `smr-viz --help` and `smr-viz scenarios` need none of it (docs/performance.md, "Start-up").

__all__ = ["main", "apply_overrides", "settable_names", "UsageError", "number_arg", "check_out"]


class UsageError(Exception):
    """A bad command-line argument; the message is printed as one line, exit status 2."""


class _Exit(Exception):
    """argparse finished early (``--help``): exit with this status."""

    def __init__(self, status: int) -> None:
        super().__init__(status)
        self.status = status


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: {message} (see {self.prog} --help)")

    def exit(self, status: int = 0, message: str | None = None) -> NoReturn:
        if message:
            print(message, file=sys.stderr, end="")
        raise _Exit(status)


def _one_line(message: str, longest: int = 2000) -> str:
    """``message`` as one printable line: what is not printable is escaped, the rest is kept."""
    text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in message[: longest + 1])
    return text if len(message) <= longest else text[:longest] + "..."


def apply_overrides(scenario: Scenario, assignments: Sequence[str], flag: str = "--set") -> Scenario:
    """Apply ``NAME=VALUE`` overrides (the grammar of :mod:`smr_viz.settings`); a refused one is a UsageError."""
    try:
        return apply_settings(scenario, assignments, flag)
    except SettingError as e:
        raise UsageError(str(e)) from None


def number_arg(spec: FieldSpec) -> Callable[[str], float]:
    """An argparse type: a number allowed by ``spec`` (argparse names the flag in its message)."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number in {spec.allowed()}, got {shown(text)}") from None
        try:
            return spec.check(v)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e)) from None

    return parse


SAMPLE_DT_SPEC = FieldSpec(
    name="sample_dt",
    label="sample interval",
    unit="s",
    lo=1e-6,
    hi=1e6,
    lo_open=False,
    hi_open=False,
    ui_min=1e-3,
    ui_max=1.0,
    step=1e-3,
    doc="the interval between recorded samples, a whole multiple of dt",
)


def check_out(flag: str, text: str | None, suffixes: tuple[str, ...] = (".csv", ".json")) -> Path | None:
    """The output path of ``flag`` if a file can be written there (checked before any computing)."""
    if text is None:
        return None
    where = f"{flag} {shown(text)}"
    path = Path(text)
    if path.suffix.lower() not in suffixes:
        allowed = " or ".join(suffixes) if len(suffixes) < 3 else f"{', '.join(suffixes[:-1])} or {suffixes[-1]}"
        raise UsageError(f"{where}: the output file must end in {allowed}")
    try:
        if "\0" in text:
            raise UsageError(f"{where}: a file name cannot contain a NUL character")
        if path.is_dir():
            raise UsageError(f"{where}: is a directory; give a file name")
        parent = path.parent
        if not parent.is_dir():
            raise UsageError(f"{where}: the directory {shown(str(parent))} does not exist")
        if not os.access(parent, os.W_OK | os.X_OK) or (path.exists() and not os.access(path, os.W_OK)):
            raise UsageError(f"{where}: cannot write there (permission denied)")
    except OSError as e:  # e.g. a name too long
        raise UsageError(f"{where}: cannot write there: {e.strerror}") from None
    return path


def _probe(flag: str, path: Path | None) -> None:
    """Open the output file for appending, just before computing: a write that would fail fails now."""
    if path is None:
        return
    try:
        with path.open("a"):
            pass
    except OSError as e:
        raise UsageError(f"{flag} {shown(str(path))}: cannot write there: {e.strerror}") from None


def _write(flag: str, path: Path, write: Callable[[Path], object]) -> None:
    try:
        write(path)
    except OSError as e:
        raise UsageError(f"{flag} {shown(str(path))}: cannot write: {e.strerror}") from None


def _load(name: str) -> Scenario:
    try:
        return load_scenario(name)
    except ScenarioError as e:
        raise UsageError(str(e)) from None


def _refused(what: str, e: ValueError) -> UsageError:
    """A ValueError of the API (a refused value or a limit) as a usage error."""
    return UsageError(f"{what}: {e}" if what else str(e))


# ---- subcommands -----------------------------------------------------------------------
def cmd_scenarios(args: argparse.Namespace) -> int:
    del args
    names = bundled_scenarios()
    width = max((len(n) for n in names), default=0)
    failed = False
    for n in names:
        try:
            s = load_scenario(n)
        except ScenarioError as e:
            print(_one_line(f"{n:<{width}}  cannot be loaded: {e}"))
            failed = True
            continue
        print(f"{n:<{width}}  {s.duration:>5g} s  {s.description}")
    return 1 if failed else 0


def _prepared(args: argparse.Namespace, scenario: Scenario, *, flags: bool = True) -> tuple[Scenario, int]:
    """``scenario`` with ``--dt`` and ``--duration`` applied (unless not ``flags``), and the steps per sample of
    ``--sample-dt``; everything checked (limits, the stiffness rule) before anything is computed."""
    given = (("dt", args.dt), ("duration", args.duration)) if flags else ()
    changes = {k: v for k, v in given if v is not None}
    try:
        cfg = scenario.config.replace(**changes)
    except ValueError as e:
        raise _refused("--dt/--duration", e) from None
    ratio = args.sample_dt / cfg.dt
    record_every = round(ratio)
    if record_every < 1 or abs(ratio - record_every) > 1e-9 * ratio:
        raise UsageError(f"--sample-dt {args.sample_dt:g} must be a whole multiple of dt = {cfg.dt:g} s")
    try:
        check_run(
            cfg.duration,
            cfg.dt,
            record_every,
            duration_name="--duration" if "duration" in changes else "the scenario's duration",
            dt_name="--dt" if "dt" in changes else "dt",
            sample_name="--sample-dt",
        )
        scenario = scenario.replace(config=cfg)
        scenario.simulator(record_every=record_every)  # refuses what a run would refuse (e.g. a stiff loop)
    except ValueError as e:
        raise _refused("", e) from None
    return scenario, record_every


def _out_with_format(flag: str, text: str | None) -> Path | None:
    """The output file of ``flag`` checked like ``--out`` of simulate: a trace format, its library present."""
    from .trace import FORMATS, ExportError, check_format

    out = check_out(flag, text, FORMATS)
    if out is not None:
        try:
            check_format(out)  # Parquet needs pyarrow: say so before the run
        except ExportError as e:
            raise UsageError(f"{flag} {shown(str(out))}: {e}") from None
    return out


def cmd_simulate(args: argparse.Namespace) -> int:
    out = _out_with_format("--out", args.out)
    scenario, record_every = _prepared(args, apply_overrides(_load(args.scenario), args.set or []))
    cfg = scenario.config
    _probe("--out", out)
    sim = scenario.simulator(record_every=record_every)
    from .progress import progress

    with progress(sim.steps_to(cfg.duration), f"simulate {scenario.name}", quiet=args.quiet) as advance:
        scenario.play(sim, progress=advance)  # with the scenario's pushes, as compare and a live run apply them
    result = sim.result()
    tr = result.trace
    m = result.metrics  # from every integration step, whatever --sample-dt is
    status = "converged" if sim.converged() else result.status
    if out is not None:
        meta = {"scenario": scenario.to_dict(), "status": status, "message": result.message, "metrics": m.as_dict()}
        _write("--out", out, lambda path: tr.write(path, meta))
        print(f"wrote {len(tr)} samples to {_one_line(str(out))} ({status})")
        if sim.layer_note:
            print(f"aware layer     {sim.layer_note}")
    else:
        band = f"{m.settle_band[0]:g} m / {m.settle_band[1]:g} rad"
        settling = "not settled" if m.settling_time is None else f"{m.settling_time:.4g} s"
        print(f"scenario        {scenario.name}")
        print(f"status          {status}: {result.message}")
        if sim.substeps > 1:
            print(f"integration     {sim.substep_note}")
        if sim.layer_note:
            print(f"aware layer     {sim.layer_note}")
        print(f"final error     {m.final_position_error:.4g} m, {m.final_heading_error:.4g} rad")
        print(f"settling        {settling} (the last time outside {band})")
        print(f"max |theta|     {m.peak_theta:.4g} rad at {m.t_peak_theta:.4g} s")
        print(f"max |u1|, |u2|  {m.peak_u1:.4g} N m at {m.t_peak_u1:.4g} s, {m.peak_u2:.4g} N m at {m.t_peak_u2:.4g} s")
        print(
            f"max |tau1|, |tau2|  {m.peak_tau1:.4g} N m at {m.t_peak_tau1:.4g} s, {m.peak_tau2:.4g} N m at "
            f"{m.t_peak_tau2:.4g} s (right, left wheel)"
        )
        print(f"effort          {m.effort:.4g} N^2 m^2 s (integral of u1^2 + u2^2)")
        if cfg.u_max is not None:
            print(f"at the bound    {m.time_at_bound:.4g} s with |u1| or |u2| = u_max = {cfg.u_max:g} N m")
        print(f"(summaries from all {m.steps} integration steps, not from the {args.sample_dt:g} s samples)")
    return 0 if result.status == "ok" else 1


def _value(v: float | None, unit: str) -> str:
    return "-" if v is None else f"{v:.4g} {unit}"


def cmd_compare(args: argparse.Namespace) -> int:
    from .duel import METRIC_ROWS, alternative, compare

    out = _out_with_format("--out", args.out)
    out_with = _out_with_format("--out-with", args.out_with)
    base, record_every = _prepared(args, apply_overrides(_load(args.scenario), args.set or []))
    try:
        alt = alternative(base, args.with_)
    except SettingError as e:
        raise UsageError(str(e)) from None
    alt, alt_every = _prepared(args, alt, flags=False)  # --dt/--duration are in base already; --with may change them
    _probe("--out", out)
    _probe("--out-with", out_with)
    c = compare(base, alt, record_every=(record_every, alt_every))
    runs = [
        {
            "label": label,
            "settings": list(settings),
            "status": c.status(i),
            "message": c.runs[i].message,
            "metrics": c.runs[i].metrics.as_dict(),
            "scenario": sc.to_dict(),
        }
        for i, (label, settings, sc) in enumerate(
            (("scenario", args.set or [], base), ("alternative", [*(args.set or []), *args.with_], alt))
        )
    ]
    for i, (flag, path) in enumerate((("--out", out), ("--out-with", out_with))):
        if path is not None:
            meta = {k: runs[i][k] for k in ("scenario", "status", "message", "metrics")}
            trace = c.runs[i].trace
            _write(flag, path, lambda p, trace=trace, meta=meta: trace.write(p, meta))
    if args.json:
        units = {key: unit for key, _label, unit, _get in METRIC_ROWS}
        doc = {"scenario": base.name, "with": list(args.with_), "units": units, "runs": runs}
        print(json.dumps(doc, indent=2, allow_nan=False))
    else:
        width, col = 50, 30
        names = (_one_line(base.name, col - 2), _one_line(" ".join(["with", *args.with_]), 80))
        print(f"{'':<{width}} {names[0]:<{col}} {names[1]}")
        statuses = [
            c.status(i) if r.status == "ok" else f"{r.status} at {r.metrics.t_end:.3f} s" for i, r in enumerate(c.runs)
        ]
        print(f"{'status':<{width}} {statuses[0]:<{col}} {statuses[1]}")
        for _key, label, unit, get in METRIC_ROWS:
            a, b = (get(r.metrics) for r in c.runs)
            print(f"{f'{label} ({unit})':<{width}} {_value(a, unit):<{col}} {_value(b, unit)}")
        band = c.runs[0].metrics.settle_band
        print(
            f"(settling: the last time outside {band[0]:g} m / {band[1]:g} rad, '-' if the run does not end inside; "
            "summaries from every integration step)"
        )
        for i, (flag, path) in enumerate((("--out", out), ("--out-with", out_with))):
            if path is not None:
                print(f"wrote {len(c.runs[i].trace)} samples to {_one_line(str(path))} ({flag})")
    return 0 if all(r.status == "ok" for r in c.runs) else 1


def cmd_table2(args: argparse.Namespace) -> int:
    allowed = {f.name for f in dataclasses.fields(RobotParams)} | {"sigma"}
    for item in args.set or []:
        name = item.partition("=")[0].strip()
        if name not in allowed:
            raise UsageError(
                f"--set {shown(name)}: table2 is made with u1 = u_c alone (k_c = 1, k_d = 0) as in the paper; "
                f"it accepts the robot parameters and sigma: {', '.join(sorted(allowed))}"
            )
    from .analysis import table2, table2_steps
    from .progress import progress

    scenario = apply_overrides(Scenario(name="table2"), args.set or [])
    try:
        with progress(table2_steps(len(args.theta0)), "table2", quiet=args.quiet) as advance:
            rows = table2(args.theta0, scenario.robot, scenario.gains.sigma, progress=advance)
    except ValueError as e:
        raise _refused("table2", e) from None
    if args.json:
        doc = [
            {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in r.as_dict().items()}
            for r in rows
        ]
        print(json.dumps(doc, indent=2, allow_nan=False))
        return 0
    print(f"Table 2: undamped CL oscillation, u1 = u_c (k_c = 1, k_d = 0), sigma = {scenario.gains.sigma:g}")
    print(f"{'theta0':>7} {'max |u1|':>10} {'divergence u1':>14} {'u* (hold)':>10} {'max |r phi_dd|':>15}   paper")
    for r in rows:
        paper = (
            f"{r.paper_max_input:g} / {r.paper_divergence_input:g} / {r.paper_max_accel:g}"
            if r.paper_max_input is not None
            else "-"
        )
        print(
            f"{r.theta0:>7g} {r.max_input:>10.4g} {r.divergence_input:>14.4g} {r.holding_torque:>10.4g} "
            f"{r.max_accel:>15.4g}   {paper}"
        )
    return 0


def cmd_stability(args: argparse.Namespace) -> int:
    from .analysis import stable_sigma_interval
    from .control.linear import balance_eigenvalues

    scenario = apply_overrides(Scenario(name="stability"), args.set or [])
    robot, gains = scenario.robot, scenario.gains
    try:
        lo17, hi17 = sigma_interval_eq17(robot)
        interval = stable_sigma_interval(robot, gains)
        ev = balance_eigenvalues(robot, gains)
    except ValueError as e:
        raise _refused("stability", e) from None
    data = {
        "sigma": gains.sigma,
        "eq17_interval": [lo17, hi17],
        "stable_interval": list(interval) if interval else None,
        "eigenvalues": [[float(e.real), float(e.imag)] for e in ev],
        "asymptotically_stable": bool(interval and interval[0] < gains.sigma < interval[1]),
    }
    if args.json:
        print(json.dumps(data, indent=2))
        return 0
    print(f"eq. 17 (u1 = u_c alone):              {lo17:.4g} < sigma < 0")
    if interval:
        print(f"asymptotically stable for these gains: {interval[0]:.4g} < sigma < {interval[1]:.4g}")
    else:
        print("asymptotically stable for these gains: for no sigma (e.g. k_d = 0 gives at best an oscillation)")
    ev_text = ", ".join(f"{e.real:.4g}{e.imag:+.4g}j" if abs(e.imag) > 0 else f"{e.real:.4g}" for e in ev)
    print(f"eigenvalues at sigma = {gains.sigma:g}: {ev_text}")
    return 0


def _grid(flag: str, values: Sequence[float]) -> Any:
    import numpy as np

    lo, hi, n = values
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise UsageError(f"{flag} {lo:g} {hi:g} {n:g}: MIN and MAX must be finite with MIN <= MAX")
    if not (math.isfinite(n) and n == int(n) and 1 <= n <= 1001):
        raise UsageError(f"{flag} ... {n:g}: N must be a whole number of grid points from 1 to 1001")
    return np.linspace(lo, hi, int(n))


def cmd_roa(args: argparse.Namespace) -> int:
    from .analysis import roa_map

    out = check_out("--out", args.out)
    scenario = apply_overrides(Scenario(name="roa", config=SimConfig(controller="balance")), args.set or [])
    th = _grid("--theta0", args.theta0)
    td = _grid("--theta-dot0", args.theta_dot0)
    try:
        check_batch(th.size * td.size, args.duration, scenario.config.dt, duration_name="--duration")
    except ValueError as e:
        raise _refused("roa", e) from None
    _probe("--out", out)
    from .progress import progress

    total = th.size * td.size * round(args.duration / scenario.config.dt)
    try:
        with progress(total, "roa", quiet=args.quiet, unit="robot-step") as advance:
            m = roa_map(
                th, td, scenario.robot, scenario.gains, scenario.config, duration=args.duration, progress=advance
            )
    except ValueError as e:
        raise _refused("roa", e) from None
    if out is not None:
        text = m.to_csv() if out.suffix.lower() == ".csv" else json.dumps(m.as_dict())
        _write("--out", out, lambda path: path.write_text(text))
        print(f"wrote {m.code.size} grid points to {_one_line(str(out))}")
    elif args.json:
        print(json.dumps(m.as_dict()))
    else:
        g = scenario.gains
        law = "LQR baseline" if m.balance == "lqr" else f"CL law sigma = {g.sigma:g}, k_c = {g.k_c:g}, k_d = {g.k_d:g}"
        print(
            f"region of attraction, controller {m.controller}, {law}, {m.duration:g} s horizon: "
            f"{100 * m.fraction():.1f} % settled, {100 * m.fraction(1):.1f} % stayed up"
        )
        print("'#' settled, '+' stayed up (not settled), '.' fell")
        print(m.render())
    return 0


def build_parser() -> _Parser:
    parser = _Parser(prog="smr-viz", description="Headless runs of the self-balancing mobile robot simulator.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("scenarios", help="list the bundled scenarios")
    p.set_defaults(func=cmd_scenarios)

    set_help = (
        "override a parameter: robot (m_w, m_b, J_w2, J_w3, J_b2, J_b3, l, ell, r, g), gains (sigma, kappa, k_d, "
        "k_c, k_b, k_F), dt, duration, theta_limit, u_max (a number or none), controller (full|balance|none), "
        "posture_sign (working|printed), saturation (clip|aware), balance (cl|lqr), initial.<state> (e.g. initial.theta), "
        "goal.<psi|x|y>; repeatable"
    )
    p = sub.add_parser("simulate", help="run a scenario and print a summary or write a CSV/JSON trace")
    p.add_argument("scenario", help="a bundled scenario name (see 'smr-viz scenarios') or a path to a .json file")
    p.add_argument("--duration", type=number_arg(field_spec(SimConfig, "duration")),
                   help="simulated time in s (default: the scenario's)")  # fmt: skip
    p.add_argument("--dt", type=number_arg(field_spec(SimConfig, "dt")),
                   help="integration step in s (default: the scenario's, 0.001)")  # fmt: skip
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help=set_help)
    p.add_argument(
        "--sample-dt", type=number_arg(SAMPLE_DT_SPEC), default=0.01,
        help="output sample interval in s, a multiple of dt (default 0.01); samples start at t = 0 and end at the final time",
    )  # fmt: skip
    p.add_argument(
        "--out", metavar="FILE",
        help="write the trace to FILE.csv, FILE.json or FILE.parquet (with pyarrow) instead of a summary",
    )  # fmt: skip
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser(
        "compare",
        help="run a scenario and an alternative (the scenario with --with settings) and compare their summaries",
        description=(
            "Run SCENARIO as given and again with the --with settings applied on top (same initial state, same "
            "duration), each exactly as 'smr-viz simulate' runs it, and print both summaries with units: settling "
            "time, peak |theta|, peak |u1| and |u2|, the effort (integral of u1^2 + u2^2), the time at the bound and "
            "the final error. --with takes the NAME=VALUE settings of --set, e.g. balance=lqr (the LQR baseline), "
            "posture_sign=printed (the printed sign), saturation=aware or saturation=clip (with u_max), sigma=-0.5. "
            "Exit 1 if either run falls or diverges."
        ),
    )
    p.add_argument("scenario", help="a bundled scenario name (see 'smr-viz scenarios') or a path to a .json file")
    p.add_argument("--with", dest="with_", action="append", required=True, metavar="NAME=VALUE",
                   help="a setting of the alternative (the names of --set); repeatable")  # fmt: skip
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="a setting of both runs; repeatable")
    p.add_argument("--duration", type=number_arg(field_spec(SimConfig, "duration")),
                   help="simulated time in s (default: the scenario's)")  # fmt: skip
    p.add_argument("--dt", type=number_arg(field_spec(SimConfig, "dt")),
                   help="integration step in s (default: the scenario's, 0.001)")  # fmt: skip
    p.add_argument(
        "--sample-dt", type=number_arg(SAMPLE_DT_SPEC), default=0.01,
        help="sample interval of the traces written with --out/--out-with, a multiple of dt (default 0.01)",
    )  # fmt: skip
    p.add_argument("--out", metavar="FILE", help="write the scenario's trace to FILE.csv or FILE.json")
    p.add_argument("--out-with", metavar="FILE", help="write the alternative's trace to FILE.csv or FILE.json")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser(
        "table2",
        help="the paper's Table 2 (actuator sizing) for the current robot and sigma",
        description=(
            "For each initial deviation theta0 (body at rest), simulate the undamped controlled-Lagrangian "
            "oscillation with u1 = u_c alone (k_c = 1, k_d = 0, u2 = 0, as the paper's table was made) and report "
            "the peak |u1|, the peak translational acceleration |r varphi_ddot|, and the divergence input: the "
            "saturation level |u1| <= u_max below which the body falls. 'Falls' means: starting at rest at theta0, "
            f"|theta| exceeds |theta0| + {FALL_MARGIN} rad within {FALL_HORIZON:g} s. The closed-form holding torque "
            "u* = a h g sin(theta0) / (a + h r cos(theta0)) is shown beside it."
        ),
    )
    p.add_argument("--theta0", type=float, nargs="+", default=[2.0, 1.0, 0.5, 0.3, 0.1], metavar="RAD",
                   help="initial deviations in rad (default: 2 1 0.5 0.3 0.1, the paper's)")  # fmt: skip
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="robot parameters or sigma; repeatable")
    p.add_argument("--json", action="store_true", help="print a JSON list of rows")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=cmd_table2)

    p = sub.add_parser("stability", help="the sigma interval with a stable upright: eq. 17 and for the current gains")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="robot parameters or gains; repeatable")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_stability)

    p = sub.add_parser(
        "roa",
        help="region of attraction of the upright over a (theta0, theta_dot0) grid, from batched simulation",
        description=(
            "Simulate one robot per grid point (initial pitch theta0 and pitch rate theta_dot0, all else at rest) "
            "in parallel and report which settle (|theta| < 0.02 rad, |theta_dot| < 0.05 rad/s at the end), which "
            "stay up without settling, and which fall (|theta| reaches theta_limit). The controller defaults to "
            "the balance law u_s alone; --set controller=full adds the posture law."
        ),
    )
    p.add_argument("--theta0", type=float, nargs=3, default=[-1.5, 1.5, 31], metavar=("MIN", "MAX", "N"),
                   help="grid of initial pitch angles in rad (default -1.5 1.5 31)")  # fmt: skip
    p.add_argument("--theta-dot0", type=float, nargs=3, default=[-6.0, 6.0, 25], metavar=("MIN", "MAX", "N"),
                   help="grid of initial pitch rates in rad/s (default -6 6 25)")  # fmt: skip
    p.add_argument("--duration", type=number_arg(field_spec(SimConfig, "duration")), default=5.0,
                   help="horizon in s (default 5)")  # fmt: skip
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="robot parameters, gains, options")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--out", metavar="FILE", help="write FILE.csv (one row per grid point) or FILE.json")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=cmd_roa)

    _add_saturation_sweep(sub)
    _add_design_sweeps(sub)
    return parser


# ---- saturation-sweep -------------------------------------------------------------------
def _fmt_or_dash(v: float | None, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def cmd_saturation_sweep(args: argparse.Namespace) -> int:
    from .progress import progress
    from .sweep import (
        MODES,
        REACH_HEADING,
        REACH_POSITION,
        SMALLEST_HI,
        SMALLEST_LO,
        saturation_sweep,
        smallest_bound,
        smallest_runs,
    )

    try:
        sc = load_scenario(args.scenario)
    except ScenarioError as e:
        raise UsageError(str(e)) from None
    lo = SMALLEST_LO
    extra = len(MODES) * smallest_runs() if args.smallest else 0
    runs = len(args.umax) * len(MODES) + extra
    try:
        steps = check_run(sc.config.duration, sc.config.dt, 10, duration_name="the scenario's duration")
        most = (MAX_STEPS // max(steps, 1) - extra) // len(MODES)
        change = f"give at most {most} bounds" if most >= 1 else "choose a shorter scenario"
        check_work(runs * steps, f"a sweep of {runs} runs of {sc.config.duration:g} s", change)
        with progress(runs * steps, "saturation sweep", quiet=args.quiet) as advance:
            rows = saturation_sweep(sc, args.umax, progress=advance)
            smallest = (
                {m: smallest_bound(sc, m, lo=lo, hi=SMALLEST_HI, progress=advance) for m in MODES}
                if args.smallest
                else None
            )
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
            f"{_fmt_or_dash(r['settling_time'], '.1f'):>11} {r['peak_theta']:>10.3f} {max(r['peak_u1'], r['peak_u2']):>9.3g} {r['effort']:>10.4g}  {status}"
        )
    if smallest is not None:
        for m, v in smallest.items():
            text = f"none up to {SMALLEST_HI:g} N m" if v is None else (f"<= {lo:g} N m" if v <= lo else f"{v:.3g} N m")
            print(f"smallest u_max that reaches the goal with {m}: {text}")
    return 0


def _add_saturation_sweep(sub: Any) -> None:
    """``smr-viz saturation-sweep SCENARIO --umax ... [--json] [--smallest]``."""
    from .sweep import REACH_HEADING, REACH_POSITION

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
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=cmd_saturation_sweep)


# ---- sweep, sweep-plot (design-space sweeps) --------------------------------------------
def _count(what: str, hi: int) -> Any:
    def parse(text: str) -> int:
        if not text.isdigit() or not 1 <= int(text) <= hi:
            raise argparse.ArgumentTypeError(f"expected a number of {what} from 1 to {hi}, got {text[:40]!r}")
        return int(text)

    return parse


def _mb(n: float) -> str:
    return f"{n / 1e6:.3g} MB"


def cmd_sweep(args: argparse.Namespace) -> int:
    from .designsweep.chunks import CHUNK_ROW_BYTES, SweepPlan
    from .designsweep.execute import (
        DaskCluster,
        Executor,
        LocalThreads,
        in_flight_for,
        local_threads,
        parse_dask,
        run_sweep,
    )
    from .designsweep.spec import SpecError, read_spec
    from .designsweep.store import ChunkStore, StoreError

    out_text = args.out if args.out is not None else str(Path(args.spec).with_suffix(".parquet"))
    out = check_out("--out", out_text, (".parquet",))
    assert out is not None
    try:
        spec = read_spec(args.spec)
    except SpecError as e:
        raise UsageError(str(e)) from None
    if args.dask is not None and args.threads is not None:
        raise UsageError("--threads is for local threads; with --dask the cluster's workers run the chunks")
    plan = SweepPlan.of(spec)
    threads = args.threads or local_threads()
    dims = " x ".join(f"{n} {name}" for name, n in spec.dims()) or "1 (no axes)"
    chunk_mb = plan.chunk * CHUNK_ROW_BYTES

    def plan_line(done: int, where: str, workers: int) -> str:
        flight = in_flight_for(plan, workers)
        return (
            f"sweep {_one_line(spec.base.name)}: {plan.configurations} configurations ({dims}) in {plan.chunks} "
            f"chunks of {plan.chunk}; at most {plan.configurations * spec.steps_bound():.3g} robot-steps; "
            f"memory: {_mb(chunk_mb)} per chunk running, {_mb(flight * chunk_mb)} of rows in flight at most; "
            f"{done} chunks already done in {where}"
        )

    if args.dry_run:
        print(plan_line(0, _one_line(str(ChunkStore(out, plan).dir)), threads) + " (not checked: --dry-run)")
        return 0
    executor: Any
    try:
        if args.dask is not None:
            address, workers = parse_dask(args.dask)
            executor = DaskCluster(address, workers)
        else:
            executor = LocalThreads(threads)
    except (ValueError, RuntimeError) as e:
        raise UsageError(str(e)) from None

    def before(store: ChunkStore, finished: set[int]) -> None:
        workers = getattr(executor, "threads", None) or max(1, sum(executor.client.nthreads().values()))
        print(plan_line(len(finished), _one_line(str(store.dir)), workers) + f"; running on {executor.description}",
              flush=True)  # fmt: skip

    def run(ex: Executor) -> Any:
        return run_sweep(plan, out, ex, quiet=args.quiet, clean=args.clean, before=before)

    try:
        if isinstance(executor, DaskCluster):
            try:
                with executor as ex:
                    report = run(ex)
            except OSError as e:  # cannot reach the scheduler
                raise UsageError(
                    f"--dask {_one_line(str(args.dask))}: cannot connect: {_one_line(str(e), 300)}"
                ) from None
        else:
            report = run(executor)
    except StoreError as e:
        raise UsageError(f"--out: {e}") from None
    except OSError as e:
        raise UsageError(f"--out {_one_line(str(out))}: cannot write: {e.strerror or e}") from None
    counts = ", ".join(f"{k} {v}" for k, v in sorted(report.statuses.items()))
    print(
        f"wrote {report.configurations} rows to {_one_line(str(out))} in {report.seconds:.1f} s "
        f"({report.computed} chunks computed, {report.kept} kept from an earlier run): {counts}"
    )
    return 0


def cmd_sweep_plot(args: argparse.Namespace) -> int:
    from .designsweep.heatmap import HeatmapError, heat_map, load_result, parse_where, render_png

    out_text = args.out if args.out is not None else str(Path(args.result).with_suffix(".png"))
    out = check_out("--out", out_text, (".png",))
    assert out is not None
    try:
        result = load_result(args.result)
        where = parse_where(args.where or [])
        hm = heat_map(result, args.x, args.y, args.metric, reduce=args.reduce, where=where, bins=args.bins)
        render_png(hm, out)
    except HeatmapError as e:
        raise UsageError(str(e)) from None
    except OSError as e:
        raise UsageError(f"--out {_one_line(str(out))}: cannot write: {e.strerror or e}") from None
    print(f"wrote {_one_line(str(out))}: {hm.summary()}")
    return 0


def _add_design_sweeps(sub: Any) -> None:
    """``smr-viz sweep SPEC`` and ``smr-viz sweep-plot RESULT.parquet`` (smr_viz.designsweep).

    Nothing heavy is imported until one runs (pyarrow, tqdm, dask, matplotlib), so the other commands start as
    fast as before."""
    p = sub.add_parser(
        "sweep",
        help="a design-space sweep from a JSON or TOML spec, on the batched kernel, to Parquet (resumable)",
        description=(
            "Run every configuration a spec names (a base scenario, axes over any --set parameter: grids, lists, "
            "random samples with a seed) on the batched kernel, in chunks, and write one row per configuration to "
            "a Parquet file: the axis values, the status, and the metrics of every integration step. Finished "
            "chunks are kept in OUT.chunks/ beside the output, so a rerun (after a kill) skips them. Chunks run "
            "in local threads, or with --dask on a dask.distributed cluster (pip install 'smr-viz[dask]'); the "
            "rows are the same, bit for bit. The spec format and the limits: README, 'Design-space sweeps'."
        ),
    )
    p.add_argument("spec", help="the sweep spec, a .json or .toml file")
    p.add_argument("--out", metavar="FILE.parquet", help="the result (default: the spec's name with .parquet)")
    p.add_argument("--threads", type=_count("threads", 1024), help="local threads (default: the cores of this machine)")
    p.add_argument("--dask", metavar="ADDRESS|local[:N]",
                   help="run the chunks on the dask.distributed scheduler at ADDRESS (tcp://HOST:PORT), or on a "
                   "LocalCluster of N worker processes on this machine (local; N defaults to the cores)")  # fmt: skip
    p.add_argument("--clean", action="store_true", help="remove the chunk folder once the result is written")
    p.add_argument("--quiet", action="store_true", help="no progress bar (there is none when stderr is not a terminal)")
    p.add_argument("--dry-run", action="store_true", help="print the plan (configurations, chunks, memory) and stop")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser(
        "sweep-plot",
        help="a heat map (PNG) of a sweep result over two of its axes",
        description=(
            "Draw METRIC over the axes X and Y of a sweep result. Where other axes vary, each cell reduces over "
            "them (--reduce; max by default: the worst case) or --where fixes them. Axes with many distinct "
            "values (random samples) are binned. Needs matplotlib: pip install 'smr-viz[plot]'."
        ),
    )
    p.add_argument("result", help="a sweep result (.parquet) written by 'smr-viz sweep'")
    p.add_argument("--x", required=True, help="the axis across (an axis of the sweep, e.g. sigma)")
    p.add_argument("--y", required=True, help="the axis up (e.g. kappa)")
    p.add_argument("--metric", default="settling_time",
                   help="a metric column or a unique prefix of one (settling = settling_time), or 'reached': the "
                   "fraction of runs that settled (default settling_time)")  # fmt: skip
    p.add_argument("--reduce", choices=("max", "min", "mean", "median"), default=None,
                   help="how a cell combines the runs of the other axes (default max, for reached mean; a run without the metric, "
                   "e.g. one that never settled, is the worst case for max and left out otherwise)")  # fmt: skip
    p.add_argument("--where", action="append", metavar="NAME=VALUE",
                   help="keep only the rows with this axis value (the nearest value of the axis); repeatable")  # fmt: skip
    p.add_argument(
        "--bins",
        type=_count("bins", 256),
        default=24,
        help="bins of an axis with more than 64 distinct values (default 24)",
    )
    p.add_argument("--out", metavar="FILE.png", help="the picture (default: the result's name with .png)")
    p.set_defaults(func=cmd_sweep_plot)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return int(args.func(args))
    except _Exit as e:  # --help
        return e.status
    except UsageError as e:
        print(f"error: {_one_line(str(e))}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        return 0
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
