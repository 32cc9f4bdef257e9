"""The closed-form steady-state peak against brute-force Kalman filters (Sec. 4.1)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ftop_core.planning.uncertainty import (
    NonIntegerLoopError,
    loop_samples,
    periodic_pattern_peak,
    stationary_posterior,
    steady_state_peak,
)


def brute_force_peak(w, v, fs, k, d, gap_samples=None, max_samples=400_000):
    """Iterate the scalar Kalman filter sample by sample until the loop start converges.

    ``gap_samples`` overrides the number of one-sample predictions after the last observation
    (the exact loop has K - d + 1 of them).
    """
    q = w / fs
    gap = k - d + 1 if gap_samples is None else gap_samples
    prior = 100.0 * w  # the paper's initial covariance
    samples = 0
    while samples < max_samples:
        start = prior
        for index in range(d):
            prior = prior * v / (prior + v)
            if index < d - 1:
                prior += q
        prior += gap * q
        samples += d + gap
        if abs(prior - start) <= 1e-15 * prior:
            return prior
    raise AssertionError("brute force did not converge")


@settings(max_examples=150, deadline=None)
@given(
    w=st.floats(0.01, 5.0),
    v=st.floats(0.1, 200.0),
    fs=st.floats(0.2, 5.0),
    k=st.integers(1, 300),
    data=st.data(),
)
def test_closed_form_equals_brute_force(w, v, fs, k, data):
    d = data.draw(st.integers(1, k))
    expected = brute_force_peak(w, v, fs, k, d)
    assert steady_state_peak(w, v, fs, k, d) == pytest.approx(expected, rel=1e-9)


def test_vectorised_over_pois_matches_scalar_calls():
    rng = np.random.default_rng(3)
    w = rng.uniform(0.01, 1.0, 50)
    v = rng.uniform(1.0, 50.0, 50)
    d = rng.integers(1, 20, 50)
    peaks = steady_state_peak(w, v, 1.0, 120, d)
    assert peaks.shape == (50,)
    for i in range(50):
        assert peaks[i] == pytest.approx(brute_force_peak(w[i], v[i], 1.0, 120, d[i]), rel=1e-9)


def test_matches_full_covariance_filter_with_observation_matrices():
    """Eq. 8-12 with the N x N covariance and binary H_k: the diagonal peaks agree."""
    w = np.array([0.7, 0.2, 0.05])
    v = 40.0
    fs = 2.0
    k = 30
    starts = [0, 7, 19]  # observation windows of each POI inside the loop
    d = [2, 5, 1]
    sigma = np.diag(100 * w)
    peak = np.zeros(3)
    for _loop in range(4000):
        for sample in range(k):
            observed = [i for i in range(3) if starts[i] <= sample < starts[i] + d[i]]
            for i in observed:  # prior just before the first observation is the peak
                if sample == starts[i]:
                    peak[i] = sigma[i, i]
            if observed:
                h = np.zeros((len(observed), 3))
                h[np.arange(len(observed)), observed] = 1.0
                gain = sigma @ h.T @ np.linalg.inv(h @ sigma @ h.T + v * np.eye(len(observed)))
                sigma = sigma - gain @ h @ sigma
            sigma = sigma + np.diag(w) / fs
    np.testing.assert_allclose(steady_state_peak(w, v, fs, k, d), peak, rtol=1e-9)


def test_paper_eq17_is_the_exact_peak_of_a_loop_one_sample_shorter():
    """Eq. 16-17 predict (K - d) samples after the last observation instead of K - d + 1."""
    w, v, fs, k, d = 0.5, 40.0, 1.0, 100, 3
    paper = brute_force_peak(w, v, fs, k, d, gap_samples=k - d)
    assert paper == pytest.approx(steady_state_peak(w, v, fs, k - 1, d), rel=1e-12)
    assert steady_state_peak(w, v, fs, k, d) > paper


@settings(max_examples=100, deadline=None)
@given(w=st.floats(0.01, 2.0), v=st.floats(0.5, 100.0), k=st.integers(2, 200), data=st.data())
def test_monotone_in_observations_and_loop(w, v, k, data):
    d = data.draw(st.integers(1, k - 1))
    assert steady_state_peak(w, v, 1.0, k, d + 1) < steady_state_peak(w, v, 1.0, k, d)
    assert steady_state_peak(w, v, 1.0, k + 1, d) > steady_state_peak(w, v, 1.0, k, d)
    # never below an always-observed POI's posterior plus one sample of growth
    assert steady_state_peak(w, v, 1.0, k, d) > stationary_posterior(w, v, 1.0) + w


def test_large_observation_counts_do_not_overflow():
    peak = steady_state_peak(0.3, 40.0, 1.0, 5000, 4000)
    assert np.isfinite(peak)
    assert peak == pytest.approx(brute_force_peak(0.3, 40.0, 1.0, 5000, 4000), rel=1e-9)


def test_arbitrary_pattern_peak_matches_contiguous_closed_form_and_brute_force():
    pattern = np.zeros((2, 40), dtype=bool)
    pattern[0, 10:14] = True  # contiguous, rotated: same as d = 4
    pattern[1, [3, 4, 20]] = True  # two visits per loop
    w = np.array([0.4, 0.9])
    peaks = periodic_pattern_peak(pattern, w, 40.0, 1.0)
    assert peaks[0] == pytest.approx(steady_state_peak(0.4, 40.0, 1.0, 40, 4), rel=1e-12)
    expected = brute_force_pattern(pattern[1], 0.9, 40.0)
    assert peaks[1] == pytest.approx(expected, rel=1e-9)
    assert np.isinf(periodic_pattern_peak(np.zeros((1, 5), bool), 0.5, 40.0, 1.0)[0])


def brute_force_pattern(observed, w, v, loops=5000):
    prior = 100 * w
    peak = 0.0
    for _ in range(loops):
        peak = 0.0
        for flag in observed:
            if flag:
                peak = max(peak, prior)
                prior = prior * v / (prior + v)
            prior += w
    return peak


def test_loop_samples_refuses_or_rounds_explicitly():
    assert loop_samples(100.0, 1.0) == 100
    assert loop_samples(12.5, 2.0) == 25
    assert loop_samples(100.0 + 1e-12, 1.0) == 100  # float noise is not a new sample
    with pytest.raises(NonIntegerLoopError, match="not a multiple"):
        loop_samples(100.5, 1.0)
    assert loop_samples(100.5, 1.0, rounding="up") == 101
    assert loop_samples(100.2, 1.0, rounding="up") == 101
    with pytest.raises(ValueError):
        loop_samples(0.0, 1.0)
    with pytest.raises(ValueError):
        loop_samples(10.0, float("nan"))
    with pytest.raises(ValueError):
        loop_samples(10.0, 1.0, rounding="nearest")


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(process_noise=0.0),
        dict(process_noise=-1.0),
        dict(measurement_noise=float("nan")),
        dict(observations=0),
        dict(observations=101),
        dict(observations=1.5),
        dict(loop_samples=0),
    ],
)
def test_bad_arguments_are_rejected(kwargs):
    args = dict(process_noise=0.5, measurement_noise=40.0, sampling_rate=1.0, loop_samples=100,
                observations=1)
    args.update(kwargs)
    with pytest.raises(ValueError):
        steady_state_peak(**args)


def converged_brute_force(observed, w, v):
    """Kalman filter on a periodic pattern, loop after loop until the peak is periodic."""
    prior = 10.0 * w
    last = None
    for _ in range(100000):
        peak = 0.0
        for flag in observed:
            if flag:
                peak = max(peak, prior)
                prior = prior * v / (prior + v)
            prior += w
        if last is not None and abs(peak - last) <= 1e-14 * peak:
            return peak
        last = peak
    raise AssertionError("the filter did not become periodic")


def test_pattern_peaks_match_a_brute_force_filter_on_wrapped_and_random_patterns():
    """Wrapped and random patterns against the plain filter (no closed form involved).

    Wrapped blocks (observed at the end and the start of the loop): the audit's
    ``range(samples - 2)`` bug understated exactly these.
    """
    rng = np.random.default_rng(12)
    patterns = []
    for k in (5, 12, 40):
        wrapped = np.zeros(k, dtype=bool)
        wrapped[[0, 1, k - 2, k - 1]] = True  # one block across the loop end
        patterns.append(wrapped)
        for _ in range(6):
            random = rng.random(k) < 0.3
            random[rng.integers(k)] = True
            patterns.append(random)
    for pattern in patterns:
        w, v = float(rng.uniform(0.05, 1.0)), float(rng.choice([1.0, 40.0]))
        expected = converged_brute_force(pattern, w, v)
        got = periodic_pattern_peak(pattern[None, :], w, v, 1.0)[0]
        assert got == pytest.approx(expected, rel=1e-9), pattern


def test_worst_phase_bound_matches_a_brute_force_filter_over_phases():
    """The run-based bound against sampling every phase on a fine grid and filtering.

    Random intervals (one wrapping the loop end), with the observation counts.
    """
    from ftop_core.planning.observability import RegionIntervals, worst_phase_bound

    rng = np.random.default_rng(4)
    period, rate = 30.0, 1.0
    starts, ends, w, v = [], [], [], []
    for poi in range(6):
        if poi == 0:  # [27.3, 31.9] crosses the loop end
            s, e = np.array([4.2, 27.3]), np.array([6.9, 31.9])
        else:
            cuts = np.sort(rng.uniform(0.0, period, size=2 * int(rng.integers(1, 4))))
            s, e = cuts[0::2], cuts[1::2]
        starts.append(s)
        ends.append(e)
        w.append(float(rng.uniform(0.1, 1.0)))
        v.append(40.0)
    intervals = RegionIntervals(tuple(starts), tuple(ends), period)
    peaks, observed = worst_phase_bound(intervals, np.array(w), np.array(v), rate, 30)
    phases = (np.arange(2000) + 0.5) / 2000.0
    for poi in range(6):
        worst, fewest = 0.0, 10**9
        for phase in phases:
            t = np.mod(phase + np.arange(30), period)
            inside = np.zeros(30, dtype=bool)
            for s, e in zip(starts[poi], ends[poi], strict=True):
                inside |= (t >= s) & (t <= e)
                if e > period:
                    inside |= t <= e - period
            worst = max(worst, converged_brute_force(inside, w[poi], v[poi]))
            fewest = min(fewest, int(inside.sum()))
        assert peaks[poi] == pytest.approx(worst, rel=1e-9)
        assert observed[poi] == fewest


# --- boundaries of the arguments, pinned for mutation testing (benchmarks/mutation.py) ---------


def test_loop_samples_at_its_boundaries():
    assert loop_samples(1.0, 1.0) == 1  # one sample is a loop
    assert loop_samples(0.5, 2.0) == 1  # a loop shorter than 1 s
    assert loop_samples(0.25, 4.0, rounding="up") == 1
    # the tolerance is relative to the sample count: 5e-10 of 1000 samples is float noise
    assert loop_samples(1000.0000005, 1.0) == 1000
    # ... and absolute (1e-9) below one sample: 1.5e-9 off one sample is not
    with pytest.raises(NonIntegerLoopError, match="not a multiple"):
        loop_samples(1.0 + 1.5e-9, 1.0)
    assert loop_samples(1.0 + 1.5e-9, 1.0, rounding="up") == 2
    assert loop_samples(1.0 + 0.5e-9, 1.0) == 1
    with pytest.raises(ValueError, match=r"^a loop needs at least one sample, got 1e-10$"):
        loop_samples(1e-10, 1.0)


@pytest.mark.parametrize("loop_time, sampling_rate, message", [
    (0.0, 1.0, r"^loop time must be a finite number > 0 s, got 0\.0$"),
    (-2.0, 1.0, r"^loop time must be a finite number > 0 s, got -2\.0$"),
    (float("inf"), 1.0, r"^loop time must be a finite number > 0 s, got inf$"),
    (float("nan"), 1.0, r"^loop time must be a finite number > 0 s, got nan$"),
    (10.0, 0.0, r"^sampling rate must be a finite number > 0 Hz, got 0\.0$"),
    (10.0, float("inf"), r"^sampling rate must be a finite number > 0 Hz, got inf$"),
    (10.0, -1.0, r"^sampling rate must be a finite number > 0 Hz, got -1\.0$"),
])
def test_loop_samples_names_the_bad_argument(loop_time, sampling_rate, message):
    with pytest.raises(ValueError, match=message):
        loop_samples(loop_time, sampling_rate)


def test_loop_samples_names_a_bad_rounding():
    with pytest.raises(ValueError, match=r"^rounding must be 'exact' or 'up', got 'nearest'$"):
        loop_samples(10.0, 1.0, rounding="nearest")


def test_stationary_posterior_is_the_limit_of_observing_every_sample():
    """Against the filter itself, observed at every sample until it stops changing."""
    w, v = np.array([0.7, 0.05, 3.0]), np.array([40.0, 2.0, 0.5])
    for fs in (0.5, 1.0, 5.0):
        posterior = 100.0 * w
        for _ in range(20000):
            prior = posterior + w / fs
            posterior = prior * v / (prior + v)
        np.testing.assert_allclose(stationary_posterior(w, v, fs), posterior, rtol=1e-12)
        # every finite block of observations ends above it
        for d in (1, 3, 30):
            block_end = steady_state_peak(w, v, fs, d, d)  # K = d: observed every sample
            assert np.all(block_end >= stationary_posterior(w, v, fs) + w / fs - 1e-12)


@pytest.mark.parametrize("kwargs, message", [
    (dict(process_noise=0.0), "process noise w must be finite and > 0"),
    (dict(measurement_noise=-1.0), "measurement noise v must be finite and > 0"),
])
def test_stationary_posterior_names_the_bad_argument(kwargs, message):
    args = dict(process_noise=0.5, measurement_noise=40.0, sampling_rate=1.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        stationary_posterior(**args)


@pytest.mark.parametrize("kwargs, message", [
    (dict(process_noise=0.0), r"^process noise w must be finite and > 0, got 0\.0$"),
    (dict(process_noise=float("inf")), "process noise w must be finite and > 0"),
    (dict(measurement_noise=float("nan")), "measurement noise v must be finite and > 0"),
    (dict(observations=0), r"^observations d must be >= 1, got 0$"),
    (dict(observations=1.5), r"^observations d must be whole numbers, got 1\.5$"),
    (dict(observations="3"), r"^observations d must be whole numbers, got '3'$"),
    (dict(observations=101), "observations d must not exceed loop samples K"),
    (dict(loop_samples=0), r"^loop samples K must be >= 1, got 0$"),
    (dict(loop_samples=float("inf")), "loop samples K must be whole numbers"),
    (dict(sampling_rate=0.0), r"^sampling rate must be finite and > 0 Hz, got 0\.0$"),
    (dict(sampling_rate=float("nan")), "sampling rate must be finite and > 0 Hz"),
])
def test_steady_state_peak_names_the_bad_argument(kwargs, message):
    args = dict(process_noise=0.5, measurement_noise=40.0, sampling_rate=1.0, loop_samples=100,
                observations=1)
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        steady_state_peak(**args)


def test_whole_numbers_given_as_floats_are_counts():
    exact = steady_state_peak(0.5, 40.0, 1.0, 100, 3)
    assert steady_state_peak(0.5, 40.0, 1.0, 100.0, 3.0) == exact
    assert steady_state_peak(0.5, 40.0, 1.0, np.uint8(100), np.int16(3)) == exact


@pytest.mark.parametrize("kwargs, message", [
    (dict(process_noise=0.0), "process noise w must be finite and > 0"),
    (dict(measurement_noise=float("nan")), "measurement noise v must be finite and > 0"),
])
def test_pattern_peak_names_the_bad_argument(kwargs, message):
    args = dict(observed=np.array([[True, False, False]]), process_noise=0.5,
                measurement_noise=40.0, sampling_rate=1.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        periodic_pattern_peak(**args)


def test_pattern_peak_of_a_single_pattern_and_of_integer_flags():
    flags = [1, 0, 0, 1, 0, 0, 0]
    expected = periodic_pattern_peak(np.array([flags], dtype=bool), 0.5, 40.0, 1.0)
    assert periodic_pattern_peak(np.array(flags, dtype=bool), 0.5, 40.0, 1.0) == expected
    assert periodic_pattern_peak([flags], 0.5, 40.0, 1.0) == expected
