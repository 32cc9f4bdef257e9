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
from collections.abc import Callable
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
#: "no limit" for :attr:`GkaInput.max_observations` (keeps every count sum within int64)
UNLIMITED = 2**50


@dataclass(frozen=True)
class GkaInput:
    """Data of one GKA run.

    Attributes:
        process_noise: (N,) w_i, variance per second (> 0).
        measurement_noise: (N,) v_i, variance (> 0).
        sampling_rate: f_s, Hz (> 0).
        travel_time: fixed part of the loop (travel between regions), s (>= 0).
        min_dwell: (N,) shortest feasible dwell of each region, s (>= 0); zeros if unknown.
        max_observations: (N,) most observations a region can take per loop (its longest
            feasible dwell times f_s); empty (the default) means no limit.
    """

    process_noise: np.ndarray
    measurement_noise: np.ndarray
    sampling_rate: float
    travel_time: float
    min_dwell: np.ndarray = field(default_factory=lambda: np.zeros(0))
    max_observations: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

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
        if (travel + float(dwell.sum())) * rate > 2.0**52:  # sample counts stay exact integers
            raise ValueError(f"a loop of {travel:g} s at {rate:g} Hz has too many samples")
        most = np.asarray(self.max_observations).reshape(-1)
        if most.size == 0:
            most = np.full(count, UNLIMITED, dtype=np.int64)
        if most.size != count:
            raise ValueError(f"max_observations has {most.size} entries for {count} POIs")
        most = np.minimum(np.asarray(most, dtype=float), float(UNLIMITED))
        if not np.all(np.isfinite(most)) or np.any(most < 1):
            raise ValueError("max_observations must be >= 1 for every POI")
        most = most.astype(np.int64)
        if np.any(most < np.maximum(1, np.floor(dwell * rate + _SAMPLE_TOLERANCE))):
            raise ValueError("max_observations must not be below the observations of min_dwell")
        object.__setattr__(self, "max_observations", most)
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


_IMPOSSIBLE = np.iinfo(np.int64).max // 4  # "no d_j reaches the target at this loop"
_SCAN = 64  # loops evaluated one by one when an interval is this short


class _Needs:
    """Smallest observations per POI that keep its peak below ``target``, per loop length K'.

    ``need(K')_j = min {d : lower_j <= d <= min(K', d_max_j), peak_j(K', d) < target}``
    (``_IMPOSSIBLE`` if none). The peak of POI j is increasing in K' and decreasing in d_j, so
    ``need`` is nondecreasing in K'; with the gap ``K' - d`` fixed, one more observation only
    lowers the peak, so ``K' - need(K')`` (the gap POI j tolerates) is nondecreasing too.
    """

    def __init__(self, data: GkaInput, lower: np.ndarray, target: float,
                 max_gap: np.ndarray) -> None:
        self.w, self.v, self.rate = data.process_noise, data.measurement_noise, data.sampling_rate
        self.q = self.w / self.rate
        self.lower = np.maximum(lower, 1)
        self.upper = data.max_observations
        self.target = target
        self.max_gap = max_gap
        self.travel = data.travel_time * self.rate
        self.dwell = data.min_dwell * self.rate

    def _below(self, d: np.ndarray, k: np.ndarray, j: np.ndarray) -> np.ndarray:
        d = np.minimum(np.maximum(d, 1), k)
        block = observation_block(self.w[j], self.v[j], self.rate, d)
        return block.then_predict((k - d + 1) * self.q[j]).fixed_point() < self.target

    def __call__(self, loops: np.ndarray) -> np.ndarray:
        """(len(loops), N) smallest observation vectors (``_IMPOSSIBLE`` where none)."""
        k = np.asarray(loops, dtype=np.int64)[:, None]
        top = np.minimum(k, self.upper[None, :])
        need = np.minimum(np.broadcast_to(self.lower[None, :], top.shape), top)
        all_j = np.arange(self.w.size)[None, :]
        enough = self._below(need, k, all_j) & (self.lower[None, :] <= top)
        rows, cols = np.nonzero(~enough)
        best = need.copy()
        if rows.size:
            k_a = k[rows, 0]
            high = top[rows, cols]
            low = np.minimum(np.maximum(need[rows, cols], k_a - self.max_gap[cols]), high)
            ok_high = self._below(high, k_a, cols) & (self.lower[cols] <= high)
            ok_low = self._below(low, k_a, cols) & (self.lower[cols] <= low)
            while True:
                open_ = (high - low > 1) & ~ok_low
                if not np.any(open_):
                    break
                middle = (low + high) // 2
                ok = self._below(middle, k_a, cols)
                high = np.where(open_ & ok, middle, high)
                low = np.where(open_ & ~ok, middle, low)
            found = np.where(ok_low, low, high)
            best[rows, cols] = np.where(ok_high | ok_low, found, _IMPOSSIBLE)
        return best

    def cost(self, best: np.ndarray) -> np.ndarray:
        """Loop length in samples (before rounding up) that the vectors ``best`` need."""
        cost = self.travel + np.maximum(self.dwell[None, :], best).sum(axis=1)
        return np.where(np.any(best >= _IMPOSSIBLE, axis=1), np.inf, cost)


