"""What a stranger may do to the server: the Origin check of every request, and the GUI guard.

**Origins.**
Any web page the user visits can open a websocket to ``ws://127.0.0.1:8080``: browsers do not
apply the same-origin policy to websockets, they only say in the ``Origin`` header which page
opened it. viser accepts every handshake, so such a page would get the whole GUI and could steer
the robots. :func:`origin_check` refuses (HTTP 403) every request whose Origin is not the server's
own address or one the operator allowed (``--allow-origin``).

A request without an Origin header is let through: browsers always send one with a websocket
handshake (RFC 6455 section 4.1; a page cannot remove it), so a request without one is not a
page in a browser but a program (a script, ``bench/_viser_client.py``), and a program can send
any Origin it likes anyway: the check defends the user's browser from the pages it visits, not
the server from clients that can reach its port (nothing does; see README, "The app").

viser 1.1 has no option for this and passes its own ``process_request`` to
``websockets.asyncio.server.serve`` inside its server thread. :func:`origin_check` replaces that
function in the websockets module while a ``ViserServer`` is constructed (which returns once it
serves), wrapping viser's ``process_request`` with the check, and says whether it was applied:
the app refuses to serve without it (an upgrade of viser that stops calling ``serve`` this way
fails at start, not silently).

**GUI messages.** viser applies a client's ``GuiUpdateMessage`` by ``setattr`` on the handle's
internal state for *every* key it names (``{"update_cb": 1}`` disconnects a control for good),
casts the value with the type of the current one (a string for a slider raises in the event loop,
any string passes for a dropdown, ``"no"`` is true for a checkbox) and stores it before any
callback can look at it; a zero-byte file upload aimed at any input's uuid replaces its value with
the file. :class:`GuiGuard` takes viser's place as the handler of those messages in one GUI API
(``server.gui`` or ``client.gui``): only ``value`` reaches a handle, and only after the check its
owner registered accepts it; a refused value is sent back to that client as the value in force,
with a notification; disabled controls refuse; uploads are dropped, except those to an upload button the app
allows (:meth:`GuiGuard.allow_upload`): a transfer that names that button in its start and in every part,
declares at most the button's size and sends no more than it declared.
"""

from __future__ import annotations

import contextlib
import functools
import http
import ipaddress
import math
import socket
import threading
from collections.abc import Callable, Iterable, Iterator
from typing import Any
from urllib.parse import urlsplit

import viser
import websockets.asyncio.server
from viser import _messages as vm

from .admission import Gate

__all__ = ["OriginPolicy", "origin_check", "normalize_origin", "is_loopback", "GuiGuard", "Check", "NOTE_LIMIT"]

_LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]")
_WILDCARDS = ("", "0.0.0.0", "::")
_DEFAULT_PORTS = {"http": 80, "https": 443}


def normalize_origin(text: str) -> str:
    """``scheme://host[:port]`` in lower case with the scheme's default port dropped; ValueError if not an origin."""
    try:
        parts = urlsplit(text.strip())
        port = parts.port
    except ValueError:
        parts, port = None, None
    if (
        parts is None
        or parts.scheme not in _DEFAULT_PORTS
        or not parts.hostname
        or parts.path not in ("", "/")
        or parts.query
        or parts.fragment
        or parts.username is not None
    ):
        raise ValueError(f"{text!r} is not an origin; write scheme://host[:port], e.g. http://192.168.1.5:8080")
    host = parts.hostname.lower()
    if ":" in host:
        host = f"[{host}]"
    if port is None or port == _DEFAULT_PORTS[parts.scheme]:
        return f"{parts.scheme}://{host}"
    return f"{parts.scheme}://{host}:{port}"


def is_loopback(host: str) -> bool:
    """Whether every address ``host`` names is a loopback address (only this machine can reach it)."""
    if host in _WILDCARDS:
        return False
    try:
        infos = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM)
    except OSError:
        return False
    return bool(infos) and all(ipaddress.ip_address(str(info[4][0]).split("%")[0]).is_loopback for info in infos)


@functools.lru_cache(maxsize=256)
def _is_address_of_this_machine(ip: str) -> bool:
    """Whether ``ip`` (an IP literal) is an address of this machine: one a socket can bind to."""
    try:
        family = socket.AF_INET6 if ipaddress.ip_address(ip).version == 6 else socket.AF_INET
        with socket.socket(family, socket.SOCK_STREAM) as s:
            s.bind((ip, 0))
    except (OSError, ValueError):
        return False
    return True


