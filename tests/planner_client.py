"""Client side of the planner_node tests: start the installed node, talk to it over DDS."""

from __future__ import annotations

import itertools
import shutil
import sys
import time
from pathlib import Path

from ros_helpers import (
    PythonChild,
    child_env,
    rclpy_context,  # noqa: F401 - the planner tests take it from here
    wait_for,
)

DISCOVERY_TIMEOUT = 20.0  # s; discovery of a late joiner takes up to ~3 s (more on 2 slow cores)
PLAN_TIMEOUT = 90.0  # s; planning 80 POIs takes 1-3 s, much slower on a loaded machine
TOLERANCE = 1e-6  # relative, on the limits (hull constraints are met to ~1e-9)
REPOSITORY = Path(__file__).resolve().parents[1]
PAPER_80 = REPOSITORY / "config" / "scenarios" / "paper_80.yaml"
_NAMESPACES = itertools.count(1)


def planner_executable() -> str:
    """The installed console script (what `ros2 run ftop_ros planner_node` starts)."""
    path = shutil.which("planner_node", path=str(Path(sys.executable).parent))
    assert path, "planner_node is not installed next to this interpreter (run `make install`)"
    return path


def start_planner(
    *parameters: str, namespace: str | None = None, params_file: Path | None = None
) -> PythonChild:
    command = [planner_executable(), "--ros-args"]
    if namespace:
        command += ["-r", f"__ns:={namespace}"]
    if params_file:
        command += ["--params-file", str(params_file)]
    for parameter in parameters:
        command += ["-p", parameter]
    return PythonChild.from_command(command, env=child_env()).start()


def stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


