"""tracker_node as a process: parameters, state and vehicle_limits, bad trajectories, shutdown.

The vehicle here is a pymavlink peer (tests/mavlink_peer.py) on UDP loopback that answers like
ArduCopter on the ground (HEARTBEAT, limit parameters, LOCAL_POSITION_NED); flights against
the real autopilots are in test_tracker_sitl.py.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import sys
from pathlib import Path

import pytest
from ros_helpers import PythonChild, child_env, wait_for
from scripted_vehicle_peer import Peer

ARDUCOPTER = {"WP_SPD": 10.0, "WP_ACC": 2.5, "ATC_ANGLE_MAX": 30.0, "PSC_JERK_NE": 5.0}


def executable() -> str:
    path = shutil.which("tracker_node", path=str(Path(sys.executable).parent))
    assert path, "tracker_node is not installed next to this interpreter (run `make install`)"
    return path


def start(*parameters: str) -> PythonChild:
    command = [executable(), "--ros-args"]
    for parameter in parameters:
        command += ["-p", parameter]
    return PythonChild.from_command(command, env=child_env()).start()


@pytest.mark.parametrize("parameter, message", [
    ("yaw_mode:=sideways", "yaw_mode: 'sideways' is not one of velocity, fixed, ignore"),
    ("setpoint_rate_hz:=1.0", "setpoint_rate_hz"),
    ("mavlink_url:=udp://127.0.0.1:14550", "not a pymavlink connection string"),
    ("system_id:=0", "system_id"),
    ("limits_check:=maybe", "limits_check"),
    ("on_exit:=rtl", "on_exit"),
    ("autopilot:=inav", "autopilot"),
    ("setpoint_thread_priority:=100", "setpoint_thread_priority"),
    ("vehicle_system_id:=256", "vehicle_system_id"),
    ("signing_key_file:=/nonexistent/vehicle.key",
     "signing_key_file: signing key file /nonexistent/vehicle.key: does not exist"),
])
def test_invalid_start_up_parameters_exit_2_with_the_reason(parameter, message):
    child = start(parameter)
    assert child.wait(30.0) == 2
    output = "\n".join(child.output) + child.describe()
    assert "tracker_node: invalid parameter" in output and message in output


def test_a_signing_key_others_can_read_is_refused_and_never_shown(tmp_path):
    key = tmp_path / "vehicle.key"
    key.write_bytes(bytes(range(7, 39)))
    key.chmod(0o640)
    child = start(f"signing_key_file:={key}")
    assert child.wait(30.0) == 2
    output = "\n".join(child.output) + child.describe()
    assert f"signing_key_file: signing key file {key}: mode 0640 lets others read" in output
    assert bytes(range(7, 39)).hex() not in output


@pytest.fixture
def client(ros_context):
    import rclpy
    from ftop_msgs.msg import TrackerState, VehicleLimits
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    latched = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node = rclpy.create_node("tracker_node_test", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    node.states, node.limits = [], []
    node.create_subscription(TrackerState, "state", node.states.append, latched)
    node.create_subscription(VehicleLimits, "vehicle_limits", node.limits.append, latched)
    node.spin = lambda: executor.spin_once(timeout_sec=0.05)
    yield node
    executor.shutdown()
    node.destroy_node()


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_state_limits_bad_trajectory_and_clean_exit(client):
    from ftop_msgs.msg import Trajectory as TrajectoryMsg
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    port = free_udp_port()
    with Peer(f"udpout:127.0.0.1:{port}", parameters=ARDUCOPTER, position_rate=10.0):
        tracker = start(f"mavlink_url:=udpin:127.0.0.1:{port}")
        try:
            state = wait_for(lambda: next((s for s in client.states if s.link_up and s.message
                                           == "waiting for a trajectory"), None),
                             40.0, step=client.spin, what="state: link up, waiting")
            assert (state.autopilot, state.mode, state.phase_name) == (
                "ardupilot", "STABILIZE", "waiting")
            # without signing_key_file: an unsigned link, locked on the peer's id and address
            assert not state.link_signed and state.link_security == "unsigned"
            assert state.vehicle_system_id == 1
            assert state.vehicle_address.startswith("127.0.0.1:")
            assert (state.dropped_unsigned, state.ignored_other_senders) == (0, 0)
            limits = wait_for(lambda: client.limits[-1] if client.limits else None, 10.0,
                              step=client.spin, what="vehicle_limits")
            assert (limits.v_max, limits.a_max, limits.j_max) == (10.0, 2.5, 5.0)
            assert limits.lean_angle_max == pytest.approx(30.0 * 3.141592653589793 / 180.0)
            assert dict(zip(limits.parameter_names, limits.parameter_values,
                            strict=True)) == ARDUCOPTER
            # a malformed trajectory is reported and changes nothing
            publisher = client.create_publisher(TrajectoryMsg, "trajectory", QoSProfile(
                depth=1, reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.TRANSIENT_LOCAL))
            bad = TrajectoryMsg(trajectory_id=3, period=10.0)
            bad.header.frame_id = "map"
            publisher.publish(bad)
            rejected = wait_for(lambda: next((s for s in client.states
                                              if "trajectory 3 rejected" in s.last_error), None),
                                20.0, step=client.spin, what="the rejection on state")
            assert rejected.phase_name == "waiting" and tracker.alive()
            # SIGTERM: nothing under our control, so nothing to do: exit 0
            tracker.process.send_signal(signal.SIGTERM)
            assert tracker.wait(20.0) == 0, tracker.describe()
            assert any("nothing to do" in line for line in tracker.output + [tracker.describe()])
        finally:
            tracker.stop()



def _realtime_threads(pid: int) -> dict[int, tuple[int, int]]:
    threads = {}
    for task in os.listdir(f"/proc/{pid}/task"):
        policy = os.sched_getscheduler(int(task))
        if policy != os.SCHED_OTHER:
            threads[int(task)] = (policy, os.sched_getparam(int(task)).sched_priority)
    return threads


def test_setpoint_thread_priority_puts_only_the_mavlink_thread_at_sched_fifo():
    port = free_udp_port()
    tracker = start(f"mavlink_url:=udpin:127.0.0.1:{port}", "setpoint_thread_priority:=30")
    try:
        line = tracker.wait_for_line(lambda text: "I/O thread" in text, 30.0)
        if "refused" in line:  # no CAP_SYS_NICE / rtprio limit on this machine
            tracker.wait_for_line(lambda text: "setpoints may leave late" in text, 10.0)
            assert _realtime_threads(tracker.process.pid) == {}
            return
        assert "I/O thread SCHED_FIFO 30" in line
        assert list(_realtime_threads(tracker.process.pid).values()) == [(os.SCHED_FIFO, 30)]
    finally:
        tracker.stop()
    default = start(f"mavlink_url:=udpin:127.0.0.1:{port}")
    try:
        assert "I/O thread normal" in default.wait_for_line(lambda t: "I/O thread" in t, 30.0)
        assert _realtime_threads(default.process.pid) == {}
    finally:
        default.stop()
