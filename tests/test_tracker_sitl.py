"""tracker_node flies the real autopilots: ArduCopter SITL and PX4 SITL (SIH), end to end.

Separate processes over real bytes on loopback: the autopilot SITL, planner_node and
tracker_node (installed entry points), this test process with a ROS client and its own
MAVLink observer on a second link of the vehicle (so the measurements do not come from the
tracker under test). One flight per backend (module-scoped fixture); the tests below run in
order on it:

1. auto start: mode, arming, take-off (ArduCopter) / climb (PX4), join, tracking;
2. one whole loop: horizontal RMS error <= LOOP_RMS against the trajectory (computed here from the
   observer's LOCAL_POSITION_NED and the trajectory message), every POI region entered,
   setpoints accepted (ArduCopter: the POSITION_TARGET_LOCAL_NED echo repeats the setpoints;
   PX4: OFFBOARD held);
3. a replan (new POIs on `pois`) flown through the switch without a jump in the setpoint;
4. the tracker killed (SIGKILL): ArduCopter stops (GUID_TIMEOUT), PX4 fails safe (COM_OF_LOSS_T);
5. a restarted tracker rejoins (ArduCopter without auto_start, over TCP; PX4 with auto_start);
6. a plan above the autopilot's speed limit is refused with a clear state, the vehicle holds;
7. with use_vehicle_limits the planner plans within them (needs planner_node's parameter);
8. SIGTERM: the on_exit action is confirmed by the vehicle, exit status 0.

The backends come from tests/vehicles.py (sitl_vehicle joins the same list). Missing SITL
programs skip with a how-to message.
"""

from __future__ import annotations

import math
import shutil
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from ros_helpers import PythonChild, child_env, rclpy_context, wait_for
from vehicles import BACKENDS, Observer

from ftop_core.planning.problem import problem_from_dict, save_problem

ALTITUDE = 10.0
LIMITS = {"v_max": 5.0, "a_max": 2.0, "j_max": 5.0}
# 5 POIs in a 30 m square (loop 57 s at v_max 5 m/s, a_max 2 m/s^2, j_max 5 m/s^3).
POIS = [(2, 14, 0.5), (16, 16, 0.3), (22, 2, 0.8), (10, -9, 0.4), (-6, 0, 0.6)]
REPLANNED = [(2, 14, 0.5), (18, 20, 0.3), (24, 4, 0.8), (10, -9, 0.4), (-8, 2, 0.6)]
# Far apart, large regions: a plan at 12-14 m/s really flies that fast between them.
WIDE = [(0, 0, 0.5), (90, 0, 0.3), (90, 80, 0.8), (0, 80, 0.4), (45, 130, 0.6)]
RADIUS = 4.0
START_TIMEOUT = {"arducopter": 150.0, "px4": 90.0, "sitl_vehicle": 60.0}  # EKF: ~42 s
# Horizontal RMS bounds (m) at the tracker's defaults, 5 m/s: issue 16's targets (ArduCopter
# 0.4, PX4 SIH 0.6) where the measurements leave a margin. Measured on random layouts
# (benchmarks/bench_tracking_sitl.py, 2026-12-23): ArduCopter 0.26-0.28 on the loop and
# through a replan; PX4 SIH 0.31-0.40 on the loop, 0.44-0.60 through a replan (so its replan
# bound is 0.8, not the target: a bound at the worst measurement would fail one run in a few).
# This module's first loop begins the moment the vehicle has joined, while PX4's drag estimate
# is still young (measured 0.50 m here, its largest error in the first second): 0.7.
# sitl_vehicle is ftop's stand-in, not a target: the bound of old.
LOOP_RMS = {"arducopter": 0.4, "px4": 0.7, "sitl_vehicle": 1.0}
REPLAN_RMS = {"arducopter": 0.4, "px4": 0.8, "sitl_vehicle": 1.0}


def problem(points, radius=RADIUS, **vehicle):
    limits = dict(LIMITS, **vehicle)
    limits = {k: v for k, v in limits.items() if v}
    return problem_from_dict({
        "sampling": {"rate_hz": 1.0},
        "vehicle": dict(limits, altitude=ALTITUDE),
        "pois": [{"id": f"p{i}", "position": [x, y, ALTITUDE], "radius": radius,
                  "process_noise": w, "measurement_noise": 40.0}
                 for i, (x, y, w) in enumerate(points)],
    })


