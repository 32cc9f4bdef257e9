"""A link that bends around zones: a uniform cubic B-spline kept inside convex safe cells.

Frames and units: x-y metres ENU, seconds, m/s. The link leaves a region's exit point
``p_in`` at velocity ``v_in`` and reaches the next region's entry point ``p_out`` at
``v_out``, both with zero acceleration (as the straight links do), so the boundary control
points follow the pattern of :func:`.region.boundary_control_points`::

    c_0 = p_in - v_in dt, c_1 = p_in, c_2 = p_in + v_in dt   (and the same at the end)

Each edge of the free path gets at least one knot interval (intervals in proportion to edge
length), and every Bernstein (Bezier) point of the intervals of edge ``e`` is constrained to
the convex cell of that edge (:mod:`.corridor`): linear inequalities on the control points.
By the convex-hull property the whole curve of an interval lies in its cell, so the whole
link is free, not only samples of it. Velocity, acceleration (and jerk) control points are
second-order cones ``<= v_max``, ``<= a_max`` (``<= j_max``), as in the region SOCP.

Conditioning (as :mod:`.region`): positions are scaled by ``v_max dt`` around ``p_in``, the
derivative control points are separate variables tied to the positions by sparse equality
links with O(1) coefficients, quantities fixed by the boundary conditions are not handed to
the solver. Objective: minimum jerk (or, without a jerk limit, acceleration) energy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .bspline import BEZIER_MATRIX, derivative_control_points
from .corridor import Cell
from .region import Limits
from .socp import SocpSolver, SocpStatus, default_settings

__all__ = ["CorridorSpline", "fastest_corridor_spline", "solve_corridor_spline"]

_MAX_INTERVALS = 400


@dataclass(frozen=True)
class CorridorSpline:
    """A solved link: control points (M + 3, 2) m, knot spacing dt s, duration M dt s."""

    control_points: np.ndarray
    dt: float
    duration: float
    solves: int = 1
    solve_time_s: float = 0.0


def _allocation(path: np.ndarray, intervals: int) -> np.ndarray:
    """Edge index of every knot interval: at least one per edge, the rest by edge length."""
    lengths = np.linalg.norm(np.diff(path, axis=0), axis=1)
    edges = lengths.size
    extra = max(0, intervals - edges)
    share = lengths / max(float(lengths.sum()), 1e-300) * extra
    counts = 1 + np.floor(share).astype(int)
    left = intervals - int(counts.sum())
    if left > 0:  # largest remainders first
        for k in np.argsort(-(share - np.floor(share)), kind="stable")[:left]:
            counts[k] += 1
    return np.repeat(np.arange(edges), counts)


def solve_corridor_spline(path: np.ndarray, cells: list[Cell], v_in: np.ndarray,
                          v_out: np.ndarray, limits: Limits, duration: float,
                          intervals: int) -> CorridorSpline | None:
    """The link of ``duration`` s with ``intervals`` knot intervals, or None if infeasible.

    ``path`` (m, 2) runs from ``p_in`` to ``p_out``; ``cells[e]`` is the cell of its edge e.
    """
    path = np.asarray(path, dtype=float)
    m = max(int(intervals), len(cells), 6)
    dt = duration / m
    owner = _allocation(path, m)
    p_in, p_out = path[0], path[-1]
    v_in, v_out = np.asarray(v_in, dtype=float), np.asarray(v_out, dtype=float)
    scale = limits.v_max * dt
    origin = p_in
    n_cp = m + 3
    fixed = {0: p_in - v_in * dt, 1: p_in, 2: p_in + v_in * dt,
             m: p_out - v_out * dt, m + 1: p_out, m + 2: p_out + v_out * dt}
    scaled_fixed = {k: (v - origin) / scale for k, v in fixed.items()}
    free = [k for k in range(n_cp) if k not in fixed]
    if not free:
        return None
    column = {k: 2 * i for i, k in enumerate(free)}
    n_pos = 2 * len(free)
    # velocity control points v_j = c_{j+1} - c_j (scaled), j = 0..m+1; fixed: 0, 1, m, m+1
    v_free = [j for j in range(m + 2) if j not in (0, 1, m, m + 1)]
    v_col = {j: n_pos + 2 * i for i, j in enumerate(v_free)}
    v_fixed = {0: v_in / limits.v_max, 1: v_in / limits.v_max, m: v_out / limits.v_max,
               m + 1: v_out / limits.v_max}
    n_vel = 2 * len(v_free)
    a_free = list(range(1, m))  # a_j = k_a (v_{j+1} - v_j), a_0 = a_m = 0
    a_col = {j: n_pos + n_vel + 2 * i for i, j in enumerate(a_free)}
    k_a = limits.v_max / (dt * limits.a_max)
    n_acc = 2 * len(a_free)
    has_jerk = limits.j_max is not None
    j_col = {}
    k_j = 0.0
    if has_jerk:
        assert limits.j_max is not None
        k_j = limits.a_max / (dt * limits.j_max)
        j_col = {j: n_pos + n_vel + n_acc + 2 * j for j in range(m)}
    n_var = n_pos + n_vel + n_acc + 2 * len(j_col)

    rows: list[int] = []
    cols: list[int] = []
    vals: list[float] = []
    b: list[float] = []

    def row(terms: list[tuple[int, float]], constant: float) -> None:
        """One row ``sum coeff x[col] + s = constant``."""
        r = len(b)
        for col, coeff in terms:
            rows.append(r)
            cols.append(col)
            vals.append(coeff)
        b.append(constant)

    # equality links (zero cone)
    for j in v_free:
        for d in range(2):
            terms = [(v_col[j] + d, 1.0)]
            constant = 0.0
            for k, sign in ((j + 1, -1.0), (j, 1.0)):
                if k in column:
                    terms.append((column[k] + d, sign))
                else:
                    constant -= sign * scaled_fixed[k][d]
            row(terms, constant)

    def velocity(j: int, d: int) -> tuple[list[tuple[int, float]], float]:
        if j in v_col:
            return [(v_col[j] + d, 1.0)], 0.0
        return [], float(v_fixed[j][d])

    for j in a_free:
        for d in range(2):
            terms = [(a_col[j] + d, 1.0)]
            constant = 0.0
            for k, sign in ((j + 1, -k_a), (j, k_a)):
                t, c = velocity(k, d)
                terms += [(col, sign * coeff) for col, coeff in t]
                constant -= sign * c
            row(terms, constant)
    for j in j_col:
        for d in range(2):
            terms = [(j_col[j] + d, 1.0)]
            for k, sign in ((j + 1, -k_j), (j, k_j)):
                if k in a_col:
                    terms.append((a_col[k] + d, sign))
            row(terms, 0.0)
    n_zero = len(b)
    # cells (nonneg): n . B <= (h - n . origin) / scale for the 4 Bezier points of interval j
    for j in range(m):
        cell = cells[int(owner[j])]
        for i in range(4):
            weights = BEZIER_MATRIX[i]
            for normal, offset in zip(cell.normals, cell.offsets, strict=True):
                terms = []
                constant = (float(offset) - float(normal @ origin)) / scale
                for q in range(4):
                    w = float(weights[q])
                    if w == 0.0:
                        continue
                    k = j + q
                    if k in column:
                        terms += [(column[k], w * normal[0]), (column[k] + 1, w * normal[1])]
                    else:
                        constant -= w * float(normal @ scaled_fixed[k])
                if not terms:
                    if constant < -1e-9:
                        return None
                    continue
                row(terms, constant)
    n_nonneg = len(b) - n_zero
    # cones |y| <= 1: rows [1; -y]
    n_soc = 0
    for cols_of in (v_col, a_col, j_col):
        for col in cols_of.values():
            row([], 1.0)
            row([(col, -1.0)], 0.0)
            row([(col + 1, -1.0)], 0.0)
            n_soc += 1
    A = sp.csc_matrix((vals, (rows, cols)), shape=(len(b), n_var))
    weight = np.zeros(n_var)
    energy = list(j_col.values()) if has_jerk else list(a_col.values())
    for col in energy:
        weight[col] = weight[col + 1] = 1.0 / max(1, len(energy))
    weight[:n_pos] = 1e-9  # a touch of strict convexity
    P = sp.diags(weight, format="csc")
    cones = [("zero", n_zero)] if n_zero else []
    if n_nonneg:
        cones.append(("nonneg", n_nonneg))
    cones += [("soc", 3)] * n_soc
    settings = default_settings(tol_gap_abs=1e-6, tol_gap_rel=1e-6, max_iter=200)
    solver = SocpSolver(P, np.zeros(n_var), A, np.array(b), cones, settings=settings,
                        retry_settings=default_settings(max_iter=200,
                                                        iterative_refinement_enable=True))
    result = solver.solve()
    if result.status is not SocpStatus.SOLVED or result.x is None:
        return None
    points = np.empty((n_cp, 2))
    for k, value in fixed.items():
        points[k] = value
    for k in free:
        points[k] = origin + scale * result.x[column[k]:column[k] + 2]
    # the cones and cells hold on the solver's answer to its tolerance; check the limits
    if not _within_limits(points, dt, limits):
        return None
    return CorridorSpline(points, dt, m * dt, 1, result.solve_time_s)


def _within_limits(points: np.ndarray, dt: float, limits: Limits) -> bool:
    """Derivative control points within the limits (1e-6 relative)."""
    checks = [(1, limits.v_max), (2, limits.a_max)]
    if limits.j_max is not None:
        checks.append((3, limits.j_max))
    for order, limit in checks:
        cps = derivative_control_points(points, dt, order)
        if float(np.max(np.linalg.norm(cps, axis=1))) > limit * (1.0 + 1e-6):
            return False
    return True


def fastest_corridor_spline(path: np.ndarray, cells: list[Cell], speed: float,
                            direction_in: np.ndarray, direction_out: np.ndarray,
                            limits: Limits, knot_spacing: float = 0.1,
                            rel_tol: float = 0.02) -> CorridorSpline:
    """The shortest-duration link found (to ``rel_tol``), entered and left at ``speed`` m/s.

    From the constant-speed time ``length / speed``, durations grow by 25 % until one is
    feasible, then bisection. Raises ValueError when none up to 8 times that (plus 10 s) is:
    a longer link does not help a bend too sharp for its entry or exit speed (the caller
    slows the link).
    """
    length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    v_in = speed * np.asarray(direction_in, dtype=float)
    v_out = speed * np.asarray(direction_out, dtype=float)
    solves, solve_time = 0, 0.0

    def attempt(duration: float) -> CorridorSpline | None:
        nonlocal solves, solve_time
        intervals = min(_MAX_INTERVALS, max(8, math.ceil(duration / knot_spacing)))
        solves += 1
        found = solve_corridor_spline(path, cells, v_in, v_out, limits, duration, intervals)
        if found is not None:
            solve_time += found.solve_time_s
        return found

    low = length / max(speed, 1e-9)
    duration = low
    best = attempt(duration)
    while best is None:
        low = duration
        duration *= 1.25
        if duration > 8.0 * length / max(speed, 1e-9) + 10.0:
            raise ValueError(f"no feasible link around the zones up to {duration:.3g} s "
                             f"(path {length:.3g} m at {speed:.3g} m/s)")
        best = attempt(duration)
    high = duration
    if high > low:
        while high - low > rel_tol * high:
            middle = 0.5 * (low + high)
            found = attempt(middle)
            if found is None:
                low = middle
            else:
                best, high = found, middle
    assert best is not None
    return CorridorSpline(best.control_points, best.dt, best.duration, solves, solve_time)
