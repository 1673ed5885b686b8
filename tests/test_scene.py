"""The 3D scene of one robot (smr_viz.app.scene) on a stand-in for viser's scene API."""

from __future__ import annotations

import numpy as np
import pytest
from app_fakes import FakeScene

from smr_viz.app.frames import (
    quat_yaw,
)
from smr_viz.app.loop import (
    Reset,
    SetPaused,
    SetRobot,
    SimLoop,
)
from smr_viz.scenarios import load_scenario


def test_the_scene_poses_the_robot_and_rebuilds_it_for_new_parameters() -> None:
    scn = load_scenario("parallel-parking")
    fake = FakeScene()
    from smr_viz.app.scene import RobotScene

    scene = RobotScene(fake, scn.robot)
    goal = scene.goal_handle
    loop = SimLoop(scn, render=scene.update)
    frame = loop.run_ticks(90)
    robot_node = fake.nodes["/robot"]
    assert robot_node.position[:2] == pytest.approx(tuple(frame.state[:2]))  # type: ignore[attr-defined]
    assert robot_node.wxyz == pytest.approx(tuple(quat_yaw(frame.state[2])))  # type: ignore[attr-defined]
    markers = fake.nodes["/markers"]
    shown = markers.batched_scales > 0  # type: ignore[attr-defined]
    assert shown.sum() >= 1  # a robot-like marker after the first second
    np.testing.assert_allclose(markers.batched_positions[shown][0, :2], scn.initial.to_array()[:2], atol=1e-6)  # type: ignore[attr-defined]
    loop.post(Reset())
    loop.post(SetPaused(True))
    loop.run_ticks(12)
    assert not (markers.batched_scales > 0).any()  # type: ignore[attr-defined]  # the old run's markers go with it
    loop.post(SetPaused(False))
    loop.post(SetRobot(scn.robot.replace(r=0.3, ell=0.4)))
    loop.post(Reset())
    loop.run_ticks(2)
    assert robot_node.removed and fake.nodes["/robot"] is not robot_node  # rebuilt at the new size
    assert fake.nodes["/robot"].position[2] == pytest.approx(0.3)  # type: ignore[attr-defined]
    assert scene.goal_handle is goal and not goal.removed  # the gizmo (and its drag callback) survives
