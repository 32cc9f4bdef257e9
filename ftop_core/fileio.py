"""Small file helpers shared by the readers and writers of problems, plans and flights."""

from __future__ import annotations

import os
import secrets
import signal
import threading
from collections.abc import Callable, Iterable
from pathlib import Path
from types import TracebackType

__all__ = ["read_text", "write_text_atomic", "OutputFiles"]


#: Largest text file :func:`read_text` reads by default, bytes.
MAX_TEXT_BYTES = 64 * 1024 * 1024


def read_text(path: str | Path, error: type[Exception], max_bytes: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of ``path``; if unreadable, raises ``error("<path>: ...")``.

    Failures name the file: cannot read (with the reason), too large (over ``max_bytes``), or
    not UTF-8 text (with the line and column of the first bad byte).
    """
    file = Path(path)
    try:
        with open(file, "rb") as handle:
            data = handle.read(max_bytes + 1)
    except OSError as failure:
        raise error(f"{file}: cannot read: {failure.strerror or failure}") from failure
    if len(data) > max_bytes:
        raise error(f"{file}: too large: more than {max_bytes} bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as failure:
        line = data.count(b"\n", 0, failure.start) + 1
        column = failure.start - (data.rfind(b"\n", 0, failure.start) + 1) + 1
        raise error(f"{file}:{line}:{column}: not UTF-8 text (byte "
                    f"{data[failure.start]:#04x})") from None


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file renamed into place.

    A reader never sees a half-written file, and a failed write leaves the old file (or none).
    """
    file = Path(path)
    temporary = file.with_name(f".{file.name}.tmp")
    try:
        temporary.write_text(text, encoding="utf-8")
        temporary.replace(file)
    finally:
        temporary.unlink(missing_ok=True)


class OutputFiles:
    """The output files of one command: all written, or none touched.

    :meth:`reserve` is called for every output before the work starts: it checks the path (not
    a directory, not an input, not named twice) and creates an empty temporary file beside it,
    so an output that cannot be written fails at once, before anything is computed or
    replaced. Writers write to the temporary paths; :meth:`commit` renames them all into
    place. Leaving the ``with`` block without committing (an error, Ctrl-C) removes the
    temporary files and leaves every existing output as it was. ``on_commit`` is called once
    all are in place, while SIGINT is still held off (the ftop command marks its work done
    there, so a Ctrl-C from then on does not report an interruption).
    """

    def __init__(self, error: type[Exception] = OSError, inputs: Iterable[str | Path] = (),
                 on_commit: Callable[[], None] | None = None):
        self._error = error
        self._on_commit = on_commit
        self._inputs = [Path(p) for p in inputs]
        self._staged: list[tuple[Path, Path, str]] = []  # (final, temporary, flag)

    def __enter__(self) -> OutputFiles:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.discard()

    def reserve(self, path: str | Path, flag: str) -> Path:
        """Check ``path`` (given by option ``flag``) and return the temporary path to write.

        The temporary file has the same suffix, so writers that infer a format from the name
        (matplotlib) write the right one; a name without a suffix gets ``.png`` for them.
        """
        final = Path(path)
        label = f"{flag} {final}"
        if final.name in ("", ".", ".."):
            raise self._error(f"{label}: not a file name")
        if final.is_dir():
            raise self._error(f"{label}: is a directory; give a file name")
        for other in self._inputs:
            if _same_file(final, other):
                raise self._error(f"{label}: is an input of this command; choose another name")
        for earlier, _, earlier_flag in self._staged:
            if _same_file(final, earlier):
                raise self._error(f"{label}: also given as {earlier_flag}; give each output "
                                  "its own file")
        suffix = final.suffix or ".png"
        temporary = final.with_name(f".{final.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp"
                                    f"{suffix}")
        try:
            with open(temporary, "xb"):
                pass
        except OSError as failure:
            raise self._error(f"{label}: cannot write: {failure.strerror or failure}") from None
        self._staged.append((final, temporary, flag))
        return temporary

    def commit(self) -> None:
        """Rename every temporary file into place (Ctrl-C is held off until all are done)."""
        masked = threading.current_thread() is threading.main_thread() and hasattr(
            signal, "pthread_sigmask")
        if masked:
            old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            for final, temporary, flag in self._staged:
                try:
                    temporary.replace(final)
                except OSError as failure:
                    raise self._error(f"{flag} {final}: cannot write: "
                                      f"{failure.strerror or failure}") from None
            self._staged.clear()
            if self._on_commit is not None:
                self._on_commit()
        finally:
            if masked:
                signal.pthread_sigmask(signal.SIG_SETMASK, old)

    def discard(self) -> None:
        """Remove the temporary files not yet committed."""
        for _, temporary, _ in self._staged:
            temporary.unlink(missing_ok=True)
        self._staged.clear()


def _same_file(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return os.path.abspath(a) == os.path.abspath(b)
