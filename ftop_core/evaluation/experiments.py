"""The paper's evaluation (Sec. 6, Table 1 and Fig. 7): plan every method, fly it, tabulate.

``ftop experiment table1`` (:func:`run_table1`):

1. Problems: ``paper_scenario(pois, seed=first_seed + trial)`` for every trial (the paper's
   setup: 450 m square, r = 10 m, w ~ U[0, 1), v = 40, f_s = 1 Hz).
2. Plans: every row of :data:`TABLE1_ROWS` for every trial -- Constant, Linear and GKA 2019 at
   v_max 10..18 m/s (:func:`ftop_core.evaluation.baselines.plan_baseline`) and f-TOP at
   v_max 10..18 with a_max 17.3 and 19.2 m/s^2 (:func:`ftop_core.planning.plan.plan`); on
   request (``--methods ...,ftop_cruise``) also f-TOP with the cruise-speed search (links
   flown at 1, 0.9, 0.8 or 0.7 v_max, the best bound wins). A planner failure is recorded in
   the row and never stops the sweep. ``--jobs`` plans in parallel (multiprocessing), or
   ``--scheduler ADDRESS`` on an existing Dask distributed cluster (the optional ``dask``
   extra): every plan is a task, and the flights are ``--jobs`` batches (default: one per
   worker thread of the cluster). The results are the same as those of a local run with the
   same ``--jobs``: the same plans and the same flight batches.
3. Flights: all plans are flown for ``duration`` seconds (20 min) in ``jobs`` batches, each a
   single vectorised :func:`ftop_core.simulation.simulate.simulate_batch` in its own process.
4. Outputs in the output directory: ``results.csv`` (one row per flight), ``table1.md`` (the
   paper's columns), ``fig7.png`` (coverage and max covariance vs v_max per method) and
   ``summary.json`` (the command's settings, times and the aggregated rows).

Sampling phase: the sensor clock is not synchronised with the plan; each trial draws its phase
uniformly in [0, 1) sampling periods (seeded, :func:`sample_phase`), the same for every method.
With phase 0 the samples of an f-TOP plan (whose loop is a whole number of sampling periods and
whose first region starts at t = 0) fall exactly on region boundaries, where a millimetre of
tracking error loses an observation.

Max Covar follows the paper: the maximum variance over the second half of the flight, in
percent above the smallest such value of any flight of the same trial (0 = best of the trial).
A progress bar is drawn on stderr.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import multiprocessing
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..planning.plan import PlanOptions
from ..planning.plan import plan as ftop_plan
from ..planning.planfile import Plan
from ..planning.problem import Problem, Vehicle
from ..simulation.simulate import FlightSpec, simulate_batch
from .baselines import BASELINE_METHODS, plan_baseline
from .scenario import PAPER_VEHICLE, paper_scenario

__all__ = [
    "Row",
    "TABLE1_ROWS",
    "ExperimentSettings",
    "run_table1",
    "aggregate",
    "markdown_table",
]

SPEEDS = (10.0, 12.0, 14.0, 16.0, 18.0)
A_MAX_90, A_MAX_100 = 17.3, 19.2
METHOD_LABELS = {"constant": "Constant", "linear": "Linear", "gka2019": "GKA 2019",
                 "ftop": "f-TOP", "ftop_cruise": "f-TOP cruise search"}
FTOP_METHODS = ("ftop", "ftop_cruise")
CRUISE_FRACTIONS = (1.0, 0.9, 0.8, 0.7)


@dataclass(frozen=True)
class Row:
    """One configuration of Table 1: method and limits (a_max None for the baselines)."""

    method: str
    v_max: float
    a_max: float | None = None

    @property
    def label(self) -> str:
        """Display name, e.g. "f-TOP (a_max 17.3)"."""
        name = METHOD_LABELS.get(self.method, self.method)
        return f"{name} (a_max {self.a_max:g})" if self.a_max is not None else name


def table1_rows(speeds: Sequence[float] = SPEEDS, methods: Sequence[str] | None = None
                ) -> list[Row]:
    """Rows in the paper's order: Constant, Linear, GKA 2019, f-TOP 90 %, f-TOP 100 %."""
    methods = list(methods) if methods is not None else [*BASELINE_METHODS, "ftop"]
    rows = [Row(m, float(v)) for m in BASELINE_METHODS if m in methods for v in speeds]
    for method in FTOP_METHODS:
        if method in methods:
            rows += [Row(method, float(v), a) for a in (A_MAX_90, A_MAX_100) for v in speeds]
    return rows


