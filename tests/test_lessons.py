"""The lessons of assets/lessons/: each loads, its scenario runs, and every claim its text makes holds.

One check per lesson (CHECKS); a lesson without one fails test_every_lesson_has_a_check. Each check runs the
lesson's scenario and its "show me" change and asserts the numbers the text states, within the precision it
states them; the linearized claims are computed from smr_viz.control.linear and smr_viz.analysis.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from smr_viz.analysis import stable_sigma_interval
from smr_viz.cli import main
from smr_viz.control.linear import balance_eigenvalues, cl_row, closed_loop, linear_model
from smr_viz.kernels.balance import dissipation_input
from smr_viz.kernels.dynamics import energies
from smr_viz.kernels.posture import posture_terms
from smr_viz.lessons import SECTIONS, Lesson, LessonError, load_lesson, load_lessons
from smr_viz.model import kernel_params
from smr_viz.params import Gains, RobotParams, SimConfig, sigma_interval_eq17
from smr_viz.scenarios import Scenario
from smr_viz.simulator import Simulator
from smr_viz.trace import Trace

LESSONS = {lesson.slug: lesson for lesson in load_lessons()}
ROBOT = RobotParams()


def runs(lesson: Lesson) -> tuple[Simulator, Simulator]:
    """The lesson's scenario and its "show me" change, each run for its duration."""
    return lesson.scenario.run(), lesson.show_me_scenario().run()


def window(tr: Trace, name: str, t0: float, t1: float) -> np.ndarray:
    t = tr["t"]
    return tr[name][(t >= t0) & (t < t1)]


def cl_hessian_theta_dot(sigma: float) -> float:
    """The theta_dot entry of E_c's Hessian at the upright (proof of Prop. 1): b - h^2 r^2 / a + a (1 + h r / a)^2 / sigma."""
    a, b, h, r = ROBOT.a, ROBOT.b, ROBOT.h, ROBOT.r
    return b - h * h * r * r / a + a * (1.0 + h * r / a) ** 2 / sigma


# ---- the lessons, claim by claim -----------------------------------------------------------------
def check_energy_shaping(lesson: Lesson) -> None:
    sc = lesson.scenario
    assert sc.initial.theta == 1.0 and sc.config.controller == "balance"
    assert (sc.gains.k_c, sc.gains.k_d, sc.gains.sigma) == (1.0, 0.0, -0.2)
    lo, hi = sigma_interval_eq17(ROBOT)
    assert lo < sc.gains.sigma < hi  # inside eq. 17 ...
    assert -ROBOT.h * ROBOT.g < 0 and cl_hessian_theta_dot(sc.gains.sigma) < 0  # ... the upright is a maximum of E_c
    base, off = runs(lesson)
    tr = base.trace()
    Ec, E, theta = tr["E_c"], tr["E"], tr["theta"]
    assert base.status == "ok" and base.t == 10.0  # neither falls ...
    assert np.max(np.abs(Ec - Ec[0])) / abs(Ec[0]) < 1e-12  # E_c conserved to about 1e-13
    assert np.max(theta) == pytest.approx(1.0, abs=2e-3) and np.min(theta) == pytest.approx(-1.0, abs=2e-3)
    assert np.max(np.abs(window(tr, "theta", 7.0, 10.0))) == pytest.approx(1.0, abs=2e-3)  # ... nor settles
    assert np.ptp(E) == pytest.approx(130, abs=5)  # the motor's work
    assert np.all(tr["u2"] == 0.0) and base.metrics().peak_u1 == pytest.approx(29, abs=0.5)
    # show me: u = 0; E conserved, E_c not, the body falls in 0.22 s
    tr0 = off.trace()
    assert off.status == "fallen" and off.t == pytest.approx(0.22, abs=0.005)
    assert np.max(np.abs(tr0["E"] - tr0["E"][0])) / abs(tr0["E"][0]) < 1e-10
    assert np.ptp(tr0["E_c"]) > 1.0


