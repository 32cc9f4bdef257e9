"""f-TOP planning (Fig. 4): tour, observations, region trajectories, iterated to a fixed point.

``plan(problem)``:

1. Visit order: a TSP tour over the disc centres (:func:`ftop_core.planning.tour.visit_order`), the
   entry/exit points of every region and the straight links between them, each flown at a
   constant speed with zero acceleration (Eq. 20-22).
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

Link speeds (where this differs from the paper, which flies every link at v_max):

- Candidates: every link at ``f v_max`` for each ``f`` of ``PlanOptions.cruise_fractions``
  (default: v_max only), and the turn-speed candidate: link k at
  ``min(v_max, c sqrt(a_max r))`` with ``r`` the smaller radius of its two discs and
  ``c = PlanOptions.turn_speed_factor`` (1.3: about the fastest uniform speed that still pays
  in the paper's scenarios, whatever the limits, since speed scales as ``sqrt(a r)``). It is
  only tried when it is below v_max somewhere. The plan with the lowest bound wins. So a
  higher v_max keeps links that were fast enough and only adds faster options, and the bound
  does not rise with v_max (or a_max): checked exactly over the paper's sweep.
- Fallback, per link: when a region is infeasible at its links' speeds (a disc too small to
  slow down in, a turn too sharp), only the two links into and out of that region are slowed,
  by ``PlanOptions.fallback_fractions`` of their speed and then by factors of 0.7 down to
  1 % of v_max; the plan reports each such POI, the speed and why (``Plan.slowdowns``).

The loop starts (t = 0) at the entry point of the first region of the visit order.

Zones (a problem with ``fence`` / ``keep_out``, :mod:`ftop_core.planning.zones`; without them
nothing here changes, bit for bit):

- every region is flown in its largest free disc (:meth:`.free_space.FreeSpace.free_disc`: the
  whole disc when no zone comes within ``clearance_m`` of it), so the region SOCP's own disc
  constraint keeps it clear; the bound still counts the whole observation disc;
- the tour is over the shortest free paths between those discs (visibility graph of the
  inflated zones, :func:`.tour.visit_order_matrix`), and each link follows its path
  (:func:`.tour.path_tour_geometry`): straight links as before, bent ones as B-splines whose
  Bezier points are kept in a convex cell per path edge (:mod:`.detours`, :mod:`.corridor`,
  :mod:`.corridor_spline`), at the link's speed at both ends;
- the loop is then sampled densely against the zones as given (:func:`_zone_report`), and
  ``stats["zones"]`` reports the smallest clearance and the loop time of the same problem
  planned without zones.
"""

from __future__ import annotations

import collections
import itertools
import math
import multiprocessing
import multiprocessing.pool
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace

import numpy as np

from ..errors import PlanningError
from . import tour as _tour
from .detours import Detours, LinkTooFast
from .free_space import FreeDisc, FreeSpace, zone_distance
from .gka import GkaInput, GkaResult, greedy_knockdown, optimal_observations
from .observability import region_intervals, worst_phase_bound
from .planfile import Plan, Slowdown
from .problem import Problem, check_problem
from .region import (
    MAX_INTERVALS,
    DwellResult,
    HoverSolution,
    InfeasibleRegion,
    Limits,
    Region,
    RegionSolution,
    congruence_key,
    duration_lower_bound,
    dwell_impossible_reason,
    feasible_trajectory,
    hover_halves,
    hover_solution,
    needs_hover,
    shortest_feasible_dwell,
    stopping,
    transplant,
)
from .sorties import plan_sorties
from .tour import TourGeometry, path_tour_geometry, tour_geometry, visit_order, visit_order_matrix
from .trajectory import LineSegment, SplineSegment, Trajectory

__all__ = ["PlanOptions", "ProgressCallback", "plan", "tour_regions", "turn_speeds"]

#: ``progress(stage, fraction)``: called by :func:`plan` as it works, with the stage name
#: ("tour", "observations", "regions", "stretch", "bound"; "sorties" and "zones" when the
#: problem has them) and the fraction of that stage done,
#: in [0, 1] (a stage can run more than once, e.g. once per outer iteration). It is called at
#: least every few tens of milliseconds of planning, also inside long stages and while worker
#: processes search regions. It may raise (e.g. :class:`ftop_core.errors.PlanCancelled`) to stop
#: the plan: the exception propagates out of :func:`plan`, worker processes are terminated and
#: nothing is returned.
ProgressCallback = Callable[[str, float], None]

