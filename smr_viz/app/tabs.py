"""Telling a tab that the server process which ran its robot is gone.

A tab's robot lives in one server process (a worker of :mod:`smr_viz.app.workers`, or a server
behind a proxy). When that process dies, viser's page reconnects by itself and lands on another
process (or on the restarted one), which gives it a fresh robot: the student should be told why
the run started over, and the others nothing. The new process cannot know the tab from its
connection, so the browser remembers: every process that serves a tab writes its
:func:`process_token` into the browser's localStorage (``client.local_storage``, key :data:`KEY`;
one list per browser and origin, shared by its tabs, so several tabs on several processes are
all remembered). A process that serves a tab reads the list first: a token of a process of this
machine that no longer runs means that this browser's robot on it is gone, and the tab is told
(once: the dead token is dropped from the list). Tokens of other machines (servers behind one
proxy) cannot be checked from here and are kept as they are.

A token is ``MACHINE.PID.START``: the boot id of this machine (Linux; elsewhere the host name),
the process id, and the process's start time in clock ticks since boot (so a reused pid is not
mistaken for the process that had it). The list comes from the browser, so it is parsed as
untrusted input: at most :data:`MAX_TOKENS` tokens of a fixed form, anything else is ignored.
"""

from __future__ import annotations

import asyncio
import functools
import hashlib
import json
import os
import re
import socket
import uuid
from collections.abc import Callable
from typing import Any

__all__ = [
    "KEY",
    "MAX_TOKENS",
    "process_token",
    "token_alive",
    "parse_tokens",
    "handover",
    "follow",
    "read_item",
    "LOST_TITLE",
]

KEY = "smr-viz.served-by"
MAX_TOKENS = 8
LOST_TITLE = "Your robot was restarted"
LOST_BODY = (
    "The server process that ran this tab's robot stopped (it is restarted by itself); this is a fresh robot, "
    "with the starting scenario and settings."
)
_TOKEN = re.compile(r"^[0-9a-f]{12}\.[0-9]{1,10}\.[0-9]{1,20}$")
_MAX_TEXT = 2048


@functools.lru_cache(maxsize=1)
def machine_id() -> str:
    """12 hex digits naming this machine since its last boot."""
    try:
        with open("/proc/sys/kernel/random/boot_id") as f:
            source = f.read().strip()
    except OSError:
        source = socket.gethostname()
    return hashlib.sha256(source.encode()).hexdigest()[:12]


def _start_ticks(pid: int, *, running: bool = False) -> int | None:
    """The start time of process ``pid`` in clock ticks since boot (None: no such process, or no /proc).

    With ``running``, a process that has ended but is not yet reaped by its parent (a zombie: a server
    killed behind the hall, a worker behind its supervisor, until the parent next polls) counts as none.
    """
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
    except OSError:
        return None
    try:  # the command name (field 2) may hold spaces and parentheses: split after its last ')'
        fields = stat[stat.rindex(b")") + 2 :].split()
        if running and fields[0] in (b"Z", b"X"):
            return None
        return int(fields[19])
    except (ValueError, IndexError):
        return None


def process_token(pid: int | None = None) -> str:
    """The token of process ``pid`` (this one by default) on this machine."""
    pid = os.getpid() if pid is None else pid
    return f"{machine_id()}.{pid}.{_start_ticks(pid) or 0}"


def token_alive(token: str) -> bool | None:
    """Whether the process a token names still runs: None if it names a process of another machine."""
    machine, pid_text, ticks_text = token.split(".")
    if machine != machine_id():
        return None
    pid, ticks = int(pid_text), int(ticks_text)
    now = _start_ticks(pid, running=True)
    if now is not None:
        return now == ticks
    if os.path.exists(f"/proc/{pid}/stat"):
        return False  # it has ended (a zombie its parent has not reaped yet)
    if ticks != 0 or not os.path.isdir("/proc/self"):
        return False  # /proc works here and has no such process
    try:  # no /proc: a signal 0 says whether the pid exists
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def parse_tokens(text: Any) -> list[str]:
    """The well-formed tokens of a stored list (a browser's value: anything else gives none)."""
    if not isinstance(text, str) or len(text) > _MAX_TEXT:
        return []
    try:
        value = json.loads(text)
    except ValueError:
        return []
    if not isinstance(value, list):
        return []
    tokens = [t for t in value[: 4 * MAX_TOKENS] if isinstance(t, str) and _TOKEN.match(t)]
    return list(dict.fromkeys(tokens))[-MAX_TOKENS:]


def handover(stored: Any, own: str) -> tuple[bool, str]:
    """(whether the tab lost a robot, the list to store) for the stored value ``stored`` and this process's token."""
    tokens = parse_tokens(stored)
    kept: list[str] = []
    lost = False
    for token in tokens:
        if token == own:
            continue
        alive = token_alive(token)
        if alive is False:
            lost = True
        else:
            kept.append(token)
    kept = [*kept, own][-MAX_TOKENS:]
    return lost, json.dumps(kept, separators=(",", ":"))


async def read_item(client: Any, key: str, timeout: float) -> str | None:
    """The value of ``key`` in the client's localStorage (None: absent); RuntimeError or TimeoutError if it does not say.

    viser's ``local_storage.get_item`` blocks a thread while it waits (a tab that never answers, a raw
    client, held one for the whole timeout); here the request waits on the event loop. With a viser
    whose internals differ, the public call runs in a thread.
    """
    try:
        from viser import _messages as vm

        conn = client._websock_connection
        register, unregister, queue = conn.register_handler, conn.unregister_handler, conn.queue_message
        request, response = vm.LocalStorageGetItemRequestMessage, vm.LocalStorageGetItemResponseMessage
    except (ImportError, AttributeError):  # pragma: no cover - another viser (or a test double)
        return await asyncio.to_thread(client.local_storage.get_item, key, timeout=timeout)
    loop = asyncio.get_running_loop()
    answer: asyncio.Future[tuple[str | None, str | None]] = loop.create_future()
    request_uuid = uuid.uuid4().hex

    def got(_client_id: int, message: Any) -> None:
        if message.request_uuid == request_uuid:
            loop.call_soon_threadsafe(lambda: answer.done() or answer.set_result((message.value, message.error)))

    register(response, got)
    try:
        queue(request(key=key, request_uuid=request_uuid))
        value, error = await asyncio.wait_for(answer, timeout)
    finally:
        unregister(response, got)
    if error is not None:
        raise RuntimeError(f"the browser did not read its localStorage: {error}")
    return value


async def follow(client: Any, notify: Callable[[str, str], None], *, timeout: float = 120.0) -> bool:
    """Read the tab's list, tell it if its robot was lost, store the new list; returns whether it was told.

    Run it on the event loop once the connect callback has returned (viser sends nothing to a client
    before): the request waits for the browser's answer there (a busy page may take seconds).
    """
    own = process_token()
    try:
        stored = await read_item(client, KEY, timeout)
    except (RuntimeError, TimeoutError):  # the tab left, or its browser keeps no storage
        return False
    lost, value = handover(stored, own)
    if lost:
        notify(LOST_TITLE, LOST_BODY)
    client.local_storage.set_item(KEY, value)
    return lost
