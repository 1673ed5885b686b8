"""A design-space sweep's rows are the one-robot simulator's runs (Simulator.metrics()), bit for bit, whatever the
chunk a configuration falls in and whether its group runs in run_batch's blocks or robot by robot."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pyarrow as pa
import pytest
from sweep_specs import GRID, RANDOM, write

from smr_viz.designsweep import chunks
from smr_viz.designsweep.chunks import BATCH_FROM, SweepPlan, chunk_size, run_chunk
from smr_viz.designsweep.spec import SweepSpec, parse_spec, read_spec
from smr_viz.kernels.batch import LANES
from smr_viz.model import State
from smr_viz.scenarios import Scenario
from smr_viz.simulator import Simulator


def rows_of(plan: SweepPlan) -> pa.Table:
    return pa.concat_tables([run_chunk(plan, i) for i in range(plan.chunks)])


def simulate(base: Scenario, row: dict, band: tuple[float, float]) -> Simulator:
    """The configuration of ``row`` built from the base scenario's dataclasses (not through --set), run alone."""
    robot, gains, config, initial = base.robot, base.gains, base.config, base.initial
    for name, v in row.items():
        if name in {f.name for f in dataclasses.fields(robot)}:
            robot = robot.replace(**{name: v})
        elif name in {f.name for f in dataclasses.fields(gains)}:
            gains = gains.replace(**{name: v})
        elif name in ("saturation", "u_max"):
            config = config.replace(**{name: v})
        elif name.startswith("initial."):
            initial = initial.replace(**{name[8:]: v})
    sim = Simulator(robot, gains, config, initial, base.goal, settle_band=band)
    sim.run_until(config.duration)
    return sim


def check_rows(spec: SweepSpec, table: pa.Table) -> None:
    assert table.num_rows == spec.configurations
    assert table.column("index").to_pylist() == list(range(spec.configurations))
    axes = [a.name for a in spec.axes]
    for row in table.to_pylist():
        sim = simulate(spec.base, {k: row[k] for k in axes}, spec.band)
        m = sim.metrics()
        assert row["status"] == m.status, row
        for name in spec.metrics:
            assert row[name] == getattr(m, name), (name, row)  # exact: the same bits (None: null)
        assert row["note"] is None


@pytest.mark.parametrize("text", [GRID, RANDOM], ids=["grid", "random"])
def test_the_rows_are_the_simulators_runs(tmp_path, text):
    spec = read_spec(write(tmp_path, "s.toml" if text is GRID else "s.json", text))
    assert spec.configurations == 200
    plan = SweepPlan.of(spec)
    table = rows_of(plan)
    check_rows(spec, table)
    statuses = set(table.column("status").to_pylist())
    assert "ok" in statuses  # not a sweep of failures only


def test_the_grid_spec_uses_both_paths_and_the_random_one_runs_robot_by_robot(tmp_path, monkeypatch):
    """What the equality above covers: run_batch for pieces of >= BATCH_FROM robots, advance below."""
    calls: list[tuple[str, int]] = []
    real_batch, real_advance = chunks.run_batch, chunks.advance
    monkeypatch.setattr(chunks, "run_batch", lambda X, *a: (calls.append(("batch", len(X))), real_batch(X, *a))[1])
    monkeypatch.setattr(chunks, "advance", lambda x, *a: (calls.append(("one", 1)), real_advance(x, *a))[1])
    grid = SweepPlan.of(read_spec(write(tmp_path, "g.toml", GRID)))
    rows_of(grid)
    sizes = {n for kind, n in calls if kind == "batch"}
    assert max(sizes) == 25 and min(sizes) >= BATCH_FROM and ("one", 1) in calls
    calls.clear()
    rows_of(SweepPlan.of(read_spec(write(tmp_path, "r.json", RANDOM))))
    assert {kind for kind, _ in calls} == {"one"}


