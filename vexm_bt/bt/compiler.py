"""Compile goals into a task tree: one plan node per plan, planned in order at load time."""

from __future__ import annotations

from collections.abc import Sequence

import py_trees

from vexm_bt.atoms import Atom, Literal
from vexm_bt.bt.plan_node import PlanNode
from vexm_bt.planning.session import PlanningSession


def compile_goals(
    session: PlanningSession,
    goals: Sequence[Sequence[Literal]],
    state: frozenset[Atom] | None = None,
    name: str = "task",
    planner: str | None = None,
) -> tuple[py_trees.composites.Sequence, frozenset[Atom]]:
    """Plan each goal from the state the previous plans lead to; returns the tree and that final state."""
    state = session.initial_state if state is None else state
    nodes = []
    for goal in goals:
        for plan in session.plan(goal, state, planner):
            nodes.append(PlanNode(plan))
            state = plan.states[-1]
    return py_trees.composites.Sequence(name, memory=True, children=nodes), state
