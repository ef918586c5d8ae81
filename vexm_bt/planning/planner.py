"""Solve a unified-planning problem with a named planner and a timeout."""

from __future__ import annotations

import concurrent.futures
import time
import warnings

import unified_planning.model as upm
from unified_planning.engines import PlanGenerationResultStatus as Status
from unified_planning.shortcuts import OneshotPlanner

from vexm_bt.errors import PlanningError

PLANNERS = ("fast-downward", "pyperplan")  # the preference order: Fast Downward first
DEFAULT_TIMEOUT_S = 30.0

_SOLVED = {Status.SOLVED_SATISFICING, Status.SOLVED_OPTIMALLY}
_UNSOLVABLE = {Status.UNSOLVABLE_PROVEN, Status.UNSOLVABLE_INCOMPLETELY}


def solve(problem: upm.Problem, planner: str = "fast-downward", timeout: float = DEFAULT_TIMEOUT_S) -> tuple[list[tuple[str, tuple[str, ...]]], float]:
    """Plan; returns the grounded actions as (name, args) and the planning time in seconds."""
    if planner not in PLANNERS:
        raise PlanningError(f"unknown planner {planner!r}", fix=f"choose one of {', '.join(PLANNERS)}")
    start = time.perf_counter()
    if planner == "pyperplan":
        result = _solve_in_thread(problem, planner, timeout)  # pyperplan ignores timeouts itself
    else:
        result = _solve(problem, planner, timeout)
    elapsed = time.perf_counter() - start
    if result.status in _SOLVED:
        plan = [(ai.action.name, tuple(str(p) for p in ai.actual_parameters)) for ai in result.plan.actions]
        return plan, elapsed
    if result.status in _UNSOLVABLE:
        raise PlanningError(f"no plan reaches the goal {_goal_text(problem)} from this state ({planner})",
                            fix="check the goal's objects and the initial state")
    if result.status is Status.TIMEOUT:
        raise PlanningError(f"{planner} found no plan within {timeout:g} s for {_goal_text(problem)}",
                            fix="raise --plan-timeout or simplify the goal")
    raise PlanningError(f"{planner} gave up ({result.status.name.lower()}) on {_goal_text(problem)}",
                        fix="try the other planner with --planner")


def _solve(problem: upm.Problem, planner: str, timeout: float):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            with OneshotPlanner(name=planner) as engine:
                return engine.solve(problem, timeout=timeout)
        except Exception as exc:  # engine refuses the problem kind, or its process died
            raise PlanningError(f"{planner} could not run on this problem: {' '.join(str(exc).split())[:200]}",
                                fix="use the other planner with --planner, or simpler PDDL") from None


def _solve_in_thread(problem: upm.Problem, planner: str, timeout: float):
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=1)
    future = pool.submit(_solve, problem, planner, timeout)
    try:
        return future.result(timeout=timeout)
    except concurrent.futures.TimeoutError:
        raise PlanningError(f"{planner} found no plan within {timeout:g} s for {_goal_text(problem)}",
                            fix="raise --plan-timeout or use fast-downward") from None
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


def _goal_text(problem: upm.Problem) -> str:
    text = " and ".join(str(g) for g in problem.goals)
    return text if len(text) < 120 else text[:117] + "..."
