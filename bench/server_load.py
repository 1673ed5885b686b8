"""Server load: CPU per connected client at real time, how many clients one machine holds with 1 and 2
worker processes against the baseline, and the delay from a GUI update message to the first step that uses it.

    python bench/server_load.py [--configs baseline 1 2] [--clients 1 5 10 20 30 40] [--window 8]
                                [--no-push] [--latency-samples 20] [--plot-hz 10] [--baseline REV]

Load. For each configuration (``baseline``: the baseline revision's server.py, one process as it
ran then; ``N``: this tree's ``server.py --workers N``) it starts the server (``--cheap-lighting``,
one robot per client: each tab gets its own simulation loop, poses at 60 Hz, plots at 10 Hz; no
client limit) and connects raw websocket clients (bench/_viser_client.py) that read everything
the server sends, as a browser tab would, and push their robot once a second (``--no-push``: robots
left to come to rest, as the figures before the classroom work were taken). At each client count it
waits for the new robots to settle, then measures over --window seconds: the CPU of the server's
processes (its workers included, from /proc), the simulated time each robot advanced (read from
the status line its client receives), the frames with poses and the plot updates each client
received, and this process's own CPU (the clients share the machine with the server). A count is
"held" when every robot advances at >= 0.95x real time and every client gets its frames at full
rate: at least 0.95 x 10 status-line refreshes per second (the status line is refreshed every 6th
frame of the 60 Hz loop and its text always changes while the robot runs). Per client: the server's
CPU above its idle CPU divided by the clients, at the largest count held. Stops a configuration
after the first count that is not held.

Latency. Runs the same app in this process (smr_viz.app.app.App, what server.py starts), connects
one raw client over loopback and, --latency-samples times, sends a GuiUpdateMessage that moves the
"sigma (CL constant)" slider. The simulator of that client's session is wrapped to timestamp each
call of step(); the delay is from the send to the first step() that runs with the new sigma.

Loopback only; bounded loops; every server is stopped at the end. Exit status 0 always.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import statistics
import time
from pathlib import Path

import _viser_client as vc
from _common import machine_header
from _servers import (
    DEFAULT_BASELINE,
    ROOT,
    baseline_tree,
    free_port,
    start_server,
    stop_server,
    tree_cpu_seconds,
    wait_for_url,
    wait_quiet,
)

GOAL_CLIENTS = 30
GOAL_PER_CLIENT = 0.03  # of a core, at full frame rate
HELD_RTF = 0.95
STATUS_HZ = 10.0  # status-line refreshes per second at the full 60 Hz frame rate


def _held(row: dict[str, float]) -> bool:
    return row["rtf_min"] >= HELD_RTF and row["status_hz_min"] >= HELD_RTF * STATUS_HZ


async def _pusher(client: vc.Client, phase: float) -> None:
    """Push the robot once a second (a student at work): every frame then has poses to send."""
    deadline = time.perf_counter() + 60
    while client.find_gui("Push") is None and time.perf_counter() < deadline:
        await asyncio.sleep(0.05)
    uuid = client.find_gui("Push")
    if uuid is None:
        return
    await asyncio.sleep(phase)
    while True:
        await client.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": True}})
        await asyncio.sleep(1.0)


async def measure_load(
    label: str, root: Path, server_args: list[str], args: argparse.Namespace
) -> list[dict[str, float]]:
    proc, port = start_server(root, "--cheap-lighting", "--plot-hz", f"{args.plot_hz:g}", *server_args)
    clients: list[vc.Client] = []
    tasks: list[asyncio.Task[None]] = []
    rows: list[dict[str, float]] = []
    try:
        await asyncio.to_thread(wait_for_url, proc)
        await asyncio.to_thread(wait_quiet, proc.pid)  # the other workers start
        # the idle server (no client) as the baseline
        c0, w0 = tree_cpu_seconds(proc.pid), time.perf_counter()
        await asyncio.sleep(min(args.window, 3.0))
        idle = (tree_cpu_seconds(proc.pid) - c0) / (time.perf_counter() - w0)
        rows.append({"clients": 0, "server_cpu": idle})
        print(f"{label}: idle server {100 * idle:.1f}% of a core", flush=True)
        for n in args.clients:
            while len(clients) < n:
                c, reader = await vc.connect_tab(port)
                clients.append(c)
                tasks.append(reader)
                if args.push:
                    tasks.append(asyncio.create_task(_pusher(c, (len(clients) % 10) / 10)))
            await asyncio.sleep(args.settle)
            t_start = [c.sim_time() for c in clients]
            poses0 = [c.pose_frames for c in clients]
            plots0 = [c.plot_updates for c in clients]
            status0 = [c.status_updates for c in clients]
            bytes0 = sum(c.bytes for c in clients)
            s0, me0, w0 = tree_cpu_seconds(proc.pid), time.process_time(), time.perf_counter()
            await asyncio.sleep(args.window)
            wall = time.perf_counter() - w0
            server = (tree_cpu_seconds(proc.pid) - s0) / wall
            me = (time.process_time() - me0) / wall
            t_end = [c.sim_time() for c in clients]
            rtfs = [
                (b - a) / wall if a is not None and b is not None else float("nan")
                for a, b in zip(t_start, t_end, strict=True)
            ]
            row = {
                "clients": n,
                "server_cpu": server,
                "per_client": (server - idle) / n,
                "client_cpu": me,
                "rtf_min": min(rtfs),
                "rtf_median": statistics.median(rtfs),
                "poses_hz": min((c.pose_frames - p) / wall for c, p in zip(clients, poses0, strict=True)),
                "plots_hz": statistics.median(
                    (c.plot_updates - p) / wall for c, p in zip(clients, plots0, strict=True)
                ),
                "status_hz_min": min((c.status_updates - p) / wall for c, p in zip(clients, status0, strict=True)),
                "mbit": (sum(c.bytes for c in clients) - bytes0) * 8 / wall / 1e6,
                "load1": os.getloadavg()[0],
            }
            rows.append(row)
            held = _held(row)
            print(
                f"{label:<16} {n:>7} {100 * server:>11.1f}% {100 * row['per_client']:>10.1f}% {100 * me:>10.1f}% "
                f"{row['rtf_min']:>8.2f} {row['rtf_median']:>8.2f} {row['status_hz_min']:>8.1f} "
                f"{row['poses_hz']:>8.1f} {row['plots_hz']:>8.1f} {row['mbit']:>8.1f} {row['load1']:>6.2f}  "
                f"{'held' if held else 'NOT held'}",
                flush=True,
            )
            if not held:
                break
    finally:
        for t in tasks:
            t.cancel()
        for c in clients:
            await c.ws.close()
        await asyncio.to_thread(stop_server, proc)
    return rows


async def measure_latency(samples: int) -> list[float]:
    """Delays (s) from sending a slider update to the first step() that uses the new value."""
    from smr_viz.app.app import App

    app = App("127.0.0.1", free_port(), cheap_lighting=True)
    await asyncio.to_thread(app.start)
    delays: list[float] = []
    try:
        client = await vc.connect(app.port)
        reader = asyncio.create_task(client.read_forever())
        deadline = time.perf_counter() + 30.0
        while (client.find_gui("sigma (CL constant)") is None or not app.sessions) and time.perf_counter() < deadline:
            await asyncio.sleep(0.01)
        uuid = client.find_gui("sigma (CL constant)")
        if uuid is None or not app.sessions:
            raise RuntimeError("no sigma slider or no session within 30 s")
        session = next(iter(app.sessions.values()))
        sim = session.loop.sim
        calls: list[tuple[float, float]] = []  # (time of a step() call, sigma in force)
        inner = sim.step

        def timed_step(n: int = 1) -> str:
            calls.append((time.perf_counter(), sim.gains.sigma))
            return inner(n)

        sim.step = timed_step  # type: ignore[method-assign]
        sigma0 = sim.gains.sigma
        for i in range(samples):
            value = round(sigma0 * (1.0 + 0.01 * (1 + i % 5)) if i % 2 == 0 else sigma0, 6)
            await asyncio.sleep(0.05 + 0.0137 * (i % 7))  # send at varying phases of the 60 Hz loop
            mark = len(calls)
            t_send = time.perf_counter()
            await client.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}})
            t_end = time.perf_counter() + 2.0
            used = None
            while used is None and time.perf_counter() < t_end:
                await asyncio.sleep(0.001)
                used = next((t for t, s in calls[mark:] if s == value and t >= t_send), None)
            if used is None:
                raise RuntimeError(f"sigma = {value} never reached the simulator")
            delays.append(used - t_send)
        await client.ws.close()
        reader.cancel()
    finally:
        await asyncio.to_thread(app.stop)
    return delays


def _summary(label: str, rows: list[dict[str, float]]) -> tuple[int, float | None]:
    """(clients held, per-client CPU at the largest count held) of one configuration."""
    held = [r for r in rows[1:] if _held(r)]
    if not held:
        return 0, None
    best = max(held, key=lambda r: r["clients"])
    return int(best["clients"]), best["per_client"]


async def main_async(args: argparse.Namespace) -> None:
    print(machine_header(f"server_load: one robot per client, poses 60 Hz, plots {args.plot_hz:g} Hz"))
    print(
        f"clients {'push their robot once a second' if args.push else 'leave their robots to come to rest'}; "
        f"configurations: {' '.join(args.configs)}"
    )
    print(
        f"\n{'server':<16} {'clients':>7} {'server CPU':>12} {'per client':>11} {'bench CPU':>11} {'rtf min':>8} "
        f"{'rtf med':>8} {'status/s':>8} {'poses/s':>8} {'plots/s':>8} {'Mbit/s':>8} {'load':>6}"
    )
    summary: list[tuple[str, int, float | None]] = []
    for config in args.configs:
        if config == "baseline":
            label, root, server_args = f"baseline {args.baseline}", baseline_tree(args.baseline), []
        else:
            label, root = f"workers {config}", ROOT
            server_args = ["--workers", config, "--max-clients", "100000"]
        try:
            rows = await measure_load(label, root, server_args, args)
        except Exception as e:  # report and go on with the next configuration
            print(f"{label}: failed: {type(e).__name__}: {e}", flush=True)
            continue
        summary.append((label, *_summary(label, rows)))

    print(
        f"\n{'server':<16} {'clients held':>12} {'per client':>11}   (held: >= {HELD_RTF}x real time, full frame rate)"
    )
    for label, held, per in summary:
        per_text = f"{100 * per:.1f}%" if per is not None else "-"
        print(f"{label:<16} {held:>12} {per_text:>11}")
    most = max((h for _, h, _ in summary), default=0)
    print(
        f"goal: {GOAL_CLIENTS} clients held ({'met' if most >= GOAL_CLIENTS else 'NOT met'} by the best configuration), "
        f"<= {100 * GOAL_PER_CLIENT:g}% of a core per client"
    )

    if args.latency_samples > 0:
        delays = await measure_latency(args.latency_samples)
        ms = sorted(1e3 * d for d in delays)
        print(
            f"\nGUI update -> first step using it ({len(ms)} samples, in-process app, loopback websocket): "
            f"median {statistics.median(ms):.1f} ms, max {ms[-1]:.1f} ms, min {ms[0]:.1f} ms "
            f"(the loop drains its mailbox once per 60 Hz tick: <= 16.7 ms plus the callback's hop)"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--configs", nargs="+", default=["baseline", "1", "2"],
        help="'baseline' (the baseline revision, one process) and/or worker counts of this tree",
    )  # fmt: skip
    ap.add_argument("--clients", type=int, nargs="+", default=[1, 5, 10, 20, 30, 40])
    ap.add_argument("--window", type=float, default=8.0, help="seconds measured at each client count")
    ap.add_argument("--settle", type=float, default=3.0, help="seconds to wait after connecting new clients")
    ap.add_argument("--no-push", dest="push", action="store_false", help="clients do not push their robots")
    ap.add_argument("--latency-samples", type=int, default=20)
    ap.add_argument("--plot-hz", type=float, default=10.0, help="server.py --plot-hz (plots, trail, markers)")
    ap.add_argument("--baseline", default=DEFAULT_BASELINE, help="the revision 'baseline' runs")
    args = ap.parse_args()
    if any(n < 1 for n in args.clients) or args.clients != sorted(args.clients):
        raise SystemExit(f"--clients must be increasing positive counts, got {args.clients}")
    if any(c != "baseline" and not (c.isdigit() and int(c) >= 1) for c in args.configs):
        raise SystemExit(f"--configs takes 'baseline' and worker counts >= 1, got {args.configs}")
    asyncio.run(main_async(args))


if __name__ == "__main__":
    main()
