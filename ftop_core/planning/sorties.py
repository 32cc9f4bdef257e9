"""Sorties: persistent monitoring beyond one battery, with the exact bound over the whole cycle.

A multicopter flies 15-30 minutes on a battery; monitoring lasts hours. With an
:class:`~.problem.Endurance` (usable flight time, reserve, a base and its turnaround), the
monitoring loop of :func:`.plan.plan` is flown in sorties (the paper's first item of future
work, rendezvous with a recharging station). One **mission cycle** of ``C`` seconds, repeated
for ever (cycle time ``c`` from the start of a sortie, every stretch dynamically feasible):

- ``0 <= c < t_in``: ``from_base``, a minimum-jerk spline from the hover point above the base
  (at the flight altitude, at rest) onto the loop's state at loop time ``rejoin``;
- ``t_in <= c < t_in + L``: the loop, at loop time ``(rejoin + c - t_in) mod T``, for
  ``L = n T - skip`` seconds (``n`` passes of the loop, the last one ending ``skip`` s before
  ``rejoin``, at loop time ``leave``);
- ``t_in + L <= c < t_in + L + t_out``: ``to_base``, from the loop's state at ``leave`` to the
  hover point above the base;
- the rest, ``turnaround`` s (at least the base's ``turnaround_s``, stretched so that ``C`` is a
  whole number of sampling periods): descent, landing, swap, take-off and climb. The sensor
  observes nothing then (on the ground it may not; counting nothing only raises the bound).

The sortie (``t_in + L + t_out``) fits in the usable flight time ``endurance_s (1 - reserve)``.
The bound over the cycle is exact on the samples, as the loop's is: the in-disc intervals of
the whole cycle (the loop's intervals unrolled over the flown window, and the passes of the
flights to and from the base) feed the same worst-phase bound
(:func:`.observability.worst_phase_bound`: the steady-state peak of the cycle's observation
pattern at the worst sampling phase, a fixed point of Moebius maps). The continuous-loop bound
(infinite endurance) is reported beside it.

Choosing ``leave`` and ``rejoin`` (segment boundaries of the loop: easy states to leave and
join, as for replanning transitions): for every boundary as ``leave`` and each of the next
``skips`` boundaries as ``rejoin`` (0: rejoin where it left, which delays every POI by the same
gap), the cycle is scored by a proxy (per POI its loop peak plus its process noise times the
extra unobserved time the gap adds, flights estimated); the best-scored candidates get exact
flights and the exact cycle bound, and the lowest bound wins. With at most
:data:`EXHAUSTIVE_PAIRS` pairs of boundaries every pair is evaluated exactly.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..errors import PlanningError
from .observability import (
    RegionIntervals,
    merge_intervals,
    pass_intervals,
    region_intervals,
    worst_phase_bound,
)
from .problem import Endurance, Problem
from .region import Limits
from .trajectory import LineSegment, Segment, SplineSegment, Trajectory
from .transition import State, TransitionError, transfer_spline, travel_estimate

__all__ = [
    "EXHAUSTIVE_PAIRS",
    "InfeasibleSortie",
    "SortiePlan",
    "cycle_bound",
    "cycle_intervals",
    "plan_sorties",
    "sortie_plan_from_dict",
    "sortie_summary",
]

#: Up to this many (leave, rejoin) pairs of loop boundaries, every pair is evaluated exactly.
EXHAUSTIVE_PAIRS = 400
_TIME_TOLERANCE = 1e-9


class InfeasibleSortie(PlanningError):
    """No sortie of at least one pass of the loop fits in the usable flight time."""


@dataclass(frozen=True)
class SortiePlan:
    """The mission cycle (see the module docstring); times in s, positions m ENU.

    Attributes:
        base: the pad (x, y, z). hover: the point above it at the flight altitude.
        loop_period: T. passes: n. rejoin, leave: loop times where the sortie joins and leaves
            the loop. skip: ``(rejoin - leave) mod T``. loop_flight: L = n T - skip.
        from_base, to_base: the flights (segments starting at 0).
        turnaround: planned time from arriving above the base to leaving it again.
        cycle_period: C. usable: ``endurance_s (1 - reserve)``. endurance: the problem's.
        poi_ids, peak_variance: the exact bound of each POI over the cycle (problem order);
        max_variance: its maximum. continuous_max_variance: the loop's bound without sorties.
        stats: how the schedule was chosen.
    """

    base: np.ndarray
    hover: np.ndarray
    loop_period: float
    passes: int
    rejoin: float
    leave: float
    skip: float
    loop_flight: float
    from_base: SplineSegment
    to_base: SplineSegment
    turnaround: float
    cycle_period: float
    usable: float
    endurance: Endurance
    poi_ids: tuple[str, ...]
    peak_variance: np.ndarray
    max_variance: float
    continuous_max_variance: float
    stats: Mapping[str, Any] = field(default_factory=dict)

    @property
    def sortie_time(self) -> float:
        """Flight time of one sortie (hover point to hover point), s."""
        return self.from_base.duration + self.loop_flight + self.to_base.duration

    @property
    def turnaround_start(self) -> float:
        """Cycle time at which the vehicle is back above the base, s."""
        return self.sortie_time

    def phase(self, cycle_time: float) -> str:
        """``from_base``, ``loop``, ``to_base`` or ``turnaround`` at a cycle time (s)."""
        c = float(np.mod(cycle_time, self.cycle_period))
        if c < self.from_base.duration:
            return "from_base"
        if c < self.from_base.duration + self.loop_flight:
            return "loop"
        if c < self.sortie_time:
            return "to_base"
        return "turnaround"

    def cycle_trajectory(self, loop: Trajectory) -> Trajectory:
        """The whole cycle as one periodic trajectory of period C.

        The turnaround is a hover above the base (the sensor observes nothing then).
        """
        return Trajectory(self.cycle_period, _cycle_segments(self, loop))

    def to_dict(self) -> dict[str, Any]:
        """plan.json's ``mission`` (JSON-friendly)."""
        return {
            "base": [float(x) for x in self.base],
            "hover": [float(x) for x in self.hover],
            "endurance_s": float(self.endurance.endurance_s),
            "reserve": float(self.endurance.reserve),
            "usable_flight_s": float(self.usable),
            "turnaround_s": float(self.endurance.turnaround_s),
            "loop_period": float(self.loop_period),
            "passes": int(self.passes),
            "rejoin_loop_time": float(self.rejoin),
            "leave_loop_time": float(self.leave),
            "skip": float(self.skip),
            "loop_flight": float(self.loop_flight),
            "from_base": self.from_base.to_dict(),
            "to_base": self.to_base.to_dict(),
            "sortie_time": float(self.sortie_time),
            "turnaround": float(self.turnaround),
            "cycle_period": float(self.cycle_period),
            "schedule": [
                {"phase": "from_base", "start": 0.0, "duration": float(self.from_base.duration)},
                {"phase": "loop", "start": float(self.from_base.duration),
                 "duration": float(self.loop_flight)},
                {"phase": "to_base", "start": float(self.from_base.duration + self.loop_flight),
                 "duration": float(self.to_base.duration)},
                {"phase": "turnaround", "start": float(self.sortie_time),
                 "duration": float(self.turnaround)},
            ],
            "pois": [{"id": poi_id, "cycle_peak_variance": _finite_or_none(peak)}
                     for poi_id, peak in zip(self.poi_ids, self.peak_variance, strict=True)],
            "max_variance": _finite_or_none(self.max_variance),
            "continuous_max_variance": _finite_or_none(self.continuous_max_variance),
            "stats": dict(self.stats),
        }


