"""ftop's simulated MAVLink vehicle: a quadrotor that answers like ArduCopter (or PX4) SITL.

A stand-in, not an autopilot. It flies ftop's quadrotor model and geometric controller
(:mod:`.quadrotor`, the paper's vehicle) and imitates, message for message, the behaviours a
companion computer relies on, as measured on the real SITL binaries (:mod:`.autopilot` lists
them): HEARTBEAT at 1 Hz, modes, arming, takeoff and landing, COMMAND_ACK for every command,
the SET_POSITION_TARGET_LOCAL_NED rules and the POSITION_TARGET_LOCAL_NED echo, telemetry at
the rates asked for with MAV_CMD_SET_MESSAGE_INTERVAL, and the limit parameters
(:mod:`.parameters`), enforced the way the autopilot enforces them.

The class here is the core: it takes decoded pymavlink messages and the time (seconds, any
monotonic origin) and returns the messages to send; :meth:`SitlVehicle.advance` moves the
physics to a given time in fixed steps. Nothing here reads a clock or a socket, so tests run it
faster than real time; :mod:`ftop_core.simulation.sitl_runner` steps it against the wall clock
over real links.

Physics beyond the paper's model: quadratic air drag ``-c |v| v`` (c = 0.05 1/m, so that the
vehicle tops out near 10.5 m/s at a 30 deg lean, as the ArduCopter SITL airframe does) with the
autopilot compensating for it, a flat ground at z = 0 (home altitude), and a heading that is
kinematic (turned at up to 90 deg/s): the quadrotor model keeps its body yaw at 0, which does not
change its translational dynamics, and the reported attitude combines its thrust direction with
the heading.

Frames: ftop's ENU inside; MAVLink NED (and FRD body) on the wire, converted with
:mod:`ftop_core.mavlink.frames`.
"""

from __future__ import annotations

import dataclasses
import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2
from scipy.spatial.transform import Rotation

from ..mavlink import frames
from .autopilot import (
    ArduCopterAutopilot,
    Autopilot,
    MavResult,
    Motors,
    Setpoint,
    StartupTiming,
    VehicleView,
    make_autopilot,
)
from .battery import BatteryModel, SimulatedBattery
from .parameters import PARAM_TYPE_REAL32
from .quadrotor import PAPER_QUADROTOR, ControllerGains, QuadrotorBatch
from .sitl_defaults import DEFAULT_HOME, FLAVOURS

__all__ = [
    "DEFAULT_HOME",
    "FLAVOURS",
    "VehicleConfig",
    "TruthState",
    "SitlVehicle",
    "Outgoing",
]

#: Quadratic drag (1/m) that gives each SITL airframe's measured top speed at its lean limit.
DEFAULT_DRAG = {"ardupilot": 0.05, "px4": 0.1}
EARTH_RADIUS = 6378137.0  # m (WGS-84 equatorial; flat-earth offsets around home)
MAX_YAW_RATE = math.radians(90.0)
YAW_GAIN = 4.5  # 1/s: heading error -> yaw rate, as ArduCopter's angle P default

# MAVLink message ids the vehicle can stream (SET_MESSAGE_INTERVAL / REQUEST_MESSAGE)
MSG_HEARTBEAT = 0
MSG_SYS_STATUS = 1
MSG_GPS_RAW_INT = 24
MSG_ATTITUDE = 30
MSG_ATTITUDE_QUATERNION = 31
MSG_LOCAL_POSITION_NED = 32
MSG_GLOBAL_POSITION_INT = 33
MSG_VFR_HUD = 74
MSG_POSITION_TARGET_LOCAL_NED = 85
MSG_BATTERY_STATUS = 147
MSG_AUTOPILOT_VERSION = 148
MSG_HOME_POSITION = 242
MSG_EXTENDED_SYS_STATE = 245
STREAMABLE = (MSG_HEARTBEAT, MSG_SYS_STATUS, MSG_GPS_RAW_INT, MSG_ATTITUDE,
              MSG_ATTITUDE_QUATERNION, MSG_LOCAL_POSITION_NED, MSG_GLOBAL_POSITION_INT,
              MSG_VFR_HUD, MSG_POSITION_TARGET_LOCAL_NED, MSG_HOME_POSITION,
              MSG_EXTENDED_SYS_STATE, MSG_BATTERY_STATUS)
