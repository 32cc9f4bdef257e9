"""The flight state machine, driven step by step with time as an argument (no I/O, no clock).

The vehicle here is a small kinematic stand-in written for these tests: it answers commands the
way the reference (shared/reference/mavlink-autopilots.md) and the SITL runs describe (GUIDED
reverted before "ready", NAV_TAKEOFF after arming, PX4 refusing OFFBOARD without a setpoint
stream, auto-disarm after a failed take-off) and follows accepted setpoints exactly. Each test
checks one rule of the start-up or safety behaviour.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ftop_core.mavlink.autopilot import ARDUPILOT, PX4
from ftop_core.mavlink.connection import CommandResult
from ftop_core.mavlink.flight import (
    ApproachOutcome,
    FlightConfig,
    FlightController,
    Observation,
    VehicleView,
)
from ftop_core.mavlink.manoeuvres import plan_approach
from ftop_core.mavlink.protocol import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_TAKEOFF,
    px4_custom_mode,
)
from ftop_core.mavlink.schedule import ScheduledTrajectory
from ftop_core.planning.region import Limits
from ftop_core.planning.trajectory import LineSegment, Trajectory
from ftop_core.planning.transition import PrefixedTrajectory, plan_transition

DT = 0.05
PARAMETERS = {
    "ardupilot": {"WP_SPD": 10.0, "WP_ACC": 2.5, "ATC_ANGLE_MAX": 30.0, "PSC_JERK_NE": 5.0,
                  "WPNAV_SPEED": None, "WPNAV_ACCEL": None, "ANGLE_MAX": None,
                  "PSC_JERK_XY": None},
    "px4": {"MPC_XY_VEL_MAX": 12.0, "MPC_ACC_HOR_MAX": 5.0, "MPC_TILTMAX_AIR": 45.0,
            "MPC_JERK_MAX": 8.0},
}


def square_loop(speed: float = 2.0, side: float = 20.0, altitude: float = 10.0) -> Trajectory:
    """A square flown at constant speed.

    Lines only; the corners are velocity jumps, which do not matter to this vehicle.
    """
    corners = np.array([[0, 0], [side, 0], [side, side], [0, side]], dtype=float)
    duration = side / speed
    segments = []
    for k in range(4):
        start, end = corners[k], corners[(k + 1) % 4]
        velocity = (end - start) / duration
        segments.append(LineSegment(k * duration, duration, np.array([*start, altitude]),
                                    np.array([*velocity, 0.0])))
    return Trajectory(period=4 * duration, segments=tuple(segments))


class StandIn:
    """Kinematic vehicle answering like ArduCopter or PX4 (see the module docstring)."""

    def __init__(self, flavour, *, ready_at: float = 0.0, revert_at: float | None = None,
                 takeoff_fails: int = 0, arm_rejections: int = 0):
        self.flavour = flavour
        self.position = np.zeros(3)
        self.velocity = np.zeros(3)
        self.initial_mode = 0 if flavour is ARDUPILOT else px4_custom_mode(4, 3)
        self.custom_mode = self.initial_mode
        self.armed = False
        self.climb_to: float | None = None
        self.ready_at = ready_at
        self.revert_at = revert_at
        self.takeoff_fails = takeoff_fails
        self.arm_rejections = arm_rejections
        self.disarm_at: float | None = None
        self.stream: list[float] = []  # times of setpoints received
        self.commands: list[tuple[float, int, tuple]] = []
        self.link = True
        self.session = 1
        self.position_age = 0.0

    def airborne(self) -> bool:
        return self.position[2] > 0.5

    def view(self, fresh: bool = True) -> VehicleView | None:
        if not self.link:
            return None
        return VehicleView(
            autopilot=self.flavour.heartbeat_autopilot, custom_mode=self.custom_mode,
            armed=self.armed, landed_state=2 if self.airborne() else 1,
            position=self.position.copy(), velocity=self.velocity.copy(),
            position_age=self.position_age,
            fresh=fresh, yaw=0.0, session=self.session,
        )

    def command(self, now, command) -> int:
        self.commands.append((now, command.command, command.params))
        if command.command == MAV_CMD_DO_SET_MODE:
            mode = int(command.params[1]) if self.flavour is ARDUPILOT else px4_custom_mode(
                int(command.params[1]), int(command.params[2]))
            if self.flavour is PX4 and px4_custom_mode(6) == mode and not self._streamed(now):
                return 4  # MAV_RESULT_FAILED: no setpoint stream
            self.custom_mode = mode
            return 0
        if command.command == MAV_CMD_COMPONENT_ARM_DISARM:
            if now < self.ready_at or self.arm_rejections > 0:
                self.arm_rejections -= 1
                return 1
            self.armed = True
            return 0
        if command.command == MAV_CMD_NAV_TAKEOFF:
            if self.takeoff_fails > 0:
                self.takeoff_fails -= 1
                self.disarm_at = now + 3.0  # auto-disarm a few seconds later
                return 4
            self.climb_to = command.params[6]
            return 0
        return 3

    def _streamed(self, now) -> bool:
        recent = [t for t in self.stream if t > now - 1.2]
        return len(recent) >= 3 and now - recent[0] > 1.0

    def step(self, now, setpoint) -> None:
        if self.revert_at is not None and now >= self.revert_at:
            self.custom_mode, self.revert_at = self.initial_mode, None  # "ready": reverted
        if self.disarm_at is not None and now >= self.disarm_at:
            self.armed, self.disarm_at = False, None
        if setpoint is not None:
            self.stream.append(now)
        guided = self.flavour.is_guided(self.custom_mode)
        if self.climb_to is not None and self.armed and guided:
            self.position[2] = min(self.climb_to, self.position[2] + 2.0 * DT)
            self.velocity = np.array([0.0, 0.0, 2.0 if self.position[2] < self.climb_to else 0])
            if self.position[2] >= self.climb_to:
                self.climb_to = None
        elif setpoint is not None and guided and self.armed:
            self.velocity = (setpoint.position - self.position) / DT
            self.position = setpoint.position.copy()


class Run:
    """Steps a controller and a stand-in together, recording what the controller did."""

    def __init__(self, vehicle: StandIn, trajectory: Trajectory | None = None, **config):
        self.vehicle = vehicle
        self.controller = FlightController(FlightConfig(**config))
        self.now = 0.0
        self.pending_results: list[CommandResult] = []
        self.pending_approaches: list[ApproachOutcome] = []
        self.pending_trajectories = []
        self.parameters = None
        self.steps = []
        self.positions = []
        self.stale = False
        if trajectory is not None:
            self.add(trajectory)

    def add(self, trajectory, start=None, declared=None, trajectory_id=None):
        declared = declared or Limits(5.0, 2.0)
        if not isinstance(trajectory, PrefixedTrajectory):
            trajectory = PrefixedTrajectory(loop=trajectory)
        entry = ScheduledTrajectory.create(
            trajectory_id or len(self.pending_trajectories) + 1,
            self.now if start is None else start, trajectory,
            declared=declared, received_time=self.now)
        self.pending_trajectories.append(entry)

    def step(self, fresh: bool = True):
        self.positions.append((self.now, self.vehicle.position.copy()))
        observation = Observation(
            now=self.now, vehicle=self.vehicle.view(fresh), command_results=self.pending_results,
            parameters=self.parameters, approaches=self.pending_approaches,
            trajectories=self.pending_trajectories, stale=self.stale,
        )
        self.pending_results, self.pending_approaches, self.pending_trajectories = [], [], []
        self.parameters = None
        step = self.controller.update(observation)
        if step.read_parameters:
            names = step.read_parameters
            self.parameters = {n: PARAMETERS[self.vehicle.flavour.name].get(n) for n in names}
        for command in step.commands:
            result = self.vehicle.command(self.now, command)
            self.pending_results.append(CommandResult(command.command, result, 1, self.now, 0))
        if step.approach is not None:
            request = step.approach
            approach = plan_approach(request.start, request.start_time, request.reference,
                                     request.limits,
                                     vertical_speed_max=request.vertical_speed_max,
                                     min_duration=request.min_duration)
            self.pending_approaches.append(ApproachOutcome(request.request_id, approach))
        self.vehicle.step(self.now, step.setpoint)
        self.steps.append((self.now, step))
        self.now = round(self.now + DT, 10)
        return step

    def until(self, predicate, timeout: float, what: str, **kwargs):
        end = self.now + timeout
        while self.now < end:
            step = self.step(**kwargs)
            if predicate(step):
                return step
        last = self.steps[-1][1].status
        raise AssertionError(f"{what} not reached in {timeout} s: {last.phase}: {last.message}"
                             f" ({last.last_error})")

    def for_seconds(self, seconds: float, **kwargs):
        end = self.now + seconds
        while self.now < end:
            self.step(**kwargs)

    def vehicle_position_at(self, t: float) -> np.ndarray:
        """The stand-in's position as the controller saw it at the first step at or after t."""
        return next(p for time, p in self.positions if time >= t - 1e-9)

    def commands(self, command=None, since=0.0):
        return [c for c in self.vehicle.commands if c[0] >= since and (
            command is None or c[1] == command)]

    def setpoints(self, since=0.0):
        return [(t, s.setpoint) for t, s in self.steps if t >= since and s.setpoint is not None]


