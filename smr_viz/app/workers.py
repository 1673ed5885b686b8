"""Every core: the tabs' robots spread over worker processes that share one listening socket.

One process steps its robots and serializes their messages under one GIL, so it uses one core
however many the machine has. A :class:`Supervisor` binds the server's address once and starts
``workers`` processes; each runs a whole :class:`~smr_viz.app.app.App` (its own viser server,
its own stepping thread, its own robots) on that one socket, as gunicorn and uvicorn ``--workers``
do. The page viser serves is static and each websocket is one tab's session, so any worker can
take any request: the kernel hands each new connection to whichever worker accepts it first, and
the workers' :class:`~smr_viz.app.admission.Gate` keeps their loads within
:data:`~smr_viz.app.admission.SPREAD` of each other and all of them below ``max_clients``
(their seat counts are shared memory).

One socket rather than one per worker with ``SO_REUSEPORT``: the address is bound once (viser
moves to the next port when its own is taken, which would split the workers over two ports), a
restarted worker needs no new bind, and a connection waiting while a worker dies is taken by
another one instead of being reset with that worker's own queue.

The supervisor watches its workers: one that dies is started again (after a pause that grows if
it keeps dying at once). Its tabs lose their websocket; viser's page reconnects by itself, gets a
fresh robot from a worker that runs, and is told why (:mod:`smr_viz.app.tabs`); the tabs of the
other workers notice nothing. Workers are started with ``spawn`` (a fresh interpreter: nothing of
the supervisor's threads or locks is inherited) and stop when the supervisor tells them to, when
it is gone, or on SIGTERM; they ignore SIGINT (Ctrl-C reaches the whole process group, and the
supervisor stops them in order).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import multiprocessing.connection
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from ..designsweep.heatmap import SweepResult
from ..scenarios import Scenario
from .admission import NOT_SERVING, Gate

__all__ = ["WorkerConfig", "Supervisor", "listening_socket", "default_workers", "MAX_WORKERS", "PER_WORKER"]

MAX_WORKERS = 64
PER_WORKER = 20  # server.py's default --max-clients per worker (README, "A classroom": what one worker holds)
START_TIMEOUT = 600.0  # s for a worker to serve (the first start on a machine compiles the kernels)
_BACKOFF = (0.0, 1.0, 2.0, 5.0, 10.0, 30.0)  # s before restarting a worker that died within 10 s of its start


def default_workers() -> int:
    """One worker per core this process may run on (at most 8)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    return max(1, min(cores, 8))


@dataclass(frozen=True)
class WorkerConfig:
    """What every worker's App is made with (pickled to the worker processes)."""

    host: str
    scenario: Scenario
    scenarios: tuple[Scenario, ...] = ()
    allow_origins: tuple[str, ...] = ()
    cheap_lighting: bool = False
    plot_hz: float = 10.0
    max_clients: int | None = None
    sweeps: tuple[tuple[str, SweepResult], ...] = ()  # read and checked by server.py, by name


def listening_socket(host: str, port: int, *, tries: int = 1000) -> socket.socket:
    """A TCP socket listening on ``host``:``port``, or on the next free port as viser does (port 0: any free one)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    last: OSError | None = None
    for p in [0] if port == 0 else range(port, min(port + tries, 65536)):
        try:
            return socket.create_server((host, p), family=family, backlog=512)
        except OSError as e:
            last = e
    raise OSError(f"no free port from {port} on {host}: {last}")


def _worker_main(
    config: WorkerConfig, sock: socket.socket, seats: Any, index: int, conn: multiprocessing.connection.Connection
) -> None:
    """A worker process: serve the App on the shared socket until told to stop (or the supervisor is gone)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    from .app import App

    parent = os.getppid()
    gate = Gate(config.max_clients, seats, index, lock=seats.get_lock())
    app = App(
        config.host, int(sock.getsockname()[1]), config.scenario, scenarios=config.scenarios,
        allow_origins=config.allow_origins, cheap_lighting=config.cheap_lighting, plot_hz=config.plot_hz,
        sweeps=dict(config.sweeps), sock=sock, gate=gate,
    )  # fmt: skip
    try:
        app.start()
    except Exception as e:
        conn.send(("failed", f"{type(e).__name__}: {e}"))
        raise SystemExit(1) from e
    conn.send(("serving", os.getpid()))
    try:
        while not stop.is_set() and os.getppid() == parent:
            if conn.poll(0.5):
                with contextlib.suppress(EOFError):  # EOF: the supervisor is gone
                    conn.recv()  # the only message is "stop"
                break
    finally:
        app.stop()


