"""The monitoring Kalman filter over flown positions, and the coverage metrics of Table 1.

POIs are independent scalar random walks (Eq. 1-2), so the filter's covariance is diagonal and
every POI's variance evolves on its own (Eq. 11-12). At every sample instant ``t_k`` (``1/f_s``
apart) each POI whose x-y distance to the *flown* position is at most its radius is observed
(Eq. 10). Variance bookkeeping per sample k (the same convention as
:mod:`ftop_core.planning.uncertainty`)::

    prior_k     = posterior_{k-1} + w / f_s          (posterior_{-1} = initial, 100 w)
    posterior_k = prior_k v / (prior_k + v)  if observed at k, else prior_k

Between samples the variance grows linearly (Eq. 11), so its maximum over any time window is
the largest prior at the samples inside it (or at the first sample after it). At the periodic
steady state the largest prior over one loop is exactly
:func:`ftop_core.planning.uncertainty.periodic_pattern_peak` of the loop's observation pattern.

Loops. A loop window is ``[offset + j T, offset + (j + 1) T)`` with T the planned period; the
offset puts window boundaries in the middle of the longest stretch of the plan without any
region (:func:`loop_offset`), so that a little tracking lag never moves an observation across a
boundary. Only complete windows inside the flight count.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..estimation.kalman import predict_variance, update_variance

__all__ = [
    "FilterHistory",
    "observed_mask",
    "observed_by_any",
    "run_filter",
    "loop_offset",
    "loop_windows",
    "coverage_metrics",
    "INITIAL_VARIANCE_FACTOR",
]

#: Initial covariance 100 W (shared/reference/experiment-setup.md).
INITIAL_VARIANCE_FACTOR = 100.0


@dataclass(frozen=True)
class FilterHistory:
    """Variances at the sample instants, arrays (..., S, N).

    ``prior`` is the variance before the update of sample k, ``posterior`` after it.
    """

    prior: np.ndarray
    posterior: np.ndarray


def observed_mask(positions: np.ndarray, centres_xy: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Which POI each position observes: (..., 2 or 3) positions -> (..., N) booleans.

    A POI is observed when the x-y distance is <= its radius (2-D sampling, Sec. 3.3).
    """
    xy = np.asarray(positions, dtype=float)[..., None, :2]
    delta = xy - np.asarray(centres_xy, dtype=float)[..., :2]
    distance_sq = np.sum(delta * delta, axis=-1)
    with np.errstate(invalid="ignore"):
        return distance_sq <= np.asarray(radii, dtype=float) ** 2


def observed_by_any(
    positions: Sequence[np.ndarray | None], centres_xy: np.ndarray, radii: np.ndarray
) -> np.ndarray:
    """Which POI some vehicle observes at one instant: (N,) booleans.

    ``positions``: one (2 or 3,) position per vehicle (m, ENU), None for a vehicle without a
    position at the instant. A POI is observed when at least one vehicle is inside its region
    (:func:`observed_mask` per vehicle, combined with a logical or); no position, nothing.
    """
    count = np.asarray(radii).shape[0]
    present = [np.asarray(p, dtype=float) for p in positions if p is not None]
    if not present:
        return np.zeros(count, dtype=bool)
    return np.any(observed_mask(np.stack(present), centres_xy, radii), axis=0)


def run_filter(
    observed: np.ndarray,
    process_noise: np.ndarray,
    measurement_noise: np.ndarray,
    sampling_rate: float,
    initial: np.ndarray | None = None,
) -> FilterHistory:
    """Variance of every POI at every sample, for an observation history (..., S, N).

    The variance half of the project's one Kalman filter (:mod:`ftop_core.estimation.kalman`).

    Args:
        observed: booleans (..., S, N), sample k observes POI i.
        process_noise: (..., N) w_i per second.
        measurement_noise: (..., N) v_i.
        sampling_rate: f_s, Hz.
        initial: (..., N) variance before the first sample; default 100 w.
    """
    obs = np.asarray(observed, dtype=bool)
    w = np.asarray(process_noise, dtype=float)
    v = np.broadcast_to(np.asarray(measurement_noise, dtype=float), w.shape)
    state = INITIAL_VARIANCE_FACTOR * w if initial is None else np.asarray(initial, dtype=float)
    state = np.broadcast_to(state, obs.shape[:-2] + obs.shape[-1:]).astype(float)
    samples = obs.shape[-2]
    prior = np.empty(obs.shape, dtype=float)
    posterior = np.empty(obs.shape, dtype=float)
    for k in range(samples):
        p = predict_variance(state, w, sampling_rate)
        prior[..., k, :] = p
        state = update_variance(p, v, obs[..., k, :])
        posterior[..., k, :] = state
    return FilterHistory(prior=prior, posterior=posterior)


