"""Fuzz run of ``ftop validate`` and ``ftop plan`` over malformed problem files: outcome counts.

The files come from ``tests/fuzz_problems.py`` (kinds: encodings, structure, yaml, numbers,
sizes; ``--extreme`` adds well-formed numbers of extreme magnitude, which are the planner's
value ranges). Every run is classified as ``clean`` (exit 2, one line
``ftop <command>: error: <file>...``), ``success``, ``traceback``, ``hang`` (killed at
``--timeout``) or ``other``; the table counts them per command and kind, and the cases that
were neither clean nor success are listed with their first stderr line.

Usage:
    python benchmarks/fuzz_problem_files.py [--per-kind 40] [--seed 1] [--extreme 20]
        [--timeout 60] [--jobs 2] [--ftop ".venv/bin/ftop"] [--commands validate,plan]

``--ftop`` is the command to run (split on spaces), e.g. ``"python -m ftop_core.cli"`` with
PYTHONPATH set to another checkout, to compare two versions on the same files.
"""

from __future__ import annotations

import argparse
import collections
import os
import shlex
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from fuzz_problems import KINDS, cases, run_ftop, valid_case, write_case  # noqa: E402

VERDICTS = ("clean", "success", "traceback", "hang", "other")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-kind", type=int, default=40)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--extreme", type=int, default=0)
    parser.add_argument("--valid", type=int, default=5)
    parser.add_argument("--timeout", type=float, default=60.0)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--ftop", default=str(Path(sys.executable).absolute().parent / "ftop"))
    parser.add_argument("--commands", default="validate,plan")
    parser.add_argument("--size-limit", type=int, default=4 * 1024 * 1024)
    args = parser.parse_args()

    import random

    rng = random.Random(args.seed + 1)
    selected = cases(args.seed, args.per_kind, args.size_limit, KINDS, extreme=args.extreme)
    selected += [valid_case(rng) for _ in range(args.valid)]
    ftop = shlex.split(args.ftop)
    commands = args.commands.split(",")
    counts: dict[tuple[str, str], collections.Counter] = collections.defaultdict(
        collections.Counter)
    bad: list[str] = []
    with tempfile.TemporaryDirectory(prefix="ftop-fuzz-") as root:
        def one(index: int) -> list[tuple[str, str, str, object]]:
            case = selected[index]
            folder = os.path.join(root, str(index))
            os.mkdir(folder)
            path = os.path.join(folder, "problem.yaml")
            write_case(case, path)
            results = []
            for command in commands:
                outcome = run_ftop(ftop, command, path, folder, args.timeout)
                results.append((command, case.kind, case.label, outcome))
            os.unlink(path)
            return results

        with ThreadPoolExecutor(args.jobs) as pool:
            for results in pool.map(one, range(len(selected))):
                for command, kind, label, outcome in results:
                    counts[command, kind][outcome.verdict] += 1
                    counts[command, "all"][outcome.verdict] += 1
                    if outcome.verdict not in ("clean", "success"):
                        lines = outcome.stderr.strip().splitlines()
                        first = lines[-1] if outcome.verdict == "traceback" and lines else (
                            lines[0] if lines else "")
                        bad.append(f"{command:8} {outcome.verdict:9} {kind}/{label}: "
                                   f"rc={outcome.returncode} {first[:160]}")
    print(f"{len(selected)} files, seed {args.seed}, timeout {args.timeout:g} s, "
          f"ftop = {args.ftop}")
    print(f"{'command':9} {'kind':10} " + " ".join(f"{v:>9}" for v in VERDICTS))
    for command in commands:
        for kind in (*KINDS, "extreme", "valid", "all"):
            counter = counts.get((command, kind))
            if counter:
                print(f"{command:9} {kind:10} " + " ".join(f"{counter[v]:>9}" for v in VERDICTS))
    for line in sorted(bad):
        print("  " + line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