@dataclass
class _Worker:
    index: int
    process: Any
    conn: multiprocessing.connection.Connection
    started: float
    pid: int | None = None  # set once it serves
    quick_deaths: int = 0
    restart_at: float | None = None


@dataclass
class WorkerEvent:
    """Something that happened to a worker (the supervisor's log, read by tests and benchmarks)."""

    time: float
    index: int
    what: str  # "serving", "died", "failed", "restarting"
    detail: str = ""
    pid: int | None = None


@dataclass
class _Log:
    events: list[WorkerEvent] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)


class Supervisor:
    """``workers`` App processes on one listening socket: started, watched and restarted.

    Behaves like an :class:`~smr_viz.app.app.App` for server.py: :meth:`start` returns once the
    first worker serves (the others start meanwhile), :attr:`url`, :attr:`port`, :meth:`stop`.
    ``say`` gets one line for each worker that dies or is restarted (stderr by default).
    """

    def __init__(
        self,
        config: WorkerConfig,
        workers: int,
        port: int = 8080,
        *,
        say: Callable[[str], None] | None = None,
    ) -> None:
        if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
            raise ValueError(f"workers = {workers!r} is not allowed; give a whole number in 1..{MAX_WORKERS}")
        self.config = config
        self.scenario = config.scenario
        self.workers = workers
        self.requested_port = port
        self._say = say if say is not None else (lambda line: print(line, file=sys.stderr, flush=True))
        self._ctx = multiprocessing.get_context("spawn")
        self.seats: Any = self._ctx.Array("i", [NOT_SERVING] * workers)
        self.sock: socket.socket | None = None
        self._workers: list[_Worker | None] = [None] * workers
        self._log = _Log()
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None

    # ---- what server.py and the tests read ------------------------------------------------------
    @property
    def port(self) -> int:
        if self.sock is None:
            raise RuntimeError("the supervisor is not running")
        return int(self.sock.getsockname()[1])

    @property
    def url(self) -> str:
        from .app import url_for

        return url_for(self.config.host, self.port)

    @property
    def events(self) -> list[WorkerEvent]:
        with self._log.lock:
            return list(self._log.events)

    def pids(self) -> list[int | None]:
        """The process id of each worker that serves now (None: starting or dead)."""
        return [w.pid if w is not None and w.process.is_alive() else None for w in self._workers]

    def clients(self) -> list[int]:
        """The connections each worker serves now (-1: not serving)."""
        return [int(n) for n in list(self.seats)]

    # ---- life cycle -------------------------------------------------------------------------------
    def start(self, timeout: float = START_TIMEOUT) -> None:
        """Bind the address, start every worker; returns once the first one serves (OSError if none can)."""
        self.sock = listening_socket(self.config.host, self.requested_port)
        try:
            self._spawn(0)
            self._await_first(timeout)
        except BaseException:
            self.stop()
            raise
        for index in range(1, self.workers):
            self._spawn(index)
        self._thread = threading.Thread(target=self._watch, name="smr-viz-supervisor", daemon=True)
        self._thread.start()

    def _await_first(self, timeout: float) -> None:
        worker = self._workers[0]
        assert worker is not None
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if worker.conn.poll(0.2):
                self._message(worker)
                if worker.pid is not None:
                    return
            if not worker.process.is_alive() and not worker.conn.poll(0):
                break
        detail = next((e.detail for e in reversed(self.events) if e.what == "failed"), "")
        raise OSError(f"the first worker did not start serving{': ' + detail if detail else ''}")

    def _spawn(self, index: int) -> None:
        assert self.sock is not None
        mine, theirs = self._ctx.Pipe()
        process = self._ctx.Process(
            target=_worker_main,
            args=(self.config, self.sock, self.seats, index, theirs),
            name=f"smr-viz-worker-{index}",
            daemon=True,
        )
        process.start()
        theirs.close()
        old = self._workers[index]
        self._workers[index] = _Worker(
            index, process, mine, time.monotonic(), quick_deaths=old.quick_deaths if old is not None else 0
        )

    def _record(self, event: WorkerEvent) -> None:
        with self._log.lock:
            self._log.events.append(event)

    def _message(self, worker: _Worker) -> None:
        try:
            kind, value = worker.conn.recv()
        except (EOFError, OSError):
            return
        if kind == "serving":
            worker.pid = int(value)
            self._record(WorkerEvent(time.monotonic(), worker.index, "serving", pid=worker.pid))
        elif kind == "failed":
            self._record(WorkerEvent(time.monotonic(), worker.index, "failed", str(value)))

    def _watch(self) -> None:
        while not self._stopping.is_set():
            live = [w for w in self._workers if w is not None and w.restart_at is None]
            waits: list[Any] = [w.conn for w in live] + [w.process.sentinel for w in live]
            ready = multiprocessing.connection.wait(waits, timeout=0.5) if waits else []
            if self._stopping.is_set():
                return
            for w in live:
                if w.conn in ready:
                    self._message(w)
                if w.process.sentinel in ready or not w.process.is_alive():
                    w.process.join(1.0)  # ended: reap it, for its exit code
                    self._died(w)
            now = time.monotonic()
            for w in self._workers:
                if w is not None and w.restart_at is not None and now >= w.restart_at:
                    self._record(WorkerEvent(now, w.index, "restarting"))
                    self._spawn(w.index)

    def _died(self, worker: _Worker) -> None:
        now = time.monotonic()
        self.seats[worker.index] = NOT_SERVING
        code = worker.process.exitcode
        how = f"was killed by signal {-code}" if code is not None and code < 0 else f"exited with status {code}"
        self._record(WorkerEvent(now, worker.index, "died", how, pid=worker.pid))
        worker.quick_deaths = worker.quick_deaths + 1 if now - worker.started < 10.0 else 0
        pause = _BACKOFF[min(worker.quick_deaths, len(_BACKOFF) - 1)]
        worker.restart_at = now + pause
        worker.conn.close()
        self._say(
            f"smr-viz: worker {worker.index} (pid {worker.pid}) {how}; restarting it"
            + (f" in {pause:g} s" if pause else "")
            + " (its tabs reconnect to a fresh robot on another worker)"
        )

    def stop(self, timeout: float = 10.0) -> None:
        """Stop every worker (each stops its robots and its server) and free the address."""
        self._stopping.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        workers = [w for w in self._workers if w is not None]
        for w in workers:
            with contextlib.suppress(OSError, ValueError):  # gone already
                w.conn.send(("stop", None))
        deadline = time.monotonic() + timeout
        for w in workers:
            w.process.join(max(0.0, deadline - time.monotonic()))
            if w.process.is_alive():
                w.process.terminate()
                w.process.join(2.0)
            if w.process.is_alive():
                w.process.kill()
                w.process.join(2.0)
            w.conn.close()
        self._workers = [None] * self.workers
        for i in range(self.workers):
            self.seats[i] = NOT_SERVING
        if self.sock is not None:
            self.sock.close()
            self.sock = None
