"""The limit checks at their boundaries, for every limit of both autopilots.

A trajectory exactly at an autopilot's limit (and up to the relative TOLERANCE above it) may
fly; one just above is refused, naming the quantity, the parameter and the excess. Each
quantity alone, from the autopilots' own parameters in their own units (ArduCopter 4.8-dev
and the released 4.x names, PX4 v1.16), so that a check that accepted 5 % (or 2e-6) too much,
a unit scale off, or a limit taken from the wrong parameter fails here. (Kept apart from
test_mavlink_limits.py: the limits module is being reshaped; these pin its verdicts.)
"""

from __future__ import annotations

import math

import pytest

from ftop_core.mavlink.autopilot import ARDUPILOT, PX4
from ftop_core.mavlink.limits import (
    GRAVITY,
    TOLERANCE,
    LimitViolation,
    TrajectoryUsage,
    check_limits,
    vehicle_limits_from_parameters,
)

# Every limit far above what the usage below reaches, except the one under test.
ARDUPILOT_NEW = {"WP_SPD": 10.0, "WP_ACC": 2.5, "ATC_ANGLE_MAX": 30.0, "PSC_JERK_NE": 5.0}
ARDUPILOT_RELEASED = {"WPNAV_SPEED": 1000.0, "WPNAV_ACCEL": 250.0, "ANGLE_MAX": 3000.0,
                      "PSC_JERK_XY": 5.0}
PX4_PARAMETERS = {"MPC_XY_VEL_MAX": 12.0, "MPC_ACC_HOR_MAX": 5.0, "MPC_TILTMAX_AIR": 45.0,
                  "MPC_JERK_MAX": 8.0}

CASES = [
    # autopilot, parameters, quantity, parameter, limit in SI
    (ARDUPILOT, ARDUPILOT_NEW, "speed", "WP_SPD", 10.0),
    (ARDUPILOT, ARDUPILOT_NEW, "acceleration", "WP_ACC", 2.5),
    (ARDUPILOT, ARDUPILOT_NEW, "lean", "ATC_ANGLE_MAX", GRAVITY * math.tan(math.radians(30.0))),
    (ARDUPILOT, ARDUPILOT_NEW, "jerk", "PSC_JERK_NE", 5.0),
    (ARDUPILOT, ARDUPILOT_RELEASED, "speed", "WPNAV_SPEED", 10.0),
    (ARDUPILOT, ARDUPILOT_RELEASED, "acceleration", "WPNAV_ACCEL", 2.5),
    (ARDUPILOT, ARDUPILOT_RELEASED, "lean", "ANGLE_MAX", GRAVITY * math.tan(math.radians(30.0))),
    (ARDUPILOT, ARDUPILOT_RELEASED, "jerk", "PSC_JERK_XY", 5.0),
    (PX4, PX4_PARAMETERS, "speed", "MPC_XY_VEL_MAX", 12.0),
    (PX4, PX4_PARAMETERS, "acceleration", "MPC_ACC_HOR_MAX", 5.0),
    (PX4, PX4_PARAMETERS, "lean", "MPC_TILTMAX_AIR", GRAVITY),
    (PX4, PX4_PARAMETERS, "jerk", "MPC_JERK_MAX", 8.0),
]
IDS = [f"{a.name}-{p}" for a, _, _, p, _ in CASES]


def limits_for(autopilot, parameters, quantity):
    """Limits where only ``quantity`` can bind: the lean angle or the acceleration raised."""
    values = dict(parameters)
    if quantity == "acceleration":  # lean allows g tan(60 deg) = 17 m/s^2, far above
        for name in ("ATC_ANGLE_MAX", "MPC_TILTMAX_AIR"):
            if name in values:
                values[name] = 60.0
        if "ANGLE_MAX" in values:
            values["ANGLE_MAX"] = 6000.0
    if quantity == "lean":  # acceleration limits of 50 m/s^2
        for name, value in (("WP_ACC", 50.0), ("WPNAV_ACCEL", 5000.0),
                            ("MPC_ACC_HOR_MAX", 50.0)):
            if name in values:
                values[name] = value
    return vehicle_limits_from_parameters(autopilot, values)


def usage_at(quantity, value):
    """A usage that reaches ``value`` in ``quantity`` and little of the others."""
    speed, acceleration, jerk = 1.0, 0.5, 0.5
    if quantity == "speed":
        speed = value
    elif quantity in ("acceleration", "lean"):
        acceleration = value
    else:
        jerk = value
    return TrajectoryUsage(speed, acceleration, jerk)


