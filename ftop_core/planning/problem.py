"""The monitoring problem: POIs with noise parameters, vehicle limits and the sampling rate.

Positions are metres in a local ENU frame (x east, y north, z up). A POI is observed when the
vehicle's x-y distance to it is at most its observation radius (a disc in the x-y plane, Sec.
3.3, Eq. 10). The vehicle flies at the constant ``altitude`` of the vehicle section.

YAML format (keys are a contract; unknown keys are rejected)::

    sampling: {rate_hz: 1.0}
    vehicle: {v_max: 16.0, a_max: 17.3, altitude: 20.0}   # j_max optional
    pois:
      - {id: p0, position: [12.0, 40.0, 20.0], radius: 10.0, process_noise: 0.53,
         measurement_noise: 40.0}

Endurance (optional, :class:`Endurance`: sorties of a battery each, see
:mod:`ftop_core.planning.sorties`): ``vehicle.endurance_s`` (usable flight time on a full
battery, s), ``vehicle.reserve`` (fraction of it kept for the unexpected, default 0.2) and a
top-level ``base: {position: [x, y, z], turnaround_s: 120}`` (the pad, and the time from arriving
above it to leaving it again: descent, landing, battery swap or charge, take-off, climb).

Zones (optional, :mod:`ftop_core.planning.zones`): ``fence: {polygon: [[x, y], ...],
altitude_min: .., altitude_max: ..}`` (the area to stay inside; altitudes optional),
``keep_out: [{id: .., polygon: [[x, y], ...]} | {id: .., center: [x, y], radius: ..}, ...]``
(places never to cross) and ``clearance_m`` (distance kept from every boundary, default
:data:`.zones.DEFAULT_CLEARANCE_M`). Polygons must be simple (no edge crosses another); a POI
disc wholly outside the fence or wholly inside a keep-out is refused (naming it and by how
much), and so is one of which no free disc of 0.1 m is left at the clearance; a disc partly
covered is planned in its largest free disc (:meth:`.free_space.FreeSpace.free_disc`).

Fleet (optional, :class:`Fleet`: several vehicles share the POIs, see
:mod:`ftop_core.planning.fleet`)::

    fleet:
      min_separation_m: 10        # closest two vehicles may come (3-D), default 10 m
      strategy: auto              # auto (the better of both), partition or shared
      vehicles:
        - {id: uav1, namespace: /uav1, start: [0, 0, 20]}          # start or base, optional
        - {id: uav2, namespace: /uav2, base: [5, 0, 0], v_max: 12, altitude: 35}

Per vehicle ``v_max``, ``a_max``, ``j_max`` and ``altitude`` (its layer) override the
``vehicle`` section; ``namespace`` defaults to ``/<id>``. ``fleet`` may also be just the list of
vehicles. A fleet does not combine with an endurance (sorties) yet.

Loading validates everything before returning; on any error a :class:`ProblemError` names the
field (and the POI) and nothing is returned half-loaded. Files are read by
:func:`ftop_core.yamlio.read_yaml_file` (bounded size, depth, alias expansion and time; YAML 1.2
numbers such as ``1e-3``; duplicate keys refused), and an error in a file starts with
``<file>:<line>:`` where a line applies.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..fileio import write_text_atomic
from ..yamlio import YamlLimits, read_yaml_file, reads_back_as_string, short_repr
from . import geometry2d as g2
from .spatial import ball_pairs
from .zones import DEFAULT_CLEARANCE_M, Fence, KeepOut, Zones

__all__ = [
    "DEFAULT_RESERVE",
    "Endurance",
    "ProblemError",
    "Poi",
    "Vehicle",
    "Problem",
    "problem_from_dict",
    "zones_from_dict",
    "check_problem",
    "RANGES",
    "Range",
    "problem_to_dict",
    "load_problem",
    "save_problem",
    "dump_problem_yaml",
    "DEFAULT_MIN_SEPARATION",
    "FLEET_STRATEGIES",
    "Fleet",
    "FleetVehicle",
    "check_fleet",
    "default_fleet",
]

TOP_KEYS = ("sampling", "vehicle", "pois")
OPTIONAL_TOP_KEYS = ("base", "fence", "keep_out", "clearance_m", "fleet")
FENCE_KEYS = ("polygon", "altitude_min", "altitude_max")
KEEP_OUT_KEYS = ("id", "polygon", "center", "radius")
FLEET_KEYS = ("vehicles", "min_separation_m", "strategy")
FLEET_VEHICLE_KEYS = ("id", "namespace", "start", "base", "v_max", "a_max", "j_max", "altitude")
#: How a fleet shares the POIs: "auto" plans both and keeps the lower worst bound.
FLEET_STRATEGIES = ("auto", "partition", "shared")
#: Closest distance two vehicles of a fleet may come when none is given, m.
DEFAULT_MIN_SEPARATION = 10.0
#: A ROS 2 namespace: absolute or relative tokens of letters, digits and underscores.
_NAMESPACE = re.compile(r"^/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$")
SAMPLING_KEYS = ("rate_hz",)
VEHICLE_KEYS = ("v_max", "a_max", "altitude", "j_max", "endurance_s", "reserve")
BASE_KEYS = ("position", "turnaround_s")
#: Fraction of the endurance kept for the unexpected when the problem gives none.
DEFAULT_RESERVE = 0.2
VEHICLE_REQUIRED = ("v_max", "a_max", "altitude")
POI_KEYS = ("id", "position", "radius", "process_noise", "measurement_noise")

#: Bounds of a problem file: 4 MiB is some 40 000 POIs; parsing it takes seconds.
PROBLEM_FILE_LIMITS = YamlLimits(max_bytes=4 * 1024 * 1024, max_depth=32, max_nodes=1_000_000)


@dataclass(frozen=True)
class Range:
    """Accepted closed range of a problem value, its unit and why it is bounded."""

    low: float
    high: float
    unit: str
    why: str

    def describe(self) -> str:
        """``"0.1 to 100 m/s"``."""
        unit = f" {self.unit}" if self.unit else ""
        return f"{self.low:g} to {self.high:g}{unit}"


_FRAME = ("a local ENU tangent plane is 0.8 km above the Earth's surface 100 km from its "
          "origin")
_NOISE = ("variances are in the squared units of the monitored quantity and only their "
          "ratios matter (scaling every w and v by c scales the bound by c): choose units that "
          "keep them in range")
#: Accepted ranges of the values of a problem (validation refuses anything outside, naming
#: the field, the POI, the range and the reason). Every planning stage is safe for all of it.
RANGES: dict[str, Range] = {
    "horizontal_position": Range(-1e5, 1e5, "m", _FRAME),
    "vertical_position": Range(-1e4, 1e4, "m", "no multirotor flies 10 km above or below "
                               "its frame's origin"),
    "radius": Range(0.1, 1e4, "m", "below 0.1 m a multirotor's position error exceeds the "
                    "disc; above 10 km a footprint is no disc in a flat frame"),
    "process_noise": Range(1e-12, 1e12, "/s", _NOISE),
    "measurement_noise": Range(1e-12, 1e12, "", _NOISE),
    "noise_ratio": Range(1e-6, 1e8, "", "v f_s / w is how many samples of process noise one "
                         "measurement is worth: below 1e-6 a measurement is exact, above 1e8 "
                         "a POI needs more than 10 000 observations per loop before they "
                         "count (and the filter's closed form loses precision beyond both)"),
    "rate_hz": Range(1e-3, 1e3, "Hz", "a sensor sampling once per 1000 s to 1000 times a "
                     "second; faster rates make loops of millions of samples"),
    "v_max": Range(0.1, 100.0, "m/s", "multirotor speeds; slower plans loops of days"),
    "a_max": Range(0.1, 100.0, "m/s^2", "up to about 10 g"),
    "j_max": Range(0.1, 1e4, "m/s^3", "multirotor jerk limits"),
    "altitude": Range(-1e4, 1e4, "m", "no multirotor flies 10 km above or below its frame's "
                      "origin"),
    "poi_count": Range(2, 100_000, "POIs", "planning time and memory grow linearly (about "
                       "5 ms and 0.3 MB per POI): split larger areas between vehicles"),
    "endurance_s": Range(10.0, 1e6, "s", "a multirotor battery lasts minutes, a tethered or "
                         "solar vehicle days; below 10 s no sortie leaves the base"),
    "reserve": Range(0.0, 0.9, "", "the fraction of the endurance never planned; 0.9 leaves "
                     "a tenth of the battery for flying"),
    "turnaround_s": Range(0.0, 1e5, "s", "landing, a battery swap or a charge and take-off "
                          "take seconds to hours"),
    "clearance_m": Range(0.01, 1e3, "m", "the distance kept from every zone boundary: 0 would "
                         "let the vehicle graze it, beyond 1 km no site is left"),
    "zone_vertices": Range(3, 200, "vertices", "the visibility graph grows with the square of "
                           "the vertices: simplify the outline"),
    "keep_out_count": Range(0, 200, "zones", "the visibility graph grows with the square of "
                            "the vertices: merge nearby zones"),
    "vehicle_count": Range(1, 64, "vehicles", "each vehicle's plan is made and checked "
                           "against every other's; beyond 64 split the field into fleets"),
    "min_separation_m": Range(0.0, 1e3, "m", "0 checks nothing; more than 1 km keeps "
                              "vehicles of one field apart"),
}


class ProblemError(ValueError):
    """Invalid problem description; the message names the offending field and POI."""


@dataclass(frozen=True)
class Poi:
    """A point of interest.

    Attributes:
        id: unique name.
        position: (x, y, z) in metres, ENU.
        radius: observation radius r_i in metres (x-y distance).
        process_noise: w_i, variance growth rate per second (Eq. 2, W = diag(w)).
        measurement_noise: v_i, measurement noise variance (Eq. 9).
    """

    id: str
    position: tuple[float, float, float]
    radius: float
    process_noise: float
    measurement_noise: float


@dataclass(frozen=True)
class Vehicle:
    """Vehicle limits: speed (m/s), acceleration (m/s^2), optional jerk (m/s^3), altitude (m)."""

    v_max: float
    a_max: float
    altitude: float
    j_max: float | None = None


@dataclass(frozen=True)
class Endurance:
    """One battery's flight, and the base where batteries are swapped (SI units, ENU).

    Attributes:
        endurance_s: usable flight time on a full battery, s (from leaving the base's hover
            point at the flight altitude to being back there; the reserve covers landing,
            take-off and the unexpected).
        reserve: fraction of ``endurance_s`` never planned (0 <= reserve < 1).
        base: (x, y, z) of the pad, metres ENU.
        turnaround_s: from arriving above the base at the flight altitude to leaving it again
            with a fresh battery (descent, landing, swap or charge, take-off, climb), s.
    """

    endurance_s: float
    reserve: float
    base: tuple[float, float, float]
    turnaround_s: float

    @property
    def usable_s(self) -> float:
        """Flight time a sortie may plan, s: ``endurance_s (1 - reserve)``."""
        return self.endurance_s * (1.0 - self.reserve)


@dataclass(frozen=True)
class FleetVehicle:
    """One vehicle of a fleet (SI units, ENU).

    Attributes:
        id: unique name (``uav1``).
        namespace: ROS 2 namespace of its topics (``/uav1``).
        start: (x, y, z) where it is before the mission (m), if given.
        base: (x, y, z) of its pad (m), if given (``start`` or ``base``, not both).
        v_max, a_max, j_max, altitude: its own limits and flight altitude (its layer); None:
            the problem's ``vehicle`` section.
    """

    id: str
    namespace: str
    start: tuple[float, float, float] | None = None
    base: tuple[float, float, float] | None = None
    v_max: float | None = None
    a_max: float | None = None
    j_max: float | None = None
    altitude: float | None = None

    def limits(self, default: Vehicle) -> Vehicle:
        """Its :class:`Vehicle`: its own values where given, else ``default``'s."""
        return Vehicle(
            v_max=default.v_max if self.v_max is None else self.v_max,
            a_max=default.a_max if self.a_max is None else self.a_max,
            altitude=default.altitude if self.altitude is None else self.altitude,
            j_max=default.j_max if self.j_max is None else self.j_max,
        )

    @property
    def home(self) -> tuple[float, float, float] | None:
        """Where it comes from: ``start``, else ``base``, else None (m, ENU)."""
        return self.start if self.start is not None else self.base


