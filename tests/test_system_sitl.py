"""One system at its defaults: planner_node, tracker_node and a real autopilot agree and fly.

The three parts exactly as a new user starts them: planner_node with no limit parameter at all
(its defaults, the paper's v_max 16 m/s and a_max 17.3 m/s^2), POIs on its `pois` topic;
tracker_node with only `mavlink_url` and `auto_start:=true`; the ArduCopter and PX4 SITLs at
their shared defaults (ArduCopter WP_SPD 10, WP_ACC 2.5, 30 deg,
PSC_JERK_NE 5; PX4 MPC_XY_VEL_MAX 12, MPC_ACC_HOR_MAX 5, 45 deg, MPC_JERK_MAX 8). The POIs are
published before the tracker starts, so the first trajectory is planned at the planner's
defaults and refused (beyond the autopilot's limits); the planner then plans within the limits
the tracker reads, with no transition from the refused trajectory, and the vehicle flies.

Checked: the vehicle tracks a loop within 60 s of the autopilot's position estimate being ready
(its first LOCAL_POSITION_NED on the test's own observer link), every POI is entered in one
whole loop (the observer's positions), and no trajectory beyond the autopilot's limits is ever
tracked. Separate processes, real bytes on loopback (run inside tests/in_private_netns.sh).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from ros_helpers import PythonChild, child_env, rclpy_context, wait_for
from test_tracker_sitl import RosSide, backend_params, enu, executable, stamp
from vehicles import BACKENDS, Observer

from ftop_core.planning.vehicle_limits import VehicleLimitValues, check_limits, trajectory_usage
from ftop_ros.conversions import trajectory_from_msg

#: Four discs on a 55 m x 40 m field (flown at the planner's default altitude, 20 m).
FIELD = [(0.0, 0.0, 0.5), (35.0, -10.0, 0.3), (50.0, 20.0, 0.8), (10.0, 30.0, 0.4)]
RADIUS = 6.0
READY_TO_TRACKING_S = 60.0
ESTIMATE_TIMEOUT_S = {"arducopter": 150.0, "px4": 90.0}


def start(command: list[str]) -> PythonChild:
    return PythonChild.from_command(command, env=child_env()).start()


@pytest.fixture(scope="module")
def module_context():
    yield from rclpy_context()


@pytest.mark.parametrize("backend", [p for p in backend_params() if p.id != "sitl_vehicle"])
def test_the_three_parts_at_their_defaults_fly_every_poi(backend, tmp_path, module_context):
    launcher = BACKENDS[backend][0]
    ros = RosSide(module_context)
    planner = start([executable("planner_node")])  # no parameter at all
    tracker = None
    try:
        ros.publish_pois(FIELD, radius=RADIUS)
        first = wait_for(lambda: ros.trajectories[0][1] if ros.trajectories else None, 60.0,
                         what="the first trajectory")
        assert (first.v_max, first.a_max) == (16.0, 17.3)  # the planner's defaults
        with launcher(tmp_path / backend) as vehicle, Observer(vehicle.observer_url) as observer:
            tracker = start([executable("tracker_node"), "--ros-args",
                             "-p", f"mavlink_url:={vehicle.mavlink_url}",
                             "-p", "auto_start:=true"])
            ready = wait_for(lambda: observer.of("position"), ESTIMATE_TIMEOUT_S[backend],
                             what="the autopilot's position estimate")[0].time
            tracking = ros.wait_state(
                lambda s: s.phase_name == "tracking", ready - time.time() + READY_TO_TRACKING_S,
                f"tracking within {READY_TO_TRACKING_S:g} s of the position estimate")
            took = stamp(tracking) - ready
            flown = next(m for _, m in ros.trajectories
                         if m.trajectory_id == tracking.trajectory_id)
            limits = ros.limits[-1]
            # the first trajectory was refused, never flown, and is no transition source
            assert any(s.refused_trajectory_id == first.trajectory_id for s in ros.states)
            assert all(s.trajectory_id != first.trajectory_id for s in ros.states)
            assert flown.trajectory_id > first.trajectory_id
            assert flown.v_max <= limits.v_max and flown.a_max <= limits.a_max
            # the refusal's successor has no transition from the refused first trajectory
            second = next(m for _, m in ros.trajectories
                          if m.trajectory_id == first.trajectory_id + 1)
            assert second.transition_duration == 0.0
            # what the tracker checks: the flown trajectory within the autopilot's limits
            vehicle_limits = VehicleLimitValues(limits.autopilot, limits.v_max, limits.a_max,
                                                limits.lean_angle_max, limits.j_max)
            assert check_limits(trajectory_usage(trajectory_from_msg(flown)),
                                vehicle_limits) == []
            # one whole loop: every POI entered
            begin = stamp(tracking)
            end = begin + flown.period
            wait_for(lambda: time.time() > end + 0.5, flown.period + 30.0, what="one loop")
            left = [(s.phase_name, s.message) for s in list(ros.states)
                    if begin <= stamp(s) <= end and s.phase_name != "tracking"]
            assert not left, left[:5]
            positions = np.array([enu(s.values) for s in observer.of("position", begin, end)])
            assert len(positions) > 5 * flown.period
            closest = [float(np.hypot(positions[:, 0] - x, positions[:, 1] - y).min())
                       for x, y, _ in FIELD]
            errors = []
            for sample in observer.of("position", begin, end):
                reference = ros.reference(sample.time)
                if reference is not None:
                    errors.append(float(np.hypot(*(enu(sample.values) - reference)[:2])))
            rms = math.sqrt(float(np.mean(np.square(errors))))
            print(f"\n{backend}: tracking {took:.1f} s after the position estimate, trajectory "
                  f"{flown.trajectory_id} (v_max {flown.v_max:g}, a_max {flown.a_max:.3g}, "
                  f"loop {flown.period:g} s), RMS {rms:.2f} m, closest approach per POI "
                  f"{[round(c, 2) for c in closest]} m")
            assert took <= READY_TO_TRACKING_S
            assert all(c <= RADIUS for c in closest), closest
    finally:
        for child in (tracker, planner):
            if child is not None:
                child.stop()
        ros.close()

