"""One wake-up of viser's event loop per pass of the stepping thread, not one per robot.

Each robot's frame is drawn in one ``atomic()`` block of its client, so that the poses, plot
data and status of a frame go out in one window. Ending a block wakes viser's event loop from
the stepping thread (``call_soon_threadsafe``: a write to its self-pipe, then a pass of its
selector), so 30 tabs at 60 frames per second made 1800 cross-thread wake-ups a second. Here
the block of a client opened in a pass of the stepping thread (:func:`~smr_viz.app.loop.defer_to_pass_end`)
stays open until the pass has drawn every robot due; then all the blocks of the pass are closed
and the event loop is woken once, to send every client's window.

It closes a block as viser's ``atomic_end`` does (the counter under the buffer's lock) and leaves
the wake to the one callback; with a viser whose message buffers differ, or outside a pass, each
block is the client's own ``atomic()``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import Any

from .loop import defer_to_pass_end

__all__ = ["WakeBatch"]


def _buffer_of(client: Any) -> Any:
    """The client's message buffer, if it has the internals a batched block needs (else None)."""
    try:
        buffer = client._websock_connection.get_message_buffer()
        for name in ("atomic_start", "atomic_end", "buffer_lock", "event_loop", "message_event"):
            getattr(buffer, name)
        if not isinstance(buffer.atomic_counter, int):
            return None
    except AttributeError:
        return None
    return buffer


def _set_all(events: list[Any]) -> None:
    for event in events:
        event.set()


class WakeBatch:
    """The atomic blocks of one viser server's clients, closed together at the end of each pass."""

    def __init__(self) -> None:
        self._held: list[Any] = []  # buffers whose block is open until the pass ends (stepping thread only)
        self.wakes = 0  # wake-ups sent (tests, diagnostics)

    def atomic(self, client: Any) -> Callable[[], contextlib.AbstractContextManager[None]]:
        """What Session draws a frame in: ``client.atomic`` made to end with the pass."""
        buffer = _buffer_of(client)
        if buffer is None:
            return client.atomic

        @contextlib.contextmanager
        def block() -> Iterator[None]:
            if any(b is buffer for b in self._held):  # opened earlier in this pass, still open
                yield
                return
            buffer.atomic_start()
            try:
                yield
            finally:
                if defer_to_pass_end(self._release):  # in a pass (the stepping thread): the pass closes it
                    self._held.append(buffer)
                else:
                    buffer.atomic_end()  # not in a pass: close it now, as viser would

        return block

    def _release(self) -> None:
        held, self._held = self._held, []
        wake: dict[Any, list[Any]] = {}
        for buffer in held:
            with buffer.buffer_lock:
                buffer.atomic_counter -= 1
                if buffer.atomic_counter == 0:
                    wake.setdefault(buffer.event_loop, []).append(buffer.message_event)
        for loop, events in wake.items():
            try:
                loop.call_soon_threadsafe(_set_all, events)
                self.wakes += 1
            except RuntimeError:  # the server's event loop is closed (it stopped)
                pass
