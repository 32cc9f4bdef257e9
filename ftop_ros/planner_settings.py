"""planner_node's parameters and the rules that turn them into a planning problem (no rclpy).

- :data:`PARAMETERS`: every parameter once, with its default, range and description (the node
  declares them from this table, ``planner_node --help`` prints it, the README copies it).
- :func:`settings_from_parameters`: validated :class:`PlannerSettings` of parameter values
  (integers are accepted for doubles, as ROS users write them: ``-p v_max:=10``).
- :func:`resolve_limits`: the limits a plan uses and where each came from. A limit comes from
  the problem file unless its parameter was set (on the command line, in a parameter file or
  at run time); a parameter left alone does not override the file; without a file, the
  parameter's default. With ``use_vehicle_limits``, the autopilot's smaller limits win:
  :func:`ftop_core.planning.vehicle_limits.cap_limits`, the same caps the tracker checks a
  trajectory against (lean angle as ``g tan(angle)``; a 0 field is "unknown" and ignored).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from typing import Any

from ftop_core.planning.plan import PlanOptions
from ftop_core.planning.problem import RANGES, Endurance, Problem, Vehicle
from ftop_core.planning.vehicle_limits import GRAVITY, VehicleLimitValues, cap_limits
from ftop_ros.parameter_sources import (
    DEFAULT_SAMPLING_RATE_HZ,
    SAMPLING_RATE_RANGE_HZ,
    SOURCE_DEFAULT,
    SOURCE_FILE,
    SOURCE_PARAMETER,
    value_source,
)

__all__ = [
    "GRAVITY",
    "LIMIT_NAMES",
    "PARAMETERS",
    "REPLAN_PARAMETERS",
    "ParameterSpec",
    "PlannerSettings",
    "ResolvedLimits",
    "VehicleLimitValues",
    "coerce_value",
    "resolve_endurance",
    "resolve_limits",
    "settings_from_parameters",
    "usage",
    "vehicle_limit_values",
]

#: Smallest jerk limit accepted (m/s^3); 0 means none.
MIN_JERK = 0.01

#: Source of a limit capped by the autopilot's (the others: :mod:`ftop_ros.parameter_sources`).
SOURCE_VEHICLE = "vehicle"


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter: default (its type is the parameter's type), range, description."""

    name: str
    default: float | int | str | bool
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = False

    @property
    def kind(self) -> str:
        """"double", "integer", "string" or "bool"."""
        if isinstance(self.default, bool):
            return "bool"
        if isinstance(self.default, float):
            return "double"
        if isinstance(self.default, int):
            return "integer"
        return "string"

    def range_text(self) -> str:
        """The accepted values, for messages and --help."""
        if self.choices:
            return " | ".join(self.choices)
        if self.low is not None and self.high is not None:
            return f"[{_number_text(self.low)}, {_number_text(self.high)}]"
        if self.kind == "bool":
            return "true | false"
        return "any" if not self.read_only else "read-only"


def _number_text(value: float) -> str:
    """A range end as people write it: 200, 0.01, 100000, 2147483647."""
    return str(int(value)) if float(value).is_integer() else f"{value:g}"


