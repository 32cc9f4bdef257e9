"""Fleet planning (issue 19).

The problem's fleet section, the partition optimiser against exhaustive search, the shared
loop's exact bound against a brute-force Kalman filter, and the separation against an
independent dense check.
"""

import itertools
import math
from dataclasses import replace

import numpy as np
import pytest

from ftop_core.errors import PlanFormatError, PlanningError
from ftop_core.evaluation.scenario import paper_scenario
from ftop_core.planning.fleet import (
    FleetOptions,
    fleet_plan_to_dict,
    load_fleet_plan,
    plan_fleet,
    save_fleet_plan,
    shared_loop_bound,
)
from ftop_core.planning.partition import (
    PartitionInput,
    partition_pois,
    planned_bound,
    separation_groups,
)
from ftop_core.planning.plan import PlanOptions, plan
from ftop_core.planning.planfile import load_plan, plan_from_dict
from ftop_core.planning.problem import (
    Fleet,
    FleetVehicle,
    ProblemError,
    default_fleet,
    dump_problem_yaml,
    load_problem,
    problem_from_dict,
    problem_to_dict,
)
from ftop_core.planning.tour import exact_tour

BASE = {
    "sampling": {"rate_hz": 1.0},
    "vehicle": {"v_max": 16.0, "a_max": 17.3, "altitude": 20.0},
    "pois": [
        {"id": "a", "position": [0, 0, 20], "radius": 10, "process_noise": 0.5,
         "measurement_noise": 40},
        {"id": "b", "position": [100, 0, 20], "radius": 10, "process_noise": 0.2,
         "measurement_noise": 40},
        {"id": "c", "position": [100, 100, 20], "radius": 10, "process_noise": 0.9,
         "measurement_noise": 40},
        {"id": "d", "position": [0, 100, 20], "radius": 10, "process_noise": 0.4,
         "measurement_noise": 40},
    ],
}


def with_fleet(fleet):
    return {**BASE, "fleet": fleet}


# ------------------------------------------------------------------ the problem file's fleet


def test_fleet_section_loads_with_defaults_and_round_trips(tmp_path):
    problem = problem_from_dict(with_fleet({"vehicles": [
        {"id": "uav1", "start": [0, 0, 0]},
        {"id": "uav2", "namespace": "/fleet/uav2", "base": [5, 5, 0], "v_max": 12,
         "altitude": 40}]}))
    fleet = problem.fleet
    assert fleet.min_separation_m == 10.0 and fleet.strategy == "auto"
    first, second = fleet.vehicles
    assert first.namespace == "/uav1" and first.home == (0.0, 0.0, 0.0)
    assert second.limits(problem.vehicle).v_max == 12.0
    assert second.limits(problem.vehicle).a_max == 17.3
    assert second.limits(problem.vehicle).altitude == 40.0
    assert problem_from_dict(problem_to_dict(problem)) == problem
    path = tmp_path / "fleet.yaml"
    path.write_text(dump_problem_yaml(problem))
    assert load_problem(path) == problem
    # the bare list form
    listed = problem_from_dict(with_fleet([{"id": "x"}, {"id": "y"}]))
    assert [v.namespace for v in listed.fleet.vehicles] == ["/x", "/y"]


