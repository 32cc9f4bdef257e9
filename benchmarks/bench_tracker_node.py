"""Setpoint stream of the installed tracker_node (real rclpy, Fast DDS, MAVLink over UDP).

The same measurement as ``bench_tracker.py``, but of the whole node in its own process: its
rclpy executor thread (publishing pose, odom, setpoint, tracking_error, state) shares the
interpreter with the MAVLink I/O thread. The trajectory comes over DDS from this process;
the vehicle is ``bench_tracker.peer`` (PX4 OFFBOARD, armed, airborne; kernel receive
timestamps). For each setpoint rate it runs without load, with load (busy processes, one per
core by default) and with load and ``setpoint_thread_priority:=--priority``, and prints the
interval p50 / p99 / max between consecutive setpoints at the peer and the node's CPU share.

Run: ``tests/in_private_netns.sh .venv/bin/python benchmarks/bench_tracker_node.py
[--seconds 20] [--rates 20,50] [--load 2] [--priority 50]`` (after ``make install``).
"""

from __future__ import annotations

import multiprocessing
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from bench_estimator import cpu_seconds  # noqa: E402
from bench_tracker import (  # noqa: E402
    free_udp_port,
    mission,
    peer,
    start_load,
    stream_arguments,
)
from ros_helpers import (  # noqa: E402
    PythonChild,
    child_env,
    ensure_ament_prefix_path,
    isolate_ros_environment,
    wait_for,
)


def measure(node, result, rate: float, seconds: float, load: int, priority: int) -> dict:
    """One run: the node flying against the peer; intervals at the peer, the node's CPU."""
    from ftop_msgs.msg import TrackerState
    from ftop_msgs.msg import Trajectory as TrajectoryMsg
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from ftop_core.planning.transition import PrefixedTrajectory
    from ftop_ros.conversions import trajectory_to_msg

    port = free_udp_port()
    context = multiprocessing.get_context("spawn")
    stop, burners = start_load(load)
    queue = context.Queue()
    warmup = 20.0
    vehicle = context.Process(target=peer, args=(port, seconds + warmup + 5.0, queue))
    vehicle.start()
    executable = shutil.which("tracker_node", path=str(Path(sys.executable).parent))
    assert executable, "tracker_node is not installed (make install)"
    namespace = f"/bench_{int(rate)}_{load}_{priority}"
    child = PythonChild.from_command(
        [executable, "--ros-args", "-r", f"__ns:={namespace}",
         "-p", f"mavlink_url:=udpin:127.0.0.1:{port}", "-p", "autopilot:=px4",
         "-p", f"setpoint_rate_hz:={rate}", "-p", f"setpoint_thread_priority:={priority}"],
        env=child_env()).start()
    latched = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    states: list = []
    subscription = node.create_subscription(TrackerState, f"{namespace}/state", states.append,
                                            latched)
    publisher = node.create_publisher(TrajectoryMsg, f"{namespace}/trajectory", latched)
    import rclpy

    def spin() -> None:
        rclpy.spin_once(node, timeout_sec=0.05)

    try:
        now = node.get_clock().now().nanoseconds
        publisher.publish(trajectory_to_msg(PrefixedTrajectory(loop=result.trajectory), result,
                                            trajectory_id=1, start_ns=now, stamp_ns=now))
        wait_for(lambda: any(s.phase_name == "tracking" for s in states), warmup, step=spin,
                 what="tracker_node tracking")
        scheduling = child.poll_line(lambda line: "I/O thread" in line) or ""
        seen = len(states)
        cpu0, wall0 = cpu_seconds(child.process.pid), time.monotonic()
        end = wall0 + seconds
        while time.monotonic() < end:
            spin()
        cpu, wall = cpu_seconds(child.process.pid) - cpu0, time.monotonic() - wall0
        left = [s.message for s in states[seen:] if s.phase_name != "tracking"]
        arrivals = np.array(queue.get(timeout=seconds + warmup + 30.0))
    finally:
        child.stop()
        vehicle.join(timeout=10)
        stop.set()
        for process in burners:
            process.join(timeout=5)
        node.destroy_subscription(subscription)
        node.destroy_publisher(publisher)
    arrivals = arrivals[(arrivals >= wall0) & (arrivals <= wall0 + wall)]
    intervals = np.diff(arrivals) * 1000.0
    return {"count": int(arrivals.size), "p50": float(np.percentile(intervals, 50)),
            "p99": float(np.percentile(intervals, 99)), "max": float(intervals.max()),
            "cpu": 100.0 * cpu / wall, "left_tracking": left,
            "scheduling": "fifo" if "SCHED_FIFO" in scheduling and "refused" not in scheduling
            else "normal"}


def main() -> int:
    args = stream_arguments(__doc__.splitlines()[0]).parse_args()
    isolate_ros_environment()
    ensure_ament_prefix_path()
    import rclpy

    result = mission()
    rclpy.init()
    node = rclpy.create_node("bench_tracker_node")
    print(f"{'rate':>5} {'load':>4} {'sched':>6} {'n':>5} {'p50 ms':>7} {'p99 ms':>7} "
          f"{'max ms':>7} {'cpu %':>6}")
    try:
        for rate in (float(r) for r in args.rates.split(",")):
            runs = [(0, 0), (args.load, 0)] + ([(args.load, args.priority)] if args.priority
                                               else [])
            for load, priority in runs:
                r = measure(node, result, rate, args.seconds, load, priority)
                print(f"{rate:5.0f} {load:4d} {r['scheduling']:>6} {r['count']:5d} "
                      f"{r['p50']:7.2f} {r['p99']:7.2f} {r['max']:7.2f} {r['cpu']:6.1f}"
                      + (f"  left tracking: {r['left_tracking'][:2]}" if r["left_tracking"]
                         else ""), flush=True)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    periods = ", ".join(f"{1000 / float(r):g}" for r in args.rates.split(","))
    print(f"goal: p99 within 2 ms of the period ({periods} ms); {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
