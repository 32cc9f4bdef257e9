"""Flights of plans: the batched quadrotor simulation, the monitoring filter and the metrics.

:func:`simulate_batch` advances many flights (methods x speeds x trials) together: the vehicle
state of every flight lives in (B, ...) numpy arrays (:class:`ftop_core.simulation.quadrotor.
QuadrotorBatch`), the references are sampled from each plan's trajectory in chunks of
``chunk_seconds``, and every step is one vectorised controller + integrator update of all
flights. Each flight starts on its reference at t = 0 (position, velocity and the attitude of
the planned acceleration) and follows the periodic plan for ``duration`` seconds.

At every sample instant ``t_k = (k + phase) / f_s`` (phase 0 by default) the flown position is
recorded; after the flight the monitoring Kalman filter
(:mod:`ftop_core.evaluation.monitoring`) runs over those positions.

Divergence: every ``check_every`` steps a flight is tested; it *diverged* when its state is
not finite, its x-y error to the plan exceeds ``divergence_error`` (100 m, the paper's
">100"), its altitude error exceeds the same, or it is more than ``divergence_error`` outside
the bounding box of the POIs. A diverged flight is removed from the batch (the others go on);
from then on it observes nothing, and its metrics say ``diverged: true`` with the time.

Metrics of a flight (the keys of flight.json are a contract): ``coverage``,
``coverage_per_loop``, ``max_variance_last_loop``, ``max_xy_error`` (planned vs flown x-y
distance, max over every step of the whole flight), ``loop_time`` (flown: mean time between
successive passages through the gate at the loop boundary, null if fewer than two) and
``diverged``; plus ``max_variance_second_half``, ``saturation_share`` (share of steps with a
clipped motor), ``planned_loop_time``, ``planned_max_variance``, ``diverged_at`` and more.
Where the flight fell short of the plan: ``missed_pois`` (ids not observed in each of the last
two complete loops, as ``coverage`` counts them), ``pois_over_bound`` (ids whose largest
variance in the last loop is above their planned peak), ``min_radius`` and ``min_radius_poi``
(the smallest disc, against which ``max_xy_error`` is judged); :func:`shortfalls` says it in
words.

Sorties (a plan with ``sorties``, from a problem with an endurance): the flight follows the
whole mission cycle (:meth:`ftop_core.planning.sorties.SortiePlan.cycle_trajectory`: from the
hover point above the base onto the loop, the passes, back, and the turnaround, flown as a
hover above the base with the sensor off); "loops" are then cycles, the planned bound is the
cycle's, and the vehicle has a **battery**: its charge (1 = full) drains at the ideal induced
power of its motors, ``sum_i f_i^1.5`` (momentum theory), scaled so that hovering empties it in
``endurance_s``; it is swapped for a full one during each turnaround (on the ground: no
drain). ``battery`` in the metrics: the charge at every arrival above the base
(``charge_at_base``), its minimum, the reserve and whether it was kept, and the swaps.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..evaluation.monitoring import (
    coverage_metrics,
    loop_offset,
    loop_windows,
    observed_mask,
    run_filter,
)
from ..fileio import write_text_atomic
from ..planning.planfile import Plan
from ..planning.problem import Problem
from ..planning.trajectory import Trajectory
from .quadrotor import (
    BASELINE_GAINS,
    FTOP_GAINS,
    PAPER_QUADROTOR,
    ControllerGains,
    QuadrotorBatch,
    QuadrotorParams,
)

__all__ = [
    "FlightSpec",
    "FlightResult",
    "simulate_batch",
    "simulate_plan",
    "flown_trajectory",
    "gains_for",
    "save_flight",
    "plot_flight",
    "shortfalls",
    "DEFAULT_DT",
]

DEFAULT_DT = 0.002
DIVERGENCE_ERROR = 100.0
#: A flown variance counts as above its planned peak beyond this relative margin (rounding).
BOUND_TOLERANCE = 1e-6


def gains_for(method: str) -> ControllerGains:
    """The reference's controller gains: f-TOP's for "ftop", the baselines' otherwise."""
    return FTOP_GAINS if method == "ftop" else BASELINE_GAINS


