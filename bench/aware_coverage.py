"""Coverage of the saturation-aware layer: random setups over the whole space a user can reach in the app.

    python bench/aware_coverage.py [--points 600] [--seed 1] [--space all|gains|robot|paper] [--before]
                                   [--threads 2] [--max-steps N] [--run-slow] [--quick] [--json out.json]

Each point is drawn independently (numpy's default_rng(seed); --space gains keeps the paper's robot,
--space robot the paper's gains except sigma, --space paper the paper's robot, gains and 5 N m):

  robot      each of m_w, m_b, J_w2, J_w3, J_b2, J_b3, l, ell, r log-uniform over its GUI slider range
             (smr_viz.params FieldSpec ui_min..ui_max), g uniform over its slider range;
  gains      kappa uniform in [0.5, 20], k_d in [0, 10], k_c in [0, 50], k_b in [0, 50], k_F in [0, 500]
             (the sliders); sigma uniform over the stable interval for these gains and this robot
             (analysis.stable_sigma_interval) within the sigma slider's [-5, -0.01];
  u_max      log-uniform in [0.5, 300] N m;
  start      position uniform in the disc of radius 7 m around the goal (the origin), heading uniform,
             pitch theta0 uniform in [-0.1, 0.1] rad, at rest.

Each point runs twice, with the saturation-aware layer ("aware") and with the paper's controller
clipped ("clip"), from the same start for the same duration:

  dt         1 ms, with the simulator's RK4 substeps (smr_viz.control.stiffness: from the closed loop's
             fastest rate at the goal and, for the layer, its clamped regime, MotionBudget.fastest_rate:
             stiff near sigma = 0, for light wheels and for narrow robots); a setup the simulator refuses
             as too stiff for 1 ms (more than 200 substeps) is counted, not run;
  duration   fair for the budgeted motion: 40 s + 3 MotionBudget.time_to_goal(d) (d: the start's
             distance; accelerate, cruise at v_max, approach at goal_rate), at most --max-duration;
  outcome    reached (upright, within 0.05 m and 0.05 rad of the goal at the end), fell, diverged, or late
             (upright but not there at the end; "late, heading": within 0.05 m, heading still settling);
             peak |u1|, |u2| over every step, peak |theta|.

Points whose run would take more than --max-steps RK4 (sub)steps (the stiff corner) are not run, nor are
those the predicate calls too slow (unless --run-slow); both are counted. --before runs the layer as
it was before its goal factor and yaw cap (governor factor 1 at the goal, omega_max from the
centrifugal term alone), with the same steps and durations. Every point is also classified by the
core's predicate smr_viz.control.budget.layer_validity (does the layer promise to hold here, and if
not why) and by whether the start tilt can be held at all (smr_viz.control.budget.holdable_tilt).
The counts are printed per class; --json writes every point and outcome. Exit status 0 always.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from collections import Counter
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from smr_viz.analysis import stable_sigma_interval
from smr_viz.control import budget as B
from smr_viz.control.stiffness import StiffLoopError
from smr_viz.kernels.integrate import advance
from smr_viz.kernels.metrics import M_LAST_OUT, M_THETA, M_U1, M_U2, N_METRICS, fold_state, init_metrics
from smr_viz.kernels.record import KernelParams
from smr_viz.model import Posture, kernel_params
from smr_viz.params import U_MAX_SPEC, Gains, RobotParams, SimConfig, field_spec

REACH_POSITION = 0.05  # m
REACH_HEADING = 0.05  # rad
START_RADIUS = B.TRIP_DISTANCE  # m
START_TILT = B.MEASURED_TILT  # rad
DT = 1e-3  # s, the app's step (the simulator adds substeps where the loop is stiff)
U_MAX_RANGE = (U_MAX_SPEC.ui_min, U_MAX_SPEC.ui_max)  # N m, the app's u_max slider
PAPER_U_MAX = 5.0  # N m, the paper's bound (sec. 5.2), for the space "paper"
SIGMA_SLIDER = (field_spec(Gains, "sigma").ui_min, field_spec(Gains, "sigma").ui_max)
GAIN_RANGES = {
    k: (field_spec(Gains, k).ui_min, field_spec(Gains, k).ui_max) for k in ("kappa", "k_d", "k_c", "k_b", "k_F")
}
LOG_ROBOT = ("m_w", "m_b", "J_w2", "J_w3", "J_b2", "J_b3", "l", "ell", "r")
BASE_DURATION = 40.0  # s
DURATION_FACTOR = 3.0
MODES = ("aware", "clip")


@dataclass(frozen=True)
class Point:
    """One sampled setup: robot, gains (with sigma), input bound and start state (goal: the origin)."""

    index: int
    robot: RobotParams
    gains: Gains
    u_max: float
    start: tuple[float, ...]  # the 8 state entries
    sigma_interval: tuple[float, float] | None


@dataclass
class Outcome:
    mode: str
    result: str  # reached, fell, diverged, late (not in the band at the end; "late, heading": in position), not run,
    # too stiff (the simulator refuses the setup at DT)
    dt: float
    duration: float
    substeps: int = 1
    steps: int = 0
    t_end: float = 0.0
    t_arrive: float | None = None
    peak_theta: float = 0.0
    peak_u1: float = 0.0
    peak_u2: float = 0.0
    within_bound: bool = True
    final_error: tuple[float, float] = (math.nan, math.nan)


@dataclass
class Row:
    point: Point
    validity: B.LayerValidity
    tilt_holdable: bool
    outcomes: dict[str, Outcome] = field(default_factory=dict)


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


SPACES = ("all", "gains", "robot", "paper")


def sample_points(n: int, seed: int, space: str = "all") -> list[Point]:
    """The first n setups of :func:`iter_points`."""
    return list(itertools.islice(iter_points(seed, space), n))


def iter_points(seed: int, space: str = "all") -> Iterator[Point]:
    """Setups drawn from the space of the module docstring with numpy's default_rng(seed), one by one.

    ``space``: "all" draws everything; "gains" keeps the paper's robot (gains, sigma, u_max and the start
    drawn); "robot" keeps the paper's gains except sigma (robot, sigma, u_max and the start drawn); "paper"
    keeps the paper's robot and gains and u_max = PAPER_U_MAX (only the start drawn). The random stream is
    the same in every space (a kept value is drawn and dropped).
    """
    if space not in SPACES:
        raise ValueError(f"space = {space!r} is not allowed; choose one of {', '.join(SPACES)}")
    rng = np.random.default_rng(seed)
    for index in itertools.count():
        rb = {}
        for name in LOG_ROBOT:
            spec = field_spec(RobotParams, name)
            rb[name] = _log_uniform(rng, spec.ui_min, spec.ui_max)
        spec = field_spec(RobotParams, "g")
        rb["g"] = float(rng.uniform(spec.ui_min, spec.ui_max))
        robot = RobotParams() if space in ("gains", "paper") else RobotParams(**rb)
        gn = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in GAIN_RANGES.items()}
        gains = Gains() if space in ("robot", "paper") else Gains(**gn)
        interval = stable_sigma_interval(robot, gains)
        u = float(rng.uniform())  # drawn whatever the interval, so the stream does not depend on it
        if interval is not None:
            lo, hi = max(interval[0], SIGMA_SLIDER[0]), min(interval[1], SIGMA_SLIDER[1])
            if not lo < hi:
                interval = None
            elif space != "paper":
                gains = gains.replace(sigma=lo + u * (hi - lo))
        u_max = _log_uniform(rng, *U_MAX_RANGE)
        if space == "paper":
            u_max = PAPER_U_MAX
        rad = START_RADIUS * math.sqrt(float(rng.uniform()))
        ang = float(rng.uniform(-math.pi, math.pi))
        psi = float(rng.uniform(-math.pi, math.pi))
        theta = float(rng.uniform(-START_TILT, START_TILT))
        start = (rad * math.cos(ang), rad * math.sin(ang), psi, 0.0, theta, 0.0, 0.0, 0.0)
        yield Point(index, robot, gains, u_max, start, interval)


def params_for(point: Point, mode: str, duration: float) -> KernelParams:
    """The simulator's kernel parameters for this point and mode at DT (with its substeps); StiffLoopError if it
    refuses the setup as too stiff for DT."""
    cfg = SimConfig(u_max=point.u_max, saturation=mode, dt=DT, duration=duration)
    return kernel_params(point.robot, point.gains, cfg, Posture())


def fair_duration(budget: B.MotionBudget, distance: float, max_duration: float) -> float:
    """40 s + 3 times the budget's estimate of the time to the goal (MotionBudget.time_to_goal), at most max_duration."""
    return min(max_duration, BASE_DURATION + DURATION_FACTOR * budget.time_to_goal(distance))


