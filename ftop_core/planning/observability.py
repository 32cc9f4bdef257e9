"""What a trajectory actually observes: in-region intervals and the worst-phase exact bound.

The Kalman filter samples at ``t = phi + m / f_s`` for an unknown phase ``phi`` (the planner
cannot choose when the sensor fires, Problem 1: "for any initial sampling position"). For each
POI, the time intervals of one loop during which the vehicle is within its observation disc
(x-y distance <= r) decide which samples observe it. The observation pattern of a POI only
changes when a sample instant crosses one of its interval ends, so the supremum over all phases
of its steady-state peak is the maximum over finitely many phases: every interval end (mod
1/f_s) and every midpoint between consecutive ends. This is exact, counts the extra
observations of straight links that cross other regions, and needs a loop that is a whole
number of samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .trajectory import Trajectory
from .uncertainty import periodic_pattern_peak

__all__ = ["INSIDE_TOLERANCE", "RegionIntervals", "region_intervals", "worst_phase_bound",
           "observed_pattern"]

# A position is inside a disc when its x-y distance is <= r (1 + INSIDE_TOLERANCE): the planned
# in-region splines touch the circle exactly at entry and exit.
INSIDE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class RegionIntervals:
    """Per POI, the closed intervals [start, end] (s, within one loop) spent inside its disc."""

    starts: tuple[np.ndarray, ...]
    ends: tuple[np.ndarray, ...]
    period: float


def _inside(
    trajectory: Trajectory, t: np.ndarray, centres: np.ndarray, radii: np.ndarray
) -> np.ndarray:
    xy = trajectory.position(t)[:, :2]
    return np.hypot(*(xy - centres).T) <= radii * (1.0 + INSIDE_TOLERANCE)


def _refine(
    trajectory: Trajectory, inside_t: np.ndarray, outside_t: np.ndarray, centres: np.ndarray,
    radii: np.ndarray, iterations: int = 32,
) -> np.ndarray:
    """Bisection between inside and outside times: the last inside instant (vectorised)."""
    a, b = inside_t.astype(float).copy(), outside_t.astype(float).copy()
    for _ in range(iterations):
        middle = 0.5 * (a + b)
        ok = _inside(trajectory, middle, centres, radii)
        a = np.where(ok, middle, a)
        b = np.where(ok, b, middle)
    return a


def region_intervals(
    trajectory: Trajectory, centres_xy: np.ndarray, radii: np.ndarray, step: float | None = None
) -> RegionIntervals:
    """Intervals of one loop inside each disc, by dense sampling and bisection to ~1e-11 s.

    Args:
        trajectory: the periodic trajectory.
        centres_xy: (N, 2) disc centres, m (ENU x-y).
        radii: (N,) disc radii, m.
        step: sampling step, s; default ``min(0.01, r_min / (4 v_peak))`` so that no pass
            through a disc wider than a quarter radius is missed. Grazing passes shorter than
            the step can be missed: they only remove observations, so the bound stays an upper
            bound.
    """
    centres_xy = np.asarray(centres_xy, float)
    radii = np.asarray(radii, float)
    period = trajectory.period
    if step is None:
        probe = trajectory.sample(np.linspace(0.0, period, 2001))
        speed = float(np.max(np.linalg.norm(probe.velocity, axis=1))) or 1.0
        step = min(0.01, float(np.min(radii)) / (4.0 * speed))
    count = max(2, int(np.ceil(period / step)) + 1)
    t = np.linspace(0.0, period, count)
    xy = trajectory.position(t)[:, :2]
    # candidate (POI, sample) pairs within the largest radius, from k-d trees (C speed)
    pairs = cKDTree(centres_xy).sparse_distance_matrix(
        cKDTree(xy), float(radii.max()) * (1.0 + 1e-6), output_type="coo_matrix"
    )
    poi, sample = pairs.row, pairs.col
    inside = np.zeros((len(radii), count), dtype=bool)
    distance = np.hypot(*(xy[sample] - centres_xy[poi]).T)
    hit = distance <= radii[poi] * (1.0 + INSIDE_TOLERANCE)
    inside[poi[hit], sample[hit]] = True
    change = np.diff(inside.astype(np.int8), axis=1)
    rise_poi, rise = np.nonzero(change == 1)  # t[k] outside, t[k+1] inside
    fall_poi, fall = np.nonzero(change == -1)  # t[k] inside, t[k+1] outside
    begins = _refine(trajectory, t[rise + 1], t[rise], centres_xy[rise_poi], radii[rise_poi])
    finishes = _refine(trajectory, t[fall], t[fall + 1], centres_xy[fall_poi], radii[fall_poi])
    starts: list[np.ndarray] = []
    ends: list[np.ndarray] = []
    for index in range(len(radii)):
        begin = list(begins[rise_poi == index])
        finish = list(finishes[fall_poi == index])
        if inside[index, 0]:
            begin.insert(0, 0.0)
        if inside[index, -1]:
            finish.append(period)
        if inside[index, 0] and inside[index, -1] and len(begin) > 1:
            # [b_last, period] and [0, f_0] are one interval across the loop end
            wrap_end = finish[0] + period
            begin, finish = begin[1:], finish[1:-1] + [wrap_end]
        starts.append(np.array(begin, dtype=float))
        ends.append(np.array(finish, dtype=float))
    return RegionIntervals(tuple(starts), tuple(ends), period)


def observed_pattern(
    starts: np.ndarray, ends: np.ndarray, period: float, phase: float, sampling_rate: float,
    samples: int,
) -> np.ndarray:
    """Boolean (samples,) pattern: sample m at ``phase + m / f_s`` is inside an interval."""
    t = np.mod(phase + np.arange(samples) / sampling_rate, period)
    observed = np.zeros(samples, dtype=bool)
    for shift in (0.0, -period):  # intervals may end past the loop end (wrapped)
        local = t - shift
        index = np.searchsorted(starts, local, side="right") - 1
        valid = index >= 0
        observed[valid] |= local[valid] <= ends[index[valid]]
    return observed


def worst_phase_bound(
    intervals: RegionIntervals,
    process_noise: np.ndarray,
    measurement_noise: np.ndarray,
    sampling_rate: float,
    loop_samples: int,
) -> tuple[np.ndarray, np.ndarray]:
    """(peak variance, guaranteed observations per loop) of each POI over all sampling phases.

    ``loop_samples`` must satisfy ``period * f_s == loop_samples`` (a whole number of samples).
    A POI never inside its disc gets ``inf`` and 0 observations.
    """
    h = 1.0 / sampling_rate
    if abs(intervals.period * sampling_rate - loop_samples) > 1e-6:
        raise ValueError(
            f"loop of {intervals.period} s is not {loop_samples} samples at {sampling_rate} Hz"
        )
    rows: list[np.ndarray] = []
    owner: list[int] = []
    for index, (start, end) in enumerate(zip(intervals.starts, intervals.ends, strict=True)):
        if start.size == 0:
            continue
        breaks = np.unique(np.mod(np.concatenate([start, end]), h))
        gaps = np.diff(np.append(breaks, breaks[0] + h))
        middles = np.mod(breaks + 0.5 * gaps, h)
        for phase in np.concatenate([breaks, middles]):
            rows.append(observed_pattern(start, end, intervals.period, float(phase),
                                         sampling_rate, loop_samples))
            owner.append(index)
    count = len(intervals.starts)
    peaks = np.full(count, np.inf)
    observations = np.zeros(count, dtype=np.int64)
    if not rows:
        return peaks, observations
    owners = np.array(owner)
    pattern = np.array(rows)
    w = np.asarray(process_noise, float)[owners]
    v = np.broadcast_to(np.asarray(measurement_noise, float), (count,))[owners]
    row_peaks = periodic_pattern_peak(pattern, w, v, sampling_rate)
    row_counts = pattern.sum(axis=1)
    for index in np.unique(owners):
        mine = owners == index
        peaks[index] = row_peaks[mine].max()
        observations[index] = row_counts[mine].min()
    return peaks, observations
