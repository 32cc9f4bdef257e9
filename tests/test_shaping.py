"""Input shaping (ftop_core.simulation.shaping).

Limits hold at every step, targets within the limits pass through, the integration is exact,
and the braking law inverts itself.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ftop_core.simulation.shaping import (
    HorizontalLimits,
    InputShaper,
    ShapedState,
    VerticalLimits,
    damped_correction,
    sqrt_correction,
)

H = HorizontalLimits(speed=10.0, acceleration=2.5, jerk=5.0)
V = VerticalLimits(speed_up=2.5, speed_down=1.5, acceleration=1.0, jerk=5.0)
DT = 0.005


@given(error=st.floats(-500, 500), gain=st.floats(0.1, 20), accel=st.floats(0.1, 20))
def test_sqrt_correction_is_continuous_monotone_and_never_overshoots(error, gain, accel):
    rate = sqrt_correction(error, gain, accel, DT)
    assert abs(rate) * DT <= abs(error) + 1e-12  # one step never passes the target
    assert rate == 0.0 or math.copysign(1.0, rate) == math.copysign(1.0, error)
    bigger = sqrt_correction(error * 1.01, gain, accel, DT)
    assert abs(bigger) >= abs(rate) - 1e-12  # monotone in |error|
    # continuous at the switch from linear to square-root law (dt = 0: no step clamp)
    switch = accel / gain**2
    below = sqrt_correction(switch * (1 - 1e-9), gain, accel, 0.0)
    above = sqrt_correction(switch * (1 + 1e-9), gain, accel, 0.0)
    assert above == pytest.approx(below, rel=1e-6)


@given(error=st.floats(0.01, 100), closing=st.floats(-20, 20), gain=st.floats(0.5, 10),
       accel=st.floats(0.5, 10))
def test_damped_correction_adds_the_laws_own_rate(error, closing, gain, accel):
    """Against a finite difference of the square-root law along the closing rate."""
    h = 1e-6
    slope = (sqrt_correction(error + h, gain, accel, 0.0)
             - sqrt_correction(error - h, gain, accel, 0.0)) / (2 * h)
    expected = max(0.0, sqrt_correction(error, gain, accel, 0.0) + slope * closing / gain)
    assert damped_correction(error, closing, gain, accel, 0.0) == pytest.approx(
        expected, rel=1e-4, abs=1e-6)
    assert damped_correction(-error, closing, gain, accel, 0.0) == pytest.approx(
        -expected, rel=1e-4, abs=1e-6)


def test_a_far_target_is_reached_without_overshoot():
    """Critical damping of the corrections (the plain square-root law overshoots ~16 %)."""
    shaper = InputShaper(ShapedState.at(np.zeros(3)), H, V)
    states = _fly(shaper, 30.0, lambda t: (np.array([0.0, 0.0, 5.0]), np.zeros(3), np.zeros(3)))
    assert max(s.position[2] for s in states) < 5.0 + 0.05
    assert states[-1].position[2] == pytest.approx(5.0, abs=1e-3)


def _fly(shaper: InputShaper, seconds: float, target, *, limit_total: bool = True):
    """Step toward target(t) -> (p, v, a); returns the states visited."""
    states = []
    for k in range(int(round(seconds / DT))):
        p, v, a = target(k * DT)
        states.append(shaper.step(DT, p, v, a, limit_total=limit_total))
    return states


def test_far_target_is_approached_within_every_limit_and_reached():
    shaper = InputShaper(ShapedState.at(np.zeros(3)), H, V)
    goal = np.array([60.0, -30.0, 8.0])
    states = _fly(shaper, 40.0, lambda t: (goal, np.zeros(3), np.zeros(3)))
    velocity = np.array([s.velocity for s in states])
    accel = np.array([s.acceleration for s in states])
    jerk = np.array([s.jerk for s in states])
    assert np.linalg.norm(velocity[:, :2], axis=1).max() <= H.speed + 1e-9
    assert np.linalg.norm(accel[:, :2], axis=1).max() <= H.acceleration + 1e-9
    assert np.linalg.norm(jerk[:, :2], axis=1).max() <= H.jerk + 1e-6
    assert velocity[:, 2].max() <= V.speed_up + 1e-9 and velocity[:, 2].min() >= -V.speed_down
    assert np.abs(accel[:, 2]).max() <= V.acceleration + 1e-9
    assert np.abs(jerk[:, 2]).max() <= V.jerk + 1e-6
    assert np.linalg.norm(velocity[:, :2], axis=1).max() > 0.95 * H.speed  # it did cruise
    assert np.allclose(states[-1].position, goal, atol=1e-3)
    assert np.linalg.norm(states[-1].velocity) < 1e-3


def test_a_target_within_the_limits_passes_through_unchanged():
    """A 2 m/s circle (a = 0.8 m/s^2, jerk 0.32 m/s^3) started on its own state."""
    radius, omega = 5.0, 0.4

    def circle(t):
        c, s = math.cos(omega * t), math.sin(omega * t)
        return (np.array([radius * c, radius * s, 3.0]),
                np.array([-radius * omega * s, radius * omega * c, 0.0]),
                np.array([-radius * omega**2 * c, -radius * omega**2 * s, 0.0]))

    p0, v0, a0 = circle(0.0)
    start = ShapedState(p0, v0, a0, np.zeros(3))
    for limit_total in (True, False):
        shaper = InputShaper(start, H, V)
        states = _fly(shaper, 20.0, lambda t: circle(t + DT), limit_total=limit_total)
        errors = [np.linalg.norm(s.position - circle((k + 1) * DT)[0])
                  for k, s in enumerate(states)]
        # bounded by the one-step lag of a discrete shaper (speed x dt = 1 cm), not growing
        assert max(errors) < 1.5 * radius * omega * DT
        assert max(errors[-400:]) <= max(errors[:800]) + 1e-6


def test_without_limit_total_the_feed_forward_is_flown_above_the_speed_limit():
    """ArduCopter GUIDED: WP_SPD bounds corrections only (measured on the SITL binary)."""
    slow = HorizontalLimits(speed=2.0, acceleration=1.0, jerk=5.0)

    def line(t):  # 4 m/s east from rest with a 3 m/s^2 start
        if t < 4.0 / 3.0:
            return np.array([1.5 * t * t, 0, 0]), np.array([3.0 * t, 0, 0]), np.array([3.0, 0, 0])
        return (np.array([8.0 / 3.0 + 4.0 * (t - 4.0 / 3.0), 0, 0]), np.array([4.0, 0, 0]),
                np.zeros(3))

    free = _fly(InputShaper(ShapedState.at(np.zeros(3)), slow, V), 8.0, line,
                limit_total=False)
    capped = _fly(InputShaper(ShapedState.at(np.zeros(3)), slow, V), 8.0, line)
    assert free[-1].velocity[0] == pytest.approx(4.0, abs=0.05)
    assert abs(free[-1].position[0] - line(8.0)[0][0]) < 0.2
    assert max(s.velocity[0] for s in capped) <= 2.0 + 1e-9
    assert max(np.abs(s.jerk[0]) for s in free) <= slow.jerk + 1e-6  # jerk limited anyway


def test_flyable_acceleration_caps_the_whole_acceleration():
    lean = HorizontalLimits(speed=10.0, acceleration=5.0, jerk=5.0, flyable_acceleration=1.5)

    def push(t):  # a 4 m/s^2 feed-forward
        return np.array([2.0 * t * t, 0, 0]), np.array([4.0 * t, 0, 0]), np.array([4.0, 0, 0])

    states = _fly(InputShaper(ShapedState.at(np.zeros(3)), lean, V), 3.0, push,
                  limit_total=False)
    assert max(np.linalg.norm(s.acceleration[:2]) for s in states) <= 1.5 + 1e-9


def test_integration_is_exact_for_the_constant_jerk_of_a_step():
    """Against a brute-force integration of the same piecewise-constant jerk."""
    shaper = InputShaper(ShapedState.at(np.zeros(3), np.array([1.0, -0.5, 0.2])), H, V)
    p, v, a = shaper.state.position.copy(), shaper.state.velocity.copy(), np.zeros(3)
    for _ in range(60):
        state = shaper.step(DT, np.array([40.0, 10.0, -3.0]), np.zeros(3), np.zeros(3))
        fine = 200
        h = DT / fine
        for _ in range(fine):
            p = p + h * v + 0.5 * h * h * a + h**3 / 6 * state.jerk
            v = v + h * a + 0.5 * h * h * state.jerk
            a = a + h * state.jerk
        assert np.allclose(state.position, p, atol=1e-9)
        assert np.allclose(state.velocity, v, atol=1e-9)
        assert np.allclose(state.acceleration, a, atol=1e-9)


def test_limits_must_be_positive_and_finite():
    with pytest.raises(ValueError, match="speed"):
        HorizontalLimits(speed=0.0, acceleration=1.0, jerk=1.0)
    with pytest.raises(ValueError, match="jerk"):
        VerticalLimits(speed_up=1.0, speed_down=1.0, acceleration=1.0, jerk=math.nan)
    with pytest.raises(ValueError, match="acceleration"):
        HorizontalLimits(speed=1.0, acceleration=math.inf, jerk=1.0)
