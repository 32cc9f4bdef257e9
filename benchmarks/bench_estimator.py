"""Benchmark of estimator_node: CPU share of one core and latency to `estimates`, real time.

The installed ``estimator_node`` runs in its own process (real rclpy, Fast DDS) with N POIs
from a problem file (non-overlapping 10 m discs in a square of side 70 sqrt(N) m); this process
publishes PoseStamped on ``pose`` at ``--pose-rate`` Hz along a lawnmower path that crosses the
regions, and subscribes to ``estimates``. Printed per configuration:

- CPU share of one core of the estimator process over the measurement window (utime + stime
  from /proc, after ``--warmup`` s), and its resident memory;
- latency from each sample instant (the message's header stamp, node clock = system clock) to
  the message's arrival here: median, 95th percentile, max; and the number of instants.

``--pois`` takes several values (e.g. 10,1000) so that the fixed cost of rclpy and the per-POI
cost are told apart in the same run. ``measurement_wait_s`` is 0 (no measurement source), so the
latency is the wait for the first pose after the instant (up to one pose period) plus
processing and transport.

Usage:  python benchmarks/bench_estimator.py [--pois 10,1000] [--pose-rate 50]
        [--sampling-rate 1] [--duration 30] [--warmup 5] [--param check_period_s:=0.1]
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from ros_helpers import (  # noqa: E402
    PythonChild,
    child_env,
    ensure_ament_prefix_path,
    isolate_ros_environment,
    wait_for,
)

from ftop_core.evaluation.scenario import paper_scenario  # noqa: E402
from ftop_core.planning.problem import save_problem  # noqa: E402

CLOCK_TICKS = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    """CPU time (utime + stime) of a process, s."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def resident_mb(pid: int) -> float:
    """Resident set size of a process, MB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return math.nan


def lawnmower(t: float, size: float, speed: float = 16.0) -> tuple[float, float]:
    """x-y of a back-and-forth sweep of a size x size square, rows 20 m apart, at speed m/s."""
    rows = max(1, int(size // 20))
    length = rows * size
    s = (speed * t) % (2 * length)
    s = s if s < length else 2 * length - s
    row, along = divmod(s, size)
    x = along if int(row) % 2 == 0 else size - along
    return x, min(size, 10.0 + 20.0 * row)


def run(pois: int, args: argparse.Namespace, node) -> dict:
    from ftop_msgs.msg import PoiEstimateArray
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    size = 70.0 * math.sqrt(pois)
    problem = paper_scenario(pois, seed=1, size=size, sampling_rate=args.sampling_rate)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "problem.yaml"
        save_problem(problem, path)
        executable = shutil.which("estimator_node", path=str(Path(sys.executable).parent))
        assert executable, "estimator_node is not installed (make install)"
        child = PythonChild.from_command(
            [executable, "--ros-args", "-p", f"problem_file:={path}",
             "-p", f"sampling_rate_hz:={args.sampling_rate}", "-p", "measurement_wait_s:=0.0",
             "-r", f"__ns:=/bench{pois}",
             *[part for value in args.param for part in ("-p", value)]],
            env=child_env()).start()
        arrivals: list[tuple[int, int]] = []  # (stamp ns, arrival ns)

        def on_estimates(message) -> None:
            stamp = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
            arrivals.append((stamp, time.time_ns()))

        namespace = f"/bench{pois}"
        publisher = node.create_publisher(PoseStamped, f"{namespace}/pose", 10)
        subscription = node.create_subscription(
            PoiEstimateArray, f"{namespace}/estimates", on_estimates,
            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        try:
            import rclpy

            wait_for(lambda: publisher.get_subscription_count() > 0, 30.0,
                     step=lambda: rclpy.spin_once(node, timeout_sec=0.05),
                     what="the estimator's pose subscription")
            period = 1.0 / args.pose_rate
            started = time.monotonic()
            next_pose = started
            window = None
            pose = PoseStamped()
            pose.header.frame_id = "map"
            pose.pose.orientation.w = 1.0
            while True:
                now = time.monotonic()
                elapsed = now - started
                if window is None and elapsed >= args.warmup:
                    window = (now, cpu_seconds(child.process.pid), len(arrivals))
                if elapsed >= args.warmup + args.duration:
                    break
                if now >= next_pose:
                    x, y = lawnmower(elapsed, size)
                    pose.header.stamp = node.get_clock().now().to_msg()
                    pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (
                        x, y, 20.0)
                    publisher.publish(pose)
                    next_pose += period
                rclpy.spin_once(node, timeout_sec=max(0.0, next_pose - time.monotonic()))
            end = time.monotonic()
            cpu = cpu_seconds(child.process.pid) - window[1]
            memory = resident_mb(child.process.pid)
        finally:
            child.stop()
            node.destroy_publisher(publisher)
            node.destroy_subscription(subscription)
    latencies = [(arrival - stamp) / 1e6 for stamp, arrival in arrivals[window[2]:]]
    latencies.sort()
    return {
        "pois": pois,
        "cpu_share": cpu / (end - window[0]),
        "memory_mb": memory,
        "instants": len(latencies),
        "median_ms": statistics.median(latencies) if latencies else math.nan,
        "p95_ms": latencies[int(0.95 * (len(latencies) - 1))] if latencies else math.nan,
        "max_ms": latencies[-1] if latencies else math.nan,
    }


def main() -> None:
    """Run one estimator per POI count and print a line each."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pois", default="10,1000", help="POI counts, comma-separated")
    parser.add_argument("--pose-rate", type=float, default=50.0, help="poses per second")
    parser.add_argument("--sampling-rate", type=float, default=1.0, help="f_s, Hz")
    parser.add_argument("--duration", type=float, default=30.0, help="measured seconds")
    parser.add_argument("--warmup", type=float, default=5.0, help="seconds before measuring")
    parser.add_argument("--param", action="append", default=[],
                        help="extra estimator parameter name:=value (repeatable)")
    args = parser.parse_args()
    isolate_ros_environment()
    ensure_ament_prefix_path()
    import rclpy

    rclpy.init()
    node = rclpy.create_node("bench_estimator")
    print(f"poses at {args.pose_rate:g} Hz, f_s = {args.sampling_rate:g} Hz, "
          f"{args.duration:g} s measured after {args.warmup:g} s")
    print(f"{'POIs':>6} {'CPU % of 1 core':>16} {'RSS MB':>7} {'instants':>9} "
          f"{'latency ms: median':>19} {'p95':>7} {'max':>7}")
    try:
        for count in (int(x) for x in args.pois.split(",")):
            r = run(count, args, node)
            print(f"{r['pois']:>6} {100 * r['cpu_share']:>16.2f} {r['memory_mb']:>7.1f} "
                  f"{r['instants']:>9} {r['median_ms']:>19.2f} {r['p95_ms']:>7.2f} "
                  f"{r['max_ms']:>7.2f}", flush=True)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