def _finite_or_none(value: float) -> float | None:
    number = float(value)
    return number if math.isfinite(number) else None


def sortie_plan_from_dict(data: Mapping[str, Any]) -> SortiePlan:
    """Rebuild a :class:`SortiePlan` from plan.json's ``mission``.

    Raises KeyError, TypeError or ValueError on a malformed one.
    """
    from .trajectory import _segment_from_dict  # the trajectory file's own segment reader

    def spline(raw: Mapping[str, Any], name: str) -> SplineSegment:
        segment = _segment_from_dict(raw, 0)
        if not isinstance(segment, SplineSegment):
            raise ValueError(f"mission.{name}: expected a bspline segment")
        return segment

    base = tuple(float(x) for x in data["base"])
    if len(base) != 3:
        raise ValueError("mission.base: expected [x, y, z]")
    endurance = Endurance(float(data["endurance_s"]), float(data["reserve"]),
                          (base[0], base[1], base[2]), float(data["turnaround_s"]))
    pois = data["pois"]
    peaks = np.array([math.inf if p["cycle_peak_variance"] is None
                      else float(p["cycle_peak_variance"]) for p in pois])
    return SortiePlan(
        base=np.array(base), hover=np.array([float(x) for x in data["hover"]]),
        loop_period=float(data["loop_period"]), passes=int(data["passes"]),
        rejoin=float(data["rejoin_loop_time"]), leave=float(data["leave_loop_time"]),
        skip=float(data["skip"]), loop_flight=float(data["loop_flight"]),
        from_base=spline(data["from_base"], "from_base"),
        to_base=spline(data["to_base"], "to_base"),
        turnaround=float(data["turnaround"]), cycle_period=float(data["cycle_period"]),
        usable=float(data["usable_flight_s"]), endurance=endurance,
        poi_ids=tuple(str(p["id"]) for p in pois), peak_variance=peaks,
        max_variance=math.inf if data["max_variance"] is None else float(data["max_variance"]),
        continuous_max_variance=(math.inf if data["continuous_max_variance"] is None
                                 else float(data["continuous_max_variance"])),
        stats=dict(data.get("stats", {})),
    )


