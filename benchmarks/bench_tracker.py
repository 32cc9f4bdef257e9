"""Setpoint stream of the tracker: interval p50/p99, CPU share, evaluation-to-wire latency.

The tracker (ftop_core.mavlink.tracker.Tracker, no ROS) flies a 5-POI plan against a MAVLink
peer in another process that claims to be a PX4 vehicle in OFFBOARD, armed and airborne
(HEARTBEAT, LOCAL_POSITION_NED at 25 Hz) and timestamps every SET_POSITION_TARGET_LOCAL_NED it
receives: the kernel's receive timestamp of the datagram (SO_TIMESTAMPNS, as CLOCK_MONOTONIC,
shared by both processes), so the peer's own late wake-ups under load do not count. For each
setpoint rate it runs without load, with load (busy processes, one per core by default) and with
load and the I/O thread at SCHED_FIFO ``--priority`` (tracker_node's
``setpoint_thread_priority``; needs CAP_SYS_NICE, else the row says it ran normally), and
prints:

- interval p50 / p99 / max between consecutive setpoints as the peer received them (goal: p99
  within 2 ms of the period);
- the tracker process's CPU share (CPU time / wall time);
- the same intervals for a bare process that only sends a datagram on the same deadlines
  (``baseline``): what the machine's scheduler allows at that moment;
- latency from the start of a tick (trajectory evaluation) to the setpoint's bytes written to
  the socket, p50 / p99, and to their arrival at the peer, p50 / p99.

Run: ``.venv/bin/python benchmarks/bench_tracker.py [--seconds 20] [--rates 20,50]
[--load 2] [--priority 50]`` (inside ``tests/in_private_netns.sh`` to keep the UDP port private).
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import socket
import struct
import sys
import time

import numpy as np

os.environ.setdefault("MAVLINK20", "1")

# Linux's SO_TIMESTAMPNS (= SCM_TIMESTAMPNS); Python's socket module does not name it
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)


def kernel_arrival(ancillary) -> float:
    """CLOCK_MONOTONIC seconds of a datagram's kernel receive timestamp (SCM_TIMESTAMPNS)."""
    for level, kind, payload in ancillary:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
            seconds, nanoseconds = struct.unpack("qq", payload[:16])
            # realtime -> monotonic with the offset read now (both clocks tick alike)
            return seconds + nanoseconds * 1e-9 - (time.time() - time.monotonic())
    return time.monotonic()  # no timestamp: the time it was read


def peer(port: int, seconds: float, queue) -> None:
    """The vehicle: PX4 OFFBOARD, armed, in the air; records setpoint arrival times.

    Arrival times are the kernel's receive timestamps (SO_TIMESTAMPNS, taken when the datagram
    reaches the socket), converted to CLOCK_MONOTONIC: when this process itself wakes up late on a
    loaded machine, that is not counted against the tracker.
    """
    import select

    from pymavlink.dialects.v20 import ardupilotmega

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)

    class Wire:
        def write(self, data: bytes) -> None:
            sock.sendto(data, ("127.0.0.1", port))

    mav = ardupilotmega.MAVLink(Wire(), srcSystem=1, srcComponent=1)
    mav.robust_parsing = True
    offboard = 6 << 16
    arrivals = []
    end = time.monotonic() + seconds
    heartbeat = position = 0.0
    values = {"MPC_XY_VEL_MAX": 12.0, "MPC_ACC_HOR_MAX": 5.0, "MPC_TILTMAX_AIR": 45.0,
              "MPC_JERK_MAX": 8.0}
    while time.monotonic() < end:
        now = time.monotonic()
        if now - heartbeat >= 1.0:
            heartbeat = now
            mav.heartbeat_send(2, 12, 1 | 128, offboard, 4)
            mav.extended_sys_state_send(0, 2)
        if now - position >= 0.04:
            position = now
            mav.local_position_ned_send(int(now * 1000) & 0xFFFFFFFF, 14.0, 2.0, -10.0, 0.0,
                                        0.0, 0.0)
        if not select.select([sock], [], [], 0.01)[0]:
            continue
        data, ancillary, _, _ = sock.recvmsg(4096, socket.CMSG_SPACE(16))
        stamp = kernel_arrival(ancillary)
        for message in mav.parse_buffer(data) or []:
            kind = message.get_type()
            if kind == "SET_POSITION_TARGET_LOCAL_NED":
                arrivals.append(stamp)
            elif kind == "PARAM_REQUEST_READ" and message.param_id in values:
                name = message.param_id
                mav.param_value_send(name.encode(), values[name], 9, 4, 0)
    sock.close()
    queue.put(arrivals)


