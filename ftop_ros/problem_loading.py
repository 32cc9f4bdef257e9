"""Loading a problem file for a node: bounded in size, time and memory, never on the executor.

:func:`load_problem_file` is the one call the nodes use. It reads the file with ftop_core's
reader (:func:`ftop_core.planning.problem.load_problem`) in a child Python process, so that
nothing a file can do reaches the node: a YAML bomb of aliases, nesting deep enough for a
RecursionError, a huge file or a reader that never returns ends in the child, which is killed
after ``timeout_s`` or when it passes its address-space limit; the node gets a
:class:`ProblemError` naming the file. The child is this interpreter running
``ftop_core`` only (no rclpy), so it starts in a fraction of a second.

:func:`check_problem_path` is the cheap part (the file exists, is a regular file, is not
larger than the limit), safe to call in a parameter callback.
"""

from __future__ import annotations

import os
import pickle
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

from ftop_core.errors import PlanCancelled
from ftop_core.planning.problem import Problem, ProblemError

__all__ = [
    "MAX_PROBLEM_FILE_BYTES",
    "MAX_LOADER_MEMORY_BYTES",
    "check_problem_path",
    "check_single_vehicle",
    "load_problem_file",
]

#: Largest problem file accepted, bytes (a 10 000-POI problem is about 1 MB of YAML).
MAX_PROBLEM_FILE_BYTES = 16 * 1024 * 1024
#: Memory the loading process may use beyond its imports, bytes (YAML takes ~100x the file).
MAX_LOADER_MEMORY_BYTES = 2 * 1024 * 1024 * 1024

# Runs in the child: argv = [path, memory limit]. Writes one pickle (trusted: our own child)
# of ("ok", Problem) or ("error", message) to stdout. The limit is on what loading adds: the
# address space is capped at what the imports left plus the limit.
_CHILD = r"""
import os, pickle, resource, sys
path, limit = sys.argv[1], int(sys.argv[2])
def cut(text, size=500):
    text = str(text)
    return text if len(text) <= size else text[:size] + "... (%d characters)" % len(text)
try:
    from ftop_core.planning.problem import ProblemError, load_problem
    try:
        with open("/proc/self/statm") as statm:
            used = int(statm.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
        resource.setrlimit(resource.RLIMIT_AS, (used + limit, used + limit))
    except (ValueError, OSError):
        pass
    try:
        outcome = ("ok", load_problem(path))
    except ProblemError as error:
        outcome = ("error", cut(error, 2000))
except MemoryError:
    outcome = ("error", "%s: cannot load: needs more than %d MB of memory" % (path, limit >> 20))
except RecursionError:
    outcome = ("error", "%s: cannot load: nested too deeply" % path)
except Exception as error:
    outcome = ("error", "%s: cannot load: %s: %s" % (path, type(error).__name__, cut(error)))
sys.stdout.buffer.write(pickle.dumps(outcome, protocol=pickle.HIGHEST_PROTOCOL))
"""


def check_problem_path(path: str, max_bytes: int = MAX_PROBLEM_FILE_BYTES) -> None:
    """Raise ProblemError unless ``path`` is a readable regular file of at most max_bytes."""
    try:
        info = os.stat(path)
    except OSError as error:
        raise ProblemError(f"{path}: cannot read: {error.strerror or error}") from error
    except ValueError as error:  # e.g. an embedded NUL byte
        raise ProblemError(f"{path!r}: cannot read: {error}") from error
    if not stat.S_ISREG(info.st_mode):
        raise ProblemError(f"{path}: cannot read: not a regular file")
    if info.st_size > max_bytes:
        raise ProblemError(
            f"{path}: {info.st_size} bytes is larger than the {max_bytes} bytes accepted"
        )
    if not os.access(path, os.R_OK):
        raise ProblemError(f"{path}: cannot read: permission denied")


def _child_environment() -> dict[str, str]:
    env = dict(os.environ)
    # One thread per numerical library: the child only parses and validates.
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env[name] = "1"
    return env


def load_problem_file(
    path: str,
    *,
    timeout_s: float,
    max_bytes: int = MAX_PROBLEM_FILE_BYTES,
    memory_bytes: int = MAX_LOADER_MEMORY_BYTES,
    stop: threading.Event | None = None,
) -> Problem:
    """The validated problem of ``path``, loaded in a child process (see the module docstring).

    Raises:
        ProblemError: the file is missing, too large, malformed or invalid, loading took longer
            than ``timeout_s`` seconds or more than ``memory_bytes`` of memory (the message
            names the file).
        PlanCancelled: ``stop`` was set while loading (the child is killed).
    """
    check_problem_path(path, max_bytes)
    command = [sys.executable, "-c", _CHILD, str(Path(path)), str(int(memory_bytes))]
    try:
        child = subprocess.Popen(
            command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            env=_child_environment(), start_new_session=True,
        )
    except OSError as error:
        raise ProblemError(f"{path}: cannot start the loader: {error}") from error
    deadline = time.monotonic() + timeout_s
    try:
        while True:
            try:
                output, errors = child.communicate(timeout=0.1)
                break
            except subprocess.TimeoutExpired:
                if stop is not None and stop.is_set():
                    raise PlanCancelled(f"loading {path} stopped: shutting down") from None
                if time.monotonic() > deadline:
                    raise ProblemError(
                        f"{path}: loading took longer than {timeout_s:g} s "
                        "(problem_file_timeout_s); is it a YAML alias bomb or too large?"
                    ) from None
    finally:
        if child.poll() is None:
            child.kill()
            child.communicate()
    try:
        kind, value = pickle.loads(output)
    except Exception:  # noqa: BLE001 - the child died before answering (killed, out of memory)
        detail = errors.decode("utf-8", "replace").strip().splitlines()[-1:] or [""]
        raise ProblemError(
            f"{path}: cannot load: the loader ended with status {child.returncode} "
            f"{detail[0][:300]}".rstrip()
        ) from None
    if kind != "ok":
        raise ProblemError(str(value))
    if not isinstance(value, Problem):
        raise ProblemError(f"{path}: cannot load: unexpected loader result")
    return value


def check_single_vehicle(problem: Problem, path: str) -> None:
    """ProblemError if ``problem`` has a fleet of several vehicles: planner_node flies one.

    A fleet's file is never planned as if it were one vehicle's (its vehicles would be
    ignored without a word): plan it with ``ftop plan``, or give each vehicle's node its own
    problem.
    """
    fleet = problem.fleet
    if fleet is None:
        return
    if len(fleet.vehicles) > 1:
        raise ProblemError(
            f"{path}: fleet: {len(fleet.vehicles)} vehicles; planner_node plans one vehicle "
            "(fleets are planned by `ftop plan` only, so far): remove the fleet section or "
            "give each vehicle its own problem file")
    own = [key for key in ("v_max", "a_max", "j_max", "altitude", "start", "base")
           if getattr(fleet.vehicles[0], key) is not None]
    if own:
        raise ProblemError(
            f"{path}: fleet.vehicles[0]: {', '.join(own)} of a fleet's vehicle are not read by "
            "planner_node: put them in the vehicle section (or base) instead")
