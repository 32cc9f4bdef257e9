"""A signed MAVLink link against the real ArduCopter SITL, and a third process that spoofs.

One SITL for the module (tests/vehicles.py: serial0 TCP, serial1 UDP 14550 for the tracker,
serial2 UDP 14560 for this test). This test process holds serial2 with one socket and speaks
there in two roles: a ground station with the right key (system 250), which watches the
vehicle, and a spoofer (system 251) that sends unsigned and wrongly signed commands. It also
spoofs the tracker's own port with LOCAL_POSITION_NED in the vehicle's name. In order:

1. ``ftop setup-signing`` over serial1 puts the key on the autopilot: before, an unsigned
   COMMAND_LONG on serial2 is answered; after, the vehicle's messages are signed with the key,
   an unsigned or wrongly signed one gets no answer, a rightly signed one does (ArduPilot's
   own check: it drops what does not verify on every link but SERIAL0);
2. a tracker with a wrong key: its ``state`` says the signatures do not verify, the link never
   comes up and it never commands the vehicle, which stays disarmed until its EKF is ready;
3. the mission flies signed: take-off, join, tracking, nothing dropped;
4. while it tracks, the spoofer's unsigned and wrongly signed SET_POSITION_TARGET_LOCAL_NED and
   COMMAND_LONG (LAND, disarm) are ignored by ArduPilot: no answer, still GUIDED, armed,
   tracking within a metre or two;
5. spoofed LOCAL_POSITION_NED on the tracker's port (unsigned, wrongly signed, and rightly
   signed from another address) never reaches ``pose``; ``state`` counts them.
"""

from __future__ import annotations

import math
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
from ros_helpers import PythonChild, child_env, wait_for
from vehicles import ARDUCOPTER_HOWTO, arducopter_sitl, find_arducopter

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega  # noqa: E402

from ftop_core.mavlink.link_guard import LinkGuard, signing_timestamp  # noqa: E402
from ftop_core.planning.problem import problem_from_dict, save_problem  # noqa: E402

pytestmark = pytest.mark.skipif(find_arducopter() is None, reason=ARDUCOPTER_HOWTO)

KEY = bytes.fromhex("5c1e8f3a" * 8)
WRONG_KEY = bytes.fromhex("0badc0de" * 8)
ALTITUDE = 10.0
START_TIMEOUT = 180.0  # EKF (~40 s, more under load), take-off, join
MAV_CMD_REQUEST_MESSAGE = 512
AUTOPILOT_VERSION = 148
COPTER_MODE_LAND = 9


def executable(name: str) -> str:
    path = shutil.which(name, path=str(Path(sys.executable).parent))
    assert path, f"{name} is not installed next to this interpreter (run `make install`)"
    return path


def key_file(directory: Path, name: str, key: bytes) -> Path:
    path = directory / name
    path.write_bytes(key)
    path.chmod(0o600)
    return path


class Encoder:
    """Packets of one MAVLink sender: unsigned, or signed with a key (pymavlink's signing)."""

    def __init__(self, system: int, key: bytes | None = None, component: int = 190):
        self.packets: list[bytes] = []
        self.mav = ardupilotmega.MAVLink(SimpleNamespace(write=self.packets.append), system,
                                         component)
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 3
            self.mav.signing.timestamp = signing_timestamp(time.time())

    def take(self) -> list[bytes]:
        packets, self.packets[:] = list(self.packets), []
        return packets


