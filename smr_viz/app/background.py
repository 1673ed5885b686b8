"""One background thread for the app's heavy analyses (region of attraction, Table 2, sigma locus, phase portrait).

A region-of-attraction map is 1681 robots for 5 s: seconds of computing. Done in the thread that steps
every robot, it would stall them all; done with numba's parallel threads, it would take both cores
from the running robots. So every analysis of every client runs here, in one thread that

- computes with one numba thread (``numba.set_num_threads(1)`` is per thread), so the other core stays
  free for the stepping thread and viser's event loop;
- runs at a lower scheduling priority (its own nice value, Linux): when both want the CPU, the
  robots win;
- runs one job at a time, in the order asked, each in chunks that report their progress and
  between which a superseded or cancelled job stops (a job asked again while it waits or runs, e.g.
  while a student drags sigma, is replaced by the newest);
- keeps the last results by key, so that many clients asking for the same analysis (every new tab's
  default gains) compute it once.

Jobs and results are plain callables; the GUI is told through the callbacks given with a job, which
run in this thread (viser's GUI setters may be called from any thread). The thread exits when idle.

This module does not import viser.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
import traceback
from collections import OrderedDict
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Cancelled", "Job", "Worker", "WORKER", "NICE"]

NICE = 10  # the worker thread's nice value (0 is normal, 19 the lowest priority)
CACHE = 64  # results kept


class Cancelled(Exception):
    """Raised inside a job (by its ``progress`` callback) when the job was superseded or cancelled."""


Progress = Callable[[float], None]


@dataclass
class Job:
    """An analysis to run: ``run(progress)`` computes the result, calling ``progress(fraction)`` between
    chunks (which raises :class:`Cancelled` if the job is no longer wanted); ``done(result)`` or
    ``failed(message)`` is called with the outcome, ``progress_cb(fraction)`` with each step."""

    owner: object
    kind: str
    key: Hashable
    run: Callable[[Progress], Any]
    done: Callable[[Any], None]
    failed: Callable[[str], None] = lambda message: None
    progress_cb: Callable[[float], None] = lambda fraction: None
    cancelled: bool = False
    submitted: float = field(default_factory=time.perf_counter)


class Worker:
    """The background thread and its queue (module docstring)."""

    def __init__(self, nice: int = NICE, cache: int = CACHE) -> None:
        self._nice = nice
        self._cache_size = cache
        self._cond = threading.Condition()
        self._queue: OrderedDict[tuple[object, str], Job] = OrderedDict()  # waiting, by (owner, kind)
        self._running: Job | None = None
        self._results: OrderedDict[tuple[str, Hashable], Any] = OrderedDict()
        self._thread: threading.Thread | None = None
        self.threads: set[int] = set()  # idents of the threads jobs ran in (tests: never the stepping thread)
        self.completed = 0

    # ---- any thread ----------------------------------------------------------------------------------------
    def submit(self, job: Job) -> bool:
        """Queue ``job`` (a waiting or running job of the same owner and kind is superseded). A result already
        computed for its key is handed to ``job.done`` at once, here; returns whether it was."""
        with self._cond:
            hit = self._results.get((job.kind, job.key), _MISSING)
            old = self._queue.pop((job.owner, job.kind), None)
            if old is not None:
                old.cancelled = True
            run = self._running
            if run is not None and run.owner is job.owner and run.kind == job.kind and run.key != job.key:
                run.cancelled = True
            if hit is not _MISSING:
                self._results.move_to_end((job.kind, job.key))
            elif not (run is not None and run.owner is job.owner and run.kind == job.kind and run.key == job.key):
                self._queue[(job.owner, job.kind)] = job
                if self._thread is None:
                    self._thread = threading.Thread(target=self._loop, name="sim-analysis", daemon=True)
                    self._thread.start()
                self._cond.notify()
        if hit is not _MISSING:
            job.done(hit)
            return True
        return False

    def cancel(self, owner: object) -> None:
        """Drop every job of ``owner`` (its client left)."""
        with self._cond:
            for k in [k for k in self._queue if k[0] is owner]:
                self._queue.pop(k).cancelled = True
            if self._running is not None and self._running.owner is owner:
                self._running.cancelled = True

    def busy(self, owner: object | None = None) -> bool:
        """Whether a job (of ``owner``) waits or runs."""
        with self._cond:
            jobs = [*self._queue.values(), *([self._running] if self._running else [])]
            return any(owner is None or j.owner is owner for j in jobs if not j.cancelled)

    def cached(self, kind: str, key: Hashable) -> Any:
        with self._cond:
            return self._results.get((kind, key), None)

    # ---- the worker thread --------------------------------------------------------------------------------------
    def _lower_priority(self) -> None:
        try:
            import numba

            numba.set_num_threads(1)
        except (ImportError, ValueError):  # pragma: no cover - numba without threads
            pass
        if hasattr(os, "setpriority"):
            with contextlib.suppress(OSError, AttributeError):
                os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), self._nice)

    def _loop(self) -> None:
        self._lower_priority()
        self.threads.add(threading.get_ident())
        while True:
            with self._cond:
                while not self._queue:
                    if not self._cond.wait(timeout=5.0) and not self._queue:
                        self._thread = None
                        return
                _, job = self._queue.popitem(last=False)
                self._running = job
            self._run(job)
            with self._cond:
                self._running = None

    def _run(self, job: Job) -> None:
        def progress(fraction: float) -> None:
            if job.cancelled:
                raise Cancelled
            job.progress_cb(min(1.0, max(0.0, float(fraction))))
            time.sleep(0)  # between chunks: let the other threads have the GIL

        try:
            result = job.run(progress)
        except Cancelled:
            return
        except Exception as e:  # report it where the result would show; the app runs on
            if not job.cancelled:
                try:
                    job.failed(f"{type(e).__name__}: {e}")
                except Exception:
                    traceback.print_exc()
            return
        with self._cond:
            self._results[(job.kind, job.key)] = result
            while len(self._results) > self._cache_size:
                self._results.popitem(last=False)
            self.completed += 1
        if not job.cancelled:
            try:
                job.done(result)
            except Exception:  # a view that failed to show a result: say so on the console, keep serving
                traceback.print_exc()


_MISSING = object()
WORKER = Worker()
