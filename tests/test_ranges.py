"""The allowed parameter ranges describe robots: everything the core computes from them stays finite.

Property tests over the whole accepted space of RobotParams and Gains: each field drawn
log-uniformly across its range, or exactly at one of its edges. For every combination the
derived constants are finite and positive; eq. 17's interval, the linearized balance loop,
its stable sigma interval and the motion budget are computed without an exception or a
numerical warning; and a simulator is built and stepped for 0.01 s, ending with a status
(a run may fall or diverge: that is its status, not an error).
"""

import dataclasses
import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smr_viz.analysis import stable_sigma_interval
from smr_viz.control.budget import motion_budget
from smr_viz.control.linear import balance_eigenvalues, balance_linearization
from smr_viz.control.stiffness import StiffLoopError
from smr_viz.params import Gains, RobotParams, SimConfig, field_spec, sigma_interval_eq17
from smr_viz.simulator import STATUS_NAMES, Simulator

# The documented refusals of accepted values, each with its reason:
# - the LQR baseline (balance = "lqr") has no gain where scipy's Riccati solver finds no stabilizing
#   solution, for some extreme robots (32 of the 1024 corners, e.g. every field at its low edge but
#   J_b2 = 1e4 kg m^2: a feather-light, nearly uncontrollable pitch, h g = 1e-7 N m against J_b2 = 1e4);
# - a closed loop too stiff for dt (control.stiffness.StiffLoopError: more RK4 substeps per step than
#   allowed; the message gives the dt that works), e.g. gains at their upper edges (k_d = k_b = 1e4).
LQR_REFUSAL = "balance = 'lqr' is not available for this robot"

DERIVED = ("m", "J", "h", "a", "b", "c3", "c4")
SMALLEST_POSITIVE_GAIN = 1e-6  # log-uniform draws of a gain whose range starts at 0 start here (0 is an edge)


