"""The fast path (compiled scalar RK4) against independent reference paths.

- reference path: the numpy matrix model (smr_viz.dynamics.forward_dynamics) driven by the
  same controller functions run as plain Python (the kernels' source, not compiled), and
  integrated by an RK4 written here;
- a high-accuracy adaptive integrator (scipy DOP853, rtol 1e-12) on the compiled right-hand side;
- repeat runs, chunked stepping and the batched kernel, which must reproduce the same bits.

No timings here; speed is measured by bench/.
"""

from __future__ import annotations

import types

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from smr_viz import dynamics
from smr_viz.kernels.batch import run_batch
from smr_viz.kernels.control import closed_loop_rhs, control
from smr_viz.kernels.integrate import run_steps, run_steps_holding_gil
from smr_viz.kernels.interpreted import interpreted_kernels
from smr_viz.kernels.metrics import M_T, M_THETA, fold_state
from smr_viz.kernels.record import N_COLS, SAT_AWARE, STATUS_DIVERGED, STATUS_FALLEN, STATUS_OK
from smr_viz.metrics import new_records
from smr_viz.scenarios import load_scenario

SCENARIOS = ("parallel-parking", "switching")
HORIZON = 10.0  # s
DT = 1e-3
EVERY = 10  # steps per recorded row


@pytest.fixture(scope="module")
def py_kernels() -> types.SimpleNamespace:
    return interpreted_kernels()


def fast_trace(name: str, horizon: float = HORIZON) -> np.ndarray:
    """States every EVERY steps from the simulator the app and the CLI use."""
    sim = load_scenario(name).simulator(record_every=EVERY)
    sim.run_until(horizon)
    assert sim.status == "ok"
    return np.array(sim.trace().data[:, 1:9])


def reference_trace(name: str, py_kernels: types.SimpleNamespace, horizon: float = HORIZON) -> np.ndarray:
    """numpy matrix dynamics + interpreted controller, classical RK4 written out here."""
    sc = load_scenario(name)
    p = sc.simulator().params
    robot = sc.robot

    def f(x: np.ndarray) -> np.ndarray:
        u = np.array(py_kernels.control(x, p))
        return dynamics.forward_dynamics(0.0, x, u, robot)

    x = sc.initial.to_array()
    rows = [x.copy()]
    for k in range(1, round(horizon / DT) + 1):
        k1 = f(x)
        k2 = f(x + 0.5 * DT * k1)
        k3 = f(x + 0.5 * DT * k2)
        k4 = f(x + DT * k3)
        x = x + DT / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        if k % EVERY == 0:
            rows.append(x.copy())
    return np.array(rows)


