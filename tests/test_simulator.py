"""The simulator wrapper: determinism, history, live parameter changes, stop statuses."""

import json
import subprocess
import sys

import numpy as np
import pytest

from smr_viz.kernels.control import control
from smr_viz.model import Posture, State
from smr_viz.params import Gains, SimConfig
from smr_viz.scenarios import load_scenario
from smr_viz.simulator import Simulator, simulate, step
from smr_viz.trace import TRACE_FIELDS, History, Trace


def test_same_inputs_give_bit_identical_traces():
    a = load_scenario("switching").simulator(record_every=1)
    b = load_scenario("switching").simulator(record_every=1)
    a.run_until(3.0)
    for _ in range(30):  # different chunking, same steps
        b.step(100)
    assert np.array_equal(a.trace().data, b.trace().data)


def test_pure_step_equals_the_wrapper():
    sim = load_scenario("parallel-parking").simulator()
    x0 = sim.state
    x1 = step(x0, sim.params, sim.dt)
    sim.step(1)
    assert np.array_equal(x1, sim.state)
    assert np.array_equal(x0, load_scenario("parallel-parking").initial.to_array())  # input untouched


def test_history_is_bounded_and_keeps_the_latest_rows():
    sim = Simulator(initial=State(theta=0.1), config=SimConfig(controller="balance"), record_every=1, capacity=50)
    sim.step(500)
    tr = sim.trace()
    assert len(tr) == 50
    assert tr.t[-1] == pytest.approx(0.5) and np.all(np.diff(tr.t) > 0)
    assert np.allclose(np.diff(tr.t), 1e-3)


def test_ring_buffer_wraps_in_order():
    h = History(4)
    for k in range(7):
        row = np.full((1, len(TRACE_FIELDS)), float(k))
        h.extend(row)
    assert h.rows()[:, 0].tolist() == [3.0, 4.0, 5.0, 6.0]
    h.extend(np.arange(10 * len(TRACE_FIELDS), dtype=float).reshape(10, -1))
    assert len(h) == 4 and h.rows()[-1, 0] == 9 * len(TRACE_FIELDS)


