"""The autopilot's clock mapped onto ours: when did the autopilot measure what it sent?

Telemetry (LOCAL_POSITION_NED, ATTITUDE) carries ``time_boot_ms``, the autopilot's time since
boot when it produced the sample. Arrival times add the link's delay and its jitter (a serial
link, a busy scheduler, UDP bursts); stamping a pose with its arrival time places the vehicle
where it was some milliseconds to tens of milliseconds earlier. :class:`AutopilotClock` fits

    local = remote + offset + skew * (remote - reference)

(``remote``: the autopilot's boot time, s; ``local``: the link clock, s; ``skew``: the rate
difference of the two clocks, e.g. +0.0147 for PX4 SIH, whose clock runs 1.5 % slow) from two
kinds of evidence, and keeps refitting it, so a drifting clock stays mapped:

- TIMESYNC round trips (both ArduCopter and PX4 answer a TIMESYNC with ``tc1 == 0``: they copy
  our ``ts1`` and put their own time in ``tc1``, ns since boot). A round trip sent at local
  ``t0`` and answered at ``t1`` saw the autopilot's ``tc1`` at about ``(t0 + t1) / 2``, within
  half the round trip. Per one-second bin of remote time the round trip with the shortest
  delay is kept (the least uncertain one).
- Message times (always, also next to TIMESYNC: they check it): a message stamped
  ``time_boot_ms`` that arrived at ``t`` says ``local - remote <= t - remote`` (it cannot
  arrive before it was sent): per bin the smallest ``t - remote`` is kept, the lower envelope
  of the delays. Used alone (an autopilot that does not answer TIMESYNC), the offset includes
  the link's smallest delay (loopback: < 1 ms).

The fit: the skew is the Theil-Sen slope (median of pairwise slopes: robust to outlying bins)
of the binned offsets over the last ``window`` s, clamped to +-``max_skew``; the offset is the
median residual (TIMESYNC bins) or the lowest residual (message bins only). Five remote
times in a row more than ``reboot_jump`` s before the newest one are a reboot: the fit starts
again (fewer are stragglers, ignored).

Pure Python, no I/O: :class:`..connection.MavlinkLink` feeds it from its I/O thread.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass

__all__ = ["AutopilotClock", "ClockFit"]


@dataclass(frozen=True)
class ClockFit:
    """The current mapping ``local = remote + offset + skew * (remote - reference)`` (s).

    ``source``: ``timesync`` or ``messages`` (what the offset comes from); ``bins``: how many
    one-second bins of evidence the fit used.
    """

    offset: float
    skew: float
    reference: float
    source: str
    bins: int

    def to_local(self, remote: float) -> float:
        """The local time (s) of the autopilot's time ``remote`` (s since its boot)."""
        return remote + self.offset + self.skew * (remote - self.reference)


@dataclass
class _Bin:
    remote: float
    offset: float
    quality: float  # TIMESYNC: the round trip (smaller is better); messages: unused