def phase_is(name):
    return lambda step: step.status.phase == name


def max_speed(setpoints) -> float:
    """Largest speed implied by consecutive setpoint positions."""
    speeds = [np.linalg.norm(b.position - a.position) / (tb - ta)
              for (ta, a), (tb, b) in zip(setpoints, setpoints[1:], strict=False)]
    return max(speeds, default=0.0)


# --------------------------------------------------------------------------------- ArduPilot


def test_ardupilot_auto_start_mode_arm_takeoff_then_join_without_a_jump():
    run = Run(StandIn(ARDUPILOT), square_loop(), auto_start=True, takeoff_altitude=10.0)
    run.until(phase_is("tracking"), 120.0, "tracking")
    sequence = [c[1] for c in run.commands()]
    assert sequence[:3] == [MAV_CMD_DO_SET_MODE, MAV_CMD_COMPONENT_ARM_DISARM,
                            MAV_CMD_NAV_TAKEOFF]
    assert run.commands(MAV_CMD_NAV_TAKEOFF)[0][2][6] == 10.0
    armed_at = run.commands(MAV_CMD_COMPONENT_ARM_DISARM)[0][0]
    assert run.commands(MAV_CMD_NAV_TAKEOFF)[0][0] - armed_at <= 2 * DT  # within the delay
    # no setpoint during the ArduPilot take-off (it would cancel NAV_TAKEOFF)
    takeoff_at = run.commands(MAV_CMD_NAV_TAKEOFF)[0][0]
    joined = next(t for t, s in run.steps if s.status.phase == "joining")
    assert not run.setpoints(since=takeoff_at)[0][0] < joined
    # from the hover point onto the moving trajectory: never faster than its v_max
    assert max_speed(run.setpoints()) <= 5.0 * 1.001
    first = run.setpoints()[0][1]  # the join begins at the measured hover state
    assert np.linalg.norm(first.position - np.array([0.0, 0.0, 10.0])) < 0.05
    assert np.linalg.norm(first.velocity) < 0.5


