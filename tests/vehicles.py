"""Vehicle backends for the tracker tests, one context manager per vehicle.

Each starts its vehicle in a scratch directory and yields a :class:`Vehicle` (the tracker's
``mavlink_url``, an alternative TCP URL, a link for the test's own observer, what the vehicle
does when the tracker is killed).

The real-SITL launchers (ArduCopter, PX4) are maintained with the tracker (branch ``tracker``);
this file holds, in the same shape, the ArduCopter launcher the sitl_vehicle differential tests
need (copied from there) and the sitl_vehicle backends: ftop's simulated vehicle started with
the installed ``ftop sitl-vehicle`` command, on the same ports as the real SITL it stands in
for (ArduCopter: tracker UDP 14550, TCP 5760, observer UDP 14560).

Run them inside ``tests/in_private_netns.sh`` (``make test`` does).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[1]


def _shared_dirs() -> list[Path]:
    """``../shared`` of the repository root, and of the main checkout of a git worktree."""
    roots = [REPOSITORY]
    marker = REPOSITORY / ".git"
    if marker.is_file():  # a worktree: "gitdir: <main>/.git/worktrees/<name>"
        text = marker.read_text().strip()
        if text.startswith("gitdir:"):
            gitdir = Path(text.split(":", 1)[1].strip())
            if gitdir.parent.name == "worktrees":
                roots.append(gitdir.parent.parent.parent)
    return [root.parent / "shared" for root in roots]


SHARED_DIRS = _shared_dirs()
HOME = "-35.363261,149.165230,584,0"


@dataclass
class Vehicle:
    """A running vehicle and how to reach it.

    Attributes:
        name: backend name (``arducopter``, ``px4``).
        autopilot: what tracker_node's ``autopilot`` is for it (``ardupilot`` / ``px4``).
        mavlink_url: the tracker's link. alternate_url: another link to the same vehicle (a
            TCP one for ArduCopter), or None. observer_url: the test's own link.
        guided_mode: name of the mode that takes setpoints (GUIDED, OFFBOARD).
        kill_effect: ``stops`` (ArduCopter GUID_TIMEOUT: stays in GUIDED and stops) or
            ``fails_safe`` (PX4 COM_OF_LOSS_T: leaves OFFBOARD).
        tracker_parameters: extra tracker_node parameters for this vehicle.
        limits: the autopilot's default limits (speed, acceleration; for test planning).
        rejoins_without_auto_start: after a kill, a tracker without auto_start finds the vehicle
            still in the guided mode and rejoins.
    """

    name: str
    autopilot: str
    mavlink_url: str
    alternate_url: str | None
    observer_url: str
    guided_mode: str
    kill_effect: str
    process: subprocess.Popen
    scratch: Path
    tracker_parameters: dict[str, object] = field(default_factory=dict)
    limits: tuple[float, float] = (0.0, 0.0)
    rejoins_without_auto_start: bool = True
    log: Path | None = None

    def alive(self) -> bool:
        """True while the vehicle's process runs."""
        return self.process.poll() is None

    def log_tail(self, lines: int = 30) -> str:
        """The end of the vehicle's output, for failure messages."""
        if self.log is None or not self.log.exists():
            return ""
        return "\n".join(self.log.read_text(errors="replace").splitlines()[-lines:])


def _stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        try:
            os.killpg(process.pid, signal.SIGTERM)
        except ProcessLookupError:
            return
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=10)


# ----------------------------------------------------------------------------------- ArduCopter


def find_arducopter() -> Path | None:
    """The ArduCopter SITL program, or None."""
    candidates = [os.environ.get("FTOP_ARDUCOPTER"), shutil.which("arducopter"),
                  *(str(shared / "sitl" / "arducopter") for shared in SHARED_DIRS)]
    for candidate in candidates:
        if candidate and Path(candidate).is_file() and os.access(candidate, os.X_OK):
            return Path(candidate)
    return None


ARDUCOPTER_HOWTO = (
    "ArduCopter SITL not found: set FTOP_ARDUCOPTER to an ArduPilot SITL build of ArduCopter "
    "(./waf configure --board sitl && ./waf copter; build/sitl/bin/arducopter), put "
    "`arducopter` on PATH, or place it at ../shared/sitl/arducopter"
)


