"""Analyses a control engineer asks for: stability in sigma and the paper's Table 2.

Everything here reads the same compiled kernels as the simulator, with kernel parameters built
by the same function (:func:`smr_viz.model.kernel_params`); the stability in sigma uses the
closed-form linearization of :mod:`smr_viz.control.linear`, which the tests check against a
finite-difference Jacobian of the kernels.
"""

from __future__ import annotations

import csv
import io
import math
import numbers
from dataclasses import asdict, dataclass, field

import numpy as np

from .control.linear import balance_linearizations
from .kernels.batch import run_batch
from .kernels.control import closed_loop_rates
from .kernels.integrate import record_row, run_steps
from .kernels.metrics import M_THETA, N_METRICS, init_metrics
from .kernels.record import N_COLS, STATUS_FALLEN, STATUS_OK
from .limits import MAX_STEPS, check_batch, check_run, check_work
from .metrics import SETTLE_BAND, new_records
from .model import State, kernel_params
from .params import FALL_HORIZON, FALL_MARGIN, Gains, RobotParams, SimConfig, field_spec, shown
from .progress import NO_PROGRESS, Advance

__all__ = [
    "stable_sigma_interval",
    "Table2Row",
    "table2",
    "holding_torque",
    "PAPER_TABLE2",
    "FALL_MARGIN",
    "table2_steps",
]


# ---- stability of the balance loop in sigma -------------------------------------------
def _hurwitz_stable(robot: RobotParams, gains: Gains, sigmas: np.ndarray) -> np.ndarray:
    """Routh-Hurwitz test of the cubic det(sI - A) = s^3 + c2 s^2 + c1 s + c0, for every sigma at once.

    All roots have negative real part iff c2 > 0, c0 > 0 and c2 c1 > c0. The last
    and c0 > 0 tests are made with a relative margin of 1e-9 c2 c1 (dimensionally
    consistent) so that a marginal loop (a zero or purely imaginary root), e.g. k_d = 0 or k_c = 1, counts
    as not asymptotically stable despite rounding; this is better conditioned than eigenvalues when one
    root is stiff. The singular sigma of eq. 17's edge (NaN in A) is not asymptotically stable.
    """
    A = balance_linearizations(robot, gains, sigmas)
    c2 = -np.trace(A, axis1=1, axis2=2)
    c1 = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0] + A[:, 0, 0] * A[:, 2, 2] - A[:, 0, 2] * A[:, 2, 0]
    c1 = c1 + A[:, 1, 1] * A[:, 2, 2] - A[:, 1, 2] * A[:, 2, 1]
    with np.errstate(invalid="ignore"):
        c0 = -np.linalg.det(np.nan_to_num(A, nan=0.0))
        margin = 1e-9 * np.abs(c2 * c1)
        ok = (c2 > 0) & (c0 > margin) & (c2 * c1 - c0 > margin)
    return ok & np.all(np.isfinite(A), axis=(1, 2))


