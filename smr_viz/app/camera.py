"""Where each browser's camera looks: it follows the robot (the default) or takes a fixed view.

Modes (:data:`CAMERA_MODES`):

- ``follow``: the robot and its goal stay in frame. The camera holds still while both are well inside
  the view (a steady picture: the motion is seen against the grid) and moves, in a short smooth
  transition, when the robot nears the edge of the view, when the goal or the run changes, or when
  what it frames has shrunk to a small part of the view (the robot arriving at its goal is then seen
  close up). If the user orbits or zooms, the next framing keeps the user's viewing direction.
- ``top``: looking down on the x-y plane, framing the path so far, the robot and the goal.
- ``side``: level with the axle, looking along it from the robot's right, close up: the pitch is seen in
  profile (theta > 0 leans to the right of the picture, the driving direction). It tracks the robot.
- ``free``: the camera is the user's alone (the mouse orbits, pans and zooms).

The framing is geometry on the camera's pinhole model (position, look-at point, vertical field of
view, aspect ratio: what the browser reports for its canvas), in plain floats: :func:`project`,
:func:`fit`. On a narrow portrait screen (a phone) the lower part of the canvas is under the control
sheet, so the framing uses the top of the canvas (:func:`clear_region`).

A :class:`CameraDirector` keeps, per client, its model of that client's camera and sends the client
the look-at point and position when they change (through viser's camera messages; at most one pair a
frame during a transition, none while still). It runs in the stepping thread from the frame, so it
touches no simulator and keeps to a few microseconds a frame: the follow check runs every
CHECK_EVERY frames.

This module imports no viser at import time; :func:`camera_sender` reaches into a client handle.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from ..params import RobotParams

__all__ = [
    "CAMERA_MODES",
    "MODE_WORDS",
    "Vec",
    "CameraPose",
    "project",
    "fit",
    "clear_region",
    "robot_points",
    "direction",
    "CameraDirector",
    "camera_sender",
]

Vec = tuple[float, float, float]

CAMERA_MODES: tuple[str, ...] = ("follow", "top", "side", "free")
MODE_WORDS = {
    "follow": "keeps the robot and its goal in view, moving only when it has to",
    "top": "looks straight down on the x-y plane: the path, the robot and the goal",
    "side": "looks along the axle, close up: the body's tilt theta is seen in profile",
    "free": "the camera is yours: drag to orbit, right-drag to pan, scroll to zoom",
}
FOLLOW_AZIMUTH = math.radians(20.0)  # the default direction: from the -y side, a little to +x
FOLLOW_ELEVATION = math.radians(32.0)
TOP_ELEVATION = math.radians(89.0)  # not 90: the orbit controls need a heading to keep +y up on screen
SIDE_ELEVATION = math.radians(6.0)
TRANSITION_S = 0.7  # a reframing's duration (wall clock)
CHECK_EVERY = 4  # frames between two follow checks while the camera is still (15 Hz at 60 fps)
EDGE = 0.07  # reframe when a point comes within this fraction of the region's size of its edge
MARGIN = 0.16  # a framing leaves this fraction of the region free on every side
SHRUNK = 0.3  # reframe closer when what is framed spans less than this fraction of the region...
SHRUNK_FOR_S = 1.0  # ...for this long
LOOKAHEAD_S = 1.5  # a framing also holds where the robot will be this much later at its current speed
CONTEXT = 1.2  # m: a framing holds at least this much ground around the robot (in x and y, each side)
MIN_DISTANCE = 1.2  # m
MAX_DISTANCE = 500.0  # m
USER_MOVED = 0.02  # relative change of the reported camera, not made by us: the user orbited or zoomed


# ---- vectors ------------------------------------------------------------------------------------------
def _sub(a: Vec, b: Vec) -> Vec:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _add(a: Vec, b: Vec) -> Vec:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _mul(a: Vec, s: float) -> Vec:
    return (a[0] * s, a[1] * s, a[2] * s)


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _norm(a: Vec) -> float:
    return math.sqrt(_dot(a, a))


def _unit(a: Vec) -> Vec:
    n = _norm(a)
    if not (n > 0 and math.isfinite(n)):
        raise ValueError(f"cannot normalize the vector {a!r}")
    return _mul(a, 1.0 / n)


def direction(azimuth: float, elevation: float) -> Vec:
    """The unit vector from the look-at point towards the camera: ``azimuth`` about +z from the -y axis
    (towards +x), ``elevation`` above the ground."""
    c = math.cos(elevation)
    return (math.sin(azimuth) * c, -math.cos(azimuth) * c, math.sin(elevation))


# ---- the pinhole model ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class CameraPose:
    """A camera: where it is and the point it looks at (+z up)."""

    position: Vec
    look_at: Vec

    @property
    def distance(self) -> float:
        return _norm(_sub(self.position, self.look_at))

    @property
    def back(self) -> Vec:
        """The unit vector from the look-at point to the camera."""
        return _unit(_sub(self.position, self.look_at))


def _basis(pose: CameraPose) -> tuple[Vec, Vec, Vec]:
    """(forward, right, up) of the camera, unit vectors (up tilted from +z into the image plane)."""
    f = _mul(pose.back, -1.0)
    side = _cross(f, (0.0, 0.0, 1.0))
    if _norm(side) < 1e-9:  # looking straight down or up: any heading; take +y as the picture's up
        side = (1.0, 0.0, 0.0)
    r = _unit(side)
    return f, r, _cross(r, f)


def project(points: Iterable[Vec], pose: CameraPose, fov: float, aspect: float) -> list[tuple[float, float]]:
    """The points in normalized picture coordinates (u rightwards, v downwards, the picture is [0, 1]^2);
    a point behind the camera gives (nan, nan). ``fov``: the vertical field of view (rad)."""
    f, r, u = _basis(pose)
    ty = math.tan(0.5 * fov)
    tx = ty * aspect
    out = []
    for p in points:
        d = _sub(p, pose.position)
        z = _dot(d, f)
        if z <= 1e-9:
            out.append((math.nan, math.nan))
            continue
        out.append((0.5 * (1.0 + _dot(d, r) / (z * tx)), 0.5 * (1.0 - _dot(d, u) / (z * ty))))
    return out


Region = tuple[float, float, float, float]  # (u0, u1, v0, v1): the part of the picture to frame in


def clear_region(width: float, height: float) -> Region:
    """The part of a canvas of width x height that no control panel covers: all of it but a thin border on
    a desktop (docked panels shrink the canvas itself); the top 42 % on a narrow portrait screen (a phone),
    where the controls are a sheet over the lower part."""
    if width <= 0 or height <= 0:
        return (0.04, 0.96, 0.06, 0.94)
    if width < 576 or width / height < 0.75:
        return (0.04, 0.96, 0.05, 0.42)
    return (0.04, 0.96, 0.06, 0.94)


def _sphere(points: list[Vec]) -> tuple[Vec, float]:
    """A sphere that holds ``points`` (centre of their bounding box, radius to the farthest)."""
    lo = tuple(min(p[k] for p in points) for k in range(3))
    hi = tuple(max(p[k] for p in points) for k in range(3))
    c = (0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), 0.5 * (lo[2] + hi[2]))
    return c, max(_norm(_sub(p, c)) for p in points)


def _pose_at(c: Vec, back: Vec, dist: float, cx: float, cy: float, tx: float, ty: float) -> CameraPose:
    """The camera at ``dist`` from c along ``back``, shifted so that c appears at (cx, cy) (normalized device
    units) of the picture."""
    pose = CameraPose(_add(c, _mul(back, dist)), c)
    _f, r, u = _basis(pose)
    shift = _add(_mul(r, -cx * tx * dist), _mul(u, -cy * ty * dist))  # the camera moves with the look-at point
    return CameraPose(_add(pose.position, shift), _add(c, shift))


def _spread(points: list[Vec], pose: CameraPose, fov: float, aspect: float, region: Region, margin: float) -> float:
    """How far the farthest point lies from the region's centre, in units of the usable half-extents (<= 1:
    every point inside the region less its margin); inf if a point is behind the camera."""
    u0, u1, v0, v1 = region
    hu, hv = 0.5 * (u1 - u0) * (1.0 - 2.0 * margin), 0.5 * (v1 - v0) * (1.0 - 2.0 * margin)
    mu, mv = 0.5 * (u0 + u1), 0.5 * (v0 + v1)
    worst = 0.0
    for u, v in project(points, pose, fov, aspect):
        if math.isnan(u):
            return math.inf
        worst = max(worst, abs(u - mu) / hu, abs(v - mv) / hv)
    return worst


def fit(
    points: list[Vec],
    back: Vec,
    fov: float,
    aspect: float,
    region: Region = (0.0, 1.0, 0.0, 1.0),
    margin: float = MARGIN,
    min_distance: float = MIN_DISTANCE,
) -> CameraPose:
    """The camera looking along -``back`` that shows every point inside ``region`` with ``margin`` of it free
    on each side, about as close as that allows: the centre of the points' bounding box at the region's
    centre, first at the distance at which their bounding sphere fits, then moved in or out until the
    farthest point touches the usable region."""
    back = _unit(back)
    c, radius = _sphere(points)
    u0, u1, v0, v1 = region
    ex = max(1e-3, (u1 - u0) * (1.0 - 2.0 * margin))  # the usable half-extents in normalized device units
    ey = max(1e-3, (v1 - v0) * (1.0 - 2.0 * margin))
    cx, cy = u0 + u1 - 1.0, 1.0 - (v0 + v1)  # the region's centre in normalized device units
    ty = math.tan(0.5 * fov)
    tx = ty * aspect
    k = min(ex * tx, ey * ty)  # tan of the smaller angular half-extent
    dist = max(radius, 1e-3) * math.sqrt(1.0 + 1.0 / (k * k)) * (1.0 + 0.5 * math.hypot(cx, cy))
    for _ in range(8):  # the sphere is loose: move in (or out) until the farthest point touches the region
        spread = _spread(points, _pose_at(c, back, dist, cx, cy, tx, ty), fov, aspect, region, margin)
        if not math.isfinite(spread):
            dist *= 2.0
            continue
        if abs(spread - 1.0) < 0.01 or spread == 0.0:
            break
        dist *= spread
    while _spread(points, _pose_at(c, back, dist, cx, cy, tx, ty), fov, aspect, region, margin) > 1.0:
        dist *= 1.02  # perspective: never leave a point outside
    dist = min(max(dist, min_distance), MAX_DISTANCE)
    return _pose_at(c, back, dist, cx, cy, tx, ty)


def robot_points(x: float, y: float, psi: float, robot: RobotParams) -> list[Vec]:
    """Corners of a box around the robot at (x, y) heading psi: wheels and body, upright or leaning."""
    half_w = 0.5 * robot.l + 0.05
    reach = max(robot.r, 0.6 * robot.ell)  # forward/back: the wheels, or the body leaning
    top = robot.r + 2.0 * robot.ell
    c, s = math.cos(psi), math.sin(psi)
    out: list[Vec] = []
    for fwd in (-reach, reach):
        for side in (-half_w, half_w):
            px, py = x + c * fwd - s * side, y + s * fwd + c * side
            out.append((px, py, 0.0))
            out.append((px, py, top))
    return out


def goal_points(x: float, y: float, robot: RobotParams) -> list[Vec]:
    """The goal's arrow on the ground (about one robot long) as the corners of its square."""
    s = max(2.0 * robot.r, robot.l, 0.3)
    return [(x + dx, y + dy, 0.0) for dx in (-0.6 * s, 0.9 * s) for dy in (-0.45 * s, 0.45 * s)]


