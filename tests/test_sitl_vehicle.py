"""The simulated vehicle, ArduCopter flavour, faster than real time through MAVLink bytes.

The harness is tests/vehicle_harness.py. Each behaviour here was measured on the ArduCopter 4.8-dev
SITL binary; tests/test_sitl_differential.py compares the two directly.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2
from scipy.spatial.transform import Rotation
from vehicle_harness import Harness

from ftop_core.mavlink import frames
from ftop_core.simulation.autopilot import StartupTiming
from ftop_core.simulation.parameters import ARDUCOPTER_PARAMETERS
from ftop_core.simulation.sitl_vehicle import VehicleConfig

GUIDED, STABILIZE, LAND = 4, 0, 9
PVA = 3072  # position + velocity + acceleration, yaw and yaw rate ignored
POSITION_ONLY = 3576
ACCEPTED, FAILED, DENIED, UNSUPPORTED = 0, 4, 2, 3
FAST = StartupTiming(boot_time=1.5, ready_after=2.0, sensors_after=1.5)


def harness(**overrides) -> Harness:
    overrides.setdefault("timing", FAST)
    return Harness(VehicleConfig(**overrides))


@pytest.fixture(scope="module")
def airborne_template() -> Harness:
    h = harness()
    h.set_interval(32, 10)
    h.set_interval(85, 10)
    h.airborne(5.0)
    return h


@pytest.fixture
def flying(airborne_template: Harness) -> Harness:
    """GUIDED, armed, hovering at 5 m (a fresh copy for each test)."""
    return airborne_template.clone()


def ned(h: Harness) -> np.ndarray:
    return frames.enu_to_ned(h.position)


def test_heartbeat_fields_and_rate():
    h = harness()
    h.run(5.0)
    beats = h.timed("HEARTBEAT")
    assert 5 <= len(beats) <= 6  # 1 Hz from the start, without any request
    beat = beats[-1][1]
    assert (beat.type, beat.autopilot, beat.custom_mode, beat.system_status) == (2, 3, 0, 3)
    assert beat.base_mode == 81  # custom | stabilize | manual input, as the SITL reports
    assert {m.get_type() for _, m in h.log} == {"HEARTBEAT"}  # nothing else unasked


def test_a_mode_set_during_boot_is_reverted_to_stabilize():
    h = harness()
    h.run(0.5)
    assert h.set_mode(GUIDED) == ACCEPTED
    assert h.heartbeat().custom_mode == GUIDED
    h.run(1.5)
    assert h.heartbeat().custom_mode == STABILIZE


def test_before_the_position_estimate_guided_is_taken_but_arming_in_it_fails():
    h = harness(timing=StartupTiming(boot_time=1.5, ready_after=30.0, sensors_after=2.0))
    h.run(2.0)
    assert h.set_mode(GUIDED) == ACCEPTED
    assert h.heartbeat().custom_mode == GUIDED
    assert h.arm() == FAILED
    h.run(0.1)
    assert "PreArm: Need Position Estimate" in h.texts()
    assert "Arm: Need Position Estimate" in h.texts()
    assert h.set_interval(32, 10) == ACCEPTED
    h.run(2.0)
    assert h.messages("LOCAL_POSITION_NED") == []  # no estimate: not sent


def test_stabilize_arms_without_estimate_takeoff_fails_and_it_disarms_after_the_delay():
    h = harness(timing=StartupTiming(boot_time=1.5, ready_after=30.0, sensors_after=5.0))
    h.run(2.0)
    assert h.arm() == FAILED  # sensor checks not passed yet
    h.run(0.1)
    assert "Arm: Gyros inconsistent" in h.texts()
    h.run(3.0)
    assert h.arm() == ACCEPTED
    armed_at = h.time
    assert h.heartbeat().base_mode & 128
    assert h.takeoff(10.0) == FAILED
    h.run(15.0, until=lambda: not h.heartbeat().base_mode & 128)
    assert h.time - armed_at == pytest.approx(10.0, abs=0.05)  # DISARM_DELAY
    h.run(0.1)
    assert "Disarming motors" in h.texts()


def test_takeoff_results_and_climb():
    h = harness()
    h.run(2.1)
    assert h.set_mode(GUIDED) == ACCEPTED
    assert h.takeoff(5.0) == FAILED  # disarmed
    assert h.arm() == ACCEPTED
    assert h.takeoff(5.0) == ACCEPTED
    start = h.time
    h.set_interval(245, 5)
    h.run(3.0)
    assert h.position[2] == 0.0  # spooling up (3.4 s measured)
    assert h.run(15.0, until=lambda: h.position[2] > 4.95)
    assert 6.0 < h.time - start < 12.0
    h.run(2.0)
    states = [m.landed_state for m in h.messages("EXTENDED_SYS_STATE")]
    assert states[0] == 3 and states[-1] == 2  # TAKEOFF, then IN_AIR
    assert h.takeoff(8.0) == FAILED  # already flying
    assert h.heartbeat().system_status == 4


def test_commands_are_all_acked():
    h = harness()
    h.run(2.1)
    assert h.command(12345) == UNSUPPORTED
    assert h.set_mode(77) == FAILED
    assert h.command(176, 0, GUIDED) == DENIED  # no custom-mode flag
    assert h.set_interval(99999, 5) == DENIED
    assert h.command(176, 1, GUIDED, use_int=True) == ACCEPTED  # COMMAND_INT too
    assert h.command(512, 148) == ACCEPTED  # REQUEST_MESSAGE AUTOPILOT_VERSION
    assert h.last("AUTOPILOT_VERSION").flight_sw_version == 0x04080000


def test_setpoints_are_ignored_outside_guided(flying):
    h = flying
    assert h.set_mode(17) == ACCEPTED  # BRAKE
    before = h.position
    h.run(3.0, every=lambda t: h.setpoint(PVA, position=(10.0, 0.0, -5.0)))
    assert np.linalg.norm(h.position - before) < 0.05
    assert h.messages("POSITION_TARGET_LOCAL_NED") == []  # no echo outside GUIDED


def test_position_velocity_acceleration_is_tracked_with_feed_forward_and_echoed(flying):
    """A 3 m/s, 10 m circle within the default limits (as the reference measurement)."""
    h = flying
    centre = ned(h) + np.array([0.0, -10.0, 0.0])
    omega = 0.3

    def circle(t: float) -> tuple:
        c, s = math.cos(omega * t), math.sin(omega * t)
        return ((centre[0] + 10 * s, centre[1] + 10 * c, centre[2]),
                (10 * omega * c, -10 * omega * s, 0.0),
                (-10 * omega**2 * s, -10 * omega**2 * c, 0.0))

    t0 = h.time
    errors = []

    def stream(t: float) -> None:
        h.setpoint(PVA, *circle(t - t0))
        if t - t0 > 5.0:
            errors.append(np.linalg.norm((ned(h) - np.array(circle(t - t0)[0]))[:2]))

    h.run(15.0, every=stream)
    assert np.sqrt(np.mean(np.square(errors))) < 0.3  # the real one: 0.27 m RMS
    echo = h.last("POSITION_TARGET_LOCAL_NED")
    assert echo.type_mask == PVA and echo.coordinate_frame == 1
    expected = circle(h.time - t0)
    assert np.allclose([echo.x, echo.y, echo.z], expected[0], atol=0.15)  # propagated target
    assert np.allclose([echo.vx, echo.vy, echo.vz], expected[1], atol=0.15)
    attitude = h.vehicle._attitude(h.time)
    travel = frames.ned_to_enu(expected[1])
    assert abs(frames.wrap_angle(frames.yaw_ned_to_enu(attitude.yaw)
                                 - math.atan2(travel[1], travel[0]))) < 0.2  # nose along


def test_one_ignore_bit_ignores_the_whole_group(flying):
    h = flying
    start = ned(h)
    # position with x ignored, velocity 1 m/s north: flown as a velocity command
    h.run(4.0, every=lambda t: h.setpoint(PVA | 1, position=(start[0], start[1] + 20, -5.0),
                                          velocity=(1.0, 0.0, 0.0)))
    moved = ned(h) - start
    assert moved[0] > 2.5 and abs(moved[1]) < 0.1
    echo = h.last("POSITION_TARGET_LOCAL_NED")
    assert echo.type_mask == 3079 and echo.vx == pytest.approx(1.0)
    # position only with one bit ignored: nothing usable -> hold (VelAccel with zeros)
    h.setpoint(POSITION_ONLY | 2, position=(start[0] + 30, start[1], -5.0))
    here = ned(h)
    h.run(4.0)
    assert np.linalg.norm((ned(h) - here)[:2]) < 1.0  # braked from 1 m/s and stayed
    assert np.linalg.norm(h.velocity) < 0.05
    echo = h.last("POSITION_TARGET_LOCAL_NED")
    assert (echo.type_mask, echo.vx, echo.vy) == (3079, 0.0, 0.0)


@pytest.mark.parametrize("frame, type_mask", [(1, PVA | 512), (0, PVA), (6, PVA), (11, PVA)])
def test_force_bit_or_unsupported_frame_holds(flying, frame, type_mask):
    h = flying
    here = ned(h)
    h.run(3.0, every=lambda t: h.setpoint(type_mask, position=(here[0] + 8, here[1], -5.0),
                                          frame=frame))
    assert np.linalg.norm(ned(h) - here) < 0.05
    assert h.last("POSITION_TARGET_LOCAL_NED").type_mask == 3079


def test_offset_and_body_frames(flying):
    h = flying
    here = ned(h)
    h.setpoint(PVA, position=(3.0, 0.0, 0.0), frame=7)  # LOCAL_OFFSET_NED
    echo_target = here + [3.0, 0.0, 0.0]
    h.run(0.2)
    echo = h.last("POSITION_TARGET_LOCAL_NED")
    assert np.allclose([echo.x, echo.y, echo.z], echo_target, atol=0.02)
    h.run(8.0)
    assert np.allclose(ned(h), echo_target, atol=0.1)
    heading = frames.yaw_enu_to_ned(h.vehicle.heading)
    here = ned(h)
    h.setpoint(PVA, position=(2.0, 0.0, 0.0), frame=8)  # BODY_NED: 2 m forward
    h.run(0.2)
    echo = h.last("POSITION_TARGET_LOCAL_NED")
    forward = here + 2.0 * np.array([math.cos(heading), math.sin(heading), 0.0])
    assert np.allclose([echo.x, echo.y, echo.z], forward, atol=0.05)


def test_position_only_flies_to_the_point_under_the_speed_limit(flying):
    h = flying
    assert h.param_set("WP_SPD", 3.0).param_value == 3.0
    here = ned(h)
    speeds = []
    h.setpoint(POSITION_ONLY, position=(here[0] + 15, here[1], -5.0))  # latches the limits
    h.run(12.0, every=lambda t: speeds.append(np.linalg.norm(h.velocity[:2])))
    assert h.last("POSITION_TARGET_LOCAL_NED").type_mask == POSITION_ONLY
    assert 2.8 < max(speeds) < 3.3
    assert np.allclose(ned(h), here + [15, 0, 0], atol=0.2)


def test_guid_timeout_zeroes_the_velocity_target_and_the_vehicle_stops(flying):
    h = flying
    here = ned(h)
    t0 = h.time
    h.run(5.0, every=lambda t: h.setpoint(PVA, position=(here[0] + 3 * (t - t0), here[1], -5.0),
                                          velocity=(3.0, 0.0, 0.0)))
    stopped_sending = h.time
    last_x = here[0] + 3 * (h.time - 0.1 - t0)
    h.run(2.8)
    echo = h.last("POSITION_TARGET_LOCAL_NED")
    assert echo.vx == pytest.approx(3.0)  # still propagated with its velocity
    h.run(0.4)
    echo = h.last("POSITION_TARGET_LOCAL_NED")
    assert echo.vx == 0.0  # GUID_TIMEOUT (3 s) passed
    assert echo.x == pytest.approx(last_x + 9.0, abs=0.1)  # 3 s more at 3 m/s
    h.run(10.0)
    assert np.linalg.norm(h.velocity) < 0.1
    assert abs(ned(h)[0] - echo.x) < 0.3
    assert h.time - stopped_sending > 3.0


def test_speed_and_acceleration_limits_bound_corrections_not_the_feed_forward(flying):
    """As the 4.8-dev binary: the feed-forward is flown above WP_SPD.

    WP_SPD = 2, WP_ACC = 1 (latched by a sub-mode start) and a 4 m/s, 3 m/s^2 line is still
    flown at 4 m/s; what comes back after the stop is slow.
    """
    h = flying
    h.param_set("WP_SPD", 2.0)
    h.param_set("WP_ACC", 1.0)
    assert h.set_mode(17) == ACCEPTED and h.set_mode(GUIDED) == ACCEPTED  # re-latch
    here = ned(h)
    t0 = h.time

    def line(t: float) -> tuple:
        s = t - t0
        if s < 4 / 3:
            return (here[0] + 1.5 * s * s, here[1], -5.0), (3.0 * s, 0, 0), (3.0, 0, 0)
        return (here[0] + 8 / 3 + 4 * (s - 4 / 3), here[1], -5.0), (4.0, 0, 0), (0, 0, 0)

    speeds = []
    h.run(8.0, every=lambda t: (h.setpoint(PVA, *line(t)),
                                speeds.append(np.linalg.norm(h.velocity[:2]))))
    assert 3.8 < np.mean(speeds[-20:]) < 4.2
    h.run(14.0, every=lambda t: speeds.append(np.linalg.norm(h.velocity[:2])))
    returning = speeds[-60:]  # overshot past the GUID_TIMEOUT point, back at <= WP_SPD
    assert max(returning) < 2.0 + 0.3


def test_lean_angle_limit_acts_at_once_and_the_plan_is_not_flown_as_planned(flying):
    h = flying
    h.param_set("WP_ACC", 5.0)
    h.param_set("ATC_ANGLE_MAX", 10.0)
    here = ned(h)
    t0 = h.time
    tilts, speeds = [], []

    def push(t: float) -> None:
        s = t - t0
        h.setpoint(PVA, (here[0] + 2 * s * s, here[1], -5.0), (4 * s, 0, 0), (4.0, 0, 0))
        b3 = h.vehicle.quad.rotation[0][:, 2]
        tilts.append(math.degrees(math.acos(b3[2])))
        speeds.append(h.velocity[1])

    h.run(2.0, every=push)
    assert max(tilts) <= 10.3
    assert speeds[-1] < 0.6 * 8.0  # the plan asked for 8 m/s by now
    h.param_set("ATC_ANGLE_MAX", 30.0)


def test_drag_caps_the_speed_near_the_sitl_airframe(flying):
    """The ArduCopter SITL airframe topped out at ~10.3 m/s at 30 deg on a 12 m/s plan."""
    h = flying
    here = ned(h)
    t0 = h.time
    h.run(14.0, every=lambda t: h.setpoint(
        PVA, (here[0], here[1] + (2 * (t - t0) ** 2 if t - t0 < 3 else 18 + 12 * (t - t0 - 3)),
              -5.0), (0, 4 * (t - t0) if t - t0 < 3 else 12.0, 0)))
    assert 9.8 < np.linalg.norm(h.velocity[:2]) < 11.0


def test_land_descends_and_disarms_after_touching_down(flying):
    h = flying
    assert h.set_mode(LAND) == ACCEPTED
    h.run(3.0)
    assert h.velocity[2] == pytest.approx(-0.5, abs=0.02)  # LAND_SPD_MS below 10 m
    assert h.run(20.0, until=lambda: h.vehicle.on_ground)
    touchdown = h.time
    h.run(5.0, until=lambda: not h.heartbeat().base_mode & 128)
    assert h.time - touchdown == pytest.approx(2.0, abs=0.1)
    assert h.heartbeat().custom_mode == LAND


def test_parameters_read_list_set():
    h = harness()
    value = h.param_read("WP_SPD")
    assert (value.param_value, value.param_type, value.param_index) == (10.0, 9, 65535)
    assert value.param_count == len(ARDUCOPTER_PARAMETERS)
    defaults = {"WP_ACC": 2.5, "ATC_ANGLE_MAX": 30.0, "PSC_JERK_NE": 5.0, "GUID_TIMEOUT": 3.0}
    for name, default in defaults.items():
        assert h.param_read(name).param_value == default
    assert h.param_read("WPNAV_SPEED") is None  # released-version names: silence, as 4.8
    assert h.param_read("DISARM_DELAY").param_type == 2  # INT8
    listed = h.send(mavlink2.MAVLink_param_request_list_message(1, 1))
    assert [m.param_id for m in listed] == [s.name for s in ARDUCOPTER_PARAMETERS]
    assert [m.param_index for m in listed] == list(range(len(ARDUCOPTER_PARAMETERS)))
    assert h.param_set("WP_SPD", 7.5).param_value == 7.5
    assert h.param_read("WP_SPD").param_value == 7.5
    refused = h.param_set("WP_SPD", -3.0)
    assert refused.param_value == 7.5  # the old value answers a refusal
    h.run(0.1)
    assert any("WP_SPD" in t for t in h.texts())
    assert h.param_set("NO_SUCH_P", 1.0) is None


def test_message_intervals_are_honoured_and_telemetry_is_consistent():
    h = harness(initial_position=(30.0, -40.0))
    h.run(2.1)
    for message_id, rate in ((32, 20), (30, 10), (33, 5), (1, 2), (245, 1)):
        assert h.set_interval(message_id, rate) == ACCEPTED
    start = h.time
    h.run(10.0)
    counts = {kind: len(h.messages(kind, start)) for kind in
              ("LOCAL_POSITION_NED", "ATTITUDE", "GLOBAL_POSITION_INT", "SYS_STATUS",
               "EXTENDED_SYS_STATE")}
    expected = {"LOCAL_POSITION_NED": 200, "ATTITUDE": 100, "GLOBAL_POSITION_INT": 50,
                "SYS_STATUS": 20, "EXTENDED_SYS_STATE": 10}
    for kind, count in expected.items():  # one more: the first is sent when asked for
        assert counts[kind] in (count, count + 1), (kind, counts[kind])
    local = h.last("LOCAL_POSITION_NED")
    assert (local.x, local.y, local.z) == pytest.approx((-40.0, 30.0, 0.0))
    glob = h.last("GLOBAL_POSITION_INT")
    # independent check: haversine distance and bearing from home
    lat0, lon0 = map(math.radians, (-35.363261, 149.165230))
    lat, lon = math.radians(glob.lat * 1e-7), math.radians(glob.lon * 1e-7)
    a = (math.sin((lat - lat0) / 2) ** 2
         + math.cos(lat0) * math.cos(lat) * math.sin((lon - lon0) / 2) ** 2)
    distance = 2 * 6378137.0 * math.asin(math.sqrt(a))
    assert distance == pytest.approx(50.0, abs=0.05)
    bearing = math.atan2(math.sin(lon - lon0) * math.cos(lat),
                         math.cos(lat0) * math.sin(lat)
                         - math.sin(lat0) * math.cos(lat) * math.cos(lon - lon0))
    assert bearing == pytest.approx(math.atan2(30.0, -40.0), abs=1e-4)
    assert glob.alt == 584000 and glob.relative_alt == 0
    assert h.set_interval(32, -1) == ACCEPTED  # off
    off = h.time
    h.run(2.0)
    assert h.messages("LOCAL_POSITION_NED", off + 0.05) == []


def _push_and_stop(template: Harness, step: float) -> np.ndarray:
    """ENU positions (every 0.1 s) of a 4 m/s^2 push then a stop 8 m on, at this step."""
    h = template.clone()
    h.vehicle.config = dataclasses.replace(h.vehicle.config, physics_step=step)
    here = ned(h)
    t0 = h.time
    trace = []

    def stream(t: float) -> None:
        s = t - t0
        if s < 2:
            h.setpoint(PVA, (here[0] + 2 * s * s, here[1], -5), (4 * s, 0, 0), (4, 0, 0))
        else:
            h.setpoint(PVA, (here[0] + 8, here[1], -5))
        trace.append(h.position.copy())

    h.run(6.0, every=stream)
    return np.array(trace)


def test_a_finer_physics_step_flies_the_same(airborne_template):
    """The 5 ms step against 2.5 ms on an aggressive manoeuvre (lean-limited pushes)."""
    paths = [_push_and_stop(airborne_template, step) for step in (0.005, 0.0025)]
    assert np.abs(paths[0] - paths[1]).max() < 0.05


def test_rtl_climbs_returns_to_the_origin_and_lands(flying):
    h = flying
    h.param_set("RTL_ALT_M", 6.0)
    h.run(6.0, every=lambda t: h.setpoint(POSITION_ONLY, position=(8.0, 0.0, -5.0)))
    assert h.command(20) == ACCEPTED  # NAV_RETURN_TO_LAUNCH
    assert h.heartbeat().custom_mode == 6
    heights = []
    assert h.run(40.0, every=lambda t: heights.append(h.position[2]),
                 until=lambda: not h.heartbeat().base_mode & 128)
    assert max(heights) == pytest.approx(6.0, abs=0.1)
    assert np.linalg.norm(h.position) < 0.5  # landed at home


def test_other_telemetry_is_consistent():
    h = harness(initial_position=(10.0, 20.0), initial_yaw=0.3)
    h.run(2.1)
    for message_id in (31, 30, 24, 74, 242):
        assert h.command(512, message_id) == ACCEPTED
    quaternion = h.last("ATTITUDE_QUATERNION")
    euler = Rotation.from_quat([quaternion.q2, quaternion.q3, quaternion.q4, quaternion.q1])
    roll, pitch, yaw = euler.as_euler("xyz")  # extrinsic xyz == intrinsic ZYX
    attitude = h.last("ATTITUDE")
    assert (roll, pitch, yaw) == pytest.approx((attitude.roll, attitude.pitch, attitude.yaw),
                                               abs=1e-6)
    assert attitude.yaw == pytest.approx(math.pi / 2 - 0.3)
    gps, home, hud = h.last("GPS_RAW_INT"), h.last("HOME_POSITION"), h.last("VFR_HUD")
    assert gps.fix_type >= 3 and gps.satellites_visible > 0
    glob = h.vehicle._global_position(h.time)
    assert (gps.lat, gps.lon) == (glob.lat, glob.lon)
    assert (home.latitude, home.longitude, home.altitude) == (-353632610, 1491652300, 584000)
    assert hud.heading == round(math.degrees(math.pi / 2 - 0.3)) and hud.alt == 584.0
