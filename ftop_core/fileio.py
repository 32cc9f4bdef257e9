"""Small file helpers shared by the readers and writers of problems, plans and flights."""

from __future__ import annotations

from pathlib import Path

__all__ = ["read_text", "write_text_atomic"]


def read_text(path: str | Path, error: type[Exception]) -> str:
    """The UTF-8 text of ``path``; if unreadable, raises ``error("<path>: cannot read: ...")``."""
    file = Path(path)
    try:
        return file.read_text(encoding="utf-8")
    except OSError as failure:
        raise error(f"{file}: cannot read: {failure.strerror or failure}") from failure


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
