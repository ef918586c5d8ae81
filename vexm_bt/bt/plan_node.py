"""The plan node: a sequence of monitored actions that can splice a repaired plan into itself."""

from __future__ import annotations

from typing import TYPE_CHECKING

import py_trees
from py_trees.common import Status

from vexm_bt.errors import PlanningError
from vexm_bt.monitor import Monitor
from vexm_bt.planning.session import apply_effects, holds
from vexm_bt.planning.steps import ParsedPlan

if TYPE_CHECKING:
    from vexm_bt.runtime import Runtime

def number_plans(root: py_trees.behaviour.Behaviour) -> None:
    """Number a tree's plans 0, 1, ... in the order they run (depth first), a check or search written in the tree
    outside any plan counting as one: the ids its log uses, the same for the same tree in any process (an
    experiment's episodes log what a fresh ``vexm run`` would)."""
    owners: dict[int, object] = {}  # by identity, in first-met order
    for node in root.iterate():  # children before their parent: a plan node's own checks are met before it
        if isinstance(node, PlanNode):
            owners.setdefault(id(node), node)
        elif (owner := getattr(node, "owner", None)) is not None and not isinstance(owner, PlanNode):
            owners.setdefault(id(owner), owner)  # a standalone check's or search's plan context
    for plan_id, owner in enumerate(owners.values()):
        owner.plan_id = plan_id


class PlanNode(py_trees.composites.Sequence):
    """One plan of a task: its steps as monitored actions, then a check of its goal.

    When a monitored action fails after a repair asked for a new plan, the remaining
    children are replaced by the new plan's subtrees and the node keeps RUNNING: that is
    the retry. ``repairs`` counts repairs in a row; it resets when an action succeeds.
    ``step_repairs`` counts the repairs of each step; it does not reset, so a step that fails
    again after every successful recovery stops the plan after the same budget.
    """

    def __init__(self, plan: ParsedPlan, label: str | None = None):
        super().__init__(name=label or "plan " + " ".join(str(g) for g in plan.goal), memory=True)
        self.plan_id = 0  # numbered with its tree (number_plans)
        self.goal = plan.goal
        self.runtime: Runtime | None = None
        self.repairs = 0
        self.step_repairs: dict[str, int] = {}  # repairs per step name, never reset while the plan runs
        self.pending: ParsedPlan | None = None
        self.add_children(self._install(plan))

    # ------------------------------------------------------------ building

    def _install(self, plan: ParsedPlan) -> list[py_trees.behaviour.Behaviour]:
        from vexm_bt.bt import idioms  # idioms builds subtrees that point back at this node

        self.plan = plan
        self.monitor = Monitor(len(plan.steps))
        children = [idioms.monitored_action(self, t, step) for t, step in enumerate(plan.steps)]
        # last, and only its check can succeed: a goal check that holds is the log's mark of this plan's success
        children.append(idioms.goal_check(self, len(plan.steps)))
        return children

    def step_name(self, index: int) -> str:
        steps = self.plan.steps
        return steps[index].name if index < len(steps) else "goal"

    def setup(self, **kwargs) -> None:
        self.runtime = kwargs.get("runtime")

    # ------------------------------------------------------------ repair

    def request_replan(self, reason: str) -> None:
        """Plan the goal again from the belief; the splice happens when the failure reaches us."""
        rt = self.runtime
        plan = rt.session.plan_one(self.goal, frozenset(rt.belief))
        rt.stats["replans"] += 1
        self.repairs += 1
        self.pending = plan
        rt.log.event(
            "replan",
            plan=self.plan_id,
            goal=[str(g) for g in self.goal],
            reason=reason,
            steps=[s.name for s in plan.steps],
            primals=[s.primal for s in plan.steps],
            planner=plan.planner,
            plan_s=round(plan.plan_s, 4),
        )

    def _splice(self, keep: int) -> None:
        """Replace the children from ``keep`` on with the pending plan's subtrees."""
        for child in list(self.children[keep:]):
            self.remove_child(child)
        for child in self._install(self.pending):
            self.add_child(child)
            if self.runtime is not None:
                _setup_tree(child, self.runtime)
        self.pending = None
        self.current_child = self.children[keep]

    def _still_valid(self) -> bool:
        """Does the compiled plan still run from what the robot now believes?"""
        state = frozenset(self.runtime.belief)
        if state == self.plan.states[0]:
            return True  # planned from exactly this belief
        for step in self.plan.steps:
            if not all(holds(state, p) for p in step.pre + step.internal_pre):
                return False
            here = self.runtime.session.in_state(step, state)
            if here is not step and here != step:
                return False  # an ADL step would need or change other atoms from here than its checks say
            state = apply_effects(state, step.effects)
        return all(holds(state, g) for g in self.goal)

    # ------------------------------------------------------------ ticking

    def tick(self):
        if self.status is not Status.RUNNING and self.runtime is not None:
            self.repairs = 0
            self.step_repairs = {}
            if not self._still_valid():
                try:
                    self.request_replan(reason="the belief changed since compile time")
                except PlanningError as exc:  # the goal is out of reach from here: the plan fails, the run goes on
                    self.feedback_message = exc.message
                    self.runtime.log.event("repair", plan=self.plan_id, step=self.step_name(0), ok=False, reason=exc.message)
                    self.stop(Status.FAILURE)
                    yield self
                    return
                self._splice(0)
        yield from super().tick()

    def stop(self, new_status: Status = Status.INVALID) -> None:
        """A failure with a repaired plan waiting is not the end: splice it in and keep running."""
        if new_status is Status.FAILURE and self.pending is not None:
            keep = self.children.index(self.current_child) if self.current_child in self.children else len(self.children)
            super().stop(new_status)
            self._splice(keep)
            self.status = Status.RUNNING  # the parent reads this right after: the retry goes on
            self.feedback_message = f"retry: spliced {len(self.plan.steps)} steps"
            return
        super().stop(new_status)


def _setup_tree(root: py_trees.behaviour.Behaviour, runtime) -> None:
    for node in root.iterate():
        node.setup(runtime=runtime)
