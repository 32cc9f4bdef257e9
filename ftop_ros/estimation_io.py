"""What estimator_node and synthetic_field share: QoS, message conversions, the issue log.

Pure functions and one small class; no node. Times are integer nanoseconds of the ROS clock,
positions metres ENU in the frame named by the ``frame_id`` parameter.
"""

from __future__ import annotations

import math
import signal
import threading
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from ftop_msgs.msg import PoiArray, PoiEstimate, PoiEstimateArray, PoiMeasurement, PoiValues
from ftop_msgs.msg import Trajectory as TrajectoryMsg
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Header

from ftop_core.estimation.estimator import InstantEstimate, PoiModel
from ftop_core.estimation.plan_checks import PlannedMonitoring, planned_monitoring
from ftop_core.estimation.sampling import Issue
from ftop_core.planning.problem import Problem, Vehicle, load_problem
from ftop_core.planning.trajectory import TrajectoryFormatError
from ftop_ros.conversions import ns_to_time, problem_from_poi_array, time_to_ns, trajectory_from_msg

__all__ = [
    "POSE_QOS",
    "DATA_QOS",
    "POI_QOS",
    "LATCHED_QOS",
    "DIAGNOSTICS_TOPIC",
    "IssueLog",
    "position_of",
    "poi_models",
    "problem_of_poi_array",
    "estimates_to_msg",
    "planned_monitoring_from_msg",
    "measurement_msg",
    "values_msg",
    "key_values",
    "status",
    "float_range",
    "integer_range",
    "declare_parameters",
    "load_pois_file",
    "spin_node",
]

#: Vehicle poses in: sensor-style (BEST_EFFORT, so that reliable and best-effort publishers
#: both match; a lost pose only widens the interpolation between its neighbours), depth 100.
POSE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
#: Data streams (measurements, estimates, field truth, max_variance, diagnostics): RELIABLE,
#: VOLATILE, depth 100 (a measurement lost is information lost).
DATA_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
)
#: POI sets in: RELIABLE, VOLATILE, depth 10 (matches volatile and latched publishers), as the
#: planner.
POI_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
)
#: The planner's trajectory in: RELIABLE, TRANSIENT_LOCAL, depth 1 (a late estimator gets it).
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: Absolute, the ROS convention (diagnostic_updater, diagnostic_aggregator): every node of every
#: vehicle reports there, status names start with the node's fully qualified name.
DIAGNOSTICS_TOPIC = "/diagnostics"

#: Placeholder vehicle for validating a PoiArray (the estimator needs only the POIs).
_ANY_VEHICLE = Vehicle(v_max=1.0, a_max=1.0, altitude=0.0)


class IssueLog:
    """Counts issues per kind and logs each kind once (its first occurrence), never raises.

    Args:
        log: called with one line the first time a kind occurs.
        kinds: kinds reported with a zero count before they occur.
    """

    def __init__(self, log: Callable[[str], None], kinds: Iterable[str] = ()) -> None:
        self._log = log
        self.counts: Counter[str] = Counter({kind: 0 for kind in kinds})
        self._reported: Counter[str] = Counter()

    def report(self, issue: Issue | None) -> None:
        """Count ``issue`` (None: nothing) and log it if its kind is new."""
        if issue is None:
            return
        self.counts[issue.kind] += 1
        if self.counts[issue.kind] == 1:
            self._log(f"{issue.kind}: {issue.detail} (logged once; every occurrence is counted "
                      "on /diagnostics)")

    def extend(self, issues: Iterable[Issue]) -> None:
        """Report several issues."""
        for issue in issues:
            self.report(issue)

    def new_since_last_call(self) -> dict[str, int]:
        """Kinds that occurred since the previous call, with how often."""
        new = {k: n - self._reported[k] for k, n in self.counts.items() if n > self._reported[k]}
        self._reported = Counter(self.counts)
        return new


def position_of(message: PoseStamped | Odometry) -> tuple[int, str, np.ndarray]:
    """(stamp ns, frame_id, (3,) position m) of a PoseStamped or an Odometry message."""
    pose = message.pose.pose if isinstance(message, Odometry) else message.pose
    p = pose.position
    return (time_to_ns(message.header.stamp), message.header.frame_id,
            np.array([p.x, p.y, p.z], dtype=float))


def poi_models(problem: Problem) -> list[PoiModel]:
    """The estimator's view of a problem's POIs."""
    return [PoiModel(p.id, float(p.position[0]), float(p.position[1]), float(p.radius),
                     float(p.process_noise), float(p.measurement_noise)) for p in problem.pois]


def problem_of_poi_array(message: PoiArray, frame_id: str) -> Problem:
    """POIs of a PoiArray validated as the planner validates them (raises ProblemError)."""
    return problem_from_poi_array(message, _ANY_VEHICLE, 1.0, frame_id=frame_id)


def planned_monitoring_from_msg(message: TrajectoryMsg) -> PlannedMonitoring:
    """The plan's promises from a Trajectory message (raises ValueError if it is malformed)."""
    try:
        trajectory = trajectory_from_msg(message)
    except TrajectoryFormatError as error:
        raise ValueError(str(error)) from error
    return planned_monitoring(
        trajectory_id=int(message.trajectory_id),
        start_ns=time_to_ns(message.start_stamp),
        transition_duration=float(message.transition_duration),
        period=float(message.period),
        dwell=trajectory.loop.dwell,
        poi_ids=list(message.poi_ids),
        peak_variance=[float(p) for p in message.peak_variance],
        sampling_rate=float(message.sampling_rate),
    )


