"""The acceleration feed-forward correction and the in-flight drag estimator.

The correction is checked against an independent model of PX4 v1.16's multicopter position
controller (P on position, PID on velocity with the D term on the low-passed measured
acceleration, the acceleration feed-forward added) flying a point mass with linear drag: with
the trajectory's plain acceleration the model lags as SIH does; with the correction it tracks.
The estimator is checked on synthetic attitude and velocity streams of a vehicle with a known
drag coefficient, stamped and sampled as the autopilots send them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ftop_core.mavlink.feedforward import (
    GRAVITY,
    DragEstimator,
    Feedforward,
    TelemetryDrag,
    compensated_acceleration,
    thrust_acceleration,
)
from ftop_core.mavlink.flight import FlightConfig

# PX4 v1.16 defaults (read from the SIH build: MPC_XY_P, MPC_XY_VEL_P/I/D_ACC, MPC_VELD_LP)
KP, KV, KI, KD, VELD_LP = 0.95, 1.8, 0.4, 0.2, 5.0


def circle(t, radius=8.0, speed=5.0):
    w = speed / radius
    p = radius * np.array([np.cos(w * t), np.sin(w * t)])
    v = speed * np.array([-np.sin(w * t), np.cos(w * t)])
    a = -(w**2) * p
    return p, v, a


def fly_model(feedforward, *, drag=1.0, duration=40.0, dt=0.004, tilt_lag=0.0, lead=0.0):
    """RMS horizontal error (m) of the model over the last 20 s of a 5 m/s circle.

    ``feedforward(a, v, a_ahead, v_ahead)`` or ``feedforward(a, v)``; ``tilt_lag``: the
    airframe's acceleration follows the commanded one as a first-order lag of this time
    constant (s); ``lead``: how far ahead (s) the ``*_ahead`` states are taken.
    """
    p, v, _ = circle(0.0)
    p, v = p.copy(), v.copy()
    integral = np.zeros(2)
    filtered = np.zeros(2)
    previous = v.copy()
    alpha = dt / (dt + 1.0 / (2 * math.pi * VELD_LP))
    errors = []
    thrust = np.zeros(2)
    for k in range(int(duration / dt)):
        t = k * dt
        p_ref, v_ref, a_ref = circle(t)
        if lead:
            _, v_ahead, a_ahead = circle(t + lead)
            a_ff = feedforward(a_ref, v_ref, a_ahead, v_ahead)
        else:
            a_ff = feedforward(a_ref, v_ref)
        v_sp = v_ref + KP * (p_ref - p)
        measured = (v - previous) / dt
        previous = v.copy()
        filtered += alpha * (measured - filtered)
        a_sp = a_ff + KV * (v_sp - v) + integral - KD * filtered
        integral += KI * (v_sp - v) * dt
        thrust = a_sp if tilt_lag == 0 else thrust + dt / tilt_lag * (a_sp - thrust)
        a = thrust - drag * v  # the airframe: the thrust's acceleration less linear drag
        v = v + a * dt
        p = p + v * dt
        if t > duration - 20.0:
            errors.append(np.linalg.norm(p - p_ref))
    return float(np.sqrt(np.mean(np.square(errors))))


def test_the_correction_makes_the_px4_model_track():
    plain = fly_model(lambda a, v: a)
    corrected = fly_model(lambda a, v: compensated_acceleration(
        np.append(a, 0.0), np.append(v, 0.0), derivative_gain=KD, drag=1.0)[:2])
    d_only = fly_model(lambda a, v: (1 + KD) * a)
    # the plain feed-forward lags by metres (SIH: 1.6 m RMS at 5 m/s); the D-term fix alone
    # is not enough with SIH's drag; both together track within centimetres
    assert plain > 1.0, plain
    assert d_only > 0.5 * plain
    assert corrected < 0.05, corrected
    # and without drag the D-term correction alone is what is needed
    assert fly_model(lambda a, v: (1 + KD) * a, drag=0.0) < 0.05
    assert fly_model(lambda a, v: a, drag=0.0) > 0.1


def test_the_look_ahead_makes_up_for_the_tilt_lag():
    # the tilt (and the thrust's direction) follows the commanded acceleration 0.15 s late
    # (PX4's attitude P gain 6.5/s): the look-ahead of that time constant takes it out
    def compensated(a, v, a_ahead=None, v_ahead=None):
        return Feedforward("compensated", KD, 1.0, 0.15).apply(
            np.append(a, 0.0), np.append(v, 0.0),
            None if a_ahead is None else np.append(a_ahead, 0.0),
            None if v_ahead is None else np.append(v_ahead, 0.0))[:2]

    without = fly_model(compensated, tilt_lag=0.15)
    with_lead = fly_model(compensated, tilt_lag=0.15, lead=0.15)
    assert with_lead < 0.5 * without, (with_lead, without)


def test_compensated_acceleration_is_horizontal_only():
    result = compensated_acceleration(np.array([1.0, -2.0, 3.0]), np.array([4.0, 5.0, 6.0]),
                                      derivative_gain=0.2, drag=0.5)
    assert result == pytest.approx([1.2 + 2.0, -2.4 + 2.5, 3.0])
    plain = Feedforward()
    assert plain.apply(np.array([1.0, 2.0, 3.0]), np.ones(3)) == pytest.approx([1, 2, 3])
    assert Feedforward("compensated", 0.2, 1.0).describe() == (
        "compensated: a + 0.20 a + 1.00 v")
    # with a look-ahead: a(t + lead) + K_d a(t) + c v(t + lead)
    leading = Feedforward("compensated", 0.2, 0.5, 0.15)
    assert leading.apply(np.array([1.0, 2.0, 3.0]), np.array([1.0, 1.0, 1.0]),
                         np.array([2.0, 0.0, 9.0]), np.array([4.0, -2.0, 7.0])) == (
        pytest.approx([2.0 + 0.2 + 2.0, 0.0 + 0.4 - 1.0, 3.0]))
    assert leading.describe() == "compensated: a(t + 0.15 s) + 0.20 a + 0.50 v(t + 0.15 s)"
    # without the state ahead it is the same as without a lead
    assert leading.apply(np.array([1.0, 2.0, 3.0]), np.ones(3)) == pytest.approx(
        compensated_acceleration(np.array([1.0, 2.0, 3.0]), np.ones(3), derivative_gain=0.2,
                                 drag=0.5))


def attitude_for(thrust_ne, yaw=0.0):
    """Roll and pitch (rad) whose thrust, balancing gravity, accelerates by thrust_ne (NED)."""
    # rotate the wanted acceleration into the heading frame, then a_n' = -g tan(pitch),
    # a_e' = g tan(roll) / cos(pitch)
    c, s = math.cos(yaw), math.sin(yaw)
    forward = c * thrust_ne[0] + s * thrust_ne[1]
    right = -s * thrust_ne[0] + c * thrust_ne[1]
    pitch = math.atan(-forward / GRAVITY)
    roll = math.atan(right * math.cos(pitch) / GRAVITY)
    return roll, pitch, yaw


@given(north=st.floats(-8, 8), east=st.floats(-8, 8), yaw=st.floats(-math.pi, math.pi))
def test_thrust_acceleration_inverts_the_attitude(north, east, yaw):
    roll, pitch, yaw = attitude_for((north, east), yaw)
    assert thrust_acceleration(roll, pitch, yaw) == pytest.approx([north, east], abs=1e-9)


def test_thrust_acceleration_of_known_attitudes():
    assert thrust_acceleration(0.0, 0.0, 1.0) == pytest.approx([0.0, 0.0], abs=1e-12)
    # nose down 10 degrees, heading north: g tan(10 deg) forward (north)
    assert thrust_acceleration(0.0, -math.radians(10), 0.0) == pytest.approx(
        [GRAVITY * math.tan(math.radians(10)), 0.0])
    # climbing at 2 m/s^2 (down -2) needs more thrust: the horizontal part scales too
    assert thrust_acceleration(0.0, -math.radians(10), 0.0, -2.0)[0] == pytest.approx(
        (GRAVITY + 2.0) * math.tan(math.radians(10)))
    assert thrust_acceleration(math.radians(85), 0.0, 0.0) is None


@settings(max_examples=40, deadline=None)
@given(drag=st.floats(0.0, 1.8), noise=st.floats(0.0, 1.0), seed=st.integers(0, 1000))
def test_estimator_finds_the_drag(drag, noise, seed):
    rng = np.random.default_rng(seed)
    estimator = DragEstimator()
    dt = 1.0 / 30.0
    for k in range(30 * 60):
        _, v, a = circle(k * dt, radius=10.0, speed=4.0)
        thrust = a + drag * v
        estimator.update(dt, v, thrust, a + noise * rng.standard_normal(2))
    assert estimator.coefficient == pytest.approx(drag, abs=0.03 + 0.03 * noise)


def test_estimator_is_zero_without_evidence_bounded_and_drops_glitches():
    young = DragEstimator()
    for _ in range(80):  # 2.7 s at 2 m/s: just over 10 m^2/s, the evidence; shrunk by 5
        young.update(1 / 30, np.array([2.0, 0.0]), np.array([2.0, 0.0]), np.zeros(2))
    assert young.coefficient == pytest.approx(young.weight / (young.weight + 5.0), rel=1e-9)
    assert 0.6 < young.coefficient < 0.7
    estimator = DragEstimator()
    for _ in range(30):  # one second at 1 m/s: 1 m^2/s of evidence, below 10
        estimator.update(1 / 30, np.array([1.0, 0.0]), np.array([0.9, 0.0]), np.zeros(2))
    assert estimator.coefficient == 0.0
    for _ in range(3000):  # a huge residual: bounded to c_max
        estimator.update(1 / 30, np.array([3.0, 0.0]), np.array([14.0, 0.0]), np.zeros(2))
    assert estimator.coefficient == estimator.c_max
    backwards = DragEstimator()
    for _ in range(3000):  # thrust less than the measured acceleration: no negative drag
        backwards.update(1 / 30, np.array([3.0, 0.0]), np.zeros(2), np.array([1.0, 0.0]))
    assert backwards.coefficient == 0.0
    glitchy = DragEstimator()
    for k in range(3000):
        v = np.array([4.0 * math.cos(k / 100), 4.0 * math.sin(k / 100)])
        glitchy.update(1 / 30, v, 0.5 * v, np.zeros(2))
        if k % 50 == 0:  # a landing bump: 40 m/s^2 measured
            glitchy.update(1 / 30, v, 0.5 * v, np.array([40.0, 0.0]))
        glitchy.update(math.nan, v, v, v)
    # exact but for the shrinkage: 5 m^2/s against the faded sum of |v|^2 dt
    weight = glitchy.weight
    assert glitchy.coefficient == pytest.approx(0.5 * weight / (weight + 5.0), abs=1e-9)
    assert glitchy.coefficient == pytest.approx(0.5, rel=0.02)
    assert glitchy.dropped == 60 + 3000


def test_estimator_follows_a_change():
    estimator = DragEstimator(time_constant=20.0)
    for drag in (0.3, 1.2):
        for k in range(30 * 120):
            _, v, a = circle(k / 30, radius=10.0, speed=4.0)
            estimator.update(1 / 30, v, a + drag * v, a)
        assert estimator.coefficient == pytest.approx(drag, abs=0.03)


def test_telemetry_drag_from_stamped_streams():
    # a vehicle with drag 0.9 on a circle: ATTITUDE at 100 Hz and LOCAL_POSITION_NED at
    # 30 Hz, on their own stamps (ms), interleaved as they arrive, with velocity noise
    drag, rng = 0.9, np.random.default_rng(4)
    telemetry = TelemetryDrag()
    events = []
    for k in range(100 * 60):
        t = 5.0 + k / 100
        _, v, a = circle(t, radius=12.0, speed=5.0)
        yaw = math.atan2(v[1], v[0])
        events.append((round(t * 1000) / 1000, "attitude", attitude_for(a + drag * v, yaw)))
    for k in range(30 * 60):
        t = 5.0 + k / 30 + 0.003
        _, v, _ = circle(t, radius=12.0, speed=5.0)
        noisy = np.append(v + 0.02 * rng.standard_normal(2), 0.0)
        events.append((round(t * 1000) / 1000, "position", noisy))
    events.sort(key=lambda e: e[0])
    for stamp, kind, values in events:
        if kind == "attitude":
            telemetry.add_attitude(stamp, values)
        else:
            telemetry.add_velocity(stamp, values)
    assert telemetry.estimator.samples > 1500
    assert telemetry.estimator.coefficient == pytest.approx(drag, abs=0.1)


def test_flight_config_knows_the_modes():
    assert FlightConfig().acceleration_feedforward == "auto"
    for mode in ("plain", "compensated"):
        assert FlightConfig(acceleration_feedforward=mode).acceleration_feedforward == mode
    with pytest.raises(ValueError, match="acceleration_feedforward"):
        FlightConfig(acceleration_feedforward="lead")
