import csv
import json
import math

import pytest

from ftop_core.evaluation import experiments
from ftop_core.evaluation.experiments import (
    ExperimentSettings,
    Row,
    aggregate,
    markdown_table,
    run_table1,
    table1_rows,
)


def run_cli(argv):
    """The real entry point of the ftop console script, in this process."""
    from ftop_core.cli import main

    return main(argv)


def test_table1_rows_cover_the_paper():
    rows = table1_rows()
    assert Row("constant", 10.0) in rows and Row("gka2019", 18.0) in rows
    assert Row("ftop", 16.0, 17.3) in rows and Row("ftop", 12.0, 19.2) in rows
    assert len(rows) == 3 * 5 + 2 * 5
    assert [r.method for r in table1_rows(methods=["linear"])] == ["linear"] * 5


def test_quick_experiment_writes_csv_markdown_and_plot(tmp_path, capsys):
    out = tmp_path / "results"
    code = run_cli(["experiment", "table1", "--quick", "--trials", "1", "--duration", "90",
                    "-o", str(out)])
    assert code == 0
    err = capsys.readouterr().err
    assert "planning" in err and "flying" in err and "100.0 %" in err
    with (out / "results.csv").open() as handle:
        records = list(csv.DictReader(handle))
    methods = {r["method"] for r in records}
    assert {"constant", "linear", "gka2019"} <= methods
    assert "ftop" in methods
    assert len(records) == 10
    for record in records:
        assert record["error"] == ""
        assert 0.0 <= float(record["coverage"]) <= 1.0
        assert float(record["max_covar_pct"]) >= 0.0
    assert min(float(r["max_covar_pct"]) for r in records) == 0.0  # the trial's best
    table = (out / "table1.md").read_text()
    assert "Max Covar (%)" in table and "Max X-Y Error (m)" in table and "Coverage (%)" in table
    assert "ftop experiment table1 --trials 1 --pois 8 --duration 90" in table
    assert (out / "fig7.png").stat().st_size > 10_000
    summary = json.loads((out / "summary.json").read_text())
    assert summary["flights"] == len(records) and summary["simulation_wall_per_flight_hour"] > 0
    # traceable: the code that made the numbers (the checkout pytest runs in)
    import subprocess

    import ftop_core

    head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True)
    assert summary["source"]["ftop_version"] == ftop_core.__version__
    assert summary["source"]["commit"] == (head.stdout.strip() if head.returncode == 0 else None)
    if summary["source"]["commit"]:
        assert f"commit {summary['source']['commit']}" in table
    assert experiments.source_revision(tmp_path)["commit"] is None  # not a checkout


def test_a_failing_planner_is_reported_and_the_sweep_goes_on(tmp_path, monkeypatch):
    real = experiments.plan_baseline

    def flaky(problem, method):
        if method == "linear":
            raise RuntimeError("solver exploded")
        return real(problem, method)

    monkeypatch.setattr(experiments, "plan_baseline", flaky)
    settings = ExperimentSettings.quick(trials=1, pois=4, duration=15.0, speeds=(10.0,),
                                        methods=("constant", "linear"))
    summary = run_table1(tmp_path, settings, progress=False, log=lambda text: None)
    assert summary["flights"] == 1 and summary["failed_plans"] == 1
    linear = next(r for r in summary["rows"] if r["method"] == "linear")
    assert linear["flights"] == 0 and "solver exploded" in linear["errors"][0]
    assert "solver exploded" in (tmp_path / "table1.md").read_text()


def test_parallel_jobs_give_the_same_numbers_as_one_job(tmp_path):
    settings = ExperimentSettings.quick(trials=2, pois=4, duration=10.0, speeds=(12.0,),
                                        methods=("constant", "gka2019"))
    one = run_table1(tmp_path / "one", settings, progress=False, log=lambda text: None)
    two = run_table1(tmp_path / "two", ExperimentSettings(**{**settings.__dict__, "jobs": 2}),
                     progress=False, log=lambda text: None)
    for a, b in zip(one["rows"], two["rows"], strict=True):
        assert a["max_xy_error"] == pytest.approx(b["max_xy_error"], rel=1e-9)
        assert a["coverage_pct"] == b["coverage_pct"]


def test_markdown_shows_diverged_errors_as_over_100():
    records = [
        {"trial": 0, "method": "constant", "v_max": 16.0, "a_max": None, "coverage": 0.5,
         "max_xy_error": math.inf, "diverged": True, "max_covar_pct": 300.0, "loop_time": None},
        {"trial": 1, "method": "constant", "v_max": 16.0, "a_max": None, "coverage": 0.9,
         "max_xy_error": 40.0, "diverged": False, "max_covar_pct": 0.0, "loop_time": 200.0},
    ]
    rows = aggregate(records, [Row("constant", 16.0)])
    assert rows[0]["diverged"] == 1 and rows[0]["coverage_pct"]["avg"] == pytest.approx(70.0)
    line = markdown_table(rows).splitlines()[-1]
    assert "| >100 | 40.0 | >100 |" in line and "| 1/2 |" in line


def test_cruise_search_rows_run_on_request(tmp_path):
    out = tmp_path / "cruise"
    code = run_cli(["experiment", "table1", "--quick", "--trials", "1", "--duration", "60",
                    "--methods", "ftop,ftop_cruise", "--speeds", "16", "--no-progress",
                    "-o", str(out)])
    assert code == 0
    with (out / "results.csv").open() as handle:
        records = list(csv.DictReader(handle))
    assert sorted(r["method"] for r in records) == ["ftop", "ftop", "ftop_cruise", "ftop_cruise"]
    assert all(r["error"] == "" for r in records)
    bound = {(r["method"], r["a_max"]): float(r["planned_max_variance"]) for r in records}
    for a_max in {r["a_max"] for r in records}:  # v_max itself is one of the candidates
        assert bound["ftop_cruise", a_max] <= bound["ftop", a_max] * (1 + 1e-9)
    assert "f-TOP cruise search" in (out / "table1.md").read_text()


def test_an_unwritable_output_directory_is_refused_before_the_sweep(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for output, message in ((blocker, "exists and is not a directory"),
                            (blocker / "sub", "cannot write there")):
        code = run_cli(["experiment", "table1", "--quick", "--trials", "1", "--no-progress",
                        "-o", str(output)])
        err = capsys.readouterr().err
        assert code == 2 and err.startswith(f"ftop experiment: error: -o {output}: {message}")
        assert err.count("\n") == 1