_FALLBACK_STEP = 0.7  # further slowdown factor after the fallback fractions
_FALLBACK_FLOOR = 0.01  # slowest link, as a fraction of v_max
#: A candidate is abandoned once its loop is sure to be this much longer than the best one's:
#: the bound grows with the loop (about w K / f_s for the worst POI), and link crossings, the
#: only other effect, never make up 10 %.
_GIVE_UP = 1.1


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
        cruise_fractions: uniform link speeds to try, as fractions of v_max; the plan with
            the lowest bound wins. The paper flies links at v_max only (``(1.0,)``, the
            default).
        turn_speed_factor: ``c`` of the turn-speed candidate (links at
            ``min(v_max, c sqrt(a_max r))``, module docstring); None: not tried (the paper).
        fallback_fractions: slower speeds (fractions of a link's speed, tried in this order,
            then further down by 0.7 each to 1 % of v_max) for the two links of a region that
            is infeasible at their speed; ``()`` fails instead.
        workers: processes for the region searches. None (default): all cores (at most 4),
            but only when the calling process has a single thread (fork is then safe);
            1: in this process.
        compare_without_zones: with zones, also plan the problem without them and report
            its loop time (``stats["zones"]["loop_time_without_zones_s"]``).
        visit_order: the visit order to fly (indices of the problem's POIs, each once)
            instead of the tour heuristic's (a fleet's partition gives each vehicle the tour
            its separation was checked on); None: the heuristic's.
    """

    observations: str = "exact"
    max_outer_iterations: int = 10
    tour_seed: int = 0
    knot_spacing: float = 0.1
    dwell_tolerance: float = 0.005
    cruise_fractions: tuple[float, ...] = (1.0,)
    turn_speed_factor: float | None = 1.3
    fallback_fractions: tuple[float, ...] = (0.75, 0.5, 0.35, 0.25)
    workers: int | None = None
    compare_without_zones: bool = True
    visit_order: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        if self.observations not in ("exact", "gka"):
            raise ValueError(f"observations must be 'exact' or 'gka', got {self.observations!r}")
        if self.max_outer_iterations < 1:
            raise ValueError("max_outer_iterations must be >= 1")
        if not self.knot_spacing > 0 or not 0 < self.dwell_tolerance < 1:
            raise ValueError("knot_spacing must be > 0 and 0 < dwell_tolerance < 1")
        if self.workers is not None and self.workers < 1:
            raise ValueError("workers must be >= 1 or None")
        if not all(0 < f < 1 for f in self.fallback_fractions):
            raise ValueError("fallback_fractions must be values in (0, 1)")
        if not self.cruise_fractions or not all(0 < f <= 1 for f in self.cruise_fractions):
            raise ValueError("cruise_fractions must be a non-empty list of values in (0, 1]")
        factor = self.turn_speed_factor
        if factor is not None and not (math.isfinite(factor) and factor > 0):
            raise ValueError("turn_speed_factor must be > 0 or None")


def tour_regions(
    problem: Problem, seed: int = 0, speed: float | None = None
) -> tuple[TourGeometry, list[Region]]:
    """Visit order, entry/exit geometry and the region boundary states (visit order).

    ``speed`` is the cruise speed on the links (m/s, default v_max).
    """
    order = visit_order(problem.centres_xy, seed=seed)
    geometry = tour_geometry(problem.centres_xy, problem.radii, order)
    speeds = np.full(geometry.n, speed or problem.vehicle.v_max)
    return geometry, _regions(problem, geometry, speeds)


def turn_speeds(geometry: TourGeometry, v_max: float, a_max: float, factor: float) -> np.ndarray:
    """Link speeds of the turn-speed candidate: ``min(v_max, factor sqrt(a_max r))`` per link.

    ``r`` is the smaller radius of the link's two discs (m); speeds in m/s, visit order.
    """
    radius = np.minimum(geometry.radii, np.roll(geometry.radii, -1))
    return np.minimum(v_max, factor * np.sqrt(a_max * radius))


def _regions(problem: Problem, geometry: TourGeometry, speeds: np.ndarray) -> list[Region]:
    """Regions in visit order; region k is entered at ``speeds[k - 1]``, left at ``speeds[k]``."""
    incoming = np.roll(speeds, 1)
    return [
        Region(
            poi_id=problem.pois[int(index)].id,
            centre=geometry.centres[k],
            radius=float(geometry.radii[k]),
            p_in=geometry.entry[k],
            v_in=incoming[k] * geometry.entry_direction[k],
            p_out=geometry.exit[k],
            v_out=speeds[k] * geometry.exit_direction[k],
        )
        for k, index in enumerate(geometry.order)
    ]


# ----------------------------------------------------------------------------------------------
# Region searches (cached, optionally in worker processes)
# ----------------------------------------------------------------------------------------------

# region, limits, t_min, tolerance, t_max, knot spacing, guess
_Task = tuple[Region, Limits, float, float, float, float, tuple[float, float] | None]
_SKELETON = 6  # one region in this many (by turn) is searched without a guess


def _search(task: _Task, tick: Callable[[], None] | None = None
            ) -> tuple[DwellResult | None, InfeasibleRegion | None]:
    region, limits, t_min, tolerance, t_max, knot_spacing, guess = task
    try:
        return shortest_feasible_dwell(region, limits, t_min=t_min, rel_tol=tolerance,
                                       t_max=t_max, knot_spacing=knot_spacing,
                                       guess=guess, tick=tick), None
    except InfeasibleRegion as error:
        return None, error


def _search_all(tasks: list[_Task]) -> list[tuple[DwellResult | None, InfeasibleRegion | None]]:
    """:func:`_search` of several tasks (one pool job)."""
    return [_search(task) for task in tasks]


def _windowed(pool: multiprocessing.pool.Pool, function: Callable, jobs: list,
              window: int, tick: Callable[[], None], every: float = 0.2) -> Iterator:
    """``function(job)`` of every job, in order, from ``pool``.

    ``tick`` is called every ``every`` s while waiting (so a progress callback can cancel
    while the workers search). At most ``window`` jobs are handed to the pool at a time.
    ``Pool.imap`` hands every job to the pool's task thread at once, which writes them into
    the workers' pipe; when the results are abandoned (a cancel, a candidate given up) that
    thread can be left blocked on a full pipe, and ``Pool.terminate()`` then waits for it
    forever (seen once: a plan that never returned, its workers exited). With a window
    nothing is left waiting to be written.
    """
    pending: collections.deque = collections.deque()
    queue = iter(jobs)
    for job in itertools.islice(queue, max(1, window)):
        pending.append(pool.apply_async(function, (job,)))
    while pending:
        while True:
            try:
                result = pending[0].get(timeout=every)
                break
            except multiprocessing.TimeoutError:
                tick()
        pending.popleft()
        for job in itertools.islice(queue, 1):
            pending.append(pool.apply_async(function, (job,)))
        yield result


def _worker_count(requested: int | None, tasks: int) -> int:
    """Processes to use: fork only from a single-threaded process (no locks held elsewhere)."""
    if requested is not None:
        return max(1, min(requested, tasks))
    if (tasks < 16 or threading.active_count() > 1 or sys.platform != "linux"
            or multiprocessing.current_process().daemon):  # pool workers cannot fork again
        return 1
    return max(1, min(os.cpu_count() or 1, 4, tasks // 8))


def _quiet_worker() -> None:
    """Pool workers leave Ctrl-C to the planning process (it terminates them, no tracebacks)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class _Pool:
    """A process pool made on first use and kept for the whole plan() call (then closed)."""

    def __init__(self, requested: int | None) -> None:
        self.requested = requested
        self.pool: multiprocessing.pool.Pool | None = None
        self.size = 1

    def get(self, tasks: int) -> multiprocessing.pool.Pool | None:
        if self.pool is None:
            workers = _worker_count(self.requested, tasks)
            if workers <= 1:
                return None
            self.pool = multiprocessing.get_context("fork").Pool(
                workers, initializer=_quiet_worker)
            self.size = workers
        return self.pool

    def close(self, finished: bool = False) -> None:
        """Stop the workers.

        When the plan ``finished``, they finish what they hold and exit (no signals); else
        (a cancel, an error) they are terminated at once.
        """
        if self.pool is not None:
            if finished:
                self.pool.close()
            else:
                self.pool.terminate()  # nothing more is wanted from the workers
            self.pool.join()
            self.pool = None


