"""planner_node end to end: the installed entry point in a subprocess, driven from this process.

Real rclpy and Fast DDS on both sides (no mocks): POIs in, trajectories out, parameters and
their precedence, vehicle limits, the replan service, continuity and the timing contract of
replanned trajectories, sim time, bad inputs and files, progress and cancellation while planning
80 POIs, a stream of inputs faster than planning, configuration errors, and a clean exit on
SIGINT/SIGTERM. Every test passes alone and in any order: tests that change a node's state
start a node of their own; module-wide nodes serve only tests that leave them as they were.
The published bound is checked against a brute-force Kalman filter (tests/planner_checks.py).
"""

from __future__ import annotations

import itertools
import math
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from planner_checks import brute_force_peaks, loop_positions
from planner_client import (
    _NAMESPACES,
    DISCOVERY_TIMEOUT,
    PAPER_80,
    PLAN_TIMEOUT,
    TOLERANCE,
    Client,
    planner_executable,
    poi_array,
    rclpy_context,
    request_number,
    stamp_ns,
    start_planner,
)
from ros_helpers import child_env

from ftop_core.evaluation.scenario import paper_scenario
from ftop_core.planning.problem import Problem, Vehicle, save_problem


@pytest.fixture(scope="module")
def module_context():
    yield from rclpy_context()


GRAVITY = 9.80665


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Problem files: six paper POIs; the same with a slower vehicle (v_max 12, a_max 9)."""
    folder = tmp_path_factory.mktemp("planner")
    six = paper_scenario(6, seed=1)
    save_problem(six, folder / "six.yaml")
    slow = Problem(six.pois, Vehicle(v_max=12.0, a_max=9.0, altitude=25.0), 1.0)
    save_problem(slow, folder / "slow.yaml")
    (folder / "deep.yaml").write_text("pois: " + "[" * 3000 + "]" * 3000 + "\n")
    anchors = ['&a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    anchors += [f"&a{i} [" + ",".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, 10)]
    (folder / "laughs.yaml").write_text(
        "sampling: {rate_hz: 1.0}\nvehicle: {v_max: 16.0, a_max: 17.3, altitude: 20.0}\n"
        "pois:\n  - {id: p0, position: [0, 0, 20], radius: 1, process_noise: 1, "
        "measurement_noise: 1}\n  - {id: p1, position: [" + ", ".join(anchors) + "], radius: 1,"
        " process_noise: 1, measurement_noise: 1}\n"
    )
    return {"six": (six, folder / "six.yaml"), "slow": (slow, folder / "slow.yaml"),
            "deep": folder / "deep.yaml", "laughs": folder / "laughs.yaml"}


@pytest.fixture
def fresh(module_context):
    """Start a planner of this test's own (own namespace) and a client for it."""
    started = []

    def start(*parameters: str, sim_time_start: float | None = None, **kwargs):
        namespace = f"/t{next(_NAMESPACES)}"
        client = Client(module_context, namespace, sim_time_start=sim_time_start)
        if sim_time_start is not None:  # the clock runs before the node starts
            for _ in range(5):
                client.spin(0.01)
        child = start_planner(*parameters, namespace=namespace, **kwargs)
        started.append((child, client))
        return child, client

    yield start
    for child, client in started:
        client.close()
        child.stop()


def _module_planner(module_context, *parameters: str):
    namespace = f"/m{next(_NAMESPACES)}"
    child = start_planner(*parameters, namespace=namespace)
    client = Client(module_context, namespace)
    return child, client


@pytest.fixture(scope="module")
def startup(module_context, files):
    """A planner of the six-POI file; tests only read what it published at start-up."""
    child, client = _module_planner(module_context, f"problem_file:={files['six'][1]}")
    yield child, client
    client.close()
    child.stop()


@pytest.fixture(scope="module")
def rejecting(module_context, files):
    """A planner started with an integer v_max (10); its tests are all rejected changes."""
    child, client = _module_planner(module_context, f"problem_file:={files['six'][1]}",
                                    "v_max:=10")
    yield child, client
    client.close()
    child.stop()


