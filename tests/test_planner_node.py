"""planner_node end to end: the installed entry point in a subprocess, driven from this process.

Real rclpy and Fast DDS on both sides (no mocks): POIs in, trajectories out, parameters,
the replan service, continuity of replanned trajectories, bad inputs, responsiveness while
planning 80 POIs, and a clean exit on SIGINT.
"""

from __future__ import annotations

import math
import shutil
import signal
import sys
from pathlib import Path

import numpy as np
import pytest
from ros_helpers import PythonChild, child_env, wait_for

from ftop_core.evaluation.scenario import paper_scenario
from ftop_core.planning.observability import region_intervals, worst_phase_bound
from ftop_core.planning.problem import save_problem

DISCOVERY_TIMEOUT = 20.0  # s; discovery of a late joiner takes up to ~3 s (more on 2 slow cores)
PLAN_TIMEOUT = 60.0  # s; planning 80 POIs takes 1-3 s, slower on a loaded machine
TOLERANCE = 1e-6  # relative, on the limits (hull constraints are met to ~1e-9)
REPOSITORY = Path(__file__).resolve().parents[1]
PAPER_80 = REPOSITORY / "config" / "scenarios" / "paper_80.yaml"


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


class Client:
    """The other end: subscribes to every output, publishes POIs, calls the service/params."""

    def __init__(self, context, namespace: str | None = None):
        import rclpy
        from ftop_msgs.msg import PlannerStatus, PoiArray
        from ftop_msgs.msg import Trajectory as TrajectoryMsg
        from nav_msgs.msg import Path as PathMsg
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter_client import AsyncParameterClient
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from std_srvs.srv import Trigger
        from visualization_msgs.msg import MarkerArray

        latched = QoSProfile(
            depth=50,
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
        self.replan = self.node.create_client(Trigger, "replan")
        self.parameters = AsyncParameterClient(self.node, "planner_node")
        self.PlannerStatus = PlannerStatus

    def spin(self, seconds: float = 0.05) -> None:
        self.executor.spin_once(timeout_sec=seconds)

    def wait(self, condition, timeout: float, what: str):
        try:
            return wait_for(condition, timeout, step=self.spin, what=what)
        except TimeoutError as error:
            recent = [(s.state, s.request_id, s.message) for s in self.statuses[-5:]]
            raise TimeoutError(f"{error}; last statuses: {recent}") from None

    def result(self, future, timeout: float, what: str):
        self.executor.spin_until_future_complete(future, timeout_sec=timeout)
        assert future.done(), f"no answer to {what} within {timeout} s"
        return future.result()

    def trajectory_after(self, trajectory_id: int, timeout: float = PLAN_TIMEOUT):
        return self.wait(
            lambda: next((t for t in self.trajectories if t.trajectory_id > trajectory_id), None),
            timeout, f"a trajectory newer than {trajectory_id}",
        )

    def status(self, predicate, timeout: float, what: str):
        return self.wait(lambda: next((s for s in self.statuses if predicate(s)), None),
                         timeout, what)

    def publish_pois(self, message) -> None:
        self.wait(lambda: self.pois.get_subscription_count() > 0, DISCOVERY_TIMEOUT,
                  "the planner's pois subscription")
        self.pois.publish(message)

    def set(self, **values):
        from rclpy.parameter import Parameter

        future = self.parameters.set_parameters(
            [Parameter(name, value=value) for name, value in values.items()]
        )
        return self.result(future, 10.0, f"set_parameters {values}").results

    def get(self, *names):
        future = self.parameters.get_parameters(list(names))
        return self.result(future, 10.0, f"get_parameters {names}").values

    def call_replan(self, timeout: float = 10.0):
        from std_srvs.srv import Trigger

        assert self.replan.wait_for_service(timeout_sec=DISCOVERY_TIMEOUT)
        return self.result(self.replan.call_async(Trigger.Request()), timeout, "replan")

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture(scope="module")
def module_context():
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    yield context
    context.try_shutdown()


@pytest.fixture(scope="module")
def small_problem(tmp_path_factory):
    problem = paper_scenario(6, seed=1)
    path = tmp_path_factory.mktemp("planner") / "six.yaml"
    save_problem(problem, path)
    return problem, path


@pytest.fixture(scope="module")
def planner(small_problem):
    """planner_node with a 6-POI problem file, a 1 s planning budget."""
    _, path = small_problem
    child = start_planner(f"problem_file:={path}", "planning_budget_s:=1.0")
    yield child
    child.stop()


@pytest.fixture(scope="module")
def client(module_context, planner):
    client = Client(module_context)
    yield client
    client.close()


def loop_state(message):
    from ftop_ros.conversions import trajectory_from_msg

    return trajectory_from_msg(message)


def check_optimiser_guarantees(message, problem, v_max, a_max):
    """Feasible limits, whole number of samples, closed loop, and the published bound."""
    trajectory = loop_state(message)
    loop = trajectory.loop
    samples = loop.sample(np.linspace(0.0, loop.period, 20001))
    assert np.linalg.norm(samples.velocity, axis=1).max() <= v_max * (1 + TOLERANCE)
    assert np.linalg.norm(samples.acceleration, axis=1).max() <= a_max * (1 + TOLERANCE)
    loop_samples = message.period * message.sampling_rate
    assert loop_samples == pytest.approx(round(loop_samples), abs=1e-6)
    ends = loop.sample([0.0, loop.period * (1 - 1e-12)])
    np.testing.assert_allclose(ends.position[0], ends.position[1], atol=1e-6)
    np.testing.assert_allclose(ends.velocity[0], ends.velocity[1], atol=1e-5)
    assert sorted(message.visit_order) == sorted(problem.ids) == sorted(message.poi_ids)
    # The bound recomputed from the received trajectory alone (every sampling phase).
    order = [problem.ids.index(poi_id) for poi_id in message.poi_ids]
    intervals = region_intervals(loop, problem.centres_xy[order], problem.radii[order])
    peaks, observed = worst_phase_bound(
        intervals, problem.process_noise[order], problem.measurement_noise[order],
        message.sampling_rate, round(loop_samples),
    )
    np.testing.assert_allclose(peaks, np.array(message.peak_variance), rtol=1e-6)
    assert list(observed) == list(message.observations)
    assert all(d >= 1 for d in message.observations)
    assert message.max_variance == pytest.approx(max(message.peak_variance))


def check_continuity(old_message, new_message):
    """At the switch time the new trajectory continues the old one (p, v, a)."""
    from ftop_ros.conversions import time_to_ns

    old, new = loop_state(old_message), loop_state(new_message)
    switch = (time_to_ns(new_message.start_stamp) - time_to_ns(old_message.start_stamp)) / 1e9
    # 0 when the old one had not started yet: both then leave the same state at the same time.
    assert switch >= 0
    before, after = old.sample(switch), new.sample(0.0)
    for name in ("position", "velocity", "acceleration"):
        np.testing.assert_allclose(getattr(after, name), getattr(before, name), atol=1e-6,
                                   err_msg=name)
    # ... and where the transition joins the loop (loop time 0).
    duration = new.transition_duration
    assert duration > 0 and len(new_message.transition) == 1
    join_before, join_after = new.sample(duration * (1 - 1e-12)), new.sample(duration)
    np.testing.assert_allclose(join_after.position, join_before.position, atol=1e-6)
    np.testing.assert_allclose(join_after.velocity, join_before.velocity, atol=1e-5)
    # The switch lies in the future of the publication (the planning budget ahead).
    assert time_to_ns(new_message.start_stamp) > time_to_ns(new_message.header.stamp)


def poi_array(problem):
    from ftop_ros.conversions import poi_array_from_problem

    return poi_array_from_problem(problem, frame_id="map")


# ------------------------------------------------------------------------------------ tests


def test_start_up_plan_reaches_a_late_subscriber(client, small_problem):
    problem, _ = small_problem
    first = client.trajectory_after(0)
    assert first.trajectory_id == 1
    assert first.header.frame_id == "map"
    assert first.transition_duration == 0.0 and not first.transition
    check_optimiser_guarantees(first, problem, 16.0, 17.3)
    status = client.status(lambda s: s.state == s.STATE_OK, PLAN_TIMEOUT, "an ok status")
    assert status.trajectory_id == 1 and status.loop_time == first.period
    assert status.worst_bound == pytest.approx(first.max_variance)
    assert status.planning_time > 0
    client.wait(lambda: client.paths and client.markers, DISCOVERY_TIMEOUT, "path and markers")
    assert len(client.paths[-1].poses) >= first.period / 0.5
    discs = [m for m in client.markers[-1].markers if m.ns == "poi_regions"]
    assert len(discs) == len(problem.pois)


def test_new_pois_and_new_noise_replan_continuously(client):
    latest = max(t.trajectory_id for t in client.trajectories)
    previous = next(t for t in client.trajectories if t.trajectory_id == latest)
    other = paper_scenario(5, seed=7)
    client.publish_pois(poi_array(other))
    moved = client.trajectory_after(latest)
    assert sorted(moved.poi_ids) == sorted(other.ids)
    check_optimiser_guarantees(moved, other, 16.0, 17.3)
    check_continuity(previous, moved)

    # Same POIs, new noise values: a replan with other observations/bounds.
    noisier = paper_scenario(5, seed=7, measurement_noise=4.0)
    client.publish_pois(poi_array(noisier))
    renoised = client.trajectory_after(moved.trajectory_id)
    check_optimiser_guarantees(renoised, noisier, 16.0, 17.3)
    assert renoised.max_variance < moved.max_variance
    check_continuity(moved, renoised)


def test_parameter_change_replans_within_the_new_limits(client):
    latest = max(t.trajectory_id for t in client.trajectories)
    previous = next(t for t in client.trajectories if t.trajectory_id == latest)
    results = client.set(v_max=10.0)
    assert results[0].successful, results[0].reason
    slower = client.trajectory_after(latest)
    assert slower.v_max == 10.0
    problem = paper_scenario(5, seed=7, measurement_noise=4.0)
    check_optimiser_guarantees(slower, problem, 10.0, 17.3)
    check_continuity(previous, slower)
    # The transition starts at up to 16 m/s: it may use the old limit, never more.
    transition = loop_state(slower)
    taus = np.linspace(0.0, transition.transition_duration, 2000)
    assert np.linalg.norm(transition.sample(taus).velocity, axis=1).max() <= 16.0 * (1 + TOLERANCE)


def test_replan_service_answers_and_publishes(client):
    latest = max(t.trajectory_id for t in client.trajectories)
    response = client.call_replan()
    assert response.success, response.message
    assert "request" in response.message
    fresh = client.trajectory_after(latest)
    previous = next(t for t in client.trajectories if t.trajectory_id == latest)
    check_continuity(previous, fresh)


@pytest.mark.parametrize(
    ("values", "reason"),
    [
        ({"v_max": "fast"}, "type"),
        ({"v_max": -1.0}, "range"),
        ({"a_max": math.nan}, ""),
        ({"j_max": True}, "type"),
        ({"observations_method": "magic"}, "observations"),
        ({"problem_file": "/nonexistent/problem.yaml"}, "cannot read"),
        ({"frame_id": "odom"}, "read-only"),
        ({"tour_seed": 1.5}, "type"),
    ],
)
def test_invalid_parameters_are_rejected_with_a_reason(client, planner, values, reason):
    latest = max(t.trajectory_id for t in client.trajectories)
    result = client.set(**values)[0]
    assert not result.successful
    assert reason.lower() in result.reason.lower(), result.reason
    assert planner.alive(), planner.describe()
    assert client.get("v_max")[0].double_value == 10.0
    assert max(t.trajectory_id for t in client.trajectories) == latest


def _bad(kind):
    from ftop_msgs.msg import PoiArray, PointOfInterest
    from geometry_msgs.msg import Point

    good = poi_array(paper_scenario(4, seed=9))
    if kind == "empty":
        return PoiArray(header=good.header), "at least 2 POIs"
    pois = list(good.pois)
    if kind == "nan":
        pois[1].process_noise = math.nan
        return PoiArray(header=good.header, pois=pois), "finite"
    if kind == "duplicate":
        pois[2].id = pois[0].id
        return PoiArray(header=good.header, pois=pois), "duplicate id"
    if kind == "far":
        pois.append(PointOfInterest(id="far", position=Point(x=5.0e4, y=0.0, z=20.0),
                                    radius=10.0, process_noise=0.5, measurement_noise=40.0))
        return PoiArray(header=good.header, pois=pois), "outside the planning area"
    if kind == "frame":
        good.header.frame_id = "odom"
        return good, "frame_id"
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["empty", "nan", "duplicate", "far", "frame"])
def test_bad_pois_fail_and_keep_the_previous_trajectory(client, planner, kind):
    latest = max(t.trajectory_id for t in client.trajectories)
    message, reason = _bad(kind)
    seen = len(client.statuses)
    client.publish_pois(message)
    failed = client.wait(
        lambda: next((s for s in client.statuses[seen:] if s.state == s.STATE_FAILED), None),
        DISCOVERY_TIMEOUT, f"a failed status for {kind} POIs",
    )
    assert reason in failed.message, failed.message
    assert failed.trajectory_id == latest  # the previous trajectory stays published
    assert planner.alive(), planner.describe()
    assert client.call_replan().success  # still answering, and replans the last good POIs
    client.trajectory_after(latest)


