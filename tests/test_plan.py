"""f-TOP planning guarantees, each checked by dense sampling or an independent Kalman filter."""

import numpy as np
import pytest

from ftop_core.evaluation.scenario import paper_scenario
from ftop_core.planning.observability import INSIDE_TOLERANCE
from ftop_core.planning.plan import PlanOptions, plan
from ftop_core.planning.planfile import plan_from_dict, plan_to_dict
from ftop_core.planning.problem import Poi, Problem, Vehicle
from ftop_core.planning.region import InfeasibleRegion
from ftop_core.planning.trajectory import Trajectory
from ftop_core.planning.uncertainty import steady_state_peak


@pytest.fixture(scope="module")
def small_plan():
    problem = paper_scenario(10, seed=3, size=200.0)
    return problem, plan(problem)


@pytest.fixture(scope="module")
def jerk_plan():
    base = paper_scenario(6, seed=8, size=150.0)
    problem = Problem(base.pois, Vehicle(12.0, 15.0, 20.0, j_max=60.0), base.sampling_rate)
    return problem, plan(problem)


def dense(result, step=1e-3):
    return result.trajectory.sample(np.arange(0.0, result.loop_time, step))


@pytest.mark.parametrize("which", ["small_plan", "jerk_plan"])
def test_limits_hold_at_every_instant(which, request):
    problem, result = request.getfixturevalue(which)
    sample = dense(result)
    vehicle = problem.vehicle
    assert np.linalg.norm(sample.velocity, axis=1).max() <= vehicle.v_max * (1 + 1e-6)
    assert np.linalg.norm(sample.acceleration, axis=1).max() <= vehicle.a_max * (1 + 1e-6)
    if vehicle.j_max is not None:
        assert np.linalg.norm(sample.jerk, axis=1).max() <= vehicle.j_max * (1 + 1e-6)
    assert np.allclose(sample.position[:, 2], vehicle.altitude)


@pytest.mark.parametrize("which", ["small_plan", "jerk_plan"])
def test_position_velocity_acceleration_continuous_and_periodic(which, request):
    _, result = request.getfixturevalue(which)
    segments = result.trajectory.segments
    for current, following in zip(segments, segments[1:] + segments[:1], strict=True):
        end = [current.evaluate(np.array([current.duration]), k)[0] for k in range(3)]
        start = [following.evaluate(np.array([0.0]), k)[0] for k in range(3)]
        for k in range(3):
            assert np.allclose(end[k], start[k], atol=1e-6), (k, end[k], start[k])
    # and through the public sampler, on both sides of every junction
    junctions = np.array([s.start_time for s in segments] + [result.loop_time])
    eps = 1e-7
    left = result.trajectory.sample(junctions - eps)
    right = result.trajectory.sample(junctions + eps)
    assert np.abs(left.position - right.position).max() < 1e-4
    assert np.abs(left.velocity - right.velocity).max() < 1e-4
    assert np.abs(left.acceleration - right.acceleration).max() < 1e-3


def test_every_poi_has_a_dwell_window_of_its_observations(small_plan):
    problem, result = small_plan
    gka = dict(zip(result.order, result.stats["gka_observations"], strict=True))
    for poi in problem.pois:
        t_in, t_out = result.trajectory.dwell[poi.id]
        assert (t_out - t_in) * problem.sampling_rate >= gka[poi.id] - 1e-9
        t = np.linspace(t_in, t_out, 2001)
        xy = result.trajectory.sample(t).position[:, :2]
        assert np.hypot(*(xy - poi.position[:2]).T).max() <= poi.radius * (1 + 1e-6)
    index = {p: k for k, p in enumerate(result.poi_ids)}
    assert all(result.observations[index[p]] >= gka[p] for p in gka)


