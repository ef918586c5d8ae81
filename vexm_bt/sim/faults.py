"""Seeded, switchable faults of the simulated lab: which can hit an action, drawing them, recording them.

A spec such as ``grasp_slip:0.3,place_miss:0.3,base_short:0.2,base_turned:0.2,person_moved:0.3``
gives each kind its probability per action it can hit. At most one fault hits a step: the
kinds that apply are drawn in the spec's order and the first that fires wins. Every draw
comes from one generator, so the same fault seed and the same steps give the same faults.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from vexm_bt.atoms import Atom
from vexm_bt.errors import VexmError
from vexm_bt.faults import parse_fault_spec
from vexm_bt.records import FaultRecord

# kind -> (what it does, the actions it can hit)
KINDS: dict[str, tuple[str, tuple[str, ...]]] = {
    "grasp_slip": ("the object slips from the hand and falls to the floor", ("grasp", "lift", "hand-over")),
    "place_miss": ("the object misses the target and lands on the floor", ("place", "dispose")),
    "base_short": ("the base stops short of the target", ("approach",)),
    "base_turned": ("the base ends turned away, the target out of view", ("approach",)),
    "person_moved": ("the person walks to another place", ("approach", "localize")),
    "lid_stuck": ("the lid or door does not move", ("open", "close", "push")),
}


def parse_faults(spec: str | None) -> dict[str, float]:
    """``kind:p,kind:p`` -> {kind: p}; empty or ``none`` means no faults.

    A bad part raises VexmError naming the part and, always, the valid kinds.
    """
    try:
        return parse_fault_spec(spec, tuple(KINDS))
    except VexmError as exc:
        if all(k in str(exc) for k in KINDS):
            raise
        raise VexmError(exc.message, fix=f"{exc.fix}; the sim's fault kinds are {', '.join(KINDS)}") from None


def applies(kind: str, action: str, args: Sequence[str]) -> bool:
    """Whether a fault kind can hit this grounded action."""
    if action not in KINDS[kind][1]:
        return False
    if kind == "person_moved" and action == "approach":
        return len(args) >= 3 and args[2] == "person"
    return True


class FaultInjector:
    """Draws the fault (if any) for each step from one seeded generator."""

    def __init__(self, spec: str = "", seed: int = 0):
        self.probabilities = parse_faults(spec)
        self.rng = np.random.default_rng(seed)

    def draw(self, action: str, args: Sequence[str]) -> str | None:
        for kind, p in self.probabilities.items():
            if applies(kind, action, args) and self.rng.random() < p:
                return kind
        return None


def changed_atoms(before: Iterable[Atom], after: Iterable[Atom]) -> list[str]:
    """``+(atom)`` for atoms the fault made true, ``-(atom)`` for those it made false, sorted."""
    before, after = set(before), set(after)
    return sorted([f"+{a}" for a in after - before] + [f"-{a}" for a in before - after])


def fault_record(kind: str, step: str, before: Iterable[Atom], after: Iterable[Atom]) -> FaultRecord:
    """A record of an injected fault: the ground truth it changed against the nominal outcome."""
    changed = changed_atoms(before, after)
    return FaultRecord(kind=kind, step=step, changed=changed, effective=bool(changed))
