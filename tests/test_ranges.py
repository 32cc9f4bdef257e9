"""Accepted ranges (issue #12): refused outside with the range and why, safe everywhere inside.

Property tests at the edges of :data:`ftop_core.planning.problem.RANGES`: validation accepts a
value exactly when it is in range (the message names the field, the POI, the range and the
reason); the exact bound, GKA and whole plans finish with finite, feasible results for values
at and between the edges (plans: a fixed, derandomised set of small edge problems).
"""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ftop_core.planning.gka import GkaInput, greedy_knockdown, optimal_observations
from ftop_core.planning.plan import PlanOptions, plan
from ftop_core.planning.problem import (
    RANGES,
    Poi,
    Problem,
    ProblemError,
    Vehicle,
    check_problem,
    problem_from_dict,
)
from ftop_core.planning.region import InfeasibleRegion
from ftop_core.planning.uncertainty import steady_state_peak


def problem_dict(**changes):
    data = {
        "sampling": {"rate_hz": 1.0},
        "vehicle": {"v_max": 16.0, "a_max": 17.3, "altitude": 20.0},
        "pois": [
            {"id": "p0", "position": [12.0, 40.0, 20.0], "radius": 10.0,
             "process_noise": 0.5, "measurement_noise": 40.0},
            {"id": "p1", "position": [60.0, 40.0, 20.0], "radius": 10.0,
             "process_noise": 0.2, "measurement_noise": 40.0},
        ],
    }
    for path, value in changes.items():
        *head, last = path.split(".")
        node = data
        for key in head:
            node = node[int(key)] if key.isdigit() else node[key]
        node[int(last) if last.isdigit() else last] = value
    return data


FIELDS = [  # (path in the dict, range name, unit shown)
    ("sampling.rate_hz", "rate_hz"),
    ("vehicle.v_max", "v_max"),
    ("vehicle.a_max", "a_max"),
    ("vehicle.j_max", "j_max"),
    ("vehicle.altitude", "altitude"),
    ("pois.1.radius", "radius"),
    ("pois.1.process_noise", "process_noise"),
    ("pois.1.measurement_noise", "measurement_noise"),
]


def around(range_name):
    """Values at, just inside and just outside a range's edges, and far outside."""
    accepted = RANGES[range_name]
    edges = []
    for edge in (accepted.low, accepted.high):
        step = max(abs(edge), 1.0) * 1e-9
        edges += [edge, edge - step, edge + step]
    return st.sampled_from(edges) | st.floats(
        min_value=-1e30 if accepted.low < 0 else accepted.low / 1e6,
        max_value=accepted.high * 1e6 if accepted.high > 0 else 1e30,
        allow_nan=False, allow_infinity=False)


@pytest.mark.parametrize(("path", "name"), FIELDS)
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_validation_accepts_exactly_the_range_and_says_why(path, name, data):
    value = data.draw(around(name))
    accepted = RANGES[name]
    raw = problem_dict(**{path: value})
    # keep the noise ratio in range while a noise value moves (its own range is tested)
    if name in ("process_noise", "measurement_noise"):
        other = "measurement_noise" if name == "process_noise" else "process_noise"
        raw["pois"][1][other] = value * 40.0 if name == "process_noise" else value / 40.0
        if not RANGES[other].low <= raw["pois"][1][other] <= RANGES[other].high:
            return
    inside = accepted.low <= value <= accepted.high
    if name == "radius" and value > 24.0:  # would overlap p0 (48 m away, radius 10)
        raw["pois"][1]["position"] = [12.0 + 10.0 + value + 1.0, 40.0, 20.0]
        if raw["pois"][1]["position"][0] > RANGES["horizontal_position"].high:
            return
    if inside:
        problem_from_dict(raw)
        return
    with pytest.raises(ProblemError) as caught:
        problem_from_dict(raw)
    message = str(caught.value)
    assert path.split(".")[-1] in message
    assert accepted.describe() in message and accepted.why in message
    if path.startswith("pois"):
        assert "(id 'p1')" in message


