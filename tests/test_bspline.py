"""Tests of ftop_core.planning.bspline against scipy.interpolate.BSpline."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.interpolate import BSpline

from ftop_core.planning import bspline


def _scipy_spline(c: np.ndarray, dt: float) -> BSpline:
    n = c.shape[0]
    knots = (np.arange(n + 4) - 3.0) * dt  # t_k = (k - 3) dt
    return BSpline(knots, c, 3, extrapolate=False)


@st.composite
def _spline_case(draw):
    n = draw(st.integers(min_value=4, max_value=12))
    dim = draw(st.integers(min_value=1, max_value=3))
    c = draw(
        arrays(
            float,
            (n, dim),
            elements=st.floats(-100.0, 100.0, allow_nan=False, allow_infinity=False),
        )
    )
    dt = draw(st.floats(0.01, 5.0))
    u = draw(
        arrays(float, (7,), elements=st.floats(0.0, 1.0, allow_nan=False, allow_infinity=False))
    )
    return c, dt, u * (n - 3) * dt


@settings(max_examples=150, deadline=None)
@given(_spline_case())
def test_evaluate_matches_scipy(case):
    c, dt, t = case
    ref = _scipy_spline(c, dt)
    for d in range(4):
        got = bspline.evaluate(c, dt, t, derivative=d)
        if d < 3:
            want = ref.derivative(d)(t) if d else ref(t)
        else:
            # jerk is piecewise constant: compare away from knots (scipy picks a side there)
            frac = t / dt - np.floor(t / dt)
            keep = (frac > 1e-6) & (frac < 1 - 1e-6)
            got, want = got[keep], ref.derivative(3)(t[keep])
        scale = np.max(np.abs(c)) / dt**d + 1.0
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * scale)


def test_evaluate_scalar_end_point_and_shapes():
    rng = np.random.default_rng(0)
    c = rng.normal(size=(7, 2))
    dt = 0.3
    t_end = 4 * dt
    ref = _scipy_spline(c, dt)
    np.testing.assert_allclose(bspline.evaluate(c, dt, t_end), ref(t_end - 1e-15), atol=1e-12)
    # the end point belongs to the last segment: jerk equals the last jerk control point
    jerk_cp = bspline.derivative_control_points(c, dt, 3)
    np.testing.assert_allclose(bspline.evaluate(c, dt, t_end, 3), jerk_cp[-1], atol=1e-9)
    assert bspline.evaluate(c, dt, 0.1).shape == (2,)
    assert bspline.evaluate(c, dt, np.zeros((3, 5))).shape == (3, 5, 2)
    assert bspline.evaluate(c[:, 0], dt, np.array([0.0, 0.5])).shape == (2,)
    with pytest.raises(ValueError):
        bspline.evaluate(c, dt, t_end + 1e-3)
    with pytest.raises(ValueError):
        bspline.evaluate(c, dt, -1e-3)
    with pytest.raises(ValueError):
        bspline.evaluate(c[:3], dt, 0.0)


@settings(max_examples=100, deadline=None)
@given(_spline_case())
def test_derivative_control_points_are_the_derivative_spline(case):
    """The order-a derivative cps define a degree-(3-a) spline on the inner knots (Eq. 27)."""
    c, dt, t = case
    n = c.shape[0]
    for order in (1, 2):
        cp = bspline.derivative_control_points(c, dt, order)
        assert cp.shape == (n - order, c.shape[1])
        k = 3 - order
        knots = (np.arange(n - order + k + 1) - k) * dt
        want = BSpline(knots, cp, k)(t)
        got = bspline.evaluate(c, dt, t, derivative=order)
        np.testing.assert_allclose(got, want, atol=1e-9 * (np.max(np.abs(c)) / dt**order + 1))
    jerk = bspline.derivative_control_points(c, dt, 3)
    seg = np.minimum(np.floor(t / dt).astype(int), n - 4)
    np.testing.assert_allclose(
        bspline.evaluate(c, dt, t, 3), jerk[seg], atol=1e-9 * (np.max(np.abs(c)) / dt**3 + 1)
    )
    np.testing.assert_allclose(
        bspline.derivative_control_points(c, dt, 1), np.diff(c, axis=0) / dt, rtol=1e-12
    )


@settings(max_examples=100, deadline=None)
@given(_spline_case())
def test_bezier_points_reproduce_curve(case):
    c, dt, t = case
    bez = bspline.bezier_points(c)
    n = c.shape[0]
    assert bez.shape == (n - 3, 4, c.shape[1])
    seg = np.minimum(np.floor(t / dt).astype(int), n - 4)
    u = t / dt - seg
    bern = np.stack([(1 - u) ** 3, 3 * u * (1 - u) ** 2, 3 * u**2 * (1 - u), u**3], axis=1)
    got = np.einsum("kw,kwd->kd", bern, bez[seg])
    want = _scipy_spline(c, dt)(t)
    np.testing.assert_allclose(got, want, atol=1e-9 * (np.max(np.abs(c)) + 1))
    # consecutive segments share their end points (C0 continuity)
    np.testing.assert_allclose(bez[1:, 0], bez[:-1, 3], atol=1e-9 * (np.max(np.abs(c)) + 1))


def test_bezier_hull_is_tighter_than_bspline_hull():
    """A straight pass: B-spline cps leave the segment, Bezier points stay on it."""
    x = np.array([-1.0, 0.0, 1.0, 3.0, 4.0, 5.0])
    c = np.stack([x, np.zeros_like(x)], axis=1)
    bez = bspline.bezier_points(c)
    curve = bspline.evaluate(c, 1.0, np.linspace(0, 3, 301))
    assert bez[:, :, 0].min() == pytest.approx(curve[:, 0].min())
    assert bez[:, :, 0].max() == pytest.approx(curve[:, 0].max())
    assert c[:, 0].min() < curve[:, 0].min()


@settings(max_examples=50, deadline=None)
@given(_spline_case())
def test_boundary_state(case):
    c, dt, _ = case
    ref = _scipy_spline(c, dt)
    t_end = (c.shape[0] - 3) * dt
    for end, tt in (("start", 0.0), ("end", t_end * (1 - 1e-13))):
        pos, vel, acc = bspline.boundary_state(c, dt, end)
        scale = np.max(np.abs(c)) + 1.0
        np.testing.assert_allclose(pos, ref(tt), atol=1e-8 * scale)
        np.testing.assert_allclose(vel, ref.derivative(1)(tt), atol=1e-8 * scale / dt)
        np.testing.assert_allclose(acc, ref.derivative(2)(tt), atol=1e-8 * scale / dt**2)
