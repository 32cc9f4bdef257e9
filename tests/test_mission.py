"""The mission report: a flight that follows its plans exactly meets them; each defect is seen.

The record is built here from real plans (``plan()``), a real replan transition, poses sampled
from the trajectories, and variances/means from a scalar Kalman filter written in this test.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ftop_core.evaluation.mission import (
    FlownPlan,
    MissionRecord,
    PoiDisc,
    format_report,
    mission_report,
)
from ftop_core.evaluation.mission_plot import plot_mission
from ftop_core.evaluation.scenario import paper_scenario
from ftop_core.planning.plan import PlanOptions, plan
from ftop_core.planning.problem import Vehicle
from ftop_core.planning.region import Limits
from ftop_core.planning.transition import PrefixedTrajectory, replan_transition

VEHICLE = Vehicle(v_max=6.0, a_max=3.0, altitude=10.0)
POSE_RATE = 20.0


def discs(problem):
    return tuple(PoiDisc(p.id, (p.position[0], p.position[1]), p.radius) for p in problem.pois)


@pytest.fixture(scope="module")
def flight():
    first = paper_scenario(4, seed=2, size=70.0, radius=6.0, vehicle=VEHICLE,
                           measurement_noise=2.0)
    second = paper_scenario(4, seed=5, size=70.0, radius=6.0, vehicle=VEHICLE,
                            measurement_noise=2.0)
    # a changed POI set: p0 and p1 survive (elsewhere), p2 and p3 leave, q2 and q3 join
    second = dataclasses.replace(second, pois=tuple(
        dataclasses.replace(poi, id=poi.id if k < 2 else f"q{k}")
        for k, poi in enumerate(second.pois)))
    plan_a = plan(first, PlanOptions(workers=1))
    plan_b = plan(second, PlanOptions(workers=1))
    active = PrefixedTrajectory(loop=plan_a.trajectory)
    start_a = 3.0
    loops_a = 1.6
    switch, transition = replan_transition(
        active, loops_a * plan_a.loop_time, plan_b.trajectory,
        Limits(VEHICLE.v_max, VEHICLE.a_max, None),
    )
    start_b = start_a + switch
    end = start_b + transition.duration + 2.2 * plan_b.loop_time
    plans = [
        FlownPlan(1, start_a, active, discs(first),
                  dict(zip(plan_a.poi_ids, plan_a.peak_variance, strict=True)), VEHICLE.v_max),
        FlownPlan(2, start_b, transition.trajectory, discs(second),
                  dict(zip(plan_b.poi_ids, plan_b.peak_variance, strict=True)), VEHICLE.v_max),
    ]
    return first, second, plans, end


def exact_record(first, second, plans, end, *, rng_seed=7, pose_offset=0.0, jump=0.0,
                 skip=None):
    times = np.arange(plans[0].start, end, 1.0 / POSE_RATE)
    positions = np.empty((times.size, 3))
    for k, t in enumerate(times):
        current = plans[0] if t < plans[1].start else plans[1]
        positions[k] = current.trajectory.sample(t - current.start).position[0]
    setpoints = positions.copy()
    if jump:
        setpoints[times >= plans[1].start, 0] += jump
    flown = positions.copy()
    flown[:, 1] += pose_offset
    if skip is not None:  # fly around one region: teleport away while inside it
        centre, radius = skip
        inside = np.hypot(flown[:, 0] - centre[0], flown[:, 1] - centre[1]) <= radius + 0.5
        flown[inside, :2] = np.array(centre) + 3 * radius
    # the filter of the test: scalar, per POI, observed from the flown position at the instant
    rate = 1.0
    instants = np.arange(math.ceil(plans[0].start), end, 1.0 / rate)
    where = np.column_stack([np.interp(instants, times, flown[:, a]) for a in range(3)])
    pois = {p.id: p for p in (*first.pois, *second.pois)}
    rng = np.random.default_rng(rng_seed)
    prior = {i: np.full(instants.size, np.nan) for i in pois}
    post = {i: np.full(instants.size, np.nan) for i in pois}
    mean = {i: np.full(instants.size, np.nan) for i in pois}
    truth = {i: np.full(instants.size, np.nan) for i in pois}
    state = {}
    for k, t in enumerate(instants):
        current = first if t < plans[1].start else second
        for poi in current.pois:
            w, v = poi.process_noise, poi.measurement_noise
            x, m, p = state.get(poi.id, (0.0, 0.0, 100.0 * w))
            x += rng.normal(0.0, math.sqrt(w / rate))
            p += w / rate
            prior[poi.id][k] = p
            if math.hypot(where[k, 0] - poi.position[0], where[k, 1] - poi.position[1]) \
                    <= poi.radius:
                z = x + rng.normal(0.0, math.sqrt(v))
                gain = p / (p + v)
                m, p = m + gain * (z - m), (1 - gain) * p
            post[poi.id][k], mean[poi.id][k], truth[poi.id][k] = p, m, x
            state[poi.id] = (x, m, p)
    return MissionRecord(
        plans=plans, pose_time=times, pose_position=flown, setpoint_time=times,
        setpoint_position=setpoints, tracking=[(plans[0].loop_start, end)],
        sample_time=instants, variance=post, prior_variance=prior, mean=mean, truth=truth,
        end=end,
    )


def test_an_exact_flight_meets_both_plans(flight, tmp_path):
    record = exact_record(*flight)
    report = mission_report(record)
    assert report.met_plan, report.failures
    ids = [loop.trajectory_id for loop in report.loops]
    assert ids.count(1) == 1 and ids.count(2) == 2
    assert all(loop.coverage == 1.0 for loop in report.loops)
    # perfect tracking: the flown peaks are those of the plan's own pattern, transient included
    expected = exact_record(*flight, rng_seed=11)
    for number, plan_in_force in enumerate(flight[2]):
        end = flight[2][1].start if number == 0 else flight[3]
        window = (expected.sample_time >= plan_in_force.loop_start) & (expected.sample_time < end)
        for poi in plan_in_force.pois:
            updated = expected.variance[poi.id] < expected.prior_variance[poi.id]
            hits = np.flatnonzero(window & updated)
            assert report.flown_peak[plan_in_force.trajectory_id][poi.id] == pytest.approx(
                float(expected.prior_variance[poi.id][hits[0] + 1:][window[hits[0] + 1:]].max()))
    assert 1.0 - 1e-9 <= report.worst_ratio <= 1.05
    assert report.tracking_rms < 1e-6
    assert report.switches[0].smooth
    assert report.nees is not None and report.nees.passed
    # every POI contributes, also those that left or joined with the replan
    assert report.nees.terms > 0.9 * sum(np.isfinite(v).sum() for v in record.truth.values()) - 40
    text = format_report(report, record)
    assert "met its plan" in text and "switch 1 -> 2" in text
    picture = tmp_path / "mission.png"
    plot_mission(record, report, picture)
    assert picture.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_setpoint_jump_at_the_switch_fails(flight):
    report = mission_report(exact_record(*flight, jump=4.0))
    assert not report.switches[0].smooth
    assert any("setpoint jump" in f for f in report.failures)


def test_an_offset_flight_fails_on_tracking(flight):
    report = mission_report(exact_record(*flight, pose_offset=2.0))
    assert report.tracking_rms == pytest.approx(2.0, abs=1e-6)
    assert any("tracking RMS" in f for f in report.failures)


def test_a_region_skipped_is_missed_and_its_variance_exceeds_the_bound(flight):
    first, second, plans, end = flight
    target = second.pois[1]
    report = mission_report(exact_record(*flight, skip=(target.position[:2], target.radius)))
    assert any(target.id in loop.missed for loop in report.loops if loop.trajectory_id == 2)
    assert not report.met_plan


def test_a_filter_with_the_wrong_noise_fails_nees(flight):
    record = exact_record(*flight)
    shrunk = {i: v * 0.3 for i, v in record.variance.items()}
    report = mission_report(MissionRecord(**{**record.__dict__, "variance": shrunk}))
    assert report.nees is not None and not report.nees.passed
    assert any("NEES" in f for f in report.failures)
