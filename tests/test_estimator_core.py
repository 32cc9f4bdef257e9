"""The per-POI estimator of ftop_core (no ROS): measurements, POI sets, plans, a flown plan."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ftop_core.estimation.estimator import EstimatorSettings, PoiEstimator, PoiModel
from ftop_core.estimation.plan_checks import planned_monitoring, revisit_times
from ftop_core.estimation.sampling import NS_PER_S, SamplerSettings
from ftop_core.evaluation.scenario import paper_scenario
from ftop_core.planning.observability import observed_pattern, region_intervals
from ftop_core.planning.plan import PlanOptions, plan
from ftop_core.planning.uncertainty import periodic_pattern_peak

S = NS_PER_S
POIS = [PoiModel("a", 0.0, 0.0, 10.0, 0.5, 40.0), PoiModel("b", 100.0, 0.0, 5.0, 0.2, 10.0)]


def estimator(pois=POIS, rate=1.0, **kwargs):
    sampler = SamplerSettings(sampling_rate=rate, wait_ns=0, pose_timeout_ns=S // 2,
                              max_pose_gap_ns=2 * S, future_tolerance_ns=S // 5)
    values = dict(measurement_tolerance_ns=S // 100)
    values.update(kwargs)
    return PoiEstimator(EstimatorSettings(sampler=sampler, **values), pois)


def hover(est, position, start_s, end_s, step_s=0.25, measure=None):
    """Poses every step_s from start_s to end_s at ``position``; returns the estimates."""
    out, issues = [], []
    for t in np.arange(start_s, end_s + 1e-9, step_s):
        now = int(round(t * S))
        if measure is not None and abs(t - round(t)) < 1e-9:
            for poi, value in measure.items():
                issue = est.add_measurement(poi, now, value, now)
                issues.append(issue)
        issues.append(est.add_pose(now, position, now))
        results, more = est.advance(now)
        out += results
        issues += more
    return out, [i for i in issues if i is not None]


def test_observed_poi_variance_update_and_mean_with_a_measurement():
    est = estimator()
    est.advance(10 * S - 1)
    results, issues = hover(est, [0.0, 0.0, 20.0], 10.0, 12.0, measure={"a": 7.0})
    assert not issues
    assert [r.index for r in results] == [10, 11, 12]
    first = results[0]
    p0 = 100 * 0.5 + 0.5
    assert first.prior_variance[0] == pytest.approx(p0)
    assert first.variance[0] == pytest.approx(p0 * 40 / (p0 + 40))
    assert first.mean[0] == pytest.approx(p0 / (p0 + 40) * 7.0)
    assert first.observed.tolist() == [True, False] and first.measured.tolist() == [True, False]
    assert first.variance[1] == pytest.approx(100 * 0.2 + 0.2)
    assert results[-1].loop_observations.tolist() == [3, 0]
    assert results[-1].last_observed_ns.tolist() == [12 * S, -1]


def test_measurement_association_and_every_rejection():
    est = estimator()
    est.advance(10 * S - 1)
    now = 10 * S
    assert est.add_measurement("zz", now, 1.0, now).kind == "measurement_unknown_poi"
    assert est.add_measurement("a", now, math.nan, now).kind == "measurement_not_finite"
    assert est.add_measurement("a", now + S // 2, 1.0, now).kind == "measurement_from_future"
    assert est.add_measurement("a", now + S // 50, 1.0, now).kind == "measurement_off_instant"
    assert est.add_measurement("a", now + S // 200, 1.0, now) is None  # within 10 ms
    assert est.add_measurement("a", now - S // 200, 2.0, now).kind == "measurement_duplicate"
    assert est.add_measurement("b", now, 3.0, now) is None  # b will not be observed
    results, issues = hover(est, [0.0, 0.0, 20.0], 10.0, 10.5)
    assert [i.kind for i in issues] == ["measurement_outside_region"]
    assert results[0].measured.tolist() == [True, False]
    assert est.add_measurement("a", now, 1.0, 11 * S).kind == "measurement_late"
    # an instant without a pose (the stream stops): its measurement is dropped
    assert est.add_measurement("a", 11 * S, 1.0, 11 * S) is None
    results, issues = est.advance(12 * S)
    assert [r.position for r in results] == [None]
    assert sorted(i.kind for i in issues) == ["instant_without_pose", "measurement_without_pose"]
    assert not results[0].measured.any()


def test_poi_set_change_keeps_the_state_of_surviving_ids():
    est = estimator()
    est.advance(10 * S - 1)
    before, _ = hover(est, [0.0, 0.0, 20.0], 10.0, 14.0, measure={"a": 3.0})
    a_mean, a_var = before[-1].mean[0], before[-1].variance[0]
    est.set_pois([PoiModel("c", 300.0, 0.0, 5.0, 1.0, 1.0), POIS[0]])
    after, _ = est.advance(15 * S + S // 2)
    assert est.ids == ("c", "a")
    r = after[0]
    assert r.prior_variance[1] == pytest.approx(a_var + 0.5)  # continues, no reset
    assert r.mean[1] == a_mean
    assert r.last_observed_ns[1] == 14 * S
    assert r.prior_variance[0] == pytest.approx(100 * 1.0 + 1.0)  # new: initial variance
    assert r.loop_observations.tolist() == [0, 5]


def test_rate_change_predicts_the_time_that_passed():
    est = estimator(rate=1.0)
    est.advance(10 * S - 1)
    results, _ = hover(est, [500.0, 0.0, 20.0], 10.0, 11.3)  # instants 10 and 11 s
    assert results[-1].stamp_ns == 11 * S
    variance = results[-1].variance.copy()
    settings = est.settings
    est.set_settings(EstimatorSettings(
        sampler=SamplerSettings(sampling_rate=0.4, wait_ns=0, pose_timeout_ns=S // 2,
                                max_pose_gap_ns=2 * S, future_tolerance_ns=S // 5),
        measurement_tolerance_ns=settings.measurement_tolerance_ns))
    results, _ = hover(est, [500.0, 0.0, 20.0], 11.5, 15.0)
    # the 0.4 Hz grid: 12.5 s (1.5 s after the last 1 Hz instant), then 15 s
    assert [r.stamp_ns for r in results] == [int(12.5 * S), 15 * S]
    w = np.array([0.5, 0.2])
    np.testing.assert_allclose(results[0].prior_variance, variance + 1.5 * w, rtol=1e-12)
    np.testing.assert_allclose(results[1].prior_variance, variance + 4.0 * w, rtol=1e-12)


def test_revisit_and_bound_checks_against_a_plan():
    est = estimator(revisit_margin_ns=S, variance_margin=0.1, bound_grace_loops=0.0)
    est.advance(10 * S - 1)
    dwell = {"a": (0.0, 4.0), "b": (10.0, 12.0)}
    promise = planned_monitoring(trajectory_id=7, start_ns=10 * S, transition_duration=0.0,
                                 period=20.0, dwell=dwell, poi_ids=["a", "b"],
                                 peak_variance=[60.0, 25.0], sampling_rate=1.0)
    assert promise.revisit_time == revisit_times(20.0, dwell, 1.0) == {"a": 18.0, "b": 20.0}
    est.set_plan(promise)
    results, _ = hover(est, [0.0, 0.0, 20.0], 10.0, 50.0)  # hovers over a, never visits b
    by_time = {r.stamp_ns // S: r for r in results}
    assert by_time[30].check.trajectory_id == 7
    # b's prior at t: 20 + 0.2 (t - 9), above 25 (1 + 0.1) = 27.5 from t > 46.5 s
    assert by_time[46].check.over_bound == ()
    assert [poi for poi, _, _ in by_time[47].check.over_bound] == ["b"]
    # b is overdue once 20 + 1 s passed since the loop origin (10 s), not before
    assert by_time[31].check.overdue == ()
    assert [(p, round(e), r) for p, e, r in by_time[32].check.overdue] == [("b", 22, 20.0)]
    assert by_time[32].bound.tolist() == [60.0, 25.0]


def test_loop_windows_count_observations_and_reset():
    est = estimator()
    est.advance(10 * S - 1)
    promise = planned_monitoring(trajectory_id=1, start_ns=10 * S, transition_duration=0.0,
                                 period=10.0, dwell={"a": (0.0, 4.0)}, poi_ids=["a"],
                                 peak_variance=[50.0], sampling_rate=1.0)
    assert promise.window_offset == pytest.approx(7.0)  # middle of the gap [4, 10)
    est.set_plan(promise)
    results, _ = hover(est, [0.0, 0.0, 20.0], 10.0, 30.0)
    counts = {r.stamp_ns // S: (int(r.loop_observations[0]), r.loop_start_ns // S)
              for r in results}
    assert counts[16] == (7, 7) and counts[17] == (1, 17) and counts[26] == (10, 17)


@pytest.fixture(scope="module")
def small_plan():
    problem = paper_scenario(4, seed=2, size=200.0)
    return problem, plan(problem, PlanOptions(workers=1))


def test_flying_a_plan_exactly_reaches_the_bound_of_its_sampling_phase(small_plan):
    problem, result = small_plan
    loop = result.trajectory
    pois = [PoiModel(p.id, p.position[0], p.position[1], p.radius, p.process_noise,
                     p.measurement_noise) for p in problem.pois]
    est = estimator(pois)
    start_ns = 1000 * S + 370_000_000  # sampling phase 0.63 s into the loop
    est.advance(start_ns)
    est.set_plan(planned_monitoring(
        trajectory_id=1, start_ns=start_ns, transition_duration=0.0, period=loop.period,
        dwell=loop.dwell, poi_ids=result.poi_ids, peak_variance=result.peak_variance,
        sampling_rate=1.0))
    loops = 30  # POIs seen once per loop forget the initial variance by ~0.4 per loop
    taus = np.arange(0.0, loops * loop.period, 0.05)
    positions = loop.position(np.mod(taus, loop.period))
    results = []
    for tau, position in zip(taus, positions, strict=True):
        now = start_ns + int(round(tau * S))
        assert est.add_pose(now, position, now) is None
        results += est.advance(now)[0]
    # the test is about the filter, not about interpolation: no instant is within 2 ms of a
    # region boundary crossing (poses are 50 ms apart, the chord error is a few mm)
    intervals = region_intervals(loop, problem.centres_xy, problem.radii)
    samples = round(loop.period)
    phase = (math.ceil(start_ns / S) * S - start_ns) / S
    ends = np.concatenate([*intervals.starts, *intervals.ends])
    instants = phase + np.arange(samples)
    distance = np.abs(np.mod(instants[:, None] - ends[None, :] + 0.5 * loop.period,
                             loop.period) - 0.5 * loop.period)
    assert distance.min() > 0.002
    last = [r for r in results if r.stamp_ns >= start_ns + (loops - 1) * loop.period * S]
    flown_peak = np.max([r.prior_variance for r in last], axis=0)
    # the exact steady state of the pattern this phase observes
    pattern = np.array([observed_pattern(a, b, loop.period, phase, 1.0, samples)
                        for a, b in zip(intervals.starts, intervals.ends, strict=True)])
    expected = periodic_pattern_peak(pattern, problem.process_noise, problem.measurement_noise,
                                     1.0)
    np.testing.assert_allclose(flown_peak, expected, rtol=1e-9)
    assert np.all(flown_peak <= result.peak_variance * (1 + 1e-9))  # the worst phase bounds it
    assert all(not r.check.overdue and not r.check.over_bound for r in last)
    assert last[-1].loop_observations.sum() > 0
