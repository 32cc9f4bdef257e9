"""tracker_node: flies ftop trajectories over MAVLink (ArduPilot GUIDED, PX4 OFFBOARD).

A thin ROS face of :class:`ftop_core.mavlink.tracker.Tracker` (the MAVLink I/O thread, the
flight state machine, the approach planner). Interfaces (relative names, QoS per topic):

- subscribes ``trajectory`` (ftop_msgs/Trajectory; RELIABLE, TRANSIENT_LOCAL, depth 5): each
  one is converted exactly (:func:`ftop_ros.conversions.trajectory_from_msg`) and scheduled by
  its ``start_stamp`` on the node clock (timing contract in Trajectory.msg: the active one is
  flown until the new one's start, then the new one, exactly then). A malformed message or one
  in another frame is reported on ``state`` and dropped; the previous one keeps flying.
- publishes ``pose`` (geometry_msgs/PoseStamped, ENU, ``frame_id``) and ``odom``
  (nav_msgs/Odometry, twist in the body frame ``base_link``, FLU) from LOCAL_POSITION_NED and
  ATTITUDE; ``setpoint`` (geometry_msgs/PoseStamped: the position and yaw just sent);
  ``tracking_error`` (ftop_msgs/TrackingError) - all RELIABLE, VOLATILE, depth 10;
  ``state`` (ftop_msgs/TrackerState) and ``vehicle_limits`` (ftop_msgs/VehicleLimits), both
  RELIABLE, TRANSIENT_LOCAL, depth 1 (latched); ``battery`` (sensor_msgs/BatteryState, from
  SYS_STATUS / BATTERY_STATUS, at each new battery message; RELIABLE, VOLATILE, depth 10).
- serves ``battery_swapped`` (std_srvs/Trigger): the person at the base says the battery was
  swapped; a vehicle waiting for the swap (phase awaiting_swap or swap_overdue) takes off.

Sorties (a trajectory with ``has_mission``, ``auto_start`` and ``fly_sorties`` on;
:mod:`ftop_core.mavlink.sortie`): at each turnaround the vehicle lands at the base, disarms,
waits for the swap, takes off and rejoins the trajectory, every step on ``state``; it returns
early when the battery would not last the sortie with the reserve.

The trajectory is stale (the vehicle holds) when no node has published on ``trajectory`` for
``stale_timeout_s`` (the planner is gone) or the node clock has not advanced for that long
(a stopped /clock with use_sim_time). SIGINT / SIGTERM run the ``on_exit`` action (hold or
land), wait for the vehicle to confirm it, and exit 0 (1 if it could not be confirmed).
Invalid parameters at start-up: one line on stderr and exit status 2.
"""

from __future__ import annotations

import collections
import math
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import rclpy

from ftop_core.stop_signals import stop_on_signals
from ftop_ros.node_parameters import float_range, integer_range, parameter_descriptor

try:
    from ftop_msgs.msg import TrackerState, TrackingError, VehicleLimits
    from ftop_msgs.msg import Trajectory as TrajectoryMsg
except ModuleNotFoundError as missing:  # pragma: no cover - a half-built colcon workspace
    raise ModuleNotFoundError(
        f"{missing}: the interface package ftop_msgs (msg_defs/) is not built; in a colcon "
        "workspace build both packages: colcon build --base-paths src/ftop src/ftop/msg_defs"
    ) from missing
