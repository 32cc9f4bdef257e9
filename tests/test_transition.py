"""The replanning transition: continuity at the switch and at the join, limits, structure."""

from __future__ import annotations

import numpy as np
import pytest

from ftop_core.evaluation.scenario import paper_scenario
from ftop_core.planning.bspline import boundary_state
from ftop_core.planning.plan import plan
from ftop_core.planning.region import Limits
from ftop_core.planning.trajectory import LineSegment, SplineSegment, Trajectory
from ftop_core.planning.transition import (
    PrefixedTrajectory,
    State,
    TransitionError,
    boundary_points_for_state,
    plan_transition,
    replan_transition,
    rotate_loop,
    switch_candidates,
)

LIMITS = Limits(v_max=16.0, a_max=17.3)


def circle_loop(radius, centre, *, points=16, speed=8.0, z=20.0):
    """A closed, C2 periodic uniform cubic B-spline close to a circle."""
    angles = np.linspace(0.0, 2.0 * np.pi, points, endpoint=False)
    ring = np.stack(
        [centre[0] + radius * np.cos(angles), centre[1] + radius * np.sin(angles),
         np.full(points, z)], axis=1,
    )
    control = np.concatenate([ring, ring[:3]])
    dt = 2.0 * radius * np.sin(np.pi / points) / speed
    return Trajectory(points * dt, (SplineSegment(0.0, points * dt, dt, control),))


@pytest.fixture(scope="module")
def plans():
    return plan(paper_scenario(6, seed=1)), plan(paper_scenario(7, seed=2))


def assert_continuous(before, after, atol=1e-6):
    for name in ("position", "velocity", "acceleration"):
        np.testing.assert_allclose(getattr(after, name), getattr(before, name), atol=atol,
                                   err_msg=name)


def assert_within(trajectory, t_end, limits, tol=1e-6):
    sample = trajectory.sample(np.linspace(0.0, t_end, 4000))
    assert np.linalg.norm(sample.velocity, axis=1).max() <= limits.v_max * (1 + tol)
    assert np.linalg.norm(sample.acceleration, axis=1).max() <= limits.a_max * (1 + tol)
    if limits.j_max is not None:
        assert np.linalg.norm(sample.jerk, axis=1).max() <= limits.j_max * (1 + tol)


def test_boundary_points_reproduce_the_state():
    state = State([1.0, -2.0, 3.0], [4.0, 0.5, -1.0], [0.3, -7.0, 2.0])
    for dt in (0.05, 0.2, 1.3):
        first = boundary_points_for_state(state, dt)
        padded = np.concatenate([first, first[-1:] + 1.0])
        for end, points in (("start", padded), ("end", np.concatenate([padded[:1], first]))):
            p, v, a = boundary_state(points, dt, end)
            np.testing.assert_allclose(p, state.position, atol=1e-12)
            np.testing.assert_allclose(v, state.velocity, atol=1e-12)
            np.testing.assert_allclose(a, state.acceleration, atol=1e-12)


def test_rotate_loop_is_a_time_shift(plans):
    loop = plans[0].trajectory
    k = len(loop.segments) // 2 + 1
    shift = loop.segments[k].start_time
    rotated = rotate_loop(loop, k)
    assert rotated.period == loop.period
    times = np.linspace(0.0, 2 * loop.period, 1001)
    a, b = rotated.sample(times), loop.sample(times + shift)
    np.testing.assert_allclose(a.position, b.position, atol=1e-9)
    np.testing.assert_allclose(a.velocity, b.velocity, atol=1e-9)
    assert set(rotated.dwell) == set(loop.dwell)
    for poi_id, (t_in, t_out) in rotated.dwell.items():
        original = loop.dwell[poi_id]
        assert t_out - t_in == pytest.approx(original[1] - original[0])
        assert np.mod(t_in + shift - original[0], loop.period) == pytest.approx(0.0, abs=1e-9) \
            or np.mod(t_in + shift - original[0], loop.period) == pytest.approx(loop.period)


def test_prefixed_trajectory_without_prefix_is_the_loop(plans):
    loop = plans[0].trajectory
    prefixed = PrefixedTrajectory(loop=loop)
    times = np.linspace(-5.0, 3 * loop.period, 777)
    np.testing.assert_array_equal(prefixed.sample(times).position, loop.sample(times).position)
    assert prefixed.transition_duration == 0.0


