"""The Lessons tab (smr_viz.app.lessons_tab) on stand-ins for viser: each lesson sets the robot up through the loop's
commands, its "show me" makes its change on the simulator (the run is the lesson's "show me" run, bit for bit), the
way back restores the start, and what to watch is pointed at."""

from __future__ import annotations

import asyncio
import re
from typing import Any

import numpy as np
import pytest
from app_fakes import Event, FakeGui, FakeScene

from smr_viz.app.app import Session
from smr_viz.app.lessons_tab import NO_LESSON, WATCH_MARK, LessonsTab, lesson_markdown, show_me_commands
from smr_viz.app.loop import Change, LoadScenario, Reset, SetSpeed
from smr_viz.app.plots import TITLES
from smr_viz.lessons import Lesson, load_lessons
from smr_viz.scenarios import load_scenario

LESSONS = load_lessons()
BY_SLUG = {lesson.slug: lesson for lesson in LESSONS}


def later(lesson: Lesson) -> str:
    """The text of the lesson's first section after the three every lesson has ("Show me", or "Answer")."""
    import smr_viz.lessons as core

    name = next(n for n in core._sections(lesson.text) if n not in core.SECTIONS)
    return lesson.section(name)


def session(lessons: list[Lesson] = LESSONS) -> Session:
    return Session(FakeScene(), FakeGui(), load_scenario("parallel-parking"), lambda t, b: None, lessons=lessons)


def click(handle: Any) -> None:
    """What viser does when a client clicks a button or changes an input: run its callbacks with that client."""
    for cb in handle.callbacks:
        out = cb(Event(handle, client_id=7))
        if asyncio.iscoroutine(out):
            asyncio.run(out)


def pick(tab: LessonsTab, lesson: Lesson) -> None:
    entry = next(k for k, v in tab.lessons.items() if v == lesson)
    tab.gui_lesson.value = entry  # what viser stores before the callback runs
    click(tab.gui_lesson)


def sim_settings(s: Session) -> tuple[Any, ...]:
    sim = s.loop.sim
    return sim.robot, sim.gains, sim.config, sim.initial, sim.goal


def settings(scn: Any) -> tuple[Any, ...]:
    return scn.robot, scn.gains, scn.config, scn.initial, scn.goal


def test_the_tab_offers_the_servers_lessons_by_title_and_refuses_anything_else() -> None:
    tab = session().lessons
    assert tab.gui_lesson.options == (NO_LESSON, *(f"{i}. {x.title}" for i, x in enumerate(LESSONS, 1)))
    assert len(tab.lessons) == len(LESSONS) >= 6
    check = dict(tab.checks())[tab.gui_lesson]
    assert check(tab.gui_lesson.options[3]) == tab.gui_lesson.options[3]
    for raw in ("../../etc/passwd", LESSONS[0].slug, "assets/lessons/01-energy-shaping", 3, None, ["x"]):
        with pytest.raises(ValueError, match="is not offered"):
            check(raw)
    assert tab.gui_show_me.kwargs.get("disabled") is True and tab.gui_back.kwargs.get("disabled") is True


@pytest.mark.parametrize("slug", sorted(BY_SLUG))
def test_a_lesson_sets_the_robot_up_and_show_me_makes_its_change_on_the_simulator(slug: str) -> None:
    lesson = BY_SLUG[slug]
    s = session()
    tab, loop = s.lessons, s.loop
    loop.run_ticks(3)
    pick(tab, lesson)
    loop.run_ticks(1)
    assert loop.scenario == lesson.scenario and sim_settings(s) == settings(lesson.scenario)
    assert s.panel.read_gains() == lesson.scenario.gains and s.panel.read_config() == lesson.scenario.config
    assert lesson.title in tab.gui_text.content and lesson.question in tab.gui_text.content
    assert later(lesson) not in tab.gui_text.content  # what the change does: not told before it is seen
    assert tab.gui_show_me.label == f"Show me: {lesson.show_me_label}" and tab.gui_show_me.disabled is False

    click(tab.gui_show_me)
    new = lesson.show_me_scenario()
    loop.post(SetSpeed(10.0))
    loop.run_ticks(6)
    assert sim_settings(s) != settings(lesson.scenario)  # the change is on the simulator ...
    assert sim_settings(s) == settings(new)  # ... and it is exactly the lesson's "show me"
    assert s.panel.read_gains() == new.gains and s.panel.read_config() == new.config  # the inputs show it
    assert s.panel.read_initial() == new.initial and s.panel.read_robot() == new.robot
    ref = new.simulator()  # the run the student sees is the one the lesson describes (tests/test_lessons.py)
    ref.step(round(loop.sim.t / ref.dt))
    assert loop.sim.t > 0.5 or loop.sim.stopped
    assert ref.t == loop.sim.t and np.array_equal(ref.state, loop.sim.state)
    assert later(lesson) in tab.gui_text.content

    click(tab.gui_back)
    loop.run_ticks(1)
    assert sim_settings(s) == settings(lesson.scenario) and loop.sim.t < 0.2  # one frame at 10x
    assert s.panel.read_gains() == lesson.scenario.gains and s.panel.read_config() == lesson.scenario.config


