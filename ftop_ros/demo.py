"""``ftop_demo`` (``make demo``): a whole monitoring mission, flown over MAVLink, with a report.

Separate processes talking over DDS and MAVLink, started with :mod:`ftop_ros.launcher` (``ros2
launch`` is not pip-installable; ``launch/demo.launch.py`` starts the same nodes with the same
parameters under a full ROS install):

- the vehicle: ``sitl_vehicle`` (ftop's simulated ArduCopter, the default) or, with
  ``--autopilot arducopter``, a real ArduCopter SITL (found in ``--arducopter PATH``,
  ``$FTOP_ARDUCOPTER``, ``arducopter`` on PATH or ``../shared/sitl/arducopter``), or, with
  ``--autopilot px4``, a real PX4 SITL with its SIH physics (``--px4 PATH``, ``$FTOP_PX4``,
  ``px4`` on PATH or ``../shared/px4/bin/px4``; its ``etc/`` start-up tree next to ``bin/``),
  on loopback;
- ``tracker_node`` with ``auto_start``: mode, arming, take-off, then the trajectory;

every node with the parameters of ``config/demo.yaml`` (the launch file uses the same file);
- ``planner_node``: plans the scenario (its ``problem_file``) and replans when the POIs change;
- ``estimator_node`` and ``synthetic_field``: the per-POI Kalman filter fed by the measurements
  of a simulated phenomenon;
- ``recorder_node``, started first and stopped last: the flight record of every mission topic,
  ``<output>/bag`` (rosbag2, MCAP storage; a record of an earlier run there is replaced).

The demo process itself is a ROS node that follows the tracker's state and the trajectories,
prints progress, publishes a changed POI set after the first complete loop (a mid-flight
replan: the report shows the switch and the new loop), and stops when every trajectory has been
flown for the loops asked. Then it stops every process (the tracker holds position, as its
``on_exit`` says; the recorder closes the record), computes the report from the record alone
(:func:`ftop_core.records.mission.report_from_record`, what ``ftop report <output>/bag``
computes), prints it, writes ``report.json``, ``mission.png`` and ``processes.log`` into
``--output``, and exits 0 only when the mission met its plan (1 when it did not, 2 for bad
arguments, 130 on Ctrl-C, which stops everything cleanly too).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ftop_core.evaluation.mission import MissionCriteria, format_report, report_json
from ftop_core.planning.problem import Problem, ProblemError, load_problem
from ftop_core.records.bag import RecordError
from ftop_core.records.mission import report_from_record, stamp_ns, tracked_loops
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


def find_px4(explicit: str | None) -> Path | None:
    """The PX4 SITL binary (``px4_sitl_default``, SIH), with its ``etc/`` at ``../etc``.

    In this order: the argument, ``$FTOP_PX4``, ``px4`` on PATH, then
    ``../shared/px4/bin/px4`` next to the project's root.
    """
    candidates = [explicit, os.environ.get("FTOP_PX4"), shutil.which("px4")]
    for root in (Path.cwd(), Path(__file__).resolve().parents[1]):
        candidates.append(str(root.parent / "shared" / "px4" / "bin" / "px4"))
    for candidate in candidates:
        if not candidate:
            continue
        path = Path(candidate).resolve()
        if path.is_file() and os.access(path, os.X_OK) and (path.parent.parent / "etc").is_dir():
            return path
    return None


def _px4_bin(binary: Path, target: Path) -> None:
    """A scratch bin/ of PX4's commands: ``px4`` and every ``px4-<command>`` linked to it.

    Some copies of a PX4 build carry the command links as 3-byte files holding ``px4``; the
    start-up script runs them by name from PATH, so they must be real links to the binary.
    """
    if target.exists():
        shutil.rmtree(target)
    target.mkdir(parents=True)
    for entry in sorted(binary.parent.iterdir()):
        stub = entry.name.startswith("px4-") and (entry.is_symlink() or (
            entry.is_file() and entry.stat().st_size < 8 and entry.read_bytes().strip() == b"px4"
        ))
        (target / entry.name).symlink_to(binary if entry.name == binary.name or stub else entry)


def _free_px4_instance() -> int:
    """A PX4 instance number 0..9 whose lock file (``/tmp/px4_lock-N``) no PX4 holds."""
    for instance in range(10):
        if not Path(f"/tmp/px4_lock-{instance}").exists():
            return instance
    raise RuntimeError("no free PX4 SITL instance (/tmp/px4_lock-0..9 all exist)")


def _executable(name: str) -> str:
    local = Path(sys.executable).parent / name
    return str(local) if local.exists() else name


@dataclass
class _Progress:
    """What the demo follows while flying (the report comes from the record, not from this)."""

    phases: list[tuple[int, str]] = field(default_factory=list)
    trajectories: dict[int, Any] = field(default_factory=dict)  # id -> first message
    last_state: Any = None
    worst_variance: float | None = None


class _Monitor:
    """The demo's own ROS node: follows the tracker and the planner, publishes the POIs."""

    def __init__(self, context: Any) -> None:
        import rclpy
        from ftop_msgs.msg import PoiArray, PoiEstimateArray, TrackerState
        from ftop_msgs.msg import Trajectory as TrajectoryMsg
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        self.node = rclpy.create_node("ftop_demo", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.data = _Progress()
        stream = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200,
                            reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.VOLATILE)
        latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node.create_subscription(TrackerState, "state", self._on_state, latched)
        self.node.create_subscription(TrajectoryMsg, "trajectory", self._on_trajectory, latched)
        self.node.create_subscription(PoiEstimateArray, "estimates", self._on_estimates, stream)
        self.pois_pub = self.node.create_publisher(PoiArray, "pois", QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))

    def _on_state(self, message: Any) -> None:
        self.data.last_state = message
        name = message.phase_name
        if not self.data.phases or self.data.phases[-1][1] != name:
            self.data.phases.append((stamp_ns(message.header), name))

    def _on_trajectory(self, message: Any) -> None:
        self.data.trajectories.setdefault(int(message.trajectory_id), message)

    def _on_estimates(self, message: Any) -> None:
        if message.estimates:
            self.data.worst_variance = max(e.prior_variance for e in message.estimates)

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
    if args.autopilot == "px4":
        binary = find_px4(args.px4)
        assert binary is not None  # checked by main
        scratch = work / "px4"
        bin_dir = scratch / "bin"
        _px4_bin(binary, bin_dir)
        state = scratch / "wd"  # parameters.bson, dataman, logs: fresh every run
        if state.exists():
            shutil.rmtree(state)
        state.mkdir(parents=True)
        command = [str(bin_dir / binary.name), "-d", "-i", str(args.px4_instance), "-w",
                   str(state), str(binary.parent.parent / "etc")]
        environment = {"PX4_SYS_AUTOSTART": "10040", "PX4_SIM_MODEL": "sihsim_quadx",
                       "PATH": f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}"}
        return ProcessSpec("px4", command, env=environment, cwd=str(state), stop_timeout=3.0)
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
    tracker: dict[str, object] = {}
    if args.autopilot == "px4":
        # PX4's offboard link sends to 14540 + its instance number
        tracker["mavlink_url"] = f"udpin:127.0.0.1:{14540 + args.px4_instance}"
    return [
        ProcessSpec("tracker", _node_command("tracker_node", "tracker_node", params_file,
                                             tracker or None), stop_timeout=20.0),
        ProcessSpec("planner", _node_command("planner_node", "planner_node", params_file,
                                             problem)),
        ProcessSpec("estimator", _node_command("estimator_node", "estimator_node",
                                               params_file, problem)),
        ProcessSpec("field", _node_command("synthetic_field", "synthetic_field", params_file,
                                           {**problem, "seed": int(args.seed)})),
    ]


