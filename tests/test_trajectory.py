"""Trajectory type: periodic sampling, dictionary round trip, clear errors for bad files."""

import json

import numpy as np
import pytest

from ftop_core.errors import PlanFormatError
from ftop_core.planning.planfile import load_plan
from ftop_core.planning.trajectory import (
    LineSegment,
    SplineSegment,
    Trajectory,
    TrajectoryFormatError,
)


def square_loop():
    side, speed = 10.0, 2.0
    corners = np.array([[0, 0, 5], [10, 0, 5], [10, 10, 5], [0, 10, 5]], dtype=float)
    segments = []
    for k in range(4):
        direction = (corners[(k + 1) % 4] - corners[k]) / side
        segments.append(LineSegment(k * side / speed, side / speed, corners[k], speed * direction))
    return Trajectory(period=4 * side / speed, segments=tuple(segments))


def test_sampling_is_periodic_and_piecewise_linear():
    loop = square_loop()
    t = np.array([0.0, 2.5, 5.0, 7.5, 20.0, 22.5, -17.5])
    sample = loop.sample(t)
    np.testing.assert_allclose(sample.position[:2], [[0, 0, 5], [5, 0, 5]])
    np.testing.assert_allclose(sample.position[2], [10, 0, 5])
    np.testing.assert_allclose(sample.position[4:6], sample.position[:2])
    np.testing.assert_allclose(sample.position[6], sample.position[1])
    np.testing.assert_allclose(loop.position(t), sample.position)
    assert np.all(sample.acceleration == 0) and np.all(sample.jerk == 0)


def test_spline_segment_matches_its_control_points():
    points = np.column_stack([np.arange(7.0), np.arange(7.0) ** 2, np.full(7, 3.0)])
    spline = SplineSegment(0.0, 4 * 0.5, 0.5, points)
    loop = Trajectory(period=2.0, segments=(spline,))
    start = loop.sample(0.0)
    np.testing.assert_allclose(start.position[0], (points[0] + 4 * points[1] + points[2]) / 6)
    np.testing.assert_allclose(start.velocity[0], (points[2] - points[0]) / (2 * 0.5))
    back = Trajectory.from_dict(json.loads(json.dumps(loop.to_dict())))
    t = np.linspace(0, 2, 101)
    np.testing.assert_array_equal(back.sample(t).jerk, loop.sample(t).jerk)


def test_segments_must_be_contiguous_and_cover_the_period():
    loop = square_loop()
    with pytest.raises(ValueError, match="starts at"):
        Trajectory(period=20.0, segments=(loop.segments[0], loop.segments[2]))
    with pytest.raises(ValueError, match="period"):
        Trajectory(period=25.0, segments=loop.segments)


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d.update(version=99), "unsupported format version"),
        (lambda d: d["segments"][0].update(type="arc"), "unknown segment type"),
        (lambda d: d["segments"][0].update(start=[1, 2]), "expected 3 finite numbers"),
        (lambda d: d.pop("period"), "malformed"),
    ],
)
def test_bad_trajectory_dictionaries(mutate, message):
    data = square_loop().to_dict()
    mutate(data)
    with pytest.raises(TrajectoryFormatError, match=message):
        Trajectory.from_dict(data)


def test_corrupt_or_foreign_plan_files(tmp_path):
    corrupt = tmp_path / "corrupt.json"
    corrupt.write_text('{"format": "ftop.plan", "version": 1, "trajec')
    with pytest.raises(PlanFormatError, match="not valid JSON"):
        load_plan(corrupt)
    foreign = tmp_path / "foreign.json"
    foreign.write_text(json.dumps({"format": "ftop.plan", "version": 7}))
    with pytest.raises(PlanFormatError, match="version 7 is not supported"):
        load_plan(foreign)
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"hello": 1}))
    with pytest.raises(PlanFormatError, match="not an ftop plan"):
        load_plan(other)


