"""Fleet planning (issue 19): the fleet's worst bound against one vehicle's, and the time.

Prints:

- ``--ratio``: the paper scenario (80 POIs, 450 m), seeds 0-9: for K = 2, 3, 4 the fleet's
  worst bound relative to the single vehicle's, times K (target: at most 1.3), the strategy
  chosen, the closest approach of two vehicles and the planning time; the worst case per K.
- ``--first-seed 10 --check-separation``: the same on seeds the planner was not tuned on, with
  an independent dense check of every pair's separation.
- ``--large``: 1000 POIs (the paper's density, 450 sqrt(1000 / 80) m) with K = 8: wall time
  of ``plan_fleet`` (target: at most 15 s; the vehicles' plans in parallel on the pool), and
  the time of its parts.

Run under nice on a shared machine (the figures then include the other load):
``nice -n 19 .venv/bin/python benchmarks/bench_fleet.py --ratio --large``
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import resource
import time
from dataclasses import replace

import numpy as np

from ftop_core.evaluation.scenario import paper_scenario
from ftop_core.planning.fleet import FleetOptions, plan_fleet
from ftop_core.planning.plan import plan
from ftop_core.planning.problem import default_fleet


def independent_separation(fleet) -> float:
    """Smallest distance of any two vehicles (m), checked apart from the planner.

    A shared loop: every pair at the same instants, every 0.01 s of the common period. A
    partition (unrelated periods): every pair flown at 40 random relative phases, every 0.02 s
    over the longer loop.
    """
    rng = np.random.default_rng(0)
    best = math.inf
    for a, b in itertools.combinations(fleet.vehicles, 2):
        ta, tb = a.plan.trajectory, b.plan.trajectory
        if fleet.common_period is not None:
            times = np.arange(0.0, fleet.common_period, 0.01)
            gap = np.linalg.norm(ta.position(times + a.phase_s) - tb.position(times + b.phase_s),
                                 axis=1)
            best = min(best, float(gap.min()))
            continue
        times = np.arange(0.0, max(ta.period, tb.period), 0.02)
        pa = ta.position(times)
        for offset in rng.uniform(0.0, tb.period, 40):
            best = min(best, float(np.linalg.norm(pa - tb.position(times + offset),
                                                  axis=1).min()))
    return best


def bench_ratio(seeds: range, counts: tuple[int, ...], strategy: str | None,
                check: bool = False) -> None:
    """The fleet's worst bound relative to one vehicle's, per seed and K."""
    worst: dict[int, float] = {k: 0.0 for k in counts}
    closest_independent: dict[int, float] = {k: math.inf for k in counts}
    print(f"paper scenario, 80 POIs, 450 m; ratio = K * fleet bound / single bound "
          f"(target <= 1.3); strategy {strategy or 'auto'}")
    print(f"{'seed':>4} {'single':>9} " + " ".join(
        f"{'K=' + str(k):>6} {'ratio':>6} {'chosen':>9} {'close m':>7} {'s':>5}"
        for k in counts))
    for seed in seeds:
        problem = paper_scenario(80, seed)
        single = plan(problem).max_variance
        row = f"{seed:>4} {single:>9.2f} "
        for k in counts:
            started = time.perf_counter()
            fleet = plan_fleet(replace(problem, fleet=default_fleet(k)),
                               FleetOptions(strategy=strategy))
            elapsed = time.perf_counter() - started
            ratio = k * fleet.max_variance / single
            worst[k] = max(worst[k], ratio)
            close = math.nan if fleet.closest is None else fleet.closest.distance
            if check:
                independent = independent_separation(fleet)
                closest_independent[k] = min(closest_independent[k], independent)
                if independent < 10.0:
                    print(f"  SEPARATION: seed {seed} K={k}: {independent:.2f} m < 10 m")
            row += (f"{fleet.max_variance:>6.1f} {ratio:>6.3f} {fleet.strategy:>9} "
                    f"{close:>7.1f} {elapsed:>5.1f} ")
        print(row, flush=True)
    print("worst ratio per K: " + ", ".join(f"K={k}: {worst[k]:.3f}" for k in counts))
    if check:
        print("closest two vehicles, independent dense check (min_separation 10 m): "
              + ", ".join(f"K={k}: {closest_independent[k]:.2f} m" for k in counts))


def _cpu_seconds() -> float:
    """User + system CPU time of this process and its finished children, s."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def bench_large(count: int, vehicles: int, strategy: str | None) -> None:
    """Wall time of one large fleet plan."""
    size = 450.0 * math.sqrt(count / 80.0)
    problem = replace(paper_scenario(count, 0, size=size), fleet=default_fleet(vehicles))
    before = _cpu_seconds()
    load = os.getloadavg()[0]
    started = time.perf_counter()
    fleet = plan_fleet(problem, FleetOptions(strategy=strategy))
    elapsed = time.perf_counter() - started
    cpu = _cpu_seconds() - before
    stats = fleet.stats
    print(f"{count} POIs in {size:.0f} m, K={vehicles}, strategy {strategy or 'auto'}: "
          f"planned in {elapsed:.2f} s wall (target <= 15 s), {cpu:.2f} s CPU (this process "
          f"and its workers) on {os.cpu_count()} cores, load average {load:.1f} at the start; "
          f"chosen {fleet.strategy}, worst bound {fleet.max_variance:.2f}")
    for key in ("partition_time_s", "vehicle_planning_times_s", "loop_times_s",
                "vehicle_bounds", "candidates"):
        if key in stats:
            print(f"  {key}: {stats[key]}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ratio", action="store_true", help="bound ratios, seeds 0-9")
    parser.add_argument("--large", action="store_true", help="1000 POIs with K = 8")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--first-seed", type=int, default=0, help="--ratio: e.g. 10 for "
                        "seeds the planner was not tuned on")
    parser.add_argument("--check-separation", action="store_true",
                        help="--ratio: check every plan's separation independently")
    parser.add_argument("--strategy", choices=("auto", "partition", "shared"), default=None)
    parser.add_argument("--pois", type=int, default=1000, help="--large: POI count")
    parser.add_argument("--vehicles", type=int, default=8, help="--large: K")
    args = parser.parse_args()
    if not (args.ratio or args.large):
        parser.error("give --ratio and/or --large")
    if args.ratio:
        bench_ratio(range(args.first_seed, args.first_seed + args.seeds), (2, 3, 4),
                    args.strategy, args.check_separation)
    if args.large:
        bench_large(args.pois, args.vehicles, args.strategy)


if __name__ == "__main__":
    main()