class AutopilotClock:
    """Maps the autopilot's boot time onto the local clock (see the module docstring).

    Args:
        window: seconds of remote time the fit uses.
        bin_width: width of an evidence bin, s of remote time.
        max_skew: bound of the rate difference (0.05: clocks within 5 % of each other).
        max_round_trip: TIMESYNC round trips longer than this (s) are not evidence.
        reboot_jump: a remote time this far (s) before the newest one means a reboot.
        timesync_tolerance: a TIMESYNC fit that puts the autopilot's messages this much (s)
            earlier than they could have been sent (after the messages' own bound) is not
            used: its ``tc1`` counts from another origin than ``time_boot_ms``.
    """

    def __init__(self, *, window: float = 60.0, bin_width: float = 1.0, max_skew: float = 0.05,
                 max_round_trip: float = 0.5, reboot_jump: float = 1.0,
                 timesync_tolerance: float = 0.02) -> None:
        for name, value in (("window", window), ("bin_width", bin_width),
                            ("max_skew", max_skew), ("max_round_trip", max_round_trip),
                            ("reboot_jump", reboot_jump)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if bin_width >= window:
            raise ValueError(f"bin_width {bin_width} must be smaller than window {window}")
        self.window = float(window)
        self.bin_width = float(bin_width)
        self.max_skew = float(max_skew)
        self.max_round_trip = float(max_round_trip)
        self.reboot_jump = float(reboot_jump)
        self.timesync_tolerance = float(timesync_tolerance)
        self.reboots = 0
        self._timesync: dict[int, _Bin] = {}
        self._messages: dict[int, _Bin] = {}
        self._newest_of: dict[str, float] = {}
        self._backwards: dict[str, int] = {}
        self._fit: ClockFit | None = None
        self._dirty = False
        self._skew_cache: dict[bool, tuple[tuple, float]] = {}  # kind -> (bin keys, skew)

    # --------------------------------------------------------------------------- evidence

    def add_message(self, remote: float, received: float) -> None:
        """A message stamped ``remote`` (s since the autopilot's boot) arrived at ``received``."""
        if not (math.isfinite(remote) and math.isfinite(received)) or remote < 0:
            return
        if not self._check_reboot(remote, "messages"):
            return
        key = int(remote // self.bin_width)
        offset = received - remote
        current = self._messages.get(key)
        if current is None or offset < current.offset:
            self._messages[key] = _Bin(remote, offset, 0.0)
            self._dirty = True
        self._prune()

    def add_timesync(self, remote: float, sent: float, received: float) -> None:
        """A TIMESYNC answer to our request.

        Our request left at ``sent``, the answer (autopilot time ``remote``, s since its boot)
        arrived at ``received`` (both local, s).
        """
        if not all(math.isfinite(v) for v in (remote, sent, received)) or remote < 0:
            return
        round_trip = received - sent
        if not 0.0 <= round_trip <= self.max_round_trip:
            return
        if not self._check_reboot(remote, "timesync"):
            return
        key = int(remote // self.bin_width)
        offset = 0.5 * (sent + received) - remote
        current = self._timesync.get(key)
        if current is None or round_trip < current.quality:
            self._timesync[key] = _Bin(remote, offset, round_trip)
            self._dirty = True
        self._prune()

    def reset(self) -> None:
        """Forget all evidence (a new link or a rebooted autopilot)."""
        self._timesync.clear()
        self._messages.clear()
        self._newest_of = {}
        self._backwards = {}
        self._fit = None
        self._dirty = False
        self._skew_cache = {}

    # ------------------------------------------------------------------------------ fit

    def fit(self) -> ClockFit | None:
        """The current mapping, or None before any evidence."""
        if self._dirty:
            self._fit = self._refit()
            self._dirty = False
        return self._fit

    def to_local(self, remote: float) -> float | None:
        """The local time (s) of the autopilot's time ``remote``, or None without evidence."""
        fit = self.fit()
        return None if fit is None else fit.to_local(remote)

    def _check_reboot(self, remote: float, kind: str) -> bool:
        """False for a sample to ignore; a reboot (several in a row from before) resets.

        Each kind of evidence keeps its own newest time (a ``tc1`` may count from another
        origin than ``time_boot_ms``).
        """
        newest = self._newest_of.get(kind, -math.inf)
        if remote < newest - self.reboot_jump:
            self._backwards[kind] = self._backwards.get(kind, 0) + 1
            if self._backwards[kind] < 5:
                return False  # a straggler (reordered, long delayed): not evidence
            self.reset()
            self.reboots += 1
            newest = -math.inf
        self._backwards[kind] = 0
        self._newest_of[kind] = max(newest, remote)
        return True

    def _prune(self) -> None:
        for kind, bins in (("timesync", self._timesync), ("messages", self._messages)):
            oldest = int((self._newest_of.get(kind, 0.0) - self.window) // self.bin_width)
            for key in [k for k in bins if k < oldest]:
                del bins[key]

    def _refit(self) -> ClockFit | None:
        timesync = self._fit_bins(self._timesync, True)
        messages = self._fit_bins(self._messages, False)
        if timesync is None or messages is None:
            return timesync or messages
        # a message cannot arrive before it was sent: the messages' lower envelope bounds the
        # offset from above. A TIMESYNC fit far off that bound counts time from another origin
        # (e.g. UNIX time in tc1): the messages' fit is then the one to use
        at = max(timesync.reference, messages.reference)
        gap = timesync.to_local(at) - messages.to_local(at)
        if gap > self.timesync_tolerance or gap < -self.max_round_trip - 0.1:
            return messages
        return timesync

    def _fit_bins(self, store: dict[int, _Bin], use_timesync: bool) -> ClockFit | None:
        bins = sorted(store.values(), key=lambda b: b.remote)
        if not bins:
            return None
        reference = bins[-1].remote
        keys = (len(bins), int(bins[0].remote // self.bin_width),
                int(reference // self.bin_width))
        cached = self._skew_cache.get(use_timesync)
        if cached is not None and cached[0] == keys:
            skew = cached[1]  # the same bins: refit once per new bin, not per sample
        else:
            skew = self._skew(bins) if len(bins) >= 3 else 0.0
            self._skew_cache[use_timesync] = (keys, skew)
        residuals = [b.offset - skew * (b.remote - reference) for b in bins]
        offset = statistics.median(residuals) if use_timesync else min(residuals)
        return ClockFit(offset, skew, reference, "timesync" if use_timesync else "messages",
                        len(bins))

    def _skew(self, bins: list[_Bin]) -> float:
        """Theil-Sen slope of offset over remote time (pairs at least one bin apart)."""
        slopes = []
        for i, first in enumerate(bins):
            for second in bins[i + 1:]:
                span = second.remote - first.remote
                if span >= 0.5 * self.bin_width:
                    slopes.append((second.offset - first.offset) / span)
        if not slopes:
            return 0.0
        return max(-self.max_skew, min(self.max_skew, statistics.median(slopes)))
