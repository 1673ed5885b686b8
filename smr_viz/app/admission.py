"""Who gets a place on a server: a limit on the clients served at once, and a fair spread over worker processes.

A server that takes every tab slows every robot once the machine is full; past ``max_clients``
a new tab is told so instead (:data:`FULL_CODE`, with a reason the page shows), and the ones
already served keep their pace. With several worker processes on one listening socket
(:mod:`smr_viz.app.workers`) the kernel hands a connection to whichever worker accepts it first,
blind to how many robots each one steps; a worker that holds :data:`SPREAD` more clients than
the least loaded one passes the tab on (:data:`ELSEWHERE_CODE`, no reason: viser's page reconnects
at once, silently, and lands on a worker again). A :class:`Gate` decides per websocket, from the
seat counts of all workers; :func:`smr_viz.app.guard.origin_check` asks it before viser sees the
connection and tells it when the connection ends.

The counts are shared memory written by every worker (``multiprocessing.Array``) or a plain list
for one process; a seat holds the number of connections its worker serves, or :data:`NOT_SERVING`
while the worker starts or after it died. This module does not import viser.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import MutableSequence
from dataclasses import dataclass
from typing import Any

__all__ = ["Gate", "Refusal", "FULL_CODE", "ELSEWHERE_CODE", "NOT_SERVING", "SPREAD", "full_reason"]

FULL_CODE = 1002  # viser's page shows the close reason of a 1002 as a notification ("Connection rejected: ...")
ELSEWHERE_CODE = 1013  # "try again later": the page reconnects at once and shows nothing
NOT_SERVING = -1
SPREAD = 2  # a worker passes a new tab on when it holds this many more than the least loaded worker
_REASON_BYTES = 123  # the longest close reason a websocket frame carries


@dataclass(frozen=True)
class Refusal:
    """Why a websocket was not given a place: the close code and the reason sent with it."""

    code: int
    reason: str


def full_reason(limit: int) -> str:
    """The close reason a tab gets from a full server (shown by viser's page; at most 123 bytes)."""
    text = f"Server full: all {limit} places are taken (--max-clients). This tab retries every second."
    return text.encode()[:_REASON_BYTES].decode(errors="ignore")


class Gate:
    """The places of one server process (``index``) among the ``seats`` of all the workers on its socket.

    ``max_clients`` is the limit for all of them together (None: no limit). :meth:`enter` takes a
    place or says why not; every successful :meth:`enter` is paired with one :meth:`leave`.
    ``lock`` guards the read-modify-write of the counts (the ``multiprocessing.Array``'s own lock
    when they are shared between processes).
    """

    def __init__(
        self,
        max_clients: int | None = None,
        seats: MutableSequence[int] | None = None,
        index: int = 0,
        lock: Any = None,
    ) -> None:
        if max_clients is not None and (isinstance(max_clients, bool) or not isinstance(max_clients, int)):
            raise ValueError(f"max_clients = {max_clients!r} is not allowed; give a whole number >= 1 or None")
        if max_clients is not None and max_clients < 1:
            raise ValueError(f"max_clients = {max_clients} is not allowed; give a whole number >= 1 or None")
        self.max_clients = max_clients
        self.seats: MutableSequence[int] = seats if seats is not None else [NOT_SERVING]
        if not 0 <= index < len(self.seats):
            raise ValueError(f"index = {index} is not a seat of {len(self.seats)} workers")
        self.index = index
        self._lock = lock if lock is not None else threading.Lock()
        self.refused_full = 0  # tabs told the server is full (diagnostics, benchmarks)
        self.passed_on = 0  # tabs passed on to a less loaded worker

    def _locked(self) -> Any:
        return self._lock if hasattr(self._lock, "__enter__") else contextlib.nullcontext()

    def open(self) -> None:
        """This process serves from now on (its seat counts 0 clients)."""
        with self._locked():
            self.seats[self.index] = 0

    def close(self) -> None:
        """This process stops serving (its seat no longer counts)."""
        with self._locked():
            self.seats[self.index] = NOT_SERVING

    @property
    def served(self) -> int:
        """Connections this process serves now."""
        return max(0, int(self.seats[self.index]))

    @property
    def total(self) -> int:
        """Connections all the serving workers serve now."""
        return sum(max(0, int(n)) for n in list(self.seats))

    def enter(self) -> Refusal | None:
        """Take a place for a new connection, or return why it gets none."""
        with self._locked():
            counts = [int(n) for n in list(self.seats)]
            mine = max(0, counts[self.index])
            serving = [n for i, n in enumerate(counts) if n >= 0 or i == self.index]
            total = sum(max(0, n) for n in serving)
            if self.max_clients is not None and total >= self.max_clients:
                self.refused_full += 1
                return Refusal(FULL_CODE, full_reason(self.max_clients))
            if len(serving) > 1 and mine >= min(max(0, n) for n in serving) + SPREAD:
                self.passed_on += 1
                return Refusal(ELSEWHERE_CODE, "")
            self.seats[self.index] = mine + 1
        return None

    def leave(self) -> None:
        """A connection that had a place has ended."""
        with self._locked():
            n = int(self.seats[self.index])
            if n > 0:
                self.seats[self.index] = n - 1
