"""f-TOP planning (Fig. 4): tour, observations, region trajectories, iterated to a fixed point.

``plan(problem)``:

1. Visit order: a TSP tour over the disc centres (:func:`ftop_core.planning.tour.visit_order`), the
   entry/exit points of every region and the straight links between them, flown at v_max
   with zero acceleration (Eq. 20-22).
2. Observations: d_i from the exact steady-state bound (Sec. 4.1) with the links' travel time
   as the fixed part of the loop; the first run assumes no minimum dwell (as Alg. 1).
3. Region trajectories: for each region, the shortest feasible dwell ``T_i >= d_i / f_s``
   (:func:`ftop_core.planning.region.shortest_feasible_dwell`, Eq. 30 and 34).
4. The observations are recomputed with the real dwells as minimum dwell times; 3-4 repeat
   until d is the same twice in a row (Sec. 5.2, last paragraph).
5. The loop is stretched to a whole number of sampling periods by lengthening one region's
   dwell (the first region, by decreasing dwell, whose SOCP is feasible at the longer dwell),
   so that every loop samples at the same places and the bound is exact.
6. The reported bound is computed from the trajectory itself over every sampling phase
   (:mod:`ftop_core.planning.observability`): it counts the observations of links that cross other
   regions too, so it equals what a Kalman filter fed by the planned positions converges to.

The loop starts (t = 0) at the entry point of the first region of the visit order.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ..errors import PlanningError
from .gka import GkaInput, GkaResult, greedy_knockdown, optimal_observations
from .observability import region_intervals, worst_phase_bound
from .planfile import Plan
from .problem import Problem
from .region import (
    DwellResult,
    InfeasibleRegion,
    Limits,
    Region,
    RegionSolution,
    duration_lower_bound,
    shortest_feasible_dwell,
    solve_region,
)
from .tour import TourGeometry, tour_geometry, visit_order
from .trajectory import LineSegment, SplineSegment, Trajectory

__all__ = ["PlanOptions", "ProgressCallback", "plan", "tour_regions"]

#: ``progress(stage, fraction)``: called by :func:`plan` as it works, with the stage name
#: ("tour", "observations", "regions", "bound", ...) and the fraction of that stage done, in
#: [0, 1]. It may raise (e.g. :class:`ftop_core.errors.PlanCancelled`) to stop the plan: the
#: exception propagates out of :func:`plan` and nothing is returned.
ProgressCallback = Callable[[str, float], None]


def _no_progress(stage: str, fraction: float) -> None:
    """The default progress callback: does nothing."""


@dataclass(frozen=True)
class PlanOptions:
    """Options of :func:`plan`.

    Attributes:
        observations: "exact" (the minimiser of the bound, default) or "gka" (the greedy
            knockdown of Alg. 1 with certified stopping).
        max_outer_iterations: cap on the GKA <-> trajectory iterations (reported if hit).
        tour_seed: seed of the tour heuristic.
        knot_spacing: target knot spacing of the region B-splines, s.
        dwell_tolerance: relative precision of the shortest-dwell search.
        cruise_fractions: link (cruise) speeds to try, as fractions of v_max; the plan with
            the lowest bound wins. The paper flies links at v_max only (``(1.0,)``, the
            default); with e.g. ``(1.0, 0.9, 0.8)`` a higher v_max can never give a worse plan
            than a lower one on the same list, because entering regions slower can shorten
            the dwell more than it lengthens the links.
        fallback_fractions: slower cruise speeds (fractions of v_max, tried in this order) used
            only when every cruise fraction leaves a region infeasible, e.g. a disc too small
            to slow down in at v_max; ``()`` fails instead.
        workers: processes for the region searches. None (default): all cores, but only when
            the calling process has a single thread (fork is then safe); 1: in this process.
    """

    observations: str = "exact"
    max_outer_iterations: int = 10
    tour_seed: int = 0
    knot_spacing: float = 0.1
    dwell_tolerance: float = 0.005
    cruise_fractions: tuple[float, ...] = (1.0,)
    fallback_fractions: tuple[float, ...] = (0.75, 0.5, 0.35, 0.25)
    workers: int | None = None

    def __post_init__(self) -> None:
        if self.observations not in ("exact", "gka"):
            raise ValueError(f"observations must be 'exact' or 'gka', got {self.observations!r}")
        if self.max_outer_iterations < 1:
            raise ValueError("max_outer_iterations must be >= 1")
        if not self.knot_spacing > 0 or not 0 < self.dwell_tolerance < 1:
            raise ValueError("knot_spacing must be > 0 and 0 < dwell_tolerance < 1")
        if self.workers is not None and self.workers < 1:
            raise ValueError("workers must be >= 1 or None")
        if not all(0 < f <= 1 for f in self.fallback_fractions):
            raise ValueError("fallback_fractions must be values in (0, 1]")
        if not self.cruise_fractions or not all(0 < f <= 1 for f in self.cruise_fractions):
            raise ValueError("cruise_fractions must be a non-empty list of values in (0, 1]")


def tour_regions(
    problem: Problem, seed: int = 0, speed: float | None = None
) -> tuple[TourGeometry, list[Region]]:
    """Visit order, entry/exit geometry and the region boundary states (visit order).

    ``speed`` is the cruise speed on the links (m/s, default v_max).
    """
    order = visit_order(problem.centres_xy, seed=seed)
    geometry = tour_geometry(problem.centres_xy, problem.radii, order)
    return geometry, _regions(problem, geometry, speed or problem.vehicle.v_max)


def _regions(problem: Problem, geometry: TourGeometry, speed: float) -> list[Region]:
    return [
        Region(
            poi_id=problem.pois[int(index)].id,
            centre=geometry.centres[k],
            radius=float(geometry.radii[k]),
            p_in=geometry.entry[k],
            v_in=speed * geometry.entry_direction[k],
            p_out=geometry.exit[k],
            v_out=speed * geometry.exit_direction[k],
        )
        for k, index in enumerate(geometry.order)
    ]


class _RegionSolver:
    """Shortest feasible dwell per (region, observations), cached, with statistics."""

    def __init__(self, regions: list[Region], limits: Limits, rate: float,
                 options: PlanOptions, progress: ProgressCallback = _no_progress) -> None:
        self.regions, self.limits, self.rate, self.options = regions, limits, rate, options
        self.progress = progress
        self.cache: dict[tuple[int, int], RegionSolution] = {}
        self.solves = 0
        self.solver_time = 0.0
        self.search_time = 0.0

    def t_max(self, region: Region, t_min: float) -> float:
        """Give up above this dwell: ``t_min`` plus generous multiples of the natural scales."""
        v, a = self.limits.v_max, self.limits.a_max
        natural = 2 * region.radius / v + 2 * v / a + duration_lower_bound(region, self.limits)
        return t_min + max(30.0, 6.0 * natural)

    def _search(self, key: tuple[int, int]) -> DwellResult:
        region = self.regions[key[0]]
        return shortest_feasible_dwell(
            region, self.limits, t_min=key[1] / self.rate,
            rel_tol=self.options.dwell_tolerance, t_max=self.t_max(region, key[1] / self.rate),
            knot_spacing=self.options.knot_spacing,
        )

    def _store(self, key: tuple[int, int], result: DwellResult) -> None:
        self.solves += result.n_solves
        self.solver_time += result.solver_time_s
        self.cache[key] = result.solution

    def dwells(self, observations: np.ndarray) -> list[RegionSolution]:
        """Shortest feasible dwell of every region for ``observations`` (visit order)."""
        keys = [(k, int(d)) for k, d in enumerate(observations)]
        missing = [key for key in dict.fromkeys(keys) if key not in self.cache]
        start = time.perf_counter()
        workers = _worker_count(self.options.workers, len(missing))
        if workers > 1:
            global _ACTIVE_SOLVER
            _ACTIVE_SOLVER = self
            try:
                with multiprocessing.get_context("fork").Pool(workers) as pool:
                    outcomes = pool.map(_search_in_worker, missing,
                                        chunksize=max(1, len(missing) // (4 * workers)))
            finally:
                _ACTIVE_SOLVER = None
            for key, (result, error) in zip(missing, outcomes, strict=True):
                if error is not None:
                    raise error
                self._store(key, result)
        else:
            for done, key in enumerate(missing):
                self.progress("regions", done / len(missing))
                self._store(key, self._search(key))
        self.progress("regions", 1.0)
        self.search_time += time.perf_counter() - start
        return [self.cache[key] for key in keys]

    def stretched(self, k: int, duration: float) -> RegionSolution:
        start = time.perf_counter()
        solution = solve_region(self.regions[k], self.limits, duration,
                                knot_spacing=self.options.knot_spacing)
        self.search_time += time.perf_counter() - start
        self.solves += 1
        self.solver_time += solution.solve_time_s
        return solution


_ACTIVE_SOLVER: _RegionSolver | None = None  # handed to forked workers


def _search_in_worker(key: tuple[int, int]) -> tuple[DwellResult | None, Exception | None]:
    assert _ACTIVE_SOLVER is not None
    try:
        return _ACTIVE_SOLVER._search(key), None
    except PlanningError as error:
        return None, error


def _worker_count(requested: int | None, tasks: int) -> int:
    """Processes to use: fork only from a single-threaded process (no locks held elsewhere)."""
    if requested is not None:
        return max(1, min(requested, tasks))
    if (tasks < 16 or threading.active_count() > 1 or sys.platform != "linux"
            or multiprocessing.current_process().daemon):  # pool workers cannot fork again
        return 1
    return max(1, min(os.cpu_count() or 1, 4, tasks // 8))


def _observations(data: GkaInput, options: PlanOptions) -> GkaResult:
    greedy = greedy_knockdown(data)
    if options.observations == "gka":
        return greedy
    return optimal_observations(data, start=greedy)


def _snap_loop(
    solver: _RegionSolver, durations: list[RegionSolution], travel: float, rate: float
) -> tuple[list[RegionSolution], int, dict]:
    """Stretch one dwell so that the loop is a whole number of samples (K / f_s)."""
    total = travel + sum(s.duration for s in durations)
    k = math.ceil(total * rate - 1e-9 * max(1.0, total * rate))
    info = {"unstretched_loop_time": total, "stretched_region": None, "stretch": 0.0}
    for extra_samples in range(3):
        target = (k + extra_samples) / rate
        stretch = target - total
        if stretch <= 1e-12 * max(1.0, target):
            return durations, k + extra_samples, info
        for index in sorted(range(len(durations)), key=lambda i: -durations[i].duration):
            candidate = solver.stretched(index, durations[index].duration + stretch)
            if candidate.feasible:
                snapped = list(durations)
                snapped[index] = candidate
                info.update(stretched_region=solver.regions[index].poi_id, stretch=stretch)
                return snapped, k + extra_samples, info
    raise PlanningError(
        "cannot stretch the loop to a whole number of sampling periods: no region is feasible "
        "with a longer dwell"
    )


def _build_trajectory(
    problem: Problem, geometry: TourGeometry, regions: list[Region],
    solutions: list[RegionSolution], period: float, speed: float,
) -> Trajectory:
    altitude = problem.vehicle.altitude
    segments: list[LineSegment | SplineSegment] = []
    dwell: dict[str, tuple[float, float]] = {}
    clock = 0.0
    for k, (region, solution) in enumerate(zip(regions, solutions, strict=True)):
        points = np.column_stack([solution.control_points,
                                  np.full(solution.control_points.shape[0], altitude)])
        segments.append(SplineSegment(clock, solution.duration, solution.dt, points,
                                      poi_id=str(region.poi_id)))
        dwell[str(region.poi_id)] = (clock, clock + solution.duration)
        clock += solution.duration
        link = float(geometry.link_length[k]) / speed
        if link > 0:
            start = np.array([*geometry.exit[k], altitude])
            velocity = np.array([*(speed * geometry.exit_direction[k]), 0.0])
            segments.append(LineSegment(clock, link, start, velocity))
            clock += link
    return Trajectory(period=period, segments=tuple(segments), dwell=dwell)


def plan(
    problem: Problem,
    options: PlanOptions | None = None,
    *,
    progress: ProgressCallback | None = None,
) -> Plan:
    """Plan a feasible periodic monitoring trajectory with minimum worst-case uncertainty.

    ``progress`` (see :data:`ProgressCallback`) is told the stage and how far it is; raising
    from it cancels the plan.

    Raises:
        InfeasibleRegion: a region has no feasible dwell (names the POI and the cause).
        PlanningError: any other reason the plan cannot be made.
        Whatever ``progress`` raises (e.g. :class:`ftop_core.errors.PlanCancelled`).
    """
    options = options or PlanOptions()
    report = progress or _no_progress
    started = time.perf_counter()
    report("tour", 0.0)
    order = visit_order(problem.centres_xy, seed=options.tour_seed)
    geometry = tour_geometry(problem.centres_xy, problem.radii, order)
    report("tour", 1.0)
    tour_time = time.perf_counter() - started
    best: Plan | None = None
    failure: PlanningError | None = None
    tried: list[dict] = []

    def attempt(fraction: float) -> None:
        nonlocal best, failure
        speed = fraction * problem.vehicle.v_max
        try:
            candidate = _plan_at_speed(problem, options, geometry, speed, report)
        except InfeasibleRegion as error:
            failure = failure or error
            tried.append({"cruise_speed": speed, "error": str(error)})
            return
        tried.append({"cruise_speed": speed, "max_variance": candidate.max_variance,
                      "loop_time": candidate.loop_time})
        if best is None or candidate.max_variance < best.max_variance:
            best = candidate

    for fraction in options.cruise_fractions:
        attempt(fraction)
    for fraction in options.fallback_fractions:  # slower links, only if nothing was feasible
        if best is not None:
            break
        attempt(fraction)
    if best is None:
        assert failure is not None
        speeds = ", ".join(f"{t['cruise_speed']:g}" for t in tried)
        raise InfeasibleRegion(failure.poi_id,
                               f"{failure.reason} (also with links flown at {speeds} m/s)")
    stats = dict(best.stats)
    stats.update(planning_time_s=time.perf_counter() - started, tour_time_s=tour_time,
                 cruise_candidates=tried)
    return replace(best, stats=stats)


def _plan_at_speed(
    problem: Problem, options: PlanOptions, geometry: TourGeometry, speed: float,
    report: ProgressCallback = _no_progress,
) -> Plan:
    """One f-TOP plan with links flown at ``speed`` (m/s) and regions entered at that speed."""
    started = time.perf_counter()
    vehicle = problem.vehicle
    rate = problem.sampling_rate
    limits = Limits(vehicle.v_max, vehicle.a_max, vehicle.j_max)
    regions = _regions(problem, geometry, speed)
    order = geometry.order
    w = problem.process_noise[order]
    v = problem.measurement_noise[order]
    travel = float(geometry.link_length.sum()) / speed

    solver = _RegionSolver(regions, limits, rate, options, report)
    gka_time = 0.0
    t0 = time.perf_counter()
    report("observations", 0.0)
    result = _observations(GkaInput(w, v, rate, travel, np.zeros(len(regions))), options)
    gka_time += time.perf_counter() - t0
    d = result.observations
    history: list[dict] = [{"observations": int(d.sum()), "bound": result.max_variance}]
    converged = False
    for _ in range(options.max_outer_iterations):
        solutions = solver.dwells(d)
        dwell = np.array([s.duration for s in solutions])
        t0 = time.perf_counter()
        result = _observations(GkaInput(w, v, rate, travel, dwell), options)
        gka_time += time.perf_counter() - t0
        history.append({"observations": int(result.observations.sum()),
                        "bound": result.max_variance,
                        "loop_time": result.loop_time})
        if np.array_equal(result.observations, d):
            converged = True
            break
        d = result.observations
    solutions = solver.dwells(d)
    solutions, samples, snap = _snap_loop(solver, solutions, travel, rate)
    period = samples / rate
    trajectory = _build_trajectory(problem, geometry, regions, solutions, period, speed)

    t0 = time.perf_counter()
    report("bound", 0.0)
    intervals = region_intervals(trajectory, geometry.centres, geometry.radii)
    peaks_visit, observed_visit = worst_phase_bound(intervals, w, v, rate, samples)
    bound_time = time.perf_counter() - t0
    report("bound", 1.0)

    count = len(problem.pois)
    peaks = np.empty(count)
    observations = np.empty(count, dtype=np.int64)
    peaks[order] = peaks_visit
    observations[order] = observed_visit
    ids = tuple(p.id for p in problem.pois)
    region_times = [s.duration for s in solutions]
    stats = {
        "planning_time_s": time.perf_counter() - started,
        "cruise_speed": speed,
        "tour_length_m": float(geometry.link_length.sum() + 2 * geometry.radii.sum()),
        "travel_time_s": travel,
        "observation_method": options.observations,
        "gka_time_s": gka_time,
        "socp_count": solver.solves,
        "socp_time_s": solver.solver_time,
        "region_search_time_s": solver.search_time,
        "bound_time_s": bound_time,
        "outer_iterations": len(history) - 1,
        "outer_converged": converged,
        "outer_history": history,
        "gka_observations": [int(x) for x in d],
        "gka_bound": result.max_variance,
        "dwell_min_s": float(min(region_times)),
        "dwell_max_s": float(max(region_times)),
        "loop_samples": samples,
        **snap,
    }
    return Plan(
        method="ftop",
        trajectory=trajectory,
        poi_ids=ids,
        order=tuple(ids[int(i)] for i in order),
        observations=observations,
        peak_variance=peaks,
        max_variance=float(peaks.max()),
        loop_time=period,
        v_max=vehicle.v_max,
        a_max=vehicle.a_max,
        j_max=vehicle.j_max,
        sampling_rate=rate,
        stats=stats,
    )