@pytest.mark.parametrize("fleet, fragment", [
    ({"vehicles": [{"id": "u", "speed": 3}]}, "fleet.vehicles[0]: unknown key 'speed'"),
    ({"vehicle": []}, "fleet: unknown key 'vehicle' (did you mean 'vehicles'?)"),
    ({"min_separation_m": 5}, "fleet: missing key 'vehicles'"),
    ({"vehicles": []}, "fleet.vehicles: 0 vehicles is outside the accepted range 1 to 64"),
    ({"vehicles": [{"id": f"u{k}"} for k in range(65)]}, "outside the accepted range 1 to 64"),
    ({"vehicles": [{"id": "u"}, {"id": "u"}]}, "fleet.vehicles[1]: duplicate id 'u'"),
    ({"vehicles": [{"id": "u", "namespace": "/n"}, {"id": "w", "namespace": "n"}]},
     "fleet.vehicles[1]: duplicate namespace 'n'"),
    ({"vehicles": [{"id": "u", "namespace": "/9lives"}]}, "is not a ROS namespace"),
    ({"vehicles": [{"id": "u", "namespace": "a b"}]}, "is not a ROS namespace"),
    ({"vehicles": [{"id": "u", "start": [0, 0, 0], "base": [0, 0, 0]}]},
     "give start or base, not both"),
    ({"vehicles": [{"id": "u", "start": [0, 0]}]}, "fleet.vehicles[0].start: expected [x, y, z]"),
    ({"vehicles": [{"id": "u", "v_max": 500}]},
     "fleet.vehicles[0].v_max: 500 m/s is outside the accepted range 0.1 to 100 m/s"),
    ({"vehicles": [{"id": "u", "a_max": -1}]}, "fleet.vehicles[0].a_max: must be > 0"),
    ({"vehicles": [{"id": "u", "altitude": "high"}]}, "expected a number, got text 'high'"),
    ({"vehicles": [{"id": "u"}], "min_separation_m": -1},
     "fleet.min_separation_m: -1 m is outside the accepted range 0 to 1000 m"),
    ({"vehicles": [{"id": "u"}], "strategy": "swarm"},
     "fleet.strategy: expected one of auto, partition, shared, got 'swarm'"),
    ("uav1", "fleet: expected a mapping, got text 'uav1'"),
])
def test_fleet_section_errors_name_the_field(fleet, fragment):
    with pytest.raises(ProblemError) as error:
        problem_from_dict(with_fleet(fleet))
    assert fragment in str(error.value), str(error.value)


def test_fleet_error_in_a_file_names_its_line(tmp_path):
    path = tmp_path / "bad.yaml"
    text = dump_problem_yaml(problem_from_dict(with_fleet({"vehicles": [
        {"id": "u1"}, {"id": "u2"}]})))
    path.write_text(text.replace("id: u2, namespace: /u2", "id: u2, namespace: /u2, v_max: 0"))
    line = next(n for n, row in enumerate(path.read_text().splitlines(), 1) if "u2" in row)
    with pytest.raises(ProblemError) as error:
        load_problem(path)
    assert str(error.value).startswith(f"{path}:{line}: fleet.vehicles[1].v_max: must be > 0")


def test_fleet_with_endurance_is_refused():
    data = with_fleet({"vehicles": [{"id": "u"}, {"id": "w"}]})
    data = {**data, "vehicle": {**data["vehicle"], "endurance_s": 600},
            "base": {"position": [0, 0, 0], "turnaround_s": 60}}
    with pytest.raises(ProblemError, match="fleet: a fleet with an endurance"):
        problem_from_dict(data)


# ------------------------------------------------------------------ partition vs exhaustive


def exact_judge(data, order, vehicle):
    """planned_bound with the optimal tour (Held-Karp): independent of the search's tours."""
    if order.size >= 4:
        tour, _ = exact_tour(data.centres[order])
        order = order[tour]
    return planned_bound(data, order, vehicle)


def exhaustive(data):
    """The min-max bound over every partition into parts of 2+ POIs (groups kept together)."""
    groups = separation_groups(data)
    best = math.inf
    for labels in itertools.product(range(data.vehicles), repeat=data.count):
        labels = np.array(labels)
        if labels[0] != 0:  # vehicles are alike here: fix the first POI's (symmetry)
            continue
        if np.any(np.bincount(labels, minlength=data.vehicles) < 2):
            continue
        if any(np.unique(labels[groups == g]).size > 1 for g in np.unique(groups)):
            continue
        worst = max(exact_judge(data, np.flatnonzero(labels == k), k)
                    for k in range(data.vehicles))
        best = min(best, worst)
    return best


@pytest.mark.parametrize("seed, count, vehicles, separation", [
    (0, 7, 2, 0.0), (1, 8, 2, 0.0), (2, 8, 2, 30.0), (3, 7, 3, 0.0),
])
def test_partition_matches_exhaustive_search(seed, count, vehicles, separation):
    problem = paper_scenario(count, seed, size=220.0)
    data = PartitionInput(problem.centres_xy, problem.radii, problem.process_noise,
                          problem.measurement_noise, problem.sampling_rate,
                          np.full(vehicles, 16.0), np.full(vehicles, 17.3),
                          min_separation_m=separation)
    optimum = exhaustive(data)
    found = partition_pois(data, judge=exact_judge)
    labels = found.labels
    groups = separation_groups(data)
    assert all(np.unique(labels[groups == g]).size == 1 for g in np.unique(groups))
    assert np.all(np.bincount(labels, minlength=vehicles) >= 2)
    # the reported bounds are the judge's of the parts found
    for k, order in enumerate(found.orders):
        assert found.bounds[k] == pytest.approx(exact_judge(data, np.sort(order), k), rel=1e-9)
    # a local search: it must reach the optimum here (within 2 %: at worst one sample of loop)
    assert found.bounds.max() <= optimum * 1.02, (found.bounds.max(), optimum)
    assert found.bounds.max() >= optimum * (1 - 1e-9)


