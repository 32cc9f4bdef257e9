"""f-TOP plans for a fleet of K vehicles (issue 19): a partition or one shared loop.

Two strategies (``Fleet.strategy``; "auto" plans both and keeps the lower worst bound among
the separated ones):

- ``partition``: the POIs are split among the vehicles to minimise the fleet's WORST bound
  (:mod:`.partition`); every vehicle flies its own f-TOP loop over its part (planned with its
  own limits and altitude), the vehicles' plans made in parallel on a worker pool. The loops
  have unrelated periods, so the vehicles' relative phase drifts through every value:
  separation is checked on the paths (:func:`.separation.min_distance_in_space`).
- ``shared``: one f-TOP loop over all POIs (planned with the lowest limits of the fleet),
  flown by the K vehicles spaced evenly in phase: vehicle k flies the loop at time
  ``t + k T / K``. Each POI is then observed K times per period T. The bound is exact: the
  intervals each vehicle spends in each disc (:func:`.observability.region_intervals`), shifted
  by the phases and merged, give the fleet's observation pattern over the common period T,
  whose worst sampling phase :func:`.observability.worst_phase_bound` evaluates as for one
  vehicle (one filter at f_s, a POI is observed at a sample when any vehicle is in its disc).
  Separation is checked over the common period at the same instants
  (:func:`.separation.min_distance_in_time`).

A plan whose vehicles come closer than ``fleet.min_separation_m`` (3-D, so altitude layers
given per vehicle count) is refused with the reason; with "auto" the other strategy may
still be chosen.

plan.json of a fleet (K >= 2; one vehicle keeps today's format, :mod:`.planfile`)::

    {"format": "ftop.plan", "version": 1, "method": "ftop", "max_variance": fleet's worst,
     "sampling_rate_hz": f_s,
     "pois": [{"id", "vehicle": id or null (shared), "observations", "peak_variance"}],
     "fleet": {"strategy", "vehicle_count", "min_separation_m", "separation_check":
               "time" or "paths", "closest_m", "closest_guaranteed_m", "closest_vehicles",
               "closest_time_s", "common_period_s", "candidates": [...]},
     "vehicles": [{"id", "namespace", "phase_s", "altitude", "start", "base",
                   ... every key of a one-vehicle plan.json (its POIs, trajectory, loop_time,
                   max_variance, ...)}],
     "stats": {...}}

A vehicle's entry is a complete one-vehicle plan (:func:`.planfile.plan_from_dict` reads it);
the vehicle flies its ``trajectory`` at loop time ``(t + phase_s) mod loop_time``, ``t`` the
fleet's time since the common start, at its own altitude (the trajectory's z).
"""

from __future__ import annotations

import math
import multiprocessing
import os
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import PlanFormatError, PlanningError
from ..fileio import read_text, write_text_atomic
from .observability import merge_intervals, region_intervals, worst_phase_bound
from .partition import LARGE, PartitionInput, partition_pois
from .plan import PlanOptions, _quiet_worker, plan
from .planfile import PLAN_FORMAT_VERSION, Plan, _json_value, plan_from_dict, plan_to_dict
from .problem import Fleet, FleetVehicle, Problem, ProblemError, Vehicle, check_problem
from .separation import Closest, close_path_times, min_distance_in_space, min_distance_in_time
from .trajectory import LineSegment, SplineSegment, Trajectory

__all__ = ["FleetOptions", "FleetPlan", "VehiclePlan", "plan_fleet", "shared_loop_bound",
           "single_vehicle_problem", "fleet_plan_to_dict", "save_fleet_plan",
           "load_fleet_plan", "at_altitude"]

STRATEGIES = ("partition", "shared")