def test_vectorised_sampler_matches_per_segment_b_spline_evaluation():
    from ftop_core.planning.bspline import evaluate

    rng = np.random.default_rng(4)
    points = rng.normal(size=(12, 3)) * 5
    spline = SplineSegment(0.0, 9 * 0.3, 0.3, points)
    end = spline.evaluate(np.array([spline.duration]), 0)[0]
    velocity = spline.evaluate(np.array([spline.duration]), 1)[0]
    line = LineSegment(spline.duration, 1.5, end, velocity)
    loop = Trajectory(period=spline.duration + 1.5, segments=(spline, line))
    t = rng.uniform(0, spline.duration, 500)
    sample = loop.sample(t)
    for derivative, name in enumerate(("position", "velocity", "acceleration", "jerk")):
        np.testing.assert_allclose(getattr(sample, name), evaluate(points, 0.3, t, derivative),
                                   rtol=1e-10, atol=1e-9)
    later = loop.sample(spline.duration + np.array([0.0, 0.7, 1.4]))
    np.testing.assert_allclose(later.position, end + np.outer([0.0, 0.7, 1.4], velocity),
                               atol=1e-9)


# --- the file format and its checks, pinned for mutation testing (benchmarks/mutation.py) ------


def mixed_loop():
    """A spline dwelling in POI 'a', then a line back: every field of the format in use."""
    rng = np.random.default_rng(11)
    points = rng.normal(size=(8, 3)) * 4
    spline = SplineSegment(0.0, 5 * 0.4, 0.4, points, poi_id="a")
    end = spline.evaluate(np.array([spline.duration]), 0)[0]
    line = LineSegment(spline.duration, 3.0, end, (points[0] - end) / 3.0)
    return Trajectory(period=spline.duration + 3.0, segments=(spline, line),
                      dwell={"a": (0.25, 1.5)})


def test_the_dictionary_keys_are_the_documented_format():
    data = mixed_loop().to_dict()
    assert list(data) == ["format", "version", "period", "segments", "dwell"]
    assert data["format"] == "ftop.trajectory" and data["version"] == 1
    assert data["dwell"] == {"a": [0.25, 1.5]}
    spline, line = data["segments"]
    assert list(spline) == ["type", "start_time", "duration", "knot_spacing", "control_points",
                            "poi_id"]
    assert spline["type"] == "bspline" and spline["poi_id"] == "a"
    assert list(line) == ["type", "start_time", "duration", "start", "velocity"]
    assert line["type"] == "line" and line["start_time"] == spline["duration"]
    no_poi = SplineSegment(0.0, 0.4, 0.4, np.zeros((4, 3))).to_dict()
    assert "poi_id" not in no_poi
    json.dumps(data)  # plain floats and lists only


def test_a_round_trip_through_json_gives_back_every_segment_exactly():
    loop = mixed_loop()
    back = Trajectory.from_dict(json.loads(json.dumps(loop.to_dict())))
    assert back.period == loop.period and back.dwell == {"a": (0.25, 1.5)}
    spline, line = back.segments
    assert isinstance(spline, SplineSegment) and isinstance(line, LineSegment)
    assert spline.poi_id == "a" and spline.knot_spacing == 0.4
    np.testing.assert_array_equal(spline.control_points, loop.segments[0].control_points)
    assert (line.start_time, line.duration) == (loop.segments[1].start_time, 3.0)
    np.testing.assert_array_equal(line.start, loop.segments[1].start)
    np.testing.assert_array_equal(line.velocity, loop.segments[1].velocity)
    t = np.linspace(-1.0, 2 * loop.period, 333)
    for name in ("position", "velocity", "acceleration", "jerk"):
        np.testing.assert_array_equal(getattr(back.sample(t), name),
                                      getattr(loop.sample(t), name))
    assert Trajectory.from_dict({k: v for k, v in loop.to_dict().items() if k != "dwell"}
                                ).dwell == {}


