"""How the kernels are compiled: numba in nopython mode, cached on disk, or plain Python.

The physics kernels are written as plain scalar Python (``math`` only) so that they
read like the paper's equations and run without numba. When numba is importable (it
is a declared dependency) they are compiled to machine code and cached on disk, per machine, in the
user's cache directory (:func:`kernel_cache_dir`), not in the source tree.
Set ``SMR_VIZ_NO_JIT=1`` to run the same functions as plain Python (slow, but handy
for debugging and for checking that the compiled and interpreted paths agree).

The GIL: a compiled call from Python releases the GIL while it runs (:func:`njit`), so a long
run in one thread does not stall the others; the few functions called many times a second
from a thread that shares the GIL with busy ones keep it (:func:`njit_holding_gil`), because
handing the GIL over and getting it back costs more than such a call (docs/performance.md).
"""

from __future__ import annotations

import functools
import hashlib
import os
import sys
import tempfile
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

_DISABLED = os.environ.get("SMR_VIZ_NO_JIT", "").strip() not in ("", "0")

try:
    if _DISABLED:
        raise ImportError("disabled by SMR_VIZ_NO_JIT")
    import numba as _numba
except ImportError:  # pragma: no cover - exercised with SMR_VIZ_NO_JIT=1
    _numba = None


# numba's on-disk cache stamps a function with the hash of its own source file only, so a
# cached caller (kernels.control.control) keeps running an old callee from another file
# (kernels/bounded.py) after that file is edited. Stamp every compiled function of the core with
# a hash over all of the core's source files instead.
_PKG_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # smr_viz/


@functools.cache
def _package_stamp() -> str:
    h = hashlib.sha256()
    for root, dirs, files in os.walk(_PKG_DIR):
        dirs[:] = sorted(d for d in dirs if d not in ("app", "__pycache__"))
        for name in sorted(files):
            if name.endswith(".py"):
                with open(os.path.join(root, name), "rb") as f:
                    h.update(name.encode() + b"\0" + f.read())
    return h.hexdigest()


def user_cache_dir() -> str:
    """The user's cache directory for smr-viz, as platformdirs has it: $XDG_CACHE_HOME/smr-viz (default
    ~/.cache/smr-viz) on Linux, ~/Library/Caches/smr-viz on macOS, %LOCALAPPDATA%\\smr-viz\\Cache on Windows."""
    if sys.platform == "win32":
        base = os.environ.get("LOCALAPPDATA") or os.path.join(os.path.expanduser("~"), "AppData", "Local")
        return os.path.join(base, "smr-viz", "Cache")
    if sys.platform == "darwin":
        return os.path.join(os.path.expanduser("~/Library/Caches"), "smr-viz")
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    base = xdg if os.path.isabs(xdg) else os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "smr-viz")


@functools.cache
def cache_stamp() -> str:
    """What the compiled kernels depend on: the core's sources, numba's and Python's versions (16 hex digits)."""
    versions = f"{getattr(_numba, '__version__', 'no numba')} {sys.version}"
    return hashlib.sha256((_package_stamp() + versions).encode()).hexdigest()[:16]


def kernel_cache_dir() -> str:
    """Where the compiled kernels of this version of the core are cached on this machine: under
    NUMBA_CACHE_DIR if the user set it (as numba does), else in the user's cache directory
    (:func:`user_cache_dir`), in a directory of its own per :func:`cache_stamp`; never in the source tree."""
    numba_dir = os.environ.get("NUMBA_CACHE_DIR", "").strip()
    if numba_dir:
        return os.path.join(os.path.abspath(numba_dir), f"smr-viz-{cache_stamp()}")
    return os.path.join(user_cache_dir(), cache_stamp())


