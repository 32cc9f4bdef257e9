"""A synthetic phenomenon: an independent Gaussian random walk per POI, measured with noise.

The model the estimator assumes (Eq. 1-2 and 8-9 of the paper):

    x_i(t_0) ~ N(m_0, P_0,i)                      (initial value; P_0,i = 100 w_i by default)
    x_i(t_k) = x_i(t_{k-1}) + u,   u ~ N(0, w_i / f_s)       per sample interval
    z_i(t_k) = x_i(t_k) + n,       n ~ N(0, v_i)             when POI i is observed at t_k

All randomness comes from a ``numpy.random.Generator`` built from an explicit seed: the same
seed and the same calls give the same field. There is no clock: the caller says how many sample
intervals pass.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["RandomWalkField", "FieldHistory", "simulate_field"]


class RandomWalkField:
    """The true values of N POIs and their noisy measurements (see the module docstring).

    Args:
        ids: POI ids (their order is the order of every array).
        process_noise: (N,) w_i, variance per second (> 0).
        measurement_noise: (N,) v_i (> 0).
        sampling_rate: f_s, Hz.
        seed: seed of the random generator (or a Generator to draw from).
        initial_mean: m_0.
        initial_variance: (N,) P_0,i (>= 0); default 100 w_i.
    """

    def __init__(
        self,
        ids: Sequence[str],
        process_noise: np.ndarray,
        measurement_noise: np.ndarray,
        sampling_rate: float,
        seed: int | np.random.Generator,
        initial_mean: float = 0.0,
        initial_variance: np.ndarray | None = None,
    ) -> None:
        self.rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self.sampling_rate = float(sampling_rate)
        self.initial_mean = float(initial_mean)
        self.ids: tuple[str, ...] = ()
        self.process_noise = np.zeros(0)
        self.measurement_noise = np.zeros(0)
        self.values = np.zeros(0)
        self.set_pois(ids, process_noise, measurement_noise, initial_variance)

    def set_pois(
        self,
        ids: Sequence[str],
        process_noise: np.ndarray,
        measurement_noise: np.ndarray,
        initial_variance: np.ndarray | None = None,
    ) -> None:
        """Change the POI set: surviving ids keep their value, new ones draw an initial value."""
        w = np.asarray(process_noise, dtype=float).reshape(-1)
        v = np.asarray(measurement_noise, dtype=float).reshape(-1)
        ids = tuple(ids)
        if not (len(ids) == w.size == v.size):
            raise ValueError("ids, process_noise and measurement_noise must have one entry per POI")
        if not (np.all(np.isfinite(w)) and np.all(w > 0) and np.all(np.isfinite(v))
                and np.all(v > 0)):
            raise ValueError("process and measurement noise must be finite and > 0")
        p0 = 100.0 * w if initial_variance is None else np.broadcast_to(
            np.asarray(initial_variance, dtype=float), w.shape)
        old = dict(zip(self.ids, self.values, strict=True))
        fresh = self.initial_mean + np.sqrt(p0) * self.rng.standard_normal(w.size)
        self.values = np.array([old.get(poi, fresh[i]) for i, poi in enumerate(ids)], dtype=float)
        self.ids, self.process_noise, self.measurement_noise = ids, w, v

    def advance(self, samples: int = 1) -> np.ndarray:
        """Let ``samples`` sample intervals pass; returns the new true values (a copy)."""
        if samples < 0:
            raise ValueError(f"samples must be >= 0, got {samples}")
        if samples:
            sigma = np.sqrt(samples * self.process_noise / self.sampling_rate)
            self.values = self.values + sigma * self.rng.standard_normal(self.values.size)
        return self.values.copy()

    def measure(self, observed: np.ndarray) -> np.ndarray:
        """Noisy measurements of the observed POIs now: (N,) values, NaN where not observed.

        One normal draw per POI whatever ``observed`` is, so that the stream of random numbers
        does not depend on where the vehicle flew.
        """
        noise = np.sqrt(self.measurement_noise) * self.rng.standard_normal(self.values.size)
        return np.where(np.asarray(observed, dtype=bool), self.values + noise, np.nan)


@dataclass(frozen=True)
class FieldHistory:
    """Truth and measurements at S sample instants, arrays (S, N) (NaN: not measured)."""

    truth: np.ndarray
    measurements: np.ndarray


def simulate_field(
    observed: np.ndarray,
    process_noise: np.ndarray,
    measurement_noise: np.ndarray,
    sampling_rate: float,
    seed: int | np.random.Generator,
    initial_mean: float = 0.0,
    initial_variance: np.ndarray | None = None,
) -> FieldHistory:
    """A whole history: the value at instants 0..S-1 and measurements where ``observed`` (S, N).

    The value at instant 0 is one sample interval after the initial draw (the estimator's
    initial variance is the variance before its first instant).
    """
    observed = np.asarray(observed, dtype=bool)
    count = observed.shape[1]
    field = RandomWalkField([str(i) for i in range(count)], process_noise, measurement_noise,
                            sampling_rate, seed, initial_mean, initial_variance)
    truth = np.empty(observed.shape)
    measurements = np.empty(observed.shape)
    for k in range(observed.shape[0]):
        truth[k] = field.advance(1)
        measurements[k] = field.measure(observed[k])
    return FieldHistory(truth, measurements)
