"""The tracker's start-up and flight state machine: pure code, time is an argument.

:class:`FlightController` is called once per setpoint period with an :class:`Observation` (the
tracker's clock, the vehicle as the link sees it, command outcomes, parameters, approach plans,
newly received trajectories) and returns a :class:`Step`: the setpoint to send (or none), the
commands to send, what to plan, and the :class:`TrackerStatus` to publish. It does no I/O and
reads no clock, so every behaviour is testable with synthetic observations.

Phases (``TrackerState.msg``): ``waiting`` (link down, no fresh state, no trajectory, or the
vehicle not under our control), ``taking_off`` (``auto_start`` only), ``joining`` (an approach
from the vehicle's state onto the trajectory), ``tracking``, ``holding`` (stopped at a point:
no trajectory, a stale one, or none could be joined), ``refused`` (the trajectory exceeds the
autopilot's limits), ``pilot`` (someone else changed the mode: we stopped commanding),
``exiting`` (the on-exit action); with a trajectory that has sorties (``has_mission``) and
``auto_start``, ``returning``, ``landing``, ``landed``, ``awaiting_swap``, ``swap_overdue``
(:mod:`.sortie`, which runs those phases).

Start-up with ``auto_start`` (``shared/reference/mavlink-autopilots.md``):

- ArduPilot: wait for a position estimate (fresh LOCAL_POSITION_NED), request GUIDED, check it
  in HEARTBEAT.custom_mode for ``mode_settle_s`` (GUIDED requested before the autopilot is
  ready is reverted: it is requested again, at most ``max_mode_requests`` times, but only before
  arming), arm, send NAV_TAKEOFF as soon as the HEARTBEAT shows armed (the auto-disarm delay is
  ~10 s), wait for the altitude. A failed take-off (the vehicle disarms again) restarts the
  sequence, at most ``max_takeoff_attempts`` times. Having given up (mode, arming or take-off
  refused every time), auto_start tries again only for a newly received trajectory or after a
  reconnection: the ``max_*`` limits bound the requests, not one round of them.
- PX4: stream setpoints (hold where the vehicle is) for more than ``stream_before_mode_s`` at
  the setpoint rate (>= 2 Hz) before requesting OFFBOARD, check it, arm (retried while PX4 says
  TEMPORARILY_REJECTED), then climb with setpoints (an approach onto a hover point).

Without ``auto_start`` the controller only waits until someone else put the vehicle in the
guided mode, armed and airborne. Either way it then *joins*: a hold (:class:`.manoeuvres.Stop`)
begins at the measured state, and an approach (:func:`.manoeuvres.plan_approach`, planned off
the I/O thread) leaves the hold ``join_latency`` s later onto the trajectory. Safety:

- a mode change away from the guided mode while we command it is a pilot taking over: stop
  commanding and never request the mode again (``pilot``); if the pilot selects the guided
  mode again, the vehicle is joined again from where it is;
- no trajectory, or a stale one: hold (brake from the current setpoint, then stay);
- link lost: no setpoints, reported; after the link is back, nothing is sent until a position
  newer than the reconnection arrived, then the vehicle is joined again from that state;
- a trajectory beyond the autopilot's limits is refused (or flown with a warning with
  ``limits_check = warn``); the status names the limit and the excess.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..planning.region import Limits
from ..planning.transition import State
from .autopilot import (
    AUTOPILOT_CHOICES,
    Autopilot,
    arm_command,
    autopilot_from_heartbeat,
    autopilot_named,
)
from .battery import BatteryReading, EnduranceEstimate
from .connection import CommandResult
from .feedforward import FEEDFORWARD_MODES
from .limits import (
    LIMIT_CHECK_MODES,
    LimitViolation,
    VehicleLimitValues,
    check_limits,
    vehicle_limits_from_parameters,
)
from .manoeuvres import Approach, Stop, hover_reference
from .protocol import (
    IGNORE_VELOCITY,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_TAKEOFF,
    MAV_LANDED_STATE_IN_AIR,
    CommandLong,
)
from .schedule import Schedule, ScheduledTrajectory
from .setpoint import YAW_MODES, SetpointEnu, heading_for
from .sortie import SORTIE_PHASES, SortieConfig, SortieFlight

__all__ = [
    "EXIT_ACTIONS",
    "PHASES",
    "ApproachOutcome",
    "ApproachRequest",
    "ExitStatus",
    "FlightConfig",
    "FlightController",
    "Observation",
    "Step",
    "TrackerStatus",
    "VehicleView",
]

PHASES = ("waiting", "taking_off", "joining", "tracking", "holding", "refused", "pilot",
          "exiting", *SORTIE_PHASES)
EXIT_ACTIONS = ("hold", "land")


@dataclass(frozen=True)
class FlightConfig:
    """Settings of the state machine (SI units; times in s).

    Attributes:
        autopilot: ``auto`` (from HEARTBEAT.autopilot), ``ardupilot`` or ``px4``.
        auto_start: set the mode, arm and take off by ourselves.
        takeoff_altitude: climb this far above the point of arming, m.
        limits_check: ``refuse`` or ``warn``.
        yaw_mode: ``velocity``, ``fixed`` or ``ignore``.
        setpoint_period: time between setpoints, s.
        join_latency: an approach leaves the hold this long after it was requested.
        vertical_speed_max: vertical speed bound of approaches and climbs, m/s.
        hold_deceleration: braking deceleration of a hold, m/s^2.
        fresh_age: a position older than this is not a vehicle state to start from.
        state_timeout: while flying, a gap in the positions up to this long is ridden out
            (the setpoints do not depend on them); longer, and the tracker stops sending.
        mode_settle_s: the guided mode must be seen this long before arming.
        retry_s: wait before repeating a refused or unanswered mode / arm request.
        max_mode_requests, max_arm_requests, max_takeoff_attempts: give up after these.
        takeoff_timeout: the climb must reach the altitude within this, s.
        exit_timeout: the on-exit action must be confirmed within this, s.
        airborne_altitude: without EXTENDED_SYS_STATE, airborne means higher than this, m.
        setpoint_lead: each setpoint is the trajectory's state this far ahead, s, to make up
            for the autopilot's response delay (0: none). Tracking errors are always measured
            against the trajectory at the time of the measurement.
        acceleration_feedforward: ``auto`` (``compensated`` on PX4, ``plain`` otherwise),
            ``plain`` (the trajectory's acceleration as it is) or ``compensated`` (corrected
            for the velocity loop's D term and the estimated drag: :mod:`.feedforward`).
        sorties: landing, swap and rejoin at a mission's turnarounds (:mod:`.sortie`).
    """

    autopilot: str = "auto"
    auto_start: bool = False
    takeoff_altitude: float = 10.0
    limits_check: str = "refuse"
    yaw_mode: str = "velocity"
    setpoint_period: float = 0.05
    join_latency: float = 0.5
    vertical_speed_max: float = 1.0
    hold_deceleration: float = 1.5
    fresh_age: float = 0.5
    mode_settle_s: float = 1.5
    retry_s: float = 2.0
    max_mode_requests: int = 10
    max_arm_requests: int = 15
    max_takeoff_attempts: int = 3
    takeoff_timeout: float = 60.0
    exit_timeout: float = 10.0
    airborne_altitude: float = 1.0
    setpoint_lead: float = 0.0
    state_timeout: float = 2.0
    acceleration_feedforward: str = "auto"
    sorties: SortieConfig = field(default_factory=SortieConfig)

    def __post_init__(self) -> None:
        if self.autopilot not in AUTOPILOT_CHOICES:
            raise ValueError(f"autopilot must be one of {', '.join(AUTOPILOT_CHOICES)}, "
                             f"got {self.autopilot!r}")
        if self.acceleration_feedforward not in FEEDFORWARD_MODES:
            raise ValueError(f"acceleration_feedforward must be one of "
                             f"{', '.join(FEEDFORWARD_MODES)}, got "
                             f"{self.acceleration_feedforward!r}")
        if self.limits_check not in LIMIT_CHECK_MODES:
            raise ValueError(f"limits_check must be refuse or warn, got {self.limits_check!r}")
        if self.yaw_mode not in YAW_MODES:
            raise ValueError(f"yaw_mode must be one of {', '.join(YAW_MODES)}, got "
                             f"{self.yaw_mode!r}")
        for name in ("takeoff_altitude", "setpoint_period", "join_latency", "vertical_speed_max",
                     "hold_deceleration", "fresh_age", "retry_s", "takeoff_timeout",
                     "exit_timeout"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if not (math.isfinite(self.setpoint_lead) and 0.0 <= self.setpoint_lead <= 2.0):
            raise ValueError(f"setpoint_lead must be in [0, 2] s, got {self.setpoint_lead}")


@dataclass(frozen=True)
class VehicleView:
    """The vehicle as the controller needs it (ENU; from the link's telemetry).

    Attributes:
        autopilot: HEARTBEAT.autopilot; custom_mode, armed: from HEARTBEAT.
        landed_state: EXTENDED_SYS_STATE.landed_state, None if the vehicle sends none.
        position, velocity: ENU (m, m/s), None before the first LOCAL_POSITION_NED.
        position_age: age of the position, s.
        fresh: a position received after the link came up and at most ``fresh_age`` old.
        yaw: heading, rad from east (ENU), None before the first ATTITUDE.
        session: increments at every link-up (a reconnection is a new session).
        target_type_mask, target_position: the POSITION_TARGET_LOCAL_NED echo (ENU), if any.
        battery: SYS_STATUS / BATTERY_STATUS (:mod:`.battery`), None before either arrived.
    """

    autopilot: int
    custom_mode: int
    armed: bool
    landed_state: int | None
    position: np.ndarray | None
    velocity: np.ndarray | None
    position_age: float
    fresh: bool
    yaw: float | None = None
    session: int = 0
    target_type_mask: int | None = None
    target_position: np.ndarray | None = None
    battery: BatteryReading | None = None


@dataclass(frozen=True)
class ApproachRequest:
    """Plan an approach (off the I/O thread) from ``start`` at ``start_time`` onto ``target``.

    ``target`` is a schedule (join a trajectory) or a hover position (PX4 climb).
    """

    request_id: int
    start: State
    start_time: float
    limits: Limits
    vertical_speed_max: float
    schedule: Schedule | None = None
    hover: np.ndarray | None = None

    def reference(self, t: float) -> State:
        """The target's state at time ``t``."""
        if self.hover is not None:
            return hover_reference(self.hover)(t)
        assert self.schedule is not None
        state = self.schedule.state(t)
        if state is None:
            raise ValueError("no trajectory active at the join time")
        return state

    @property
    def min_duration(self) -> float:
        """Shortest approach, s: 1 s, or until the first trajectory of the schedule starts.

        A trajectory received before its start (e.g. one that starts with a transition from a
        trajectory this vehicle is not flying) is joined at or after its start, never before.
        """
        shortest = 1.0
        if self.schedule is not None and self.schedule.entries:
            first = min(entry.start_time for entry in self.schedule.entries)
            shortest = max(shortest, first - self.start_time + 1e-6)
        return shortest


@dataclass(frozen=True)
class ApproachOutcome:
    """The result of an :class:`ApproachRequest`: an approach, or why there is none."""

    request_id: int
    approach: Approach | None
    error: str = ""


@dataclass(frozen=True)
class Observation:
    """Everything the controller sees at one step.

    Attributes:
        now: the tracker's clock (the ROS node clock), s.
        vehicle: the vehicle, or None while the link is down.
        command_results: COMMAND_LONG outcomes since the last step (ours only).
        parameters: limit parameter values, when a read finished (None otherwise).
        approaches: approach plans finished since the last step.
        trajectories: trajectories received since the last step.
        stale: the trajectory source is stale (the node decides: planner gone, clock stopped).
        errors: errors found outside the controller (e.g. a malformed trajectory message).
        swap_reported: someone said the battery was swapped (the ``battery_swapped`` service).
    """

    now: float
    vehicle: VehicleView | None
    command_results: Sequence[CommandResult] = ()
    parameters: dict[str, float | None] | None = None
    approaches: Sequence[ApproachOutcome] = ()
    trajectories: Sequence[ScheduledTrajectory] = ()
    stale: bool = False
    errors: Sequence[str] = ()
    swap_reported: bool = False


@dataclass(frozen=True)
class TrackerStatus:
    """What ``state`` publishes (ftop_msgs/TrackerState)."""

    phase: str
    message: str
    link_up: bool
    autopilot: str = ""
    mode: str = ""
    custom_mode: int = 0
    armed: bool = False
    trajectory_id: int = 0
    last_error: str = ""
    last_command: str = ""
    last_command_id: int = 0
    last_command_result: int = 255  # 255: none yet, or no ACK
    horizontal_error: float = math.nan
    vertical_error: float = math.nan
    error_vector: tuple[float, float, float] = (math.nan, math.nan, math.nan)  # ENU, m
    refused: tuple[LimitViolation, ...] = ()
    warnings: tuple[LimitViolation, ...] = ()
    vehicle_limits: VehicleLimitValues | None = None
    refused_trajectory_id: int = 0
    battery: BatteryReading | None = None
    endurance: EnduranceEstimate | None = None
    sortie: int = 0  # the sortie flown or waited for (1: the first; 0: no mission)
    swaps: int = 0
    early_returns: int = 0
    schedule_shift: float = 0.0  # s the schedule was moved later by late swaps
    landing_error: float = math.nan  # horizontal distance of the last landing to the base, m


@dataclass(frozen=True)
class ExitStatus:
    """Progress of the on-exit action: done, confirmed, and what happened."""

    done: bool
    confirmed: bool
    message: str


@dataclass
class Step:
    """What to do now: setpoint, commands, parameter read, approach to plan, status."""

    status: TrackerStatus
    setpoint: SetpointEnu | None = None
    commands: list[CommandLong] = field(default_factory=list)
    read_parameters: tuple[str, ...] = ()
    approach: ApproachRequest | None = None
    #: The trajectory's state ``feedforward_lead`` s after the setpoint's (tracking and
    #: joining only; None otherwise): the acceleration feed-forward's look-ahead.
    feedforward_state: State | None = None


@dataclass
class _Startup:
    """Progress of auto_start."""

    stage: str = "stream"  # stream (PX4) / mode / arm / takeoff / climb
    stream_since: float | None = None
    guided_since: float | None = None
    last_request: float = -math.inf
    mode_requests: int = 0
    arm_requests: int = 0
    takeoff_attempts: int = 0
    takeoff_sent: float | None = None
    ground: np.ndarray | None = None  # position at the start of the sequence (ENU)
    climb_started: float | None = None


_FLYING = ("joining", "tracking", "holding", "refused")
#: Largest steps in position (m), velocity (m/s) and acceleration (m/s^2) between two
#: trajectories at a switch that still count as continuous (a planner's transition starts from
#: the replaced trajectory's state exactly; the tolerance covers the switch time rounded to
#: nanoseconds and the message's float64 round trip, nothing a vehicle would feel).
_CONTINUITY = (0.02, 0.02, 0.05)


class FlightController:
    """The state machine (see the module docstring). Not thread-safe: one caller.

    The setpoints come from one source at a time: a hold (:class:`.manoeuvres.Stop`), a hold
    followed by an approach (joining, or the PX4 climb), or the schedule (tracking).
    """

    def __init__(self, config: FlightConfig) -> None:
        self.config = config
        self.phase = "waiting"
        self._message = "waiting for the vehicle's HEARTBEAT"
        self._last_error = ""
        self._last_command = ""
        self._last_command_id = 0
        self._last_command_result = 255
        self._autopilot: Autopilot | None = None
        #: Look-ahead of :attr:`Step.feedforward_state`, s (set by the tracker; 0: none).
        self.feedforward_lead = 0.0
        #: Extra look-ahead of every tracked setpoint, s (set by the tracker: half the
        #: setpoint period for an autopilot that holds setpoints, PX4; 0: none).
        self.hold_lead = 0.0
        self._limits: VehicleLimitValues | None = None
        self._limits_session: int | None = None
        self._schedule = Schedule()
        self._unjudged: list[ScheduledTrajectory] = []
        self._refused: tuple[LimitViolation, ...] = ()
        self._refused_id = 0  # the trajectory refused last (0: the last one was accepted)
        self._continues: dict[tuple[int, int], tuple[bool, str]] = {}  # (flown, next) sequences
        self._warnings: tuple[LimitViolation, ...] = ()
        self._commanding = False  # we sent setpoints to, or armed, this vehicle
        self._session: int | None = None
        self._startup: _Startup | None = None
        self._gave_up: tuple[int, int] | None = None  # (session, arrivals) auto_start gave up at
        self._awaiting: dict[int, float] = {}  # MAV_CMD -> when sent
        # setpoint source
        self._hold: Stop | None = None
        self._approach: Approach | None = None
        self._tracking = False
        self._request: ApproachRequest | None = None  # outstanding approach plan
        self._approach_schedule: Schedule | None = None  # what self._approach joins
        self._unsent_request: ApproachRequest | None = None  # to hand out in this step
        self._request_count = 0
        self._flown: ScheduledTrajectory | None = None
        self._reference_at_measurement: State | None = None
        # heading
        self._yaw: float | None = None
        self._fixed_yaw: float | None = None
        # exit
        self._exit_action: str | None = None
        self._exit_started: float | None = None
        self._exit_last_request = -math.inf
        self._exit_status = ExitStatus(False, False, "")
        self._sortie = SortieFlight(config.sorties)

    # ------------------------------------------------------------------------ public helpers

    def request_exit(self, action: str) -> None:
        """Start the on-exit action (``hold`` or ``land``); see :meth:`exit_status`."""
        if action not in EXIT_ACTIONS:
            raise ValueError(f"on_exit must be hold or land, got {action!r}")
        if self._exit_action is None:
            self._exit_action = action

    def exit_status(self) -> ExitStatus:
        """Whether the on-exit action finished, and whether the vehicle confirmed it."""
        return self._exit_status

    @property
    def autopilot(self) -> Autopilot | None:
        """The flavour being commanded (detected or configured), None before it is known."""
        return self._autopilot

    @property
    def vehicle_limits(self) -> VehicleLimitValues | None:
        """The autopilot's limits, once read."""
        return self._limits

    # ------------------------------------------------------------------------------- update

    def update(self, obs: Observation) -> Step:
        """One step at ``obs.now`` (see the module docstring)."""
        step = Step(status=TrackerStatus(self.phase, self._message, False))
        self._absorb(obs)
        vehicle = obs.vehicle
        autopilot = None
        if vehicle is None:
            self._link_down(obs.now)
        else:
            if vehicle.session != self._session:
                # a reconnection: whatever was flown, start again from a fresh vehicle state
                self._session = vehicle.session
                self._awaiting.clear()
                self._clear_source()
                if self.phase in (*_FLYING, "taking_off"):
                    self.phase = "waiting"
                    self._startup = None
            autopilot = self._resolve_autopilot(vehicle)
            self._observe_battery(obs, vehicle)
        if vehicle is not None and autopilot is not None:
            if self._limits_session != vehicle.session:
                self._limits_session = vehicle.session
                step.read_parameters = autopilot.limit_parameter_names()
            self._judge(obs.now)
            flying = self.phase in (*_FLYING, "exiting", "returning", "landing") or (
                self.phase == "taking_off" and self._commanding)
            brief_gap = flying and vehicle.position is not None and (
                vehicle.position_age <= self.config.state_timeout)
            if not (vehicle.fresh or brief_gap) or vehicle.position is None:
                self._no_state(obs.now, vehicle)
            elif self._exit_action is not None:
                self._exit_step(obs, vehicle, autopilot, step)
            else:
                self._flight_step(obs, vehicle, autopilot, step)
        elif vehicle is not None:
            self._finish_exit_if_idle("the vehicle is not one ftop commands")
        if self._unsent_request is not None:
            step.approach = self._unsent_request
            self._unsent_request = None
        step.status = self._status(obs, vehicle)
        return step

    # ---------------------------------------------------------------------------- inputs

    def _absorb(self, obs: Observation) -> None:
        for result in obs.command_results:
            self._awaiting.pop(result.command, None)
            self._last_command = result.describe()
            self._last_command_id = result.command
            self._last_command_result = 255 if result.result is None else int(result.result)
            if not result.accepted:
                self._last_error = f"{result.describe()} (after {result.attempts} attempts)"
            self._on_command_result(result, obs.now)
        if obs.parameters is not None and self._autopilot is not None:
            self._limits = vehicle_limits_from_parameters(self._autopilot, obs.parameters)
        for outcome in obs.approaches:
            if self._request is None or outcome.request_id != self._request.request_id:
                continue  # superseded by a newer request
            request, self._request = self._request, None
            if outcome.approach is None:
                self._last_error = f"no approach onto the trajectory: {outcome.error}"
                if self.phase == "joining":
                    self._hold_phase("holding", f"holding position: {self._last_error}")
            elif outcome.approach.start_time < obs.now - self.config.setpoint_period:
                # planned too late to leave the hold when it should: plan again
                self._plan_approach(obs.now, request.schedule, request.hover)
            else:
                self._approach = outcome.approach
                self._approach_schedule = request.schedule
        self._unjudged.extend(obs.trajectories)
        if obs.errors:
            self._last_error = obs.errors[-1]

    def _judge(self, now: float) -> None:
        """Accept or refuse received trajectories once the autopilot's limits are known."""
        if not self._unjudged or self._limits is None:
            return
        for entry in self._unjudged:
            violations = check_limits(entry.usage, self._limits) if entry.usage else []
            if violations and self.config.limits_check == "refuse":
                flying = self.phase in ("joining", "tracking", "holding")
                state = self._source_state(now) if flying else None
                self._refused = tuple(violations)
                self._refused_id = entry.trajectory_id
                self._warnings = ()
                self._schedule = self._schedule.cleared()
                self._last_error = f"trajectory {entry.trajectory_id} refused: " + "; ".join(
                    v.describe() for v in violations
                )
                if flying:
                    self._hold_from(now, state, "refused")
                continue
            self._refused = ()
            self._refused_id = 0
            self._warnings = tuple(violations)
            self._schedule = self._schedule.with_trajectory(entry)
        self._unjudged = []

    # ----------------------------------------------------------------------- link and state

    def _link_down(self, now: float) -> None:
        was = self.phase
        if self.phase not in ("pilot", "exiting"):
            self.phase = "waiting"
        self._message = f"MAVLink link lost (phase was {was}); reconnecting"
        self._clear_source()
        self._awaiting.clear()
        self._finish_exit_if_idle("the link is down", confirmed=not self._commanding)

    def _no_state(self, now: float, vehicle: VehicleView) -> None:
        self._message = ("waiting for a position estimate (LOCAL_POSITION_NED)"
                         if vehicle.position is None else "waiting for a fresh vehicle state")
        if self.phase not in ("pilot", "taking_off", *SORTIE_PHASES):
            self.phase = "waiting"
        self._clear_source()
        self._finish_exit_if_idle("no vehicle state", confirmed=not self._commanding)

    def _resolve_autopilot(self, vehicle: VehicleView) -> Autopilot | None:
        reported = autopilot_from_heartbeat(vehicle.autopilot)
        if self.config.autopilot == "auto":
            if reported is None:
                self._message = (f"the vehicle's HEARTBEAT.autopilot {vehicle.autopilot} is "
                                 "neither ArduPilot (3) nor PX4 (12): not commanding it")
                self._last_error = self._message
            self._autopilot = reported
            return reported
        wanted = autopilot_named(self.config.autopilot)
        if reported is not wanted:
            self._message = (
                f"autopilot is set to {wanted.name} but the vehicle reports HEARTBEAT.autopilot "
                f"{vehicle.autopilot}: not commanding it"
            )
            self._last_error = self._message
            self._autopilot = None
            return None
        self._autopilot = wanted
        return wanted

    def _airborne(self, vehicle: VehicleView) -> bool:
        if vehicle.landed_state:  # 0: undefined
            return vehicle.landed_state == MAV_LANDED_STATE_IN_AIR
        return vehicle.position is not None and vehicle.position[2] > self.config.airborne_altitude

    # ------------------------------------------------------------------- setpoint sources

    def _clear_source(self) -> None:
        self._hold = None
        self._approach = None
        self._tracking = False
        self._request = None
        self._unsent_request = None
        self._approach_schedule = None
        self._flown = None

    def _source_state(self, t: float) -> State | None:
        """The setpoint state of the current source at time ``t`` (ENU)."""
        if self._tracking:
            entry = self._schedule.active(t)
            if entry is None:
                return None
            flown = self._flown
            if flown is not None and entry.sequence != flown.sequence and (
                not self._continuity(flown, entry)[0]
            ):
                return flown.state(t)  # until the switch is handled: joined, not jumped onto
            return entry.state(t)
        if self._approach is not None and t >= self._approach.start_time:
            return self._approach.state(t)
        if self._hold is not None:
            return self._hold.state(t)
        return None

    def _hold_from(self, now: float, state: State | None, phase: str) -> None:
        """Brake from ``state`` (the current setpoint, or the measured state) and hold."""
        if state is None:
            return
        self._clear_source()
        self._hold = Stop(now, state.position, state.velocity, self.config.hold_deceleration)
        if phase == "refused":
            self._hold_phase("refused", "holding: refused: " + "; ".join(
                v.describe() for v in self._refused))
        else:
            self._hold_phase(phase, "holding position: no trajectory to fly")

    def _hold_phase(self, phase: str, message: str) -> None:
        self.phase = phase
        self._message = message
        self._approach = None
        self._request = None

    def _join_from(self, now: float, state: State, hover: np.ndarray | None = None) -> None:
        """Hold from ``state`` and plan an approach that leaves the hold later."""
        self._clear_source()
        self._hold = Stop(now, state.position, state.velocity, self.config.hold_deceleration)
        if hover is None:
            self.phase = "joining"
            self._message = "joining the trajectory"
            self._plan_approach(now, self._schedule, None)
        else:
            self._plan_approach(now, None, hover)

    def _plan_approach(self, now: float, schedule: Schedule | None,
                       hover: np.ndarray | None) -> None:
        assert self._hold is not None
        start_time = now + self.config.join_latency
        self._request_count += 1
        self._request = ApproachRequest(
            request_id=self._request_count,
            start=self._hold.state(start_time),
            start_time=start_time,
            limits=self._approach_limits(),
            vertical_speed_max=self.config.vertical_speed_max,
            schedule=schedule,
            hover=hover,
        )
        self._unsent_request = self._request
        self._approach = None

    def _approach_limits(self) -> Limits:
        """The smaller of the trajectory's declared limits and the autopilot's.

        Never below what the trajectory itself reaches: the approach must match its speed at
        the join.
        """
        speeds: list[float] = []
        accelerations: list[float] = []
        entry = self._schedule.latest()
        if entry is not None and entry.declared is not None:
            speeds.append(entry.declared.v_max)
            accelerations.append(entry.declared.a_max)
        if self._limits is not None:
            speeds += [x for x in (self._limits.v_max,) if x]
            accelerations += [x for x in (self._limits.a_max,
                                          self._limits.lean_acceleration_max) if x]
        v_max, a_max = min(speeds, default=2.0), min(accelerations, default=1.0)
        if entry is not None and entry.usage is not None:
            v_max = max(v_max, entry.usage.speed)
            a_max = max(a_max, entry.usage.acceleration)
        return Limits(v_max, a_max)

    def _measured(self, vehicle: VehicleView) -> State:
        velocity = vehicle.velocity if vehicle.velocity is not None else np.zeros(3)
        return State(vehicle.position, velocity, np.zeros(3))

    # ---------------------------------------------------------------------------- flight

    def _flight_step(self, obs: Observation, vehicle: VehicleView, autopilot: Autopilot,
                     step: Step) -> None:
        now = obs.now
        if self._sortie.active:
            self._sortie.step(self, obs, vehicle, autopilot, step)
            return
        guided = autopilot.is_guided(vehicle.custom_mode)
        in_control = guided and vehicle.armed and self._airborne(vehicle)
        if self._commanding and not guided:
            self._commanding = False
            self._startup = None
            self._clear_source()
            self.phase = "pilot"
            self._message = (
                f"the mode changed to {autopilot.mode_name(vehicle.custom_mode)} (not by ftop): "
                f"stopped commanding; {autopilot.guided_mode_name} will not be requested again"
            )
        elif self._commanding and not vehicle.armed:
            self._commanding = False
            self._startup = None
            self._clear_source()
            self.phase = "waiting"
            self._message = "the vehicle disarmed: stopped commanding"

        if self.phase == "taking_off":
            self._takeoff_step(obs, vehicle, autopilot, step)
            return
        if self.phase in _FLYING and not in_control:
            self._clear_source()
            self._commanding = False
            self.phase = "waiting"
            self._message = "the vehicle is no longer airborne: waiting"
        if self.phase in _FLYING:
            self._fly(obs, vehicle, step)
            self._sortie.after_tracking(self, obs, vehicle, autopilot, step)
            return
        # waiting, refused on the ground, or pilot
        if in_control:
            self._take_control(now, vehicle)
            self._fly(obs, vehicle, step)
            return
        if self.phase == "pilot":
            step.setpoint = self._idle_setpoint(vehicle, autopilot)
            return
        latest = self._schedule.latest()
        given_up = self._gave_up == (vehicle.session, self._schedule.arrivals)
        if self.config.auto_start and latest is not None and not obs.stale and not given_up:
            self._start_takeoff(obs, vehicle, autopilot, step)
            return
        self.phase = "waiting"
        if self._refused:
            self.phase = "refused"
            self._message = "refused: " + "; ".join(v.describe() for v in self._refused)
        elif given_up and self.config.auto_start:
            pass  # the give-up's message stands until a new trajectory or a reconnection
        elif self._limits is None:
            self._message = "reading the autopilot's limit parameters"
        elif latest is None:
            self._message = "waiting for a trajectory"
        elif obs.stale:
            self._message = "waiting: the trajectory is stale"
        else:
            self._message = (f"waiting for someone to put the vehicle in "
                             f"{autopilot.guided_mode_name}, armed and airborne (auto_start is "
                             "off)")
        step.setpoint = self._idle_setpoint(vehicle, autopilot)

    def _start_takeoff(self, obs: Observation, vehicle: VehicleView, autopilot: Autopilot,
                       step: Step) -> None:
        """Begin auto_start's sequence (mode, arm, take-off) from where the vehicle is."""
        self._gave_up = None
        self.phase = "taking_off"
        stage = "stream" if autopilot.stream_before_mode_s > 0 else "mode"
        self._startup = _Startup(stage=stage, ground=vehicle.position.copy())
        self._yaw = self._fixed_yaw = vehicle.yaw
        self._takeoff_step(obs, vehicle, autopilot, step)

    def _observe_battery(self, obs: Observation, vehicle: VehicleView) -> None:
        """The battery into the sortie's estimator; a reported swap passed on."""
        if obs.swap_reported:
            self._sortie.report_swap()
        latest = self._schedule.latest()
        airborne = vehicle.armed and vehicle.position is not None and self._airborne(vehicle)
        self._sortie.observe_battery(vehicle.battery, airborne,
                                     latest.mission if latest is not None else None)

    def _idle_setpoint(self, vehicle: VehicleView, autopilot: Autopilot) -> SetpointEnu | None:
        """PX4 needs a stream before OFFBOARD can be selected: hold where the vehicle is."""
        if autopilot.stream_before_mode_s <= 0 or vehicle.position is None:
            return None
        yaw = vehicle.yaw if self.config.yaw_mode != "ignore" else None
        return SetpointEnu(vehicle.position, np.zeros(3), np.zeros(3), yaw)

    def _take_control(self, now: float, vehicle: VehicleView) -> None:
        """Start flying from the measured state: join a trajectory, else hold."""
        self._commanding = True
        self._yaw = self._fixed_yaw = vehicle.yaw
        measured = self._measured(vehicle)
        if self._refused:
            self._hold_from(now, measured, "refused")
        elif self._schedule.latest() is not None:
            rejoining = self._sortie.rejoining
            self._schedule = self._sortie.rejoin_schedule(
                self._schedule, now, measured.position, self._approach_limits().v_max)
            self._join_from(now, measured)
            if rejoining:
                self._message = self._sortie.message
        else:
            self._hold_from(now, measured, "holding")

    def _fly(self, obs: Observation, vehicle: VehicleView, step: Step) -> None:
        now = obs.now
        if self.phase in ("tracking", "joining"):
            if self._schedule.latest() is None:
                self._hold_from(now, self._source_state(now),
                                "refused" if self._refused else "holding")
            elif obs.stale:
                self._hold_from(now, self._source_state(now), "holding")
                self._message = "holding position: the trajectory is stale"
        elif not obs.stale and not self._refused and self._schedule.latest() is not None:
            self._join_from(now, self._measured(vehicle))  # holding, and now a trajectory
        if self.phase == "joining":
            self._join_step(now)
        if self.phase == "tracking":
            self._track_step(now)
        self._emit(step, now, vehicle)

    def _join_step(self, now: float) -> None:
        planned_on = self._request.schedule if self._request is not None else (
            self._approach_schedule)
        if planned_on is not None and planned_on.latest() is not self._schedule.latest():
            # a new trajectory arrived while joining: plan again from where the setpoint is
            state = self._source_state(now)
            if state is not None:
                self._join_from(now, state)
        if self._approach is not None and now >= self._approach.end_time:
            self._clear_source()
            self._tracking = True
            self.phase = "tracking"

    def _track_step(self, now: float) -> None:
        entry = self._schedule.active(now)
        if entry is None:
            self._hold_from(now, self._flown.state(now) if self._flown else None, "holding")
            return
        if self._flown is None or entry.sequence != self._flown.sequence:
            late = self._flown is not None and (
                entry.received_time - entry.start_time > 2.0 * self.config.setpoint_period
            )
            if late:
                # it arrived after its switch time: join it instead of jumping onto it
                self._join_from(now, self._flown.state(now))
                return
            if self._flown is not None:
                continues, step = self._continuity(self._flown, entry)
                if not continues:
                    # it does not start from the flown state (e.g. planned from a trajectory
                    # this vehicle never flew): join it from where the setpoint is
                    previous = self._flown
                    self._join_from(now, previous.state(now))
                    self._message = (f"joining trajectory {entry.trajectory_id}: it does not "
                                     f"continue trajectory {previous.trajectory_id} at its "
                                     f"start ({step})")
                    return
            self._flown = entry
            self._schedule = self._schedule.pruned(now)
        self._message = f"tracking trajectory {entry.trajectory_id}"
        if self._warnings:
            self._message += " (beyond the autopilot's limits: " + "; ".join(
                v.describe() for v in self._warnings) + ")"

    def _continuity(self, flown: ScheduledTrajectory,
                    entry: ScheduledTrajectory) -> tuple[bool, str]:
        """Whether ``entry`` starts from ``flown``'s state at its start (p, v, a), and the step.

        A replanned trajectory starts exactly from the state of the trajectory it replaces
        (the timing contract); one planned from another state is joined, never jumped onto.
        """
        key = (flown.sequence, entry.sequence)
        cached = self._continues.get(key)
        if cached is not None:
            return cached
        before, after = flown.state(entry.start_time), entry.state(entry.start_time)
        steps = [float(np.linalg.norm(a - b)) for a, b in (
            (after.position, before.position), (after.velocity, before.velocity),
            (after.acceleration, before.acceleration))]
        continues = all(step <= limit for step, limit in zip(steps, _CONTINUITY, strict=True))
        text = (f"steps {steps[0]:.3f} m, {steps[1]:.3f} m/s, {steps[2]:.3f} m/s^2 at "
                f"{entry.start_time:.3f} s")
        if len(self._continues) > 64:
            self._continues.clear()
        self._continues[key] = (continues, text)
        return continues, text

    def _ahead_state(self, t: float) -> State | None:
        """The source's state at ``t`` >= now, continued onto the trajectory after an approach."""
        approach = self._approach
        if approach is not None and t >= approach.end_time and self.phase == "joining":
            state = self._schedule.state(t)
            if state is not None:
                return state
        return self._source_state(t)

    def _emit(self, step: Step, now: float, vehicle: VehicleView) -> None:
        # hold_lead: an autopilot that holds each setpoint until the next one (PX4) flies it
        # for a whole period, on average half a period after it was sampled
        lead = self.config.setpoint_lead + self.hold_lead
        state = self._ahead_state(now + lead)
        if state is None:
            return
        yaw = heading_for(state.velocity, self.config.yaw_mode, previous=self._yaw,
                          fixed=self._fixed_yaw)
        if yaw is not None:
            self._yaw = yaw
        step.setpoint = SetpointEnu(state.position, state.velocity, state.acceleration, yaw)
        if self.feedforward_lead > 0.0:
            step.feedforward_state = self._ahead_state(now + lead + self.feedforward_lead)
        self._reference_at_measurement = self._source_state(now - vehicle.position_age)

    # --------------------------------------------------------------------------- take-off

    def _command(self, step: Step, command: CommandLong, now: float) -> None:
        step.commands.append(command)
        self._awaiting[command.command] = now
        if self._startup is not None:
            self._startup.last_request = now

    def _on_command_result(self, result: CommandResult, now: float) -> None:
        startup = self._startup
        if startup is None or result.command != MAV_CMD_NAV_TAKEOFF:
            return
        if result.accepted:
            startup.stage = "climb"
            startup.climb_started = now
        else:
            # ArduCopter disarms by itself a few seconds later; start over after that
            startup.stage = "takeoff_failed"
            self._commanding = False

    def _takeoff_step(self, obs: Observation, vehicle: VehicleView, autopilot: Autopilot,
                      step: Step) -> None:
        startup = self._startup
        assert startup is not None and startup.ground is not None
        now = obs.now
        config = self.config
        guided = autopilot.is_guided(vehicle.custom_mode)
        if not vehicle.armed and (self._refused or self._schedule.latest() is None):
            self._startup = None
            self.phase = "refused" if self._refused else "waiting"
            self._message = ("refused: " + "; ".join(v.describe() for v in self._refused)
                             if self._refused else "take-off abandoned: no trajectory to fly")
            step.setpoint = self._idle_setpoint(vehicle, autopilot)
            return

        if startup.stage == "stream":
            # PX4: OFFBOARD only after more than stream_before_mode_s of setpoints (>= 2 Hz)
            if startup.stream_since is None:
                startup.stream_since = now
            self._message = f"streaming setpoints before requesting {autopilot.guided_mode_name}"
            if now - startup.stream_since > autopilot.stream_before_mode_s + 0.5:
                startup.stage = "mode"
        if startup.stage == "mode":
            if guided:
                if startup.guided_since is None:
                    startup.guided_since = now
                if now - startup.guided_since >= config.mode_settle_s:
                    startup.stage = "arm"
            else:
                startup.guided_since = None
                if MAV_CMD_DO_SET_MODE not in self._awaiting and (
                    now - startup.last_request >= config.retry_s
                ):
                    if startup.mode_requests >= config.max_mode_requests:
                        self._give_up(f"{autopilot.guided_mode_name} not taken after "
                                      f"{startup.mode_requests} requests", vehicle, autopilot,
                                      step)
                        return
                    startup.mode_requests += 1
                    self._command(step, autopilot.set_mode_command(autopilot.guided_mode), now)
                self._message = (f"requesting {autopilot.guided_mode_name} (request "
                                 f"{startup.mode_requests})")
        if startup.stage == "arm":
            if not guided:
                startup.stage = "mode"  # reverted before we armed: it is requested again
                startup.guided_since = None
                self._message = f"{autopilot.guided_mode_name} was reverted: requesting again"
            elif vehicle.armed:
                self._commanding = True  # from now on a mode change is a pilot's
                if self._airborne(vehicle):
                    startup.stage = "done"
                else:
                    startup.ground = vehicle.position.copy()
                    startup.stage = "takeoff" if autopilot.takeoff_command else "climb"
            else:
                if MAV_CMD_COMPONENT_ARM_DISARM not in self._awaiting and (
                    now - startup.last_request >= min(config.retry_s, 1.0)
                ):
                    if startup.arm_requests >= config.max_arm_requests:
                        self._give_up(f"arming refused {startup.arm_requests} times", vehicle,
                                      autopilot, step)
                        return
                    startup.arm_requests += 1
                    self._command(step, arm_command(True), now)
                self._message = f"arming (request {startup.arm_requests})"
        if startup.stage == "takeoff_failed":
            self._message = "take-off refused: waiting for the vehicle to disarm, then again"
            if not vehicle.armed:
                startup.takeoff_attempts += 1
                if startup.takeoff_attempts >= config.max_takeoff_attempts:
                    self._give_up(f"take-off failed {startup.takeoff_attempts} times", vehicle,
                                  autopilot, step)
                    return
                startup.stage = "mode"
                startup.guided_since = None
                startup.takeoff_sent = None
        if startup.stage == "takeoff":
            if startup.takeoff_sent is None:
                startup.takeoff_sent = now
                self._command(step, autopilot.takeoff(config.takeoff_altitude), now)
            self._message = f"taking off to {config.takeoff_altitude:g} m"
        if startup.stage == "climb":
            self._climb_step(now, vehicle, autopilot, startup, step)
        if startup.stage == "done":
            self._startup = None
            self._take_control(now, vehicle)
            self._fly(obs, vehicle, step)
            return
        if startup.stage in ("stream", "mode", "arm") and autopilot.stream_before_mode_s > 0:
            yaw = self._yaw if config.yaw_mode != "ignore" else None
            step.setpoint = SetpointEnu(startup.ground, np.zeros(3), np.zeros(3), yaw)

    def _climb_step(self, now: float, vehicle: VehicleView, autopilot: Autopilot,
                    startup: _Startup, step: Step) -> None:
        config = self.config
        assert startup.ground is not None
        if startup.climb_started is None:
            startup.climb_started = now
        climbed = float(vehicle.position[2] - startup.ground[2])
        self._message = f"climbing: {climbed:.1f} of {config.takeoff_altitude:g} m"
        climb_done = True
        if not autopilot.takeoff_command:
            # PX4: the setpoints climb, along an approach onto the hover point
            if self._hold is None:
                hover = startup.ground + np.array([0.0, 0.0, config.takeoff_altitude])
                self._join_from(now, State(startup.ground, np.zeros(3), np.zeros(3)), hover)
            self._emit(step, now, vehicle)
            climb_done = self._approach is not None and now >= self._approach.end_time
        settled = vehicle.velocity is None or abs(float(vehicle.velocity[2])) < 0.5
        if climb_done and climbed >= config.takeoff_altitude - 0.5 and settled and (
            self._airborne(vehicle)
        ):
            startup.stage = "done"
        elif now - startup.climb_started > config.takeoff_timeout:
            self._last_error = (f"the climb did not reach {config.takeoff_altitude:g} m "
                                f"within {config.takeoff_timeout:g} s")
            startup.stage = "done" if self._airborne(vehicle) else "climb"

    def _give_up(self, reason: str, vehicle: VehicleView, autopilot: Autopilot,
                 step: Step) -> None:
        self._last_error = f"auto_start gave up: {reason}"
        self._message = self._last_error
        self._startup = None
        self.phase = "waiting"
        # not again on this link session and trajectory: a new one, or a reconnection, retries
        self._gave_up = (vehicle.session, self._schedule.arrivals)
        step.setpoint = self._idle_setpoint(vehicle, autopilot)

    # ------------------------------------------------------------------------------ exit

    def _finish_exit_if_idle(self, why: str, confirmed: bool = True) -> None:
        if self._exit_action is None or self._exit_status.done:
            return
        if self._commanding and not confirmed:
            self._exit_status = ExitStatus(
                True, False, f"on_exit {self._exit_action}: not confirmed: {why}")
        elif not self._commanding:
            self._exit_status = ExitStatus(
                True, True, f"on_exit {self._exit_action}: nothing to do ({why}; the vehicle is "
                "not under ftop's control)")

    def _exit_step(self, obs: Observation, vehicle: VehicleView, autopilot: Autopilot,
                   step: Step) -> None:
        now = obs.now
        action = self._exit_action
        assert action is not None
        if self._exit_status.done:
            return
        if self._exit_started is None:
            self._exit_started = now
            guided = autopilot.is_guided(vehicle.custom_mode)
            flying = self.phase in _FLYING or self.phase == "taking_off"
            if not (self._commanding and guided and vehicle.armed and flying):
                self._commanding = False
                self._finish_exit_if_idle(f"phase {self.phase}")
                return
            state = self._source_state(now) or self._measured(vehicle)
            self._clear_source()
            self._hold = Stop(now, state.position, state.velocity, self.config.hold_deceleration)
            self.phase = "exiting"
        hold = self._hold
        assert hold is not None
        braking = now < hold.start_time + hold.braking_time
        state = hold.state(now)
        wanted = autopilot.land_mode if action == "land" else autopilot.hold_mode
        if wanted is None:
            # hold in the guided mode: brake, then a position-only target (no GUID_TIMEOUT)
            stop = hold.stop_position
            if braking:
                step.setpoint = SetpointEnu(state.position, state.velocity, state.acceleration,
                                            self._yaw)
            else:
                step.setpoint = SetpointEnu(stop, np.zeros(3), np.zeros(3), self._yaw,
                                            position_only=True)
            echo, mask = vehicle.target_position, vehicle.target_type_mask
            self._message = f"on exit: holding at {np.round(stop, 2).tolist()}"
            if not braking and echo is not None and mask is not None and (
                mask & IGNORE_VELOCITY == IGNORE_VELOCITY
                and float(np.linalg.norm(echo - stop)) < 0.05
            ):
                self._exit_status = ExitStatus(
                    True, True, "on_exit hold: the vehicle took a position-only target at "
                    f"{np.round(stop, 2).tolist()} (POSITION_TARGET_LOCAL_NED echo)")
                self._commanding = False
        else:
            name = autopilot.mode_name(wanted)
            self._message = f"on exit: switching to {name}"
            if autopilot.same_mode(vehicle.custom_mode, wanted):
                self._exit_status = ExitStatus(
                    True, True, f"on_exit {action}: the vehicle is in {name} (HEARTBEAT)")
                self._commanding = False
                return
            step.setpoint = SetpointEnu(state.position, state.velocity, state.acceleration,
                                        self._yaw)
            if MAV_CMD_DO_SET_MODE not in self._awaiting and (
                now - self._exit_last_request >= self.config.retry_s
            ):
                self._exit_last_request = now
                self._command(step, autopilot.set_mode_command(wanted), now)
        if not self._exit_status.done and now - self._exit_started > self.config.exit_timeout:
            self._exit_status = ExitStatus(True, False, f"on_exit {action}: not confirmed "
                                           f"within {self.config.exit_timeout:g} s")

    # ---------------------------------------------------------------------------- status

    def _status(self, obs: Observation, vehicle: VehicleView | None) -> TrackerStatus:
        autopilot = self._autopilot
        horizontal = vertical = math.nan
        vector = (math.nan, math.nan, math.nan)
        reference = self._reference_at_measurement
        if vehicle is not None and vehicle.position is not None and reference is not None and (
            self.phase in (*_FLYING, "exiting", "taking_off")
        ):
            error = vehicle.position - reference.position
            horizontal = float(math.hypot(error[0], error[1]))
            vertical = float(error[2])
            vector = (float(error[0]), float(error[1]), float(error[2]))
        self._reference_at_measurement = None
        flown = self._flown if self.phase == "tracking" else None
        latest = self._schedule.latest()
        sortie = self._sortie
        mission = latest is not None and latest.mission is not None
        return TrackerStatus(
            phase=self.phase,
            message=self._message,
            link_up=vehicle is not None,
            autopilot=autopilot.name if autopilot else "",
            mode=autopilot.mode_name(vehicle.custom_mode) if autopilot and vehicle else "",
            custom_mode=vehicle.custom_mode if vehicle else 0,
            armed=bool(vehicle.armed) if vehicle else False,
            trajectory_id=flown.trajectory_id if flown else 0,
            last_error=self._last_error,
            last_command=self._last_command,
            last_command_id=self._last_command_id,
            last_command_result=self._last_command_result,
            horizontal_error=horizontal,
            vertical_error=vertical,
            error_vector=vector,
            refused=self._refused,
            warnings=self._warnings,
            vehicle_limits=self._limits,
            refused_trajectory_id=self._refused_id,
            battery=vehicle.battery if vehicle else None,
            endurance=sortie.estimate,
            sortie=sortie.sorties if mission or sortie.swaps else 0,
            swaps=sortie.swaps,
            early_returns=sortie.early_returns,
            schedule_shift=sortie.shift,
            landing_error=sortie.landing_error,
        )
