"""Sorties flown end to end: land at the base, a battery swap, take off, back on the trajectory.

Separate processes over real bytes on loopback (inside tests/in_private_netns.sh):
planner_node with a problem that has an endurance and a base (config/scenarios/
demo_sorties.yaml: sorties of 72 s, a 45 s turnaround, a 117 s mission cycle), tracker_node
with auto_start, estimator_node (the per-POI Kalman filter from the tracker's pose), and
ftop's sitl_vehicle node with a simulated battery (600 mAh, 15 A hover: ~125 s of flight; a
fresh one 8 s after landing and disarming; a low-battery failsafe below 60 mAh that would land
the vehicle and log ``battery failsafe``).

Checked, from the outside: the tracker publishes the battery (sensor_msgs/BatteryState) and
its remaining-time estimate; at the turnaround the vehicle lands within a metre of the base,
disarms, waits, sees the swap (the charge rising), takes off and is back on the trajectory
(tracking errors < 1.5 m in the second sortie); the phases on ``state`` are in that order;
the failsafe never triggered (the vehicle's log, and the mode never changed under the
tracker: no ``pilot`` phase); the estimator's worst variance of each POI, after its first
observation, stays within the planner's bound over the mission cycle (+5 % for the first
visits, as the demo allows).
"""

from __future__ import annotations

import math
import socket
import time
from pathlib import Path

import numpy as np
import pytest
from ros_helpers import PythonChild, child_env, wait_for
from test_tracker_sitl import RosSide, executable, stamp

REPOSITORY = Path(__file__).resolve().parents[1]
SCENARIO = REPOSITORY / "config" / "scenarios" / "demo_sorties.yaml"
BASE = (-10.0, -10.0)
BATTERY = {"battery_capacity_mah": 600.0, "battery_hover_current_a": 15.0,
           "battery_speed_coefficient": 0.01, "battery_swap_after_s": 8.0,
           "battery_low_mah": 60.0}


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def start(command: list[str]) -> PythonChild:
    return PythonChild.from_command(command, env=child_env()).start()


@pytest.fixture(scope="module")
def module_context():
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    yield context
    context.try_shutdown()


