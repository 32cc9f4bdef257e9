"""planner_node: plans f-TOP monitoring trajectories and replans on new POIs or parameters.

Interfaces (relative names, so a namespace per vehicle works; QoS written per topic):

- subscribes ``pois`` (ftop_msgs/PoiArray; RELIABLE, VOLATILE, depth 10, so that both volatile
  and latched publishers match): a new POI set, or new noise values, replaces the current one
  and triggers a replan. Arrays are validated on arrival (ftop_core's problem validation plus
  the ``area_half_size_m`` bound); an invalid one is reported on ``status`` and ignored.
- publishes ``trajectory`` (ftop_msgs/Trajectory), ``path`` (nav_msgs/Path, sampled),
  ``markers`` (visualization_msgs/MarkerArray: POI discs coloured by their bound) and
  ``status`` (ftop_msgs/PlannerStatus), all RELIABLE + TRANSIENT_LOCAL, depth 1: a late
  tracker, RViz or recorder gets the current one.
- service ``replan`` (std_srvs/Trigger): plan again with the current POIs and parameters.

Parameters and the problem file: ``problem_file`` supplies the POIs; the node's own parameters
(v_max, a_max, j_max, sampling_rate_hz, altitude) always win over the file's ``vehicle`` and
``sampling`` sections (a difference is logged). The POI set is the latest of the problem file
(when ``problem_file`` is set) and a ``pois`` message.

Planning runs in one worker thread, never on the executor, so parameter and service calls are
answered while planning. A newer request supersedes an older one: the optimiser cannot be
interrupted, so a plan that finishes after a newer request arrived is discarded unpublished.

Replanning while flying (timing contract, see ftop_msgs/Trajectory): after the optimiser
returns, the earliest switch time is ``now + planning_budget_s`` (never before the active
trajectory's start); the switch time ``t_s`` is that instant or, if no feasible transition
leaves from there, one of the next segment boundaries of the active trajectory
(:func:`ftop_core.planning.transition.replan_transition`). The new trajectory has
``start_stamp = t_s`` and begins with a transition (:mod:`ftop_core.planning.transition`)
from the active trajectory's position, velocity and acceleration at ``t_s`` onto the new
loop; the tracker keeps flying the active trajectory until ``t_s`` and switches exactly then.
If the transition is not ready a quarter of the budget before the earliest switch time, it is
recomputed for a later one. The transition respects the new limits or, when no transition
within them leaves the active state (limits were lowered), the larger of the old and new
limits. The first trajectory has no transition and starts when it is published.

A failed plan (bad POIs, infeasible limits, any error) publishes a ``failed`` status with the
reason and keeps the previous trajectory published; the node stays up.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import rclpy

try:
    from ftop_msgs.msg import PlannerStatus, PoiArray
    from ftop_msgs.msg import Trajectory as TrajectoryMsg
except ModuleNotFoundError as missing:  # pragma: no cover - a half-built colcon workspace
    raise ModuleNotFoundError(
        f"{missing}: the interface package ftop_msgs (msg_defs/) is not built; in a colcon "
        "workspace build both packages: colcon build --base-paths src/ftop src/ftop/msg_defs"
    ) from missing
from nav_msgs.msg import Path
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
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

from ftop_core.errors import PlanningError
from ftop_core.planning.plan import PlanOptions, plan
from ftop_core.planning.planfile import Plan
from ftop_core.planning.problem import Poi, Problem, ProblemError, Vehicle, load_problem
from ftop_core.planning.region import Limits
from ftop_core.planning.transition import (
    PrefixedTrajectory,
    Transition,
    TransitionError,
    replan_transition,
)
from ftop_ros.conversions import (
    markers_from_plan,
    ns_to_time,
    path_from_trajectory,
    problem_from_poi_array,
    trajectory_to_msg,
)

__all__ = ["PlannerNode", "PlannerSettings", "check_area", "main", "settings_from_parameters"]

NODE_NAME = "planner_node"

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

_NS = 1_000_000_000


def _float_range(low: float, high: float) -> list[FloatingPointRange]:
    return [FloatingPointRange(from_value=low, to_value=high, step=0.0)]


# name -> (default, description, range or None, read_only)
PARAMETERS: dict[str, tuple[Any, str, Any, bool]] = {
    "v_max": (16.0, "Speed limit v_max, m/s (wins over the problem file).",
              _float_range(0.01, 200.0), False),
    "a_max": (17.3, "Acceleration limit a_max, m/s^2 (wins over the problem file).",
              _float_range(0.01, 500.0), False),
    "j_max": (0.0, "Jerk limit j_max, m/s^3; 0 = no jerk limit (wins over the problem file).",
              _float_range(0.0, 1.0e5), False),
    "sampling_rate_hz": (1.0, "Sampling rate f_s of the POI observations, Hz (wins over the "
                         "problem file).", _float_range(0.001, 1000.0), False),
    "altitude": (20.0, "Flight altitude, metres (z in frame_id; wins over the problem file).",
                 _float_range(-1000.0, 10000.0), False),
    "frame_id": ("map", "Frame of the POIs and of every published position (ENU).", None, True),
    "problem_file": ("", "Problem YAML (ftop format); its POIs are planned at start-up and "
                     "whenever this parameter is set. Empty: wait for `pois`.", None, False),
    "planning_budget_s": (2.0, "Switch time of a replanned trajectory after the optimiser "
                          "finishes, s: covers the transition solve and delivery to the tracker.",
                          _float_range(0.1, 60.0), False),
    "area_half_size_m": (10000.0, "POIs with |x| or |y| above this, metres, are rejected.",
                         _float_range(1.0, 1.0e6), False),
    "path_spacing_s": (0.5, "Time between the poses of the published path, s.",
                       _float_range(0.01, 10.0), False),
    "observations_method": ("exact", "How observations per POI are chosen: 'exact' (minimiser "
                            "of the bound) or 'gka' (greedy knockdown, Alg. 1).", None, False),
    "tour_seed": (0, "Seed of the tour heuristic.", [IntegerRange(
        from_value=0, to_value=2**31 - 1, step=1)], False),
    "knot_spacing_s": (0.1, "Target knot spacing of the region B-splines, s.",
                       _float_range(0.01, 1.0), False),
}

#: Parameters whose change triggers a replan (all but the path spacing and the frame).
REPLAN_PARAMETERS = frozenset(PARAMETERS) - {"path_spacing_s", "frame_id", "problem_file"}


@dataclass(frozen=True)
class PlannerSettings:
    """Validated planner parameters (SI units; j_max None = no jerk limit)."""

    vehicle: Vehicle
    sampling_rate: float
    frame_id: str
    problem_file: str
    planning_budget: float
    area_half_size: float
    path_spacing: float
    options: PlanOptions


def settings_from_parameters(values: Mapping[str, Any]) -> PlannerSettings:
    """Validate parameter values with the core's own types; ValueError says why not."""
    for name, (default, _, _, _) in PARAMETERS.items():
        value = values[name]
        if isinstance(default, float):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"{name}: expected a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"{name}: must be finite, got {value!r}")
    j_max = float(values["j_max"]) or None
    limits = Limits(float(values["v_max"]), float(values["a_max"]), j_max)  # raises ValueError
    options = PlanOptions(
        observations=str(values["observations_method"]),
        tour_seed=int(values["tour_seed"]),
        knot_spacing=float(values["knot_spacing_s"]),
    )
    if not values["frame_id"]:
        raise ValueError("frame_id: must not be empty")
    rate = float(values["sampling_rate_hz"])
    if not rate > 0:
        raise ValueError(f"sampling_rate_hz: must be > 0, got {rate}")
    return PlannerSettings(
        vehicle=Vehicle(limits.v_max, limits.a_max, float(values["altitude"]), limits.j_max),
        sampling_rate=rate,
        frame_id=str(values["frame_id"]),
        problem_file=str(values["problem_file"]),
        planning_budget=float(values["planning_budget_s"]),
        area_half_size=float(values["area_half_size_m"]),
        path_spacing=float(values["path_spacing_s"]),
        options=options,
    )


