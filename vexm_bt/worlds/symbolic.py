"""The symbolic world: ground atoms, PDDL effects, seeded faults; it runs any PDDL domain.

Faults:
- ``noop:P``: an action silently does nothing.
- ``flip:P``: after a supply action, a sensed atom about its primal object changes. The
  language file says how (the object slips to the floor); without one, one of the
  action's sensed add effects about the primal object moves to another object of the
  same type (``(at pkg l2)`` becomes ``(at pkg l3)``).
"""

from __future__ import annotations

import random
from collections.abc import Sequence

from vexm_bt.atoms import Atom, Literal
from vexm_bt.drivers.goals import GoalHandle
from vexm_bt.faults import parse_fault_spec
from vexm_bt.planning.session import PlanningSession, apply_effects, holds
from vexm_bt.planning.steps import ActionKind, Step
from vexm_bt.records import FaultRecord, SearchHandle
from vexm_bt.worlds.base import World

FAULT_KINDS = ("noop", "flip")


class _TimedGoal(GoalHandle):
    """Finishes after a number of polls: durable actions stay RUNNING for a while."""

    def __init__(self, name: str, polls: int, on_done):
        super().__init__(name)
        self._left = polls
        self._on_done = on_done

    def _poll(self) -> None:
        self._left -= 1
        if self._left <= 0:
            error = self._on_done()
            self.fail(error) if error else self.succeed()


class _RevealSearch(SearchHandle):
    """The symbolic search stand-in: a few steps, then it reveals what the world holds."""

    policy = "reveal"

    def __init__(self, world: SymbolicWorld, target: str, budget: int, steps_needed: int):
        super().__init__(target, budget)
        self._world, self._needed = world, steps_needed

    def _poll(self) -> None:
        self.steps += 1
        self.last_action = "scan"
        if self.steps >= min(self._needed, self.budget):
            self._world.atoms.add(Atom("found", ("robot", self.target))) if self._world.has_found else None
            self.perceived = self._world.perceive_about([self.target])
            self.target_probability = 1.0
            self.succeed()
        elif self.steps >= self.budget:
            self.fail(f"{self.target} not found in {self.budget} steps")


class SymbolicWorld(World):
    """A set of ground atoms that actions change by their PDDL effects."""

    name = "symbolic"

    def __init__(
        self,
        session: PlanningSession,
        faults: str | dict[str, float] | None = None,
        seed: int = 0,
        supply_polls: int = 3,
        egocentric_polls: int = 1,
        search_steps: int = 2,
    ):
        super().__init__()
        self.session = session
        self.atoms: set[Atom] = set(session.initial_state)
        self.fault_rates = faults if isinstance(faults, dict) else parse_fault_spec(faults, FAULT_KINDS)
        self.rng = random.Random(seed)
        self.supply_polls, self.egocentric_polls, self.search_steps = supply_polls, egocentric_polls, search_steps
        self.has_found = "found" in session.fluents and session.language.declared

    # ------------------------------------------------------------ acting

    def start(self, step: Step) -> GoalHandle:
        polls = self.supply_polls if step.kind is ActionKind.SUPPLY else self.egocentric_polls
        return _TimedGoal(step.name, polls, lambda: self._execute(step))

    def _execute(self, step: Step) -> str | None:
        """Apply the step (or a fault of it); an error string when it cannot run here."""
        before = frozenset(self.atoms)
        planned, step = step, self.session.in_state(step, before)  # ADL: what it needs and does here, not where planned
        if step is None:
            unmet = [str(p) for p in planned.pre if not holds(before, p)] or ["its precondition"]
            return f"cannot {planned.name}: {', '.join(unmet)} does not hold"
        unmet = [str(p) for p in step.pre if not holds(before, p)]
        if unmet:
            return f"cannot {step.name}: {', '.join(unmet)} does not hold"
        nominal = apply_effects(before, step.effects)
        # draw every fault's die in a fixed order so a seed replays the same run
        noop = self.rng.random() < self.fault_rates.get("noop", 0.0)
        flip = step.kind is ActionKind.SUPPLY and self.rng.random() < self.fault_rates.get("flip", 0.0)
        if noop:
            after = before
            self._record("noop", step, nominal, after)
        else:
            after = nominal
            if flip:
                after = apply_effects(nominal, self._flip_literals(step, nominal))
                self._record("flip", step, nominal, after)
        self.atoms = set(after)
        return None

    def _flip_literals(self, step: Step, state: frozenset[Atom]) -> tuple[Literal, ...]:
        declared = self.session.fault_literals(step)
        if declared or self.session.language.declared:
            return declared
        candidates = [e.atom for e in step.post if e.positive and step.primal in e.atom.args and e.atom in state]
        self.rng.shuffle(candidates)
        for atom in candidates:
            swaps = self._alternatives(atom, step.primal, state)
            if swaps:
                return (Literal(atom, False), Literal(self.rng.choice(swaps), True))
        return ()

    def _alternatives(self, atom: Atom, primal: str, state: frozenset[Atom]) -> list[Atom]:
        """Same predicate, one non-primal argument swapped for another object of its type."""
        out = []
        for i, arg in enumerate(atom.args):
            if arg == primal:
                continue
            for other in self.session.objects_of(self.session.object_type(arg)):
                if other != arg and other not in atom.args:
                    alt = Atom(atom.predicate, atom.args[:i] + (other,) + atom.args[i + 1 :])
                    if alt not in state:
                        out.append(alt)
        return out

    def _record(self, kind: str, step: Step, nominal: frozenset[Atom], actual: frozenset[Atom]) -> None:
        changed = [f"+{a}" for a in sorted(actual - nominal)] + [f"-{a}" for a in sorted(nominal - actual)]
        self.faults.append(FaultRecord(kind, step.name, changed, effective=bool(changed)))

    # ------------------------------------------------------------ looking

    def sense(self, atoms: Sequence[Atom]) -> list[float]:
        return [1.0 if a in self.atoms else 0.0 for a in atoms]

    def search(self, target: str, budget: int, refocus: bool = False) -> SearchHandle:  # no head to keep to
        return _RevealSearch(self, target, budget, self.search_steps)

    def perceive_about(self, names: Sequence[str]) -> dict[Atom, float]:
        """Every sensed atom true in the world that mentions one of ``names``."""
        sensed = self.session.language.is_sensed
        return {a: 1.0 for a in self.atoms if sensed(a.predicate) and any(n in a.args for n in names)}