def check_optimiser_guarantees(message, problem, v_max, a_max):
    """Limits, a whole number of samples, a closed loop, and the bound = a brute-force filter."""
    from ftop_ros.conversions import trajectory_from_msg

    loop = trajectory_from_msg(message).loop
    samples = loop.sample(np.linspace(0.0, loop.period, 20001))
    assert np.linalg.norm(samples.velocity, axis=1).max() <= v_max * (1 + TOLERANCE)
    assert np.linalg.norm(samples.acceleration, axis=1).max() <= a_max * (1 + TOLERANCE)
    # The message evaluated independently (TrajectorySegment.msg, scipy) is the same curve.
    np.testing.assert_allclose(loop_positions(message, samples.t[::50]),
                               samples.position[::50], atol=1e-6)
    loop_samples = message.period * message.sampling_rate
    assert loop_samples == pytest.approx(round(loop_samples), abs=1e-6)
    ends = loop.sample([0.0, loop.period * (1 - 1e-12)])
    np.testing.assert_allclose(ends.position[0], ends.position[1], atol=1e-6)
    np.testing.assert_allclose(ends.velocity[0], ends.velocity[1], atol=1e-5)
    assert sorted(message.visit_order) == sorted(problem.ids) == sorted(message.poi_ids)
    peaks, fewest = brute_force_peaks(message, problem)
    np.testing.assert_allclose(np.array(message.peak_variance), peaks, rtol=1e-6)
    assert list(message.observations) == [int(d) for d in fewest]
    assert all(d >= 1 for d in message.observations)
    assert message.max_variance == pytest.approx(max(message.peak_variance))


def check_continuity(old_message, new_message, budget_s: float):
    """The switch continues the old trajectory (p, v, a), the join too, the contract holds."""
    from ftop_ros.conversions import time_to_ns, trajectory_from_msg

    old, new = trajectory_from_msg(old_message), trajectory_from_msg(new_message)
    switch = (time_to_ns(new_message.start_stamp) - time_to_ns(old_message.start_stamp)) / 1e9
    # 0 when the old one had not started yet: both then leave the same state at the same time.
    assert switch >= 0
    before, after = old.sample(switch), new.sample(0.0)
    for name in ("position", "velocity", "acceleration"):
        np.testing.assert_allclose(getattr(after, name), getattr(before, name), atol=1e-6,
                                   err_msg=name)
    # ... and where the transition joins the loop (loop time 0): p, v and a.
    duration = new.transition_duration
    assert duration > 0 and len(new_message.transition) >= 1
    join_before, join_after = new.sample(duration * (1 - 1e-12)), new.sample(duration)
    np.testing.assert_allclose(join_after.position, join_before.position, atol=1e-6)
    np.testing.assert_allclose(join_after.velocity, join_before.velocity, atol=1e-5)
    np.testing.assert_allclose(join_after.acceleration, join_before.acceleration, atol=1e-4)
    # The timing contract (Trajectory.msg): the switch is at least the budget after publication.
    lead = time_to_ns(new_message.start_stamp) - time_to_ns(new_message.header.stamp)
    assert lead >= round(budget_s * 1e9), f"switch only {lead / 1e9} s after publication"


# ----------------------------------------------------------------------------- command line