PARAMETERS: dict[str, ParameterSpec] = {
    spec.name: spec
    for spec in (
        ParameterSpec("v_max", 16.0, "Speed limit v_max, m/s. The problem file's unless set.",
                      RANGES["v_max"].low, RANGES["v_max"].high),
        ParameterSpec("a_max", 17.3, "Acceleration limit a_max, m/s^2. The problem file's unless "
                      "set.", RANGES["a_max"].low, RANGES["a_max"].high),
        ParameterSpec("j_max", 0.0, "Jerk limit j_max, m/s^3, 0 = none. The problem file's "
                      f"unless set; else at least {RANGES['j_max'].low:g}.", 0.0,
                      RANGES["j_max"].high),
        ParameterSpec("sampling_rate_hz", DEFAULT_SAMPLING_RATE_HZ, "Sampling rate f_s of the "
                      "POI observations, Hz. The problem file's unless set.",
                      *SAMPLING_RATE_RANGE_HZ),
        ParameterSpec("altitude", 20.0, "Flight altitude, m (z in frame_id). The problem file's "
                      "unless set.", RANGES["altitude"].low, RANGES["altitude"].high),
        ParameterSpec("endurance_s", 0.0, "Usable flight time on a full battery, s: the loop "
                      "is flown in sorties from a base (0 = none). The problem file's "
                      "(vehicle.endurance_s) unless set.", 0.0, RANGES["endurance_s"].high),
        ParameterSpec("reserve", 0.2, "Fraction of endurance_s kept for the unexpected. The "
                      "problem file's unless set.", RANGES["reserve"].low,
                      RANGES["reserve"].high),
        ParameterSpec("base_x", 0.0, "Base (pad) x, m (frame_id). The problem file's unless "
                      "set; with endurance_s set and no base in the file: the origin, where "
                      "the autopilot's local frame starts.", RANGES["horizontal_position"].low,
                      RANGES["horizontal_position"].high),
        ParameterSpec("base_y", 0.0, "Base (pad) y, m.", RANGES["horizontal_position"].low,
                      RANGES["horizontal_position"].high),
        ParameterSpec("base_z", 0.0, "Base (pad) z, m.", RANGES["vertical_position"].low,
                      RANGES["vertical_position"].high),
        ParameterSpec("turnaround_s", 120.0, "From arriving above the base to leaving it "
                      "again with a fresh battery (landing, swap, take-off), s. The problem "
                      "file's unless set.", RANGES["turnaround_s"].low,
                      RANGES["turnaround_s"].high),
        ParameterSpec("use_vehicle_limits", True, "Plan within the autopilot's limits received "
                      "on `vehicle_limits` (the smaller of the node's and the vehicle's)."),
        ParameterSpec("frame_id", "map", "Frame of the POIs and of every published position "
                      "(ENU).", read_only=True),
        ParameterSpec("problem_file", "", "Problem YAML (ftop format) planned at start-up and "
                      "whenever set; empty: wait for `pois`. Loaded off the executor, bounded by "
                      "problem_file_timeout_s and 16 MiB."),
        ParameterSpec("problem_file_timeout_s", 30.0, "Longest time loading problem_file may "
                      "take, s.", 1.0, 600.0),
        ParameterSpec("max_pois", 5000, "PoiArrays and problem files with more POIs are "
                      "rejected (planning time grows about linearly: some 5 ms per POI).",
                      2, int(RANGES["poi_count"].high)),
        ParameterSpec("planning_budget_s", 2.0, "A replanned trajectory starts (switches) at "
                      "least this long after it is published, s: the tracker's time to receive "
                      "it.", 0.1, 60.0),
        ParameterSpec("tracker_state_timeout_s", 3.0, "A tracker `state` older than this, s, "
                      "says nothing about what the vehicle flies: no transition starts from a "
                      "trajectory that is not known to be flown (the tracker publishes its state "
                      "at >= 1 Hz).", 0.5, 600.0),
        ParameterSpec("area_half_size_m", 10000.0, "POIs with |x| or |y| above this, m, are "
                      "rejected.", 1.0, RANGES["horizontal_position"].high),
        ParameterSpec("path_spacing_s", 0.5, "Time between the poses of the published path, s.",
                      0.01, 10.0),
        ParameterSpec("observations_method", "exact", "Observations per POI: 'exact' (minimiser "
                      "of the bound) or 'gka' (greedy knockdown, Alg. 1).",
                      choices=("exact", "gka")),
        ParameterSpec("tour_seed", 0, "Seed of the tour heuristic.", 0, 2**31 - 1),
        ParameterSpec("knot_spacing_s", 0.1, "Target knot spacing of the region B-splines, s.",
                      0.01, 1.0),
    )
}

