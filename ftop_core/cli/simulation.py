"""``ftop simulate`` and ``ftop experiment`` (registered into the ftop parser by ftop_core.cli).

- ``ftop simulate problem.yaml plan.json [--duration 1200] -o flight.json [--plot flight.png]``
  flies the plan (:func:`ftop_core.simulation.simulate.simulate_plan`) and writes the metrics.
- ``ftop experiment table1 [--trials 10] [--pois 80] [--jobs N] [--scheduler ADDRESS]
  [--quick] -o results/`` runs the paper's evaluation
  (:func:`ftop_core.evaluation.experiments.run_table1`), locally or on a Dask cluster.

Handlers return exit codes; bad input raises ``ftop_core.cli.CommandError`` (one-line error,
exit status 2) -- a corrupt or foreign plan file included.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

from ..errors import PlanFormatError
from ..fileio import OutputFiles
from ..planning.planfile import load_plan
from ..planning.problem import load_problem
from .interrupt import outputs_committed

__all__ = ["register"]


def _command_error_type() -> type[Exception]:
    from .commands import CommandError  # lazy: cli imports this module

    return CommandError


def _command_error(message: str) -> Exception:
    return _command_error_type()(message)


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from error
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from error
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return value


def _speeds(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError as error:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated speeds, got {text!r}"
        ) from error
    if not values or any(not v > 0 for v in values):
        raise argparse.ArgumentTypeError(f"expected speeds > 0 m/s, got {text!r}")
    return values


def _methods(text: str) -> tuple[str, ...]:
    from ..evaluation.baselines import METHODS
    from ..evaluation.experiments import FTOP_METHODS

    allowed = (*METHODS, *(m for m in FTOP_METHODS if m not in METHODS))
    values = tuple(x.strip() for x in text.split(",") if x.strip())
    bad = [v for v in values if v not in allowed]
    if not values or bad:
        raise argparse.ArgumentTypeError(
            f"unknown method(s) {', '.join(bad) or text!r}; choose from {', '.join(allowed)}"
        )
    return values


class ProgressLine:
    """Progress of a long run on stderr, shown only once it has taken ``delay`` seconds.

    On a terminal one line is rewritten in place; otherwise (a log, a pipe) a line is
    printed every ``interval`` seconds. ``clock`` gives seconds (time is an argument, so tests
    can drive it).
    """

    def __init__(self, label: str, total: float, stream: TextIO | None = None,
                 clock: Callable[[], float] = time.monotonic, delay: float = 3.0,
                 interval: float = 10.0) -> None:
        self.label = label
        self.total = total
        self.stream = sys.stderr if stream is None else stream
        self.clock = clock
        self.delay = delay
        self.interval = interval
        self.started = clock()
        self.last: float | None = None
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.shown = False

    def __call__(self, done: float) -> None:
        now = self.clock()
        elapsed = now - self.started
        if elapsed < self.delay:
            return
        if self.last is not None and now - self.last < (0.2 if self.tty else self.interval):
            return
        self.last = now
        share = min(max(done / self.total, 0.0), 1.0) if self.total > 0 else 1.0
        left = f", about {elapsed * (1 - share) / share:.0f} s left" if share > 0 else ""
        text = (f"{self.label}: {done:.0f} / {self.total:.0f} s ({100 * share:.0f} %), "
                f"{elapsed:.0f} s{left}")
        if self.tty:
            self.stream.write("\r" + text + "\x1b[K")
        else:
            self.stream.write(text + "\n")
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        """End the in-place line (terminal) so the next output starts on a new line."""
        if self.shown and self.tty:
            self.stream.write("\r\x1b[K")
            self.stream.flush()


def _cmd_simulate(args: argparse.Namespace) -> int:
    from ..simulation.simulate import plot_flight, save_flight, shortfalls, simulate_plan

    with OutputFiles(_command_error_type(), inputs=[args.problem, args.plan],
                     on_commit=outputs_committed) as outputs:
        flight_path = outputs.reserve(args.output, "-o")
        plot_path = outputs.reserve(args.plot, "--plot") if args.plot else None
        problem = load_problem(args.problem)
        try:
            plan = load_plan(args.plan)
        except PlanFormatError as error:
            raise _command_error(str(error)) from error
        if tuple(plan.poi_ids) != tuple(problem.ids):
            raise _command_error(
                f"{args.plan}: the plan's POIs ({len(plan.poi_ids)}) are not those of "
                f"{args.problem} ({len(problem.ids)}); re-run ftop plan on this problem"
            )
        progress = ProgressLine("ftop simulate: flying", args.duration)
        try:
            result = simulate_plan(problem, plan, duration=args.duration, dt=args.dt,
                                   progress=progress)
        finally:
            progress.close()
        save_flight(result, flight_path)
        if plot_path is not None:
            plot_flight(result, problem, plot_path)
        outputs.commit()
    m = result.metrics

    def fmt(value: float | None, unit: str = "") -> str:
        return "-" if value is None else f"{value:.4g}{unit}"

    short = shortfalls(m)
    print(
        f"{args.output}: {m['method']} {m['duration']:g} s: coverage {100 * m['coverage']:.1f} %, "
        f"max variance last loop {fmt(m['max_variance_last_loop'])} (planned bound "
        f"{fmt(m['planned_max_variance'])}), max x-y error {fmt(m['max_xy_error'], ' m')}, "
        f"loop time {fmt(m['loop_time'], ' s')}"
        + (f"; SHORT OF THE PLAN: {'; '.join(short)}" if short else "; as planned"),
        file=sys.stderr,
    )
    return 0


def _cmd_experiment(args: argparse.Namespace) -> int:
    from ..evaluation.experiments import ExperimentSettings, run_table1

    overrides: dict[str, Any] = {
        "trials": args.trials, "pois": args.pois, "duration": args.duration,
        "speeds": args.speeds, "methods": args.methods, "size": args.size,
        "first_seed": args.seed, "jobs": args.jobs, "dt": args.dt,
        "scheduler": args.scheduler,
    }
    if args.scheduler:
        try:
            import distributed  # noqa: F401 (only to say early what is missing)
        except ImportError:
            raise _command_error(
                "--scheduler needs Dask distributed: pip install 'ftop_ros[dask]'") from None
    if args.quick:
        settings = ExperimentSettings.quick(**overrides)
    else:
        settings = ExperimentSettings(**{k: v for k, v in overrides.items() if v is not None})
    output = Path(args.output)
    _check_output_directory(output)
    run_table1(output, settings, progress=not args.no_progress)
    return 0


def _check_output_directory(output: Path) -> None:
    """Refuse an output directory that cannot be written, before a long sweep starts."""
    if output.exists() and not output.is_dir():
        raise _command_error(f"-o {output}: exists and is not a directory")
    try:
        output.mkdir(parents=True, exist_ok=True)
        probe = output / f".ftop-write-check.{os.getpid()}"
        probe.touch()
        probe.unlink()
    except OSError as failure:
        raise _command_error(f"-o {output}: cannot write there: "
                             f"{failure.strerror or failure}") from None


def register(subparsers: Any) -> None:
    """Add the ``simulate`` and ``experiment`` subcommands to the ftop parser."""
    simulate = subparsers.add_parser(
        "simulate", help="fly a plan with the quadrotor model and measure the monitoring"
    )
    simulate.add_argument("problem", help="problem YAML file")
    simulate.add_argument("plan", help="plan.json from ftop plan")
    simulate.add_argument("--duration", type=_positive_float, default=1200.0,
                          help="flight time, s (default 1200 = 20 min)")
    simulate.add_argument("--dt", type=_positive_float, default=0.002,
                          help="integration step, s (default 0.002)")
    simulate.add_argument("-o", "--output", required=True, help="flight.json to write")
    simulate.add_argument("--plot", help="PNG: planned vs flown path, variance over time")
    simulate.set_defaults(func=_cmd_simulate)

    experiment = subparsers.add_parser(
        "experiment", help="the paper's evaluation (table1: Table 1 and Fig. 7)"
    )
    experiment.add_argument("name", choices=["table1"], help="which experiment")
    experiment.add_argument("--trials", type=_positive_int, default=None,
                            help="random problems (default 10; --quick: 2)")
    experiment.add_argument("--pois", type=_positive_int, default=None,
                            help="POIs per problem (default 80; --quick: 8)")
    experiment.add_argument("--duration", type=_positive_float, default=None,
                            help="flight time, s (default 1200; --quick: 120)")
    experiment.add_argument("--speeds", type=_speeds, default=None,
                            help="v_max values, comma-separated (default 10,12,14,16,18)")
    experiment.add_argument("--methods", type=_methods, default=None,
                            help="comma-separated subset of constant,linear,gka2019,ftop")
    experiment.add_argument("--size", type=_positive_float, default=None,
                            help="side of the square area, m (default 450; --quick: 200)")
    experiment.add_argument("--seed", type=int, default=None, help="seed of the first trial")
    experiment.add_argument("--jobs", type=_positive_int, default=1,
                            help="worker processes for planning and flying (default 1)")
    experiment.add_argument("--dt", type=_positive_float, default=None,
                            help="integration step, s (default 0.002)")
    experiment.add_argument(
        "--scheduler", default=None, metavar="ADDRESS",
        help="run plans and flights on this Dask distributed scheduler (e.g. "
             "tcp://10.0.0.5:8786; optional dependency: pip install 'ftop_ros[dask]')")
    experiment.add_argument("--quick", action="store_true",
                            help="a small sweep (seconds), for tests")
    experiment.add_argument("--no-progress", action="store_true", help="no progress bar")
    experiment.add_argument("-o", "--output", required=True, help="output directory")
    experiment.set_defaults(func=_cmd_experiment)
