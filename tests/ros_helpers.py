"""Helpers for tests that talk to real ROS 2 processes over DDS (no mocks).

- `isolate_ros_environment` / `claim_domain_id`: keep each test run on its own ROS_DOMAIN_ID
  (the caller's if set, else a free one in 1..232 claimed with a lock file), with discovery on
  loopback only; `ensure_ament_prefix_path` lets the ament index find the packages installed
  in the venv.
- `child_env` / `PythonChild`: start another Python process (a node, a probe) with the same
  isolation, reading its stdout line by line without blocking.
- `wait_for`: poll a condition with a timeout, doing work (spinning, publishing) in between.
- `message_to_dict`: a plain, JSON-able view of any rosidl message, for comparing messages
  across processes.
"""

from __future__ import annotations

import os
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

TESTS_DIR = Path(__file__).resolve().parent

# Set by the ros_wheels_bootstrapper .pth of the ROS wheels after it re-executed the interpreter
# with LD_LIBRARY_PATH; a child Python of another venv would skip its own set-up if inherited.
_BOOTSTRAP_GUARD = "_ROS_WHEELS_BOOTSTRAP_COMPLETE"


#: Fast DDS refuses domain ids above 232 (its ports, 7400 + 250 * domain + offsets, must fit).
MAX_DOMAIN_ID = 232
_claimed: dict[str, tuple[int, Any]] = {}  # lock directory -> (domain id, locked file)


def claim_domain_id(start: int | None = None, lock_dir: str | os.PathLike[str] | None = None
                    ) -> int:
    """A ROS domain id in 1..232 that no other process on this machine holds, held until exit.

    Each id is claimed with an exclusive ``flock`` on ``<lock_dir>/ftop-ros-domain-<id>.lock``
    (the system's temporary directory by default, shared by every test run, in a network
    namespace or not); the kernel releases it when this process ends, however it ends. The
    search starts at ``start`` (default: derived from the pid, to spread concurrent runs) and
    goes round all ids. The same process asking again gets the same id.
    """
    import fcntl
    import tempfile

    directory = os.fspath(lock_dir) if lock_dir is not None else tempfile.gettempdir()
    if directory in _claimed:
        return _claimed[directory][0]
    first = (os.getpid() % MAX_DOMAIN_ID) + 1 if start is None else start
    for step in range(MAX_DOMAIN_ID):
        domain_id = (first - 1 + step) % MAX_DOMAIN_ID + 1
        path = os.path.join(directory, f"ftop-ros-domain-{domain_id}.lock")
        handle = open(path, "a+")  # noqa: SIM115 - kept open: the lock lives with the file
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _claimed[directory] = (domain_id, handle)
        return domain_id
    raise RuntimeError(f"all ROS domain ids 1..{MAX_DOMAIN_ID} are held by other test runs "
                       f"(locks in {directory}); set ROS_DOMAIN_ID to share one on purpose")


def unique_domain_id() -> int:
    """This process's own ROS domain id (claimed once, see :func:`claim_domain_id`)."""
    return claim_domain_id()


def caller_domain_id() -> int | None:
    """The ROS_DOMAIN_ID the caller set, checked (None if unset); ValueError if unusable."""
    text = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return None
    if not text.isdigit() or int(text) > MAX_DOMAIN_ID:
        raise ValueError(f"ROS_DOMAIN_ID={text!r}: expected a whole number 0..{MAX_DOMAIN_ID} "
                         "(Fast DDS refuses larger ids); unset it to get a free one")
    return int(text)


def isolate_ros_environment(domain_id: int | None = None) -> int:
    """Put this process on a ROS domain of its own, discovering peers on loopback only.

    The domain is ``domain_id`` if given, else the caller's ROS_DOMAIN_ID if one is set (a
    caller who picked a domain keeps it), else a free one claimed for this process. Must run
    before `rclpy.init`. Returns the domain id.
    """
    if domain_id is None:
        domain_id = caller_domain_id()
    if domain_id is None:
        domain_id = claim_domain_id()
    os.environ["ROS_DOMAIN_ID"] = str(domain_id)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.pop("ROS_LOCALHOST_ONLY", None)  # deprecated in Jazzy; conflicts with the above
    return domain_id


def ensure_ament_prefix_path() -> None:
    """Make this interpreter's prefix an ament prefix if no ROS environment is sourced.

    In the venv of `make test` the venv itself is the ament prefix (ftop_msgs and ftop_ros are
    installed there); ament_index_python needs AMENT_PREFIX_PATH to find them. A sourced ROS or
    colcon workspace environment is left as it is.
    """
    if not os.environ.get("AMENT_PREFIX_PATH"):
        os.environ["AMENT_PREFIX_PATH"] = sys.prefix


def child_env(
    domain_id: int | None = None, extra: Mapping[str, str] | None = None
) -> dict[str, str]:
    """Environment for a child process that must join this process's ROS domain.

    The bootstrap guard is removed and this interpreter's own library directories are dropped
    from LD_LIBRARY_PATH, so that a child Python (of this or another venv) sets up its own ROS
    library path. `tests/` is put on PYTHONPATH so children can import these helpers.
    """
    env = dict(os.environ)
    env.pop(_BOOTSTRAP_GUARD, None)
    prefix = os.path.realpath(sys.prefix)
    library_dirs = [
        part
        for part in env.get("LD_LIBRARY_PATH", "").split(os.pathsep)
        if part and not os.path.realpath(part).startswith(prefix + os.sep)
    ]
    if library_dirs:
        env["LD_LIBRARY_PATH"] = os.pathsep.join(library_dirs)
    else:
        env.pop("LD_LIBRARY_PATH", None)
    env["ROS_DOMAIN_ID"] = str(
        domain_id if domain_id is not None else env.get("ROS_DOMAIN_ID", unique_domain_id())
    )
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_LOCALHOST_ONLY", None)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(TESTS_DIR), *filter(None, [env.get("PYTHONPATH")])]
    )
    env["PYTHONUNBUFFERED"] = "1"
    if extra:
        env.update(extra)
    return env


