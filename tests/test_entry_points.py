"""Every batch entry point simulates the one-robot simulator's robot, state for state (trust issue, item 5).

`smr-viz roa --set saturation=aware` used to pack the kernel parameters without the saturation-aware
layer's caps, so from theta0 = 0.1 the batch ended with a wheel speed of 1.17 rad/s and the simulator
with 0.23. Now every caller builds them with smr_viz.model.kernel_params; these tests hold every entry
point to the Simulator for every controller, saturation mode, balance law and posture sign (small
grids, 0.3 s): the region-of-attraction map (analysis.roa_map), run_batch itself, the saturation
sweep's runs (sweep.run_bounded) and Table 2's runs (analysis.table2's free oscillations). Equal means
bit for bit: the final state, the status and the summary of every step (smr_viz.metrics.RunMetrics).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from smr_viz import analysis
from smr_viz.kernels.batch import run_batch
from smr_viz.kernels.record import STATUS_OK
from smr_viz.metrics import RunMetrics, new_records
from smr_viz.model import Posture, State
from smr_viz.params import BALANCE_LAWS, CONTROLLER_MODES, POSTURE_SIGNS, SATURATIONS, Gains, RobotParams, SimConfig
from smr_viz.scenarios import Scenario
from smr_viz.se2 import wrap_angle
from smr_viz.simulator import STATUS_NAMES, Simulator, posture_error
from smr_viz.sweep import REACH_BAND, run_bounded

HORIZON = 0.3  # s
CHOICES = list(itertools.product(CONTROLLER_MODES, SATURATIONS, BALANCE_LAWS, POSTURE_SIGNS))
ROBOT = RobotParams()
GAINS = Gains()


def _config(controller: str, saturation: str, balance: str, sign: str, u_max: float | None) -> SimConfig:
    return SimConfig(
        duration=HORIZON, controller=controller, saturation=saturation, balance=balance, posture_sign=sign,  # type: ignore[arg-type]
        u_max=u_max,
    )  # fmt: skip


ORIGIN = Posture()


def _one_robot(config: SimConfig, x0: np.ndarray, goal: Posture = ORIGIN, **kw) -> Simulator:
    sim = Simulator(ROBOT, GAINS, config, State.from_array(x0), goal, record_every=1, **kw)
    sim.run_until(HORIZON)
    return sim


def _metrics_of(record: np.ndarray, x: np.ndarray, goal: Posture, status: int) -> RunMetrics:
    return RunMetrics.from_record(record, posture_error(x, goal), STATUS_NAMES[int(status)])


@pytest.mark.parametrize(("controller", "saturation", "balance", "sign"), CHOICES)
@pytest.mark.parametrize("u_max", [None, 5.0])
def test_roa_map_is_the_simulator(controller: str, saturation: str, balance: str, sign: str, u_max) -> None:
    config = _config(controller, saturation, balance, sign, u_max)
    th, td = np.array([-0.4, 0.1, 0.9]), np.array([-1.0, 2.0])
    m = analysis.roa_map(th, td, ROBOT, GAINS, config, duration=HORIZON)
    for (j, tdj), (i, thi) in itertools.product(enumerate(td), enumerate(th)):
        sim = _one_robot(config, State(theta=float(thi), theta_dot=float(tdj)).to_array())
        assert np.array_equal(m.final_state[j, i], sim.state), (j, i)
        assert STATUS_NAMES[int(m.status[j, i])] == sim.status
        assert _metrics_of(m.metrics[j, i], m.final_state[j, i], Posture(), m.status[j, i]) == sim.metrics()
        assert m.max_abs_theta[j, i] == sim.metrics().peak_theta
        assert (m.code[j, i] == analysis.ROA_FELL) == (sim.status != "ok")


@pytest.mark.parametrize(("controller", "saturation", "balance", "sign"), CHOICES)
def test_run_batch_is_the_simulator(controller: str, saturation: str, balance: str, sign: str) -> None:
    """Robots away from the goal (the posture law at work) and leaning (some fall), a goal off the origin."""
    config = _config(controller, saturation, balance, sign, 8.0)
    goal = Posture(psi=0.5, x=1.0, y=-0.5)
    rng = np.random.default_rng(11)
    n = 5
    X0 = np.zeros((n, 8))
    X0[:, 0] = rng.uniform(-2.0, 2.0, n)
    X0[:, 1] = rng.uniform(-2.0, 2.0, n)
    X0[:, 2] = rng.uniform(-3.0, 3.0, n)
    X0[:, 4] = rng.uniform(-0.9, 0.9, n)
    X0[:, 7] = rng.uniform(-2.0, 2.0, n)
    sim0 = Simulator(ROBOT, GAINS, config, goal=goal)
    X = X0.copy()
    status = np.full(n, -1, dtype=np.int64)
    records = new_records(n)
    run_batch(X, sim0.params, config.dt, round(HORIZON / config.dt), status, records)
    for i in range(n):
        sim = _one_robot(config, X0[i], goal)
        assert np.array_equal(X[i], sim.state) and STATUS_NAMES[int(status[i])] == sim.status
        assert _metrics_of(records[i], X[i], goal, status[i]) == sim.metrics()


@pytest.mark.parametrize(
    ("controller", "balance", "sign"), list(itertools.product(CONTROLLER_MODES, BALANCE_LAWS, POSTURE_SIGNS))
)
@pytest.mark.parametrize("mode", SATURATIONS)
def test_the_saturation_sweeps_runs_are_the_simulator(controller: str, balance: str, sign: str, mode: str) -> None:
    config = _config(controller, "clip", balance, sign, None)
    sc = Scenario(name="entry", config=config, initial=State(psi=2.5, x=-1.0, y=1.0, theta=0.1), gains=GAINS)
    row = run_bounded(sc, 6.0, mode)
    sim = _one_robot(config.replace(u_max=6.0, saturation=mode), sc.initial.to_array(), settle_band=REACH_BAND)
    m = sim.metrics()
    assert row["status"] == m.status and row["t_end"] == m.t_end == sim.t
    for key in ("settling_time", "peak_theta", "peak_u1", "peak_u2", "effort", "time_at_bound"):
        assert row[key] == getattr(m, key), key
    dist, head = posture_error(sim.state, sc.goal)
    assert row["final_position_error"] == dist and row["final_heading_error"] == head
    assert row["reached"] == (m.status == "ok" and dist <= REACH_BAND[0] and head <= REACH_BAND[1])


@pytest.mark.parametrize(("theta0", "u_max"), [(1.0, None), (0.5, 11.0), (0.3, 2.0)])
def test_table2s_runs_are_the_simulator(theta0: float, u_max: float | None) -> None:
    """Table 2's free oscillation (u1 = u_c alone, k_c = 1, k_d = 0, the balance law only), recorded at
    every step, as the simulator runs it; with a bound (the divergence search) too."""
    limit = theta0 + analysis.FALL_MARGIN
    status, rows, p = analysis._free_oscillation(ROBOT, -0.2, theta0, HORIZON, u_max, limit, analysis.TABLE2_DT, True)
    config = SimConfig(dt=analysis.TABLE2_DT, duration=HORIZON, controller="balance", u_max=u_max, theta_limit=limit)
    sim = Simulator(ROBOT, Gains(sigma=-0.2, k_c=1.0, k_d=0.0), config, State(theta=theta0), record_every=1)
    sim.run_until(HORIZON)
    assert sim.params == p
    assert STATUS_NAMES[status] == sim.status
    np.testing.assert_array_equal(rows, sim.trace().data)
    if status == STATUS_OK:
        assert len(rows) == round(HORIZON / analysis.TABLE2_DT) + 1
    assert abs(wrap_angle(float(sim.state[2]))) == 0.0  # u2 = 0: the robot does not turn
