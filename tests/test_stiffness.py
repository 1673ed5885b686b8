"""Substeps for a stiff closed loop (smr_viz.control.stiffness; trust issue, item 2).

Near sigma = 0 the balance loop's fastest pole grows like 1/sigma^2, and RK4 at dt = 1 ms blew up
(parallel parking "diverged at t = 0.010 s" at sigma = -0.05, at 0.002 s at sigma = -0.02) while the
upright is stable there. The simulator now takes each step as the substeps the closed loop needs.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import assume, event, given, settings
from hypothesis import strategies as st

from smr_viz.analysis import stable_sigma_interval
from smr_viz.control.baseline import lqr_gain
from smr_viz.control.linear import cl_row, linear_model
from smr_viz.control.stiffness import (
    MAX_SUBSTEPS,
    SUBSTEP_REACH,
    StiffLoopError,
    closed_loop_jacobian,
    fastest_rate,
)
from smr_viz.kernels.batch import run_batch
from smr_viz.kernels.integrate import run_steps
from smr_viz.kernels.metrics import M_STEPS, fold_state
from smr_viz.kernels.record import N_COLS, STATUS_FALLEN, STATUS_OK
from smr_viz.metrics import new_records
from smr_viz.model import Posture, State, kernel_params
from smr_viz.params import Gains, RobotParams, SimConfig, field_spec
from smr_viz.scenarios import bundled_scenarios, load_scenario
from smr_viz.simulator import Simulator


def _sim(
    name: str, sigma: float, dt: float = 1e-3, record_every: int = 10, duration: float | None = None, **gains: float
) -> Simulator:
    sc = load_scenario(name)
    config = sc.config.replace(dt=dt, duration=duration or sc.config.duration)
    sc = sc.replace(gains=sc.gains.replace(sigma=sigma, **gains), config=config)
    return sc.simulator(record_every=record_every)


def test_the_paper_gains_take_one_substep_at_1_ms() -> None:
    """n = 1 for every bundled scenario (and the layer's variant): their traces stay those of plain RK4."""
    for name in bundled_scenarios():
        assert load_scenario(name).simulator().substeps == 1, name
    sat = load_scenario("switching-saturated")
    assert sat.replace(config=sat.config.replace(saturation="aware")).simulator().substeps == 1
    assert load_scenario("parallel-parking").simulator().substep_note == ""


def _closed_form(robot: RobotParams, gains: Gains, balance: str = "cl") -> np.ndarray:
    """The closed loop of the paper's controller (working sign, eq. 19 or the LQR row, eq. 28) linearized at
    the goal at the origin, by hand. At the goal s = A^-1 p ~ (x_e, y_e), psi~ w is of second order (the
    blend), alpha = 1, so xi_bar ~ -[x_e / r, psi], xi_bar_dot ~ -[varphi_dot, psi_dot], (dF/dP) B ~
    [2 r x_e, 2 psi / kappa]; u_b1 = c3 (-(1 + k_b) varphi_dot - (2 r + k_b / r) x_e), u_b2 = c4 (-(1 + k_b)
    psi_dot - (2 / kappa + k_b) psi), u1 = u_s - u_b1, and eq. 31 at the upright (control.linear)."""
    A0, B0 = linear_model(robot)
    du = -lqr_gain(robot) if balance == "lqr" else cl_row(robot, gains)
    r, c3, c4, J, kb, kappa = robot.r, robot.c3, robot.c4, robot.J, gains.k_b, gains.kappa
    u1 = np.zeros(8)  # u1 as a row over x = [x, y, psi, varphi, theta, psi_dot, varphi_dot, theta_dot]
    u1[[4, 6, 7]] = du
    u1[6] -= c3 * (-(1.0 + kb))
    u1[0] -= c3 * (-(2.0 * r + kb / r))
    A = np.zeros((8, 8))
    A[0, 6] = r
    A[2, 5] = A[3, 6] = A[4, 7] = 1.0
    A[6] = B0[1, 0] * u1
    A[6, 4] += A0[1, 0]
    A[7] = B0[2, 0] * u1
    A[7, 4] += A0[2, 0]
    A[5, 5] = -c4 / J * (1.0 + kb)
    A[5, 2] = -c4 / J * (2.0 / kappa + kb)
    return A


@pytest.mark.parametrize(
    "gains",
    [
        Gains(),
        Gains(sigma=-0.05),
        Gains(sigma=-0.01),
        Gains(k_b=50, k_F=500, kappa=20),
        Gains(k_c=50, k_d=10, kappa=0.5),
    ],
)
@pytest.mark.parametrize("robot", [RobotParams(), RobotParams(r=1.0, l=0.05), RobotParams(m_b=40.0, ell=0.8, r=0.35)])
@pytest.mark.parametrize("balance", ["cl", "lqr"])
def test_the_jacobian_at_the_goal_is_the_closed_form(robot: RobotParams, gains: Gains, balance: str) -> None:
    """Two constructions of the rule's Jacobian agree: central differences of the compiled closed loop and
    the linearization by hand; and for the balance law alone, control.linear's 3 x 3 loop."""
    p = kernel_params(robot, gains, SimConfig(dt=1e-5, balance=balance))
    J_fd = closed_loop_jacobian(p)
    J_cf = _closed_form(robot, gains, balance)
    np.testing.assert_allclose(J_fd, J_cf, rtol=1e-5, atol=1e-6 * np.abs(J_cf).max())
    # a goal elsewhere: the same loop seen from another frame, the same rates
    moved = kernel_params(robot, gains, SimConfig(dt=1e-5, balance=balance), Posture(psi=2.0, x=30.0, y=-4.0))
    assert fastest_rate(moved) == pytest.approx(fastest_rate(p), rel=1e-6)
    # the balance law alone: the rows of (theta, varphi_dot, theta_dot) are control.linear's loop
    pb = kernel_params(robot, gains, SimConfig(dt=1e-5, controller="balance", balance=balance))
    idx = [4, 6, 7]
    Ab = closed_loop_jacobian(pb)[np.ix_(idx, idx)]
    A0, B0 = linear_model(robot)
    du = -lqr_gain(robot) if balance == "lqr" else cl_row(robot, gains)
    np.testing.assert_allclose(Ab, A0 + B0 @ du[None, :], rtol=1e-5, atol=1e-6 * np.abs(Ab).max())


def test_the_rule_follows_the_fastest_mode() -> None:
    """n = ceil(dt rho / SUBSTEP_REACH): rho grows like 1/sigma^2 near 0 (the k_d u_d term of eq. 19)."""
    rates = {s: _sim("parallel-parking", s).params.fastest_rate for s in (-0.2, -0.1, -0.05, -0.02, -0.01)}
    assert rates[-0.2] == pytest.approx(154.2, rel=1e-3)  # the paper's gains: n = 1 at 1 ms
    for s in (-0.05, -0.02):  # sigma^2 rho tends to a constant (9.7 /s here)
        assert s * s * rates[s] == pytest.approx(1e-4 * rates[-0.01], rel=0.1)
    for s, rate in rates.items():
        sim = _sim("parallel-parking", s)
        assert sim.substeps == max(1, math.ceil(1e-3 * rate / SUBSTEP_REACH))
    assert _sim("parallel-parking", -0.05).substeps == 8
    assert _sim("parallel-parking", -0.05, dt=1e-4).substeps == 1


@pytest.mark.parametrize("sigma", [-0.05, -0.02])
def test_parallel_parking_near_sigma_0_runs_and_does_not_depend_on_the_step(sigma: float) -> None:
    """The old code diverged at t = 0.010 s (sigma = -0.05) and 0.002 s (-0.02). Now the run stays upright
    for the whole 40 s, heads for the goal, and its trace at dt = 1 ms matches one at dt = 0.1 ms to 1e-4 at
    the common times (measured 1.6e-5 and 4e-12: at -0.02 both take substeps of ~4e-5 s). It does not reach
    the goal in 40 s: the balance loop's slow pair has almost no damping so close to sigma = 0
    (-0.05 +- 0.81j at sigma = -0.05; README, "Stability in sigma")."""
    fine = _sim("parallel-parking", sigma, dt=1e-4, record_every=100)
    coarse = _sim("parallel-parking", sigma)
    assert coarse.substeps > 1
    for sim in (coarse, fine):
        sim.run_until(40.0)
        assert sim.status == "ok", sim.message()
    a, b = coarse.trace().data, fine.trace().data
    assert a.shape == b.shape == (4001, N_COLS)
    assert np.array_equal(a[:, 0], b[:, 0]) or np.allclose(a[:, 0], b[:, 0], rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(a[:, 1:9], b[:, 1:9], rtol=0.0, atol=1e-4)
    assert math.hypot(a[-1, 1], a[-1, 2]) < 1.0 < 2.0  # from 2 m away
    assert np.max(np.abs(a[:, 5])) < 0.1


def test_too_stiff_is_refused_with_a_dt_and_a_sigma_that_work() -> None:
    with pytest.raises(StiffLoopError) as err:
        _sim("parallel-parking", -0.005)
    msg = str(err.value)
    assert "dt = 0.001 s" in msg and "substeps" in msg and str(MAX_SUBSTEPS) in msg
    m = re.search(r"use dt <= ([0-9.e+-]+) s, or sigma <= ([0-9.e+-]+) with these gains", msg)
    assert m, msg
    dt_ok, sigma_ok = float(m.group(1)), float(m.group(2))
    assert _sim("parallel-parking", -0.005, dt=dt_ok, duration=1.0).substeps <= MAX_SUBSTEPS
    with pytest.raises(ValueError, match="substeps each"):  # the substeps count in a run's work (smr_viz.limits)
        _sim("parallel-parking", -0.005, dt=dt_ok)
    assert _sim("parallel-parking", sigma_ok).substeps <= MAX_SUBSTEPS
    assert sigma_ok < -0.005
    # a stiff yaw loop (a small, wide-wheeled robot's c4 / J with k_b = 50): no sigma helps, only dt
    sc = load_scenario("parallel-parking")
    robot = sc.robot.replace(r=1.0, l=0.05)
    with pytest.raises(StiffLoopError, match=r"use dt <= [0-9.e+-]+ s$"):
        Simulator(robot, sc.gains.replace(k_b=50.0), SimConfig(dt=0.01))


def test_a_refused_change_leaves_the_simulator_as_it_was() -> None:
    sim = _sim("parallel-parking", -0.01)  # 195 substeps per 1 ms step
    sim.step(10)
    before = (sim.gains, sim.config, sim.params, sim.state.tobytes(), sim.t)
    with pytest.raises(StiffLoopError):
        sim.set_gains(sim.gains.replace(sigma=-0.001))
    with pytest.raises(StiffLoopError):
        sim.set_config(sim.config.replace(dt=2e-3))  # would take effect at the reset: refused now
    with pytest.raises(StiffLoopError):
        sim.set_robot(sim.robot.replace(l=0.05, r=1.0))
    assert (sim.gains, sim.config, sim.params, sim.state.tobytes(), sim.t) == before
    sim.step(10)
    assert sim.status == "ok"


def test_a_new_dt_takes_its_substeps_at_the_reset() -> None:
    sim = _sim("parallel-parking", -0.05)
    assert sim.substeps == 8 and "8 RK4 substeps" in sim.substep_note and "3.63e+03 /s" in sim.substep_note
    sim.set_config(sim.config.replace(dt=1e-4))  # applies at the next reset, so the substeps stay those of 1 ms
    assert sim.dt == 1e-3 and sim.substeps == 8
    sim.reset()
    assert sim.dt == 1e-4 and sim.substeps == 1 and sim.substep_note == ""


def test_batch_with_substeps_is_bit_identical_to_one_robot_at_a_time() -> None:
    for controller in ("full", "balance"):
        sc = load_scenario("switching-saturated")  # |u| <= 5 N m: some of these robots fall
        sc = sc.replace(gains=sc.gains.replace(sigma=-0.05), config=sc.config.replace(controller=controller))
        p = sc.simulator().params
        assert p.substeps == 8
        rng = np.random.default_rng(7)
        X0 = np.tile(sc.initial.to_array(), (70, 1))
        X0[:, 4] = rng.uniform(-1.5, 1.5, 70)
        X0[:, 7] = rng.uniform(-8.0, 8.0, 70)
        X = X0.copy()
        status = np.full(70, -1, dtype=np.int64)
        records = new_records(70)
        run_batch(X, p, 1e-3, 300, status, records)
        assert {STATUS_OK, STATUS_FALLEN} <= set(status.tolist())  # lanes that stop mid-block, and go on
        for i in range(70):
            x = X0[i].copy()
            acc = new_records(2)
            st_i, _done, _rows = run_steps(x, p, 1e-3, 0, 300, 0, np.empty((1, N_COLS)), acc)
            assert st_i == status[i] and np.array_equal(x, X[i])
            fold_state(acc[0], x, p)
            assert np.array_equal(acc[0], records[i])
            assert acc[0, M_STEPS] == 8 * _done  # every substep is in the summary


# ---- the gains over their slider ranges: halving the step changes a stable run by < STEP_TOL -------------
def _slider(name: str) -> st.SearchStrategy[float]:
    spec = field_spec(Gains, name)
    return st.floats(spec.ui_min, spec.ui_max)


# h rho <= 0.5 makes RK4's error per step on the fastest mode 4e-4 of its amplitude (0.60677 against
# e^-0.5 = 0.60653); halving the step removes 15/16 of that. So a run and the same run at half the step
# agree to about 4e-4 relative to the state's size, which is the tolerance. Measured over 1000 random
# gains of the slider box with a stable loop at the goal: at most 8.5e-5 (REACH = 1 gave 9.1e-4).
STEP_TOL = 4e-4
START = State(psi=0.5, x=-1.0, y=0.5)  # away from the log's cut (psi = +-pi) and from s_x = 0
HORIZON = 0.5  # s


def _halved(robot: RobotParams, gains: Gains, config: SimConfig, goal: Posture):
    p = kernel_params(robot, gains, config, goal)
    return p._replace(substeps=2 * p.substeps)


@pytest.mark.filterwarnings("ignore:divide by zero encountered in det:RuntimeWarning")  # sigma scan at k_c = 0
@settings(max_examples=60, deadline=None)
@given(
    frac=st.floats(0.0, 1.0),
    kappa=_slider("kappa"),
    k_d=_slider("k_d"),
    k_c=_slider("k_c"),
    k_b=_slider("k_b"),
    k_F=_slider("k_F"),
)
def test_halving_the_step_changes_a_stable_run_by_less_than_the_rule_allows(
    frac: float, kappa: float, k_d: float, k_c: float, k_b: float, k_F: float
) -> None:
    """Gains anywhere in their GUI slider ranges (sigma in the slider range and inside the interval where the
    upright is stable for the other gains; the whole loop stable at the goal): the trace at dt = 1 ms and the
    same run with every integration step halved (2n substeps of dt / 2n) agree to STEP_TOL x (1 + |x|) at
    every 1 ms sample over 0.5 s. Unstable loops, and runs that fall or lean beyond 0.5 rad, are left out:
    they amplify any integrator's error exponentially, whatever the step."""
    gains = Gains(kappa=kappa, k_d=k_d, k_c=k_c, k_b=k_b, k_F=k_F)
    interval = stable_sigma_interval(RobotParams(), gains)
    assume(interval is not None)
    assert interval is not None
    spec = field_spec(Gains, "sigma")
    lo, hi = max(interval[0], spec.ui_min), min(interval[1], spec.ui_max)
    assume(lo < hi)
    gains = gains.replace(sigma=lo + frac * (hi - lo))
    config = SimConfig(duration=HORIZON)
    try:
        a = Simulator(gains=gains, config=config, initial=START, record_every=1)
    except StiffLoopError:
        assume(False)
        raise
    ev = np.linalg.eigvals(closed_loop_jacobian(a.params))
    assume(ev.real.max() <= 1e-6 * np.abs(ev).max())
    b = Simulator(gains=gains, config=config, initial=START, record_every=1, make_params=_halved)
    a.run_until(HORIZON)
    b.run_until(HORIZON)
    A, B = a.trace().data, b.trace().data
    # a run that falls (some gains at the sliders' ends tip the body over within 0.1 s although the loop is
    # stable at the goal) amplifies any integrator's error like an unstable loop: left out too
    assume(a.status == "ok" and float(np.max(np.abs(A[:, 5]))) < 0.5)
    assert b.status == "ok" and A.shape == B.shape
    event("substeps" if a.substeps > 1 else "one step per dt")
    np.testing.assert_array_less(np.abs(A[:, 1:9] - B[:, 1:9]), STEP_TOL * (1.0 + np.abs(B[:, 1:9])))


def test_the_rule_resolves_the_saturation_aware_layers_clamped_regime():
    """With the layer, kernel_params gives the rule the clamped regime's rate (MotionBudget.fastest_rate), which
    the Jacobian at the goal does not see (the clamp is inactive there); a setup too stiff in that regime is
    refused with a message that names it. Plain clipping keeps the rule at the goal."""
    from smr_viz.control.budget import motion_budget
    from smr_viz.control.stiffness import with_substeps

    robot = RobotParams(m_w=0.151, m_b=35.34, J_w2=0.01413, J_b2=0.05504, ell=0.1728, r=0.1123, g=15.71)
    gains = Gains(sigma=-0.9352, kappa=13.93, k_d=5.316, k_c=37.13, k_b=44.88, k_F=228.9)
    aware = kernel_params(robot, gains, SimConfig(u_max=67.5, saturation="aware"))
    clip = kernel_params(robot, gains, SimConfig(u_max=67.5, saturation="clip"))
    held = motion_budget(robot, gains, 67.5).fastest_rate
    assert aware.fastest_rate == held > 10 * fastest_rate(aware) and clip.fastest_rate == fastest_rate(clip)
    assert aware.substeps == math.ceil(1e-3 * held / SUBSTEP_REACH) > clip.substeps
    assert "clamped regime" in Simulator(robot, gains, SimConfig(u_max=67.5, saturation="aware")).substep_note
    with pytest.raises(StiffLoopError, match="its fastest mode in the saturation-aware layer's clamped regime is"):
        with_substeps(aware, 1e-3, 1e3 * held)
    paper = kernel_params(RobotParams(), Gains(), SimConfig(u_max=5.0, saturation="aware"))
    assert paper.substeps == 1  # the paper's robot: its clamped regime (206 /s) needs no substep at 1 ms
