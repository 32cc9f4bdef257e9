"""One MAVLink link to one vehicle, owned by one I/O thread (pymavlink is not thread-safe).

:class:`MavlinkLink` opens a pymavlink connection (``udpin:127.0.0.1:14550``, ``tcp:HOST:PORT``,
``udpout:``, ``tcpin:``, or a serial device ``/dev/...[,baud]``) and runs a thread that alone
reads and writes it:

- sends our HEARTBEAT at 1 Hz (MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, our own
  system and component ids);
- locks on the first flight controller it hears (HEARTBEAT with an autopilot other than
  MAV_AUTOPILOT_INVALID) and keeps its telemetry (:class:`Telemetry`: heartbeat fields,
  LOCAL_POSITION_NED, ATTITUDE, EXTENDED_SYS_STATE, the POSITION_TARGET_LOCAL_NED echo,
  STATUSTEXT, the battery of SYS_STATUS and BATTERY_STATUS, :mod:`.battery`);
- declares the link up on the vehicle's HEARTBEAT and lost when none came for
  ``link_timeout`` s; a TCP link that fails is reopened every ``reconnect_interval`` s; each
  time the link comes up it asks for the telemetry rates (MAV_CMD_SET_MESSAGE_INTERVAL);
- sends COMMAND_LONGs, matches their COMMAND_ACK (by command; IN_PROGRESS extends the wait;
  a missing ACK is resent with ``confirmation`` + 1) and reports a :class:`CommandResult`;
- reads parameters (PARAM_REQUEST_READ by name, with retries);
- calls ``on_tick(now)`` at ``tick_rate_hz`` on absolute deadlines (no drift) and sends the
  SET_POSITION_TARGET_LOCAL_NED it returns: the producer and the heartbeat share the thread,
  so if the producer hangs, our heartbeat stops too and the vehicle sees us gone.

The link speaks MAVLink 2 (pymavlink picks its protocol version from the
``MAVLINK20`` environment variable when it loads a dialect; importing this module sets it
unless the process chose otherwise). Times are seconds of ``clock`` (monotonic by
default). Other threads use the thread-safe methods (:meth:`telemetry`,
:meth:`submit_command`, :meth:`request_parameters`, :meth:`stop`); ``on_tick`` runs in the
I/O thread and may call them too.
"""

from __future__ import annotations

import collections
import math
import os

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink loads a dialect: MAVLink 2

import re
import select
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .battery import BatteryReading, battery_update
from .clock import AutopilotClock, ClockFit
from .link_guard import LinkGuard, LinkSecurity
from .protocol import (
    MAV_AUTOPILOT_INVALID,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_IN_PROGRESS,
    MAV_TYPE_GCS,
    MAV_TYPE_ONBOARD_CONTROLLER,
    MAVLINK_MSG_ID_ATTITUDE,
    MAVLINK_MSG_ID_BATTERY_STATUS,
    MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
    MAVLINK_MSG_ID_SYS_STATUS,
    CommandLong,
    command_name,
    result_name,
)
from .setpoint import SetpointNed, position_target_fields

__all__ = [
    "DEFAULT_MESSAGE_RATES",
    "CommandResult",
    "KinematicSample",
    "MavlinkLink",
    "ParameterResult",
    "PositionTarget",
    "Telemetry",
    "validate_url",
]

#: Telemetry the tracker asks for on every link-up, message id -> Hz.
DEFAULT_MESSAGE_RATES: Mapping[int, float] = {
    MAVLINK_MSG_ID_LOCAL_POSITION_NED: 25.0,
    MAVLINK_MSG_ID_ATTITUDE: 25.0,
    MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 10.0,
    MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
    MAVLINK_MSG_ID_SYS_STATUS: 2.0,
    MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
}

_NETWORK_URL = re.compile(r"^(udpin|udpout|udp|tcp|tcpin):([A-Za-z0-9._-]+):(\d+)$")
_SERIAL_URL = re.compile(r"^(/dev/[^,\s]+|COM\d+)(,\d+)?$")


