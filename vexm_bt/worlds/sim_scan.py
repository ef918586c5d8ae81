"""The scripted visual search, a stand-in for the learned policy: sweep the head, then turn in place.

Each poll is one egocentric step (look-left/right/up/down moves the pan-tilt, turn-left
turns the base), followed by a look for the target: the visual stream's p(target) in a fresh
view (vision checks) or the ground truth's visibility (oracle checks). The sweep covers pan -90..90 degrees at a low and a level tilt; with the camera's
58 degree field that is all round the robot after a turn of 120 degrees, three times over.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from vexm_bt.atoms import Atom
from vexm_bt.records import SearchHandle
from vexm_bt.robot.search import TURN, scan_script  # the scan's script, shared with the robot's
from vexm_bt.sim.geometry import wrap

_D = math.radians


class SimSearch(SearchHandle):
    """A search in the simulated lab: one egocentric step per poll, then a look for the target.

    Subclasses say what the step is (``_step`` returns the action's name); finding the target
    by ground-truth visibility and reporting what is then seen about it are shared.
    """

    policy = "scan"

    def __init__(self, lab, target: str, budget: int, perceive: Callable[[list[str]], dict[Atom, float]],
                 seen: Callable[[str], float] | None = None):
        super().__init__(target, budget)
        self.lab = lab
        self.perceive = perceive
        self.seen = seen  # the visual stream's p(target) in the current view; None: the ground truth

    def _step(self) -> str:
        raise NotImplementedError

    def _seen(self) -> bool:
        if self.seen is not None:
            self.target_probability = self.seen(self.target)
            return self.target_probability >= 0.5
        seen = self.lab.truth.holds(Atom("found", ("robot", self.target)))
        self.target_probability = 1.0 if seen else 0.0
        return seen

    def _poll(self) -> None:
        if self.steps == 0 and self._seen():  # already in view: nothing to move
            self._done()
            return
        if self.steps >= self.budget:
            self.fail(f"{self.target} not found in {self.budget} search steps")
            return
        self.last_action = self._step()
        self.steps += 1
        if self._seen():
            self._done()
        elif self.steps >= self.budget:
            self.fail(f"{self.target} not found in {self.budget} search steps")

    def _done(self) -> None:
        if self.target == "person":
            self.lab.see_person()
        self.perceived = self.perceive([self.target])
        self.succeed()


class ScanSearch(SimSearch):
    """The scripted sweep: the head through SWEEP, then a turn in place, over and over."""

    def __init__(self, lab, target: str, budget: int, perceive: Callable[[list[str]], dict[Atom, float]],
                 seen: Callable[[str], float] | None = None):
        super().__init__(lab, target, budget, perceive, seen)
        self.script = scan_script()

    def _step(self) -> str:
        action, pan, tilt = next(self.script)
        body = self.lab.scene.robot
        if action == "turn-left":
            body.set_pose(body.x, body.y, wrap(body.yaw + TURN))
            body.set_head(0.0, _D(-25))
        else:
            body.set_head(pan, tilt)
        self.lab.scene.sync()
        self.lab.scene.advance(self.lab.rig.base.poll_dt)
        return action
