"""docs/results.md is traceable: its table is the CSV it names, made by the named commit.

The table of our results is recomputed here from ``docs/results/results.csv`` (plain csv and
statistics, not ftop's aggregation), row by row, to the printed digit.
"""

import csv
import json
import math
import re
import statistics
from pathlib import Path

import pytest

from ftop_core.evaluation.experiments import METHOD_LABELS

REPOSITORY = Path(__file__).resolve().parent.parent
DOC = REPOSITORY / "docs" / "results.md"
DATA = REPOSITORY / "docs" / "results"


def our_table(text: str) -> list[list[str]]:
    """Rows of the first table after the '## Ours' heading, as cells."""
    section = text.split("\n## Ours", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| ")]
    assert rows[0].startswith("| Method |")
    return [[cell.strip() for cell in row.strip("|").split("|")] for row in rows[1:]]


def number(text: str) -> float | None:
    return None if text in ("", "-") else float(text)


def shown(value: float, cap: float | None = None) -> str:
    if cap is not None and value > cap:
        return f">{cap:g}"
    return f"{value:.1f}"


@pytest.fixture(scope="module")
def records() -> list[dict]:
    with (DATA / "results.csv").open(newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def test_the_document_names_its_command_commit_and_files():
    text = DOC.read_text(encoding="utf-8")
    summary = json.loads((DATA / "summary.json").read_text(encoding="utf-8"))
    assert summary["source"]["commit"] and re.fullmatch(r"[0-9a-f]{40}",
                                                          summary["source"]["commit"])
    assert summary["source"]["commit"] in text
    assert summary["command"] in " ".join(text.split())
    for name in ("results.csv", "summary.json", "table1.md", "fig7.png"):
        assert (DATA / name).is_file() and f"docs/results/{name}" in text, name


def test_our_table_is_the_csv(records):
    labels = {label: method for method, label in METHOD_LABELS.items()}
    rows = our_table(DOC.read_text(encoding="utf-8"))
    assert len(rows) >= 25
    seen = set()
    for cells in rows:
        method, v_max, a_max = labels[cells[0]], float(cells[1]), number(cells[2])
        mine = [r for r in records if r["method"] == method and float(r["v_max"]) == v_max
                and (number(r["a_max"]) == a_max)]
        flown = [r for r in mine if r["coverage"] != ""]
        assert flown, cells
        seen.update(id(r) for r in mine)

        def stats(column, scale=1.0, rs=flown):
            values = [scale * float(r[column]) for r in rs if r[column] != ""]
            return statistics.fmean(values), min(values), max(values)

        covar = stats("max_covar_pct")
        error = [float(r["max_xy_error"]) for r in flown]
        error = (statistics.fmean(error) if all(map(math.isfinite, error)) else math.inf,
                 min(error), max(error))
        coverage = stats("coverage", 100.0)
        loop = statistics.fmean(float(r["loop_time"]) for r in flown if r["loop_time"] != "")
        diverged = sum(r["diverged"] in ("True", "1", "true") for r in flown)
        expected = [*map(shown, covar), *(shown(e, cap=100) for e in error),
                    *map(shown, coverage), shown(loop), f"{diverged}/{len(flown)}"]
        assert cells[3:] == expected, cells[:3]
    assert len(seen) == len(records)  # every flight of the CSV is in the table
