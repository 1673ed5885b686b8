"""The camera (smr_viz.app.camera): the pinhole geometry, and a director that keeps the robot in view."""

from __future__ import annotations

import collections
import math
from typing import Any

import numpy as np
import pytest

from smr_viz.app.camera import (
    CAMERA_MODES,
    CameraDirector,
    CameraPose,
    clear_region,
    direction,
    fit,
    goal_points,
    project,
    robot_points,
)
from smr_viz.app.loop import Change, Frame, SimLoop
from smr_viz.params import RobotParams
from smr_viz.scenarios import bundled_scenarios, load_scenario

FOV = math.radians(50.0)
ROBOT = RobotParams()


class FakeCamera:
    """What a browser reports of its camera: the pose the server last sent (the orbit controls apply it at
    once) and the canvas size."""

    def __init__(self, width: int, height: int) -> None:
        self.fov = FOV
        self.image_width, self.image_height = width, height
        self.position = (3.0, -6.0, 3.0)
        self.look_at = (0.0, 0.0, 0.0)


class FakeClient:
    def __init__(self, client_id: int = 1, width: int = 1000, height: int = 700) -> None:
        self.client_id = client_id
        self.camera = FakeCamera(width, height)
        self.sent: list[CameraPose] = []


def director_for(clients: list[FakeClient], **kw: Any) -> CameraDirector:
    """A director for fake clients whose cameras follow what it sends, as a browser's do."""
    from smr_viz.app.camera import _ClientCamera

    d = CameraDirector(lambda: clients, ROBOT, **kw)
    for c in clients:

        def send(pose: CameraPose, c: FakeClient = c) -> None:
            c.sent.append(pose)
            c.camera.position, c.camera.look_at = pose.position, pose.look_at

        d.cameras[c.client_id] = _ClientCamera(send)
    return d


# ---- geometry -------------------------------------------------------------------------------------------
def test_a_point_at_the_look_at_point_is_in_the_middle_and_one_behind_the_camera_is_not_in_the_picture() -> None:
    pose = CameraPose((0.0, -5.0, 2.0), (0.0, 0.0, 0.0))
    (u, v), (ub, vb) = project([(0.0, 0.0, 0.0), (0.0, -10.0, 4.0)], pose, FOV, 1.5)
    assert (u, v) == pytest.approx((0.5, 0.5), abs=1e-12)
    assert math.isnan(ub) and math.isnan(vb)
    # +x is to the right of the picture for a camera on the -y side, +z is up
    (ux, _), (_, vz) = project([(1.0, 0.0, 0.0), (0.0, 0.0, 1.0)], pose, FOV, 1.5)
    assert ux > 0.5 and vz < 0.5


@pytest.mark.parametrize("aspect", [0.47, 1.0, 1.6, 2.2])
@pytest.mark.parametrize("region", [(0.0, 1.0, 0.0, 1.0), (0.04, 0.96, 0.05, 0.42), (0.3, 0.9, 0.1, 0.7)])
def test_a_fit_shows_every_point_inside_its_region_and_fills_it(aspect: float, region: tuple) -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        pts = [tuple(v) for v in rng.normal(size=(6, 3)) * rng.uniform(0.2, 8.0) + rng.normal(size=3) * 5]
        back = direction(rng.uniform(-math.pi, math.pi), rng.uniform(0.1, 1.4))
        pose = fit(pts, back, FOV, aspect, region, margin=0.1, min_distance=0.0)
        uv = project(pts, pose, FOV, aspect)
        u0, u1, v0, v1 = region
        for u, v in uv:
            assert u0 <= u <= u1 and v0 <= v <= v1, (u, v, region)
        assert pose.back == pytest.approx(back, abs=1e-9)
        # not absurdly far: the points span a fair part of the region in one direction at least
        us, vs = [u for u, _ in uv], [v for _, v in uv]
        assert max((max(us) - min(us)) / (u1 - u0), (max(vs) - min(vs)) / (v1 - v0)) > 0.25


def test_the_clear_region_of_a_phone_is_the_top_of_the_canvas() -> None:
    assert clear_region(420, 900)[3] < 0.5
    assert clear_region(1200, 720)[3] > 0.9


# ---- the director ---------------------------------------------------------------------------------------
def _run(name: str, client: FakeClient, mode: str = "follow", seconds: float | None = None, change=None):
    """Run a scenario's loop headless, the director steering the fake client's camera every frame (wall time =
    frame time); yields (frame, director) per frame."""
    scn = load_scenario(name)
    loop = SimLoop(scn)
    director = director_for([client], mode=mode)
    n = round((seconds or scn.config.duration) * 60)
    for i in range(n):
        if change is not None and i == change[0]:
            loop.post(change[1])
        frame = loop.run_ticks(1)
        director.update(frame, now=i / 60.0)
        yield frame, director


