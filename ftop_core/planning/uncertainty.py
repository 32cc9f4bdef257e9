"""Exact steady-state uncertainty of periodically observed POIs (paper Sec. 4.1, Eq. 15-18).

Each POI is an independent scalar random walk (Eq. 1-2): between two samples, 1/f_s seconds
apart, its variance grows by ``w / f_s``; an observation with noise variance ``v`` (Eq. 8-9)
maps a prior variance ``P`` to the posterior ``P v / (P + v)`` (Eq. 12). Both maps are
linear-fractional (Moebius) maps of ``P``, represented here by 2x2 matrices ``[[a, b], [c, e]]``
meaning ``P -> (a P + b) / (c P + e)``; composing maps multiplies matrices and the overall scale
of a matrix does not matter.

A loop of ``K`` samples (period ``T = K / f_s``) with ``d`` consecutive observations and
``K - d`` samples without one is the map ``loop = gap o block``, where ``block`` is
``d`` updates with ``d - 1`` one-sample predictions in between and ``gap`` is the prediction
over the ``K - d + 1`` sample intervals from the last observation of one loop to the first of the
next. The steady state is the positive fixed point of ``loop``: a quadratic in ``P``. It is the
variance just before the first observation of a loop, the peak over the loop (in continuous time
too: Eq. 11 only grows between samples).

Why the paper's Eq. 16-17 under-counts one sample: Eq. 17 predicts ``W / f_s`` after each of
the first ``d - 1`` observations and ``W T_hat`` after the last one, with
``T_hat = ceil(T f_s - d) / f_s`` (Eq. 16). The process noise added over one loop is then
``W ((d - 1) + (K - d)) / f_s = W (K - 1) / f_s``, while a loop of period ``T`` adds ``W T =
W K / f_s``. The gap after the last observation spans ``K - d + 1`` sample intervals (from the
last observed sample to the first observed sample of the next loop), not ``K - d``; the paper's
value is the exact peak of a loop of ``T - 1 / f_s``, hence slightly optimistic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Moebius",
    "NonIntegerLoopError",
    "loop_samples",
    "observation_block",
    "predict_update_power",
    "steady_state_peak",
    "stationary_posterior",
    "periodic_pattern_peak",
]

# Relative tolerance used to decide that T * f_s is a whole number.
LOOP_INTEGER_TOLERANCE = 1e-9


class NonIntegerLoopError(ValueError):
    """The loop period is not a whole multiple of the sampling period 1/f_s."""


def loop_samples(loop_time: float, sampling_rate: float, rounding: str = "exact") -> int:
    """Number of samples ``K = T f_s`` in one loop of ``loop_time`` seconds.

    The exact bound needs a loop that is a whole number of sampling periods: then every loop
    samples at the same places (the planner makes it so by stretching a dwell). This function
    never miscounts silently:

    - ``rounding="exact"`` (default): ``T f_s`` must be an integer up to a relative tolerance of
      1e-9, otherwise :class:`NonIntegerLoopError` is raised.
    - ``rounding="up"``: ``K = ceil(T f_s)`` (again with the 1e-9 tolerance, so 100.0000000001
      stays 100). This is the loop the planner would fly after stretching it to the next
      multiple of ``1/f_s``, as Eq. 16 does with its ceiling.

    Args:
        loop_time: loop period T in seconds, > 0.
        sampling_rate: sampling rate f_s in Hz, > 0.
        rounding: ``"exact"`` or ``"up"``.
    """
    if rounding not in ("exact", "up"):
        raise ValueError(f"rounding must be 'exact' or 'up', got {rounding!r}")
    if not (math.isfinite(loop_time) and loop_time > 0):
        raise ValueError(f"loop time must be a finite number > 0 s, got {loop_time!r}")
    if not (math.isfinite(sampling_rate) and sampling_rate > 0):
        raise ValueError(f"sampling rate must be a finite number > 0 Hz, got {sampling_rate!r}")
    samples = loop_time * sampling_rate
    nearest = round(samples)
    if abs(samples - nearest) <= LOOP_INTEGER_TOLERANCE * max(1.0, samples):
        count = int(nearest)
    elif rounding == "up":
        count = math.ceil(samples)
    else:
        raise NonIntegerLoopError(
            f"loop time {loop_time!r} s is not a multiple of the sampling period "
            f"1/{sampling_rate!r} s ({samples:.9g} samples); round it up explicitly "
            f"(the planner stretches the loop to {math.ceil(samples)} samples)"
        )
    if count < 1:
        raise ValueError(f"a loop needs at least one sample, got {samples!r}")
    return count


def _as_float_array(name: str, value: np.ndarray | float) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(array)) or np.any(array <= 0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return array


def _as_count_array(name: str, value: np.ndarray | int, minimum: int) -> np.ndarray:
    array = np.asarray(value)
    if array.dtype.kind == "f":
        if not np.all(np.isfinite(array)) or np.any(array != np.round(array)):
            raise ValueError(f"{name} must be whole numbers, got {value!r}")
        array = array.astype(np.int64)
    elif array.dtype.kind not in "iu":
        raise ValueError(f"{name} must be whole numbers, got {value!r}")
    if np.any(array < minimum):
        raise ValueError(f"{name} must be >= {minimum}, got {value!r}")
    return array.astype(np.int64)


@dataclass(frozen=True)
class Moebius:
    """Arrays ``a, b, c, e`` of the maps ``P -> (a P + b) / (c P + e)``, one per POI."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    e: np.ndarray

    def then_predict(self, noise: np.ndarray) -> Moebius:
        """This map followed by the prediction ``P -> P + noise``."""
        return Moebius(self.a + noise * self.c, self.b + noise * self.e, self.c, self.e)

    def __call__(self, prior: np.ndarray) -> np.ndarray:
        """Apply the map to prior variances."""
        return (self.a * prior + self.b) / (self.c * prior + self.e)

    def fixed_point(self) -> np.ndarray:
        """Positive root of ``c P^2 + (e - a) P - b = 0`` (all coefficients >= 0 here).

        Uses the cancellation-free form of the quadratic formula on either sign of ``a - e``.
        """
        half_diff = 0.5 * (self.a - self.e)
        root = np.sqrt(half_diff * half_diff + self.b * self.c)
        with np.errstate(divide="ignore", invalid="ignore"):
            positive = (half_diff + root) / self.c
            negative = self.b / (root - half_diff)
        return np.where(half_diff >= 0, positive, negative)


