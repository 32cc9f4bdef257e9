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


def exhaustive_min_above(data, start, top):
    """Brute force: the best maximum peak over every d with start <= d <= top (a box).

    Each vector's own loop (travel + dwells, rounded up to whole samples) and its exact peaks,
    all vectors at once.
    """
    grids = np.meshgrid(*[np.arange(int(a), top + 1) for a in start], indexing="ij")
    combos = np.stack([g.ravel() for g in grids], axis=1)
    rate = data.sampling_rate
    cost = data.travel_time * rate + np.maximum(data.min_dwell * rate, combos).sum(axis=1)
    loops = np.ceil(cost - 1e-9 * np.maximum(1.0, cost)).astype(np.int64)
    peaks = steady_state_peak(data.process_noise[None, :], data.measurement_noise[None, :],
                              rate, loops[:, None], combos)
    return float(peaks.max(axis=1).min())


@pytest.mark.parametrize("seed", range(6))
def test_certified_stop_is_right_by_exhaustive_search_beyond_the_stopping_point(seed):
    """The certified stop, checked without improvement_exists (exhaustive enumeration).

    Every vector the greedy could still reach (d' >= d at the stop), in a box far beyond it,
    is enumerated; none beats the certified result.
    """
    rng = np.random.default_rng(500 + seed)
    data = random_case(rng, n=3)
    certified = greedy_knockdown(data)
    assert certified.stopped_by == "certified"
    stop = free_observations(data) + np.bincount(certified.history_increment,
                                                 minlength=data.process_noise.size)
    top = int(stop.max()) + 25
    assert exhaustive_min_above(data, stop, top) >= certified.max_variance * (1 - 1e-12)
    # and the whole box from d0 agrees with the exact optimiser
    exact = optimal_observations(data)
    if np.all(exact.observations <= top):
        assert exhaustive_min_above(data, free_observations(data), top) == pytest.approx(
            exact.max_variance, rel=1e-12)


def test_noisy_sensors_and_edge_values_finish():
    """The hangs of issue #12 finish: v >= 1e12, w = 1e-300 or 2^63, f_s = 1e6.

    (GKA alone; validation refuses most of these for a plan) and the edges it accepts.
    """
    cases = [
        GkaInput([0.5, 0.3], [1e12, 40.0], 1.0, 10.0, [1.0, 1.0]),
        GkaInput([1e-12, 1e12], [1e12, 1e-12], 1e3, 1e4, [1.0, 2.0]),
        GkaInput([2.0**63, 0.5], [40.0, 40.0], 1.0, 10.0, [1.0, 1.0]),
        GkaInput([1e-300, 0.5], [40.0, 40.0], 1.0, 10.0, [1.0, 1.0]),
        GkaInput([0.5, 0.9, 0.2], [40.0, 40.0, 40.0], 1e6, 100.0, [1.0, 1.2, 2.0]),
        GkaInput([1.0, 1e-6, 1e-6], [40.0, 40.0, 40.0], 1.0, 10.0, [1.0, 1.0, 1.0]),
    ]
    for data in cases:
        exact = optimal_observations(data)
        assert np.isfinite(exact.max_variance) and exact.max_variance > 0
        _, peaks = peak_variances(data, exact.observations)
        assert float(peaks.max()) == pytest.approx(exact.max_variance, rel=1e-12)
        assert exact.max_variance <= greedy_knockdown(data).max_variance * (1 + 1e-12)


def test_max_observations_are_respected():
    data = GkaInput([0.5, 0.3], [1e6, 40.0], 1.0, 10.0, [1.0, 1.0], max_observations=[7, 3])
    for result in (greedy_knockdown(data), optimal_observations(data)):
        assert np.all(result.observations <= [7, 3])
    # the bound with the cap is what the capped box search finds
    box = min(float(peak_variances(data, np.array(d))[1].max())
              for d in itertools.product(range(1, 8), range(1, 4)))
    assert optimal_observations(data).max_variance == pytest.approx(box, rel=1e-12)