def improvement_exists(
    data: GkaInput, lower: np.ndarray, target: float, chunk: int = _SCAN,
    progress: Callable[[], None] | None = None,
) -> np.ndarray | None:
    """An observation vector ``lower <= d <= max_observations`` with every peak below ``target``.

    Returns such a vector or None. Exact (no heuristics). For a loop of K' samples the peak of
    POI j is increasing in K' and decreasing in d_j, and it is above
    ``p_inf_j + (K' - d_j + 1) w_j / f_s`` (``p_inf`` the posterior of an always-observed POI).
    So POI j can only be below ``target`` with a gap ``K' - d_j <= m_j``, and a loop of K'
    samples costs at least ``h(K') = travel f_s + sum_j max(base_j, K' - m_j)`` (``base_j`` its
    dwell or ``lower_j``). ``h(K') - K'`` is convex and piecewise linear, so the loops that can
    fit form one interval, found exactly (bounded by ``max_observations`` too). A loop K' fits
    when the smallest d_j with peak below ``target`` (:class:`_Needs`, by bisection) add up to at
    most K'; then that vector is returned (its own loop is no longer, so its peaks are no
    higher). Short intervals are scanned loop by loop; long ones (noisy sensors tolerate long
    gaps) by branch and bound: on ``[K1, K2]``, ``need_j(K') >= need_j(K1)`` and
    ``need_j(K') >= K' - (K2 - need_j(K2))`` (the tolerated gap is nondecreasing), a convex
    lower bound of ``cost(K') - K'`` whose minimum is exact to evaluate; intervals where it is
    positive cannot fit. ``progress`` (no arguments) is called between steps (it may raise).
    """
    w, v, rate = data.process_noise, data.measurement_noise, data.sampling_rate
    q = w / rate
    lower = np.asarray(lower, dtype=np.int64)
    if np.any(lower > data.max_observations):
        return None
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

    # no POI can take more than max_observations, nor a gap above max_gap
    k_top = int(min(np.min(data.max_observations + max_gap), 2**62))
    bend = np.sort(base + max_gap)  # h has slope -1 before bend[0], 0 up to bend[1], then > 0
    flat_start = max(k_low, math.floor(bend[0]))
    flat_end = max(flat_start, math.ceil(bend[1]) if bend.size > 1 else flat_start)
    flat_end = min(flat_end, max(k_top, k_low))
    flat_start = min(flat_start, flat_end)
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
    while hi <= k_top and excess(hi) <= 1e-9:
        hi = lo + 2 * (hi - lo)
    hi = min(hi, k_top + 1)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if excess(mid) <= 1e-9 else (lo, mid)
    last = min(lo, k_top)
    if last < first:
        return None
    needs = _Needs(data, lower, target, max_gap)
    tolerance = 1.0 + _SAMPLE_TOLERANCE

    def fitting(loops: np.ndarray) -> np.ndarray | None:
        best = needs(loops)
        fits = needs.cost(best) <= loops * tolerance
        return best[int(np.argmax(fits))].copy() if np.any(fits) else None

    if last - first < 4 * chunk:
        for start in range(first, last + 1, chunk):
            if progress is not None:
                progress()
            found = fitting(np.arange(start, min(last, start + chunk - 1) + 1, dtype=np.int64))
            if found is not None:
                return found
        return None

    # branch and bound over [first, last] (see the docstring)
    ends = needs(np.array([first, last], dtype=np.int64))
    for row, k in zip(ends, (first, last), strict=True):
        if needs.cost(row[None, :])[0] <= k * tolerance:
            return row.copy()
    stack = [(first, last, ends[0], ends[1])]
    while stack:
        if progress is not None:
            progress()
        k1, k2, need1, need2 = stack.pop()
        if np.any(need1 >= _IMPOSSIBLE):
            continue  # need is nondecreasing in K': impossible at K1, impossible above
        floor1 = need1
        if np.any(need2 >= _IMPOSSIBLE):
            gap2 = np.where(need2 >= _IMPOSSIBLE, max_gap, k2 - need2)
        else:
            gap2 = k2 - need2
        const = np.maximum(dwell, np.maximum(base, floor1))
        breaks = const + gap2
        if breaks.size > 1:
            second = np.partition(breaks, 1)[:2]
            k_star = min(max(float(second[0]), k1), k2)
        else:
            k_star = min(max(float(breaks[0]), k1), k2)
        bound = travel + float(np.maximum(const, k_star - gap2).sum()) - k_star
        if bound > 1e-9 * max(1.0, k_star):
            continue
        if k2 - k1 <= chunk:
            found = fitting(np.arange(k1 + 1, k2, dtype=np.int64))
            if found is not None:
                return found
            continue
        middle = (k1 + k2) // 2
        need_mid = needs(np.array([middle], dtype=np.int64))[0]
        if needs.cost(need_mid[None, :])[0] <= middle * tolerance:
            return need_mid.copy()
        stack.append((middle, k2, need_mid, need2))
        stack.append((k1, middle, need1, need_mid))  # lower half first
    return None