@pytest.mark.parametrize("autopilot, parameters, quantity, parameter, limit", CASES, ids=IDS)
def test_the_limit_is_read_in_si_units_from_its_parameter(autopilot, parameters, quantity,
                                                          parameter, limit):
    limits = limits_for(autopilot, parameters, quantity)
    value = {"speed": limits.v_max, "acceleration": limits.a_max,
             "lean": limits.lean_acceleration_max, "jerk": limits.j_max}[quantity]
    assert value == pytest.approx(limit, rel=1e-12)
    source = {"lean": "lean_angle"}.get(quantity, quantity)
    assert limits.sources[source] == parameter
    assert limits.autopilot == autopilot.name


@pytest.mark.parametrize("autopilot, parameters, quantity, parameter, limit", CASES, ids=IDS)
def test_at_the_limit_flies_and_just_above_is_refused(autopilot, parameters, quantity,
                                                      parameter, limit):
    limits = limits_for(autopilot, parameters, quantity)
    exact = {"speed": limits.v_max, "acceleration": limits.a_max,
             "lean": limits.lean_acceleration_max, "jerk": limits.j_max}[quantity]
    assert check_limits(usage_at(quantity, exact), limits) == []
    # the planner meets its limits to ~1e-9: within TOLERANCE above, still flown
    assert check_limits(usage_at(quantity, exact * (1.0 + 0.5 * TOLERANCE)), limits) == []
    assert check_limits(usage_at(quantity, exact * (1.0 + TOLERANCE)), limits) == []
    above = exact * (1.0 + 2.0 * TOLERANCE)
    (violation,) = check_limits(usage_at(quantity, above), limits)
    assert violation == LimitViolation(quantity, above, exact, parameter)
    assert violation.excess == pytest.approx(2.0 * TOLERANCE * exact, rel=1e-6)
    # 4 % above (the example: a check accepting 5 % too much)
    (violation,) = check_limits(usage_at(quantity, exact * 1.04), limits)
    assert violation.quantity == quantity and not violation.unknown


def test_the_tolerance_is_one_part_per_million():
    # a planner's hull constraints hold to ~1e-9; anything looser lets real excesses through
    assert TOLERANCE == 1e-6


@pytest.mark.parametrize("autopilot, parameters",
                         [(ARDUPILOT, ARDUPILOT_NEW), (PX4, PX4_PARAMETERS)])
def test_acceleration_above_both_the_acceleration_and_the_lean_limit_names_both(autopilot,
                                                                                parameters):
    limits = vehicle_limits_from_parameters(autopilot, parameters)
    high = 2.0 * max(limits.a_max, limits.lean_acceleration_max)
    quantities = [v.quantity for v in check_limits(usage_at("acceleration", high), limits)]
    assert quantities == ["acceleration", "lean"]


@pytest.mark.parametrize("autopilot, parameters",
                         [(ARDUPILOT, ARDUPILOT_NEW), (PX4, PX4_PARAMETERS)])
def test_every_quantity_above_is_reported_in_order(autopilot, parameters):
    limits = vehicle_limits_from_parameters(autopilot, parameters)
    usage = TrajectoryUsage(limits.v_max * 1.1, 100.0, limits.j_max * 1.1)
    assert [v.quantity for v in check_limits(usage, limits)] == [
        "speed", "acceleration", "lean", "jerk"]


@pytest.mark.parametrize("missing, quantity, names", [
    ("speed", "speed", "WP_SPD/WPNAV_SPEED"),
    ("acceleration", "acceleration", "WP_ACC/WPNAV_ACCEL"),
    ("lean_angle", "lean", "ATC_ANGLE_MAX/ANGLE_MAX"),
    ("jerk", "jerk", "PSC_JERK_NE/PSC_JERK_XY"),
])
def test_an_unread_ardupilot_limit_is_a_violation_naming_every_parameter_tried(missing, quantity,
                                                                              names):
    values = dict(ARDUPILOT_NEW)
    for parameter in ARDUPILOT.limit_parameters:
        if parameter.quantity == missing:
            values[parameter.name] = None
    limits = vehicle_limits_from_parameters(ARDUPILOT, values)
    violations = check_limits(usage_at("speed", 1.0), limits)
    assert violations == [LimitViolation(quantity, violations[0].trajectory_value, 0.0, names,
                                         unknown=True)]


