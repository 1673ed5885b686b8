"""The sigma locus and the shaped energy's level sets (smr_viz.portraits) on small cases with known answers."""

import math

import numpy as np
import pytest

from smr_viz.kernels.dynamics import energies
from smr_viz.model import State, kernel_params
from smr_viz.params import Gains, RobotParams, SimConfig, sigma_interval_eq17
from smr_viz.portraits import energy_levels, level_at, momentum, sigma_locus
from smr_viz.scenarios import load_scenario

ROBOT = RobotParams()


def test_the_locus_is_stable_inside_the_interval_and_in_the_right_half_plane_outside():
    loc = sigma_locus(ROBOT, Gains())
    lo, hi = loc.stable
    assert lo == pytest.approx(-0.7668, abs=1e-4) and hi == 0.0
    inside = (loc.sigma > lo + 1e-3) & (loc.sigma < hi)
    outside = loc.sigma < lo - 1e-3
    assert inside.any() and outside.any()
    assert np.all(loc.max_real[inside] < 0.0)
    assert np.all(loc.max_real[outside] > 0.0)  # a point in the right half-plane for every sigma outside
    # the current sigma's eigenvalues are those of the paper (-171, -1.21 +- 1.36j)
    assert sorted(loc.current_eigenvalues.real) == pytest.approx([-171.16, -1.2109, -1.2109], abs=0.01)
    assert loc.eq17[0] == pytest.approx(-3.568, abs=1e-3)


def test_the_branches_are_continuous_in_sigma():
    loc = sigma_locus(ROBOT, Gains(), -np.linspace(1.5, 0.05, 600))

    def worst_jump(ev: np.ndarray) -> float:
        return float(np.max(np.abs(np.diff(ev, axis=0)) / (np.abs(ev[1:]) + 1.0)))

    # neighbouring sigmas give neighbouring points on every branch (up to the square-root speed at the
    # breakaway where the complex pair meets the real axis, near sigma = -0.35); listing the eigenvalues
    # by real part instead swaps branches where their real parts cross (a jump of ~18x the modulus)
    assert worst_jump(loc.eigenvalues) < 0.3
    by_real_part = np.array([ev[np.argsort(-ev.real)] for ev in loc.eigenvalues])
    assert worst_jump(by_real_part) > 5.0
    # every row is the spectrum at that sigma, whatever the order
    from smr_viz.control.linear import balance_eigenvalues

    for i in (0, 250, 599):
        want = np.sort_complex(balance_eigenvalues(ROBOT, Gains(sigma=float(loc.sigma[i]))))
        np.testing.assert_allclose(np.sort_complex(loc.eigenvalues[i]), want, rtol=1e-12)


def test_locus_refuses_positive_sigmas():
    with pytest.raises(ValueError, match="negative"):
        sigma_locus(ROBOT, Gains(), np.array([-0.2, 0.1]))


@pytest.mark.parametrize("sigma", [-0.2, -1.0, -3.0])
@pytest.mark.parametrize("J", [0.0, 1.5])
def test_the_level_curves_are_levels_of_the_kernels_shaped_energy(sigma, J):
    """Every point of every curve, with varphi_dot chosen so that the momentum is J, has E_c = the level
    (kernels.dynamics.energies, eq. 16 from M_c of eq. 10)."""
    p = kernel_params(ROBOT, Gains(sigma=sigma), SimConfig())
    top = energies(np.zeros(8), p)[1] + J * J / (2 * ROBOT.a)  # the upright at rest is E_c's maximum
    levels = top - np.array([1.0, 10.0, 40.0])
    lv = energy_levels(ROBOT, sigma, levels, J_phi=J)
    checked = 0
    for level, curve in zip(lv.levels, lv.curves, strict=True):
        for theta, theta_dot in curve[np.isfinite(curve[:, 1])][::37]:
            x = np.zeros(8)
            x[4], x[7] = theta, theta_dot
            x[6] = (J - (momentum(x, ROBOT, sigma) - ROBOT.a * x[6])) / ROBOT.a  # J_phi = a varphi_dot + M_c12 th_dot
            assert momentum(x, ROBOT, sigma) == pytest.approx(J, abs=1e-9)
            assert energies(x, p)[1] == pytest.approx(level, rel=1e-9, abs=1e-9)
            assert float(level_at(theta, theta_dot, ROBOT, sigma, J)) == pytest.approx(level, rel=1e-12, abs=1e-9)
            checked += 1
    assert checked > 30


