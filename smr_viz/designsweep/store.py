"""Where a sweep keeps its finished chunks, so that a rerun (after a kill, a crash, a reboot) skips them.

Beside the result ``OUT.parquet`` the sweep keeps the folder ``OUT.parquet.chunks/``::

    manifest.json            the sweep's identity: the spec's digest (its scenario, axes, metrics, band,
                             samples, seed), the digest of smr-viz's core code, the chunk size, the
                             number of configurations and of chunks, the columns
    chunk-00000000.parquet   the rows of chunk 0, one file per finished chunk
    ...

A chunk file is written to a temporary name in the folder and renamed into place (an atomic rename on
POSIX), so a chunk file that exists is whole: a sweep killed at any instant leaves finished chunks and
at most some temporary files, which the next run deletes. A rerun with the same spec, code and chunk
size keeps every chunk file that holds its chunk's number of rows and runs the others; a manifest that
does not match (the spec or the code changed) is refused, naming what differs, rather than mixing rows of
two sweeps. When every chunk is there, the result is assembled from the chunk files in order, one chunk
in memory at a time, into a temporary file renamed to ``OUT.parquet``; its schema metadata carries the
manifest (key ``smr_viz.sweep``). The chunk folder is kept (``--clean`` removes it).
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from ..params import shown
from .chunks import SweepPlan, result_schema

__all__ = ["FORMAT", "METADATA_KEY", "ChunkStore", "StoreError", "code_digest", "manifest_of"]

FORMAT = 1
METADATA_KEY = b"smr_viz.sweep"
_TMP = ".tmp-"


class StoreError(ValueError):
    """A chunk folder that cannot be used for this sweep; the message says why and what to do."""


def code_digest() -> str:
    """A digest of smr-viz's core source files (the one numba's cache is stamped with): rows of another code
    are not mixed into a sweep."""
    from ..kernels._jit import _package_stamp

    return _package_stamp()


def manifest_of(plan: SweepPlan) -> dict[str, Any]:
    spec = plan.spec
    return {
        "format": FORMAT,
        "spec_digest": spec.digest(),
        "code_digest": code_digest(),
        "chunk": plan.chunk,
        "chunks": plan.chunks,
        "configurations": plan.configurations,
        "columns": result_schema(spec).names,
        "axes": [a.name for a in spec.axes],
        "metrics": list(spec.metrics),
        "spec": spec.canonical(),
    }


class ChunkStore:
    """The chunk folder of the sweep ``plan`` whose result is ``out``."""

    def __init__(self, out: Path, plan: SweepPlan) -> None:
        self.out = out
        self.plan = plan
        self.dir = out.with_name(out.name + ".chunks")
        self.manifest = manifest_of(plan)
        self._lock: int | None = None

    def path(self, index: int) -> Path:
        return self.dir / f"chunk-{index:08d}.parquet"

    def open(self) -> set[int]:
        """Make the folder (or check that it is this sweep's), hold its lock (until :meth:`close`) and return the
        numbers of the finished chunks."""
        try:
            return self._open()
        except BaseException:
            self.close()
            raise

    def _open(self) -> set[int]:
        where = shown(str(self.dir), width=160)
        try:
            if self.dir.exists() and not self.dir.is_dir():
                raise StoreError(f"{where} is not a folder; the sweep keeps its chunks there: move it away")
            self.dir.mkdir(exist_ok=True)
            self._take_lock(where)
            mpath = self.dir / "manifest.json"
            if mpath.exists():
                self._check(json.loads(mpath.read_text()), where)
            else:
                self._write_atomic(mpath, lambda p: p.write_text(json.dumps(self.manifest, indent=1)))
            for p in self.dir.iterdir():
                if _TMP in p.name:
                    p.unlink(missing_ok=True)  # left by a killed run
            return {i for i in range(self.plan.chunks) if self._finished(i)}
        except json.JSONDecodeError:
            raise StoreError(
                f"{where}/manifest.json is not a sweep's manifest; delete the folder to start over"
            ) from None
        except OSError as e:
            raise StoreError(f"{where}: {e.strerror or e}") from None

    def _take_lock(self, where: str) -> None:
        fd = os.open(self.dir / "lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise StoreError(
                f"{where} is in use by another sweep that is running now; wait for it or stop it"
            ) from None
        self._lock = fd

    def close(self) -> None:
        """Let another run use the folder."""
        if self._lock is not None:
            os.close(self._lock)  # releases the lock
            self._lock = None

    def _check(self, old: Any, where: str) -> None:
        if not isinstance(old, dict):
            raise StoreError(f"{where}/manifest.json is not a sweep's manifest; delete the folder to start over")
        for key, what in (
            ("format", "another format of chunk folder"),
            ("spec_digest", "another spec (its scenario, axes, metrics, band, samples or seed differ)"),
            ("code_digest", "another version of smr-viz's code"),
            ("chunk", "another chunk size"),
        ):
            if old.get(key) != self.manifest[key]:
                raise StoreError(
                    f"{where} holds the chunks of a sweep made with {what}; delete it to start over, "
                    "or write this sweep elsewhere (--out)"
                )

    def _finished(self, index: int) -> bool:
        p = self.path(index)
        if not p.is_file():
            return False
        start, stop = self.plan.bounds(index)
        try:
            return pq.read_metadata(p).num_rows == stop - start
        except (OSError, pa.ArrowException):
            return False  # not a whole Parquet file (should not happen: files are renamed into place whole)

    def _write_atomic(self, path: Path, write: Any) -> None:
        tmp = path.with_name(f"{path.name}{_TMP}{os.getpid()}")
        write(tmp)
        os.replace(tmp, path)

    def write(self, index: int, table: pa.Table) -> None:
        """Keep chunk ``index``'s rows (atomically)."""
        start, stop = self.plan.bounds(index)
        if table.num_rows != stop - start:
            raise RuntimeError(f"chunk {index} has {table.num_rows} rows, expected {stop - start}")
        self._write_atomic(self.path(index), lambda p: pq.write_table(table, p))

    def assemble(self, extra: dict[str, Any] | None = None) -> None:
        """Write ``out`` from the chunk files, in order, one chunk in memory at a time."""
        schema = result_schema(self.plan.spec)
        meta = dict(self.manifest, **(extra or {}))
        schema = schema.with_metadata({METADATA_KEY: json.dumps(meta).encode()})

        def write(tmp: Path) -> None:
            with pq.ParquetWriter(tmp, schema) as w:
                for i in range(self.plan.chunks):
                    w.write_table(pq.read_table(self.path(i)).replace_schema_metadata(schema.metadata))

        self._write_atomic(self.out, write)

    def remove(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)
