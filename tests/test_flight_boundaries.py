"""The flight state machine's safety timeouts one tick before and after, on both autopilots.

Same stand-in vehicle and stepping harness as test_mavlink_flight.py (time is an argument, no
I/O): the position gap ridden out up to ``state_timeout`` and not a tick longer, a stale
trajectory held and rejoined, the link lost and back, a pilot's mode change, the on-exit
timeout, a replan that arrives after its switch time. (Kept apart from test_mavlink_flight.py,
which the flight module's current changes touch.)
"""

from __future__ import annotations

import numpy as np
import pytest
from test_mavlink_flight import DT, Run, StandIn, phase_is, square_loop

from ftop_core.mavlink.autopilot import ARDUPILOT, PX4

FLAVOURS = pytest.mark.parametrize("flavour", [ARDUPILOT, PX4], ids=["ardupilot", "px4"])


def tracking(flavour, **config) -> Run:
    run = Run(StandIn(flavour), square_loop(), auto_start=True, **config)
    run.until(phase_is("tracking"), 120.0, "tracking")
    return run


@FLAVOURS
def test_a_position_gap_of_exactly_the_timeout_is_ridden_out_a_bit_more_is_not(flavour):
    run = tracking(flavour, state_timeout=1.0)
    for age in (1.0 - DT, 1.0):
        run.vehicle.position_age = age
        step = run.step(fresh=False)
        assert step.setpoint is not None and step.status.phase == "tracking", age
    run.vehicle.position_age = 1.0 + 1e-9
    step = run.step(fresh=False)
    assert step.setpoint is None and step.status.phase == "waiting"
    assert step.status.message == "waiting for a fresh vehicle state"
    # fresh again: joined again from where the vehicle is, never a jump onto the trajectory
    run.vehicle.position_age = 0.0
    step = run.step()
    assert step.status.phase == "joining"
    assert np.linalg.norm(step.setpoint.position - run.vehicle.position) < 1e-6


@FLAVOURS
def test_a_stale_position_is_not_ridden_out_before_flying(flavour):
    run = Run(StandIn(flavour), square_loop(), auto_start=True)
    run.vehicle.position_age = 0.1
    run.for_seconds(2.0, fresh=False)
    assert not run.commands() and not run.setpoints()
    assert run.steps[-1][1].status.phase == "waiting"
    assert run.steps[-1][1].status.message == "waiting for a fresh vehicle state"


@FLAVOURS
def test_the_first_stale_tick_holds_and_the_first_fresh_one_rejoins(flavour):
    run = tracking(flavour)
    run.stale = True
    step = run.step()
    assert step.status.phase == "holding"
    assert step.status.message == "holding position: the trajectory is stale"
    assert step.setpoint is not None  # braking from the setpoint, never silence
    run.for_seconds(3.0)
    assert all(s.status.phase == "holding" for _, s in run.steps[-10:])
    run.stale = False
    step = run.step()
    assert step.status.phase == "joining" and step.approach is not None


@FLAVOURS
def test_the_first_tick_without_the_link_sends_nothing(flavour):
    run = tracking(flavour)
    run.vehicle.link = False
    step = run.step()
    assert step.setpoint is None and not step.commands
    assert step.status.phase == "waiting"
    assert step.status.message == "MAVLink link lost (phase was tracking); reconnecting"
    step = run.step()
    assert step.status.message == "MAVLink link lost (phase was waiting); reconnecting"
    run.vehicle.link, run.vehicle.session = True, 2
    assert run.step(fresh=False).setpoint is None  # back, but no position newer than that
    step = run.step()
    assert step.status.phase == "joining" and step.setpoint is not None


@FLAVOURS
def test_the_first_tick_of_a_pilots_mode_stops_commanding(flavour):
    run = tracking(flavour)
    run.vehicle.custom_mode = 5 if flavour is ARDUPILOT else (3 << 16) | (4 << 24)  # LOITER
    step = run.step()
    assert step.status.phase == "pilot" and not step.commands
    assert step.setpoint is None or flavour is PX4  # PX4's idle stream, not the trajectory
    if step.setpoint is not None:
        assert np.allclose(step.setpoint.velocity, 0.0)
        assert np.allclose(step.setpoint.position, run.vehicle.position)
    assert "not by ftop" in step.status.message


