"""ENU <-> NED: against the definition written out by hand, round trips, and yaw wrapping."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ftop_core.mavlink.frames import (
    enu_to_ned,
    ned_to_enu,
    wrap_angle,
    yaw_enu_to_ned,
    yaw_ned_to_enu,
    yaw_rate_enu_to_ned,
    yaw_rate_ned_to_enu,
)

finite = st.floats(-1e6, 1e6, allow_nan=False)


def test_axes_map_as_the_reference_says():
    # east 1, north 2, up 3 -> north 2, east 1, down -3
    assert enu_to_ned((1.0, 2.0, 3.0)).tolist() == [2.0, 1.0, -3.0]
    assert ned_to_enu((2.0, 1.0, -3.0)).tolist() == [1.0, 2.0, 3.0]


@given(st.lists(st.tuples(finite, finite, finite), min_size=1, max_size=20))
def test_vectors_round_trip_exactly(rows):
    array = np.array(rows)
    assert np.array_equal(ned_to_enu(enu_to_ned(array)), array)
    assert enu_to_ned(array).shape == array.shape


def test_headings_of_the_compass_points():
    east, north = 0.0, math.pi / 2
    assert math.isclose(yaw_enu_to_ned(north), 0.0, abs_tol=1e-15)  # nose north
    assert math.isclose(yaw_enu_to_ned(east), math.pi / 2)  # nose east: 90 deg clockwise
    assert math.isclose(yaw_enu_to_ned(math.pi), -math.pi / 2)  # nose west
    assert math.isclose(yaw_ned_to_enu(math.pi), -math.pi / 2)  # nose south


@given(st.floats(-50.0, 50.0))
def test_yaw_round_trips_within_one_turn(yaw):
    back = yaw_ned_to_enu(yaw_enu_to_ned(yaw))
    assert -math.pi < back <= math.pi
    assert math.isclose(math.cos(back), math.cos(yaw), abs_tol=1e-9)
    assert math.isclose(math.sin(back), math.sin(yaw), abs_tol=1e-9)


@given(st.floats(-1e3, 1e3))
def test_wrap_angle_range(angle):
    wrapped = wrap_angle(angle)
    assert -math.pi < wrapped <= math.pi
    assert math.isclose(math.sin(wrapped), math.sin(angle), abs_tol=1e-9)


def test_yaw_rate_flips_sign():
    assert yaw_rate_enu_to_ned(0.3) == -0.3
    assert yaw_rate_ned_to_enu(yaw_rate_enu_to_ned(0.3)) == 0.3


def test_heading_follows_the_velocity_in_both_frames():
    velocity_enu = np.array([3.0, -4.0, 0.0])  # south-east
    yaw_enu = math.atan2(velocity_enu[1], velocity_enu[0])
    velocity_ned = enu_to_ned(velocity_enu)
    assert math.isclose(yaw_enu_to_ned(yaw_enu), math.atan2(velocity_ned[1], velocity_ned[0]))


def _axes(quaternion):
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(quaternion).as_matrix()  # columns: body x, y, z in the world


def test_attitude_quaternion_points_the_body_axes_where_the_angles_say():
    from ftop_core.mavlink.frames import attitude_ned_to_enu_quaternion

    level_north = _axes(attitude_ned_to_enu_quaternion(0.0, 0.0, 0.0))
    assert np.allclose(level_north[:, 0], [0, 1, 0])  # nose north
    assert np.allclose(level_north[:, 1], [-1, 0, 0])  # left wing west
    assert np.allclose(level_north[:, 2], [0, 0, 1])  # up
    nose_up = _axes(attitude_ned_to_enu_quaternion(0.0, 0.2, math.pi / 2))  # facing east
    assert np.allclose(nose_up[:, 0], [math.cos(0.2), 0, math.sin(0.2)])
    right_wing_down = _axes(attitude_ned_to_enu_quaternion(0.3, 0.0, 0.0))
    assert right_wing_down[2, 1] == pytest.approx(math.sin(0.3))  # the left wing rises


@given(st.floats(-1.5, 1.5), st.floats(-1.4, 1.4), st.floats(-3.1, 3.1))
def test_attitude_quaternion_is_the_rotation_it_was_built_from(roll, pitch, yaw):
    from ftop_core.mavlink.frames import attitude_ned_to_enu_quaternion, rotation_ned_frd

    swap = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1]])
    expected = swap @ rotation_ned_frd(roll, pitch, yaw) @ np.diag([1, -1, -1])
    assert np.allclose(_axes(attitude_ned_to_enu_quaternion(roll, pitch, yaw)), expected,
                       atol=1e-9)
    assert np.allclose(expected @ expected.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(expected) == pytest.approx(1.0)


def test_body_rates_flip_pitch_and_yaw():
    from ftop_core.mavlink.frames import body_rates_frd_to_flu

    assert body_rates_frd_to_flu((0.1, 0.2, 0.3)).tolist() == [0.1, -0.2, -0.3]


# --- boundaries pinned for mutation testing (benchmarks/mutation.py) ---------------------------


@pytest.mark.parametrize("enu, ned", [
    ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),  # east -> NED y
    ((-1.0, 0.0, 0.0), (0.0, -1.0, 0.0)),  # west
    ((0.0, 1.0, 0.0), (1.0, 0.0, 0.0)),  # north -> NED x
    ((0.0, -1.0, 0.0), (-1.0, 0.0, 0.0)),  # south
    ((0.0, 0.0, 1.0), (0.0, 0.0, -1.0)),  # up -> NED -z
    ((0.0, 0.0, -1.0), (0.0, 0.0, 1.0)),  # down
])
def test_every_axis_and_sign_maps_alone(enu, ned):
    assert enu_to_ned(enu).tolist() == list(ned)
    assert ned_to_enu(ned).tolist() == list(enu)
    rows = np.array([enu, enu]) * np.array([[2.0], [-3.0]])  # (n, 3) arrays row by row
    assert enu_to_ned(rows).tolist() == (np.array([ned, ned]) * [[2.0], [-3.0]]).tolist()


@pytest.mark.parametrize("yaw_enu, yaw_ned", [
    (0.0, math.pi / 2),  # nose east
    (math.pi / 2, 0.0),  # nose north
    (-math.pi / 2, math.pi),  # nose south: +pi, not -pi
    (math.pi, -math.pi / 2),  # nose west
    (math.pi / 4, math.pi / 4),  # north-east is the same angle in both
    (-math.pi / 4, 3 * math.pi / 4),  # south-east
])
def test_headings_of_every_quadrant_both_ways(yaw_enu, yaw_ned):
    assert math.isclose(yaw_enu_to_ned(yaw_enu), yaw_ned, abs_tol=1e-12)
    assert math.isclose(yaw_ned_to_enu(yaw_ned), math.remainder(yaw_enu, 2 * math.pi),
                        abs_tol=1e-12)


def test_wrap_angle_at_the_seam_is_plus_pi():
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(3 * math.pi) == math.pi  # remainder() gives -pi here (ties to even)
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi + 1e-9) == pytest.approx(-math.pi + 1e-9, abs=1e-15)
    assert wrap_angle(2 * math.pi + 0.5) == pytest.approx(0.5)


def test_yaw_rates_of_either_sign():
    for rate in (0.7, -0.7, 0.0):
        assert yaw_rate_enu_to_ned(rate) == -rate
        assert yaw_rate_ned_to_enu(rate) == -rate


def test_quaternion_of_every_rotation_against_scipy():
    """Against scipy's quaternion with w >= 0.

    Random rotations (all four branches of the conversion), half turns about each axis and the
    identity.
    """
    from scipy.spatial.transform import Rotation

    from ftop_core.mavlink.frames import quaternion_from_rotation

    matrices = list(Rotation.random(400, random_state=7).as_matrix())
    matrices += [np.diag(d) for d in ([1, -1, -1], [-1, 1, -1], [-1, -1, 1], [1, 1, 1])]
    # half turns about the diagonals (two components zero), turns by 120 degrees about
    # (1, 1, 1) (trace 0), and just short of half turns about every axis
    for axis in ([1, 1, 0], [1, 0, 1], [0, 1, 1], [1, -1, 0], [0, 1, -1], [1, 1, 1]):
        matrices.append(Rotation.from_rotvec(np.pi * np.array(axis) / np.linalg.norm(axis))
                        .as_matrix())
    matrices += [np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
                 np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])]
    for axis in np.eye(3):
        for angle in (np.pi - 1e-6, -(np.pi - 1e-6), 2 * np.pi / 3):
            matrices.append(Rotation.from_rotvec(angle * axis).as_matrix())
    branches = set()
    for matrix in matrices:
        q = np.array(quaternion_from_rotation(matrix))
        expected = Rotation.from_matrix(matrix).as_quat()
        if expected[3] < 0 or (expected[3] == 0 and np.dot(q, expected) < 0):
            expected = -expected
        assert q[3] >= 0.0
        assert np.allclose(q, expected, atol=1e-12), (matrix, q, expected)
        assert math.isclose(np.linalg.norm(q), 1.0, rel_tol=1e-12)
        trace = np.trace(matrix)
        branches.add("trace" if trace > 0 else int(np.argmax(np.diag(matrix))))
    assert branches == {"trace", 0, 1, 2}


def test_quaternion_is_normalised_and_w_is_made_non_negative():
    from ftop_core.mavlink.frames import quaternion_from_rotation

    # just past a half turn about z and about x: w < 0 before the sign fix (two branches)
    for matrix in (np.array([[-1.0, 0.1, 0.0], [-0.1, -1.0, 0.0], [0.0, 0.0, 1.0]]),
                   np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.1], [0.0, -0.1, -1.0]])):
        # 2 % off a rotation (rows of length 1.025): still a unit quaternion
        x, y, z, w = quaternion_from_rotation(matrix * 1.02)
        assert math.isclose(x * x + y * y + z * z + w * w, 1.0, rel_tol=1e-12)
        assert w > 0.0


def test_body_rates_of_either_sign_on_every_axis():
    from ftop_core.mavlink.frames import body_rates_frd_to_flu

    for k, sign in ((0, 1.0), (1, -1.0), (2, -1.0)):
        rates = np.zeros(3)
        rates[k] = 0.5
        assert body_rates_frd_to_flu(rates).tolist() == (sign * rates).tolist()
        assert body_rates_frd_to_flu(-rates).tolist() == (-sign * rates).tolist()
