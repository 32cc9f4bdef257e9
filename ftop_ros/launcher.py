"""A small process launcher for the ftop nodes, for machines without ``ros2 launch``.

``ros2 launch`` is not pip-installable, so the demo (and anyone on the pip route) starts the
nodes with this instead: every node is a separate process (its console script, with
``--ros-args``), its output is prefixed with its name and kept in a log file, and stopping is
orderly and complete: SIGINT to each process in reverse start order (nodes run their own clean
shutdown, e.g. the tracker's ``on_exit`` action), then SIGTERM, then SIGKILL of the whole process
group, so that nothing is left behind, whichever way the launcher itself ends.

It imports no rclpy: it only runs processes.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

__all__ = ["ProcessSpec", "ManagedProcess", "Launcher", "ros_args"]


def ros_args(
    parameters: Mapping[str, object] | None = None,
    *,
    namespace: str | None = None,
    remappings: Mapping[str, str] | None = None,
    name: str | None = None,
) -> list[str]:
    """``--ros-args`` for a node: ``-p name:=value`` per parameter, ``-r`` for remappings.

    Booleans are written ``true``/``false``; floats keep a decimal point (so that a double
    parameter is not read as an integer); lists become YAML flow lists with their strings
    quoted (``['udpout:127.0.0.1:14550']``: a colon inside an unquoted string breaks the
    parameter parser); strings are passed as they are.
    """
    args = ["--ros-args"]
    if name:
        args += ["-r", f"__node:={name}"]
    if namespace:
        args += ["-r", f"__ns:={namespace}"]
    for source, target in (remappings or {}).items():
        args += ["-r", f"{source}:={target}"]
    for key, value in (parameters or {}).items():
        if isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, (list, tuple)):
            text = "[" + ", ".join(json.dumps(item) if isinstance(item, str) else
                                   ("true" if item is True else "false" if item is False
                                    else repr(item)) for item in value) + "]"
        elif isinstance(value, float):
            text = repr(value)
        else:
            text = str(value)
        args += ["-p", f"{key}:={text}"]
    return args


@dataclass(frozen=True)
class ProcessSpec:
    """One process to start.

    Attributes:
        name: short name used as the output prefix.
        command: the argument vector (an executable and its arguments).
        env: extra environment variables (on top of the launcher's environment).
        cwd: working directory (default: the launcher's).
        stop_timeout: seconds to wait after SIGINT before SIGTERM (and again before SIGKILL).
    """

    name: str
    command: Sequence[str]
    env: Mapping[str, str] = field(default_factory=dict)
    cwd: str | None = None
    stop_timeout: float = 10.0


class ManagedProcess:
    """A started process: its output lines are prefixed, logged and kept (the last ones)."""

    def __init__(
        self,
        spec: ProcessSpec,
        environment: Mapping[str, str],
        log: IO[str] | None,
        echo: Callable[[str], None] | None,
        keep_lines: int = 400,
    ) -> None:
        self.spec = spec
        self.lines: deque[str] = deque(maxlen=keep_lines)
        self._log = log
        self._echo = echo
        self._lock = threading.Lock()
        self._watchers: list[tuple[Callable[[str], bool], threading.Event]] = []
        self.process = subprocess.Popen(
            list(spec.command),
            env={**environment, **spec.env},
            cwd=spec.cwd,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
            start_new_session=True,  # its own process group: a terminal's Ctrl-C goes to us
        )
        self._reader = threading.Thread(target=self._read, name=f"out-{spec.name}", daemon=True)
        self._reader.start()

    @property
    def name(self) -> str:
        """The spec's name."""
        return self.spec.name

    def _read(self) -> None:
        assert self.process.stdout is not None
        for raw in self.process.stdout:
            line = raw.rstrip("\n")
            text = f"[{self.name}] {line}"
            with self._lock:
                self.lines.append(line)
                if self._log is not None:
                    self._log.write(text + "\n")
                    self._log.flush()
                for predicate, event in self._watchers:
                    if not event.is_set() and predicate(line):
                        event.set()
            if self._echo is not None:
                self._echo(text)

    def wait_for_output(self, predicate: Callable[[str], bool], timeout: float) -> bool:
        """True once a line (already seen or new) satisfies ``predicate``, within ``timeout`` s."""
        event = threading.Event()
        with self._lock:
            if any(predicate(line) for line in self.lines):
                return True
            self._watchers.append((predicate, event))
        return event.wait(timeout)

    def alive(self) -> bool:
        """True while the process runs."""
        return self.process.poll() is None

    def signal(self, signum: int) -> None:
        """Send ``signum`` to the process (not to its group) if it still runs."""
        if self.alive():
            with contextlib.suppress(ProcessLookupError):
                self.process.send_signal(signum)

    def kill_group(self) -> None:
        """SIGKILL the whole process group (the process and anything it started)."""
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.process.pid, signal.SIGKILL)

    def stop(self) -> int:
        """SIGINT, then SIGTERM, then SIGKILL of the group; returns the exit code."""
        timeout = self.spec.stop_timeout
        for signum in (signal.SIGINT, signal.SIGTERM):
            self.signal(signum)
            try:
                self.process.wait(timeout=timeout)
                break
            except subprocess.TimeoutExpired:
                continue
        if self.alive():
            self.kill_group()
            self.process.wait(timeout=timeout)
        # leftovers of the group (children of the node) must not outlive it either
        self.kill_group()
        self._reader.join(timeout=1.0)
        return int(self.process.returncode)


class Launcher:
    """Starts processes and stops all of them on exit (a context manager).

    Args:
        log_path: file that receives every process's prefixed output (None: no file).
        echo: called with every prefixed output line (e.g. ``print``), or None for quiet.
        environment: base environment of the processes (default: this process's).
    """

    def __init__(
        self,
        log_path: str | Path | None = None,
        echo: Callable[[str], None] | None = None,
        environment: Mapping[str, str] | None = None,
    ) -> None:
        self._environment = dict(os.environ if environment is None else environment)
        self._log = open(log_path, "a", encoding="utf-8") if log_path else None  # noqa: SIM115
        self._echo = echo
        self.processes: list[ManagedProcess] = []

    def start(self, spec: ProcessSpec) -> ManagedProcess:
        """Start one process."""
        process = ManagedProcess(spec, self._environment, self._log, self._echo)
        self.processes.append(process)
        return process

    def failed(self) -> list[ManagedProcess]:
        """The processes that already ended."""
        return [p for p in self.processes if not p.alive()]

    def stop_all(self) -> dict[str, int]:
        """Stop every process, newest first; returns name -> exit code."""
        codes: dict[str, int] = {}
        for process in reversed(self.processes):
            codes[process.name] = process.stop()
        if self._log is not None:
            self._log.flush()
        return codes

    def __enter__(self) -> Launcher:
        return self

    def __exit__(self, *exc_info: object) -> None:
        try:
            self.stop_all()
        finally:
            if self._log is not None:
                self._log.close()
                self._log = None


def wait_until(condition: Callable[[], bool], timeout: float, poll: float = 0.1) -> bool:
    """Poll ``condition`` until it is true (True) or ``timeout`` s passed (False)."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() >= deadline:
            return False
        time.sleep(poll)
    return True


if __name__ == "__main__":  # pragma: no cover - manual use: python -m ftop_ros.launcher CMD...
    with Launcher(echo=print) as launcher:
        launcher.start(ProcessSpec("child", sys.argv[1:]))
        with contextlib.suppress(KeyboardInterrupt):
            while launcher.processes[0].alive():
                time.sleep(0.2)
