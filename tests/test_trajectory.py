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
