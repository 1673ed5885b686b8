"""How a sweep is cut into chunks, and the task that runs one chunk on the batched kernel (on any executor).

A chunk is a contiguous range of configuration numbers (the order of smr_viz.designsweep.spec: parameter
axes outside, initial-state axes inside). Within a chunk, a run of consecutive configurations with the
same parameters (a *group*: they differ only in the initial state) is one call of
:func:`smr_viz.kernels.batch.run_batch`, which steps its robots in vectorized blocks of LANES = 64; a
group of fewer than BATCH_FROM robots runs robot by robot (:func:`smr_viz.kernels.integrate.advance`),
since a block costs as much as 64 robots at the SIMD width and one robot alone is cheaper unbatched
(docs/performance.md). The two give the same bits (tests/test_fast_path.py), and both are the
simulator's run (:meth:`smr_viz.simulator.Simulator.metrics`), so a configuration's row does not depend
on the chunk it falls in, the robots it is batched with, or the machine that runs it.

A chunk runs with one numba thread: the executor (a thread pool here, a cluster's workers) runs chunks
side by side, which parallelizes parameter axes (small groups) as well as initial-state axes (large
groups), where numba's own threads inside one run_batch call would leave small groups on one core.

:func:`chunk_size` picks the chunk from the spec alone (never from the executor, so a sweep killed on
one machine resumes on a cluster): about TARGET_CHUNK_STEPS robot-steps of work (seconds on one core,
against milliseconds of overhead per chunk, bench/sweep.py), at least MIN_CHUNKS chunks when there are
enough configurations, whole groups or whole blocks of LANES robots.

Memory: a chunk of k configurations takes at most k x CHUNK_ROW_BYTES while it runs (its states,
metrics records and result columns) and hands back its rows as one Arrow table.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from ..kernels.batch import LANES, run_batch
from ..kernels.integrate import advance
from ..kernels.metrics import N_METRICS, fold_state
from ..limits import check_run
from ..metrics import RunMetrics, new_records
from ..model import STATE_FIELDS, kernel_params
from ..settings import apply_settings
from ..simulator import STATUS_NAMES, posture_error
from .spec import CHOICE_NAMES, MAX_CHUNK, SweepSpec, _as_text

__all__ = [
    "TARGET_CHUNK_STEPS",
    "MIN_CHUNKS",
    "BATCH_FROM",
    "CHUNK_ROW_BYTES",
    "STATUSES",
    "SweepPlan",
    "chunk_size",
    "result_schema",
    "run_chunk",
]

TARGET_CHUNK_STEPS = 2e7  # robot-steps per chunk: a few seconds of one core
MIN_CHUNKS = 16
BATCH_FROM = 16  # robots of one group from which run_batch's blocks beat one-by-one runs
CHUNK_ROW_BYTES = 1024  # bytes per configuration while a chunk runs, at most (16 axes, every metric)
STATUSES = ("ok", "fallen", "diverged", "refused")
NOTE_LENGTH = 300  # characters of a refused configuration's reason kept in its row


def chunk_size(spec: SweepSpec) -> int:
    """Configurations per chunk: the spec's ``chunk``, else the rule of the module docstring."""
    n = spec.configurations
    if spec.chunk is not None:
        return min(spec.chunk, max(n, 1))
    group = spec.group_size
    k = max(1, round(TARGET_CHUNK_STEPS / max(spec.steps_bound(), 1.0)))
    k = min(k, math.ceil(n / MIN_CHUNKS))
    if group >= BATCH_FROM:
        k = max(k, LANES)
        k = (k // group) * group if k >= group else (k // LANES) * LANES
    return max(1, min(k, MAX_CHUNK, n))


@dataclass(frozen=True)
class SweepPlan:
    """A spec cut into chunks of ``chunk`` configurations: what an executor runs (picklable, small)."""

    spec: SweepSpec
    chunk: int

    @classmethod
    def of(cls, spec: SweepSpec) -> SweepPlan:
        return cls(spec, chunk_size(spec))

    @property
    def configurations(self) -> int:
        return self.spec.configurations

    @property
    def chunks(self) -> int:
        return math.ceil(self.configurations / self.chunk)

    def bounds(self, index: int) -> tuple[int, int]:
        if not 0 <= index < self.chunks:
            raise IndexError(f"chunk {index} of a sweep of {self.chunks} chunks")
        start = index * self.chunk
        return start, min(start + self.chunk, self.configurations)


def result_schema(spec: SweepSpec) -> pa.Schema:
    """The columns of a sweep's result: ``index``, the axes, ``status``, the metrics, ``note`` (a refusal's reason)."""
    fields = [pa.field("index", pa.int64(), nullable=False)]
    for a in spec.axes:
        fields.append(pa.field(a.name, pa.string() if a.name in CHOICE_NAMES else pa.float64()))
    fields.append(pa.field("status", pa.string(), nullable=False))
    fields += [pa.field(m, pa.int64() if m == "steps" else pa.float64()) for m in spec.metrics]
    fields.append(pa.field("note", pa.string()))
    return pa.schema(fields)


def _set_numba_threads(n: int) -> None:
    try:
        import numba
        import numba.core.config
    except ImportError:  # pragma: no cover - numba is a dependency
        return
    most = int(getattr(numba.core.config, "NUMBA_NUM_THREADS", 1))
    numba.set_num_threads(max(1, min(n, most)))  # for this thread only


def _cut(text: str) -> str:
    line = " ".join(text.split())
    return line if len(line) <= NOTE_LENGTH else line[: NOTE_LENGTH - 3] + "..."


def run_chunk(plan: SweepPlan, index: int, numba_threads: int = 1) -> pa.Table:
    """The rows of chunk ``index`` (one per configuration, in order), with the columns of :func:`result_schema`.

    Every group of configurations with the same parameters is built once (the scenario with its axis values,
    as ``--set`` applies them; the kernel parameters by :func:`smr_viz.model.kernel_params`, as the simulator
    builds them) and run for round(duration / dt) steps; a group that cannot be built (a refused combination)
    gives ``refused`` rows with the reason in ``note``.
    """
    _set_numba_threads(numba_threads)
    spec = plan.spec
    start, stop = plan.bounds(index)
    n = stop - start
    vals = spec.values(start, stop)
    params = [a.name for a in spec.axes if not a.initial]
    initial = [(a.name, STATE_FIELDS.index(a.name[len("initial.") :])) for a in spec.axes if a.initial]
    metrics = {m: np.zeros(n) for m in spec.metrics}
    missing = {m: np.zeros(n, dtype=bool) for m in spec.metrics}
    status: list[str] = [""] * n
    notes: list[str | None] = [None] * n
    gid = np.arange(start, stop, dtype=np.int64) // spec.group_size
    edges = [0, *(np.flatnonzero(np.diff(gid)) + 1).tolist(), n]
    work, acc = np.empty((4, 8)), np.empty((2, N_METRICS))
    for a, b in itertools.pairwise(edges):
        try:
            scn = apply_settings(spec.base, [f"{name}={_as_text(name, vals[name][a])}" for name in params])
            cfg = scn.config
            p = kernel_params(scn.robot, scn.gains, cfg, scn.goal)
            check_run(cfg.duration, cfg.dt, substeps=int(p.substeps))
        except ValueError as e:  # a SettingError too
            reason = _cut(str(e).removeprefix("--set: "))
            for i in range(a, b):
                status[i], notes[i] = "refused", reason
                for m in spec.metrics:
                    missing[m][i] = True
            continue
        g = b - a
        X = np.tile(scn.initial.to_array(), (g, 1))
        for name, j in initial:
            X[:, j] = np.asarray(vals[name][a:b], dtype=np.float64)
        steps = round(cfg.duration / cfg.dt)  # as Simulator.run_until(duration) counts them
        st = np.zeros(g, dtype=np.int64)
        rec = new_records(g, spec.band)
        if g >= BATCH_FROM:
            run_batch(X, p, cfg.dt, steps, st, rec)
        else:
            for i in range(g):
                acc[0] = rec[i]
                st[i], _ = advance(X[i], p, cfg.dt, steps, work, acc)
                rec[i] = acc[0]
                fold_state(rec[i], X[i], p)
        for i in range(g):
            m = RunMetrics.from_record(rec[i], posture_error(X[i], scn.goal), STATUS_NAMES[int(st[i])])
            status[a + i] = m.status
            for name in spec.metrics:
                v = getattr(m, name)
                if v is None:
                    missing[name][a + i] = True
                else:
                    metrics[name][a + i] = v
    columns: dict[str, pa.Array] = {"index": pa.array(np.arange(start, stop, dtype=np.int64))}
    for ax in spec.axes:
        v = vals[ax.name]
        if ax.name in CHOICE_NAMES:
            columns[ax.name] = pa.array(v, pa.string())
        else:
            columns[ax.name] = pa.array([None if x is None else float(x) for x in v] if isinstance(v, list) else v,
                                        pa.float64())  # fmt: skip
    columns["status"] = pa.array(status, pa.string())
    for name in spec.metrics:
        kind = pa.int64() if name == "steps" else pa.float64()
        data = metrics[name].astype(np.int64) if name == "steps" else metrics[name]
        columns[name] = pa.array(data, kind, mask=missing[name])
    columns["note"] = pa.array(notes, pa.string())
    return pa.table(columns, schema=result_schema(spec))
