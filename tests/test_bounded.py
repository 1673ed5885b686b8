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
from smr_viz.kernels.control import closed_loop_rhs, control, input_parts
from smr_viz.kernels.posture import posture_terms
from smr_viz.kernels.record import KernelParams
from smr_viz.model import Posture, State, kernel_params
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


# ---- where the layer holds: the goal loop, the yaw cap, the stiff clamped regime, the predicate ----------


def _scenario_aware(name: str, duration: float, **gains: float):
    sc = load_scenario(name)
    return sc.replace(gains=sc.gains.replace(**gains), config=sc.config.replace(saturation="aware", duration=duration))


def _as_before(robot, gains, config, goal) -> KernelParams:
    """The layer as it was: governor factor 1 at the goal, yaw cap from the centrifugal term alone."""
    p = kernel_params(robot, gains, config, goal)
    return p._replace(ref_gain=1.0, omega_max=math.sqrt(B.YAW_CENTRIFUGAL_SHARE * robot.g / robot.ell))


def test_reference_gain_is_one_at_the_paper_point_so_its_runs_are_unchanged():
    robot, gains = RobotParams(), Gains()
    assert B.reference_gain(robot, gains) == 1.0
    b = B.motion_budget(robot, gains, U_MAX)
    assert b.ref_gain == 1.0
    assert b.omega_max == math.sqrt(B.YAW_CENTRIFUGAL_SHARE * robot.g / robot.ell)  # the yaw cap does not bind
    assert b.goal_rate == pytest.approx(B.goal_decay(robot, gains, "cl", 1.0)) and b.goal_rate > B.GOAL_RATE_SHARE


@pytest.mark.parametrize(
    "changes", [{"sigma": -0.12}, {"sigma": -0.05}, {"k_c": 5.0}, {"k_c": 40.0}, {"k_d": 2.0}, {"k_d": 0.2}]
)
def test_reference_gain_is_the_largest_that_settles_at_the_goal(changes):
    robot, gains = RobotParams(), Gains(**changes)
    c = B.reference_gain(robot, gains)
    assert 0.0 < c < 1.0
    assert B.goal_decay(robot, gains, "cl", c) >= B.GOAL_RATE_SHARE * c
    assert B.goal_decay(robot, gains, "cl", 1.001 * c) < B.GOAL_RATE_SHARE * 1.001 * c
    # the LQR baseline has its own loop
    assert B.reference_gain(robot, gains, "lqr") == B.reference_gain(robot, Gains(), "lqr")


@pytest.mark.parametrize("changes", [{}, {"sigma": -0.12}, {"k_d": 2.0}])
@pytest.mark.parametrize("balance", ["cl", "lqr"])
def test_goal_loop_is_the_jacobian_of_the_compiled_layer_at_the_goal(changes, balance):
    """goal_loop (closed form) equals a finite-difference Jacobian of the compiled closed loop at the goal."""
    robot, gains = RobotParams(), Gains(**changes)
    p = kernel_params(robot, gains, SimConfig(u_max=U_MAX, saturation="aware", balance=balance), Posture())
    idx = (0, 4, 6, 7)  # x_e, theta, varphi_dot, theta_dot
    J = np.zeros((4, 4))
    h = 1e-7
    for j, k in enumerate(idx):
        xp, xm = np.zeros(8), np.zeros(8)
        xp[k], xm[k] = h, -h
        fp, fm = np.empty(8), np.empty(8)
        closed_loop_rhs(xp, p, fp)
        closed_loop_rhs(xm, p, fm)
        J[:, j] = (fp[list(idx)] - fm[list(idx)]) / (2 * h)
    M = B.goal_loop(robot, gains, balance, p.ref_gain)
    np.testing.assert_allclose(J, M, rtol=1e-5, atol=1e-5 * np.max(np.abs(M)))


