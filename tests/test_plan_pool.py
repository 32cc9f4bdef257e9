"""The planner's worker pool: jobs handed out in a window, results in order (real processes)."""

from __future__ import annotations

import multiprocessing
import time

from ftop_core.planning.plan import _windowed

_RAN = None  # a shared counter, inherited by the forked workers


def _count_and_echo(job: int) -> int:
    with _RAN.get_lock():
        _RAN.value += 1
    time.sleep(0.02 if job else 0.5)  # the first job is slow: the caller waits (and ticks)
    return job


def test_abandoned_results_leave_only_the_window_with_the_pool():
    global _RAN
    context = multiprocessing.get_context("fork")
    _RAN = context.Value("i", 0)
    pool = context.Pool(2)
    ticks = []
    try:
        results = _windowed(pool, _count_and_echo, list(range(100)), 4,
                            lambda: ticks.append(1), every=0.05)
        assert [next(results), next(results), next(results)] == [0, 1, 2]  # in order
        assert ticks, "no tick while waiting for the slow first job"
        # abandoned here (a cancel, a candidate given up): the pool finishes what it holds
        pool.close()
        pool.join()
        assert _RAN.value == 4 + 3  # the window, topped up once per result taken
    finally:
        pool.terminate()
        pool.join()


def test_every_result_in_order_when_consumed_to_the_end():
    global _RAN
    context = multiprocessing.get_context("fork")
    _RAN = context.Value("i", 0)
    with context.Pool(2) as pool:
        assert list(_windowed(pool, _count_and_echo, list(range(30)), 3, lambda: None)) == list(
            range(30))
    assert _RAN.value == 30
