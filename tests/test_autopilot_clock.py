"""AutopilotClock: the autopilot's boot time mapped onto the link clock, drift-corrected.

Property tests of the fit on synthetic clocks (an offset, a rate difference, random link
delays), then the whole path over real MAVLink bytes: MavlinkLink against a pymavlink vehicle
on loopback whose clock runs 1.5 % slow (as PX4 SIH's does), which holds every
LOCAL_POSITION_NED back by 20-80 ms before sending it and (in one case) answers TIMESYNC: the
link's ``position_measured`` must be the time the sample was taken, not the time it arrived.
"""

from __future__ import annotations

import collections
import math
import os
import random
import socket
import threading
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from ros_helpers import wait_for

from ftop_core.mavlink.clock import AutopilotClock
from ftop_core.mavlink.connection import MavlinkLink

os.environ.setdefault("MAVLINK20", "1")


def synthetic(offset, skew, *, duration, rate, delays, seed, boot=5.0):
    """(remote, local measured, local arrived) of synthetic messages.

    The clock: local = remote * (1 + skew) + offset (s); sent at ``rate`` Hz with delays drawn
    from ``delays(rng)``.
    """
    rng = random.Random(seed)
    samples = []
    remote = boot
    while remote < boot + duration:
        measured = remote * (1.0 + skew) + offset
        samples.append((remote, measured, measured + delays(rng)))
        remote += 1.0 / rate
    return samples


@settings(max_examples=60, deadline=None)
@given(offset=st.floats(-1e5, 1e5), skew=st.floats(-0.03, 0.03),
       min_delay=st.floats(0.0, 0.02), spread=st.floats(0.0, 0.1), seed=st.integers(0, 10**6))
def test_messages_alone_map_within_the_smallest_delay(offset, skew, min_delay, spread, seed):
    clock = AutopilotClock()
    samples = synthetic(offset, skew, duration=40.0, rate=30.0, seed=seed,
                        delays=lambda rng: min_delay + spread * rng.random() ** 3)
    for remote, _, arrived in samples:
        clock.add_message(remote, arrived)
    fit = clock.fit()
    assert fit is not None and fit.source == "messages"
    # the newest 30 s (the window's), the mapping error is the smallest delay (the lower
    # envelope cannot see it) plus what the binning leaves: within 3 ms of it
    for remote, measured, arrived in samples[-900:]:
        error = clock.to_local(remote) - measured
        assert min_delay - 0.003 <= error <= min_delay + 0.003, (error, min_delay)
        # at most a hair (a slope fitted over noisy bins) after the arrival; the link clamps
        assert error <= arrived - measured + 1e-3
    assert fit.skew == pytest.approx(skew, abs=2e-4)


@settings(max_examples=60, deadline=None)
@given(offset=st.floats(-1e5, 1e5), skew=st.floats(-0.03, 0.03),
       one_way=st.floats(0.0, 0.05), jitter=st.floats(0.0, 0.02), seed=st.integers(0, 10**6))
def test_timesync_removes_the_link_delay(offset, skew, one_way, jitter, seed):
    # symmetric round trips: out and back each one_way plus jitter; messages delayed one_way
    # plus their own jitter. TIMESYNC sees the offset to within the round trips' asymmetry.
    rng = random.Random(seed)
    clock = AutopilotClock()
    local_of = lambda remote: remote * (1.0 + skew) + offset  # noqa: E731
    remote = 3.0
    for step in range(40 * 30):
        remote = 3.0 + step / 30.0
        clock.add_message(remote, local_of(remote) + one_way + jitter * rng.random())
        if step % 15 == 0:
            out, back = one_way + jitter * rng.random(), one_way + jitter * rng.random()
            clock.add_timesync(remote, local_of(remote) - out, local_of(remote) + back)
    fit = clock.fit()
    assert fit.source == "timesync"
    for probe in np.linspace(remote - 25.0, remote, 50):
        # the best round trip of each bin is within jitter/2 of symmetric
        assert abs(clock.to_local(probe) - local_of(probe)) <= 0.5 * jitter + 1e-3


