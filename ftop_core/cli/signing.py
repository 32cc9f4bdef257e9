"""``ftop signing-key`` and ``ftop setup-signing``: a MAVLink 2 signing key, and the autopilot's.

    ftop signing-key KEYFILE
    ftop setup-signing --mavlink URL --key-file KEYFILE [--old-key-file OLD]
                       [--vehicle-system-id N] [--timeout 30]

``signing-key`` writes a new random 32-byte key to a new file (mode 0600); it never replaces a
file. ``setup-signing`` puts that key on the autopilot over the link once
(:func:`ftop_core.mavlink.signing_setup.setup_signing`: SETUP_SIGNING, confirmed by a
HEARTBEAT signed with the new key) and prints which vehicle took it; then run tracker_node with
``signing_key_file:=KEYFILE``. Neither command ever prints the key. Exit 0 on success; 2 with
one line ``ftop <command>: error: ...`` for a bad key file, an existing file, no vehicle, an
armed vehicle or a setup that was not confirmed.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

__all__ = ["register"]


def _command_error(message: str) -> Exception:
    from .commands import CommandError  # lazy: cli imports this module

    return CommandError(message)


def _cmd_signing_key(args: argparse.Namespace) -> int:
    from ..mavlink.signing_setup import write_new_key

    try:
        path = write_new_key(args.keyfile)
    except FileExistsError:
        raise _command_error(f"{args.keyfile}: exists already (a key is never replaced; "
                             "remove it first if you mean to)") from None
    except OSError as error:
        raise _command_error(f"{args.keyfile}: cannot write: {error.strerror}") from None
    print(f"wrote a new 32-byte signing key to {path} (mode 0600)")
    return 0


def _cmd_setup_signing(args: argparse.Namespace) -> int:
    from ..mavlink.link_guard import SigningKeyError, load_signing_key
    from ..mavlink.signing_setup import SigningSetupError, setup_signing

    try:
        key = load_signing_key(args.key_file)
        old = load_signing_key(args.old_key_file) if args.old_key_file else None
    except SigningKeyError as error:
        raise _command_error(str(error)) from None
    try:
        result = setup_signing(
            args.mavlink, key, old_key=old, vehicle_system_id=args.vehicle_system_id,
            timeout=args.timeout, progress=lambda text: print(text, file=sys.stderr,
                                                              flush=True))
    except (SigningSetupError, ValueError, OSError) as error:
        raise _command_error(str(error)) from None
    print(f"system {result.system_id} component {result.component_id} signs with the key of "
          f"{args.key_file} (confirmed after {result.attempts} SETUP_SIGNING, "
          f"{result.seconds:.1f} s)")
    return 0


def _system_id(text: str) -> int:
    try:
        value = int(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"expected 0..255, got {text!r}") from error
    if not 0 <= value <= 255:
        raise argparse.ArgumentTypeError(f"expected 0..255, got {text!r}")
    return value


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from error
    if not 0 < value <= 3600:
        raise argparse.ArgumentTypeError(f"expected 0 < seconds <= 3600, got {text!r}")
    return value


def register(subparsers: Any) -> None:
    """Add ``signing-key`` and ``setup-signing`` to the ``ftop`` subcommands."""
    key = subparsers.add_parser("signing-key", help="write a new MAVLink 2 signing key file")
    key.add_argument("keyfile", help="the new file (mode 0600; must not exist)")
    key.set_defaults(func=_cmd_signing_key)

    setup = subparsers.add_parser(
        "setup-signing", help="put a signing key on the autopilot (SETUP_SIGNING, confirmed)")
    setup.add_argument("--mavlink", required=True,
                       help="the autopilot's link, e.g. udpin:127.0.0.1:14550 or tcp:HOST:PORT")
    setup.add_argument("--key-file", required=True, help="the key to put on the autopilot")
    setup.add_argument("--old-key-file",
                       help="the key the autopilot has now, if it has one (signs the request)")
    setup.add_argument("--vehicle-system-id", type=_system_id, default=0,
                       help="the vehicle's system id (default 0: the first autopilot heard)")
    setup.add_argument("--timeout", type=_seconds, default=30.0,
                       help="seconds to wait for the vehicle and its confirmation (default 30)")
    setup.set_defaults(func=_cmd_setup_signing)
