"""Real-time runner of a simulated vehicle.

It steps :class:`SitlVehicle` against a monotonic clock and moves its MAVLink bytes over
UDP/TCP endpoints (:mod:`ftop_core.mavlink.endpoints`).

One thread does everything (pymavlink objects are not thread-safe): wait for bytes or the next
tick (``tick`` seconds), answer what arrived, run the physics up to now, send what is due. The
vehicle keeps its own time; the runner only hands it the clock's readings, so a stalled loop
catches up with more physics steps instead of slowing the simulated world down.

``lock`` (held while the vehicle is touched) lets another thread read :meth:`SitlVehicle.truth`
safely, as the ROS node does.
"""

from __future__ import annotations

import selectors
import threading
import time
from collections.abc import Callable, Sequence

from ..mavlink.endpoints import Endpoint
from .sitl_vehicle import SitlVehicle

__all__ = ["VehicleRunner"]


class VehicleRunner:
    """Runs one vehicle over its endpoints until stopped."""

    def __init__(self, vehicle: SitlVehicle, endpoints: Sequence[Endpoint], *,
                 clock: Callable[[], float] = time.monotonic, tick: float = 0.005):
        if not endpoints:
            raise ValueError("a vehicle needs at least one endpoint")
        self.vehicle = vehicle
        self.endpoints = list(endpoints)
        self.clock = clock
        self.tick = float(tick)
        self.lock = threading.Lock()
        self._selector = selectors.DefaultSelector()
        self._registered: set = set()
        for endpoint in self.endpoints:
            vehicle.add_link(endpoint)

    def _sync_selector(self) -> None:
        wanted = {sock: endpoint for endpoint in self.endpoints for sock in endpoint.sockets()}
        for sock in list(self._registered):
            if sock not in wanted or sock.fileno() < 0:
                try:
                    self._selector.unregister(sock)
                except (KeyError, ValueError):
                    pass
                self._registered.discard(sock)
        for sock, endpoint in wanted.items():
            if sock not in self._registered and sock.fileno() >= 0:
                self._selector.register(sock, selectors.EVENT_READ, endpoint)
                self._registered.add(sock)

    def _send(self, link: object, message: object) -> None:
        data = self.vehicle.pack(message)
        targets = self.endpoints if link is None else [link]
        for endpoint in targets:
            endpoint.send(data)  # type: ignore[union-attr]

    def poll(self, timeout: float | None = None) -> None:
        """One iteration: receive (waiting at most ``timeout`` s), step, send what is due."""
        self._sync_selector()
        wait = self.tick if timeout is None else max(0.0, timeout)
        ready = {key.fileobj for key, _ in self._selector.select(wait)}
        with self.lock:
            now = self.clock()
            vehicle = self.vehicle
            for endpoint in self.endpoints:
                for message in endpoint.receive(ready):  # type: ignore[arg-type]
                    vehicle.advance(now)
                    for link, reply in vehicle.handle(message, now, endpoint):
                        self._send(link, reply)
            vehicle.advance(now)
            for link, message in vehicle.due(now):
                self._send(link, message)

    def run(self, stop: threading.Event) -> None:
        """Loop until ``stop`` is set, then close the endpoints."""
        try:
            while not stop.is_set():
                self.poll()
        finally:
            self.close()

    def close(self) -> None:
        """Close the selector and the endpoints."""
        self._selector.close()
        for endpoint in self.endpoints:
            endpoint.close()
