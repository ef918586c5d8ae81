"""The planner's child process: it reads the PDDL, builds each goal's problem and plans, where the parent can kill it.

``python -m vexm_bt.planning.worker FD`` answers requests on the socket FD, one at a time, until the
parent closes it or dies; remote.py is the parent's side. A request
``("plan", domain, problem, goal, state, planner, timeout, adl)`` plans the literals ``goal`` from
the atoms ``state`` (the pair is read once and kept); the reply is ``("ok", (actions, seconds,
planner used))``, ``("error", VexmError)`` or ``("crash", traceback text)``. Reading a pair first
is told by ``("phase", "reading")`` before and ``("phase", "planning")`` after: each has its limit.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
import traceback
from collections import OrderedDict
from collections.abc import Sequence
from multiprocessing.connection import Connection

KEEP = 8  # problems kept read, the least recently planned dropped first


def main(fd: int) -> None:
    conn = Connection(fd)
    _die_with_parent(os.getppid())
    from vexm_bt.errors import VexmError  # the heavy imports come after the watchdog is up

    handlers = _Handlers(lambda phase: conn.send(("phase", phase)))
    conn.send(("ready", os.getpid()))
    while True:
        try:
            request = conn.recv()
        except (EOFError, OSError):
            return
        try:
            reply = ("ok", getattr(handlers, request[0])(*request[1:]))
        except VexmError as exc:
            reply = ("error", exc)
        except Exception:
            reply = ("crash", traceback.format_exc())
        conn.send(reply)


class _Handlers:
    """The requests' handlers; ``phase(name)`` tells the parent what the time goes to now."""

    def __init__(self, phase):
        from vexm_bt.planning import compile_adl, pddl, planner

        self._phase = phase
        self._read, self._solve, self._solve_adl = pddl.read_problem, planner.solve_with_fallback, compile_adl.solve
        self._problems: OrderedDict[tuple, _Problem] = OrderedDict()

    def plan(self, domain: str, problem: str, goal, state, planner: str, timeout: float, adl: bool):
        solve = self._solve_adl if adl else self._solve
        return solve(self._problem(domain, problem).for_goal(goal, state), planner, timeout)

    def _problem(self, domain: str, problem: str) -> _Problem:
        key = (domain, problem, _stamp(domain), _stamp(problem))  # an edited file is read again
        if key not in self._problems:
            self._phase("reading")
            self._problems[key] = _Problem(self._read(domain, problem))
            self._phase("planning")
            while len(self._problems) > KEEP:
                self._problems.popitem(last=False)
        self._problems.move_to_end(key)
        return self._problems[key]


class _Problem:
    """A problem read once; each goal's problem is a copy with the state as its init."""

    def __init__(self, problem):
        self.problem = problem
        self.fluents = {f.name: f for f in problem.fluents if f.type.is_bool_type()}
        self.objects = {o.name: o for o in problem.all_objects}

    def for_goal(self, goal: Sequence, state: Sequence):
        from unified_planning.shortcuts import Not

        problem = self.problem.clone()
        problem.clear_goals()
        for fluent_exp, value in self.problem.explicit_initial_values.items():
            if fluent_exp.fluent().type.is_bool_type() and value.is_true():
                problem.set_initial_value(fluent_exp, False)
        for atom in state:
            problem.set_initial_value(self._fluent_exp(atom), True)
        for literal in goal:
            exp = self._fluent_exp(literal.atom)
            problem.add_goal(exp if literal.positive else Not(exp))
        return problem

    def _fluent_exp(self, atom):
        return self.fluents[atom.predicate](*(self.objects[a] for a in atom.args))


def _stamp(path: str) -> tuple[int, int] | None:
    try:
        stat = os.stat(path)
    except OSError:
        return None  # the reader says what is wrong with it
    return stat.st_mtime_ns, stat.st_size


def _die_with_parent(parent: int) -> None:
    """A parent gone without a word (SIGKILL) must not leave a planner running: kill this process group."""

    def watch():
        while os.getppid() == parent:
            time.sleep(0.5)
        if os.getpgid(0) == os.getpid():  # our own group (remote.py starts a new session): Fast Downward goes too
            os.killpg(0, signal.SIGKILL)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


if __name__ == "__main__":
    main(int(sys.argv[1]))