@pytest.mark.parametrize("changes", [{"sigma": -0.12}, {"k_c": 5.0}, {"k_d": 2.0}])
def test_goal_loop_unstable_at_factor_one_circles_the_goal_and_reference_gain_arrives(changes):
    """One slider moved from the paper's values: at governor factor 1 the goal is an unstable focus of the
    layer (the robot swings through it for good, out to 0.3-1.2 m); with ref_gain it arrives, within the bound."""
    robot = RobotParams()
    assert B.goal_decay(robot, Gains(**changes), "cl", 1.0) < 0.0
    sc = _scenario_aware("switching-saturated", 120.0, **changes)
    before = sc.simulator(record_every=100, make_params=_as_before)
    before.run_until(120.0)
    tr = before.trace()
    dist = np.hypot(tr["x"] - sc.goal.x, tr["y"] - sc.goal.y)
    late = dist[tr["t"] >= 60.0]
    assert before.status == "ok" and np.max(late) > 0.3 and np.mean(late > 0.05) > 0.5  # through the goal and back
    after = sc.simulator(record_every=1)
    after.run_until(120.0)
    tr = after.trace()
    assert after.status == "ok"
    x = after.state
    assert math.hypot(x[0] - sc.goal.x, x[1] - sc.goal.y) < 0.01 and _wrapped(x[2] - sc.goal.psi) < 0.01
    assert np.max(np.abs(tr["u1"])) <= U_MAX and np.max(np.abs(tr["u2"])) <= U_MAX


def _substeps_at_the_goal_only(robot, gains, config, goal) -> KernelParams:
    """kernel_params with the substep rule of the closed loop's Jacobian at the goal alone (no clamped regime)."""
    from smr_viz.control.stiffness import with_substeps

    return with_substeps(kernel_params(robot, gains, config, goal), config.dt)


def test_the_clamped_regime_is_the_stiff_one_for_a_light_wheel_and_the_simulator_substeps_for_it():
    """fastest_rate covers the clamped regime: for light wheels under a heavy body its (theta, theta_dot) block is
    ~40x stiffer than the loop. The substep rule from the Jacobian at the goal does not see it (the clamp is
    inactive there): at 1 ms RK4 then chatters in that regime and the wheel runs away. With the layer the simulator
    also resolves the clamped regime (kernel_params passes MotionBudget.fastest_rate to the rule) and arrives."""
    robot = RobotParams(m_w=0.151, m_b=35.34, J_w2=0.01413, J_b2=0.05504, ell=0.1728, r=0.1123, g=15.71)
    gains = Gains(sigma=-0.9352, kappa=13.93, k_d=5.316, k_c=37.13, k_b=44.88, k_F=228.9)
    A = B._loop(robot, gains, "cl")[0]
    loop = float(np.max(np.abs(np.linalg.eigvals(A))))
    held = float(np.max(np.abs(np.linalg.eigvals(A[np.ix_((0, 2), (0, 2))]))))
    b = B.motion_budget(robot, gains, 67.5)
    assert b.fastest_rate == held > 30 * loop
    config = SimConfig(u_max=67.5, saturation="aware", dt=1e-3, duration=20.0)
    out = {}
    for name, make in (("goal only", _substeps_at_the_goal_only), ("simulator", kernel_params)):
        sim = Simulator(
            robot=robot,
            gains=gains,
            config=config,
            initial=State(x=-0.964, y=4.644, psi=2.221, theta=-0.0846),
            record_every=1000,
            make_params=make,
        )
        sim.run_until(20.0)
        out[name] = (sim.substeps, sim.state)
    n_goal, n_sim = out["goal only"][0], out["simulator"][0]
    assert 1e-3 / n_goal * held > 2.8 and 1e-3 / n_sim * held <= 0.5  # beyond RK4's limit / resolved
    assert abs(out["goal only"][1][6]) > 20.0  # the wheel runs away: an artefact of the step
    x = out["simulator"][1]
    assert abs(x[6]) < 5.0 and abs(x[4]) < 0.1