def _tour_parts_in(pool: _Pool, pois: int, tick: Callable[[], None]
                   ) -> Callable[[Callable, list], Iterator] | None:
    """visit_order's ``map_parts``: the parts of a large tour in the plan's worker processes.

    None (the parts one after the other in this process) below SPLIT_MIN POIs or without
    workers. ``tick`` is called while the workers search (it repeats the last progress, so
    a cancel is noticed).
    """
    workers = pool.get(pois) if pois >= _tour.SPLIT_MIN else None
    if workers is None:
        return None
    return lambda function, jobs: _windowed(workers, function, jobs, pool.size, tick)


class _Infeasible(Exception):
    """Regions (visit-order index, error) that are infeasible at their links' speeds."""

    def __init__(self, failures: list[tuple[int, InfeasibleRegion]]) -> None:
        super().__init__(failures)
        self.failures = failures


class _GiveUp(Exception):
    """A candidate's loop is already longer than worth finishing (lower bound, s)."""


def _shape(region: Region, t_min: float) -> tuple:
    """Regions with equal shapes differ only by their turn (and a rotation)."""
    return (region.radius, round(float(region.v_in @ region.v_in), 9),
            round(float(region.v_out @ region.v_out), 9), t_min)


def _turn(region: Region) -> float:
    """Angle (rad, [0, pi]) between a region's entry and exit velocity."""
    a, b = region.v_in, region.v_out
    norm = float(np.linalg.norm(a) * np.linalg.norm(b))
    if norm == 0.0:
        return 0.0
    return float(np.arccos(np.clip(float(a @ b) / norm, -1.0, 1.0)))


