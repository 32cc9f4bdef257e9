"""Greedy Knockdown Algorithm (paper Sec. 4.3, Alg. 1, Prop. 2) and an exact optimum.

Loop model. The loop is made of a fixed part (the travel between regions, ``travel_time``
seconds) and one dwell per region. Region i is flown for ``max(min_dwell_i, d_i / f_s)``
seconds, where ``min_dwell_i`` is the shortest dwell the trajectory optimiser found feasible
(0 on the first GKA run) and ``d_i`` the observations asked for. The loop is stretched to a
whole number of samples, ``K = ceil(f_s (travel_time + sum_i max(min_dwell_i, d_i / f_s)))``, so
that the bound of :func:`.uncertainty.steady_state_peak` is exact. A dwell window of
``L`` seconds contains at least ``floor(L f_s)`` samples at every sampling phase, so the
observations a region gets for free are ``d0_i = max(1, floor(min_dwell_i f_s))``.

Greedy step (Alg. 1): add one observation to the POI with the largest peak variance; keep the
iteration with the smallest maximum.

Stopping. ``stopping="certified"`` (default) stops as soon as no observation vector
``d' >= d`` (componentwise, i.e. no state the greedy can still reach) has a maximum below the
best one seen; :func:`improvement_exists` decides that exactly (see its docstring), so stopping
never loses anything the greedy could still find. ``stopping="prop2"`` is the paper's rule
(Eq. 23): stop when two or more POIs are saturated, ``lambda_i(d_i, a) - lambda_i(d_i + 1,
a + 1) < w_i / f_s``. Both run under a safety cap on the number of iterations, reported in the
result when hit.

:func:`optimal_observations` goes further than the paper: the exact minimiser of the maximum
peak over all ``d >= d0``, by bisection on the target with :func:`improvement_exists`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .uncertainty import Moebius, observation_block, stationary_posterior, steady_state_peak

__all__ = [
    "GkaInput",
    "GkaResult",
    "greedy_knockdown",
    "optimal_observations",
    "improvement_exists",
    "loop_samples_for",
    "free_observations",
    "peak_variances",
]

_SAMPLE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class GkaInput:
    """Data of one GKA run.

    Attributes:
        process_noise: (N,) w_i, variance per second (> 0).
        measurement_noise: (N,) v_i, variance (> 0).
        sampling_rate: f_s, Hz (> 0).
        travel_time: fixed part of the loop (travel between regions), s (>= 0).
        min_dwell: (N,) shortest feasible dwell of each region, s (>= 0); zeros if unknown.
    """

    process_noise: np.ndarray
    measurement_noise: np.ndarray
    sampling_rate: float
    travel_time: float
    min_dwell: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        w = np.asarray(self.process_noise, dtype=float).reshape(-1)
        count = w.size
        v = np.broadcast_to(np.asarray(self.measurement_noise, dtype=float), (count,)).copy()
        dwell = np.asarray(self.min_dwell, dtype=float).reshape(-1)
        if dwell.size == 0:
            dwell = np.zeros(count)
        if count < 1:
            raise ValueError("GKA needs at least one POI")
        if dwell.size != count:
            raise ValueError(f"min_dwell has {dwell.size} entries for {count} POIs")
        if not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise ValueError("process noise w must be finite and > 0 for every POI")
        if not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise ValueError("measurement noise v must be finite and > 0 for every POI")
        if not np.all(np.isfinite(dwell)) or np.any(dwell < 0):
            raise ValueError("min_dwell must be finite and >= 0 s for every POI")
        rate = float(self.sampling_rate)
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"sampling rate must be finite and > 0 Hz, got {self.sampling_rate}")
        travel = float(self.travel_time)
        if not (math.isfinite(travel) and travel >= 0):
            raise ValueError(f"travel time must be finite and >= 0 s, got {self.travel_time}")
        object.__setattr__(self, "process_noise", w)
        object.__setattr__(self, "measurement_noise", v)
        object.__setattr__(self, "min_dwell", dwell)
        object.__setattr__(self, "sampling_rate", rate)
        object.__setattr__(self, "travel_time", travel)


@dataclass(frozen=True)
class GkaResult:
    """Outcome of :func:`greedy_knockdown` or :func:`optimal_observations`.

    Attributes:
        observations: (N,) d_i, guaranteed consecutive observations per loop.
        loop_samples: K, samples per loop.
        loop_time: K / f_s, s.
        peak_variance: (N,) exact steady-state peak of each POI.
        max_variance: the bound, max of ``peak_variance`` (Prop. 1).
        history_max: maximum peak at each iteration a = 0, 1, ... (Alg. 1 line 12).
        history_increment: POI index that got an observation at each iteration.
        iterations: number of greedy steps taken.
        stopped_by: "certified", "prop2", "cap" or "exact".
        cap_hit: True when the safety cap stopped the run (the result may not be optimal).
    """

    observations: np.ndarray
    loop_samples: int
    loop_time: float
    peak_variance: np.ndarray
    max_variance: float
    history_max: np.ndarray
    history_increment: np.ndarray
    iterations: int
    stopped_by: str
    cap_hit: bool


def free_observations(data: GkaInput) -> np.ndarray:
    """d0_i = max(1, floor(min_dwell_i f_s)): observations that the dwell gives anyway."""
    return np.maximum(
        1, np.floor(data.min_dwell * data.sampling_rate + _SAMPLE_TOLERANCE).astype(np.int64)
    )


def _loop_cost(data: GkaInput, observations: np.ndarray) -> np.ndarray:
    """Loop length in samples before rounding up, f_s (travel + sum of dwells)."""
    dwell_samples = np.maximum(data.min_dwell * data.sampling_rate, observations)
    return data.travel_time * data.sampling_rate + dwell_samples.sum(axis=-1)


def _ceil_samples(samples: np.ndarray | float) -> np.ndarray:
    samples = np.asarray(samples, dtype=float)
    return np.ceil(samples - _SAMPLE_TOLERANCE * np.maximum(1.0, samples)).astype(np.int64)


def loop_samples_for(data: GkaInput, observations: np.ndarray) -> int:
    """K for an observation vector: the loop stretched to a whole number of samples."""
    return int(_ceil_samples(_loop_cost(data, np.asarray(observations))))


def peak_variances(data: GkaInput, observations: np.ndarray) -> tuple[int, np.ndarray]:
    """(K, exact peak variance of each POI) for an observation vector."""
    d = np.asarray(observations, dtype=np.int64)
    k = loop_samples_for(data, d)
    return k, steady_state_peak(data.process_noise, data.measurement_noise, data.sampling_rate,
                                k, d)


def _prop2_saturated(
    data: GkaInput, d: np.ndarray, k: int, peaks: np.ndarray, cost: float
) -> np.ndarray:
    """Eq. 23: POIs for which one more observation reduces their peak by less than w_i / f_s."""
    dwell = data.min_dwell * data.sampling_rate
    extra = np.maximum(dwell, d + 1) - np.maximum(dwell, d)
    k_next = _ceil_samples(cost + extra)
    block = observation_block(
        data.process_noise, data.measurement_noise, data.sampling_rate, d + 1
    )
    gap = (k_next - d) * data.process_noise / data.sampling_rate
    next_peaks = block.then_predict(gap).fixed_point()
    return peaks - next_peaks < data.process_noise / data.sampling_rate


def improvement_exists(
    data: GkaInput, lower: np.ndarray, target: float, chunk: int = 64
) -> np.ndarray | None:
    """An observation vector ``d >= lower`` whose maximum peak is below ``target``, or None.

    Exact (no heuristics). For a loop of K' samples the peak of POI j is increasing in K' and
    decreasing in d_j, and it is above ``p_inf_j + (K' - d_j + 1) w_j / f_s`` (``p_inf`` the
    posterior of an always-observed POI). So POI j can only be below ``target`` with a gap
    ``K' - d_j <= m_j``, and a loop of K' samples costs at least
    ``h(K') = travel f_s + sum_j max(base_j, K' - m_j)`` (``base_j`` its dwell or ``lower_j``).
    ``h(K') - K'`` is convex and piecewise linear, so the loops that can fit form one interval,
    found exactly. For each K' of that interval, the smallest d_j with peak below ``target`` is
    found by bisection (only for POIs whose ``base_j`` is not already enough), and the loop it
    needs is compared with K'. If it fits, the vector is returned (its own loop is no longer,
    so its peaks are no higher); if it fits for no K', no vector can.
    """
    w, v, rate = data.process_noise, data.measurement_noise, data.sampling_rate
    q = w / rate
    lower = np.asarray(lower, dtype=np.int64)
    p_inf = stationary_posterior(w, v, rate)
    slack = (target - p_inf) / q - 1.0  # largest gap m with p_inf + (m + 1) q < target
    if np.any(slack <= 0):
        return None
    max_gap = np.where(slack > 1e15, 10**15, np.ceil(np.minimum(slack, 1e15)) - 1).astype(
        np.int64
    )
    travel = data.travel_time * rate
    dwell = data.min_dwell * rate
    base = np.maximum(dwell, lower)
    k_low = loop_samples_for(data, lower)

    def excess(k: int) -> float:  # h(K') - K'
        return travel + float(np.maximum(base, k - max_gap).sum()) - k

    bend = np.sort(base + max_gap)  # h has slope -1 before bend[0], 0 up to bend[1], then > 0
    flat_start = max(k_low, math.floor(bend[0]))
    flat_end = max(flat_start, math.ceil(bend[1]) if bend.size > 1 else flat_start)
    if min(excess(k_low), excess(flat_start), excess(flat_end)) > 1e-9:
        return None
    # first fitting K' (h - K' nonincreasing up to flat_end)
    lo, hi = k_low, flat_end
    if excess(lo) > 1e-9:
        while hi - lo > 1:
            mid = (lo + hi) // 2
            lo, hi = (lo, mid) if excess(mid) <= 1e-9 else (mid, hi)
        first = hi
    else:
        first = lo
    # last fitting K' (h - K' nondecreasing after flat_end, slope >= 1)
    lo = flat_end if excess(flat_end) <= 1e-9 else first
    hi = lo + 1
    while excess(hi) <= 1e-9:
        hi = lo + 2 * (hi - lo)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if excess(mid) <= 1e-9 else (lo, mid)
    last = lo

    def below(d: np.ndarray, k: np.ndarray, j: np.ndarray) -> np.ndarray:
        d = np.minimum(np.maximum(d, 1), k)
        block = observation_block(w[j], v[j], rate, d)
        return block.then_predict((k - d + 1) * q[j]).fixed_point() < target

    all_j = np.arange(w.size)
    for start in range(first, last + 1, chunk):
        k = np.arange(start, min(last, start + chunk - 1) + 1, dtype=np.int64)[:, None]
        need = np.minimum(np.maximum(lower[None, :], 1), k)
        enough = below(need, k, all_j[None, :])
        rows, cols = np.nonzero(~enough)
        best = need.copy()
        if rows.size:
            k_a = k[rows, 0]
            low = np.maximum(need[rows, cols], k_a - max_gap[cols])
            high = k_a.copy()
            ok_high = below(high, k_a, cols)
            ok_low = below(low, k_a, cols)
            while True:
                open_ = (high - low > 1) & ~ok_low
                if not np.any(open_):
                    break
                middle = (low + high) // 2
                ok = below(middle, k_a, cols)
                high = np.where(open_ & ok, middle, high)
                low = np.where(open_ & ~ok, middle, low)
            found = np.where(ok_low, low, high)
            # a POI that cannot get below target even when always observed: row impossible
            found = np.where(ok_high | ok_low, found, np.iinfo(np.int64).max // 4)
            best[rows, cols] = found
        cost = travel + np.maximum(dwell[None, :], best).sum(axis=1)
        fits = cost <= k[:, 0] * (1.0 + _SAMPLE_TOLERANCE)
        if np.any(fits):
            return best[int(np.argmax(fits))].copy()
    return None


def greedy_knockdown(
    data: GkaInput,
    initial: np.ndarray | None = None,
    stopping: str = "certified",
    max_iterations: int | None = None,
) -> GkaResult:
    """Greedy Knockdown Algorithm (Alg. 1) with a sound stopping rule.

    Args:
        data: noise parameters, sampling rate, travel time and minimum dwells.
        initial: d_0 (defaults to :func:`free_observations`); entries below the free count
            are raised to it.
        stopping: "certified" (exact: stop when nothing reachable can beat the best) or
            "prop2" (the paper's Eq. 23 rule) or "none" (run to the cap; for tests).
        max_iterations: safety cap; default ``50 N + 1000``. Hitting it sets ``cap_hit``.
    """
    if stopping not in ("certified", "prop2", "none"):
        raise ValueError(f"stopping must be 'certified', 'prop2' or 'none', got {stopping!r}")
    w, v, rate = data.process_noise, data.measurement_noise, data.sampling_rate
    q = w / rate
    count = w.size
    cap = 50 * count + 1000 if max_iterations is None else int(max_iterations)
    d = free_observations(data)
    if initial is not None:
        d = np.maximum(d, np.asarray(initial, dtype=np.int64))
    start = observation_block(w, v, rate, d)
    # per-POI block maps, updated in place for the POI that gets an observation
    block = Moebius(*(np.array(x, dtype=float) for x in (start.a, start.b, start.c, start.e)))
    dwell = data.min_dwell * rate
    history_max: list[float] = []
    history_increment: list[int] = []
    best_max, best_d, best_k, best_peaks = math.inf, d.copy(), 0, np.zeros(count)
    check_after = 1  # certificate checks back off exponentially once past the best
    since_best = 0
    stopped_by, cap_hit = "cap", False
    iteration = 0
    while True:
        cost = float(data.travel_time * rate + np.maximum(dwell, d).sum())
        k = int(_ceil_samples(cost))
        gap = (k - d + 1) * q
        peaks = block.then_predict(gap).fixed_point()
        current = float(peaks.max())
        history_max.append(current)
        if current < best_max:
            best_max, best_d, best_k, best_peaks = current, d.copy(), k, peaks
            since_best, check_after = 0, 1
        else:
            since_best += 1
        if stopping == "prop2":
            if np.count_nonzero(_prop2_saturated(data, d, k, peaks, cost)) >= 2:
                stopped_by = "prop2"
                break
        elif stopping == "certified" and since_best >= check_after:
            if improvement_exists(data, d, best_max * (1.0 - 1e-12)) is None:
                stopped_by = "certified"
                break
            check_after *= 2
        if iteration >= cap:
            cap_hit = True
            break
        target = int(np.argmax(peaks))
        d[target] += 1
        history_increment.append(target)
        new = observation_block(w[target], v[target], rate, d[target])
        for name in ("a", "b", "c", "e"):
            getattr(block, name)[target] = getattr(new, name)
        iteration += 1
    return GkaResult(
        observations=best_d,
        loop_samples=best_k,
        loop_time=best_k / rate,
        peak_variance=best_peaks,
        max_variance=best_max,
        history_max=np.array(history_max),
        history_increment=np.array(history_increment, dtype=np.int64),
        iterations=iteration,
        stopped_by=stopped_by,
        cap_hit=cap_hit,
    )


def optimal_observations(
    data: GkaInput, relative_tolerance: float = 1e-12, start: GkaResult | None = None
) -> GkaResult:
    """Exact minimiser of the maximum peak over all observation vectors d >= d0.

    Bisection on the target value with :func:`improvement_exists`, starting from the greedy
    result (an upper bound). The returned vector's maximum is within ``relative_tolerance`` of
    the true minimum. ``history_*`` are those of the greedy start.
    """
    greedy = start if start is not None else greedy_knockdown(data)
    best_d, best_max = greedy.observations, greedy.max_variance
    lower = free_observations(data)
    # no vector has a peak below p_inf + w/f_s for every POI
    low = float(
        np.max(stationary_posterior(data.process_noise, data.measurement_noise,
                                    data.sampling_rate) + data.process_noise / data.sampling_rate)
    )
    high = best_max
    while high - low > relative_tolerance * high:
        middle = 0.5 * (low + high)
        found = improvement_exists(data, lower, middle)
        if found is None:
            low = middle
        else:
            k, peaks = peak_variances(data, found)
            best_d, best_max = found, float(peaks.max())
            high = best_max
    k, peaks = peak_variances(data, best_d)
    return GkaResult(
        observations=np.asarray(best_d, dtype=np.int64),
        loop_samples=k,
        loop_time=k / data.sampling_rate,
        peak_variance=peaks,
        max_variance=float(peaks.max()),
        history_max=greedy.history_max,
        history_increment=greedy.history_increment,
        iterations=greedy.iterations,
        stopped_by="exact",
        cap_hit=greedy.cap_hit,
    )