@pytest.mark.parametrize("raw", [0.0, -1.0, math.nan, math.inf, -math.inf, None])
def test_a_limit_of_zero_negative_or_not_finite_counts_as_not_read(raw):
    limits = vehicle_limits_from_parameters(PX4, dict(PX4_PARAMETERS, MPC_XY_VEL_MAX=raw))
    assert limits.v_max is None
    (violation,) = check_limits(usage_at("speed", 1.0), limits)
    assert violation.unknown and violation.parameter == "MPC_XY_VEL_MAX"
    assert ("MPC_XY_VEL_MAX" in limits.parameters) == (raw is not None)


def test_the_first_parameter_read_wins_and_a_bad_first_one_falls_through():
    both = dict(ARDUPILOT_NEW, WPNAV_SPEED=500.0)
    assert vehicle_limits_from_parameters(ARDUPILOT, both).v_max == 10.0
    first_bad = dict(both, WP_SPD=0.0)
    limits = vehicle_limits_from_parameters(ARDUPILOT, first_bad)
    assert limits.v_max == pytest.approx(5.0, rel=1e-12)
    assert limits.sources["speed"] == "WPNAV_SPEED"
    assert limits.parameters["WP_SPD"] == 0.0 and limits.parameters["WPNAV_SPEED"] == 500.0


def test_the_lean_limit_is_g_tan_angle_and_unknown_without_the_angle():
    limits = vehicle_limits_from_parameters(PX4, dict(PX4_PARAMETERS, MPC_TILTMAX_AIR=20.0))
    assert limits.lean_angle_max == pytest.approx(math.radians(20.0), rel=1e-15)
    assert limits.lean_acceleration_max == pytest.approx(9.80665 * math.tan(math.radians(20)),
                                                         rel=1e-15)
    unknown = vehicle_limits_from_parameters(PX4, dict(PX4_PARAMETERS, MPC_TILTMAX_AIR=None))
    assert unknown.lean_acceleration_max is None
    assert GRAVITY == 9.80665


@pytest.mark.parametrize("quantity, unit, what", [
    ("speed", "m/s", "speed"), ("acceleration", "m/s^2", "acceleration"),
    ("lean", "m/s^2", "g tan(lean angle)"), ("jerk", "m/s^3", "jerk"),
])
def test_the_refusal_says_which_limit_by_how_much(quantity, unit, what):
    violation = LimitViolation(quantity, 12.5, 10.0, "P")
    assert violation.describe() == (
        f"{what} 12.500 {unit} exceeds the autopilot's 10.000 {unit} (P) by 2.500 {unit} "
        "(25.0 %)")
    unknown = LimitViolation(quantity, 3.25, 0.0, "A/B", unknown=True)
    assert unknown.describe() == (
        f"{quantity}: the autopilot's limit (A/B) could not be read; the trajectory reaches "
        f"3.250 {unit}")


def test_small_positive_limits_are_read_and_the_declared_limits_are_kept():
    limits = vehicle_limits_from_parameters(PX4, dict(PX4_PARAMETERS, MPC_XY_VEL_MAX=1.0,
                                                      MPC_JERK_MAX=0.5))
    assert (limits.v_max, limits.j_max) == (1.0, 0.5)
    (violation,) = check_limits(TrajectoryUsage(1.0 + 2e-6, 0.1, 0.1), limits)
    assert violation.quantity == "speed" and violation.vehicle_limit == 1.0
    from ftop_core.mavlink.limits import trajectory_usage
    from ftop_core.planning.trajectory import LineSegment, Trajectory
    from ftop_core.planning.transition import PrefixedTrajectory

    line = LineSegment(0.0, 2.0, [0.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    usage = trajectory_usage(PrefixedTrajectory(loop=Trajectory(2.0, (line,))),
                             declared_v_max=6.0, declared_a_max=2.0, declared_j_max=3.0)
    assert (usage.declared_v_max, usage.declared_a_max, usage.declared_j_max) == (6.0, 2.0, 3.0)


def test_a_cap_describes_its_parameter_and_value_or_that_it_is_unknown():
    from ftop_core.planning.vehicle_limits import LimitCap

    assert LimitCap("speed", 10.0, "WP_SPD", "v_max").describe() == "WP_SPD 10 m/s"
    assert LimitCap("acceleration", 2.5, "WP_ACC", "a_max").describe() == "WP_ACC 2.5 m/s^2"
    assert (LimitCap("lean", 5.66234, "ATC_ANGLE_MAX", "a_max").describe()
            == "g tan(ATC_ANGLE_MAX) 5.662 m/s^2")
    assert LimitCap("jerk", 8.0, "MPC_JERK_MAX", "j_max").describe() == "MPC_JERK_MAX 8 m/s^3"
    assert LimitCap("speed", None, "WP_SPD", "v_max").describe() == "WP_SPD unknown"
