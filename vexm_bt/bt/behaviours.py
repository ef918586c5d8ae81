"""Leaf behaviours of a monitored action: check, execute, search, replan.

Lifecycle (py_trees): ``__init__`` keeps only what printing needs; ``setup(runtime=...)``
connects to the world; ``initialise`` starts a goal; ``update`` only polls;
``terminate`` cancels a goal that is preempted while RUNNING.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import py_trees
from py_trees.common import Status

from vexm_bt.atoms import Literal
from vexm_bt.drivers.goals import GoalHandle, GoalStatus, look_outcome
from vexm_bt.errors import PlanningError
from vexm_bt.monitor import condition_loss
from vexm_bt.planning.vocabulary import PLACE_PREDICATES

if TYPE_CHECKING:
    from vexm_bt.bt.plan_node import PlanNode
    from vexm_bt.planning.steps import Step
    from vexm_bt.runtime import Runtime


class RuntimeBehaviour(py_trees.behaviour.Behaviour):
    """A behaviour that needs the runtime; it fails early in setup without one."""

    runtime: Runtime

    def setup(self, **kwargs) -> None:
        runtime = kwargs.get("runtime")
        if runtime is None:
            raise RuntimeError(f"{self.name}: setup() needs runtime=...")
        self.runtime = runtime


class Check(RuntimeBehaviour):
    """Look at a condition: H(a) before, K(a) after, or the plan's goal at the end."""

    def __init__(
        self,
        name: str,
        owner: PlanNode,
        index: int,
        phase: str,
        literals: tuple[Literal, ...],
        internal: tuple[Literal, ...] = (),
    ):
        super().__init__(name)
        self.owner, self.index, self.phase = owner, index, phase
        self.literals, self.internal = literals, internal
        self.monitor = owner.monitor  # the monitor of the plan version this check belongs to
        # computed once: a check runs every time its action is tried
        self._atoms = [lit.atom for lit in literals]
        self._negated = [not lit.positive for lit in literals]
        self._expected = [lit.positive for lit in literals]
        self._texts = [str(lit) for lit in literals]
        self._monitor_phase = "post" if phase == "goal" else phase
        self.failing: tuple[Literal, ...] = ()  # the literals read below the threshold at the last answer

    _look: GoalHandle | None = None

    def initialise(self) -> None:
        # a world that must look first (turn the head, wait for a fresh view) returns a goal: RUNNING till it ends
        self._look = self.runtime.world.look(self._atoms, self._expected) if self._atoms else None

    def update(self) -> Status:
        rt = self.runtime
        look = self._look
        looked_s = 0.0  # how long the look ran where it answered the check itself (a robot's vision check in its thread)
        if look is not None:
            if look.poll() is GoalStatus.RUNNING:
                self.feedback_message = f"looking: {look.name}"
                return Status.RUNNING
            looked_s = getattr(look, "elapsed_s", 0.0)
            self._look = None  # done (or it could not look: the answer is what is seen as it is)
        rt.stats["checks"] += 1
        started = time.perf_counter()
        probabilities = rt.world.check(self._atoms, self._expected) if self._atoms else []
        sense_s = time.perf_counter() - started + looked_s
        loss = condition_loss(probabilities, self._negated)
        row = self.monitor.update(self.index, self._monitor_phase, loss)
        search = self.monitor.search_needed(self.index, self._monitor_phase)
        threshold = rt.budgets.threshold
        failing = [
            (lit, p) for lit, neg, p in zip(self.literals, self._negated, probabilities) if (1.0 - p if neg else p) < threshold
        ]
        if self.internal:
            failing += [(lit, 0.0) for lit in self.internal if (lit.atom in rt.belief) != lit.positive]
        self.failing = tuple(lit for lit, _ in failing)
        ok = not failing and not search
        event = {
            "plan": self.owner.plan_id,
            "step": self.owner.step_name(self.index),
            "phase": self.phase,
            "atoms": dict(zip(self._texts, probabilities)),
            "loss": loss,
            "tau_next": float(row[self.monitor.next_index(self.index)]),
            "tau_fail": float(row[-1]),
            "holds": ok,
            "sense_s": round(sense_s, 5),  # time the world took to answer: the report's time per check
            **rt.world.check_notes(),
        }
        truth = getattr(rt.world, "ground_truth", None)
        if self.phase in ("goal", "post") and truth is not None:
            # where the world knows the truth (the simulator), whether the goal or the action's effects really hold:
            # a goal read as holding from pixels may not, an action may fail with no fault injected (the report's
            # true success and its monitor quality against the truth; nothing here acts on it)
            state = truth([lit.atom for lit in self.literals])
            event["truth"] = all((lit.atom in state) == lit.positive for lit in self.literals)
        rt.view.check, rt.view.T_row = event, row
        if ok:
            rt.apply_literals(self.literals)  # what was seen to hold (or not) enters the belief
            if self.phase != "pre":
                self.owner.repairs = 0  # the action (or the plan) succeeded: the retry budget resets
            self.feedback_message = f"{len(self.literals)} hold, loss {loss:.2f}"
            rt.log.event("check", **event)
            return Status.SUCCESS
        rt.stats["failures_detected"] += 1  # which faults it detected is read from the log (fault_tally.score_faults)
        rt.log.event("check", **event)
        if failing:
            lit, p = failing[0]
            shown = p if lit.positive else 1.0 - p
            self.feedback_message = f"{lit} p={shown:.2f} < {threshold}"
        else:
            self.feedback_message = f"tau(fail)={row[-1]:.2f} > tau(next): loss {loss:.2f}"
        return Status.FAILURE

    def terminate(self, new_status: Status) -> None:
        if new_status is Status.INVALID and self._look is not None and not self._look.status.done:
            self._look.cancel()
        if new_status is Status.INVALID:
            self._look = None


