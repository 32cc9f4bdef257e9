"""The per-POI Kalman filter of the paper's Sec. 3.3 (Eq. 11-12), vectorised over POIs.

Every POI i is an independent scalar random walk (Eq. 1-2): between two sample instants,
``1 / f_s`` seconds apart, its value changes by a zero-mean Gaussian increment of variance
``q_i = w_i / f_s``. An observation (the vehicle inside the POI's region, Eq. 10) measures the
value with noise variance ``v_i`` (Eq. 8-9). The filter's covariance is therefore diagonal and
each POI keeps a scalar mean and variance.

One sample instant k, per POI (the convention of :mod:`ftop_core.planning.uncertainty` and
:mod:`ftop_core.evaluation.monitoring`)::

    prior_k     = posterior_{k-1} + w / f_s                         (Eq. 11, n samples: + n w / f_s)
    gain_k      = prior_k / (prior_k + v)
    posterior_k = prior_k v / (prior_k + v)   if observed at k, else prior_k          (Eq. 12)
    mean_k      = mean_{k-1} + gain_k (z_k - mean_{k-1})   if a measurement z_k arrived, else
                  mean_{k-1}

The variance follows the observation *pattern* only (where the vehicle was), as the planner
counts it; the mean moves only with a measurement. A POI observed at an instant without a
measurement (a sensor that did not deliver) still gets its variance update, exactly as the
planner's bound assumes; the caller decides when that happens and reports it.

Time is never read here: the caller says how many sample intervals passed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "KalmanState",
    "FilterStep",
    "predict_variance",
    "update_variance",
    "update_mean",
    "kalman_step",
]


@dataclass(frozen=True)
class KalmanState:
    """Mean and variance of every POI after the last processed sample instant, arrays (..., N).

    ``variance`` is the posterior of that instant (the prior of the next one minus ``w / f_s``);
    before any instant it is the initial variance.
    """

    mean: np.ndarray
    variance: np.ndarray


@dataclass(frozen=True)
class FilterStep:
    """Result of one sample instant: the new state and the prior variance (before the update)."""

    state: KalmanState
    prior: np.ndarray


def predict_variance(
    variance: np.ndarray,
    process_noise: np.ndarray,
    sampling_rate: float,
    samples: float | np.ndarray = 1,
) -> np.ndarray:
    """Prior variance ``samples`` sample intervals later (Eq. 11): ``P + samples w / f_s``.

    Args:
        variance: (..., N) variance now.
        process_noise: (..., N) w_i, variance growth per second.
        sampling_rate: f_s, Hz.
        samples: number of sample intervals (>= 0).
    """
    # numpy arrays of any numbers; the true division makes the result float64
    return np.add(variance, np.multiply(samples, process_noise) / float(sampling_rate))


def update_variance(
    prior: np.ndarray, measurement_noise: np.ndarray, observed: np.ndarray
) -> np.ndarray:
    """Posterior variance (Eq. 12): ``P v / (P + v)`` where observed, ``P`` elsewhere."""
    prior = np.asarray(prior)
    v = np.asarray(measurement_noise)
    # the true division is float64; np.where promotes an unobserved integer prior to it
    return np.where(observed, prior * v / (prior + v), prior)


def update_mean(
    mean: np.ndarray,
    prior: np.ndarray,
    measurement_noise: np.ndarray,
    measured: np.ndarray,
    values: np.ndarray,
) -> np.ndarray:
    """Posterior mean: ``m + P / (P + v) (z - m)`` where measured, ``m`` elsewhere.

    ``values`` may hold anything (NaN, say) where ``measured`` is False.
    """
    mean = np.asarray(mean)
    gain = np.divide(prior, np.add(prior, measurement_noise))  # float64: a true division
    with np.errstate(invalid="ignore"):
        moved = mean + gain * (np.asarray(values, dtype=float) - mean)
    return np.where(measured, moved, mean)


def kalman_step(
    state: KalmanState,
    process_noise: np.ndarray,
    measurement_noise: np.ndarray,
    sampling_rate: float,
    observed: np.ndarray,
    measured: np.ndarray | None = None,
    values: np.ndarray | None = None,
    samples: float = 1,
) -> FilterStep:
    """One sample instant for every POI: predict over ``samples`` intervals, then update.

    Args:
        state: mean and variance after the previous processed instant.
        process_noise: (N,) w_i per second.
        measurement_noise: (N,) v_i.
        sampling_rate: f_s, Hz.
        observed: (N,) booleans, POI i's region contains the vehicle at this instant.
        measured: (N,) booleans, a measurement of POI i for this instant arrived (only counts
            where ``observed``); None: none.
        values: (N,) measured values where ``measured``.
        samples: sample intervals since the previous processed instant (1 normally; more when
            instants were skipped without any observation, e.g. after a clock jump; a fraction
            when the sampling rate changed in between).
    """
    prior = predict_variance(state.variance, process_noise, sampling_rate, samples)
    observed = np.asarray(observed, dtype=bool)
    posterior = update_variance(prior, measurement_noise, observed)
    mean = state.mean
    if measured is not None and values is not None:
        mean = update_mean(mean, prior, measurement_noise,
                           observed & np.asarray(measured, dtype=bool), values)
    return FilterStep(KalmanState(np.asarray(mean, dtype=float).copy(), posterior), prior)

