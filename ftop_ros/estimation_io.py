"""What estimator_node and synthetic_field share: QoS, conversions, issues, the sampling rate.

Pure functions and one small class; no node. Times are integer nanoseconds of the ROS clock,
positions metres ENU in the frame named by the ``frame_id`` parameter.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, TypeVar

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from ftop_msgs.msg import PoiArray, PoiEstimate, PoiEstimateArray, PoiMeasurement, PoiValues
from ftop_msgs.msg import Trajectory as TrajectoryMsg
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Header

from ftop_core.estimation.estimator import InstantEstimate, PoiModel
from ftop_core.estimation.plan_checks import PlannedMonitoring, planned_monitoring
from ftop_core.estimation.sampling import Issue
from ftop_core.planning.problem import Problem, ProblemError, Vehicle, load_problem
from ftop_core.planning.trajectory import TrajectoryFormatError
from ftop_core.stop_signals import stop_on_signals
from ftop_ros.conversions import ns_to_time, problem_from_poi_array, time_to_ns, trajectory_from_msg
from ftop_ros.node_parameters import declare_parameters, float_range, integer_range
from ftop_ros.parameter_sources import (
    SOURCE_FILE,
    SOURCE_PARAMETER,
    SamplingRate,
    overridden_at_startup,
    resolve_sampling_rate,
)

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
    "SamplingRateChoice",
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




T = TypeVar("T")

#: A problem file change: (path, problem); ("", None) means no file.
FileChange = tuple[str, "Problem | None"]


class SamplingRateChoice:
    """The problem file in force and the sampling rate of estimator_node and synthetic_field.

    The rate is chosen as planner_node chooses it: ``sampling_rate_hz`` if it was set explicitly
    (a start-up override that was accepted, or a set at run time, whatever the value), else the
    ``sampling.rate_hz`` of the problem file in force (the last ``problem_file`` set; POIs that
    arrive on ``pois`` keep it), else the default
    (:func:`ftop_ros.parameter_sources.resolve_sampling_rate`). The rate and its source are
    logged when they are decided or change; an explicit parameter that overrides a file's
    different rate is warned about.

    ``build(values, rate_hz)`` makes a node's validated settings from its parameter values and
    a rate, or raises ValueError: a rate (a file's) that does not fit the other parameters is
    refused like any invalid value.

    Args:
        node: the node (its start-up overrides and its logger).
        names: the node's parameter names.
        rejected: ``{name: reason}`` of the start-up overrides rejected at declaration (the
            default is in force); :meth:`start` logs them.
        issues: where a rejected problem file is reported (kind ``pois_invalid``).
    """

    def __init__(self, node: Node, names: Iterable[str], rejected: Mapping[str, str],
                 issues: IssueLog) -> None:
        self._logger = node.get_logger()
        self._names = frozenset(names)
        self._issues = issues
        self._rejected = dict(rejected)
        self.explicit: set[str] = overridden_at_startup(node, self._names) - set(rejected)
        self.file_path = ""
        self.file_problem: Problem | None = None
        self.current: SamplingRate | None = None
        self._loaded: dict[str, Problem] = {}  # files loaded by check(), taken by apply()

    # ------------------------------------------------------------------------------ start-up

    def start(self, values: Mapping[str, Any], defaults: Mapping[str, Any],
              build: Callable[[Mapping[str, Any], float], T]) -> tuple[T, Problem | None]:
        """The settings at start-up and the problem file's POIs (None: none or rejected).

        Tried in order, the first that builds wins: the parameters with ``problem_file``; the
        parameters without it (its rate does not fit them: the file is rejected and reported);
        the defaults with the file; the defaults alone (the default rate fits them). With
        defaults no override counts as set. Invalid parameters are logged as one error.
        """
        path = str(values["problem_file"])
        file: tuple[str, Problem] | None = None
        if path:
            try:
                file = (path, load_problem(path))
            except ProblemError as error:
                self._issues.report(Issue("pois_invalid", f"problem_file: {error}"))
        hz = float(values["sampling_rate_hz"])
        attempts = [(values, True, file)] + ([(values, True, None)] if file else [])
        attempts += [(defaults, False, file)] + ([(defaults, False, None)] if file else [])
        errors: list[str] = []
        for attempt_values, overrides, attempt_file in attempts:
            explicit = self.explicit if overrides else set()
            rate = resolve_sampling_rate(hz, explicit, attempt_file[1] if attempt_file else None)
            try:
                settings = build(attempt_values, rate.hz)
            except ValueError as error:
                if f"{error} (sampling rate {rate})" not in errors:
                    errors.append(f"{error} (sampling rate {rate})")
                continue
            break
        else:  # pragma: no cover - the defaults always build
            raise AssertionError(f"no settings at start-up: {errors}")
        if file is not None and attempt_file is None:
            self._issues.report(Issue("pois_invalid", f"problem_file {path}: its sampling rate "
                                      f"does not fit the parameters: {errors[0]}"))
        invalid = [f"{name}: {reason}" for name, reason in self._rejected.items()]
        invalid += errors if not overrides else []
        if invalid:
            used = "every parameter at its default" if not overrides else "defaults used"
            self._logger.error(f"invalid parameters at start-up ({used}): " + "; ".join(invalid))
        self.explicit = set(explicit)
        self.commit(hz, file=attempt_file if attempt_file is not None else ("", None))
        return settings, attempt_file[1] if attempt_file is not None else None

    # ------------------------------------------------------------------------------ run time

    def check(self, values: Mapping[str, Any], changes: Sequence[Parameter],
              build: Callable[[Mapping[str, Any], float], T]) -> SamplingRate:
        """Validate a parameter change at the rate it would give; nothing is committed.

        ``values`` holds every parameter's value after the change. Raises ValueError or
        ProblemError with the reason. A new problem_file is loaded here (kept for
        :meth:`apply`). Returns the rate the change gives.
        """
        file = self._file_change(changes, load=True)
        rate = self.resolve(float(values["sampling_rate_hz"]), self._changed(changes), file)
        try:
            build(values, rate.hz)
        except ValueError as error:
            raise ValueError(f"{error} (sampling rate {rate})") from error
        if file is not None and file[1] is not None:
            self._loaded[file[0]] = file[1]
        return rate

    def apply(self, values: Mapping[str, Any],
              changes: Sequence[Parameter]) -> tuple[SamplingRate, Problem | None]:
        """Commit a change :meth:`check` accepted: (the rate now, a new problem file's POIs)."""
        file = self._file_change(changes, load=False)
        rate = self.commit(float(values["sampling_rate_hz"]), self._changed(changes), file)
        return rate, file[1] if file is not None else None

    def _changed(self, changes: Sequence[Parameter]) -> set[str]:
        return {p.name for p in changes} & self._names

    def _file_change(self, changes: Sequence[Parameter], load: bool) -> FileChange | None:
        """The problem_file change among ``changes`` (None: none)."""
        file: FileChange | None = None
        for change in changes:
            if change.name == "problem_file":
                path = str(change.value)
                if not path:
                    file = ("", None)
                elif load:
                    file = (path, load_problem(path))
                else:
                    problem = self._loaded.pop(path, None)
                    if problem is None:  # not expected: check() loaded it
                        try:
                            problem = load_problem(path)
                        except ProblemError as error:
                            self._issues.report(Issue("pois_invalid", f"problem_file: {error}"))
                            return None
                    file = (path, problem)
        return file

    # ----------------------------------------------------------------------------- the rule

    def resolve(self, parameter_hz: float, changed: Iterable[str] = (),
                file: FileChange | None = None) -> SamplingRate:
        """The rate if ``changed`` were set and ``file`` became the problem file; changes nothing.

        ``file`` None: the problem file is unchanged.
        """
        problem = self.file_problem if file is None else file[1]
        return resolve_sampling_rate(parameter_hz, self.explicit | set(changed), problem)

    def commit(self, parameter_hz: float, changed: Iterable[str] = (),
               file: FileChange | None = None) -> SamplingRate:
        """Make the changes of :meth:`resolve` and return the rate now in force (logged)."""
        self.explicit |= set(changed)
        if file is not None:
            self.file_path, self.file_problem = file
        rate = resolve_sampling_rate(parameter_hz, self.explicit, self.file_problem)
        changed_rate, self.current = rate != self.current, rate
        if changed_rate or (file is not None and rate.source == SOURCE_FILE):
            self._logger.info(f"sampling rate {rate}: {self.reason()}")
        problem = self.file_problem
        if rate.source == SOURCE_PARAMETER and problem is not None and \
                problem.sampling_rate != rate.hz and (changed_rate or file is not None):
            self._logger.warning(
                f"{self.file_path}: sampling.rate_hz {problem.sampling_rate:g} Hz differs from "
                f"sampling_rate_hz {rate.hz:g} Hz, which was set and wins (as in planner_node)"
            )
        return rate

    def reason(self) -> str:
        """Why the current rate applies, in words (logs and diagnostics)."""
        rate = self.current
        if rate is None:
            return "not decided yet"
        if rate.source == SOURCE_PARAMETER:
            return "sampling_rate_hz was set"
        if rate.source == SOURCE_FILE:
            return f"sampling.rate_hz of problem_file {self.file_path}"
        return "no problem_file and sampling_rate_hz not set"

    def diagnostics(self) -> dict[str, object]:
        """Key-values for a node's ``inputs`` status: the rate, its source and why."""
        rate = self.current
        return {"sampling_rate_hz": rate.hz if rate is not None else math.nan,
                "sampling_rate_source": rate.source if rate is not None else "none",
                "sampling_rate_reason": self.reason()}


def spin_node(factory: Callable[[], Node], args: list[str] | None = None) -> None:
    """init, spin, clean shutdown (as planner_node.main: SIGINT and SIGTERM end the loop)."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = stop_on_signals()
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