def test_help_prints_parameters_with_defaults_and_ranges_and_exits_0():
    run = subprocess.run([planner_executable(), "--help"], env=child_env(), capture_output=True,
                         text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    for expected in ("usage: planner_node", "v_max", "[0.1, 100]", "17.3", "use_vehicle_limits",
                     "planning_budget_s", "exact | gka", "exit status"):
        assert expected in run.stdout


@pytest.mark.parametrize(
    ("parameters", "expected"),
    [
        (["v_max:=-1.0"], "v_max: -1.0 is out of range [0.1, 100]"),
        (["a_max:=fast"], "a_max: expected a double, got 'fast'"),
        (["observations_method:=magic"], "observations_method"),
        (["j_max:=0.001"], "j_max: must be 0"),
        (["problem_file:=/nonexistent/problem.yaml"], "cannot read"),
        (["problem_file:={deep}"], "nesting depth"),
    ],
)
def test_invalid_configuration_at_start_up_exits_2_with_a_clear_message(
    files, parameters, expected
):
    command = [planner_executable(), "--ros-args"]
    for parameter in parameters:
        command += ["-p", parameter.format(deep=files["deep"])]
    run = subprocess.run(command, env=child_env(), capture_output=True, text=True, timeout=60)
    assert run.returncode == 2, (run.returncode, run.stdout, run.stderr)
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("planner_node: configuration error"), lines
    assert expected in lines[0]
    assert "Traceback" not in run.stderr + run.stdout


# ---------------------------------------------------------------------------------- outputs


def test_start_up_plan_reaches_a_late_subscriber(startup, files):
    _, client = startup
    problem, _ = files["six"]
    first = client.wait(lambda: next((t for t in client.trajectories if t.trajectory_id == 1),
                                     None), PLAN_TIMEOUT, "trajectory 1")
    assert first.header.frame_id == "map"
    assert first.transition_duration == 0.0 and not first.transition
    assert first.start_stamp == first.header.stamp  # a first trajectory starts when published
    check_optimiser_guarantees(first, problem, 16.0, 17.3)
    status = client.status(lambda s: s.state == s.STATE_OK and s.trajectory_id == 1,
                           PLAN_TIMEOUT, "an ok status")
    assert status.loop_time == first.period and status.source == "start-up"
    assert status.worst_bound == pytest.approx(first.max_variance)
    assert status.planning_time > 0
    # Nothing was set: every limit comes from the file (which holds the defaults' values).
    assert (status.v_max, status.a_max, status.altitude) == (16.0, 17.3, 20.0)
    assert {status.v_max_source, status.a_max_source, status.j_max_source,
            status.altitude_source, status.sampling_rate_source} == {"file"}
    assert status.cruise_speed == pytest.approx(16.0) and not status.slower_cruise
    client.wait(lambda: client.paths and client.markers, DISCOVERY_TIMEOUT, "path and markers")
    assert len(client.paths[-1].poses) >= first.period / 0.5
    discs = [m for m in client.markers[-1].markers if m.ns == "poi_regions"]
    assert len(discs) == len(problem.pois)


# --------------------------------------------------------------------------------- replans


def test_new_pois_and_new_noise_replan_continuously(fresh, files):
    _, client = fresh(f"problem_file:={files['six'][1]}", "planning_budget_s:=1.0")
    previous = client.latest_trajectory()
    other = paper_scenario(5, seed=7)
    client.publish_pois(poi_array(other, stamp_ns=111))
    moved = client.trajectory_after(previous.trajectory_id)
    assert moved.trajectory_id == previous.trajectory_id + 1  # no gaps
    assert sorted(moved.poi_ids) == sorted(other.ids)
    check_optimiser_guarantees(moved, other, 16.0, 17.3)
    check_continuity(previous, moved, 1.0)
    queued = client.status(lambda s: stamp_ns(s.input_stamp) == 111, DISCOVERY_TIMEOUT,
                           "the PoiArray's status")
    assert queued.source == "pois" and queued.request_id >= 2
    ok = client.ok_for(queued.request_id)
    assert ok.trajectory_id == moved.trajectory_id

    # Same POIs, new noise values: a replan with other observations/bounds.
    noisier = paper_scenario(5, seed=7, measurement_noise=4.0)
    client.publish_pois(poi_array(noisier, stamp_ns=222))
    renoised = client.trajectory_after(moved.trajectory_id)
    check_optimiser_guarantees(renoised, noisier, 16.0, 17.3)
    assert renoised.max_variance < moved.max_variance
    check_continuity(moved, renoised, 1.0)


def test_parameter_change_replans_within_the_new_limits(fresh, files):
    _, client = fresh(f"problem_file:={files['six'][1]}", "planning_budget_s:=1.0")
    previous = client.latest_trajectory()
    results = client.set(v_max=10)  # an integer, as `ros2 param set` sends `10`
    assert results[0].successful, results[0].reason
    assert client.get("v_max")[0].double_value == 10.0
    slower = client.trajectory_after(previous.trajectory_id)
    assert slower.v_max == 10.0
    check_optimiser_guarantees(slower, files["six"][0], 10.0, 17.3)
    check_continuity(previous, slower, 1.0)
    # The transition starts at up to 16 m/s: it may use the old limit, never more.
    from ftop_ros.conversions import trajectory_from_msg

    transition = trajectory_from_msg(slower)
    taus = np.linspace(0.0, transition.transition_duration, 2000)
    assert np.linalg.norm(transition.sample(taus).velocity, axis=1).max() <= 16.0 * (1 + TOLERANCE)
    status = client.status(lambda s: s.state == s.STATE_OK and s.trajectory_id ==
                           slower.trajectory_id, PLAN_TIMEOUT, "the ok status")
    assert (status.v_max, status.v_max_source) == (10.0, "parameter")
    assert status.a_max_source == "file"


def test_replan_service_answers_with_the_request_and_publishes(fresh, files):
    _, client = fresh(f"problem_file:={files['six'][1]}", "planning_budget_s:=1.0")
    previous = client.latest_trajectory()
    response = client.call_replan()
    assert response.success, response.message
    ok = client.ok_for(request_number(response))
    assert ok.source == "replan" and ok.request_id == request_number(response)
    fresh_trajectory = client.trajectory_after(previous.trajectory_id)
    assert fresh_trajectory.trajectory_id == ok.trajectory_id
    check_continuity(previous, fresh_trajectory, 1.0)


def test_limits_come_from_the_file_unless_set_and_the_status_says_so(fresh, files):
    slow, path = files["slow"]
    _, client = fresh(f"problem_file:={path}", "j_max:=0.0")
    first = client.latest_trajectory()
    assert (first.v_max, first.a_max) == (12.0, 9.0)  # the file's, not the larger defaults
    check_optimiser_guarantees(first, slow, 12.0, 9.0)
    status = client.status(lambda s: s.state == s.STATE_OK, PLAN_TIMEOUT, "ok")
    assert (status.v_max_source, status.a_max_source, status.altitude_source) == (
        "file", "file", "file")
    assert status.altitude == 25.0 and status.j_max_source == "parameter"
    assert client.set(a_max=8.0)[0].successful
    lower = client.trajectory_after(first.trajectory_id)
    assert (lower.v_max, lower.a_max) == (12.0, 8.0)
    status = client.status(lambda s: s.state == s.STATE_OK and s.trajectory_id ==
                           lower.trajectory_id, PLAN_TIMEOUT, "ok")
    assert (status.v_max_source, status.a_max_source) == ("file", "parameter")


def test_the_slower_cruise_fallback_is_reported_on_status_and_logged(fresh, tmp_path):
    from ftop_core.planning.problem import Poi

    # A 2 m disc cannot be entered at 12 m/s and left again: links are flown slower.
    small = Problem((Poi("small", (0.0, 0.0, 20.0), 2.0, 0.5, 40.0),
                     Poi("b", (80.0, 0.0, 20.0), 10.0, 0.5, 40.0),
                     Poi("c", (40.0, 60.0, 20.0), 10.0, 0.5, 40.0)),
                    Vehicle(v_max=12.0, a_max=17.3, altitude=20.0), 1.0)
    save_problem(small, tmp_path / "small.yaml")
    planner, client = fresh(f"problem_file:={tmp_path / 'small.yaml'}")
    status = client.status(lambda s: s.state == s.STATE_OK, PLAN_TIMEOUT, "ok")
    # per link: only the links into and out of the small disc are slowed
    assert status.slower_cruise and status.slowest_link_speed < status.cruise_speed <= 12.0
    assert "'small'" in status.slower_cruise_reason and "slower cruise" in status.message
    trajectory = client.latest_trajectory()
    speeds = [math.hypot(s.velocity.x, s.velocity.y) for s in trajectory.segments
              if s.type == s.TYPE_LINE]
    assert min(speeds) == pytest.approx(status.slowest_link_speed)
    assert max(speeds) == pytest.approx(status.cruise_speed)
    planner.wait_for_line(lambda line: "WARN" in line and "slower cruise" in line,
                          DISCOVERY_TIMEOUT)


def test_vehicle_limits_cap_the_plan_and_are_reported(fresh, files):
    from ftop_msgs.msg import VehicleLimits

    problem, path = files["six"]
    _, client = fresh(f"problem_file:={path}")
    first = client.latest_trajectory()
    # v_max 8 m/s, lean angle 0.5 rad (a <= g tan 0.5 = 5.36 m/s^2), a_max unknown (0).
    client.limits.publish(VehicleLimits(autopilot="ardupilot", v_max=8.0, a_max=0.0,
                                        lean_angle_max=0.5, j_max=0.0))
    capped = client.trajectory_after(first.trajectory_id)
    lean_a = GRAVITY * math.tan(0.5)
    assert capped.v_max == 8.0 and capped.a_max == pytest.approx(lean_a)
    check_optimiser_guarantees(capped, problem, 8.0, lean_a)
    status = client.status(lambda s: s.state == s.STATE_OK and s.trajectory_id ==
                           capped.trajectory_id, PLAN_TIMEOUT, "ok")
    assert (status.v_max_source, status.a_max_source) == ("vehicle", "vehicle")
    assert status.j_max_source == "file" and status.source == "vehicle_limits"
    assert "lean_angle_max" in status.message
    # Off: the node's own limits again (a replan).
    assert client.set(use_vehicle_limits=False)[0].successful
    own = client.trajectory_after(capped.trajectory_id)
    assert (own.v_max, own.a_max) == (16.0, 17.3)


def test_vehicle_limits_above_the_plans_limits_do_not_replan(fresh, files):
    from ftop_msgs.msg import VehicleLimits

    _, path = files["six"]
    _, client = fresh(f"problem_file:={path}")
    first = client.latest_trajectory()
    # every cap above the file's limits (16 m/s, 17.3 m/s^2): nothing changes, nothing replans
    client.limits.publish(VehicleLimits(autopilot="ardupilot", v_max=30.0, a_max=40.0,
                                        lean_angle_max=1.2, j_max=0.0))
    status = client.status(lambda s: s.source == "vehicle_limits" and s.state == s.STATE_OK,
                           PLAN_TIMEOUT, "the vehicle_limits request answered")
    assert "stands" in status.message and status.trajectory_id == first.trajectory_id
    assert client.latest_trajectory().trajectory_id == first.trajectory_id


def test_use_sim_time_puts_every_stamp_on_the_simulated_clock(fresh, files):
    start = 1000.0  # s of sim time, far from wall time (~1.7e9 s)
    _, client = fresh(f"problem_file:={files['six'][1]}", "use_sim_time:=true",
                      "planning_budget_s:=1.0", sim_time_start=start)
    first = client.latest_trajectory()
    sim_window = (start * 1e9, client.sim_now_ns() + 1e9)
    for stamp in (first.header.stamp, first.start_stamp):
        assert sim_window[0] <= stamp_ns(stamp) <= sim_window[1]
    status = client.status(lambda s: s.state == s.STATE_OK, PLAN_TIMEOUT, "ok")
    assert sim_window[0] <= stamp_ns(status.header.stamp) <= client.sim_now_ns() + 1e9
    client.wait(lambda: client.paths, DISCOVERY_TIMEOUT, "a path")
    assert stamp_ns(client.paths[-1].poses[0].header.stamp) == stamp_ns(first.start_stamp)
    response = client.call_replan()
    replanned = client.trajectory_after(first.trajectory_id)
    assert request_number(response) > 0
    check_continuity(first, replanned, 1.0)  # the contract, in sim time
    assert stamp_ns(replanned.header.stamp) <= client.sim_now_ns() + 1e9


# ----------------------------------------------------------------------------- bad inputs


@pytest.mark.parametrize(
    ("values", "reason"),
    [
        ({"v_max": "fast"}, "type"),
        ({"v_max": -1.0}, "range"),
        ({"a_max": math.nan}, ""),
        ({"j_max": True}, "type"),
        ({"j_max": 0.001}, "j_max"),
        ({"observations_method": "magic"}, "observations"),
        ({"problem_file": "/nonexistent/problem.yaml"}, "cannot read"),
        ({"problem_file": "/dev/zero"}, "not a regular file"),
        ({"frame_id": "odom"}, "read-only"),
        ({"tour_seed": 1.5}, "type"),
    ],
)
def test_invalid_parameters_are_rejected_with_a_reason(rejecting, values, reason):
    planner, client = rejecting
    latest = client.latest_trajectory().trajectory_id
    result = client.set(**values)[0]
    assert not result.successful
    assert reason.lower() in result.reason.lower(), result.reason
    assert planner.alive(), planner.describe()
    assert client.get("v_max")[0].double_value == 10.0  # the start-up integer, as a double
    assert max(t.trajectory_id for t in client.trajectories) == latest


def test_invalid_parameter_value_types_are_answered_not_fatal(rejecting):
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterValue

    planner, client = rejecting
    bad = [ParameterMsg(name="v_max", value=ParameterValue(type=200, double_value=3.0)),
           ParameterMsg(name="v_max", value=ParameterValue(type=255)),
           ParameterMsg(name="", value=ParameterValue(type=3, double_value=1.0)),
           ParameterMsg(name="no_such_parameter", value=ParameterValue(type=3))]
    results = client.set_raw(bad)
    answers = [(r.successful, r.reason) for r in results]
    assert len(results) == len(bad) and not any(r.successful for r in results), answers
    assert "invalid ParameterValue" in results[0].reason
    assert planner.alive(), planner.describe()
    assert client.get("v_max")[0].double_value == 10.0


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
    if kind == "too_many":
        many = [PointOfInterest(id=f"q{k}", position=Point(x=30.0 * k, y=0.0, z=20.0),
                                radius=10.0, process_noise=0.5, measurement_noise=40.0)
                for k in range(12)]
        return PoiArray(header=good.header, pois=many), "max_pois"
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["empty", "nan", "duplicate", "far", "frame", "too_many"])
def test_bad_pois_fail_matchably_and_keep_the_previous_trajectory(fresh, files, kind):
    planner, client = fresh(f"problem_file:={files['six'][1]}", "max_pois:=10")
    latest = client.latest_trajectory().trajectory_id
    message, reason = _bad(kind)
    message.header.stamp.sec, message.header.stamp.nanosec = 4242, 17
    client.publish_pois(message)
    failed = client.status(
        lambda s: s.state == s.STATE_FAILED and stamp_ns(s.input_stamp) == 4242 * 10**9 + 17,
        DISCOVERY_TIMEOUT, f"a failed status for {kind} POIs",
    )
    assert reason in failed.message, failed.message
    assert failed.request_id > 0 and failed.source == "pois"
    assert failed.trajectory_id == latest  # the previous trajectory stays published
    assert planner.alive(), planner.describe()
    response = client.call_replan()  # still answering, and replans the last good POIs
    assert response.success and request_number(response) > failed.request_id
    replanned = client.trajectory_after(latest)
    assert sorted(replanned.poi_ids) == sorted(files["six"][0].ids)


