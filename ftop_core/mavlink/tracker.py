"""The tracker without ROS: the MAVLink link, the flight state machine and the approach planner.

:class:`Tracker` wires :class:`.connection.MavlinkLink` (the I/O thread) to
:class:`.flight.FlightController`: at every setpoint tick, in the I/O thread, it reads the
link's telemetry (converted to ENU by :mod:`.frames`), runs one controller step at the time of
the caller's clock (tracker_node passes the ROS node clock, so ``use_sim_time`` works), sends
the step's commands and parameter reads, hands approach plans to a worker thread (an SOCP must
not delay the setpoint stream), and returns the step's setpoint to the link, which writes it as
SET_POSITION_TARGET_LOCAL_NED. Each tick ends with a :class:`TickRecord` for the caller (the
node publishes pose, setpoint, tracking error and state from it).

The setpoint's acceleration goes through :class:`.feedforward.Feedforward` (``auto``: corrected
on PX4 for its velocity loop's D term, MPC_XY_VEL_D_ACC read from the vehicle, and the drag
that :class:`.feedforward.DragEstimator` finds in the autopilot's stamped telemetry).

Thread-safe methods: :meth:`Tracker.submit_trajectory`, :meth:`Tracker.set_stale`,
:meth:`Tracker.report_error`, :meth:`Tracker.update_config`,
:meth:`Tracker.request_exit`, :meth:`Tracker.exit_status`, :meth:`Tracker.latest`.
"""

from __future__ import annotations

import collections
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace

from ..planning.transition import State
from .connection import DEFAULT_MESSAGE_RATES, MavlinkLink, ParameterResult, Telemetry
from .feedforward import DragEstimator, Feedforward, TelemetryDrag
from .flight import (
    ApproachOutcome,
    ApproachRequest,
    ExitStatus,
    FlightConfig,
    FlightController,
    Observation,
    TrackerStatus,
    VehicleView,
)
from .frames import ned_to_enu, yaw_ned_to_enu
from .link_guard import LinkGuard
from .manoeuvres import plan_approach
from .schedule import ScheduledTrajectory
from .setpoint import SetpointEnu, SetpointNed, to_ned

__all__ = ["PX4_DERIVATIVE_GAIN", "TickRecord", "Tracker", "vehicle_view"]

#: PX4's velocity-loop D gain on the measured acceleration (v1.16 default 0.2).
PX4_DERIVATIVE_GAIN = "MPC_XY_VEL_D_ACC"
#: PX4's attitude P gains (1/s): the tilt follows its setpoint with time constant 1 / P.
PX4_ATTITUDE_GAINS = ("MC_ROLL_P", "MC_PITCH_P")


def vehicle_view(telemetry: Telemetry, fresh_age: float) -> VehicleView | None:
    """The controller's view (ENU) of a telemetry snapshot; None while the link is down."""
    if not telemetry.link_up or telemetry.autopilot is None:
        return None
    position = velocity = None
    age = float("inf")
    if telemetry.position_ned is not None and telemetry.position_time is not None:
        position = ned_to_enu(telemetry.position_ned)
        velocity = ned_to_enu(telemetry.velocity_ned)
        # the age since the autopilot measured it (its time_boot_ms through the autopilot
        # clock), not since it arrived: the reference is sampled where the vehicle was then
        measured = telemetry.position_measured
        if measured is None:
            measured = telemetry.position_time
        age = max(0.0, telemetry.time - measured)
    yaw = yaw_ned_to_enu(telemetry.attitude[2]) if telemetry.attitude is not None else None
    target = telemetry.target
    return VehicleView(
        autopilot=int(telemetry.autopilot),
        custom_mode=int(telemetry.custom_mode),
        armed=telemetry.armed,
        landed_state=telemetry.landed_state,
        position=position,
        velocity=velocity,
        position_age=age,
        fresh=telemetry.position_fresh(fresh_age),
        yaw=yaw,
        session=(telemetry.link_changes + 1) // 2,
        target_type_mask=None if target is None else target.type_mask,
        target_position=None if target is None else ned_to_enu(target.position),
        battery=telemetry.battery,
    )


@dataclass(frozen=True)
class TickRecord:
    """One setpoint tick: when (tracker clock), what was sent, the status, the telemetry."""

    time: float
    setpoint: SetpointEnu | None
    status: TrackerStatus
    telemetry: Telemetry
    vehicle: VehicleView | None


