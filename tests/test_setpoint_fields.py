"""SET_POSITION_TARGET_LOCAL_NED fields of every kind of setpoint, field by field.

Hold targets (position only, with and without a heading), full targets, the heading sent when
none is commanded, the 32-bit boot time wrap. (Apart from test_mavlink_setpoint.py, which the
setpoint module's other changes touch; these pin the encoding's values.)
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ftop_core.mavlink.setpoint import (
    TYPE_MASK_POSITION_ONLY,
    SetpointEnu,
    heading_for,
    position_target_fields,
    to_ned,
)

# MAVLink POSITION_TARGET_TYPEMASK bits
VX, VY, VZ, AX, AY, AZ, YAW, YAW_RATE = 8, 16, 32, 64, 128, 256, 1024, 2048


def test_a_hold_ignores_velocity_acceleration_and_heading_unless_one_is_given():
    hold = to_ned(SetpointEnu([1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0],
                              position_only=True))
    assert hold.type_mask == VX | VY | VZ | AX | AY | AZ | YAW | YAW_RATE == 3576
    assert TYPE_MASK_POSITION_ONLY == 3576
    assert hold.position.tolist() == [2.0, 1.0, -3.0]
    assert hold.velocity.tolist() == [0.0, 0.0, 0.0] and hold.acceleration.tolist() == [0.0] * 3
    assert hold.yaw == 0.0
    heading = to_ned(SetpointEnu([1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0],
                                 yaw=math.pi / 2, position_only=True))
    assert heading.type_mask == VX | VY | VZ | AX | AY | AZ | YAW_RATE == 2552
    assert heading.yaw == pytest.approx(0.0, abs=1e-15)  # nose north
    assert heading.velocity.tolist() == [0.0] * 3 and heading.acceleration.tolist() == [0.0] * 3


def test_without_a_heading_the_yaw_field_is_zero_and_ignored():
    ned = to_ned(SetpointEnu([0.0, 0.0, 5.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]))
    assert ned.yaw == 0.0 and ned.type_mask == YAW | YAW_RATE
    east = to_ned(SetpointEnu([0.0, 0.0, 5.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0], yaw=0.0))
    assert east.yaw == pytest.approx(math.pi / 2) and east.type_mask == YAW_RATE


def test_every_field_of_the_message():
    ned = to_ned(SetpointEnu([1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0], yaw=math.pi))
    fields = position_target_fields(ned, time_boot_ms=1234.9, target_system=3,
                                    target_component=4)
    assert fields == {
        "time_boot_ms": 1234, "target_system": 3, "target_component": 4,
        "coordinate_frame": 1, "type_mask": YAW_RATE,
        "x": 2.0, "y": 1.0, "z": -3.0, "vx": 5.0, "vy": 4.0, "vz": -6.0,
        "afx": 8.0, "afy": 7.0, "afz": -9.0, "yaw": pytest.approx(-math.pi / 2),
        "yaw_rate": 0.0,
    }
    assert all(type(fields[k]) is int for k in ("time_boot_ms", "target_system",
                                                "target_component", "coordinate_frame",
                                                "type_mask"))


@pytest.mark.parametrize("boot_ms, sent", [
    (0, 0), (2**32 - 1, 2**32 - 1), (2**32, 0), (2**32 + 5, 5), (3 * 2**32 + 7, 7),
])
def test_the_boot_time_wraps_at_32_bits(boot_ms, sent):
    ned = to_ned(SetpointEnu([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]))
    fields = position_target_fields(ned, time_boot_ms=boot_ms, target_system=1,
                                    target_component=1)
    assert fields["time_boot_ms"] == sent


def test_heading_at_the_speed_threshold():
    assert heading_for(np.array([0.5, 0.0, 9.0]), "velocity", previous=1.0) == 0.0
    assert heading_for(np.array([0.0, -0.5, 0.0]), "velocity", previous=1.0) == -math.pi / 2
    assert heading_for(np.array([0.4999, 0.0, 0.0]), "velocity", previous=1.0) == 1.0
    assert heading_for(np.array([0.3, 0.4, 0.0]), "velocity", previous=None) == (
        pytest.approx(math.atan2(0.4, 0.3)))  # 0.5 m/s exactly, diagonally
    assert heading_for(np.array([0.2, 0.2, 0.0]), "velocity", previous=None,
                       min_speed=0.25) == pytest.approx(math.pi / 4)
    assert heading_for(np.array([3.0, 0.0, 0.0]), "fixed", previous=1.0, fixed=2.0) == 2.0
    assert heading_for(np.array([3.0, 0.0, 0.0]), "fixed", previous=1.0) == 1.0
    assert heading_for(np.array([3.0, 0.0, 0.0]), "ignore", previous=1.0, fixed=2.0) is None
    with pytest.raises(ValueError, match="^yaw_mode must be one of velocity, fixed, ignore, "
                                         "got 'north'$"):
        heading_for(np.array([3.0, 0.0, 0.0]), "north", previous=None)


@pytest.mark.parametrize("name", ["position", "velocity", "acceleration"])
def test_a_setpoint_refuses_what_is_not_three_finite_numbers(name):
    good = {"position": [0.0, 0.0, 0.0], "velocity": [0.0, 0.0, 0.0],
            "acceleration": [0.0, 0.0, 0.0]}
    for bad in ([0.0, 0.0], [0.0, float("nan"), 0.0], [0.0, 0.0, float("inf")]):
        with pytest.raises(ValueError, match=f"^setpoint {name} must be 3 finite numbers"):
            SetpointEnu(**dict(good, **{name: bad}))
    with pytest.raises(ValueError, match="^setpoint yaw must be finite, got nan$"):
        SetpointEnu(**good, yaw=float("nan"))
    assert SetpointEnu(**dict(good, **{name: [[1], [2], [3]]})).position.shape == (3,)