def test_empty_frame_id_is_taken_as_the_planning_frame_and_logged(fresh, files):
    planner, client = fresh(f"problem_file:={files['six'][1]}")
    latest = client.latest_trajectory().trajectory_id
    message = poi_array(paper_scenario(5, seed=7))
    message.header.frame_id = ""
    client.publish_pois(message)
    client.trajectory_after(latest)
    planner.wait_for_line(lambda line: "empty header.frame_id" in line, DISCOVERY_TIMEOUT)


def test_bad_problem_files_at_run_time_fail_and_the_node_stays_responsive(fresh, files):
    planner, client = fresh(f"problem_file:={files['six'][1]}", "problem_file_timeout_s:=4.0")
    latest = client.latest_trajectory().trajectory_id
    for name, reason in (("laughs", "aliases expanded"), ("deep", "nesting depth")):
        seen = len(client.statuses)
        assert client.set(problem_file=str(files[name]))[0].successful
        # Loading is off the executor: parameters answer meanwhile.
        assert client.get("v_max")[0].double_value == 16.0
        failed = client.status(lambda s: s.state == s.STATE_FAILED, 30.0,
                               f"the {name} file's failure", since=seen)
        assert reason in failed.message and str(files[name]) in failed.message
        assert failed.source == "problem_file" and failed.request_id > 0
        planner.wait_for_line(lambda line, n=name: "problem_file rejected" in line and n in line,
                              DISCOVERY_TIMEOUT)
        assert planner.alive(), planner.describe()
        assert max(t.trajectory_id for t in client.trajectories) == latest
    assert client.set(problem_file=str(files["slow"][1]))[0].successful
    loaded = client.trajectory_after(latest)
    assert loaded.v_max == 12.0


