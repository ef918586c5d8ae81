"""The learned visual search (A3C-LSTM) on the robot: one policy step per search step, through the drivers.

Each step looks first (``sight``: a goal whose ``result`` is p(target in view), what is perceived about
it, and the policy's observation of that view: the mental map the vision checks draw as the search
environment draws it, :meth:`~vexm_bt.worlds.sim_vision.VisionChecks.policy_map`), and ends there if
the target is seen; else the policy picks an egocentric action and it runs on the PTU or the base with
the environment's fixed quantities (:class:`~vexm_bt.search.env.Motion`): the head turns 30 degrees
or tilts 15 within its limits, the base turns 45 degrees in place or drives 0.4 m (half or a quarter
where the map leaves no room for more), RUNNING while the device moves. An action a limit or the map
stops before it moves is a step all the same (the environment's rule). Like the scan, it folds an arm
left held out first: the arm hides the floor in front of the base, where a dropped item lies.

Where the robot knows where the target was lost (``visits``: the stances round where an item slipped
or was let go, back from the hand it was handed to, the person's front for their hand; see
:class:`~vexm_bt.worlds.robot.RobotWorld`), it goes there first, one step each, as the scan does, and
the policy takes over after: it never learned those places.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from vexm_bt.drivers.goals import DoneGoal, GoalHandle
from vexm_bt.robot.motion import DriveGoal, move_head
from vexm_bt.robot.plane import wrap
from vexm_bt.robot.search import RobotSearch, visit_goal
from vexm_bt.search.env import ACTIONS, HEAD_ACTIONS, MOVE_FRACTIONS, Motion
from vexm_bt.vision.mental_map import CLASSES, class_index

POLICY_NAME = "a3c-lstm"
PERSON_PARTS = ("person", "hand")  # the person's boxes include their hands (the environment's one "person" class)


def target_class(target: str) -> str | None:
    """The class the policy is asked to find (an item, a landmark or the person by name), or None for one it never
    learned (the floor: it is in every view)."""
    if target in PERSON_PARTS:
        return "person"
    return target if target in CLASSES and target != "floor" else None


class RobotPolicySearch(RobotSearch):
    """Look for ``target`` with the learned policy over the robot's drivers.

    ``sight(target)`` is one look: a goal whose ``result`` is (p, perceived, observation map); ``agent`` is a
    :class:`~vexm_bt.search.agent.SearchAgent`; ``head_first`` steps choose among the head's actions only (a
    refocus: where a pre-condition failed where the step acts, look before moving the base)."""

    policy = POLICY_NAME

    def __init__(self, robot, target: str, budget: int, sight: Callable[[str], GoalHandle], agent,
                 motion: Motion | None = None, head_first: int = 0, visits: Sequence = ()):
        cls = target_class(target)
        if cls is None:
            raise ValueError(f"the learned search has no class for {target!r}")
        super().__init__(robot, target, budget, sight)
        self.agent = agent
        self.motion = motion or Motion()
        self.head_first = head_first
        self.visits = list(visits)  # robot.search.Visit: where the target was lost, gone to first
        self.state = agent.initial_state()
        self.prev_action: int | None = None
        self.target_onehot = np.zeros(len(CLASSES), np.float32)
        self.target_onehot[class_index(cls)] = 1.0
        self.blocked = 0  # actions a limit or the map stopped before they moved (for diagnosis)

    # ------------------------------------------------------------ the step
    def _choose(self, view_map: np.ndarray) -> int:
        prev = np.zeros(len(ACTIONS), np.float32)
        if self.prev_action is not None:
            prev[self.prev_action] = 1.0
        obs = {"map": view_map, "prev_action": prev, "target": self.target_onehot}
        allowed = HEAD_ACTIONS if self.steps < self.head_first else None
        action, self.state = self.agent.act(obs, self.state, allowed=allowed)
        return action

    def _move(self, name: str) -> GoalHandle | None:
        """The goal of one egocentric action, or None where a limit or the map stops it before it moves."""
        r, m = self.robot, self.motion
        if name.startswith("look"):
            head = r.dev.head
            pan, tilt = head.state().pan, head.state().tilt
            lim = head.limits
            new_pan = float(np.clip(pan + {"look-left": m.pan, "look-right": -m.pan}.get(name, 0.0), lim.pan_min, lim.pan_max))
            new_tilt = float(np.clip(tilt + {"look-up": m.tilt, "look-down": -m.tilt}.get(name, 0.0), lim.tilt_min, lim.tilt_max))
            if abs(new_pan - pan) + abs(new_tilt - tilt) < max(lim.resolution, 1e-6):
                return None
            return move_head(head, new_pan, new_tilt)
        x, y, yaw = r.pose()
        if name.startswith("turn"):
            to = wrap(yaw + (m.turn if name == "turn-left" else -m.turn))
            if not r.free_pose(x, y, to):
                return None
            return DriveGoal(r.dev.base, r.where, [], to, f"search {name}", free=r.free_pose)
        sign = 1.0 if name == "move-forward" else -1.0
        for frac in MOVE_FRACTIONS:
            d = sign * m.move * frac
            tx, ty = x + d * math.cos(yaw), y + d * math.sin(yaw)
            if r.free_pose(tx, ty, yaw):
                return DriveGoal(r.dev.base, r.where, [(tx, ty)], yaw, f"search {name}", free=r.free_pose)
        return None

    # ------------------------------------------------------------ polling
    def _poll(self) -> None:
        if not self._ended():
            return
        if not self.looking:  # a move ended (a failed one is noted; the search looks from where it stopped)
            self.steps += 1
            self.current, self.looking = self.sight(self.target), True
            return
        result = self._looked()
        if result is None:
            return
        view_map = result[2]
        if self.visits:
            visit = self.visits.pop(0)
            self.last_action = f"visit {visit.name}"
            self.current, self.looking = visit_goal(self.robot, visit, visit.points[0], self.last_action), False
            return
        action = self._choose(view_map)
        self.prev_action, self.last_action = action, ACTIONS[action]
        goal = self._move(ACTIONS[action])
        if goal is None:
            self.blocked += 1
            goal = DoneGoal(f"search {ACTIONS[action]}")  # blocked: a step all the same, then look again
        self.current, self.looking = goal, False
