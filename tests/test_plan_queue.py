"""The planner thread's request hand-off (ftop_ros.plan_queue) with real threads, no ROS."""

from __future__ import annotations

import threading
import time

import pytest

from ftop_core.errors import PlanCancelled
from ftop_ros.plan_queue import CancelToken, PlanQueue


def test_a_batch_holds_every_queued_request_oldest_first():
    queue: PlanQueue[int] = PlanQueue()
    for request in (1, 2, 3):
        assert not queue.submit(request, "newer")  # nothing running: nothing cancelled
    batch, token = queue.take()
    assert list(batch) == [1, 2, 3] and not token.protected
    queue.done(token)
    assert not queue.busy()


def test_newer_input_cancels_but_never_two_plans_in_a_row():
    queue: PlanQueue[int] = PlanQueue()
    queue.submit(1, "first")
    _, first = queue.take()
    assert queue.submit(2, "superseded by 2")  # cancels the running plan
    with pytest.raises(PlanCancelled, match="superseded by 2"):
        first.check()
    queue.done(first)
    batch, second = queue.take()
    assert list(batch) == [2] and second.protected  # it replaced a cancelled plan
    assert not queue.submit(3, "superseded by 3")  # so it runs to the end
    second.check()
    second.finish()
    queue.done(second)
    batch, third = queue.take()
    assert list(batch) == [3] and not third.protected
    queue.done(third)


def test_a_cancel_after_the_last_check_is_refused_and_does_not_protect_the_next():
    queue: PlanQueue[int] = PlanQueue()
    queue.submit(1, "first")
    _, token = queue.take()
    token.finish()  # publishing: too late to cancel
    assert not queue.submit(2, "late")
    queue.done(token)
    _, next_token = queue.take()
    assert not next_token.protected


def test_finish_raises_when_cancelled_before_it():
    token = CancelToken()
    assert token.cancel("newer")
    with pytest.raises(PlanCancelled):
        token.finish()
    assert token.cancelled


def test_stop_cancels_even_a_protected_plan_and_wakes_the_taker():
    queue: PlanQueue[int] = PlanQueue()
    results = []

    def planner() -> None:
        while (taken := queue.take()) is not None:
            batch, token = taken
            try:
                while True:  # a long plan that checks often
                    token.check()
                    time.sleep(0.001)
            except PlanCancelled as cancelled:
                results.append((list(batch), str(cancelled)))
            finally:
                queue.done(token)
        results.append("stopped")

    thread = threading.Thread(target=planner)
    thread.start()
    queue.submit(1, "first")
    deadline = time.monotonic() + 10
    while not queue.busy() or queue.pending():
        assert time.monotonic() < deadline
        time.sleep(0.001)
    queue.submit(2, "second")  # cancels 1; 2 is then protected
    while len(results) < 1:
        assert time.monotonic() < deadline
        time.sleep(0.001)
    while queue.pending():
        time.sleep(0.001)
    assert not queue.submit(3, "third")  # protected: not cancelled by input
    queue.stop()
    thread.join(timeout=10)
    assert not thread.is_alive()
    assert results[0] == ([1], "second")
    assert results[1] == ([2], "shutting down")
    assert results[-1] == "stopped"
    assert not queue.submit(4, "after stop")