class Execute(RuntimeBehaviour):
    """Run one grounded action through the world's drivers; RUNNING while it is durable."""

    def __init__(self, name: str, owner: PlanNode, step: Step):
        super().__init__(name)
        self.owner, self.step = owner, step
        self.handle: GoalHandle | None = None

    def initialise(self) -> None:
        self.handle = self.runtime.world.start(self.step)
        self.runtime.view.step = self.step.name
        self.runtime.log.event("action_start", plan=self.owner.plan_id, step=self.step.name, kind=self.step.kind.value)

    def update(self) -> Status:
        status = self.handle.poll()
        if status is GoalStatus.RUNNING:
            self.feedback_message = f"running {self.step.name}"
            return Status.RUNNING
        rt = self.runtime
        rt.stats["actions_executed"] += 1
        rt.collect_faults(self.owner.plan_id)
        rt.log.event("action_end", plan=self.owner.plan_id, step=self.step.name, status=status.value, reason=self.handle.reason)
        if status is GoalStatus.SUCCEEDED:
            rt.apply_literals(self.step.internal_effects)  # bookkeeping is applied, sensed effects are checked
            self.feedback_message = "done"
            return Status.SUCCESS
        self.feedback_message = self.handle.reason or status.value
        return Status.FAILURE

    def terminate(self, new_status: Status) -> None:
        if new_status is Status.INVALID and self.handle is not None and not self.handle.status.done:
            self.handle.cancel()
            self.runtime.log.event("action_cancelled", plan=self.owner.plan_id, step=self.step.name)
        if new_status is Status.INVALID:
            self.handle = None


class Search(RuntimeBehaviour):
    """Visual search for an object: one search step per tick, within a budget."""

    def __init__(self, name: str, owner: PlanNode, target: str, pre: Check | None = None):
        super().__init__(name)
        self.owner, self.target = owner, target
        self.pre = pre  # the pre-check this search looks again for (a refocus, see World.search), or None
        self.handle = None

    def _refocus(self) -> bool:
        # where the robot stands as the step needs (none of its place literals failed), the search keeps it there
        return self.pre is not None and not any(
            lit.atom.predicate in PLACE_PREDICATES and lit.atom.args[:1] == ("robot",) for lit in self.pre.failing)

    def initialise(self) -> None:
        rt = self.runtime
        rt.stats["searches"] += 1
        self.handle = rt.world.search(self.target, rt.budgets.search_steps, refocus=self._refocus())
        rt.log.event(
            "search_start",
            plan=self.owner.plan_id,
            target=self.target,
            budget=rt.budgets.search_steps,
            policy=self.handle.policy,
        )

    def update(self) -> Status:
        handle = self.handle
        status = handle.poll()
        self.feedback_message = handle.feedback
        step = {"target": self.target, "step": handle.steps, "action": handle.last_action, "p": round(handle.target_probability, 4)}
        self.runtime.view.search = {"policy": handle.policy, "budget": handle.budget, **step}
        self.runtime.log.event("search_step", **step)
        if status is GoalStatus.RUNNING:
            return Status.RUNNING
        self.runtime.view.search = None  # the view shows a search only while it runs
        found = status is GoalStatus.SUCCEEDED
        if found:
            self.runtime.perceived[self.target] = dict(handle.perceived)
        self.runtime.log.event("search_end", target=self.target, found=found, steps=handle.steps, reason=handle.reason)
        return Status.SUCCESS if found else Status.FAILURE

    def terminate(self, new_status: Status) -> None:
        if new_status is Status.INVALID and self.handle is not None and not self.handle.status.done:
            self.handle.cancel()
            self.runtime.view.search = None
        if new_status is Status.INVALID:
            self.handle = None


