"""ftop's sitl_vehicle held to the real ArduCopter SITL: the same MAVLink sequence to both.

One scripted session (:func:`session`) is played against the real ArduCopter 4.8-dev SITL
(``../shared/sitl``, run as its README says) and against ``ftop sitl-vehicle`` at the same time,
each from its own pymavlink peer in its own thread; it records what matters (COMMAND_ACK
results, modes, parameter values and types, the POSITION_TARGET_LOCAL_NED echo, positions,
attitudes). The tests then compare the two records. Both vehicles run once per module (~90 s
of real time, most of it the real SITL's start-up and flight).

Where the binary and the reference notes disagreed, the binary is what both are held to here:
GUIDED asked for before the position estimate is taken while disarmed (only a mode set during
the first ~1.5 s of start-up is reverted), and WP_SPD / WP_ACC bound the corrections but not the
feed-forward of position + velocity + acceleration targets.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mavlink_peer import MavlinkPeer
from vehicles import (
    ARDUCOPTER_HOWTO,
    SITL_VEHICLE_HOWTO,
    arducopter_sitl,
    find_arducopter,
    find_sitl_vehicle,
    sitl_vehicle,
)

GUIDED, STABILIZE, BRAKE = 4, 0, 17
PVA = 3072
ECHO_VEL_ACCEL = 3079
SESSION_TIMEOUT = 150.0  # s, the whole scripted session


def _ned(peer: MavlinkPeer) -> np.ndarray:
    m = peer.last("LOCAL_POSITION_NED")
    return np.array([m.x, m.y, m.z])


def _speed(peer: MavlinkPeer, three_d: bool = False) -> float:
    """Horizontal (with ``three_d``: 3-D) speed of the last LOCAL_POSITION_NED, m/s."""
    m = peer.last("LOCAL_POSITION_NED")
    return float(np.linalg.norm([m.vx, m.vy, m.vz] if three_d else [m.vx, m.vy]))


def _stream(peer: MavlinkPeer, seconds: float, setpoint, rate: float = 10.0) -> None:
    """Call ``setpoint(t)`` (t from 0) at ``rate`` Hz for ``seconds`` while pumping the link."""
    start = time.monotonic()
    next_send = [start]

    def step() -> None:
        now = time.monotonic()
        if now >= next_send[0]:
            next_send[0] += 1.0 / rate
            setpoint(now - start)

    peer.wait(lambda: None, seconds, what="", step=step)


def _echoes(peer: MavlinkPeer, since: float) -> list[Any]:
    return peer.messages("POSITION_TARGET_LOCAL_NED", since)


def session(peer: MavlinkPeer, record: dict[str, Any]) -> None:
    """The scripted sequence; every observation goes into ``record``."""
    first = peer.heartbeat(60.0)
    record["heartbeat"] = (first.type, first.autopilot, first.custom_mode)
    # -- start-up: a mode set during boot is reverted
    peer.pump(0.3)
    record["boot_guided_ack"] = peer.set_mode(GUIDED)
    # until the start-up reverts the mode (each check waits for the next HEARTBEAT)
    peer.wait(lambda: peer.mode() == STABILIZE, 10.0, what="")
    record["mode_after_boot"] = peer.mode()
    for message_id, rate in ((32, 10), (85, 10), (30, 10)):
        peer.set_interval(message_id, rate)
    # -- before the position estimate
    record["guided_before_ready_ack"] = peer.set_mode(GUIDED)
    record["mode_guided_before_ready"] = peer.mode()
    record["arm_guided_before_ready"] = peer.arm()
    record["stabilize_ack"] = peer.set_mode(STABILIZE)
    record["unknown_command"] = peer.command(12345)
    record["unknown_mode"] = peer.set_mode(77)
    record["unknown_interval"] = peer.set_interval(99999, 5)
    params = {}
    for name in ("WP_SPD", "WP_ACC", "ATC_ANGLE_MAX", "PSC_JERK_NE", "GUID_TIMEOUT",
                 "DISARM_DELAY", "WPNAV_SPEED", "ANGLE_MAX"):
        value = peer.param_read(name, timeout=1.5)
        params[name] = None if value is None else (value.param_value, value.param_type,
                                                   value.param_index)
    record["params"] = params
    answer = peer.param_set("WP_SPD", 7.0)
    record["param_set"] = None if answer is None else answer.param_value
    peer.param_set("WP_SPD", 10.0)
    texts_before = {m.text for m in peer.messages("STATUSTEXT")}
    record["texts_before_ready"] = texts_before
    # STABILIZE arms once the sensor checks pass, still without the estimate; no takeoff there
    arm_results = []
    while not peer.last("LOCAL_POSITION_NED") and (not arm_results or arm_results[-1] != 0):
        arm_results.append(peer.arm())
        if arm_results[-1] != 0:
            peer.pump(2.0)
    record["stabilize_arm"] = (arm_results[-1], bool(peer.last("LOCAL_POSITION_NED")))
    if arm_results[-1] == 0:
        record["stabilize_takeoff"] = peer.takeoff(5.0)
        record["disarm"] = peer.arm(False)
    # -- the estimate: LOCAL_POSITION_NED starts with "EKF3 IMU0 is using GPS"
    peer.wait(lambda: peer.last("LOCAL_POSITION_NED"), 90.0, what="LOCAL_POSITION_NED")
    first_position = peer.timed("LOCAL_POSITION_NED")[0].time
    gps = [r.time for r in peer.timed("STATUSTEXT") if "is using GPS" in r.message.text]
    # STATUSTEXT goes through the autopilot's text queue, behind the streams and parameter
    # replies: on a loaded machine the text can trail the first position by a second or more.
    # What matters is that no position comes well before the estimate uses GPS (~40 s in).
    record["position_after_gps_text"] = bool(gps) and first_position >= gps[0] - 5.0
    record["gps_text_to_position_s"] = round(first_position - gps[0], 3) if gps else None
    record["guided_ack"] = peer.set_mode(GUIDED)
    record["arm_ack"] = peer.arm()
    start = time.monotonic()
    record["takeoff_ack"] = peer.takeoff(5.0)
    peer.wait(lambda: _ned(peer)[2] < -4.8, 30.0, what="takeoff to 5 m")
    record["takeoff_time"] = time.monotonic() - start
    record["takeoff_again_ack"] = peer.takeoff(8.0)
    peer.wait(lambda: _speed(peer, three_d=True) < 0.3, 10.0, what="")  # holding at 5 m
    # -- PVA hold: echo 3072
    here = _ned(peer)
    since = time.monotonic()
    _stream(peer, 2.0, lambda t: peer.setpoint(PVA, tuple(here)))
    record["pva_echo_mask"] = {m.type_mask for m in _echoes(peer, since + 0.5)}
    # -- one ignore bit: position with x ignored + velocity 1 m/s north -> velocity control
    here = _ned(peer)
    since = time.monotonic()
    _stream(peer, 3.0, lambda t: peer.setpoint(PVA | 1, (here[0], here[1] + 20, here[2]),
                                               (1.0, 0.0, 0.0)))
    moved = _ned(peer) - here
    echoes = _echoes(peer, since + 0.5)
    record["group_rule"] = (moved[0], moved[1], {m.type_mask for m in echoes},
                            echoes[-1].vx if echoes else None)
    here = _ned(peer)
    _stream(peer, 3.0, lambda t: peer.setpoint(PVA, tuple(here)))
    # -- FORCE and an unsupported frame: hold
    for name, mask, frame in (("force", PVA | 512, 1), ("frame_global", PVA, 0)):
        here = _ned(peer)
        since = time.monotonic()
        _stream(peer, 2.5, lambda t, m=mask, f=frame, p=here: peer.setpoint(
            m, (p[0] + 6, p[1], p[2]), frame=f))
        record[name] = (float(np.linalg.norm(_ned(peer) - here)),
                        {m.type_mask for m in _echoes(peer, since + 0.5)})
    # -- GUID_TIMEOUT: a 3 m/s line, then silence
    here = _ned(peer)
    _stream(peer, 3.0, lambda t: peer.setpoint(PVA, (here[0] + 3 * t, here[1], here[2]),
                                               (3.0, 0.0, 0.0)))
    last_sent = time.monotonic()

    def at_rest() -> bool:
        """Zeroed, at that target, still and level: what the lean test below starts from."""
        echoes = peer.timed("POSITION_TARGET_LOCAL_NED", last_sent)
        if not any(r.message.vx == 0.0 for r in echoes):
            return False
        final = echoes[-1].message
        attitude = peer.last("ATTITUDE")
        return (float(np.linalg.norm(_ned(peer) - [final.x, final.y, final.z])) < 0.5
                and _speed(peer) < 0.2 and attitude is not None
                and max(abs(attitude.roll), abs(attitude.pitch)) < math.radians(1.0))

    peer.wait(at_rest, 15.0, what="")
    echoes = peer.timed("POSITION_TARGET_LOCAL_NED", last_sent)
    zeroed = [r.time - last_sent for r in echoes if r.message.vx == 0.0]
    final = echoes[-1].message
    record["guid_timeout"] = (zeroed[0] if zeroed else None,
                              float(np.linalg.norm(_ned(peer) - [final.x, final.y, final.z])),
                              float(np.linalg.norm([peer.last("LOCAL_POSITION_NED").vx,
                                                    peer.last("LOCAL_POSITION_NED").vy])))
    # -- lean angle: ATC_ANGLE_MAX 10 against a 4 m/s^2 push
    peer.param_set("WP_ACC", 5.0)
    record["angle_set"] = peer.param_set("ATC_ANGLE_MAX", 10.0).param_value
    here = _ned(peer)
    since = time.monotonic()
    _stream(peer, 2.0, lambda t: peer.setpoint(PVA, (here[0] + 2 * t * t, here[1], here[2]),
                                               (4 * t, 0, 0), (4, 0, 0)))
    attitudes = peer.messages("ATTITUDE", since)
    tilt = max(math.degrees(math.acos(math.cos(a.roll) * math.cos(a.pitch)))
               for a in attitudes)
    record["lean"] = (tilt, peer.last("LOCAL_POSITION_NED").vx)
    here = _ned(peer)
    _stream(peer, 4.0, lambda t: peer.setpoint(PVA, tuple(here)))
    peer.param_set("ATC_ANGLE_MAX", 30.0)
    peer.param_set("WP_ACC", 2.5)
    # -- speed: WP_SPD 2 latched by BRAKE -> GUIDED, a 4 m/s line is still flown at 4 m/s
    peer.param_set("WP_SPD", 2.0)
    record["relatch"] = (peer.set_mode(BRAKE), peer.set_mode(GUIDED))
    here = _ned(peer)
    speeds: list[float] = []

    def line(t: float) -> None:
        s = min(t, 1.0)
        position = here[0] + (2 * t * t if t < 1 else 2 + 4 * (t - 1))
        peer.setpoint(PVA, (position, here[1], here[2]), (4 * s, 0, 0), (4 if t < 1 else 0, 0,
                                                                         0))
        m = peer.last("LOCAL_POSITION_NED")
        if t > 3.0:
            speeds.append(math.hypot(m.vx, m.vy))

    _stream(peer, 5.0, line)
    record["speed_with_wp_spd_2"] = float(np.mean(speeds))


def _play(url: str, record: dict[str, Any]) -> None:
    try:
        with MavlinkPeer(url) as peer:
            session(peer, record)
    except BaseException as error:  # reported by the tests, with what was recorded
        record["error"] = repr(error)


@pytest.fixture(scope="module")
def records(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    if find_arducopter() is None:
        pytest.skip(ARDUCOPTER_HOWTO)
    if find_sitl_vehicle() is None:
        pytest.skip(SITL_VEHICLE_HOWTO)
    scratch = Path(tmp_path_factory.mktemp("differential"))
    results: dict[str, dict[str, Any]] = {"real": {}, "stand_in": {}}
    # the real SITL: tracker link UDP 14550 (the stand-in uses other ports, started after it)
    with arducopter_sitl(scratch / "real") as real, sitl_vehicle(
            scratch / "stand_in", ready_after=12.0, links=("udpout:127.0.0.1:14570",)) as stand_in:
        threads = [threading.Thread(target=_play, args=(real.mavlink_url, results["real"])),
                   threading.Thread(target=_play, args=("udpin:127.0.0.1:14570",
                                                        results["stand_in"]))]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(SESSION_TIMEOUT)
        logs = {"real": real.log_tail(), "stand_in": stand_in.log_tail()}
    for name, record in results.items():
        if "error" in record or any(t.is_alive() for t in threads):
            pytest.fail(f"{name} session failed: {record.get('error', 'timed out')}; "
                        f"recorded {sorted(record)}\n{logs.get(name, '')}")
    for key in results["real"]:  # the side-by-side record (pytest -s shows it)
        if key != "texts_before_ready":
            print(f"{key:28} real {results['real'][key]!s:40} stand-in "
                  f"{results['stand_in'].get(key)}")
    return results


def both(records: dict[str, dict[str, Any]], key: str) -> tuple[Any, Any]:
    return records["real"][key], records["stand_in"][key]


def test_heartbeat_and_start_up_revert(records):
    real, stand_in = both(records, "heartbeat")
    assert real == stand_in == (2, 3, 0)
    assert both(records, "boot_guided_ack") == (0, 0)
    assert both(records, "mode_after_boot") == (STABILIZE, STABILIZE)


def test_before_the_estimate_guided_is_taken_and_arming_in_it_fails(records):
    assert both(records, "guided_before_ready_ack") == (0, 0)
    assert both(records, "mode_guided_before_ready") == (GUIDED, GUIDED)
    assert both(records, "arm_guided_before_ready") == (4, 4)
    for name, record in records.items():  # the real one names the first check that fails
        assert any(text.startswith("Arm: ") for text in record["texts_before_ready"]), (
            name, sorted(record["texts_before_ready"]))
    assert both(records, "position_after_gps_text") == (True, True), both(
        records, "gps_text_to_position_s")


def test_stabilize_arms_before_the_estimate_but_cannot_take_off(records):
    assert both(records, "stabilize_arm") == ((0, False), (0, False))
    assert both(records, "stabilize_takeoff") == (4, 4)
    assert both(records, "disarm") == (0, 0)


def test_command_results(records):
    for key, result in (("unknown_command", 3), ("unknown_mode", 4), ("unknown_interval", 2),
                        ("stabilize_ack", 0), ("guided_ack", 0), ("arm_ack", 0),
                        ("takeoff_ack", 0), ("takeoff_again_ack", 4)):
        assert both(records, key) == (result, result), key


def test_parameters_names_values_types(records):
    real, stand_in = both(records, "params")
    assert real == stand_in
    assert real["WP_SPD"] == (10.0, 9, 65535) and real["WPNAV_SPEED"] is None
    assert both(records, "param_set") == (7.0, 7.0)


def test_takeoff_time(records):
    real, stand_in = both(records, "takeoff_time")
    assert 5.0 < stand_in < 12.0 and 5.0 < real < 12.0
    assert abs(real - stand_in) < 3.0


def test_echo_and_the_type_mask_group_rule(records):
    assert both(records, "pva_echo_mask") == ({PVA}, {PVA})
    for record in records.values():
        north, east, masks, vx = record["group_rule"]
        assert north > 1.5 and abs(east) < 0.3  # flew the velocity, not the far position
        assert masks == {ECHO_VEL_ACCEL} and vx == pytest.approx(1.0)


def test_force_and_unsupported_frames_hold(records):
    for key in ("force", "frame_global"):
        for record in records.values():
            moved, masks = record[key]
            assert moved < 0.4 and masks == {ECHO_VEL_ACCEL}, (key, record[key])


def test_guid_timeout_stops_the_vehicle(records):
    for record in records.values():
        zeroed_after, distance, speed = record["guid_timeout"]
        assert zeroed_after == pytest.approx(3.0, abs=0.4)  # GUID_TIMEOUT
        assert distance < 1.0 and speed < 0.5  # stopped at the zeroed target
    real, stand_in = both(records, "guid_timeout")
    assert abs(real[0] - stand_in[0]) < 0.3


def test_lean_angle_limit(records):
    assert both(records, "angle_set") == (10.0, 10.0)
    (real_tilt, real_speed), (tilt, speed) = both(records, "lean")
    assert real_tilt < 11.5 and tilt < 11.5
    assert real_speed < 0.6 * 8.0 and speed < 0.6 * 8.0  # the plan asked for 8 m/s
    # the real one starts ~0.5 s later (measured 1.9 vs 2.7 m/s after 2 s)
    assert abs(real_speed - speed) < 1.5


def test_wp_spd_does_not_cap_the_feed_forward(records):
    assert both(records, "relatch") == ((0, 0), (0, 0))
    real, stand_in = both(records, "speed_with_wp_spd_2")
    assert real > 3.4 and stand_in > 3.4  # flown near 4 m/s, not WP_SPD = 2
    assert abs(real - stand_in) < 0.6
