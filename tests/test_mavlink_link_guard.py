"""The link's signing and source filter (ftop_core.mavlink.link_guard), alone and in MavlinkLink.

Signatures are made by pymavlink's own signing code (an independent implementation of the
MAVLink 2 signature) and checked by the guard; the link tests run MavlinkLink against vehicle
peers and spoofers over real UDP loopback sockets.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from types import SimpleNamespace

import pytest
from ros_helpers import wait_for
from scripted_vehicle_peer import Peer

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega  # noqa: E402

from ftop_core.mavlink.connection import MavlinkLink  # noqa: E402
from ftop_core.mavlink.link_guard import (  # noqa: E402
    LinkGuard,
    LinkSecurity,
    SigningKeyError,
    load_signing_key,
    signing_timestamp,
)

KEY = bytes(range(1, 33))
OTHER_KEY = bytes(range(101, 133))


def key_file(tmp_path, data: bytes, mode: int = 0o600, name: str = "key"):
    path = tmp_path / name
    path.write_bytes(data)
    path.chmod(mode)
    return path


# ------------------------------------------------------------------------------- key files


def test_a_key_file_holds_32_raw_bytes_or_64_hex_digits(tmp_path):
    assert load_signing_key(key_file(tmp_path, KEY)) == KEY
    assert load_signing_key(key_file(tmp_path, KEY.hex().encode() + b"\n", name="hex")) == KEY
    assert load_signing_key(key_file(tmp_path, KEY, mode=0o400, name="ro")) == KEY


@pytest.mark.parametrize("data, mode, expected", [
    (KEY, 0o644, r"mode 0644 lets others read or change it; `chmod 600"),
    (KEY, 0o620, r"mode 0620 lets others"),
    (KEY[:31], 0o600, r"31 bytes; expected the 32-byte key, raw or as 64 hexadecimal digits"),
    (KEY.hex().encode()[:-1] + b"g", 0o600, r"64 bytes; expected the 32-byte key"),
    (bytes(32), 0o600, r"all zeros"),
])
def test_a_bad_key_file_says_why_and_never_shows_the_key(tmp_path, data, mode, expected):
    path = key_file(tmp_path, data, mode)
    with pytest.raises(SigningKeyError, match=expected) as caught:
        load_signing_key(path)
    text = str(caught.value)
    assert str(path) in text
    assert KEY.hex() not in text and KEY.hex()[:16] not in text and repr(KEY) not in text


def test_a_missing_key_file_or_a_directory_is_refused(tmp_path):
    with pytest.raises(SigningKeyError, match="does not exist"):
        load_signing_key(tmp_path / "nothing")
    with pytest.raises(SigningKeyError, match="not a regular file"):
        load_signing_key(tmp_path)


# ------------------------------------------------------------------------------ signatures


def sender(key: bytes | None, system: int = 1, component: int = 1, link_id: int = 0,
           timestamp: int | None = None):
    """A pymavlink encoder whose packets we collect (pymavlink's own signing)."""
    packets: list[bytes] = []
    mav = ardupilotmega.MAVLink(SimpleNamespace(write=packets.append), system, component)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = link_id
        mav.signing.timestamp = (signing_timestamp(time.time()) if timestamp is None
                                 else timestamp)
    return mav, packets


def receiver(guard: LinkGuard):
    connection = SimpleNamespace(mav=ardupilotmega.MAVLink(None, 7, 191))
    connection.mav.robust_parsing = True
    guard.attach(connection)
    return connection


def parse(connection, guard: LinkGuard, packet: bytes) -> list[str]:
    kinds = []
    for message in connection.mav.parse_buffer(packet) or []:
        if message.get_type() == "BAD_DATA":
            guard.dropped(message)
        kinds.append(message.get_type())
    return kinds


def position(mav, x: float = 1.0) -> None:
    mav.local_position_ned_send(1000, x, 2.0, -3.0, 0.0, 0.0, 0.0)


def test_signed_messages_verify_and_unsigned_bad_or_replayed_ones_are_dropped():
    guard = LinkGuard(KEY)
    connection = receiver(guard)
    good, good_packets = sender(KEY)
    wrong, wrong_packets = sender(OTHER_KEY)
    plain, plain_packets = sender(None)
    position(good)
    position(wrong)
    position(plain)
    assert parse(connection, guard, good_packets[0]) == ["LOCAL_POSITION_NED"]
    assert parse(connection, guard, good_packets[0]) == ["BAD_DATA"]  # the same one again
    assert parse(connection, guard, wrong_packets[0]) == ["BAD_DATA"]
    assert parse(connection, guard, plain_packets[0]) == ["BAD_DATA"]
    corrupt = bytearray(good_packets[0])
    corrupt[-1] ^= 0x01  # the signature's last byte
    assert parse(connection, guard, bytes(corrupt)) == ["BAD_DATA"]
    security = guard.snapshot()
    assert (security.unsigned, security.bad_signature, security.replayed) == (1, 2, 1)
    assert security.last_dropped.startswith("LOCAL_POSITION_NED from system 1 component 1")
    # our outgoing messages are signed and verify with the key (pymavlink's check)
    connection.mav.file = SimpleNamespace(write=(sent := []).append)
    connection.mav.heartbeat_send(18, 8, 0, 0, 4)
    check = ardupilotmega.MAVLink(None)
    check.signing.secret_key = KEY
    check.robust_parsing = True
    assert [m.get_type() for m in check.parse_buffer(sent[0])] == ["HEARTBEAT"]
    assert sent[0][2] & 0x01  # incompat flag: signed


def test_a_forged_future_timestamp_does_not_lock_out_the_vehicle():
    """Pymavlink stores a stream's timestamp before it checks the signature; the guard not."""
    future = signing_timestamp(time.time()) + 10**12
    forger, forged = sender(OTHER_KEY, timestamp=future)
    vehicle, genuine = sender(KEY)
    position(forger)
    position(vehicle)
    position(vehicle, x=5.0)

    stock = ardupilotmega.MAVLink(None)  # pymavlink's own check, for contrast
    stock.signing.secret_key = KEY
    stock.robust_parsing = True
    assert [m.get_type() for m in stock.parse_buffer(forged[0])] == ["BAD_DATA"]
    assert [m.get_type() for m in stock.parse_buffer(genuine[0])] == ["BAD_DATA"]  # locked out

    guard = LinkGuard(KEY)
    connection = receiver(guard)
    assert parse(connection, guard, forged[0]) == ["BAD_DATA"]
    assert parse(connection, guard, genuine[0]) == ["LOCAL_POSITION_NED"]
    assert parse(connection, guard, genuine[1]) == ["LOCAL_POSITION_NED"]
    assert guard.snapshot().bad_signature == 1


def test_an_unsigned_guard_reads_everything_and_says_unsigned():
    guard = LinkGuard(None)
    connection = receiver(guard)
    signed, packets = sender(KEY)
    position(signed)
    assert parse(connection, guard, packets[0]) == ["LOCAL_POSITION_NED"]
    security = guard.snapshot()
    assert security == LinkSecurity(signed=False)
    assert security.diagnosis(link_up=True) == "unsigned"


def test_the_diagnosis_names_the_likely_cause():
    wrong = LinkSecurity(signed=True, bad_signature=40)
    assert "the autopilot's key differs from signing_key_file" in wrong.diagnosis(False)
    none = LinkSecurity(signed=True, unsigned=40, bad_signature=1)
    assert "the autopilot has no signing key" in none.diagnosis(False)
    flying = LinkSecurity(signed=True, unsigned=3, other_senders=2, last_dropped="x: unsigned")
    assert flying.diagnosis(True) == ("signed; ignored 3 unsigned, 2 from other senders; "
                                      "last: x: unsigned")


# ------------------------------------------------------------------------- links over UDP


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def link(url, guard=None) -> MavlinkLink:
    return MavlinkLink(url, system_id=7, component_id=191, link_timeout=1.0, guard=guard)


class Spoofer:
    """Another process's socket sending to the tracker's port with the vehicle's ids."""

    def __init__(self, port: int, *, system: int = 1, key: bytes | None = None):
        self.connection = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=system, source_component=1,
            dialect="ardupilotmega")
        if key is not None:
            self.connection.setup_signing(key, sign_outgoing=True)

    def send(self, count: int = 20, x: float = 500.0) -> None:
        for _ in range(count):
            self.connection.mav.heartbeat_send(2, 3, 1, 0, 3)
            self.connection.mav.local_position_ned_send(1000, x, 0.0, -3.0, 0.0, 0.0, 0.0)
            time.sleep(0.01)

    def received(self) -> int:
        count = 0
        while self.connection.recv_match(blocking=False) is not None:
            count += 1
        return count

    def close(self) -> None:
        self.connection.close()


