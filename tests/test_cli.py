"""The ``ftop`` command line, run as a real process (console script installed by pip)."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from ftop_core.planning.uncertainty import steady_state_peak

FTOP = shutil.which("ftop", path=os.path.dirname(sys.executable)) or shutil.which("ftop")


def ftop(*args, cwd=None):
    assert FTOP, "the ftop console script is installed next to the interpreter"
    return subprocess.run([FTOP, *args], capture_output=True, text=True, cwd=cwd, timeout=120)


def test_scenario_is_deterministic_and_validates(tmp_path):
    first, second = tmp_path / "a.yaml", tmp_path / "b.yaml"
    assert ftop("scenario", "--pois", "30", "--seed", "5", "-o", str(first)).returncode == 0
    assert ftop("scenario", "--pois", "30", "--seed", "5", "-o", str(second)).returncode == 0
    assert first.read_bytes() == second.read_bytes()
    data = yaml.safe_load(first.read_text())
    assert len(data["pois"]) == 30 and set(data) == {"sampling", "vehicle", "pois"}
    result = ftop("validate", str(first))
    assert result.returncode == 0
    assert result.stdout.count("\n") == 1 and "30 POIs" in result.stdout


def test_validate_rejects_bad_input_without_traceback(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text(
        "sampling: {rate_hz: 1.0}\nvehicle: {v_max: 16.0, a_max: 17.3, altitude: 20.0}\n"
        "pois:\n"
        "  - {id: a, position: [0, 0, 20], radius: 10, process_noise: 0.5, measurement_noise: 40}\n"
        "  - {id: b, position: [5, 0, 20], radius: 10, process_noise: 0.5, measurement_noise: 40}\n"
    )
    result = ftop("validate", str(path))
    assert result.returncode != 0
    assert "'a' and 'b' overlap" in result.stderr
    assert "Traceback" not in result.stderr
    missing = ftop("validate", str(tmp_path / "nope.yaml"))
    assert missing.returncode != 0 and "Traceback" not in missing.stderr


def test_bound_json_matches_the_library():
    result = ftop("bound", "--w", "0.5,0.2", "--v", "40", "--fs", "1", "--loop-time", "100",
                  "--observations", "1,3", "--json")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    expected = steady_state_peak([0.5, 0.2], 40.0, 1.0, 100, [1, 3])
    assert data["peak_variance"] == pytest.approx(list(expected), rel=1e-12)
    assert data["max"] == pytest.approx(max(expected), rel=1e-12)


def test_bound_text_and_non_integer_loop():
    text = ftop("bound", "--w", "0.5", "--v", "40", "--fs", "1", "--loop-time", "100",
                "--observations", "2")
    assert text.returncode == 0 and "max:" in text.stdout
    refused = ftop("bound", "--w", "0.5", "--v", "40", "--fs", "1", "--loop-time", "100.5",
                   "--observations", "2")
    assert refused.returncode != 0 and "--round up" in refused.stderr
    rounded = ftop("bound", "--w", "0.5", "--v", "40", "--fs", "1", "--loop-time", "100.5",
                   "--observations", "2", "--round", "up", "--json")
    assert json.loads(rounded.stdout)["loop_samples"] == 101


@pytest.mark.parametrize(
    "args, message",
    [
        (["--w", "0.5,0.0"], "--w"),
        (["--w", "0.5,0.2", "--observations", "1,2,3"], "expected 1 or 3"),
        (["--w", "0.5", "--observations", "200"], "do not fit"),
        (["--w", "abc"], "comma-separated numbers"),
    ],
)
def test_bound_bad_input(args, message):
    base = {"--w": "0.5", "--v": "40", "--fs": "1", "--loop-time": "100", "--observations": "1"}
    for flag, value in zip(args[::2], args[1::2], strict=True):
        base[flag] = value
    flat = [item for pair in base.items() for item in pair]
    result = ftop("bound", *flat)
    assert result.returncode != 0
    assert message in result.stderr
    assert "Traceback" not in result.stderr


def test_example_problem_validates():
    example = Path(__file__).parent.parent / "config" / "scenarios" / "paper_80.yaml"
    assert ftop("validate", str(example)).returncode == 0


def test_plan_writes_json_samples_and_plot(tmp_path):
    problem = tmp_path / "problem.yaml"
    assert ftop("scenario", "--pois", "8", "--seed", "2", "--size", "150", "-o",
                str(problem)).returncode == 0
    out, csv, png = tmp_path / "plan.json", tmp_path / "samples.csv", tmp_path / "plan.png"
    result = ftop("plan", str(problem), "-o", str(out), "--samples", str(csv), "--dt", "0.05",
                  "--plot", str(png))
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    for key in ("loop_time", "max_variance", "order", "pois", "trajectory", "stats"):
        assert key in data
    assert len(data["order"]) == 8 and len(data["pois"]) == 8
    for poi in data["pois"]:
        assert set(poi) >= {"id", "observations", "peak_variance", "dwell"}
        assert poi["observations"] >= 1 and len(poi["dwell"]) == 2
    assert data["max_variance"] == pytest.approx(max(p["peak_variance"] for p in data["pois"]))
    lines = csv.read_text().splitlines()
    assert lines[0] == "t,x,y,z,vx,vy,vz,ax,ay,az"
    rows = [list(map(float, line.split(","))) for line in lines[1:]]
    assert rows[0][0] == 0.0 and rows[-1][0] == pytest.approx(data["loop_time"])
    assert len(rows) == round(data["loop_time"] / 0.05) + 1
    assert rows[0][1:4] == pytest.approx(rows[-1][1:4], abs=1e-6)  # periodic
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plan_reports_an_infeasible_region(tmp_path):
    problem = tmp_path / "problem.yaml"
    problem.write_text(
        # a 0.1 m disc at j_max 0.1: even 1 m/s needs 3 m to stop
        "sampling: {rate_hz: 1.0}\n"
        "vehicle: {v_max: 100.0, a_max: 100.0, j_max: 0.1, altitude: 20.0}\n"
        "pois:\n"
        "  - {id: a, position: [0, 0, 20], radius: 0.1, process_noise: 0.5, "
        "measurement_noise: 40}\n"
        "  - {id: b, position: [90, 0, 20], radius: 10, process_noise: 0.5, "
        "measurement_noise: 40}\n"
    )
    result = ftop("plan", str(problem), "-o", str(tmp_path / "plan.json"))
    assert result.returncode != 0
    assert "POI 'a'" in result.stderr or "POI 'b'" in result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "plan.json").exists()
