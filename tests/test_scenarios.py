"""Scenario files: the bundled set, defaults, and refusal of malformed files with the reason."""

import dataclasses
import json
import math
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from smr_viz.model import Posture, State
from smr_viz.params import Gains, RobotParams
from smr_viz.scenarios import (
    _TOP_KEYS,
    MAX_FILE_BYTES,
    Scenario,
    ScenarioError,
    bundled_scenarios,
    load_scenario,
    parse_scenario,
    scenario_from_bytes,
)

_SECTION_KEYS = {f.name for cls in (RobotParams, Gains, State, Posture) for f in dataclasses.fields(cls)}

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
        ({"name": "x", "robot": {"m_b": "15"}}, "robot.m_b: expected a finite number, got '15'"),
        ({"name": "x", "initial": [0, 0]}, "initial: expected an object"),
        ({"name": "x", "controller": "turbo"}, "controller = 'turbo' is not allowed"),
        ({"name": "x", "u_max": -5}, "u_max = -5.0 is not allowed"),
        ({"name": "x", "dt": 0}, "dt = 0.0 is not allowed"),
        ({"name": "", "dt": 0.001}, "name must be a non-empty printable string"),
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


# ---- the Scenario dataclass refuses what is not a scenario -------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"name": 123}, "name must be a non-empty printable string of at most 80 characters, got 123"),
        ({"name": "   "}, "name must be a non-empty printable string"),
        ({"name": "red\x1b[31m"}, "got 'red\\x1b[31m'"),
        ({"name": "\ud800"}, "got '\\ud800'"),
        ({"name": "two\nlines"}, "got 'two\\nlines'"),
        ({"name": "n" * 81}, "(81 characters)"),
        ({"name": "x", "description": 5}, "description must be a printable string"),
        ({"name": "x", "description": "\x07bell"}, "got '\\x07bell'"),
        ({"name": "x", "robot": {"m_b": 15}}, "robot must be a RobotParams, got an object with 1 key"),
        ({"name": "x", "config": None}, "config must be a SimConfig, got None"),
        ({"name": "x", "initial": (0, 0)}, "initial must be a State"),
    ],
)
def test_the_scenario_dataclass_refuses_bad_fields_with_a_value_error(kwargs, needle):
    with pytest.raises(ValueError) as e:
        Scenario(**kwargs)
    assert needle in str(e.value) and str(e.value).isprintable()


def test_a_scenario_name_of_80_printable_characters_is_fine():
    assert Scenario(name="Ünïcode-" + "n" * 72).name.startswith("Ü")


# ---- scenario files: what is read, and how far ----------------------------------------------------
def write(tmp_path, text, name="s.json"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    return str(path)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        (
            '{"name": "x", "robot": {"m_b": 1' + "0" * 400 + "}}",
            "s.json: robot.m_b: expected a finite number, got a 401-digit integer",
        ),
        (
            '{"name": "x", "robot": {"m_b": 1' + "0" * 5000 + "}}",
            "robot.m_b: expected a finite number, got a 5001-digit integer",
        ),
        (
            '{"name": "x", "duration": -1' + "0" * 5000 + "}",
            "duration: expected a finite number, got a 5001-digit integer",
        ),
        ("[" * 100_000 + "]" * 100_000, "s.json: objects or arrays nest more than 16 levels deep"),
        ('{"a":' * 50_000 + "1" + "}" * 50_000, "nest more than 16 levels deep"),
        ('{"name": "x", "robot": ' + "[" * 3000 + "]" * 3000 + "}", "nest more than 16 levels deep"),
        (
            '{"name": "\\ud800"}',
            "s.json: name must be a non-empty printable string of at most 80 characters, got '\\ud800'",
        ),
        ('{"name": "\\u001b[31mred"}', "got '\\x1b[31mred'"),
        ('{"name": "x", "robot": {"m_b": 1e308}}', "robot: m_b = 1e+308 is not allowed: mass of the body"),
        ('{"name": "x", "robot": {"m_b": 1e999}}', "robot.m_b: expected a finite number, got inf"),
        (
            '{"name": "x", "description": "' + "d" * 5000 + '"}',
            "description must be a printable string of at most 1000",
        ),
        (
            '{"name": "x", "robot": {"m_b": "' + "9" * 10000 + '"}}',
            "got '9999999999999999999999999999999999999999...' (10000 characters)",
        ),
        ('{"name": "x", "gains": {"\\u001b": 1}}', "gains: unknown key '\\x1b'"),
        ('{"name": "x", "dt": NaN}', "dt: expected a finite number, got nan"),
    ],
)
def test_malformed_files_are_refused_with_a_scenario_error_naming_the_key(tmp_path, text, needle):
    # each of these used to end in OverflowError, ValueError (int parsing), RecursionError, a
    # UnicodeEncodeError when printed, an overflow in the derived constants, or an echo of the whole value
    with pytest.raises(ScenarioError) as e:
        load_scenario(write(tmp_path, text))
    msg = str(e.value)
    assert needle in msg
    assert msg.isprintable() and len(msg) < 400