class Replan(RuntimeBehaviour):
    """Repair: write what was seen into the belief, replan, ask the plan to splice; then fail.

    It fails on purpose: the failure unwinds the monitored action, and the plan node splices
    the new steps in its place (a retry). Without a new plan it fails for good.
    """

    def __init__(self, name: str, owner: PlanNode, index: int, literals: tuple[Literal, ...], target: str | None):
        super().__init__(name)
        self.owner, self.index, self.literals, self.target = owner, index, literals, target
        self._look: GoalHandle | None = None
        self._about: list[str] = []  # the objects this repair looks at (_names), fixed when it starts

    def _spent(self) -> bool:
        # two bounds: repairs in a row, and repairs of one step in all (a repair whose first step succeeds
        # resets the first; the second ends a loop of "recovery succeeds, the same step fails again")
        rt, owner = self.runtime, self.owner
        return owner.repairs >= rt.budgets.retries or owner.step_repairs.get(owner.step_name(self.index), 0) >= rt.budgets.retries

    def _names(self) -> list[str]:
        """The objects the repair looks at: the failed literals' and the target, and what the belief relates to them
        (the first of a sensed pair whose second is one: a hammer believed on the floor is what an approach to the
        floor went for; where the robot then saw it on the shelf, not the floor, the repair must say so, or the same
        approach is planned again until the retries run out)."""
        names = {a for lit in self.literals for a in lit.atom.args}
        if self.target:
            names.add(self.target)
        sensed = self.runtime.session.language.is_sensed
        names |= {a.args[0] for a in self.runtime.belief if len(a.args) == 2 and a.args[1] in names and sensed(a.predicate)}
        return sorted(names)

    def initialise(self) -> None:
        # a world whose looks take device time (a robot's camera and head) looks in a goal: RUNNING till it ends
        self._about = self._names()
        self._look = None if self._spent() else self.runtime.world.look_about(self._about, [lit.atom for lit in self.literals])

    def update(self) -> Status:
        rt, owner = self.runtime, self.owner
        look = self._look
        if look is not None and look.poll() is GoalStatus.RUNNING:
            self.feedback_message = f"looking: {look.name}"
            return Status.RUNNING
        step = owner.step_name(self.index)
        if self._spent():
            again = owner.repairs < rt.budgets.retries
            self.feedback_message = (f"retry budget of {rt.budgets.retries} spent" +
                                     (f" on {step} (it failed again after each repair)" if again else ""))
            rt.log.event("repair", plan=owner.plan_id, step=step, ok=False, reason=self.feedback_message)
            return Status.FAILURE
        owner.step_repairs[step] = owner.step_repairs.get(step, 0) + 1
        self._look = None
        changed = self._write_perception(look)
        try:
            owner.request_replan(reason=f"{self.phase_word()} of {step} failed")
        except PlanningError as exc:
            self.feedback_message = exc.message
            # what the robot now believes is why no plan exists: the log says what the repair changed
            rt.log.event("repair", plan=owner.plan_id, step=step, ok=False, reason=exc.message, changed=changed)
            return Status.FAILURE
        rt.log.event("repair", plan=owner.plan_id, step=step, ok=True, changed=changed)
        self.feedback_message = f"replanned: {len(owner.pending.steps)} steps"
        return Status.FAILURE

    def phase_word(self) -> str:
        return self.name.split(" ")[0]

    def terminate(self, new_status: Status) -> None:
        if new_status is Status.INVALID and self._look is not None and not self._look.status.done:
            self._look.cancel()
        if new_status is Status.INVALID:
            self._look = None

    def _write_perception(self, look: GoalHandle | None = None) -> list[str]:
        """Replace what the belief says about the seen objects by what was seen (by ``look``, where it looked)."""
        rt = self.runtime
        names = set(self._about)
        atoms = [lit.atom for lit in self.literals]
        looked = look_outcome(look) if look is not None else None
        if looked is not None:
            perceived, values = looked
        else:
            perceived, values = rt.world.perceive_about(self._about), rt.world.sense(atoms)
        seen = dict(perceived)
        seen.update(rt.perceived.pop(self.target, {}) if self.target else {})
        untold = rt.world.untold(atoms)
        seen.update((a, v) for a, v in zip(atoms, values) if a not in untold)
        sensed = rt.session.language.is_sensed
        before = set(rt.belief)
        left_out = 0.0 if rt.world.perceives_all else None  # see World.perceives_all
        for atom in list(rt.belief):
            p = seen.get(atom, left_out)
            if sensed(atom.predicate) and any(n in atom.args for n in names) and p is not None and p < rt.budgets.threshold:
                rt.belief.discard(atom)
        rt.belief.update(a for a, p in seen.items() if p >= rt.budgets.threshold)
        return [f"+{a}" for a in sorted(rt.belief - before)] + [f"-{a}" for a in sorted(before - rt.belief)]
