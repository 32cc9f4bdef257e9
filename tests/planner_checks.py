"""Independent checks of a received ftop_msgs/Trajectory (no ftop_core code under test).

- :func:`loop_positions`: the loop evaluated from the message alone, as TrajectorySegment.msg
  documents it (lines, and uniform cubic B-splines through scipy.interpolate.BSpline).
- :func:`brute_force_peaks`: the steady-state peak variance of every POI, by running the scalar
  Kalman filter itself (prediction w / f_s per sample, update P v / (P + v) when the vehicle is
  within the radius at a sample instant) loop after loop until it is periodic, at every sampling
  phase where the observation pattern can differ (found by dense sampling of the trajectory),
  taking the worst phase. The planner's bound must equal it.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import BSpline


def _segment_positions(segment, local: np.ndarray) -> np.ndarray:
    if segment.type == segment.TYPE_LINE:
        start = np.array([segment.start.x, segment.start.y, segment.start.z])
        velocity = np.array([segment.velocity.x, segment.velocity.y, segment.velocity.z])
        return start + local[:, None] * velocity
    points = np.array([[p.x, p.y, p.z] for p in segment.control_points])
    intervals = len(points) - 3
    dt = segment.knot_spacing
    knots = (np.arange(intervals + 7) - 3) * dt
    spline = BSpline(knots, points, 3, extrapolate=False)
    return spline(np.clip(local, 0.0, intervals * dt))


def loop_positions(message, times: np.ndarray) -> np.ndarray:
    """Positions (n, 3) of the message's loop at loop times ``times`` (mod period)."""
    phase = np.mod(np.asarray(times, dtype=float), message.period)
    starts = np.array([s.start_time for s in message.segments])
    index = np.clip(np.searchsorted(starts, phase, side="right") - 1, 0, len(starts) - 1)
    out = np.empty((phase.size, 3))
    for k in np.unique(index):
        mask = index == k
        segment = message.segments[int(k)]
        out[mask] = _segment_positions(segment, phase[mask] - segment.start_time)
    return out


def _inside(message, times: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    xy = loop_positions(message, times)[:, :2]
    distance = np.linalg.norm(xy[:, None, :] - centres[None, :, :], axis=2)
    return distance <= radii[None, :] * (1.0 + 1e-9)


def brute_force_peaks(message, problem, *, dense_step: float = 1e-3):
    """(peaks, fewest observations per loop over phases), both in the order of poi_ids."""
    order = [problem.ids.index(poi_id) for poi_id in message.poi_ids]
    centres = problem.centres_xy[order]
    radii = problem.radii[order]
    w = problem.process_noise[order]
    v = problem.measurement_noise[order]
    rate = message.sampling_rate
    samples = round(message.period * rate)
    sample_period = 1.0 / rate
    # Phases where a sample instant crosses the boundary of a disc (to dense_step).
    grid = np.arange(0.0, message.period, dense_step)
    inside = _inside(message, grid, centres, radii)
    changes = np.flatnonzero(np.any(inside != np.roll(inside, -1, axis=0), axis=1))
    boundaries = np.sort(np.mod(grid[changes] + dense_step / 2, sample_period))
    if boundaries.size == 0:
        phases = np.array([0.0])
    else:
        following = np.append(boundaries[1:], boundaries[0] + sample_period)
        phases = np.mod((boundaries + following) / 2, sample_period)
    # Observation pattern of every phase: (phases, samples, POIs).
    times = phases[:, None] + np.arange(samples)[None, :] * sample_period
    observed = _inside(message, times.ravel(), centres, radii).reshape(
        phases.size, samples, len(order))
    variance = np.ones((phases.size, len(order)))
    peak = np.zeros_like(variance)
    for _ in range(5000):
        start = variance.copy()
        peak = np.zeros_like(variance)
        for m in range(samples):
            peak = np.maximum(peak, variance)  # the prior, before the sample's update
            update = variance * v / (variance + v)
            variance = np.where(observed[:, m, :], update, variance) + w / rate
        if np.allclose(variance, start, rtol=1e-14, atol=0.0):
            break
    else:  # pragma: no cover - a POI never observed diverges
        raise AssertionError("the brute-force filter did not become periodic")
    return peak.max(axis=0), observed.sum(axis=1).min(axis=0)