def test_a_spoofer_on_the_vehicles_port_never_moves_the_view():
    port = free_port()
    with link(f"udpin:127.0.0.1:{port}") as mavlink, \
            Peer(f"udpout:127.0.0.1:{port}", position_rate=20.0):
        wait_for(lambda: mavlink.telemetry().position_ned is not None, 5.0, what="a position")
        spoofer = Spoofer(port)  # same system and component ids, another address
        other_system = Spoofer(port, system=2)
        try:
            spoofer.received()
            spoofer.send()
            other_system.send()
            deadline = time.monotonic() + 1.0
            while time.monotonic() < deadline:
                assert mavlink.telemetry().position_ned.tolist() == [1.0, 2.0, -3.0]
                time.sleep(0.01)
            security = mavlink.telemetry().security
            assert not security.signed
            assert security.other_senders >= 70, security  # 2 x 20 x (HEARTBEAT + position)
            senders = dict(security.senders)
            assert sum(n for s, n in senders.items() if s.startswith("system 1 component 1 at "
                                                                     "127.0.0.1:")) >= 35
            assert sum(n for s, n in senders.items() if s.startswith("system 2 ")) >= 35
            assert "not the vehicle's address 127.0.0.1:" in security.diagnosis(True) or \
                "another system" in security.last_dropped
            time.sleep(1.2)  # one of our 1 Hz heartbeats: it goes to the vehicle only
            assert spoofer.received() == 0 and other_system.received() == 0
            assert mavlink.telemetry().system_id == 1
        finally:
            spoofer.close()
            other_system.close()


