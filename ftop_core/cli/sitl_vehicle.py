"""``ftop sitl-vehicle``: run ftop's simulated MAVLink vehicle in real time, without ROS.

    ftop sitl-vehicle [--flavour ardupilot|px4] [--mavlink URL ...] [--instance N]
                      [--home LAT,LON,ALT] [--initial-position EAST,NORTH] [--initial-yaw DEG]
                      [--system-id N] [--ready-after S] [--param NAME=VALUE ...]

Default links as the real SITLs: ArduCopter sends to ``udpout:127.0.0.1:14550`` and listens on
``tcpin:127.0.0.1:5760`` (ports + 10 N with ``--instance N``); PX4 sends to 127.0.0.1:14540
from port 14580 (``udpout:127.0.0.1:14540:14580``, ports + N). Runs until SIGINT or SIGTERM,
then exits 0; bad arguments give one line ``ftop sitl-vehicle: error: ...`` and status 2.
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

from ftop_core.stop_signals import stop_on_signals

__all__ = ["register", "default_endpoints", "build_vehicle", "parse_assignments"]


def _command_error(message: str) -> Exception:
    from .commands import CommandError  # lazy: cli imports this module

    return CommandError(message)


def _numbers(count: int, what: str) -> Any:
    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(x) for x in text.split(","))
        except ValueError as error:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from error
        if len(values) != count or not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(f"expected {what} (finite), got {text!r}")
        return values

    return parse


def parse_assignments(items: list[str]) -> dict[str, float]:
    """``["WP_SPD=8", ...]`` -> ``{"WP_SPD": 8.0}`` (ValueError naming the bad item)."""
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"--param {item!r}: expected NAME=VALUE")
        try:
            out[name.strip()] = float(value)
        except ValueError as error:
            raise ValueError(f"--param {item!r}: {value!r} is not a number") from error
    return out


def default_endpoints(flavour: str, instance: int = 0) -> list[str]:
    """The connection strings a real SITL of ``flavour`` uses (instance N shifts the ports)."""
    if flavour == "px4":
        return [f"udpout:127.0.0.1:{14540 + instance}:{14580 + instance}"]
    return [f"udpout:127.0.0.1:{14550 + 10 * instance}", f"tcpin:127.0.0.1:{5760 + 10 * instance}"]


def build_vehicle(flavour: str, *, home: tuple[float, float, float] | None = None,
                  initial_position: tuple[float, float] = (0.0, 0.0),
                  initial_yaw: float = math.pi / 2,
                  system_id: int = 1, ready_after: float | None = None,
                  parameters: dict[str, float] | None = None, start_time: float = 0.0,
                  battery: Any = None) -> Any:
    """A :class:`SitlVehicle` from plain settings (ValueError with a one-line reason)."""
    from ..simulation.autopilot import StartupTiming
    from ..simulation.sitl_vehicle import DEFAULT_HOME, SitlVehicle, VehicleConfig

    timing = None
    if ready_after is not None:
        timing = StartupTiming(boot_time=1.5 if flavour == "ardupilot" else 0.0,
                               ready_after=ready_after)
    config = VehicleConfig(flavour=flavour, system_id=system_id,
                           home=tuple(home) if home is not None else DEFAULT_HOME,
                           initial_position=tuple(initial_position), initial_yaw=initial_yaw,
                           timing=timing, parameters=dict(parameters or {}), battery=battery)
    return SitlVehicle(config, start_time=start_time)


def _cmd_sitl_vehicle(args: argparse.Namespace) -> int:
    from ..mavlink.endpoints import EndpointError, open_endpoint, parse_endpoint
    from ..simulation.sitl_runner import VehicleRunner

    if args.instance < 0:
        raise _command_error(f"--instance: must be >= 0, got {args.instance}")
    urls = args.mavlink or default_endpoints(args.flavour, args.instance)
    try:
        specs = [parse_endpoint(url) for url in urls]
        parameters = parse_assignments(args.param)
        vehicle = build_vehicle(
            args.flavour, home=args.home, initial_position=args.initial_position,
            initial_yaw=math.radians(args.initial_yaw), system_id=args.system_id,
            ready_after=args.ready_after, parameters=parameters, start_time=time.monotonic(),
        )
    except (EndpointError, ValueError) as error:
        raise _command_error(str(error)) from error
    endpoints = []
    try:
        for spec in specs:
            endpoints.append(open_endpoint(spec))
    except EndpointError as error:
        for endpoint in endpoints:
            endpoint.close()
        raise _command_error(str(error)) from error
    stop = stop_on_signals()
    runner = VehicleRunner(vehicle, endpoints)
    print(f"ftop sitl-vehicle: {args.flavour} stand-in, system {args.system_id}, "
          f"links {', '.join(str(s) for s in specs)}", flush=True)
    runner.run(stop)
    print("ftop sitl-vehicle: stopped", flush=True)
    return 0


def register(subparsers: Any) -> None:
    """Add the ``sitl-vehicle`` subcommand to the ftop parser."""
    from ..simulation.sitl_defaults import DEFAULT_HOME, FLAVOURS

    parser = subparsers.add_parser(
        "sitl-vehicle",
        help="a simulated quadrotor that speaks MAVLink like ArduCopter (or PX4) SITL",
        description="A stand-in for an autopilot SITL: ftop's quadrotor model, answering "
                    "MAVLink the way ArduCopter 4.8-dev GUIDED (or PX4 v1.16 OFFBOARD) does. "
                    "Not an autopilot.",
    )
    parser.add_argument("--flavour", choices=FLAVOURS, default="ardupilot",
                        help="autopilot behaviour to imitate (default ardupilot)")
    parser.add_argument("--mavlink", action="append", metavar="URL",
                        help="udpout:HOST:PORT[:SRCPORT], udpin:HOST:PORT or tcpin:HOST:PORT; "
                             "repeat for several (default: those of the real SITL)")
    parser.add_argument("--instance", type=int, default=0,
                        help="shift the default ports like SITL's -I N (ArduCopter +10 N, "
                             "PX4 +N)")
    parser.add_argument("--home", type=_numbers(3, "LAT,LON,ALT"), default=DEFAULT_HOME,
                        help="origin: latitude, longitude (deg), altitude (m AMSL)")
    parser.add_argument("--initial-position", type=_numbers(2, "EAST,NORTH"),
                        default=(0.0, 0.0), help="start on the ground here, m from home (ENU)")
    parser.add_argument("--initial-yaw", type=float, default=90.0,
                        help="start heading, deg counter-clockwise from east (ENU; default 90: "
                             "north, as the SITLs)")
    parser.add_argument("--system-id", type=int, default=1, help="MAVLink system id (1-255)")
    parser.add_argument("--ready-after", type=float, default=None,
                        help="s until the position estimate exists (default: ArduCopter 5, "
                             "PX4 3)")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="set an autopilot parameter at start (e.g. WP_SPD=8); repeatable")
    parser.set_defaults(func=_cmd_sitl_vehicle)


