"""Flying sorties: land at the base, wait for a fresh battery, take off, rejoin (pure code).

A trajectory with a mission (Trajectory.msg ``has_mission``) holds the vehicle at rest at the
hover point above the base for loop times ``[turnaround_start, turnaround_start +
turnaround_duration)`` of every cycle. :class:`SortieFlight` is the part of the tracker's state
machine (:class:`.flight.FlightController`, which calls it at a few hooks) that uses that
window, with ``auto_start`` (the tracker arms and takes off by itself):

1. ``landing``: at the window's start (the vehicle at rest at the hover point), the
   autopilot's landing mode (ArduCopter LAND, PX4 AUTO.LAND: :attr:`.autopilot.Autopilot.
   land_mode`) descends vertically onto the base; no setpoints are sent.
2. ``landed``: on the ground (EXTENDED_SYS_STATE ON_GROUND, else the altitude); the distance to
   the base is checked against ``land_tolerance``; if the autopilot has not disarmed by
   itself after ``disarm_after_s``, it is disarmed (MAV_CMD_COMPONENT_ARM_DISARM).
3. ``awaiting_swap``: landed and disarmed until the state of charge rose ``swap_rise`` above
   its lowest value since the landing, or someone said the battery was swapped (the node's
   ``battery_swapped`` service). ``swap_overdue``: no swap within ``swap_timeout`` s: the
   vehicle stays landed and disarmed (only the service resumes it).
4. The take-off starts when it brings the vehicle back to the hover point as the turnaround
   ends (the last take-off's duration, 20 s before the first), not at once after the swap:
   hovering there earlier would only drain the fresh battery. It is the controller's
   ``auto_start`` sequence (``taking_off``: mode, arm,
   NAV_TAKEOFF or the PX4 climb), then the controller's join (``joining``) onto the trajectory.
   If the take-off would reach the trajectory after the end of the window, the schedule is
   shifted later by the delay (:meth:`SortieFlight.rejoin_schedule`): the trajectory is
   periodic, so the vehicle rejoins it at the end of the turnaround, every later time moved by
   the same delay, instead of cutting the cycle short.

Early return (``returning``): while tracking, the battery's remaining flight time to the
reserve (:class:`.battery.EnduranceEstimator`, from this flight's consumption) is compared
with the time to the next turnaround plus the landing (``landing_time_s``); when it would not
fit, the vehicle leaves the trajectory now on a feasible approach onto the hover point (the
controller's approach planner) and lands as above. The rejoin after the swap is the same.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from .autopilot import Autopilot, arm_command
from .battery import BatteryReading, EnduranceEstimate, EnduranceEstimator
from .protocol import MAV_CMD_COMPONENT_ARM_DISARM, MAV_LANDED_STATE_ON_GROUND
from .schedule import Mission, Schedule, ScheduledTrajectory
from .setpoint import SetpointEnu

if TYPE_CHECKING:  # pragma: no cover
    from .flight import FlightController, Observation, Step, VehicleView

__all__ = ["SORTIE_PHASES", "Mission", "SortieConfig", "SortieFlight", "turnaround_window"]

#: Phases of ``state`` while a sortie ends or the vehicle waits at the base.
SORTIE_PHASES = ("returning", "landing", "landed", "awaiting_swap", "swap_overdue")
#: A turnaround window counts as entered while tracking up to this long after its start, s.
_ENTERED_S = 2.0


@dataclass(frozen=True)
class SortieConfig:
    """Settings of sortie flying (SI units).

    Attributes:
        enabled: land at turnarounds (with ``auto_start``); False: hover through them.
        land_tolerance: a landing farther than this from the base (horizontal, m) is reported.
        swap_rise: a swap is a rise of the state of charge by this fraction.
        swap_timeout: s from disarming to giving up the swap (stays landed and disarmed).
        disarm_after_s: landed and still armed this long: disarm.
        landing_timeout: s from the landing mode to touching down before it is reported.
        landing_time_s: time budgeted for the descent on top of the rest of the sortie in the
            early-return check, s (0: the descent comes out of the reserve, as the planner
            counts it in the turnaround, not in ``sortie_time <= endurance (1 - reserve)``).
        capacity_mah: battery capacity for the estimator (0: use the percentage).
        rejoin_margin_s: the take-off reaches the hover point this long before it rejoins.
    """

    enabled: bool = True
    land_tolerance: float = 1.0
    swap_rise: float = 0.1
    swap_timeout: float = 600.0
    disarm_after_s: float = 5.0
    landing_timeout: float = 120.0
    landing_time_s: float = 0.0
    capacity_mah: float = 0.0
    rejoin_margin_s: float = 3.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.landing_time_s) and self.landing_time_s >= 0):
            raise ValueError(f"landing_time_s must be finite and >= 0, got "
                             f"{self.landing_time_s}")
        for name in ("land_tolerance", "swap_rise", "swap_timeout", "disarm_after_s",
                     "landing_timeout", "rejoin_margin_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if not (math.isfinite(self.capacity_mah) and self.capacity_mah >= 0):
            raise ValueError(f"capacity_mah must be >= 0, got {self.capacity_mah}")


def turnaround_window(entry: ScheduledTrajectory, t: float) -> tuple[int, float, float] | None:
    """The turnaround window of ``entry`` that ``t`` is in: (cycle index, start, end); or None.

    Cycle ``k`` has its window at ``start_time + transition_duration + turnaround_start + k
    period`` (absolute s); the transition prefix has none.
    """
    mission = entry.mission
    if mission is None:
        return None
    loop_start = entry.start_time + entry.trajectory.transition_duration
    u = t - loop_start - mission.turnaround_start
    if t < loop_start:
        return None
    k = math.floor(u / entry.period)
    start = loop_start + mission.turnaround_start + k * entry.period
    end = start + mission.turnaround_duration
    return (k, start, end) if start <= t < end else None


def next_turnaround(entry: ScheduledTrajectory, t: float) -> float:
    """Start of the first turnaround window of ``entry`` at or after ``t`` (inf: none)."""
    mission = entry.mission
    if mission is None:
        return math.inf
    loop_start = entry.start_time + entry.trajectory.transition_duration
    first = loop_start + mission.turnaround_start
    k = max(0, math.ceil((t - first) / entry.period))
    return first + k * entry.period


def shifted(schedule: Schedule, delay: float) -> Schedule:
    """Every trajectory of ``schedule`` started ``delay`` s later (arrival order kept)."""
    entries = tuple(replace(e, start_time=e.start_time + delay) for e in schedule.entries)
    return Schedule(entries, schedule.arrivals)


class SortieFlight:
    """The sortie part of the state machine (module docstring); owned by the controller."""

    def __init__(self, config: SortieConfig | None = None) -> None:
        self.config = config or SortieConfig()
        self.phase: str | None = None  # one of SORTIE_PHASES while active
        self.sorties = 1  # the sortie flown (or waited for)
        self.swaps = 0
        self.early_returns = 0
        self.shift = 0.0  # total delay the schedule was shifted by, s
        self.landing_error = math.nan  # horizontal distance of the last landing to the base, m
        self.estimate: EnduranceEstimate | None = None
        self._estimator = EnduranceEstimator(capacity_mah=self.config.capacity_mah)
        self._handled: tuple[int, int] | None = None  # (entry sequence, cycle) landed for
        self._window_end: float | None = None  # end of the turnaround being waited through
        self._entry: ScheduledTrajectory | None = None
        self._mission: Mission | None = None
        self._since = 0.0
        self._lowest = math.nan
        self._mode_requested = -math.inf
        self._disarm_requested = -math.inf
        self._swap_reported = False
        self._swapped: str | None = None  # how the swap was seen, until the take-off starts
        self._takeoff_s = 20.0  # a take-off to the hover point takes this long (then measured)
        self._takeoff_started: float | None = None
        self._rejoin = False
        self._message = ""

    @property
    def active(self) -> bool:
        """A sortie phase runs (the controller hands its steps here)."""
        return self.phase is not None

    @property
    def message(self) -> str:
        """What the sortie part is doing (shown on ``state``)."""
        return self._message

    @property
    def rejoining(self) -> bool:
        """A take-off after a swap is under way; its join is a rejoin."""
        return self._rejoin

    def report_swap(self) -> None:
        """Someone says the battery was swapped (the ``battery_swapped`` service)."""
        self._swap_reported = True

    # ----------------------------------------------------------------------- battery

    def observe_battery(self, reading: BatteryReading | None, airborne: bool,
                        mission: Mission | None) -> None:
        """Feed a reading (airborne: into this flight's consumption)."""
        if mission is not None and (self._estimator.endurance_s != mission.endurance_s
                                    or self._estimator.reserve != mission.reserve):
            self._estimator.configure(mission.endurance_s, mission.reserve)
        if reading is None:
            return
        if airborne:
            self._estimator.add(reading)
        self.estimate = self._estimator.estimate()

    # ---------------------------------------------------------------------- the hooks

    def after_tracking(self, controller: FlightController, obs: Observation,
                       vehicle: VehicleView, autopilot: Autopilot, step: Step) -> None:
        """While tracking: start the landing at a turnaround window, or return early."""
        flown = controller._flown
        if not self.config.enabled or not controller.config.auto_start or flown is None or (
            flown.mission is None or controller.phase != "tracking"
        ):
            return
        now = obs.now
        window = turnaround_window(flown, now)
        if window is not None:
            key = (flown.sequence, window[0])
            # only a window entered while tracking ends the sortie: a vehicle that joined in
            # the middle of one (the first take-off) hovers to its end, as the plan does
            if key != self._handled and now - window[1] <= _ENTERED_S:
                self._handled = key
                self._window_end = window[2]
                self._start_landing(controller, now, flown, step)
            return
        estimate = self.estimate
        if estimate is None or not estimate.measured:
            return
        to_turnaround = next_turnaround(flown, now) - now
        needed = to_turnaround + self.config.landing_time_s
        if estimate.usable_time < needed:
            turnaround = next_turnaround(flown, now)
            k = turnaround_window(flown, turnaround + 1e-6)
            self._handled = (flown.sequence, k[0]) if k else None
            self._window_end = turnaround + flown.mission.turnaround_duration
            self.early_returns += 1
            self.phase = "returning"
            self._entry, self._mission = flown, flown.mission
            self._since = now
            state = controller._source_state(now) or controller._measured(vehicle)
            controller._join_from(now, state, flown.mission.hover)
            controller.phase = "returning"
            self._message = (
                f"returning early: {estimate.usable_time:.0f} s of battery to the reserve, "
                f"{needed:.0f} s needed (sortie {self.sorties}; {to_turnaround:.0f} s to the "
                "turnaround + the landing)")
            controller._message = self._message
            controller._emit(step, now, vehicle)

    def _start_landing(self, controller: FlightController, now: float,
                       flown: ScheduledTrajectory | None, step: Step) -> None:
        if flown is not None:
            self._entry, self._mission = flown, flown.mission
        self.phase = "landing"
        controller.phase = "landing"
        controller._clear_source()
        self._since = now
        self._mode_requested = -math.inf
        self._message = f"landing at the base (end of sortie {self.sorties})"
        controller._message = self._message
        del step

    def step(self, controller: FlightController, obs: Observation, vehicle: VehicleView,
             autopilot: Autopilot, step: Step) -> None:
        """One step of an active sortie phase."""
        now = obs.now
        config = self.config
        guided = autopilot.is_guided(vehicle.custom_mode)
        landing_mode = autopilot.same_mode(vehicle.custom_mode, autopilot.land_mode)
        mission = self._mission
        assert mission is not None
        if self.phase == "returning":
            if not guided:
                self._pilot(controller, vehicle, autopilot)
                return
            controller._emit(step, now, vehicle)
            approach = controller._approach
            distance = float(np.linalg.norm(vehicle.position - mission.hover))
            speed = 0.0 if vehicle.velocity is None else float(np.linalg.norm(vehicle.velocity))
            if approach is not None and now >= approach.end_time and distance < 1.0 and (
                speed < 0.3
            ):
                self._start_landing(controller, now, None, step)
            return
        if self.phase == "landing":
            if not (guided or landing_mode):
                self._pilot(controller, vehicle, autopilot)
                return
            on_ground = (vehicle.landed_state == MAV_LANDED_STATE_ON_GROUND
                         if vehicle.landed_state else float(vehicle.position[2]) < 0.3)
            if not landing_mode and now - self._mode_requested >= controller.config.retry_s:
                self._mode_requested = now
                controller._command(step, autopilot.set_mode_command(autopilot.land_mode), now)
            if guided:
                # until the landing mode is confirmed: hold at the hover point
                step.setpoint = SetpointEnu(mission.hover, np.zeros(3), np.zeros(3),
                                            controller._yaw)
            if (on_ground or not vehicle.armed) and landing_mode:
                self.phase = "landed"
                self._since = now
                error = vehicle.position[:2] - mission.base[:2]
                self.landing_error = float(math.hypot(error[0], error[1]))
                self._lowest = math.nan
                self._message = (f"landed {self.landing_error:.2f} m from the base (sortie "
                                 f"{self.sorties} ended)")
                controller.phase, controller._message = self.phase, self._message
                return  # one step in `landed`, on `state` even if the autopilot disarmed
            elif now - self._since > config.landing_timeout:
                self._message = (f"landing: not on the ground after {config.landing_timeout:g}"
                                 " s")
            else:
                self._message = (f"landing at the base: {float(vehicle.position[2]):.1f} m "
                                 "above it")
        if self.phase == "landed":
            controller._commanding = vehicle.armed
            where = (f"{self.landing_error:.2f} m from the base" +
                     ("" if self.landing_error <= config.land_tolerance else
                      f" (beyond the tolerance {config.land_tolerance:g} m)"))
            if vehicle.armed:
                if now - self._since >= config.disarm_after_s and (
                    MAV_CMD_COMPONENT_ARM_DISARM not in controller._awaiting
                    and now - self._disarm_requested >= controller.config.retry_s
                ):
                    self._disarm_requested = now
                    controller._command(step, arm_command(False), now)
                self._message = f"landed {where}: waiting for the vehicle to disarm"
            else:
                self.phase = "awaiting_swap"
                self._since = now
                self._swap_reported = False
                self._message = f"landed {where}, disarmed: waiting for the battery swap"
        if self.phase in ("awaiting_swap", "swap_overdue"):
            controller._commanding = False
            remaining = vehicle.battery.remaining if vehicle.battery is not None else math.nan
            if math.isfinite(remaining):
                self._lowest = remaining if math.isnan(self._lowest) else min(self._lowest,
                                                                               remaining)
            rose = math.isfinite(remaining) and remaining >= self._lowest + config.swap_rise
            if vehicle.armed:
                self._pilot(controller, vehicle, autopilot)
                return
            if self._swapped is None and (
                self._swap_reported or (rose and self.phase == "awaiting_swap")
            ):
                self._swapped = ("reported by the battery_swapped service"
                                 if self._swap_reported else
                                 f"the charge rose from {self._lowest:.0%} to {remaining:.0%}")
                self._swap_reported = False
                self.swaps += 1
                self.sorties += 1
                self._estimator.reset()
            if self._swapped is not None:
                # take off just in time to be back at the hover point when the turnaround
                # ends (hovering there earlier only drains the fresh battery)
                end = self._window_end if self._window_end is not None else now
                takeoff_at = end - self._takeoff_s - config.rejoin_margin_s
                if now < takeoff_at:
                    self._message = (f"battery swapped ({self._swapped}): taking off in "
                                     f"{takeoff_at - now:.0f} s for sortie {self.sorties}")
                    controller.phase, controller._message = self.phase, self._message
                    return
                how, self._swapped = self._swapped, None
                self.phase = None
                self._rejoin = True
                self._takeoff_started = now
                controller._start_takeoff(obs, vehicle, autopilot, step)
                controller._message = (f"battery swapped ({how}): taking off for sortie "
                                       f"{self.sorties}")
                return
            waited = now - self._since
            if self.phase == "awaiting_swap" and waited > config.swap_timeout:
                self.phase = "swap_overdue"
            if self.phase == "swap_overdue":
                self._message = (f"no battery swap within {config.swap_timeout:g} s: staying "
                                 "landed and disarmed (call battery_swapped to go on)")
            else:
                self._message = (f"landed {self.landing_error:.2f} m from the base, disarmed: "
                                 f"waiting for the battery swap ({waited:.0f} of "
                                 f"{config.swap_timeout:g} s)")
        if self.phase is not None:
            controller.phase = self.phase
            controller._message = self._message

    def _pilot(self, controller: FlightController, vehicle: VehicleView,
               autopilot: Autopilot) -> None:
        self.phase = None
        self._rejoin = False
        controller._commanding = False
        controller._clear_source()
        controller.phase = "pilot"
        controller._message = (
            f"the mode changed to {autopilot.mode_name(vehicle.custom_mode)} or the vehicle "
            f"armed (not by ftop) during the sortie's end: stopped commanding")

    def rejoin_schedule(self, schedule: Schedule, now: float, position: np.ndarray,
                        speed: float) -> Schedule:
        """The schedule to rejoin after a take-off: shifted if the turnaround is over.

        ``position``: where the vehicle is; ``speed``: a speed to reach the hover point at.
        """
        if not self._rejoin:
            return schedule
        self._rejoin = False
        if self._takeoff_started is not None:
            self._takeoff_s = max(5.0, now - self._takeoff_started + 2.0)  # + the approach
            self._takeoff_started = None
        end, mission = self._window_end, self._mission
        if end is None or mission is None:
            return schedule
        reach = float(np.linalg.norm(position - mission.hover)) / max(speed, 0.5)
        ready = now + reach + self.config.rejoin_margin_s
        if ready <= end:
            self._message = "rejoining the trajectory in the turnaround: no delay"
            return schedule
        delay = ready - end
        self.shift += delay
        self._message = (f"rejoining the trajectory {delay:.1f} s late: the schedule is "
                         f"shifted by {delay:.1f} s (total {self.shift:.1f} s)")
        return shifted(schedule, delay)