class OriginPolicy:
    """Which Origin headers a server listening on ``host`` accepts on ``port``.

    Its own address: ``http://HOST:PORT`` for the host it listens on; for a loopback host also
    127.0.0.1, localhost and [::1]; for a wildcard host (0.0.0.0, ::) the loopback names, this
    machine's host names and any IP address of this machine. Plus every origin in ``allowed``
    (normalized with :func:`normalize_origin`). No Origin at all is accepted (see the module).
    """

    def __init__(self, host: str, allowed: Iterable[str] = ()) -> None:
        self.host = host
        self.allowed = frozenset(normalize_origin(o) for o in allowed)
        self.wildcard = host in _WILDCARDS
        names = {f"[{host}]" if ":" in host else host.lower()}
        if self.wildcard or is_loopback(host):
            names.update(_LOOPBACK_NAMES)
        if self.wildcard:
            names.discard(host)
            for name in (socket.gethostname(), socket.getfqdn()):
                if name:
                    names.add(name.lower())
        self.names = frozenset(names)

    def own(self, port: int) -> list[str]:
        """The server's own origins (the IP addresses a wildcard host also accepts are not listed)."""
        return sorted(f"http://{name}:{port}" for name in self.names)

    def allows(self, origin: str | None, port: int) -> bool:
        if origin is None:
            return True
        try:
            o = normalize_origin(origin)
        except ValueError:
            return False  # "null" (a sandboxed frame, a file:// page) and anything malformed
        if o in self.allowed:
            return True
        parts = urlsplit(o)
        if parts.scheme != "http" or parts.port != port or parts.hostname is None:
            return False
        host = parts.hostname
        name = f"[{host}]" if ":" in host else host
        if name in self.names:
            return True
        if self.wildcard:
            try:
                ipaddress.ip_address(host)
            except ValueError:
                return False  # a host name that is not this machine's own (a DNS-rebinding page)
            return _is_address_of_this_machine(host)
        return False


_SWAP_LOCK = threading.Lock()


def _checking(
    policy: OriginPolicy, port: int, inner: Callable[..., Any] | None, first: Callable[..., Any] | None = None
) -> Callable[..., Any]:
    """A websockets ``process_request`` that refuses a foreign Origin with 403, then asks ``first`` (a response,
    or None to go on), then defers to ``inner``."""

    def process_request(connection: Any, request: Any) -> Any:
        origins = request.headers.get_all("Origin")
        if len(origins) > 1 or not policy.allows(origins[0] if origins else None, port):
            return connection.respond(http.HTTPStatus.FORBIDDEN, "Forbidden: this page's origin may not use the app.\n")
        if first is not None:
            response = first(connection, request)
            if response is not None:
                return response
        return None if inner is None else inner(connection, request)

    return process_request


def _admitting(handler: Callable[..., Any], gate: Gate) -> Callable[..., Any]:
    """A websocket handler that asks ``gate`` for a place first: a refused connection is closed before viser sees it."""

    async def admitted(connection: Any) -> None:
        refusal = gate.enter()
        if refusal is not None:
            await connection.close(refusal.code, refusal.reason)
            return
        try:
            await handler(connection)
        finally:
            gate.leave()

    return admitted


@contextlib.contextmanager
def origin_check(
    policy: OriginPolicy,
    *,
    sock: socket.socket | None = None,
    gate: Gate | None = None,
    respond: Callable[[Any, Any], Any] | None = None,
) -> Iterator[list[int]]:
    """While the block runs, every ``websockets.asyncio.server.serve`` call checks Origin headers with ``policy``.

    Yields a list that gets the port of each server started so: empty after the block means the
    check was not applied (the caller must not serve then). Construct the ``ViserServer`` inside
    the block; it returns once its server thread listens. ``sock``: serve on this listening socket
    (shared by the worker processes of :mod:`smr_viz.app.workers`) instead of binding the host and
    port viser asks for. ``gate``: every websocket asks it for a place before viser sees it
    (:mod:`smr_viz.app.admission`); HTTP requests (the page) are served regardless. ``respond(connection,
    request)``: asked first about every request that passed the check (a response, or None for viser's
    own; the lecturer's sign-in, :mod:`smr_viz.app.classroom`).
    """
    applied: list[int] = []
    with _SWAP_LOCK:
        module = websockets.asyncio.server
        original = module.serve

        def serve(handler: Any, host: Any = None, port: Any = None, *args: Any, **kwargs: Any) -> Any:
            if sock is not None:
                host = port = None
                kwargs["sock"] = sock
                port_number = int(sock.getsockname()[1])
            else:
                port_number = int(port)
            kwargs["process_request"] = _checking(policy, port_number, kwargs.get("process_request"), respond)
            if gate is not None:
                handler = _admitting(handler, gate)
            applied.append(port_number)
            return original(handler, host, port, *args, **kwargs)

        module.serve = serve  # type: ignore[assignment]
        try:
            yield applied
        finally:
            module.serve = original  # type: ignore[assignment]


