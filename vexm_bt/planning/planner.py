"""Solve a unified-planning problem with a named planner and a timeout.

This runs in the planner's child process (worker.py), which the parent kills at the deadline: a
planner that overruns its timeout (pyperplan ignores it) is stopped there, not here.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import time
import warnings

import unified_planning.model as upm
from unified_planning.engines import PlanGenerationResultStatus as Status
from unified_planning.shortcuts import OneshotPlanner

from vexm_bt.errors import PlanningError
from vexm_bt.planning.limits import planning_limit

PLANNERS = ("fast-downward", "pyperplan")  # the preference order: Fast Downward first
DEFAULT_TIMEOUT_S = 30.0


class EngineCrash(PlanningError):
    """The engine itself failed (internal error, refused the problem): another planner may do."""


_SOLVED = {Status.SOLVED_SATISFICING, Status.SOLVED_OPTIMALLY}
_UNSOLVABLE = {Status.UNSOLVABLE_PROVEN, Status.UNSOLVABLE_INCOMPLETELY}


def solve_with_fallback(
    problem: upm.Problem, planner: str = "fast-downward", timeout: float = DEFAULT_TIMEOUT_S
) -> tuple[list[tuple[str, tuple[str, ...]]], float, str]:
    """Like :func:`solve`, but an engine crash (not a proven dead end, not a timeout) tries the other planner.

    Returns the plan, the time and the name of the planner that produced it.
    """
    try:
        plan, elapsed = solve(problem, planner, timeout)
        return plan, elapsed, planner
    except EngineCrash as crash:
        other = next(p for p in PLANNERS if p != planner)
        try:
            plan, elapsed = solve(problem, other, timeout)
        except EngineCrash:
            raise PlanningError(crash.message, fix=crash.fix) from None
        return plan, elapsed, other


def solve(
    problem: upm.Problem, planner: str = "fast-downward", timeout: float = DEFAULT_TIMEOUT_S
) -> tuple[list[tuple[str, tuple[str, ...]]], float]:
    """Plan; returns the grounded actions as (name, args) and the planning time in seconds."""
    if planner not in PLANNERS:
        raise PlanningError(f"unknown planner {planner!r}", fix=f"choose one of {', '.join(PLANNERS)}")
    start = time.perf_counter()
    result = _solve(problem, planner, timeout)
    elapsed = time.perf_counter() - start
    if result.status in _SOLVED:
        plan = [(ai.action.name, tuple(str(p) for p in ai.actual_parameters)) for ai in result.plan.actions]
        return plan, elapsed
    if result.status in _UNSOLVABLE:
        raise PlanningError(
            f"no plan reaches the goal {_goal_text(problem)} from this state ({planner})",
            fix="check the goal's objects and the initial state",
        )
    if result.status is Status.TIMEOUT:
        raise planning_limit(planner, timeout, _goal_text(problem))
    raise PlanningError(
        f"{planner} gave up ({result.status.name.lower()}) on {_goal_text(problem)}", fix="try the other planner with --planner"
    )


def _solve(problem: upm.Problem, planner: str, timeout: float):
    with warnings.catch_warnings(), _private_cwd() if planner == "fast-downward" else contextlib.nullcontext():
        warnings.simplefilter("ignore")
        try:
            with OneshotPlanner(name=planner) as engine:
                return engine.solve(problem, timeout=timeout)
        except Exception as exc:  # engine refuses the problem kind, or its process died
            raise EngineCrash(
                f"{planner} could not run on this problem: {' '.join(str(exc).split())[:200]}",
                fix="use the other planner with --planner, or simpler PDDL",
            ) from None


@contextlib.contextmanager
def _private_cwd():
    """Fast Downward's driver writes output.sas into the working directory: two planners
    running in one folder (parallel tests, experiment workers) would read each other's."""
    before = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="vexm-plan-") as folder:
        os.chdir(folder)
        try:
            yield
        finally:
            os.chdir(before)


def _goal_text(problem: upm.Problem) -> str:
    text = " and ".join(str(g) for g in problem.goals)
    return text if len(text) < 120 else text[:117] + "..."