def test_fastest_rate_covers_the_yaw_rate_loop_of_a_narrow_robot():
    """k_b c4 / J: 2 r^2 / l^2 in c4 makes the yaw-rate loop of eq. 28 stiff for a narrow robot with large
    wheels (17600 /s here); at one RK4 step of 1 ms its input chatters at the bound while the robot stands at the
    goal; with the simulator's substeps (which see this rate) it does not."""
    robot, gains = RobotParams(l=0.0546, r=0.737), Gains(k_b=48.3)
    b = B.motion_budget(robot, gains, 20.0)
    assert b.fastest_rate == gains.k_b * robot.c4 / robot.J > 10_000.0
    A = B._loop(robot, gains, "cl")[0]
    balance = max(np.max(np.abs(np.linalg.eigvals(A))), np.max(np.abs(np.linalg.eigvals(A[np.ix_((0, 2), (0, 2))]))))
    assert b.fastest_rate > 10 * balance  # far beyond the balance loop's rates

    def one_step(robot, gains, config, goal) -> KernelParams:
        return kernel_params(robot, gains, config, goal)._replace(substeps=1)

    at_bound = {}
    for name, make in (("one RK4 step", one_step), ("simulator", kernel_params)):
        sim = Simulator(
            robot=robot,
            gains=gains,
            config=SimConfig(u_max=20.0, saturation="aware", dt=1e-3, duration=10.0),
            initial=State(psi=math.pi - 0.01),
            record_every=1,
            make_params=make,
        )
        sim.run_until(10.0)
        tr = sim.trace()
        assert sim.status == "ok"
        at_bound[name] = float(np.mean(np.abs(tr["u2"][tr["t"] >= 9.0]) >= 20.0))
        if name == "simulator":
            assert 1e-3 / sim.substeps * b.fastest_rate <= 0.5
    assert at_bound["one RK4 step"] > 0.2 and at_bound["simulator"] == 0.0


def test_yaw_cap_is_the_rate_the_bound_spins_up_in_the_time_to_cruise():
    robot = RobotParams(J_w3=0.6516, J_b3=3.4725, ell=0.0246, l=0.46)  # a short robot with a heavy yaw inertia
    gains = Gains()
    for u_max in (1.0, 3.0, 10.0):
        b = B.motion_budget(robot, gains, u_max)
        spin = B.MOTION_SHARE * u_max / robot.J * b.v_max / b.accel_max
        assert b.omega_max == pytest.approx(min(math.sqrt(B.YAW_CENTRIFUGAL_SHARE * robot.g / robot.ell), spin))
    assert B.motion_budget(robot, gains, 1.0).omega_max < math.sqrt(B.YAW_CENTRIFUGAL_SHARE * robot.g / robot.ell)
    assert B.motion_budget(robot, gains, None).omega_max == math.sqrt(B.YAW_CENTRIFUGAL_SHARE * robot.g / robot.ell)


def test_yaw_cap_keeps_a_short_robot_with_a_heavy_yaw_inertia_from_spinning_at_the_goal():
    """ell = 2.5 cm gives sqrt(g / 4 ell) = 13 rad/s; at 3 N m the heading law near the goal then keeps the
    yaw input at the bound and the robot wanders up to 1.6 m around the goal. Capped (0.61 rad/s) it arrives."""
    robot = RobotParams(
        m_w=0.6872,
        m_b=28.0381,
        J_w2=0.0108,
        J_w3=0.6516,
        J_b2=0.61,
        J_b3=3.4725,
        l=0.4604,
        ell=0.0246,
        r=0.0991,
        g=17.5267,
    )
    config = SimConfig(u_max=3.0, saturation="aware", duration=300.0)
    start = State(x=-4.69, y=2.51, psi=0.585, theta=0.074)
    centrifugal = math.sqrt(B.YAW_CENTRIFUGAL_SHARE * robot.g / robot.ell)
    out = {}
    for name, make in (("before", _as_before), ("after", kernel_params)):
        sim = Simulator(robot=robot, gains=Gains(sigma=-0.1055), config=config, initial=start, make_params=make)
        sim.run_until(config.duration)
        tr = sim.trace()
        assert sim.status == "ok" and sim.params.ref_gain == 1.0
        assert np.max(np.abs(tr["u2"])) <= 3.0
        out[name] = (sim.params.omega_max, np.hypot(tr["x"], tr["y"])[tr["t"] >= 100.0], sim.state)
    assert out["before"][0] == centrifugal and out["after"][0] < 0.05 * centrifugal
    assert np.max(out["before"][1]) > 0.5
    x = out["after"][2]
    assert np.max(out["after"][1]) < 0.05 and math.hypot(x[0], x[1]) < 0.01 and _wrapped(x[2]) < 0.05


