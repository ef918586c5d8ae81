"""Functions that return subtrees: the monitored action and the goal check (cf. py_trees.idioms).

Sequence "grasp(robot, robothand, cup, table)"
├── Selector "H holds"   Check pre | Sequence[Search, Check pre again] | Replan
├── Selector "do"        Execute   | Sequence[Search, Replan]
└── Selector "K holds"   Check post | Sequence[Search, Replan]
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import py_trees

from vexm_bt.bt.behaviours import Check, Execute, Replan, Search
from vexm_bt.planning.steps import Step

if TYPE_CHECKING:
    from vexm_bt.bt.plan_node import PlanNode

Sequence = py_trees.composites.Sequence
Selector = py_trees.composites.Selector


def monitored_action(owner: PlanNode, index: int, step: Step) -> py_trees.behaviour.Behaviour:
    """Pre-check (search and look again), execute, post-check (search, repair, retry)."""
    target = step.primal
    first_look = Check(f"pre {_atoms(step.pre)}", owner, index, "pre", step.pre, step.internal_pre)
    pre = Selector(
        "H holds",
        memory=True,
        children=[
            first_look,
            Sequence(
                "look again",
                memory=True,
                children=[
                    Search(f"search {target}", owner, target, pre=first_look),
                    Check(f"pre {_atoms(step.pre)}", owner, index, "pre", step.pre, step.internal_pre),
                ],
            ),
            Replan("pre repair", owner, index, step.pre, target),
        ],
    )
    do = Selector(
        "do",
        memory=True,
        children=[
            Execute(f"execute {step.name}", owner, step),
            search_then_repair(owner, index, step.pre + step.post, target, "execution"),
        ],
    )
    post = Selector(
        "K holds",
        memory=True,
        children=[
            Check(f"post {_atoms(step.post)}", owner, index, "post", step.post),
            search_then_repair(owner, index, step.post, target, "post"),
        ],
    )
    return Sequence(f"{step.kind.value} {step.name}", memory=True, children=[pre, do, post])


def goal_check(owner: PlanNode, index: int) -> py_trees.behaviour.Behaviour:
    """At the end of a plan: does its goal hold? If not, search, repair and retry."""
    goal = tuple(owner.goal)
    target = owner.plan.steps[-1].primal if owner.plan.steps else (goal[0].atom.args[-1] if goal and goal[0].atom.args else None)
    return Selector(
        "goal holds",
        memory=True,
        children=[
            Check(f"goal {_atoms(goal)}", owner, index, "goal", goal),
            search_then_repair(owner, index, goal, target, "goal"),
        ],
    )


def search_then_repair(owner: PlanNode, index: int, literals, target: str | None, phase: str) -> py_trees.behaviour.Behaviour:
    """Search for the target, then write what was seen and replan (the retry)."""
    children = [Search(f"search {target}", owner, target)] if target else []
    children.append(Replan(f"{phase} repair", owner, index, tuple(literals), target))
    return Sequence(f"recover {phase}", memory=True, children=children)


def _atoms(literals) -> str:
    text = " ".join(str(x) for x in literals)
    return text if len(text) <= 70 else text[:67] + "..."


class StandaloneOwner:
    """The plan context of a check or search written directly in a tree (no plan around it)."""

    def __init__(self, name: str):
        from vexm_bt.monitor import Monitor

        self.plan_id = 0  # numbered with its tree (plan_node.number_plans)
        self.monitor = Monitor(0)
        self.name = name
        self.repairs = 0
        self.step_repairs: dict[str, int] = {}

    def step_name(self, index: int) -> str:
        return self.name


def standalone_check(name: str, literals: tuple) -> py_trees.behaviour.Behaviour:
    return Check(name, StandaloneOwner(name), 0, "goal", literals)


def standalone_search(name: str, target: str) -> py_trees.behaviour.Behaviour:
    return Search(name, StandaloneOwner(name), target)
