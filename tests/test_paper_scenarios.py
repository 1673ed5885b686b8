"""The paper's scenarios (sec. 5.2) with the working reading of the posture law.

Measured with dt = 1 ms (see README): parallel parking settles with peak |theta| 0.167 rad;
switching peaks at |theta| = 0.71 rad at t = 0.6 s (the paper reports ~0.3 rad near 3 s,
docs/paper-notes.md explains why the printed model and law cannot be reproduced).
"""

import numpy as np
import pytest

from smr_viz.scenarios import load_scenario
from smr_viz.simulator import posture_error


def run(name, record_every=10, **config_changes):
    s = load_scenario(name)
    if config_changes:
        s = s.replace(config=s.config.replace(**config_changes))
    sim = s.simulator(record_every=record_every)
    sim.run_until(s.duration)
    return s, sim


@pytest.mark.parametrize("name", ["parallel-parking", "switching", "attitude", "attitude-tilted"])
def test_the_unbounded_scenarios_reach_the_goal_without_falling(name):
    s, sim = run(name)
    assert sim.status == "ok", sim.message()
    dist, head = posture_error(sim.state, s.goal)
    assert dist < 0.02 and head < 0.02, (dist, head)
    assert np.abs(sim.trace().theta).max() < np.pi / 2
    assert sim.converged()


def test_switching_theta_peak_is_the_one_reported_in_the_readme():
    _, sim = run("switching", record_every=1)
    tr = sim.trace()
    i = int(np.argmax(np.abs(tr.theta)))
    # README: ours 0.707 rad at 0.60 s; paper ~0.3 rad at ~3 s
    assert abs(tr.theta[i]) == pytest.approx(0.707, abs=0.005)
    assert tr.t[i] == pytest.approx(0.60, abs=0.02)


def test_parallel_parking_stays_close_to_upright():
    _, sim = run("parallel-parking")
    assert np.abs(sim.trace().theta).max() == pytest.approx(0.167, abs=0.005)


def test_switching_saturated_with_plain_clipping_respects_the_bound_and_falls():
    s, sim = run("switching-saturated", record_every=1, saturation="clip")
    tr = sim.trace()
    assert s.config.u_max == 5.0
    assert np.abs(tr.u1).max() <= 5.0 + 1e-12
    assert np.abs(tr.u2).max() <= 5.0 + 1e-12
    assert sim.status == "fallen"
    assert "fell" in sim.message()
    assert tr.t[-1] < 2.0  # falls within about a second


@pytest.mark.parametrize("name", ["parallel-parking", "switching"])
def test_the_printed_sign_drives_the_robot_away_and_it_falls(name):
    s, sim = run(name, posture_sign="printed")
    tr = sim.trace()
    d0 = float(np.hypot(tr.x[0] - s.goal.x, tr.y[0] - s.goal.y))
    dist, _ = posture_error(sim.state, s.goal)
    # it leans ever further as it drives off; the run ends with the body falling (switching) or, in
    # parallel parking, the CL law blowing up at a 1.2 rad lean (a pitch jump the simulator calls diverged)
    assert sim.status in ("fallen", "diverged")
    assert np.abs(tr.theta).max() > 1.0
    assert dist > d0  # ends farther from the goal than it started


def test_free_oscillation_is_bounded_by_its_initial_deviation():
    _, sim = run("free-oscillation", record_every=1)
    th = sim.trace().theta
    assert sim.status == "ok"
    assert np.abs(th).max() == pytest.approx(1.0, abs=1e-6)
    assert th.min() == pytest.approx(-1.0, abs=1e-3)  # swings through the upright to the mirror image