@contextlib.contextmanager
def arducopter_sitl(scratch: Path) -> Iterator[Vehicle]:
    """ArduCopter SITL: serial0 TCP 5760, serial1 -> the tracker (UDP 14550), serial2 -> observer.

    ``-w`` wipes stored parameters: a clean vehicle with the default parameter file each run.
    """
    program = find_arducopter()
    if program is None:
        raise FileNotFoundError(ARDUCOPTER_HOWTO)
    defaults = program.parent / "copter.parm"
    scratch.mkdir(parents=True, exist_ok=True)
    log = scratch / "arducopter.log"
    command = [str(program), "--model", "+", "--speedup", "1", "-I", "0", "-w",
               "--home", HOME, "--serial0", "tcp:0",
               "--serial1", "udpclient:127.0.0.1:14550",
               "--serial2", "udpclient:127.0.0.1:14560"]
    if defaults.is_file():
        command[7:7] = ["--defaults", str(defaults)]
    with open(log, "w") as output:
        process = subprocess.Popen(command, cwd=scratch, stdout=output,
                                   stderr=subprocess.STDOUT, start_new_session=True)
    try:
        yield Vehicle(
            name="arducopter", autopilot="ardupilot", mavlink_url="udpin:127.0.0.1:14550",
            alternate_url="tcp:127.0.0.1:5760", observer_url="udpin:127.0.0.1:14560",
            guided_mode="GUIDED", kill_effect="stops", process=process, scratch=scratch,
            limits=(10.0, 2.5), log=log,
        )
    finally:
        _stop(process)


# ------------------------------------------------------------------------ sitl_vehicle (ftop)


def find_sitl_vehicle() -> Path | None:
    """The installed ``ftop`` command (``ftop sitl-vehicle``) next to this interpreter."""
    found = shutil.which("ftop", path=str(Path(sys.executable).parent))
    return Path(found) if found else None


SITL_VEHICLE_HOWTO = (
    "ftop's sitl-vehicle command not found next to this Python: run `make install` (or pip "
    "install the package into this environment)"
)


@contextlib.contextmanager
def sitl_vehicle(scratch: Path, *, flavour: str = "ardupilot", ready_after: float | None = None,
                 links: tuple[str, ...] | None = None,
                 extra: tuple[str, ...] = ()) -> Iterator[Vehicle]:
    """Ftop's simulated vehicle, reachable as the real SITL of ``flavour`` is.

    ArduCopter flavour: sends to the tracker on UDP 14550 and to the observer on UDP 14560,
    listens on TCP 5760. PX4 flavour: the offboard link to UDP 14540 from 14580, the observer
    on UDP 14550. ``links`` replaces these connection strings (the yielded URLs then do not
    apply); ``extra`` adds command-line arguments.
    """
    program = find_sitl_vehicle()
    if program is None:
        raise FileNotFoundError(SITL_VEHICLE_HOWTO)
    scratch.mkdir(parents=True, exist_ok=True)
    log = scratch / f"sitl_vehicle_{flavour}.log"
    if links is None:
        links = (("udpout:127.0.0.1:14540:14580", "udpout:127.0.0.1:14550") if flavour == "px4"
                 else ("udpout:127.0.0.1:14550", "tcpin:127.0.0.1:5760",
                       "udpout:127.0.0.1:14560"))
    command = [str(program), "sitl-vehicle", "--flavour", flavour, *extra]
    for link in links:
        command += ["--mavlink", link]
    if ready_after is not None:
        command += ["--ready-after", str(ready_after)]
    with open(log, "w") as output:
        process = subprocess.Popen(command, cwd=scratch, stdout=output,
                                   stderr=subprocess.STDOUT, start_new_session=True)
    try:
        if flavour == "px4":
            yield Vehicle(
                name="sitl_vehicle_px4", autopilot="px4", mavlink_url="udpin:127.0.0.1:14540",
                alternate_url=None, observer_url="udpin:127.0.0.1:14550",
                guided_mode="OFFBOARD", kill_effect="fails_safe", process=process,
                scratch=scratch, limits=(12.0, 5.0), rejoins_without_auto_start=False, log=log,
            )
        else:
            yield Vehicle(
                name="sitl_vehicle", autopilot="ardupilot", mavlink_url="udpin:127.0.0.1:14550",
                alternate_url="tcp:127.0.0.1:5760", observer_url="udpin:127.0.0.1:14560",
                guided_mode="GUIDED", kill_effect="stops", process=process, scratch=scratch,
                limits=(10.0, 2.5), log=log,
            )
    finally:
        _stop(process)


#: name -> (launcher, finder, how to provide it). (The real PX4 launcher lives on ``tracker``.)
BACKENDS: dict[str, tuple[Callable[[Path], contextlib.AbstractContextManager[Vehicle]],
                          Callable[[], Path | None], str]] = {
    "arducopter": (arducopter_sitl, find_arducopter, ARDUCOPTER_HOWTO),
    "sitl_vehicle": (sitl_vehicle, find_sitl_vehicle, SITL_VEHICLE_HOWTO),
}