@pytest.mark.parametrize("switch_time", [0.0, 3.3, 11.9, 40.2])
def test_transition_between_real_plans_is_continuous_and_feasible(plans, switch_time):
    old, new = plans
    start = State.from_sample(old.trajectory.sample(switch_time))
    transition = plan_transition(start, new.trajectory, LIMITS)
    joined = transition.trajectory
    duration = transition.duration
    assert duration > 0 and joined.transition_duration == pytest.approx(duration)
    # At the switch: the state of the old trajectory.
    assert_continuous(old.trajectory.sample(switch_time), joined.sample(0.0))
    # At the join: the new loop at join_phase, and the rotated loop's time 0.
    assert_continuous(new.trajectory.sample(transition.join_phase), joined.sample(duration))
    assert_continuous(joined.sample(duration - 1e-9), joined.sample(duration), atol=1e-5)
    # After the join the new loop is flown, periodically.
    taus = duration + np.linspace(0.0, 2 * new.loop_time, 500)
    np.testing.assert_allclose(
        joined.sample(taus).position,
        new.trajectory.sample(taus - duration + transition.join_phase).position,
        atol=1e-9,
    )
    assert_within(joined, duration + new.loop_time, LIMITS)


def test_transition_between_circles_changes_altitude_within_jerk_limit():
    old = circle_loop(50.0, (0.0, 0.0))
    new = circle_loop(40.0, (150.0, 40.0), z=30.0, speed=10.0)
    limits = Limits(v_max=16.0, a_max=17.3, j_max=40.0)
    start = State.from_sample(old.sample(7.0))
    transition = plan_transition(start, new, limits)
    assert_continuous(old.sample(7.0), transition.trajectory.sample(0.0))
    assert_continuous(new.sample(transition.join_phase),
                      transition.trajectory.sample(transition.duration))
    assert_within(transition.trajectory, transition.duration, limits)
    assert transition.trajectory.sample(transition.duration).position[0, 2] == pytest.approx(30.0)


def test_start_state_beyond_the_limits_is_infeasible():
    line = LineSegment(0.0, 10.0, np.zeros(3), np.array([10.0, 0.0, 0.0]))
    back = LineSegment(10.0, 10.0, np.array([100.0, 0.0, 0.0]), np.array([-10.0, 0.0, 0.0]))
    loop = Trajectory(20.0, (line, back))
    too_fast = State([0.0, 0.0, 0.0], [40.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    with pytest.raises(TransitionError, match="no feasible transition"):
        plan_transition(too_fast, loop, LIMITS)


def test_switch_candidates_are_the_earliest_time_then_later_boundaries(plans):
    old, new = plans
    start = State.from_sample(old.trajectory.sample(5.0))
    prefixed = plan_transition(start, new.trajectory, LIMITS).trajectory
    duration = prefixed.transition_duration
    times = switch_candidates(prefixed, 0.5, count=5)
    assert times[0] == 0.5 and times[1] == pytest.approx(duration)
    assert all(b > a for a, b in zip(times, times[1:], strict=False))
    loop_starts = [s.start_time for s in prefixed.loop.segments]
    for t in times[2:]:
        phase = np.mod(t - duration, prefixed.period)
        assert min(abs(phase - b) for b in loop_starts + [prefixed.period]) < 1e-9
    far = switch_candidates(prefixed, duration + 2.5 * prefixed.period, count=4)
    assert len(far) == 4 and far[0] == duration + 2.5 * prefixed.period


def test_replanning_from_a_transition_flown_near_v_max(plans):
    # Mid-transition the vehicle flies close to v_max while accelerating: no transition can
    # leave from there (the fixed control points exceed v_max), a later boundary is used.
    old, new = plans
    first = PrefixedTrajectory(loop=old.trajectory)
    switch, transition = replan_transition(first, 20.0, new.trajectory, LIMITS)
    assert_continuous(first.sample(switch), transition.trajectory.sample(0.0))
    active = transition.trajectory
    for earliest in np.linspace(0.0, active.transition_duration + 3.0, 12):
        switch, transition = replan_transition(active, earliest, old.trajectory, LIMITS)
        assert switch >= earliest
        assert_continuous(active.sample(switch), transition.trajectory.sample(0.0))
        assert_within(transition.trajectory, transition.duration, LIMITS)