def _install_package_stamp() -> None:
    from numba.core import caching

    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    if impl is None or not hasattr(impl, "_locator_classes"):  # pragma: no cover - other numba layouts
        return
    stamp = _package_stamp()

    def stamped(base: type) -> type:
        class Locator(base):  # type: ignore[misc, valid-type]
            def get_source_stamp(self) -> object:
                return (super().get_source_stamp(), stamp)

            @classmethod
            def from_function(cls, py_func: Any, py_file: str) -> Any:
                if not os.path.abspath(py_file).startswith(_PKG_DIR + os.sep):
                    return None
                return super().from_function(py_func, py_file)

        Locator.__qualname__ = Locator.__name__ = f"Stamped{base.__name__}"
        return Locator

    class UserCacheLocator(caching.UserWideCacheLocator):  # type: ignore[misc, name-defined]
        """The kernels' own directory of the user's cache (:func:`kernel_cache_dir`)."""

        def __init__(self, py_func: Any, py_file: str) -> None:
            super().__init__(py_func, py_file)
            self._cache_path = os.path.join(kernel_cache_dir(), self.get_suitable_cache_subpath(py_file))

    class TempCacheLocator(caching.UserWideCacheLocator):  # type: ignore[misc, name-defined]
        """The last resort when the user's cache directory is not writable: a directory of this user's in /tmp."""

        def __init__(self, py_func: Any, py_file: str) -> None:
            super().__init__(py_func, py_file)
            user = str(os.getuid()) if hasattr(os, "getuid") else "user"
            base = os.path.join(tempfile.gettempdir(), f"smr-viz-{user}", cache_stamp())
            self._cache_path = os.path.join(base, self.get_suitable_cache_subpath(py_file))

    # NUMBA_CACHE_DIR if set, else the user's cache directory, else /tmp: every one carries the stamp.
    impl._locator_classes[:0] = [
        stamped(caching.UserProvidedCacheLocator),
        stamped(UserCacheLocator),
        stamped(TempCacheLocator),
    ]


if _numba is not None:
    _install_package_stamp()


def njit(fn: F) -> F:
    """Compile ``fn`` in nopython mode with an on-disk cache (identity without numba).

    ``nogil``: a call from Python releases the GIL while it runs, so a long ``run_steps`` in one
    thread (a sweep, a fast-forward) does not stall the app's other simulation loops and viser's
    event loop (the kernels touch no Python objects). ``fastmath`` stays off: results must be
    bit-identical from run to run and match the reference implementation.
    """
    if _numba is None:
        return fn
    return _numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")(fn)  # type: ignore[no-any-return]


def njit_holding_gil(fn: F) -> F:
    """Like :func:`njit`, but a call from Python keeps the GIL (``nogil=False``).

    For short calls from a thread that shares the GIL with busy ones (the app's per-frame steps and
    array work): releasing the GIL hands it to a waiting thread, and getting it back waits until that
    thread lets go, up to the interpreter's switch interval (5 ms).
    """
    if _numba is None:
        return fn
    return _numba.njit(cache=True, nogil=False, fastmath=False, error_model="numpy")(fn)  # type: ignore[no-any-return]


def njit_inline(fn: F) -> F:
    """Like :func:`njit`, and inlined into its compiled callers by numba (``inline="always"``).

    For the small kernels called per right-hand-side evaluation: a compiled call that passes
    arrays costs an out-of-line call plus atomic reference-count updates of each array (shared
    between the threads of :func:`smr_viz.kernels.batch.run_batch`); inlined, neither remains. The
    function stays callable from Python as usual. Costs compile time at every call site, so
    keep the number of call sites small.
    """
    if _numba is None:
        return fn
    return _numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy", inline="always")(fn)  # type: ignore[no-any-return]


def _has_nrt_option() -> bool:
    try:
        from numba.core.cpu import CPUTargetOptions
    except ImportError:  # pragma: no cover - other numba layouts
        return False
    return hasattr(CPUTargetOptions, "_nrt")


def njit_stepper(fn: F) -> F:
    """Like :func:`njit`, without numba's reference counting (``_nrt=False``), for the step loops.

    The inlined right-hand side binds its array arguments afresh at every stage; with the
    runtime on, each binding is an atomic reference-count update. A function
    compiled this way must not allocate (numba refuses to compile it if it does): the step loops
    take their scratch arrays from the caller. Plain :func:`njit` where numba lacks the option.
    """
    if _numba is None:
        return fn
    if not _has_nrt_option():  # pragma: no cover - other numba versions
        return njit(fn)
    return _numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy", _nrt=False)(fn)  # type: ignore[no-any-return]


def njit_parallel(fn: F) -> F:
    """Like :func:`njit`, with ``prange`` loops run in parallel threads."""
    if _numba is None:
        return fn
    return _numba.njit(cache=True, nogil=True, parallel=True, fastmath=False, error_model="numpy")(fn)  # type: ignore[no-any-return]


# Inside compiled code numba recognises ``numba.prange`` itself; outside it is ``range``.
prange: Callable[..., range] = _numba.prange if _numba is not None else range
