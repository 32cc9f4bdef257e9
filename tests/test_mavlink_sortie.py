"""Sortie timing (turnaround windows, the rejoin's schedule shift) and the simulated battery.

Pure computations checked against closed forms written here: window starts of a trajectory
with and without a transition prefix, the shift that makes a late take-off rejoin at the end of
the turnaround, and the simulated battery's charge, swap and failsafe.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ftop_core.mavlink.schedule import Mission, Schedule, ScheduledTrajectory
from ftop_core.mavlink.sortie import (
    SortieConfig,
    SortieFlight,
    next_turnaround,
    shifted,
    turnaround_window,
)
from ftop_core.planning.trajectory import LineSegment, Trajectory
from ftop_core.planning.transition import PrefixedTrajectory
from ftop_core.simulation.battery import BatteryModel, SimulatedBattery

PERIOD = 100.0
MISSION = Mission(base=np.zeros(3), hover=np.array([0.0, 0.0, 10.0]), turnaround_start=70.0,
                  turnaround_duration=30.0, sortie_time=70.0, endurance_s=100.0, reserve=0.2)


def entry(start: float, transition: float = 0.0) -> ScheduledTrajectory:
    loop = Trajectory(period=PERIOD, segments=(
        LineSegment(0.0, PERIOD, np.array([0.0, 0.0, 10.0]), np.zeros(3)),))
    prefix = ()
    if transition:
        prefix = (LineSegment(0.0, transition, np.array([0.0, 0.0, 10.0]), np.zeros(3)),)
    trajectory = PrefixedTrajectory(loop, prefix)
    scheduled = ScheduledTrajectory.create(1, start, trajectory, mission=MISSION)
    return Schedule().with_trajectory(scheduled).entries[0]


@pytest.mark.parametrize("transition", [0.0, 12.5])
def test_turnaround_windows_repeat_with_the_period_after_the_prefix(transition):
    e = entry(1000.0, transition)
    loop_start = 1000.0 + transition
    for k in range(3):
        start = loop_start + 70.0 + k * PERIOD
        assert turnaround_window(e, start) == (k, pytest.approx(start), pytest.approx(start + 30))
        assert turnaround_window(e, start + 29.9)[0] == k
        assert turnaround_window(e, start + 30.0) is None
        assert turnaround_window(e, start - 0.1) is None
        assert next_turnaround(e, start - 50.0) == pytest.approx(start)
    assert turnaround_window(e, loop_start - 1.0) is None  # the prefix has no window
    assert next_turnaround(e, 0.0) == pytest.approx(loop_start + 70.0)


def test_shifted_moves_every_trajectory_and_keeps_the_arrival_order():
    schedule = Schedule().with_trajectory(entry(0.0)).with_trajectory(entry(50.0))
    moved = shifted(schedule, 7.5)
    assert [e.start_time for e in moved.entries] == [7.5, 57.5]
    assert [e.sequence for e in moved.entries] == [1, 2] and moved.arrivals == 2
    t = 123.0
    assert moved.state(t + 7.5).position == pytest.approx(schedule.state(t).position)


def test_a_late_take_off_rejoins_at_the_end_of_the_turnaround():
    flight = SortieFlight(SortieConfig(rejoin_margin_s=3.0))
    e = entry(0.0)
    schedule = Schedule().with_trajectory(e)
    flight._mission, flight._window_end, flight._rejoin = MISSION, 100.0, True
    # on time: 5 m from the hover point at 5 m/s + 3 s margin, at 90 s: ready at 94 s
    same = flight.rejoin_schedule(schedule, 90.0, np.array([0.0, 0.0, 5.0]), 5.0)
    assert same is schedule and flight.shift == 0.0
    # late: at 110 s, ready at 114 s: everything moves 14 s later
    flight._rejoin = True
    late = flight.rejoin_schedule(schedule, 110.0, np.array([0.0, 0.0, 5.0]), 5.0)
    assert late.entries[0].start_time == pytest.approx(14.0) and flight.shift == 14.0
    window = turnaround_window(late.entries[0], 113.9)
    assert window is not None and window[2] == pytest.approx(114.0)
    # only once per take-off
    assert flight.rejoin_schedule(late, 200.0, np.zeros(3), 5.0) is late


def test_the_simulated_battery_drains_by_its_law_swaps_and_fails_safe_once():
    model = BatteryModel(capacity_mah=500.0, hover_current=15.0, speed_coefficient=0.01,
                         swap_after_s=8.0, low_mah=50.0)
    battery = SimulatedBattery(model)
    dt = 0.005
    for _ in range(int(round(60.0 / dt))):  # 60 s at 4 m/s: 15 (1 + 0.16) A
        assert not battery.step(dt, armed=True, flying=True, on_ground=False, speed=4.0)
    assert battery.used_mah == pytest.approx(15.0 * 1.16 * 60.0 / 3.6, rel=1e-9)
    assert model.endurance_s(4.0) == pytest.approx(500.0 * 3.6 / (15.0 * 1.16))
    volts = battery.voltage
    expected = 10.5 + 2.1 * battery.remaining - 17.4 * 0.02
    assert volts == pytest.approx(expected)
    fired = [battery.step(dt, armed=True, flying=True, on_ground=False, speed=4.0)
             for _ in range(int(round(50.0 / dt)))]
    assert sum(fired) == 1 and battery.left_mah < 50.0  # once, below the threshold
    when = fired.index(True) * dt + 60.0
    assert when == pytest.approx((500.0 - 50.0) * 3.6 / (15.0 * 1.16), abs=2 * dt)
    # landed and disarmed: a full battery after 8 s, not before
    for _ in range(int(round(7.9 / dt))):
        battery.step(dt, armed=False, flying=False, on_ground=True, speed=0.0)
    assert battery.swaps == 0
    for _ in range(int(round(0.2 / dt))):
        battery.step(dt, armed=False, flying=False, on_ground=True, speed=0.0)
    assert battery.swaps == 1 and battery.remaining == 1.0 and not battery.failsafe
    assert math.isclose(battery.current, 0.0)
