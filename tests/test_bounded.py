"""The saturation-aware motion layer (smr_viz.kernels.bounded) and its budget (smr_viz.control.budget)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from smr_viz.control import budget as B
from smr_viz.kernels.balance import balance_input
from smr_viz.kernels.bounded import governed_reference, motion_input
from smr_viz.kernels.control import control, input_parts
from smr_viz.kernels.posture import posture_terms
from smr_viz.kernels.record import KernelParams
from smr_viz.model import Posture, kernel_params
from smr_viz.params import Gains, RobotParams, SimConfig
from smr_viz.scenarios import load_scenario
from smr_viz.simulator import Simulator

U_MAX = 5.0


def _wrapped(a: float) -> float:
    return abs(math.remainder(a, 2.0 * math.pi))


def mis_sized(scale_v: float = 1.0, scale_e: float = 1.0):
    """kernel_params with the layer's caps v_max and e_max scaled: a deliberately mis-sized layer, for the
    tests that the budget matters."""

    def make(robot, gains, config, goal) -> KernelParams:
        p = kernel_params(robot, gains, config, goal)
        return p._replace(v_max=p.v_max * scale_v, e_max=p.e_max * scale_e)

    return make


def _run(
    name: str,
    saturation: str,
    u_max: float | str | None = "keep",
    record_every: int = 10,
    scale_v: float = 1.0,
    scale_e: float = 1.0,
):
    sc = load_scenario(name)
    cfg = sc.config.replace(saturation=saturation)
    if u_max != "keep":
        cfg = cfg.replace(u_max=u_max)
    sim = sc.replace(config=cfg).simulator(record_every=record_every, make_params=mis_sized(scale_v, scale_e))
    sim.run_until(cfg.duration)
    return sc, sim


def test_switching_saturated_reaches_goal_within_bound_at_every_step():
    sc, sim = _run("switching-saturated", "aware", record_every=1)
    assert sc.config.u_max == U_MAX
    assert sim.status == "ok", sim.message()
    tr = sim.trace()
    assert len(tr) == round(sc.config.duration / sc.config.dt) + 1  # every step recorded
    assert np.max(np.abs(tr["u1"])) <= U_MAX
    assert np.max(np.abs(tr["u2"])) <= U_MAX
    assert np.max(np.abs(tr["theta"])) < math.pi / 2
    x = sim.state
    assert math.hypot(x[0] - sc.goal.x, x[1] - sc.goal.y) < 0.05
    assert _wrapped(x[2] - sc.goal.psi) < 0.05
    # the bound is actually used: this is a saturated run, not a lucky unsaturated one
    assert np.max(np.abs(tr["u1"])) == pytest.approx(U_MAX)


def test_switching_saturated_with_plain_clipping_falls():
    _sc, sim = _run("switching-saturated", "clip")
    assert sim.status == "fallen"
    assert sim.t < 2.0


@pytest.mark.parametrize("name", ["parallel-parking", "switching", "attitude", "attitude-tilted"])
def test_unbounded_scenarios_still_converge_with_the_layer(name):
    sc, sim = _run(name, "aware")
    assert sc.config.u_max is None
    assert sim.status == "ok", sim.message()
    x = sim.state
    assert math.hypot(x[0] - sc.goal.x, x[1] - sc.goal.y) < 0.02
    assert _wrapped(x[2] - sc.goal.psi) < 0.02


@pytest.mark.parametrize("u_max", [5.0, 3.0])
def test_budget_is_the_boundary_the_runs_show(u_max):
    """beta = 0.8 reaches the goal; the same layer with e_max 1.5x the budget (beta = 1.2 > 1) falls."""
    _sc, sim = _run("switching-saturated", "aware", u_max=u_max)
    assert sim.status == "ok"
    _sc, sim = _run("switching-saturated", "aware", u_max=u_max, scale_e=1.5)
    assert sim.status == "fallen"


def test_the_error_clamp_carries_the_budget_not_the_speed_cap():
    """v_max 3x the budget still arrives (the clamp bounds every jump); without the clamp the reversal falls."""
    _sc, sim = _run("switching-saturated", "aware", scale_v=3.0)
    assert sim.status == "ok"
    _sc, sim = _run("switching-saturated", "aware", scale_e=math.inf)
    assert sim.status == "fallen"


@pytest.mark.parametrize(("scale_e", "status"), [(1.0, "ok"), (math.inf, "fallen")])
def test_goal_moved_behind_a_driving_robot(scale_e, status):
    """A goal dragged behind the robot while it drives at 0.8 m/s reverses the reference: the clamp absorbs it.

    The run is the same up to the goal change; then the clamp stays (1.0) or is removed (inf).
    """
    sc = load_scenario("switching-saturated")
    scale = {"e": 1.0}

    def make_scaled(robot, gains, config, goal) -> KernelParams:
        p = kernel_params(robot, gains, config, goal)
        return p._replace(e_max=p.e_max * scale["e"])

    sim = sc.replace(config=sc.config.replace(saturation="aware")).simulator(make_params=make_scaled)
    sim.run_until(7.0)
    assert abs(sc.robot.r * sim.state[6]) > 0.7
    scale["e"] = scale_e  # from the goal change on
    sim.set_goal(Posture(psi=0.0, x=-10.0, y=8.0))
    sim.run_until(60.0)
    assert sim.status == status
    if status == "ok":
        x = sim.state
        assert math.hypot(x[0] + 10.0, x[1] - 8.0) < 0.05


def test_clamped_regime_accelerates_at_the_budgeted_rate():
    """A far goal ahead: while the error is clamped the robot accelerates at accel_max, within the torque share."""
    robot = RobotParams()
    budget = B.motion_budget(robot, Gains(), U_MAX)
    # a long clamped phase: the speed cap far above what 3 s of acceleration reach
    sim = Simulator(
        config=SimConfig(u_max=U_MAX, saturation="aware", duration=4.0),
        goal=Posture(x=50.0),
        make_params=mis_sized(scale_v=3.0),
    )
    sim.run_until(3.0)
    tr = sim.trace()
    v = robot.r * tr["varphi_dot"]
    t = tr["t"]
    phase = (t >= 2.0) & (t <= 3.0)
    accel = np.polyfit(t[phase], v[phase], 1)[0]
    assert accel == pytest.approx(budget.accel_max, rel=0.06)
    assert np.max(np.abs(tr["u1"][t >= 1.0])) <= B.MOTION_SHARE * U_MAX
    assert np.max(np.abs(tr["theta"])) <= B.LEAN_BUDGET


def test_motion_budget_numbers_and_scaling():
    robot, gains = RobotParams(), Gains()
    b5 = B.motion_budget(robot, gains, 5.0)
    assert b5.stable
    # slow-mode torque and lean per m/s of reference step (linearized loop, eqs. 15, 18, 19, 31)
    assert b5.torque_per_speed == pytest.approx(4.80, rel=0.01)
    assert b5.lean_per_speed == pytest.approx(0.188, rel=0.01)
    assert b5.v_max == pytest.approx(B.MOTION_SHARE * 5.0 / b5.torque_per_speed)
    # the clamp: step and held-error torque and lean, per rad/s (the per-speed values are per m/s)
    r = robot.r
    assert b5.held_torque_per_speed * r == pytest.approx(1.40, rel=0.01)
    assert b5.held_lean_per_speed * r == pytest.approx(0.0596, rel=0.01)
    assert b5.e_max == pytest.approx(
        min(
            B.MOTION_SHARE * 5.0 / (b5.torque_per_speed * r),
            B.MOTION_SHARE * 5.0 / (b5.held_torque_per_speed * r),
            B.LEAN_BUDGET / (b5.lean_per_speed * r),
            B.LEAN_BUDGET / (b5.held_lean_per_speed * r),
        )
    )
    # at constant acceleration the wheel torque is a * varphi_ddot (eq. 31 line 2 at theta_dot = 0, small lean)
    assert robot.a * b5.accel_max / r == pytest.approx(B.MOTION_SHARE * 5.0, rel=0.01)
    assert b5.omega_max == pytest.approx(math.sqrt(B.YAW_CENTRIFUGAL_SHARE * robot.g / robot.ell))
    # proportional to u_max while the torque budget binds, capped by the lean budget above
    assert B.motion_budget(robot, gains, 2.5).v_max == pytest.approx(0.5 * b5.v_max)
    unbounded = B.motion_budget(robot, gains, None)
    assert unbounded.v_max == pytest.approx(B.LEAN_BUDGET / b5.lean_per_speed)
    assert B.motion_budget(robot, gains, 1e6).v_max == pytest.approx(unbounded.v_max)


def test_motion_budget_without_a_stable_balance_loop_only_balances():
    b = B.motion_budget(RobotParams(), Gains(k_d=0.0), 5.0)
    assert not b.stable
    assert b.v_max == 0.0 and b.omega_max == 0.0 and b.e_max == 0.0
    cfg = SimConfig(u_max=5.0, saturation="aware")
    p = kernel_params(RobotParams(), Gains(k_d=0.0), cfg, Posture())
    x = np.array([-5.0, 4.0, 2.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    ref = governed_reference(x, p)
    assert ref[:5] == (0.0, 0.0, 0.0, 0.0, 0.0)


def test_motion_budget_refuses_bad_bound():
    with pytest.raises(ValueError, match="u_max"):
        B.motion_budget(RobotParams(), Gains(), -1.0)


def _packed(u_max: float | None = U_MAX) -> KernelParams:
    return kernel_params(RobotParams(), Gains(), SimConfig(u_max=u_max, saturation="aware"), Posture())


_states = st.tuples(
    st.floats(-8, 8),
    st.floats(-8, 8),
    st.floats(-math.pi, math.pi),
    st.floats(-0.3, 0.3),
    st.floats(-3, 3),
    st.floats(-5, 5),
    st.floats(-2, 2),
)


@settings(max_examples=200, deadline=None)
@given(_states)
def test_governed_reference_is_bounded_and_keeps_the_direction_of_eq_22(s):
    x_, y_, psi, th, psid, phid, thd = s
    p = _packed()
    x = np.array([x_, y_, psi, 0.0, th, psid, phid, thd])
    ref1, ref2, _r1d, _r2d, lam, _g2 = governed_reference(x, p)
    xb1, xb2, *_ = posture_terms(x, p)
    assert abs(p.r * ref1) < p.v_max
    assert abs(ref2) < p.omega_max
    assert 0.0 < lam <= 1.0
    assert ref1 == pytest.approx(lam * xb1, abs=1e-12) and ref2 == pytest.approx(lam * xb2, abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(_states)
def test_reference_rate_matches_finite_difference_along_the_motion(s):
    x_, y_, psi, th, psid, phid, thd = s
    p = _packed()
    x = np.array([x_, y_, psi, 0.0, th, psid, phid, thd])
    r = p.r
    # the posture moves by eq. 20 / eq. 27 with the current rates
    h = 1e-6

    def moved(sign: float) -> np.ndarray:
        y = x.copy()
        y[0] += sign * h * r * phid * math.cos(psi)
        y[1] += sign * h * r * phid * math.sin(psi)
        y[2] += sign * h * psid
        return y

    # the reference jumps on the switching surfaces psi = +-pi and s_x = 0 (sign of xi_bar_1)
    if abs(abs(psi) - math.pi) < 1e-3 or math.hypot(x_, y_) < 0.1:
        return
    if np.sign(posture_terms(moved(1.0), p)[0]) != np.sign(posture_terms(moved(-1.0), p)[0]):
        return
    ref_p = governed_reference(moved(1.0), p)
    ref_m = governed_reference(moved(-1.0), p)
    ref = governed_reference(x, p)
    for k in (0, 1):
        fd = (ref_p[k] - ref_m[k]) / (2 * h)
        assert ref[2 + k] == pytest.approx(fd, rel=1e-4, abs=1e-4)


@settings(max_examples=100, deadline=None)
@given(_states)
def test_input_parts_are_the_inputs_and_their_balance_part(s):
    """input_parts = (u1, u2) of control() and u_s of eq. 19; with the layer, u1 - u_s is the motion input u_m."""
    x_, y_, psi, th, psid, phid, thd = s
    x = np.array([x_, y_, psi, 0.0, th, psid, phid, thd])
    for u_max in (None, U_MAX):
        p = _packed(u_max)
        u1, u2, us = input_parts(x, p)
        assert (u1, u2) == control(x, p)
        assert us == balance_input(x, p)
        ref1 = governed_reference(x, p)[0]
        e = max(-p.e_max, min(p.e_max, x[6] - ref1))  # the clamped wheel-speed error
        um = motion_input(x, x[6] - e, p)
        if u_max is None:
            assert u1 == pytest.approx(us + um)
        else:
            assert u1 == pytest.approx(max(-u_max, min(u_max, us + um)))
    p = kernel_params(RobotParams(), Gains(), SimConfig(controller="none"))
    assert input_parts(x, p) == (0.0, 0.0, 0.0)


@settings(max_examples=100, deadline=None)
@given(_states, st.floats(-3, 3))
def test_motion_input_is_the_balance_law_in_the_moving_frame(s, ref1):
    """u_s(theta, varphi_dot - ref, theta_dot) - u_s(x), for the paper's law (eq. 19) and the LQR baseline."""
    x_, y_, psi, th, psid, phid, thd = s
    x = np.array([x_, y_, psi, 0.0, th, psid, phid, thd])
    shifted = x.copy()
    shifted[6] -= ref1
    robot, gains = RobotParams(), Gains()
    for law in ("cl", "lqr"):
        p = kernel_params(robot, gains, SimConfig(u_max=U_MAX, saturation="aware", balance=law), Posture())
        expected = balance_input(shifted, p) - balance_input(x, p)
        assert motion_input(x, ref1, p) == pytest.approx(expected, rel=1e-9, abs=1e-9)


def test_kernel_params_carry_the_budget_whenever_the_layer_can_run():
    robot, gains = RobotParams(), Gains()
    p = kernel_params(robot, gains, SimConfig(u_max=U_MAX, saturation="aware"))
    budget = B.motion_budget(robot, gains, U_MAX)
    assert (p.v_max, p.omega_max, p.e_max) == (budget.v_max, budget.omega_max, budget.e_max)
    lqr = kernel_params(robot, gains, SimConfig(u_max=U_MAX, saturation="aware", balance="lqr"))
    assert lqr.e_max == B.motion_budget(robot, gains, U_MAX, "lqr").e_max != p.e_max
    # where the layer cannot run (plain clipping, or no posture law) there is nothing to size
    for cfg in (SimConfig(u_max=U_MAX), SimConfig(u_max=U_MAX, saturation="aware", controller="balance")):
        q = kernel_params(robot, gains, cfg)
        assert (q.v_max, q.omega_max, q.e_max) == (0.0, 0.0, 0.0)