class _RegionSolver:
    """Shortest feasible dwell per (region boundary state, observations), cached."""

    def __init__(self, limits: Limits, rate: float, options: PlanOptions, pool: _Pool,
                 progress: ProgressCallback) -> None:
        self.limits, self.rate, self.options, self.pool = limits, rate, options, pool
        self.progress = progress
        self.cache: dict[tuple, RegionSolution | InfeasibleRegion] = {}
        # shape -> (turn, shortest dwell (DwellResult.root), margin exponent) of solved
        # regions (for guesses)
        self.history: dict[tuple, list[tuple[float, float, float]]] = {}
        self.solves = 0
        self.solver_time = 0.0
        self.search_time = 0.0

    def t_max(self, region: Region, t_min: float) -> float:
        """Give up above this dwell: ``t_min`` plus generous multiples of the natural scales.

        Scales of this region: crossing it, braking from its boundary speed and turning back
        (with the jerk limit's ramps), the physical lower bound.
        """
        a, r = self.limits.a_max, region.radius
        speed = max(float(np.linalg.norm(region.v_in)), float(np.linalg.norm(region.v_out)))
        cruise = min(self.limits.v_max, max(speed, math.sqrt(a * r)))
        natural = 2 * r / cruise + 2 * stopping(speed, self.limits)[1] + 2 * cruise / a
        natural += duration_lower_bound(region, self.limits)
        return t_min + max(30.0, 6.0 * natural)

    @staticmethod
    def key(region: Region, observations: int) -> tuple:
        return (region.poi_id, float(region.v_in @ region.v_in),
                float(region.v_out @ region.v_out), int(observations))

    def dwells(self, regions: list[Region], observations: np.ndarray,
               give_up: float = math.inf, travel: float = 0.0
               ) -> list[RegionSolution | HoverSolution]:
        """Shortest feasible dwell of every region for ``observations`` (visit order).

        Raises _Infeasible listing every region that has none at its boundary speeds, and
        _GiveUp as soon as ``travel`` plus the dwells found so far plus lower bounds of the
        others exceed ``give_up`` seconds (regions with the sharpest turns are searched first,
        their dwells are the longest).
        """
        keys = [self.key(r, d) for r, d in zip(regions, observations, strict=True)]
        missing = [k for k, key in enumerate(keys) if key not in self.cache]
        unique: dict[tuple, int] = {}
        for k in missing:
            unique.setdefault(keys[k], k)
        # congruent regions (same radius, speeds, turn and t_min: a rigid motion apart) are
        # solved once; the others get the moved trajectory
        copies: dict[tuple, list[int]] = {}
        for k in unique.values():
            copies.setdefault(congruence_key(regions[k], int(observations[k]) / self.rate),
                              []).append(k)
        followers = {k: members[0] for members in copies.values() for k in members[1:]}
        jobs = sorted(((key, k) for key, k in unique.items() if k not in followers),
                      key=lambda job: -_turn(regions[job[1]]))
        loop_bound = travel
        floor = {}
        for k, (region, d) in enumerate(zip(regions, observations, strict=True)):
            known = self.cache.get(keys[k])
            if isinstance(known, RegionSolution):
                floor[k] = known.duration
            else:
                floor[k] = duration_lower_bound(region, self.limits, int(d) / self.rate)
            loop_bound += floor[k]
        start = time.perf_counter()
        tolerance, spacing = self.options.dwell_tolerance, self.options.knot_spacing
        rate = self.rate

        def t_min(k: int) -> float:
            return int(observations[k]) / rate

        def task(k: int, guided: bool) -> _Task:
            guess = self._guess(regions[k], t_min(k)) if guided else None
            return (regions[k], self.limits, t_min(k), tolerance,
                    self.t_max(regions[k], t_min(k)), spacing, guess)

        # Regions of one shape (radius, boundary speeds, t_min) differ by their turn only and
        # their answers vary smoothly with it: a skeleton spread over the turns is searched
        # from the lower bound, the others start from a neighbour's answer and exponent.
        shapes: dict[tuple, list[int]] = {}
        for _, k in jobs:
            shapes.setdefault(_shape(regions[k], t_min(k)), []).append(k)
        skeleton: list[int] = []
        rest: list[int] = []
        for shape, members in shapes.items():
            if len(self.history.get(shape, ())) >= 3:
                rest += members
                continue
            members = sorted(members, key=lambda k: _turn(regions[k]))
            picked = set(range(0, len(members), _SKELETON)) | {len(members) - 1}
            skeleton += [m for i, m in enumerate(members) if i in picked]
            rest += [m for i, m in enumerate(members) if i not in picked]
        order = {k: i for i, (_, k) in enumerate(jobs)}  # sharpest turns first (give_up)
        skeleton.sort(key=order.__getitem__)
        rest.sort(key=order.__getitem__)
        self.progress("regions", 0.0)
        done = 0
        try:
            for batch, guided in ((skeleton, False), (rest, True)):
                # the guesses of a batch come from what was solved before it, so the plan is
                # the same with any number of worker processes
                tasks = [task(k, guided) for k in batch]
                pool = self.pool.get(len(jobs)) if len(jobs) >= 16 and len(batch) >= 4 else None
                fraction = done / max(1, len(jobs))

                def tick(fraction: float = fraction) -> None:
                    self.progress("regions", fraction)

                if pool is not None:
                    chunk = max(1, min(8, len(batch) // (8 * self.pool.size)))
                    chunks = [tasks[i:i + chunk] for i in range(0, len(tasks), chunk)]
                    parts = _windowed(pool, _search_all, chunks, 3 * self.pool.size, tick)
                    outcomes = (outcome for part in parts for outcome in part)
                else:  # in this process: the search itself reports after every SOCP
                    outcomes = (_search(t, tick) for t in tasks)
                for k, outcome in zip(batch, outcomes, strict=True):
                    self._store(keys[k], outcome, regions[k], t_min(k))
                    done += 1
                    self.progress("regions", done / len(jobs))
                    found = self.cache[keys[k]]
                    if isinstance(found, RegionSolution):
                        loop_bound += found.duration - floor[k]
                        floor[k] = found.duration
                    if loop_bound > give_up:
                        raise _GiveUp(loop_bound)
            lost = []
            for k, leader in followers.items():
                found = self.cache[keys[leader]]
                moved = (transplant(found, regions[leader], regions[k], self.limits)
                         if isinstance(found, (RegionSolution, HoverSolution)) else found)
                if moved is None:
                    lost.append(k)  # numerically not close enough: search it
                else:
                    self.cache[keys[k]] = moved
            for k in lost:
                self._store(keys[k], _search(task(k, False)), regions[k], t_min(k))
        finally:
            self.search_time += time.perf_counter() - start
        failures = [(k, self.cache[key]) for k, key in enumerate(keys)
                    if isinstance(self.cache[key], InfeasibleRegion)]
        if failures:
            raise _Infeasible(failures)  # type: ignore[arg-type]
        return [self.cache[key] for key in keys]  # type: ignore[misc]

    def _guess(self, region: Region, t_min: float) -> tuple[float, float] | None:
        """(shortest dwell, exponent) from the solved regions of this shape nearest in turn."""
        solved = self.history.get(_shape(region, t_min))
        if not solved:
            return None
        turn = _turn(region)
        below = [item for item in solved if item[0] <= turn]
        above = [item for item in solved if item[0] > turn]
        left = max(below, default=None)
        right = min(above, default=None)
        near = [item for item in (left, right) if item is not None and abs(item[0] - turn) < 0.3]
        if not near:
            return None
        if len(near) == 2 and right is not None and left is not None and right[0] > left[0]:
            weight = (turn - left[0]) / (right[0] - left[0])
            answer = left[1] + weight * (right[1] - left[1])
        else:
            answer = near[0][1]
        exponents = [item[2] for item in near if math.isfinite(item[2])]
        return answer, (sum(exponents) / len(exponents) if exponents else 1.0)

    def _store(self, key: tuple, outcome: tuple[DwellResult | None, InfeasibleRegion | None],
               region: Region, t_min: float) -> None:
        result, error = outcome
        if result is None:
            assert error is not None
            self.cache[key] = error
            return
        self.solves += result.n_solves
        self.solver_time += result.solver_time_s
        self.cache[key] = result.solution
        if result.solution.duration > result.lower_bound * (1.0 + 1e-6):  # not at a bound
            root = result.root if math.isfinite(result.root) else result.solution.duration
            self.history.setdefault(_shape(region, t_min), []).append(
                (_turn(region), root, result.exponent))

    def stretched(self, region: Region, current: RegionSolution | HoverSolution,
                  duration: float) -> RegionSolution | HoverSolution:
        """``region``'s trajectory for the longer dwell ``duration`` (may be infeasible).

        A hover is simply longer; a spline is solved again at ``duration``, and when that
        fails (or needs too many knots) the region stops and hovers at its centre instead.
        """
        if isinstance(current, HoverSolution):
            return replace(current, hover=current.hover + duration - current.duration)
        start = time.perf_counter()
        try:
            solution = None
            if not needs_hover(region, duration):
                solution = feasible_trajectory(region, self.limits, duration,
                                               knot_spacing=self.options.knot_spacing)
                self.solves += 1
                self.solver_time += solution.solve_time_s
            if solution is not None and solution.feasible:
                return solution
            try:
                halves = hover_halves(region, self.limits, rel_tol=self.options.dwell_tolerance,
                                      knot_spacing=self.options.knot_spacing)
            except InfeasibleRegion:
                return solution if solution is not None else current
            self.solves += halves[0].n_solves + halves[1].n_solves
            self.solver_time += halves[0].solver_time_s + halves[1].solver_time_s
            hovered = hover_solution(region, halves, duration)
            return hovered if hovered is not None else (solution or current)
        finally:
            self.search_time += time.perf_counter() - start


# ----------------------------------------------------------------------------------------------
# One plan at given link speeds
# ----------------------------------------------------------------------------------------------


def _observations(data: GkaInput, options: PlanOptions, tick: Callable[[], None]) -> GkaResult:
    greedy = greedy_knockdown(data, progress=tick)
    if options.observations == "gka":
        return greedy
    return optimal_observations(data, start=greedy, progress=tick)


def _snap_loop(
    solver: _RegionSolver, regions: list[Region], durations: list[RegionSolution],
    travel: float, rate: float,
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
            solver.progress("stretch", 0.0)
            candidate = solver.stretched(regions[index], durations[index],
                                         durations[index].duration + stretch)
            if candidate.feasible and candidate.duration > durations[index].duration:
                snapped = list(durations)
                snapped[index] = candidate
                info.update(stretched_region=regions[index].poi_id, stretch=stretch)
                return snapped, k + extra_samples, info
    raise PlanningError(
        "cannot stretch the loop to a whole number of sampling periods: no region is feasible "
        "with a longer dwell"
    )


def _build_trajectory(
    problem: Problem, geometry: TourGeometry, regions: list[Region],
    solutions: list[RegionSolution], period: float, speeds: np.ndarray,
    detours: Detours | None = None,
) -> Trajectory:
    altitude = problem.vehicle.altitude
    segments: list[LineSegment | SplineSegment] = []
    dwell: dict[str, tuple[float, float]] = {}
    clock = 0.0
    def spline(part: RegionSolution, start_time: float, poi_id: str) -> SplineSegment:
        points = np.column_stack([part.control_points,
                                  np.full(part.control_points.shape[0], altitude)])
        return SplineSegment(start_time, part.duration, part.dt, points, poi_id=poi_id)

    for k, (region, solution) in enumerate(zip(regions, solutions, strict=True)):
        poi_id = str(region.poi_id)
        dwell[poi_id] = (clock, clock + solution.duration)
        if isinstance(solution, HoverSolution):  # arrive, hover at the centre, depart
            segments.append(spline(solution.arrive, clock, poi_id))
            clock += solution.arrive.duration
            if solution.hover > 0.0:
                segments.append(LineSegment(clock, solution.hover,
                                            np.array([*solution.centre, altitude]),
                                            np.zeros(3)))
                clock += solution.hover
            segments.append(spline(solution.depart, clock, poi_id))
            clock += solution.depart.duration
        else:
            segments.append(spline(solution, clock, poi_id))
            clock += solution.duration
        if detours is not None and geometry.links[k] is not None:
            bent = detours.spline(k, float(speeds[k]))
            points = np.column_stack([bent.control_points,
                                      np.full(bent.control_points.shape[0], altitude)])
            segments.append(SplineSegment(clock, bent.duration, bent.dt, points))
            clock += bent.duration
            continue
        link = float(geometry.link_length[k]) / float(speeds[k])
        if link > 0:
            start = np.array([*geometry.exit[k], altitude])
            velocity = np.array([*(speeds[k] * geometry.exit_direction[k]), 0.0])
            segments.append(LineSegment(clock, link, start, velocity))
            clock += link
    return Trajectory(period=period, segments=tuple(segments), dwell=dwell)


def _fallback_speeds(base: float, options: PlanOptions, v_max: float) -> list[float]:
    """Speeds to try, slowest last, for the links of a region infeasible at ``base`` m/s."""
    speeds = [base * f for f in options.fallback_fractions]
    if speeds:
        floor = _FALLBACK_FLOOR * v_max
        while speeds[-1] * _FALLBACK_STEP >= floor:
            speeds.append(speeds[-1] * _FALLBACK_STEP)
    return speeds


def _refused(region: Region, speed: float, limits: Limits, t_min: float) -> bool:
    """True if the braking check refuses ``region`` entered and left at ``speed`` m/s."""
    slower = replace(region, v_in=region.v_in * (speed / max(np.linalg.norm(region.v_in), 1e-300)),
                     v_out=region.v_out * (speed / max(np.linalg.norm(region.v_out), 1e-300)))
    return dwell_impossible_reason(slower, limits, t_min) is not None


def _speed_list(speeds: list[float]) -> str:
    """``"16, 12, 8, ..., 0.24, 0.16"`` (m/s)."""
    shown = [f"{s:.3g}" for s in speeds]
    return ", ".join(shown if len(shown) <= 6 else [*shown[:3], "...", *shown[-2:]])


def _max_observations(regions: list[Region], rate: float) -> np.ndarray:
    """Most observations per region the optimisers may ask for (keeps loops bounded).

    The dwell one spline of ``MAX_INTERVALS`` can fly (its boundary control points lie
    ``|v| dt`` from the entry/exit point and must stay in the disc, so ``dt <= r / |v|``),
    ``0.9 MAX_INTERVALS r / |v|``: far more than any loop of the paper's kind needs; an exact
    optimum beyond it (one noisy POI whose rivals hardly change) would be a loop of days for a
    bound a few per mille lower.
    """
    speed = np.array([max(np.linalg.norm(r.v_in), np.linalg.norm(r.v_out)) for r in regions])
    radius = np.array([r.radius for r in regions])
    longest = 0.9 * MAX_INTERVALS * radius / np.maximum(speed, 1e-9)
    return np.maximum(np.floor(longest * rate), 1).astype(np.int64)


def _plan_at_speeds(
    problem: Problem, options: PlanOptions, geometry: TourGeometry, speeds: np.ndarray,
    pool: _Pool, report: ProgressCallback, chosen: dict[int, tuple[float, str]] | None = None,
    give_up: float = math.inf, detours: Detours | None = None,
) -> Plan:
    """One f-TOP plan with link k flown at ``speeds[k]`` m/s (slowed per link where needed).

    ``chosen``: regions whose size already made their links slower than the others (region
    -> (speed, why)); reported with the slowdowns that infeasibility forces here. Raises
    _GiveUp when the loop is sure to exceed ``give_up`` seconds.
    """
    started = time.perf_counter()
    vehicle = problem.vehicle
    rate = problem.sampling_rate
    limits = Limits(vehicle.v_max, vehicle.a_max, vehicle.j_max)
    order = geometry.order
    w = problem.process_noise[order]
    v = problem.measurement_noise[order]
    speeds = np.asarray(speeds, dtype=float).copy()
    solver = _RegionSolver(limits, rate, options, pool, report)
    slowed: dict[int, tuple[float, str]] = dict(chosen or {})  # region -> (speed, why)
    tried: dict[int, list[float]] = {}
    pending: dict[int, list[float]] = {}
    gka_time = 0.0

    def tick() -> None:
        report("observations", 0.5)

    while True:
        regions = _regions(problem, geometry, speeds)
        travel = float(np.sum(geometry.link_length / speeds))
        if detours is not None:
            try:
                travel = detours.travel(speeds)
            except LinkTooFast as fast:  # a bend too sharp for its speed: slow that link
                k, speed = fast.link, float(speeds[fast.link])
                slower = speed * _FALLBACK_STEP
                if slower < _FALLBACK_FLOOR * vehicle.v_max:
                    raise PlanningError(f"{fast} (also with the link slowed to "
                                        f"{speed:.3g} m/s)") from None
                speeds[k] = slower
                slowed[k] = (slower, f"its link around the zones bends too sharply for "
                             f"{speed:.3g} m/s")
                continue
        most = _max_observations(regions, rate)
        t0 = time.perf_counter()
        report("observations", 0.0)
        result = _observations(GkaInput(w, v, rate, travel, np.zeros(len(regions)), most),
                               options, tick)
        gka_time += time.perf_counter() - t0
        d = result.observations
        history: list[dict] = [{"observations": int(d.sum()), "bound": result.max_variance}]
        converged = False
        try:
            for _ in range(options.max_outer_iterations):
                solutions = solver.dwells(regions, d, give_up, travel)
                dwell = np.array([s.duration for s in solutions])
                t0 = time.perf_counter()
                most = np.maximum(most, np.floor(dwell * rate + 1e-9).astype(np.int64))
                result = _observations(GkaInput(w, v, rate, travel, dwell, most), options, tick)
                gka_time += time.perf_counter() - t0
                report("observations", 1.0)
                history.append({"observations": int(result.observations.sum()),
                                "bound": result.max_variance,
                                "loop_time": result.loop_time})
                if np.array_equal(result.observations, d):
                    converged = True
                    break
                d = result.observations
            solutions = solver.dwells(regions, d, give_up, travel)
        except _Infeasible as infeasible:
            for k, error in infeasible.failures:
                base = max(speeds[k - 1], speeds[k])
                if k not in pending:
                    pending[k] = _fallback_speeds(base, options, vehicle.v_max)
                    tried[k] = [base]
                # skip (without solving anything) speeds the braking check already refuses;
                # if even the slowest is refused, the region is infeasible at every one
                while pending[k] and _refused(regions[k], pending[k][0], limits, d[k] / rate):
                    tried[k].append(pending[k].pop(0))
                if not pending[k]:
                    raise InfeasibleRegion(
                        error.poi_id,
                        f"{error.reason} (also with links flown at {_speed_list(tried[k])} m/s)",
                    ) from None
                slower = pending[k].pop(0)
                tried[k].append(slower)
                slowed[k] = (slower, error.reason)
                n = len(speeds)
                speeds[(k - 1) % n] = min(speeds[(k - 1) % n], slower)
                speeds[k] = min(speeds[k], slower)
            continue
        break

    solutions, samples, snap = _snap_loop(solver, regions, solutions, travel, rate)
    period = samples / rate
    trajectory = _build_trajectory(problem, geometry, regions, solutions, period, speeds,
                                   detours)
    discs = (geometry.centres, geometry.radii)
    if detours is not None:  # observation discs, not the free discs flown in
        discs = (problem.centres_xy[order], problem.radii[order])

    t0 = time.perf_counter()
    report("bound", 0.0)
    intervals = region_intervals(trajectory, *discs,
                                 progress=lambda f: report("bound", 0.5 * f))
    peaks_visit, observed_visit = worst_phase_bound(
        intervals, w, v, rate, samples, progress=lambda f: report("bound", 0.5 + 0.5 * f))
    bound_time = time.perf_counter() - t0
    report("bound", 1.0)

    count = len(problem.pois)
    peaks = np.empty(count)
    observations = np.empty(count, dtype=np.int64)
    peaks[order] = peaks_visit
    observations[order] = observed_visit
    ids = tuple(p.id for p in problem.pois)
    region_times = [s.duration for s in solutions]
    slowdowns = tuple(Slowdown(str(regions[k].poi_id), float(speed), reason)
                      for k, (speed, reason) in sorted(slowed.items()))
    stats = {
        "planning_time_s": time.perf_counter() - started,
        "cruise_speed": float(speeds.max()),
        "link_speed_min": float(speeds.min()),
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
        "slowed_links": 2 * len(slowdowns),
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
        cruise_speed=float(speeds.max()),
        link_speeds=tuple(float(s) for s in speeds),
        slowdowns=slowdowns,
    )


_Candidate = tuple[str, np.ndarray, dict[int, tuple[float, str]]]


def _candidates(geometry: TourGeometry, problem: Problem, options: PlanOptions
                ) -> list[_Candidate]:
    """(label, link speeds, regions that made links slower) of every candidate plan.

    The turn-speed candidate comes first (when it differs from v_max somewhere: it usually
    wins then, and the others can be abandoned early), then ``cruise_fractions`` in order.
    """
    v_max, a_max = problem.vehicle.v_max, problem.vehicle.a_max
    found: list[_Candidate] = []
    factor = options.turn_speed_factor
    if factor is not None:
        turn = turn_speeds(geometry, v_max, a_max, factor)
        if np.any(turn < v_max * (1.0 - 1e-9)):
            top = float(turn.max())
            chosen: dict[int, tuple[float, str]] = {}
            region_speed = np.minimum(v_max, factor * np.sqrt(a_max * geometry.radii))
            for k in np.flatnonzero(region_speed < top * (1.0 - 1e-9)):
                chosen[int(k)] = (float(region_speed[k]), (
                    f"a disc of radius {geometry.radii[k]:g} m: its links at "
                    f"{factor:g} sqrt(a_max r)"))
            found.append((f"turn speed {factor:g} sqrt(a_max r)", turn, chosen))
    for fraction in options.cruise_fractions:
        speeds = np.full(geometry.n, fraction * v_max)
        if not any(np.array_equal(speeds, other[1]) for other in found):
            found.append((f"{fraction:g} v_max", speeds, {}))
    return found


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
        ProblemError: the problem has values outside :data:`.problem.RANGES` (or overlapping
            regions, duplicate ids...): :func:`.problem.check_problem`.
        InfeasibleRegion: a region has no feasible dwell even with its links slowed to the
            slowest fallback speed (names the POI, the cause and the speeds tried).
        PlanningError: any other reason the plan cannot be made.
        Whatever ``progress`` raises (e.g. :class:`ftop_core.errors.PlanCancelled`).
    """
    options = options or PlanOptions()
    report = progress or _no_progress
    started = time.perf_counter()
    check_problem(problem)
    pool = _Pool(options.workers)
    finished = False
    try:
        tour_done = [0.0]  # the tour's last progress, repeated while workers search parts

        def tour_progress(fraction: float) -> None:
            tour_done[0] = fraction
            report("tour", fraction)

        tour_progress(0.0)
        detours: Detours | None = None
        if problem.zones is None:
            if options.visit_order is not None:
                order = np.array(options.visit_order, dtype=np.intp)
                if sorted(order.tolist()) != list(range(len(problem.pois))):
                    raise PlanningError("PlanOptions.visit_order: not an order of the problem's "
                                        f"{len(problem.pois)} POIs")
            else:
                order = visit_order(
                    problem.centres_xy, seed=options.tour_seed, progress=tour_progress,
                    map_parts=_tour_parts_in(pool, len(problem.pois),
                                             lambda: report("tour", tour_done[0])))
            geometry = tour_geometry(problem.centres_xy, problem.radii, order)
        else:
            if options.visit_order is not None:
                raise PlanningError("PlanOptions.visit_order: not supported with zones (the "
                                    "tour follows the free paths)")
            geometry, detours, free_discs = _zoned_tour(problem, options)
        report("tour", 1.0)
        tour_time = time.perf_counter() - started
        best: Plan | None = None
        failure: InfeasibleRegion | None = None
        tried: list[dict] = []
        for label, speeds, chosen in _candidates(geometry, problem, options):
            give_up = math.inf
            if best is not None:
                give_up = _GIVE_UP * float(best.stats["unstretched_loop_time"])
            try:
                candidate = _plan_at_speeds(problem, options, geometry, speeds, pool, report,
                                            chosen, give_up, detours)
            except _GiveUp as gave_up:
                tried.append({"candidate": label, "cruise_speed": float(speeds.max()),
                              "abandoned_at_loop_time": float(gave_up.args[0])})
                continue
            except InfeasibleRegion as error:
                failure = failure or error
                tried.append({"candidate": label, "cruise_speed": float(speeds.max()),
                              "error": str(error)})
                continue
            tried.append({"candidate": label, "cruise_speed": candidate.cruise_speed,
                          "max_variance": candidate.max_variance,
                          "loop_time": candidate.loop_time,
                          "slowed_links": candidate.stats["slowed_links"]})
            if best is None or candidate.max_variance < best.max_variance:
                best = candidate
        finished = True
    finally:
        pool.close(finished)
    if best is None:
        assert failure is not None
        raise failure
    sorties = None
    if problem.endurance is not None:
        report("sorties", 0.0)
        limits = Limits(problem.vehicle.v_max, problem.vehicle.a_max, problem.vehicle.j_max)
        sorties = plan_sorties(problem, best.trajectory, best.peak_variance, limits)
        report("sorties", 1.0)
    stats = dict(best.stats)
    if detours is not None:
        report("zones", 0.0)
        stats["zones"] = _zone_report(problem, options, best, detours, free_discs, report)
        report("zones", 1.0)
    stats.update(planning_time_s=time.perf_counter() - started, tour_time_s=tour_time,
                 cruise_candidates=tried)
    return replace(best, stats=stats, sorties=sorties)


# ----------------------------------------------------------------------------------------------
# Zones: the tour around them and the check of what was planned
# ----------------------------------------------------------------------------------------------


def _zoned_tour(problem: Problem, options: PlanOptions
                ) -> tuple[TourGeometry, Detours, list[FreeDisc]]:
    """Free discs, shortest free paths between them, their tour and its links (zones)."""
    assert problem.zones is not None
    space = FreeSpace(problem.zones)
    free_discs = [space.free_disc(c, r) for c, r in zip(problem.centres_xy, problem.radii,
                                                         strict=True)]
    centres = np.array([d.centre for d in free_discs])
    radii = np.array([d.radius for d in free_discs])
    length, paths = space.paths(centres)
    if not np.all(np.isfinite(length)):
        a, b = (int(x[0]) for x in np.nonzero(~np.isfinite(length)))
        raise PlanningError(f"no free path from POI {problem.pois[a].id!r} to "
                            f"{problem.pois[b].id!r} inside the fence and around the keep-out "
                            f"zones (clearance_m {problem.zones.clearance_m:g} m)")
    start = visit_order(centres, seed=options.tour_seed)
    order = visit_order_matrix(length, seed=options.tour_seed, start=start)
    geometry = path_tour_geometry(centres, radii, order, paths)
    limits = Limits(problem.vehicle.v_max, problem.vehicle.a_max, problem.vehicle.j_max)
    return geometry, Detours(geometry, space, limits, options.knot_spacing), free_discs


def _zone_report(problem: Problem, options: PlanOptions, best: Plan, detours: Detours,
                 free_discs: list[FreeDisc], report: ProgressCallback) -> dict:
    """Dense check of the planned loop against the zones as given, and what they cost.

    Every ``clearance / (50 v_max)`` s of the loop (at most clearance / 50 m apart) the
    position's distance to every zone boundary (exact shapes, no inflation) must be at least
    ``clearance_m``; the smallest is reported (within clearance / 100 of the true minimum).
    Raises PlanningError otherwise (it would be a bug: every piece is certified by its cell).
    """
    zones = problem.zones
    assert zones is not None
    clearance = zones.clearance_m
    step = clearance / (50.0 * problem.vehicle.v_max)
    times = np.arange(0.0, best.loop_time, step)
    smallest, nearest = math.inf, ""
    for chunk in np.array_split(times, max(1, times.size // 20000)):
        xy = best.trajectory.sample(chunk).position[:, :2]
        distance, names = zone_distance(xy, zones)
        if distance.size:
            k = int(np.argmin(distance.min(axis=0)))
            if float(distance[:, k].min()) < smallest:
                smallest, nearest = float(distance[:, k].min()), names[k]
    if smallest < clearance * (1.0 - 1e-6):
        raise PlanningError(f"the planned loop comes {smallest:.3f} m from {nearest}, closer "
                            f"than clearance_m {clearance:g} m (a planner fault)")
    found = {
        "clearance_m": clearance,
        "clearance_min_m": smallest,
        "nearest_zone": nearest,
        "check_step_s": step,
        "detour_links": len(detours.bent),
        "corridor_socp_count": detours.solves,
        "corridor_socp_time_s": detours.solve_time_s,
        "shrunk_discs": [{"poi": p.id, "radius": p.radius, "free_radius": d.radius,
                          "limited_by": d.limited_by}
                         for p, d in zip(problem.pois, free_discs, strict=True)
                         if d.limited_by],
        "loop_time_s": best.loop_time,
    }
    if options.compare_without_zones:  # progress (and a cancel) as the stage "zones"
        free = plan(replace(problem, zones=None), options,
                    progress=lambda stage, fraction: report("zones", 0.5))
        found["loop_time_without_zones_s"] = free.loop_time
        found["max_variance_without_zones"] = free.max_variance
    return found