def run_point(
    point: Point,
    modes: Sequence[str] = MODES,
    max_steps: int = 5_000_000,
    max_duration: float = 1840.0,
    run_slow: bool = False,
    before: bool = False,
) -> Row:
    robot, gains, u_max = point.robot, point.gains, point.u_max
    start = np.array(point.start)
    validity = B.layer_validity(robot, gains, u_max)
    row = Row(point, validity, bool(B.holdable_tilt(robot, u_max) > abs(start[4])))
    if point.sigma_interval is None:
        return row
    budget = B.motion_budget(robot, gains, u_max)
    duration = fair_duration(budget, math.hypot(start[0], start[1]), max_duration)
    n = math.ceil(duration / DT)
    for mode in modes:
        out = Outcome(mode, "not run", DT, duration)
        row.outcomes[mode] = out
        try:
            p = params_for(point, mode, duration)
        except StiffLoopError:
            out.result = "too stiff"
            continue
        out.substeps = int(p.substeps)
        if n * p.substeps > max_steps or (validity.reason.startswith("too slow") and not run_slow):
            continue
        if before and mode == "aware":
            # the layer as it was: the governor's factor 1 at the goal, the yaw cap from the centrifugal term only
            p = p._replace(ref_gain=1.0, omega_max=math.sqrt(B.YAW_CENTRIFUGAL_SHARE * robot.g / robot.ell))
        x = start.copy()
        acc = np.empty((2, N_METRICS))
        init_metrics(acc[0], REACH_POSITION, REACH_HEADING)
        st, steps = advance(x, p, DT, n, np.empty((4, 8)), acc)
        fold_state(acc[0], x, p)
        m = acc[0]
        out.steps, out.t_end = int(steps), steps * DT
        out.peak_theta, out.peak_u1, out.peak_u2 = float(m[M_THETA]), float(m[M_U1]), float(m[M_U2])
        out.within_bound = bool(out.peak_u1 <= u_max and out.peak_u2 <= u_max)
        head = abs(math.remainder(x[2], math.tau))
        out.final_error = (math.hypot(x[0], x[1]), head)
        if st == 1:
            out.result = "fell"
        elif st == 2:
            out.result = "diverged"
        elif out.final_error[0] > REACH_POSITION:
            out.result = "late"
        elif out.final_error[1] > REACH_HEADING:
            out.result = "late, heading"
        else:
            out.result = "reached"
            out.t_arrive = max(0.0, float(m[M_LAST_OUT]))
    return row


