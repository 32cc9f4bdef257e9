"""The timing contract of Trajectory.msg, as the tracker's schedule applies it."""

from __future__ import annotations

import numpy as np
import pytest

from ftop_core.mavlink.schedule import Schedule, ScheduledTrajectory
from ftop_core.planning.trajectory import LineSegment, Trajectory
from ftop_core.planning.transition import PrefixedTrajectory


def loop(offset: float) -> PrefixedTrajectory:
    line = LineSegment(0.0, 10.0, np.array([offset, 0.0, 10.0]), np.array([1.0, 0.0, 0.0]))
    back = LineSegment(10.0, 10.0, np.array([offset + 10.0, 0.0, 10.0]),
                       np.array([-1.0, 0.0, 0.0]))
    return PrefixedTrajectory(loop=Trajectory(20.0, (line, back)))


def entry(trajectory_id, start, offset):
    return ScheduledTrajectory.create(trajectory_id, start, loop(offset))


def test_the_active_trajectory_is_flown_until_the_next_start_then_the_next_exactly_then():
    schedule = Schedule().with_trajectory(entry(1, 100.0, 0.0)).with_trajectory(
        entry(2, 130.0, 50.0))
    assert schedule.active(99.0) is None
    assert schedule.active(129.999).trajectory_id == 1
    assert schedule.active(130.0).trajectory_id == 2
    # tau = t - start; loop time tau mod period
    assert schedule.state(125.0).position[0] == pytest.approx(5.0)  # 25 s: 5 s into the loop
    assert schedule.state(130.0).position[0] == pytest.approx(50.0)


def test_arrival_order_wins_over_ids_for_a_restarted_planner():
    schedule = Schedule().with_trajectory(entry(7, 100.0, 0.0)).with_trajectory(
        entry(1, 120.0, 30.0))
    assert schedule.active(121.0).trajectory_id == 1
    pruned = schedule.pruned(121.0)
    assert [e.trajectory_id for e in pruned.entries] == [1]
    assert schedule.cleared().latest() is None and schedule.cleared().arrivals == 2