from geometry_msgs.msg import PoseStamped, Vector3
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import (
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import BatteryState
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from ftop_core.mavlink.autopilot import AUTOPILOT_CHOICES
from ftop_core.mavlink.connection import validate_url
from ftop_core.mavlink.feedforward import FEEDFORWARD_MODES, Feedforward
from ftop_core.mavlink.flight import EXIT_ACTIONS, PHASES, FlightConfig, TrackerStatus
from ftop_core.mavlink.frames import (
    attitude_ned_to_enu_quaternion,
    body_rates_frd_to_flu,
    enu_to_ned,
    rotation_ned_frd,
)
from ftop_core.mavlink.limits import LIMIT_CHECK_MODES, VehicleLimitValues
from ftop_core.mavlink.link_guard import LinkGuard, LinkSecurity, load_signing_key
from ftop_core.mavlink.schedule import Mission, ScheduledTrajectory
from ftop_core.mavlink.setpoint import YAW_MODES
from ftop_core.mavlink.sortie import SortieConfig
from ftop_core.mavlink.tracker import TickRecord, Tracker
from ftop_core.planning.region import Limits
from ftop_core.planning.trajectory import TrajectoryFormatError
from ftop_ros.conversions import ns_to_time, time_to_ns, trajectory_from_msg

__all__ = ["PARAMETERS", "TrackerNode", "TrackerSettings", "main", "settings_from_parameters"]

NODE_NAME = "tracker_node"

LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: The trajectory input: latched (a late tracker gets the current one), a few kept.
TRAJECTORY_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
#: Streams (pose, odom, setpoint, tracking_error): reliable, so every subscriber matches.
STREAM_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

_PHASE_NUMBER = {name: number for number, name in enumerate(PHASES)}


# name -> (default, description, range or None, read_only)
PARAMETERS: dict[str, tuple[Any, str, Any, bool]] = {
    "mavlink_url": ("udpin:127.0.0.1:14550", "pymavlink connection string of the vehicle: "
                    "udpin:HOST:PORT (listen; ArduPilot SITL udpclient, PX4 :14540), "
                    "tcp:HOST:PORT (connect, e.g. tcp:127.0.0.1:5760), udpout:, tcpin:, "
                    "/dev/DEVICE[,BAUD].", None, True),
    "autopilot": ("auto", "auto (from HEARTBEAT.autopilot), ardupilot or px4.", None, True),
    "setpoint_rate_hz": (20.0, "SET_POSITION_TARGET_LOCAL_NED rate, Hz (PX4 needs >= 2).",
                         float_range(2.0, 100.0), True),
    "system_id": (1, "Our MAVLink system id (a companion computer's).", integer_range(1, 255),
                  True),
    "component_id": (191, "Our MAVLink component id (191: MAV_COMP_ID_ONBOARD_COMPUTER).",
                     integer_range(1, 255), True),
    "yaw_mode": ("velocity", "velocity (nose along the horizontal velocity), fixed (the heading "
                 "when tracking began) or ignore (the autopilot chooses).", None, True),
    "auto_start": (False, "Set the mode, arm and take off by ourselves; false: wait until "
                   "someone else put the vehicle in GUIDED/OFFBOARD, armed and airborne.",
                   None, True),
    "takeoff_altitude": (10.0, "auto_start: climb this far above the point of arming, m.",
                         float_range(1.0, 500.0), True),
    "stale_timeout_s": (2.0, "Hold when no node has published on `trajectory` (or the node "
                        "clock has not advanced) for this long, s.", float_range(0.1, 3600.0),
                        False),
    "limits_check": ("refuse", "refuse (a trajectory beyond the autopilot's limits is not "
                     "flown) or warn (flown, with a warning on `state`).", None, False),
    "on_exit": ("hold", "On SIGINT/SIGTERM: hold (stop and hold position) or land; confirmed "
                "by the vehicle before the node exits.", None, False),
    "frame_id": ("map", "ENU frame of trajectories, pose, setpoint (LOCAL_NED origin).", None,
                 True),
    "setpoint_lead_s": (0.0, "Send the trajectory's state this far ahead, s, to make up for "
                        "a response delay of the airframe (0: none; PX4 needs none: see "
                        "acceleration_feedforward).", float_range(0.0, 2.0), False),
    "acceleration_feedforward": ("auto", "auto (compensated on PX4, plain otherwise), plain "
                                 "(the trajectory's acceleration as it is) or compensated "
                                 "(horizontal (1 + MPC_XY_VEL_D_ACC) a + c v: PX4's velocity "
                                 "loop D term on the measured acceleration and the airframe's "
                                 "drag c, estimated in flight; see docs/flying.md).", None,
                                 False),
    "setpoint_thread_priority": (0, "SCHED_FIFO priority of the MAVLink I/O thread that sends "
                                 "the setpoints, 1..99, so they leave on time when other "
                                 "processes saturate the CPU (needs CAP_SYS_NICE or an rtprio "
                                 "limit; if refused, a warning and normal scheduling); 0: "
                                 "normal scheduling.", integer_range(0, 99), True),
    "signing_key_file": ("", "File with the 32-byte MAVLink 2 signing key (raw, or 64 hex "
                         "digits; mode 0600, ours): outgoing messages signed, incoming ones "
                         "without a valid signature dropped and counted on `state`. Empty: an "
                         "unsigned link. The key is never logged; see docs/flying.md.",
                         None, True),
    "fly_sorties": (True, "With auto_start and a trajectory with sorties (has_mission): land "
                    "at the base at each turnaround, wait for the battery swap, take off and "
                    "rejoin; false: hover through the turnarounds.", None, False),
    "land_tolerance_m": (1.0, "A landing farther than this from the base (horizontal, m) is "
                         "reported on `state`.", float_range(0.05, 100.0), False),
    "swap_rise": (0.1, "A battery swap is the state of charge rising by this fraction.",
                  float_range(0.01, 1.0), False),
    "swap_timeout_s": (600.0, "Landed and disarmed this long without a swap: stay landed "
                       "(phase swap_overdue), s.", float_range(1.0, 86400.0), False),
    "landing_time_s": (0.0, "Time budgeted for the descent on top of the rest of the sortie "
                       "in the early-return check, s (0: the descent comes out of the reserve, "
                       "as the planner counts it in the turnaround).", float_range(0.0, 600.0),
                       False),
    "battery_capacity_mah": (0.0, "Battery capacity, mAh, for the remaining-time estimate "
                             "(charge used / capacity is finer than the percentage); 0: from "
                             "the percentage.", float_range(0.0, 1e6), False),
    "vehicle_system_id": (0, "MAVLink system id of the vehicle to fly; messages of other "
                          "systems are ignored and counted on `state`. 0: the first flight "
                          "controller heard.", integer_range(0, 255), True),
}


@dataclass(frozen=True)
class TrackerSettings:
    """Validated parameters."""

    mavlink_url: str
    system_id: int
    component_id: int
    frame_id: str
    stale_timeout: float
    on_exit: str
    flight: FlightConfig
    thread_priority: int = 0
    signing_key_file: str = ""  # the path only: the key is read when the link opens
    vehicle_system_id: int = 0


def settings_from_parameters(values: Mapping[str, Any]) -> TrackerSettings:
    """Validate parameter values; ValueError says which one and why."""
    for name, (default, _, _, _) in PARAMETERS.items():
        value = values[name]
        if isinstance(default, float) and (
            isinstance(value, bool) or not isinstance(value, (int, float))
            or not math.isfinite(value)
        ):
            raise ValueError(f"{name}: expected a finite number, got {value!r}")
    choices = {"autopilot": AUTOPILOT_CHOICES, "yaw_mode": YAW_MODES,
               "limits_check": LIMIT_CHECK_MODES, "on_exit": EXIT_ACTIONS,
               "acceleration_feedforward": FEEDFORWARD_MODES}
    for name, allowed in choices.items():
        if values[name] not in allowed:
            raise ValueError(f"{name}: {values[name]!r} is not one of {', '.join(allowed)}")
    try:
        validate_url(values["mavlink_url"])
    except ValueError as error:
        raise ValueError(str(error)) from None
    if not values["frame_id"]:
        raise ValueError("frame_id: must not be empty")
    key_file = str(values["signing_key_file"]).strip()
    if key_file:
        try:
            load_signing_key(key_file)  # checked now, read again by the node; never kept here
        except ValueError as error:
            raise ValueError(f"signing_key_file: {error}") from None
    flight = FlightConfig(
        autopilot=values["autopilot"],
        auto_start=bool(values["auto_start"]),
        takeoff_altitude=float(values["takeoff_altitude"]),
        limits_check=values["limits_check"],
        yaw_mode=values["yaw_mode"],
        setpoint_period=1.0 / float(values["setpoint_rate_hz"]),
        setpoint_lead=float(values["setpoint_lead_s"]),
        acceleration_feedforward=values["acceleration_feedforward"],
        sorties=SortieConfig(
            enabled=bool(values["fly_sorties"]),
            land_tolerance=float(values["land_tolerance_m"]),
            swap_rise=float(values["swap_rise"]),
            swap_timeout=float(values["swap_timeout_s"]),
            landing_time_s=float(values["landing_time_s"]),
            capacity_mah=float(values["battery_capacity_mah"]),
        ),
    )
    return TrackerSettings(
        mavlink_url=values["mavlink_url"],
        system_id=int(values["system_id"]),
        component_id=int(values["component_id"]),
        frame_id=str(values["frame_id"]),
        stale_timeout=float(values["stale_timeout_s"]),
        on_exit=values["on_exit"],
        flight=flight,
        thread_priority=int(values["setpoint_thread_priority"]),
        signing_key_file=key_file,
        vehicle_system_id=int(values["vehicle_system_id"]),
    )


class TrackerNode(Node):
    """ROS face of the tracker (see the module docstring)."""

    def __init__(self, settings: TrackerSettings | None = None, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        if settings is None:
            settings = self.declare_and_validate()
        self.settings = settings
        self._records: collections.deque[TickRecord] = collections.deque(maxlen=500)
        self._last_position_time: float | None = None
        self._last_state: tuple | None = None
        self._last_state_wall = 0.0
        self._limits_published: VehicleLimitValues | None = None
        self._have_trajectory = False
        self._publisher_seen_wall = time.monotonic()
        self._clock_value = self.get_clock().now().nanoseconds
        self._clock_changed_wall = time.monotonic()

        self._pose_pub = self.create_publisher(PoseStamped, "pose", STREAM_QOS)
        self._odom_pub = self.create_publisher(Odometry, "odom", STREAM_QOS)
        self._setpoint_pub = self.create_publisher(PoseStamped, "setpoint", STREAM_QOS)
        self._error_pub = self.create_publisher(TrackingError, "tracking_error", STREAM_QOS)
        self._state_pub = self.create_publisher(TrackerState, "state", LATCHED_QOS)
        self._limits_pub = self.create_publisher(VehicleLimits, "vehicle_limits", LATCHED_QOS)
        self._battery_pub = self.create_publisher(BatteryState, "battery", STREAM_QOS)
        self._battery_time: float | None = None
        self._swap_service = self.create_service(Trigger, "battery_swapped", self._on_swapped)
        self._trajectory_sub = self.create_subscription(
            TrajectoryMsg, "trajectory", self._on_trajectory, TRAJECTORY_QOS)
        self._records_ready = self.create_guard_condition(self._publish_records)
        self.create_timer(0.2, self._check_stale)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        key = load_signing_key(settings.signing_key_file) if settings.signing_key_file else None
        guard = LinkGuard(key, vehicle_system_id=settings.vehicle_system_id)
        del key
        self._security_logged: tuple | None = None
        self._feedforward_logged: Feedforward | None = None
        self._clock_logged: str | None = None
        self.tracker = Tracker(
            settings.mavlink_url,
            system_id=settings.system_id,
            component_id=settings.component_id,
            config=settings.flight,
            clock=self._now,
            on_tick=self._on_tick,
            thread_priority=settings.thread_priority,
            guard=guard,
        )
        self.tracker.start()
        link = self.tracker.link
        scheduling = link.scheduling
        self.get_logger().info(
            f"MAVLink {settings.mavlink_url} as {settings.system_id}/{settings.component_id}, "
            f"autopilot {settings.flight.autopilot}, {1.0 / settings.flight.setpoint_period:g} "
            f"Hz, auto_start {settings.flight.auto_start}, I/O thread {scheduling}, "
            + (f"signed (key file {settings.signing_key_file})" if guard.signed else "unsigned")
            + (f", vehicle system {settings.vehicle_system_id}"
               if settings.vehicle_system_id else "")
        )
        if link.scheduling_refused:
            self.get_logger().warning(
                f"setpoint_thread_priority {settings.thread_priority}: the MAVLink I/O thread "
                f"runs with {scheduling}; setpoints may leave late on a saturated CPU")

    # ------------------------------------------------------------------------ parameters

    def declare_and_validate(self) -> TrackerSettings:
        """Declare every parameter; ValueError (why) on an invalid start-up value."""
        for name, (default, description, value_range, read_only) in PARAMETERS.items():
            descriptor = parameter_descriptor(name, default, description, value_range,
                                              read_only)
            try:
                self.declare_parameter(name, default, descriptor)
            except (InvalidParameterTypeException, InvalidParameterValueException) as error:
                raise ValueError(f"{name}: {error}") from None
        return settings_from_parameters(self._values())

    def _values(self, changes: list[Parameter] = ()) -> dict[str, Any]:
        values = {name: self.get_parameter(name).value for name in PARAMETERS}
        values.update({p.name: p.value for p in changes if p.name in PARAMETERS})
        return values

    def _validate_parameters(self, changes: list[Parameter]) -> SetParametersResult:
        try:
            settings_from_parameters(self._values(changes))
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, changes: list[Parameter]) -> None:
        del changes
        settings = settings_from_parameters(self._values())
        # the link and the tick rate stay as they were (read-only parameters)
        self.settings = replace(settings, mavlink_url=self.settings.mavlink_url)
        self.tracker.update_config(replace(
            settings.flight, setpoint_period=self.settings.flight.setpoint_period))

    # ------------------------------------------------------------------------------ inputs

    def _now(self) -> float:
        """The node clock in seconds (use_sim_time aware); called from the I/O thread."""
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_trajectory(self, message: TrajectoryMsg) -> None:
        frame = message.header.frame_id
        if frame not in ("", self.settings.frame_id):
            self._reject(message, f"frame_id '{frame}' is not '{self.settings.frame_id}'")
            return
        try:
            trajectory = trajectory_from_msg(message)
            declared = None
            if message.v_max > 0 and message.a_max > 0:
                declared = Limits(float(message.v_max), float(message.a_max),
                                  float(message.j_max) or None)
            entry = ScheduledTrajectory.create(
                message.trajectory_id, time_to_ns(message.start_stamp) * 1e-9, trajectory,
                declared=declared, received_time=self._now(), mission=_mission(message),
            )
        except (TrajectoryFormatError, ValueError, TypeError) as error:
            self._reject(message, str(error))
            return
        self._have_trajectory = True
        self.tracker.submit_trajectory(entry)
        self.get_logger().info(
            f"trajectory {message.trajectory_id}: period {message.period:g} s, starts at "
            f"{entry.start_time:.3f} s, reaches {entry.usage.speed:.2f} m/s, "
            f"{entry.usage.acceleration:.2f} m/s^2, {entry.usage.jerk:.2f} m/s^3"
        )

    def _on_swapped(self, request: Trigger.Request,
                    response: Trigger.Response) -> Trigger.Response:
        del request
        latest = self.tracker.latest()
        phase = latest.status.phase if latest is not None else ""
        self.tracker.report_swap()
        response.success = phase in ("awaiting_swap", "swap_overdue")
        response.message = ("battery swap noted: taking off" if response.success else
                            f"battery swap noted, but the vehicle is not waiting for one "
                            f"(phase {phase or 'unknown'})")
        self.get_logger().info(f"battery_swapped: {response.message}")
        return response

    def _reject(self, message: TrajectoryMsg, reason: str) -> None:
        text = f"trajectory {message.trajectory_id} rejected: {reason}"
        self.get_logger().error(text)
        self.tracker.report_error(text)

    def _check_stale(self) -> None:
        wall = time.monotonic()
        if self.count_publishers(self._trajectory_sub.topic_name) > 0:
            self._publisher_seen_wall = wall
        now = self.get_clock().now().nanoseconds
        if now != self._clock_value:
            self._clock_value = now
            self._clock_changed_wall = wall
        timeout = self.settings.stale_timeout
        stale = self._have_trajectory and (
            wall - self._publisher_seen_wall > timeout or wall - self._clock_changed_wall > timeout
        )
        self.tracker.set_stale(stale)

    # -------------------------------------------------------------------------- publishing

    def _on_tick(self, record: TickRecord) -> None:
        """I/O thread: queue the record; the executor publishes it."""
        self._records.append(record)
        self._records_ready.trigger()

    def _publish_records(self) -> None:
        while self._records:
            self._publish(self._records.popleft())

    def _header(self, seconds: float) -> Header:
        return Header(stamp=ns_to_time(max(0, round(seconds * 1e9))),
                      frame_id=self.settings.frame_id)

    def _publish(self, record: TickRecord) -> None:
        telemetry, vehicle, status = record.telemetry, record.vehicle, record.status
        header = self._header(record.time)
        if record.setpoint is not None:
            setpoint = PoseStamped(header=header)
            p = record.setpoint.position
            setpoint.pose.position.x, setpoint.pose.position.y = float(p[0]), float(p[1])
            setpoint.pose.position.z = float(p[2])
            yaw = record.setpoint.yaw
            setpoint.pose.orientation.w = 1.0
            if yaw is not None:
                setpoint.pose.orientation.z = math.sin(yaw / 2.0)
                setpoint.pose.orientation.w = math.cos(yaw / 2.0)
            self._setpoint_pub.publish(setpoint)
        if not math.isnan(status.horizontal_error) and vehicle is not None:
            measured = self._header(record.time - min(vehicle.position_age, 1.0))
            x, y, z = status.error_vector
            error = TrackingError(header=measured, horizontal=status.horizontal_error,
                                  vertical=status.vertical_error, error=Vector3(x=x, y=y, z=z))
            self._error_pub.publish(error)
        if vehicle is not None and vehicle.position is not None and (
            telemetry.position_time != self._last_position_time
        ):
            self._last_position_time = telemetry.position_time
            self._publish_pose(record)
        self._publish_state(record, status)
        self._log_feedforward()
        self._log_clock(telemetry)
        self._publish_battery(record)
        limits = status.vehicle_limits
        if limits is not None and limits is not self._limits_published:
            self._limits_published = limits
            self._limits_pub.publish(self._limits_message(limits, header))

    def _publish_pose(self, record: TickRecord) -> None:
        telemetry, vehicle = record.telemetry, record.vehicle
        assert vehicle is not None and vehicle.position is not None
        # stamped when the autopilot measured it: its time_boot_ms mapped onto the link clock
        # (ftop_core.mavlink.clock, TIMESYNC or the messages' own times), then onto the node
        # clock by the age at this tick; the arrival time only where no mapping exists yet
        measured = telemetry.position_measured
        if measured is None:
            measured = telemetry.position_time or telemetry.time
        age = max(0.0, telemetry.time - measured)
        header = self._header(record.time - age)
        pose = PoseStamped(header=header)
        position = vehicle.position
        pose.pose.position.x, pose.pose.position.y = float(position[0]), float(position[1])
        pose.pose.position.z = float(position[2])
        pose.pose.orientation.w = 1.0
        odom = Odometry(header=header, child_frame_id="base_link")
        odom.pose.pose.position = pose.pose.position
        velocity = vehicle.velocity if vehicle.velocity is not None else np.zeros(3)
        if telemetry.attitude is not None:
            x, y, z, w = attitude_ned_to_enu_quaternion(*telemetry.attitude)
            for orientation in (pose.pose.orientation, odom.pose.pose.orientation):
                orientation.x, orientation.y, orientation.z, orientation.w = x, y, z, w
            # body velocity (FLU) = R_enu_flu^T v_enu, with R_enu_flu = S R_ned_frd F
            rotation = rotation_ned_frd(*telemetry.attitude)
            body = np.diag([1.0, -1.0, -1.0]) @ rotation.T @ enu_to_ned(velocity)
            odom.twist.twist.linear = Vector3(x=float(body[0]), y=float(body[1]),
                                              z=float(body[2]))
            if telemetry.body_rates is not None:
                rates = body_rates_frd_to_flu(telemetry.body_rates)
                odom.twist.twist.angular = Vector3(x=float(rates[0]), y=float(rates[1]),
                                                   z=float(rates[2]))
        self._pose_pub.publish(pose)
        self._odom_pub.publish(odom)

    def _publish_battery(self, record: TickRecord) -> None:
        battery = record.telemetry.battery
        if battery is None or battery.time == self._battery_time:
            return
        self._battery_time = battery.time
        message = BatteryState(header=self._header(record.time))
        message.header.frame_id = "base_link"
        message.voltage = float(battery.voltage)
        message.current = -float(battery.current)  # BatteryState: negative when discharging
        message.percentage = float(battery.remaining)
        message.charge = math.nan
        message.capacity = math.nan
        message.design_capacity = math.nan
        capacity = self.settings.flight.sorties.capacity_mah
        if capacity > 0:
            message.design_capacity = message.capacity = capacity / 1000.0  # Ah
            if math.isfinite(battery.consumed_mah):
                message.charge = max(0.0, capacity - battery.consumed_mah) / 1000.0
        message.power_supply_status = BatteryState.POWER_SUPPLY_STATUS_DISCHARGING
        message.power_supply_health = BatteryState.POWER_SUPPLY_HEALTH_UNKNOWN
        message.power_supply_technology = BatteryState.POWER_SUPPLY_TECHNOLOGY_UNKNOWN
        message.present = True
        self._battery_pub.publish(message)

    def _publish_state(self, record: TickRecord, status: TrackerStatus) -> None:
        security = record.telemetry.security or LinkSecurity(signed=False)
        self._log_security(security, status.link_up)
        key = (status.phase, status.message, status.link_up, status.mode, status.armed,
               status.sortie, status.swaps,
               status.trajectory_id, status.last_error, status.last_command,
               status.refused_trajectory_id,
               security.signed, security.dropped_unsigned_or_bad > 0, security.other_senders > 0)
        wall = time.monotonic()
        if key == self._last_state and wall - self._last_state_wall < 1.0:
            return
        if key != self._last_state:
            self.get_logger().info(
                f"{status.phase}: {status.message}"
                + (f" [last error: {status.last_error}]" if status.last_error else ""))
        self._last_state, self._last_state_wall = key, wall
        state = TrackerState(
            header=self._header(record.time),
            link_up=status.link_up,
            autopilot=status.autopilot,
            mode=status.mode,
            custom_mode=int(status.custom_mode) & 0xFFFFFFFF,
            armed=status.armed,
            phase=_PHASE_NUMBER[status.phase],
            phase_name=status.phase,
            trajectory_id=int(status.trajectory_id),
            message=status.message,
            last_error=status.last_error,
            last_command=status.last_command,
            last_command_id=int(status.last_command_id),
            last_command_result=int(status.last_command_result),
            refused_quantities=[v.quantity for v in status.refused],
            refused_values=[float(v.trajectory_value) for v in status.refused],
            refused_limits=[float(v.vehicle_limit) for v in status.refused],
            warning_quantities=[v.quantity for v in status.warnings],
            refused_trajectory_id=int(status.refused_trajectory_id),
        )
        state.link_signed = security.signed
        state.dropped_unsigned = security.unsigned
        state.dropped_bad_signature = security.bad_signature
        state.dropped_replayed = security.replayed
        state.ignored_other_senders = security.other_senders
        state.vehicle_system_id = int(record.telemetry.system_id or 0)
        state.vehicle_address = security.vehicle_address
        state.link_security = security.diagnosis(status.link_up)
        _fill_battery(state, status)
        self._state_pub.publish(state)

    def _log_clock(self, telemetry: Any) -> None:
        """Say where the pose stamps come from, when that changes (TIMESYNC, messages)."""
        fit = telemetry.clock
        source = None if fit is None else fit.source
        if source == self._clock_logged:
            return
        self._clock_logged = source
        if fit is not None:
            self.get_logger().info(
                f"autopilot clock from {fit.source} ({fit.bins} s of evidence, skew "
                f"{fit.skew * 100:+.2f} %): pose and odom stamped when measured")

    def _log_feedforward(self) -> None:
        """Say which acceleration feed-forward is sent, when it changes (drag: by 0.05 1/s)."""
        current = self.tracker.feedforward()
        logged: Feedforward | None = self._feedforward_logged
        if logged is not None and (current.mode, current.derivative_gain) == (
            logged.mode, logged.derivative_gain
        ) and abs(current.drag - logged.drag) < 0.05:
            return
        self._feedforward_logged = current
        estimator = self.tracker.drag_estimator
        self.get_logger().info(
            f"acceleration feed-forward {current.describe()}"
            + (f" (drag from {estimator.samples} samples, weight {estimator.weight:.0f} m^2/s)"
               if current.mode == "compensated" else ""))

    def _log_security(self, security: LinkSecurity, link_up: bool) -> None:
        """A warning when messages start being dropped or ignored, or the link cannot verify."""
        kind = (link_up, security.unsigned > 0, security.bad_signature > 0,
                security.replayed > 0, security.other_senders > 0)
        if kind == self._security_logged:
            return
        self._security_logged = kind
        if any(kind[1:]):
            self.get_logger().warning(f"MAVLink link: {security.diagnosis(link_up)}")

    @staticmethod
    def _limits_message(limits: VehicleLimitValues, header: Header) -> VehicleLimits:
        names = sorted(limits.parameters)
        return VehicleLimits(
            header=Header(stamp=header.stamp, frame_id=""),
            autopilot=limits.autopilot,
            v_max=float(limits.v_max or 0.0),
            a_max=float(limits.a_max or 0.0),
            lean_angle_max=float(limits.lean_angle_max or 0.0),
            j_max=float(limits.j_max or 0.0),
            parameter_names=names,
            parameter_values=[float(limits.parameters[n]) for n in names],
        )

    def destroy_node(self) -> None:
        """Stop the MAVLink thread, then the node."""
        self.tracker.stop()
        super().destroy_node()


def _mission(message: TrajectoryMsg) -> Mission | None:
    """The sorties block of a trajectory message (None without has_mission)."""
    if not message.has_mission:
        return None
    if not (message.turnaround_duration > 0 and 0 <= message.turnaround_start < message.period):
        raise ValueError(f"mission: turnaround [{message.turnaround_start}, +"
                         f"{message.turnaround_duration}) s does not fit the period "
                         f"{message.period} s")
    base, hover = message.base_position, message.hover_position
    return Mission(
        base=np.array([base.x, base.y, base.z], dtype=float),
        hover=np.array([hover.x, hover.y, hover.z], dtype=float),
        turnaround_start=float(message.turnaround_start),
        turnaround_duration=float(message.turnaround_duration),
        sortie_time=float(message.sortie_time),
        endurance_s=float(message.endurance_s),
        reserve=float(message.reserve),
    )


def _fill_battery(state: TrackerState, status: TrackerStatus) -> None:
    """The battery and sortie fields of a TrackerState."""
    battery, estimate = status.battery, status.endurance
    state.battery_known = battery is not None
    state.battery_voltage = battery.voltage if battery else math.nan
    state.battery_current = battery.current if battery else math.nan
    state.battery_remaining = battery.remaining if battery else math.nan
    state.battery_consumed_mah = battery.consumed_mah if battery else math.nan
    state.battery_rate = estimate.rate if estimate else math.nan
    state.battery_flight_time = estimate.flight_time if estimate else math.nan
    state.battery_usable_time = estimate.usable_time if estimate else math.nan
    state.battery_rate_measured = bool(estimate and estimate.measured)
    state.sortie = int(status.sortie)
    state.swaps = int(status.swaps)
    state.early_returns = int(status.early_returns)
    state.schedule_shift = float(status.schedule_shift)
    state.landing_error = float(status.landing_error)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run ftop_ros tracker_node``: init, spin, on_exit, clean shutdown."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = stop_on_signals()
    node = None
    executor = SingleThreadedExecutor()
    status = 0
    try:
        try:
            node = TrackerNode()
        except ValueError as error:
            print(f"{NODE_NAME}: invalid parameter {error}", file=sys.stderr, flush=True)
            status = 2
            return
        executor.add_node(node)
        while rclpy.ok() and not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
        status = _exit_action(node, executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        if status:
            sys.exit(status)


def _exit_action(node: TrackerNode, executor: SingleThreadedExecutor) -> int:
    """Run on_exit until the vehicle confirms it (or it times out); 0 if confirmed."""
    action = node.settings.on_exit
    node.get_logger().info(f"shutting down: on_exit {action}")
    node.tracker.request_exit(action)
    deadline = time.monotonic() + node.settings.flight.exit_timeout + 5.0
    while time.monotonic() < deadline and not node.tracker.exit_status().done:
        executor.spin_once(timeout_sec=0.05)
    result = node.tracker.exit_status()
    executor.spin_once(timeout_sec=0.05)  # publish the last state
    if result.done and result.confirmed:
        node.get_logger().info(result.message)
        return 0
    node.get_logger().error(result.message or f"on_exit {action}: no answer")
    return 1


if __name__ == "__main__":
    main()
