"""estimator_node and synthetic_field end to end: the installed entry points in subprocesses.

Real rclpy and Fast DDS on every side (no mocks). The test process is the rest of the world: it
publishes /clock (the nodes run on simulated time, faster than real time), the vehicle's poses,
POI sets, measurements and the planner's trajectory, and checks what comes out against
computations of its own: a scalar Kalman filter written here (not the project's), its own
interpolation of the poses it sent, the closed-form hover fixed point, and the planner's exact
periodic steady state.

Simulated time goes in lockstep: the test advances /clock by one chunk, publishes the poses of
that chunk, and waits until the nodes have answered for it, so that a loaded machine slows the
test down but never changes what the nodes see.
"""

from __future__ import annotations

import math
import re
import shutil
import signal
import sys
from pathlib import Path

import numpy as np
import pytest
from ros_helpers import PythonChild, child_env, rclpy_context, wait_for

from ftop_core.evaluation.consistency import nees_check, nis_check
from ftop_core.evaluation.scenario import paper_scenario
from ftop_core.planning.observability import observed_pattern, region_intervals
from ftop_core.planning.plan import PlanOptions, plan
from ftop_core.planning.problem import Poi, Problem, Vehicle, save_problem
from ftop_core.planning.uncertainty import periodic_pattern_peak

S = 1_000_000_000
DISCOVERY_TIMEOUT = 20.0  # s; discovery of a late joiner takes up to ~3 s (more when loaded)
ROUND_TIMEOUT = 20.0  # s of wall time for the nodes to answer one chunk of simulated time
T0 = 1000 * S  # simulated time at the start of every run, ns


def executable(name: str) -> str:
    path = shutil.which(name, path=str(Path(sys.executable).parent))
    assert path, f"{name} is not installed next to this interpreter (run `make install`)"
    return path


def start_node(name: str, *parameters: str, params_file: Path | None = None,
               namespace: str = "") -> PythonChild:
    command = [executable(name), "--ros-args"]
    if namespace:
        command += ["-r", f"__ns:={namespace}"]
    if params_file is not None:  # before every -p: rcl lets -p win only if they all follow it
        command += ["--params-file", str(params_file)]
    command += ["-p", "use_sim_time:=true"]
    for parameter in parameters:
        command += ["-p", parameter]
    return PythonChild.from_command(command, env=child_env()).start()


def three_pois() -> Problem:
    pois = (
        Poi("a", (0.0, 0.0, 20.0), 10.0, 0.5, 40.0),
        Poi("b", (60.0, 0.0, 20.0), 8.0, 0.2, 10.0),
        Poi("c", (0.0, 60.0, 20.0), 12.0, 0.9, 25.0),
    )
    return Problem(pois, Vehicle(16.0, 17.3, 20.0), 1.0)


