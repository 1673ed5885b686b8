"""The kernels the live app runs on: interpreted from the first second, compiled as soon as they are loaded.

On a cold start (an empty kernel cache: a fresh install, or an edited core) numba compiled 20-40 s of
kernels before the page was served. Now :meth:`LiveKernels.start` (called by ``App.start``) returns at
once and every robot runs on the interpreted kernels (:func:`smr_viz.kernels.backend.interpreted`, the
same source, bit for bit the same results; ~170 us per RK4 step, so one robot keeps real time at
dt = 1 ms) with the per-frame array helpers on numpy (:func:`smr_viz.arrays.use_compiled`). A loader
thread, meanwhile:

1. if this version's entry-point file is missing from the kernel cache (:func:`smr_viz.kernels._jit.kernel_cache_dir`),
   runs ``python -m smr_viz.app.warm`` in a background process at a lower priority: it compiles every
   kernel the app calls into numba's cache by running a robot headless through the app's views, and
   writes the file (the argument types each entry point was called with);
2. loads every entry point for those argument types from the cache (numba's ``Dispatcher.compile`` of a
   cached signature compiles nothing), then publishes the compiled kernels. Each robot's loop switches
   to them at its next step boundary (``SimLoop``), and the array helpers switch.

The stepping thread never waits for the compile nor for the loading: until the compiled kernels are
published it keeps stepping on the interpreted ones. A warm start (the file is there) skips step 1.
One process-wide instance, :data:`LIVE`: the compiled kernels are process-wide (numba's dispatchers).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from typing import Any

from .. import arrays
from ..kernels import backend as _backend
from ..kernels.backend import Backend
from ..kernels.record import KernelParams

__all__ = [
    "LiveKernels",
    "LIVE",
    "ENTRY_FILE",
    "ANALYSIS_ENTRY_POINTS",
    "app_stamp",
    "entry_points",
    "save_signatures",
    "load_signatures",
]


def app_stamp(here: str | None = None) -> str:
    """What the warm-up's coverage depends on besides the core (which the kernel cache directory is named by): the
    app's own sources (the .py files in ``here``, default this package), whose views and analyses make the calls
    it records (12 hex digits)."""
    h = hashlib.sha256()
    here = here or os.path.dirname(os.path.abspath(__file__))
    for name in sorted(os.listdir(here)):
        if name.endswith(".py"):
            with open(os.path.join(here, name), "rb") as f:
                h.update(name.encode() + b"\0" + f.read())
    return h.hexdigest()[:12]


# In the kernel cache directory: the entry points' signatures, as plain data. Named by the app's sources too: an
# app that calls a kernel with new argument types (a new view, a new analysis) runs the warm-up again rather than
# compile in the server.
ENTRY_FILE = f"entry-points-{app_stamp()}.json"


# the kernels the Analysis panel's background work calls besides the backend's (smr_viz.analysis: the region's
# batch, Table 2's closed-loop rates); the warm-up runs those analyses, so the loader loads them too
ANALYSIS_ENTRY_POINTS = ("run_batch", "closed_loop_rates")


def entry_points() -> dict[str, Any]:
    """Every compiled function the app calls from Python, by name: the compiled backend's, the analyses' and the
    array helpers'."""
    from ..kernels.interpreted import compiled_kernels

    compiled = _backend.compiled()
    found = {f"kernels.{n}": getattr(compiled, n) for n in _backend.ENTRY_POINTS}
    kernels = compiled_kernels()
    found.update({f"kernels.{n}": getattr(kernels, n) for n in ANALYSIS_ENTRY_POINTS})
    found.update({f"arrays.{n}": getattr(arrays.COMPILED, n) for n in vars(arrays.COMPILED)})
    return {name: fn for name, fn in found.items() if hasattr(fn, "signatures")}  # none without numba


_SCALARS = ("boolean", "float64", "float32", "int64", "int32", "uint64", "uint32", "uint8", "intp")


def _describe(t: Any) -> dict[str, Any]:
    """A numba argument type as plain data (arrays, the scalars above, the kernels' parameter record)."""
    from numba import types

    if isinstance(t, types.Array):
        return {"array": str(t.dtype), "ndim": t.ndim, "layout": t.layout, "readonly": not t.mutable}
    if isinstance(t, types.BaseNamedTuple) and getattr(t, "instance_class", None) is KernelParams:
        return {"record": "KernelParams"}
    name = "boolean" if isinstance(t, types.Boolean) else str(t)
    if name in _SCALARS:
        return {"scalar": name}
    raise TypeError(f"an argument type the entry-points file cannot describe: {t}")


