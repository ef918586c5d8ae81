"""The world interface the compiled tree talks to.

A world executes grounded plan steps (non-blocking, through goal handles), answers checks
with the probability that each atom holds, and runs searches for an object. The symbolic
world answers from its atoms; the simulator from its ground truth (oracle) or from the
visual stream; the hardware world from its devices and the visual stream.
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from pathlib import Path

from vexm_bt.atoms import Atom
from vexm_bt.drivers.goals import GoalHandle
from vexm_bt.planning.steps import Step
from vexm_bt.records import FaultRecord, SearchHandle


class World(abc.ABC):
    """What the tree's leaves call. Subclasses: symbolic, sim, robot (vexm_bt.worlds.robot)."""

    name: str = "world"

    def __init__(self) -> None:
        self.faults: list[FaultRecord] = []  # every injected fault, in order

    @abc.abstractmethod
    def start(self, step: Step) -> GoalHandle:
        """Start executing a grounded step; returns at once."""

    @abc.abstractmethod
    def sense(self, atoms: Sequence[Atom]) -> list[float]:
        """The probability that each atom holds, as the robot perceives it now."""

    def check(self, atoms: Sequence[Atom], expected: Sequence[bool]) -> list[float]:
        """``sense`` for a check, told which atoms the check expects to hold (a world that looks can look
        harder for those); by default just ``sense``."""
        return self.sense(atoms)

    def look(self, atoms: Sequence[Atom], expected: Sequence[bool]) -> GoalHandle | None:
        """What a check must do before it can answer (turn the head, wait for a view newer than the last
        action): a goal the check polls, RUNNING meanwhile, then ``check``; None (the default) to answer at once."""
        return None

    @abc.abstractmethod
    def search(self, target: str, budget: int, refocus: bool = False) -> SearchHandle:
        """Start looking for ``target``; poll the handle once per tick. ``refocus``: the search is for a step's
        pre-condition, from where the step acts: a world that can, looks with the head first there (a base that
        drove off at once to see the item better left the place the step needs, and the step's approach brought it
        back to the same view: a loop)."""

    # Whether perceive_about reports every atom about the objects that holds (ground truth, the symbolic world):
    # then an atom it leaves out is false. A camera reports only what is in view, with probabilities; an atom
    # it leaves out is unknown, and a repair keeps what the belief said of it.
    perceives_all = True

    def perceive_about(self, names: Sequence[str]) -> dict[Atom, float]:
        """Every sensed atom the robot can see about these objects (used by repair)."""
        return {}

    def look_about(self, names: Sequence[str], atoms: Sequence[Atom]) -> GoalHandle | None:
        """What a repair must do to see: a goal whose ``result`` is (``perceive_about(names)``, ``sense(atoms)``),
        RUNNING while it looks, for a world whose looks take device time; None (the default): the repair asks at once."""
        return None

    vision = None  # the vision checks (vexm_bt/worlds/sim_vision.py) of a world whose checks look, else None

    def untold(self, atoms: Sequence[Atom]) -> set[Atom]:
        """Of the atoms the last ``sense`` or look read, those it could not tell (a repair keeps what the belief says
        of them): none where checks read the truth; where the vision checks look, theirs."""
        return self.vision.untold(atoms) if self.vision is not None else set()

    def record_to(self, folder) -> None:
        """Where the world may write what it saw during a run: the vision checks' mental maps, where it has them."""
        if self.vision is not None and folder is not None:
            self.vision.map_dir = Path(folder) / "mental_maps"

    def check_notes(self) -> dict:
        """What the world did to answer the checks since the last call, for the check's event: the relocalisations
        of a robot's vision checks (``relocalized``: each fix's JSON, vexm_bt/robot/relocalize.py); {} if nothing."""
        fixes = getattr(self.vision, "fixes", None)
        if not fixes:
            return {}
        out = {"relocalized": [f.to_json() for f in fixes]}
        fixes.clear()
        return out

    def drain_faults(self) -> list[FaultRecord]:
        """The faults injected since the last call (for the run log)."""
        out, self.faults = self.faults, []
        return out

    def close(self) -> None:
        """Release devices and processes."""