def test_guided_reverted_before_ready_is_requested_again_and_arming_waits_for_it():
    run = Run(StandIn(ARDUPILOT, revert_at=0.8), square_loop(), auto_start=True)
    run.until(phase_is("tracking"), 120.0, "tracking")
    modes = run.commands(MAV_CMD_DO_SET_MODE)
    assert len(modes) == 2 and modes[1][0] > 0.8
    assert run.commands(MAV_CMD_COMPONENT_ARM_DISARM)[0][0] > modes[1][0]


def test_failed_takeoff_waits_for_the_auto_disarm_and_starts_again():
    run = Run(StandIn(ARDUPILOT, takeoff_fails=1), square_loop(), auto_start=True)
    run.until(phase_is("tracking"), 120.0, "tracking")
    takeoffs = run.commands(MAV_CMD_NAV_TAKEOFF)
    arms = run.commands(MAV_CMD_COMPONENT_ARM_DISARM)
    assert len(takeoffs) == 2 and len(arms) == 2
    assert arms[1][0] > takeoffs[0][0] + 3.0  # after the vehicle disarmed by itself
    assert "NAV_TAKEOFF: FAILED" in {s.status.last_command for _, s in run.steps}


def test_arming_is_retried_while_refused():
    run = Run(StandIn(ARDUPILOT, arm_rejections=3), square_loop(), auto_start=True)
    run.until(phase_is("tracking"), 120.0, "tracking")
    assert len(run.commands(MAV_CMD_COMPONENT_ARM_DISARM)) == 4