# ---- the GUI guard ------------------------------------------------------------------------------------
Check = Callable[[Any], Any]
"""Takes the value a client sent, returns the value to store (normalized) or raises ValueError saying why not."""

_MAX_PARTS = 64  # parts of one upload (viser's client sends 512 kB parts)
_MAX_TRANSFERS = 8  # uploads under way at once through one guard
NOTE_LIMIT = 300  # characters of a refusal's notification (a value a client sent is echoed cut)


def _cut(text: str, limit: int = NOTE_LIMIT) -> str:
    return text if len(text) <= limit else f"{text[: limit - 3]}..."


class GuiGuard:
    """The only path from a client's GUI messages to the inputs of one viser GUI API.

    ``notify(client_id, title, body)`` tells a client why its value was refused. Register a
    :data:`Check` for each input with :meth:`check`; an input without one accepts only a value of
    the type it holds. Raises RuntimeError if this viser does not have the internals it replaces
    (the app must not serve unguarded).
    """

    def __init__(self, gui: Any, notify: Callable[[int, str, str], None]) -> None:
        try:
            iface = gui._websock_interface
            self._viser_update = gui._handle_gui_updates
            self._inputs: dict[str, Any] = gui._gui_input_handle_from_uuid
            self._upload_states: dict[str, Any] = gui._current_file_upload_states
            handlers = iface._incoming_handlers
            uploads = (
                (vm.FileTransferStartUpload, gui._handle_file_transfer_start),
                (vm.FileTransferPart, gui._handle_file_transfer_part),
            )
            assert self._viser_update in handlers[vm.GuiUpdateMessage] and isinstance(self._inputs, dict)
            assert all(h in handlers.get(cls, ()) for cls, h in uploads)
        except (AttributeError, AssertionError, KeyError) as e:
            raise RuntimeError(
                f"viser {viser.__version__} does not handle GUI messages as viser 1.1 does, "
                "so smr_viz.app.guard cannot check them; refusing to serve"
            ) from e
        self._iface = iface
        self._notify = notify
        self._checks: dict[str, Check] = {}
        self._viser_start, self._viser_part = (handler for _, handler in uploads)
        self._uploads: dict[str, tuple[int, Callable[[int, str], None] | None]] = {}  # button uuid -> (bytes, refused)
        self._transfers: dict[str, list[Any]] = {}  # transfer uuid -> [button uuid, declared bytes, bytes received]
        iface.unregister_handler(vm.GuiUpdateMessage, self._viser_update)
        iface.register_handler(vm.GuiUpdateMessage, self._on_update)
        for cls, handler in uploads:
            iface.unregister_handler(cls, handler)

    def check(self, handle: Any, check: Check) -> None:
        """Values a client sends for ``handle`` pass ``check`` before they reach it."""
        self._checks[handle._impl.uuid] = check

    def allow_upload(self, handle: Any, max_bytes: int, refused: Callable[[int, str], None] | None = None) -> None:
        """Let files of at most ``max_bytes`` through to the upload button ``handle`` (and to no other input).

        A larger file is refused when its transfer starts, before any of it is kept: the client is told why
        (and ``refused(client_id, why)`` is called) and its progress is closed; a transfer that sends more than
        it declared, or parts naming another input than the one it started for, is dropped."""
        if not self._uploads:
            self._iface.register_handler(vm.FileTransferStartUpload, self._on_upload_start)
            self._iface.register_handler(vm.FileTransferPart, self._on_upload_part)
        self._uploads[handle._impl.uuid] = (int(max_bytes), refused)

    def _on_upload_start(self, client_id: int, message: Any) -> None:
        allowed = self._uploads.get(message.source_component_uuid)
        if allowed is None:
            return  # not an upload button the app has: dropped as before
        limit, refused = allowed
        size, parts = message.size_bytes, message.part_count
        why = ""
        if not (isinstance(size, int) and isinstance(parts, int) and 0 <= parts <= _MAX_PARTS and size >= 0):
            why = "the upload did not say how large it is"
        elif size > limit:
            why = (
                f"{_cut(str(message.filename), 60)!r} is {size / 1e6:.3g} MB; files of at most {limit / 1e6:g} MB "
                "are accepted here"
            )
        elif (parts == 0) != (size == 0) or len(self._transfers) >= _MAX_TRANSFERS:
            why = "the upload was not sent as a browser sends one; try again"
        if why:
            self._iface.queue_message(  # close the client's progress: nothing more is expected of it
                vm.FileTransferPartAck(
                    source_component_uuid=message.source_component_uuid, transfer_uuid=message.transfer_uuid,
                    transferred_bytes=size if isinstance(size, int) else 0,
                    total_bytes=size if isinstance(size, int) else 0,
                )
            )  # fmt: skip
            self._notify(client_id, "File not accepted", _cut(why))
            if refused is not None:
                refused(client_id, why)
            return
        self._transfers[message.transfer_uuid] = [message.source_component_uuid, size, 0]
        self._viser_start(client_id, message)
        self._forget_finished(message.transfer_uuid)

    def _on_upload_part(self, client_id: int, message: Any) -> None:
        transfer = self._transfers.get(message.transfer_uuid)
        if transfer is None or message.source_component_uuid != transfer[0] or not isinstance(message.content, bytes):
            return
        transfer[2] += len(message.content)
        if transfer[2] > transfer[1]:  # more than it declared: drop what came
            del self._transfers[message.transfer_uuid]
            self._upload_states.pop(message.transfer_uuid, None)
            return
        self._viser_part(client_id, message)
        self._forget_finished(message.transfer_uuid)

    def _forget_finished(self, transfer_uuid: str) -> None:
        if transfer_uuid not in self._upload_states:  # finished (or purged by viser when its client left)
            self._transfers.pop(transfer_uuid, None)
        for stale in [t for t in self._transfers if t not in self._upload_states]:
            del self._transfers[stale]

    def checked(self, handle: Any) -> bool:
        return handle._impl.uuid in self._checks

    async def _on_update(self, client_id: int, message: Any) -> None:
        updates = message.updates
        if not isinstance(updates, dict) or "value" not in updates:
            return  # a prop other than value: never from a client
        handle = self._inputs.get(message.uuid)
        if handle is None or handle._impl.removed:
            return
        label = str(getattr(handle, "label", "") or message.uuid)
        if getattr(handle, "disabled", False):
            self._refuse(client_id, handle, f"{label} is disabled right now")
            return
        check = self._checks.get(message.uuid) or _same_type(handle)
        raw = updates["value"]
        try:
            value = check(raw)
        except ValueError as e:
            self._refuse(client_id, handle, str(e))
            return
        except (TypeError, ArithmeticError):  # a check that did not foresee this value: refuse it all the same
            self._refuse(client_id, handle, f"{label}: {raw!r:.40} is not a value this control takes")
            return
        await self._viser_update(client_id, vm.GuiUpdateMessage(message.uuid, {"value": value}))

    def _refuse(self, client_id: int, handle: Any, why: str) -> None:
        impl = handle._impl
        if not impl.is_button:  # the tab shows what it sent: show it the value in force again
            self._iface.queue_message(vm.GuiUpdateMessage(impl.uuid, {"value": impl.value}))
        self._notify(client_id, "Value not accepted", _cut(why))


def _same_type(handle: Any) -> Check:
    current = handle._impl.value
    kind = type(current)

    def check(value: Any) -> Any:
        if kind is float and not isinstance(value, bool) and isinstance(value, (int, float)):
            try:
                v = float(value)
            except OverflowError:
                v = math.nan
            if math.isfinite(v):
                return v
        elif type(value) is kind:
            return value
        raise ValueError(f"{handle.label}: {value!r:.40} is not a value this control takes")

    return check