def test_positions_noise_ratio_and_poi_count_are_bounded():
    for x in (1e5 + 1.0, -1e12, 1e300):
        with pytest.raises(ProblemError, match=r"pois\[0\] \(id 'p0'\)\.position\[0\].*"
                                               r"accepted range -100000 to 100000 m"):
            problem_from_dict(problem_dict(**{"pois.0.position": [x, 0.0, 20.0]}))
    with pytest.raises(ProblemError, match="position\\[2\\].*-10000 to 10000 m"):
        problem_from_dict(problem_dict(**{"pois.0.position": [0.0, 0.0, 1e30]}))
    with pytest.raises(ProblemError, match="measurement_noise \\* rate_hz / process_noise"):
        problem_from_dict(problem_dict(**{"pois.0.measurement_noise": 1e12,
                                          "pois.0.process_noise": 1.0}))
    with pytest.raises(ProblemError, match="2 to 100000 POIs"):
        problem_from_dict(problem_dict(pois=[problem_dict()["pois"][0]] * 100_001))
    with pytest.raises(ProblemError, match="integer of about 5000 digits.* is too large"):
        problem_from_dict(problem_dict(**{"pois.0.radius": 10**4999}))
    # plan() checks problems made in code too (e.g. from ROS messages)
    pois = (Poi("a", (0.0, 0.0, 20.0), 10.0, 0.5, 40.0), Poi("b", (1e12, 0.0, 20.0), 10.0, 0.5,
                                                             40.0))
    with pytest.raises(ProblemError, match="position"):
        plan(Problem(pois, Vehicle(16.0, 17.3, 20.0), 1.0))


def log_edge(name):
    accepted = RANGES[name]
    return st.sampled_from([accepted.low, accepted.high]) | st.floats(
        math.log(accepted.low), math.log(accepted.high)).map(math.exp)


@st.composite
def noise(draw):
    """(w, v, f_s) inside their ranges and the noise-ratio range, often at the edges."""
    rate = draw(log_edge("rate_hz"))
    w = draw(log_edge("process_noise"))
    ratio = draw(log_edge("noise_ratio"))
    v = min(max(ratio * w / rate, RANGES["measurement_noise"].low),
            RANGES["measurement_noise"].high)
    return w, v, rate


@settings(max_examples=60, deadline=None)
@given(first=noise(), second=noise(), travel=st.floats(0.0, 1e6), dwell=st.floats(0.0, 100.0))
def test_bound_and_observations_are_finite_at_the_edges(first, second, travel, dwell):
    rate = first[2]
    data = GkaInput([first[0], second[0]], [first[1], second[1]], rate, travel,
                    [dwell, 0.0], max_observations=[max(1, int(dwell * rate)) + 50] * 2)
    greedy = greedy_knockdown(data)
    exact = optimal_observations(data, start=greedy)
    assert np.isfinite(exact.max_variance) and exact.max_variance > 0
    assert exact.max_variance <= greedy.max_variance * (1 + 1e-12)
    peaks = steady_state_peak(data.process_noise, data.measurement_noise, rate,
                              exact.loop_samples, exact.observations)
    assert np.all(np.isfinite(peaks)) and np.all(peaks > 0)


@st.composite
def edge_problem(draw):
    """2-3 POIs in a row, every value at an edge of its range or between."""
    count = draw(st.integers(2, 3))
    radii = [draw(log_edge("radius")) for _ in range(count)]
    spacing = 2.2 * max(radii)
    start = -RANGES["horizontal_position"].high + max(radii)
    if start + spacing * (count - 1) > RANGES["horizontal_position"].high:
        radii = [min(r, 1e3) for r in radii]
        spacing = 2.2 * max(radii)
    pois = []
    rate = draw(log_edge("rate_hz"))
    for k in range(count):
        w = draw(log_edge("process_noise"))
        ratio = draw(log_edge("noise_ratio"))
        v = min(max(ratio * w / rate, 1e-12), 1e12)
        z = draw(st.sampled_from([-1e4, 0.0, 1e4]))
        pois.append(Poi(f"p{k}", (start + spacing * k, start + 0.3 * spacing * k, z), radii[k],
                        w, v))
    vehicle = Vehicle(draw(log_edge("v_max")), draw(log_edge("a_max")),
                      draw(st.sampled_from([-1e4, 20.0, 1e4])),
                      draw(st.none() | log_edge("j_max")))
    return Problem(tuple(pois), vehicle, rate)


@settings(max_examples=15, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(problem=edge_problem())
def test_plans_at_the_edges_are_feasible_or_fail_cleanly(problem):
    try:
        check_problem(problem)
    except ProblemError:
        return  # an edge combination outside a range (e.g. the noise ratio): refused, fine
    try:
        result = plan(problem, PlanOptions(workers=1))
    except InfeasibleRegion as error:
        assert error.poi_id in problem.ids
        return
    assert np.isfinite(result.max_variance) and result.max_variance > 0
    assert math.isfinite(result.loop_time) and result.loop_time > 0
    t = np.linspace(0.0, result.loop_time, 20001)
    sample = result.trajectory.sample(t)
    vehicle = problem.vehicle
    assert np.all(np.isfinite(sample.position))
    assert np.linalg.norm(sample.velocity, axis=1).max() <= vehicle.v_max * (1 + 1e-6)
    assert np.linalg.norm(sample.acceleration, axis=1).max() <= vehicle.a_max * (1 + 1e-6)
    assert result.cruise_speed <= vehicle.v_max