def test_infeasible_limits_fail_and_keep_the_previous_trajectory(fresh, files, tmp_path):
    planner, client = fresh(f"problem_file:={files['six'][1]}")
    latest = client.latest_trajectory().trajectory_id
    seen = len(client.statuses)
    # below the accepted range: refused by the parameter, the node runs on unchanged
    refused = client.set(a_max=0.01)[0]
    assert not refused.successful and "0.1" in refused.reason
    # in range, but a 0.1 m disc cannot be entered at 25 m/s or more (a quarter of v_max, the
    # slowest fallback) and left again with a jerk limit of 0.1 m/s^3: infeasible
    tiny = tmp_path / "tiny.yaml"
    tiny.write_text(
        "sampling: {rate_hz: 1.0}\n"
        "vehicle: {v_max: 100.0, a_max: 100.0, j_max: 0.1, altitude: 20.0}\n"
        "pois:\n"
        "  - {id: a, position: [0, 0, 20], radius: 0.1, process_noise: 0.5, "
        "measurement_noise: 40}\n"
        "  - {id: b, position: [90, 0, 20], radius: 10, process_noise: 0.5, "
        "measurement_noise: 40}\n"
    )
    assert client.set(problem_file=str(tiny))[0].successful
    failed = client.status(lambda s: s.state == s.STATE_FAILED, PLAN_TIMEOUT,
                           "a failed status for infeasible limits", since=seen)
    assert "infeasible" in failed.message and "'a'" in failed.message, failed.message
    assert failed.trajectory_id == latest and failed.j_max == 0.1
    assert planner.alive(), planner.describe()
    assert client.set(problem_file=str(files["six"][1]))[0].successful
    recovered = client.trajectory_after(latest)
    assert recovered.a_max == 17.3


