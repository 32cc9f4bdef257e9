"""Tracking RMS of the three-node chain at its defaults on the real SITLs, over random layouts.

For each autopilot (``--autopilots px4,arducopter``) and each seed: a fresh SITL (PX4 SIH of
``../shared/px4``, ArduCopter of ``../shared/sitl``), planner_node at 5 m/s, a_max 2, j_max 5
over 5 POIs laid out at random by the seed (a 25-45 m field, at least 9 m apart), and
tracker_node with only ``mavlink_url``, ``auto_start`` and ``takeoff_altitude`` (the autopilot
auto-detected, every other parameter at its default). Measured by this process from its own
MAVLink observer on a second link (not the tracker's telemetry) against the trajectory
messages, as tests/test_tracker_sitl.py does:

- ``loop``: horizontal RMS (and max) over the first whole loop after ``tracking`` began;
- ``replan``: 2-3 POIs moved 3-6 m: the RMS from 3 s before the switch to 4 s after the
  transition;
- ``start``: seconds from the tracker's start to ``tracking``; ``ff``: the tracker's last
  acceleration feed-forward line (its drag estimate on PX4).

Each flight holds the real-time lock (``/tmp/ftop-realtime.lock``, flock) while it flies.
Targets (issue 16): loop and replan <= 0.6 m on PX4 SIH, <= 0.4 m on ArduCopter.

Run: ``tests/in_private_netns.sh .venv/bin/python benchmarks/bench_tracking_sitl.py
[--seeds 1 2 3] [--autopilots px4,arducopter]`` (after ``make install``; 2-4 min a flight).
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import functools
import math
import random
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from ros_helpers import (  # noqa: E402
    PythonChild,
    child_env,
    ensure_ament_prefix_path,
    isolate_ros_environment,
    wait_for,
)

LOCK = "/tmp/ftop-realtime.lock"
ALTITUDE = 10.0
RADIUS = 4.0
LIMITS = {"v_max": 5.0, "a_max": 2.0, "j_max": 5.0}
BACKEND = {"px4": "px4", "arducopter": "arducopter"}


def layout(seed: int) -> tuple[list[tuple[float, float, float]], list[tuple[float, float, float]]]:
    """(POIs, replanned POIs) of a seed: (x, y, process noise), ENU m."""
    rng = random.Random(seed)
    side = rng.uniform(25.0, 45.0)
    points: list[tuple[float, float, float]] = []
    while len(points) < 5:
        x, y = rng.uniform(-side / 2, side / 2), rng.uniform(-side / 2, side / 2)
        if all(math.hypot(x - px, y - py) >= 9.0 for px, py, _ in points):
            points.append((round(x, 1), round(y, 1), round(rng.uniform(0.3, 0.8), 2)))
    while True:  # moved POIs must not overlap either (regions 4 m: centres 9 m apart)
        moved = list(points)
        for index in rng.sample(range(5), rng.choice((2, 3))):
            x, y, w = moved[index]
            angle, distance = rng.uniform(0, 2 * math.pi), rng.uniform(3.0, 6.0)
            moved[index] = (round(x + distance * math.cos(angle), 1),
                            round(y + distance * math.sin(angle), 1), w)
        if all(math.hypot(a[0] - b[0], a[1] - b[1]) >= 9.0
               for i, a in enumerate(moved) for b in moved[i + 1:]):
            return points, moved


def best_lag(session, since: float, until: float) -> tuple[float, float]:
    """(lag s, RMS m): the reference's time shift that best explains the observed positions.

    The RMS left at that shift says how much of the error is a pure lag.
    """
    samples = session.positions(since, until)
    best = (0.0, math.inf)
    for lag in np.arange(-0.1, 0.6, 0.01):
        errors = []
        for t, position, _ in samples:
            reference = session.ros.reference(t - lag)
            if reference is not None:
                errors.append(float(np.hypot(*(position - reference)[:2])))
        rms = float(np.sqrt(np.mean(np.square(errors)))) if errors else math.inf
        if rms < best[1]:
            best = (round(float(lag), 2), round(rms, 3))
    return best


@contextlib.contextmanager
def realtime_lock():
    """Hold the machine's real-time lock (other helpers' SITL runs wait)."""
    with open(LOCK, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def fly(autopilot: str, seed: int, context, wind: float = 0.0) -> dict[str, object]:
    """One flight; its numbers (``wind``: ArduCopter's simulated wind, m/s from the north-east)."""
    import test_tracker_sitl as chain
    from vehicles import BACKENDS, Observer

    from ftop_core.planning.problem import save_problem
    from ftop_ros.conversions import time_to_ns

    points, moved = layout(seed)
    launcher = BACKENDS[BACKEND[autopilot]][0]
    if wind > 0.0:
        if autopilot != "arducopter":
            raise ValueError("--wind: only the ArduCopter SITL simulates wind here")
        launcher = functools.partial(launcher, parameters={
            "SIM_WIND_SPD": wind, "SIM_WIND_DIR": 45.0, "SIM_WIND_TURB": wind / 5.0})
    scratch = Path(tempfile.mkdtemp(prefix=f"bench_{autopilot}_{seed}_"))
    result: dict[str, object] = {"autopilot": autopilot, "seed": seed, "wind_m_s": wind}
    with launcher(scratch) as vehicle, Observer(vehicle.observer_url) as observer:
        ros = chain.RosSide(context)
        session = chain.Flight(vehicle, observer, ros, scratch)
        planner = tracker = None
        try:
            path = scratch / "problem.yaml"
            save_problem(chain.problem(points), path)
            command = [chain.executable("planner_node"), "--ros-args", "-p",
                       f"problem_file:={path}", "-p", f"altitude:={ALTITUDE}", "-p",
                       "planning_budget_s:=3.0"]
            for key, value in LIMITS.items():
                command += ["-p", f"{key}:={value}"]
            planner = PythonChild.from_command(command, env=child_env()).start()
            started = time.time()
            tracker = PythonChild.from_command(
                [chain.executable("tracker_node"), "--ros-args", "-p",
                 f"mavlink_url:={vehicle.mavlink_url}", "-p", "auto_start:=true", "-p",
                 f"takeoff_altitude:={ALTITUDE}"], env=child_env()).start()
            first = ros.wait_state(lambda s: s.phase_name == "tracking", 180.0,
                                   "tracking after the auto start")
            since = chain.stamp(first)
            result["start_s"] = round(since - started, 1)
            trajectory = ros.trajectories[-1][1]
            end = since + trajectory.period
            wait_for(lambda: time.time() > end + 0.5, trajectory.period + 30.0,
                     what="one whole loop")
            errors = session.horizontal_errors(since, end)
            result["period_s"] = round(trajectory.period, 1)
            result["loop_rms_m"] = round(float(np.sqrt(np.mean(errors**2))), 3)
            result["loop_max_m"] = round(float(errors.max()), 3)
            late = session.horizontal_errors(since + 5.0, end)
            result["loop_after_5s_rms_m"] = round(float(np.sqrt(np.mean(late**2))), 3)
            result["lag_s"], result["rms_at_lag_m"] = best_lag(session, since, end)
            left = [s.phase_name for s in list(ros.states)
                    if since <= chain.stamp(s) <= end and s.phase_name != "tracking"]
            result["left_tracking"] = sorted(set(left))
            positions = np.array([p for _, p, _ in session.positions(since, end)])
            result["pois_entered"] = sum(
                bool(np.hypot(positions[:, 0] - x, positions[:, 1] - y).min() <= RADIUS)
                for x, y, _ in points)
            current = trajectory.trajectory_id
            ros.publish_pois(moved)
            new = ros.trajectory_after(current)
            switch = time_to_ns(new.start_stamp) * 1e-9
            after = switch + new.transition_duration + 4.0
            wait_for(lambda: time.time() > after, after - time.time() + 30.0,
                     what="the replan flown")
            errors = session.horizontal_errors(switch - 3.0, after)
            result["replan_rms_m"] = round(float(np.sqrt(np.mean(errors**2))), 3)
            result["replan_phases"] = sorted({s.phase_name for s in list(ros.states)
                                              if switch - 3.0 <= chain.stamp(s) <= after})
            result["transition_s"] = round(new.transition_duration, 1)
            result["replan_max_m"] = round(float(errors.max()), 3)
        finally:
            for child in (tracker, planner):
                if child is not None:
                    child.stop()
            if tracker is not None:
                tracker.describe()  # collects the output lines not read yet
                lines = [line for line in tracker.output if "acceleration feed-forward" in line]
                result["ff"] = lines[-1].split("feed-forward", 1)[1].strip() if lines else ""
            ros.close()
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--autopilots", default="px4,arducopter")
    parser.add_argument("--wind", type=float, default=0.0,
                        help="ArduCopter SITL wind, m/s (SIM_WIND_SPD; direction 45 deg, "
                             "turbulence a fifth of it)")
    args = parser.parse_args()
    isolate_ros_environment()
    ensure_ament_prefix_path()
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    rows = []
    try:
        for autopilot in args.autopilots.split(","):
            for seed in args.seeds:
                with realtime_lock():
                    try:
                        row = fly(autopilot, seed, context, args.wind)
                    except Exception as error:  # noqa: BLE001 - reported, the next flight runs
                        row = {"autopilot": autopilot, "seed": seed,
                               "error": str(error)[:300]}
                rows.append(row)
                print(row, flush=True)
    finally:
        context.try_shutdown()
    print(f"{'autopilot':>10} {'seed':>4} {'start s':>7} {'loop RMS':>8} {'loop max':>8} "
          f"{'replan RMS':>10} {'POIs':>4}  feed-forward")
    for row in rows:
        if "error" in row:
            print(f"{row['autopilot']:>10} {row['seed']:>4}  error: {row['error']}")
            continue
        print(f"{row['autopilot']:>10} {row['seed']:>4} {row['start_s']:>7} "
              f"{row['loop_rms_m']:>8.3f} {row['loop_max_m']:>8.3f} {row['replan_rms_m']:>10.3f} "
              f"{row['pois_entered']:>4}  {row.get('ff', '')}")
    print("targets: PX4 SIH <= 0.6 m, ArduCopter <= 0.4 m (loop and replan)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
