"""ADL actions read in a state: what a step needs there (H) and what it changes there (K).

A STRIPS action needs and changes the same atoms wherever it runs. An ADL action does not, so
its formulas are evaluated in the state the step runs in:

- a conditional effect adds or deletes only when its condition holds in that state (PDDL reads
  conditions before the action);
- a quantifier is grounded over the problem's objects of the variable's type;
- a disjunction (an existential, an implication) is checked by the literals of its first part
  that holds in that state: its witness. Those literals make the formula true in any state, so a
  check that they hold is sound, and it is a conjunction the monitor's eq. 5 reads as it is.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Iterator

import unified_planning.model as upm

from vexm_bt.atoms import Atom, Literal
from vexm_bt.errors import PlanningError

# the problem-kind features this module turns into ground literals
ADL_FEATURES = frozenset(
    {"CONDITIONAL_EFFECTS", "DISJUNCTIVE_CONDITIONS", "EXISTENTIAL_CONDITIONS", "UNIVERSAL_CONDITIONS", "FORALL_EFFECTS"}
)

Binding = dict[str, str]
_Part = tuple[object, Binding, bool]  # a formula, its binding, and whether it must be true


def is_adl_action(action: upm.InstantaneousAction) -> bool:
    """True when what the action needs or changes depends on the state it runs in."""
    if any(eff.is_conditional() or eff.is_forall() for eff in action.effects):
        return True
    return not all(_is_literal_conjunction(c) for c in action.preconditions)


def _is_literal_conjunction(node) -> bool:
    if node.is_and():
        return all(_is_literal_conjunction(a) for a in node.args)
    if node.is_not():
        return node.arg(0).is_fluent_exp() or node.arg(0).is_equals()
    return node.is_fluent_exp() or node.is_equals() or node.is_bool_constant()


class Grounder:
    """Evaluates one problem's formulas in a state, over its objects."""

    def __init__(self, problem: upm.Problem):
        self.problem = problem
        self._objects: dict[object, list[str]] = {}

    # ------------------------------------------------------------ actions

    def ground(
        self, action: upm.InstantaneousAction, args: tuple[str, ...], state: frozenset[Atom]
    ) -> tuple[list[Literal] | None, list[Literal]]:
        """H and the effects of ``action(args)`` in ``state``; H is None when it does not apply there."""
        binding = {p.name: a for p, a in zip(action.parameters, args)}
        pre = self._all(((cond, binding, True) for cond in action.preconditions), state)
        return (None if pre is None else _unique(pre)), _unique(self.effects(action, binding, state))

    def effects(self, action: upm.InstantaneousAction, binding: Binding, state: frozenset[Atom]) -> list[Literal]:
        """The effects that fire in ``state``: a conditional one only when its condition holds there."""
        out: list[Literal] = []
        for eff in action.effects:
            if not eff.fluent.type.is_bool_type():
                continue  # total-cost increments: the planner uses them, the world has no cost
            if not eff.value.is_bool_constant():
                raise PlanningError(f"unsupported effect {eff}", fix="assign true or false")
            for inner in self._bindings(eff.forall, binding):
                if eff.is_conditional() and self.support(eff.condition, inner, state) is None:
                    continue
                out.append(Literal(self._atom(eff.fluent, inner), eff.value.bool_constant_value()))
        return out

    # ------------------------------------------------------------ conditions

    def support(self, node, binding: Binding, state: frozenset[Atom], positive: bool = True) -> list[Literal] | None:
        """The literals that make ``node`` true (``positive``) or false in ``state``; None if it is not."""
        if node.is_fluent_exp():
            atom = self._atom(node, binding)
            return [Literal(atom, positive)] if (atom in state) == positive else None
        if node.is_not():
            return self.support(node.arg(0), binding, state, not positive)
        if node.is_bool_constant():
            return [] if node.bool_constant_value() == positive else None
        if node.is_equals():
            left, right = (self._name(a, binding) for a in node.args)
            return [] if (left == right) == positive else None  # static: nothing to look at
        if node.is_and() or node.is_or():
            parts = ((arg, binding, positive) for arg in node.args)
            return self._all(parts, state) if node.is_and() == positive else self._any(parts, state)
        if node.is_implies():  # a -> c is (not a) or c
            a, c = node.args
            if positive:
                return self._any([(a, binding, False), (c, binding, True)], state)
            return self._all([(a, binding, True), (c, binding, False)], state)
        if node.is_iff():
            a, c = node.args
            cases = [(True, positive), (False, not positive)]
            for left, right in cases:
                found = self._all([(a, binding, left), (c, binding, right)], state)
                if found is not None:
                    return found
            return None
        if node.is_exists() or node.is_forall():
            body = node.arg(0)
            parts = ((body, inner, positive) for inner in self._bindings(node.variables(), binding))
            return self._all(parts, state) if node.is_forall() == positive else self._any(parts, state)
        raise PlanningError(f"unsupported condition {node}", fix="use and, or, not, imply, exists, forall over atoms")

    def _all(self, parts: Iterable[_Part], state: frozenset[Atom]) -> list[Literal] | None:
        out: list[Literal] = []
        for node, binding, positive in parts:
            found = self.support(node, binding, state, positive)
            if found is None:
                return None
            out.extend(found)
        return out

    def _any(self, parts: Iterable[_Part], state: frozenset[Atom]) -> list[Literal] | None:
        for node, binding, positive in parts:
            found = self.support(node, binding, state, positive)
            if found is not None:
                return found  # the first part that holds: its literals are the witness
        return None

    # ------------------------------------------------------------ goals

    def conjunction(self, node, binding: Binding | None = None, positive: bool = True) -> list[Literal]:
        """A goal as ground literals: conjunctions, negations and universal quantifiers only."""
        binding = binding or {}
        if node.is_fluent_exp():
            return [Literal(self._atom(node, binding), positive)]
        if node.is_not():
            return self.conjunction(node.arg(0), binding, not positive)
        if node.is_and() == positive and (node.is_and() or node.is_or()):
            return [lit for arg in node.args for lit in self.conjunction(arg, binding, positive)]
        if node.is_forall() == positive and (node.is_forall() or node.is_exists()):
            return [
                lit
                for inner in self._bindings(node.variables(), binding)
                for lit in self.conjunction(node.arg(0), inner, positive)
            ]
        if node.is_equals() or node.is_bool_constant():
            if self.support(node, binding, frozenset(), positive) is not None:
                return []
        raise PlanningError(
            f"unsupported goal {node}: a goal must be one state to look at, not a choice",
            fix="state the goal as a conjunction of (negated) atoms; forall over them is fine",
        )

    # ------------------------------------------------------------ names

    def _bindings(self, variables, binding: Binding) -> Iterator[Binding]:
        """Every extension of ``binding`` to ``variables``, objects in declaration order."""
        domains = [self._objects_of(v.type) for v in variables]
        for values in itertools.product(*domains):
            inner = dict(binding)
            inner.update((v.name, value) for v, value in zip(variables, values))
            yield inner

    def _objects_of(self, typ) -> list[str]:
        if typ not in self._objects:
            self._objects[typ] = [o.name for o in self.problem.objects(typ)]
        return self._objects[typ]

    def _atom(self, node, binding: Binding) -> Atom:
        return Atom(node.fluent().name, tuple(self._name(a, binding) for a in node.args))

    @staticmethod
    def _name(arg, binding: Binding) -> str:
        if arg.is_parameter_exp():
            return binding[arg.parameter().name]
        if arg.is_variable_exp():
            return binding[arg.variable().name]
        if arg.is_object_exp():
            return arg.object().name
        raise PlanningError(f"unsupported argument {arg}", fix="use objects, parameters and quantified variables only")


def _unique(literals: list[Literal]) -> list[Literal]:
    return list(dict.fromkeys(literals))