# ------------------------------------------------------------------------ load and lifecycle


def test_inputs_faster_than_planning_still_publish_trajectories(fresh):
    _, client = fresh("planning_budget_s:=0.5")
    client.wait(lambda: client.statuses, DISCOVERY_TIMEOUT, "the idle status")
    sent = []
    began = time.monotonic()
    seed = itertools.count(100)
    next_send = began
    while time.monotonic() - began < 12.0:  # a new POI set every 0.2 s
        if time.monotonic() >= next_send:
            problem = paper_scenario(10, seed=next(seed))
            client.publish_pois(poi_array(problem, stamp_ns=len(sent) + 1))
            sent.append(problem)
            next_send += 0.2
        client.spin(0.02)
    oks = [s for s in client.statuses if s.state == s.STATE_OK]
    times = sorted({s.planning_time for s in oks})
    assert len(client.trajectories) >= 4, (len(client.trajectories), times)
    ids = [t.trajectory_id for t in client.trajectories]
    assert ids == list(range(1, len(ids) + 1))  # one by one, no gaps
    # Each trajectory is for one of the inputs sent (the newest when its plan started).
    sent_ids = [sorted(p.ids) for p in sent]
    assert all(sorted(t.poi_ids) in sent_ids for t in client.trajectories)


@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM])
def test_80_pois_progress_cancellation_and_clean_exit_while_planning(module_context,
                                                                     stop_signal):
    # With the shipped parameter file, as installed (what the launch file passes).
    from ament_index_python.packages import get_package_share_directory

    shipped = Path(get_package_share_directory("ftop_ros")) / "config" / "planner.yaml"
    namespace = f"/big{next(_NAMESPACES)}"
    child = start_planner(f"problem_file:={PAPER_80}", namespace=namespace,
                          params_file=shipped)
    client = None
    try:
        client = Client(module_context, namespace=namespace)
        client.latest_trajectory()  # the start-up plan of 80 POIs
        first = client.call_replan()
        # Progress of the first replan, then a newer request while it runs: it is cancelled.
        client.status(lambda s: s.request_id == request_number(first) and s.stage in (
            "tour", "observations", "regions"), PLAN_TIMEOUT, "progress of the first replan")
        second = client.call_replan()
        assert client.get("v_max")[0].double_value == 16.0  # answers while planning
        superseded, newest = request_number(first), request_number(second)
        assert newest == superseded + 1
        child.wait_for_line(lambda line: f"request {superseded} cancelled" in line,
                            PLAN_TIMEOUT)
        ok = client.status(lambda s: s.state == s.STATE_OK and s.request_id == newest,
                           PLAN_TIMEOUT, "the newest request's ok status")
        assert not any(s.request_id == superseded and s.state == s.STATE_OK
                       for s in client.statuses)
        progress = [s for s in client.statuses if s.state == s.STATE_PLANNING and s.stage
                    not in ("", "queued")]
        assert progress and all(0.0 <= s.fraction <= 1.0 for s in progress)
        assert {s.stage for s in progress} & {"regions", "observations", "tour"}
        assert ok.trajectory_id == 2  # the cancelled plan published nothing
        # A signal while planning: the plan is cancelled and the process exits 0.
        third = request_number(client.call_replan())
        client.status(lambda s: s.request_id == third and s.stage not in ("", "queued"),
                      PLAN_TIMEOUT, "the third replan planning")
        child.process.send_signal(stop_signal)
        assert child.wait(timeout=15.0) == 0, child.describe()
        assert "exception not rethrown" not in child.describe()
    finally:
        if client is not None:
            client.close()
        child.stop()