def test_infeasible_limits_fail_and_keep_the_previous_trajectory(client, planner):
    latest = max(t.trajectory_id for t in client.trajectories)
    seen = len(client.statuses)
    assert client.set(a_max=0.01)[0].successful
    failed = client.wait(
        lambda: next((s for s in client.statuses[seen:] if s.state == s.STATE_FAILED), None),
        PLAN_TIMEOUT, "a failed status for infeasible limits",
    )
    # 0.01 m/s^2 is below the accepted range of the problem (ftop_core's RANGES)
    assert "infeasible" in failed.message or "accepted range" in failed.message, failed.message
    assert failed.trajectory_id == latest
    assert planner.alive(), planner.describe()
    assert client.set(a_max=17.3)[0].successful
    recovered = client.trajectory_after(latest)
    assert recovered.a_max == 17.3


def test_node_answers_while_planning_80_pois_and_newest_request_wins(module_context):
    # A namespace of its own, so that the small planner of the other tests does not interfere.
    # With the shipped parameter file, as installed (what the launch file passes).
    from ament_index_python.packages import get_package_share_directory

    shipped = Path(get_package_share_directory("ftop_ros")) / "config" / "planner.yaml"
    child = start_planner(f"problem_file:={PAPER_80}", namespace="/big", params_file=shipped)
    client = None
    try:
        client = Client(module_context, namespace="/big")
        client.trajectory_after(0)  # the start-up plan of 80 POIs
        first = client.call_replan()
        second = client.call_replan()  # arrives while the first is planned: supersedes it
        assert first.success and second.success
        superseded = int(first.message.split("request ")[1].rstrip(")"))
        newest = int(second.message.split("request ")[1].rstrip(")"))
        assert newest == superseded + 1
        # While planning: parameters and the service answer.
        assert client.get("v_max")[0].double_value == 16.0
        planning = [s for s in client.statuses if s.request_id == newest]
        assert not any(s.state == s.STATE_OK for s in planning), "planned faster than asked"
        ok = client.status(lambda s: s.state == s.STATE_OK and s.request_id == newest,
                           PLAN_TIMEOUT, "the newest request's ok status")
        assert not any(
            s.request_id == superseded and s.state == s.STATE_OK for s in client.statuses
        )
        newest_trajectory = next(t for t in client.trajectories
                                 if t.trajectory_id == ok.trajectory_id)
        check_continuity(next(t for t in client.trajectories if t.trajectory_id == 1),
                         newest_trajectory)
        # SIGINT ends the node cleanly.
        child.process.send_signal(signal.SIGINT)
        assert child.wait(timeout=15.0) == 0, child.describe()
    finally:
        if client is not None:
            client.close()
        child.stop()
