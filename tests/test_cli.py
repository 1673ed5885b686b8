"""The command line, run as a user would (a subprocess for the exit-code paths)."""

import csv
import itertools
import json
import subprocess
import sys

import pytest

from smr_viz.cli import main
from smr_viz.trace import TRACE_FIELDS


def cli(*args):
    return subprocess.run([sys.executable, "-m", "smr_viz", *args], capture_output=True, text=True, timeout=120)


def test_scenarios_lists_one_line_each(capsys):
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    names = [line.split()[0] for line in lines]
    assert "switching-saturated" in names and len(lines) == len(names) >= 6


def test_simulate_prints_a_summary(capsys):
    assert main(["simulate", "parallel-parking", "--duration", "30"]) == 0
    out = capsys.readouterr().out
    assert "converged" in out and "max |theta|" in out and "max |u1|, |u2|" in out and "final error" in out


def test_simulate_writes_csv_with_the_trace_header_and_sampling(tmp_path, capsys):
    path = tmp_path / "run.csv"
    assert main(["simulate", "attitude", "--duration", "2", "--sample-dt", "0.05", "--out", str(path)]) == 0
    with path.open() as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == TRACE_FIELDS
    t = [float(r[0]) for r in rows[1:]]
    assert t[0] == 0.0 and t[-1] == pytest.approx(2.0) and len(t) == 41
    assert all(b - a == pytest.approx(0.05) for a, b in itertools.pairwise(t))


def test_simulate_writes_json_and_set_overrides_apply(tmp_path, capsys):
    path = tmp_path / "run.json"
    args = [
        "simulate",
        "switching",
        "--duration",
        "1",
        "--set",
        "u_max=5",
        "--set",
        "initial.theta=0.1",
        "--out",
        str(path),
    ]
    main(args)
    doc = json.loads(path.read_text())
    assert doc["scenario"]["u_max"] == 5.0
    assert doc["columns"]["theta"][0] == 0.1
    assert max(abs(u) for u in doc["columns"]["u1"]) <= 5.0
    assert set(doc["columns"]) == set(TRACE_FIELDS)


def test_simulate_the_final_sample_is_at_the_final_time_even_off_the_grid(tmp_path):
    path = tmp_path / "run.csv"
    main(["simulate", "attitude", "--duration", "0.125", "--sample-dt", "0.05", "--out", str(path)])
    t = [float(r[0]) for r in list(csv.reader(path.open()))[1:]]
    assert t == pytest.approx([0.0, 0.05, 0.1, 0.125])


def test_simulate_a_scenario_file_by_path(tmp_path, capsys):
    path = tmp_path / "mine.json"
    path.write_text(json.dumps({"name": "mine", "duration": 1, "controller": "balance", "initial": {"theta": 0.1}}))
    assert main(["simulate", str(path)]) == 0
    assert "mine" in capsys.readouterr().out


def test_table2_json_has_the_keys_and_matches_the_paper():
    r = cli("table2", "--theta0", "1.0", "0.3", "--json")
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)
    assert [row["theta0"] for row in rows] == [1.0, 0.3]
    for row in rows:
        assert {"theta0", "max_input", "divergence_input", "max_accel"} <= set(row)
        assert row["max_input"] == pytest.approx(row["paper_max_input"], rel=0.01)


def test_stability_reports_both_intervals(capsys):
    assert main(["stability"]) == 0
    out = capsys.readouterr().out
    assert "-3.568 < sigma < 0" in out and "-0.7668 < sigma < 0" in out


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["simulate", "no-such-scenario"], "unknown scenario 'no-such-scenario'"),
        (["simulate", "switching", "--set", "zeta=1"], "unknown parameter 'zeta'"),
        (["simulate", "switching", "--set", "sigma=abc"], "'abc' is not a number"),
        (["simulate", "switching", "--set", "sigma=0.5"], "sigma = 0.5 is not allowed"),
        (["simulate", "switching", "--set", "sigma"], "expects NAME=VALUE"),
        (["simulate", "switching", "--dt", "-1"], "argument --dt: dt = -1.0 is not allowed"),
        (["simulate", "switching", "--sample-dt", "0.0015"], "must be a whole multiple of dt"),
        (["simulate", "switching", "--out", "run.txt"], "must end in .csv, .json or .parquet"),
        (["table2", "--theta0", "x"], "invalid float value"),
        (["table2", "--set", "k_d=1"], "table2 is made with u1 = u_c alone"),
        (["frobnicate"], "invalid choice"),
        ([], "required: command"),
    ],
)
def test_bad_arguments_exit_2_with_one_line_and_no_traceback(args, needle):
    r = cli(*args)
    assert r.returncode == 2
    assert needle in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "Traceback" not in r.stderr and r.stdout == ""


