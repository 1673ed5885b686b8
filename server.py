"""Serve the live smr-viz app: ``python server.py [--host H] [--port P] [--scenario NAME|PATH ...] [--cheap-lighting] [--shared] [--lecturer]``.

``--lecturer``: one robot for the class, steered only by the tabs opened at the sign-in address printed
on the console (smr_viz.app.classroom); the other tabs watch it without controls. One process (not
with ``--workers``).

``--plot-hz HZ`` sets the refresh rate of the plots, trail and markers (default 10).
``--workers N`` spreads the tabs' robots over N processes (default: one per core; 1 with ``--shared``);
``--max-clients N`` is the most tabs served at once (a later one is told the server is full).
The preset dropdown offers the bundled scenarios and the files named with ``--scenario``,
loaded once at start; the first ``--scenario`` is the one shown first. ``--sweep RESULT.parquet``
(repeatable) offers a design-space sweep's result in the sweep map tab, read once at start.
Prints the URL to open and runs until interrupted (Ctrl-C stops every simulation
loop, frees the port and exits with status 0). Bad flags or a bad scenario print
one line saying what is wrong and exit with status 2.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import sys
import threading
from collections.abc import Callable
from typing import NoReturn


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"server.py: error: {message} (see --help)\n")
        raise SystemExit(2)


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer in 1..65535, got {text!r}") from None
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"must be an integer in 1..65535, got {port}")
    return port


def _plot_hz(text: str) -> float:
    try:
        hz = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of Hz in (0, 60], got {text!r}") from None
    if not 0 < hz <= 60:
        raise argparse.ArgumentTypeError(f"must be a number of Hz in (0, 60], got {hz:g}")
    return hz


def _count(what: str, top: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a whole number in 1..{top}, got {text!r}") from None
        if not 1 <= n <= top:
            raise argparse.ArgumentTypeError(f"must be a whole number in 1..{top}, got {n}")
        return n

    parse.__name__ = what  # argparse names the type in its messages
    return parse


def _origin(text: str) -> str:
    from smr_viz.app.guard import normalize_origin

    try:
        return normalize_origin(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _check_host(host: str) -> str | None:
    """Why ``host`` cannot be listened on, or None (viser retries ports forever on a bad address)."""
    try:
        family, kind, proto, _, addr = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM)[0]
        with socket.socket(family, kind, proto) as s:
            s.bind(addr)
    except OSError as e:
        return f"--host {host!r} is not an address of this machine ({e.strerror or e}); use 127.0.0.1 or 0.0.0.0"
    return None


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    from smr_viz.app.app import DEFAULT_SCENARIO
    from smr_viz.app.workers import MAX_WORKERS, PER_WORKER, default_workers
    from smr_viz.scenarios import bundled_scenarios

    p = _Parser(description="The live smr-viz app: a self-balancing robot in the browser.")
    p.add_argument(
        "--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1; 0.0.0.0 for a classroom)"
    )
    p.add_argument("--port", type=_port, default=8080, help="port (default 8080; the next free one if taken)")
    p.add_argument(
        "--scenario", action="append", metavar="NAME|PATH",
        help=f"bundled scenario ({', '.join(bundled_scenarios())}) or a path to a .json file, offered as a preset; "
        f"repeat it to offer several; the first is shown first (default {DEFAULT_SCENARIO})",
    )  # fmt: skip
    p.add_argument("--cheap-lighting", action="store_true", help="no shadows, no environment map (software WebGL)")
    p.add_argument(
        "--shared", action="store_true", help="one robot for every client (a lecturer's demo) instead of one per tab"
    )
    p.add_argument(
        "--lecturer", action="store_true",
        help="lecturer mode: one robot for everybody, steered only by the tabs opened at the sign-in address "
        "printed on this console; every other tab watches (no controls)",
    )  # fmt: skip
    p.add_argument(
        "--allow-origin", type=_origin, action="append", default=[], metavar="ORIGIN",
        help="also let pages from ORIGIN (scheme://host[:port], e.g. a reverse proxy's) connect; repeatable. "
        "Without it only the server's own address may (a page from anywhere else gets 403)",
    )  # fmt: skip
    p.add_argument(
        "--sweep", action="append", default=[], metavar="RESULT.parquet",
        help="a result of 'smr-viz sweep' to offer in the sweep map tab (read once at start); repeatable",
    )  # fmt: skip
    p.add_argument(
        "--plot-hz", type=_plot_hz, default=10.0,
        help="refresh rate of the plots, the trail and the markers (default 10; 5 halves their server cost)",
    )  # fmt: skip
    p.add_argument(
        "--workers", type=_count("workers", MAX_WORKERS), default=None, metavar="N",
        help=f"processes the tabs' robots are spread over (default: one per core, here {default_workers()}; "
        "1 with --shared)",
    )  # fmt: skip
    p.add_argument(
        "--max-clients", type=_count("max-clients", 100_000), default=None, metavar="N",
        help=f"most tabs served at once; a later one is told the server is full (default {PER_WORKER} per worker)",
    )  # fmt: skip
    args = p.parse_args(argv)
    if args.shared and args.workers not in (None, 1):
        p.error("--shared runs one robot for everybody in one process: leave out --workers")
    if args.lecturer and args.workers not in (None, 1):
        p.error("--lecturer runs one robot for the class in one process: leave out --workers")
    if args.workers is None:
        args.workers = 1 if args.shared or args.lecturer else default_workers()
    if args.max_clients is None:
        args.max_clients = PER_WORKER * args.workers
    return args


def _load_sweeps(paths: list[str]) -> tuple[dict, str | None]:
    """The sweep results named on the command line, by file name, or why one cannot be offered."""
    if not paths:
        return {}, None
    from smr_viz.app.sweep_view import matplotlib_missing
    from smr_viz.designsweep.heatmap import HeatmapError, load_result
    from smr_viz.params import shown

    missing = matplotlib_missing()
    if missing is not None:
        return {}, missing
    out: dict = {}
    for text in paths:
        name = os.path.basename(text) or text
        if name in out:
            return {}, f"two results are named {shown(name)}; give each file a name of its own"
        try:
            out[name] = load_result(text)
        except HeatmapError as e:
            return {}, str(e)
    return out, None


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    problem = _check_host(args.host)
    if problem is not None:
        sys.stderr.write(f"server.py: error: {problem}\n")
        return 2
    from smr_viz.app.app import DEFAULT_SCENARIO, App
    from smr_viz.app.backends import LIVE
    from smr_viz.app.classroom import new_token
    from smr_viz.app.guard import is_loopback
    from smr_viz.app.workers import Supervisor, WorkerConfig
    from smr_viz.lessons import LessonError, load_lessons
    from smr_viz.scenarios import Scenario, ScenarioError, load_scenario

    sweeps, problem = _load_sweeps(args.sweep)
    if problem is not None:
        sys.stderr.write(f"server.py: error: --sweep: {problem}\n")
        return 2
    try:
        lessons = load_lessons()  # once, here; a worker process reads the same files when it starts
    except LessonError as e:
        sys.stderr.write(f"server.py: error: lessons: {e}\n")
        return 2
    loaded: list[Scenario] = []
    try:
        for text in args.scenario or [DEFAULT_SCENARIO]:
            scn = load_scenario(text)
            if any(s.name == scn.name and s != scn for s in loaded):
                raise ScenarioError(
                    f"{text}: another --scenario is also named {scn.name!r}; give each a name of its own"
                )
            loaded.append(scn)
        # the server reads its scenario files here, once; a client only ever picks one of them by name
        app: App | Supervisor
        if args.workers > 1:
            config = WorkerConfig(
                args.host, loaded[0], tuple(loaded), tuple(args.allow_origin), args.cheap_lighting, args.plot_hz,
                args.max_clients, tuple(sweeps.items()),
            )  # fmt: skip
            app = Supervisor(config, args.workers, args.port)
        else:
            app = App(
                args.host, args.port, loaded[0], scenarios=loaded, sweeps=sweeps, allow_origins=args.allow_origin,
                cheap_lighting=args.cheap_lighting, shared=args.shared, plot_hz=args.plot_hz,
                max_clients=args.max_clients, lessons=lessons, lecturer=new_token() if args.lecturer else None,
            )  # fmt: skip
    except ScenarioError as e:
        sys.stderr.write(f"server.py: error: --scenario: {e}\n")
        return 2
    scenario = app.scenario
    if not is_loopback(args.host):
        sys.stderr.write(
            f"server.py: warning: listening on {args.host}, which other machines can reach: anyone who reaches "
            "the port can steer the robots and see every scene (there is no authentication); use the default "
            "--host 127.0.0.1 unless you mean to serve a network you trust\n"
        )
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    try:
        try:
            app.start()
        except OSError as e:
            sys.stderr.write(f"server.py: error: cannot listen on {args.host}:{args.port}: {e}\n")
            return 2
        if args.lecturer:
            mode = "lecturer mode: one robot, steered from the sign-in address below"
        else:
            mode = "one robot for all clients" if args.shared else "one robot per browser tab"
        mode += f", {args.workers} worker processes" if args.workers > 1 else ""
        mode += f", at most {args.max_clients} tabs"
        where = f" (or this machine's address, port {app.port})" if args.host in ("0.0.0.0", "::") else ""
        print(f"smr-viz: scenario {scenario.name!r}, {mode}. Open {app.url}{where}  (Ctrl-C to stop)", flush=True)
        if isinstance(app, App) and app.lecturer_url is not None:
            print(
                f"smr-viz: lecturer, sign in at {app.lecturer_url} (keep it to yourself: whoever opens it steers; "
                "it redirects to the plain address, and the students open the address above)",
                flush=True,
            )
        if LIVE.state == "compiling":
            print(
                "smr-viz: the first start of this version on this machine: the kernels are compiled in the background "
                "(a few minutes on a busy machine); until then the robots run on the interpreted kernels (the status line says so)",
                flush=True,
            )
        while not done.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()
    print("smr-viz: stopped", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
