"""A planning session: one domain and problem, read once, planned from any belief state.

The plan parser lives here too: a plan becomes steps with H(a), K(a), kind and primal
object, the states S, and the 0-1 transition matrix T with a failure state (paper Sec. V).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence
from pathlib import Path

import unified_planning.model as upm

from vexm_bt.atoms import Atom, Literal
from vexm_bt.errors import PlanningError, VexmError
from vexm_bt.monitor import initial_transition
from vexm_bt.planning import adl, limits, pddl, remote
from vexm_bt.planning.language import Language, load_language
from vexm_bt.planning.planner import DEFAULT_TIMEOUT_S
from vexm_bt.planning.steps import ActionKind, ParsedPlan, Step


def apply_effects(state: frozenset[Atom], effects: Iterable[Literal]) -> frozenset[Atom]:
    """PDDL semantics: deletes first, then adds (an atom both deleted and added stays)."""
    effects = list(effects)
    out = set(state) - {e.atom for e in effects if not e.positive}
    out |= {e.atom for e in effects if e.positive}
    return frozenset(out)


def holds(state: frozenset[Atom], literal: Literal) -> bool:
    if literal.atom.predicate == "=":
        return (literal.atom.args[0] == literal.atom.args[1]) == literal.positive
    return (literal.atom in state) == literal.positive


class PlanningSession:
    """Plans goals of one PDDL domain and problem from whatever the robot believes."""

    def __init__(
        self, domain: str | Path, problem: str | Path, planner: str = "fast-downward", timeout: float = DEFAULT_TIMEOUT_S
    ):
        self.domain_path, self.problem_path = Path(domain), Path(problem)
        self.planner, self.timeout = planner, timeout
        remote.start()  # the planner's child process imports meanwhile
        # reading a huge problem (parsing, the goal's grounding) is stopped at the planning time limit too
        with limits.within(timeout, lambda: limits.reading_limit(problem, timeout)):
            self.problem: upm.Problem = pddl.read_problem(domain, problem)
            self.actions = {a.name: a for a in self.problem.actions}
            self.fluents = {f.name: f for f in self.problem.fluents if f.type.is_bool_type()}
            self.language: Language = load_language(
                self.domain_path, set(self.fluents), {a.name: [f"?{p.name}" for p in a.parameters] for a in self.actions.values()},
                types={t.name for t in self.problem.user_types},
            )
            self.objects = {o.name: o for o in self.problem.all_objects}
            self.initial_state = pddl.initial_atoms(self.problem)
            self.goal = pddl.goal_literals(self.problem)
            # ADL actions need and change different atoms in different states: their steps are read in one
            self.adl_actions = frozenset(a.name for a in self.actions.values() if adl.is_adl_action(a))
            self._grounder = adl.Grounder(self.problem)
        self._step_cache: dict[tuple[str, tuple[str, ...]], Step] = {}
        self._state_steps: dict[tuple[str, tuple[str, ...], frozenset[Atom]], Step | None] = {}
        # A deterministic planner gives the same plan for the same goal and state: repairs
        # that return to a state seen before (a retried grasp) need no new planner call.
        self._plan_cache: dict[tuple, list[ParsedPlan]] = {}
        self.cache_plans = True

    # ------------------------------------------------------------ names and types

    def object_type(self, name: str) -> upm.Type:
        return self.objects[name].type

    def type_ancestors(self, typ: upm.Type) -> list[upm.Type]:
        out = [typ]
        while getattr(out[-1], "father", None) is not None:
            out.append(out[-1].father)
        return out

    def objects_of(self, typ: upm.Type) -> list[str]:
        return sorted(name for name, obj in self.objects.items() if typ in self.type_ancestors(obj.type))

    def check_literal(self, literal: Literal, source: str | None = None, line: int | None = None) -> None:
        """Refuse an atom over an unknown predicate or object, or with ill-typed arguments."""
        atom = literal.atom
        fluent = self.fluents.get(atom.predicate)
        if fluent is None:
            raise VexmError(
                f"unknown predicate {atom.predicate!r} in {literal}",
                source=source,
                line=line,
                fix=f"use one of {', '.join(sorted(self.fluents))}",
            )
        if len(atom.args) != fluent.arity:
            raise VexmError(
                f"{atom.predicate} takes {fluent.arity} arguments, {literal} has {len(atom.args)}",
                source=source,
                line=line,
                fix="give one object per parameter",
            )
        for arg, param in zip(atom.args, fluent.signature):
            if arg not in self.objects:
                raise VexmError(
                    f"unknown object {arg!r} in {literal}",
                    source=source,
                    line=line,
                    fix=f"use one of {', '.join(sorted(self.objects))}",
                )
            if param.type not in self.type_ancestors(self.objects[arg].type):
                raise VexmError(
                    f"{arg!r} is a {self.objects[arg].type}, {atom.predicate} wants a {param.type} there",
                    source=source,
                    line=line,
                    fix=f"use one of {', '.join(self.objects_of(param.type))}",
                )

    # ------------------------------------------------------------ steps

    def step(self, action: str, args: Sequence[str], state: frozenset[Atom] | None = None) -> Step:
        """The parsed step of a grounded action: H(a), K(a), kind and primal object.

        An ADL action's step is read in ``state``, the state it runs in (see adl.py).
        """
        if action in self.adl_actions:
            if state is None:
                raise VexmError(
                    f"action {action!r} needs and changes different atoms in different states (ADL)",
                    fix="reach it through a goal (a plan node), which knows the state it runs in",
                )
            step = self.in_state_of(action, tuple(args), state)
            if step is None:
                raise PlanningError(
                    f"{action}({', '.join(args)}) does not apply in the state the plan reaches",
                    fix="report it: the planner and the plan parser read the domain differently",
                )
            return step
        key = (action, tuple(args))
        if key not in self._step_cache:
            self._step_cache[key] = self._parse_step(action, tuple(args))
        return self._step_cache[key]

    def in_state_of(self, action: str, args: tuple[str, ...], state: frozenset[Atom]) -> Step | None:
        """The step of ``action(args)`` read in ``state``; None when its precondition does not hold there."""
        if action not in self.adl_actions:
            return self.step(action, args)
        key = (action, args, state)
        if key not in self._state_steps:
            self._state_steps[key] = self._parse_step(action, args, state)
        return self._state_steps[key]

    def in_state(self, step: Step, state: frozenset[Atom]) -> Step | None:
        """``step`` as it would be in ``state``: itself for STRIPS; None if it cannot run there."""
        if step.action not in self.adl_actions:
            return step
        return self.in_state_of(step.action, step.args, state)

    def _parse_step(self, action: str, args: tuple[str, ...], state: frozenset[Atom] | None = None) -> Step | None:
        if action not in self.actions:
            raise VexmError(f"unknown action {action!r}", fix=f"use one of {', '.join(sorted(self.actions))}")
        up_action = self.actions[action]
        if len(args) != len(up_action.parameters):
            raise VexmError(
                f"{action} takes {len(up_action.parameters)} arguments, got {len(args)}", fix="give one object per parameter"
            )
        for arg in args:
            if arg not in self.objects:
                raise VexmError(f"unknown object {arg!r} in {action}{args}", fix=f"use one of {', '.join(sorted(self.objects))}")
        if state is not None:
            pre, effects = self._grounder.ground(up_action, args, state)
            if pre is None:
                return None
        else:
            pre, effects = pddl.ground_action(up_action, args)
        # an atom both deleted and added stays true: K(a) says it holds
        added = {e.atom for e in effects if e.positive}
        effects = [e for e in effects if e.positive or e.atom not in added]
        info = self.language.action(action)
        sensed = self.language.is_sensed
        params = [f"?{p.name}" for p in up_action.parameters]
        primal = args[params.index(info.primal)] if info.primal else _most_mentioned(args, effects)
        return Step(
            action=action,
            args=args,
            kind=info.kind,
            primal=primal,
            pre=tuple(p for p in pre if p.atom.predicate != "=" and sensed(p.atom.predicate)),
            post=tuple(e for e in effects if sensed(e.atom.predicate)),
            internal_pre=tuple(p for p in pre if p.atom.predicate != "=" and not sensed(p.atom.predicate)),
            internal_effects=tuple(e for e in effects if not sensed(e.atom.predicate)),
            effects=tuple(effects),
        )

    def fault_literals(self, step: Step) -> tuple[Literal, ...]:
        """The language's flip outcome for this step, bound to its arguments."""
        info = self.language.action(step.action)
        binding = {f"?{p.name}": a for p, a in zip(self.actions[step.action].parameters, step.args)}
        return tuple(
            Literal(Atom(lit.atom.predicate, tuple(binding.get(a, a) for a in lit.atom.args)), lit.positive) for lit in info.fault
        )

    # ------------------------------------------------------------ planning

    def plan(self, goal: Sequence[Literal], state: frozenset[Atom] | None = None, planner: str | None = None) -> list[ParsedPlan]:
        """Plan ``goal`` from ``state``; in a language with supply actions, one plan per supply action.

        A plan with several supply actions is split after each of them (trailing egocentric
        actions stay with the last one); each part's goal is its supply action's sensed
        postconditions, the last part's the goal itself. That keeps the paper's rule of at
        most one supply action per plan, so recovery is circumscribed to one supply action.
        """
        state = self.initial_state if state is None else state
        for literal in goal:
            self.check_literal(literal)
        goal = tuple(goal)
        if all(holds(state, g) for g in goal):
            return [self._parsed(goal, [], state, planner or self.planner, 0.0)]
        key = (goal, state, planner or self.planner)
        if self.cache_plans and key in self._plan_cache:
            return self._plan_cache[key]
        # the goal's problem is built, grounded and searched in the planner's child process, killed at the time limit;
        # with ADL actions it compiles ADL away there first for a STRIPS-only planner
        actions, elapsed, used = remote.plan(self.domain_path, self.problem_path, goal, state, planner or self.planner,
                                             self.timeout, adl=bool(self.adl_actions))
        steps = self._steps_from(actions, state) if self.adl_actions else [self.step(name, args) for name, args in actions]
        parts = self._split(steps) if self.language.declared else [steps]
        plans: list[ParsedPlan] = []
        for i, part in enumerate(parts):
            part_goal = goal if i == len(parts) - 1 else tuple(part[-1].post) if part else goal
            plans.append(self._parsed(part_goal, part, state, used, elapsed if i == 0 else 0.0))
            state = plans[-1].states[-1]
        if self.cache_plans:
            self._plan_cache[key] = plans
        return plans

    def _steps_from(self, actions, state: frozenset[Atom]) -> list[Step]:
        """Each step read in the state the plan reaches before it."""
        steps = []
        for name, args in actions:
            steps.append(self.step(name, args, state))
            state = apply_effects(state, steps[-1].effects)
        return steps

    def plan_one(self, goal: Sequence[Literal], state: frozenset[Atom], planner: str | None = None) -> ParsedPlan:
        """Plan ``goal`` as one sequence (a repair: a fallen object must be picked up before it is placed)."""
        plans = self.plan(goal, state, planner)
        steps = [s for p in plans for s in p.steps]
        return self._parsed(goal, steps, state, plans[0].planner, sum(p.plan_s for p in plans))

    def _parsed(self, goal, steps: list[Step], state: frozenset[Atom], planner: str, elapsed: float) -> ParsedPlan:
        states = [state]
        for step in steps:
            states.append(apply_effects(states[-1], step.effects))
        return ParsedPlan(
            goal=tuple(goal),
            steps=steps,
            states=states,
            transition=initial_transition(len(steps)),
            planner=planner,
            plan_s=elapsed,
        )

    @staticmethod
    def _split(steps: list[Step]) -> list[list[Step]]:
        parts: list[list[Step]] = [[]]
        for step in steps:
            parts[-1].append(step)
            if step.kind is ActionKind.SUPPLY:
                parts.append([])
        if not parts[-1] and len(parts) > 1:
            parts.pop()
        elif len(parts) > 1 and not any(s.kind is ActionKind.SUPPLY for s in parts[-1]):
            parts[-2].extend(parts.pop())  # trailing egocentric actions join the last supply action
        return parts


def _most_mentioned(args: tuple[str, ...], effects: list[Literal]) -> str | None:
    """Without a language file: the argument the effects mention most (first on ties)."""
    if not args:
        return None
    counts = Counter(a for e in effects for a in e.atom.args if a in args)
    return max(args, key=lambda a: (counts[a], -args.index(a)))