def test_the_console_script_is_installed():
    import shutil

    exe = shutil.which("smr-viz")
    if exe is None:
        pytest.skip("smr-viz console script not on PATH (package not installed with pip)")
    r = subprocess.run([exe, "scenarios"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "parallel-parking" in r.stdout


def test_roa_prints_a_map_and_writes_csv(tmp_path, capsys):
    assert main(["roa", "--theta0", "-1", "1", "5", "--theta-dot0", "-2", "2", "3", "--duration", "6"]) == 0
    out = capsys.readouterr().out
    assert "% settled" in out and out.strip().splitlines()[-1] == "#####"
    path = tmp_path / "roa.csv"
    assert main(["roa", "--theta0", "-1", "1", "5", "--theta-dot0", "0", "0", "1", "--out", str(path)]) == 0
    assert path.read_text().splitlines()[0] == "theta0,theta_dot0,code,max_abs_theta"
    assert len(path.read_text().splitlines()) == 6


def test_roa_bad_grid_exits_2():
    r = cli("roa", "--theta0", "-1", "1", "2.5")
    assert r.returncode == 2 and "N must be a whole number" in r.stderr


def test_simulate_says_when_it_substeps_and_refuses_a_loop_too_stiff(capsys, tmp_path):
    """Trust issue, item 2: sigma = -0.05 used to diverge at t = 0.010 s; now each 1 ms step is 8 substeps,
    and the summary says so. Too stiff for the cap: exit 2 with one line naming a dt and a sigma that work."""
    assert main(["simulate", "parallel-parking", "--duration", "0.5", "--set", "sigma=-0.05"]) == 0
    out = capsys.readouterr().out
    assert "8 RK4 substeps of 0.000125 s" in out and "diverged" not in out
    assert main(["simulate", "parallel-parking", "--duration", "0.5"]) == 0
    assert "substeps" not in capsys.readouterr().out  # the paper's gains: one RK4 step per dt
    r = cli("simulate", "parallel-parking", "--set", "sigma=-0.005")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert "too stiff for dt = 0.001 s" in r.stderr and "use dt <=" in r.stderr and "or sigma <=" in r.stderr
    stiff = tmp_path / "stiff.json"
    stiff.write_text(json.dumps({"name": "stiff", "duration": 1, "gains": {"sigma": -0.005}}))
    r = cli("saturation-sweep", str(stiff), "--umax", "5")
    assert r.returncode == 2 and "Traceback" not in r.stderr and "too stiff" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_simulate_says_when_the_saturation_aware_layer_is_outside_where_it_holds(capsys, tmp_path):
    """Trust issue, item 14: the summary names why the layer is not expected to reach the goal (or was not
    measured) for the setup; nothing at the paper's point, nor without the layer."""
    base = ["simulate", "switching-saturated", "--duration", "0.2", "--set", "saturation=aware"]
    assert main(base) == 0
    assert "aware layer" not in capsys.readouterr().out  # the paper's robot and gains at 5 N m: inside
    main([*base, "--set", "k_d=0"])
    out = capsys.readouterr().out
    assert (
        "aware layer     The saturation-aware layer is not expected to reach the goal here: no stable balance loop"
        in out
    )
    main([*base, "--set", "initial.theta=0.3"])
    assert "the start lean 0.3 rad is more than u_max = 5 N m can hold" in capsys.readouterr().out
    main([*base, "--set", "m_b=500", "--out", str(tmp_path / "r.csv")])
    assert "was not measured for this setup: m_b = 500 kg is outside 1 to 100 kg" in capsys.readouterr().out
    main(["simulate", "switching-saturated", "--duration", "0.2", "--set", "k_d=0"])
    assert "aware layer" not in capsys.readouterr().out  # plain clipping: the note is about the layer only
