"""Problem model: YAML round trip, the paper scenario and clear errors for bad input."""

import copy

import numpy as np
import pytest
import yaml

from ftop_core.evaluation.scenario import paper_scenario
from ftop_core.planning.problem import (
    ProblemError,
    dump_problem_yaml,
    load_problem,
    problem_from_dict,
    problem_to_dict,
    save_problem,
)

GOOD = {
    "sampling": {"rate_hz": 1.0},
    "vehicle": {"v_max": 16.0, "a_max": 17.3, "altitude": 20.0},
    "pois": [
        {"id": "p0", "position": [12.0, 40.0, 20.0], "radius": 10.0, "process_noise": 0.53,
         "measurement_noise": 40.0},
        {"id": "p1", "position": [60.0, 40.0, 20.0], "radius": 10.0, "process_noise": 0.2,
         "measurement_noise": 40.0},
    ],
}


def test_round_trip_through_yaml(tmp_path):
    problem = paper_scenario(20, seed=4)
    path = tmp_path / "problem.yaml"
    save_problem(problem, path)
    assert load_problem(path) == problem
    assert problem_from_dict(yaml.safe_load(dump_problem_yaml(problem))) == problem
    assert problem_from_dict(problem_to_dict(problem)) == problem


def test_example_scenario_file_loads():
    from pathlib import Path

    examples = sorted((Path(__file__).parent.parent / "config" / "scenarios").glob("*.yaml"))
    assert examples, "config/scenarios has an example problem"
    for example in examples:
        assert len(load_problem(example).pois) >= 2


def test_paper_scenario_follows_the_setup():
    problem = paper_scenario(80, seed=1)
    xy, r = problem.centres_xy, problem.radii
    assert len(problem.pois) == 80
    assert np.all(xy >= 10.0) and np.all(xy <= 440.0)  # discs inside the 450 m square
    distance = np.hypot(*(xy[:, None] - xy[None, :]).transpose(2, 0, 1))
    np.fill_diagonal(distance, np.inf)
    assert distance.min() >= 20.0
    assert np.all(r == 10.0)
    assert np.all(problem.positions[:, 2] == 20.0)
    w = problem.process_noise
    assert np.all((w > 0) & (w < 1))
    assert np.all(problem.measurement_noise == 40.0)
    assert problem.sampling_rate == 1.0
    assert (problem.vehicle.v_max, problem.vehicle.a_max) == (16.0, 17.3)
    assert paper_scenario(80, seed=1) == problem
    assert paper_scenario(80, seed=2) != problem


def test_paper_scenario_that_cannot_fit_is_an_error():
    with pytest.raises(ProblemError, match="cannot place"):
        paper_scenario(200, seed=0, size=100.0)


def broken(path, value):
    data = copy.deepcopy(GOOD)
    target = data
    for key in path[:-1]:
        target = target[key]
    if value is KeyError:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return data


@pytest.mark.parametrize(
    "path, value, message",
    [
        (("pois", 1, "radius"), 0.0, r"pois\[1\] \(id 'p1'\)\.radius: must be > 0"),
        (("pois", 1, "radius"), -3.0, r"pois\[1\] \(id 'p1'\)\.radius: must be > 0"),
        (("pois", 0, "process_noise"), 0.0, r"id 'p0'\)\.process_noise: must be > 0"),
        (("pois", 0, "measurement_noise"), -1.0, r"measurement_noise: must be > 0"),
        (("pois", 0, "position"), [1.0, float("nan"), 2.0], r"position\[1\]: must be finite"),
        (("pois", 0, "radius"), float("inf"), r"radius: must be finite"),
        (("pois", 0, "radius"), "ten", r"radius: expected a number"),
        (("pois", 0, "position"), [1.0, 2.0], r"position: expected \[x, y, z\]"),
        (("pois", 1, "id"), "p0", r"pois\[1\]: duplicate id 'p0' \(also pois\[0\]\)"),
        (("pois", 1, "position"), [25.0, 40.0, 20.0], r"'p0' and 'p1' overlap"),
        (("pois", 0, "radius_m"), 3.0, r"unknown key 'radius_m' \(did you mean 'radius'\?\)"),
        (("pois", 0, "radius"), KeyError, r"missing key 'radius'"),
        (("vehicle", "v_max"), 0.0, r"vehicle\.v_max: must be > 0"),
        (("vehicle", "a_max"), -2.0, r"vehicle\.a_max: must be > 0"),
        (("vehicle", "j_max"), 0.0, r"vehicle\.j_max: must be > 0"),
        (("vehicle", "vmax"), 3.0, r"vehicle: unknown key 'vmax'"),
        (("sampling", "rate_hz"), 0.0, r"sampling\.rate_hz: must be > 0"),
        (("sampling", "rate_hz"), True, r"sampling\.rate_hz: expected a number"),
        (("pois",), [], r"at least 2 POIs"),
        (("extra",), 1, r"problem: unknown key 'extra'"),
    ],
)
def test_bad_input_names_the_field(path, value, message):
    with pytest.raises(ProblemError, match=message):
        problem_from_dict(broken(path, value))


def test_single_poi_is_rejected():
    data = copy.deepcopy(GOOD)
    data["pois"] = data["pois"][:1]
    with pytest.raises(ProblemError, match="at least 2 POIs"):
        problem_from_dict(data)


def test_touching_discs_are_allowed_and_optional_jerk_round_trips():
    data = broken(("pois", 1, "position"), [32.0, 40.0, 20.0])
    data["vehicle"]["j_max"] = 1000.0
    problem = problem_from_dict(data)
    assert problem.vehicle.j_max == 1000.0
    assert problem_from_dict(problem_to_dict(problem)) == problem


def test_load_reports_the_file_and_bad_yaml(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("pois: [unclosed\n")
    with pytest.raises(ProblemError, match="not valid YAML"):
        load_problem(path)
    with pytest.raises(ProblemError, match="cannot read"):
        load_problem(tmp_path / "missing.yaml")
