"""A lecture hall on one command: N smr-viz servers behind nginx, each browser kept on its own server.

    python deploy/hall.py [--servers 2] [--host 127.0.0.1] [--port 8080] [--allow-origin ORIGIN ...]
                          [--upstream HOST:PORT ...] [--print-config] [--run-dir DIR] [-- SERVER.PY OPTIONS]

Starts ``--servers`` copies of ``server.py`` on this machine (ports PORT+1, PORT+2, ...; each with
its own worker processes, ``-- --workers W`` to choose) and nginx (Debian's ``nginx``; no root
needed: its pid, logs and temporary files are in ``--run-dir``) on HOST:PORT with
deploy/nginx/smr-viz.conf filled in, prints the address to open and runs until Ctrl-C (or
SIGTERM), which stops nginx and every server. A server that stops
is started again; meanwhile nginx sends its browsers to another server, where they get a fresh
robot and are told why. With ``--upstream`` (repeatable) the servers run elsewhere (start each with
``python server.py --host 0.0.0.0 --allow-origin http://PROXY:PORT``) and only nginx runs here;
``--print-config`` prints the nginx configuration instead of running anything.

Every option after ``--`` goes to each server.py as it is (``--workers``, ``--max-clients``,
``--scenario``, ``--cheap-lighting``, ...). The servers accept pages of the proxy's address (their
``--allow-origin``): http://127.0.0.1:PORT and http://localhost:PORT, this machine's addresses when
HOST is 0.0.0.0, and every ``--allow-origin`` given here (e.g. the name students type).
Bad options print one line and exit with status 2.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import NoReturn

ROOT = Path(__file__).resolve().parent.parent
TEMPLATE = Path(__file__).resolve().parent / "nginx" / "smr-viz.conf"
START_TIMEOUT = 600.0  # s for a server to serve (the first start on a machine compiles the kernels)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"hall.py: error: {message} (see --help)\n")
        raise SystemExit(2)


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer in 1..65535, got {text!r}") from None
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"must be an integer in 1..65535, got {port}")
    return port


def _servers(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number in 1..64, got {text!r}") from None
    if not 1 <= n <= 64:
        raise argparse.ArgumentTypeError(f"must be a whole number in 1..64, got {n}")
    return n


def _upstream(text: str) -> str:
    host, sep, port = text.rpartition(":")
    if not sep or not host or any(c.isspace() or c in ";{}#'\"" for c in text):
        raise argparse.ArgumentTypeError(f"must be HOST:PORT, got {text!r}")
    _port(port)
    return text


def parse_args(argv: list[str] | None = None) -> tuple[argparse.Namespace, list[str]]:
    argv = list(sys.argv[1:] if argv is None else argv)
    extra: list[str] = []
    if "--" in argv:
        i = argv.index("--")
        argv, extra = argv[:i], argv[i + 1 :]
    p = _Parser(description="N smr-viz servers behind nginx, each browser kept on its own server.")
    p.add_argument("--servers", type=_servers, default=2, help="servers to start on this machine (default 2)")
    p.add_argument(
        "--host", default="127.0.0.1", help="address nginx listens on (default 127.0.0.1; 0.0.0.0 for a hall)"
    )
    p.add_argument("--port", type=_port, default=8080, help="port nginx listens on (default 8080)")
    p.add_argument(
        "--first-server-port", type=_port, default=None, metavar="PORT",
        help="port of the first server on this machine (default PORT + 1; the others follow)",
    )  # fmt: skip
    p.add_argument(
        "--upstream", type=_upstream, action="append", default=[], metavar="HOST:PORT",
        help="a server running elsewhere (repeatable); no server is started here then",
    )  # fmt: skip
    p.add_argument("--allow-origin", action="append", default=[], metavar="ORIGIN", help="also accepted by the servers")
    p.add_argument("--print-config", action="store_true", help="print the nginx configuration and exit")
    p.add_argument("--run-dir", type=Path, default=None, help="where nginx keeps its files (default: a temporary one)")
    p.add_argument("--nginx", default=None, help="the nginx binary (default: nginx on the PATH, or /usr/sbin/nginx)")
    args = p.parse_args(argv)
    first = args.first_server_port or args.port + 1
    if not args.upstream and first + args.servers - 1 > 65535:
        p.error(f"--first-server-port {first} leaves no room for {args.servers} servers")
    return args, extra


def proxy_origins(host: str, port: int, extra: list[str]) -> list[str]:
    """The origins a browser sends for pages of the proxy: what each server must accept."""
    names = ["127.0.0.1", "localhost"]
    if host in ("0.0.0.0", "::"):
        with contextlib.suppress(OSError):
            names += [socket.gethostname(), socket.getfqdn()]
            names += [str(info[4][0]) for info in socket.getaddrinfo(socket.gethostname(), None, socket.AF_INET)]
    elif host not in names:
        names.append(host)
    origins = [f"http://{name}:{port}" for name in dict.fromkeys(n for n in names if n)]
    return list(dict.fromkeys([*origins, *extra]))


def nginx_config(run_dir: Path, listen: str, upstreams: list[str]) -> str:
    """deploy/nginx/smr-viz.conf with the run directory, the listening address and the servers filled in."""
    servers = "\n".join(f"        server {u} max_fails=1 fail_timeout=3s;" for u in upstreams)
    text = TEMPLATE.read_text()
    return text.replace("@RUN@", str(run_dir)).replace("@LISTEN@", listen).replace("@SERVERS@", servers)


def find_nginx(given: str | None) -> str | None:
    if given:
        return given if shutil.which(given) or Path(given).is_file() else None
    return shutil.which("nginx") or next((p for p in ("/usr/sbin/nginx",) if Path(p).is_file()), None)


@dataclass
class Server:
    """One server.py of this machine, restarted when it stops."""

    index: int
    port: int
    command: list[str]
    process: subprocess.Popen[str] | None = None
    started: float = 0.0
    serving: threading.Event = field(default_factory=threading.Event)
    quick_deaths: int = 0
    restart_at: float | None = None

    def start(self) -> None:
        self.serving.clear()
        self.started = time.monotonic()
        self.process = subprocess.Popen(
            self.command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"}, start_new_session=True,
        )  # fmt: skip
        threading.Thread(target=self._relay, args=(self.process,), daemon=True).start()

    def _relay(self, process: subprocess.Popen[str]) -> None:
        """Pass the server's output on, one line at a time with its number; notice when it serves."""
        assert process.stdout is not None
        for line in process.stdout:
            if "Open http" in line:
                self.serving.set()
            if line.strip() and not line.lstrip().startswith(("│", "╭", "╰")):  # not viser's banner
                print(f"[server {self.index}] {line.rstrip()}", flush=True)

    def stop(self) -> None:
        p = self.process
        if p is None or p.poll() is not None:
            return
        p.send_signal(signal.SIGTERM)  # server.py stops its robots and frees its port
        try:
            p.wait(20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(5)


def _wait_listening(host: str, port: int, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with contextlib.suppress(OSError), socket.create_connection((host, port), timeout=1.0):
            return True
        time.sleep(0.1)
    return False


def main(argv: list[str] | None = None) -> int:
    args, extra = parse_args(argv)
    host = "127.0.0.1" if args.host in ("0.0.0.0", "::") else args.host
    listen = f"[{args.host}]:{args.port}" if ":" in args.host else f"{args.host}:{args.port}"
    first = args.first_server_port or args.port + 1
    ports = [first + i for i in range(args.servers)]
    upstreams = args.upstream or [f"127.0.0.1:{p}" for p in ports]
    run_dir = args.run_dir or Path(tempfile.mkdtemp(prefix="smr-viz-hall-"))
    if args.print_config:
        print(nginx_config(run_dir, listen, upstreams), end="")
        return 0
    nginx = find_nginx(args.nginx)
    if nginx is None:
        sys.stderr.write("hall.py: error: nginx not found; install it with apt-get install -y nginx\n")
        return 2
    for sub in ("tmp/body", "tmp/proxy", "tmp/fastcgi", "tmp/uwsgi", "tmp/scgi"):
        (run_dir / sub).mkdir(parents=True, exist_ok=True)
    conf = run_dir / "nginx.conf"
    conf.write_text(nginx_config(run_dir, listen, upstreams))
    # -p, -c and -e: every file nginx opens is in the run directory (no root, nothing in /var/log or /run)
    command = [nginx, "-p", str(run_dir), "-c", str(conf), "-e", str(run_dir / "error.log")]
    check = subprocess.run([*command, "-t", "-q"], capture_output=True, text=True)
    if check.returncode != 0:
        sys.stderr.write(f"hall.py: error: nginx refused the configuration: {check.stderr.strip()}\n")
        return 2

    origins = proxy_origins(args.host, args.port, args.allow_origin)
    allow = [a for o in origins for a in ("--allow-origin", o)]
    servers = [
        Server(i, p, [sys.executable, str(ROOT / "server.py"), "--host", "127.0.0.1", "--port", str(p), *allow, *extra])
        for i, p in enumerate(ports if not args.upstream else [])
    ]
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    signal.signal(signal.SIGINT, lambda *_: done.set())
    proxy: subprocess.Popen[bytes] | None = None
    try:
        for s in servers:
            s.start()
        deadline = time.monotonic() + START_TIMEOUT
        for s in servers:
            while not s.serving.wait(0.2):
                assert s.process is not None
                if done.is_set() or s.process.poll() is not None or time.monotonic() > deadline:
                    sys.stderr.write(f"hall.py: error: server {s.index} (port {s.port}) did not start serving\n")
                    return 1
        proxy = subprocess.Popen([*command, "-g", "daemon off;"])
        if not _wait_listening(host, args.port, 30.0):
            sys.stderr.write(f"hall.py: error: nginx did not listen on {listen} (see {run_dir / 'error.log'})\n")
            return 1
        where = f" (or this machine's address, port {args.port})" if args.host in ("0.0.0.0", "::") else ""
        print(
            f"smr-viz hall: {len(upstreams)} servers behind nginx, each browser on its own. "
            f"Open http://{host}:{args.port}{where}  (Ctrl-C to stop)",
            flush=True,
        )
        while not done.wait(0.5):
            if proxy.poll() is not None:
                sys.stderr.write(
                    f"hall.py: error: nginx stopped (status {proxy.returncode}; see {run_dir}/error.log)\n"
                )
                return 1
            _keep_up(servers)
    finally:
        if proxy is not None and proxy.poll() is None:
            proxy.send_signal(signal.SIGQUIT)  # graceful: finish the open connections' frames, then exit
            try:
                proxy.wait(10)
            except subprocess.TimeoutExpired:
                proxy.kill()
        for s in servers:
            s.restart_at = None
            s.stop()
    print("smr-viz hall: stopped", flush=True)
    return 0


def _keep_up(servers: list[Server]) -> None:
    """Start again every server that stopped (after a pause that grows while it keeps stopping at once)."""
    now = time.monotonic()
    for s in servers:
        p = s.process
        if s.restart_at is not None:
            if now >= s.restart_at:
                s.restart_at = None
                print(f"smr-viz hall: starting server {s.index} again", flush=True)
                s.start()
        elif p is not None and p.poll() is not None:
            s.quick_deaths = s.quick_deaths + 1 if now - s.started < 10.0 else 0
            pause = (0.0, 1.0, 2.0, 5.0, 10.0, 30.0)[min(s.quick_deaths, 5)]
            s.restart_at = now + pause
            print(
                f"smr-viz hall: server {s.index} (port {s.port}) stopped with status {p.returncode}; its browsers "
                f"move to another server; starting it again{f' in {pause:g} s' if pause else ''}",
                flush=True,
            )


if __name__ == "__main__":
    sys.exit(main())
