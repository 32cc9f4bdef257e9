"""A MAVLink peer for link tests: a pymavlink endpoint in a thread that plays a vehicle.

It sends HEARTBEATs (and LOCAL_POSITION_NED when asked to), answers COMMAND_LONG and
PARAM_REQUEST_READ according to the test's rules, and records every message it receives with
its receive time. Real bytes on loopback sockets; nothing of the code under test is replaced.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from typing import Any

os.environ.setdefault("MAVLINK20", "1")  # MAVLink 2, as the tracker speaks it

from pymavlink import mavutil  # noqa: E402


class Peer:
    """The vehicle end of a link (see the module docstring).

    Args:
        url: pymavlink connection string of this end (``udpout:`` to a tracker's ``udpin:``,
            ``tcpin:`` for a tracker's ``tcp:``).
        autopilot: HEARTBEAT.autopilot it reports.
        answer: command -> function(message) returning a MAV_RESULT, or None for no answer.
        parameters: name -> value it answers PARAM_REQUEST_READ with (absent: no answer).
        ignore_parameter_requests: how many PARAM_REQUEST_READ to drop before answering.
        position: the LOCAL_POSITION_NED it reports (m, NED).
        signing_key: sign what it sends with this key (pymavlink's own signing, link id 1),
            reading everything it receives.
    """

    def __init__(self, url: str, *, system_id: int = 1, autopilot: int = 3,
                 answer: dict[int, Callable[[Any], int | None]] | None = None,
                 parameters: dict[str, float] | None = None,
                 ignore_parameter_requests: int = 0, position_rate: float = 0.0,
                 position: tuple[float, float, float] = (1.0, 2.0, -3.0),
                 signing_key: bytes | None = None):
        self.url = url
        self.system_id = system_id
        self.autopilot = autopilot
        self.answer = answer or {}
        self.parameters = parameters or {}
        self.ignore_parameter_requests = ignore_parameter_requests
        self.position_rate = position_rate
        self.position = position
        self.signing_key = signing_key
        self.heartbeats = True
        self.custom_mode = 0
        self.base_mode = 1  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED; | 0x80 when armed
        self.received: list[tuple[float, Any]] = []
        #: functions of the pymavlink ``mav`` object, called once each from the peer's thread
        #: (e.g. ``lambda mav: mav.sys_status_send(...)``) to send extra messages.
        self.outbox: list[Callable[[Any], None]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.connection = None
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> Peer:
        self._thread.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=3)
        if self.connection is not None:
            self.connection.close()

    def send(self, function: Callable[[Any], None]) -> None:
        """Send a message from the peer's thread: ``function(mav)`` (thread-safe)."""
        with self._lock:
            self.outbox.append(function)

    def messages(self, kind: str) -> list[tuple[float, Any]]:
        with self._lock:
            return [(t, m) for t, m in self.received if m.get_type() == kind]

    def _run(self) -> None:
        self.connection = mavutil.mavlink_connection(
            self.url, source_system=self.system_id, source_component=1,
            dialect="ardupilotmega")
        if self.signing_key is not None:
            self.connection.setup_signing(self.signing_key, sign_outgoing=True, link_id=1,
                                          allow_unsigned_callback=lambda mav, message_id: True)
        heartbeat = position = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if self.heartbeats and now - heartbeat >= 0.5:
                heartbeat = now
                self.connection.mav.heartbeat_send(2, self.autopilot, self.base_mode,
                                                   self.custom_mode, 3)
            if self.position_rate and now - position >= 1.0 / self.position_rate:
                position = now
                self.connection.mav.local_position_ned_send(
                    int(now * 1000) & 0xFFFFFFFF, *self.position, 0.1, 0.2, -0.3)
            with self._lock:
                outgoing, self.outbox = self.outbox, []
            for send in outgoing:
                send(self.connection.mav)
            try:
                message = self.connection.recv_match(blocking=True, timeout=0.01)
            except OSError:
                message = None
            if message is None or message.get_type() == "BAD_DATA":
                continue
            with self._lock:
                self.received.append((time.monotonic(), message))
            kind = message.get_type()
            if kind == "COMMAND_LONG" and message.command in self.answer:
                result = self.answer[message.command](message)
                if result is not None:
                    self.connection.mav.command_ack_send(
                        message.command, result, 0, 0, message.get_srcSystem(),
                        message.get_srcComponent())
            elif kind == "PARAM_REQUEST_READ":
                if self.ignore_parameter_requests > 0:
                    self.ignore_parameter_requests -= 1
                    continue
                name = message.param_id
                name = name.decode() if isinstance(name, bytes) else name
                if name in self.parameters:
                    self.connection.mav.param_value_send(
                        name.encode(), self.parameters[name], 9, len(self.parameters), 0)
