"""Vehicle backends for the tracker tests: the real ArduCopter and PX4 SITL, ftop's sitl_vehicle.

Each backend is a context manager that starts a vehicle in a scratch directory and yields a
:class:`Vehicle`: the ``mavlink_url`` tracker_node should use, an alternative URL (TCP, where
the vehicle offers one), a second link for the test's own :class:`Observer` (independent of the
tracker: positions, modes, the POSITION_TARGET_LOCAL_NED echo), and what the vehicle does when
the tracker is killed. The tracker tests are written once against this interface and
parametrised over :data:`BACKENDS`; a backend whose program is missing is skipped with a message
that says how to provide it.

Where the programs are found:

- sitl_vehicle: the installed ``ftop`` command (``ftop sitl-vehicle``) next to this Python, on
  the ports of the real SITL it stands in for (ArduCopter: tracker UDP 14550, TCP 5760,
  observer UDP 14560).
- ArduCopter SITL: ``$FTOP_ARDUCOPTER``, else ``arducopter`` on PATH, else
  ``../shared/sitl/arducopter`` from the repository root (defaults ``copter.parm`` next to it).
- PX4 SITL (SIH): ``$FTOP_PX4_SITL`` (a directory with ``bin/px4`` and ``etc/``), else
  ``../shared/px4``.

In a git worktree, ``../shared`` of the main checkout counts too.

Run them inside ``tests/in_private_netns.sh`` (``make test`` does): the SITLs bind UDP ports on
all interfaces, and a private loopback namespace keeps runs apart. PX4's lock and socket files
(``/tmp/px4_lock-N``, ``/tmp/px4-sock-N``) are shared between namespaces, so each run picks a
free instance number ``N`` and removes its socket file afterwards.

PX4's ``bin/px4-*`` command links may be plain files that contain the word ``px4`` (a copy that
lost its symlinks); the launcher builds a scratch ``bin/`` of real symlinks to ``bin/px4``
(other files are linked as they are) and puts it first on PATH.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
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
def arducopter_sitl(scratch: Path, *,
                    parameters: dict[str, float] | None = None) -> Iterator[Vehicle]:
    """ArduCopter SITL: serial0 TCP 5760, serial1 -> the tracker (UDP 14550), serial2 -> observer.

    ``-w`` wipes stored parameters: a clean vehicle with the default parameter file each run;
    ``parameters`` are set on top of it (a second ``--defaults`` file in ``scratch``).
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
    files = [str(defaults)] if defaults.is_file() else []
    if parameters:
        extra = scratch / "extra.parm"
        extra.write_text("".join(f"{name} {value}\n" for name, value in parameters.items()))
        files.append(str(extra))
    if files:
        command[7:7] = ["--defaults", ",".join(files)]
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


# ---------------------------------------------------------------------------------------- PX4


def find_px4() -> Path | None:
    """The PX4 SITL directory (with bin/px4 and etc/), or None."""
    candidates = [os.environ.get("FTOP_PX4_SITL"), *(str(shared / "px4") for shared in SHARED_DIRS)]
    for candidate in candidates:
        if candidate and (Path(candidate) / "bin" / "px4").is_file() and (
            Path(candidate) / "etc"
        ).is_dir():
            return Path(candidate)
    return None


PX4_HOWTO = (
    "PX4 SITL not found: set FTOP_PX4_SITL to a directory with bin/px4 (make px4_sitl_default, "
    "PX4 v1.16) and its etc/ start-up tree, or place it at ../shared/px4"
)


def _px4_bin(source: Path, target: Path) -> None:
    """A bin/ with px4 and every px4-<command> as real symlinks to px4."""
    target.mkdir(parents=True, exist_ok=True)
    px4 = source / "px4"
    for entry in sorted(source.iterdir()):
        stub = entry.name.startswith("px4-") and (entry.is_symlink() or (
            entry.is_file() and entry.stat().st_size < 8 and entry.read_bytes().strip() == b"px4"
        ))
        (target / entry.name).symlink_to(px4 if entry.name == "px4" or stub else entry)


def _free_px4_instance() -> int:
    """An instance number whose lock file no PX4 holds (shared between network namespaces)."""
    start = 10 + os.getpid() % 80
    for offset in range(80):
        instance = 10 + (start - 10 + offset) % 80
        if not Path(f"/tmp/px4_lock-{instance}").exists():
            return instance
    raise RuntimeError("no free PX4 SITL instance number (/tmp/px4_lock-10..89 all exist)")


@contextlib.contextmanager
def px4_sitl(scratch: Path) -> Iterator[Vehicle]:
    """PX4 SITL with SIH physics (airframe 10040): the tracker on the offboard link.

    The offboard link sends to UDP 14540 + N (14549 for N > 9); the GCS link, used by the
    observer, sends to 14550 with the position and target streams at 50 Hz.
    """
    root = find_px4()
    if root is None:
        raise FileNotFoundError(PX4_HOWTO)
    scratch.mkdir(parents=True, exist_ok=True)
    bin_dir = scratch / "bin"
    _px4_bin(root / "bin", bin_dir)
    work = scratch / "wd"
    work.mkdir(exist_ok=True)
    log = scratch / "px4.log"
    instance = _free_px4_instance()
    environment = dict(os.environ, PX4_SYS_AUTOSTART="10040", PX4_SIM_MODEL="sihsim_quadx",
                       PATH=f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}")
    command = [str(bin_dir / "px4"), "-d", "-i", str(instance), "-w", str(work),
               str(root / "etc")]
    with open(log, "w") as output:
        process = subprocess.Popen(command, cwd=work, env=environment, stdout=output,
                                   stderr=subprocess.STDOUT, start_new_session=True)
    port = 14540 + instance if instance <= 9 else 14549
    try:
        yield Vehicle(
            name="px4", autopilot="px4", mavlink_url=f"udpin:127.0.0.1:{port}",
            alternate_url=None, observer_url="udpin:127.0.0.1:14550", guided_mode="OFFBOARD",
            kill_effect="fails_safe", process=process, scratch=scratch,
            # no lead: the tracker's defaults (acceleration_feedforward auto) make up for
            # PX4's velocity-loop D term and SIH's drag, the causes of its ~0.45 s lag
            limits=(12.0, 5.0), rejoins_without_auto_start=False, log=log,
        )
    finally:
        _stop(process)
        with contextlib.suppress(OSError):
            Path(f"/tmp/px4-sock-{instance}").unlink()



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


