"""planner_node: plans f-TOP monitoring trajectories, replans on new inputs and limits.

Interfaces (relative names, so a namespace per vehicle works; QoS written per topic):

- subscribes ``pois`` (ftop_msgs/PoiArray; RELIABLE, VOLATILE, depth 10, so that both volatile
  and latched publishers match): a new POI set (or new noise values) replaces the current one.
  An empty ``header.frame_id`` is taken to mean ``frame_id`` (logged as a warning); any other
  frame is rejected. ``vehicle_limits`` (ftop_msgs/VehicleLimits; RELIABLE, TRANSIENT_LOCAL,
  depth 1: the tracker latches it): the autopilot's limits. ``state`` (ftop_msgs/TrackerState;
  RELIABLE, TRANSIENT_LOCAL, depth 1): what the vehicle flies (below).
- publishes ``trajectory`` (ftop_msgs/Trajectory), ``path`` (nav_msgs/Path), ``markers``
  (visualization_msgs/MarkerArray: POI discs coloured by their bound) and ``status``
  (ftop_msgs/PlannerStatus), all RELIABLE + TRANSIENT_LOCAL, depth 1.
- subscribes ``zones`` (ftop_msgs/Zones; RELIABLE, VOLATILE, depth 10): geofence and keep-out
  zones; a message replaces the zones in force (those of problem_file, or of an earlier
  message; a newer problem_file replaces them with its own) and replans, continuously as for
  new POIs. Zones are checked with the POIs (a POI disc wholly outside the fence or inside a
  keep-out is a rejected message, and the zones in force stay). ``markers`` shows them
  (namespace ``zones``). The transition into the new loop is not planned around zones: one
  that comes closer than clearance_m to a zone is dropped (the new trajectory then has no
  transition, and the tracker joins it by its own approach, as ``status`` says).
- service ``replan`` (std_srvs/Trigger): plan again; answers with the request number.

Parameters: :data:`ftop_ros.planner_settings.PARAMETERS` (``planner_node --help`` lists them).
A limit (v_max, a_max, j_max, altitude, sampling_rate_hz) comes from the problem file unless
its parameter was set; with ``use_vehicle_limits`` the vehicle's smaller limits win; ``status``
says where each came from. Integers are accepted for doubles. An invalid parameter or
problem_file at start-up is a configuration error (exit status 2); at run time an invalid value
is rejected with the reason and changes nothing.

Requests (see ftop_msgs/PlannerStatus): every input gets a request number; a rejected one gets
a failed status with it. Inputs are validated, and files loaded (in a child process bounded in
size, time and memory: :mod:`ftop_ros.problem_loading`), in the planner thread, never on the
executor, so services and parameters answer at all times. The planner thread takes every queued
request at once and plans the newest input; a newer request cancels the running plan unless
that plan replaced a cancelled one (:mod:`ftop_ros.plan_queue`), so under a stream of inputs
trajectories keep coming. Progress (stage, fraction) is published on ``status``.

Timing contract (ftop_msgs/Trajectory): a replanned trajectory has
``start_stamp >= header.stamp + planning_budget_s``: the switch time is chosen at least the
budget (plus a margin) after the transition computation starts, and checked again against the
stamp taken just before publication (recomputed for a later switch if it no longer holds). The
switch time ``t_s`` is that instant or one of the next segment boundaries of the active
trajectory (:func:`ftop_core.planning.transition.replan_within`); the new trajectory starts
with a transition from the active one's position, velocity and acceleration at ``t_s``. The
transition respects the new limits or, when no transition within them leaves the active state
(limits were lowered), the larger of the old and new limits, never above the vehicle's. The
first trajectory has no transition and starts when it is published. All stamps come from the
node's clock.

Following the tracker (:mod:`ftop_ros.tracker_following`): once a tracker ``state`` has
arrived, a transition starts only from a trajectory the vehicle is flying (tracked, or
scheduled right after the tracked one); a trajectory that was refused, never joined, or is no
longer tracked (hold, pilot, link lost, failsafe, a state older than
``tracker_state_timeout_s``) is never a transition source: the new trajectory then has no
transition, starts when it is published, and the tracker joins it by its own approach from the
measured state. ``status`` says which source a transition used (``transition_source``). When
the tracker refuses the published trajectory (``refused_trajectory_id``), the planner replans
once within the limits the refusal names (request source ``tracker``), and never again for
the trajectory of that replan. Without any tracker state (a planner alone) every published
trajectory counts as flown, as before.

A failed plan (infeasible limits, any error) publishes a ``failed`` status with the reason and
keeps the previous trajectory published; the node stays up. SIGINT or SIGTERM, in any state,
cancels the running plan and exits with status 0.
"""

from __future__ import annotations

import math
import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import rclpy

from ftop_core.stop_signals import stop_on_signals

try:
    from ftop_msgs.msg import PlannerStatus, PoiArray, TrackerState, VehicleLimits
    from ftop_msgs.msg import Trajectory as TrajectoryMsg
    from ftop_msgs.msg import Zones as ZonesMsg
except ModuleNotFoundError as missing:  # pragma: no cover - a half-built colcon workspace
    raise ModuleNotFoundError(
        f"{missing}: the interface package ftop_msgs (msg_defs/) is not built; in a colcon "
        "workspace build both packages: colcon build --base-paths src/ftop src/ftop/msg_defs"
    ) from missing
