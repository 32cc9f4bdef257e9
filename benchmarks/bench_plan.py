"""Full plan() timing on the paper scenario: median and breakdown.

Run: .venv/bin/python benchmarks/bench_plan.py [--pois 80 320] [--seeds 5]
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np

from ftop_core.evaluation.scenario import paper_scenario
from ftop_core.planning.plan import PlanOptions, plan


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--pois", type=int, nargs="+", default=[80, 320])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--workers", type=int, default=None,
                        help="region-search processes (default: all cores)")
    args = parser.parse_args()
    keys = ("planning_time_s", "tour_time_s", "gka_time_s", "region_search_time_s",
            "socp_time_s", "bound_time_s")
    for count in args.pois:
        rows = []
        for seed in range(args.seeds):
            result = plan(paper_scenario(count, seed=seed), PlanOptions(workers=args.workers))
            rows.append(result.stats)
            print(f"N={count} seed={seed}: {result.stats['planning_time_s']:.2f} s, "
                  f"loop {result.loop_time:.0f} s, bound {result.max_variance:.2f}, "
                  f"{result.stats['socp_count']} SOCPs", flush=True)
        print(f"N={count}: medians over {args.seeds} seeds")
        for key in keys:
            print(f"  {key:22s} {statistics.median(r[key] for r in rows):8.3f}")
        solves = np.array([r["socp_count"] for r in rows])
        per_solve = np.array([r["socp_time_s"] / r["socp_count"] for r in rows])
        print(f"  SOCP count             {np.median(solves):8.0f}  "
              f"({np.median(solves) / count:.1f} per region)")
        print(f"  median time per SOCP   {1e3 * np.median(per_solve):8.3f} ms")


if __name__ == "__main__":
    main()
