"""A raw websocket client of the app, driven synchronously from a test: it sends what a hostile client would.

A browser only sends what its widgets produce; this client sends any message viser decodes (a NaN
for a slider, a string for a number box, a path for a dropdown, a prop that is not ``value``).
It reuses the wire format of ``bench/_viser_client.py`` and keeps, per GUI element, the value it
was last told (what that tab would show) and every notification it was shown.
"""

from __future__ import annotations

import asyncio
import contextlib
import re
import sys
import threading
from pathlib import Path
from typing import Any

import viser
import websockets.asyncio.client
import websockets.exceptions
import websockets.typing

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "bench"))

from _viser_client import CAMERA, decode, encode
from helpers import wait_for


async def open_websocket(
    port: int, *, origin: str | None = None, host: str = "127.0.0.1", cookie: str | None = None
) -> Any:
    """A websocket to the app as viser's page opens it (its subprotocol), from ``origin`` (None: no Origin header),
    with the ``Cookie`` header ``cookie`` (None: none)."""
    return await websockets.asyncio.client.connect(
        f"ws://{host}:{port}",
        subprotocols=[websockets.typing.Subprotocol(f"viser-v{viser.__version__}")],
        origin=None if origin is None else websockets.typing.Origin(origin),
        additional_headers=None if cookie is None else {"Cookie": cookie},
        max_size=None,
        open_timeout=10,
    )


def close_received(ws: Any) -> tuple[int | None, str | None]:
    """The code and reason of the close frame the server sent (None, None: none yet).

    Not ``ws.close_code``: that stays None until the TCP connection is closed too, which on a busy
    machine can be after the reader has already seen the close.
    """
    rcvd = ws.protocol.close_rcvd
    return (None, None) if rcvd is None else (int(rcvd.code), str(rcvd.reason))


class RawClient:
    """One connected tab without a browser. ``values[uuid]`` is the value this tab shows for a GUI input.

    ``storage`` is the browser's localStorage (viser's keys, unprefixed): give the clients of one
    simulated browser the same dict. The tab answers the server's requests for it as viser's page does.
    """

    def __init__(
        self,
        port: int,
        *,
        origin: str | None = None,
        host: str = "127.0.0.1",
        storage: dict[str, str] | None = None,
        cookie: str | None = None,
    ) -> None:
        self.storage: dict[str, str] = {} if storage is None else storage
        self.contents: dict[str, str] = {}  # uuid -> the latest text of a markdown element
        self._replies: set[Any] = set()  # answers being sent (kept referenced until they are)
        self.labels: dict[str, str] = {}  # uuid -> label of every GUI element announced
        self.values: dict[str, Any] = {}  # uuid -> the value this tab was last told
        self.options: dict[str, tuple[str, ...]] = {}  # uuid -> a dropdown's options
        self.notifications: list[dict[str, Any]] = []  # props of every notification shown
        self.owners: dict[str, str] = {}  # scene node name -> the owner scope its messages carry
        self.closed = threading.Event()
        self._lock = threading.Lock()
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="raw-client", daemon=True)
        self._thread.start()
        self._ws = self._run(open_websocket(port, origin=origin, host=host, cookie=cookie))
        self._reader = asyncio.run_coroutine_threadsafe(self._read(), self._loop)
        with contextlib.suppress(websockets.exceptions.ConnectionClosed):  # a server may close at once (full)
            self.send(CAMERA)

    def _run(self, coro: Any, timeout: float = 20.0) -> Any:
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(timeout)

    async def _read(self) -> None:
        try:
            async for frame in self._ws:
                for m in decode(frame):
                    self._take(m)
        except websockets.exceptions.ConnectionClosed:
            pass
        finally:
            self.closed.set()

    def _take(self, m: dict[str, Any]) -> None:
        t = m.get("type", "")
        with self._lock:
            props = m.get("props") or {}
            if isinstance(m.get("name"), str) and isinstance(m.get("owner"), str):
                self.owners.setdefault(m["name"], m["owner"])
            if t.startswith("Gui") and "uuid" in m and "label" in props:
                self.labels[m["uuid"]] = props["label"]
                if "value" in m:
                    self.values[m["uuid"]] = m["value"]
                if "options" in props:
                    self.options[m["uuid"]] = tuple(props["options"])
            elif t == "GuiUpdateMessage" and "value" in m.get("updates", {}):
                self.values[m["uuid"]] = m["updates"]["value"]
            elif t == "NotificationShowMessage":
                self.notifications.append(props)
            elif t == "LocalStorageSetItemMessage":
                self.storage[m["key"]] = m["value"]
            elif t == "LocalStorageRemoveItemMessage":
                self.storage.pop(m["key"], None)
            elif t == "LocalStorageGetItemRequestMessage":
                answer = {"type": "LocalStorageGetItemResponseMessage", "value": self.storage.get(m["key"])}
                answer |= {"error": None, "request_uuid": m["request_uuid"]}
                self._replies.add(asyncio.ensure_future(self._ws.send(encode(answer))))  # on the reading loop
            if t == "GuiMarkdownMessage":
                self.contents[m["uuid"]] = props.get("_markdown", "")
            elif t == "GuiUpdateMessage" and "_markdown" in m.get("updates", {}):
                self.contents[m["uuid"]] = m["updates"]["_markdown"]

    # ---- what a test does -------------------------------------------------------------------
    def send(self, message: dict[str, Any]) -> None:
        self._run(self._ws.send(encode(message)))

    def set_value(self, uuid: str, value: Any) -> None:
        """What a tab sends when the user changes a control (a browser would also show the value)."""
        with self._lock:
            self.values[uuid] = value
        self.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}})

    def uuid(self, label: str, timeout: float = 30.0) -> str:
        """The uuid of the GUI element labelled ``label`` (waits for the panel to arrive)."""

        def find() -> str | None:
            with self._lock:
                return next((u for u, lab in self.labels.items() if lab == label), None)

        return wait_for(find, timeout=timeout, what=f"the GUI element {label!r}")

    def shown(self, uuid: str) -> Any:
        with self._lock:
            return self.values.get(uuid)

    def status(self) -> str:
        """The status line this tab shows (the markdown with the real-time factor; '' before the first)."""
        with self._lock:
            return next((c for c in self.contents.values() if "real-time factor" in c), "")

    def sim_time(self) -> float | None:
        """The simulated time t the status line shows."""
        m = re.search(r"t = ([0-9.]+) s", self.status())
        return float(m.group(1)) if m else None

    def notes_since(self, n: int) -> list[dict[str, Any]]:
        with self._lock:
            return list(self.notifications[n:])

    def close(self) -> None:
        if self._loop.is_closed():  # closed before
            return
        with contextlib.suppress(Exception):  # already gone
            self._run(self._ws.close(), timeout=10.0)
        self._reader.cancel()
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=10.0)
        self._loop.close()

    def __enter__(self) -> RawClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
