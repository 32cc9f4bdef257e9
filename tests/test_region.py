"""Tests of the region SOCP and the shortest-dwell search (real Clarabel, dense sampling)."""

from __future__ import annotations

import numpy as np
import pytest

from ftop_core.planning import bspline
from ftop_core.planning.region import (
    InfeasibleRegion,
    Limits,
    Region,
    duration_lower_bound,
    knot_count,
    shortest_feasible_dwell,
    solve_region,
)
from ftop_core.planning.socp import SocpStatus

R = 10.0
A_MAX = 17.3


def turn_region(turn_deg: float, speed: float, radius: float = R, poi_id: object = 7) -> Region:
    """Radial entry at (-r, 0) heading +x; radial exit in the direction rotated by turn_deg."""
    centre = np.array([100.0, -50.0])
    d = np.array([np.cos(np.radians(turn_deg)), np.sin(np.radians(turn_deg))])
    return Region(
        poi_id,
        centre,
        radius,
        centre + np.array([-radius, 0.0]),
        np.array([speed, 0.0]),
        centre + radius * d,
        speed * d,
    )


def assert_trajectory_ok(region: Region, limits: Limits, sol) -> None:
    """Dense sampling (1 ms) of the returned spline against all constraints and the boundary."""
    assert sol.status is SocpStatus.SOLVED
    c, dt = sol.control_points, sol.dt
    assert c.shape == (sol.n_intervals + 3, 2)
    assert sol.duration == pytest.approx(sol.n_intervals * dt, rel=1e-12)
    t = np.append(np.arange(0.0, sol.duration, 1e-3), sol.duration)
    pos = bspline.evaluate(c, dt, t)
    vel = bspline.evaluate(c, dt, t, 1)
    acc = bspline.evaluate(c, dt, t, 2)
    jerk = bspline.evaluate(c, dt, t, 3)
    tol = 1 + 1e-6
    assert np.linalg.norm(pos - region.centre, axis=1).max() <= region.radius * tol
    assert np.linalg.norm(vel, axis=1).max() <= limits.v_max * tol
    assert np.linalg.norm(acc, axis=1).max() <= limits.a_max * tol
    if limits.j_max is not None:
        assert np.linalg.norm(jerk, axis=1).max() <= limits.j_max * tol
    for end, p_ref, v_ref in (
        ("start", region.p_in, region.v_in),
        ("end", region.p_out, region.v_out),
    ):
        p, v, a = bspline.boundary_state(c, dt, end)
        np.testing.assert_allclose(p, p_ref, atol=1e-9)
        np.testing.assert_allclose(v, v_ref, atol=1e-9)
        np.testing.assert_allclose(a, 0.0, atol=1e-6)


@pytest.mark.parametrize(
    ("turn", "duration", "j_max"),
    [(0.0, 2.0, None), (90.0, 2.5, None), (180.0, 3.0, None), (45.0, 2.0, 1000.0)],
)
def test_solution_satisfies_constraints_everywhere(turn, duration, j_max):
    limits = Limits(16.0, A_MAX, j_max)
    region = turn_region(turn, 16.0)
    sol = solve_region(region, limits, duration)
    assert sol.n_intervals == knot_count(duration)
    assert_trajectory_ok(region, limits, sol)
    assert np.isfinite(sol.objective) and sol.objective >= 0.0


def test_boundary_control_points_fix_entry_and_exit_state():
    region = turn_region(60.0, 12.0)
    sol = solve_region(region, Limits(12.0, A_MAX), 2.0, n_intervals=20)
    c, dt = sol.control_points, sol.dt
    np.testing.assert_allclose(c[1], region.p_in, atol=1e-12)
    np.testing.assert_allclose(c[0], region.p_in - region.v_in * dt, atol=1e-12)
    np.testing.assert_allclose(c[2], region.p_in + region.v_in * dt, atol=1e-12)
    np.testing.assert_allclose(c[-2], region.p_out, atol=1e-12)
    np.testing.assert_allclose(c[-3], region.p_out - region.v_out * dt, atol=1e-12)
    np.testing.assert_allclose(c[-1], region.p_out + region.v_out * dt, atol=1e-12)
    assert_trajectory_ok(region, Limits(12.0, A_MAX), sol)


