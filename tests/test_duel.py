"""The controller duel: two robots in lockstep, `smr-viz compare` against two `simulate` runs, the named alternatives."""

import json

import numpy as np
import pytest

from smr_viz.cli import main
from smr_viz.duel import ALTERNATIVES, METRIC_ROWS, Duel, alternative, compare, metric_rows
from smr_viz.model import kernel_params
from smr_viz.scenarios import load_scenario
from smr_viz.settings import SettingError, apply_settings

# (scenario, --with settings): the duels the issue names, each cheap enough to run twice
DUELS = [
    ("switching-saturated", ["saturation=aware"]),  # plain clipping falls, the aware layer arrives
    ("parallel-parking", ["balance=lqr"]),  # the LQR baseline in place of u_s
    ("parallel-parking", ["posture_sign=printed"]),  # the printed sign drives away and falls
    ("free-oscillation", ["k_d=0.8", "sigma=-0.3"]),  # the same law with other gains
]


PUSHED = {"name": "pushed", "duration": 12, "initial": {"y": 1.5},
          "pushes": [{"t": 1.0, "theta_dot": 1.2}, {"t": 4.5, "theta_dot": -2.0}]}  # fmt: skip


@pytest.mark.parametrize(
    ("name", "settings"),
    [*DUELS, ("pushed.json", ["k_d=3"]), ("pushed.json", ["balance=lqr"])],
    ids=lambda v: v if isinstance(v, str) else " ".join(v),
)
def test_compare_equals_two_separate_simulate_runs_bit_for_bit(tmp_path, capsys, name, settings):
    """The metrics (JSON) and the traces (CSV) of `compare` are those of `simulate` without and with --set
    (with a scenario's pushes: both runs get them)."""
    if name.endswith(".json"):
        (tmp_path / name).write_text(json.dumps(PUSHED))
        name = str(tmp_path / name)
    withs = [a for s in settings for a in ("--with", s)]
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    rc = main(["compare", name, *withs, "--json", "--out", str(a), "--out-with", str(b)])
    doc = json.loads(capsys.readouterr().out)
    sets = [x for s in settings for x in ("--set", s)]
    a2, b2, aj, bj = (tmp_path / n for n in ("a2.csv", "b2.csv", "a2.json", "b2.json"))
    rcs = [main(["simulate", name, "--out", str(a2)]), main(["simulate", name, *sets, "--out", str(b2)])]
    main(["simulate", name, "--out", str(aj)])
    main(["simulate", name, *sets, "--out", str(bj)])
    capsys.readouterr()
    assert a.read_bytes() == a2.read_bytes()
    assert b.read_bytes() == b2.read_bytes()
    assert a.read_bytes() != b.read_bytes()  # the alternative is another run
    for run, path in zip(doc["runs"], (aj, bj), strict=True):
        single = json.loads(path.read_text())
        assert run["metrics"] == single["metrics"]  # every number, exactly (floats round-trip through JSON)
        assert run["status"] == single["status"]
    assert rc == (0 if rcs == [0, 0] else 1)
    assert doc["units"] == {key: unit for key, _label, unit, _get in METRIC_ROWS}


def test_compare_prints_both_summaries_with_units(capsys):
    assert main(["compare", "switching-saturated", "--with", "saturation=aware"]) == 1  # plain clipping falls
    out = capsys.readouterr().out
    lines = {line.split("  ")[0]: line for line in out.splitlines()}
    assert "fallen at 0.6" in lines["status"] and "converged" in lines["status"]
    for label in ("settling time (s)", "peak |theta| (rad)", "peak |u1| (N m)", "peak |u2| (N m)",
                  "effort, integral of (u1^2 + u2^2) dt (N^2 m^2 s)", "time at the bound u_max (s)",
                  "final position error (m)", "final heading error (rad)"):  # fmt: skip
        assert label in lines, out
    # the clipped run never settles ('-'); the aware layer does, in about 15 s
    assert lines["settling time (s)"].split()[3] == "-"
    assert 10 < float(lines["settling time (s)"].split()[4]) < 20


def test_the_comparison_reads_the_simulators_own_summary():
    base = load_scenario("switching-saturated")
    c = compare(base, alternative(base, ["saturation=aware"]))
    sims = [base.run(), alternative(base, ["saturation=aware"]).run()]
    for run, sim in zip(c.runs, sims, strict=True):
        assert run.metrics == sim.metrics()
        assert np.array_equal(run.trace.data, sim.trace().data)
    rows = metric_rows(c.runs[1].metrics)
    assert [r[0] for r in rows] == [r[0] for r in METRIC_ROWS]
    assert dict((r[0], r[3]) for r in rows)["peak_u1"] <= 5.0  # the bound holds at every step


