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

With ``--endurance S`` (``make demo ENDURANCE=S``) the mission has sorties of a battery of S s
(planner_node's ``endurance_s``, ``turnaround_s`` from ``--turnaround``; the scenario's base,
else the origin): the vehicle starts on the base with a simulated battery sized for the
endurance (sitl_vehicle: 15 A hover, capacity ``1.5 S`` s of hover, a failsafe at 5 %; swapped
8 s after landing and disarming), lands at each turnaround, waits for the swap, takes off and
rejoins, and the demo stops ``--sorties`` swaps later. No replan. The report adds the sorties:
each gap (from the landing to tracking again), the swaps, early returns and schedule shifts,
the planner's bound over the mission cycle next to the continuous loop's, and the estimator's
worst variance per POI against the cycle bound (+5 %); the mission met its plan when the swaps
came, the mode never changed under the tracker (no ``pilot``: no autopilot failsafe) and the
variances are within the cycle bound. The loop criteria of the report (loops flown while
tracking) do not apply to a mission with sorties and are shown for information only.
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
    states: list[Any] = field(default_factory=list)  # every TrackerState (sorties)
    first_seen: dict[str, int] = field(default_factory=dict)  # POI -> first observation, ns
    worst: dict[str, float] = field(default_factory=dict)  # POI -> worst prior variance after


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
        self.data.states.append(message)
        name = message.phase_name
        if not self.data.phases or self.data.phases[-1][1] != name:
            self.data.phases.append((stamp_ns(message.header), name))

    def _on_trajectory(self, message: Any) -> None:
        self.data.trajectories.setdefault(int(message.trajectory_id), message)

    def _on_estimates(self, message: Any) -> None:
        if message.estimates:
            self.data.worst_variance = max(e.prior_variance for e in message.estimates)
        t = stamp_ns(message.header)
        for estimate in message.estimates:
            if estimate.observations_current_loop > 0 or estimate.last_observed.sec > 0:
                self.data.first_seen.setdefault(estimate.id, t)
            if estimate.id in self.data.first_seen and t > self.data.first_seen[estimate.id]:
                self.data.worst[estimate.id] = max(self.data.worst.get(estimate.id, 0.0),
                                                   float(estimate.prior_variance))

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


def _sortie_vehicle(args: argparse.Namespace, problem: Problem) -> dict[str, object]:
    """sitl_vehicle's overrides for a mission with sorties: on the base, a battery."""
    if not args.endurance:
        return {}
    base = problem.endurance.base if problem.endurance is not None else np.zeros(3)
    hover_current = 15.0
    # 1.5 endurance_s of hover: ~1.3 endurance_s at the demo's speeds, so that a sortie, the
    # take-off before it and the landing after it fit with the reserve
    capacity = 1.5 * args.endurance * hover_current / 3.6
    return {"initial_position": [float(base[0]), float(base[1])],
            "battery_capacity_mah": capacity, "battery_hover_current_a": hover_current,
            "battery_swap_after_s": 8.0, "battery_low_mah": 0.05 * capacity}


def _vehicle_spec(args: argparse.Namespace, params_file: Path, work: Path,
                  problem: Problem | None = None) -> ProcessSpec:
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
    overrides = _sortie_vehicle(args, problem) if problem is not None else {}
    return ProcessSpec("sitl_vehicle",
                       _node_command("sitl_vehicle", "sitl_vehicle", params_file,
                                     overrides or None),
                       stop_timeout=5.0)


