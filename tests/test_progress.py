"""Progress bars on stderr (smr_viz.progress): drawn for a person at a terminal, never into a pipe or with --quiet."""

from __future__ import annotations

import fcntl
import os
import pty
import re
import select
import struct
import subprocess
import sys
import termios
import time

import pytest
from helpers import ROOT

from smr_viz.cli import main

# the commands that run long, each cut short, run with the bar shown from the first moment (not after 1 s)
COMMANDS = [
    ["simulate", "switching", "--duration", "3"],
    ["table2", "--theta0", "0.3"],
    ["roa", "--theta0", "-1", "1", "5", "--theta-dot0", "-1", "1", "3", "--duration", "1"],
    ["saturation-sweep", "attitude", "--umax", "5"],
]
_IN_A_TERMINAL = "import sys; import smr_viz.progress as P; P.SHOW_AFTER = 0.0; from smr_viz.cli import main; sys.exit(main(sys.argv[1:]))"
_BAR = re.compile(rb"\d+%\|")  # tqdm's "  40%|####      | ..."


def _in_a_pty(args: list[str], timeout: float = 300.0) -> tuple[int, bytes]:
    """Run the CLI with stderr (and stdout) on a pseudo-terminal; returns (exit status, what the terminal got)."""
    leader, follower = pty.openpty()
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # a terminal 100 columns wide
    proc = subprocess.Popen(
        [sys.executable, "-c", _IN_A_TERMINAL, *args], stdin=subprocess.DEVNULL, stdout=follower, stderr=follower,
        cwd=ROOT, env={**os.environ, "COLUMNS": "100"},
    )  # fmt: skip
    os.close(follower)
    got = b""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready, _, _ = select.select([leader], [], [], 0.5)
        if ready:
            try:
                chunk = os.read(leader, 65536)
            except OSError:  # the child closed the terminal
                break
            if not chunk:
                break
            got += chunk
        elif proc.poll() is not None:
            break
    os.close(leader)
    return proc.wait(timeout=60), got


@pytest.mark.parametrize("args", COMMANDS, ids=[c[0] for c in COMMANDS])
def test_a_long_command_draws_a_bar_on_a_terminal(args: list[str]) -> None:
    code, got = _in_a_pty(args)
    assert code == 0, got[-2000:]
    assert _BAR.search(got), got[-2000:]
    assert b"100%|" in got or b"\r" in got  # redrawn in place, then erased (leave=False)


def test_quiet_draws_no_bar_even_on_a_terminal() -> None:
    code, got = _in_a_pty([*COMMANDS[0], "--quiet"])
    assert code == 0 and not _BAR.search(got), got[-2000:]


@pytest.mark.parametrize("args", COMMANDS, ids=[c[0] for c in COMMANDS])
def test_no_bar_when_stderr_is_not_a_terminal(args: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    import smr_viz.progress as P

    old, P.SHOW_AFTER = P.SHOW_AFTER, 0.0
    try:
        assert main(args) == 0
    finally:
        P.SHOW_AFTER = old
    assert capsys.readouterr().err == ""