@dataclass(frozen=True)
class FlightSpec:
    """One flight: a plan flown over a problem for ``duration`` seconds.

    Attributes:
        problem: the POIs (for the monitoring filter) and sampling rate.
        plan: the plan to follow.
        duration: flight time, s.
        gains: controller gains; default :func:`gains_for` the plan's method.
        label: free-form values copied into the metrics (e.g. trial, row of Table 1).
        sample_phase: samples at ``t_k = (k + phase) / f_s``; None: the batch's default.
    """

    problem: Problem
    plan: Plan
    duration: float = 1200.0
    gains: ControllerGains | None = None
    label: dict = field(default_factory=dict)
    sample_phase: float | None = None


@dataclass
class FlightResult:
    """Outcome of one flight.

    Attributes:
        metrics: the flight.json metrics (JSON-friendly).
        record_times: (R,) times of the recorded states, s.
        flown_position: (R, 3) flown positions at ``record_times`` (NaN after divergence).
        planned_position: (R, 3) planned positions at ``record_times``.
        sample_times: (S,) sample instants, s.
        observed: (S, N) observations.
        variance: (S, N) prior variance of every POI at the sample instants.
    """

    metrics: dict
    record_times: np.ndarray
    flown_position: np.ndarray
    planned_position: np.ndarray
    sample_times: np.ndarray
    observed: np.ndarray
    variance: np.ndarray


def flown_trajectory(plan: Plan) -> Trajectory:
    """What a flight of the plan follows: its loop, or its whole mission cycle (sorties)."""
    return plan.flown_trajectory


def _reference(plans: Sequence[Trajectory], times: np.ndarray) -> tuple[np.ndarray, ...]:
    """Planned position/velocity/acceleration/jerk of each trajectory at ``times``."""
    out = [np.empty((len(plans), times.size, 3)) for _ in range(4)]
    for index, plan in enumerate(plans):
        s = plan.sample(times)
        out[0][index], out[1][index] = s.position, s.velocity
        out[2][index], out[3][index] = s.acceleration, s.jerk
    return tuple(out)


def _gate_passages(
    times: np.ndarray, position: np.ndarray, gate: np.ndarray, boundaries: np.ndarray,
    period: float,
) -> np.ndarray:
    """Times of closest approach to ``gate`` near every loop boundary (sub-sample refined)."""
    found = []
    ok = np.all(np.isfinite(position), axis=1)
    velocity = np.gradient(position, times, axis=0) if times.size > 1 else np.zeros_like(position)
    for boundary in boundaries:
        window = ok & (times >= boundary - 0.5 * period) & (times < boundary + 0.5 * period)
        if not np.any(window):
            continue
        idx = np.flatnonzero(window)
        distance = np.linalg.norm(position[idx, :2] - gate[:2], axis=1)
        best = idx[int(np.argmin(distance))]
        if distance.min() > 50.0:
            continue
        v = velocity[best]
        speed_sq = float(v[:2] @ v[:2])
        shift = float((gate[:2] - position[best, :2]) @ v[:2]) / speed_sq if speed_sq > 0 else 0.0
        step = times[1] - times[0] if times.size > 1 else 0.0
        found.append(times[best] + float(np.clip(shift, -step, step)))
    return np.array(found)