def bare_sender(port: int, rate: float, seconds: float) -> None:
    """Baseline: a thread-free loop that only sends a datagram on the same deadlines."""
    import select

    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    period = 1.0 / rate
    deadline = time.monotonic()
    end = deadline + seconds
    while deadline < end:
        wait = deadline - time.monotonic()
        if wait > 0:
            select.select([], [], [], wait)
        sender.sendto(b"x" * 53, ("127.0.0.1", port))
        deadline += period
    sender.close()


def baseline(rate: float, seconds: float, load: int) -> dict[str, float]:
    """Arrival intervals of :func:`bare_sender` (what the machine allows without ftop)."""
    context = multiprocessing.get_context("spawn")
    stop = context.Event()
    burners = [context.Process(target=burn, args=(stop,), daemon=True) for _ in range(load)]
    for process in burners:
        process.start()
    receiver = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    receiver.bind(("127.0.0.1", 0))
    receiver.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    receiver.settimeout(1.0)
    sender = context.Process(target=bare_sender,
                             args=(receiver.getsockname()[1], rate, seconds))
    sender.start()
    arrivals = []
    try:
        while True:
            _, ancillary, _, _ = receiver.recvmsg(100, socket.CMSG_SPACE(16))
            arrivals.append(kernel_arrival(ancillary))
    except TimeoutError:
        pass
    sender.join(timeout=5)
    stop.set()
    for process in burners:
        process.join(timeout=5)
    receiver.close()
    intervals = np.diff(arrivals) * 1000.0
    return {"p50": float(np.percentile(intervals, 50)),
            "p99": float(np.percentile(intervals, 99)), "max": float(intervals.max()),
            "count": len(arrivals)}


def free_udp_port() -> int:
    """A UDP port on loopback that is free now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def start_load(load: int):  # noqa: ANN201 (multiprocessing types)
    """``load`` busy processes (spawned) and the event that stops them."""
    context = multiprocessing.get_context("spawn")
    stop = context.Event()
    burners = [context.Process(target=burn, args=(stop,), daemon=True) for _ in range(load)]
    for process in burners:
        process.start()
    return stop, burners


def burn(stop) -> None:
    while not stop.is_set():
        sum(i * i for i in range(10000))


def mission():
    """The plan flown: 5 POIs inside PX4's default limits (v_max 5 m/s, a_max 2 m/s^2)."""
    from ftop_core.planning.plan import PlanOptions, plan
    from ftop_core.planning.problem import problem_from_dict

    points = [(2, 14, 0.5), (16, 16, 0.3), (22, 2, 0.8), (10, -9, 0.4), (-6, 0, 0.6)]
    problem = problem_from_dict({
        "sampling": {"rate_hz": 1.0},
        "vehicle": {"v_max": 5.0, "a_max": 2.0, "j_max": 5.0, "altitude": 10.0},
        "pois": [{"id": f"p{i}", "position": [x, y, 10.0], "radius": 4.0, "process_noise": w,
                  "measurement_noise": 40.0} for i, (x, y, w) in enumerate(points)],
    })
    return plan(problem, PlanOptions())


def scenario():
    from ftop_core.planning.transition import PrefixedTrajectory

    return PrefixedTrajectory(loop=mission().trajectory)