class Client:
    """The other end: subscribes to every output, publishes inputs, calls the service/params."""

    def __init__(self, context, namespace: str | None = None, sim_time_start: float | None = None):
        import rclpy
        from ftop_msgs.msg import PlannerStatus, PoiArray, TrackerState, VehicleLimits
        from ftop_msgs.msg import Trajectory as TrajectoryMsg
        from nav_msgs.msg import Path as PathMsg
        from rcl_interfaces.srv import (
            DescribeParameters,
            GetParameters,
            ListParameters,
            SetParameters,
        )
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from std_srvs.srv import Trigger
        from visualization_msgs.msg import MarkerArray

        latched = QoSProfile(
            depth=200,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        self.node = rclpy.create_node("planner_test_client", context=context,
                                      namespace=namespace)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.trajectories: list = []
        self.statuses: list = []
        self.paths: list = []
        self.markers: list = []
        self.node.create_subscription(TrajectoryMsg, "trajectory", self.trajectories.append,
                                      latched)
        self.node.create_subscription(PlannerStatus, "status", self.statuses.append, latched)
        self.node.create_subscription(PathMsg, "path", self.paths.append, latched)
        self.node.create_subscription(MarkerArray, "markers", self.markers.append, latched)
        self.pois = self.node.create_publisher(PoiArray, "pois", 10)
        self.limits = self.node.create_publisher(VehicleLimits, "vehicle_limits", QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        # a tracker's state, latched as tracker_node publishes it
        self.tracker_state = self.node.create_publisher(TrackerState, "state", QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.replan = self.node.create_client(Trigger, "replan")
        # One client per parameter service (two clients of one service in one node can lose
        # responses with rmw_fastrtps: each may take the other's).
        self.raw_set = self.node.create_client(SetParameters, "planner_node/set_parameters")
        self.raw_get = self.node.create_client(GetParameters, "planner_node/get_parameters")
        self.describe = self.node.create_client(DescribeParameters,
                                                "planner_node/describe_parameters")
        self.listing = self.node.create_client(ListParameters, "planner_node/list_parameters")
        self.PlannerStatus = PlannerStatus
        self._clock_pub = None
        self._sim_start = sim_time_start
        self._wall_start = time.monotonic()
        if sim_time_start is not None:
            self._clock_pub = self.node.create_publisher(Clock, "/clock", 10)
            self._Clock = Clock

    def sim_now_ns(self) -> int:
        assert self._sim_start is not None
        return int((self._sim_start + time.monotonic() - self._wall_start) * 1e9)

    def spin(self, seconds: float = 0.05) -> None:
        if self._clock_pub is not None:  # a simulator's clock, advancing with wall time
            from builtin_interfaces.msg import Time

            now = self.sim_now_ns()
            self._clock_pub.publish(self._Clock(clock=Time(sec=now // 10**9,
                                                           nanosec=now % 10**9)))
        self.executor.spin_once(timeout_sec=seconds)

    def wait(self, condition, timeout: float, what: str):
        try:
            return wait_for(condition, timeout, step=self.spin, what=what)
        except TimeoutError as error:
            recent = [(s.state, s.request_id, s.stage, s.message[:200])
                      for s in self.statuses[-6:]]
            raise TimeoutError(f"{error}; last statuses: {recent}") from None

    def result(self, future, timeout: float, what: str):
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            self.spin()
        assert future.done(), f"no answer to {what} within {timeout} s"
        return future.result()

    def latest_trajectory(self, timeout: float = PLAN_TIMEOUT):
        """The newest trajectory received (waits for a first one)."""
        self.wait(lambda: self.trajectories, timeout, "a first trajectory")
        return max(self.trajectories, key=lambda t: t.trajectory_id)

    def trajectory_after(self, trajectory_id: int, timeout: float = PLAN_TIMEOUT):
        return self.wait(
            lambda: next((t for t in self.trajectories if t.trajectory_id > trajectory_id), None),
            timeout, f"a trajectory newer than {trajectory_id}",
        )

    def status(self, predicate, timeout: float, what: str, since: int = 0):
        return self.wait(lambda: next((s for s in self.statuses[since:] if predicate(s)), None),
                         timeout, what)

    def ok_for(self, request_id: int, timeout: float = PLAN_TIMEOUT):
        """The ok status covering request_id (planned from it or a newer input)."""
        return self.status(lambda s: s.state == s.STATE_OK and s.request_id >= request_id,
                           timeout, f"an ok status for request {request_id}")

    def publish_pois(self, message) -> None:
        self.wait(lambda: self.pois.get_subscription_count() > 0, DISCOVERY_TIMEOUT,
                  "the planner's pois subscription")
        self.pois.publish(message)

    def set(self, **values):
        from rclpy.parameter import Parameter

        return self.set_raw([Parameter(name, value=value).to_parameter_msg()
                             for name, value in values.items()])

    def set_raw(self, parameters):
        """set_parameters with rcl_interfaces/Parameter messages as given (any type field)."""
        from rcl_interfaces.srv import SetParameters

        assert self.raw_set.wait_for_service(timeout_sec=DISCOVERY_TIMEOUT)
        future = self.raw_set.call_async(SetParameters.Request(parameters=parameters))
        return self.result(future, 15.0, "raw set_parameters").results

    def get(self, *names):
        from rcl_interfaces.srv import GetParameters

        assert self.raw_get.wait_for_service(timeout_sec=DISCOVERY_TIMEOUT)
        future = self.raw_get.call_async(GetParameters.Request(names=list(names)))
        return self.result(future, 15.0, f"get_parameters {names}").values

    def call_replan(self, timeout: float = 15.0):
        from std_srvs.srv import Trigger

        assert self.replan.wait_for_service(timeout_sec=DISCOVERY_TIMEOUT)
        return self.result(self.replan.call_async(Trigger.Request()), timeout, "replan")

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def request_number(response) -> int:
    return int(response.message.split("request ")[1].rstrip(")"))


def poi_array(problem, stamp_ns: int = 0):
    """PoiArray of a problem's POIs in "map"."""
    from ftop_ros.conversions import poi_array_from_problem

    return poi_array_from_problem(problem, frame_id="map", stamp_ns=stamp_ns)