def test_sigterm_while_idle_exits_0(fresh):
    planner, client = fresh()
    client.status(lambda s: s.state == s.STATE_IDLE, DISCOVERY_TIMEOUT, "the idle status")
    planner.wait_for_line(lambda line: "waiting for POIs" in line, DISCOVERY_TIMEOUT)
    planner.process.send_signal(signal.SIGTERM)
    assert planner.wait(timeout=15.0) == 0, planner.describe()


def test_sorties_publish_the_mission_cycle_and_its_bound(fresh, tmp_path):
    from ftop_core.planning.problem import Endurance
    from ftop_ros.conversions import trajectory_from_msg

    six = paper_scenario(4, seed=3, size=120.0)
    endurance = Endurance(endurance_s=600.0, reserve=0.2, base=(-70.0, -70.0, 0.0),
                          turnaround_s=90.0)
    path = tmp_path / "sorties.yaml"
    save_problem(Problem(six.pois, Vehicle(v_max=10.0, a_max=2.5, altitude=20.0), 1.0,
                         endurance), path)
    _, client = fresh(f"problem_file:={path}")
    message = client.latest_trajectory()
    status = client.status(lambda s: s.state == s.STATE_OK and s.trajectory_id ==
                           message.trajectory_id, PLAN_TIMEOUT, "ok")
    assert message.has_mission and status.sorties
    assert message.period == pytest.approx(status.cycle_period)
    assert message.max_variance == pytest.approx(status.cycle_bound)
    assert status.worst_bound == pytest.approx(status.cycle_bound)
    assert status.cycle_bound > status.continuous_bound == message.continuous_max_variance
    assert message.sortie_time <= 600.0 * 0.8 + 1e-6 and message.loop_passes >= 1
    assert message.sortie_time == pytest.approx(message.turnaround_start)
    assert message.turnaround_duration >= 90.0
    assert message.period == pytest.approx(message.sortie_time + message.turnaround_duration)
    # the turnaround holds the vehicle at rest above the base; the cycle starts there too
    trajectory = trajectory_from_msg(message)
    hover = np.array([-70.0, -70.0, 20.0])
    t = message.turnaround_start + np.linspace(0.0, message.turnaround_duration, 7)
    sample = trajectory.loop.sample(t)
    assert np.allclose(sample.position, hover, atol=1e-9)
    assert np.allclose(sample.velocity, 0.0, atol=1e-9)
    assert (message.hover_position.x, message.hover_position.y) == (-70.0, -70.0)
    assert "sorties of" in status.message and "(file)" in status.message
    # endurance_s:=0 switches the sorties off: the continuous loop again
    assert client.set(endurance_s=0.0)[0].successful
    plain = client.trajectory_after(message.trajectory_id)
    assert not plain.has_mission
    assert plain.max_variance == pytest.approx(status.continuous_bound)
    assert client.set(endurance_s=5.0)[0].successful is False  # 0 or >= 10 s
