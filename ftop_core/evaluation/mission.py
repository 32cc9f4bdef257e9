"""The report of a flown monitoring mission: did the flight meet its plan?

Input is what a mission recorded (plain arrays, times in seconds on the mission's clock,
positions metres ENU): the trajectories in force and when each started, the vehicle's poses,
the setpoints sent, when the tracker was tracking, the estimator's per-POI estimates at the
sample instants, and (with a synthetic field) the true values. Every figure is recomputed here
from those records, independently of what the nodes say about themselves:

- **Loops.** A trajectory's loop begins at ``s + D`` (start ``s``, transition ``D``: the timing
  contract of ftop_msgs/Trajectory) and lasts until the next trajectory starts; its loop windows
  are consecutive periods ``T`` from the first instant of it flown while tracking (after
  take-off and the join), complete ones within tracking only. Coverage of a loop: the share of
  the trajectory's POIs observed at least once at a sample instant inside it, from the flown
  position at that instant (interpolated between poses; x-y distance <= radius, as the planner
  counts).
- **Variance vs bound.** For each POI of a trajectory, the largest of the estimator's prior
  variance (the largest over each sample interval) from just after the POI's first observation
  on that trajectory's tracked loop until the trajectory is replaced (or tracking ends),
  against the planner's bound for that POI (the steady-state peak at the worst sampling phase).
  Before its first observation the variance carries the previous trajectory's history (or the
  initial variance) and is not the plan's to answer for. The first update also starts from
  that history, so the peak before the next visit overshoots the steady state by
  ``(p_1 - p*) / P*`` (first posterior minus the steady-state one, over the bound): roughly
  ``(v / d - p*) / P*`` after a long gap, a few per cent when v is not small against the bound;
  the excess shrinks by about ``(p* / P*)^2`` per loop. The criteria's margin covers it (and
  the phase shifts of real tracking).
- **Tracking.** Horizontal distance between the pose and the trajectory in force at the pose's
  time, while the tracker was tracking (not during take-off or the join).
- **Switches.** At each replan flown while tracking, the largest step between consecutive
  setpoints within one second of the switch, against what the faster of the two trajectories
  moves in one setpoint period: a jump shows as a step far above it.
- **Estimation error vs variance (NEES).** ``(truth - mean)^2 / variance`` over the instants
  after each POI's first measurement, with the scaled chi-square interval of
  :func:`ftop_core.evaluation.consistency.nees_check` (errors of one POI are correlated in time;
  POIs are independent, so their sums add).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.stats import chi2

from ..planning.transition import PrefixedTrajectory
from .consistency import ChiSquareCheck, nees_check

__all__ = [
    "PoiDisc",
    "FlownPlan",
    "MissionRecord",
    "LoopReport",
    "SwitchReport",
    "MissionCriteria",
    "MissionReport",
    "mission_report",
    "format_report",
    "report_json",
]


@dataclass(frozen=True)
class PoiDisc:
    """A POI's observation region: id, x-y centre (m, ENU) and radius (m)."""

    id: str
    centre: tuple[float, float]
    radius: float


@dataclass(frozen=True)
class FlownPlan:
    """One trajectory while it was in force.

    Attributes:
        trajectory_id: the planner's id.
        start: mission time (s) of tau = 0 (the trajectory's start_stamp).
        trajectory: its transition prefix and loop.
        pois: the POIs it was planned for.
        bounds: POI id -> the planner's steady-state peak variance (the bound).
        v_max: its speed limit, m/s.
    """

    trajectory_id: int
    start: float
    trajectory: PrefixedTrajectory
    pois: tuple[PoiDisc, ...]
    bounds: Mapping[str, float]
    v_max: float

    @property
    def loop_start(self) -> float:
        """Mission time (s) where the loop begins (after the transition)."""
        return self.start + self.trajectory.transition_duration