def test_partition_refuses_too_few_pois():
    problem = paper_scenario(5, 0, size=200.0)
    data = PartitionInput(problem.centres_xy, problem.radii, problem.process_noise,
                          problem.measurement_noise, 1.0, np.full(3, 16.0), np.full(3, 17.3))
    with pytest.raises(ValueError, match="5 POIs cannot be split among 3 vehicles"):
        partition_pois(data)


# ------------------------------------------------------------------ shared loop: exact bound


def brute_force_peak(trajectories, phases, problem, rate, phase, periods=30):
    """Each POI's peak prior over the last period of scalar Kalman filters.

    Samples at ``phase + m / f_s``; a POI is observed at a sample when any vehicle is in its
    disc (positions straight from the trajectories).
    """
    period = trajectories[0].period
    samples = round(period * rate)
    times = phase + np.arange(periods * samples) / rate
    inside = np.zeros((len(problem.pois), times.size), dtype=bool)
    for trajectory, offset in zip(trajectories, phases, strict=True):
        xy = trajectory.position(np.mod(times + offset, period))[:, :2]
        gap = np.hypot(*(xy[None, :, :] - problem.centres_xy[:, None, :]).transpose(2, 0, 1))
        inside |= gap <= problem.radii[:, None] * (1 + 1e-9)
    w, v = problem.process_noise, problem.measurement_noise
    prior = np.full(len(problem.pois), 100.0)
    peak = np.zeros(len(problem.pois))
    for m in range(times.size):
        if m >= (periods - 1) * samples:
            peak = np.maximum(peak, prior)
        post = np.where(inside[:, m], prior * v / (prior + v), prior)
        prior = post + w / rate
    return peak


@pytest.mark.parametrize("vehicles", [2, 3])
def test_shared_loop_bound_is_the_kalman_filters_worst_phase(vehicles):
    problem = paper_scenario(6, 3, size=160.0)
    loop = plan(problem, PlanOptions(workers=1))
    peaks, observed = shared_loop_bound(loop.trajectory, problem, vehicles, 1.0)
    phases = [k * loop.loop_time / vehicles for k in range(vehicles)]
    trajectories = [loop.trajectory] * vehicles
    worst = np.zeros(len(problem.pois))
    for phase in np.linspace(0.0, 1.0, 41, endpoint=False):
        simulated = brute_force_peak(trajectories, phases, problem, 1.0, phase)
        assert np.all(simulated <= peaks * (1 + 1e-9)), (phase, simulated, peaks)
        worst = np.maximum(worst, simulated)
    # the bound is attained (a supremum over phases: a 1/40-sample grid comes within 0.5 %)
    assert np.all(worst >= peaks * (1 - 5e-3)), (worst, peaks)
    # K vehicles observe K times per period: at least K times one vehicle's observations
    alone, alone_observed = shared_loop_bound(loop.trajectory, problem, 1, 1.0)
    assert np.allclose(alone, loop.peak_variance, rtol=1e-12)
    assert np.all(observed >= vehicles * alone_observed)
    assert np.all(peaks < alone)


# ------------------------------------------------------------------ whole fleet plans


def independent_min_distance_time(fleet_plan, dt=0.01):
    period = fleet_plan.common_period
    times = np.arange(0.0, period, dt)
    positions = [v.plan.trajectory.position(np.mod(times + v.phase_s, period))
                 for v in fleet_plan.vehicles]
    return min(float(np.min(np.linalg.norm(a - b, axis=1)))
               for a, b in itertools.combinations(positions, 2))