TABLE1_ROWS = tuple(table1_rows())


@dataclass(frozen=True)
class ExperimentSettings:
    """Settings of a Table-1 sweep (see :func:`run_table1`)."""

    trials: int = 10
    pois: int = 80
    duration: float = 1200.0
    speeds: tuple[float, ...] = SPEEDS
    methods: tuple[str, ...] = (*BASELINE_METHODS, "ftop")
    size: float = 450.0
    first_seed: int = 0
    dt: float = 0.002
    jobs: int = 1
    scheduler: str | None = None  # address of a Dask distributed scheduler, e.g. tcp://h:8786

    @classmethod
    def quick(cls, **overrides: Any) -> ExperimentSettings:
        """A small sweep for tests: 2 trials of 8 POIs in a 200 m square, 2 minutes, 2 speeds."""
        base = {"trials": 2, "pois": 8, "duration": 120.0, "speeds": (10.0, 16.0), "size": 200.0}
        base.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**base)


def sample_phase(settings: ExperimentSettings, trial: int) -> float:
    """The sensor clock's phase in a trial, uniform in [0, 1) sampling periods (seeded).

    The sensor is not synchronised with the plan: the first sample comes ``phase / f_s``
    seconds after the loop start. All methods of a trial get the same phase.
    """
    rng = np.random.default_rng([settings.first_seed + trial, 7919])
    return float(rng.uniform(0.0, 1.0))


def _problem(settings: ExperimentSettings, trial: int) -> Problem:
    return paper_scenario(settings.pois, seed=settings.first_seed + trial, size=settings.size)


def _plan_task(task: tuple[ExperimentSettings, int, Row]) -> tuple[int, Row, Plan | None, str,
                                                                      float]:
    settings, trial, row = task
    started = time.perf_counter()
    try:
        base = _problem(settings, trial)
        vehicle = Vehicle(v_max=row.v_max, a_max=row.a_max or A_MAX_100,
                          altitude=PAPER_VEHICLE.altitude)
        problem = dataclasses.replace(base, vehicle=vehicle)
        if row.method == "ftop_cruise":
            plan = ftop_plan(problem, PlanOptions(cruise_fractions=CRUISE_FRACTIONS))
        else:
            plan = plan_baseline(problem, row.method)  # "ftop" included
        return trial, row, plan, "", time.perf_counter() - started
    except Exception as error:  # noqa: BLE001 - a failed plan is a result, not a crash
        return trial, row, None, f"{type(error).__name__}: {error}", time.perf_counter() - started


_PROGRESS_QUEUE: Any = None


def _init_worker(queue: Any) -> None:
    global _PROGRESS_QUEUE
    _PROGRESS_QUEUE = queue


def _simulate_task(task: tuple[list[FlightSpec], float, int]) -> list[dict]:
    specs, dt, worker = task
    last = [0.0]

    def report(seconds: float) -> None:
        if _PROGRESS_QUEUE is not None:
            _PROGRESS_QUEUE.put((worker, seconds - last[0]))
            last[0] = seconds

    results = simulate_batch(specs, dt=dt, progress=report)
    return [r.metrics for r in results]


class _Progress:
    """A one-line progress bar on stderr."""

    def __init__(self, label: str, total: float, stream: Any = None, enabled: bool = True):
        self.label, self.total, self.done = label, max(total, 1e-9), 0.0
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.started = time.perf_counter()
        self._last_text = ""
        self._drawn = -1.0
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def advance(self, amount: float, note: str = "") -> None:
        self.done = min(self.total, self.done + amount)
        self.draw(note)

    def draw(self, note: str = "") -> None:
        if not self.enabled:
            return
        share = self.done / self.total
        width = 30
        filled = int(round(share * width))
        elapsed = time.perf_counter() - self.started
        eta = f", eta {elapsed / share - elapsed:4.0f} s" if 0 < share < 1 else ""
        text = (f"{self.label:<10} [{'#' * filled}{'.' * (width - filled)}] {100 * share:5.1f} %"
                f" {elapsed:5.0f} s{eta} {note}")
        if self._tty:
            self.stream.write("\r" + text.ljust(len(self._last_text)))
        elif int(share * 10) != int(self._drawn * 10):
            self.stream.write(text + "\n")  # not a terminal: one line per 10 %
        else:
            return
        self.stream.flush()
        self._last_text = text
        self._drawn = share

    def close(self) -> None:
        if self.enabled and self._tty:
            self.stream.write("\n")
            self.stream.flush()


