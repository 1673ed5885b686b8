"""The kernels by dependency injection (smr_viz.kernels.backend): the interpreted kernels give the compiled ones'
bits, so the live app can start on them and switch at a step boundary without changing a number."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from smr_viz.control.stiffness import closed_loop_jacobian
from smr_viz.kernels import backend
from smr_viz.model import kernel_params
from smr_viz.scenarios import bundled_scenarios, load_scenario
from smr_viz.simulator import Simulator, step

INTERPRETED = backend.interpreted()
COMPILED = backend.compiled()


def _same_run(a: Simulator, b: Simulator) -> None:
    np.testing.assert_array_equal(a.state, b.state)
    np.testing.assert_array_equal(a.trace().data, b.trace().data)
    assert a.params == b.params and a.metrics() == b.metrics() and a.status == b.status and a.steps == b.steps


def test_the_backends_are_what_they_say() -> None:
    assert COMPILED.is_compiled and not INTERPRETED.is_compiled
    assert hasattr(COMPILED.run_steps, "py_func") and not hasattr(INTERPRETED.run_steps, "py_func")
    assert Simulator().backend is COMPILED
    assert load_scenario("switching").simulator(backend=INTERPRETED).backend is INTERPRETED


@pytest.mark.parametrize("name", bundled_scenarios())
def test_interpreted_and_compiled_runs_are_bit_identical(name: str) -> None:
    sc = load_scenario(name)
    a = sc.simulator(backend=INTERPRETED)
    b = sc.simulator()
    a.run_until(1.5)
    b.run_until(1.5)
    _same_run(a, b)


def test_a_switch_at_a_step_boundary_changes_no_number() -> None:
    """Interpreted, then compiled from step 700 on (with a push and a gain change on the interpreted side), equals the
    run on the compiled kernels throughout; and back again."""
    sc = load_scenario("switching")
    runs = [sc.simulator(backend=INTERPRETED), sc.simulator()]
    for sim in runs:
        sim.step(350)
        sim.kick(0.3)
        sim.set_gains(sim.gains.replace(k_d=sim.gains.k_d * 1.1))
        sim.step(350)
    runs[0].use_backend(COMPILED)
    for sim in runs:
        sim.step(2500)  # a long call: the GIL-releasing loop
    _same_run(*runs)
    runs[1].use_backend(INTERPRETED)
    for sim in runs:
        sim.step(40)
    _same_run(*runs)


def test_the_substep_rule_gives_the_same_record_on_both() -> None:
    """kernel_params evaluates the closed loop (its Jacobian at the goal) with the kernels it is given: a stiff loop
    (sigma = -0.05: 8 substeps) gets the same record, substeps and rate included, from either."""
    sc = load_scenario("parallel-parking")
    gains = sc.gains.replace(sigma=-0.05)
    p_i = kernel_params(sc.robot, gains, sc.config, sc.goal, kernels=INTERPRETED)
    p_c = kernel_params(sc.robot, gains, sc.config, sc.goal)
    assert p_i == p_c and p_c.substeps == 8
    np.testing.assert_array_equal(closed_loop_jacobian(p_c, kernels=INTERPRETED), closed_loop_jacobian(p_c))
    x = sc.initial.to_array()
    np.testing.assert_array_equal(step(x, p_c, 1e-3, INTERPRETED), step(x, p_c, 1e-3))


def test_the_entry_points_file_is_plain_data_read_back_only_into_the_kernels_types(tmp_path) -> None:
    import json

    import numba
    from numba import types

    from smr_viz.app import backends
    from smr_viz.params import Gains, RobotParams, SimConfig

    record = numba.typeof(kernel_params(RobotParams(), Gains(), SimConfig()))
    sig = (types.Array(types.float64, 2, "F"), types.Array(types.int64, 1, "C", readonly=True), types.boolean)
    described = [[backends._describe(t) for t in (*sig, record, types.float64, types.int64)]]
    path = tmp_path / backends.ENTRY_FILE
    path.write_text(json.dumps({"kernels.run_steps": described, "not.an.entry.point": described}))
    back = backends._read_signatures(str(path))
    assert back == {"kernels.run_steps": [(*sig, record, types.float64, types.int64)]}
    # anything else is refused as a whole (the file is then built again), never evaluated
    for bad in (
        [[{"scalar": "__import__('os')"}]],
        [[{"record": "os.system"}]],
        [[{"array": "object", "ndim": 1, "layout": "C", "readonly": False}]],
        [[{"array": "float64", "ndim": 1, "layout": "C", "readonly": False, "extra": 1}]],
        [["float64"]],
    ):
        path.write_text(json.dumps({"kernels.run_steps": bad}))
        assert backends._read_signatures(str(path)) is None
    path.write_bytes(b"\x80\x04pickle")
    assert backends._read_signatures(str(path)) is None


def test_servers_sharing_a_cache_run_one_compiling_process_and_the_others_load_what_it_wrote(tmp_path) -> None:
    import threading

    from smr_viz import arrays
    from smr_viz.app import backends

    path = str(tmp_path / backends.ENTRY_FILE)
    started, release = threading.Event(), threading.Event()
    compiles: list[int] = []

    class Counting(backends.LiveKernels):
        def _compile(self, out: str) -> None:  # stands in for the compiling process
            compiles.append(id(self))
            started.set()
            release.wait(10)
            backends.save_signatures(out)

    a, b = Counting(), Counting()
    try:
        first = threading.Thread(target=a._run, args=(path,))
        first.start()
        assert started.wait(10)
        second = threading.Thread(target=b._run, args=(path,))
        second.start()
        second.join(0.5)
        assert second.is_alive() and b.state != "compiled"  # it waits for the lock, it does not compile
        release.set()
        first.join(10)
        second.join(10)
        assert compiles == [id(a)]
        assert a.state == b.state == "compiled", (a._error, b._error)
    finally:
        release.set()
        arrays.use_compiled(True)


def test_a_server_stopped_while_another_compiles_stops_waiting(tmp_path) -> None:
    import threading

    from smr_viz.app import backends

    lock = str(tmp_path / "x.lock")
    stopping = threading.Event()
    with backends._one_at_a_time(lock, stopping) as mine:
        assert mine
        got: list[bool] = []
        waiter = threading.Thread(target=lambda: got.append(backends._one_at_a_time(lock, stopping).__enter__()))
        waiter.start()
        waiter.join(0.5)
        assert waiter.is_alive()
        stopping.set()
        waiter.join(10)
        assert got == [False]


def test_the_entry_points_file_is_named_by_the_apps_sources_and_lists_the_analyses_kernels(tmp_path) -> None:
    """An app whose views or analyses changed calls the kernels differently: its entry-points file is another one,
    so the warm-up runs again instead of the server compiling; and the analyses' kernels are entry points."""
    import shutil

    from smr_viz.app import backends

    app_dir = tmp_path / "app"
    shutil.copytree(Path(backends.__file__).parent, app_dir, ignore=shutil.ignore_patterns("__pycache__"))
    assert backends.app_stamp(str(app_dir)) == backends.app_stamp()
    assert f"entry-points-{backends.app_stamp()}.json" == backends.ENTRY_FILE
    view = app_dir / "analysis_panel.py"
    view.write_text(view.read_text() + "\n# another view\n")
    assert backends.app_stamp(str(app_dir)) != backends.app_stamp()
    points = backends.entry_points()
    for name in backends.ANALYSIS_ENTRY_POINTS:
        assert f"kernels.{name}" in points
