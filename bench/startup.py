"""Startup: ``python server.py`` until its first frame is served, cold and warm, this tree against the baseline's.

    python bench/startup.py [--repeats 2] [--baseline REV]

Starts ``python server.py --port P --cheap-lighting`` as a subprocess (from this tree, and from a git worktree of the
baseline commit, default main before the fast-start work), connects a raw websocket client (bench/_viser_client.py;
it sends the camera message a browser sends) and waits for the first message that poses a scene node, i.e. the first
frame of the simulation. Measured from the spawn of the process:

  listening   the server printed its URL;
  first frame the client received the first robot pose;
  compiled    (this tree) the status line stopped saying the robot runs on the interpreted kernels: the compiled ones
              are built (cold: in the background process) and loaded, and the robot switched to them.

cold: the kernel cache is empty (NUMBA_CACHE_DIR set to a new temporary directory, which both versions respect), so
the kernels are compiled; warm: the same directory again. The normal caches are not touched. Loopback only; each
server is stopped with SIGTERM. Exit status 0 always.
"""

from __future__ import annotations

import argparse
import asyncio
import math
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
from _common import BASE_COMMIT, ROOT, baseline_tree, describe, machine_header, tree_env

GOAL_COLD = 5.0  # s to the first frame on an empty kernel cache


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def one_start(tree: Path, cache_dir: str, timeout: float = 300.0) -> dict[str, float]:
    """s to 'listening', to the first frame, to the compiled kernels (nan if not seen), server CPU s by the first frame."""
    port = free_port()
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "server.py", "--port", str(port), "--cheap-lighting"],
        cwd=tree,
        env=tree_env(tree, NUMBA_CACHE_DIR=cache_dir),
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
        t_compiled = math.nan
        while time.perf_counter() < deadline:  # the status line says so while the robot runs interpreted
            status = client.status()
            if status and "interpreted kernels" not in status:
                t_compiled = time.perf_counter() - t0
                break
            await asyncio.sleep(0.05)
        await client.ws.close()
        reader.cancel()
        return {"listen": t_listen, "frame": t_frame, "cpu": cpu, "compiled": t_compiled}
    finally:
        stop_server(proc, 10)


FILL = (
    "import os, sys; from smr_viz.kernels._jit import kernel_cache_dir; from smr_viz.app.backends import ENTRY_FILE; "
    "from smr_viz.app.warm import main; sys.exit(main([os.path.join(kernel_cache_dir(), ENTRY_FILE)]))"
)


def fill_cache(tree: Path, cache_dir: str) -> None:
    """Compile the app's kernels into ``cache_dir`` as the server's background process does (this tree only)."""
    subprocess.run([sys.executable, "-c", FILL], cwd=tree, env=tree_env(tree, NUMBA_CACHE_DIR=cache_dir), check=True)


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


async def main_async(repeats: int, baseline: str) -> None:
    print(machine_header("startup: python server.py --cheap-lighting to its first frame, this tree vs the baseline"))
    with baseline_tree(baseline) as base:
        trees = {"new": ROOT, "baseline": base}
        print(f"new: {describe(ROOT)}; baseline: {describe(base)}")
        results: dict[tuple[str, str], list[dict[str, float]]] = {}
        for _ in range(repeats):
            for name, tree in trees.items():  # paired: new and baseline alternately, each cold then warm
                cache = tempfile.mkdtemp(prefix="smr-viz-numba-")
                try:
                    cold = await one_start(tree, cache)
                    results.setdefault((name, "cold"), []).append(cold)
                    if name == "new" and math.isnan(cold["compiled"]):
                        # the background compile did not finish within the timeout (a busy machine): finish it, so
                        # that the warm start below is one
                        print(
                            "(new, cold: not compiled within the timeout; compiling into the cache before the warm start)"
                        )
                        fill_cache(tree, cache)
                    results.setdefault((name, "warm"), []).append(await one_start(tree, cache))
                finally:
                    shutil.rmtree(cache, ignore_errors=True)
        print(
            f"\n{'code':<9} {'start':<5} {'listening s':>12} {'first frame s':>14} {'compiled s':>11} {'CPU s':>7}"
            f"   (best of {repeats}; first frames of all runs)"
        )
        for (name, kind), rows in results.items():
            best = min(rows, key=lambda r: r["frame"])
            runs = ", ".join(f"{r['frame']:.2f}" for r in rows)
            compiled = min(r["compiled"] for r in rows) if name == "new" else best["listen"]
            print(
                f"{name:<9} {kind:<5} {best['listen']:>12.2f} {best['frame']:>14.2f} {compiled:>11.2f} "
                f"{best['cpu']:>7.2f}   [{runs}]"
            )
        cold = min(r["frame"] for r in results[("new", "cold")])
        cold_old = min(r["frame"] for r in results[("baseline", "cold")])
        warm = min(r["frame"] for r in results[("new", "warm")])
        warm_old = min(r["frame"] for r in results[("baseline", "warm")])
        print(
            f"\ngoal 1: cold start to the first frame {cold:.2f} s (goal <= {GOAL_COLD:g} s: "
            f"{'met' if cold <= GOAL_COLD else 'NOT met'}; baseline {cold_old:.2f} s); warm {warm:.2f} s "
            f"(baseline {warm_old:.2f} s: {'not slower' if warm <= warm_old * 1.05 else 'SLOWER'})"
        )
        print("('compiled' of the baseline is when it listened: it compiled or loaded everything before serving)")
    print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--baseline", default=BASE_COMMIT)
    args = ap.parse_args()
    asyncio.run(main_async(args.repeats, args.baseline))


if __name__ == "__main__":
    main()
