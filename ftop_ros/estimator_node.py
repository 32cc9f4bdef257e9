"""estimator_node: the per-POI Kalman filter of every POI, kept current from the vehicle's pose.

The filter, the sample instants, the pose interpolation, the measurement matching and the
checks against the plan are ftop_core code (:class:`ftop_core.estimation.estimator.
PoiEstimator`); this node feeds it ROS messages and the node clock, and publishes what it says.

Sample instants are ``t_k = ceil(k 1e9 / f_s)`` ns on the node clock (``use_sim_time`` works).
At each instant every POI is predicted by ``w_i / f_s``; a POI whose region contains the
vehicle's position at that instant (interpolated between poses; x-y distance <= radius, as the
planner counts it) is observed: its variance is updated, and its mean too when a measurement for
that POI and instant arrived. An instant is processed once poses on both sides of it arrived and
``measurement_wait_s`` has passed, or ``pose_timeout_s`` after it without a later pose (then
without a position: nothing observed), and never again.

Interfaces (relative names, so a namespace per vehicle works; QoS per topic):

- subscribes ``pose`` (geometry_msgs/PoseStamped, ENU in ``frame_id``; BEST_EFFORT depth 100,
  matches reliable and best-effort publishers), or ``odom`` (nav_msgs/Odometry) instead when
  ``use_odom`` is true; or, for a fleet, every topic of ``pose_topics`` (of the same type);
  ``pois`` (ftop_msgs/PoiArray; RELIABLE, VOLATILE, depth 10);
  ``measurements`` (ftop_msgs/PoiMeasurement; RELIABLE, VOLATILE, depth 100); ``trajectory``
  (ftop_msgs/Trajectory from planner_node; RELIABLE, TRANSIENT_LOCAL, depth 1) for the bound,
  the revisit times and the loop windows.
- publishes ``estimates`` (ftop_msgs/PoiEstimateArray, one per processed instant) and
  ``max_variance`` (std_msgs/Float64: the largest prior variance at that instant), RELIABLE,
  VOLATILE, depth 100; ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, absolute as is the ROS
  convention; status names start with this node's fully qualified name) every
  ``diagnostics_period_s`` and at once when a check changes level: ``<node>: inputs`` (bad-input
  counts per kind), ``<node>: revisit`` (POIs not observed for longer than their planned
  revisit time plus ``revisit_margin_s``), ``<node>: variance`` (POIs whose prior variance
  exceeds the planner's bound times ``1 + variance_margin``).

POIs come from ``problem_file`` (the planner's problem YAML) or ``pois``, whichever came last; a
new set keeps the state of every id that survives. The sampling rate follows planner_node's rule
(:class:`ftop_ros.estimation_io.SamplingRateChoice`): ``sampling_rate_hz`` if it was set (``-p``,
a parameter file or launch file, or at run time), else the ``sampling.rate_hz`` of the problem
file in force (also for POIs from ``pois``), else the default; a parameter left at its default
never overrides the file. The rate and its source are logged when decided or changed and shown
in ``<node>: inputs`` (``sampling_rate_hz``, ``sampling_rate_source``); a trajectory planned for
another rate is reported on ``/diagnostics``. A problem file whose rate does not fit the other
parameters (``measurement_tolerance_s`` below half a sample period; 0.001-1000 Hz) is rejected.

Several vehicles (``pose_topics``, comma-separated topic names, e.g.
``/uav1/pose,/uav2/pose``; empty: the one topic above). Every topic is one vehicle with its own
poses, each interpolated and timed out by the rules above on its own; a POI is observed at an
instant when any vehicle's position at that instant lies in its region. One filter, the same
outputs (``position`` of an estimate is the first listed vehicle's that has one). An instant
waits for a pose after it on every topic, else ``pose_timeout_s``: a silent vehicle delays the
estimates by that much and counts as absent. Empty names, duplicates (also after namespace
expansion) and invalid topic names are refused: the node exits with status 2 and the reason.

Bad input (non-finite, out-of-order or future poses, wrong frame_id, clock jumps, unknown POI
ids, measurements without a pose, invalid POI sets or trajectories, ...) is dropped, logged
once per kind and counted on ``/diagnostics``; the node stays up.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from typing import Any

try:
    from ftop_msgs.msg import PoiArray, PoiEstimateArray, PoiMeasurement
    from ftop_msgs.msg import Trajectory as TrajectoryMsg
except ModuleNotFoundError as missing:  # pragma: no cover - a half-built colcon workspace
    raise ModuleNotFoundError(
        f"{missing}: the interface package ftop_msgs (msg_defs/) is not built; in a colcon "
        "workspace build both packages: colcon build --base-paths src/ftop src/ftop/msg_defs"
    ) from missing
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidTopicNameException
from rclpy.expand_topic_name import expand_topic_name
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.validate_full_topic_name import validate_full_topic_name
from std_msgs.msg import Float64, Header

from ftop_core.estimation.estimator import (
    INPUT_ISSUE_KINDS,
    EstimatorSettings,
    InstantEstimate,
    PlanCheck,
    PoiEstimator,
)
from ftop_core.estimation.sampling import Issue, SamplerSettings, seconds_to_ns
from ftop_core.evaluation.monitoring import INITIAL_VARIANCE_FACTOR
from ftop_core.planning.problem import Problem, ProblemError
from ftop_ros.conversions import ns_to_time, time_to_ns
from ftop_ros.estimation_io import (
    DATA_QOS,
    DIAGNOSTICS_TOPIC,
    LATCHED_QOS,
    POI_QOS,
    POSE_QOS,
    IssueLog,
    SamplingRateChoice,
    declare_parameters,
    estimates_to_msg,
    float_range,
    planned_monitoring_from_msg,
    poi_models,
    position_of,
    problem_of_poi_array,
    spin_node,
    status,
)
from ftop_ros.parameter_sources import DEFAULT_SAMPLING_RATE_HZ, SAMPLING_RATE_RANGE_HZ

__all__ = ["EstimatorNode", "PARAMETERS", "PoseTopicsError", "main", "pose_topics_from_parameter",
           "settings_from_parameters"]

NODE_NAME = "estimator_node"


# name -> (default, description, range or None, read_only)
PARAMETERS: dict[str, tuple[Any, str, Any, bool]] = {
    "frame_id": ("map", "Frame of the POIs and poses (ENU); poses in another frame are "
                 "rejected.", None, True),
    "problem_file": ("", "Problem YAML (the planner's format): its POIs are estimated from "
                     "start-up and whenever this is set. Empty: wait for `pois`.", None, False),
    "sampling_rate_hz": (DEFAULT_SAMPLING_RATE_HZ, "Sampling rate f_s of the POI observations, "
                         "Hz. The problem file's unless set (as in planner_node); the default "
                         "only without a file.", float_range(*SAMPLING_RATE_RANGE_HZ), False),
    "initial_variance_factor": (INITIAL_VARIANCE_FACTOR, "Initial variance of a POI = this "
                                "times its process noise w (the simulator's 100 w).",
                                float_range(1e-9, 1e12), False),
    "initial_mean": (0.0, "Initial mean of every POI.", float_range(-1e12, 1e12), False),
    "use_odom": (False, "Read positions from `odom` (nav_msgs/Odometry) instead of `pose` "
                 "(geometry_msgs/PoseStamped).", None, True),
    "pose_topics": ("", "Comma-separated pose topics, one per vehicle (a fleet): a POI is "
                    "observed when any vehicle is in its region. Empty: the one topic `pose` "
                    "(or `odom` with use_odom).", None, True),
    "measurement_wait_s": (0.1, "An instant is processed no earlier than this after it, s, so "
                           "that its measurements can arrive (0 without measurements).",
                           float_range(0.0, 60.0), False),
    "measurement_tolerance_s": (0.01, "Largest distance of a measurement's stamp to its sample "
                                "instant, s (below half a sample period).",
                                float_range(0.0, 500.0), False),
    "pose_timeout_s": (0.5, "An instant without a pose after it is processed without a position "
                       "(nothing observed) this long after it, s.", float_range(0.0, 3600.0),
                       False),
    "max_pose_gap_s": (1.0, "Largest time between the two poses an instant's position is "
                       "interpolated from, s.", float_range(1e-6, 3600.0), False),
    "future_tolerance_s": (0.2, "Poses and measurements stamped more than this ahead of the "
                           "node clock are rejected, s.", float_range(0.0, 3600.0), False),
    "clock_jump_threshold_s": (10.0, "A forward step of the node clock larger than this, s, is "
                               "reported as a clock jump.", float_range(0.001, 1e9), False),
    "variance_margin": (0.05, "A POI is reported when its prior variance exceeds the planner's "
                        "bound times (1 + this).", float_range(0.0, 1e6), False),
    "revisit_margin_s": (2.0, "A POI is reported when not observed for longer than its planned "
                         "revisit time plus this, s.", float_range(0.0, 1e9), False),
    "bound_grace_loops": (1.0, "Loops after a trajectory's loop start before variances are "
                          "checked against its bound.", float_range(0.0, 1e6), False),
    "check_period_s": (0.1, "Period of the timer that gives up on instants whose pose after "
                       "them is late (pose_timeout_s), s (node clock); a pose processes the "
                       "instants it covers at once.",
                       float_range(0.001, 10.0), False),
    "diagnostics_period_s": (1.0, "Period of /diagnostics, s (node clock).",
                             float_range(0.01, 3600.0), False),
}


class PoseTopicsError(ValueError):
    """``pose_topics`` is not a valid list of topic names (the message says why)."""


def pose_topics_from_parameter(value: str, node_name: str = NODE_NAME, namespace: str = "/",
                               use_odom: bool = False) -> tuple[str, ...]:
    """The pose topics of the ``pose_topics`` parameter, one per vehicle, in the given order.

    ``value``: comma-separated names (spaces around a name are ignored); empty or blank: the
    single relative topic ``pose`` (``odom`` with ``use_odom``), today's behaviour. Raises
    :class:`PoseTopicsError` for an empty name (``a,,b``, a trailing comma), an invalid ROS
    topic name, or a name given twice (also two spellings of one topic after expansion in
    ``namespace``, e.g. ``pose`` and ``/ns/pose``).
    """
    if not value.strip():
        return ("odom" if use_odom else "pose",)
    names = [name.strip() for name in value.split(",")]
    if any(not name for name in names):
        raise PoseTopicsError(f"pose_topics: empty topic name in {value!r}")
    seen: dict[str, str] = {}
    for name in names:
        try:
            full = expand_topic_name(name, node_name, namespace)
            validate_full_topic_name(full)
        except (InvalidTopicNameException, ValueError) as error:
            raise PoseTopicsError(f"pose_topics: '{name}' is not a valid topic name: "
                                  f"{error}") from error
        if full in seen:
            same = "" if seen[full] == name else f" (as '{seen[full]}')"
            raise PoseTopicsError(f"pose_topics: topic '{name}' is listed twice{same}")
        seen[full] = name
    return tuple(names)


def settings_from_parameters(
    values: Mapping[str, Any], sampling_rate: float | None = None
) -> EstimatorSettings:
    """Validate parameter values with the core's own types; ValueError says why not.

    ``sampling_rate`` (Hz) is the rate chosen by :class:`SamplingRateChoice`; None: the value of
    ``sampling_rate_hz``. It must lie in the parameter's range, also when it is a file's.
    """
    for name, (default, _, _, _) in PARAMETERS.items():
        value = values[name]
        if isinstance(default, float):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"{name}: expected a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"{name}: must be finite, got {value!r}")
    if not values["frame_id"]:
        raise ValueError("frame_id: must not be empty")
    rate = float(values["sampling_rate_hz"] if sampling_rate is None else sampling_rate)
    low, high = SAMPLING_RATE_RANGE_HZ
    if not low <= rate <= high:
        raise ValueError(f"sampling rate {rate:g} Hz is outside [{low:g}, {high:g}] Hz")
    sampler = SamplerSettings(
        sampling_rate=rate,
        wait_ns=seconds_to_ns(values["measurement_wait_s"]),
        pose_timeout_ns=seconds_to_ns(values["pose_timeout_s"]),
        max_pose_gap_ns=seconds_to_ns(values["max_pose_gap_s"]),
        future_tolerance_ns=seconds_to_ns(values["future_tolerance_s"]),
        jump_threshold_ns=seconds_to_ns(values["clock_jump_threshold_s"]),
    )
    return EstimatorSettings(
        sampler=sampler,
        initial_variance_factor=float(values["initial_variance_factor"]),
        initial_mean=float(values["initial_mean"]),
        measurement_tolerance_ns=seconds_to_ns(values["measurement_tolerance_s"]),
        variance_margin=float(values["variance_margin"]),
        revisit_margin_ns=seconds_to_ns(values["revisit_margin_s"]),
        bound_grace_loops=float(values["bound_grace_loops"]),
    )


class EstimatorNode(Node):
    """ROS face of :class:`ftop_core.estimation.estimator.PoiEstimator` (module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        rejected = declare_parameters(self, PARAMETERS)
        use_odom = bool(self.get_parameter("use_odom").value)
        self._pose_topics = pose_topics_from_parameter(
            str(self.get_parameter("pose_topics").value), self.get_name(),
            self.get_namespace(), use_odom)
        self._issues = IssueLog(self.get_logger().warning, INPUT_ISSUE_KINDS)
        self._rate = SamplingRateChoice(self, PARAMETERS, rejected, self._issues)
        settings, file_problem = self._rate.start(
            self._parameter_values(), {n: s[0] for n, s in PARAMETERS.items()},
            settings_from_parameters)
        self._settings = settings
        self._frame_id = str(self.get_parameter("frame_id").value)
        self._core = PoiEstimator(settings, vehicles=len(self._pose_topics))
        self._plan_rate: tuple[int, float] | None = None  # (id, rate) of the last trajectory
        self._published_instants = 0
        self._poses = 0
        self._measurements_used = 0
        self._last_check = PlanCheck(0)
        self._levels: tuple[bytes, bytes] = (DiagnosticStatus.OK, DiagnosticStatus.OK)
        self._last_result: InstantEstimate | None = None

        self._estimates_pub = self.create_publisher(PoiEstimateArray, "estimates", DATA_QOS)
        self._max_variance_pub = self.create_publisher(Float64, "max_variance", DATA_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                                      DATA_QOS)
        pose_type = Odometry if use_odom else PoseStamped
        for vehicle, topic in enumerate(self._pose_topics):
            self.create_subscription(
                pose_type, topic,
                lambda message, vehicle=vehicle: self._on_pose(message, vehicle), POSE_QOS)
        if len(self._pose_topics) > 1:
            self.get_logger().info(f"{len(self._pose_topics)} vehicles: poses from "
                                   + ", ".join(self._pose_topics))
        self.create_subscription(PoiArray, "pois", self._on_pois, POI_QOS)
        self.create_subscription(PoiMeasurement, "measurements", self._on_measurement, DATA_QOS)
        self.create_subscription(TrajectoryMsg, "trajectory", self._on_trajectory, LATCHED_QOS)
        self._timer = self.create_timer(float(self.get_parameter("check_period_s").value),
                                        self._advance)
        self._diagnostics_timer = self.create_timer(
            float(self.get_parameter("diagnostics_period_s").value), self._publish_diagnostics)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        if file_problem is not None:
            self._set_pois(file_problem, f"problem_file {self._rate.file_path}")
        else:
            self.get_logger().info("waiting for POIs (set problem_file or publish on `pois`)")

    # ------------------------------------------------------------------------------ parameters

    def _parameter_values(self, changes: Sequence[Parameter] = ()) -> dict[str, Any]:
        values = {name: self.get_parameter(name).value for name in PARAMETERS}
        values.update({p.name: p.value for p in changes if p.name in PARAMETERS})
        return values

    def _validate_parameters(self, changes: list[Parameter]) -> SetParametersResult:
        """Reject invalid values with a reason (types and ranges are checked by rclpy first).

        The settings are checked at the rate the change would give (a new problem file's own).
        """
        try:
            self._rate.check(self._parameter_values(changes), changes, settings_from_parameters)
        except (ValueError, ProblemError) as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, changes: list[Parameter]) -> None:
        names = {p.name for p in changes}
        values = self._parameter_values()
        before = self._rate.current
        rate, file_problem = self._rate.apply(values, changes)
        self._settings = settings_from_parameters(values, rate.hz)
        self._core.set_settings(self._settings)
        if rate != before:
            self._check_plan_rate()
        if "check_period_s" in names:
            self._timer.cancel()
            self._timer = self.create_timer(float(self.get_parameter("check_period_s").value),
                                            self._advance)
        if "diagnostics_period_s" in names:
            self._diagnostics_timer.cancel()
            self._diagnostics_timer = self.create_timer(
                float(self.get_parameter("diagnostics_period_s").value),
                self._publish_diagnostics)
        if file_problem is not None:
            self._set_pois(file_problem, f"problem_file {self._rate.file_path}")

    # --------------------------------------------------------------------------------- inputs

    def _now(self) -> int:
        return self.get_clock().now().nanoseconds

    def _set_pois(self, problem: Problem, source: str) -> None:
        before = set(self._core.ids)
        self._core.set_pois(poi_models(problem))
        after = set(self._core.ids)
        self.get_logger().info(
            f"{len(after)} POIs from {source} ({len(after & before)} kept their state, "
            f"{len(after - before)} new, {len(before - after)} removed)"
        )

    def _on_pois(self, message: PoiArray) -> None:
        try:
            problem = problem_of_poi_array(message, self._frame_id)
        except (ProblemError, ValueError) as error:
            self._issues.report(Issue("pois_invalid", f"rejected PoiArray: {error}"))
            return
        self._set_pois(problem, "`pois`")

    def _on_pose(self, message: PoseStamped | Odometry, vehicle: int = 0) -> None:
        stamp_ns, frame, position = position_of(message)
        if frame != self._frame_id:
            self._issues.report(Issue("pose_wrong_frame",
                                      f"pose in frame '{frame}', expected '{self._frame_id}'"))
            return
        issue = self._core.add_pose(stamp_ns, position, self._now(), vehicle)
        self._issues.report(issue)
        if issue is None:
            self._poses += 1
            self._advance(timeouts=False)

    def _on_measurement(self, message: PoiMeasurement) -> None:
        self._issues.report(self._core.add_measurement(
            message.poi_id, time_to_ns(message.header.stamp), float(message.value), self._now()
        ))

    def _on_trajectory(self, message: TrajectoryMsg) -> None:
        try:
            if message.header.frame_id not in ("", self._frame_id):
                raise ValueError(f"frame_id '{message.header.frame_id}' is not "
                                 f"'{self._frame_id}'")
            plan = planned_monitoring_from_msg(message)
        except ValueError as error:
            self._issues.report(Issue("trajectory_invalid",
                                      f"trajectory {message.trajectory_id} ignored: {error}"))
            return
        self._plan_rate = (plan.trajectory_id, plan.sampling_rate)
        self._check_plan_rate()
        self._core.set_plan(plan)
        self.get_logger().info(
            f"trajectory {plan.trajectory_id}: loop {plan.period:g} s from "
            f"{plan.origin_ns / 1e9:.3f} s, bounds for {len(plan.peak_variance)} POIs"
        )

    def _check_plan_rate(self) -> None:
        """Report the last trajectory if it was planned for another rate than the one in use."""
        if self._plan_rate is None or self._rate.current is None:
            return
        trajectory_id, planned = self._plan_rate
        rate = self._rate.current
        if abs(planned - rate.hz) > 1e-9 * rate.hz:
            self._issues.report(Issue(
                "trajectory_sampling_rate",
                f"trajectory {trajectory_id} was planned for {planned:g} Hz, the estimator "
                f"samples at {rate}: its bound does not apply",
            ))

    # ----------------------------------------------------------------------------- processing

    def _advance(self, timeouts: bool = True) -> None:
        results, issues = self._core.advance(self._now(), timeouts)
        self._issues.extend(issues)
        rate = self._settings.sampler.sampling_rate
        for result in results:
            if not result.ids:
                continue  # no POIs yet: the grid advances, nothing to publish
            self._measurements_used += int(result.measured.sum())
            self._estimates_pub.publish(
                estimates_to_msg(result, frame_id=self._frame_id, sampling_rate=rate))
            self._max_variance_pub.publish(Float64(data=result.max_variance))
            self._published_instants += 1
            self._last_check = result.check
            self._last_result = result
        if results:
            levels = (_level(self._last_check.overdue), _level(self._last_check.over_bound))
            if levels != self._levels:
                self._levels = levels
                self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        name = self.get_fully_qualified_name()
        hardware = self.get_namespace()
        new = self._issues.new_since_last_call()
        counts = dict(self._issues.counts)
        inputs = status(
            DiagnosticStatus.WARN if new else DiagnosticStatus.OK, f"{name}: inputs",
            (("bad input since the last report: "
              + ", ".join(f"{kind} x{n}" for kind, n in sorted(new.items()))) if new else
             "inputs ok") + f"; sampling rate {self._rate.current}", hardware,
            {**counts, "poses_accepted": self._poses, "instants_processed":
             self._published_instants, "measurements_used": self._measurements_used,
             "vehicles": len(self._pose_topics),
             **self._rate.diagnostics()},
        )
        check = self._last_check
        if check.trajectory_id == 0:
            revisit = status(DiagnosticStatus.OK, f"{name}: revisit",
                             "no trajectory: revisit times not checked", hardware, {})
            variance = status(DiagnosticStatus.OK, f"{name}: variance",
                              "no trajectory: variances not checked against a bound", hardware,
                              self._summary())
        else:
            revisit = status(
                _level(check.overdue), f"{name}: revisit",
                (f"{len(check.overdue)} POI(s) not observed for longer than their planned "
                 "revisit time: " + ", ".join(f"{poi} {late:.1f} s > {planned:.1f} s"
                                              for poi, late, planned in check.overdue[:10]))
                if check.overdue else
                f"every POI revisited in time (trajectory {check.trajectory_id})",
                hardware,
                {poi: f"{late:.3f} s since observed, planned revisit {planned:.3f} s"
                 for poi, late, planned in check.overdue},
            )
            variance = status(
                _level(check.over_bound), f"{name}: variance",
                (f"{len(check.over_bound)} POI(s) above the planner's bound: "
                 + ", ".join(f"{poi} {value:.4g} > {bound:.4g}"
                             for poi, value, bound in check.over_bound[:10]))
                if check.over_bound else (
                    f"every variance within the bound (trajectory {check.trajectory_id})"
                    if check.variance_checked else
                    f"trajectory {check.trajectory_id}: bound not checked yet "
                    "(bound_grace_loops)"),
                hardware,
                {**self._summary(), **{poi: f"prior variance {value:.6g}, bound {bound:.6g}"
                                       for poi, value, bound in check.over_bound}},
            )
        self._diagnostics_pub.publish(DiagnosticArray(
            header=Header(stamp=ns_to_time(max(self._now(), 0))),
            status=[inputs, revisit, variance],
        ))

    def _summary(self) -> dict[str, object]:
        result = self._last_result
        return {
            "pois": len(self._core.ids),
            "sampling_rate_hz": self._settings.sampler.sampling_rate,
            "max_variance": result.max_variance if result is not None else math.nan,
            "last_instant_s": f"{result.stamp_ns / 1e9:.3f}" if result is not None else "none",
        }


def _level(items: Sequence[object]) -> bytes:
    return DiagnosticStatus.WARN if items else DiagnosticStatus.OK


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run ftop_ros estimator_node``: init, spin, clean shutdown.

    An invalid ``pose_topics`` ends the process with status 2 and the reason on stderr.
    """
    try:
        spin_node(EstimatorNode, args)
    except PoseTopicsError as error:
        print(f"{NODE_NAME}: invalid parameter {error}", file=sys.stderr, flush=True)
        raise SystemExit(2) from None


if __name__ == "__main__":
    main()