#: Default stream rates (Hz) of a new link. ArduCopter SITL sends only HEARTBEAT until asked;
#: PX4 SITL's onboard link streams a lot by itself (rates here are lower than PX4's).
DEFAULT_RATES = {
    "ardupilot": {MSG_HEARTBEAT: 1.0},
    "px4": {MSG_HEARTBEAT: 1.0, MSG_ATTITUDE: 50.0, MSG_LOCAL_POSITION_NED: 30.0,
            MSG_GLOBAL_POSITION_INT: 10.0, MSG_POSITION_TARGET_LOCAL_NED: 10.0,
            MSG_SYS_STATUS: 5.0, MSG_EXTENDED_SYS_STATE: 5.0, MSG_VFR_HUD: 4.0,
            MSG_HOME_POSITION: 0.5, MSG_GPS_RAW_INT: 5.0},
}

CMD_SET_MESSAGE_INTERVAL = 511
CMD_REQUEST_MESSAGE = 512
CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520

#: A message to send: to one link (its id) or to every link (None).
Outgoing = tuple[Any, Any]


@dataclass(frozen=True)
class VehicleConfig:
    """Everything that makes one simulated vehicle (validated on construction).

    Attributes:
        flavour: "ardupilot" (ArduCopter 4.8-dev behaviour) or "px4" (PX4 v1.16).
        system_id, component_id: its MAVLink ids (1..255).
        home: latitude, longitude (deg) and altitude (m AMSL) of the local origin (z = 0 is the
            ground). GLOBAL_POSITION_INT is computed from it.
        initial_position: (east, north) in metres from home, on the ground.
        initial_yaw: ENU heading at start, rad (default north, as the SITLs start).
        timing: start-up timing; None for the flavour's default (ArduCopter: boot 1.5 s,
            position estimate after 5 s; PX4: 3 s).
        parameters: overrides of the autopilot parameters (names of the flavour).
        physics_step: integration step, s (200 Hz; tests/test_sitl_vehicle.py shows 2.5 ms
            flies the same within millimetres).
        drag_coefficient: quadratic drag c in ``-c |v| v``, 1/m; None for the flavour's
            airframe (ArduCopter SITL: 0.05, top speed ~10.5 m/s at 30 deg; PX4 SIH: 0.1,
            ~9.9 m/s at 45 deg, both measured).
        battery: a simulated battery (:mod:`.battery`: capacity, draw, swap, low failsafe);
            None: a battery that never drains (SYS_STATUS says 100 %, no BATTERY_STATUS).
    """

    flavour: str = "ardupilot"
    system_id: int = 1
    component_id: int = 1
    home: tuple[float, float, float] = DEFAULT_HOME
    initial_position: tuple[float, float] = (0.0, 0.0)
    initial_yaw: float = math.pi / 2
    timing: StartupTiming | None = None
    parameters: Mapping[str, float] = field(default_factory=dict)
    physics_step: float = 0.005
    drag_coefficient: float | None = None
    battery: BatteryModel | None = None

    def __post_init__(self) -> None:
        if self.flavour not in FLAVOURS:
            raise ValueError(f"flavour must be one of {', '.join(FLAVOURS)}, got "
                             f"{self.flavour!r}")
        for name in ("system_id", "component_id"):
            value = getattr(self, name)
            if not (isinstance(value, int) and 1 <= value <= 255):
                raise ValueError(f"{name} must be a whole number in 1..255, got {value!r}")
        lat, lon, alt = (float(v) for v in self.home)
        if not (-90.0 < lat < 90.0 and -180.0 <= lon <= 180.0 and math.isfinite(alt)):
            raise ValueError(f"home must be lat in (-90, 90), lon in [-180, 180] deg and a "
                             f"finite altitude, got {self.home!r}")
        if len(self.initial_position) != 2 or not all(
                math.isfinite(float(v)) for v in self.initial_position):
            raise ValueError(f"initial_position must be two finite numbers (east, north) m, "
                             f"got {self.initial_position!r}")
        if not math.isfinite(self.initial_yaw):
            raise ValueError(f"initial_yaw must be finite, got {self.initial_yaw}")
        if not (0.0 < self.physics_step <= 0.01):
            raise ValueError(f"physics_step must be in (0, 0.01] s, got {self.physics_step}")
        if self.drag_coefficient is not None and not (
                math.isfinite(self.drag_coefficient) and self.drag_coefficient >= 0.0):
            raise ValueError(f"drag_coefficient must be >= 0, got {self.drag_coefficient}")

    @property
    def drag(self) -> float:
        """The drag coefficient in use, 1/m."""
        if self.drag_coefficient is not None:
            return float(self.drag_coefficient)
        return DEFAULT_DRAG[self.flavour]


