"""The plan parser's output: steps with H(a), K(a), kind and primal object, and the plan."""

from __future__ import annotations

import dataclasses
import enum

import numpy as np

from vexm_bt.atoms import Atom, Literal


class ActionKind(enum.Enum):
    SUPPLY = "supply"  # changes the world; the one action of a plan that can fail
    EGOCENTRIC = "egocentric"  # changes the robot: approach, turn, look


@dataclasses.dataclass(frozen=True)
class Step:
    """One grounded action of a plan, with what must hold before and after it."""

    action: str
    args: tuple[str, ...]
    kind: ActionKind
    primal: str | None  # the object the action is about: the target of a visual search
    pre: tuple[Literal, ...]  # H(a): sensed preconditions, checked by looking
    post: tuple[Literal, ...]  # K(a): sensed adds (positive) and deletes (negative)
    internal_pre: tuple[Literal, ...] = ()  # bookkeeping preconditions, read from the belief
    internal_effects: tuple[Literal, ...] = ()  # bookkeeping effects, applied to the belief
    effects: tuple[Literal, ...] = ()  # every effect (sensed and internal): what the world applies

    @property
    def name(self) -> str:
        return f"{self.action}({', '.join(self.args)})"

    def to_json(self) -> dict:
        return {
            "action": self.action,
            "args": list(self.args),
            "kind": self.kind.value,
            "primal": self.primal,
            "pre": [str(x) for x in self.pre],
            "post": [str(x) for x in self.post],
            "internal_pre": [str(x) for x in self.internal_pre],
            "internal_effects": [str(x) for x in self.internal_effects],
        }


@dataclasses.dataclass
class ParsedPlan:
    """A plan for one goal: its steps, its states S and its 0-1 transition matrix T."""

    goal: tuple[Literal, ...]
    steps: list[Step]
    states: list[frozenset[Atom]]  # s_0 .. s_n: the belief before each step and after the last
    transition: np.ndarray  # (n+2, n+2), last row/column the failure state
    planner: str = ""
    plan_s: float = 0.0

    @property
    def supply_steps(self) -> list[Step]:
        return [s for s in self.steps if s.kind is ActionKind.SUPPLY]

    def to_json(self) -> dict:
        return {
            "goal": [str(g) for g in self.goal],
            "planner": self.planner,
            "steps": [s.to_json() for s in self.steps],
            "states": [sorted(str(a) for a in s) for s in self.states],
            "T": self.transition.tolist(),
        }
