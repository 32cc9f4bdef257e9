"""The vehicle's battery as MAVLink reports it, and how long it will still fly (pure code).

Two messages carry it (``common.xml``); both are optional and either may come alone:

- SYS_STATUS (id 1): ``voltage_battery`` mV (UINT16_MAX: unknown), ``current_battery`` cA
  (10 mA; -1: unknown), ``battery_remaining`` % (-1: unknown).
- BATTERY_STATUS (id 147, battery ``id`` 0 only): ``current_consumed`` mAh (-1: unknown),
  ``energy_consumed`` hJ (100 J; -1: unknown), ``battery_remaining`` % (-1), ``time_remaining``
  s (0: unknown), ``current_battery`` cA, ``voltages`` mV per cell (UINT16_MAX: none).

:func:`battery_update` folds one message into a :class:`BatteryReading` (SI units, NaN for
unknown). :class:`EnduranceEstimator` estimates the remaining flight time from what *this*
flight has consumed: the consumption rate is the least-squares slope of the used charge
fraction over the samples since take-off (a line fit, so the 1 % steps of
``battery_remaining`` and noise of a current sensor average out), blended with a prior rate
(the planned endurance) while the flight is young, so the first seconds (a take-off draws
more) neither trigger nor hide an early return.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Any

__all__ = ["BatteryReading", "EnduranceEstimate", "EnduranceEstimator", "battery_update"]

_UINT16_MAX = 65535


@dataclass(frozen=True)
class BatteryReading:
    """What the autopilot says about its battery (SI units; NaN: not reported).

    Attributes:
        time: when the last battery message arrived (the caller's clock, s).
        voltage: V (SYS_STATUS.voltage_battery, else the sum of BATTERY_STATUS.voltages).
        current: A, positive while discharging.
        remaining: state of charge, fraction in [0, 1] (battery_remaining / 100).
        consumed_mah: charge used since the autopilot started (or its battery monitor was
            reset), mAh (BATTERY_STATUS.current_consumed).
        consumed_energy: energy used, J (BATTERY_STATUS.energy_consumed x 100).
        time_remaining: the autopilot's own estimate, s (BATTERY_STATUS.time_remaining).
        sources: which messages contributed ("SYS_STATUS", "BATTERY_STATUS").
    """

    time: float = math.nan
    voltage: float = math.nan
    current: float = math.nan
    remaining: float = math.nan
    consumed_mah: float = math.nan
    consumed_energy: float = math.nan
    time_remaining: float = math.nan
    sources: tuple[str, ...] = ()


def _percent(value: Any) -> float:
    value = int(value)
    return math.nan if value < 0 or value > 100 else value / 100.0


def _centiamps(value: Any) -> float:
    value = int(value)
    return math.nan if value == -1 else value / 100.0


def battery_update(previous: BatteryReading | None, message: Any,
                   now: float) -> BatteryReading | None:
    """``previous`` with a SYS_STATUS or BATTERY_STATUS (battery 0) folded in; None if neither.

    A field the message leaves unknown keeps its previous value (NaN if none).
    """
    reading = previous or BatteryReading()
    kind = message.get_type()
    changes: dict[str, float] = {}
    if kind == "SYS_STATUS":
        voltage = int(message.voltage_battery)
        if voltage != _UINT16_MAX:
            changes["voltage"] = voltage / 1000.0
        changes["current"] = _centiamps(message.current_battery)
        changes["remaining"] = _percent(message.battery_remaining)
    elif kind == "BATTERY_STATUS":
        if int(message.id) != 0:
            return previous
        cells = [int(v) for v in message.voltages if int(v) != _UINT16_MAX]
        if cells and math.isnan(reading.voltage):
            changes["voltage"] = sum(cells) / 1000.0
        changes["current"] = _centiamps(message.current_battery)
        changes["remaining"] = _percent(message.battery_remaining)
        consumed = int(message.current_consumed)
        changes["consumed_mah"] = math.nan if consumed == -1 else float(consumed)
        energy = int(message.energy_consumed)
        changes["consumed_energy"] = math.nan if energy == -1 else energy * 100.0
        left = int(message.time_remaining)
        changes["time_remaining"] = math.nan if left <= 0 else float(left)
    else:
        return previous
    kept = {name: value for name, value in changes.items()
            if not (math.isnan(value) and not math.isnan(getattr(reading, name)))}
    sources = reading.sources if kind in reading.sources else (*reading.sources, kind)
    return replace(reading, time=float(now), sources=sources, **kept)


@dataclass(frozen=True)
class EnduranceEstimate:
    """The estimator's answer at one time.

    Attributes:
        remaining: state of charge now, fraction (NaN: unknown).
        rate: consumption, fraction of a full battery per second (NaN: unknown).
        flight_time: flight time left until the battery is empty at ``rate``, s (inf: no
            consumption measured and no prior).
        usable_time: flight time left until only ``reserve`` is left, s (may be < 0).
        samples: samples since take-off the rate is fitted to.
        measured: the rate comes from this flight, samples spanning at least ``min_span_s``
            (False: the prior alone, or too few samples to act on).
    """

    remaining: float
    rate: float
    flight_time: float
    usable_time: float
    samples: int
    measured: bool


class EnduranceEstimator:
    """Remaining flight time from what this flight consumed (see the module docstring).

    Args:
        endurance_s: flight time of a full battery as planned, s (the prior rate is
            1 / endurance_s); 0 or less: no prior.
        reserve: fraction of a full battery to keep, in [0, 1).
        capacity_mah: the battery's capacity, mAh; > 0: the used fraction is
            ``consumed_mah / capacity_mah`` (finer than the percentage), else
            ``1 - remaining``.
        prior_weight_s: the prior counts as this many seconds of flight in the blend
            ``rate = (w * prior + span * fitted) / (w + span)``.
        window_s: the fit uses the samples of the last ``window_s`` s of this flight.
        min_span_s: the rate counts as measured (``EnduranceEstimate.measured``) once the
            samples span this long.
    """

    def __init__(self, *, endurance_s: float = 0.0, reserve: float = 0.0,
                 capacity_mah: float = 0.0, prior_weight_s: float = 30.0,
                 window_s: float = 300.0, min_span_s: float = 10.0) -> None:
        if not (0.0 <= reserve < 1.0):
            raise ValueError(f"reserve must be in [0, 1), got {reserve}")
        self.endurance_s = float(endurance_s)
        self.reserve = float(reserve)
        self.capacity_mah = float(capacity_mah)
        self.prior_weight_s = float(prior_weight_s)
        self.window_s = float(window_s)
        self.min_span_s = float(min_span_s)
        self._samples: deque[tuple[float, float]] = deque()
        self._remaining = math.nan

    def configure(self, endurance_s: float, reserve: float) -> None:
        """A new prior and reserve (a mission received); the samples are kept."""
        if not (0.0 <= reserve < 1.0):
            raise ValueError(f"reserve must be in [0, 1), got {reserve}")
        self.endurance_s, self.reserve = float(endurance_s), float(reserve)

    def reset(self) -> None:
        """A new flight (take-off, or a fresh battery): forget the samples."""
        self._samples.clear()

    def used_fraction(self, reading: BatteryReading) -> float:
        """The used fraction of a full battery a reading gives (NaN: unknown)."""
        if self.capacity_mah > 0 and math.isfinite(reading.consumed_mah):
            return reading.consumed_mah / self.capacity_mah
        return 1.0 - reading.remaining

    def add(self, reading: BatteryReading) -> None:
        """A battery reading taken in flight (one per message; repeated times are skipped)."""
        self._remaining = reading.remaining
        used = self.used_fraction(reading)
        if not (math.isfinite(used) and math.isfinite(reading.time)):
            return
        if self._samples and reading.time <= self._samples[-1][0]:
            return
        self._samples.append((reading.time, used))
        while self._samples and reading.time - self._samples[0][0] > self.window_s:
            self._samples.popleft()

    def _fitted(self) -> tuple[float, float]:
        """Least-squares slope of used fraction over time (1/s) and the span of the samples."""
        n = len(self._samples)
        if n < 3:
            return math.nan, 0.0
        times = [t for t, _ in self._samples]
        mean_t = sum(times) / n
        mean_u = sum(u for _, u in self._samples) / n
        sxx = sum((t - mean_t) ** 2 for t in times)
        if sxx <= 0.0:
            return math.nan, 0.0
        sxy = sum((t - mean_t) * (u - mean_u) for t, u in self._samples)
        return max(0.0, sxy / sxx), times[-1] - times[0]

    def estimate(self) -> EnduranceEstimate:
        """The remaining flight time now."""
        prior = 1.0 / self.endurance_s if self.endurance_s > 0 else math.nan
        fitted, span = self._fitted()
        if math.isfinite(fitted) and math.isfinite(prior):
            rate = (self.prior_weight_s * prior + span * fitted) / (self.prior_weight_s + span)
        elif math.isfinite(fitted):
            rate = fitted
        else:
            rate = prior
        remaining = self._remaining
        measured = math.isfinite(fitted) and span >= self.min_span_s
        if not math.isfinite(remaining) or not math.isfinite(rate):
            return EnduranceEstimate(remaining, rate, math.inf, math.inf, len(self._samples),
                                     measured)
        if rate <= 0.0:
            flight = usable = math.inf
        else:
            flight = remaining / rate
            usable = (remaining - self.reserve) / rate
        return EnduranceEstimate(remaining, rate, flight, usable, len(self._samples),
                                 measured)
