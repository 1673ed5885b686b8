"""A deterministic fixed-step simulator: a pure step function and a thin stateful wrapper.

Integration is classical RK4 with a fixed step (default dt = 1 ms), taken as several equal
substeps when the closed loop is stiff for dt (smr_viz.control.stiffness); the controller is
evaluated inside the right-hand side, so the closed loop is integrated as one ODE. Every
integration step is folded into the run's summary (:meth:`Simulator.metrics`).
The same inputs give bit-identical traces, on the compiled kernels and on the same kernels
interpreted (:mod:`smr_viz.kernels.backend`; a simulator takes its kernels as a ``backend`` and can
change them between two steps). Parameter changes (gains, goal, input
bound, controller options) take effect at the next step; nothing is reset.

A run stops with a status instead of raising:
  ``fallen``   |theta| reached ``SimConfig.theta_limit`` (default pi/2: body horizontal),
  ``diverged`` the state became non-finite (inf or NaN) or theta jumped by more than
               ``kernels.integrate.MAX_PITCH_STEP`` in one step (a numerical blow-up, not a fall),
in both cases within the step after the last state kept (the failing step is not taken,
so the state and the trace stay physical and finite),
  ``converged`` (reported by :meth:`Simulator.converged` only) the posture error is
               within SETTLE_BAND (0.02 m, 0.02 rad; smr_viz.metrics) with the robot at rest and upright.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .control.budget import coverage_note
from .control.stiffness import substep_note
from .kernels import backend as _backend
from .kernels.backend import Backend
from .kernels.integrate import MAX_PITCH_STEP
from .kernels.metrics import M_T, N_METRICS
from .kernels.record import N_COLS, STATUS_DIVERGED, STATUS_FALLEN, STATUS_OK, KernelParams
from .limits import check_run
from .metrics import SETTLE_BAND, SETTLE_HEADING, SETTLE_POSITION, RunMetrics, check_band
from .model import Posture, State, kernel_params
from .params import Gains, RobotParams, SimConfig
from .progress import NO_PROGRESS, Advance
from .se2 import wrap_angle
from .trace import History, Trace

__all__ = ["step", "stepper", "Simulator", "RunResult", "posture_error", "inputs_at", "simulate", "STATUS_NAMES"]

# Simulator.step(n) releases the GIL for n above this: a longer call is worth handing the GIL over
# and back for (smr_viz.kernels._jit.njit_holding_gil); a frame's worth of steps is not.
GIL_RELEASE_STEPS = 2000
STATUS_NAMES = {STATUS_OK: "ok", STATUS_FALLEN: "fallen", STATUS_DIVERGED: "diverged"}

CONVERGED_POSITION = SETTLE_POSITION  # m
CONVERGED_HEADING = SETTLE_HEADING  # rad


def step(x: np.ndarray, p: KernelParams, dt: float, backend: Backend | None = None) -> np.ndarray:
    """The pure step: x(t + dt) from x(t) for the kernel parameters p (p.substeps RK4 substeps of dt / p.substeps)."""
    x = np.asarray(x, dtype=np.float64)
    out = np.empty(8)
    k, tmp, y = (np.empty(8) for _ in range(3))
    kernels = backend or _backend.compiled()
    kernels.rk4_substeps(x, p, dt, out, k, tmp, y, np.zeros(N_METRICS), 0.0)  # (with a summary no one reads)
    return out


def stepper(n: int, backend: Backend | None = None) -> Callable[..., tuple[int, int, int]]:
    """The step loop for a call of n steps: :func:`~smr_viz.kernels.integrate.run_steps_holding_gil` for a
    frame's worth (n <= GIL_RELEASE_STEPS), :func:`~smr_viz.kernels.integrate.run_steps` (which releases
    the GIL) for longer calls. The same code either way, bit for bit."""
    kernels = backend or _backend.compiled()
    return kernels.run_steps if n > GIL_RELEASE_STEPS else kernels.run_steps_holding_gil


def inputs_at(x: np.ndarray, p: KernelParams, backend: Backend | None = None) -> tuple[float, float, float]:
    """(u1, u2, u_s): the inputs the controller applies at state x and the balance input u_s (eq. 19) in them."""
    u1, u2, us = (backend or _backend.compiled()).input_parts(x, p)
    return float(u1), float(u2), float(us)


def posture_error(x: np.ndarray, goal: Posture) -> tuple[float, float]:
    """(distance to the goal position in m, |heading error| in rad, wrapped to (-pi, pi])."""
    dist = math.hypot(float(x[0]) - goal.x, float(x[1]) - goal.y)
    return dist, abs(wrap_angle(float(x[2]) - goal.psi))


@dataclass(frozen=True)
class RunResult:
    """What a finished run returns: its trace, how it ended, and its summary from every integration step."""

    trace: Trace
    status: str
    message: str
    final_state: np.ndarray
    metrics: RunMetrics


class Simulator:
    """The stateful wrapper: owns the state, the parameters and a bounded history.

    ``record_every`` steps make one history row; ``capacity`` rows are kept (the
    oldest are dropped), ``None`` keeps enough for ``config.duration``. ``make_params``
    builds the kernels' record from the parameter dataclasses (default
    :func:`smr_viz.model.kernel_params` with this simulator's kernels; a test can give one that alters
    the result). ``settle_band`` (m, rad) is the band of the summary's settling time (:meth:`metrics`).
    ``backend``: the kernels it runs on (default the compiled ones; :mod:`smr_viz.kernels.backend`),
    changed between steps with :meth:`use_backend`.
    """

    def __init__(
        self,
        robot: RobotParams | None = None,
        gains: Gains | None = None,
        config: SimConfig | None = None,
        initial: State | None = None,
        goal: Posture | None = None,
        *,
        record_every: int = 10,
        capacity: int | None = None,
        make_params: Callable[[RobotParams, Gains, SimConfig, Posture], KernelParams] | None = None,
        settle_band: tuple[float, float] = SETTLE_BAND,
        backend: Backend | None = None,
    ) -> None:
        self._backend = backend or _backend.compiled()
        self._make_params = make_params or self._default_params
        self.settle_band = check_band(settle_band)
        self._acc = np.empty((2, N_METRICS))  # the run's metrics record and a scratch row (kernels.metrics)
        self.robot = robot or RobotParams()
        self.gains = gains or Gains()
        self.config = config or SimConfig()
        self.initial = initial or State()
        self.goal = goal or Posture()
        check_run(self.config.duration, self.config.dt, record_every, capacity)  # steps and memory (smr_viz.limits)
        if record_every < 1:
            raise ValueError(f"record_every must be a positive number of steps, got {record_every}")
        self.record_every = int(record_every)
        if capacity is None:
            capacity = math.ceil(self.config.duration / self.config.dt / self.record_every) + 2
        self.history = History(capacity)
        self._dt = self.config.dt
        self._p = self._kernel_params()
        if self._p.substeps > 1:  # a stiff loop: the substeps count in the work of the run
            check_run(self.config.duration, self.config.dt, substeps=int(self._p.substeps))
        self.reset()

    # ---- parameters (take effect at the next step) ------------------------------------
    # Each setter builds the new kernel parameters first: a refused value (a ValueError, e.g.
    # control.stiffness.StiffLoopError) leaves the simulator as it was.
    def _kernel_params(
        self,
        config: SimConfig | None = None,
        *,
        robot: RobotParams | None = None,
        gains: Gains | None = None,
        goal: Posture | None = None,
    ) -> KernelParams:
        config = config or self.config
        if config.dt != self._dt:  # a new dt applies from the next reset; until then the substeps are the old dt's
            config = config.replace(dt=self._dt)
        return self._make_params(robot or self.robot, gains or self.gains, config, goal or self.goal)

    def _default_params(self, robot: RobotParams, gains: Gains, config: SimConfig, goal: Posture) -> KernelParams:
        return kernel_params(robot, gains, config, goal, kernels=self._backend)

    @property
    def backend(self) -> Backend:
        """The kernels the simulator runs on."""
        return self._backend

    def use_backend(self, backend: Backend) -> None:
        """Run the next steps on ``backend``'s kernels (the same results, bit for bit; a step boundary)."""
        self._backend = backend

    @property
    def params(self) -> KernelParams:
        """The kernel parameters in force (an immutable record)."""
        return self._p

    @property
    def substeps(self) -> int:
        """RK4 substeps per step of dt (1 unless the closed loop is stiff for dt; smr_viz.control.stiffness)."""
        return int(self._p.substeps)

    @property
    def substep_note(self) -> str:
        """'' when a step is one RK4 step, else one line saying how many substeps it takes and why (for a status line)."""
        return substep_note(self._p, self._dt)

    @property
    def layer_note(self) -> str:
        """'' unless the saturation-aware layer runs outside the region where its reaching the goal holds and was
        measured; then one sentence why (:func:`smr_viz.control.budget.coverage_note`, for a status line)."""
        cfg = self.config
        if cfg.saturation != "aware" or cfg.controller != "full":
            return ""
        s, g = self.initial, self.goal
        at_rest = s.psi_dot == 0.0 and s.varphi_dot == 0.0 and s.theta_dot == 0.0
        distance = math.hypot(s.x - g.x, s.y - g.y)
        return coverage_note(self.robot, self.gains, cfg.u_max, cfg.balance, float(s.theta), distance, at_rest)

    def _switch(self, p: KernelParams) -> None:
        """Make p the parameters in force; the state now ends the old law's steps in the summary. Before the
        first step (and push) the run has not started: its first row is recorded again, with the new law's
        inputs, as a run started with these settings records it."""
        self._backend.fold_state(self._acc[0], self._x, self._p)
        self._p = p
        if self._steps == 0 and not self._pushes and len(self.history) == 1:
            self.history.clear()
            self._append_row()

    def set_gains(self, gains: Gains) -> None:
        self._switch(self._kernel_params(gains=gains))
        self.gains = gains

    def set_goal(self, goal: Posture) -> None:
        self._switch(self._kernel_params(goal=goal))
        self.goal = goal

    def set_robot(self, robot: RobotParams) -> None:
        self._switch(self._kernel_params(robot=robot))
        self.robot = robot

    def set_config(self, config: SimConfig) -> None:
        """New options; a new dt applies from the next reset (the step count is kept)."""
        p = self._kernel_params(config)
        if config.dt != self._dt:  # refuse now a dt that the next reset could not take
            self._make_params(self.robot, self.gains, config, self.goal)
        self._switch(p)
        self.config = config

    # ---- state ---------------------------------------------------------------------
    def reset(self, initial: State | None = None) -> None:
        if initial is not None:
            self.initial = initial
        if self._dt != self.config.dt:
            self._dt = self.config.dt
            self._p = self._kernel_params()
        self._x = self.initial.to_array()
        self._backend.init_metrics(self._acc[0], *self.settle_band)
        self._steps = 0
        self._status = STATUS_OK
        self._status_t = 0.0
        self._pushes: list[tuple[float, float]] = []
        self.history.clear()
        self._append_row()

    @property
    def state(self) -> np.ndarray:
        return self._x.copy()

    @property
    def t(self) -> float:
        return self._steps * self._dt

    @property
    def dt(self) -> float:
        return self._dt

    @property
    def steps(self) -> int:
        return self._steps

    @property
    def status(self) -> str:
        """``ok``, ``fallen`` or ``diverged``."""
        return STATUS_NAMES[self._status]

    @property
    def stopped(self) -> bool:
        return self._status != STATUS_OK

    def converged(self) -> bool:
        dist, head = posture_error(self._x, self.goal)
        x = self._x
        at_rest = abs(x[4]) < 0.02 and abs(x[5]) < 0.02 and abs(self.robot.r * x[6]) < 0.02 and abs(x[7]) < 0.05
        return self._status == STATUS_OK and dist < CONVERGED_POSITION and head < CONVERGED_HEADING and at_rest

    def message(self) -> str:
        """A sentence saying how the run stands."""
        if self._status == STATUS_FALLEN:
            return f"the body fell: |theta| reached {self.config.theta_limit:.3g} rad at t = {self._status_t:.3f} s"
        if self._status == STATUS_DIVERGED:
            return (
                f"the simulation diverged at t = {self._status_t:.3f} s: the state became non-finite or the pitch "
                f"jumped by more than {MAX_PITCH_STEP:g} rad in one step, {self._divergence_cause()}"
            )
        dist, head = posture_error(self._x, self.goal)
        return f"t = {self.t:.2f} s, posture error {dist:.3f} m / {head:.3f} rad"

    def _divergence_cause(self) -> str:
        """Where the run was lost and what that says (the last good state: the kernels stop before the bad step)."""
        x = self._x
        where = (
            f"from theta = {x[4]:.3g} rad, theta_dot = {x[7]:.3g} rad/s, turning at {x[5]:.3g} rad/s"
            if np.all(np.isfinite(x))
            else "from a state that was no longer finite"
        )
        if self.config.controller == "none" or self.config.balance != "cl":
            return f"{where} (dt may be too large for this loop)"
        from .control.linear import balance_eigenvalues

        sigma = self.gains.sigma
        try:
            upright_holds = bool(np.max(np.real(balance_eigenvalues(self.robot, self.gains))) < 0.0)
        except (ValueError, np.linalg.LinAlgError):  # sigma at an edge where u_c is singular
            upright_holds = False
        if upright_holds and abs(float(x[4])) > 0.1:
            return (
                f"{where}: sigma = {sigma:.4g} holds the upright (the linearized balance loop is asymptotically "
                "stable there), but the robot was lost far from it, where that says nothing: the region of "
                "attraction (`smr-viz roa`) shows which leans it holds (or dt is too large)"
            )
        if not upright_holds:
            return (
                f"{where}: sigma = {sigma:.4g} does not hold the upright for these gains (outside the stable "
                "interval, `smr-viz stability`), or the control law is singular there, or dt is too large"
            )
        return f"{where} (the control law is singular there, or dt is too large)"

    def kick(self, theta_dot_delta: float) -> None:
        """A push: add theta_dot_delta (rad/s) to the pitch rate, now; the pushed state is recorded at the
        same instant, so the history shows the jump."""
        if not math.isfinite(theta_dot_delta):
            raise ValueError(f"the kick must be a finite pitch-rate change in rad/s, got {theta_dot_delta!r}")
        self._backend.fold_state(self._acc[0], self._x, self._p)  # the state before the push ends the steps so far
        self._x[7] += theta_dot_delta
        self._pushes.append((self.t, float(theta_dot_delta)))
        self._append_row()

    @property
    def pushes(self) -> tuple[tuple[float, float], ...]:
        """The pushes since the last reset (or up to the branch instant): (time in s, pitch-rate change in rad/s)."""
        return tuple(self._pushes)

    def set_state(self, x: np.ndarray) -> None:
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (8,):
            raise ValueError(f"a state has 8 entries, got shape {x.shape}")
        self._backend.fold_state(self._acc[0], self._x, self._p)
        self._x = x.copy()

    def restart_point(self, t: float, trace: Trace | None = None) -> tuple[np.ndarray, int, int, np.ndarray]:
        """Where :meth:`branch` would restart, without changing anything: (the recording's rows, how many of
        them are kept, the step count, the state). ValueError as :meth:`branch` raises it."""
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
            raise ValueError(f"a branch time must be a finite number of seconds, got {t!r}")
        rows = self.history.rows() if trace is None else np.array(trace.data, dtype=np.float64)
        times = rows[:, 0]
        n = int(np.searchsorted(times, t + 1e-9 * self._dt, side="right"))  # the last row at or before t
        if n == 0:
            span = f"{times[0]:.6g} s to {times[-1]:.6g} s" if len(times) else "no rows"
            raise ValueError(f"no recorded state at or before t = {t:.6g} s (the recording holds {span})")
        row = rows[n - 1]
        steps = round(float(row[0]) / self._dt)
        if steps * self._dt != float(row[0]):
            raise ValueError(
                f"the recorded time {float(row[0])!r} s is not a whole number of steps of dt = {self._dt!r} s"
            )
        x = np.array(row[1:9], dtype=np.float64)
        if not np.all(np.isfinite(x)):
            raise ValueError(f"the state recorded at t = {float(row[0]):.6g} s is not finite")
        return rows, n, steps, x

    def branch(self, t: float, trace: Trace | None = None) -> Trace:
        """Restart from the state recorded at time t, with the settings now in force; returns the run branched from.

        The restart point is the last row at or before t (a push recorded at t counts: its row comes after
        the one before the push) of ``trace``, or of this simulator's own history if ``trace`` is None. A
        row holds the whole state X (all eight entries, to the bit) and every controller here is a function
        of X and the parameters alone (no integrator or filter state; the aware layer's governor too),
        so the branch continues exactly as a run at that instant would: with unchanged settings it repeats
        the recorded continuation bit for bit, and two branches from one instant are identical. The history
        becomes the rows up to the restart point (the last ``capacity`` of them); the summary
        (:meth:`metrics`) restarts at the branch instant; a stopped run runs again. The time must be a whole
        number of steps of the dt in force (a pending dt change still waits for a reset). ValueError if no
        row is at or before t, or t is not a finite number.
        """
        rows, n, steps, x = self.restart_point(t, trace)
        ghost = Trace.adopt(rows) if trace is None else trace
        self._x = x
        self._steps = steps
        self._status = STATUS_OK
        self._status_t = 0.0
        self._backend.init_metrics(self._acc[0], *self.settle_band)
        self._acc[0, M_T] = self.t
        self._pushes = [(tp, dv) for tp, dv in self._pushes if tp <= self.t] if trace is None else []
        self.history.clear()
        self.history.extend(rows[:n])
        return ghost

    # ---- stepping ------------------------------------------------------------------
    def _append_row(self) -> None:
        row = np.empty((1, N_COLS))
        self._backend.record_row(self._x, self._p, self.t, row[0])
        self.history.extend(row)

    def step(self, n: int = 1) -> str:
        """Advance n steps (fewer if the run stops); returns the status."""
        if n < 0:
            raise ValueError(f"cannot step a negative number of steps ({n})")
        if self._status != STATUS_OK or n == 0:
            return self.status
        rec = np.empty((n // self.record_every + 2, N_COLS))
        status, done, rows = stepper(n, self._backend)(
            self._x, self._p, self._dt, self._steps, n, self.record_every, rec, self._acc
        )
        self._steps += int(done)
        self.history.extend(rec[:rows])
        if status != STATUS_OK:
            # The kernels stop before the failing step: the state is the last good one, at
            # self.t; the fall (or divergence) happens within the next step.
            self._status = int(status)
            self._status_t = self.t + self._dt
            self._end_history()
        return self.status

    def _end_history(self) -> None:
        """Make the history end at the current time (a row for the current state)."""
        last = self.history.last()
        if last is None or last[0] < self.t - 1e-12 * max(1.0, self.t):
            self._append_row()

    def run_until(self, t_end: float, chunk: int = 100_000, progress: Advance = NO_PROGRESS) -> str:
        """Advance until t >= t_end (to the nearest step) or the run stops; ``progress`` is told the steps taken
        after each ``chunk`` of them (smr_viz.progress)."""
        target = round(t_end / self._dt)
        while self._steps < target and self._status == STATUS_OK:
            before = self._steps
            self.step(min(chunk, target - self._steps))
            progress(self._steps - before)
        self._end_history()  # always end the history at the final time
        return self.status

    def steps_to(self, t_end: float) -> int:
        """The steps :meth:`run_until` takes to t_end from now if the run does not stop (0 if t_end is past)."""
        return max(0, round(t_end / self._dt) - self._steps)

    def metrics(self) -> RunMetrics:
        """The run's summary since the last reset, from every integration step and the current state
        (smr_viz.metrics.RunMetrics): peaks with their times, effort, time at the bound, settling, final error."""
        record = self._acc[0].copy()
        self._backend.fold_state(record, self._x, self._p)
        return RunMetrics.from_record(record, posture_error(self._x, self.goal), self.status)

    def result(self) -> RunResult:
        return RunResult(self.history.trace(), self.status, self.message(), self.state, self.metrics())

    def trace(self, since_t: float | None = None) -> Trace:
        return self.history.trace(since_t)


def simulate(
    robot: RobotParams | None = None,
    gains: Gains | None = None,
    config: SimConfig | None = None,
    initial: State | None = None,
    goal: Posture | None = None,
    *,
    record_every: int = 10,
) -> RunResult:
    """Run ``config.duration`` seconds from ``initial`` and return the result."""
    sim = Simulator(robot, gains, config, initial, goal, record_every=record_every)
    sim.run_until(sim.config.duration)
    return sim.result()
