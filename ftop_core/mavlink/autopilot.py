"""Autopilot flavours: what differs between ArduPilot (GUIDED) and PX4 (OFFBOARD).

Each flavour says which mode takes external setpoints and how to request it, how to read the
mode back from HEARTBEAT.custom_mode, how to take off, hold and land, and which parameters
limit trajectory tracking. Facts: ``shared/reference/mavlink-autopilots.md`` and the SITL
builds in ``shared/sitl`` and ``shared/px4``; the differences that matter for start-up:

- ArduPilot: setpoints are accepted in GUIDED only. GUIDED requested before the autopilot is
  ready is reverted to the initial mode, so the mode is checked in HEARTBEAT and requested
  again; take-off is a command (MAV_CMD_NAV_TAKEOFF) that must follow arming within the
  auto-disarm delay (about 10 s).
- PX4: OFFBOARD is accepted only after a setpoint stream of at least 2 Hz has run for more than
  1 s; there is no take-off command in OFFBOARD: the setpoints climb.
"""

from __future__ import annotations

from dataclasses import dataclass

from .protocol import (
    ARDUCOPTER_MODE_NAMES,
    ARDUCOPTER_MODES,
    ARDUPILOT_LIMIT_PARAMETERS,
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_PX4,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_TAKEOFF,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    PX4_AUTO_SUB_MODE_LAND,
    PX4_AUTO_SUB_MODE_LOITER,
    PX4_LIMIT_PARAMETERS,
    PX4_MAIN_MODE_AUTO,
    PX4_MAIN_MODE_OFFBOARD,
    CommandLong,
    LimitParameter,
    px4_main_mode,
    px4_mode_name,
    px4_sub_mode,
)

__all__ = [
    "AUTOPILOT_CHOICES",
    "Autopilot",
    "ARDUPILOT",
    "PX4",
    "autopilot_from_heartbeat",
    "autopilot_named",
    "arm_command",
]

AUTOPILOT_CHOICES = ("auto", "ardupilot", "px4")


@dataclass(frozen=True)
class Autopilot:
    """One autopilot flavour.

    Attributes:
        name: ``ardupilot`` or ``px4``.
        heartbeat_autopilot: its HEARTBEAT.autopilot value (MAV_AUTOPILOT).
        guided_mode: custom_mode of the mode that takes external setpoints.
        hold_mode: custom_mode of the mode the ``hold`` exit action switches to, or None when
            holding means staying in the guided mode with a position-only setpoint.
        land_mode: custom_mode of the landing mode.
        takeoff_command: True if take-off is MAV_CMD_NAV_TAKEOFF (ArduPilot); False if the
            setpoints climb (PX4 OFFBOARD).
        stream_before_mode_s: setpoint stream needed before the guided mode is accepted, s.
        limit_parameters: the parameters that limit tracking (alternatives: first one found).
    """

    name: str
    heartbeat_autopilot: int
    guided_mode: int
    hold_mode: int | None
    land_mode: int
    takeoff_command: bool
    stream_before_mode_s: float
    limit_parameters: tuple[LimitParameter, ...]

    @property
    def guided_mode_name(self) -> str:
        """Name of the guided mode (GUIDED, OFFBOARD)."""
        return self.mode_name(self.guided_mode)

    def is_guided(self, custom_mode: int) -> bool:
        """True if HEARTBEAT.custom_mode is the mode that takes external setpoints."""
        if self.name == "px4":
            return px4_main_mode(custom_mode) == PX4_MAIN_MODE_OFFBOARD
        return int(custom_mode) == self.guided_mode

    def same_mode(self, custom_mode: int, wanted: int) -> bool:
        """True if HEARTBEAT.custom_mode is the mode ``wanted`` (a custom_mode of this flavour)."""
        if self.name == "px4":
            main, sub = px4_main_mode(wanted), px4_sub_mode(wanted)
            if px4_main_mode(custom_mode) != main:
                return False
            return main != PX4_MAIN_MODE_AUTO or px4_sub_mode(custom_mode) == sub
        return int(custom_mode) == int(wanted)

    def mode_name(self, custom_mode: int) -> str:
        """Readable mode name."""
        if self.name == "px4":
            return px4_mode_name(custom_mode)
        return ARDUCOPTER_MODE_NAMES.get(int(custom_mode), f"MODE_{int(custom_mode)}")

    def set_mode_command(self, custom_mode: int) -> CommandLong:
        """MAV_CMD_DO_SET_MODE for a custom mode of this flavour."""
        if self.name == "px4":
            return CommandLong(
                MAV_CMD_DO_SET_MODE,
                (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, px4_main_mode(custom_mode),
                 px4_sub_mode(custom_mode)),
            )
        return CommandLong(MAV_CMD_DO_SET_MODE, (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode))

    def takeoff(self, altitude: float) -> CommandLong:
        """MAV_CMD_NAV_TAKEOFF to ``altitude`` m above the take-off point (ArduPilot GUIDED)."""
        if not self.takeoff_command:
            raise ValueError(f"{self.name} takes off with setpoints, not with NAV_TAKEOFF")
        return CommandLong(MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, float(altitude)))

    def limit_parameter_names(self) -> tuple[str, ...]:
        """Every parameter name to read (alternatives included)."""
        return tuple(p.name for p in self.limit_parameters)


def arm_command(arm: bool = True) -> CommandLong:
    """MAV_CMD_COMPONENT_ARM_DISARM (never forced)."""
    return CommandLong(MAV_CMD_COMPONENT_ARM_DISARM, (1.0 if arm else 0.0,))


ARDUPILOT = Autopilot(
    name="ardupilot",
    heartbeat_autopilot=MAV_AUTOPILOT_ARDUPILOTMEGA,
    guided_mode=ARDUCOPTER_MODES["GUIDED"],
    hold_mode=None,
    land_mode=ARDUCOPTER_MODES["LAND"],
    takeoff_command=True,
    stream_before_mode_s=0.0,
    limit_parameters=ARDUPILOT_LIMIT_PARAMETERS,
)

PX4 = Autopilot(
    name="px4",
    heartbeat_autopilot=MAV_AUTOPILOT_PX4,
    guided_mode=PX4_MAIN_MODE_OFFBOARD << 16,
    hold_mode=PX4_MAIN_MODE_AUTO << 16 | PX4_AUTO_SUB_MODE_LOITER << 24,
    land_mode=PX4_MAIN_MODE_AUTO << 16 | PX4_AUTO_SUB_MODE_LAND << 24,
    takeoff_command=False,
    stream_before_mode_s=1.0,
    limit_parameters=PX4_LIMIT_PARAMETERS,
)

_BY_NAME = {flavour.name: flavour for flavour in (ARDUPILOT, PX4)}
_BY_HEARTBEAT = {flavour.heartbeat_autopilot: flavour for flavour in (ARDUPILOT, PX4)}


def autopilot_named(name: str) -> Autopilot:
    """The flavour called ``ardupilot`` or ``px4``; ValueError otherwise."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ValueError(f"unknown autopilot {name!r}: expected ardupilot or px4") from None


def autopilot_from_heartbeat(heartbeat_autopilot: int) -> Autopilot | None:
    """The flavour of a HEARTBEAT.autopilot value, or None if ftop does not fly it."""
    return _BY_HEARTBEAT.get(int(heartbeat_autopilot))
