"""The command line's contract, for every argument it can be given.

``smr_viz.cli.main(argv)`` returns 0 (done), 1 (the run fell or diverged) or 2 (a bad argument);
exit 2 prints exactly one line on stderr; nothing raises, nothing prints a traceback, a warning or a
raw control character, and nothing hangs: a request beyond the limits of smr_viz.limits is refused
before it computes. Checked two ways: the malformed invocations of issue 9 one by one (each used to
end in a traceback or to hang), and a property test over the CLI's grammar (subcommands, flags with
valid, boundary and malformed values, --set with any name, scenario names and fuzzed scenario files).

The property test is derandomized (the same examples every run, so the suite does not flake);
``SMR_VIZ_FUZZ_EXAMPLES=N`` runs N fresh random examples instead.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import sys
import warnings
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from smr_viz.cli import main, settable_names
from smr_viz.params import Gains, RobotParams, field_spec

FUZZ_EXAMPLES = int(os.environ.get("SMR_VIZ_FUZZ_EXAMPLES", "0"))


def run(argv: list[str]) -> tuple[int, str, str]:
    """main(argv) with stdout and stderr as a terminal would take them (UTF-8, stdout strict)."""
    out_b, err_b = io.BytesIO(), io.BytesIO()
    out = io.TextIOWrapper(out_b, encoding="utf-8", errors="strict", write_through=True)
    err = io.TextIOWrapper(err_b, encoding="utf-8", errors="backslashreplace", write_through=True)
    with warnings.catch_warnings(record=True) as caught, redirect_stdout(out), redirect_stderr(err):
        warnings.simplefilter("always")
        rc = main(argv)
    assert not caught, [str(w.message) for w in caught]
    return rc, out_b.getvalue().decode("utf-8"), err_b.getvalue().decode("utf-8")


def check_contract(argv: list[str]) -> tuple[int, str, str]:
    rc, out, err = run(argv)
    assert rc in (0, 1, 2), (rc, err)
    assert "Traceback" not in err
    for text in (out, err):
        assert all(c.isprintable() or c == "\n" for c in text), ascii(text[:300])
    if rc == 2:
        assert err.startswith("error: ") and err.endswith("\n") and err.count("\n") == 1, ascii(err[:300])
        assert len(err) < 2100
    else:
        assert err == "", ascii(err[:300])
    return rc, out, err


# ---- the fixtures a user can point the command line at ---------------------------------------------
@pytest.fixture(scope="module")
def place(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("cli-contract")
    (d / "dir.json").mkdir()
    (d / "dir.csv").mkdir()
    os.mkfifo(d / "fifo.json")
    (d / "huge.json").write_text('{"name": "x", "description": "' + "a" * 1_100_000 + '"}')
    (d / "brackets.json").write_text("[" * 100_000 + "]" * 100_000)
    (d / "objects.json").write_text('{"a":' * 50_000 + "1" + "}" * 50_000)
    (d / "int400.json").write_text('{"name": "x", "duration": 0.1, "robot": {"m_b": 1' + "0" * 400 + "}}")
    (d / "int5000.json").write_text('{"name": "x", "duration": 0.1, "robot": {"m_b": 1' + "0" * 5000 + "}}")
    (d / "surrogate.json").write_text('{"name": "\\ud800", "duration": 0.1}')
    (d / "ctrl.json").write_text('{"name": "\\u001b[31mred", "duration": 0.1}')
    (d / "mb1e308.json").write_text('{"name": "x", "duration": 0.1, "robot": {"m_b": 1e308}}')
    (d / "dur1e6.json").write_text('{"name": "x", "duration": 1e6}')
    (d / "dt1e-9.json").write_text('{"name": "x", "duration": 40, "dt": 1e-9}')
    (d / "badutf8.json").write_bytes(b'{"name": "\xff"}')
    (d / "short.json").write_text('{"name": "short", "duration": 0.2, "controller": "balance"}')
    (d / "out").mkdir()
    return d


SCENARIO_FILES = [
    "dir.json", "fifo.json", "huge.json", "brackets.json", "objects.json", "int400.json", "int5000.json",
    "surrogate.json", "ctrl.json", "mb1e308.json", "dur1e6.json", "dt1e-9.json", "badutf8.json", "short.json",
    "missing.json",
]  # fmt: skip
BUNDLED = ["attitude", "attitude-tilted", "free-oscillation", "parallel-parking", "switching", "switching-saturated"]
OUT_PATHS = [
    "out/r.csv", "out/r.json", "out/R.CSV", "dir.csv", "out/r.txt", "out/\x1b[2J.csv", "/nonexistent/r.csv",
    "/proc/r.csv", "/dev/null/r.csv", "fifo.json/x.csv", "out/" + "x" * 300 + ".csv", "out/a\udcff.csv",
]  # fmt: skip

# ---- values ------------------------------------------------------------------------------------------
NASTY = [
    "nan", "NaN", "inf", "-inf", "Infinity", "-0", "0", "-0.0", "5e-324", "-5e-324", "1e308", "-1e308", "1e309",
    "1e-9", "1e9", "1e6", "1e300", "1" + "0" * 400, "1" + "0" * 5000, "-" + "9" * 400, "abc", "", " ", "0x10",
    "1_000", "1e", "--", "=", "\x1b[2J", "\ud800", "\udcff", "\x00", "1\n2", "é", "٣",
]  # fmt: skip
nasty = st.one_of(
    st.sampled_from(NASTY),
    st.floats().map(repr),
    st.integers().map(str),
    st.text(max_size=12),
)


def mostly(valid: st.SearchStrategy, bad: st.SearchStrategy, odds: int = 3) -> st.SearchStrategy:
    """valid ``odds`` times for each bad one (so that most invocations get past the first check)."""
    return st.sampled_from([0] * odds + [1]).flatmap(lambda i: (valid, bad)[i])


def log_uniform(lo: float, hi: float) -> st.SearchStrategy[float]:
    sign = -1.0 if hi < 0 else 1.0
    a, b = sorted((math.log(abs(lo)), math.log(abs(hi))))
    return st.floats(a, b).map(lambda u: sign * math.exp(u))


def spec_values(cls: type, name: str) -> st.SearchStrategy[str]:
    """An allowed value of the field across its whole range (log-uniform), or exactly an edge."""
    s = field_spec(cls, name)
    lo = 1e-6 if s.lo == 0 else s.lo
    edges = [repr(v) for v in (s.lo, s.hi) if s.contains(v)]
    return st.one_of(st.sampled_from(edges), log_uniform(lo, s.hi).map(repr))


# Runs stay cheap: the valid durations and steps the strategies draw are short; everything else they
# draw for them is refused (out of range, or beyond the step limit, which is checked before running).
short_duration = st.one_of(st.floats(1e-3, 0.5).map(repr), st.sampled_from(["0.01", "0.1", "5e-324"]))
long_duration = st.one_of(
    st.sampled_from(["1e6", "1e9", "1e308", "1e300", "0", "-1", "nan", "inf", "1" + "0" * 400]),
    st.floats(min_value=1e5).map(repr),
    st.text(max_size=8),
)
durations = mostly(short_duration, long_duration)
dts = mostly(
    st.sampled_from(["0.001", "0.002", "0.0005"]),
    st.one_of(
    st.sampled_from(["0.5", "1e308", "5e-324", "1e-9", "1e-7", "0", "-0.001", "nan", "inf", "0.1000001"]),
    st.floats(min_value=0.1, exclude_min=True).map(repr),
    st.floats(max_value=1e-6, exclude_max=True).map(repr),
    st.text(max_size=8),
    ),
)  # fmt: skip
sample_dts = mostly(st.sampled_from(["0.01", "0.002", "0.001", "0.05", "0.1", "0.0015", "1"]), nasty)

ROBOT = [f.name for f in dataclasses.fields(RobotParams)]
GAINS = [f.name for f in dataclasses.fields(Gains)]
VALUES: dict[str, st.SearchStrategy[str]] = {n: spec_values(RobotParams, n) for n in ROBOT}
VALUES |= {n: spec_values(Gains, n) for n in GAINS}
VALUES |= {
    "dt": dts,
    "duration": durations,
    "theta_limit": st.one_of(st.floats(0.01, 10).map(repr), st.sampled_from(["10", "5e-324", "11"])),
    "u_max": st.one_of(
        st.sampled_from(["none", "null", "inf", "5", "1e9", "5e-324"]), log_uniform(1e-6, 1e9).map(repr)
    ),
    "controller": st.sampled_from(["full", "balance", "none", "turbo", ""]),
    "posture_sign": st.sampled_from(["working", "printed", "minus"]),
    "saturation": st.sampled_from(["clip", "aware", "soft"]),
    "balance": st.sampled_from(["cl", "lqr", "pid"]),
}


def set_items() -> st.SearchStrategy[str]:
    known = st.sampled_from(sorted(settable_names())).flatmap(
        lambda n: mostly(VALUES.get(n, st.floats(-1e4, 1e4).map(repr)), nasty).map(lambda v: f"{n}={v}")
    )
    unknown = st.tuples(
        st.one_of(st.sampled_from(["zeta", "initial.zeta", "goal.z", "", "\x1b[31m"]), st.text(max_size=8)), nasty
    )
    odd = st.one_of(unknown.map(lambda nv: f"{nv[0]}={nv[1]}"), st.sampled_from(["sigma", "=1", "sigma==1", "m_b=1=2"]))
    return mostly(known, odd)


def sets(max_size: int = 3) -> st.SearchStrategy[list[str]]:
    return st.lists(set_items(), max_size=max_size).map(lambda items: [a for item in items for a in ("--set", item)])


# fuzzed scenario documents, written to a file for each example (kept cheap like the flags)
doc_values = st.one_of(
    st.none(), st.booleans(), st.integers(), st.integers(min_value=10**300, max_value=10**400),
    st.floats(), st.text(max_size=12), st.sampled_from([5e-324, 1e308, 0.1, 15.0, -0.2]),
)  # fmt: skip
scenario_docs = st.fixed_dictionaries(
    {"name": st.one_of(st.text(max_size=90), doc_values, st.sampled_from(["ok", "\ud800", "\x1b[2J"]))},
    optional={
        "description": st.one_of(st.text(max_size=20), doc_values),
        "duration": st.one_of(st.floats(1e-3, 0.3), st.floats(min_value=1e5), doc_values),
        "dt": st.one_of(st.sampled_from([0.001, 0.002, 0.5, 1e-9, 5e-324]), doc_values),
        "controller": st.one_of(st.sampled_from(["full", "balance", "none"]), doc_values),
        "saturation": st.sampled_from(["clip", "aware", 1]),
        "balance": st.sampled_from(["cl", "lqr"]),
        "u_max": st.one_of(st.none(), st.sampled_from([5.0, 5e-324, 1e308, -1])),
        "robot": st.dictionaries(st.sampled_from([*ROBOT, "zeta"]), st.one_of(st.floats(), doc_values), max_size=3),
        "gains": st.dictionaries(st.sampled_from([*GAINS, "gamma"]), st.one_of(st.floats(), doc_values), max_size=3),
        "initial": st.one_of(
            st.dictionaries(st.sampled_from(["theta", "x", "psi", "theta_dot"]), st.floats(), max_size=2), doc_values
        ),
        "goal": st.dictionaries(st.sampled_from(["x", "y", "psi", "z"]), st.floats(), max_size=2),
        "speed": doc_values,
    },
)
scenario_texts = st.one_of(
    scenario_docs.map(lambda d: json.dumps(d)),
    st.sampled_from(['{"name": "x",', "", "null", "[]", '{"name": "x", "duration": 0.1}{', "\ufeff{}"]),
    st.text(max_size=40),
)


@st.composite
def scenario_args(draw, place: Path, counter: list[int]) -> str:
    kind = draw(st.sampled_from(["bundled", "bundled", "file", "doc", "name"]))
    if kind == "bundled":
        return draw(st.sampled_from(BUNDLED))
    if kind == "file":
        name = draw(st.sampled_from([*SCENARIO_FILES, "/dev/zero", "/", "/proc/self/status"]))
        return name if name.startswith("/") else str(place / name)
    if kind == "doc":
        counter[0] += 1
        path = place / f"fuzz{counter[0]}.json"
        path.write_text(draw(scenario_texts), encoding="utf-8", errors="surrogatepass")
        return str(path)
    return draw(st.one_of(nasty, st.sampled_from(["no-such", "a/b", "x" * 5000, "../attitude", "attitude.json"])))


def flag(name: str, values: st.SearchStrategy[str]) -> st.SearchStrategy[list[str]]:
    return mostly(st.one_of(st.just([]), values.map(lambda v: [name, v])), st.just([name]), odds=15)


@st.composite
def out_args(draw, place: Path) -> list[str]:
    rel = draw(mostly(st.sampled_from(OUT_PATHS[:3]), st.sampled_from(OUT_PATHS)))
    return ["--out", rel if rel.startswith("/") else str(place / rel)] if draw(st.booleans()) else []


@st.composite
def argvs(draw, place: Path, counter: list[int]) -> list[str]:
    cmd = draw(
        st.sampled_from(["scenarios", "simulate", "compare", "table2", "stability", "roa", "saturation-sweep", "junk"])
    )
    if cmd == "scenarios":
        return ["scenarios", *draw(st.lists(nasty, max_size=1))]
    if cmd == "simulate":
        argv = ["simulate", draw(scenario_args(place, counter))]
        argv += draw(flag("--duration", durations)) + draw(flag("--dt", dts)) + draw(flag("--sample-dt", sample_dts))
        return argv + draw(sets()) + draw(out_args(place))
    if cmd == "compare":
        argv = ["compare", draw(scenario_args(place, counter))]
        argv += draw(flag("--duration", durations)) + draw(flag("--dt", dts)) + draw(flag("--sample-dt", sample_dts))
        withs = draw(st.lists(set_items(), max_size=2))
        argv += [a for item in withs for a in ("--with", item)] + draw(sets(1))
        return argv + draw(out_args(place)) + draw(st.sampled_from([[], ["--json"]]))
    if cmd == "table2":
        theta0 = mostly(
            st.floats(0.05, 3.1).map(repr), st.one_of(st.sampled_from(["-0.3", "1e-6", "3.1416", "4"]), nasty)
        )
        values = mostly(st.lists(theta0, min_size=1, max_size=2), st.integers(98, 3000).map(lambda n: ["0.1"] * n))
        names = st.sampled_from([*ROBOT, "sigma", "k_d", "dt", "zeta"])
        items = st.lists(
            names.flatmap(lambda n: mostly(VALUES.get(n, nasty), nasty).map(lambda v: f"{n}={v}")), max_size=2
        )
        argv = ["table2", *(["--theta0", *draw(values)] if draw(st.booleans()) else [])]
        return argv + [a for item in draw(items) for a in ("--set", item)] + draw(st.sampled_from([[], ["--json"]]))
    if cmd == "stability":
        return ["stability", *draw(sets()), *draw(st.sampled_from([[], ["--json"]]))]
    if cmd == "roa":
        edge = mostly(st.floats(-3.14, 3.14).map(repr), st.one_of(st.sampled_from(["-4", "4", "-1e4", "1e4"]), nasty))
        count = mostly(
            st.integers(1, 4).map(str), st.one_of(st.sampled_from(["0", "2.5", "1001", "1002", "-1", "nan"]), nasty)
        )
        grid = st.tuples(edge, edge, count).map(list)
        argv = ["roa"]
        for name in ("--theta0", "--theta-dot0"):
            if draw(st.booleans()):
                argv += [name, *draw(mostly(grid, st.lists(edge, max_size=2)))]
        argv += draw(flag("--duration", durations)) + draw(sets(2)) + draw(out_args(place))
        return argv + draw(st.sampled_from([[], ["--json"]]))
    if cmd == "saturation-sweep":
        bound = mostly(log_uniform(1e-3, 1e308).map(repr), nasty)
        bounds = mostly(st.lists(bound, min_size=1, max_size=2), st.integers(200, 10_000).map(lambda n: ["5"] * n))
        argv = ["saturation-sweep", draw(scenario_args(place, counter))]
        argv += ["--umax", *draw(bounds)] if draw(st.booleans()) else []
        return argv + draw(st.sampled_from([[], [], [], [], ["--json"], ["--smallest"]]))
    return draw(st.lists(st.one_of(nasty, st.sampled_from(["-h", "--help", "simulate", "--set", "--out"])), max_size=4))


@settings(
    max_examples=FUZZ_EXAMPLES or 300,
    deadline=None,
    derandomize=not FUZZ_EXAMPLES,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(data=st.data())
def test_every_invocation_ends_with_status_0_1_or_2_and_a_one_line_error(place, data):
    argv = data.draw(argvs(place, COUNTER), label="argv")
    rc, _, _ = check_contract(argv)
    event(f"{argv[0] if argv and argv[0] in SUBCOMMANDS else '(other)'}: exit {rc}")


COUNTER = [0]
SUBCOMMANDS = ("scenarios", "simulate", "compare", "table2", "stability", "roa", "saturation-sweep")


# ---- compare --with: the grammar and the errors of --set -------------------------------------------
def _bad_number(cls_or_spec) -> st.SearchStrategy[str]:
    """Text that is no allowed value of the field: not a number, not finite, or outside its range."""
    s = cls_or_spec
    outside = [v for v in (s.lo - 1.0 - abs(s.lo), s.hi * 10.0 + 1.0) if math.isfinite(v)]
    outside += [v for v in (s.lo, s.hi) if math.isfinite(v) and not s.contains(v)]
    not_numbers = st.text(max_size=8).filter(lambda t: not _is_float(t))
    return st.one_of(st.sampled_from([repr(v) for v in outside] + ["nan", "inf", "-inf", "1e999"]), not_numbers)


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _bad_withs() -> st.SearchStrategy[tuple[str, str]]:
    """(a --with item that must be refused, what the one-line error must contain)."""
    from smr_viz.model import Posture, State, field_range
    from smr_viz.params import SimConfig

    specs = {n: field_spec(RobotParams, n) for n in ROBOT} | {n: field_spec(Gains, n) for n in GAINS}
    specs |= {n: field_spec(SimConfig, n) for n in ("dt", "duration", "theta_limit")}
    specs |= {f"initial.{f.name}": field_range(State, f.name) for f in dataclasses.fields(State)}
    specs |= {f"goal.{f.name}": field_range(Posture, f.name) for f in dataclasses.fields(Posture)}
    numbers = st.sampled_from(sorted(specs)).flatmap(lambda n: _bad_number(specs[n]).map(lambda v: (f"{n}={v}", n)))
    u_max = st.sampled_from(["0", "-5", "nan", "abc", "-inf", "1e999"]).map(lambda v: (f"u_max={v}", "u_max"))
    choices = st.sampled_from(["controller", "posture_sign", "saturation", "balance"]).flatmap(
        lambda n: st.text(max_size=8).filter(lambda t: t.strip() not in ("full", "balance", "none", "working",
                                                                          "printed", "clip", "aware", "cl", "lqr"))
        .map(lambda v: (f"{n}={v}", n))
    )  # fmt: skip
    names = set(settable_names())
    unknown = st.text(max_size=12).filter(lambda t: "=" not in t and t.strip() and t.strip() not in names)
    unknowns = st.tuples(unknown, st.text(max_size=6)).map(lambda nv: (f"{nv[0]}={nv[1]}", "unknown parameter"))
    malformed = st.one_of(
        st.text(max_size=10).filter(lambda t: "=" not in t), st.text(max_size=6).map(lambda v: "=" + v)
    )
    bad = st.one_of(numbers, u_max, choices, unknowns, malformed.map(lambda t: (t, "expects NAME=VALUE")))
    return bad.filter(lambda b: not b[0].startswith("-"))  # (argparse would take it for a flag)


@settings(max_examples=FUZZ_EXAMPLES or 200, deadline=None, derandomize=not FUZZ_EXAMPLES)
@given(bad=_bad_withs(), good=st.sampled_from([[], ["--with", "k_d=2"], ["--with", "balance=lqr"]]))
def test_a_bad_with_value_exits_2_with_one_line_naming_the_flag(bad, good):
    item, needle = bad
    rc, out, err = check_contract(["compare", "attitude", "--duration", "0.01", *good, "--with", item])
    assert rc == 2 and out == "", err
    assert err.startswith("error: --with") and needle in err, ascii(err)


# ---- issue 9, item 11: the invocations that ended in a traceback or hung -------------------------
def files(place: Path, name: str) -> str:
    return str(place / name)


ISSUE_CASES = [
    (["simulate", "attitude", "--duration", "1e9"], "duration = 1000000000.0 is not allowed"),
    (["simulate", "attitude", "--duration", "1e308"], "duration = 1e+308 is not allowed"),
    (["simulate", "attitude", "--dt", "0.5"], "dt = 0.5 is not allowed"),
    (["simulate", "attitude", "--dt", "1e308"], "dt = 1e+308 is not allowed"),
    (["simulate", "attitude", "--dt", "5e-324"], "dt = 5e-324 is not allowed"),
    (["simulate", "attitude", "--sample-dt", "1e308"], "sample_dt = 1e+308 is not allowed"),
    (["simulate", "attitude", "--sample-dt", "1e300"], "sample_dt = 1e+300 is not allowed"),
    (
        ["simulate", "attitude", "--duration", "1e6", "--sample-dt", "0.001"],
        "--duration 1e+06 s at dt 0.001 s is 1e+09",
    ),
    (
        ["simulate", "attitude", "--duration", "2e4", "--sample-dt", "0.001"],
        "2e+07 samples (2.72 GB); a trace is limited",
    ),
    (["simulate", "attitude", "--duration", "1e6"], "a run is limited to 2e+07 steps"),
    (["simulate", "attitude", "--dt", "1e-9"], "dt = 1e-09 is not allowed"),
    (
        ["simulate", "attitude", "--dt", "1e-6"],
        "the scenario's duration 30 s at --dt 1e-06 s is 3e+07 integration steps",
    ),
    (["simulate", "attitude", "--set", "l=5e-324"], "l = 5e-324 is not allowed"),
    (["simulate", "attitude", "--set", "sigma=-5e-324"], "sigma = -5e-324 is not allowed"),
    (["stability", "--set", "m_b=1e308"], "m_b = 1e+308 is not allowed"),
    (["table2", "--set", "r=1e308"], "r = 1e+308 is not allowed"),
    (["roa", "--theta0", "0", "1", "nan"], "N must be a whole number of grid points"),
    (["roa", "--duration", "1e9"], "duration = 1000000000.0 is not allowed"),
    (["roa", "--duration", "1e6"], "roa: --duration 1e+06 s at dt 0.001 s is 1e+09 integration steps"),
    (["roa", "--theta0", "-1", "1", "1001", "--theta-dot0", "-1", "1", "1001"], "1002001 robots x 5000 steps"),
    (["roa", "--theta0", "-4", "4", "3"], "theta0: initial.theta = -4.0 is not allowed"),
    (["roa", "--out", "/nonexistent/r.csv"], "the directory '/nonexistent' does not exist"),
    (["table2", "--theta0", "nan"], "theta0 = nan rad is not allowed"),
    (["table2", "--theta0", "0"], "theta0 = 0.0 rad is not allowed"),
    (["table2", "--theta0", "inf"], "theta0 = inf rad is not allowed"),
    (["table2", "--theta0", *["0.1"] * 2000], "a Table 2 of 2000 rows is 4.1e+08 integration steps"),
    (["saturation-sweep", "attitude", "--umax", *["5"] * 10_000], "a sweep of 20000 runs of 30 s"),
    (["saturation-sweep", "attitude", "--umax", "inf"], "u_max = inf is not allowed"),
    (["scenarios", "\x1b[2J"], "unrecognized arguments: \\x1b[2J"),
]
for _name in ("m_w", "m_b", "J_w2", "J_b2", "g", "k_d", "k_c", "l", "ell", "r"):
    ISSUE_CASES.append((["simulate", "attitude", "--set", f"{_name}=1e308"], f"{_name} = 1e+308 is not allowed"))
FILE_CASES = [
    ("int400.json", "int400.json: robot.m_b: expected a finite number, got a 401-digit integer"),
    ("int5000.json", "robot.m_b: expected a finite number, got a 5001-digit integer"),
    ("brackets.json", "brackets.json: objects or arrays nest more than 16 levels deep"),
    ("objects.json", "objects.json: objects or arrays nest more than 16 levels deep"),
    ("surrogate.json", "name must be a non-empty printable string of at most 80 characters, got '\\ud800'"),
    ("ctrl.json", "got '\\x1b[31mred'"),
    ("mb1e308.json", "robot: m_b = 1e+308 is not allowed"),
    ("dur1e6.json", "the scenario's duration 1e+06 s at dt 0.001 s is 1e+09 integration steps"),
    ("dir.json", "dir.json' is a directory"),
    ("fifo.json", "fifo.json' is not a regular file"),
    ("huge.json", "huge.json' is larger than 1 MB"),
    ("missing.json", "missing.json' does not exist"),
]


@pytest.mark.parametrize(("argv", "needle"), ISSUE_CASES, ids=lambda v: ascii(v)[:60] if isinstance(v, list) else None)
def test_the_invocations_of_the_issue_exit_2_with_one_line_naming_the_problem(argv, needle):
    rc, out, err = check_contract(argv)
    assert rc == 2 and needle in err and out == "", err


@pytest.mark.parametrize(("name", "needle"), FILE_CASES)
@pytest.mark.parametrize("command", ["simulate", "saturation-sweep"])
def test_the_scenario_files_of_the_issue_exit_2_with_one_line_naming_the_problem(place, command, name, needle):
    rc, out, err = check_contract([command, files(place, name)])
    assert rc == 2 and needle in err and out == "", err


def test_dev_zero_is_refused_at_once():
    rc, _, err = check_contract(["simulate", "/dev/zero"])
    assert rc == 2 and "'/dev/zero' is not a regular file" in err


@pytest.mark.parametrize("rel", ["dir.csv", "/nonexistent/r.csv", "/proc/r.csv", "out/r.txt", "out/\x1b[2J.csv"])
@pytest.mark.parametrize("command", [["simulate", "attitude", "--duration", "0.05"], ["roa", "--duration", "0.05"]])
def test_out_paths_that_cannot_be_written_exit_2_before_computing(place, command, rel):
    path = rel if rel.startswith("/") else str(place / rel)
    rc, out, err = check_contract([*command, "--out", path])
    if rel == "out/\x1b[2J.csv":  # a legal (if unwise) file name: written, and echoed escaped
        assert rc == 0 and "\\x1b[2J.csv" in out and (place / rel).is_file()
        return
    assert rc == 2 and out == "", err
    assert {"dir.csv": "is a directory", "/nonexistent/r.csv": "does not exist", "/proc/r.csv": "cannot write",
            "out/r.txt": "the output file must end in .csv"}[rel] in err  # fmt: skip


def test_a_scenario_directory_with_a_bad_file_lists_it_with_its_error(tmp_path, monkeypatch):
    (tmp_path / "good.json").write_text('{"name": "good", "duration": 3}')
    (tmp_path / "bad.json").write_text('{"name": "\\u001b[2J", "duration": 3}')
    monkeypatch.setenv("SMR_VIZ_SCENARIOS", str(tmp_path))
    rc, out, _ = check_contract(["scenarios"])  # used to end in a traceback at the bad file
    assert rc == 1
    assert out.splitlines() == [
        "bad   cannot be loaded: bad.json: name must be a non-empty printable string of at most 80 characters, "
        "got '\\x1b[2J'",
        "good      3 s  ",
    ]


def test_help_returns_0_instead_of_raising_system_exit():
    rc, out, _ = run(["simulate", "--help"])
    assert rc == 0 and "--sample-dt" in out


def test_valid_runs_are_unchanged(place):
    rc, out, _ = check_contract(["simulate", files(place, "short.json")])
    assert rc == 0 and "scenario        short" in out
    assert sys.stdout is not None