class Serial2:
    """This test's socket on the vehicle's serial2 (see the module docstring)."""

    def __init__(self, port: int = 14560):
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.socket.bind(("127.0.0.1", port))
        self.socket.settimeout(0.05)
        self.vehicle_address = None
        self.plain = ardupilotmega.MAVLink(None)  # reads anything
        self.plain.robust_parsing = True
        self.keyed = SimpleNamespace(mav=ardupilotmega.MAVLink(None))  # verifies with KEY
        self.keyed.mav.robust_parsing = True
        self.guard = LinkGuard(KEY)
        self.guard.attach(self.keyed)
        self.heartbeats: list[tuple[float, bool, bool, int]] = []  # time, signed, verified, base
        self.acks: list[tuple[float, int, int, int]] = []  # time, target system, command, result
        self.texts: list[str] = []  # STATUSTEXT
        self.station = Encoder(250, KEY)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=3)
        self.socket.close()

    def send(self, packets: list[bytes]) -> None:
        wait_for(lambda: self.vehicle_address, 30.0, what="the vehicle on serial2")
        for packet in packets:
            self.socket.sendto(packet, self.vehicle_address)

    def _run(self) -> None:
        next_heartbeat = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if self.vehicle_address is not None and now >= next_heartbeat:
                next_heartbeat = now + 1.0
                self.station.mav.heartbeat_send(6, 8, 0, 0, 4)
                self.send(self.station.take())
            try:
                data, address = self.socket.recvfrom(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            self.vehicle_address = address
            verified = {(m.get_type(), m.get_seq()) for m in
                        self.keyed.mav.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"}
            for message in self.plain.parse_buffer(data) or []:
                kind = message.get_type()
                with self._lock:
                    if kind == "HEARTBEAT" and message.get_srcSystem() == 1:
                        # signed: the header's flag (get_signed() is "verified" in pymavlink)
                        self.heartbeats.append((time.time(),
                                                bool(message._header.incompat_flags & 0x01),
                                                (kind, message.get_seq()) in verified,
                                                int(message.base_mode)))
                    elif kind == "STATUSTEXT":
                        self.texts.append(str(message.text))
                    elif kind == "COMMAND_ACK":
                        self.acks.append((time.time(), int(message.target_system),
                                          int(message.command), int(message.result)))

    def heartbeats_since(self, since: float):
        with self._lock:
            return [h for h in self.heartbeats if h[0] >= since]

    def acks_to(self, system: int, command: int, since: float):
        with self._lock:
            return [a for a in self.acks if a[0] >= since and a[1] == system and a[2] == command]

    def request_version(self, encoder: Encoder) -> None:
        encoder.mav.command_long_send(1, 1, MAV_CMD_REQUEST_MESSAGE, 0, AUTOPILOT_VERSION,
                                      0, 0, 0, 0, 0, 0)
        self.send(encoder.take())

    def answered(self, encoder: Encoder, wait: float = 3.0) -> bool:
        """Whether a REQUEST_MESSAGE of ``encoder``'s system gets a COMMAND_ACK.

        Asked twice a second until one comes or ``wait`` s have passed.
        """
        asked = time.time()
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline:
            self.request_version(encoder)
            time.sleep(0.5)
            if self.acks_to(encoder.mav.srcSystem, MAV_CMD_REQUEST_MESSAGE, asked):
                return True
        return False

    def said(self, text: str) -> bool:
        """Whether the vehicle sent a STATUSTEXT containing ``text``."""
        with self._lock:
            return any(text in line for line in self.texts)


class RosClient:
    """The tracker's state and pose, received in a thread of their own."""

    def __init__(self, context):
        import rclpy
        from ftop_msgs.msg import TrackerState
        from geometry_msgs.msg import PoseStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        latched = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        stream = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
        self.node = rclpy.create_node("signing_test_client", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.states: list = []
        self.poses: list = []
        self.node.create_subscription(TrackerState, "state", self.states.append, latched)
        self.node.create_subscription(PoseStamped, "pose", self.poses.append, stream)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.02)

    def close(self):
        self._stop.set()
        self._thread.join(timeout=3)
        self.executor.shutdown()
        self.node.destroy_node()

    def wait_state(self, predicate, timeout, what):
        try:
            return wait_for(lambda: next((s for s in list(self.states) if predicate(s)), None),
                            timeout, what=what)
        except TimeoutError as error:
            recent = [(s.phase_name, s.message, s.link_security) for s in self.states[-4:]]
            raise AssertionError(f"{error}; last states: {recent}") from None


def stamp(message) -> float:
    return message.header.stamp.sec + message.header.stamp.nanosec * 1e-9


class Mission:
    """The module's SITL, serial2 socket, planner, ROS client and key files."""

    def __init__(self, scratch: Path, vehicle, serial2: Serial2, ros: RosClient):
        self.scratch, self.vehicle, self.serial2, self.ros = scratch, vehicle, serial2, ros
        self.key = key_file(scratch, "vehicle.key", KEY)
        self.wrong_key = key_file(scratch, "wrong.key", WRONG_KEY)
        self.tracker: PythonChild | None = None
        self.planner: PythonChild | None = None

    def start_planner(self) -> None:
        path = self.scratch / "problem.yaml"
        save_problem(problem_from_dict({
            "sampling": {"rate_hz": 1.0},
            "vehicle": {"v_max": 4.0, "a_max": 2.0, "j_max": 5.0, "altitude": ALTITUDE},
            "pois": [{"id": f"p{i}", "position": [x, y, ALTITUDE], "radius": 4.0,
                      "process_noise": 0.5, "measurement_noise": 40.0}
                     for i, (x, y) in enumerate([(0, 12), (14, 10), (8, -6)])],
        }), path)
        self.planner = PythonChild.from_command(
            [executable("planner_node"), "--ros-args", "-p", f"problem_file:={path}",
             "-p", f"altitude:={ALTITUDE}", "-p", "v_max:=4.0", "-p", "a_max:=2.0",
             "-p", "j_max:=5.0"], env=child_env()).start()

    def start_tracker(self, key: Path) -> PythonChild:
        self.tracker = PythonChild.from_command(
            [executable("tracker_node"), "--ros-args", "-p",
             f"mavlink_url:={self.vehicle.mavlink_url}", "-p", "auto_start:=true",
             "-p", f"takeoff_altitude:={ALTITUDE}", "-p", "autopilot:=ardupilot",
             "-p", f"signing_key_file:={key}"], env=child_env()).start()
        return self.tracker

    def describe(self) -> str:
        parts = [f"vehicle alive {self.vehicle.alive()}:\n{self.vehicle.log_tail(15)}"]
        if self.tracker is not None:
            parts.append("tracker: " + self.tracker.describe())
        return "\n".join(parts)


@pytest.fixture(scope="module")
def mission(tmp_path_factory):
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    scratch = tmp_path_factory.mktemp("signing")
    serial2 = Serial2()
    ros = RosClient(context)
    try:
        with arducopter_sitl(scratch) as vehicle:
            mission = Mission(scratch, vehicle, serial2, ros)
            try:
                yield mission
            finally:
                for child in (mission.tracker, mission.planner):
                    if child is not None:
                        child.stop()
    finally:
        ros.close()
        serial2.close()
        context.try_shutdown()


def test_setup_signing_puts_the_key_on_the_autopilot(mission):
    serial2 = mission.serial2
    spoofer = Encoder(251)
    assert serial2.answered(spoofer, wait=20.0), "no answer to an unsigned command before " \
        "the key was set up: " + mission.describe()
    ftop = executable("ftop")
    result = subprocess.run(
        [ftop, "setup-signing", "--mavlink", mission.vehicle.mavlink_url, "--key-file",
         str(mission.key)], capture_output=True, text=True, timeout=90)
    assert result.returncode == 0, (result, mission.describe())
    assert "system 1 component 1 signs with the key" in result.stdout
    assert KEY.hex() not in result.stdout + result.stderr
    since = time.time()
    wait_for(lambda: len(serial2.heartbeats_since(since)) >= 3, 10.0, what="heartbeats")
    beats = serial2.heartbeats_since(since)
    assert all(signed and verified for _, signed, verified, _ in beats), beats
    assert not serial2.answered(Encoder(251)), "ArduPilot answered an unsigned command"
    assert not serial2.answered(Encoder(252, WRONG_KEY)), "it answered a wrongly signed one"
    assert serial2.answered(Encoder(253, KEY)), "no answer to a rightly signed command"


def test_with_a_wrong_key_the_tracker_says_so_and_does_not_fly(mission):
    ros, serial2 = mission.ros, mission.serial2
    mission.start_planner()
    started = time.time()
    tracker = mission.start_tracker(mission.wrong_key)
    state = ros.wait_state(
        lambda s: stamp(s) > started and s.dropped_bad_signature > 20, 30.0,
        "state: the vehicle's signatures do not verify")
    assert state.link_signed and not state.link_up and state.phase_name == "waiting"
    assert "the autopilot's key differs from signing_key_file" in state.link_security
    # it stays so until the vehicle could fly (its EKF uses GPS) and a little longer
    wait_for(lambda: serial2.said("using GPS"), 150.0, what="the vehicle's EKF using GPS")
    time.sleep(3.0)
    states = [s for s in ros.states if stamp(s) > started]
    assert all(not s.link_up and not s.armed and s.last_command == "" for s in states), \
        [(s.phase_name, s.last_command) for s in states[-3:]]
    beats = serial2.heartbeats_since(started)
    assert beats and not any(base & 0x80 for *_, base in beats), "the vehicle armed"
    tracker.process.kill()  # it never flew: no on_exit to wait for
    tracker.wait(10.0)
    assert WRONG_KEY.hex() not in "\n".join(tracker.output) + tracker.describe()


def test_the_mission_flies_signed(mission):
    ros = mission.ros
    started = time.time()
    tracker = mission.start_tracker(mission.key)
    tracking = ros.wait_state(lambda s: stamp(s) > started and s.phase_name == "tracking",
                              START_TIMEOUT, "tracking, signed")
    assert tracking.link_signed and tracking.armed and tracking.mode == "GUIDED"
    assert (tracking.dropped_unsigned, tracking.dropped_bad_signature,
            tracking.dropped_replayed) == (0, 0, 0), tracking.link_security
    assert tracking.vehicle_system_id == 1 and tracking.vehicle_address.startswith("127.0.0.1:")
    assert KEY.hex() not in "\n".join(tracker.output)


def test_a_third_processs_unsigned_or_wrongly_signed_commands_are_ignored(mission):
    ros, serial2 = mission.ros, mission.serial2
    ros.wait_state(lambda s: s.phase_name == "tracking", 60.0, "tracking")
    started = time.time()
    spoofers = [Encoder(251), Encoder(252, WRONG_KEY), Encoder(1, WRONG_KEY, component=191)]
    for _ in range(40):  # 2 s at 20 Hz: fly 60 m away, LAND, disarm (forced)
        for spoofer in spoofers:
            spoofer.mav.set_position_target_local_ned_send(
                0, 1, 1, 1, 0b110111111000, 60.0, 60.0, -ALTITUDE, 0, 0, 0, 0, 0, 0, 0, 0)
            spoofer.mav.command_long_send(1, 1, 176, 0, 1, COPTER_MODE_LAND, 0, 0, 0, 0, 0)
            spoofer.mav.command_long_send(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0)
            serial2.send(spoofer.take())
        time.sleep(0.05)
    time.sleep(2.0)
    for spoofer in spoofers:
        system = spoofer.mav.srcSystem
        assert not serial2.acks_to(system, 176, started) and not serial2.acks_to(
            system, 400, started), f"ArduPilot answered system {system}"
    states = [s for s in ros.states if stamp(s) >= started]
    assert states and all(s.phase_name == "tracking" and s.mode == "GUIDED" and s.armed
                          for s in states), [(s.phase_name, s.mode) for s in states[-3:]]
    poses = [p for p in ros.poses if stamp(p) >= started]
    farthest = max(math.hypot(p.pose.position.x, p.pose.position.y) for p in poses)
    assert farthest < 30.0, f"the vehicle went {farthest:.1f} m from home"
    assert serial2.answered(Encoder(253, KEY)), "the channel itself answers signed commands"


def test_spoofed_positions_never_reach_the_trackers_state(mission):
    ros = mission.ros
    ros.wait_state(lambda s: s.phase_name == "tracking", 60.0, "tracking")
    before = ros.states[-1]
    started = time.time()
    port = int(mission.vehicle.mavlink_url.rsplit(":", 1)[1])
    spoofers = [Encoder(1, None, 1), Encoder(1, WRONG_KEY, 1), Encoder(1, KEY, 1)]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender:
        for _ in range(40):
            for spoofer in spoofers:
                spoofer.mav.heartbeat_send(2, 3, 0x81, 4, 4)
                spoofer.mav.local_position_ned_send(0, 500.0, 500.0, -ALTITUDE, 0, 0, 0)
                for packet in spoofer.take():
                    sender.sendto(packet, ("127.0.0.1", port))
            time.sleep(0.05)
    after = ros.wait_state(
        lambda s: stamp(s) > started + 2.0 and s.dropped_bad_signature
        >= before.dropped_bad_signature + 80, 10.0, "the spoofed positions counted")
    assert after.dropped_unsigned >= before.dropped_unsigned + 80, after.link_security
    assert after.ignored_other_senders >= before.ignored_other_senders + 80, after.link_security
    assert after.phase_name == "tracking"
    poses = [p for p in ros.poses if stamp(p) >= started]
    assert poses and max(math.hypot(p.pose.position.x, p.pose.position.y)
                         for p in poses) < 30.0
