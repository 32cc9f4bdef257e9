import dataclasses
import math

import numpy as np
import pytest

from ftop_core.evaluation.baselines import linear_speeds, plan_baseline
from ftop_core.evaluation.scenario import paper_scenario
from ftop_core.planning.gka import GkaInput, greedy_knockdown
from ftop_core.planning.planfile import load_plan, save_plan
from ftop_core.planning.problem import Vehicle
from ftop_core.planning.tour import tour_geometry, visit_order
from ftop_core.planning.trajectory import LineSegment
from ftop_core.planning.uncertainty import steady_state_peak


def problem(v_max=16.0, pois=12, seed=3, rate=1.0):
    base = paper_scenario(pois, seed=seed, size=300.0)
    return dataclasses.replace(base, vehicle=Vehicle(v_max, 17.3, 20.0), sampling_rate=rate)


def geometry_of(p):
    return tour_geometry(p.centres_xy, p.radii, visit_order(p.centres_xy, seed=0))


def speeds(plan):
    return np.array([np.linalg.norm(s.velocity) for s in plan.trajectory.segments])


def check_polyline(plan, p):
    """Continuous polyline through every centre at the altitude, line segments only."""
    trajectory = plan.trajectory
    assert all(isinstance(s, LineSegment) for s in trajectory.segments)
    ends = [s.start + s.velocity * s.duration for s in trajectory.segments]
    starts = [s.start for s in trajectory.segments[1:]] + [trajectory.segments[0].start]
    assert np.allclose(ends, starts, atol=1e-9)
    assert np.allclose([s.start[2] for s in trajectory.segments], 20.0)
    assert np.allclose([s.acceleration for s in [trajectory.sample(np.linspace(0, 50, 9))]], 0)
    for index, poi_id in enumerate(plan.poi_ids):
        t_in, t_out = trajectory.dwell[poi_id]
        middle = trajectory.sample(0.5 * (t_in + t_out)).position[0]
        assert np.allclose(middle[:2], p.centres_xy[index], atol=1e-9)
        inside = trajectory.sample(np.linspace(t_in, t_out, 11)).position[:, :2]
        assert np.all(np.linalg.norm(inside - p.centres_xy[index], axis=1) <= p.radii[index]
                      + 1e-9)


def test_constant_flies_the_centre_polyline_at_v_max():
    p = problem(16.0)
    plan = plan_baseline(p, "constant")
    assert plan.method == "constant" and plan.a_max is None
    check_polyline(plan, p)
    assert np.allclose(speeds(plan), 16.0)
    g = geometry_of(p)
    length = g.link_length.sum() + 2 * g.radii.sum()
    assert plan.loop_time == pytest.approx(length / 16.0)
    # starts at the entry of the first region of the visit order
    assert plan.trajectory.dwell[plan.order[0]][0] == 0.0
    # 1.25 s chords: one observation at any sampling phase; the closed-form bound
    assert plan.observations.tolist() == [1] * 12
    expected = steady_state_peak(p.process_noise, 40.0, 1.0, math.ceil(plan.loop_time), 1)
    assert plan.peak_variance == pytest.approx(expected)


def test_constant_too_fast_to_observe_has_an_infinite_bound():
    plan = plan_baseline(problem(25.0), "constant")  # 0.8 s chords: a sample can be missed
    assert plan.observations.min() == 0 and math.isinf(plan.max_variance)


def test_linear_lp_meets_its_constraints_and_is_no_worse_than_constant():
    for v_max, rate in ((16.0, 1.0), (40.0, 1.0), (12.0, 0.2)):
        p = problem(v_max, rate=rate)
        g = geometry_of(p)
        chord_speed, link_speed, stats = linear_speeds(p, g)
        assert np.all(chord_speed <= v_max + 1e-9) and np.all(link_speed <= v_max + 1e-9)
        w = p.process_noise[g.order]
        chord, links = 2 * g.radii, g.link_length
        tau = chord / chord_speed
        loop = tau.sum() + (links / link_speed).sum()
        assert stats["lp_loop_time"] == pytest.approx(loop)
        t0 = np.sum(np.maximum(chord / v_max, 1 / rate)) + links.sum() / v_max
        assert np.all(t0 * rate * tau >= loop * (1 - 1e-7))  # stability c_i tau_i >= p_i T
        bound = np.max(w * (loop - tau))
        assert bound == pytest.approx(stats["lp_bound"], rel=1e-6)
        constant_loop = (chord.sum() + links.sum()) / v_max
        constant_ok = np.all(t0 * rate * chord / v_max >= constant_loop)
        if constant_ok:  # then the constant profile is optimal too: same B, same loop
            assert bound == pytest.approx(np.max(w * (constant_loop - chord / v_max)), rel=1e-6)
            assert loop == pytest.approx(constant_loop, rel=1e-6)
        else:  # stability slows some chords down
            assert loop > constant_loop
        plan = plan_baseline(p, "linear")
        check_polyline(plan, p)
        assert plan.loop_time == pytest.approx(loop)


def test_gka2019_slows_the_chords_to_the_gka_observations():
    p = problem(16.0, pois=20)
    plan = plan_baseline(p, "gka2019")
    check_polyline(plan, p)
    g = geometry_of(p)
    gka = greedy_knockdown(GkaInput(p.process_noise[g.order], p.measurement_noise[g.order], 1.0,
                                    g.link_length.sum() / 16.0, 2 * g.radii / 16.0))
    d = gka.observations
    assert d.max() >= 2  # some region needs more than the 1.25 s of a full-speed pass
    for k, index in enumerate(g.order):
        t_in, t_out = plan.trajectory.dwell[p.ids[index]]
        assert t_out - t_in == pytest.approx(max(20.0 / 16.0, d[k] / 1.0))
        assert plan.observations[index] == d[k]
        assert plan.peak_variance[index] == pytest.approx(gka.peak_variance[k])
    assert np.all(speeds(plan) <= 16.0 + 1e-9)
    assert plan.max_variance == pytest.approx(gka.max_variance)


def test_baseline_plans_round_trip_through_plan_json(tmp_path):
    p = problem(12.0, pois=6)
    for method in ("constant", "linear", "gka2019"):
        plan = plan_baseline(p, method)
        save_plan(plan, tmp_path / f"{method}.json")
        back = load_plan(tmp_path / f"{method}.json")
        assert back.method == method and back.order == plan.order
        t = np.linspace(0, 3 * plan.loop_time, 101)
        assert np.allclose(back.trajectory.sample(t).position, plan.trajectory.sample(t).position)
        assert back.max_variance == pytest.approx(plan.max_variance)


def test_unknown_method_is_rejected():
    with pytest.raises(ValueError, match="unknown method 'fast'"):
        plan_baseline(problem(), "fast")


def test_ftop_method_hands_over_to_the_planner():
    pytest.importorskip("ftop_core.planning.plan")
    plan = plan_baseline(problem(12.0, pois=5), "ftop")
    assert plan.method == "ftop"
