"""Approaches onto a moving trajectory and stops: continuity at both ends, limits everywhere."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ftop_core.mavlink.manoeuvres import ApproachError, Stop, hover_reference, plan_approach
from ftop_core.planning.region import Limits
from ftop_core.planning.trajectory import LineSegment, Trajectory
from ftop_core.planning.transition import PrefixedTrajectory, State


def circle_reference(radius=15.0, speed=4.0, altitude=10.0):
    omega = speed / radius

    def reference(t):
        angle = omega * t
        return State(
            np.array([radius * np.cos(angle), radius * np.sin(angle), altitude]),
            speed * np.array([-np.sin(angle), np.cos(angle), 0.0]),
            -speed * omega * np.array([np.cos(angle), np.sin(angle), 0.0]))
    return reference


def dense(approach, k):
    t = np.linspace(0.0, approach.duration, 2001)
    return approach.segment.evaluate(t, k)


@settings(max_examples=15, deadline=None)
@given(st.floats(-40, 40), st.floats(-40, 40), st.floats(6, 14), st.floats(0, 30))
def test_approach_starts_at_the_measured_state_and_ends_on_the_moving_trajectory(
        x, y, z, start_time):
    reference = circle_reference()
    start = State(np.array([x, y, z]), np.array([0.5, -0.3, 0.0]), np.zeros(3))
    limits = Limits(5.0, 2.0)
    approach = plan_approach(start, start_time, reference, limits, vertical_speed_max=1.0)
    begin, end = approach.state(start_time), approach.state(approach.end_time)
    target = reference(approach.end_time)
    assert np.allclose(begin.position, start.position, atol=1e-6)
    assert np.allclose(begin.velocity, start.velocity, atol=1e-6)
    for got, want in ((end.position, target.position), (end.velocity, target.velocity),
                      (end.acceleration, target.acceleration)):
        assert np.allclose(got, want, atol=1e-6)
    velocity, acceleration = dense(approach, 1), dense(approach, 2)
    assert np.linalg.norm(velocity[:, :2], axis=1).max() <= 5.0 * (1 + 1e-6)
    assert np.abs(velocity[:, 2]).max() <= 1.0 * (1 + 1e-6)
    assert np.linalg.norm(acceleration[:, :2], axis=1).max() <= 2.0 * (1 + 1e-6)


def test_climb_is_an_approach_onto_a_hover_point():
    start = State(np.array([1.0, 2.0, 0.0]), np.zeros(3), np.zeros(3))
    approach = plan_approach(start, 0.0, hover_reference(np.array([1.0, 2.0, 10.0])),
                             Limits(5.0, 2.0), vertical_speed_max=1.0)
    assert approach.duration >= 10.0
    end = approach.state(approach.end_time)
    assert np.allclose(end.position, [1.0, 2.0, 10.0]) and np.allclose(end.velocity, 0.0)
    assert np.abs(dense(approach, 0)[:, :2] - [1.0, 2.0]).max() < 1e-6


def test_unreachable_target_raises():
    with pytest.raises(ApproachError, match="no feasible approach"):
        plan_approach(State(np.zeros(3), np.zeros(3), np.zeros(3)), 0.0,
                      hover_reference(np.array([5000.0, 0.0, 0.0])), Limits(5.0, 2.0),
                      max_duration=20.0)


def test_approach_onto_a_planner_trajectory_sampled_by_the_timing_contract():
    line = LineSegment(0.0, 10.0, np.array([0.0, 0.0, 10.0]), np.array([3.0, 0.0, 0.0]))
    back = LineSegment(10.0, 10.0, np.array([30.0, 0.0, 10.0]), np.array([-3.0, 0.0, 0.0]))
    trajectory = PrefixedTrajectory(loop=Trajectory(20.0, (line, back)))
    start_stamp = 100.0

    def reference(t):
        return State.from_sample(trajectory.sample(t - start_stamp))
    approach = plan_approach(State(np.array([5.0, 8.0, 10.0]), np.zeros(3), np.zeros(3)),
                             103.0, reference, Limits(5.0, 2.0))
    assert np.allclose(approach.state(approach.end_time).position,
                       reference(approach.end_time).position, atol=1e-6)


def test_stop_brakes_at_the_deceleration_and_holds():
    stop = Stop(10.0, np.array([0.0, 0.0, 5.0]), np.array([3.0, 4.0, 0.0]), 2.0)
    assert stop.braking_time == pytest.approx(2.5)
    assert np.allclose(stop.stop_position, [3.75, 5.0, 5.0])  # v^2 / 2a = 6.25 m along v
    start = stop.state(10.0)
    assert np.allclose(start.position, [0, 0, 5]) and np.allclose(start.velocity, [3, 4, 0])
    assert np.linalg.norm(start.acceleration) == pytest.approx(2.0)
    for t in (12.5, 20.0, 100.0):
        assert np.allclose(stop.state(t).velocity, 0.0)
        assert np.allclose(stop.state(t).position, stop.stop_position)
    times = np.linspace(10.0, 13.0, 301)
    positions = np.array([stop.state(t).position for t in times])
    assert np.all(np.linalg.norm(np.diff(positions, axis=0), axis=1) <= 5.0 * 0.01 + 1e-12)