def test_skew_is_followed_over_a_long_flight():
    # a clock 1.5 % slow over 10 minutes (9 s of drift): mapped within 2 ms at every moment
    # from 30 s on, which an offset alone (no skew) could not do beyond a few seconds
    clock = AutopilotClock()
    errors = []
    for remote, measured, arrived in synthetic(12.0, 0.0147, duration=600.0, rate=25.0,
                                               seed=3, delays=lambda rng: 0.001):
        clock.add_message(remote, arrived)
        if remote > 35.0:
            errors.append(clock.to_local(remote) - measured)
    errors = np.array(errors)
    assert np.all(np.abs(errors - 0.001) < 0.002), (errors.min(), errors.max())


def test_outlying_bins_do_not_tilt_the_fit():
    clock = AutopilotClock()
    for remote, _, arrived in synthetic(0.0, 0.0, duration=30.0, rate=10.0, seed=1,
                                        delays=lambda rng: 0.002):
        clock.add_message(remote, arrived)
    # five seconds where every message came 0.3 s late (a stalled link): their bins' minima
    # are 0.3 s high; the Theil-Sen slope and the lower envelope ignore them
    for remote in np.arange(35.0, 40.0, 0.1):
        clock.add_message(float(remote), float(remote) + 0.3)
    # and a straggler from long ago (reordered): ignored, no reboot
    clock.add_message(3.0, 39.0)
    assert clock.reboots == 0
    assert abs(clock.fit().skew) < 1e-3
    assert clock.to_local(20.0) == pytest.approx(20.002, abs=0.003)


def test_a_reboot_starts_the_fit_again():
    clock = AutopilotClock()
    for remote in np.arange(10.0, 40.0, 0.1):
        clock.add_message(float(remote), float(remote) + 100.0)
    assert clock.to_local(39.0) == pytest.approx(139.0, abs=1e-6)
    for remote in np.arange(0.5, 3.0, 0.1):  # booted again at local 200
        clock.add_message(float(remote), 200.0 + float(remote))
    assert clock.reboots == 1
    assert clock.to_local(2.0) == pytest.approx(202.0, abs=1e-6)


def test_timesync_from_another_origin_is_not_used():
    # tc1 in UNIX time while time_boot_ms counts from boot: the TIMESYNC fit would put the
    # messages hours after they arrived; the messages' own bound wins
    clock = AutopilotClock()
    for step in range(300):
        remote = 5.0 + step * 0.1
        clock.add_message(remote, remote + 50.0 + 0.001)
        if step % 5 == 0:
            clock.add_timesync(remote + 1.7e9, remote + 50.0, remote + 50.0001)
    assert clock.fit().source == "messages"
    assert clock.to_local(20.0) == pytest.approx(70.001, abs=1e-3)


def test_no_evidence_no_mapping_and_bad_input_is_ignored():
    clock = AutopilotClock()
    assert clock.fit() is None and clock.to_local(1.0) is None
    clock.add_message(math.nan, 1.0)
    clock.add_message(-1.0, 1.0)
    clock.add_timesync(1.0, 2.0, 1.0)  # negative round trip
    clock.add_timesync(1.0, 0.0, 5.0)  # longer than max_round_trip
    assert clock.fit() is None
    with pytest.raises(ValueError):
        AutopilotClock(window=1.0, bin_width=2.0)
    with pytest.raises(ValueError):
        AutopilotClock(max_skew=0.0)


# ------------------------------------------------------------------ real bytes, loopback


