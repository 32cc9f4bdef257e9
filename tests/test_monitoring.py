import numpy as np
import pytest

from ftop_core.evaluation.monitoring import (
    coverage_metrics,
    loop_offset,
    loop_windows,
    observed_mask,
    run_filter,
)
from ftop_core.planning.uncertainty import periodic_pattern_peak, steady_state_peak


def test_observed_mask_uses_the_xy_distance_with_the_boundary_included():
    centres = np.array([[0.0, 0.0], [50.0, 0.0]])
    radii = np.array([10.0, 5.0])
    positions = np.array([[10.0, 0.0, 99.0], [6.0, 8.0, 0.0], [10.0, 0.1, 20.0],
                          [47.0, 4.0, 20.0], [np.nan, 0.0, 20.0]])
    mask = observed_mask(positions, centres, radii)
    assert mask.tolist() == [[True, False], [True, False], [False, False], [False, True],
                             [False, False]]


def test_run_filter_is_the_scalar_kalman_recursion():
    rng = np.random.default_rng(1)
    observed = rng.random((50, 3)) < 0.3
    w, v = np.array([0.2, 0.5, 0.9]), np.array([40.0, 10.0, 40.0])
    history = run_filter(observed, w, v, 2.0)
    p = 100 * w
    for k in range(50):
        p = p + w / 2.0
        assert np.allclose(history.prior[k], p)
        p = np.where(observed[k], p * v / (p + v), p)
        assert np.allclose(history.posterior[k], p)


def test_a_periodic_pattern_converges_to_the_exact_periodic_peak():
    rng = np.random.default_rng(2)
    loop = 23
    pattern = rng.random((5, loop)) < 0.2
    pattern[:, 0] = True  # every POI seen at least once per loop
    w = rng.uniform(0.05, 1.0, 5)
    history = run_filter(np.concatenate([pattern.T] * 60), w, 40.0, 1.0)
    last = history.prior[-loop:].max(axis=0)
    assert last == pytest.approx(periodic_pattern_peak(pattern, w, 40.0, 1.0), rel=1e-9)


def test_consecutive_observations_reach_the_closed_form_bound():
    loop, d = 30, np.array([1, 2, 4])
    pattern = np.zeros((loop, 3), dtype=bool)
    for i, count in enumerate(d):
        pattern[5 * i: 5 * i + count, i] = True
    w = np.array([0.3, 0.7, 0.9])
    history = run_filter(np.concatenate([pattern] * 80), w, 40.0, 1.0)
    expected = steady_state_peak(w, 40.0, 1.0, loop, d)
    assert history.prior[-loop:].max(axis=0) == pytest.approx(expected, rel=1e-9)


def test_loop_offset_is_the_middle_of_the_longest_gap():
    dwell = {"a": (0.0, 2.0), "b": (5.0, 6.0), "c": (20.0, 21.0)}
    assert loop_offset(30.0, dwell) == pytest.approx(13.0)
    # the gap that wraps around the loop end
    assert loop_offset(30.0, {"a": (10.0, 12.0), "b": (14.0, 15.0)}) == pytest.approx(27.5)
    assert loop_offset(30.0, {}) == 0.0


def test_coverage_counts_the_last_two_complete_loops():
    assert loop_windows(10.0, 35.0, 2.0) == [(2.0, 12.0), (12.0, 22.0), (22.0, 32.0)]
    times = np.arange(35.0)
    observed = np.zeros((35, 4), dtype=bool)
    observed[5, :] = True  # loop 0: all
    observed[15, [0, 1, 2]] = True  # loop 1: three
    observed[25, [0, 1, 3]] = True  # loop 2: three, one of them not in loop 1
    observed[33, 2] = True  # after the last complete loop: ignored
    prior = np.tile(np.arange(35.0)[:, None], (1, 4))
    m = coverage_metrics(times, observed, prior, 10.0, 35.0, 2.0)
    assert m["coverage_per_loop"] == [1.0, 0.75, 0.75]
    assert m["coverage"] == 0.5  # POIs 0 and 1
    assert m["loops"] == 3
    assert m["max_variance_last_loop"] == 31.0
    assert m["max_variance_second_half"] == 34.0
    empty = coverage_metrics(times, observed, prior, 100.0, 35.0, 0.0)
    assert empty["coverage"] == 0.0 and empty["loops"] == 0
