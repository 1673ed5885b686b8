"""``smr-viz sweep`` and ``smr-viz sweep-plot`` keep the command line's contract (tests/test_cli_contract.py): exit 0,
1 or 2, and a bad spec, result or flag exits 2 with one line naming the problem, before anything is computed.

Checked two ways: malformed specs one by one (each with the words its message must have), and a property test
over spec documents (fuzzed keys, axes, values, as JSON, TOML or raw text) and the flags of both subcommands.
Derandomized like the CLI's property test; ``SMR_VIZ_FUZZ_EXAMPLES=N`` runs N fresh examples instead.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from sweep_specs import GRID, write
from test_cli_contract import check_contract, mostly, nasty

from smr_viz.cli import settable_names
from smr_viz.designsweep.spec import AXIS_KINDS, METRICS

FUZZ_EXAMPLES = int(os.environ.get("SMR_VIZ_FUZZ_EXAMPLES", "0"))


def toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return (
            repr(v)
            if not isinstance(v, float) or math.isfinite(v)
            else ("nan" if v != v else ("inf" if v > 0 else "-inf"))
        )
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {toml_value(x)}" for k, x in v.items()) + "}"
    return '"?"'


def toml_text(doc: dict) -> str:
    return "\n".join(f"{json.dumps(str(k))} = {toml_value(v)}" for k, v in doc.items()) + "\n"


# ---- one by one ---------------------------------------------------------------------------------------
BAD_SPECS = [
    ({"axes": {}}, "missing key 'scenario'"),
    ({"scenario": "parallel-parking", "axis": {}}, "unknown key 'axis'"),
    ({"scenario": "no-such"}, "unknown scenario 'no-such'"),
    ({"scenario": "attitude", "axes": {"zeta": {"values": [1]}}}, "unknown parameter 'zeta'"),
    ({"scenario": "attitude", "axes": {"sigma": {"values": [1.0]}}}, "sigma = 1.0 is not allowed"),
    ({"scenario": "attitude", "axes": {"sigma": {"grid": [-1, -0.1, 0]}}}, "expected a whole number from 1"),
    ({"scenario": "attitude", "axes": {"sigma": {"grid": [-1, -0.1]}}}, "expected [lo, hi, n]"),
    ({"scenario": "attitude", "axes": {"k_d": {"log": [0, 1, 3]}}}, "a log grid needs lo and hi of one sign"),
    ({"scenario": "attitude", "axes": {"k_d": {"steps": [0, 1, 3]}}}, "an axis is one of"),
    ({"scenario": "attitude", "axes": {"controller": {"grid": [0, 1, 3]}}}, "controller is a choice"),
    (
        {"scenario": "attitude", "axes": {"controller": {"values": ["full", "turbo"]}}},
        "controller = 'turbo' is not allowed",
    ),
    ({"scenario": "attitude", "axes": {"kappa": {"values": ["5"]}}}, "expected a number, got '5'"),
    ({"scenario": "attitude", "axes": {"kappa": {"random": [1, 5]}}}, "need 'samples'"),
    ({"scenario": "attitude", "axes": {"kappa": {"random": [5, 1]}}, "samples": 3, "seed": 1}, "expected lo < hi"),
    ({"scenario": "attitude", "seed": 1}, "'seed' is for random axes"),
    ({"scenario": "attitude", "metrics": ["peak_everything"]}, "unknown metric 'peak_everything'"),
    ({"scenario": "attitude", "metrics": []}, "metrics: expected a non-empty list"),
    ({"scenario": "attitude", "band": [-1, 0.1]}, "band: a settling band must be two positive"),
    ({"scenario": "attitude", "chunk": 0}, "chunk: expected a whole number from 1 to 1e+05"),
    ({"scenario": "attitude", "set": {"duration": -1}}, "duration = -1.0 is not allowed"),
    ({"scenario": "attitude", "set": {"initial.theta": 9}}, "initial.theta = 9.0 is not allowed"),
    (
        {"scenario": "attitude", "axes": {"sigma": {"grid": [-1, -0.1, 100_000]}, "kappa": {"grid": [1, 9, 1000]}}},
        "100000 x 1000 = 1e+08 configurations; a sweep is limited to 1e+07 configurations per spec",
    ),
    (
        {
            "scenario": "attitude",
            "set": {"duration": 1e4},
            "axes": {"sigma": {"grid": [-1, -0.1, 100_000]}, "kappa": {"values": [3, 5]}},
        },
        "2e+05 configurations x 1e+07 steps = 2e+12 robot-steps; a sweep is limited to 1e+12 robot-steps",
    ),
    (
        {"scenario": "attitude", "set": {"duration": 1e5}},
        "each configuration is one run: the longest duration 100000 s",
    ),
    ({"scenario": "attitude", "axes": {"dt": {"values": [1e-6]}}}, "a run is limited to 2e+07 steps"),
    (
        {
            "scenario": "attitude",
            "axes": {f"initial.{n}": {"values": [0]} for n in ("x", "y", "psi", "theta")}
            | {
                n: {"values": [1]}
                for n in ("m_w", "m_b", "J_w2", "J_w3", "J_b2", "J_b3", "l", "ell", "r", "g", "k_c", "k_b", "k_F")
            },
        },
        "at most 16 axes",
    ),
    ([1, 2], "a spec is a table"),
]


@pytest.mark.parametrize(("doc", "needle"), BAD_SPECS, ids=lambda v: ascii(v)[:50] if not isinstance(v, str) else None)
@pytest.mark.parametrize("suffix", [".json", ".toml"])
def test_a_bad_spec_exits_2_with_one_line_naming_the_problem(tmp_path, doc, needle, suffix):
    if suffix == ".toml" and not isinstance(doc, dict):
        pytest.skip("a TOML document is always a table")
    text = json.dumps(doc) if suffix == ".json" else toml_text(doc)
    path = write(tmp_path, f"bad{suffix}", text)
    rc, out, err = check_contract(["sweep", str(path)])
    assert rc == 2 and needle in err and out == "", err
    assert not list(tmp_path.glob("*.parquet*"))  # refused before anything was made


BAD_FILES = [
    ("spec.yaml", "scenario: attitude", "the file must end in .json or .toml"),
    ("bad.toml", "scenario = ", "not valid TOML"),
    ("bad.json", '{"scenario": "attitude",', "not valid JSON"),
    ("nan.json", '{"scenario": "attitude", "set": {"sigma": NaN}}', "NaN is not a number a spec may hold"),
    ("deep.json", "[" * 100_000 + "]" * 100_000, "nest too deep"),
    ("deep.toml", "a = " + "[" * 100_000 + "]" * 100_000, "nest too deep"),
    ("digits.json", '{"scenario": "attitude", "chunk": 1' + "0" * 5000 + "}", "not a valid spec"),
    ("huge.json", '{"scenario": "attitude", "description": "' + "a" * 5_000_000 + '"}', "larger than 4 MB"),
    ("bom.json", "\ufeff" + json.dumps({"scenario": "attitude", "set": {"duration": 0.01}}), None),
]


@pytest.mark.parametrize(("name", "text", "needle"), BAD_FILES, ids=[f[0] for f in BAD_FILES])
def test_a_bad_spec_file_exits_2_with_one_line(tmp_path, name, text, needle):
    path = write(tmp_path, name, text)
    rc, out, err = check_contract(["sweep", str(path), "--dry-run"])
    if needle is None:
        assert rc == 0 and "1 configurations" in out
    else:
        assert rc == 2 and needle in err, err


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--threads", "0"], "expected a number of threads from 1 to 1024"),
        (["--out", "x.csv"], "the output file must end in .parquet"),
        (["--out", "/nonexistent/x.parquet"], "the directory '/nonexistent' does not exist"),
        (["--dask", "local:0"], "local:N takes a number of worker processes"),
        (["--dask", "local", "--threads", "2"], "--threads is for local threads"),
        (["--dask", "tcp://127.0.0.1:1"], "cannot connect"),
    ],
)
def test_bad_flags_exit_2_with_one_line(tmp_path, monkeypatch, argv, needle):
    monkeypatch.setattr("smr_viz.designsweep.execute.CONNECT_TIMEOUT", 1.0)
    path = write(tmp_path, "g.toml", GRID)
    rc, _out, err = check_contract(["sweep", str(path), *[a if a != "x.csv" else str(tmp_path / a) for a in argv]])
    assert rc == 2 and needle in err, err


def test_a_missing_or_odd_spec_path(tmp_path):
    (tmp_path / "dir.toml").mkdir()
    os.mkfifo(tmp_path / "fifo.json")
    for name, needle in (("missing.toml", "does not exist"), ("dir.toml", "is a directory"),
                         ("fifo.json", "is not a regular file")):  # fmt: skip
        rc, _, err = check_contract(["sweep", str(tmp_path / name)])
        assert rc == 2 and needle in err, err


def test_a_scenario_path_is_relative_to_the_spec(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "mine.json").write_text('{"name": "mine", "duration": 0.02, "controller": "balance"}')
    path = write(
        tmp_path / "sub", "s.json", json.dumps({"scenario": "mine.json", "axes": {"sigma": {"values": [-0.2]}}})
    )
    rc, out, _ = check_contract(["sweep", str(path), "--quiet"])
    assert rc == 0 and "sweep mine: 1 configurations" in out
    assert pq.read_table(tmp_path / "sub" / "s.parquet").column("status").to_pylist() == ["ok"]


# ---- sweep-plot ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def result(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("sweep-plot")
    path = write(d, "g.toml", GRID)
    rc, _, _ = check_contract(["sweep", str(path), "--quiet"])
    assert rc == 0
    pq.write_table(pa.table({"a": [1.0]}), d / "plain.parquet")
    (d / "text.parquet").write_text("not parquet")
    return d / "g.parquet"


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--x", "sigma", "--y", "zeta"], "g.parquet' has no such axis; its axes are sigma, kappa, initial.theta"),
        (["--x", "sigma", "--y", "sigma"], "give two different axes"),
        (["--x", "sigma", "--y", "kappa", "--metric", "peak_u"], "names several metrics (peak_u1, peak_u2)"),
        (["--x", "sigma", "--y", "kappa", "--where", "kappa=3"], "--where 'kappa': not one of the other axes"),
        (["--x", "sigma", "--y", "kappa", "--where", "initial.theta"], "--where expects NAME=VALUE"),
        (["--x", "sigma", "--y", "kappa", "--bins", "0"], "expected a number of bins"),
        (["--x", "sigma", "--y", "kappa", "--out", "m.jpg"], "the output file must end in .png"),
    ],
)
def test_sweep_plot_refuses_bad_requests_with_one_line(result, argv, needle):
    rc, out, err = check_contract(["sweep-plot", str(result), *argv])
    assert rc == 2 and needle in err and out == "", err


@pytest.mark.parametrize(
    ("name", "needle"),
    [
        ("missing.parquet", "does not exist"),
        ("plain.parquet", "not a sweep result"),
        ("text.parquet", "is not a Parquet file"),
    ],
)
def test_sweep_plot_refuses_a_file_that_is_not_a_sweep_result(result, name, needle):
    rc, _, err = check_contract(["sweep-plot", str(result.parent / name), "--x", "sigma", "--y", "kappa"])
    assert rc == 2 and needle in err, err


def test_sweep_plot_reduces_reached_by_the_mean_and_settling_by_the_max_unless_told(result, tmp_path):
    argv = ["sweep-plot", str(result), "--x", "sigma", "--y", "kappa", "--out", str(tmp_path / "m.png")]
    for extra, says in ((["--metric", "reached"], "reached (mean of 25 runs a cell)"),
                        ([], "settling_time (max of 25 runs a cell)"),
                        (["--metric", "reached", "--reduce", "min"], "reached (min of 25 runs a cell)")):  # fmt: skip
        rc, out, _ = check_contract([*argv, *extra])
        assert rc == 0 and says in out, out


# ---- the property test ----------------------------------------------------------------------------------
names = st.one_of(st.sampled_from(sorted(settable_names())), st.sampled_from(["zeta", "initial.zeta", "", "\x1b[2J"]),
                  st.text(max_size=8))  # fmt: skip
numbers = st.one_of(
    st.floats(-2, 2),
    st.floats(),
    st.integers(-3, 30),
    st.integers(10**5, 10**9),
    st.sampled_from([5e-324, 1e308, -0.2]),
)
values = st.one_of(numbers, st.text(max_size=6), st.none(), st.booleans(), st.sampled_from(["clip", "aware", "none"]))
axis_args = st.one_of(
    st.tuples(numbers, numbers, st.one_of(st.integers(-1, 40), numbers)).map(list),
    st.tuples(numbers, numbers).map(list),
    st.lists(values, max_size=4),
    values,
)
axes = st.dictionaries(names, st.one_of(st.builds(lambda k, a: {k: a}, st.sampled_from(AXIS_KINDS), axis_args),
                                        st.dictionaries(st.text(max_size=6), axis_args, max_size=2), values),
                       max_size=4)  # fmt: skip
good_axes = st.dictionaries(
    st.sampled_from(["sigma", "kappa", "k_d", "m_b", "initial.theta", "initial.x", "u_max", "saturation", "duration"]),
    st.sampled_from([{"grid": [-0.5, -0.1, 3]}, {"values": [3, 5]}, {"log": [0.1, 1, 3]}, {"random": [-0.3, 0.2]},
                     {"values": ["clip", "aware"]}, {"values": [None, 5]}, {"grid": [0.01, 0.05, 2]}]),
    max_size=3,
)  # fmt: skip
docs = st.fixed_dictionaries(
    {},
    optional={
        "scenario": mostly(st.sampled_from(["attitude", "switching"]), st.one_of(st.just("no-such"), values)),
        "set": mostly(st.just({"duration": 0.05}), st.one_of(st.dictionaries(names, values, max_size=3), values)),
        "axes": mostly(good_axes, st.one_of(axes, values)),
        "metrics": st.one_of(st.lists(st.sampled_from([*METRICS, "zeta"]), max_size=3), values),
        "band": st.one_of(st.lists(numbers, max_size=3), values),
        "chunk": st.one_of(st.integers(-2, 10**6), values),
        "samples": mostly(st.integers(1, 20), st.one_of(st.integers(-2, 10**8), values)),
        "seed": mostly(st.integers(0, 99), st.one_of(st.integers(-2, 2**64), values)),
        "description": st.one_of(st.text(max_size=10), values),
        "zeta": values,
    },
).map(lambda d: {"scenario": "attitude", **d} if "scenario" not in d and len(d) % 3 else d)
texts = st.one_of(
    docs.map(lambda d: ("json", json.dumps(d))),
    docs.map(lambda d: ("toml", toml_text(d))),
    st.tuples(st.sampled_from(["json", "toml"]), st.text(max_size=40)),
)


@settings(
    max_examples=FUZZ_EXAMPLES or 300,
    deadline=None,
    derandomize=not FUZZ_EXAMPLES,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.function_scoped_fixture],
)
@given(data=st.data())
def test_every_sweep_invocation_ends_with_status_0_or_2_and_a_one_line_error(tmp_path, result, data):
    kind = data.draw(st.sampled_from(["sweep", "sweep", "sweep", "sweep-plot"]), label="command")
    if kind == "sweep":
        suffix, text = data.draw(texts, label="spec")
        path = tmp_path / f"fuzz.{suffix}"
        path.write_text(text, encoding="utf-8", errors="surrogatepass")
        flags = data.draw(st.lists(st.sampled_from([["--quiet"], ["--threads", "2"], ["--threads", "x"],
                                                    ["--dask", "local:2"], ["--clean"]]), max_size=2))  # fmt: skip
        argv = ["sweep", str(path), "--dry-run", *[a for f in flags for a in f]]
    else:
        axis = mostly(st.sampled_from(["sigma", "kappa", "initial.theta"]), nasty)
        argv = ["sweep-plot", str(result), "--x", data.draw(axis), "--y", data.draw(axis)]
        argv += data.draw(st.sampled_from([[], ["--metric", "reached"], ["--metric", "settl"], ["--metric", "zz"]]))
        argv += data.draw(st.sampled_from([[], ["--reduce", "mean"], ["--reduce", "sum"]]))
        argv += data.draw(
            st.sampled_from([[], ["--where", "kappa=3"], ["--where", "initial.theta=0.01"], ["--where", "x"]])
        )
        argv += [
            "--out",
            str(tmp_path / data.draw(mostly(st.just("m.png"), st.sampled_from(["m.PNG", "m.jpg", "d/m.png"])))),
        ]
    rc, _, _ = check_contract(argv)
    assert rc in (0, 2)
    event(f"{kind}: exit {rc}")