def loop_offset(period: float, dwell: Mapping[str, tuple[float, float]]) -> float:
    """Loop-window offset, s in [0, period).

    The middle of the longest gap between the planned dwell windows (cyclically); 0 when there
    are none.
    """
    if not dwell:
        return 0.0
    windows = sorted((float(a) % period, float(a) % period + (float(b) - float(a)))
                     for a, b in dwell.values())
    best_gap, best_mid = -math.inf, 0.0
    for index, (_, end) in enumerate(windows):
        nxt = windows[(index + 1) % len(windows)][0]
        if index + 1 == len(windows):
            nxt += period
        gap = nxt - end
        if gap > best_gap:
            best_gap, best_mid = gap, end + 0.5 * gap
    return best_mid % period


def loop_windows(period: float, duration: float, offset: float) -> list[tuple[float, float]]:
    """Complete loop windows ``[offset + j T, offset + (j + 1) T)`` inside ``[0, duration]``."""
    out = []
    start = offset
    while start + period <= duration + 1e-9:
        out.append((start, start + period))
        start += period
    return out


def coverage_metrics(
    sample_times: np.ndarray,
    observed: np.ndarray,
    prior: np.ndarray,
    period: float,
    duration: float,
    offset: float = 0.0,
) -> dict:
    """Coverage and variance metrics of one flight.

    Args:
        sample_times: (S,) sample instants, s.
        observed: (S, N) observation history.
        prior: (S, N) prior variances (:func:`run_filter`).
        period: planned loop period T, s.
        duration: flight duration, s.
        offset: loop-window offset (:func:`loop_offset`).

    Returns:
        ``coverage`` (share of POIs observed at least once in each of the last two complete
        loops; with one complete loop, in that loop; 0 with none), ``coverage_per_loop`` (one
        share per complete loop), ``max_variance_last_loop`` (largest prior in the last complete
        loop; the steady-state peak once converged), ``max_variance_second_half`` (largest prior
        over the second half of the flight, the paper's Max Covar), ``max_variance_per_poi_last_
        loop`` and ``loops`` (number of complete loops).
    """
    times = np.asarray(sample_times, dtype=float)
    obs = np.asarray(observed, dtype=bool)
    prior = np.asarray(prior, dtype=float)
    windows = loop_windows(period, duration, offset)
    per_loop_obs = []
    for start, end in windows:
        inside = (times >= start) & (times < end)
        per_loop_obs.append(obs[inside].any(axis=0))
    count = obs.shape[1]
    coverage_per_loop = [float(o.sum()) / count for o in per_loop_obs]
    if len(per_loop_obs) >= 2:
        coverage = float((per_loop_obs[-1] & per_loop_obs[-2]).sum()) / count
    elif per_loop_obs:
        coverage = coverage_per_loop[-1]
    else:
        coverage = 0.0
    if windows:
        start, end = windows[-1]
        inside = (times >= start) & (times < end)
        per_poi = prior[inside].max(axis=0) if np.any(inside) else np.full(count, np.nan)
    else:
        per_poi = np.full(count, np.nan)
    half = times >= 0.5 * duration
    second_half = float(prior[half].max()) if np.any(half) else math.nan
    return {
        "coverage": coverage,
        "coverage_per_loop": coverage_per_loop,
        "max_variance_last_loop": float(np.max(per_poi)) if count else math.nan,
        "max_variance_second_half": second_half,
        "max_variance_per_poi_last_loop": [float(x) for x in per_poi],
        "loops": len(windows),
    }