def validate_url(url: str) -> str:
    """Return ``url`` if pymavlink can open it as a link; ValueError saying why not.

    Accepted: ``udpin:HOST:PORT`` (listen), ``udpout:HOST:PORT``, ``udp:HOST:PORT`` (= udpin),
    ``tcp:HOST:PORT`` (connect), ``tcpin:HOST:PORT`` (listen), ``/dev/DEVICE[,BAUD]``.
    """
    if not isinstance(url, str) or not url.strip():
        raise ValueError("mavlink_url must not be empty (e.g. udpin:127.0.0.1:14550)")
    match = _NETWORK_URL.match(url)
    if match:
        port = int(match.group(3))
        if not 1 <= port <= 65535:
            raise ValueError(f"mavlink_url {url!r}: port {port} outside 1..65535")
        return url
    if _SERIAL_URL.match(url):
        return url
    raise ValueError(
        f"mavlink_url {url!r} is not a pymavlink connection string: expected "
        "udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or /dev/DEVICE[,BAUD]"
    )


@dataclass(frozen=True)
class CommandResult:
    """Outcome of one COMMAND_LONG.

    Attributes:
        command: MAV_CMD number; result: MAV_RESULT of the final COMMAND_ACK, or None if no ACK
            came after every attempt; attempts: how many times it was sent; time: when the
            outcome was known (link clock, s); token: the id :meth:`MavlinkLink.submit_command`
            returned.
    """

    command: int
    result: int | None
    attempts: int
    time: float
    token: int

    @property
    def accepted(self) -> bool:
        """True if the vehicle answered MAV_RESULT_ACCEPTED."""
        return self.result == MAV_RESULT_ACCEPTED

    def describe(self) -> str:
        """E.g. ``COMPONENT_ARM_DISARM: ACCEPTED``."""
        return f"{command_name(self.command)}: {result_name(self.result)}"


@dataclass(frozen=True)
class ParameterResult:
    """Parameter values read from the vehicle (None: no PARAM_VALUE after every attempt)."""

    values: Mapping[str, float | None]
    time: float
    token: int


@dataclass(frozen=True)
class KinematicSample:
    """One LOCAL_POSITION_NED or ATTITUDE as the autopilot stamped it (for estimators).

    ``kind``: ``position`` (``values``: vx, vy, vz m/s NED) or ``attitude`` (roll, pitch, yaw
    rad); ``boot_time``: its ``time_boot_ms`` in s; ``measured``: that time on the link clock
    (:class:`.clock.AutopilotClock`), s.
    """

    kind: str
    boot_time: float
    measured: float
    values: tuple[float, float, float]


@dataclass(frozen=True)
class PositionTarget:
    """The vehicle's POSITION_TARGET_LOCAL_NED echo (what it accepted), NED."""

    time_boot_ms: int
    frame: int
    type_mask: int
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    yaw: float


@dataclass(frozen=True)
class Telemetry:
    """A snapshot of what the link knows about the vehicle (times: link clock, s; NED)."""

    time: float
    link_up: bool
    link_up_since: float | None
    link_changes: int  # increments at every link-up and link-loss
    system_id: int | None = None
    component_id: int | None = None
    autopilot: int | None = None
    vehicle_type: int | None = None
    base_mode: int = 0
    custom_mode: int = 0
    system_status: int = 0
    heartbeat_time: float | None = None
    landed_state: int | None = None
    position_ned: np.ndarray | None = None
    velocity_ned: np.ndarray | None = None
    position_time: float | None = None
    #: When the autopilot measured the position (its time_boot_ms mapped through the
    #: autopilot clock onto the link clock, s); the arrival time where no mapping exists.
    position_measured: float | None = None
    position_boot_time: float | None = None  # time_boot_ms of the position, s
    attitude: tuple[float, float, float] | None = None  # roll, pitch, yaw (rad, FRD in NED)
    body_rates: tuple[float, float, float] | None = None  # rad/s, FRD
    attitude_time: float | None = None
    attitude_measured: float | None = None  # as position_measured
    clock: ClockFit | None = None  # the autopilot clock's current fit
    target: PositionTarget | None = None
    target_time: float | None = None
    statustexts: tuple[tuple[float, int, str], ...] = ()
    connection_error: str = ""
    setpoints_sent: int = 0
    security: LinkSecurity | None = None  # signing and ignored senders (link_guard)
    battery: BatteryReading | None = None  # SYS_STATUS / BATTERY_STATUS (battery.py)

    @property
    def armed(self) -> bool:
        """HEARTBEAT.base_mode has MAV_MODE_FLAG_SAFETY_ARMED."""
        return bool(self.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)

    def position_fresh(self, max_age: float) -> bool:
        """A position received after the link came up and at most ``max_age`` s old."""
        return (
            self.link_up
            and self.position_time is not None
            and self.link_up_since is not None
            and self.position_time >= self.link_up_since
            and self.time - self.position_time <= max_age
        )