def wait_for(
    condition: Callable[[], Any],
    timeout: float,
    *,
    step: Callable[[], None] | None = None,
    poll_interval: float = 0.05,
    what: str = "condition",
) -> Any:
    """Return condition()'s first truthy value, calling step() between tries.

    step is where the caller spins an executor or re-publishes; without one, it waits
    poll_interval. Raises TimeoutError naming `what` once timeout seconds have passed.
    """
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() >= deadline:
            raise TimeoutError(f"timed out after {timeout} s waiting for {what}")
        if step is None:
            time.sleep(poll_interval)
        else:
            step()


class PythonChild:
    """A Python subprocess (code string or `-m module`) whose output lines are queued.

    Use as a context manager: leaving it terminates the process if it still runs.
    stderr is merged into stdout; `output` keeps every line for failure messages.
    """

    def __init__(
        self,
        args: Iterable[str],
        *,
        env: Mapping[str, str] | None = None,
        cwd: str | os.PathLike[str] | None = None,
    ):
        self.args = [sys.executable, *args]
        self.env = dict(child_env() if env is None else env)
        self.cwd = cwd
        self.output: list[str] = []
        self._lines: queue.Queue[str | None] = queue.Queue()
        self.process: subprocess.Popen[str] | None = None

    @classmethod
    def from_code(cls, code: str, **kwargs: Any) -> PythonChild:
        """A child running `python -c code`."""
        return cls(["-c", code], **kwargs)

    @classmethod
    def from_command(cls, command: Iterable[str], **kwargs: Any) -> PythonChild:
        """A child running an executable directly, with the same environment handling.

        For example an installed console script, started as `ros2 run` starts it.
        """
        child = cls([], **kwargs)
        child.args = [str(part) for part in command]
        return child

    def alive(self) -> bool:
        """True while the process runs."""
        return self.process is not None and self.process.poll() is None

    def start(self) -> PythonChild:
        """Start the process and its output reader thread."""
        self.process = subprocess.Popen(
            self.args,
            env=self.env,
            cwd=self.cwd,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
        )
        threading.Thread(target=self._read, daemon=True).start()
        return self

    def _read(self) -> None:
        assert self.process is not None and self.process.stdout is not None
        for line in self.process.stdout:
            self._lines.put(line.rstrip("\n"))
        self._lines.put(None)

    def wait_for_line(self, predicate: Callable[[str], bool], timeout: float) -> str:
        """Return the first new output line satisfying predicate, within timeout seconds."""
        deadline = time.monotonic() + timeout
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError(f"no matching line from child in {timeout} s; {self.describe()}")
            try:
                line = self._lines.get(timeout=min(remaining, 0.05))
            except queue.Empty:
                continue
            if line is None:
                self._lines.put(None)  # keep the end marker for later callers
                raise RuntimeError(f"child ended before a matching line; {self.describe()}")
            self.output.append(line)
            if predicate(line):
                return line

    def poll_line(self, predicate: Callable[[str], bool]) -> str | None:
        """Return a matching line if one is already queued, else None (does not block)."""
        while True:
            try:
                line = self._lines.get_nowait()
            except queue.Empty:
                return None
            if line is None:
                self._lines.put(None)
                if self.process is not None and self.process.poll() is not None:
                    raise RuntimeError(f"child ended before a matching line; {self.describe()}")
                return None
            self.output.append(line)
            if predicate(line):
                return line

    def wait(self, timeout: float) -> int:
        """Wait for the process to exit by itself; return its exit code."""
        assert self.process is not None
        return self.process.wait(timeout=timeout)

    def stop(self, timeout: float = 5.0) -> int | None:
        """Terminate (then kill) the process if it still runs; return its exit code."""
        if self.process is None:
            return None
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=timeout)
        return self.process.returncode

    def describe(self) -> str:
        """Exit status and output so far, for assertion messages."""
        code = None if self.process is None else self.process.poll()
        while True:  # drain what the reader has queued, without blocking
            try:
                line = self._lines.get_nowait()
            except queue.Empty:
                break
            if line is None:
                self._lines.put(None)
                break
            self.output.append(line)
        tail = "\n".join(self.output[-40:])
        return f"exit code {code}, output:\n{tail}"

    def __enter__(self) -> PythonChild:
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        self.stop()


def rclpy_context():
    """Generator for a module fixture: an initialised rclpy Context, shut down afterwards."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield context
    finally:
        context.try_shutdown()


def message_to_dict(message: Any) -> Any:
    """Plain Python (JSON-able) view of a rosidl message, recursively.

    Nested messages become dicts keyed by field name, sequences and arrays become lists;
    primitives are returned unchanged.
    """
    if hasattr(message, "get_fields_and_field_types"):
        return {
            field: message_to_dict(getattr(message, field))
            for field in message.get_fields_and_field_types()
        }
    if isinstance(message, (str, bytes, bool, int, float)) or message is None:
        return message
    if hasattr(message, "tolist"):  # numpy arrays and array.array of fixed/bounded primitives
        return message.tolist()
    if isinstance(message, (list, tuple)):
        return [message_to_dict(item) for item in message]
    return message
