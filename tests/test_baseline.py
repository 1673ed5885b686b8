"""The LQR baseline: a correct linear design, wired into the kernels, and the comparison the docs claim."""

import numpy as np
import pytest

from smr_viz.analysis import roa_map
from smr_viz.control.baseline import lqr_gain
from smr_viz.control.linear import linear_model
from smr_viz.kernels.control import control
from smr_viz.model import kernel_params
from smr_viz.params import Gains, RobotParams, SimConfig
from smr_viz.scenarios import load_scenario
from smr_viz.simulator import posture_error


def test_lqr_gain_stabilizes_and_solves_the_riccati_equation():
    r = RobotParams()
    A0, B0 = linear_model(r)
    k = lqr_gain(r)
    assert np.max(np.linalg.eigvals(A0 - B0 @ k[None, :]).real) < 0
    # optimality: a small perturbation of K does not lower the cost trace(P) of the closed loop
    import scipy.linalg

    def cost(kk):
        Acl = A0 - B0 @ kk[None, :]
        Qk = np.diag([100.0, 1.0, 1.0]) + 0.01 * np.outer(kk, kk)  # Q + K^T R K
        return np.trace(scipy.linalg.solve_continuous_lyapunov(Acl.T, -Qk))

    c0 = cost(k)
    rng = np.random.default_rng(0)
    for _ in range(5):
        assert cost(k * (1 + 0.01 * rng.standard_normal(3))) >= c0 - 1e-9 * abs(c0)


def test_kernels_apply_the_lqr_law_when_chosen():
    r = RobotParams()
    p = kernel_params(r, Gains(), SimConfig(controller="balance", balance="lqr"))
    x = np.zeros(8)
    x[4], x[6], x[7] = 0.1, 0.3, -0.2
    u1, u2 = control(x, p)
    assert u1 == pytest.approx(-(lqr_gain(r) @ [0.1, 0.3, -0.2]), rel=1e-12) and u2 == 0.0


def test_lqr_with_the_posture_law_parks_in_parallel_parking():
    s = load_scenario("parallel-parking")
    s = s.replace(config=s.config.replace(balance="lqr"))
    sim = s.simulator()
    sim.run_until(s.duration)
    dist, head = posture_error(sim.state, s.goal)
    assert sim.status == "ok" and dist < 0.02 and head < 0.02


def test_roa_comparison_as_documented():
    th, td = np.linspace(-1.5, 1.5, 31), np.linspace(-10, 10, 21)
    frac = {}
    for bal in ("cl", "lqr"):
        for u_max in (None, 30.0):
            frac[bal, u_max] = roa_map(
                th, td, config=SimConfig(controller="balance", balance=bal, u_max=u_max)
            ).fraction()
    assert frac["lqr", None] > frac["cl", None]  # unbounded: the LQR pushes harder
    assert frac["cl", 30.0] > frac["lqr", 30.0]  # bounded: the CL law keeps the larger region