from builtin_interfaces.msg import Time
from nav_msgs.msg import Path
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Header
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from ftop_core.errors import PlanCancelled, PlanningError
from ftop_core.planning.free_space import zone_distance
from ftop_core.planning.plan import plan
from ftop_core.planning.planfile import Plan, zone_summary
from ftop_core.planning.problem import Poi, Problem, ProblemError, check_problem
from ftop_core.planning.region import Limits
from ftop_core.planning.sorties import sortie_summary
from ftop_core.planning.transition import (
    PrefixedTrajectory,
    TransitionError,
    replan_within,
    widest_limits,
)
from ftop_core.planning.vehicle_limits import cap_limits
from ftop_core.planning.zones import Zones
from ftop_ros.conversions import (
    markers_from_plan,
    ns_to_time,
    path_from_trajectory,
    problem_from_poi_array,
    trajectory_to_msg,
    zones_from_msg,
)
from ftop_ros.parameter_service import GuardedParameterService
from ftop_ros.parameter_sources import overridden_at_startup
from ftop_ros.plan_queue import CancelToken, PlanQueue
from ftop_ros.planner_settings import (
    LIMIT_NAMES,
    PARAMETERS,
    REPLAN_PARAMETERS,
    PlannerSettings,
    ResolvedLimits,
    VehicleLimitValues,
    resolve_limits,
    settings_from_parameters,
    usage,
    vehicle_limit_values,
)
from ftop_ros.problem_loading import (
    check_problem_path,
    check_single_vehicle,
    load_problem_file,
)
from ftop_ros.tracker_following import (
    ActiveTrajectory,
    TrackerView,
    TransitionSource,
    combined_limits,
    refusal_limits,
    transition_source,
)

__all__ = [
    "EXIT_CONFIGURATION_ERROR",
    "ConfigurationError",
    "PlannerNode",
    "check_area",
    "main",
    "slower_cruise",
]

NODE_NAME = "planner_node"
#: Exit status of a configuration error at start-up (invalid parameter or problem_file).
EXIT_CONFIGURATION_ERROR = 2

#: Latched state: a late subscriber gets the last message (trajectory, path, markers, status).
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: POI input: reliable, volatile (matches volatile and transient-local publishers).
POI_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

PROGRESS_INTERVAL_S = 0.2  # at most 5 progress statuses a second
MESSAGE_LIMIT = 1000  # characters of a status message or log line quoting an input
SWITCH_ATTEMPTS = 4  # transition computations before giving up on the timing contract
POI_FALLBACK = 3  # queued PoiArrays validated at most per plan (newest first)

_NS = 1_000_000_000


class ConfigurationError(Exception):
    """An invalid parameter or problem_file at start-up: the node stops (exit status 2)."""


def _transition_crossing(trajectory: PrefixedTrajectory, problem: Problem) -> str:
    """Where a transition comes closer to a zone than clearance_m ("" if it does not).

    Dense samples (every clearance / (50 v_max) s) against the zones as given.
    """
    zones = problem.zones
    duration = trajectory.transition_duration
    if zones is None or duration <= 0.0:
        return ""
    step = zones.clearance_m / (50.0 * problem.vehicle.v_max)
    times = np.append(np.arange(0.0, duration, step), duration)
    distance, names = zone_distance(trajectory.sample(times).position[:, :2], zones)
    if not distance.size:
        return ""
    k = int(np.argmin(distance.min(axis=0)))
    closest = float(distance[:, k].min())
    if closest >= zones.clearance_m * (1.0 - 1e-6):
        return ""
    return f"comes {closest:.2f} m from {names[k]} (clearance_m {zones.clearance_m:g} m)"


def check_area(pois: Sequence[Poi], half_size: float) -> None:
    """Raise ProblemError if a POI lies outside the square |x|, |y| <= half_size (m)."""
    for poi in pois:
        if max(abs(poi.position[0]), abs(poi.position[1])) > half_size:
            raise ProblemError(
                f"POI '{_cut(poi.id, 80)}' at ({poi.position[0]:g}, {poi.position[1]:g}) m is "
                f"outside the planning area |x|, |y| <= {half_size:g} m (parameter "
                "area_half_size_m)"
            )


def _check_count(count: int, settings: PlannerSettings, what: str) -> None:
    if count > settings["max_pois"]:
        raise ProblemError(
            f"{what}: {count} POIs is more than max_pois = {settings['max_pois']}"
        )


def slower_cruise(result: Plan) -> tuple[float, float, bool, str]:
    """(fastest link speed, slowest link speed (m/s), slower-cruise fallback used, why).

    From the plan's link speeds and slowdowns (:class:`ftop_core.planning.planfile.Plan`):
    the fallback slows the links into and out of a region that is infeasible at their speed.
    """
    fastest = float(result.cruise_speed if result.cruise_speed is not None else result.v_max)
    slowest = float(min(result.link_speeds)) if result.link_speeds else fastest
    if not result.slowdowns:
        return fastest, slowest, False, ""
    return fastest, slowest, True, _cut(result.cruise_note, 400)


def _cut(text: object, limit: int = MESSAGE_LIMIT) -> str:
    text = str(text)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def _float_range(low: float, high: float) -> list[FloatingPointRange]:
    return [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]


@dataclass(frozen=True)
class _Request:
    """One input, with a snapshot of everything the node knew when it came."""

    request_id: int
    source: str  # "pois", "problem_file", "parameters", "replan", "vehicle_limits", "zones",
    # "tracker", "start-up"
    reason: str
    settings: PlannerSettings
    explicit: frozenset[str]
    vehicle_limits: VehicleLimitValues | None
    message: PoiArray | None = None  # source "pois"
    path: str | None = None  # source "problem_file" ("" = no file)
    stamp: Time | None = None  # source "pois": the array's header stamp
    zones: ZonesMsg | None = None  # source "zones"


@dataclass(frozen=True)
class _Input:
    """The current POIs and where they came from."""

    pois: tuple[Poi, ...]
    origin: str


