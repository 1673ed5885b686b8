"""Trace export (smr_viz.trace): CSV, JSON and Parquet, streamed, each read back by another tool bit for bit, with
the documented column names and units; the CLI's --out for each format."""

from __future__ import annotations

import csv
import json
import tracemalloc
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from smr_viz import trace as T
from smr_viz.cli import main
from smr_viz.scenarios import load_scenario
from smr_viz.trace import DESCRIPTIONS, TRACE_FIELDS, UNITS, Trace

README = Path(__file__).resolve().parent.parent / "README.md"


def _run(duration: float = 0.7, record_every: int = 1) -> Trace:
    sc = load_scenario("switching")
    sim = sc.replace(config=sc.config.replace(duration=duration)).simulator(record_every=record_every)
    sim.run_until(duration)
    return sim.trace()


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def _read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array([[float(c) for c in r] for r in rows[1:]]).reshape(-1, len(rows[0]))


def _read_json(path: Path) -> tuple[dict[str, object], np.ndarray]:
    doc = json.loads(path.read_text())
    columns = doc["columns"]
    return doc, np.column_stack([np.asarray(columns[n], dtype=np.float64) for n in TRACE_FIELDS])


def test_the_columns_and_units_are_the_documented_ones() -> None:
    """README's column table names every trace column with its unit (the exported names and units)."""
    text = README.read_text()
    assert "`" + " ".join(TRACE_FIELDS) + "`" in text
    table = {}
    lines = text.splitlines()
    start = lines.index("| column | unit | what |") + 2
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 3 and cells[0].startswith("`"):
            names = [n.strip(" `") for n in cells[0].split(",")]
            units = [u.strip() for u in cells[1].split(",")]
            table.update(zip(names, units if len(units) == len(names) else units * len(names), strict=True))
    assert table == UNITS
    assert set(DESCRIPTIONS) == set(TRACE_FIELDS)


@pytest.mark.parametrize("suffix", [".csv", ".json", ".parquet"])
def test_every_format_reads_back_bit_for_bit(tmp_path: Path, suffix: str) -> None:
    tr = _run()
    path = tmp_path / f"run{suffix}"
    meta = {"scenario": "switching", "status": "ok"}
    tr.write(path, meta)
    if suffix == ".csv":
        header, back = _read_csv(path)
        assert tuple(header) == TRACE_FIELDS
        np.testing.assert_array_equal(_bits(np.loadtxt(path, delimiter=",", skiprows=1)), _bits(tr.data))
    elif suffix == ".json":
        doc, back = _read_json(path)
        assert doc["units"] == UNITS and doc["descriptions"] == DESCRIPTIONS and doc["status"] == "ok"
        assert list(doc) == ["scenario", "status", "units", "descriptions", "columns"]
    else:
        table = pq.read_table(path)
        assert tuple(table.column_names) == TRACE_FIELDS
        for f in table.schema:
            assert f.metadata == {b"unit": UNITS[f.name].encode(), b"description": DESCRIPTIONS[f.name].encode()}
        info = json.loads(table.schema.metadata[b"smr_viz"])
        assert info["status"] == "ok" and info["units"] == UNITS
        back = np.column_stack([table.column(n).to_numpy() for n in TRACE_FIELDS])
    np.testing.assert_array_equal(_bits(back), _bits(tr.data))


@settings(max_examples=60, deadline=None)
@given(
    hnp.arrays(
        np.float64,
        st.tuples(st.integers(0, 40), st.just(17)),
        elements=st.floats(allow_nan=False, allow_infinity=False),
    )
)
def test_any_finite_float_reads_back_bit_for_bit(data: np.ndarray) -> None:
    """Every finite double (subnormals, -0.0, the extremes) comes back with the same bits from CSV and JSON."""
    tr = Trace(data)
    lines = tr.to_csv().splitlines()
    assert lines[0] == ",".join(TRACE_FIELDS) and len(lines) == len(data) + 1
    back = np.array([[float(c) for c in ln.split(",")] for ln in lines[1:]]).reshape(-1, 17)
    np.testing.assert_array_equal(_bits(back), _bits(data))
    cols = json.loads(tr.to_json())["columns"]
    np.testing.assert_array_equal(
        _bits(np.column_stack([np.asarray(cols[n], dtype=float) for n in TRACE_FIELDS]).reshape(-1, 17)), _bits(data)
    )


def test_csv_keeps_inf_and_nan_as_text_csv_readers_take() -> None:
    data = np.zeros((3, 17))
    data[1, 2], data[2, 5] = np.inf, np.nan
    lines = Trace(data).to_csv().splitlines()
    assert lines[2].split(",")[2] == "inf" and lines[3].split(",")[5] == "nan"
    with pytest.raises(ValueError, match="not JSON compliant"):
        Trace(data).to_json()


def test_the_writers_stream_in_blocks(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A trace of many blocks is written with memory for about one block beside it (the old writers built the whole
    text, and JSON a Python list per column besides: ~450 MB for 200 s at 1 ms), and reads back the same."""
    monkeypatch.setattr(T, "BLOCK_ROWS", 256)
    monkeypatch.setattr(T, "BLOCK_VALUES", 1024)
    rng = np.random.default_rng(3)
    tr = Trace(rng.normal(size=(20_000, 17)))
    text_bytes = 20_000 * 17 * 20  # ~20 characters a value
    for suffix in (".csv", ".json", ".parquet"):
        path = tmp_path / f"big{suffix}"
        tracemalloc.start()
        tr.write(path)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert peak < text_bytes / 10, (suffix, peak)
    np.testing.assert_array_equal(_bits(_read_csv(tmp_path / "big.csv")[1]), _bits(tr.data))
    np.testing.assert_array_equal(_bits(_read_json(tmp_path / "big.json")[1]), _bits(tr.data))
    back = pq.read_table(tmp_path / "big.parquet")
    np.testing.assert_array_equal(np.column_stack([back.column(n).to_numpy() for n in TRACE_FIELDS]), tr.data)


@pytest.mark.parametrize("suffix", [".csv", ".json", ".parquet"])
def test_simulate_out_writes_each_format(tmp_path: Path, suffix: str, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / f"run{suffix}"
    assert main(["simulate", "switching", "--duration", "0.7", "--sample-dt", "0.001", "--out", str(path)]) == 0
    assert f"wrote 701 samples to {path}" in capsys.readouterr().out
    want = _run().data
    if suffix == ".csv":
        back = _read_csv(path)[1]
    elif suffix == ".json":
        doc, back = _read_json(path)
        assert doc["scenario"]["name"] == "switching" and doc["metrics"]["steps"] == 700
    else:
        table = pq.read_table(path)
        back = np.column_stack([table.column(n).to_numpy() for n in TRACE_FIELDS])
        assert json.loads(table.schema.metadata[b"smr_viz"])["scenario"]["name"] == "switching"
    np.testing.assert_array_equal(_bits(back), _bits(want))


def test_parquet_without_pyarrow_is_refused_before_the_run(tmp_path: Path, monkeypatch, capsys) -> None:
    import builtins

    real_import = builtins.__import__

    def no_pyarrow(name: str, *args: object, **kwargs: object) -> object:
        if name == "pyarrow" or name.startswith("pyarrow."):
            raise ImportError("No module named 'pyarrow'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pyarrow)
    path = tmp_path / "run.parquet"
    assert main(["simulate", "switching", "--out", str(path)]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "writing Parquet needs pyarrow" in line and "pip install pyarrow" in line
    assert not path.exists()