def greedy_knockdown(
    data: GkaInput,
    initial: np.ndarray | None = None,
    stopping: str = "certified",
    max_iterations: int | None = None,
    progress: Callable[[], None] | None = None,
) -> GkaResult:
    """Greedy Knockdown Algorithm (Alg. 1) with a sound stopping rule.

    The worst POI gets the next observation unless it is at its ``max_observations``: then
    nothing reachable can lower the maximum and the run stops (certified).

    Args:
        data: noise parameters, sampling rate, travel time and minimum dwells.
        initial: d_0 (defaults to :func:`free_observations`); entries below the free count
            are raised to it.
        stopping: "certified" (exact: stop when nothing reachable can beat the best) or
            "prop2" (the paper's Eq. 23 rule) or "none" (run to the cap; for tests).
        max_iterations: safety cap; default ``50 N + 1000``. Hitting it sets ``cap_hit``.
        progress: called (no arguments) every few iterations; it may raise to stop the run.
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
    d = np.minimum(d, data.max_observations)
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
            if improvement_exists(data, d, best_max * (1.0 - 1e-12),
                                  progress=progress) is None:
                stopped_by = "certified"
                break
            check_after *= 2
        if iteration >= cap:
            cap_hit = True
            break
        if progress is not None and iteration % 64 == 63:
            progress()
        target = int(np.argmax(peaks))
        if d[target] >= data.max_observations[target]:
            stopped_by = "certified"  # the worst POI cannot take more: nothing can beat it
            break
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
    data: GkaInput, relative_tolerance: float = 1e-12, start: GkaResult | None = None,
    progress: Callable[[], None] | None = None,
) -> GkaResult:
    """Exact minimiser of the maximum peak over all observation vectors d0 <= d <= d_max.

    Starting from the greedy result (an upper bound ``high``): first the certificate that
    nothing is below ``high (1 - relative_tolerance)`` (usually the greedy is optimal and this
    one call ends it), otherwise bisection on the target with :func:`improvement_exists`
    between ``high`` and the lower bound ``max_j p_inf_j + w_j / f_s``. The returned vector's
    maximum is within ``relative_tolerance`` of the true minimum. ``history_*`` are those of
    the greedy start. ``progress`` (no arguments) is called between steps; it may raise.
    """
    greedy = start if start is not None else greedy_knockdown(data, progress=progress)
    best_d, best_max = greedy.observations, greedy.max_variance
    lower = free_observations(data)
    # no vector has a peak below p_inf + w/f_s for every POI
    low = float(
        np.max(stationary_posterior(data.process_noise, data.measurement_noise,
                                    data.sampling_rate) + data.process_noise / data.sampling_rate)
    )
    high = best_max
    middle = high * (1.0 - relative_tolerance)  # the certificate first
    while high - low > relative_tolerance * high:
        if progress is not None:
            progress()
        found = improvement_exists(data, lower, middle, progress=progress)
        if found is None:
            low = middle
        else:
            k, peaks = peak_variances(data, found)
            best_d, best_max = found, float(peaks.max())
            high = best_max
        middle = 0.5 * (low + high)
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
