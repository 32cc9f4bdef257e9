"""Resident memory of a running planner_node against the number of messages it handled.

Starts planner_node (``python -m ftop_ros.planner_node`` from a neutral directory, so that the
installed package, or PYTHONPATH, selects which code runs; the first line names it) on a ROS
domain of its own with discovery on loopback, publishes PoiArrays (random small POI
sets of varied geometry, so that plans need region templates of many sizes; a share of them
invalid) every ``--interval`` s and now and then sets a parameter, and prints the node's RSS
(VmRSS of /proc) every ``--report-every`` messages, the trajectories it published, and the
growth after warm-up.

    .venv/bin/python benchmarks/bench_planner_rss.py --messages 10000
    git archive <commit> ftop_core ftop_ros | tar -x -C /tmp/old
    PYTHONPATH=/tmp/old .venv/bin/python benchmarks/bench_planner_rss.py ...   # another version

The figure that matters is ``growth after warm-up``: RSS at the end minus RSS after
``--warmup`` messages (issue #12's goal: under 50 MB over 10 000 messages).
"""

from __future__ import annotations

import argparse
import math
import os
import random
import subprocess
import sys
import tempfile
import time

_BOOTSTRAP_GUARD = "_ROS_WHEELS_BOOTSTRAP_COMPLETE"


def _isolate(domain: int) -> None:
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_LOCALHOST_ONLY", None)
    os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)


def _rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status", encoding="ascii") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS")


def _poi_array(rng: random.Random, invalid_share: float):
    from ftop_msgs.msg import PoiArray, PointOfInterest
    from geometry_msgs.msg import Point

    message = PoiArray()
    message.header.frame_id = "map"
    count = rng.randint(2, 6)
    radius = rng.uniform(3.0, 15.0)
    spacing = rng.uniform(2.2, 8.0) * radius
    for k in range(count):
        message.pois.append(PointOfInterest(
            id=f"p{k}", position=Point(x=spacing * k, y=rng.uniform(-radius, radius), z=20.0),
            radius=radius * rng.uniform(0.8, 1.0), process_noise=rng.uniform(0.01, 1.0),
            measurement_noise=rng.uniform(5.0, 200.0),
        ))
    if rng.random() < invalid_share:
        kind = rng.randrange(4)
        if kind == 0:
            message.pois[0].radius = -1.0
        elif kind == 1:
            message.pois[-1].process_noise = math.nan
        elif kind == 2:
            message.pois[-1].id = message.pois[0].id
        else:
            message.pois = message.pois[:1]
    return message


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--messages", type=int, default=10_000)
    parser.add_argument("--interval", type=float, default=0.02, help="s between messages")
    parser.add_argument("--warmup", type=int, default=1_000, help="messages before the baseline")
    parser.add_argument("--report-every", type=int, default=500)
    parser.add_argument("--invalid-share", type=float, default=0.2)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--domain", type=int, default=100 + os.getpid() % 100)
    parser.add_argument("--node-log", help="write planner_node's output to this file")
    args = parser.parse_args()
    _isolate(args.domain)

    import rclpy
    from ftop_msgs.msg import PoiArray
    from ftop_msgs.msg import Trajectory as TrajectoryMsg
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions

    env = dict(os.environ)
    env.pop(_BOOTSTRAP_GUARD, None)
    # Run from a neutral directory, so that the installed package or PYTHONPATH decides which
    # code runs (from the repository root, `python -m` would import the work tree's).
    neutral = tempfile.mkdtemp(prefix="bench_planner_rss_")
    code = subprocess.run(
        [sys.executable, "-c", "import ftop_ros; print(ftop_ros.__file__)"], env=env,
        cwd=neutral, capture_output=True, text=True, check=True,
    ).stdout.strip()
    log = open(args.node_log, "w") if args.node_log else subprocess.DEVNULL  # noqa: SIM115
    node_process = subprocess.Popen(
        [sys.executable, "-m", "ftop_ros.planner_node"], env=env, cwd=neutral,
        stdout=log, stderr=subprocess.STDOUT,
    )
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    client = rclpy.create_node("bench_planner_rss")
    publisher = client.create_publisher(PoiArray, "pois", 10)
    trajectories = [0]
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    client.create_subscription(
        TrajectoryMsg, "trajectory",
        lambda _: trajectories.__setitem__(0, trajectories[0] + 1), latched,
    )
    parameters = AsyncParameterClient(client, "planner_node")
    rng = random.Random(args.seed)
    try:
        deadline = time.monotonic() + 30.0
        while publisher.get_subscription_count() == 0:
            if time.monotonic() > deadline or node_process.poll() is not None:
                raise SystemExit("planner_node did not come up")
            rclpy.spin_once(client, timeout_sec=0.05)
        start_rss = _rss_mb(node_process.pid)
        print(f"planner_node ({code}) pid {node_process.pid}, RSS at start {start_rss:.1f} MB "
              f"(interval {args.interval} s, {args.invalid_share:.0%} invalid)")
        print(f"{'messages':>9} {'RSS MB':>8} {'trajectories':>13} {'elapsed s':>10}")
        baseline = None
        began = time.monotonic()
        for number in range(1, args.messages + 1):
            publisher.publish(_poi_array(rng, args.invalid_share))
            if number % 97 == 0:  # now and then a parameter change (a replan)
                parameters.set_parameters(
                    [Parameter("v_max", value=rng.choice([12.0, 14.0, 16.0]))]
                )
            until = time.monotonic() + args.interval
            while True:
                left = until - time.monotonic()
                if left <= 0:
                    break
                rclpy.spin_once(client, timeout_sec=left)
            if node_process.poll() is not None:
                raise SystemExit(f"planner_node ended with status {node_process.returncode}")
            if number == args.warmup:
                baseline = _rss_mb(node_process.pid)
            if number % args.report_every == 0:
                print(f"{number:>9} {_rss_mb(node_process.pid):>8.1f} {trajectories[0]:>13} "
                      f"{time.monotonic() - began:>10.1f}", flush=True)
        end_rss = _rss_mb(node_process.pid)
        if baseline is not None:
            print(f"growth after warm-up ({args.warmup} -> {args.messages} messages): "
                  f"{end_rss - baseline:+.1f} MB; from start: {end_rss - start_rss:+.1f} MB; "
                  f"{trajectories[0]} trajectories")
    finally:
        node_process.terminate()
        try:
            node_process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            node_process.kill()
        client.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
