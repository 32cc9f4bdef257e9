"""The battery: SYS_STATUS and BATTERY_STATUS over real MAVLink bytes, the endurance estimator.

The link tests send the messages from a pymavlink peer over UDP loopback (real bytes, real
parser); the estimator is checked against a line fitted independently (numpy.polyfit) and
against a discharge whose remaining flight time is known in closed form.
"""

from __future__ import annotations

import math
import socket

import numpy as np
import pytest
from ros_helpers import wait_for
from scripted_vehicle_peer import Peer

from ftop_core.mavlink.battery import BatteryReading, EnduranceEstimator, battery_update
from ftop_core.mavlink.connection import MavlinkLink

UINT16_MAX = 65535


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def sys_status(mav, *, voltage_mv: int, current_ca: int, remaining: int) -> None:
    mav.sys_status_send(0, 0, 0, 500, voltage_mv, current_ca, remaining, 0, 0, 0, 0, 0, 0)


def battery_status(mav, *, consumed_mah: int, energy_hj: int, remaining: int,
                   time_remaining: int, current_ca: int = 1234, battery_id: int = 0) -> None:
    cells = [4000, 4010, 3990] + [UINT16_MAX] * 7
    mav.battery_status_send(battery_id, 0, 1, 250, cells, current_ca, consumed_mah, energy_hj,
                            remaining, time_remaining)


def test_sys_status_and_battery_status_bytes_become_one_reading_in_si_units():
    port = free_port()
    with MavlinkLink(f"udpin:127.0.0.1:{port}", system_id=7, component_id=191,
                     link_timeout=1.0) as link, Peer(f"udpout:127.0.0.1:{port}") as peer:
        wait_for(lambda: link.telemetry().link_up, 5.0, what="link up")
        peer.send(lambda mav: sys_status(mav, voltage_mv=12150, current_ca=1520, remaining=87))
        reading = wait_for(lambda: link.telemetry().battery, 3.0, what="SYS_STATUS")
        assert reading.voltage == pytest.approx(12.15)
        assert reading.current == pytest.approx(15.2)
        assert reading.remaining == pytest.approx(0.87)
        assert math.isnan(reading.consumed_mah) and reading.sources == ("SYS_STATUS",)

        peer.send(lambda mav: battery_status(mav, consumed_mah=420, energy_hj=190, remaining=86,
                                             time_remaining=600))
        reading = wait_for(lambda: (b := link.telemetry().battery) and "BATTERY_STATUS" in
                           b.sources and b, 3.0, what="BATTERY_STATUS")
        assert reading.consumed_mah == 420.0
        assert reading.consumed_energy == pytest.approx(19000.0)  # hJ -> J
        assert reading.time_remaining == 600.0
        assert reading.remaining == pytest.approx(0.86)
        assert reading.current == pytest.approx(12.34)
        assert reading.voltage == pytest.approx(12.15)  # SYS_STATUS's stays (cells not summed)

        # unknown values (-1, UINT16_MAX, 0 s) keep the last known ones; battery 1 is ignored
        peer.send(lambda mav: sys_status(mav, voltage_mv=UINT16_MAX, current_ca=-1,
                                         remaining=-1))
        peer.send(lambda mav: battery_status(mav, consumed_mah=9999, energy_hj=-1, remaining=5,
                                             time_remaining=0, battery_id=1))
        peer.send(lambda mav: sys_status(mav, voltage_mv=11900, current_ca=1500, remaining=85))
        reading = wait_for(lambda: (b := link.telemetry().battery) and b.voltage < 12.0 and b,
                           3.0, what="the third SYS_STATUS")
        assert reading.remaining == pytest.approx(0.85)
        assert reading.consumed_mah == 420.0 and reading.time_remaining == 600.0


def test_battery_status_alone_gives_the_voltage_of_its_cells():
    class Message:
        id = 0
        voltages = [4000, 4010, 3990] + [UINT16_MAX] * 7
        current_battery = -1
        battery_remaining = 50
        current_consumed = -1
        energy_consumed = -1
        time_remaining = 0

        def get_type(self):
            return "BATTERY_STATUS"

    reading = battery_update(None, Message(), 3.0)
    assert reading.voltage == pytest.approx(12.0) and reading.remaining == 0.5
    assert math.isnan(reading.current) and math.isnan(reading.time_remaining)


def discharge(times, rate, start=1.0, noise=0.0, quantum=0.01, seed=1):
    rng = np.random.default_rng(seed)
    remaining = start - rate * np.asarray(times) + noise * rng.standard_normal(len(times))
    return np.floor(remaining / quantum) * quantum  # battery_remaining is whole percent


def test_the_rate_is_the_least_squares_slope_of_this_flights_samples():
    times = np.arange(0.0, 120.0, 0.5)
    remaining = discharge(times, 1.0 / 600.0, noise=0.002)
    estimator = EnduranceEstimator(reserve=0.2)
    for t, r in zip(times, remaining, strict=True):
        estimator.add(BatteryReading(time=float(t), remaining=float(r)))
    estimate = estimator.estimate()
    slope = -np.polyfit(times, remaining, 1)[0]
    assert estimate.rate == pytest.approx(slope, rel=1e-9)
    assert estimate.rate == pytest.approx(1.0 / 600.0, rel=0.05)
    assert estimate.flight_time == pytest.approx(remaining[-1] / slope, rel=1e-9)
    assert estimate.usable_time == pytest.approx((remaining[-1] - 0.2) / slope, rel=1e-9)
    assert estimate.measured and estimate.samples == len(times)


def test_the_prior_counts_for_its_weight_and_a_new_flight_forgets_the_old_one():
    estimator = EnduranceEstimator(endurance_s=300.0, reserve=0.1, prior_weight_s=30.0)
    assert estimator.estimate().flight_time == math.inf  # no charge known yet
    estimator.add(BatteryReading(time=0.0, remaining=1.0))
    estimate = estimator.estimate()
    assert not estimate.measured and estimate.rate == pytest.approx(1.0 / 300.0)
    assert estimate.usable_time == pytest.approx(0.9 * 300.0)
    # a flight that draws twice the planned rate: after 90 s the blend is (30 p + 90 f) / 120
    times = np.arange(0.0, 90.01, 1.0)
    for t in times:
        estimator.add(BatteryReading(time=float(t), remaining=1.0 - float(t) / 150.0))
    estimate = estimator.estimate()
    assert estimate.rate == pytest.approx((30.0 / 300.0 + 90.0 / 150.0) / 120.0, rel=1e-6)
    # the fresh battery: the new samples alone
    estimator.reset()
    for t in (200.0, 201.0, 202.0, 203.0):
        estimator.add(BatteryReading(time=t, remaining=1.0 - (t - 200.0) / 300.0))
    assert estimator.estimate().samples == 4


def test_consumed_charge_over_the_capacity_is_finer_than_the_percentage():
    estimator = EnduranceEstimator(capacity_mah=1000.0)
    for t in np.arange(0.0, 20.0, 1.0):  # 0.5 mAh/s: 1/2000 of the battery per second
        estimator.add(BatteryReading(time=float(t), remaining=0.99,
                                     consumed_mah=100.0 + 0.5 * float(t)))
    estimate = estimator.estimate()
    assert estimate.rate == pytest.approx(1.0 / 2000.0, rel=1e-9)
    assert estimate.flight_time == pytest.approx(0.99 * 2000.0, rel=1e-9)