def run_points(points: Iterable[Point], threads: int = 2, **kw: object) -> list[Row]:
    """run_point for every point, in `threads` threads (the compiled runs release the GIL)."""
    pts = list(points)
    if pts:  # compile once before the threads start
        acc = np.empty((2, N_METRICS))
        init_metrics(acc[0], REACH_POSITION, REACH_HEADING)
        advance(np.zeros(8), kernel_params(RobotParams(), Gains(), SimConfig()), DT, 1, np.empty((4, 8)), acc)
    with ThreadPoolExecutor(max(1, threads)) as ex:
        return list(ex.map(lambda pt: run_point(pt, **kw), pts))  # type: ignore[arg-type]


def summarize(rows: Sequence[Row]) -> str:
    """Counts per mode, and for the layer per class of the core's predicate and of the start tilt."""
    lines = []
    no_sigma = sum(r.point.sigma_interval is None for r in rows)
    lines.append(f"{len(rows)} points; {no_sigma} without a stable sigma in the slider range")
    for mode in MODES:
        rs = [r.outcomes[mode] for r in rows if mode in r.outcomes]
        by = Counter(o.result for o in rs)
        over = sum(not o.within_bound for o in rs if o.result != "not run")
        lines.append(f"{mode:5s}: " + ", ".join(f"{k} {v}" for k, v in sorted(by.items())) + f"; |u| > u_max: {over}")
    inside = [r.outcomes["aware"] for r in rows if "aware" in r.outcomes and r.validity.ok and r.tilt_holdable]
    ran = [o for o in inside if o.result not in ("not run", "too stiff")]
    by_in = Counter(o.result for o in ran)
    lines.append(
        f"CLAIM (the app's note is empty: layer_validity holds, start tilt holdable): aware reached "
        f"{by_in['reached']} of {len(ran)} random starts run ("
        + ", ".join(f"{k} {v}" for k, v in sorted(by_in.items()) if k != "reached")
        + f"); not run {len(inside) - len(ran)} (too stiff or over --max-steps); "
        f"|u| > u_max at some step: {sum(not o.within_bound for o in ran)}"
    )
    outside = [r.outcomes["aware"] for r in rows if "aware" in r.outcomes and not (r.validity.ok and r.tilt_holdable)]
    ran_out = [o for o in outside if o.result not in ("not run", "too stiff")]
    by_out = Counter(o.result for o in ran_out)
    lines.append(
        f"outside (the app shows a note): {len(outside)} setups, {len(ran_out)} run: "
        + ", ".join(f"{k} {v}" for k, v in sorted(by_out.items()))
    )
    lines.append("aware (clip) by layer_validity and the start tilt:")
    table: Counter[tuple[str, str, str]] = Counter()
    clip: Counter[tuple[str, str, str]] = Counter()
    for r in rows:
        if "aware" not in r.outcomes:
            continue
        cls = "holds" if r.validity.ok else r.validity.reason.split(":")[0]
        tilt = "tilt holdable" if r.tilt_holdable else "tilt beyond holdable_tilt"
        table[(cls, tilt, r.outcomes["aware"].result)] += 1
        if "clip" in r.outcomes:
            clip[(cls, tilt, r.outcomes["clip"].result)] += 1
    for cls, tilt in sorted({k[:2] for k in table}):
        aw = ", ".join(f"{res} {v}" for (c, t, res), v in sorted(table.items()) if (c, t) == (cls, tilt))
        cl = ", ".join(f"{res} {v}" for (c, t, res), v in sorted(clip.items()) if (c, t) == (cls, tilt))
        lines.append(f"  {cls} / {tilt}: {aw}   (clip: {cl})")
    return "\n".join(lines)


