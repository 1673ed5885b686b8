"""A killed sweep resumes without redoing its finished chunks; a chunk folder of another sweep is refused."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from sweep_specs import GRID, write
from test_cli_contract import check_contract

from smr_viz.designsweep.chunks import SweepPlan
from smr_viz.designsweep.execute import LocalThreads, run_sweep
from smr_viz.designsweep.spec import read_spec
from smr_viz.designsweep.store import ChunkStore, StoreError

# 40 chunks of 6 configurations with their own parameters (one robot a group), 4 s runs: long enough to kill
# the sweep between chunks
SLOW = """
scenario = "parallel-parking"
set = { duration = 4.0 }
chunk = 6

[axes]
sigma = { grid = [-0.5, -0.1, 40] }
k_d = { values = [0.6, 0.8, 1.0, 1.2, 1.4, 1.6] }
"""

REPORTED = re.compile(r"\((\d+) chunks computed, (\d+) kept from an earlier run\)")


def chunk_files(store: ChunkStore) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in store.dir.glob("chunk-*.parquet")}


def test_a_killed_sweep_resumes_without_redoing_finished_chunks(tmp_path):
    spec_path = write(tmp_path, "slow.toml", SLOW)
    out = tmp_path / "slow.parquet"
    plan = SweepPlan.of(read_spec(spec_path))
    assert plan.chunks == 40
    store = ChunkStore(out, plan)
    cmd = [sys.executable, "-m", "smr_viz", "sweep", str(spec_path), "--out", str(out), "--threads", "2", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        while len(chunk_files(store) if store.dir.is_dir() else {}) < 4:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the sweep wrote no chunks"
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    before = chunk_files(store)
    assert 4 <= len(before) < plan.chunks and not out.exists()
    time.sleep(0.05)  # mtimes of files written from now on differ from those before

    rc, stdout, _ = check_contract(["sweep", str(spec_path), "--out", str(out), "--threads", "2", "--quiet"])
    assert rc == 0
    computed, kept = map(int, REPORTED.search(stdout).groups())  # type: ignore[union-attr]
    after = chunk_files(store)
    assert kept == len(before) and computed == plan.chunks - len(before) and len(after) == plan.chunks
    assert {name: after[name] for name in before} == before  # not one finished chunk was written again
    assert not [p for p in store.dir.iterdir() if ".tmp-" in p.name]

    whole = tmp_path / "whole.parquet"
    run_sweep(plan, whole, LocalThreads(2), quiet=True)
    assert pq.read_table(out).equals(pq.read_table(whole))

    rc, stdout, _ = check_contract(["sweep", str(spec_path), "--out", str(out), "--quiet"])
    assert rc == 0 and "(0 chunks computed, 40 kept" in stdout  # a finished sweep reruns nothing
    assert chunk_files(store) == after


def _grid_plan(tmp_path: Path, text: str = GRID) -> SweepPlan:
    return SweepPlan.of(read_spec(write(tmp_path, "g.toml", text)))


def test_a_damaged_chunk_and_leftover_temporary_files_are_redone_and_removed(tmp_path):
    plan = _grid_plan(tmp_path)
    out = tmp_path / "g.parquet"
    run_sweep(plan, out, LocalThreads(2), quiet=True)
    good = pq.read_table(out)
    store = ChunkStore(out, plan)
    store.path(2).write_bytes(b"PAR1 not a parquet file")
    (store.dir / "chunk-00000003.parquet.tmp-12345").write_bytes(b"half")
    report = run_sweep(plan, out, LocalThreads(1), quiet=True)
    assert report.computed == 1 and report.kept == plan.chunks - 1
    assert not (store.dir / "chunk-00000003.parquet.tmp-12345").exists()
    assert pq.read_table(out).equals(good)


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        (("kappa = { values = [3, 6] }", "kappa = { values = [3, 7] }"), "another spec"),
        (("band = [0.05, 0.05]", "band = [0.05, 0.04]"), "another spec"),
        (("chunk = 30", "chunk = 31"), "another chunk size"),
    ],
)
def test_the_chunk_folder_of_another_sweep_is_refused_with_one_line(tmp_path, change, needle):
    spec_path = write(tmp_path, "g.toml", GRID)
    out = tmp_path / "g.parquet"
    rc, _, _ = check_contract(["sweep", str(spec_path), "--out", str(out), "--quiet"])
    assert rc == 0
    write(tmp_path, "g.toml", GRID.replace(*change))
    rc, stdout, err = check_contract(["sweep", str(spec_path), "--out", str(out), "--quiet"])
    assert rc == 2 and needle in err and "delete it" in err and stdout == ""


def test_the_chunk_folder_is_held_by_one_sweep_at_a_time(tmp_path):
    plan = _grid_plan(tmp_path)
    out = tmp_path / "g.parquet"
    first = ChunkStore(out, plan)
    first.open()
    try:
        with pytest.raises(StoreError, match="in use by another sweep"):
            ChunkStore(out, plan).open()
    finally:
        first.close()
    second = ChunkStore(out, plan)
    assert second.open() == set()
    second.close()


def test_clean_removes_the_chunk_folder(tmp_path):
    spec_path = write(tmp_path, "g.toml", GRID)
    out = tmp_path / "g.parquet"
    rc, _, _ = check_contract(["sweep", str(spec_path), "--out", str(out), "--quiet", "--clean"])
    assert rc == 0 and out.is_file() and not (tmp_path / "g.parquet.chunks").exists()