def test_pilot_mode_change_stops_commanding_and_the_mode_is_never_requested_again():
    run = Run(StandIn(ARDUPILOT), square_loop(), auto_start=True)
    run.until(phase_is("tracking"), 120.0, "tracking")
    run.for_seconds(2.0)
    switched = run.now
    run.vehicle.custom_mode = 5  # LOITER, by a pilot
    step = run.step()
    assert step.status.phase == "pilot" and step.setpoint is None
    assert "LOITER" in step.status.message
    run.for_seconds(30.0)
    assert not run.commands(since=switched)
    assert not run.setpoints(since=switched)
    # the pilot hands control back by selecting GUIDED: joined from where it is, no command
    run.vehicle.custom_mode = 4
    back = run.now
    run.until(phase_is("tracking"), 60.0, "tracking again")
    assert not run.commands(since=switched)
    first = run.setpoints(since=back)[0][1]
    assert np.linalg.norm(first.position - run.vehicle_position_at(back)) < 1e-6
    assert max_speed(run.setpoints(since=back)) <= 5.0 * 1.001


def test_without_auto_start_nothing_is_commanded_until_someone_else_flies_it():
    run = Run(StandIn(ARDUPILOT), square_loop(), auto_start=False)
    run.for_seconds(20.0)
    assert not run.commands() and not run.setpoints()
    assert run.steps[-1][1].status.phase == "waiting"
    assert "auto_start is off" in run.steps[-1][1].status.message
    # someone else: GUIDED, armed, airborne at 8 m
    run.vehicle.custom_mode, run.vehicle.armed = 4, True
    run.vehicle.position = np.array([3.0, -2.0, 8.0])
    run.until(phase_is("tracking"), 60.0, "tracking")
    assert not run.commands()
    first = run.setpoints()[0][1]
    assert np.linalg.norm(first.position - np.array([3.0, -2.0, 8.0])) < 1e-6
    setpoints = run.setpoints()
    climb = max(abs(b.position[2] - a.position[2]) / DT
                for (_, a), (_, b) in zip(setpoints, setpoints[1:], strict=False))
    assert climb <= 1.0 * 1.001  # the approach's vertical speed bound


# --------------------------------------------------------------------------------------- PX4


def test_px4_offboard_is_requested_only_after_more_than_a_second_of_setpoints():
    run = Run(StandIn(PX4, ready_at=4.0), square_loop(), auto_start=True)
    run.until(phase_is("tracking"), 120.0, "tracking")
    mode_at = run.commands(MAV_CMD_DO_SET_MODE)[0][0]
    stream = [t for t, _ in run.setpoints() if t < mode_at]
    assert mode_at - stream[0] > 1.0
    assert max(np.diff(stream)) <= 0.5  # >= 2 Hz all along
    assert len(run.commands(MAV_CMD_DO_SET_MODE)) == 1
    assert len(run.commands(MAV_CMD_COMPONENT_ARM_DISARM)) > 1  # rejected until ready
    assert not run.commands(MAV_CMD_NAV_TAKEOFF)  # PX4 climbs with setpoints
    setpoints = run.setpoints()
    assert max(abs(b.position[2] - a.position[2]) / DT
               for (_, a), (_, b) in zip(setpoints, setpoints[1:], strict=False)) <= 1.001


