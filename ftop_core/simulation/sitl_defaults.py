"""Defaults of the simulated MAVLink vehicle (:mod:`.sitl_vehicle`) that its command line needs.

Kept apart so that building the ``ftop`` parser does not load the vehicle (and scipy's
rotations with it) for commands that never use it, e.g. ``ftop plan``.
"""

from __future__ import annotations

__all__ = ["DEFAULT_HOME", "FLAVOURS"]

#: The autopilot behaviours sitl_vehicle imitates.
FLAVOURS = ("ardupilot", "px4")
#: ArduPilot's SITL default location (CMAC, Canberra): lat, lon (deg), altitude (m AMSL).
DEFAULT_HOME = (-35.363261, 149.165230, 584.0)