def test_jerk_limit_is_enforced():
    region = turn_region(90.0, 12.0)
    loose = solve_region(region, Limits(12.0, A_MAX), 2.5)
    jerk_free = np.abs(bspline.derivative_control_points(loose.control_points, loose.dt, 3))
    j_max = 0.9 * np.linalg.norm(jerk_free.reshape(-1, 2), axis=1).max()
    limits = Limits(12.0, A_MAX, j_max)
    tight = solve_region(region, limits, 2.5)
    assert_trajectory_ok(region, limits, tight)
    assert tight.objective >= loose.objective * (1 - 1e-6)


def test_fine_grid_well_conditioned_and_consistent():
    """M = 200 solves and gives the same trajectory as M = 50; nested refinement never hurts."""
    limits = Limits(16.0, A_MAX)
    region = turn_region(90.0, 16.0)
    sols = {m: solve_region(region, limits, 2.5, n_intervals=m) for m in (50, 100, 200)}
    for sol in sols.values():
        assert_trajectory_ok(region, limits, sol)
    t = np.linspace(0.0, 2.5, 400)
    p50 = bspline.evaluate(sols[50].control_points, sols[50].dt, t)
    p200 = bspline.evaluate(sols[200].control_points, sols[200].dt, t)
    assert np.abs(p50 - p200).max() < 0.02  # metres
    # the M = 100 and 200 spaces contain the M = 50 space: the optimum can only improve
    assert sols[100].objective <= sols[50].objective * (1 + 1e-6)
    assert sols[200].objective <= sols[100].objective * (1 + 1e-6)


def _refine(c: np.ndarray) -> np.ndarray:
    """Dyadic knot insertion of a uniform cubic B-spline (edge and vertex points)."""
    edges = 0.5 * (c[:-1] + c[1:])
    verts = (c[:-2] + 6.0 * c[1:-1] + c[2:]) / 8.0
    out = np.empty((2 * len(c) - 3, c.shape[1]))
    out[0::2] = edges
    out[1::2] = verts
    return out


def test_knot_insertion_keeps_feasibility():
    limits = Limits(16.0, A_MAX)
    region = turn_region(135.0, 16.0)
    coarse = solve_region(region, limits, 2.4, n_intervals=24)
    fine_c, fine_dt = _refine(coarse.control_points), coarse.dt / 2
    t = np.linspace(0.0, 2.4, 300)
    np.testing.assert_allclose(
        bspline.evaluate(fine_c, fine_dt, t), bspline.evaluate(coarse.control_points, coarse.dt, t)
    )
    # the refined boundary control points have the boundary-condition pattern for dt / 2 ...
    np.testing.assert_allclose(fine_c[0], region.p_in - region.v_in * fine_dt, atol=1e-9)
    np.testing.assert_allclose(fine_c[2], region.p_in + region.v_in * fine_dt, atol=1e-9)
    # ... and every hull constraint of the M = 48 problem holds
    bez = bspline.bezier_points(fine_c)
    assert np.linalg.norm(bez - region.centre, axis=2).max() <= R * (1 + 1e-7)
    v = bspline.derivative_control_points(fine_c, fine_dt, 1)
    a = bspline.derivative_control_points(fine_c, fine_dt, 2)
    assert np.linalg.norm(v, axis=1).max() <= limits.v_max * (1 + 1e-7)
    assert np.linalg.norm(a, axis=1).max() <= limits.a_max * (1 + 1e-7)
    fine = solve_region(region, limits, 2.4, n_intervals=48)
    assert fine.feasible and fine.objective <= coarse.objective * (1 + 1e-6)


def test_infeasible_below_physical_lower_bound():
    limits = Limits(16.0, A_MAX)
    straight = turn_region(0.0, 16.0)
    assert solve_region(straight, limits, 0.95 * 2 * R / 16.0).status is SocpStatus.INFEASIBLE
    u_turn = turn_region(180.0, 16.0)
    assert solve_region(u_turn, limits, 0.9 * 2 * 16.0 / A_MAX).status is SocpStatus.INFEASIBLE


def test_boundary_violating_limits_is_infeasible_without_solving():
    sol = solve_region(turn_region(0.0, 18.0), Limits(16.0, A_MAX), 2.0)
    assert sol.status is SocpStatus.INFEASIBLE
    assert "velocity" in sol.reason and sol.iterations == 0


