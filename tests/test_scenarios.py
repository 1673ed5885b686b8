"""Scenario files: the bundled set, defaults, and refusal of malformed files with the reason."""

import json
import math

import pytest

from smr_viz.params import Gains, RobotParams
from smr_viz.scenarios import ScenarioError, bundled_scenarios, load_scenario, parse_scenario

BUNDLED = {"free-oscillation", "parallel-parking", "switching", "switching-saturated", "attitude", "attitude-tilted"}


def test_the_paper_scenarios_are_bundled():
    assert set(bundled_scenarios()) >= BUNDLED


def test_bundled_scenarios_carry_the_papers_initial_postures():
    s = load_scenario("switching")
    assert (s.initial.psi, s.initial.x, s.initial.y) == (2.5, -5.0, 4.0)
    assert s.duration == 40 and s.config.u_max is None
    assert load_scenario("switching-saturated").config.u_max == 5.0
    assert load_scenario("parallel-parking").initial.y == 2.0
    att = load_scenario("attitude-tilted")
    assert att.initial.psi == pytest.approx(math.pi) and att.initial.theta == 0.2 and att.duration == 30
    free = load_scenario("free-oscillation")
    assert free.config.controller == "balance" and free.gains.k_c == 1 and free.gains.k_d == 0
    assert free.initial.theta == 1.0


def test_missing_entries_take_the_papers_defaults():
    s = parse_scenario({"name": "bare"})
    assert s.robot == RobotParams() and s.gains == Gains()
    assert s.config.dt == 1e-3 and s.config.controller == "full"


def test_round_trip_through_the_file_format(tmp_path):
    s = load_scenario("attitude-tilted").replace(name="copy")
    path = tmp_path / "copy.json"
    path.write_text(json.dumps(s.to_dict()))
    assert load_scenario(str(path)) == s


@pytest.mark.parametrize(
    ("doc", "needle"),
    [
        ([1, 2], "must be a JSON object"),
        ({}, "missing key 'name'"),
        ({"name": "x", "speed": 3}, "unknown key 'speed'"),
        ({"name": "x", "gains": {"sigma": -0.2, "gamma": 1}}, "gains: unknown key 'gamma'"),
        ({"name": "x", "gains": {"sigma": 0.5}}, "gains: sigma = 0.5 is not allowed"),
        ({"name": "x", "robot": {"m_b": "15"}}, 'robot.m_b: expected a finite number, got "15"'),
        ({"name": "x", "initial": [0, 0]}, "initial: expected an object"),
        ({"name": "x", "controller": "turbo"}, "controller = 'turbo' is not allowed"),
        ({"name": "x", "u_max": -5}, "u_max = -5.0 is not allowed"),
        ({"name": "x", "dt": 0}, "dt = 0.0 is not allowed"),
        ({"name": "", "dt": 0.001}, "'name' must be a non-empty string"),
        ({"name": "x", "goal": {"z": 1}}, "goal: unknown key 'z'"),
    ],
)
def test_malformed_scenarios_are_refused_with_the_key_and_the_problem(doc, needle):
    with pytest.raises(ScenarioError) as e:
        parse_scenario(doc, "bad.json")
    assert needle in str(e.value)
    assert str(e.value).startswith("bad.json")


def test_unparseable_json_names_the_position(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{"name": "x",\n "duration": }')
    with pytest.raises(ScenarioError, match=r"broken.json: not valid JSON: .* line 2"):
        load_scenario(str(path))


def test_unknown_names_list_the_bundled_ones():
    with pytest.raises(ScenarioError, match="unknown scenario 'nowhere'; bundled scenarios are: attitude"):
        load_scenario("nowhere")