def simulate_batch(
    specs: Sequence[FlightSpec],
    dt: float = DEFAULT_DT,
    params: QuadrotorParams = PAPER_QUADROTOR,
    perfect_tracking: bool = False,
    record_interval: float = 0.1,
    chunk_seconds: float = 10.0,
    check_every: int = 50,
    divergence_error: float = DIVERGENCE_ERROR,
    sample_phase: float = 0.0,
    progress: Callable[[float], None] | None = None,
) -> list[FlightResult]:
    """Fly every spec together; one :class:`FlightResult` per spec, in order.

    Args:
        specs: the flights.
        dt: integration step, s.
        params: vehicle parameters.
        perfect_tracking: fly the plan exactly (no vehicle; for checking the filter).
        record_interval: spacing of the recorded states (plots, flown loop time), s.
        chunk_seconds: the references are sampled this many seconds at a time.
        check_every: steps between divergence checks.
        divergence_error: x-y or altitude error (m) that counts as diverged.
        sample_phase: samples at ``t_k = (k + sample_phase) / f_s``, ``0 <= phase < 1``, for
            the specs that do not set their own.
        progress: called with the simulated time (s) of the batch so far.
    """
    count = len(specs)
    if count == 0:
        return []
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be > 0 s, got {dt}")
    durations = np.array([float(s.duration) for s in specs])
    if np.any(~np.isfinite(durations)) or np.any(durations <= 0):
        raise ValueError("every flight duration must be > 0 s")
    plans = [flown_trajectory(s.plan) for s in specs]
    total_steps = np.rint(durations / dt).astype(np.int64)
    n_steps = int(total_steps.max())
    record_every = max(1, int(round(record_interval / dt)))
    n_records = n_steps // record_every + 1
    rates = np.array([s.problem.sampling_rate for s in specs])
    phases = np.array([sample_phase if s.sample_phase is None else s.sample_phase
                       for s in specs], dtype=float)
    if np.any(~(phases >= 0.0)) or np.any(phases >= 1.0):
        raise ValueError(f"sample phases must be in [0, 1), got {phases.tolist()}")
    # sample k of flight b at step round((k + phase) / (f_s dt))
    sample_steps = [np.rint((np.arange(0.0, total_steps[b] * dt * rates[b] + 1e-9) + phases[b])
                            / (rates[b] * dt)).astype(np.int64) for b in range(count)]
    sample_steps = [s[s <= total_steps[b]] for b, s in enumerate(sample_steps)]
    samples_at: dict[int, list[tuple[int, int]]] = {}
    for b, steps in enumerate(sample_steps):
        for k, step in enumerate(steps):
            samples_at.setdefault(int(step), []).append((b, k))
    sample_pos = [np.full((s.size, 3), np.nan) for s in sample_steps]
    records = np.full((count, n_records, 3), np.nan)

    area = [s.problem.centres_xy if s.plan.sorties is None else
            np.vstack([s.problem.centres_xy, s.plan.sorties.hover[None, :2]]) for s in specs]
    low = np.array([a.min(axis=0) for a in area]) - divergence_error
    high = np.array([a.max(axis=0) for a in area]) + divergence_error
    battery = _Battery(specs, params)

    ref0 = _reference(plans, np.zeros(1))
    quad = QuadrotorBatch.at_reference(
        ref0[0][:, 0], ref0[1][:, 0], ref0[2][:, 0],
        [s.gains or gains_for(s.plan.method) for s in specs], params,
    )
    active = np.arange(count)
    max_error = np.zeros(count)
    max_error_local = np.zeros(count)
    diverged_at = np.full(count, np.nan)
    saturated = np.zeros(count, dtype=np.int64)
    steps_flown = np.zeros(count, dtype=np.int64)
    chunk = max(1, int(round(chunk_seconds / dt)))
    started = time.perf_counter()

    def drop(mask: np.ndarray, step: int, diverged: bool) -> None:
        nonlocal active, max_error_local, ref
        gone = active[mask]
        max_error[gone] = np.maximum(max_error[gone], max_error_local[mask])
        saturated[gone] = quad.saturated[mask]
        steps_flown[gone] = step
        if diverged:
            diverged_at[gone] = step * dt
        keep = ~mask
        active = active[keep]
        max_error_local = max_error_local[keep]
        quad.select(keep)
        ref = tuple(r[keep] for r in ref)

    ref: tuple[np.ndarray, ...] = ()
    for chunk_start in range(0, n_steps + 1, chunk):
        if active.size == 0:
            break
        chunk_steps = np.arange(chunk_start, min(n_steps + 1, chunk_start + chunk))
        ref = _reference([plans[b] for b in active], chunk_steps * dt)
        for local, step in enumerate(range(chunk_start, chunk_start + chunk_steps.size)):
            rp = ref[0][:, local]
            if perfect_tracking:
                quad.position = rp.copy()
            error = np.hypot(quad.position[:, 0] - rp[:, 0], quad.position[:, 1] - rp[:, 1])
            np.fmax(max_error_local, error, out=max_error_local)
            if step % check_every == 0:
                pos = quad.position
                bad = (
                    ~np.all(np.isfinite(pos), axis=1)
                    | ~np.all(np.isfinite(quad.velocity), axis=1)
                    | (error > divergence_error)
                    | (np.abs(pos[:, 2] - rp[:, 2]) > divergence_error)
                    | np.any(pos[:, :2] < low[active], axis=1)
                    | np.any(pos[:, :2] > high[active], axis=1)
                )
                if np.any(bad):
                    max_error_local[bad] = np.where(
                        np.isfinite(error[bad]), max_error_local[bad], np.inf
                    )
                    drop(bad, step, True)
                    if active.size == 0:
                        break
                    rp = ref[0][:, local]
                done = total_steps[active] < step
                if np.any(done):
                    drop(done, step, False)
                    if active.size == 0:
                        break
                    rp = ref[0][:, local]
            if step in samples_at:
                where = {int(b): i for i, b in enumerate(active)}
                for b, k in samples_at[step]:
                    if b in where:
                        sample_pos[b][k] = quad.position[where[b]]
            if step % record_every == 0:
                records[active, step // record_every] = quad.position
            if step == n_steps:
                break
            if not perfect_tracking:
                quad.step(dt, rp, ref[1][:, local], ref[2][:, local], ref[3][:, local])
                if step % 5000 == 4999:
                    quad.reorthonormalise()
                battery.step(active, step, dt, quad.last_motor_forces)
        if progress is not None:
            progress(min(float(chunk_steps[-1] + 1) * dt, float(durations.max())))
    if active.size:
        drop(np.ones(active.size, dtype=bool), n_steps, False)
    wall = time.perf_counter() - started

    results = []
    record_times = np.arange(n_records) * record_every * dt
    for b, spec in enumerate(specs):
        results.append(_flight_result(
            spec, dt, record_times, records[b], sample_steps[b] * dt, sample_pos[b],
            float(max_error[b]), float(diverged_at[b]), int(saturated[b]),
            int(max(steps_flown[b], 1)), wall / count, perfect_tracking,
            battery.metrics(b),
        ))
    return results


class _Battery:
    """State of charge of the flights with sorties (1 = full; see the module docstring)."""

    def __init__(self, specs: Sequence[FlightSpec], params: QuadrotorParams) -> None:
        count = len(specs)
        self.charge = np.ones(count)
        self.enabled = np.array([s.plan.sorties is not None for s in specs])
        cycles = [s.plan.sorties for s in specs]
        self.cycle = np.array([c.cycle_period if c else np.inf for c in cycles])
        self.landing = np.array([c.turnaround_start if c else np.inf for c in cycles])
        self.endurance = np.array([c.endurance.endurance_s if c else 1.0 for c in cycles])
        self.reserve = np.array([c.endurance.reserve if c else 0.0 for c in cycles])
        self.hover_power = 4.0 * (params.mass * params.gravity / 4.0) ** 1.5
        self.at_base: list[list[float]] = [[] for _ in range(count)]
        self.swaps = np.zeros(count, dtype=np.int64)
        self._phase = np.zeros(count)  # cycle time at the previous step

    def step(self, active: np.ndarray, step: int, dt: float, forces: np.ndarray) -> None:
        """Drain the active flights over one step (``forces``: (len(active), 4) N)."""
        if not np.any(self.enabled[active]):
            return
        flights = active[self.enabled[active]]
        rows = np.flatnonzero(self.enabled[active])
        now = (step + 1) * dt
        phase = np.mod(now, self.cycle[flights])
        previous = self._phase[flights]
        landed = (previous < self.landing[flights]) & (phase >= self.landing[flights])
        swapped = phase < previous  # a new cycle: the turnaround ended with a fresh battery
        airborne = phase < self.landing[flights]
        power = np.sum(np.maximum(forces[rows], 0.0) ** 1.5, axis=1) / self.hover_power
        self.charge[flights] -= np.where(airborne & ~swapped, dt * power
                                         / self.endurance[flights], 0.0)
        for flight in flights[landed]:
            self.at_base[flight].append(float(self.charge[flight]))
        self.charge[flights[swapped]] = 1.0
        self.swaps[flights[swapped]] += 1
        self._phase[flights] = phase

    def metrics(self, flight: int) -> dict[str, Any] | None:
        """flight.json's ``battery`` of one flight (None without sorties)."""
        if not self.enabled[flight]:
            return None
        charges = self.at_base[flight]
        lowest = min(charges) if charges else None
        return {"charge_at_base": charges, "min_charge_at_base": lowest,
                "reserve": float(self.reserve[flight]),
                "reserve_kept": None if lowest is None else bool(lowest >= self.reserve[flight]),
                "swaps": int(self.swaps[flight])}


def _flight_result(
    spec: FlightSpec, dt: float, record_times: np.ndarray, flown: np.ndarray,
    sample_times: np.ndarray, sample_pos: np.ndarray, max_error: float, diverged_at: float,
    saturated: int, steps: int, wall: float, perfect: bool,
    battery: dict[str, Any] | None = None,
) -> FlightResult:
    problem, plan = spec.problem, spec.plan
    keep = record_times <= spec.duration + 1e-9
    record_times, flown = record_times[keep], flown[keep]
    trajectory = flown_trajectory(plan)
    planned = trajectory.sample(record_times).position
    observed = observed_mask(sample_pos, problem.centres_xy, problem.radii)
    sorties = plan.sorties
    if sorties is not None:  # the sensor is off during the turnaround
        cycle_time = np.mod(sample_times, sorties.cycle_period)
        observed &= (cycle_time < sorties.turnaround_start)[:, None]
    history = run_filter(observed, problem.process_noise, problem.measurement_noise,
                         problem.sampling_rate)
    period = trajectory.period
    offset = 0.0 if sorties is not None else loop_offset(period, trajectory.dwell)
    metrics = coverage_metrics(sample_times, observed, history.prior, period, spec.duration,
                               offset)
    diverged = bool(np.isfinite(diverged_at))
    # the gate: the loop boundary, or halfway along the flight from the base (once a cycle)
    gate_time = offset if sorties is None else 0.5 * sorties.from_base.duration
    boundaries = gate_time + period * np.arange(0, int(spec.duration / period) + 1)
    gate = trajectory.sample(gate_time).position[0]
    passages = _gate_passages(record_times, flown, gate, boundaries, period)
    loop_time = float(np.mean(np.diff(passages))) if passages.size >= 2 and not diverged else None
    out: dict[str, Any] = {
        "method": plan.method,
        "v_max": plan.v_max,
        "a_max": plan.a_max,
        "coverage": metrics["coverage"],
        "coverage_per_loop": metrics["coverage_per_loop"],
        "max_variance_last_loop": metrics["max_variance_last_loop"],
        "max_variance_second_half": metrics["max_variance_second_half"],
        "max_xy_error": max_error,
        "loop_time": loop_time,
        "planned_loop_time": float(period),
        "planned_max_variance": float(plan.max_variance if sorties is None
                                      else sorties.max_variance),
        "diverged": diverged,
        "diverged_at": diverged_at if diverged else None,
        "loops": metrics["loops"],
        "saturation_share": saturated / steps,
        "duration": float(spec.duration),
        "dt": dt,
        "perfect_tracking": perfect,
        "sample_phase": float(sample_times[0] * problem.sampling_rate % 1.0)
        if sample_times.size else None,
        "wall_seconds": wall,
        "poi_ids": list(problem.ids),
        "max_variance_per_poi_last_loop": metrics["max_variance_per_poi_last_loop"],
        **({"battery": battery, "cycle_period": float(sorties.cycle_period),
            "continuous_max_variance": float(sorties.continuous_max_variance)}
           if sorties is not None else {}),
    }
    out.update(_shortfall_metrics(problem, plan, sample_times, observed, period, spec.duration,
                                  offset, metrics["max_variance_per_poi_last_loop"]))
    out.update(spec.label)
    return FlightResult(
        metrics=_json_clean(out), record_times=record_times, flown_position=flown,
        planned_position=planned, sample_times=sample_times, observed=observed,
        variance=history.prior,
    )


def _shortfall_metrics(
    problem: Problem, plan: Plan, sample_times: np.ndarray, observed: np.ndarray,
    period: float, duration: float, offset: float, per_poi_last_loop: Sequence[float],
) -> dict[str, Any]:
    """Which POIs were missed or above their planned peak, and the smallest disc."""
    windows = loop_windows(period, duration, offset)[-2:]
    seen = np.ones(len(problem.pois), dtype=bool) if windows else np.zeros(len(problem.pois),
                                                                          dtype=bool)
    for start, end in windows:
        inside = (sample_times >= start) & (sample_times < end)
        seen &= observed[inside].any(axis=0)
    flown = np.asarray(per_poi_last_loop, dtype=float)
    planned = np.asarray(plan.peak_variance if plan.sorties is None
                         else plan.sorties.peak_variance, dtype=float)
    over = (np.isfinite(flown) & (flown > planned * (1.0 + BOUND_TOLERANCE))
            if planned.shape == flown.shape else np.zeros(flown.shape, dtype=bool))
    smallest = int(np.argmin(problem.radii))
    return {
        "missed_pois": [poi.id for poi, ok in zip(problem.pois, seen, strict=True) if not ok],
        "pois_over_bound": [poi.id for poi, bad in zip(problem.pois, over, strict=True) if bad],
        "min_radius": float(problem.radii[smallest]),
        "min_radius_poi": problem.pois[smallest].id,
    }


def _names(ids: Sequence[str], limit: int = 3) -> str:
    shown = ", ".join(f"'{i}'" for i in ids[:limit])
    return shown + (f" and {len(ids) - limit} more" if len(ids) > limit else "")


def shortfalls(metrics: dict[str, Any]) -> list[str]:
    """Where a flight fell short of its plan, one phrase each (empty: it did what was planned).

    Judged from the flight metrics alone (flight.json): a diverged flight, no complete loop,
    coverage below 100 %, a variance above the planned bound, an x-y error larger than the
    smallest observation radius (the vehicle may have left a disc it was to stay in), a
    battery below its reserve on arriving at the base (sorties).
    """
    out: list[str] = []
    if metrics.get("diverged"):
        at = metrics.get("diverged_at")
        out.append("diverged" + (f" at {at:.1f} s" if at is not None else ""))
    if not metrics.get("loops"):
        out.append("no complete loop flown (duration shorter than the loop time)")
        return out
    coverage = metrics.get("coverage")
    if coverage is not None and coverage < 1.0:
        missed = metrics.get("missed_pois") or []
        out.append(f"coverage {100 * coverage:.1f} % < 100 %"
                   + (f" (missed {_names(missed)})" if missed else ""))
    flown, planned = metrics.get("max_variance_last_loop"), metrics.get("planned_max_variance")
    over = metrics.get("pois_over_bound") or []
    if flown is not None and planned is not None and flown > planned * (1 + BOUND_TOLERANCE):
        out.append(f"max variance {flown:.4g} > planned bound {planned:.4g}"
                   + (f" ({_names(over)} over their bound)" if over else ""))
    elif over:
        out.append(f"{_names(over)} over their planned bound")
    battery = metrics.get("battery") or {}
    if battery.get("reserve_kept") is False:
        out.append(f"battery below the reserve above the base: charge "
                   f"{battery['min_charge_at_base']:.3f} < reserve {battery['reserve']:.3g}")
    error, radius = metrics.get("max_xy_error"), metrics.get("min_radius")
    if error is None and metrics.get("diverged"):
        pass  # diverged with a non-finite state: already said
    elif error is not None and radius is not None and error > radius:
        out.append(f"max x-y error {error:.3g} m > radius {radius:.3g} m of "
                   f"'{metrics.get('min_radius_poi')}'")
    return out


def _json_clean(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _json_clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_clean(v) for v in value]
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        number = float(value)
        return number if math.isfinite(number) else None
    return value


def simulate_plan(
    problem: Problem, plan: Plan, duration: float = 1200.0, **options: Any
) -> FlightResult:
    """Fly one plan (see :func:`simulate_batch` for the options)."""
    return simulate_batch([FlightSpec(problem, plan, duration)], **options)[0]


def save_flight(result: FlightResult, path: str | Path) -> None:
    """Write flight.json (the metrics) atomically."""
    data = {"format": "ftop.flight", "version": 1, **result.metrics}
    write_text_atomic(path, json.dumps(data, indent=1) + "\n")


def plot_flight(result: FlightResult, problem: Problem, path: str | Path) -> None:
    """PNG: planned vs flown path with the regions, and the worst variance over time.

    Left: the discs (POIs missed in the last loops crossed in red, POIs above their planned
    peak ringed in orange), the planned loop and the flown path. Right: the envelope of the
    POIs' prior variances (the largest at every sample instant, the smallest shaded below it)
    against the planned bound, the worst steady-state peak the plan promises.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    m = result.metrics
    missed = set(m.get("missed_pois") or [])
    over = set(m.get("pois_over_bound") or [])
    figure, (left, right) = plt.subplots(1, 2, figsize=(14, 6))
    for poi, centre, radius in zip(problem.pois, problem.centres_xy, problem.radii, strict=True):
        left.add_patch(Circle(tuple(centre), radius, color="0.85", zorder=0))
        if poi.id in over:
            left.add_patch(Circle(tuple(centre), radius, fill=False, ec="tab:orange", lw=2,
                                  zorder=3))
    period = m["planned_loop_time"]
    one_loop = result.record_times <= period
    left.plot(*result.planned_position[one_loop, :2].T, "k--", lw=1, label="planned (one loop)")
    left.plot(*result.flown_position[:, :2].T, "C0", lw=0.6, alpha=0.8, label="flown")
    if missed:
        xy = np.array([c for p, c in zip(problem.pois, problem.centres_xy, strict=True)
                       if p.id in missed])
        left.plot(xy[:, 0], xy[:, 1], "x", color="tab:red", ms=9, mew=2, zorder=4,
                  label=f"missed in the last loops ({len(missed)})")
    if over:
        left.plot([], [], "o", mfc="none", mec="tab:orange", mew=2,
                  label=f"above the planned peak ({len(over)})")
    left.set_aspect("equal")
    left.set_xlabel("x east (m)")
    left.set_ylabel("y north (m)")

    def fmt(value: float | None, spec: str = ".4g", unit: str = "") -> str:
        return "-" if value is None else f"{value:{spec}}{unit}"

    left.set_title(f"{m['method']}: coverage {fmt(100 * m['coverage'], '.1f', ' %')}, "
                   f"max x-y error {fmt(m['max_xy_error'], '.2f', ' m')}"
                   + (" (diverged)" if m["diverged"] else ""))
    left.legend(loc="upper right", fontsize=8)

    variance = np.asarray(result.variance, dtype=float)
    if variance.size:
        with np.errstate(invalid="ignore"):
            worst = np.nanmax(variance, axis=1)
            least = np.nanmin(variance, axis=1)
        right.fill_between(result.sample_times, least, worst, color="C0", alpha=0.15, lw=0,
                           label="range over the POIs")
        right.plot(result.sample_times, worst, "C0", lw=1, label="worst POI (envelope)")
    bound = m.get("planned_max_variance")
    if bound is not None:
        right.axhline(bound, color="tab:red", ls="--", lw=1,
                      label=f"planned bound {fmt(bound)}")
    if variance.size and np.nanmax(variance) > 20 * max(np.nanmin(variance), 1e-300):
        right.set_yscale("log")
    right.set_xlabel("time (s)")
    right.set_ylabel("prior variance")
    right.legend(loc="upper right", fontsize=8)
    right.set_title(f"max variance in the last loop {fmt(m['max_variance_last_loop'])} "
                    f"(planned bound {fmt(bound)})")
    short = shortfalls(m)
    if short:
        figure.suptitle("short of the plan: " + "; ".join(short), color="tab:red", fontsize=10)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
