"""What a planned loop promises each POI, and the loop windows observations are counted in.

From a planned trajectory (period T, dwell window ``[a_i, b_i]`` of each POI in loop time, the
planner's bound ``peak_i``, the sampling rate f_s):

- **Bound.** The steady-state peak variance ``peak_i``: the largest prior variance of POI i
  once the flight is periodic, at the worst sampling phase
  (:func:`ftop_core.planning.observability.worst_phase_bound`). Flying the plan exactly, the
  prior variance at every instant stays at or below it once the initial variance has been
  forgotten (the filter converges to the periodic steady state from any initial variance).
- **Revisit time** ``r_i = T - (b_i - a_i) + 2 / f_s``: the longest time between two observed
  instants of POI i when the plan is flown exactly, at any sampling phase. The last instant
  inside one dwell is later than ``b_i - 1 / f_s`` and the first inside the next dwell is earlier
  than ``a_i + T + 1 / f_s``.
- **Loop windows** ``[origin + offset + j T, origin + offset + (j + 1) T)`` (j any integer),
  with ``origin`` the loop's time 0 on the clock (the trajectory's start stamp plus its
  transition) and ``offset`` the middle of the longest stretch of the loop without a dwell
  (:func:`ftop_core.evaluation.monitoring.loop_offset`), so that no visit is split between two
  windows. "Observations in the current loop" are counted in these windows.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from ..evaluation.monitoring import loop_offset
from .sampling import NS_PER_S

__all__ = ["PlannedMonitoring", "planned_monitoring", "revisit_times"]


def revisit_times(
    period: float, dwell: Mapping[str, tuple[float, float]], sampling_rate: float
) -> dict[str, float]:
    """Planned revisit time of each POI with a dwell window, s (see the module docstring)."""
    h = 1.0 / float(sampling_rate)
    return {poi: float(period) - (float(b) - float(a)) + 2.0 * h for poi, (a, b) in dwell.items()}


@dataclass(frozen=True)
class PlannedMonitoring:
    """What one planned trajectory promises (see the module docstring).

    Attributes:
        trajectory_id: the planner's id of the trajectory.
        start_ns: clock time from which this plan is flown (the trajectory's start stamp), ns.
        origin_ns: clock time of loop time 0 (start plus transition), ns.
        period: loop period T, s.
        window_offset: loop-window offset, s in [0, T).
        peak_variance: POI id -> the planner's bound.
        revisit_time: POI id -> planned revisit time, s.
        sampling_rate: the rate the plan was made for, Hz.
    """

    trajectory_id: int
    start_ns: int
    origin_ns: int
    period: float
    window_offset: float
    peak_variance: Mapping[str, float] = field(default_factory=dict)
    revisit_time: Mapping[str, float] = field(default_factory=dict)
    sampling_rate: float = 0.0

    def window(self, time_ns: int) -> tuple[int, int]:
        """(index j, start in ns) of the loop window holding ``time_ns``."""
        first_ns = self.origin_ns + round(self.window_offset * NS_PER_S)
        period_ns = self.period * NS_PER_S
        index = math.floor((time_ns - first_ns) / period_ns)
        return index, first_ns + round(index * period_ns)

    def checks_variance_at(self, time_ns: int, grace_loops: float) -> bool:
        """True once ``grace_loops`` periods have passed since the loop origin."""
        return time_ns >= self.origin_ns + grace_loops * self.period * NS_PER_S


def planned_monitoring(
    *,
    trajectory_id: int,
    start_ns: int,
    transition_duration: float,
    period: float,
    dwell: Mapping[str, tuple[float, float]],
    poi_ids: Sequence[str],
    peak_variance: Sequence[float],
    sampling_rate: float,
) -> PlannedMonitoring:
    """The promises of a trajectory (fields as in :class:`PlannedMonitoring`).

    Raises:
        ValueError: inconsistent or non-finite values.
    """
    if not (math.isfinite(period) and period > 0):
        raise ValueError(f"period must be finite and > 0 s, got {period!r}")
    if not (math.isfinite(transition_duration) and transition_duration >= 0):
        raise ValueError(f"transition duration must be >= 0 s, got {transition_duration!r}")
    if not (math.isfinite(sampling_rate) and sampling_rate > 0):
        raise ValueError(f"sampling rate must be finite and > 0 Hz, got {sampling_rate!r}")
    if len(poi_ids) != len(peak_variance):
        raise ValueError(
            f"{len(poi_ids)} POI ids but {len(peak_variance)} peak variances in the plan"
        )
    peaks = {}
    for poi, peak in zip(poi_ids, peak_variance, strict=True):
        if not (math.isfinite(peak) and peak > 0):
            raise ValueError(f"POI '{poi}': planned peak variance must be finite and > 0, "
                             f"got {peak!r}")
        peaks[str(poi)] = float(peak)
    return PlannedMonitoring(
        trajectory_id=int(trajectory_id),
        start_ns=int(start_ns),
        origin_ns=int(start_ns) + round(float(transition_duration) * NS_PER_S),
        period=float(period),
        window_offset=loop_offset(float(period), dwell),
        peak_variance=peaks,
        revisit_time=revisit_times(period, dwell, sampling_rate),
        sampling_rate=float(sampling_rate),
    )
