"""The server on a busy machine: busy processes beside it, N clients whose robots keep moving.

    python bench/contention.py [--clients 10] [--busy 2] [--window 10] [--baseline REV] [--workers N]

For each server (the baseline revision, one process as it ran then; this tree's server.py as it
starts by default, and with --workers N if given) it starts ``--busy`` processes that spin on a
core each, starts the server (``--cheap-lighting``), connects ``--clients`` raw clients
(bench/_viser_client.py, reading everything as a tab would; each pushes its robot once a second,
so every robot keeps moving and every frame has poses to send), waits ``--settle`` s and measures
over ``--window`` s, per client:

  poses/s    server frames that moved the robot (what a tab redraws from), the lowest client's;
  status/s   status-line refreshes, the lowest client's;
  rtf        the real-time factor achieved (simulated time advanced / wall time), lowest and median;
  shown      the real-time factor the status line showed at the end, and the largest gap between
             shown and achieved over the clients;
  delay      the longest time from the server sending a frame to its arrival here (perf_counter is
             one clock on Linux): a queue that grows shows up as a delay that grows;
  server     CPU of the server's processes (its workers included), and their memory growth.

Goals (issue 13, 15): every client >= 20 poses/s and >= 2 status refreshes/s, the shown factor the
achieved one, nothing queued without bound (the delay stays below a second). Loopback only;
every process it starts is stopped at the end. Exit status 0 always.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import os
import statistics
import time
from pathlib import Path

import _viser_client as vc
from _common import machine_header
from _servers import (
    DEFAULT_BASELINE,
    ROOT,
    Busy,
    baseline_tree,
    start_server,
    stop_server,
    tree_cpu_seconds,
    wait_for_url,
    wait_quiet,
)

GOAL_POSES = 20.0
GOAL_STATUS = 2.0


def _rss_mb(pid: int) -> float:
    """Resident memory of ``pid`` and its children, MB."""
    total = 0.0
    pids = [pid]
    with contextlib.suppress(OSError):
        pids += [int(p) for p in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    for p in pids:
        try:
            for line in Path(f"/proc/{p}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1]) / 1024
        except OSError:
            continue
    return total


async def _pusher(client: vc.Client, uuid: str, phase: float) -> None:
    await asyncio.sleep(phase)
    while True:
        await client.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": True}})
        await asyncio.sleep(1.0)


async def measure(label: str, root: Path, server_args: list[str], args: argparse.Namespace) -> dict[str, float | str]:
    with Busy(args.busy):
        proc, port = start_server(root, "--cheap-lighting", *server_args)
        clients: list[vc.Client] = []
        tasks: list[asyncio.Task[None]] = []
        try:
            await asyncio.to_thread(wait_for_url, proc)
            await asyncio.to_thread(wait_quiet, proc.pid)  # the other workers start
            for i in range(args.clients):
                client, reader = await vc.connect_tab(port)
                clients.append(client)
                tasks.append(reader)
                deadline = time.perf_counter() + 60
                while client.find_gui("Push") is None and time.perf_counter() < deadline:
                    await asyncio.sleep(0.05)
                uuid = client.find_gui("Push")
                if uuid is not None:
                    tasks.append(asyncio.create_task(_pusher(client, uuid, i / max(1, args.clients))))
            await asyncio.sleep(args.settle)
            t0 = [c.sim_time() for c in clients]
            p0 = [c.pose_frames for c in clients]
            s0 = [c.status_updates for c in clients]
            for c in clients:
                c.max_delay = 0.0
            rss0 = _rss_mb(proc.pid)
            cpu0, w0 = tree_cpu_seconds(proc.pid), time.perf_counter()
            await asyncio.sleep(args.window)
            wall = time.perf_counter() - w0
            cpu = (tree_cpu_seconds(proc.pid) - cpu0) / wall
            rtfs = [
                ((c.sim_time() or 0.0) - a) / wall if a is not None else float("nan")
                for c, a in zip(clients, t0, strict=True)
            ]
            shown = [c.shown_rtf() for c in clients]
            gaps = [abs(s - r) for s, r in zip(shown, rtfs, strict=True) if s is not None]
            row: dict[str, float | str] = {
                "server": label,
                "poses": min((c.pose_frames - p) / wall for c, p in zip(clients, p0, strict=True)),
                "status": min((c.status_updates - s) / wall for c, s in zip(clients, s0, strict=True)),
                "rtf_min": min(rtfs),
                "rtf_med": statistics.median(rtfs),
                "shown_med": statistics.median([s for s in shown if s is not None] or [float("nan")]),
                "gap": max(gaps, default=float("nan")),
                "delay": max(c.max_delay for c in clients),
                "cpu": cpu,
                "rss": _rss_mb(proc.pid) - rss0,
                "load": os.getloadavg()[0],
            }
        finally:
            for t in tasks:
                t.cancel()
            for c in clients:
                await c.ws.close()
            await asyncio.to_thread(stop_server, proc)
    return row


def _print(row: dict[str, float | str]) -> None:
    ok = float(row["poses"]) >= GOAL_POSES and float(row["status"]) >= GOAL_STATUS and float(row["delay"]) < 1.0
    print(
        f"{row['server']:<28} {row['poses']:>7.1f} {row['status']:>8.1f} {row['rtf_min']:>7.2f} {row['rtf_med']:>7.2f} "
        f"{row['shown_med']:>6.2f} {row['gap']:>5.2f} {row['delay']:>7.2f} {100 * float(row['cpu']):>6.0f}% "
        f"{row['rss']:>+6.0f} {row['load']:>5.1f}  {'goals met' if ok else 'NOT met'}",
        flush=True,
    )


async def main_async(args: argparse.Namespace) -> None:
    print(machine_header(f"contention: {args.busy} busy processes beside the server, {args.clients} clients"))
    print(
        f"\n{'server':<28} {'poses/s':>7} {'status/s':>8} {'rtf min':>7} {'rtf med':>7} {'shown':>6} {'gap':>5} "
        f"{'delay s':>7} {'CPU':>7} {'RSS MB':>6} {'load':>5}"
    )
    runs: list[tuple[str, Path, list[str]]] = []
    if args.baseline != "none":
        runs.append((f"baseline {args.baseline}", baseline_tree(args.baseline), []))
    runs.append(("this tree (default workers)", ROOT, []))
    if args.workers:
        runs.append((f"this tree --workers {args.workers}", ROOT, ["--workers", str(args.workers)]))
    for label, root, server_args in runs:
        try:
            _print(await measure(label, root, server_args, args))
        except Exception as e:  # report and go on with the next server
            print(f"{label:<28} failed: {type(e).__name__}: {e}", flush=True)
    print(
        f"\ngoals: poses/s >= {GOAL_POSES:g} and status/s >= {GOAL_STATUS:g} for every client, shown rtf = achieved "
        "(gap), delay < 1 s (nothing queued without bound)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--clients", type=int, default=10)
    ap.add_argument("--busy", type=int, default=2, help="processes spinning beside the server")
    ap.add_argument("--window", type=float, default=10.0)
    ap.add_argument("--settle", type=float, default=4.0)
    ap.add_argument("--baseline", default=DEFAULT_BASELINE, help="revision to compare with ('none': skip)")
    ap.add_argument("--workers", type=int, default=0, help="also run this tree with --workers N")
    args = ap.parse_args()
    if args.clients < 1 or args.busy < 0 or args.window <= 0:
        raise SystemExit("--clients >= 1, --busy >= 0, --window > 0")
    asyncio.run(main_async(args))


if __name__ == "__main__":
    main()
