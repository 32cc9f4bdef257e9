"""Thin adapter around Clarabel for second-order cone programs (the only module that imports it).

Problem form (Clarabel's own)::

    minimise    1/2 x^T P x + q^T x
    subject to  A x + s = b,   s in K = K_1 x ... x K_m

with each cone ``K_i`` given as ``("zero", n)`` (s = 0), ``("nonneg", n)`` (s >= 0) or
``("soc", n)`` (s_0 >= ||s_1..s_{n-1}||, the Lorentz cone Q^n of paper Eq. 31).  ``P`` may be the
full symmetric matrix or only its upper triangle; only the upper triangle is passed on.

Clarabel's statuses are mapped to a three-valued :class:`SocpStatus`.  A solution is reported
SOLVED only if, in addition to Clarabel saying Solved or AlmostSolved, the returned ``x`` is
verified to satisfy every cone to ``feas_tol`` (absolute, on rows scaled by ``1 + |b_i|``).
Callers should scale their rows so that the bounds are of order one.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from enum import Enum

import clarabel
import numpy as np
import scipy.sparse as sp

__all__ = [
    "ConeSpec",
    "SocpResult",
    "SocpSolver",
    "SocpStatus",
    "cone_violation",
    "default_settings",
    "solve_socp",
]

ConeSpec = tuple[str, int]

_INFEASIBLE = {"PrimalInfeasible", "AlmostPrimalInfeasible"}
_SOLVED = {"Solved", "AlmostSolved"}


class SocpStatus(Enum):
    """Outcome of a solve."""

    SOLVED = "solved"
    INFEASIBLE = "infeasible"
    NUMERICAL_FAILURE = "numerical_failure"


@dataclass(frozen=True)
class SocpResult:
    """Result of one SOCP solve.

    ``x`` is None unless the status is SOLVED.  ``objective`` is 1/2 x'Px + q'x (nan if not
    solved), ``solve_time_s`` the wall time of Clarabel's ``solve`` [s], ``raw_status`` the name
    of Clarabel's status and ``max_violation`` the largest verified cone violation of ``x``.
    """

    status: SocpStatus
    x: np.ndarray | None
    objective: float
    solve_time_s: float
    iterations: int
    raw_status: str = ""
    max_violation: float = float("nan")


def default_settings(**overrides: object) -> clarabel.DefaultSettings:
    """Clarabel settings used by the project: quiet, tight tolerances, data updates allowed."""
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = 1e-8
    s.tol_gap_rel = 1e-8
    s.tol_feas = 1e-9
    s.tol_infeas_abs = 1e-8
    s.tol_infeas_rel = 1e-8
    s.max_iter = 100
    s.time_limit = 5.0
    s.presolve_enable = False  # keeps the problem shape fixed so that update() is allowed
    s.max_threads = 1
    for key, value in overrides.items():
        setattr(s, key, value)
    return s


def _cone_objects(cones: Sequence[ConeSpec]) -> list:
    out = []
    for kind, n in cones:
        n = int(n)
        if n <= 0:
            raise ValueError(f"cone dimension must be positive, got {n}")
        if kind == "zero":
            out.append(clarabel.ZeroConeT(n))
        elif kind == "nonneg":
            out.append(clarabel.NonnegativeConeT(n))
        elif kind == "soc":
            out.append(clarabel.SecondOrderConeT(n))
        else:
            raise ValueError(f"unknown cone kind {kind!r}")
    return out


def cone_violation(slack: np.ndarray, cones: Sequence[ConeSpec], scale: np.ndarray) -> float:
    """Largest violation of ``slack`` in the cones, each row divided by ``scale`` (>= 1)."""
    worst = 0.0
    i = 0
    for kind, n in cones:
        seg = slack[i : i + n]
        sc = scale[i : i + n]
        if kind == "zero":
            v = float(np.max(np.abs(seg) / sc))
        elif kind == "nonneg":
            v = float(np.max(-seg / sc))
        else:
            v = float((np.linalg.norm(seg[1:]) - seg[0]) / np.max(sc))
        worst = max(worst, v)
        i += n
    return worst


class SocpSolver:
    """A reusable SOCP (model: toppra's SolverWrapper).

    Build once with a sparsity pattern, then change numbers with :meth:`update` and call
    :meth:`solve` again; the pattern of ``P`` and ``A`` must not change between updates.
    Not thread-safe.
    """

    def __init__(
        self,
        P: sp.spmatrix | np.ndarray,
        q: np.ndarray,
        A: sp.spmatrix | np.ndarray,
        b: np.ndarray,
        cones: Sequence[ConeSpec],
        *,
        feas_tol: float = 1e-7,
        settings: clarabel.DefaultSettings | None = None,
        retry_settings: clarabel.DefaultSettings | None = None,
    ) -> None:
        # private copies: update() writes into their data arrays
        self._P = sp.triu(sp.csc_matrix(P, dtype=float, copy=True), format="csc")
        self._P.sort_indices()
        self._A = sp.csc_matrix(A, dtype=float, copy=True)
        self._A.sort_indices()
        self._q = np.asarray(q, dtype=float).copy()
        self._b = np.asarray(b, dtype=float).copy()
        self.cones = [(str(k), int(n)) for k, n in cones]
        self._cone_objs = _cone_objects(self.cones)  # validates kinds and sizes
        m, nvar = self._A.shape
        if self._P.shape != (nvar, nvar) or self._q.shape != (nvar,) or self._b.shape != (m,):
            raise ValueError("inconsistent problem dimensions")
        if sum(n for _, n in self.cones) != m:
            raise ValueError("cone dimensions do not add up to the number of rows of A")
        kind_code = {"zero": 0, "nonneg": 1, "soc": 2}
        dims = np.array([n for _, n in self.cones], dtype=int)
        self._kinds = np.array([kind_code[k] for k, _ in self.cones], dtype=int)
        self._dims = dims
        self._starts = np.concatenate([[0], np.cumsum(dims)[:-1]]).astype(int)
        # row indices of the cones grouped by (kind, size), for a vectorised check per solve
        self._groups = []
        for kind in np.unique(self._kinds):
            for dim in np.unique(dims[self._kinds == kind]):
                first = self._starts[(self._kinds == kind) & (dims == dim)]
                self._groups.append((int(kind), first[:, None] + np.arange(dim)[None, :]))
        self._p_diag: np.ndarray | None = None  # diagonal of P, for the objective
        self.feas_tol = float(feas_tol)
        self._settings = settings if settings is not None else default_settings()
        self._retry_settings = retry_settings
        #: Solves that were repeated with ``retry_settings`` (the first was a numerical failure).
        self.retries = 0
        self._solver: clarabel.DefaultSolver | None = None
        self._dirty: dict[str, np.ndarray] = {}

    @property
    def shape(self) -> tuple[int, int]:
        """(number of constraint rows, number of variables)."""
        return self._A.shape

    def update(
        self,
        *,
        P_data: np.ndarray | None = None,
        q: np.ndarray | None = None,
        A_data: np.ndarray | None = None,
        b: np.ndarray | None = None,
    ) -> None:
        """Replace numbers, keeping the sparsity pattern.

        ``P_data``/``A_data`` are the CSC data arrays (upper triangle of P, sorted indices) in
        the pattern given at construction.
        """
        if P_data is not None:
            P_data = np.asarray(P_data, dtype=float)
            if P_data.shape != self._P.data.shape:
                raise ValueError("P_data does not match the sparsity pattern")
            self._P.data[:] = P_data
            self._dirty["P"] = self._P.data
            self._p_diag = None
        if A_data is not None:
            A_data = np.asarray(A_data, dtype=float)
            if A_data.shape != self._A.data.shape:
                raise ValueError("A_data does not match the sparsity pattern")
            self._A.data[:] = A_data
            self._dirty["A"] = self._A.data
        if q is not None:
            self._q[:] = np.asarray(q, dtype=float)
            self._dirty["q"] = self._q
        if b is not None:
            self._b[:] = np.asarray(b, dtype=float)
            self._dirty["b"] = self._b

    def _ensure_solver(self) -> clarabel.DefaultSolver:
        if self._solver is not None and self._dirty:
            try:
                self._solver.update(**{k: v.copy() for k, v in self._dirty.items()})
            except Exception:  # pragma: no cover - data update refused: rebuild
                self._solver = None
        if self._solver is None:
            self._solver = clarabel.DefaultSolver(
                self._P, self._q, self._A, self._b, self._cone_objs, self._settings
            )
        self._dirty = {}
        return self._solver

    def solve(self) -> SocpResult:
        """Solve the current problem and map the outcome to a :class:`SocpResult`.

        With ``retry_settings`` (e.g. fast settings first, iterative refinement on retry), a
        numerical failure (no answer within the iterations, a numerical error, or a solution
        that fails the verification) is solved again from scratch with them, and that answer
        is returned. "Almost" statuses are taken as they are (AlmostSolved only if verified).
        """
        t0 = time.perf_counter()
        result = self._result(self._ensure_solver().solve(), t0)
        if self._retry_settings is not None and result.status is SocpStatus.NUMERICAL_FAILURE:
            self.retries += 1
            again = clarabel.DefaultSolver(self._P, self._q, self._A, self._b, self._cone_objs,
                                           self._retry_settings)
            retried = self._result(again.solve(), t0)
            result = replace(retried, iterations=retried.iterations + result.iterations)
        return result

    def _result(self, sol: object, t0: float) -> SocpResult:
        elapsed = time.perf_counter() - t0
        raw = str(sol.status).split(".")[-1]
        iters = int(sol.iterations)
        if raw in _INFEASIBLE:
            return SocpResult(SocpStatus.INFEASIBLE, None, float("nan"), elapsed, iters, raw)
        if raw not in _SOLVED:
            return SocpResult(SocpStatus.NUMERICAL_FAILURE, None, float("nan"), elapsed, iters, raw)
        x = np.asarray(sol.x, dtype=float)
        if not np.all(np.isfinite(x)):
            return SocpResult(SocpStatus.NUMERICAL_FAILURE, None, float("nan"), elapsed, iters, raw)
        slack = self._b - self._A @ x
        scale = 1.0 + np.abs(self._b)
        viol = 0.0
        for kind, rows in self._groups:
            seg, sc = slack[rows], scale[rows]
            if kind == 0:
                v = np.abs(seg) / sc
            elif kind == 1:
                v = -seg / sc
            else:
                v = (np.linalg.norm(seg[:, 1:], axis=1) - seg[:, 0]) / sc.max(axis=1)
            viol = max(viol, float(v.max()))
        if viol > self.feas_tol:
            return SocpResult(
                SocpStatus.NUMERICAL_FAILURE, None, float("nan"), elapsed, iters, raw, viol
            )
        if self._p_diag is None:
            self._p_diag = self._P.diagonal()
        # x'Px from the upper triangle U (diagonal d): x'(U + U' - diag d)x = 2 x'Ux - d.x^2
        quadratic = 2.0 * float(x @ (self._P @ x)) - float(self._p_diag @ (x * x))
        obj = 0.5 * quadratic + float(self._q @ x)
        return SocpResult(SocpStatus.SOLVED, x, obj, elapsed, iters, raw, viol)


def solve_socp(
    P: sp.spmatrix | np.ndarray,
    q: np.ndarray,
    A: sp.spmatrix | np.ndarray,
    b: np.ndarray,
    cones: Sequence[ConeSpec],
    *,
    feas_tol: float = 1e-7,
    settings: clarabel.DefaultSettings | None = None,
) -> SocpResult:
    """Solve one SOCP given in the plain form of this module (see module docstring)."""
    return SocpSolver(P, q, A, b, cones, feas_tol=feas_tol, settings=settings).solve()
