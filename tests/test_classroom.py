"""Lecturer mode (smr_viz.app.classroom) on a real server with raw websocket clients: the sign-in redirect and its
cookie, the lecturer's tab steers the one robot, a student's tab shows it read-only, and whatever a student sends
(a value for its read-only inputs, the lecturer's inputs, a drag of the goal, a forged cookie) is refused and put back.
"""

from __future__ import annotations

import http.client
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from helpers import free_port, wait_for
from rawclient import RawClient

from smr_viz.app.app import App
from smr_viz.app.classroom import COOKIE_PREFIX, LecturerKey, Seat, new_token
from smr_viz.lessons import load_lessons

# a frame being drawn while a tab closes queues a last update (a camera pose) to the gone client; viser drops it
pytestmark = pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection:UserWarning")

TOKEN = "lecturer-token-for-the-tests-0123456789"
SIGMA = "sigma (CL constant)"


@pytest.fixture(scope="module")
def app() -> Iterator[App]:
    a = App("127.0.0.1", free_port(), "parallel-parking", cheap_lighting=True, lecturer=TOKEN)
    a.start()
    yield a
    a.stop()


def get(app: App, path: str, cookie: str | None = None) -> http.client.HTTPResponse:
    conn = http.client.HTTPConnection("127.0.0.1", app.port, timeout=10)
    conn.request("GET", path, headers={"Cookie": cookie} if cookie else {})
    response = conn.getresponse()
    response.read()
    conn.close()
    return response


def sign_in_cookie(app: App) -> str:
    """The cookie the sign-in address sets, as a browser would send it back."""
    response = get(app, f"/?lecturer={TOKEN}")
    assert response.status == 303
    return response.getheader("Set-Cookie", "").split(";", 1)[0]


def join(app: App, cookie: str | None = None) -> tuple[RawClient, Any]:
    """A raw client of the class and its view (a Desk or a Seat)."""
    room = app.classroom
    assert room is not None
    before = set(room.desks) | set(room.seats)
    client = RawClient(app.port, cookie=cookie)
    (cid,) = wait_for(lambda: (set(room.desks) | set(room.seats)) - before, what="the client's view")
    client.uuid(SIGMA)
    return client, room.desks.get(cid) or room.seats[cid]


def uuid_of(handle: Any) -> str:
    return handle._impl.uuid


def refusals(client: RawClient, since: int) -> list[dict[str, Any]]:
    return [note for note in client.notes_since(since) if note["title"] == "Value not accepted"]


def test_the_sign_in_address_sets_the_cookie_and_hides_the_token() -> None:
    key = LecturerKey(TOKEN)
    assert key.cookie.startswith(COOKIE_PREFIX) and TOKEN not in key.cookie
    assert LecturerKey(new_token()).cookie != key.cookie  # two servers on one host keep their cookies apart
    for bad in ("short", "x" * 200, "with space and more than 16", "../../../etc/passwd--", ""):
        with pytest.raises(ValueError, match="lecturer token"):
            LecturerKey(bad)


def test_sign_in_redirects_with_the_cookie_and_a_wrong_token_without(app: App) -> None:
    ok = get(app, f"/?lecturer={TOKEN}")
    assert ok.status == 303 and ok.getheader("Location") == "./"
    cookie = ok.getheader("Set-Cookie", "")
    assert cookie.startswith(f"{LecturerKey(TOKEN).cookie}={TOKEN};")
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
    wrong = get(app, "/?lecturer=not-the-token-but-long-enough")
    assert wrong.status == 303 and wrong.getheader("Set-Cookie") is None  # the wrong token leaves the address bar too
    page = get(app, "/")
    assert page.status == 200 and page.getheader("Set-Cookie") is None


def test_the_lecturer_steers_and_a_students_tab_shows_the_robot_read_only(app: App) -> None:
    room = app.classroom
    assert room is not None
    lecturer, desk = join(app, sign_in_cookie(app))
    student, seat = join(app)
    with lecturer, student:
        assert isinstance(seat, Seat) and room.steers(desk.client.client_id) and not room.steers(seat.client.client_id)
        # the student's tab has no controls: none of the panel's labels but the read-only gains
        for label in (
            "Pause",
            "Reset",
            "Push",
            "scenario",
            "lesson",
            "Show me",
            "goal x [m]",
            "theta0 [rad]",
            "m_b (body mass) [kg]",
        ):
            assert label not in student.labels.values(), label
            assert label in lecturer.labels.values() or label == "Show me", label
        sigma_seat = seat.gains.gui["sigma"]
        assert sigma_seat.disabled is True
        # the lecturer changes sigma: the robot takes it, the student's tab shows it
        lecturer.set_value(uuid_of(desk.panel.gains.gui["sigma"]), -0.5)
        wait_for(lambda: room.loop.sim.gains.sigma == -0.5, what="sigma = -0.5 on the class's robot")
        wait_for(lambda: student.shown(uuid_of(sigma_seat)) == -0.5, what="the student's tab to show it")
        wait_for(lambda: "t = " in student.status(), what="the student's status line")


