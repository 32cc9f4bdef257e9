"""Greedy Knockdown Algorithm (Alg. 1, Prop. 2) against exhaustive search over d."""

import itertools

import numpy as np
import pytest

from ftop_core.planning.gka import (
    GkaInput,
    free_observations,
    greedy_knockdown,
    improvement_exists,
    optimal_observations,
    peak_variances,
)
from ftop_core.planning.uncertainty import steady_state_peak


def random_case(rng, n=None):
    n = int(rng.integers(2, 5)) if n is None else n
    w = rng.uniform(0.01, 1.0, n)
    v = float(rng.choice([1.0, 5.0, 40.0]))
    fs = float(rng.choice([1.0, 2.0]))
    travel = float(rng.uniform(0.0, 40.0))
    dwell = rng.uniform(0.0, 3.0, n) * (rng.random(n) < 0.5)
    return GkaInput(w, v, fs, travel, dwell)


def exhaustive(data, top=8):
    d0 = free_observations(data)
    best, best_d = np.inf, None
    for combo in itertools.product(*[range(int(a), top + 1) for a in d0]):
        _, peaks = peak_variances(data, np.array(combo))
        if peaks.max() < best:
            best, best_d = peaks.max(), combo
    return best, np.array(best_d)


def test_peak_variances_use_the_stretched_loop():
    data = GkaInput(np.array([0.5, 0.2]), 40.0, 1.0, travel_time=97.5, min_dwell=[1.2, 0.0])
    k, peaks = peak_variances(data, np.array([1, 2]))
    assert k == 101  # ceil(97.5 + 1.2 + 2)
    np.testing.assert_allclose(peaks, steady_state_peak([0.5, 0.2], 40.0, 1.0, 101, [1, 2]))


def test_free_observations_follow_the_minimum_dwell():
    data = GkaInput(np.ones(4), 40.0, 2.0, 10.0, [0.0, 0.4, 1.0, 2.3])
    np.testing.assert_array_equal(free_observations(data), [1, 1, 2, 4])


def test_exact_optimum_equals_exhaustive_search_and_gka_statistics():
    """GKA vs exhaustive search over d_i <= 8 on small cases (N <= 4)."""
    rng = np.random.default_rng(2024)
    compared = optimal = 0
    worst_gap = 0.0
    for _ in range(150):
        data = random_case(rng)
        best, _ = exhaustive(data)
        exact = optimal_observations(data)
        greedy = greedy_knockdown(data)
        assert exact.max_variance <= best * (1 + 1e-10)  # never worse than the search
        assert exact.max_variance <= greedy.max_variance * (1 + 1e-12)
        if np.all(exact.observations <= 8):
            assert exact.max_variance == pytest.approx(best, rel=1e-10)
        if np.all(greedy.observations <= 8) and np.all(exact.observations <= 8):
            compared += 1
            gap = greedy.max_variance / best - 1
            optimal += gap <= 1e-12
            worst_gap = max(worst_gap, gap)
    assert compared >= 40
    # measured: GKA reaches the optimum on most small cases and misses by < 5 % otherwise
    assert optimal / compared >= 0.8
    assert worst_gap < 0.05


def test_result_is_consistent_with_its_own_observations():
    data = random_case(np.random.default_rng(7), n=6)
    result = greedy_knockdown(data)
    k, peaks = peak_variances(data, result.observations)
    assert k == result.loop_samples
    assert result.loop_time == pytest.approx(k / data.sampling_rate)
    np.testing.assert_allclose(result.peak_variance, peaks, rtol=1e-12)
    assert result.max_variance == pytest.approx(peaks.max(), rel=1e-12)
    assert result.max_variance == pytest.approx(result.history_max.min(), rel=1e-12)
    assert len(result.history_increment) == result.iterations
    assert not result.cap_hit


@pytest.mark.parametrize("seed", range(12))
def test_certified_stopping_never_loses_against_running_much_longer(seed):
    rng = np.random.default_rng(100 + seed)
    data = random_case(rng, n=int(rng.integers(2, 30)))
    certified = greedy_knockdown(data)
    assert certified.stopped_by == "certified"
    long_run = greedy_knockdown(data, stopping="none", max_iterations=certified.iterations + 400)
    assert long_run.cap_hit
    assert certified.max_variance <= long_run.max_variance * (1 + 1e-12)
    # nothing at all (not only along the greedy path) beyond the stopping point is better
    final = np.bincount(certified.history_increment, minlength=data.process_noise.size)
    final = free_observations(data) + final
    assert improvement_exists(data, final, certified.max_variance * (1 - 1e-9)) is None


def test_prop2_rule_is_never_better_than_the_certified_rule():
    rng = np.random.default_rng(11)
    for _ in range(40):
        data = random_case(rng, n=int(rng.integers(2, 12)))
        prop2 = greedy_knockdown(data, stopping="prop2")
        certified = greedy_knockdown(data)
        assert prop2.stopped_by in ("prop2", "cap")
        assert certified.max_variance <= prop2.max_variance * (1 + 1e-12)


def test_improvement_exists_returns_a_real_witness():
    data = random_case(np.random.default_rng(3), n=5)
    start = free_observations(data)
    _, peaks = peak_variances(data, start)
    witness = improvement_exists(data, start, peaks.max())
    assert witness is not None
    assert np.all(witness >= start)
    _, better = peak_variances(data, witness)
    assert better.max() < peaks.max()


def test_safety_cap_is_reported():
    data = random_case(np.random.default_rng(5), n=10)
    capped = greedy_knockdown(data, stopping="none", max_iterations=3)
    assert capped.cap_hit and capped.stopped_by == "cap" and capped.iterations == 3


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(process_noise=np.array([0.5, 0.0])),
        dict(measurement_noise=-1.0),
        dict(sampling_rate=0.0),
        dict(travel_time=float("inf")),
        dict(min_dwell=np.array([1.0])),
        dict(min_dwell=np.array([1.0, -1.0])),
    ],
)
def test_bad_input_is_rejected(kwargs):
    args = dict(process_noise=np.array([0.5, 0.2]), measurement_noise=40.0, sampling_rate=1.0,
                travel_time=10.0, min_dwell=np.zeros(2))
    args.update(kwargs)
    with pytest.raises(ValueError):
        GkaInput(**args)
