"""Setpoint encoding: type masks, frames, yaw modes, and the bytes pymavlink decodes again."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from ftop_core.mavlink.autopilot import ARDUPILOT, PX4, autopilot_from_heartbeat
from ftop_core.mavlink.protocol import px4_custom_mode, px4_mode_name
from ftop_core.mavlink.setpoint import (
    TYPE_MASK_POSITION_ONLY,
    SetpointEnu,
    heading_for,
    position_target_fields,
    to_ned,
)

os.environ.setdefault("MAVLINK20", "1")


def test_position_velocity_acceleration_without_yaw_is_3072_and_with_yaw_2048():
    plain = SetpointEnu([1, 2, 3], [4, 5, 6], [7, 8, 9])
    assert to_ned(plain).type_mask == 3072
    assert to_ned(SetpointEnu([1, 2, 3], [4, 5, 6], [7, 8, 9], yaw=0.0)).type_mask == 2048
    ned = to_ned(plain)
    assert ned.position.tolist() == [2, 1, -3]
    assert ned.velocity.tolist() == [5, 4, -6]
    assert ned.acceleration.tolist() == [8, 7, -9]
    assert ned.frame == 1


def test_no_group_is_half_ignored():
    # ArduCopter ignores a whole group when any of its three bits is set
    for mask in (3072, 2048, TYPE_MASK_POSITION_ONLY):
        for group in (0b111, 0b111000, 0b111000000):
            assert mask & group in (0, group)
    assert TYPE_MASK_POSITION_ONLY & 0b111 == 0 and not TYPE_MASK_POSITION_ONLY & 512


def test_yaw_modes():
    east = np.array([1.0, 0.0, 0.0])
    assert heading_for(east, "velocity", previous=1.0) == 0.0
    assert heading_for(np.array([0.0, -2.0, 0.0]), "velocity", previous=None) == -math.pi / 2
    assert heading_for(np.array([0.1, 0.1, 0.0]), "velocity", previous=1.0) == 1.0  # slow
    assert heading_for(east, "fixed", previous=0.3, fixed=2.0) == 2.0
    assert heading_for(east, "ignore", previous=0.3) is None
    with pytest.raises(ValueError):
        heading_for(east, "sideways", previous=None)
    # north in ENU is yaw 0 in NED
    assert to_ned(SetpointEnu([0, 0, 0], [0, 0, 0], [0, 0, 0], math.pi / 2)).yaw == 0.0


def test_non_finite_setpoints_are_rejected():
    with pytest.raises(ValueError):
        SetpointEnu([0, math.nan, 0], [0, 0, 0], [0, 0, 0])
    with pytest.raises(ValueError):
        SetpointEnu([0, 0, 0], [0, 0, 0], [0, 0, 0], yaw=math.inf)


def test_fields_pack_into_bytes_that_decode_to_the_same_setpoint():
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    sender = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    ned = to_ned(SetpointEnu([10.5, -3.0, 20.0], [1.5, 0.5, 0.0], [0.2, -0.1, 0.0], 0.7))
    fields = position_target_fields(ned, time_boot_ms=123456, target_system=8,
                                    target_component=1)
    wire = sender.set_position_target_local_ned_encode(**fields).pack(sender)
    decoded = mavlink.MAVLink(None).parse_char(wire)
    assert decoded.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
    assert (decoded.target_system, decoded.target_component, decoded.type_mask) == (8, 1, 2048)
    assert [decoded.x, decoded.y, decoded.z] == pytest.approx([-3.0, 10.5, -20.0])
    assert [decoded.vx, decoded.vy, decoded.vz] == pytest.approx([0.5, 1.5, 0.0])
    assert [decoded.afx, decoded.afy] == pytest.approx([-0.1, 0.2])
    assert decoded.yaw == pytest.approx(math.pi / 2 - 0.7, rel=1e-6)


def test_autopilot_modes_and_commands():
    assert autopilot_from_heartbeat(3) is ARDUPILOT and autopilot_from_heartbeat(12) is PX4
    assert autopilot_from_heartbeat(8) is None
    assert ARDUPILOT.is_guided(4) and not ARDUPILOT.is_guided(5)
    assert ARDUPILOT.set_mode_command(4).params[:2] == (1.0, 4.0)
    offboard = px4_custom_mode(6)
    assert PX4.is_guided(offboard) and px4_mode_name(offboard) == "OFFBOARD"
    assert PX4.set_mode_command(PX4.land_mode).params[:3] == (1.0, 4.0, 6.0)
    assert px4_mode_name(PX4.hold_mode) == "AUTO.LOITER"
    assert PX4.same_mode(px4_custom_mode(4, 6), PX4.land_mode)
    assert not PX4.same_mode(px4_custom_mode(4, 3), PX4.land_mode)
    assert ARDUPILOT.takeoff(12.5).params[6] == 12.5
    with pytest.raises(ValueError):
        PX4.takeoff(10.0)


def test_a_setpoint_holds_float_copies_of_its_vectors_that_nobody_can_change():
    position = np.array([1.0, 2.0, 3.0])
    setpoint = SetpointEnu(position, [[4, 5, 6]], (7, 8, 9))  # any shape holding 3 numbers
    position[0] = 100.0  # the caller's array changes later: the setpoint does not
    assert setpoint.position.tolist() == [1.0, 2.0, 3.0]
    for vector in (setpoint.position, setpoint.velocity, setpoint.acceleration):
        assert vector.dtype == np.float64 and vector.shape == (3,)
        with pytest.raises(ValueError):
            vector[0] = 0.0
    assert setpoint.velocity.tolist() == [4.0, 5.0, 6.0]
    assert setpoint.acceleration.tolist() == [7.0, 8.0, 9.0]
    with pytest.raises(ValueError, match="velocity must be 3 finite numbers"):
        SetpointEnu(position, [1, 2], (7, 8, 9))