# ---- sending --------------------------------------------------------------------------------------------
def camera_sender(client: Any) -> Callable[[CameraPose], None]:
    """A function that moves ``client``'s camera to a pose: the look-at point, then the position (the orbit
    controls keep the target when the position is set), queued as viser's camera messages. With a viser
    that lacks these internals, the public setters (position first: it drags the look-at point along)."""
    try:
        from viser import _messages as vm

        queue = client._websock_connection.queue_message
        look, place = vm.SetCameraLookAtMessage, vm.SetCameraPositionMessage
        assert callable(queue)
    except (ImportError, AttributeError, AssertionError):  # pragma: no cover - another viser

        def public(pose: CameraPose) -> None:
            client.camera.position = pose.position
            client.camera.look_at = pose.look_at

        return public

    def send(pose: CameraPose) -> None:
        queue(look(look_at=pose.look_at, initial=False))
        queue(place(position=pose.position, initial=False))

    return send


@dataclass
class _Transition:
    start: CameraPose
    end: CameraPose
    t0: float
    duration: float = TRANSITION_S

    def at(self, now: float) -> tuple[CameraPose, bool]:
        """The pose at wall time ``now`` and whether the transition is over."""
        s = min(1.0, max(0.0, (now - self.t0) / self.duration))
        e = s * s * (3.0 - 2.0 * s)  # smoothstep
        a, b = self.start, self.end
        look = _add(a.look_at, _mul(_sub(b.look_at, a.look_at), e))
        da, db = a.distance, b.distance
        dist = da * (db / da) ** e if da > 0 and db > 0 else da + (db - da) * e
        ba, bb = a.back, b.back
        mix = _add(_mul(ba, 1.0 - e), _mul(bb, e))
        back = _unit(mix) if _norm(mix) > 1e-6 else bb
        return CameraPose(_add(look, _mul(back, dist)), look), s >= 1.0


