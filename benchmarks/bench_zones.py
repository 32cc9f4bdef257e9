"""Zones: plan time and loop time with and without them on the layouts of tests/test_zones.py.

Usage:  nice -n 19 python benchmarks/bench_zones.py
Prints per layout: the plan time with zones (including the plan without them made for the
comparison), the loop time with and without zones, the links bent around zones, the corridor
SOCPs and the smallest clearance of the densely sampled loop against clearance_m.
"""

from __future__ import annotations

import copy
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ftop_core.planning.plan import PlanOptions, plan  # noqa: E402
from ftop_core.planning.problem import problem_from_dict  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_zones import CIRCLE, U_FENCE, WALL  # noqa: E402


def main() -> None:
    print(f"{'layout':8} {'plan s':>7} {'loop s':>7} {'free s':>7} {'bent':>4} {'socp':>5} "
          f"{'clear m':>8} {'c_m':>5}")
    for name, layout in (("wall", WALL), ("u_fence", U_FENCE), ("circle", CIRCLE)):
        problem = problem_from_dict(copy.deepcopy(layout))
        started = time.perf_counter()
        result = plan(problem, PlanOptions(workers=1))
        elapsed = time.perf_counter() - started
        zones = result.stats["zones"]
        print(f"{name:8} {elapsed:7.2f} {result.loop_time:7.1f} "
              f"{zones['loop_time_without_zones_s']:7.1f} {zones['detour_links']:4d} "
              f"{zones['corridor_socp_count']:5d} {zones['clearance_min_m']:8.3f} "
              f"{zones['clearance_m']:5g}")


if __name__ == "__main__":
    main()
