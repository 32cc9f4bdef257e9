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

The same flight on the real ArduCopter SITL (tests/vehicles.py; skipped without it): its own
simulated pack (SIM_BATT_CAP_AH 2 Ah, the monitor's BATT_CAPACITY 2000 mAh), a low/critical
failsafe set below the reserve (BATT_FS_LOW_ACT land); this test plays the person at the base:
when the tracker awaits the swap it changes SIM_BATT_CAP_AH (a fresh simulated pack) and sends
MAV_CMD_BATTERY_RESET (the monitor back to 100 %), and the tracker sees the charge rise. No
"Battery ... low/critical" STATUSTEXT (the test's own link) may appear.
"""

from __future__ import annotations

import math
import os
import socket
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from ros_helpers import PythonChild, child_env, rclpy_context, wait_for
from test_tracker_sitl import RosSide, executable, stamp
from vehicles import ARDUCOPTER_HOWTO, Observer, arducopter_sitl, find_arducopter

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
    yield from rclpy_context()


def fly_mission(module_context, scenario: Path, tracker_url: str, children: dict,
                swap=None, vehicle_log=None, texts=None) -> None:
    """Plan ``scenario``, fly it with tracker_node on ``tracker_url``; check two sorties.

    ``swap(state)``: the person at the base (called once the vehicle awaits the swap);
    ``vehicle_log()``: the vehicle's output so far; ``texts()``: its STATUSTEXTs.
    """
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
    try:
        children["planner"] = start([executable("planner_node"), "--ros-args",
                                     "-p", f"problem_file:={scenario}",
                                     "-p", "planning_budget_s:=2.0"])
        children["estimator"] = start([executable("estimator_node"), "--ros-args",
                                       "-p", f"problem_file:={scenario}"])
        first = wait_for(lambda: ros.trajectories[0][1] if ros.trajectories else None, 90.0,
                         what="the first trajectory")
        assert first.has_mission and first.loop_passes >= 2
        children["tracker"] = start([executable("tracker_node"), "--ros-args",
                                     "-p", f"mavlink_url:={tracker_url}",
                                     "-p", "auto_start:=true"])
        tracking = ros.wait_state(lambda s: s.phase_name == "tracking", 180.0, "tracking")
        landing = ros.wait_state(lambda s: s.phase_name == "landing", first.period + 30.0,
                                 "the landing at the turnaround")
        if swap is not None:
            waiting = ros.wait_state(lambda s: s.phase_name == "awaiting_swap", 90.0,
                                     "waiting for the swap")
            swap(waiting)
        swapped = ros.wait_state(lambda s: s.swaps >= 1, 90.0, "the battery swap")
        back = ros.wait_state(lambda s: s.phase_name == "tracking" and s.sortie == 2
                              and stamp(s) > stamp(swapped), 90.0,
                              "tracking again after the swap")
        # 30 s of the second sortie, and on until every POI was observed (a vehicle whose
        # first sortie was short, as ArduCopter's after its ~40 s start, may not have seen all)
        end = stamp(back) + 30.0
        wait_for(lambda: time.time() > end and {
            e.id for a in list(estimates) for e in a.estimates
            if e.observations_current_loop > 0 or e.last_observed.sec > 0} >= set(
                first.poi_ids), 100.0, what="30 s of the second sortie, every POI observed")
        end = time.time()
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
        # the battery: published, drained in sortie 1 (its landing included: ArduCopter's first
        # sortie is short after its slow start), full again after the swap
        assert batteries and all(0.0 <= b.percentage <= 1.0 for b in batteries)
        before = [s.battery_remaining for s in states
                  if stamp(s) < stamp(swapped) and s.battery_known]
        after = [s.battery_remaining for s in states if stamp(s) > stamp(back)]
        assert before and after and np.isfinite(before + after).all()
        assert min(before) < 0.9 and max(after) > 0.9
        measured = [s for s in states if s.battery_rate_measured]
        assert measured and all(s.battery_usable_time > 0 for s in measured)
        assert np.isfinite([s.battery_voltage for s in measured]).all()
        # no failsafe: the vehicle never said so
        if vehicle_log is not None:
            log = vehicle_log()
            assert "battery failsafe" not in log and "battery swapped" in log
        if texts is not None:
            said = texts()
            assert not [t for t in said if "Battery" in t and ("low" in t or "critical" in t)]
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
              f"battery {min(before):.0%} at the landing, current "
              f"{np.median([s.battery_current for s in measured]):.1f} A; worst variance "
              f"{worst} vs bound {bound}; schedule shift {states[-1].schedule_shift:.1f} s")
        assert set(worst) == set(bound)
        for poi, value in worst.items():
            assert value <= bound[poi] * 1.05, (poi, value, bound[poi])
        assert math.isfinite(states[-1].schedule_shift)
    finally:
        for name in ("tracker", "planner", "estimator"):
            if name in children:
                children.pop(name).stop()
        ros.close()


def test_two_sorties_with_a_swap_on_sitl_vehicle(module_context):
    port = free_port()
    command = [executable("sitl_vehicle"), "--ros-args",
               "-p", f"mavlink_urls:=['udpout:127.0.0.1:{port}']",
               "-p", f"initial_position:=[{BASE[0]}, {BASE[1]}]",
               "-p", "autopilot_parameters:=['LAND_ALT_LOW_M=3']"]
    for name, value in BATTERY.items():
        command += ["-p", f"{name}:={value}"]
    children = {"vehicle": start(command)}

    def vehicle_log() -> str:
        children["vehicle"].poll_line(lambda line: False)  # every queued line into output
        return "\n".join(children["vehicle"].output)

    try:
        fly_mission(module_context, SCENARIO, f"udpin:127.0.0.1:{port}", children,
                    vehicle_log=vehicle_log)
    finally:
        children["vehicle"].stop()


#: ArduCopter SITL's simulated pack and its monitor (docs/flying.md, "Simulated batteries"):
#: 2 Ah, the monitor told so (its "+" quad draws ~30 A: ~4 min of flight; with 1 Ah the
#: estimate returns early in the second sortie, rightly); the failsafe lands below 10 % (mAh)
#: or 9.9 V (~15 % on the LiPo table of SIM_Battery), both below the mission's 20 % reserve.
ARDUCOPTER_BATTERY = {"SIM_BATT_CAP_AH": 2.0, "BATT_CAPACITY": 2000, "BATT_LOW_MAH": 200,
                      "BATT_LOW_VOLT": 9.9, "BATT_FS_LOW_ACT": 1, "BATT_CRT_MAH": 100,
                      "BATT_CRT_VOLT": 9.6, "BATT_FS_CRT_ACT": 1}


@pytest.mark.sitl  # the real autopilot: the sitl lane (the sitl_vehicle flights: the ros lane)
@pytest.mark.skipif(find_arducopter() is None, reason=ARDUCOPTER_HOWTO)
@pytest.mark.skipif(
    os.environ.get("FTOP_SORTIE_SITL") != "1",
    reason="opt-in (FTOP_SORTIE_SITL=1): flies both sorties, lands, swaps and rejoins, but after "
           "ArduCopter's short first sortie one POI is not yet observed in the flown window "
           "(issue 18 open)")
def test_two_sorties_with_a_swap_on_arducopter_sitl(module_context, tmp_path):
    scenario = yaml.safe_load(SCENARIO.read_text())
    # the SITL starts at home (the base); its LAND descends at 0.5 m/s below 10 m: 60 s turnaround
    scenario["base"] = {"position": [0.0, 0.0, 0.0], "turnaround_s": 60.0}
    path = tmp_path / "sorties.yaml"
    path.write_text(yaml.safe_dump(scenario))
    with arducopter_sitl(tmp_path / "sitl", parameters=ARDUCOPTER_BATTERY) as vehicle, Observer(
            vehicle.observer_url) as observer:
        swaps = [2.0]

        def swap(state) -> None:
            # the person at the base: a fresh pack (a changed SIM_BATT_CAP_AH resets it) and the
            # monitor told so (MAV_CMD_BATTERY_RESET: battery mask 1, 100 %)
            swaps.append(swaps[-1] + 0.001)
            observer.send(lambda mav, system, component: mav.param_set_send(
                system, component, b"SIM_BATT_CAP_AH", swaps[-1], 9))
            observer.send(lambda mav, system, component: mav.command_long_send(
                system, component, 42651, 0, 1, 100, 0, 0, 0, 0, 0))

        def texts() -> list[str]:
            return [sample.values[1] for sample in observer.of("text")]

        fly_mission(module_context, path, vehicle.mavlink_url, {}, swap=swap, texts=texts)


def test_a_weak_battery_returns_early_with_the_reserve_and_no_failsafe(module_context):
    """A battery of ~75 s (350 mAh) for a mission planned for 100 s returns early.

    The estimate from this flight's consumption sends the vehicle back before the turnaround
    so that it reaches the hover point with the reserve (20 %); the descent comes out of the
    reserve, as the planner counts it (in the turnaround), so the failsafe is set at 5 %; the
    swap comes, and it flies on.
    """
    port = free_port()
    command = [executable("sitl_vehicle"), "--ros-args",
               "-p", f"mavlink_urls:=['udpout:127.0.0.1:{port}']",
               "-p", f"initial_position:=[{BASE[0]}, {BASE[1]}]",
               "-p", "autopilot_parameters:=['LAND_ALT_LOW_M=3']"]
    weak = dict(BATTERY, battery_capacity_mah=350.0, battery_low_mah=17.5)
    for name, value in weak.items():
        command += ["-p", f"{name}:={value}"]
    vehicle = start(command)
    ros = RosSide(module_context)
    children = {}
    try:
        children["planner"] = start([executable("planner_node"), "--ros-args",
                                     "-p", f"problem_file:={SCENARIO}"])
        wait_for(lambda: ros.trajectories, 90.0, what="the first trajectory")
        children["tracker"] = start([executable("tracker_node"), "--ros-args",
                                     "-p", f"mavlink_url:=udpin:127.0.0.1:{port}",
                                     "-p", "auto_start:=true",
                                     "-p", "battery_capacity_mah:=350.0"])
        returning = ros.wait_state(lambda s: s.phase_name == "returning", 150.0,
                                   "an early return")
        back = ros.wait_state(lambda s: s.phase_name == "tracking" and s.sortie == 2, 120.0,
                              "tracking after the swap")
        states = list(ros.states)
        changes = [(round(stamp(s), 1), s.phase_name, s.message) for k, s in enumerate(states)
                   if k == 0 or s.phase_name != states[k - 1].phase_name]
        print("\n".join(f"{t:.1f} {p}: {m}" for t, p, m in changes))
        names = [p for _, p, _ in changes]
        start_at = names.index("returning")
        assert names[start_at:start_at + 7] == [
            "returning", "landing", "landed", "awaiting_swap", "taking_off", "joining",
            "tracking"], changes
        assert returning.early_returns == 1 and returning.battery_rate_measured
        assert returning.battery_usable_time > 0  # left with the reserve still there
        landed = next(s for s in states if s.phase_name == "awaiting_swap")
        assert landed.landing_error < 1.0
        landing = next(s for s in states if s.phase_name == "landing")
        lowest = min(s.battery_remaining for s in states
                     if s.battery_known and stamp(s) < stamp(back))
        # at the hover point with the reserve (the estimate's error: a few %)
        assert landing.battery_remaining >= 0.17, landing.battery_remaining
        assert lowest > 0.05, lowest  # the failsafe's 5 % never reached
        vehicle.poll_line(lambda line: False)
        log = "\n".join(vehicle.output)
        assert "battery failsafe" not in log and "battery swapped" in log
        assert "pilot" not in names
        print(f"early return with {returning.battery_remaining:.0%} left, usable "
              f"{returning.battery_usable_time:.0f} s; {landing.battery_remaining:.0%} at the "
              f"hover point; lowest charge {lowest:.0%}")
    finally:
        for child in children.values():
            child.stop()
        vehicle.stop()
        ros.close()
