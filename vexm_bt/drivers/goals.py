"""Non-blocking goal handles: what every driver returns so tree leaves poll and never block a tick."""

from __future__ import annotations

import enum
import threading
import time
from collections.abc import Callable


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


Phase = Callable[[], "GoalHandle | str | None"]


def instant_phase(fn: Callable[[], object]) -> Phase:
    """A phase that does something at once (``fn`` may return a failure reason; any other result is success)."""
    def phase():
        out = fn()
        return out if isinstance(out, str) else None
    return phase


class PhasedGoal(GoalHandle):
    """A sequence of *phases* run in order, one driver poll per ``poll()``: what a lab action is.

    A phase is a function called when it is reached (so targets are computed from the world as
    it is then); it returns a goal handle to poll, None when it finished at once, or a string:
    the reason the whole goal fails. Cancelling cancels the phase in flight.
    """

    def __init__(self, name: str, phases: list[Phase]):
        super().__init__(name)
        self.phases = phases
        self.index = 0
        self.current: GoalHandle | None = None

    @property
    def feedback(self) -> str:
        what = self.current.name if self.current else "starting"
        return f"{self.name}: phase {min(self.index, len(self.phases))}/{len(self.phases)} ({what})"

    def _poll(self) -> None:
        while self.current is None:
            if self.index >= len(self.phases):
                self.succeed()
                return
            out = self.phases[self.index]()
            self.index += 1
            if isinstance(out, str):
                self.fail(out)
                return
            self.current = out
        status = self.current.poll()
        if status is GoalStatus.SUCCEEDED:
            self.current = None
            if self.index >= len(self.phases):
                self.succeed()
        elif status.done:
            self.fail(f"{self.current.name}: {self.current.reason}")

    def _cancel(self) -> None:
        if self.current is not None:
            self.current.cancel()


class Stopped(Exception):
    """Raised inside a :class:`WorkerGoal`'s work at its next wait once the goal was cancelled."""


class WorkerGoal(GoalHandle):
    """Work that waits on devices as it goes (a check that turns the head and reads frames) run in a thread of its
    own, so that the tick polls it as it polls any goal and the tree stays live meanwhile.

    ``work(stop)`` is handed an event that ``cancel()`` sets: its waits end on it (raising :class:`Stopped`).
    What it returns is ``result``; what it raises is ``error`` (the goal fails), for the caller to raise where a
    blocking call would have. ``cancel()`` waits up to ``join_s`` for the work to end, so that no device command
    of it comes after the caller stops the devices.

    ``inline``: the work runs here and now, and the goal is done when made: where the devices move only when
    polled (a lab in lockstep) a thread would only race the tick loop for nothing.
    """

    def __init__(self, name: str, work: Callable[[threading.Event], object], join_s: float = 2.0, inline: bool = False):
        super().__init__(name)
        self.stop = threading.Event()
        self.result: object = None
        self.error: BaseException | None = None
        self.join_s = join_s
        self.elapsed_s = 0.0  # how long the work ran (once it ended)
        self._work = work
        self._thread: threading.Thread | None = None
        if inline:
            self._run()
            return
        self._thread = threading.Thread(target=self._run, name=f"goal: {name}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        started = time.perf_counter()
        try:
            self.result = self._work(self.stop)
            self.elapsed_s = time.perf_counter() - started
        except Stopped:
            return  # cancelled: the status says so already
        except BaseException as exc:  # handed to the caller's thread (see error)
            self.error = exc
            self.fail(str(exc) or type(exc).__name__)
            return
        self.succeed()

    def wait(self, timeout: float | None = None) -> GoalStatus:
        """Block until the work ends (or ``timeout``): for callers that are not ticking."""
        if self._thread is not None:
            self._thread.join(timeout)
        return self.status

    def _cancel(self) -> None:
        self.stop.set()
        if self._thread is not None and threading.current_thread() is not self._thread:
            self._thread.join(self.join_s)


def look_outcome(goal: GoalHandle):
    """What an ended look gives (a :class:`WorkerGoal`, or any goal with ``result``): its result where it succeeded,
    else None (cancelled, or failed without raising). What its work raised is raised here, in the caller's thread,
    where a look answered at once would have raised it (a camera gone quiet)."""
    error = getattr(goal, "error", None)
    if error is not None:
        raise error
    return goal.result if goal.status is GoalStatus.SUCCEEDED else None