class _ApproachWorker:
    """Plans approaches in a thread of its own; the newest request supersedes older ones."""

    def __init__(self) -> None:
        self._condition = threading.Condition()
        self._pending: ApproachRequest | None = None
        self._results: collections.deque[ApproachOutcome] = collections.deque()
        self._stopping = False
        self._thread = threading.Thread(target=self._run, name="ftop-approach", daemon=True)
        self._thread.start()

    def submit(self, request: ApproachRequest) -> None:
        with self._condition:
            self._pending = request
            self._condition.notify()

    def take(self) -> list[ApproachOutcome]:
        results = []
        while self._results:
            results.append(self._results.popleft())
        return results

    def stop(self) -> None:
        with self._condition:
            self._stopping = True
            self._condition.notify()
        self._thread.join(timeout=2.0)

    def _run(self) -> None:
        while True:
            with self._condition:
                while self._pending is None and not self._stopping:
                    self._condition.wait()
                if self._stopping:
                    return
                request, self._pending = self._pending, None
            try:
                approach = plan_approach(
                    request.start, request.start_time, request.reference, request.limits,
                    vertical_speed_max=request.vertical_speed_max,
                    min_duration=request.min_duration,
                )
                outcome = ApproachOutcome(request.request_id, approach)
            except Exception as error:  # noqa: BLE001 - reported, never fatal
                outcome = ApproachOutcome(request.request_id, None, str(error))
            self._results.append(outcome)


