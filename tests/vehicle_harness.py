"""Drive ftop's simulated vehicle core faster than real time, through real MAVLink bytes.

Every message to the vehicle is packed by a ground-station-side pymavlink object and parsed
back, every message from it is packed by the vehicle and parsed by the test: what is checked
is what would cross the wire. Time is a number the harness advances (no clock, no sleep).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ftop_core.simulation.sitl_vehicle import SitlVehicle, VehicleConfig

LINK = "test-link"


class Harness:
    """One vehicle, one link, a virtual clock and a log of (time, message) received."""

    def __init__(self, config: VehicleConfig | None = None, start_time: float = 0.0):
        self.vehicle = SitlVehicle(config or VehicleConfig(), start_time=start_time)
        self.vehicle.add_link(LINK)
        self.time = float(start_time)
        self._gcs = mavlink2.MAVLink(None, srcSystem=245, srcComponent=191)
        self._to_vehicle = mavlink2.MAVLink(None)
        self._from_vehicle = mavlink2.MAVLink(None)
        self.log: list[tuple[float, Any]] = []

    def clone(self) -> Harness:
        """An independent copy of this harness and its vehicle (the log is not copied).

        pymavlink's MAVLink objects cannot be deep-copied; the copy gets new ones (message
        sequence numbers restart, which no test looks at).
        """
        vehicle = self.vehicle
        saved = (vehicle._encoder, self._gcs, self._to_vehicle, self._from_vehicle, self.log)
        vehicle._encoder = self._gcs = self._to_vehicle = self._from_vehicle = None
        self.log = []
        try:
            twin = copy.deepcopy(self)
        finally:
            (vehicle._encoder, self._gcs, self._to_vehicle, self._from_vehicle,
             self.log) = saved
        config = vehicle.config
        twin.vehicle._encoder = mavlink2.MAVLink(None, srcSystem=config.system_id,
                                                 srcComponent=config.component_id)
        twin._gcs = mavlink2.MAVLink(None, srcSystem=245, srcComponent=191)
        twin._to_vehicle = mavlink2.MAVLink(None)
        twin._from_vehicle = mavlink2.MAVLink(None)
        return twin

    # -- plumbing --------------------------------------------------------------------------
    def _wire_from_vehicle(self, message: Any) -> Any:
        parsed = self._from_vehicle.parse_buffer(self.vehicle.pack(message))
        assert parsed and len(parsed) == 1, parsed
        return parsed[0]

    def send(self, message: Any) -> list[Any]:
        """Deliver one message now; returns (and logs) the vehicle's immediate replies."""
        parsed = self._to_vehicle.parse_buffer(message.pack(self._gcs))
        assert parsed and len(parsed) == 1
        replies = [self._wire_from_vehicle(m) for _, m in
                   self.vehicle.handle(parsed[0], self.time, LINK)]
        self.log.extend((self.time, m) for m in replies)
        return replies

    def run(self, duration: float, *, step: float = 0.02,
            every: Callable[[float], None] | None = None, every_period: float = 0.1,
            until: Callable[[], bool] | None = None) -> bool:
        """Advance ``duration`` seconds (stopping early, returning True, once ``until()``).

        ``every(t)`` is called every ``every_period`` s (e.g. to stream setpoints).
        """
        end = self.time + duration
        next_call = self.time
        while self.time < end - 1e-9:
            if every is not None and self.time >= next_call - 1e-9:
                every(self.time)
                next_call += every_period
            self.time = min(end, self.time + step)
            self.vehicle.advance(self.time)
            self.log.extend((self.time, self._wire_from_vehicle(m))
                            for _, m in self.vehicle.due(self.time))
            if until is not None and until():
                return True
        return until is not None and until()

    # -- reading ---------------------------------------------------------------------------
    def messages(self, kind: str, since: float = -math.inf) -> list[Any]:
        return [m for t, m in self.log if t >= since and m.get_type() == kind]

    def timed(self, kind: str, since: float = -math.inf) -> list[tuple[float, Any]]:
        return [(t, m) for t, m in self.log if t >= since and m.get_type() == kind]

    def last(self, kind: str) -> Any | None:
        found = self.messages(kind)
        return found[-1] if found else None

    def texts(self, since: float = -math.inf) -> list[str]:
        return [m.text for m in self.messages("STATUSTEXT", since)]

    @property
    def position(self) -> Any:
        """True ENU position (m)."""
        return self.vehicle.quad.position[0].copy()

    @property
    def velocity(self) -> Any:
        return self.vehicle.quad.velocity[0].copy()

    def heartbeat(self) -> Any:
        """A HEARTBEAT built now (what the next one on the wire says)."""
        return self._wire_from_vehicle(self.vehicle._heartbeat(self.time))

    # -- requests --------------------------------------------------------------------------
    def command(self, command: int, *params: float, use_int: bool = False) -> int:
        """COMMAND_LONG (or COMMAND_INT); returns the COMMAND_ACK result."""
        values = [float(p) for p in params] + [0.0] * (7 - len(params))
        if use_int:
            message = mavlink2.MAVLink_command_int_message(
                1, 1, 0, command, 0, 0, *values[:4], int(values[4]), int(values[5]), values[6])
        else:
            message = mavlink2.MAVLink_command_long_message(1, 1, command, 0, *values)
        acks = [m for m in self.send(message) if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1 and acks[0].command == command, acks
        return int(acks[0].result)

    def set_mode(self, custom_mode: int, sub_mode: int = 0) -> int:
        return self.command(176, 1, custom_mode, sub_mode)

    def arm(self, arm: bool = True) -> int:
        return self.command(400, 1.0 if arm else 0.0)

    def takeoff(self, altitude: float) -> int:
        return self.command(22, 0, 0, 0, math.nan, math.nan, math.nan, altitude)

    def set_interval(self, message_id: int, rate_hz: float) -> int:
        return self.command(511, message_id, 1e6 / rate_hz if rate_hz > 0 else -1)

    def setpoint(self, type_mask: int, position=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0),
                 acceleration=(0.0, 0.0, 0.0), yaw: float = 0.0, yaw_rate: float = 0.0,
                 frame: int = 1) -> None:
        """SET_POSITION_TARGET_LOCAL_NED (NED values)."""
        self.send(mavlink2.MAVLink_set_position_target_local_ned_message(
            int(self.time * 1000), 1, 1, frame, type_mask, *position, *velocity, *acceleration,
            yaw, yaw_rate))

    def param_read(self, name: str) -> Any | None:
        replies = self.send(mavlink2.MAVLink_param_request_read_message(1, 1, name.encode(), -1))
        return replies[0] if replies else None

    def param_set(self, name: str, value: float, param_type: int = 9) -> Any | None:
        replies = self.send(mavlink2.MAVLink_param_set_message(1, 1, name.encode(), value,
                                                               param_type))
        return replies[0] if replies else None

    # -- flight helpers --------------------------------------------------------------------
    def airborne(self, altitude: float = 5.0, *, wait_ready: bool = True) -> None:
        """ArduCopter: wait for the estimate, GUIDED, arm, take off, wait for the altitude."""
        if wait_ready:
            self.run(self.vehicle.autopilot.timing.ready_after + 0.1)
        assert self.set_mode(4) == 0
        assert self.arm() == 0
        assert self.takeoff(altitude) == 0
        assert self.run(20.0, until=lambda: abs(self.position[2] - altitude) < 0.05
                        and abs(self.velocity[2]) < 0.05)
