"""Records shared by the worlds, the simulator and the robot: a fault injected, a search in flight.

They sit below all three so that the simulator and the robot's skills can make them without
importing a world.
"""

from __future__ import annotations

import dataclasses

from vexm_bt.atoms import Atom
from vexm_bt.drivers.goals import GoalHandle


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