@dataclass(frozen=True)
class _Active:
    """The trajectory currently published (and assumed flown)."""

    trajectory_id: int
    trajectory: PrefixedTrajectory
    start_ns: int
    plan: Plan
    problem: Problem
    limits: Limits  # the largest limits anywhere on it (loop and transition)
    resolved: ResolvedLimits
    source: TransitionSource  # where its transition starts (from_id 0: none)
    refusal_replan: bool = False  # planned for the tracker's refusal of its predecessor


class PlannerNode(Node):
    """ROS face of :func:`ftop_core.planning.plan.plan` (see the module docstring).

    Raises ConfigurationError (from the constructor) for invalid parameters or problem_file.
    """

    def __init__(self, *, stop: threading.Event | None = None, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, start_parameter_services=False, **kwargs)
        self._parameter_service = GuardedParameterService(self)
        self._stop = stop if stop is not None else threading.Event()
        self._explicit: set[str] = set()
        self._declare_parameters()
        try:
            self._settings = settings_from_parameters(self._parameter_values())
        except ValueError as error:
            raise ConfigurationError(f"invalid parameter: {error}") from None

        self._queue: PlanQueue[_Request] = PlanQueue()
        self._request_lock = threading.Lock()
        self._request_count = 0
        self._status_lock = threading.Lock()
        self._state_lock = threading.Lock()
        self._vehicle_limits: VehicleLimitValues | None = None
        # The tracker's latest state (one reference, replaced by the executor), the limits its
        # last refusal named (they cap every plan until the vehicle's limits change) and the
        # trajectories whose refusal has been answered.
        self._tracker: TrackerView | None = None
        self._refusal_limits: VehicleLimitValues | None = None
        self._refusals_answered: set[int] = set()
        # Worker-owned state (read elsewhere under _state_lock or as one reference).
        self._input: _Input | None = None
        self._file_problem: Problem | None = None
        self._zones: Zones | None = None  # the zones in force
        self._zones_origin = ""
        self._active: _Active | None = None
        self._trajectory_count = 0
        self._last_planning_time = 0.0

        self._trajectory_pub = self.create_publisher(TrajectoryMsg, "trajectory", LATCHED_QOS)
        self._path_pub = self.create_publisher(Path, "path", LATCHED_QOS)
        self._markers_pub = self.create_publisher(MarkerArray, "markers", LATCHED_QOS)
        self._status_pub = self.create_publisher(PlannerStatus, "status", LATCHED_QOS)
        self._pois_sub = self.create_subscription(PoiArray, "pois", self._on_pois, POI_QOS)
        self.create_subscription(VehicleLimits, "vehicle_limits", self._on_vehicle_limits,
                                 LATCHED_QOS)
        self._state_sub = self.create_subscription(TrackerState, "state", self._on_tracker_state,
                                                   LATCHED_QOS)
        self.create_subscription(ZonesMsg, "zones", self._on_zones, POI_QOS)
        self.create_service(Trigger, "replan", self._on_replan)
        self.add_pre_set_parameters_callback(self._coerce_parameters)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        path = self._settings["problem_file"]
        if path:  # at start-up, before spinning: a bad file is a configuration error
            try:
                problem = self._load_file(path, self._settings)
            except ProblemError as error:
                raise ConfigurationError(f"problem_file rejected: {error}") from None
            self._file_problem = problem
            self._input = _Input(problem.pois, f"problem_file {path}")
            self._zones, self._zones_origin = problem.zones, f"problem_file {path}"
        self._worker = threading.Thread(target=self._work, name="ftop-planner")
        self._worker.start()
        if path:
            self._submit("start-up", f"start-up: {len(problem.pois)} POIs from {path}")
        else:
            text = (f"waiting for POIs: set problem_file or publish ftop_msgs/PoiArray on "
                    f"{self._pois_sub.topic_name}")
            self.get_logger().info(text)
            self._publish_status(PlannerStatus.STATE_IDLE, None, text)
        if self.get_parameter("use_sim_time").value:
            self._clock_check = self.create_timer(
                3.0, self._check_sim_clock, clock=Clock(clock_type=ClockType.STEADY_TIME)
            )

    # ------------------------------------------------------------------------------ parameters

    def _declare_parameters(self) -> None:
        """Declare every parameter once; raise ConfigurationError listing every bad override."""
        overrides: dict[str, Parameter] = self._parameter_overrides
        self._explicit |= overridden_at_startup(self, PARAMETERS)
        errors = []
        for spec in PARAMETERS.values():
            descriptor = ParameterDescriptor(
                name=spec.name, read_only=spec.read_only,
                description=f"{spec.description} Accepted: {spec.range_text()}.",
            )
            if spec.kind == "double":
                descriptor.type = ParameterType.PARAMETER_DOUBLE
                if spec.low is not None and spec.high is not None:
                    descriptor.floating_point_range = _float_range(spec.low, spec.high)
            elif spec.kind == "integer":
                descriptor.type = ParameterType.PARAMETER_INTEGER
                if spec.low is not None and spec.high is not None:
                    descriptor.integer_range = [IntegerRange(
                        from_value=int(spec.low), to_value=int(spec.high), step=1)]
            elif spec.kind == "bool":
                descriptor.type = ParameterType.PARAMETER_BOOL
            else:
                descriptor.type = ParameterType.PARAMETER_STRING
            override = overrides.get(spec.name)
            if override is not None:
                if spec.kind == "double" and override.type_ == Parameter.Type.INTEGER:
                    overrides[spec.name] = Parameter(
                        spec.name, Parameter.Type.DOUBLE, float(override.value)
                    )
            try:
                self.declare_parameter(spec.name, spec.default, descriptor)
            except InvalidParameterTypeException:
                value = overrides[spec.name].value
                errors.append(f"{spec.name}: expected a {spec.kind}, got {_cut(repr(value), 80)}")
                self.declare_parameter(spec.name, spec.default, descriptor, ignore_override=True)
            except InvalidParameterValueException:
                value = overrides[spec.name].value
                errors.append(f"{spec.name}: {_cut(repr(value), 80)} is out of range "
                              f"{spec.range_text()}")
                self.declare_parameter(spec.name, spec.default, descriptor, ignore_override=True)
        unknown = sorted(name for name in overrides if not self.has_parameter(name))
        if unknown:
            self.get_logger().warning(
                "ignoring parameters this node does not have: " + ", ".join(unknown)
                + " (planner_node --help lists its parameters)"
            )
        if errors:
            raise ConfigurationError("invalid parameters: " + "; ".join(errors))

    def _parameter_values(self, changes: Sequence[Parameter] = ()) -> dict[str, Any]:
        values = {name: self.get_parameter(name).value for name in PARAMETERS}
        values.update({p.name: p.value for p in changes if p.name in PARAMETERS})
        return values

    @staticmethod
    def _coerce_parameters(parameters: list[Parameter]) -> list[Parameter]:
        """Integers for doubles become doubles (``ros2 param set ... v_max 10``)."""
        coerced = []
        for parameter in parameters:
            spec = PARAMETERS.get(parameter.name)
            if spec is not None and spec.kind == "double" and \
                    parameter.type_ == Parameter.Type.INTEGER:
                parameter = Parameter(parameter.name, Parameter.Type.DOUBLE,
                                      float(parameter.value))
            coerced.append(parameter)
        return coerced

    def _validate_parameters(self, changes: list[Parameter]) -> SetParametersResult:
        """Reject invalid values with a reason (types and ranges are checked by rclpy first)."""
        try:
            settings = settings_from_parameters(self._parameter_values(changes))
            if any(p.name == "problem_file" for p in changes) and settings["problem_file"]:
                check_problem_path(settings["problem_file"])  # cheap; loading comes later
        except (ValueError, ProblemError) as error:
            return SetParametersResult(successful=False, reason=_cut(error, 500))
        except Exception as error:  # noqa: BLE001 - answer, never end the spin loop
            self.get_logger().error(f"parameter check failed: {type(error).__name__}: {error}")
            return SetParametersResult(successful=False,
                                       reason=_cut(f"{type(error).__name__}: {error}", 500))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, changes: list[Parameter]) -> None:
        names = {p.name for p in changes} & set(PARAMETERS)
        if not names:
            return
        self._explicit |= names
        self._settings = settings_from_parameters(self._parameter_values())
        if "problem_file" in names:
            path = self._settings["problem_file"]
            self._submit("problem_file", f"problem_file set: {path or '(none)'}", path=path)
        elif names & REPLAN_PARAMETERS:
            self._submit("parameters",
                         "parameters changed: " + ", ".join(sorted(names & REPLAN_PARAMETERS)))

    def _check_sim_clock(self) -> None:
        self._clock_check.cancel()
        if self.get_clock().now().nanoseconds == 0:
            self.get_logger().warning(
                "use_sim_time is true and no /clock has arrived: every stamp (trajectory, "
                "status) is 0 until one does"
            )

    # --------------------------------------------------------------------------------- inputs

    def _on_pois(self, message: PoiArray) -> None:
        settings = self._settings
        frame = message.header.frame_id
        try:
            _check_count(len(message.pois), settings, "rejected PoiArray")
            if frame not in ("", settings.frame_id):
                raise ProblemError(f"rejected PoiArray: frame_id '{_cut(frame, 80)}' is not the "
                                   f"planning frame '{settings.frame_id}'")
        except ProblemError as error:
            self._reject_new("pois", str(error), stamp=message.header.stamp)
            return
        note = ""
        if frame == "":
            note = f" (empty frame_id taken as '{settings.frame_id}')"
            self.get_logger().warning(
                f"PoiArray with an empty header.frame_id: taken as '{settings.frame_id}'",
                throttle_duration_sec=10.0,
            )
        self._submit("pois", f"pois: {len(message.pois)} POIs received{note}",
                     message=message, stamp=message.header.stamp)

    def _on_zones(self, message: ZonesMsg) -> None:
        count = len(message.keep_out)
        fence = f"a fence of {len(message.fence)} vertices" if message.fence else "no fence"
        self._submit("zones", f"zones: {fence}, {count} keep-out zones received",
                     zones=message)

    def _on_vehicle_limits(self, message: VehicleLimits) -> None:
        try:
            values = vehicle_limit_values(message.autopilot, message.v_max, message.a_max,
                                          message.lean_angle_max, message.j_max)
        except ValueError as error:
            self._reject_new("vehicle_limits", f"rejected vehicle_limits: {error}")
            return
        if values == self._vehicle_limits:
            return
        self._vehicle_limits = values
        self._refusal_limits = None  # a refusal judged the old limits
        known = ", ".join(
            f"{name} {getattr(values, name):.4g}"
            for name in ("v_max", "a_max", "lean_angle_max", "j_max")
            if getattr(values, name) is not None
        ) or "none known"
        text = f"vehicle_limits from {values.autopilot or 'the vehicle'}: {known}"
        if not self._settings["use_vehicle_limits"]:
            self.get_logger().info(f"{text} (not used: use_vehicle_limits is false)")
            return
        self._submit("vehicle_limits", text)

    def _on_tracker_state(self, message: TrackerState) -> None:
        """Follow what the vehicle flies; answer a refusal of the published trajectory once."""
        try:
            refused = tuple(
                (str(q), float(v), float(limit)) for q, v, limit in zip(
                    message.refused_quantities, message.refused_values, message.refused_limits,
                    strict=True)
            )
        except ValueError:
            refused = ()  # malformed lists: the refusal's limits cannot be read
        view = TrackerView(str(message.phase_name), int(message.trajectory_id),
                           int(message.refused_trajectory_id), refused, str(message.message),
                           time.monotonic())
        previous, self._tracker = self._tracker, view
        if previous is None:
            self.get_logger().info(f"following the tracker's state on "
                                   f"{self._state_sub.topic_name} (phase {view.phase})")
        active = self._active
        refused_id = view.refused_trajectory_id
        if active is None or refused_id != active.trajectory_id or (
            refused_id in self._refusals_answered
        ):
            return
        self._refusals_answered.add(refused_id)
        self._answer_refusal(active, view)

    def _answer_refusal(self, active: _Active, view: TrackerView) -> None:
        """Replan once within the limits a refusal names; never for a refusal replan's own."""
        named = "; ".join(f"{q} {v:.4g} > {limit:.4g}" for q, v, limit in view.refused)
        what = f"the tracker refused trajectory {active.trajectory_id} ({named or view.message})"
        if active.refusal_replan:
            self._reject_new("tracker", f"{what}, which was planned within the limits of its "
                             "refusal of the previous trajectory: not replanning again (check "
                             "the tracker's limits against vehicle_limits)")
            return
        if not self._settings["use_vehicle_limits"]:
            self._reject_new("tracker", f"{what}: not replanning (use_vehicle_limits is false)")
            return
        limits = refusal_limits(view.refused)
        if isinstance(limits, str):
            self._reject_new("tracker", f"{what}: {limits}")
            return
        self._refusal_limits = combined_limits(self._refusal_limits, limits)
        self._submit("tracker", f"{what}: replanning within those limits")

    def _vehicle_caps(self) -> VehicleLimitValues | None:
        """The vehicle's limits and those of the tracker's last refusal, together."""
        return combined_limits(self._vehicle_limits, self._refusal_limits)

    def _on_replan(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        del request
        if self._input is None and not self._queue.busy():
            response.success = False
            response.message = "no POIs to plan: set problem_file or publish on `pois`"
            return response
        request_id = self._submit("replan", "replan service called")
        response.success = True
        response.message = f"replanning (request {request_id})"
        return response

    def _next_request_id(self) -> int:
        with self._request_lock:
            self._request_count += 1
            return self._request_count

    def _submit(self, source: str, reason: str, *, message: PoiArray | None = None,
                path: str | None = None, stamp: Time | None = None,
                zones: ZonesMsg | None = None) -> int:
        """Queue a request with a snapshot of the current settings (newest wins)."""
        request = _Request(
            self._next_request_id(), source, reason, self._settings, frozenset(self._explicit),
            self._vehicle_caps(), message=message, path=path, stamp=stamp, zones=zones,
        )
        self.get_logger().info(f"request {request.request_id}: {reason}")
        self._publish_status(PlannerStatus.STATE_PLANNING, request, reason, stage="queued")
        if self._queue.submit(request, f"superseded by request {request.request_id}"):
            self.get_logger().info(f"the running plan is cancelled for request "
                                   f"{request.request_id}")
        return request.request_id

    def _reject_new(self, source: str, reason: str, stamp: Time | None = None) -> None:
        """A rejected input that never reaches the planner thread: a failed status of its own."""
        request = _Request(self._next_request_id(), source, reason, self._settings,
                           frozenset(self._explicit), self._vehicle_caps(), stamp=stamp)
        self._fail(request, reason)

    # --------------------------------------------------------------------------------- worker

    def _load_file(self, path: str, settings: PlannerSettings) -> Problem:
        """Load and check a problem file off the executor (raises ProblemError)."""
        problem = load_problem_file(path, timeout_s=settings["problem_file_timeout_s"],
                                    stop=self._stop)
        check_single_vehicle(problem, path)
        _check_count(len(problem.pois), settings, path)
        check_area(problem.pois, settings["area_half_size_m"])
        return problem

    def _work(self) -> None:
        while True:
            taken = self._queue.take()
            if taken is None:
                return
            batch, token = taken
            try:
                self._run(batch, token)
            except PlanCancelled as cancelled:
                if not self._stop.is_set():
                    self.get_logger().info(
                        f"request {batch[-1].request_id} cancelled: {cancelled}"
                    )
            except Exception as error:  # noqa: BLE001 - a defect must not end the planner
                self.get_logger().error("planner thread: " + traceback.format_exc())
                self._fail(batch[-1], f"internal error: {type(error).__name__}: {error}")
            finally:
                self._queue.done(token)

    def _inputs(
        self, batch: Sequence[_Request]
    ) -> tuple[bool, set[int], ResolvedLimits]:
        """Validate the batch's newest file and newest valid PoiArray and commit them.

        Only the newest problem_file request of a batch is loaded (older ones are superseded:
        a load may take seconds). PoiArrays are tried newest first, older ones (up to
        POI_FALLBACK in all) only if the newer is rejected, as if each had been applied in
        turn; each rejected one gets its failed status, older ones are superseded.
        Returns (anything to plan, ids of rejected requests, the limits to plan with).
        """
        newest = batch[-1]
        settings = newest.settings
        rejected: set[int] = set()
        file_result: tuple[_Request, Problem | None] | None = None
        files = [r for r in batch if r.source == "problem_file"]
        self._supersede(files[:-1])
        if files:
            request = files[-1]
            if not request.path:
                file_result = (request, None)
            else:
                self._publish_status(PlannerStatus.STATE_PLANNING, request, request.reason,
                                     stage="loading")
                try:
                    file_result = (request, self._load_file(request.path, settings))
                except ProblemError as error:
                    rejected.add(request.request_id)
                    self._fail(request, f"problem_file rejected: {error}", stage="loading")
        with self._state_lock:
            file_id = -1
            if file_result is not None:
                request, problem = file_result
                self._file_problem = problem
                if problem is not None:
                    file_id = request.request_id
                    self._input = _Input(problem.pois, f"problem_file {request.path}")
                    self._zones = problem.zones
                    self._zones_origin = f"problem_file {request.path}"
            file_problem = self._file_problem
        resolved = resolve_limits(settings, newest.explicit, file_problem, newest.vehicle_limits)
        pois_result: tuple[_Request, tuple[Poi, ...]] | None = None
        arrays = [r for r in batch if r.source == "pois"]
        self._supersede(arrays[:-POI_FALLBACK])
        for request in reversed(arrays[-POI_FALLBACK:]):
            assert request.message is not None
            try:
                problem = problem_from_poi_array(
                    request.message, resolved.vehicle, resolved.sampling_rate,
                    frame_id=settings.frame_id,
                )
                check_area(problem.pois, settings["area_half_size_m"])
            except Exception as error:  # noqa: BLE001 - any message is survived and answered
                rejected.add(request.request_id)
                kind = "" if isinstance(error, ProblemError) else f"{type(error).__name__}: "
                self._fail(request, f"rejected PoiArray: {kind}{_cut(error)}",
                           stage="validating")
                continue
            pois_result = (request, problem.pois)
            break
        if pois_result is not None and pois_result[0].request_id > file_id:
            with self._state_lock:
                request, pois = pois_result
                self._input = _Input(pois, f"the PoiArray of request {request.request_id}")
        zones_requests = [r for r in batch if r.source == "zones" and r.request_id > file_id]
        self._supersede([r for r in batch if r.source == "zones" and r.request_id <= file_id]
                        + zones_requests[:-1])
        if zones_requests:
            self._zones_input(zones_requests[-1], resolved, rejected)
        changed = file_result is not None or pois_result is not None or any(
            r.source not in ("pois", "problem_file") and r.request_id not in rejected
            for r in batch
        )
        return changed, rejected, resolved

    def _zones_input(self, request: _Request, resolved: ResolvedLimits,
                     rejected: set[int]) -> None:
        """Check a Zones message with the current POIs and put it in force (or reject it)."""
        assert request.zones is not None
        try:
            zones = zones_from_msg(request.zones, frame_id=request.settings.frame_id)
            with self._state_lock:
                current = self._input
            if current is not None and zones is not None:
                check_problem(Problem(current.pois, resolved.vehicle, resolved.sampling_rate,
                                      resolved.endurance, zones))
        except Exception as error:  # noqa: BLE001 - any message is survived and answered
            rejected.add(request.request_id)
            kind = "" if isinstance(error, ProblemError) else f"{type(error).__name__}: "
            self._fail(request, f"rejected Zones: {kind}{_cut(error)}", stage="validating")
            return
        with self._state_lock:
            self._zones = zones
            self._zones_origin = f"the Zones of request {request.request_id}"

    def _supersede(self, requests: Sequence[_Request]) -> None:
        if requests:
            ids = ", ".join(str(r.request_id) for r in requests[-10:])
            more = f" (and {len(requests) - 10} more)" if len(requests) > 10 else ""
            self.get_logger().info(f"requests {ids}{more} superseded by newer "
                                   f"{requests[0].source} inputs")

    def _run(self, batch: Sequence[_Request], token: CancelToken) -> None:
        changed, rejected, resolved = self._inputs(batch)
        token.check()
        if not changed:
            return  # only rejected inputs: nothing new to plan
        report = [r for r in batch if r.request_id not in rejected][-1]
        with self._state_lock:
            current = self._input
        if current is None:
            text = "waiting for POIs: set problem_file or publish on `pois`"
            self.get_logger().info(f"request {report.request_id}: {text}")
            self._publish_status(PlannerStatus.STATE_IDLE, report, text)
            return
        settings = batch[-1].settings
        with self._state_lock:
            zones, zones_origin = self._zones, self._zones_origin
        problem = Problem(current.pois, resolved.vehicle, resolved.sampling_rate,
                          resolved.endurance, zones)
        what = f"{len(problem.pois)} POIs from {current.origin}"
        if zones is not None:
            what += (f" with {len(zones.keep_out)} keep-out zones"
                     f"{' and a fence' if zones.fence is not None else ''} from {zones_origin}")
        active = self._active
        if (active is not None and all(r.source == "vehicle_limits" for r in batch)
                and active.problem == problem):
            # the vehicle's limits do not lower any limit in force: the plan stands
            text = (f"trajectory {active.trajectory_id} stands: the vehicle's limits do not "
                    f"change it ({resolved.summary()})")
            self.get_logger().info(f"request {report.request_id}: {text}")
            self._publish_status(PlannerStatus.STATE_OK, report, text, limits=resolved)
            return
        notes = f"; {', '.join(resolved.notes)}" if resolved.notes else ""
        self.get_logger().info(
            f"request {report.request_id}: planning {what} with {resolved.summary()}{notes}"
        )
        started = time.perf_counter()
        last = [0.0]

        def progress(stage: str, fraction: float) -> None:
            token.check()
            now = time.monotonic()
            if now - last[0] >= PROGRESS_INTERVAL_S:
                last[0] = now
                self._publish_status(PlannerStatus.STATE_PLANNING, report, f"planning {what}",
                                     stage=stage, fraction=fraction, limits=resolved)

        progress("tour", 0.0)
        try:
            result = plan(problem, settings.options, progress=progress)
            published = self._publish_plan(
                result, problem, resolved, settings, report, progress, token, started,
                refusal_replan=any(r.source == "tracker" for r in batch))
        except PlanCancelled:
            raise
        except Exception as error:  # noqa: BLE001 - any planning error is reported, not raised
            self._last_planning_time = time.perf_counter() - started
            kind = "" if isinstance(error, (PlanningError, ProblemError)) else (
                f"{type(error).__name__}: "
            )
            self._fail(report, f"planning failed: {kind}{_cut(error)}", stage="",
                       limits=resolved)
            return
        _, _, slower, why = slower_cruise(result)
        active = published
        mission = ("" if result.sorties is None else
                   f"; {sortie_summary(result.sorties)} ({resolved.endurance_source})")
        if "zones" in result.stats:
            mission += f"; {zone_summary(result.stats['zones'])}"
        text = (
            f"trajectory {active.trajectory_id}: {what}, loop {result.loop_time:g} s, worst "
            f"bound {result.max_variance:.6g}{mission}, {resolved.summary()}{notes}"
            + (f"; slower cruise: {why}" if slower else f", {result.cruise_note}")
            + f", transition {active.trajectory.transition_duration:.3f} s from "
            f"{active.source.text}, planned in {self._last_planning_time:.2f} s "
            f"({report.reason})"
        )
        if slower:
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)
        self._publish_status(PlannerStatus.STATE_OK, report, text, limits=resolved)

    def _publish_plan(
        self, result: Plan, problem: Problem, resolved: ResolvedLimits,
        settings: PlannerSettings, report: _Request, progress: Callable[[str, float], None],
        token: CancelToken, started: float, *, refusal_replan: bool = False,
    ) -> _Active:
        """Join the active trajectory (timing contract) and publish; the new active one.

        The transition starts from the published trajectory only when the vehicle flies it
        (:func:`ftop_ros.tracker_following.transition_source`); otherwise, or when no
        transition within the vehicle's limits leaves it, the new trajectory has none and the
        tracker joins it by its own approach. A planner alone (no tracker state ever seen)
        behaves as before: a transition from the published trajectory, or a planning error.
        """
        loop = result.flown_trajectory  # the loop, or the whole mission cycle (sorties)
        vehicle = resolved.vehicle
        limits = Limits(vehicle.v_max, vehicle.a_max, vehicle.j_max)
        clock = self.get_clock()
        active = self._active
        budget_ns = settings.planning_budget_ns
        margin_ns = budget_ns // 4
        ceiling = self._ceiling(report, settings)
        self._wait_for_clock(report, progress)
        for attempt in range(SWITCH_ATTEMPTS):
            progress("transition", attempt / SWITCH_ATTEMPTS)
            begin_ns = clock.now().nanoseconds
            trajectory, flown, start_ns = PrefixedTrajectory(loop=loop), limits, None
            join_phase = 0.0
            following = self._tracker is not None
            source = transition_source(
                None if active is None else ActiveTrajectory(active.trajectory_id,
                                                             active.source.from_id),
                self._tracker, time.monotonic(), settings["tracker_state_timeout_s"],
            )
            if active is not None and source.from_id:
                earliest_ns = max(begin_ns + budget_ns + margin_ns, active.start_ns)
                try:
                    switch, transition = replan_within(
                        active.trajectory, (earliest_ns - active.start_ns) / _NS, loop, limits,
                        active_limits=active.limits, ceiling=ceiling if following else None,
                    )
                except TransitionError as error:
                    if not following:
                        raise
                    source = TransitionSource(0, (
                        f"none: no transition from trajectory {active.trajectory_id} within "
                        f"the vehicle's limits ({_cut(error, 300)}); the tracker joins by its "
                        "own approach"))
                else:
                    crossing = _transition_crossing(transition.trajectory, problem)
                    if crossing:
                        source = TransitionSource(0, (
                            f"none: the transition from trajectory {active.trajectory_id} "
                            f"{crossing} (transitions are not planned around zones yet); the "
                            "tracker joins by its own approach"))
                    else:
                        start_ns = active.start_ns + round(switch * _NS)
                        trajectory = transition.trajectory
                        flown = widest_limits(limits, transition.limits)
                        join_phase = transition.join_phase
            message = trajectory_to_msg(
                trajectory, result, trajectory_id=self._trajectory_count + 1,
                start_ns=start_ns or 0, stamp_ns=0, frame_id=settings.frame_id,
                loop_origin=join_phase,
                problem=problem,
            )
            stamp_ns = clock.now().nanoseconds
            if start_ns is None or start_ns - stamp_ns >= budget_ns:
                break
            # Too slow (a loaded machine): switch later, with a margin the size of this try.
            margin_ns = max(2 * margin_ns, 2 * (stamp_ns - begin_ns))
        else:
            raise PlanningError(
                f"the transition could not be computed within planning_budget_s = "
                f"{settings['planning_budget_s']:g} s (tried {SWITCH_ATTEMPTS} times); "
                "increase it"
            )
        token.finish()  # published from here on, whatever comes in
        if start_ns is None:  # no transition: the trajectory starts when it is published
            start_ns = stamp_ns
        if not source.from_id and active is not None:
            self.get_logger().info(f"trajectory {self._trajectory_count + 1}: no transition "
                                   f"({source.text})")
        message.header.stamp = ns_to_time(stamp_ns)
        message.start_stamp = ns_to_time(start_ns)
        self._trajectory_count += 1
        self._trajectory_pub.publish(message)
        self._last_planning_time = time.perf_counter() - started
        published = _Active(self._trajectory_count, trajectory, start_ns, result, problem,
                            flown, resolved, source, refusal_replan)
        self._active = published
        self._path_pub.publish(path_from_trajectory(
            trajectory, start_ns=start_ns, stamp_ns=stamp_ns, frame_id=settings.frame_id,
            spacing=settings["path_spacing_s"],
        ))
        self._markers_pub.publish(
            markers_from_plan(problem, result, stamp_ns=stamp_ns, frame_id=settings.frame_id)
        )
        return published

    @staticmethod
    def _ceiling(report: _Request, settings: PlannerSettings) -> Limits | None:
        """The vehicle's caps as limits (inf where unknown), or None when they are not used."""
        caps = report.vehicle_limits
        if caps is None or not settings["use_vehicle_limits"]:
            return None
        capped = cap_limits(math.inf, math.inf, None, caps)
        return Limits(capped.v_max, capped.a_max, capped.j_max)

    def _wait_for_clock(self, report: _Request, progress: Callable[[str, float], None]) -> None:
        """With use_sim_time, publish nothing before the first /clock (stamps would be 0)."""
        if self.get_clock().now().nanoseconds > 0:
            return
        self.get_logger().warning(
            f"request {report.request_id}: planned; waiting for /clock (use_sim_time is true) "
            "before publishing"
        )
        self._publish_status(PlannerStatus.STATE_PLANNING, report,
                             "planned; waiting for /clock (use_sim_time is true)",
                             stage="waiting for /clock")
        while self.get_clock().now().nanoseconds == 0:
            progress("waiting for /clock", 0.0)  # raises if cancelled
            self._stop.wait(0.05)

    # ----------------------------------------------------------------------------- publishing

    def _fail(self, request: _Request, reason: str, *, stage: str = "",
              limits: ResolvedLimits | None = None) -> None:
        reason = _cut(reason)
        self.get_logger().error(f"request {request.request_id}: {reason}")
        self._publish_status(PlannerStatus.STATE_FAILED, request, reason, stage=stage,
                             limits=limits)

    def _publish_status(
        self, state: int, request: _Request | None, message: str, *, stage: str = "",
        fraction: float = 0.0, limits: ResolvedLimits | None = None,
    ) -> None:
        """Publish a status (from either thread) with the published trajectory's figures."""
        active = self._active
        status = PlannerStatus(
            header=Header(stamp=ns_to_time(self.get_clock().now().nanoseconds),
                          frame_id=self._settings.frame_id),
            state=state,
            message=_cut(message),
            stage=stage,
            fraction=float(min(max(fraction, 0.0), 1.0)),
            planning_time=float(self._last_planning_time),
        )
        if request is not None:
            status.request_id = request.request_id
            status.source = request.source
            if request.stamp is not None:
                status.input_stamp = request.stamp
        if active is not None:
            status.trajectory_id = active.trajectory_id
            status.loop_time = float(active.plan.loop_time)
            status.worst_bound = float(active.plan.max_variance if active.plan.sorties is None
                                       else active.plan.sorties.max_variance)
            (status.cruise_speed, status.slowest_link_speed, status.slower_cruise,
             status.slower_cruise_reason) = slower_cruise(active.plan)
            status.transition_from_id = int(active.source.from_id)
            status.transition_source = _cut(active.source.text, 400)
            sorties = active.plan.sorties
            if sorties is not None:
                status.sorties = True
                status.cycle_bound = float(sorties.max_variance)
                status.continuous_bound = float(sorties.continuous_max_variance)
                status.cycle_period = float(sorties.cycle_period)
                status.sortie_time = float(sorties.sortie_time)
                status.loop_passes = int(sorties.passes)
        shown = limits if limits is not None else (active.resolved if active else None)
        if shown is not None:
            for name in LIMIT_NAMES:
                setattr(status, name, shown.value(name))
                setattr(status, f"{name}_source", shown.sources[name])
        with self._status_lock:
            self._status_pub.publish(status)

    def destroy_node(self) -> None:
        """Cancel the running plan, stop the planner thread, then destroy the node."""
        self._stop.set()
        self._queue.stop()
        self._worker.join(timeout=10.0)
        if self._worker.is_alive():  # pragma: no cover - a plan that ignores cancellation
            self.get_logger().error("the planner thread did not stop within 10 s")
        super().destroy_node()