def check_damping(lesson: Lesson) -> None:
    sc = lesson.scenario
    assert sc.initial.theta == 1.0 and sc.duration == 20 and (sc.gains.k_c, sc.gains.k_d) == (1.0, 0.0)
    base, damped = runs(lesson)
    Ec = base.trace()["E_c"]
    assert base.status == "ok" and np.max(np.abs(Ec - Ec[0])) / abs(Ec[0]) < 1e-12  # flat with k_d = 0
    assert lesson.show_me == ("k_d=0.8",)
    tr = damped.trace()
    Ec = tr["E_c"]
    h, g = ROBOT.h, ROBOT.g
    assert Ec[0] == pytest.approx(h * g * math.cos(1.0)) and Ec[0] == pytest.approx(23.9, abs=0.05)
    assert np.max(np.diff(Ec)) <= 1e-12 * Ec[0]  # down at every step, never up
    fine = lesson.show_me_scenario().run(record_every=1)  # dE_c/dt = -k_d u_d^2 (eq. 18), by central differences
    rows = fine.trace().data[fine.trace()["t"] < 13.0]  # (the fall's last steps are too fast for differences)
    ud = np.array([dissipation_input(r[5], r[7], r[8], fine.params) for r in rows[1:-1]])
    rate = (rows[2:, 14] - rows[:-2, 14]) / (rows[2:, 0] - rows[:-2, 0])
    assert np.max(np.abs(rate + 0.8 * ud**2)) < 1e-4 * np.max(np.abs(rate))
    assert Ec[-1] == pytest.approx(1.4, abs=0.1)  # when the body falls
    assert np.max(np.abs(window(tr, "theta", 0, 2))) == pytest.approx(1.02, abs=0.01)
    assert np.max(np.abs(window(tr, "theta", 10, 12))) == pytest.approx(1.30, abs=0.01)
    assert damped.status == "fallen" and damped.t == pytest.approx(13.9, abs=0.05)
    # the answer: a saddle, a maximum in (theta, theta_dot), a minimum along J_phi; h g = 44.1 J at the upright
    assert cl_hessian_theta_dot(sc.gains.sigma) < 0
    p = kernel_params(ROBOT, sc.gains, sc.config)
    upright = energies(np.zeros(8), p)[1]
    assert upright == pytest.approx(h * g) and upright == pytest.approx(44.1, abs=0.05)
    rolling = np.zeros(8)
    rolling[6] = 0.5  # the wheels turning, the body upright at rest: J_phi = a varphi_dot
    assert energies(rolling, p)[1] == pytest.approx(h * g + 0.5 * ROBOT.a * 0.5**2)
    a, hr, sigma = ROBOT.a, ROBOT.h * ROBOT.r, sc.gains.sigma
    for theta, theta_dot in ((0.05, 0.0), (0.0, 0.05), (0.05, -0.05), (-0.02, 0.08)):  # near the upright, J_phi = 0
        rho = -(1.0 + hr * math.cos(theta) / a) / sigma  # eq. 15's rho
        near = np.zeros(8)
        near[4], near[7] = theta, theta_dot
        near[6] = (
            -(a * rho + hr * math.cos(theta)) * theta_dot / a
        )  # J_phi = a varphi_dot + (a rho + h r cos) theta_dot
        assert energies(near, p)[1] < upright


def check_sigma_stable_interval(lesson: Lesson, capsys: pytest.CaptureFixture[str]) -> None:
    sc = lesson.scenario
    assert (sc.gains.k_c, sc.gains.k_d, sc.gains.sigma, sc.initial.theta) == (10.0, 0.8, -0.2, 0.1)
    assert sc.config.controller == "balance"
    lo17, _ = sigma_interval_eq17(ROBOT)
    assert lo17 == pytest.approx(-3.568, abs=5e-4)
    interval = stable_sigma_interval(ROBOT, sc.gains)
    assert interval is not None and interval[0] == pytest.approx(-0.767, abs=5e-4) and interval[1] == 0.0
    ev = balance_eigenvalues(ROBOT, sc.gains)
    assert sorted(np.round(ev.real, 2)) == [-171.16, -1.21, -1.21] and sorted(np.round(ev.imag, 2)) == [-1.36, 0, 1.36]
    alt = lesson.show_me_scenario()
    sigma = alt.gains.sigma
    assert sigma == -1.0 and lo17 < sigma < 0 and not interval[0] < sigma < interval[1]
    ev = balance_eigenvalues(ROBOT, alt.gains)
    growing = ev[ev.real > 0]
    assert len(growing) == 2 and growing[0].real == pytest.approx(1.07, abs=0.005)
    assert abs(growing[0].imag) == pytest.approx(23.7, abs=0.05) and abs(growing[0].imag) / (2 * math.pi) == (
        pytest.approx(3.8, abs=0.05)
    )
    base, unstable = runs(lesson)
    assert base.status == "ok" and abs(base.state[4]) < 1e-6
    tr = unstable.trace()
    assert unstable.status == "diverged" and unstable.t == pytest.approx(1.02, abs=0.005)
    assert np.max(np.abs(tr["theta"])) == pytest.approx(0.89, abs=0.005)
    assert np.max(np.abs(tr["theta_dot"])) > 1000
    assert main(["stability"]) == 0
    out = capsys.readouterr().out
    assert "-3.568 < sigma < 0" in out and "-0.7668 < sigma < 0" in out


