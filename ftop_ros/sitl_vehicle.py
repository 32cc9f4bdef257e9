"""sitl_vehicle: ftop's simulated MAVLink vehicle as a ROS 2 node.

Started with ``ros2 run ftop_ros sitl_vehicle``.

A stand-in for an autopilot SITL, not an autopilot: ftop's quadrotor model answering MAVLink as
ArduCopter 4.8-dev GUIDED (or PX4 v1.16 OFFBOARD) does (:mod:`ftop_core.simulation.sitl_vehicle`).
The MAVLink side runs in its own thread (:class:`ftop_core.simulation.sitl_runner.VehicleRunner`,
real time, monotonic clock); the node only configures it and publishes the ground truth.

Parameters (read-only: fixed for the life of the vehicle; a bad value ends the node at start-up
with one line ``sitl_vehicle: error: ...`` and exit status 2):

- ``flavour``: ``ardupilot`` or ``px4``.
- ``mavlink_urls``: connection strings (``udpout:HOST:PORT[:SRCPORT]``, ``udpin:HOST:PORT``,
  ``tcpin:HOST:PORT``); empty: the real SITL's (ArduCopter ``udpout:127.0.0.1:14550`` and
  ``tcpin:127.0.0.1:5760``; PX4 ``udpout:127.0.0.1:14540:14580``), shifted by ``instance``.
- ``home``: [lat deg, lon deg, alt m AMSL] of the local origin; ``initial_position``: [east,
  north] m from it (on the ground); ``initial_yaw``: ENU rad (default pi/2, north).
- ``system_id``; ``ready_after_s``: seconds to the position estimate (< 0: flavour default);
  ``autopilot_parameters``: ["WP_SPD=8", ...] set at start.
- ``frame_id`` (``map``), ``truth_rate_hz`` (50).
- ``battery_capacity_mah`` (0: a battery that never drains), ``battery_hover_current_a``,
  ``battery_speed_coefficient``, ``battery_swap_after_s``, ``battery_low_mah`` (0: no
  failsafe), ``battery_low_action`` (``land`` or ``none``): the simulated battery
  (:mod:`ftop_core.simulation.battery`); SYS_STATUS and BATTERY_STATUS report it. Each swap and
  each low-battery failsafe is logged (``battery swapped``, ``battery failsafe``).

Publishes ``true_pose`` (geometry_msgs/PoseStamped, ENU in ``frame_id``, body FLU; RELIABLE,
VOLATILE, depth 10): the simulated vehicle's real pose, for tests and plots. SIGINT / SIGTERM:
the links close, exit 0.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from typing import Any

import rclpy
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from ftop_core.cli.sitl_vehicle import build_vehicle, default_endpoints, parse_assignments
from ftop_core.mavlink.endpoints import EndpointError, open_endpoint, parse_endpoint
from ftop_core.simulation.battery import BatteryModel
from ftop_core.simulation.sitl_runner import VehicleRunner
from ftop_core.simulation.sitl_vehicle import DEFAULT_HOME, FLAVOURS
from ftop_core.stop_signals import stop_on_signals

__all__ = ["SitlVehicleNode", "main"]

NODE_NAME = "sitl_vehicle"
EXIT_BAD_INPUT = 2

# name -> (default, description, range)
PARAMETERS: dict[str, tuple[Any, str, Any]] = {
    "flavour": ("ardupilot", "Autopilot to imitate: 'ardupilot' (ArduCopter 4.8-dev) or 'px4' "
                "(PX4 v1.16).", None),
    "mavlink_urls": ([""], "MAVLink endpoints: udpout:HOST:PORT[:SRCPORT], udpin:HOST:PORT, "
                     "tcpin:HOST:PORT. Empty: those of the real SITL.", None),
    "instance": (0, "Shift of the default ports, as SITL's -I N (ArduCopter +10 N, PX4 +N).",
                 [IntegerRange(from_value=0, to_value=50, step=1)]),
    "home": (list(DEFAULT_HOME), "Origin [latitude deg, longitude deg, altitude m AMSL].", None),
    "initial_position": ([0.0, 0.0], "Start on the ground at [east, north] m from home (ENU).",
                         None),
    "initial_yaw": (math.pi / 2, "Start heading, rad counter-clockwise from east (ENU).",
                    [FloatingPointRange(from_value=-2 * math.pi, to_value=2 * math.pi,
                                        step=0.0)]),
    "system_id": (1, "MAVLink system id.", [IntegerRange(from_value=1, to_value=255, step=1)]),
    "ready_after_s": (-1.0, "Seconds until the position estimate exists; < 0: the flavour's "
                      "default (ArduCopter 5, PX4 3).", None),
    "autopilot_parameters": ([""], "Autopilot parameters set at start, NAME=VALUE (names of "
                             "the flavour, e.g. WP_SPD=8).", None),
    "frame_id": ("map", "Frame of true_pose (ENU).", None),
    "battery_capacity_mah": (0.0, "Simulated battery capacity, mAh (0: a battery that never "
                             "drains).", [FloatingPointRange(from_value=0.0, to_value=1e6,
                                                             step=0.0)]),
    "battery_hover_current_a": (15.0, "Current while hovering, A.",
                                [FloatingPointRange(from_value=0.0, to_value=1000.0,
                                                    step=0.0)]),
    "battery_speed_coefficient": (0.01, "Extra current per speed squared, fraction per "
                                  "(m/s)^2.", [FloatingPointRange(from_value=0.0,
                                                                  to_value=10.0, step=0.0)]),
    "battery_swap_after_s": (10.0, "Landed and disarmed this long: a full battery (< 0: "
                             "never).", None),
    "battery_low_mah": (0.0, "Low-battery failsafe below this charge left, mAh (0: none).",
                        [FloatingPointRange(from_value=0.0, to_value=1e6, step=0.0)]),
    "battery_low_action": ("land", "What the low-battery failsafe does: land or none.", None),
    "truth_rate_hz": (50.0, "Rate of true_pose, Hz.",
                      [FloatingPointRange(from_value=1.0, to_value=400.0, step=0.0)]),
}


class StartupError(Exception):
    """A parameter that makes no vehicle (one-line reason)."""


def _battery(value: dict[str, Any]) -> BatteryModel | None:
    """The battery model of the parameters (None without a capacity)."""
    capacity = float(value["battery_capacity_mah"])
    if capacity <= 0:
        return None
    return BatteryModel(
        capacity_mah=capacity, hover_current=float(value["battery_hover_current_a"]),
        speed_coefficient=float(value["battery_speed_coefficient"]),
        swap_after_s=float(value["battery_swap_after_s"]),
        low_mah=float(value["battery_low_mah"]),
        low_action=str(value["battery_low_action"]),
    )


class SitlVehicleNode(Node):
    """Configures one simulated vehicle, runs it in a thread, publishes its true pose."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        for name, (default, description, value_range) in PARAMETERS.items():
            descriptor = ParameterDescriptor(name=name, description=description, read_only=True)
            if isinstance(value_range, list) and value_range and isinstance(
                    value_range[0], FloatingPointRange):
                descriptor.floating_point_range = value_range
            elif value_range:
                descriptor.integer_range = value_range
            try:
                self.declare_parameter(name, default, descriptor)
            except (InvalidParameterTypeException, InvalidParameterValueException) as error:
                raise StartupError(f"{name}: {error}") from error
        value = {name: self.get_parameter(name).value for name in PARAMETERS}
        self.frame_id = str(value["frame_id"])
        if not self.frame_id:
            raise StartupError("frame_id: must not be empty")
        flavour = str(value["flavour"])
        if flavour not in FLAVOURS:
            raise StartupError(f"flavour: must be one of {', '.join(FLAVOURS)}, got {flavour!r}")
        urls = [u for u in value["mavlink_urls"] if u] or default_endpoints(
            flavour, int(value["instance"]))
        position = list(value["initial_position"])
        if len(position) == 3 and position[2] == 0.0:
            position = position[:2]
        if len(position) != 2:
            raise StartupError(f"initial_position: expected [east, north] (m, on the ground), "
                               f"got {position}")
        if len(value["home"]) != 3:
            raise StartupError(f"home: expected [lat, lon, alt], got {list(value['home'])}")
        ready_after = float(value["ready_after_s"])
        try:
            specs = [parse_endpoint(url) for url in urls]
            self.vehicle = build_vehicle(
                flavour, home=tuple(float(v) for v in value["home"]),
                initial_position=(float(position[0]), float(position[1])),
                initial_yaw=float(value["initial_yaw"]), system_id=int(value["system_id"]),
                ready_after=ready_after if ready_after >= 0 else None,
                parameters=parse_assignments([p for p in value["autopilot_parameters"] if p]),
                start_time=time.monotonic(),
                battery=_battery(value),
            )
            endpoints = []
            try:
                for spec in specs:
                    endpoints.append(open_endpoint(spec))
            except EndpointError:
                for endpoint in endpoints:
                    endpoint.close()
                raise
        except (EndpointError, ValueError) as error:
            raise StartupError(str(error)) from error
        self.runner = VehicleRunner(self.vehicle, endpoints)
        self._stop = threading.Event()
        self.failure: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="ftop-sitl-vehicle", daemon=True)
        self._pose_pub = self.create_publisher(PoseStamped, "true_pose", 10)
        self._battery_events = (0, 0)
        self.create_timer(1.0 / float(value["truth_rate_hz"]), self._publish_truth)
        self._thread.start()
        self.get_logger().info(
            f"{flavour} stand-in, system {value['system_id']}, links "
            f"{', '.join(str(s) for s in specs)}")

    def _run(self) -> None:
        try:
            self.runner.run(self._stop)
        except BaseException as error:  # reported by main(), which ends the node
            self.failure = error

    def _publish_truth(self) -> None:
        with self.runner.lock:
            truth = self.vehicle.truth()
            battery = self.vehicle.battery
            events = (battery.swaps, battery.failsafes) if battery is not None else (0, 0)
            remaining = battery.remaining if battery is not None else 1.0
        if events != self._battery_events:
            if events[0] != self._battery_events[0]:
                self.get_logger().info(f"battery swapped (swap {events[0]})")
            if events[1] != self._battery_events[1]:
                self.get_logger().warning(f"battery failsafe (number {events[1]}, "
                                          f"{remaining:.0%} left)")
            self._battery_events = events
        message = PoseStamped()
        message.header.stamp = self.get_clock().now().to_msg()
        message.header.frame_id = self.frame_id
        p = message.pose.position
        p.x, p.y, p.z = (float(v) for v in truth.position)
        q = message.pose.orientation
        q.x, q.y, q.z, q.w = (float(v) for v in truth.quaternion_xyzw)
        self._pose_pub.publish(message)

    @property
    def running(self) -> bool:
        """Whether the MAVLink thread still runs."""
        return self._thread.is_alive()

    def stop(self) -> None:
        """Stop the MAVLink thread and close the links."""
        self._stop.set()
        self._thread.join(timeout=5.0)


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ros2 run ftop_ros sitl_vehicle``: init, spin, clean shutdown."""
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as error:  # rcl's own argument errors (RCLError): one line, status 2
        reason = str(error).split(", at ")[0]
        print(f"{NODE_NAME}: error: {reason}", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)
    stop = stop_on_signals()
    node = None
    executor = SingleThreadedExecutor()
    status = 0
    try:
        node = SitlVehicleNode()
        executor.add_node(node)
        while rclpy.ok() and not stop.is_set() and node.running:
            executor.spin_once(timeout_sec=0.1)
        if node.failure is not None:
            print(f"{NODE_NAME}: error: {node.failure}", file=sys.stderr)
            status = 1
    except StartupError as error:
        print(f"{NODE_NAME}: error: {error}", file=sys.stderr)
        status = EXIT_BAD_INPUT
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.stop()
            executor.shutdown()
            node.destroy_node()
        rclpy.try_shutdown()
    if status:
        sys.exit(status)


if __name__ == "__main__":
    main()