def _rebuild(d: Any) -> Any:
    """The numba type :func:`_describe` described; ValueError for anything else (the file is then rebuilt)."""
    import numba
    import numpy as np
    from numba import types

    if not isinstance(d, dict):
        raise ValueError("not a type description")
    if set(d) == {"scalar"} and d["scalar"] in _SCALARS:
        return getattr(types, d["scalar"])
    if set(d) == {"record"} and d["record"] == "KernelParams":
        return numba.typeof(_sample_params())
    if set(d) == {"array", "ndim", "layout", "readonly"}:
        dtype, ndim, layout, readonly = d["array"], d["ndim"], d["layout"], d["readonly"]
        if dtype not in _SCALARS or dtype == "boolean" or layout not in ("C", "F", "A"):
            raise ValueError("not an array type of the kernels")
        if not (isinstance(ndim, int) and 0 < ndim <= 4 and isinstance(readonly, bool)):
            raise ValueError("not an array type of the kernels")
        return types.Array(numba.from_dtype(np.dtype(dtype)), ndim, layout, readonly=readonly)
    raise ValueError("not a type description")


def _sample_params() -> KernelParams:
    from ..model import kernel_params
    from ..params import Gains, RobotParams, SimConfig

    # built on the interpreted kernels: reading the file compiles and loads nothing
    return kernel_params(RobotParams(), Gains(), SimConfig(), kernels=_backend.interpreted())


def save_signatures(path: str) -> int:
    """Write the argument types every entry point has been called with so far to ``path`` (JSON, atomically);
    returns how many there are."""
    sigs = {name: [[_describe(t) for t in sig] for sig in fn.signatures] for name, fn in entry_points().items()}
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(sigs, f, indent=1, sort_keys=True)
    os.replace(tmp, path)
    return sum(len(v) for v in sigs.values())


def _read_signatures(path: str) -> dict[str, list[Any]] | None:
    """The signatures in ``path`` as numba types; None when it is missing or not what save_signatures writes
    (then it is built again). Only entry points of this app and argument types of its kernels are read back."""
    try:
        with open(path, encoding="utf-8") as f:
            raw = json.load(f)
    except FileNotFoundError:
        return None
    except (OSError, ValueError):  # a truncated or foreign file: build it again
        return None
    if not isinstance(raw, dict):
        return None
    known = entry_points()
    try:
        return {
            name: [tuple(_rebuild(t) for t in sig) for sig in sigs]
            for name, sigs in raw.items()
            if name in known and isinstance(sigs, list) and all(isinstance(sig, list) for sig in sigs)
        }
    except (ValueError, TypeError):
        return None


def load_signatures(sigs: dict[str, list[Any]]) -> int:
    """Load every entry point for the argument types in ``sigs`` (from numba's cache where it has them, else
    compiled here); returns how many had to be compiled here (0 when the cache was complete)."""
    points = entry_points()
    missed = 0
    for name, fn in points.items():
        have = set(fn.signatures)
        for sig in sigs.get(name, ()):
            if tuple(sig) in have:  # already loaded in this process (no call to a dispatcher that may refuse it)
                continue
            before = sum(fn.stats.cache_misses.values())
            fn.compile(sig)
            missed += sum(fn.stats.cache_misses.values()) - before
    return missed