@dataclass(frozen=True)
class TruthState:
    """Ground truth of the simulated vehicle (ENU world, FLU body)."""

    time: float
    position: np.ndarray
    velocity: np.ndarray
    quaternion_xyzw: np.ndarray
    heading: float
    armed: bool
    mode: str
    on_ground: bool


def _controller_gains(flavour: str) -> ControllerGains:
    """Position-controller gains as accelerations from the autopilots' default cascades.

    ArduCopter: PSC_NE_POS_P 1 x PSC_NE_VEL_P 2 (k_p = 2, k_d = 2), PSC_D_POS_P 1 x
    PSC_D_VEL_P 5. PX4: MPC_XY_P 0.95 x MPC_XY_VEL_P_ACC 1.8, MPC_Z_P 1 x MPC_Z_VEL_P_ACC 4.
    """
    if flavour == "px4":
        return ControllerGains(k_p=(1.71, 1.71, 4.0), k_d=(1.8, 1.8, 4.0))
    return ControllerGains(k_p=(2.0, 2.0, 5.0), k_d=(2.0, 2.0, 5.0))


@dataclass
class _LinkStreams:
    """Per-link message intervals (s) and when each is next due."""

    intervals: dict[int, float]
    next_due: dict[int, float] = field(default_factory=dict)
    active: bool = False  # has received a message (ArduPilot sends STATUSTEXT only then)