def observation_block(
    process_noise: np.ndarray | float,
    measurement_noise: np.ndarray | float,
    sampling_rate: float,
    observations: np.ndarray | int,
) -> Moebius:
    """Map from the prior at the first of ``d`` consecutive observations to the last posterior.

    ``block = U (Q U)^(d-1)`` with ``U`` the update (Eq. 12) and ``Q`` the one-sample prediction
    by ``w / f_s`` (Eq. 2). ``(Q U)^n`` is evaluated in closed form from the eigenvalues of
    ``Q U = [[v + q, q v], [1, v]]`` (``lambda_+ lambda_- = v^2``), scaled by ``lambda_+^-n`` so
    that nothing overflows for large ``d``; vectorised over POIs.
    """
    d = _as_count_array("observations d", observations, 1)
    s = predict_update_power(process_noise, measurement_noise, sampling_rate, d - 1)
    v = np.broadcast_to(_as_float_array("measurement noise v", measurement_noise), s.a.shape)
    # U = [[v, 0], [1, v]] applied after (QU)^n:  U @ S
    return Moebius(v * s.a, v * s.b, s.a + v * s.c, s.b + v * s.e)


def predict_update_power(
    process_noise: np.ndarray | float,
    measurement_noise: np.ndarray | float,
    sampling_rate: float,
    count: np.ndarray | int,
) -> Moebius:
    """``(Q U)^n``: ``n`` times an update followed by a one-sample prediction (scaled).

    Maps the prior at one observation to the prior ``n`` observations later, when every sample
    in between is observed. Closed form from the eigenvalues of ``Q U = [[v + q, q v], [1, v]]``
    (``lambda_+ lambda_- = v^2``), scaled by ``lambda_+^-n`` so that nothing overflows for
    large ``n``; ``n = 0`` is the identity. Vectorised over POIs.
    """
    w = _as_float_array("process noise w", process_noise)
    v = _as_float_array("measurement noise v", measurement_noise)
    n_int = _as_count_array("observation count n", count, 0)
    q = w / float(sampling_rate)
    w, v, n_int, q = np.broadcast_arrays(w, v, n_int, q)
    n = n_int.astype(float)
    spread = np.sqrt(q * q + 4.0 * q * v)  # lambda_+ - lambda_-
    lam_plus = v + 0.5 * (q + spread)
    one_minus_ratio = spread / lam_plus  # 1 - lambda_-/lambda_+, in (0, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        # rho = lambda_-/lambda_+ underflows to 0 when q >> v: log rho = -inf is handled below
        log_ratio = np.log1p(-np.minimum(one_minus_ratio, 1.0))

        def geometric(count: np.ndarray) -> np.ndarray:
            """sum_{k < count} rho^k, without cancellation (0 for count = 0)."""
            safe = np.where(count > 0, count, 1.0)
            return np.where(count > 0, -np.expm1(safe * log_ratio) / one_minus_ratio, 0.0)

        ratio = 1.0 - one_minus_ratio
        sum_n = geometric(n)
        # rho * sum_{k < n-1} rho^k, which is -1 for n = 0
        identity = np.where(n > 0, ratio * geometric(n - 1.0), -1.0)
    # (QU)^n / lambda_+^n = sum_n * (QU)/lambda_+ - rho * sum_{n-1} * I
    scale = sum_n / lam_plus
    s_a = scale * (v + q) - identity
    s_b = scale * (q * v)
    s_c = scale * 1.0
    s_e = scale * v - identity
    return Moebius(s_a, s_b, s_c, s_e)


