"""MavlinkLink against a pymavlink peer over real UDP and TCP loopback sockets."""

from __future__ import annotations

import ctypes
import os
import resource
import socket
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest
from ros_helpers import wait_for
from scripted_vehicle_peer import Peer

from ftop_core.mavlink.connection import MavlinkLink, validate_url
from ftop_core.mavlink.protocol import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    CommandLong,
)
from ftop_core.mavlink.setpoint import SetpointEnu, to_ned


def free_port(kind=socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def link(url, **kwargs) -> MavlinkLink:
    kwargs.setdefault("link_timeout", 1.0)
    return MavlinkLink(url, system_id=7, component_id=191, **kwargs)


@pytest.fixture
def udp():
    port = free_port()
    return f"udpin:127.0.0.1:{port}", f"udpout:127.0.0.1:{port}"


def test_link_comes_up_heartbeats_at_1_hz_and_asks_for_telemetry(udp):
    ours, theirs = udp
    with link(ours) as mavlink, Peer(theirs, answer={MAV_CMD_SET_MESSAGE_INTERVAL: lambda m: 0},
                                     position_rate=20.0) as peer:
        wait_for(lambda: mavlink.telemetry().link_up, 5.0, what="link up")
        wait_for(lambda: len(peer.messages("HEARTBEAT")) >= 4, 6.0, what="our heartbeats")
        heartbeats = peer.messages("HEARTBEAT")
        _, first = heartbeats[0]
        assert (first.get_srcSystem(), first.get_srcComponent()) == (7, 191)
        assert (first.type, first.autopilot) == (18, 8)  # ONBOARD_CONTROLLER, no autopilot
        intervals = np.diff([t for t, _ in heartbeats])
        assert 0.8 < float(np.median(intervals)) < 1.2
        requested = {int(m.param1): m.param2 for _, m in peer.messages("COMMAND_LONG")
                     if m.command == MAV_CMD_SET_MESSAGE_INTERVAL}
        assert set(requested) == {1, 30, 32, 85, 147, 245}
        assert requested[32] == pytest.approx(1e6 / 25.0)
        telemetry = wait_for(lambda: (t := mavlink.telemetry()).position_ned is not None and t,
                             3.0, what="a position")
        assert telemetry.position_ned.tolist() == [1.0, 2.0, -3.0]
        assert telemetry.system_id == 1 and telemetry.autopilot == 3
        assert telemetry.position_fresh(0.5)


def test_link_is_lost_without_heartbeats_and_comes_back_asking_again(udp):
    ours, theirs = udp
    with link(ours) as mavlink, Peer(
            theirs, answer={MAV_CMD_SET_MESSAGE_INTERVAL: lambda m: 0}) as peer:
        wait_for(lambda: mavlink.telemetry().link_up, 5.0, what="link up")
        changes = mavlink.telemetry().link_changes
        peer.heartbeats = False
        wait_for(lambda: not mavlink.telemetry().link_up, 3.0, what="link lost")
        assert not mavlink.telemetry().position_fresh(10.0)
        requests = len(peer.messages("COMMAND_LONG"))
        peer.heartbeats = True
        wait_for(lambda: mavlink.telemetry().link_up, 3.0, what="link back")
        assert mavlink.telemetry().link_changes == changes + 2
        wait_for(lambda: len(peer.messages("COMMAND_LONG")) >= requests + 4, 3.0,
                 what="the telemetry rates asked again")


def test_command_ack_is_matched_and_reported(udp):
    ours, theirs = udp
    with link(ours, command_timeout=0.3) as mavlink, Peer(
            theirs, answer={MAV_CMD_COMPONENT_ARM_DISARM: lambda m: 0,
                            MAV_CMD_DO_SET_MODE: lambda m: 4}) as peer:
        wait_for(lambda: mavlink.telemetry().link_up, 5.0, what="link up")
        arm = mavlink.submit_command(CommandLong(MAV_CMD_COMPONENT_ARM_DISARM, (1,)))
        mode = mavlink.submit_command(CommandLong(MAV_CMD_DO_SET_MODE, (1, 4)))
        results = {}
        wait_for(lambda: results.update({r.token: r for r in mavlink.take_command_results()})
                 or {arm, mode} <= set(results), 5.0, what="both results")
        assert results[arm].accepted and results[arm].attempts == 1
        assert results[arm].describe() == "COMPONENT_ARM_DISARM: ACCEPTED"
        assert results[mode].result == 4 and results[mode].describe() == "DO_SET_MODE: FAILED"
        sent = [m for _, m in peer.messages("COMMAND_LONG") if m.command == MAV_CMD_DO_SET_MODE]
        assert (sent[0].target_system, sent[0].param1, sent[0].param2) == (1, 1, 4)


def test_unanswered_command_is_resent_with_confirmation_then_reported_as_no_ack(udp):
    ours, theirs = udp
    answers = {MAV_CMD_COMPONENT_ARM_DISARM: lambda m: 0 if m.confirmation >= 1 else None,
               MAV_CMD_DO_SET_MODE: lambda m: None}
    with link(ours, command_timeout=0.3, command_attempts=3) as mavlink, Peer(
            theirs, answer=answers) as peer:
        wait_for(lambda: mavlink.telemetry().link_up, 5.0, what="link up")
        arm = mavlink.submit_command(CommandLong(MAV_CMD_COMPONENT_ARM_DISARM, (1,)))
        mode = mavlink.submit_command(CommandLong(MAV_CMD_DO_SET_MODE, (1, 4)))
        results = {}
        wait_for(lambda: results.update({r.token: r for r in mavlink.take_command_results()})
                 or {arm, mode} <= set(results), 5.0, what="both results")
        assert results[arm].accepted and results[arm].attempts == 2
        assert results[mode].result is None and results[mode].attempts == 3
        assert results[mode].describe() == "DO_SET_MODE: NO_ACK"
        confirmations = [m.confirmation for _, m in peer.messages("COMMAND_LONG")
                         if m.command == MAV_CMD_DO_SET_MODE]
        assert confirmations == [0, 1, 2]


def test_parameters_are_read_with_retries(udp):
    ours, theirs = udp
    values = {"WP_SPD": 10.0, "WP_ACC": 2.5}
    with link(ours, parameter_timeout=0.3, parameter_attempts=4) as mavlink, Peer(
            theirs, parameters=values, ignore_parameter_requests=2) as peer:
        wait_for(lambda: mavlink.telemetry().link_up, 5.0, what="link up")
        done = []
        mavlink.request_parameters(["WP_SPD", "WP_ACC", "WPNAV_SPEED"], done.append)
        result = wait_for(lambda: done and done[0], 5.0, what="the parameter read")
        assert result.values == {"WP_SPD": 10.0, "WP_ACC": 2.5, "WPNAV_SPEED": None}
        requests = [m.param_id for _, m in peer.messages("PARAM_REQUEST_READ")]
        assert requests.count("WPNAV_SPEED") == 4  # every attempt asks for what is missing
        assert mavlink.parameter("WP_SPD") == 10.0


def test_tcp_link_connects_when_the_peer_appears_and_reconnects_after_it_closed():
    port = free_port(socket.SOCK_STREAM)
    with link(f"tcp:127.0.0.1:{port}", reconnect_interval=0.2) as mavlink:
        time.sleep(0.5)  # nobody listens yet: the link keeps trying
        assert not mavlink.telemetry().link_up
        assert "cannot open" in mavlink.telemetry().connection_error
        with Peer(f"tcpin:127.0.0.1:{port}") as peer:
            wait_for(lambda: mavlink.telemetry().link_up, 5.0, what="link up over TCP")
            wait_for(lambda: peer.messages("HEARTBEAT"), 3.0, what="our heartbeat over TCP")
        wait_for(lambda: not mavlink.telemetry().link_up, 5.0, what="link lost")
        with Peer(f"tcpin:127.0.0.1:{port}"):
            wait_for(lambda: mavlink.telemetry().link_up, 5.0, what="link up again")


def test_on_tick_setpoints_go_out_as_set_position_target_local_ned(udp):
    ours, theirs = udp
    setpoint = to_ned(SetpointEnu([1.0, 2.0, 3.0], [0.5, -0.5, 0.0], [0.1, 0.2, 0.0], 0.3))
    calls = []

    def on_tick(now):
        calls.append(now)
        if len(calls) == 5:
            raise RuntimeError("producer bug")
        return setpoint

    with link(ours, on_tick=on_tick, tick_rate_hz=50.0) as mavlink, Peer(theirs) as peer:
        wait_for(lambda: mavlink.telemetry().link_up, 5.0, what="link up")
        wait_for(lambda: len(peer.messages("SET_POSITION_TARGET_LOCAL_NED")) >= 20, 5.0,
                 what="setpoints")
        _, message = peer.messages("SET_POSITION_TARGET_LOCAL_NED")[-1]
        assert (message.target_system, message.coordinate_frame, message.type_mask) == (
            1, 1, 2048)
        assert [message.x, message.y, message.z] == pytest.approx([2.0, 1.0, -3.0])
        assert [message.vx, message.vy] == pytest.approx([-0.5, 0.5])
        assert [message.afx, message.afy] == pytest.approx([0.2, 0.1])
        assert message.yaw == pytest.approx(np.pi / 2 - 0.3, rel=1e-6)
        assert mavlink.tick_errors == 1 and "producer bug" in mavlink.last_tick_error
        # ticks run on a fixed 50 Hz grid
        assert float(np.median(np.diff(calls[-20:]))) == pytest.approx(0.02, abs=0.003)


def test_no_setpoint_is_sent_before_the_vehicle_is_heard(udp):
    ours, theirs = udp
    ticks = []
    with link(ours, on_tick=lambda now: ticks.append(now) or to_ned(SetpointEnu(
            [0, 0, 1], [0, 0, 0], [0, 0, 0])), tick_rate_hz=20.0) as mavlink:
        wait_for(lambda: len(ticks) > 10, 3.0, what="ticks without a link")
        assert mavlink.telemetry().setpoints_sent == 0


@pytest.mark.parametrize("url", ["udpin:127.0.0.1:14550", "tcp:127.0.0.1:5760",
                                 "udpout:10.1.2.3:14550", "tcpin:127.0.0.1:5760",
                                 "/dev/ttyACM0,921600"])
def test_valid_urls(url):
    assert validate_url(url) == url


@pytest.mark.parametrize("url, reason", [("", "empty"), ("udp://127.0.0.1:14550", "not a"),
                                         ("udpin:127.0.0.1:70000", "port"),
                                         ("tcp:127.0.0.1", "not a")])
def test_invalid_urls(url, reason):
    with pytest.raises(ValueError, match=reason):
        validate_url(url)


def _policy(thread_id: int) -> tuple[int, int]:
    return os.sched_getscheduler(thread_id), os.sched_getparam(thread_id).sched_priority


def test_thread_priority_runs_only_the_io_thread_at_sched_fifo(udp):
    ours, _ = udp
    with link(ours, thread_priority=20) as mavlink:
        io_thread = mavlink._thread.native_id
        if mavlink.scheduling.startswith("normal ("):  # no CAP_SYS_NICE / rtprio limit here
            assert "SCHED_FIFO 20 refused" in mavlink.scheduling
            assert _policy(io_thread)[0] == os.SCHED_OTHER
            return
        assert mavlink.scheduling == "SCHED_FIFO 20"
        assert _policy(io_thread) == (os.SCHED_FIFO, 20)
        assert _policy(threading.get_native_id())[0] == os.SCHED_OTHER  # the caller unchanged
    with link(ours) as mavlink:
        assert mavlink.scheduling == "normal"
        assert _policy(mavlink._thread.native_id)[0] == os.SCHED_OTHER


def _without_realtime_rights() -> None:
    """In the child before exec: no CAP_SYS_NICE after exec (bounding set) and rtprio 0."""
    resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(24, 23, 0, 0, 0)  # PR_CAPBSET_DROP, CAP_SYS_NICE (fails harmlessly unprivileged)


def test_a_refused_thread_priority_says_why_and_runs_normally(udp):
    ours, _ = udp
    script = textwrap.dedent(f"""
        import os
        from ftop_core.mavlink.connection import MavlinkLink
        link = MavlinkLink({ours!r}, system_id=7, component_id=191, thread_priority=20).start()
        print(link.scheduling)
        print(os.sched_getscheduler(link._thread.native_id) == os.SCHED_OTHER)
        link.stop()
    """)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=30, preexec_fn=_without_realtime_rights)
    assert done.returncode == 0, done.stderr
    scheduling, normal = done.stdout.splitlines()
    assert scheduling.startswith("normal (SCHED_FIFO 20 refused: ")
    assert "not permitted" in scheduling.lower()
    assert normal == "True"


def test_thread_priority_out_of_range_is_refused():
    for bad in (-1, 100, True):
        with pytest.raises(ValueError, match="thread_priority"):
            link("udpin:127.0.0.1:14550", thread_priority=bad)