def _progress(data: _Progress, elapsed: float, loops: dict[int, int]) -> str:
    state = data.last_state
    phase = state.phase_name if state is not None else "starting"
    trajectory = f", trajectory {max(data.trajectories)}" if data.trajectories else ""
    flown = ", ".join(f"{loops[i]} loop(s) of {i}" for i in sorted(loops)) or "no loop yet"
    variance = ("" if data.worst_variance is None
                else f", max variance {data.worst_variance:.3g}")
    return f"[demo] {elapsed:5.0f} s: {phase}{trajectory}; {flown}{variance}"


def _recorder_spec(params_file: Path, bag: Path) -> ProcessSpec:
    return ProcessSpec("recorder", _node_command("recorder_node", "recorder_node", params_file,
                                                 {"output": str(bag)}), stop_timeout=10.0)


def _clear_old_record(bag: Path) -> None:
    """Remove the record of an earlier demo run (only a rosbag2 directory is removed)."""
    if not bag.exists():
        return
    if bag.is_dir() and all(p.name == "metadata.yaml" or p.suffix in (".mcap", ".db3")
                            for p in bag.iterdir()):
        shutil.rmtree(bag)
        return
    raise RuntimeError(f"{bag} exists and is not a record of an earlier demo: move it away")


def run(args: argparse.Namespace) -> int:
    """Fly the mission; returns the exit status."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    scenario = Path(args.scenario)
    problem = load_problem(scenario)
    replan = None if args.replan in (None, "", "none") else load_problem(args.replan)
    output = Path(args.output)
    output.mkdir(parents=True, exist_ok=True)
    bag = output / "bag"
    _clear_old_record(bag)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    frame_id = "map"

    stop = stop_on_signals()

    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    interrupted = False
    log = output / "processes.log"
    log.unlink(missing_ok=True)
    echo = print if args.verbose else None
    launcher = Launcher(log_path=log, echo=echo)
    monitor = _Monitor(context)
    started = time.monotonic()
    try:
        print(f"[demo] {len(problem.pois)} POIs from {scenario}; vehicle: {args.autopilot}; "
              f"logs in {log}; record in {bag}", flush=True)
        params_file = Path(args.params_file)
        # the recorder first (and so stopped last): the record holds the whole mission
        recorder = launcher.start(_recorder_spec(params_file, bag))
        if not recorder.wait_for_output(lambda line: "recording " in line, 30.0):
            raise RuntimeError(f"the recorder did not start within 30 s; see {log}")
        launcher.start(_vehicle_spec(args, params_file, output))
        for spec in _node_specs(args, scenario, params_file):
            launcher.start(spec)
        published_replan = replan is None
        replaced = 0  # the trajectory in force when the changed POIs were sent
        last_progress = 0.0
        while True:
            if stop.is_set():
                raise _Stop
            monitor.spin(0.1)
            elapsed = time.monotonic() - started
            dead = launcher.failed()
            if dead:
                raise RuntimeError(f"{dead[0].name} exited with {dead[0].process.returncode}; "
                                   f"see {log}")
            data = monitor.data
            loops = tracked_loops(data.trajectories, data.phases, monitor.now_ns())
            ids = sorted(data.trajectories)
            current = ids[-1] if ids else None
            if (not published_replan and current is not None
                    and loops.get(current, 0) >= args.loops_before_replan):
                monitor.publish_pois(replan, frame_id)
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
    except _Stop:
        interrupted = True
        print("[demo] interrupted: stopping every process", file=sys.stderr, flush=True)
    finally:
        codes = launcher.stop_all()
        launcher.__exit__(None, None, None)
        if args.autopilot == "px4":  # its socket file outlives it (shared between runs)
            Path(f"/tmp/px4-sock-{args.px4_instance}").unlink(missing_ok=True)
        monitor.node.destroy_node()
        context.try_shutdown()
    if interrupted:
        return EXIT_INTERRUPTED
    unclean = {name: code for name, code in codes.items() if code not in (0, -signal.SIGINT)}
    min_loops = args.loops_before_replan + (args.loops_after_replan if replan else 0)
    # the report is the record's: ftop report computes exactly this from the same directory
    try:
        record, report = report_from_record(bag, MissionCriteria(min_loops=min_loops))
    except RecordError as error:
        print(f"[demo] no report: {error}", flush=True)
        return EXIT_FAILED
    print(format_report(report, record), flush=True)
    summary = report_json(report, record)
    summary["record"] = str(bag)
    summary["process_exit_codes"] = codes
    (output / "report.json").write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")
    if record.plans and record.pose_time.size:
        from ftop_core.evaluation.mission_plot import plot_mission

        plot_mission(record, report, output / "mission.png")
        print(f"[demo] wrote {output / 'report.json'} and {output / 'mission.png'}", flush=True)
    again = "" if min_loops == MissionCriteria().min_loops else f" --min-loops {min_loops}"
    print(f"[demo] the same report from the record: ftop report {bag}{again}", flush=True)
    if unclean:
        print(f"[demo] processes that did not exit cleanly: {unclean}", flush=True)
    return 0 if report.met_plan and not unclean else EXIT_FAILED


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``ftop_demo``."""
    share = _share_dir()
    parser = argparse.ArgumentParser(
        prog="ftop_demo", description="Fly a whole ftop monitoring mission and report on it.")
    parser.add_argument("--autopilot", choices=("sitl_vehicle", "arducopter", "px4"),
                        default="sitl_vehicle",
                        help="the MAVLink vehicle: ftop's stand-in (default), a real "
                             "ArduCopter SITL or a real PX4 SITL (SIH)")
    parser.add_argument("--arducopter", help="path of the ArduCopter SITL binary")
    parser.add_argument("--px4", help="path of the PX4 SITL binary (bin/px4, etc/ next to bin/)")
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
    if args.autopilot == "px4":
        if find_px4(args.px4) is None:
            print("ftop_demo: error: no PX4 SITL found: give --px4 PATH, set FTOP_PX4, put px4 "
                  "on PATH or provide ../shared/px4/bin/px4 (with its etc/ next to bin/)",
                  file=sys.stderr)
            return EXIT_BAD_INPUT
        try:
            args.px4_instance = _free_px4_instance()
        except RuntimeError as error:
            print(f"ftop_demo: error: {error}", file=sys.stderr)
            return EXIT_FAILED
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
