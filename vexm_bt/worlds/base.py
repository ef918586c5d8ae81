"""The world interface the compiled tree talks to.

A world executes grounded plan steps (non-blocking, through goal handles), answers checks
with the probability that each atom holds, and runs searches for an object. The symbolic
world answers from its atoms; the simulator from its ground truth (oracle) or from the
visual stream; the hardware world from its devices and the visual stream.
"""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Sequence

from vexm_bt.atoms import Atom
from vexm_bt.drivers.goals import GoalHandle
from vexm_bt.planning.steps import Step


@dataclasses.dataclass
class FaultRecord:
    """An injected fault, with its ground truth, for the run log and for scoring checks."""

    kind: str  # e.g. "noop", "flip", "grasp_slip", "person_moved"
    step: str  # the step it hit
    changed: list[str]  # atoms whose truth it changed, "+(on x floor)" / "-(holding robot x)"
    effective: bool  # False when the fault left the world as the nominal action would have

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


class SearchHandle(GoalHandle):
    """A visual search in flight: one ``poll()`` per tick does one search step.

    When it succeeds, ``perceived`` holds what the robot now sees about the target:
    atom -> probability that it holds.
    """

    policy = "visual"  # the kind of search, as the log and the view name it ("scan", "a3c-lstm", "reveal")

    def __init__(self, target: str, budget: int):
        super().__init__(f"search({target})")
        self.target = target
        self.budget = budget
        self.steps = 0
        self.last_action = ""
        self.target_probability = 0.0
        self.perceived: dict[Atom, float] = {}

    @property
    def feedback(self) -> str:
        text = f"searching {self.target}: step {self.steps}/{self.budget}"
        if self.last_action:
            text += f", {self.last_action}"
        return text + f", p={self.target_probability:.2f}"


class World(abc.ABC):
    """What the tree's leaves call. Subclasses: symbolic, sim, robot (vexm_bt.robot.world)."""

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
    def search(self, target: str, budget: int) -> SearchHandle:
        """Start looking for ``target``; poll the handle once per tick."""

    # Whether perceive_about reports every atom about the objects that holds (ground truth, the symbolic world):
    # then an atom it leaves out is false. A camera reports only what is in view, with probabilities; an atom
    # it leaves out is unknown, and a repair keeps what the belief said of it.
    perceives_all = True

    def perceive_about(self, names: Sequence[str]) -> dict[Atom, float]:
        """Every sensed atom the robot can see about these objects (used by repair)."""
        return {}

    def record_to(self, folder) -> None:
        """Where the world may write what it saw (e.g. mental maps) during a run; the default writes nothing."""

    def drain_faults(self) -> list[FaultRecord]:
        """The faults injected since the last call (for the run log)."""
        out, self.faults = self.faults, []
        return out

    def close(self) -> None:
        """Release devices and processes."""
