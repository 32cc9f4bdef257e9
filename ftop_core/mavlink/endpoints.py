"""The vehicle side of MAVLink links: UDP and TCP endpoints that carry MAVLink bytes.

A simulated vehicle must be reachable the way a SITL autopilot is:

- ``udpout:HOST:PORT`` sends to a peer that listens there (ArduCopter SITL's
  ``--serial0 udpclient:127.0.0.1:14550``; the tracker listens with pymavlink
  ``udpin:127.0.0.1:14550``) and takes the peer's replies on its own (ephemeral) port;
  ``udpout:HOST:PORT:SRCPORT`` sends from a fixed local port (PX4 SITL sends to 14540 from
  14580);
- ``udpin:HOST:PORT`` listens and answers whoever sent last;
- ``tcpin:HOST:PORT`` listens for TCP clients (ArduCopter SITL's default 5760; the tracker
  connects with pymavlink ``tcp:127.0.0.1:5760``), several at a time.

HOST is an IPv4 address or ``localhost``; nothing binds a wildcard address. Each endpoint keeps
one MAVLink parser per peer stream and yields decoded messages; sending never blocks (a TCP
client that stops reading loses messages, then its connection, rather than stalling the
vehicle). pymavlink only, no ROS.
"""

from __future__ import annotations

import errno
import ipaddress
import socket
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

__all__ = [
    "EndpointSpec",
    "EndpointError",
    "parse_endpoint",
    "Endpoint",
    "UdpEndpoint",
    "TcpServerEndpoint",
    "open_endpoint",
]

_MAX_PENDING_BYTES = 1 << 20  # per TCP client: beyond this it is dropped


class EndpointError(ValueError):
    """A connection string that cannot be used (one-line reason)."""


@dataclass(frozen=True)
class EndpointSpec:
    """A parsed connection string: ``kind`` is udpout, udpin or tcpin."""

    kind: str
    host: str
    port: int
    source_port: int = 0

    def __str__(self) -> str:
        tail = f":{self.source_port}" if self.source_port else ""
        return f"{self.kind}:{self.host}:{self.port}{tail}"


def _port(text: str, what: str, spec: str) -> int:
    try:
        value = int(text)
    except ValueError as error:
        raise EndpointError(f"{spec!r}: {what} must be a whole number, got {text!r}") from error
    if not 1 <= value <= 65535:
        raise EndpointError(f"{spec!r}: {what} must be in 1..65535, got {value}")
    return value


def parse_endpoint(spec: str) -> EndpointSpec:
    """``udpout:HOST:PORT[:SRCPORT]``, ``udpin:HOST:PORT`` or ``tcpin:HOST:PORT``."""
    parts = str(spec).strip().split(":")
    kinds = ("udpout", "udpin", "tcpin")
    if len(parts) < 3 or parts[0] not in kinds:
        raise EndpointError(f"{spec!r}: expected udpout:HOST:PORT[:SRCPORT], udpin:HOST:PORT "
                            "or tcpin:HOST:PORT")
    kind, host = parts[0], parts[1]
    if len(parts) > (4 if kind == "udpout" else 3):
        raise EndpointError(f"{spec!r}: too many fields")
    if host != "localhost":
        try:
            address = ipaddress.IPv4Address(host)
        except ValueError as error:
            raise EndpointError(f"{spec!r}: host must be an IPv4 address or localhost, "
                                f"got {host!r}") from error
        if address.is_unspecified:
            raise EndpointError(f"{spec!r}: a wildcard address is not allowed; use a "
                                "loopback or interface address")
    port = _port(parts[2], "port", spec)
    source_port = _port(parts[3], "source port", spec) if len(parts) == 4 else 0
    return EndpointSpec(kind, "127.0.0.1" if host == "localhost" else host, port, source_port)


class _Stream:
    """One peer's byte stream: its parser and, for TCP, its socket and unsent bytes."""

    def __init__(self, sock: socket.socket | None = None, address: Any = None):
        self.parser = mavlink2.MAVLink(None)
        self.parser.robust_parsing = True
        self.sock = sock
        self.address = address
        self.pending = bytearray()

    def decode(self, data: bytes) -> list[Any]:
        try:
            messages = self.parser.parse_buffer(data) or []
        except mavlink2.MAVError:
            return []
        return [m for m in messages if m.get_type() != "BAD_DATA"]


