"""A minimal raw websocket client of a viser server, for load and latency benchmarks.

viser speaks msgpack over websockets. Client to server: one msgpack map per websocket
message, ``{"type": <message class name>, **fields}``; the server registers a client after
its first ``ViewerCameraMessage``. Server to client: windows of messages, each frame laid out
as [8 bytes msgpack size][8 bytes compressed size][zstd(msgpack {"messages": [...], ...})]
[padding][binary buffers] (viser/infra/_infra.py, ``_message_producer``). The websocket
subprotocol must name the server's version, ``viser-v<version>``.
"""

from __future__ import annotations

import asyncio
import re
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import msgspec
import viser
import websockets.asyncio.client
import zstandard

CAMERA = {
    "type": "ViewerCameraMessage",
    "wxyz": (1.0, 0.0, 0.0, 0.0),
    "position": (3.0, -3.0, 2.0),
    "fov": 1.0,
    "near": 0.01,
    "far": 1000.0,
    "image_height": 600,
    "image_width": 800,
    "look_at": (0.0, 0.0, 0.0),
    "up_direction": (0.0, 0.0, 1.0),
}

_local = threading.local()


def _decompressor() -> zstandard.ZstdDecompressor:
    """This thread's decompressor: one shared by the threads of several clients (the tests' raw clients
    each read on a thread of their own) crashed the process, as a ZstdDecompressor is not thread-safe
    and releases the GIL while it works."""
    dctx = getattr(_local, "dctx", None)
    if dctx is None:
        dctx = _local.dctx = zstandard.ZstdDecompressor()
    return dctx


def decode_frame(frame: bytes) -> tuple[list[dict[str, Any]], float]:
    """The messages of one server frame and the server's ``time.perf_counter()`` when it sent it."""
    size = int.from_bytes(frame[0:8], "little")
    csize = int.from_bytes(frame[8:16], "little")
    inner = msgspec.msgpack.decode(_decompressor().decompress(frame[16 : 16 + csize], max_output_size=size))
    return list(inner["messages"]), float(inner.get("timestampSec", float("nan")))


def decode(frame: bytes) -> list[dict[str, Any]]:
    """The messages of one server frame."""
    return decode_frame(frame)[0]


def encode(message: dict[str, Any]) -> bytes:
    return msgspec.msgpack.encode(message)


@dataclass
class Client:
    """One connected raw client that keeps reading (as a browser tab would) and counts what it gets."""

    ws: Any
    frames: int = 0
    poses: int = 0
    plot_updates: int = 0
    status_updates: int = 0  # refreshes of the status line (every 6th frame of a 60 Hz loop: 10 per second)
    bytes: int = 0
    types: dict[str, int] = field(default_factory=dict)
    gui: dict[str, dict[str, Any]] = field(default_factory=dict)  # uuid -> the GUI element's add message
    contents: dict[str, str] = field(default_factory=dict)  # uuid -> latest markdown content
    first_pose_at: float | None = None
    log: list[tuple[float, dict[str, Any]]] | None = None  # (arrival time, message) when recording
    pose_frames: int = 0  # server frames that moved the robot (what a tab redraws from)
    max_delay: float = 0.0  # s from the server sending a frame to its arrival here, the largest since reset
    close_code: int | None = None
    close_reason: str | None = None

    async def read_forever(self) -> None:
        try:
            async for frame in self.ws:
                now = time.perf_counter()
                self.frames += 1
                self.bytes += len(frame)
                messages, sent = decode_frame(frame)
                # perf_counter is CLOCK_MONOTONIC on Linux: the server's clock and ours are one
                self.max_delay = max(self.max_delay, now - sent)
                if any(is_pose(m) for m in messages):
                    self.pose_frames += 1
                for m in messages:
                    t = m.get("type", "?")
                    self.types[t] = self.types.get(t, 0) + 1
                    if t.startswith("Gui") and "uuid" in m and "label" in m.get("props", {}):
                        self.gui[m["uuid"]] = m
                    if t == "GuiUpdateMessage":
                        updates = m.get("updates", {})
                        if "_markdown" in updates:
                            self.contents[m["uuid"]] = updates["_markdown"]
                            if "real-time factor" in updates["_markdown"]:
                                self.status_updates += 1
                        if "data" in updates:
                            self.plot_updates += 1
                    elif t == "GuiMarkdownMessage":
                        self.contents[m["uuid"]] = m.get("props", {}).get("_markdown", "")
                    if is_pose(m):
                        self.poses += 1
                    if self.first_pose_at is None and is_pose(m):
                        self.first_pose_at = now
                    if self.log is not None:
                        self.log.append((now, m))
        except websockets.exceptions.ConnectionClosed:
            pass
        # the close frame received (ws.close_code stays None until the TCP connection is closed too)
        rcvd = self.ws.protocol.close_rcvd
        if rcvd is not None:
            self.close_code, self.close_reason = int(rcvd.code), str(rcvd.reason)

    def find_gui(self, label: str) -> str | None:
        """The uuid of the GUI element labelled ``label`` (None if not seen yet)."""
        for uuid, m in self.gui.items():
            if m.get("props", {}).get("label") == label:
                return uuid
        return None

    def status(self) -> str:
        """The latest status markdown (the one that shows the real-time factor)."""
        for content in self.contents.values():
            if "real-time factor" in content:
                return content
        return ""

    def sim_time(self) -> float | None:
        """Simulated time t shown in the latest status line (None before the first one)."""
        m = re.search(r"t = ([0-9.]+) s", self.status())
        return float(m.group(1)) if m else None

    def shown_rtf(self) -> float | None:
        """The real-time factor the status line shows (None before the first, or while paused)."""
        m = re.search(r"real-time factor ([0-9.]+)x", self.status())
        return float(m.group(1)) if m else None

    async def send(self, message: dict[str, Any]) -> None:
        await self.ws.send(encode(message))


def is_pose(m: dict[str, Any]) -> bool:
    """A message that moves a scene node (what a 60 Hz frame of the robot is made of)."""
    t = m.get("type", "")
    if t == "SceneNodeUpdateMessage":
        return any(k in m.get("updates", {}) for k in ("position", "wxyz"))
    return t in ("SetPositionMessage", "SetOrientationMessage")


async def connect_tab(port: int, tries: int = 50, timeout: float = 60.0) -> tuple[Client, asyncio.Task[None]]:
    """A client reading the server, as viser's page connects: again at once when a worker passes it on (1013).

    RuntimeError if the server refuses it otherwise (a full server: 1002 with the reason).
    """
    for _ in range(tries):
        try:
            client = await connect(port)
        except websockets.exceptions.ConnectionClosed as e:
            if e.rcvd is not None and e.rcvd.code == 1013:
                continue
            raise RuntimeError(f"refused: {e}") from None
        reader = asyncio.create_task(client.read_forever())
        deadline = time.perf_counter() + timeout
        while client.frames == 0 and not reader.done() and time.perf_counter() < deadline:
            await asyncio.sleep(0.01)
        if not reader.done():
            return client, reader
        if client.close_code != 1013:
            raise RuntimeError(f"refused with {client.close_code}: {client.close_reason}")
    raise RuntimeError(f"no worker took the client in {tries} tries")


async def connect(port: int, timeout: float = 10.0) -> Client:
    ws = await asyncio.wait_for(
        websockets.asyncio.client.connect(
            f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"], max_size=None
        ),
        timeout,
    )
    client = Client(ws)
    await client.send(CAMERA)
    return client
