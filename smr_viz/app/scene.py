"""The 3D scene of one robot: meshes built with trimesh, poses from the live state.

Scene nodes are created once; per frame only their poses change, grouped in one
atomic update. The hierarchy follows the kinematics, so one parent pose moves the
whole robot::

    /robot            position (x, y, r), yaw psi about the vertical
    /robot/body       pitch theta about the axle (CoM at ell above the axle)
    /robot/wheel_1    the right wheel (at -l/2 along the axle), rolling angle phi1
    /robot/wheel_2    the left wheel (at +l/2), rolling angle phi2

with phi1,2 = varphi +- (l / (2 r)) psi (Lemma 1, eq. 2: varphi_dot = (phi1_dot +
phi2_dot) / 2, psi_dot = (r / l)(phi1_dot - phi2_dot)), so turning on the spot shows
the wheels counter-rotating. Sign of theta: R_b = R_z(psi) R_y(theta) and the CoM is
at p_w + ell R_b e3 (docs/paper-notes.md item 1), so theta > 0 tilts the body forwards.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import trimesh
from trimesh.visual import TextureVisuals
from trimesh.visual.material import PBRMaterial

from ..params import RobotParams
from .frames import MAX_MARKERS, TRAIL_SEGMENTS, ViewData, quat_yaw, wheel_angles
from .loop import Frame
from .senders import pose_sender, prop_sender

__all__ = ["RobotScene", "robot_meshes", "marker_mesh", "setup_world"]

POSE_EPS = 1e-4  # m: smaller moves of the robot are not sent (invisible at any sensible zoom)
ANGLE_EPS = 1e-3  # rad: likewise for the yaw, the pitch and the wheels' rolling angles
MARKER_COLOR = (70, 90, 170)
TIRE = (45, 45, 48, 255)
SPOKE = (245, 165, 35, 255)
BODY = (70, 130, 200, 255)
FRONT = (60, 185, 90, 255)
COM = (20, 20, 20, 255)
GOAL = (40, 170, 80)


def _yaw_wxyz(psi: float) -> tuple[float, float, float, float]:
    """quat_yaw(psi) as a tuple of floats (the per-frame path: no array)."""
    return (math.cos(0.5 * psi), 0.0, 0.0, math.sin(0.5 * psi))


def _pitch_wxyz(a: float) -> tuple[float, float, float, float]:
    """quat_pitch(a) as a tuple of floats."""
    return (math.cos(0.5 * a), 0.0, math.sin(0.5 * a), 0.0)


# ---- meshes ------------------------------------------------------------------------------------
def _colored(mesh: trimesh.Trimesh, rgba: tuple[int, int, int, int]) -> trimesh.Trimesh:
    """Give a mesh one colour as a non-metallic PBR material (glTF defaults to metallic = 1, which renders black
    without an environment map)."""
    material = PBRMaterial(baseColorFactor=rgba, metallicFactor=0.0, roughnessFactor=0.65)
    mesh.visual = TextureVisuals(material=material)
    return mesh


def _concat(parts: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    mesh = trimesh.util.concatenate(parts)
    assert isinstance(mesh, trimesh.Trimesh)
    return mesh


def _merge(parts: list[trimesh.Trimesh], rgba: tuple[int, int, int, int]) -> trimesh.Trimesh:
    return _colored(_concat(parts), rgba)


def _y_axis(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Turn a mesh built along +z so that its axis lies along +y (the axle)."""
    mesh.apply_transform(trimesh.transformations.rotation_matrix(-math.pi / 2, [1, 0, 0]))
    return mesh


def _dims(robot: RobotParams) -> dict[str, float]:
    r, l, ell = robot.r, robot.l, robot.ell
    wheel_w = min(0.3 * l, 0.35 * r, 0.08)
    body_w = max(l - wheel_w - 0.02 * l, 0.3 * l)
    return {
        "wheel_w": wheel_w,
        "body_w": body_w,
        "body_d": max(0.45 * r, 0.25 * body_w),
        "body_h": 2.0 * ell,
        "axle_r": 0.06 * r,
    }


def wheel_mesh(robot: RobotParams) -> dict[str, trimesh.Trimesh]:
    """A wheel of radius r centred at the origin, axis +y: the tyre, and a hub with five spokes."""
    r = robot.r
    w = _dims(robot)["wheel_w"]
    tyre = _colored(_y_axis(trimesh.creation.annulus(r_min=0.78 * r, r_max=r, height=w, sections=48)), TIRE)
    spokes = [_y_axis(trimesh.creation.cylinder(radius=0.16 * r, height=1.1 * w, sections=24))]
    for k in range(5):
        spoke = trimesh.creation.box(extents=(0.8 * r, 0.7 * w, 0.09 * r))
        spoke.apply_translation((0.4 * r, 0.0, 0.0))
        spoke.apply_transform(trimesh.transformations.rotation_matrix(2 * math.pi * k / 5, [0, 1, 0]))
        spokes.append(spoke)
    return {"tyre": tyre, "spokes": _merge(spokes, SPOKE)}