def check_area(pois: Sequence[Poi], half_size: float) -> None:
    """Raise ProblemError if a POI lies outside the square |x|, |y| <= half_size (m)."""
    for poi in pois:
        if max(abs(poi.position[0]), abs(poi.position[1])) > half_size:
            raise ProblemError(
                f"POI '{poi.id}' at ({poi.position[0]:g}, {poi.position[1]:g}) m is outside the "
                f"planning area |x|, |y| <= {half_size:g} m (parameter area_half_size_m)"
            )


@dataclass(frozen=True)
class _Request:
    request_id: int
    reason: str
    pois: tuple[Poi, ...]
    settings: PlannerSettings


@dataclass(frozen=True)
class _Active:
    """The trajectory currently published (and assumed flown)."""

    trajectory_id: int
    trajectory: PrefixedTrajectory
    start_ns: int
    plan: Plan
    problem: Problem
    limits: Limits  # the largest limits anywhere on it (loop and transition)


@dataclass(frozen=True)
class _Outcome:
    request: _Request
    planning_time: float
    active: _Active | None = None  # set on success
    error: str = ""
    stamp_ns: int = 0


class PlannerNode(Node):
    """ROS face of :func:`ftop_core.planning.plan.plan` (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        startup_errors = self._declare_parameters()
        self._lock = threading.Condition()
        self._pending: _Request | None = None
        self._outcomes: list[_Outcome] = []
        self._active: _Active | None = None  # worker's view: the newest accepted trajectory
        self._published: _Active | None = None  # executor's view: the newest published one
        self._pois: tuple[Poi, ...] | None = None
        self._loaded_files: dict[str, Problem] = {}
        self._request_count = 0
        self._trajectory_count = 0
        self._stopping = False
        self._last_planning_time = 0.0

        self._trajectory_pub = self.create_publisher(TrajectoryMsg, "trajectory", LATCHED_QOS)
        self._path_pub = self.create_publisher(Path, "path", LATCHED_QOS)
        self._markers_pub = self.create_publisher(MarkerArray, "markers", LATCHED_QOS)
        self._status_pub = self.create_publisher(PlannerStatus, "status", LATCHED_QOS)
        self.create_subscription(PoiArray, "pois", self._on_pois, POI_QOS)
        self.create_service(Trigger, "replan", self._on_replan)
        self._results_ready = self.create_guard_condition(self._publish_outcomes)
        self._worker = threading.Thread(target=self._work, name="ftop-planner", daemon=True)
        self._worker.start()

        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        try:
            self._settings = settings_from_parameters(self._parameter_values())
        except ValueError as error:
            startup_errors.append(str(error))
            self._settings = settings_from_parameters(
                {name: spec[0] for name, spec in PARAMETERS.items()}
            )
        if startup_errors:
            self._fail(0, "invalid parameters at start-up (defaults used): "
                       + "; ".join(startup_errors))
        if self._settings.problem_file:
            try:
                problem = self._load(self._settings.problem_file, self._settings)
            except ProblemError as error:
                self._fail(0, f"problem_file: {error}")
            else:
                self._pois = problem.pois
                self._request(f"start-up: {len(problem.pois)} POIs from problem_file")
        elif not startup_errors:
            self._publish_status(PlannerStatus.STATE_IDLE, 0,
                                 "waiting for POIs (set problem_file or publish on `pois`)")

    # ------------------------------------------------------------------------------ parameters

    def _declare_parameters(self) -> list[str]:
        """Declare every parameter; a bad override falls back to the default (never dies)."""
        errors = []
        for name, (default, description, value_range, read_only) in PARAMETERS.items():
            descriptor = ParameterDescriptor(
                name=name, description=description, read_only=read_only
            )
            if isinstance(default, float):
                descriptor.type = ParameterType.PARAMETER_DOUBLE
                descriptor.floating_point_range = value_range or []
            elif isinstance(default, int):
                descriptor.type = ParameterType.PARAMETER_INTEGER
                descriptor.integer_range = value_range or []
            else:
                descriptor.type = ParameterType.PARAMETER_STRING
            try:
                self.declare_parameter(name, default, descriptor)
            except (InvalidParameterTypeException, InvalidParameterValueException) as error:
                errors.append(f"{name}: {error}")
                self.declare_parameter(name, default, descriptor, ignore_override=True)
        return errors

    def _parameter_values(self, changes: Sequence[Parameter] = ()) -> dict[str, Any]:
        values = {name: self.get_parameter(name).value for name in PARAMETERS}
        values.update({p.name: p.value for p in changes if p.name in PARAMETERS})
        return values

    def _load(self, path: str, settings: PlannerSettings) -> Problem:
        """Load and check a problem file (raises ProblemError); logs parameter precedence."""
        problem = load_problem(path)
        check_area(problem.pois, settings.area_half_size)
        file_values = {
            "v_max": problem.vehicle.v_max, "a_max": problem.vehicle.a_max,
            "j_max": problem.vehicle.j_max, "altitude": problem.vehicle.altitude,
            "sampling_rate_hz": problem.sampling_rate,
        }
        node_values = {
            "v_max": settings.vehicle.v_max, "a_max": settings.vehicle.a_max,
            "j_max": settings.vehicle.j_max, "altitude": settings.vehicle.altitude,
            "sampling_rate_hz": settings.sampling_rate,
        }
        differ = [f"{k}: file {file_values[k]} -> parameter {node_values[k]}"
                  for k in file_values if file_values[k] != node_values[k]]
        if differ:
            self.get_logger().warning(
                f"{path}: the node's parameters win over the file's: {', '.join(differ)}"
            )
        return problem

    def _validate_parameters(self, changes: list[Parameter]) -> SetParametersResult:
        """Reject invalid values with a reason (types and ranges are checked by rclpy first)."""
        try:
            settings = settings_from_parameters(self._parameter_values(changes))
            names = {p.name for p in changes}
            if "problem_file" in names and settings.problem_file:
                self._loaded_files[settings.problem_file] = self._load(
                    settings.problem_file, settings
                )
            elif self._pois is not None and "area_half_size_m" in names:
                check_area(self._pois, settings.area_half_size)
        except (ValueError, ProblemError) as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, changes: list[Parameter]) -> None:
        self._settings = settings_from_parameters(self._parameter_values())
        names = {p.name for p in changes}
        path = self._settings.problem_file
        if "problem_file" in names and path:
            problem = self._loaded_files.pop(path, None) or self._load(path, self._settings)
            self._pois = problem.pois
            self._request(f"problem_file set: {len(problem.pois)} POIs from {path}")
        elif names & REPLAN_PARAMETERS and self._pois is not None:
            self._request("parameters changed: " + ", ".join(sorted(names & REPLAN_PARAMETERS)))

    # --------------------------------------------------------------------------------- inputs

    def _on_pois(self, message: PoiArray) -> None:
        settings = self._settings
        try:
            problem = problem_from_poi_array(
                message, settings.vehicle, settings.sampling_rate, frame_id=settings.frame_id
            )
            check_area(problem.pois, settings.area_half_size)
        except (ProblemError, ValueError) as error:
            self._fail(0, f"rejected PoiArray: {error}")
            return
        self._pois = problem.pois
        self._request(f"pois: {len(problem.pois)} POIs received")

    def _on_replan(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        del request
        if self._pois is None:
            response.success = False
            response.message = "no POIs to plan: set problem_file or publish on `pois`"
            return response
        request_id = self._request("replan service called")
        response.success = True
        response.message = f"replanning (request {request_id})"
        return response

    def _request(self, reason: str) -> int:
        """Queue a replan of the current POIs with the current settings (newest wins)."""
        assert self._pois is not None
        with self._lock:
            self._request_count += 1
            request = _Request(self._request_count, reason, self._pois, self._settings)
            self._pending = request
            self._lock.notify_all()
        self.get_logger().info(f"request {request.request_id}: {reason}")
        self._publish_status(PlannerStatus.STATE_PLANNING, request.request_id, reason)
        return request.request_id

    # --------------------------------------------------------------------------------- worker

    def _work(self) -> None:
        while True:
            with self._lock:
                while self._pending is None and not self._stopping:
                    self._lock.wait()
                if self._stopping:
                    return
                request, self._pending = self._pending, None
                active = self._active
            started = time.perf_counter()
            try:
                outcome = self._plan(request, active, started)
            except Exception as error:  # noqa: BLE001 - the node must survive any input
                kind = "" if isinstance(error, (PlanningError, ProblemError)) else (
                    f"{type(error).__name__}: "
                )
                outcome = _Outcome(request, time.perf_counter() - started, error=f"{kind}{error}")
            with self._lock:
                if self._stopping:
                    return
                if self._pending is not None:
                    continue  # superseded by a newer request: discard, unpublished
                if outcome.active is not None:
                    self._active = outcome.active
                self._outcomes.append(outcome)
            self._results_ready.trigger()

    def _plan(self, request: _Request, active: _Active | None, started: float) -> _Outcome:
        settings = request.settings
        problem = Problem(request.pois, settings.vehicle, settings.sampling_rate)
        result = plan(problem, settings.options)
        loop = result.trajectory
        limits = Limits(settings.vehicle.v_max, settings.vehicle.a_max, settings.vehicle.j_max)
        clock = self.get_clock()
        trajectory = PrefixedTrajectory(loop=loop)
        flown_limits = limits
        start_ns = clock.now().nanoseconds
        if active is not None:
            budget_ns = int(settings.planning_budget * _NS)
            for _ in range(3):
                earliest_ns = max(clock.now().nanoseconds + budget_ns, active.start_ns)
                switch, transition = self._transition(
                    active, (earliest_ns - active.start_ns) / _NS, loop, limits
                )
                start_ns = active.start_ns + round(switch * _NS)
                trajectory = transition.trajectory
                flown_limits = _widest(limits, transition.limits)
                if clock.now().nanoseconds < earliest_ns - budget_ns // 4:
                    break
            else:
                raise PlanningError(
                    f"the transition could not be computed within planning_budget_s = "
                    f"{settings.planning_budget:g} s; increase it"
                )
        with self._lock:
            self._trajectory_count += 1
            trajectory_id = self._trajectory_count
        return _Outcome(
            request,
            time.perf_counter() - started,
            _Active(trajectory_id, trajectory, start_ns, result, problem, flown_limits),
            stamp_ns=clock.now().nanoseconds,
        )

    @staticmethod
    def _transition(
        active: _Active, earliest: float, loop: Any, limits: Limits
    ) -> tuple[float, Transition]:
        """(switch time since the active start, transition) at ``earliest`` s or later."""
        try:
            return replan_transition(active.trajectory, earliest, loop, limits)
        except TransitionError:
            # The state was planned with the active trajectory's limits; if they were higher
            # (limits were lowered), the transition may use them to slow down.
            wider = _widest(limits, active.limits)
            if wider == limits:
                raise
            return replan_transition(active.trajectory, earliest, loop, wider)

    # ----------------------------------------------------------------------------- publishing

    def _publish_outcomes(self) -> None:
        with self._lock:
            outcomes, self._outcomes = self._outcomes, []
        for outcome in outcomes:
            self._last_planning_time = outcome.planning_time
            if outcome.active is None:
                self._fail(outcome.request.request_id, f"planning failed: {outcome.error}")
                continue
            active = outcome.active
            self._published = active
            settings = outcome.request.settings
            frame = settings.frame_id
            now_ns = self.get_clock().now().nanoseconds
            self._trajectory_pub.publish(
                trajectory_to_msg(
                    active.trajectory, active.plan, trajectory_id=active.trajectory_id,
                    start_ns=active.start_ns, stamp_ns=now_ns, frame_id=frame,
                )
            )
            self._path_pub.publish(
                path_from_trajectory(
                    active.trajectory, start_ns=active.start_ns, stamp_ns=now_ns,
                    frame_id=frame, spacing=settings.path_spacing,
                )
            )
            self._markers_pub.publish(
                markers_from_plan(active.problem, active.plan, stamp_ns=now_ns, frame_id=frame)
            )
            message = (
                f"trajectory {active.trajectory_id}: {len(active.problem.pois)} POIs, loop "
                f"{active.plan.loop_time:g} s, worst bound {active.plan.max_variance:.6g}, "
                f"transition {active.trajectory.transition_duration:.3f} s, planned in "
                f"{outcome.planning_time:.2f} s ({outcome.request.reason})"
            )
            self.get_logger().info(message)
            self._publish_status(PlannerStatus.STATE_OK, outcome.request.request_id, message)

    def _fail(self, request_id: int, reason: str) -> None:
        self.get_logger().error(reason)
        self._publish_status(PlannerStatus.STATE_FAILED, request_id, reason)

    def _publish_status(self, state: int, request_id: int, message: str) -> None:
        status = PlannerStatus(
            header=Header(
                stamp=ns_to_time(self.get_clock().now().nanoseconds),
                frame_id=self._settings.frame_id,
            ),
            state=state,
            message=message,
            request_id=request_id,
            planning_time=float(self._last_planning_time),
        )
        published = self._published
        if published is not None:
            status.trajectory_id = published.trajectory_id
            status.loop_time = float(published.plan.loop_time)
            status.worst_bound = float(published.plan.max_variance)
        self._status_pub.publish(status)

    def destroy_node(self) -> None:
        """Stop the worker (an optimiser run in progress is abandoned), then the node."""
        with self._lock:
            self._stopping = True
            self._lock.notify_all()
        self._worker.join(timeout=1.0)
        super().destroy_node()


def _widest(new: Limits, old: Limits) -> Limits:
    """Speed and acceleration limits that admit both; the jerk limit of ``new``."""
    return Limits(max(new.v_max, old.v_max), max(new.a_max, old.a_max), new.j_max)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run ftop_ros planner_node``: init, spin, clean shutdown.

    rclpy's own signal handlers are off (see shared notes: they occasionally end in an
    RCLError); SIGINT and SIGTERM are handled here, also when the node was started in the
    background with SIGINT ignored, and end the spin loop.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()

    def request_stop(signum: int, frame: object) -> None:
        del signum, frame
        stop.set()

    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, request_stop)
    node = None
    executor = SingleThreadedExecutor()
    try:
        node = PlannerNode()
        executor.add_node(node)
        while rclpy.ok() and not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()

