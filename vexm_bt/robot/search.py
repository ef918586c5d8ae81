"""The scripted visual search on the robot: sweep the head, then turn the base in place, over the drivers.

The same script as the simulator's scan (:func:`scan_script`; :mod:`vexm_bt.worlds.sim_scan` imports it
from here). Each search step is one egocentric move (the head through :data:`SWEEP`, or a turn of
:data:`TURN`), RUNNING while the device moves, then a look for the target in a view newer than the move.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from vexm_bt.drivers.goals import GoalHandle, GoalStatus
from vexm_bt.records import SearchHandle
from vexm_bt.robot.motion import DriveGoal, move_head
from vexm_bt.robot.plane import wrap

_D = math.radians
# The low row looks as far down as the PTU-46 tilts (a head that stops higher is clipped to its own
# limit): at -40 degrees the Xtion's lower edge met the floor about 0.6 m out, so an item dropped
# beside the base was never in view; at -47 about 0.45 m. The level row still overlaps it (from 1.75 m).
LOW_TILT = _D(-47)
# (egocentric action, pan, tilt) for one heading of the base
SWEEP: tuple[tuple[str, float, float], ...] = (
    ("look-down", 0.0, LOW_TILT), ("look-left", _D(45), LOW_TILT), ("look-left", _D(90), LOW_TILT),
    ("look-right", _D(-45), LOW_TILT), ("look-right", _D(-90), LOW_TILT), ("look-up", _D(-90), _D(-12)),
    ("look-left", _D(-45), _D(-12)), ("look-left", 0.0, _D(-12)), ("look-left", _D(45), _D(-12)),
    ("look-left", _D(90), _D(-12)),
)
TURN = _D(120)
TURN_TILT = _D(-25)


def scan_script():
    """The scan's steps, (egocentric action, pan, tilt), shared by the robot and the simulator: SWEEP, then a turn
    in place, over and over."""
    while True:
        yield from SWEEP
        yield ("turn-left", None, None)


class FreshView(GoalHandle):
    """Wait for a percept that arrived after this goal started (so it shows the world after the last move);
    ``then()``, where given, is called once it has (or the wait timed out) and its value is ``result``."""

    def __init__(self, stamp: Callable[[], float | None], timeout: float = 1.5, name: str = "fresh view",
                 then: Callable[[], object] | None = None):
        super().__init__(name)
        self.stamp, self.after = stamp, time.monotonic()
        self.deadline = self.after + timeout
        self.timeout, self.then = timeout, then
        self.result: object = None

    def _poll(self) -> None:
        got = self.stamp()
        fresh = got is not None and got > self.after
        if not fresh and time.monotonic() <= self.deadline:
            return
        if self.then is not None:
            self.result = self.then()
        if fresh:
            self.succeed()
        else:
            self.fail(f"no new percept within {self.timeout} s")


class RobotScan(SearchHandle):
    """The scan through the drivers; ``sight(target)`` is one look: a goal whose ``result`` is (p(target in view),
    what is perceived about it where it is seen), taken after the last move."""

    policy = "scan"

    def __init__(self, robot, target: str, budget: int,
                 sight: Callable[[str], GoalHandle]):
        super().__init__(target, budget)
        self.robot, self.sight = robot, sight
        self.script = scan_script()
        # the arm held out (after a grasp, a lift or a hand-over) hides the floor in front of the base, where a
        # slipped or dropped item lies: fold it first (a later plan lowers a stowed arm again at no cost)
        self.stowing: GoalHandle | None = robot.stow()()
        # look before moving: it may be in view already (after the fold, in a view newer than it)
        self.current: GoalHandle | None = sight(target) if self.stowing is None else None
        self.looking = True

    def _move(self) -> GoalHandle:
        action, pan, tilt = next(self.script)
        self.last_action = action
        r = self.robot
        if action == "turn-left":
            _, _, yaw = r.pose()
            # the head comes round first, then the base turns (one goal per device at a time)
            self._after_turn = move_head(r.dev.head, 0.0, TURN_TILT)
            return DriveGoal(r.dev.base, r.where, [], wrap(yaw + TURN), "search turn")
        return move_head(r.dev.head, pan, tilt)

    def _poll(self) -> None:
        if self.stowing is not None:
            status = self.stowing.poll()
            if status is GoalStatus.RUNNING:
                return
            if status is not GoalStatus.SUCCEEDED:
                self.fail(f"search: stowing the arm: {self.stowing.reason}")
                return
            self.stowing, self.current = None, self.sight(self.target)  # a view after the arm moved
            return
        status = self.current.poll()
        if status is GoalStatus.RUNNING:
            return
        if not self.looking and status is not GoalStatus.SUCCEEDED:
            self.fail(f"search step {self.last_action}: {self.current.reason}")
            return
        if self.looking:
            error = getattr(self.current, "error", None)
            if error is not None:
                raise error  # what the look raised in its thread (a camera gone quiet), as a look in the tick would
            if self.current.result is None:  # it could not look (cancelled)
                self.fail(f"search: the look ended: {self.current.reason}")
                return
            p, perceived = self.current.result
            self.target_probability = p
            if p >= 0.5:
                self.perceived = perceived
                self.succeed()
                return
            if self.steps >= self.budget:
                self.fail(f"{self.target} not found in {self.budget} search steps")
                return
            self.current, self.looking = self._move(), False
            return
        after = getattr(self, "_after_turn", None)
        if after is not None:
            self._after_turn = None
            self.current = after
            return
        self.steps += 1
        self.current, self.looking = self.sight(self.target), True

    def _cancel(self) -> None:
        for goal in (self.stowing, self.current):
            if goal is not None:
                goal.cancel()