def test_px4_failsafe_mode_change_is_a_pilot_take_over():
    run = Run(StandIn(PX4), square_loop(), auto_start=True)
    run.until(phase_is("tracking"), 120.0, "tracking")
    since = run.now
    run.vehicle.custom_mode = px4_custom_mode(3)  # POSCTL
    run.for_seconds(10.0)
    assert run.steps[-1][1].status.phase == "pilot"
    assert not run.commands(since=since)
    # PX4 only accepts OFFBOARD with a stream: the pilot can hand back, the stream holds still
    held = [s.position for _, s in run.setpoints(since=since + DT)]
    assert held and all(np.allclose(p, held[0]) for p in held)


# ------------------------------------------------------------------------------------ safety


def tracking_run(flavour=ARDUPILOT, **config):
    run = Run(StandIn(flavour), square_loop(), auto_start=True, **config)
    run.until(phase_is("tracking"), 120.0, "tracking")
    return run


def test_link_loss_stops_setpoints_and_resumes_only_from_a_fresh_state():
    run = tracking_run()
    run.vehicle.link = False
    lost = run.now
    run.for_seconds(3.0)
    assert not run.setpoints(since=lost)
    assert run.steps[-1][1].status.phase == "waiting" and not run.steps[-1][1].status.link_up
    run.vehicle.link, run.vehicle.session = True, 2
    run.vehicle.position = run.vehicle.position + np.array([2.0, 0.0, 0.0])  # it drifted
    back = run.now
    run.for_seconds(1.0, fresh=False)
    assert not run.setpoints(since=back)
    run.until(phase_is("joining"), 1.0, "joining")
    first = run.setpoints(since=back)[0][1]
    assert np.linalg.norm(first.position - run.vehicle_position_at(back + 1.0)) < 1e-6
    run.until(phase_is("tracking"), 60.0, "tracking again")


def test_stale_trajectory_holds_and_fresh_again_rejoins():
    run = tracking_run()
    run.stale = True
    run.until(phase_is("holding"), 1.0, "holding")
    assert "stale" in run.steps[-1][1].status.message
    run.for_seconds(5.0)
    last = run.setpoints()[-1][1]
    assert np.allclose(last.velocity, 0.0) and np.allclose(last.acceleration, 0.0)
    before = run.setpoints()[-1][1].position
    run.stale = False
    run.until(phase_is("tracking"), 60.0, "tracking again")
    assert np.linalg.norm(run.setpoints()[-1][1].position - before) > 0.0


def test_trajectory_beyond_the_vehicle_limits_is_refused_naming_the_limit():
    run = tracking_run()
    run.add(square_loop(speed=12.0, side=60.0), declared=Limits(12.0, 2.0))
    step = run.until(phase_is("refused"), 1.0, "refused")
    assert [v.quantity for v in step.status.refused] == ["speed"]
    violation = step.status.refused[0]
    assert violation.trajectory_value == pytest.approx(12.0)
    assert violation.vehicle_limit == pytest.approx(10.0)
    assert "WP_SPD" in step.status.last_error and "by 2.000 m/s" in step.status.last_error
    run.for_seconds(10.0)
    assert run.steps[-1][1].status.phase == "refused"
    assert np.allclose(run.setpoints()[-1][1].velocity, 0.0)  # holding


