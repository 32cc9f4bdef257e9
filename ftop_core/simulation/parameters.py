"""Autopilot parameters of the simulated vehicle: names, units, defaults, ranges.

The names and defaults are those of the real autopilots' SITL builds (read over MAVLink from
ArduCopter V4.8.0-dev and PX4 v1.16.0): a tracker that reads WP_SPD or MPC_XY_VEL_MAX gets the
same answer from ftop's stand-in as from the autopilot. Only the parameters the stand-in uses
are listed; the real ones have about 1400 (ArduCopter) and 900 (PX4).

A value is accepted when it is finite and inside the parameter's range; otherwise the table is
left unchanged and the reason is returned (a vehicle answers a refused PARAM_SET with the old
value, which is how a ground station sees the refusal). The real ArduCopter accepts any value
(WP_SPD = 70000 was taken); the ranges here keep the simulation physical.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

__all__ = [
    "PARAM_TYPE_INT8",
    "PARAM_TYPE_INT32",
    "PARAM_TYPE_REAL32",
    "ParameterSpec",
    "ParameterTable",
    "ARDUCOPTER_PARAMETERS",
    "PX4_PARAMETERS",
]

#: MAV_PARAM_TYPE values used here.
PARAM_TYPE_INT8 = 2
PARAM_TYPE_INT16 = 4
PARAM_TYPE_INT32 = 6
PARAM_TYPE_REAL32 = 9


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter: its MAVLink id, default, MAV_PARAM_TYPE, inclusive range, meaning."""

    name: str
    default: float
    param_type: int
    minimum: float
    maximum: float
    description: str

    @property
    def is_integer(self) -> bool:
        """Whether the MAVLink type is an integer one."""
        return self.param_type != PARAM_TYPE_REAL32


