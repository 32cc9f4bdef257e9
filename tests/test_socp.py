"""Tests of the Clarabel adapter on problems with known analytical solutions (real Clarabel)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from ftop_core.planning.socp import (
    SocpSolver,
    SocpStatus,
    cone_violation,
    default_settings,
    solve_socp,
)


def test_lp_with_known_solution():
    # min -x - 2y  s.t.  x + y <= 4, x <= 3, x, y >= 0  ->  x = 0, y = 4, objective -8
    A = sp.csc_matrix(np.array([[1.0, 1.0], [1.0, 0.0], [-1.0, 0.0], [0.0, -1.0]]))
    b = np.array([4.0, 3.0, 0.0, 0.0])
    res = solve_socp(sp.csc_matrix((2, 2)), np.array([-1.0, -2.0]), A, b, [("nonneg", 4)])
    assert res.status is SocpStatus.SOLVED
    np.testing.assert_allclose(res.x, [0.0, 4.0], atol=1e-7)
    assert res.objective == pytest.approx(-8.0, abs=1e-6)
    assert res.iterations > 0 and res.solve_time_s >= 0.0


def test_soc_projection_with_equality():
    # min |x - p|^2 / 2 over the unit disc with x_2 = 0.3 (third variable pinned by a zero cone)
    p = np.array([3.0, 4.0])
    P = sp.diags([1.0, 1.0, 0.0], format="csc")
    q = np.concatenate([-p, [0.0]])
    A = sp.csc_matrix(
        np.array(
            [
                [0.0, 0.0, 1.0],  # zero cone: x3 = 0.3
                [0.0, 0.0, 0.0],  # soc head: 1
                [-1.0, 0.0, 0.0],
                [0.0, -1.0, 0.0],
            ]
        )
    )
    b = np.array([0.3, 1.0, 0.0, 0.0])
    res = solve_socp(P, q, A, b, [("zero", 1), ("soc", 3)])
    assert res.status is SocpStatus.SOLVED
    np.testing.assert_allclose(res.x, [0.6, 0.8, 0.3], atol=1e-7)
    # objective 1/2 |x|^2 - p.x = 0.5 - 5
    assert res.objective == pytest.approx(-4.5, abs=1e-6)


def test_full_and_upper_triangular_P_agree():
    P_full = np.array([[2.0, 1.0], [1.0, 2.0]])
    q = np.array([-1.0, -1.0])
    A = sp.csc_matrix((0, 2))
    for P in (P_full, np.triu(P_full)):
        res = solve_socp(P, q, A, np.zeros(0), [])
        assert res.status is SocpStatus.SOLVED
        np.testing.assert_allclose(res.x, np.linalg.solve(P_full, -q), atol=1e-7)


def test_infeasible_problem():
    # x >= 2 and ||x|| <= 1
    A = sp.csc_matrix(np.array([[-1.0], [0.0], [-1.0]]))
    b = np.array([-2.0, 1.0, 0.0])
    res = solve_socp(sp.csc_matrix((1, 1)), np.array([1.0]), A, b, [("nonneg", 1), ("soc", 2)])
    assert res.status is SocpStatus.INFEASIBLE
    assert res.x is None
    assert res.raw_status in ("PrimalInfeasible", "AlmostPrimalInfeasible")


def test_unbounded_is_not_reported_as_solved():
    A = sp.csc_matrix(np.array([[-1.0]]))
    res = solve_socp(sp.csc_matrix((1, 1)), np.array([-1.0]), A, np.zeros(1), [("nonneg", 1)])
    assert res.status is SocpStatus.NUMERICAL_FAILURE
    assert res.x is None


def test_iteration_limit_maps_to_numerical_failure():
    from ftop_core.planning.socp import default_settings

    A = sp.csc_matrix(np.array([[0.0, 0.0], [-1.0, 0.0], [0.0, -1.0]]))
    res = solve_socp(
        sp.csc_matrix((2, 2)),
        np.array([1.0, 1.0]),
        A,
        np.array([1.0, 0.0, 0.0]),
        [("soc", 3)],
        settings=default_settings(max_iter=1),
    )
    assert res.status is SocpStatus.NUMERICAL_FAILURE
    assert res.raw_status == "MaxIterations"


def test_reuse_with_update_matches_fresh_solve():
    # min x + y over the disc of radius rho: x = y = -rho / sqrt(2)
    A = sp.csc_matrix(np.array([[0.0, 0.0], [-1.0, 0.0], [0.0, -1.0]]))
    solver = SocpSolver(sp.csc_matrix((2, 2)), np.ones(2), A, np.array([1.0, 0, 0]), [("soc", 3)])
    for rho in (1.0, 2.5, 0.1):
        solver.update(b=np.array([rho, 0.0, 0.0]))
        res = solver.solve()
        assert res.status is SocpStatus.SOLVED
        np.testing.assert_allclose(res.x, [-rho / np.sqrt(2)] * 2, atol=1e-7 * (1 + rho))
    # scaling A by 2 halves the disc
    solver.update(A_data=2.0 * A.data, b=np.array([1.0, 0.0, 0.0]))
    res = solver.solve()
    np.testing.assert_allclose(res.x, [-0.5 / np.sqrt(2)] * 2, atol=1e-7)
    with pytest.raises(ValueError):
        solver.update(A_data=np.ones(5))


def test_bad_input_rejected():
    A = sp.csc_matrix(np.eye(2))
    with pytest.raises(ValueError):
        solve_socp(sp.csc_matrix((2, 2)), np.zeros(2), A, np.zeros(2), [("nonneg", 3)])
    with pytest.raises(ValueError):
        solve_socp(sp.csc_matrix((2, 2)), np.zeros(2), A, np.zeros(2), [("psd", 2)])


def test_cone_violation():
    cones = [("zero", 1), ("nonneg", 1), ("soc", 3)]
    ones = np.ones(5)
    assert cone_violation(np.array([0.0, 1.0, 5.0, 3.0, 4.0]), cones, ones) == 0.0
    assert cone_violation(np.array([0.0, -0.5, 5.0, 3.0, 4.0]), cones, ones) == pytest.approx(0.5)
    assert cone_violation(np.array([0.0, 0.0, 4.0, 3.0, 4.0]), cones, ones) == pytest.approx(1.0)


def test_objective_of_a_dense_p_matches_the_full_quadratic_form():
    # a coupled (non-diagonal) P given in full and as its upper triangle, with box constraints
    rng = np.random.default_rng(3)
    root = rng.normal(size=(4, 4))
    P = root @ root.T + np.eye(4)
    q = rng.normal(size=4)
    A = np.vstack([np.eye(4), -np.eye(4)])
    b = np.full(8, 0.3)
    for given in (P, np.triu(P)):
        res = solve_socp(given, q, A, b, [("nonneg", 8)])
        assert res.status is SocpStatus.SOLVED
        x = res.x
        assert res.objective == pytest.approx(0.5 * x @ P @ x + q @ x, rel=1e-12, abs=1e-12)
        assert np.max(np.abs(x)) <= 0.3 + 1e-7


def test_an_answer_in_doubt_is_solved_again_with_the_retry_settings():
    # the projection problem above, first with one interior-point iteration allowed (no answer)
    p = np.array([3.0, 4.0])
    P = sp.diags([1.0, 1.0], format="csc")
    A = sp.csc_matrix(np.array([[0.0, 0.0], [-1.0, 0.0], [0.0, -1.0]]))
    b = np.array([1.0, 0.0, 0.0])
    cones = [("soc", 3)]
    hurried = default_settings(max_iter=1)
    alone = SocpSolver(P, -p, A, b, cones, settings=hurried)
    assert alone.solve().status is SocpStatus.NUMERICAL_FAILURE and alone.retries == 0
    solver = SocpSolver(P, -p, A, b, cones, settings=hurried, retry_settings=default_settings())
    res = solver.solve()
    assert solver.retries == 1
    assert res.status is SocpStatus.SOLVED and res.raw_status == "Solved"
    np.testing.assert_allclose(res.x, [0.6, 0.8], atol=1e-7)
    assert res.iterations > 1  # both attempts counted
    # a clean answer is not repeated
    clean = SocpSolver(P, -p, A, b, cones, retry_settings=default_settings())
    assert clean.solve().status is SocpStatus.SOLVED and clean.retries == 0