class World:
    """The test's side: /clock, poses, POIs, measurements, trajectory out; everything in."""

    def __init__(self, context):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from ftop_msgs.msg import PoiArray, PoiEstimateArray, PoiMeasurement, PoiValues
        from ftop_msgs.msg import Trajectory as TrajectoryMsg
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Float64

        self.node = rclpy.create_node("estimator_test_world", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        deep = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.clock_pub = self.node.create_publisher(Clock, "/clock", 10)
        self.pose_pub = self.node.create_publisher(PoseStamped, "pose", 1000)
        self.odom_pub = self.node.create_publisher(Odometry, "odom", 1000)
        self.pois_pub = self.node.create_publisher(PoiArray, "pois", 10)
        self.measurement_pub = self.node.create_publisher(PoiMeasurement, "measurements", 100)
        self.trajectory_pub = self.node.create_publisher(TrajectoryMsg, "trajectory", latched)
        self.estimates: list = []
        self.max_variance: list = []
        self.diagnostics: list = []
        self.truth: list = []
        self.measurements: list = []
        self.node.create_subscription(PoiEstimateArray, "estimates", self.estimates.append, deep)
        self.node.create_subscription(Float64, "max_variance", self.max_variance.append, deep)
        self.diagnostics_sub = self.node.create_subscription(
            DiagnosticArray, "/diagnostics", self.diagnostics.append, deep)
        self.node.create_subscription(PoiValues, "field_truth", self.truth.append, deep)
        self.node.create_subscription(PoiMeasurement, "measurements", self.measurements.append,
                                      deep)
        self.Clock, self.PoseStamped, self.Odometry = Clock, PoseStamped, Odometry
        self.now = 0
        self.sent_poses: list[tuple[int, np.ndarray]] = []

    def spin(self, seconds: float = 0.02) -> None:
        self.executor.spin_once(timeout_sec=seconds)

    def wait(self, condition, what: str, timeout: float = ROUND_TIMEOUT):
        return wait_for(condition, timeout, step=self.spin, what=what)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()

    # ------------------------------------------------------------------------------- sending

    def clock(self, time_ns: int) -> None:
        from builtin_interfaces.msg import Time

        self.now = int(time_ns)
        self.clock_pub.publish(self.Clock(clock=Time(sec=self.now // S, nanosec=self.now % S)))

    def pose(self, time_ns: int, position, frame: str = "map", record: bool = True) -> None:
        from builtin_interfaces.msg import Time

        message = self.PoseStamped()
        message.header.stamp = Time(sec=int(time_ns) // S, nanosec=int(time_ns) % S)
        message.header.frame_id = frame
        x, y, z = (float(c) for c in position)
        message.pose.position.x, message.pose.position.y, message.pose.position.z = x, y, z
        message.pose.orientation.w = 1.0
        self.pose_pub.publish(message)
        if record:
            self.sent_poses.append((int(time_ns), np.array([x, y, z])))

    def diagnostics_from(self, node_name: str, since: int = 0) -> list:
        return [(array.header, status) for array in self.diagnostics[since:]
                for status in array.status if status.name.startswith(f"/{node_name}:")]

    def handshake(self, *node_names: str, subscribers: int = 1,
                  measurements_from: PythonChild | None = None) -> None:
        """Discovery, then /clock = T0 until every node has published diagnostics at T0.

        ``measurements_from``: the synthetic_field child whose measurements an estimator takes;
        also until the field itself logs two matched `measurements` subscriptions (the
        estimator's and this test's). The topic is VOLATILE: a measurement published before
        the field's writer matched the estimator's reader is lost, and this test's own view of
        the graph does not tell when the two nodes have matched each other.
        """
        self.wait(lambda: self.pose_pub.get_subscription_count() >= subscribers,
                  "the nodes' pose subscriptions", DISCOVERY_TIMEOUT)
        if measurements_from is not None:
            self.wait(lambda: matched_measurement_subscriptions(measurements_from) >= 2,
                      "the field's two matched measurements subscriptions", DISCOVERY_TIMEOUT)
        self.wait(lambda: self.clock_pub.get_subscription_count() >= len(node_names),
                  "the nodes' /clock subscriptions", DISCOVERY_TIMEOUT)
        # a node publishes diagnostics at T0 once (its sim-time timer fires at the first /clock)
        self.wait(lambda: self.diagnostics_sub.get_publisher_count() >= len(node_names),
                  "the nodes' /diagnostics publishers", DISCOVERY_TIMEOUT)

        def stamped_t0():
            self.clock(T0)
            seen = {status.name.split(":")[0].strip("/") for header, status in
                    ((a.header, s) for a in self.diagnostics for s in a.status)
                    if header.stamp.sec * S + header.stamp.nanosec == T0}
            return all(name in seen for name in node_names)

        wait_for(stamped_t0, DISCOVERY_TIMEOUT, step=lambda: self.spin(0.1),
                 what=f"diagnostics of {node_names} at the first /clock")

    def fly(self, start_ns: int, end_ns: int, position_at, *, pose_period_ns: int,
            chunk_ns: int, answered) -> None:
        """Poses from start to end (ns), in lockstep chunks of simulated time.

        ``position_at(t_ns)`` gives the position; ``answered(chunk_end_ns)`` says when the nodes
        have answered for the chunk (the next chunk waits for it).
        """
        t = start_ns
        chunk_end = start_ns
        while chunk_end < end_ns:
            chunk_end = min(chunk_end + chunk_ns, end_ns)
            self.clock(chunk_end)
            while t <= chunk_end:
                self.pose(t, position_at(t))
                t += pose_period_ns
            self.wait(lambda end=chunk_end: answered(end),
                      f"the nodes' answer for the chunk ending at {chunk_end / S:.1f} s")

    def estimated_until(self, rate: float, lag_ns: int = 0):
        """answered() for fly(): the estimate of the last instant <= chunk end - lag arrived."""
        period_ns = S / rate

        def answered(end_ns: int) -> bool:
            if end_ns - lag_ns < T0:
                return True  # no instant due yet
            return bool(self.estimates) and (
                _stamp(self.estimates[-1].header.stamp) > end_ns - lag_ns - period_ns)
        return answered


def logged(child: PythonChild, text: str) -> int:
    """How many output lines of the child so far contain ``text``."""
    child.describe()  # reads what the child has printed
    return sum(text in line for line in child.output)


def matched_measurement_subscriptions(field: PythonChild) -> int:
    """The last count synthetic_field logged of its matched `measurements` subscriptions."""
    field.describe()
    counts = [int(match.group(1)) for line in field.output
              if (match := re.search(r"measurements: (\d+) subscription\(s\) matched", line))]
    return counts[-1] if counts else 0


def _stamp(stamp) -> int:
    return stamp.sec * S + stamp.nanosec


@pytest.fixture(scope="module")
def module_context():
    yield from rclpy_context()


@pytest.fixture
def world(module_context):
    world = World(module_context)
    yield world
    world.close()


# ------------------------------------------------------------------- the test's own filter


def interpolate(poses, time_ns):
    """Linear interpolation of the poses the test sent (independent of ftop_core)."""
    stamps = np.array([t for t, _ in poses], dtype=float)
    positions = np.array([p for _, p in poses])
    return np.array([np.interp(float(time_ns), stamps, positions[:, axis]) for axis in range(3)])


def reference_filter(estimates, pois_at, poses, initial_factor=100.0, measurements=None):
    """Independent scalar filter over the instants the node published.

    ``pois_at(index)`` -> {id: Poi} in force at an instant (the test's POI sets); measurements:
    {(index, id): value}. Returns {(index, id): (prior, posterior, mean)}.
    """
    state: dict[str, tuple[float, float]] = {}  # id -> (variance, mean)
    expected = {}
    previous_index = None
    for message in estimates:
        k = message.sample_index
        rate = message.sampling_rate
        pois = pois_at(k)
        t = _stamp(message.header.stamp)
        position = interpolate(poses, t)
        gap = 1 if previous_index is None else k - previous_index
        previous_index = k
        for poi_id, poi in pois.items():
            variance, mean = state.get(poi_id, (initial_factor * poi.process_noise, 0.0))
            prior = variance + gap * poi.process_noise / rate
            inside = math.hypot(position[0] - poi.position[0],
                                position[1] - poi.position[1]) <= poi.radius
            posterior = prior
            if inside:
                posterior = 1.0 / (1.0 / prior + 1.0 / poi.measurement_noise)
                z = (measurements or {}).get((k, poi_id))
                if z is not None:
                    mean = mean + prior / (prior + poi.measurement_noise) * (z - mean)
            state[poi_id] = (posterior, mean)
            expected[(k, poi_id)] = (prior, posterior, mean, inside)
        for gone in set(state) - set(pois):
            del state[gone]
    return expected


def check_against_reference(estimates, expected):
    for message in estimates:
        for estimate in message.estimates:
            prior, posterior, mean, _ = expected[(message.sample_index, estimate.id)]
            assert estimate.prior_variance == pytest.approx(prior, rel=1e-9), (
                message.sample_index, estimate.id)
            assert estimate.variance == pytest.approx(posterior, rel=1e-9)
            assert estimate.mean == pytest.approx(mean, rel=1e-9, abs=1e-9)
        assert message.max_variance == pytest.approx(
            max(e.prior_variance for e in message.estimates), rel=1e-12)


# ------------------------------------------------------------------------------------ tests


def test_messages_have_the_documented_fields():
    from ftop_msgs.msg import PoiEstimate, PoiEstimateArray, PoiMeasurement, PoiValues

    assert PoiMeasurement.get_fields_and_field_types() == {
        "header": "std_msgs/Header", "poi_id": "string", "value": "double"}
    assert PoiEstimate.get_fields_and_field_types() == {
        "id": "string", "mean": "double", "variance": "double", "prior_variance": "double",
        "planned_peak_variance": "double", "last_observed": "builtin_interfaces/Time",
        "observations_current_loop": "uint32"}
    fields = PoiEstimateArray.get_fields_and_field_types()
    assert fields["estimates"] == "sequence<ftop_msgs/PoiEstimate>"
    assert {"header", "sample_index", "sampling_rate", "position", "position_valid",
            "max_variance", "trajectory_id", "loop_start", "samples_covered"} <= set(fields)
    assert PoiValues.get_fields_and_field_types() == {
        "header": "std_msgs/Header", "poi_ids": "sequence<string>", "values": "sequence<double>"}


def test_variances_match_an_independent_filter_hover_converges_and_set_changes_keep_state(
        world, tmp_path):
    problem = three_pois()
    path = tmp_path / "three.yaml"
    save_problem(problem, path)
    rate = 2.0  # the parameter wins over the file's 1 Hz
    child = start_node("estimator_node", f"problem_file:={path}", f"sampling_rate_hz:={rate}",
                       "measurement_wait_s:=0.0", "pose_timeout_s:=30.0",
                       "future_tolerance_s:=30.0", "clock_jump_threshold_s:=60.0")
    try:
        world.handshake("estimator_node")
        by_id = {p.id: p for p in problem.pois}

        def path_before_hover(t):  # 1000-1020 s: a line through b's region, then to a
            s = (t - T0) / S
            if s < 10.0:
                return (100.0 - 6.0 * s, 2.0, 20.0)
            return (40.0 - 3.9 * (s - 10.0), 2.0 - 0.2 * (s - 10.0), 20.0)

        step, chunk = S // 10, 5 * S
        world.fly(T0, T0 + 20 * S, path_before_hover, pose_period_ns=step, chunk_ns=chunk,
                  answered=world.estimated_until(rate))
        hover_at = (1.0, 0.0, 20.0)
        world.fly(T0 + 20 * S + step, T0 + 140 * S, lambda t: hover_at, pose_period_ns=step,
                  chunk_ns=chunk, answered=world.estimated_until(rate))
        hovered = len(world.estimates)

        # the POI set changes: a is dropped, b and c survive, d is new
        from ftop_ros.conversions import poi_array_from_problem

        d = Poi("d", (1.0, -30.0, 20.0), 6.0, 0.3, 5.0)
        changed = Problem((by_id["c"], by_id["b"], d), problem.vehicle, 1.0)
        world.wait(lambda: world.pois_pub.get_subscription_count() > 0, "the pois subscription",
                   DISCOVERY_TIMEOUT)
        world.pois_pub.publish(poi_array_from_problem(changed))
        world.wait(lambda: logged(child, "POIs from `pois`"), "the new POI set to be taken")
        world.fly(T0 + 140 * S + step, T0 + 160 * S,
                  lambda t: (1.0, max(-30.0, -3.0 * ((t - T0) / S - 140.0)), 20.0),
                  pose_period_ns=step, chunk_ns=chunk, answered=world.estimated_until(rate))
        world.wait(lambda: len(world.max_variance) >= len(world.estimates), "max_variance")
    finally:
        child.stop()

    estimates = world.estimates
    first = estimates[0].sample_index
    assert [m.sample_index for m in estimates] == list(range(first, first + len(estimates)))
    assert _stamp(estimates[0].header.stamp) == T0 and estimates[0].sampling_rate == rate
    switch = next(i for i, m in enumerate(estimates) if m.estimates[0].id == "c")
    assert switch > hovered - 1
    assert [e.id for e in estimates[switch - 1].estimates] == ["a", "b", "c"]
    assert [e.id for e in estimates[switch].estimates] == ["c", "b", "d"]
    switch_index = estimates[switch].sample_index
    sets = {"old": by_id, "new": {p.id: p for p in changed.pois}}
    expected = reference_filter(
        estimates, lambda k: sets["new"] if k >= switch_index else sets["old"], world.sent_poses)
    check_against_reference(estimates, expected)
    assert len(world.max_variance) == len(estimates)
    assert [m.data for m in world.max_variance] == [m.max_variance for m in estimates]

    # hovering at a for 120 s: a's prior at the Riccati fixed point, the others + w_i per second
    hover = [m for m in estimates[:switch]
             if _stamp(m.header.stamp) > T0 + 20 * S]
    a = by_id["a"]
    q = a.process_noise / rate
    fixed_point = (q + math.sqrt(q * q + 4 * q * a.measurement_noise)) / 2
    assert hover[-1].estimates[0].prior_variance == pytest.approx(fixed_point, rel=1e-9)
    assert hover[-1].estimates[0].variance == pytest.approx(fixed_point - q, rel=1e-9)
    for index, poi_id in ((1, "b"), (2, "c")):
        w = by_id[poi_id].process_noise
        growth = [later.estimates[index].prior_variance - earlier.estimates[index].prior_variance
                  for earlier, later in zip(hover, hover[1:], strict=False)]
        np.testing.assert_allclose(growth, w / rate, rtol=1e-9)
        span = (_stamp(hover[-1].header.stamp) - _stamp(hover[0].header.stamp)) / S
        assert (hover[-1].estimates[index].prior_variance - hover[0].estimates[index].
                prior_variance) == pytest.approx(w * span, rel=1e-9)
    assert all(m.position_valid for m in estimates)
    assert hover[-1].estimates[0].observations_current_loop == sum(
        1 for m in estimates[:switch] if expected[(m.sample_index, "a")][3])
    assert _stamp(hover[-1].estimates[0].last_observed) == _stamp(hover[-1].header.stamp)
    # b was crossed at the start and never again: its last observation is that pass
    crossed = [m for m in estimates[:switch] if expected[(m.sample_index, "b")][3]]
    assert 0 < len(crossed) < 20
    assert _stamp(hover[-1].estimates[1].last_observed) == _stamp(crossed[-1].header.stamp)
    # after the change b keeps its state: its first prior continues the old variance
    before, after = estimates[switch - 1], estimates[switch]
    assert after.estimates[1].prior_variance == pytest.approx(
        before.estimates[1].variance + by_id["b"].process_noise / rate, rel=1e-12)
    assert after.estimates[2].prior_variance == pytest.approx(
        100 * d.process_noise + d.process_noise / rate, rel=1e-12)


def test_flying_the_plan_with_the_synthetic_field_consistent_and_at_the_bound(world, tmp_path):
    from ftop_core.planning.transition import PrefixedTrajectory
    from ftop_ros.conversions import trajectory_to_msg

    rate = 2.0
    problem = paper_scenario(5, seed=1, size=200.0, sampling_rate=rate)
    result = plan(problem, PlanOptions(workers=1))
    loop = result.trajectory
    period_ns = round(loop.period * S)
    path = tmp_path / "five.yaml"
    save_problem(problem, path)
    # the estimator waits three chunks for measurements: an instant's measurement is published
    # while the test waits for the field's answer to its chunk, and the instant becomes due only
    # after the field answered the next chunk too (a whole chunk of wall time for the field's
    # measurement to reach the estimator, however loaded the machine)
    chunk, wait = 2 * S, 6 * S
    common = [f"problem_file:={path}", f"sampling_rate_hz:={rate}", "pose_timeout_s:=30.0",
              "future_tolerance_s:=30.0", "clock_jump_threshold_s:=60.0"]
    field = start_node("synthetic_field", *common, "seed:=7")
    estimator = start_node("estimator_node", *common, f"measurement_wait_s:={wait / S}")
    try:
        world.handshake("estimator_node", "synthetic_field", subscribers=2,
                        measurements_from=field)
        start_ns = T0 + 370_000_000  # the loop starts 0.37 s after the first instant
        world.trajectory_pub.publish(trajectory_to_msg(
            PrefixedTrajectory(loop=loop), result, trajectory_id=1, start_ns=start_ns,
            stamp_ns=T0, frame_id="map"))
        world.wait(lambda: logged(estimator, "trajectory 1:"), "the trajectory to be taken",
                   DISCOVERY_TIMEOUT)
        loops = 20
        flown_end = start_ns + loops * period_ns
        away = (-300.0, -300.0, 20.0)  # outside every region

        def position(t):
            if t > flown_end:
                return away
            return np.asarray(loop.position(max(t - start_ns, 0) / S % loop.period)).reshape(3)

        estimated = world.estimated_until(rate, lag_ns=wait)

        def answered(end):
            return estimated(end) and world.truth and (
                _stamp(world.truth[-1].header.stamp) > end - S / rate)

        world.fly(T0, flown_end + 45 * S, position, pose_period_ns=S // 10, chunk_ns=chunk,
                  answered=answered)
        world.clock(flown_end + 45 * S + wait + chunk)  # the last instants become due
        world.wait(lambda: estimated(flown_end + 45 * S + wait), "the last estimates")
        world.wait(lambda: any(s.level == s.WARN for _, s in world.diagnostics_from(
            "estimator_node") if s.name.endswith("revisit")), "a revisit warning")
    finally:
        estimator.stop()
        field.stop()

    estimates = world.estimates
    assert _stamp(estimates[0].header.stamp) == T0
    assert [m.sample_index for m in estimates] == list(range(
        estimates[0].sample_index, estimates[0].sample_index + len(estimates)))
    truth = {_stamp(m.header.stamp): dict(zip(m.poi_ids, m.values, strict=True))
             for m in world.truth}
    assert min(truth) == T0  # the field and the estimator started at the same instant
    index_of = {_stamp(m.header.stamp): m.sample_index for m in estimates}
    measured = {(index_of[_stamp(m.header.stamp)], m.poi_id): m.value
                for m in world.measurements if _stamp(m.header.stamp) in index_of}
    pois = {p.id: p for p in problem.pois}
    expected = reference_filter(estimates, lambda k: pois, world.sent_poses,
                                measurements=measured)
    # the field measured exactly where the test's own interpolation says the vehicle was inside
    assert set(measured) == {key for key, value in expected.items() if value[3]}
    check_against_reference(estimates, expected)

    # consistency with the field after a warm-up of 5 loops, while the plan is flown
    ids = [p.id for p in problem.pois]
    w, v = problem.process_noise, problem.measurement_noise
    steady = [m for m in estimates
              if start_ns + 5 * period_ns <= _stamp(m.header.stamp) <= flown_end]
    x = np.array([[truth[_stamp(m.header.stamp)][i] for i in ids] for m in steady])
    mean = np.array([[e.mean for e in m.estimates] for m in steady])
    variance = np.array([[e.variance for e in m.estimates] for m in steady])
    prior = np.array([[e.prior_variance for e in m.estimates] for m in steady])
    was_measured = np.array([[(m.sample_index, i) in measured for i in ids] for m in steady])
    nees = nees_check(x, mean, variance, np.where(was_measured, v / (prior + v), 1.0))
    previous_mean = np.array([[e.mean for e in m.estimates] for m in estimates])
    first = estimates[0].sample_index
    innovations, innovation_variances = [], []
    for m, mask in zip(steady, was_measured, strict=True):
        before = previous_mean[m.sample_index - first - 1]
        for j in np.flatnonzero(mask):
            innovations.append(measured[(m.sample_index, ids[j])] - before[j])
            innovation_variances.append(m.estimates[j].prior_variance + v[j])
    nis = nis_check(innovations, innovation_variances)
    print(f"\nNEES: {nees}\nNIS: {nis}")
    assert nees.terms >= 5000 and nis.terms >= 300
    assert nees.passed, str(nees)
    assert nis.passed, str(nis)

    # once periodic: the flown peak is the exact steady state of this sampling phase (a POI's
    # pattern depends on where in the loop the samples fall); the plan's bound is the worst
    # phase, so it bounds the flown peak
    samples = round(loop.period * rate)
    phase = ((T0 + S // 2) - start_ns) / S  # first instant after the start, loop time
    intervals = region_intervals(loop, problem.centres_xy, problem.radii)
    instants = phase + np.arange(samples) / rate
    crossings = np.concatenate([*intervals.starts, *intervals.ends])
    gap = np.abs((instants[:, None] - crossings[None, :] + loop.period / 2) % loop.period
                 - loop.period / 2)
    assert gap.min() > 0.005  # no instant so close to a region boundary that poses 0.1 s
    #                           apart would interpolate to the other side of it
    pattern = np.array([observed_pattern(a, b, loop.period, phase, rate, samples)
                        for a, b in zip(intervals.starts, intervals.ends, strict=True)])
    exact = periodic_pattern_peak(pattern, w, v, rate)
    last_loop = [m for m in estimates
                 if flown_end - period_ns <= _stamp(m.header.stamp) <= flown_end]
    flown_peak = np.max([[e.prior_variance for e in m.estimates] for m in last_loop], axis=0)
    print("flown peak", flown_peak.round(4), "exact at this phase", exact.round(4),
          "planner's bound", np.asarray(result.peak_variance).round(4))
    np.testing.assert_allclose(flown_peak, exact, rtol=1e-6)
    order = [result.poi_ids.index(i) for i in ids]
    bound = np.asarray(result.peak_variance)[order]
    assert np.all(flown_peak <= bound * (1 + 1e-9))
    assert [e.planned_peak_variance for e in last_loop[-1].estimates] == bound.tolist()
    assert last_loop[-1].trajectory_id == 1
    # a complete loop window counts the pattern's observations
    ends_of_windows = [m for m, nxt in zip(estimates, estimates[1:], strict=False)
                       if _stamp(nxt.loop_start) != _stamp(m.loop_start)
                       and start_ns + 5 * period_ns < _stamp(m.header.stamp) < flown_end]
    assert ends_of_windows
    for m in ends_of_windows:
        assert [e.observations_current_loop for e in m.estimates] == pattern.sum(axis=1).tolist()

    diagnostics = world.diagnostics_from("estimator_node")
    checked = [(h, s) for h, s in diagnostics if start_ns + 10 * period_ns
               <= _stamp(h.stamp) <= flown_end and not s.name.endswith("inputs")]
    assert len(checked) >= 2 * 9 * loop.period / (chunk / S)  # sim-time timers: one per chunk
    assert all(s.level == s.OK for _, s in checked), [s.message for _, s in checked
                                                      if s.level != s.OK][:3]
    late = [s for h, s in diagnostics if _stamp(h.stamp) > flown_end and s.level == s.WARN]
    revisit = [s for s in late if s.name.endswith("revisit")]
    assert revisit and "not observed for longer than their planned revisit time" in (
        revisit[-1].message)
    assert {kv.key for kv in revisit[-1].values} <= set(ids)
    over = [s for s in late if s.name.endswith("variance")]
    assert over and "above the planner's bound" in over[-1].message
    inputs = [s for _, s in diagnostics if s.name.endswith("inputs")][-1]
    values = {kv.key: kv.value for kv in inputs.values}
    assert int(values["measurements_used"]) == len(measured)
    assert all(values[kind] == "0" for kind in ("measurement_late", "measurement_without_pose",
                                                "measurement_outside_region"))


def shipped_parameters() -> Path:
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory("ftop_ros")) / "config" / "estimator.yaml"


def test_sampling_rate_is_the_problem_files_unless_set_as_in_the_planner(world, tmp_path):
    """A 2 Hz problem file is estimated and measured at 2 Hz; ``-p sampling_rate_hz:=1.0`` wins.

    The shipped parameter file leaves sampling_rate_hz alone; POIs arriving on `pois` keep the
    file's rate. Each node logs its rate with the source and shows both on /diagnostics.
    """
    from ftop_msgs.msg import PoiEstimateArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from ftop_ros.conversions import poi_array_from_problem

    base = three_pois()
    problem = Problem(base.pois, base.vehicle, 2.0)
    path = tmp_path / "two_hz.yaml"
    save_problem(problem, path)
    assert "rate_hz: 2.0" in path.read_text()
    chunk, wait = S, 3 * S  # three chunks: see test_flying_the_plan_with_the_synthetic_field
    common = [f"problem_file:={path}", "pose_timeout_s:=30.0", "future_tolerance_s:=30.0",
              "clock_jump_threshold_s:=60.0"]
    shipped = shipped_parameters()
    field = start_node("synthetic_field", *common, params_file=shipped)
    estimator = start_node("estimator_node", *common, f"measurement_wait_s:={wait / S}",
                           params_file=shipped)
    # in /p, without poses: its instants are processed pose_timeout_s after them
    overridden = start_node("estimator_node", f"problem_file:={path}", "sampling_rate_hz:=1.0",
                            "pose_timeout_s:=0.2", params_file=shipped, namespace="/p")
    at_one_hz: list = []
    world.node.create_subscription(PoiEstimateArray, "/p/estimates", at_one_hz.append,
                                   QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    try:
        world.handshake("estimator_node", "synthetic_field", "p/estimator_node", subscribers=2,
                        measurements_from=field)
        world.wait(lambda: world.pois_pub.get_subscription_count() >= 2, "the pois subscriptions",
                   DISCOVERY_TIMEOUT)
        estimated = world.estimated_until(2.0, lag_ns=wait)

        def answered(end):
            return (estimated(end) and world.truth
                    and _stamp(world.truth[-1].header.stamp) > end - S // 2
                    and at_one_hz and _stamp(at_one_hz[-1].header.stamp) > end - S - S // 5)

        hover = (1.0, 0.0, 20.0)  # inside a
        world.fly(T0, T0 + 3 * S, lambda t: hover, pose_period_ns=S // 10, chunk_ns=chunk,
                  answered=answered)
        # POIs from `pois` (no rate in a PoiArray): the file's rate stays
        changed = Problem(base.pois[:2], base.vehicle, 1.0)
        world.pois_pub.publish(poi_array_from_problem(changed))
        world.wait(lambda: logged(estimator, "POIs from `pois`") and logged(
            field, "field of 2 POIs"), "the PoiArray to be taken")
        switched = len(world.estimates)
        world.fly(T0 + 3 * S + S // 10, T0 + 7 * S, lambda t: hover, pose_period_ns=S // 10,
                  chunk_ns=chunk, answered=answered)
        world.clock(T0 + 7 * S + wait + chunk)
        world.wait(lambda: estimated(T0 + 7 * S + wait), "the last estimates")

        def inputs(node_name):
            statuses = [s for _, s in world.diagnostics_from(node_name) if s.name.endswith(
                ": inputs")]
            return statuses[-1] if statuses else None

        world.wait(lambda: all(inputs(n) for n in ("estimator_node", "synthetic_field",
                                                   "p/estimator_node")), "inputs statuses")
        for child in (estimator, field, overridden):
            assert child.alive(), child.describe()
    finally:
        for child in (estimator, field, overridden):
            child.stop()

    half = S // 2
    stamps = [_stamp(m.header.stamp) for m in world.estimates]
    assert stamps[0] == T0 and len(stamps) >= 14
    assert set(np.diff(stamps)) == {half}  # 2 Hz from the file, before and after `pois`
    assert {m.sampling_rate for m in world.estimates} == {2.0}
    assert len(world.estimates[switched + 2].estimates) == 2  # the PoiArray was estimated
    truth = [_stamp(m.header.stamp) for m in world.truth]
    assert truth[0] == T0 and set(np.diff(truth)) == {half}
    measured = [_stamp(m.header.stamp) for m in world.measurements if m.poi_id == "a"]
    assert len(measured) >= 14 and set(np.diff(measured)) == {half}  # hovering inside a
    assert set(measured) <= set(stamps)  # the field and the estimator share the grid
    one_hz = [_stamp(m.header.stamp) for m in at_one_hz]
    assert len(one_hz) >= 6 and set(np.diff(one_hz)) == {S}
    assert {m.sampling_rate for m in at_one_hz} == {1.0}

    for node_name, child, hz, source in (("estimator_node", estimator, "2", "file"),
                                         ("synthetic_field", field, "2", "file"),
                                         ("p/estimator_node", overridden, "1", "parameter")):
        status = inputs(node_name)
        values = {kv.key: kv.value for kv in status.values}
        assert (values["sampling_rate_hz"], values["sampling_rate_source"]) == (hz, source)
        assert f"sampling rate {hz} Hz ({source})" in status.message
        assert logged(child, f"sampling rate {hz} Hz ({source})") == 1, child.describe()
        assert logged(child, "sampling rate ") == 1  # decided once: `pois` changed nothing
    reason = {kv.key: kv.value for kv in inputs("estimator_node").values}["sampling_rate_reason"]
    assert reason == f"sampling.rate_hz of problem_file {path}"
    assert logged(overridden, "sampling.rate_hz 2 Hz differs from sampling_rate_hz 1 Hz") == 1


def test_bad_inputs_are_dropped_logged_once_counted_and_never_fatal(world, tmp_path):
    from builtin_interfaces.msg import Time
    from ftop_msgs.msg import PoiArray, PoiMeasurement
    from ftop_msgs.msg import Trajectory as TrajectoryMsg
    from std_msgs.msg import Header

    from ftop_core.planning.transition import PrefixedTrajectory
    from ftop_ros.conversions import poi_array_from_problem, trajectory_to_msg

    problem = three_pois()
    path = tmp_path / "three.yaml"
    save_problem(problem, path)
    child = start_node("estimator_node", f"problem_file:={path}", "measurement_wait_s:=0.0",
                       "pose_timeout_s:=3.0", "future_tolerance_s:=5.0",
                       "clock_jump_threshold_s:=30.0", "diagnostics_period_s:=0.5")
    hover = (2.0, 1.0, 20.0)  # inside a
    clock = {"now": T0}

    def advance(seconds: float, poses: bool = True) -> None:
        """The clock in 0.1 s steps, with a hovering pose at each step if ``poses``."""
        for _ in range(round(seconds * 10)):
            clock["now"] += S // 10
            world.clock(clock["now"])
            if poses:
                world.pose(clock["now"], hover, record=False)
            world.spin(0.005)

    def counts() -> dict[str, int]:
        statuses = [s for _, s in world.diagnostics_from("estimator_node")
                    if s.name.endswith("inputs")]
        return {kv.key: int(kv.value) for kv in statuses[-1].values
                if not kv.key.startswith("sampling_rate")} if statuses else {}  # counts only

    def wait_counts(expected: dict[str, int], poses: bool = True) -> None:
        wait_for(lambda: all(counts().get(k, 0) >= n for k, n in expected.items()),
                 ROUND_TIMEOUT, step=lambda: advance(0.5, poses),
                 what=f"diagnostics counting {expected}")

    def measurement(poi_id: str, stamp_ns: int, value: float = 1.0) -> PoiMeasurement:
        stamp = Time(sec=stamp_ns // S, nanosec=stamp_ns % S)
        return PoiMeasurement(poi_id=poi_id, value=value, header=Header(stamp=stamp))

    try:
        world.handshake("estimator_node")
        world.wait(lambda: world.measurement_pub.get_subscription_count() > 0
                   and world.pois_pub.get_subscription_count() > 0
                   and world.trajectory_pub.get_subscription_count() > 0,
                   "the estimator's subscriptions", DISCOVERY_TIMEOUT)
        world.pose(T0, hover, record=False)
        advance(3.0)
        now = clock["now"]
        expected = {}
        # poses: not finite, out of order, from the future, in the wrong frame
        for stamp, position, frame in ((now + 1, (math.nan, 0.0, 20.0), "map"),
                                       (now + 2, (0.0, math.inf, 20.0), "map"),
                                       (now + 3, (0.0, 0.0, -math.inf), "map"),
                                       (T0 + S, hover, "map"), (T0, hover, "map"),
                                       (now + 100 * S, hover, "map"),
                                       (now + 101 * S, hover, "map"),
                                       (now + 4, hover, "odom"), (now + 5, hover, "")):
            world.pose(stamp, position, frame=frame, record=False)
        expected.update(pose_not_finite=3, pose_out_of_order=2, pose_from_future=2,
                        pose_wrong_frame=2)
        # measurements: unknown POI, not finite, off an instant, late, from the future, a
        # duplicate, outside the region (b, while hovering in a)
        next_instant = (now // S + 2) * S
        for message in (measurement("nope", next_instant), measurement("nope", next_instant),
                        measurement("a", next_instant, math.nan),
                        measurement("a", next_instant + 300_000_000),
                        measurement("a", T0 + S), measurement("a", now + 60 * S),
                        measurement("a", next_instant), measurement("a", next_instant, 2.0),
                        measurement("b", next_instant)):
            world.measurement_pub.publish(message)
        expected.update(measurement_unknown_poi=2, measurement_not_finite=1,
                        measurement_off_instant=1, measurement_late=1,
                        measurement_from_future=1, measurement_duplicate=1)
        # POI sets and trajectories that are invalid
        bad_pois = poi_array_from_problem(problem)
        bad_pois.pois[1].id = bad_pois.pois[0].id
        world.pois_pub.publish(bad_pois)
        world.pois_pub.publish(PoiArray())
        world.trajectory_pub.publish(TrajectoryMsg(trajectory_id=9, period=-1.0))
        other = paper_scenario(3, seed=1, size=150.0, sampling_rate=2.0)
        other_plan = plan(other, PlanOptions(workers=1))
        world.trajectory_pub.publish(trajectory_to_msg(  # valid, but planned for 2 Hz
            PrefixedTrajectory(loop=other_plan.trajectory), other_plan, trajectory_id=10,
            start_ns=now, stamp_ns=now))
        expected.update(pois_invalid=2, trajectory_invalid=1, trajectory_sampling_rate=1)
        wait_counts({**expected, "measurement_outside_region": 1})

        # measurements for instants the pose stream does not cover (it stops)
        now = clock["now"]
        for offset in (1, 2):
            world.measurement_pub.publish(measurement("a", (now // S + offset) * S))
        wait_counts({"measurement_without_pose": 2}, poses=False)
        expected.update(measurement_without_pose=2, measurement_outside_region=1)

        # the clock jumps back 50 s (a simulation restarted), then 100 s ahead
        clock["now"] -= 50 * S
        wait_counts({"clock_jump_backward": 1}, poses=False)
        resumed = clock["now"]
        world.wait(lambda: (advance(0.5), world.estimates[-1].position_valid and _stamp(
            world.estimates[-1].header.stamp) > resumed)[1], "estimates after the jump back")
        clock["now"] += 100 * S
        wait_counts({"clock_jump_forward": 1})
        expected.update(clock_jump_backward=1, clock_jump_forward=1)
        jumped = clock["now"]
        world.wait(lambda: (advance(0.5), world.estimates[-1].position_valid and _stamp(
            world.estimates[-1].header.stamp) > jumped)[1], "estimates after the jump ahead")
        final = counts()
        assert child.alive(), child.describe()
    finally:
        child.stop()

    for kind, count in expected.items():
        assert final[kind] == count, (kind, final[kind], count)
        assert logged(child, f"{kind}:") == 1, (kind, child.describe())
    assert final["measurements_used"] >= 1  # the first one of the duplicate pair
    # c is never observed: its variance grew by w / f_s at every instant, jumps included
    c = [m.estimates[2] for m in world.estimates]
    growth = np.diff([e.prior_variance for e in c])
    np.testing.assert_allclose(growth, 0.9, rtol=1e-9)
    assert all(m.samples_covered == 1 for m in world.estimates)
    assert any(not m.position_valid for m in world.estimates)  # the instants without a pose


def test_odom_input_parameters_and_a_clean_exit(world, tmp_path):
    from builtin_interfaces.msg import Time
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    problem = three_pois()
    path = tmp_path / "three.yaml"
    save_problem(problem, path)
    from ament_index_python.packages import get_package_share_directory

    shipped = Path(get_package_share_directory("ftop_ros")) / "config" / "estimator.yaml"
    child = start_node("estimator_node", f"problem_file:={path}", "use_odom:=true",
                       "measurement_wait_s:=0.0", "pose_timeout_s:=30.0",
                       "future_tolerance_s:=30.0", "clock_jump_threshold_s:=60.0",
                       params_file=shipped)
    parameters = AsyncParameterClient(world.node, "estimator_node")

    def set_parameters(**values):
        future = parameters.set_parameters([Parameter(k, value=v) for k, v in values.items()])
        world.executor.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.done(), f"no answer to set_parameters {values}"
        return future.result().results

    def odom(t_ns, position, frame="map"):
        message = world.Odometry()
        message.header.stamp = Time(sec=t_ns // S, nanosec=t_ns % S)
        message.header.frame_id = frame
        message.child_frame_id = "base_link"
        message.pose.pose.position.x, message.pose.pose.position.y = position[:2]
        message.pose.pose.position.z = position[2]
        message.pose.pose.orientation.w = 1.0
        world.odom_pub.publish(message)

    try:
        world.wait(lambda: world.odom_pub.get_subscription_count() > 0, "the odom subscription",
                   DISCOVERY_TIMEOUT)
        world.handshake("estimator_node", subscribers=0)
        inside_c = (3.0, 58.0, 20.0)
        for tenth in range(0, 51):
            t = T0 + tenth * S // 10
            world.clock(t)
            odom(t, inside_c)
            world.pose(t, (0.0, 0.0, 20.0), record=False)  # `pose` is not read with use_odom
            world.spin(0.005)
        world.wait(lambda: len(world.estimates) >= 6, "estimates from odom (1000-1005 s)")
        assert all(m.position_valid and (m.position.x, m.position.y) == inside_c[:2]
                   for m in world.estimates)
        assert world.estimates[-1].estimates[2].observations_current_loop == 6  # c, not a
        assert world.estimates[-1].estimates[0].observations_current_loop == 0

        def rate_status():
            statuses = [s for _, s in world.diagnostics_from("estimator_node")
                        if s.name.endswith(": inputs")]
            values = {kv.key: kv.value for kv in statuses[-1].values}
            return values["sampling_rate_hz"], values["sampling_rate_source"]

        assert rate_status() == ("1", "file")  # the shipped file leaves sampling_rate_hz alone
        assert parameters.wait_for_services(timeout_sec=DISCOVERY_TIMEOUT)
        assert not logged(child, "invalid parameters"), child.describe()  # the shipped file
        future = parameters.get_parameters(["use_odom", "pose_timeout_s", "check_period_s"])
        world.executor.spin_until_future_complete(future, timeout_sec=10.0)
        odom_value, timeout, check = future.result().values
        assert odom_value.bool_value and timeout.double_value == 30.0  # -p wins over the file
        assert check.double_value == 0.1
        for values, reason in (({"measurement_tolerance_s": 0.6}, "half a sample period"),
                               ({"sampling_rate_hz": 0.0}, "range"),
                               ({"sampling_rate_hz": "fast"}, "type"),
                               ({"frame_id": "odom"}, "read-only"),
                               ({"problem_file": "/nonexistent/problem.yaml"}, "cannot read"),
                               ({"initial_variance_factor": math.nan}, "")):
            result = set_parameters(**values)[0]
            assert not result.successful, values
            assert reason in result.reason.lower() or reason in result.reason, result.reason
        assert set_parameters(sampling_rate_hz=4.0)[0].successful
        seen = len(world.estimates)
        for tenth in range(51, 81):
            t = T0 + tenth * S // 10
            world.clock(t)
            odom(t, inside_c)
            world.spin(0.005)
        world.wait(lambda: len(world.estimates) > seen + 8, "estimates at the new rate")
        assert world.estimates[-1].sampling_rate == 4.0
        stamps = [_stamp(m.header.stamp) for m in world.estimates[seen:]]
        assert set(np.diff(stamps)) == {S // 4}
        world.wait(lambda: rate_status() == ("4", "parameter"), "the rate set at run time on "
                   "/diagnostics")
        assert logged(child, "sampling rate 4 Hz (parameter): sampling_rate_hz was set") == 1
        assert child.alive(), child.describe()
        child.process.send_signal(signal.SIGINT)
        assert child.wait(timeout=15.0) == 0, child.describe()
    finally:
        child.stop()


def test_a_fleet_two_pose_topics_one_filter_a_poi_observed_by_either_vehicle(world, tmp_path):
    """Issue 19: poses from two vehicles' topics; each covers its own POI, one filter for all."""
    from builtin_interfaces.msg import Time

    problem = three_pois()
    path = tmp_path / "three.yaml"
    save_problem(problem, path)
    topics = ("/uav1/pose", "/uav2/pose")
    publishers = [world.node.create_publisher(world.PoseStamped, topic, 1000)
                  for topic in topics]
    hover = ((1.0, 0.0, 20.0), (61.0, 1.0, 20.0))  # vehicle 1 over a, vehicle 2 over b
    child = start_node("estimator_node", f"problem_file:={path}",
                       f"pose_topics:={','.join(topics)}", "measurement_wait_s:=0.0",
                       "pose_timeout_s:=30.0", "future_tolerance_s:=30.0",
                       "clock_jump_threshold_s:=60.0")

    def pose(publisher, t_ns, position):
        message = world.PoseStamped()
        message.header.stamp = Time(sec=t_ns // S, nanosec=t_ns % S)
        message.header.frame_id = "map"
        message.pose.position.x, message.pose.position.y, message.pose.position.z = position
        message.pose.orientation.w = 1.0
        publisher.publish(message)

    try:
        for publisher in publishers:
            world.wait(lambda p=publisher: p.get_subscription_count() > 0,
                       f"the subscription of {publisher.topic_name}", DISCOVERY_TIMEOUT)
        world.handshake("estimator_node", subscribers=0)
        rate, step, chunk_end = 1.0, S // 10, T0
        answered = world.estimated_until(rate)
        t = T0
        while chunk_end < T0 + 30 * S:
            chunk_end += 5 * S
            world.clock(chunk_end)
            while t <= chunk_end:
                for publisher, position in zip(publishers, hover, strict=True):
                    pose(publisher, t, position)
                t += step
            world.wait(lambda end=chunk_end: answered(end),
                       f"estimates for the chunk ending at {chunk_end / S:.0f} s")
        assert child.alive(), child.describe()
        estimates = [m for m in world.estimates if _stamp(m.header.stamp) <= T0 + 30 * S]
        assert [m.sample_index for m in estimates] == list(range(1000, 1031))
        # the independent filter: observed when either vehicle is in the region
        by_id = {p.id: p for p in problem.pois}
        variance = {i: 100.0 * p.process_noise for i, p in by_id.items()}
        for message in estimates:
            assert message.position_valid
            assert (message.position.x, message.position.y) == hover[0][:2]  # the first topic's
            for estimate in message.estimates:
                poi = by_id[estimate.id]
                prior = variance[estimate.id] + poi.process_noise / rate
                inside = any(math.hypot(x - poi.position[0], y - poi.position[1]) <= poi.radius
                             for x, y, _ in hover)
                posterior = 1.0 / (1.0 / prior + 1.0 / poi.measurement_noise) if inside else prior
                assert estimate.prior_variance == pytest.approx(prior, rel=1e-9)
                assert estimate.variance == pytest.approx(posterior, rel=1e-9)
                variance[estimate.id] = posterior
        last = {e.id: e for e in estimates[-1].estimates}
        # a (vehicle 1 only) and b (vehicle 2 only) dropped from 100 w to near their fixed
        # points; c, seen by neither, grew by w per second
        for poi_id in ("a", "b"):
            poi = by_id[poi_id]
            q = poi.process_noise / rate
            fixed_point = (q + math.sqrt(q * q + 4 * q * poi.measurement_noise)) / 2
            assert last[poi_id].prior_variance < 0.2 * 100 * poi.process_noise
            assert last[poi_id].prior_variance == pytest.approx(fixed_point, rel=0.05)
            assert last[poi_id].observations_current_loop == len(estimates)
        c = by_id["c"]
        assert last["c"].variance == pytest.approx(100 * c.process_noise + 31 * c.process_noise,
                                                   rel=1e-9)
        assert last["c"].observations_current_loop == 0
        inputs = [s for _, s in world.diagnostics_from("estimator_node")
                  if s.name.endswith(": inputs")]
        values = {kv.key: kv.value for kv in inputs[-1].values}
        assert values["vehicles"] == "2"
        assert int(values["pose_wrong_frame"]) == 0
        assert logged(child, "2 vehicles: poses from /uav1/pose, /uav2/pose") == 1
    finally:
        child.stop()
        for publisher in publishers:
            world.node.destroy_publisher(publisher)


def test_invalid_pose_topics_end_the_node_with_the_reason():
    for value, reason in (("/uav1/pose,,/uav2/pose", "empty topic name"),
                          ("/uav1/pose,/uav1/pose", "listed twice"),
                          ("/uav1/pose,2uav/pose", "not a valid topic name")):
        child = start_node("estimator_node", f"pose_topics:={value}")
        try:
            assert child.wait(timeout=30.0) == 2, child.describe()
            assert logged(child, "estimator_node: invalid parameter pose_topics: ") == 1, \
                child.describe()
            assert logged(child, reason) == 1, child.describe()
        finally:
            child.stop()