def test_a_byte_order_mark_is_allowed(tmp_path):
    assert load_scenario(write(tmp_path, '\ufeff{"name": "bom"}')).name == "bom"


def test_a_directory_a_fifo_and_a_device_are_not_scenario_files(tmp_path):
    # all three used to be reported as "does not exist"; /dev/zero would have been read forever
    d = tmp_path / "d.json"
    d.mkdir()
    with pytest.raises(ScenarioError, match="d.json' is a directory"):
        load_scenario(str(d))
    fifo = tmp_path / "f.json"
    os.mkfifo(fifo)
    with pytest.raises(ScenarioError, match="f.json' is not a regular file"):
        load_scenario(str(fifo))  # returns at once: the FIFO is opened without waiting for a writer
    with pytest.raises(ScenarioError, match="'/dev/zero' is not a regular file"):
        load_scenario("/dev/zero")
    with pytest.raises(ScenarioError, match="nope.json' does not exist"):
        load_scenario(str(tmp_path / "nope.json"))


def test_a_file_larger_than_the_limit_is_refused_unread(tmp_path):
    path = tmp_path / "big.json"
    path.write_text('{"name": "x", "description": "' + "a" * MAX_FILE_BYTES + '"}')
    with pytest.raises(ScenarioError, match="big.json' is larger than 1 MB"):
        load_scenario(str(path))


def test_bad_names_and_paths_are_refused_with_a_scenario_error(tmp_path):
    with pytest.raises(ScenarioError, match="contains a NUL character"):
        load_scenario("a\0b")
    with pytest.raises(ScenarioError, match=r"unknown scenario 'xxxxxxxxxx.*\(5000 characters\)"):
        load_scenario("x" * 5000)  # used to raise OSError: File name too long
    with pytest.raises(ScenarioError, match="cannot be opened: File name too long"):
        load_scenario(str(tmp_path / ("y" * 5000 + ".json")))
    with pytest.raises(ScenarioError, match=r"unknown scenario '\\x1b\[2J'"):
        load_scenario("\x1b[2J")


def test_a_file_name_with_control_characters_is_escaped_in_messages(tmp_path):
    path = write(tmp_path, '{"name": 1}', name="\x1b[2J.json")
    with pytest.raises(ScenarioError) as e:
        load_scenario(path)
    assert str(e.value).startswith("\\x1b[2J.json: name must be")


# ---- fuzz: parse_scenario refuses anything but a scenario with a ScenarioError ----------------
json_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.integers(min_value=10**300, max_value=10**320),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([5e-324, 1e308, -0.0, 0.0, 1.0, -0.2, 0.001, 15.0]),
    st.text(max_size=30),
    st.sampled_from(["full", "balance", "none", "clip", "aware", "cl", "lqr", "working", "printed"]),
)
json_docs = st.recursive(
    json_scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(st.text(max_size=12), inner, max_size=4),
        st.dictionaries(st.sampled_from(sorted(_TOP_KEYS | _SECTION_KEYS)), inner, max_size=6),
    ),
    max_leaves=30,
)
scenario_like = st.fixed_dictionaries(
    {"name": st.one_of(st.text(max_size=90), json_scalars)},
    optional={k: json_docs for k in sorted(_TOP_KEYS - {"name"})},
)


@settings(max_examples=400, deadline=None, derandomize=True)
@given(doc=st.one_of(json_docs, scenario_like))
def test_parse_scenario_gives_a_scenario_or_a_scenario_error_for_any_json_document(doc):
    try:
        s = parse_scenario(doc, "fuzz.json")
    except ScenarioError as e:
        assert str(e).startswith("fuzz.json") and str(e).isprintable() and len(str(e)) < 600, str(e)
        return
    assert isinstance(s, Scenario) and s.name == doc["name"]
    assert json.loads(json.dumps(s.to_dict())) == s.to_dict()  # what was accepted is a valid document


def test_deeply_nested_documents_are_refused_without_recursion():
    nested: object = 1
    for _ in range(100_000):
        nested = {"robot": nested}
    with pytest.raises(ScenarioError, match="robot.m_b: expected a finite number, got an object with 1 key"):
        parse_scenario({"name": "x", "robot": {"m_b": nested}})
    with pytest.raises(ScenarioError, match="a scenario must be a JSON object, got an array of 1 item"):
        parse_scenario([nested])