def test_straight_pass_feasible_at_crossing_time():
    limits = Limits(16.0, A_MAX)
    region = turn_region(0.0, 16.0)
    t_cross = 2 * R / 16.0  # 1.25 s
    res = shortest_feasible_dwell(region, limits)
    assert t_cross * (1 - 1e-9) <= res.solution.duration <= t_cross * 1.006
    assert_trajectory_ok(region, limits, res.solution)
    assert res.n_solves >= 1 and res.solver_time_s > 0
    near = solve_region(region, limits, t_cross * 1.002)
    assert_trajectory_ok(region, limits, near)


def test_feasible_durations_are_not_an_interval_at_high_speed():
    limits = Limits(20.0, A_MAX)
    region = turn_region(0.0, 20.0)
    assert solve_region(region, limits, 1.05).feasible
    assert solve_region(region, limits, 2.2).status is SocpStatus.INFEASIBLE
    assert solve_region(region, limits, 4.5).feasible
    res = shortest_feasible_dwell(region, limits, t_min=1.6)
    assert res.solution.duration > 2.2  # the scan does not stop in the gap
    assert_trajectory_ok(region, limits, res.solution)


def test_u_turn_needs_bang_bang_time():
    for speed in (12.0, 16.0, 20.0):
        limits = Limits(speed, A_MAX)
        region = turn_region(180.0, speed)
        res = shortest_feasible_dwell(region, limits)
        t_bang = 2 * speed / A_MAX
        assert t_bang <= res.solution.duration <= 1.1 * t_bang
        assert_trajectory_ok(region, limits, res.solution)


def test_search_result_is_minimal_to_tolerance():
    limits = Limits(16.0, A_MAX)
    region = turn_region(90.0, 16.0)
    res = shortest_feasible_dwell(region, limits, rel_tol=0.005)
    t_found = res.solution.duration
    assert t_found >= duration_lower_bound(region, limits)
    infeasible_below = [t for t, status in res.trace if status != "solved" and t < t_found]
    assert infeasible_below and max(infeasible_below) >= t_found * (1 - 0.0051)
    assert not solve_region(region, limits, max(infeasible_below)).feasible


@pytest.mark.parametrize("turn", [20.0, 75.0, 130.0])
@pytest.mark.parametrize("error", [-0.03, -0.004, 0.0, 0.004, 0.03])
@pytest.mark.parametrize("exponent", [1.0, 20.0, 150.0])
def test_a_guided_search_finds_the_unguided_answer_from_any_nearby_guess(turn, error,
                                                                          exponent):
    # the guess of a neighbour (its shortest dwell off by `error`, any local exponent): the
    # same shortest dwell to the tolerance, a trajectory within every limit (dense sampling),
    # and minimal as unguided: an infeasible duration within the tolerance below it, or the
    # answer within the tolerance of the physical lower bound (checked infeasible below it)
    limits = Limits(16.0, A_MAX, 400.0)
    region = turn_region(turn, 16.0)
    rel_tol = 0.005
    plain = shortest_feasible_dwell(region, limits, rel_tol=rel_tol).solution.duration
    guided = shortest_feasible_dwell(region, limits, rel_tol=rel_tol,
                                     guess=(plain * (1.0 + error), exponent))
    found = guided.solution.duration
    assert abs(found - plain) <= rel_tol * max(found, plain) * 1.02
    assert_trajectory_ok(region, limits, guided.solution)
    below = [t for t, status in guided.trace if status != "solved" and t < found]
    if below and max(below) >= found * (1.0 - rel_tol * 1.02):
        assert not solve_region(region, limits, max(below)).feasible
    else:
        assert found <= guided.lower_bound * (1.0 + rel_tol)
        assert not solve_region(region, limits, guided.lower_bound * (1.0 - rel_tol)).feasible
    assert max(below, default=guided.lower_bound) <= guided.root <= found


@pytest.mark.parametrize("turn", [10.0, 60.0, 120.0, 170.0])
@pytest.mark.parametrize("speed", [8.0, 16.0])
def test_the_root_estimate_lies_in_the_final_bracket_and_guides_to_two_socps(turn, speed):
    """DwellResult.root is inside (largest infeasible trial, answer]; as a guess it is good.

    A guess at a region's own root (an exact neighbour) brackets the answer in the first two
    trials (or one, next to the lower bound) and gives the same answer to the tolerance.
    """
    limits = Limits(16.0, A_MAX, 400.0)
    region = turn_region(turn, speed)
    rel_tol = 0.005
    plain = shortest_feasible_dwell(region, limits, rel_tol=rel_tol)
    found = plain.solution.duration
    below = [t for t, status in plain.trace if status != "solved" and t < found]
    assert max(below, default=plain.lower_bound) <= plain.root <= found
    guided = shortest_feasible_dwell(region, limits, rel_tol=rel_tol,
                                     guess=(plain.root, plain.exponent))
    assert abs(guided.solution.duration - found) <= rel_tol * found * 1.02
    assert guided.n_solves <= 2, guided.trace


