"""Fuzz: malformed problem files through the real ``ftop validate`` and ``ftop plan`` scripts.

Whatever a file holds, each run must end, within a timeout, with exit 0, or with exit 2 and one
line ``ftop <command>: error: <file>...`` naming the file: no traceback, no hang, no second line.
The files come from ``fuzz_problems.py`` (by kind: encodings, structure, YAML features, numbers,
sizes), a bounded sample per run drawn with a fixed seed (``FTOP_FUZZ_SEED`` draws another);
``benchmarks/fuzz_problem_files.py`` runs many more and counts the outcomes.
"""

from __future__ import annotations

import os
import random
import shutil
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest
from fuzz_problems import KINDS, cases, run_ftop, valid_case, write_case

from ftop_core.planning.problem import PROBLEM_FILE_LIMITS

FTOP = shutil.which("ftop", path=os.path.dirname(sys.executable)) or shutil.which("ftop")
SEED = int(os.environ.get("FTOP_FUZZ_SEED", "20261216"))
PER_KIND = 6
TIMEOUT_S = 60.0  # per run; a bounded reader answers in seconds


def test_every_malformed_file_gives_one_clean_line_or_a_plan(tmp_path):
    assert FTOP, "the ftop console script is installed next to the interpreter"
    selected = cases(SEED, PER_KIND, PROBLEM_FILE_LIMITS.max_bytes, KINDS)
    rng = random.Random(SEED)
    selected += [valid_case(rng) for _ in range(2)]
    assert {case.kind for case in selected} == {*KINDS, "valid"}

    def run(index):
        folder = tmp_path / str(index)
        folder.mkdir()
        path = folder / "problem.yaml"
        write_case(selected[index], path)
        return [(command, run_ftop([FTOP], command, str(path), str(folder), TIMEOUT_S))
                for command in ("validate", "plan")]

    failures = []
    with ThreadPoolExecutor(2) as pool:
        for case, results in zip(selected, pool.map(run, range(len(selected))), strict=True):
            for command, outcome in results:
                if outcome.verdict not in ("clean", "success"):
                    failures.append(f"{command} {case.kind}/{case.label}: {outcome.verdict}, "
                                    f"exit {outcome.returncode}, stderr {outcome.stderr[-400:]!r}")
                if case.kind == "valid":
                    assert outcome.verdict == "success", (command, outcome)
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("kind", KINDS)
def test_generators_draw_different_files_per_seed(kind):
    first = cases(1, 6, 4096, (kind,))
    again = cases(1, 6, 4096, (kind,))
    other = cases(2, 6, 4096, (kind,))
    assert first == again and first != other