def _time(nanoseconds: int) -> Time:
    return ns_to_time(nanoseconds) if nanoseconds > 0 else Time()


def estimates_to_msg(
    result: InstantEstimate, *, frame_id: str, sampling_rate: float
) -> PoiEstimateArray:
    """PoiEstimateArray of one processed instant."""
    message = PoiEstimateArray()
    message.header = Header(stamp=ns_to_time(result.stamp_ns), frame_id=frame_id)
    message.sample_index = int(result.index)
    message.sampling_rate = float(sampling_rate)
    message.samples_covered = int(result.skipped)
    message.position_valid = result.position is not None
    if result.position is not None:
        x, y, z = (float(c) for c in result.position)
        message.position = Point(x=x, y=y, z=z)
    message.trajectory_id = int(result.check.trajectory_id)
    message.loop_start = _time(result.loop_start_ns)
    message.max_variance = result.max_variance
    means, variances = result.mean.tolist(), result.variance.tolist()
    priors, bounds = result.prior_variance.tolist(), result.bound.tolist()
    last, loops = result.last_observed_ns.tolist(), result.loop_observations.tolist()
    message.estimates = [
        PoiEstimate(id=poi, mean=means[i], variance=variances[i], prior_variance=priors[i],
                    planned_peak_variance=bounds[i], last_observed=_time(last[i]),
                    observations_current_loop=loops[i])
        for i, poi in enumerate(result.ids)
    ]
    return message


def measurement_msg(poi_id: str, stamp_ns: int, value: float) -> PoiMeasurement:
    """PoiMeasurement of one value at one instant."""
    return PoiMeasurement(header=Header(stamp=ns_to_time(stamp_ns)), poi_id=poi_id,
                          value=float(value))


def values_msg(ids: Sequence[str], stamp_ns: int, values: np.ndarray) -> PoiValues:
    """PoiValues of the POIs' values at one instant."""
    return PoiValues(header=Header(stamp=ns_to_time(stamp_ns)), poi_ids=list(ids),
                     values=[float(x) for x in values])


def key_values(values: dict[str, object]) -> list[KeyValue]:
    """diagnostic_msgs/KeyValue list of a mapping (floats with 6 significant digits)."""
    out = []
    for key, value in values.items():
        text = f"{value:.6g}" if isinstance(value, float) and math.isfinite(value) else str(value)
        out.append(KeyValue(key=str(key), value=text))
    return out


def status(level: bytes, name: str, message: str, hardware_id: str,
           values: dict[str, object]) -> DiagnosticStatus:
    """One diagnostic_msgs/DiagnosticStatus."""
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                            values=key_values(values))



# ------------------------------------------------------------------------------- node support


def float_range(low: float, high: float) -> list[FloatingPointRange]:
    """A parameter descriptor's floating-point range [low, high]."""
    return [FloatingPointRange(from_value=low, to_value=high, step=0.0)]


def integer_range(low: int, high: int) -> list[IntegerRange]:
    """A parameter descriptor's integer range [low, high]."""
    return [IntegerRange(from_value=low, to_value=high, step=1)]


def declare_parameters(node: Node, parameters: Mapping[str, tuple[Any, str, Any, bool]]
                       ) -> list[str]:
    """Declare ``name -> (default, description, range, read_only)`` parameters.

    A bad override (wrong type, out of range) falls back to the default; the reasons are
    returned so that the node reports them.
    """
    errors = []
    for name, (default, description, value_range, read_only) in parameters.items():
        descriptor = ParameterDescriptor(name=name, description=description, read_only=read_only)
        if isinstance(default, bool):
            descriptor.type = ParameterType.PARAMETER_BOOL
        elif isinstance(default, float):
            descriptor.type = ParameterType.PARAMETER_DOUBLE
            descriptor.floating_point_range = value_range or []
        elif isinstance(default, int):
            descriptor.type = ParameterType.PARAMETER_INTEGER
            descriptor.integer_range = value_range or []
        else:
            descriptor.type = ParameterType.PARAMETER_STRING
        try:
            node.declare_parameter(name, default, descriptor)
        except (InvalidParameterTypeException, InvalidParameterValueException) as error:
            errors.append(f"{name}: {error}")
            node.declare_parameter(name, default, descriptor, ignore_override=True)
    return errors


def load_pois_file(node: Node, path: str, sampling_rate: float) -> Problem:
    """Load a problem file (raises ProblemError); logs when its rate differs from the node's."""
    problem = load_problem(path)
    if problem.sampling_rate != sampling_rate:
        node.get_logger().warning(
            f"{path}: sampling.rate_hz {problem.sampling_rate:g} Hz differs from the parameter "
            f"sampling_rate_hz {sampling_rate:g} Hz; the parameter wins (as in planner_node)"
        )
    return problem


def spin_node(factory: Callable[[], Node], args: list[str] | None = None) -> None:
    """init, spin, clean shutdown (as planner_node.main: SIGINT and SIGTERM end the loop)."""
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
        node = factory()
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


