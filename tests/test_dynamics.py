"""The reduced nonholonomic model (sec. 5, eqs. 29-31 as corrected in docs/paper-notes.md), built two ways, and its invariants.

The reference is a sympy derivation at test time from first principles: the kinetic energy of eq. 29
with the corrections of docs/paper-notes.md items 1-2 (p_b = p_w + ell R_b e3; both wheels' mass), the
constraint of eq. 5, and the Lagrange-d'Alembert principle projected on the constraint distribution.
It is compared with the numpy reference (smr_viz.dynamics) and with the compiled kernel
(smr_viz.forward_dynamics) at random states and random robots.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from smr_viz import dynamics
from smr_viz.kernels.control import closed_loop_rhs
from smr_viz.kernels.dynamics import energies, forward_dynamics
from smr_viz.model import Posture, State, kernel_params
from smr_viz.params import Gains, RobotParams, SimConfig
from smr_viz.simulator import Simulator

ROBOT_FIELDS = ("m_w", "m_b", "J_w2", "J_w3", "J_b2", "J_b3", "ell", "r", "g")


@dataclass(frozen=True)
class Derivation:
    """Lambdified reduced model: M_bar(q, params), bias(q, zeta, params) = C_bar zeta + dV_bar, B_bar, E."""

    mass: Any
    bias: Any
    input_map: Any
    energy: Any
    energy_grad: Any


def _derive() -> Derivation:
    x, y, psi, phi, th = sp.symbols("x y psi varphi theta", real=True)
    xd, yd, psid, phid, thd = sp.symbols("x_d y_d psi_d varphi_d theta_d", real=True)
    m_w, m_b, J_w2, J_w3, J_b2, J_b3, ell, r, g = sp.symbols(" ".join(ROBOT_FIELDS), positive=True)
    u1, u2 = sp.symbols("u1 u2", real=True)
    zdd = sp.Matrix(sp.symbols("psi_dd varphi_dd theta_dd", real=True))
    q = sp.Matrix([x, y, psi, phi, th])
    qd = sp.Matrix([xd, yd, psid, phid, thd])
    # sec. 5.1: wheel and body positions (p_b with e3, docs/paper-notes.md item 1), velocities by differentiation
    p_b = sp.Matrix([x + ell * sp.cos(psi) * sp.sin(th), y + ell * sp.sin(psi) * sp.sin(th), r + ell * sp.cos(th)])
    v_b = p_b.jacobian(q) * qd
    v_w = sp.Matrix([xd, yd, 0])
    # body-frame angular velocities (sec. 5.1) and inertias with J_1 = J_3 as the paper assumes
    w_b = sp.Matrix([-psid * sp.sin(th), thd, psid * sp.cos(th)])
    w_w = sp.Matrix([-psid * sp.sin(phi), phid, psid * sp.cos(phi)])
    J_b = sp.diag(J_b3, J_b2, J_b3)
    J_w = sp.diag(J_w3, J_w2, J_w3)
    # eq. 29 with both wheels' mass (docs/paper-notes.md item 2: m = 2 m_w + m_b)
    T = sp.Rational(1, 2) * (2 * m_w * v_w.dot(v_w) + m_b * v_b.dot(v_b) + w_w.dot(J_w * w_w) + w_b.dot(J_b * w_b))
    V = m_b * g * (r + ell * sp.cos(th))
    M = sp.hessian(T, qd)
    Mdot_qd = sum((M.diff(qk) * qdk for qk, qdk in zip(q, qd, strict=True)), sp.zeros(5, 5)) * qd
    dT_dq = sp.Matrix([T.diff(qk) for qk in q])
    dV_dq = sp.Matrix([V.diff(qk) for qk in q])
    Q = sp.Matrix([0, 0, u2, u1, -u1])  # u2 on yaw, u1 on the wheel, -u1 on the body (sec. 5.1)
    # constraint eq. 5: q_dot = G zeta, zeta = [psi_dot, varphi_dot, theta_dot]
    G = sp.Matrix([[0, r * sp.cos(psi), 0], [0, r * sp.sin(psi), 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    zeta = sp.Matrix([psid, phid, thd])
    qdd = G * zdd + G.diff(psi) * psid * zeta
    on_constraint = {xd: r * sp.cos(psi) * phid, yd: r * sp.sin(psi) * phid}
    # Lagrange-d'Alembert: G^T (d/dt dL/dq_dot - dL/dq - Q) = 0
    reduced = sp.expand((G.T * (M * qdd + Mdot_qd - dT_dq + dV_dq - Q)).subs(on_constraint))
    Mbar = reduced.jacobian(zdd)
    rest = reduced.subs(dict.fromkeys(zdd, 0))
    Bbar = -rest.jacobian(sp.Matrix([u1, u2]))
    bias = rest.subs({u1: 0, u2: 0})
    E = T.subs(on_constraint) + V - m_b * g * r  # the constant offset m_b g r is dropped (as in dynamics.V)
    state = [x, y, psi, phi, th, psid, phid, thd]
    E_grad = sp.Matrix([E]).jacobian(state)
    params = [m_w, m_b, J_w2, J_w3, J_b2, J_b3, ell, r, g]
    args = (state, params)
    return Derivation(
        mass=sp.lambdify(args, Mbar, "numpy"),
        bias=sp.lambdify(args, bias, "numpy"),
        input_map=sp.lambdify(args, Bbar, "numpy"),
        energy=sp.lambdify(args, E, "numpy"),
        energy_grad=sp.lambdify(args, E_grad, "numpy"),
    )


@pytest.fixture(scope="module")
def derivation() -> Derivation:
    return _derive()


def _params(robot: RobotParams) -> list[float]:
    return [getattr(robot, n) for n in ROBOT_FIELDS]


def _random_robot(rng: np.random.Generator) -> RobotParams:
    lo_hi = {
        "m_w": (0.5, 10), "m_b": (2, 60), "J_w2": (0.01, 1), "J_w3": (0.01, 1), "J_b2": (0.05, 3),
        "J_b3": (0.05, 3), "l": (0.1, 1), "ell": (0.05, 1.5), "r": (0.05, 0.6), "g": (1, 25),
    }  # fmt: skip
    return RobotParams(**{k: float(rng.uniform(*v)) for k, v in lo_hi.items()})


def _random_state(rng: np.random.Generator) -> np.ndarray:
    return np.concatenate([rng.uniform(-5, 5, 2), rng.uniform(-math.pi, math.pi, 3), rng.uniform(-4, 4, 3)])


def test_sympy_model_agrees_with_numpy_and_kernel(derivation: Derivation) -> None:
    """M_bar, C_bar zeta + dV_bar and B_bar from eq. 29 + eq. 5 equal the production code at 50 random states."""
    rng = np.random.default_rng(20261212)
    for i in range(50):
        robot = RobotParams() if i < 10 else _random_robot(rng)
        x = _random_state(rng)
        u = rng.uniform(-50, 50, 2)
        prm = _params(robot)
        M_ref = np.array(derivation.mass(x, prm), dtype=float)
        bias_ref = np.array(derivation.bias(x, prm), dtype=float).ravel()
        B_ref = np.array(derivation.input_map(x, prm), dtype=float)
        np.testing.assert_allclose(dynamics.mass_matrix(x[4], robot), M_ref, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(dynamics.bias_forces(x, robot), bias_ref, rtol=1e-10, atol=1e-10)
        np.testing.assert_array_equal(dynamics.INPUT_MAP, B_ref)
        # forward dynamics: kinematics of eq. 20 and zeta_dot = M_bar^-1 (B_bar u - bias)
        zeta_dot = np.linalg.solve(M_ref, B_ref @ u - bias_ref)
        kin = [robot.r * x[6] * math.cos(x[2]), robot.r * x[6] * math.sin(x[2]), x[5], x[6], x[7]]
        expected = np.concatenate([kin, zeta_dot])
        np.testing.assert_allclose(dynamics.forward_dynamics(0.0, x, u, robot), expected, rtol=1e-10, atol=1e-10)
        out = np.empty(8)
        forward_dynamics(x, float(u[0]), float(u[1]), kernel_params(robot, Gains(), SimConfig()), out)
        np.testing.assert_allclose(out, expected, rtol=1e-10, atol=1e-10)
        # energies
        E_ref = float(derivation.energy(x, prm))
        assert dynamics.total_energy(x, robot) == pytest.approx(E_ref, rel=1e-12, abs=1e-12)
        E_k, _Ec = energies(x, kernel_params(robot, Gains(), SimConfig()))
        assert E_k == pytest.approx(E_ref, rel=1e-12, abs=1e-12)


def test_energy_rate_equals_input_power(derivation: Derivation) -> None:
    """dE/dt = grad E . x_dot(x, u) = u1 (varphi_dot - theta_dot) + u2 psi_dot, exactly (symbolic gradient)."""
    rng = np.random.default_rng(7)
    for i in range(50):
        robot = RobotParams() if i < 10 else _random_robot(rng)
        x = _random_state(rng)
        u = rng.uniform(-50, 50, 2) if i % 5 else np.zeros(2)
        grad = np.array(derivation.energy_grad(x, _params(robot)), dtype=float).ravel()
        rate = float(grad @ dynamics.forward_dynamics(0.0, x, u, robot))
        power = dynamics.input_power(x, u)
        scale = float(np.abs(grad) @ np.abs(dynamics.forward_dynamics(0.0, x, u, robot)))
        assert rate == pytest.approx(power, abs=1e-11 * max(1.0, scale))


def _lively(controller: str, duration: float, **cfg: Any) -> Simulator:
    config = SimConfig(dt=1e-3, duration=duration, controller=controller, theta_limit=10.0, **cfg)  # type: ignore[arg-type]
    initial = State(theta=2.5, psi_dot=2.0, varphi_dot=1.0, theta_dot=0.5)
    sim = Simulator(RobotParams(), Gains(), config, initial, record_every=10)
    sim.run_until(duration)
    return sim


def test_energy_is_conserved_without_input() -> None:
    """u = 0: T + V is constant.

    From theta = 2.5, psi_dot = 2, varphi_dot = 1, theta_dot = 0.5 (E = -33.2 J; the body swings between
    2.49 and 3.79 rad while the robot turns 51 rad), the measured max relative drift of E at dt = 1 ms over
    20 s is 9.3e-12 (RK4).
    """
    sim = _lively("none", 20.0)
    assert sim.status == "ok"
    tr = sim.trace()
    E = tr["E"]
    assert tr["t"][-1] == pytest.approx(20.0)
    assert np.all(tr["u1"] == 0.0) and np.all(tr["u2"] == 0.0)
    # the motion is lively: the body swings through the bottom and the robot turns
    assert np.ptp(tr["theta"]) > 1.0 and np.ptp(tr["psi"]) > 5.0
    drift = float(np.max(np.abs(E - E[0])) / abs(E[0]))
    assert drift < 3e-11, f"relative energy drift {drift:.3g} over 20 s at dt = 1 ms"


def _work_defect(dt: float) -> tuple[float, float, np.ndarray]:
    """max |E(t) - E(0) - integral of the input power| (trapezoid) along a controlled run, and max |E - E(0)|."""
    config = SimConfig(dt=dt, duration=3.0, controller="full")
    sim = Simulator(RobotParams(), Gains(), config, State(x=0.0, y=2.0, theta=0.1), Posture(), record_every=1)
    sim.run_until(3.0)
    assert sim.status == "ok"
    tr = sim.trace()
    power = tr["u1"] * (tr["varphi_dot"] - tr["theta_dot"]) + tr["u2"] * tr["psi_dot"]
    work = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * dt)])
    change = tr["E"] - tr["E"][0]
    return float(np.max(np.abs(change - work))), float(np.max(np.abs(change))), tr.data


def test_energy_changes_by_the_work_of_the_inputs() -> None:
    """Along a controlled run (parallel parking, first 3 s): E(t) - E(0) = integral of u1 (varphi' - theta') + u2 psi'.

    Measured: |E| changes by 37.3 J (peak power 930 W); the defect is 4.9e-4 J at dt = 0.2 ms and
    1.2e-4 J at dt = 0.1 ms, the trapezoid rule's second order (ratio 4).
    """
    defect_coarse, _, _ = _work_defect(2e-4)
    defect, change, data = _work_defect(1e-4)
    assert change > 30.0  # the inputs do real work here
    assert defect < 1e-5 * change, f"E - E0 differs from the input work by {defect:.3g} J"
    assert 3.5 < defect_coarse / defect < 4.5, "the defect must be the quadrature error, O(dt^2)"
    # dynamics.input_power is the same expression
    P = [dynamics.input_power(row[1:9], row[9:11]) for row in data[::97]]
    expected = data[::97, 9] * (data[::97, 7] - data[::97, 8]) + data[::97, 10] * data[::97, 6]
    np.testing.assert_allclose(P, expected, rtol=1e-14, atol=1e-12)


@pytest.mark.parametrize(("controller", "sigma"), [("balance", -0.5), ("full", -0.2)])
def test_trace_energies_equal_the_reference_energies(controller: str, sigma: float) -> None:
    robot, gains = RobotParams(), Gains(sigma=sigma)
    config = SimConfig(dt=1e-3, duration=3.0, controller=controller)  # type: ignore[arg-type]
    sim = Simulator(robot, gains, config, State(x=1.0, y=-2.0, psi=0.5, theta=0.3, varphi_dot=2.0), record_every=7)
    sim.run_until(3.0)
    tr = sim.trace()
    assert sim.status == "ok" and len(tr) > 400
    for row in tr.data:
        x = row[1:9]
        assert row[13] == pytest.approx(dynamics.total_energy(x, robot), rel=1e-13, abs=1e-12)
        assert row[14] == pytest.approx(dynamics.shaped_energy(x, robot, gains.sigma), rel=1e-12, abs=1e-10)


robots = st.builds(
    RobotParams,
    m_w=st.floats(0.05, 50),
    m_b=st.floats(0.05, 200),
    J_w2=st.floats(1e-4, 5),
    J_w3=st.floats(1e-4, 5),
    J_b2=st.floats(1e-4, 20),
    J_b3=st.floats(1e-4, 20),
    l=st.floats(0.01, 3),
    ell=st.floats(0.01, 3),
    r=st.floats(0.01, 2),
    g=st.floats(0.1, 30),
)


@settings(deadline=None, max_examples=200)
@given(robot=robots, theta=st.floats(-10.0, 10.0))
def test_mass_matrix_is_symmetric_positive_definite(robot: RobotParams, theta: float) -> None:
    M = dynamics.mass_matrix(theta, robot)
    np.testing.assert_array_equal(M, M.T)
    assert np.all(np.linalg.eigvalsh(M) > 0.0)
    # the kernel's 2x2 pivot a b - (h r cos th)^2 > 0 as well (a b > m r^2 m_b ell^2 >= (h r)^2)
    assert robot.a * robot.b - (robot.h * robot.r * math.cos(theta)) ** 2 > 0.0


@pytest.mark.parametrize("controller", ["none", "balance", "full"])
def test_upright_at_rest_is_an_equilibrium(controller: str) -> None:
    robot = RobotParams()
    out = np.empty(8)
    for x0, y0, psi0 in [(0.0, 0.0, 0.0), (1.5, -2.0, 0.7), (-3.0, 4.0, -2.9)]:
        goal = Posture(psi=psi0, x=x0, y=y0)  # the goal is where the robot stands
        p = kernel_params(robot, Gains(), SimConfig(controller=controller), goal)  # type: ignore[arg-type]
        x = np.array([x0, y0, psi0, 1.234, 0.0, 0.0, 0.0, 0.0])
        u1, u2 = closed_loop_rhs(x, p, out)
        assert (u1, u2) == (0.0, 0.0)
        np.testing.assert_array_equal(out, np.zeros(8))
        np.testing.assert_array_equal(dynamics.forward_dynamics(0.0, x, np.array([u1, u2]), robot), np.zeros(8))
    # and it stays there under the simulator (bit-exactly)
    config = SimConfig(controller=controller, duration=1.0)  # type: ignore[arg-type]
    sim = Simulator(robot, Gains(), config, State(x=1.0, y=2.0, psi=0.3), Posture(psi=0.3, x=1.0, y=2.0))
    sim.run_until(1.0)
    np.testing.assert_array_equal(sim.state, [1.0, 2.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0])