def independent_min_distance_paths(fleet_plan, rng, offsets=200, window=None):
    """Every pair flown with random relative phases, densely in time (0.02 s)."""
    best = math.inf
    for a, b in itertools.combinations(fleet_plan.vehicles, 2):
        ta, tb = a.plan.trajectory, b.plan.trajectory
        times = np.arange(0.0, window or max(ta.period, tb.period), 0.02)
        pa = ta.position(np.mod(times, ta.period))
        for offset in rng.uniform(0.0, tb.period, offsets):
            pb = tb.position(np.mod(times + offset, tb.period))
            best = min(best, float(np.min(np.linalg.norm(pa - pb, axis=1))))
    return best


@pytest.fixture(scope="module")
def field():
    return paper_scenario(24, 2, size=260.0)


def test_partitioned_fleet_is_separated_and_its_bounds_are_its_vehicles(field):
    problem = replace(field, fleet=default_fleet(2, strategy="partition"))
    result = plan_fleet(problem, FleetOptions(workers=2))
    assert result.strategy == "partition" and result.separation_check == "paths"
    owners = {}
    for entry in result.vehicles:
        assert len(entry.plan.poi_ids) >= 2
        for poi_id in entry.plan.poi_ids:
            owners[poi_id] = entry.vehicle.id
        # each vehicle's plan is the one plan() makes for its POIs alone
        alone = plan(replace(field, pois=tuple(p for p in field.pois
                                               if p.id in entry.plan.poi_ids)),
                     PlanOptions(workers=1))
        assert alone.max_variance == pytest.approx(entry.plan.max_variance, rel=1e-12)
    assert owners == {poi: owner for poi, owner in zip(result.poi_ids, result.owner, strict=True)}
    assert result.max_variance == max(v.plan.max_variance for v in result.vehicles)
    single = plan(field, PlanOptions(workers=1))
    assert result.max_variance < single.max_variance
    # separation: an independent check over random relative phases
    assert result.closest.guaranteed >= 10.0
    found = independent_min_distance_paths(result, np.random.default_rng(0), offsets=60)
    assert found >= 10.0
    assert found >= result.closest.guaranteed  # the planner's bound holds at every phase


def test_shared_fleet_is_separated_in_time_and_written_and_read(field, tmp_path):
    problem = replace(field, fleet=default_fleet(3, strategy="shared"))
    result = plan_fleet(problem, FleetOptions(workers=1))
    assert result.strategy == "shared" and result.separation_check == "time"
    period = result.common_period
    assert [v.phase_s for v in result.vehicles] == pytest.approx([0, period / 3, 2 * period / 3])
    dense = independent_min_distance_time(result)
    assert dense >= 10.0
    assert abs(dense - result.closest.distance) <= 16.0 * 0.05  # within one planner step
    path = tmp_path / "plan.json"
    save_fleet_plan(result, path)
    entries = load_fleet_plan(path)
    assert [e[:2] for e in entries] == [("uav1", "/uav1"), ("uav2", "/uav2"), ("uav3", "/uav3")]
    for (_, _, phase, vehicle_plan), entry in zip(entries, result.vehicles, strict=True):
        assert phase == entry.phase_s
        assert vehicle_plan.max_variance == pytest.approx(result.max_variance, rel=1e-12)
    with pytest.raises(PlanFormatError, match="a plan for a fleet of 3 vehicles"):
        load_plan(path)
    data = fleet_plan_to_dict(result)
    assert data["fleet"]["strategy"] == "shared" and len(data["vehicles"]) == 3
    assert plan_from_dict(data["vehicles"][1]).loop_time == period


def test_unseparable_fleet_is_refused_and_altitude_layers_separate_it(field):
    crowded = Fleet(default_fleet(2).vehicles, min_separation_m=400.0, strategy="shared")
    with pytest.raises(PlanningError) as error:
        plan_fleet(replace(field, fleet=crowded), FleetOptions(workers=1))
    message = str(error.value)
    assert "no separated plan for the fleet of 2 vehicles" in message
    assert "'uav1' and 'uav2' come within" in message and "min_separation_m = 400 m" in message
    layered = replace(crowded, vehicles=(FleetVehicle("uav1", "/uav1", altitude=20.0),
                                         FleetVehicle("uav2", "/uav2", altitude=430.0)))
    result = plan_fleet(replace(field, fleet=layered), FleetOptions(workers=1))
    heights = [v.plan.trajectory.position(np.linspace(0, 50, 11))[:, 2] for v in result.vehicles]
    assert np.allclose(heights[0], 20.0) and np.allclose(heights[1], 430.0)
    assert independent_min_distance_time(result) >= 400.0


