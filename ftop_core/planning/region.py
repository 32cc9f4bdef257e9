"""The per-region trajectory SOCP (paper Eq. 29-30, reformulated) and the shortest-dwell search.

Inside observation region ``i`` (a disc of centre ``centre`` and radius ``r`` in the x-y plane,
metres, ENU) the trajectory is a uniform cubic B-spline with ``M`` knot intervals of
``dt = T / M`` seconds and control points ``c_0..c_{M+2}`` (:mod:`ftop_core.planning.bspline`).  The
vehicle enters at ``p_in`` with velocity ``v_in`` and leaves at ``p_out`` with ``v_out``, both
with zero acceleration (the links between regions are straight lines flown at constant velocity,
Eq. 20-22, 28c).  Those boundary conditions fix ``c_0, c_1, c_2`` and ``c_M, c_{M+1}, c_{M+2}``::

    c_1 = p_in,   c_0 = p_in - v_in dt,   c_2 = p_in + v_in dt
    c_{M+1} = p_out,  c_M = p_out - v_out dt,  c_{M+2} = p_out + v_out dt

and the free variables are ``c_3..c_{M-1}``.  Constraints, all second-order cones and all valid
for every ``t`` (not only at samples) by the convex-hull property (Sec. 5.1):

* every velocity control point ``|c_{j+1} - c_j| / dt <= v_max`` (Eq. 29c, 32);
* every acceleration control point ``<= a_max`` (Eq. 29c, 33);
* every jerk control point ``<= j_max`` when a jerk limit is given;
* every Bernstein (Bezier) point of every segment inside the disc.  This replaces Eq. 29b
  (B-spline control points in the region): the Bezier hull of a segment is tighter, and two of
  the B-spline control points lie outside the disc at entry and exit by construction.  It keeps
  the *whole* curve in the disc, so the time inside the region is the whole duration ``T``.

Objective: minimum jerk energy ``T / a_max^2 * int |jerk|^2 dt = T dt / a_max^2 sum_j |j_j|^2``
(Eq. 29a, 41-43, made dimensionless).

Conditioning: positions are translated to the disc centre and divided by ``r``; velocity,
acceleration and jerk control points are separate variables normalised by their limits and tied
to the positions by sparse equality links (Eq. 27) with O(1) coefficients, so every cone reads
``|y| <= 1`` and no row contains high-order finite differences (a direct formulation in the
positions alone fails with InsufficientProgress at M = 100-200).  Tested up to M = 200.
Quantities fixed by the boundary conditions (e.g. the entry velocity control points, which sit
exactly on ``|v| = v_max``) are checked directly and not handed to the solver, so the cone
constraints keep a strict interior.

The sparsity pattern depends only on ``(M, has_jerk)``; it is built once and cached together
with a reusable solver, and only numbers change between solves.  Rules:

* ``M`` is chosen from ``T`` by a target knot spacing (:func:`knot_count`).
* Refining ``M`` by an integer factor (knot insertion) never removes feasibility: the refined
  control points, velocity/acceleration control points and Bezier points are convex combinations
  of the coarse ones, jerk control points are repeated, and the boundary-condition pattern above
  is reproduced exactly with the finer ``dt``.  Between non-nested ``M`` (e.g. 13 and 14) this
  does not hold, so feasibility in ``T`` can jitter by a fraction of a knot.
"""

from __future__ import annotations

import bisect
import math
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp

from ftop_core.errors import PlanningError
from ftop_core.planning.bspline import BEZIER_MATRIX, bezier_points, derivative_control_points
from ftop_core.planning.socp import SocpSolver, SocpStatus, default_settings

__all__ = [
    "DwellResult",
    "HOVER_INTERVALS",
    "HoverSolution",
    "InfeasibleRegion",
    "Limits",
    "Region",
    "RegionSolution",
    "boundary_control_points",
    "duration_lower_bound",
    "congruence_key",
    "feasible_trajectory",
    "hover_halves",
    "hover_solution",
    "needs_hover",
    "knot_count",
    "shortest_feasible_dwell",
    "stopping",
    "transplant",
    "solve_region",
]

_BOUNDARY_TOL = 1e-9  # relative tolerance on quantities fixed by the boundary conditions


def _region_settings(refine: bool = False) -> object:
    """Solver settings of the region SOCPs (``refine``: those of a retry).

    Feasibility about as tight as the project's default (every answer is verified anyway),
    the duality gap looser (1e-6): the search decides feasibility and needs no optimum to
    eight digits; this saves about 15 % of the interior-point iterations. No equilibration:
    the problem is scaled by construction (every cone reads ``|y| <= 1``), and Clarabel keeps
    the first problem's equilibration through data updates, so with it a solution would
    depend on what the cached solver solved before (plans would differ in the last digits
    between processes and runs). No iterative refinement of the KKT solves at first: it took
    about half of the solve time, and on the paper scenario every answer without it was the
    same (same plans, same SOCP counts, also on odd problems: v_max 8-24, a_max 3-17.3, f_s
    0.5-4 Hz, 30-200 POIs); a numerical failure (no answer, or one that fails verification)
    is solved again with it (``refine``).
    """
    return default_settings(tol_gap_abs=1e-6, tol_gap_rel=1e-6, tol_feas=1e-9,
                            tol_infeas_abs=1e-7, tol_infeas_rel=1e-7, equilibrate_enable=False,
                            iterative_refinement_enable=refine)


_STEEPEST = 200.0  # cap on a guided search's exponent (s ~ T^-p)
MAX_INTERVALS = 2000  # knot intervals allowed when the geometry needs more than knot_count


class InfeasibleRegion(PlanningError):
    """No feasible in-region trajectory was found for POI ``poi_id``; ``reason`` says why."""

    def __init__(self, poi_id: object, reason: str) -> None:
        super().__init__(f"region of POI {poi_id!r} is infeasible: {reason}")
        self.poi_id = poi_id
        self.reason = reason

    def __reduce__(self) -> tuple:
        # picklable with its own arguments (it crosses process boundaries in plan())
        return (type(self), (self.poi_id, self.reason))