def test_duel_steps_both_robots_on_one_clock_with_the_same_pushes():
    """A duel equals two separate simulators given the same steps and pushes, bit for bit."""
    base = load_scenario("parallel-parking")
    alt = alternative(base, ["balance=lqr"])
    duel = Duel(base, alt)
    singles = [base.simulator(), alt.simulator()]
    for n, push in ((1500, 0.8), (700, -1.5), (2000, None)):
        duel.step(n)
        for s in singles:
            s.step(n)
        if push is not None:
            duel.kick(push)
            for s in singles:
                s.kick(push)
    assert duel.t == pytest.approx(4.2)
    for sim, single in zip(duel.sims, singles, strict=True):
        assert np.array_equal(sim.trace().data, single.trace().data)
        assert sim.metrics() == single.metrics()
    a, b = duel.traces()
    assert not np.array_equal(a["theta"], b["theta"])
    # both felt the pushes: the pitch rate jumps by the push at t = 1.5 s
    for tr in (a, b):
        i = np.flatnonzero(tr["t"] == 1.5)
        assert len(i) == 2 and tr["theta_dot"][i[1]] - tr["theta_dot"][i[0]] == pytest.approx(0.8)


def test_a_robot_that_falls_stays_down_while_the_other_runs_on():
    base = load_scenario("switching-saturated")  # plain clipping at 5 N m: falls at 0.63 s
    duel = Duel(base, alternative(base, ["saturation=aware"]))
    assert duel.step(3000) == ("fallen", "ok")
    assert duel.sims[0].t == pytest.approx(0.63, abs=0.01) and duel.sims[1].t == 3.0
    duel.kick(0.1)  # the fallen robot is not pushed
    assert duel.step(100) == ("fallen", "ok") and duel.t == pytest.approx(3.1)
    ghosts = duel.branch(0.5)  # both restart at 0.5 s, the fallen one too
    assert [g["t"][-1] for g in ghosts] == [pytest.approx(0.63, abs=0.01), pytest.approx(3.1)]
    assert duel.sims[0].status == "ok" and duel.sims[0].t == duel.sims[1].t == 0.5


def test_a_duel_refuses_two_clocks_or_two_initial_states():
    base = load_scenario("parallel-parking")
    with pytest.raises(ValueError, match="one clock"):
        Duel(base, alternative(base, ["dt=0.002"]))
    with pytest.raises(ValueError, match="one state"):
        Duel(base, alternative(base, ["initial.theta=0.1"]))


@pytest.mark.parametrize("name", sorted(ALTERNATIVES))
def test_each_named_alternative_is_a_set_assignment_that_changes_what_it_names(name):
    """The named alternatives are --set settings; each changes the kernels' record where it says."""
    field = {"lqr": "balance", "printed-sign": "posture_sign", "clip": "saturation", "aware": "saturation"}[name]
    start = {"clip": ["saturation=aware", "u_max=5"], "aware": ["u_max=5"]}.get(name, [])
    base = apply_settings(load_scenario("switching"), start)
    alt = alternative(base, ALTERNATIVES[name][1])
    p0, p1 = (kernel_params(s.robot, s.gains, s.config, s.goal) for s in (base, alt))
    changed = {f for f in p0._fields if getattr(p0, f) != getattr(p1, f)}
    assert field in changed
    assert changed <= {field, "lqr_theta", "lqr_varphi_dot", "lqr_theta_dot", "v_max", "omega_max", "e_max", "ref_gain",
                       "substeps", "fastest_rate"}  # fmt: skip


def test_an_alternative_refuses_a_setting_naming_the_flag():
    with pytest.raises(SettingError, match=r"^--with: kappa = -1\.0 is not allowed"):
        alternative(load_scenario("switching"), ["kappa=-1"])


def test_a_branch_that_one_robot_cannot_take_changes_neither():
    base = load_scenario("switching-saturated")
    duel = Duel(base, alternative(base, ["saturation=aware"]), capacity=50)  # 0.5 s of history each
    duel.step(3000)  # the clipped robot's history ends at its fall, 0.63 s; the other's starts at 2.5 s
    before = [(s.t, s.status, s.trace().data.copy()) for s in duel.sims]
    with pytest.raises(ValueError, match="no recorded state at or before t = 1"):
        duel.branch(1.0)
    for (t, status, rows), sim in zip(before, duel.sims, strict=True):
        assert (sim.t, sim.status) == (t, status) and np.array_equal(sim.trace().data, rows)
