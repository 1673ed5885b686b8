"""The timeline and the mouse push in headless Chromium: scrubbing moves the robot in the browser and puts a cursor
in the charts, a branch continues from the scrubbed state (checked bit for bit against a simulator branched from the
same recording), a drag of the robot body on the canvas changes the pitch rate on the server, and the hotkeys work.

Same recipe as test_app_browser.py (Debian's chromium, cheap lighting, ``?fixedDpr=1``, every wait polls). What
the browser shows is read back from it: the robot's pose as three.js holds it (``window.__viserMutable``, viser's
own hook for end-to-end tests), the charts' data as uPlot holds them (``window.__viserTestpoints``).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import pytest
from helpers import wait_for
from test_app_browser import browser, row, set_number, start_app  # noqa: F401 (browser: a fixture)
from test_teaching_browser import _chart, canvas_shot, client_of, close_webgl_note, open_at

from smr_viz.app.camera import CameraPose, project
from smr_viz.app.loop import SetSpeed
from smr_viz.scenarios import load_scenario
from smr_viz.trace import Trace

pytestmark = [
    pytest.mark.browser,
    pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection:UserWarning"),
]

POSE_JS = """() => {
  const m = window.__viserMutable;
  const node = m && m.nodeRefFromName ? m.nodeRefFromName['/robot'] : null;
  return node ? [node.position.x, node.position.y, node.position.z] : null;
}"""


def client_pose(page: Any) -> list[float] | None:
    """Where the browser draws the robot (its root node's position in three.js)."""
    return page.evaluate(POSE_JS)


def row_at(rows: np.ndarray, t: float) -> np.ndarray:
    return rows[int(np.searchsorted(rows[:, 0], t + 1e-9, side="right")) - 1]


def test_scrubbing_moves_the_robot_and_a_branch_continues_from_the_scrubbed_state(browser: Any) -> None:  # noqa: F811
    app = start_app(scenario="switching")
    try:
        page, session = open_at(browser, app, 1600, 1000)
        loop = session.loop
        loop.post(SetSpeed(3.0))
        wait_for(lambda: loop.sim.t > 8.0, timeout=60, what="eight seconds of the run")
        live = wait_for(lambda: client_pose(page), what="the robot's pose in the browser")
        # Home on the slider: the start of the recording (the run pauses), then a time typed in its box
        row(page, "time [s]").get_by_role("slider").press("Home")
        wait_for(lambda: loop.frame().status == "replay", what="the replay")
        recorded = loop.sim.history.rows()
        start = recorded[0]
        wait_for(lambda: (lambda p: p is not None and abs(p[0] - start[1]) < 1e-3 and abs(p[1] - start[2]) < 1e-3)(
            client_pose(page)), what="the browser to draw the robot where it started")  # fmt: skip
        set_number(page, "time [s]", 2.0)
        frame = wait_for(lambda: (lambda f: f if f.t > 1.0 else None)(loop.frame()), what="the replay at 2 s")
        r2 = row_at(recorded, 2.0)
        assert frame.t == r2[0] and np.array_equal(frame.state, r2[1:9])
        assert math.hypot(live[0] - r2[1], live[1] - r2[2]) > 0.1  # it has somewhere to move to

        def at_recorded() -> bool:
            p = client_pose(page)
            return p is not None and abs(p[0] - r2[1]) < 1e-3 and abs(p[1] - r2[2]) < 1e-3

        wait_for(at_recorded, what="the browser to draw the robot where it was at t = 2 s")

        # a cursor in the pitch chart, at the instant shown
        def cursor() -> list[float] | None:
            data = _chart(page, "pitch")
            if not data or len(data) != 6:
                return None
            xs = [x for x, c in zip(data[0], data[-1], strict=True) if c is not None]
            return xs or None

        assert wait_for(cursor, what="the cursor in the pitch chart") == [r2[0], r2[0]]
        # a new damping, then branch from the instant shown
        set_number(page, "k_d (dissipation)", 2.0)
        wait_for(lambda: loop.sim.gains.k_d == 2.0, what="k_d = 2 in the simulator")
        page.get_by_role("button", name="Branch from here").click()
        wait_for(lambda: loop.frame().status == "running" and loop.sim.t > r2[0] + 1.5, what="the branch to run")
        assert loop.frame().timeline.ghost is not None
        # the same branch taken by a simulator of its own, from the recording the browser scrubbed
        scn = load_scenario("switching")
        sim = scn.simulator(record_every=10)
        sim.set_gains(scn.gains.replace(k_d=2.0))
        sim.branch(2.0, trace=Trace.adopt(np.array(recorded)))
        sim.run_until(r2[0] + 1.5)
        mine = sim.history.rows()
        theirs = loop.sim.history.rows()
        new = theirs[(theirs[:, 0] > r2[0]) & (theirs[:, 0] <= r2[0] + 1.5 + 1e-9)]
        want = mine[(mine[:, 0] > r2[0]) & (mine[:, 0] <= r2[0] + 1.5 + 1e-9)]
        assert len(new) >= 100 and new.tobytes() == want.tobytes()  # bit for bit
        # and the browser draws the branched robot moving on from there
        wait_for(lambda: not at_recorded(), what="the branched robot to move in the browser")
        old = row_at(recorded, float(loop.sim.t))
        assert not np.array_equal(old[1:9], loop.sim.state)  # another run than the old one
        page.close()
    finally:
        app.stop()


def _pixel(page: Any, client: Any, point: tuple[float, float, float]) -> tuple[float, float]:
    """Where ``point`` (world, m) is on the page, from the camera the browser reported."""
    cam = client.camera
    pose = CameraPose(tuple(float(v) for v in cam.position), tuple(float(v) for v in cam.look_at))  # type: ignore[arg-type]
    ((u, v),) = project([point], pose, float(cam.fov), float(cam.image_width) / float(cam.image_height))
    box = page.locator('canvas[data-engine^="three.js"]').bounding_box()
    return box["x"] + u * box["width"], box["y"] + v * box["height"]


def still_shot(page: Any) -> np.ndarray:
    """The 3D view once two pictures in a row are the same (the camera has settled)."""
    shots = [canvas_shot(page)]

    def still() -> bool:
        shots.append(canvas_shot(page))
        return bool(np.array_equal(shots[-1], shots[-2]))

    wait_for(still, what="a still view")
    return shots[-1]


def body_pixel(page: Any, session: Any) -> tuple[float, float]:
    """A point of the page where the robot's body is drawn: of the pixels that change when the body is hidden (the
    run paused), one in the middle of their upper part."""
    node = session.scene.body_handle
    shown = still_shot(page)
    node.visible = False
    try:
        wait_for(lambda: np.any(np.abs(canvas_shot(page) - shown) > 40), what="the view without the body")
        mask = np.max(np.abs(still_shot(page) - shown), axis=2) > 40
    finally:
        node.visible = True
    ys, xs = np.nonzero(mask)
    top = ys <= ys.min() + 0.3 * (ys.max() - ys.min())  # the upper part: above the wheels, which hide the rest
    my, mx = ys.min() + 0.15 * (ys.max() - ys.min()), np.median(xs[top])
    k = int(np.argmin((ys - my) ** 2 + (xs - mx) ** 2))
    box = page.locator('canvas[data-engine^="three.js"]').bounding_box()
    return box["x"] + float(xs[k]), box["y"] + float(ys[k])


def test_a_drag_of_the_robot_body_pushes_it_and_the_hotkeys_work(browser: Any) -> None:  # noqa: F811
    app = start_app(scenario="parallel-parking")
    try:
        page, session = open_at(browser, app, 1280, 820)
        loop = session.loop
        wait_for(lambda: loop.sim.t > 1.0, what="the run to start")
        close_webgl_note(page)
        page.get_by_role("button", name="Pause").click()
        wait_for(lambda: loop.frame().paused, what="the loop to pause")
        client = client_of(app, session)

        def camera_still() -> bool:  # the follow camera may be reframing when the run pauses: let it end
            before = (tuple(client.camera.position), tuple(client.camera.look_at))
            time.sleep(0.5)
            return (tuple(client.camera.position), tuple(client.camera.look_at)) == before

        wait_for(camera_still, timeout=30, what="the camera to hold still")
        x = loop.sim.state
        robot = loop.sim.robot
        # the body's middle, half way up (the body leans by theta about the axle)
        h = robot.r + robot.ell * math.cos(float(x[4]))
        ahead = robot.ell * math.sin(float(x[4]))
        c, s = math.cos(float(x[2])), math.sin(float(x[2]))
        grab = (float(x[0]) + c * ahead, float(x[1]) + s * ahead, h)
        wait_for(lambda: client_pose(page) is not None and abs(client_pose(page)[0] - x[0]) < 1e-3, what="the pose")
        # where the body is drawn, and the direction of the heading on the screen (from the reported camera)
        wait_for(lambda: session.scene.body_handle.visible, what="the body shown")
        px, py = body_pixel(page, session)
        wait_for(lambda: client_pose(page) is not None, what="the body shown again")
        (ax, ay), (bx, by) = (
            _pixel(page, client, grab),
            _pixel(page, client, (grab[0] + 0.25 * c, grab[1] + 0.25 * s, h)),
        )
        tx, ty = px + (bx - ax), py + (by - ay)
        before = float(loop.sim.state[7])
        print(f"\ndrag from ({px:.0f}, {py:.0f}) to ({tx:.0f}, {ty:.0f})")
        page.mouse.move(px, py)
        page.mouse.down()
        for k in range(1, 13):
            page.mouse.move(px + (tx - px) * k / 12, py + (ty - py) * k / 12)
            page.wait_for_timeout(30)
        wait_for(lambda: session.push.arrow.visible, what="the push arrow while dragging")
        page.mouse.up()
        wait_for(lambda: session.push.pushes, what="the push at the release")
        push = session.push.pushes[-1]
        wait_for(lambda: float(loop.sim.state[7]) != before, what="theta_dot to change on the server")
        assert float(loop.sim.state[7]) == before + push and push > 0.5  # forwards, by the drag's push
        assert not session.push.arrow.visible
        print(f"\nthe drag pushed theta_dot by {push:+.3f} rad/s")
        # the keys: P pushes by the push size, S steps, K resumes and pauses
        page.locator("body").click(position={"x": 5, "y": 5})
        theta_dot = float(loop.sim.state[7])
        page.keyboard.press("p")
        wait_for(lambda: float(loop.sim.state[7]) == theta_dot + 1.0, what="P to push by 1 rad/s")
        t = loop.sim.t
        page.keyboard.press("s")
        wait_for(lambda: loop.sim.t == pytest.approx(t + 0.01), what="S to step 10 ms")
        page.keyboard.press("k")
        wait_for(lambda: not loop.frame().paused and loop.sim.t > t + 0.2, what="K to resume")
        page.keyboard.press("k")
        wait_for(lambda: loop.frame().paused, what="K to pause")
        # typing in a number box is not a hotkey
        box = row(page, "push [rad/s]").locator("input.mantine-NumberInput-input")
        held = float(loop.sim.state[7])
        box.click()
        box.press("k")
        box.press("p")
        frames = session.count
        wait_for(lambda: session.count > frames + 30, what="30 more frames")
        assert loop.frame().paused and float(loop.sim.state[7]) == held
        page.close()
    finally:
        app.stop()