@dataclass(frozen=True)
class Limits:
    """Horizontal dynamic limits: speed [m/s], acceleration [m/s^2], optional jerk [m/s^3]."""

    v_max: float
    a_max: float
    j_max: float | None = None

    def __post_init__(self) -> None:
        for name in ("v_max", "a_max"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive")
        if self.j_max is not None and not self.j_max > 0:
            raise ValueError("j_max must be positive or None")


def _vec2(x: object, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float).reshape(-1)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite 2-vector, got {x!r}")
    return arr


@dataclass(frozen=True)
class Region:
    """A disc observation region with its entry and exit states (x-y, metres, m/s)."""

    poi_id: object
    centre: np.ndarray
    radius: float
    p_in: np.ndarray
    v_in: np.ndarray
    p_out: np.ndarray
    v_out: np.ndarray

    def __post_init__(self) -> None:
        for name in ("centre", "p_in", "v_in", "p_out", "v_out"):
            object.__setattr__(self, name, _vec2(getattr(self, name), name))
        if not self.radius > 0:
            raise ValueError("radius must be positive")


@dataclass(frozen=True)
class RegionSolution:
    """Outcome of one region SOCP.

    ``control_points`` (``(M+3, 2)``, metres) is None unless ``status`` is SOLVED; ``dt`` is the
    knot spacing [s], ``duration`` = ``M dt`` [s], ``objective`` the normalised jerk energy
    ``T / a_max^2 int |jerk|^2 dt`` (dimensionless), ``solve_time_s`` the solver wall time [s].
    """

    status: SocpStatus
    control_points: np.ndarray | None
    dt: float
    duration: float
    n_intervals: int
    solve_time_s: float
    iterations: int
    objective: float = float("nan")
    reason: str = ""

    @property
    def feasible(self) -> bool:
        """True if the status is SOLVED."""
        return self.status is SocpStatus.SOLVED


@dataclass(frozen=True)
class HoverSolution:
    """A long dwell: enter, stop at the centre, hover there, leave.

    Position, velocity and acceleration are continuous: both halves end or start at rest with
    zero acceleration. Any dwell of at least ``arrive.duration + depart.duration`` is feasible
    this way, with few knots; a single spline would need ``T |v| / r`` intervals to keep its
    boundary control points in the disc.
    """

    arrive: RegionSolution
    hover: float  # s at rest at the centre
    depart: RegionSolution
    centre: np.ndarray

    status = SocpStatus.SOLVED

    @property
    def duration(self) -> float:
        """Whole dwell, s."""
        return self.arrive.duration + self.hover + self.depart.duration

    @property
    def feasible(self) -> bool:
        """Always True (both halves are solved)."""
        return True

    @property
    def solve_time_s(self) -> float:
        """Solver time of both halves, s."""
        return self.arrive.solve_time_s + self.depart.solve_time_s


#: Above this many knot intervals a single spline is replaced by :class:`HoverSolution`.
HOVER_INTERVALS = 200


def hover_halves(region: Region, limits: Limits, *, rel_tol: float = 0.005,
                 knot_spacing: float = 0.1) -> tuple[DwellResult, DwellResult]:
    """Shortest arrival at rest at the disc centre and shortest departure from it."""
    rest = np.zeros(2)
    arrive = replace(region, p_out=region.centre, v_out=rest)
    depart = replace(region, p_in=region.centre, v_in=rest)
    t_max = 30.0 + 6.0 * (2.0 * region.radius / limits.v_max + 2.0 * max(
        stopping(float(np.linalg.norm(region.v_in)), limits)[1],
        stopping(float(np.linalg.norm(region.v_out)), limits)[1]))
    return (shortest_feasible_dwell(arrive, limits, rel_tol=rel_tol, t_max=t_max,
                                    knot_spacing=knot_spacing, hover=False),
            shortest_feasible_dwell(depart, limits, rel_tol=rel_tol, t_max=t_max,
                                    knot_spacing=knot_spacing, hover=False))


def hover_solution(region: Region, halves: tuple[DwellResult, DwellResult],
                   duration: float) -> HoverSolution | None:
    """The dwell ``duration`` s as arrive + hover + depart, or None if it is too short."""
    arrive, depart = halves[0].solution, halves[1].solution
    hover = duration - arrive.duration - depart.duration
    if hover < 0.0:
        return None
    return HoverSolution(arrive, hover, depart, region.centre.copy())


def needs_hover(region: Region, duration: float) -> bool:
    """True when one spline over ``duration`` s would need more than ``HOVER_INTERVALS``."""
    speed = max(float(np.linalg.norm(region.v_in)), float(np.linalg.norm(region.v_out)))
    return speed > 0.0 and duration * speed / region.radius > HOVER_INTERVALS


@dataclass(frozen=True)
class DwellResult:
    """Result of :func:`shortest_feasible_dwell`: the solution, SOCP solves and solver time [s]."""

    solution: RegionSolution | HoverSolution
    n_solves: int
    solver_time_s: float
    lower_bound: float = float("nan")
    trace: tuple[tuple[float, str], ...] = field(default=(), repr=False)
    exponent: float = float("nan")  # p of the margin s ~ T^-p near the answer, if measured
    #: Estimate of the shortest feasible duration itself [s]: the answer is the feasible end
    #: of the final bracket, up to ``rel_tol`` above it (the s = 1 crossing interpolated in
    #: the bracket where both margins are known, else its geometric middle; the answer where
    #: there is no bracket). A neighbour's guess aims at this, not at the answer.
    root: float = float("nan")


#: Knot-interval counts used (about 10 % apart above 14): every count is rounded up to one of
#: these, so that a plan needs few distinct problem templates (each costs a few ms to build).
KNOT_LADDER = (8, 9, 10, 11, 12, 13, 14, 16, 18, 20, 22, 24, 27, 30, 33, 36, 40, 44, 48, 53,
               58, 64, 70, 77, 85, 93, 102, 112, 123, 135, 148, 163, 180, 200)


def knot_count(duration: float, knot_spacing: float = 0.1, m_min: int = 8, m_max: int = 200) -> int:
    """Knot intervals ``M``: ``clamp(ceil(T / knot_spacing), m_min, m_max)`` on the ladder.

    Rounded up to :data:`KNOT_LADDER`, so the spacing is at most ``knot_spacing`` up to ``m_max``.
    """
    if not duration > 0:
        raise ValueError("duration must be positive")
    m = int(min(max(math.ceil(duration / knot_spacing - 1e-9), m_min), m_max))
    index = bisect.bisect_left(KNOT_LADDER, m)
    return min(KNOT_LADDER[index], m_max) if index < len(KNOT_LADDER) else m


def boundary_control_points(region: Region, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """First and last three control points (``(3, 2)`` each, metres) fixed by the boundary.

    They encode the entry/exit position, velocity and zero acceleration for knot spacing
    ``dt`` [s] (Eq. 28c).
    """
    first = np.stack([region.p_in - region.v_in * dt, region.p_in, region.p_in + region.v_in * dt])
    last = np.stack(
        [region.p_out - region.v_out * dt, region.p_out, region.p_out + region.v_out * dt]
    )
    return first, last


def duration_lower_bound(region: Region, limits: Limits, t_min: float = 0.0) -> float:
    """Physical lower bound on the in-region duration [s].

    ``max(t_min, |p_out - p_in| / v_max, |v_out - v_in| / a_max)``.
    """
    return max(
        float(t_min),
        float(np.linalg.norm(region.p_out - region.p_in)) / limits.v_max,
        float(np.linalg.norm(region.v_out - region.v_in)) / limits.a_max,
    )


# ----------------------------------------------------------------------------------------------
# Problem template (sparsity pattern), cached per (M, has_jerk)
# ----------------------------------------------------------------------------------------------

_KIND_POS, _KIND_VEL, _KIND_ACC, _KIND_JERK = 0, 1, 2, 3
_TAG_CONST, _TAG_ALPHA, _TAG_BETA, _TAG_GAMMA = 0, 1, 2, 3


@dataclass
class _Template:
    """Sparsity pattern of the lifted region SOCP for one ``(M, has_jerk)``.

    Variables (2-D points, x/y interleaved): free scaled positions ``P_3..P_{M-1}``, normalised
    velocity cps ``V_0..V_{M+1}``, acceleration cps ``A_0..A_M`` and jerk cps ``J_0..J_{M-1}``.
    """

    m: int
    has_jerk: bool
    n_var: int
    a_base: np.ndarray  # CSC data of A with the tagged entries at unit magnitude
    a_tag: np.ndarray  # which of alpha/beta/gamma multiplies each CSC entry
    b_head: np.ndarray  # constant part of b (1 on cone heads)
    b_fixed: sp.csr_matrix  # d b / d(12 fixed scaled values)
    fixed_check: sp.csr_matrix  # Bezier points and velocity cps that depend on fixed values only
    fixed_check_kind: np.ndarray
    jerk_cols: np.ndarray  # variable indices of J (for the objective)
    p_cols: np.ndarray  # variable indices of the free positions
    solver: SocpSolver


def _stencil(rows: int, n_cp: int, coeffs: np.ndarray) -> sp.csr_matrix:
    """Row ``k`` has ``coeffs`` at columns ``k..k+len(coeffs)-1``."""
    w = len(coeffs)
    r = np.repeat(np.arange(rows), w)
    c = (np.arange(rows)[:, None] + np.arange(w)[None, :]).ravel()
    return sp.csr_matrix((np.tile(coeffs, rows), (r, c)), shape=(rows, n_cp))


def _bezier_stencil(m: int) -> sp.csr_matrix:
    """Unique Bezier points of the M segments: b0, b1, b2 of each segment plus the final b3."""
    rows, cols, vals = [], [], []
    k = 0
    for j in range(m):
        for i in range(3):
            for w in range(4):
                if BEZIER_MATRIX[i, w] != 0.0:
                    rows.append(k)
                    cols.append(j + w)
                    vals.append(BEZIER_MATRIX[i, w])
            k += 1
    for w in range(4):
        if BEZIER_MATRIX[3, w] != 0.0:
            rows.append(k)
            cols.append(m - 1 + w)
            vals.append(BEZIER_MATRIX[3, w])
    return sp.csr_matrix((vals, (rows, cols)), shape=(3 * m + 1, m + 3))


class _Builder:
    """Accumulates point-level rows (each expanded to an x and a y row) in COO form."""

    def __init__(self) -> None:
        self.rows: list[int] = []
        self.cols: list[int] = []
        self.vals: list[float] = []
        self.tags: list[int] = []
        self.fix_rows: list[int] = []
        self.fix_cols: list[int] = []
        self.fix_vals: list[float] = []
        self.b_head: list[float] = []
        self.n_rows = 0

    def point_row(
        self, terms: list[tuple[int, float, int]], fixed: list[tuple[int, float]]
    ) -> None:
        """Two scalar rows ``sum coeff * var_point = b`` with ``b = sum f_coeff * fixed_point``.

        ``terms``: (variable point index, coefficient, tag); ``fixed``: (fixed point index 0..5,
        coefficient of its value in b).
        """
        for d in range(2):
            row = self.n_rows + d
            for col, val, tag in terms:
                self.rows.append(row)
                self.cols.append(2 * col + d)
                self.vals.append(val)
                self.tags.append(tag)
            for fcol, fval in fixed:
                self.fix_rows.append(row)
                self.fix_cols.append(2 * fcol + d)
                self.fix_vals.append(fval)
            self.b_head.append(0.0)
        self.n_rows += 2

    def head_row(self, scale_col: int | None = None) -> None:
        """Cone head ``1`` (``b = 1``), or the variable ``scale_col`` (the margin problem)."""
        if scale_col is None:
            self.b_head.append(1.0)
        else:
            self.rows.append(self.n_rows)
            self.cols.append(scale_col)
            self.vals.append(-1.0)
            self.tags.append(_TAG_CONST)
            self.b_head.append(0.0)
        self.n_rows += 1


#: Templates kept, counted in knot intervals M: a template's memory, mostly the native workspace
#: of its clarabel solver after a solve, is about 19 KB per interval, so this bound holds ~40 MB
#: at most. (A count bound, lru_cache(256), let a long-running process such as planner_node grow
#: by hundreds of MB as new problems brought new M; one paper-scenario plan of 80 or 320 POIs
#: uses templates of 200-300 intervals in all.)
TEMPLATE_CACHE_INTERVALS = 2_000
_TEMPLATES: OrderedDict[tuple[int, bool, bool], _Template] = OrderedDict()


def _template(m: int, has_jerk: bool, margin: bool = False) -> _Template:
    """The template of ``(m, has_jerk, margin)``, from a size-bounded least-recently-used cache."""
    key = (int(m), bool(has_jerk), bool(margin))
    template = _TEMPLATES.get(key)
    if template is None:
        template = _build_template(*key)
        _TEMPLATES[key] = template
        while sum(k[0] for k in _TEMPLATES) > TEMPLATE_CACHE_INTERVALS and len(_TEMPLATES) > 1:
            _TEMPLATES.popitem(last=False)
    else:
        _TEMPLATES.move_to_end(key)
    return template


def _build_template(m: int, has_jerk: bool, margin: bool = False) -> _Template:
    if m < 4:
        raise ValueError(f"need at least 4 knot intervals, got {m}")
    fixed_index = {0: 0, 1: 1, 2: 2, m: 3, m + 1: 4, m + 2: 5}
    n_p, n_v, n_a, n_j = m - 3, m + 2, m + 1, m
    o_v, o_a, o_j = n_p, n_p + n_v, n_p + n_v + n_a
    n_points = o_j + n_j

    def pos_terms(cp: int, coeff: float) -> tuple[list, list]:
        """Split ``coeff * P_cp`` into a variable term or a (negated, moved to b) fixed term."""
        if cp in fixed_index:
            return [], [(fixed_index[cp], -coeff)]
        return [(cp - 3, coeff, _TAG_CONST)], []

    bld = _Builder()
    cones: list[tuple[str, int]] = []
    # Equality links (Eq. 27): P_{k+1} - P_k - alpha V_k = 0, V_{k+1} - V_k - beta A_k = 0,
    # A_{k+1} - A_k - gamma J_k = 0, all in scaled units.
    n_eq_points = 0
    for k in range(n_v):
        t1, f1 = pos_terms(k + 1, 1.0)
        t0, f0 = pos_terms(k, -1.0)
        bld.point_row(t1 + t0 + [(o_v + k, -1.0, _TAG_ALPHA)], f1 + f0)
        n_eq_points += 1
    for k in range(n_a):
        bld.point_row(
            [
                (o_v + k + 1, 1.0, _TAG_CONST),
                (o_v + k, -1.0, _TAG_CONST),
                (o_a + k, -1.0, _TAG_BETA),
            ],
            [],
        )
        n_eq_points += 1
    for k in range(n_j):
        bld.point_row(
            [
                (o_a + k + 1, 1.0, _TAG_CONST),
                (o_a + k, -1.0, _TAG_CONST),
                (o_j + k, -1.0, _TAG_GAMMA),
            ],
            [],
        )
        n_eq_points += 1
    cones.append(("zero", 2 * n_eq_points))

    # Cones |y| <= 1 written as s = (1, y) = b - A x, i.e. A = -(dy/dx), b = (1, y_fixed).
    scale_col = 2 * n_points if margin else None

    def cone(terms: list[tuple[int, float]], fixed: list[tuple[int, float]],
             scaled: bool = False) -> None:
        bld.head_row(scale_col if scaled else None)
        bld.point_row([(c, -v, _TAG_CONST) for c, v in terms], fixed)
        cones.append(("soc", 3))

    check_rows: list[np.ndarray] = []
    check_kind: list[int] = []
    bez = _bezier_stencil(m)
    for i in range(bez.shape[0]):
        lo, hi = bez.indptr[i], bez.indptr[i + 1]
        cps, coeffs = bez.indices[lo:hi], bez.data[lo:hi]
        terms, fixed = [], []
        for cp, cf in zip(cps, coeffs, strict=True):
            if cp in fixed_index:
                fixed.append((fixed_index[cp], cf))
            else:
                terms.append((cp - 3, cf))
        if terms:
            cone(terms, fixed)
        else:
            row = np.zeros(6)
            for fc, fv in fixed:
                row[fc] += fv
            check_rows.append(row)
            check_kind.append(_KIND_POS)
    for k in range(n_v):
        if k in (0, 1, m, m + 1):  # fixed by the boundary conditions: checked directly
            row = np.zeros(6)
            row[fixed_index[k + 1]] += 1.0
            row[fixed_index[k]] -= 1.0
            check_rows.append(row)
            check_kind.append(_KIND_VEL)
        else:
            cone([(o_v + k, 1.0)], [])
    for k in range(1, m):  # A_0 = A_M = 0 by the boundary conditions
        cone([(o_a + k, 1.0)], [], scaled=True)
    if has_jerk:
        for k in range(n_j):
            cone([(o_j + k, 1.0)], [], scaled=True)

    n_var = 2 * n_points + (1 if margin else 0)
    nnz = len(bld.vals)
    coo = sp.coo_matrix(
        (np.arange(1, nnz + 1, dtype=float), (bld.rows, bld.cols)), shape=(bld.n_rows, n_var)
    )
    a_ids = coo.tocsc()
    a_ids.sort_indices()
    perm = a_ids.data.astype(int) - 1
    a_base = np.asarray(bld.vals)[perm]
    a_tag = np.asarray(bld.tags)[perm]
    a_pattern = sp.csc_matrix((a_base, a_ids.indices, a_ids.indptr), shape=a_ids.shape)
    b_fixed = sp.csr_matrix((bld.fix_vals, (bld.fix_rows, bld.fix_cols)), shape=(bld.n_rows, 12))
    fixed_check = sp.csr_matrix(np.kron(np.array(check_rows), np.eye(2)))

    jerk_cols = 2 * o_j + np.arange(2 * n_j)
    p_diag = np.zeros(n_var)
    q = np.zeros(n_var)
    if margin:
        q[scale_col] = 1.0
    else:
        p_diag[jerk_cols] = 1.0
    solver = SocpSolver(
        sp.diags(p_diag, format="csc"), q, a_pattern, np.asarray(bld.b_head), cones,
        settings=_region_settings(), retry_settings=_region_settings(refine=True),
    )
    return _Template(
        m=m,
        has_jerk=has_jerk,
        n_var=n_var,
        a_base=a_base,
        a_tag=a_tag,
        b_head=np.asarray(bld.b_head),
        b_fixed=b_fixed,
        fixed_check=fixed_check,
        fixed_check_kind=np.asarray(check_kind, dtype=int),
        jerk_cols=jerk_cols,
        p_cols=np.arange(2 * n_p),
        solver=solver,
    )


def _max_violation(cps: np.ndarray, region: Region, limits: Limits, dt: float) -> float:
    """Largest relative violation of the hull constraints by the control points ``cps`` [m]."""
    viol = np.linalg.norm(bezier_points(cps) - region.centre, axis=2).max() / region.radius
    vel = np.linalg.norm(derivative_control_points(cps, dt, 1), axis=1).max() / limits.v_max
    acc = np.linalg.norm(derivative_control_points(cps, dt, 2), axis=1).max() / limits.a_max
    worst = max(viol, vel, acc)
    if limits.j_max is not None:
        jerk = np.linalg.norm(derivative_control_points(cps, dt, 3), axis=1).max() / limits.j_max
        worst = max(worst, jerk)
    return float(worst - 1.0)


@dataclass(frozen=True)
class _Setup:
    """Numbers of one region problem at one duration (shared by both SOCPs)."""

    m: int
    dt: float
    tpl: _Template
    first: np.ndarray
    last: np.ndarray
    a_data: np.ndarray
    b: np.ndarray
    gamma: float
    reason: str  # non-empty: the boundary conditions alone violate a limit


def default_intervals(region: Region, duration: float, knot_spacing: float = 0.1) -> int:
    """Knot intervals for ``duration``: :func:`knot_count`, more when the disc is small.

    The boundary control points sit ``|v| dt`` from the entry/exit point: keeping that within
    the radius keeps long dwells in small discs feasible (up to ``MAX_INTERVALS``).
    """
    m = knot_count(duration, knot_spacing)
    speed = max(float(np.linalg.norm(region.v_in)), float(np.linalg.norm(region.v_out)))
    if speed > 0:
        m = max(m, min(math.ceil(duration * speed / region.radius - 1e-9), MAX_INTERVALS))
    return m


def _setup(region: Region, limits: Limits, duration: float, m: int, margin: bool) -> _Setup:
    has_jerk = limits.j_max is not None
    tpl = _template(m, has_jerk, margin)
    dt = duration / m
    r = region.radius
    first, last = boundary_control_points(region, dt)
    fixed = ((np.concatenate([first, last]) - region.centre) / r).ravel()  # 12 scaled values
    # Quantities fixed by the boundary conditions alone (kept out of the solver).
    vals = np.linalg.norm((tpl.fixed_check @ fixed).reshape(-1, 2), axis=1)
    bound = np.where(tpl.fixed_check_kind == _KIND_VEL, dt * limits.v_max / r, 1.0)
    ratio = vals / bound
    reason = ""
    if ratio.size and ratio.max() > 1.0 + _BOUNDARY_TOL:
        bad = int(np.argmax(ratio))
        what = "velocity" if tpl.fixed_check_kind[bad] == _KIND_VEL else "position (disc)"
        reason = f"boundary conditions alone violate the {what} limit (ratio {ratio[bad]:.6g})"
    # Scaled link coefficients: alpha = dt v_max / r, beta = dt a_max / v_max and
    # gamma = dt j_max / a_max (jerk cps normalised by j_max) or 1 (normalised by a_max / dt).
    alpha = dt * limits.v_max / r
    beta = dt * limits.a_max / limits.v_max
    gamma = dt * limits.j_max / limits.a_max if has_jerk else 1.0
    factors = np.array([1.0, alpha, beta, gamma])
    a_data = tpl.a_base * factors[tpl.a_tag]
    b = tpl.b_head + tpl.b_fixed @ fixed
    return _Setup(m, dt, tpl, first, last, a_data, b, gamma, reason)


def solve_region(
    region: Region,
    limits: Limits,
    duration: float,
    n_intervals: int | None = None,
    *,
    knot_spacing: float = 0.1,
    check_tol: float = 1e-6,
) -> RegionSolution:
    """Solve the minimum-jerk region SOCP for in-region duration ``duration`` [s].

    ``n_intervals`` (``M >= 4``) defaults to :func:`default_intervals`.  Returns a
    :class:`RegionSolution`; status INFEASIBLE also covers boundary conditions that violate the
    limits by themselves (e.g. ``|v_in| > v_max``), with a ``reason``.  A solver answer is
    accepted only if the returned control points satisfy every hull constraint (Bezier points in
    the disc, velocity/acceleration/jerk control points within the limits) to a relative
    ``check_tol``; otherwise the status is NUMERICAL_FAILURE.
    """
    if not duration > 0:
        raise ValueError("duration must be positive")
    m = default_intervals(region, duration, knot_spacing) if n_intervals is None else int(
        n_intervals)
    setup = _setup(region, limits, duration, m, margin=False)
    dt = setup.dt

    def fail(status: SocpStatus, reason: str, t: float = 0.0, it: int = 0) -> RegionSolution:
        return RegionSolution(status, None, dt, duration, m, t, it, reason=reason)

    if setup.reason:
        return fail(SocpStatus.INFEASIBLE, setup.reason)
    # Objective T/a_max^2 * int |jerk|^2 dt = T dt / a_max^2 * sum |j_ref J_k|^2 = M gamma^2 sum J^2
    weight = m * setup.gamma**2
    tpl = setup.tpl
    p_data = np.full(tpl.jerk_cols.size, 2.0 * weight)
    tpl.solver.update(P_data=p_data, A_data=setup.a_data, b=setup.b)
    res = tpl.solver.solve()
    if res.status is not SocpStatus.SOLVED:
        return fail(res.status, f"solver status {res.raw_status}", res.solve_time_s, res.iterations)
    cps = _control_points(setup, res.x, region)
    viol = _max_violation(cps, region, limits, dt)
    if viol > check_tol:
        return fail(
            SocpStatus.NUMERICAL_FAILURE,
            f"solution violates a constraint by {viol:.3g} (relative)",
            res.solve_time_s,
            res.iterations,
        )
    return RegionSolution(
        SocpStatus.SOLVED, cps, dt, duration, m, res.solve_time_s, res.iterations,
        objective=res.objective,
    )


def feasible_trajectory(region: Region, limits: Limits, duration: float, *,
                        knot_spacing: float = 0.1) -> RegionSolution:
    """:func:`solve_region`, or the margin SOCP's trajectory when that fails numerically.

    Near the edge of feasibility (or with many knots) the minimum-jerk SOCP can stall where
    the minimum-acceleration one (:func:`_margin`) still certifies a feasible trajectory.
    """
    solution = solve_region(region, limits, duration, knot_spacing=knot_spacing)
    if solution.feasible or solution.status is SocpStatus.INFEASIBLE and solution.iterations == 0:
        return solution
    fallback = _margin(region, limits, duration, default_intervals(region, duration, knot_spacing))
    if fallback.solution is not None:
        return replace(fallback.solution, solve_time_s=solution.solve_time_s
                       + fallback.solve_time_s)
    return solution


def _frame(region: Region) -> tuple[np.ndarray, float]:
    """(rotation into the region's own frame, turn angle in rad).

    In its frame the region is entered along +x and turns to +y: regions with equal radius,
    speeds and turn are congruent.
    """
    direction = region.v_in if np.any(region.v_in) else region.centre - region.p_in
    if not np.any(direction):
        direction = np.array([1.0, 0.0])
    u = direction / np.linalg.norm(direction)
    rotation = np.array([[u[0], u[1]], [-u[1], u[0]]])
    out = rotation @ (region.p_out - region.centre)
    if out[1] < 0.0:  # mirror so that every turn is to the left
        rotation = np.array([[1.0, 0.0], [0.0, -1.0]]) @ rotation
    outgoing = region.v_out if np.any(region.v_out) else region.p_out - region.centre
    cos = float(np.clip(u @ outgoing / max(np.linalg.norm(outgoing), 1e-300), -1.0, 1.0))
    return rotation, math.acos(cos)


def congruence_key(region: Region, t_min: float) -> tuple:
    """Equal for regions whose dwell problems are the same up to a rigid motion."""
    _, turn = _frame(region)
    rounded = round(turn, 10)
    return (region.radius, float(np.linalg.norm(region.v_in)), float(np.linalg.norm(region.v_out)),
            float(np.linalg.norm(region.p_out - region.p_in)), rounded, t_min)


def transplant(solution: RegionSolution | HoverSolution, source: Region, target: Region,
               limits: Limits, check_tol: float = 1e-6) -> RegionSolution | HoverSolution | None:
    """``source``'s trajectory moved onto the congruent ``target`` (rotation, mirror, shift).

    The six boundary control points are set from ``target`` exactly; the result is checked
    against every hull constraint again (None if it fails).
    """
    to_source, _ = _frame(source)
    to_target, _ = _frame(target)
    motion = to_target.T @ to_source  # source frame -> target frame

    def moved(part: RegionSolution, part_source: Region, part_target: Region
              ) -> RegionSolution | None:
        points = (part.control_points - part_source.centre) @ motion.T + part_target.centre
        first, last = boundary_control_points(part_target, part.dt)
        points[:3], points[-3:] = first, last
        if _max_violation(points, part_target, limits, part.dt) > check_tol:
            return None
        return replace(part, control_points=points, solve_time_s=0.0)

    if isinstance(solution, HoverSolution):
        rest = np.zeros(2)
        arrive = moved(solution.arrive, replace(source, p_out=source.centre, v_out=rest),
                       replace(target, p_out=target.centre, v_out=rest))
        depart = moved(solution.depart, replace(source, p_in=source.centre, v_in=rest),
                       replace(target, p_in=target.centre, v_in=rest))
        if arrive is None or depart is None:
            return None
        return HoverSolution(arrive, solution.hover, depart, target.centre.copy())
    return moved(solution, source, target)


def _control_points(setup: _Setup, x: np.ndarray, region: Region) -> np.ndarray:
    free = x[setup.tpl.p_cols].reshape(-1, 2)
    return np.concatenate([setup.first, free * region.radius + region.centre, setup.last])


@dataclass(frozen=True)
class _Margin:
    """Outcome of the margin SOCP at one duration.

    ``scale`` is the smallest factor by which the acceleration (and jerk) limits could be
    multiplied and the duration still be feasible (``inf`` when no factor makes it feasible, e.g.
    the disc or the speed limit alone forbid it); the duration is feasible iff ``scale <= 1``.
    ``solution`` is the margin SOCP's own trajectory when it is feasible (else None).
    """

    scale: float
    solution: RegionSolution | None
    solve_time_s: float


def _margin(region: Region, limits: Limits, duration: float, m: int,
            check_tol: float = 1e-6) -> _Margin:
    """Minimise the acceleration/jerk limit scale at ``duration`` (a feasibility margin).

    Same constraints as :func:`solve_region` except that every acceleration (and jerk) cone
    reads ``|y| <= s`` with a variable ``s`` that is minimised; the speed and disc cones stay.
    The problem is feasible whenever the speed and disc constraints can hold at all, so it
    needs no infeasibility certificate, and ``s`` tells how far from feasible ``duration`` is:
    acceleration scales like ``1 / T^2`` for a time-scaled path, which guides the search.
    """
    setup = _setup(region, limits, duration, m, margin=True)
    if setup.reason:
        return _Margin(math.inf, None, 0.0)
    tpl = setup.tpl
    tpl.solver.update(A_data=setup.a_data, b=setup.b)
    res = tpl.solver.solve()
    if res.status is not SocpStatus.SOLVED:
        return _Margin(math.inf, None, res.solve_time_s)
    scale = float(res.x[-1])
    solution = None
    if scale <= 1.0:
        cps = _control_points(setup, res.x, region)
        if _max_violation(cps, region, limits, setup.dt) <= check_tol:
            solution = RegionSolution(SocpStatus.SOLVED, cps, setup.dt, duration, m,
                                      res.solve_time_s, res.iterations)
        else:
            scale = max(scale, 1.0 + 1e-9)  # not verified: count it as infeasible
    return _Margin(scale, solution, res.solve_time_s)


# ----------------------------------------------------------------------------------------------
# Search for the shortest feasible duration
# ----------------------------------------------------------------------------------------------


def _reach(region: Region, point: np.ndarray, direction: np.ndarray) -> float:
    """Distance from ``point`` along the unit ``direction`` to the far side of the disc (m)."""
    offset = region.centre - point
    along = float(offset @ direction)
    across2 = float(offset @ offset) - along * along
    return along + math.sqrt(max(region.radius**2 - across2, 0.0))


def stopping(speed: float, limits: Limits) -> tuple[float, float]:
    """(shortest distance m, its time s) to stop from ``speed`` m/s along a line.

    Starting with zero acceleration (the boundary state of every region), with
    ``|a| <= a_max`` and, if given, ``|jerk| <= j_max``: the time-optimal profile ramps the
    deceleration up and down symmetrically, so the distance is ``speed T / 2``.
    """
    a = limits.a_max
    if limits.j_max is None:
        duration = speed / a
    else:
        j = limits.j_max
        duration = 2.0 * math.sqrt(speed / j) if speed <= a * a / j else speed / a + a / j
    return 0.5 * speed * duration, duration


def _hardest_braking_distance(speed: float, limits: Limits, duration: float) -> float:
    """Distance (m) in ``duration`` s under the hardest deceleration, stopped at speed 0.

    From zero acceleration, ``a(t) = max(-j t, -a_max)`` (or ``-a_max`` without a jerk limit)
    is the pointwise lowest acceleration, so its speed and distance are lower bounds for any
    admissible motion as long as its speed is positive.
    """
    a = limits.a_max
    j = limits.j_max
    ramp = 0.0 if j is None else a / j
    lost = 0.0 if j is None else 0.5 * j * ramp * ramp  # speed lost during the ramp
    if j is not None and speed <= lost:  # stops during the ramp
        t = min(duration, math.sqrt(2.0 * speed / j))
        return speed * t - j * t**3 / 6.0
    x_ramp = 0.0 if j is None else speed * ramp - j * ramp**3 / 6.0
    v_ramp = speed - lost
    t = min(max(duration - ramp, 0.0), v_ramp / a)
    if j is not None and duration <= ramp:
        return speed * duration - j * duration**3 / 6.0
    return x_ramp + v_ramp * t - 0.5 * a * t * t


def dwell_impossible_reason(region: Region, limits: Limits, t_min: float) -> str | None:
    """Why no trajectory can stay ``>= t_min`` s in the disc, or None if that may be possible.

    Necessary condition, exact for the motion along the entry direction u (the components of
    acceleration and jerk along u are within the limits too): with speed s along u, the
    vehicle travels at least :func:`stopping` distance before its speed along u reaches zero,
    and at least the distance of the hardest braking (``s T - a_max T^2 / 2`` without a jerk
    limit) in ``T``. Both must fit in the disc's extent along u; when the other end's velocity
    has no positive component along u (a turn of 90 degrees or more) the speed along u must
    reach zero inside, so the stopping distance alone must fit. The same holds backwards in
    time for the exit. Any duration is at least :func:`duration_lower_bound` (e.g. the turn
    ``|v_out - v_in| / a``).
    """
    a = limits.a_max
    t_min = duration_lower_bound(region, limits, t_min)
    for point, velocity, other, when in ((region.p_in, region.v_in, region.v_out, "entering"),
                                         (region.p_out, -region.v_out, -region.v_in, "leaving")):
        speed = float(np.linalg.norm(velocity))
        if speed == 0.0:
            continue
        reach = _reach(region, point, velocity / speed)
        braking, _ = stopping(speed, limits)
        if braking <= reach * (1.0 + 1e-9):
            continue
        # passing through without stopping along u works only if the other end does not
        # move back along u (a turn of 90 degrees or more has to stop along u inside)
        turns_back = float(other @ velocity) <= 0.0
        if not turns_back and _hardest_braking_distance(speed, limits, t_min) <= reach * (
                1.0 + 1e-9):
            continue
        jerk = f", j_max {limits.j_max:g} m/s^3" if limits.j_max is not None else ""
        why = ("it turns by 90 degrees or more, so it has to stop along that direction"
               if turns_back else f"it cannot stay inside for {t_min:g} s without stopping")
        return (f"{when} at {speed:g} m/s the vehicle needs {braking:.3g} m to stop "
                f"(a_max {a:g} m/s^2{jerk}) but the disc extends {reach:.3g} m, and {why}")
    return None


def shortest_feasible_dwell(
    region: Region,
    limits: Limits,
    t_min: float = 0.0,
    *,
    growth: float = 1.25,
    rel_tol: float = 0.005,
    t_max: float = 30.0,
    knot_spacing: float = 0.1,
    guess: tuple[float, float] | None = None,
    hover: bool = True,
    tick: Callable[[], None] | None = None,
) -> DwellResult:
    """Shortest feasible in-region duration ``T >= t_min`` [s] and its trajectory.

    Feasibility in ``T`` is not an interval at high speed (a fast straight pass is feasible for
    ``T`` just above ``2 r / v_max``, then infeasible because the vehicle can neither slow down
    nor turn inside the disc, then feasible again), so the search goes upward from the physical
    lower bound :func:`duration_lower_bound` and stops at the first feasible duration it meets:

    1. At the lower bound (or at ``t_min`` when the observations ask for more): the minimum-jerk
       SOCP when ``t_min`` dominates (usually feasible there), else the margin SOCP.
    2. Upward, guided by the margin ``s(T)`` (the factor on the acceleration/jerk limits that
       would make ``T`` feasible; feasible iff ``s <= 1``): a time-scaled path needs
       acceleration ``~ 1 / T^2``, so ``T s(T)`` (an exponent of 1, which overshoots) is the next
       trial; where even unlimited acceleration cannot do it (``s = inf``) the step is
       ``growth``.
    3. Between the last infeasible and the first feasible trial: interpolation of ``log s``
       against ``log T`` (bisection where a margin is infinite) until the bracket is narrower
       than ``rel_tol`` of its upper end; then one minimum-jerk solve at the upper end (the
       margin SOCP's own trajectory if that fails; that trajectory itself when its margin is
       within 5 % of the limits, where the feasible set is small and both nearly coincide).
       A trial that closes the bracket whatever its outcome is that minimum-jerk SOCP itself
       (feasible exactly where the margin SOCP's ``s <= 1``): when feasible it is the answer.

    Long dwells (one spline would need more than ``HOVER_INTERVALS`` intervals) become a
    :class:`HoverSolution` when ``hover``: stop at the centre, hover, leave. ``tick`` (no
    arguments) is called after every SOCP; it may raise to stop the search.

    ``guess = (T, p)`` (e.g. from solved regions of the same size and speeds with similar
    turns: their shortest dwell :attr:`DwellResult.root`, interpolated, and margin exponent
    ``s ~ T^-p``) starts the search at ``T`` instead of the lower bound and steps with ``p``
    (up to 200: nearly straight passes are that steep): its first trial, just above ``T``, is
    the minimum-jerk SOCP, so a good guess takes 2 SOCPs (that one and an infeasible margin
    trial just below; ``benchmarks/bench_plan.py`` prints 2.4-2.7 SOCPs per region over
    whole paper-scenario plans, unguided searches included); a guess within ``rel_tol`` of
    the lower bound takes one (a feasible trial at the top of that window).
    Islands below the guess are not looked for. Feasible islands skipped by a step can be
    missed. A numerical failure counts as infeasible. ``trace`` lists ``(T, "solved" |
    "infeasible" | ...)`` of every SOCP (margin SOCPs by ``s <= 1``). If no ``T <= t_max`` is
    feasible, raises :class:`InfeasibleRegion`.
    """
    if not growth > 1.0 or not 0.0 < rel_tol < 1.0:
        raise ValueError("need growth > 1 and 0 < rel_tol < 1")
    impossible = dwell_impossible_reason(region, limits, t_min)
    if impossible is not None:
        raise InfeasibleRegion(region.poi_id, impossible)
    physical = duration_lower_bound(region, limits)
    t_lb = max(duration_lower_bound(region, limits, t_min), 1e-3)
    n_solves = 0
    solver_time = 0.0
    trace: list[tuple[float, str]] = []

    def exact(duration: float) -> RegionSolution:
        nonlocal n_solves, solver_time
        if tick is not None:
            tick()
        sol = solve_region(region, limits, duration, knot_spacing=knot_spacing)
        n_solves += 1
        solver_time += sol.solve_time_s
        trace.append((duration, sol.status.value))
        return sol

    def margin(duration: float) -> _Margin:
        nonlocal n_solves, solver_time
        if tick is not None:
            tick()
        result = _margin(region, limits, duration,
                         default_intervals(region, duration, knot_spacing))
        n_solves += 1
        solver_time += result.solve_time_s
        trace.append((duration, "solved" if result.scale <= 1.0 else "infeasible"))
        return result

    def done(solution: RegionSolution) -> DwellResult:
        exponent = float("nan")
        margins = (lo is not None and hi is not None and math.isfinite(lo[1]) and hi[1] > 0.0
                   and lo[1] > hi[1] and hi[0] > lo[0])
        if margins:
            exponent = math.log(lo[1] / hi[1]) / math.log(hi[0] / lo[0])
        if not math.isfinite(exponent) and guess is not None:
            exponent = guess[1]  # no bracket of two margins: the neighbour's exponent
        answer = solution.duration
        # the bracket below the answer: the largest infeasible trial, else the lower bound
        # (nothing below it is feasible) when the answer is within the tolerance of it
        low = lo[0] if lo is not None and lo[0] < answer else (
            t_lb if answer <= t_lb * (1.0 + rel_tol) else answer)
        root = math.sqrt(low * answer)
        if margins and hi is not None and abs(hi[0] - answer) <= 1e-12 * answer:
            assert lo is not None
            fraction = math.log(lo[1]) / (math.log(lo[1]) - math.log(hi[1]))
            root = math.exp(math.log(lo[0]) + fraction * math.log(hi[0] / lo[0]))
        return DwellResult(solution, n_solves, solver_time, t_lb, tuple(trace), exponent,
                           min(max(root, low), answer))

    lo: tuple[float, float] | None = None  # (T, s) of the largest infeasible trial so far
    hi: tuple[float, float, RegionSolution] | None = None  # smallest feasible trial

    halves: tuple[DwellResult, DwellResult] | None = None

    def hovering(duration: float) -> DwellResult | None:
        """A hover solution of at least ``duration`` (and ``t_lb``) s, if it is shorter."""
        nonlocal halves, n_solves, solver_time
        if halves is None:
            halves = hover_halves(region, limits, rel_tol=rel_tol, knot_spacing=knot_spacing)
            n_solves += halves[0].n_solves + halves[1].n_solves
            solver_time += halves[0].solver_time_s + halves[1].solver_time_s
        shortest = halves[0].solution.duration + halves[1].solution.duration
        solution = hover_solution(region, halves, max(duration, t_lb, shortest))
        return None if solution is None else done(solution)  # type: ignore[arg-type]

    if hover and needs_hover(region, t_lb):
        result = hovering(t_lb)
        if result is not None and result.solution.duration <= t_lb * (1.0 + rel_tol):
            return result
    if t_min >= physical:
        first = exact(t_lb)
        if first.feasible:
            return done(first)
    previous: tuple[float, float] | None = None  # the infeasible trial before it
    blind = 2.0 * rel_tol  # step where no margin guides it; doubles while none does
    duration = t_lb
    prior = 1.0  # s ~ T^-p; p = 1 overshoots a time-scaled path's p = 2
    steepest = 2.0  # largest exponent a step trusts
    guided = False
    if guess is not None and t_min < physical and guess[0] <= t_lb * (1.0 + rel_tol):
        # the neighbour's shortest dwell is within the tolerance of this region's lower bound:
        # a feasible trial at the top of that window is the answer, one SOCP (nothing shorter
        # than the bound is feasible); just above it closes the bracket from below; otherwise
        # the search goes on upward from there
        near = min(t_lb * (1.0 + 0.95 * rel_tol), t_max)
        solution = exact(near)
        if solution.feasible:
            return done(solution)
        lo = (near, math.inf)
        above = min(near * (1.0 + 0.9 * rel_tol), t_max)
        solution = exact(above)
        if solution.feasible:
            return done(solution)
        lo = (above, math.inf)
        duration = min(above * (1.0 + blind), t_max)
        blind = min(2.0 * blind, growth - 1.0)
    if guess is not None and guess[0] > t_lb * (1.0 + rel_tol) and t_min < physical:
        # the guess estimates the shortest feasible dwell itself (DwellResult.root): the first
        # two trials, just above and just below it, bracket it within the tolerance
        duration = min(guess[0] * (1.0 + 0.475 * rel_tol), t_max)
        if math.isfinite(guess[1]):
            # a neighbour's local exponent near its root, also a steep one (a nearly straight
            # pass: s falls by orders of magnitude within a per cent of T)
            steepest = max(steepest, min(guess[1], _STEEPEST))
            prior = min(max(guess[1], 0.3), steepest)
        guided = True
    feasible_before: tuple[float, float] | None = None  # guided: the feasible trial before hi
    # A guided search's first trial (just above a good guess, feasible most of the time) is
    # the minimum-jerk SOCP itself: when the next trial, just below, is infeasible, that is
    # the answer, two SOCPs in all. Its margin s stays unknown (nan in hi).
    first_guided = guided
    # bracket phase (regula falsi on log s against log T, Illinois-weighted, safeguarded)
    weights = [1.0, 1.0]  # Illinois factors of log s at the low and high end
    last_side = 0
    widths: list[float] = []
    while True:
        if hover and needs_hover(region, duration):  # long: stop, hover and leave instead
            hovered = hovering(t_lb)
            if hovered is not None and (hi is None or hovered.solution.duration <= hi[0]):
                return hovered
        if (lo is not None and hi is not None and duration - lo[0] <= rel_tol * duration
                and hi[0] - duration <= rel_tol * hi[0]):
            # this trial closes the bracket either way: try the final (minimum-jerk) SOCP
            # itself, feasible exactly where the margin SOCP's s <= 1; if it is, that is the
            # answer, one SOCP fewer (a numerical failure closes from below, as in margin)
            final = exact(duration)
            if final.feasible:
                return done(final)
            break
        if first_guided:
            first_guided = False
            final = exact(duration)
            if final.feasible:
                hi = (duration, math.nan, final)
                duration = max(t_lb, duration * (1.0 - 0.95 * rel_tol))
            else:  # below the root (or a numerical failure): step up just far enough to close
                lo = (duration, math.inf)
                duration = min(duration * (1.0 + 0.9 * rel_tol), t_max)
            continue
        result = margin(duration)
        if result.scale <= 1.0 and result.solution is not None:
            if hi is not None:
                feasible_before = (hi[0], hi[1])
            hi = (duration, result.scale, result.solution)
            side = 1
        else:
            previous, lo = lo, (duration, result.scale)
            side = -1
        if guided and hi is not None and lo is None and hi[0] > t_lb * (1.0 + rel_tol):
            # feasible at the guess: step down to just below the root s = 1, with the secant
            # exponent of the last two feasible trials once there are two
            exponent = prior
            if feasible_before is not None and 0.0 < feasible_before[1] < hi[1]:
                exponent = math.log(hi[1] / feasible_before[1]) / math.log(
                    feasible_before[0] / hi[0])
                exponent = min(max(exponent, 0.1), steepest)
            root = hi[0] * hi[1] ** (1.0 / exponent) if hi[1] > 0.0 else t_lb
            duration = max(t_lb, min(root * (1.0 - 0.45 * rel_tol),
                                     hi[0] * (1.0 - 0.95 * rel_tol)))
            continue
        if hi is not None and (lo is None or hi[0] - lo[0] <= rel_tol * hi[0]):
            break
        if hi is None:
            assert lo is not None
            if lo[0] >= t_max:
                _raise_no_dwell(region, limits, t_max)
            if not math.isfinite(lo[1]):
                step = 1.0 + blind  # even unlimited acceleration cannot do it: small steps
                blind = min(2.0 * blind, growth - 1.0)
            else:
                exponent = prior
                if previous is not None and math.isfinite(previous[1]) and previous[1] > lo[1]:
                    exponent = math.log(previous[1] / lo[1]) / math.log(lo[0] / previous[0])
                    exponent = min(max(exponent, 0.1), steepest)
                aim = 0.45 if guided else 2.0  # a guided search aims just above the root
                step = max(lo[1] ** (1.0 / exponent) * (1.0 + aim * rel_tol), 1.0 + 0.5 * rel_tol)
                step = min(step, growth)
            duration = min(lo[0] * step, t_max)
            continue
        assert lo is not None
        low, high = lo[0], hi[0]
        if side == last_side:  # the same end moved twice: weigh the other one down
            weights[0 if side > 0 else 1] *= 0.5
        else:
            weights = [1.0, 1.0]
        last_side = side
        widths.append(high - low)
        if math.isfinite(lo[1]) and hi[1] > 0.0:
            y_low, y_high = weights[0] * math.log(lo[1]), weights[1] * math.log(hi[1])
            fraction = y_low / (y_low - y_high)
            estimate = math.exp(math.log(low) + fraction * math.log(high / low))
        else:
            estimate = math.sqrt(low * high)
        if len(widths) >= 3 and widths[-1] > 0.5 * widths[-3]:
            estimate = math.sqrt(low * high)  # slow progress: bisect
        if estimate >= high * (1.0 - 0.8 * rel_tol):
            duration = high * (1.0 - 0.95 * rel_tol)  # root near the top: close from below
        elif estimate <= low * (1.0 + 0.8 * rel_tol):
            duration = low * (1.0 + 0.95 * rel_tol)  # root near the bottom: close from above
        else:
            duration = estimate
        duration = min(max(duration, low + 0.02 * (high - low)), high - 0.02 * (high - low))
    if math.isnan(hi[1]) or hi[1] >= 0.95:  # nan: hi is the minimum-jerk SOCP's already
        return done(hi[2])
    solution = exact(hi[0])
    return done(solution if solution.feasible else hi[2])


def _raise_no_dwell(region: Region, limits: Limits, t_max: float) -> None:
    speed = max(np.linalg.norm(region.v_in), np.linalg.norm(region.v_out))
    raise InfeasibleRegion(
        region.poi_id,
        f"no feasible dwell up to {t_max:g} s with v_max={limits.v_max:g} m/s, "
        f"a_max={limits.a_max:g} m/s^2"
        + (f", j_max={limits.j_max:g} m/s^3" if limits.j_max is not None else "")
        + f", r={region.radius:g} m and boundary speed {speed:g} m/s: "
        "the turn is too sharp for the limits (cannot stop or turn inside the disc)",
    )