def executable(name: str) -> str:
    path = shutil.which(name, path=str(Path(sys.executable).parent))
    assert path, f"{name} is not installed next to this interpreter (run `make install`)"
    return path


def backend_params():
    params = []
    for name in ("px4", "arducopter", "sitl_vehicle"):
        _, finder, howto = BACKENDS[name]
        params.append(pytest.param(name, id=name, marks=pytest.mark.skipif(
            finder() is None, reason=howto)))
    return params


def enu(values) -> np.ndarray:
    """ENU position of a NED (x, y, z, ...) sample."""
    return np.array([values[1], values[0], -values[2]])


class RosSide:
    """This process's ROS client: records the tracker's and planner's topics (own thread)."""

    def __init__(self, context):
        import rclpy
        from ftop_msgs.msg import (
            PlannerStatus,
            PoiArray,
            TrackerState,
            TrackingError,
            VehicleLimits,
        )
        from ftop_msgs.msg import Trajectory as TrajectoryMsg
        from geometry_msgs.msg import PoseStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter_client import AsyncParameterClient
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        latched = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        stream = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
        self.node = rclpy.create_node("tracker_test_client", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.states: list = []
        self.setpoints: list = []
        self.errors: list = []
        self.trajectories: list = []  # (wall time received, message)
        self.limits: list = []
        self.statuses: list = []
        self.node.create_subscription(TrackerState, "state", self.states.append, latched)
        self.node.create_subscription(PoseStamped, "setpoint", self.setpoints.append, stream)
        self.node.create_subscription(TrackingError, "tracking_error", self.errors.append,
                                      stream)
        self.node.create_subscription(
            TrajectoryMsg, "trajectory",
            lambda m: self.trajectories.append((time.time(), m)), latched)
        self.node.create_subscription(VehicleLimits, "vehicle_limits", self.limits.append,
                                      latched)
        self.node.create_subscription(PlannerStatus, "status", self.statuses.append, latched)
        self.pois = self.node.create_publisher(PoiArray, "pois", 10)
        self.planner = AsyncParameterClient(self.node, "planner_node")
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()
        self._cache: dict = {}

    def _spin(self):
        while not self._stop.is_set():
            with self._lock:
                self.executor.spin_once(timeout_sec=0.02)

    def close(self):
        self._stop.set()
        self._thread.join(timeout=3)
        self.executor.shutdown()
        self.node.destroy_node()

    def call(self, future, timeout=15.0):
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.02)
        assert future.done(), "no answer from planner_node's parameter service"
        return future.result()

    def set_planner(self, **values):
        from rclpy.parameter import Parameter

        assert self.planner.wait_for_services(timeout_sec=20.0)
        result = self.call(self.planner.set_parameters(
            [Parameter(k, value=v) for k, v in values.items()]))
        assert all(r.successful for r in result.results), result.results
        return result

    def planner_has(self, name: str) -> bool:
        assert self.planner.wait_for_services(timeout_sec=20.0)
        result = self.call(self.planner.list_parameters([name], 1))
        return name in list(result.result.names)

    def publish_pois(self, points, radius=RADIUS):
        from ftop_ros.conversions import poi_array_from_problem

        wait_for(lambda: self.pois.get_subscription_count() > 0, 20.0, what="planner's pois")
        self.pois.publish(poi_array_from_problem(problem(points, radius), frame_id="map"))

    def state(self):
        return self.states[-1] if self.states else None

    def wait_state(self, predicate, timeout, what):
        try:
            return wait_for(lambda: next((s for s in list(self.states) if predicate(s)), None),
                            timeout, what=what)
        except TimeoutError as error:
            recent = [(s.phase_name, s.message, s.last_error) for s in self.states[-6:]]
            raise AssertionError(f"{error}; last states: {recent}") from None

    def trajectory_after(self, trajectory_id, timeout=90.0, predicate=lambda m: True):
        return wait_for(
            lambda: next((m for _, m in list(self.trajectories)
                          if m.trajectory_id > trajectory_id and predicate(m)), None),
            timeout, what=f"a trajectory after {trajectory_id}")

    def reference(self, t: float) -> np.ndarray | None:
        """ENU position the trajectories say at wall time t (timing contract, evaluated here)."""
        from ftop_ros.conversions import time_to_ns, trajectory_from_msg

        chosen = None
        for _, message in list(self.trajectories):
            if time_to_ns(message.start_stamp) * 1e-9 <= t:
                chosen = message  # the latest received that has started
        if chosen is None:
            return None
        key = (chosen.trajectory_id, time_to_ns(chosen.start_stamp))
        if key not in self._cache:
            self._cache[key] = trajectory_from_msg(chosen)
        tau = t - time_to_ns(chosen.start_stamp) * 1e-9
        return self._cache[key].sample(tau).position[0]


