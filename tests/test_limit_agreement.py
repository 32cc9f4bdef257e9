"""The planner and the tracker agree on the vehicle's limits: a plan within them is never refused.

planner_node plans with :func:`ftop_ros.planner_settings.resolve_limits` (its limits capped by
the vehicle's, :func:`ftop_core.planning.vehicle_limits.cap_limits`) and replans with
:func:`ftop_core.planning.transition.replan_within` (a transition from the flown trajectory,
wider only up to the vehicle's caps); tracker_node judges what a received trajectory really
reaches (:func:`trajectory_usage`, exact per polynomial piece) with :func:`check_limits`. This
property test plans and replans random problems within random limit sets, the way the node does,
and runs the tracker's check on every trajectory the node would publish (transition included).
Real plans and real SOCPs (clarabel); nothing is mocked.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from ftop_core.errors import PlanningError
from ftop_core.planning.plan import PlanOptions, plan
from ftop_core.planning.problem import Poi, Problem
from ftop_core.planning.region import Limits
from ftop_core.planning.transition import PrefixedTrajectory, TransitionError, replan_within
from ftop_core.planning.vehicle_limits import (
    VehicleLimitValues,
    cap_limits,
    check_limits,
    trajectory_usage,
)
from ftop_ros.planner_settings import PARAMETERS, resolve_limits, settings_from_parameters

OPTIONS = PlanOptions(workers=1)


def node_settings(**values):
    """planner_node's settings with some parameters set (as `-p NAME:=VALUE` would)."""
    chosen = {name: spec.default for name, spec in PARAMETERS.items()}
    chosen.update(values)
    return settings_from_parameters(chosen), frozenset(values)


@st.composite
def vehicles(draw, autopilot: str = "ardupilot") -> VehicleLimitValues:
    """Every limit known (an unknown one is refused by design: nothing can be planned in it)."""
    return VehicleLimitValues(
        autopilot=autopilot,
        v_max=draw(st.floats(3.0, 15.0)),
        a_max=draw(st.floats(1.5, 8.0)),
        lean_angle_max=math.radians(draw(st.floats(15.0, 45.0))),
        j_max=draw(st.floats(2.0, 30.0)),
    )


@st.composite
def layouts(draw) -> list[tuple[float, float, float]]:
    """3-5 discs in a 60 m square, radius 3-8 m, apart (x, y, radius)."""
    count = draw(st.integers(3, 5))
    discs: list[tuple[float, float, float]] = []
    for _ in range(count):
        radius = draw(st.floats(3.0, 8.0))
        x, y = draw(st.floats(-30.0, 30.0)), draw(st.floats(-30.0, 30.0))
        if all(math.hypot(x - a, y - b) > radius + r + 1.0 for a, b, r in discs):
            discs.append((x, y, radius))
    return discs if len(discs) >= 2 else [(-20.0, 0.0, 5.0), (20.0, 0.0, 5.0)]


def problem_of(discs, resolved) -> Problem:
    pois = tuple(Poi(f"p{i}", np.array([x, y, 10.0]), radius, 0.2 + 0.1 * i, 40.0)
                 for i, (x, y, radius) in enumerate(discs))
    return Problem(pois, resolved.vehicle, resolved.sampling_rate)


def planning_limits(resolved) -> Limits:
    vehicle = resolved.vehicle
    return Limits(vehicle.v_max, vehicle.a_max, vehicle.j_max)


def ceiling_of(vehicle: VehicleLimitValues) -> Limits:
    capped = cap_limits(math.inf, math.inf, None, vehicle)
    return Limits(capped.v_max, capped.a_max, capped.j_max)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(vehicle=vehicles(), lowered=st.one_of(st.none(), st.floats(0.3, 1.0), vehicles("px4")),
       own=st.tuples(st.floats(4.0, 20.0), st.floats(2.0, 20.0),
                     st.one_of(st.just(0.0), st.floats(3.0, 50.0))),
       first=layouts(), second=layouts(), switch_fraction=st.floats(0.0, 1.0))
@example(  # a POI at y = 1.6e-150 m: pieces whose exact maxima once overflowed np.roots
    vehicle=VehicleLimitValues("ardupilot", 3.0, 2.0, math.radians(15.0), 2.0), lowered=None,
    own=(4.0, 2.0, 0.0), first=[(-20.0, 0.0, 5.0), (20.0, 0.0, 5.0)],
    second=[(-15.0, 0.0, 4.0), (0.0, 1.5738597381729462e-150, 3.0)], switch_fraction=0.0,
)
def test_a_plan_within_the_vehicles_limits_is_never_refused_by_the_tracker(
    vehicle, lowered, own, first, second, switch_fraction
):
    v_max, a_max, j_max = own
    chosen, explicit = node_settings(v_max=v_max, a_max=a_max, j_max=j_max, altitude=10.0)
    resolved = resolve_limits(chosen, explicit, None, vehicle)
    # the planner's limits never exceed the vehicle's, nor its own
    assert resolved.vehicle.v_max <= min(v_max, vehicle.v_max)
    assert resolved.vehicle.a_max <= min(a_max, vehicle.a_max, vehicle.lean_acceleration_max)
    try:
        loop = plan(problem_of(first, resolved), OPTIONS).trajectory
    except PlanningError:
        return  # infeasible within these limits: nothing is published, nothing refused
    published = PrefixedTrajectory(loop=loop)
    assert check_limits(trajectory_usage(published), vehicle) == []

    # a replan: other POIs, maybe other vehicle limits (a new session reading other parameters:
    # every limit scaled by a factor below 1, as in the deadlock, or another set)
    if isinstance(lowered, float):
        now_flying = VehicleLimitValues(
            "ardupilot", vehicle.v_max * lowered, vehicle.a_max * lowered,
            math.atan(math.tan(vehicle.lean_angle_max) * lowered), vehicle.j_max * lowered)
    else:
        now_flying = lowered if lowered is not None else vehicle
    replanned = resolve_limits(chosen, explicit, None, now_flying)
    try:
        new_loop = plan(problem_of(second, replanned), OPTIONS).trajectory
    except PlanningError:
        return
    earliest = switch_fraction * loop.period
    try:
        _, transition = replan_within(
            published, earliest, new_loop, planning_limits(replanned),
            active_limits=planning_limits(resolved), ceiling=ceiling_of(now_flying),
        )
        candidate = transition.trajectory
    except TransitionError:
        candidate = PrefixedTrajectory(loop=new_loop)  # the node publishes it without one
    usage = trajectory_usage(candidate)
    assert check_limits(usage, now_flying) == [], (usage, now_flying)


def test_the_tracker_refuses_just_above_a_cap_and_accepts_at_it():
    vehicle = VehicleLimitValues("ardupilot", 10.0, 2.5, math.radians(30.0), 5.0,
                                 sources={"speed": "WP_SPD"})
    capped = cap_limits(16.0, 17.3, None, vehicle)
    assert (capped.v_max, capped.a_max, capped.j_max) == (10.0, 2.5, 5.0)
    assert set(capped.binding) == {"v_max", "a_max", "j_max"}
    from ftop_core.planning.vehicle_limits import TOLERANCE, TrajectoryUsage

    at = TrajectoryUsage(10.0, 2.5, 5.0)
    assert check_limits(at, vehicle) == []
    for quantity, index in (("speed", 0), ("acceleration", 1), ("jerk", 2)):
        values = [10.0, 2.5, 5.0]
        values[index] *= 1.0 + 2.0 * TOLERANCE
        (violation,) = check_limits(TrajectoryUsage(*values), vehicle)
        assert violation.quantity == quantity