def dask_client(address: str) -> Any:
    """A ``distributed.Client`` connected to the scheduler at ``address``.

    Raises ImportError (with how to install it) when Dask is missing and OSError when the
    scheduler cannot be reached within Dask's connect timeout (``distributed.comm.timeouts.
    connect``, 30 s unless configured, e.g. ``DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT=5s``).
    """
    try:
        from distributed import Client
    except ImportError as error:
        raise ImportError(
            "--scheduler needs Dask distributed: pip install 'ftop_ros[dask]' "
            "(or dask[distributed])") from error
    try:
        return Client(address, set_as_default=False)
    except (OSError, TimeoutError) as error:
        raise OSError(f"cannot reach the Dask scheduler at {address}: {error}") from error


def _batches(specs: list[FlightSpec], jobs: int) -> list[list[int]]:
    """Split flights into ``jobs`` batches of similar work (round-robin by duration)."""
    order = sorted(range(len(specs)), key=lambda i: -specs[i].duration)
    groups: list[list[int]] = [[] for _ in range(max(1, min(jobs, len(specs))))]
    for position, index in enumerate(order):
        groups[position % len(groups)].append(index)
    return [g for g in groups if g]


def run_table1(
    out_dir: str | Path,
    settings: ExperimentSettings,
    progress: bool = True,
    log: Callable[[str], None] | None = None,
) -> dict:
    """Run the sweep and write its outputs (module docstring). Returns the summary dict."""
    say = log or (lambda text: print(text, file=sys.stderr))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    methods = list(settings.methods)
    rows = table1_rows(settings.speeds, methods)
    tasks = [(settings, trial, row) for trial in range(settings.trials) for row in rows]
    jobs = max(1, int(settings.jobs))
    client = dask_client(settings.scheduler) if settings.scheduler else None
    try:
        return _run(out, settings, rows, tasks, jobs, client, progress, say, started)
    finally:
        if client is not None:
            client.close()