def test_vehicle_system_id_picks_the_vehicle_among_two_on_one_port():
    port = free_port()
    guard = LinkGuard(vehicle_system_id=2)
    with Peer(f"udpout:127.0.0.1:{port}", position_rate=20.0), \
            Peer(f"udpout:127.0.0.1:{port}", system_id=2, position_rate=20.0,
                 position=(7.0, 8.0, -9.0)), \
            link(f"udpin:127.0.0.1:{port}", guard) as mavlink:
        telemetry = wait_for(lambda: (t := mavlink.telemetry()).position_ned is not None and t,
                             5.0, what="a position")
        assert telemetry.system_id == 2 and telemetry.position_ned.tolist() == [7.0, 8.0, -9.0]
        wait_for(lambda: mavlink.telemetry().security.other_senders > 10, 3.0,
                 what="system 1 ignored")
        assert mavlink.telemetry().position_ned.tolist() == [7.0, 8.0, -9.0]


def test_a_signed_link_flies_with_a_signing_vehicle_and_drops_the_rest():
    port = free_port()
    with link(f"udpin:127.0.0.1:{port}", LinkGuard(KEY)) as mavlink, \
            Peer(f"udpout:127.0.0.1:{port}", position_rate=20.0, signing_key=KEY) as vehicle:
        wait_for(lambda: mavlink.telemetry().position_ned is not None, 5.0, what="a position")
        wait_for(lambda: vehicle.messages("HEARTBEAT"), 3.0, what="our heartbeat")
        _, ours = vehicle.messages("HEARTBEAT")[0]
        assert ours.get_signed()
        unsigned = Spoofer(port)
        wrong = Spoofer(port, key=OTHER_KEY)
        try:
            unsigned.send()
            wrong.send()
            wait_for(lambda: mavlink.telemetry().security.bad_signature >= 40, 3.0,
                     what="the wrongly signed ones dropped")
            security = mavlink.telemetry().security
            assert security.signed and security.unsigned >= 40, security
            assert mavlink.telemetry().position_ned.tolist() == [1.0, 2.0, -3.0]
        finally:
            unsigned.close()
            wrong.close()