def test_warn_flies_beyond_the_limits_with_a_warning():
    run = Run(StandIn(ARDUPILOT), square_loop(speed=11.0, side=60.0), auto_start=True,
              limits_check="warn")
    step = run.until(phase_is("tracking"), 120.0, "tracking")
    assert [v.quantity for v in step.status.warnings] == ["speed"]
    assert "beyond the autopilot's limits" in step.status.message


def test_replan_switches_exactly_at_its_start():
    run = tracking_run()
    flown = run.controller._flown  # the trajectory being tracked (entry 1)
    switch = run.now + 1.0
    # a replanned trajectory as the planner makes it: a transition from the flown state at the
    # switch onto a new loop (real SOCP), starting exactly then
    new_loop = square_loop(speed=2.0, side=20.0, altitude=12.0)
    transition = plan_transition(flown.state(switch), new_loop, Limits(5.0, 2.0))
    run.add(transition.trajectory, start=switch, trajectory_id=2)
    run.for_seconds(2.0)
    before = [(t, s) for t, s in run.setpoints() if t < switch]
    after = [(t, s) for t, s in run.setpoints() if t >= switch]
    assert after[0][0] == pytest.approx(switch)
    assert run.steps[-1][1].status.phase == "tracking"
    assert run.steps[-1][1].status.trajectory_id == 2
    # the first setpoint of the new trajectory is its start, which is the old one's state there
    start = transition.trajectory.sample(0.0)
    assert np.allclose(after[0][1].position, start.position[0])
    assert np.allclose(after[0][1].position, flown.state(switch).position, atol=1e-9)
    assert before[-1][1].position[2] == pytest.approx(10.0)


def test_a_trajectory_that_does_not_continue_the_flown_one_is_joined_not_jumped_onto():
    run = tracking_run()
    switch = run.now + 1.0
    # starts 2 m higher than the flown trajectory is at the switch: a jump if switched onto
    run.add(square_loop(speed=2.0, side=20.0, altitude=12.0), start=switch, trajectory_id=2)
    step = run.until(lambda s: "does not continue" in s.status.message, 3.0, "joining it")
    assert step.status.phase == "joining"
    assert run.now - DT == pytest.approx(switch, abs=DT)
    run.until(phase_is("tracking"), 60.0, "tracking the new trajectory")
    setpoints = run.setpoints(since=switch - 1.0)
    steps = [float(np.linalg.norm(b.position - a.position))
             for (_, a), (_, b) in zip(setpoints, setpoints[1:], strict=False)]
    assert max(steps) < 5.0 * 1.001 * DT  # never faster than the approach's v_max: no jump
    assert run.steps[-1][1].status.trajectory_id == 2
    assert run.vehicle.position[2] == pytest.approx(12.0, abs=0.05)


def test_exit_land_is_confirmed_by_the_mode():
    run = tracking_run()
    run.controller.request_exit("land")
    run.until(lambda s: run.controller.exit_status().done, 10.0, "exit done")
    status = run.controller.exit_status()
    assert status.confirmed and "LAND" in status.message
    assert run.vehicle.custom_mode == 9


def test_exit_hold_in_guided_sends_a_position_only_target():
    run = tracking_run()
    run.controller.request_exit("hold")
    run.for_seconds(5.0)
    setpoint = run.setpoints()[-1][1]
    assert setpoint.position_only
    assert run.vehicle.custom_mode == 4  # still GUIDED: no GUID_TIMEOUT for position targets
    assert not run.controller.exit_status().done  # this stand-in sends no echo to confirm


def test_exit_without_control_has_nothing_to_do():
    run = Run(StandIn(ARDUPILOT), square_loop(), auto_start=False)
    run.for_seconds(2.0)
    run.controller.request_exit("hold")
    run.step()
    status = run.controller.exit_status()
    assert status.done and status.confirmed and "nothing to do" in status.message


def test_autopilot_mismatch_is_reported_and_nothing_is_sent():
    run = Run(StandIn(PX4), square_loop(), auto_start=True, autopilot="ardupilot")
    run.for_seconds(10.0)
    assert not run.commands() and not run.setpoints()
    assert "autopilot is set to ardupilot" in run.steps[-1][1].status.message