def test_holdable_tilt_is_where_the_holding_torque_reaches_the_bound():
    from smr_viz.analysis import holding_torque

    for robot in (RobotParams(), RobotParams(m_b=80.0, ell=1.2, r=0.05), RobotParams(m_w=0.2, J_w2=0.01, g=3.0)):
        hg = robot.h * robot.g
        for share in (0.01, 0.2, 0.7, 0.999):
            th = B.holdable_tilt(robot, share * hg)
            assert 0.0 < th < math.pi / 2
            assert holding_torque(robot, th) == pytest.approx(share * hg, rel=1e-12)
        assert B.holdable_tilt(robot, hg) == B.holdable_tilt(robot, None) == math.pi / 2


@pytest.mark.parametrize(("share", "reached"), [(0.99, False), (1.05, True)])
def test_a_start_tilt_beyond_holdable_tilt_falls_whatever_the_law(share, reached):
    """attitude-tilted (theta0 = 0.2 rad) at u_max just below / above the holding torque u*(0.2 rad)."""
    from smr_viz.analysis import holding_torque

    sc = load_scenario("attitude-tilted")
    u_max = share * holding_torque(sc.robot, sc.initial.theta)
    assert (B.holdable_tilt(sc.robot, u_max) > sc.initial.theta) == reached
    for mode in ("aware", "clip") if not reached else ("aware",):
        sim = sc.replace(config=sc.config.replace(u_max=u_max, saturation=mode)).simulator(record_every=1000)
        sim.run_until(sc.config.duration)
        if reached:
            assert sim.status == "ok" and sim.converged()
        else:
            assert sim.status == "fallen"


def test_layer_validity_reasons():
    robot = RobotParams()
    ok = B.layer_validity(robot, Gains(), U_MAX)
    assert ok.ok and ok.reason == "" and 10.0 < ok.time_to_goal < 30.0
    cases = {
        "no stable balance loop": Gains(k_d=0.0),
        "barely damped balance loop": Gains(sigma=-0.76),
        "too slow": Gains(sigma=-0.02),
    }
    for reason, gains in cases.items():
        v = B.layer_validity(robot, gains, U_MAX)
        assert not v.ok and v.reason.startswith(reason + ":"), v
        assert "\n" not in v.reason
    slow = B.layer_validity(robot, Gains(), 0.05)  # a tiny bound: the cruise speed is the limit
    assert not slow.ok and "set by the cruise speed" in slow.reason and slow.time_to_goal > B.SETTLE_LIMIT
    assert B.layer_validity(robot, Gains(sigma=-0.76), U_MAX).time_to_goal < B.SETTLE_LIMIT  # damping, not time


def test_time_to_goal_estimates_the_paper_point():
    """The switching case at 5 N m settles in 14.7 s from 6.4 m; the estimate is within 25 %."""
    sc = load_scenario("switching-saturated")
    b = B.motion_budget(sc.robot, sc.gains, U_MAX)
    d = math.hypot(sc.initial.x - sc.goal.x, sc.initial.y - sc.goal.y)
    assert b.time_to_goal(d) == pytest.approx(14.7, rel=0.25)
    accel, cruise, approach = b.trip_phases(d)
    assert accel == pytest.approx(b.v_max / b.accel_max) and cruise > 0.0 and approach > 0.0


