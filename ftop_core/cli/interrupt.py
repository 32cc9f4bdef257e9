"""Ctrl-C in the ``ftop`` command: one line, exit 130, from start-up to the end.

Light on purpose (no numpy): the entry point installs the handler before it imports the
commands. During those imports SIGINT is only recorded (a KeyboardInterrupt raised inside a C
extension's import, numpy's, comes out as an ImportError traceback) and raised once they are
done.
"""

from __future__ import annotations

import os
import signal
import threading
from typing import Any

__all__ = ["EXIT_INTERRUPTED", "CtrlC", "install", "outputs_committed"]

EXIT_INTERRUPTED = 130  # 128 + SIGINT, as shells report it


class CtrlC:
    """SIGINT while ftop runs: KeyboardInterrupt in this process, once.

    ``command`` (a one-element list, filled in once the subcommand is known) names the line
    ``<command>: interrupted``. While ``deferred``, a SIGINT is only recorded; :meth:`resume`
    raises it. Forked worker processes (planning and experiment pools) inherit the handler
    and ignore Ctrl-C: the parent stops them when it unwinds, so only one line is printed. A
    second Ctrl-C while the first is being handled ends the process at once with that line.
    Once :meth:`finish` was called (the command's outputs are in place) Ctrl-C is ignored: it
    can no longer undo anything, and exit 130 promises that nothing was written.
    """

    def __init__(self, command: list[str], deferred: bool = False) -> None:
        self.command = command
        self.pid = os.getpid()
        self.seen = False
        self.deferred = deferred
        self.pending = False
        self.finished = False

    def __call__(self, signum: int, frame: object) -> None:
        """The signal handler."""
        if os.getpid() != self.pid or self.finished:
            return
        if self.deferred:
            self.pending = True
            return
        if self.seen:
            os.write(2, f"{self.command[0]}: interrupted\n".encode())
            os._exit(EXIT_INTERRUPTED)
        self.seen = True
        raise KeyboardInterrupt

    def finish(self) -> None:
        """The work is done (outputs committed): ignore Ctrl-C from now on."""
        self.finished = True
        self.pending = False

    def resume(self) -> None:
        """End the deferral; a SIGINT received meanwhile is raised now."""
        self.deferred = False
        if self.pending:
            self.pending = False
            self.seen = True
            raise KeyboardInterrupt


def install(command: list[str], deferred: bool = False) -> tuple[CtrlC, Any] | None:
    """Install a :class:`CtrlC`; (it, the previous handler), or None where Ctrl-C is not ours.

    Not from a thread (signal handlers belong to the main thread), and not where SIGINT is
    ignored (a background job, nohup).
    """
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is signal.SIG_IGN):
        return None
    handler = CtrlC(command, deferred)
    return handler, signal.signal(signal.SIGINT, handler)


def outputs_committed() -> None:
    """Tell the installed :class:`CtrlC`, if any, that the command's outputs are in place.

    Called by :meth:`ftop_core.fileio.OutputFiles.commit` while SIGINT is still blocked, so a
    Ctrl-C that arrived during the renames is ignored rather than reported as an interruption
    of work that was completed.
    """
    handler = signal.getsignal(signal.SIGINT)
    if isinstance(handler, CtrlC):
        handler.finish()
