"""A self-contained HTML replay of a recorded run, played by viser's own client without a server.

viser records scene messages with a :class:`viser.infra.StateSerializer` (``insert_sleep`` between two
instants) and writes the recording, with the client's build, as one HTML file (``as_html``). The live
scene is never recorded: the replay is built on a scratch scene, a viser ``SceneApi`` whose messages go to
a serializer and nowhere else (:class:`_Sink`), so no client sees them and the robots run on undisturbed.
The recording holds the ground, the goal, the path driven, the robot (the meshes of the live scene, one
pose per frame at :data:`REPLAY_FPS`) and, since viser leaves GUI plots out of recordings, the key traces
drawn as scene objects: theta and u1 over time as lines on a board beside the path, with their axes,
labels and a cursor that moves with the robot.

The file is bounded: at most :data:`MAX_REPLAY_SECONDS` of the run (the live history holds that much),
:data:`REPLAY_FPS` frames a second and :data:`CHART_POINTS` points per trace, and it is refused beyond
:data:`MAX_REPLAY_BYTES` (a 60 s run makes about 0.9 MB, 0.8 MB of which is viser's client).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from viser import _messages as vm
from viser._scene_api import SceneApi
from viser.infra import StateSerializer
from viser.infra._infra import WebsockMessageHandler

from ..params import RobotParams
from ..trace import Trace
from .frames import HISTORY_WINDOW, wheel_angles
from .scene import GOAL, goal_mesh, robot_meshes

__all__ = [
    "ReplayError",
    "replay_html",
    "chart_lines",
    "frame_rows",
    "REPLAY_FPS",
    "MAX_REPLAY_SECONDS",
    "MAX_REPLAY_BYTES",
    "CHART_POINTS",
]

REPLAY_FPS = 25.0  # poses per second of the run in the replay
MAX_REPLAY_SECONDS = HISTORY_WINDOW  # the last seconds of a run a replay shows (what a live robot keeps)
MAX_REPLAY_BYTES = 4_000_000  # a replay file is refused beyond this (60 s make ~0.9 MB, 0.8 MB of it the client)
CHART_POINTS = 600  # points of each trace drawn on the board
CHARTS = (("theta", "\u03b8 [rad]", (200, 60, 50)), ("u1", "u1 [N m]", (40, 90, 200)))  # (column, label, colour)
_BOARD_H = 0.7  # m: the height of one chart on the board
_BOARD_GAP = 0.4  # m between two charts


class ReplayError(ValueError):
    """A run that cannot be made into a replay (nothing recorded, or the file would be too large)."""


class _NullBuffer:
    """The message buffer of a scene no client is connected to: every message is dropped once recorded."""

    def push(self, message: Any) -> None:
        del message

    def atomic_start(self) -> None:
        return None

    def atomic_end(self) -> None:
        return None

    def flush(self) -> None:
        return None


class _Sink(WebsockMessageHandler):
    """Where the scratch scene's messages go: to the serializers recording them, and to no client."""

    def get_message_buffer(self) -> Any:
        return _NullBuffer()


@dataclass
class _Owner:
    """What viser's SceneApi reads of the client it belongs to (a scene no browser shows)."""

    _websock_connection: _Sink
    _viser_server: Any
    client_id: int = -1

    def flush(self) -> None:
        return None


class _Server:
    _scene_lifecycle_lock = threading.RLock()


def _scratch_scene() -> tuple[SceneApi, StateSerializer, _Sink]:
    """A scene whose messages only a serializer records (made per replay; nothing is shared with live scenes)."""
    sink = _Sink()
    owner = _Owner(sink, _Server())
    scene = SceneApi(cast(Any, owner), thread_executor=cast(Any, None), event_loop=cast(Any, None))
    scene._owner_id = ""  # the broadcast scope: what a player shows of a server's own scene
    serializer = sink.get_message_serializer(filter=lambda message: message.include_in_scene_serialization)
    return scene, serializer, sink


