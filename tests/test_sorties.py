"""Sorties: the mission cycle of a vehicle with a battery, and its exact bound.

The cycle bound is checked against a brute-force Kalman filter over the flown schedule (the
cycle trajectory sampled at many sampling phases, the filter run to its periodic steady state,
nothing observed during the turnaround); the choice of where to leave and rejoin the loop
against an exhaustive search that evaluates every pair of loop boundaries with that brute-force
filter. Real plans, real SOCPs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ftop_core.planning.observability import region_intervals
from ftop_core.planning.plan import PlanOptions, plan
from ftop_core.planning.planfile import plan_from_dict, plan_to_dict
from ftop_core.planning.problem import (
    Endurance,
    Poi,
    Problem,
    ProblemError,
    Vehicle,
    problem_from_dict,
    problem_to_dict,
)
from ftop_core.planning.region import Limits
from ftop_core.planning.sorties import (
    InfeasibleSortie,
    SortiePlan,
    cycle_bound,
    cycle_intervals,
)
from ftop_core.planning.transition import State, transfer_spline

VEHICLE = Vehicle(v_max=10.0, a_max=2.5, altitude=20.0, j_max=5.0)
LIMITS = Limits(10.0, 2.5, 5.0)
DISCS = [(0.0, 0.0, 0.5), (35.0, -10.0, 0.3), (50.0, 20.0, 0.8)]


def problem(endurance: Endurance | None, discs=DISCS, rate: float = 1.0) -> Problem:
    pois = tuple(Poi(f"p{i}", (x, y, 20.0), 6.0, w, 40.0) for i, (x, y, w) in enumerate(discs))
    return Problem(pois, VEHICLE, rate, endurance)


def brute_force_peak(problem: Problem, sorties: SortiePlan, loop, phases: int = 97) -> np.ndarray:
    """Per POI, the largest prior variance of the periodic steady state over sampling phases."""
    cycle = sorties.cycle_trajectory(loop)
    rate = problem.sampling_rate
    samples = int(round(cycle.period * rate))
    centres, radii = problem.centres_xy, problem.radii
    w, v = problem.process_noise, problem.measurement_noise
    offsets = (np.arange(phases) + 0.5) / (phases * rate)  # sampling phases in [0, 1/f_s)
    t = offsets[:, None] + np.arange(samples)[None, :] / rate  # (phases, samples)
    xy = cycle.position(t.ravel())[:, :2].reshape(phases, samples, 2)
    inside = np.linalg.norm(xy[:, :, None, :] - centres[None, None, :, :], axis=3) <= radii
    inside &= (t < sorties.turnaround_start)[:, :, None]  # the sensor is off on the ground
    variance = np.full((phases, len(problem.pois)), 1e3)
    for _ in range(60):  # many cycles: the periodic steady state
        peak = np.zeros_like(variance)
        for m in range(samples):
            variance = variance + w / rate
            peak = np.maximum(peak, variance)
            variance = np.where(inside[:, m], variance * v / (variance + v), variance)
    return peak.max(axis=0)


@pytest.fixture(scope="module")
def planned():
    endurance = Endurance(endurance_s=300.0, reserve=0.2, base=(-20.0, -20.0, 0.0),
                          turnaround_s=60.0)
    result = plan(problem(endurance), PlanOptions(workers=1))
    return problem(endurance), result


def test_the_cycle_bound_is_exact_against_a_brute_force_filter(planned):
    prob, result = planned
    sorties = result.sorties
    assert sorties is not None and sorties.passes >= 1
    assert sorties.sortie_time <= sorties.usable + 1e-9
    assert sorties.turnaround >= prob.endurance.turnaround_s - 1e-9
    assert sorties.cycle_period * prob.sampling_rate == pytest.approx(
        round(sorties.cycle_period * prob.sampling_rate), abs=1e-9)
    brute = brute_force_peak(prob, sorties, result.trajectory)
    # the bound is the supremum over phases: never below a sampled phase, and attained closely
    assert np.all(brute <= sorties.peak_variance * (1 + 1e-9))
    assert brute == pytest.approx(sorties.peak_variance, rel=0.02)
    # the gaps cost something, never less than the continuous loop
    assert sorties.max_variance > result.max_variance
    assert sorties.continuous_max_variance == result.max_variance


def test_the_cycle_is_feasible_and_continuous(planned):
    prob, result = planned
    sorties = result.sorties
    cycle = sorties.cycle_trajectory(result.trajectory)
    t = np.linspace(0.0, cycle.period, 20001)
    sample = cycle.sample(t)
    speed = np.linalg.norm(sample.velocity[:, :2], axis=1)
    acceleration = np.linalg.norm(sample.acceleration[:, :2], axis=1)
    assert speed.max() <= LIMITS.v_max * (1 + 1e-6)
    assert acceleration.max() <= LIMITS.a_max * (1 + 1e-6)
    # continuous in position and velocity at every junction, also across the period
    for segment in cycle.segments[1:]:
        before = cycle.sample(np.array([segment.start_time - 1e-7]))
        after = cycle.sample(np.array([segment.start_time + 1e-7]))
        assert np.linalg.norm(after.position - before.position) < 1e-4
        assert np.linalg.norm(after.velocity - before.velocity) < 1e-3
    # at rest above the base where the sortie starts and ends
    hover = np.array([prob.endurance.base[0], prob.endurance.base[1], VEHICLE.altitude])
    for c in (0.0, sorties.turnaround_start):
        state = cycle.sample(np.array([c]))
        assert np.allclose(state.position[0], hover, atol=1e-6)
        assert np.allclose(state.velocity[0], 0.0, atol=1e-6)
    assert sorties.phase(0.5 * sorties.from_base.duration) == "from_base"
    assert sorties.phase(sorties.turnaround_start + 1.0) == "turnaround"


def test_leave_and_rejoin_are_the_best_pair_of_an_exhaustive_search(planned):
    prob, result = planned
    sorties = result.sorties
    assert sorties.stats["exhaustive"]
    loop = result.trajectory
    intervals = region_intervals(loop, prob.centres_xy, prob.radii)
    boundaries = sorted({round(s.start_time, 12) for s in loop.segments if s.duration > 0})
    rest = State(sorties.hover, np.zeros(3), np.zeros(3))
    usable, period, rate = sorties.usable, loop.period, prob.sampling_rate
    best = math.inf
    for leave in boundaries:
        for rejoin in boundaries:
            to_base = transfer_spline(State.from_sample(loop.sample(leave)), rest, LIMITS)
            from_base = transfer_spline(rest, State.from_sample(loop.sample(rejoin)), LIMITS)
            skip = (rejoin - leave) % period
            flights = to_base.duration + from_base.duration
            passes = math.floor((usable - flights + skip) / period + 1e-12)
            if passes * period - skip < period * (1 - 1e-12):
                continue  # at least one whole loop per sortie
            flight = passes * period - skip
            cycle = math.ceil((flights + flight + prob.endurance.turnaround_s) * rate - 1e-9)
            peaks = cycle_bound(prob, cycle_intervals(
                prob, intervals, rejoin=rejoin, loop_flight=flight, from_base=from_base,
                to_base=to_base, cycle_period=cycle / rate))
            best = min(best, float(peaks.max()))
    assert sorties.max_variance == pytest.approx(best, rel=1e-12)


def test_without_endurance_the_plan_is_todays():
    result = plan(problem(None), PlanOptions(workers=1))
    assert result.sorties is None
    assert "mission" not in plan_to_dict(result)


def test_plan_json_round_trips_the_mission(planned):
    _, result = planned
    data = plan_to_dict(result)
    mission = data["mission"]
    assert [p["phase"] for p in mission["schedule"]] == ["from_base", "loop", "to_base",
                                                          "turnaround"]
    again = plan_from_dict(data).sorties
    assert again.cycle_period == result.sorties.cycle_period
    assert again.max_variance == result.sorties.max_variance
    assert np.array_equal(again.from_base.control_points, result.sorties.from_base.control_points)
    assert plan_to_dict(plan_from_dict(data))["mission"] == mission


def test_a_sortie_that_cannot_hold_one_loop_is_refused_with_the_reason():
    endurance = Endurance(endurance_s=40.0, reserve=0.2, base=(-20.0, -20.0, 0.0),
                          turnaround_s=60.0)
    with pytest.raises(InfeasibleSortie, match="usable 32 s"):
        plan(problem(endurance), PlanOptions(workers=1))


def test_problem_files_take_endurance_and_a_base_and_name_what_is_wrong():
    data = problem_to_dict(problem(Endurance(600.0, 0.25, (1.0, 2.0, 0.0), 90.0)))
    assert data["vehicle"]["endurance_s"] == 600.0 and data["base"]["turnaround_s"] == 90.0
    again = problem_from_dict(data)
    assert again.endurance == Endurance(600.0, 0.25, (1.0, 2.0, 0.0), 90.0)
    no_base = dict(data)
    del no_base["base"]
    with pytest.raises(ProblemError, match="sorties need a base"):
        problem_from_dict(no_base)
    no_endurance = {**data, "vehicle": {k: v for k, v in data["vehicle"].items()
                                        if k not in ("endurance_s", "reserve")}}
    with pytest.raises(ProblemError, match="only used with vehicle.endurance_s"):
        problem_from_dict(no_endurance)
    bad_reserve = {**data, "vehicle": {**data["vehicle"], "reserve": 0.95}}
    with pytest.raises(ProblemError, match="vehicle.reserve: 0.95 is outside"):
        problem_from_dict(bad_reserve)
    bad_key = {**data, "base": {**data["base"], "turnround_s": 3}}
    with pytest.raises(ProblemError, match="turnround_s"):
        problem_from_dict(bad_key)
    default_reserve = {**data, "vehicle": {k: v for k, v in data["vehicle"].items()
                                           if k != "reserve"}}
    assert problem_from_dict(default_reserve).endurance.reserve == 0.2


def test_a_larger_battery_never_plans_a_worse_cycle():
    bounds = []
    for endurance_s in (200.0, 300.0, 500.0, 900.0):
        endurance = Endurance(endurance_s, 0.2, (-20.0, -20.0, 0.0), 60.0)
        result = plan(problem(endurance), PlanOptions(workers=1))
        bounds.append(result.sorties.max_variance)
        assert result.sorties.max_variance >= result.max_variance
    assert all(b <= a * (1 + 1e-9) for a, b in zip(bounds, bounds[1:], strict=False)), bounds


def test_a_simulated_mission_keeps_its_battery_reserve_and_its_cycle_bound():
    from ftop_core.simulation.simulate import shortfalls, simulate_plan

    discs = [(0.0, 0.0, 0.6), (18.0, 4.0, 0.3)]
    endurance = Endurance(endurance_s=90.0, reserve=0.25, base=(-10.0, -6.0, 0.0),
                          turnaround_s=15.0)
    prob = problem(endurance, discs)
    result = plan(prob, PlanOptions(workers=1))
    sorties = result.sorties
    flight = simulate_plan(prob, result, duration=3.2 * sorties.cycle_period, dt=0.004)
    metrics = flight.metrics
    battery = metrics["battery"]
    assert battery["swaps"] == 3 and len(battery["charge_at_base"]) == 3
    # the sortie plans usable = 75 % of the charge; the vehicle lands with at least the reserve
    assert battery["reserve_kept"] and battery["min_charge_at_base"] >= 0.25
    # ... and uses about the planned share (hover power; manoeuvres cost a little more)
    planned_use = sorties.sortie_time / endurance.endurance_s
    assert 1 - battery["min_charge_at_base"] == pytest.approx(planned_use, abs=0.05)
    assert metrics["planned_max_variance"] == sorties.max_variance
    assert metrics["max_variance_last_loop"] <= sorties.max_variance * (1 + 1e-6)
    assert metrics["coverage"] == 1.0 and shortfalls(metrics) == []
    assert metrics["loop_time"] == pytest.approx(sorties.cycle_period, rel=0.01)