@dataclass(frozen=True)
class MissionRecord:
    """What a mission recorded (times in s on one clock, positions m ENU).

    Attributes:
        plans: the trajectories, in order of start.
        pose_time, pose_position: (n,), (n, 3) vehicle poses.
        setpoint_time, setpoint_position: (m,), (m, 3) setpoints sent to the vehicle.
        tracking: (start, end) intervals in which the tracker was tracking.
        sample_time: (k,) sample instants of the estimator.
        variance, prior_variance, mean: POI id -> (k,) posterior variance, prior variance and
            mean at the instants (NaN where the POI was not in the estimator's set).
        truth: POI id -> (k,) true value at the instants (empty without a synthetic field).
        end: mission time (s) at which recording stopped.
    """

    plans: Sequence[FlownPlan]
    pose_time: np.ndarray
    pose_position: np.ndarray
    setpoint_time: np.ndarray
    setpoint_position: np.ndarray
    tracking: Sequence[tuple[float, float]]
    sample_time: np.ndarray
    variance: Mapping[str, np.ndarray]
    prior_variance: Mapping[str, np.ndarray]
    mean: Mapping[str, np.ndarray]
    truth: Mapping[str, np.ndarray] = field(default_factory=dict)
    end: float = math.nan


@dataclass(frozen=True)
class LoopReport:
    """One complete loop window of a trajectory."""

    trajectory_id: int
    index: int
    start: float
    end: float
    coverage: float
    missed: tuple[str, ...]


@dataclass(frozen=True)
class SwitchReport:
    """A replan: when it took effect and how smooth the setpoints were there."""

    time: float
    from_id: int
    to_id: int
    max_step: float  # m, largest step between consecutive setpoints within 1 s of the switch
    allowed_step: float  # m, what the faster trajectory moves in one setpoint period (+ slack)

    @property
    def smooth(self) -> bool:
        """No jump: every step within the allowed one."""
        return self.max_step <= self.allowed_step


@dataclass(frozen=True)
class MissionCriteria:
    """What "the mission met its plan" means.

    Attributes:
        min_loops: complete loops needed in all.
        variance_margin: relative excess of the flown variance over the bound tolerated (the
            first visit's transient and the phase shifts of real tracking, see the module).
        tracking_rms: largest RMS horizontal tracking error accepted, m.
        nees_confidence: two-sided confidence of the NEES interval.
    """

    min_loops: int = 2
    variance_margin: float = 0.05
    tracking_rms: float = 1.0
    nees_confidence: float = 0.99


@dataclass(frozen=True)
class MissionReport:
    """The figures of a mission and whether it met its plan (``failures`` empty)."""

    loops: tuple[LoopReport, ...]
    switches: tuple[SwitchReport, ...]
    worst_ratio: float  # max over POIs and trajectories of flown variance / bound
    worst_poi: str
    flown_peak: Mapping[int, Mapping[str, float]]  # trajectory id -> POI id -> flown peak
    tracking_rms: float
    tracking_max: float
    tracking_samples: int
    nees: ChiSquareCheck | None
    failures: tuple[str, ...]

    @property
    def met_plan(self) -> bool:
        """True when every criterion held."""
        return not self.failures