@pytest.mark.parametrize("value, message", [("fast", "yaw_mode"), ("x", "limits_check")])
def test_config_rejects_bad_values(value, message):
    with pytest.raises(ValueError, match=message):
        FlightConfig(**{message: value})


def test_heading_follows_the_velocity():
    run = tracking_run(yaw_mode="velocity")
    yaws = [s.yaw for _, s in run.setpoints()[-20:]]
    velocities = [s.velocity for _, s in run.setpoints()[-20:]]
    for yaw, velocity in zip(yaws, velocities, strict=True):
        if math.hypot(*velocity[:2]) > 0.5:
            assert yaw == pytest.approx(math.atan2(velocity[1], velocity[0]))


def test_a_reconnection_between_two_steps_rejoins_from_the_fresh_state():
    run = tracking_run()
    run.vehicle.session = 2  # the link went down and up between two ticks
    run.vehicle.position = run.vehicle.position + np.array([1.5, 0.0, 0.0])
    step = run.step()
    assert step.status.phase == "joining" and step.setpoint is not None
    assert np.linalg.norm(step.setpoint.position - run.vehicle_position_at(run.now - DT)) < 1e-6


def test_a_short_gap_in_positions_is_ridden_out_a_long_one_stops_the_setpoints():
    run = tracking_run()
    run.vehicle.position_age = 1.0
    run.for_seconds(1.0, fresh=False)
    assert run.steps[-1][1].status.phase == "tracking"
    assert all(s.setpoint is not None for _, s in run.steps[-20:])
    run.vehicle.position_age = 3.0
    step = run.step(fresh=False)
    assert step.setpoint is None and step.status.phase == "waiting"


def test_auto_start_that_gave_up_stays_given_up_until_a_new_trajectory():
    run = Run(StandIn(ARDUPILOT, arm_rejections=1000), square_loop(), auto_start=True,
              max_arm_requests=3)
    step = run.until(lambda s: "gave up" in s.status.message, 120.0, "giving up")
    assert step.status.last_error == "auto_start gave up: arming refused 3 times"
    assert len(run.commands(MAV_CMD_COMPONENT_ARM_DISARM)) == 3
    given_up = run.now
    run.for_seconds(10.0)
    assert not run.commands(since=given_up)  # no new round of requests by itself
    assert run.steps[-1][1].status.phase == "waiting"
    assert "gave up" in run.steps[-1][1].status.message
    run.add(square_loop(speed=2.0, side=10.0), trajectory_id=2)  # a new trajectory: again
    run.for_seconds(10.0)
    assert run.commands(MAV_CMD_COMPONENT_ARM_DISARM, since=given_up + 10.0)


def test_hold_lead_and_feedforward_state_sample_the_trajectory_ahead():
    # the tracker sets these on PX4: every tracked setpoint is the trajectory's state
    # hold_lead s ahead; the feed-forward state feedforward_lead s further
    run = tracking_run(PX4)
    flown = run.controller._flown
    run.controller.hold_lead = 0.025
    run.controller.feedforward_lead = 0.15
    step = run.step()
    now = run.steps[-1][0]
    assert step.status.phase == "tracking"
    assert np.allclose(step.setpoint.position, flown.state(now + 0.025).position, atol=1e-9)
    assert np.allclose(step.setpoint.velocity, flown.state(now + 0.025).velocity, atol=1e-9)
    ahead = step.feedforward_state
    assert np.allclose(ahead.acceleration, flown.state(now + 0.175).acceleration, atol=1e-9)
    assert np.allclose(ahead.velocity, flown.state(now + 0.175).velocity, atol=1e-9)
    run.controller.hold_lead = run.controller.feedforward_lead = 0.0
    step = run.step()
    assert step.feedforward_state is None
    assert np.allclose(step.setpoint.position, flown.state(run.steps[-1][0]).position, atol=1e-9)
