"""Startup: ``python server.py`` until its first frame is served, cold and warm.

    python bench/startup.py [--repeats 3]

Starts ``python server.py --port P --cheap-lighting`` as a subprocess, connects a raw websocket
client (bench/_viser_client.py; it sends the camera message a browser sends) and waits for the
first message that poses a scene node, i.e. the first frame of the simulation. Measured from the
spawn of the process:

  listening   the server printed its URL (kernels compiled or loaded, viser listening);
  first frame the client received the first robot pose.

cold: numba's cache directory is empty (NUMBA_CACHE_DIR set to a new temporary directory), so the
kernels are compiled; warm: the same directory again, so they are loaded from the on-disk cache.
The normal cache (__pycache__ next to the sources in smr_viz/kernels/, or NUMBA_CACHE_DIR if you set it) is
not touched. Loopback only; each server is stopped with SIGTERM. Exit status 0 always.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _viser_client as vc
from _common import machine_header

ROOT = Path(__file__).resolve().parent.parent
GOAL_WARM = 3.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def one_start(cache_dir: str, timeout: float = 120.0) -> tuple[float, float, float]:
    """(s to 'listening', s to first frame, server CPU s until then) for one server start."""
    port = free_port()
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "server.py", "--port", str(port), "--cheap-lighting"],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        t_listen = await asyncio.wait_for(asyncio.to_thread(wait_for_url, proc, t0), timeout)
        client = await vc.connect(port)
        reader = asyncio.create_task(client.read_forever())
        deadline = time.perf_counter() + timeout
        while client.first_pose_at is None and time.perf_counter() < deadline:
            await asyncio.sleep(0.002)
        if client.first_pose_at is None:
            raise RuntimeError("no frame within the timeout")
        t_frame = client.first_pose_at - t0
        cpu = cpu_seconds(proc.pid)
        await client.ws.close()
        reader.cancel()
        return t_listen, t_frame, cpu
    finally:
        stop_server(proc, 10)


def stop_server(proc: subprocess.Popen[str], timeout: float) -> None:
    """SIGTERM (server.py's clean shutdown), then SIGKILL if it has not exited after ``timeout`` s."""
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def wait_for_url(proc: subprocess.Popen[str], t0: float) -> float:
    """Read the server's stdout (viser prints a banner first) until the app prints its URL."""
    assert proc.stdout is not None
    for line in proc.stdout:
        if "Open http" in line:
            return time.perf_counter() - t0
    raise RuntimeError(f"server.py exited with status {proc.wait()} before printing its URL")


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of a process so far (Linux /proc)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


async def main_async(repeats: int) -> None:
    print(machine_header("startup: python server.py --cheap-lighting to its first frame"))
    results: dict[str, list[tuple[float, float, float]]] = {"cold": [], "warm": []}
    for _ in range(repeats):
        cache = tempfile.mkdtemp(prefix="smr-viz-numba-")
        try:
            results["cold"].append(await one_start(cache))
            results["warm"].append(await one_start(cache))
            n_files = sum(1 for _ in Path(cache).rglob("*.nbc"))
        finally:
            shutil.rmtree(cache, ignore_errors=True)
    print(f"(numba wrote {n_files} compiled-function files into the fresh cache directory)")
    print(
        f"\n{'start':<8} {'listening s':>12} {'first frame s':>14} {'server CPU s':>13}   (best of {repeats}; all runs)"
    )
    for kind, rows in results.items():
        best = min(rows, key=lambda r: r[1])
        runs = ", ".join(f"{r[1]:.2f}" for r in rows)
        print(f"{kind:<8} {best[0]:>12.2f} {best[1]:>14.2f} {best[2]:>13.2f}   [{runs}]")
    warm = min(r[1] for r in results["warm"])
    cold = min(r[1] for r in results["cold"])
    print(
        f"\ngoal 3: warm start to first frame {warm:.2f} s (goal < {GOAL_WARM:g} s: "
        f"{'met' if warm < GOAL_WARM else 'NOT met'}); cold (compiling the kernels) {cold:.2f} s"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    asyncio.run(main_async(args.repeats))


if __name__ == "__main__":
    main()
