"""The simulated vehicle, PX4 flavour, faster than real time through MAVLink bytes.

The behaviours were measured on the PX4 v1.16 SITL (SIH) binary; see also test_sitl_px4_real.py.
"""

from __future__ import annotations

import struct

import numpy as np
import pytest
from vehicle_harness import Harness

from ftop_core.mavlink import frames
from ftop_core.simulation.sitl_vehicle import VehicleConfig

OFFBOARD, POSCTL, AUTO = 6, 3, 4
ACCEPTED, TEMPORARILY_REJECTED = 0, 1
POSITION_ONLY = 3576
PVA = 3072


def main_mode(h: Harness) -> int:
    return (h.heartbeat().custom_mode >> 16) & 0xFF


def harness() -> Harness:
    h = Harness(VehicleConfig(flavour="px4"))
    h.run(3.1)  # pre-arm checks pass after ~3 s
    return h


def hover_setpoint(h: Harness, altitude: float = 5.0):
    x, y, _ = frames.enu_to_ned(h.position)
    return lambda t: h.setpoint(POSITION_ONLY, position=(x, y, -altitude))


@pytest.fixture
def offboard_flying() -> Harness:
    h = harness()
    stream = hover_setpoint(h)
    h.run(0.5, every=stream)
    assert h.set_mode(OFFBOARD) == ACCEPTED
    assert h.arm() == ACCEPTED
    assert h.run(15.0, every=stream, until=lambda: abs(h.position[2] - 5.0) < 0.05)
    return h


def test_heartbeat_and_default_streams():
    h = harness()
    beat = h.heartbeat()
    assert (beat.autopilot, beat.type) == (12, 2)
    assert (beat.custom_mode >> 16 & 0xFF, beat.custom_mode >> 24 & 0xFF) == (AUTO, 3)  # Hold
    kinds = {m.get_type() for _, m in h.log}
    assert {"ATTITUDE", "LOCAL_POSITION_NED", "POSITION_TARGET_LOCAL_NED"} - kinds == \
        {"POSITION_TARGET_LOCAL_NED"}  # PX4 streams by itself; no target before arming


def test_offboard_disarmed_without_setpoints_is_entered_but_arming_is_refused():
    h = harness()
    assert h.set_mode(OFFBOARD) == ACCEPTED
    assert main_mode(h) == OFFBOARD
    assert h.arm() == TEMPORARILY_REJECTED


def test_offboard_in_the_air_needs_the_setpoint_stream():
    h = harness()
    assert h.arm() == ACCEPTED
    assert h.command(22) == ACCEPTED  # AUTO_TAKEOFF to MIS_TAKEOFF_ALT (2.5 m)
    assert h.run(12.0, until=lambda: main_mode(h) == AUTO and h.heartbeat().custom_mode >> 24
                 == 3 and abs(h.position[2] - 2.5) < 0.2)
    assert h.set_mode(OFFBOARD) == ACCEPTED
    assert main_mode(h) == AUTO  # ACKed, not entered
    h.run(0.3, every=hover_setpoint(h, 2.5))  # 0.3 s of 10 Hz is enough in v1.16
    assert h.set_mode(OFFBOARD) == ACCEPTED
    assert main_mode(h) == OFFBOARD


def test_offboard_follows_setpoints_and_failsafes_on_loss(offboard_flying):
    h = offboard_flying
    assert h.heartbeat().system_status == 4
    target = frames.enu_to_ned(h.position) + [10.0, 0.0, 0.0]
    h.run(8.0, every=lambda t: h.setpoint(POSITION_ONLY, position=tuple(target)))
    assert np.allclose(frames.enu_to_ned(h.position), target, atol=0.1)
    last = h.time
    h.run(1.4)
    assert main_mode(h) == OFFBOARD  # 0.5 s signal timeout + COM_OF_LOSS_T 1 s not yet over
    h.run(0.2)
    assert main_mode(h) == POSCTL and h.heartbeat().system_status == 5
    assert h.time - last == pytest.approx(1.6, abs=0.05)
    h.run(2.0)
    assert h.velocity[2] < -0.5  # no RC sticks: Position mode descends (measured)
    h.run(1.0, every=hover_setpoint(h))
    assert main_mode(h) == OFFBOARD  # the signal is back: the intended mode again


def test_setpoint_groups_force_and_frames(offboard_flying):
    h = offboard_flying
    here = frames.enu_to_ned(h.position)
    # position with one axis ignored: no usable group, it holds
    h.run(3.0, every=lambda t: h.setpoint(POSITION_ONLY | 1, position=(here[0] + 10,
                                                                      here[1] + 5, -5.0)))
    assert np.linalg.norm(frames.enu_to_ned(h.position) - here) < 0.1
    assert main_mode(h) == OFFBOARD  # still counts as signal
    # FORCE is flown by v1.16 (not rejected)
    h.run(6.0, every=lambda t: h.setpoint(POSITION_ONLY | 512, position=(here[0],
                                                                        here[1] + 6, -5.0)))
    assert frames.enu_to_ned(h.position)[1] == pytest.approx(here[1] + 6, abs=0.2)
    # LOCAL_OFFSET_NED is dropped: no signal, failsafe
    h.run(2.0, every=lambda t: h.setpoint(POSITION_ONLY, position=(3.0, 0.0, 0.0), frame=7))
    assert main_mode(h) == POSCTL


def test_speed_is_limited_to_mpc_xy_vel_max(offboard_flying):
    h = offboard_flying
    h.param_set("MPC_XY_VEL_MAX", 4.0)
    here = frames.enu_to_ned(h.position)
    t0 = h.time
    speeds = []
    h.run(8.0, every=lambda t: (h.setpoint(PVA, (here[0] + 8 * (t - t0), here[1], -5.0),
                                           (8.0, 0.0, 0.0)),
                                speeds.append(np.linalg.norm(h.velocity[:2]))))
    assert 3.7 < max(speeds) < 4.3


def test_parameters_names_and_bytewise_integers():
    h = harness()
    assert h.param_read("MPC_XY_VEL_MAX").param_value == 12.0
    assert h.param_read("MPC_TILTMAX_AIR").param_value == 45.0
    assert h.param_read("COM_OF_LOSS_T").param_value == 1.0
    read = h.param_read("MPC_ACC_HOR_MAX")
    assert read.param_index == 1  # PX4 answers with the real index
    action = h.param_read("COM_OBL_RC_ACT")
    assert action.param_type == 6
    assert struct.unpack("<i", struct.pack("<f", action.param_value))[0] == 0
    assert h.param_read("WP_SPD") is None
