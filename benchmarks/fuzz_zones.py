"""Unseen layouts with zones: random keep-outs over paper scenarios, planned and checked.

Usage:  nice -n 19 python benchmarks/fuzz_zones.py [--first 0] [--count 20]
Per seed: 3-9 POIs of ``paper_scenario(n, seed, 150 m)``, 1-3 keep-outs (circles of 2-12 m,
boxes of 2-40 m) at random, a fence around the field one time in two, clearance 0.5-3 m.
Prints whether validation refused it (and why), else the plan time, the loop time with and
without zones, the links bent around zones, and the smallest distance of the loop sampled
every 2 ms to the zones as given (which must be at least clearance_m; "VIOLATION" if not).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ftop_core.evaluation.scenario import paper_scenario  # noqa: E402
from ftop_core.planning.free_space import zone_distance  # noqa: E402
from ftop_core.planning.plan import PlanOptions, plan  # noqa: E402
from ftop_core.planning.problem import Problem, ProblemError, check_problem  # noqa: E402
from ftop_core.planning.zones import Fence, KeepOut, Zones  # noqa: E402


def layout(seed: int) -> Problem:
    """The random problem of ``seed`` (see the module docstring)."""
    rng = np.random.default_rng(seed)
    base = paper_scenario(int(rng.integers(3, 10)), seed=seed, size=150.0)
    zones = []
    for k in range(int(rng.integers(1, 4))):
        if rng.random() < 0.5:
            x, y = rng.uniform(0, 150, 2)
            zones.append(KeepOut(f"c{k}", center=(float(x), float(y)),
                                 radius=float(rng.uniform(2, 12))))
        else:
            x, y = (float(v) for v in rng.uniform(0, 150, 2))
            w, h = (float(v) for v in rng.uniform(2, 40, 2))
            zones.append(KeepOut(f"b{k}", polygon=((x, y), (x + w, y), (x + w, y + h),
                                                   (x, y + h))))
    fence = (Fence(((-30.0, -30.0), (180.0, -30.0), (180.0, 180.0), (-30.0, 180.0)))
             if rng.random() < 0.5 else None)
    return replace(base, zones=Zones(fence=fence, keep_out=tuple(zones),
                                     clearance_m=float(rng.uniform(0.5, 3))))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--first", type=int, default=0)
    parser.add_argument("--count", type=int, default=20)
    args = parser.parse_args()
    for seed in range(args.first, args.first + args.count):
        problem = layout(seed)
        assert problem.zones is not None
        try:
            check_problem(problem)
        except ProblemError as error:
            print(f"{seed}: refused: {error}", flush=True)
            continue
        started = time.perf_counter()
        result = plan(problem, PlanOptions(workers=1))
        elapsed = time.perf_counter() - started
        zones = result.stats["zones"]
        times = np.arange(0.0, result.loop_time, 0.002)
        distance, _ = zone_distance(result.trajectory.sample(times).position[:, :2],
                                    problem.zones)
        closest = float(distance.min())
        verdict = "" if closest >= problem.zones.clearance_m * (1 - 1e-6) else " VIOLATION"
        print(f"{seed}: {len(problem.pois)} POIs, planned in {elapsed:.1f} s, loop "
              f"{result.loop_time:g} s ({zones['loop_time_without_zones_s']:g} s without "
              f"zones), {zones['detour_links']} bent links, closest {closest:.3f} m "
              f"(clearance_m {problem.zones.clearance_m:.2f}){verdict}", flush=True)


if __name__ == "__main__":
    main()
