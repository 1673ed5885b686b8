"""Every CSV the project writes reads back with the csv module and with numpy (trust issue, item 6).

The writers: a trace (``smr-viz simulate --out run.csv``, :meth:`smr_viz.trace.Trace.to_csv`) and a
region-of-attraction map (``smr-viz roa --out roa.csv``, :meth:`smr_viz.analysis.RoaMap.to_csv`). Each is
written through the command line, then read by ``csv.reader``, ``np.loadtxt`` and ``np.genfromtxt``
(with the header as field names), and the header and every value are checked against the same run
made through the API. Floats are written as the shortest repr that round-trips, so the values come
back bit for bit.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from smr_viz.analysis import roa_map
from smr_viz.cli import main
from smr_viz.params import SimConfig
from smr_viz.scenarios import load_scenario
from smr_viz.trace import TRACE_FIELDS

ROA_HEADER = ("theta0", "theta_dot0", "code", "max_abs_theta")


def _read_back(path: Path, header: tuple[str, ...]) -> np.ndarray:
    """The file's values as a float array, read three ways that must agree; checks the header on the way."""
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == header
    assert all(len(r) == len(header) for r in rows[1:])
    by_csv = np.array([[float(c) for c in r] for r in rows[1:]])  # float() refuses "np.float64(0.1)"
    by_loadtxt = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    named = np.genfromtxt(path, delimiter=",", names=True, dtype=None, encoding="utf-8")
    assert named.dtype.names == header
    by_genfromtxt = np.column_stack([np.asarray(named[n], dtype=np.float64) for n in header])
    assert not np.isnan(by_genfromtxt).any()  # genfromtxt turns an unreadable cell into NaN
    np.testing.assert_array_equal(by_loadtxt, by_csv)
    np.testing.assert_array_equal(by_genfromtxt, by_csv)
    return by_csv


def test_trace_csv_reads_back(tmp_path: Path) -> None:
    path = tmp_path / "run.csv"
    assert main(["simulate", "switching", "--duration", "0.5", "--out", str(path)]) == 0
    back = _read_back(path, TRACE_FIELDS)
    sc = load_scenario("switching")
    sim = sc.replace(config=sc.config.replace(duration=0.5)).simulator(record_every=10)
    sim.run_until(0.5)
    np.testing.assert_array_equal(back, sim.trace().data)


@pytest.mark.parametrize("balance", ["cl", "lqr"])
def test_roa_csv_reads_back(tmp_path: Path, balance: str) -> None:
    path = tmp_path / "roa.csv"
    args = ["roa", "--theta0", "-1.5", "1.5", "5", "--theta-dot0", "-6", "6", "3", "--duration", "2"]
    assert main([*args, "--set", f"balance={balance}", "--out", str(path)]) == 0
    back = _read_back(path, ROA_HEADER)
    m = roa_map(np.linspace(-1.5, 1.5, 5), np.linspace(-6, 6, 3), config=SimConfig(controller="balance", balance=balance),
                duration=2.0)  # fmt: skip
    TD, TH = np.meshgrid(m.theta_dot0, m.theta0, indexing="ij")  # rows: theta_dot0 outer, theta0 inner
    want = np.column_stack([TH.ravel(), TD.ravel(), m.code.ravel(), m.max_abs_theta.ravel()])
    np.testing.assert_array_equal(back, want)
    assert back[:, 2].tolist() == [float(int(c)) for c in back[:, 2]]  # the code is an integer
    assert {0.0, 2.0} <= set(back[:, 2].tolist())  # some fall, some settle: a grid worth checking