def body_mesh(robot: RobotParams, color: tuple[int, int, int, int] = BODY) -> dict[str, trimesh.Trimesh]:
    """The body in its own frame (origin on the axle): a box whose centre, the CoM, is ell above the axle.

    A green panel marks the front (+x, the driving direction) and a black disc the CoM.
    """
    d = _dims(robot)
    ell = robot.ell
    box = _colored(trimesh.creation.box(extents=(d["body_d"], d["body_w"], d["body_h"])), color)
    box.apply_translation((0.0, 0.0, ell))
    front = _colored(
        trimesh.creation.box(extents=(0.02 * d["body_d"] + 0.004, 0.8 * d["body_w"], 0.5 * d["body_h"])), FRONT
    )
    front.apply_translation((0.5 * d["body_d"], 0.0, 1.25 * ell))
    com = _colored(
        _y_axis(trimesh.creation.cylinder(radius=0.3 * d["body_d"], height=d["body_w"] * 1.04, sections=24)), COM
    )
    com.apply_translation((0.0, 0.0, ell))
    return {"shell": box, "front": front, "com": com}


def axle_mesh(robot: RobotParams) -> trimesh.Trimesh:
    d = _dims(robot)
    return _colored(
        _y_axis(trimesh.creation.cylinder(radius=d["axle_r"], height=robot.l + d["wheel_w"], sections=16)),
        (90, 90, 95, 255),
    )


def robot_meshes(robot: RobotParams, body: tuple[int, int, int, int] = BODY) -> dict[str, Any]:
    """{"body": {part: mesh}, "wheel": {part: mesh}, "axle": mesh}, each part one colour (the body's ``body``)."""
    return {"body": body_mesh(robot, body), "wheel": wheel_mesh(robot), "axle": axle_mesh(robot)}


def marker_mesh(robot: RobotParams) -> trimesh.Trimesh:
    """One rigid mesh for a "robot-like marker": body and both wheels (plain discs), origin on the axle."""
    d = _dims(robot)
    parts = [trimesh.creation.box(extents=(d["body_d"], d["body_w"], d["body_h"]))]
    parts[0].apply_translation((0.0, 0.0, robot.ell))
    for side in (-1, 1):
        disc = _y_axis(trimesh.creation.cylinder(radius=robot.r, height=d["wheel_w"], sections=32))
        disc.apply_translation((0.0, side * 0.5 * robot.l, 0.0))
        parts.append(disc)
    return _concat(parts)


def goal_mesh(robot: RobotParams) -> tuple[np.ndarray, np.ndarray]:
    """A flat arrow on the ground pointing along +x, about one robot long (draw it double-sided)."""
    s = max(2.0 * robot.r, robot.l, 0.3)
    v = np.array(
        [
            [0.9 * s, 0.0], [0.0, 0.45 * s], [0.0, -0.45 * s],  # head
            [0.0, 0.15 * s], [-0.6 * s, 0.15 * s], [-0.6 * s, -0.15 * s], [0.0, -0.15 * s],  # stem
        ]
    )  # fmt: skip
    vertices = np.column_stack([v, np.full(len(v), 0.01)]).astype(np.float32)
    faces = np.array([[0, 1, 2], [3, 4, 5], [3, 5, 6]], dtype=np.uint32)
    return vertices, faces


# ---- the world (shared by every robot) -----------------------------------------------------------
def setup_world(scene: Any, *, cheap_lighting: bool, extent: int = 8) -> None:
    """Ground grid with metre marks and the lighting."""
    scene.set_up_direction("+z")
    scene.world_axes.visible = False
    scene.add_grid(
        "/ground/grid", width=2 * extent, height=2 * extent, cell_size=0.5, section_size=1.0,
        cell_color=(215, 215, 215), section_color=(150, 150, 150), section_thickness=1.4,
        plane_color=(250, 250, 250), plane_opacity=0.6, shadow_opacity=0.0 if cheap_lighting else 0.2,
    )  # fmt: skip
    for k in range(-extent, extent + 1):
        if k == 0:
            continue
        scene.add_label(
            f"/ground/mark_x{k}", f"{k} m", position=(float(k), 0.0, 0.0), font_screen_scale=0.6, anchor="top-center"
        )
        scene.add_label(
            f"/ground/mark_y{k}", f"{k} m", position=(0.0, float(k), 0.0), font_screen_scale=0.6, anchor="center-left"
        )
    axes = np.array(
        [[[-extent, 0, 0.002], [extent, 0, 0.002]], [[0, -extent, 0.002], [0, extent, 0.002]]], dtype=np.float32
    )
    scene.add_line_segments(
        "/ground/axes", axes, np.array([[[200, 70, 70]] * 2, [[70, 160, 70]] * 2], dtype=np.uint8), thickness=0.012
    )
    if cheap_lighting:
        scene.configure_default_lights(enabled=True, cast_shadow=False)
        scene.configure_environment_map(None)
        # Without the environment map only the directional lights remain; an ambient light keeps the
        # sides facing away from them readable.
        scene.add_light_ambient("/lights/ambient", intensity=1.2)
    else:
        scene.configure_default_lights(enabled=True, cast_shadow=True)