def test_t_min_is_respected():
    limits = Limits(16.0, A_MAX)
    res = shortest_feasible_dwell(turn_region(0.0, 16.0), limits, t_min=3.0)
    assert res.solution.duration == pytest.approx(3.0)
    assert res.n_solves == 1


def test_impossible_turn_raises_with_poi_id():
    region = turn_region(90.0, 20.0, radius=1.0, poi_id="poi-42")
    with pytest.raises(InfeasibleRegion) as info:
        shortest_feasible_dwell(region, Limits(20.0, 5.0), t_max=12.0)
    assert info.value.poi_id == "poi-42"
    assert "poi-42" in str(info.value)
    # the braking check answers before any SOCP: 20 m/s needs 40 m to stop in a 2 m disc
    assert "to stop" in info.value.reason and "20 m/s" in info.value.reason


def test_braking_check_knows_the_jerk_limit():
    region = turn_region(150.0, 6.0, radius=2.0, poi_id="poi-7")
    limits = Limits(6.0, 5.0, j_max=0.5)  # a_max alone could stop in 3.6 m, not with the jerk
    with pytest.raises(InfeasibleRegion) as info:
        shortest_feasible_dwell(region, limits, t_max=12.0)
    assert info.value.poi_id == "poi-7"
    assert "to stop" in info.value.reason and "j_max 0.5" in info.value.reason
    # the jerk limit's stopping profile: s < a^2 / j, a triangle of 2 sqrt(s / j) seconds at
    # s / 2 on average; above, a trapezoid of s / a + a / j seconds
    from ftop_core.planning.region import stopping

    distance, duration = stopping(6.0, limits)
    assert duration == pytest.approx(2.0 * np.sqrt(6.0 / 0.5))
    assert distance == pytest.approx(0.5 * 6.0 * duration)
    assert stopping(60.0, limits)[1] == pytest.approx(60.0 / 5.0 + 5.0 / 0.5)


def test_scan_limit_reason():
    region = turn_region(90.0, 16.0, radius=R, poi_id="poi-8")  # needs about 1.4 s
    with pytest.raises(InfeasibleRegion) as info:
        shortest_feasible_dwell(region, Limits(16.0, A_MAX), t_max=1.0)
    assert info.value.poi_id == "poi-8"
    assert "1 s" in info.value.reason and "r=10" in info.value.reason


def test_input_validation():
    with pytest.raises(ValueError):
        Limits(-1.0, 2.0)
    with pytest.raises(ValueError):
        Region(1, [0.0, 0.0], 1.0, [0.0], [1.0, 0.0], [0.0, 0.0], [1.0, 0.0])
    with pytest.raises(ValueError):
        solve_region(turn_region(0.0, 10.0), Limits(10.0, A_MAX), 2.0, n_intervals=3)
    assert knot_count(0.05) == 8 and knot_count(1.25) == 13 and knot_count(100.0) == 200


def test_infeasible_region_survives_pickling():
    import pickle

    from ftop_core.planning.region import InfeasibleRegion

    error = pickle.loads(pickle.dumps(InfeasibleRegion("p7", "too sharp")))
    assert isinstance(error, InfeasibleRegion)
    assert (error.poi_id, error.reason) == ("p7", "too sharp")
    assert "p7" in str(error)


def test_long_dwell_in_a_small_disc_is_feasible():
    """A 400 s dwell at 3.5 m/s in a 1.6 m disc: the knot spacing follows the geometry.

    With the default 200 intervals the boundary control points alone leave the disc.
    """
    region = Region("tiny", np.zeros(2), 1.6, np.array([-1.6, 0.0]), np.array([3.5, 0.0]),
                    np.array([0.0, 1.6]), np.array([0.0, 3.5]))
    limits = Limits(3.5, 20.0)
    assert not solve_region(region, limits, 400.0, n_intervals=200).feasible
    solution = solve_region(region, limits, 400.0)
    assert solution.feasible, solution.reason
    assert solution.dt <= 1.6 / 3.5 + 1e-12
    t = np.linspace(0.0, solution.duration, 400001)
    xy = bspline.evaluate(solution.control_points, solution.dt, t)
    assert np.linalg.norm(xy, axis=1).max() <= 1.6 * (1 + 1e-6)