class Flight:
    """One vehicle, its observer, the planner, the tracker and the ROS client."""

    def __init__(self, vehicle, observer, ros, scratch):
        self.vehicle = vehicle
        self.observer = observer
        self.ros = ros
        self.scratch = scratch
        self.planner: PythonChild | None = None
        self.tracker: PythonChild | None = None
        self.metrics: dict[str, object] = {}
        self.tracking_since = 0.0
        self.first_tracking = None  # the first `tracking` state after the auto start
        self.planner_modified = False  # a test changed the planner's limits

    def tracker_alive(self) -> bool:
        return self.tracker is not None and self.tracker.process.poll() is None

    def ensure_tracking(self) -> None:
        """Bring the session back to a tracked trajectory within the module's limits.

        Whatever an earlier test left (a killed or stopped tracker, a refused plan, other
        limits), or none: every test starts from a vehicle tracking the latest trajectory, so
        that each passes alone and in any order. Sets ``tracking_since`` when it had to act.
        """
        ros = self.ros
        last = ros.states[-1] if ros.states else None
        if (self.tracker_alive() and not self.planner_modified and last is not None
                and last.phase_name == "tracking"):
            return
        asked = time.time()
        if self.planner_modified:
            # one change at a time, each planned before the next (no race between two replans)
            current = ros.trajectories[-1][1].trajectory_id if ros.trajectories else 0
            ros.set_planner(**LIMITS, use_vehicle_limits=True)
            current = ros.trajectory_after(
                current, predicate=lambda m: m.v_max <= LIMITS["v_max"]).trajectory_id
            ros.publish_pois(POIS)
            ros.trajectory_after(current)
            self.planner_modified = False
        if not self.tracker_alive():
            # an ArduCopter that flew before is still GUIDED, armed and airborne (GUID_TIMEOUT
            # or on_exit hold): a tracker without auto_start joins it; PX4 left OFFBOARD (or
            # landed) and needs one that takes over
            rejoin = self.tracker is not None and self.vehicle.rejoins_without_auto_start
            self.start_tracker(auto_start=not rejoin,
                               url=(self.vehicle.alternate_url or None) if rejoin else None)

        def tracking_latest(state) -> bool:
            return (stamp(state) > asked and state.phase_name == "tracking"
                    and state.trajectory_id == ros.trajectories[-1][1].trajectory_id)

        tracking = ros.wait_state(tracking_latest, START_TIMEOUT[self.vehicle.name] + 30.0,
                                  "tracking the latest trajectory (restored for this test)")
        self.tracking_since = stamp(tracking)

    def kill_tracker(self) -> float:
        """SIGKILL the tracker; the time it died (s since the epoch)."""
        self.tracker.process.send_signal(signal.SIGKILL)
        self.tracker.wait(10.0)
        return time.time()

    def start_planner(self):
        path = self.scratch / "problem.yaml"
        save_problem(problem(POIS), path)
        command = [executable("planner_node"), "--ros-args", "-p", f"problem_file:={path}",
                   "-p", f"altitude:={ALTITUDE}", "-p", "planning_budget_s:=3.0"]
        for key, value in LIMITS.items():
            command += ["-p", f"{key}:={value}"]
        self.planner = PythonChild.from_command(command, env=child_env()).start()

    def start_tracker(self, *, auto_start: bool, url: str | None = None, **extra):
        parameters = {"mavlink_url": url or self.vehicle.mavlink_url, "auto_start": auto_start,
                      # the autopilot is left to auto-detection (the default), as a user would
                      "takeoff_altitude": ALTITUDE,
                      "on_exit": "hold" if self.vehicle.autopilot == "ardupilot" else "land",
                      **self.vehicle.tracker_parameters, **extra}
        command = [executable("tracker_node"), "--ros-args"]
        for key, value in parameters.items():
            value = str(value).lower() if isinstance(value, bool) else value
            command += ["-p", f"{key}:={value}"]
        self.tracker = PythonChild.from_command(command, env=child_env()).start()
        return self.tracker

    def describe(self) -> str:
        parts = [f"vehicle alive {self.vehicle.alive()}:\n{self.vehicle.log_tail(15)}"]
        if self.tracker is not None:
            parts.append("tracker: " + self.tracker.describe())
        return "\n".join(parts)

    def positions(self, since, until=math.inf):
        return [(s.time, enu(s.values), np.array(s.values[3:6]))
                for s in self.observer.of("position", since, until)]

    def horizontal_errors(self, since, until):
        errors = []
        for t, position, _ in self.positions(since, until):
            reference = self.ros.reference(t)
            if reference is not None:
                errors.append(float(np.hypot(*(position - reference)[:2])))
        return np.array(errors)

    def speed(self) -> float:
        sample = self.observer.last("position")
        return float(np.hypot(sample.values[3], sample.values[4])) if sample else math.nan

    def modes(self, since, until=math.inf):
        return [s.values[0] for s in self.observer.of("heartbeat", since, until)]