def _run(out: Path, settings: ExperimentSettings, rows: list[Row], tasks: list, jobs: int,
         client: Any, progress: bool, say: Callable[[str], None], started: float) -> dict:
    # -- planning
    bar = _Progress("planning", len(tasks), enabled=progress)
    planned: list[tuple[int, Row, Plan | None, str, float]] = []
    if client is not None:
        from distributed import as_completed

        if settings.jobs <= 1:  # flight batches: one per worker thread of the cluster
            jobs = max(1, sum(client.nthreads().values()))
        futures = client.map(_plan_task, tasks, pure=False)
        for future in as_completed(futures, loop=client.loop):
            planned.append(future.result())
            bar.advance(1, f"{len(planned)}/{len(tasks)} plans")
    elif jobs == 1:
        for task in tasks:
            planned.append(_plan_task(task))
            bar.advance(1, f"{len(planned)}/{len(tasks)} plans")
    else:
        context = multiprocessing.get_context("fork" if sys.platform != "win32" else "spawn")
        with context.Pool(jobs) as pool:
            for result in pool.imap_unordered(_plan_task, tasks, chunksize=1):
                planned.append(result)
                bar.advance(1, f"{len(planned)}/{len(tasks)} plans")
    bar.close()
    planned.sort(key=lambda item: (item[0], rows.index(item[1])))
    plan_wall = time.perf_counter() - started

    # -- flights
    problems = {trial: _problem(settings, trial) for trial in range(settings.trials)}
    specs: list[FlightSpec] = []
    owners: list[int] = []
    for index, (trial, _row, plan, _error, _seconds) in enumerate(planned):
        if plan is None:
            continue
        specs.append(FlightSpec(problems[trial], plan, settings.duration,
                                label={"trial": trial, "row": index},
                                sample_phase=sample_phase(settings, trial)))
        owners.append(index)
    groups = _batches(specs, jobs)
    sim_started = time.perf_counter()
    total = sum(settings.duration for _ in groups)
    bar = _Progress("flying", total, enabled=progress)
    metrics: list[dict | None] = [None] * len(planned)
    note = f"{len(specs)} flights x {settings.duration:g} s in {len(groups)} batch(es)"
    bar.draw(note)
    if groups and client is not None:
        batch_futures = client.map(
            _simulate_task, [([specs[i] for i in group], settings.dt, w)
                             for w, group in enumerate(groups)], pure=False)
        for future in batch_futures:
            future.result()
            bar.advance(settings.duration, note)
        batch_metrics = [future.result() for future in batch_futures]
        for group, group_metrics in zip(groups, batch_metrics, strict=True):
            for index, flight in zip(group, group_metrics, strict=True):
                metrics[owners[index]] = flight
    elif groups:
        if jobs == 1 or len(groups) == 1:
            def report(seconds: float, _last: list[float] = [0.0]) -> None:  # noqa: B006
                bar.advance(seconds - _last[0], note)
                _last[0] = seconds

            results = simulate_batch([specs[i] for i in groups[0]], dt=settings.dt,
                                     progress=report)
            batch_metrics = [[r.metrics for r in results]]
        else:
            context = multiprocessing.get_context("fork" if sys.platform != "win32" else "spawn")
            manager = context.Manager()
            queue = manager.Queue()
            with context.Pool(len(groups), initializer=_init_worker, initargs=(queue,)) as pool:
                pending = pool.map_async(
                    _simulate_task,
                    [([specs[i] for i in group], settings.dt, w) for w, group in
                     enumerate(groups)],
                )
                while not pending.ready():
                    pending.wait(0.5)
                    while not queue.empty():
                        _worker, amount = queue.get()
                        bar.advance(amount, note)
                batch_metrics = pending.get()
            manager.shutdown()
        for group, group_metrics in zip(groups, batch_metrics, strict=True):
            for index, flight in zip(group, group_metrics, strict=True):
                metrics[owners[index]] = flight
    if bar.done < bar.total:
        bar.done = bar.total
        bar.draw(note)
    bar.close()
    sim_wall = time.perf_counter() - sim_started

    records = _records(planned, metrics)
    _normalise_covariance(records)
    _write_csv(out / "results.csv", records)
    summary_rows = aggregate(records, rows)
    flight_hours = len(specs) * settings.duration / 3600.0
    total_wall = time.perf_counter() - started
    command = _command_line(settings)
    summary = {
        "command": command,
        "source": source_revision(),
        "settings": {k: (list(v) if isinstance(v, tuple) else v)
                     for k, v in dataclasses.asdict(settings).items()},
        "flights": len(specs),
        "failed_plans": sum(1 for item in planned if item[2] is None),
        "flight_hours": flight_hours,
        "wall_seconds": total_wall,
        "planning_wall_seconds": plan_wall,
        "simulation_wall_seconds": sim_wall,
        "simulation_wall_per_flight_hour": sim_wall / flight_hours if flight_hours else None,
        "rows": summary_rows,
    }
    (out / "table1.md").write_text(markdown_table(summary_rows, summary), encoding="utf-8")
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")
    _plot(out / "fig7.png", summary_rows, settings)
    say(f"ftop experiment: {len(specs)} flights ({flight_hours:.1f} flight-hours) in "
        f"{total_wall:.0f} s (planning {plan_wall:.0f} s, flying {sim_wall:.0f} s); "
        f"wrote {out}/results.csv, table1.md, fig7.png, summary.json")
    return summary


def source_revision(directory: Path | None = None) -> dict[str, Any]:
    """The code a sweep ran: ftop's version and, in a git checkout, the commit.

    ``directory``: where to ask git (default: the current directory, i.e. the checkout the
    command was run from; the installed package itself is not a checkout). ``commit`` is None
    outside a checkout; ``dirty`` says whether tracked files differed from the commit.
    """
    from .. import __version__

    where = str(directory or Path.cwd())

    def git(*arguments: str) -> str | None:
        try:
            done = subprocess.run(["git", "-C", where, *arguments], capture_output=True,
                                  text=True, timeout=10, check=False)
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout.strip() if done.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--untracked-files=no") if commit else None
    return {"ftop_version": __version__, "commit": commit,
            "dirty": None if status is None else bool(status)}


