"""The synthetic random-walk field, and the filter's consistency with it (no ROS)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from ftop_core.estimation.field import RandomWalkField, simulate_field
from ftop_core.estimation.kalman import KalmanState, kalman_step
from ftop_core.evaluation.consistency import nees_check, nis_check


def test_same_seed_same_field_other_seed_other_field():
    w, v = np.array([0.5, 0.1]), np.array([40.0, 2.0])
    observed = np.random.default_rng(0).random((50, 2)) < 0.5
    a = simulate_field(observed, w, v, 1.0, seed=11)
    b = simulate_field(observed, w, v, 1.0, seed=11)
    c = simulate_field(observed, w, v, 1.0, seed=12)
    assert np.array_equal(a.truth, b.truth)
    assert np.array_equal(a.measurements, b.measurements, equal_nan=True)
    assert not np.array_equal(a.truth, c.truth)
    assert np.array_equal(np.isnan(a.measurements), ~observed)


def test_increments_and_measurement_noise_have_the_model_variances():
    # 20000 increments of variance w / f_s and 20000 noise draws of variance v: the sums of
    # their normalised squares are chi2(n) (99 % two-sided interval)
    w, v, fs = np.array([0.5, 2.0]), np.array([40.0, 0.5]), 4.0
    history = simulate_field(np.ones((10001, 2), bool), w, v, fs, seed=3)
    increments = np.diff(history.truth, axis=0) / np.sqrt(w / fs)
    noise = (history.measurements - history.truth)[1:] / np.sqrt(v)
    n = increments.size
    for sample in (increments, noise):
        statistic = float(np.sum(sample**2))
        assert chi2.ppf(0.005, n) <= statistic <= chi2.ppf(0.995, n), statistic / n
    assert abs(np.corrcoef(increments[:, 0], noise[:, 0])[0, 1]) < 0.05


def test_initial_values_and_poi_set_changes():
    field = RandomWalkField(["a", "b"], [1.0, 1.0], [1.0, 1.0], 1.0, seed=5, initial_mean=10.0,
                            initial_variance=[0.0, 0.0])
    assert field.values.tolist() == [10.0, 10.0]
    field.advance(3)
    kept = field.values[1]
    field.set_pois(["b", "c"], [1.0, 2.0], [1.0, 1.0], initial_variance=[0.0, 0.0])
    assert field.ids == ("b", "c") and field.values.tolist() == [kept, 10.0]
    with pytest.raises(ValueError, match="finite and > 0"):
        field.set_pois(["x"], [0.0], [1.0])


def loop_pattern(loops, samples, blocks):
    """Observation pattern (loops * samples, N): POI i seen at samples blocks[i] of each loop."""
    one = np.zeros((samples, len(blocks)), dtype=bool)
    for i, (first, count) in enumerate(blocks):
        one[(first + np.arange(count)) % samples, i] = True
    return np.tile(one, (loops, 1))


def run_estimator(history, observed, w, v, fs):
    """The project's filter over a field history: posterior means/variances, contraction, NIS."""
    count = observed.shape[1]
    state = KalmanState(np.zeros(count), 100.0 * w)
    means, variances, contraction, innovations, innovation_var = [], [], [], [], []
    for k in range(observed.shape[0]):
        measured = ~np.isnan(history.measurements[k])
        step = kalman_step(state, w, v, fs, observed[k], measured, history.measurements[k])
        innovations += list((history.measurements[k] - state.mean)[measured])
        innovation_var += list((step.prior + v)[measured])
        contraction.append(np.where(measured, v / (step.prior + v), 1.0))
        state = step.state
        means.append(state.mean)
        variances.append(state.variance)
    return (np.array(means), np.array(variances), np.array(contraction),
            np.array(innovations), np.array(innovation_var))


def test_the_filter_is_consistent_with_the_field_nees_and_nis():
    # 8 POIs flown round a loop of 40 samples for 100 loops (4000 instants, 32000 NEES terms)
    fs = 2.0
    blocks = [(0, 3), (5, 1), (9, 6), (17, 2), (22, 4), (28, 1), (31, 5), (38, 4)]
    observed = loop_pattern(100, 40, blocks)
    rng = np.random.default_rng(21)
    w, v = rng.uniform(0.05, 1.0, 8), rng.uniform(5.0, 60.0, 8)
    history = simulate_field(observed, w, v, fs, seed=2024)
    means, variances, contraction, nu, s = run_estimator(history, observed, w, v, fs)
    nees = nees_check(history.truth, means, variances, contraction)
    assert nees.passed, str(nees)
    assert nees.dof < nees.terms / 5  # the correlation in time matters: far fewer than 32000
    nis = nis_check(nu, s)
    assert nis.passed and nis.terms == observed.sum(), str(nis)


def test_the_tests_catch_a_filter_with_the_wrong_process_noise():
    fs = 2.0
    blocks = [(0, 3), (9, 6), (22, 4), (31, 5)]
    observed = loop_pattern(100, 40, blocks)
    w, v = np.array([0.4, 0.8, 0.2, 0.6]), np.array([20.0, 40.0, 10.0, 30.0])
    history = simulate_field(observed, w, v, fs, seed=7)
    means, variances, contraction, nu, s = run_estimator(history, observed, w / 2, v, fs)
    assert not nees_check(history.truth, means, variances, contraction).passed
    assert not nis_check(nu, s).passed