@pytest.mark.parametrize("speed, radius, t_min", [(16.0, 0.5, 1.0), (16.0, 3.0, 2.0),
                                                   (8.0, 0.8, 3.0)])
def test_quick_impossibility_check_agrees_with_the_socp(speed, radius, t_min):
    """When the braking argument says impossible, no SOCP duration >= t_min is feasible."""
    from ftop_core.planning.region import dwell_impossible_reason

    region = Region("p", np.zeros(2), radius, np.array([-radius, 0.0]), np.array([speed, 0.0]),
                    np.array([radius, 0.0]), np.array([speed, 0.0]))
    limits = Limits(speed, 17.3)
    reason = dwell_impossible_reason(region, limits, t_min)
    assert reason is not None and "to stop" in reason
    for duration in np.geomspace(t_min, 20 * t_min, 12):
        assert not solve_region(region, limits, float(duration)).feasible
    with pytest.raises(InfeasibleRegion, match="to stop"):
        shortest_feasible_dwell(region, limits, t_min)


def test_quick_check_allows_a_region_that_the_socp_solves():
    from ftop_core.planning.region import dwell_impossible_reason

    region = Region("p", np.zeros(2), 10.0, np.array([-10.0, 0.0]), np.array([16.0, 0.0]),
                    np.array([0.0, 10.0]), np.array([0.0, 16.0]))
    assert dwell_impossible_reason(region, Limits(16.0, 17.3), 1.0) is None
    assert shortest_feasible_dwell(region, Limits(16.0, 17.3), 1.0).solution.feasible


# --- the feasibility bounds against brute force, pinned for mutation testing -------------------


def integrate_braking(speed, a_max, j_max, duration=None):
    """(distance until stopped or ``duration``, time to stop) of the hardest braking.

    From zero acceleration, a(t) = max(-j t, -a_max), integrated with the midpoint rule in
    20000 steps.
    """
    dt = (speed / a_max + (0.0 if j_max is None else a_max / j_max)) / 20000
    t = x = 0.0
    v = speed
    while v > 0.0 and (duration is None or t < duration):
        step = dt if duration is None else min(dt, duration - t)
        mid = t + 0.5 * step
        a = a_max if j_max is None else min(j_max * mid, a_max)
        if v - a * step < 0.0:  # stops inside this step
            step = v / a
        x += v * step - 0.5 * a * step * step
        v -= a * step
        t += step
    return x, t


@pytest.mark.parametrize("speed, a_max, j_max", [
    (6.0, 5.0, 0.5),  # stops during the jerk ramp (s < a^2 / j)
    (60.0, 5.0, 0.5),  # ramps to a_max
    (3.0, 2.0, None), (16.0, 17.3, 1000.0), (16.0, 17.3, 30.0),
    (50.0, 100.0, 400.0),  # exactly at s = a^2 / j: the two profiles meet
])
def test_stopping_distance_and_time_against_integration(speed, a_max, j_max):
    from ftop_core.planning.region import stopping

    distance, duration = stopping(speed, Limits(20.0, a_max, j_max))
    # the time-optimal stop ramps up and down symmetrically: speed T / 2, against the
    # one-sided ramp integrated here, which stops in the same time with the same impulse
    x, t = integrate_braking(speed, a_max, j_max)
    if j_max is None:
        assert duration == pytest.approx(t, rel=1e-6)
        assert distance == pytest.approx(x, rel=1e-6)
    else:
        # symmetric profile: the same speed lost in time T, average speed exactly s / 2
        assert distance == pytest.approx(0.5 * speed * duration, rel=1e-15)
        ramp_up_only_stop = t  # ramp to the cap and hold it: slower than ramp up and down
        assert duration >= ramp_up_only_stop - 1e-4
        peak = min(a_max, j_max * duration / 2.0)
        lost = peak * duration - (peak * peak / j_max)  # trapezoid (or triangle) area
        assert lost == pytest.approx(speed, rel=1e-9)


