"""plan() speed, scale, memory, quality and monotonicity on the paper scenario (issue #11).

Prints exactly the figures the issue names, as medians over seeds:

- ``--pois 80 320 1000 4000``: plan() time and its stages (tour, observations, region searches,
  SOCP solver time, bound), SOCP count; the time per POI of every N relative to the smallest.
  Problems are ``paper_scenario(N, seed, size)`` with ``size = 450 sqrt(N / 80)`` m, except
  the issue's 2000 POIs in 3000 m and 4000 POIs in 3600 m (``--size`` overrides).
- ``--process 80 2000 4000``: the whole ``ftop plan`` process (imports included) in a child
  process: wall time and peak RSS (polled from /proc: VmHWM, and the worker tree).
- ``--quality``: loop time and bound of seeds 0-9 at 80 POIs (``--save FILE`` writes them as
  JSON, ``--compare FILE`` prints the relative change against such a file per seed).
- ``--monotone``: v_max 10..24 step 2 at a_max 17.3 and a_max 11.3..23.3 step 2 at v_max 16,
  seeds 0-9: every case where the bound rises with the limit (it must never).
- ``--progress-gaps 1000 4000``: the longest time between two calls of plan()'s progress
  callback, per stage (a cancel takes effect at the next call).

The code measured is whatever ``ftop_core`` Python imports (PYTHONPATH selects a tree, e.g. an
unmodified copy for a before/after comparison in the same run). Run heavy cases under
``nice``; on a shared machine compare figures of the same run only.

Run: .venv/bin/python benchmarks/bench_plan.py [--pois 80 320] [--seeds 5] [--process 80]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from ftop_core.evaluation.scenario import paper_scenario
from ftop_core.planning.plan import PlanOptions, plan
from ftop_core.planning.problem import Problem, Vehicle, save_problem

ISSUE_SIZES = {2000: 3000.0, 4000: 3600.0}  # m, the sizes named in issue #11
STAGES = ("planning_time_s", "tour_time_s", "gka_time_s", "region_search_time_s",
          "socp_time_s", "bound_time_s")


def size_for(count: int) -> float:
    """Side of the square (m) for ``count`` POIs: the paper's density, or the issue's size."""
    return ISSUE_SIZES.get(count, 450.0 * math.sqrt(count / 80.0))


def timed_plan(problem: Problem, options: PlanOptions) -> tuple[float, object]:
    """(wall time of plan(), the plan)."""
    start = time.perf_counter()
    result = plan(problem, options)
    return time.perf_counter() - start, result


def bench_sizes(counts: list[int], seeds: int, workers: int | None) -> None:
    per_poi: dict[int, float] = {}
    for count in counts:
        rows = []
        walls = []
        for seed in range(seeds):
            problem = paper_scenario(count, seed=seed, size=size_for(count))
            wall, result = timed_plan(problem, PlanOptions(workers=workers))
            walls.append(wall)
            rows.append(result.stats)
            print(f"N={count} seed={seed}: {wall:.3f} s, loop {result.loop_time:.0f} s, "
                  f"bound {result.max_variance:.3f}, {result.stats['socp_count']} SOCPs",
                  flush=True)
        median = statistics.median(walls)
        per_poi[count] = median / count
        print(f"N={count} (size {size_for(count):.0f} m): medians over {seeds} seeds")
        print(f"  {'plan() wall':22s} {median:8.3f} s   ({1e3 * median / count:.3f} ms per POI)")
        for key in STAGES[1:]:
            values = [r.get(key, float("nan")) for r in rows]
            print(f"  {key:22s} {statistics.median(values):8.3f} s")
        solves = statistics.median(r["socp_count"] for r in rows)
        print(f"  {'SOCP count':22s} {solves:8.0f}     ({solves / count:.2f} per region)")
        per_solve = statistics.median(r["socp_time_s"] / max(1, r["socp_count"]) for r in rows)
        print(f"  {'solver time per SOCP':22s} {1e3 * per_solve:8.3f} ms", flush=True)
    if len(per_poi) > 1:
        smallest = min(per_poi)
        for count, value in sorted(per_poi.items()):
            print(f"time per POI at N={count}: {1e3 * value:.3f} ms = "
                  f"{value / per_poi[smallest]:.2f} x that at N={smallest}")


def _status_kb(pid: int, field: str) -> int:
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as handle:
            for line in handle:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except (OSError, ValueError):
        pass
    return 0


def _descendants(pid: int) -> list[int]:
    found, todo = [], [pid]
    while todo:
        parent = todo.pop()
        try:
            with open(f"/proc/{parent}/task/{parent}/children", encoding="ascii") as handle:
                children = [int(c) for c in handle.read().split()]
        except OSError:
            children = []
        found.extend(children)
        todo.extend(children)
    return found


class PeakMemory:
    """Peak memory of a child process and its workers, polled from /proc every 5 ms.

    Not ``wait4``'s ru_maxrss: Linux carries a process's high-water mark across fork and exec,
    so a child of a large benchmark process would report the benchmark's own peak. VmHWM is
    the high-water mark of the child's own (post-exec) memory; the tree's peak is the largest
    sum of VmRSS over the child and its worker processes seen at one poll.
    """

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self.hwm_kb = 0
        self.tree_kb = 0
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._poll, daemon=True)
        self._thread.start()

    def _poll(self) -> None:
        while not self._done.is_set():
            self.hwm_kb = max(self.hwm_kb, _status_kb(self.pid, "VmHWM"))
            tree = [self.pid, *_descendants(self.pid)]
            self.tree_kb = max(self.tree_kb, sum(_status_kb(p, "VmRSS") for p in tree))
            self._done.wait(0.005)

    def stop(self) -> float:
        """Stop polling; the peak in MB (the larger of VmHWM and the tree's peak)."""
        self._done.set()
        self._thread.join()
        return max(self.hwm_kb, self.tree_kb) / 1024.0


def run_process(count: int, seed: int, workdir: Path) -> tuple[float, float]:
    """(wall time s, peak RSS MB) of ``python -m ftop_core.cli plan`` on one problem."""
    problem_file = workdir / f"problem_{count}_{seed}.yaml"
    if not problem_file.exists():
        save_problem(paper_scenario(count, seed=seed, size=size_for(count)), problem_file)
    command = [sys.executable, "-m", "ftop_core.cli", "plan", str(problem_file),
               "-o", str(workdir / "plan.json")]
    start = time.perf_counter()
    child = subprocess.Popen(command, cwd=workdir, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, env=dict(os.environ))
    memory = PeakMemory(child.pid)
    # the exit status is collected only after the last poll: the pid stays the child's
    os.waitid(os.P_PID, child.pid, os.WEXITED | os.WNOWAIT)
    peak = memory.stop()
    child.wait()
    wall = time.perf_counter() - start
    errors = child.stderr.read().decode() if child.stderr else ""
    if child.returncode != 0:
        raise SystemExit(f"ftop plan failed for N={count}: {errors}")
    return wall, peak


def bench_process(counts: list[int], seeds: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        workdir = Path(tmp)
        for count in counts:
            walls, peaks = [], []
            for seed in range(seeds):
                wall, peak = run_process(count, seed, workdir)
                walls.append(wall)
                peaks.append(peak)
                print(f"ftop plan N={count} seed={seed}: {wall:.3f} s, peak RSS {peak:.0f} MB",
                      flush=True)
            print(f"ftop plan N={count}: median {statistics.median(walls):.3f} s, "
                  f"peak RSS median {statistics.median(peaks):.0f} MB, max {max(peaks):.0f} MB",
                  flush=True)


def quality(seeds: int, workers: int | None) -> dict[str, list[float]]:
    table: dict[str, list[float]] = {}
    for seed in range(seeds):
        wall, result = timed_plan(paper_scenario(80, seed=seed), PlanOptions(workers=workers))
        table[str(seed)] = [result.loop_time, result.max_variance]
        print(f"seed {seed}: loop {result.loop_time:.6g} s, bound {result.max_variance:.6g}, "
              f"{wall:.3f} s", flush=True)
    return table


def compare(table: dict[str, list[float]], reference_file: Path) -> None:
    reference = json.loads(reference_file.read_text())
    worst_loop = worst_bound = -math.inf
    for seed, (loop, bound) in table.items():
        if seed not in reference:
            continue
        old_loop, old_bound = reference[seed]
        d_loop, d_bound = loop / old_loop - 1.0, bound / old_bound - 1.0
        worst_loop, worst_bound = max(worst_loop, d_loop), max(worst_bound, d_bound)
        print(f"seed {seed}: loop {old_loop:.6g} -> {loop:.6g} s ({100 * d_loop:+.2f} %), "
              f"bound {old_bound:.6g} -> {bound:.6g} ({100 * d_bound:+.2f} %)")
    print(f"worst change against {reference_file}: loop {100 * worst_loop:+.2f} %, "
          f"bound {100 * worst_bound:+.2f} % (positive = worse)")


def monotone(seeds: int, workers: int | None) -> None:
    sweeps = {
        "v_max": [(float(v), 17.3) for v in range(10, 25, 2)],
        "a_max": [(16.0, 11.3 + 2 * k) for k in range(7)],
    }
    for name, limits in sweeps.items():
        rises = 0
        walls = []
        for seed in range(seeds):
            base = paper_scenario(80, seed=seed)
            bounds = []
            for v_max, a_max in limits:
                problem = Problem(base.pois, Vehicle(v_max, a_max, base.vehicle.altitude),
                                  base.sampling_rate)
                wall, result = timed_plan(problem, PlanOptions(workers=workers))
                walls.append(wall)
                bounds.append(result.max_variance)
            steps = [b / a - 1.0 for a, b in zip(bounds, bounds[1:], strict=False)]
            bad = [(limits[k + 1], s) for k, s in enumerate(steps) if s > 0.0]
            rises += len(bad)
            print(f"{name} seed {seed}: bounds " + " ".join(f"{b:.2f}" for b in bounds)
                  + ("" if not bad else "  RISES: " + ", ".join(
                      f"{name}={lim[0] if name == 'v_max' else lim[1]:g} +{100 * s:.3f} %"
                      for lim, s in bad)), flush=True)
        print(f"{name} sweep: {rises} rises over {seeds} seeds; plan() median "
              f"{statistics.median(walls):.3f} s, max {max(walls):.3f} s", flush=True)


def progress_gaps(counts: list[int], workers: int | None) -> None:
    for count in counts:
        problem = paper_scenario(count, seed=0, size=size_for(count))
        gaps: dict[str, float] = {}
        last = [time.perf_counter(), "start"]

        def record(stage: str, fraction: float, gaps: dict = gaps, last: list = last) -> None:
            now = time.perf_counter()
            gaps[stage] = max(gaps.get(stage, 0.0), now - last[0])
            last[0], last[1] = now, stage

        start = time.perf_counter()
        plan(problem, PlanOptions(workers=workers), progress=record)
        wall = time.perf_counter() - start
        print(f"N={count}: plan {wall:.1f} s; longest gap before a progress call, by stage: "
              + ", ".join(f"{stage} {gap:.2f} s" for stage, gap in gaps.items()), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--pois", type=int, nargs="*", default=None)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--process", type=int, nargs="*", default=None,
                        help="POI counts for the whole-process time and peak RSS")
    parser.add_argument("--quality", action="store_true", help="seeds 0-9 at 80 POIs")
    parser.add_argument("--save", type=Path, help="--quality: write the table as JSON")
    parser.add_argument("--compare", type=Path, help="--quality: compare with a saved table")
    parser.add_argument("--monotone", action="store_true", help="v_max and a_max sweeps")
    parser.add_argument("--progress-gaps", type=int, nargs="*", default=None,
                        help="POI counts: longest interval between progress calls")
    parser.add_argument("--workers", type=int, default=None,
                        help="region-search processes (default: plan()'s default)")
    args = parser.parse_args()
    nothing = (args.pois is None and args.process is None and args.progress_gaps is None
               and not (args.quality or args.monotone))
    if args.pois or nothing:
        bench_sizes(args.pois or [80, 320], args.seeds, args.workers)
    if args.process:
        bench_process(args.process, args.seeds)
    if args.quality:
        table = quality(10, args.workers)
        if args.save:
            args.save.write_text(json.dumps(table, indent=1) + "\n")
        if args.compare:
            compare(table, args.compare)
    if args.monotone:
        monotone(10, args.workers)
    if args.progress_gaps:
        progress_gaps(args.progress_gaps, args.workers)


if __name__ == "__main__":
    main()