class SitlVehicle:
    """One simulated vehicle: physics, autopilot model, MAVLink message handling.

    ``handle(message, now, link)`` answers one received message, ``advance(now)`` runs the
    physics up to ``now``, ``due(now)`` returns the streamed messages that are due. Messages
    are pymavlink message objects; the caller packs them for its links.
    """

    def __init__(self, config: VehicleConfig | None = None, start_time: float = 0.0):
        self.config = config or VehicleConfig()
        c = self.config
        self.start_time = float(start_time)
        self.time = float(start_time)
        self.autopilot: Autopilot = make_autopilot(
            c.flavour, parameters=dict(c.parameters), timing=c.timing, start_time=start_time,
            initial_heading=c.initial_yaw,
        )
        self._home = tuple(float(v) for v in c.home)
        position = np.array([[c.initial_position[0], c.initial_position[1], 0.0]])
        self._gains = _controller_gains(c.flavour)
        self._drag = c.drag
        self._steps = 0
        self._tilt = math.radians(60.0)
        self.quad = QuadrotorBatch.at_reference(position, np.zeros((1, 3)), np.zeros((1, 3)),
                                                self._gains, params=PAPER_QUADROTOR)
        self.heading = float(c.initial_yaw)
        self._heading_rate = 0.0
        self.on_ground = True
        self.links: dict[Any, _LinkStreams] = {}
        self._encoder = mavlink2.MAVLink(None, srcSystem=c.system_id, srcComponent=c.component_id)
        self.battery = SimulatedBattery(c.battery) if c.battery is not None else None

    # -- links -----------------------------------------------------------------------------
    def add_link(self, link: Any) -> None:
        """Register a link (any hashable id): it gets the flavour's default streams."""
        rates = DEFAULT_RATES[self.config.flavour]
        self.links[link] = _LinkStreams({m: 1.0 / r for m, r in rates.items()})

    # -- the state -------------------------------------------------------------------------
    def view(self) -> VehicleView:
        """The state as the autopilot model sees it (ENU)."""
        return VehicleView(self.quad.position[0].copy(), self.quad.velocity[0].copy(),
                           self.heading, self.on_ground)

    def truth(self) -> TruthState:
        """Ground truth now (ENU world, FLU body)."""
        return TruthState(self.time, self.quad.position[0].copy(), self.quad.velocity[0].copy(),
                          Rotation.from_matrix(self._rotation_enu()).as_quat(), self.heading,
                          self.autopilot.armed, self.autopilot.mode_name, self.on_ground)

    def _rotation_enu(self) -> np.ndarray:
        """Body (FLU) -> world (ENU): the model's thrust axis with the kinematic heading."""
        b3 = self.quad.rotation[0][:, 2]
        c1 = np.array([math.cos(self.heading), math.sin(self.heading), 0.0])
        b2 = np.cross(b3, c1)
        norm = np.linalg.norm(b2)
        if norm < 1e-9:  # thrust axis horizontal: keep the model's own frame
            return self.quad.rotation[0].copy()
        b2 /= norm
        b1 = np.cross(b2, b3)
        return np.column_stack((b1, b2, b3))

    def _attitude_ned(self) -> tuple[float, float, float, float, float, float, np.ndarray]:
        """roll, pitch, yaw (rad, NED/FRD Euler ZYX), their body rates, and R (NED<-FRD)."""
        swap = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
        flip = np.diag([1.0, -1.0, -1.0])
        r = swap @ self._rotation_enu() @ flip
        roll = math.atan2(r[2, 1], r[2, 2])
        pitch = -math.asin(max(-1.0, min(1.0, r[2, 0])))
        yaw = math.atan2(r[1, 0], r[0, 0])
        w = self.quad.omega[0]
        return roll, pitch, yaw, float(w[0]), float(-w[1]), -self._heading_rate, r

    # -- physics ---------------------------------------------------------------------------
    def advance(self, now: float) -> None:
        """Run the physics and the autopilot in fixed steps up to ``now`` (seconds)."""
        dt = self.config.physics_step
        while self.time + dt <= now + 1e-9:
            self._step(dt)
            self.time += dt

    def _step(self, dt: float) -> None:
        view = self.view()
        demand = self.autopilot.step(self.time, dt, view)
        if self.battery is not None:
            self._drain(dt, demand, view)
        quad = self.quad
        c = self._drag
        if demand.motors == Motors.FLY and demand.desired is not None:
            if demand.tilt_limit != self._tilt:
                self._set_tilt_limit(demand.tilt_limit)
            d = demand.desired
            velocity = quad.velocity[0]
            drag = c * np.linalg.norm(velocity) * velocity
            quad.step(dt, d.position[None, :], d.velocity[None, :],
                      (d.acceleration + drag)[None, :], d.jerk[None, :])
            quad.velocity[0] -= dt * c * np.linalg.norm(quad.velocity[0]) * quad.velocity[0]
            self._turn(demand.heading, dt)
        elif self.on_ground:
            self._rest_on_ground()
            return
        else:  # motors off in the air: it falls
            velocity = quad.velocity[0]
            accel = np.array([0.0, 0.0, -PAPER_QUADROTOR.gravity]) - c * np.linalg.norm(
                velocity) * velocity
            quad.velocity[0] = velocity + dt * accel
            quad.position[0] = quad.position[0] + dt * quad.velocity[0]
            self._heading_rate = 0.0
        position = quad.position[0]
        if position[2] <= 0.0:
            position[2] = 0.0
            if quad.velocity[0][2] <= 0.0:
                quad.velocity[0][:] = 0.0
                self.on_ground = True
                if demand.motors != Motors.FLY:
                    self._rest_on_ground()
            else:
                self.on_ground = False
        else:
            self.on_ground = False
        self._steps += 1
        if self._steps % 2000 == 0:  # keep R on SO(3) over long flights
            quad.reorthonormalise()

    def _drain(self, dt: float, demand: Any, view: VehicleView) -> None:
        battery = self.battery
        assert battery is not None
        flying = demand.motors == Motors.FLY and not self.on_ground
        low = battery.step(dt, armed=self.autopilot.armed, flying=flying,
                           on_ground=self.on_ground,
                           speed=float(np.linalg.norm(self.quad.velocity[0])))
        if low:
            self.autopilot.say(2, f"Battery 1 is low {battery.voltage:.2f}V used "
                               f"{battery.used_mah:.0f} mAh")
            if battery.model.low_action == "land":
                self.autopilot.command(21, (0.0,) * 7, self.time, view)  # MAV_CMD_NAV_LAND

    def _rest_on_ground(self) -> None:
        quad = self.quad
        quad.position[0][2] = 0.0
        quad.velocity[0][:] = 0.0
        quad.omega[0][:] = 0.0
        quad.rotation[0] = np.eye(3)
        self._heading_rate = 0.0

    def _turn(self, target: float, dt: float) -> None:
        error = frames.wrap_angle(target - self.heading)
        rate = max(-MAX_YAW_RATE, min(MAX_YAW_RATE, YAW_GAIN * error))
        self._heading_rate = rate
        self.heading = frames.wrap_angle(self.heading + rate * dt)

    def _set_tilt_limit(self, tilt: float) -> None:
        """Rebuild the model with a new lean limit, keeping its state."""
        q = self.quad
        params = dataclasses.replace(q.params, max_tilt=float(tilt))
        self.quad = QuadrotorBatch(q.position, q.velocity, q.rotation, q.omega, q.k_p, q.k_d,
                                   params=params, k_r=q.k_r, k_w=q.k_w, saturated=q.saturated,
                                   allocation=q.allocation)
        self._tilt = float(tilt)

    # -- receiving -------------------------------------------------------------------------
    def handle(self, message: Any, now: float, link: Any = None) -> list[Outgoing]:
        """Answer one received message; returns (link or None for all, message) pairs."""
        streams = self.links.get(link)
        if streams is not None:
            streams.active = True
        kind = message.get_type()
        handler = _HANDLERS.get(kind)
        if handler is None:
            return []
        return handler(self, message, now, link)

    def _for_us(self, message: Any) -> bool:
        target_system = getattr(message, "target_system", 0)
        target_component = getattr(message, "target_component", 0)
        return target_system in (0, self.config.system_id) and \
            target_component in (0, self.config.component_id)

    def _on_command(self, message: Any, now: float, link: Any) -> list[Outgoing]:
        if not self._for_us(message):
            return []
        if message.get_type() == "COMMAND_INT":
            params = (message.param1, message.param2, message.param3, message.param4,
                      float(message.x), float(message.y), message.z)
        else:
            params = (message.param1, message.param2, message.param3, message.param4,
                      message.param5, message.param6, message.param7)
        command = int(message.command)
        replies: list[Outgoing] = []
        if command == CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(int(params[0]), params[1], now, link)
        elif command == CMD_REQUEST_MESSAGE:
            built = self._build(int(params[0]), now)
            result = MavResult.ACCEPTED if built is not None else MavResult.DENIED
            if built is not None:
                replies.append((link, built))
        elif command == CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            result = MavResult.ACCEPTED
            replies.append((link, self._build(MSG_AUTOPILOT_VERSION, now)))
        else:
            answer = self.autopilot.command(command, params, now, self.view())
            result = MavResult.UNSUPPORTED if answer is None else answer
        ack = mavlink2.MAVLink_command_ack_message(
            command, int(result), 0, 0, message.get_srcSystem(), message.get_srcComponent())
        return [(link, ack), *replies]

    def _set_interval(self, message_id: int, interval_us: float, now: float,
                      link: Any) -> MavResult:
        streams = self.links.get(link)
        if message_id not in STREAMABLE or streams is None:
            self.autopilot.say(6, f"No ap_message for mavlink id ({message_id})")
            return MavResult.DENIED
        if interval_us == 0:  # the default rate
            rate = DEFAULT_RATES[self.config.flavour].get(message_id)
            interval = None if rate is None else 1.0 / rate
        elif interval_us < 0:
            interval = None
        else:
            interval = max(float(interval_us) * 1e-6, 0.002)  # at most 500 Hz
        if interval is None:
            streams.intervals.pop(message_id, None)
            streams.next_due.pop(message_id, None)
        else:
            streams.intervals[message_id] = interval
            streams.next_due[message_id] = now
        return MavResult.ACCEPTED

    def _on_set_mode(self, message: Any, now: float, link: Any) -> list[Outgoing]:
        if message.target_system in (0, self.config.system_id):
            self.autopilot.set_mode_message(int(message.base_mode), int(message.custom_mode),
                                            now, self.view())
        return []  # ArduCopter 4.8-dev sends no COMMAND_ACK for SET_MODE (measured)

    def _on_setpoint(self, message: Any, now: float, link: Any) -> list[Outgoing]:
        if not self._for_us(message):
            return []
        setpoint = Setpoint(
            frame=int(message.coordinate_frame), type_mask=int(message.type_mask),
            position=(message.x, message.y, message.z),
            velocity=(message.vx, message.vy, message.vz),
            acceleration=(message.afx, message.afy, message.afz),
            yaw=message.yaw, yaw_rate=message.yaw_rate,
        )
        self.autopilot.setpoint(setpoint, now, self.view())
        return []

    # -- parameters ------------------------------------------------------------------------
    def _param_value(self, name: str, index: int) -> Any:
        table = self.autopilot.parameters
        spec = table.spec(name)
        value = table[name]
        if self.config.flavour == "px4" and spec.param_type != PARAM_TYPE_REAL32:
            # PX4 sends integer parameters bytewise in the float field
            value = struct.unpack("<f", struct.pack("<i", int(value)))[0]
        return mavlink2.MAVLink_param_value_message(name.encode(), value, spec.param_type,
                                                    len(table), index)

    def _index_for_read(self, name: str) -> int:
        # ArduCopter answers a read by name with index 65535; PX4 with the real index
        return 65535 if self.config.flavour == "ardupilot" else \
            self.autopilot.parameters.index(name)

    def _on_param_read(self, message: Any, now: float, link: Any) -> list[Outgoing]:
        if not self._for_us(message):
            return []
        table = self.autopilot.parameters
        name = _param_name(message.param_id)
        if message.param_index >= 0:
            if message.param_index >= len(table):
                return []
            name = table.names[message.param_index]
            return [(link, self._param_value(name, message.param_index))]
        if name not in table:
            return []  # both autopilots stay silent about unknown names (measured)
        return [(link, self._param_value(name, self._index_for_read(name)))]

    def _on_param_list(self, message: Any, now: float, link: Any) -> list[Outgoing]:
        if not self._for_us(message):
            return []
        table = self.autopilot.parameters
        return [(link, self._param_value(name, i)) for i, name in enumerate(table.names)]

    def _on_param_set(self, message: Any, now: float, link: Any) -> list[Outgoing]:
        if not self._for_us(message):
            return []
        table = self.autopilot.parameters
        name = _param_name(message.param_id)
        if name not in table:
            return []
        value = message.param_value
        if self.config.flavour == "px4" and message.param_type != PARAM_TYPE_REAL32:
            value = struct.unpack("<i", struct.pack("<f", value))[0]
        reason = table.set(name, value)
        if reason is not None:
            self.autopilot.say(4, f"Param refused: {reason}"[:50])
        # the new (or, when refused, the unchanged) value, to every link
        return [(None, self._param_value(name, self._index_for_read(name)))]

    # -- sending ---------------------------------------------------------------------------
    def due(self, now: float) -> list[Outgoing]:
        """Streamed messages due at ``now`` and queued status texts."""
        out: list[Outgoing] = []
        texts = self.autopilot.pop_texts()
        for link, streams in self.links.items():
            for severity, text in texts:
                if streams.active or self.config.flavour == "px4":
                    out.append((link, mavlink2.MAVLink_statustext_message(
                        severity, text.encode()[:50])))
            for message_id, interval in streams.intervals.items():
                due_at = streams.next_due.get(message_id, now)
                if now + 1e-9 < due_at:
                    continue
                # next slot on the grid, skipping missed ones (no bursts after a stall)
                streams.next_due[message_id] = max(due_at + interval, now)
                built = self._build(message_id, now)
                if built is not None:
                    out.append((link, built))
        return out

    def pack(self, message: Any) -> bytes:
        """MAVLink 2 bytes of a message from this vehicle (sequence numbers count up)."""
        return message.pack(self._encoder)

    def _build(self, message_id: int, now: float) -> Any | None:
        builder = _BUILDERS.get(message_id)
        return None if builder is None else builder(self, now)

    def _time_boot_ms(self, now: float) -> int:
        return int(max(0.0, now - self.start_time) * 1000.0) & 0xFFFFFFFF

    def _heartbeat(self, now: float) -> Any:
        base, custom, status = self.autopilot.heartbeat(now)
        return mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_QUADROTOR, self.autopilot.mavlink_autopilot, base, custom,
            status, 3)

    def _sys_status(self, now: float) -> Any:
        # the sensor bits the real ArduCopter SITL reports (before / after the estimate)
        ready = self.autopilot.ready(now)
        enabled = 1398930479 if ready else 1382153263
        voltage, current, remaining = 12600, 0, 100
        if self.battery is not None:
            voltage = int(round(self.battery.voltage * 1000.0))
            current = int(round(self.battery.current * 100.0))
            remaining = int(math.floor(self.battery.remaining * 100.0))
        return mavlink2.MAVLink_sys_status_message(
            1399979055, enabled, 1198652463, 0, voltage, current, remaining, 0, 0, 0, 0, 0, 0)

    def _battery_status(self, now: float) -> Any | None:
        battery = self.battery
        if battery is None:
            return None
        cell = int(round(battery.voltage * 1000.0 / 3.0))
        return mavlink2.MAVLink_battery_status_message(
            0, 0, 1, 32767, [cell] * 3 + [65535] * 7, int(round(battery.current * 100.0)),
            int(round(battery.used_mah)), int(round(battery.energy_j / 100.0)),
            int(math.floor(battery.remaining * 100.0)))

    def _attitude(self, now: float) -> Any:
        roll, pitch, yaw, p, q, r, _ = self._attitude_ned()
        return mavlink2.MAVLink_attitude_message(self._time_boot_ms(now), roll, pitch, yaw, p,
                                                 q, r)

    def _attitude_quaternion(self, now: float) -> Any:
        _, _, _, p, q, r, matrix = self._attitude_ned()
        x, y, z, w = Rotation.from_matrix(matrix).as_quat()
        return mavlink2.MAVLink_attitude_quaternion_message(
            self._time_boot_ms(now), w, x, y, z, p, q, r, [0.0, 0.0, 0.0, 0.0])

    def _local_position(self, now: float) -> Any | None:
        if not self.autopilot.ready(now):
            return None  # no position estimate yet: not sent (as the real SITL)
        x, y, z = frames.enu_to_ned(self.quad.position[0])
        vx, vy, vz = frames.enu_to_ned(self.quad.velocity[0])
        return mavlink2.MAVLink_local_position_ned_message(self._time_boot_ms(now), x, y, z, vx,
                                                           vy, vz)

    def _global_position(self, now: float) -> Any:
        heading = int(round(math.degrees(frames.yaw_enu_to_ned(self.heading)) * 100)) % 36000
        if not self.autopilot.ready(now):
            return mavlink2.MAVLink_global_position_int_message(self._time_boot_ms(now), 0, 0,
                                                                0, 0, 0, 0, 0, heading)
        lat, lon, alt = self._geodetic()
        vn, ve, vd = frames.enu_to_ned(self.quad.velocity[0])
        relative = self.quad.position[0][2]
        return mavlink2.MAVLink_global_position_int_message(
            self._time_boot_ms(now), int(round(lat * 1e7)), int(round(lon * 1e7)),
            int(round(alt * 1000)), int(round(relative * 1000)), int(round(vn * 100)),
            int(round(ve * 100)), int(round(vd * 100)), heading)

    def _geodetic(self) -> tuple[float, float, float]:
        east, north, up = self.quad.position[0]
        lat0, lon0, alt0 = self._home
        lat = lat0 + math.degrees(north / EARTH_RADIUS)
        lon = lon0 + math.degrees(east / (EARTH_RADIUS * math.cos(math.radians(lat0))))
        return lat, lon, alt0 + up

    def _gps_raw(self, now: float) -> Any:
        ready = self.autopilot.ready(now)
        lat, lon, alt = self._geodetic() if ready else (0.0, 0.0, 0.0)
        speed = math.hypot(*self.quad.velocity[0][:2])
        course = int(round(math.degrees(math.atan2(self.quad.velocity[0][0],
                                                   self.quad.velocity[0][1])) * 100)) % 36000
        return mavlink2.MAVLink_gps_raw_int_message(
            int(max(0.0, now - self.start_time) * 1e6), 6 if ready else 1,
            int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)), 121, 200,
            int(round(speed * 100)), course, 10 if ready else 0)

    def _vfr_hud(self, now: float) -> Any:
        v = self.quad.velocity[0]
        speed = math.hypot(v[0], v[1])
        heading = int(round(math.degrees(frames.yaw_enu_to_ned(self.heading)))) % 360
        thrust = float(np.sum(self.quad.last_motor_forces[0]))
        throttle = int(round(100 * thrust / (4 * PAPER_QUADROTOR.motor_max)))
        return mavlink2.MAVLink_vfr_hud_message(speed, speed, heading, throttle,
                                                self._home[2] + self.quad.position[0][2], v[2])

    def _position_target(self, now: float) -> Any | None:
        target = self.autopilot.position_target(now)
        if target is None:
            return None
        return mavlink2.MAVLink_position_target_local_ned_message(
            self._time_boot_ms(now), 1, target.type_mask, *target.position, *target.velocity,
            *target.acceleration, target.yaw, target.yaw_rate)

    def _home_position(self, now: float) -> Any | None:
        if not self.autopilot.ready(now):
            return None
        lat, lon, alt = self._home
        return mavlink2.MAVLink_home_position_message(
            int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)), 0.0, 0.0, 0.0,
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(max(0.0, now - self.start_time) * 1e6))

    def _extended_sys_state(self, now: float) -> Any:
        vtol = 3 if self.config.flavour == "ardupilot" else 0  # as each SITL reports it
        return mavlink2.MAVLink_extended_sys_state_message(vtol, int(self.autopilot.landed_state))

    def _autopilot_version(self, now: float) -> Any:
        if isinstance(self.autopilot, ArduCopterAutopilot):
            capabilities, version = 64495, 0x04080000  # what V4.8.0-dev reports
        else:
            capabilities, version = 64495, 0x011000FF  # 1.16.0 release
        return mavlink2.MAVLink_autopilot_version_message(
            capabilities, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
            self.config.system_id, [0] * 18)


