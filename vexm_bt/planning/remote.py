"""The parent's side of the planner's child process (worker.py): every plan runs there, under a deadline.

Grounding and search are stopped by construction: a request that runs past its deadline has its
child killed (with Fast Downward, in the child's process group) and the next request starts a new
one. One child serves every session of this process, so a plan costs two messages, not a process
start; it keeps the problems it has read. ``start()`` lets its imports overlap the caller's work
(a session calls it before reading its PDDL; the ``vexm`` entry point before its own imports).
"""

from __future__ import annotations

import atexit
import contextlib
import multiprocessing
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable
from pathlib import Path

STARTUP_LIMIT_S = 120.0  # the child's imports on a loaded machine; not counted in the planning time
_PACKAGE_ROOT = str(Path(__file__).resolve().parents[2])


class PlannerProcess:
    """One child process, started on demand, killed when a deadline passes or this process exits."""

    def __init__(self):
        self._lock = threading.Lock()
        self._owner = os.getpid()
        self._proc: subprocess.Popen | None = None
        self._conn = None
        self._stderr = None
        self._ready = False

    def start(self) -> None:
        """Start the child if none runs; returns at once (it imports on its own)."""
        with self._lock:
            self._start()

    def request(self, message: tuple, phases: dict[str, tuple[float, Callable[[], Exception]]]):
        """Send ``message`` and return the child's value.

        ``phases`` maps each phase the child reports (``planning`` first; ``reading`` when it reads
        the pair) to its limit in seconds and the error to raise past it, after killing the child.
        The time counts from when the child is up (its imports are not the user's planning time).
        """
        with self._lock:
            self._start()
            try:
                self._await_ready()
                self._conn.send(message)
                kind, value = "phase", "planning"
                while kind == "phase":
                    limit_s, on_limit = phases[value]
                    kind, value = self._receive(time.monotonic() + limit_s, on_limit)
            except BaseException as exc:
                # a deadline, a dead child or Ctrl-C mid-request: its next reply would answer the wrong request
                self._kill()
                if isinstance(exc, Exception):  # not Ctrl-C: a run goes on, and its next plan should not wait for imports
                    self._start_quietly()
                raise
        if kind == "ok":
            return value
        if kind == "error":
            raise value
        raise RuntimeError(f"the planner process failed:\n{value}")

    def stop(self) -> None:
        with self._lock:
            self._kill()

    # ------------------------------------------------------------ the child

    def _start(self) -> None:
        if self._owner != os.getpid():  # a forked copy of this object: that child belongs to the parent
            self._proc = self._conn = self._stderr = None
            self._owner, self._ready = os.getpid(), False
        if self._proc is not None and self._proc.poll() is None:
            return
        self._kill()
        ours, theirs = multiprocessing.Pipe()
        self._stderr = tempfile.TemporaryFile()  # kept for the message if it dies, never shown otherwise
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, (_PACKAGE_ROOT, os.environ.get("PYTHONPATH")))))
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "vexm_bt.planning.worker", str(theirs.fileno())],
            pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=self._stderr,
            env=env, start_new_session=True,  # its own group, to kill Fast Downward with it; no Ctrl-C from the terminal
        )
        theirs.close()
        self._conn = ours

    def _start_quietly(self) -> None:
        try:
            self._start()
        except OSError:  # no process to spare now: the next request tries again, and says why
            self._kill()

    def _await_ready(self) -> None:
        if self._ready:
            return
        from vexm_bt.errors import PlanningError

        try:
            if not self._conn.poll(STARTUP_LIMIT_S):
                raise PlanningError(f"the planner process did not start within {STARTUP_LIMIT_S:g} s",
                                    fix="the machine may be overloaded: try again")
            self._conn.recv()  # ("ready", pid)
        except (EOFError, OSError):
            raise self._died() from None
        self._ready = True

    def _receive(self, deadline: float, on_limit: Callable[[], Exception]) -> tuple:
        try:
            if not self._conn.poll(max(deadline - time.monotonic(), 0.0)):
                raise on_limit()
            return self._conn.recv()
        except (EOFError, OSError):
            raise self._died() from None

    def _died(self) -> Exception:
        from vexm_bt.errors import PlanningError

        code = None
        if self._proc is not None:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self._proc.pid, signal.SIGKILL)  # gone already, or about to be: what it ran goes too
            code = self._proc.wait()
        last = ""
        if self._stderr is not None:
            self._stderr.seek(0)
            lines = [line for line in self._stderr.read().decode(errors="replace").splitlines() if line.strip()]
            last = f": {lines[-1].strip()[:160]}" if lines else ""
        how = f"killed by signal {-code}" if code is not None and code < 0 else f"exit code {code}"
        return PlanningError(f"the planner process stopped unexpectedly ({how}){last}",
                             fix="the machine may lack the memory for this problem: give a smaller one, or report it")

    def _kill(self) -> None:
        proc, self._proc = self._proc, None
        if proc is not None:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(proc.pid, signal.SIGKILL)  # its group: the child and the planner it runs
            proc.wait()
        for handle in (self._conn, self._stderr):
            if handle is not None:
                handle.close()
        self._conn = self._stderr = None
        self._ready = False


_SHARED = PlannerProcess()


def start() -> None:
    """Start this process's planner child now, so that its imports overlap the caller's work."""
    _SHARED.start()


def plan(domain: str | Path, problem: str | Path, goal: Iterable, state: Iterable, planner: str, timeout: float,
         adl: bool = False) -> tuple[list[tuple[str, tuple[str, ...]]], float, str]:
    """Plan ``goal`` from ``state`` in the child: the actions, the planning time and the planner that found them."""
    from vexm_bt.planning import limits

    goal, state = tuple(goal), tuple(state)
    message = ("plan", os.path.abspath(domain), os.path.abspath(problem), goal, state, planner, timeout, adl)
    return _SHARED.request(message, {
        "reading": (timeout + limits.GRACE_S, lambda: limits.reading_limit(problem, timeout)),
        "planning": (limits.deadline_s(planner, timeout), lambda: limits.planning_limit(planner, timeout, goal_text(goal))),
    })


def goal_text(goal: Iterable) -> str:
    text = " and ".join(str(g) for g in goal)
    return text if len(text) < 120 else text[:117] + "..."


def _stop_at_exit() -> None:
    if _SHARED._owner == os.getpid():
        _SHARED.stop()


atexit.register(_stop_at_exit)
