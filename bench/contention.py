"""The server under CPU contention (issue 13, goal 5): busy processes beside it, clients that read everything.

    python bench/contention.py [--clients 10] [--busy 2] [--window 20] [--settle 5] [--repeats 1] [--baseline REV]

For this tree and for a git worktree of the baseline commit (default: main before the fast-start work), alternately
(--repeats rounds): starts ``python server.py --port P --cheap-lighting --scenario free-oscillation`` (Fig. 2's
undamped oscillation: the robot never comes to rest, so every frame moves it and its pose is sent), then --busy
busy processes (a pure-Python loop each, at normal priority: a laptop running other things), connects --clients raw
websocket clients that read everything the server sends (bench/_viser_client.py, as a browser tab would), waits until
every client has a status line (and, for this tree, until the robots run on the compiled kernels), waits --settle s,
and measures over --window s, per client:

  poses/s     websocket frames that carried at least one pose of the robot (what the browser draws);
  status/s    refreshes of the status line;
  achieved    simulated time advanced (the status lines' t) over wall time;
  shown       the mean of the real-time factors the status lines showed, divided by the achieved one (1.00: the
              factor shown is the one achieved);

and, for the server, its CPU share and its resident memory at the start and at the end of the window (memory that
keeps growing under a steady load is something queueing). Goal: every client poses >= 20/s and status >= 2/s,
shown / achieved within 10 %. The bench's own CPU share is printed too: it shares the machine with the server.

Loopback only; every process it starts is stopped at the end. Exit status 0 always (figures, not a test).
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import re
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import _viser_client as vc
import websockets
from _common import BASE_COMMIT, ROOT, baseline_tree, describe, machine_header, tree_env
from startup import cpu_seconds, free_port, stop_server, wait_for_url

GOAL_POSES = 20.0  # per second, every client
GOAL_STATUS = 2.0  # per second, every client
GOAL_SHOWN = 0.10  # |shown / achieved - 1| at most
SCENARIO = "free-oscillation"
BUSY = "while True: pass"
_RTF = re.compile(r"real-time factor ([0-9.]+)x")
_T = re.compile(r"t = ([0-9.]+) s")


@dataclass
class Reader:
    """One raw client: counts the frames with a pose and keeps every status line's (arrival, t, factor shown)."""

    ws: Any
    pose_frames: int = 0
    statuses: list[tuple[float, float, float | None]] = field(default_factory=list)
    status_text: str = ""

    async def run(self) -> None:
        try:
            async for frame in self.ws:
                now = time.perf_counter()
                posed = False
                for m in vc.decode(frame):
                    posed = posed or vc.is_pose(m)
                    if m.get("type") == "GuiUpdateMessage":
                        text = m.get("updates", {}).get("_markdown", "")
                        if "real-time factor" in text:
                            self.status_text = text
                            t, rtf = _T.search(text), _RTF.search(text)
                            if t is not None:
                                self.statuses.append((now, float(t.group(1)), float(rtf.group(1)) if rtf else None))
                if posed:
                    self.pose_frames += 1
        except websockets.exceptions.ConnectionClosed:
            pass


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


async def measure(tree: Path, args: argparse.Namespace) -> dict[str, Any]:
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "server.py", "--port", str(port), "--cheap-lighting", "--scenario", SCENARIO],
        cwd=tree,
        env=tree_env(tree),
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    busy: list[subprocess.Popen[bytes]] = []
    readers: list[Reader] = []
    tasks: list[asyncio.Task[None]] = []
    try:
        await asyncio.wait_for(asyncio.to_thread(wait_for_url, proc, time.perf_counter()), 300.0)
        busy = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(args.busy)]
        for _ in range(args.clients):
            c = await vc.connect(port)
            readers.append(Reader(c.ws))
            tasks.append(asyncio.create_task(readers[-1].run()))
        deadline = time.perf_counter() + 180.0
        while time.perf_counter() < deadline and not all(
            r.statuses and "interpreted kernels" not in r.status_text for r in readers
        ):
            await asyncio.sleep(0.2)
        await asyncio.sleep(args.settle)
        poses0 = [r.pose_frames for r in readers]
        marks = [len(r.statuses) for r in readers]
        rss0, s0, me0, w0 = rss_mb(proc.pid), cpu_seconds(proc.pid), time.process_time(), time.perf_counter()
        await asyncio.sleep(args.window)
        wall = time.perf_counter() - w0
        rss1, server, me = rss_mb(proc.pid), (cpu_seconds(proc.pid) - s0) / wall, (time.process_time() - me0) / wall
        rows = []
        for r, p0, k in zip(readers, poses0, marks, strict=True):
            seen = r.statuses[k:]
            achieved = (seen[-1][1] - seen[0][1]) / (seen[-1][0] - seen[0][0]) if len(seen) >= 2 else float("nan")
            shown = [s for _, _, s in seen if s is not None]
            rows.append(
                {
                    "poses": (r.pose_frames - p0) / wall,
                    "status": len(seen) / wall,
                    "achieved": achieved,
                    "shown": statistics.fmean(shown) / achieved if shown and achieved > 0 else float("nan"),
                }
            )
        return {"rows": rows, "server_cpu": server, "bench_cpu": me, "rss": (rss0, rss1), "load": os.getloadavg()[0]}
    finally:
        for b in busy:
            b.kill()
            b.wait()
        for r in readers:
            await r.ws.close()
        for t in tasks:
            t.cancel()
        stop_server(proc, 15)