@pytest.mark.parametrize("vehicle_key, cause", [
    (OTHER_KEY, "the autopilot's key differs from signing_key_file"),
    (None, "the autopilot has no signing key"),
])
def test_a_signed_link_never_comes_up_with_a_vehicle_of_another_key(vehicle_key, cause):
    port = free_port()
    with link(f"udpin:127.0.0.1:{port}", LinkGuard(KEY)) as mavlink, \
            Peer(f"udpout:127.0.0.1:{port}", position_rate=20.0, signing_key=vehicle_key):
        wait_for(lambda: mavlink.telemetry().security.dropped_unsigned_or_bad > 20, 5.0,
                 what="the vehicle's messages dropped")
        telemetry = mavlink.telemetry()
        assert not telemetry.link_up and telemetry.position_ned is None
        assert cause in telemetry.security.diagnosis(telemetry.link_up)


def test_ftop_signing_key_writes_a_private_key_once(tmp_path):
    ftop = os.path.join(os.path.dirname(sys.executable), "ftop")
    path = tmp_path / "vehicle.key"
    first = subprocess.run([ftop, "signing-key", str(path)], capture_output=True, text=True,
                           timeout=60)
    assert first.returncode == 0, first
    assert oct(path.stat().st_mode & 0o777) == "0o600"
    key = load_signing_key(path)
    assert key.hex() not in first.stdout + first.stderr
    again = subprocess.run([ftop, "signing-key", str(path)], capture_output=True, text=True,
                           timeout=60)
    assert again.returncode == 2 and "exists already" in again.stderr
    assert load_signing_key(path) == key


def test_ftop_setup_signing_says_what_it_did_not_find(tmp_path):
    ftop = os.path.join(os.path.dirname(sys.executable), "ftop")
    good = key_file(tmp_path, KEY)
    loose = key_file(tmp_path, KEY, mode=0o644, name="loose")
    url = f"udpin:127.0.0.1:{free_port()}"
    silent = subprocess.run([ftop, "setup-signing", "--mavlink", url, "--key-file", str(good),
                             "--timeout", "1.5"], capture_output=True, text=True, timeout=60)
    assert silent.returncode == 2, silent
    assert silent.stderr.strip() == (f"ftop setup-signing: error: no flight controller's "
                                     f"HEARTBEAT on {url} within 1.5 s")
    refused = subprocess.run([ftop, "setup-signing", "--mavlink", url, "--key-file", str(loose)],
                             capture_output=True, text=True, timeout=60)
    assert refused.returncode == 2 and "mode 0644 lets others read" in refused.stderr
    assert KEY.hex() not in silent.stderr + refused.stderr


def test_ftop_setup_signing_refuses_an_armed_vehicle(tmp_path):
    ftop = os.path.join(os.path.dirname(sys.executable), "ftop")
    port = free_port()
    with Peer(f"udpout:127.0.0.1:{port}") as vehicle:
        vehicle.base_mode = 0x81  # armed
        result = subprocess.run(
            [ftop, "setup-signing", "--mavlink", f"udpin:127.0.0.1:{port}", "--key-file",
             str(key_file(tmp_path, KEY)), "--timeout", "10"], capture_output=True, text=True,
            timeout=60)
        assert result.returncode == 2, result
        assert "system 1 is armed: autopilots refuse SETUP_SIGNING while armed" in result.stderr
        assert not vehicle.messages("SETUP_SIGNING")
