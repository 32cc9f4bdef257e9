"""Putting a signing key on an autopilot over MAVLink (SETUP_SIGNING), once, and a new key file.

:func:`setup_signing` is what ``ftop setup-signing`` runs: it opens the link as a ground
station would (system 255, component 190), waits for the vehicle's HEARTBEAT, refuses if the
vehicle is armed (ArduPilot ignores SETUP_SIGNING while armed and says so in a STATUSTEXT),
sends SETUP_SIGNING with the new key and the current signing timestamp, and confirms it: from
then on its link signs with the new key and drops unsigned messages, and the setup is done when
a HEARTBEAT of the vehicle arrives that verifies with the new key. SETUP_SIGNING has no ACK:
that signed HEARTBEAT is the only confirmation. Until it comes, SETUP_SIGNING is sent again
every ``resend_interval`` s (signed with the new key: an autopilot without a key reads signed
messages, one that took the key checks them).

ArduPilot (GCS_Signing.cpp) stores the key with its timestamp, enables signing on every link at
once and from then on drops unsigned and wrongly signed messages on every link but its first
(SERIAL0, USB on boards; RADIO_STATUS excepted). An autopilot that already has a key drops an
unsigned SETUP_SIGNING on those links: give the old key (``old_key``) to sign the first one, or
send it over SERIAL0/USB. All zeros as key and timestamp turns signing off (this function never
sends that).

:func:`write_new_key` makes a key file (32 random bytes from the OS, mode 0600, never over an
existing file).
"""

from __future__ import annotations

import os
import secrets
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from .link_guard import KEY_LENGTH, LinkGuard, signing_timestamp
from .protocol import MAV_AUTOPILOT_INVALID, MAV_MODE_FLAG_SAFETY_ARMED, MAV_TYPE_GCS

__all__ = ["SigningSetupError", "SigningSetupResult", "setup_signing", "write_new_key"]

os.environ.setdefault("MAVLINK20", "1")  # SETUP_SIGNING and signatures are MAVLink 2

#: Our ids on the link while setting up: a ground station's.
SETUP_SYSTEM_ID = 255
SETUP_COMPONENT_ID = 190


class SigningSetupError(RuntimeError):
    """The key could not be put on the vehicle (the message says what was seen)."""


@dataclass(frozen=True)
class SigningSetupResult:
    """A confirmed setup: the vehicle, how many SETUP_SIGNING were sent, seconds it took."""

    system_id: int
    component_id: int
    attempts: int
    seconds: float


def write_new_key(path: str | Path) -> Path:
    """A new random signing key in a new file (mode 0600); FileExistsError if it exists."""
    path = Path(path)
    descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(descriptor, "wb") as stream:
        stream.write(secrets.token_bytes(KEY_LENGTH))
    return path


def setup_signing(
    url: str,
    key: bytes,
    *,
    old_key: bytes | None = None,
    vehicle_system_id: int = 0,
    timeout: float = 30.0,
    resend_interval: float = 2.0,
    clock: Callable[[], float] = time.monotonic,
    progress: Callable[[str], None] | None = None,
) -> SigningSetupResult:
    """Put ``key`` on the vehicle at ``url`` and confirm it (see the module docstring).

    Raises SigningSetupError (no vehicle heard, vehicle armed, no HEARTBEAT signed with the
    new key within ``timeout`` s) or ValueError (a bad key or URL).
    """
    from pymavlink import mavutil

    from .connection import validate_url

    validate_url(url)
    LinkGuard(key)  # validates the key
    started = clock()
    deadline = started + timeout
    say = progress or (lambda text: None)
    connection = mavutil.mavlink_connection(
        url, source_system=SETUP_SYSTEM_ID, source_component=SETUP_COMPONENT_ID,
        dialect="ardupilotmega", autoreconnect=False)
    try:
        connection.mav.robust_parsing = True
        if old_key is not None:
            LinkGuard(old_key).attach(connection)
            connection.mav.signing.allow_unsigned_callback = lambda mav, message_id: True
        vehicle = _wait_for_vehicle(connection, vehicle_system_id, deadline, clock)
        if vehicle is None:
            raise SigningSetupError(f"no flight controller's HEARTBEAT on {url} within "
                                    f"{timeout:g} s" + (" (unsigned, or signed with the old "
                                                        "key)" if old_key else ""))
        system, component, base_mode = vehicle
        if base_mode & MAV_MODE_FLAG_SAFETY_ARMED:
            raise SigningSetupError(f"system {system} is armed: autopilots refuse SETUP_SIGNING "
                                    "while armed (ArduPilot: \"Won't setup signing when "
                                    "armed\"); disarm first")
        say(f"vehicle: system {system} component {component}; sending SETUP_SIGNING")
        attempts = 0
        verified = LinkGuard(key, vehicle_system_id=system)
        next_send = clock()
        while clock() < deadline:
            if clock() >= next_send:
                connection.mav.setup_signing_send(
                    system, component, list(key), signing_timestamp(time.time()))
                connection.mav.heartbeat_send(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, 4)
                attempts += 1
                if attempts == 1:
                    verified.attach(connection)  # from now on: the new key, both ways
                next_send = clock() + resend_interval
            message = connection.recv_match(blocking=True, timeout=0.2)
            if message is None:
                continue
            if message.get_type() == "BAD_DATA":
                verified.dropped(message)  # counted for the error below
            elif message.get_type() == "HEARTBEAT" and attempts and (
                    message.get_srcSystem(), message.get_srcComponent()) == (system, component):
                # the parser holds the new key now: this one verified with it
                return SigningSetupResult(system, component, attempts, clock() - started)
        security = verified.snapshot()
        raise SigningSetupError(
            f"system {system}: no HEARTBEAT signed with the new key within {timeout:g} s "
            f"after {attempts} SETUP_SIGNING ({security.unsigned} unsigned, "
            f"{security.bad_signature} with another signature): it already has a key "
            "(give the old one, or use its SERIAL0/USB link), or it is not an autopilot that "
            "supports signing")
    finally:
        connection.close()


def _wait_for_vehicle(connection: object, system_id: int, deadline: float,
                      clock: Callable[[], float]) -> tuple[int, int, int] | None:
    next_heartbeat = clock()
    while clock() < deadline:
        if clock() >= next_heartbeat:
            connection.mav.heartbeat_send(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, 4)
            next_heartbeat = clock() + 1.0
        message = connection.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
        if message is None or message.autopilot == MAV_AUTOPILOT_INVALID:
            continue
        if system_id and message.get_srcSystem() != system_id:
            continue
        return message.get_srcSystem(), message.get_srcComponent(), int(message.base_mode)
    return None
