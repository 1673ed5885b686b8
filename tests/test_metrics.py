"""A run's summary comes from every integration step (smr_viz.metrics; trust issue, item 4).

`smr-viz simulate switching` used to print peak |u1|, |u2| = 237, 139 N m from its 10 ms samples; at 1 ms
samples they were 471, 168: a spike when the heading error crosses +-pi (the cut of the SE(2) log), one
step wide at its top. The summary is now accumulated in the compiled step loops.
"""

from __future__ import annotations

import numpy as np
import pytest

from smr_viz.cli import main
from smr_viz.metrics import SETTLE_BAND, RunMetrics
from smr_viz.scenarios import load_scenario
from smr_viz.se2 import wrap_angle
from smr_viz.simulator import Simulator


def _run(name: str, record_every: int, duration: float | None = None, **config) -> Simulator:
    sc = load_scenario(name)
    sc = sc.replace(config=sc.config.replace(**config))
    sim = sc.simulator(record_every=record_every)
    sim.run_until(duration if duration is not None else sc.config.duration)
    return sim


def _from_trace(sim: Simulator, band: tuple[float, float] = SETTLE_BAND) -> dict[str, float]:
    """The same figures from a trace recorded at every step (a second construction)."""
    tr = sim.trace()
    goal = sim.goal
    dist = np.hypot(tr.x - goal.x, tr.y - goal.y)
    head = np.abs(wrap_angle(tr.psi - goal.psi))
    outside = (dist > band[0]) | (head > band[1])
    power = tr.u1**2 + tr.u2**2
    at_bound = (np.abs(tr.u1) >= sim.params.u_max) | (np.abs(tr.u2) >= sim.params.u_max)
    return {
        "peak_theta": float(np.max(np.abs(tr.theta))),
        "t_peak_theta": float(tr.t[np.argmax(np.abs(tr.theta))]),
        "peak_u1": float(np.max(np.abs(tr.u1))),
        "t_peak_u1": float(tr.t[np.argmax(np.abs(tr.u1))]),
        "peak_u2": float(np.max(np.abs(tr.u2))),
        "peak_tau1": float(np.max(np.abs(tr.tau1))),
        "peak_tau2": float(np.max(np.abs(tr.tau2))),
        "effort": float(np.trapezoid(power, tr.t)),
        "time_at_bound": float(np.sum(at_bound[:-1] * np.diff(tr.t))),
        "last_outside": float(tr.t[outside].max()) if outside.any() else -1.0,
    }


@pytest.mark.parametrize("name", ["switching", "parallel-parking", "switching-saturated", "attitude-tilted"])
def test_the_summary_is_that_of_every_step_whatever_the_sampling(name: str) -> None:
    every = _run(name, 1)
    sparse = _run(name, 10)
    m = sparse.metrics()
    assert m == every.metrics()  # bit for bit, whatever the trace's sampling
    ref = _from_trace(every)
    for key in ("peak_theta", "t_peak_theta", "peak_u1", "t_peak_u1", "peak_u2", "peak_tau1", "peak_tau2"):
        assert getattr(m, key) == ref[key], key  # the same states and the same inputs, exactly
    assert m.effort == pytest.approx(ref["effort"], rel=1e-12)
    assert m.time_at_bound == pytest.approx(ref["time_at_bound"], rel=1e-12, abs=1e-12)
    assert (m.last_outside if m.last_outside is not None else -1.0) == ref["last_outside"]
    assert m.t_end == every.t and m.steps == every.steps and m.status == every.status
    assert (m.final_position_error, m.final_heading_error) == pytest.approx(
        (float(np.hypot(*(every.state[:2] - [every.goal.x, every.goal.y]))), abs(wrap_angle(every.state[2]))),
        abs=1e-15,
    )


