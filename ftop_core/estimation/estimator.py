"""The per-POI estimator: the Kalman filter kept current from poses and measurements.

Pure Python (no ROS, no clock): the caller passes clock times in integer nanoseconds. It ties
together

- the sample instants and the vehicle position at each of them
  (:class:`ftop_core.estimation.sampling.InstantSampler`: grid, interpolation, lagging poses,
  clock jumps),
- which POIs are observed at an instant: x-y distance to the position <= radius, as the planner
  counts it; with several vehicles (one pose track each), a POI inside the region of any
  vehicle's position is observed (:func:`ftop_core.evaluation.monitoring.observed_by_any`),
- the filter (:func:`ftop_core.estimation.kalman.kalman_step`): the variance of an observed POI
  is updated in any case, its mean when a measurement for that POI and instant arrived,
- the plan's promises (:mod:`ftop_core.estimation.plan_checks`): bound, revisit time, loop
  windows.

Measurements. A measurement of POI ``id`` stamped ``s`` belongs to the instant t_k nearest to
``s`` if ``|s - t_k| <= measurement_tolerance`` (< half a sample period, so at most one instant
qualifies). It is used when that instant is processed and the POI is observed then. Rejected and
reported (never raised): unknown id, non-finite value, stamp off every instant, stamp too far in
the future, instant already processed (late), a second one for the same POI and instant, an
instant processed without a position (measurement with no pose), POI not observed at the instant.

POI set changes keep the mean, variance, last observation and loop count of every id that
survives (with the new noise parameters and position from then on); new ids start from the
initial mean and variance; removed ids are dropped.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..evaluation.monitoring import observed_by_any
from .kalman import KalmanState, kalman_step
from .plan_checks import PlannedMonitoring
from .sampling import NS_PER_S, Instant, InstantSampler, Issue, SamplerSettings

__all__ = [
    "PoiModel",
    "EstimatorSettings",
    "InstantEstimate",
    "PlanCheck",
    "PoiEstimator",
    "INPUT_ISSUE_KINDS",
]

#: Every kind of bad input or clock event the estimator reports (counted per kind).
INPUT_ISSUE_KINDS = (
    "pose_not_finite",
    "pose_out_of_order",
    "pose_from_future",
    "pose_wrong_frame",
    "clock_not_started",
    "clock_jump_backward",
    "clock_jump_forward",
    "instant_without_pose",
    "measurement_unknown_poi",
    "measurement_not_finite",
    "measurement_off_instant",
    "measurement_from_future",
    "measurement_late",
    "measurement_duplicate",
    "measurement_without_pose",
    "measurement_outside_region",
    "pois_invalid",
    "trajectory_invalid",
    "trajectory_sampling_rate",
)


@dataclass(frozen=True)
class PoiModel:
    """One POI as the estimator needs it: id, x-y centre (m, ENU), radius (m), w, v."""

    id: str
    x: float
    y: float
    radius: float
    process_noise: float
    measurement_noise: float


@dataclass(frozen=True)
class EstimatorSettings:
    """Estimator options.

    Attributes:
        sampler: timing rules (sample rate, waits, tolerances).
        initial_variance_factor: initial variance of a POI is this times its w (the
            simulator's 100 w, :data:`ftop_core.evaluation.monitoring.INITIAL_VARIANCE_FACTOR`).
        initial_mean: initial mean of every POI.
        measurement_tolerance_ns: largest distance of a measurement's stamp to its instant.
        variance_margin: relative margin over the planner's bound before a POI is reported.
        revisit_margin_ns: margin over the planned revisit time before a POI is reported.
        bound_grace_loops: loops after a plan's loop origin before variances are checked
            against its bound (the initial variance is not the steady state).
    """

    sampler: SamplerSettings
    initial_variance_factor: float = 100.0
    initial_mean: float = 0.0
    measurement_tolerance_ns: int = 0
    variance_margin: float = 0.05
    revisit_margin_ns: int = 2 * NS_PER_S
    bound_grace_loops: float = 1.0

    def __post_init__(self) -> None:
        half_period = 0.5 * NS_PER_S / self.sampler.sampling_rate
        if not 0 <= self.measurement_tolerance_ns < half_period:
            raise ValueError(
                "measurement tolerance must be >= 0 and below half a sample period "
                f"({half_period / NS_PER_S:g} s), got "
                f"{self.measurement_tolerance_ns / NS_PER_S:g} s"
            )
        factor = self.initial_variance_factor
        if not (math.isfinite(factor) and factor > 0):
            raise ValueError(f"initial_variance_factor must be finite and > 0, got {factor!r}")
        for name in ("initial_mean", "variance_margin", "bound_grace_loops"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")
        if self.variance_margin < 0 or self.bound_grace_loops < 0 or self.revisit_margin_ns < 0:
            raise ValueError("margins and grace loops must be >= 0")


@dataclass(frozen=True)
class PlanCheck:
    """The checks of one instant against the active plan (empty tuples without a plan).

    ``overdue``: (id, seconds since the last observation, planned revisit time s) of POIs not
    observed for longer than their revisit time plus the margin. ``over_bound``: (id, prior
    variance, bound) of POIs above their bound times (1 + margin).
    """

    trajectory_id: int
    overdue: tuple[tuple[str, float, float], ...] = ()
    over_bound: tuple[tuple[str, float, float], ...] = ()
    variance_checked: bool = False


@dataclass(frozen=True)
class InstantEstimate:
    """The estimate after one sample instant (arrays follow ``ids``).

    Attributes:
        index, stamp_ns: the instant (k and t_k on the clock, ns).
        position: (3,) vehicle position used (ENU, m), None without one.
        ids: POI ids.
        mean, variance: posterior mean and variance at the instant.
        prior_variance: variance just before the instant's update (the largest variance over the
            sample interval that ends at the instant).
        observed: POIs observed at the instant; measured: of those, the ones whose mean moved.
        last_observed_ns: (N,) stamp of the last observed instant, -1 if never.
        loop_observations: (N,) observed instants in the current loop window.
        loop_start_ns: start of the current loop window (the estimator's start without a plan).
        bound: (N,) the planner's bound (NaN where the plan has none or without a plan).
        check: checks against the plan.
        skipped: sample intervals covered by this step (see :class:`Instant`).
    """

    index: int
    stamp_ns: int
    position: np.ndarray | None
    ids: tuple[str, ...]
    mean: np.ndarray
    variance: np.ndarray
    prior_variance: np.ndarray
    observed: np.ndarray
    measured: np.ndarray
    last_observed_ns: np.ndarray
    loop_observations: np.ndarray
    loop_start_ns: int
    bound: np.ndarray
    check: PlanCheck
    skipped: int = 1

    @property
    def max_variance(self) -> float:
        """Largest prior variance over the POIs (NaN without POIs)."""
        return float(np.max(self.prior_variance)) if self.prior_variance.size else math.nan


class PoiEstimator:
    """Per-POI Kalman filter over sample instants (see the module docstring)."""

    def __init__(self, settings: EstimatorSettings, pois: Sequence[PoiModel] = (),
                 vehicles: int = 1) -> None:
        self.settings = settings
        self.sampler = InstantSampler(settings.sampler, vehicles)
        self.ids: tuple[str, ...] = ()
        self._index: dict[str, int] = {}
        self._centres = np.zeros((0, 2))
        self._radii = np.zeros(0)
        self._w = np.zeros(0)
        self._v = np.zeros(0)
        self._state = KalmanState(np.zeros(0), np.zeros(0))
        self._last_observed = np.zeros(0, dtype=np.int64)
        self._reference = np.zeros(0, dtype=np.int64)  # revisit clock start per POI
        self._loop_count = np.zeros(0, dtype=np.int64)
        self._window: tuple[int, int] | None = None  # (trajectory id, window index)
        self._window_start_ns = 0
        self._measurements: dict[int, dict[int, float]] = {}  # instant -> POI index -> value
        self._plans: list[PlannedMonitoring] = []  # active first, then pending (by start)
        self._now_ns = 0
        self._plan_cache: tuple | None = None
        self._carry_samples: float | None = None  # first step after a rate change
        self.set_pois(pois)

    # ----------------------------------------------------------------------------- inputs

    def set_pois(self, pois: Sequence[PoiModel]) -> None:
        """Replace the POI set; surviving ids keep their state (see the module docstring)."""
        ids = tuple(p.id for p in pois)
        if len(set(ids)) != len(ids):
            raise ValueError("POI ids must be unique")
        old = self._index
        keep = np.array([old.get(poi, -1) for poi in ids], dtype=np.int64)
        survived = keep >= 0
        w = np.array([p.process_noise for p in pois], dtype=float)
        v = np.array([p.measurement_noise for p in pois], dtype=float)
        radii = np.array([p.radius for p in pois], dtype=float)
        for name, values in (("process noise", w), ("measurement noise", v), ("radius", radii)):
            if not (np.all(np.isfinite(values)) and np.all(values > 0)):
                raise ValueError(f"POI {name} must be finite and > 0")
        centres = np.array([[p.x, p.y] for p in pois], dtype=float).reshape(-1, 2)
        if not np.all(np.isfinite(centres)):
            raise ValueError("POI positions must be finite")
        count = len(ids)
        mean = np.full(count, self.settings.initial_mean)
        variance = self.settings.initial_variance_factor * w
        last = np.full(count, -1, dtype=np.int64)
        reference = np.full(count, max(self._now_ns, 0), dtype=np.int64)
        loop = np.zeros(count, dtype=np.int64)
        src = keep[survived]
        mean[survived] = self._state.mean[src]
        variance[survived] = self._state.variance[src]
        last[survived] = self._last_observed[src]
        reference[survived] = self._reference[src]
        loop[survived] = self._loop_count[src]
        self.ids, self._index = ids, {poi: i for i, poi in enumerate(ids)}
        self._centres, self._radii, self._w, self._v = centres, radii, w, v
        self._state = KalmanState(mean, variance)
        self._last_observed, self._reference, self._loop_count = last, reference, loop
        # pending measurements refer to old indices: re-key them by id
        remap = {i: self._index.get(poi) for poi, i in old.items()}
        self._measurements = {
            k: {remap[i]: z for i, z in values.items() if remap.get(i) is not None}
            for k, values in self._measurements.items()
        }

    def set_settings(self, settings: EstimatorSettings) -> None:
        """New options; the filter state, POIs, plans and poses are kept.

        A new sampling rate starts a new grid at its first instant after the last processed
        one; the prediction to that instant covers the time that actually passed. Pending
        measurements of the old grid's instants are dropped.
        """
        old = self.sampler
        self.settings = settings
        if settings.sampler.sampling_rate == old.settings.sampling_rate:
            old.settings = settings.sampler
            return
        sampler = InstantSampler(settings.sampler, len(old.tracks))
        sampler.tracks = old.tracks
        sampler.restore_clock(old)
        if old.next_index is not None:
            last_ns = old.grid.instant_ns(old.next_index - 1)
            sampler.next_index = sampler.grid.first_index_at_or_after(last_ns + 1)
            elapsed = sampler.grid.instant_ns(sampler.next_index) - last_ns
            self._carry_samples = elapsed * settings.sampler.sampling_rate / NS_PER_S
        self.sampler = sampler
        self._measurements.clear()

    def set_plan(self, plan: PlannedMonitoring) -> None:
        """Use ``plan`` from its start stamp on.

        Plans that would start at or after it are dropped (it supersedes them); the plan flown
        now stays active until ``plan.start_ns``.
        """
        self._plans = [p for p in self._plans if p.start_ns < plan.start_ns] + [plan]

    @property
    def plan(self) -> PlannedMonitoring | None:
        """The plan of the latest processed instant (None before any)."""
        return self._plans[0] if self._plans and self._plans[0].start_ns <= self._now_ns else None

    def add_pose(self, stamp_ns: int, position: Sequence[float], now_ns: int,
                 vehicle: int = 0) -> Issue | None:
        """A position (ENU, m) of ``vehicle`` (0 ... vehicles - 1) stamped ``stamp_ns``.

        Returns an Issue if it is rejected.
        """
        return self.sampler.add_pose(int(stamp_ns), np.asarray(position, dtype=float), now_ns,
                                     vehicle)

    def add_measurement(
        self, poi_id: str, stamp_ns: int, value: float, now_ns: int
    ) -> Issue | None:
        """A measurement of ``poi_id`` stamped ``stamp_ns``; an Issue if rejected."""
        index = self._index.get(poi_id)
        if index is None:
            return Issue("measurement_unknown_poi", f"measurement of unknown POI '{poi_id}'")
        if not math.isfinite(value):
            return Issue("measurement_not_finite", f"measurement of '{poi_id}' is {value!r}")
        settings = self.settings
        grid = self.sampler.grid
        if stamp_ns > now_ns + settings.sampler.future_tolerance_ns:
            return Issue("measurement_from_future",
                         f"measurement of '{poi_id}' stamped "
                         f"{(stamp_ns - now_ns) / NS_PER_S:.3f} s ahead of the clock")
        before = grid.last_index_at_or_before(stamp_ns)
        k = min((before, before + 1), key=lambda j: abs(grid.instant_ns(j) - stamp_ns))
        if abs(grid.instant_ns(k) - stamp_ns) > settings.measurement_tolerance_ns:
            return Issue("measurement_off_instant",
                         f"measurement of '{poi_id}' stamped {stamp_ns} ns is "
                         f"{abs(grid.instant_ns(k) - stamp_ns) / NS_PER_S:.4f} s from the nearest "
                         "sample instant")
        nxt = self.sampler.next_index
        if nxt is not None and k < nxt:
            return Issue("measurement_late",
                         f"measurement of '{poi_id}' for instant {k} arrived after the instant "
                         "was processed")
        slot = self._measurements.setdefault(k, {})
        if index in slot:
            return Issue("measurement_duplicate",
                         f"second measurement of '{poi_id}' for instant {k} (the first is kept)")
        slot[index] = float(value)
        return None

    # ------------------------------------------------------------------------------ advance

    def advance(
        self, now_ns: int, timeouts: bool = True
    ) -> tuple[list[InstantEstimate], list[Issue]]:
        """Process every instant due at clock time ``now_ns``; their estimates and issues.

        ``timeouts``: see :meth:`ftop_core.estimation.sampling.InstantSampler.ready`.
        """
        instants, issues = self.sampler.ready(int(now_ns), timeouts)
        if any(issue.kind == "clock_jump_backward" for issue in issues):
            # the old timeline's pending measurements and revisit clocks mean nothing now
            self._measurements.clear()
            self._now_ns = int(now_ns)
            self._reference = np.full(len(self.ids), int(now_ns), dtype=np.int64)
        results = []
        for instant in instants:
            result, instant_issues = self._process(instant)
            results.append(result)
            issues.extend(instant_issues)
        return results, issues

    def _activate_plan(self, time_ns: int) -> PlannedMonitoring | None:
        """The plan flown at ``time_ns`` (the last one started); older ones are dropped."""
        started = [i for i, p in enumerate(self._plans) if p.start_ns <= time_ns]
        if not started:
            return None
        self._plans = self._plans[started[-1]:]
        return self._plans[0]

    def _process(self, instant: Instant) -> tuple[InstantEstimate, list[Issue]]:
        issues: list[Issue] = []
        t = instant.stamp_ns
        plan_before = self.plan
        self._now_ns = t
        plan = self._activate_plan(t)
        if plan is not None and plan is not plan_before:
            # revisit times of a new plan count from its loop origin
            self._reference = np.maximum(self._reference, plan.origin_ns)
        count = len(self.ids)
        measured = np.zeros(count, dtype=bool)
        values = np.full(count, np.nan)
        pending = {}
        stretch_start = instant.index - instant.skipped + 1
        for k in [k for k in self._measurements if k <= instant.index]:
            slot = self._measurements.pop(k)
            if k == instant.index:
                pending = slot
            elif slot and k >= stretch_start:  # inside a stretch without poses
                issues.append(Issue("measurement_without_pose",
                                    f"{len(slot)} measurement(s) for instant {k}, processed "
                                    "without a position"))
            elif slot:  # stamped before the estimator started sampling
                issues.append(Issue("measurement_late",
                                    f"{len(slot)} measurement(s) for instant {k}, before the "
                                    "first sampled instant"))
        if instant.position is None:
            observed = np.zeros(count, dtype=bool)
            if instant.skipped == 1:
                issues.append(Issue("instant_without_pose",
                                    f"no pose around instant {instant.index} ({t} ns)"))
            if pending:
                issues.append(Issue("measurement_without_pose",
                                    f"{len(pending)} measurement(s) for instant "
                                    f"{instant.index}, which has no position"))
        else:
            observed = observed_by_any(instant.positions or (instant.position,),
                                       self._centres, self._radii)
            for i, z in pending.items():
                if observed[i]:
                    measured[i], values[i] = True, z
                else:
                    issues.append(Issue("measurement_outside_region",
                                        f"measurement of '{self.ids[i]}' for instant "
                                        f"{instant.index}, when no vehicle is inside its region"))
        samples: float = instant.skipped
        if self._carry_samples is not None:
            samples = self._carry_samples + instant.skipped - 1
            self._carry_samples = None
        step = kalman_step(self._state, self._w, self._v, self.settings.sampler.sampling_rate,
                           observed, measured, values, samples=samples)
        self._state = step.state
        self._last_observed = np.where(observed, t, self._last_observed)
        # loop windows
        if plan is not None:
            window_index, window_start = plan.window(t)
            window = (plan.trajectory_id, window_index)
        else:
            window, window_start = (0, 0), self._window_start_ns
        if window != self._window:
            if self._window is not None:
                self._loop_count = np.zeros(count, dtype=np.int64)
            self._window = window
            self._window_start_ns = window_start if plan is not None else t
        self._loop_count = self._loop_count + observed
        bound, revisit = self._plan_arrays(plan)
        check = PlanCheck(0) if plan is None else self._check(plan, t, step.prior, bound, revisit)
        result = InstantEstimate(
            index=instant.index, stamp_ns=t, position=instant.position, ids=self.ids,
            mean=step.state.mean.copy(), variance=step.state.variance.copy(),
            prior_variance=step.prior, observed=observed, measured=measured,
            last_observed_ns=self._last_observed.copy(),
            loop_observations=self._loop_count.copy(), loop_start_ns=self._window_start_ns,
            bound=bound, check=check, skipped=instant.skipped,
        )
        return result, issues

    def _plan_arrays(self, plan: PlannedMonitoring | None) -> tuple[np.ndarray, np.ndarray]:
        """(bound, revisit time s) per POI of the current set under ``plan`` (NaN: none)."""
        key = (id(plan), self.ids)
        if self._plan_cache is None or self._plan_cache[0] != key:
            if plan is None:
                arrays = (np.full(len(self.ids), np.nan), np.full(len(self.ids), np.nan))
            else:
                arrays = (
                    np.array([plan.peak_variance.get(p, np.nan) for p in self.ids], dtype=float),
                    np.array([plan.revisit_time.get(p, np.nan) for p in self.ids], dtype=float),
                )
            self._plan_cache = (key, plan, arrays)
        return self._plan_cache[2]

    def _check(
        self, plan: PlannedMonitoring, t: int, prior: np.ndarray, bound: np.ndarray,
        revisit: np.ndarray,
    ) -> PlanCheck:
        settings = self.settings
        last = np.where(self._last_observed <= t, self._last_observed, -1)
        since = np.maximum(last, self._reference)
        elapsed = (t - since) / NS_PER_S
        with np.errstate(invalid="ignore"):
            late = elapsed > revisit + settings.revisit_margin_ns / NS_PER_S
        overdue = tuple((self.ids[i], float(elapsed[i]), float(revisit[i]))
                        for i in np.flatnonzero(late))
        over: tuple[tuple[str, float, float], ...] = ()
        checked = plan.checks_variance_at(t, settings.bound_grace_loops)
        if checked:
            with np.errstate(invalid="ignore"):
                exceed = prior > bound * (1.0 + settings.variance_margin)
            over = tuple((self.ids[i], float(prior[i]), float(bound[i]))
                         for i in np.flatnonzero(exceed))
        return PlanCheck(plan.trajectory_id, overdue, over, checked)