@dataclass(frozen=True)
class FleetOptions:
    """Options of :func:`plan_fleet`.

    Attributes:
        strategy: "auto", "partition" or "shared"; None: the problem's ``fleet.strategy``.
        plan_options: options of every vehicle's (or the shared loop's) ``plan()``.
        workers: processes for the plans (None: up to the cores, at most 4, when the caller
            is single-threaded; 1: in this process).
        separation_dt: sampling step of the separation check over the common period, s.
        path_spacing: sampling spacing of the path check, m.
        seed: seed of the partition's first tours.
    """

    strategy: str | None = None
    plan_options: PlanOptions = field(default_factory=PlanOptions)
    workers: int | None = None
    separation_dt: float = 0.05
    path_spacing: float = 0.5
    seed: int = 0


@dataclass(frozen=True)
class VehiclePlan:
    """One vehicle's part of a fleet plan.

    ``plan`` is a complete one-vehicle plan (its trajectory at the vehicle's altitude, its
    POIs and their bounds; for a shared loop the bounds of the whole fleet). The vehicle flies
    ``plan.trajectory`` at loop time ``(t + phase_s) mod plan.loop_time``.
    """

    vehicle: FleetVehicle
    plan: Plan
    phase_s: float


@dataclass(frozen=True)
class FleetPlan:
    """A plan for K >= 2 vehicles (module docstring)."""

    strategy: str
    vehicles: tuple[VehiclePlan, ...]
    poi_ids: tuple[str, ...]
    owner: tuple[str | None, ...]  # vehicle id of each POI (problem order); None: shared
    observations: np.ndarray  # (N,) guaranteed observations per loop of its vehicle(s)
    peak_variance: np.ndarray  # (N,) bound of each POI, problem order
    max_variance: float
    sampling_rate: float
    min_separation_m: float
    separation_check: str  # "time" (common period) or "paths"
    closest: Closest | None
    common_period: float | None
    stats: dict[str, Any] = field(default_factory=dict)


# ------------------------------------------------------------------------------ helpers


def single_vehicle_problem(problem: Problem) -> Problem:
    """The one-vehicle problem of a fleet of one (its own limits), or the problem itself."""
    if problem.fleet is None:
        return problem
    if len(problem.fleet.vehicles) != 1:
        raise ValueError("single_vehicle_problem: the fleet has more than one vehicle")
    return replace(problem, vehicle=problem.fleet.vehicles[0].limits(problem.vehicle),
                   fleet=None)


def at_altitude(trajectory: Trajectory, altitude: float) -> Trajectory:
    """The same loop flown ``altitude - z`` higher (z: the loop's constant height, m)."""
    first = trajectory.segments[0]
    z = float(first.start[2] if isinstance(first, LineSegment) else first.control_points[0, 2])
    lift = float(altitude) - z
    if lift == 0.0:
        return trajectory
    moved: list[LineSegment | SplineSegment] = []
    for segment in trajectory.segments:
        if isinstance(segment, LineSegment):
            moved.append(replace(segment, start=segment.start + np.array([0.0, 0.0, lift])))
        else:
            points = segment.control_points.copy()
            points[:, 2] += lift
            moved.append(replace(segment, control_points=points))
    return Trajectory(period=trajectory.period, segments=tuple(moved), dwell=trajectory.dwell)