def test_coverage_note_says_where_the_layer_holds_and_was_measured():
    """'' at the paper's point; one sentence naming why otherwise: the predicate's reasons, a start lean beyond
    holdable_tilt, and a setup outside the region the coverage bench measured (a slider's range, no bound,
    another balance law)."""
    robot, gains = RobotParams(), Gains()
    assert B.coverage_note(robot, gains, U_MAX) == ""
    assert B.coverage_note(robot, gains, U_MAX, "cl", 0.1, 7.0) == ""  # the edge of the measured starts
    not_expected = "The saturation-aware layer is not expected to reach the goal here: "
    cases = {
        (robot, Gains(k_d=0.0), U_MAX, "cl", 0.0): not_expected + "no stable balance loop",
        (robot, Gains(sigma=-0.76), U_MAX, "cl", 0.0): not_expected + "barely damped balance loop",
        (robot, gains, 0.05, "cl", 0.0): not_expected + "too slow",
        (robot, gains, U_MAX, "cl", 0.25): "The saturation-aware layer cannot reach the goal from here: the start "
        "lean 0.25 rad is more than u_max = 5 N m can hold (0.2",
        (robot, Gains(kappa=40.0), U_MAX, "cl", 0.0): "The saturation-aware layer was not measured for this setup: "
        "kappa = 40 is outside 0.5 to 20, the range it was measured over",
        (RobotParams(l=3.0), gains, U_MAX, "cl", 0.0): "The saturation-aware layer was not measured for this setup: "
        "l = 3 m is outside 0.05 to 2 m",
        (robot, gains, 400.0, "cl", 0.0): "was not measured for this setup: u_max = 400 N m is outside 0.5 to 300 N m",
        (robot, gains, None, "cl", 0.0): "was not measured for this setup: it was measured with the inputs bounded",
        (robot, gains, U_MAX, "lqr", 0.0): "was not measured for this setup: it was measured with the balance law 'cl'",
        (robot, gains, U_MAX, "cl", 0.15): "was not measured for this setup: the start lean is 0.15 rad; it was "
        "measured from leans up to 0.1 rad",
        (robot, gains, U_MAX, "cl", 0.0, 9.0): "the start is 9 m from the goal; it was measured from starts within 7 m",
        (robot, gains, U_MAX, "cl", 0.0, 1.0, False): "the start is moving; it was measured from starts at rest",
    }
    for args, start in cases.items():
        note = B.coverage_note(*args)
        assert start in note and "\n" not in note and note.endswith("."), (args, note)
    # every bound of the measured region is a slider's (the bench draws from the same FieldSpecs)
    C = _coverage()
    assert (B.measured_ranges()["u_max"].ui_min, B.measured_ranges()["u_max"].ui_max) == C.U_MAX_RANGE
    for name, (lo, hi) in C.GAIN_RANGES.items():
        assert (lo, hi) == (B.measured_ranges()[name].ui_min, B.measured_ranges()[name].ui_max)


def test_simulator_layer_note_only_with_the_layer():
    sc = load_scenario("switching-saturated")
    tilted = State(theta=0.3)
    for saturation, controller, initial, noted in (
        ("aware", "full", sc.initial, False),
        ("aware", "full", tilted, True),
        ("clip", "full", tilted, False),
        ("aware", "balance", tilted, False),  # the layer runs only with the full controller
    ):
        cfg = sc.config.replace(saturation=saturation, controller=controller)
        sim = sc.replace(config=cfg, initial=initial).simulator()
        assert bool(sim.layer_note) == noted, (saturation, controller, sim.layer_note)


