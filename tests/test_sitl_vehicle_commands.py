"""The installed entry points of the simulated vehicle, as users start them.

``ftop sitl-vehicle`` (no ROS) and ``sitl_vehicle`` (the ROS 2 node, as ``ros2 run`` starts
it), talked to with pymavlink over real UDP/TCP loopback and with rclpy over DDS.
"""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from mavlink_peer import MavlinkPeer
from ros_helpers import PythonChild, wait_for

from ftop_core.cli import main as cli_main

BIN = Path(sys.executable).parent
FTOP = BIN / "ftop"
NODE = BIN / "sitl_vehicle"


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.mark.parametrize("stop_signal", [signal.SIGTERM, signal.SIGINT])
def test_ftop_sitl_vehicle_over_udp_and_tcp_then_a_clean_stop(stop_signal):
    udp, tcp = free_port(), free_port(socket.SOCK_STREAM)
    command = [str(FTOP), "sitl-vehicle", "--mavlink", f"udpout:127.0.0.1:{udp}",
               "--mavlink", f"tcpin:127.0.0.1:{tcp}", "--ready-after", "1"]
    with PythonChild.from_command(command) as child:
        child.wait_for_line(lambda line: "stand-in" in line, timeout=30)
        with MavlinkPeer(f"udpin:127.0.0.1:{udp}") as over_udp, \
                MavlinkPeer(f"tcp:127.0.0.1:{tcp}") as over_tcp:
            for peer in (over_udp, over_tcp):
                beat = peer.heartbeat(10)
                assert (beat.autopilot, beat.type) == (3, 2)
            value = over_tcp.param_read("WP_SPD")
            assert value is not None and value.param_value == 10.0
            assert over_udp.set_interval(32, 10) == 0
            position = over_udp.wait_message("LOCAL_POSITION_NED", 10)
            assert (position.x, position.y, position.z) == pytest.approx((0.0, 0.0, 0.0))
        child.process.send_signal(stop_signal)
        assert child.wait(timeout=10) == 0, child.describe()


@pytest.mark.parametrize("arguments, message", [
    (["--flavour", "inav"], "invalid choice"),
    (["--param", "WP_SPD=900"], "WP_SPD: 900 outside"),
    (["--param", "WPNAV_SPEED=900"], "unknown parameter 'WPNAV_SPEED'"),
    (["--mavlink", "udpout:127.0.0.1"], "expected udpout"),
    (["--initial-position", "1,2,3"], "EAST,NORTH"),
    (["--system-id", "0"], "system_id"),
])
def test_ftop_sitl_vehicle_bad_arguments(arguments, message, capsys):
    """In-process (the same main() the console script runs); one case below as a process."""
    try:
        status = cli_main(["sitl-vehicle", *arguments])
    except SystemExit as stop:  # argparse's own errors
        status = stop.code
    assert status == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("ftop sitl-vehicle: error: ") and message in lines[0]


def test_ftop_sitl_vehicle_bad_argument_as_a_process():
    result = subprocess.run([str(FTOP), "sitl-vehicle", "--ready-after", "-1"],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    assert result.stderr.strip() == (
        "ftop sitl-vehicle: error: ready_after must be finite and >= 0 s, got -1.0")


def test_ftop_sitl_vehicle_port_in_use(capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        assert cli_main(["sitl-vehicle", "--mavlink", f"tcpin:127.0.0.1:{port}"]) == 2
    assert capsys.readouterr().err.strip().endswith("Address already in use")


def test_ros_node_publishes_the_true_pose_matching_its_mavlink_telemetry(ros_context):
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import SingleThreadedExecutor

    udp = free_port()
    command = [str(NODE), "--ros-args", "-p", f"mavlink_urls:=['udpout:127.0.0.1:{udp}']",
               "-p", "initial_position:=[3.0, -4.0]", "-p", "ready_after_s:=1.0",
               "-p", "frame_id:=world"]
    node = rclpy.create_node("true_pose_probe", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    poses: list[PoseStamped] = []
    node.create_subscription(PoseStamped, "true_pose", poses.append, 10)
    try:
        with PythonChild.from_command(command) as child, \
                MavlinkPeer(f"udpin:127.0.0.1:{udp}") as peer:
            wait_for(lambda: poses, 30, step=lambda: executor.spin_once(timeout_sec=0.05),
                     what=f"true_pose; {child.describe()}")
            pose = poses[-1]
            assert pose.header.frame_id == "world"
            assert (pose.pose.position.x, pose.pose.position.y, pose.pose.position.z) == \
                pytest.approx((3.0, -4.0, 0.0))
            q = pose.pose.orientation  # facing north: yaw +90 deg about up
            assert (q.x, q.y, q.z, q.w) == pytest.approx((0.0, 0.0, 0.7071068, 0.7071068),
                                                         abs=1e-6)
            peer.heartbeat(10)  # udpin knows where to answer only after the first packet
            assert peer.set_interval(32, 10) == 0
            position = peer.wait_message("LOCAL_POSITION_NED", 10)
            assert (position.x, position.y, position.z) == pytest.approx((-4.0, 3.0, 0.0))
            child.process.send_signal(signal.SIGINT)
            assert child.wait(timeout=15) == 0, child.describe()
    finally:
        executor.shutdown()
        node.destroy_node()


def test_ros_node_bad_parameter_is_one_line_and_status_2():
    result = subprocess.run([str(NODE), "--ros-args", "-p", "flavour:=inav"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines()[-1] == (
        "sitl_vehicle: error: flavour: must be one of ardupilot, px4, got 'inav'")
