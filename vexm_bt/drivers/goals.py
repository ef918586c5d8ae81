"""Non-blocking goal handles: what every driver returns so tree leaves poll and never block a tick."""

from __future__ import annotations

import enum
import threading


class GoalStatus(enum.Enum):
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELLED = "cancelled"

    @property
    def done(self) -> bool:
        return self is not GoalStatus.RUNNING


class GoalHandle:
    """A goal in flight: ``poll()`` reports its status; ``cancel()`` stops it.

    Drivers either subclass it (overriding ``_poll`` and ``_cancel``) or finish it from
    another thread with ``succeed`` / ``fail``. It is thread-safe.
    """

    def __init__(self, name: str):
        self.name = name
        self.reason = ""
        self._status = GoalStatus.RUNNING
        self._lock = threading.Lock()

    @property
    def status(self) -> GoalStatus:
        return self._status

    def poll(self) -> GoalStatus:
        """Advance (if the driver needs to) and report the status; never blocks."""
        if not self._status.done:
            self._poll()
        return self._status

    def cancel(self) -> None:
        """Stop the goal; a finished goal stays as it is."""
        with self._lock:
            if self._status.done:
                return
            self._status = GoalStatus.CANCELLED
            self.reason = "cancelled"
        self._cancel()

    def succeed(self) -> None:
        self._finish(GoalStatus.SUCCEEDED, "")

    def fail(self, reason: str) -> None:
        self._finish(GoalStatus.FAILED, reason)

    def _finish(self, status: GoalStatus, reason: str) -> None:
        with self._lock:
            if not self._status.done:
                self._status, self.reason = status, reason

    # hooks for subclasses
    def _poll(self) -> None:
        """Check the device; call succeed() or fail() when it is done."""

    def _cancel(self) -> None:
        """Tell the device to stop."""


class DoneGoal(GoalHandle):
    """A goal that finished at once (a command the device acknowledged synchronously)."""

    def __init__(self, name: str, error: str | None = None):
        super().__init__(name)
        if error:
            self.fail(error)
        else:
            self.succeed()