def _user_arguments(argv: Sequence[str]) -> list[str]:
    """The arguments that are not ROS arguments (between the program and --ros-args)."""
    user = []
    for argument in argv[1:]:
        if argument == "--ros-args":
            break
        user.append(argument)
    return user


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run ftop_ros planner_node``: init, spin, clean shutdown.

    ``-h``/``--help`` prints the usage and exits 0. rclpy's own signal handlers are off (see
    shared notes: they occasionally end in an RCLError); SIGINT and SIGTERM end the spin loop,
    cancel the running plan and stop the planner thread, and the process exits 0. A
    configuration error at start-up exits 2 with one line naming it.
    """
    argv = list(sys.argv if args is None else args)
    program = "planner_node"
    extra = _user_arguments(argv)
    if "-h" in extra or "--help" in extra:
        try:
            print(usage(program), flush=True)
        except BrokenPipeError:  # `planner_node --help | head`
            pass
        return 0
    if extra:
        print(f"{program}: error: unrecognized arguments: {' '.join(extra)} "
              f"(parameters go after --ros-args: -p NAME:=VALUE; see --help)", file=sys.stderr)
        return EXIT_CONFIGURATION_ERROR
    stop = stop_on_signals()
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as error:  # noqa: BLE001 - malformed --ros-args
        print(f"{program}: error: {error}", file=sys.stderr)
        return EXIT_CONFIGURATION_ERROR
    node = None
    executor = SingleThreadedExecutor()
    try:
        try:
            node = PlannerNode(stop=stop)
        except (ConfigurationError, InvalidParameterTypeException,
                InvalidParameterValueException) as error:
            print(f"{program}: configuration error: {error}", file=sys.stderr)
            return EXIT_CONFIGURATION_ERROR
        except PlanCancelled:
            return 0  # stopped while loading the start-up problem file
        executor.add_node(node)
        while rclpy.ok() and not stop.is_set():
            try:
                executor.spin_once(timeout_sec=0.1)
            except (KeyboardInterrupt, ExternalShutdownException):
                break
            except Exception:  # noqa: BLE001 - nothing raised in a callback ends the spin loop
                node.get_logger().error("callback failed: " + traceback.format_exc(limit=8))
        return 0
    finally:
        executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
