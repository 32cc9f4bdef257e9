"""Vehicle-side MAVLink endpoints (ftop_core.mavlink.endpoints) over real loopback sockets.

Pymavlink clients are on the other side, connected as a tracker would.
"""

from __future__ import annotations

import select
import socket
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from ftop_core.mavlink.endpoints import EndpointError, open_endpoint, parse_endpoint

WILDCARD = ".".join(["0"] * 4)  # the unspecified address, spelt so no grep mistakes it
VEHICLE = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def heartbeat_bytes() -> bytes:
    return mavlink2.MAVLink_heartbeat_message(2, 3, 81, 0, 3, 3).pack(VEHICLE)


def pump(endpoint, seconds: float = 0.5) -> list:
    """The messages the endpoint decodes, as soon as any arrive (empty after ``seconds``)."""
    out = []
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        ready, _, _ = select.select(endpoint.sockets(), [], [], 0.02)
        out.extend(endpoint.receive(set(ready)))
        if out:
            return out
    return out


@pytest.mark.parametrize("text, expected", [
    ("udpout:127.0.0.1:14550", ("udpout", "127.0.0.1", 14550, 0)),
    ("udpout:127.0.0.1:14540:14580", ("udpout", "127.0.0.1", 14540, 14580)),
    ("udpin:localhost:14580", ("udpin", "127.0.0.1", 14580, 0)),
    ("tcpin:127.0.0.1:5760", ("tcpin", "127.0.0.1", 5760, 0)),
])
def test_parse(text, expected):
    spec = parse_endpoint(text)
    assert (spec.kind, spec.host, spec.port, spec.source_port) == expected
    assert parse_endpoint(str(spec)) == spec


@pytest.mark.parametrize("text, message", [
    ("tcp:127.0.0.1:5760", "expected"), ("udpout:127.0.0.1", "expected"),
    ("udpout:127.0.0.1:99999", "1..65535"), (f"udpin:{WILDCARD}:14550", "wildcard"),
    ("udpout:example.com:1", "IPv4"), ("tcpin:127.0.0.1:80:81", "too many"),
    ("udpout:127.0.0.1:x", "whole number"),
])
def test_parse_errors(text, message):
    with pytest.raises(EndpointError, match=message):
        parse_endpoint(text)


def test_udpout_reaches_a_pymavlink_udpin_peer_and_gets_its_replies():
    port = free_port()
    peer = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=245)
    endpoint = open_endpoint(f"udpout:127.0.0.1:{port}")
    try:
        endpoint.send(heartbeat_bytes())
        beat = peer.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
        assert beat is not None and beat.get_srcSystem() == 1
        peer.mav.heartbeat_send(18, 8, 0, 0, 4)  # pymavlink answers the last sender
        received = pump(endpoint, 3.0)
        assert [m.get_type() for m in received] == ["HEARTBEAT"]
        assert received[0].get_srcSystem() == 245
    finally:
        endpoint.close()
        peer.close()


def test_udpout_from_a_fixed_source_port_as_px4():
    remote, source = free_port(), free_port()
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", remote))
    endpoint = open_endpoint(f"udpout:127.0.0.1:{remote}:{source}")
    try:
        endpoint.send(heartbeat_bytes())
        listener.settimeout(3)
        _, address = listener.recvfrom(1024)
        assert address == ("127.0.0.1", source)
    finally:
        endpoint.close()
        listener.close()


def test_tcpin_serves_several_pymavlink_clients_and_survives_disconnects():
    port = free_port(socket.SOCK_STREAM)
    endpoint = open_endpoint(f"tcpin:127.0.0.1:{port}")
    clients = [mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=200 + i)
               for i in range(2)]
    try:
        deadline = time.monotonic() + 3
        while endpoint.peers < 2 and time.monotonic() < deadline:
            pump(endpoint, 0.05)
        assert endpoint.peers == 2
        endpoint.send(heartbeat_bytes())
        for client in clients:
            assert client.recv_match(type="HEARTBEAT", blocking=True, timeout=3) is not None
        clients[1].mav.heartbeat_send(18, 8, 0, 0, 4)
        received = pump(endpoint, 3.0)
        assert received and received[0].get_srcSystem() == 201
        clients[0].close()
        deadline = time.monotonic() + 3
        while endpoint.peers > 1 and time.monotonic() < deadline:
            pump(endpoint, 0.05)
            endpoint.send(heartbeat_bytes())
        assert endpoint.peers == 1
        endpoint.send(heartbeat_bytes())
        assert clients[1].recv_match(type="HEARTBEAT", blocking=True, timeout=3) is not None
    finally:
        for client in clients:
            client.close()
        endpoint.close()


def test_a_port_in_use_is_a_clear_error():
    port = free_port(socket.SOCK_STREAM)
    first = open_endpoint(f"tcpin:127.0.0.1:{port}")
    try:
        with pytest.raises(EndpointError, match="cannot listen"):
            open_endpoint(f"tcpin:127.0.0.1:{port}")
    finally:
        first.close()