def test_the_switching_peaks_include_the_spike_at_the_heading_wrap() -> None:
    """At 10 ms samples the trace's peaks are 237 and 139 N m; the summary has the spike at t = 0.124 s,
    where the heading error jumps from +pi to -pi and so does the posture law's command."""
    sim = _run("switching", 10)
    tr = sim.trace()
    m = sim.metrics()
    assert float(np.max(np.abs(tr.u1))) == pytest.approx(236.7, abs=0.1)  # what the summary used to say
    assert m.peak_u1 == pytest.approx(471.0, abs=0.05) and m.t_peak_u1 == pytest.approx(0.124)
    assert m.peak_u2 == pytest.approx(167.8, abs=0.05) and m.t_peak_u2 == pytest.approx(0.124)
    fine = _run("switching", 1, 0.2).trace()
    i = int(np.argmax(np.abs(fine.u1)))
    assert wrap_angle(fine.psi[i - 1]) > 3.1 and wrap_angle(fine.psi[i]) < -3.1  # across the cut
    assert abs(fine.u1[i - 1]) < 10.0  # a jump, not a build-up


def test_a_stopped_run_summarizes_up_to_its_last_good_state() -> None:
    sim = _run("switching-saturated", 1)  # plain clipping at 5 N m: falls at 0.634 s
    m = sim.metrics()
    assert m.status == "fallen" and m.settling_time is None
    assert m.t_end == sim.t and m.steps == sim.steps
    ref = _from_trace(sim)
    assert m.peak_theta == ref["peak_theta"] < np.pi / 2
    assert m.effort == pytest.approx(ref["effort"], rel=1e-12)  # not a step more
    assert m.time_at_bound == pytest.approx(ref["time_at_bound"], rel=1e-12)
    assert m.time_at_bound == pytest.approx(m.t_end, rel=1e-12)  # clipped at every step from t = 0
    assert m.peak_u1 == m.peak_u2 == 5.0


def test_a_push_and_a_change_of_gains_keep_the_summary_exact() -> None:
    """The state before a push ends the steps so far (its inputs close the effort's last half step); the one
    after it starts the next. The trace, recorded at every step, holds both rows at the push's time. After a
    change of gains the summary goes on as a new run from that state would (its inputs under the new law)."""
    from smr_viz.model import State

    sc = load_scenario("parallel-parking")
    sim = sc.simulator(record_every=1)
    sim.step(300)
    sim.kick(1.5)
    sim.step(200)
    m1 = sim.metrics()
    ref = _from_trace(sim)
    assert m1.effort == pytest.approx(ref["effort"], rel=1e-12)
    assert m1.peak_theta == ref["peak_theta"] and m1.peak_u1 == ref["peak_u1"]
    new_gains = sim.gains.replace(k_b=12.0)
    rest = Simulator(sc.robot, new_gains, sc.config, State.from_array(sim.state), sc.goal)
    sim.set_gains(new_gains)
    sim.step(200)
    rest.step(200)
    assert np.array_equal(sim.state, rest.state)
    assert sim.metrics().effort == pytest.approx(m1.effort + rest.metrics().effort, rel=1e-12)
    sim.reset()
    assert sim.metrics().effort == 0.0 and sim.metrics().steps == 0


def test_settling_uses_the_band_it_was_given() -> None:
    sc = load_scenario("switching")
    tight = sc.simulator()
    wide = sc.simulator(settle_band=(0.05, 0.05))
    for sim in (tight, wide):
        sim.run_until(sc.config.duration)
    a, b = tight.metrics(), wide.metrics()
    assert a.settle_band == SETTLE_BAND and b.settle_band == (0.05, 0.05)
    assert a.settling_time is not None and b.settling_time is not None
    assert b.settling_time < a.settling_time
    assert a.settling_time == pytest.approx(17.17, abs=0.01)  # the README's figure
    with pytest.raises(ValueError, match="settling band"):
        sc.simulator(settle_band=(0.0, 0.05))
    d = a.as_dict()
    assert RunMetrics(**{**d, "settle_band": tuple(d["settle_band"])}) == a  # type: ignore[arg-type]


def test_the_cli_summary_reads_the_record(capsys) -> None:
    assert main(["simulate", "switching"]) == 0
    out = capsys.readouterr().out
    assert "max |u1|, |u2|  471 N m at 0.124 s, 167.8 N m at 0.124 s" in out
    assert "settling        17.17 s" in out and "effort" in out
    assert "from all 40000 integration steps, not from the 0.01 s samples" in out
    assert main(["simulate", "switching", "--sample-dt", "0.001"]) == 0
    out_fine = capsys.readouterr().out
    assert out_fine.replace("0.001 s samples", "0.01 s samples") == out