class LiveKernels:
    """Which kernels the live app's robots run on now (:attr:`backend`), and the loader that brings the compiled ones.

    ``command``: how to run the compiling process (default ``python -m smr_viz.app.warm OUT``; OUT is
    appended). ``start``/``stop`` are counted: the compiling process is stopped when the last app stops.
    """

    def __init__(self, command: list[str] | None = None) -> None:
        self._command = command or [sys.executable, "-m", "smr_viz.app.warm"]
        self._lock = threading.Lock()
        self._users = 0
        self._backend: Backend | None = None  # None: compiled (no app asked for the interpreted start)
        self._state = "compiled"
        self._error = ""
        self._proc: subprocess.Popen[bytes] | None = None
        self._thread: threading.Thread | None = None
        self._stopping = threading.Event()
        self.ready = threading.Event()  # set once the compiled kernels are published
        self.started_at = 0.0
        self.ready_after: float | None = None  # s from start() to the compiled kernels, once they are in
        self.compiled_here = 0  # signatures the loader compiled itself (the cache lacked them)

    @property
    def backend(self) -> Backend:
        """The kernels a robot should step on now (read at every step boundary)."""
        b = self._backend
        return b if b is not None else _backend.compiled()

    @property
    def state(self) -> str:
        """``compiled``, ``compiling`` (the background process runs), ``loading`` (from the cache) or ``failed``."""
        return self._state

    def note(self) -> str:
        """'' on the compiled kernels, else one line for a status line saying what the robots run on and why."""
        state = self._state
        if state == "compiled":
            return ""
        if state == "failed":
            return f"interpreted kernels (slower): the compiled ones could not be built ({self._error})"
        if state == "compiling":
            return "interpreted kernels while the compiled ones are built (the first start of this version on this machine)"
        return "interpreted kernels while the compiled ones are loaded"

    def start(self) -> None:
        """Serve on the interpreted kernels until the compiled ones are loaded (at once if they already are)."""
        with self._lock:
            self._users += 1
            if self.ready.is_set() or self._thread is not None:
                return
            if not _has_numba():  # SMR_VIZ_NO_JIT=1 or no numba: the "compiled" kernels are the plain functions
                self.ready.set()
                self.ready_after = 0.0
                return
            self._backend = _backend.interpreted()
            arrays.use_compiled(False)
            path = self._entry_file()
            self._state = "loading" if os.path.exists(path) else "compiling"
            self._stopping.clear()
            self.started_at = time.perf_counter()
            self._thread = threading.Thread(target=self._run, args=(path,), name="kernel-loader", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        """One app fewer; with none left, stop a compiling process (the kernels compiled so far stay cached)."""
        with self._lock:
            self._users = max(0, self._users - 1)
            if self._users > 0:
                return
            self._stopping.set()
            proc = self._proc
            thread = self._thread
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:  # pragma: no cover - a compiler that ignores SIGTERM
                proc.kill()
                proc.wait()
        if thread is not None:
            thread.join(timeout=30)

    @staticmethod
    def _entry_file() -> str:
        from ..kernels._jit import kernel_cache_dir

        return os.path.join(kernel_cache_dir(), ENTRY_FILE)

    def _run(self, path: str) -> None:
        try:
            sigs = _read_signatures(path)
            if sigs is None:
                self._state = "compiling"
                # one compiling process per cache: the other servers of this machine (the workers of one
                # server.py, or the servers of a hall) wait for it and then load what it wrote
                with _one_at_a_time(path + ".lock", self._stopping) as mine:
                    if not mine:  # stopped while waiting
                        return
                    sigs = _read_signatures(path)
                    if sigs is None:
                        self._compile(path)
                        if self._stopping.is_set():
                            return
                        sigs = _read_signatures(path)
                if sigs is None:
                    raise RuntimeError(f"the compiling process wrote no readable {ENTRY_FILE}")
            self._state = "loading"
            self.compiled_here = load_signatures(sigs)
            compiled = _backend.compiled()
            with self._lock:
                arrays.use_compiled(True, loaded_only=True)  # never a compile in the stepping thread
                self._backend = compiled  # the loops switch at their next step boundary
                self._state = "compiled"
                self.ready_after = time.perf_counter() - self.started_at
                self.ready.set()
        except Exception as e:  # stay on the interpreted kernels and say why
            self._error = f"{type(e).__name__}: {e}"[:300]
            self._state = "failed"
            sys.stderr.write(f"smr-viz: the compiled kernels are not available, running interpreted: {self._error}\n")
        finally:
            with self._lock:
                self._thread = None
                self._proc = None

    def _compile(self, path: str) -> None:
        with self._lock:
            if self._stopping.is_set():
                return
            self._proc = proc = subprocess.Popen(
                [*self._command, path], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
            )
        _, err = proc.communicate()
        if proc.returncode != 0 and not self._stopping.is_set():
            last = err.decode(errors="replace").strip().splitlines()[-1:] or [f"exit status {proc.returncode}"]
            raise RuntimeError(f"the compiling process failed: {last[0]}")


@contextlib.contextmanager
def _one_at_a_time(lock_path: str, stopping: threading.Event, poll: float = 0.2) -> Iterator[bool]:
    """Hold an exclusive lock on ``lock_path`` (yields True), waiting while another process holds it; yields
    False if ``stopping`` is set while waiting. Without POSIX file locks (Windows) it does not wait."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield True
        return
    os.makedirs(os.path.dirname(lock_path), exist_ok=True)
    with open(lock_path, "a+b") as f:
        while True:
            try:
                fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if stopping.wait(poll):
                    yield False
                    return
        try:
            yield True
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def _has_numba() -> bool:
    from ..kernels import _jit

    return _jit._numba is not None


LIVE = LiveKernels()
