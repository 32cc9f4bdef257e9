"""Problem model: YAML round trip, the paper scenario and clear errors for bad input."""

import copy
import math

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from ftop_core.evaluation.scenario import paper_scenario
from ftop_core.planning.problem import (
    Poi,
    Problem,
    ProblemError,
    Vehicle,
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


GOOD_TEXT = (
    "sampling: {rate_hz: 1.0}\n"
    "vehicle: {v_max: 16.0, a_max: 17.3, altitude: 20.0}\n"
    "pois:\n"
    "  - {id: p0, position: [12.0, 40.0, 20.0], radius: 10.0, process_noise: 0.53,"
    " measurement_noise: 40.0}\n"
    "  - id: p1\n"
    "    position: [60.0, 40.0, 20.0]\n"
    "    radius: 10.0\n"
    "    process_noise: 0.2\n"
    "    measurement_noise: 40.0\n"
)


def test_the_numbers_people_write_are_numbers(tmp_path):
    path = tmp_path / "problem.yaml"
    path.write_text(GOOD_TEXT.replace("0.53", "1e-3").replace("measurement_noise: 40.0}",
                                                              "measurement_noise: 4E1}")
                    .replace("process_noise: 0.2", "process_noise: .5")
                    .replace("rate_hz: 1.0", "rate_hz: 1"))
    problem = load_problem(path)
    assert problem.pois[0].process_noise == 1e-3 and problem.pois[0].measurement_noise == 40.0
    assert problem.pois[1].process_noise == 0.5 and problem.sampling_rate == 1.0


@pytest.mark.parametrize("old, new, message", [
    # the case: the last key used to win silently
    ("    radius: 10.0\n", "    radius: -5.0\n    radius: 10.0\n",
     r"problem.yaml:8:5: duplicate key 'radius' \(first at line 7\)"),
    ("    radius: 10.0\n", "    radius: -5.0\n",
     r"problem.yaml:7: pois\[1\] \(id 'p1'\)\.radius: must be > 0, got -5.0"),
    ("    radius: 10.0\n", "    radius_m: 10.0\n",
     r"problem.yaml:7: pois\[1\] \(id 'p1'\): unknown key 'radius_m' \(did you mean 'radius'"),
    ("    position: [60.0, 40.0, 20.0]\n", "    position: [60.0, .nan, 20.0]\n",
     r"problem.yaml:6: pois\[1\] \(id 'p1'\)\.position\[1\]: must be finite"),
    ("vehicle: {v_max: 16.0,", "vehicle: {v_max: fast,",
     r"problem.yaml:2: vehicle\.v_max: expected a number, got text 'fast'"),
    ("vehicle: {v_max: 16.0, a_max: 17.3, altitude: 20.0}\n", "vehicle:\n",
     r"problem.yaml:2: vehicle: expected a mapping, got null"),
    ("sampling: {rate_hz: 1.0}\n", "",
     r"problem.yaml: problem: missing section 'sampling'"),
    ("rate_hz: 1.0", "rate_hz: !!float abc", r"problem.yaml:1:21: !!float 'abc' is not a number"),
    ("    radius: 10.0\n", "    radius: [10.0\n", r"problem.yaml:8:\d+: not valid YAML"),
])
def test_file_errors_name_the_file_and_line(tmp_path, old, new, message):
    import re

    path = tmp_path / "problem.yaml"
    assert old in GOOD_TEXT
    path.write_text(GOOD_TEXT.replace(old, new, 1))
    with pytest.raises(ProblemError) as caught:
        load_problem(path)
    text = str(caught.value)
    assert re.match(re.escape(str(tmp_path)) + "/" + message, text), text
    assert "\n" not in text


@pytest.mark.parametrize("content, message", [
    (b"", r"empty: expected a problem"),
    (b"# nothing here\n", r"empty: expected a problem"),
    (b"\x89PNG\r\n\x1a\n\x00\x00", r":1:1: not UTF-8 text"),
    (b"just some words\n", r"problem: expected a mapping, got text 'just some words'"),
    (b"- 1\n- 2\n", r"problem: expected a mapping, got a list of 2"),
])
def test_files_that_are_no_problem_at_all(tmp_path, content, message):
    path = tmp_path / "p.yaml"
    path.write_bytes(content)
    with pytest.raises(ProblemError, match=message) as caught:
        load_problem(path)
    assert str(caught.value).startswith(str(path))


def test_error_messages_quote_values_short(tmp_path):
    path = tmp_path / "problem.yaml"
    path.write_text(GOOD_TEXT.replace("radius: 10.0\n", f"radius: {'x' * 1_000_000}\n"))
    with pytest.raises(ProblemError, match=r"radius: expected a number, got text 'x+\.\.\.x+'")\
            as caught:
        load_problem(path)
    assert len(str(caught.value)) < len(str(path)) + 150
    data = copy.deepcopy(GOOD)
    data["pois"][1]["position"] = list(range(100_000))
    with pytest.raises(ProblemError) as caught:
        problem_from_dict(data)
    assert len(str(caught.value)) < 200


def test_many_pois_validate_in_linear_memory():
    """30 000 POIs: the overlap check must not build N x N matrices (some 30 GB here)."""
    side = 200
    pois = [Poi(f"p{i}", (21.0 * (i % side), 21.0 * (i // side), 20.0), 10.0, 0.5, 40.0)
            for i in range(30_000)]
    problem = Problem(tuple(pois), Vehicle(16.0, 17.3, 20.0), 1.0)
    assert problem_from_dict(problem_to_dict(problem)) == problem
    moved = problem_to_dict(problem)
    moved["pois"][29_999]["position"] = [21.0 * 198 + 5.0, 21.0 * 149, 20.0]
    with pytest.raises(ProblemError, match="'p29998' and 'p29999' overlap"):
        problem_from_dict(moved)


def dense_overlap(xy, radii):
    """The first overlapping pair in file order, from every pair (the reference)."""
    for i in range(len(radii)):
        for j in range(i + 1, len(radii)):
            if math.hypot(*(xy[i] - xy[j])) < (radii[i] + radii[j]) * (1 - 1e-12):
                return i, j
    return None


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(-100, 100), st.floats(-100, 100),
                          st.floats(0.1, 60) | st.sampled_from([1.0, 5.0, 0.1, 40.0])),
                min_size=2, max_size=25),
       # scaled within the accepted ranges (positions |x| <= 1e5 m, radii 0.1 to 1e4 m)
       st.sampled_from([1.0, 3.7, 100.0]))
def test_overlap_check_finds_what_every_pair_finds(discs, scale):
    xy = np.array([(x * scale, y * scale) for x, y, _ in discs])
    radii = np.array([r * scale for _, _, r in discs])
    data = copy.deepcopy(GOOD)
    data["pois"] = [{"id": f"q{k}", "position": [float(xy[k, 0]), float(xy[k, 1]), 0.0],
                     "radius": float(radii[k]), "process_noise": 0.1,
                     "measurement_noise": 1.0} for k in range(len(discs))]
    expected = dense_overlap(xy, radii)
    if expected is None:
        assert len(problem_from_dict(data).pois) == len(discs)
    else:
        with pytest.raises(ProblemError,
                           match=rf"regions of 'q{expected[0]}' and 'q{expected[1]}' overlap"):
            problem_from_dict(data)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.text(min_size=1, max_size=10), min_size=2, max_size=4, unique=True))
def test_any_ids_survive_a_save_and_load(tmp_path_factory, ids):
    """Ids such as '1e-3', 'yes', 'null', '0o17' or 'a: b' are written quoted where needed."""
    pois = tuple(Poi(name, (30.0 * k, 0.0, 20.0), 10.0, 0.5, 40.0) for k, name in enumerate(ids))
    problem = Problem(pois, Vehicle(16.0, 17.3, 20.0), 1.0)
    path = tmp_path_factory.mktemp("ids") / "problem.yaml"
    save_problem(problem, path)
    assert load_problem(path).ids == list(ids)