def check_right_half_plane_zero(lesson: Lesson) -> None:
    A0, B0 = linear_model(ROBOT)
    C = np.array([[0.0, 1.0, 0.0]])  # the wheel speed varphi_dot
    # the invariant zeros: finite generalized eigenvalues of the system matrix [[A, B], [C, 0]] against diag(I, 0)
    system = np.block([[A0, B0], [C, np.zeros((1, 1))]])
    ev = scipy.linalg.eigvals(system, np.diag([1.0, 1.0, 1.0, 0.0]))
    zeros = np.sort(ev[np.isfinite(ev)].real)
    closed = math.sqrt(ROBOT.h * ROBOT.g / (ROBOT.b + ROBOT.h * ROBOT.r))
    assert closed == pytest.approx(4.04, abs=0.005)
    assert zeros == pytest.approx([-closed, closed], rel=1e-9)  # one of them in the right half plane
    steady = -np.linalg.solve(closed_loop(ROBOT, cl_row(ROBOT, Gains())), B0[:, 0])  # per N m of extra torque
    assert steady[1] == pytest.approx(-0.074, abs=5e-4)  # the wheels end up turning backwards
    base, printed = runs(lesson)
    m = base.metrics()
    assert base.converged() and m.settling_time == pytest.approx(16.4, abs=0.05)
    assert m.peak_theta < 0.17
    assert lesson.show_me == ("posture_sign=printed",)
    tr = printed.trace()
    dist = np.hypot(tr["x"], tr["y"])
    assert printed.status == "diverged" and printed.t == pytest.approx(8.3, abs=0.05)
    assert dist[-1] == pytest.approx(21, abs=0.5) and dist[-1] > 10 * dist[0]
    assert printed.metrics().peak_theta == pytest.approx(1.18, abs=0.005)


def check_saturation(lesson: Lesson) -> None:
    assert lesson.scenario.config.u_max == 5.0 and lesson.scenario.config.saturation == "clip"
    clipped, aware = runs(lesson)
    mc, ma = clipped.metrics(), aware.metrics()
    assert clipped.status == "fallen" and clipped.t == pytest.approx(0.63, abs=0.005)
    assert mc.time_at_bound == pytest.approx(mc.t_end, abs=2e-3)  # at the bound for the whole run
    assert lesson.show_me_scenario().config.saturation == "aware"
    assert ma.peak_u1 <= 5.0 and ma.peak_u2 <= 5.0  # at every integration step
    assert ma.time_at_bound == pytest.approx(0.28, abs=0.005)
    assert ma.peak_theta == pytest.approx(0.15, abs=0.005)
    assert aware.converged() and ma.settling_time == pytest.approx(16.9, abs=0.05)


def _F_rises_along_the_kinematic_law(kappa: float) -> float:
    """The fraction of a grid of postures (|p| >= 0.2 m) at which dF/dt > 0 along the posture law's command."""
    p = kernel_params(ROBOT, Gains(kappa=kappa), SimConfig())
    rising = total = 0
    for psi in np.linspace(-3.0, 3.0, 25):
        for x in np.linspace(-5.0, 5.0, 21):
            for y in np.linspace(-5.0, 5.0, 21):
                if math.hypot(x, y) < 0.2:
                    continue
                xb1, xb2, _xb1d, _xb2d, g1, g2, _F = posture_terms(np.array([x, y, psi, 0, 0, 0, 0, 0.0]), p)
                total += 1
                rising += g1 * xb1 + g2 * xb2 > 0.0  # dF/dt = (dF/dP) B xi_bar
    return rising / total


def check_posture_law(lesson: Lesson) -> None:
    assert lesson.scenario.gains.kappa == 5.0 and lesson.scenario.config.u_max is None
    base, low = runs(lesson)
    for sim, kappa, one_percent in ((base, 5.0, 4.9), (low, 1.0, 7.4)):
        tr = sim.trace()
        F, t = tr["F"], tr["t"]
        assert sim.converged(), kappa
        assert t[np.argmax(0.01 * F[0] > F)] == pytest.approx(one_percent, abs=0.05), kappa
    tr = base.trace()
    F, t = tr["F"], tr["t"]
    assert F[0] == pytest.approx(222, abs=0.5) and F[-1] < 1e-9
    rise = F - np.minimum.accumulate(F)
    rising = t[1:][np.diff(F) > 0]
    assert np.max(rise) == pytest.approx(0.7, abs=0.02)
    assert rising.min() == pytest.approx(0.4, abs=0.015) and rising.max() == pytest.approx(0.53, abs=0.015)
    assert low.trace()["F"][0] > F[0]  # (psi^2 / kappa: F itself depends on kappa)
    assert lesson.show_me == ("kappa=1",)
    assert 0.2 < _F_rises_along_the_kinematic_law(1.0) < 0.3  # about a quarter of the postures
    assert _F_rises_along_the_kinematic_law(5.0) == 0.0