def test_an_undamped_run_stays_on_its_level_and_a_damped_one_crosses_inward():
    """u_c alone (Fig. 2, k_c = 1, k_d = 0): (theta, theta_dot) stays on the level of E_c it starts on.
    The paper's law (k_c = 10, k_d = 0.8): the trajectory crosses the levels inward, to the upright (the
    levels' maximum). u_c + 0.8 u_d with k_c = 1 is not asymptotically stable: it crosses them outward."""
    scn = load_scenario("free-oscillation")
    for k_c, k_d, expect in ((1.0, 0.0, "stays"), (10.0, 0.8, "inward"), (1.0, 0.8, "outward")):
        gains = scn.gains.replace(k_c=k_c, k_d=k_d)
        sim = scn.replace(gains=gains).simulator(record_every=1)
        sim.run_until(3.0)
        tr = sim.trace()
        Ec = tr["E_c"]
        J = [momentum(row[1:9], scn.robot, gains.sigma) for row in tr.data[::50]]
        if expect == "stays":
            assert np.ptp(Ec) < 1e-6 * abs(Ec[0]) and np.ptp(J) < 1e-9
            lv = energy_levels(scn.robot, gains.sigma, np.array([Ec[0]]), J_phi=J[0])
            # the run's state lies on the computed curve: its rate at its angle is the curve's
            th, thd = tr["theta"][500], tr["theta_dot"][500]
            curve = lv.curves[0]
            branch = curve[np.isfinite(curve[:, 1]) & (np.sign(curve[:, 1]) == np.sign(thd))]
            i = int(np.argmin(np.abs(branch[:, 0] - th)))
            assert branch[i, 1] == pytest.approx(thd, rel=0.02, abs=0.02)
        else:
            top = J[0] ** 2 / (2 * scn.robot.a) + scn.robot.h * scn.robot.g
            level = level_at(tr["theta"], tr["theta_dot"], scn.robot, gains.sigma, J[0])
            gap = top - level  # >= 0: how far inside the portrait's levels the state is from the upright
            early, late = gap[: len(gap) // 3].max(), gap[-len(gap) // 3 :].max()
            if expect == "inward":
                assert late < 0.05 * early and abs(tr["theta"][-1]) < 0.05
            else:
                assert late > early


def test_momentum_is_conserved_by_the_undamped_cl_law():
    sim = load_scenario("free-oscillation").simulator(record_every=1)
    sim.run_until(2.0)
    J = [momentum(r[1:9], ROBOT, -0.2) for r in sim.trace().data[::100]]
    assert np.ptp(J) < 1e-9
    assert momentum(State(theta=0.3, varphi_dot=1.0).to_array(), ROBOT, -0.2) == pytest.approx(ROBOT.a * 1.0, abs=1e-12)
    assert not math.isnan(J[0])


# ---- the verdict and the phase portrait (the app's Analysis panel) -----------------------------------------
from smr_viz.portraits import amplitude_limit, amplitude_of, balance_verdict, phase_portrait  # noqa: E402


def test_the_verdict_tells_asymptotic_from_stable_but_not_asymptotic_from_unstable():
    assert balance_verdict(ROBOT, Gains()).kind == "asymptotic"
    # Fig. 2 (u_c alone, undamped): eigenvalues on the imaginary axis, a bounded swing that never dies out
    fig2 = load_scenario("free-oscillation").gains
    v = balance_verdict(ROBOT, fig2)
    assert v.kind == "marginal" and abs(v.max_real) < 1e-9 * np.max(np.abs(v.eigenvalues))
    words = v.sentence(fig2)
    assert words.startswith("stable, but not asymptotically") and "E_c is conserved" in words
    out = balance_verdict(ROBOT, Gains(sigma=-2.0))  # outside the stable interval (-0.767, 0)
    assert out.kind == "unstable" and out.max_real > 0 and out.sentence(Gains(sigma=-2.0)).startswith("unstable")


@pytest.mark.parametrize("sigma", [-0.2, -1.0, -3.0])
@pytest.mark.parametrize("J", [0.0, 1.5])
def test_the_phase_portraits_levels_are_levels_of_the_kernels_shaped_energy(sigma, J):
    """Every point of every closed level, with varphi_dot chosen so that the momentum is J, has E_c = the level's
    value (kernels.dynamics.energies, eq. 16 from M_c of eq. 10); the curves close at (+-A, 0)."""
    p = kernel_params(ROBOT, Gains(sigma=sigma), SimConfig())
    pp = phase_portrait(ROBOT, sigma, J_phi=J, n_levels=4)
    assert len(pp.curves) == 4 and pp.limit > 0
    checked = 0
    for A, level, curve in zip(pp.amplitudes, pp.levels, pp.curves, strict=True):
        assert np.all(np.isfinite(curve))
        assert curve[0].tolist() == pytest.approx([-A, 0.0]) and curve[len(curve) // 2 - 1].tolist() == pytest.approx(
            [A, 0.0]
        )
        for theta, theta_dot in curve[::5]:
            x = np.zeros(8)
            x[4], x[7] = theta, theta_dot
            x[6] = (J - (momentum(x, ROBOT, sigma) - ROBOT.a * x[6])) / ROBOT.a
            assert energies(x, p)[1] == pytest.approx(level, rel=1e-9, abs=1e-9)
            checked += 1
    assert checked > 30


def test_the_level_through_a_state_is_drawn_and_an_undamped_run_stays_on_it():
    scn = load_scenario("free-oscillation")  # Fig. 2: from theta0 = 1 rad at rest
    pp = phase_portrait(scn.robot, scn.gains.sigma, through=(1.0, 0.0))
    assert pp.through is not None and pp.amplitudes[pp.through] == pytest.approx(1.0, abs=1e-12)
    sim = scn.simulator(record_every=1)
    sim.run_until(3.0)
    tr = sim.trace()
    amps = [
        amplitude_of(float(a), float(b), scn.robot, scn.gains.sigma)
        for a, b in zip(tr["theta"][::97], tr["theta_dot"][::97], strict=True)
    ]
    assert all(a is not None for a in amps)
    assert max(amps) - min(amps) < 1e-5  # type: ignore[operator]


def test_sigma_outside_eq17_has_no_closed_levels_and_bad_values_are_refused():
    lo = sigma_interval_eq17(ROBOT)[0]
    assert amplitude_limit(ROBOT, lo * 1.1) == 0.0
    pp = phase_portrait(ROBOT, lo * 1.1, through=(0.3, 0.0))
    assert pp.limit == 0.0 and pp.curves == () and pp.through is None
    assert 0 < amplitude_limit(ROBOT, -0.2) <= math.pi / 2
    with pytest.raises(ValueError, match="negative"):
        amplitude_limit(ROBOT, 0.1)
    with pytest.raises(ValueError, match="n_levels"):
        phase_portrait(ROBOT, -0.2, n_levels=0)
