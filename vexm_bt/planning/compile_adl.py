"""Plan an ADL problem with a planner that reads less (pyperplan: STRIPS only).

Fast Downward reads ADL itself. For a planner that does not, unified-planning's compilers remove
quantifiers, conditional effects, disjunctions and negative conditions, and each action of the
plan is mapped back to the original domain's action: the tree, the checks and the log show the
user's actions, and H and K are read from the original formulas (``adl.py``).
"""

from __future__ import annotations

import time
import warnings

import unified_planning.model as upm
from unified_planning.engines import CompilationKind
from unified_planning.environment import get_environment
from unified_planning.plans import ActionInstance
from unified_planning.shortcuts import Compiler

from vexm_bt.errors import PlanningError
from vexm_bt.planning.planner import solve_with_fallback

# in this order: removing quantifiers yields conditional effects and disjunctions the next ones remove
_REMOVERS = (
    (frozenset({"EXISTENTIAL_CONDITIONS", "UNIVERSAL_CONDITIONS", "FORALL_EFFECTS"}), CompilationKind.QUANTIFIERS_REMOVING),
    (frozenset({"CONDITIONAL_EFFECTS"}), CompilationKind.CONDITIONAL_EFFECTS_REMOVING),
    (frozenset({"DISJUNCTIVE_CONDITIONS"}), CompilationKind.DISJUNCTIVE_CONDITIONS_REMOVING),
    (frozenset({"NEGATIVE_CONDITIONS"}), CompilationKind.NEGATIVE_CONDITIONS_REMOVING),
)

Plan = list[tuple[str, tuple[str, ...]]]


def solve(problem: upm.Problem, planner: str, timeout: float) -> tuple[Plan, float, str]:
    """Like ``solve_with_fallback``, compiling first when ``planner`` cannot read the problem."""
    if _reads(planner, problem):
        return solve_with_fallback(problem, planner, timeout)
    started = time.perf_counter()
    compiled, back = compile_for(problem, planner)
    spent = time.perf_counter() - started
    actions, elapsed, used = solve_with_fallback(compiled, planner, max(timeout - spent, 1.0))
    return [back(name, args) for name, args in actions], elapsed + spent, used


def compile_for(problem: upm.Problem, planner: str):
    """The problem with what ``planner`` cannot read compiled away, and the map back to its actions."""
    maps = []
    current = problem
    for features, kind in _REMOVERS:
        if not features & set(current.kind.features) or _reads(planner, current):
            continue
        try:
            with warnings.catch_warnings(), Compiler(problem_kind=current.kind, compilation_kind=kind) as compiler:
                warnings.simplefilter("ignore")
                result = compiler.compile(current, kind)
        except Exception as exc:  # no compiler for this kind, or it refused the problem
            raise PlanningError(
                f"cannot compile {kind.name.lower()} away for {planner}: {' '.join(str(exc).split())[:160]}",
                fix="use --planner fast-downward, which reads ADL itself",
            ) from None
        current = result.problem
        maps.append(result.map_back_action_instance)

    def back(name: str, args: tuple[str, ...]) -> tuple[str, tuple[str, ...]]:
        instance = ActionInstance(current.action(name), tuple(current.object(a) for a in args))
        for map_back in reversed(maps):
            instance = map_back(instance)
        return instance.action.name, tuple(str(p) for p in instance.actual_parameters)

    return current, back


def _reads(planner: str, problem: upm.Problem) -> bool:
    try:
        engine = get_environment().factory.engine(planner)
    except Exception:  # an unknown planner: let the solver say so in its own words
        return True
    return engine.supports(problem.kind)