CHECKS: dict[str, Callable[..., None]] = {
    "01-energy-shaping": check_energy_shaping,
    "02-damping": check_damping,
    "03-sigma-stable-interval": check_sigma_stable_interval,
    "04-right-half-plane-zero": check_right_half_plane_zero,
    "05-saturation": check_saturation,
    "06-posture-law": check_posture_law,
}


def test_there_are_at_least_six_lessons_and_every_lesson_has_a_check():
    assert len(LESSONS) >= 6
    assert set(LESSONS) == set(CHECKS)


@pytest.mark.parametrize("slug", sorted(CHECKS))
def test_the_lesson_loads_and_what_it_says_holds(slug, capsys):
    lesson = LESSONS[slug]
    assert lesson.title and all(lesson.section(name) for name in SECTIONS)
    assert lesson.question.count("?") == 1
    assert lesson.show_me_scenario() != lesson.scenario  # the "show me" changes something
    check = CHECKS[slug]
    if check is check_sigma_stable_interval:
        check(lesson, capsys)
    else:
        check(lesson)


# ---- the loader refuses a malformed lesson with one line ----------------------------------------------
GOOD_MD = "# A title\n\n## Set-up\n\nx\n\n## What to watch\n\ny\n\n## Question\n\nWhy?\n"
GOOD_JSON = '{"scenario": "attitude", "watch": ["psi"], "show_me": {"label": "faster", "set": ["kappa=8"]}}'


def make(tmp_path: Path, md: str = GOOD_MD, js: str = GOOD_JSON, slug: str = "01-test") -> Path:
    d = tmp_path / slug
    d.mkdir()
    (d / "lesson.md").write_text(md, encoding="utf-8", errors="surrogatepass")
    (d / "lesson.json").write_text(js)
    return d


def test_a_well_formed_lesson_loads(tmp_path):
    lesson = load_lesson(make(tmp_path))
    assert (lesson.title, lesson.watch, lesson.show_me, lesson.question) == ("A title", ("psi",), ("kappa=8",), "Why?")
    assert isinstance(lesson.scenario, Scenario) and lesson.show_me_scenario().gains.kappa == 8.0


@pytest.mark.parametrize(
    ("md", "js", "needle"),
    [
        ("no title\n" + GOOD_MD, GOOD_JSON, "the first line is the title"),
        (GOOD_MD.replace("## Question\n\nWhy?\n", ""), GOOD_JSON, "missing the section '## Question'"),
        (GOOD_MD.replace("Why?", "Why? And how?"), GOOD_JSON, "exactly one question"),
        (GOOD_MD.replace("Why?", "Why."), GOOD_JSON, "exactly one question"),
        (GOOD_MD + "\x1b[2J", GOOD_JSON, "lesson.md: expected printable text"),
        (GOOD_MD, "[1]", "lesson.json: expected an object"),
        (GOOD_MD, "{", "lesson.json: not valid JSON"),
        (GOOD_MD, GOOD_JSON.replace('"watch"', '"wtach"'), "unknown key 'wtach'"),
        (GOOD_MD, GOOD_JSON.replace('"psi"', '"zeta"'), "watch is a non-empty list of trace columns"),
        (GOOD_MD, GOOD_JSON.replace('"attitude"', '"nowhere"'), "scenario: unknown scenario 'nowhere'"),
        (GOOD_MD, GOOD_JSON.replace('"attitude"', '"../x.json"'), "must be a file in the lesson's directory"),
        (GOOD_MD, GOOD_JSON.replace('"attitude"', '"missing.json"'), "missing.json' does not exist"),
        (GOOD_MD, GOOD_JSON.replace("kappa=8", "kappa=-8"), "01-test: show_me: kappa = -8.0 is not allowed"),
        (GOOD_MD, GOOD_JSON.replace("kappa=8", "zeta=8"), "01-test: show_me: unknown parameter 'zeta'"),
        (GOOD_MD, GOOD_JSON.replace('["kappa=8"]', "[]"), "show_me.set is a list of 1 to 20"),
        (GOOD_MD, GOOD_JSON.replace('"faster"', '""'), "show_me.label: expected a printable line"),
    ],
)
def test_a_malformed_lesson_is_refused_with_one_line_naming_the_file(tmp_path, md, js, needle):
    with pytest.raises(LessonError) as e:
        load_lesson(make(tmp_path, md, js))
    msg = str(e.value)
    assert needle in msg and msg.isprintable() and len(msg) < 600, msg


def test_a_lesson_directory_needs_a_numbered_name_and_both_files(tmp_path):
    with pytest.raises(LessonError, match="named NN-words"):
        load_lesson(make(tmp_path, slug="Lesson One"))
    d = make(tmp_path, slug="02-x")
    (d / "lesson.json").unlink()
    with pytest.raises(LessonError, match="02-x/lesson.json: missing"):
        load_lesson(d)
