"""Benchmark of the region SOCP and the shortest-dwell search (paper numbers: r = 10 m).

Random radial entry/exit angles at v_max 12/16/20 m/s, a_max 17.3 m/s^2, t_min = d / f_s = 1 s.
Prints the median time of one region SOCP, the solves per region and the time of
``shortest_feasible_dwell`` per region and for an 80-region plan.

Run: ``python benchmarks/bench_region.py [--regions 80] [--seed 0] [--j-max 1000]``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from ftop_core.planning.region import (
    InfeasibleRegion,
    Limits,
    Region,
    shortest_feasible_dwell,
    solve_region,
)

RADIUS = 10.0
A_MAX = 17.3


def random_region(rng: np.random.Generator, speed: float, poi_id: int) -> Region:
    """Entry and exit on the circle at random angles, velocities radial at full speed."""
    a_in, a_out = rng.uniform(0.0, 2 * np.pi, size=2)
    u_in = np.array([np.cos(a_in), np.sin(a_in)])
    u_out = np.array([np.cos(a_out), np.sin(a_out)])
    return Region(
        poi_id, np.zeros(2), RADIUS, RADIUS * u_in, -speed * u_in, RADIUS * u_out, speed * u_out
    )


def turn_angle_deg(region: Region) -> float:
    """Angle between entry and exit velocity [deg]."""
    cosang = region.v_in @ region.v_out / (np.linalg.norm(region.v_in) ** 2)
    return float(np.degrees(np.arccos(np.clip(cosang, -1.0, 1.0))))


def bench_single_solve(speed: float, j_max: float | None, repeats: int = 200) -> float:
    """Median wall time [s] of one region SOCP (feasible, ~2 s dwell, cached pattern)."""
    rng = np.random.default_rng(1)
    limits = Limits(speed, A_MAX, j_max)
    times = []
    regions = [random_region(rng, speed, i) for i in range(repeats)]
    solve_region(regions[0], limits, 2.5)  # build the cached pattern
    for reg in regions:
        t0 = time.perf_counter()
        solve_region(reg, limits, 2.5)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    """Run the benchmark and print a table."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--regions", type=int, default=80)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--j-max", type=float, default=None)
    parser.add_argument("--t-min", type=float, default=1.0)
    args = parser.parse_args()

    print(f"r = {RADIUS} m, a_max = {A_MAX} m/s^2, j_max = {args.j_max}, t_min = {args.t_min} s")
    for speed in (12.0, 16.0, 20.0):
        limits = Limits(speed, A_MAX, args.j_max)
        one = bench_single_solve(speed, args.j_max)
        rng = np.random.default_rng(args.seed)
        regions = [random_region(rng, speed, i) for i in range(args.regions)]
        for cold in (True, False):
            walls, solves, solver_times, dwell, infeasible = [], [], [], [], 0
            worst = (0.0, 0.0)
            t_plan = time.perf_counter()
            for reg in regions:
                t0 = time.perf_counter()
                try:
                    res = shortest_feasible_dwell(reg, limits, args.t_min)
                except InfeasibleRegion:
                    infeasible += 1
                    continue
                finally:
                    walls.append(time.perf_counter() - t0)
                solves.append(res.n_solves)
                solver_times.append(res.solver_time_s / res.n_solves)
                dwell.append(res.solution.duration)
                if res.solution.duration > worst[1]:
                    worst = (turn_angle_deg(reg), res.solution.duration)
            t_plan = time.perf_counter() - t_plan
            label = "cold cache" if cold else "warm cache"
            med_solve_ms = statistics.median(solver_times) * 1e3
            print(
                f"v_max {speed:4.0f} m/s ({label}): one SOCP median {one * 1e3:5.2f} ms | "
                f"per region: {statistics.median(solves):4.1f} solves (max {max(solves)}), "
                f"solver {med_solve_ms:5.2f} ms/solve, "
                f"wall median {statistics.median(walls) * 1e3:5.1f} ms, "
                f"max {max(walls) * 1e3:5.1f} ms | {len(regions)} regions: {t_plan:5.2f} s"
            )
            print(
                f"    dwell {min(dwell):.2f}-{max(dwell):.2f} s "
                f"(longest at turn {worst[0]:.0f} deg), infeasible regions: {infeasible}"
            )


if __name__ == "__main__":
    main()