@pytest.mark.slow  # minutes: a seeded search of the app's whole range; run with bench/ (-m slow)
def test_the_coverage_bench_runs_the_simulator():
    """bench/aware_coverage.run_point's figures are the simulator's (the same kernel parameters, substeps and
    metrics record): final state, peaks and the reach band's last exit."""
    C = _coverage()
    pts = [pt for pt in C.iter_points(3, "paper")][:1] + _coverage_sample(C, 1, True, 300_000)
    for pt in pts:
        row = C.run_point(pt, max_duration=30.0)
        for mode, out in row.outcomes.items():
            p = C.params_for(pt, mode, out.duration)
            sim = Simulator(
                robot=pt.robot,
                gains=pt.gains,
                config=SimConfig(u_max=pt.u_max, saturation=mode, dt=C.DT, duration=out.duration),
                initial=State(*pt.start),
                record_every=1000,
                settle_band=(C.REACH_POSITION, C.REACH_HEADING),
            )
            assert sim.params == p
            sim.run_until(out.duration)
            m = sim.metrics()
            assert (m.peak_u1, m.peak_u2, m.peak_theta) == (out.peak_u1, out.peak_u2, out.peak_theta)
            assert out.steps * out.dt == pytest.approx(m.t_end)
            assert (out.result == "reached") == (sim.status == "ok" and m.settling_time is not None)


# ---- coverage: a seeded sample of the space the app reaches (bench/aware_coverage.py, small) ------------


def _coverage():
    import importlib
    import sys
    from pathlib import Path

    bench = str(Path(__file__).resolve().parents[1] / "bench")
    if bench not in sys.path:
        sys.path.insert(0, bench)
    return importlib.import_module("aware_coverage")


def _coverage_sample(C, n_points: int, tilt_holdable: bool, max_steps: int):
    """The first n_points of the seeded sample (space "all", seed 7) with the predicate's ok, the given tilt
    class and a run of at most max_steps RK4 steps."""
    chosen = []
    for pt in C.iter_points(7, "all"):
        if pt.sigma_interval is None or not B.layer_validity(pt.robot, pt.gains, pt.u_max).ok:
            continue
        if (B.holdable_tilt(pt.robot, pt.u_max) > abs(pt.start[4])) != tilt_holdable:
            continue
        b = B.motion_budget(pt.robot, pt.gains, pt.u_max)
        duration = C.fair_duration(b, math.hypot(pt.start[0], pt.start[1]), 1840.0)
        try:
            substeps = C.params_for(pt, "aware", duration).substeps
        except ValueError:  # too stiff for the simulator at 1 ms
            continue
        if duration / C.DT * substeps <= max_steps:
            chosen.append(pt)
        if len(chosen) == n_points:
            break
    return chosen


@pytest.mark.slow  # minutes: a seeded search of the app's whole range; run with bench/ (-m slow)
def test_coverage_sample_inside_the_validity_region_reaches_the_goal_within_the_bound():
    """Random robots, gains, sigma in the stable interval, kappa, u_max in [0.5, 300] N m and starts within
    7 m (tilt up to 0.1 rad, holdable): every run with the layer reaches the goal (0.05 m, 0.05 rad) with
    |u1|, |u2| <= u_max at every step; the paper's controller clipped falls in most of them."""
    C = _coverage()
    rows = C.run_points(_coverage_sample(C, 10, True, 300_000), threads=2)
    for row in rows:
        aware = row.outcomes["aware"]
        assert aware.result == "reached", (row.point, aware)
        assert aware.within_bound and aware.peak_u1 <= row.point.u_max and aware.peak_u2 <= row.point.u_max
    assert sum(row.outcomes["clip"].result == "fell" for row in rows) >= 6


@pytest.mark.slow  # minutes: a seeded search of the app's whole range; run with bench/ (-m slow)
def test_coverage_sample_with_a_start_tilt_beyond_holdable_tilt_falls():
    C = _coverage()
    rows = C.run_points(_coverage_sample(C, 3, False, 2_000_000), threads=2, modes=("aware",))
    assert all(row.outcomes["aware"].result == "fell" for row in rows)