@dataclass(frozen=True)
class Fleet:
    """Vehicles that monitor the POIs together.

    Attributes:
        vehicles: at least one, ids and namespaces unique.
        min_separation_m: no two vehicles closer than this (3-D distance, m) at any instant.
        strategy: one of :data:`FLEET_STRATEGIES`.
    """

    vehicles: tuple[FleetVehicle, ...]
    min_separation_m: float = DEFAULT_MIN_SEPARATION
    strategy: str = "auto"


def default_fleet(count: int, min_separation_m: float = DEFAULT_MIN_SEPARATION,
                  strategy: str = "auto") -> Fleet:
    """``count`` vehicles ``uav1..uavK`` in namespaces ``/uav1..`` (``ftop plan --vehicles K``)."""
    return Fleet(tuple(FleetVehicle(f"uav{k}", f"/uav{k}") for k in range(1, count + 1)),
                 min_separation_m, strategy)


@dataclass(frozen=True)
class Problem:
    """POIs, vehicle limits and sampling rate f_s (Hz) of one monitoring mission.

    ``endurance``: sorties of one battery each from a base (None: one continuous loop).
    ``zones``: geofence and keep-out zones (None: the whole plane is free).
    ``fleet``: several vehicles (None: one, the ``vehicle`` section).
    """

    pois: tuple[Poi, ...]
    vehicle: Vehicle
    sampling_rate: float
    endurance: Endurance | None = None
    zones: Zones | None = None
    fleet: Fleet | None = None

    @property
    def ids(self) -> list[str]:
        """POI ids in file order."""
        return [p.id for p in self.pois]

    @property
    def centres_xy(self) -> np.ndarray:
        """(N, 2) x-y positions of the POIs, metres ENU."""
        return np.array([p.position[:2] for p in self.pois], dtype=float)

    @property
    def positions(self) -> np.ndarray:
        """(N, 3) positions of the POIs, metres ENU."""
        return np.array([p.position for p in self.pois], dtype=float)

    @property
    def radii(self) -> np.ndarray:
        """(N,) observation radii, metres."""
        return np.array([p.radius for p in self.pois], dtype=float)

    @property
    def process_noise(self) -> np.ndarray:
        """(N,) w_i, variance per second."""
        return np.array([p.process_noise for p in self.pois], dtype=float)

    @property
    def measurement_noise(self) -> np.ndarray:
        """(N,) v_i, variance."""
        return np.array([p.measurement_noise for p in self.pois], dtype=float)