@pytest.fixture(scope="module")
def module_context():
    yield from rclpy_context()


@pytest.fixture(scope="module", params=backend_params())
def flight(request, tmp_path_factory, module_context):
    launcher = BACKENDS[request.param][0]
    scratch = tmp_path_factory.mktemp(f"tracker_{request.param}")
    with launcher(scratch) as vehicle, Observer(vehicle.observer_url) as observer:
        ros = RosSide(module_context)
        session = Flight(vehicle, observer, ros, scratch)
        try:
            session.start_planner()
            started = time.time()
            session.start_tracker(auto_start=True)
            first = ros.wait_state(lambda s: s.phase_name == "tracking",
                                   START_TIMEOUT[vehicle.name], "phase tracking after auto start")
            session.metrics["start_to_tracking_s"] = round(time.time() - started, 1)
            session.first_tracking = first
            session.tracking_since = stamp(first)
            yield session
        finally:
            for child in (session.tracker, session.planner):
                if child is not None:
                    child.stop()
            ros.close()
            print(f"\n{request.param} metrics: {session.metrics}")


@pytest.fixture
def tracking(flight):
    """The session with the vehicle tracking the latest trajectory (see Flight.ensure_tracking)."""
    flight.ensure_tracking()
    return flight


def phases(flight, since=0.0):
    return [s.phase_name for s in list(flight.ros.states)
            if s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 >= since]


def stamp(message) -> float:
    return message.header.stamp.sec + message.header.stamp.nanosec * 1e-9


# ------------------------------------------------------------------------------------- tests


def test_auto_start_takes_off_and_joins(flight):
    # the module's fixture started the tracker with auto_start and waited for `tracking`
    vehicle, ros = flight.vehicle, flight.ros
    tracking = flight.first_tracking
    seen = phases(flight)
    assert seen.index("taking_off") < seen.index("joining") < seen.index("tracking"), seen
    assert tracking.autopilot == vehicle.autopilot and tracking.mode == vehicle.guided_mode
    assert tracking.armed and tracking.link_up
    commands = {s.last_command for s in ros.states}
    assert "COMPONENT_ARM_DISARM: ACCEPTED" in commands and "DO_SET_MODE: ACCEPTED" in commands
    if vehicle.autopilot == "ardupilot":
        assert "NAV_TAKEOFF: ACCEPTED" in commands
    # the autopilot's limits, read from it and published latched
    limits = wait_for(lambda: ros.limits[-1] if ros.limits else None, 10.0,
                      what="vehicle_limits")
    assert limits.autopilot == vehicle.autopilot
    assert (limits.v_max, limits.a_max) == pytest.approx(vehicle.limits)
    assert limits.lean_angle_max > 0 and limits.j_max > 0
    # the altitude was reached and held: the observer saw the vehicle at ALTITUDE when it
    # began tracking
    around = flight.positions(stamp(tracking) - 0.5, stamp(tracking) + 0.5)
    assert around and all(p[2] == pytest.approx(ALTITUDE, abs=1.0) for _, p, _ in around)