def _command_line(settings: ExperimentSettings) -> str:
    return (f"ftop experiment table1 --trials {settings.trials} --pois {settings.pois} "
            f"--duration {settings.duration:g} --jobs {settings.jobs}"
            + (f" --size {settings.size:g}" if settings.size != 450.0 else "")
            + (f" --speeds {','.join(f'{v:g}' for v in settings.speeds)}"
               if tuple(settings.speeds) != SPEEDS else "")
            + (f" --methods {','.join(settings.methods)}"
               if tuple(settings.methods) != (*BASELINE_METHODS, "ftop") else "")
            + (f" --scheduler {settings.scheduler}" if settings.scheduler else ""))


CSV_FIELDS = [
    "trial", "method", "v_max", "a_max", "coverage", "max_covar_pct", "max_variance_second_half",
    "max_variance_last_loop", "max_xy_error", "loop_time", "planned_loop_time",
    "planned_max_variance", "diverged", "diverged_at", "saturation_share", "plan_seconds",
    "error",
]


def _records(planned: list, metrics: list[dict | None]) -> list[dict]:
    out = []
    for (trial, row, plan, error, seconds), flight in zip(planned, metrics, strict=True):
        record: dict[str, Any] = {"trial": trial, "method": row.method, "v_max": row.v_max,
                                  "a_max": row.a_max, "plan_seconds": seconds, "error": error}
        if plan is not None:
            record["planned_loop_time"] = plan.loop_time
            record["planned_max_variance"] = plan.max_variance
        if flight is not None:
            for key in CSV_FIELDS:
                if key in flight and key not in ("trial", "method", "v_max", "a_max"):
                    record[key] = flight[key]
            if record.get("max_xy_error") is None and flight.get("diverged"):
                record["max_xy_error"] = math.inf
        out.append(record)
    return out


def _normalise_covariance(records: list[dict]) -> None:
    """Max Covar (%) = 100 (value / best of the trial - 1), per trial (the paper's Table 1)."""
    best: dict[int, float] = {}
    for record in records:
        value = record.get("max_variance_second_half")
        if value is not None and math.isfinite(value):
            best[record["trial"]] = min(best.get(record["trial"], math.inf), value)
    for record in records:
        value = record.get("max_variance_second_half")
        reference = best.get(record["trial"])
        if value is not None and reference:
            record["max_covar_pct"] = 100.0 * (value / reference - 1.0)


def _write_csv(path: Path, records: list[dict]) -> None:
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=CSV_FIELDS, extrasaction="ignore")
        writer.writeheader()
        for record in records:
            writer.writerow({k: ("" if record.get(k) is None else record.get(k))
                             for k in CSV_FIELDS})


def _stats(values: list[float]) -> dict:
    finite = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    if not finite:
        return {"avg": None, "min": None, "max": None, "n": 0}
    array = np.array(finite, dtype=float)
    return {"avg": float(np.mean(array)), "min": float(np.min(array)),
            "max": float(np.max(array)), "n": int(array.size)}


def aggregate(records: list[dict], rows: Sequence[Row]) -> list[dict]:
    """Per row of Table 1: avg/min/max of Max Covar, max x-y error, coverage; mean loop time."""
    out = []
    for row in rows:
        mine = [r for r in records if r["method"] == row.method and r["v_max"] == row.v_max
                and r["a_max"] == row.a_max]
        flown = [r for r in mine if "coverage" in r]
        out.append({
            "method": row.method, "label": row.label, "v_max": row.v_max, "a_max": row.a_max,
            "flights": len(flown), "failed_plans": sum(1 for r in mine if r.get("error")),
            "diverged": sum(1 for r in flown if r.get("diverged")),
            "max_covar_pct": _stats([r.get("max_covar_pct") for r in flown]),
            "max_xy_error": _stats([r.get("max_xy_error") for r in flown]),
            "coverage_pct": _stats([100.0 * r["coverage"] for r in flown]),
            "loop_time": _stats([r.get("loop_time") for r in flown]),
            "planned_loop_time": _stats([r.get("planned_loop_time") for r in mine]),
            "saturation_share": _stats([r.get("saturation_share") for r in flown]),
            "errors": sorted({r["error"] for r in mine if r.get("error")}),
        })
    return out


