"""The posture controller: the SE(2) logarithmic kinematic law (eqs. 21-26) and its backstepping terms (eqs. 27-28).

The kinematic law is re-implemented here from the paper with smr_viz.se2 (vectorised over many poses)
and integrated with RK4 on the unicycle kinematics of eq. 20; the compiled kernel's terms are checked
against it and against finite differences.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from smr_viz import se2
from smr_viz.kernels.posture import backstepping_input, posture_terms
from smr_viz.kernels.record import KernelParams
from smr_viz.model import Posture, State, kernel_params
from smr_viz.params import Gains, RobotParams, SimConfig
from smr_viz.simulator import Simulator

ROBOT = RobotParams()
K_F = Gains().k_F


def _psi_tilde(sx: np.ndarray, sy: np.ndarray) -> np.ndarray:
    """psi~ = -arctan(s_y / s_x) (eq. 22), principal value; s_x = 0 is taken as +0; psi~ = 0 at s = 0 (docs/paper-notes.md)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        raw = -np.arctan(sy / np.where(sx == 0.0, 0.0, sx))  # np.where turns -0 into +0
    return np.where((sx == 0.0) & (sy == 0.0), 0.0, raw)


def kinematic_law(P: np.ndarray, kappa: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """xi of eq. 22 at postures P (..., 3): (psi_dot, forward speed r varphi_dot, F of eq. 23)."""
    eta = se2.log(P)
    psi, sx, sy = eta[..., 0], eta[..., 1], eta[..., 2]
    pt = _psi_tilde(sx, sy)
    F = psi * psi / kappa + sx * sx + sy * sy + (K_F + 1.0) * pt * pt
    return -(psi + kappa * pt), -sx, F


def _unicycle(P: np.ndarray, kappa: np.ndarray | float) -> np.ndarray:
    """P_dot = B vartheta (eq. 27, docs/paper-notes.md item 10) driven by the kinematic law."""
    w, v, _F = kinematic_law(P, kappa)
    return np.stack([w, v * np.cos(P[..., 0]), v * np.sin(P[..., 0])], axis=-1)


def integrate_kinematics(P0: np.ndarray, kappa: np.ndarray, duration: float, dt: float) -> np.ndarray:
    """RK4 on the kinematic closed loop for a batch of poses; returns (steps + 1, n, 3)."""
    P = np.array(P0, dtype=float)
    out = [P]
    for _ in range(round(duration / dt)):
        k1 = _unicycle(P, kappa)
        k2 = _unicycle(P + 0.5 * dt * k1, kappa)
        k3 = _unicycle(P + 0.5 * dt * k2, kappa)
        k4 = _unicycle(P + dt * k3, kappa)
        P = P + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        out.append(P)
    return np.array(out)


PAPER_POSES = {"parallel-parking": (0.0, 0.0, 2.0), "switching": (2.5, -5.0, 4.0), "attitude": (math.pi, 0.0, 0.0)}
OTHER_POSES = {"a": (-2.0, 3.0, 1.0), "b": (1.0, -1.0, -3.0)}
KAPPAS = (2.5, 5.0, 10.0)
KIN_DT = 2e-3
KIN_T = 8.0


@pytest.fixture(scope="module")
def kinematic_runs() -> tuple[list[tuple[str, float]], np.ndarray]:
    poses = {**PAPER_POSES, **OTHER_POSES}
    labels = [(name, kappa) for name in poses for kappa in KAPPAS]
    P0 = np.array([poses[name] for name, _ in labels])
    kappa = np.array([k for _, k in labels])
    return labels, integrate_kinematics(P0, kappa, KIN_T, KIN_DT)


def _settling_time(traj: np.ndarray, tol: float) -> float:
    """The time after which |p| < tol and |psi| < tol for good."""
    ok = (np.hypot(traj[:, 1], traj[:, 2]) < tol) & (np.abs(se2.wrap_angle(traj[:, 0])) < tol)
    bad = np.flatnonzero(~ok)
    if len(bad) == 0:
        return 0.0
    return math.inf if bad[-1] == len(ok) - 1 else float(bad[-1] + 1) * KIN_DT


def test_kinematic_law_converges_from_the_paper_poses(
    kinematic_runs: tuple[list[tuple[str, float]], np.ndarray],
) -> None:
    """kappa = 5 (sec. 5.2): the kinematic law alone parks from each of the paper's poses in 4-5.5 s.

    Measured settling times to 0.05 m / 0.05 rad: 5.50 s (parallel parking), 5.44 s (switching),
    4.14 s (attitude); to 0.02 m / 0.02 rad: 6.43, 6.36, 5.06 s (the attitude case is psi = pi e^-t).
    """
    labels, traj = kinematic_runs
    times = {name: _settling_time(traj[:, i], 0.05) for i, (name, kappa) in enumerate(labels) if kappa == 5.0}
    assert times["parallel-parking"] == pytest.approx(5.50, abs=0.02)
    assert times["switching"] == pytest.approx(5.44, abs=0.02)
    assert times["attitude"] == pytest.approx(math.log(math.pi / 0.05), abs=0.01)  # pure rotation psi = pi e^-t
    for name in PAPER_POSES:
        assert 4.0 <= times[name] <= 5.6, (name, times[name])
        assert _settling_time(traj[:, labels.index((name, 5.0))], 0.02) < 6.5
    # all poses, kappa in {5, 10}: at the origin by the end
    for i, (name, kappa) in enumerate(labels):
        if kappa >= 5.0:
            assert _settling_time(traj[:, i], 0.02) < 7.0, (name, kappa)


def test_lyapunov_function_decreases_along_the_kinematic_law(
    kinematic_runs: tuple[list[tuple[str, float]], np.ndarray],
) -> None:
    """F of eq. 23 is non-increasing along every run with kappa > 2 (here 2.5, 5, 10; k_F = 100)."""
    labels, traj = kinematic_runs
    kappa = np.array([k for _, k in labels])
    _w, _v, F = kinematic_law(traj, kappa)
    steps = np.diff(F, axis=0)
    assert np.all(steps <= 1e-9 * F[0]), [labels[i] for i in np.flatnonzero(np.any(steps > 1e-9 * F[0], axis=0))]
    # and it goes to 0: after 8 s below 2.4 % of F(0) for kappa = 2.5 (slow), below 1e-6 for kappa >= 5
    assert np.all(F[-1] < 0.05 * F[0])
    assert np.all(F[-1][kappa >= 5.0] < 1e-5 * F[0][kappa >= 5.0])


def test_attitude_correction_is_a_pure_rotation() -> None:
    """The pure rotation from psi = pi: psi_dot = -psi (psi~ = 0 on the axis), independent of kappa."""
    traj = integrate_kinematics(np.array([[math.pi, 0.0, 0.0]]), np.array([5.0]), 1.0, 2e-3)
    np.testing.assert_allclose(traj[:, 0, 0], math.pi * np.exp(-np.arange(501) * 2e-3), rtol=1e-9)
    np.testing.assert_array_equal(traj[:, 0, 1:], 0.0)


# ---- the kernel's terms --------------------------------------------------------------------------------------------
def _random_states(rng: np.random.Generator, n: int, goal: Posture, min_s: float = 0.05) -> list[np.ndarray]:
    """States whose goal-frame error is away from s = 0 and from the switching surface s_x = 0."""
    states = []
    while len(states) < n:
        x = np.concatenate(
            [rng.uniform(-4, 4, 2), rng.uniform(-3.0, 3.0, 1), [0.0], rng.uniform(-0.5, 0.5, 1), rng.uniform(-3, 3, 3)]
        )
        e = se2.log(se2.compose(se2.inverse([goal.psi, goal.x, goal.y]), [x[2], x[0], x[1]]))
        if math.hypot(e[1], e[2]) > min_s and abs(e[1]) > 1e-2 and abs(abs(e[0]) - math.pi) > 1e-2:
            states.append(x)
    return states


def _params(goal: Posture, eps: float | None = None) -> KernelParams:
    p = kernel_params(ROBOT, Gains(), SimConfig(), goal)
    return p if eps is None else p._replace(posture_eps=eps)


GOALS = [Posture(), Posture(psi=0.7, x=1.5, y=-2.0), Posture(psi=-2.8, x=-3.0, y=0.5)]


@pytest.mark.parametrize("goal", GOALS, ids=["origin", "goal1", "goal2"])
def test_kernel_xi_bar_is_the_kinematic_law(goal: Posture) -> None:
    """xi_bar = -[s_x / r, psi + kappa psi~] (eq. 28 with docs/paper-notes.md item 11) of the goal-frame error g_d^-1 g."""
    rng = np.random.default_rng(1)
    gd = np.array([goal.psi, goal.x, goal.y])
    for eps in (0.0, None):
        p = _params(goal, eps)
        e2 = p.posture_eps**2
        for x in _random_states(rng, 50, goal):
            xb1, xb2, *_rest, F_k = posture_terms(x, p)
            Pe = se2.compose(se2.inverse(gd), [x[2], x[0], x[1]])
            w, v, F_ref = kinematic_law(Pe, Gains().kappa)
            eta = se2.log(Pe)
            ss = eta[1] ** 2 + eta[2] ** 2
            guard = e2 / (ss + e2)  # relative size of the guard's change of psi~ (0 for eps = 0)
            assert xb1 * ROBOT.r == pytest.approx(float(v), abs=1e-10)
            assert xb2 == pytest.approx(float(w), abs=1e-9 + 2.0 * Gains().kappa * guard)
            if eps == 0.0:
                assert F_k == pytest.approx(float(F_ref), rel=1e-10)


def _motion(x: np.ndarray) -> np.ndarray:
    """The direction of motion of the posture part of the state: P_dot = B vartheta (eq. 27)."""
    d = np.zeros(8)
    d[0] = ROBOT.r * x[6] * math.cos(x[2])
    d[1] = ROBOT.r * x[6] * math.sin(x[2])
    d[2] = x[5]
    return d


@pytest.mark.parametrize("eps", [0.0, None, 0.5], ids=["unguarded", "default-guard", "wide-guard"])
@pytest.mark.parametrize("goal", GOALS, ids=["origin", "goal1", "goal2"])
def test_kernel_xi_bar_dot_and_gradient_terms_are_derivatives(goal: Posture, eps: float | None) -> None:
    """xi_bar_dot = d xi_bar / dt along the motion, and [g1, g2] = (dF/dP) B (eqs. 23, 27, 28), by central differences."""
    rng = np.random.default_rng(2)
    p = _params(goal, eps)
    h = 1e-6
    for x in _random_states(rng, 40, goal):
        xb1, xb2, xb1_dot, xb2_dot, g1, g2, _F = posture_terms(x, p)
        d = _motion(x)
        plus, minus = posture_terms(x + h * d, p), posture_terms(x - h * d, p)
        assert xb1_dot == pytest.approx((plus[0] - minus[0]) / (2 * h), rel=1e-6, abs=1e-6)
        assert xb2_dot == pytest.approx((plus[1] - minus[1]) / (2 * h), rel=1e-6, abs=1e-6)
        grad = np.empty(3)  # dF / d(psi, x, y) in world coordinates
        for j, k in enumerate((2, 0, 1)):
            e = np.zeros(8)
            e[k] = h
            grad[j] = (posture_terms(x + e, p)[6] - posture_terms(x - e, p)[6]) / (2 * h)
        B = np.array([[0.0, 1.0], [ROBOT.r * math.cos(x[2]), 0.0], [ROBOT.r * math.sin(x[2]), 0.0]])
        g_ref = grad @ B
        scale = 1.0 + float(np.max(np.abs(g_ref)))
        assert g1 == pytest.approx(g_ref[0], abs=1e-6 * scale)
        assert g2 == pytest.approx(g_ref[1], abs=1e-6 * scale)
        # backstepping (eq. 28): u_b = A^-1 (xi_bar_dot - g^T - k_b (vartheta - xi_bar)), A^-1 = diag(c3, c4)
        ub1, ub2 = backstepping_input(x, p)
        k_b = Gains().k_b
        assert ub1 == pytest.approx(ROBOT.c3 * (xb1_dot - g1 - k_b * (x[6] - xb1)), rel=1e-12, abs=1e-12)
        assert ub2 == pytest.approx(ROBOT.c4 * (xb2_dot - g2 - k_b * (x[5] - xb2)), rel=1e-12, abs=1e-12)


def test_guard_keeps_the_terms_finite_near_the_goal() -> None:
    """The law is singular at s = 0 (grad psi~ ~ 1/|s|); the guard keeps every term bounded there.

    Measured over |p| in 1e-15..0.1, psi in [-3, 3], rates in [-3, 3]: max |xi_bar_dot| 297, max |g| 3156,
    max |u_b| 1876 with the default guard eps = 0.01 m; without it |g1| ~ 3e11 at |p| ~ 1e-9.
    """
    rng = np.random.default_rng(0)
    guarded, unguarded = _params(Posture()), _params(Posture(), eps=0.0)
    worst = np.zeros(7)
    worst_ub = 0.0
    blowup = 0.0
    for k in range(16):
        for _ in range(100):
            d, a = 10.0 ** (-k) * rng.uniform(0.1, 1.0), rng.uniform(-math.pi, math.pi)
            x = np.array([d * math.cos(a), d * math.sin(a), rng.uniform(-3, 3), 0.0, 0.0, *rng.uniform(-3, 3, 3)])
            terms = np.array(posture_terms(x, guarded))
            ub = np.array(backstepping_input(x, guarded))
            assert np.all(np.isfinite(terms)) and np.all(np.isfinite(ub))
            worst = np.maximum(worst, np.abs(terms))
            worst_ub = max(worst_ub, float(np.max(np.abs(ub))))
            if k >= 9:
                blowup = max(blowup, abs(posture_terms(x, unguarded)[4]))
    assert np.max(worst[2:4]) < 1e3 and np.max(worst[4:6]) < 1e4 and worst_ub < 5e3, (worst, worst_ub)
    assert blowup > 1e8  # the guard is what keeps them bounded
    # exactly at the goal position (s = 0) and on the switching surface s_x = 0
    for psi in (0.0, 1.0, -2.0, math.pi):
        for xy in ((0.0, 0.0), (0.0, 1.0), (0.0, -1.0)):
            x = np.array([*xy, psi, 0.0, 0.0, 0.5, -0.5, 0.0])
            pe = np.array([psi, *xy])
            if xy != (0.0, 0.0):  # p = exp([psi, 0, s_y]): on (up to rounding) the switching surface s_x = 0
                pe = se2.exp([psi, 0.0, xy[1]])
                x[0], x[1] = pe[1], pe[2]
            for p in (guarded, unguarded):
                assert np.all(np.isfinite(posture_terms(x, p))) and np.all(np.isfinite(backstepping_input(x, p)))
    # at s = 0 the law is pure rotation: xi_bar = [0, -psi], F = psi^2 / kappa
    x = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    xb1, xb2, _xb1d, _xb2d, _g1, g2, F_k = posture_terms(x, guarded)
    assert (xb1, xb2) == (0.0, -1.0)
    assert F_k == pytest.approx(1.0 / Gains().kappa) and g2 == pytest.approx(2.0 / Gains().kappa)


# ---- goal handling: left invariance ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "P0e", [(0.0, 0.0, 2.0), (2.5, -5.0, 4.0), (3.0, 0.0, 0.0)], ids=["parking", "switching", "attitude"]
)
def test_goal_is_handled_by_left_invariance(P0e: tuple[float, float, float]) -> None:
    """Driving from g_d g0 to the goal g_d is the same run as driving from g0 to the identity, seen from g_d.

    (Attitude uses psi0 = 3.0, not pi: psi = +-pi is a switching surface where rounding picks the turning direction.)
    Measured: postures agree to 1e-12, the other states and inputs to 3e-10.
    """
    goal = np.array([0.7, 1.5, -2.0])
    P0w = se2.compose(goal, np.array(P0e))
    config = SimConfig(duration=20.0)
    origin = Simulator(ROBOT, Gains(), config, State(psi=P0e[0], x=P0e[1], y=P0e[2], theta=0.1), Posture())
    moved = Simulator(
        ROBOT,
        Gains(),
        config,
        State(psi=P0w[0], x=P0w[1], y=P0w[2], theta=0.1),
        Posture(psi=goal[0], x=goal[1], y=goal[2]),
    )
    origin.run_until(20.0)
    moved.run_until(20.0)
    assert origin.status == moved.status == "ok"
    assert origin.converged() and moved.converged()
    ta, tb = origin.trace(), moved.trace()
    seen = se2.compose(se2.inverse(goal), np.stack([tb["psi"], tb["x"], tb["y"]], axis=-1))
    np.testing.assert_allclose(seen[:, 1:], np.stack([ta["x"], ta["y"]], axis=-1), rtol=0, atol=1e-9)
    np.testing.assert_allclose(se2.wrap_angle(seen[:, 0] - ta["psi"]), 0.0, atol=1e-9)
    for name in ("varphi", "theta", "psi_dot", "varphi_dot", "theta_dot", "u1", "u2", "E", "E_c"):
        np.testing.assert_allclose(tb[name], ta[name], rtol=1e-9, atol=1e-8, err_msg=name)