def measure(rate: float, seconds: float, load: int, trajectory, priority: int = 0
            ) -> dict[str, float]:
    from ftop_core.mavlink.flight import FlightConfig
    from ftop_core.mavlink.schedule import ScheduledTrajectory
    from ftop_core.mavlink.tracker import Tracker
    from ftop_core.planning.region import Limits

    port = free_udp_port()
    context = multiprocessing.get_context("spawn")
    stop, burners = start_load(load)
    queue = context.Queue()
    warmup = 12.0  # link up, parameters, join
    vehicle = context.Process(target=peer, args=(port, seconds + warmup + 2.0, queue))
    tracker = Tracker(f"udpin:127.0.0.1:{port}", system_id=1, component_id=191,
                      config=FlightConfig(setpoint_period=1.0 / rate), clock=time.time,
                      thread_priority=priority)
    vehicle.start()
    tracker.start()
    tracker.submit_trajectory(ScheduledTrajectory.create(
        1, time.time(), trajectory, declared=Limits(5.0, 2.0, 5.0), received_time=time.time()))
    deadline = time.monotonic() + warmup
    while time.monotonic() < deadline:
        record = tracker.latest()
        if record is not None and record.status.phase == "tracking":
            break
        time.sleep(0.05)
    phase = tracker.latest().status.phase if tracker.latest() else "none"
    tracker.latencies.clear()
    tracker.sent_times.clear()
    cpu0, wall0 = time.process_time(), time.monotonic()
    time.sleep(seconds)
    cpu, wall = time.process_time() - cpu0, time.monotonic() - wall0
    window = (wall0, wall0 + wall)
    latencies = np.array(tracker.latencies) * 1000.0
    evaluated = np.array([e for e, _ in tracker.sent_times])
    arrivals = np.array(queue.get(timeout=seconds + warmup + 30.0))
    vehicle.join(timeout=10)
    tracker.stop()
    stop.set()
    for process in burners:
        process.join(timeout=5)
    arrivals = arrivals[(arrivals >= window[0]) & (arrivals <= window[1])]
    intervals = np.diff(arrivals) * 1000.0
    inside = arrivals[arrivals >= evaluated[0]]
    before = evaluated[np.searchsorted(evaluated, inside, side="right") - 1]
    wire = (inside - before) * 1000.0
    return {
        "phase": phase,
        "sched": (f"fifo{tracker.link.realtime_priority}" if tracker.link.realtime_priority
                  else "normal"),
        "refused": tracker.link.scheduling_refused,
        "count": int(arrivals.size),
        "p50": float(np.percentile(intervals, 50)),
        "p99": float(np.percentile(intervals, 99)),
        "max": float(intervals.max()),
        "cpu": 100.0 * cpu / wall,
        "eval_to_write_p50": float(np.percentile(latencies, 50)),
        "eval_to_write_p99": float(np.percentile(latencies, 99)),
        "eval_to_arrival_p50": float(np.percentile(wire, 50)),
        "eval_to_arrival_p99": float(np.percentile(wire, 99)),
    }


def stream_arguments(description: str) -> argparse.ArgumentParser:
    """The options of both setpoint-stream benchmarks."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--rates", default="20,50")
    parser.add_argument("--load", type=int, default=os.cpu_count() or 2,
                        help="busy processes for the loaded runs (default: one per core)")
    parser.add_argument("--priority", type=int, default=50,
                        help="SCHED_FIFO priority of the I/O thread for a third, loaded run "
                             "(tracker_node's setpoint_thread_priority; 0: no such run)")
    return parser


def main() -> int:
    args = stream_arguments(__doc__.splitlines()[0]).parse_args()
    trajectory = scenario()
    print(f"{'rate':>5} {'load':>4} {'sched':>6} {'phase':>9} {'n':>5} {'p50 ms':>7} {'p99 ms':>7} "
          f"{'max ms':>7} {'cpu %':>6} {'eval->write p50/p99 ms':>23} "
          f"{'eval->arrival p50/p99 ms':>25}")
    for rate in (float(r) for r in args.rates.split(",")):
        for load, priority in ((0, 0), (args.load, 0), (args.load, args.priority)):
            if load == args.load and priority and not args.priority:
                continue
            if priority == 0:
                b = baseline(rate, args.seconds, load)
                print(f"{rate:5.0f} {load:4d} {'normal':>6} {'baseline':>9} {b['count']:5d} "
                      f"{b['p50']:7.2f} {b['p99']:7.2f} {b['max']:7.2f}   (a bare sender on "
                      "the same deadlines)")
            r = measure(rate, args.seconds, load, trajectory, priority)
            print(f"{rate:5.0f} {load:4d} {r['sched']:>6} {r['phase']:>9} "
                  f"{r['count']:5d} {r['p50']:7.2f} "
                  f"{r['p99']:7.2f} {r['max']:7.2f} {r['cpu']:6.1f} "
                  f"{r['eval_to_write_p50']:11.3f} / {r['eval_to_write_p99']:.3f} "
                  f"{r['eval_to_arrival_p50']:13.3f} / {r['eval_to_arrival_p99']:.3f}",
                  flush=True)
            if r["refused"]:
                print(f"      I/O thread: SCHED_FIFO {priority} refused: {r['refused']}")
    periods = ", ".join(f"{1000 / float(r):g}" for r in args.rates.split(","))
    print(f"goal: p99 within 2 ms of the period ({periods} ms); {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.2f} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