def test_show_me_posts_a_change_per_group_then_a_reset() -> None:
    damping, rhp = BY_SLUG["02-damping"], BY_SLUG["04-right-half-plane-zero"]
    assert show_me_commands(damping) == [Change("gains", (("k_d", 0.8),)), Reset()]
    assert show_me_commands(rhp) == [Change("config", (("posture_sign", "printed"),)), Reset()]
    posted: list[Any] = []
    s = session()
    tab, panel = s.lessons, s.panel
    tab._post = panel._post = posted.append  # what the tab and the panel post, instead of the loop
    pick(tab, damping)
    assert posted == [LoadScenario(damping.scenario)]
    posted.clear()
    click(tab.gui_show_me)
    assert posted == [LoadScenario(damping.scenario), *show_me_commands(damping)]  # on top of the lesson's start


def test_the_charts_of_the_watched_columns_are_marked_and_the_watch_line_has_their_values() -> None:
    s = session()
    tab, plots = s.lessons, s.panel.plots
    energy = BY_SLUG["01-energy-shaping"]  # watches theta, E_c, E, u1
    pick(tab, energy)
    assert plots.gui_theta.title == WATCH_MARK + TITLES["theta"]
    assert plots.gui_inputs.title == WATCH_MARK + TITLES["inputs"]
    assert plots.gui_lyapunov.title == WATCH_MARK + TITLES["lyapunov"]
    assert not getattr(plots.gui_xy, "title", "").startswith(WATCH_MARK)
    assert "=" not in tab.gui_watch.content  # no values before a frame with a trace
    s.loop.run_ticks(12)
    line = tab.gui_watch.content
    assert line.startswith("**Watch now:**")
    assert "Analysis tab, Lyapunov chart" in line and "Plots tab, pitch chart" in line
    assert "E = " in line and "its value is only here" in line  # E is on no chart: its value is in the line
    assert re.search(r"\u03b8 = -?[0-9.]+(e[-+][0-9]+)? rad", line) and re.search(
        r"u1 = -?[0-9.]+(e[-+][0-9]+)? N m", line
    )
    pick(tab, BY_SLUG["06-posture-law"])  # watches F, psi, x, y: the marks move
    assert plots.gui_theta.title == TITLES["theta"] and plots.gui_inputs.title == TITLES["inputs"]
    assert plots.gui_xy.title.startswith(WATCH_MARK) and plots.gui_lyapunov.title.startswith(WATCH_MARK)


def test_the_tab_says_so_when_the_robot_no_longer_runs_the_lessons_scenario() -> None:
    s = session()
    tab = s.lessons
    pick(tab, BY_SLUG["05-saturation"])
    s.loop.run_ticks(7)
    assert tab.gui_note.visible is False
    s.panel.load(load_scenario("attitude"))
    s.loop.run_ticks(7)
    assert tab.gui_note.visible is True and "attitude" in tab.gui_note.content


def test_the_lesson_text_reveals_what_the_change_does_only_after_show_me() -> None:
    for lesson in LESSONS:
        before, after = lesson_markdown(lesson, False), lesson_markdown(lesson, True)
        for name in ("Set-up", "What to watch", "Question"):
            assert lesson.section(name) in before and lesson.section(name) in after
        assert later(lesson) not in before and later(lesson) in after
        assert f"Show me: {lesson.show_me_label}" in before


def test_a_read_only_tab_has_no_inputs_and_follows_the_lesson_it_is_given() -> None:
    gui = FakeGui()
    tab = LessonsTab(gui, LESSONS, plots=None)
    assert tab.read_only and tab.checks() == []
    assert not [h for method, h in gui.handles if method in ("add_dropdown", "add_button", "add_slider")]
    lesson = BY_SLUG["03-sigma-stable-interval"]
    tab.follow(lesson, True)
    assert lesson.title in tab.gui_text.content and later(lesson) in tab.gui_text.content
    tab.follow(None, False)
    assert tab.gui_text.content.strip() == ""


def test_without_lessons_the_tab_says_so() -> None:
    s = session([])
    assert s.lessons.lessons == {}
    assert any("No lessons" in h.content for method, h in s.panel._gui.handles if method == "add_markdown")