#: name -> (launcher, finder, how to provide it).
BACKENDS: dict[str, tuple[Callable[[Path], contextlib.AbstractContextManager[Vehicle]],
                          Callable[[], Path | None], str]] = {
    "arducopter": (arducopter_sitl, find_arducopter, ARDUCOPTER_HOWTO),
    "px4": (px4_sitl, find_px4, PX4_HOWTO),
    "sitl_vehicle": (sitl_vehicle, find_sitl_vehicle, SITL_VEHICLE_HOWTO),
}


# ----------------------------------------------------------------------------------- observer


@dataclass(frozen=True)
class Sample:
    """What the observer saw at one instant (time.time(), NED as the vehicle sends it)."""

    time: float
    kind: str  # "position", "heartbeat", "target"
    values: tuple


class Observer:
    """The test's own MAVLink view of the vehicle (pymavlink on a second link, own thread).

    It sends a GCS heartbeat (system 250) and asks for LOCAL_POSITION_NED and
    POSITION_TARGET_LOCAL_NED on its link; it records positions, heartbeats (custom_mode,
    base_mode), the target echo and STATUSTEXT (``text``: severity, text) with wall-clock
    times. :meth:`send` sends a message from its thread (pymavlink is not thread-safe).
    """

    def __init__(self, url: str, *, system_id: int = 250) -> None:
        os.environ.setdefault("MAVLINK20", "1")
        from pymavlink import mavutil

        self.connection = mavutil.mavlink_connection(
            url, source_system=system_id, source_component=190, dialect="ardupilotmega")
        self.samples: list[Sample] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._vehicle: tuple[int, int] | None = None
        self._outbox: list = []
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> Observer:
        self._thread.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self._stop.set()
        self._thread.join(timeout=3)
        self.connection.close()

    def send(self, function) -> None:
        """``function(mav, target_system, target_component)`` called from the thread."""
        with self._lock:
            self._outbox.append(function)

    def _run(self) -> None:
        last_heartbeat = 0.0
        requested = 0.0
        while not self._stop.is_set():
            now = time.time()
            with self._lock:
                outgoing, self._outbox = self._outbox, []
            for function in outgoing:
                if self._vehicle is not None:
                    function(self.connection.mav, *self._vehicle)
            if now - last_heartbeat >= 1.0:
                last_heartbeat = now
                self.connection.mav.heartbeat_send(6, 8, 0, 0, 4)  # GCS, no autopilot
            if self._vehicle is not None and now - requested >= 5.0:
                requested = now  # repeated: a request before the vehicle is ready may be lost
                for message_id, rate in ((32, 25.0), (85, 10.0)):
                    self.connection.mav.command_long_send(
                        *self._vehicle, 511, 0, message_id, 1e6 / rate, 0, 0, 0, 0, 0)
            message = self.connection.recv_match(blocking=True, timeout=0.05)
            if message is None:
                continue
            kind = message.get_type()
            now = time.time()
            source = (message.get_srcSystem(), message.get_srcComponent())
            if kind == "HEARTBEAT":
                if message.autopilot == 8 or message.type in (6, 18):
                    continue
                if self._vehicle is None:
                    self._vehicle = source
                if source == self._vehicle:
                    self._add(Sample(now, "heartbeat", (message.custom_mode, message.base_mode,
                                                        message.system_status)))
            elif self._vehicle is None or source != self._vehicle:
                continue
            elif kind == "LOCAL_POSITION_NED":
                self._add(Sample(now, "position", (message.x, message.y, message.z, message.vx,
                                                   message.vy, message.vz)))
            elif kind == "STATUSTEXT":
                text = message.text
                text = text.decode(errors="replace") if isinstance(text, bytes) else str(text)
                self._add(Sample(now, "text", (int(message.severity), text.rstrip("\0"))))
            elif kind == "POSITION_TARGET_LOCAL_NED":
                self._add(Sample(now, "target", (message.type_mask, message.x, message.y,
                                                 message.z, message.vx, message.vy,
                                                 message.vz)))

    def _add(self, sample: Sample) -> None:
        with self._lock:
            self.samples.append(sample)

    def of(self, kind: str, since: float = 0.0, until: float = math.inf) -> list[Sample]:
        """Samples of one kind in a time window (wall clock)."""
        with self._lock:
            return [s for s in self.samples if s.kind == kind and since <= s.time <= until]

    def last(self, kind: str) -> Sample | None:
        """The newest sample of a kind."""
        with self._lock:
            for sample in reversed(self.samples):
                if sample.kind == kind:
                    return sample
        return None
