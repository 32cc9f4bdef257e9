"""Separation of a fleet's planned trajectories: no two vehicles closer than a distance.

Two checks, both by dense sampling with a margin that makes them safe between samples:

- :func:`min_distance_in_time`: vehicles flying one common period (a shared loop, phases
  apart): positions of every vehicle at the same instants, ``dt`` apart. Between two samples a
  pair's distance changes by at most ``(v_a + v_b) dt / 2`` (each speed at most its v_max), so
  the true minimum is at least the sampled one minus that margin.
- :func:`min_distance_in_space`: vehicles on loops of unrelated periods (a partition): their
  relative phase drifts through every value, so only the paths count. Each path is sampled at
  most ``spacing`` metres apart; every point of a path is within ``spacing / 2`` of a sample,
  so the true distance between two paths is at least the sampled one minus ``spacing``.

Positions are metres ENU (3-D distance: vehicles on altitude layers are apart by their
layers), times seconds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .trajectory import Trajectory

__all__ = ["Closest", "close_path_times", "min_distance_in_time", "min_distance_in_space",
           "path_samples"]


@dataclass(frozen=True)
class Closest:
    """The closest approach of two vehicles found by sampling.

    Attributes:
        distance: sampled minimum distance, m.
        guaranteed: a lower bound of the true minimum (sampled minus the margin), m.
        first, second: indices of the two vehicles.
        time: fleet time of the approach, s (None for a path check).
        where: (x, y, z) of the first vehicle there, m ENU.
    """

    distance: float
    guaranteed: float
    first: int
    second: int
    time: float | None
    where: tuple[float, float, float]


def _positions(trajectory: Trajectory, times: np.ndarray) -> np.ndarray:
    return np.asarray(trajectory.position(np.mod(times, trajectory.period)), dtype=float)


def min_distance_in_time(trajectories: Sequence[Trajectory], phases: Sequence[float],
                         period: float, speeds: Sequence[float], dt: float = 0.05,
                         ) -> Closest | None:
    """Closest approach of vehicles flying ``trajectory[k]`` at time ``t + phases[k]``.

    ``period`` (s) is the common period of all of them; ``speeds`` their v_max (m/s) for the
    margin; ``dt`` the sampling step (s). None for fewer than two vehicles.
    """
    if len(trajectories) < 2:
        return None
    steps = max(2, math.ceil(period / dt))
    times = np.arange(steps) * (period / steps)
    step = period / steps
    positions = [_positions(t, times + phase) for t, phase in zip(trajectories, phases,
                                                                  strict=True)]
    best: Closest | None = None
    for a in range(len(positions)):
        for b in range(a + 1, len(positions)):
            gap = np.linalg.norm(positions[a] - positions[b], axis=1)
            k = int(np.argmin(gap))
            margin = 0.5 * (speeds[a] + speeds[b]) * step
            found = Closest(float(gap[k]), float(gap[k]) - margin, a, b, float(times[k]),
                            tuple(float(x) for x in positions[a][k]))  # type: ignore[arg-type]
            if best is None or found.guaranteed < best.guaranteed:
                best = found
    return best


def path_samples(trajectory: Trajectory, spacing: float, speed: float) -> np.ndarray:
    """(n, 3) points of one loop at most ``spacing`` m apart (``speed``: its v_max, m/s)."""
    steps = max(2, math.ceil(trajectory.period * speed / spacing))
    times = np.arange(steps) * (trajectory.period / steps)
    return _positions(trajectory, times)


def min_distance_in_space(trajectories: Sequence[Trajectory], speeds: Sequence[float],
                          spacing: float = 0.5) -> Closest | None:
    """Closest approach of the paths of vehicles whose loops have unrelated periods."""
    if len(trajectories) < 2:
        return None
    from scipy.spatial import cKDTree

    points = [path_samples(t, spacing, s) for t, s in zip(trajectories, speeds, strict=True)]
    trees = [cKDTree(p) for p in points]
    best: Closest | None = None
    for a in range(len(points)):
        for b in range(a + 1, len(points)):
            gap, index = trees[b].query(points[a], k=1)
            k = int(np.argmin(gap))
            found = Closest(float(gap[k]), float(gap[k]) - spacing, a, b, None,
                            tuple(float(x) for x in points[a][k]))  # type: ignore[arg-type]
            del index
            if best is None or found.guaranteed < best.guaranteed:
                best = found
    return best


def close_path_times(first: Trajectory, second: Trajectory, speeds: tuple[float, float],
                     distance: float, spacing: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Loop times (s) of each path's samples near the other path (where two may meet).

    Near: closer than ``distance`` + ``spacing`` (m) to a sample of the other path.
    """
    from scipy.spatial import cKDTree

    a = path_samples(first, spacing, speeds[0])
    b = path_samples(second, spacing, speeds[1])
    reach = distance + spacing
    near_a = np.isfinite(cKDTree(b).query(a, k=1, distance_upper_bound=reach)[0])
    near_b = np.isfinite(cKDTree(a).query(b, k=1, distance_upper_bound=reach)[0])
    times_a = np.flatnonzero(near_a) * (first.period / a.shape[0])
    times_b = np.flatnonzero(near_b) * (second.period / b.shape[0])
    return times_a, times_b