class Endpoint:
    """A bound, non-blocking endpoint; ``sockets()`` for select(), ``receive()``, ``send()``."""

    spec: EndpointSpec

    def sockets(self) -> list[socket.socket]:
        """Sockets to wait on for reading."""
        raise NotImplementedError

    def receive(self, ready: set[socket.socket]) -> Iterator[Any]:
        """Decoded messages from the sockets in ``ready`` (others are not touched)."""
        raise NotImplementedError

    def send(self, data: bytes) -> None:
        """Send MAVLink bytes to the peer(s); never blocks."""
        raise NotImplementedError

    def close(self) -> None:
        """Close every socket."""
        raise NotImplementedError

    @property
    def peers(self) -> int:
        """Connected peers (TCP clients; 1 for UDP once a peer is known)."""
        raise NotImplementedError


class UdpEndpoint(Endpoint):
    """udpout (send to a fixed peer) or udpin (answer the last sender)."""

    def __init__(self, spec: EndpointSpec):
        self.spec = spec
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        try:
            if spec.kind == "udpin":
                self.sock.bind((spec.host, spec.port))
                self.peer: tuple[str, int] | None = None
            else:
                self.peer = (spec.host, spec.port)
                if spec.source_port:
                    local = "127.0.0.1" if ipaddress.IPv4Address(spec.host).is_loopback \
                        else spec.host
                    self.sock.bind((local, spec.source_port))
        except OSError as error:
            self.sock.close()
            raise EndpointError(f"{spec}: cannot bind: {error.strerror or error}") from error
        self._stream = _Stream()

    def sockets(self) -> list[socket.socket]:
        """The one UDP socket."""
        return [self.sock]

    def receive(self, ready: set[socket.socket]) -> Iterator[Any]:
        """Decoded messages of every datagram waiting (udpin: the sender becomes the peer)."""
        if self.sock not in ready:
            return
        while True:
            try:
                data, address = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. ICMP port unreachable reported on a later call
                return
            if self.spec.kind == "udpin":
                self.peer = address
            yield from self._stream.decode(data)

    def send(self, data: bytes) -> None:
        """Send to the peer (nothing before udpin has heard from one)."""
        if self.peer is None:
            return
        try:
            self.sock.sendto(data, self.peer)
        except OSError:
            pass  # nobody listening (yet): UDP drops it, as a radio link would

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()

    @property
    def peers(self) -> int:
        """1 once a peer address is known, else 0."""
        return 0 if self.peer is None else 1


class TcpServerEndpoint(Endpoint):
    """tcpin: a listening socket and its clients; every client gets every message."""

    def __init__(self, spec: EndpointSpec):
        self.spec = spec
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.listener.bind((spec.host, spec.port))
            self.listener.listen(4)
        except OSError as error:
            self.listener.close()
            raise EndpointError(f"{spec}: cannot listen: {error.strerror or error}") from error
        self.listener.setblocking(False)
        self.clients: dict[socket.socket, _Stream] = {}

    def sockets(self) -> list[socket.socket]:
        """The listening socket and every client."""
        return [self.listener, *self.clients]

    def receive(self, ready: set[socket.socket]) -> Iterator[Any]:
        """Accept new clients; decoded messages from clients with data (closed ones are dropped)."""
        if self.listener in ready:
            self._accept()
        for sock in [s for s in self.clients if s in ready]:
            stream = self.clients[sock]
            try:
                data = sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                continue
            except OSError:
                data = b""
            if not data:
                self._drop(sock)
                continue
            yield from stream.decode(data)

    def _accept(self) -> None:
        while True:
            try:
                sock, address = self.listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            sock.setblocking(False)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.clients[sock] = _Stream(sock, address)

    def _drop(self, sock: socket.socket) -> None:
        self.clients.pop(sock, None)
        try:
            sock.close()
        except OSError:
            pass

    def send(self, data: bytes) -> None:
        """Queue for every client and send what the socket takes."""
        for sock, stream in list(self.clients.items()):
            stream.pending += data
            if len(stream.pending) > _MAX_PENDING_BYTES:
                self._drop(sock)  # a client that does not read
                continue
            try:
                sent = sock.send(stream.pending)
            except (BlockingIOError, InterruptedError):
                continue
            except OSError as error:
                if error.errno not in (errno.EAGAIN, errno.EWOULDBLOCK):
                    self._drop(sock)
                continue
            del stream.pending[:sent]

    def close(self) -> None:
        """Close the clients and the listener."""
        for sock in list(self.clients):
            self._drop(sock)
        self.listener.close()

    @property
    def peers(self) -> int:
        """Connected clients."""
        return len(self.clients)


def open_endpoint(spec: EndpointSpec | str) -> Endpoint:
    """Bind the endpoint a spec (or connection string) describes."""
    if isinstance(spec, str):
        spec = parse_endpoint(spec)
    if spec.kind == "tcpin":
        return TcpServerEndpoint(spec)
    return UdpEndpoint(spec)
