"""The per-POI Kalman filter (ftop_core.estimation.kalman) against independent computations.

- a brute-force scalar filter written here, POI by POI, in plain Python floats;
- the closed-form steady state of the planner (uncertainty.steady_state_peak and
  periodic_pattern_peak), on consecutive blocks that wrap the loop end and on random patterns:
  the filter's own periodic steady state, reached by iterating loops, must equal them;
- the hover fixed point, the positive root of the Riccati quadratic.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ftop_core.estimation.kalman import (
    KalmanState,
    kalman_step,
    predict_variance,
    update_mean,
    update_variance,
)
from ftop_core.evaluation.monitoring import run_filter
from ftop_core.planning.uncertainty import periodic_pattern_peak, steady_state_peak


def brute_force(mean0, var0, w, v, fs, observed, measured, values):
    """Scalar Kalman filter, one POI and one instant at a time (no numpy)."""
    samples, count = len(observed), len(w)
    means = [[0.0] * count for _ in range(samples)]
    priors = [[0.0] * count for _ in range(samples)]
    posteriors = [[0.0] * count for _ in range(samples)]
    for i in range(count):
        m, p = mean0[i], var0[i]
        for k in range(samples):
            p = p + w[i] / fs
            priors[k][i] = p
            if observed[k][i]:
                if measured[k][i]:
                    m = m + p / (p + v[i]) * (values[k][i] - m)
                p = 1.0 / (1.0 / p + 1.0 / v[i])  # information form, not the filter's
            means[k][i], posteriors[k][i] = m, p
    return np.array(means), np.array(priors), np.array(posteriors)


@settings(max_examples=60, deadline=None)
@given(
    count=st.integers(1, 6),
    samples=st.integers(1, 60),
    fs=st.floats(0.1, 50.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_filter_equals_a_brute_force_scalar_filter(count, samples, fs, seed):
    rng = np.random.default_rng(seed)
    w = rng.uniform(0.01, 5.0, count)
    v = rng.uniform(0.1, 100.0, count)
    observed = rng.random((samples, count)) < 0.4
    measured = rng.random((samples, count)) < 0.7
    values = rng.normal(0.0, 10.0, (samples, count))
    mean0 = rng.normal(0.0, 1.0, count)
    var0 = rng.uniform(0.0, 100.0, count)
    expected_mean, expected_prior, expected_posterior = brute_force(
        mean0.tolist(), var0.tolist(), w.tolist(), v.tolist(), fs, observed.tolist(),
        measured.tolist(), values.tolist())
    state = KalmanState(mean0, var0)
    for k in range(samples):
        step = kalman_step(state, w, v, fs, observed[k], measured[k],
                           np.where(measured[k], values[k], np.nan))
        state = step.state
        np.testing.assert_allclose(step.prior, expected_prior[k], rtol=1e-12)
        np.testing.assert_allclose(state.variance, expected_posterior[k], rtol=1e-12)
        np.testing.assert_allclose(state.mean, expected_mean[k], rtol=1e-10, atol=1e-10)


def test_variance_of_an_observed_poi_drops_even_without_a_measurement():
    state = KalmanState(np.array([5.0, 5.0]), np.array([10.0, 10.0]))
    step = kalman_step(state, np.array([1.0, 1.0]), np.array([4.0, 4.0]), 1.0,
                       observed=np.array([True, False]), measured=np.array([False, True]),
                       values=np.array([100.0, 100.0]))
    assert step.prior.tolist() == [11.0, 11.0]
    assert step.state.variance[0] == pytest.approx(11.0 * 4.0 / 15.0)
    assert step.state.variance[1] == 11.0
    # a measurement of a POI not observed moves nothing; an observed POI without one keeps it
    assert step.state.mean.tolist() == [5.0, 5.0]


def test_several_samples_at_once_equal_one_by_one():
    w, v = np.array([0.3, 2.0]), np.array([40.0, 1.0])
    state = KalmanState(np.zeros(2), np.array([3.0, 7.0]))
    once = kalman_step(state, w, v, 2.0, np.array([False, True]), samples=5)
    stepwise = state
    for _ in range(4):
        stepwise = kalman_step(stepwise, w, v, 2.0, np.zeros(2, bool)).state
    last = kalman_step(stepwise, w, v, 2.0, np.array([False, True]))
    np.testing.assert_allclose(once.prior, last.prior, rtol=1e-14)
    np.testing.assert_allclose(once.state.variance, last.state.variance, rtol=1e-14)
    assert predict_variance(1.0, 0.5, 4.0, 8) == pytest.approx(2.0)


def test_hovering_converges_to_the_positive_root_of_the_riccati_quadratic():
    w, v, fs = np.array([0.7, 0.05]), np.array([40.0, 2.0]), 5.0
    q = w / fs
    variance = 100.0 * w
    for _ in range(5000):
        prior = predict_variance(variance, w, fs)
        variance = update_variance(prior, v, np.ones(2, bool))
    # fixed point of P -> P v / (P + v) + q: P^2 - q P - q v = 0
    root = (q + np.sqrt(q * q + 4 * q * v)) / 2
    np.testing.assert_allclose(prior, root, rtol=1e-12)
    np.testing.assert_allclose(variance, root - q, rtol=1e-12)


def test_mean_update_is_the_gain_weighted_innovation():
    mean = update_mean(np.array([1.0, 1.0]), np.array([3.0, 3.0]), np.array([1.0, 1.0]),
                       np.array([True, False]), np.array([5.0, np.nan]))
    assert mean.tolist() == [1.0 + 0.75 * 4.0, 1.0]


def periodic_steady_prior(pattern, w, v, fs, loops=4000, tolerance=1e-13):
    """Iterate the project's filter loop after loop until the loop-start prior is stable.

    Returns the largest prior over the last loop (arrays (N,)).
    """
    count, samples = pattern.shape
    state = KalmanState(np.zeros(count), 100.0 * w)
    previous = None
    for _ in range(loops):
        priors = np.empty((samples, count))
        for k in range(samples):
            step = kalman_step(state, w, v, fs, pattern[:, k])
            state, priors[k] = step.state, step.prior
        if previous is not None and np.all(np.abs(priors - previous) <= tolerance * priors):
            return priors.max(axis=0)
        previous = priors
    raise AssertionError("the filter did not reach its periodic steady state")


@settings(max_examples=40, deadline=None)
@given(
    samples=st.integers(2, 80),
    fs=st.floats(0.2, 10.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_periodic_steady_state_of_consecutive_blocks_wrapping_the_loop_end(samples, fs, seed):
    rng = np.random.default_rng(seed)
    count = 4
    d = rng.integers(1, samples + 1, count)
    # blocks of d_i consecutive observations starting anywhere: many wrap past the loop end
    first = rng.integers(0, samples, count)
    pattern = np.zeros((count, samples), dtype=bool)
    for i in range(count):
        pattern[i, (first[i] + np.arange(d[i])) % samples] = True
    w = rng.uniform(0.01, 2.0, count)
    v = rng.uniform(0.5, 100.0, count)
    flown = periodic_steady_prior(pattern, w, v, fs)
    np.testing.assert_allclose(flown, steady_state_peak(w, v, fs, samples, d), rtol=1e-9)
    np.testing.assert_allclose(flown, periodic_pattern_peak(pattern, w, v, fs), rtol=1e-9)


@settings(max_examples=40, deadline=None)
@given(
    samples=st.integers(1, 60),
    fs=st.floats(0.2, 10.0),
    density=st.floats(0.05, 0.9),
    seed=st.integers(0, 2**32 - 1),
)
def test_periodic_steady_state_of_random_patterns(samples, fs, density, seed):
    rng = np.random.default_rng(seed)
    count = 5
    pattern = rng.random((count, samples)) < density
    pattern[:, -1] |= rng.random(count) < 0.5  # observations at the last sample, wrapping
    pattern[~pattern.any(axis=1), rng.integers(0, samples)] = True
    w = rng.uniform(0.01, 2.0, count)
    v = rng.uniform(0.5, 100.0, count)
    flown = periodic_steady_prior(pattern, w, v, fs)
    np.testing.assert_allclose(flown, periodic_pattern_peak(pattern, w, v, fs), rtol=1e-9)


def test_a_never_observed_poi_has_no_steady_state():
    pattern = np.zeros((1, 7), dtype=bool)
    assert math.isinf(periodic_pattern_peak(pattern, 0.5, 40.0, 1.0)[0])


def test_run_filter_is_the_same_filter():
    rng = np.random.default_rng(5)
    observed = rng.random((40, 3)) < 0.3
    w, v = np.array([0.2, 0.5, 0.9]), np.array([40.0, 10.0, 40.0])
    history = run_filter(observed, w, v, 2.0)
    state = KalmanState(np.zeros(3), 100.0 * w)
    for k in range(40):
        step = kalman_step(state, w, v, 2.0, observed[k])
        state = step.state
        assert history.prior[k].tolist() == step.prior.tolist()
        assert history.posterior[k].tolist() == state.variance.tolist()


# --- inputs at the edges, pinned for mutation testing (benchmarks/mutation.py) -----------------


def test_unmeasured_values_may_be_anything_and_raise_no_floating_point_error():
    # None, NaN or inf where nothing was measured; a POI with zero prior has gain 0, and
    # 0 * (inf - mean) is an invalid operation that must stay silent
    with np.errstate(all="raise"):
        mean = update_mean(np.array([1.0, 1.0, 2.0]), np.array([0.0, 3.0, 1.0]),
                           np.array([1.0, 1.0, 1.0]), np.array([False, True, False]),
                           [np.inf, 2.0, None])
    assert mean.tolist() == [1.0, 1.75, 2.0]
    assert mean.dtype == np.float64


def test_integer_inputs_are_filtered_as_numbers():
    step = kalman_step(KalmanState(np.array([1, 2]), np.array([3, 3])), np.array([1, 1]),
                       np.array([2, 2]), 1, observed=[True, False], measured=[True, True],
                       values=[3, 100])
    assert step.prior.tolist() == [4.0, 4.0]
    assert step.state.variance.tolist() == [4.0 * 2.0 / 6.0, 4.0]
    assert step.state.mean.tolist() == [1.0 + 4.0 / 6.0 * 2.0, 2.0]
    assert update_mean([1, 1], [1, 1], [1, 1], [True, False], [2, 9]).tolist() == [1.5, 1.0]
    assert update_variance([1, 3], [1, 1], [True, True]).tolist() == [0.5, 0.75]
    # the state is float64 even when nothing moved an integer mean
    quiet = kalman_step(KalmanState(np.array([1, 2]), np.array([3, 3])), np.array([1, 1]),
                        np.array([2, 2]), 1, observed=[False, False])
    assert quiet.state.mean.dtype == np.float64 and quiet.state.mean.tolist() == [1.0, 2.0]


def test_one_sample_is_the_default_and_fractions_of_a_sample_scale_the_noise():
    state = KalmanState(np.zeros(1), np.array([2.0]))
    default = kalman_step(state, np.array([0.5]), np.array([1.0]), 4.0, [False])
    assert default.prior.tolist() == [2.0 + 0.5 / 4.0]
    half = kalman_step(state, np.array([0.5]), np.array([1.0]), 4.0, [False], samples=0.5)
    assert half.prior.tolist() == [2.0 + 0.25 / 4.0]
    assert predict_variance(2.0, 0.5, 4.0).tolist() == 2.0 + 0.5 / 4.0


def test_the_new_state_does_not_share_memory_with_the_caller():
    mean = np.array([1.0, 2.0])
    step = kalman_step(KalmanState(mean, np.ones(2)), np.ones(2), np.ones(2), 1.0, [True, False])
    step.state.mean[0] = 99.0
    assert mean[0] == 1.0
    without_values = kalman_step(KalmanState(mean, np.ones(2)), np.ones(2), np.ones(2), 1.0,
                                 [True, True], measured=[True, True])
    assert without_values.state.mean.tolist() == [1.0, 2.0]  # measured but no values: no move


def test_flags_are_truth_values_and_unmeasured_values_may_be_none():
    """Flags given as counts (any non-zero is true); values None where nothing was measured."""
    state = KalmanState(np.array([0.0, 0.0, 0.0]), np.array([1.0, 1.0, 1.0]))
    noise = (np.ones(3), np.ones(3), 1.0)
    as_bool = kalman_step(state, *noise, observed=[True, True, False],
                          measured=[True, True, True], values=[2.0, 4.0, 8.0])
    as_counts = kalman_step(state, *noise, observed=[2, 1, 0], measured=[1, 2, 3],
                            values=[2.0, 4.0, 8.0])
    assert as_counts.state.mean.tolist() == as_bool.state.mean.tolist()
    assert as_counts.state.variance.tolist() == as_bool.state.variance.tolist()
    assert as_bool.state.mean.tolist() == [4.0 / 3.0, 8.0 / 3.0, 0.0]
    none = kalman_step(state, *noise, observed=[True, True, True],
                       measured=[True, False, False], values=[2.0, None, None])
    assert none.state.mean.tolist() == [4.0 / 3.0, 0.0, 0.0]
    assert update_mean([0.0, 1.0], [1.0, 1.0], [1.0, 1.0], [True, False],
                       [3.0, None]).tolist() == [1.5, 1.0]