def _jsonable(row: Row) -> dict[str, object]:
    pt = row.point
    return {
        "index": pt.index,
        "robot": asdict(pt.robot),
        "gains": asdict(pt.gains),
        "u_max": pt.u_max,
        "start": list(pt.start),
        "sigma_interval": pt.sigma_interval,
        "validity": {"ok": row.validity.ok, "reason": row.validity.reason, "time_to_goal": row.validity.time_to_goal},
        "tilt_holdable": row.tilt_holdable,
        "outcomes": {m: asdict(o) for m, o in row.outcomes.items()},
    }


def main() -> None:
    from _common import machine_header

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, default=600)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--space", choices=SPACES, default="all", help="what is drawn (sample_points)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument(
        "--max-steps", type=int, default=5_000_000, help="RK4 (sub)steps per run above which a point is not run"
    )
    ap.add_argument("--max-duration", type=float, default=1840.0, help="longest simulated duration (s)")
    ap.add_argument("--run-slow", action="store_true", help="also run the points the predicate calls too slow")
    ap.add_argument("--before", action="store_true", help="the layer as it was (governor factor 1 at the goal)")
    ap.add_argument("--only", type=str, help="run only these point indices (comma-separated), e.g. the stiff ones")
    ap.add_argument("--json", type=Path, help="write every point and outcome here")
    ap.add_argument("--quick", action="store_true", help="a small sample: 24 points, runs of at most 2e6 steps")
    args = ap.parse_args()
    if args.quick:
        args.points, args.max_steps = min(args.points, 24), min(args.max_steps, 2_000_000)
    print(machine_header(f"aware coverage: {args.points} random setups, space {args.space}, seed {args.seed}"))
    w0 = time.perf_counter()
    points = sample_points(args.points, args.seed, args.space)
    if args.only:
        keep = {int(i) for i in args.only.split(",")}
        points = [pt for pt in points if pt.index in keep]
    w1 = time.perf_counter()
    rows = run_points(
        points,
        args.threads,
        max_steps=args.max_steps,
        max_duration=args.max_duration,
        run_slow=args.run_slow,
        before=args.before,
    )
    w2 = time.perf_counter()
    print(summarize(rows))
    print(f"sampling {w1 - w0:.0f} s, runs {w2 - w1:.0f} s ({args.threads} threads)")
    if args.json:
        args.json.write_text(json.dumps([_jsonable(r) for r in rows], indent=1))


if __name__ == "__main__":
    main()
