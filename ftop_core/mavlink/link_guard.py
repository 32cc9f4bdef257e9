"""Who the MAVLink link listens to: MAVLink 2 message signing and the vehicle's source.

:class:`LinkGuard` is the part of :class:`.connection.MavlinkLink` that decides which incoming
messages reach the tracker's view of the vehicle, and counts the others:

- **Signing** (a 32-byte secret key, :func:`load_signing_key`): every outgoing message is
  signed (pymavlink's signing: SHA-256 of key + packet, 48 bits, with a 10 us timestamp since
  2015-01-01 and link id 0); every incoming message without a valid signature is dropped by the
  parser and counted: *unsigned* (no signature, or MAVLink 1), *bad signature* (a signature
  that does not verify: another key, or bytes changed) and *replayed* (a valid signature
  whose timestamp is not newer than the last one of its stream, or a new stream more than a
  minute behind ours). The signature is checked before the timestamp, as the MAVLink C
  library (and so ArduPilot) does; pymavlink's own check stores a stream's timestamp before
  it verifies the signature, so one forged packet with a far-future timestamp would make the
  vehicle's genuine messages look replayed: the guard replaces that check on its
  connection.
- **The vehicle's source**: the link locks on one flight controller (its system and component
  id, the first one heard, or ``vehicle_system_id`` when given) and, on UDP where one socket
  hears many senders, on the network address its HEARTBEAT came from. Messages from any other
  system id, and messages that claim the vehicle's ids from another address (a second vehicle
  answering on the same port, a spoofer), never reach the telemetry; they are counted per
  sender. Our own messages then go to the vehicle's address only. The address lock is released
  when the link is lost (a restarted vehicle may come back from a new port); the ids stay.

:class:`LinkSecurity` is the snapshot the tracker publishes on ``state``. The key itself is
never part of it, of a message or of a log line. Plain Python (pymavlink objects are passed
in), no ROS.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import stat
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = [
    "KEY_LENGTH",
    "LinkGuard",
    "LinkSecurity",
    "SigningKeyError",
    "load_signing_key",
    "signing_timestamp",
]

#: Bytes of a MAVLink 2 signing key.
KEY_LENGTH = 32
#: 2015-01-01T00:00:00Z, the origin of MAVLink signing timestamps (s since the Unix epoch).
SIGNING_EPOCH = 1420070400
#: A new stream may start at most this far (10 us units: 1 min) behind our timestamp.
NEW_STREAM_WINDOW = 60 * 100_000
#: Senders remembered one by one (more are counted together).
MAX_SENDERS = 16

_MAVLINK2_MAGIC = 0xFD
_MAVLINK1_MAGIC = 0xFE
_IFLAG_SIGNED = 0x01
_SIGNATURE_LENGTH = 13


class SigningKeyError(ValueError):
    """A signing key file that cannot be used (the message names the file and why)."""


def load_signing_key(path: str | Path) -> bytes:
    """The 32-byte secret of a key file; SigningKeyError naming what is wrong.

    The file holds the key as 32 raw bytes, or as 64 hexadecimal digits (an optional newline
    after them): the form ``sha256sum`` prints for a passphrase, which is how MAVProxy and
    Mission Planner derive theirs. It must be a regular file of ours, readable and writable by
    its owner only (mode 0600 or 0400, as ssh asks of private keys): a key others can read is
    no secret. The key's bytes never appear in an error.
    """
    path = Path(path)
    try:
        info = path.stat()
    except FileNotFoundError:
        raise SigningKeyError(f"signing key file {path}: does not exist") from None
    except OSError as error:
        raise SigningKeyError(f"signing key file {path}: {error.strerror}") from None
    if not stat.S_ISREG(info.st_mode):
        raise SigningKeyError(f"signing key file {path}: not a regular file")
    mode = stat.S_IMODE(info.st_mode)
    if mode & 0o077:
        raise SigningKeyError(
            f"signing key file {path}: mode {mode:04o} lets others read or change it; "
            f"`chmod 600 {path}`")
    if hasattr(os, "geteuid") and info.st_uid not in (os.geteuid(), 0):
        raise SigningKeyError(f"signing key file {path}: owned by user {info.st_uid}, not by "
                              "this process's user (or root)")
    try:
        data = path.read_bytes()
    except OSError as error:
        raise SigningKeyError(f"signing key file {path}: {error.strerror}") from None
    if len(data) == KEY_LENGTH:
        key = data
    else:
        text = data.strip()
        try:
            key = bytes.fromhex(text.decode("ascii")) if len(text) == 2 * KEY_LENGTH else b""
        except (UnicodeDecodeError, ValueError):
            key = b""
        if len(key) != KEY_LENGTH:
            raise SigningKeyError(
                f"signing key file {path}: {len(data)} bytes; expected the {KEY_LENGTH}-byte "
                f"key, raw or as {2 * KEY_LENGTH} hexadecimal digits")
    if not any(key):
        raise SigningKeyError(f"signing key file {path}: the key is all zeros, which MAVLink "
                              "reserves for 'signing off'")
    return key


def signing_timestamp(wall_time: float) -> int:
    """A MAVLink signing timestamp (10 us units since 2015-01-01) of a Unix time, s."""
    return max(0, int((wall_time - SIGNING_EPOCH) * 100_000))


@dataclass(frozen=True)
class LinkSecurity:
    """What the guard let through and what it dropped (counts since the link opened).

    Attributes:
        signed: outgoing messages are signed and unsigned ones are dropped (a key is set).
        unsigned: incoming messages dropped for having no signature (signed links only).
        bad_signature: dropped for a signature that does not verify (wrong key, changed bytes).
        replayed: dropped for a valid signature with an old timestamp.
        other_senders: messages from another system, or with the vehicle's ids from another
            address, that were ignored.
        senders: per ignored sender (``system S component C [at HOST:PORT]``) its count, at
            most :data:`MAX_SENDERS` of them.
        last_dropped: the last message dropped or ignored and why, e.g. ``LOCAL_POSITION_NED
            from system 1 component 1 at 127.0.0.1:40311: not the vehicle's address``.
        vehicle_address: where the vehicle's messages come from (UDP), "" otherwise.
    """

    signed: bool
    unsigned: int = 0
    bad_signature: int = 0
    replayed: int = 0
    other_senders: int = 0
    senders: tuple[tuple[str, int], ...] = ()
    last_dropped: str = ""
    vehicle_address: str = ""

    @property
    def dropped_unsigned_or_bad(self) -> int:
        """Every message dropped by the signature check."""
        return self.unsigned + self.bad_signature + self.replayed

    def diagnosis(self, link_up: bool) -> str:
        """One line for ``state``: whether the link is signed and what was dropped."""
        parts = ["signed" if self.signed else "unsigned"]
        if self.signed and not link_up and self.dropped_unsigned_or_bad:
            if self.bad_signature >= max(self.unsigned, self.replayed):
                parts.append(f"no valid message from the vehicle: {self.bad_signature} with a "
                             "bad signature (the autopilot's key differs from "
                             "signing_key_file?)")
            elif self.unsigned >= self.replayed:
                parts.append(f"no valid message from the vehicle: {self.unsigned} unsigned "
                             "(the autopilot has no signing key? see docs/flying.md)")
            else:
                parts.append(f"no valid message from the vehicle: {self.replayed} with an old "
                             "timestamp (replayed, or the autopilot's clock is behind)")
        counts = [f"{n} {what}" for n, what in (
            (self.unsigned, "unsigned"), (self.bad_signature, "with a bad signature"),
            (self.replayed, "replayed"), (self.other_senders, "from other senders"))
            if n]
        if counts:
            parts.append("ignored " + ", ".join(counts))
        if self.last_dropped:
            parts.append(f"last: {self.last_dropped}")
        return "; ".join(parts)


def _address_text(address: Any) -> str:
    if isinstance(address, tuple) and len(address) >= 2:
        return f"{address[0]}:{address[1]}"
    return ""


class LinkGuard:
    """Signing and source filtering of one link (see the module docstring).

    Args:
        key: the 32-byte signing key (:func:`load_signing_key`), or None: an unsigned link,
            as before signing existed (signed incoming messages are still read).
        vehicle_system_id: the vehicle's MAVLink system id, 1..255; 0: the first flight
            controller heard.
        wall_clock: Unix time, s (the signing timestamp starts from it).
    """

    def __init__(self, key: bytes | None = None, *, vehicle_system_id: int = 0,
                 wall_clock: Callable[[], float] = time.time) -> None:
        if key is not None and (len(key) != KEY_LENGTH or not any(key)):
            raise ValueError(f"a signing key is {KEY_LENGTH} bytes, not all zero")
        if isinstance(vehicle_system_id, bool) or not 0 <= int(vehicle_system_id) <= 255:
            raise ValueError(f"vehicle_system_id must be 0..255, got {vehicle_system_id!r}")
        self._key = key
        self.vehicle_system_id = int(vehicle_system_id)
        self._wall_clock = wall_clock
        self._connection: Any = None
        self._sender: Any = None  # address of the datagram being parsed (UDP)
        self._vehicle_address: Any = None
        self._verdict = ""  # why the last signed packet failed: "bad" or "replayed"
        self._unsigned = self._bad = self._replayed = self._others = 0
        self._senders: dict[str, int] = {}
        self._last = ""

    @property
    def signed(self) -> bool:
        """A key is set: outgoing messages signed, unsigned incoming ones dropped."""
        return self._key is not None

    # ----------------------------------------------------------------- the connection's side

    def attach(self, connection: Any) -> None:
        """Set up signing on a newly opened pymavlink connection (nothing if unsigned)."""
        self._connection = connection
        self._sender = None
        if self._key is None:
            return
        signing = connection.mav.signing
        signing.secret_key = self._key
        signing.sign_outgoing = True
        signing.link_id = 0
        signing.timestamp = max(signing.timestamp, signing_timestamp(self._wall_clock()))
        signing.allow_unsigned_callback = None  # unsigned messages are dropped by the parser
        signing.stream_timestamps = {}
        connection.mav.check_signature = self._check_signature

    def receive(self, connection: Any, size: int = 65536) -> bytes:
        """One read of the connection; on a listening UDP socket, remembers who sent it.

        pymavlink's own ``recv`` of a listening UDP socket adds every sender to the peers it
        writes to; here only the vehicle is a peer once the link has locked on it.
        """
        port = getattr(connection, "port", None)
        if not getattr(connection, "udp_server", False) or not hasattr(port, "recvfrom"):
            self._sender = None
            return connection.recv(size)
        try:
            data, address = port.recvfrom(size)
        except BlockingIOError:
            return b""
        except OSError as error:
            if getattr(error, "errno", None) in (11, 111):  # EAGAIN, ECONNREFUSED
                return b""
            raise
        self._sender = address
        clients = getattr(connection, "clients", None)
        if clients is not None and (self._vehicle_address is None
                                    or address == self._vehicle_address):
            clients.add(address)
            alive = getattr(connection, "clients_last_alive", None)
            if alive is not None:
                alive[address] = time.time()
        return data

    def dropped(self, message: Any) -> None:
        """A BAD_DATA from the parser: counted when the signature check dropped it."""
        if getattr(message, "reason", "") != "Invalid signature":
            return
        data = bytes(getattr(message, "data", b"") or b"")
        signed = len(data) > 2 and data[0] == _MAVLINK2_MAGIC and data[2] & _IFLAG_SIGNED
        if not signed:
            self._unsigned += 1
            why = "unsigned"
        elif self._verdict == "replayed":
            self._replayed += 1
            why = "old signing timestamp (replayed?)"
        else:
            self._bad += 1
            why = "bad signature"
        self._last = f"{_describe_raw(data)}{self._from()}: {why}"
        self._verdict = ""

    def admit(self, message: Any, vehicle: tuple[int | None, int | None]) -> bool:
        """Whether a parsed message comes from the vehicle (or may, before the lock).

        ``vehicle``: the (system, component) the link has locked on, (None, None) before.
        Messages of other systems, and of the vehicle's system from another address, are
        counted and refused. Before the lock only ``vehicle_system_id`` (when set) filters.
        """
        system = message.get_srcSystem()
        target = vehicle[0] if vehicle[0] is not None else (self.vehicle_system_id or None)
        if target is None:
            return True
        if system != target:
            self._ignore(message, "another system")
            return False
        if (vehicle[0] is not None and self._vehicle_address is not None
                and self._sender is not None and self._sender != self._vehicle_address):
            self._ignore(message, "not the vehicle's address "
                                  f"{_address_text(self._vehicle_address)}")
            return False
        return True

    def locked(self) -> None:
        """The link locked on the vehicle with the message just parsed: keep its address."""
        self._vehicle_address = self._sender
        clients = getattr(self._connection, "clients", None)
        if self._sender is not None and clients is not None:
            clients.intersection_update({self._sender})
            clients.add(self._sender)

    def link_lost(self) -> None:
        """The vehicle fell silent: accept it from a new address when it comes back."""
        self._vehicle_address = None

    def snapshot(self) -> LinkSecurity:
        """The counts so far (read by other threads: plain ints, a copied dict)."""
        return LinkSecurity(
            signed=self.signed, unsigned=self._unsigned, bad_signature=self._bad,
            replayed=self._replayed, other_senders=self._others,
            senders=tuple(sorted(dict(self._senders).items())), last_dropped=self._last,
            vehicle_address=_address_text(self._vehicle_address))

    # ------------------------------------------------------------------------------ inside

    def _from(self) -> str:
        address = _address_text(self._sender)
        return f" at {address}" if address else ""

    def _ignore(self, message: Any, why: str) -> None:
        self._others += 1
        sender = (f"system {message.get_srcSystem()} component {message.get_srcComponent()}"
                  + self._from())
        if sender in self._senders or len(self._senders) < MAX_SENDERS:
            self._senders[sender] = self._senders.get(sender, 0) + 1
        else:
            self._senders["others"] = self._senders.get("others", 0) + 1
        self._last = f"{message.get_type()} from {sender}: {why}"

    def _check_signature(self, buffer: bytearray, system: int, component: int) -> bool:
        """MAVLink 2 signature check: the signature first, then the stream's timestamp."""
        assert self._key is not None and self._connection is not None
        signing = self._connection.mav.signing
        expected = hashlib.sha256(self._key + bytes(buffer[:-6])).digest()[:6]
        if not hmac.compare_digest(expected, bytes(buffer[-6:])):
            self._verdict = "bad"
            return False
        link_id = buffer[-_SIGNATURE_LENGTH]
        stamp = int.from_bytes(bytes(buffer[-12:-6]), "little")
        stream = (link_id, system, component)
        last = signing.stream_timestamps.get(stream)
        if (last is not None and stamp <= last) or (
                last is None and stamp + NEW_STREAM_WINDOW < signing.timestamp):
            self._verdict = "replayed"
            return False
        signing.stream_timestamps[stream] = stamp
        signing.timestamp = max(signing.timestamp, stamp)
        self._verdict = ""
        return True


def _describe_raw(data: bytes) -> str:
    """``MESSAGE_NAME from system S component C`` of a raw packet's header."""
    if len(data) >= 10 and data[0] == _MAVLINK2_MAGIC:
        system, component = data[5], data[6]
        message_id = data[7] | data[8] << 8 | data[9] << 16
    elif len(data) >= 6 and data[0] == _MAVLINK1_MAGIC:
        system, component, message_id = data[3], data[4], data[5]
    else:
        return "a packet"
    return f"{_message_name(message_id)} from system {system} component {component}"


def _message_name(message_id: int) -> str:
    try:
        from pymavlink.dialects.v20 import ardupilotmega

        return ardupilotmega.mavlink_map[message_id].msgname
    except (ImportError, KeyError, AttributeError):
        return f"message {message_id}"