def test_whatever_a_student_sends_is_refused_and_put_back(app: App) -> None:
    room = app.classroom
    assert room is not None
    lecturer, desk = join(app, sign_in_cookie(app))
    student, seat = join(app)
    forged, forged_seat = join(app, f"{LecturerKey(TOKEN).cookie}=a-guessed-token-of-the-right-length")
    with lecturer, student, forged:
        assert isinstance(forged_seat, Seat) and not room.steers(forged_seat.client.client_id)
        gains, epoch = room.loop.sim.gains, room.loop.frame().epoch
        sigma_seat = uuid_of(seat.gains.gui["sigma"])
        # a value for the student's own read-only input: refused, the tab told the value in force
        for raw in (-0.4, -1.0, 0.0, "x", None, float("nan")):
            n = len(student.notifications)
            student.set_value(sigma_seat, raw)
            wait_for(lambda n=n: refusals(student, n), what=f"the refusal of {raw!r}")
            wait_for(lambda: student.shown(sigma_seat) == gains.sigma, what="the value in force put back")
        # the lecturer's inputs do not exist for a student's connection: nothing reaches them
        for handle in (desk.panel.gains.gui["sigma"], desk.panel.gui_pause, desk.lessons.gui_lesson):
            student.set_value(uuid_of(handle), -0.4 if handle is desk.panel.gains.gui["sigma"] else True)
            forged.set_value(uuid_of(handle), -0.4 if handle is desk.panel.gains.gui["sigma"] else True)
        # a drag of the goal gizmo (shared by every tab): refused, the gizmo put back on the goal in force
        goal = room.loop.sim.goal
        name = room.scene.goal_handle.name
        wait_for(lambda: name in student.owners, what="the gizmo's owner scope")
        owner = student.owners[name]  # (the server's scope)
        n = len(student.notifications)
        student.send(
            {"type": "TransformControlsUpdateMessage", "name": name, "owner": owner, "position": [3.0, -2.0, 0.0],
             "wxyz": [1.0, 0.0, 0.0, 0.0]}
        )  # fmt: skip
        (note,) = wait_for(lambda: refusals(student, n), what="the gizmo's refusal")
        assert "only the lecturer" in note["body"]
        handle = room.scene.goal_handle
        wait_for(lambda: np.allclose(np.asarray(handle.position, dtype=float), [goal.x, goal.y, 0.0]), what="the gizmo")
        # a round trip through the lecturer: everything before it has been handled
        lecturer.set_value(uuid_of(desk.panel.gains.gui["k_c"]), 7.0)
        wait_for(lambda: room.loop.sim.gains.k_c == 7.0, what="the lecturer's change")
        assert room.loop.sim.gains == gains.replace(k_c=7.0) and room.loop.sim.goal == goal
        assert room.loop.frame().epoch == epoch  # nor reset
        # the lecturer's drag is taken
        lecturer.send(
            {"type": "TransformControlsUpdateMessage", "name": name, "owner": owner, "position": [2.0, -1.0, 0.0],
             "wxyz": [1.0, 0.0, 0.0, 0.0]}
        )  # fmt: skip
        wait_for(lambda: (room.loop.sim.goal.x, room.loop.sim.goal.y) == (2.0, -1.0), what="the lecturer's drag")


def test_the_lecturers_lesson_shows_in_every_students_tab(app: App) -> None:
    room = app.classroom
    assert room is not None
    lesson = load_lessons()[1]
    lecturer, desk = join(app, sign_in_cookie(app))
    student, seat = join(app)
    with lecturer, student:
        entry = next(k for k, v in desk.lessons.lessons.items() if v == lesson)
        lecturer.set_value(uuid_of(desk.lessons.gui_lesson), entry)
        wait_for(lambda: room.loop.scenario == lesson.scenario, what="the lesson's scenario on the class's robot")
        text = uuid_of(seat.lessons.gui_text)
        wait_for(lambda: lesson.title in student.contents.get(text, ""), what="the lesson in the student's tab")
        assert lesson.section("Answer") not in student.contents[text]
        n = len(lecturer.notifications)
        lecturer.send(
            {"type": "GuiUpdateMessage", "uuid": uuid_of(desk.lessons.gui_show_me), "updates": {"value": True}}
        )
        wait_for(lambda: room.loop.sim.gains == lesson.show_me_scenario().gains, what="the show me on the robot")
        wait_for(lambda: lesson.section("Answer") in student.contents.get(text, ""), what="the student's tab to follow")
        assert not refusals(lecturer, n)
        # a lesson name the server does not offer is refused
        lecturer.set_value(uuid_of(desk.lessons.gui_lesson), "../../../etc/passwd")
        wait_for(lambda: refusals(lecturer, n), what="the refusal of a lesson not offered")
        assert room.loop.scenario == lesson.scenario


def test_server_py_refuses_lecturer_mode_with_workers(capsys: pytest.CaptureFixture[str]) -> None:
    from helpers import load_server_module

    server = load_server_module()
    with pytest.raises(SystemExit) as e:
        server.parse_args(["--lecturer", "--workers", "2"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--lecturer" in err and "--workers" in err
    args = server.parse_args(["--lecturer"])
    assert args.lecturer and args.workers == 1


def test_a_tab_that_joins_later_gets_what_the_charts_were_sent_before() -> None:
    from smr_viz.app.classroom import _CatchUp
    from smr_viz.app.frames import ViewData

    keep = _CatchUp()
    a, b = np.zeros(3), np.ones(3)
    first = ViewData(charts={"theta": (a,), "inputs": (a,)}, axes={"theta": ("t0",)}, xy_ranges=((0, 1), (0, 1)))
    assert keep.add(first) == first
    later = ViewData(charts={"theta": (b,)}, readouts={"theta": "now"})  # the axes and the inputs did not change
    caught = keep.add(later)
    assert caught.charts == {"theta": (b,), "inputs": (a,)} and caught.axes == {"theta": ("t0",)}
    assert caught.xy_ranges == ((0, 1), (0, 1)) and caught.readouts == {"theta": "now"}