def frame_rows(times: np.ndarray, fps: float = REPLAY_FPS) -> np.ndarray:
    """Indices of the rows shown at the replay's frames: at each instant t0 + k / fps the last row at or before
    it (a push's row, recorded after the one at the same time, included), ending with the last row."""
    if len(times) == 0:
        return np.zeros(0, dtype=np.int64)
    t0, t1 = float(times[0]), float(times[-1])
    n = math.floor((t1 - t0) * fps + 1e-9) + 1
    instants = t0 + np.arange(n) / fps
    rows = np.searchsorted(times, instants + 1e-9, side="right") - 1
    rows = np.unique(np.concatenate([rows, [len(times) - 1]]))
    return rows.astype(np.int64)


@dataclass(frozen=True)
class ChartLines:
    """One trace on the board: the polyline's segments (n, 2, 3) in world coordinates, its value range and where
    its strip is (the bottom z and the x of t0 and t1)."""

    segments: np.ndarray
    lo: float
    hi: float
    z0: float
    x0: float
    x1: float


def chart_lines(
    t: np.ndarray, v: np.ndarray, *, x0: float, x1: float, y: float, z0: float, height: float = _BOARD_H
) -> ChartLines:
    """The polyline of v(t) on a strip of the board ([x0, x1] by [z0, z0 + height] in the plane at y), at most
    CHART_POINTS points (a stride through the rows, the last one kept); the value range has a floor so that a
    still signal is drawn flat in the middle, not magnified noise."""
    n = len(t)
    if n < 2:
        raise ReplayError("a replay needs at least two recorded rows")
    idx = np.unique(np.concatenate([np.arange(0, n, max(1, math.ceil(n / CHART_POINTS))), [n - 1]]))
    tt, vv = t[idx], v[idx]
    lo, hi = float(np.min(vv)), float(np.max(vv))
    lo, hi = min(lo, 0.0), max(hi, 0.0)  # the zero line is always on the chart
    span = max(hi - lo, 1e-3)
    mid = 0.5 * (hi + lo)
    lo, hi = mid - 0.55 * span, mid + 0.55 * span
    ts = float(t[-1] - t[0]) or 1.0
    px = x0 + (tt - t[0]) / ts * (x1 - x0)
    pz = z0 + (vv - lo) / (hi - lo) * height
    pts = np.column_stack([px, np.full(len(px), y), pz]).astype(np.float32)
    return ChartLines(np.stack([pts[:-1], pts[1:]], axis=1), lo, hi, z0, x0, x1)


def _yaw(psi: float) -> tuple[float, float, float, float]:
    return (math.cos(0.5 * psi), 0.0, 0.0, math.sin(0.5 * psi))


def _pitch(a: float) -> tuple[float, float, float, float]:
    return (math.cos(0.5 * a), 0.0, math.sin(0.5 * a), 0.0)


def _fmt(v: float) -> str:
    return f"{v:.3g}".replace("-", "\u2212")


