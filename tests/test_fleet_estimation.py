"""One filter fed by several vehicles (issue 19): observed by any, per-vehicle pose timing.

No ROS node here: the core (ftop_core.estimation) checked against brute force and a scalar
filter written in this file, and the node's ``pose_topics`` parsing (rclpy's name rules).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ftop_core.estimation.estimator import EstimatorSettings, PoiEstimator, PoiModel
from ftop_core.estimation.sampling import NS_PER_S, InstantSampler, SamplerSettings
from ftop_core.evaluation.monitoring import observed_by_any

S = NS_PER_S
POIS = [PoiModel("a", 0.0, 0.0, 10.0, 0.5, 40.0), PoiModel("b", 100.0, 0.0, 5.0, 0.2, 10.0),
        PoiModel("c", 0.0, 100.0, 8.0, 0.9, 25.0)]


def settings(rate: float = 1.0, timeout_ns: int = S // 2) -> EstimatorSettings:
    return EstimatorSettings(sampler=SamplerSettings(
        sampling_rate=rate, wait_ns=0, pose_timeout_ns=timeout_ns, max_pose_gap_ns=2 * S,
        future_tolerance_ns=S // 5))


# ------------------------------------------------------------------------- observed_by_any


def test_observed_by_any_matches_brute_force_over_random_fleets():
    rng = np.random.default_rng(19)
    for _ in range(300):
        count = int(rng.integers(0, 12))
        centres = rng.uniform(-50, 50, (count, 2))
        radii = rng.uniform(0.5, 20, count)
        vehicles = int(rng.integers(0, 5))
        positions = [None if rng.random() < 0.25 else rng.uniform(-60, 60, 3)
                     for _ in range(vehicles)]
        if count and positions and positions[0] is not None and rng.random() < 0.3:
            # exactly on a region's edge counts as inside (<=, as the planner counts it)
            angle = rng.uniform(0, 2 * math.pi)
            positions[0] = np.array([centres[0, 0] + 3.0 * math.cos(angle),
                                     centres[0, 1] + 3.0 * math.sin(angle), 20.0])
            radii[0] = 3.0 + 1e-12
        expected = [any(p is not None and math.hypot(p[0] - cx, p[1] - cy) <= r
                        for p in positions)
                    for (cx, cy), r in zip(centres, radii, strict=True)]
        got = observed_by_any(positions, centres, radii)
        assert got.dtype == bool and got.shape == (count,)
        assert got.tolist() == expected


def test_observed_by_any_without_a_position_observes_nothing():
    centres, radii = np.array([[0.0, 0.0]]), np.array([5.0])
    assert observed_by_any([], centres, radii).tolist() == [False]
    assert observed_by_any([None, None], centres, radii).tolist() == [False]
    assert observed_by_any([None, np.array([1.0, 1.0, 9.0])], centres, radii).tolist() == [True]


# ------------------------------------------------------------------- sampler, one track each


def test_an_instant_waits_for_every_vehicle_or_the_timeout_and_interpolates_each():
    s = InstantSampler(SamplerSettings(sampling_rate=1.0, pose_timeout_ns=S // 2,
                                       max_pose_gap_ns=S), vehicles=2)
    assert s.ready(100 * S + 1) == ([], [])  # grid starts at 101 s
    assert s.add_pose(100 * S + S // 2, np.array([0.0, 0.0, 20.0]), 101 * S, vehicle=0) is None
    assert s.add_pose(101 * S + S // 2, np.array([10.0, 0.0, 20.0]), 101 * S + S // 2,
                      vehicle=0) is None
    # vehicle 0 covers 101 s, vehicle 1 has nothing yet: no instant without the timeout
    assert s.ready(101 * S + S // 4)[0] == []  # before the timeout
    assert s.ready(101 * S + S // 2, timeouts=False)[0] == []
    assert s.add_pose(100 * S + S // 4, np.array([50.0, 4.0, 20.0]), 101 * S + S // 2,
                      vehicle=1) is None
    assert s.add_pose(101 * S + S // 4, np.array([54.0, 8.0, 20.0]), 101 * S + S // 2,
                      vehicle=1) is None
    instants, _ = s.ready(101 * S + S // 2, timeouts=False)
    assert [i.index for i in instants] == [101]
    p0, p1 = instants[0].positions
    np.testing.assert_allclose(p0, [5.0, 0.0, 20.0])  # halfway between its two poses
    np.testing.assert_allclose(p1, [53.0, 7.0, 20.0])  # 3/4 of the way
    np.testing.assert_allclose(instants[0].position, p0)  # the first vehicle's
    # 102 s: vehicle 1 falls silent; the instant goes at the timeout with vehicle 0 only
    s.add_pose(102 * S + S // 4, np.array([20.0, 0.0, 20.0]), 102 * S + S // 4, vehicle=0)
    assert s.ready(102 * S + S // 4, timeouts=False)[0] == []
    instants, _ = s.ready(102 * S + S // 2)
    assert [i.index for i in instants] == [102]
    assert instants[0].positions[1] is None
    np.testing.assert_allclose(instants[0].positions[0], [20.0 - 10.0 / 3, 0.0, 20.0])
    # 103 s: only vehicle 1 (vehicle 0 silent): position is vehicle 1's
    s.add_pose(103 * S, np.array([1.0, 2.0, 3.0]), 103 * S, vehicle=1)
    instants, _ = s.ready(103 * S + S // 2)
    assert instants[0].positions[0] is None
    np.testing.assert_allclose(instants[0].position, [1.0, 2.0, 3.0])


def test_vehicles_must_be_a_positive_integer():
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="vehicles"):
            InstantSampler(SamplerSettings(sampling_rate=1.0), vehicles=bad)


# ------------------------------------------------------------------------ one filter, a fleet


def fly_fleet(est: PoiEstimator, paths, start_s: int, end_s: int, step_s: float = 0.25):
    """Poses of every vehicle (paths[v](t_s) -> position or None: silent) and the estimates."""
    out = []
    for t in np.arange(start_s, end_s + 1e-9, step_s):
        now = int(round(t * S))
        for vehicle, path in enumerate(paths):
            position = path(t)
            if position is not None:
                assert est.add_pose(now, position, now, vehicle) is None
        results, _ = est.advance(now)
        out += results
    return out


def reference(results, paths, pois, rate=1.0):
    """Independent scalar filter: observed when any vehicle's position is in the region.

    The paths are piecewise constant and a pose lies at every instant: no interpolation needed.
    """
    variance = {p.id: 100.0 * p.process_noise for p in pois}
    expected = []
    for result in results:
        t = result.stamp_ns / S
        row = {}
        for poi in pois:
            prior = variance[poi.id] + poi.process_noise / rate
            inside = any(
                (q := path(t)) is not None and math.hypot(q[0] - poi.x, q[1] - poi.y) <= poi.radius
                for path in paths)
            posterior = 1.0 / (1.0 / prior + 1.0 / poi.measurement_noise) if inside else prior
            variance[poi.id] = posterior
            row[poi.id] = (prior, posterior, inside)
        expected.append(row)
    return expected


def test_a_poi_observed_by_either_vehicle_is_updated_by_the_one_filter():
    def first(t):  # hovers over a, then over c from 120 s
        return (1.0, 0.0, 20.0) if t < 120 else (0.0, 99.0, 20.0)

    def second(t):  # over b; silent from 115 s to 125 s
        return None if 115 <= t < 125 else (100.0, 1.0, 20.0)

    est = PoiEstimator(settings(), POIS, vehicles=2)
    est.advance(100 * S - 1)
    results = fly_fleet(est, [first, second], 100, 140)
    assert [r.index for r in results] == list(range(100, 141))
    expected = reference(results, [first, second], POIS)
    for result, row in zip(results, expected, strict=True):
        for i, poi in enumerate(POIS):
            prior, posterior, inside = row[poi.id]
            assert result.prior_variance[i] == pytest.approx(prior, rel=1e-12)
            assert result.variance[i] == pytest.approx(posterior, rel=1e-12)
            assert bool(result.observed[i]) == inside
    observed = np.array([r.observed for r in results])
    times = np.array([r.stamp_ns / S for r in results])
    assert observed[times < 115].all(axis=0).tolist() == [True, True, False]
    assert not observed[(times >= 115) & (times < 125), 1].any()  # b's vehicle silent
    assert observed[times >= 125].all(axis=0).tolist() == [False, True, True]


def test_two_vehicles_at_the_same_place_give_exactly_the_single_vehicle_filter():
    def path(t):
        return (100.0 - 2.5 * (t - 100), 0.3 * (t - 100), 20.0)

    single = PoiEstimator(settings(), POIS)
    double = PoiEstimator(settings(), POIS, vehicles=2)
    for est in (single, double):
        est.advance(100 * S - 1)
    one = fly_fleet(single, [path], 100, 150)
    two = fly_fleet(double, [path, path], 100, 150)
    assert len(one) == len(two) == 51 and any(r.observed.any() for r in one)
    for a, b in zip(one, two, strict=True):
        assert a.index == b.index
        np.testing.assert_array_equal(a.variance, b.variance)
        np.testing.assert_array_equal(a.observed, b.observed)
        np.testing.assert_array_equal(a.position, b.position)


def test_a_rate_change_keeps_every_vehicles_poses():
    est = PoiEstimator(settings(), POIS, vehicles=3)
    est.set_settings(settings(rate=2.0))
    assert len(est.sampler.tracks) == 3


# ------------------------------------------------------------------- the node's parameter


def test_pose_topics_parameter_is_validated_with_the_reason():
    from ftop_ros.estimator_node import PoseTopicsError, pose_topics_from_parameter

    assert pose_topics_from_parameter("") == ("pose",)
    assert pose_topics_from_parameter("  ", use_odom=True) == ("odom",)
    assert pose_topics_from_parameter("/uav1/pose, /uav2/pose,uav3/pose") == (
        "/uav1/pose", "/uav2/pose", "uav3/pose")
    cases = {
        "a,,b": "empty topic name",
        "/uav1/pose,": "empty topic name",
        "/uav1/pose,/uav1/pose": "listed twice",
        "pose,/fleet/pose": "listed twice (as 'pose')",
        "/uav1/pose,9bad": "not a valid topic name",
        "/uav1/po se": "not a valid topic name",
        "/uav1//pose": "not a valid topic name",
    }
    for value, reason in cases.items():
        with pytest.raises(PoseTopicsError, match=r"pose_topics: .*") as error:
            pose_topics_from_parameter(value, namespace="/fleet")
        assert reason in str(error.value), (value, str(error.value))