#: Parameters whose change triggers a replan (problem_file triggers a load, then a replan).
REPLAN_PARAMETERS = frozenset(PARAMETERS) - {
    "path_spacing_s", "frame_id", "problem_file", "problem_file_timeout_s", "max_pois",
    "tracker_state_timeout_s",
}

#: The limits of a plan, in status order, with the parameter each comes from.
LIMIT_NAMES = ("v_max", "a_max", "j_max", "altitude", "sampling_rate")
_LIMIT_PARAMETER = {"v_max": "v_max", "a_max": "a_max", "j_max": "j_max",
                    "altitude": "altitude", "sampling_rate": "sampling_rate_hz"}


def coerce_value(spec: ParameterSpec, value: Any) -> Any:
    """``value`` as the parameter's type where that loses nothing (an integer for a double).

    Raises:
        ValueError: the value has the wrong type or is outside the range (says which).
    """
    kind = spec.kind
    if kind == "double":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{spec.name}: expected a number, got {_quote(value)}")
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"{spec.name}: must be finite, got {value!r}")
    elif kind == "integer":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{spec.name}: expected an integer, got {_quote(value)}")
    elif kind == "bool":
        if not isinstance(value, bool):
            raise ValueError(f"{spec.name}: expected true or false, got {_quote(value)}")
    elif not isinstance(value, str):
        raise ValueError(f"{spec.name}: expected a string, got {_quote(value)}")
    if spec.low is not None and spec.high is not None and not spec.low <= value <= spec.high:
        raise ValueError(f"{spec.name}: {value!r} is out of range {spec.range_text()}")
    if spec.choices and value not in spec.choices:
        raise ValueError(f"{spec.name}: expected {spec.range_text()}, got {_quote(value)}")
    return value