def log_uniform(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Floats in [lo, hi] (same sign) spread evenly in log scale."""
    sign = -1.0 if hi < 0 else 1.0
    a, b = sorted((math.log(abs(lo)), math.log(abs(hi))))
    lo_abs, hi_abs = sorted((abs(lo), abs(hi)))
    return st.floats(a, b).map(lambda u: sign * min(max(math.exp(u), lo_abs), hi_abs))


def field_values(cls: type, name: str) -> st.SearchStrategy[float]:
    s = field_spec(cls, name)
    edges = [v for v in (s.lo, s.hi) if s.contains(v)]
    inner = log_uniform(SMALLEST_POSITIVE_GAIN if s.lo == 0 else s.lo, s.hi)
    return st.one_of(st.sampled_from(edges), inner)


def instances(cls: type) -> st.SearchStrategy:
    return st.builds(cls, **{f.name: field_values(cls, f.name) for f in dataclasses.fields(cls)})


configs = st.builds(
    SimConfig,
    duration=st.just(0.01),
    u_max=st.one_of(st.none(), st.sampled_from([1e308, 5.0, 1e-3, 5e-324])),
    controller=st.sampled_from(["full", "balance", "none"]),
    saturation=st.sampled_from(["clip", "aware"]),
    balance=st.sampled_from(["cl", "lqr"]),
)


def known(e: ValueError, config: SimConfig) -> bool:
    """Whether e is one of the documented refusals above (the LQR one only where the LQR is used)."""
    if isinstance(e, StiffLoopError):  # the refusal names what to change
        return "use dt <=" in str(e) or "linearization is not finite" in str(e)
    return config.balance == "lqr" and str(e).startswith(LQR_REFUSAL)


def test_the_ranges_are_closed_finite_and_hold_the_defaults_and_the_slider_ranges():
    for cls in (RobotParams, Gains):
        for f in dataclasses.fields(cls):
            s = field_spec(cls, f.name)
            assert math.isfinite(s.lo) and math.isfinite(s.hi) and not s.lo_open and not s.hi_open, f.name
            assert s.contains(s.ui_min) and s.contains(s.ui_max) and s.contains(f.default), f.name


@settings(max_examples=300, deadline=None, derandomize=True)
@given(robot=instances(RobotParams))
def test_every_accepted_robot_has_finite_positive_derived_constants_and_a_finite_eq17_interval(robot):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for name in DERIVED:
            v = getattr(robot, name)
            assert math.isfinite(v) and v > 0, (name, v)
        lo, hi = sigma_interval_eq17(robot)
    assert hi == 0.0 and math.isfinite(lo) and lo < 0


@settings(max_examples=120, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(robot=instances(RobotParams), gains=instances(Gains))
def test_the_linearized_balance_loop_and_its_stable_interval_are_finite_for_every_accepted_value(robot, gains):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        A = balance_linearization(robot, gains)
        ev = balance_eigenvalues(robot, gains)
        interval = stable_sigma_interval(robot, gains)
    assert np.isfinite(A).all() and np.isfinite(ev).all() and ev.shape == (3,)
    assert interval is None or interval[0] < interval[1] <= 0.0


@settings(max_examples=150, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(robot=instances(RobotParams), gains=instances(Gains), config=configs)
def test_a_simulator_is_built_and_steps_for_every_accepted_value(robot, gains, config):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            budget = motion_budget(robot, gains, config.u_max, config.balance)
            sim = Simulator(robot, gains, config)
        except ValueError as e:
            if known(e, config):
                return
            raise
        status = sim.step(10)  # 0.01 s
    assert status in STATUS_NAMES.values()
    caps = (budget.e_max, budget.v_max, budget.omega_max)
    assert all(math.isfinite(c) and c >= 0 for c in caps)
    # an unstable loop gets no motion at all; a stable one a positive yaw cap unless the bound is so small that the
    # caps underflow (then the layer only balances, u_max = 5e-324 is accepted)
    assert budget.stable or caps == (0.0, 0.0, 0.0)
    assert not budget.stable or budget.omega_max > 0 or budget.v_max < 1e-300
    assert sim.t <= 0.01 + 1e-12


# The corners: every field at its low or its high edge at once (all 2^10 robots for the derived
# constants; a sample of them with the gains at their edges for the rest).
CORNERS = [
    RobotParams(**{f.name: getattr(field_spec(RobotParams, f.name), "hi" if (i >> k) & 1 else "lo")
                   for k, f in enumerate(dataclasses.fields(RobotParams))})
    for i in range(2 ** len(dataclasses.fields(RobotParams)))
]  # fmt: skip


def test_every_corner_of_the_robot_space_has_finite_positive_derived_constants():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for robot in CORNERS:
            assert all(math.isfinite(getattr(robot, n)) and getattr(robot, n) > 0 for n in DERIVED), robot
            assert math.isfinite(sigma_interval_eq17(robot)[0])


@pytest.mark.parametrize("corner", range(0, 2**10, 73))
@pytest.mark.parametrize("sigma", [-1e3, -1e-3])
def test_corners_of_robot_and_gains_build_a_simulator_and_its_analyses(corner, sigma):
    robot = CORNERS[corner]
    for edge in ("lo", "hi"):
        gains = Gains(**{f.name: getattr(field_spec(Gains, f.name), edge) for f in dataclasses.fields(Gains)})
        gains = gains.replace(sigma=sigma)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert np.isfinite(balance_eigenvalues(robot, gains)).all()
            stable_sigma_interval(robot, gains)
            config = SimConfig(duration=0.01, saturation="aware", u_max=5.0)
            try:
                sim = Simulator(robot, gains, config)
            except ValueError as e:
                assert known(e, config), e
                continue
            assert sim.step(10) in STATUS_NAMES.values()


def test_the_singular_sigma_at_eq17s_edge_is_refused_by_the_linearization_not_divided_by():
    # at sigma = eq. 17's lower edge the denominator of u_c (eq. 15) vanishes at the upright; for this
    # robot it is exactly 0.0 in floating point, and the closed form used to raise ZeroDivisionError
    robot = RobotParams(m_b=15.0, ell=0.5)
    gains = Gains(sigma=sigma_interval_eq17(robot)[0])
    with pytest.raises(ValueError, match="lower edge of eq. 17's interval"):
        balance_linearization(robot, gains)
    interval = stable_sigma_interval(robot, gains)  # the scan and the bisection step over it
    assert interval is not None and interval[0] < interval[1] <= 0.0