def stable_sigma_interval(robot: RobotParams, gains: Gains) -> tuple[float, float] | None:
    """The interval of sigma in which the upright is asymptotically stable for these gains.

    Found from the linearization (:func:`balance_linearization`) with the Routh-Hurwitz
    test: a log-spaced scan of sigma in [-1e3, -1e-2] (closer to 0 the linearization loses its digits
    to cancellation against the stiff root) and bisection of its edges to
    1e-10 relative. Returns the
    stable interval that contains ``gains.sigma`` if sigma is stable, else the widest one;
    ``None`` if no sigma gives asymptotic stability (e.g. k_d = 0: the CL law alone only
    gives a bounded oscillation, inside eq. 17's interval). An edge that reaches the end of
    the scan is reported as 0 or -inf.
    """
    grid = -np.logspace(3, -2, 501)  # from -1e3 up to -1e-2
    stable = _hurwitz_stable(robot, gains, grid)
    if not stable.any():
        return None
    runs: list[tuple[int, int]] = []
    i = 0
    while i < len(grid):
        if stable[i]:
            j = i
            while j + 1 < len(grid) and stable[j + 1]:
                j += 1
            runs.append((i, j))
            i = j + 1
        else:
            i += 1

    def edge(inside: float, outside: float) -> float:
        # refine by grids of 33 points between the last stable and the first unstable one (a bisection
        # that tests 32 points at a time, in one vectorized call)
        for _ in range(12):
            if abs(inside - outside) <= 1e-10 * abs(inside):
                break
            pts = np.linspace(inside, outside, 33)
            ok = _hurwitz_stable(robot, gains, pts)
            k = int(np.argmin(ok)) if not ok.all() else len(pts) - 1  # the first unstable point
            inside, outside = float(pts[max(k - 1, 0)]), float(pts[k])
        return inside

    def bounds(run: tuple[int, int]) -> tuple[float, float]:
        i, j = run
        lo = -math.inf if i == 0 else edge(float(grid[i]), float(grid[i - 1]))
        hi = 0.0 if j == len(grid) - 1 else edge(float(grid[j]), float(grid[j + 1]))
        return lo, hi

    intervals = [bounds(run) for run in runs]
    for lo, hi in intervals:
        if lo < gains.sigma < hi:
            return lo, hi
    return max(intervals, key=lambda iv: iv[1] - iv[0] if math.isfinite(iv[0]) else math.inf)


# ---- Table 2 ---------------------------------------------------------------------------
# The paper's Table 2 (sec. 5.2): theta0 -> (max input u1, divergence u1, max accel r varphi_dd).
PAPER_TABLE2: dict[float, tuple[float, float, float]] = {
    2.0: (309.8, 63.05, 53.31),
    1.0: (29.37, 25.23, 6.07),
    0.5: (12.94, 11.85, 2.73),
    0.3: (7.58, 7.12, 1.61),
    0.1: (2.50, 2.33, 0.53),
}

# The body "falls" under a saturation level when, starting at rest at theta0, |theta| exceeds
# |theta0| + FALL_MARGIN within FALL_HORIZON seconds (smr_viz.params, where the command line's help reads them).
TABLE2_DT = 1e-4  # s, fine enough for the sharp peak at theta0 = 2


# falls() is called once for max_input * 1.01, then halves [0, hi] until it is 1e-6 hi wide: 20 times
TABLE2_BISECTIONS = 21
TABLE2_MIN_THETA0 = 1e-6  # rad: below it the peak input underflows towards 0