# ----------------------------------------------------------------------------- validation


def _check_keys(section: Mapping[str, Any], allowed: Sequence[str], where: str) -> None:
    for key in section:
        if key not in allowed:
            close = difflib.get_close_matches(str(key)[:100], allowed, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise ProblemError(
                f"{where}: unknown key {short_repr(str(key))}{hint}; "
                f"allowed keys: {', '.join(allowed)}"
            )


def _kind(value: Any) -> str:
    """What a value is, for messages: ``null``, ``a list``, ``text 'abc'``, ``the number 3``."""
    if value is None:
        return "null (nothing)"
    if isinstance(value, Mapping):
        return "a mapping"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)}"
    if isinstance(value, str):
        return f"text {short_repr(value)}"
    if isinstance(value, bool):
        return f"{value}".lower()
    if isinstance(value, (int, float)):
        return f"the number {short_repr(value)}"
    return type(value).__name__


def _mapping(value: Any, where: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ProblemError(f"{where}: expected a mapping, got {_kind(value)}")
    return value


def _number(value: Any, where: str, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProblemError(f"{where}: expected a number, got {_kind(value)}")
    try:
        number = float(value)
    except OverflowError:
        raise ProblemError(f"{where}: {short_repr(value)} is too large for a number") from None
    if not math.isfinite(number):
        raise ProblemError(f"{where}: must be finite, got {short_repr(value)}")
    if positive and number <= 0:
        raise ProblemError(f"{where}: must be > 0, got {short_repr(value)}")
    return number


def _in_range(value: float, name: str, where: str) -> None:
    """Refuse ``value`` outside ``RANGES[name]``, naming the range and why."""
    accepted = RANGES[name]
    if not accepted.low <= value <= accepted.high:
        unit = f" {accepted.unit}" if accepted.unit else ""
        raise ProblemError(
            f"{where}: {value:.6g}{unit} is outside the accepted range "
            f"{accepted.describe()} ({accepted.why})"
        )


def check_problem(problem: Problem) -> None:
    """Refuse a problem that :func:`ftop_core.planning.plan.plan` cannot plan.

    Every value must be in :data:`RANGES` (and finite), the ids unique and non-empty, the
    regions disjoint (discs may touch). Raises :class:`ProblemError` naming the field, the POI,
    the accepted range and why. :func:`problem_from_dict` calls it; so does ``plan()`` (for
    problems built in code, e.g. from ROS messages).
    """
    count = len(problem.pois)
    if count < 2:
        raise ProblemError(f"pois: at least 2 POIs are needed, got {count}")
    _in_range(count, "poi_count", "pois")
    rate = problem.sampling_rate
    _in_range(_finite(rate, "sampling.rate_hz"), "rate_hz", "sampling.rate_hz")
    vehicle = problem.vehicle
    for name in ("v_max", "a_max", "altitude"):
        _in_range(_finite(getattr(vehicle, name), f"vehicle.{name}"), name, f"vehicle.{name}")
    if vehicle.j_max is not None:
        _in_range(_finite(vehicle.j_max, "vehicle.j_max"), "j_max", "vehicle.j_max")
    if problem.endurance is not None:
        _check_endurance(problem.endurance)
    if problem.fleet is not None:
        check_fleet(problem.fleet)
        if problem.endurance is not None:
            raise ProblemError("fleet: a fleet with an endurance (sorties from a base) is not "
                               "supported yet: remove vehicle.endurance_s and base, or fleet")
    seen: dict[str, int] = {}
    for index, poi in enumerate(problem.pois):
        where = f"pois[{index}] (id {short_repr(poi.id)})"
        if not isinstance(poi.id, str) or poi.id == "":
            raise ProblemError(f"pois[{index}].id: expected a non-empty string, got "
                               f"{short_repr(poi.id)}")
        if poi.id in seen:
            raise ProblemError(
                f"pois[{index}]: duplicate id {short_repr(poi.id)} (also pois[{seen[poi.id]}])")
        seen[poi.id] = index
        if len(poi.position) != 3:
            raise ProblemError(f"{where}.position: expected [x, y, z] in metres")
        for k, coordinate in enumerate(poi.position):
            field_name = f"{where}.position[{k}]"
            _in_range(_finite(coordinate, field_name),
                      "horizontal_position" if k < 2 else "vertical_position", field_name)
        _in_range(_finite(poi.radius, f"{where}.radius"), "radius", f"{where}.radius")
        w = _finite(poi.process_noise, f"{where}.process_noise")
        v = _finite(poi.measurement_noise, f"{where}.measurement_noise")
        _in_range(w, "process_noise", f"{where}.process_noise")
        _in_range(v, "measurement_noise", f"{where}.measurement_noise")
        _in_range(v * rate / w, "noise_ratio",
                  f"{where}: measurement_noise * rate_hz / process_noise")
    _check_overlaps(problem.pois)
    if problem.zones is not None:
        _check_zones(problem)


def _check_endurance(endurance: Endurance) -> None:
    _in_range(_finite(endurance.endurance_s, "vehicle.endurance_s"), "endurance_s",
              "vehicle.endurance_s")
    _in_range(_finite(endurance.reserve, "vehicle.reserve"), "reserve", "vehicle.reserve")
    if len(endurance.base) != 3:
        raise ProblemError("base.position: expected [x, y, z] in metres")
    for k, coordinate in enumerate(endurance.base):
        where = f"base.position[{k}]"
        _in_range(_finite(coordinate, where),
                  "horizontal_position" if k < 2 else "vertical_position", where)
    _in_range(_finite(endurance.turnaround_s, "base.turnaround_s"), "turnaround_s",
              "base.turnaround_s")


# ----------------------------------------------------------------------------- zones


def _check_polygon(polygon: Sequence[Sequence[float]], where: str) -> np.ndarray:
    """Vertex count, coordinates in range, simple (no two edges meet), non-zero area."""
    count = len(polygon)
    _in_range(count, "zone_vertices", where)
    for k, vertex in enumerate(polygon):
        if len(vertex) != 2:
            raise ProblemError(f"{where}[{k}]: expected [x, y] in metres")
        for axis, value in enumerate(vertex):
            name = f"{where}[{k}][{axis}]"
            _in_range(_finite(value, name), "horizontal_position", name)
    points = np.array(polygon, dtype=float)
    crossing = g2.first_self_intersection(points)
    if crossing is not None:
        i, j, point = crossing
        raise ProblemError(
            f"{where}: not a simple polygon: edge {i} ({i} -> {(i + 1) % count}) and edge {j} "
            f"({j} -> {(j + 1) % count}) meet at ({point[0]:.3f}, {point[1]:.3f}) m")
    if abs(g2.signed_area(points)) <= 1e-12 * max(1.0, float(np.max(np.abs(points)))) ** 2:
        raise ProblemError(f"{where}: the polygon has no area")
    return points


def _check_zones(problem: Problem) -> None:
    """Zones: values in range, simple polygons, POI discs that keep something free."""
    from .free_space import FreeSpace

    zones = problem.zones
    assert zones is not None
    _in_range(_finite(zones.clearance_m, "clearance_m"), "clearance_m", "clearance_m")
    if problem.endurance is not None:
        raise ProblemError("base: sorties with fence or keep_out zones are not planned yet (the "
                           "flights to and from the base would ignore the zones)")
    fence_points = None
    if zones.fence is not None:
        fence_points = _check_polygon(zones.fence.polygon, "fence.polygon")
        low, high = zones.fence.altitude_min, zones.fence.altitude_max
        for name, value in (("altitude_min", low), ("altitude_max", high)):
            if value is not None:
                _in_range(_finite(value, f"fence.{name}"), "altitude", f"fence.{name}")
        if low is not None and high is not None and not low < high:
            raise ProblemError(f"fence: altitude_min {low:g} m must be below altitude_max "
                               f"{high:g} m")
        altitude = problem.vehicle.altitude
        if low is not None and altitude < low:
            raise ProblemError(f"vehicle.altitude: {altitude:g} m is below fence.altitude_min "
                               f"{low:g} m by {low - altitude:.3f} m")
        if high is not None and altitude > high:
            raise ProblemError(f"vehicle.altitude: {altitude:g} m is above fence.altitude_max "
                               f"{high:g} m by {altitude - high:.3f} m")
    _in_range(len(zones.keep_out), "keep_out_count", "keep_out")
    shapes: list[tuple[str, np.ndarray | None, tuple[float, float] | None, float]] = []
    seen: dict[str, int] = {}
    for k, zone in enumerate(zones.keep_out):
        if not isinstance(zone.id, str) or zone.id == "":
            raise ProblemError(f"keep_out[{k}].id: expected a non-empty string, got "
                               f"{short_repr(zone.id)}")
        where = f"keep_out[{k}] (id {short_repr(zone.id)})"
        if zone.id in seen:
            raise ProblemError(f"keep_out[{k}]: duplicate id {short_repr(zone.id)} (also "
                               f"keep_out[{seen[zone.id]}])")
        seen[zone.id] = k
        if (zone.polygon is None) == (zone.center is None):
            raise ProblemError(f"{where}: give either polygon or center and radius")
        if zone.polygon is not None:
            if zone.radius is not None:
                raise ProblemError(f"{where}.radius: only with center (a circle zone)")
            shapes.append((zone.id, _check_polygon(zone.polygon, f"{where}.polygon"), None, 0.0))
        else:
            assert zone.center is not None
            if len(zone.center) != 2:
                raise ProblemError(f"{where}.center: expected [x, y] in metres")
            for axis, value in enumerate(zone.center):
                name = f"{where}.center[{axis}]"
                _in_range(_finite(value, name), "horizontal_position", name)
            if zone.radius is None:
                raise ProblemError(f"{where}: missing key 'radius' (a circle zone)")
            _in_range(_finite(zone.radius, f"{where}.radius"), "radius", f"{where}.radius")
            shapes.append((zone.id, None, zone.center, float(zone.radius)))
    space: FreeSpace | None = None
    for index, poi in enumerate(problem.pois):
        where = f"pois[{index}] (id {short_repr(poi.id)})"
        centre = np.array(poi.position[:2], dtype=float)
        r = poi.radius
        if fence_points is not None and not g2.point_in_polygon(centre[None], fence_points)[0]:
            gap = float(g2.distance_to_segments(centre[None], *g2.polygon_edges(fence_points))[0])
            if gap >= r:
                raise ProblemError(f"{where}: the observation disc lies wholly outside the "
                                   f"fence: its nearest point is {gap - r:.3f} m outside")
        for k, (zone_id, polygon, circle_centre, circle_radius) in enumerate(shapes):
            if polygon is not None:
                inside = bool(g2.point_in_polygon(centre[None], polygon)[0])
                depth = float(g2.distance_to_segments(centre[None],
                                                      *g2.polygon_edges(polygon))[0])
            else:
                assert circle_centre is not None
                depth = circle_radius - float(np.hypot(*(centre - np.array(circle_centre))))
                inside = depth > 0
            if inside and depth >= r:
                raise ProblemError(
                    f"{where}: the observation disc lies wholly inside keep_out[{k}] (id "
                    f"{short_repr(zone_id)}): its edge is {depth - r:.3f} m inside the zone")
        if space is None:
            space = FreeSpace(zones)
        free = space.free_disc(centre, r)
        smallest = RANGES["radius"].low
        if free.radius < smallest:
            raise ProblemError(
                f"{where}: at clearance_m = {zones.clearance_m:g} m from the zones no disc of "
                f"{smallest:g} m is left of the observation disc (largest free disc "
                f"{free.radius:.3f} m, limited by {free.limited_by})")


def _xy_list(value: Any, where: str, minimum: int = 0) -> tuple[tuple[float, float], ...]:
    if not isinstance(value, Sequence) or isinstance(value, (str, bytes)):
        raise ProblemError(f"{where}: expected a list of [x, y] vertices, got {_kind(value)}")
    limit = int(RANGES["zone_vertices"].high)
    if len(value) > limit or len(value) < minimum:
        raise ProblemError(f"{where}: {len(value)} vertices is outside the accepted range "
                           f"{RANGES['zone_vertices'].describe()} "
                           f"({RANGES['zone_vertices'].why})")
    out = []
    for k, vertex in enumerate(value):
        if (not isinstance(vertex, Sequence) or isinstance(vertex, (str, bytes))
                or len(vertex) != 2):
            raise ProblemError(f"{where}[{k}]: expected [x, y] in metres, got "
                               f"{short_repr(vertex)}")
        out.append((_number(vertex[0], f"{where}[{k}][0]"),
                    _number(vertex[1], f"{where}[{k}][1]")))
    return tuple(out)


def _zones(root: Mapping[str, Any]) -> Zones | None:
    """The zones of a problem file (None without fence and keep_out)."""
    if "fence" not in root and "keep_out" not in root:
        if "clearance_m" in root:
            raise ProblemError("clearance_m: only with fence or keep_out zones")
        return None
    fence = None
    if "fence" in root:
        raw = _mapping(root["fence"], "fence")
        _check_keys(raw, FENCE_KEYS, "fence")
        if "polygon" not in raw:
            raise ProblemError("fence: missing key 'polygon'")
        altitudes = {name: (None if raw.get(name) is None
                            else _number(raw[name], f"fence.{name}"))
                     for name in ("altitude_min", "altitude_max")}
        fence = Fence(_xy_list(raw["polygon"], "fence.polygon", 3), **altitudes)
    keep_raw = root.get("keep_out", [])
    if not isinstance(keep_raw, Sequence) or isinstance(keep_raw, (str, bytes)):
        raise ProblemError(f"keep_out: expected a list of zones, got {_kind(keep_raw)}")
    if len(keep_raw) > RANGES["keep_out_count"].high:
        raise ProblemError(f"keep_out: {len(keep_raw)} zones is outside the accepted range "
                           f"{RANGES['keep_out_count'].describe()} "
                           f"({RANGES['keep_out_count'].why})")
    zones = []
    for k, item in enumerate(keep_raw):
        where = f"keep_out[{k}]"
        entry = _mapping(item, where)
        raw_id = entry.get("id")
        if isinstance(raw_id, (str, int)) and not isinstance(raw_id, bool):
            where = f"keep_out[{k}] (id {short_repr(str(raw_id))})"
        _check_keys(entry, KEEP_OUT_KEYS, where)
        if "id" not in entry:
            raise ProblemError(f"{where}: missing key 'id'")
        if isinstance(raw_id, bool) or not isinstance(raw_id, (str, int)) or str(raw_id) == "":
            raise ProblemError(f"{where}.id: expected a non-empty string, got {_kind(raw_id)}")
        if ("polygon" in entry) == ("center" in entry):
            raise ProblemError(f"{where}: give either polygon: [[x, y], ...] or center: [x, y] "
                               f"and radius")
        if "polygon" in entry:
            if "radius" in entry:
                raise ProblemError(f"{where}.radius: only with center (a circle zone)")
            zones.append(KeepOut(str(raw_id), polygon=_xy_list(entry["polygon"],
                                                                 f"{where}.polygon", 3)))
            continue
        if "radius" not in entry:
            raise ProblemError(f"{where}: missing key 'radius' (a circle zone)")
        center = entry["center"]
        if (not isinstance(center, Sequence) or isinstance(center, (str, bytes))
                or len(center) != 2):
            raise ProblemError(f"{where}.center: expected [x, y] in metres, got "
                               f"{short_repr(center)}")
        zones.append(KeepOut(str(raw_id), center=(_number(center[0], f"{where}.center[0]"),
                                                  _number(center[1], f"{where}.center[1]")),
                             radius=_number(entry["radius"], f"{where}.radius", positive=True)))
    clearance = (DEFAULT_CLEARANCE_M if "clearance_m" not in root
                 else _number(root["clearance_m"], "clearance_m", positive=True))
    return Zones(fence=fence, keep_out=tuple(zones), clearance_m=clearance)


def zones_from_dict(data: Mapping[str, Any]) -> Zones | None:
    """The zones of a mapping with the problem file's ``fence``, ``keep_out``, ``clearance_m``.

    Checks the structure only (keys, types, numbers); the geometry (simple polygons, ranges,
    POI discs left free) is checked with the POIs by :func:`check_problem`. None without fence
    and keep_out.
    """
    _check_keys(data, ("fence", "keep_out", "clearance_m"), "zones")
    return _zones(data)


def _zones_to_dict(zones: Zones) -> dict[str, Any]:
    """The YAML structure of zones (plain floats: zones built in code may hold numpy's)."""
    def xy(points: Sequence[Sequence[float]]) -> list[list[float]]:
        return [[float(x), float(y)] for x, y in points]

    out: dict[str, Any] = {}
    if zones.fence is not None:
        fence: dict[str, Any] = {"polygon": xy(zones.fence.polygon)}
        for name in ("altitude_min", "altitude_max"):
            if getattr(zones.fence, name) is not None:
                fence[name] = float(getattr(zones.fence, name))
        out["fence"] = fence
    if zones.keep_out:
        out["keep_out"] = [
            {"id": z.id, "polygon": xy(z.polygon)} if z.polygon is not None
            else {"id": z.id, "center": [float(c) for c in z.center or ()],
                  "radius": None if z.radius is None else float(z.radius)}
            for z in zones.keep_out]
    out["clearance_m"] = float(zones.clearance_m)
    return out
def check_fleet(fleet: Fleet) -> None:
    """Refuse a fleet with values outside :data:`RANGES`, duplicate ids or namespaces."""
    _in_range(len(fleet.vehicles), "vehicle_count", "fleet.vehicles")
    _in_range(_finite(fleet.min_separation_m, "fleet.min_separation_m"), "min_separation_m",
              "fleet.min_separation_m")
    if fleet.strategy not in FLEET_STRATEGIES:
        raise ProblemError(f"fleet.strategy: expected one of {', '.join(FLEET_STRATEGIES)}, "
                           f"got {short_repr(fleet.strategy)}")
    ids: dict[str, int] = {}
    namespaces: dict[str, int] = {}
    for index, vehicle in enumerate(fleet.vehicles):
        where = f"fleet.vehicles[{index}]"
        if not isinstance(vehicle.id, str) or vehicle.id == "":
            raise ProblemError(f"{where}.id: expected a non-empty string, got "
                               f"{short_repr(vehicle.id)}")
        if vehicle.id in ids:
            raise ProblemError(f"{where}: duplicate id {short_repr(vehicle.id)} (also "
                               f"fleet.vehicles[{ids[vehicle.id]}])")
        ids[vehicle.id] = index
        if not isinstance(vehicle.namespace, str) or not _NAMESPACE.match(vehicle.namespace):
            raise ProblemError(f"{where}.namespace: {short_repr(vehicle.namespace)} is not a ROS "
                               "namespace (tokens of letters, digits and _ separated by /, "
                               "not starting with a digit)")
        name = vehicle.namespace.strip("/")
        if name in namespaces:
            raise ProblemError(f"{where}: duplicate namespace {short_repr(vehicle.namespace)} "
                               f"(also fleet.vehicles[{namespaces[name]}])")
        namespaces[name] = index
        for key in ("v_max", "a_max", "j_max", "altitude"):
            value = getattr(vehicle, key)
            if value is not None:
                _in_range(_finite(value, f"{where}.{key}"), key, f"{where}.{key}")
        if vehicle.start is not None and vehicle.base is not None:
            raise ProblemError(f"{where}: give start or base, not both")
        for key in ("start", "base"):
            point = getattr(vehicle, key)
            if point is None:
                continue
            if len(point) != 3:
                raise ProblemError(f"{where}.{key}: expected [x, y, z] in metres")
            for k, coordinate in enumerate(point):
                field_name = f"{where}.{key}[{k}]"
                _in_range(_finite(coordinate, field_name),
                          "horizontal_position" if k < 2 else "vertical_position", field_name)


def _point(raw: Any, where: str) -> tuple[float, float, float]:
    if not isinstance(raw, Sequence) or isinstance(raw, (str, bytes)) or len(raw) != 3:
        raise ProblemError(f"{where}: expected [x, y, z] in metres, got {short_repr(raw)}")
    xyz = tuple(_number(c, f"{where}[{k}]") for k, c in enumerate(raw))
    return (xyz[0], xyz[1], xyz[2])


def _fleet(raw: Any) -> Fleet:
    """The ``fleet`` section: a mapping with ``vehicles``, or the list of vehicles itself."""
    if isinstance(raw, Sequence) and not isinstance(raw, (str, bytes)):
        raw = {"vehicles": raw}
    section = _mapping(raw, "fleet")
    _check_keys(section, FLEET_KEYS, "fleet")
    if "vehicles" not in section:
        raise ProblemError("fleet: missing key 'vehicles' (a list of {id, namespace, ...})")
    vehicles_raw = section["vehicles"]
    if not isinstance(vehicles_raw, Sequence) or isinstance(vehicles_raw, (str, bytes)):
        raise ProblemError(f"fleet.vehicles: expected a list of vehicles, got "
                           f"{_kind(vehicles_raw)}")
    if len(vehicles_raw) > RANGES["vehicle_count"].high or not vehicles_raw:
        _in_range(len(vehicles_raw), "vehicle_count", "fleet.vehicles")
    vehicles = []
    for index, entry_raw in enumerate(vehicles_raw):
        where = f"fleet.vehicles[{index}]"
        entry = _mapping(entry_raw, where)
        _check_keys(entry, FLEET_VEHICLE_KEYS, where)
        if "id" not in entry:
            raise ProblemError(f"{where}: missing key 'id'")
        raw_id = entry["id"]
        if isinstance(raw_id, bool) or not isinstance(raw_id, (str, int)) or str(raw_id) == "":
            raise ProblemError(f"{where}.id: expected a non-empty string, got {_kind(raw_id)}")
        namespace = entry.get("namespace", f"/{raw_id}")
        if not isinstance(namespace, str):
            raise ProblemError(f"{where}.namespace: expected text, got {_kind(namespace)}")
        limits = {key: (None if entry.get(key) is None
                        else _number(entry[key], f"{where}.{key}", positive=key != "altitude"))
                  for key in ("v_max", "a_max", "j_max", "altitude")}
        vehicles.append(FleetVehicle(
            id=str(raw_id), namespace=namespace,
            start=None if entry.get("start") is None else _point(entry["start"],
                                                                 f"{where}.start"),
            base=None if entry.get("base") is None else _point(entry["base"], f"{where}.base"),
            **limits))
    separation = section.get("min_separation_m", DEFAULT_MIN_SEPARATION)
    strategy = section.get("strategy", "auto")
    return Fleet(tuple(vehicles), _number(separation, "fleet.min_separation_m"),
                 strategy if isinstance(strategy, str) else short_repr(strategy))


def _endurance(vehicle: Mapping[str, Any], base_raw: Any) -> Endurance | None:
    """The sortie settings of a problem file: both ``vehicle.endurance_s`` and ``base``, or none."""
    has_endurance = "endurance_s" in vehicle
    if base_raw is None and not has_endurance:
        if "reserve" in vehicle:
            raise ProblemError("vehicle.reserve: only with vehicle.endurance_s (and a base)")
        return None
    if base_raw is None:
        raise ProblemError("vehicle.endurance_s: sorties need a base: add base: {position: "
                           "[x, y, z], turnaround_s: ...}")
    base = _mapping(base_raw, "base")
    _check_keys(base, BASE_KEYS, "base")
    if not has_endurance:
        raise ProblemError("base: a base is only used with vehicle.endurance_s (the usable "
                           "flight time on a full battery, s)")
    for key in BASE_KEYS:
        if key not in base:
            raise ProblemError(f"base: missing key '{key}'")
    position = base["position"]
    if (not isinstance(position, Sequence) or isinstance(position, (str, bytes))
            or len(position) != 3):
        raise ProblemError(f"base.position: expected [x, y, z] in metres, got "
                           f"{short_repr(position)}")
    xyz = tuple(_number(c, f"base.position[{k}]") for k, c in enumerate(position))
    reserve = vehicle.get("reserve", DEFAULT_RESERVE)
    return Endurance(
        endurance_s=_number(vehicle["endurance_s"], "vehicle.endurance_s", positive=True),
        reserve=_number(reserve, "vehicle.reserve"),
        base=(xyz[0], xyz[1], xyz[2]),
        turnaround_s=_number(base["turnaround_s"], "base.turnaround_s"),
    )


def _finite(value: Any, where: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ProblemError(f"{where}: expected a number, got {short_repr(value)}") from None
    if not math.isfinite(number):
        raise ProblemError(f"{where}: must be finite, got {short_repr(value)}")
    return number


def _poi(raw: Any, index: int) -> Poi:
    where = f"pois[{index}]"
    entry = _mapping(raw, where)
    if "id" in entry and isinstance(entry["id"], (str, int)) and not isinstance(entry["id"], bool):
        where = f"pois[{index}] (id {short_repr(str(entry['id']))})"
    _check_keys(entry, POI_KEYS, where)
    for key in POI_KEYS:
        if key not in entry:
            raise ProblemError(f"{where}: missing key '{key}'")
    raw_id = entry["id"]
    if isinstance(raw_id, bool) or not isinstance(raw_id, (str, int)) or str(raw_id) == "":
        raise ProblemError(f"{where}.id: expected a non-empty string, got {_kind(raw_id)}")
    position = entry["position"]
    if (
        not isinstance(position, Sequence)
        or isinstance(position, (str, bytes))
        or len(position) != 3
    ):
        raise ProblemError(
            f"{where}.position: expected [x, y, z] in metres, got {short_repr(position)}"
        )
    xyz = tuple(_number(c, f"{where}.position[{k}]") for k, c in enumerate(position))
    return Poi(
        id=str(raw_id),
        position=(xyz[0], xyz[1], xyz[2]),
        radius=_number(entry["radius"], f"{where}.radius", positive=True),
        process_noise=_number(entry["process_noise"], f"{where}.process_noise", positive=True),
        measurement_noise=_number(
            entry["measurement_noise"], f"{where}.measurement_noise", positive=True
        ),
    )


def _check_overlaps(pois: Sequence[Poi]) -> None:
    """Regions are discs in x-y; two may touch but not overlap (Sec. 6.1).

    Every overlapping pair is found from its larger disc: a disc of radius r_j overlaps one of
    radius r_i <= r_j only if their centres are closer than 2 r_j, so one k-d tree query of
    radius 2 r_j per centre finds all candidates (:func:`.spatial.ball_pairs`: dense in blocks
    for a few hundred discs, which spares importing scipy.spatial, a k-d tree above). That is
    O(N log N) time and O(N) memory for discs that do not overlap (an N x N distance matrix
    would need gigabytes for a large file). The first overlapping pair in file order is
    reported.
    """
    if len(pois) < 2:
        return

    xy = np.array([p.position[:2] for p in pois], dtype=float)
    radii = np.array([p.radius for p in pois], dtype=float)
    # work in units of the largest coordinate or radius: squared distances cannot overflow
    scale = max(float(np.max(np.abs(xy))), float(np.max(radii)), 1e-300)
    xy_s, radii_s = xy / scale, radii / scale
    j, i = ball_pairs(xy_s, xy_s, 2.0 * radii_s)  # (probe j, centre i within 2 r_j)
    if j.size == len(pois):  # every disc found only itself
        return
    keep = (i != j) & (radii_s[i] <= radii_s[j])
    i, j = i[keep], j[keep]
    distance = np.hypot(xy_s[i, 0] - xy_s[j, 0], xy_s[i, 1] - xy_s[j, 1])
    reach = radii_s[i] + radii_s[j]
    overlap = distance < reach * (1.0 - 1e-12)
    if not np.any(overlap):
        return
    first, second = np.minimum(i, j)[overlap], np.maximum(i, j)[overlap]
    pick = np.lexsort((second, first))[0]
    a, b = int(first[pick]), int(second[pick])
    d = float(np.hypot(*(xy[a] - xy[b])))
    raise ProblemError(
        f"pois: observation regions of {short_repr(pois[a].id)} and {short_repr(pois[b].id)} "
        f"overlap (x-y distance {d:.3f} m < r_i + r_j = {radii[a] + radii[b]:.3f} m)"
    )


def problem_from_dict(data: Any) -> Problem:
    """Build and validate a :class:`Problem` from the YAML structure (see module docstring)."""
    root = _mapping(data, "problem")
    _check_keys(root, TOP_KEYS + OPTIONAL_TOP_KEYS, "problem")
    for key in TOP_KEYS:
        if key not in root:
            raise ProblemError(f"problem: missing section '{key}'")
    sampling = _mapping(root["sampling"], "sampling")
    _check_keys(sampling, SAMPLING_KEYS, "sampling")
    if "rate_hz" not in sampling:
        raise ProblemError("sampling: missing key 'rate_hz'")
    rate = _number(sampling["rate_hz"], "sampling.rate_hz", positive=True)

    vehicle_raw = _mapping(root["vehicle"], "vehicle")
    _check_keys(vehicle_raw, VEHICLE_KEYS, "vehicle")
    for key in VEHICLE_REQUIRED:
        if key not in vehicle_raw:
            raise ProblemError(f"vehicle: missing key '{key}'")
    j_max_raw = vehicle_raw.get("j_max")
    vehicle = Vehicle(
        v_max=_number(vehicle_raw["v_max"], "vehicle.v_max", positive=True),
        a_max=_number(vehicle_raw["a_max"], "vehicle.a_max", positive=True),
        altitude=_number(vehicle_raw["altitude"], "vehicle.altitude"),
        j_max=None if j_max_raw is None else _number(j_max_raw, "vehicle.j_max", positive=True),
    )

    pois_raw = root["pois"]
    if not isinstance(pois_raw, Sequence) or isinstance(pois_raw, (str, bytes)):
        raise ProblemError(f"pois: expected a list of POIs, got {_kind(pois_raw)}")
    limit = int(RANGES["poi_count"].high)
    if len(pois_raw) > limit:  # before reading them all
        raise ProblemError(f"pois: {len(pois_raw)} POIs is outside the accepted range "
                           f"{RANGES['poi_count'].describe()} ({RANGES['poi_count'].why})")
    pois = tuple(_poi(raw, index) for index, raw in enumerate(pois_raw))
    endurance = _endurance(vehicle_raw, root.get("base"))
    fleet = None if root.get("fleet") is None else _fleet(root["fleet"])
    problem = Problem(pois=pois, vehicle=vehicle, sampling_rate=rate, endurance=endurance,
                      zones=_zones(root), fleet=fleet)
    check_problem(problem)
    return problem


def problem_to_dict(problem: Problem) -> dict[str, Any]:
    """The YAML structure of a problem (inverse of :func:`problem_from_dict`)."""
    vehicle: dict[str, Any] = {
        "v_max": problem.vehicle.v_max,
        "a_max": problem.vehicle.a_max,
        "altitude": problem.vehicle.altitude,
    }
    if problem.vehicle.j_max is not None:
        vehicle["j_max"] = problem.vehicle.j_max
    extra: dict[str, Any] = {}
    if problem.endurance is not None:
        vehicle["endurance_s"] = problem.endurance.endurance_s
        vehicle["reserve"] = problem.endurance.reserve
        extra["base"] = {"position": list(problem.endurance.base),
                         "turnaround_s": problem.endurance.turnaround_s}
    if problem.zones is not None:
        extra.update(_zones_to_dict(problem.zones))
    if problem.fleet is not None:
        extra["fleet"] = _fleet_to_dict(problem.fleet)
    return {
        "sampling": {"rate_hz": problem.sampling_rate},
        "vehicle": vehicle,
        **extra,
        "pois": [
            {
                "id": p.id,
                "position": list(p.position),
                "radius": p.radius,
                "process_noise": p.process_noise,
                "measurement_noise": p.measurement_noise,
            }
            for p in problem.pois
        ],
    }


def _fleet_to_dict(fleet: Fleet) -> dict[str, Any]:
    vehicles = []
    for vehicle in fleet.vehicles:
        entry: dict[str, Any] = {"id": vehicle.id, "namespace": vehicle.namespace}
        for key in ("start", "base"):
            if getattr(vehicle, key) is not None:
                entry[key] = list(getattr(vehicle, key))
        for key in ("v_max", "a_max", "j_max", "altitude"):
            if getattr(vehicle, key) is not None:
                entry[key] = getattr(vehicle, key)
        vehicles.append(entry)
    return {"min_separation_m": fleet.min_separation_m, "strategy": fleet.strategy,
            "vehicles": vehicles}


def _flow(mapping: Mapping[str, Any]) -> str:
    """One-line YAML flow mapping with exactly round-tripping floats.

    Each value is dumped inside a flow sequence, so that PyYAML quotes it as the flow context
    needs (an id such as ``0[`` or ``a, b``), and strings that the YAML 1.2 reader would take
    for something else (``1e-3``, ``0o17``) are double-quoted.
    """
    parts = []
    for key, value in mapping.items():
        style = '"' if isinstance(value, str) and not reads_back_as_string(value) else None
        text = yaml.safe_dump([value], default_flow_style=True, width=10**6,
                              default_style=style).strip()
        if not (text.startswith("[") and text.endswith("]")):  # pragma: no cover - PyYAML
            raise ValueError(f"cannot write {short_repr(value)} as YAML")
        parts.append(f"{key}: {text[1:-1]}")
    return "{" + ", ".join(parts) + "}"


def dump_problem_yaml(problem: Problem, header: str | None = None) -> str:
    """Problem as YAML text in the compact documented layout (one POI per line)."""
    data = problem_to_dict(problem)
    lines = []
    if header:
        lines.extend(f"# {line}" if line else "#" for line in header.splitlines())
    lines.append(f"sampling: {_flow(data['sampling'])}")
    lines.append(f"vehicle: {_flow(data['vehicle'])}")
    if "base" in data:
        lines.append(f"base: {_flow(data['base'])}")
    if "fence" in data:
        lines.append(f"fence: {_flow(data['fence'])}")
    if "keep_out" in data:
        lines.append("keep_out:")
        lines.extend(f"  - {_flow(zone)}" for zone in data["keep_out"])
    if "clearance_m" in data:
        lines.append(f"clearance_m: {_flow({'v': data['clearance_m']})[4:-1]}")
    if "fleet" in data:
        fleet = data["fleet"]
        lines.append("fleet:")
        lines.append(f"  min_separation_m: {_flow({'x': fleet['min_separation_m']})[4:-1]}")
        lines.append(f"  strategy: {fleet['strategy']}")
        lines.append("  vehicles:")
        lines.extend(f"    - {_flow(vehicle)}" for vehicle in fleet["vehicles"])
    lines.append("pois:")
    lines.extend(f"  - {_flow(poi)}" for poi in data["pois"])
    return "\n".join(lines) + "\n"


# "pois[3] (id 'p3').position[1]: ..." -> ("pois", 3, "position", 1): where a message points
_WHERE = re.compile(r"(?P<section>problem|sampling|vehicle|base|pois|fence|keep_out|"
                    r"clearance_m|fleet)(?:\[(?P<index>\d+)\])?"
                    r"(?: \(id .*?\))?(?P<rest>(?:\.\w+(?:\[\d+\])?)*): ")
_UNKNOWN_KEY = re.compile(r"unknown key '((?:[^'\\]|\\.)*)'")


def _message_path(message: str) -> list[str | int]:
    """The path in the YAML structure that a :func:`problem_from_dict` message names."""
    match = _WHERE.match(message)
    if match is None:
        return []
    path: list[str | int] = []
    if match["section"] != "problem":
        path.append(match["section"])
    if match["index"] is not None:
        path.append(int(match["index"]))
    for name, index in re.findall(r"\.(\w+)(?:\[(\d+)\])?", match["rest"]):
        path.append(name)
        if index:
            path.append(int(index))
    unknown = _UNKNOWN_KEY.match(message, match.end())
    if unknown is not None:
        path.append(unknown[1])
    return path


def load_problem(path: str | Path, limits: YamlLimits = PROBLEM_FILE_LIMITS) -> Problem:
    """Read and validate a problem YAML file; raises :class:`ProblemError` on bad content.

    Reading is bounded by ``limits`` (size, nesting, alias expansion; ``timeout_s`` bounds the
    parse time, for callers that must stay responsive). Every message starts with the file
    name, and with ``:<line>:`` where one part of the file is at fault.
    """
    document = read_yaml_file(path, ProblemError, limits)
    if document.data is None:
        raise ProblemError(f"{document.source}: empty: expected a problem with the sections "
                           f"{', '.join(TOP_KEYS)}")
    try:
        return problem_from_dict(document.data)
    except ProblemError as error:
        message = str(error)
        path_in_file = _message_path(message)
        line = document.line_of(path_in_file) if path_in_file else None
        where = document.source if line is None else f"{document.source}:{line}"
        raise ProblemError(f"{where}: {message}") from error


def save_problem(problem: Problem, path: str | Path, header: str | None = None) -> None:
    """Write a problem YAML file (atomically: a temporary file renamed into place)."""
    write_text_atomic(path, dump_problem_yaml(problem, header))
