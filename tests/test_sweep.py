"""Actuator sizing sweeps (smr_viz.sweep) and the ``smr-viz saturation-sweep`` subcommand."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from smr_viz.cli import main
from smr_viz.scenarios import load_scenario
from smr_viz.sweep import REACH_HEADING, REACH_POSITION, run_bounded, saturation_sweep, smallest_bound


@pytest.fixture(scope="module")
def grid():
    return saturation_sweep("switching-saturated", [3.0, 5.0])


def test_sweep_rows_for_a_small_grid(grid):
    assert [(r["u_max"], r["mode"]) for r in grid] == [(3.0, "clip"), (3.0, "aware"), (5.0, "clip"), (5.0, "aware")]
    by = {(r["u_max"], r["mode"]): r for r in grid}
    for u in (3.0, 5.0):
        clip, aware = by[u, "clip"], by[u, "aware"]
        # plain clipping: the body falls within the first second, the goal is not reached
        assert clip["status"] == "fallen" and not clip["reached"] and clip["settling_time"] is None
        assert clip["t_end"] < 1.0 and clip["status"] == "fallen" and clip["peak_theta"] > 1.5
        # the layer: upright, at the goal, inside the bound, settled before the end
        assert aware["status"] == "ok" and aware["reached"]
        assert aware["final_position_error"] < REACH_POSITION and aware["final_heading_error"] < REACH_HEADING
        assert 0.0 < aware["settling_time"] < 40.0 and aware["t_end"] == pytest.approx(40.0)
        assert aware["peak_u1"] <= u and aware["peak_u2"] <= u
        assert aware["peak_theta"] < 0.2
        assert aware["effort"] > 0.0
    # more torque, faster motion (v_max grows with u_max while the torque budget binds)
    assert by[5.0, "aware"]["settling_time"] < by[3.0, "aware"]["settling_time"]


def test_row_matches_its_own_simulation():
    """Effort and settling time recomputed from a trace recorded at every step agree with the row."""
    row = run_bounded("attitude", 2.0, "aware", record_every=1)
    sc = load_scenario("attitude")
    sim = sc.replace(config=sc.config.replace(u_max=2.0, saturation="aware")).simulator(record_every=1)
    sim.run_until(sc.config.duration)
    tr = sim.trace()
    assert row["effort"] == pytest.approx(float(np.trapezoid(tr["u1"] ** 2 + tr["u2"] ** 2, tr["t"])))
    head = np.abs(np.remainder(tr["psi"] - sc.goal.psi + math.pi, 2 * math.pi) - math.pi)
    dist = np.hypot(tr["x"] - sc.goal.x, tr["y"] - sc.goal.y)
    last_out = tr["t"][(head > REACH_HEADING) | (dist > REACH_POSITION)].max()
    assert row["settling_time"] == pytest.approx(last_out)
    assert row["peak_u2"] == pytest.approx(2.0)  # turning on the spot from psi = pi uses the whole bound


def test_smallest_bound_brackets_the_boundary():
    u = smallest_bound("attitude", "aware", lo=0.25, hi=8.0, rel_tol=0.05)
    assert u is not None
    assert run_bounded("attitude", u, "aware")["reached"]
    if u > 0.25:
        assert not run_bounded("attitude", u / 1.05 / 1.05, "aware")["reached"]


def test_smallest_bound_none_when_never_reached():
    assert smallest_bound("switching-saturated", "clip", lo=1.0, hi=8.0) is None


def test_bad_arguments_name_the_value():
    with pytest.raises(ValueError, match="u_max = -1"):
        saturation_sweep("attitude", [-1.0])
    with pytest.raises(ValueError, match="mode = 'soft'"):
        run_bounded("attitude", 5.0, "soft")
    with pytest.raises(ValueError, match="empty"):
        saturation_sweep("attitude", [])


def test_cli_saturation_sweep_json(capsys):
    assert main(["saturation-sweep", "switching-saturated", "--umax", "5", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["scenario"] == "switching-saturated" and doc["duration"] == 40
    rows = {r["mode"]: r for r in doc["rows"]}
    assert rows["clip"]["status"] == "fallen" and not rows["clip"]["reached"]
    assert rows["aware"]["reached"] and rows["aware"]["u_max"] == 5.0


def test_cli_saturation_sweep_table(capsys):
    assert main(["saturation-sweep", "attitude", "--umax", "1", "5"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert "settling" in out[0] and "u_max" in out[1]
    assert len(out) == 2 + 4
    assert all(line.split()[2] == "yes" for line in out[2:])


def test_cli_saturation_sweep_bad_input(capsys):
    assert main(["saturation-sweep", "attitude", "--umax", "0"]) == 2
    assert "--umax" in capsys.readouterr().err
    assert main(["saturation-sweep", "no-such-scenario"]) == 2
    assert "unknown scenario" in capsys.readouterr().err


def test_markdown_table_has_one_line_per_row_and_says_what_each_column_is_in_which_unit(grid):
    from smr_viz.sweep import SWEEP_COLUMNS, sweep_markdown

    table, _, defs = sweep_markdown(grid).partition("\n\n")
    lines = table.splitlines()
    assert len(lines) == 2 + len(grid)
    assert lines[0].startswith("| u_max [N m] | layer | goal")
    heads = [c.strip() for c in lines[0].strip("|").split("|")]
    assert heads == [name for name, _ in SWEEP_COLUMNS]
    # every column but the two of words has a unit, and every column is defined under the table
    assert all("[" in h for h in heads if h not in ("layer", "goal"))
    assert all("|" not in h for h in heads)  # a bar in a cell would split the Markdown table
    assert all(f"**{h}**:" in defs for h in heads)
    assert "[N\u00b2 m\u00b2 s]" in lines[0] and "u1\u00b2 + u2\u00b2" in defs
    cells = [[c.strip() for c in line.strip("|").split("|")] for line in lines[2:]]
    assert [c[:2] for c in cells] == [["3", "clip"], ["3", "aware"], ["5", "clip"], ["5", "aware"]]
    assert cells[0][2].startswith("fell at ") and cells[1][2] == "yes" and cells[0][3] == "-"
    assert float(cells[3][3]) == pytest.approx(grid[3]["settling_time"], abs=0.05)


def test_cli_smallest_bound_for_a_tilted_start_sits_just_above_the_holding_torque(capsys):
    """attitude-tilted starts at theta0 = 0.2 rad: no law can do with less than u* = a h g sin / (a + h r cos)."""
    assert main(["saturation-sweep", "attitude-tilted", "--umax", "5", "--smallest", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    robot = load_scenario("attitude-tilted").robot
    th = 0.2
    u_star = robot.a * robot.h * robot.g * math.sin(th) / (robot.a + robot.h * robot.r * math.cos(th))
    aware, clip = doc["smallest_bound"]["aware"], doc["smallest_bound"]["clip"]
    assert u_star < aware <= 5.0 < clip