@FLAVOURS
def test_a_disarmed_vehicle_is_no_longer_commanded(flavour):
    run = tracking(flavour)
    run.vehicle.armed = False
    step = run.step()
    assert step.status.phase != "tracking" and not step.commands
    assert step.setpoint is None or np.allclose(step.setpoint.velocity, 0.0)


def test_the_exit_is_given_up_one_tick_after_its_timeout():
    run = tracking(ARDUPILOT, exit_timeout=2.0)
    run.controller.request_exit("land")
    refused = []
    run.vehicle.command = lambda now, command: refused.append(now) or 4  # LAND refused
    run.until(lambda s: s.status.phase == "exiting", 1.0, "exiting")
    started = run.now - DT  # the step that began the exit
    while run.now < started + 2.0 - DT / 2:  # up to one tick before the timeout
        run.step()
        assert not run.controller.exit_status().done, run.now
    run.step()  # at the timeout (float times: either side of it)
    run.step()  # one tick after
    status = run.controller.exit_status()
    assert status.done and not status.confirmed
    assert status.message == "on_exit land: not confirmed within 2 s"
    # LAND requested at once, then every retry_s (2 s)
    assert refused == [pytest.approx(started), pytest.approx(started + 2.0)]


@pytest.mark.parametrize("late, phase", [(-0.001, "tracking"), (0.001, "joining")])
def test_a_replan_late_by_two_periods_is_switched_to_a_later_one_is_joined(late, phase):
    """A replan received 1 ms before or after two setpoint periods past its start.

    The same loop again from a multiple of its period: it continues the flown one.
    """
    run = tracking(ARDUPILOT)
    period = square_loop().period
    start = period * (1 + run.now // period)
    run.for_seconds(start - run.now - DT / 2)
    run.now = round(start + 2.0 * DT + late, 10)
    run.add(square_loop(), start=start, trajectory_id=2)
    step = run.step()
    assert step.status.phase == phase
    if phase == "tracking":
        assert step.status.message == "tracking trajectory 2"


GIVE_UPS = pytest.mark.parametrize("vehicle, config, reason", [
    (dict(), dict(max_mode_requests=2), "GUIDED not taken after 2 requests"),
    (dict(arm_rejections=100), dict(max_arm_requests=3), "arming refused 3 times"),
    (dict(takeoff_fails=100), dict(max_takeoff_attempts=2), "take-off failed 2 times"),
], ids=["mode", "arm", "takeoff"])


def giving_up(vehicle, config):
    stand_in = StandIn(ARDUPILOT, **vehicle)
    if "max_mode_requests" in config:  # GUIDED accepted but never taken
        def ignore_mode(now, command, original=stand_in.command):
            if command.command != 176:
                return original(now, command)
            stand_in.commands.append((now, command.command, command.params))
            return 0
        stand_in.command = ignore_mode
    run = Run(stand_in, square_loop(), auto_start=True, **config)
    step = run.until(lambda s: "gave up" in s.status.message, 120.0, "giving up")
    return run, step


@GIVE_UPS
def test_auto_start_gives_up_at_its_last_attempt(vehicle, config, reason):
    run, step = giving_up(vehicle, config)
    assert step.status.phase == "waiting"
    assert step.status.message == step.status.last_error == f"auto_start gave up: {reason}"
    command = {"mode": 176, "arm": 400, "takeoff": 22}[
        "mode" if "max_mode_requests" in config else
        "arm" if "max_arm_requests" in config else "takeoff"]
    attempts = next(iter(config.values()))
    assert len(run.commands(command)) == attempts


@GIVE_UPS
def test_auto_start_stays_given_up(vehicle, config, reason):
    run, _ = giving_up(vehicle, config)
    given_up = run.now
    run.for_seconds(10.0)
    assert not run.commands(since=given_up)


class EchoingStandIn(StandIn):
    """The stand-in that also echoes the last setpoint (POSITION_TARGET_LOCAL_NED)."""

    def __init__(self, *args, echo_offset=(0.0, 0.0, 0.0), **kwargs):
        super().__init__(*args, **kwargs)
        self.target = None
        self.echo_offset = np.array(echo_offset)

    def step(self, now, setpoint):
        super().step(now, setpoint)
        if setpoint is not None:
            from ftop_core.mavlink.setpoint import to_ned

            self.target = (to_ned(setpoint).type_mask, setpoint.position + self.echo_offset)

    def view(self, fresh=True):
        view = super().view(fresh)
        if view is None or self.target is None:
            return view
        from dataclasses import replace

        return replace(view, target_type_mask=self.target[0], target_position=self.target[1])


@pytest.mark.parametrize("offset, confirmed", [((0.049, 0.0, 0.0), True),
                                               ((0.0, 0.051, 0.0), False)])
def test_an_exit_hold_is_confirmed_by_a_position_only_echo_within_5_cm(offset, confirmed):
    run = Run(EchoingStandIn(ARDUPILOT, echo_offset=offset), square_loop(), auto_start=True,
              exit_timeout=30.0)
    run.until(phase_is("tracking"), 120.0, "tracking")
    run.controller.request_exit("hold")
    step = run.step()
    assert step.status.phase == "exiting"
    assert step.setpoint is not None and not step.setpoint.position_only  # braking first
    run.for_seconds(10.0)
    status = run.controller.exit_status()
    last = run.setpoints()[-1][1]
    assert last.position_only and np.allclose(last.velocity, 0.0)
    assert status.done is confirmed and status.confirmed is confirmed
    if confirmed:
        stop = np.round(last.position, 2).tolist()
        assert status.message == ("on_exit hold: the vehicle took a position-only target at "
                                  f"{stop} (POSITION_TARGET_LOCAL_NED echo)")
        assert not run.controller._commanding
    else:
        assert run.steps[-1][1].status.message.startswith("on exit: holding at [")


@FLAVOURS
def test_an_exit_land_is_requested_at_once_and_confirmed_by_the_mode(flavour):
    run = tracking(flavour)
    run.controller.request_exit("land")
    step = run.step()
    assert [c.command for c in step.commands] == [176]  # DO_SET_MODE at the first exit tick
    assert step.setpoint is not None and not step.setpoint.position_only
    name = "LAND" if flavour is ARDUPILOT else "AUTO.LAND"
    assert step.status.message == f"on exit: switching to {name}"
    run.step()
    status = run.controller.exit_status()
    assert status.done and status.confirmed
    assert status.message == f"on_exit land: the vehicle is in {name} (HEARTBEAT)"


@FLAVOURS
def test_an_exit_when_the_vehicle_is_not_ours_does_nothing(flavour):
    run = tracking(flavour)
    run.vehicle.custom_mode = 5 if flavour is ARDUPILOT else (3 << 16) | (4 << 24)
    run.step()  # the pilot took over
    run.controller.request_exit("land")
    step = run.step()
    assert not step.commands
    status = run.controller.exit_status()
    assert status.done and status.confirmed
    assert status.message == ("on_exit land: nothing to do (phase pilot; the vehicle is not "
                              "under ftop's control)")


def test_the_link_lost_during_an_exit_is_an_unconfirmed_exit():
    run = tracking(ARDUPILOT)
    run.controller.request_exit("hold")
    run.step()
    run.vehicle.link = False
    step = run.step()
    status = run.controller.exit_status()
    assert status.done and not status.confirmed
    assert status.message == "on_exit hold: not confirmed: the link is down"
    assert step.status.phase == "exiting"  # the exit is not forgotten while the link is down
    assert step.status.message == "MAVLink link lost (phase was exiting); reconnecting"


def test_the_link_lost_while_a_pilot_flies_keeps_the_pilot_phase():
    run = tracking(ARDUPILOT)
    run.vehicle.custom_mode = 5
    run.step()
    run.vehicle.link = False
    step = run.step()
    assert step.status.phase == "pilot"
    assert step.status.message == "MAVLink link lost (phase was pilot); reconnecting"


def test_no_position_yet_is_named_and_a_bad_exit_action_is_refused():
    run = Run(StandIn(ARDUPILOT), square_loop(), auto_start=True)
    original = run.vehicle.view

    def without_position(fresh=True):
        from dataclasses import replace

        return replace(original(fresh), position=None, velocity=None)

    run.vehicle.view = without_position
    step = run.step()
    assert step.status.phase == "waiting"
    assert step.status.message == "waiting for a position estimate (LOCAL_POSITION_NED)"
    with pytest.raises(ValueError, match="^on_exit must be hold or land, got 'rtl'$"):
        run.controller.request_exit("rtl")


def test_a_refusal_while_flying_holds_and_says_why():
    run = tracking(ARDUPILOT)
    run.add(square_loop(speed=12.0, side=60.0), trajectory_id=2)
    step = run.step()
    assert step.status.phase == "refused"
    (violation,) = step.status.refused
    assert step.status.message == "holding: refused: " + violation.describe()
    assert step.status.last_error == "trajectory 2 refused: " + violation.describe()
    assert step.setpoint is not None  # braking from the setpoint it was flying


@FLAVOURS
def test_an_airborne_vehicle_handed_over_without_a_trajectory_holds(flavour):
    vehicle = StandIn(flavour)
    vehicle.position[2] = 10.0
    vehicle.armed = True
    vehicle.custom_mode = flavour.guided_mode
    run = Run(vehicle, None, auto_start=False)
    step = run.until(lambda s: s.status.phase == "holding", 2.0, "holding")
    assert step.status.message == "holding position: no trajectory to fly"
    assert np.allclose(step.setpoint.position, [0.0, 0.0, 10.0])
    run.controller.request_exit("hold")
    run.vehicle.link = False
    run.step()
    status = run.controller.exit_status()
    assert status.done and not status.confirmed
    assert status.message == "on_exit hold: not confirmed: the link is down"


def test_an_exit_with_the_link_down_and_nothing_commanded_is_nothing_to_do():
    run = Run(StandIn(ARDUPILOT), square_loop(), auto_start=False)
    run.vehicle.link = False
    run.controller.request_exit("land")
    run.step()
    status = run.controller.exit_status()
    assert status.done and status.confirmed
    assert status.message == ("on_exit land: nothing to do (the link is down; the vehicle is "
                              "not under ftop's control)")


def test_no_vehicle_state_during_an_exit_is_an_unconfirmed_exit():
    run = tracking(ARDUPILOT)
    run.controller.request_exit("hold")
    run.step()
    run.vehicle.position_age = 5.0  # beyond state_timeout: no vehicle state
    run.step(fresh=False)
    status = run.controller.exit_status()
    assert status.done and not status.confirmed
    assert status.message == "on_exit hold: not confirmed: no vehicle state"


@FLAVOURS
def test_no_vehicle_state_keeps_a_pilot_or_a_take_off_in_its_phase(flavour):
    run = tracking(flavour)
    run.vehicle.custom_mode = 5 if flavour is ARDUPILOT else (3 << 16) | (4 << 24)
    run.step()
    run.vehicle.position_age = 5.0
    step = run.step(fresh=False)
    assert step.status.phase == "pilot"
    assert step.status.message == "waiting for a fresh vehicle state"
    climbing = Run(StandIn(flavour), square_loop(), auto_start=True)
    climbing.until(lambda s: s.status.phase == "taking_off" and climbing.vehicle.armed, 60.0,
                   "armed")
    climbing.vehicle.position_age = 5.0
    step = climbing.step(fresh=False)
    assert step.status.phase == "taking_off"
    assert step.status.message == "waiting for a fresh vehicle state"