def test_one_loop_is_tracked_within_one_metre(tracking):
    flight = tracking
    ros, observer = flight.ros, flight.observer
    trajectory = ros.trajectories[-1][1]
    start = flight.tracking_since
    end = start + trajectory.period
    wait_for(lambda: time.time() > end + 0.5, trajectory.period + 30.0, what="one whole loop")
    left = [(s.phase_name, s.message) for s in list(ros.states)
            if stamp(s) >= start and s.phase_name != "tracking"]
    assert not left, left[:5]
    errors = flight.horizontal_errors(start, end)
    assert errors.size > 10 * trajectory.period, "too few observer positions"
    rms = float(np.sqrt(np.mean(errors**2)))
    worst = flight.positions(start, end)[int(np.argmax(errors))][0] - start
    flight.metrics.update(loop_rms_m=round(rms, 3), loop_max_m=round(float(errors.max()), 3),
                          loop_max_at_s=round(worst, 2), loop_period_s=trajectory.period)
    assert rms <= LOOP_RMS[flight.vehicle.name], f"horizontal RMS {rms:.3f} m over one loop"
    # the tracker's own tracking_error says the same (it measures against the same reference)
    reported = np.array([m.horizontal for m in list(ros.errors) if start <= stamp(m) <= end])
    assert reported.size > 10 * trajectory.period
    reported_rms = float(np.sqrt(np.mean(reported**2)))
    flight.metrics["reported_rms_m"] = round(reported_rms, 3)
    assert reported_rms == pytest.approx(rms, abs=0.2)
    positions = np.array([p for _, p, _ in flight.positions(start, end)])
    for x, y, _ in POIS:
        distance = np.hypot(positions[:, 0] - x, positions[:, 1] - y).min()
        assert distance <= RADIUS, f"POI at ({x}, {y}) not entered: closest {distance:.2f} m"
    if flight.vehicle.autopilot == "ardupilot":
        # the echo is ArduCopter's target after its input shaping: the kind the tracker sent
        # (position + velocity + acceleration) and close to the setpoints just sent
        echoes = observer.of("target", start, end)
        assert len(echoes) > 5 * trajectory.period
        assert {e.values[0] for e in echoes} <= {3072, 2048}
        sent = [(stamp(m), np.array([m.pose.position.x, m.pose.position.y,
                                     m.pose.position.z])) for m in list(ros.setpoints)]
        times = np.array([t for t, _ in sent])
        distances = []
        for echo in echoes:
            position = enu(echo.values[1:])
            window = np.flatnonzero((times > echo.time - 0.5) & (times <= echo.time + 0.01))
            distances.append(min((np.linalg.norm(sent[k][1] - position) for k in window),
                                 default=math.inf))
        distances = np.array(distances)
        flight.metrics["echo_distance_median_m"] = round(float(np.median(distances)), 3)
        assert np.mean(distances < 0.5) >= 0.9, np.percentile(distances, [50, 90, 99])
    else:
        modes = flight.modes(start, end)
        assert modes and all((m >> 16) & 0xFF == 6 for m in modes), "OFFBOARD not held"


def test_replan_is_flown_without_a_jump(tracking):
    flight = tracking
    ros = flight.ros
    from ftop_ros.conversions import time_to_ns

    current = ros.trajectories[-1][1].trajectory_id
    ros.publish_pois(REPLANNED)
    new = ros.trajectory_after(current)
    switch = time_to_ns(new.start_stamp) * 1e-9
    assert new.transition_duration > 0 and switch > time.time() - 1.0
    end = switch + new.transition_duration + 4.0
    wait_for(lambda: time.time() > end, end - time.time() + 30.0, what="the replan flown")
    states = [s for s in ros.states if switch - 3.0 <= stamp(s) <= end]
    assert {s.phase_name for s in states} == {"tracking"}, [s.message for s in states]
    assert any(s.trajectory_id == new.trajectory_id for s in states)
    # setpoints across the switch: steps no longer than flying at v_max between them allows
    setpoints = [m for m in list(ros.setpoints) if switch - 3.0 <= stamp(m) <= end]
    times = np.array([stamp(m) for m in setpoints])
    points = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z]
                       for m in setpoints])
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    allowed = LIMITS["v_max"] * np.diff(times) * 1.1 + 0.02
    worst = int(np.argmax(steps - allowed))
    assert np.all(steps <= allowed), (
        f"setpoint jump of {steps[worst]:.3f} m in {np.diff(times)[worst]:.3f} s")
    errors = flight.horizontal_errors(switch - 3.0, end)
    rms = float(np.sqrt(np.mean(errors**2)))
    flight.metrics["replan_rms_m"] = round(rms, 3)
    # through the switch and the transition as on the loop (PX4: acceleration_feedforward
    # auto makes up for its velocity loop's D term, SIH's drag and the tilt's lag)
    assert rms <= REPLAN_RMS[flight.vehicle.name], rms