# ------------------------------------------------------------------------------- the cycle


def _window_segments(loop: Trajectory, rejoin: float, flight: float,
                     offset: float) -> list[Segment]:
    """The loop's segments from loop time ``rejoin`` (a boundary) for ``flight`` s, from ``offset``.

    ``rejoin + flight`` must be a segment boundary too.
    """
    period = loop.period
    starts = np.array([s.start_time for s in loop.segments])
    index = int(np.argmin(np.abs(np.mod(starts - rejoin + 0.5 * period, period) - 0.5 * period)))
    out: list[Segment] = []
    clock = 0.0
    count = len(loop.segments)
    while clock < flight - _TIME_TOLERANCE * max(1.0, flight):
        segment = loop.segments[index % count]
        index += 1
        if segment.duration <= 0:
            continue
        out.append(replace(segment, start_time=offset + clock))
        clock += segment.duration
    if abs(clock - flight) > 1e-6 * max(1.0, flight):
        raise ValueError(f"the loop flight of {flight} s does not end at a segment boundary "
                         f"({clock} s)")
    return out


def _cycle_segments(plan: SortiePlan, loop: Trajectory) -> tuple[Segment, ...]:
    t_in = plan.from_base.duration
    segments: list[Segment] = [plan.from_base]
    segments += _window_segments(loop, plan.rejoin, plan.loop_flight, t_in)
    clock = segments[-1].start_time + segments[-1].duration
    segments.append(replace(plan.to_base, start_time=clock))
    clock += plan.to_base.duration
    rest = plan.cycle_period - clock
    segments.append(LineSegment(clock, rest, plan.hover.copy(), np.zeros(3)))
    return tuple(segments)


