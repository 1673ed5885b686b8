"""The analyses' background thread (smr_viz.app.background): off the caller's thread, one job per owner and kind,
superseded jobs stop, results cached by key, failures reported in words."""

from __future__ import annotations

import threading

from helpers import wait_for

from smr_viz.app.background import Cancelled, Job, Worker


def _job(owner: object, key: object, run, out: list, kind: str = "roa", **kw) -> Job:
    return Job(owner, kind, key, run, out.append, **kw)


def test_a_job_runs_in_the_worker_thread_with_its_progress_and_its_result_is_cached() -> None:
    w = Worker(nice=0)
    out: list = []
    seen: list[float] = []
    caller = threading.get_ident()

    def run(progress):
        for k in range(4):
            progress((k + 1) / 4)
        return ("map", threading.get_ident())

    assert not w.submit(_job(1, "a", run, out, progress_cb=seen.append))
    wait_for(lambda: out, what="the result")
    assert out[0][0] == "map" and out[0][1] != caller and caller not in w.threads
    assert seen == [0.25, 0.5, 0.75, 1.0]
    again: list = []
    assert w.submit(_job(2, "a", lambda p: 1 / 0, again))  # another owner, the same key: the cached result, at once
    assert again == out


def test_a_newer_job_of_the_same_owner_and_kind_supersedes_the_running_one() -> None:
    w = Worker(nice=0)
    started, release = threading.Event(), threading.Event()
    first: list = []
    second: list = []
    stopped: list[bool] = []

    def slow(progress):
        started.set()
        release.wait(5.0)
        try:
            progress(0.5)
        except Cancelled:
            stopped.append(True)
            raise
        return "old"

    w.submit(_job("me", 1, slow, first))
    started.wait(5.0)
    w.submit(_job("me", 2, lambda p: "new", second))
    release.set()
    wait_for(lambda: second, what="the newer result")
    assert second == ["new"] and first == [] and stopped == [True]
    wait_for(lambda: not w.busy("me"), what="the worker to be idle")


def test_a_failure_is_reported_in_one_line_and_the_worker_keeps_serving() -> None:
    w = Worker(nice=0)
    failed: list[str] = []
    w.submit(
        Job("me", "roa", 1, lambda p: (_ for _ in ()).throw(ValueError("too stiff")), lambda r: None, failed.append)
    )
    wait_for(lambda: failed, what="the failure")
    assert failed == ["ValueError: too stiff"]
    out: list = []
    w.submit(_job("me", 2, lambda p: 42, out))
    wait_for(lambda: out, what="the next result")
    assert out == [42]


def test_cancel_drops_an_owners_waiting_jobs() -> None:
    w = Worker(nice=0)
    gate = threading.Event()
    out: list = []
    w.submit(_job("a", 1, lambda p: gate.wait(5.0) and "a1", out))
    w.submit(_job("b", 1, lambda p: "b1", out, kind="locus"))
    w.cancel("b")
    gate.set()
    wait_for(lambda: out, what="a's result")
    wait_for(lambda: not w.busy(), what="the worker to be idle")
    assert out == ["a1"]