def test_plan_flies_a_given_visit_order():
    problem = paper_scenario(10, 5, size=200.0)
    reference = plan(problem, PlanOptions(workers=1))
    index = {poi_id: k for k, poi_id in enumerate(problem.ids)}
    given = tuple(index[poi_id] for poi_id in reference.order)
    again = plan(problem, PlanOptions(workers=1, visit_order=given))
    assert again.order == reference.order
    assert again.max_variance == reference.max_variance
    other = plan(problem, PlanOptions(workers=1, visit_order=tuple(range(10))))
    assert other.order == tuple(problem.ids)
    with pytest.raises(PlanningError, match="not an order of the problem's 10 POIs"):
        plan(problem, PlanOptions(workers=1, visit_order=(0, 1, 2)))


def test_partition_tours_keep_apart_where_a_single_cut_would_cross():
    """A denser field: the planned trajectories stay apart over every relative phase.

    The independent check flies every pair at random relative phases, densely in time.
    """
    problem = paper_scenario(60, 7, size=400.0)
    result = plan_fleet(replace(problem, fleet=default_fleet(3, strategy="partition")),
                        FleetOptions(workers=2))
    assert result.closest.guaranteed >= 10.0
    found = independent_min_distance_paths(result, np.random.default_rng(1), offsets=25)
    assert found >= result.closest.guaranteed


def test_each_vehicle_flies_within_its_own_limits(field):
    slow = FleetVehicle("slow", "/slow", v_max=6.0, a_max=5.0, altitude=45.0)
    fast = FleetVehicle("fast", "/fast")
    fleet = Fleet((slow, fast), strategy="partition")
    result = plan_fleet(replace(field, fleet=fleet), FleetOptions(workers=1))
    by_id = {entry.vehicle.id: entry.plan for entry in result.vehicles}
    assert (by_id["slow"].v_max, by_id["slow"].a_max) == (6.0, 5.0)
    assert (by_id["fast"].v_max, by_id["fast"].a_max) == (16.0, 17.3)
    assert np.allclose(by_id["slow"].trajectory.position(np.linspace(0, 30, 7))[:, 2], 45.0)
    speed = np.linalg.norm(by_id["slow"].trajectory.sample(
        np.linspace(0, by_id["slow"].loop_time, 2000)).velocity, axis=1)
    assert speed.max() <= 6.0 * (1 + 1e-6)
    # the slow vehicle gets the smaller share of the work
    assert len(by_id["slow"].poi_ids) < len(by_id["fast"].poi_ids)
    shared = plan_fleet(replace(field, fleet=replace(fleet, strategy="shared")),
                        FleetOptions(workers=1))
    assert all((e.plan.v_max, e.plan.a_max) == (6.0, 5.0) for e in shared.vehicles)


def test_fleet_parts_keep_the_problems_zones(field):
    from ftop_core.planning.zones import KeepOut, Zones

    middle = field.centres_xy.mean(axis=0)
    # a mast between the POIs: no disc overlaps it (the planner refuses such a problem)
    gap = np.hypot(*(field.centres_xy - middle).T) - field.radii
    radius = float(min(gap.min() - 6.0, 15.0))
    assert radius > 2.0
    zones = Zones(keep_out=(KeepOut("mast", center=tuple(middle), radius=radius),),
                  clearance_m=2.0)
    problem = replace(field, zones=zones, fleet=default_fleet(2, strategy="partition"))
    result = plan_fleet(problem, FleetOptions(workers=1))
    shared = plan_fleet(replace(problem, fleet=default_fleet(2, strategy="shared")),
                        FleetOptions(workers=1))
    for entry in result.vehicles + shared.vehicles:
        assert "zones" in entry.plan.stats  # each vehicle's plan() saw the zones
        xy = entry.plan.trajectory.position(np.linspace(0, entry.plan.loop_time, 4000))[:, :2]
        distance = np.hypot(*(xy - middle).T) - radius  # independent of the planner's
        assert distance.min() >= 2.0 - 1e-6