def _off(shown_over_achieved: float) -> float:
    """How far a client's shown factor is from the achieved one (inf when it could not be measured)."""
    v = abs(shown_over_achieved - 1.0)
    return v if math.isfinite(v) else math.inf


def summary(name: str, m: dict[str, Any]) -> str:
    rows = m["rows"]
    col = {k: [r[k] for r in rows] for k in ("poses", "status", "achieved", "shown")}
    worst_shown = max(col["shown"], key=_off)
    rss0, rss1 = m["rss"]
    return (
        f"{name:<9} {min(col['poses']):>7.1f} {statistics.median(col['poses']):>7.1f} {min(col['status']):>7.1f} "
        f"{min(col['achieved']):>7.2f} {statistics.median(col['achieved']):>7.2f} {worst_shown:>7.2f} "
        f"{rss0:>6.0f}->{rss1:<6.0f} {100 * m['server_cpu']:>6.0f}% {100 * m['bench_cpu']:>6.0f}% {m['load']:>6.2f}"
    )


def verdict(m: dict[str, Any]) -> str:
    rows = m["rows"]
    poses = min(r["poses"] for r in rows)
    status = min(r["status"] for r in rows)
    shown = max(_off(r["shown"]) for r in rows)
    parts = [
        f"poses >= {GOAL_POSES:g}/s: {'met' if poses >= GOAL_POSES else 'NOT met'} ({poses:.1f})",
        f"status >= {GOAL_STATUS:g}/s: {'met' if status >= GOAL_STATUS else 'NOT met'} ({status:.1f})",
        f"shown = achieved within {100 * GOAL_SHOWN:g} %: {'met' if shown <= GOAL_SHOWN else 'NOT met'} "
        f"(worst {100 * shown:.0f} %)",
    ]
    return "; ".join(parts)


async def main_async(args: argparse.Namespace) -> None:
    print(
        machine_header(
            f"contention: server.py --scenario {SCENARIO}, {args.busy} busy processes beside it, {args.clients} clients"
        )
    )
    with baseline_tree(args.baseline) as base:
        trees = {"new": ROOT, "baseline": base}
        print(f"new: {describe(ROOT)}; baseline: {describe(base)}")
        results: dict[str, list[dict[str, Any]]] = {k: [] for k in trees}
        for _ in range(args.repeats):
            for name, tree in trees.items():  # paired: alternately
                results[name].append(await measure(tree, args))
        print(
            f"\n{'code':<9} {'poses/s':>7} {'':>7} {'status':>7} {'rtf':>7} {'':>7} {'shown/':>7} {'RSS MB':>14} "
            f"{'server':>7} {'bench':>7} {'load':>6}"
        )
        print(
            f"{'':<9} {'min':>7} {'median':>7} {'min/s':>7} {'min':>7} {'median':>7} {'achvd':>7} {'start->end':>14} "
            f"{'CPU':>7} {'CPU':>7} {'':>6}"
        )
        for name, ms in results.items():
            for m in ms:
                print(summary(name, m))
        for name, ms in results.items():
            for i, m in enumerate(ms):
                print(f"goal 5, {name} (round {i + 1}): {verdict(m)}")
        new = statistics.median(min(r["poses"] for r in m["rows"]) for m in results["new"])
        old = statistics.median(min(r["poses"] for r in m["rows"]) for m in results["baseline"])
        ratio = f"{new / old:.2f}x" if old > 0 else "baseline 0"
        print(f"slowest client's poses/s, new / baseline (median over rounds): {ratio}")
    print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--clients", type=int, default=10)
    ap.add_argument("--busy", type=int, default=2, help="busy processes beside the server")
    ap.add_argument("--window", type=float, default=20.0, help="seconds measured")
    ap.add_argument("--settle", type=float, default=5.0, help="seconds to wait after the clients are served")
    ap.add_argument("--repeats", type=int, default=1, help="rounds of (this tree, baseline)")
    ap.add_argument("--baseline", default=BASE_COMMIT)
    args = ap.parse_args()
    if args.clients < 1 or args.busy < 0 or args.window <= 0 or args.settle < 0 or args.repeats < 1:
        raise SystemExit("--clients >= 1, --busy >= 0, --window > 0, --settle >= 0 and --repeats >= 1, please")
    asyncio.run(main_async(args))


if __name__ == "__main__":
    main()