def test_killed_tracker_stops_or_fails_safe(tracking):
    flight = tracking
    vehicle = flight.vehicle
    killed = flight.kill_tracker()
    if vehicle.kill_effect == "stops":
        # ArduCopter: GUID_TIMEOUT (3 s) zeroes the velocity target: it stops, in GUIDED
        wait_for(lambda: all(np.hypot(v[0], v[1]) < 0.3 for _, _, v in
                             flight.positions(time.time() - 1.0)) and time.time() > killed + 3,
                 20.0, what="the vehicle stopped after GUID_TIMEOUT")
        modes = flight.modes(killed)
        assert modes and all(m == 4 for m in modes), "ArduCopter left GUIDED"
        flight.metrics["stopped_after_s"] = round(time.time() - killed, 1)
    else:
        # PX4: without setpoints for COM_OF_LOSS_T (1 s) it leaves OFFBOARD (failsafe)
        mode = wait_for(lambda: next((m for m in flight.modes(killed)
                                      if (m >> 16) & 0xFF != 6), None), 10.0,
                        what="PX4 leaving OFFBOARD")
        flight.metrics["failsafe_after_s"] = round(time.time() - killed, 1)
        from ftop_core.mavlink.protocol import px4_mode_name

        flight.metrics["failsafe_mode"] = px4_mode_name(mode)
    assert flight.vehicle.alive()


def test_restarted_tracker_rejoins(flight):
    vehicle, ros = flight.vehicle, flight.ros
    if flight.tracker_alive():  # alone or in another order: kill it here
        flight.ensure_tracking()
        killed = flight.kill_tracker()
        if vehicle.kill_effect == "stops":  # GUID_TIMEOUT (3 s): the vehicle stops
            wait_for(lambda: time.time() > killed + 3.0 and flight.speed() < 0.3, 20.0,
                     what="the vehicle stopped after GUID_TIMEOUT")
        else:
            wait_for(lambda: any((m >> 16) & 0xFF != 6 for m in flight.modes(killed)), 10.0,
                     what="PX4 leaving OFFBOARD")
    restarted = time.time()
    if vehicle.rejoins_without_auto_start:
        # still GUIDED, armed, airborne: a tracker without auto_start joins from where it is
        flight.start_tracker(auto_start=False, url=vehicle.alternate_url or None)
    else:
        # PX4 left OFFBOARD: only a tracker told to take over (auto_start) commands it again
        flight.start_tracker(auto_start=True)
    tracking = ros.wait_state(lambda s: stamp(s) > restarted and s.phase_name == "tracking",
                              60.0, "tracking again after the restart")
    flight.tracking_since = stamp(tracking)
    seen = phases(flight, since=restarted)
    assert "joining" in seen and "taking_off" not in seen[seen.index("joining"):], seen
    if vehicle.rejoins_without_auto_start:
        assert "DO_SET_MODE" not in {s.last_command.split(":")[0] for s in ros.states
                                     if stamp(s) > restarted}
    # the first setpoint after the restart starts where the vehicle was: no jump
    first = next(m for m in list(ros.setpoints) if stamp(m) > restarted)
    positions = flight.positions(stamp(first) - 0.2, stamp(first) + 0.2)
    position = np.array([first.pose.position.x, first.pose.position.y, first.pose.position.z])
    assert positions and min(np.linalg.norm(p - position) for _, p, _ in positions) < 1.0
    wait_for(lambda: time.time() > stamp(tracking) + 5.0, 20.0, what="5 s of tracking")
    errors = flight.horizontal_errors(stamp(tracking), stamp(tracking) + 5.0)
    flight.metrics["rejoin_rms_m"] = round(float(np.sqrt(np.mean(errors**2))), 3)
    # right after an approach: the drag estimate starts again from nothing on the new link
    assert np.sqrt(np.mean(errors**2)) <= 1.0


