"""The planning time limit (``--plan-timeout``): its one-line errors, and a bound on work done in this process.

Planning itself runs in a child process that is killed at the limit (remote.py). Reading the PDDL
must happen here too (a session needs the problem), so :func:`within` stops that with SIGALRM.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

from vexm_bt.errors import PlanningError

OPTION = "--plan-timeout"
GRACE_S = 1.0  # past its timeout, for a planner that keeps it to say TIMEOUT itself (a kill costs a restart)
_KEEPS_ITS_TIMEOUT = frozenset({"fast-downward"})  # unified-planning kills it at the timeout; pyperplan ignores it


def deadline_s(planner: str, timeout: float) -> float:
    """How long the planner's child process may take for one plan before it is killed."""
    return timeout + (GRACE_S if planner in _KEEPS_ITS_TIMEOUT else 0.0)


def planning_limit(planner: str, seconds: float, goal: str) -> PlanningError:
    """The planner ran past the limit (its own TIMEOUT, or killed at the deadline)."""
    return PlanningError(
        f"{planner} found no plan within {seconds:g} s for {goal}: the planning time limit",
        fix=f"raise {OPTION} (now {seconds:g} s), use the other planner with --planner, or simplify the goal",
    )


def reading_limit(path: str | Path, seconds: float) -> PlanningError:
    """Reading (parsing, checking, grounding the goal of) the PDDL ran past the limit."""
    return PlanningError(
        f"reading the PDDL took longer than {seconds:g} s, the planning time limit",
        source=str(path),
        fix=f"raise {OPTION} (now {seconds:g} s), or give a smaller problem",
    )


class _Expired(BaseException):
    """Raised by the alarm; a BaseException, so that the readers' ``except Exception`` does not take it for a syntax error."""


@contextlib.contextmanager
def within(seconds: float | None, on_limit: Callable[[], Exception]) -> Iterator[None]:
    """Run the block for at most ``seconds``, then raise ``on_limit()``.

    Only the main thread can take signals: elsewhere the block runs unbounded (the file size limit
    still holds); so does it under an alarm set before (a test runner's timeout), which stays in charge.
    """
    if seconds is None or threading.current_thread() is not threading.main_thread() or not hasattr(signal, "setitimer"):
        yield
        return
    if signal.getitimer(signal.ITIMER_REAL)[0] > 0:
        yield
        return

    def expire(signum, frame):
        raise _Expired

    previous = signal.signal(signal.SIGALRM, expire)
    try:
        try:
            signal.setitimer(signal.ITIMER_REAL, max(seconds, 1e-3))
            yield
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
    except _Expired:
        raise on_limit() from None
    finally:
        signal.signal(signal.SIGALRM, previous)