@dataclass
class _ClientCamera:
    """The director's model of one client's camera."""

    send: Callable[[CameraPose], None]
    pose: CameraPose | None = None  # what the client shows (as last sent, or as the user left it)
    transition: _Transition | None = None
    back: Vec = field(default_factory=lambda: direction(FOLLOW_AZIMUTH, FOLLOW_ELEVATION))
    last_sent: float = -math.inf
    small_since: float | None = None
    frames: int = 0
    sent: int = 0  # camera poses sent so far (tests, diagnostics)


class CameraDirector:
    """Moves the cameras of the clients that show one robot (module docstring).

    ``clients()`` gives the clients to steer now (one for a per-tab robot; all for the shared one).
    :meth:`update` runs once a frame in the stepping thread; :meth:`set_mode` from a GUI callback.
    """

    def __init__(self, clients: Callable[[], Iterable[Any]], robot: RobotParams, mode: str = "follow") -> None:
        if mode not in CAMERA_MODES:
            raise ValueError(f"camera = {mode!r} is not offered; choose one of {', '.join(CAMERA_MODES)}")
        self._clients = clients
        self._robot = robot
        self.mode = mode
        self._cams: dict[int, _ClientCamera] = {}
        self._key: tuple[object, ...] | None = None  # (epoch, goal, mode): a change reframes at once
        self._path: tuple[float, float, float, float] | None = None  # the path's x-y bounding box (top view)
        self._reframe = True
        self._speed = 0.0

    def set_mode(self, mode: str) -> None:
        if mode not in CAMERA_MODES:
            raise ValueError(f"camera = {mode!r} is not offered; choose one of {', '.join(CAMERA_MODES)}")
        if mode != self.mode:
            self.mode = mode
            self._reframe = True

    @property
    def cameras(self) -> dict[int, _ClientCamera]:
        """The model of each client's camera, by client id (tests, diagnostics)."""
        return self._cams

    def moving(self) -> bool:
        """Whether a transition is under way for some client."""
        return any(c.transition is not None for c in self._cams.values())

    # ---- per frame ------------------------------------------------------------------------------------------
    def update(self, frame: Any, now: float | None = None) -> None:
        now = time.perf_counter() if now is None else now
        if not frame.finite:
            return
        self._robot = frame.robot
        x, y, psi = (float(v) for v in frame.state[:3])
        self._speed = float(frame.state[6]) * frame.robot.r  # along the heading, m/s
        goal = frame.goal
        if frame.trace is not None and len(frame.trace):
            xs, ys = frame.trace["x"], frame.trace["y"]
            self._path = (float(xs.min()), float(xs.max()), float(ys.min()), float(ys.max()))
        key = (frame.epoch, goal, self.mode)
        reframe = self._reframe or key != self._key
        self._key, self._reframe = key, False
        seen: set[int] = set()
        for client in self._clients():
            cid = int(client.client_id)
            seen.add(cid)
            cam = self._cams.get(cid)
            if cam is None:
                cam = self._cams[cid] = _ClientCamera(camera_sender(client))
            self._step(client, cam, x, y, psi, goal, now, reframe or cam.pose is None)
        for cid in [c for c in self._cams if c not in seen]:
            del self._cams[cid]

    def _lens(self, client: Any) -> tuple[float, float, Region]:
        """(vertical fov, aspect, clear region) of a client's canvas, from what it last reported."""
        try:
            cam = client.camera
            fov = float(cam.fov)
            w, h = float(cam.image_width), float(cam.image_height)
        except (AttributeError, AssertionError, TypeError, ValueError):
            return math.radians(50.0), 1.6, clear_region(0, 0)
        if not (0.05 < fov < 3.0):
            fov = math.radians(50.0)
        aspect = w / h if w > 0 and h > 0 else 1.6
        return fov, aspect, clear_region(w, h)

    def _reported(self, client: Any) -> CameraPose | None:
        try:
            cam = client.camera
            pose = CameraPose(tuple(float(v) for v in cam.position), tuple(float(v) for v in cam.look_at))  # type: ignore[arg-type]
        except (AttributeError, AssertionError, TypeError, ValueError):
            return None
        if not all(math.isfinite(v) for v in (*pose.position, *pose.look_at)) or pose.distance <= 0:
            return None
        return pose

    def _step(self, client: Any, cam: _ClientCamera, x: float, y: float, psi: float, goal: Any, now: float,
              reframe: bool) -> None:  # fmt: skip
        mode = self.mode
        cam.frames += 1
        if mode == "free":
            cam.transition = None
            cam.pose = None  # back in a framed mode, frame again from the user's camera
            return
        if cam.transition is not None:  # under way: the next pose of it (re-aimed if the robot outruns it)
            if mode != "side" and cam.frames % CHECK_EVERY == 0:
                fov, aspect, region = self._lens(client)
                end = cam.transition.end
                if _spread(self._points(x, y, psi, goal, mode, ahead=False), end, fov, aspect, region, EDGE) > 1.0:
                    target = fit(self._points(x, y, psi, goal, mode), end.back, fov, aspect, region)
                    cam.transition = _Transition(cam.pose or end, target, now)
            pose, done = cam.transition.at(now)
            self._send(cam, pose, now)
            if done:
                cam.transition = None
                cam.frames = -1  # check at the next frame: the robot moved on meanwhile
            return
        if mode == "side":
            self._side(client, cam, x, y, psi, now, reframe)
            return
        if not reframe and cam.frames % CHECK_EVERY:
            return
        fov, aspect, region = self._lens(client)
        if cam.pose is not None and not reframe:
            user = self._reported(client)
            if user is not None and now - cam.last_sent > 0.5 and _moved(user, cam.pose):
                cam.pose = user  # the user orbited or zoomed: keep their view and their direction
                if mode == "follow" and 0.05 < user.back[2] < 0.995:
                    cam.back = user.back
        back = cam.back if mode == "follow" else direction(0.0, TOP_ELEVATION)
        now_points = self._points(x, y, psi, goal, mode, ahead=False)
        if cam.pose is None or reframe or self._needs(cam, now_points, fov, aspect, region, now):
            target = fit(self._points(x, y, psi, goal, mode), back, fov, aspect, region)
            start = cam.pose or self._reported(client)  # (on connect: the camera the page opened with)
            cam.small_since = None
            if start is None:
                self._send(cam, target, now)
            else:
                cam.transition = _Transition(start, target, now)
                pose, _ = cam.transition.at(now)
                self._send(cam, pose, now)

    def _points(self, x: float, y: float, psi: float, goal: Any, mode: str, *, ahead: bool = True) -> list[Vec]:
        """What a follow or top framing must hold: the robot, some ground around it (CONTEXT), the goal; in
        the top view also the path so far; with ``ahead`` (a new framing, not the check of the current one)
        also where the robot is heading (LOOKAHEAD_S)."""
        robot = self._robot
        points = robot_points(x, y, psi, robot)
        if ahead:
            d = max(-4.0, min(4.0, LOOKAHEAD_S * self._speed))  # m, at most 4 (a wheel-speed spike)
            if abs(d) > 0.05:
                points += robot_points(x + d * math.cos(psi), y + d * math.sin(psi), psi, robot)[::2]
            points += [(x + dx, y + dy, 0.0) for dx in (-CONTEXT, CONTEXT) for dy in (-CONTEXT, CONTEXT)]
        points += goal_points(goal.x, goal.y, robot)
        if mode == "top" and self._path is not None:
            x0, x1, y0, y1 = self._path
            points += [(x0, y0, 0.0), (x1, y1, 0.0)]
        return points

    def _needs(self, cam: _ClientCamera, points: list[Vec], fov: float, aspect: float, region: Region,
               now: float) -> bool:  # fmt: skip
        """Whether the current view must change: a point near the region's edge, or everything small."""
        assert cam.pose is not None
        u0, u1, v0, v1 = region
        du, dv = EDGE * (u1 - u0), EDGE * (v1 - v0)
        uv = project(points, cam.pose, fov, aspect)
        for u, v in uv:
            if not (u0 + du <= u <= u1 - du and v0 + dv <= v <= v1 - dv):  # (nan fails too: behind the camera)
                return True
        us = [u for u, _ in uv]
        vs = [v for _, v in uv]
        small = (max(us) - min(us)) < SHRUNK * (u1 - u0) and (max(vs) - min(vs)) < SHRUNK * (v1 - v0)
        if not small:
            cam.small_since = None
            return False
        if cam.small_since is None:
            cam.small_since = now
        return now - cam.small_since >= SHRUNK_FOR_S and cam.pose.distance > MIN_DISTANCE * 1.05

    def _side(self, client: Any, cam: _ClientCamera, x: float, y: float, psi: float, now: float,
              reframe: bool) -> None:  # fmt: skip
        """Level with the axle on the robot's right, looking along the axle (+y of the body) at the body."""
        robot = self._robot
        right = (math.sin(psi), -math.cos(psi), 0.0)  # -y of the body
        back = _unit((right[0] * math.cos(SIDE_ELEVATION), right[1] * math.cos(SIDE_ELEVATION),
                      math.sin(SIDE_ELEVATION)))  # fmt: skip
        fov, aspect, region = self._lens(client)
        height = robot.r + 2.0 * robot.ell
        reach = robot.r + 1.4 * robot.ell  # the body leaning to either side
        points = [(x + dx * math.cos(psi), y + dx * math.sin(psi), z) for dx in (-reach, reach) for z in (0.0, height)]
        target = fit(points, back, fov, aspect, region, margin=0.12, min_distance=0.5)
        if cam.pose is None or reframe:
            cam.transition = _Transition(cam.pose or self._reported(client) or target, target, now)
            pose, _ = cam.transition.at(now)
            self._send(cam, pose, now)
            return
        if cam.frames % 2:  # 30 Hz at most, and only when the robot moved visibly
            return
        d = target.distance
        if _norm(_sub(target.look_at, cam.pose.look_at)) > 0.004 * d or _norm(_sub(target.back, cam.pose.back)) > 0.01:
            self._send(cam, target, now)

    def _send(self, cam: _ClientCamera, pose: CameraPose, now: float) -> None:
        cam.send(pose)
        cam.pose = pose
        cam.last_sent = now
        cam.sent += 1


def _moved(reported: CameraPose, model: CameraPose) -> bool:
    d = max(model.distance, 1e-6)
    return (
        _norm(_sub(reported.look_at, model.look_at)) > USER_MOVED * d
        or abs(reported.distance - model.distance) > USER_MOVED * d
        or _norm(_sub(reported.back, model.back)) > USER_MOVED
    )
