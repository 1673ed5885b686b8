"""Telling a tab that the process which ran its robot is gone: tokens, their liveness, the stored list."""

from __future__ import annotations

import asyncio
import json
import os
import subprocess
import sys
import time
from typing import Any

import pytest

from smr_viz.app import tabs


def dead_pid_token() -> str:
    """The token of a process of this machine that has ended."""
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    token = tabs.process_token(proc.pid)
    proc.kill()
    proc.wait()
    return token


def test_this_process_is_alive_an_ended_one_is_not_another_machines_is_unknown() -> None:
    assert tabs.token_alive(tabs.process_token()) is True
    assert tabs.token_alive(dead_pid_token()) is False
    machine, pid, ticks = tabs.process_token().split(".")
    assert tabs.token_alive(f"{'0' * 12 if machine != '0' * 12 else '1' * 12}.{pid}.{ticks}") is None


def test_a_killed_process_not_yet_reaped_by_its_parent_is_not_alive() -> None:
    # A server killed behind the hall (or a worker behind its supervisor) stays a zombie until its parent
    # polls it; a browser that reconnects in that moment must still be told its robot is gone.
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        token = tabs.process_token(proc.pid)
        assert tabs.token_alive(token) is True
        proc.kill()
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not _zombie(proc.pid):
            time.sleep(0.01)
        assert _zombie(proc.pid), "the killed child did not become a zombie"
        assert tabs.token_alive(token) is False
    finally:
        proc.kill()
        proc.wait()


def _zombie(pid: int) -> bool:
    with open(f"/proc/{pid}/stat", "rb") as f:
        stat = f.read()
    return stat[stat.rindex(b")") + 2 :].split()[0] == b"Z"


def test_a_reused_pid_is_not_the_process_that_had_it() -> None:
    machine, pid, ticks = tabs.process_token().split(".")
    assert tabs.token_alive(f"{machine}.{pid}.{int(ticks) + 1}") is False


@pytest.mark.parametrize(
    "stored",
    [None, "", "not json", "{}", "[1, 2]", json.dumps(["x" * 30]), "[" * 5000, json.dumps(["../../etc"]), 7],
)
def test_a_stored_value_that_is_not_a_list_of_tokens_gives_none(stored: Any) -> None:
    assert tabs.parse_tokens(stored) == []


def test_the_stored_list_is_bounded_and_keeps_the_newest() -> None:
    many = [f"{'a' * 12}.{i}.1" for i in range(30)]
    assert tabs.parse_tokens(json.dumps(many)) == many[-tabs.MAX_TOKENS :]


def test_a_dead_process_in_the_list_means_the_robot_was_lost_once() -> None:
    own = tabs.process_token()
    dead = dead_pid_token()
    lost, value = tabs.handover(json.dumps([dead]), own)
    assert lost and json.loads(value) == [own]
    lost_again, value_again = tabs.handover(value, own)  # the next tab of this browser is not told again
    assert not lost_again and json.loads(value_again) == [own]


def test_a_first_visit_or_a_live_sibling_tab_means_nothing_was_lost() -> None:
    own = tabs.process_token()
    parent = tabs.process_token(os.getppid())  # another process that runs: a tab of this browser on it
    assert tabs.handover(None, own) == (False, json.dumps([own]))
    lost, value = tabs.handover(json.dumps([parent]), own)
    assert not lost and json.loads(value) == [parent, own]


class FakeClient:
    def __init__(self, stored: str | None, fail: Exception | None = None) -> None:
        self.stored = stored
        self.fail = fail
        self.written: list[tuple[str, str]] = []
        self.local_storage = self

    def get_item(self, key: str, timeout: float | None = None) -> str | None:
        if self.fail is not None:
            raise self.fail
        return self.stored

    def set_item(self, key: str, value: str) -> None:
        self.written.append((key, value))


def test_follow_tells_a_tab_whose_robot_was_lost_and_stores_the_new_list() -> None:
    told: list[tuple[str, str]] = []
    client = FakeClient(json.dumps([dead_pid_token()]))
    assert asyncio.run(tabs.follow(client, lambda title, body: told.append((title, body))))
    assert told and told[0][0] == tabs.LOST_TITLE
    assert client.written == [(tabs.KEY, json.dumps([tabs.process_token()], separators=(",", ":")))]


@pytest.mark.parametrize("fail", [RuntimeError("the client disconnected"), TimeoutError("no answer")])
def test_follow_gives_up_quietly_when_the_tab_does_not_answer(fail: Exception) -> None:
    told: list[Any] = []
    client = FakeClient(None, fail)
    assert not asyncio.run(tabs.follow(client, lambda *a: told.append(a)))
    assert told == [] and client.written == []