def _param_name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).rstrip("\x00")


_HANDLERS = {
    "COMMAND_LONG": SitlVehicle._on_command,
    "COMMAND_INT": SitlVehicle._on_command,
    "SET_MODE": SitlVehicle._on_set_mode,
    "SET_POSITION_TARGET_LOCAL_NED": SitlVehicle._on_setpoint,
    "PARAM_REQUEST_READ": SitlVehicle._on_param_read,
    "PARAM_REQUEST_LIST": SitlVehicle._on_param_list,
    "PARAM_SET": SitlVehicle._on_param_set,
}

_BUILDERS = {
    MSG_HEARTBEAT: SitlVehicle._heartbeat,
    MSG_SYS_STATUS: SitlVehicle._sys_status,
    MSG_GPS_RAW_INT: SitlVehicle._gps_raw,
    MSG_ATTITUDE: SitlVehicle._attitude,
    MSG_ATTITUDE_QUATERNION: SitlVehicle._attitude_quaternion,
    MSG_LOCAL_POSITION_NED: SitlVehicle._local_position,
    MSG_GLOBAL_POSITION_INT: SitlVehicle._global_position,
    MSG_VFR_HUD: SitlVehicle._vfr_hud,
    MSG_POSITION_TARGET_LOCAL_NED: SitlVehicle._position_target,
    MSG_AUTOPILOT_VERSION: SitlVehicle._autopilot_version,
    MSG_HOME_POSITION: SitlVehicle._home_position,
    MSG_EXTENDED_SYS_STATE: SitlVehicle._extended_sys_state,
    MSG_BATTERY_STATUS: SitlVehicle._battery_status,
}