# ---- export: the settings in force as a file; uploads read by the same code as files -------------
def test_the_settings_in_force_export_to_a_file_that_simulate_replays_bit_for_bit(tmp_path, capsys):
    from smr_viz.cli import main

    sim = load_scenario("switching").simulator()
    sim.step(700)  # a run under way when the settings change, as in the app
    sim.set_gains(sim.gains.replace(k_d=0.1 + 0.2, kappa=7.3, sigma=-0.31))  # 0.1 + 0.2: a float with 17 digits
    sim.set_goal(Posture(psi=0.4, x=1.0 / 3.0, y=-0.7))
    sim.set_robot(sim.robot.replace(m_b=17.25))
    sim.set_config(sim.config.replace(u_max=30.0, saturation="aware", duration=25.0))
    sim.reset(State(psi=2.0, x=-4.1, y=3.3, theta=0.05))
    sim.step(300)
    exported = Scenario.from_simulator(sim, "my run", "the settings in force")
    path = tmp_path / "my-run.json"
    path.write_text(exported.to_json())
    out = tmp_path / "replayed.csv"
    assert main(["simulate", str(path), "--out", str(out)]) == 0
    capsys.readouterr()
    sim.reset()  # the in-process run with those settings, from the start
    sim.run_until(sim.config.duration)
    assert out.read_text() == sim.trace().to_csv()
    assert load_scenario(str(path)) == exported


def test_a_pending_dt_change_is_exported_as_the_dt_of_the_replay(tmp_path):
    sim = load_scenario("parallel-parking").simulator()
    sim.set_config(sim.config.replace(dt=0.002, duration=5.0))  # applies at the next reset
    exported = Scenario.from_simulator(sim, "dt")
    assert exported.config.dt == 0.002
    sim.reset()
    sim.run_until(5.0)
    replay = scenario_from_bytes(exported.to_json().encode(), "dt.json").run()
    assert np.array_equal(replay.trace().data, sim.trace().data)


UPLOADS = [
    '{"name": "x", "robot": {"m_b": 1' + "0" * 400 + "}}",
    "[" * 100_000 + "]" * 100_000,
    '{"name": "\\ud800"}',
    '{"name": "x", "gains": {"sigma": 0.5}}',
    '{"name": "x", "speed": 3}',
    '{"name": "x",\n "duration": }',
    '{"name": "x", "dt": NaN}',
    '{"name": "x", "controller": "turbo"}',
    "",
    "[]",
    "\ufeff{}",
]


@pytest.mark.parametrize("text", UPLOADS, ids=lambda t: ascii(t)[:40])
def test_an_upload_is_refused_with_the_same_one_line_message_as_the_file(tmp_path, text):
    with pytest.raises(ScenarioError) as from_file:
        load_scenario(write(tmp_path, text))
    with pytest.raises(ScenarioError) as from_upload:
        scenario_from_bytes(text.encode("utf-8", "surrogatepass"), "s.json")
    assert str(from_upload.value) == str(from_file.value)
    assert str(from_upload.value).isprintable() and len(str(from_upload.value)) < 400


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        (b'{"name": "\xff"}', "scenario file up.json is not UTF-8 text: invalid start byte at byte 10"),
        (b" " * (MAX_FILE_BYTES + 1), "scenario file up.json is larger than 1 MB; a scenario is a few hundred bytes"),
        ("{}", "a scenario file's content is bytes, got '{}'"),
    ],
)
def test_an_upload_that_is_not_a_small_utf8_file_is_refused(data, needle):
    with pytest.raises(ScenarioError) as e:
        scenario_from_bytes(data, "up.json")
    assert str(e.value) == needle


def test_an_exported_file_uploads_to_the_same_scenario():
    s = load_scenario("switching-saturated").replace(name="up")
    assert scenario_from_bytes(s.to_json().encode(), "up.json") == s


