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

Loading validates everything before returning; on any error a :class:`ProblemError` names the
field (and the POI) and nothing is returned half-loaded.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..fileio import read_text, write_text_atomic

__all__ = [
    "ProblemError",
    "Poi",
    "Vehicle",
    "Problem",
    "problem_from_dict",
    "check_problem",
    "RANGES",
    "Range",
    "problem_to_dict",
    "load_problem",
    "save_problem",
    "dump_problem_yaml",
]

TOP_KEYS = ("sampling", "vehicle", "pois")
SAMPLING_KEYS = ("rate_hz",)
VEHICLE_KEYS = ("v_max", "a_max", "altitude", "j_max")
VEHICLE_REQUIRED = ("v_max", "a_max", "altitude")
POI_KEYS = ("id", "position", "radius", "process_noise", "measurement_noise")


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
class Problem:
    """POIs, vehicle limits and sampling rate f_s (Hz) of one monitoring mission."""

    pois: tuple[Poi, ...]
    vehicle: Vehicle
    sampling_rate: float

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
            close = difflib.get_close_matches(str(key), allowed, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise ProblemError(
                f"{where}: unknown key '{key}'{hint}; allowed keys: {', '.join(allowed)}"
            )


def _mapping(value: Any, where: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ProblemError(f"{where}: expected a mapping, got {type(value).__name__}")
    return value


def _quote(value: Any, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters (error lines stay readable)."""
    if isinstance(value, int) and value.bit_length() >= 200:  # str() of huge ints can fail
        return f"an integer of about {int(value.bit_length() * math.log10(2)) + 1} digits"
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _number(value: Any, where: str, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProblemError(f"{where}: expected a number, got {_quote(value)}")
    try:
        number = float(value)
    except OverflowError:
        raise ProblemError(f"{where}: {_quote(value)} is too large for a number") from None
    if not math.isfinite(number):
        raise ProblemError(f"{where}: must be finite, got {_quote(value)}")
    if positive and number <= 0:
        raise ProblemError(f"{where}: must be > 0, got {_quote(value)}")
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
    seen: dict[str, int] = {}
    for index, poi in enumerate(problem.pois):
        where = f"pois[{index}] (id {_quote(poi.id)})"
        if not isinstance(poi.id, str) or poi.id == "":
            raise ProblemError(f"pois[{index}].id: expected a non-empty string, got "
                               f"{_quote(poi.id)}")
        if poi.id in seen:
            raise ProblemError(
                f"pois[{index}]: duplicate id {_quote(poi.id)} (also pois[{seen[poi.id]}])")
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


def _finite(value: Any, where: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ProblemError(f"{where}: expected a number, got {_quote(value)}") from None
    if not math.isfinite(number):
        raise ProblemError(f"{where}: must be finite, got {_quote(value)}")
    return number


def _poi(raw: Any, index: int) -> Poi:
    where = f"pois[{index}]"
    entry = _mapping(raw, where)
    if "id" in entry and isinstance(entry["id"], (str, int)) and not isinstance(entry["id"], bool):
        where = f"pois[{index}] (id {_quote(str(entry['id']))})"
    _check_keys(entry, POI_KEYS, where)
    for key in POI_KEYS:
        if key not in entry:
            raise ProblemError(f"{where}: missing key '{key}'")
    raw_id = entry["id"]
    if isinstance(raw_id, bool) or not isinstance(raw_id, (str, int)) or str(raw_id) == "":
        raise ProblemError(f"{where}.id: expected a non-empty string, got {_quote(raw_id)}")
    position = entry["position"]
    if (
        not isinstance(position, Sequence)
        or isinstance(position, (str, bytes))
        or len(position) != 3
    ):
        raise ProblemError(
            f"{where}.position: expected [x, y, z] in metres, got {_quote(position)}")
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

    Near-linear: only pairs closer than twice the largest radius are compared
    (:func:`.spatial.pairs_within`).
    """
    if len(pois) < 2:
        return
    from .spatial import pairs_within

    xy = np.array([p.position[:2] for p in pois], dtype=float)
    radii = np.array([p.radius for p in pois], dtype=float)
    pairs = pairs_within(xy, 2.0 * float(radii.max()))
    if pairs.size == 0:
        return
    i, j = pairs[:, 0], pairs[:, 1]
    distance = np.hypot(*(xy[i] - xy[j]).T)
    reach = radii[i] + radii[j]
    overlap = np.flatnonzero(distance < reach * (1.0 - 1e-12))
    if overlap.size:
        first = overlap[np.lexsort((j[overlap], i[overlap]))[0]]
        a, b = int(i[first]), int(j[first])
        raise ProblemError(
            f"pois: observation regions of {_quote(pois[a].id)} and {_quote(pois[b].id)} "
            f"overlap (x-y distance {distance[first]:.3f} m < r_i + r_j = {reach[first]:.3f} m)"
        )


def problem_from_dict(data: Any) -> Problem:
    """Build and validate a :class:`Problem` from the YAML structure (see module docstring)."""
    root = _mapping(data, "problem")
    _check_keys(root, TOP_KEYS, "problem")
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
        raise ProblemError(f"pois: expected a list of POIs, got {type(pois_raw).__name__}")
    limit = int(RANGES["poi_count"].high)
    if len(pois_raw) > limit:  # before reading them all
        raise ProblemError(f"pois: {len(pois_raw)} POIs is outside the accepted range "
                           f"{RANGES['poi_count'].describe()} ({RANGES['poi_count'].why})")
    pois = tuple(_poi(raw, index) for index, raw in enumerate(pois_raw))
    problem = Problem(pois=pois, vehicle=vehicle, sampling_rate=rate)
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
    return {
        "sampling": {"rate_hz": problem.sampling_rate},
        "vehicle": vehicle,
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


def _flow(mapping: Mapping[str, Any]) -> str:
    """One-line YAML flow mapping with exactly round-tripping floats."""
    parts = []
    for key, value in mapping.items():
        text = yaml.safe_dump(value, default_flow_style=True, width=10**6).strip()
        if text.endswith("\n..."):
            text = text[: -len("\n...")]
        text = text.removesuffix("...").strip()
        parts.append(f"{key}: {text}")
    return "{" + ", ".join(parts) + "}"


def dump_problem_yaml(problem: Problem, header: str | None = None) -> str:
    """Problem as YAML text in the compact documented layout (one POI per line)."""
    data = problem_to_dict(problem)
    lines = []
    if header:
        lines.extend(f"# {line}" if line else "#" for line in header.splitlines())
    lines.append(f"sampling: {_flow(data['sampling'])}")
    lines.append(f"vehicle: {_flow(data['vehicle'])}")
    lines.append("pois:")
    lines.extend(f"  - {_flow(poi)}" for poi in data["pois"])
    return "\n".join(lines) + "\n"


def load_problem(path: str | Path) -> Problem:
    """Read and validate a problem YAML file; raises :class:`ProblemError` on bad content."""
    file = Path(path)
    text = read_text(file, ProblemError)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ProblemError(f"{file}: not valid YAML: {error}") from error
    try:
        return problem_from_dict(data)
    except ProblemError as error:
        raise ProblemError(f"{file}: {error}") from error


def save_problem(problem: Problem, path: str | Path, header: str | None = None) -> None:
    """Write a problem YAML file (atomically: a temporary file renamed into place)."""
    write_text_atomic(path, dump_problem_yaml(problem, header))