def test_ring_buffer_equals_a_list_of_its_last_rows():
    """Random extends (empty, shorter and longer than the capacity): rows() is always the last
    `capacity` rows in order, rows(since_t) the ones at t >= since_t, and a copy the caller may change."""
    rng = np.random.default_rng(7)
    for cap in (1, 3, 8):
        h, kept, t = History(cap), [], 0
        for _ in range(60):
            n = int(rng.integers(0, 2 * cap + 2))
            # times that never decrease and repeat (a push records a row at the last row's t)
            rows = np.repeat(np.floor(np.arange(t, t + n) / 2.0)[:, None], len(TRACE_FIELDS), axis=1)
            t += n
            h.extend(rows)
            kept = (kept + rows.tolist())[-cap:]
            want = np.array(kept).reshape(-1, len(TRACE_FIELDS))
            got = h.rows()
            np.testing.assert_array_equal(got, want)
            cut = float(rng.integers(0, t // 2 + 2))
            np.testing.assert_array_equal(h.rows(since_t=cut), want[want[:, 0] >= cut])
            got[:] = -1.0  # a copy: the history is unchanged
            np.testing.assert_array_equal(h.rows(), want)


def test_gain_and_goal_changes_take_effect_at_the_next_step_without_reset():
    sim = load_scenario("parallel-parking").simulator(record_every=1)
    sim.step(100)
    x_before, t_before = sim.state, sim.t
    sim.set_gains(Gains(sigma=-0.5))
    sim.set_goal(Posture(x=1.0))
    expected = step(x_before, sim.params, sim.dt)
    sim.step(1)
    assert sim.t == pytest.approx(t_before + sim.dt)
    assert np.array_equal(sim.state, expected)
    assert sim.params.sigma == -0.5 and sim.params.goal_x == 1.0


def test_kick_changes_the_pitch_rate_now():
    sim = Simulator(config=SimConfig(controller="balance"))
    sim.kick(1.5)
    assert sim.state[7] == 1.5
    with pytest.raises(ValueError, match="finite pitch-rate"):
        sim.kick(float("nan"))


def test_a_fall_stops_the_run_with_a_status_not_an_exception():
    sim = Simulator(config=SimConfig(controller="none"), initial=State(theta=0.1))
    assert sim.step(10_000) == "fallen"
    assert sim.stopped and "the body fell" in sim.message()
    t = sim.t
    assert sim.step(10) == "fallen" and sim.t == t  # stays stopped until reset
    sim.reset()
    assert sim.status == "ok" and sim.t == 0.0


def test_a_non_finite_state_is_reported_as_diverged():
    sim = Simulator(config=SimConfig(controller="balance"))
    sim.set_state(np.array([0, 0, 0, 0, 0.1, 0, np.inf, 0.0]))
    assert sim.step(5) == "diverged"
    assert "diverged" in sim.message()


def test_a_divergence_says_where_the_run_was_lost_and_what_sigma_says_there():
    # Parallel parking's first turn (u2 = 225 N m at t = 0) loses the robot at sigma = -0.45, inside the
    # stable interval (-0.767, 0) for its gains: the message used to blame "sigma outside its stable range".
    base = load_scenario("parallel-parking")
    inside = base.replace(gains=base.gains.replace(sigma=-0.45)).simulator()
    assert inside.run_until(1.0) == "diverged"
    msg = inside.message()
    assert "sigma = -0.45 holds the upright" in msg and "far from it" in msg
    theta = float(inside.state[4])
    assert f"theta = {theta:.3g} rad" in msg and abs(theta) > 0.1
    assert "outside" not in msg
    outside = base.replace(gains=base.gains.replace(sigma=-0.9)).simulator()
    assert outside.run_until(1.0) == "diverged"
    assert "sigma = -0.9 does not hold the upright for these gains" in outside.message()


def test_outside_the_eq17_interval_the_cl_oscillation_falls():
    res = simulate(gains=Gains(sigma=-4.0, k_c=1, k_d=0), config=SimConfig(controller="balance", duration=10),
                   initial=State(theta=0.3))  # fmt: skip
    assert res.status == "fallen"


def test_trace_export_round_trip(tmp_path):
    res = simulate(config=SimConfig(duration=0.5), initial=State(y=1.0))
    tr = res.trace
    assert isinstance(tr, Trace) and tr["t"][0] == 0.0 and tr.t[-1] == pytest.approx(0.5)
    csv_path, json_path = tmp_path / "a.csv", tmp_path / "a.json"
    tr.write(csv_path)
    tr.write(json_path, {"status": res.status})
    back = np.loadtxt(csv_path, delimiter=",", skiprows=1)
    assert np.array_equal(back, tr.data)  # repr() of floats round-trips exactly
    doc = json.loads(json_path.read_text())
    assert doc["status"] == "ok" and doc["columns"]["y"][0] == 1.0
    with pytest.raises(ValueError, match="must end in .csv, .json or .parquet"):
        tr.write(tmp_path / "a.txt")
    with pytest.raises(KeyError, match="no trace field 'zeta'"):
        tr["zeta"]


def test_trace_rows_record_the_applied_inputs_and_wheel_torques():
    sim = load_scenario("switching").simulator(record_every=1)
    sim.step(10)
    tr = sim.trace()
    u1, u2 = control(sim.state, sim.params)
    assert tr.u1[-1] == u1 and tr.u2[-1] == u2
    # virtual work: u1 = tau1 + tau2, u2 = (l / 2r)(tau1 - tau2) (tau1 on the right wheel)
    r, l = sim.robot.r, sim.robot.l
    np.testing.assert_allclose(tr.tau1 + tr.tau2, tr.u1, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(0.5 * l / r * (tr.tau1 - tr.tau2), tr.u2, rtol=1e-12, atol=1e-12)


def _energy_residuals(tr, robot):
    """E(T) - E(0) minus the motors' work, from the tau columns per wheel, from u1 and u2, and from the tau
    columns with the wheels swapped; Simpson's rule on the samples."""
    from scipy.integrate import simpson

    k = 0.5 * robot.l / robot.r * tr.psi_dot  # phi1,2_dot = varphi_dot +- (l / 2r) psi_dot
    rel1 = tr.varphi_dot + k - tr.theta_dot  # the right wheel relative to the body
    rel2 = tr.varphi_dot - k - tr.theta_dot
    dE = tr.E[-1] - tr.E[0]
    p_tau = tr.tau1 * rel1 + tr.tau2 * rel2
    p_u = tr.u1 * (tr.varphi_dot - tr.theta_dot) + tr.u2 * tr.psi_dot
    p_swapped = tr.tau2 * rel1 + tr.tau1 * rel2
    return tuple(float(dE - simpson(pw, x=tr.t)) for pw in (p_tau, p_u, p_swapped))


def test_the_energy_balance_closes_with_the_wheel_torque_columns():
    """Trust issue, item 3: E(T) - E(0) = the integral of tau1 (phi1_dot - theta_dot) + tau2 (phi2_dot - theta_dot)
    over parallel parking (40 s, 1 ms samples), with phi1 the right wheel's angle varphi + (l / 2r) psi.

    Measured: 6.8e-6 J from the tau columns and the same from u1, u2 (Simpson's rule on 1 ms samples; the
    trapezoidal rule leaves 0.011 J, its own O(dt^2) error), against 88 J of work done in and out
    (the integral of the absolute power). The old columns tau1,2 = u1 +- (l / 2r) u2 left 0.77 J; the
    wheels swapped leave 1.0 J. The bound 1e-4 J is 15x the measured residual."""
    sc = load_scenario("parallel-parking")
    sim = sc.simulator(record_every=1)
    sim.run_until(sc.config.duration)
    tr = sim.trace()
    assert len(tr) == 40_001
    res_tau, res_u, res_swapped = _energy_residuals(tr, sc.robot)
    assert abs(res_u) < 1e-4
    assert abs(res_tau) < 1e-4
    assert res_tau == pytest.approx(res_u, abs=1e-9)
    assert abs(res_swapped) > 0.1  # the balance tells the wheels apart


def test_trace_has_the_balance_input_and_the_lyapunov_function():
    """u_s (eq. 19 inside u1) and F (eq. 23) are trace columns: u_s as the app's budget readout computes it, F
    in closed form at parallel parking's start: P0 = [0, 0, 2], so s = (0, 2), psi~ = -pi/2 blended by
    w = |s|^2 / (|s|^2 + eps^2), F = |s|^2 + (k_F + 1) (w pi / 2)^2."""
    from smr_viz.kernels.posture import posture_terms
    from smr_viz.model import POSTURE_EPS
    from smr_viz.simulator import inputs_at

    sc = load_scenario("parallel-parking")
    sim = sc.simulator(record_every=1)
    w = 4.0 / (4.0 + POSTURE_EPS**2)
    assert sim.trace().F[0] == pytest.approx(4.0 + (sc.gains.k_F + 1.0) * (w * np.pi / 2) ** 2, rel=1e-12)
    sim.step(20)
    tr = sim.trace()
    assert tr.u_s[-1] == inputs_at(sim.state, sim.params)[2]
    assert tr.F[-1] == posture_terms(sim.state, sim.params)[6]
    assert tr.u_s[-1] != tr.u1[-1]  # the posture law adds to it
    # no controller: no balance input; the Lyapunov function is still that of the posture error
    none = Simulator(config=SimConfig(controller="none"), initial=State(y=1.0))
    none.step(5)
    assert np.all(none.trace().u_s == 0.0) and np.all(none.trace().F > 1.0)


def test_importing_the_core_does_not_import_viser():
    code = "import sys, smr_viz, smr_viz.simulator, smr_viz.cli, smr_viz.analysis; print('viser' in sys.modules)"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "False"


def test_a_trace_adopts_an_array_of_trace_rows_without_copying_it():
    rows = np.zeros((3, len(TRACE_FIELDS)))
    tr = Trace.adopt(rows)
    assert tr.data is rows and not rows.flags.writeable and len(tr) == 3
    with pytest.raises(ValueError, match=rf"float64 array of shape \(n, {len(TRACE_FIELDS)}\), got float64 \(3, 4\)"):
        Trace.adopt(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="got float32"):
        Trace.adopt(np.zeros((3, len(TRACE_FIELDS)), dtype=np.float32))


def test_every_sigma_of_the_stable_interval_runs_in_every_mode() -> None:
    """Trust issue, item 1: sigma over the whole stable interval (step 0.01) x every controller, saturation,
    balance law, posture sign and bound builds a simulator and runs 1 s without an exception (a run may
    fall or diverge: that is a status, not an error). sigma = -0.7 used to raise in the layer's budget.

    The one refusal allowed is the stated one of item 2: the grid's last sigma (-0.007) makes the CL law's
    loop too stiff for dt = 1 ms (409 substeps per step, more than MAX_SUBSTEPS), refused with a
    StiffLoopError naming a dt that works; with the LQR baseline or no controller it runs."""
    import itertools

    from smr_viz.analysis import stable_sigma_interval
    from smr_viz.control.stiffness import MAX_SUBSTEPS, StiffLoopError
    from smr_viz.params import BALANCE_LAWS, CONTROLLER_MODES, POSTURE_SIGNS, SATURATIONS, RobotParams

    lo, hi = stable_sigma_interval(RobotParams(), Gains())
    sigmas = np.arange(lo + 1e-6, hi, 0.01)
    assert len(sigmas) >= 76
    scn = load_scenario("parallel-parking")
    statuses = set()
    refused: set[float] = set()
    for sigma in sigmas:
        gains = scn.gains.replace(sigma=float(sigma))
        for controller, saturation, balance, sign, u_max in itertools.product(
            CONTROLLER_MODES, SATURATIONS, BALANCE_LAWS, POSTURE_SIGNS, (None, 5.0)
        ):
            cfg = scn.config.replace(
                controller=controller, saturation=saturation, balance=balance, posture_sign=sign, u_max=u_max
            )
            try:
                sim = Simulator(scn.robot, gains, cfg, scn.initial, scn.goal, record_every=100, capacity=16)
            except StiffLoopError as e:
                assert controller != "none" and balance == "cl" and sigma > -0.01, (sigma, controller, balance)
                assert f"more than the {MAX_SUBSTEPS} allowed; use dt <=" in str(e)
                refused.add(float(sigma))
                continue
            statuses.add(sim.step(1000))
    assert statuses <= {"ok", "fallen", "diverged"} and "ok" in statuses
    assert len(refused) <= 1


# ---- branching from a recorded instant ------------------------------------------------------------
BRANCH_RUNS = [
    ("switching", []),
    ("switching-saturated", ["saturation=aware"]),  # the aware layer's governor keeps no state either
    ("parallel-parking", ["balance=lqr"]),
    ("free-oscillation", []),
]


def _scenario(name, settings):
    from smr_viz.settings import apply_settings

    return apply_settings(load_scenario(name), settings)


@pytest.mark.parametrize(("name", "settings"), BRANCH_RUNS, ids=lambda v: v if isinstance(v, str) else " ".join(v))
def test_a_branch_with_unchanged_settings_repeats_the_recorded_run_bit_for_bit(name, settings):
    """A trace row is a complete restart point: the state (all 8 entries) is all a controller reads."""
    sim = _scenario(name, settings).simulator()
    sim.run_until(10.0)
    full = sim.trace()
    ghost = sim.branch(4.0)
    assert np.array_equal(ghost.data, full.data)  # the run branched from, whole
    assert sim.t == 4.0 and sim.trace()["t"][-1] == 4.0 and sim.status == "ok"
    sim.run_until(10.0)
    assert np.array_equal(sim.trace().data, full.data)
    m = sim.metrics()  # the summary restarts at the branch instant
    after = full["t"] >= 4.0
    assert m.t_end == 10.0 and m.t_peak_theta >= 4.0
    assert m.peak_theta >= np.max(np.abs(full["theta"][after]))


def test_two_branches_from_one_instant_with_the_settings_in_force_are_identical():
    sim = load_scenario("parallel-parking").simulator()
    sim.run_until(8.0)
    original = sim.trace()
    sim.set_gains(sim.gains.replace(k_d=2.0, kappa=8.0))
    sim.branch(3.0)
    sim.run_until(12.0)
    first = sim.trace()
    sim.run_until(15.0)  # run on, then branch again from the same instant
    sim.branch(3.0)
    sim.run_until(12.0)
    second = sim.trace()
    assert np.array_equal(first.data, second.data)
    k = np.count_nonzero(original["t"] <= 3.0)
    assert np.array_equal(first.data[:k], original.data[:k])  # the recording up to the branch is kept
    assert not np.array_equal(first["theta"][k : k + 100], original["theta"][k : k + 100])  # new gains took effect


def test_a_branch_from_another_runs_trace_read_back_from_csv_continues_it(tmp_path):
    """The CSV's full-precision state restarts a fresh simulator exactly where the recorded run was."""
    sc = load_scenario("switching")
    sim = sc.simulator()
    sim.run_until(6.0)
    path = tmp_path / "run.csv"
    sim.trace().write(path)
    back = Trace(np.loadtxt(path, delimiter=",", skiprows=1))
    fresh = sc.simulator()
    fresh.branch(2.5, trace=back)
    fresh.run_until(6.0)
    assert np.array_equal(fresh.trace().data, sim.trace().data)


def test_a_branch_at_a_push_restarts_from_the_pushed_state():
    sim = load_scenario("parallel-parking").simulator()
    sim.run_until(2.0)
    sim.kick(1.0)
    sim.run_until(5.0)
    full = sim.trace()
    sim.branch(2.0)  # the row after the push, at the same instant
    assert sim.state[7] == full["theta_dot"][np.flatnonzero(full["t"] == 2.0)[-1]]
    sim.run_until(5.0)
    assert np.array_equal(sim.trace().data, full.data)


def test_a_branch_keeps_the_pushes_up_to_its_instant():
    sim = load_scenario("parallel-parking").simulator()
    for t, push in ((1.0, 0.5), (3.0, -0.5)):
        sim.run_until(t)
        sim.kick(push)
    sim.run_until(4.0)
    assert sim.pushes == ((1.0, 0.5), (3.0, -0.5))
    sim.branch(2.0)
    assert sim.pushes == ((1.0, 0.5),)
    sim.reset()
    assert sim.pushes == ()


def test_a_fallen_run_branched_with_new_settings_runs_again():
    sim = load_scenario("switching-saturated").simulator()  # plain clipping at 5 N m falls at 0.63 s
    sim.run_until(5.0)
    assert sim.status == "fallen"
    sim.set_config(sim.config.replace(saturation="aware"))
    sim.branch(0.1)  # (from 0.2 s on the clipped robot leans too far for 5 N m to catch it: it falls again)
    assert sim.run_until(5.0) == "ok" and sim.t == 5.0


@pytest.mark.parametrize(("t", "needle"), [(-1.0, "no recorded state at or before t = -1"),
                                           (float("nan"), "finite number"), ("1", "finite number")])  # fmt: skip
def test_a_branch_outside_the_recording_is_refused_and_changes_nothing(t, needle):
    sim = load_scenario("parallel-parking").simulator()
    sim.run_until(1.0)
    before = sim.trace()
    with pytest.raises(ValueError, match=needle):
        sim.branch(t)
    assert sim.t == 1.0 and np.array_equal(sim.trace().data, before.data)


def test_a_branch_from_a_trace_off_the_step_grid_is_refused():
    sim = load_scenario("parallel-parking").simulator()
    rows = np.zeros((1, len(TRACE_FIELDS)))
    rows[0, 0] = 0.0005  # half a step of dt = 1 ms
    with pytest.raises(ValueError, match="not a whole number of steps"):
        sim.branch(1.0, trace=Trace(rows))


def test_settings_changed_before_the_first_step_are_in_the_first_row():
    """A run that has not started takes new settings as its own: the row at t = 0 holds the new law's inputs, as
    a simulator made with them records it (the app changes gains at t = 0; a scenario file replays the run)."""
    scn = load_scenario("parallel-parking")
    sim = scn.simulator()
    sim.set_gains(scn.gains.replace(k_b=12.5))
    sim.set_config(scn.config.replace(u_max=30.0))
    fresh = scn.replace(gains=scn.gains.replace(k_b=12.5), config=scn.config.replace(u_max=30.0)).simulator()
    assert np.array_equal(sim.trace().data, fresh.trace().data) and len(sim.trace()) == 1
    sim.step(10)
    sim.set_gains(scn.gains)  # once the run has started, its rows stay as recorded
    assert np.array_equal(sim.trace().data[0], fresh.trace().data[0])
