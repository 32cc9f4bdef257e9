import math

import numpy as np
import pytest

from ftop_core.planning.trajectory import LineSegment, Trajectory
from ftop_core.simulation.quadrotor import (
    BASELINE_GAINS,
    FTOP_GAINS,
    PAPER_QUADROTOR,
    QuadrotorBatch,
    QuadrotorParams,
    mixer_matrix,
)

HOVER = np.array([[0.0, 0.0, 20.0]])
ZERO = np.zeros((1, 3))


def circle(radius, speed, t):
    """Position, velocity, acceleration, jerk of a horizontal circle at 20 m, (n, 3) each."""
    w = speed / radius
    c, s = np.cos(w * t), np.sin(w * t)
    z = np.zeros_like(t)
    pos = np.stack((radius * c, radius * s, z + 20.0), axis=1)
    vel = np.stack((-radius * w * s, radius * w * c, z), axis=1)
    acc = np.stack((-radius * w**2 * c, -radius * w**2 * s, z), axis=1)
    jerk = np.stack((radius * w**3 * s, -radius * w**3 * c, z), axis=1)
    return pos, vel, acc, jerk


def fly_circle(radius, speed, seconds, params=PAPER_QUADROTOR, dt=0.002):
    t = np.arange(int(round(seconds / dt)) + 1) * dt
    pos, vel, acc, jerk = circle(radius, speed, t)
    quad = QuadrotorBatch.at_reference(pos[:1], vel[:1], acc[:1], FTOP_GAINS, params)
    errors = np.empty(t.size - 1)
    for k in range(t.size - 1):
        errors[k] = np.linalg.norm(quad.position[0] - pos[k])
        quad.step(dt, pos[k:k + 1], vel[k:k + 1], acc[k:k + 1], jerk[k:k + 1])
    return errors, quad


def test_mixer_is_invertible_and_hover_splits_weight_evenly():
    mix = mixer_matrix()
    assert np.allclose(mix @ np.linalg.inv(mix), np.eye(4))
    quad = QuadrotorBatch.at_reference(HOVER, ZERO, ZERO, BASELINE_GAINS)
    quad.step(0.002, HOVER, ZERO, ZERO, ZERO)
    weight = PAPER_QUADROTOR.mass * PAPER_QUADROTOR.gravity
    assert np.allclose(quad.last_motor_forces, weight / 4)
    # 4 x 6.56 N is the 2.2 m g of the reference
    assert 4 * PAPER_QUADROTOR.motor_max == pytest.approx(2.2 * weight, rel=1e-3)


def test_allocation_keeps_every_motor_within_its_limits():
    rng = np.random.default_rng(3)
    quad = QuadrotorBatch.at_reference(np.zeros((500, 3)), np.zeros((500, 3)),
                                       np.zeros((500, 3)), BASELINE_GAINS)
    thrust = rng.uniform(0, 40, 500)
    moment = rng.normal(0, 3, (500, 3))
    for allocation in ("priority", "clip"):
        quad.allocation = allocation
        forces, changed = quad.allocate(thrust, moment)
        assert np.all(forces >= PAPER_QUADROTOR.motor_min - 1e-12)
        assert np.all(forces <= PAPER_QUADROTOR.motor_max + 1e-12)
        assert changed.any()
    # a feasible command is produced exactly
    quad.allocation = "priority"
    forces, changed = quad.allocate(np.full(500, 12.0), np.tile([0.1, -0.05, 0.01], (500, 1)))
    assert not changed.any()
    wrench = forces @ mixer_matrix().T
    assert np.allclose(wrench[:, 0], 12.0) and np.allclose(wrench[:, 1:], [0.1, -0.05, 0.01])


def test_hover_is_stable_and_recovers_from_an_offset():
    quad = QuadrotorBatch.at_reference(HOVER, ZERO, ZERO, BASELINE_GAINS)
    quad.position = quad.position + np.array([[1.0, -0.5, 0.3]])
    for _ in range(6000):  # 12 s; slowest closed-loop pole of K_p 1.1, K_d 3: 0.43 /s
        quad.step(0.002, HOVER, ZERO, ZERO, ZERO)
    assert np.linalg.norm(quad.position - HOVER) < 0.02
    assert np.linalg.norm(quad.velocity) < 0.02
    assert np.allclose(quad.rotation[0], np.eye(3), atol=1e-3)
    assert quad.saturated[0] < 100  # the initial push may touch a limit briefly, not more