def _loop_window_passes(intervals: RegionIntervals, rejoin: float, flight: float,
                        offset: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The loop's in-disc intervals in loop times [rejoin, rejoin + flight], unrolled.

    They are moved to start at cycle time ``offset``.
    """
    period = intervals.period
    pois, t_in, t_out = [], [], []
    cycles = np.arange(-1, int(math.ceil((rejoin + flight) / period)) + 2)
    for index, (starts, ends) in enumerate(zip(intervals.starts, intervals.ends, strict=True)):
        if starts.size == 0:
            continue
        s = (starts[None, :] + period * cycles[:, None]).ravel()
        e = (ends[None, :] + period * cycles[:, None]).ravel()
        lo, hi = np.maximum(s, rejoin), np.minimum(e, rejoin + flight)
        keep = lo <= hi
        pois.append(np.full(int(keep.sum()), index))
        t_in.append(lo[keep] - rejoin + offset)
        t_out.append(hi[keep] - rejoin + offset)
    if not pois:
        return np.zeros(0, np.intp), np.zeros(0), np.zeros(0)
    return np.concatenate(pois), np.concatenate(t_in), np.concatenate(t_out)


def _flight_passes(segment: SplineSegment, offset: float, problem: Problem
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    flight = Trajectory(segment.duration, (replace(segment, start_time=0.0),))
    poi, t_in, t_out = pass_intervals(flight, problem.centres_xy, problem.radii)
    return poi, t_in + offset, t_out + offset


def cycle_intervals(problem: Problem, loop_intervals: RegionIntervals, *, rejoin: float,
                    loop_flight: float, from_base: SplineSegment, to_base: SplineSegment,
                    cycle_period: float) -> RegionIntervals:
    """In-disc intervals of a whole mission cycle (nothing during the turnaround)."""
    t_in = from_base.duration
    parts = [
        _flight_passes(from_base, 0.0, problem),
        _loop_window_passes(loop_intervals, rejoin, loop_flight, t_in),
        _flight_passes(to_base, t_in + loop_flight, problem),
    ]
    poi = np.concatenate([p[0] for p in parts]).astype(np.intp)
    begin = np.concatenate([p[1] for p in parts])
    end = np.concatenate([p[2] for p in parts])
    return merge_intervals(poi, begin, end, len(problem.pois), cycle_period)


def cycle_bound(problem: Problem, intervals: RegionIntervals) -> np.ndarray:
    """Exact worst-phase steady-state peak of each POI over the cycle (inf: never observed)."""
    rate = problem.sampling_rate
    samples = int(round(intervals.period * rate))
    peaks, _ = worst_phase_bound(intervals, problem.process_noise,
                                 problem.measurement_noise, rate, samples)
    return peaks


# ------------------------------------------------------------------------------ the search


@dataclass(frozen=True)
class _Candidate:
    leave_index: int
    rejoin_index: int
    passes: int
    skip: float
    loop_flight: float
    score: float


def _unobserved(intervals: RegionIntervals, times: np.ndarray, forward: bool) -> np.ndarray:
    """(points, POIs): time to the next pass start (forward) or since the last pass end.

    Per loop time and POI; 0 inside a pass, inf for a POI never inside.
    """
    period = intervals.period
    out = np.full((times.size, len(intervals.starts)), np.inf)
    for index, (starts, ends) in enumerate(zip(intervals.starts, intervals.ends, strict=True)):
        if starts.size == 0:
            continue
        s = np.concatenate([starts - period, starts, starts + period])
        e = np.concatenate([ends - period, ends, ends + period])
        inside = np.any((times[:, None] >= s[None, :]) & (times[:, None] <= e[None, :]), axis=1)
        if forward:
            delta = s[None, :] - times[:, None]
            delta = np.where(delta >= 0, delta, np.inf).min(axis=1)
        else:
            delta = times[:, None] - e[None, :]
            delta = np.where(delta >= 0, delta, np.inf).min(axis=1)
        out[:, index] = np.where(inside, 0.0, delta)
    return out


def _longest_gap(intervals: RegionIntervals) -> np.ndarray:
    """Per POI, the longest time between two passes in the loop (inf: never inside)."""
    period = intervals.period
    gaps = np.full(len(intervals.starts), np.inf)
    for index, (starts, ends) in enumerate(zip(intervals.starts, intervals.ends, strict=True)):
        if starts.size:
            following = np.append(starts[1:], starts[0] + period)
            gaps[index] = float(np.max(following - ends))
    return gaps


def plan_sorties(
    problem: Problem,
    loop: Trajectory,
    loop_peaks: np.ndarray,
    limits: Limits,
    *,
    skips: int = 8,
    exact: int = 6,
) -> SortiePlan:
    """The mission cycle with the lowest exact bound (see the module docstring).

    Args:
        problem: the problem; its ``endurance`` must be set.
        loop: the monitoring loop (period T, a whole number of samples).
        loop_peaks: the loop's bound per POI (problem order): the continuous-loop bound.
        limits: the vehicle's limits for the flights to and from the base.
        skips: rejoin candidates per leave point (the next boundaries; 0 rejoins where it
            left).
        exact: best-scored candidates given exact flights and the exact cycle bound.

    Raises:
        InfeasibleSortie: no sortie of at least one pass fits in the usable flight time.
        TransitionError: no feasible flight to or from the base.
    """
    endurance = problem.endurance
    if endurance is None:
        raise ValueError("the problem has no endurance (vehicle.endurance_s and a base)")
    period = loop.period
    rate = problem.sampling_rate
    usable = endurance.usable_s
    altitude = problem.vehicle.altitude
    base = np.asarray(endurance.base, float)
    hover = np.array([base[0], base[1], altitude])
    rest = State(hover, np.zeros(3), np.zeros(3))

    boundaries = np.unique(np.round(np.array(
        [s.start_time for s in loop.segments if s.duration > 0]), 12))
    boundaries = boundaries[boundaries < period - _TIME_TOLERANCE * period]
    count = boundaries.size
    samples = loop.sample(boundaries)
    states = [State.from_sample(samples, k) for k in range(count)]
    estimate_out = np.array([travel_estimate(state, rest, limits) for state in states])
    estimate_in = np.array([travel_estimate(rest, state, limits) for state in states])

    intervals = region_intervals(loop, problem.centres_xy, problem.radii)
    longest = _longest_gap(intervals)
    since = _unobserved(intervals, boundaries, forward=False)  # (count, N)
    until = _unobserved(intervals, boundaries, forward=True)
    w = problem.process_noise

    exhaustive = count * count <= EXHAUSTIVE_PAIRS
    offsets = range(count) if exhaustive else range(min(count, skips + 1))
    candidates: list[_Candidate] = []
    for leave in range(count):
        for step in offsets:
            join = (leave + step) % count
            skip = float(np.mod(boundaries[join] - boundaries[leave], period))
            flights = estimate_out[leave] + estimate_in[join]
            passes = int(math.floor((usable - flights + skip) / period + 1e-12))
            if passes * period - skip < period * (1.0 - 1e-12):
                continue  # a sortie flies the whole loop at least once
            gap = estimate_out[leave] + endurance.turnaround_s + estimate_in[join]
            stretch = since[leave] + gap + until[join]
            score = float(np.max(loop_peaks + w * np.maximum(0.0, stretch - longest)))
            candidates.append(_Candidate(leave, join, passes, skip,
                                         passes * period - skip, score))
    if not candidates:
        shortest = float(np.min(estimate_out[:, None] + estimate_in[None, :]))
        raise InfeasibleSortie(
            f"no sortie fits: one pass of the {period:g} s loop and the flights to and from "
            f"the base (about {shortest:.0f} s at best) need more than the usable "
            f"{usable:g} s (endurance_s {endurance.endurance_s:g} s, reserve "
            f"{endurance.reserve:g}); plan a shorter loop (fewer POIs, or several vehicles) "
            "or move the base"
        )
    candidates.sort(key=lambda c: (c.score, -c.loop_flight))
    shortlist = candidates if exhaustive else candidates[:exact]
    if not exhaustive:  # always try rejoining where it left, at the best such leave point
        same = next((c for c in candidates if c.skip == 0.0), None)
        if same is not None and same not in shortlist:
            shortlist.append(same)

    flights_out: dict[int, SplineSegment] = {}
    flights_in: dict[int, SplineSegment] = {}
    failures: list[str] = []

    def flight(cache: dict[int, SplineSegment], index: int, outbound: bool) -> SplineSegment:
        if index not in cache:
            start, target = (states[index], rest) if outbound else (rest, states[index])
            cache[index] = transfer_spline(start, target, limits)
        return cache[index]

    best: SortiePlan | None = None
    evaluated = 0
    for candidate in shortlist:
        try:
            to_base = flight(flights_out, candidate.leave_index, True)
            from_base = flight(flights_in, candidate.rejoin_index, False)
        except TransitionError as error:
            failures.append(str(error))
            continue
        flights = to_base.duration + from_base.duration
        passes = int(math.floor((usable - flights + candidate.skip) / period + 1e-12))
        if passes * period - candidate.skip < period * (1.0 - 1e-12):
            failures.append(f"leaving at loop time {boundaries[candidate.leave_index]:.2f} s: "
                            f"the flights take {flights:.1f} s, too long for a whole loop")
            continue
        loop_flight = passes * period - candidate.skip
        sortie = flights + loop_flight
        cycle_samples = math.ceil((sortie + endurance.turnaround_s) * rate - 1e-9)
        cycle = cycle_samples / rate
        rejoin = float(boundaries[candidate.rejoin_index])
        bounds = cycle_bound(problem, cycle_intervals(
            problem, intervals, rejoin=rejoin, loop_flight=loop_flight, from_base=from_base,
            to_base=to_base, cycle_period=cycle))
        evaluated += 1
        worst = float(np.max(bounds))
        if not math.isfinite(worst):
            failures.append("a POI is never observed in the cycle")
            continue
        plan = SortiePlan(
            base=base, hover=hover, loop_period=period, passes=passes, rejoin=rejoin,
            leave=float(boundaries[candidate.leave_index]), skip=candidate.skip,
            loop_flight=loop_flight, from_base=from_base, to_base=to_base,
            turnaround=cycle - sortie, cycle_period=cycle, usable=usable, endurance=endurance,
            poi_ids=tuple(problem.ids), peak_variance=bounds, max_variance=worst,
            continuous_max_variance=float(np.max(loop_peaks)),
        )
        if best is None or (worst, -loop_flight) < (best.max_variance, -best.loop_flight):
            best = plan
    if best is None:
        raise InfeasibleSortie("no sortie could be planned: " + "; ".join(failures[-3:]))
    stats = {"candidates": len(candidates), "evaluated_exactly": evaluated,
             "exhaustive": exhaustive, "boundaries": int(count)}
    return replace(best, stats=stats)


def sortie_summary(plan: SortiePlan) -> str:
    """One line: sorties, cycle and both bounds."""
    return (f"sorties of {plan.sortie_time:.0f} s ({plan.passes} passes of the loop, usable "
            f"{plan.usable:.0f} s), turnaround {plan.turnaround:.0f} s, cycle "
            f"{plan.cycle_period:g} s; worst bound over the cycle {plan.max_variance:.6g} "
            f"(continuous loop {plan.continuous_max_variance:.6g})")

