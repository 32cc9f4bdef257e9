"""``ftop_demo`` (``make demo``): a whole monitoring mission, flown over MAVLink, with a report.

Separate processes talking over DDS and MAVLink, started with :mod:`ftop_ros.launcher` (``ros2
launch`` is not pip-installable; ``launch/demo.launch.py`` starts the same nodes with the same
parameters under a full ROS install):

- the vehicle: ``sitl_vehicle`` (ftop's simulated ArduCopter, the default) or, with
  ``--autopilot arducopter``, a real ArduCopter SITL (found in ``--arducopter PATH``,
  ``$FTOP_ARDUCOPTER``, ``arducopter`` on PATH or ``../shared/sitl/arducopter``), on loopback;
- ``tracker_node`` with ``auto_start``: mode, arming, take-off, then the trajectory;

every node with the parameters of ``config/demo.yaml`` (the launch file uses the same file);
- ``planner_node``: plans the scenario (its ``problem_file``) and replans when the POIs change;
- ``estimator_node`` and ``synthetic_field``: the per-POI Kalman filter fed by the measurements
  of a simulated phenomenon.

The demo process itself is a ROS node that records what the mission does (poses, setpoints,
tracker state, trajectories, estimates, the field's truth), prints progress, publishes a
changed POI set after the first complete loop (a mid-flight replan: the report shows the switch
and the new loop), and stops when every trajectory has been flown for the loops asked. Then it
stops every process (the tracker holds position, as its ``on_exit`` says), prints the report of
:func:`ftop_core.evaluation.mission.mission_report`, writes ``report.json``, ``mission.png`` and
``processes.log`` into ``--output``, and exits 0 only when the mission met its plan (1 when it
did not, 2 for bad arguments, 130 on Ctrl-C, which stops everything cleanly too).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import shutil
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ftop_core.evaluation.mission import (
    FlownPlan,
    MissionCriteria,
    MissionRecord,
    PoiDisc,
    format_report,
    mission_report,
)
from ftop_core.planning.problem import Problem, ProblemError, load_problem
from ftop_core.stop_signals import stop_on_signals
from ftop_ros.launcher import Launcher, ProcessSpec, ros_args

__all__ = ["main"]

EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130

_NS = 1_000_000_000
MAVLINK_PORT = 14550


def _share_dir() -> Path:
    """Where the scenarios are: the source tree next to this file, or the installed share."""
    source = Path(__file__).resolve().parents[1] / "config" / "scenarios"
    if source.is_dir():
        return source
    return Path(sys.prefix) / "share" / "ftop_ros" / "config" / "scenarios"


def find_arducopter(explicit: str | None) -> Path | None:
    """The ArduCopter SITL binary.

    In this order: the argument, ``$FTOP_ARDUCOPTER``, ``arducopter`` on PATH, then
    ``../shared/sitl/arducopter`` next to the project's root (the working directory of
    ``make demo``, or the source tree this module runs from).
    """
    candidates = [explicit, os.environ.get("FTOP_ARDUCOPTER"), shutil.which("arducopter")]
    for root in (Path.cwd(), Path(__file__).resolve().parents[1]):
        candidates.append(str(root.parent / "shared" / "sitl" / "arducopter"))
    for candidate in candidates:
        if candidate and Path(candidate).is_file() and os.access(candidate, os.X_OK):
            return Path(candidate).resolve()
    return None


def _executable(name: str) -> str:
    local = Path(sys.executable).parent / name
    return str(local) if local.exists() else name


@dataclass
class _Recording:
    """Messages of the mission, converted to plain numbers as they arrive (ns stamps)."""

    pose: list[tuple[int, float, float, float]] = field(default_factory=list)
    setpoint: list[tuple[int, float, float, float]] = field(default_factory=list)
    phases: list[tuple[int, str]] = field(default_factory=list)
    trajectories: dict[int, Any] = field(default_factory=dict)  # id -> (msg, arrival ns)
    estimates: list[tuple[int, dict[str, tuple[float, float, float]]]] = field(
        default_factory=list)
    truth: dict[int, dict[str, float]] = field(default_factory=dict)
    last_state: Any = None
    planner_status: Any = None


class _Recorder:
    """The demo's own ROS node: subscriptions that fill a :class:`_Recording`."""

    def __init__(self, context: Any) -> None:
        import rclpy
        from ftop_msgs.msg import (
            PlannerStatus,
            PoiArray,
            PoiEstimateArray,
            PoiValues,
            TrackerState,
        )
        from ftop_msgs.msg import Trajectory as TrajectoryMsg
        from geometry_msgs.msg import PoseStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        self.node = rclpy.create_node("ftop_demo", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.data = _Recording()
        stream = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200,
                            reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.VOLATILE)
        latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node.create_subscription(PoseStamped, "pose", self._on_pose, stream)
        self.node.create_subscription(PoseStamped, "setpoint", self._on_setpoint, stream)
        self.node.create_subscription(TrackerState, "state", self._on_state, latched)
        self.node.create_subscription(TrajectoryMsg, "trajectory", self._on_trajectory, latched)
        self.node.create_subscription(PoiEstimateArray, "estimates", self._on_estimates, stream)
        self.node.create_subscription(PoiValues, "field_truth", self._on_truth, stream)
        self.node.create_subscription(PlannerStatus, "status", self._on_status, latched)
        self.pois_pub = self.node.create_publisher(PoiArray, "pois", QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.tracking_phase = TrackerState.PHASE_TRACKING

    @staticmethod
    def _stamp(header: Any) -> int:
        return int(header.stamp.sec) * _NS + int(header.stamp.nanosec)

    def _on_pose(self, message: Any) -> None:
        p = message.pose.position
        self.data.pose.append((self._stamp(message.header), p.x, p.y, p.z))

    def _on_setpoint(self, message: Any) -> None:
        p = message.pose.position
        self.data.setpoint.append((self._stamp(message.header), p.x, p.y, p.z))

    def _on_state(self, message: Any) -> None:
        self.data.last_state = message
        name = message.phase_name
        if not self.data.phases or self.data.phases[-1][1] != name:
            self.data.phases.append((self._stamp(message.header), name))

    def _on_trajectory(self, message: Any) -> None:
        self.data.trajectories.setdefault(int(message.trajectory_id), message)

    def _on_estimates(self, message: Any) -> None:
        values = {e.id: (e.mean, e.variance, e.prior_variance) for e in message.estimates}
        self.data.estimates.append((self._stamp(message.header), values))

    def _on_truth(self, message: Any) -> None:
        self.data.truth[self._stamp(message.header)] = dict(
            zip(message.poi_ids, message.values, strict=True))

    def _on_status(self, message: Any) -> None:
        self.data.planner_status = message

    def now_ns(self) -> int:
        """The demo node's clock, ns."""
        return int(self.node.get_clock().now().nanoseconds)

    def spin(self, seconds: float) -> None:
        """Process callbacks for about ``seconds``."""
        deadline = time.monotonic() + seconds
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return
            self.executor.spin_once(timeout_sec=min(remaining, 0.05))

    def publish_pois(self, problem: Problem, frame_id: str) -> None:
        """Publish ``problem``'s POIs on ``pois``."""
        from ftop_ros.conversions import poi_array_from_problem

        self.pois_pub.publish(poi_array_from_problem(problem, frame_id=frame_id,
                                                     stamp_ns=self.now_ns()))


def _trajectory_timing(message: Any) -> tuple[int, float, float]:
    """(start ns, transition duration s, period s) of a Trajectory message."""
    start = int(message.start_stamp.sec) * _NS + int(message.start_stamp.nanosec)
    return start, float(message.transition_duration), float(message.period)


def _tracking_intervals(phases: Sequence[tuple[int, str]], end_ns: int) -> list[tuple[int, int]]:
    intervals = []
    for (stamp, name), following in zip(phases, [*phases[1:], (end_ns, "")], strict=False):
        if name == "tracking":
            intervals.append((stamp, following[0]))
    return intervals


def _tracked_loops(data: _Recording, now_ns: int) -> dict[int, int]:
    """Trajectory id -> number of loops flown entirely while tracking so far."""
    intervals = _tracking_intervals(data.phases, now_ns)
    ids = sorted(data.trajectories)
    out = {}
    for number, trajectory_id in enumerate(ids):
        start, transition, period = _trajectory_timing(data.trajectories[trajectory_id])
        end = (_trajectory_timing(data.trajectories[ids[number + 1]])[0]
               if number + 1 < len(ids) else now_ns)
        loop_start = start + int(transition * _NS)
        total = 0.0
        for a, b in intervals:  # the first tracking interval on this loop, as the report
            a, b = max(a, loop_start), min(b, end)
            if b > a:
                total = (b - a) / _NS
                break
        out[trajectory_id] = int(total // period) if period > 0 else 0
    return out


def _record(data: _Recording, problems: dict[str, Problem], origin_ns: int, end_ns: int,
            ) -> MissionRecord:
    """The :class:`MissionRecord` of a recording (seconds since ``origin_ns``)."""
    from ftop_ros.conversions import trajectory_from_msg

    def seconds(stamp: int) -> float:
        return (stamp - origin_ns) / _NS

    every_poi = {}
    for problem in problems.values():
        every_poi.update({p.id: p for p in problem.pois})
    plans = []
    for trajectory_id in sorted(data.trajectories):
        message = data.trajectories[trajectory_id]
        start, _, _ = _trajectory_timing(message)
        discs = tuple(PoiDisc(i, (every_poi[i].position[0], every_poi[i].position[1]),
                              every_poi[i].radius) for i in message.poi_ids if i in every_poi)
        plans.append(FlownPlan(
            trajectory_id, seconds(start), trajectory_from_msg(message), discs,
            dict(zip(message.poi_ids, message.peak_variance, strict=True)), float(message.v_max),
        ))
    pose = np.array(sorted(data.pose), dtype=float).reshape(-1, 4)
    setpoint = np.array(sorted(data.setpoint), dtype=float).reshape(-1, 4)
    estimates = sorted(data.estimates, key=lambda item: item[0])
    sample_ns = [stamp for stamp, _ in estimates]
    ids = sorted({i for _, values in estimates for i in values})
    series = {name: {i: np.full(len(estimates), np.nan) for i in ids}
              for name in ("mean", "variance", "prior")}
    truth = {i: np.full(len(estimates), np.nan) for i in ids} if data.truth else {}
    for k, (stamp, values) in enumerate(estimates):
        for poi_id, (mean, variance, prior) in values.items():
            series["mean"][poi_id][k] = mean
            series["variance"][poi_id][k] = variance
            series["prior"][poi_id][k] = prior
        for poi_id, value in data.truth.get(stamp, {}).items():
            if poi_id in truth:
                truth[poi_id][k] = value
    return MissionRecord(
        plans=plans,
        pose_time=(pose[:, 0] - origin_ns) / _NS, pose_position=pose[:, 1:],
        setpoint_time=(setpoint[:, 0] - origin_ns) / _NS, setpoint_position=setpoint[:, 1:],
        tracking=[(seconds(a), seconds(b)) for a, b in _tracking_intervals(data.phases, end_ns)],
        sample_time=np.array([seconds(s) for s in sample_ns]),
        variance=series["variance"], prior_variance=series["prior"], mean=series["mean"],
        truth=truth, end=seconds(end_ns),
    )


def _report_json(report: Any, record: MissionRecord) -> dict[str, Any]:
    def clean(value: float) -> float | None:
        return float(value) if math.isfinite(value) else None

    return {
        "format": "ftop.mission_report", "version": 1,
        "met_plan": report.met_plan, "failures": list(report.failures),
        "loops": [{"trajectory_id": loop.trajectory_id, "loop": loop.index + 1,
                   "start_s": loop.start, "end_s": loop.end, "coverage": loop.coverage,
                   "missed": list(loop.missed)} for loop in report.loops],
        "switches": [{"time_s": s.time, "from": s.from_id, "to": s.to_id,
                      "max_setpoint_step_m": s.max_step, "allowed_step_m": s.allowed_step,
                      "smooth": s.smooth} for s in report.switches],
        "variance": [{"trajectory_id": plan.trajectory_id, "poi": poi_id,
                      "flown_peak": peak, "bound": float(plan.bounds.get(poi_id, math.nan)),
                      "ratio": peak / float(plan.bounds.get(poi_id, math.nan))}
                     for plan in record.plans
                     for poi_id, peak in report.flown_peak.get(plan.trajectory_id, {}).items()],
        "worst_ratio": report.worst_ratio, "worst_poi": report.worst_poi,
        "tracking_rms_m": clean(report.tracking_rms), "tracking_max_m": clean(report.tracking_max),
        "tracking_samples": report.tracking_samples,
        "nees": None if report.nees is None else {
            "statistic": report.nees.statistic, "terms": report.nees.terms,
            "mean": report.nees.mean, "lower": float(report.nees.lower),
            "upper": float(report.nees.upper), "dof": report.nees.dof,
            "confidence": report.nees.confidence, "passed": bool(report.nees.passed)},
    }


class _Stop(Exception):
    """SIGINT or SIGTERM arrived."""


def _config_dir() -> Path:
    """config/ of the source tree next to this file, or of the installed share."""
    return _share_dir().parent


def _node_command(executable: str, node: str, params_file: Path,
                  parameters: dict[str, object] | None = None) -> list[str]:
    """A node's command line: the demo's parameter file, then per-run overrides.

    The overrides come after the file, so that they win (rcl applies them in order).
    """
    return [_executable(executable), "--ros-args", "-r", f"__node:={node}",
            "--params-file", str(params_file), *ros_args(parameters)[1:]]


def _vehicle_spec(args: argparse.Namespace, params_file: Path, work: Path) -> ProcessSpec:
    if args.autopilot == "arducopter":
        binary = find_arducopter(args.arducopter)
        assert binary is not None  # checked by main
        defaults = binary.parent / "copter.parm"
        scratch = work / "arducopter"
        scratch.mkdir(parents=True, exist_ok=True)
        command = [str(binary), "--model", "+", "--speedup", "1", "-I", "0", "-w",
                   "--home", "-35.363261,149.165230,584,0",
                   "--serial0", f"udpclient:127.0.0.1:{MAVLINK_PORT}"]
        if defaults.is_file():
            command[1:1] = ["--defaults", str(defaults)]
        return ProcessSpec("arducopter", command, cwd=str(scratch), stop_timeout=5.0)
    return ProcessSpec("sitl_vehicle",
                       _node_command("sitl_vehicle", "sitl_vehicle", params_file),
                       stop_timeout=5.0)


def _node_specs(
    args: argparse.Namespace, problem_file: Path, params_file: Path
) -> list[ProcessSpec]:
    problem = {"problem_file": str(problem_file)}
    return [
        ProcessSpec("tracker", _node_command("tracker_node", "tracker_node", params_file),
                    stop_timeout=20.0),
        ProcessSpec("planner", _node_command("planner_node", "planner_node", params_file,
                                             problem)),
        ProcessSpec("estimator", _node_command("estimator_node", "estimator_node",
                                               params_file, problem)),
        ProcessSpec("field", _node_command("synthetic_field", "synthetic_field", params_file,
                                           {**problem, "seed": int(args.seed)})),
    ]


def _progress(data: _Recording, elapsed: float, loops: dict[int, int]) -> str:
    state = data.last_state
    phase = state.phase_name if state is not None else "starting"
    trajectory = f", trajectory {max(data.trajectories)}" if data.trajectories else ""
    flown = ", ".join(f"{loops[i]} loop(s) of {i}" for i in sorted(loops)) or "no loop yet"
    variance = ""
    if data.estimates:
        worst = max(v[2] for v in data.estimates[-1][1].values()) if data.estimates[-1][1] else 0
        variance = f", max variance {worst:.3g}"
    return f"[demo] {elapsed:5.0f} s: {phase}{trajectory}; {flown}{variance}"


def run(args: argparse.Namespace) -> int:
    """Fly the mission; returns the exit status."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    scenario = Path(args.scenario)
    problem = load_problem(scenario)
    replan = None if args.replan in (None, "", "none") else load_problem(args.replan)
    output = Path(args.output)
    output.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    frame_id = "map"
    problems = {"initial": problem, **({"replan": replan} if replan else {})}

    stop = stop_on_signals()

    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    interrupted = False
    log = output / "processes.log"
    log.unlink(missing_ok=True)
    echo = print if args.verbose else None
    launcher = Launcher(log_path=log, echo=echo)
    recorder = _Recorder(context)
    origin_ns = recorder.now_ns()
    started = time.monotonic()
    end_ns = origin_ns
    try:
        print(f"[demo] {len(problem.pois)} POIs from {scenario}; vehicle: {args.autopilot}; "
              f"logs in {log}", flush=True)
        params_file = Path(args.params_file)
        launcher.start(_vehicle_spec(args, params_file, output))
        for spec in _node_specs(args, scenario, params_file):
            launcher.start(spec)
        published_replan = replan is None
        replaced = 0  # the trajectory in force when the changed POIs were sent
        last_progress = 0.0
        while True:
            if stop.is_set():
                raise _Stop
            recorder.spin(0.1)
            elapsed = time.monotonic() - started
            dead = launcher.failed()
            if dead:
                raise RuntimeError(f"{dead[0].name} exited with {dead[0].process.returncode}; "
                                   f"see {log}")
            data = recorder.data
            loops = _tracked_loops(data, recorder.now_ns())
            ids = sorted(data.trajectories)
            current = ids[-1] if ids else None
            if (not published_replan and current is not None
                    and loops.get(current, 0) >= args.loops_before_replan):
                recorder.publish_pois(replan, frame_id)
                published_replan = True
                replaced = current
                print(f"[demo] {elapsed:5.0f} s: {loops[current]} loop(s) of trajectory "
                      f"{current} flown; changed POI set ({len(replan.pois)} POIs) sent: "
                      "replanning in flight", flush=True)
            if replan is None:
                done = current is not None and loops.get(current, 0) >= args.loops_before_replan
            else:
                done = (published_replan and current is not None and current > replaced
                        and loops.get(current, 0) >= args.loops_after_replan)
            if done:
                print(f"[demo] {elapsed:5.0f} s: done", flush=True)
                break
            if elapsed - last_progress >= args.progress_interval:
                last_progress = elapsed
                print(_progress(data, elapsed, loops), flush=True)
            if elapsed > args.timeout:
                print(f"[demo] {elapsed:5.0f} s: timed out (--timeout {args.timeout:g} s)",
                      flush=True)
                break
        end_ns = recorder.now_ns()
    except _Stop:
        interrupted = True
        end_ns = recorder.now_ns()
        print("[demo] interrupted: stopping every process", file=sys.stderr, flush=True)
    finally:
        codes = launcher.stop_all()
        launcher.__exit__(None, None, None)
        recorder.node.destroy_node()
        context.try_shutdown()
    if interrupted:
        return EXIT_INTERRUPTED
    unclean = {name: code for name, code in codes.items() if code not in (0, -signal.SIGINT)}
    record = _record(recorder.data, problems, origin_ns, end_ns)
    criteria = MissionCriteria(min_loops=args.loops_before_replan + (
        args.loops_after_replan if replan else 0))
    report = mission_report(record, criteria)
    text = format_report(report, record)
    print(text, flush=True)
    summary = _report_json(report, record)
    summary["process_exit_codes"] = codes
    (output / "report.json").write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")
    if record.plans and record.pose_time.size:
        from ftop_core.evaluation.mission_plot import plot_mission

        plot_mission(record, report, output / "mission.png")
        print(f"[demo] wrote {output / 'report.json'} and {output / 'mission.png'}", flush=True)
    if unclean:
        print(f"[demo] processes that did not exit cleanly: {unclean}", flush=True)
    return 0 if report.met_plan and not unclean else EXIT_FAILED


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``ftop_demo``."""
    share = _share_dir()
    parser = argparse.ArgumentParser(
        prog="ftop_demo", description="Fly a whole ftop monitoring mission and report on it.")
    parser.add_argument("--autopilot", choices=("sitl_vehicle", "arducopter"),
                        default="sitl_vehicle",
                        help="the MAVLink vehicle: ftop's stand-in (default) or a real "
                             "ArduCopter SITL")
    parser.add_argument("--arducopter", help="path of the ArduCopter SITL binary")
    parser.add_argument("--scenario", default=str(share / "demo.yaml"),
                        help="problem YAML of the mission (default: the demo scenario)")
    parser.add_argument("--replan", default=str(share / "demo_replan.yaml"),
                        help="problem YAML whose POIs are sent mid-flight ('none': no replan)")
    parser.add_argument("--loops-before-replan", type=int, default=1,
                        help="complete loops of the first trajectory before the replan")
    parser.add_argument("--loops-after-replan", type=int, default=1,
                        help="complete loops of the new trajectory before the end")
    parser.add_argument("--params-file", default=str(_config_dir() / "demo.yaml"),
                        help="ROS parameter file of the nodes (default: config/demo.yaml)")
    parser.add_argument("--seed", type=int, default=1, help="seed of the synthetic field")
    parser.add_argument("--output", default="demo-output", help="directory for the report")
    parser.add_argument("--timeout", type=float, default=300.0, help="give up after, s")
    parser.add_argument("--progress-interval", type=float, default=5.0,
                        help="seconds between progress lines")
    parser.add_argument("--verbose", action="store_true", help="echo every process's output")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ftop_demo``."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.autopilot == "arducopter" and find_arducopter(args.arducopter) is None:
        print("ftop_demo: error: no ArduCopter SITL found: give --arducopter PATH, set "
              "FTOP_ARDUCOPTER, put arducopter on PATH or provide ../shared/sitl/arducopter",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    for flag, value in (("--loops-before-replan", args.loops_before_replan),
                        ("--loops-after-replan", args.loops_after_replan)):
        if value < 1:
            print(f"ftop_demo: error: {flag}: must be >= 1, got {value}", file=sys.stderr)
            return EXIT_BAD_INPUT
    try:
        return run(args)
    except ProblemError as error:
        print(f"ftop_demo: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except RuntimeError as error:
        print(f"ftop_demo: error: {error}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        with contextlib.suppress(Exception):
            print("ftop_demo: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
