"""GKA timing (N = 80, 1000) and GKA-vs-exhaustive statistics on small cases.

Run: .venv/bin/python benchmarks/bench_gka.py [--cases 1000]
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import time

import numpy as np

from ftop_core.evaluation.scenario import paper_scenario
from ftop_core.planning.gka import (
    GkaInput,
    free_observations,
    greedy_knockdown,
    optimal_observations,
    peak_variances,
)
from ftop_core.planning.tour import tour_geometry, visit_order


def paper_input(count: int, seed: int, min_dwell: float) -> GkaInput:
    size = 450.0 * np.sqrt(count / 80.0)  # the density of the paper's 80 POIs
    problem = paper_scenario(count, seed=seed, size=size)
    order = visit_order(problem.centres_xy, seed=0)
    geometry = tour_geometry(problem.centres_xy, problem.radii, order)
    travel = float(geometry.link_length.sum()) / problem.vehicle.v_max
    return GkaInput(problem.process_noise[order], problem.measurement_noise[order],
                    problem.sampling_rate, travel, np.full(count, min_dwell))


def timing(repeats: int) -> None:
    print("GKA timing (median of repeats, ms)")
    for count in (80, 1000):
        for dwell in (0.0, 1.3):
            data = paper_input(count, seed=1, min_dwell=dwell)
            rows = {}
            for name, run in (("gka certified", lambda d=data: greedy_knockdown(d)),
                              ("gka prop2", lambda d=data: greedy_knockdown(d, stopping="prop2")),
                              ("exact optimum", lambda d=data: optimal_observations(d))):
                times = []
                for _ in range(repeats):
                    start = time.perf_counter()
                    result = run()
                    times.append(time.perf_counter() - start)
                rows[name] = (statistics.median(times) * 1e3, result)
            base = rows["exact optimum"][1].max_variance
            for name, (ms, result) in rows.items():
                print(f"  N={count:5d} min_dwell={dwell:.1f}s {name:14s} {ms:8.2f} ms  "
                      f"iterations={result.iterations:5d} bound={result.max_variance:.6f} "
                      f"(+{100 * (result.max_variance / base - 1):.4f} % vs exact)")


def exhaustive(data: GkaInput, top: int) -> tuple[float, np.ndarray]:
    best, best_d = np.inf, None
    for combo in itertools.product(*[range(int(a), top + 1) for a in free_observations(data)]):
        _, peaks = peak_variances(data, np.array(combo))
        if peaks.max() < best:
            best, best_d = float(peaks.max()), np.array(combo)
    return best, best_d


def statistics_vs_exhaustive(cases: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    compared = 0
    misses: list[tuple[float, GkaInput, np.ndarray, np.ndarray]] = []
    prop2_misses = 0
    for _ in range(cases):
        n = int(rng.integers(2, 5))
        data = GkaInput(rng.uniform(0.01, 1.0, n), float(rng.choice([1.0, 5.0, 40.0])),
                        float(rng.choice([1.0, 2.0])), float(rng.uniform(0.0, 40.0)),
                        rng.uniform(0.0, 3.0, n) * (rng.random(n) < 0.5))
        greedy = greedy_knockdown(data)
        prop2 = greedy_knockdown(data, stopping="prop2")
        if np.any(greedy.observations > 8):
            continue
        best, best_d = exhaustive(data, 8)
        if np.any(best_d >= 8):
            continue  # the optimum may lie outside the searched box
        compared += 1
        gap = greedy.max_variance / best - 1
        if gap > 1e-12:
            misses.append((gap, data, greedy.observations, best_d))
        prop2_misses += prop2.max_variance / best - 1 > 1e-12
    print(f"\nGKA vs exhaustive search (N <= 4, d_i <= 8): {compared} cases")
    print(f"  greedy (certified stopping) optimal in {compared - len(misses)} "
          f"({100 * (compared - len(misses)) / compared:.1f} %)")
    if misses:
        gaps = np.array([m[0] for m in misses])
        print(f"  misses: mean {100 * gaps.mean():.3f} %, max {100 * gaps.max():.3f} %")
        gap, data, got, best_d = max(misses, key=lambda m: m[0])
        print("  worst example: w =", np.round(data.process_noise, 4).tolist(),
              "v =", data.measurement_noise[0], "f_s =", data.sampling_rate,
              "travel =", round(data.travel_time, 3), "min_dwell =",
              np.round(data.min_dwell, 3).tolist())
        print("    greedy d =", got.tolist(), " optimal d =", best_d.tolist())
    print(f"  paper's Prop. 2 rule not optimal in {prop2_misses} "
          f"({100 * prop2_misses / compared:.1f} %)")


def wide_hunt(cases: int, seed: int) -> None:
    """Greedy vs the exact optimum on wider random cases (w up to 8, per-POI v, dwells).

    The exact optimum equals exhaustive search (tests/test_gka.py).
    """
    rng = np.random.default_rng(seed)
    compared = misses = 0
    for _ in range(cases):
        n = int(rng.integers(2, 5))
        w = rng.uniform(0.01, 2, n) ** rng.choice([1, 2, 3])
        v = rng.uniform(0.1, 50, n) if rng.random() < 0.5 else float(rng.uniform(0.1, 50))
        data = GkaInput(w, v, float(rng.choice([0.5, 1.0, 2.0, 5.0])), float(rng.uniform(0, 20)),
                        rng.uniform(0, 4, n) * (rng.random(n) < 0.6))
        greedy = greedy_knockdown(data)
        exact = optimal_observations(data, start=greedy)
        if np.any(greedy.observations > 7) or np.any(exact.observations > 7):
            continue
        compared += 1
        misses += greedy.max_variance > exact.max_variance * (1 + 1e-12)
    print(f"\nwide hunt: greedy optimal in {compared - misses} of {compared} cases")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cases", type=int, default=600)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--seed", type=int, default=12)
    parser.add_argument("--wide", type=int, default=0,
                        help="also compare greedy with the exact optimum on this many wider cases")
    args = parser.parse_args()
    timing(args.repeats)
    statistics_vs_exhaustive(args.cases, args.seed)
    if args.wide:
        wide_hunt(args.wide, args.seed + 87)


if __name__ == "__main__":
    main()
