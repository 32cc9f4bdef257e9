import dataclasses
import json

import numpy as np
import pytest

from ftop_core.evaluation.baselines import plan_baseline, polyline_plan
from ftop_core.evaluation.scenario import paper_scenario
from ftop_core.planning.planfile import save_plan
from ftop_core.planning.problem import Poi, Problem, Vehicle, save_problem
from ftop_core.planning.tour import tour_geometry
from ftop_core.planning.uncertainty import steady_state_peak
from ftop_core.simulation.quadrotor import ControllerGains
from ftop_core.simulation.simulate import (
    FlightSpec,
    save_flight,
    shortfalls,
    simulate_batch,
    simulate_plan,
)

CONTRACT = {"coverage", "coverage_per_loop", "max_variance_last_loop", "max_xy_error",
            "loop_time", "diverged"}


def square_problem():
    corners = [(0.0, 0.0), (100.0, 0.0), (100.0, 100.0), (0.0, 100.0)]
    w = [0.3, 0.9, 0.5, 0.7]
    pois = tuple(Poi(f"p{i}", (x, y, 20.0), 10.0, w[i], 40.0) for i, (x, y) in enumerate(corners))
    return Problem(pois, Vehicle(16.0, 17.3, 20.0), 1.0)


def square_plan(problem):
    """Chords of 1, 2, 3, 4 s and links of 5 s: a 30 s loop, a whole number of samples."""
    geometry = tour_geometry(problem.centres_xy, problem.radii, np.arange(4))
    chord_speed = 20.0 / np.array([1.0, 2.0, 3.0, 4.0])
    return polyline_plan(problem, geometry, chord_speed, np.full(4, 16.0), "constant")


def test_flying_the_plan_exactly_reaches_the_exact_bound():
    problem = square_problem()
    plan = square_plan(problem)
    assert plan.loop_time == pytest.approx(30.0)
    assert plan.observations.tolist() == [1, 2, 3, 4]
    result = simulate_plan(problem, plan, duration=1500.0, dt=0.05, perfect_tracking=True,
                           sample_phase=0.5)
    m = result.metrics
    expected = steady_state_peak(problem.process_noise, 40.0, 1.0, 30, [1, 2, 3, 4])
    assert m["max_variance_per_poi_last_loop"] == pytest.approx(list(expected), rel=1e-9)
    assert m["max_variance_last_loop"] == pytest.approx(plan.max_variance, rel=1e-9)
    assert m["coverage"] == 1.0 and m["max_xy_error"] == 0.0 and not m["diverged"]
    assert m["loop_time"] == pytest.approx(30.0, abs=1e-6)
    assert result.observed.sum(axis=0).tolist() == [50, 100, 150, 200]


def small_problem(v_max=10.0, pois=6, seed=4):
    base = paper_scenario(pois, seed=seed, size=120.0)
    return dataclasses.replace(base, vehicle=Vehicle(v_max, 17.3, 20.0))


def test_a_baseline_flight_tracks_and_covers_everything_at_low_speed(tmp_path):
    problem = small_problem(8.0, pois=4)
    plan = plan_baseline(problem, "gka2019")
    result = simulate_plan(problem, plan, duration=3 * plan.loop_time)
    m = result.metrics
    assert CONTRACT <= set(m)
    assert not m["diverged"] and m["coverage"] == 1.0 and len(m["coverage_per_loop"]) >= 2
    assert 1.0 < m["max_xy_error"] < 20.0  # the velocity jumps cost some metres
    assert m["loop_time"] == pytest.approx(plan.loop_time, abs=0.3)
    assert np.isfinite(m["max_variance_last_loop"])
    save_flight(result, tmp_path / "flight.json")
    data = json.loads((tmp_path / "flight.json").read_text())
    assert CONTRACT <= set(data) and data["diverged"] is False


