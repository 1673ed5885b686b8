"""Servers for the server benchmarks: this tree's server.py or a baseline revision's, and their CPU.

A baseline is another revision of this repository (``git archive REV``) unpacked once into
``~/.cache/smr-viz-bench/REV`` (or ``$XDG_CACHE_HOME``); its ``server.py`` is run with this
interpreter from that directory, so it imports that revision's ``smr_viz`` (a script's directory
comes first on ``sys.path``) and compiles its kernels into its own cache the first time.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tarfile
import time
from io import BytesIO
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_BASELINE = "ac438ff"  # main before the classroom work (one process, no --workers)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def baseline_tree(rev: str) -> Path:
    """A directory holding revision ``rev`` of this repository (unpacked once, then reused)."""
    full = subprocess.run(
        ["git", "rev-parse", "--verify", f"{rev}^{{commit}}"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.strip()
    cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "smr-viz-bench" / full[:12]
    if not (cache / "server.py").is_file():
        data = subprocess.run(["git", "archive", full], cwd=ROOT, capture_output=True, check=True).stdout
        cache.mkdir(parents=True, exist_ok=True)
        with tarfile.open(fileobj=BytesIO(data)) as tar:
            tar.extractall(cache, filter="data")
    return cache


def start_server(root: Path, *args: str) -> tuple[subprocess.Popen[str], int]:
    """``python ROOT/server.py --port P ARGS`` on a free port: (process, port)."""
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, str(root / "server.py"), "--port", str(port), *args],
        cwd=root,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    return proc, port


def wait_for_url(proc: subprocess.Popen[str], timeout: float = 600.0) -> None:
    """Read the server's output until it prints the URL to open (RuntimeError if it exits first)."""
    assert proc.stdout is not None
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if "Open http" in line:
            return
        if not line and proc.poll() is not None:
            raise RuntimeError(f"the server exited with status {proc.returncode} before serving")
    raise RuntimeError("the server did not serve in time")


def stop_server(proc: subprocess.Popen[str], timeout: float = 20.0) -> None:
    """SIGTERM (server.py's clean shutdown, workers included), then SIGKILL."""
    if proc.poll() is not None:
        return
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5)


def _children() -> dict[int, list[int]]:
    kids: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", "rb") as f:
                stat = f.read()
        except OSError:
            continue
        ppid = int(stat[stat.rindex(b")") + 2 :].split()[1])
        kids.setdefault(ppid, []).append(int(entry))
    return kids


def tree_cpu_seconds(pid: int) -> float:
    """CPU seconds (user + system) used so far by process ``pid`` and every process below it (its workers).

    A worker that ended (and was restarted) takes its time with it: measure over windows without restarts.
    """
    kids = _children()
    todo, total, tick = [pid], 0.0, os.sysconf("SC_CLK_TCK")
    while todo:
        p = todo.pop()
        todo.extend(kids.get(p, []))
        try:
            with open(f"/proc/{p}/stat", "rb") as f:
                stat = f.read()
        except OSError:
            continue
        fields = stat[stat.rindex(b")") + 2 :].split()
        total += (int(fields[11]) + int(fields[12])) / tick
    return total


def wait_quiet(pid: int, below: float = 0.05, window: float = 1.0, timeout: float = 300.0) -> float:
    """Wait until process ``pid`` and its workers use less than ``below`` of a core over ``window`` s
    (the workers after the first have started and loaded their kernels); returns the s waited."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        c0, w0 = tree_cpu_seconds(pid), time.monotonic()
        time.sleep(window)
        if (tree_cpu_seconds(pid) - c0) / (time.monotonic() - w0) < below:
            break
    return time.monotonic() - t0


class Busy:
    """``n`` processes that spin on a core each (what a classroom laptop runs beside the server)."""

    def __init__(self, n: int) -> None:
        self.procs = [
            subprocess.Popen([sys.executable, "-c", "while True: pass"], stdout=subprocess.DEVNULL) for _ in range(n)
        ]

    def stop(self) -> None:
        for p in self.procs:
            p.send_signal(signal.SIGKILL)
        for p in self.procs:
            p.wait(5)

    def __enter__(self) -> Busy:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


__all__ = [
    "ROOT",
    "DEFAULT_BASELINE",
    "free_port",
    "baseline_tree",
    "start_server",
    "wait_for_url",
    "stop_server",
    "tree_cpu_seconds",
    "wait_quiet",
    "Busy",
    "signal",
]
