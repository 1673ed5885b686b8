"""The same rows whatever runs the chunks: local threads (1 or 2), a LocalCluster of 2 worker processes, and the
one-robot simulator one configuration at a time (tests/test_designsweep_chunks.py: the rows are its runs)."""

from __future__ import annotations

import pyarrow.parquet as pq
import pytest
from sweep_specs import GRID, RANDOM, write
from test_designsweep_chunks import check_rows

from smr_viz.designsweep.chunks import SweepPlan
from smr_viz.designsweep.execute import DaskCluster, LocalThreads, in_flight_for, parse_dask, run_sweep
from smr_viz.designsweep.spec import parse_spec, read_spec

pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def cluster():
    with DaskCluster(None, 2) as c:
        yield c


@pytest.mark.parametrize("text", [GRID, RANDOM], ids=["grid", "random"])
def test_local_threads_a_local_cluster_and_the_simulator_give_the_same_rows(tmp_path, cluster, text):
    spec = read_spec(write(tmp_path, "s.toml" if text is GRID else "s.json", text))
    plan = SweepPlan.of(spec)
    assert plan.chunks > 2  # several chunks in flight at once
    tables = {}
    for name, executor in (("one thread", LocalThreads(1)), ("two threads", LocalThreads(2)), ("dask", cluster)):
        out = tmp_path / f"{name.replace(' ', '-')}.parquet"
        report = run_sweep(plan, out, executor, quiet=True)
        assert report.computed == plan.chunks and report.kept == 0
        tables[name] = pq.read_table(out)
    assert sum(cluster.client.nthreads().values()) == 2 and len(cluster.client.nthreads()) == 2  # two processes
    first = tables["one thread"]
    for name, table in tables.items():
        assert table.equals(first), name  # every column, every bit; the schema metadata too (the same manifest)
    check_rows(spec, first)


def test_the_in_flight_chunks_are_bounded_by_memory():
    spec = parse_spec({"scenario": "attitude", "axes": {"sigma": {"grid": [-0.5, -0.1, 100_000]}}}, "t")
    plan = SweepPlan(spec, 100_000)
    assert in_flight_for(plan, 1000) == 1_000_000_000 // (100_000 * 1024)
    assert in_flight_for(SweepPlan(plan.spec, 10), 3) == 6


@pytest.mark.parametrize(
    ("text", "expected"),
    [("local", (None, None)), ("local:3", (None, 3)), ("tcp://10.0.0.1:8786", ("tcp://10.0.0.1:8786", None))],
)
def test_dask_addresses(text, expected):
    assert parse_dask(text) == expected


@pytest.mark.parametrize("text", ["local:0", "local:x", "local:999", "", "a b"])
def test_bad_dask_addresses_are_refused(text):
    with pytest.raises(ValueError, match="--dask"):
        parse_dask(text)
