"""Benchmark of ftop_core.simulation.simulate.simulate_batch: wall time per simulated flight-hour.

Flights are Table-1 style: 80-POI paper scenarios, the three baselines and f-TOP (when
the planner is available) at v_max 10..18 m/s, 2 ms steps. For each batch size B the same
flights are flown for ``--seconds`` of simulated time in one batch; the figure of merit is
wall seconds per simulated flight-hour (one process, one core). The full Table-1 sweep is
250 flights x 20 min = 83.3 flight-hours; the estimate printed at the end assumes ``--jobs 2``
(two batches in parallel) and excludes planning.

Usage:  python benchmarks/bench_simulate.py [--seconds 30] [--batches 1,25,125]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ftop_core.evaluation.baselines import plan_baseline  # noqa: E402
from ftop_core.evaluation.experiments import ftop_available  # noqa: E402
from ftop_core.evaluation.scenario import paper_scenario  # noqa: E402
from ftop_core.planning.problem import Vehicle  # noqa: E402
from ftop_core.simulation.simulate import FlightSpec, simulate_batch  # noqa: E402


def flights(count: int, seconds: float) -> list[FlightSpec]:
    """``count`` flights cycling over methods, speeds and trials."""
    methods = ["constant", "linear", "gka2019"] + (["ftop"] if ftop_available()[0] else [])
    specs, trial = [], 0
    while len(specs) < count:
        base = paper_scenario(80, seed=trial)
        for v_max in (10.0, 12.0, 14.0, 16.0, 18.0):
            for method in methods:
                problem = dataclasses.replace(base, vehicle=Vehicle(v_max, 17.3, 20.0))
                specs.append(FlightSpec(problem, plan_baseline(problem, method), seconds))
        trial += 1
    return specs[:count]


def main() -> None:
    """Run the benchmark and print one line per batch size."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0, help="simulated seconds")
    parser.add_argument("--batches", default="1,25,125", help="batch sizes, comma-separated")
    args = parser.parse_args()
    sizes = [int(x) for x in args.batches.split(",")]
    pool = flights(max(sizes), args.seconds)
    print(f"{'B':>5} {'wall s':>8} {'flight-h':>9} {'s per flight-hour':>18} {'us/step':>8}")
    best = None
    for size in sizes:
        specs = pool[:size]
        started = time.perf_counter()
        simulate_batch(specs)
        wall = time.perf_counter() - started
        hours = size * args.seconds / 3600.0
        per_hour = wall / hours
        steps = args.seconds / 0.002
        print(f"{size:>5} {wall:>8.2f} {hours:>9.3f} {per_hour:>18.2f} {1e6 * wall / steps:>8.0f}")
        best = per_hour
    full_hours = 250 * 1200 / 3600.0
    print(f"full Table-1 sweep ({full_hours:.1f} flight-hours) with --jobs 2, flights only, at "
          f"the largest batch: ~{best * full_hours / 2 / 60:.1f} min")


if __name__ == "__main__":
    main()