class RobotScene:
    """The nodes of one robot in a viser scene (``server.scene`` or a client's ``client.scene``).

    A subclass may draw another robot (a duel's second one: :mod:`smr_viz.app.duel_view`) in its own body colour
    and trail colour, without a goal of its own (``with_goal``)."""

    body_color: tuple[int, int, int, int] = BODY
    trail_rgb: tuple[float, float, float] = (30.0, 90.0, 220.0)
    with_goal = True

    def __init__(self, scene: Any, robot: RobotParams, *, prefix: str = "", atomic: Any = None) -> None:
        self._scene = scene
        self._prefix = prefix
        self._atomic = atomic
        self._robot: RobotParams | None = None
        self._nodes: dict[str, Any] = {}
        self._last_pose: tuple[float, ...] | None = None
        self._epoch = -1
        self._rebuilt: list[Callable[[RobotScene], None]] = []  # told when the robot's nodes are made again
        colors = np.linspace(0.0, 1.0, TRAIL_SEGMENTS)[:, None]
        rgb = (1.0 - colors) * np.array([235.0, 235.0, 240.0]) + colors * np.array(self.trail_rgb)
        self._trail_colors = np.repeat(rgb[:, None, :], 2, axis=1).astype(np.uint8)
        self._goal: Any = None
        self._goal_mesh: Any = None
        if self.with_goal:
            self._add_goal(robot)
        self._build(robot)

    def _name(self, path: str) -> str:
        return f"{self._prefix}{path}"

    def _add_goal(self, robot: RobotParams) -> None:
        """The goal: a flat arrow under a gizmo limited to planar translation and yaw (created once, so the
        panel's drag callback stays attached when the robot is rebuilt)."""
        sc = self._scene
        self._goal = sc.add_transform_controls(
            self._name("/goal"), scale=max(0.6, 3 * robot.r), active_axes=(True, True, False), depth_test=False,
            translation_limits=((-1000.0, 1000.0), (-1000.0, 1000.0), (0.0, 0.0)), line_width=3.0,
        )  # fmt: skip
        gv, gf = goal_mesh(robot)
        self._goal_mesh = sc.add_mesh_simple(
            self._name("/goal/marker"), gv, gf, color=GOAL, opacity=0.8, side="double",
            cast_shadow=False, receive_shadow=False,
        )  # fmt: skip

    def _build(self, robot: RobotParams) -> None:
        for handle in self._nodes.values():
            if handle is not None:
                handle.remove()
        self._nodes = {}
        sc = self._scene
        meshes = robot_meshes(robot, self.body_color)
        n = self._nodes
        n["robot"] = sc.add_frame(self._name("/robot"), show_axes=False, position=(0.0, 0.0, robot.r))
        n["body"] = sc.add_frame(self._name("/robot/body"), show_axes=False)
        for part, mesh in meshes["body"].items():
            n[f"body_{part}"] = sc.add_mesh_trimesh(self._name(f"/robot/body/{part}"), mesh)
        n["axle"] = sc.add_mesh_trimesh(self._name("/robot/axle"), meshes["axle"])
        for i, side in ((1, -1.0), (2, 1.0)):
            n[f"wheel_{i}"] = sc.add_frame(
                self._name(f"/robot/wheel_{i}"), show_axes=False, position=(0.0, side * 0.5 * robot.l, 0.0)
            )
            for part, mesh in meshes["wheel"].items():
                n[f"wheel_{i}_{part}"] = sc.add_mesh_trimesh(self._name(f"/robot/wheel_{i}/{part}"), mesh)
        g = marker_mesh(robot)
        v, f = np.asarray(g.vertices, dtype=np.float32), np.asarray(g.faces, dtype=np.uint32)
        n["trail"] = sc.add_line_segments(
            self._name("/trail"),
            np.zeros((TRAIL_SEGMENTS, 2, 3), dtype=np.float32),
            self._trail_colors,
            thickness=0.025,
        )
        n["markers"] = sc.add_batched_meshes_simple(
            self._name("/markers"), v, f, np.tile(np.array([1.0, 0.0, 0.0, 0.0]), (MAX_MARKERS, 1)),
            np.zeros((MAX_MARKERS, 3)), batched_scales=np.zeros(MAX_MARKERS), batched_colors=MARKER_COLOR,
            opacity=0.4, cast_shadow=False, receive_shadow=False, lod="off",
        )  # fmt: skip
        self._send = {
            "robot_position": pose_sender(n["robot"], "position"),
            **{f"{node}_wxyz": pose_sender(n[node], "wxyz") for node in ("robot", "body", "wheel_1", "wheel_2")},
            "trail": prop_sender(n["trail"], "points"),
            **{
                prop: prop_sender(n["markers"], prop)
                for prop in ("batched_wxyzs", "batched_positions", "batched_scales")
            },
        }
        self._robot = robot
        self._last_pose = None
        for fn in self._rebuilt:
            fn(self)

    @property
    def body_handle(self) -> Any:
        """The body's frame (its meshes are its children): what a drag of the body grabs."""
        return self._nodes["body"]

    def on_rebuild(self, fn: Callable[[RobotScene], None]) -> None:
        """Call ``fn(self)`` now and whenever the robot's nodes are made again (new robot parameters), e.g. to
        attach a callback to :attr:`body_handle`."""
        self._rebuilt.append(fn)
        fn(self)

    @property
    def goal_handle(self) -> Any:
        """The transform-controls gizmo of the goal (drag: planar translation and yaw)."""
        return self._goal

    def set_goal_pose(self, psi: float, x: float, y: float, *, force: bool = False) -> None:
        """Move the goal gizmo. ``force``: also when what it holds is not a pose (a client sent one that is not
        three finite coordinates and a rotation, and viser stored it as sent: its setters compare with it)."""
        g = self._goal
        impl = getattr(g, "_impl", None)
        if force and impl is not None and hasattr(impl, "position") and hasattr(impl, "wxyz"):
            impl.position = np.full(3, np.nan)
            impl.wxyz = np.full(4, np.nan)
        g.position = (x, y, 0.0)
        g.wxyz = tuple(quat_yaw(psi))

    def update(self, frame: Frame) -> None:
        """Pose the robot (every frame); the trail and the markers when the frame carries views."""
        if frame.robot != self._robot:
            self._build(frame.robot)
        robot = frame.robot
        if not frame.finite:
            return
        px, py, psi, varphi, theta = frame.state[:5].tolist()  # plain floats, not numpy scalars
        phi1, phi2 = wheel_angles(varphi, psi, robot)
        with self._atomic() if self._atomic is not None else contextlib.nullcontext():
            last = self._last_pose
            # One message per node whose pose changed visibly since it was last sent (a robot at rest, or a
            # wheel that did not turn, sends nothing): each message costs the server a queue push and the
            # event loop a serialization, 60 times a second for every client.
            send = self._send
            if last is None or abs(px - last[0]) > POSE_EPS or abs(py - last[1]) > POSE_EPS:
                send["robot_position"]((px, py, robot.r))
            else:
                px, py = last[0], last[1]
            if last is None or abs(psi - last[2]) > ANGLE_EPS:
                send["robot_wxyz"](_yaw_wxyz(psi))
            else:
                psi = last[2]
            if last is None or abs(theta - last[3]) > ANGLE_EPS:
                send["body_wxyz"](_pitch_wxyz(theta))
            else:
                theta = last[3]
            if last is None or abs(phi1 - last[4]) > ANGLE_EPS:
                send["wheel_1_wxyz"](_pitch_wxyz(phi1))
            else:
                phi1 = last[4]
            if last is None or abs(phi2 - last[5]) > ANGLE_EPS:
                send["wheel_2_wxyz"](_pitch_wxyz(phi2))
            else:
                phi2 = last[5]
            self._last_pose = (px, py, psi, theta, phi1, phi2)
            if frame.views is not None:
                self._show_views(frame.views)

    def _show_views(self, views: ViewData) -> None:
        """The trail and the markers as the frame's views have them (sent only where they changed)."""
        n = self._nodes
        settings = views.settings
        if n["trail"].visible != settings.trail:
            n["trail"].visible = settings.trail
        if n["markers"].visible != settings.markers:
            n["markers"].visible = settings.markers
        if views.trail is not None:
            self._send["trail"](views.trail)
        if views.markers is not None:
            for prop, value in zip(
                ("batched_wxyzs", "batched_positions", "batched_scales"), views.markers, strict=True
            ):
                self._send[prop](value)

    def remove(self) -> None:
        for handle in [*self._nodes.values(), self._goal_mesh, self._goal]:
            if handle is not None:
                handle.remove()
        self._nodes = {}