def _table2_theta0(value: object) -> float:
    """theta0 as a float if 1e-6 <= |theta0| < pi, else ValueError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"theta0 must be a number of rad, got {shown(value)}")
    try:
        theta0 = float(value)
    except OverflowError:
        theta0 = math.inf
    if not (TABLE2_MIN_THETA0 <= abs(theta0) < math.pi):
        raise ValueError(
            f"theta0 = {shown(value)} rad is not allowed: |theta0| must be in [{TABLE2_MIN_THETA0:g}, pi) "
            "(a deviation from the upright, not the upright itself)"
        )
    return theta0


@dataclass(frozen=True)
class Table2Row:
    theta0: float
    max_input: float
    divergence_input: float
    max_accel: float
    holding_torque: float
    paper_max_input: float | None = None
    paper_divergence_input: float | None = None
    paper_max_accel: float | None = None

    def as_dict(self) -> dict[str, float | None]:
        return asdict(self)


def holding_torque(robot: RobotParams, theta0: float) -> float:
    """u* = a h g sin th0 / (a + h r cos th0): the least |u1| that holds the body at rest at th0.

    From eq. 31 lines 2-3 with theta_dd = 0 and the wheel free to accelerate
    (docs/paper-notes.md "Table 2").
    """
    a, h, r, g = robot.a, robot.h, robot.r, robot.g
    return abs(a * h * g * math.sin(theta0) / (a + h * r * math.cos(theta0)))


def _peak(values: np.ndarray) -> float:
    """max |values| with parabolic refinement of an interior maximum."""
    a = np.abs(values)
    i = int(np.argmax(a))
    if 0 < i < len(a) - 1:
        y0, y1, y2 = a[i - 1], a[i], a[i + 1]
        den = y0 - 2.0 * y1 + y2
        if den < 0:
            return float(y1 - 0.25 * (y0 - y2) ** 2 / den)
    return float(a[i])


def _free_oscillation(
    robot: RobotParams,
    sigma: float,
    theta0: float,
    duration: float,
    u_max: float | None,
    theta_limit: float,
    dt: float,
    record: bool,
):
    gains = Gains(sigma=sigma, k_c=1.0, k_d=0.0)
    config = SimConfig(dt=dt, duration=duration, controller="balance", u_max=u_max, theta_limit=theta_limit)
    p = kernel_params(robot, gains, config)
    x = State(theta=theta0).to_array()
    n = round(duration / dt)
    rec = np.empty((n + 1 if record else 0, N_COLS))
    if record:
        record_row(x, p, 0.0, rec[0])
    acc = np.empty((2, N_METRICS))
    init_metrics(acc[0], *SETTLE_BAND)
    status, _done, rows = run_steps(x, p, dt, 0, n, 1 if record else 0, rec[1:] if record else rec, acc)
    return int(status), rec[: rows + 1] if record else rec, p


def table2_steps(rows: int, duration: float = 10.0) -> int:
    """The integration steps a Table 2 of ``rows`` rows takes at most (its oscillations and its bisections)."""
    return rows * (check_run(duration, TABLE2_DT, 1) + TABLE2_BISECTIONS * check_run(FALL_HORIZON, 1e-3))


def table2(
    theta0s: tuple[float, ...] | list[float] = (2.0, 1.0, 0.5, 0.3, 0.1),
    robot: RobotParams | None = None,
    sigma: float = -0.2,
    *,
    duration: float = 10.0,
    progress: Advance = NO_PROGRESS,
) -> list[Table2Row]:
    """The paper's Table 2 for u1 = u_c alone (k_c = 1, k_d = 0), undamped, as the paper made it.

    For each theta0 (body at rest, all else zero): the peak |u1| and the peak |r varphi_dd|
    over ``duration`` s of the free oscillation (RK4, dt = 1e-4 s, every step recorded,
    parabolic refinement of the peak), and by bisection the saturation level below
    which the body falls (see FALL_MARGIN), next to the closed-form holding torque u*.
    ``progress`` is told the steps of each run (at most :func:`table2_steps` in all; smr_viz.progress).
    """
    robot = robot or RobotParams()
    sigma = Gains(sigma=sigma).sigma  # refuses a sigma out of its range
    theta0s = [_table2_theta0(v) for v in theta0s]
    if not theta0s:
        raise ValueError("theta0: give at least one initial deviation in rad")
    per_row = table2_steps(1, duration)
    check_work(
        len(theta0s) * per_row, f"a Table 2 of {len(theta0s)} rows", f"ask for at most {MAX_STEPS // per_row} rows"
    )
    oscillation_steps, fall_steps = round(duration / TABLE2_DT), round(FALL_HORIZON / 1e-3)
    out: list[Table2Row] = []
    for theta0 in theta0s:
        limit = abs(theta0) + FALL_MARGIN
        status, rows, p = _free_oscillation(robot, sigma, theta0, duration, None, limit, TABLE2_DT, True)
        progress(oscillation_steps)
        if status != STATUS_OK:
            raise ValueError(
                f"the free oscillation from theta0 = {theta0} rad does not stay bounded for sigma = {sigma} "
                f"(it {'fell' if status == STATUS_FALLEN else 'diverged'}); choose sigma inside eq. 17's interval"
            )
        rates = np.empty((rows.shape[0], 8))
        closed_loop_rates(rows, p, rates)
        max_input = _peak(rows[:, 9])
        max_accel = _peak(robot.r * rates[:, 6])

        def falls(u: float, theta0: float = theta0, limit: float = limit) -> bool:
            st, _, _ = _free_oscillation(robot, sigma, theta0, FALL_HORIZON, u, limit, 1e-3, False)
            progress(fall_steps)
            return st != STATUS_OK

        lo, hi = 0.0, max_input * 1.01  # falls(lo) is certain; hi holds (it never saturates)
        if falls(hi):
            div = math.nan
        else:
            while hi - lo > 1e-6 * hi:
                mid = 0.5 * (lo + hi)
                if falls(mid):
                    lo = mid
                else:
                    hi = mid
            div = 0.5 * (lo + hi)
        paper = PAPER_TABLE2.get(round(abs(theta0), 6)) if sigma == -0.2 else None
        out.append(
            Table2Row(
                theta0=theta0,
                max_input=max_input,
                divergence_input=div,
                max_accel=max_accel,
                holding_torque=holding_torque(robot, theta0),
                paper_max_input=paper[0] if paper else None,
                paper_divergence_input=paper[1] if paper else None,
                paper_max_accel=paper[2] if paper else None,
            )
        )
    return out


# ---- region of attraction ------------------------------------------------------------------
ROA_FELL, ROA_UP, ROA_SETTLED = 0, 1, 2
ROA_SETTLED_THETA = 0.02  # rad
ROA_SETTLED_RATE = 0.05  # rad/s
ROA_CSV_FIELDS: tuple[str, ...] = ("theta0", "theta_dot0", "code", "max_abs_theta")
ROA_CHUNK = 512  # robots per call of run_batch: blocks of kernels.batch.LANES = 64 for each of the threads


@dataclass(frozen=True)
class RoaMap:
    """Outcome of a grid of initial pitch deviations (theta0, theta_dot0), all else at rest.

    ``code[j, i]`` for theta_dot0[j], theta0[i]: 0 = the body fell (|theta| reached the
    fall angle) or the run diverged, 1 = it stayed up for the whole horizon but did not
    settle, 2 = it settled (|theta| < 0.02 rad and |theta_dot| < 0.05 rad/s at the end).
    """

    theta0: np.ndarray
    theta_dot0: np.ndarray
    code: np.ndarray
    max_abs_theta: np.ndarray
    duration: float
    controller: str
    balance: str = "cl"
    # per grid point [j, i]: the final state, the status code (kernels.record) and the metrics record
    # (kernels.metrics, the same as Simulator.metrics() of that robot reads)
    final_state: np.ndarray = field(default_factory=lambda: np.empty((0, 0, 8)))
    status: np.ndarray = field(default_factory=lambda: np.empty((0, 0), dtype=np.int64))
    metrics: np.ndarray = field(default_factory=lambda: np.empty((0, 0, N_METRICS)))

    def fraction(self, at_least: int = ROA_SETTLED) -> float:
        return float(np.mean(self.code >= at_least))

    def as_dict(self) -> dict[str, object]:
        return {
            "theta0": self.theta0.tolist(),
            "theta_dot0": self.theta_dot0.tolist(),
            "code": self.code.tolist(),
            "max_abs_theta": self.max_abs_theta.tolist(),
            "duration": self.duration,
            "controller": self.controller,
            "balance": self.balance,
            "legend": {"0": "fell or diverged", "1": "stayed up, not settled", "2": "settled"},
        }

    def to_csv(self) -> str:
        """One row per grid point: theta0, theta_dot0 (rad, rad/s), code (0, 1, 2), max_abs_theta (rad).

        Plain numbers that the csv module and numpy read back: floats as the shortest repr that
        round-trips (``0.1``, not numpy's ``np.float64(0.1)``), the code as an integer.
        """
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(ROA_CSV_FIELDS)
        for j, td in enumerate(self.theta_dot0.tolist()):
            for i, th in enumerate(self.theta0.tolist()):
                w.writerow([repr(th), repr(td), str(int(self.code[j, i])), repr(float(self.max_abs_theta[j, i]))])
        return buf.getvalue()

    def render(self) -> str:
        """A text picture: rows theta_dot0 (top = largest), columns theta0; '#' settled, '+' up, '.' fell."""
        glyph = {ROA_FELL: ".", ROA_UP: "+", ROA_SETTLED: "#"}
        rows = ["".join(glyph[int(c)] for c in self.code[j]) for j in range(len(self.theta_dot0) - 1, -1, -1)]
        head = f"theta_dot0 {self.theta_dot0[-1]:+.3g} .. {self.theta_dot0[0]:+.3g} rad/s (top to bottom), "
        head += f"theta0 {self.theta0[0]:+.3g} .. {self.theta0[-1]:+.3g} rad (left to right)"
        return head + "\n" + "\n".join(rows)


def _grid_values(name: str, field: str, values: object) -> np.ndarray:
    """The grid ``values`` as a flat float64 array if each is an allowed initial ``field`` of a State."""
    try:
        arr = np.asarray(values, dtype=np.float64).ravel()
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name} must be numbers, got {shown(values)}") from None
    bad = arr[~np.isfinite(arr)]
    for v in bad[:1] if bad.size else (arr.min(), arr.max()) if arr.size else ():
        try:
            State(**{field: float(v)})  # the range of the initial state, e.g. theta within [-pi, pi]
        except ValueError as e:
            raise ValueError(f"{name}: {e}") from None
    return arr


def roa_map(
    theta0: np.ndarray,
    theta_dot0: np.ndarray,
    robot: RobotParams | None = None,
    gains: Gains | None = None,
    config: SimConfig | None = None,
    *,
    duration: float = 5.0,
    progress: Advance = NO_PROGRESS,
) -> RoaMap:
    """Region of attraction of the upright from batched simulation (kernels.batch.run_batch).

    Every grid point is one robot, all run in parallel with the same parameters; the
    controller and fall angle come from ``config`` (default: the balance law u_s alone).
    The robots run ROA_CHUNK at a time (each robot's run is the same whatever its neighbours), and
    ``progress`` is told the robot-steps of each chunk (smr_viz.progress).
    """
    robot = robot or RobotParams()
    gains = gains or Gains()
    config = config or SimConfig(controller="balance")
    th = _grid_values("theta0", "theta", theta0)
    td = _grid_values("theta_dot0", "theta_dot", theta_dot0)
    if th.size == 0 or td.size == 0:
        raise ValueError("the region-of-attraction grid needs at least one theta0 and one theta_dot0")
    duration = field_spec(SimConfig, "duration").check(duration)
    check_batch(th.size * td.size, duration, config.dt)
    TD, TH = np.meshgrid(td, th, indexing="ij")
    X = np.zeros((TH.size, 8))
    X[:, 4] = TH.ravel()
    X[:, 7] = TD.ravel()
    p = kernel_params(robot, gains, config)
    status = np.zeros(TH.size, dtype=np.int64)
    records = new_records(TH.size)
    n_steps = round(duration / config.dt)
    for a in range(0, TH.size, ROA_CHUNK):
        b = min(a + ROA_CHUNK, TH.size)
        run_batch(X[a:b], p, config.dt, n_steps, status[a:b], records[a:b])
        progress((b - a) * n_steps)
    settled = (np.abs(X[:, 4]) < ROA_SETTLED_THETA) & (np.abs(X[:, 7]) < ROA_SETTLED_RATE)
    code = np.where(status != STATUS_OK, ROA_FELL, np.where(settled, ROA_SETTLED, ROA_UP))
    return RoaMap(
        th,
        td,
        code.reshape(TH.shape),
        records[:, M_THETA].reshape(TH.shape),
        duration,
        config.controller,
        config.balance,
        final_state=X.reshape(*TH.shape, 8),
        status=status.reshape(TH.shape),
        metrics=records.reshape(*TH.shape, N_METRICS),
    )


__all__ += ["RoaMap", "roa_map"]
