"""Who runs a sweep's chunks: local threads (the default) or a Dask cluster; and the sweep itself.

:class:`LocalThreads` runs chunks side by side in a thread pool of this process (the compiled kernels
release the GIL), one numba thread each (smr_viz.designsweep.chunks says why). :class:`DaskCluster`
sends them to the workers of a ``dask.distributed`` scheduler (``--dask ADDRESS``) or of a LocalCluster
of worker processes it starts on this machine (``--dask local[:N]``); dask and distributed are the
optional extra ``smr-viz[dask]``. Either way the chunk task is :func:`~smr_viz.designsweep.chunks.run_chunk`
with the same plan, so the rows are the same, bit for bit, whatever runs them (the kernels are IEEE-exact:
no fast-math, their own trigonometry; the host-side parts that call LAPACK, the substep rule's
eigenvalues and the aware layer's and the LQR baseline's gains, run in the same code on every worker and
match across machines with the same numpy, scipy and processor family).

Memory of the process that drives the sweep: at most ``in_flight`` chunks' rows at once (the results
not yet written), ``in_flight`` <= DRIVER_MEMORY / (chunk x CHUNK_ROW_BYTES), and one chunk while the
result is assembled; a worker holds one chunk per thread.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import os
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import pyarrow as pa
import pyarrow.parquet as pq

from .chunks import CHUNK_ROW_BYTES, SweepPlan, run_chunk
from .store import ChunkStore

__all__ = [
    "DRIVER_MEMORY",
    "Executor",
    "LocalThreads",
    "DaskCluster",
    "SweepReport",
    "run_sweep",
    "in_flight_for",
    "parse_dask",
    "local_threads",
]

DRIVER_MEMORY = 1_000_000_000  # bytes of rows in flight in the driving process, at most
CONNECT_TIMEOUT = 20.0  # s to reach a scheduler

OnDone = Callable[[int, pa.Table], None]


def local_threads() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def in_flight_for(plan: SweepPlan, threads: int) -> int:
    """Chunks submitted at once: two per thread (none waits for work), within DRIVER_MEMORY."""
    by_memory = DRIVER_MEMORY // max(1, plan.chunk * CHUNK_ROW_BYTES)
    return max(1, min(2 * threads, by_memory))


class Executor(Protocol):
    def run(self, plan: SweepPlan, todo: Sequence[int], on_done: OnDone) -> None:
        """Run the chunks ``todo`` of ``plan`` and call ``on_done(index, rows)`` in this thread as each finishes."""
        ...

    @property
    def description(self) -> str: ...


@dataclass
class LocalThreads:
    """Chunks in a pool of ``threads`` threads of this process."""

    threads: int = field(default_factory=local_threads)

    @property
    def description(self) -> str:
        return f"{self.threads} local thread{'s' if self.threads != 1 else ''}"

    def run(self, plan: SweepPlan, todo: Sequence[int], on_done: OnDone) -> None:
        limit = in_flight_for(plan, self.threads)
        it = iter(todo)
        ex = cf.ThreadPoolExecutor(self.threads, thread_name_prefix="sweep")
        try:
            running: dict[cf.Future[pa.Table], int] = {}
            while True:
                while len(running) < limit and (i := next(it, None)) is not None:
                    running[ex.submit(run_chunk, plan, i)] = i
                if not running:
                    break
                finished, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
                for f in finished:
                    on_done(running.pop(f), f.result())
        finally:
            ex.shutdown(wait=False, cancel_futures=True)


def parse_dask(text: str) -> tuple[str | None, int | None]:
    """``local`` / ``local:N`` -> (None, N or None: a LocalCluster); anything else -> (the scheduler's address, None)."""
    if text == "local" or text.startswith("local:"):
        n_text = text.partition(":")[2]
        if not n_text:
            return None, None
        if not n_text.isdigit() or not 1 <= int(n_text) <= 256:
            raise ValueError(f"--dask {text!r}: local:N takes a number of worker processes from 1 to 256")
        return None, int(n_text)
    if not text or any(c.isspace() for c in text) or len(text) > 300:
        raise ValueError(f"--dask {text[:60]!r}: expected a scheduler address (tcp://HOST:PORT) or local[:N]")
    return text, None


class DaskCluster:
    """Chunks on the workers of a dask.distributed scheduler at ``address``, or of a LocalCluster of ``workers``
    processes (one thread each) when ``address`` is None. Use as a context manager."""

    def __init__(self, address: str | None, workers: int | None = None, *, timeout: float | None = None) -> None:
        try:
            import distributed
        except ImportError:
            raise RuntimeError("--dask needs dask.distributed: pip install 'smr-viz[dask]'") from None
        self._distributed = distributed
        self.address = address
        self.workers = workers or local_threads()
        self.timeout = timeout
        self._cluster: Any = None
        self.client: Any = None

    @property
    def description(self) -> str:
        if self.address is None:
            return f"a local Dask cluster of {self.workers} worker processes"
        n = sum(self.client.nthreads().values()) if self.client is not None else 0
        return f"the Dask scheduler at {self.address} ({n} worker threads)"

    def __enter__(self) -> DaskCluster:
        d = self._distributed
        if self.address is None:
            self._cluster = d.LocalCluster(
                n_workers=self.workers, threads_per_worker=1, processes=True, dashboard_address=None,  # type: ignore[arg-type]
                silence_logs=logging.ERROR,
            )  # fmt: skip
            self.client = d.Client(self._cluster)
        else:
            self.client = d.Client(self.address, timeout=self.timeout or CONNECT_TIMEOUT)
        return self

    def __exit__(self, *exc: object) -> None:
        if self.client is not None:
            self.client.close()
        if self._cluster is not None:
            self._cluster.close()

    def run(self, plan: SweepPlan, todo: Sequence[int], on_done: OnDone) -> None:
        d = self._distributed
        threads = max(1, sum(self.client.nthreads().values()))
        limit = in_flight_for(plan, threads)
        shared = self.client.scatter(plan, broadcast=True, hash=False)
        tag = plan.spec.digest()[:16]
        it = iter(todo)

        def submit(i: int) -> Any:
            return self.client.submit(run_chunk, shared, i, key=f"smr-viz-chunk-{tag}-{i}", pure=False)

        first = [submit(i) for _, i in zip(range(limit), it, strict=False)]
        index = {f.key: i for f, i in zip(first, todo, strict=False)}
        queue = d.as_completed(first)
        try:
            for f in queue:
                i = index.pop(f.key)
                table = f.result()
                f.release()
                on_done(i, table)
                nxt = next(it, None)
                if nxt is not None:
                    g = submit(nxt)
                    index[g.key] = nxt
                    queue.add(g)
        finally:
            for f in list(queue.futures):
                f.cancel()


@dataclass(frozen=True)
class SweepReport:
    """What a sweep did: its size, the chunks kept from an earlier run and those computed, the rows by status."""

    out: Path
    configurations: int
    chunks: int
    chunk: int
    kept: int
    computed: int
    statuses: dict[str, int]
    seconds: float
    executor: str


def _statuses(path: Path) -> dict[str, int]:
    counts: Counter[str] = Counter()
    for batch in pq.ParquetFile(path).iter_batches(columns=["status"]):
        counts.update(batch.column(0).to_pylist())
    return dict(counts)


class _Progress:
    """A tqdm bar on stderr, only when stderr is a terminal and not ``quiet``."""

    def __init__(self, total: int, initial: int, quiet: bool) -> None:
        from tqdm import tqdm

        show = not quiet and sys.stderr is not None and sys.stderr.isatty()
        self._bar = tqdm(total=total, initial=initial, unit="config", disable=not show, file=sys.stderr, smoothing=0.1)

    def update(self, n: int) -> None:
        self._bar.update(n)

    def close(self) -> None:
        self._bar.close()


def run_sweep(
    plan: SweepPlan,
    out: Path,
    executor: Executor,
    *,
    quiet: bool = False,
    clean: bool = False,
    before: Callable[[ChunkStore, set[int]], None] | None = None,
) -> SweepReport:
    """Run the chunks of ``plan`` not already in ``out``'s chunk folder, then assemble ``out``.

    ``before(store, finished)`` is called once the chunk folder is open (e.g. to print the plan).
    """
    t0 = time.perf_counter()
    store = ChunkStore(out, plan)
    finished = store.open()
    try:
        if before is not None:
            before(store, finished)
        todo = [i for i in range(plan.chunks) if i not in finished]
        kept_rows = sum(b - a for a, b in map(plan.bounds, finished))
        progress = _Progress(plan.configurations, kept_rows, quiet)

        def on_done(index: int, table: pa.Table) -> None:
            store.write(index, table)
            progress.update(table.num_rows)

        try:
            executor.run(plan, todo, on_done)
        finally:
            progress.close()
        store.assemble()
    finally:
        store.close()
    statuses = _statuses(out)
    if clean:
        store.remove()
    return SweepReport(
        out, plan.configurations, plan.chunks, plan.chunk, len(finished), len(todo), statuses,
        time.perf_counter() - t0, executor.description,
    )  # fmt: skip
