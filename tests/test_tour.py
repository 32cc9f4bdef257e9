"""Tests for ftop_core.planning.tour: visit order (TSP over disc centres), entry/exit geometry.

References are independent of the code under test: brute-force enumeration of permutations for
the Held-Karp reference, Held-Karp for the heuristic on small instances, the best of several much
longer runs for paper-sized instances, and brute-force sampling of the circles for Eq. 20.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ftop_core.planning.tour import (
    TourGeometry,
    _LocalSearch,
    exact_tour,
    link_times,
    tour_geometry,
    tour_length,
    visit_order,
)

SIDE = 450.0  # m, paper's 50-acre square (Sec. 6)
RADIUS = 10.0  # m, observation-disc radius


def random_discs(n: int, rng: np.random.Generator, side: float = SIDE, r: float = RADIUS):
    """Rejection-sample n disc centres in a side x side square (ENU, m), pairwise >= 2r apart."""
    pts: list[np.ndarray] = []
    while len(pts) < n:
        p = rng.uniform(r, side - r, size=2)
        if all(np.hypot(*(p - q)) >= 2.0 * r for q in pts):
            pts.append(p)
    return np.array(pts)


def brute_force_length(pts: np.ndarray) -> float:
    """Shortest closed tour by enumerating all permutations with node 0 fixed."""
    n = len(pts)
    best = math.inf
    for perm in itertools.permutations(range(1, n)):
        order = (0, *perm)
        length = sum(np.hypot(*(pts[order[k]] - pts[order[(k + 1) % n]])) for k in range(n))
        best = min(best, length)
    return best


def assert_permutation(order: np.ndarray, n: int) -> None:
    assert order.shape == (n,)
    assert np.issubdtype(order.dtype, np.integer)
    assert sorted(order.tolist()) == list(range(n))
    if n:
        assert order[0] == 0


# ------------------------------------------------------------------------------------------
# Exact reference
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [4, 5, 6, 7, 8])
def test_exact_tour_matches_brute_force(n):
    rng = np.random.default_rng(100 + n)
    for _ in range(3):
        pts = rng.uniform(0.0, SIDE, size=(n, 2))
        order, length = exact_tour(pts)
        assert_permutation(order, n)
        assert length == pytest.approx(tour_length(pts, order), rel=1e-12)
        assert length == pytest.approx(brute_force_length(pts), rel=1e-12)


def test_exact_tour_rejects_large_instances():
    with pytest.raises(ValueError):
        exact_tour(np.zeros((20, 2)) + np.arange(20)[:, None])


# ------------------------------------------------------------------------------------------
# Heuristic vs exact on small instances
# ------------------------------------------------------------------------------------------


def test_visit_order_vs_held_karp_small_instances():
    rng = np.random.default_rng(2024)
    gaps = []
    for trial in range(150):
        n = int(rng.integers(4, 12))
        if trial % 2:
            pts = random_discs(n, rng)
        else:
            pts = rng.uniform(0.0, SIDE, size=(n, 2))
        order = visit_order(pts, seed=trial)
        assert_permutation(order, n)
        _, opt = exact_tour(pts)
        gaps.append(tour_length(pts, order) / opt - 1.0)
    gaps = np.array(gaps)
    assert np.all(gaps > -1e-12)  # nothing beats the optimum
    assert gaps.max() <= 0.01
    assert np.mean(gaps <= 1e-9) >= 0.95


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(0.0, SIDE, allow_nan=False),
            st.floats(0.0, SIDE, allow_nan=False),
        ),
        min_size=4,
        max_size=9,
        unique=True,
    ),
    st.integers(0, 2**31 - 1),
)
def test_visit_order_property_near_optimal(points, seed):
    pts = np.array(points, dtype=float)
    order = visit_order(pts, seed=seed)
    assert_permutation(order, len(pts))
    _, opt = exact_tour(pts)
    assert tour_length(pts, order) <= opt * 1.01 + 1e-9


# ------------------------------------------------------------------------------------------
# Paper-size instances vs best known
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("instance_seed", [1, 2, 3])
def test_visit_order_paper_instances_within_one_percent(instance_seed):
    rng = np.random.default_rng(instance_seed)
    pts = random_discs(80, rng)
    default = tour_length(pts, visit_order(pts))
    best_known = min(
        tour_length(pts, visit_order(pts, seed=s, kicks_per_node=60)) for s in (11, 12, 13)
    )
    best_known = min(best_known, default)
    assert default <= best_known * 1.01


def test_visit_order_deterministic_given_seed():
    pts = random_discs(60, np.random.default_rng(5))
    a = visit_order(pts, seed=3)
    b = visit_order(pts, seed=3)
    np.testing.assert_array_equal(a, b)
    for s in range(3):
        assert_permutation(visit_order(pts, seed=s), 60)


def test_visit_order_much_better_than_nearest_neighbour():
    """Sanity: the search improves a plain nearest-neighbour tour on a 200-POI instance."""
    rng = np.random.default_rng(9)
    pts = rng.uniform(0.0, 900.0, size=(200, 2))
    unvisited = set(range(1, 200))
    nn = [0]
    while unvisited:
        last = pts[nn[-1]]
        nxt = min(unvisited, key=lambda j: np.hypot(*(pts[j] - last)))
        nn.append(nxt)
        unvisited.remove(nxt)
    order = visit_order(pts)
    assert_permutation(order, 200)
    assert tour_length(pts, order) < 0.9 * tour_length(pts, np.array(nn))


# ------------------------------------------------------------------------------------------
# Edge cases
# ------------------------------------------------------------------------------------------


def test_visit_order_tiny_instances():
    np.testing.assert_array_equal(visit_order(np.array([[1.0, 2.0]])), [0])
    two = np.array([[0.0, 0.0], [30.0, 40.0]])
    np.testing.assert_array_equal(visit_order(two), [0, 1])
    assert tour_length(two, np.array([0, 1])) == pytest.approx(100.0)  # there and back
    three = np.array([[0.0, 0.0], [30.0, 0.0], [0.0, 40.0]])
    order = visit_order(three)
    assert_permutation(order, 3)
    assert tour_length(three, order) == pytest.approx(120.0)
    with pytest.raises(ValueError):
        visit_order(np.zeros((0, 2)))
    with pytest.raises(ValueError):
        visit_order(np.zeros((4, 4)))


def test_visit_order_collinear_points():
    rng = np.random.default_rng(4)
    xs = rng.permutation(np.arange(25) * 20.0 + rng.uniform(0, 5, 25))
    pts = np.column_stack([xs, 3.0 * xs - 7.0])  # all on one line
    order = visit_order(pts)
    assert_permutation(order, 25)
    span = np.hypot(*(pts[np.argmax(xs)] - pts[np.argmin(xs)]))
    assert tour_length(pts, order) == pytest.approx(2.0 * span, rel=1e-9)


def test_visit_order_very_close_points():
    rng = np.random.default_rng(6)
    base = random_discs(10, rng)
    cluster = base[0] + rng.uniform(-1e-6, 1e-6, size=(3, 2))  # POIs within a micrometre
    pts = np.vstack([base, cluster])
    order = visit_order(pts)
    assert_permutation(order, len(pts))
    _, opt = exact_tour(pts)
    _, base_opt = exact_tour(base)
    assert opt == pytest.approx(base_opt, abs=1e-4)
    assert tour_length(pts, order) <= opt * (1.0 + 1e-9)


def test_visit_order_accepts_3d_centres():
    rng = np.random.default_rng(8)
    pts2 = random_discs(30, rng)
    pts3 = np.column_stack([pts2, rng.uniform(20, 40, 30)])  # altitude is ignored
    np.testing.assert_array_equal(visit_order(pts3, seed=1), visit_order(pts2, seed=1))


def test_tour_length_validates_order():
    pts = np.array([[0.0, 0.0], [3.0, 4.0], [6.0, 0.0]])
    assert tour_length(pts, np.array([0, 1, 2])) == pytest.approx(16.0)
    with pytest.raises(ValueError):
        tour_length(pts, np.array([0, 1, 1]))
    with pytest.raises(ValueError):
        tour_length(pts, np.array([0, 1]))


# ------------------------------------------------------------------------------------------
# Local-search internals
# ------------------------------------------------------------------------------------------


def test_local_search_tracks_length_and_reaches_two_opt_optimum():
    rng = np.random.default_rng(17)
    n = 40
    pts = rng.uniform(0.0, SIDE, size=(n, 2))
    dist = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    neigh = [[int(j) for j in np.argsort(dist[i]) if j != i] for i in range(n)]  # full lists
    neigh_d = [[float(dist[i, j]) for j in row] for i, row in enumerate(neigh)]
    ls = _LocalSearch(pts, neigh, neigh_d, rng.permutation(n).tolist(), eps=1e-9)
    ls.push(*range(n))
    ls.run()
    t = np.array(ls.t)
    assert sorted(t.tolist()) == list(range(n))
    assert all(ls.pos[v] == i for i, v in enumerate(ls.t))
    assert ls.length == pytest.approx(tour_length(pts, t), rel=1e-10)
    # brute force: no improving 2-opt move exists
    for i in range(n):
        for j in range(i + 2, n):
            a, b, c, d = t[i], t[(i + 1) % n], t[j], t[(j + 1) % n]
            if a == d:
                continue
            delta = dist[a, c] + dist[b, d] - dist[a, b] - dist[c, d]
            assert delta >= -1e-7
    # brute force: no improving move of a single node v between a and b that passes the gain
    # criterion of the search (a new edge shorter than the removal gain)
    for i in range(n):
        p, v, q = t[i - 1], t[i], t[(i + 1) % n]
        gain = dist[p, v] + dist[v, q] - dist[p, q]
        for j in range(n):
            a, b = t[j], t[(j + 1) % n]
            if v in (a, b) or min(dist[a, v], dist[v, b]) >= gain:
                continue
            assert dist[a, v] + dist[v, b] - dist[a, b] - gain >= -1e-7
    # kicks keep the incremental length exact
    for start in range(0, n, 7):
        ls.segment_swap(start, 3, 5)
        ls.run()
        assert ls.length == pytest.approx(tour_length(pts, np.array(ls.t)), rel=1e-10)


# ------------------------------------------------------------------------------------------
# Entry / exit geometry (Eq. 20-22)
# ------------------------------------------------------------------------------------------


def _paper_geometry(n: int = 25, seed: int = 3) -> tuple[np.ndarray, np.ndarray, TourGeometry]:
    rng = np.random.default_rng(seed)
    pts = random_discs(n, rng)
    radii = rng.uniform(2.0, RADIUS, size=n)  # per-POI radii (still non-overlapping)
    order = visit_order(pts)
    return pts, radii, tour_geometry(pts, radii, order)


def test_geometry_points_on_circles_and_directions():
    pts, radii, g = _paper_geometry()
    n = g.n
    np.testing.assert_array_equal(g.centres, pts[g.order])
    np.testing.assert_array_equal(g.radii, radii[g.order])
    for k in range(n):
        c, r = pts[g.order[k]], radii[g.order[k]]
        c_next = pts[g.order[(k + 1) % n]]
        c_prev = pts[g.order[k - 1]]
        assert np.hypot(*(g.entry[k] - c)) == pytest.approx(r, abs=1e-9)
        assert np.hypot(*(g.exit[k] - c)) == pytest.approx(r, abs=1e-9)
        assert np.hypot(*g.exit_direction[k]) == pytest.approx(1.0, abs=1e-12)
        assert np.hypot(*g.entry_direction[k]) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(
            g.exit_direction[k], (c_next - c) / np.hypot(*(c_next - c)), atol=1e-12
        )
        np.testing.assert_allclose(
            g.entry_direction[k], (c - c_prev) / np.hypot(*(c - c_prev)), atol=1e-12
        )
        # link k runs from exit k to entry k+1 along exit_direction[k]
        link = g.entry[(k + 1) % n] - g.exit[k]
        assert np.hypot(*link) == pytest.approx(g.link_length[k], abs=1e-9)
        np.testing.assert_allclose(link, g.link_length[k] * g.exit_direction[k], atol=1e-9)
        r_next = radii[g.order[(k + 1) % n]]
        assert g.link_length[k] == pytest.approx(np.hypot(*(c_next - c)) - r - r_next, abs=1e-9)
        cosang = np.clip(np.dot(g.entry_direction[k], g.exit_direction[k]), -1.0, 1.0)
        assert g.turn_angle[k] == pytest.approx(math.acos(cosang), abs=1e-7)
    np.testing.assert_allclose(g.entry_direction, np.roll(g.exit_direction, 1, axis=0))
    assert 0.0 <= g.turn_angle.min() and g.turn_angle.max() <= math.pi
    np.testing.assert_allclose(np.abs(g.turn_angle_signed), g.turn_angle)
    # the radii add up to a constant along the closed tour (module docstring)
    assert g.link_length.sum() == pytest.approx(
        tour_length(pts, g.order) - 2.0 * radii.sum(), rel=1e-12
    )


def test_geometry_entry_exit_solve_eq20_by_sampling():
    """No pair of circle points is closer than the computed exit/entry pair (Eq. 20)."""
    pts, radii, g = _paper_geometry(n=8, seed=21)
    ang = np.linspace(0.0, 2.0 * np.pi, 2000, endpoint=False)
    ring = np.column_stack([np.cos(ang), np.sin(ang)])
    for k in range(g.n):
        i, j = g.order[k], g.order[(k + 1) % g.n]
        ci = pts[i] + radii[i] * ring
        cj = pts[j] + radii[j] * ring
        dmin = np.min(np.linalg.norm(ci[:, None, :] - cj[None, :, :], axis=2))
        assert g.link_length[k] <= dmin + 1e-9
        assert dmin - g.link_length[k] < 1e-3  # the sampled minimum approaches it


def test_geometry_two_regions_turn_back():
    pts = np.array([[0.0, 0.0], [100.0, 0.0]])
    g = tour_geometry(pts, np.array([10.0, 5.0]), np.array([0, 1]))
    np.testing.assert_allclose(g.exit[0], [10.0, 0.0])
    np.testing.assert_allclose(g.entry[0], [10.0, 0.0])  # same side: the vehicle turns back
    np.testing.assert_allclose(g.exit[1], [95.0, 0.0])
    np.testing.assert_allclose(g.entry[1], [95.0, 0.0])
    np.testing.assert_allclose(g.exit_direction, [[1.0, 0.0], [-1.0, 0.0]])
    np.testing.assert_allclose(g.entry_direction, [[-1.0, 0.0], [1.0, 0.0]])
    np.testing.assert_allclose(g.link_length, [85.0, 85.0])
    np.testing.assert_allclose(g.turn_angle, [math.pi, math.pi])
    np.testing.assert_allclose(link_times(g, 5.0), [17.0, 17.0])


def test_geometry_known_square():
    pts = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]])
    g = tour_geometry(pts, 10.0, np.array([0, 1, 2, 3]))  # counter-clockwise square
    np.testing.assert_allclose(g.link_length, [80.0] * 4)
    np.testing.assert_allclose(g.turn_angle_signed, [math.pi / 2] * 4)  # left turns in ENU
    np.testing.assert_allclose(g.exit[0], [10.0, 0.0])
    np.testing.assert_allclose(g.entry[1], [90.0, 0.0])
    np.testing.assert_allclose(g.entry[0], [0.0, 10.0])


def test_link_times_and_validation():
    pts, radii, g = _paper_geometry(n=10, seed=4)
    np.testing.assert_allclose(link_times(g, 12.5), g.link_length / 12.5)
    with pytest.raises(ValueError):
        link_times(g, 0.0)
    with pytest.raises(ValueError):  # overlapping discs
        tour_geometry(np.array([[0.0, 0.0], [15.0, 0.0]]), 10.0, np.array([0, 1]))
    with pytest.raises(ValueError):  # not a permutation
        tour_geometry(pts, radii, np.zeros(10, dtype=int))
    with pytest.raises(ValueError):
        tour_geometry(pts[:1], radii[:1], np.array([0]))
    with pytest.raises(ValueError):
        tour_geometry(pts, -radii, g.order)


def test_large_tour_path_gives_the_same_tour(monkeypatch):
    """The path for large tours (forced here on 300 POIs) gives the matrix path's tour.

    Above MATRIX_MAX the local search computes distances from coordinates and undoes rejected
    kicks with a journal.
    """
    from ftop_core.planning import tour

    pts = np.random.default_rng(3).uniform(0.0, 900.0, size=(300, 2))
    small = visit_order(pts, kicks_per_node=2)
    monkeypatch.setattr(tour, "MATRIX_MAX", 0)
    large = visit_order(pts, kicks_per_node=2)
    np.testing.assert_array_equal(small, large)


def _small_parts(monkeypatch) -> None:
    """Parts of at most 100 POIs from 200 POIs on (the sizes of a 4000-POI tour, scaled)."""
    from ftop_core.planning import tour

    monkeypatch.setattr(tour, "MATRIX_MAX", 100)
    monkeypatch.setattr(tour, "SPLIT_MIN", 200)


def test_a_part_keeps_its_ends_and_gets_no_longer():
    from ftop_core.planning.tour import _improve_part

    pts = np.random.default_rng(5).uniform(0.0, 600.0, size=(120, 2))
    path = _improve_part((pts, (0, 0, 0), 800, 8, 50, 0.1))
    assert sorted(path) == list(range(120)) and path[0] == 0 and path[-1] == 119

    def path_length(order):
        return float(np.linalg.norm(np.diff(pts[order], axis=0), axis=1).sum())

    assert path_length(path) < path_length(list(range(120)))  # from a random order: shorter
    # a path's optimum with fixed ends: no 2-opt move inside it shortens it (dense check)
    best = path_length(path)
    for i in range(1, 119):
        for j in range(i + 1, 119):
            trial = path[:i] + path[i:j + 1][::-1] + path[j + 1:]
            assert path_length(trial) >= best - 1e-9


def test_a_split_tour_is_the_same_in_worker_processes_and_close_to_the_whole(monkeypatch):
    """Above SPLIT_MIN the tour's parts may run anywhere: same tour; its length stays close."""
    import multiprocessing

    pts = np.random.default_rng(11).uniform(0.0, 1500.0, size=(450, 2))
    whole = tour_length(pts, visit_order(pts, seed=2))
    _small_parts(monkeypatch)
    here = visit_order(pts, seed=2)
    with multiprocessing.get_context("fork").Pool(2) as pool:
        there = visit_order(pts, seed=2, map_parts=lambda f, jobs: pool.imap(f, jobs))
    np.testing.assert_array_equal(here, there)
    assert sorted(here.tolist()) == list(range(450))
    assert tour_length(pts, here) <= 1.02 * whole