def _quote(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


@dataclass(frozen=True)
class PlannerSettings:
    """Validated parameter values (SI units); ``values`` holds every parameter by name."""

    values: Mapping[str, Any]
    options: PlanOptions

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    @property
    def frame_id(self) -> str:
        """Frame of POIs and outputs."""
        return str(self.values["frame_id"])

    @property
    def planning_budget_ns(self) -> int:
        """planning_budget_s in integer nanoseconds."""
        return round(float(self.values["planning_budget_s"]) * 1e9)


def settings_from_parameters(values: Mapping[str, Any]) -> PlannerSettings:
    """Validate parameter values (every name of :data:`PARAMETERS`); ValueError says why not."""
    checked = {name: coerce_value(spec, values[name]) for name, spec in PARAMETERS.items()}
    if not checked["frame_id"]:
        raise ValueError("frame_id: must not be empty")
    low = RANGES["endurance_s"].low
    if 0.0 < checked["endurance_s"] < low:
        raise ValueError(f"endurance_s: must be 0 (no sorties) or >= {low:g} s, got "
                         f"{checked['endurance_s']!r}")
    if 0.0 < checked["j_max"] < MIN_JERK:
        raise ValueError(f"j_max: must be 0 (no jerk limit) or >= {MIN_JERK:g}, "
                         f"got {checked['j_max']!r}")
    options = PlanOptions(
        observations=checked["observations_method"],
        tour_seed=checked["tour_seed"],
        knot_spacing=checked["knot_spacing_s"],
        workers=1,  # the node plans in a thread: never fork a multi-threaded process
    )
    return PlannerSettings(values=checked, options=options)


def vehicle_limit_values(
    autopilot: str, v_max: float, a_max: float, lean_angle_max: float, j_max: float
) -> VehicleLimitValues:
    """Checked values of a VehicleLimits message: 0 means unknown.

    Raises:
        ValueError: a field is negative or not finite, a known limit is below the smallest
            value the node's own parameter accepts, or a lean angle is not below pi/2.
    """
    fields = {"v_max": v_max, "a_max": a_max, "lean_angle_max": lean_angle_max, "j_max": j_max}
    known: dict[str, float | None] = {}
    for name, value in fields.items():
        value = float(value)
        if not math.isfinite(value) or value < 0:
            raise ValueError(f"vehicle_limits.{name}: must be >= 0 and finite (0 = unknown), "
                             f"got {value!r}")
        known[name] = value if value > 0 else None
    lean = known["lean_angle_max"]
    if lean is not None and not lean < math.pi / 2:
        raise ValueError(f"vehicle_limits.lean_angle_max: must be below pi/2 rad, got {lean!r}")
    smallest = {"v_max": PARAMETERS["v_max"].low, "a_max": PARAMETERS["a_max"].low,
                "j_max": MIN_JERK, "lean_angle_max": math.atan(PARAMETERS["a_max"].low / GRAVITY)}
    for name, low in smallest.items():
        value = known[name]
        if value is not None and low is not None and value < low:
            raise ValueError(f"vehicle_limits.{name}: {value!r} is below the smallest value "
                             f"accepted, {low:.4g} (0 = unknown)")
    return VehicleLimitValues(autopilot=str(autopilot)[:40], **known)


@dataclass(frozen=True)
class ResolvedLimits:
    """The vehicle and sampling rate a plan uses, with the source of each limit.

    ``sources`` maps each of :data:`LIMIT_NAMES` to "parameter", "file", "default" or
    "vehicle"; ``notes`` says in words where the vehicle's limits won.
    """

    vehicle: Vehicle
    sampling_rate: float
    sources: Mapping[str, str]
    notes: tuple[str, ...] = field(default=())
    endurance: Endurance | None = None
    endurance_source: str = ""  # "parameter", "file" or "" (none)

    def value(self, name: str) -> float:
        """The value of one of :data:`LIMIT_NAMES` (j_max: 0 = none)."""
        if name == "sampling_rate":
            return self.sampling_rate
        number = getattr(self.vehicle, name)
        return 0.0 if number is None else float(number)

    def summary(self) -> str:
        """One line: every limit with its source."""
        parts = []
        for name in LIMIT_NAMES:
            number = self.value(name)
            shown = "none" if name == "j_max" and number == 0 else f"{number:g}"
            parts.append(f"{name} {shown} ({self.sources[name]})")
        return ", ".join(parts)


def resolve_limits(
    settings: PlannerSettings,
    explicit: Collection[str],
    file_problem: Problem | None,
    vehicle_limits: VehicleLimitValues | None,
) -> ResolvedLimits:
    """Limits for a plan, each with its source (see the module docstring).

    Parameter if set, else the problem file's, else the default; then capped by the vehicle's
    when ``use_vehicle_limits``.

    ``explicit`` names the parameters that were set (overrides at start-up, or set at run time).
    """
    values: dict[str, float | None] = {}
    sources: dict[str, str] = {}
    for name in LIMIT_NAMES:
        parameter = _LIMIT_PARAMETER[name]
        source = value_source(parameter, explicit, file_problem is not None)
        if source == SOURCE_PARAMETER:
            number = settings[parameter]
        elif source == SOURCE_FILE:
            assert file_problem is not None
            number = (file_problem.sampling_rate if name == "sampling_rate"
                      else getattr(file_problem.vehicle, name))
        else:
            assert source == SOURCE_DEFAULT
            number = PARAMETERS[parameter].default
        if name == "j_max" and number is not None and float(number) == 0.0:
            number = None  # the parameter's 0 means "no jerk limit"
        values[name] = None if number is None else float(number)
        sources[name] = source
    notes: list[str] = []  # where the vehicle's caps won
    if vehicle_limits is not None and settings["use_vehicle_limits"]:
        assert values["v_max"] is not None and values["a_max"] is not None
        capped = cap_limits(values["v_max"], values["a_max"], values["j_max"], vehicle_limits)
        label = vehicle_limits.autopilot or "vehicle"
        for name in ("v_max", "a_max", "j_max"):
            values[name] = getattr(capped, name)
            cap = capped.binding.get(name)
            if cap is not None:
                sources[name] = SOURCE_VEHICLE
                notes.append(f"{name} {cap.limit:.4g} from the {label}'s {cap.describe()}")
    v_max, a_max = values["v_max"], values["a_max"]
    assert v_max is not None and a_max is not None and values["altitude"] is not None
    assert values["sampling_rate"] is not None
    endurance, endurance_source = resolve_endurance(settings, explicit, file_problem)
    return ResolvedLimits(
        vehicle=Vehicle(v_max=v_max, a_max=a_max, altitude=values["altitude"],
                        j_max=values["j_max"]),
        sampling_rate=values["sampling_rate"],
        sources=sources,
        notes=tuple(notes),
        endurance=endurance,
        endurance_source=endurance_source,
    )


#: The parameters of the sorties (endurance, reserve, base, turnaround).
ENDURANCE_PARAMETERS = ("endurance_s", "reserve", "base_x", "base_y", "base_z", "turnaround_s")


def resolve_endurance(settings: PlannerSettings, explicit: Collection[str],
                      file_problem: Problem | None) -> tuple[Endurance | None, str]:
    """The sorties' settings and their source ("parameter", "file", or "" for none).

    ``endurance_s`` set as a parameter decides: 0 is no sorties (whatever the file says), more
    is sorties with the parameters' reserve, base and turnaround (each the file's unless set).
    Unset, the file's endurance (each value overridden by a parameter that was set), if any.
    """
    from_file = file_problem.endurance if file_problem is not None else None
    if "endurance_s" in explicit:
        if settings["endurance_s"] == 0.0:
            return None, ""
        source = "parameter"
        endurance_s = float(settings["endurance_s"])
    elif from_file is not None:
        source = "file"
        endurance_s = from_file.endurance_s
    else:
        return None, ""

    def value(name: str, from_file_value: float) -> float:
        if name in explicit or from_file is None:
            return float(settings[name])
        return from_file_value

    base = from_file.base if from_file is not None else (0.0, 0.0, 0.0)
    return Endurance(
        endurance_s=endurance_s,
        reserve=value("reserve", from_file.reserve if from_file else 0.0),
        base=(value("base_x", base[0]), value("base_y", base[1]), value("base_z", base[2])),
        turnaround_s=value("turnaround_s", from_file.turnaround_s if from_file else 0.0),
    ), source


def usage(program: str = "planner_node") -> str:
    """The text of ``planner_node --help``: synopsis, parameters with defaults and ranges."""
    lines = [
        f"usage: {program} [-h] [--ros-args [-p NAME:=VALUE]... [--params-file FILE] "
        "[-r __ns:=/NAMESPACE]]",
        "",
        "Plans f-TOP persistent-monitoring trajectories (ftop_msgs/Trajectory on `trajectory`,",
        "progress and limits on `status`) for the POIs of problem_file or of `pois`",
        "(ftop_msgs/PoiArray), within the node's and the vehicle's limits (`vehicle_limits`).",
        "",
        "Limits (v_max, a_max, j_max, altitude, sampling_rate_hz) come from the problem file",
        "unless the parameter is set; with use_vehicle_limits, the vehicle's smaller ones win.",
        "",
        "parameters (name, type, default, accepted values):",
    ]
    width = max(len(name) for name in PARAMETERS)
    for spec in PARAMETERS.values():
        default = repr(spec.default) if spec.kind == "string" else str(spec.default).lower() \
            if spec.kind == "bool" else f"{spec.default:g}"
        lines.append(f"  {spec.name:<{width}}  {spec.kind:<7}  {default:<8}  "
                     f"{spec.range_text()}")
        lines.append(f"  {'':<{width}}  {spec.description}")
    lines += [
        "",
        "exit status: 0 after a clean shutdown (also on SIGINT or SIGTERM, in any state);",
        "2 on a configuration error at start-up (an invalid parameter or problem_file).",
    ]
    return "\n".join(lines)