def test_two_sorties_with_a_swap_on_sitl_vehicle(module_context):
    from ftop_msgs.msg import PoiEstimateArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import BatteryState

    ros = RosSide(module_context)
    estimates: list = []
    batteries: list = []
    stream = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
    with ros._lock:
        ros.node.create_subscription(PoiEstimateArray, "estimates", estimates.append, stream)
        ros.node.create_subscription(BatteryState, "battery", batteries.append, stream)
    port = free_port()
    vehicle_command = [executable("sitl_vehicle"), "--ros-args",
                       "-p", f"mavlink_urls:=['udpout:127.0.0.1:{port}']",
                       "-p", f"initial_position:=[{BASE[0]}, {BASE[1]}]",
                       "-p", "autopilot_parameters:=['LAND_ALT_LOW_M=3']"]
    for name, value in BATTERY.items():
        vehicle_command += ["-p", f"{name}:={value}"]
    children = {}
    try:
        children["vehicle"] = start(vehicle_command)
        children["planner"] = start([executable("planner_node"), "--ros-args",
                                     "-p", f"problem_file:={SCENARIO}",
                                     "-p", "planning_budget_s:=2.0"])
        children["estimator"] = start([executable("estimator_node"), "--ros-args",
                                       "-p", f"problem_file:={SCENARIO}"])
        first = wait_for(lambda: ros.trajectories[0][1] if ros.trajectories else None, 90.0,
                         what="the first trajectory")
        assert first.has_mission and first.loop_passes >= 2
        children["tracker"] = start([executable("tracker_node"), "--ros-args",
                                     "-p", f"mavlink_url:=udpin:127.0.0.1:{port}",
                                     "-p", "auto_start:=true",
                                     "-p", "battery_capacity_mah:=600.0"])
        tracking = ros.wait_state(lambda s: s.phase_name == "tracking", 90.0, "tracking")
        landing = ros.wait_state(lambda s: s.phase_name == "landing", first.period + 30.0,
                                 "the landing at the turnaround")
        swapped = ros.wait_state(lambda s: s.swaps >= 1, 90.0, "the battery swap")
        back = ros.wait_state(lambda s: s.phase_name == "tracking" and s.sortie == 2
                              and stamp(s) > stamp(swapped), 90.0,
                              "tracking again after the swap")
        end = stamp(back) + 30.0
        wait_for(lambda: time.time() > end, 40.0, what="30 s of the second sortie")
        states = list(ros.states)
        names = [s.phase_name for s in states]
        changes = [(round(stamp(s), 1), s.phase_name, s.message) for k, s in enumerate(states)
                   if k == 0 or s.phase_name != states[k - 1].phase_name]
        print("\n".join(f"{t:.1f} {p}: {m}" for t, p, m in changes))
        # the phases in order, every step on `state`
        order = ["tracking", "landing", "landed", "awaiting_swap", "taking_off", "joining",
                 "tracking"]
        position = 0
        for name in names[names.index("tracking"):]:
            if position < len(order) and name == order[position]:
                position += 1
        assert position == len(order), changes
        assert "pilot" not in names and "returning" not in names, changes
        landed = next(s for s in states if s.phase_name == "awaiting_swap")
        assert landed.landing_error < 1.0, landed.message
        assert not landed.armed
        # the battery: published, drained in sortie 1, full again after the swap
        assert batteries and all(0.0 <= b.percentage <= 1.0 for b in batteries)
        before = [s.battery_remaining for s in states if stamp(s) < stamp(landing)]
        after = [s.battery_remaining for s in states if stamp(s) > stamp(back)]
        assert min(before) < 0.9 and max(after) > 0.9
        measured = [s for s in states if s.battery_rate_measured]
        assert measured and all(s.battery_usable_time > 0 for s in measured)
        # no failsafe: the vehicle never said so, and no mode change took the vehicle away
        children["vehicle"].poll_line(lambda line: False)  # every queued line into output
        vehicle_log = "\n".join(children["vehicle"].output)
        assert "battery failsafe" not in vehicle_log
        assert "battery swapped" in vehicle_log
        # back on the trajectory: small tracking errors in the second sortie
        errors = [e.horizontal for e in list(ros.errors)
                  if stamp(back) + 2.0 <= stamp(e) <= end]
        assert len(errors) > 100 and max(errors) < 1.5, max(errors, default=None)
        # the estimator's worst variance per POI within the mission-cycle bound
        bound = dict(zip(first.poi_ids, first.peak_variance, strict=True))
        first_seen: dict[str, float] = {}
        worst: dict[str, float] = {}
        for array in list(estimates):
            t = stamp(array)
            if t < stamp(tracking):
                continue
            for estimate in array.estimates:
                if estimate.observations_current_loop > 0 or estimate.last_observed.sec > 0:
                    first_seen.setdefault(estimate.id, t)
                if estimate.id in first_seen and t > first_seen[estimate.id]:
                    worst[estimate.id] = max(worst.get(estimate.id, 0.0),
                                             estimate.prior_variance)
        print(f"\nsorties: tracking at {stamp(tracking):.1f}, landing {stamp(landing):.1f}, "
              f"swap {stamp(swapped):.1f}, back {stamp(back):.1f}; landing error "
              f"{landed.landing_error:.2f} m; second-sortie max error {max(errors):.2f} m; "
              f"worst variance {worst} vs bound {bound}; schedule shift "
              f"{states[-1].schedule_shift:.1f} s")
        assert set(worst) == set(bound)
        for poi, value in worst.items():
            assert value <= bound[poi] * 1.05, (poi, value, bound[poi])
        assert math.isfinite(states[-1].schedule_shift)
        assert np.isfinite([s.battery_voltage for s in measured]).all()
    finally:
        for child in children.values():
            child.stop()
        ros.close()
