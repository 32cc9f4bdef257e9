"""Benchmark of ftop_core.planning.tour.visit_order: run time and optimality gap.

Instances are paper-style (Sec. 6): non-overlapping observation discs of radius 10 m whose
centres are rejection-sampled in a square (ENU, metres) -- 450 m for N <= 80, grown with sqrt(N)
beyond that to keep the paper's POI density.  The gap is measured against the exact Held-Karp
optimum for N = 10 and against the best of several much longer runs with other seeds ("best
known") for larger N.

Usage:  python benchmarks/bench_tour.py [--instances K] [--long] [--split 2000 4000]
(``--long`` also computes the best-known reference for N = 1000, which takes a minute.)
``--split N ...``: tours of the paper scenario (``paper_scenario(N, 0, size)``, the sizes of
``bench_plan.py``) above SPLIT_MIN, searched in parts as plan() does (two worker processes)
and as one search of the whole (SPLIT_MIN raised above N), for tour seeds 0-2: time and
length of each, and the split tour's length relative to the whole one's.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ftop_core.planning import tour as tour_module  # noqa: E402
from ftop_core.planning.tour import exact_tour, tour_length, visit_order  # noqa: E402

RADIUS = 10.0  # m


def random_discs(n: int, rng: np.random.Generator, r: float = RADIUS) -> np.ndarray:
    """Draw n disc centres (m) in a square of side 450 * max(1, sqrt(n / 80)), >= 2r apart."""
    side = 450.0 * max(1.0, np.sqrt(n / 80.0))
    pts = np.empty((0, 2))
    while len(pts) < n:
        p = rng.uniform(r, side - r, size=2)
        if len(pts) == 0 or np.min(np.hypot(*(pts - p).T)) >= 2.0 * r:
            pts = np.vstack([pts, p])
    return pts


def timed_order(pts: np.ndarray, **kwargs) -> tuple[np.ndarray, float]:
    """visit_order and its wall-clock time (s)."""
    t0 = time.perf_counter()
    order = visit_order(pts, **kwargs)
    return order, time.perf_counter() - t0


def reference_length(pts: np.ndarray, n_long: int, kicks_per_node: float) -> float:
    """Exact optimum for small N, else the best of ``n_long`` long runs with other seeds (m)."""
    if len(pts) <= 11:
        return exact_tour(pts)[1]
    return min(
        tour_length(pts, visit_order(pts, seed=100 + s, kicks_per_node=kicks_per_node))
        for s in range(n_long)
    )


def bench_split(counts: list[int], seeds: int = 3) -> None:
    """Split tour (parts in two processes) against one search of the whole, per tour seed."""
    import multiprocessing

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_plan import size_for

    from ftop_core.evaluation.scenario import paper_scenario

    print(f"{'N':>5} {'seed':>4} {'split [s]':>9} {'whole [s]':>9} {'split [m]':>11} "
          f"{'whole [m]':>11} {'longer [%]':>10}")
    split_min = tour_module.SPLIT_MIN
    for n in counts:
        pts = paper_scenario(n, seed=0, size=size_for(n)).centres_xy
        for seed in range(seeds):
            with multiprocessing.get_context("fork").Pool(2) as pool:
                split, t_split = timed_order(
                    pts, seed=seed, map_parts=lambda f, jobs, p=pool: p.imap(f, jobs))
            tour_module.SPLIT_MIN = n + 1
            try:
                whole, t_whole = timed_order(pts, seed=seed)
            finally:
                tour_module.SPLIT_MIN = split_min
            a, b = tour_length(pts, split), tour_length(pts, whole)
            print(f"{n:5d} {seed:4d} {t_split:9.2f} {t_whole:9.2f} {a:11.1f} {b:11.1f} "
                  f"{100.0 * (a / b - 1.0):10.3f}", flush=True)


def main() -> None:
    """Print run time and gap per instance size, then the gap statistics vs Held-Karp."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--instances", type=int, default=5, help="instances per size")
    parser.add_argument("--long", action="store_true", help="reference for N = 1000 too")
    parser.add_argument("--split", type=int, nargs="+", metavar="N",
                        help="only: split against whole tours at these sizes")
    args = parser.parse_args()
    if args.split:
        bench_split(args.split)
        return

    # (N, instances, long runs, kicks per node of the long runs); long runs = 0 -> no gap
    plan = [
        (10, args.instances, 0, 0.0),
        (80, args.instances, 3, 60.0),
        (320, max(1, args.instances // 2), 2, 30.0),
        (1000, 1, 1 if args.long else 0, 30.0),
    ]
    print(
        f"{'N':>5} {'inst':>4} {'time mean [s]':>13} {'time max [s]':>12} "
        f"{'gap mean [%]':>12} {'gap max [%]':>11} {'reference':>12}"
    )
    for n, n_inst, n_long, kpn in plan:
        rng = np.random.default_rng(1000 + n)
        times, gaps = [], []
        for _ in range(n_inst):
            pts = random_discs(n, rng)
            order, dt = timed_order(pts)
            times.append(dt)
            length = tour_length(pts, order)
            if n <= 11 or n_long > 0:
                ref = min(reference_length(pts, n_long, kpn), length)
                gaps.append(100.0 * (length / ref - 1.0))
        ref_name = "exact" if n <= 11 else (f"best of {n_long}x{kpn:g}N" if n_long else "-")
        gap_mean = f"{np.mean(gaps):12.3f}" if gaps else f"{'-':>12}"
        gap_max = f"{np.max(gaps):11.3f}" if gaps else f"{'-':>11}"
        print(
            f"{n:5d} {n_inst:4d} {np.mean(times):13.3f} {np.max(times):12.3f} "
            f"{gap_mean} {gap_max} {ref_name:>12}"
        )

    # gap statistics against Held-Karp on many small instances
    rng = np.random.default_rng(7)
    gaps = []
    for trial in range(200):
        n = int(rng.integers(4, 12))
        pts = random_discs(n, rng)
        gaps.append(tour_length(pts, visit_order(pts, seed=trial)) / exact_tour(pts)[1] - 1.0)
    g = 100.0 * np.array(gaps)
    print(
        f"vs Held-Karp, 200 instances N=4..11: optimal {np.mean(g <= 1e-7) * 100:.1f} %, "
        f"mean gap {g.mean():.4f} %, max gap {g.max():.4f} %"
    )


if __name__ == "__main__":
    main()
