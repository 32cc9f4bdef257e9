"""ftop_core <-> ROS message conversions: exact round trips, validation, visualisation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ftop_msgs.msg import PoiArray, PointOfInterest, TrajectorySegment
from geometry_msgs.msg import Point

from ftop_core.evaluation.scenario import paper_scenario
from ftop_core.planning.plan import plan
from ftop_core.planning.problem import ProblemError, Vehicle
from ftop_core.planning.region import Limits
from ftop_core.planning.trajectory import LineSegment, SplineSegment, TrajectoryFormatError
from ftop_core.planning.transition import PrefixedTrajectory, State, plan_transition
from ftop_ros.conversions import (
    markers_from_plan,
    ns_to_time,
    path_from_trajectory,
    poi_array_from_problem,
    problem_from_poi_array,
    segment_from_msg,
    segment_to_msg,
    time_to_ns,
    trajectory_from_msg,
    trajectory_to_msg,
)

VEHICLE = Vehicle(v_max=16.0, a_max=17.3, altitude=20.0)


@pytest.fixture(scope="module")
def planned():
    problem = paper_scenario(6, seed=3)
    return problem, plan(problem)


@pytest.fixture(scope="module")
def with_transition(planned):
    problem, result = planned
    other = plan(paper_scenario(5, seed=4))
    start = State.from_sample(other.trajectory.sample(12.345))
    return plan_transition(start, result.trajectory, Limits(16.0, 17.3)).trajectory


def test_time_round_trip():
    for ns in (0, 1, 999_999_999, 1_000_000_000, 1_797_064_130_421_663_590):
        assert time_to_ns(ns_to_time(ns)) == ns
    assert ns_to_time(1_500_000_000).sec == 1 and ns_to_time(1_500_000_000).nanosec == 5 * 10**8
    with pytest.raises(ValueError):
        ns_to_time(-1)


def test_segments_round_trip_exactly():
    line = LineSegment(1.25, 3.5, np.array([1.0 / 3.0, -2.0, 20.0]), np.array([16.0, 0.1, 0.0]))
    spline = SplineSegment(4.75, 0.6, 0.1, np.random.default_rng(0).normal(size=(9, 3)), "p7")
    for segment in (line, spline):
        back = segment_from_msg(segment_to_msg(segment))
        assert type(back) is type(segment)
        assert back.start_time == segment.start_time and back.duration == segment.duration
        local = np.linspace(0.0, segment.duration, 50)
        for derivative in range(4):
            np.testing.assert_array_equal(
                back.evaluate(local, derivative), segment.evaluate(local, derivative)
            )
    assert segment_from_msg(segment_to_msg(spline)).poi_id == "p7"


def test_malformed_segments_are_rejected():
    bad_type = TrajectorySegment(type=7, duration=1.0)
    with pytest.raises(TrajectoryFormatError, match="unknown type"):
        segment_from_msg(bad_type)
    too_few = TrajectorySegment(type=TrajectorySegment.TYPE_BSPLINE, duration=0.3,
                                knot_spacing=0.1, control_points=[Point()] * 3)
    with pytest.raises(TrajectoryFormatError):
        segment_from_msg(too_few)


@pytest.mark.parametrize("prefixed", [False, True])
def test_trajectory_round_trip_samples_identically(planned, with_transition, prefixed):
    problem, result = planned
    trajectory = with_transition if prefixed else PrefixedTrajectory(loop=result.trajectory)
    message = trajectory_to_msg(
        trajectory, result, trajectory_id=42, start_ns=1_700_000_000_123_456_789,
        stamp_ns=1_700_000_001_000_000_000, frame_id="map",
    )
    assert message.header.frame_id == "map"
    assert message.trajectory_id == 42
    assert time_to_ns(message.start_stamp) == 1_700_000_000_123_456_789
    assert message.period == result.loop_time
    assert list(message.visit_order) == list(result.order)
    assert list(message.poi_ids) == list(problem.ids)
    assert list(message.observations) == [int(d) for d in result.observations]
    assert list(message.peak_variance) == [float(p) for p in result.peak_variance]
    assert (message.v_max, message.a_max, message.j_max) == (16.0, 17.3, 0.0)
    assert message.sampling_rate == 1.0
    assert (len(message.transition) > 0) == prefixed

    back = trajectory_from_msg(message)
    assert back.transition_duration == trajectory.transition_duration
    taus = np.concatenate([
        np.linspace(0.0, trajectory.transition_duration + 2 * result.loop_time, 3001),
        [trajectory.transition_duration],
    ])
    a, b = back.sample(taus), trajectory.sample(taus)
    for name in ("position", "velocity", "acceleration", "jerk"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    # Dwell windows are rebuilt from the segments that name a POI (equal up to round-off).
    assert set(back.loop.dwell) == set(trajectory.loop.dwell)
    for poi_id, window in trajectory.loop.dwell.items():
        assert back.loop.dwell[poi_id] == pytest.approx(window, abs=1e-9)


def test_problem_round_trips_through_a_poi_array(planned):
    problem, _ = planned
    message = poi_array_from_problem(problem, frame_id="map", stamp_ns=5)
    assert message.header.frame_id == "map" and len(message.pois) == len(problem.pois)
    back = problem_from_poi_array(message, problem.vehicle, problem.sampling_rate)
    assert back == problem


def _array(*pois, frame_id="map"):
    message = PoiArray()
    message.header.frame_id = frame_id
    message.pois = list(pois)
    return message


def _poi(poi_id, x, y, radius=5.0, w=0.5, v=40.0):
    return PointOfInterest(id=poi_id, position=Point(x=x, y=y, z=20.0), radius=radius,
                           process_noise=w, measurement_noise=v)


@pytest.mark.parametrize(
    ("message", "match"),
    [
        (_array(), "at least 2 POIs"),
        (_array(_poi("a", 0.0, 0.0)), "at least 2 POIs"),
        (_array(_poi("a", 0.0, 0.0), _poi("a", 50.0, 0.0)), "duplicate id 'a'"),
        (_array(_poi("a", math.nan, 0.0), _poi("b", 50.0, 0.0)), "finite"),
        (_array(_poi("a", 0.0, 0.0, w=-1.0), _poi("b", 50.0, 0.0)), "process_noise"),
        (_array(_poi("a", 0.0, 0.0), _poi("b", 3.0, 0.0)), "overlap"),
        (_array(_poi("", 0.0, 0.0), _poi("b", 50.0, 0.0)), "non-empty"),
        (_array(_poi("a", 0.0, 0.0), _poi("b", 50.0, 0.0), frame_id="odom"), "frame_id"),
    ],
)
def test_invalid_poi_arrays_are_rejected_with_a_reason(message, match):
    with pytest.raises(ProblemError, match=match):
        problem_from_poi_array(message, VEHICLE, 1.0, frame_id="map")


def test_path_follows_the_trajectory_and_is_stamped_in_flight_time(with_transition):
    trajectory = with_transition
    path = path_from_trajectory(trajectory, start_ns=10**18, stamp_ns=10**18 - 5, spacing=0.5)
    total = trajectory.transition_duration + trajectory.period
    assert len(path.poses) >= total / 0.5
    assert path.header.frame_id == "map"
    last = path.poses[-1]
    assert time_to_ns(last.header.stamp) == 10**18 + round(total * 1e9)
    expected = trajectory.sample(total).position[0]
    assert [last.pose.position.x, last.pose.position.y, last.pose.position.z] == pytest.approx(
        expected.tolist()
    )


def test_markers_show_every_poi_coloured_by_its_bound(planned):
    problem, result = planned
    markers = markers_from_plan(problem, result, stamp_ns=0).markers
    assert markers[0].action == markers[0].DELETEALL
    discs = [m for m in markers if m.ns == "poi_regions"]
    labels = [m for m in markers if m.ns == "poi_labels"]
    assert len(discs) == len(labels) == len(problem.pois)
    worst = int(np.argmax(result.peak_variance))
    assert discs[worst].color.r == pytest.approx(1.0)
    assert discs[worst].scale.x == pytest.approx(2 * problem.pois[worst].radius)
    assert all(problem.pois[k].id in labels[k].text for k in range(len(labels)))
