"""Stage progress of long commands on stderr (``ftop plan``), quiet for quick ones.

:class:`StageProgress` is a ``plan(progress=...)`` callback: nothing is shown during the first
``quiet_s`` seconds (most plans finish before), then one line per stage change and at most one
update per ``interval_s``: rewritten in place on a terminal, appended otherwise (logs). Time
is read from a clock given at construction (the CLI passes ``time.monotonic``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TextIO

__all__ = ["StageProgress"]


class StageProgress:
    """Prints ``<prefix>: <stage> <percent> % (<elapsed> s)`` on ``stream`` (see module doc)."""

    def __init__(self, prefix: str, stream: TextIO, clock: Callable[[], float],
                 quiet_s: float = 2.0, interval_s: float = 1.0) -> None:
        self.prefix, self.stream, self.clock = prefix, stream, clock
        self.quiet_s, self.interval_s = quiet_s, interval_s
        self.start = clock()
        self.last_shown = -float("inf")
        self.last_stage: str | None = None
        self.shown_any = False
        self.in_place = bool(getattr(stream, "isatty", lambda: False)())

    def __call__(self, stage: str, fraction: float) -> None:
        """Record ``stage`` at ``fraction`` done; print when due."""
        now = self.clock()
        elapsed = now - self.start
        if elapsed < self.quiet_s:
            self.last_stage = stage
            return
        changed = stage != self.last_stage
        if not changed and now - self.last_shown < self.interval_s:
            return
        self.last_stage, self.last_shown = stage, now
        text = f"{self.prefix}: {stage} {100.0 * min(max(fraction, 0.0), 1.0):3.0f} % " \
               f"({elapsed:.0f} s)"
        if self.in_place:
            self.stream.write("\r" + text.ljust(60))
        else:
            self.stream.write(text + "\n")
        self.stream.flush()
        self.shown_any = True

    def finish(self) -> None:
        """End an in-place line (call once, also when the command failed)."""
        if self.shown_any and self.in_place:
            self.stream.write("\n")
            self.stream.flush()