class DelayingVehicle:
    """A pymavlink vehicle whose clock runs at ``rate`` of ours, from boot ``offset`` s ago.

    Sends HEARTBEAT (2 Hz) and LOCAL_POSITION_NED (25 Hz) stamped with its time when the
    sample is taken, each held back by a random 20-80 ms before it leaves; answers TIMESYNC
    requests at once (``timesync``) or not at all. ``taken`` maps time_boot_ms to the local
    (time.monotonic) time the sample was taken.
    """

    def __init__(self, url, *, rate=0.9853, offset=7.0, timesync=True, seed=0):
        from pymavlink import mavutil

        self.connection = mavutil.mavlink_connection(url, source_system=1, source_component=1,
                                                     dialect="ardupilotmega")
        self.rate, self.timesync = rate, timesync
        self.boot = time.monotonic() - offset / rate
        self.taken: dict[int, float] = {}
        self.rng = random.Random(seed)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def remote(self, local: float) -> float:
        return (local - self.boot) * self.rate

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(timeout=3)
        self.connection.close()

    def _run(self):
        held = collections.deque()
        heartbeat = sample = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now - heartbeat >= 0.5:
                heartbeat = now
                self.connection.mav.heartbeat_send(2, 12, 1, 0, 3)
            if now - sample >= 0.04:
                sample = now
                boot_ms = int(self.remote(now) * 1000.0)
                self.taken[boot_ms] = self.boot + boot_ms * 1e-3 / self.rate
                held.append((now + 0.02 + 0.06 * self.rng.random(), boot_ms))
            while held and held[0][0] <= now:
                _, boot_ms = held.popleft()
                self.connection.mav.local_position_ned_send(boot_ms, 1.0, 2.0, -3.0, 0, 0, 0)
            message = self.connection.recv_match(blocking=True, timeout=0.002)
            if message is not None and message.get_type() == "TIMESYNC" and self.timesync:
                if message.tc1 == 0:
                    tc1 = int(self.remote(time.monotonic()) * 1e9)
                    self.connection.mav.timesync_send(tc1, message.ts1)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.mark.parametrize("timesync", [True, False], ids=["timesync", "messages_only"])
def test_link_stamps_positions_with_the_time_they_were_measured(timesync):
    port = free_port()
    link = MavlinkLink(f"udpin:127.0.0.1:{port}", system_id=7, component_id=191,
                       clock=time.monotonic)
    errors, delays, seen = [], [], set()
    with link, DelayingVehicle(f"udpout:127.0.0.1:{port}", timesync=timesync) as vehicle:
        wait_for(lambda: link.telemetry().link_up, 5.0, what="link up")
        deadline = time.monotonic() + 8.0
        while time.monotonic() < deadline:
            telemetry = link.telemetry()
            boot = telemetry.position_boot_time
            if boot is not None and boot not in seen and telemetry.time > deadline - 5.0:
                seen.add(boot)
                taken = vehicle.taken[round(boot * 1000)]
                errors.append(telemetry.position_measured - taken)
                delays.append(telemetry.position_time - taken)
            time.sleep(0.005)
        fit = link.telemetry().clock
    errors, delays = np.array(errors), np.array(delays)
    assert errors.size > 50 and np.median(delays) > 0.04  # really held back
    assert fit.source == ("timesync" if timesync else "messages")
    assert fit.skew == pytest.approx(1.0 / vehicle.rate - 1.0, abs=0.004)
    if timesync:
        # the round trips on loopback are well under a millisecond: 3 ms
        assert np.all(np.abs(errors) < 0.003), (errors.min(), errors.max())
    else:
        # the lower envelope of 20-80 ms delays: the smallest delay (20 ms) plus a few ms once
        # a few bins are in (the first seconds: the best delay seen so far)
        settled = errors[errors.size // 2:]
        assert np.all(errors > -0.003) and np.all(settled < 0.030), (errors.min(),
                                                                      settled.max())
        # arrival stamps would be late by the median delay (~50 ms), these by ~20 ms
        assert np.median(errors) < np.median(delays) - 0.015
    assert np.all(errors <= delays + 1e-6)
