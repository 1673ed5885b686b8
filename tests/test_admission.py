"""The gate: a limit on the clients served at once, and a spread of the tabs over the workers."""

from __future__ import annotations

import multiprocessing

import pytest

from smr_viz.app.admission import ELSEWHERE_CODE, FULL_CODE, NOT_SERVING, SPREAD, Gate, full_reason


def test_one_process_serves_up_to_the_limit_then_says_it_is_full() -> None:
    gate = Gate(3)
    gate.open()
    assert [gate.enter() for _ in range(3)] == [None, None, None]
    refusal = gate.enter()
    assert refusal is not None and refusal.code == FULL_CODE
    assert "Server full" in refusal.reason and "3 places" in refusal.reason
    gate.leave()  # a tab left: a place is free again
    assert gate.enter() is None
    assert gate.served == 3 and gate.refused_full == 1


def test_without_a_limit_nobody_is_refused() -> None:
    gate = Gate(None)
    gate.open()
    assert all(gate.enter() is None for _ in range(500))
    assert gate.served == 500


def test_the_limit_counts_the_clients_of_every_serving_worker() -> None:
    seats = [2, 3, NOT_SERVING]  # worker 2 starts or died: its seat does not count
    a = Gate(7, seats, 0)
    assert a.enter() is None and seats == [3, 3, NOT_SERVING]
    b = Gate(7, seats, 1)
    assert b.enter() is None and a.total == 7
    refusal = a.enter()
    assert refusal is not None and refusal.code == FULL_CODE


def test_a_worker_passes_a_tab_on_when_it_holds_more_than_the_least_loaded_one() -> None:
    seats = [0, 0]
    a, b = Gate(None, seats, 0), Gate(None, seats, 1)
    for _ in range(SPREAD):
        assert a.enter() is None
    refusal = a.enter()  # SPREAD more than worker 1: the page reconnects and lands on a worker again
    assert refusal is not None and refusal.code == ELSEWHERE_CODE and refusal.reason == ""
    assert b.enter() is None  # the less loaded worker takes it
    assert a.enter() is None
    assert seats == [SPREAD + 1, 1] and a.passed_on == 1


def test_a_worker_that_is_not_serving_does_not_hold_back_the_others() -> None:
    seats = [0, NOT_SERVING]
    a = Gate(None, seats, 0)
    assert all(a.enter() is None for _ in range(10))


def test_leave_never_counts_below_zero_and_close_frees_the_seat() -> None:
    seats = [0, 0]
    a = Gate(None, seats, 0)
    a.leave()
    assert seats[0] == 0
    a.enter()
    a.close()
    assert seats[0] == NOT_SERVING and a.served == 0


def test_gates_of_two_processes_share_their_counts_through_shared_memory() -> None:
    seats = multiprocessing.get_context("spawn").Array("i", [0, 0])
    a = Gate(2, seats, 0, lock=seats.get_lock())
    b = Gate(2, seats, 1, lock=seats.get_lock())
    assert a.enter() is None and b.enter() is None
    refusal = a.enter()
    assert refusal is not None and refusal.code == FULL_CODE
    assert list(seats) == [1, 1]


@pytest.mark.parametrize("bad", [0, -3, 2.5, True, "10"])
def test_a_limit_that_is_not_a_whole_number_of_clients_is_refused(bad: object) -> None:
    with pytest.raises(ValueError, match="max_clients = .* is not allowed"):
        Gate(bad)  # type: ignore[arg-type]


def test_the_full_reason_fits_a_close_frame() -> None:
    assert len(full_reason(10**12).encode()) <= 123