def test_a_configurations_row_does_not_depend_on_the_chunking(tmp_path):
    spec = read_spec(write(tmp_path, "r.json", RANDOM))
    whole = rows_of(SweepPlan(spec, 200))
    for size in (1, 7, 64):
        assert rows_of(SweepPlan(spec, size)).equals(whole), size


def test_random_samples_are_drawn_per_sample_from_the_seed(tmp_path):
    spec = read_spec(write(tmp_path, "r.json", RANDOM))
    again = read_spec(write(tmp_path, "r2.json", RANDOM))
    all_values = spec.values(0, 200)
    np.testing.assert_array_equal(all_values["sigma"], again.values(0, 200)["sigma"])
    np.testing.assert_array_equal(spec.values(37, 41)["m_b"], all_values["m_b"][37:41])
    sigma = np.asarray(all_values["sigma"])
    m_b = np.asarray(all_values["m_b"])
    assert np.all((sigma >= -0.5) & (sigma < -0.1)) and np.all((m_b >= 5) & (m_b < 40))
    assert len(np.unique(sigma)) == 50  # 50 samples, each crossed with the 4 (saturation, u_max) pairs
    other = parse_spec({**_doc(RANDOM), "seed": 8}, "other")
    assert not np.array_equal(other.values(0, 200)["sigma"], sigma)


def _doc(text: str) -> dict:
    import json

    return json.loads(text)


def test_a_combination_the_simulator_refuses_is_a_refused_row(tmp_path):
    """sigma = -0.001 is in sigma's range, but the loop is too stiff for dt = 1 ms (StiffLoopError): that row is
    refused with the reason, the others run."""
    spec = parse_spec(
        {"scenario": "attitude", "set": {"duration": 0.05}, "axes": {"sigma": {"values": [-0.2, -0.001]}}}, "t"
    )
    table = rows_of(SweepPlan.of(spec)).to_pylist()
    assert [r["status"] for r in table] == ["ok", "refused"]
    assert "substeps" in table[1]["note"] and table[1]["peak_theta"] is None
    with pytest.raises(ValueError) as e:
        Simulator(spec.base.robot, spec.base.gains.replace(sigma=-0.001), spec.base.config)
    assert table[1]["note"].split(";")[0] in " ".join(str(e.value).split())


def test_the_chunk_size_rule(tmp_path):
    grid = read_spec(write(tmp_path, "g.toml", GRID.replace("chunk = 30\n", "")))
    k = chunk_size(grid)  # 200 configurations, groups of 25: whole groups, at least 16 chunks if possible
    assert k % 25 == 0 and k >= 25
    long = parse_spec({"scenario": "parallel-parking", "axes": {"sigma": {"grid": [-0.5, -0.1, 50_000]}}}, "t")
    k = chunk_size(long)  # 40 s runs, one robot a group: about 2e7 robot-steps a chunk
    assert k == round(chunks.TARGET_CHUNK_STEPS / 40_000)
    inner = parse_spec({"scenario": "parallel-parking", "axes": {
        "sigma": {"grid": [-0.5, -0.1, 10]}, "initial.theta": {"grid": [-0.3, 0.3, 1000]}}}, "t")  # fmt: skip
    assert chunk_size(inner) % LANES == 0  # a group larger than a chunk is cut into whole blocks
    assert math.ceil(inner.configurations / chunk_size(inner)) >= chunks.MIN_CHUNKS


def test_initial_axes_vary_inside_a_group(tmp_path):
    spec = read_spec(write(tmp_path, "g.toml", GRID))
    assert spec.group_size == 25
    v = spec.values(0, 50)
    assert len(set(np.asarray(v["sigma"]).tolist())) == 1 and len(set(v["kappa"].tolist())) == 2
    np.testing.assert_array_equal(v["initial.theta"][:25], np.linspace(-0.3, 0.3, 25))
    assert State(theta=float(v["initial.theta"][0])).theta == -0.3