def shared_loop_bound(trajectory: Trajectory, problem: Problem, vehicles: int,
                      sampling_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """(peak variance, guaranteed observations per period) of every POI (problem order).

    ``vehicles`` fly ``trajectory`` (period T, a whole number of samples) at phases
    ``k T / vehicles``; one filter samples at f_s at any phase (the worst is taken) and a POI
    is observed at a sample when any vehicle is inside its disc. Exact (module docstring).
    """
    period = trajectory.period
    samples = round(period * sampling_rate)
    alone = region_intervals(trajectory, problem.centres_xy, problem.radii)
    poi: list[np.ndarray] = []
    t_in: list[np.ndarray] = []
    t_out: list[np.ndarray] = []
    for k in range(vehicles):
        # vehicle k is at loop time t + k T / K at fleet time t: its passes come k T / K earlier
        shift = -k * period / vehicles
        for index, (starts, ends) in enumerate(zip(alone.starts, alone.ends, strict=True)):
            begin = np.mod(starts + shift, period)
            finish = begin + (ends - starts)
            inside = finish <= period
            poi += [np.full(int(inside.sum()), index), np.full(int((~inside).sum()) * 2, index)]
            t_in += [begin[inside], begin[~inside], np.zeros(int((~inside).sum()))]
            t_out += [finish[inside], np.full(int((~inside).sum()), period),
                      finish[~inside] - period]
    merged = merge_intervals(np.concatenate(poi), np.concatenate(t_in), np.concatenate(t_out),
                             len(problem.pois), period)
    return worst_phase_bound(merged, problem.process_noise, problem.measurement_noise,
                             sampling_rate, samples)


def _fleet_limits(problem: Problem, fleet: Fleet) -> Vehicle:
    """The lowest limits of the fleet (a loop every vehicle can fly)."""
    own = [v.limits(problem.vehicle) for v in fleet.vehicles]
    jerks = [v.j_max for v in own if v.j_max is not None]
    return Vehicle(v_max=min(v.v_max for v in own), a_max=min(v.a_max for v in own),
                   altitude=problem.vehicle.altitude, j_max=min(jerks) if jerks else None)


def _plan_job(job: tuple[Problem, PlanOptions]) -> tuple[str, Any]:
    """One plan() in a worker: ("ok", Plan) or ("error", message)."""
    problem, options = job
    try:
        return "ok", plan(problem, options)
    except (PlanningError, ProblemError) as error:
        return "error", f"{type(error).__name__}: {error}"


def _worker_count(requested: int | None, jobs: int) -> int:
    if requested is not None:
        return max(1, min(requested, jobs))
    if (threading.active_count() > 1 or sys.platform != "linux"
            or multiprocessing.current_process().daemon):
        return 1
    return max(1, min(os.cpu_count() or 1, 4, jobs))


class _Runner:
    """plan() jobs on a fork pool (each plan single-process inside), or here one by one.

    Jobs submitted early (the shared loop) run while this process partitions the POIs.
    """

    def __init__(self, workers: int | None, jobs: int,
                 progress: Callable[[str, float], None]) -> None:
        self.count = _worker_count(workers, jobs)
        self.expected = jobs
        self.progress = progress
        self.pool = (multiprocessing.get_context("fork").Pool(self.count,
                                                              initializer=_quiet_worker)
                     if self.count > 1 else None)
        self.jobs: list[tuple[Problem, PlanOptions]] = []
        self.handles: list[Any] = []
        self.results: dict[int, tuple[str, Any]] = {}

    def submit(self, problem: Problem, options: PlanOptions) -> int:
        """Queue one plan; returns its index."""
        if self.pool is not None:
            options = replace(options, workers=1)
        self.jobs.append((problem, options))
        self.handles.append(None if self.pool is None
                            else self.pool.apply_async(_plan_job, (self.jobs[-1],)))
        return len(self.jobs) - 1

    def gather(self, indices: list[int]) -> list[tuple[str, Any]]:
        """("ok", Plan) or ("error", message) of the jobs ``indices``, in that order."""
        results = self.results
        total = max(1, len(self.jobs))
        while not all(k in results for k in indices):
            for k in indices:
                if k in results:
                    continue
                handle = self.handles[k]
                if handle is None:
                    results[k] = _plan_job(self.jobs[k])
                elif handle.ready():
                    results[k] = handle.get()
                else:
                    continue
                self.progress("vehicles", len(results) / total)
            if not all(k in results for k in indices):
                time.sleep(0.02)
        return [results[k] for k in indices]

    def close(self, finished: bool) -> None:
        """Stop the workers (at once unless ``finished``)."""
        if self.pool is not None:
            if finished:
                self.pool.close()
            else:
                self.pool.terminate()
            self.pool.join()
            self.pool = None


def _separated(closest: Closest | None, fleet: Fleet) -> str | None:
    """None when separated, else why not."""
    if closest is None or fleet.min_separation_m <= 0:
        return None
    if closest.guaranteed >= fleet.min_separation_m:
        return None
    a, b = fleet.vehicles[closest.first].id, fleet.vehicles[closest.second].id
    where = ", ".join(f"{x:.1f}" for x in closest.where)
    when = "" if closest.time is None else f" at t = {closest.time:.2f} s"
    return (f"vehicles {a!r} and {b!r} come within {closest.distance:.2f} m (guaranteed "
            f"{max(closest.guaranteed, 0.0):.2f} m) of each other{when} near ({where}), "
            f"closer than fleet.min_separation_m = {fleet.min_separation_m:g} m")


# ------------------------------------------------------------------------------ planning


def _partition_input(problem: Problem, fleet: Fleet,
                     glue: tuple[tuple[int, int], ...] = ()) -> PartitionInput:
    own = [v.limits(problem.vehicle) for v in fleet.vehicles]
    homes = [v.home for v in fleet.vehicles]
    return PartitionInput(
        centres=problem.centres_xy, radii=problem.radii, process_noise=problem.process_noise,
        measurement_noise=problem.measurement_noise, sampling_rate=problem.sampling_rate,
        v_max=np.array([v.v_max for v in own]), a_max=np.array([v.a_max for v in own]),
        homes=(np.array([h[:2] for h in homes], dtype=float)
               if all(h is not None for h in homes) else None),
        min_separation_m=fleet.min_separation_m, glue=glue)


def _part_job(problem: Problem, fleet: Fleet, options: FleetOptions, k: int,
              order: np.ndarray) -> tuple[Problem, PlanOptions]:
    """Vehicle k's plan() job: its POIs (problem order) and the tour through them.

    Everything else of the problem (zones) stays. Without zones the vehicle flies the tour
    its separation was checked on; with zones plan() makes its own tour (links then bend
    around the zones, and only the planned paths' check holds).
    """
    part = np.sort(order)
    sub = replace(problem, pois=tuple(problem.pois[int(i)] for i in part),
                  vehicle=fleet.vehicles[k].limits(problem.vehicle), fleet=None)
    if getattr(problem, "zones", None) is not None:
        return sub, options.plan_options
    tour = tuple(np.searchsorted(part, order).tolist())  # positions within its part
    return sub, replace(options.plan_options, visit_order=tour)


def _partition_jobs(problem: Problem, fleet: Fleet, options: FleetOptions,
                    glue: tuple[tuple[int, int], ...] = (), start: np.ndarray | None = None,
                    ) -> tuple[list[tuple[Problem, PlanOptions]], list[np.ndarray], dict]:
    data = _partition_input(problem, fleet, glue)
    started = time.perf_counter()
    partition = partition_pois(data, seed=options.seed, start=start)
    info = {"partition_time_s": time.perf_counter() - started,
            "partition_start": partition.method, "partition_moves": partition.steps,
            "partition_glued_pairs": len(glue),
            "partition_estimated_bounds": [float(b) for b in partition.bounds],
            "partition_orders": partition.orders}
    jobs = [_part_job(problem, fleet, options, k, order)
            for k, order in enumerate(partition.orders)]
    return jobs, [np.sort(order) for order in partition.orders], info


def _refined(problem: Problem, fleet: Fleet, options: FleetOptions, runner: _Runner,
             result: FleetPlan, info: dict) -> FleetPlan | None:
    """The partition improved once more with each vehicle's estimate scaled to its plan.

    The search judges a part by ``plan()``'s first estimate (dwells at their lower bound);
    the planned bounds are higher, by a factor that differs between parts (sharper turns,
    longer dwells). Each vehicle's estimate is scaled by its factor, the worst vehicle's
    boundary POIs moved again (no move that brings two tours too close) and the changed
    vehicles planned again. None when nothing moved or the result is not better. Not done
    above :data:`.partition.LARGE` POIs (it replans most vehicles for a few per mille).
    """
    from .partition import (
        improve_partition,
        judge_budget,
        planned_bound,
        separation_groups,
        tour_conflicts,
    )

    data = _partition_input(problem, fleet)
    orders = [np.asarray(o) for o in info["partition_orders"]]
    factors = [entry.plan.max_variance / max(planned_bound(data, order, k), 1e-300)
               for k, (entry, order) in enumerate(zip(result.vehicles, orders, strict=True))]

    def judge(data: PartitionInput, order: np.ndarray, k: int) -> float:
        return planned_bound(data, order, k) * factors[k]

    moved, _, steps = improve_partition(data, orders, separation_groups(data), judge,
                                        separate=True, max_judged=judge_budget(data))
    changed = [k for k in range(len(orders)) if set(moved[k].tolist()) != set(orders[k].tolist())]
    if steps == 0 or not changed:
        return None
    from .partition import _quick_order

    better = list(moved)
    for k in changed:
        better[k] = _quick_order(data, moved[k], options.seed, kicks_per_node=2.0)
    if tour_conflicts(data, better):
        better = moved  # the search's own tours are conflict-free
    indices = {k: runner.submit(*_part_job(problem, fleet, options, k, better[k]))
               for k in changed}
    outcomes = [("ok", entry.plan) for entry in result.vehicles]
    for k, outcome in zip(indices, runner.gather(list(indices.values())), strict=True):
        outcomes[k] = outcome
    try:
        refined = _partition_plan(problem, fleet, options, [np.sort(o) for o in better],
                                  outcomes, {**info, "partition_orders": tuple(better),
                                             "partition_refine_moves": steps})
    except PlanningError:
        return None
    if _separated(refined.closest, fleet) is not None:
        return None
    return refined if refined.max_variance < result.max_variance else None


def _partition_plan(problem: Problem, fleet: Fleet, options: FleetOptions,
                    parts: list[np.ndarray], outcomes: list[tuple[str, Any]], info: dict
                    ) -> FleetPlan:
    errors = [f"{fleet.vehicles[k].id!r}: {value}" for k, (kind, value) in enumerate(outcomes)
              if kind != "ok"]
    if errors:
        raise PlanningError("partition: " + "; ".join(errors))
    plans: list[Plan] = [value for _, value in outcomes]
    count = len(problem.pois)
    peaks = np.empty(count)
    observed = np.empty(count, dtype=np.int64)
    owner: list[str | None] = [None] * count
    for k, (part, result) in enumerate(zip(parts, plans, strict=True)):
        peaks[part] = result.peak_variance
        observed[part] = result.observations
        for i in part:
            owner[int(i)] = fleet.vehicles[k].id
    speeds = [v.limits(problem.vehicle).v_max for v in fleet.vehicles]
    closest = min_distance_in_space([p.trajectory for p in plans], speeds, options.path_spacing)
    vehicles = tuple(VehiclePlan(v, p, 0.0) for v, p in zip(fleet.vehicles, plans, strict=True))
    return FleetPlan(
        strategy="partition", vehicles=vehicles, poi_ids=tuple(problem.ids), owner=tuple(owner),
        observations=observed, peak_variance=peaks, max_variance=float(peaks.max()),
        sampling_rate=problem.sampling_rate, min_separation_m=fleet.min_separation_m,
        separation_check="paths", closest=closest, common_period=None,
        stats={**{k: v for k, v in info.items() if k != "partition_orders"},
               "loop_times_s": [p.loop_time for p in plans],
               "vehicle_bounds": [p.max_variance for p in plans],
               "vehicle_planning_times_s": [p.stats.get("planning_time_s") for p in plans]})


def _pois_at(result: Plan, times: np.ndarray) -> set[str]:
    """POIs whose region or adjacent link a vehicle flies at loop ``times`` (s)."""
    order = list(result.order)
    starts = np.array([result.trajectory.dwell[poi][0] for poi in order])
    ends = np.array([result.trajectory.dwell[poi][1] for poi in order])
    found: set[str] = set()
    for k in set((np.searchsorted(starts, times, side="right") - 1).tolist()):
        found.add(order[k % len(order)])
    for t in times:
        k = int(np.searchsorted(starts, t, side="right") - 1) % len(order)
        if t > ends[k]:  # on the link to the next region
            found.add(order[(k + 1) % len(order)])
    return found


def _conflict_glue(problem: Problem, fleet: Fleet, fleet_plan: FleetPlan, spacing: float
                   ) -> list[tuple[int, int]]:
    """Pairs of POIs (problem indices) to keep together: where two vehicles' paths meet."""
    index = {poi_id: k for k, poi_id in enumerate(problem.ids)}
    speeds = [v.limits(problem.vehicle).v_max for v in fleet.vehicles]
    glue: list[tuple[int, int]] = []
    entries = fleet_plan.vehicles
    for a in range(len(entries)):
        for b in range(a + 1, len(entries)):
            first, second = entries[a].plan, entries[b].plan
            times_a, times_b = close_path_times(first.trajectory, second.trajectory,
                                                (speeds[a], speeds[b]),
                                                fleet.min_separation_m, spacing)
            if times_a.size == 0 and times_b.size == 0:
                continue
            together = sorted(index[p] for p in _pois_at(first, times_a) | _pois_at(second,
                                                                                     times_b))
            glue += [(together[0], other) for other in together[1:]]
    return glue


def _shared_plan(problem: Problem, fleet: Fleet, options: FleetOptions,
                 outcome: tuple[str, Any]) -> FleetPlan:
    kind, value = outcome
    if kind != "ok":
        raise PlanningError(f"shared loop: {value}")
    loop: Plan = value
    count = len(fleet.vehicles)
    started = time.perf_counter()
    peaks, observed = shared_loop_bound(loop.trajectory, problem, count, problem.sampling_rate)
    bound_time = time.perf_counter() - started
    period = loop.loop_time
    own = [v.limits(problem.vehicle) for v in fleet.vehicles]
    if tuple(loop.poi_ids) != tuple(problem.ids):  # pragma: no cover - plan() keeps the order
        raise PlanningError("shared loop: the plan's POIs are not the problem's")
    vehicles = []
    for k, vehicle in enumerate(fleet.vehicles):
        flown = replace(loop, trajectory=at_altitude(loop.trajectory, own[k].altitude),
                        peak_variance=peaks.copy(),
                        observations=observed.copy(), max_variance=float(peaks.max()),
                        stats={**loop.stats, "single_vehicle_max_variance": loop.max_variance})
        vehicles.append(VehiclePlan(vehicle, flown, k * period / count))
    closest = min_distance_in_time([v.plan.trajectory for v in vehicles],
                                   [v.phase_s for v in vehicles], period,
                                   [o.v_max for o in own], options.separation_dt)
    return FleetPlan(
        strategy="shared", vehicles=tuple(vehicles), poi_ids=tuple(problem.ids),
        owner=(None,) * len(problem.pois), observations=observed, peak_variance=peaks,
        max_variance=float(peaks.max()), sampling_rate=problem.sampling_rate,
        min_separation_m=fleet.min_separation_m, separation_check="time", closest=closest,
        common_period=period,
        stats={"shared_bound_time_s": bound_time, "loop_times_s": [period],
               "single_vehicle_max_variance": loop.max_variance})


_SEPARATION_ATTEMPTS = 5  # partitions tried when vehicles' links come too close


def _partition_candidate(problem: Problem, fleet: Fleet, options: FleetOptions,
                         runner: _Runner, report: Callable[[str, float], None]
                         ) -> FleetPlan | str:
    """The partitioned plan, or why there is none.

    When two vehicles' paths come too close (links crossing or passing near another
    vehicle's), the POIs there are glued together, moved to one of the two vehicles and the
    partition improved again from there (the glue kept), at most ``_SEPARATION_ATTEMPTS``
    times; the last plan is returned (then refused by the caller).
    """
    glue: list[tuple[int, int]] = []
    result: FleetPlan | None = None
    labels: np.ndarray | None = None
    for attempt in range(_SEPARATION_ATTEMPTS):
        report("partition", attempt / _SEPARATION_ATTEMPTS)
        try:
            jobs, parts, info = _partition_jobs(problem, fleet, options, tuple(glue), labels)
        except ValueError as error:
            if result is None:
                return str(error)
            break  # glued too much to split: the last plan (refused by the caller)
        indices = [runner.submit(*job) for job in jobs]
        try:
            result = _partition_plan(problem, fleet, options, parts, runner.gather(indices),
                                     {**info, "partition_attempts": attempt + 1})
        except PlanningError as error:
            return str(error)
        if _separated(result.closest, fleet) is None:
            if len(problem.pois) > LARGE:  # a second round of plans for a few per mille
                return result
            refined = _refined(problem, fleet, options, runner, result,
                               {**info, "partition_attempts": attempt + 1})
            return result if refined is None else refined
        more = _conflict_glue(problem, fleet, result, options.path_spacing)
        if not more:
            break
        glue += more
        labels = np.empty(len(problem.pois), dtype=np.intp)  # repaired from this partition
        for k, part in enumerate(parts):
            labels[part] = k
    assert result is not None
    return result


def plan_fleet(problem: Problem, options: FleetOptions | None = None, *,
               progress: Callable[[str, float], None] | None = None) -> FleetPlan:
    """Plan the problem's fleet (K >= 2 vehicles; module docstring).

    Raises:
        ProblemError: an invalid problem, or one without a fleet of 2 or more.
        PlanningError: no strategy gives a plan whose vehicles stay separated (the message
            says why for each), or a vehicle's plan failed.
    """
    options = options or FleetOptions()
    report = progress or (lambda stage, fraction: None)
    started = time.perf_counter()
    check_problem(problem)
    fleet = problem.fleet
    if fleet is None or len(fleet.vehicles) < 2:
        raise ProblemError("fleet: plan_fleet needs 2 or more vehicles (one vehicle: plan())")
    strategy = options.strategy or fleet.strategy
    if strategy not in ("auto", *STRATEGIES):
        raise ProblemError(f"fleet.strategy: expected auto, partition or shared, got "
                           f"{strategy!r}")
    wanted = STRATEGIES if strategy == "auto" else (strategy,)
    reasons: dict[str, str] = {}
    runner = _Runner(options.workers, len(fleet.vehicles) + 1, report)
    candidates: list[FleetPlan] = []
    finished = False
    try:
        shared_index = None
        if "shared" in wanted:  # first: it runs while the POIs are partitioned here
            shared_index = runner.submit(
                replace(problem, vehicle=_fleet_limits(problem, fleet), fleet=None),
                options.plan_options)
        if "partition" in wanted:
            partitioned = _partition_candidate(problem, fleet, options, runner, report)
            if isinstance(partitioned, str):
                reasons["partition"] = partitioned
            else:
                candidates.append(partitioned)
        if shared_index is not None:
            try:
                candidates.append(_shared_plan(problem, fleet, options,
                                               runner.gather([shared_index])[0]))
            except PlanningError as error:
                reasons["shared"] = str(error)
        finished = True
    finally:
        runner.close(finished)
    tried = []
    best: FleetPlan | None = None
    for candidate in candidates:
        why = _separated(candidate.closest, fleet)
        tried.append({"strategy": candidate.strategy, "max_variance": candidate.max_variance,
                      "closest_m": None if candidate.closest is None
                      else candidate.closest.distance, "refused": why})
        if why is not None:
            reasons[candidate.strategy] = why
            continue
        if best is None or candidate.max_variance < best.max_variance:
            best = candidate
    tried += [{"strategy": name, "refused": why} for name, why in reasons.items()
              if not any(t["strategy"] == name for t in tried)]
    if best is None:
        detail = "; ".join(f"{name}: {why}" for name, why in reasons.items())
        raise PlanningError(f"no separated plan for the fleet of {len(fleet.vehicles)} "
                            f"vehicles: {detail}")
    stats = {**best.stats, "planning_time_s": time.perf_counter() - started,
             "candidates": tried, "requested_strategy": strategy}
    return replace(best, stats=stats)


# ------------------------------------------------------------------------------ plan.json


def fleet_plan_to_dict(fleet_plan: FleetPlan) -> dict[str, Any]:
    """plan.json content of a fleet plan (module docstring)."""
    closest = fleet_plan.closest
    vehicles = []
    for entry in fleet_plan.vehicles:
        vehicle = entry.vehicle
        one = plan_to_dict(entry.plan)
        vehicles.append({
            "id": vehicle.id, "namespace": vehicle.namespace, "phase_s": entry.phase_s,
            "altitude": float(entry.plan.trajectory.position(0.0)[0, 2]),
            "start": None if vehicle.start is None else list(vehicle.start),
            "base": None if vehicle.base is None else list(vehicle.base),
            **one})
    return {
        "format": "ftop.plan",
        "version": PLAN_FORMAT_VERSION,
        "method": "ftop",
        "max_variance": _json_value(fleet_plan.max_variance),
        "sampling_rate_hz": fleet_plan.sampling_rate,
        "pois": [{"id": poi_id, "vehicle": fleet_plan.owner[k],
                  "observations": int(fleet_plan.observations[k]),
                  "peak_variance": _json_value(fleet_plan.peak_variance[k])}
                 for k, poi_id in enumerate(fleet_plan.poi_ids)],
        "fleet": {
            "strategy": fleet_plan.strategy,
            "vehicle_count": len(fleet_plan.vehicles),
            "min_separation_m": fleet_plan.min_separation_m,
            "separation_check": fleet_plan.separation_check,
            "closest_m": None if closest is None else closest.distance,
            "closest_guaranteed_m": None if closest is None else closest.guaranteed,
            "closest_vehicles": None if closest is None else [
                fleet_plan.vehicles[closest.first].vehicle.id,
                fleet_plan.vehicles[closest.second].vehicle.id],
            "closest_time_s": None if closest is None else closest.time,
            "common_period_s": fleet_plan.common_period,
            "candidates": _json_value(fleet_plan.stats.get("candidates", [])),
        },
        "vehicles": vehicles,
        "stats": _json_value({k: v for k, v in fleet_plan.stats.items() if k != "candidates"}),
    }


def save_fleet_plan(fleet_plan: FleetPlan, path: str | Path) -> None:
    """Write a fleet's plan.json atomically."""
    import json

    write_text_atomic(path, json.dumps(fleet_plan_to_dict(fleet_plan), indent=1) + "\n")


def load_fleet_plan(path: str | Path) -> list[tuple[str, str, float, Plan]]:
    """(vehicle id, namespace, phase_s, its plan) of every vehicle of a fleet's plan.json."""
    import json

    file = Path(path)
    try:
        data = json.loads(read_text(file, PlanFormatError))
    except (json.JSONDecodeError, RecursionError) as error:
        raise PlanFormatError(f"{file}: not valid JSON ({error})") from error
    if not isinstance(data, dict) or not isinstance(data.get("vehicles"), list):
        raise PlanFormatError(f"{file}: not a fleet plan (no \"vehicles\" list)")
    found = []
    for k, entry in enumerate(data["vehicles"]):
        try:
            found.append((str(entry["id"]), str(entry["namespace"]), float(entry["phase_s"]),
                          plan_from_dict(entry)))
        except (KeyError, TypeError, ValueError, PlanFormatError) as error:
            raise PlanFormatError(f"{file}: vehicles[{k}]: {error}") from error
    if not all(math.isfinite(phase) for _, _, phase, _ in found):
        raise PlanFormatError(f"{file}: a vehicle's phase_s is not finite")
    return found