@pytest.mark.parametrize("speed, a_max, j_max, duration", [
    (6.0, 5.0, 0.5, 1.0), (6.0, 5.0, 0.5, 3.0), (6.0, 5.0, 0.5, 30.0),  # within / past ramp
    (60.0, 5.0, 0.5, 5.0), (60.0, 5.0, 0.5, 10.0), (60.0, 5.0, 0.5, 14.0),
    (60.0, 5.0, 0.5, 40.0),  # stops after the ramp
    (3.0, 2.0, None, 0.5), (3.0, 2.0, None, 1.5), (3.0, 2.0, None, 9.0),
    (16.0, 17.3, 30.0, 0.2), (16.0, 17.3, 30.0, 2.0),
])
def test_hardest_braking_distance_against_integration(speed, a_max, j_max, duration):
    from ftop_core.planning.region import _hardest_braking_distance

    x, _ = integrate_braking(speed, a_max, j_max, duration)
    assert _hardest_braking_distance(speed, Limits(20.0, a_max, j_max), duration) == (
        pytest.approx(x, rel=1e-6, abs=1e-8))


def test_duration_lower_bound_is_the_largest_of_its_three_terms():
    region = Region(1, [0.0, 0.0], 10.0, [-10.0, 0.0], [4.0, 0.0], [10.0, 0.0], [4.0, 0.0])
    limits = Limits(5.0, 2.0)
    assert duration_lower_bound(region, limits) == 20.0 / 5.0  # crossing at v_max
    assert duration_lower_bound(region, limits, t_min=7.5) == 7.5
    turn = Region(1, [0.0, 0.0], 10.0, [-10.0, 0.0], [4.0, 0.0], [-10.0, 1.0], [-4.0, 0.0])
    assert duration_lower_bound(turn, limits) == 8.0 / 2.0  # reversing 8 m/s at a_max
    assert duration_lower_bound(turn, Limits(0.01, 2.0)) == pytest.approx(1.0 / 0.01)


def test_limits_and_regions_refuse_what_is_not_positive_or_finite():
    for v_max, a_max, j_max, name in ((0.0, 1.0, None, "v_max"), (1.0, 0.0, None, "a_max"),
                                      (float("nan"), 1.0, None, "v_max"),
                                      (1.0, -2.0, None, "a_max"), (1.0, 1.0, 0.0, "j_max"),
                                      (1.0, 1.0, float("nan"), "j_max")):
        with pytest.raises(ValueError, match=f"^{name} must be positive"):
            Limits(v_max, a_max, j_max)
    assert Limits(1e-9, 1e-9, 1e-9).j_max == 1e-9 and Limits(1.0, 1.0).j_max is None
    good = dict(poi_id=1, centre=[0, 0], radius=1.0, p_in=[0, 0], v_in=[0, 0], p_out=[0, 0],
                v_out=[0, 0])
    region = Region(**good)
    assert region.centre.dtype == np.float64 and region.v_out.shape == (2,)
    for name in ("centre", "p_in", "v_in", "p_out", "v_out"):
        for bad in ([0.0, float("inf")], [0.0, 1.0, 2.0]):
            with pytest.raises(ValueError, match=f"^{name} must be a finite 2-vector, got "):
                Region(**dict(good, **{name: bad}))
    for radius in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="^radius must be positive$"):
            Region(**dict(good, radius=radius))
    assert Region(**dict(good, centre=[[3.0], [4.0]])).centre.tolist() == [3.0, 4.0]


def test_boundary_control_points_on_every_axis():
    from ftop_core.planning.region import boundary_control_points

    region = Region(1, [0.0, 0.0], 10.0, [1.0, -2.0], [3.0, -4.0], [-5.0, 6.0], [-7.0, 8.0])
    first, last = boundary_control_points(region, 0.5)
    assert first.tolist() == [[-0.5, 0.0], [1.0, -2.0], [2.5, -4.0]]
    assert last.tolist() == [[-1.5, 2.0], [-5.0, 6.0], [-8.5, 10.0]]


def test_knot_count_at_its_boundaries():
    assert knot_count(0.8) == 8 and knot_count(0.8000001) == 9  # ceil, past a float crumb
    assert knot_count(0.8 + 1e-12) == 8
    assert knot_count(1.45) == 16  # 15 rounds up the ladder
    assert knot_count(20.0) == 200 and knot_count(30.0) == 200
    assert knot_count(3.0, knot_spacing=0.5) == 8  # m_min
    assert knot_count(3.0, knot_spacing=0.01, m_max=250) == 250  # above the ladder
    assert knot_count(2.5, knot_spacing=0.01, m_max=250) == 250
    assert knot_count(1.0, knot_spacing=0.1, m_min=4) == 10
    assert knot_count(0.5, m_min=4) == 8  # 5 is on no rung: the next one
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="^duration must be positive$"):
            knot_count(bad)