class ParameterTable:
    """Current values of a fixed, ordered set of parameters (order = PARAM_VALUE index)."""

    def __init__(self, specs: Iterable[ParameterSpec],
                 overrides: Mapping[str, float] | None = None):
        self._specs = {spec.name: spec for spec in specs}
        self._order = tuple(self._specs)
        self._values = {name: float(spec.default) for name, spec in self._specs.items()}
        for name, value in (overrides or {}).items():
            reason = self.set(name, value)
            if reason is not None:
                raise ValueError(reason)

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names in index order."""
        return self._order

    def __contains__(self, name: object) -> bool:
        return name in self._specs

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def __len__(self) -> int:
        return len(self._order)

    def spec(self, name: str) -> ParameterSpec:
        """The specification of ``name``."""
        return self._specs[name]

    def index(self, name: str) -> int:
        """The PARAM_VALUE index of ``name``."""
        return self._order.index(name)

    def set(self, name: str, value: float) -> str | None:
        """Set ``name`` to ``value``; None when accepted, else why not (nothing changes)."""
        if name not in self._specs:
            close = difflib.get_close_matches(name, self._order, n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            return f"unknown parameter {name!r}{hint}"
        spec = self._specs[name]
        try:
            number = float(value)
        except (TypeError, ValueError):
            return f"{name}: not a number: {value!r}"
        if not math.isfinite(number):
            return f"{name}: must be finite, got {number}"
        if spec.is_integer:
            number = float(round(number))
        if not spec.minimum <= number <= spec.maximum:
            return (f"{name}: {number:g} outside [{spec.minimum:g}, {spec.maximum:g}] "
                    f"({spec.description})")
        self._values[name] = number
        return None


def _real(name: str, default: float, minimum: float, maximum: float,
          description: str) -> ParameterSpec:
    return ParameterSpec(name, default, PARAM_TYPE_REAL32, minimum, maximum, description)


#: ArduCopter 4.8-dev names and units (the released 4.x names WPNAV_SPEED, WPNAV_ACCEL,
#: ANGLE_MAX, PSC_JERK_XY do not exist in this version, so the stand-in does not answer them).
ARDUCOPTER_PARAMETERS: tuple[ParameterSpec, ...] = (
    _real("WP_SPD", 10.0, 0.1, 50.0,
          "m/s: horizontal speed limit of GUIDED position corrections (latched at a sub-mode "
          "start)"),
    _real("WP_ACC", 2.5, 0.1, 20.0,
          "m/s^2: horizontal acceleration limit of GUIDED corrections (latched)"),
    _real("ATC_ANGLE_MAX", 30.0, 10.0, 80.0, "deg: lean-angle limit, acts at once"),
    _real("PSC_JERK_NE", 5.0, 0.5, 100.0,
          "m/s^3: horizontal jerk limit of the input shaping (latched)"),
    _real("GUID_TIMEOUT", 3.0, 0.1, 5.0,
          "s: no new GUIDED setpoint for this long -> velocity/acceleration targets zeroed"),
    _real("WP_SPD_UP", 2.5, 0.1, 10.0, "m/s: climb-rate limit (takeoff, corrections)"),
    _real("WP_SPD_DN", 1.5, 0.1, 10.0, "m/s: descent-rate limit; LAND speed above LAND_ALT_LOW_M"),
    _real("WP_ACC_Z", 1.0, 0.1, 10.0, "m/s^2: vertical acceleration limit"),
    _real("PSC_JERK_D", 5.0, 0.5, 50.0, "m/s^3: vertical jerk limit"),
    _real("LAND_SPD_MS", 0.5, 0.3, 5.0, "m/s: final descent speed of LAND"),
    _real("LAND_ALT_LOW_M", 10.0, 0.0, 100.0, "m: below this LAND descends at LAND_SPD_MS"),
    _real("RTL_ALT_M", 15.0, 0.0, 300.0, "m: RTL climbs to this altitude first"),
    ParameterSpec("DISARM_DELAY", 10.0, PARAM_TYPE_INT8, 0.0, 127.0,
                  "s: armed on the ground this long without taking off -> disarmed (0: never)"),
    ParameterSpec("WP_YAW_BEHAVIOR", 2.0, PARAM_TYPE_INT8, 0.0, 3.0,
                  "yaw when a setpoint gives none: 0 keep heading, 1-3 face the direction of "
                  "travel"),
)

#: PX4 v1.16 names (SI units, angles in degrees). PX4 sends integer parameters bytewise.
PX4_PARAMETERS: tuple[ParameterSpec, ...] = (
    _real("MPC_XY_VEL_MAX", 12.0, 0.0, 50.0, "m/s: horizontal speed limit"),
    _real("MPC_ACC_HOR_MAX", 5.0, 2.0, 15.0,
          "m/s^2: horizontal acceleration limit of position control (not applied to OFFBOARD "
          "setpoints)"),
    _real("MPC_TILTMAX_AIR", 45.0, 20.0, 89.0, "deg: tilt limit"),
    _real("MPC_JERK_MAX", 8.0, 0.5, 500.0,
          "m/s^3: jerk limit of manual position control (not applied to OFFBOARD setpoints)"),
    _real("COM_OF_LOSS_T", 1.0, 0.0, 60.0,
          "s: OFFBOARD setpoint stream lost this long -> failsafe (Position mode)"),
    _real("MPC_Z_VEL_MAX_UP", 3.0, 0.5, 8.0, "m/s: climb-rate limit"),
    _real("MPC_Z_VEL_MAX_DN", 1.5, 0.5, 4.0, "m/s: descent-rate limit"),
    _real("MPC_LAND_SPEED", 0.7, 0.6, 2.0, "m/s: landing descent speed"),
    _real("MIS_TAKEOFF_ALT", 2.5, 0.0, 100.0, "m: default takeoff altitude"),
    _real("COM_DISARM_PRFLT", 10.0, -1.0, 20.0,
          "s: armed on the ground this long without taking off -> disarmed (< 0: never)"),
    ParameterSpec("COM_OBL_RC_ACT", 0.0, PARAM_TYPE_INT32, 0.0, 0.0,
                  "failsafe on OFFBOARD loss: 0 Position mode (the only one simulated)"),
)