def _last(frames):
    """The last (frame, director) of a run."""
    return collections.deque(frames, maxlen=1)[0]


def _robot_in(frame: Frame, client: FakeClient, region: tuple[float, float, float, float]) -> bool:
    x, y, psi = (float(v) for v in frame.state[:3])
    cam = client.camera
    pose = CameraPose(tuple(cam.position), tuple(cam.look_at))
    uv = project(robot_points(x, y, psi, frame.robot), pose, FOV, cam.image_width / cam.image_height)
    u0, u1, v0, v1 = region
    return all(u0 <= u <= u1 and v0 <= v <= v1 for u, v in uv)


@pytest.mark.parametrize("size", [(1000, 700), (420, 900)])
@pytest.mark.parametrize("name", bundled_scenarios())
def test_follow_keeps_the_robot_and_its_goal_in_view_through_every_bundled_scenario(name: str, size) -> None:
    client = FakeClient(width=size[0], height=size[1])
    region = clear_region(*size)
    out = 0
    frames = moving = 0
    for frame, director in _run(name, client):
        frames += 1
        if director.moving():
            moving += 1
            continue  # within a transition the robot may briefly sit in the margin
        assert _robot_in(frame, client, (0.0, 1.0, 0.0, 1.0)), (name, frame.t)  # always in the picture
        out += not _robot_in(frame, client, region)
        g = frame.goal
        cam = client.camera
        uv = project(goal_points(g.x, g.y, frame.robot), CameraPose(cam.position, cam.look_at), FOV, size[0] / size[1])
        assert all(0 <= u <= 1 and 0 <= v <= 1 for u, v in uv), (name, frame.t)
    assert out <= 0.01 * frames, (name, out, frames)  # and inside the clear region
    # it moved the camera, but mostly held it still: a steady picture
    assert client.sent and moving < 0.5 * frames, (name, moving, frames)


def test_follow_reframes_after_a_goal_change_and_the_robot_gets_there_in_view() -> None:
    client = FakeClient()
    region = clear_region(1000, 700)
    change = (120, Change("goal", (("psi", 1.57), ("x", 6.0), ("y", 4.0))))
    frames = list(_run("parallel-parking", client, seconds=30.0, change=change))
    sent_before = sum(1 for _ in client.sent)
    last = frames[-1][0]
    assert last.goal.x == 6.0
    assert _robot_in(last, client, region)
    g = last.goal
    uv = project(
        goal_points(g.x, g.y, ROBOT), CameraPose(client.camera.position, client.camera.look_at), FOV, 1000 / 700
    )
    assert all(0 <= u <= 1 and 0 <= v <= 1 for u, v in uv)
    assert sent_before > 0


def test_the_side_view_looks_along_the_axle_and_the_top_view_down() -> None:
    client = FakeClient()
    frame, _ = _last(_run("switching", client, mode="side", seconds=3.0))
    psi = float(frame.state[2])
    back = CameraPose(client.camera.position, client.camera.look_at).back
    # from the robot's right (-y of the body), nearly level
    assert back[0] == pytest.approx(math.sin(psi), abs=0.05) and back[1] == pytest.approx(-math.cos(psi), abs=0.05)
    assert 0 < back[2] < 0.2
    assert _robot_in(frame, client, (0.0, 1.0, 0.0, 1.0))
    client = FakeClient()
    frame, _ = _last(_run("switching", client, mode="top", seconds=6.0))
    assert CameraPose(client.camera.position, client.camera.look_at).back[2] > 0.99
    assert _robot_in(frame, client, clear_region(1000, 700))


def test_free_mode_sends_nothing_and_a_mode_change_reframes() -> None:
    client = FakeClient()
    frame, director = _last(_run("switching", client, mode="free", seconds=2.0))
    assert client.sent == []
    director.set_mode("follow")
    director.update(frame, now=3.0)
    assert client.sent and director.moving()
    with pytest.raises(ValueError, match="not offered"):
        director.set_mode("orbit")
    assert set(CAMERA_MODES) == {"follow", "top", "side", "free"}


def test_a_user_who_orbits_keeps_their_viewing_direction_in_follow() -> None:
    client = FakeClient()
    loop = SimLoop(load_scenario("switching"))
    director = director_for([client])
    for i in range(120):
        director.update(loop.run_ticks(1), now=i / 60.0)
    assert not director.moving()
    # the user orbits to look from +x (the browser reports its new camera)
    look = client.camera.look_at
    client.camera.position = (look[0] + 8.0, look[1], look[2] + 4.0)
    for i in range(120, 1200):
        director.update(loop.run_ticks(1), now=i / 60.0)
    back = CameraPose(client.camera.position, client.camera.look_at).back
    assert back[0] > 0.8  # still from +x, although the robot was reframed since
    assert len(client.sent) > 0