def kalman_peaks_over_phases(problem, result, phases):
    """Brute force: sample the planned positions at every phase, filter until periodic."""
    h = 1.0 / problem.sampling_rate
    k = int(round(result.loop_time * problem.sampling_rate))
    t = phases[:, None] + h * np.arange(k)[None, :]
    xy = result.trajectory.sample(t.ravel()).position[:, :2].reshape(len(phases), k, 2)
    centres, radii = problem.centres_xy, problem.radii
    distance = np.linalg.norm(xy[:, :, None, :] - centres[None, None], axis=3)
    observed = distance <= radii * (1 + INSIDE_TOLERANCE)  # (phases, k, N)
    w, v = problem.process_noise, problem.measurement_noise
    prior = np.broadcast_to(100 * w, (len(phases), len(w))).copy()
    for _loop in range(400):
        start, peak = prior.copy(), np.zeros_like(prior)
        for m in range(k):
            hit = observed[:, m, :]
            peak = np.where(hit, np.maximum(peak, prior), peak)
            prior = np.where(hit, prior * v / (prior + v), prior) + w * h
        if np.all(np.abs(prior - start) <= 1e-13 * prior):
            break
    return peak.max(axis=0)


def test_reported_bound_equals_kalman_filter_on_the_trajectory(small_plan):
    problem, result = small_plan
    phases = np.linspace(0.0, 1.0 / problem.sampling_rate, 400, endpoint=False)
    simulated = kalman_peaks_over_phases(problem, result, phases)
    np.testing.assert_allclose(simulated, result.peak_variance, rtol=1e-7)
    assert result.max_variance == pytest.approx(simulated.max(), rel=1e-7)


def test_bound_is_the_closed_form_of_the_observations_when_no_link_crosses(small_plan):
    """Exactly, and found independently of the planner's own intervals.

    Which samples see a POI comes from the planned positions at many phases; a POI seen in one
    block of consecutive samples at every phase has the closed-form peak of its observations.
    """
    problem, result = small_plan
    k = int(round(result.loop_time * problem.sampling_rate))
    assert result.loop_time * problem.sampling_rate == pytest.approx(k, abs=1e-9)
    phases = np.linspace(0.0, 1.0 / problem.sampling_rate, 400, endpoint=False)
    t = phases[:, None] + np.arange(k)[None, :] / problem.sampling_rate
    xy = result.trajectory.sample(t.ravel()).position[:, :2].reshape(len(phases), k, 2)
    distance = np.linalg.norm(xy[:, :, None, :] - problem.centres_xy[None, None], axis=3)
    seen = distance <= problem.radii * (1 + INSIDE_TOLERANCE)  # (phases, k, N)
    closed = steady_state_peak(problem.process_noise, problem.measurement_noise,
                               problem.sampling_rate, k, result.observations)
    one_block = 0
    for index in range(len(problem.pois)):
        pattern = seen[:, :, index]
        assert pattern.sum(axis=1).min() == result.observations[index]
        # one cyclic block: a single rise per phase
        rises = np.sum(pattern & ~np.roll(pattern, 1, axis=1), axis=1)
        if np.all(rises == 1):
            one_block += 1
            assert result.peak_variance[index] == pytest.approx(closed[index], rel=1e-9)
        else:  # crossings only help
            assert result.peak_variance[index] <= closed[index] * (1 + 1e-9)
    assert one_block >= len(problem.pois) // 2


