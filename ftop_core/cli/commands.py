"""The ``ftop`` command line: ``ftop scenario``, ``ftop validate``, ``ftop bound`` (and more later).

Exit status, for every subcommand (:func:`main`):

- 0: success;
- 2: bad input (a file, a value, an option): one line ``ftop <command>: error: ...`` on
  stderr, naming the file (and line) or the option; nothing written;
- 130: interrupted (Ctrl-C): one line ``ftop <command>: interrupted``; nothing written;
- 1: an internal error (a bug): one line ``ftop <command>: internal error: ...``;
  ``FTOP_DEBUG=1`` shows the traceback.

Commands that write several files (``plan``, ``simulate``) check every output path before
the work starts and replace the outputs only when all of them are ready
(:class:`ftop_core.fileio.OutputFiles`).
"""

from __future__ import annotations

import argparse
import io
import json
import os
import signal
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import PlanFormatError, PlanningError
from ..evaluation.scenario import PAPER_VEHICLE, paper_scenario
from ..fileio import OutputFiles, write_text_atomic
from ..planning.planfile import Plan, save_plan, zone_summary
from ..planning.problem import Problem, ProblemError, Vehicle, dump_problem_yaml, load_problem
from ..planning.sorties import sortie_summary
from ..planning.uncertainty import NonIntegerLoopError, loop_samples, steady_state_peak
from .interrupt import EXIT_INTERRUPTED, CtrlC, install, outputs_committed

__all__ = ["main"]

EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 1
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE
#: Longest error line printed (a safety net: messages quote values through short_repr).
MAX_ERROR_CHARS = 1000


class CommandError(Exception):
    """A user error reported on stderr without a traceback."""


def _float_list(text: str) -> list[float]:
    try:
        values = [float(item) for item in text.split(",") if item.strip() != ""]
    except ValueError as error:
        message = f"expected comma-separated numbers, got {text!r}"
        raise argparse.ArgumentTypeError(message) from error
    if not values:
        raise argparse.ArgumentTypeError("expected at least one number")
    return values


def _int_list(text: str) -> list[int]:
    try:
        values = [int(item) for item in text.split(",") if item.strip() != ""]
    except ValueError as error:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated whole numbers, got {text!r}"
        ) from error
    if not values:
        raise argparse.ArgumentTypeError("expected at least one whole number")
    return values