def test_needs_hover_at_its_boundary():
    from ftop_core.planning.region import HOVER_INTERVALS, needs_hover

    region = Region(1, [0.0, 0.0], 2.0, [-2.0, 0.0], [1.0, 0.0], [2.0, 0.0], [0.5, 0.0])
    edge = HOVER_INTERVALS * 2.0 / 1.0  # the faster end, 1 m/s
    assert not needs_hover(region, edge)
    assert needs_hover(region, edge * (1 + 1e-12))
    still = Region(1, [0.0, 0.0], 2.0, [-2.0, 0.0], [0.0, 0.0], [2.0, 0.0], [0.0, 0.0])
    assert not needs_hover(still, 1e9)
    exit_only = Region(1, [0.0, 0.0], 2.0, [-2.0, 0.0], [0.0, 0.0], [2.0, 0.0], [0.0, 3.0])
    assert needs_hover(exit_only, HOVER_INTERVALS)


@pytest.mark.parametrize("case", ["disc", "speed", "acceleration", "jerk", "within"])
def test_max_violation_reports_the_worst_of_each_limit_alone(case):
    """Splines where one hull bound is exact (a point, a line, a parabola, a cubic)."""
    from ftop_core.planning.region import _max_violation

    dt, k = 0.5, np.arange(10.0)[:, None]
    region = Region(1, [0.0, 0.0], 100.0, [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    t = k * dt - 2.0  # centred on the disc
    direction = np.array([[0.6, 0.8]])
    # the spline, the limits (only one of them binding) and the expected worst excess
    cps, limits, expected = {
        "disc": (np.zeros((10, 2)) + [150.0, 0.0], Limits(4.0, 2.0, 1.0), 0.5),  # 1.5 r out
        "speed": (t * 8.0 * direction, Limits(4.0, 100.0, 1.0), 1.0),  # 2 v_max
        "acceleration": (0.5 * 6.0 * t**2 * direction, Limits(100.0, 2.0, 1.0), 2.0),
        "jerk": (5.0 * t**3 / 6.0 * direction, Limits(100.0, 100.0, 1.0), 4.0),  # 5 j_max
        "within": (t * 2.0 * direction, Limits(4.0, 2.0, 1.0), None),
    }[case]
    worst = _max_violation(cps, region, limits, dt)
    if expected is None:
        assert worst < 0.0
    else:
        assert worst == pytest.approx(expected, rel=1e-9)
    if case == "jerk":  # without a jerk limit the same spline breaks nothing
        assert _max_violation(cps, region, Limits(100.0, 100.0), dt) < 0.0


def test_an_exit_point_just_outside_the_disc_is_refused_by_the_boundary_check():
    # leaving outward at 5 m/s from 1 mm outside: the last Bezier point (the exit itself) is the
    # only one outside the disc
    region = Region(3, [0.0, 0.0], 10.0, [-10.0, 0.0], [5.0, 0.0], [10.001, 0.0], [5.0, 0.0])
    solution = solve_region(region, Limits(16.0, A_MAX), 4.0)
    assert solution.status is SocpStatus.INFEASIBLE and solution.iterations == 0
    assert solution.reason.startswith(
        "boundary conditions alone violate the position (disc) limit (ratio 1.0001")
    inside = Region(3, [0.0, 0.0], 10.0, [-10.0, 0.0], [5.0, 0.0], [10.0, 0.0], [5.0, 0.0])
    assert solve_region(inside, Limits(16.0, A_MAX), 4.0).status is SocpStatus.SOLVED


def test_four_knot_intervals_are_the_fewest():
    region = turn_region(0.0, 10.0)
    limits = Limits(16.0, A_MAX)
    solution = solve_region(region, limits, 2.0, n_intervals=4)
    assert solution.n_intervals == 4
    assert_trajectory_ok(region, limits, solution)
    with pytest.raises(ValueError, match="^need at least 4 knot intervals, got 3$"):
        solve_region(region, limits, 2.0, n_intervals=3)
