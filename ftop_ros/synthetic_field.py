"""synthetic_field: a simulated phenomenon at the POIs, measured where the vehicle flies.

Every POI's value is an independent Gaussian random walk with the POI's process noise w_i
(Eq. 1-2; :class:`ftop_core.estimation.field.RandomWalkField`, seeded by ``seed``). At every
sample instant (the estimator's grid ``t_k = ceil(k 1e9 / f_s)`` ns on the node clock, so
``use_sim_time`` works) the value moves by ``N(0, w_i / f_s)``; when the vehicle's position at
that instant (interpolated between poses, x-y distance <= radius) is inside a POI's region, a
measurement ``value + N(0, v_i)`` stamped with the instant is published. The ground truth of
every POI is published at every instant on a separate topic, for tests and plots.

An instant is processed once a pose stamped at or after it arrived, or ``pose_timeout_s`` after
it without one (then nothing is measured at it), and never again; the same rules and checks as
estimator_node (:mod:`ftop_core.estimation.sampling`). Same seed, same pose stream, same
instants: same values and measurements.

Interfaces (relative names):

- subscribes ``pose`` (geometry_msgs/PoseStamped, BEST_EFFORT depth 100) or ``odom``
  (nav_msgs/Odometry) when ``use_odom``; ``pois`` (ftop_msgs/PoiArray, RELIABLE depth 10).
- publishes ``measurements`` (ftop_msgs/PoiMeasurement) and ``field_truth``
  (ftop_msgs/PoiValues), RELIABLE, VOLATILE, depth 100; ``/diagnostics`` (bad-input counts,
  ``measurement_subscriptions``). Every change of the matched ``measurements`` subscriptions
  is logged (``measurements: N subscription(s) matched``): the topic is VOLATILE, so only
  from then on does a subscriber get every measurement.

A new POI set keeps the value of every surviving id; new ids draw an initial value.

The sampling rate is chosen as estimator_node and planner_node choose it
(:class:`ftop_ros.estimation_io.SamplingRateChoice`): ``sampling_rate_hz`` if it was set, else
the ``sampling.rate_hz`` of the problem file in force (also for POIs from ``pois``), else the
default; it is logged when decided or changed and shown in ``<node>: inputs``
(``sampling_rate_hz``, ``sampling_rate_source``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

try:
    from ftop_msgs.msg import PoiArray, PoiMeasurement, PoiValues
except ModuleNotFoundError as missing:  # pragma: no cover - a half-built colcon workspace
    raise ModuleNotFoundError(
        f"{missing}: the interface package ftop_msgs (msg_defs/) is not built; in a colcon "
        "workspace build both packages: colcon build --base-paths src/ftop src/ftop/msg_defs"
    ) from missing
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.event_handler import PublisherEventCallbacks, QoSPublisherMatchedInfo
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Header

from ftop_core.estimation.field import RandomWalkField
from ftop_core.estimation.sampling import InstantSampler, Issue, SamplerSettings, seconds_to_ns
from ftop_core.evaluation.monitoring import INITIAL_VARIANCE_FACTOR, observed_mask
from ftop_core.planning.problem import Problem, ProblemError
from ftop_ros.conversions import ns_to_time
from ftop_ros.estimation_io import (
    DATA_QOS,
    DIAGNOSTICS_TOPIC,
    POI_QOS,
    POSE_QOS,
    IssueLog,
    SamplingRateChoice,
    declare_parameters,
    float_range,
    integer_range,
    measurement_msg,
    position_of,
    problem_of_poi_array,
    spin_node,
    status,
    values_msg,
)
from ftop_ros.parameter_sources import DEFAULT_SAMPLING_RATE_HZ, SAMPLING_RATE_RANGE_HZ

__all__ = ["SyntheticFieldNode", "PARAMETERS", "main"]

NODE_NAME = "synthetic_field"

#: Kinds of bad input this node counts.
FIELD_ISSUE_KINDS = (
    "pose_not_finite", "pose_out_of_order", "pose_from_future", "pose_wrong_frame",
    "clock_not_started", "clock_jump_backward", "clock_jump_forward", "pois_invalid",
)

# name -> (default, description, range or None, read_only)
PARAMETERS: dict[str, tuple[Any, str, Any, bool]] = {
    "frame_id": ("map", "Frame of the POIs and poses (ENU).", None, True),
    "problem_file": ("", "Problem YAML (the planner's format) with the POIs; empty: wait for "
                     "`pois`.", None, False),
    "sampling_rate_hz": (DEFAULT_SAMPLING_RATE_HZ, "Sampling rate f_s, Hz. The problem file's "
                         "unless set (as in planner_node); the default only without a file.",
                         float_range(*SAMPLING_RATE_RANGE_HZ), False),
    "seed": (0, "Seed of the random generator.", integer_range(0, 2**31 - 1), True),
    "initial_mean": (0.0, "Mean of the initial values.", float_range(-1e12, 1e12), True),
    "initial_variance_factor": (INITIAL_VARIANCE_FACTOR, "Variance of a POI's initial value = "
                                "this times its w (the estimator's initial variance).",
                                float_range(0.0, 1e12), True),
    "use_odom": (False, "Read positions from `odom` instead of `pose`.", None, True),
    "pose_timeout_s": (0.5, "An instant without a pose after it is processed without a "
                       "position (no measurement) this long after it, s.",
                       float_range(0.0, 3600.0), False),
    "max_pose_gap_s": (1.0, "Largest time between the two poses a position is interpolated "
                       "from, s.", float_range(1e-6, 3600.0), False),
    "future_tolerance_s": (0.2, "Poses stamped more than this ahead of the node clock are "
                           "rejected, s.", float_range(0.0, 3600.0), False),
    "clock_jump_threshold_s": (10.0, "A forward clock step larger than this is reported, s.",
                               float_range(0.001, 1e9), False),
    "check_period_s": (0.1, "Period of the timer that gives up on instants whose pose after "
                       "them is late (pose_timeout_s), s; a pose processes the instants it "
                       "covers at once.",
                       float_range(0.001, 10.0), True),
}


def sampler_settings(values: Mapping[str, Any], sampling_rate: float | None = None
                     ) -> SamplerSettings:
    """Validated timing rules (ValueError says why not).

    ``sampling_rate`` (Hz) is the rate chosen by :class:`SamplingRateChoice`; None: the value of
    ``sampling_rate_hz``. It must lie in the parameter's range, also when it is a file's.
    """
    rate = float(values["sampling_rate_hz"] if sampling_rate is None else sampling_rate)
    low, high = SAMPLING_RATE_RANGE_HZ
    if not low <= rate <= high:
        raise ValueError(f"sampling rate {rate:g} Hz is outside [{low:g}, {high:g}] Hz")
    return SamplerSettings(
        sampling_rate=rate,
        wait_ns=0,
        pose_timeout_ns=seconds_to_ns(values["pose_timeout_s"]),
        max_pose_gap_ns=seconds_to_ns(values["max_pose_gap_s"]),
        future_tolerance_ns=seconds_to_ns(values["future_tolerance_s"]),
        jump_threshold_ns=seconds_to_ns(values["clock_jump_threshold_s"]),
    )


class SyntheticFieldNode(Node):
    """ROS face of :class:`ftop_core.estimation.field.RandomWalkField` (module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        rejected = declare_parameters(self, PARAMETERS)
        self._issues = IssueLog(self.get_logger().warning, FIELD_ISSUE_KINDS)
        self._rate = SamplingRateChoice(self, PARAMETERS, rejected, self._issues)
        settings, file_problem = self._rate.start(
            self._values(), {n: s[0] for n, s in PARAMETERS.items()}, sampler_settings)
        self._frame_id = str(self.get_parameter("frame_id").value)
        self._sampler = InstantSampler(settings)
        self._field: RandomWalkField | None = None
        self._problem: Problem | None = None
        self._seed = int(self.get_parameter("seed").value)
        self._measurements = 0
        self._measurement_pub = self.create_publisher(
            PoiMeasurement, "measurements", DATA_QOS,
            event_callbacks=PublisherEventCallbacks(matched=self._on_measurements_matched))
        self._truth_pub = self.create_publisher(PoiValues, "field_truth", DATA_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                                      DATA_QOS)
        if self.get_parameter("use_odom").value:
            self.create_subscription(Odometry, "odom", self._on_pose, POSE_QOS)
        else:
            self.create_subscription(PoseStamped, "pose", self._on_pose, POSE_QOS)
        self.create_subscription(PoiArray, "pois", self._on_pois, POI_QOS)
        self.create_timer(float(self.get_parameter("check_period_s").value), self._advance)
        self.create_timer(1.0, self._publish_diagnostics)
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)
        if file_problem is not None:
            self._set_problem(file_problem)

    def _values(self, changes: Sequence[Parameter] = ()) -> dict[str, Any]:
        values = {name: self.get_parameter(name).value for name in PARAMETERS}
        values.update({p.name: p.value for p in changes if p.name in PARAMETERS})
        return values

    def _validate(self, changes: list[Parameter]) -> SetParametersResult:
        """Reject invalid values with a reason, at the rate the change would give."""
        try:
            self._rate.check(self._values(changes), changes, sampler_settings)
        except (ValueError, ProblemError) as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply(self, changes: list[Parameter]) -> None:
        values = self._values()
        rate, file_problem = self._rate.apply(values, changes)
        settings = sampler_settings(values, rate.hz)
        if settings.sampling_rate != self._sampler.settings.sampling_rate:
            sampler = InstantSampler(settings)
            sampler.track = self._sampler.track
            sampler.restore_clock(self._sampler)
            self._sampler = sampler
            if self._field is not None:
                self._field.sampling_rate = settings.sampling_rate
        else:
            self._sampler.settings = settings
        if file_problem is not None:
            self._set_problem(file_problem)

    def _set_problem(self, problem: Problem) -> None:
        factor = float(self.get_parameter("initial_variance_factor").value)
        w, v = problem.process_noise, problem.measurement_noise
        if self._field is None:
            self._field = RandomWalkField(
                problem.ids, w, v, self._sampler.settings.sampling_rate, self._seed,
                float(self.get_parameter("initial_mean").value), factor * w)
        else:
            self._field.set_pois(problem.ids, w, v, factor * w)
        self._problem = problem
        self.get_logger().info(f"field of {len(problem.pois)} POIs (seed {self._seed})")

    def _on_pois(self, message: PoiArray) -> None:
        try:
            problem = problem_of_poi_array(message, self._frame_id)
        except (ProblemError, ValueError) as error:
            self._issues.report(Issue("pois_invalid", f"rejected PoiArray: {error}"))
            return
        self._set_problem(problem)

    def _on_measurements_matched(self, info: QoSPublisherMatchedInfo) -> None:
        """Log every change of the matched `measurements` subscriptions.

        The topic is VOLATILE: a measurement published before an estimator's subscription is
        matched never reaches it, so the log says from when on one can count on delivery.
        """
        self.get_logger().info(
            f"measurements: {info.current_count} subscription(s) matched")

    def _now(self) -> int:
        return self.get_clock().now().nanoseconds

    def _on_pose(self, message: PoseStamped | Odometry) -> None:
        stamp_ns, frame, position = position_of(message)
        if frame != self._frame_id:
            self._issues.report(Issue("pose_wrong_frame",
                                      f"pose in frame '{frame}', expected '{self._frame_id}'"))
            return
        issue = self._sampler.add_pose(stamp_ns, position, self._now())
        self._issues.report(issue)
        if issue is None:
            self._advance(timeouts=False)

    def _advance(self, timeouts: bool = True) -> None:
        instants, issues = self._sampler.ready(self._now(), timeouts)
        self._issues.extend(issues)
        field, problem = self._field, self._problem
        if field is None or problem is None:
            return
        for instant in instants:
            truth = field.advance(instant.skipped)
            if instant.position is not None:
                observed = observed_mask(instant.position, problem.centres_xy, problem.radii)
            else:
                observed = [False] * len(field.ids)
            measured = field.measure(observed)
            for i in [i for i, seen in enumerate(observed) if seen]:
                self._measurement_pub.publish(
                    measurement_msg(field.ids[i], instant.stamp_ns, measured[i]))
                self._measurements += 1
            self._truth_pub.publish(values_msg(field.ids, instant.stamp_ns, truth))

    def _publish_diagnostics(self) -> None:
        new = self._issues.new_since_last_call()
        self._diagnostics_pub.publish(DiagnosticArray(
            header=Header(stamp=ns_to_time(max(self._now(), 0))),
            status=[status(
                DiagnosticStatus.WARN if new else DiagnosticStatus.OK,
                f"{self.get_fully_qualified_name()}: inputs",
                (("bad input since the last report: "
                  + ", ".join(f"{k} x{n}" for k, n in sorted(new.items()))) if new else
                 "inputs ok") + f"; sampling rate {self._rate.current}", self.get_namespace(),
                {**dict(self._issues.counts), "measurements_published": self._measurements,
                 "measurement_subscriptions": self._measurement_pub.get_subscription_count(),
                 **self._rate.diagnostics()},
            )],
        ))


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run ftop_ros synthetic_field``: init, spin, clean shutdown."""
    spin_node(SyntheticFieldNode, args)


if __name__ == "__main__":
    main()