def replay_html(trace: Trace, robot: RobotParams, goal: tuple[float, float, float], title: str) -> bytes:
    """The replay of ``trace`` (the robot ``robot``, driving to ``goal`` = (x, y, psi)) as one HTML file (UTF-8
    bytes) that viser's client plays from a file:// address; the last MAX_REPLAY_SECONDS of the trace.

    ReplayError if the trace has fewer than two rows, a non-finite state, or the file would exceed
    MAX_REPLAY_BYTES."""
    rows = np.asarray(trace.data)
    if len(rows) and rows[-1, 0] - rows[0, 0] > MAX_REPLAY_SECONDS:
        rows = rows[np.searchsorted(rows[:, 0], rows[-1, 0] - MAX_REPLAY_SECONDS, side="left") :]
    if len(rows) < 2:
        raise ReplayError("there is nothing to replay yet: let the robot run a moment first")
    if not np.isfinite(rows[:, :17]).all():
        raise ReplayError("the run has non-finite values (it diverged); a replay shows only finite states")
    tr = Trace.adopt(np.array(rows))
    t, x, y = tr["t"], tr["x"], tr["y"]
    scene, serializer, _sink = _scratch_scene()
    gx, gy, gpsi = goal
    xmin, xmax = float(min(x.min(), gx)) - 0.6, float(max(x.max(), gx)) + 0.6
    ymin, ymax = float(min(y.min(), gy)) - 0.6, float(max(y.max(), gy)) + 0.6

    # the world
    scene.set_up_direction("+z")
    scene.configure_default_lights(enabled=True, cast_shadow=False)
    scene.configure_environment_map(None)
    scene.add_light_ambient("/lights/ambient", intensity=1.2)
    extent = max(4.0, math.ceil(max(abs(xmin), abs(xmax), abs(ymin), abs(ymax))) + 1.0)
    scene.add_grid(
        "/ground/grid", width=2 * extent, height=2 * extent, cell_size=0.5, section_size=1.0,
        cell_color=(215, 215, 215), section_color=(150, 150, 150), section_thickness=1.4,
        plane_color=(250, 250, 250), plane_opacity=0.6, shadow_opacity=0.0,
    )  # fmt: skip
    gv, gf = goal_mesh(robot)
    scene.add_mesh_simple(
        "/goal", gv, gf, color=GOAL, opacity=0.8, side="double", cast_shadow=False, receive_shadow=False,
        position=(gx, gy, 0.0), wxyz=_yaw(gpsi),
    )  # fmt: skip
    path = np.column_stack([x, y, np.full(len(x), 0.004)]).astype(np.float32)
    step = max(1, math.ceil(len(path) / 2000))
    path = np.concatenate([path[::step], path[-1:]])
    scene.add_line_segments("/path", np.stack([path[:-1], path[1:]], axis=1), (120, 140, 220), thickness=0.02)

    # the robot (as the live scene builds it: smr_viz.app.scene)
    meshes = robot_meshes(robot)
    node = scene.add_frame("/robot", show_axes=False, position=(float(x[0]), float(y[0]), robot.r))
    body = scene.add_frame("/robot/body", show_axes=False)
    for part, mesh in meshes["body"].items():
        scene.add_mesh_trimesh(f"/robot/body/{part}", mesh)
    scene.add_mesh_trimesh("/robot/axle", meshes["axle"])
    wheels = []
    for i, side in ((1, -1.0), (2, 1.0)):
        wheels.append(scene.add_frame(f"/robot/wheel_{i}", show_axes=False, position=(0.0, side * 0.5 * robot.l, 0.0)))
        for part, mesh in meshes["wheel"].items():
            scene.add_mesh_trimesh(f"/robot/wheel_{i}/{part}", mesh)

    # the board with the traces, standing behind the path (seen from the camera's side, -y)
    board_y = ymax + 0.4
    bx0, bx1 = xmin, max(xmax, xmin + 3.0)
    z_base = 0.15
    chart_h = max(_BOARD_H, 0.2 * (bx1 - bx0))  # a wide board (a long path) gets taller charts
    gap = _BOARD_GAP * chart_h / _BOARD_H
    height = len(CHARTS) * chart_h + (len(CHARTS) - 1) * gap
    corners = np.array(
        [[bx0 - 0.35, board_y + 0.01, z_base - 0.2], [bx1 + 0.1, board_y + 0.01, z_base - 0.2],
         [bx1 + 0.1, board_y + 0.01, z_base + height + 0.3], [bx0 - 0.35, board_y + 0.01, z_base + height + 0.3]],
        dtype=np.float32,
    )  # fmt: skip
    scene.add_mesh_simple(
        "/charts/board", corners, np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32), color=(255, 255, 255),
        material="toon3", side="double", cast_shadow=False, receive_shadow=False,
    )  # fmt: skip
    for k, (column, label, color) in enumerate(reversed(CHARTS)):
        z0 = z_base + k * (chart_h + gap)
        lines = chart_lines(t, tr[column], x0=bx0, x1=bx1, y=board_y, z0=z0, height=chart_h)
        zero = z0 + (0.0 - lines.lo) / (lines.hi - lines.lo) * chart_h
        frame_pts = np.array(
            [[[bx0, board_y, z0], [bx1, board_y, z0]], [[bx0, board_y, z0], [bx0, board_y, z0 + chart_h]],
             [[bx0, board_y, zero], [bx1, board_y, zero]]], dtype=np.float32,
        )  # fmt: skip
        scene.add_line_segments(f"/charts/{column}/axes", frame_pts, (150, 150, 150), thickness=0.008)
        scene.add_line_segments(f"/charts/{column}/trace", lines.segments, color, thickness=0.025)
        scene.add_label(
            f"/charts/{column}/label", label, position=(bx0, board_y, z0 + chart_h + 0.02), anchor="bottom-left",
            font_screen_scale=0.9,
        )  # fmt: skip
        for value, anchor_z in ((lines.hi, z0 + chart_h), (lines.lo, z0)):
            scene.add_label(
                f"/charts/{column}/{'hi' if anchor_z > z0 else 'lo'}", _fmt(value),
                position=(bx0 - 0.03, board_y, anchor_z), anchor="center-right", font_screen_scale=0.7,
            )  # fmt: skip
    scene.add_label(
        "/charts/t0", f"t = {t[0]:.1f} s", position=(bx0, board_y, z_base - 0.03), anchor="top-left",
        font_screen_scale=0.7,
    )  # fmt: skip
    scene.add_label(
        "/charts/t1", f"{t[-1]:.1f} s", position=(bx1, board_y, z_base - 0.03), anchor="top-right",
        font_screen_scale=0.7,
    )  # fmt: skip
    scene.add_label(
        "/charts/title", title, position=(bx0, board_y, z_base + height + 0.22), anchor="bottom-left",
        font_screen_scale=1.0,
    )  # fmt: skip
    cursor = scene.add_line_segments(
        "/charts/cursor", np.array([[[0.0, -0.005, z_base], [0.0, -0.005, z_base + height]]], dtype=np.float32),
        (20, 20, 20), thickness=0.015, position=(bx0, board_y, 0.0),
    )  # fmt: skip

    # the camera: the path and the board in view
    cx, cy = 0.5 * (xmin + bx1), 0.5 * (ymin + board_y)
    span = max(bx1 - xmin, board_y - ymin, 2.0)
    d = 0.8 * span + 1.2
    for message in (
        vm.SetCameraLookAtMessage((cx, cy, 0.5), initial=True),
        vm.SetCameraUpDirectionMessage((0.0, 0.0, 1.0), initial=True),
        vm.SetCameraPositionMessage((cx + 0.2 * d, cy - 1.0 * d, 0.45 * d), initial=True),
    ):
        _sink.queue_message(message)

    # one pose per frame
    idx = frame_rows(t)
    ts = float(t[-1] - t[0]) or 1.0
    last = float(t[idx[0]])
    for i in idx.tolist():
        ti = float(t[i])
        serializer.insert_sleep(max(0.0, ti - last))
        last = ti
        px, py, psi, varphi, theta = (float(v) for v in rows[i, 1:6])
        phi1, phi2 = wheel_angles(varphi, psi, robot)
        node.position = (px, py, robot.r)
        node.wxyz = _yaw(psi)
        body.wxyz = _pitch(theta)
        wheels[0].wxyz = _pitch(phi1)
        wheels[1].wxyz = _pitch(phi2)
        cursor.position = (bx0 + (ti - float(t[0])) / ts * (bx1 - bx0), board_y, 0.0)
    serializer.insert_sleep(1.0)  # a still second at the end before the replay loops
    html = serializer.as_html().encode()
    if len(html) > MAX_REPLAY_BYTES:
        raise ReplayError(
            f"the replay would be {len(html) / 1e6:.1f} MB, more than the {MAX_REPLAY_BYTES / 1e6:g} MB a replay may be"
        )
    return html