def _fmt(value: float | None, digits: int = 1, cap: float | None = None) -> str:
    if value is None:
        return "-"
    if cap is not None and value > cap:
        return f">{cap:g}"
    return f"{value:.{digits}f}"


def markdown_table(summary_rows: list[dict], summary: dict | None = None) -> str:
    """Table 1 in the paper's columns (Max X-Y Error above 100 m shown as ">100")."""
    lines = []
    if summary:
        lines.append(f"Command: `{summary['command']}`  ")
        source = summary.get("source") or {}
        if source:
            commit = source.get("commit") or "unknown (not run in a git checkout)"
            lines.append(f"Code: ftop {source.get('ftop_version')}, commit {commit}"
                         + (" with local changes" if source.get("dirty") else "") + "  ")
        lines.append(f"{summary['flights']} flights, {summary['flight_hours']:.1f} flight-hours, "
                     f"wall {summary['wall_seconds']:.0f} s")
        lines.append("")
    lines.append("| Method | v_max | a_max | Max Covar (%) avg | min | max | Max X-Y Error (m) avg "
                 "| min | max | Coverage (%) avg | min | max | Loop Time (s) avg | diverged |")
    lines.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for row in summary_rows:
        covar, error = row["max_covar_pct"], row["max_xy_error"]
        coverage, loop = row["coverage_pct"], row["loop_time"]
        a_max = "-" if row["a_max"] is None else f"{row['a_max']:g}"
        if row["flights"] == 0:
            note = "; ".join(row["errors"])[:80] or "no flights"
            lines.append(f"| {METHOD_LABELS.get(row['method'], row['method'])} | "
                         f"{row['v_max']:g} | {a_max} | {note} |||||||||||")
            continue
        lines.append(
            f"| {METHOD_LABELS.get(row['method'], row['method'])} | {row['v_max']:g} | {a_max} | "
            f"{_fmt(covar['avg'])} | {_fmt(covar['min'])} | {_fmt(covar['max'])} | "
            f"{_fmt(error['avg'], cap=100)} | {_fmt(error['min'], cap=100)} | "
            f"{_fmt(error['max'], cap=100)} | "
            f"{_fmt(coverage['avg'])} | {_fmt(coverage['min'])} | {_fmt(coverage['max'])} | "
            f"{_fmt(loop['avg'])} | {row['diverged']}/{row['flights']} |"
        )
    return "\n".join(lines) + "\n"


def _plot(path: Path, summary_rows: list[dict], settings: ExperimentSettings) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (left, right) = plt.subplots(1, 2, figsize=(12, 4.5))
    labels = []
    for row in summary_rows:
        if row["label"] not in labels:
            labels.append(row["label"])
    for index, label in enumerate(labels):
        mine = [r for r in summary_rows if r["label"] == label and r["flights"] > 0]
        if not mine:
            continue
        speeds = [r["v_max"] for r in mine]
        style = {"color": f"C{index}", "marker": "os^Dv"[index % 5],
                 "linestyle": ("-", "--", "-.", "-", ":")[index % 5], "markersize": 5}
        left.plot(speeds, [r["coverage_pct"]["avg"] for r in mine], label=label, **style)
        covar = [r["max_covar_pct"]["avg"] for r in mine]
        right.plot(speeds, [np.nan if c is None else c for c in covar], label=label, **style)
    left.set_xlabel("v_max (m/s)")
    left.set_ylabel("coverage (%)")
    left.set_title(f"Coverage, {settings.pois} POIs, {settings.trials} trials")
    right.set_xlabel("v_max (m/s)")
    right.set_ylabel("max covariance (% above the trial's best)")
    right.set_yscale("symlog", linthresh=10.0)
    right.set_title("Max Covar (second half of the flight)")
    for axis in (left, right):
        axis.grid(alpha=0.3)
        axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