def test_diverging_flights_are_stopped_and_reported_without_touching_the_others():
    problem = small_problem(10.0)
    good = plan_baseline(problem, "constant")
    wild = plan_baseline(dataclasses.replace(problem, vehicle=Vehicle(60.0, 17.3, 20.0)),
                         "constant")
    nan = float("nan")
    blow_up = ControllerGains(k_p=(nan, nan, nan), k_d=(2.0, 2.0, 3.0))
    duration = 25.0
    specs = [FlightSpec(problem, good, duration), FlightSpec(problem, wild, duration),
             FlightSpec(problem, good, duration, gains=blow_up)]
    batch = simulate_batch(specs)
    alone = simulate_plan(problem, good, duration=duration)
    assert not batch[0].metrics["diverged"]
    assert batch[0].metrics["max_xy_error"] == pytest.approx(alone.metrics["max_xy_error"],
                                                             rel=1e-9)
    for result in batch[1:]:
        m = result.metrics
        assert m["diverged"] and 0.0 <= m["diverged_at"] < duration
        assert m["max_xy_error"] is None or m["max_xy_error"] > 0
        assert not result.observed[result.sample_times > m["diverged_at"] + 1].any()
    assert batch[1].metrics["max_xy_error"] > 100.0  # left the plan by more than 100 m
    assert batch[2].metrics["diverged_at"] < 1.0  # non-finite state caught at once


def run_cli(argv):
    """The real entry point of the ftop console script, in this process."""
    from ftop_core.cli import main

    return main(argv)


def test_simulate_command_writes_the_flight_and_the_plot(tmp_path, capsys):
    problem = small_problem(10.0, pois=4)
    save_problem(problem, tmp_path / "problem.yaml")
    save_plan(plan_baseline(problem, "constant"), tmp_path / "plan.json")
    code = run_cli(["simulate", str(tmp_path / "problem.yaml"), str(tmp_path / "plan.json"),
                    "--duration", "30", "-o", str(tmp_path / "flight.json"),
                    "--plot", str(tmp_path / "flight.png")])
    assert code == 0
    data = json.loads((tmp_path / "flight.json").read_text())
    assert CONTRACT <= set(data) and data["method"] == "constant"
    assert (tmp_path / "flight.png").stat().st_size > 10_000
    err = capsys.readouterr().err.splitlines()
    assert "coverage" in err[-1]
    assert all(line.startswith("ftop simulate: flying: ") for line in err[:-1])  # progress
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "flight.json", "flight.png", "plan.json", "problem.yaml"]


@pytest.mark.parametrize("content", ["{not json", '{"format": "ftop.plan", "version": 99}',
                                     '{"format": "something-else"}'])