def test_position_is_the_sampled_position_on_cubic_pieces():
    loop = mixed_loop()
    t = np.linspace(0.0, loop.period, 257)
    np.testing.assert_allclose(loop.position(t), loop.sample(t).position, rtol=0, atol=1e-12)
    np.testing.assert_allclose(loop.position(0.37), loop.sample(0.37).position, atol=1e-12)


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d.update(version=None), r"^trajectory: unsupported format version None \(this "
                                       r"ftop reads version 1\)$"),
    (lambda d: d["segments"][1].update(velocity=[1.0, float("nan"), 0.0]),
     r"^trajectory.segments\[1\].velocity: expected 3 finite numbers$"),
    (lambda d: d["segments"][1].update(start=[1.0, 2.0, 3.0, 4.0]),
     r"^trajectory.segments\[1\].start: expected 3 finite numbers$"),
    (lambda d: d["segments"][0].update(control_points=[[0.0, 0.0, 0.0]] * 3),
     r"^trajectory.segments\[0\].control_points: expected \(M \+ 3, 3\), M >= 1$"),
    (lambda d: d["segments"][0].update(control_points=[[0.0, 0.0]] * 8),
     r"^trajectory.segments\[0\].control_points: expected \(M \+ 3, 3\), M >= 1$"),
    (lambda d: d["segments"][0].update(control_points=[0.0] * 8),
     r"^trajectory.segments\[0\].control_points: expected \(M \+ 3, 3\), M >= 1$"),
    (lambda d: d["segments"][0]["control_points"][2].__setitem__(1, float("inf")),
     r"^trajectory.segments\[0\].control_points: not finite$"),
    (lambda d: d["segments"][0].update(knot_spacing=0.0, duration=0.0),
     r"^trajectory.segments\[0\]: duration != M \* knot_spacing$"),
    (lambda d: d["segments"][0].update(duration=2.0 + 3e-9),
     r"^trajectory.segments\[0\]: duration != M \* knot_spacing$"),
    (lambda d: d["segments"][0].update(type="arc"),
     r"^trajectory.segments\[0\].type: unknown segment type 'arc'$"),
    (lambda d: d["segments"][1].pop("velocity"), r"^trajectory: malformed \('velocity'\)$"),
    (lambda d: d["segments"][1].pop("start_time"), r"^trajectory: malformed \('start_time'\)$"),
    (lambda d: d["segments"][1].pop("duration"), r"^trajectory: malformed \('duration'\)$"),
    (lambda d: d["dwell"].update(a=[1.0]), r"^trajectory: malformed \("),
])
def test_each_bad_field_is_named(mutate, message):
    data = json.loads(json.dumps(mixed_loop().to_dict()))
    mutate(data)
    with pytest.raises(TrajectoryFormatError, match=message):
        Trajectory.from_dict(data)


def test_not_a_mapping_and_the_smallest_spline():
    with pytest.raises(TrajectoryFormatError, match="^trajectory: expected a mapping$"):
        Trajectory.from_dict([1, 2])
    # M = 1 (4 control points) is the smallest spline; a duration within 1e-9 of M h is M h
    one = {"format": "ftop.trajectory", "version": 1, "period": 0.5, "segments": [
        {"type": "bspline", "start_time": 0.0, "duration": 0.5 + 4e-10, "knot_spacing": 0.5,
         "control_points": [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [3.0, 0, 0]]}]}
    (segment,) = Trajectory.from_dict(one).segments
    assert segment.control_points.shape == (4, 3) and segment.poi_id is None
    off = json.loads(json.dumps(one))
    off["segments"][0]["duration"] = 0.5 + 1.5e-9  # 1e-9 absolute below 1 s
    with pytest.raises(TrajectoryFormatError, match="duration != M"):
        Trajectory.from_dict(off)
    long = json.loads(json.dumps(one))
    long["period"] = long["segments"][0]["duration"] = 2000.0 + 1e-6  # relative to 2000 s
    long["segments"][0]["knot_spacing"] = 2000.0
    assert Trajectory.from_dict(long).period == 2000.0 + 1e-6


def test_segment_index_and_line_evaluation():
    loop = square_loop()  # 4 lines of 5 s
    index, local = loop.segment_index(np.array([0.0, 4.999, 5.0, 12.5, 19.999, 20.0, -2.5]))
    assert index.tolist() == [0, 0, 1, 2, 3, 0, 3]
    np.testing.assert_allclose(local, [0.0, 4.999, 0.0, 2.5, 4.999, 0.0, 2.5], atol=1e-12)
    line = loop.segments[1]  # from (10, 0, 5) north at 2 m/s
    t = np.array([0.0, 1.5, 5.0])
    assert line.evaluate(t, 0).tolist() == [[10.0, 0.0, 5.0], [10.0, 3.0, 5.0], [10.0, 10.0, 5.0]]
    assert line.evaluate(t, 1).tolist() == [[0.0, 2.0, 0.0]] * 3
    for derivative in (2, 3):
        assert line.evaluate(t, derivative).tolist() == [[0.0, 0.0, 0.0]] * 3
