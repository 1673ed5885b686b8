"""Table 2 and the stability interval of sigma."""

import math

import numpy as np
import pytest

from smr_viz.analysis import PAPER_TABLE2, holding_torque, stable_sigma_interval, table2
from smr_viz.control.linear import balance_linearization
from smr_viz.params import Gains, RobotParams, SimConfig, sigma_interval_eq17


@pytest.fixture(scope="module")
def rows():
    return {r.theta0: r for r in table2((2.0, 1.0, 0.5, 0.3, 0.1))}


@pytest.mark.parametrize("theta0", [1.0, 0.5, 0.3, 0.1])
def test_table2_max_input_reproduces_the_paper_within_1_percent(rows, theta0):
    assert rows[theta0].max_input == pytest.approx(PAPER_TABLE2[theta0][0], rel=0.01)


@pytest.mark.parametrize("theta0", [1.0, 0.5, 0.3, 0.1])
def test_table2_max_accel_reproduces_the_paper(rows, theta0):
    assert rows[theta0].max_accel == pytest.approx(PAPER_TABLE2[theta0][2], rel=0.01)


def test_table2_at_theta0_2_is_within_a_percent_of_the_paper(rows):
    r = rows[2.0]
    assert r.max_input == pytest.approx(309.8, rel=0.01)
    assert r.max_accel == pytest.approx(53.31, rel=0.01)


@pytest.mark.parametrize("theta0", [2.0, 1.0, 0.5, 0.3, 0.1])
def test_divergence_input_is_the_holding_torque(rows, theta0):
    r = rows[theta0]
    assert r.divergence_input == pytest.approx(r.holding_torque, rel=1e-5)
    # three of the paper's five values agree with u* to 0.14 %; 11.85 and 2.33 are 1.1-1.2 % low
    tol = 0.013 if theta0 in (0.5, 0.1) else 0.0015
    assert r.divergence_input == pytest.approx(PAPER_TABLE2[theta0][1], rel=tol)


def test_holding_torque_closed_form():
    r = RobotParams()
    assert holding_torque(r, 1.0) == pytest.approx(25.2337, abs=1e-3)


def test_table2_rejects_a_bad_theta0():
    with pytest.raises(ValueError, match="theta0 = 4.0 rad is not allowed"):
        table2([4.0])


def test_table2_rejects_an_unstable_sigma():
    with pytest.raises(ValueError, match="does not stay bounded for sigma = -4"):
        table2([0.5], sigma=-4.0)


def test_paper_gains_are_stable_only_for_sigma_above_minus_0_767():
    lo, hi = stable_sigma_interval(RobotParams(), Gains())
    assert lo == pytest.approx(-0.7668, abs=1e-4) and hi == 0.0
    ev = np.linalg.eigvals(balance_linearization(RobotParams(), Gains()))
    assert sorted(ev.real) == pytest.approx([-171.16, -1.2109, -1.2109], abs=0.01)


def test_cl_law_alone_is_marginal_inside_eq17_and_unstable_outside():
    lo17, _ = sigma_interval_eq17(RobotParams())
    for sigma in (lo17 * 0.999, -0.2, -0.01):
        ev = np.linalg.eigvals(balance_linearization(RobotParams(), Gains(sigma=sigma, k_c=1, k_d=0)))
        assert np.max(ev.real) < 1e-6  # bounded oscillation: eigenvalues on the imaginary axis
    ev = np.linalg.eigvals(balance_linearization(RobotParams(), Gains(sigma=lo17 * 1.001, k_c=1, k_d=0)))
    assert np.max(ev.real) > 0.05
    assert stable_sigma_interval(RobotParams(), Gains(k_c=1, k_d=0)) is None


def test_cl_law_with_dissipation_and_k_c_1_is_never_asymptotically_stable():
    assert stable_sigma_interval(RobotParams(), Gains(k_c=1, k_d=0.8)) is None


def test_interval_follows_the_robot():
    heavy = RobotParams(m_b=30.0)
    lo, hi = stable_sigma_interval(heavy, Gains())
    assert hi == 0.0 and not math.isclose(lo, -0.7668, abs_tol=1e-3)
    inside = Gains(sigma=0.5 * lo)
    outside = Gains(sigma=1.05 * lo)
    assert np.max(np.linalg.eigvals(balance_linearization(heavy, inside)).real) < 0
    assert np.max(np.linalg.eigvals(balance_linearization(heavy, outside)).real) > 0


# ---- region of attraction -----------------------------------------------------------------
from smr_viz.analysis import ROA_FELL, ROA_SETTLED, ROA_UP, roa_map  # noqa: E402
from smr_viz.model import State  # noqa: E402
from smr_viz.simulator import Simulator  # noqa: E402


@pytest.fixture(scope="module")
def paper_roa():
    return roa_map(np.linspace(-1.5, 1.5, 13), np.linspace(-8, 8, 9), duration=4.0)


def test_roa_is_point_symmetric(paper_roa):
    # the closed loop is odd in (theta, varphi_dot, theta_dot): the map must be symmetric under (th, td) -> (-th, -td)
    assert np.array_equal(paper_roa.code, paper_roa.code[::-1, ::-1])


def test_roa_of_the_paper_gains_settles_near_upright_and_loses_large_same_sign_pushes(paper_roa):
    c = paper_roa.code
    assert c[4, 6] == ROA_SETTLED  # the origin
    assert c[-1, -1] == ROA_FELL and c[0, 0] == ROA_FELL  # leaning and falling further, fast
    assert 0.5 < paper_roa.fraction() < 1.0


def test_roa_matches_single_simulations(paper_roa):
    for j, i in [(0, 0), (4, 6), (8, 3), (2, 11)]:
        sim = Simulator(config=SimConfig(controller="balance", duration=4.0), record_every=1000,
                        initial=State(theta=paper_roa.theta0[i], theta_dot=paper_roa.theta_dot0[j]))  # fmt: skip
        sim.run_until(4.0)
        fell = sim.status != "ok"
        assert fell == (paper_roa.code[j, i] == ROA_FELL), (j, i)


def test_cl_law_alone_stays_up_but_never_settles():
    m = roa_map(np.linspace(-1.0, 1.0, 5), np.array([0.0]), gains=Gains(k_c=1, k_d=0), duration=3.0)
    assert m.code.tolist() == [[ROA_UP, ROA_UP, ROA_SETTLED, ROA_UP, ROA_UP]]  # only the origin itself is at rest


def test_roa_rejects_an_empty_grid():
    with pytest.raises(ValueError, match="at least one theta0"):
        roa_map(np.array([]), np.array([0.0]))


def test_a_region_of_tiny_starts_for_the_paper_gains_is_all_settled():
    m = roa_map(np.linspace(-0.01, 0.01, 5), np.linspace(-0.02, 0.02, 5), duration=5.0)
    assert m.code.shape == (5, 5) and np.all(m.code == ROA_SETTLED)


def test_a_region_reports_its_robot_steps_and_a_progress_that_raises_stops_it():
    """The app's background thread shows the map's progress and drops a superseded map this way."""
    th, td = np.linspace(-1.2, 1.2, 7), np.linspace(-5, 5, 8)
    seen: list[int] = []
    m = roa_map(th, td, duration=2.0, progress=seen.append)
    assert m.code.shape == (8, 7) and sum(seen) == 7 * 8 * round(2.0 / SimConfig().dt)

    class Stop(Exception):
        pass

    def stop(done: int) -> None:
        raise Stop

    with pytest.raises(Stop):
        roa_map(th, td, duration=2.0, progress=stop)