class Tracker:
    """A running tracker (see the module docstring).

    Args:
        url: pymavlink connection string.
        system_id, component_id: our MAVLink ids.
        config: the state machine's settings (its ``setpoint_period`` sets the tick rate).
        clock: the tracker's clock, s (the ROS node clock in tracker_node).
        on_tick: called in the I/O thread with every :class:`TickRecord`.
        message_rates, link_timeout, thread_priority: passed to
            :class:`.connection.MavlinkLink` (``thread_priority``: SCHED_FIFO priority of the
            I/O thread, 0 for normal scheduling).
        guard: the link's signing and source filter (:class:`.link_guard.LinkGuard`); None:
            unsigned, locked on the first flight controller heard.
    """

    def __init__(
        self,
        url: str,
        *,
        system_id: int,
        component_id: int,
        config: FlightConfig,
        clock: Callable[[], float] = time.time,
        on_tick: Callable[[TickRecord], None] | None = None,
        message_rates: Mapping[int, float] = DEFAULT_MESSAGE_RATES,
        link_timeout: float = 3.0,
        thread_priority: int = 0,
        guard: LinkGuard | None = None,
    ) -> None:
        self.config = config
        self._clock = clock
        self._on_tick = on_tick
        self._controller = FlightController(config)
        self._trajectories: collections.deque[ScheduledTrajectory] = collections.deque()
        self._parameters: collections.deque[ParameterResult] = collections.deque()
        self._errors: collections.deque[str] = collections.deque(maxlen=10)
        self._tokens: set[int] = set()
        self._stale = False
        self._swap_reported = False
        self._exit_request: str | None = None
        self._exit_status = ExitStatus(False, False, "")
        self._latest: TickRecord | None = None
        self._evaluated_at = 0.0
        #: Seconds from the start of a tick (trajectory evaluation) to the setpoint's bytes
        #: written to the socket, last 2000 ticks (for benchmarks).
        self.latencies: collections.deque[float] = collections.deque(maxlen=2000)
        #: (tick start, bytes written) of the last 2000 setpoints, link clock (benchmarks).
        self.sent_times: collections.deque[tuple[float, float]] = collections.deque(maxlen=2000)
        self._worker = _ApproachWorker()
        self._drag = TelemetryDrag(DragEstimator())
        self._derivative_gain: float | None = None  # MPC_XY_VEL_D_ACC once read
        self._attitude_lead: float | None = None  # 1 / MC_ROLL_P, MC_PITCH_P once read
        self._gain_session: int | None = None
        self._feedforward = Feedforward()
        self.link = MavlinkLink(
            url,
            system_id=system_id,
            component_id=component_id,
            on_tick=self._tick,
            tick_rate_hz=1.0 / config.setpoint_period,
            on_setpoint_sent=self._sent,
            message_rates=message_rates,
            link_timeout=link_timeout,
            thread_priority=thread_priority,
            guard=guard,
        )

    def start(self) -> Tracker:
        """Start the I/O thread."""
        self.link.start()
        return self

    def stop(self) -> None:
        """Stop the I/O thread and the approach worker."""
        self.link.stop()
        self._worker.stop()

    def submit_trajectory(self, entry: ScheduledTrajectory) -> None:
        """A trajectory received (thread-safe); it is judged and scheduled at the next tick."""
        self._trajectories.append(entry)

    def report_error(self, error: str) -> None:
        """An error found by the caller, shown as the status's last error (thread-safe)."""
        self._errors.append(str(error))

    def update_config(self, config: FlightConfig) -> None:
        """New settings, used from the next tick on (the tick rate stays as it was)."""
        self.config = config
        self._controller.config = config

    def report_swap(self) -> None:
        """Someone swapped the battery (thread-safe); the sortie goes on at the next tick."""
        self._swap_reported = True

    def set_stale(self, stale: bool) -> None:
        """Whether the trajectory source is stale (thread-safe)."""
        self._stale = bool(stale)

    def request_exit(self, action: str) -> None:
        """Start the on-exit action (thread-safe); poll :meth:`exit_status`."""
        if action not in ("hold", "land"):
            raise ValueError(f"on_exit must be hold or land, got {action!r}")
        self._exit_request = action

    def exit_status(self) -> ExitStatus:
        """The on-exit action's progress (thread-safe)."""
        return self._exit_status

    def feedforward(self) -> Feedforward:
        """The acceleration feed-forward in use (thread-safe snapshot)."""
        return self._feedforward

    @property
    def drag_estimator(self) -> DragEstimator:
        """The drag estimator (read its ``coefficient`` and ``weight``; I/O thread writes)."""
        return self._drag.estimator

    def latest(self) -> TickRecord | None:
        """The last tick's record (thread-safe)."""
        return self._latest

    # ------------------------------------------------------------------------ I/O thread

    def _tick(self, link_now: float) -> SetpointNed | None:
        self._evaluated_at = self.link.now()
        now = self._clock()
        telemetry = self.link.telemetry()
        vehicle = vehicle_view(telemetry, self.config.fresh_age)
        self._update_feedforward(vehicle)
        if self._exit_request is not None:
            self._controller.request_exit(self._exit_request)
        results = [r for r in self.link.take_command_results() if r.token in self._tokens]
        for result in results:
            self._tokens.discard(result.token)
        parameters = None
        while self._parameters:
            parameters = dict(self._parameters.popleft().values)
        errors = []
        while self._errors:
            errors.append(self._errors.popleft())
        trajectories = []
        while self._trajectories:
            trajectories.append(self._trajectories.popleft())
        step = self._controller.update(
            Observation(
                now=now,
                vehicle=vehicle,
                command_results=results,
                parameters=parameters,
                approaches=self._worker.take(),
                trajectories=trajectories,
                stale=self._stale,
                errors=errors,
                swap_reported=self._take_swap(),
            )
        )
        for command in step.commands:
            self._tokens.add(self.link.submit_command(command))
        if step.read_parameters:
            self.link.request_parameters(step.read_parameters, self._parameters.append)
        if step.approach is not None:
            self._worker.submit(step.approach)
        self._exit_status = self._controller.exit_status()
        record = TickRecord(now, step.setpoint, step.status, telemetry, vehicle)
        self._latest = record
        if self._on_tick is not None:
            self._on_tick(record)
        if step.setpoint is None:
            return None
        return to_ned(self._with_feedforward(step.setpoint, step.feedforward_state))

    def _update_feedforward(self, vehicle: VehicleView | None) -> None:
        """Feed the drag estimator; resolve the mode; read MPC_XY_VEL_D_ACC once per link."""
        for sample in self.link.take_samples():
            if sample.kind == "attitude":
                self._drag.add_attitude(sample.boot_time, sample.values)
            else:
                self._drag.add_velocity(sample.boot_time, sample.values)
        autopilot = self._controller.autopilot
        wanted = self.config.acceleration_feedforward
        compensated = wanted == "compensated" or (
            wanted == "auto" and autopilot is not None and autopilot.name == "px4")
        if not compensated:
            self._feedforward = Feedforward()
            self._controller.feedforward_lead = 0.0
            self._controller.hold_lead = 0.0
            return
        if autopilot is not None and autopilot.name == "px4" and vehicle is not None and (
            self._gain_session != vehicle.session
        ):
            self._gain_session = vehicle.session
            self.link.request_parameters(
                [PX4_DERIVATIVE_GAIN, *PX4_ATTITUDE_GAINS], self._gain_read)
        px4 = autopilot is not None and autopilot.name == "px4"
        gain = self._derivative_gain if px4 else 0.0
        lead = self._attitude_lead if px4 else 0.0
        self._feedforward = Feedforward("compensated", float(gain or 0.0),
                                        self._drag.estimator.coefficient, float(lead or 0.0))
        self._controller.feedforward_lead = self._feedforward.lead
        # PX4 holds a setpoint until the next one comes (no propagation by its velocity, as
        # ArduCopter's GUIDED does): sample the trajectory half a period ahead
        self._controller.hold_lead = 0.5 * self.config.setpoint_period if px4 else 0.0

    def _gain_read(self, result: ParameterResult) -> None:
        value = result.values.get(PX4_DERIVATIVE_GAIN)
        if value is not None and 0.0 <= value <= 2.0:
            self._derivative_gain = float(value)
        gains = [result.values.get(name) for name in PX4_ATTITUDE_GAINS]
        if all(g is not None and 1.0 <= g <= 50.0 for g in gains):
            self._attitude_lead = 1.0 / min(gains)  # the slower axis' time constant

    def _with_feedforward(self, setpoint: SetpointEnu, ahead: State | None) -> SetpointEnu:
        feedforward = self._feedforward
        if setpoint.position_only or feedforward.mode != "compensated":
            return setpoint
        return replace(setpoint, acceleration=feedforward.apply(
            setpoint.acceleration, setpoint.velocity,
            None if ahead is None else ahead.acceleration,
            None if ahead is None else ahead.velocity))

    def _take_swap(self) -> bool:
        swapped, self._swap_reported = self._swap_reported, False
        return swapped

    def _sent(self, setpoint: object, sent_at: float) -> None:
        del setpoint
        self.latencies.append(sent_at - self._evaluated_at)
        self.sent_times.append((self._evaluated_at, sent_at))

