"""The controlled-Lagrangian balance law (sec. 3, eqs. 10-19) does what the paper claims.

All runs use controller="balance" (u1 = u_s = k_c u_c + k_d u_d of eq. 19, u2 = 0) and start with
psi_dot = 0, so the yaw stays at rest and the (varphi, theta) subsystem of eqs. 8-9 is exact.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
import sympy as sp

from smr_viz import analysis, dynamics
from smr_viz.kernels.balance import cl_input, dissipation_input
from smr_viz.kernels.control import closed_loop_rhs
from smr_viz.kernels.dynamics import energies
from smr_viz.model import State, kernel_params
from smr_viz.params import Gains, RobotParams, SimConfig, sigma_interval_eq17
from smr_viz.scenarios import load_scenario
from smr_viz.simulator import Simulator

ROBOT = RobotParams()
CL_ONLY = Gains(k_c=1.0, k_d=0.0)  # u1 = u_c alone (Fig. 2, Table 2)
PAPER = Gains()  # k_c = 10, k_d = 0.8, sigma = -0.2 (sec. 5.2)


def _run(gains: Gains, initial: State, duration: float = 10.0, dt: float = 1e-3) -> Simulator:
    sim = Simulator(ROBOT, gains, SimConfig(dt=dt, duration=duration, controller="balance"), initial, record_every=1)
    sim.run_until(duration)
    return sim


def _rho(theta: np.ndarray | float, sigma: float) -> np.ndarray | float:
    """rho = -(1 + h r cos th / a) / sigma (after eq. 14)."""
    return -(1.0 + ROBOT.h * ROBOT.r * np.cos(theta) / ROBOT.a) / sigma


def _momentum(tr_theta: np.ndarray, tr_phid: np.ndarray, tr_thd: np.ndarray, sigma: float) -> np.ndarray:
    """J_phi = a varphi_dot + (a rho + h r cos th) theta_dot (proof of Proposition 1)."""
    a, h, r = ROBOT.a, ROBOT.h, ROBOT.r
    return a * tr_phid + (a * _rho(tr_theta, sigma) + h * r * np.cos(tr_theta)) * tr_thd


INITIALS = [
    State(theta=1.0),
    State(theta=1.0, varphi_dot=0.5, theta_dot=0.3),
    State(theta=0.5, varphi_dot=-2.0, theta_dot=1.0),
]


@pytest.mark.parametrize("initial", INITIALS, ids=["fig2", "moving", "fast"])
def test_shaped_energy_and_momentum_are_conserved_without_dissipation(initial: State) -> None:
    """k_c = 1, k_d = 0: E_c (eq. 16) and J_phi are constants of the closed loop.

    Measured over 10 s at dt = 1 ms: max |E_c - E_c(0)| / E_c(0) = 1.8e-13, 3.5e-13, 6.3e-14 and
    max |J_phi - J_phi(0)| = 1.3e-12, 2.4e-12, 5.0e-13 kg m^2/s for the three initial states.
    """
    sim = _run(CL_ONLY, initial)
    assert sim.status == "ok"
    tr = sim.trace()
    Ec = tr["E_c"]
    assert np.all(tr["psi_dot"] == 0.0) and np.all(tr["u2"] == 0.0)
    assert np.max(np.abs(tr["u1"])) > 10.0  # the controller works hard (Fig. 3: ~29 N m at theta0 = 1)
    assert np.max(np.abs(Ec - Ec[0])) / abs(Ec[0]) < 2e-12
    J = _momentum(tr["theta"], tr["varphi_dot"], tr["theta_dot"], CL_ONLY.sigma)
    assert np.max(np.abs(J - J[0])) < 2e-11
    # ... while the physical energy T + V is not conserved: the input does work
    assert np.ptp(tr["E"]) > 1.0


@pytest.mark.parametrize("k_d", [0.05, 0.8, 3.0])
def test_shaped_energy_does_not_increase_with_dissipation(k_d: float) -> None:
    """k_c = 1, k_d > 0: E_c is non-increasing along the closed loop (docs/paper-notes.md item 7).

    This does not make the upright attractive: E_c is a saddle at the upright (a maximum in
    (theta, theta_dot), eq. 16's Hessian; a minimum along J_phi), so draining it lets the oscillation
    grow slowly (see test_cl_with_dissipation_and_k_c_1_is_unstable); with k_d = 0.05 the body falls
    after 7.7 s. E_c decreases all the same until then.
    """
    sim = _run(CL_ONLY.replace(k_d=k_d), State(theta=0.8, varphi_dot=1.0, theta_dot=-0.5))
    Ec = sim.trace()["E_c"]
    assert len(Ec) > 5000
    steps = np.diff(Ec)
    assert np.max(steps) <= 1e-12 * abs(Ec[0]), f"E_c increased by {np.max(steps):.3g} J in one step"
    assert Ec[-1] < Ec[0] - 1e-3  # and it really dissipates


@pytest.fixture(scope="module")
def shaped_energy_gradient() -> Callable[..., Any]:
    """d E_c / d(theta, varphi_dot, theta_dot) from eq. 10 (T_c with M_c) + V, by sympy; a function of (z, sigma)."""
    th, phid, thd, sigma = sp.symbols("theta varphi_d theta_d sigma", real=True)
    a, b, h, r, g = ROBOT.a, ROBOT.b, ROBOT.h, ROBOT.r, ROBOT.g
    rho = -(1 + h * r * sp.cos(th) / a) / sigma
    Mc = sp.Matrix(
        [
            [a, h * r * sp.cos(th) + a * rho],
            [h * r * sp.cos(th) + a * rho, b + (sigma + 1) * a * rho**2 + 2 * rho * h * r * sp.cos(th)],
        ]
    )
    qd = sp.Matrix([phid, thd])
    Ec = (qd.T * Mc * qd)[0, 0] / 2 + h * g * sp.cos(th)
    return sp.lambdify(((th, phid, thd), sigma), sp.Matrix([Ec]).jacobian([th, phid, thd]), "numpy")


def test_shaped_energy_rate_is_minus_k_d_times_u_d_squared(shaped_energy_gradient: Callable[..., Any]) -> None:
    """dE_c/dt = -k_d u_d^2 <= 0 with u_d of eq. 18 as printed (the sign slip before eq. 18, docs/paper-notes.md item 7).

    The rate is the exact (symbolic) gradient of E_c contracted with the compiled closed-loop RHS.
    """
    rng = np.random.default_rng(3)
    for _ in range(40):
        gains = Gains(sigma=-rng.uniform(0.05, 3.0), k_c=1.0, k_d=rng.uniform(0.0, 5.0))
        p = kernel_params(ROBOT, gains, SimConfig(controller="balance"))
        x = np.array([0.0, 0.0, 0.0, 0.0, rng.uniform(-1.2, 1.2), 0.0, rng.uniform(-3, 3), rng.uniform(-3, 3)])
        f = np.empty(8)
        closed_loop_rhs(x, p, f)
        grad = np.array(shaped_energy_gradient((x[4], x[6], x[7]), gains.sigma), dtype=float).ravel()
        z_dot = np.array([f[4], f[6], f[7]])
        rate = float(grad @ z_dot)
        u_d = dissipation_input(x[4], x[6], x[7], p)
        assert rate == pytest.approx(-gains.k_d * u_d * u_d, abs=1e-11 * float(np.abs(grad) @ np.abs(z_dot)))


def test_cl_input_satisfies_the_matching_condition_eq12() -> None:
    """u_c of eq. 15 equals -a rho' th_dot^2 - a rho th_ddot (eq. 12), with th_ddot of the closed loop.

    Independently of eq. 15, th_ddot also satisfies the controlled EL equation eq. 14.
    """
    a, b, h, r, g = ROBOT.a, ROBOT.b, ROBOT.h, ROBOT.r, ROBOT.g
    sim = _run(CL_ONLY, State(theta=1.0, varphi_dot=0.5, theta_dot=0.3), duration=3.0)
    rng = np.random.default_rng(11)
    random_states = [
        np.array([0, 0, 0, 0, rng.uniform(-1.3, 1.3), 0, rng.uniform(-3, 3), rng.uniform(-3, 3)]) for _ in range(30)
    ]
    states = [*sim.trace().data[::25, 1:9], *random_states]
    for sigma in (CL_ONLY.sigma, -1.0, -3.0):
        p = kernel_params(ROBOT, CL_ONLY.replace(sigma=sigma), SimConfig(controller="balance"))
        for x in states:
            th, thd = x[4], x[7]
            f = np.empty(8)
            u1, _u2 = closed_loop_rhs(x, p, f)
            assert u1 == cl_input(th, thd, p)
            th_dd = f[7]
            rho = -(1.0 + h * r * math.cos(th) / a) / sigma
            drho = h * r * math.sin(th) / (sigma * a)
            assert u1 == pytest.approx(-a * drho * thd**2 - a * rho * th_dd, rel=1e-9, abs=1e-9)
            c, s = math.cos(th), math.sin(th)
            eq14 = (b + sigma * a * rho**2 - h * h * r * r * c * c / a) * th_dd
            eq14 += (h * h * r * r * s * c / a + sigma * a * rho * drho) * thd**2 - h * g * s
            assert eq14 == pytest.approx(0.0, abs=1e-9 * (1.0 + abs(h * g * s) + abs(b * th_dd)))


def test_eq17_interval_for_the_paper_robot() -> None:
    lo, hi = sigma_interval_eq17(ROBOT)
    assert hi == 0.0
    assert lo == pytest.approx(-3.568, abs=5e-4)
    a, b, h, r = ROBOT.a, ROBOT.b, ROBOT.h, ROBOT.r
    # at the edge the theta_dot entry of the Hessian of E_c (proof of Prop. 1) vanishes
    assert b - h * h * r * r / a + a / lo * (1.0 + h * r / a) ** 2 == pytest.approx(0.0, abs=1e-12)


def test_free_oscillation_of_fig2_is_bounded() -> None:
    """theta0 = 1, sigma = -0.2, u1 = u_c: an undamped oscillation with |theta| <= theta0."""
    sim = load_scenario("free-oscillation").simulator()
    sim.run_until(10.0)
    tr = sim.trace()
    assert sim.status == "ok"
    assert np.max(np.abs(tr["theta"])) <= 1.0 + 1e-6
    assert np.min(tr["theta"]) < -0.99  # it swings through to the other side
    # the same with sigma = -1 (inside eq. 17 also for |theta| up to 1)
    sim2 = _run(CL_ONLY.replace(sigma=-1.0), State(theta=1.0))
    assert sim2.status == "ok" and np.max(np.abs(sim2.trace()["theta"])) <= 1.0 + 1e-6


def test_free_oscillation_falls_for_sigma_outside_eq17() -> None:
    sim = _run(CL_ONLY.replace(sigma=-4.0), State(theta=1.0))
    assert sim.status == "fallen"
    sim = _run(CL_ONLY.replace(sigma=-4.0), State(theta=0.05))
    assert sim.status == "fallen"


# ---- linear stability in sigma (finite-difference Jacobian of the compiled closed loop) ----------------------------
SUB = [4, 6, 7]  # (theta, varphi_dot, theta_dot); varphi is cyclic, x, y, psi and psi_dot stay at rest


def _jacobian(gains: Gains) -> np.ndarray:
    p = kernel_params(ROBOT, gains, SimConfig(controller="balance"))
    h = 1e-6
    J = np.empty((3, 3))
    fp, fm = np.empty(8), np.empty(8)
    for j, k in enumerate(SUB):
        e = np.zeros(8)
        e[k] = h
        closed_loop_rhs(e, p, fp)
        closed_loop_rhs(-e, p, fm)
        J[:, j] = (fp[SUB] - fm[SUB]) / (2 * h)
    return J


def _eig(gains: Gains) -> np.ndarray:
    ev = np.linalg.eigvals(_jacobian(gains))
    return ev[np.argsort(-ev.real)]


LO17 = sigma_interval_eq17(ROBOT)[0]


@pytest.mark.parametrize("sigma", [-0.01, -0.2, -1.0, -3.0, 0.99 * LO17])
def test_cl_alone_oscillates_inside_eq17(sigma: float) -> None:
    """k_c = 1, k_d = 0 inside eq. 17: eigenvalues 0 and +-i omega (a centre: bounded, undamped)."""
    ev = _eig(CL_ONLY.replace(sigma=sigma))
    scale = np.max(np.abs(ev))
    assert np.max(np.abs(ev.real)) < 1e-6 * scale
    assert np.sort(np.abs(ev.imag))[-1] > 0.1  # a genuine oscillation (0.35 rad/s at sigma = -0.01)


@pytest.mark.parametrize("sigma", [1.01 * LO17, 1.2 * LO17, -10.0])
def test_cl_alone_is_unstable_outside_eq17(sigma: float) -> None:
    ev = _eig(CL_ONLY.replace(sigma=sigma))
    assert ev[0].real > 1.0 and abs(ev[0].imag) < 1e-9 * abs(ev[0])


def test_paper_gains_eigenvalues_at_sigma_minus_0_2() -> None:
    """k_c = 10, k_d = 0.8, sigma = -0.2: eigenvalues about -171, -1.21 +- 1.36j (docs/paper-notes.md "Stability in sigma")."""
    ev = _eig(PAPER)
    assert ev[2].real == pytest.approx(-171.16, abs=0.05) and abs(ev[2].imag) < 1e-9
    assert ev[0].real == pytest.approx(-1.2109, abs=1e-3)
    assert abs(ev[0].imag) == pytest.approx(1.3645, abs=1e-3)
    assert ev[0] == pytest.approx(np.conj(ev[1]))


@pytest.mark.parametrize(
    ("sigma", "stable"), [(-0.01, True), (-0.5, True), (-0.76, True), (-0.775, False), (-2.0, False)]
)
def test_paper_gains_are_asymptotically_stable_only_for_small_sigma(sigma: float, stable: bool) -> None:
    """With u_s = 10 u_c + 0.8 u_d the upright is asymptotically stable only for -0.767 < sigma < 0."""
    ev = _eig(PAPER.replace(sigma=sigma))
    assert (np.max(ev.real) < 0.0) == stable, ev
    if stable:
        assert np.max(ev.real) < -1e-3  # clearly, not marginally


@pytest.mark.parametrize(("sigma", "growth"), [(-0.2, 2.0e-3), (-1.0, 2.414), (-3.0, 0.2623)])
def test_cl_with_dissipation_and_k_c_1_is_unstable(sigma: float, growth: float) -> None:
    """u_c + 0.8 u_d (k_c = 1) is not asymptotically stable (docs/paper-notes.md "Stability in sigma"): worse, the oscillation grows.

    Measured: a complex pair with real part +2.0e-3, +2.41, +0.262 1/s at sigma = -0.2, -1, -3. (Flipping
    the sign of u_d negates the whole spectrum, so it gives a positive real root instead.)
    """
    ev = _eig(CL_ONLY.replace(sigma=sigma, k_d=0.8))
    assert ev[0].real == pytest.approx(growth, rel=2e-3)
    assert abs(ev[0].imag) > 1.0


def test_paper_gains_simulation_settles_upright() -> None:
    """The asymptotic stability shows in the nonlinear closed loop: from theta0 = 0.3 the body and the wheels come to rest."""
    sim = _run(PAPER, State(theta=0.3), duration=15.0)
    x = sim.state
    assert sim.status == "ok"
    assert abs(x[4]) < 1e-3 and abs(x[6]) < 1e-3 and abs(x[7]) < 1e-3


def test_analysis_module_agrees_with_the_kernel_jacobian() -> None:
    """The closed-form linearization (smr_viz.control.linear) against the finite-difference Jacobian."""
    from smr_viz.control.linear import balance_linearization

    for gains in (PAPER, CL_ONLY, PAPER.replace(sigma=-0.5), CL_ONLY.replace(sigma=-2.0, k_d=0.3)):
        np.testing.assert_allclose(balance_linearization(ROBOT, gains), _jacobian(gains), rtol=1e-6, atol=1e-5)
    interval = analysis.stable_sigma_interval(ROBOT, PAPER)
    assert interval is not None
    lo, hi = interval
    assert lo == pytest.approx(-0.767, abs=1e-3) and hi == pytest.approx(0.0, abs=0.011)
    for sigma in (lo * 0.99, lo * 0.5):
        assert np.max(_eig(PAPER.replace(sigma=sigma)).real) < 0.0
    assert np.max(_eig(PAPER.replace(sigma=lo * 1.01)).real) > 0.0
    assert analysis.stable_sigma_interval(ROBOT, CL_ONLY) is None  # marginal, never asymptotically stable


def test_shaped_energy_of_dynamics_matches_eq10_form() -> None:
    """E_c of eq. 16 (dynamics.shaped_energy) equals T_c of eq. 10 + V (the kernel) at random states."""
    rng = np.random.default_rng(5)
    for _ in range(30):
        sigma = -rng.uniform(0.05, 3)
        x = np.concatenate([np.zeros(4), [rng.uniform(-1.5, 1.5)], rng.uniform(-3, 3, 3)])
        _E, Ec = energies(x, kernel_params(ROBOT, Gains(sigma=sigma), SimConfig()))
        assert Ec == pytest.approx(dynamics.shaped_energy(x, ROBOT, sigma), rel=1e-12, abs=1e-12)