def test_plan_round_trips_through_json(small_plan):
    _, result = small_plan
    again = plan_from_dict(plan_to_dict(result))
    t = np.linspace(-3.0, 2 * result.loop_time, 997)
    a, b = result.trajectory.sample(t), again.trajectory.sample(t)
    for name in ("position", "velocity", "acceleration", "jerk"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(again.observations, result.observations)
    assert again.order == result.order and again.loop_time == result.loop_time
    assert isinstance(again.trajectory, Trajectory)


def test_gka_option_is_never_better_than_exact(small_plan):
    problem, exact = small_plan
    greedy = plan(problem, PlanOptions(observations="gka"))
    assert greedy.stats["gka_bound"] >= exact.stats["gka_bound"] * (1 - 1e-12)


def two_pois(**vehicle):
    pois = (
        Poi("a", (0.0, 0.0, 5.0), 10.0, 0.5, 40.0),
        Poi("b", (120.0, 30.0, 35.0), 10.0, 0.2, 40.0),
    )
    return Problem(pois, Vehicle(**{"v_max": 16.0, "a_max": 17.3, "altitude": 20.0, **vehicle}),
                   1.0)


def check_guarantees(problem, result):
    sample = dense(result, 2e-3)
    assert np.linalg.norm(sample.velocity, axis=1).max() <= problem.vehicle.v_max * (1 + 1e-6)
    assert np.linalg.norm(sample.acceleration, axis=1).max() <= problem.vehicle.a_max * (1 + 1e-6)
    assert np.all(np.isfinite(result.peak_variance)) and np.all(result.observations >= 1)


def test_two_pois_at_different_heights_turn_back():
    problem = two_pois()
    result = plan(problem)
    check_guarantees(problem, result)
    assert set(result.order) == {"a", "b"}


@pytest.mark.parametrize(
    "radii, vehicle",
    [
        ((150.0, 80.0), dict()),  # huge radii
        ((10.0, 10.0), dict(a_max=100.0)),  # a_max >> v^2 / r
        ((10.0, 10.0), dict(a_max=3.0)),  # a_max << v^2 / r: cannot turn inside the disc
        ((0.5, 10.0), dict()),  # tiny radius at full speed
    ],
)
def test_odd_problems_plan_or_fail_clearly(radii, vehicle):
    base = two_pois(**vehicle)
    pois = tuple(
        Poi(p.id, (p.position[0] * 4, p.position[1] * 4, p.position[2]), r, p.process_noise,
            p.measurement_noise)
        for p, r in zip(base.pois, radii, strict=True)
    )
    problem = Problem(pois, base.vehicle, 1.0)
    try:
        result = plan(problem)
    except InfeasibleRegion as error:
        assert error.poi_id in ("a", "b")
        assert "infeasible" in str(error)
    else:
        check_guarantees(problem, result)


def test_infeasible_region_names_the_poi():
    # 0.1 m disc, 0.1 m/s^2: stopping from even 1 % of 100 m/s takes 5 m
    pois = (Poi("a", (0.0, 0.0, 5.0), 0.1, 0.5, 40.0), Poi("b", (480.0, 120.0, 35.0), 60.0, 0.2,
                                                         40.0))
    problem = Problem(pois, Vehicle(100.0, 0.1, 20.0), 1.0)
    with pytest.raises(InfeasibleRegion, match="'a'") as caught:
        plan(problem, PlanOptions(turn_speed_factor=None))  # turn speed: 0.13 m/s would do
    assert caught.value.poi_id == "a"
    assert "also with links flown at" in str(caught.value)  # the slower fallbacks were tried
    assert "to stop" in str(caught.value)


def test_slower_links_rescue_regions_too_small_for_v_max():
    problem = two_pois(a_max=3.0)  # 16 m/s needs 43 m to stop; the discs are 20 m wide
    chosen = plan(problem)  # the turn-speed candidate: 1.3 sqrt(a_max r) = 7.1 m/s
    check_guarantees(problem, chosen)
    assert chosen.cruise_speed == pytest.approx(1.3 * np.sqrt(30.0))
    assert "(v_max 16 m/s)" in chosen.cruise_note
    result = plan(problem, PlanOptions(turn_speed_factor=None))  # v_max, then the fallback
    check_guarantees(problem, result)
    assert result.cruise_speed < problem.vehicle.v_max
    assert {s.poi_id for s in result.slowdowns} == {"a", "b"}
    assert all("to stop" in s.reason for s in result.slowdowns)
    assert max(result.link_speeds) == pytest.approx(result.cruise_speed)


def test_only_the_links_of_a_small_disc_are_slowed_and_the_plan_says_so():
    """The issue's case: one 0.5 m disc must not slow the whole loop."""
    base = paper_scenario(8, seed=2, size=200.0)
    small = base.pois[3]
    pois = tuple(Poi(p.id, p.position, 0.5 if p is small else p.radius, p.process_noise,
                     p.measurement_noise) for p in base.pois)
    problem = Problem(pois, Vehicle(12.0, 17.3, 20.0), 1.0)
    result = plan(problem)
    check_guarantees(problem, result)
    assert [s.poi_id for s in result.slowdowns] == [small.id]
    k, n = result.order.index(small.id), len(pois)
    speeds = np.array(result.link_speeds)
    slowed = {(k - 1) % n, k}  # into and out of the small disc
    assert all(speeds[i] < 12.0 for i in slowed)
    others = [i for i in range(n) if i not in slowed]
    assert np.all(speeds[others] == result.cruise_speed)
    assert result.slowdowns[0].speed == pytest.approx(speeds[k])
    # the trajectory flies them: entry and exit of the small region at the slow speed
    t_in, t_out = result.trajectory.dwell[small.id]
    sample = result.trajectory.sample(np.array([t_in, t_out]))
    np.testing.assert_allclose(np.linalg.norm(sample.velocity, axis=1),
                               [speeds[(k - 1) % n], speeds[k]], rtol=1e-6)
    again = plan_from_dict(plan_to_dict(result))
    assert again.slowdowns == result.slowdowns and again.link_speeds == result.link_speeds
    assert small.id in result.cruise_note and "cruise 12 m/s" in result.cruise_note


def test_cruise_search_makes_a_higher_speed_limit_no_worse():
    base = paper_scenario(12, seed=5, size=160.0)
    slow = Problem(base.pois, Vehicle(12.0, 17.3, 20.0), 1.0)
    fast = Problem(base.pois, Vehicle(20.0, 17.3, 20.0), 1.0)
    reference = plan(slow)
    searched = plan(fast, PlanOptions(cruise_fractions=(1.0, 0.8, 0.6)))
    # 0.6 * 20 m/s = 12 m/s: the same links as the slow plan, with more room in the regions
    assert searched.max_variance <= reference.max_variance
    labels = [c["candidate"] for c in searched.stats["cruise_candidates"]]
    assert labels[0].startswith("turn speed") and labels[1:] == ["1 v_max", "0.8 v_max",
                                                                  "0.6 v_max"]
    assert searched.max_variance == min(c.get("max_variance", np.inf)
                                        for c in searched.stats["cruise_candidates"])
    check_guarantees(fast, searched)
    assert np.linalg.norm(searched.trajectory.sample(0.0).velocity) == pytest.approx(
        searched.link_speeds[-1])


def test_parallel_region_search_gives_the_same_plan():
    problem = paper_scenario(24, seed=9, size=260.0)
    serial = plan(problem, PlanOptions(workers=1))
    parallel = plan(problem, PlanOptions(workers=2))
    assert parallel.loop_time == serial.loop_time
    np.testing.assert_array_equal(parallel.observations, serial.observations)
    t = np.linspace(0, serial.loop_time, 3001)
    # the same SOCPs, solved bit for bit alike (no equilibration carried between solves)
    np.testing.assert_array_equal(parallel.trajectory.sample(t).position,
                                  serial.trajectory.sample(t).position)


def test_progress_reports_stages_in_order_with_fractions_in_range():
    problem = paper_scenario(pois=6, seed=4)
    seen = []
    plan(problem, PlanOptions(workers=1), progress=lambda stage, f: seen.append((stage, f)))
    stages = [stage for stage, _ in seen]
    assert stages[0] == "tour" and stages[-1] == "bound"
    assert {"tour", "observations", "regions", "bound"} <= set(stages)
    assert all(0.0 <= f <= 1.0 for _, f in seen)


def test_a_raising_progress_callback_cancels_the_plan():
    from ftop_core.errors import PlanCancelled

    problem = paper_scenario(pois=6, seed=4)
    calls = []

    def cancel_in_regions(stage, fraction):
        calls.append(stage)
        if stage == "regions":
            raise PlanCancelled("newer request")

    with pytest.raises(PlanCancelled, match="newer request"):
        plan(problem, PlanOptions(workers=1), progress=cancel_in_regions)
    assert calls[-1] == "regions" and "bound" not in calls


def test_cancel_while_worker_processes_search_stops_them():
    import multiprocessing

    from ftop_core.errors import PlanCancelled

    problem = paper_scenario(40, seed=2, size=320.0)
    stages = []

    def cancel_during_regions(stage, fraction):
        stages.append(stage)
        if stage == "regions" and fraction > 0.2:
            raise PlanCancelled("newer request")

    with pytest.raises(PlanCancelled):
        plan(problem, PlanOptions(workers=2), progress=cancel_during_regions)
    assert "bound" not in stages
    assert multiprocessing.active_children() == []  # the pool was terminated


def test_congruent_regions_are_solved_once_and_the_plan_still_holds():
    """A survey lattice: few region shapes, rotated and mirrored, each searched once.

    (Straight, left/right turns, U-turns): the others get the moved trajectory, checked.
    """
    pois = tuple(Poi(f"g{i}_{j}", (40.0 * i, 40.0 * j, 20.0), 10.0,
                     0.3 + 0.01 * ((7 * i + 3 * j) % 50), 40.0)
                 for i in range(6) for j in range(4))
    problem = Problem(pois, Vehicle(16.0, 17.3, 20.0), 1.0)
    result = plan(problem, PlanOptions(workers=1))
    assert result.stats["socp_count"] < 3 * len(pois)  # about 4 per *shape* instead
    check_guarantees(problem, result)
    phases = np.linspace(0.0, 1.0, 200, endpoint=False)
    simulated = kalman_peaks_over_phases(problem, result, phases)
    np.testing.assert_allclose(simulated, result.peak_variance, rtol=1e-7)
    for poi in problem.pois:  # every moved trajectory stays in its own disc
        t_in, t_out = result.trajectory.dwell[poi.id]
        xy = result.trajectory.sample(np.linspace(t_in, t_out, 1001)).position[:, :2]
        assert np.hypot(*(xy - poi.position[:2]).T).max() <= poi.radius * (1 + 1e-6)


def test_a_split_tour_in_worker_processes_gives_the_same_plan_and_cancels(monkeypatch):
    """A tour above SPLIT_MIN (scaled down here) has its parts searched by the plan's workers.

    Same order and plan as in one process; a cancel while the workers hold the parts stops
    them.
    """
    import multiprocessing

    from ftop_core.errors import PlanCancelled
    from ftop_core.planning import tour

    monkeypatch.setattr(tour, "MATRIX_MAX", 30)
    monkeypatch.setattr(tour, "SPLIT_MIN", 60)
    problem = paper_scenario(70, seed=3)
    serial = plan(problem, PlanOptions(workers=1))
    parallel = plan(problem, PlanOptions(workers=2))
    assert list(parallel.order) == list(serial.order)
    assert parallel.loop_time == serial.loop_time
    check_guarantees(problem, parallel)
    stages = []

    def cancel_in_the_tour(stage, fraction):
        stages.append((stage, fraction))
        if stage == "tour" and fraction > 0.0:  # a part came back from a worker
            raise PlanCancelled("newer request")

    with pytest.raises(PlanCancelled):
        plan(problem, PlanOptions(workers=2), progress=cancel_in_the_tour)
    assert {stage for stage, _ in stages} == {"tour"}
    assert multiprocessing.active_children() == []