def _interpolate(time: np.ndarray, times: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Positions (len(time), 3) interpolated linearly; NaN outside the recorded span."""
    out = np.full((time.size, values.shape[1]), np.nan)
    if times.size < 2:
        return out
    inside = (time >= times[0]) & (time <= times[-1])
    for axis in range(values.shape[1]):
        out[inside, axis] = np.interp(time[inside], times, values[:, axis])
    return out


def _observed(position: np.ndarray, pois: Sequence[PoiDisc]) -> np.ndarray:
    """(k, N) booleans: x-y distance of each position to each POI <= its radius."""
    centres = np.array([p.centre for p in pois], dtype=float).reshape(-1, 2)
    radii = np.array([p.radius for p in pois], dtype=float)
    delta = position[:, None, :2] - centres[None, :, :]
    with np.errstate(invalid="ignore"):
        return np.sum(delta * delta, axis=-1) <= radii**2


def _plan_ends(record: MissionRecord) -> list[float]:
    ends = [plan.start for plan in record.plans[1:]]
    return ends + [float(record.end)]


def _tracked_spans(record: MissionRecord) -> list[tuple[float, float]]:
    """Per plan, the stretch of its loop flown while tracking: ``(origin, stop)`` in s.

    The first tracking interval that overlaps the plan's loop (from its loop start until it is
    replaced), clipped to that. Empty (``origin >= stop``) when the plan was never tracked.
    """
    spans = []
    for plan, end in zip(record.plans, _plan_ends(record), strict=True):
        span = (math.inf, -math.inf)
        for start, stop in record.tracking:
            origin, finish = max(start, plan.loop_start), min(stop, end)
            if finish > origin:
                span = (origin, finish)
                break
        spans.append(span)
    return spans


def _loops(record: MissionRecord) -> list[LoopReport]:
    """Complete loop windows flown while tracking, from the first tracked instant on.

    A window of one period holds every sampling phase of the loop exactly once (the period is
    a whole number of sample intervals), so a window need not begin at loop time 0.
    """
    loops = []
    for plan, (origin, stop) in zip(record.plans, _tracked_spans(record), strict=True):
        period = plan.trajectory.period
        inside = (record.sample_time >= origin) & (record.sample_time < stop)
        times = record.sample_time[inside]
        observed = _observed(_interpolate(times, record.pose_time, record.pose_position),
                             plan.pois)
        index = 0
        while origin + (index + 1) * period <= stop + 1e-9:
            start = origin + index * period
            window = (times >= start) & (times < start + period)
            seen = observed[window].any(axis=0) if np.any(window) else np.zeros(len(plan.pois),
                                                                               dtype=bool)
            loops.append(LoopReport(
                plan.trajectory_id, index, start, start + period,
                float(seen.mean()) if seen.size else 0.0,
                tuple(p.id for p, s in zip(plan.pois, seen, strict=True) if not s),
            ))
            index += 1
    return loops


def _flown_peaks(record: MissionRecord) -> dict[int, dict[str, float]]:
    """Flown peak variance per trajectory and POI (see the module docstring)."""
    peaks: dict[int, dict[str, float]] = {}
    for plan, (origin, stop) in zip(record.plans, _tracked_spans(record), strict=True):
        inside = (record.sample_time >= origin) & (record.sample_time < stop)
        times = record.sample_time[inside]
        observed = _observed(_interpolate(times, record.pose_time, record.pose_position),
                             plan.pois)
        peaks[plan.trajectory_id] = {}
        for column, poi in enumerate(plan.pois):
            hits = np.flatnonzero(observed[:, column])
            prior = record.prior_variance.get(poi.id)
            if hits.size == 0 or prior is None:
                continue
            # from just after the first update: the prior at that instant is history's
            values = np.asarray(prior, dtype=float)[inside][hits[0] + 1:]
            values = values[np.isfinite(values)]
            if values.size:
                peaks[plan.trajectory_id][poi.id] = float(values.max())
    return peaks


def _plan_at(record: MissionRecord, time: float) -> FlownPlan | None:
    current = None
    for plan in record.plans:
        if plan.start <= time:
            current = plan
    return current


def _tracking_errors(record: MissionRecord) -> np.ndarray:
    errors = []
    for start, end in record.tracking:
        chosen = (record.pose_time >= start) & (record.pose_time <= end)
        for time, position in zip(record.pose_time[chosen], record.pose_position[chosen],
                                  strict=True):
            plan = _plan_at(record, float(time))
            if plan is None:
                continue
            planned = plan.trajectory.sample(float(time) - plan.start).position[0]
            errors.append(math.hypot(position[0] - planned[0], position[1] - planned[1]))
    return np.array(errors)


def _switches(record: MissionRecord) -> list[SwitchReport]:
    out = []
    times, points = record.setpoint_time, record.setpoint_position
    period = float(np.median(np.diff(times))) if times.size > 2 else math.nan
    for previous, plan in zip(record.plans, record.plans[1:], strict=False):
        if not any(a <= plan.start <= b for a, b in record.tracking):
            continue  # a switch before take-off (or after tracking ended) was not flown
        near = np.flatnonzero((times >= plan.start - 1.0) & (times <= plan.start + 1.0))
        if near.size < 2:
            out.append(SwitchReport(plan.start, previous.trajectory_id, plan.trajectory_id,
                                    math.inf, 0.0))
            continue
        steps = np.linalg.norm(np.diff(points[near], axis=0), axis=1)
        gaps = np.diff(times[near])
        speed = max(previous.v_max, plan.v_max)
        allowed = float(speed * max(period, float(gaps.max())) * 1.5 + 0.05)
        out.append(SwitchReport(plan.start, previous.trajectory_id, plan.trajectory_id,
                                float(steps.max()), allowed))
    return out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs of the runs of True in ``mask``."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def _nees(record: MissionRecord, confidence: float) -> ChiSquareCheck | None:
    """NEES over every POI and instant after the POI's first measurement (see the module).

    POIs are independent, so the statistic and the trace of its correlation matrix add over
    them: each POI's runs of usable instants (a POI can leave and rejoin the set) are checked
    on their own and the sums combined into one scaled chi-square.
    """
    statistic = trace = 0.0
    terms = 0
    for poi_id, truth in record.truth.items():
        if poi_id not in record.mean or poi_id not in record.variance:
            continue
        truth = np.asarray(truth, dtype=float)
        mean = np.asarray(record.mean[poi_id], dtype=float)
        posterior = np.asarray(record.variance[poi_id], dtype=float)
        prior = np.asarray(record.prior_variance.get(poi_id, posterior), dtype=float)
        usable = (np.isfinite(truth) & np.isfinite(mean) & np.isfinite(posterior)
                  & np.isfinite(prior) & (posterior > 0))
        for start, stop in _runs(usable):
            measured = np.flatnonzero(posterior[start:stop] < prior[start:stop] * (1 - 1e-12))
            if measured.size == 0:
                continue
            first = start + int(measured[0])
            if stop - first < 2:
                continue
            rows = slice(first, stop)
            contraction = np.where(posterior[rows] < prior[rows] * (1 - 1e-12),
                                   posterior[rows] / prior[rows], 1.0)
            part = nees_check(truth[rows, None], mean[rows, None], posterior[rows, None],
                              contraction[:, None], confidence)
            statistic += part.statistic
            trace += part.scale * part.terms
            terms += part.terms
    if terms < 2:
        return None
    scale, dof = trace / terms, terms**2 / trace
    alpha = 1.0 - confidence
    return ChiSquareCheck(statistic, terms, dof, scale, scale * float(chi2.ppf(alpha / 2, dof)),
                          scale * float(chi2.ppf(1 - alpha / 2, dof)), confidence)


def mission_report(record: MissionRecord, criteria: MissionCriteria | None = None) -> MissionReport:
    """Every figure of the mission and the verdict (see the module docstring)."""
    criteria = criteria or MissionCriteria()
    loops = _loops(record)
    peaks = _flown_peaks(record)
    worst_ratio, worst_poi = 0.0, ""
    for plan in record.plans:
        for poi_id, peak in peaks.get(plan.trajectory_id, {}).items():
            bound = float(plan.bounds.get(poi_id, math.nan))
            if math.isfinite(bound) and bound > 0 and peak / bound > worst_ratio:
                worst_ratio, worst_poi = peak / bound, poi_id
    errors = _tracking_errors(record)
    rms = float(np.sqrt(np.mean(errors**2))) if errors.size else math.nan
    largest = float(errors.max()) if errors.size else math.nan
    switches = _switches(record)
    nees = _nees(record, criteria.nees_confidence)

    failures = []
    if len(loops) < criteria.min_loops:
        failures.append(f"{len(loops)} complete loops flown, {criteria.min_loops} needed")
    for switch in switches:
        if not any(loop.trajectory_id == switch.to_id for loop in loops):
            failures.append(f"no complete loop of trajectory {switch.to_id} after the switch")
    for loop in loops:
        if loop.missed:
            failures.append(f"trajectory {loop.trajectory_id} loop {loop.index + 1}: "
                            f"missed {', '.join(loop.missed)}")
    for plan in record.plans:
        missing = [p.id for p in plan.pois if p.id not in peaks.get(plan.trajectory_id, {})]
        if missing and any(loop.trajectory_id == plan.trajectory_id for loop in loops):
            failures.append(f"trajectory {plan.trajectory_id}: no variance after the first "
                            f"observation of {', '.join(missing)}")
    if worst_ratio > 1.0 + criteria.variance_margin:
        failures.append(f"variance of {worst_poi} reached {worst_ratio:.3f} x its bound "
                        f"(margin {criteria.variance_margin:.0%})")
    if not errors.size:
        failures.append("no pose while tracking")
    elif rms > criteria.tracking_rms:
        failures.append(f"tracking RMS {rms:.2f} m > {criteria.tracking_rms:g} m")
    for switch in switches:
        if not switch.smooth:
            failures.append(f"setpoint jump of {switch.max_step:.2f} m at the switch to "
                            f"trajectory {switch.to_id} (allowed {switch.allowed_step:.2f} m)")
    if record.truth and (nees is None or not nees.passed):
        failures.append("estimation error inconsistent with the variance: "
                        + ("no NEES terms" if nees is None else f"NEES {nees}"))
    return MissionReport(
        loops=tuple(loops), switches=tuple(switches), worst_ratio=worst_ratio,
        worst_poi=worst_poi, flown_peak=peaks, tracking_rms=rms, tracking_max=largest,
        tracking_samples=int(errors.size), nees=nees, failures=tuple(failures),
    )


def format_report(report: MissionReport, record: MissionRecord) -> str:
    """The report as a few lines of text for the console."""
    lines = ["mission report"]
    for loop in report.loops:
        missed = f" (missed {', '.join(loop.missed)})" if loop.missed else ""
        lines.append(f"  trajectory {loop.trajectory_id} loop {loop.index + 1}: "
                     f"{loop.start:7.1f}-{loop.end:7.1f} s, coverage {100 * loop.coverage:.0f} %"
                     f"{missed}")
    for switch in report.switches:
        lines.append(f"  switch {switch.from_id} -> {switch.to_id} at {switch.time:.1f} s: "
                     f"largest setpoint step {switch.max_step:.2f} m (a jump would exceed "
                     f"{switch.allowed_step:.2f} m)")
    for plan in record.plans:
        flown = report.flown_peak.get(plan.trajectory_id, {})
        if not flown:
            continue
        worst = max(flown, key=lambda i: flown[i] / plan.bounds.get(i, math.inf))
        lines.append(f"  trajectory {plan.trajectory_id}: worst variance flown "
                     f"{flown[worst]:.3g} ({worst}) vs bound "
                     f"{plan.bounds.get(worst, math.nan):.3g}"
                     f"; all POIs: {max(flown[i] / plan.bounds[i] for i in flown):.3f} x bound "
                     "at most")
    lines.append(f"  tracking error while tracking: RMS {report.tracking_rms:.2f} m, max "
                 f"{report.tracking_max:.2f} m ({report.tracking_samples} poses)")
    if report.nees is not None:
        lines.append(f"  NEES: {report.nees}: "
                     f"{'consistent' if report.nees.passed else 'INCONSISTENT'}")
    lines.append("  verdict: " + ("the mission met its plan" if report.met_plan else
                                  "FAILED: " + "; ".join(report.failures)))
    return "\n".join(lines)


def report_json(report: MissionReport, record: MissionRecord) -> dict[str, Any]:
    """The report as JSON-ready data (format ``ftop.mission_report`` version 1)."""

    def clean(value: float) -> float | None:
        return float(value) if math.isfinite(value) else None

    return {
        "format": "ftop.mission_report", "version": 1,
        "met_plan": report.met_plan, "failures": list(report.failures),
        "loops": [{"trajectory_id": loop.trajectory_id, "loop": loop.index + 1,
                   "start_s": loop.start, "end_s": loop.end, "coverage": loop.coverage,
                   "missed": list(loop.missed)} for loop in report.loops],
        "switches": [{"time_s": s.time, "from": s.from_id, "to": s.to_id,
                      "max_setpoint_step_m": s.max_step, "allowed_step_m": s.allowed_step,
                      "smooth": s.smooth} for s in report.switches],
        "variance": [{"trajectory_id": plan.trajectory_id, "poi": poi_id,
                      "flown_peak": peak, "bound": float(plan.bounds.get(poi_id, math.nan)),
                      "ratio": peak / float(plan.bounds.get(poi_id, math.nan))}
                     for plan in record.plans
                     for poi_id, peak in report.flown_peak.get(plan.trajectory_id, {}).items()],
        "worst_ratio": report.worst_ratio, "worst_poi": report.worst_poi,
        "tracking_rms_m": clean(report.tracking_rms), "tracking_max_m": clean(report.tracking_max),
        "tracking_samples": report.tracking_samples,
        "nees": None if report.nees is None else {
            "statistic": report.nees.statistic, "terms": report.nees.terms,
            "mean": report.nees.mean, "lower": float(report.nees.lower),
            "upper": float(report.nees.upper), "dof": report.nees.dof,
            "confidence": report.nees.confidence, "passed": bool(report.nees.passed)},
    }
