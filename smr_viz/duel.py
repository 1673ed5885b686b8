"""Two controllers side by side: a scenario and an alternative, from one initial state, with the same pushes.

:class:`Duel` steps two :class:`~smr_viz.simulator.Simulator` s in lockstep on one clock (the live app's
controller duel); :func:`compare` runs a scenario and its alternative for the scenario's duration, each
exactly as ``smr-viz simulate`` runs it (``smr-viz compare``). An alternative is the scenario with
``NAME=VALUE`` settings applied (the grammar of ``--set``, :mod:`smr_viz.settings`); :data:`ALTERNATIVES`
names the ones the paper invites. Both report the same summary, :class:`~smr_viz.metrics.RunMetrics`, read
through :data:`METRIC_ROWS` (label, unit, value) so that a table shows the same numbers wherever it is drawn.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from .metrics import RunMetrics
from .scenarios import Scenario
from .settings import apply_settings
from .simulator import RunResult, Simulator
from .trace import Trace

__all__ = [
    "ALTERNATIVES",
    "METRIC_ROWS",
    "metric_rows",
    "Duel",
    "Comparison",
    "compare",
    "alternative",
    "check_duel",
]

# The duel's named alternatives: a description and the settings (``--set`` assignments) that make them.
ALTERNATIVES: dict[str, tuple[str, tuple[str, ...]]] = {
    "lqr": ("the LQR baseline in place of the balance law u_s of eq. 19", ("balance=lqr",)),
    "printed-sign": (
        "the posture torque with the sign printed in sec. 5.2, u1 = u_s + u_b1",
        ("posture_sign=printed",),
    ),
    "clip": ("plain clipping of the paper's inputs at u_max", ("saturation=clip",)),
    "aware": ("the saturation-aware motion layer under u_max", ("saturation=aware",)),
}


def _settling(m: RunMetrics) -> float | None:
    return m.settling_time


def _final_error(m: RunMetrics) -> float:
    return m.final_position_error


# The summary's rows as a comparison shows them: (key, label, unit, value of a RunMetrics; None: not reached).
METRIC_ROWS: tuple[tuple[str, str, str, Callable[[RunMetrics], float | None]], ...] = (
    ("settling_time", "settling time", "s", _settling),
    ("peak_theta", "peak |theta|", "rad", lambda m: m.peak_theta),
    ("peak_u1", "peak |u1|", "N m", lambda m: m.peak_u1),
    ("peak_u2", "peak |u2|", "N m", lambda m: m.peak_u2),
    ("effort", "effort, integral of (u1^2 + u2^2) dt", "N^2 m^2 s", lambda m: m.effort),
    ("time_at_bound", "time at the bound u_max", "s", lambda m: m.time_at_bound),
    ("final_position_error", "final position error", "m", _final_error),
    ("final_heading_error", "final heading error", "rad", lambda m: m.final_heading_error),
)


def metric_rows(m: RunMetrics) -> list[tuple[str, str, str, float | None]]:
    """(key, label, unit, value) of each of :data:`METRIC_ROWS` for the summary m."""
    return [(key, label, unit, get(m)) for key, label, unit, get in METRIC_ROWS]


def alternative(scenario: Scenario, settings: Sequence[str], flag: str = "--with") -> Scenario:
    """``scenario`` with the ``NAME=VALUE`` settings applied on top (:func:`smr_viz.settings.apply_settings`;
    a :class:`~smr_viz.settings.SettingError` names ``flag`` if one is refused)."""
    return apply_settings(scenario, settings, flag)


@dataclass(frozen=True)
class Comparison:
    """A scenario's run and its alternative's, each as ``smr-viz simulate`` would make it."""

    scenario: Scenario
    alternative: Scenario
    runs: tuple[RunResult, RunResult]
    converged: tuple[bool, bool]

    def status(self, i: int) -> str:
        """converged, ok, fallen or diverged (as ``smr-viz simulate`` reports it)."""
        return "converged" if self.converged[i] else self.runs[i].status


def compare(scenario: Scenario, alt: Scenario, *, record_every: int | tuple[int, int] = 10) -> Comparison:
    """Run ``scenario`` and ``alt`` for their durations, one after the other, each by :meth:`Scenario.run`
    (``record_every``: steps per trace sample, one for both or one each)."""
    every = record_every if isinstance(record_every, tuple) else (record_every, record_every)
    sims = (scenario.run(record_every=every[0]), alt.run(record_every=every[1]))
    return Comparison(scenario, alt, (sims[0].result(), sims[1].result()), (sims[0].converged(), sims[1].converged()))


def check_duel(scenario: Scenario, alt: Scenario) -> None:
    """Refuse (ValueError) an alternative that a duel cannot run beside ``scenario``: another dt (one clock) or
    another initial state (one start)."""
    if alt.config.dt != scenario.config.dt:
        raise ValueError(
            f"a duel runs both robots on one clock: the alternative's dt = {alt.config.dt!r} s differs from "
            f"the scenario's {scenario.config.dt!r} s"
        )
    if alt.initial != scenario.initial:
        raise ValueError("a duel starts both robots from one state: the alternative changes the initial state")


class Duel:
    """A scenario's robot and an alternative's, stepped in lockstep: one clock, one initial state, the same pushes.

    ``alt`` is a scenario (e.g. :func:`alternative`) with the same dt and initial state as ``scenario``: the
    duel's point is that only the controller differs. A robot that stops (falls, diverges) stays where it
    stopped while the other runs on. Pushes, resets and branches go to both; settings go to each
    simulator directly (:attr:`sims`).
    """

    def __init__(self, scenario: Scenario, alt: Scenario, *, record_every: int = 10, capacity: int | None = None):
        check_duel(scenario, alt)
        self.sims: tuple[Simulator, Simulator] = (
            scenario.simulator(record_every=record_every, capacity=capacity),
            alt.simulator(record_every=record_every, capacity=capacity),
        )

    @property
    def t(self) -> float:
        """The duel's clock (s): the time of the robot that has run longest."""
        return max(s.t for s in self.sims)

    def step(self, n: int = 1) -> tuple[str, str]:
        """Advance both robots to the same step (a stopped one stays); returns their statuses."""
        target = max(s.steps for s in self.sims) + n
        for s in self.sims:
            if not s.stopped:
                s.step(target - s.steps)
        return self.sims[0].status, self.sims[1].status

    def run_until(self, t_end: float) -> tuple[str, str]:
        for s in self.sims:
            s.run_until(t_end)
        return self.sims[0].status, self.sims[1].status

    def kick(self, theta_dot_delta: float) -> None:
        """The same push on both robots that are still running (rad/s on the pitch rate, now)."""
        for s in self.sims:
            if not s.stopped:
                s.kick(theta_dot_delta)

    def reset(self) -> None:
        for s in self.sims:
            s.reset()

    def branch(self, t: float) -> tuple[Trace, Trace]:
        """Both robots restart from their states recorded at time t (:meth:`Simulator.branch`); their runs so far.
        Checked for both before either restarts: a refused branch changes neither."""
        for s in self.sims:
            s.restart_point(t)
        return self.sims[0].branch(t), self.sims[1].branch(t)

    def metrics(self) -> tuple[RunMetrics, RunMetrics]:
        return self.sims[0].metrics(), self.sims[1].metrics()

    def traces(self, since_t: float | None = None) -> tuple[Trace, Trace]:
        return self.sims[0].trace(since_t), self.sims[1].trace(since_t)