# ---- pushes: kicks at given times, in the file format --------------------------------------------
def test_the_pushes_of_a_file_are_kicks_at_their_steps(tmp_path):
    doc = {"name": "pushed", "duration": 6, "initial": {"y": 1.0},
           "pushes": [{"t": 2.2346, "theta_dot": 0.8}, {"t": 0.5, "theta_dot": -0.4}, {"t": 6, "theta_dot": 0.1}]}  # fmt: skip
    sc = load_scenario(write(tmp_path, json.dumps(doc)))
    assert sc.pushes == ((0.5, -0.4), (2.2346, 0.8), (6.0, 0.1))  # in time order
    by_hand = sc.simulator()
    by_hand.step(500)
    by_hand.kick(-0.4)
    by_hand.step(2235 - 500)  # the step nearest 2.2346 s
    by_hand.kick(0.8)
    by_hand.run_until(6.0)
    by_hand.kick(0.1)  # a push at the end: the final state is the pushed one
    run = sc.run()
    assert np.array_equal(run.trace().data, by_hand.trace().data)
    assert run.pushes == ((0.5, -0.4), (2.235, 0.8), (6.0, 0.1))  # as applied, at the step's time
    assert parse_scenario(sc.to_dict()) == sc and "pushes" not in load_scenario("switching").to_dict()


def test_a_run_with_pushes_exports_to_a_file_that_replays_it_bit_for_bit(tmp_path, capsys):
    from smr_viz.cli import main

    sim = load_scenario("parallel-parking").simulator(capacity=4010)  # room for the pushes' rows too
    sim.set_gains(sim.gains.replace(k_b=12.5))  # settings changed before the run starts (as after a reset)
    for n, push in ((1234, 0.9), (2000, -1.7), (1, 0.25)):  # the app steps a frame's worth, pushes, steps on
        sim.step(n)
        sim.kick(push)
    sim.run_until(sim.config.duration)
    path = tmp_path / "pushed.json"
    path.write_text(Scenario.from_simulator(sim, "pushed").to_json())
    out = tmp_path / "replayed.csv"
    assert main(["simulate", str(path), "--out", str(out)]) == 0
    capsys.readouterr()
    assert out.read_text() == sim.trace().to_csv()


@pytest.mark.parametrize(
    ("pushes", "needle"),
    [
        ({"t": 1}, "s.json: pushes: expected a list of"),
        ([[1, 0.5]], "s.json: pushes[0]: expected an object"),
        ([{"t": 1, "theta_dot": 0.5, "force": 2}], "s.json: pushes[0]: unknown key 'force'"),
        ([{"t": 1}], "s.json: pushes[0]: a push has both keys t and theta_dot"),
        ([{"t": -1, "theta_dot": 0.5}], "s.json: pushes[0]: t = -1.0 s is not within the run, [0, 5] s"),
        ([{"t": 1, "theta_dot": 0.5}, {"t": 5.5, "theta_dot": 0.5}], "pushes[1]: t = 5.5 s is not within the run"),
        ([{"t": 1, "theta_dot": 1e4}], "pushes[0]: theta_dot = 10000.0 is not allowed"),
        ([{"t": 1, "theta_dot": "x"}], "s.json: pushes[0].theta_dot: expected a finite number, got 'x'"),
        ([{"t": 1, "theta_dot": 0.5}] * 1001, "s.json: pushes: at most 1000 pushes, got 1001"),
    ],
)
def test_malformed_pushes_are_refused_with_the_push_named(tmp_path, pushes, needle):
    with pytest.raises(ScenarioError) as e:
        load_scenario(write(tmp_path, json.dumps({"name": "x", "duration": 5, "pushes": pushes})))
    assert needle in str(e.value) and str(e.value).isprintable()


def test_a_shorter_duration_than_the_pushes_is_refused_in_one_line(tmp_path, capsys):
    from smr_viz.cli import main

    path = write(tmp_path, json.dumps({"name": "x", "duration": 5, "pushes": [{"t": 3, "theta_dot": 0.5}]}))
    assert main(["simulate", path, "--duration", "2"]) == 2
    assert capsys.readouterr().err == "error: pushes[0]: t = 3.0 s is not within the run, [0, 2] s\n"


def test_simulate_runs_a_files_pushes_and_keeps_every_row(tmp_path, capsys):
    """smr-viz simulate applies the pushes of the file (as Scenario.run and compare do) and its trace keeps the row
    at t = 0 however many pushes there are (each push records a row of its own)."""
    from smr_viz.cli import main

    pushes = [{"t": 0.5 + 0.25 * k, "theta_dot": 0.3 * (-1) ** k} for k in range(6)]
    path = write(tmp_path, json.dumps({"name": "pushed", "duration": 3, "pushes": pushes}))
    out = tmp_path / "out.csv"
    assert main(["simulate", path, "--out", str(out)]) == 0
    capsys.readouterr()
    run = load_scenario(path).run()
    assert out.read_text() == run.trace().to_csv()
    t = run.trace()["t"]
    assert t[0] == 0.0 and len(t) == 301 + 6 and run.pushes == tuple((p["t"], p["theta_dot"]) for p in pushes)
