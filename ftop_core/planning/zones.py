"""Geofence and keep-out zones of a problem (data only; geometry in :mod:`.free_space`).

Positions are metres in the problem's local ENU frame (x east, y north); altitudes metres up.

- :class:`Fence`: the polygon the vehicle must stay inside, optional altitude limits.
- :class:`KeepOut`: a place never to cross: a polygon, or a circle (centre and radius).
- :class:`Zones`: both, and ``clearance_m``, the distance kept from every boundary.

Default clearance (:data:`DEFAULT_CLEARANCE_M`, 2 m): twice the horizontal tracking error a
flight is accepted with (:class:`ftop_core.evaluation.mission.MissionCriteria` ``tracking_rms``
1 m): a vehicle that tracks as well as an accepted flight stays off a boundary by two standard
deviations of its tracking error. It is also 20 times the smallest observation radius (0.1 m,
``RANGES["radius"]``, the position error below which a disc is no longer resolved).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["DEFAULT_CLEARANCE_M", "Fence", "KeepOut", "Zones"]

#: Distance kept from every zone boundary when the problem gives none, m (module docstring).
DEFAULT_CLEARANCE_M = 2.0


@dataclass(frozen=True)
class Fence:
    """The area to stay inside: a simple polygon (x-y vertices, m) and optional altitudes (m)."""

    polygon: tuple[tuple[float, float], ...]
    altitude_min: float | None = None
    altitude_max: float | None = None


@dataclass(frozen=True)
class KeepOut:
    """A place never to cross: ``polygon`` (simple, x-y vertices, m) or ``center`` + ``radius``."""

    id: str
    polygon: tuple[tuple[float, float], ...] | None = None
    center: tuple[float, float] | None = None
    radius: float | None = None

    @property
    def is_circle(self) -> bool:
        """True for the circle form."""
        return self.polygon is None


@dataclass(frozen=True)
class Zones:
    """Fence (or None), keep-out zones and the clearance kept from all of them (m)."""

    fence: Fence | None = None
    keep_out: tuple[KeepOut, ...] = ()
    clearance_m: float = DEFAULT_CLEARANCE_M
