"""The links of a zoned tour: straight where they can be, corridor splines where they bend.

Link k of a :class:`.tour.TourGeometry` made by :func:`.tour.path_tour_geometry` is straight
(``links[k] is None``: flown as today, a line at constant speed) or a free polyline around
the zones, flown as the fastest :func:`.corridor_spline.fastest_corridor_spline` through the
cells of :func:`.corridor.corridor_cells`, entered and left at the link's speed. Durations
are cached per (link, speed). Units: m, s, m/s.
"""

from __future__ import annotations

import numpy as np

from ..errors import PlanningError
from .corridor import Cell, corridor_cells
from .corridor_spline import CorridorSpline, fastest_corridor_spline
from .free_space import FreeSpace
from .region import Limits
from .tour import TourGeometry

__all__ = ["Detours", "LinkTooFast"]


class LinkTooFast(PlanningError):
    """Bent link ``link`` (visit order) has no feasible spline at its speed."""

    def __init__(self, link: int, reason: str) -> None:
        super().__init__(f"link {link} around the zones: {reason}")
        self.link = link
        self.reason = reason

    def __reduce__(self) -> tuple:
        return (type(self), (self.link, self.reason))


class Detours:
    """Corridor splines of the bent links of ``geometry`` (cached by link and speed)."""

    def __init__(self, geometry: TourGeometry, space: FreeSpace, limits: Limits,
                 knot_spacing: float) -> None:
        self.geometry, self.limits, self.knot_spacing = geometry, limits, knot_spacing
        reach = 2.0 * limits.v_max ** 2 / limits.a_max + 10.0
        self.cells: dict[int, list[Cell]] = {}
        for k, line in enumerate(geometry.links):
            if line is not None:
                self.cells[k] = corridor_cells(line, space, reach)
        self._cache: dict[tuple[int, float], CorridorSpline] = {}
        self.solves = 0
        self.solve_time_s = 0.0

    @property
    def bent(self) -> list[int]:
        """Links (visit order) that bend around a zone."""
        return sorted(self.cells)

    def spline(self, k: int, speed: float) -> CorridorSpline:
        """The fastest corridor spline of bent link ``k`` entered and left at ``speed`` m/s."""
        key = (k, float(speed))
        if key not in self._cache:
            line = self.geometry.links[k]
            assert line is not None
            n = self.geometry.n
            try:
                found = fastest_corridor_spline(
                    line, self.cells[k], speed, self.geometry.exit_direction[k],
                    self.geometry.entry_direction[(k + 1) % n], self.limits, self.knot_spacing)
            except ValueError as error:
                raise LinkTooFast(k, str(error)) from None
            self.solves += found.solves
            self.solve_time_s += found.solve_time_s
            self._cache[key] = found
        return self._cache[key]

    def travel(self, speeds: np.ndarray) -> float:
        """Time on all links (s): straight ones at their speed, bent ones as splines."""
        total = 0.0
        for k in range(self.geometry.n):
            if k in self.cells:
                total += self.spline(k, float(speeds[k])).duration
            else:
                total += float(self.geometry.link_length[k]) / float(speeds[k])
        return total