def test_simulate_command_rejects_bad_plan_files(tmp_path, capsys, content):
    problem = small_problem(10.0, pois=4)
    save_problem(problem, tmp_path / "problem.yaml")
    (tmp_path / "plan.json").write_text(content)
    code = run_cli(["simulate", str(tmp_path / "problem.yaml"), str(tmp_path / "plan.json"),
                    "-o", str(tmp_path / "flight.json")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith(f"ftop simulate: error: {tmp_path / 'plan.json'}")
    assert err.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json", "problem.yaml"]


def test_simulate_command_rejects_a_plan_of_another_problem(tmp_path, capsys):
    save_problem(small_problem(10.0, pois=4), tmp_path / "problem.yaml")
    save_plan(plan_baseline(small_problem(10.0, pois=5), "constant"), tmp_path / "plan.json")
    code = run_cli(["simulate", str(tmp_path / "problem.yaml"), str(tmp_path / "plan.json"),
                    "-o", str(tmp_path / "flight.json")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("ftop simulate: error: ") and err.count("\n") == 1
    assert "re-run ftop plan" in err


def test_a_flight_as_planned_has_no_shortfalls():
    problem = square_problem()
    result = simulate_plan(problem, square_plan(problem), duration=1500.0, dt=0.05,
                           perfect_tracking=True, sample_phase=0.5)
    m = result.metrics
    assert m["missed_pois"] == [] and m["pois_over_bound"] == []
    assert (m["min_radius"], m["min_radius_poi"]) == (10.0, "p0")
    assert shortfalls(m) == []


def test_shortfalls_name_what_fell_short():
    """A POI moved away from where the plan goes: missed, over its bound, coverage 3/4."""
    problem = square_problem()
    plan = square_plan(problem)
    moved = dataclasses.replace(problem, pois=(
        *problem.pois[:3], dataclasses.replace(problem.pois[3], position=(0.0, 300.0, 20.0))))
    m = simulate_plan(moved, plan, duration=1500.0, dt=0.05, perfect_tracking=True,
                      sample_phase=0.5).metrics
    assert m["missed_pois"] == ["p3"] and m["pois_over_bound"] == ["p3"]
    assert m["coverage"] == 0.75
    text = "; ".join(shortfalls(m))
    assert "coverage 75.0 % < 100 % (missed 'p3')" in text
    assert f"max variance {m['max_variance_last_loop']:.4g} > planned bound" in text
    assert shortfalls({**m, "max_xy_error": 12.5}) [-1] == "max x-y error 12.5 m > radius 10 m "\
        "of 'p0'"
    assert shortfalls({**m, "loops": 0}) == [
        "no complete loop flown (duration shorter than the loop time)"]
    assert shortfalls({**m, "diverged": True, "diverged_at": 3.25})[0] == "diverged at 3.2 s"


def test_simulate_says_when_the_flight_fell_short_and_exits_0(tmp_path, capsys):
    problem = small_problem(10.0, pois=4)
    save_plan(plan_baseline(problem, "constant"), tmp_path / "plan.json")
    far = dataclasses.replace(problem, pois=(
        *problem.pois[:3], dataclasses.replace(problem.pois[3], position=(5000.0, 5000.0, 20.0))))
    save_problem(far, tmp_path / "problem.yaml")
    code = run_cli(["simulate", str(tmp_path / "problem.yaml"), str(tmp_path / "plan.json"),
                    "--duration", "120", "--dt", "0.01", "-o", str(tmp_path / "flight.json"),
                    "--plot", str(tmp_path / "flight.png")])
    err = capsys.readouterr().err.splitlines()
    assert code == 0
    assert "SHORT OF THE PLAN: coverage 75.0 % < 100 % (missed 'p3')" in err[-1]
    assert json.loads((tmp_path / "flight.json").read_text())["missed_pois"] == ["p3"]
    assert (tmp_path / "flight.png").stat().st_size > 10_000


def test_progress_line_waits_then_reports():
    import io

    from ftop_core.cli.simulation import ProgressLine

    now = [0.0]
    stream = io.StringIO()
    progress = ProgressLine("ftop simulate: flying", 1200.0, stream=stream,
                            clock=lambda: now[0], delay=3.0, interval=10.0)
    for t, sim in ((1.0, 100.0), (2.9, 200.0), (4.0, 300.0), (8.0, 500.0), (14.5, 600.0)):
        now[0] = t
        progress(sim)
    progress.close()
    assert stream.getvalue().splitlines() == [
        "ftop simulate: flying: 300 / 1200 s (25 %), 4 s, about 12 s left",
        "ftop simulate: flying: 600 / 1200 s (50 %), 14 s, about 14 s left",
    ]


@pytest.mark.parametrize("content, message", [
    (b"\x89PNG\r\n\x1a\n\x00", "plan.json:1:1: not UTF-8 text"),
    (b"[" * 100_000 + b"]" * 100_000, "plan.json: not a plan: nested too deeply"),
])
def test_simulate_command_rejects_plan_files_that_are_no_text_or_too_deep(tmp_path, capsys,
                                                                          content, message):
    save_problem(small_problem(10.0, pois=4), tmp_path / "problem.yaml")
    (tmp_path / "plan.json").write_bytes(content)
    code = run_cli(["simulate", str(tmp_path / "problem.yaml"), str(tmp_path / "plan.json"),
                    "-o", str(tmp_path / "flight.json")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("ftop simulate: error: ") and message in err
    assert err.count("\n") == 1