@dataclass
class _PendingCommand:
    token: int
    command: CommandLong
    on_result: Callable[[CommandResult], None] | None
    attempts: int = 0
    deadline: float = 0.0


@dataclass
class _PendingParameters:
    token: int
    names: list[str]
    on_done: Callable[[ParameterResult], None] | None
    values: dict[str, float | None] = field(default_factory=dict)
    attempts: int = 0
    deadline: float = 0.0


class MavlinkLink:
    """The I/O thread and its pymavlink connection (see the module docstring).

    Args:
        url: pymavlink connection string (:func:`validate_url`).
        system_id, component_id: our own MAVLink ids (a companion computer's).
        on_tick: called with the link clock's time at ``tick_rate_hz``; may return a setpoint
            to send. Exceptions in it are caught, counted and reported (the thread survives).
        on_setpoint_sent: called after a setpoint's bytes were written (setpoint, time).
        message_rates: telemetry to request on each link-up, message id -> Hz.
        heartbeat_period: our heartbeat interval, s.
        link_timeout: the link is lost after this long without the vehicle's HEARTBEAT, s.
        reconnect_interval: wait between attempts to (re)open the connection, s.
        command_timeout, command_attempts: ACK wait per attempt (s) and attempts per command.
        parameter_timeout, parameter_attempts: the same for PARAM_REQUEST_READ.
        clock: the time source (monotonic seconds).
        thread_priority: 0 (default): the I/O thread is scheduled like any other thread;
            1..99: it asks for SCHED_FIFO at this priority (Linux; needs CAP_SYS_NICE or an
            ``rtprio`` limit), so that setpoints leave on time when other processes saturate
            the cores. If that is refused the thread runs normally and :attr:`scheduling` says
            why (never silently).
        guard: signing and the vehicle's source (:class:`.link_guard.LinkGuard`); None: an
            unsigned link that locks on the first flight controller heard.
        timesync_period: TIMESYNC requests to the vehicle this often while the link is up, s
            (their answers and the messages' time_boot_ms feed :attr:`autopilot_clock`).
    """

    def __init__(
        self,
        url: str,
        *,
        system_id: int,
        component_id: int,
        on_tick: Callable[[float], SetpointNed | None] | None = None,
        tick_rate_hz: float = 20.0,
        on_setpoint_sent: Callable[[SetpointNed, float], None] | None = None,
        message_rates: Mapping[int, float] = DEFAULT_MESSAGE_RATES,
        heartbeat_period: float = 1.0,
        link_timeout: float = 3.0,
        reconnect_interval: float = 1.0,
        command_timeout: float = 1.0,
        command_attempts: int = 3,
        parameter_timeout: float = 1.0,
        parameter_attempts: int = 3,
        clock: Callable[[], float] = time.monotonic,
        thread_priority: int = 0,
        guard: LinkGuard | None = None,
        timesync_period: float = 0.5,
    ) -> None:
        self.url = validate_url(url)
        self.guard = guard if guard is not None else LinkGuard()
        if isinstance(thread_priority, bool) or not 0 <= int(thread_priority) <= 99:
            raise ValueError(f"thread_priority must be 0..99, got {thread_priority!r}")
        self._thread_priority = int(thread_priority)
        #: The I/O thread's SCHED_FIFO priority in effect once it runs (0: normal scheduling).
        self.realtime_priority = 0
        #: Why the requested SCHED_FIFO was refused ("" when it was not, or not requested).
        self.scheduling_refused = ""
        if not 1 <= int(system_id) <= 255 or not 0 <= int(component_id) <= 255:
            raise ValueError(f"system_id 1..255 and component_id 0..255, got "
                             f"{system_id}, {component_id}")
        if not (math.isfinite(tick_rate_hz) and tick_rate_hz > 0):
            raise ValueError(f"tick_rate_hz must be > 0, got {tick_rate_hz}")
        self.system_id = int(system_id)
        self.component_id = int(component_id)
        self._on_tick = on_tick
        self._tick_period = 1.0 / float(tick_rate_hz)
        self._on_setpoint_sent = on_setpoint_sent
        self._message_rates = dict(message_rates)
        self._heartbeat_period = float(heartbeat_period)
        self._link_timeout = float(link_timeout)
        self._reconnect_interval = float(reconnect_interval)
        self._command_timeout = float(command_timeout)
        self._command_attempts = int(command_attempts)
        self._parameter_timeout = float(parameter_timeout)
        self._parameter_attempts = int(parameter_attempts)
        self._clock = clock
        if not (math.isfinite(timesync_period) and timesync_period > 0):
            raise ValueError(f"timesync_period must be > 0, got {timesync_period}")
        self._timesync_period = float(timesync_period)
        #: The autopilot's boot time mapped onto the link clock (written by the I/O thread).
        self.autopilot_clock = AutopilotClock()
        self._timesync_sent: collections.OrderedDict[int, float] = collections.OrderedDict()
        self._samples: collections.deque[KinematicSample] = collections.deque(maxlen=1000)

        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._scheduled = threading.Event()
        self._wake_read, self._wake_write = os.pipe()
        os.set_blocking(self._wake_read, False)
        os.set_blocking(self._wake_write, False)
        self._submissions: collections.deque[Any] = collections.deque()
        self._thread: threading.Thread | None = None
        self._connection: Any = None
        self._tcp = False
        self._boot = clock()
        self._token = 0

        # Telemetry (guarded by _lock; written only by the I/O thread).
        self._fields: dict[str, Any] = {}
        self._link_up = False
        self._link_up_since: float | None = None
        self._link_changes = 0
        self._statustexts: collections.deque[tuple[float, int, str]] = collections.deque(
            maxlen=20
        )
        self._connection_error = ""
        self._setpoints_sent = 0
        self._results: collections.deque[CommandResult] = collections.deque(maxlen=100)
        self._parameter_cache: dict[str, float] = {}
        self.tick_errors = 0
        self.last_tick_error = ""

        # I/O thread state.
        self._commands: dict[int, _PendingCommand] = {}  # by MAV_CMD: one in flight each
        self._queued_commands: collections.deque[_PendingCommand] = collections.deque()
        self._parameters: list[_PendingParameters] = []

    # ------------------------------------------------------------------ thread-safe interface

    def start(self) -> MavlinkLink:
        """Start the I/O thread (it opens the connection); :attr:`scheduling` is set on return."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="ftop-mavlink", daemon=True)
            self._thread.start()
            self._scheduled.wait(5.0)
        return self

    def stop(self, timeout: float = 3.0) -> None:
        """Stop the I/O thread and close the connection."""
        self._stop.set()
        self._wake()
        if self._thread is not None:
            self._thread.join(timeout)
        for fd in (self._wake_read, self._wake_write):
            try:
                os.close(fd)
            except OSError:
                pass
        self._wake_read = self._wake_write = -1

    def __enter__(self) -> MavlinkLink:
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    def now(self) -> float:
        """The link clock, s."""
        return self._clock()

    def telemetry(self) -> Telemetry:
        """The current snapshot (a new immutable object)."""
        with self._lock:
            return Telemetry(
                time=self._clock(),
                link_up=self._link_up,
                link_up_since=self._link_up_since,
                link_changes=self._link_changes,
                statustexts=tuple(self._statustexts),
                connection_error=self._connection_error,
                setpoints_sent=self._setpoints_sent,
                security=self.guard.snapshot(),
                **self._fields,
            )

    def submit_command(
        self, command: CommandLong, on_result: Callable[[CommandResult], None] | None = None
    ) -> int:
        """Queue a COMMAND_LONG to the vehicle; returns a token found in its CommandResult.

        The result also lands in :meth:`take_command_results`. Commands with the same MAV_CMD
        go one after the other (an ACK names only the command).
        """
        with self._lock:
            self._token += 1
            token = self._token
        self._submissions.append(("command", _PendingCommand(token, command, on_result)))
        self._wake()
        return token

    def request_parameters(
        self, names: Iterable[str], on_done: Callable[[ParameterResult], None] | None = None
    ) -> int:
        """Read parameters by name; ``on_done`` gets every value (None where none came)."""
        with self._lock:
            self._token += 1
            token = self._token
        self._submissions.append(("parameters", _PendingParameters(token, list(names), on_done)))
        self._wake()
        return token

    def take_command_results(self) -> list[CommandResult]:
        """Command outcomes since the last call (oldest first)."""
        with self._lock:
            results = list(self._results)
            self._results.clear()
        return results

    def take_samples(self) -> list[KinematicSample]:
        """Positions and attitudes received since the last call (oldest first; at most 1000)."""
        samples = []
        while self._samples:
            samples.append(self._samples.popleft())
        return samples

    def parameter(self, name: str) -> float | None:
        """Last value of a parameter the vehicle sent (asked for or broadcast), else None."""
        with self._lock:
            return self._parameter_cache.get(name)

    # --------------------------------------------------------------------------- I/O thread

    def _wake(self) -> None:
        try:
            os.write(self._wake_write, b"x")
        except (OSError, ValueError):
            pass

    @property
    def scheduling(self) -> str:
        """How the I/O thread is scheduled, as said in logs.

        "normal", "SCHED_FIFO N", or "normal (SCHED_FIFO N refused: why)".
        """
        if self.realtime_priority:
            return f"SCHED_FIFO {self.realtime_priority}"
        if self.scheduling_refused:
            return f"normal (SCHED_FIFO {self._thread_priority} refused: {self.scheduling_refused})"
        return "normal"

    def _set_scheduling(self) -> None:
        """SCHED_FIFO for this (the I/O) thread when asked for; :attr:`scheduling` says."""
        priority = self._thread_priority
        try:
            if priority:
                # pid 0 is the calling thread on Linux (sched_setscheduler acts per thread)
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
                self.realtime_priority = priority
        except (AttributeError, OSError) as error:
            self.scheduling_refused = getattr(error, "strerror", None) or str(error)
        finally:
            self._scheduled.set()

    def _run(self) -> None:
        self._set_scheduling()
        now = self._clock()
        next_tick = now
        next_heartbeat = now
        next_timesync = now
        next_connect = now
        while not self._stop.is_set():
            now = self._clock()
            if self._connection is None and now >= next_connect:
                self._open()
                next_connect = now + self._reconnect_interval
            deadlines = [next_heartbeat, next_timesync, self._next_timeout(now)]
            if self._on_tick is not None:
                deadlines.append(next_tick)
            if self._connection is None:
                deadlines.append(next_connect)
            wait = max(0.0, min(deadlines) - self._clock())
            readers = [self._wake_read]
            fd = self._fileno()
            if fd is not None:
                readers.append(fd)
            try:
                readable, _, _ = select.select(readers, [], [], wait)
            except (OSError, ValueError):  # the connection closed under us
                readable = []
                self._close("select failed")
            if self._wake_read in readable:
                try:
                    while os.read(self._wake_read, 4096):
                        pass
                except (BlockingIOError, OSError):
                    pass
            if fd is not None and fd in readable:
                self._read()
            self._drain_submissions()
            now = self._clock()
            if now >= next_heartbeat:
                self._send_heartbeat()
                next_heartbeat = max(next_heartbeat + self._heartbeat_period, now)
            if now >= next_timesync:
                self._send_timesync(now)
                next_timesync = max(next_timesync + self._timesync_period, now)
            self._check_link(now)
            self._check_timeouts(now)
            if self._on_tick is not None and now >= next_tick:
                self._tick(now)
                next_tick += self._tick_period
                if next_tick <= now:  # late by a whole period: skip, keep the phase
                    next_tick += math.ceil((now - next_tick) / self._tick_period) * (
                        self._tick_period
                    )
                self._drain_submissions()
        self._close("stopped")

    def _fileno(self) -> int | None:
        connection = self._connection
        if connection is None:
            return None
        port = getattr(connection, "port", None)
        try:
            return port.fileno() if port is not None and hasattr(port, "fileno") else (
                connection.fd
            )
        except (OSError, ValueError):
            return None

    def _open(self) -> None:
        from pymavlink import mavutil

        try:
            connection = mavutil.mavlink_connection(
                self.url,
                source_system=self.system_id,
                source_component=self.component_id,
                dialect="ardupilotmega",
                autoreconnect=False,
                retries=0,
            )
        except (OSError, ValueError) as error:
            with self._lock:
                self._connection_error = f"cannot open {self.url}: {error}"
            return
        connection.mav.robust_parsing = True
        self.guard.attach(connection)
        self._tcp = self.url.startswith(("tcp:", "tcpin:"))
        self._connection = connection
        with self._lock:
            self._connection_error = ""

    def _close(self, reason: str) -> None:
        connection, self._connection = self._connection, None
        if connection is not None:
            try:
                connection.close()
            except OSError:
                pass
            with self._lock:
                self._connection_error = f"connection closed: {reason}"
        self._set_link(False, self._clock())

    def _read(self) -> None:
        """Read what select reported: one TCP chunk, or every queued UDP datagram (bounded)."""
        connection = self._connection
        for attempt in range(1 if self._tcp else 64):  # bounded, so ticks are never starved
            try:
                data = self.guard.receive(connection)
            except OSError as error:
                self._close(f"receive failed: {error}")
                return
            if not data:
                if self._tcp and attempt == 0:
                    # select said readable and nothing came: the peer closed the stream
                    self._close("the peer closed the TCP connection")
                return
            try:
                messages = connection.mav.parse_buffer(data) or []
            except Exception as error:  # noqa: BLE001 - malformed bytes must not kill the link
                with self._lock:
                    self._connection_error = f"bad MAVLink data: {error}"
                continue
            now = self._clock()
            for message in messages:
                self._handle(message, now)

    def _handle(self, message: Any, now: float) -> None:
        kind = message.get_type()
        if kind == "BAD_DATA":
            self.guard.dropped(message)
            return
        source = (message.get_srcSystem(), message.get_srcComponent())
        vehicle = self._fields.get("system_id"), self._fields.get("component_id")
        if not self.guard.admit(message, vehicle):
            return
        if kind == "HEARTBEAT":
            if vehicle[0] is None:
                if message.autopilot == MAV_AUTOPILOT_INVALID or message.type in (
                    MAV_TYPE_GCS, MAV_TYPE_ONBOARD_CONTROLLER
                ):
                    return
                with self._lock:
                    self._fields["system_id"], self._fields["component_id"] = source
                vehicle = source
            if source != vehicle:
                return
            if not self._link_up:
                self.guard.locked()
            with self._lock:
                self._fields.update(
                    autopilot=int(message.autopilot),
                    vehicle_type=int(message.type),
                    base_mode=int(message.base_mode),
                    custom_mode=int(message.custom_mode),
                    system_status=int(message.system_status),
                    heartbeat_time=now,
                )
            if not self._link_up:
                self._set_link(True, now)
            return
        if source[0] != vehicle[0]:
            return  # another system (a GCS, another vehicle)
        if kind == "COMMAND_ACK":
            self._on_ack(message, now)
        elif kind == "PARAM_VALUE":
            self._on_param(message)
        elif source[1] != vehicle[1]:
            return
        elif kind == "LOCAL_POSITION_NED":
            boot, measured = self._measured(message, now)
            velocity = (float(message.vx), float(message.vy), float(message.vz))
            self._samples.append(KinematicSample("position", boot, measured, velocity))
            with self._lock:
                self._fields.update(
                    position_ned=np.array([message.x, message.y, message.z], dtype=float),
                    velocity_ned=np.array(velocity, dtype=float),
                    position_time=now,
                    position_measured=measured,
                    position_boot_time=boot,
                    clock=self.autopilot_clock.fit(),
                )
        elif kind == "ATTITUDE":
            boot, measured = self._measured(message, now)
            attitude = (float(message.roll), float(message.pitch), float(message.yaw))
            self._samples.append(KinematicSample("attitude", boot, measured, attitude))
            with self._lock:
                self._fields.update(
                    attitude=attitude,
                    body_rates=(
                        float(message.rollspeed), float(message.pitchspeed),
                        float(message.yawspeed),
                    ),
                    attitude_time=now,
                    attitude_measured=measured,
                )
        elif kind == "TIMESYNC":
            self._on_timesync(message, now)
        elif kind == "EXTENDED_SYS_STATE":
            with self._lock:
                self._fields["landed_state"] = int(message.landed_state)
        elif kind in ("SYS_STATUS", "BATTERY_STATUS"):
            with self._lock:
                battery = battery_update(self._fields.get("battery"), message, now)
                if battery is not None:
                    self._fields["battery"] = battery
        elif kind == "POSITION_TARGET_LOCAL_NED":
            target = PositionTarget(
                int(message.time_boot_ms), int(message.coordinate_frame), int(message.type_mask),
                np.array([message.x, message.y, message.z], dtype=float),
                np.array([message.vx, message.vy, message.vz], dtype=float),
                np.array([message.afx, message.afy, message.afz], dtype=float),
                float(message.yaw),
            )
            with self._lock:
                self._fields.update(target=target, target_time=now)
        elif kind == "STATUSTEXT":
            text = message.text
            if isinstance(text, bytes):
                text = text.decode("utf-8", "replace")
            with self._lock:
                self._statustexts.append((now, int(message.severity), str(text).rstrip("\0")))

    def _measured(self, message: Any, now: float) -> tuple[float, float]:
        """(time_boot_ms in s, when it was measured on the link clock) of a message.

        The autopilot clock's mapping, never later than the arrival and, if the mapping puts it
        more than 0.5 s before the arrival (a fit not to be trusted), the arrival.
        """
        boot = int(message.time_boot_ms) * 1e-3
        self.autopilot_clock.add_message(boot, now)
        measured = self.autopilot_clock.to_local(boot)
        if measured is None or not now - 0.5 <= measured:
            return boot, now
        return boot, min(measured, now)

    def _send_timesync(self, now: float) -> None:
        """A TIMESYNC request (tc1 0, ts1 our link clock in ns) to the vehicle."""
        if not self._link_up:
            return
        ts1 = max(1, int(round(now * 1e9)))
        self._timesync_sent[ts1] = now
        while len(self._timesync_sent) > 16:
            self._timesync_sent.popitem(last=False)
        self._send(lambda mav: mav.timesync_send(0, ts1))  # this dialect: no target fields

    def _on_timesync(self, message: Any, now: float) -> None:
        """An answer to one of our TIMESYNC requests (requests from the vehicle are ignored)."""
        tc1, ts1 = int(message.tc1), int(message.ts1)
        sent = self._timesync_sent.pop(ts1, None)
        if tc1 <= 0 or sent is None:
            return
        self.autopilot_clock.add_timesync(tc1 * 1e-9, sent, now)

    def _set_link(self, up: bool, now: float) -> None:
        if up == self._link_up:
            return
        if up:
            self.autopilot_clock.reset()
            self._timesync_sent.clear()
        with self._lock:
            self._link_up = up
            self._link_up_since = now if up else None
            self._link_changes += 1
        if not up:
            self.guard.link_lost()
        if up:
            for message_id, rate in self._message_rates.items():
                interval = 1e6 / rate if rate > 0 else -1
                self._queue_command(
                    _PendingCommand(0, CommandLong(MAV_CMD_SET_MESSAGE_INTERVAL,
                                                   (message_id, interval)), None)
                )
            for pending in self._parameters:  # ask again at once
                pending.deadline = now

    def _check_link(self, now: float) -> None:
        heartbeat = self._fields.get("heartbeat_time")
        if self._link_up and (heartbeat is None or now - heartbeat > self._link_timeout):
            self._set_link(False, now)

    def _send(self, send: Callable[[Any], None]) -> bool:
        connection = self._connection
        if connection is None:
            return False
        try:
            send(connection.mav)
        except OSError as error:
            self._close(f"send failed: {error}")
            return False
        return True

    def _send_heartbeat(self) -> None:
        self._send(lambda mav: mav.heartbeat_send(
            MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, 4  # MAV_STATE_ACTIVE
        ))

    def _tick(self, now: float) -> None:
        try:
            setpoint = self._on_tick(now) if self._on_tick is not None else None
        except Exception as error:  # noqa: BLE001 - a producer bug must not kill the link
            self.tick_errors += 1
            self.last_tick_error = f"{type(error).__name__}: {error}"
            return
        if setpoint is None or not self._link_up:
            return
        fields = position_target_fields(
            setpoint,
            time_boot_ms=int((now - self._boot) * 1000.0),
            target_system=self._fields.get("system_id") or 0,
            target_component=self._fields.get("component_id") or 0,
        )
        if self._send(lambda mav: mav.set_position_target_local_ned_send(**fields)):
            sent = self._clock()
            with self._lock:
                self._setpoints_sent += 1
            if self._on_setpoint_sent is not None:
                try:
                    self._on_setpoint_sent(setpoint, sent)
                except Exception as error:  # noqa: BLE001
                    self.tick_errors += 1
                    self.last_tick_error = f"{type(error).__name__}: {error}"

    # -------------------------------------------------------------- commands and parameters

    def _drain_submissions(self) -> None:
        while self._submissions:
            kind, item = self._submissions.popleft()
            if kind == "command":
                self._queue_command(item)
            else:
                item.deadline = self._clock()
                self._parameters.append(item)
        self._start_queued_commands(self._clock())
        self._check_timeouts(self._clock())

    def _queue_command(self, pending: _PendingCommand) -> None:
        self._queued_commands.append(pending)
        self._start_queued_commands(self._clock())

    def _start_queued_commands(self, now: float) -> None:
        if not self._link_up:
            return  # commands wait for the link (their timeouts start when sent)
        remaining = collections.deque()
        while self._queued_commands:
            pending = self._queued_commands.popleft()
            if pending.command.command in self._commands:
                remaining.append(pending)
                continue
            self._commands[pending.command.command] = pending
            self._send_command(pending, now)
        self._queued_commands = remaining

    def _send_command(self, pending: _PendingCommand, now: float) -> None:
        system = self._fields.get("system_id") or 0
        component = self._fields.get("component_id") or 0
        confirmation = pending.attempts
        pending.attempts += 1
        pending.deadline = now + self._command_timeout
        params = pending.command.params
        self._send(lambda mav: mav.command_long_send(
            system, component, pending.command.command, confirmation, *params
        ))

    def _finish_command(self, pending: _PendingCommand, result: int | None, now: float) -> None:
        self._commands.pop(pending.command.command, None)
        outcome = CommandResult(pending.command.command, result, pending.attempts, now,
                                pending.token)
        with self._lock:
            self._results.append(outcome)
        if pending.on_result is not None:
            try:
                pending.on_result(outcome)
            except Exception as error:  # noqa: BLE001
                self.tick_errors += 1
                self.last_tick_error = f"{type(error).__name__}: {error}"
        self._start_queued_commands(now)

    def _on_ack(self, message: Any, now: float) -> None:
        target = getattr(message, "target_system", 0)
        if target not in (0, self.system_id):
            return
        pending = self._commands.get(int(message.command))
        if pending is None:
            return  # late duplicate (PX4 ACKs some commands twice)
        if int(message.result) == MAV_RESULT_IN_PROGRESS:
            pending.deadline = now + self._command_timeout * 3
            return
        self._finish_command(pending, int(message.result), now)

    def _on_param(self, message: Any) -> None:
        name = message.param_id
        if isinstance(name, bytes):
            name = name.decode("ascii", "replace")
        name = str(name).rstrip("\0")
        value = float(message.param_value)
        with self._lock:
            self._parameter_cache[name] = value
        for pending in list(self._parameters):
            if name in pending.names and pending.values.get(name) is None:
                pending.values[name] = value
                self._maybe_finish_parameters(pending)

    def _maybe_finish_parameters(self, pending: _PendingParameters) -> None:
        missing = [n for n in pending.names if pending.values.get(n) is None]
        if missing and pending.attempts < self._parameter_attempts:
            return
        self._parameters.remove(pending)
        result = ParameterResult(
            {n: pending.values.get(n) for n in pending.names}, self._clock(), pending.token
        )
        if pending.on_done is not None:
            try:
                pending.on_done(result)
            except Exception as error:  # noqa: BLE001
                self.tick_errors += 1
                self.last_tick_error = f"{type(error).__name__}: {error}"

    def _next_timeout(self, now: float) -> float:
        deadlines = [p.deadline for p in self._commands.values()]
        if self._link_up:
            deadlines += [p.deadline for p in self._parameters]
        return min(deadlines, default=now + 1.0)

    def _check_timeouts(self, now: float) -> None:
        for pending in list(self._commands.values()):
            if now < pending.deadline:
                continue
            if pending.attempts >= self._command_attempts:
                self._finish_command(pending, None, now)
            elif self._link_up:
                self._send_command(pending, now)
        if not self._link_up:
            return
        system = self._fields.get("system_id") or 0
        component = self._fields.get("component_id") or 0
        for pending in list(self._parameters):
            if now < pending.deadline:
                continue
            missing = [n for n in pending.names if pending.values.get(n) is None]
            if not missing or pending.attempts >= self._parameter_attempts:
                pending.attempts = max(pending.attempts, self._parameter_attempts)
                self._maybe_finish_parameters(pending)
                continue
            pending.attempts += 1
            pending.deadline = now + self._parameter_timeout
            for name in missing:
                encoded = name.encode("ascii")
                self._send(lambda mav, encoded=encoded: mav.param_request_read_send(
                    system, component, encoded, -1
                ))