def test_interpreted_kernels_are_really_interpreted(py_kernels: types.SimpleNamespace) -> None:
    """The reference controller runs no compiled code (else the comparison below would be circular)."""
    assert isinstance(py_kernels.control, types.FunctionType)
    assert isinstance(py_kernels.control.__globals__["backstepping_input"], types.FunctionType)
    assert isinstance(py_kernels.posture_terms.__globals__["alpha_and_derivative"], types.FunctionType)
    assert isinstance(py_kernels.posture_terms.__globals__["sincos"], types.FunctionType)  # smr_viz.kernels.trig too
    assert isinstance(py_kernels.state_derivative.__globals__["sincos"], types.FunctionType)
    assert isinstance(py_kernels.run_steps_into.__globals__["rk4_step"], types.FunctionType)
    x = load_scenario("switching").initial.to_array()
    p = load_scenario("switching").simulator().params
    # the interpreted controller equals the compiled one at a state (same arithmetic, same bits or nearly)
    assert np.allclose(py_kernels.control(x, p), control(x, p), rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("name", SCENARIOS)
def test_fast_path_matches_numpy_reference(name: str, py_kernels: types.SimpleNamespace) -> None:
    """Goal 5 of the performance issue: fast and reference paths agree to 1e-9 over 10 s."""
    fast = fast_trace(name)
    ref = reference_trace(name, py_kernels)
    assert fast.shape == ref.shape
    # the motion is not trivial: the robot really drives and leans
    assert np.ptp(ref[:, 0]) + np.ptp(ref[:, 1]) > 0.5
    assert np.max(np.abs(ref[:, 4])) > 0.05
    np.testing.assert_allclose(fast, ref, rtol=0.0, atol=1e-9)


# Measured max |RK4(dt = 1 ms) - DOP853(rtol = atol = 1e-12)| over the states (every 10 ms
# for parallel-parking, every 1 ms for switching): 9.4e-7 and 2.0e-6, both in the first
# milliseconds, where the yaw rate picks up ~300 rad/s^2 and RK4's O(dt^4) error is largest
# (after 1 s the parallel-parking difference is 1.1e-9). The bound leaves a margin of ~2.5x.
# Switching is compared only up to 0.12 s: at t = 0.125 s its heading error crosses +-pi,
# where the SE(2) logarithm of eq. 21 jumps (xi_bar_1 goes from -31 to +31), so the
# closed-loop right-hand side is discontinuous and the two integrators land O(dt) apart.
RK4_VS_DOP853_TOL = 5e-6


@pytest.mark.parametrize(("name", "horizon", "every"), [("parallel-parking", HORIZON, EVERY), ("switching", 0.12, 1)])
def test_fast_path_matches_dop853(name: str, horizon: float, every: int) -> None:
    sc = load_scenario(name)
    p = sc.simulator().params
    out = np.empty(8)

    def f(_t: float, x: np.ndarray) -> np.ndarray:
        closed_loop_rhs(x, p, out)
        return out.copy()

    t_eval = np.arange(0, round(horizon / DT) + 1, every) * DT
    sol = solve_ivp(f, (0.0, horizon), sc.initial.to_array(), method="DOP853", rtol=1e-12, atol=1e-12, t_eval=t_eval)
    assert sol.success
    sim = sc.simulator(record_every=every)
    sim.run_until(horizon)
    fast = sim.trace().data[:, 1:9]
    np.testing.assert_allclose(fast, sol.y.T, rtol=0.0, atol=RK4_VS_DOP853_TOL)


def test_rk4_error_is_fourth_order() -> None:
    """Halving dt cuts the error against DOP853 by ~2^4 = 16 (a broken stage would give 2 or 4)."""
    sc = load_scenario("parallel-parking")
    p = sc.simulator().params
    out = np.empty(8)

    def f(_t: float, x: np.ndarray) -> np.ndarray:
        closed_loop_rhs(x, p, out)
        return out.copy()

    horizon = 0.2
    sol = solve_ivp(f, (0.0, horizon), sc.initial.to_array(), method="DOP853", rtol=1e-13, atol=1e-13)
    errors = []
    for dt in (2e-3, 1e-3):
        x = sc.initial.to_array()
        st, _done, _rows = run_steps(x, p, dt, 0, round(horizon / dt), 0, np.empty((1, N_COLS)), new_records(2))
        assert st == STATUS_OK
        errors.append(np.max(np.abs(x - sol.y[:, -1])))
    assert 10.0 < errors[0] / errors[1] < 24.0, errors


@pytest.mark.parametrize("name", [*SCENARIOS, "switching-saturated", "attitude-tilted"])
def test_repeat_runs_are_bit_identical(name: str) -> None:
    a = load_scenario(name).simulator(record_every=1)
    b = load_scenario(name).simulator(record_every=1)
    a.run_until(3.0)
    b.run_until(3.0)
    assert np.array_equal(a.trace().data, b.trace().data)
    # a reset replays the same bits too
    a.reset()
    a.run_until(3.0)
    assert np.array_equal(a.trace().data, b.trace().data)


def test_chunked_stepping_is_bit_identical() -> None:
    """The app steps in small chunks; the CLI in one call: the same run either way."""
    whole = load_scenario("switching").simulator(record_every=7)
    whole.step(3000)
    parts = load_scenario("switching").simulator(record_every=7)
    sizes = [1, 2, 3, 16, 17, 100, 1000]
    done = 0
    i = 0
    while done < 3000:
        n = min(sizes[i % len(sizes)], 3000 - done)
        parts.step(n)
        done += n
        i += 1
    assert np.array_equal(whole.state, parts.state)
    assert np.array_equal(whole.trace().data, parts.trace().data)


def test_pure_step_equals_run_steps() -> None:
    from smr_viz.simulator import step

    sim = load_scenario("parallel-parking").simulator()
    x = sim.state
    for _ in range(50):
        x = step(x, sim.params, sim.dt)
    sim.step(50)
    assert np.array_equal(x, sim.state)


@pytest.mark.parametrize(
    ("name", "aware", "n_robots", "n_steps"),
    [
        ("switching", False, 24, 1500),  # one block, padded
        ("switching", False, 150, 600),  # two full blocks of 64 and a padded one
        ("switching-saturated", False, 150, 600),  # clipped at u_max = 5 N m, in the blocks
        ("switching-saturated", True, 40, 600),  # the saturation-aware layer: the per-robot path
        ("free-oscillation", False, 70, 600),  # the balance law alone, in the blocks
    ],
)
def test_run_batch_equals_run_steps_robot_by_robot(name: str, aware: bool, n_robots: int, n_steps: int) -> None:
    sc = load_scenario(name)
    p = sc.simulator().params
    if aware:
        p = p._replace(saturation=SAT_AWARE)
    rng = np.random.default_rng(4)
    X0 = np.tile(sc.initial.to_array(), (n_robots, 1))
    X0[:, 4] = rng.uniform(-0.8, 0.8, n_robots)  # some of these fall
    X0[:, 7] = rng.uniform(-2.0, 2.0, n_robots)
    X = X0.copy()
    status = np.full(n_robots, -1, dtype=np.int64)
    records = new_records(n_robots)
    run_batch(X, p, DT, n_steps, status, records)
    assert {int(s) for s in status} <= {STATUS_OK, STATUS_FALLEN, STATUS_DIVERGED}
    if name == "switching":
        assert len(set(status.tolist())) > 1, "the sample should contain robots that fall and robots that do not"
    for i in range(n_robots):
        x = X0[i].copy()
        rec = np.empty((n_steps + 1, N_COLS))
        acc = new_records(2)
        st, done, rows = run_steps(x, p, DT, 0, n_steps, 1, rec, acc)
        assert st == status[i]
        assert np.array_equal(x, X[i])
        fold_state(acc[0], x, p)
        assert np.array_equal(acc[0], records[i])  # the summaries too, bit for bit
        assert records[i, M_THETA] == max(abs(X0[i, 4]), float(np.max(np.abs(rec[:rows, 5]))))
        assert records[i, M_T] == done * DT
        if st == STATUS_OK:
            assert done == n_steps


def test_short_steps_keep_the_gil_and_long_ones_release_it() -> None:
    """Simulator.step(n) calls the kernel that keeps the GIL for n <= GIL_RELEASE_STEPS (the app's
    frames) and the one that releases it above; the two are the same code, bit for bit."""
    from smr_viz import simulator as S

    if hasattr(run_steps, "targetoptions"):  # compiled (numba present and not SMR_VIZ_NO_JIT)
        assert run_steps.targetoptions["nogil"] is True
        assert run_steps_holding_gil.targetoptions["nogil"] is False
    assert S.stepper(1) is S.stepper(S.GIL_RELEASE_STEPS) is run_steps_holding_gil
    assert S.stepper(S.GIL_RELEASE_STEPS + 1) is run_steps
    sc = load_scenario("switching")
    a = sc.simulator(record_every=7)
    b = sc.simulator(record_every=7)
    for _ in range(3):
        a.step(S.GIL_RELEASE_STEPS)  # kept
    b.step(3 * S.GIL_RELEASE_STEPS)  # released
    assert np.array_equal(a.state, b.state)
    np.testing.assert_array_equal(a.trace().data, b.trace().data)
