"""Hand-off of planning requests from a node's executor to its planner thread (no rclpy).

The rules (planner_node's, written down in its README section):

- Requests queue up; the planner thread takes every queued request at once (a batch) and plans
  the newest input among them, so a plan always starts from the newest input available.
- A newer request cancels the running plan (the plan's progress callback raises
  :class:`ftop_core.errors.PlanCancelled` at its next call), unless the running plan itself
  replaced a cancelled one: two plans in a row are never cancelled. Under input faster than
  planning, every second plan at least runs to the end and is published, so trajectories keep
  coming, at least one per plan time plus one input interval, each for the newest input when
  its plan started.
- A finished plan is published even if newer requests are waiting (they are planned next).
- Stopping (shutdown) cancels any plan, protected or not, and wakes the planner thread.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import Generic, TypeVar

from ftop_core.errors import PlanCancelled

__all__ = ["CancelToken", "PlanQueue"]

T = TypeVar("T")


class CancelToken:
    """Cancellation flag of one batch; :meth:`check` raises PlanCancelled once cancelled.

    A batch that passed its last cancellation point calls :meth:`finish`: a later
    :meth:`cancel` is refused (the result is being published anyway).
    """

    def __init__(self, protected: bool = False) -> None:
        self.protected = protected
        self.reason = ""
        self._lock = threading.Lock()
        self._cancelled = False
        self._finished = False
        self._raised = False

    @property
    def cancelled(self) -> bool:
        """True once :meth:`check` raised: the batch was really stopped."""
        with self._lock:
            return self._raised

    def cancel(self, reason: str, *, force: bool = False) -> bool:
        """Cancel (a protected token only with ``force``); True if this call cancelled it."""
        with self._lock:
            if self._cancelled or self._finished or (self.protected and not force):
                return False
            self.reason = reason
            self._cancelled = True
            return True

    def finish(self) -> None:
        """The last cancellation point: raise if cancelled, else refuse later cancellations."""
        with self._lock:
            if not self._cancelled:
                self._finished = True
                return
            self._raised = True
        raise PlanCancelled(self.reason or "cancelled")

    def check(self) -> None:
        """Raise PlanCancelled if cancelled (call it from the plan's progress callback)."""
        with self._lock:
            if not self._cancelled:
                return
            self._raised = True
        raise PlanCancelled(self.reason or "cancelled")


class PlanQueue(Generic[T]):
    """Requests in, batches out, with the cancellation rules of the module docstring."""

    def __init__(self) -> None:
        self._condition = threading.Condition()
        self._pending: list[T] = []
        self._running: CancelToken | None = None
        self._previous_cancelled = False
        self._stopping = False

    def submit(self, request: T, reason: str) -> bool:
        """Queue ``request``; cancel the running plan if the rules allow (True if so)."""
        with self._condition:
            if self._stopping:
                return False
            self._pending.append(request)
            cancelled = self._running is not None and self._running.cancel(reason)
            self._condition.notify_all()
            return cancelled

    def take(self) -> tuple[Sequence[T], CancelToken] | None:
        """Block until requests are queued; return them (oldest first) and the batch's token.

        None once :meth:`stop` was called.
        """
        with self._condition:
            while not self._pending and not self._stopping:
                self._condition.wait()
            if self._stopping:
                return None
            batch, self._pending = self._pending, []
            self._running = CancelToken(protected=self._previous_cancelled)
            return batch, self._running

    def done(self, token: CancelToken) -> None:
        """The batch of ``token`` is finished (published, failed or cancelled)."""
        with self._condition:
            self._previous_cancelled = token.cancelled
            if self._running is token:
                self._running = None

    def pending(self) -> int:
        """Requests queued and not yet taken."""
        with self._condition:
            return len(self._pending)

    def busy(self) -> bool:
        """True while a batch runs or requests wait."""
        with self._condition:
            return self._running is not None or bool(self._pending)

    def stop(self) -> None:
        """Cancel the running plan (even a protected one) and end :meth:`take`."""
        with self._condition:
            self._stopping = True
            if self._running is not None:
                self._running.cancel("shutting down", force=True)
            self._condition.notify_all()
