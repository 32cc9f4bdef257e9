"""The simulated vehicle's battery: capacity, a draw from hover current and speed, a swap.

The law (a model of what a multicopter draws, chosen to be simple and monotone, not fitted to
an airframe): flying, the current is ``I = hover_current * (1 + speed_coefficient * |v|^2)``
(A; v the speed in m/s, so at 5 m/s and 0.01 s^2/m^2 it is 25 % above hover: induced power
falls with speed but drag rises; a quadratic rise is the conservative side); armed on the
ground the motors idle at ``idle_fraction`` of the hover current; disarmed it draws nothing.
The charge used is the integral of the current (mAh); the state of charge ``1 - used /
capacity``; the voltage falls linearly from ``full_voltage`` to ``empty_voltage`` with it, less
``I R`` (a 3S pack by default).

Swap: landed and disarmed for ``swap_after_s`` s, the battery is replaced by a full one (used
charge back to 0, as a battery monitor starts again with a new pack). Failsafe (ArduCopter's
BATT_LOW_MAH / BATT_FS_LOW_ACT, as a model): airborne with less than ``low_mah`` left, the
vehicle says ``Battery 1 is low`` (STATUSTEXT, severity CRITICAL) once and lands (``low_action
= "land"``) - what a mission flown as planned must never cause.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["BatteryModel", "SimulatedBattery"]


@dataclass(frozen=True)
class BatteryModel:
    """The battery's settings (SI units; charge in mAh).

    Attributes:
        capacity_mah: full charge, mAh (> 0).
        hover_current: current while hovering, A.
        speed_coefficient: extra current per speed squared, fraction per (m/s)^2.
        idle_fraction: armed on the ground, the fraction of the hover current drawn.
        full_voltage, empty_voltage: open-circuit voltage at full and empty, V.
        resistance: internal resistance, ohm.
        swap_after_s: landed and disarmed this long -> a full battery (< 0: never).
        low_mah: failsafe below this charge left, mAh (0: no failsafe).
        low_action: ``land`` or ``none`` (only the warning).
    """

    capacity_mah: float = 5000.0
    hover_current: float = 15.0
    speed_coefficient: float = 0.01
    idle_fraction: float = 0.1
    full_voltage: float = 12.6
    empty_voltage: float = 10.5
    resistance: float = 0.02
    swap_after_s: float = 10.0
    low_mah: float = 0.0
    low_action: str = "land"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.capacity_mah) and self.capacity_mah > 0):
            raise ValueError(f"capacity_mah must be > 0, got {self.capacity_mah}")
        for name in ("hover_current", "speed_coefficient", "idle_fraction", "resistance",
                     "low_mah"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        if not (self.full_voltage > self.empty_voltage > 0):
            raise ValueError("full_voltage must be above empty_voltage, both > 0")
        if self.low_action not in ("land", "none"):
            raise ValueError(f"low_action must be land or none, got {self.low_action!r}")

    def current(self, armed: bool, flying: bool, speed: float) -> float:
        """The current drawn, A (the law of the module docstring)."""
        if not armed:
            return 0.0
        if not flying:
            return self.idle_fraction * self.hover_current
        return self.hover_current * (1.0 + self.speed_coefficient * speed * speed)

    def endurance_s(self, speed: float = 0.0) -> float:
        """Flight time of a full battery at a constant speed, s."""
        return self.capacity_mah * 3.6 / self.current(True, True, speed)


class SimulatedBattery:
    """State of one battery (see the module docstring)."""

    def __init__(self, model: BatteryModel) -> None:
        self.model = model
        self.used_mah = 0.0
        self.energy_j = 0.0
        self.current = 0.0
        self.swaps = 0
        self.failsafe = False  # the low failsafe triggered since the last swap
        self.failsafes = 0
        self._grounded_disarmed = 0.0

    @property
    def remaining(self) -> float:
        """State of charge, fraction in [0, 1]."""
        return max(0.0, 1.0 - self.used_mah / self.model.capacity_mah)

    @property
    def left_mah(self) -> float:
        """Charge left, mAh."""
        return max(0.0, self.model.capacity_mah - self.used_mah)

    @property
    def voltage(self) -> float:
        """Terminal voltage, V."""
        m = self.model
        open_circuit = m.empty_voltage + (m.full_voltage - m.empty_voltage) * self.remaining
        return open_circuit - self.current * m.resistance

    def step(self, dt: float, *, armed: bool, flying: bool, on_ground: bool,
             speed: float) -> bool:
        """Advance ``dt`` s; True when the low failsafe triggers at this step."""
        self.current = self.model.current(armed, flying, speed)
        self.used_mah += self.current * dt / 3.6
        self.energy_j += self.current * self.voltage * dt
        if on_ground and not armed:
            self._grounded_disarmed += dt
            if 0 <= self.model.swap_after_s <= self._grounded_disarmed and self.used_mah > 0:
                self.used_mah = self.energy_j = 0.0
                self.swaps += 1
                self.failsafe = False
                self._grounded_disarmed = -math.inf  # once per landing
        else:
            self._grounded_disarmed = 0.0
        if (self.model.low_mah > 0 and not self.failsafe and armed and not on_ground
                and self.left_mah < self.model.low_mah):
            self.failsafe = True
            self.failsafes += 1
            return True
        return False