def test_plan_above_the_speed_limit_is_refused(tracking):
    flight = tracking
    vehicle, ros = flight.vehicle, flight.ros
    flight.planner_modified = True
    ros.set_planner(use_vehicle_limits=False)
    v_max, a_max = vehicle.limits[0] + 2.0, vehicle.limits[1] + 2.0
    current = ros.trajectories[-1][1].trajectory_id
    asked = time.time()
    ros.set_planner(v_max=v_max, a_max=a_max, j_max=0.0)
    ros.publish_pois(WIDE, radius=10.0)
    fast = ros.trajectory_after(current, predicate=lambda m: m.v_max == v_max and any(
        p.x > 80 for s in m.segments for p in s.control_points))
    refused = ros.wait_state(
        lambda s: stamp(s) > asked and s.phase_name == "refused"
        and f"trajectory {fast.trajectory_id} refused" in s.last_error,
        30.0, "the fast plan refused")
    # what the trajectory really uses, by dense sampling (the planner may cruise some links
    # below v_max, so the speed need not exceed the autopilot's limit while the acceleration does)
    from ftop_ros.conversions import trajectory_from_msg

    trajectory = trajectory_from_msg(fast)
    sample = trajectory.sample(np.linspace(
        0.0, trajectory.transition_duration + trajectory.period, 40_000))
    used = {"speed": np.linalg.norm(sample.velocity[:, :2], axis=1).max(),
            "acceleration": np.linalg.norm(sample.acceleration[:, :2], axis=1).max()}
    parameters = {"speed": ("WP_SPD", "MPC_XY_VEL_MAX"),
                  "acceleration": ("WP_ACC", "MPC_ACC_HOR_MAX")}
    quantities = list(refused.refused_quantities)
    assert {"speed", "acceleration"} & set(quantities), refused.last_error
    for quantity, limit in zip(("speed", "acceleration"), vehicle.limits, strict=True):
        exceeds = used[quantity] > limit * 1.01
        if used[quantity] < limit * 0.99 or exceeds:  # away from the tolerance band
            assert (quantity in quantities) == exceeds, (quantity, used, refused.last_error)
        if quantity in quantities:
            index = quantities.index(quantity)
            assert refused.refused_values[index] == pytest.approx(used[quantity], rel=1e-3)
            assert refused.refused_limits[index] == pytest.approx(limit)
            parameter = parameters[quantity][vehicle.autopilot != "ardupilot"]
            assert parameter in refused.last_error and "exceeds" in refused.last_error
    flight.metrics["refused"] = refused.last_error[:200]
    # the vehicle holds (still in the guided mode)
    wait_for(lambda: flight.speed() < 0.5, 20.0, what="the vehicle holding")
    assert refused.mode == vehicle.guided_mode


def test_planner_with_vehicle_limits_plans_within_them(tracking):
    flight = tracking
    ros, vehicle = flight.ros, flight.vehicle
    flight.planner_modified = True
    current = ros.trajectories[-1][1].trajectory_id
    asked = time.time()
    # asked for more than the autopilot allows, over far-apart POIs: planned within its limits
    ros.set_planner(v_max=vehicle.limits[0] + 2.0, a_max=vehicle.limits[1] + 2.0, j_max=0.0,
                    use_vehicle_limits=True)
    ros.publish_pois(WIDE, radius=10.0)
    within = ros.trajectory_after(current, predicate=lambda m: m.v_max <= vehicle.limits[0] and any(
        p.x > 80 for s in m.segments for p in s.control_points))
    assert within.v_max <= vehicle.limits[0] and within.a_max <= vehicle.limits[1] + 1e-9
    ros.wait_state(lambda s: stamp(s) > asked and s.phase_name == "tracking", 90.0,
                   "tracking the plan within the vehicle's limits")


def test_sigterm_runs_on_exit_and_exits_zero(tracking):
    flight = tracking
    vehicle = flight.vehicle
    asked = time.time()
    flight.tracker.process.send_signal(signal.SIGTERM)
    code = flight.tracker.wait(30.0)
    assert code == 0, flight.describe()
    if vehicle.autopilot == "ardupilot":
        # on_exit hold: GUIDED with a position-only target (velocity and acceleration ignored)
        echo = wait_for(lambda: next((e for e in flight.observer.of("target", asked)
                                      if e.values[0] & 0b111000 == 0b111000), None), 10.0,
                        what="a position-only target echo")
        assert all(m == 4 for m in flight.modes(asked))
        assert echo is not None
    else:
        # on_exit land: AUTO.LAND (the observer hears it with the next HEARTBEAT)
        wait_for(lambda: any((m >> 16) & 0xFF == 4 and (m >> 24) & 0xFF == 6
                             for m in flight.modes(asked)), 5.0, what="PX4 in AUTO.LAND")
    flight.metrics["exit_s"] = round(time.time() - asked, 1)
