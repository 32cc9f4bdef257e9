"""Limits: what a trajectory reaches (exact, per piece) against dense sampling; the verdicts."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ftop_core.mavlink.autopilot import ARDUPILOT, PX4
from ftop_core.mavlink.limits import (
    GRAVITY,
    check_limits,
    segment_usage,
    trajectory_usage,
    vehicle_limits_from_parameters,
)
from ftop_core.planning.trajectory import LineSegment, SplineSegment, Trajectory
from ftop_core.planning.transition import PrefixedTrajectory

coordinate = st.floats(-20.0, 20.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(coordinate, coordinate, coordinate), min_size=4, max_size=12),
       st.floats(0.05, 2.0))
def test_spline_maxima_are_exact(points, knot_spacing):
    control = np.array(points)
    duration = (len(points) - 3) * knot_spacing
    segment = SplineSegment(0.0, duration, knot_spacing, control)
    speed, acceleration, jerk = segment_usage(segment)
    t = np.linspace(0.0, duration, 20001)
    dense = [np.linalg.norm(segment.evaluate(t, k)[:, :2], axis=1).max() for k in (1, 2, 3)]
    # exact maxima are never below dense sampling, and dense sampling gets within 1 %
    for exact, sampled in zip((speed, acceleration, jerk), dense, strict=True):
        assert exact >= sampled - 1e-9 * max(1.0, sampled)
        assert exact <= sampled * 1.01 + 1e-6


def test_line_usage_and_vertical_motion_is_not_horizontal():
    line = LineSegment(0.0, 2.0, np.zeros(3), np.array([3.0, 4.0, 9.0]))
    assert segment_usage(line) == (pytest.approx(5.0), 0.0, 0.0)
    loop = Trajectory(2.0, (line,))
    usage = trajectory_usage(PrefixedTrajectory(loop=loop), declared_v_max=6.0)
    assert usage.speed == pytest.approx(5.0) and usage.declared_v_max == 6.0


def test_vehicle_limits_take_the_first_parameter_found_in_si_units():
    released = {"WP_SPD": None, "WPNAV_SPEED": 800.0, "WP_ACC": None, "WPNAV_ACCEL": 250.0,
                "ATC_ANGLE_MAX": None, "ANGLE_MAX": 3000.0, "PSC_JERK_NE": None,
                "PSC_JERK_XY": 5.0}
    limits = vehicle_limits_from_parameters(ARDUPILOT, released)
    assert (limits.v_max, limits.a_max, limits.j_max) == pytest.approx((8.0, 2.5, 5.0))
    assert limits.lean_angle_max == pytest.approx(math.radians(30.0))
    assert limits.lean_acceleration_max == pytest.approx(GRAVITY * math.tan(math.radians(30)))
    assert limits.sources["speed"] == "WPNAV_SPEED"
    px4 = vehicle_limits_from_parameters(PX4, {"MPC_XY_VEL_MAX": 12.0, "MPC_ACC_HOR_MAX": 5.0,
                                                "MPC_TILTMAX_AIR": 45.0, "MPC_JERK_MAX": 8.0})
    assert px4.lean_acceleration_max == pytest.approx(GRAVITY)


def usage_of(speed, side=40.0):
    line = LineSegment(0.0, side / speed, np.zeros(3), np.array([speed, 0.0, 0.0]))
    return trajectory_usage(PrefixedTrajectory(loop=Trajectory(side / speed, (line,))))


ARDUCOPTER = {"WP_SPD": 10.0, "WP_ACC": 2.5, "ATC_ANGLE_MAX": 30.0, "PSC_JERK_NE": 5.0}


def test_within_the_limits_passes_and_beyond_names_the_limit_and_the_excess():
    limits = vehicle_limits_from_parameters(ARDUPILOT, ARDUCOPTER)
    assert check_limits(usage_of(10.0), limits) == []  # at the limit is within it
    (violation,) = check_limits(usage_of(12.5), limits)
    assert violation.quantity == "speed" and violation.excess == pytest.approx(2.5)
    assert "WP_SPD" in violation.describe() and "by 2.500 m/s (25.0 %)" in violation.describe()


def test_lean_angle_bounds_the_acceleration():
    limits = vehicle_limits_from_parameters(
        ARDUPILOT, dict(ARDUCOPTER, WP_ACC=20.0, ATC_ANGLE_MAX=10.0))
    points = np.array([[0, 0, 0], [0, 0, 0], [0, 0, 0], [1, 0, 0], [4, 0, 0], [9, 0, 0]],
                      dtype=float)
    spline = SplineSegment(0.0, 3.0, 1.0, points)
    usage = trajectory_usage(PrefixedTrajectory(loop=Trajectory(3.0, (spline,))))
    quantities = {v.quantity for v in check_limits(usage, limits)}
    assert "lean" in quantities and "acceleration" not in quantities


def test_a_limit_that_could_not_be_read_is_a_violation():
    limits = vehicle_limits_from_parameters(ARDUPILOT, dict(ARDUCOPTER, PSC_JERK_NE=None))
    (violation,) = check_limits(usage_of(5.0), limits)
    assert violation.unknown and violation.quantity == "jerk"
    assert "could not be read" in violation.describe()


@pytest.mark.parametrize("scale", [1e-6, 1e-3, 1e3, 1e6])
def test_spline_maxima_scale_with_the_motion_at_any_size(scale):
    """Exact at any scale: millimetres per second and kilometres per second alike.

    The speed's maximum is inside a piece here (a turn), where only the roots of the cubic find
    it; the check of the roots must not depend on the size of their coefficients.
    """
    control = np.array([[0.0, 0.0, 5.0], [10.0, 0.0, 5.0], [10.0, 10.0, 5.0], [0.0, 10.0, 5.0],
                        [0.0, 0.0, 5.0], [7.0, -3.0, 5.0]])
    reference = SplineSegment(0.0, 3.0 * 0.7, 0.7, control)
    scaled = SplineSegment(0.0, 3.0 * 0.7, 0.7, control * scale)
    t = np.linspace(0.0, 3.0 * 0.7, 40001)
    dense = np.linalg.norm(reference.evaluate(t, 1)[:, :2], axis=1)
    inside = int(np.argmax(dense))
    assert 0 < inside < len(t) - 1  # the maximum is not at an end
    for ours, theirs in zip(segment_usage(scaled), segment_usage(reference), strict=True):
        assert ours == pytest.approx(theirs * scale, rel=1e-9)
    assert segment_usage(reference)[0] >= dense.max() - 1e-9


def test_what_a_segment_never_flies_is_not_counted():
    # no time at all: nothing is flown, whatever its velocity says
    assert segment_usage(LineSegment(1.0, 0.0, np.zeros(3), np.array([3.0, 4.0, 0.0]))) == (
        0.0, 0.0, 0.0)
    # a spline cut short after its first knot interval: the second interval (a hard turn, a
    # larger jerk) is never flown and is not counted
    control = np.array([[0.0, 0.0, 5.0], [1.0, 0.0, 5.0], [2.0, 0.0, 5.0], [3.0, 0.0, 5.0],
                        [0.0, 9.0, 5.0]])
    whole = SplineSegment(0.0, 1.4, 0.7, control)
    cut = SplineSegment(0.0, 0.7, 0.7, control)
    t = np.linspace(0.0, 0.7 - 1e-9, 20001)  # the first interval (0.7 starts the second)
    dense = [np.linalg.norm(cut.evaluate(t, k)[:, :2], axis=1).max() for k in (1, 2, 3)]
    for exact, sampled in zip(segment_usage(cut), dense, strict=True):
        assert exact == pytest.approx(sampled, rel=1e-6, abs=1e-9)
    assert segment_usage(whole)[2] > 2.0 * segment_usage(cut)[2]


def test_a_segment_too_large_for_floating_point_is_infinitely_fast_never_an_error():
    # finite control points whose products overflow: the usage is inf (so refused), no raise
    huge = 1e160
    control = np.array([[0.0, 0.0, 5.0], [huge, 0.0, 5.0], [huge, huge, 5.0], [0.0, huge, 5.0],
                        [0.0, 0.0, 5.0]])
    with np.errstate(all="ignore"):
        usage = segment_usage(SplineSegment(0.0, 1.4, 0.7, control))
    assert usage == (math.inf, math.inf, math.inf)
