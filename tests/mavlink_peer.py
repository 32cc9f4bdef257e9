"""A ground-station-like MAVLink peer for tests: real pymavlink bytes over UDP or TCP loopback.

One object, one thread (pymavlink is not thread-safe): every wait pumps the link, records each
message with its arrival time (monotonic seconds) and sends our HEARTBEAT at 1 Hz, as a
companion computer would. The same calls drive the real ArduCopter / PX4 SITL and ftop's
sitl_vehicle, so that differential tests compare like with like.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from pymavlink import mavutil

mavlink = mavutil.mavlink

#: Our own ids: a companion computer (MAV_COMP_ID_ONBOARD_COMPUTER).
PEER_SYSTEM_ID = 245
PEER_COMPONENT_ID = 191


@dataclass
class Received:
    """A message and the monotonic time it arrived at."""

    time: float
    message: Any


class MavlinkPeer:
    """A pymavlink connection with recording, heartbeats and request/answer helpers."""

    def __init__(self, url: str, *, source_system: int = PEER_SYSTEM_ID):
        self.url = url
        self.connection = mavutil.mavlink_connection(
            url, source_system=source_system, source_component=PEER_COMPONENT_ID,
            autoreconnect=True,
        )
        self.connection.mav.robust_parsing = True
        self.log: list[Received] = []
        self.target_system = 1
        self.target_component = 1
        self._next_heartbeat = 0.0

    def close(self) -> None:
        self.connection.close()

    def __enter__(self) -> MavlinkPeer:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # -- the pump --------------------------------------------------------------------------
    def _heartbeat_if_due(self, now: float) -> None:
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + 1.0
            try:
                self.connection.mav.heartbeat_send(
                    mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                    mavlink.MAV_STATE_ACTIVE,
                )
            except OSError:
                pass  # udpin before the first packet: nowhere to send yet

    def pump(self, duration: float) -> None:
        """Receive (and heartbeat) for ``duration`` seconds."""
        self.wait(lambda: None, duration, what="")

    def wait(self, condition: Callable[[], Any], timeout: float, *, what: str,
             step: Callable[[], None] | None = None) -> Any:
        """Pump until ``condition()`` is truthy; TimeoutError naming ``what`` after timeout.

        ``step`` runs between receives (for example to stream setpoints). With ``what=""`` a
        timeout just returns None.
        """
        deadline = time.monotonic() + timeout
        while True:
            value = condition()
            if value:
                return value
            now = time.monotonic()
            if now >= deadline:
                if what:
                    raise TimeoutError(f"timed out after {timeout:g} s waiting for {what}")
                return None
            self._heartbeat_if_due(now)
            if step is not None:
                step()
            message = self.connection.recv_match(blocking=True, timeout=0.01)
            while message is not None:
                self._record(message)
                message = self.connection.recv_match(blocking=False)

    def _record(self, message: Any) -> None:
        if message.get_type() == "BAD_DATA":
            return
        self.log.append(Received(time.monotonic(), message))

    # -- reading the log -------------------------------------------------------------------
    def messages(self, kind: str, since: float = 0.0) -> list[Any]:
        """Recorded messages of type ``kind`` (from the vehicle) that arrived after ``since``."""
        return [r.message for r in self.log if r.time >= since and r.message.get_type() == kind
                and r.message.get_srcSystem() == self.target_system]

    def timed(self, kind: str, since: float = 0.0) -> list[Received]:
        """Like :meth:`messages`, with arrival times."""
        return [r for r in self.log if r.time >= since and r.message.get_type() == kind
                and r.message.get_srcSystem() == self.target_system]

    def last(self, kind: str, since: float = 0.0) -> Any | None:
        found = self.messages(kind, since)
        return found[-1] if found else None

    def wait_message(self, kind: str, timeout: float, *, since: float | None = None,
                     where: Callable[[Any], bool] = lambda m: True) -> Any:
        """The first message of ``kind`` after ``since`` (default: now) that satisfies ``where``."""
        start = time.monotonic() if since is None else since

        def found() -> Any:
            for message in self.messages(kind, start):
                if where(message):
                    return message
            return None

        return self.wait(found, timeout, what=kind)

    def heartbeat(self, timeout: float = 5.0) -> Any:
        return self.wait_message("HEARTBEAT", timeout, where=lambda m: m.get_srcComponent() == 1)

    def mode(self, timeout: float = 3.0) -> int:
        """custom_mode of the next HEARTBEAT."""
        return int(self.heartbeat(timeout).custom_mode)

    def armed(self, timeout: float = 3.0) -> bool:
        beat = self.heartbeat(timeout)
        return bool(beat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    # -- commands --------------------------------------------------------------------------
    def command(self, command: int, *params: float, timeout: float = 5.0) -> int:
        """COMMAND_LONG; returns the COMMAND_ACK result (TimeoutError without an ACK)."""
        values = [float(p) for p in params] + [0.0] * (7 - len(params))
        sent = time.monotonic()
        self.connection.mav.command_long_send(
            self.target_system, self.target_component, command, 0, *values
        )
        ack = self.wait_message("COMMAND_ACK", timeout, since=sent,
                                where=lambda m: m.command == command)
        return int(ack.result)

    def set_mode(self, custom_mode: int, timeout: float = 5.0) -> int:
        """MAV_CMD_DO_SET_MODE with the custom mode; returns the ACK result."""
        return self.command(mavlink.MAV_CMD_DO_SET_MODE,
                            mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode,
                            timeout=timeout)

    def arm(self, arm: bool = True, force: bool = False) -> int:
        return self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if arm else 0.0,
                            21196.0 if force else 0.0)

    def takeoff(self, altitude: float) -> int:
        return self.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan,
                            altitude)

    def set_interval(self, message_id: int, rate_hz: float) -> int:
        interval = 1e6 / rate_hz if rate_hz > 0 else -1
        return self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, message_id, interval)

    # -- parameters ------------------------------------------------------------------------
    def param_read(self, name: str, timeout: float = 3.0) -> Any | None:
        """PARAM_VALUE for ``name`` (PARAM_REQUEST_READ), or None if none comes."""
        sent = time.monotonic()
        self.connection.mav.param_request_read_send(
            self.target_system, self.target_component, name.encode(), -1
        )
        return self.wait(lambda: next((m for m in self.messages("PARAM_VALUE", sent)
                                       if m.param_id == name), None), timeout, what="")

    def param_set(self, name: str, value: float, param_type: int = mavlink.MAV_PARAM_TYPE_REAL32,
                  timeout: float = 3.0) -> Any | None:
        """PARAM_SET; the PARAM_VALUE answering it, or None."""
        sent = time.monotonic()
        self.connection.mav.param_set_send(
            self.target_system, self.target_component, name.encode(), value, param_type
        )
        return self.wait(lambda: next((m for m in self.messages("PARAM_VALUE", sent)
                                       if m.param_id == name), None), timeout, what="")

    # -- setpoints -------------------------------------------------------------------------
    def setpoint(self, type_mask: int, position: Iterable[float] = (0, 0, 0),
                 velocity: Iterable[float] = (0, 0, 0),
                 acceleration: Iterable[float] = (0, 0, 0), yaw: float = 0.0,
                 yaw_rate: float = 0.0, frame: int = mavlink.MAV_FRAME_LOCAL_NED) -> None:
        """SET_POSITION_TARGET_LOCAL_NED (NED metres, m/s, m/s^2)."""
        x, y, z = position
        vx, vy, vz = velocity
        ax, ay, az = acceleration
        self.connection.mav.set_position_target_local_ned_send(
            int(time.monotonic() * 1000) & 0xFFFFFFFF, self.target_system,
            self.target_component, frame, type_mask, x, y, z, vx, vy, vz, ax, ay, az, yaw,
            yaw_rate,
        )