def _vehicle_count(text: str) -> int:
    from ..planning.problem import RANGES

    try:
        count = int(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from error
    accepted = RANGES["vehicle_count"]
    if not accepted.low <= count <= accepted.high:
        raise argparse.ArgumentTypeError(f"{count} is outside {accepted.describe()}")
    return count


def _summary(problem: Problem, source: str) -> str:
    xy = problem.centres_xy
    extent = xy.max(axis=0) - xy.min(axis=0)
    w = problem.process_noise
    v = problem.measurement_noise
    r = problem.radii
    vehicle = problem.vehicle
    jerk = f", j_max {vehicle.j_max:g} m/s^3" if vehicle.j_max is not None else ""
    return (
        f"{source}: ok: {len(problem.pois)} POIs over {extent[0]:.1f} x {extent[1]:.1f} m, "
        f"radius {r.min():g}-{r.max():g} m, w {w.min():.3g}-{w.max():.3g} /s, "
        f"v {v.min():g}-{v.max():g}, f_s {problem.sampling_rate:g} Hz, "
        f"v_max {vehicle.v_max:g} m/s, a_max {vehicle.a_max:g} m/s^2{jerk}, "
        f"altitude {vehicle.altitude:g} m"
        + ("" if problem.fleet is None else
           f"; fleet of {len(problem.fleet.vehicles)} ({problem.fleet.strategy}, "
           f"min separation {problem.fleet.min_separation_m:g} m)")
    )


def _cmd_validate(args: argparse.Namespace) -> int:
    problem = load_problem(args.problem)
    print(_summary(problem, args.problem))
    return 0


def _cmd_scenario(args: argparse.Namespace) -> int:
    vehicle = Vehicle(
        v_max=args.v_max, a_max=args.a_max, altitude=args.altitude, j_max=args.j_max
    )
    for name in ("v_max", "a_max"):
        value = getattr(vehicle, name)
        if not (np.isfinite(value) and value > 0):
            raise CommandError(f"--{name.replace('_', '-')}: must be > 0, got {value}")
    if vehicle.j_max is not None and not (np.isfinite(vehicle.j_max) and vehicle.j_max > 0):
        raise CommandError(f"--j-max: must be > 0, got {vehicle.j_max}")
    problem = paper_scenario(
        pois=args.pois, seed=args.seed, size=args.size, radius=args.radius, vehicle=vehicle
    )
    header = (
        f"ftop scenario --pois {args.pois} --seed {args.seed} --size {args.size:g} "
        f"--radius {args.radius:g} (ftop {__version__})"
    )
    text = dump_problem_yaml(problem, header=header)
    if args.output in (None, "-"):
        sys.stdout.write(text)
    else:
        with OutputFiles(CommandError, on_commit=outputs_committed) as outputs:
            write_text_atomic(outputs.reserve(args.output, "-o"), text)
            outputs.commit()
        print(f"wrote {args.output}: {len(problem.pois)} POIs", file=sys.stderr)
    return 0


def _cmd_bound(args: argparse.Namespace) -> int:
    count = max(len(args.w), len(args.v), len(args.observations))
    lists = {"--w": args.w, "--v": args.v, "--observations": args.observations}
    for flag, values in lists.items():
        if len(values) not in (1, count):
            raise CommandError(
                f"{flag}: has {len(values)} values, expected 1 or {count} (one per POI)"
            )
    w = np.broadcast_to(np.array(args.w, dtype=float), (count,))
    v = np.broadcast_to(np.array(args.v, dtype=float), (count,))
    d = np.broadcast_to(np.array(args.observations, dtype=np.int64), (count,))
    for flag, values in (("--w", w), ("--v", v)):
        if not np.all(np.isfinite(values)) or np.any(values <= 0):
            raise CommandError(f"{flag}: every value must be finite and > 0, got {list(values)}")
    if np.any(d < 1):
        raise CommandError(f"--observations: every value must be >= 1, got {list(d)}")
    try:
        k = loop_samples(args.loop_time, args.fs, rounding=args.round)
    except NonIntegerLoopError as error:
        raise CommandError(f"--loop-time: {error} (use --round up)") from error
    except ValueError as error:
        raise CommandError(str(error)) from error
    if np.any(d > k):
        raise CommandError(
            f"--observations: {int(d.max())} observations do not fit in a loop of {k} samples"
        )
    peaks = steady_state_peak(w, v, args.fs, k, d)
    if args.json:
        print(
            json.dumps(
                {
                    "peak_variance": [float(p) for p in peaks],
                    "max": float(peaks.max()),
                    "loop_samples": k,
                    "loop_time": k / args.fs,
                }
            )
        )
    else:
        print(f"loop: {k} samples ({k / args.fs:g} s at f_s = {args.fs:g} Hz)")
        print(f"{'poi':>4} {'w':>10} {'v':>10} {'d':>5} {'peak_variance':>16}")
        for index in range(count):
            print(f"{index:>4} {w[index]:>10.4g} {v[index]:>10.4g} {d[index]:>5d} "
                  f"{peaks[index]:>16.10g}")
        print(f"max: {peaks.max():.10g}")
    return 0


PLAN_METHODS = ("ftop", "constant", "linear", "gka2019")


def _plan_for(
    problem: Problem, method: str, observations: str = "exact",
    cruise_fractions: tuple[float, ...] = (1.0,),
    progress: Callable[[str, float], None] | None = None,
) -> Plan:
    """Plan with f-TOP or one of the baselines (all return the same Plan type)."""
    if method == "ftop":
        from ..planning.plan import PlanOptions, plan

        try:
            options = PlanOptions(observations=observations, cruise_fractions=cruise_fractions)
        except ValueError as error:
            raise CommandError(str(error)) from error
        return plan(problem, options, progress=progress)
    from ..evaluation.baselines import plan_baseline

    if problem.zones is not None:
        raise CommandError(f"--method {method}: the baselines fly straight lines and ignore "
                           f"fence and keep_out zones; use --method ftop")
    return plan_baseline(problem, method)


def write_samples_csv(plan_result: Plan, path: str | Path, step: float) -> int:
    """One loop sampled from t = 0 to t = loop_time inclusive: t,x,y,z,vx,vy,vz,ax,ay,az."""
    period = plan_result.loop_time
    count = int(np.floor(period / step + 1e-9)) + 1
    times = np.arange(count) * step
    if times[-1] < period - 1e-9:
        times = np.append(times, period)
    sample = plan_result.trajectory.sample(times)
    # at t = loop_time report the end of the loop (the same state as t = 0, periodic)
    table = np.column_stack([times, sample.position, sample.velocity, sample.acceleration])
    buffer = io.StringIO()
    buffer.write("t,x,y,z,vx,vy,vz,ax,ay,az\n")
    np.savetxt(buffer, table, delimiter=",", fmt="%.9g")
    write_text_atomic(path, buffer.getvalue())
    return times.size


def _with_vehicles(problem: Problem, args: argparse.Namespace) -> Problem:
    """The problem with ``--vehicles K`` and ``--fleet-strategy`` applied (checked)."""
    from dataclasses import replace

    from ..planning.problem import default_fleet

    count = args.vehicles
    if count is not None:
        if problem.fleet is None:
            if count > 1:
                problem = replace(problem, fleet=default_fleet(count))
        elif len(problem.fleet.vehicles) != count:
            raise CommandError(f"--vehicles {count}: {args.problem} has a fleet of "
                               f"{len(problem.fleet.vehicles)} vehicles")
    if args.fleet_strategy is not None:
        if problem.fleet is None or len(problem.fleet.vehicles) < 2:
            raise CommandError("--fleet-strategy: only for a fleet (--vehicles K with K >= 2 "
                               "or a fleet section in the problem)")
        problem = replace(problem, fleet=replace(problem.fleet, strategy=args.fleet_strategy))
    if (problem.fleet is not None and len(problem.fleet.vehicles) > 1
            and args.method != "ftop"):
        raise CommandError(f"--method {args.method}: a fleet is planned with ftop only")
    return problem


def _cmd_plan_fleet(args: argparse.Namespace, problem: Problem, plan_path: Path,
                    outputs: OutputFiles) -> str:
    """Plan a fleet of 2 or more vehicles; returns the summary line."""
    import time

    from ..planning.fleet import FleetOptions, plan_fleet, save_fleet_plan
    from ..planning.plan import PlanOptions
    from .progress import StageProgress

    if args.samples or args.plot:
        raise CommandError("--samples and --plot: not for a fleet yet (plan one vehicle)")
    try:
        options = FleetOptions(plan_options=PlanOptions(
            observations=args.observations, cruise_fractions=tuple(args.cruise_fractions)))
    except ValueError as error:
        raise CommandError(str(error)) from error
    progress = StageProgress(f"ftop plan: {args.problem}", sys.stderr, time.monotonic)
    try:
        result = plan_fleet(problem, options, progress=progress)
    except PlanningError as error:
        raise CommandError(f"{args.problem}: {error}") from error
    finally:
        progress.finish()
    save_fleet_plan(result, plan_path)
    loops = ", ".join(f"{v.vehicle.id} {len(v.plan.poi_ids)} POIs loop {v.plan.loop_time:g} s"
                      for v in result.vehicles)
    closest = ("" if result.closest is None
               else f", closest {result.closest.distance:.1f} m ({result.separation_check})")
    outputs.commit()
    return (f"{args.output}: ftop fleet of {len(result.vehicles)} ({result.strategy}), "
            f"{len(problem.pois)} POIs, worst bound {result.max_variance:.6g}; {loops}"
            f"{closest}, planned in {result.stats['planning_time_s']:.2f} s")


def _cmd_plan(args: argparse.Namespace) -> int:
    if not (np.isfinite(args.dt) and args.dt > 0):
        raise CommandError(f"--dt: must be > 0 s, got {args.dt}")
    with OutputFiles(CommandError, inputs=[args.problem],
                     on_commit=outputs_committed) as outputs:
        plan_path = outputs.reserve(args.output, "-o")
        samples_path = outputs.reserve(args.samples, "--samples") if args.samples else None
        plot_path = outputs.reserve(args.plot, "--plot") if args.plot else None
        problem = _with_vehicles(load_problem(args.problem), args)
        if problem.fleet is not None and len(problem.fleet.vehicles) > 1:
            message = _cmd_plan_fleet(args, problem, plan_path, outputs)
            print(message)
            return 0
        from ..planning.fleet import single_vehicle_problem

        problem = single_vehicle_problem(problem)
        import time

        from .progress import StageProgress

        progress = StageProgress(f"ftop plan: {args.problem}", sys.stderr, time.monotonic)
        try:
            result = _plan_for(problem, args.method, args.observations,
                               tuple(args.cruise_fractions), progress)
        except PlanningError as error:  # the problem in the file cannot be planned: name it
            raise CommandError(f"{args.problem}: {error}") from error
        finally:
            progress.finish()
        save_plan(result, plan_path)
        message = (
            f"{args.output}: {args.method}, {len(problem.pois)} POIs, "
            f"loop {result.loop_time:g} s, worst bound {result.max_variance:.6g}, "
            f"{result.cruise_note}"
        )
        if result.sorties is not None:
            message += f"; {sortie_summary(result.sorties)}"
        if "zones" in result.stats:
            message += f"; {zone_summary(result.stats['zones'])}"
        if "planning_time_s" in result.stats:
            message += f", planned in {result.stats['planning_time_s']:.2f} s"
        if samples_path is not None:
            rows = write_samples_csv(result, samples_path, args.dt)
            message += f"; {rows} samples -> {args.samples}"
        if plot_path is not None:
            from ..evaluation.plotting import plot_plan

            plot_plan(problem, result, plot_path)
            message += f"; plot -> {args.plot}"
        outputs.commit()
    print(message)
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse that reports errors in the same one-line style, exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``ftop`` (subcommands register their handler as ``func``)."""
    parser = _Parser(prog="ftop", description="f-TOP persistent-monitoring planner.")
    parser.add_argument("--version", action="version", version=f"ftop {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    validate = commands.add_parser("validate", help="check a problem YAML file")
    validate.add_argument("problem", help="problem YAML file")
    validate.set_defaults(func=_cmd_validate)

    scenario = commands.add_parser(
        "scenario", help="draw a random problem in the paper's setup (Sec. 6.1)"
    )
    scenario.add_argument("--pois", type=int, required=True, help="number of POIs (>= 2)")
    scenario.add_argument("--seed", type=int, required=True, help="random seed")
    scenario.add_argument("--size", type=float, default=450.0, help="square side, m")
    scenario.add_argument("--radius", type=float, default=10.0, help="observation radius, m")
    scenario.add_argument("--v-max", type=float, default=PAPER_VEHICLE.v_max, help="m/s")
    scenario.add_argument("--a-max", type=float, default=PAPER_VEHICLE.a_max, help="m/s^2")
    scenario.add_argument("--j-max", type=float, default=None, help="m/s^3 (optional)")
    scenario.add_argument(
        "--altitude", type=float, default=PAPER_VEHICLE.altitude, help="flight altitude, m"
    )
    scenario.add_argument("-o", "--output", help="output YAML file (default: stdout)")
    scenario.set_defaults(func=_cmd_scenario)

    bound = commands.add_parser(
        "bound", help="exact steady-state peak variance for given observations (Eq. 15-18)"
    )
    bound.add_argument("--w", type=_float_list, required=True,
                       help="process noise w_i per second, comma-separated")
    bound.add_argument("--v", type=_float_list, required=True,
                       help="measurement noise variance v_i (one value or one per POI)")
    bound.add_argument("--fs", type=float, required=True, help="sampling rate, Hz")
    bound.add_argument("--loop-time", type=float, required=True, help="loop period T, s")
    bound.add_argument("--observations", type=_int_list, required=True,
                       help="consecutive observations d_i per loop (one value or one per POI)")
    bound.add_argument(
        "--round", choices=("exact", "up"), default="exact",
        help="T f_s must be whole ('exact', default) or is rounded up to the next sample",
    )
    bound.add_argument("--json", action="store_true", help="print JSON")
    bound.set_defaults(func=_cmd_bound)

    planner = commands.add_parser("plan", help="plan a monitoring trajectory (f-TOP or a baseline)")
    planner.add_argument("problem", help="problem YAML file")
    planner.add_argument("-o", "--output", required=True, help="plan JSON file to write")
    planner.add_argument("--method", choices=PLAN_METHODS, default="ftop",
                         help="planner (default ftop)")
    planner.add_argument("--observations", choices=("exact", "gka"), default="exact",
                         help="f-TOP observation counts: exact optimum (default) or greedy GKA")
    planner.add_argument(
        "--cruise-fractions", type=_float_list, default=[1.0],
        help="f-TOP link speeds to try, as fractions of v_max (e.g. 1,0.9,0.8); the best wins",
    )
    planner.add_argument("--samples", help="CSV of one loop: t,x,y,z,vx,vy,vz,ax,ay,az")
    planner.add_argument("--dt", type=float, default=0.01, help="CSV sample step, s")
    planner.add_argument("--plot", help="PNG figure of the plan")
    planner.add_argument("--vehicles", type=_vehicle_count, default=None,
                         help="plan for a fleet of K vehicles uav1..uavK (default: the "
                              "problem's fleet, else one vehicle)")
    planner.add_argument("--fleet-strategy", choices=("auto", "partition", "shared"),
                         default=None, help="fleet: POIs partitioned among the vehicles, one "
                         "loop shared in phase, or the better of both (default: the problem's, "
                         "else auto)")
    planner.set_defaults(func=_cmd_plan)

    from .report import register as register_report
    from .signing import register as register_signing
    from .simulation import register  # simulate, experiment
    from .sitl_vehicle import register as register_sitl_vehicle

    register(commands)
    register_sitl_vehicle(commands)
    register_report(commands)
    register_signing(commands)
    return parser


def _one_line(text: str) -> str:
    """An error message as one readable line (escaped line breaks, cut in the middle)."""
    line = text.replace("\r", "\\r").replace("\n", "\\n")
    if len(line) > MAX_ERROR_CHARS:
        half = MAX_ERROR_CHARS // 2
        line = f"{line[:half]} ... {line[-half:]}"
    return line


def main(argv: Sequence[str] | None = None) -> int:
    """Run one ``ftop`` command; the exit status (module docstring).

    Called by :func:`ftop_core.cli.main` (the console script's path), whose Ctrl-C handler it
    takes over, or directly, when it installs its own.
    """
    current = signal.getsignal(signal.SIGINT)
    installed = None
    if isinstance(current, CtrlC):  # ftop_core.cli.main's: name the command in it
        command = current.command
    else:
        command = ["ftop"]
        installed = install(command)
    for stream in (sys.stdout, sys.stderr):  # file names that are not UTF-8 still print
        try:
            stream.reconfigure(errors="backslashreplace")  # type: ignore[union-attr]
        except (AttributeError, ValueError, OSError):
            pass
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        command[0] = f"ftop {args.command}"
        handler: Callable[[argparse.Namespace], int] = args.func
        status = handler(args)
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
        return status
    except BrokenPipeError:
        # the reader of our output went away (`ftop scenario | head`): stop quietly
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return EXIT_BROKEN_PIPE
    except (ProblemError, CommandError, PlanningError, PlanFormatError, OSError) as error:
        print(f"{command[0]}: error: {_one_line(str(error))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"{command[0]}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as error:  # noqa: BLE001 - the last line of defence: one line, no traceback
        if os.environ.get("FTOP_DEBUG"):
            raise
        print(f"{command[0]}: internal error: {type(error).__name__}: "
              f"{_one_line(str(error))} (a bug; FTOP_DEBUG=1 shows the traceback)",
              file=sys.stderr)
        return EXIT_INTERNAL
    finally:
        if installed is not None:
            signal.signal(signal.SIGINT, installed[1])


if __name__ == "__main__":
    sys.exit(main())
