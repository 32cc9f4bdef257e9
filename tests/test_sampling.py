"""Sample instants, pose interpolation and the timing rules (ftop_core.estimation.sampling)."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ftop_core.estimation.sampling import (
    MAX_SEPARATE_EMPTY_INSTANTS,
    NS_PER_S,
    InstantSampler,
    PoseTrack,
    SampleGrid,
    SamplerSettings,
)

S = NS_PER_S


def test_grid_of_whole_rates_is_exact():
    assert [SampleGrid(1.0).instant_ns(k) for k in (0, 1, 1_700_000_000)] == [
        0, S, 1_700_000_000 * S]
    assert SampleGrid(50.0).instant_ns(3) == 60_000_000
    assert SampleGrid(3.0).instant_ns(1) == 333_333_334  # ceil(1e9 / 3)


@settings(max_examples=200, deadline=None)
@given(rate=st.sampled_from([1.0, 3.0, 7.3, 50.0, 0.25, 1000.0, 0.001]),
       time_ns=st.integers(0, 2**62))
def test_grid_index_lookups_are_exact_inverses(rate, time_ns):
    grid = SampleGrid(rate)
    k = grid.first_index_at_or_after(time_ns)
    assert grid.instant_ns(k) >= time_ns > grid.instant_ns(k - 1)
    j = grid.last_index_at_or_before(time_ns)
    assert grid.instant_ns(j) <= time_ns < grid.instant_ns(j + 1)
    # the definition, independently: ceil(k 1e9 / f) with exact rationals
    exact = Fraction(k) * S / Fraction(rate)
    assert grid.instant_ns(k) == -((-exact.numerator) // exact.denominator)


def test_grid_rejects_bad_rates():
    for rate in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="sampling rate"):
            SampleGrid(rate)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.integers(1, 10**9), st.floats(-100, 100), st.floats(-100, 100)),
                min_size=2, max_size=30),
       st.integers(0, 2 * 10**9))
def test_interpolation_matches_numpy_interp(steps, offset):
    track = PoseTrack()
    stamps, xs, ys = [], [], []
    t = 0
    for step, x, y in steps:
        t += step
        assert track.add(t, [x, y, 1.0]) is None
        stamps.append(t)
        xs.append(x)
        ys.append(y)
    query = stamps[0] + offset
    got = track.position_at(query, max_gap_ns=10**9)
    if query > stamps[-1]:
        assert got is None
    else:
        assert got is not None
        assert got[0] == pytest.approx(np.interp(query, stamps, xs), abs=1e-9)
        assert got[1] == pytest.approx(np.interp(query, stamps, ys), abs=1e-9)
        assert got[2] == 1.0


def test_pose_track_rejects_bad_poses_and_respects_the_gap():
    track = PoseTrack()
    assert track.add(10, [0, 0, 0]) is None
    assert track.add(10, [1, 0, 0]).kind == "pose_out_of_order"
    assert track.add(5, [1, 0, 0]).kind == "pose_out_of_order"
    assert track.add(20, [np.nan, 0, 0]).kind == "pose_not_finite"
    assert track.add(20, [0, np.inf, 0]).kind == "pose_not_finite"
    assert track.add(30, [3, 0, 0]) is None
    assert track.position_at(20, max_gap_ns=20)[0] == pytest.approx(1.5)
    assert track.position_at(20, max_gap_ns=19) is None  # poses too far apart
    assert track.position_at(30, max_gap_ns=0)[0] == 3.0  # a pose exactly at the instant
    assert track.position_at(5, max_gap_ns=100) is None  # nothing before
    assert len(track) == 2


def sampler(**kwargs):
    values = dict(sampling_rate=1.0, wait_ns=0, pose_timeout_ns=S // 2, max_pose_gap_ns=S,
                  future_tolerance_ns=S // 5, jump_threshold_ns=10 * S)
    values.update(kwargs)
    return InstantSampler(SamplerSettings(**values))


def test_an_instant_waits_for_a_pose_after_it_then_is_processed_once():
    s = sampler()
    assert s.ready(100 * S + 1) == ([], [])  # starts at the next instant, 101 s
    assert s.add_pose(100 * S + 500_000_000, [0, 0, 0], 101 * S) is None
    assert s.ready(101 * S + 100)[0] == []  # no pose after 101 s yet: waits
    assert s.add_pose(101 * S + 500_000_000, [10, 0, 0], 101 * S + 500_000_000) is None
    instants, _ = s.ready(101 * S + 500_000_000)
    assert [i.index for i in instants] == [101]
    assert instants[0].position[0] == pytest.approx(5.0)
    assert s.ready(101 * S + 600_000_000) == ([], [])  # never again


def test_a_pose_stream_that_lags_past_the_timeout_leaves_the_instant_without_position():
    s = sampler(pose_timeout_ns=S // 2)
    s.ready(9 * S + 1)
    s.add_pose(9 * S + 900_000_000, [0, 0, 0], 10 * S)
    instants, _ = s.ready(10 * S + 499_999_999)
    assert instants == []
    instants, _ = s.ready(10 * S + 500_000_000)  # timeout: processed without a position
    assert [(i.index, i.position) for i in instants] == [(10, None)]
    # the late pose arrives: instant 10 is not processed again; 11 uses it
    s.add_pose(10 * S + 100_000_000, [1, 0, 0], 10 * S + 600_000_000)
    s.add_pose(11 * S + 100_000_000, [2, 0, 0], 11 * S + 100_000_000)
    instants, _ = s.ready(11 * S + 100_000_000)
    assert [i.index for i in instants] == [11]
    assert instants[0].position[0] == pytest.approx(1.9)


def test_measurement_wait_holds_an_instant_back():
    s = sampler(wait_ns=S // 4)
    s.ready(S // 2)
    s.add_pose(S // 2, [0, 0, 0], S // 2)
    s.add_pose(S + S // 10, [1, 0, 0], S + S // 10)
    assert s.ready(S + S // 10)[0] == []
    assert [i.index for i in s.ready(S + S // 4)[0]] == [1]


def test_future_poses_and_an_unstarted_clock_are_rejected():
    s = sampler(future_tolerance_ns=S // 5)
    assert s.add_pose(S, [0, 0, 0], 0).kind == "clock_not_started"
    assert s.add_pose(S + S // 5 + 1, [0, 0, 0], S).kind == "pose_from_future"
    assert s.add_pose(S + S // 5, [0, 0, 0], S) is None
    assert s.ready(0) == ([], [])


def test_backward_clock_jump_restarts_the_grid_and_forgets_poses():
    s = sampler()
    s.ready(100 * S + 1)
    s.add_pose(101 * S, [0, 0, 0], 101 * S)
    instants, issues = s.ready(101 * S)
    assert [i.index for i in instants] == [101] and not issues
    instants, issues = s.ready(5 * S + 1)
    assert [i.kind for i in issues] == ["clock_jump_backward"]
    assert instants == [] and len(s.track) == 0 and s.next_index == 6
    s.add_pose(6 * S, [1, 1, 1], 6 * S)
    instants, issues = s.ready(6 * S)
    assert [i.index for i in instants] == [6] and not issues


def test_forward_clock_jump_is_reported_and_a_long_empty_stretch_is_one_step():
    s = sampler(jump_threshold_ns=10 * S)
    s.ready(S)
    years = 10**8  # seconds
    instants, issues = s.ready(years * S)
    assert [i.kind for i in issues] == ["clock_jump_forward"]
    # every instant up to the last due one, without positions, in few steps
    assert sum(i.skipped for i in instants) == years - 1
    assert len(instants) <= MAX_SEPARATE_EMPTY_INSTANTS + 2
    assert all(i.position is None for i in instants)
    assert instants[-1].index == years - 1  # years s is not due yet (timeout 0.5 s)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), batches=st.integers(1, 40))
def test_the_instants_do_not_depend_on_how_poses_and_clock_readings_interleave(seed, batches):
    # Poses at ~7 Hz, instants at 2 Hz, delivered in random bursts that arrive up to 0.3 s
    # after their last pose: the same instants with the same positions as all at once.
    rng = np.random.default_rng(seed)
    stamps = np.cumsum(rng.integers(100_000_000, 185_000_000, 80)) + 10 * S
    positions = rng.normal(0.0, 10.0, (80, 3))
    reference = sampler(sampling_rate=2.0, pose_timeout_ns=S)
    reference.ready(int(stamps[0]))
    for t, p in zip(stamps, positions, strict=True):
        reference.add_pose(int(t), p, int(t))
    expected, _ = reference.ready(int(stamps[-1]))
    live = sampler(sampling_rate=2.0, pose_timeout_ns=S)
    live.ready(int(stamps[0]))
    got = []
    cuts = np.sort(rng.integers(0, 80, batches))
    start, now = 0, int(stamps[0])
    for cut in [*cuts, 80]:
        # a batch arrives together, up to 0.3 s after its last pose (the clock never goes back)
        now = max(now, int(stamps[max(cut - 1, 0)]) + int(rng.integers(0, 300_000_000)))
        for t, p in zip(stamps[start:cut], positions[start:cut], strict=True):
            assert live.add_pose(int(t), p, now) is None
            got += live.ready(now, timeouts=False)[0]  # a pose callback
        got += live.ready(now)[0]  # the periodic check, after the burst was read
        start = cut
    got += live.ready(max(now, int(stamps[-1])))[0]
    assert [i.index for i in got] == [i.index for i in expected]
    for a, b in zip(got, expected, strict=True):
        np.testing.assert_allclose(a.position, b.position, rtol=1e-12)