def _node_specs(
    args: argparse.Namespace, problem_file: Path, params_file: Path
) -> list[ProcessSpec]:
    problem = {"problem_file": str(problem_file)}
    planner = dict(problem)
    if args.endurance:
        planner.update(endurance_s=float(args.endurance), turnaround_s=float(args.turnaround))
    tracker: dict[str, object] = {}
    if args.autopilot == "px4":
        # PX4's offboard link sends to 14540 + its instance number
        tracker["mavlink_url"] = f"udpin:127.0.0.1:{14540 + args.px4_instance}"
    return [
        ProcessSpec("tracker", _node_command("tracker_node", "tracker_node", params_file,
                                             tracker or None), stop_timeout=20.0),
        ProcessSpec("planner", _node_command("planner_node", "planner_node", params_file,
                                             planner)),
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
    replan = None if args.replan in (None, "", "none") or args.endurance else load_problem(
        args.replan)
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
        launcher.start(_vehicle_spec(args, params_file, output, problem))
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
            if args.endurance:
                state = data.last_state
                done = state is not None and state.swaps >= args.sorties and (
                    state.phase_name == "tracking") and any(
                    p == "tracking" and t < stamp_ns(state.header) - 20 * _NS
                    for t, p in data.phases[-1:])
            elif replan is None:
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
    met = report.met_plan
    if args.endurance:
        sorties = _sortie_report(monitor.data, args)
        print(_format_sorties(sorties), flush=True)
        summary["sorties"] = sorties
        met = sorties["met_plan"]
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
    return 0 if met and not unclean else EXIT_FAILED


def _sortie_report(data: _Progress, args: argparse.Namespace) -> dict[str, Any]:
    """The sorties of the flight (from the tracker's states and the estimator's variances)."""
    states = data.states
    mission = next((m for m in data.trajectories.values() if m.has_mission), None)
    gaps: list[dict[str, float]] = []
    landing_at = None
    for state in states:
        t = stamp_ns(state.header) / _NS
        if state.phase_name == "landing" and landing_at is None:
            landing_at = t
        elif state.phase_name == "tracking" and landing_at is not None:
            gaps.append({"landing": landing_at, "tracking_again": t, "gap_s": t - landing_at})
            landing_at = None
    last = states[-1] if states else None
    phases = {s.phase_name for s in states}
    bound = dict(zip(mission.poi_ids, mission.peak_variance, strict=True)) if mission else {}
    within = {poi: data.worst.get(poi, math.inf) <= value * 1.05 for poi, value in bound.items()}
    report = {
        "endurance_s": float(args.endurance),
        "sortie_time_s": float(mission.sortie_time) if mission else None,
        "loop_passes": int(mission.loop_passes) if mission else None,
        "cycle_period_s": float(mission.period) if mission else None,
        "turnaround_s": float(mission.turnaround_duration) if mission else None,
        "cycle_bound": float(mission.max_variance) if mission else None,
        "continuous_bound": float(mission.continuous_max_variance) if mission else None,
        "peak_bound": bound,
        "worst_variance": dict(data.worst),
        "variance_within_bound": within,
        "sorties": int(last.sortie) if last else 0,
        "swaps": int(last.swaps) if last else 0,
        "early_returns": int(last.early_returns) if last else 0,
        "schedule_shift_s": float(last.schedule_shift) if last else 0.0,
        "landing_error_m": float(last.landing_error) if last else math.nan,
        "gaps": gaps,
        "pilot_or_failsafe": "pilot" in phases,
    }
    report["met_plan"] = bool(mission and report["swaps"] >= args.sorties and within
                              and all(within.values()) and not report["pilot_or_failsafe"])
    return report


def _format_sorties(report: dict[str, Any]) -> str:
    lines = [f"sorties: {report['sorties']} flown, {report['swaps']} swap(s), "
             f"{report['early_returns']} early return(s), schedule shifted "
             f"{report['schedule_shift_s']:.1f} s; last landing "
             f"{report['landing_error_m']:.2f} m from the base"]
    if report["cycle_bound"] is not None:
        lines.append(f"  plan: sorties of {report['sortie_time_s']:.0f} s ("
                     f"{report['loop_passes']} passes), turnaround {report['turnaround_s']:.0f}"
                     f" s, cycle {report['cycle_period_s']:.0f} s; bound over the cycle "
                     f"{report['cycle_bound']:.4g} (continuous loop "
                     f"{report['continuous_bound']:.4g})")
    for gap in report["gaps"]:
        lines.append(f"  gap: landing to tracking again {gap['gap_s']:.1f} s")
    for poi, value in report["peak_bound"].items():
        worst = report["worst_variance"].get(poi, math.nan)
        lines.append(f"  {poi}: worst variance {worst:.4g} of bound {value:.4g} "
                     f"({'ok' if report['variance_within_bound'][poi] else 'ABOVE'} within 5 %)")
    lines.append("  no mode change under the tracker (no autopilot failsafe)"
                 if not report["pilot_or_failsafe"] else "  the mode changed under the tracker")
    lines.append(f"sorties met the plan: {'yes' if report['met_plan'] else 'no'}")
    return "\n".join(lines)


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
    parser.add_argument("--endurance", type=float, default=0.0,
                        help="fly sorties of a battery of this many seconds (0: one loop, no "
                             "battery); the scenario's base, else the origin")
    parser.add_argument("--turnaround", type=float, default=60.0,
                        help="with --endurance: landing, swap and take-off, s")
    parser.add_argument("--sorties", type=int, default=1,
                        help="with --endurance: stop after this many battery swaps")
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