def test_slow_circle_is_tracked_closely():
    errors, quad = fly_circle(radius=30.0, speed=5.0, seconds=8.0)
    assert errors.max() < 0.05
    assert quad.saturated[0] == 0


def test_an_impossible_circle_saturates_the_motors_and_the_error_grows():
    # 20 m/s on a 10 m circle needs 40 m/s^2 horizontally; the vehicle gives at most ~19.
    errors, quad = fly_circle(radius=10.0, speed=20.0, seconds=3.0)
    assert quad.saturated[0] > 0.3 * errors.size
    assert errors[-1] > 5.0 and errors[-1] > 10 * errors[: errors.size // 10].max()
    # the same manoeuvre with unlimited motors and tilt is tracked: the limits do the harm
    free = QuadrotorParams(motor_min=-1e6, motor_max=1e6, thrust_max_factor=1e6,
                           max_tilt=math.radians(89.9))
    free_errors, _ = fly_circle(radius=10.0, speed=20.0, seconds=3.0, params=free)
    assert free_errors.max() < 0.5


def _corner_flight(dt, seconds=2.5):
    """A baseline-style 90 deg corner at 16 m/s (velocity jump), flown for ``seconds``."""
    speed = 16.0
    trajectory = Trajectory(period=4.0, segments=(
        LineSegment(0.0, 1.0, np.array([0.0, 0.0, 20.0]), np.array([speed, 0.0, 0.0])),
        LineSegment(1.0, 3.0, np.array([speed, 0.0, 20.0]), np.array([0.0, speed, 0.0])),
    ))
    steps = int(round(seconds / dt))
    s0 = trajectory.sample(0.0)
    quad = QuadrotorBatch.at_reference(s0.position, s0.velocity, s0.acceleration, BASELINE_GAINS)
    every = int(round(0.01 / dt))
    s = trajectory.sample(np.arange(steps) * dt)
    out, worst = [], 0.0
    for k in range(steps):
        ref = s.position[k:k + 1]
        worst = max(worst, float(np.hypot(*(quad.position[0, :2] - ref[0, :2]))))
        if k % every == 0:
            out.append(quad.position[0].copy())
        quad.step(dt, ref, s.velocity[k:k + 1], s.acceleration[k:k + 1], s.jerk[k:k + 1])
    return np.array(out), worst, quad


def test_the_2ms_step_agrees_with_a_10x_smaller_step():
    coarse, coarse_error, quad = _corner_flight(0.002)
    fine, fine_error, _ = _corner_flight(0.0002)
    assert quad.saturated[0] > 0  # the corner does hit the motor limits
    assert coarse_error > 5.0  # a real tracking error ...
    assert np.max(np.linalg.norm(coarse - fine, axis=1)) < 0.1  # ... reproduced to < 10 cm
    assert abs(coarse_error - fine_error) < 0.02


def test_batch_flights_are_independent():
    t = np.arange(2) * 0.002
    pos, vel, acc, jerk = circle(30.0, 5.0, t)
    both = QuadrotorBatch.at_reference(np.vstack([pos[:1], HOVER]), np.vstack([vel[:1], ZERO]),
                                       np.vstack([acc[:1], ZERO]), [FTOP_GAINS, BASELINE_GAINS])
    one = QuadrotorBatch.at_reference(pos[:1], vel[:1], acc[:1], FTOP_GAINS)
    for _ in range(200):
        both.step(0.002, np.vstack([pos[:1], HOVER]), np.vstack([vel[:1], ZERO]),
                  np.vstack([acc[:1], ZERO]), np.vstack([jerk[:1], ZERO]))
        one.step(0.002, pos[:1], vel[:1], acc[:1], jerk[:1])
    assert np.allclose(both.position[0], one.position[0], rtol=0, atol=1e-12)
    both.select(np.array([False, True]))
    assert both.size == 1 and np.allclose(both.position, HOVER, atol=1e-9)