def steady_state_peak(
    process_noise: np.ndarray | float,
    measurement_noise: np.ndarray | float,
    sampling_rate: float,
    loop_samples: np.ndarray | int,
    observations: np.ndarray | int,
) -> np.ndarray:
    """Exact steady-state peak variance of each POI (corrected Eq. 17, Prop. 1).

    The peak is the prior variance just before the first of the ``d`` consecutive observations
    of a loop of ``K`` samples, at the periodic steady state (the limit from any initial
    covariance, Zhao et al.). Vectorised: all arguments broadcast against each other.

    Args:
        process_noise: w_i, variance growth rate per second (> 0).
        measurement_noise: v_i, measurement noise variance (> 0).
        sampling_rate: f_s in Hz (> 0).
        loop_samples: K = T f_s, whole number of samples per loop (>= d); see
            :func:`loop_samples` to obtain it from a loop time.
        observations: d_i, consecutive observations per loop (1 <= d_i <= K).

    Returns:
        Array of peak variances (same units as v), broadcast shape of the inputs.
    """
    if not (math.isfinite(sampling_rate) and sampling_rate > 0):
        raise ValueError(f"sampling rate must be finite and > 0 Hz, got {sampling_rate!r}")
    k = _as_count_array("loop samples K", loop_samples, 1)
    d = _as_count_array("observations d", observations, 1)
    if np.any(d > k):
        raise ValueError(f"observations d must not exceed loop samples K (d={d!r}, K={k!r})")
    w = _as_float_array("process noise w", process_noise)
    block = observation_block(w, measurement_noise, sampling_rate, d)
    gap = (k - d + 1) * (w / sampling_rate)
    return block.then_predict(gap).fixed_point()


def stationary_posterior(
    process_noise: np.ndarray | float,
    measurement_noise: np.ndarray | float,
    sampling_rate: float,
) -> np.ndarray:
    """Posterior variance of a POI observed at every sample, forever (the d -> inf limit).

    Prior ``pi`` solves ``pi = pi v / (pi + v) + q`` with ``q = w / f_s``; the posterior is
    ``pi - q``. Any finite block of observations ends above this value.
    """
    q = _as_float_array("process noise w", process_noise) / float(sampling_rate)
    v = _as_float_array("measurement noise v", measurement_noise)
    prior = 0.5 * (q + np.sqrt(q * q + 4.0 * q * v))
    return prior - q


def periodic_pattern_peak(
    observed: np.ndarray,
    process_noise: np.ndarray | float,
    measurement_noise: np.ndarray | float,
    sampling_rate: float,
) -> np.ndarray:
    """Exact steady-state peak for arbitrary periodic observation patterns.

    Args:
        observed: boolean array (N, K): ``observed[i, k]`` is True when POI i is observed at
            sample k of the loop (the pattern repeats every K samples).
        process_noise: (N,) or scalar w_i, variance per second (> 0).
        measurement_noise: (N,) or scalar v_i, variance (> 0).
        sampling_rate: f_s in Hz (> 0).

    Returns:
        (N,) maximum over the loop of the steady-state prior variance (the continuous-time
        peak); ``inf`` for a POI that is never observed (its variance grows without bound).
    """
    pattern = np.atleast_2d(np.asarray(observed, dtype=bool))
    count, samples = pattern.shape
    w = np.broadcast_to(_as_float_array("process noise w", process_noise), (count,))
    v = np.broadcast_to(_as_float_array("measurement noise v", measurement_noise), (count,))
    q = w / float(sampling_rate)
    peak = np.full(count, np.inf)
    seen = pattern.any(axis=1)
    if not np.any(seen):
        return peak
    # Rotate each pattern so that it starts with an observation: the prior there is a fixed
    # point of the loop map; start from sample index of the first observation.
    first = np.argmax(pattern, axis=1)
    index = (first[:, None] + np.arange(samples)[None, :]) % samples
    rotated = np.take_along_axis(pattern, index, axis=1)[seen]
    qs, vs = q[seen], v[seen]
    ones, zeros = np.ones_like(qs), np.zeros_like(qs)
    a, b, c, e = ones.copy(), zeros.copy(), zeros.copy(), ones.copy()
    for k in range(samples):
        obs = rotated[:, k]
        # update where observed: [[v, 0], [1, v]] @ M
        a, b, c, e = (
            np.where(obs, vs * a, a),
            np.where(obs, vs * b, b),
            np.where(obs, a + vs * c, c),
            np.where(obs, b + vs * e, e),
        )
        # predict by one sample: [[1, q], [0, 1]] @ M
        a, b = a + qs * c, b + qs * e
        norm = np.maximum(np.abs(a) + np.abs(b), np.abs(c) + np.abs(e))
        a, b, c, e = a / norm, b / norm, c / norm, e / norm
    prior = Moebius(a, b, c, e).fixed_point()
    best = prior.copy()
    current = prior
    for k in range(samples - 1):
        obs = rotated[:, k]
        current = np.where(obs, current * vs / (current + vs), current) + qs
        best = np.maximum(best, current)
    peak[seen] = best
    return peak
